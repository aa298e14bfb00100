//! Conversions between the tasks' types and the runtime's messages: what the processes do
//! at their edges (the tasks know nothing of the runtime, the messages nothing of nalgebra).

use moca_hal::devices::{GripState, LaserScan, StereoFrame, ViewDetections, MAX_PEOPLE};
use moca_runtime::msg;
use moca_tasks::control::arm::{ArmTarget, TargetFrame};
use moca_tasks::followme::{FollowMode, PrimitiveStep};
use moca_tasks::planning::costmap::ObstacleWindow;
use moca_tasks::planning::trajectory::{BezierSegment, Trajectory, DIM, MAX_SEGMENTS};
use moca_tasks::vision::tracker::PartnerState;
use moca_tasks::vision::HumanEstimate;

const _: () = assert!(DIM == msg::POSE_DIM && MAX_SEGMENTS == msg::MAX_TRAJECTORY_SEGMENTS && msg::BEZIER_POINTS == 6);
const _: () = assert!(MAX_PEOPLE == msg::MAX_VIEW_PEOPLE);

/// The follow-me mode as a code: 0 visual, 1 haptic, 2-6 the primitive's steps (grasp,
/// place, stopped, release, return).
pub fn mode_code(m: FollowMode) -> u32 {
    match m {
        FollowMode::Visual => 0,
        FollowMode::Haptic => 1,
        FollowMode::Manipulation(s) => match s {
            PrimitiveStep::Grasp => 2,
            PrimitiveStep::Place => 3,
            PrimitiveStep::Stopped => 4,
            PrimitiveStep::Release => 5,
            PrimitiveStep::Return => 6,
        },
    }
}

/// The mode of a code; `None` for a code no mode has.
pub fn mode_from_code(code: u32) -> Option<FollowMode> {
    Some(match code {
        0 => FollowMode::Visual,
        1 => FollowMode::Haptic,
        2 => FollowMode::Manipulation(PrimitiveStep::Grasp),
        3 => FollowMode::Manipulation(PrimitiveStep::Place),
        4 => FollowMode::Manipulation(PrimitiveStep::Stopped),
        5 => FollowMode::Manipulation(PrimitiveStep::Release),
        6 => FollowMode::Manipulation(PrimitiveStep::Return),
        _ => return None,
    })
}

/// The gripper's state as a code: 0 open, 1 closing, 2 closed empty, 3 holding, 4 opening.
pub fn grip_code(g: GripState) -> u32 {
    match g {
        GripState::Open => 0,
        GripState::Closing => 1,
        GripState::ClosedEmpty => 2,
        GripState::Holding => 3,
        GripState::Opening => 4,
    }
}

/// The gripper's state of a code; `None` for a code no state has.
pub fn grip_from_code(code: u32) -> Option<GripState> {
    Some(match code {
        0 => GripState::Open,
        1 => GripState::Closing,
        2 => GripState::ClosedEmpty,
        3 => GripState::Holding,
        4 => GripState::Opening,
        _ => return None,
    })
}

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
    const NECK: usize = 1;
    Some(HumanEstimate {
        stamp_ns: m.header.stamp_ns,
        state,
        partner_id: m.person_id,
        keypoints: m.keypoints,
        valid,
        position: valid[NECK].then_some(m.keypoints[NECK]),
        velocity: m.velocity,
        people_seen: m.people_seen as usize,
    })
}

/// The arm's state as the message the sim (or the FCI bridge) publishes.
pub fn arm_state_to_msg(a: &moca_hal::devices::ArmState, out: &mut msg::ArmState) {
    out.q = a.q;
    out.dq = a.dq;
    out.tau_j = a.tau_j;
    out.dtau_j = a.dtau_j;
    out.o_t_ee = a.o_t_ee;
    out.o_f_ext_hat_k = a.o_f_ext_hat_k;
    out.tau_ext_hat_filtered = a.tau_ext_hat_filtered;
    out.control_command_success_rate = a.control_command_success_rate;
    out.robot_time_ns = a.time_ns;
}

/// The arm's state of a message.
pub fn arm_state_of(m: &msg::ArmState) -> moca_hal::devices::ArmState {
    moca_hal::devices::ArmState {
        q: m.q,
        dq: m.dq,
        tau_j: m.tau_j,
        dtau_j: m.dtau_j,
        o_t_ee: m.o_t_ee,
        o_f_ext_hat_k: m.o_f_ext_hat_k,
        tau_ext_hat_filtered: m.tau_ext_hat_filtered,
        control_command_success_rate: m.control_command_success_rate,
        time_ns: m.robot_time_ns,
    }
}

/// A laser scan as a message; beams beyond [`msg::MAX_BEAMS`] are cut (the count says how many
/// went).
pub fn scan_to_msg(scan: &LaserScan, out: &mut msg::LaserScanMsg) {
    let n = scan.ranges.len().min(msg::MAX_BEAMS);
    out.angle_min = scan.angle_min;
    out.angle_increment = scan.angle_increment;
    out.range_max = scan.range_max;
    out.count = n as u32;
    out.ranges[..n].copy_from_slice(&scan.ranges[..n]);
}

/// The scan of a message, into `out` (whose ranges keep their capacity); `false` (and `out`
/// untouched) when the count exceeds the beams a message holds.
pub fn scan_from_msg(m: &msg::LaserScanMsg, out: &mut LaserScan) -> bool {
    let n = m.count as usize;
    if n > msg::MAX_BEAMS {
        return false;
    }
    out.angle_min = m.angle_min;
    out.angle_increment = m.angle_increment;
    out.range_max = m.range_max;
    out.stamp_ns = m.header.stamp_ns;
    out.ranges.clear();
    out.ranges.extend_from_slice(&m.ranges[..n]);
    true
}

/// A stereo frame as a message.
pub fn frame_to_msg(f: &StereoFrame, out: &mut msg::StereoFrameMsg) {
    out.left = f.left.people;
    out.right = f.right.people;
    out.left_count = f.left.count as u32;
    out.right_count = f.right.count as u32;
}

/// The frame of a message; `None` when a count exceeds the people a view holds.
pub fn frame_from_msg(m: &msg::StereoFrameMsg) -> Option<StereoFrame> {
    let (l, r) = (m.left_count as usize, m.right_count as usize);
    (l <= MAX_PEOPLE && r <= MAX_PEOPLE).then_some(StereoFrame {
        left: ViewDetections {
            people: m.left,
            count: l,
        },
        right: ViewDetections {
            people: m.right,
            count: r,
        },
        stamp_ns: m.header.stamp_ns,
    })
}

/// An obstacle window as a message.
pub fn window_to_msg(w: &ObstacleWindow, out: &mut msg::ObstacleWindowMsg) {
    let (width, height) = w.size();
    out.origin = w.origin();
    out.resolution = moca_tasks::planning::costmap::ObstacleField::resolution(w);
    out.width = width as u32;
    out.height = height as u32;
    let d = w.distances();
    out.distance[..d.len()].copy_from_slice(d);
}

/// Takes the window of a message into `out`.
pub fn window_from_msg(
    m: &msg::ObstacleWindowMsg,
    out: &mut ObstacleWindow,
) -> Result<(), moca_tasks::planning::costmap::WindowError> {
    out.set(m.origin, m.resolution, m.width as usize, m.height as usize, &m.distance)
}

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

    #[test]
    fn codes_and_estimates_survive_their_messages() {
        for c in 0..7 {
            assert_eq!(mode_from_code(c).map(mode_code), Some(c));
            assert_eq!(grip_from_code(c).map(grip_code), (c < 5).then_some(c));
        }
        assert_eq!(mode_from_code(7), None);
        let mut e = HumanEstimate {
            stamp_ns: 5,
            state: PartnerState::Coasting,
            partner_id: 3,
            keypoints: [[0.5; 3]; msg::KEYPOINTS],
            valid: [false; msg::KEYPOINTS],
            position: None,
            velocity: [0.1, -0.2],
            people_seen: 2,
        };
        e.valid[1] = true;
        e.valid[8] = true;
        e.position = Some(e.keypoints[1]);
        let mut m = human_pose_of(&e);
        m.header.stamp_ns = 5;
        assert_eq!(estimate_of(&m), Some(e));
        m.tracking = 9;
        assert_eq!(estimate_of(&m), None);
        m.tracking = 1;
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
