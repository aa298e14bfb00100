//! The follow-me process's 100 Hz step: the state machine of `moca_tasks::followme` and what
//! wires it to the robot: the partner from the vision estimate, the goal turned to face the
//! partner (and re-faced as they move), the hold targets on entering a mode, the manipulation
//! primitive's splines in the base frame, the hand's commands, the brake when visual guidance
//! ends, and where a lost partner is looked for again. The lockstep runner calls it in its
//! tick; it reads no clock and allocates nothing after construction.

use crate::node::{run_steps, NodeOptions};
use crate::topics::*;
use moca_hal::devices::GripState;
use moca_runtime::msg::{
    ArmState as ArmStateMsg, ArmStatus, BaseState, DevicesMsg, FollowMeMsg, HandCommand, HumanPose,
    Trajectory as TrajectoryMsg,
};
use moca_runtime::periodic::Tick;
use moca_runtime::topic::{Context, LatestReader, LatestWriter, TopicError};
use moca_tasks::control::arm::{ArmTarget, TargetFrame};
use moca_tasks::followme::{FollowMe, FollowMeConfig, FollowMeInput, FollowMeOutput, FollowMode};
use moca_tasks::planning::goal::Pose6;
use moca_tasks::planning::spline::{spline, Boundary};
use moca_tasks::planning::trajectory::Trajectory;
use moca_tasks::vision::tracker::PartnerState;
use moca_tasks::vision::HumanEstimate;
use nalgebra::{UnitQuaternion, Vector3};

/// The goal turns to face the partner again when they are this far (rad) off its heading:
/// the camera sees about +-30 degrees.
pub const REFACE_ANGLE: f64 = 0.15;
/// A lost partner is re-acquired among the people who appeared within this distance (m) of
/// the hand (the worker who stood at it and stepped back into the camera's view) or of where
/// they were last seen (the worker the camera lost while following them).
pub const REACQUIRE_RADIUS: f64 = 1.7;

/// A target at `pose` (x, y, z, roll, pitch, yaw) in `frame`, with a linear velocity and a
/// yaw rate.
pub fn target_at(pose: &Pose6, velocity: &[f64; 6], frame: TargetFrame) -> ArmTarget {
    let q = UnitQuaternion::from_euler_angles(pose[3], pose[4], pose[5]);
    let q = q.quaternion();
    ArmTarget {
        position: [pose[0], pose[1], pose[2]],
        orientation: [q.i, q.j, q.k, q.w],
        twist: [velocity[0], velocity[1], velocity[2], 0.0, 0.0, velocity[5]],
        frame,
    }
}

/// `pose` (world) in the base frame at `base`.
pub fn in_base(pose: &Pose6, base: &[f64; 3]) -> Pose6 {
    let (s, c) = base[2].sin_cos();
    let (dx, dy) = (pose[0] - base[0], pose[1] - base[1]);
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -base[2])
        * UnitQuaternion::from_euler_angles(pose[3], pose[4], pose[5]);
    let (r, p, y) = q.euler_angles();
    [c * dx + s * dy, -s * dx + c * dy, pose[2], r, p, y]
}

/// The primitive's path in the base frame: up, over to the carriage, down onto it.
fn place_trajectory(from: &Pose6, carriage: &[f64; 3], now: f64) -> Option<Trajectory> {
    let lift = 0.25;
    let mut up = *from;
    up[2] += lift;
    let mut side = up;
    side[0] = 0.1;
    side[1] = 0.45;
    let mut over = side;
    over[0] = carriage[0];
    over[1] = carriage[1];
    let mut down = over;
    down[2] = carriage[2] + 0.12;
    let mut t = Trajectory::default();
    spline(
        &[0.0, 2.0, 4.5, 7.0, 9.0],
        &[*from, up, side, over, down],
        &Boundary::default(),
        &mut t,
    )
    .ok()?;
    t.start_time = now;
    Some(t)
}

/// Back along the same way to `to`.
fn return_trajectory(from: &Pose6, to: &Pose6, now: f64) -> Option<Trajectory> {
    let mut up = *from;
    up[2] = to[2] + 0.25;
    let mut side = up;
    side[0] = 0.1;
    side[1] = 0.45;
    let mut above = *to;
    above[2] += 0.25;
    let mut t = Trajectory::default();
    spline(
        &[0.0, 2.0, 4.5, 7.0, 9.0],
        &[*from, up, side, above, *to],
        &Boundary::default(),
        &mut t,
    )
    .ok()?;
    t.start_time = now;
    Some(t)
}

/// What the step reads.
#[derive(Debug, Clone, Copy)]
pub struct FollowMeStepInput {
    /// Now (s, the trajectories' clock).
    pub now: f64,
    /// The vision task's latest estimate.
    pub estimate: Option<HumanEstimate>,
    /// Whether a partner was ever chosen (a lost one is then searched for again).
    pub partner_known: bool,
    /// The end effector's pose in the world (x, y, z, roll, pitch, yaw).
    pub ee: Pose6,
    /// The norm of the estimated end-effector force (N).
    pub ee_force: f64,
    /// The arm's joint speeds (rad/s).
    pub joint_speeds: [f64; 7],
    /// The base's pose (odometry: x, y, yaw).
    pub base_pose: [f64; 3],
    /// The base's planar speed and yaw rate (m/s, rad/s).
    pub base_speed: [f64; 2],
    /// The button on the hand.
    pub button: bool,
    /// The hand.
    pub gripper: GripState,
}

/// What the step decided, beyond the mode, the goal and the targets (see the accessors).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FollowMeStepOutput {
    /// The mode changed.
    pub mode_changed: bool,
    /// Visual guidance began: the planner drops the last phase's trajectory.
    pub entered_visual: bool,
    /// Close (true) or open (false) the hand.
    pub hand: Option<bool>,
    /// A new goal (the end effector's x, y, z).
    pub new_goal: Option<[f64; 3]>,
    /// The goal was turned to face the partner again.
    pub refaced: bool,
    /// Visual guidance ended: the base stops at its deceleration limit.
    pub brake: bool,
    /// Release the partner; the next one must appear near this point (x, y) within
    /// [`REACQUIRE_RADIUS`].
    pub release_near: Option<[f64; 2]>,
}

/// The follow-me process's state.
pub struct FollowMeNode {
    machine: FollowMe,
    cfg: FollowMeConfig,
    carriage: [f64; 3],
    out: FollowMeOutput,
    goal: Option<Pose6>,
    primitive: Option<Trajectory>,
    start_posture: Pose6,
    hold: ArmTarget,
    visual_hold: ArmTarget,
    last_seen: Option<[f64; 2]>,
    search_at_hand: bool,
    goals: u32,
    refaces: u32,
    stepped: bool,
}

impl FollowMeNode {
    /// With the machine's parameters and the carriage's place on the base (x, y, z).
    pub fn new(cfg: FollowMeConfig, carriage: [f64; 3]) -> Self {
        let mut machine = FollowMe::new(cfg);
        // The output before the first real step: what the machine makes of nothing sensed.
        let out = machine.step(&FollowMeInput::default());
        let hold = target_at(&[0.0; 6], &[0.0; 6], TargetFrame::Base);
        Self {
            machine,
            cfg,
            carriage,
            out,
            goal: None,
            primitive: None,
            start_posture: [0.0; 6],
            hold,
            visual_hold: hold,
            last_seen: None,
            search_at_hand: true,
            goals: 0,
            refaces: 0,
            stepped: false,
        }
    }

    /// The arm's start posture from its first cycle: the end effector at `ee` (world) on a
    /// base at `base_pose`; the first hold, and where the primitive returns.
    pub fn set_start(&mut self, ee: &Pose6, base_pose: &[f64; 3]) {
        self.start_posture = in_base(ee, base_pose);
        self.hold = target_at(&self.start_posture, &[0.0; 6], TargetFrame::Base);
        self.visual_hold = target_at(ee, &[0.0; 6], TargetFrame::World);
    }

    /// A vision estimate arrived: where the partner was last seen.
    pub fn observe(&mut self, estimate: &HumanEstimate) {
        if estimate.state == PartnerState::Tracked {
            self.last_seen = estimate.position.map(|p| [p[0], p[1]]).or(self.last_seen);
        }
    }

    /// The machine's latest output (mode, weights, hold flag).
    pub fn output(&self) -> &FollowMeOutput {
        &self.out
    }

    /// What the machine decided, once it has stepped: the mode, the goal and the counts of
    /// goals sent and re-faced.
    pub fn view(&self) -> Option<crate::run_record::FollowMeView> {
        self.stepped.then_some(crate::run_record::FollowMeView {
            mode: self.out.mode,
            goal: self.goal,
            goals: self.goals,
            refaces: self.refaces,
        })
    }

    /// The end-effector goal of visual guidance (x, y, z, roll, pitch, yaw), if any.
    pub fn goal(&self) -> Option<Pose6> {
        self.goal
    }

    /// The primitive's trajectory (base frame), if one runs.
    pub fn primitive(&self) -> Option<&Trajectory> {
        self.primitive.as_ref()
    }

    /// The held pose in the base frame (haptic guidance, the primitive's holds).
    pub fn hold(&self) -> ArmTarget {
        self.hold
    }

    /// The held pose in the world (visual guidance with no trajectory yet).
    pub fn visual_hold(&self) -> ArmTarget {
        self.visual_hold
    }

    /// One step (100 Hz).
    pub fn step(&mut self, input: &FollowMeStepInput) -> FollowMeStepOutput {
        let mut step = FollowMeStepOutput::default();
        let now = input.now;
        let ee = input.ee;
        // Coasting (a frame or two without the partner) still counts; lost does not.
        let tracked = input
            .estimate
            .filter(|e| matches!(e.state, PartnerState::Tracked | PartnerState::Coasting))
            .and_then(|e| e.position);
        let primitive_done = self
            .primitive
            .as_ref()
            .and_then(|t| t.sample(now))
            .is_some_and(|s| s.finished);
        let fm = self.machine.step(&FollowMeInput {
            partner: tracked,
            ee_position: [ee[0], ee[1], ee[2]],
            joint_speeds: input.joint_speeds,
            base_speed: input.base_speed,
            button: input.button,
            hand_closed: matches!(input.gripper, GripState::Holding | GripState::ClosedEmpty),
            hand_open: input.gripper == GripState::Open,
            ee_force: input.ee_force,
            trajectory_done: primitive_done,
        });
        if fm.mode != self.out.mode {
            step.mode_changed = true;
            step.entered_visual = fm.mode == FollowMode::Visual;
            // Entering a holding mode: hold where the hand is, in the base frame.
            self.hold = target_at(&in_base(&ee, &input.base_pose), &[0.0; 6], TargetFrame::Base);
            self.visual_hold = target_at(&ee, &[0.0; 6], TargetFrame::World);
        }
        step.hand = fm.hand;
        if fm.start_place {
            self.primitive = place_trajectory(&in_base(&ee, &input.base_pose), &self.carriage, now);
        }
        if fm.start_return {
            self.primitive = return_trajectory(&in_base(&ee, &input.base_pose), &self.start_posture, now);
        }
        // Face the partner at the goal (the camera must keep them in view): the base's yaw
        // toward them, the end effector keeping its yaw relative to the base. The position
        // changes only past delta_goal (the machine's rule); the yaw also when the partner has
        // moved out of the middle of the camera's view.
        let facing = |g: &[f64; 3], p: &[f64; 3]| (p[1] - g[1]).atan2(p[0] - g[0]) + (ee[5] - input.base_pose[2]);
        if let Some(g) = fm.new_goal {
            let yaw = facing(&g, &tracked.unwrap_or(g));
            self.goal = Some([g[0], g[1], g[2], ee[3], ee[4], yaw]);
            step.new_goal = Some(g);
            self.goals += 1;
        } else if let (FollowMode::Visual, Some(p), Some(g)) = (fm.mode, tracked, self.goal.as_mut()) {
            let yaw = facing(&[g[0], g[1], g[2]], &p);
            let off = (yaw - g[5] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            if off.abs() > REFACE_ANGLE {
                g[5] = yaw;
                step.refaced = true;
                self.refaces += 1;
            }
        }
        // Where a lost partner will be looked for: at the hand if they went there (the
        // interaction zone, the primitive), else where they were last seen (the camera lost
        // them while following).
        if self.out.mode == FollowMode::Visual && fm.mode == FollowMode::Haptic {
            // Visual guidance ended: the robot stops where it is before the partner guides it.
            step.brake = true;
            self.search_at_hand = self
                .last_seen
                .is_none_or(|p| (p[0] - ee[0]).hypot(p[1] - ee[1]) <= self.cfg.delta_human + 0.3);
        } else if matches!(fm.mode, FollowMode::Manipulation(_)) {
            self.search_at_hand = true;
        }
        // In haptic guidance a lost partner is searched for again: the next person to appear
        // near there (the worker stepping back from the hand or out from where they were
        // hidden, not a bystander walking up from farther off) is them.
        let searching = input
            .estimate
            .is_some_and(|e| matches!(e.state, PartnerState::Lost | PartnerState::Searching));
        if fm.mode == FollowMode::Haptic && input.partner_known && searching {
            step.release_near = Some(match (self.search_at_hand, self.last_seen) {
                (false, Some(p)) => p,
                _ => [ee[0], ee[1]],
            });
        }
        self.out = fm;
        self.stepped = true;
        step
    }
}

struct FollowMeProcess {
    node: FollowMeNode,
    arm_status: LatestReader<ArmStatus>,
    arm_state: LatestReader<ArmStateMsg>,
    odometry: LatestReader<BaseState>,
    devices: LatestReader<DevicesMsg>,
    human: LatestReader<HumanPose>,
    output: LatestWriter<FollowMeMsg>,
    primitive_topic: LatestWriter<TrajectoryMsg>,
    hand: LatestWriter<HandCommand>,
    msg: FollowMeMsg,
    primitive_msg: Box<TrajectoryMsg>,
    primitive_start: f64,
    estimate: Option<HumanEstimate>,
    partner_known: bool,
    started: bool,
}

impl FollowMeProcess {
    fn step(&mut self, tick: &Tick) {
        let now_ns = tick.deadline_ns;
        let now = crate::node::seconds(tick);
        // The machine waits for the arm: its first pose is the first hold.
        let Some(arm) = self.arm_status.read(now_ns).fresh().map(|s| s.msg) else {
            return;
        };
        let (Some(state), Some(odometry)) = (
            self.arm_state.latest(now_ns).map(|s| s.msg),
            self.odometry.latest(now_ns).map(|s| s.msg),
        ) else {
            return;
        };
        if !self.started {
            self.node.set_start(&arm.ee_pose, &odometry.pose);
            self.started = true;
        }
        if let Some(h) = self.human.read_new().and_then(crate::wire::estimate_of) {
            self.node.observe(&h);
            self.partner_known |= h.partner_id != 0;
            self.estimate = Some(h);
        }
        let devices = self.devices.latest(now_ns).map(|s| s.msg).unwrap_or_default();
        let w = arm.ee_wrench;
        let t = odometry.twist;
        let step = self.node.step(&FollowMeStepInput {
            now,
            estimate: self.estimate,
            partner_known: self.partner_known,
            ee: arm.ee_pose,
            ee_force: (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt(),
            joint_speeds: state.dq,
            base_pose: odometry.pose,
            base_speed: [t[0].hypot(t[1]), t[2]],
            button: devices.button != 0,
            gripper: crate::wire::grip_from_code(devices.gripper).unwrap_or_default(),
        });
        if let Some(close) = step.hand {
            let mut h = HandCommand {
                close: u32::from(close),
                ..HandCommand::default()
            };
            self.hand.publish(now_ns, &mut h);
        }
        if let Some(p) = self.node.primitive().filter(|p| p.start_time != self.primitive_start) {
            self.primitive_start = p.start_time;
            crate::wire::trajectory_to_msg(p, 0, &mut self.primitive_msg);
            self.primitive_topic.publish(now_ns, &mut self.primitive_msg);
        }
        let out = self.node.output();
        let m = &mut self.msg;
        m.mode = crate::wire::mode_code(out.mode);
        m.has_goal = u32::from(self.node.goal().is_some());
        m.goal = self.node.goal().unwrap_or([0.0; 6]);
        m.eta = out.eta;
        m.nullspace_scale = out.nullspace_scale;
        m.hold = crate::wire::pose7_of(&self.node.hold());
        m.visual_hold = crate::wire::pose7_of(&self.node.visual_hold());
        m.release = u32::from(step.release_near.is_some());
        m.release_near = step.release_near.unwrap_or([0.0; 2]);
        m.brakes += u32::from(step.brake);
        m.visual_phases += u32::from(step.entered_visual);
        (m.goals, m.refaces) = (self.node.goals, self.node.refaces);
        self.output.publish(now_ns, m);
    }
}

/// The follow-me process: the machine at 100 Hz once the arm reports its pose.
pub fn run_process(opts: &NodeOptions) -> anyhow::Result<()> {
    opts.config.followme.validate()?;
    let node = FollowMeNode::new(opts.config.followme, opts.scenario.carriage);
    let setup = move |ctx: &Context| -> Result<FollowMeProcess, TopicError> {
        Ok(FollowMeProcess {
            node,
            arm_status: ctx.latest_reader(ARM_STATUS.0, ARM_STATUS.1, ARM_STATUS_STALE_NS)?,
            arm_state: ctx.latest_reader(ARM_STATE.0, ARM_STATE.1, NEVER_STALE)?,
            odometry: ctx.latest_reader(ODOMETRY.0, ODOMETRY.1, NEVER_STALE)?,
            devices: ctx.latest_reader(DEVICES.0, DEVICES.1, NEVER_STALE)?,
            human: ctx.latest_reader(HUMAN.0, HUMAN.1, NEVER_STALE)?,
            output: ctx.latest_writer(FOLLOWME.0, FOLLOWME.1)?,
            primitive_topic: ctx.latest_writer(PRIMITIVE.0, PRIMITIVE.1)?,
            hand: ctx.latest_writer(HAND.0, HAND.1)?,
            msg: FollowMeMsg::default(),
            primitive_msg: Box::default(),
            primitive_start: f64::NAN,
            estimate: None,
            partner_known: false,
            started: false,
        })
    };
    run_steps(opts, 100.0, None, setup, FollowMeProcess::step)
}
