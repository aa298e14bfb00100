//! The sim backends of every device, and the world they sense and act on.

pub mod arm;
pub mod base;
pub mod camera;
pub mod geometry;
pub mod gripper;
pub mod laser;
pub mod rng;
pub mod world;
