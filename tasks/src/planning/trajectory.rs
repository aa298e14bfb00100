//! The trajectory the whole-body controller tracks: a bounded number of quintic Bezier
//! segments over the end effector's pose (x, y, z, roll, pitch, yaw), fixed-size, sampled at
//! any time into position, velocity and acceleration without allocation.

// Loops over the pose's dimensions index several arrays at once, as the formulas do.
#![allow(clippy::needless_range_loop)]

/// Pose dimensions: x, y, z, roll, pitch, yaw.
pub const DIM: usize = 6;
/// Segments a trajectory holds (as the runtime's message).
pub const MAX_SEGMENTS: usize = 32;

/// One quintic segment: its duration and six control points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BezierSegment {
    /// Duration (s).
    pub duration: f64,
    /// Control points, one per row.
    pub points: [[f64; DIM]; 6],
}

/// A sample of the trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Position.
    pub position: [f64; DIM],
    /// Velocity (per second).
    pub velocity: [f64; DIM],
    /// Acceleration (per second squared).
    pub acceleration: [f64; DIM],
    /// The time is past the end: the sample holds the last point at rest.
    pub finished: bool,
}

/// The trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trajectory {
    /// Time of the first segment's start (s, the caller's clock).
    pub start_time: f64,
    /// Valid segments.
    pub segment_count: usize,
    /// The segments.
    pub segments: [BezierSegment; MAX_SEGMENTS],
}

impl Default for Trajectory {
    fn default() -> Self {
        Self {
            start_time: 0.0,
            segment_count: 0,
            segments: [BezierSegment {
                duration: 0.0,
                points: [[0.0; DIM]; 6],
            }; MAX_SEGMENTS],
        }
    }
}

/// Bernstein basis of degree `n` at `u`.
fn bernstein<const N: usize>(u: f64) -> [f64; N] {
    let n = N - 1;
    let mut out = [0.0; N];
    let binom = |k: usize| -> f64 {
        let mut c = 1.0;
        for i in 0..k {
            c = c * (n - i) as f64 / (i + 1) as f64;
        }
        c
    };
    for (k, o) in out.iter_mut().enumerate() {
        *o = binom(k) * u.powi(k as i32) * (1.0 - u).powi((n - k) as i32);
    }
    out
}

impl BezierSegment {
    /// Position, velocity and acceleration at `u` in [0, 1] of the segment.
    pub fn eval(&self, u: f64) -> Sample {
        let p = &self.points;
        let h = self.duration;
        let b5 = bernstein::<6>(u);
        let b4 = bernstein::<5>(u);
        let b3 = bernstein::<4>(u);
        let mut s = Sample::default();
        for d in 0..DIM {
            s.position[d] = (0..6).map(|i| b5[i] * p[i][d]).sum();
            s.velocity[d] = 5.0 / h * (0..5).map(|i| b4[i] * (p[i + 1][d] - p[i][d])).sum::<f64>();
            s.acceleration[d] = 20.0 / (h * h)
                * (0..4)
                    .map(|i| b3[i] * (p[i + 2][d] - 2.0 * p[i + 1][d] + p[i][d]))
                    .sum::<f64>();
        }
        s
    }
}

impl Trajectory {
    /// Total duration (s).
    pub fn duration(&self) -> f64 {
        self.segments[..self.segment_count].iter().map(|s| s.duration).sum()
    }

    /// The sample at time `t` (the caller's clock). Before the start: the first point, at
    /// the start's velocity and acceleration; after the end: the last point at rest, with
    /// `finished`. An empty trajectory gives `None`.
    pub fn sample(&self, t: f64) -> Option<Sample> {
        if self.segment_count == 0 || !t.is_finite() {
            return None;
        }
        let mut local = (t - self.start_time).max(0.0);
        for seg in &self.segments[..self.segment_count] {
            if local <= seg.duration {
                return Some(seg.eval(local / seg.duration));
            }
            local -= seg.duration;
        }
        let last = &self.segments[self.segment_count - 1];
        Some(Sample {
            position: last.points[5],
            velocity: [0.0; DIM],
            acceleration: [0.0; DIM],
            finished: true,
        })
    }

    /// The curve's length in the plane (x, y), by Simpson's rule on the speed.
    pub fn planar_length(&self) -> f64 {
        let mut total = 0.0;
        for seg in &self.segments[..self.segment_count] {
            let n = 16;
            let speed = |u: f64| {
                let s = seg.eval(u);
                s.velocity[0].hypot(s.velocity[1])
            };
            let mut sum = speed(0.0) + speed(1.0);
            for k in 1..n {
                let w = if k % 2 == 1 { 4.0 } else { 2.0 };
                sum += w * speed(k as f64 / n as f64);
            }
            total += sum / (3.0 * n as f64) * seg.duration;
        }
        total
    }

    /// The largest planar speed and acceleration along the trajectory, sampled at
    /// `per_segment + 1` evenly spaced points of every segment.
    pub fn planar_extremes(&self, per_segment: usize) -> (f64, f64) {
        let (mut v, mut a) = (0.0f64, 0.0f64);
        let n = per_segment.max(1);
        for seg in &self.segments[..self.segment_count] {
            for k in 0..=n {
                let s = seg.eval(k as f64 / n as f64);
                v = v.max(s.velocity[0].hypot(s.velocity[1]));
                a = a.max(s.acceleration[0].hypot(s.acceleration[1]));
            }
        }
        (v, a)
    }
}
