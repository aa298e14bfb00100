//! Planning: trajectories (the planner's, the manipulation primitive's), the planner's base
//! reference, the costmap's obstacle distances around the base.

use crate::BASE_DOF;
use moca_runtime::msg::{Header, ZeroCopySend};

/// Maximum number of spline segments one trajectory carries.
pub const MAX_TRAJECTORY_SEGMENTS: usize = 32;
/// End-effector pose coordinates a trajectory interpolates (x, y, z, roll, pitch, yaw).
pub const POSE_DIM: usize = 6;
/// Control points of one quintic Bezier segment.
pub const BEZIER_POINTS: usize = 6;
/// Cells across (and up) an [`ObstacleWindowMsg`].
pub const OBSTACLE_WINDOW_CELLS: usize = 128;

/// One quintic Bezier segment of a trajectory.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.BezierSegment.v1")]
pub struct BezierSegment {
    /// Duration of the segment (s).
    pub duration: f64,
    /// Control points, one row per point, columns x, y, z, roll, pitch, yaw.
    pub points: [[f64; POSE_DIM]; BEZIER_POINTS],
}

/// A trajectory of the end effector as quintic Bezier segments; no segments: none (the last
/// one is dropped).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.Trajectory.v2")]
pub struct Trajectory {
    /// Message header.
    pub header: Header,
    /// Start time of the first segment, ns on the header's clock.
    pub start_ns: u64,
    /// Number of valid entries of `segments`.
    pub segment_count: u32,
    /// Keeps the layout padding-free; always 0.
    pub reserved: u32,
    /// The segments, `segment_count` of them valid.
    pub segments: [BezierSegment; MAX_TRAJECTORY_SEGMENTS],
}

/// The planner's base reference and counters.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.PlannerStatus.v1")]
pub struct PlannerStatus {
    /// Message header; `stamp_ns` is the time the reference is for.
    pub header: Header,
    /// Where the base should be: x, y, yaw in the world.
    pub base_pose: [f64; BASE_DOF],
    /// Its rate: vx, vy (world), yaw rate.
    pub base_velocity: [f64; BASE_DOF],
    /// Non-zero when the reference is valid (a trajectory runs in visual guidance).
    pub reference_valid: u32,
    /// Replans that failed, since start.
    pub plan_failures: u32,
}

/// A window of the costmap's obstacle distances around the base, for its collision monitor.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.ObstacleWindow.v1")]
pub struct ObstacleWindowMsg {
    /// Message header.
    pub header: Header,
    /// World position of the window's lower-left corner (m).
    pub origin: [f64; 2],
    /// Cell size (m).
    pub resolution: f64,
    /// Cells across; at most [`OBSTACLE_WINDOW_CELLS`].
    pub width: u32,
    /// Cells up; at most [`OBSTACLE_WINDOW_CELLS`].
    pub height: u32,
    /// Row-major, `width` per row: distance from each cell's centre to the nearest obstacle
    /// (m; 0 on an obstacle, infinite beyond the inflation radius).
    pub distance: [f32; OBSTACLE_WINDOW_CELLS * OBSTACLE_WINDOW_CELLS],
}

moca_runtime::message!(Trajectory, PlannerStatus, ObstacleWindowMsg);
