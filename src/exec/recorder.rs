//! The run's recorder: it reads the graph's and the world's topics, off every node's path, and
//! feeds what they show to the run's observer (`moca_report::record`). Both executors record
//! through it: the lockstep after every tick, the processes at the recording's period. What a
//! node shows is recorded only while fresh (a node that stopped shows nothing, not its last
//! values); its counters, which only grow, are kept from its last message.

use crate::graph;
use crate::nodes::wire;
use moca_hal::devices::GripState;
use moca_hal::sim::link;
use moca_hal::sim::world::Scenario;
use moca_msgs::{
    followme_event, ArmStatus, BaseCommand, BaseVirtualTorque, FollowMeEvent, FollowMeMsg, Hit, HumanPose, LaserScan,
    LocalizedPose, Odometry, PlannerStatus, SimHand, SimTruth,
};
use moca_report::record::{FollowMeView, HitReport, Observation, RunCounters, RunObserver};
use moca_runtime::port::{Bus, Input, LatestRead, QueueReceive};
use moca_runtime::topic::TopicError;
use moca_tasks::followme::FollowMode;
use moca_tasks::localization::compose;
use moca_tasks::vision::HumanEstimate;

/// What one sample shows.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    /// The world, the robot's belief and every node's last output.
    pub observation: Observation,
    /// The nodes' counters.
    pub counters: RunCounters,
    /// The vision's estimate, when it is one the recorder had not seen.
    pub new_estimate: Option<HumanEstimate>,
}

/// The 3D scene is sampled every this many ns of simulated time (10 Hz).
pub const SCENE_EVERY_NS: u64 = 100_000_000;

/// The last message of `input`, whatever its age (the default if there was none).
fn last<T: Copy + Default>(input: &Input<T>) -> T {
    input.sample().map(|s| s.msg).unwrap_or_default()
}

/// The recorder's ports.
pub struct Recorder<B: Bus> {
    truth: B::Reader<SimTruth>,
    odometry: B::Reader<Odometry>,
    localized: B::Reader<LocalizedPose>,
    followme: B::Reader<FollowMeMsg>,
    events: B::Receiver<FollowMeEvent>,
    human: B::Reader<HumanPose>,
    arm: B::Reader<ArmStatus>,
    base_torque: B::Reader<BaseVirtualTorque>,
    base: B::Reader<BaseCommand>,
    planner: B::Reader<PlannerStatus>,
    hand: B::Reader<SimHand>,
    hits_in: B::Receiver<Hit>,
    scan: B::Reader<LaserScan>,
    next_scene_ns: u64,
    walkers: usize,
    goals: u32,
    refaces: u32,
    hits: Vec<HitReport>,
}

impl<B: Bus> Recorder<B> {
    /// The recorder of a run of `scenario` on `bus`.
    pub fn open(bus: &B, scenario: &Scenario) -> Result<Self, TopicError> {
        Ok(Self {
            truth: bus.reader(&link::TRUTH)?,
            odometry: bus.reader(&graph::ODOMETRY)?,
            localized: bus.reader(&graph::LOCALIZED)?,
            followme: bus.reader(&graph::FOLLOWME_STATE)?,
            events: bus.receiver(&graph::FOLLOWME_EVENTS)?,
            human: bus.reader(&graph::HUMAN)?,
            arm: bus.reader(&graph::ARM_STATUS)?,
            base_torque: bus.reader(&graph::BASE_TORQUE)?,
            base: bus.reader(&graph::BASE_COMMAND)?,
            planner: bus.reader(&graph::PLANNER_STATUS)?,
            hand: bus.reader(&link::HAND)?,
            hits_in: bus.receiver(&link::HITS)?,
            scan: bus.reader(&link::SCAN)?,
            next_scene_ns: 0,
            walkers: scenario.walker.len(),
            goals: 0,
            refaces: 0,
            hits: Vec::new(),
        })
    }

    /// The world's newest truth, if it is newer than `after_ns` of simulated time.
    pub fn truth_after(&mut self, after_ns: u64) -> Option<SimTruth> {
        // The truth is the recorder's clock: its newest sample, whatever its age.
        self.truth
            .read(0)
            .sample()
            .map(|s| s.msg)
            .filter(|t| t.sim_time_ns > after_ns)
    }

    /// What every topic shows with the world at `truth`.
    pub fn sample(&mut self, truth: SimTruth) -> Sample {
        let now = truth.header.stamp_ns;
        while let Ok(Some(e)) = self.events.receive() {
            match e.kind {
                followme_event::NEW_GOAL => self.goals += 1,
                followme_event::REFACED => self.refaces += 1,
                _ => {}
            }
        }
        while let Ok(Some(h)) = self.hits_in.receive() {
            self.hits.push(HitReport {
                t: h.time_s,
                pose: h.pose,
                with: match (h.obstacle, h.person) {
                    (i, _) if i >= 0 => format!("obstacle[{i}]"),
                    (_, 0) => "partner".into(),
                    (_, i) if i >= 1 && i as usize <= self.walkers => format!("walker[{}]", i - 1),
                    _ => "unknown".into(),
                },
            });
        }
        let human = self.human.read(now);
        let fm = self.followme.read(now).fresh().map(|s| s.msg);
        let fm_mode = fm.and_then(|m| FollowMode::from_code(m.mode));
        let (arm_input, planner_input, base_input) = (self.arm.read(now), self.planner.read(now), self.base.read(now));
        let (arm_last, planner_last, base_last) = (last(&arm_input), last(&planner_input), last(&base_input));
        let arm = arm_input.fresh().map(|s| s.msg).unwrap_or_default();
        let planner = planner_input.fresh().map(|s| s.msg).unwrap_or_default();
        let estimate = human.fresh().and_then(|s| wire::estimate_of(&s.msg));
        let odometry = self.odometry.read(now).fresh().map(|s| s.msg.pose);
        let correction = self.localized.read(now).fresh().map(|s| s.msg.correction);
        let observation = Observation {
            truth,
            odometry,
            localized: odometry.zip(correction).map(|(o, c)| compose(c, o)),
            protective_separation: fm.map(|m| m.protective_separation).filter(|s| s.is_finite()),
            mode: fm_mode.unwrap_or(FollowMode::Haptic),
            followme: fm_mode.zip(fm).map(|(mode, m)| FollowMeView {
                mode,
                goal: (m.has_goal != 0).then_some(m.goal),
                goals: self.goals,
                refaces: self.refaces,
            }),
            estimate,
            tau: arm.tau,
            base_torque: self.base_torque.read(now).fresh().map_or([0.0; 3], |s| s.msg.tau),
            ee_wrench: arm.ee_wrench,
            target_world: (arm.header.seq > 0 && arm.target_frame == 0).then_some(arm.target_position),
            base_reference: (planner.reference_valid != 0).then_some(planner.base_pose),
            gripper: self
                .hand
                .read(now)
                .fresh()
                .and_then(|s| GripState::from_code(s.msg.gripper))
                .unwrap_or_default(),
        };
        let counters = RunCounters {
            law_failures: u64::from(arm_last.law_failures),
            safety_faults: u64::from(arm_last.safety_faults),
            plan_failures: u64::from(planner_last.plan_failures),
            monitor_stops: u64::from(base_last.slowed_cycles),
            base_limit_faults: base_last.limit_faults,
        };
        // The vision's first message says it is up (its edge publishes it when it opens), not
        // what it saw.
        let new_estimate = human.fresh().filter(|s| s.is_new && s.msg.header.seq > 1).and(estimate);
        Sample {
            observation,
            counters,
            new_estimate,
        }
    }

    /// Gives `observer` the 3D scene's sample when one is due (every [`SCENE_EVERY_NS`] of
    /// simulated time): the newest fresh scan and `observation`'s estimate.
    pub fn scene(&mut self, observation: &Observation, observer: &mut RunObserver) {
        let now = observation.truth.sim_time_ns;
        if now < self.next_scene_ns {
            return;
        }
        self.next_scene_ns = now - now % SCENE_EVERY_NS + SCENE_EVERY_NS;
        let scan = self.scan.read(observation.truth.header.stamp_ns).fresh().map(|s| s.msg);
        observer.scene(now as f64 * 1e-9, scan.as_ref(), observation.estimate.as_ref());
    }

    /// The footprint's collisions the world reported.
    pub fn hits(&self) -> &[HitReport] {
        &self.hits
    }
}
