//! moca-hal: the robot's devices as traits ([`devices`]), each with the backends a node can be
//! configured to use: `sim` (a client of the world node, [`sim::backend`]), `replay`
//! ([`replay`]), and real ones in their own modules as they come (the Panda's FCI, the
//! Summit's ROS 2 interface). A node sees only the trait, so a hardware-in-the-loop bring-up
//! swaps one backend at a time.
//!
//! The shapes follow the real devices: the arm gives a state every 1 ms and takes a torque
//! command back (libfranka's callback as `read_state` / `write_torque`); the base takes a body
//! twist and gives odometry; the camera gives BODY_25 keypoints per view as OpenPose writes
//! them. [`calibration`] reads the camera's calibration files, [`file`] names what is wrong in
//! a file a backend reads.
#![warn(missing_docs)]

pub mod calibration;
pub mod devices;
pub mod file;
pub mod franka;
pub mod replay;
pub mod sim;
pub mod summit;

pub use devices::*;
