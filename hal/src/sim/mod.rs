//! The simulated world (its plants and sensors, its people, its truth) and the sim backends of
//! the robot's devices, which reach it over the runtime's bus.
//!
//! - [`world`]: the scenario and the world the world node steps;
//! - [`arm`], [`base`], [`gripper`], [`camera`], [`laser`]: the plants and sensor models in it;
//! - [`link`]: the topics between the world and the backends;
//! - [`backend`]: the `sim` backend of each device.

pub mod arm;
pub mod backend;
pub mod base;
pub mod camera;
pub mod geometry;
pub mod gripper;
pub mod laser;
pub mod link;
pub mod rng;
pub mod world;
