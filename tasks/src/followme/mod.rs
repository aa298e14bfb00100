//! The visuo-haptic Follow-Me interface of the paper's section III-C: the state machine
//! ([`machine`]), the task around it that turns its decisions into goals, holds, primitives and
//! searches ([`task`]), the primitive's trajectories ([`primitive`]), what the arm tracks in
//! each mode ([`targets`]) and ISO/TS 15066's protective separation distance
//! ([`separation`]).

pub mod config;
pub mod machine;
pub mod primitive;
pub mod separation;
pub mod targets;
pub mod task;

pub use config::{FollowMeConfig, FollowMeConfigError, PrimitiveConfig};
pub use machine::{turns_to_face, FollowMe, FollowMeInput, FollowMeOutput, FollowMode, PrimitiveStep};
pub use targets::{mode_target, ModeTargets};
pub use task::{FollowMeTask, FollowMeTaskInput, FollowMeTaskOutput, Separation, REFACE_REPORTED};
