//! The sim process: the world's plants and sensors (`moca_hal::sim`) stepped at 1 kHz, and the
//! ground truth the report is measured against (collisions, clearances, the partner, the
//! toolbox). The lockstep runner steps the same node in its tick.

use crate::node::{phase, run_loop, NodeOptions};
use crate::run_record::HitReport;
use crate::topics::*;
use moca_hal::devices::{Arm, Base, Gripper, Laser, LaserScan, StereoCamera};
use moca_hal::sim::world::{Scenario, ScenarioError, ToolboxPlace, World};
use moca_model::config::{MobileBaseConfig, DEFAULT_MOBILE_BASE, PANDA_URDF};
use moca_model::Model;
use moca_runtime::msg::{
    ArmCommand, ArmState, BaseCommand, BaseState, DevicesMsg, FollowMeMsg, HandCommand, HumanPose, LaserScanMsg,
    PlannerStatus, SimTruth, StereoFrameMsg,
};
use moca_runtime::periodic::Tick;
use moca_runtime::topic::{Context, LatestReader, LatestWriter, QueueSender, TopicError};
use std::ops::ControlFlow;

/// The simulation's step (s).
pub const TICK_S: f64 = 1e-3;
/// Clearances are measured every this many steps.
const CLEARANCE_EVERY: u64 = 10;

/// What can stop the world from being built.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scenario.
    #[error("scenario: {0}")]
    Scenario(#[from] ScenarioError),
    /// The robot model.
    #[error("model: {0}")]
    Model(#[from] moca_model::ModelError),
    /// The mobile base description.
    #[error("mobile base: {0}")]
    Base(#[from] moca_model::config::ConfigError),
}

/// The world and its truth.
pub struct SimNode {
    /// The plants and sensors.
    pub world: World,
    truth: SimTruth,
    last_base: [f64; 3],
    steps: u64,
}

impl SimNode {
    /// The world of `scenario` with the project's Panda (TCP frame `tcp`) on its base, all
    /// randomness from `seed`.
    pub fn new(scenario: Scenario, tcp: &str, seed: u64) -> Result<Self, SimError> {
        let arm = Model::from_urdf_str(PANDA_URDF)?;
        let base = MobileBaseConfig::parse(DEFAULT_MOBILE_BASE)?.mobile_base();
        let world = World::new(scenario, arm, tcp, base.mount, seed)?;
        let mut node = Self {
            last_base: world.base.pose(),
            world,
            truth: SimTruth {
                min_clearance: [f64::INFINITY; 2],
                ..SimTruth::default()
            },
            steps: 0,
        };
        node.account(false);
        Ok(node)
    }

    /// Advances the world by one tick and updates the truth.
    pub fn step(&mut self) {
        self.world.step(TICK_S);
        self.steps += 1;
        self.account((self.steps - 1).is_multiple_of(CLEARANCE_EVERY));
    }

    /// The truth after the last step.
    pub fn truth(&self) -> &SimTruth {
        &self.truth
    }

    /// Marks the scenario as ended in the truth.
    pub fn finish(&mut self) {
        self.truth.finished = 1;
    }

    /// The footprint's collisions: when, where, what.
    pub fn hits(&self) -> Vec<HitReport> {
        let walkers = self.world.scenario().walker.len();
        self.world
            .base
            .hits()
            .iter()
            .map(|h| HitReport {
                t: h.time_s,
                pose: h.pose,
                with: match (h.obstacle, h.person) {
                    (Some(i), _) => format!("obstacle[{i}]"),
                    (None, Some(0)) => "partner".into(),
                    (None, Some(i)) if i <= walkers => format!("walker[{}]", i - 1),
                    _ => "unknown".into(),
                },
            })
            .collect()
    }

    fn account(&mut self, clearance: bool) {
        let w = &mut self.world;
        let t = &mut self.truth;
        let pose = w.base.pose();
        t.base_travel += (pose[0] - self.last_base[0]).hypot(pose[1] - self.last_base[1]);
        self.last_base = pose;
        t.sim_time_ns = w.time_ns();
        t.base_pose = pose;
        t.tcp = w.tcp_world();
        (t.q, t.dq) = w.arm.joints();
        let p = w.partner();
        t.partner = [p.position[0], p.position[1], p.heading];
        t.push = p.push;
        (t.collisions, t.collision_s) = w.base.collisions();
        t.partner_step = p.step as u32;
        t.toolbox = match w.toolbox() {
            ToolboxPlace::Resting(_) => 0,
            ToolboxPlace::InHand => 1,
            ToolboxPlace::OnCarriage => 2,
        };
        if clearance {
            let (obstacle, person) = w.base_clearance();
            t.min_clearance = [t.min_clearance[0].min(obstacle), t.min_clearance[1].min(person)];
        }
    }
}

/// The sim process waits this long for every other process to answer before it gives up.
const START_TIMEOUT_NS: u64 = 60_000_000_000;

/// Why the sim process ended.
#[derive(Debug, Clone, PartialEq)]
enum SimEnd {
    /// The loop ended: the scenario's duration was simulated, or a stop came first (the steps
    /// run say which).
    Done,
    /// Some process never answered.
    NeverStarted(&'static str),
}

struct SimProcess {
    node: SimNode,
    ticks: u64,
    steps: u64,
    waiting_since_ns: Option<u64>,
    started: bool,
    arm_state: LatestWriter<ArmState>,
    odometry: LatestWriter<BaseState>,
    scan: LatestWriter<LaserScanMsg>,
    stereo: QueueSender<StereoFrameMsg>,
    devices: LatestWriter<DevicesMsg>,
    truth: LatestWriter<SimTruth>,
    arm_command: LatestReader<ArmCommand>,
    base_command: LatestReader<BaseCommand>,
    hand: LatestReader<HandCommand>,
    followme: LatestReader<FollowMeMsg>,
    planner: LatestReader<PlannerStatus>,
    human: LatestReader<HumanPose>,
    scan_buf: LaserScan,
    scan_msg: Box<LaserScanMsg>,
    frame_msg: Box<StereoFrameMsg>,
}

impl SimProcess {
    /// Every process has answered: the arm and the base command, the follow-me machine, the
    /// planner and the vision publish.
    fn missing(&mut self, now_ns: u64) -> Option<&'static str> {
        if self.arm_command.read(now_ns).fresh().is_none() {
            return Some("arm");
        }
        if self.base_command.read(now_ns).fresh().is_none() {
            return Some("base");
        }
        if self.followme.latest(now_ns).is_none() {
            return Some("followme");
        }
        if self.planner.latest(now_ns).is_none() {
            return Some("planner");
        }
        if self.human.latest(now_ns).is_none() {
            return Some("vision");
        }
        None
    }

    fn publish(&mut self, now_ns: u64) {
        let w = &mut self.node.world;
        if let Ok(state) = w.arm.read_state() {
            let mut m = ArmState::default();
            crate::wire::arm_state_to_msg(&state, &mut m);
            self.arm_state.publish(now_ns, &mut m);
        }
        if self.steps.is_multiple_of(ODOMETRY_EVERY) {
            if let Ok(o) = w.base.read_odometry() {
                let mut m = BaseState {
                    pose: o.pose,
                    twist: o.twist,
                    ..BaseState::default()
                };
                self.odometry.publish(now_ns, &mut m);
            }
        }
        let mut d = DevicesMsg {
            button: u32::from(w.button.pressed),
            gripper: crate::wire::grip_code(w.gripper.state().unwrap_or_default()),
            ..DevicesMsg::default()
        };
        self.devices.publish(now_ns, &mut d);
        let mut t = self.node.truth;
        self.truth.publish(now_ns, &mut t);
    }

    fn step(&mut self, tick: &Tick) -> ControlFlow<SimEnd> {
        let now = tick.deadline_ns;
        if !self.started {
            // The world waits, showing its first state, until every process answers.
            self.publish(now);
            let since = *self.waiting_since_ns.get_or_insert(now);
            match self.missing(now) {
                None => self.started = true,
                Some(who) if now - since > START_TIMEOUT_NS => return ControlFlow::Break(SimEnd::NeverStarted(who)),
                Some(_) => return ControlFlow::Continue(()),
            }
        }
        let w = &mut self.node.world;
        // Commands answer the state of the last period; a stale one stops the drive, as the
        // Panda's reflex and the Summit's watchdog do.
        let tau = self.arm_command.read(now).fresh().map_or([0.0; 7], |s| s.msg.tau);
        let _ = w.arm.write_torque(&tau);
        let twist = self.base_command.read(now).fresh().map_or([0.0; 3], |s| s.msg.twist);
        let _ = w.base.write_twist(&twist);
        if let Some(h) = self.hand.read_new() {
            let _ = if h.close != 0 {
                w.gripper.close()
            } else {
                w.gripper.open()
            };
        }
        if self.steps.is_multiple_of(LASER_EVERY) && w.laser.read_scan(&mut self.scan_buf).is_ok() {
            crate::wire::scan_to_msg(&self.scan_buf, &mut self.scan_msg);
            self.scan.publish(now, &mut self.scan_msg);
        }
        self.node.step();
        self.steps += 1;
        if let Ok(Some(frame)) = self.node.world.camera.read_frame() {
            crate::wire::frame_to_msg(&frame, &mut self.frame_msg);
            let _ = self.stereo.send(now, &mut self.frame_msg);
        }
        if self.steps >= self.ticks {
            self.node.finish();
        }
        self.publish(now);
        if self.steps >= self.ticks {
            return ControlFlow::Break(SimEnd::Done);
        }
        ControlFlow::Continue(())
    }
}

/// Odometry every this many steps (100 Hz).
const ODOMETRY_EVERY: u64 = 10;
/// A laser scan every this many steps (10 Hz).
const LASER_EVERY: u64 = 100;

/// What the sim process leaves in the run directory: `sim.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct SimSummary {
    /// Whether the scenario ran to its end.
    pub completed: bool,
    /// Steps simulated.
    pub steps: u64,
    /// The collisions: when, where, what.
    pub hits: Vec<HitReport>,
}

/// The sim process: the world at 1 kHz, started once every other process answers, ended
/// after the scenario's duration (it ends the run).
pub fn run_process(opts: &NodeOptions) -> anyhow::Result<()> {
    let node = SimNode::new(opts.scenario.clone(), &opts.config.arm.frame, opts.seed)?;
    let ticks = (opts.duration_s * 1000.0).round() as u64;
    let topic = move |ctx: &Context| -> Result<SimProcess, TopicError> {
        Ok(SimProcess {
            node,
            ticks,
            steps: 0,
            waiting_since_ns: None,
            started: false,
            arm_state: ctx.latest_writer(ARM_STATE.0, ARM_STATE.1)?,
            odometry: ctx.latest_writer(ODOMETRY.0, ODOMETRY.1)?,
            scan: ctx.latest_writer(SCAN.0, SCAN.1)?,
            stereo: ctx.queue_sender(STEREO.0, STEREO.1)?,
            devices: ctx.latest_writer(DEVICES.0, DEVICES.1)?,
            truth: ctx.latest_writer(TRUTH.0, TRUTH.1)?,
            arm_command: ctx.latest_reader(ARM_COMMAND.0, ARM_COMMAND.1, COMMAND_STALE_NS)?,
            base_command: ctx.latest_reader(BASE_COMMAND.0, BASE_COMMAND.1, COMMAND_STALE_NS)?,
            hand: ctx.latest_reader(HAND.0, HAND.1, NEVER_STALE)?,
            followme: ctx.latest_reader(FOLLOWME.0, FOLLOWME.1, NEVER_STALE)?,
            planner: ctx.latest_reader(PLANNER.0, PLANNER.1, NEVER_STALE)?,
            human: ctx.latest_reader(HUMAN.0, HUMAN.1, NEVER_STALE)?,
            scan_buf: LaserScan::default(),
            scan_msg: Box::default(),
            frame_msg: Box::default(),
        })
    };
    let end = run_loop(
        opts,
        1000.0,
        Some(phase::SIM),
        move |ctx| topic(ctx).map_err(|e| e.to_string()),
        |s: &mut SimProcess, tick| match s.step(tick) {
            ControlFlow::Break(end) => ControlFlow::Break((end, s.steps, s.node.hits())),
            ControlFlow::Continue(()) => ControlFlow::Continue(()),
        },
        // A stop: how far the run got, for sim.json.
        |s| Some((SimEnd::Done, s.steps, s.node.hits())),
    )?;
    let (end, steps, hits) = end.unwrap_or((SimEnd::Done, 0, Vec::new()));
    let completed = end == SimEnd::Done && steps >= ticks;
    if let Some(dir) = &opts.out {
        let summary = SimSummary { completed, steps, hits };
        let path = dir.join("sim.json");
        std::fs::write(&path, serde_json::to_string_pretty(&summary)?)
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    }
    match end {
        SimEnd::NeverStarted(who) => anyhow::bail!(
            "the `{who}` process never answered within {} s: the scenario did not start",
            START_TIMEOUT_NS / 1_000_000_000
        ),
        // Stopped on request (Ctrl-C): a clean end; sim.json says how far it got.
        SimEnd::Done if !completed && moca_runtime::signals::stop_requested() => Ok(()),
        SimEnd::Done if !completed => anyhow::bail!("stopped after {steps} of {ticks} steps"),
        SimEnd::Done => Ok(()),
    }
}
