//! The visuo-haptic Follow-Me interface of the paper's section III-C: the state machine
//! ([`machine`]), the task around it that turns its decisions into goals, holds, primitives and
//! searches ([`task`]), the primitive's trajectories ([`primitive`]) and what the arm tracks in
//! each mode ([`targets`]).

pub mod config;
pub mod machine;
pub mod primitive;
pub mod targets;
pub mod task;

pub use config::{FollowMeConfig, FollowMeConfigError, PrimitiveConfig};
pub use machine::{turns_to_face, FollowMe, FollowMeInput, FollowMeOutput, FollowMode, PrimitiveStep};
pub use targets::{mode_target, ModeTargets};
pub use task::{FollowMeTask, FollowMeTaskInput, FollowMeTaskOutput, REFACE_REPORTED};
