//! The 2D laser scanner's model in the sim world: evenly spaced beams from its mount on the
//! base, ranges to the nearest box or person (their legs, at the laser's height), with
//! Gaussian range noise.

use crate::sim::geometry::{Circle, Rect};
use crate::sim::rng::Rng;
use moca_msgs::LaserScan;
use serde::Deserialize;

/// The laser's parameters (`[laser]` of a scenario); a key left out takes its default.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaserModelConfig {
    /// Scans per second.
    pub rate_hz: f64,
    /// Field of view (rad), centred on the laser's x axis.
    pub fov: f64,
    /// Number of beams.
    pub beams: usize,
    /// Maximum range (m).
    pub range_max: f64,
    /// Standard deviation of the range noise (m).
    pub noise: f64,
}

impl Default for LaserModelConfig {
    /// A front scanner like the Summit's (270 degrees, 0.5 degree steps, 10 m); an assumption.
    fn default() -> Self {
        Self {
            rate_hz: 25.0,
            fov: 270f64.to_radians(),
            beams: 541,
            range_max: 10.0,
            noise: 0.01,
        }
    }
}

/// The laser's model.
#[derive(Debug, Clone)]
pub struct LaserModel {
    cfg: LaserModelConfig,
    mount: [f64; 3],
    scan: Box<LaserScan>,
    fresh: bool,
    next_ns: u64,
    rng: Rng,
}

impl LaserModel {
    /// The laser at `mount` (x, y, yaw on the base); it scans first at time 0. At most
    /// [`moca_msgs::MAX_BEAMS`] beams (the scenario's validation says so).
    pub fn new(cfg: LaserModelConfig, mount: [f64; 3], seed: u64) -> Self {
        let mut scan = Box::new(LaserScan {
            angle_min: -cfg.fov / 2.0,
            angle_increment: if cfg.beams > 1 {
                cfg.fov / (cfg.beams - 1) as f64
            } else {
                0.0
            },
            range_max: cfg.range_max,
            ..LaserScan::default()
        });
        scan.set_ranges(std::iter::repeat_n(f64::INFINITY, cfg.beams));
        Self {
            cfg,
            mount,
            scan,
            fresh: false,
            next_ns: 0,
            rng: Rng::new(seed, 0x1A5),
        }
    }

    /// Scans if one is due at `now_ns`, from the base's true pose, among `boxes` and the
    /// circles of `people`'s legs.
    pub fn capture(&mut self, now_ns: u64, base_pose: &[f64; 3], boxes: &[Rect], people: &[Circle]) {
        if now_ns < self.next_ns {
            return;
        }
        self.next_ns += (1e9 / self.cfg.rate_hz).round() as u64;
        let (s, c) = base_pose[2].sin_cos();
        let m = self.mount;
        let origin = [base_pose[0] + c * m[0] - s * m[1], base_pose[1] + s * m[0] + c * m[1]];
        let heading = base_pose[2] + m[2];
        let (angle_min, increment) = (self.scan.angle_min, self.scan.angle_increment);
        let n = self.scan.count as usize;
        for (k, range) in self.scan.ranges[..n].iter_mut().enumerate() {
            let angle = heading + angle_min + k as f64 * increment;
            let hit = boxes
                .iter()
                .filter_map(|b| b.ray(origin, angle))
                .chain(people.iter().filter_map(|p| p.ray(origin, angle)))
                .fold(f64::INFINITY, f64::min);
            *range = if hit <= self.cfg.range_max {
                (hit + self.rng.normal(self.cfg.noise)).max(0.0)
            } else {
                f64::INFINITY
            };
        }
        self.fresh = true;
    }

    /// The scan captured since the last call, if any (its header left for its writer).
    pub fn take_scan(&mut self) -> Option<&mut LaserScan> {
        std::mem::take(&mut self.fresh).then_some(&mut *self.scan)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wall_ahead_is_at_its_distance() {
        let cfg = LaserModelConfig {
            noise: 0.0,
            ..LaserModelConfig::default()
        };
        let mut l = LaserModel::new(cfg, [0.3, 0.0, 0.0], 1);
        let wall = Rect {
            center: [3.3, 0.0],
            size: [0.2, 10.0],
            yaw: 0.0,
        };
        assert!(l.take_scan().is_none(), "nothing captured yet");
        l.capture(0, &[0.0, 0.0, 0.0], &[wall], &[]);
        let scan = *l.take_scan().unwrap();
        assert!(l.take_scan().is_none(), "taken");
        let mid = scan.count as usize / 2;
        // Laser at x = 0.3, wall face at 3.2.
        assert!((scan.ranges[mid] - 2.9).abs() < 1e-9, "{}", scan.ranges[mid]);
        // At 45 degrees the same wall is 2.9 / cos(45) away.
        let k = mid + (45f64.to_radians() / scan.angle_increment).round() as usize;
        assert!((scan.ranges[k] - 2.9 / 45f64.to_radians().cos()).abs() < 1e-9);
        // Behind (outside the 270 degree fan there is nothing; at 120 degrees nothing is hit).
        let k = mid + (120f64.to_radians() / scan.angle_increment).round() as usize;
        assert!(scan.ranges[k].is_infinite());
    }
}
