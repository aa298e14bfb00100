//! Conversions between the tasks' types and the runtime's messages: what the processes do
//! at their edges (the tasks know nothing of the runtime, the messages nothing of nalgebra).

use moca_runtime::msg;
use moca_tasks::planning::trajectory::{BezierSegment, Trajectory, DIM, MAX_SEGMENTS};

const _: () = assert!(DIM == msg::POSE_DIM && MAX_SEGMENTS == msg::MAX_TRAJECTORY_SEGMENTS && msg::BEZIER_POINTS == 6);

/// A trajectory as the planner publishes it; `start_ns` is its start on the message clock
/// (the tasks' trajectory starts at `start_time` seconds of the same clock).
pub fn trajectory_to_msg(t: &Trajectory, goal_id: u32, out: &mut msg::Trajectory) {
    out.start_ns = (t.start_time * 1e9).round().max(0.0) as u64;
    out.goal_id = goal_id;
    out.segment_count = t.segment_count as u32;
    for (m, s) in out.segments.iter_mut().zip(&t.segments) {
        m.duration = s.duration;
        m.points = s.points;
    }
}

/// The trajectory a controller tracks, from the message; `None` when the message is not a
/// valid trajectory (too many segments, a non-finite or non-positive duration, a non-finite
/// point): the controller then keeps the last valid one.
pub fn trajectory_from_msg(m: &msg::Trajectory) -> Option<Trajectory> {
    let n = m.segment_count as usize;
    if n == 0 || n > MAX_SEGMENTS {
        return None;
    }
    let mut t = Trajectory {
        start_time: m.start_ns as f64 * 1e-9,
        segment_count: n,
        ..Trajectory::default()
    };
    for (s, ms) in t.segments.iter_mut().zip(&m.segments[..n]) {
        let valid = ms.duration.is_finite() && ms.duration > 0.0 && ms.points.iter().flatten().all(|v| v.is_finite());
        if !valid {
            return None;
        }
        *s = BezierSegment {
            duration: ms.duration,
            points: ms.points,
        };
    }
    Some(t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use moca_runtime::msg::Message;
    use moca_tasks::planning::spline::{spline, Boundary};

    #[test]
    fn a_trajectory_survives_the_message_and_a_bad_one_is_refused() {
        let points = [
            [0.0, 0.0, 0.9, 3.1, 0.0, 0.0],
            [1.0, 0.5, 0.9, 3.1, 0.0, 0.3],
            [2.0, 0.0, 0.9, 3.1, 0.0, 0.6],
        ];
        let mut t = Trajectory::default();
        spline(&[0.0, 1.5, 3.0], &points, &Boundary::default(), &mut t).unwrap();
        t.start_time = 12.5;
        let mut m = msg::Trajectory::zeroed();
        trajectory_to_msg(&t, 7, &mut m);
        assert_eq!((m.goal_id, m.segment_count, m.start_ns), (7, 2, 12_500_000_000));
        let back = trajectory_from_msg(&m).unwrap();
        assert_eq!(back, t);
        m.segments[1].duration = f64::NAN;
        assert!(trajectory_from_msg(&m).is_none());
        m.segments[1].duration = 1.5;
        m.segment_count = 33;
        assert!(trajectory_from_msg(&m).is_none());
    }
}
