//! What the arm tracks in each follow-me mode: the law and the end effector's target.

use super::{FollowMode, PrimitiveStep};
use crate::control::arm::{ArmTarget, ControlMode, TargetFrame};
use crate::planning::trajectory::Trajectory;

/// What the arm can track in the follow-me modes.
#[derive(Debug, Clone, Copy)]
pub struct ModeTargets<'a> {
    /// The planner's trajectory (world frame), visual guidance.
    pub trajectory: Option<&'a Trajectory>,
    /// The primitive's trajectory (base frame), placing and returning.
    pub primitive: Option<&'a Trajectory>,
    /// The held pose in the base frame.
    pub hold: ArmTarget,
    /// The held pose in the world, visual guidance before a trajectory.
    pub visual_hold: ArmTarget,
}

/// The law and the target of follow-me `mode` at `now` (s, the trajectories' clock): visual
/// guidance and the search track the planner's trajectory with the whole-body law (holding in the world until
/// there is one); haptic guidance holds the pose in the base frame with the decoupled law; the
/// primitive tracks its spline in the base frame while placing and returning, and holds while
/// grasping, stopped and releasing, with the whole-body law.
pub fn mode_target(mode: FollowMode, now: f64, targets: &ModeTargets) -> (ControlMode, ArmTarget) {
    let along = |t: Option<&Trajectory>, frame| {
        t.and_then(|t| t.sample(now))
            .map(|s| ArmTarget::at(&s.position, &s.velocity, frame))
    };
    match mode {
        FollowMode::Visual | FollowMode::Search => (
            ControlMode::WholeBody,
            along(targets.trajectory, TargetFrame::World).unwrap_or(targets.visual_hold),
        ),
        FollowMode::Haptic => (ControlMode::Decoupled, targets.hold),
        FollowMode::Manipulation(PrimitiveStep::Place | PrimitiveStep::Return) => (
            ControlMode::WholeBody,
            along(targets.primitive, TargetFrame::Base).unwrap_or(targets.hold),
        ),
        FollowMode::Manipulation(_) => (ControlMode::WholeBody, targets.hold),
    }
}
