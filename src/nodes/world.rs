//! The world node, 1 kHz (simulation only): the sim world (`moca_hal::sim::world`), its
//! plants driven by the newest command of each device's sim backend, its sensors' data and its
//! truth out on the world's own topics (`moca_hal::sim::link`). It waits, showing its first
//! state, until every node has answered (the arm and the base with a command when their devices
//! are simulated, the soft nodes with their first output), then simulates the scenario's
//! duration and ends the run.

use super::devices::ExecutorClock;
use super::{Edge, Node, Read};
use crate::config::MocaConfig;
use crate::graph;
use anyhow::Result;
use moca_hal::devices::HalError;
use moca_hal::sim::link;
use moca_hal::sim::world::{Scenario, World, WorldRobot};
use moca_model::config::{MobileBaseConfig, DEFAULT_MOBILE_BASE, PANDA_URDF};
use moca_model::Model;
use moca_msgs::{
    ArmCommand, ArmState, BaseTwist, FollowMeMsg, HandCommand, Hit, HumanPose, LaserScan, Odometry, PlannerStatus,
    SimHand, SimTruth, StereoFrame,
};
use moca_runtime::port::{Bus, Input, LatestRead, LatestWrite, Notify, QueueSend};

/// The world waits this long for every node to answer before it gives up (ns).
pub const START_TIMEOUT_NS: u64 = 60_000_000_000;

/// What the world node reads each cycle.
#[derive(Debug, Clone, Default)]
pub struct WorldIn {
    /// The arm's newest torque command, if one came since the last cycle.
    pub torque: Option<[f64; 7]>,
    /// No fresh torque command: the arm's reflex stops it.
    pub torque_stale: bool,
    /// The base's newest velocity command, if a fresh one came since the last cycle.
    pub twist: Option<[f64; 3]>,
    /// No fresh velocity command: the drive's watchdog stops the base.
    pub twist_stale: bool,
    /// What the hand was asked to do since the last cycle (close: true), if anything.
    pub hand: Option<bool>,
    /// Every node has answered: the scenario may start.
    pub peers_ready: bool,
}

/// What the world node shows each cycle.
#[derive(Debug, Clone, Default)]
pub struct WorldOut {
    /// The arm's state.
    pub state: ArmState,
    /// The base's odometry, when the driver publishes one.
    pub odometry: Option<Odometry>,
    /// A scan, when the laser made one ...
    pub scan: Box<LaserScan>,
    /// ... this cycle.
    pub new_scan: bool,
    /// A stereo frame, when the camera made one ...
    pub frame: Box<StereoFrame>,
    /// ... this cycle.
    pub new_frame: bool,
    /// The hand and its button.
    pub hand: SimHand,
    /// The truth.
    pub truth: SimTruth,
    /// Collisions that began this cycle (at most a few), `hits_len` of them.
    pub hits: [Hit; 4],
    /// See `hits`.
    pub hits_len: usize,
}

/// The world node.
pub struct WorldNode {
    world: World,
    /// Steps to simulate.
    ticks: u64,
    steps: u64,
    started: bool,
    odometry_every: u64,
    hits_sent: usize,
    /// The hand's last request, applied from the start.
    hand_request: Option<bool>,
    dt: f64,
}

/// The robot the world simulates for `config`: the project's Panda on its base, the camera's
/// calibration and the laser's mount from the config.
pub fn world_robot(config: &MocaConfig) -> Result<WorldRobot> {
    let base = MobileBaseConfig::parse(DEFAULT_MOBILE_BASE)?.mobile_base();
    Ok(WorldRobot {
        arm: Model::from_urdf_str(PANDA_URDF)?,
        tcp: config.arm.frame.clone(),
        arm_mount: base.mount,
        camera: config.calibration,
        laser_mount: config.laser.mount,
    })
}

impl WorldNode {
    /// The world of `scenario` for `config`'s robot, all randomness from `seed`, for
    /// `duration_s` simulated seconds.
    pub fn new(config: &MocaConfig, scenario: Scenario, seed: u64, duration_s: f64) -> Result<Self> {
        let odometry_every = (graph::WORLD.rate_hz / scenario.base.odometry_rate_hz).round().max(1.0) as u64;
        Ok(Self {
            world: World::new(scenario, world_robot(config)?, seed)?,
            ticks: (duration_s * graph::WORLD.rate_hz).round() as u64,
            steps: 0,
            started: false,
            odometry_every,
            hits_sent: 0,
            hand_request: None,
            dt: 1.0 / graph::WORLD.rate_hz,
        })
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Steps simulated.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Whether the scenario started (every node answered).
    pub fn started(&self) -> bool {
        self.started
    }
}

impl Node for WorldNode {
    type Input = WorldIn;
    type Output = WorldOut;

    fn step(&mut self, _now_ns: u64, input: &WorldIn, out: &mut WorldOut) {
        out.new_scan = false;
        out.new_frame = false;
        out.hits_len = 0;
        out.odometry = None;
        self.started |= input.peers_ready;
        let w = &mut self.world;
        if self.started && self.steps < self.ticks {
            // The newest command of each device; a missing one stops the drive, as the Panda's
            // communication reflex and the Summit's watchdog do.
            match input.torque {
                Some(tau) => {
                    // A command the plant refuses (not finite) leaves the previous one.
                    let _ = w.arm.command(&tau);
                }
                None if input.torque_stale => w.arm.stop(),
                None => {}
            }
            match input.twist {
                Some(twist) => {
                    let _ = w.base.command(&twist);
                }
                // The drive's watchdog at the command topic's limit: the base decelerates to
                // rest within its limits.
                None if input.twist_stale => {
                    let _ = w.base.command(&[0.0; 3]);
                }
                None => {}
            }
            self.hand_request = input.hand.or(self.hand_request);
            match self.hand_request {
                Some(true) => w.gripper.close(),
                Some(false) => w.gripper.open(),
                None => {}
            }
            w.step(self.dt);
            self.steps += 1;
        }
        out.state = w.arm.state();
        if self.steps.is_multiple_of(self.odometry_every) {
            out.odometry = Some(w.base.odometry());
        }
        if let Some(s) = w.laser.take_scan() {
            *out.scan = *s;
            out.new_scan = true;
        }
        if let Some(f) = w.camera.take_frame() {
            *out.frame = *f;
            out.new_frame = true;
        }
        out.hand = SimHand {
            button: u32::from(w.button_pressed()),
            gripper: w.gripper.state().code(),
            ..SimHand::default()
        };
        out.truth = *w.truth();
        out.truth.finished = u32::from(self.steps >= self.ticks);
        let hits = w.hits();
        for h in hits.iter().skip(self.hits_sent).take(out.hits.len()) {
            out.hits[out.hits_len] = Hit {
                time_s: h.time_s,
                pose: h.pose,
                obstacle: h.obstacle.map_or(-1, |i| i as i32),
                person: h.person.map_or(-1, |i| i as i32),
                ..Hit::default()
            };
            out.hits_len += 1;
        }
        self.hits_sent += out.hits_len;
    }

    fn finished(&self) -> bool {
        self.steps >= self.ticks
    }
}

/// The world node's edge: the world's topics, and the first outputs of the nodes it waits for.
pub struct WorldEdge<B: Bus> {
    torque: B::Reader<ArmCommand>,
    twist: B::Reader<BaseTwist>,
    hand: B::Reader<HandCommand>,
    state_out: B::Writer<ArmState>,
    ready: B::Notifier,
    odometry_out: B::Writer<Odometry>,
    scan_out: B::Writer<LaserScan>,
    stereo_out: B::Sender<StereoFrame>,
    hand_out: B::Writer<SimHand>,
    truth_out: B::Writer<SimTruth>,
    hits_out: B::Sender<Hit>,
    peers: Peers<B>,
    waiting_since_ns: Option<u64>,
    scan: Box<LaserScan>,
    frame: Box<StereoFrame>,
    clock: ExecutorClock,
    /// Frames and hits that could not be sent, since start.
    pub send_errors: u64,
}

/// What the world waits for before it starts: a command from each simulated actuator's backend
/// and the soft nodes' first outputs.
struct Peers<B: Bus> {
    torque: Option<B::Reader<ArmCommand>>,
    twist: Option<B::Reader<BaseTwist>>,
    followme: B::Reader<FollowMeMsg>,
    planner: B::Reader<PlannerStatus>,
    vision: B::Reader<HumanPose>,
    ready: bool,
}

impl<B: Bus> Peers<B> {
    /// The first node that has not answered yet at `now_ns`.
    fn missing(&mut self, now_ns: u64) -> Option<&'static str> {
        if self.torque.as_mut().is_some_and(|r| r.read(now_ns).fresh().is_none()) {
            return Some(graph::ARM.name);
        }
        if self.twist.as_mut().is_some_and(|r| r.read(now_ns).sample().is_none()) {
            return Some(graph::BASE.name);
        }
        if self.followme.read(now_ns).sample().is_none() {
            return Some(graph::FOLLOWME.name);
        }
        if self.planner.read(now_ns).sample().is_none() {
            return Some(graph::PLANNER.name);
        }
        if self.vision.read(now_ns).sample().is_none() {
            return Some(graph::VISION.name);
        }
        None
    }
}

impl<B: Bus> WorldEdge<B> {
    /// On `bus`, waiting for the nodes of `config`'s simulated devices; the arm's states are
    /// stamped with the time on `clock` they go out at (what paces the arm).
    pub fn open(bus: &B, config: &MocaConfig, clock: ExecutorClock) -> Result<Self> {
        let d = &config.devices;
        Ok(Self {
            torque: bus.reader(&link::ARM_TORQUE)?,
            twist: bus.reader(&link::BASE_TWIST)?,
            hand: bus.reader(&link::HAND_COMMAND)?,
            state_out: bus.writer(&link::ARM_STATE)?,
            ready: bus.notifier(&link::ARM_STATE_READY)?,
            odometry_out: bus.writer(&link::ODOMETRY)?,
            scan_out: bus.writer(&link::SCAN)?,
            stereo_out: bus.sender(&link::STEREO)?,
            hand_out: bus.writer(&link::HAND)?,
            truth_out: bus.writer(&link::TRUTH)?,
            hits_out: bus.sender(&link::HITS)?,
            peers: Peers {
                torque: d
                    .world_drives_arm()
                    .then(|| bus.reader(&link::ARM_TORQUE))
                    .transpose()?,
                twist: d
                    .world_drives_base()
                    .then(|| bus.reader(&link::BASE_TWIST))
                    .transpose()?,
                followme: bus.reader(&graph::FOLLOWME_STATE)?,
                planner: bus.reader(&graph::PLANNER_STATUS)?,
                vision: bus.reader(&graph::HUMAN)?,
                ready: false,
            },
            waiting_since_ns: None,
            scan: Box::default(),
            frame: Box::default(),
            clock,
            send_errors: 0,
        })
    }
}

impl<B: Bus> Edge for WorldEdge<B> {
    type Input = WorldIn;
    type Output = WorldOut;

    fn read(&mut self, now_ns: u64, input: &mut WorldIn) -> Read {
        if !self.peers.ready {
            let since = *self.waiting_since_ns.get_or_insert(now_ns);
            match self.peers.missing(now_ns) {
                None => self.peers.ready = true,
                Some(who) if now_ns - since > START_TIMEOUT_NS => {
                    return Read::Failed(HalError::Fault {
                        device: "world",
                        reason: format!(
                            "the `{who}` node never answered within {} s: the scenario did not start",
                            START_TIMEOUT_NS / 1_000_000_000
                        ),
                    })
                }
                Some(_) => {}
            }
        }
        input.peers_ready = self.peers.ready;
        let torque = self.torque.read(now_ns);
        input.torque_stale = !matches!(torque, Input::Fresh(_));
        input.torque = torque.sample().filter(|s| s.is_new).map(|s| s.msg.tau);
        let twist = self.twist.read(now_ns);
        input.twist_stale = twist.fresh().is_none();
        input.twist = twist.fresh().filter(|s| s.is_new).map(|s| s.msg.twist);
        input.hand = self
            .hand
            .read(now_ns)
            .fresh()
            .filter(|s| s.is_new)
            .map(|s| s.msg.close != 0);
        Read::Ready
    }

    fn write(&mut self, now_ns: u64, out: &WorldOut) {
        let mut state = out.state;
        self.state_out.publish(self.clock.now_ns(), &mut state);
        let mut failed = u64::from(self.ready.notify().is_err());
        if let Some(mut o) = out.odometry {
            self.odometry_out.publish(now_ns, &mut o);
        }
        if out.new_scan {
            self.scan.clone_from(&out.scan);
            self.scan_out.publish(now_ns, &mut self.scan);
        }
        if out.new_frame {
            self.frame.clone_from(&out.frame);
            failed += u64::from(self.stereo_out.send(now_ns, &mut self.frame).is_err());
        }
        let mut hand = out.hand;
        self.hand_out.publish(now_ns, &mut hand);
        let mut truth = out.truth;
        self.truth_out.publish(now_ns, &mut truth);
        for h in &out.hits[..out.hits_len] {
            let mut h = *h;
            failed += u64::from(self.hits_out.send(now_ns, &mut h).is_err());
        }
        self.send_errors += failed;
    }
}
