//! The replay backends: devices that play what was recorded, so that a node (or the whole
//! graph) runs against a recording as it would against the robot. The arm's replays a state
//! stream and takes the torques ([`arm`]); the camera's replays OpenPose output ([`openpose`]).

pub mod arm;
pub mod openpose;

pub use arm::{ArmReplay, ArmReplayPacing};
pub use openpose::{parse_openpose, OpenPoseReplay};
