//! What only the sim world knows: the ground truth the run's report is measured against (never
//! a node's input), the hand's sim devices, and the footprint's collisions.

use crate::{ARM_DOF, BASE_DOF};
use moca_runtime::msg::{Header, ZeroCopySend};

/// The simulation's ground truth, for the recorder and the run's report (never for a node).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.SimTruth.v2")]
pub struct SimTruth {
    /// Message header.
    pub header: Header,
    /// Simulated time since the scenario started (ns).
    pub sim_time_ns: u64,
    /// The base's true pose (x, y, yaw).
    pub base_pose: [f64; BASE_DOF],
    /// The end effector's true position (m).
    pub tcp: [f64; 3],
    /// The joints' true positions and velocities.
    pub q: [f64; ARM_DOF],
    /// See `q`.
    pub dq: [f64; ARM_DOF],
    /// The partner's position (x, y) and heading.
    pub partner: [f64; 3],
    /// The partner's push on the hand (N).
    pub push: [f64; 3],
    /// Time the footprint spent in collision (s).
    pub collision_s: f64,
    /// Smallest clearance of the footprint to an obstacle and to the partner so far (m).
    pub min_clearance: [f64; 2],
    /// Distance the base travelled (m).
    pub base_travel: f64,
    /// Collisions so far.
    pub collisions: u32,
    /// The partner's script step.
    pub partner_step: u32,
    /// 0 resting, 1 in the hand, 2 on the carriage.
    pub toolbox: u32,
    /// Non-zero once the scenario's duration has been simulated.
    pub finished: u32,
}

/// The sim world's hand: the gripper's state and the button on it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.SimHand.v1")]
pub struct SimHand {
    /// Message header.
    pub header: Header,
    /// Non-zero while the button on the hand is pressed.
    pub button: u32,
    /// The gripper's state (see `moca_hal::GripState::code`).
    pub gripper: u32,
}

/// The start of a collision of the base's footprint.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.Hit.v1")]
pub struct Hit {
    /// Message header.
    pub header: Header,
    /// Sim time (s).
    pub time_s: f64,
    /// The base's true pose (x, y, yaw).
    pub pose: [f64; BASE_DOF],
    /// The scenario's obstacle it touched, or -1.
    pub obstacle: i32,
    /// The person it touched (0 the partner, i the walker i - 1), or -1.
    pub person: i32,
}

moca_runtime::message!(SimTruth, SimHand, Hit);

#[cfg(test)]
mod tests {
    use crate::*;
    use core::mem::size_of;

    /// The sum of the field sizes equals the struct size: no implicit padding anywhere.
    #[test]
    fn layout_has_no_padding() {
        let h = size_of::<Header>();
        assert_eq!(size_of::<ArmState>(), h + 8 * (7 * 5 + 16 + 6 + 1) + 8);
        assert_eq!(size_of::<ArmCommand>(), h + 8 * 7);
        assert_eq!(size_of::<HandCommand>(), h + 8);
        assert_eq!(size_of::<FciStats>(), h + 8 * 7);
        assert_eq!(size_of::<ArmStatus>(), h + 8 * (6 + 6 + 7 + 3) + 24);
        assert_eq!(size_of::<Odometry>(), h + 8 * 7);
        assert_eq!(size_of::<Ros2Stats>(), h + 8 * (8 + 9));
        assert_eq!(size_of::<BaseTwist>(), h + 8 * 3);
        assert_eq!(size_of::<BaseCommand>(), h + 8 * 3 + 8 + 8);
        assert_eq!(size_of::<BaseVirtualTorque>(), h + 8 * 3 + 8);
        assert_eq!(size_of::<LaserScan>(), h + 8 * 3 + 8 + 8 * MAX_BEAMS);
        assert_eq!(
            size_of::<StereoFrame>(),
            h + 2 * 8 * MAX_VIEW_PEOPLE * KEYPOINTS * 3 + 8
        );
        assert_eq!(size_of::<HumanPose>(), h + 8 * 81 + 16 + 16 * MAX_TRACKED_PEOPLE + 8);
        assert_eq!(size_of::<LocalizedPose>(), h + 8 * (1 + 3 + 9 + 1 + 3 + 1) + 8);
        assert_eq!(
            size_of::<FollowMeMsg>(),
            h + 8 + 8 * (6 + 2 + 1 + 7 + 7 + 2) + 8 + 8 * 5
        );
        assert_eq!(size_of::<FollowMeEvent>(), h + 8 + 8 * 6);
        assert_eq!(size_of::<BezierSegment>(), 8 + 8 * 36);
        assert_eq!(
            size_of::<Trajectory>(),
            h + 8 + 8 + MAX_TRAJECTORY_SEGMENTS * size_of::<BezierSegment>()
        );
        assert_eq!(size_of::<PlannerStatus>(), h + 8 * 6 + 8);
        assert_eq!(
            size_of::<ObstacleWindowMsg>(),
            h + 8 * 3 + 8 + 4 * OBSTACLE_WINDOW_CELLS * OBSTACLE_WINDOW_CELLS
        );
        assert_eq!(size_of::<SimTruth>(), h + 8 + 8 * (3 + 3 + 14 + 3 + 3 + 1 + 2 + 1) + 16);
        assert_eq!(size_of::<SimHand>(), h + 8);
        assert_eq!(size_of::<Hit>(), h + 8 * 4 + 8);
    }

    #[test]
    fn zeroed_is_never_written() {
        assert_eq!(ArmState::default().header.seq, 0);
        assert_eq!(Trajectory::default().segment_count, 0);
    }

    #[test]
    fn tracking_codes_round_trip_and_reject_unknown() {
        for t in [Tracking::None, Tracking::Tracked, Tracking::Lost, Tracking::Coasting] {
            assert_eq!(Tracking::from_code(t as u32), Some(t));
        }
        assert_eq!(Tracking::from_code(4), None);
    }

    #[test]
    fn a_frame_holds_eight_people_a_view_and_a_bad_count_reads_as_malformed() {
        let mut f = StereoFrame::default();
        for _ in 0..MAX_VIEW_PEOPLE {
            assert!(f.push(View::Left, [[1.0; 3]; KEYPOINTS]));
        }
        assert!(!f.push(View::Left, [[1.0; 3]; KEYPOINTS]));
        assert_eq!(f.people(View::Left).map(<[_]>::len), Some(MAX_VIEW_PEOPLE));
        assert_eq!(f.people(View::Right).map(<[_]>::len), Some(0));
        f.right_count = 9;
        assert!(f.people(View::Right).is_none());
        let mut s = LaserScan::default();
        s.set_ranges((0..2000).map(f64::from));
        assert_eq!(s.count as usize, MAX_BEAMS);
        assert_eq!(s.valid_ranges().unwrap()[5], 5.0);
        s.count = 2000;
        assert!(s.valid_ranges().is_none());
    }
}
