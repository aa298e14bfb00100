//! moca-msgs: the application's message catalogue, on the runtime's message mechanism
//! (`moca_runtime::msg`): what the nodes of the graph, the devices of the HAL and the sim world
//! exchange. Every type here is fixed-size, `#[repr(C)]`, plain data without padding, starts
//! with a [`Header`], and is declared with `moca_runtime::message!`.
//!
//! - [`arm`]: the Panda's state and torque command, the hand's command, the arm node's status;
//! - [`base`]: the Summit's odometry and twist, the base node's command, the whole-body law's
//!   torque on the base;
//! - [`sensors`]: the laser's scan and the stereo camera's 2D skeletons;
//! - [`followme`]: the partner's pose, the follow-me machine's output and events;
//! - [`planning`]: trajectories, the planner's base reference, the obstacle window;
//! - [`world`]: what only the sim world knows (its truth, the hand's sim devices, collisions).
#![warn(missing_docs)]

pub mod arm;
pub mod base;
pub mod followme;
pub mod planning;
pub mod sensors;
pub mod world;

pub use arm::*;
pub use base::*;
pub use followme::*;
pub use moca_runtime::msg::{Header, Message};
pub use planning::*;
pub use sensors::*;
pub use world::*;

/// Arm joints.
pub const ARM_DOF: usize = 7;
/// Base virtual joints (x, y, yaw).
pub const BASE_DOF: usize = 3;
/// OpenPose BODY_25 keypoints.
pub const KEYPOINTS: usize = 25;
