//! The follow-me node, 100 Hz: the follow-me task (`moca_tasks::followme`) on the arm's
//! status, the odometry, the vision's estimate, the button and the hand; its state out for the
//! arm, the planner and the vision, its one-shot decisions as events (a brake, a visual phase
//! begun, a goal sent or re-faced), the hand's requests, the primitive's trajectories. It owns
//! the button on the hand. It waits for the arm: the arm's first pose is its first hold. A
//! stale estimate is a lost partner (the vision stopped, or its camera did); a stale planner
//! status ends visual guidance (see the machine).

use super::localization::MapOdometry;
use super::{devices::Devices, wire, Edge, Node, Read};
use crate::config::MocaConfig;
use crate::graph;
use anyhow::Result;
use moca_hal::devices::{Button, GripState};
use moca_msgs::{
    followme_event, ArmState, ArmStatus, FollowMeEvent, FollowMeMsg, HandCommand, HumanPose, Odometry, PlannerStatus,
    Trajectory as TrajectoryMsg,
};
use moca_runtime::port::{Bus, Input, LatestRead, LatestWrite, QueueSend};
use moca_tasks::followme::{FollowMeTask, FollowMeTaskInput};
use moca_tasks::vision::tracker::PartnerState;
use moca_tasks::vision::HumanEstimate;

/// What the follow-me node reads each step.
#[derive(Debug, Clone, Default)]
pub struct FollowMeIn {
    /// The arm's status, when fresh.
    pub arm: Option<ArmStatus>,
    /// The arm's state (its joint speeds), when fresh.
    pub arm_state: Option<ArmState>,
    /// The base's odometry, its pose on the map, when fresh.
    pub odometry: Option<Odometry>,
    /// The localization's uncertainty of the base's position (m), when it runs.
    pub base_position_sigma: Option<f64>,
    /// The vision's estimate, when a new one arrived.
    pub estimate: Option<HumanEstimate>,
    /// The vision's estimate is stale: the partner is lost.
    pub estimate_stale: bool,
    /// The planner's status is fresh.
    pub planner_up: bool,
    /// The button on the hand.
    pub button: bool,
}

/// The most events one step sends: a brake, a visual phase, a goal, a re-facing.
pub const MAX_EVENTS: usize = 4;

/// What the follow-me node decides each step.
#[derive(Debug, Clone, Default)]
pub struct FollowMeOut {
    /// Its state, once it has stepped.
    pub state: Option<FollowMeMsg>,
    /// Its one-shot decisions, `events_len` of them.
    pub events: [FollowMeEvent; MAX_EVENTS],
    /// See `events`.
    pub events_len: usize,
    /// Close (true) or open the hand.
    pub hand: Option<bool>,
    /// A primitive's trajectory starts: this one ...
    pub primitive: Box<TrajectoryMsg>,
    /// ... when true.
    pub new_primitive: bool,
}

impl FollowMeOut {
    fn event(&mut self, kind: u32, goal: [f64; 6]) {
        if let Some(e) = self.events.get_mut(self.events_len) {
            *e = FollowMeEvent {
                kind,
                goal,
                ..FollowMeEvent::default()
            };
            self.events_len += 1;
        }
    }
}

/// The follow-me node.
pub struct FollowMeNode {
    task: FollowMeTask,
    estimate: Option<HumanEstimate>,
    started: bool,
}

impl FollowMeNode {
    /// With `config`'s parameters and the carriage at `carriage` on the base (x, y, z).
    pub fn new(config: &MocaConfig, carriage: [f64; 3]) -> Result<Self> {
        config.followme.validate()?;
        Ok(Self {
            task: FollowMeTask::new(config.followme, carriage, config.base.monitor.footprint),
            estimate: None,
            started: false,
        })
    }
}

impl Node for FollowMeNode {
    type Input = FollowMeIn;
    type Output = FollowMeOut;

    fn step(&mut self, now_ns: u64, input: &FollowMeIn, out: &mut FollowMeOut) {
        out.events_len = 0;
        out.hand = None;
        out.new_primitive = false;
        // The machine waits for the arm: its first pose is the first hold.
        let (Some(arm), Some(_), Some(odometry)) = (input.arm, input.arm_state, input.odometry) else {
            return;
        };
        if !self.started {
            self.task.set_start(&arm.ee_pose, &odometry.pose);
            self.started = true;
        }
        if let Some(e) = input.estimate {
            self.task.observe(&e);
            self.estimate = Some(e);
        } else if input.estimate_stale {
            self.estimate = self.estimate.map(|e| HumanEstimate {
                state: PartnerState::Lost,
                position: None,
                ..e
            });
        }
        let gripper = GripState::from_code(arm.gripper);
        let w = arm.ee_wrench;
        let t = odometry.twist;
        let step = self.task.step(&FollowMeTaskInput {
            now: super::seconds(now_ns),
            estimate: self.estimate,
            ee: arm.ee_pose,
            ee_force: (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt(),
            base_pose: odometry.pose,
            base_speed: [t[0].hypot(t[1]), t[2]],
            base_velocity: {
                let (s, c) = odometry.pose[2].sin_cos();
                [c * t[0] - s * t[1], s * t[0] + c * t[1]]
            },
            base_position_sigma: input.base_position_sigma,
            button: input.button,
            hand_closed: gripper.is_some_and(GripState::closed),
            hand_open: gripper == Some(GripState::Open),
            planner_up: input.planner_up,
            vision_up: !input.estimate_stale,
        });
        out.hand = step.hand;
        if step.new_primitive {
            wire::trajectory_to_msg(self.task.primitive(), &mut out.primitive);
            out.new_primitive = true;
        }
        let goal = self.task.goal();
        if step.brake {
            out.event(followme_event::BRAKE, [0.0; 6]);
        }
        if step.entered_visual {
            out.event(followme_event::VISUAL_BEGUN, [0.0; 6]);
        }
        if let (true, Some(g)) = (step.new_goal, goal) {
            out.event(followme_event::NEW_GOAL, g);
        }
        if let (true, Some(g)) = (step.refaced, goal) {
            out.event(followme_event::REFACED, g);
        }
        let m = self.task.output();
        let separation = self.task.separation();
        out.state = Some(FollowMeMsg {
            mode: m.mode.code(),
            has_goal: u32::from(goal.is_some()),
            goal: goal.unwrap_or([0.0; 6]),
            eta: m.eta,
            nullspace_scale: m.nullspace_scale,
            hold: wire::pose7_of(&self.task.hold()),
            visual_hold: wire::pose7_of(&self.task.visual_hold()),
            release: u32::from(step.release_near.is_some()),
            release_near: step.release_near.unwrap_or([0.0; 2]),
            separation: separation.separation,
            protective_separation: separation.protective,
            approach_limit: separation.approach_limit,
            approach_toward: separation.partner,
            ..FollowMeMsg::default()
        });
    }
}

/// The follow-me node's edge: the button, and its topics.
pub struct FollowMeEdge<B: Bus> {
    button: Box<dyn Button>,
    arm_status: B::Reader<ArmStatus>,
    arm_state: B::Reader<ArmState>,
    odometry: MapOdometry<B>,
    human: B::Reader<HumanPose>,
    planner: B::Reader<PlannerStatus>,
    state_out: B::Writer<FollowMeMsg>,
    events_out: B::Sender<FollowMeEvent>,
    hand_out: B::Sender<HandCommand>,
    primitive_out: B::Sender<TrajectoryMsg>,
    primitive: Box<TrajectoryMsg>,
    /// Device and send errors, and estimates refused as malformed, since start.
    pub errors: u64,
}

impl<B: Bus + 'static> FollowMeEdge<B> {
    /// On `devices.bus`, with the button the config names.
    pub fn open(devices: &Devices<B>) -> Result<Self> {
        let bus = devices.bus;
        Ok(Self {
            button: devices.button()?,
            arm_status: bus.reader(&graph::ARM_STATUS)?,
            arm_state: bus.reader(&graph::ARM_STATE)?,
            odometry: MapOdometry::open(bus, devices.config)?,
            human: bus.reader(&graph::HUMAN)?,
            planner: bus.reader(&graph::PLANNER_STATUS)?,
            state_out: bus.writer(&graph::FOLLOWME_STATE)?,
            events_out: bus.sender(&graph::FOLLOWME_EVENTS)?,
            hand_out: bus.sender(&graph::HAND)?,
            primitive_out: bus.sender(&graph::PRIMITIVE)?,
            primitive: Box::default(),
            errors: 0,
        })
    }
}

impl<B: Bus> Edge for FollowMeEdge<B> {
    type Input = FollowMeIn;
    type Output = FollowMeOut;

    fn read(&mut self, now_ns: u64, input: &mut FollowMeIn) -> Read {
        input.arm = self.arm_status.read(now_ns).fresh().map(|s| s.msg);
        input.arm_state = self.arm_state.read(now_ns).fresh().map(|s| s.msg);
        input.odometry = self.odometry.fresh(now_ns);
        input.base_position_sigma = self.odometry.position_sigma();
        input.planner_up = self.planner.read(now_ns).fresh().is_some();
        let human = self.human.read_ref(now_ns);
        input.estimate_stale = matches!(human, Input::Stale(_));
        input.estimate = human.fresh().filter(|s| s.is_new).and_then(|s| {
            let e = wire::estimate_of(s.msg);
            self.errors += u64::from(e.is_none());
            e
        });
        input.button = self.button.pressed().unwrap_or_else(|_| {
            self.errors += 1;
            false
        });
        Read::Ready
    }

    fn write(&mut self, now_ns: u64, out: &FollowMeOut) {
        let mut failed = 0;
        for e in &out.events[..out.events_len] {
            let mut e = *e;
            failed += u64::from(self.events_out.send(now_ns, &mut e).is_err());
        }
        if let Some(close) = out.hand {
            let mut h = HandCommand {
                close: u32::from(close),
                ..HandCommand::default()
            };
            failed += u64::from(self.hand_out.send(now_ns, &mut h).is_err());
        }
        if out.new_primitive {
            self.primitive.clone_from(&out.primitive);
            failed += u64::from(self.primitive_out.send(now_ns, &mut self.primitive).is_err());
        }
        self.errors += failed;
        if let Some(mut m) = out.state {
            self.state_out.publish(now_ns, &mut m);
        }
    }
}
