//! Conversions between the tasks' types and the catalogue's messages, at the nodes' edges (the
//! tasks know nothing of the messages, the messages nothing of nalgebra). A message is input:
//! what does not convert is refused, never trusted.

use moca_msgs as msg;
use moca_tasks::control::arm::{ArmTarget, TargetFrame};
use moca_tasks::planning::obstacles::ObstacleWindow;
use moca_tasks::planning::trajectory::{BezierSegment, Trajectory, DIM, MAX_SEGMENTS};
use moca_tasks::vision::laser;
use moca_tasks::vision::tracker::PartnerState;
use moca_tasks::vision::HumanEstimate;

const _: () = assert!(DIM == msg::POSE_DIM && MAX_SEGMENTS == msg::MAX_TRAJECTORY_SEGMENTS && msg::BEZIER_POINTS == 6);

/// A still target as position and quaternion (x, y, z, qx, qy, qz, qw).
pub fn pose7_of(t: &ArmTarget) -> [f64; 7] {
    let (p, q) = (t.position, t.orientation);
    [p[0], p[1], p[2], q[0], q[1], q[2], q[3]]
}

/// The still target in `frame` of a position and quaternion; `None` when not finite or the
/// quaternion is zero.
pub fn target_of_pose7(p: &[f64; 7], frame: TargetFrame) -> Option<ArmTarget> {
    let norm = p[3..].iter().map(|v| v * v).sum::<f64>();
    (p.iter().all(|v| v.is_finite()) && norm > 1e-12).then(|| ArmTarget {
        position: [p[0], p[1], p[2]],
        orientation: [p[3], p[4], p[5], p[6]],
        twist: [0.0; 6],
        frame,
    })
}

/// The vision task's estimate as the message the vision process publishes.
pub fn human_pose_of(e: &HumanEstimate) -> msg::HumanPose {
    let tracking = match e.state {
        PartnerState::Searching => msg::Tracking::None,
        PartnerState::Tracked => msg::Tracking::Tracked,
        PartnerState::Coasting => msg::Tracking::Coasting,
        PartnerState::Lost => msg::Tracking::Lost,
    };
    msg::HumanPose {
        keypoints: e.keypoints,
        velocity: e.velocity,
        valid: e.valid.iter().enumerate().fold(0, |m, (i, v)| m | (u32::from(*v) << i)),
        person_id: e.partner_id,
        tracking: tracking as u32,
        people_seen: e.people_seen as u32,
        position: e.position.unwrap_or([f64::NAN; 2]),
        position_sigma: e.position_sigma,
        seen_ns: e.seen_ns,
        people: e.people,
        people_count: e.people_count as u32,
        ..msg::HumanPose::default()
    }
}

/// The estimate of a message; `None` for an unknown tracking code or a non-finite valid
/// keypoint.
pub fn estimate_of(m: &msg::HumanPose) -> Option<HumanEstimate> {
    let state = match msg::Tracking::from_code(m.tracking)? {
        msg::Tracking::None => PartnerState::Searching,
        msg::Tracking::Tracked => PartnerState::Tracked,
        msg::Tracking::Coasting => PartnerState::Coasting,
        msg::Tracking::Lost => PartnerState::Lost,
    };
    let mut valid = [false; msg::KEYPOINTS];
    for (i, v) in valid.iter_mut().enumerate() {
        *v = m.valid & (1 << i) != 0;
        if *v && !m.keypoints[i].iter().all(|c| c.is_finite()) {
            return None;
        }
    }
    Some(HumanEstimate {
        stamp_ns: m.header.stamp_ns,
        state,
        partner_id: m.person_id,
        keypoints: m.keypoints,
        valid,
        position: (state != PartnerState::Searching && m.position.iter().all(|v| v.is_finite())).then_some(m.position),
        position_sigma: m.position_sigma,
        seen_ns: m.seen_ns,
        velocity: m.velocity,
        people_seen: m.people_seen as usize,
        people: m.people,
        people_count: m.tracked_people()?.len(),
    })
}

/// An obstacle window as a message.
pub fn window_to_msg(w: &ObstacleWindow, out: &mut msg::ObstacleWindowMsg) {
    let (width, height) = w.size();
    out.origin = w.origin();
    out.resolution = moca_tasks::planning::obstacles::ObstacleField::resolution(w);
    out.width = width as u32;
    out.height = height as u32;
    let d = w.distances();
    out.distance[..d.len()].copy_from_slice(d);
}

/// Takes the window of a message into `out`.
pub fn window_from_msg(
    m: &msg::ObstacleWindowMsg,
    out: &mut ObstacleWindow,
) -> Result<(), moca_tasks::planning::obstacles::WindowError> {
    out.set(m.origin, m.resolution, m.width as usize, m.height as usize, &m.distance)
}

/// A trajectory as a message; `start_ns` is its start on the message clock (the tasks'
/// trajectory starts at `start_time` seconds of the same clock). `None`: no trajectory (no
/// segments).
pub fn trajectory_to_msg(t: Option<&Trajectory>, out: &mut msg::Trajectory) {
    let Some(t) = t else {
        out.segment_count = 0;
        return;
    };
    out.start_ns = (t.start_time * 1e9).round().max(0.0) as u64;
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

/// A laser scan message as the tasks take it; `None` when its count is beyond its ranges.
pub fn scan_of(m: &msg::LaserScan) -> Option<laser::Scan<'_>> {
    Some(laser::Scan {
        angle_min: m.angle_min,
        angle_increment: m.angle_increment,
        ranges: m.valid_ranges()?,
        range_max: m.range_max,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use moca_msgs::Message;

    #[test]
    fn estimates_survive_their_messages() {
        let mut e = HumanEstimate {
            stamp_ns: 5,
            state: PartnerState::Coasting,
            partner_id: 3,
            keypoints: [[0.5; 3]; msg::KEYPOINTS],
            valid: [false; msg::KEYPOINTS],
            position: Some([0.4, 0.6]),
            position_sigma: 0.2,
            seen_ns: 4,
            velocity: [0.1, -0.2],
            people_seen: 2,
            people: [[0.0; 2]; 16],
            people_count: 2,
        };
        e.people[..2].copy_from_slice(&[[0.4, 0.6], [2.0, -1.0]]);
        e.valid[1] = true;
        e.valid[8] = true;
        let mut m = human_pose_of(&e);
        m.header.stamp_ns = 5;
        assert_eq!(estimate_of(&m), Some(e));
        m.tracking = 9;
        assert_eq!(estimate_of(&m), None);
        m.tracking = 1;
        m.people_count = 17;
        assert_eq!(estimate_of(&m), None, "more people than a message holds");
        m.people_count = 2;
        m.keypoints[8][0] = f64::NAN;
        assert_eq!(estimate_of(&m), None);
    }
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
        trajectory_to_msg(Some(&t), &mut m);
        assert_eq!((m.segment_count, m.start_ns), (2, 12_500_000_000));
        let back = trajectory_from_msg(&m).unwrap();
        assert_eq!(back, t);
        m.segments[1].duration = f64::NAN;
        assert!(trajectory_from_msg(&m).is_none());
        m.segments[1].duration = 1.5;
        m.segment_count = 33;
        assert!(trajectory_from_msg(&m).is_none());
        trajectory_to_msg(None, &mut m);
        assert!(trajectory_from_msg(&m).is_none());
    }
}
