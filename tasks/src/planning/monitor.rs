//! The base's collision monitor, after Nav2's: the last stage before the velocity command, it
//! projects the footprint along the commanded twist over a short horizon and slows the base
//! so that it stops before its footprint comes within `margin` of an obstacle of the costmap
//! (the static map and the laser's marks). Whatever the controllers ask (the whole-body law
//! lets the base drift off its plan; the haptic partner can push it anywhere), the base does
//! not drive into what the robot sees. A motion that does not bring the footprint nearer an
//! obstacle is never slowed, so a base inside the margin can always back away.

use crate::planning::footprint::{any_boundary_point, SUMMIT_FOOTPRINT};
use crate::planning::obstacles::ObstacleField;
use serde::Deserialize;

/// The monitor's parameters (`[planning.monitor]`); a key left out takes its default.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MonitorConfig {
    /// Footprint length and width (m), centred on the base frame.
    pub footprint: [f64; 2],
    /// The footprint must keep this clearance (m).
    pub margin: f64,
    /// How far ahead the twist is projected (s).
    pub horizon: f64,
    /// Projection steps over the horizon.
    pub steps: usize,
}

impl Default for MonitorConfig {
    /// The Summit-XL Steel's 0.6 x 0.55 m, a 6 cm margin (the odometry the monitor believes
    /// drifts a few centimetres over a run), 0.5 s ahead: at the base's 3 m/s^2 it stops from
    /// 0.5 m/s in 0.04 m.
    fn default() -> Self {
        Self {
            footprint: SUMMIT_FOOTPRINT,
            margin: 0.06,
            horizon: 0.5,
            steps: 10,
        }
    }
}

/// What the monitor did to a command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorOutput {
    /// The command to send (world frame: vx, vy, yaw rate).
    pub velocity: [f64; 3],
    /// The share of the command kept (1: untouched, 0: stopped).
    pub scale: f64,
    /// The footprint's clearance now (m; a lower bound when far from every obstacle).
    pub clearance: f64,
}

/// The monitor.
#[derive(Debug, Clone)]
pub struct CollisionMonitor {
    cfg: MonitorConfig,
}

impl CollisionMonitor {
    /// With `cfg`.
    pub fn new(cfg: MonitorConfig) -> Self {
        Self { cfg }
    }

    /// The footprint's clearance at `pose` (x, y, yaw) to the obstacles of `map` (m; 0 off the
    /// map or on an obstacle): the smallest smooth distance read along its boundary, half a
    /// cell taken off for the grid. Smooth, so that creeping toward an obstacle within a cell
    /// reads as coming nearer (a nearest-cell read would let the base advance a whole cell,
    /// 5 cm, at a constant clearance).
    pub fn clearance(&self, map: &impl ObstacleField, pose: [f64; 3]) -> f64 {
        let (hl, hw) = (self.cfg.footprint[0] / 2.0, self.cfg.footprint[1] / 2.0);
        let mut min = f64::INFINITY;
        // The smooth read is within 1.5 cells of the nearest-cell one (the field changes by at
        // most about a cell per cell): a point whose cheap read is farther than that beyond
        // the smallest so far cannot be the smallest.
        let slack = 1.5 * map.resolution();
        any_boundary_point(hl, hw, pose, map.resolution() / 2.0, |q| {
            if map.obstacle_distance_at(q) - slack < min {
                min = min.min(map.obstacle_distance_smooth(q));
            }
            false
        });
        (min - map.resolution() / 2.0).max(0.0)
    }

    /// Limits `velocity` (world frame) at `pose`: the largest share of it, in the projection's
    /// steps, whose projected footprint keeps `margin` or does not come nearer an obstacle than
    /// it is now. Non-finite input stops the base.
    pub fn limit(&self, map: &impl ObstacleField, pose: [f64; 3], velocity: [f64; 3]) -> MonitorOutput {
        if !(pose.iter().chain(velocity.iter()).all(|v| v.is_finite())) {
            return MonitorOutput {
                velocity: [0.0; 3],
                scale: 0.0,
                clearance: 0.0,
            };
        }
        // Far from everything: no point of the footprint can come within the margin over the
        // horizon (the centre's distance to the nearest obstacle, less the circumscribed radius
        // and the farthest any point travels, still exceeds it; the costmap's chamfer distance
        // reads up to 8 % long, hence the 1.09).
        let (hl, hw) = (self.cfg.footprint[0] / 2.0, self.cfg.footprint[1] / 2.0);
        let reach = hl.hypot(hw);
        let travel = (velocity[0].hypot(velocity[1]) + velocity[2].abs() * reach) * self.cfg.horizon;
        let centre = map.obstacle_distance_smooth([pose[0], pose[1]]);
        if centre / 1.09 - map.resolution() - reach - travel > self.cfg.margin {
            return MonitorOutput {
                velocity,
                scale: 1.0,
                clearance: centre - reach,
            };
        }
        let now = self.clearance(map, pose);
        let Some(scale) = self.safe_share(map, pose, velocity, now) else {
            return MonitorOutput {
                velocity,
                scale: 1.0,
                clearance: now,
            };
        };
        // Held back: slide along instead where that is safe. The part of the motion toward the
        // obstacle (against the clearance's gradient) and the turn are dropped; what is left
        // goes on if its whole projection is safe. (Scaling the whole twist down would stop the
        // base on its way past an obstacle for as long as the controllers push it that way.)
        let e = map.resolution();
        let gx =
            self.clearance(map, [pose[0] + e, pose[1], pose[2]]) - self.clearance(map, [pose[0] - e, pose[1], pose[2]]);
        let gy =
            self.clearance(map, [pose[0], pose[1] + e, pose[2]]) - self.clearance(map, [pose[0], pose[1] - e, pose[2]]);
        let g = gx.hypot(gy);
        if g > 1e-9 {
            let n = [gx / g, gy / g];
            let toward = (velocity[0] * n[0] + velocity[1] * n[1]).min(0.0);
            let slide = [velocity[0] - toward * n[0], velocity[1] - toward * n[1], 0.0];
            let kept = slide[0].hypot(slide[1]) / velocity[0].hypot(velocity[1]).max(1e-12);
            if kept > scale && self.safe_share(map, pose, slide, now).is_none() {
                return MonitorOutput {
                    velocity: slide,
                    scale: kept.min(1.0 - 1e-9),
                    clearance: now,
                };
            }
        }
        MonitorOutput {
            velocity: velocity.map(|v| v * scale),
            scale,
            clearance: now,
        }
    }

    /// `None` when the whole projection of `velocity` from `pose` (clearance `now`) keeps the
    /// margin or does not come nearer; else the share that reaches the last safe step.
    fn safe_share(&self, map: &impl ObstacleField, pose: [f64; 3], velocity: [f64; 3], now: f64) -> Option<f64> {
        let steps = self.cfg.steps.max(1);
        let dt = self.cfg.horizon / steps as f64;
        for k in 1..=steps {
            let t = k as f64 * dt;
            let ahead = [
                pose[0] + velocity[0] * t,
                pose[1] + velocity[1] * t,
                pose[2] + velocity[2] * t,
            ];
            let c = self.clearance(map, ahead);
            if c < self.cfg.margin && c < now {
                return Some((k - 1) as f64 / steps as f64);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::costmap::{Box2, Costmap, CostmapConfig};

    fn wall_map() -> Costmap {
        let mut m = Costmap::new(CostmapConfig::default(), [-2.0, -2.0], [6.0, 4.0]);
        m.add_static_box(&Box2 {
            center: [1.5, 0.0],
            size: [0.2, 3.0],
            yaw: 0.0,
        });
        m.update(0);
        m
    }

    #[test]
    fn the_base_stops_short_of_a_wall_and_can_back_away() {
        let m = wall_map();
        let monitor = CollisionMonitor::new(MonitorConfig::default());
        // Driving at the wall at 0.5 m/s: it stops before the footprint's front (x + 0.3)
        // reaches the wall's face at x = 1.4, keeping the margin.
        let mut pose = [0.0, 0.0, 0.0];
        for _ in 0..4000 {
            let out = monitor.limit(&m, pose, [0.5, 0.0, 0.0]);
            pose[0] += out.velocity[0] * 1e-3;
        }
        let front = pose[0] + 0.3;
        eprintln!("stopped with the front {:.3} m short of the wall", 1.4 - front);
        assert!(front < 1.4, "the front at {front:.3} m crossed the wall at 1.4 m");
        assert!(
            front > 1.4 - 0.15,
            "stopped {:.3} m short: needlessly early",
            1.4 - front
        );
        // Backing away or sliding along the wall is not slowed.
        assert_eq!(monitor.limit(&m, pose, [-0.5, 0.0, 0.0]).scale, 1.0);
        assert_eq!(monitor.limit(&m, pose, [0.0, 0.3, 0.0]).scale, 1.0);
        // Far from everything: untouched. NaN: stopped.
        assert_eq!(monitor.limit(&m, [-1.0, 0.0, 0.0], [0.5, 0.0, 0.0]).scale, 1.0);
        assert_eq!(monitor.limit(&m, pose, [f64::NAN, 0.0, 0.0]).velocity, [0.0; 3]);
    }

    #[test]
    fn a_turn_that_swings_a_corner_into_the_wall_is_slowed() {
        let m = wall_map();
        let monitor = CollisionMonitor::new(MonitorConfig::default());
        // Front corners 0.05 m from the wall; turning on the spot swings one into it.
        let pose = [1.4 - 0.3 - 0.05, 0.0, 0.0];
        let out = monitor.limit(&m, pose, [0.0, 0.0, 1.5]);
        assert!(out.scale < 1.0, "{out:?}");
    }
}
