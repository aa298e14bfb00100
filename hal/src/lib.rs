//! moca-hal: the devices as traits, each with a sim backend here and a real one behind a
//! feature later (Panda FCI through libfranka-rs; the Summit's velocity interface or its CAN
//! drives). A caller sees only the trait, so a hardware-in-the-loop bring-up swaps one
//! backend at a time.
//!
//! The shapes follow the real devices: the arm gives a state every 1 ms and takes a torque
//! command back (libfranka's callback is adapted by its backend to `read_state` /
//! `write_torque`); the base takes a body twist and gives odometry; the camera gives BODY_25
//! keypoints per view as OpenPose writes them.
#![warn(missing_docs)]

pub mod devices;
pub mod replay;
pub mod sim;

pub use devices::*;
