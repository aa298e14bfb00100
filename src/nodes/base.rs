//! The base node, 1 kHz: the arm's torque on the base's virtual joints in, the admittance of
//! eq. (7) within the base's limits and its collision monitor on the planner's obstacle
//! window, the velocity to the base's drive. It owns the base and the laser, and publishes
//! what they report (the odometry, the scans). No fresh torque brings the base to rest within
//! its limits, as no fresh odometry does (the monitor cannot tell where the base is) and no
//! fresh obstacle window does (it cannot tell what is around it), and no fresh output of the
//! follow-me machine does (nothing says which law may move it); a brake from the machine brings
//! it to rest at its deceleration limit first. The machine's approach limit (ISO/TS 15066's
//! speed and separation monitoring) caps its speed toward the partner.

use super::localization::Correction;
use super::{devices::Devices, wire, Edge, Node, Read};
use crate::config::MocaConfig;
use crate::graph;
use anyhow::Result;
use moca_hal::devices::{Base, Laser};
use moca_msgs::{
    base_status, followme_event, BaseCommand, BaseVirtualTorque, FollowMeEvent, FollowMeMsg, LaserScan,
    ObstacleWindowMsg, Odometry, OBSTACLE_WINDOW_CELLS,
};
use moca_runtime::port::{Bus, LatestRead, LatestWrite, QueueReceive};
use moca_tasks::control::admittance::BaseLimits;
use moca_tasks::control::base::{past_limits, ApproachLimit, BaseController, BaseTorque};
use moca_tasks::planning::obstacles::ObstacleWindow;

/// What the base node reads each cycle.
#[derive(Debug, Clone, Default)]
pub struct BaseIn {
    /// The arm's torque on the base, when fresh.
    pub torque: Option<BaseVirtualTorque>,
    /// The base's pose on the map (the odometry's, corrected by the localization), when fresh.
    pub pose: Option<[f64; 3]>,
    /// The base's measured velocity in its frame (odometry), when fresh.
    pub velocity: Option<[f64; 3]>,
    /// The planner's newest obstacle window ...
    pub obstacles: Box<ObstacleWindowMsg>,
    /// ... which arrived this cycle.
    pub new_obstacles: bool,
    /// No fresh obstacle window: the planner stopped sending them, or never did.
    pub obstacles_stale: bool,
    /// The follow-me machine asked for a brake.
    pub brake: bool,
    /// No fresh output of the follow-me machine: nothing says which law may move the base.
    pub followme_stale: bool,
    /// The machine's limit on the base's speed toward the partner (ISO/TS 15066), if any.
    pub approach: Option<ApproachLimit>,
}

/// What the base node decides each cycle.
#[derive(Debug, Clone, Copy, Default)]
pub struct BaseOut {
    /// The velocity command and why.
    pub command: BaseCommand,
}

/// The base node.
pub struct BaseNode {
    controller: BaseController,
    window: ObstacleWindow,
    slowed: u32,
    limit_faults: u64,
    limits: BaseLimits,
    bad_windows: u32,
}

impl BaseNode {
    /// With `config`'s gains, limits and monitors, at 1 kHz.
    pub fn new(config: &MocaConfig) -> Result<Self> {
        Ok(Self {
            controller: BaseController::new(&config.base, 1.0 / graph::BASE.rate_hz)?,
            window: ObstacleWindow::new(OBSTACLE_WINDOW_CELLS),
            slowed: 0,
            limit_faults: 0,
            limits: config.base.limits,
            bad_windows: 0,
        })
    }
}

impl Node for BaseNode {
    type Input = BaseIn;
    type Output = BaseOut;

    fn step(&mut self, _now_ns: u64, input: &BaseIn, out: &mut BaseOut) {
        if input.new_obstacles && wire::window_from_msg(&input.obstacles, &mut self.window).is_err() {
            // A window that does not fit keeps the last one.
            self.bad_windows += 1;
        }
        if input.brake {
            self.controller.brake();
        }
        self.controller.set_approach_limit(input.approach);
        // Without the machine the base follows no law: it comes to rest within its limits.
        let torque = input.torque.filter(|_| !input.followme_stale).map(|t| BaseTorque {
            tau: t.tau,
            whole_body: t.active != 0,
        });
        let mut status = 0;
        let c = match input.pose {
            // Without a fresh window the monitor cannot tell what is around the base: stop.
            Some(pose) if input.obstacles_stale => {
                status |= base_status::STALE_INPUT;
                self.controller.step_unmonitored(None, pose[2])
            }
            Some(pose) => {
                let c = self.controller.step(torque.as_ref(), &pose, &self.window);
                if c.kept < 1.0 {
                    self.slowed += 1;
                    status |= base_status::SLOWED;
                }
                if c.separation_limited {
                    status |= base_status::SEPARATION;
                }
                c
            }
            // Without odometry the monitor cannot tell where the base is: stop.
            None => {
                status |= base_status::STALE_INPUT;
                self.controller.step_unmonitored(None, 0.0)
            }
        };
        if c.past_limits || input.velocity.is_some_and(|v| past_limits(&self.limits, &v)) {
            self.limit_faults += 1;
            status |= base_status::PAST_LIMITS;
        }
        for (on, bit) in [
            (c.stale_input || input.followme_stale, base_status::STALE_INPUT),
            (c.limited, base_status::LIMITED),
            (c.braking, base_status::BRAKING),
        ] {
            if on {
                status |= bit;
            }
        }
        out.command = BaseCommand {
            twist: c.twist,
            status,
            slowed_cycles: self.slowed,
            limit_faults: self.limit_faults,
            ..BaseCommand::default()
        };
    }
}

/// The base node's edge: the base and the laser, and its topics.
pub struct BaseEdge<B: Bus> {
    base: Box<dyn Base>,
    laser: Box<dyn Laser>,
    torque: B::Reader<BaseVirtualTorque>,
    obstacles: B::Reader<ObstacleWindowMsg>,
    events: B::Receiver<FollowMeEvent>,
    followme: B::Reader<FollowMeMsg>,
    odometry_out: B::Writer<Odometry>,
    scan_out: B::Writer<LaserScan>,
    command_out: B::Writer<BaseCommand>,
    correction: Correction<B>,
    odometry_seq: u64,
    scan: Box<LaserScan>,
    /// Device errors since start.
    pub device_errors: u64,
}

impl<B: Bus + 'static> BaseEdge<B> {
    /// On `devices.bus`, with the base and the laser the config names.
    pub fn open(devices: &Devices<B>) -> Result<Self> {
        let bus = devices.bus;
        Ok(Self {
            base: devices.base()?,
            laser: devices.laser()?,
            torque: bus.reader(&graph::BASE_TORQUE)?,
            obstacles: bus.reader(&graph::OBSTACLES)?,
            events: bus.receiver(&graph::FOLLOWME_EVENTS)?,
            followme: bus.reader(&graph::FOLLOWME_STATE)?,
            odometry_out: bus.writer(&graph::ODOMETRY)?,
            scan_out: bus.writer(&graph::SCAN)?,
            command_out: bus.writer(&graph::BASE_COMMAND)?,
            correction: Correction::open(bus, devices.config)?,
            odometry_seq: 0,
            scan: Box::default(),
            device_errors: 0,
        })
    }
}

impl<B: Bus> Edge for BaseEdge<B> {
    type Input = BaseIn;
    type Output = BaseOut;

    fn read(&mut self, now_ns: u64, input: &mut BaseIn) -> Read {
        input.torque = self.torque.read(now_ns).fresh().map(|s| s.msg);
        // The devices' data goes out as the device stamped it.
        input.velocity = None;
        input.pose = match self.base.read_odometry() {
            Ok(Some(mut o)) => {
                let stamp = o.header.stamp_ns;
                if o.header.seq != self.odometry_seq {
                    self.odometry_seq = o.header.seq;
                    self.odometry_out.publish(stamp, &mut o);
                }
                let fresh = now_ns.saturating_sub(stamp) <= graph::ODOMETRY.stale_ns();
                input.velocity = fresh.then_some(o.twist);
                // Not knowing where on the map the base is, the monitor stops it.
                fresh.then(|| self.correction.place(now_ns, o.pose)).flatten()
            }
            Ok(None) => None,
            Err(_) => {
                self.device_errors += 1;
                None
            }
        };
        match self.laser.read_scan(&mut self.scan) {
            Ok(true) => {
                let stamp = self.scan.header.stamp_ns;
                self.scan_out.publish(stamp, &mut self.scan);
            }
            Ok(false) => {}
            Err(_) => self.device_errors += 1,
        }
        let obstacles = self.obstacles.read(now_ns);
        input.obstacles_stale = obstacles.fresh().is_none();
        input.new_obstacles = obstacles.fresh().is_some_and(|s| s.is_new);
        if input.new_obstacles {
            if let Some(s) = obstacles.fresh() {
                *input.obstacles = s.msg;
            }
        }
        let followme = self.followme.read(now_ns).fresh().map(|s| s.msg);
        input.followme_stale = followme.is_none();
        input.approach = followme
            .filter(|m| m.approach_limit != f64::INFINITY)
            .map(|m| ApproachLimit {
                toward: m.approach_toward,
                speed: m.approach_limit,
            });
        input.brake = false;
        while let Ok(Some(e)) = self.events.receive() {
            input.brake |= e.kind == followme_event::BRAKE;
        }
        Read::Ready
    }

    fn write(&mut self, now_ns: u64, out: &BaseOut) {
        let mut command = out.command;
        if self.base.write_twist(&command.twist).is_err() {
            self.device_errors += 1;
            command.status |= base_status::DEVICE_FAULT;
        }
        self.command_out.publish(now_ns, &mut command);
    }

    fn stop(&mut self, now_ns: u64) {
        let mut command = BaseCommand::default();
        if self.base.write_twist(&command.twist).is_err() {
            self.device_errors += 1;
            command.status |= base_status::DEVICE_FAULT;
        }
        self.command_out.publish(now_ns, &mut command);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nodes::devices::ExecutorClock;
    use moca_hal::sim::link;
    use moca_runtime::memory::MemoryBus;

    /// A stopping base node commands its base to zero velocity, whatever it commanded last.
    #[test]
    fn a_stopping_base_node_commands_zero_velocity() {
        let bus = MemoryBus::new("base-stop").unwrap();
        let (node_bus, world) = (bus.context("base").unwrap(), bus.context("world").unwrap());
        let cfg = MocaConfig::builtin().unwrap();
        let devices = Devices {
            bus: &node_bus,
            config: &cfg,
            clock: ExecutorClock::Monotonic,
        };
        let mut edge = BaseEdge::open(&devices).unwrap();
        let mut twist = world.reader(&link::BASE_TWIST).unwrap();
        let mut out = BaseOut::default();
        out.command.twist = [0.4, -0.1, 0.2];
        edge.write(1_000, &out);
        assert_eq!(twist.read(1_000).sample().unwrap().msg.twist, [0.4, -0.1, 0.2]);
        edge.stop(2_000);
        let last = *twist.read(2_000).sample().unwrap();
        assert!(last.is_new);
        assert_eq!(last.msg.twist, [0.0; 3]);
    }
}
