//! A simulated Robotnik driver: a Summit plant behind the driver's ROS 2 topics. It takes
//! `cmd_vel` (`geometry_msgs/Twist`) and stops the base when none came for 0.2 s (the driver's
//! watchdog), and publishes `nav_msgs/Odometry` at 100 Hz. The plant is the sim's base model
//! on this process's 1 kHz clock ([`ClockedBase`]), or the base of a running world
//! ([`WorldBase`], over the world's link topics).
//!
//! A twist that is not finite, or beyond what any base could be asked (10 m/s, 10 rad/s), is
//! refused with a log line; the base goes on with the last good one until the watchdog stops
//! it.

use crate::devices::HalError;
use crate::sim::base::BasePlant;
use crate::sim::link;
use crate::summit::dds::{self, DdsError, Ros2Config};
use crate::summit::ros2_msgs::{self, Header, Odometry as RosOdometry, Time, Twist};
use dust_dds::infrastructure::sample_info::{ANY_INSTANCE_STATE, ANY_SAMPLE_STATE, ANY_VIEW_STATE};
use dust_dds::publication::data_writer::DataWriter;
use dust_dds::subscription::data_reader::DataReader;
use moca_msgs::{BaseTwist, Odometry};
use moca_runtime::clock::{monotonic_now_ns, MonotonicClock};
use moca_runtime::periodic::Pacer;
use moca_runtime::port::{Bus, LatestRead, LatestWrite};

/// The driver's command watchdog (s), Robotnik's `cmd_watchdog_duration`.
pub const WATCHDOG_S: f64 = 0.2;
/// The cycle (ns).
const CYCLE_NS: u64 = 1_000_000;
/// Odometry goes out every this many cycles (100 Hz).
const ODOMETRY_EVERY: u64 = 10;
/// Larger commands are refused (m/s, rad/s).
const ABSURD: f64 = 10.0;

/// The base a simulated driver drives, one 1 ms cycle at a time.
pub trait DriverPlant {
    /// Waits for the next cycle, applies `twist` over it, and gives the odometry when there is
    /// new odometry to send.
    fn cycle(&mut self, twist: &[f64; 3]) -> Result<Option<Odometry>, HalError>;
}

/// The sim's base model on this process's clock.
pub struct ClockedBase {
    plant: BasePlant,
    pacer: Pacer<MonotonicClock>,
    ticks: u64,
}

impl ClockedBase {
    /// `plant`, paced from now.
    pub fn new(plant: BasePlant) -> Self {
        Self {
            plant,
            pacer: crate::sim::millisecond_pacer("simulated summit"),
            ticks: 0,
        }
    }
}

impl DriverPlant for ClockedBase {
    fn cycle(&mut self, twist: &[f64; 3]) -> Result<Option<Odometry>, HalError> {
        let now = self.pacer.next_cycle().wake_ns;
        self.plant.command(twist)?;
        self.plant.step(CYCLE_NS as f64 * 1e-9, &[], &[]);
        self.ticks += 1;
        Ok(self.ticks.is_multiple_of(ODOMETRY_EVERY).then(|| {
            let mut o = self.plant.odometry();
            o.header.stamp_ns = now;
            o
        }))
    }
}

/// The base of a running world: the twist to it every 1 ms, its odometry as it comes.
pub struct WorldBase<B: Bus> {
    twist: B::Writer<BaseTwist>,
    odometry: B::Reader<Odometry>,
    command: BaseTwist,
    pacer: Pacer<MonotonicClock>,
    seq: u64,
}

impl<B: Bus> WorldBase<B> {
    /// The world's base on `bus`.
    pub fn open(bus: &B) -> Result<Self, moca_runtime::topic::TopicError> {
        Ok(Self {
            twist: bus.writer(&link::BASE_TWIST)?,
            odometry: bus.reader(&link::ODOMETRY)?,
            command: BaseTwist::default(),
            pacer: crate::sim::millisecond_pacer("simulated summit"),
            seq: 0,
        })
    }
}

impl<B: Bus> DriverPlant for WorldBase<B> {
    fn cycle(&mut self, twist: &[f64; 3]) -> Result<Option<Odometry>, HalError> {
        let now = self.pacer.next_cycle().wake_ns;
        self.command.twist = *twist;
        self.twist.publish(now, &mut self.command);
        let o = self.odometry.read(now).fresh().map(|s| s.msg);
        Ok(o.filter(|o| {
            let new = o.header.seq != self.seq;
            self.seq = o.header.seq;
            new
        }))
    }
}

/// What the driver counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DriverCounters {
    /// Twists taken.
    pub twists: u64,
    /// Twists refused.
    pub refused: u64,
    /// Times the watchdog stopped the base.
    pub watchdog_stops: u64,
    /// Odometry messages sent.
    pub odometry: u64,
}

/// The simulated driver.
pub struct SimDriver {
    plant: Box<dyn DriverPlant>,
    cmd_vel: DataReader<Twist>,
    odom: DataWriter<RosOdometry>,
    last: [f64; 3],
    last_ns: Option<u64>,
    stopped: bool,
    counters: DriverCounters,
    _participant: dust_dds::domain::domain_participant::DomainParticipant,
}

/// A ROS twist as a planar body twist, or why not.
pub fn planar_twist(t: &Twist) -> Result<[f64; 3], &'static str> {
    let v = [t.linear.x, t.linear.y, t.angular.z];
    if !v.iter().all(|x| x.is_finite()) {
        return Err("a value that is not finite");
    }
    if v.iter().any(|x| x.abs() > ABSURD) {
        return Err("beyond 10 m/s or 10 rad/s");
    }
    Ok(v)
}

impl SimDriver {
    /// The driver on `cfg`'s graph, over `plant`.
    pub fn open(cfg: &Ros2Config, plant: Box<dyn DriverPlant>) -> Result<Self, DdsError> {
        let participant = dds::participant(cfg)?;
        let cmd_vel = dds::reader::<Twist>(&participant, &cfg.cmd_vel, ros2_msgs::TWIST_TYPE, 10)?;
        let odom = dds::writer::<RosOdometry>(&participant, &cfg.odom, ros2_msgs::ODOMETRY_TYPE, 10)?;
        Ok(Self {
            plant,
            cmd_vel,
            odom,
            last: [0.0; 3],
            last_ns: None,
            stopped: true,
            counters: DriverCounters::default(),
            _participant: participant,
        })
    }

    /// What it counted.
    pub fn counters(&self) -> DriverCounters {
        self.counters
    }

    /// One 1 ms cycle: the commands that came, the watchdog, the plant, the odometry.
    pub fn cycle(&mut self) -> Result<(), HalError> {
        let now = monotonic_now_ns();
        if let Ok(samples) = self
            .cmd_vel
            .take(16, ANY_SAMPLE_STATE, ANY_VIEW_STATE, ANY_INSTANCE_STATE)
        {
            for t in samples.into_iter().filter_map(|s| s.data) {
                match planar_twist(&t) {
                    Ok(v) => {
                        self.last = v;
                        self.last_ns = Some(now);
                        self.counters.twists += 1;
                        self.stopped = false;
                    }
                    Err(why) => {
                        self.counters.refused += 1;
                        tracing::warn!(refused = self.counters.refused, "cmd_vel refused: {why}: {t:?}");
                    }
                }
            }
        }
        let fresh = self
            .last_ns
            .is_some_and(|t| now.saturating_sub(t) as f64 * 1e-9 <= WATCHDOG_S);
        if !fresh && !self.stopped {
            self.stopped = true;
            self.counters.watchdog_stops += 1;
            tracing::warn!("no cmd_vel for {WATCHDOG_S} s: the watchdog stops the base");
        }
        let twist = if fresh { self.last } else { [0.0; 3] };
        if let Some(o) = self.plant.cycle(&twist)? {
            let msg = ros_odometry(&o);
            match self.odom.write(msg, None) {
                Ok(()) => self.counters.odometry += 1,
                Err(e) => tracing::warn!("odometry not sent: {e:?}"),
            }
        }
        Ok(())
    }
}

/// moca's odometry as the driver publishes it: stamped with its time (CLOCK_MONOTONIC as
/// seconds and nanoseconds), pose in `odom`, twist in `base_footprint`.
pub fn ros_odometry(o: &Odometry) -> RosOdometry {
    let mut m = RosOdometry {
        header: Header {
            stamp: Time {
                sec: (o.header.stamp_ns / 1_000_000_000) as i32,
                nanosec: (o.header.stamp_ns % 1_000_000_000) as u32,
            },
            frame_id: "odom".into(),
        },
        child_frame_id: "base_footprint".into(),
        ..RosOdometry::default()
    };
    m.pose.pose.position.x = o.pose[0];
    m.pose.pose.position.y = o.pose[1];
    m.pose.pose.orientation = ros2_msgs::quaternion_of_yaw(o.pose[2]);
    m.twist.twist.linear.x = o.twist[0];
    m.twist.twist.linear.y = o.twist[1];
    m.twist.twist.angular.z = o.twist[2];
    m
}
