//! Localization: the base's pose on the known map, the odometry corrected with the laser
//! (AMCL's method: a particle filter weighed by the map's likelihood field). The odometry
//! drifts; the map's obstacles do not. The task keeps the correction, the map's pose of the
//! odometry's frame, so that a reader at any rate places the base as `correction * odometry`;
//! it moves the particles and weighs them only once the base has moved (as AMCL does: a base
//! standing still would weigh the same scan again and again and grow falsely sure), and leaves
//! out of the match the returns within reach of a person the tracker follows (people are not
//! on the map).

pub mod field;
pub mod filter;
pub mod grid;

use crate::vision::laser::{sensor_pose, Scan};
use field::LikelihoodField;
use filter::{wrap, ParticleFilter};
use serde::Deserialize;

/// Returns used per scan at the most.
pub const MAX_BEAMS: usize = 512;

/// The localization's parameters (`[localization]`); a key left out takes its default (AMCL's
/// defaults where it has them).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalizationConfig {
    /// The robot localizes on the map; off, it believes its odometry.
    pub enabled: bool,
    /// Particles (fixed).
    pub particles: usize,
    /// Returns of a scan weighed, evenly spaced among those that came back.
    pub beams: usize,
    /// The beam's noise about the map's distance (m; AMCL's `sigma_hit`).
    pub sigma_hit: f64,
    /// The mixture's weights of a return on the map and of a random one.
    pub z_hit: f64,
    /// See `z_hit`.
    pub z_rand: f64,
    /// The likelihood field's distances are capped here (m; `laser_likelihood_max_dist`).
    pub max_distance: f64,
    /// Each return's log-likelihood counts this much: the returns of one scan are not
    /// independent, and their full product would make the filter falsely sure.
    pub beam_weight: f64,
    /// A beam that lands this far or farther from the map's obstacles (m) ...
    pub beam_skip_distance: f64,
    /// ... for all but this share of the particles is left out of the update (AMCL's beam
    /// skipping: what is not on the map), ...
    pub beam_skip_threshold: f64,
    /// ... unless more than this share of the beams would be: then all count.
    pub beam_skip_error_threshold: f64,
    /// The odometry's noise: translation per metre, translation per radian, rotation per
    /// radian, rotation per metre (AMCL's `alpha1`-`alpha4` order: `alpha[0]` along and across).
    pub alpha: [f64; 4],
    /// The filter is updated once the base has moved this far (m) ...
    pub update_distance: f64,
    /// ... or turned this much (rad).
    pub update_angle: f64,
    /// Recovery's long- and short-term averaging rates (augmented MCL's `alpha_slow`,
    /// `alpha_fast`).
    pub recovery_alpha_slow: f64,
    /// See `recovery_alpha_slow`.
    pub recovery_alpha_fast: f64,
    /// Recovered particles are drawn within this of the estimate (m) ...
    pub recovery_radius: f64,
    /// ... and this of its yaw (rad).
    pub recovery_angle: f64,
    /// The estimate is the mean of the particles within this of the heaviest region (m).
    pub cluster_radius: f64,
    /// The initial particles' spread about the start pose (x, y: m; yaw: rad).
    pub initial_sigma: [f64; 3],
    /// Returns within this of a person the tracker follows are left out (m).
    pub people_radius: f64,
}

impl Default for LocalizationConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            particles: 500,
            beams: 60,
            sigma_hit: 0.1,
            z_hit: 0.9,
            z_rand: 0.1,
            max_distance: 2.0,
            beam_weight: 0.3,
            beam_skip_distance: 0.5,
            beam_skip_threshold: 0.3,
            beam_skip_error_threshold: 0.9,
            alpha: [0.2, 0.2, 0.2, 0.2],
            update_distance: 0.05,
            update_angle: 0.05,
            recovery_alpha_slow: 0.001,
            recovery_alpha_fast: 0.1,
            recovery_radius: 1.0,
            recovery_angle: 0.3,
            cluster_radius: 0.5,
            initial_sigma: [0.05, 0.05, 0.02],
            people_radius: 0.4,
        }
    }
}

/// A localization parameter out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("localization.{key}: {reason}")]
pub struct LocalizationConfigError {
    /// The key.
    pub key: &'static str,
    /// What it must be.
    pub reason: &'static str,
}

impl LocalizationConfig {
    /// Checks every key's range; the error names the key.
    pub fn validate(&self) -> Result<(), LocalizationConfigError> {
        let err = |key, reason| Err(LocalizationConfigError { key, reason });
        if !(1..=100_000).contains(&self.particles) {
            return err("particles", "must be 1 to 100000");
        }
        if !(1..=MAX_BEAMS).contains(&self.beams) {
            return err("beams", "must be 1 to 512");
        }
        let check = |key, values: &[f64], ok: fn(f64) -> bool, reason| match values.iter().all(|v| ok(*v)) {
            true => Ok(()),
            false => err(key, reason),
        };
        let positive: fn(f64) -> bool = |v| v.is_finite() && v > 0.0;
        let non_negative: fn(f64) -> bool = |v| v.is_finite() && v >= 0.0;
        let unit: fn(f64) -> bool = |v| (0.0..=1.0).contains(&v);
        for (key, v) in [
            ("sigma_hit", self.sigma_hit),
            ("max_distance", self.max_distance),
            ("beam_weight", self.beam_weight),
            ("beam_skip_distance", self.beam_skip_distance),
            ("recovery_radius", self.recovery_radius),
            ("cluster_radius", self.cluster_radius),
        ] {
            check(key, &[v], positive, "must be a finite number > 0")?;
        }
        for (key, v) in [
            ("update_distance", &[self.update_distance][..]),
            ("update_angle", &[self.update_angle]),
            ("recovery_angle", &[self.recovery_angle]),
            ("people_radius", &[self.people_radius]),
            ("alpha", &self.alpha),
            ("initial_sigma", &self.initial_sigma),
        ] {
            check(key, v, non_negative, "must be finite and >= 0")?;
        }
        for (key, v) in [
            ("z_hit", self.z_hit),
            ("beam_skip_threshold", self.beam_skip_threshold),
            ("beam_skip_error_threshold", self.beam_skip_error_threshold),
            ("z_rand", self.z_rand),
            ("recovery_alpha_slow", self.recovery_alpha_slow),
            ("recovery_alpha_fast", self.recovery_alpha_fast),
        ] {
            check(key, &[v], unit, "must be in [0, 1]")?;
        }
        if self.z_hit + self.z_rand <= 0.0 {
            return err("z_hit", "z_hit and z_rand must not both be 0");
        }
        if self.recovery_alpha_slow > self.recovery_alpha_fast {
            return err("recovery_alpha_slow", "must not exceed recovery_alpha_fast");
        }
        Ok(())
    }
}

/// What the task reads each step.
#[derive(Debug, Clone, Copy)]
pub struct LocalizationInput<'a> {
    /// The odometry's pose (x, y, yaw in its own frame).
    pub odometry: [f64; 3],
    /// A new scan, and where its laser is on the base (x, y, yaw).
    pub scan: Option<(Scan<'a>, [f64; 3])>,
    /// The people the tracker follows, in the map (x, y).
    pub people: &'a [[f64; 2]],
}

/// What the task gives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalizationOutput {
    /// The base's pose on the map (x, y, yaw): `correction * odometry`.
    pub pose: [f64; 3],
    /// Its covariance at the last update (row-major 3 x 3: x, y, yaw).
    pub covariance: [f64; 9],
    /// The position's standard deviation along its worst axis at the last update (m).
    pub position_sigma: f64,
    /// The map's pose of the odometry's frame (x, y, yaw).
    pub correction: [f64; 3],
    /// Whether this step weighed a scan.
    pub updated: bool,
    /// The share of particles recovery drew afresh at the last update.
    pub recovering: f64,
    /// Returns weighed at the last update.
    pub beams: usize,
}

/// The standard deviation of a pose covariance's position along its worst axis (m).
fn position_sigma(c: &[f64; 9]) -> f64 {
    crate::vision::worst_sigma(&[[c[0], c[1]], [c[3], c[4]]])
}

/// `a * b` for planar poses, the yaw wrapped.
pub fn compose(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    let p = sensor_pose(&a, &b);
    [p[0], p[1], wrap(p[2])]
}

/// `a^-1 * b` for planar poses: `b` in `a`'s frame.
pub fn relative(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    let (s, c) = a[2].sin_cos();
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    [c * dx + s * dy, -s * dx + c * dy, wrap(b[2] - a[2])]
}

/// The localization task.
#[derive(Debug, Clone)]
pub struct Localizer {
    cfg: LocalizationConfig,
    field: LikelihoodField,
    filter: ParticleFilter,
    /// The odometry at the last update.
    odometry_then: Option<[f64; 3]>,
    /// A correction to resume from: the particles are drawn where it places the first
    /// odometry.
    resume: Option<[f64; 3]>,
    /// The returns of the scan being weighed, in the base frame.
    points: Vec<[f64; 2]>,
    out: LocalizationOutput,
}

impl Localizer {
    /// The task on `field`, its particles around `start` (the base's pose on the map), drawn
    /// from the seeded stream `seed`. `cfg` must be valid ([`LocalizationConfig::validate`]).
    pub fn new(cfg: LocalizationConfig, field: LikelihoodField, start: [f64; 3], seed: u64) -> Self {
        let filter = ParticleFilter::new(cfg, start, seed);
        let (pose, covariance) = filter.estimate();
        Self {
            cfg,
            field,
            filter,
            odometry_then: None,
            resume: None,
            points: Vec::with_capacity(MAX_BEAMS),
            out: LocalizationOutput {
                pose,
                covariance,
                correction: pose,
                position_sigma: position_sigma(&covariance),
                updated: false,
                recovering: 0.0,
                beams: 0,
            },
        }
    }

    /// The task resumed from `correction` (the map's pose of the odometry's frame that an
    /// earlier run of it published): its particles are drawn, with the initial spread, where
    /// the correction places the first odometry. What a restarted localization does, the
    /// base having moved since it started.
    pub fn resume(cfg: LocalizationConfig, field: LikelihoodField, correction: [f64; 3], seed: u64) -> Self {
        let mut task = Self::new(cfg, field, [0.0; 3], seed);
        task.resume = correction.iter().all(|v| v.is_finite()).then_some(correction);
        task
    }

    /// The returns weighed at the last update, in the base frame.
    pub fn last_returns(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// One step: the odometry's pose, and a scan when one came. The odometry's increment since
    /// the last update accumulates until the base has moved enough and a scan comes.
    /// Non-finite odometry leaves the estimate as it was.
    pub fn step(&mut self, input: &LocalizationInput) -> LocalizationOutput {
        self.out.updated = false;
        let odometry = input.odometry;
        if !odometry.iter().all(|v| v.is_finite()) {
            return self.out;
        }
        if self.odometry_then.is_none() {
            if let Some(c) = self.resume.take() {
                self.filter.reset(compose(c, odometry));
                self.out.pose = compose(c, odometry);
            }
            // The first odometry: the correction places it at the start.
            self.out.correction = compose(self.out.pose, relative(odometry, [0.0; 3]));
            self.odometry_then = Some(odometry);
        }
        let then = self.odometry_then.unwrap_or(odometry);
        let delta = relative(then, odometry);
        let moved = delta[0].hypot(delta[1]) >= self.cfg.update_distance || delta[2].abs() >= self.cfg.update_angle;
        if let (true, Some((scan, mount))) = (moved, input.scan) {
            self.filter.predict(delta);
            self.odometry_then = Some(odometry);
            let believed = compose(self.out.correction, odometry);
            self.returns(&scan, mount, believed, input.people);
            self.out.beams = 0;
            if !self.points.is_empty() {
                self.filter.correct(&self.field, &self.points, scan.range_max);
                self.out.beams = self.points.len() - self.filter.skipped();
            }
            let (pose, covariance) = self.filter.estimate();
            self.out.correction = compose(pose, relative(odometry, [0.0; 3]));
            self.out.covariance = covariance;
            self.out.position_sigma = position_sigma(&covariance);
            self.out.updated = true;
            self.out.recovering = self.filter.injection();
        }
        self.out.pose = compose(self.out.correction, odometry);
        self.out
    }

    /// Fills `points` with up to `beams` returns of `scan`, evenly spaced among those that
    /// came back, in the base frame; those that land within `people_radius` of a person
    /// (placed with the pose the base believes) are left out.
    fn returns(&mut self, scan: &Scan, mount: [f64; 3], believed: [f64; 3], people: &[[f64; 2]]) {
        self.points.clear();
        let returned = |r: f64| r.is_finite() && r > 0.0 && r < scan.range_max;
        let count = scan.ranges.iter().filter(|r| returned(**r)).count();
        if count == 0 {
            return;
        }
        let stride = count.div_ceil(self.cfg.beams).max(1);
        let sensor_world = sensor_pose(&believed, &mount);
        let r2 = self.cfg.people_radius.powi(2);
        let mut k = 0;
        for (i, &r) in scan.ranges.iter().enumerate() {
            if !returned(r) {
                continue;
            }
            k += 1;
            if (k - 1) % stride != 0 || self.points.len() == MAX_BEAMS {
                continue;
            }
            let a = scan.angle_min + scan.angle_increment * i as f64;
            let aw = sensor_world[2] + a;
            let w = [sensor_world[0] + r * aw.cos(), sensor_world[1] + r * aw.sin()];
            if people
                .iter()
                .any(|p| (p[0] - w[0]).powi(2) + (p[1] - w[1]).powi(2) < r2)
            {
                continue;
            }
            let am = mount[2] + a;
            self.points.push([mount[0] + r * am.cos(), mount[1] + r * am.sin()]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_valid_and_a_bad_key_is_named() {
        let d = LocalizationConfig::default();
        assert_eq!(d.validate(), Ok(()));
        let key = |c: LocalizationConfig| c.validate().unwrap_err().key;
        assert_eq!(key(LocalizationConfig { particles: 0, ..d }), "particles");
        assert_eq!(
            key(LocalizationConfig {
                initial_sigma: [0.1, f64::NAN, 0.1],
                ..d
            }),
            "initial_sigma"
        );
        assert_eq!(
            key(LocalizationConfig {
                alpha: [0.2, -0.1, 0.2, 0.2],
                ..d
            }),
            "alpha"
        );
        assert_eq!(key(LocalizationConfig { z_rand: 1.5, ..d }), "z_rand");
        assert_eq!(key(LocalizationConfig { sigma_hit: 0.0, ..d }), "sigma_hit");
        assert_eq!(
            key(LocalizationConfig {
                recovery_alpha_slow: 0.5,
                ..d
            }),
            "recovery_alpha_slow"
        );
    }

    #[test]
    fn a_resumed_task_places_its_first_odometry_with_the_correction_it_resumed_from() {
        let grid = grid::OccupancyGrid::from_boxes([0.0, 0.0], [4.0, 4.0], 0.05, &[]).unwrap();
        let field = LikelihoodField::new(&grid, 1.0);
        let correction = [0.3, -0.2, 0.4];
        let mut task = Localizer::resume(LocalizationConfig::default(), field, correction, 3);
        let odometry = [1.5, 0.5, -0.2];
        let out = task.step(&LocalizationInput {
            odometry,
            scan: None,
            people: &[],
        });
        let expected = compose(correction, odometry);
        assert!(
            out.pose.iter().zip(&expected).all(|(a, b)| (a - b).abs() < 1e-12),
            "{out:?}"
        );
        assert!(out
            .correction
            .iter()
            .zip(&correction)
            .all(|(a, b)| (a - b).abs() < 1e-12));
    }

    #[test]
    fn compose_and_relative_invert_each_other() {
        let (a, b) = ([1.0, -2.0, 3.0], [0.4, 0.7, 0.5]);
        let back = relative(a, compose(a, b));
        assert!(back.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12), "{back:?}");
    }
}
