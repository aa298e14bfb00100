//! The particle filter (AMCL's, for an omnidirectional base): particles moved by the odometry's
//! increments with noise growing with the motion (Nav2's omni motion model), weighed by the
//! likelihood field of a scan's beams, resampled (low variance) when their weights' effective
//! number falls below half, and augmented MCL's recovery: when the scans' short-term
//! likelihood falls well below its long-term average, particles are drawn afresh around the
//! estimate. As AMCL's beam skipping, a beam that lands far from the map's obstacles for most
//! particles (a person, a box not on the map) is left out of the weighing, for every particle
//! alike, unless nearly every beam would be: then the filter may have lost the base, and all
//! of them count.

use super::field::LikelihoodField;
use super::LocalizationConfig;
use moca_model::rng::Rng;
use std::f64::consts::PI;

/// One hypothesis of the base's pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Particle {
    /// x, y (m), yaw (rad) in the map.
    pub pose: [f64; 3],
    /// Normalised weight.
    pub weight: f64,
}

/// The filter: its particles and the recovery's averages.
#[derive(Debug, Clone)]
pub struct ParticleFilter {
    cfg: LocalizationConfig,
    particles: Vec<Particle>,
    /// Scratch for resampling and the per-particle log-likelihoods.
    spare: Vec<Particle>,
    log_likelihood: Vec<f64>,
    /// Per particle and beam (particle-major), the beam's log-likelihood; per beam, the
    /// particles it lands near an obstacle for.
    beam_ll: Vec<f32>,
    beam_near: Vec<u32>,
    /// Beams left out of the last update.
    skipped: usize,
    rng: Rng,
    /// Augmented MCL's long- and short-term averages of the beams' likelihood.
    w_slow: f64,
    w_fast: f64,
    /// A return's log-likelihood by its field distance, `TABLE` steps from 0 to the field's
    /// cap, for the `range_max` it was made for.
    table: Vec<f64>,
    table_for: (f64, f64),
}

/// Steps of the log-likelihood table.
const TABLE: usize = 1024;
/// Particles tried as the centre of the estimate's region.
const CANDIDATES: usize = 32;

/// `a` wrapped into (-pi, pi].
pub fn wrap(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w == -PI {
        PI
    } else {
        w
    }
}

impl ParticleFilter {
    /// `cfg.particles` particles drawn around `pose` with the configured initial spread,
    /// from the seeded stream `seed`.
    pub fn new(cfg: LocalizationConfig, pose: [f64; 3], seed: u64) -> Self {
        let n = cfg.particles;
        let mut f = Self {
            cfg,
            particles: Vec::with_capacity(n),
            spare: Vec::with_capacity(n),
            log_likelihood: vec![0.0; n],
            beam_ll: vec![0.0; n * super::MAX_BEAMS],
            beam_near: vec![0; super::MAX_BEAMS],
            skipped: 0,
            rng: Rng::new(seed, 0x10ca_112e),
            w_slow: 0.0,
            w_fast: 0.0,
            table: vec![0.0; TABLE + 2],
            table_for: (f64::NAN, f64::NAN),
        };
        f.reset(pose);
        f
    }

    /// Draws every particle afresh around `pose` (the initial spread).
    pub fn reset(&mut self, pose: [f64; 3]) {
        let s = self.cfg.initial_sigma;
        let n = self.cfg.particles;
        self.particles.clear();
        for _ in 0..n {
            let p = [
                pose[0] + self.rng.normal(s[0]),
                pose[1] + self.rng.normal(s[1]),
                wrap(pose[2] + self.rng.normal(s[2])),
            ];
            self.particles.push(Particle {
                pose: p,
                weight: 1.0 / n as f64,
            });
        }
        self.w_slow = 0.0;
        self.w_fast = 0.0;
    }

    /// Moves every particle by the odometry's increment `delta` (dx, dy, dyaw in the base's
    /// frame at the increment's start), with noise: the translation's standard deviation
    /// `alpha[0] |d| + alpha[1] |dyaw|` along and across, the turn's `alpha[2] |dyaw| +
    /// alpha[3] |d|`.
    pub fn predict(&mut self, delta: [f64; 3]) {
        let a = self.cfg.alpha;
        let d = delta[0].hypot(delta[1]);
        let sigma_t = a[0] * d + a[1] * delta[2].abs();
        let sigma_r = a[2] * delta[2].abs() + a[3] * d;
        for p in &mut self.particles {
            let dx = delta[0] + self.rng.normal(sigma_t);
            let dy = delta[1] + self.rng.normal(sigma_t);
            let dyaw = delta[2] + self.rng.normal(sigma_r);
            let (s, c) = p.pose[2].sin_cos();
            p.pose = [
                p.pose[0] + c * dx - s * dy,
                p.pose[1] + s * dx + c * dy,
                wrap(p.pose[2] + dyaw),
            ];
        }
    }

    /// Weighs the particles by the beams' endpoints `points` (in the base frame, m): each
    /// endpoint's likelihood `z_hit exp(-d^2 / 2 sigma_hit^2) + z_rand / range_max` at its
    /// field distance `d`, the product over the beams tempered by `beam_weight`. Then the
    /// recovery's averages, and resampling when the effective number of particles is below
    /// half. Whether the particles were resampled.
    pub fn correct(&mut self, field: &LikelihoodField, points: &[[f64; 2]], range_max: f64) -> bool {
        if points.is_empty() {
            return false;
        }
        let c = self.cfg;
        if self.table_for != (range_max, field.cap()) {
            let inv_two_sigma2 = 1.0 / (2.0 * c.sigma_hit * c.sigma_hit);
            let floor = c.z_rand / range_max.max(1e-3);
            for (k, v) in self.table.iter_mut().enumerate() {
                let d = field.cap() * k as f64 / TABLE as f64;
                *v = (c.z_hit * (-d * d * inv_two_sigma2).exp() + floor).ln();
            }
            self.table_for = (range_max, field.cap());
        }
        let per_metre = TABLE as f64 / field.cap();
        let table = &self.table;
        let points = &points[..points.len().min(super::MAX_BEAMS)];
        let nb = points.len();
        let near = (c.beam_skip_distance * per_metre).min(TABLE as f64);
        self.beam_near[..nb].fill(0);
        for (p, lls) in self.particles.iter().zip(self.beam_ll.chunks_exact_mut(nb)) {
            let (s, cs) = p.pose[2].sin_cos();
            for ((q, ll), n) in points.iter().zip(lls.iter_mut()).zip(self.beam_near.iter_mut()) {
                let w = [p.pose[0] + cs * q[0] - s * q[1], p.pose[1] + s * q[0] + cs * q[1]];
                // The table read linearly between its steps.
                let x = (field.at(w) * per_metre).min(TABLE as f64);
                let k = x as usize;
                *ll = (table[k] + (table[k + 1] - table[k]) * (x - k as f64)) as f32;
                *n += u32::from(x < near);
            }
        }
        let needed = c.beam_skip_threshold * self.particles.len() as f64;
        let kept = |n: u32| f64::from(n) >= needed;
        self.skipped = self.beam_near[..nb].iter().filter(|n| !kept(**n)).count();
        let all = self.skipped as f64 > c.beam_skip_error_threshold * nb as f64;
        if all {
            self.skipped = 0;
        }
        let mut best = f64::NEG_INFINITY;
        for (lls, ll) in self.beam_ll.chunks_exact(nb).zip(self.log_likelihood.iter_mut()) {
            let mut sum = 0.0;
            for (b, l) in lls.iter().enumerate() {
                if all || kept(self.beam_near[b]) {
                    sum += f64::from(*l);
                }
            }
            *ll = sum;
            best = best.max(sum);
        }
        // The mean over the particles of the beams' geometric-mean likelihood, for recovery;
        // the weights, relative to the best particle's.
        let beams = (nb - self.skipped).max(1) as f64;
        let c = &self.cfg;
        let mut mean_likelihood = 0.0;
        let mut total = 0.0;
        for (p, &ll) in self.particles.iter_mut().zip(&self.log_likelihood) {
            mean_likelihood += p.weight * (ll / beams).exp();
            p.weight *= ((ll - best) * c.beam_weight).exp();
            total += p.weight;
        }
        if !(total > 0.0 && total.is_finite()) {
            let n = self.particles.len() as f64;
            for p in &mut self.particles {
                p.weight = 1.0 / n;
            }
        } else {
            for p in &mut self.particles {
                p.weight /= total;
            }
        }
        if self.w_slow == 0.0 {
            self.w_slow = mean_likelihood;
            self.w_fast = mean_likelihood;
        } else {
            self.w_slow += c.recovery_alpha_slow * (mean_likelihood - self.w_slow);
            self.w_fast += c.recovery_alpha_fast * (mean_likelihood - self.w_fast);
        }
        let effective = 1.0 / self.particles.iter().map(|p| p.weight * p.weight).sum::<f64>();
        let inject = self.injection();
        if effective < 0.5 * self.particles.len() as f64 || inject > 0.0 {
            self.resample(inject);
            return true;
        }
        false
    }

    /// Beams left out of the last update (none when nearly all would have been).
    pub fn skipped(&self) -> usize {
        self.skipped
    }

    /// The share of particles recovery draws afresh: `1 - w_fast / w_slow` when positive.
    pub fn injection(&self) -> f64 {
        if self.w_slow > 0.0 {
            (1.0 - self.w_fast / self.w_slow).max(0.0)
        } else {
            0.0
        }
    }

    /// Low-variance resampling; a share `inject` of the new particles is drawn around the
    /// estimate instead (uniform within the recovery radius, the yaw within the recovery
    /// angle).
    fn resample(&mut self, inject: f64) {
        let n = self.particles.len();
        let centre = if inject > 0.0 { self.estimate().0 } else { [0.0; 3] };
        let (radius, angle) = (self.cfg.recovery_radius, self.cfg.recovery_angle);
        self.spare.clear();
        let step = 1.0 / n as f64;
        let mut u = self.rng.unit() * step;
        let (mut k, mut cumulative) = (0, self.particles[0].weight);
        for _ in 0..n {
            if self.rng.unit() < inject {
                let (r, a) = (radius * self.rng.unit().sqrt(), self.rng.uniform(-PI, PI));
                self.spare.push(Particle {
                    pose: [
                        centre[0] + r * a.cos(),
                        centre[1] + r * a.sin(),
                        wrap(centre[2] + self.rng.uniform(-angle, angle)),
                    ],
                    weight: step,
                });
                continue;
            }
            while u > cumulative && k + 1 < n {
                k += 1;
                cumulative += self.particles[k].weight;
            }
            self.spare.push(Particle {
                pose: self.particles[k].pose,
                weight: step,
            });
            u += step;
        }
        std::mem::swap(&mut self.particles, &mut self.spare);
    }

    /// The estimate and its covariance (x, y, yaw; row-major 3 x 3): the weighted mean of the
    /// particles within `cluster_radius` of the heaviest region (the weighted mean of those
    /// near the candidate with the most weight near it, taken twice), the yaw's mean on the
    /// circle.
    pub fn estimate(&self) -> ([f64; 3], [f64; 9]) {
        let r2 = self.cfg.cluster_radius.powi(2);
        // The heaviest region: of [`CANDIDATES`] particles spread over the set, the one with the
        // most weight within the cluster radius (after resampling every weight is the same, and
        // the heaviest single particle may be a stray drawn by recovery).
        let n = self.particles.len();
        let weight_near = |c: &[f64; 3]| -> f64 {
            self.particles
                .iter()
                .filter(|p| (p.pose[0] - c[0]).powi(2) + (p.pose[1] - c[1]).powi(2) <= r2)
                .map(|p| p.weight)
                .sum()
        };
        let mut centre = self.particles.first().map_or([0.0; 3], |p| p.pose);
        let mut best = f64::NEG_INFINITY;
        for k in 0..CANDIDATES.min(n) {
            let pose = self.particles[k * n / CANDIDATES.min(n)].pose;
            let w = weight_near(&pose);
            if w > best {
                (best, centre) = (w, pose);
            }
        }
        let mut cov = [0.0; 9];
        for _ in 0..2 {
            let near = |p: &&Particle| (p.pose[0] - centre[0]).powi(2) + (p.pose[1] - centre[1]).powi(2) <= r2;
            let (mut w, mut x, mut y, mut s, mut c) = (0.0, 0.0, 0.0, 0.0, 0.0);
            for p in self.particles.iter().filter(near) {
                w += p.weight;
                x += p.weight * p.pose[0];
                y += p.weight * p.pose[1];
                s += p.weight * p.pose[2].sin();
                c += p.weight * p.pose[2].cos();
            }
            if w <= 0.0 {
                break;
            }
            let mean = [x / w, y / w, s.atan2(c)];
            cov = [0.0; 9];
            for p in self.particles.iter().filter(near) {
                let e = [p.pose[0] - mean[0], p.pose[1] - mean[1], wrap(p.pose[2] - mean[2])];
                for i in 0..3 {
                    for j in 0..3 {
                        cov[3 * i + j] += p.weight * e[i] * e[j] / w;
                    }
                }
            }
            centre = mean;
        }
        (centre, cov)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// After resampling every weight is the same: the estimate is where most particles are,
    /// wherever in the set the strays recovery drew sit (last, where "the heaviest" found one).
    #[test]
    fn the_estimate_is_the_heaviest_region_not_a_stray() {
        let mut f = ParticleFilter::new(LocalizationConfig::default(), [2.0, 1.0, 0.3], 1);
        let n = f.particles.len();
        for (k, p) in f.particles.iter_mut().enumerate() {
            p.weight = 1.0 / n as f64;
            if k >= n - n / 20 {
                p.pose = [2.8, 0.2, -0.1];
            }
        }
        let (pose, _) = f.estimate();
        assert!((pose[0] - 2.0).hypot(pose[1] - 1.0) < 0.02, "{pose:?}");
        assert!((pose[2] - 0.3).abs() < 0.01, "{pose:?}");
    }
}
