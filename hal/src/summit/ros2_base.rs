//! The `ros2` base backend: the Summit's Robotnik driver over ROS 2. A thread of its own owns
//! the DDS participant: it publishes each new twist the base loop hands it on `cmd_vel`
//! (`geometry_msgs/Twist`) and takes the driver's `nav_msgs/Odometry`. The loop and that
//! thread meet in two latest-value slots ([`moca_runtime::slot`]): `write_twist` and
//! `read_odometry` copy a few words and read the clock, with no lock and no allocation, so a
//! DDS stall shows in the loop as odometry growing old (the base's safe output), never as an
//! overrun.
//!
//! Odometry whose bytes do not decode, that is not a finite planar pose and twist, or whose
//! pose jumps farther than the base can move between two messages, is not taken: it is counted
//! and logged, and the loop sees the odometry age. A peer that announces another type on our
//! topics (DDS never matches it) is named in the log. Odometry older than
//! `odometry_timeout_ms` is a [`HalError::Stale`]; the base node then commands zero.
//!
//! Each twist's DDS source timestamp is when the loop commanded it, and each odometry reading
//! keeps the driver's `header.stamp`: a driver can measure the round trip from them.

use crate::devices::{Base, HalError};
use crate::summit::dds::{self, DdsError, PeerTypeWatch, Ros2Config};
use crate::summit::ros2_msgs::{self, Twist, Vector3};
use moca_msgs::Odometry;
use moca_runtime::clock::{monotonic_now_ns, monotonic_to_realtime_ns, Clock};
use moca_runtime::slot::{f64_words, words_f64, LatestSlot, SlotRead};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

const DEVICE: &str = "ros2 base";

/// How the backend reaches the driver.
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2BaseConfig {
    /// The ROS 2 graph: domain, topics, interface.
    pub ros: Ros2Config,
    /// Odometry older than this is stale (ms).
    pub odometry_timeout_ms: u64,
    /// The DDS thread's period: how often it looks for a new twist and for odometry (us).
    pub period_us: u64,
    /// The farthest the base can move between two odometry messages (m): a jump beyond it is
    /// refused.
    pub max_jump_m: f64,
}

impl Default for Ros2BaseConfig {
    /// Robotnik's topics; odometry stale after 100 ms (ten of the driver's 100 Hz periods); a
    /// 1 ms DDS period (the base loop's); jumps beyond 0.5 m refused (1.5 m/s for a third of a
    /// second).
    fn default() -> Self {
        Self {
            ros: Ros2Config::default(),
            odometry_timeout_ms: 100,
            period_us: 1000,
            max_jump_m: 0.5,
        }
    }
}

/// What the DDS side counted.
#[derive(Debug, Default)]
struct Ros2Counters {
    twists: AtomicU64,
    odometry: AtomicU64,
    refused: AtomicU64,
    malformed: AtomicU64,
    wrong_type_peers: AtomicU64,
    errors: AtomicU64,
}

/// What the DDS side counted, read at once.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Ros2Counts {
    /// Twists published.
    pub twists: u64,
    /// Odometry messages taken.
    pub odometry: u64,
    /// Odometry messages refused (not finite, not a unit quaternion, or a jump).
    pub refused: u64,
    /// Odometry samples whose bytes did not decode (malformed CDR).
    pub malformed: u64,
    /// Peers' endpoints on our topics that announce another type (never matched).
    pub wrong_type_peers: u64,
    /// DDS calls that failed.
    pub errors: u64,
}

struct Shared {
    twist: LatestSlot<3>,
    /// pose, twist, and the driver's stamp (ns of ROS time) as its bits.
    odometry: LatestSlot<7>,
    stop: AtomicBool,
    counters: Ros2Counters,
}

/// The Summit over ROS 2.
pub struct Ros2Base {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    clock: Box<dyn Clock>,
    timeout_ns: u64,
}

/// A ROS odometry message as the base's planar odometry (pose x, y, yaw; twist vx, vy, wz), or
/// why not.
pub fn planar(o: &ros2_msgs::Odometry) -> Result<[f64; 6], &'static str> {
    let p = &o.pose.pose;
    let t = &o.twist.twist;
    let q = &p.orientation;
    let v = [
        p.position.x,
        p.position.y,
        q.x,
        q.y,
        q.z,
        q.w,
        t.linear.x,
        t.linear.y,
        t.angular.z,
    ];
    if !v.iter().all(|x| x.is_finite()) {
        return Err("a value that is not finite");
    }
    let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    if (norm - 1.0).abs() > 1e-3 {
        return Err("an orientation that is not a unit quaternion");
    }
    Ok([
        p.position.x,
        p.position.y,
        ros2_msgs::yaw_of(q),
        t.linear.x,
        t.linear.y,
        t.angular.z,
    ])
}

fn warn_now_and_then(counter: &AtomicU64, what: &str) {
    let n = counter.fetch_add(1, Ordering::Relaxed) + 1;
    if dds::log_now_and_then(n) {
        tracing::warn!(count = n, "{DEVICE}: {what}");
    }
}

/// How often (in DDS periods) discovery is looked at for peers of another type.
const WATCH_EVERY: u64 = 250;

fn twist_of(v: &[f64; 3]) -> Twist {
    Twist {
        linear: Vector3 {
            x: v[0],
            y: v[1],
            z: 0.0,
        },
        angular: Vector3 {
            x: 0.0,
            y: 0.0,
            z: v[2],
        },
    }
}

/// Judges one odometry message and hands it to the loop when it is good.
fn take_odometry(s: &Shared, o: &ros2_msgs::Odometry, last_pose: &mut Option<[f64; 2]>, max_jump: f64) {
    let v = match planar(o) {
        Ok(v) => v,
        Err(why) => return warn_now_and_then(&s.counters.refused, &format!("odometry refused: {why}")),
    };
    let jump = last_pose.map_or(0.0, |p| (v[0] - p[0]).hypot(v[1] - p[1]));
    // The next message is judged against this one either way: a driver that reset its odometry
    // is followed again.
    *last_pose = Some([v[0], v[1]]);
    if jump > max_jump {
        return warn_now_and_then(
            &s.counters.refused,
            &format!("odometry refused: its pose jumped {jump:.2} m"),
        );
    }
    let mut words = [0u64; 7];
    words[..6].copy_from_slice(&f64_words(&v));
    words[6] = ros2_msgs::stamp_ns(&o.header.stamp);
    s.odometry.write(&words, monotonic_now_ns());
    s.counters.odometry.fetch_add(1, Ordering::Relaxed);
}

impl Ros2Base {
    /// Joins the ROS 2 graph of `cfg` and starts the DDS thread; `clock` judges the odometry's
    /// age.
    pub fn open(cfg: Ros2BaseConfig, clock: Box<dyn Clock>) -> Result<Self, HalError> {
        let fault = |e: DdsError| HalError::Fault {
            device: DEVICE,
            reason: e.to_string(),
        };
        if !(cfg.max_jump_m.is_finite() && cfg.max_jump_m > 0.0) || cfg.period_us == 0 {
            return Err(HalError::Fault {
                device: DEVICE,
                reason: format!(
                    "max_jump_m {} and period_us {} must be positive",
                    cfg.max_jump_m, cfg.period_us
                ),
            });
        }
        let participant = dds::participant(&cfg.ros).map_err(fault)?;
        let writer = dds::writer::<Twist>(&participant, &cfg.ros.cmd_vel, ros2_msgs::TWIST_TYPE, 1).map_err(fault)?;
        let reader = dds::reader::<ros2_msgs::Odometry>(&participant, &cfg.ros.odom, ros2_msgs::ODOMETRY_TYPE, 10)
            .map_err(fault)?;
        let shared = Arc::new(Shared {
            twist: LatestSlot::new(),
            odometry: LatestSlot::new(),
            stop: AtomicBool::new(false),
            counters: Ros2Counters::default(),
        });
        let s = shared.clone();
        let period = std::time::Duration::from_micros(cfg.period_us);
        let max_jump = cfg.max_jump_m;
        let watch = PeerTypeWatch::new(
            &participant,
            &[
                (&cfg.ros.cmd_vel, ros2_msgs::TWIST_TYPE),
                (&cfg.ros.odom, ros2_msgs::ODOMETRY_TYPE),
            ],
        )
        .map_err(fault)?;
        let thread = std::thread::Builder::new()
            .name("ros2 base dds".into())
            .spawn(move || {
                let _participant = participant;
                let mut sent = 0u64;
                let mut last_pose: Option<[f64; 2]> = None;
                for period_count in 0u64.. {
                    let stopping = s.stop.load(Ordering::Relaxed);
                    if let SlotRead::Value { words, count, stamp_ns } = s.twist.read() {
                        if count != sent || stopping {
                            sent = count;
                            // Stopping, the last word is zero: the robot is left still.
                            let v = if stopping { [0.0; 3] } else { words_f64(&words) };
                            // The source timestamp is when the loop commanded it, on the
                            // clock DDS timestamps are on.
                            let commanded = if stopping { monotonic_now_ns() } else { stamp_ns };
                            let at = dds::ns_time(monotonic_to_realtime_ns(commanded));
                            match writer.write_w_timestamp(twist_of(&v), None, at) {
                                Ok(()) => {
                                    s.counters.twists.fetch_add(1, Ordering::Relaxed);
                                }
                                Err(e) => warn_now_and_then(&s.counters.errors, &format!("cmd_vel not sent: {e:?}")),
                            }
                        }
                    }
                    if stopping {
                        return;
                    }
                    if period_count.is_multiple_of(WATCH_EVERY) {
                        for m in watch.poll() {
                            s.counters.wrong_type_peers.fetch_add(1, Ordering::Relaxed);
                            tracing::warn!("{DEVICE}: {m}");
                        }
                    }
                    match dds::take(&reader, 16) {
                        Ok(taken) => {
                            for _ in 0..taken.malformed {
                                warn_now_and_then(
                                    &s.counters.malformed,
                                    &format!(
                                        "odometry refused: a sample that does not decode as {} (malformed CDR)",
                                        ros2_msgs::ODOMETRY_TYPE
                                    ),
                                );
                            }
                            for (o, _) in taken.samples {
                                take_odometry(&s, &o, &mut last_pose, max_jump);
                            }
                        }
                        Err(e) => warn_now_and_then(&s.counters.errors, &format!("odometry not taken: {e}")),
                    }
                    std::thread::sleep(period);
                }
            })
            .map_err(|e| HalError::Fault {
                device: DEVICE,
                reason: format!("cannot start the DDS thread: {e}"),
            })?;
        Ok(Self {
            shared,
            thread: Some(thread),
            clock,
            timeout_ns: cfg.odometry_timeout_ms * 1_000_000,
        })
    }

    /// What the DDS side counted.
    pub fn counters(&self) -> Ros2Counts {
        let c = &self.shared.counters;
        let n = |a: &AtomicU64| a.load(Ordering::Relaxed);
        Ros2Counts {
            twists: n(&c.twists),
            odometry: n(&c.odometry),
            refused: n(&c.refused),
            malformed: n(&c.malformed),
            wrong_type_peers: n(&c.wrong_type_peers),
            errors: n(&c.errors),
        }
    }
}

impl Base for Ros2Base {
    fn write_twist(&mut self, twist: &[f64; 3]) -> Result<(), HalError> {
        if !twist.iter().all(|v| v.is_finite()) {
            return Err(HalError::Fault {
                device: DEVICE,
                reason: "non-finite velocity command".into(),
            });
        }
        self.shared.twist.write(&f64_words(twist), self.clock.now_ns());
        Ok(())
    }

    fn read_odometry(&mut self) -> Result<Option<Odometry>, HalError> {
        match self.shared.odometry.read() {
            SlotRead::Empty => Ok(None),
            // The DDS thread writing through every try: this cycle goes without.
            SlotRead::Busy => Ok(None),
            SlotRead::Value { words, stamp_ns, count } => {
                let age = self.clock.now_ns().saturating_sub(stamp_ns);
                if age > self.timeout_ns {
                    return Err(HalError::Stale {
                        device: DEVICE,
                        age_ms: age / 1_000_000,
                    });
                }
                let mut v = [0u64; 6];
                v.copy_from_slice(&words[..6]);
                let v = words_f64(&v);
                let mut o = Odometry {
                    pose: [v[0], v[1], v[2]],
                    twist: [v[3], v[4], v[5]],
                    device_stamp_ns: words[6],
                    ..Odometry::default()
                };
                o.header.seq = count;
                o.header.stamp_ns = stamp_ns;
                Ok(Some(o))
            }
        }
    }
}

impl Drop for Ros2Base {
    /// The DDS thread sends a zero twist and ends.
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
