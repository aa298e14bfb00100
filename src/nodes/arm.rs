//! The arm node, 1 kHz, paced by the arm: on each state of its device, the target the
//! follow-me mode asks for (the planner's trajectory in the world, the primitive's in the base
//! frame, a hold), the whole-body model, the law and its torque safety, the torque back to the
//! device; the torque on the base's virtual joints for the base node; the hand's requests
//! passed to the hand.
//!
//! The node's own logic: the first state only tells where the hand is (it is held there and
//! nothing is sent, as the FCI's first callback would); the planner's base reference, which
//! comes at 100 Hz, is carried forward from its stamp at its rate; a missing or stale follow-me
//! output holds the pose in the base frame with the decoupled law. So does stale odometry (the
//! whole-body law cannot tell where the base is or how it moves), and so does a stale planner
//! in visual guidance (its trajectory and base reference are no longer kept): the hand is held
//! where it is on the base, and the base gets no whole-body torque.

use super::localization::MapOdometry;
use super::{devices::Devices, wire, Edge, Node, Read};
use crate::config::MocaConfig;
use crate::graph;
use anyhow::Result;
use moca_hal::devices::{Arm, GripState, Gripper, HalError};
use moca_model::config::{MobileBaseConfig, DEFAULT_MOBILE_BASE, PANDA_URDF};
use moca_model::Model;
use moca_msgs::{
    ArmState, ArmStatus, BaseVirtualTorque, FollowMeMsg, HandCommand, Odometry, PlannerStatus,
    Trajectory as TrajectoryMsg,
};
use moca_runtime::port::{Bus, LatestRead, LatestWrite, QueueReceive};
use moca_tasks::control::arm::{
    ArmController, ArmInput, ArmTarget, BaseReference, ControlMode, GainTargets, TargetFrame,
};
use moca_tasks::followme::{mode_target, FollowMode, ModeTargets};
use moca_tasks::planning::goal::in_base_frame;
use moca_tasks::planning::trajectory::Trajectory;

/// What the arm node reads each cycle.
#[derive(Debug, Clone, Default)]
pub struct ArmIn {
    /// The arm's new state.
    pub state: ArmState,
    /// The base's latest odometry, if any, its pose on the map ...
    pub odometry: Option<Odometry>,
    /// ... and whether it is stale.
    pub odometry_stale: bool,
    /// The follow-me machine's output, when fresh.
    pub followme: Option<FollowMeMsg>,
    /// The planner's status, when fresh.
    pub planner: Option<PlannerStatus>,
    /// The planner's newest trajectory ...
    pub trajectory: Box<TrajectoryMsg>,
    /// ... which arrived this cycle.
    pub new_trajectory: bool,
    /// The primitive's newest trajectory ...
    pub primitive: Box<TrajectoryMsg>,
    /// ... which arrived this cycle.
    pub new_primitive: bool,
    /// A request to the hand that arrived this cycle: close (true) or open.
    pub hand: Option<bool>,
    /// The hand's state, as its device reports it.
    pub gripper: Option<GripState>,
}

/// What the arm node decides each cycle.
#[derive(Debug, Clone, Default)]
pub struct ArmOut {
    /// The torque for the arm (the safety stage's safe command on the first state, or before
    /// the first odometry).
    pub torque: Option<[f64; 7]>,
    /// Close (true) or open the hand.
    pub hand: Option<bool>,
    /// What the cycle computed.
    pub status: Option<ArmStatus>,
    /// The torque on the base's virtual joints.
    pub base_torque: Option<BaseVirtualTorque>,
}

/// The arm node.
pub struct ArmNode {
    controller: ArmController,
    stiffness: [f64; 6],
    primitive: Option<Trajectory>,
    trajectory: Option<Trajectory>,
    /// The hold of the last follow-me output (or of the first state's pose).
    hold: Option<ArmTarget>,
    visual_hold: Option<ArmTarget>,
    /// The hand's pose on the base where a stale input found it, held until the input is back.
    degraded_hold: Option<ArmTarget>,
    /// The end effector's pose in the world at the last cycle.
    last_ee: Option<[f64; 6]>,
    law_failures: u32,
    safety_faults: u32,
}

/// The project's Panda on its mobile base: the whole body the controller models.
pub fn whole_body_model() -> Result<Model> {
    let arm = Model::from_urdf_str(PANDA_URDF)?;
    let base = MobileBaseConfig::parse(DEFAULT_MOBILE_BASE)?.mobile_base();
    Ok(arm.on_mobile_base(&base)?)
}

impl ArmNode {
    /// With `config`'s parameters, at 1 kHz.
    pub fn new(config: &MocaConfig) -> Result<Self> {
        let period = 1.0 / graph::ARM.rate_hz;
        Ok(Self {
            controller: ArmController::new(whole_body_model()?, config.arm.clone(), &config.base.whole_body, period)?,
            stiffness: config.arm.stiffness,
            primitive: None,
            trajectory: None,
            hold: None,
            visual_hold: None,
            degraded_hold: None,
            last_ee: None,
            law_failures: 0,
            safety_faults: 0,
        })
    }

    /// The controller's input for `state` on the base of `odometry`.
    fn input(
        state: &ArmState,
        odometry: &Odometry,
        target: ArmTarget,
        mode: ControlMode,
        gains: GainTargets,
        base_reference: Option<BaseReference>,
    ) -> ArmInput {
        let (s, c) = odometry.pose[2].sin_cos();
        let t = odometry.twist;
        ArmInput {
            q: state.q,
            dq: state.dq,
            tau_ext: state.tau_ext_hat_filtered,
            base_pose: odometry.pose,
            base_velocity: [c * t[0] - s * t[1], s * t[0] + c * t[1], t[2]],
            target,
            mode,
            gains,
            base_reference,
        }
    }
}

impl Node for ArmNode {
    type Input = ArmIn;
    type Output = ArmOut;

    fn step(&mut self, now_ns: u64, input: &ArmIn, out: &mut ArmOut) {
        *out = ArmOut {
            hand: input.hand,
            ..ArmOut::default()
        };
        let state = &input.state;
        // The arm's device wants every state answered (the Panda stops after 20 missed): with
        // no state of the base yet, the safe command.
        let Some(odometry) = input.odometry else {
            out.torque = Some(self.controller.safe_command(&state.dq));
            return;
        };
        let now = super::seconds(now_ns);
        if input.new_primitive {
            self.primitive = wire::trajectory_from_msg(&input.primitive);
        }
        if input.new_trajectory {
            self.trajectory = wire::trajectory_from_msg(&input.trajectory);
        }
        let fm = input.followme;
        let mode = fm
            .and_then(|m| FollowMode::from_code(m.mode))
            .unwrap_or(FollowMode::Haptic);
        if let Some(m) = fm {
            self.hold = wire::target_of_pose7(&m.hold, TargetFrame::Base).or(self.hold);
            self.visual_hold = wire::target_of_pose7(&m.visual_hold, TargetFrame::World).or(self.visual_hold);
        }
        let gains = |eta: [f64; 2], nullspace_scale| GainTargets {
            stiffness: self.stiffness,
            eta_base: eta[0],
            eta_arm: eta[1],
            nullspace_scale,
        };
        let Some(hold) = self.hold else {
            // The first state: where is the hand? Hold it there; the safe command this cycle.
            let probe = ArmTarget::at(&[0.0; 6], &[0.0; 6], TargetFrame::World);
            let c = self.controller.step(&Self::input(
                state,
                &odometry,
                probe,
                ControlMode::Decoupled,
                gains([1.0; 2], 1.0),
                None,
            ));
            let ee = c.ee_pose();
            self.hold = Some(ArmTarget::at(
                &in_base_frame(&ee, &odometry.pose),
                &[0.0; 6],
                TargetFrame::Base,
            ));
            self.visual_hold = Some(ArmTarget::at(&ee, &[0.0; 6], TargetFrame::World));
            self.last_ee = Some(ee);
            out.torque = Some(self.controller.safe_command(&state.dq));
            return;
        };
        let degraded = input.odometry_stale || (mode.follows_plan() && input.planner.is_none());
        if !degraded {
            self.degraded_hold = None;
        } else if self.degraded_hold.is_none() {
            let ee = self.last_ee.map_or(hold, |ee| {
                ArmTarget::at(&in_base_frame(&ee, &odometry.pose), &[0.0; 6], TargetFrame::Base)
            });
            self.degraded_hold = Some(ee);
        }
        let (control_mode, target) = match self.degraded_hold {
            Some(h) => (ControlMode::Decoupled, h),
            None => mode_target(
                mode,
                now,
                &ModeTargets {
                    trajectory: self.trajectory.as_ref(),
                    primitive: self.primitive.as_ref(),
                    hold,
                    visual_hold: self.visual_hold.unwrap_or(hold),
                },
            ),
        };
        // The planner's base reference, carried forward from its stamp at its rate.
        let base_reference = input
            .planner
            .filter(|p| mode.follows_plan() && p.reference_valid != 0)
            .map(|p| {
                let dt = now_ns.saturating_sub(p.header.stamp_ns) as f64 * 1e-9;
                let (pose, v) = (p.base_pose, p.base_velocity);
                BaseReference {
                    pose: [pose[0] + v[0] * dt, pose[1] + v[1] * dt, pose[2] + v[2] * dt],
                    velocity: v,
                }
            });
        let (eta, nullspace_scale) = fm.map_or(([1.0, 1.0], 1.0), |m| (m.eta, m.nullspace_scale));
        let c = self.controller.step(&Self::input(
            state,
            &odometry,
            target,
            control_mode,
            gains(eta, nullspace_scale),
            base_reference,
        ));
        self.last_ee = Some(c.ee_pose());
        self.law_failures += u32::from(c.law_failed);
        self.safety_faults += u32::from(c.safety.fault || c.safety.limit_violated);
        out.torque = Some(c.tau);
        out.base_torque = Some(BaseVirtualTorque {
            tau: c.base_torque,
            active: u32::from(control_mode == ControlMode::WholeBody),
            ..BaseVirtualTorque::default()
        });
        out.status = Some(ArmStatus {
            ee_pose: c.ee_pose(),
            ee_wrench: c.ee_wrench,
            tau: c.tau,
            target_position: target.position,
            target_frame: u32::from(target.frame == TargetFrame::Base),
            control_mode: u32::from(control_mode == ControlMode::WholeBody),
            law_failures: self.law_failures,
            safety_faults: self.safety_faults,
            gripper: input.gripper.map_or(u32::MAX, GripState::code),
            ..ArmStatus::default()
        });
    }
}

/// The arm node's edge: the arm and the hand, and its topics.
pub struct ArmEdge<B: Bus> {
    arm: Box<dyn Arm>,
    gripper: Box<dyn Gripper>,
    odometry: MapOdometry<B>,
    followme: B::Reader<FollowMeMsg>,
    planner: B::Reader<PlannerStatus>,
    trajectory: B::Receiver<TrajectoryMsg>,
    primitive: B::Receiver<TrajectoryMsg>,
    hand: B::Receiver<HandCommand>,
    state_out: B::Writer<ArmState>,
    status: B::Writer<ArmStatus>,
    base_torque: B::Writer<BaseVirtualTorque>,
    state_stamp_ns: u64,
    /// Reads that found no state, and device errors, since start.
    pub counts: ArmDeviceCounts,
}

/// What went wrong with the arm node's devices, counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ArmDeviceCounts {
    /// Reads that timed out (no state within the device's timeout).
    pub timeouts: u64,
    /// Reads after the arm's data ended (a replay).
    pub ended: u64,
    /// Commands the arm refused.
    pub refused: u64,
    /// Queue messages the edge could not receive.
    pub receive_errors: u64,
}

impl<B: Bus + 'static> ArmEdge<B> {
    /// On `devices.bus`, with the arm and hand the config names.
    pub fn open(devices: &Devices<B>) -> Result<Self> {
        let bus = devices.bus;
        Ok(Self {
            arm: devices.arm()?,
            gripper: devices.gripper()?,
            odometry: MapOdometry::open(bus, devices.config)?,
            followme: bus.reader(&graph::FOLLOWME_STATE)?,
            planner: bus.reader(&graph::PLANNER_STATUS)?,
            trajectory: bus.receiver(&graph::TRAJECTORY)?,
            primitive: bus.receiver(&graph::PRIMITIVE)?,
            hand: bus.receiver(&graph::HAND)?,
            state_out: bus.writer(&graph::ARM_STATE)?,
            status: bus.writer(&graph::ARM_STATUS)?,
            base_torque: bus.writer(&graph::BASE_TORQUE)?,
            state_stamp_ns: 0,
            counts: ArmDeviceCounts::default(),
        })
    }
}

/// The newest message of a queue into `slot` (the older ones this cycle are superseded);
/// whether there was one. Counts what could not be received.
fn newest<T: moca_msgs::Message, R: QueueReceive<T>>(rx: &mut R, slot: &mut T, errors: &mut u64) -> bool {
    let mut any = false;
    loop {
        match rx.receive() {
            Ok(Some(m)) => {
                *slot = m;
                any = true;
            }
            Ok(None) => return any,
            Err(_) => {
                *errors += 1;
                return any;
            }
        }
    }
}

impl<B: Bus> Edge for ArmEdge<B> {
    type Input = ArmIn;
    type Output = ArmOut;

    fn read(&mut self, _now_ns: u64, input: &mut ArmIn) -> Read {
        let state = match self.arm.read_state() {
            Ok(s) => s,
            Err(HalError::Timeout { .. }) => {
                self.counts.timeouts += 1;
                return Read::Idle;
            }
            Err(HalError::Ended { .. }) => {
                self.counts.ended += 1;
                return Read::Idle;
            }
            Err(e) => return Read::Failed(e),
        };
        let now_ns = state.header.stamp_ns;
        self.state_stamp_ns = now_ns;
        let mut published = state;
        self.state_out.publish(now_ns, &mut published);
        input.state = state;
        let (odometry, fresh) = self.odometry.read(now_ns);
        input.odometry = odometry;
        input.odometry_stale = !fresh;
        input.followme = self.followme.read(now_ns).fresh().map(|s| s.msg);
        input.planner = self.planner.read(now_ns).fresh().map(|s| s.msg);
        let errors = &mut self.counts.receive_errors;
        input.new_trajectory = newest(&mut self.trajectory, &mut *input.trajectory, errors);
        input.new_primitive = newest(&mut self.primitive, &mut *input.primitive, errors);
        input.hand = None;
        while let Ok(Some(h)) = self.hand.receive() {
            input.hand = Some(h.close != 0);
        }
        input.gripper = self.gripper.state().ok();
        Read::Released(now_ns)
    }

    fn write(&mut self, _now_ns: u64, out: &ArmOut) {
        let stamp = self.state_stamp_ns;
        if let Some(tau) = &out.torque {
            if self.arm.write_torque(tau).is_err() {
                self.counts.refused += 1;
            }
        }
        match out.hand {
            Some(true) => self.counts.refused += u64::from(self.gripper.close().is_err()),
            Some(false) => self.counts.refused += u64::from(self.gripper.open().is_err()),
            None => {}
        }
        if let Some(mut m) = out.base_torque {
            self.base_torque.publish(stamp, &mut m);
        }
        if let Some(mut m) = out.status {
            self.status.publish(stamp, &mut m);
        }
    }
}
