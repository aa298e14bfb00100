//! The scenario file (`config/scenarios/*.toml`; the format is in `config/README.md`): the
//! world's plants and sensors, its obstacles and people, the partner's script, the toolbox and
//! the carriage; validated on reading, naming the offending key.

use crate::sim::arm::{ArmPlantConfig, ArmPlantError};
use crate::sim::base::BasePlantConfig;
use crate::sim::camera::CameraModelConfig;
use crate::sim::geometry::Rect;
use crate::sim::gripper::GripperPlantConfig;
use crate::sim::laser::LaserModelConfig;
use serde::Deserialize;

/// A scenario file (`config/scenarios/*.toml`; the format is in `config/README.md`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name, for reports.
    pub name: String,
    /// Simulated duration (s).
    pub duration: f64,
    /// Default seed of the randomness.
    #[serde(default)]
    pub seed: u64,
    /// The arm plant.
    #[serde(default)]
    pub arm: ArmPlantConfig,
    /// The base plant.
    #[serde(default)]
    pub base: BasePlantConfig,
    /// The camera.
    #[serde(default)]
    pub camera: CameraModelConfig,
    /// The laser.
    #[serde(default)]
    pub laser: LaserModelConfig,
    /// The hand.
    #[serde(default)]
    pub gripper: GripperPlantConfig,
    /// Static boxes.
    #[serde(default)]
    pub obstacle: Vec<Rect>,
    /// Other people walking.
    #[serde(default)]
    pub walker: Vec<WalkerConfig>,
    /// The partner.
    pub partner: PartnerConfig,
    /// The object to carry.
    pub toolbox: ToolboxConfig,
    /// Where the robot carries it, in the base frame (m).
    pub carriage: [f64; 3],
}

/// A person walking a path (a moving obstacle).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WalkerConfig {
    /// Waypoints (m).
    pub path: Vec<[f64; 2]>,
    /// Walking speed (m/s).
    pub speed: f64,
    /// Back to the first waypoint after the last.
    #[serde(default)]
    pub looped: bool,
    /// Body height (m); the skeleton scales with it.
    #[serde(default = "default_height")]
    pub height: f64,
}

/// The partner and their script.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartnerConfig {
    /// Start position (m).
    pub start: [f64; 2],
    /// Start heading (rad).
    #[serde(default)]
    pub heading: f64,
    /// Body height (m); the skeleton scales with it.
    #[serde(default = "default_height")]
    pub height: f64,
    /// The script, in order.
    pub step: Vec<PartnerStep>,
}

fn default_height() -> f64 {
    1.75
}

/// One step of the partner's script.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PartnerStep {
    /// Walk straight to a point.
    Walk {
        /// Where (m).
        to: [f64; 2],
        /// How fast (m/s).
        speed: f64,
    },
    /// Stand still.
    Pause {
        /// How long (s).
        seconds: f64,
    },
    /// Push the end effector toward `target` (world, m) with at most `max_force` (N); when it
    /// has been within `tolerance` for half a second, press the button. The partner walks
    /// along beside the hand: at `GUIDE_REACH` from it, on the side (in the robot's frame)
    /// where they stood when the step began, and clear of the robot's footprint.
    Guide {
        /// Where the hand should go.
        target: [f64; 3],
        /// How close is there (m).
        #[serde(default = "default_tolerance")]
        tolerance: f64,
        /// Bound of the push (N).
        #[serde(default = "default_max_force")]
        max_force: f64,
    },
    /// Wait, facing the robot, until its end effector is within `within` (x-y, m): a worker
    /// leading the robot looks back for it; after `patience` seconds they walk back toward it
    /// at `speed` until it is within reach.
    WaitRobot {
        /// How close (m).
        within: f64,
        /// How long before walking back (s).
        #[serde(default = "default_patience")]
        patience: f64,
        /// Walking back (m/s).
        #[serde(default = "default_return_speed")]
        speed: f64,
    },
    /// Turn on the spot to face `heading` (rad, world) at `speed` (rad/s).
    Turn {
        /// The heading to face.
        heading: f64,
        /// How fast (rad/s).
        speed: f64,
    },
    /// Stand still for `seconds` where the camera does not detect them (behind a shelf, in
    /// glare); the laser still sees them.
    Unseen {
        /// How long (s).
        seconds: f64,
    },
    /// Wait for a world event.
    WaitFor {
        /// The event.
        event: WorldEvent,
    },
}

fn default_tolerance() -> f64 {
    0.04
}

fn default_max_force() -> f64 {
    10.0
}

fn default_patience() -> f64 {
    8.0
}

fn default_return_speed() -> f64 {
    0.4
}

/// Events a partner can wait for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WorldEvent {
    /// The hand holds the toolbox.
    ToolboxHeld,
    /// The toolbox is on the carriage.
    ToolboxOnCarriage,
}

/// The toolbox.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ToolboxConfig {
    /// Its grasp point at start (world, m).
    pub position: [f64; 3],
    /// Mass (kg).
    pub mass: f64,
}

/// The slowest and the fastest a person of a scenario may walk or turn (m/s, rad/s), and why.
const MIN_WALKING: f64 = 0.01;
const MAX_WALKING: f64 = 3.0;
const WALKING: &str = "m/s; a person runs at 3 m/s";

/// A scenario file that cannot be used, naming what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// Not TOML, an unknown or missing key (toml's message names it).
    #[error(transparent)]
    Parse(#[from] toml::de::Error),
    /// A number that is not finite (`nan`, `inf`).
    #[error(transparent)]
    NotFinite(#[from] moca_model::values::NotFinite),
    /// A number outside its key's physical range.
    #[error(transparent)]
    OutOfRange(#[from] moca_model::values::OutOfRange),
    /// A value out of range.
    #[error("`{key}` {reason}")]
    Range {
        /// Dotted key.
        key: String,
        /// What it must be.
        reason: String,
    },
    /// The arm plant refused its parameters.
    #[error(transparent)]
    Arm(#[from] ArmPlantError),
    /// The camera's model cannot image with the robot's calibration.
    #[error(transparent)]
    Camera(#[from] crate::sim::camera::SingularCalibration),
}

impl WalkerConfig {
    /// Where the walker is `t` s after the start: its path walked at its speed, looped or
    /// standing at its end, as the world moves it.
    pub fn position_at(&self, t: f64) -> [f64; 2] {
        let back = self.looped.then(|| (self.path[self.path.len() - 1], self.path[0]));
        let legs: Vec<([f64; 2], [f64; 2])> = self.path.windows(2).map(|p| (p[0], p[1])).chain(back).collect();
        let length = |(a, b): &([f64; 2], [f64; 2])| (b[0] - a[0]).hypot(b[1] - a[1]);
        let total: f64 = legs.iter().map(length).sum();
        let mut d = self.speed * t.max(0.0);
        if self.looped && total > 0.0 {
            d %= total;
        }
        for leg in &legs {
            let (a, b) = leg;
            let l = length(leg);
            if d <= l {
                let f = if l > 0.0 { d / l } else { 0.0 };
                return [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
            }
            d -= l;
        }
        self.path[self.path.len() - 1]
    }
}

impl Scenario {
    /// Where the partner's script last walks them (their start if it never walks).
    pub fn partner_end(&self) -> [f64; 2] {
        self.partner
            .step
            .iter()
            .rev()
            .find_map(|st| match st {
                PartnerStep::Walk { to, .. } => Some(*to),
                _ => None,
            })
            .unwrap_or(self.partner.start)
    }

    /// The bound of the partner's push in their first guidance (N), if they guide the hand.
    pub fn guide_max_force(&self) -> Option<f64> {
        self.partner.step.iter().find_map(|s| match s {
            PartnerStep::Guide { max_force, .. } => Some(*max_force),
            _ => None,
        })
    }

    /// Parses and validates a scenario.
    pub fn parse(text: &str) -> Result<Scenario, ScenarioError> {
        let s: Scenario = toml::from_str(text)?;
        if let Some(e) = moca_model::values::first_not_finite(text) {
            return Err(e.into());
        }
        s.validate()?;
        Ok(s)
    }

    /// Every number within what the world it describes can be: the plants', the sensors', the
    /// people's (a bound's reason is given where it is not plain physics).
    fn ranges(&self) -> Result<(), moca_model::values::OutOfRange> {
        use moca_model::values::{within, Low::Closed, Low::Open};
        let b = &self.base;
        let c = &self.camera;
        let l = &self.laser;
        let g = &self.gripper;
        let a = &self.arm;
        let checks: [(&str, f64, moca_model::values::Low, f64, &str); 34] = [
            (
                "duration",
                self.duration,
                Closed(1e-3),
                86_400.0,
                "s: a tick at least, a day at most",
            ),
            ("base.initial_pose[0]", b.initial_pose[0], Closed(-1000.0), 1000.0, "m"),
            ("base.initial_pose[1]", b.initial_pose[1], Closed(-1000.0), 1000.0, "m"),
            ("base.initial_pose[2]", b.initial_pose[2], Closed(-100.0), 100.0, "rad"),
            ("base.lag", b.lag, Closed(0.0), 2.0, "s"),
            ("base.linear_speed", b.linear_speed, Open(0.0), 5.0, "m/s"),
            (
                "base.linear_acceleration",
                b.linear_acceleration,
                Open(0.0),
                50.0,
                "m/s^2",
            ),
            ("base.angular_speed", b.angular_speed, Open(0.0), 10.0, "rad/s"),
            (
                "base.angular_acceleration",
                b.angular_acceleration,
                Open(0.0),
                50.0,
                "rad/s^2",
            ),
            ("base.wheel_base", b.wheel_base, Open(0.0), 5.0, "m"),
            ("base.track_width", b.track_width, Open(0.0), 5.0, "m"),
            ("base.wheel_diameter", b.wheel_diameter, Open(0.0), 2.0, "m"),
            ("base.wheel_speed_max", b.wheel_speed_max, Open(0.0), 1000.0, "rad/s"),
            ("base.watchdog", b.watchdog, Open(0.0), 10.0, "s"),
            ("base.footprint[0]", b.footprint[0], Open(0.0), 5.0, "m"),
            ("base.footprint[1]", b.footprint[1], Open(0.0), 5.0, "m"),
            (
                "base.odometry_scale_error",
                b.odometry_scale_error,
                Closed(-0.5),
                0.5,
                "a share of the speed",
            ),
            (
                "base.odometry_yaw_drift",
                b.odometry_yaw_drift,
                Closed(-1.0),
                1.0,
                "rad/m",
            ),
            ("base.odometry_noise", b.odometry_noise, Closed(0.0), 1.0, "m/s, rad/s"),
            ("camera.pixel_noise", c.pixel_noise, Closed(0.0), 100.0, "px"),
            ("camera.dropout", c.dropout, Closed(0.0), 1.0, "a probability"),
            (
                "camera.false_positive_rate",
                c.false_positive_rate,
                Closed(0.0),
                1.0,
                "a probability",
            ),
            (
                "camera.min_distance",
                c.min_distance,
                Closed(0.0),
                c.max_distance,
                "m, at most max_distance",
            ),
            ("camera.max_distance", c.max_distance, Open(0.0), 100.0, "m"),
            (
                "camera.confidence[0]",
                c.confidence[0],
                Closed(0.0),
                c.confidence[1],
                "at most confidence[1]",
            ),
            ("camera.confidence[1]", c.confidence[1], Closed(0.0), 1.0, ""),
            ("laser.fov", l.fov, Open(0.0), std::f64::consts::TAU, "rad"),
            ("laser.range_max", l.range_max, Open(0.0), 100.0, "m"),
            ("laser.noise", l.noise, Closed(0.0), 1.0, "m"),
            ("gripper.close_time", g.close_time, Open(0.0), 60.0, "s"),
            ("gripper.open_time", g.open_time, Open(0.0), 60.0, "s"),
            (
                "gripper.grasp_tolerance",
                g.grasp_tolerance,
                Open(0.0),
                0.08,
                "m, the hand's stroke",
            ),
            ("arm.estimate_noise", a.estimate_noise, Closed(0.0), 10.0, "Nm"),
            ("partner.heading", self.partner.heading, Closed(-100.0), 100.0, "rad"),
        ];
        for (key, value, low, hi, why) in checks {
            within(key, value, low, hi, why)?;
        }
        for (i, w) in self.walker.iter().enumerate() {
            within(
                &format!("walker[{i}].speed"),
                w.speed,
                Closed(MIN_WALKING),
                MAX_WALKING,
                WALKING,
            )?;
        }
        for (i, step) in self.partner.step.iter().enumerate() {
            let speed = match step {
                PartnerStep::Walk { speed, .. }
                | PartnerStep::WaitRobot { speed, .. }
                | PartnerStep::Turn { speed, .. } => *speed,
                _ => continue,
            };
            let (max, why) = if matches!(step, PartnerStep::Turn { .. }) {
                (10.0, "rad/s")
            } else {
                (MAX_WALKING, WALKING)
            };
            within(
                &format!("partner.step[{i}].speed"),
                speed,
                Closed(MIN_WALKING),
                max,
                why,
            )?;
        }
        for (i, step) in self.partner.step.iter().enumerate() {
            if let PartnerStep::Pause { seconds } | PartnerStep::Unseen { seconds } = step {
                within(
                    &format!("partner.step[{i}].seconds"),
                    *seconds,
                    Closed(0.0),
                    86_400.0,
                    "at most a day",
                )?;
            }
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), ScenarioError> {
        use moca_model::values::{within, Low::Closed, Low::Open};
        self.ranges()?;
        let range = |key: String, reason: &str| {
            Err(ScenarioError::Range {
                key,
                reason: reason.to_string(),
            })
        };
        for (i, o) in self.obstacle.iter().enumerate() {
            for (k, side) in o.size.iter().enumerate() {
                within(&format!("obstacle[{i}].size[{k}]"), *side, Open(0.0), 1000.0, "m")?;
            }
        }
        for (i, w) in self.walker.iter().enumerate() {
            if w.path.len() < 2 {
                return range(
                    format!("walker[{i}].path"),
                    &format!("= {} waypoint(s): must be at least 2", w.path.len()),
                );
            }
            within(&format!("walker[{i}].height"), w.height, Open(1.0), 2.5, "m")?;
        }
        within("partner.height", self.partner.height, Open(1.0), 2.5, "m")?;
        for (i, step) in self.partner.step.iter().enumerate() {
            let key = |field: &str| format!("partner.step[{i}].{field}");
            match step {
                PartnerStep::Guide {
                    tolerance, max_force, ..
                } => {
                    within(&key("tolerance"), *tolerance, Open(0.0), 1.0, "m")?;
                    within(&key("max_force"), *max_force, Open(0.0), 50.0, "N")?;
                }
                PartnerStep::WaitRobot {
                    within: w, patience, ..
                } => {
                    within(&key("within"), *w, Open(0.0), 100.0, "m")?;
                    within(&key("patience"), *patience, Closed(0.0), 86_400.0, "s, at most a day")?;
                }
                _ => {}
            }
        }
        within(
            "toolbox.mass",
            self.toolbox.mass,
            Open(0.0),
            10.0,
            "kg; the Panda carries 3 kg",
        )?;
        for (key, rate) in [
            ("camera.rate_hz", self.camera.rate_hz),
            ("laser.rate_hz", self.laser.rate_hz),
            ("base.odometry_rate_hz", self.base.odometry_rate_hz),
        ] {
            within(key, rate, Open(0.0), 1000.0, "Hz; the world steps at 1 kHz")?;
        }
        // Three samples within their topics' staleness limits: one late sample is not a loss.
        for (key, rate, stale_ns) in [
            ("laser.rate_hz", self.laser.rate_hz, crate::sim::link::SCAN.stale_ns()),
            (
                "base.odometry_rate_hz",
                self.base.odometry_rate_hz,
                crate::sim::link::ODOMETRY.stale_ns(),
            ),
        ] {
            let min_hz = 3e9 / stale_ns as f64;
            if rate < min_hz {
                let reason = format!(
                    "= {rate}: must be at least {min_hz} Hz, as its readers take data older than {} ms as \
                     stale",
                    stale_ns / 1_000_000
                );
                return range(key.into(), &reason);
            }
        }
        if self.laser.beams == 0 || self.laser.beams > moca_msgs::MAX_BEAMS {
            return range(
                "laser.beams".into(),
                &format!(
                    "= {}: must be in [1, {}] (what a scan message holds)",
                    self.laser.beams,
                    moca_msgs::MAX_BEAMS
                ),
            );
        }
        Ok(())
    }
}
