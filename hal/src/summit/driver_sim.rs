//! A simulated Robotnik driver: a Summit plant behind the driver's ROS 2 topics. It takes
//! `cmd_vel` (`geometry_msgs/Twist`) and stops the base when none came for 0.2 s (the driver's
//! watchdog), and publishes `nav_msgs/Odometry` at 100 Hz. The plant is the sim's base model
//! on this process's 1 kHz clock ([`ClockedBase`]), or the base of a running world
//! ([`WorldBase`], over the world's link topics).
//!
//! A twist that is not finite, or beyond what any base could be asked (10 m/s, 10 rad/s), or
//! whose bytes do not decode, is refused with a log line; the base goes on with the last good
//! one until the watchdog stops it. A peer that announces another type on the driver's topics
//! is named in the log (DDS never matches it).
//!
//! The driver is also the instrument of the round trip over DDS: each twist carries, as its
//! source timestamp, when the base loop commanded it; each odometry message it sends is
//! stamped with ROS time and remembers the commands it is the first to reflect. Told when that
//! odometry reached the base ([`SimDriver::odometry_arrived`]), it gives the command's delivery,
//! the odometry's, and the command-to-odometry latency of every command ([`RoundTrips`]).

use crate::devices::HalError;
use crate::sim::base::BasePlant;
use crate::sim::link;
use crate::summit::dds::{self, DdsError, PeerTypeWatch, Ros2Config};
use crate::summit::ros2_msgs::{self, Header, Odometry as RosOdometry, Twist};
use dust_dds::publication::data_writer::DataWriter;
use dust_dds::subscription::data_reader::DataReader;
use moca_msgs::{BaseTwist, Odometry};
use moca_runtime::clock::{monotonic_now_ns, realtime_now_ns, realtime_to_monotonic_ns, MonotonicClock};
use moca_runtime::periodic::Pacer;
use moca_runtime::port::{Bus, LatestRead, LatestWrite};
use std::collections::VecDeque;

/// The driver's command watchdog (s), Robotnik's `cmd_watchdog_duration`.
pub const WATCHDOG_S: f64 = 0.2;
/// The cycle (ns).
const CYCLE_NS: u64 = 1_000_000;
/// Odometry goes out every this many cycles (100 Hz).
const ODOMETRY_EVERY: u64 = 10;
/// Larger commands are refused (m/s, rad/s).
const ABSURD: f64 = 10.0;
/// How often (cycles) discovery is looked at for peers of another type.
const WATCH_EVERY: u64 = 250;
/// Odometry messages remembered for their arrival (2 s at 100 Hz); older ones count as unseen.
const REMEMBERED: usize = 200;
/// Twists remembered until an odometry reflects them (1 s at 1 kHz); older ones go unmeasured.
const UNREFLECTED: usize = 1000;

/// The base a simulated driver drives, one 1 ms cycle at a time.
pub trait DriverPlant {
    /// Waits for the next cycle, applies `twist` over it, and gives the odometry when there is
    /// new odometry to send, stamped (CLOCK_MONOTONIC) with when its state was measured: it
    /// reflects every twist the driver took before that time.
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
    /// Twists refused (not finite, or absurd).
    pub refused: u64,
    /// Twist samples whose bytes did not decode (malformed CDR).
    pub malformed: u64,
    /// Peers' endpoints on the driver's topics that announce another type.
    pub wrong_type_peers: u64,
    /// Times the watchdog stopped the base.
    pub watchdog_stops: u64,
    /// Odometry messages sent from the first the base took (those before it went out before
    /// DDS matched the base's reader).
    pub odometry: u64,
    /// Of those, known to have reached the base.
    pub odometry_seen: u64,
}

/// Latency samples of the round trip (ns), kept since the last [`SimDriver::take_round_trips`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RoundTrips {
    /// A twist's delivery: from the base loop commanding it to the driver taking it.
    pub command_ns: Vec<u64>,
    /// An odometry message's delivery: from the driver sending it to the base taking it.
    pub odometry_ns: Vec<u64>,
    /// Command to odometry: from the base loop commanding a twist to the base taking the first
    /// odometry measured after the driver took it.
    pub command_to_odometry_ns: Vec<u64>,
}

/// An odometry message sent, and the commands (the times they were commanded, CLOCK_MONOTONIC)
/// it is the first to reflect.
struct Sent {
    ros_stamp_ns: u64,
    sent_ns: u64,
    commands: Vec<u64>,
}

/// The simulated driver.
pub struct SimDriver {
    plant: Box<dyn DriverPlant>,
    cmd_vel: DataReader<Twist>,
    odom: DataWriter<RosOdometry>,
    watch: PeerTypeWatch,
    last: [f64; 3],
    last_ns: Option<u64>,
    stopped: bool,
    cycles: u64,
    counters: DriverCounters,
    /// Twists taken and not yet reflected in odometry: (taken, commanded), CLOCK_MONOTONIC.
    unreflected: VecDeque<(u64, u64)>,
    sent: VecDeque<Sent>,
    /// The base has taken an odometry message: from then on its reader is matched, and
    /// every message sent counts.
    seen_any: bool,
    /// Kept only when asked for: a driver serving for days keeps nothing.
    round_trips: Option<RoundTrips>,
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
        let watch = PeerTypeWatch::new(
            &participant,
            &[
                (&cfg.cmd_vel, ros2_msgs::TWIST_TYPE),
                (&cfg.odom, ros2_msgs::ODOMETRY_TYPE),
            ],
        )?;
        Ok(Self {
            plant,
            cmd_vel,
            odom,
            watch,
            last: [0.0; 3],
            last_ns: None,
            stopped: true,
            cycles: 0,
            counters: DriverCounters::default(),
            unreflected: VecDeque::with_capacity(64),
            sent: VecDeque::with_capacity(REMEMBERED),
            seen_any: false,
            round_trips: None,
            _participant: participant,
        })
    }

    /// What it counted.
    pub fn counters(&self) -> DriverCounters {
        self.counters
    }

    /// Keeps the round trip's latency samples from now on, for [`SimDriver::take_round_trips`]
    /// (whoever asks takes them regularly).
    pub fn measure_round_trips(&mut self) {
        self.round_trips.get_or_insert_with(RoundTrips::default);
    }

    /// The latency samples kept since the last call, taken out (none unless measured).
    pub fn take_round_trips(&mut self) -> RoundTrips {
        self.round_trips.as_mut().map(std::mem::take).unwrap_or_default()
    }

    /// The base took the odometry message stamped `ros_stamp_ns` (ROS time, as sent) at
    /// `arrived_ns` (CLOCK_MONOTONIC). Messages sent before it and never reported are dropped
    /// from memory, unseen.
    pub fn odometry_arrived(&mut self, ros_stamp_ns: u64, arrived_ns: u64) {
        let Some(k) = self.sent.iter().position(|s| s.ros_stamp_ns == ros_stamp_ns) else {
            return;
        };
        self.sent.drain(..k);
        if !self.seen_any {
            // The messages sent before went out before DDS matched the base's reader.
            self.seen_any = true;
            self.counters.odometry = self.sent.len() as u64;
        }
        if let Some(s) = self.sent.pop_front() {
            self.counters.odometry_seen += 1;
            if let Some(r) = &mut self.round_trips {
                r.odometry_ns.push(arrived_ns.saturating_sub(s.sent_ns));
                r.command_to_odometry_ns
                    .extend(s.commands.iter().map(|c| arrived_ns.saturating_sub(*c)));
            }
        }
    }

    /// One 1 ms cycle: the commands that came, the watchdog, the plant, the odometry.
    pub fn cycle(&mut self) -> Result<(), HalError> {
        let now = monotonic_now_ns();
        self.cycles += 1;
        if self.cycles.is_multiple_of(WATCH_EVERY) {
            for m in self.watch.poll() {
                self.counters.wrong_type_peers += 1;
                tracing::warn!("simulated Summit driver: {m}");
            }
        }
        match dds::take(&self.cmd_vel, 16) {
            Ok(taken) => {
                let before = self.counters.malformed;
                self.counters.malformed += taken.malformed;
                if (before + 1..=self.counters.malformed).any(dds::log_now_and_then) {
                    tracing::warn!(
                        malformed = self.counters.malformed,
                        "cmd_vel refused: a sample that does not decode as {} (malformed CDR)",
                        ros2_msgs::TWIST_TYPE
                    );
                }
                for (t, source_ns) in taken.samples {
                    self.take_twist(&t, source_ns, now);
                }
            }
            Err(e) => tracing::warn!("cmd_vel not taken: {e}"),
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
            self.send(&o);
        }
        Ok(())
    }

    fn take_twist(&mut self, t: &Twist, source_ns: u64, now: u64) {
        match planar_twist(t) {
            Ok(v) => {
                self.last = v;
                self.last_ns = Some(now);
                self.counters.twists += 1;
                self.stopped = false;
                // A writer that stamps its samples: the round trip starts when it commanded.
                if let (Some(r), true) = (&mut self.round_trips, source_ns > 0) {
                    let commanded = realtime_to_monotonic_ns(source_ns).min(now);
                    r.command_ns.push(now - commanded);
                    if self.unreflected.len() == UNREFLECTED {
                        self.unreflected.pop_front();
                    }
                    self.unreflected.push_back((now, commanded));
                }
            }
            Err(why) => {
                self.counters.refused += 1;
                if dds::log_now_and_then(self.counters.refused) {
                    tracing::warn!(refused = self.counters.refused, "cmd_vel refused: {why}: {t:?}");
                }
            }
        }
    }

    fn send(&mut self, o: &Odometry) {
        let ros_stamp_ns = realtime_now_ns();
        match self.odom.write(ros_odometry(o, ros_stamp_ns), None) {
            Ok(()) => self.counters.odometry += u64::from(self.seen_any),
            Err(e) => return tracing::warn!("odometry not sent: {e:?}"),
        }
        let measured = o.header.stamp_ns;
        let reflected = self
            .unreflected
            .iter()
            .take_while(|(taken, _)| *taken <= measured)
            .count();
        let commands = self.unreflected.drain(..reflected).map(|(_, c)| c).collect();
        if self.sent.len() == REMEMBERED {
            self.sent.pop_front();
        }
        self.sent.push_back(Sent {
            ros_stamp_ns,
            sent_ns: monotonic_now_ns(),
            commands,
        });
    }
}

/// moca's odometry as the driver publishes it: stamped `ros_stamp_ns` (ROS time), pose in
/// `odom`, twist in `base_footprint`.
pub fn ros_odometry(o: &Odometry, ros_stamp_ns: u64) -> RosOdometry {
    let mut m = RosOdometry {
        header: Header {
            stamp: ros2_msgs::time_of_ns(ros_stamp_ns),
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
