//! The partner's script: walking, pausing, turning, waiting for the robot, standing where the
//! camera does not see them, and guiding the hand, a push bounded in force, toward a target
//! where they press the button.

use super::scenario::{PartnerConfig, PartnerStep, WorldEvent};
use crate::sim::geometry::Rect;

/// A person's body radius seen from above (m).
pub const BODY_RADIUS: f64 = 0.22;
/// How far from the hand (x-y) a guiding partner stands (m): an arm's length, inside the
/// paper's 0.5 m interaction zone.
pub const GUIDE_REACH: f64 = 0.45;
/// How fast a guiding partner steps along with the hand (m/s).
const GUIDE_SPEED: f64 = 1.0;
/// Stiffness of a guiding hand's pull toward its target, before its force bound (N/m).
const GUIDE_STIFFNESS: f64 = 150.0;
/// The partner holds the hand this long within the target's tolerance before pressing (s).
const PRESS_AFTER: f64 = 0.5;
/// A press lasts this long, as a hand's does (ns).
const PRESS_NS: u64 = 300_000_000;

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

/// What the partner sees of the world in a step.
pub struct Surroundings<'a> {
    /// Simulated time (ns).
    pub time_ns: u64,
    /// The end effector's position in the world (m).
    pub tcp: [f64; 3],
    /// The base's true pose (x, y, yaw).
    pub base_pose: [f64; 3],
    /// The base's footprint at that pose.
    pub footprint: Rect,
    /// Whether a world event has happened.
    pub happened: &'a dyn Fn(WorldEvent) -> bool,
}

/// The partner.
#[derive(Debug, Clone)]
pub struct Partner {
    cfg: PartnerConfig,
    position: [f64; 2],
    heading: f64,
    step: usize,
    step_started_ns: u64,
    button_hold: f64,
    button_release_ns: u64,
    /// A guiding partner's side of the hand, in the base frame (unit x, y).
    guide_side: Option<[f64; 2]>,
    push: [f64; 3],
}

impl Partner {
    /// At the script's start.
    pub fn new(cfg: PartnerConfig) -> Self {
        Self {
            position: cfg.start,
            heading: cfg.heading,
            step: 0,
            step_started_ns: 0,
            button_hold: 0.0,
            button_release_ns: 0,
            guide_side: None,
            push: [0.0; 3],
            cfg,
        }
    }

    /// Where they are and what they do.
    pub fn status(&self) -> PartnerStatus {
        PartnerStatus {
            step: self.step,
            position: self.position,
            heading: self.heading,
            push: self.push,
        }
    }

    /// Their body height (m).
    pub fn height(&self) -> f64 {
        self.cfg.height
    }

    /// Whether they stand where the camera does not detect them now.
    pub fn unseen(&self) -> bool {
        matches!(self.cfg.step.get(self.step), Some(PartnerStep::Unseen { .. }))
    }

    /// Whether they press the button at `time_ns`.
    pub fn pressing(&self, time_ns: u64) -> bool {
        time_ns < self.button_release_ns
    }

    /// One step of `dt` seconds of the script.
    pub fn step(&mut self, dt: f64, world: &Surroundings) {
        self.push = [0.0; 3];
        let now = world.time_ns;
        let tcp = world.tcp;
        let Some(step) = self.cfg.step.get(self.step).cloned() else {
            return;
        };
        let done = match step {
            PartnerStep::Walk { to, speed } => {
                let (dx, dy) = (to[0] - self.position[0], to[1] - self.position[1]);
                let d = dx.hypot(dy);
                if d <= speed * dt {
                    self.position = to;
                    true
                } else {
                    self.heading = dy.atan2(dx);
                    self.position[0] += dx / d * speed * dt;
                    self.position[1] += dy / d * speed * dt;
                    false
                }
            }
            PartnerStep::Pause { seconds } | PartnerStep::Unseen { seconds } => {
                now - self.step_started_ns >= (seconds * 1e9).round() as u64
            }
            PartnerStep::Guide {
                target,
                tolerance,
                max_force,
            } => {
                // A hand pulling the end effector toward the target like a spring, bounded.
                let e = [target[0] - tcp[0], target[1] - tcp[1], target[2] - tcp[2]];
                let dist = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
                let f = (GUIDE_STIFFNESS * dist).min(max_force);
                if dist > 1e-9 {
                    self.push = [e[0] / dist * f, e[1] / dist * f, e[2] / dist * f];
                }
                self.walk_beside_hand(dt, world);
                // Face the hand.
                self.heading = (tcp[1] - self.position[1]).atan2(tcp[0] - self.position[0]);
                if dist < tolerance {
                    self.button_hold += dt;
                } else {
                    self.button_hold = 0.0;
                }
                if self.button_hold >= PRESS_AFTER {
                    self.button_release_ns = now + PRESS_NS;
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
                let (dx, dy) = (tcp[0] - self.position[0], tcp[1] - self.position[1]);
                let d = dx.hypot(dy);
                self.heading = dy.atan2(dx);
                let waited = (now - self.step_started_ns) as f64 * 1e-9;
                if d > within && waited >= patience {
                    let step = (speed * dt).min(d - within);
                    self.position[0] += dx / d * step;
                    self.position[1] += dy / d * step;
                }
                d <= within
            }
            PartnerStep::Turn { heading, speed } => {
                let off = (heading - self.heading + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                let step = speed * dt;
                if off.abs() <= step {
                    self.heading = heading;
                    true
                } else {
                    self.heading += step * off.signum();
                    false
                }
            }
            PartnerStep::WaitFor { event } => (world.happened)(event),
        };
        if done {
            self.step += 1;
            self.step_started_ns = now;
            self.button_hold = 0.0;
            self.guide_side = None;
        }
    }

    /// A guiding partner's step toward their place beside the hand.
    fn walk_beside_hand(&mut self, dt: f64, world: &Surroundings) {
        let tcp = world.tcp;
        let [x, y, yaw] = world.base_pose;
        let (s, c) = yaw.sin_cos();
        let side = *self.guide_side.get_or_insert_with(|| {
            let (dx, dy) = (self.position[0] - tcp[0], self.position[1] - tcp[1]);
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
        let clear = BODY_RADIUS + 0.1;
        let gap = world.footprint.distance(place);
        if gap < clear {
            let (ox, oy) = (place[0] - x, place[1] - y);
            let d = ox.hypot(oy).max(1e-9);
            place = [place[0] + ox / d * (clear - gap), place[1] + oy / d * (clear - gap)];
        }
        let (dx, dy) = (place[0] - self.position[0], place[1] - self.position[1]);
        let d = dx.hypot(dy);
        let step = (GUIDE_SPEED * dt).min(d);
        if d > 1e-9 {
            self.position[0] += dx / d * step;
            self.position[1] += dy / d * step;
        }
    }
}
