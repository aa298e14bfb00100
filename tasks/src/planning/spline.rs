//! Quintic Bezier splines through timed waypoints, C2 at every waypoint: each segment is the
//! quintic with the position, velocity and acceleration chosen at its two ends, written as its
//! six Bezier control points, so consecutive segments share position, velocity and
//! acceleration where they meet. Interior velocities are the time-weighted mean of the
//! neighbouring chord slopes and interior accelerations their divided difference; the first
//! and last ones are given (the boundary conditions). Every dimension is independent.

// Loops over the pose's dimensions index several arrays at once, as the formulas do.
#![allow(clippy::needless_range_loop)]

use crate::planning::trajectory::{BezierSegment, Trajectory, DIM, MAX_SEGMENTS};

/// Why a spline cannot be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SplineError {
    /// Fewer than two waypoints.
    #[error("a spline needs at least 2 waypoints")]
    TooFewWaypoints,
    /// More segments than a trajectory holds.
    #[error("{0} segments: a trajectory holds at most {MAX_SEGMENTS}")]
    TooManySegments(usize),
    /// Times not strictly increasing, or not finite.
    #[error("waypoint times must be finite and strictly increasing (at waypoint {0})")]
    BadTimes(usize),
    /// A non-finite waypoint or boundary value.
    #[error("waypoint {0} or a boundary condition is not finite")]
    NonFinite(usize),
}

/// The velocity and acceleration at both ends.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Boundary {
    /// Velocity at the start.
    pub v0: [f64; DIM],
    /// Acceleration at the start.
    pub a0: [f64; DIM],
    /// Velocity at the end.
    pub v1: [f64; DIM],
    /// Acceleration at the end.
    pub a1: [f64; DIM],
}

/// The Bezier control points of the quintic over `h` seconds from `(p0, v0, a0)` to
/// `(p1, v1, a1)`.
pub fn segment(p0: f64, v0: f64, a0: f64, p1: f64, v1: f64, a1: f64, h: f64) -> [f64; 6] {
    [
        p0,
        p0 + v0 * h / 5.0,
        p0 + 2.0 * v0 * h / 5.0 + a0 * h * h / 20.0,
        p1 - 2.0 * v1 * h / 5.0 + a1 * h * h / 20.0,
        p1 - v1 * h / 5.0,
        p1,
    ]
}

/// The spline through `points` at `times` (seconds from the trajectory's start, the first
/// usually 0) with `boundary`, into `out`.
pub fn spline(
    times: &[f64],
    points: &[[f64; DIM]],
    boundary: &Boundary,
    out: &mut Trajectory,
) -> Result<(), SplineError> {
    let n = points.len();
    if n < 2 || times.len() != n {
        return Err(SplineError::TooFewWaypoints);
    }
    if n - 1 > MAX_SEGMENTS {
        return Err(SplineError::TooManySegments(n - 1));
    }
    for k in 0..n {
        if !times[k].is_finite() || (k > 0 && times[k] <= times[k - 1]) {
            return Err(SplineError::BadTimes(k));
        }
        if !points[k].iter().all(|v| v.is_finite()) {
            return Err(SplineError::NonFinite(k));
        }
    }
    let b = boundary;
    if ![b.v0, b.a0, b.v1, b.a1].iter().flatten().all(|v| v.is_finite()) {
        return Err(SplineError::NonFinite(0));
    }
    // Velocity and acceleration at waypoint k, per dimension.
    let derivatives = |k: usize, d: usize| -> (f64, f64) {
        if k == 0 {
            return (b.v0[d], b.a0[d]);
        }
        if k == n - 1 {
            return (b.v1[d], b.a1[d]);
        }
        let (h0, h1) = (times[k] - times[k - 1], times[k + 1] - times[k]);
        let (s0, s1) = (
            (points[k][d] - points[k - 1][d]) / h0,
            (points[k + 1][d] - points[k][d]) / h1,
        );
        ((s0 * h1 + s1 * h0) / (h0 + h1), 2.0 * (s1 - s0) / (h0 + h1))
    };
    out.segment_count = n - 1;
    out.start_time = times[0];
    for k in 0..n - 1 {
        let h = times[k + 1] - times[k];
        let mut seg = BezierSegment {
            duration: h,
            points: [[0.0; DIM]; 6],
        };
        for d in 0..DIM {
            let (v0, a0) = derivatives(k, d);
            let (v1, a1) = derivatives(k + 1, d);
            let c = segment(points[k][d], v0, a0, points[k + 1][d], v1, a1, h);
            for (i, ci) in c.iter().enumerate() {
                seg.points[i][d] = *ci;
            }
        }
        out.segments[k] = seg;
    }
    Ok(())
}
