//! The simulated world of a scenario: box obstacles, people walking paths, the partner with
//! a scripted walk and, in haptic phases, a hand that pushes the robot's end effector toward
//! a target with a bounded force and presses the button there; the toolbox and the robot's
//! carriage. [`World`] owns every sim device and steps them together.

use crate::devices::{GripState, KEYPOINTS};
use crate::sim::arm::{SimArm, SimArmConfig, SimArmError};
use crate::sim::base::{SimBase, SimBaseConfig};
use crate::sim::camera::{SimCamera, SimCameraConfig, Skeleton3d};
use crate::sim::geometry::{Circle, Rect};
use crate::sim::gripper::{SimButton, SimGripper, SimGripperConfig};
use crate::sim::laser::{SimLaser, SimLaserConfig};
use moca_model::spatial::Se3;
use moca_model::Model;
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
    pub arm: SimArmConfig,
    /// The base plant.
    #[serde(default)]
    pub base: SimBaseConfig,
    /// The camera.
    #[serde(default)]
    pub camera: SimCameraConfig,
    /// The laser.
    #[serde(default)]
    pub laser: SimLaserConfig,
    /// The hand.
    #[serde(default)]
    pub gripper: SimGripperConfig,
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

/// A scenario file that cannot be used, naming what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// Not TOML, an unknown or missing key (toml's message names it).
    #[error("{0}")]
    Parse(#[from] toml::de::Error),
    /// A value out of range.
    #[error("scenario `{key}`: {reason}")]
    Range {
        /// Dotted key.
        key: String,
        /// What it must be.
        reason: &'static str,
    },
    /// The arm plant refused its parameters.
    #[error(transparent)]
    Arm(#[from] SimArmError),
}

impl Scenario {
    /// Parses and validates a scenario.
    pub fn parse(text: &str) -> Result<Scenario, ScenarioError> {
        let s: Scenario = toml::from_str(text)?;
        s.validate()?;
        Ok(s)
    }

    fn validate(&self) -> Result<(), ScenarioError> {
        let range = |key: String, reason| Err(ScenarioError::Range { key, reason });
        if !(self.duration.is_finite() && self.duration > 0.0) {
            return range("duration".into(), "must be finite and > 0");
        }
        for (i, o) in self.obstacle.iter().enumerate() {
            if !(o.size[0] > 0.0 && o.size[1] > 0.0 && o.center.iter().chain([&o.yaw]).all(|v| v.is_finite())) {
                return range(
                    format!("obstacle[{i}]"),
                    "needs a finite centre and yaw and a positive size",
                );
            }
        }
        for (i, w) in self.walker.iter().enumerate() {
            if w.path.len() < 2 || !(w.speed.is_finite() && w.speed > 0.0) {
                return range(format!("walker[{i}]"), "needs at least 2 waypoints and a speed > 0");
            }
        }
        if !(self.partner.height > 1.0 && self.partner.height < 2.5) {
            return range("partner.height".into(), "must be between 1 and 2.5 m");
        }
        for (i, step) in self.partner.step.iter().enumerate() {
            let ok = match step {
                PartnerStep::Walk { speed, to } => {
                    *speed > 0.0 && speed.is_finite() && to.iter().all(|v| v.is_finite())
                }
                PartnerStep::Pause { seconds } => *seconds >= 0.0 && seconds.is_finite(),
                PartnerStep::Guide {
                    target,
                    tolerance,
                    max_force,
                } => target.iter().all(|v| v.is_finite()) && *tolerance > 0.0 && *max_force > 0.0 && *max_force <= 50.0,
                PartnerStep::WaitRobot {
                    within,
                    patience,
                    speed,
                } => {
                    *within > 0.0
                        && within.is_finite()
                        && *patience >= 0.0
                        && patience.is_finite()
                        && *speed > 0.0
                        && speed.is_finite()
                }
                PartnerStep::Turn { heading, speed } => heading.is_finite() && *speed > 0.0 && speed.is_finite(),
                PartnerStep::Unseen { seconds } => *seconds >= 0.0 && seconds.is_finite(),
                PartnerStep::WaitFor { .. } => true,
            };
            if !ok {
                return range(
                    format!("partner.step[{i}]"),
                    "speeds and tolerances > 0, durations >= 0, forces in (0, 50] N, finite targets",
                );
            }
        }
        if !(self.toolbox.mass > 0.0 && self.toolbox.mass < 10.0) {
            return range("toolbox.mass".into(), "must be in (0, 10) kg (the Panda carries 3 kg)");
        }
        if !(self.camera.rate_hz > 0.0 && self.laser.rate_hz > 0.0) {
            return range("camera.rate_hz / laser.rate_hz".into(), "must be > 0");
        }
        Ok(())
    }
}

/// Where the toolbox is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ToolboxPlace {
    /// Resting in the world (grasp point, m).
    Resting([f64; 3]),
    /// In the hand.
    InHand,
    /// On the robot's carriage.
    OnCarriage,
}

/// The BODY_25 skeleton of a standing person 1.75 m tall, in their frame (x forward, y left,
/// z up, origin on the floor between the feet).
const SKELETON_175: [[f64; 3]; KEYPOINTS] = [
    [0.10, 0.0, 1.62],
    [0.0, 0.0, 1.50],
    [0.0, -0.19, 1.47],
    [0.02, -0.23, 1.18],
    [0.05, -0.24, 0.93],
    [0.0, 0.19, 1.47],
    [0.02, 0.23, 1.18],
    [0.05, 0.24, 0.93],
    [0.0, 0.0, 0.98],
    [0.0, -0.10, 0.98],
    [0.02, -0.10, 0.52],
    [0.0, -0.10, 0.09],
    [0.0, 0.10, 0.98],
    [0.02, 0.10, 0.52],
    [0.0, 0.10, 0.09],
    [0.08, -0.035, 1.66],
    [0.08, 0.035, 1.66],
    [0.0, -0.075, 1.63],
    [0.0, 0.075, 1.63],
    [0.15, 0.12, 0.02],
    [0.13, 0.16, 0.02],
    [-0.05, 0.10, 0.03],
    [0.15, -0.12, 0.02],
    [0.13, -0.16, 0.02],
    [-0.05, -0.10, 0.03],
];

/// A person's body radius seen from above (m).
const BODY_RADIUS: f64 = 0.22;
/// How far from the hand (x-y) a guiding partner stands (m): an arm's length, inside the
/// paper's 0.5 m interaction zone.
pub const GUIDE_REACH: f64 = 0.45;
/// How fast a guiding partner steps along with the hand (m/s).
const GUIDE_SPEED: f64 = 1.0;

/// The skeleton of a person of `height` at `position` facing `heading`.
pub fn skeleton(position: [f64; 2], heading: f64, height: f64) -> Skeleton3d {
    let (s, c) = heading.sin_cos();
    let k = height / 1.75;
    SKELETON_175.map(|p| {
        let (x, y) = (p[0] * k, p[1] * k);
        [position[0] + c * x - s * y, position[1] + s * x + c * y, p[2] * k]
    })
}

#[derive(Debug, Clone)]
struct Walker {
    cfg: WalkerConfig,
    position: [f64; 2],
    next: usize,
    done: bool,
}

/// What the partner is doing, for reports and tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartnerStatus {
    /// Index of the current script step (`steps` when the script is done).
    pub step: usize,
    /// Position (m).
    pub position: [f64; 2],
    /// Heading (rad).
    pub heading: f64,
    /// The push on the end effector now (world, N).
    pub push: [f64; 3],
}

/// The world and every sim device in it.
pub struct World {
    scenario: Scenario,
    /// The arm plant.
    pub arm: SimArm,
    /// The base plant.
    pub base: SimBase,
    /// The camera.
    pub camera: SimCamera,
    /// The laser.
    pub laser: SimLaser,
    /// The hand.
    pub gripper: SimGripper,
    /// The button.
    pub button: SimButton,
    mount: Se3,
    walkers: Vec<Walker>,
    partner_position: [f64; 2],
    partner_heading: f64,
    partner_step: usize,
    step_started_ns: u64,
    button_hold: f64,
    button_release_ns: u64,
    /// A guiding partner's side of the hand, in the base frame (unit x, y).
    guide_side: Option<[f64; 2]>,
    push: [f64; 3],
    toolbox: ToolboxPlace,
    time_ns: u64,
    people: Vec<Skeleton3d>,
    circles: Vec<Circle>,
}

impl World {
    /// The world of `scenario` with the arm `arm_model` (the arm with its hand, TCP frame
    /// `tcp`) mounted at `mount` on the base; all randomness from `seed`.
    pub fn new(scenario: Scenario, arm_model: Model, tcp: &str, mount: Se3, seed: u64) -> Result<Self, ScenarioError> {
        let arm = SimArm::new(arm_model, tcp, scenario.toolbox.mass, scenario.arm, seed)?;
        let walkers = scenario
            .walker
            .iter()
            .map(|w| Walker {
                position: w.path[0],
                next: 1,
                done: false,
                cfg: w.clone(),
            })
            .collect();
        Ok(Self {
            base: SimBase::new(scenario.base, seed),
            camera: SimCamera::new(scenario.camera, seed),
            laser: SimLaser::new(scenario.laser, seed),
            gripper: SimGripper::new(scenario.gripper),
            button: SimButton::default(),
            arm,
            mount,
            walkers,
            partner_position: scenario.partner.start,
            partner_heading: scenario.partner.heading,
            partner_step: 0,
            step_started_ns: 0,
            button_hold: 0.0,
            button_release_ns: 0,
            guide_side: None,
            push: [0.0; 3],
            toolbox: ToolboxPlace::Resting(scenario.toolbox.position),
            time_ns: 0,
            people: Vec::with_capacity(1 + scenario.walker.len()),
            circles: Vec::with_capacity(1 + scenario.walker.len()),
            scenario,
        })
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Simulated time (ns).
    pub fn time_ns(&self) -> u64 {
        self.time_ns
    }

    /// Where the toolbox is.
    pub fn toolbox(&self) -> ToolboxPlace {
        self.toolbox
    }

    /// The partner's state.
    pub fn partner(&self) -> PartnerStatus {
        PartnerStatus {
            step: self.partner_step,
            position: self.partner_position,
            heading: self.partner_heading,
            push: self.push,
        }
    }

    /// The base footprint's clearance (m) to the nearest obstacle and to the partner's body
    /// (0 when touching), at the true pose.
    pub fn base_clearance(&self) -> (f64, f64) {
        let fp = self.base.footprint();
        let obstacles = self
            .scenario
            .obstacle
            .iter()
            .map(|o| fp.distance_to_rect(o))
            .fold(f64::INFINITY, f64::min);
        let partner = (fp.distance(self.partner_position) - BODY_RADIUS).max(0.0);
        (obstacles, partner)
    }

    /// The end effector's position in the world (from the true base pose).
    pub fn tcp_world(&mut self) -> [f64; 3] {
        let tcp = self.arm.tcp_placement();
        let p = self.mount.act_point(&tcp.translation);
        let [x, y, yaw] = self.base.pose();
        let (s, c) = yaw.sin_cos();
        [x + c * p.x - s * p.y, y + s * p.x + c * p.y, p.z]
    }

    fn carriage_world(&self) -> [f64; 3] {
        let [x, y, yaw] = self.base.pose();
        let (s, c) = yaw.sin_cos();
        let k = self.scenario.carriage;
        [x + c * k[0] - s * k[1], y + s * k[0] + c * k[1], k[2]]
    }

    fn event(&self, e: WorldEvent) -> bool {
        match e {
            WorldEvent::ToolboxHeld => self.toolbox == ToolboxPlace::InHand,
            WorldEvent::ToolboxOnCarriage => self.toolbox == ToolboxPlace::OnCarriage,
        }
    }

    fn step_partner(&mut self, dt: f64, tcp: [f64; 3]) {
        self.push = [0.0; 3];
        // A press lasts 0.3 s, as a hand's does.
        self.button.pressed = self.time_ns < self.button_release_ns;
        let Some(step) = self.scenario.partner.step.get(self.partner_step).cloned() else {
            return;
        };
        let done = match step {
            PartnerStep::Walk { to, speed } => {
                let (dx, dy) = (to[0] - self.partner_position[0], to[1] - self.partner_position[1]);
                let d = dx.hypot(dy);
                if d <= speed * dt {
                    self.partner_position = to;
                    true
                } else {
                    self.partner_heading = dy.atan2(dx);
                    self.partner_position[0] += dx / d * speed * dt;
                    self.partner_position[1] += dy / d * speed * dt;
                    false
                }
            }
            PartnerStep::Pause { seconds } => self.time_ns - self.step_started_ns >= (seconds * 1e9).round() as u64,
            PartnerStep::Guide {
                target,
                tolerance,
                max_force,
            } => {
                // A hand pulling the end effector toward the target like a spring, bounded.
                let e = [target[0] - tcp[0], target[1] - tcp[1], target[2] - tcp[2]];
                let dist = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
                let f = (150.0 * dist).min(max_force);
                if dist > 1e-9 {
                    self.push = [e[0] / dist * f, e[1] / dist * f, e[2] / dist * f];
                }
                self.walk_beside_hand(dt, tcp);
                // Face the hand.
                self.partner_heading = (tcp[1] - self.partner_position[1]).atan2(tcp[0] - self.partner_position[0]);
                if dist < tolerance {
                    self.button_hold += dt;
                } else {
                    self.button_hold = 0.0;
                }
                if self.button_hold >= 0.5 {
                    self.button.pressed = true;
                    self.button_release_ns = self.time_ns + 300_000_000;
                    self.push = [0.0; 3];
                    true
                } else {
                    false
                }
            }
            PartnerStep::WaitRobot {
                within,
                patience,
                speed,
            } => {
                let (dx, dy) = (tcp[0] - self.partner_position[0], tcp[1] - self.partner_position[1]);
                let d = dx.hypot(dy);
                self.partner_heading = dy.atan2(dx);
                let waited = (self.time_ns - self.step_started_ns) as f64 * 1e-9;
                if d > within && waited >= patience {
                    let step = (speed * dt).min(d - within);
                    self.partner_position[0] += dx / d * step;
                    self.partner_position[1] += dy / d * step;
                }
                d <= within
            }
            PartnerStep::Turn { heading, speed } => {
                let off = (heading - self.partner_heading + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                let step = speed * dt;
                if off.abs() <= step {
                    self.partner_heading = heading;
                    true
                } else {
                    self.partner_heading += step * off.signum();
                    false
                }
            }
            PartnerStep::Unseen { seconds } => self.time_ns - self.step_started_ns >= (seconds * 1e9).round() as u64,
            PartnerStep::WaitFor { event } => self.event(event),
        };
        if done {
            self.partner_step += 1;
            self.step_started_ns = self.time_ns;
            self.button_hold = 0.0;
            self.guide_side = None;
        }
    }

    /// A guiding partner's step toward their place beside the hand.
    fn walk_beside_hand(&mut self, dt: f64, tcp: [f64; 3]) {
        let [_, _, yaw] = self.base.pose();
        let (s, c) = yaw.sin_cos();
        let side = *self.guide_side.get_or_insert_with(|| {
            let (dx, dy) = (self.partner_position[0] - tcp[0], self.partner_position[1] - tcp[1]);
            let d = dx.hypot(dy);
            if d < 1e-6 {
                [0.0, -1.0]
            } else {
                [(c * dx + s * dy) / d, (-s * dx + c * dy) / d]
            }
        });
        let mut place = [
            tcp[0] + GUIDE_REACH * (c * side[0] - s * side[1]),
            tcp[1] + GUIDE_REACH * (s * side[0] + c * side[1]),
        ];
        // Not against the robot: out from its centre until clear of the footprint.
        let footprint = self.base.footprint();
        let clear = BODY_RADIUS + 0.1;
        let gap = footprint.distance(place);
        if gap < clear {
            let [x, y, _] = self.base.pose();
            let (ox, oy) = (place[0] - x, place[1] - y);
            let d = ox.hypot(oy).max(1e-9);
            place = [place[0] + ox / d * (clear - gap), place[1] + oy / d * (clear - gap)];
        }
        let (dx, dy) = (place[0] - self.partner_position[0], place[1] - self.partner_position[1]);
        let d = dx.hypot(dy);
        let step = (GUIDE_SPEED * dt).min(d);
        if d > 1e-9 {
            self.partner_position[0] += dx / d * step;
            self.partner_position[1] += dy / d * step;
        }
    }

    fn step_walkers(&mut self, dt: f64) {
        for w in &mut self.walkers {
            if w.done {
                continue;
            }
            let to = w.cfg.path[w.next];
            let (dx, dy) = (to[0] - w.position[0], to[1] - w.position[1]);
            let d = dx.hypot(dy);
            if d <= w.cfg.speed * dt {
                w.position = to;
                w.next += 1;
                if w.next == w.cfg.path.len() {
                    if w.cfg.looped {
                        w.next = 0;
                    } else {
                        w.done = true;
                    }
                }
            } else {
                w.position[0] += dx / d * w.cfg.speed * dt;
                w.position[1] += dy / d * w.cfg.speed * dt;
            }
        }
    }

    /// Advances everything by `dt` with the commands the devices last received.
    pub fn step(&mut self, dt: f64) {
        let tcp = self.tcp_world();
        self.step_partner(dt, tcp);
        self.step_walkers(dt);
        // The push, from world axes to the arm base's (yaw of the base, then the mount).
        let yaw = self.base.pose()[2];
        let (s, c) = yaw.sin_cos();
        let in_base = nalgebra::Vector3::new(
            c * self.push[0] + s * self.push[1],
            -s * self.push[0] + c * self.push[1],
            self.push[2],
        );
        let in_arm = self.mount.rotation.transpose() * in_base;
        self.arm
            .set_external_wrench([in_arm.x, in_arm.y, in_arm.z, 0.0, 0.0, 0.0]);
        self.arm.step(dt);
        self.people.clear();
        self.circles.clear();
        let unseen = matches!(
            self.scenario.partner.step.get(self.partner_step),
            Some(PartnerStep::Unseen { .. })
        );
        if !unseen {
            self.people.push(skeleton(
                self.partner_position,
                self.partner_heading,
                self.scenario.partner.height,
            ));
        }
        self.circles.push(Circle {
            center: self.partner_position,
            radius: BODY_RADIUS,
        });
        for w in &self.walkers {
            self.people.push(skeleton(w.position, 0.0, 1.75));
            self.circles.push(Circle {
                center: w.position,
                radius: BODY_RADIUS,
            });
        }
        self.base.step(dt, &self.scenario.obstacle, &self.circles);
        // The toolbox follows the hand.
        let in_reach = match self.toolbox {
            ToolboxPlace::Resting(p) => {
                let d = ((p[0] - tcp[0]).powi(2) + (p[1] - tcp[1]).powi(2) + (p[2] - tcp[2]).powi(2)).sqrt();
                d < self.gripper.config().grasp_tolerance
            }
            _ => false,
        };
        let before = self.toolbox;
        let state = self.gripper.step(dt, in_reach);
        match (before, state) {
            (ToolboxPlace::Resting(_), GripState::Holding) => {
                self.toolbox = ToolboxPlace::InHand;
                self.arm.set_holding(true);
            }
            (ToolboxPlace::InHand, GripState::Opening | GripState::Open) => {
                let k = self.carriage_world();
                let d = ((k[0] - tcp[0]).powi(2) + (k[1] - tcp[1]).powi(2)).sqrt();
                self.toolbox = if d < 0.15 && tcp[2] > k[2] - 0.05 {
                    ToolboxPlace::OnCarriage
                } else {
                    ToolboxPlace::Resting([tcp[0], tcp[1], 0.0])
                };
                self.arm.set_holding(false);
            }
            _ => {}
        }
        self.time_ns += (dt * 1e9).round() as u64;
        let pose = self.base.pose();
        self.camera.capture(self.time_ns, &self.people, &pose);
        self.laser
            .capture(self.time_ns, &pose, &self.scenario.obstacle, &self.circles);
    }
}
