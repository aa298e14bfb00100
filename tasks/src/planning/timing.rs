//! Algorithm 1 of the paper, the time allocation of the waypoints: starting from the uniform
//! allocation over `T_min = path length / v_max`, draw `N` allocations of the interior
//! waypoint times uniformly in `[0, alpha T_min]` (sorted; the last waypoint at `alpha T_min`),
//! build each spline and keep the shortest (in the plane). An allocation whose spline
//! exceeds the base's speed or acceleration limit is stretched in time until it does not:
//! scaling every time by k leaves this spline's curve unchanged and divides its speed by k and
//! its acceleration by k^2, so one stretch by the measured excess (with 2 % margin for the
//! sampling of the extremes) suffices. Seeded: the same seed gives the same allocation.

use crate::planning::spline::{spline, Boundary, SplineError};
use crate::planning::trajectory::{Trajectory, DIM, MAX_SEGMENTS};
use serde::Deserialize;

/// Algorithm 1's parameters (`[planning.timing]`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimingConfig {
    /// Samples N.
    pub samples: usize,
    /// alpha > 1: the window is `[0, alpha T_min]`.
    pub alpha: f64,
    /// Speed used for `T_min` and bound on the result (m/s).
    pub max_speed: f64,
    /// Bound on the planar acceleration of the result (m/s^2).
    pub max_acceleration: f64,
}

impl Default for TimingConfig {
    fn default() -> Self {
        Self {
            samples: 50,
            alpha: 1.5,
            max_speed: 0.8,
            max_acceleration: 1.0,
        }
    }
}

/// What Algorithm 1 found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timed {
    /// The planar length of the chosen spline (m).
    pub length: f64,
    /// The uniform allocation's length, for comparison (m).
    pub uniform_length: f64,
    /// Samples that had to be stretched to meet the limits.
    pub stretched: usize,
}

/// A small seeded generator (SplitMix64) for the samples.
struct SplitMix(u64);

impl SplitMix {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Samples per segment when measuring the extremes.
const EXTREME_SAMPLES: usize = 12;

/// The spline at `times`, stretched once if it exceeds the limits; whether it was.
fn feasible(
    times: &mut [f64],
    points: &[[f64; DIM]],
    b: &Boundary,
    cfg: &TimingConfig,
    out: &mut Trajectory,
) -> Result<usize, SplineError> {
    spline(times, points, b, out)?;
    let (v, a) = out.planar_extremes(EXTREME_SAMPLES);
    let k = (v / cfg.max_speed).max((a / cfg.max_acceleration).sqrt());
    if k <= 1.0 {
        return Ok(0);
    }
    let t0 = times[0];
    for t in times.iter_mut() {
        *t = t0 + (*t - t0) * k * 1.02;
    }
    spline(times, points, b, out)?;
    Ok(1)
}

/// Algorithm 1 over `points` (the first at time 0), into `out`.
pub fn allocate(
    points: &[[f64; DIM]],
    boundary: &Boundary,
    cfg: &TimingConfig,
    seed: u64,
    out: &mut Trajectory,
) -> Result<Timed, SplineError> {
    let n = points.len();
    if n < 2 {
        return Err(SplineError::TooFewWaypoints);
    }
    if n - 1 > MAX_SEGMENTS {
        return Err(SplineError::TooManySegments(n - 1));
    }
    if let Some(k) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(SplineError::NonFinite(k));
    }
    // The path length over the waypoints, and T_min.
    let mut chord = [0.0; MAX_SEGMENTS + 1];
    for k in 1..n {
        chord[k] = chord[k - 1] + (points[k][0] - points[k - 1][0]).hypot(points[k][1] - points[k - 1][1]);
    }
    let length = chord[n - 1].max(1e-3);
    let t_min = length / cfg.max_speed;
    // The uniform allocation: times proportional to the distance travelled.
    let mut times = [0.0; MAX_SEGMENTS + 1];
    for k in 1..n {
        // Proportional to distance, with a floor so that coincident waypoints still get time.
        times[k] = times[k - 1] + ((chord[k] - chord[k - 1]) / length).max(0.02) * t_min;
    }
    let mut best = Trajectory::default();
    let mut stretched = feasible(&mut times[..n], points, boundary, cfg, &mut best)?;
    let uniform_length = best.planar_length();
    let mut best_length = uniform_length;
    let mut rng = SplitMix(seed);
    let t_max = cfg.alpha * t_min;
    let mut candidate = Trajectory::default();
    for _ in 0..cfg.samples {
        let mut t = [0.0; MAX_SEGMENTS + 1];
        for ti in t.iter_mut().take(n - 1).skip(1) {
            *ti = rng.unit() * t_max;
        }
        t[n - 1] = t_max;
        t[1..n - 1].sort_unstable_by(f64::total_cmp);
        // Strictly increasing: coincident draws are nudged apart.
        let mut ok = true;
        for k in 1..n {
            if t[k] <= t[k - 1] + 1e-3 {
                t[k] = t[k - 1] + 1e-3;
            }
            ok &= t[k].is_finite();
        }
        if !ok {
            continue;
        }
        stretched += feasible(&mut t[..n], points, boundary, cfg, &mut candidate)?;
        let l = candidate.planar_length();
        if l < best_length {
            best_length = l;
            best = candidate;
        }
    }
    *out = best;
    Ok(Timed {
        length: best_length,
        uniform_length,
        stretched,
    })
}
