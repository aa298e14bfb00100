//! The Summit-XL Steel's plant in the sim world: a velocity-controlled omnidirectional base whose drives
//! follow the command with a first-order lag inside the base's acceleration and speed
//! limits and the mecanum wheels' speed limit (all four scale down together, REFERENCE.md),
//! a command watchdog, odometry that drifts (scale error, yaw drift, noise), and the
//! footprint's collisions with the world's obstacles, detected and counted.

use crate::devices::HalError;
use crate::sim::geometry::{Circle, Rect};
use crate::sim::rng::Rng;
use moca_msgs::Odometry;
use serde::Deserialize;

/// The base's parameters (`[base]` of a scenario); a key left out takes its default.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BasePlantConfig {
    /// Start pose (x, y, yaw) in the world.
    pub initial_pose: [f64; 3],
    /// Time constant of the drives' velocity response (s).
    pub lag: f64,
    /// Planar speed limit (m/s).
    pub linear_speed: f64,
    /// Planar acceleration limit (m/s^2).
    pub linear_acceleration: f64,
    /// Yaw rate limit (rad/s).
    pub angular_speed: f64,
    /// Yaw acceleration limit (rad/s^2).
    pub angular_acceleration: f64,
    /// Wheel base and track width (m).
    pub wheel_base: f64,
    /// Track width (m).
    pub track_width: f64,
    /// Wheel diameter (m).
    pub wheel_diameter: f64,
    /// Wheel speed limit (rad/s).
    pub wheel_speed_max: f64,
    /// A command older than this stops the base (s).
    pub watchdog: f64,
    /// Footprint length and width (m), centred on the base frame.
    pub footprint: [f64; 2],
    /// Odometry's scale error on the planar speed (0.01: it reads 1 % more).
    pub odometry_scale_error: f64,
    /// Odometry's yaw drift per metre travelled (rad/m).
    pub odometry_yaw_drift: f64,
    /// Standard deviation of the noise on the odometry's measured twist (m/s, rad/s).
    pub odometry_noise: f64,
    /// How often the driver publishes its odometry (Hz).
    pub odometry_rate_hz: f64,
}

impl Default for BasePlantConfig {
    /// Robotnik's figures (REFERENCE.md); the lag, the footprint width and the odometry's
    /// errors are assumptions (the paper gives the length, about 0.6 m).
    fn default() -> Self {
        Self {
            initial_pose: [0.0; 3],
            lag: 0.05,
            linear_speed: 1.5,
            linear_acceleration: 3.0,
            angular_speed: 3.0,
            angular_acceleration: 3.0,
            wheel_base: 0.445,
            track_width: 0.415,
            wheel_diameter: 0.25,
            wheel_speed_max: 27.27,
            watchdog: 0.2,
            footprint: [0.6, 0.55],
            odometry_scale_error: 0.0,
            odometry_yaw_drift: 0.0,
            odometry_noise: 0.0,
            odometry_rate_hz: 100.0,
        }
    }
}

/// Collisions logged at most (the count goes on).
pub const MAX_HITS: usize = 64;

/// The start of a collision: when, where, and what the footprint touched.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Sim time (s).
    pub time_s: f64,
    /// The base's true pose (x, y, yaw).
    pub pose: [f64; 3],
    /// Index of the scenario's obstacle touched, if one was.
    pub obstacle: Option<usize>,
    /// Index of the person touched (0: the partner, then the walkers), if one was.
    pub person: Option<usize>,
}

/// The base plant.
#[derive(Debug, Clone)]
pub struct BasePlant {
    cfg: BasePlantConfig,
    pose: [f64; 3],
    twist: [f64; 3],
    command: [f64; 3],
    command_age: f64,
    odom_pose: [f64; 3],
    odom_twist: [f64; 3],
    time_ns: u64,
    in_collision: bool,
    collisions: u32,
    collision_time: f64,
    hits: Vec<Hit>,
    rng: Rng,
}

/// The four mecanum wheel speeds (rad/s) of a body twist: front-right, front-left,
/// back-left, back-right (REFERENCE.md).
pub fn wheel_speeds(cfg: &BasePlantConfig, twist: &[f64; 3]) -> [f64; 4] {
    let l = (cfg.wheel_base + cfg.track_width) / 2.0;
    let r = cfg.wheel_diameter / 2.0;
    let [vx, vy, w] = *twist;
    [
        (vx + vy + l * w) / r,
        (vx - vy - l * w) / r,
        (vx + vy - l * w) / r,
        (vx - vy + l * w) / r,
    ]
}

impl BasePlant {
    /// At `cfg.initial_pose`, at rest, odometry starting there.
    pub fn new(cfg: BasePlantConfig, seed: u64) -> Self {
        Self {
            pose: cfg.initial_pose,
            twist: [0.0; 3],
            command: [0.0; 3],
            command_age: 0.0,
            odom_pose: cfg.initial_pose,
            odom_twist: [0.0; 3],
            time_ns: 0,
            in_collision: false,
            collisions: 0,
            collision_time: 0.0,
            hits: Vec::with_capacity(MAX_HITS),
            rng: Rng::new(seed, 0xBA5E),
            cfg,
        }
    }

    /// The true pose in the world (x, y, yaw).
    pub fn pose(&self) -> [f64; 3] {
        self.pose
    }

    /// The true body twist.
    pub fn twist(&self) -> [f64; 3] {
        self.twist
    }

    /// The footprint at the true pose.
    pub fn footprint(&self) -> Rect {
        Rect {
            center: [self.pose[0], self.pose[1]],
            size: self.cfg.footprint,
            yaw: self.pose[2],
        }
    }

    /// Collisions started so far, and the time spent in collision (s).
    pub fn collisions(&self) -> (u32, f64) {
        (self.collisions, self.collision_time)
    }

    /// The first `MAX_HITS` collisions.
    pub fn hits(&self) -> &[Hit] {
        &self.hits
    }

    /// The command after the wheel-speed limit: all four wheels scale down together.
    fn wheel_limited(&self, cmd: [f64; 3]) -> [f64; 3] {
        let w = wheel_speeds(&self.cfg, &cmd);
        let worst = w.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if worst > self.cfg.wheel_speed_max {
            let s = self.cfg.wheel_speed_max / worst;
            [cmd[0] * s, cmd[1] * s, cmd[2] * s]
        } else {
            cmd
        }
    }

    /// Advances by `dt`; `boxes` and `people` are the world's obstacles at this time.
    pub fn step(&mut self, dt: f64, boxes: &[Rect], people: &[Circle]) {
        let c = &self.cfg;
        self.command_age += dt;
        let cmd = if self.command_age > c.watchdog {
            [0.0; 3]
        } else {
            self.wheel_limited(self.command)
        };
        // Speed limits, then the drive lag bounded by the acceleration limits.
        let speed = cmd[0].hypot(cmd[1]);
        let s = if speed > c.linear_speed {
            c.linear_speed / speed
        } else {
            1.0
        };
        let target = [cmd[0] * s, cmd[1] * s, cmd[2].clamp(-c.angular_speed, c.angular_speed)];
        let k = (dt / c.lag).min(1.0);
        let mut dv = [(target[0] - self.twist[0]) * k, (target[1] - self.twist[1]) * k];
        let dv_norm = dv[0].hypot(dv[1]);
        let dv_max = c.linear_acceleration * dt;
        if dv_norm > dv_max {
            dv = [dv[0] * dv_max / dv_norm, dv[1] * dv_max / dv_norm];
        }
        let dw = ((target[2] - self.twist[2]) * k).clamp(-c.angular_acceleration * dt, c.angular_acceleration * dt);
        self.twist = [self.twist[0] + dv[0], self.twist[1] + dv[1], self.twist[2] + dw];
        let integrate = |pose: &mut [f64; 3], tw: &[f64; 3]| {
            // Midpoint yaw for the planar part.
            let yaw = pose[2] + 0.5 * tw[2] * dt;
            let (sn, cs) = yaw.sin_cos();
            pose[0] += (cs * tw[0] - sn * tw[1]) * dt;
            pose[1] += (sn * tw[0] + cs * tw[1]) * dt;
            pose[2] += tw[2] * dt;
        };
        integrate(&mut self.pose, &self.twist.clone());
        // Odometry: the wheels' view, with its errors.
        let n = c.odometry_noise;
        let scale = 1.0 + c.odometry_scale_error;
        let travelled = self.twist[0].hypot(self.twist[1]) * dt;
        self.odom_twist = [
            self.twist[0] * scale + self.rng.normal(n),
            self.twist[1] * scale + self.rng.normal(n),
            self.twist[2] + c.odometry_yaw_drift * travelled / dt + self.rng.normal(n),
        ];
        integrate(&mut self.odom_pose, &self.odom_twist.clone());
        self.time_ns += (dt * 1e9).round() as u64;
        let fp = self.footprint();
        let hit = boxes.iter().any(|b| fp.overlaps(b)) || people.iter().any(|p| fp.overlaps_circle(p));
        if hit {
            if !self.in_collision {
                self.collisions += 1;
                if self.hits.len() < MAX_HITS {
                    self.hits.push(Hit {
                        time_s: self.time_ns as f64 * 1e-9,
                        pose: self.pose,
                        obstacle: boxes.iter().position(|b| fp.overlaps(b)),
                        person: people.iter().position(|p| fp.overlaps_circle(p)),
                    });
                }
            }
            self.collision_time += dt;
        }
        self.in_collision = hit;
    }
}

impl BasePlant {
    /// A body twist from the base's driver (vx, vy in m/s, yaw rate in rad/s); the drive
    /// stops when none came for `watchdog` seconds.
    pub fn command(&mut self, twist: &[f64; 3]) -> Result<(), HalError> {
        if !twist.iter().all(|v| v.is_finite()) {
            return Err(HalError::Fault {
                device: "sim base",
                reason: "non-finite velocity command".into(),
            });
        }
        self.command = *twist;
        self.command_age = 0.0;
        Ok(())
    }

    /// The odometry now: the wheels' view, with its errors (header left for its writer).
    pub fn odometry(&self) -> Odometry {
        Odometry {
            pose: self.odom_pose,
            twist: self.odom_twist,
            ..Odometry::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_velocity_step_is_followed_with_the_lag() {
        let cfg = BasePlantConfig {
            linear_acceleration: 100.0, // out of the way: the lag alone
            ..BasePlantConfig::default()
        };
        let mut b = BasePlant::new(cfg, 1);
        let dt = 1e-3;
        let mut t63 = None;
        for k in 1..=500 {
            b.command(&[0.5, 0.0, 0.0]).unwrap();
            b.step(dt, &[], &[]);
            if t63.is_none() && b.twist()[0] >= 0.5 * (1.0 - (-1.0f64).exp()) {
                t63 = Some(k as f64 * dt);
            }
        }
        let t63 = t63.unwrap();
        assert!((t63 - cfg.lag).abs() <= 2.0 * dt, "63 % at {t63} s, lag {} s", cfg.lag);
        assert!((b.twist()[0] - 0.5).abs() < 1e-3);
    }

    #[test]
    fn limits_bound_the_response() {
        let cfg = BasePlantConfig::default();
        let mut b = BasePlant::new(cfg, 1);
        let dt = 1e-3;
        let mut last = [0.0; 3];
        for _ in 0..3000 {
            b.command(&[5.0, 5.0, 10.0]).unwrap();
            b.step(dt, &[], &[]);
            let t = b.twist();
            assert!(t[0].hypot(t[1]) <= cfg.linear_speed + 1e-9);
            assert!((t[0] - last[0]).hypot(t[1] - last[1]) <= cfg.linear_acceleration * dt + 1e-9);
            let w = wheel_speeds(&cfg, &t);
            assert!(w.iter().all(|v| v.abs() <= cfg.wheel_speed_max + 1e-9), "{w:?}");
            last = t;
        }
        // The watchdog: no command for 0.2 s and the base stops.
        for _ in 0..1500 {
            b.step(dt, &[], &[]);
        }
        assert!(b.twist().iter().all(|v| v.abs() < 1e-4), "{:?}", b.twist());
    }

    #[test]
    fn the_wheels_saturate_together() {
        let cfg = BasePlantConfig {
            wheel_speed_max: 10.0,
            ..BasePlantConfig::default()
        };
        let mut b = BasePlant::new(cfg, 1);
        for _ in 0..2000 {
            b.command(&[1.0, 0.5, 0.5]).unwrap();
            b.step(1e-3, &[], &[]);
        }
        let t = b.twist();
        let w = wheel_speeds(&cfg, &t);
        let worst = w.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!((worst - 10.0).abs() < 1e-6, "{w:?}");
        // Scaled as a whole: the command's proportions kept.
        assert!(
            (t[0] / t[1] - 2.0).abs() < 1e-6 && (t[2] / t[0] - 0.5).abs() < 1e-6,
            "{t:?}"
        );
    }

    #[test]
    fn touching_a_box_is_a_collision_counted_once() {
        let mut b = BasePlant::new(BasePlantConfig::default(), 1);
        let wall = Rect {
            center: [1.0, 0.0],
            size: [0.2, 2.0],
            yaw: 0.0,
        };
        let dt = 1e-3;
        let mut first_contact = None;
        for k in 0..3000 {
            b.command(&[0.3, 0.0, 0.0]).unwrap();
            b.step(dt, &[wall], &[]);
            if first_contact.is_none() && b.collisions().0 > 0 {
                first_contact = Some((k, b.pose()[0]));
            }
        }
        let (_, x) = first_contact.expect("the base drove into the wall");
        // Contact when the front (x + 0.3) reaches the wall's face at 0.9.
        assert!((x + 0.3 - 0.9).abs() < 1e-3, "contact at x = {x}");
        assert_eq!(b.collisions().0, 1, "one collision, however long it lasts");
        assert!(b.collisions().1 > 0.0);
    }

    #[test]
    fn odometry_drifts_as_configured() {
        let cfg = BasePlantConfig {
            odometry_scale_error: 0.02,
            ..BasePlantConfig::default()
        };
        let mut b = BasePlant::new(cfg, 1);
        for _ in 0..5000 {
            b.command(&[0.5, 0.0, 0.0]).unwrap();
            b.step(1e-3, &[], &[]);
        }
        let odo = b.odometry();
        assert!((odo.pose[0] / b.pose()[0] - 1.02).abs() < 1e-9);
    }
}
