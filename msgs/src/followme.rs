//! The follow-me interface: the partner's pose (the vision node), the machine's decisions and
//! its events (the follow-me node).

use crate::KEYPOINTS;
use moca_runtime::msg::{Header, ZeroCopySend};

/// The people a [`HumanPose`] lists at the most.
pub const MAX_TRACKED_PEOPLE: usize = 16;

/// The tracked partner's 3D pose.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.HumanPose.v3")]
pub struct HumanPose {
    /// Message header; `stamp_ns` is the stamp of the camera frames the pose came from.
    pub header: Header,
    /// BODY_25 keypoints in the world frame (m).
    pub keypoints: [[f64; 3]; KEYPOINTS],
    /// Floor velocity of the partner's track (m/s).
    pub velocity: [f64; 2],
    /// Bit i set when keypoint i is valid.
    pub valid: u32,
    /// Identity of the tracked partner; stays the same while the partner is tracked.
    pub person_id: u32,
    /// See [`Tracking`].
    pub tracking: u32,
    /// People triangulated in the last frame.
    pub people_seen: u32,
    /// Where the partner stands on the floor (world, m): their track at the stamp, also while
    /// coasting and, the last known, when lost; NaN with no partner.
    pub position: [f64; 2],
    /// The position's standard deviation along its worst axis (m).
    pub position_sigma: f64,
    /// When the camera last saw the partner (ns; 0: never).
    pub seen_ns: u64,
    /// Where every person the tracker follows stands on the floor (world, m), the partner
    /// among them, `people_count` of them: what the laser sees of them is not the map.
    pub people: [[f64; 2]; MAX_TRACKED_PEOPLE],
    /// See `people`.
    pub people_count: u32,
    /// Keeps the layout padding-free; always 0.
    pub reserved: u32,
}

impl HumanPose {
    /// The people listed; `None` when the count exceeds what the message holds (malformed).
    pub fn tracked_people(&self) -> Option<&[[f64; 2]]> {
        self.people.get(..self.people_count as usize)
    }
}

/// The partner-tracking states.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Tracking {
    /// No partner acquired yet (or released, to be chosen again).
    None = 0,
    /// The partner is tracked and the pose is current.
    Tracked = 1,
    /// The partner was tracked and is lost; the pose is the last known one.
    Lost = 2,
    /// Not seen in the last frame, predicted for a short while.
    Coasting = 3,
}

impl Tracking {
    /// Decodes a tracking code read from a message.
    pub fn from_code(code: u32) -> Option<Self> {
        Some(match code {
            0 => Self::None,
            1 => Self::Tracked,
            2 => Self::Lost,
            3 => Self::Coasting,
            _ => return None,
        })
    }
}

/// The follow-me node's decisions, for the arm, planner and vision nodes: its state, read as
/// the latest value. One-shot decisions are [`FollowMeEvent`]s.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.FollowMe.v3")]
pub struct FollowMeMsg {
    /// Message header.
    pub header: Header,
    /// 0 visual, 1 haptic, 2 grasp, 3 place, 4 stopped, 5 release, 6 return.
    pub mode: u32,
    /// Non-zero when `goal` holds the end-effector goal of visual guidance.
    pub has_goal: u32,
    /// The end-effector goal in the world: x, y, z, roll, pitch, yaw.
    pub goal: [f64; 6],
    /// Whole-body weights eta_B, eta_A.
    pub eta: [f64; 2],
    /// Share of the null-space stiffness K0 (0 in the primitive).
    pub nullspace_scale: f64,
    /// The held pose in the base frame: x, y, z, then the quaternion x, y, z, w.
    pub hold: [f64; 7],
    /// The held pose in the world (visual guidance before a trajectory), same layout.
    pub visual_hold: [f64; 7],
    /// Where a lost partner is searched for (x, y), when `release` is non-zero.
    pub release_near: [f64; 2],
    /// Non-zero: the vision releases its partner and re-acquires near `release_near`.
    pub release: u32,
    /// Keeps the layout padding-free; always 0.
    pub reserved: u32,
    /// The separation the robot senses from the partner: the nearer of its end effector and
    /// its footprint to them, on the floor (m; NaN with no partner placed).
    pub separation: f64,
    /// ISO/TS 15066's protective separation distance at the robot's speed now (m; NaN in the
    /// `fixed` separation mode or with no partner placed).
    pub protective_separation: f64,
    /// The fastest the base may move toward the partner (m/s; infinite: no limit) ...
    pub approach_limit: f64,
    /// ... toward this point on the floor (the partner, x, y; m).
    pub approach_toward: [f64; 2],
}

/// The kinds of [`FollowMeEvent`].
pub mod followme_event {
    /// Visual guidance ended: the base stops at its deceleration limit.
    pub const BRAKE: u32 = 1;
    /// Visual guidance began: the planner drops the last phase's trajectory.
    pub const VISUAL_BEGUN: u32 = 2;
    /// A new goal was sent (`goal` holds it).
    pub const NEW_GOAL: u32 = 3;
    /// The goal was turned to face the partner again (`goal` holds it).
    pub const REFACED: u32 = 4;
}

/// A one-shot decision of the follow-me node, queued: each one counts.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.FollowMeEvent.v1")]
pub struct FollowMeEvent {
    /// Message header.
    pub header: Header,
    /// See [`followme_event`].
    pub kind: u32,
    /// Keeps the layout padding-free; always 0.
    pub reserved: u32,
    /// The goal (x, y, z, roll, pitch, yaw) of a new or re-faced goal; zero otherwise.
    pub goal: [f64; 6],
}

moca_runtime::message!(HumanPose, FollowMeMsg, FollowMeEvent);
