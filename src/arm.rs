//! The arm process's 1 kHz cycle: the arm's state and the base's odometry in, the controller,
//! the torque command, the end-effector wrench and the base's virtual torque out, as messages;
//! and the target each follow-me mode tracks.
//! It is the cycle `moca latency control` times and the allocation test counts.

use moca_hal::devices::ArmState as DeviceArmState;
use moca_model::config::{MobileBaseConfig, DEFAULT_MOBILE_BASE, PANDA_URDF};
use moca_model::Model;
use moca_runtime::msg::{
    ArmCommand, ArmStatus, BaseState, BaseVirtualTorque, EeWrench, FollowMeMsg, PlannerStatus,
    Trajectory as TrajectoryMsg,
};
use moca_runtime::periodic::Tick;
use moca_runtime::topic::{Context, LatestReader, LatestWriter};
use moca_tasks::control::arm::{
    ArmController, ArmInput, ArmOutput, ArmTarget, BaseReference, ControlMode, GainTargets, TargetFrame,
};
use moca_tasks::followme::{FollowMode, PrimitiveStep};
use moca_tasks::planning::goal::Pose6;
use moca_tasks::planning::trajectory::Trajectory;

use crate::config::MocaConfig;
use crate::followme::{in_base, target_at};
use crate::node::{run_steps, NodeOptions};
use crate::topics::*;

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

/// The arm process's cycle on its topics: the state in, the target from the follow-me output
/// and the two trajectories (kept between cycles: a trajectory message comes only when it
/// changes), the command, the base torque and the status out.
pub struct ArmProcess {
    cycle: ArmCycle,
    stiffness: [f64; 6],
    state: LatestReader<moca_runtime::msg::ArmState>,
    odometry: LatestReader<BaseState>,
    followme: LatestReader<FollowMeMsg>,
    primitive_topic: LatestReader<TrajectoryMsg>,
    trajectory_topic: LatestReader<TrajectoryMsg>,
    planner: LatestReader<PlannerStatus>,
    command: LatestWriter<ArmCommand>,
    base_torque: LatestWriter<BaseVirtualTorque>,
    status: LatestWriter<ArmStatus>,
    primitive: Option<Trajectory>,
    trajectory: Option<Trajectory>,
    /// The hold of the last follow-me output (or of the first cycle's pose).
    hold: Option<ArmTarget>,
    visual_hold: Option<ArmTarget>,
    law_failures: u32,
    safety_faults: u32,
}

impl ArmProcess {
    /// The cycle with `config`'s parameters, on the topics of `ctx`'s instance.
    pub fn open(ctx: &Context, config: &MocaConfig) -> anyhow::Result<Self> {
        Ok(Self {
            cycle: ArmCycle::new(config, 1e-3)?,
            stiffness: config.arm.stiffness,
            state: ctx.latest_reader(ARM_STATE.0, ARM_STATE.1, ARM_STATE_STALE_NS)?,
            odometry: ctx.latest_reader(ODOMETRY.0, ODOMETRY.1, ODOMETRY_STALE_NS)?,
            followme: ctx.latest_reader(FOLLOWME.0, FOLLOWME.1, FOLLOWME_STALE_NS)?,
            primitive_topic: ctx.latest_reader(PRIMITIVE.0, PRIMITIVE.1, NEVER_STALE)?,
            trajectory_topic: ctx.latest_reader(TRAJECTORY.0, TRAJECTORY.1, NEVER_STALE)?,
            planner: ctx.latest_reader(PLANNER.0, PLANNER.1, PLANNER_STALE_NS)?,
            command: ctx.latest_writer(ARM_COMMAND.0, ARM_COMMAND.1)?,
            base_torque: ctx.latest_writer(BASE_TORQUE.0, BASE_TORQUE.1)?,
            status: ctx.latest_writer(ARM_STATUS.0, ARM_STATUS.1)?,
            primitive: None,
            trajectory: None,
            hold: None,
            visual_hold: None,
            law_failures: 0,
            safety_faults: 0,
        })
    }

    /// One cycle at `tick`. Allocates nothing.
    pub fn step(&mut self, tick: &Tick) {
        let now_ns = tick.deadline_ns;
        let now = crate::node::seconds(tick);
        // No fresh state, no command (the FCI's contract: a command answers a state).
        let Some(state) = self.state.read(now_ns).fresh().map(|s| s.msg) else {
            return;
        };
        let Some(odometry) = self.odometry.latest(now_ns).map(|s| s.msg) else {
            return;
        };
        if let Some(m) = self.primitive_topic.read_new() {
            self.primitive = crate::wire::trajectory_from_msg(m);
        }
        if let Some(m) = self.trajectory_topic.read_new() {
            self.trajectory = crate::wire::trajectory_from_msg(m);
        }
        // A stale or missing follow-me output: hold the pose in the base frame (haptic law).
        let fm = self.followme.read(now_ns).fresh().map(|s| s.msg);
        let mode = fm
            .and_then(|m| crate::wire::mode_from_code(m.mode))
            .unwrap_or(FollowMode::Haptic);
        if let Some(m) = fm {
            self.hold = crate::wire::target_of_pose7(&m.hold, TargetFrame::Base).or(self.hold);
            self.visual_hold = crate::wire::target_of_pose7(&m.visual_hold, TargetFrame::World).or(self.visual_hold);
        }
        let device_state = crate::wire::arm_state_of(&state);
        let Some(hold) = self.hold else {
            // The first cycle: where is the hand? Hold it there; send nothing this cycle.
            let probe = ArmCommandSource {
                target: target_at(&[0.0; 6], &[0.0; 6], TargetFrame::World),
                mode: ControlMode::Decoupled,
                gains: GainTargets {
                    stiffness: self.stiffness,
                    eta_base: 1.0,
                    eta_arm: 1.0,
                    nullspace_scale: 1.0,
                },
                base_reference: None,
            };
            let out = self.cycle.step(&device_state, &odometry, &probe).controller;
            let ee = ee_pose6(&out.ee_position, &out.ee_orientation);
            let base = in_base(&ee, &odometry.pose);
            self.hold = Some(target_at(&base, &[0.0; 6], TargetFrame::Base));
            self.visual_hold = Some(target_at(&ee, &[0.0; 6], TargetFrame::World));
            return;
        };
        let (control_mode, target) = mode_target(
            mode,
            now,
            &ModeTargets {
                trajectory: self.trajectory.as_ref(),
                primitive: self.primitive.as_ref(),
                hold,
                visual_hold: self.visual_hold.unwrap_or(hold),
            },
        );
        // The planner's base reference, carried forward from its stamp at its rate.
        let base_reference = self
            .planner
            .read(now_ns)
            .fresh()
            .filter(|s| mode == FollowMode::Visual && s.msg.reference_valid != 0)
            .map(|s| {
                let dt = now_ns.saturating_sub(s.msg.header.stamp_ns) as f64 * 1e-9;
                let (p, v) = (s.msg.base_pose, s.msg.base_velocity);
                BaseReference {
                    pose: [p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt],
                    velocity: v,
                }
            });
        let (eta, nullspace_scale) = fm.map_or(([1.0, 1.0], 1.0), |m| (m.eta, m.nullspace_scale));
        let source = ArmCommandSource {
            target,
            mode: control_mode,
            gains: GainTargets {
                stiffness: self.stiffness,
                eta_base: eta[0],
                eta_arm: eta[1],
                nullspace_scale,
            },
            base_reference,
        };
        let mut out = self.cycle.step(&device_state, &odometry, &source);
        let stamp = state.header.stamp_ns;
        self.command.publish(stamp, &mut out.command);
        self.base_torque.publish(stamp, &mut out.base_torque);
        let c = &out.controller;
        self.law_failures += u32::from(c.law_failed);
        self.safety_faults += u32::from(c.safety.fault);
        let mut status = ArmStatus {
            ee_pose: ee_pose6(&c.ee_position, &c.ee_orientation),
            ee_wrench: c.ee_wrench,
            tau: c.tau,
            target_position: target.position,
            target_frame: u32::from(target.frame == TargetFrame::Base),
            control_mode: u32::from(control_mode == ControlMode::WholeBody),
            law_failures: self.law_failures,
            safety_faults: self.safety_faults,
            ..ArmStatus::default()
        };
        self.status.publish(stamp, &mut status);
    }
}

/// The end effector's pose (x, y, z, roll, pitch, yaw) from a position and a quaternion
/// (x, y, z, w).
pub fn ee_pose6(position: &[f64; 3], orientation: &[f64; 4]) -> Pose6 {
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        orientation[3],
        orientation[0],
        orientation[1],
        orientation[2],
    ));
    let (r, p, y) = q.euler_angles();
    [position[0], position[1], position[2], r, p, y]
}

/// The arm process: the arm cycle at 1 kHz, half a period after the sim publishes the state.
pub fn run_process(opts: &NodeOptions) -> anyhow::Result<()> {
    let config = opts.config.clone();
    run_steps(
        opts,
        1000.0,
        Some(crate::node::phase::ARM),
        move |ctx| ArmProcess::open(ctx, &config),
        ArmProcess::step,
    )
}
