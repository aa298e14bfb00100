//! The arm process's 1 kHz cycle: the arm's state and the base's odometry in, the controller,
//! the torque command, the end-effector wrench and the base's virtual torque out, as messages;
//! and the target each follow-me mode tracks.
//! It is the cycle `moca latency control` times and the allocation test counts.

use moca_hal::devices::ArmState as DeviceArmState;
use moca_model::config::{MobileBaseConfig, DEFAULT_MOBILE_BASE, PANDA_URDF};
use moca_model::Model;
use moca_runtime::msg::{ArmCommand, BaseState, BaseVirtualTorque, EeWrench};
use moca_tasks::control::arm::{
    ArmController, ArmInput, ArmOutput, ArmTarget, BaseReference, ControlMode, GainTargets, TargetFrame,
};
use moca_tasks::followme::{FollowMode, PrimitiveStep};
use moca_tasks::planning::trajectory::Trajectory;

use crate::config::MocaConfig;
use crate::followme::target_at;

/// What one arm cycle sends.
#[derive(Debug, Clone, Copy, Default)]
pub struct ArmCycleOutput {
    /// The torque command for the robot.
    pub command: ArmCommand,
    /// The estimated wrench at the end effector.
    pub wrench: EeWrench,
    /// The torque on the base's virtual joints, for the base process's admittance.
    pub base_torque: BaseVirtualTorque,
    /// Everything the controller computed (pose, errors, safety status).
    pub controller: ArmOutput,
}

/// The arm's controller with the conversions between messages and its input and output.
pub struct ArmCycle {
    controller: ArmController,
}

/// The target, law and gains of one cycle: what the follow-me process decides.
#[derive(Debug, Clone, Copy)]
pub struct ArmCommandSource {
    /// Where the end effector should be.
    pub target: ArmTarget,
    /// Which law.
    pub mode: ControlMode,
    /// Online parameters.
    pub gains: GainTargets,
    /// Where the base should be (whole-body locomotion), if anywhere.
    pub base_reference: Option<BaseReference>,
}

impl ArmCommandSource {
    /// Law `mode` with the config's stiffness, the locomotion weights and K0 in full, no base
    /// reference, and a target at the world origin for the caller to set (from the first
    /// cycle's end effector, as a process does at start-up).
    pub fn with_config_gains(config: &MocaConfig, mode: ControlMode) -> Self {
        Self {
            target: ArmTarget {
                position: [0.0; 3],
                orientation: [1.0, 0.0, 0.0, 0.0],
                twist: [0.0; 6],
                frame: TargetFrame::World,
            },
            mode,
            gains: GainTargets {
                stiffness: config.arm.stiffness,
                eta_base: config.followme.eta_base_locomotion,
                eta_arm: config.followme.eta_arm,
                nullspace_scale: 1.0,
            },
            base_reference: None,
        }
    }
}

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

/// The law and the target of follow-me `mode` at `now`: visual guidance tracks the planner's
/// trajectory with the whole-body law (holding in the world until there is one); haptic
/// guidance holds the pose in the base frame with the decoupled law; the primitive tracks its
/// spline in the base frame while placing and returning, and holds while grasping, stopped
/// and releasing, with the whole-body law.
pub fn mode_target(mode: FollowMode, now: f64, targets: &ModeTargets) -> (ControlMode, ArmTarget) {
    let along = |t: Option<&Trajectory>, frame| {
        t.and_then(|t| t.sample(now))
            .map(|s| target_at(&s.position, &s.velocity, frame))
    };
    match mode {
        FollowMode::Visual => (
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

impl ArmCycle {
    /// The cycle of the project's Panda on its mobile base with `config`'s parameters, at
    /// sampling time `ts` (s).
    pub fn new(config: &MocaConfig, ts: f64) -> anyhow::Result<Self> {
        let arm = Model::from_urdf_str(PANDA_URDF)?;
        let base = MobileBaseConfig::parse(DEFAULT_MOBILE_BASE)?.mobile_base();
        let controller = ArmController::new(
            arm.on_mobile_base(&base)?,
            config.arm.clone(),
            &config.base.whole_body,
            ts,
        )?;
        Ok(Self { controller })
    }

    /// One cycle. `state` is what the arm reported, `odometry` the base's latest pose and
    /// velocity. Allocates nothing; on bad input the controller's safe command goes out and
    /// `command.fault` says so.
    pub fn step(&mut self, state: &DeviceArmState, odometry: &BaseState, source: &ArmCommandSource) -> ArmCycleOutput {
        let (s, c) = odometry.pose[2].sin_cos();
        let t = odometry.twist;
        let input = ArmInput {
            q: state.q,
            dq: state.dq,
            tau_ext: state.tau_ext_hat_filtered,
            base_pose: odometry.pose,
            base_velocity: [c * t[0] - s * t[1], s * t[0] + c * t[1], t[2]],
            target: source.target,
            mode: source.mode,
            gains: source.gains,
            base_reference: source.base_reference,
        };
        let out = self.controller.step(&input);
        let mut cycle = ArmCycleOutput {
            controller: out,
            ..ArmCycleOutput::default()
        };
        cycle.command.tau = out.tau;
        cycle.command.fault = u32::from(out.law_failed || out.safety.fault);
        cycle.wrench.wrench = out.ee_wrench;
        cycle.base_torque.tau = out.base_torque;
        cycle.base_torque.active = u32::from(source.mode == ControlMode::WholeBody);
        cycle
    }
}
