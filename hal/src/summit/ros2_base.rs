//! The `ros2` base backend: the Summit's Robotnik driver over ROS 2. A thread of its own owns
//! the DDS participant: it publishes each new twist the base loop hands it on `cmd_vel`
//! (`geometry_msgs/Twist`) and takes the driver's `nav_msgs/Odometry`. The loop and that
//! thread meet in two latest-value slots ([`moca_runtime::slot`]): `write_twist` and
//! `read_odometry` copy a few words and read the clock, with no lock and no allocation, so a
//! DDS stall shows in the loop as odometry growing old (the base's safe output), never as an
//! overrun.
//!
//! Odometry that is not a finite planar pose and twist, or whose pose jumps farther than the
//! base can move between two messages, is not taken: it is counted and logged, and the loop
//! sees the odometry age. Odometry older than `odometry_timeout_ms` is a
//! [`HalError::Stale`]; the base node then commands zero.

use crate::devices::{Base, HalError};
use crate::summit::dds::{self, DdsError, Ros2Config};
use crate::summit::ros2_msgs::{self, Twist, Vector3};
use dust_dds::infrastructure::sample_info::{ANY_INSTANCE_STATE, ANY_SAMPLE_STATE, ANY_VIEW_STATE};
use moca_msgs::Odometry;
use moca_runtime::clock::{monotonic_now_ns, Clock};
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
pub struct Ros2Counters {
    /// Twists published.
    pub twists: AtomicU64,
    /// Odometry messages taken.
    pub odometry: AtomicU64,
    /// Odometry messages refused (not finite, or a jump).
    pub refused: AtomicU64,
    /// DDS calls that failed.
    pub errors: AtomicU64,
}

struct Shared {
    twist: LatestSlot<3>,
    odometry: LatestSlot<6>,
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
    // The first, then every hundredth: a peer that sends nothing but garbage is named without
    // flooding the log.
    if n == 1 || n.is_multiple_of(100) {
        tracing::warn!(count = n, "{DEVICE}: {what}");
    }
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
        let thread = std::thread::Builder::new()
            .name("ros2 base dds".into())
            .spawn(move || {
                let _participant = participant;
                let mut sent = 0u64;
                let mut last_pose: Option<[f64; 2]> = None;
                loop {
                    let stopping = s.stop.load(Ordering::Relaxed);
                    if let SlotRead::Value { words, count, .. } = s.twist.read() {
                        if count != sent || stopping {
                            sent = count;
                            // Stopping, the last word is zero: the robot is left still.
                            let v = if stopping { [0.0; 3] } else { words_f64(&words) };
                            let twist = Twist {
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
                            };
                            match writer.write(twist, None) {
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
                    if let Ok(samples) = reader.take(16, ANY_SAMPLE_STATE, ANY_VIEW_STATE, ANY_INSTANCE_STATE) {
                        for o in samples.into_iter().filter_map(|x| x.data) {
                            match planar(&o) {
                                Ok(v) => {
                                    let jump = last_pose.map_or(0.0, |p| (v[0] - p[0]).hypot(v[1] - p[1]));
                                    if jump > max_jump {
                                        warn_now_and_then(
                                            &s.counters.refused,
                                            &format!("odometry refused: its pose jumped {jump:.2} m"),
                                        );
                                        // The next message is judged against this one: a
                                        // driver that reset its odometry is followed again.
                                        last_pose = Some([v[0], v[1]]);
                                        continue;
                                    }
                                    last_pose = Some([v[0], v[1]]);
                                    s.odometry.write(&f64_words(&v), monotonic_now_ns());
                                    s.counters.odometry.fetch_add(1, Ordering::Relaxed);
                                }
                                Err(why) => warn_now_and_then(&s.counters.refused, &format!("odometry refused: {why}")),
                            }
                        }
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

    /// What the DDS side counted: twists sent, odometry taken and refused, DDS errors.
    pub fn counters(&self) -> [u64; 4] {
        let c = &self.shared.counters;
        [
            c.twists.load(Ordering::Relaxed),
            c.odometry.load(Ordering::Relaxed),
            c.refused.load(Ordering::Relaxed),
            c.errors.load(Ordering::Relaxed),
        ]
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
                let v = words_f64(&words);
                let mut o = Odometry {
                    pose: [v[0], v[1], v[2]],
                    twist: [v[3], v[4], v[5]],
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
