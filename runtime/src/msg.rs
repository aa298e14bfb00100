//! The messages processes exchange: fixed-size, `#[repr(C)]`, `Copy`, `ZeroCopySend`.
//!
//! Every message starts with a [`Header`]. Fields hold plain `f64`/`u32`/`u64` arrays (no
//! nalgebra or glam type crosses a process), and every struct is laid out without implicit
//! padding, so the bytes of a message are fully defined (checksums and byte-identical
//! recordings depend on it). Enumerations travel as `u32` codes with checked accessors:
//! a value read from shared memory is input, never trusted to be a valid Rust enum.
//!
//! `#[type_name]` fixes the name iceoryx2 compares when a port opens a service, so separate
//! binaries agree on a type even when the Rust path differs. The `.v1` suffix changes when the
//! layout does.

use iceoryx2::prelude::ZeroCopySend;

/// The header every message starts with.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("moca.Header.v1")]
pub struct Header {
    /// Sequence number, starting at 1 for the first message a writer sends; 0 means "never written".
    pub seq: u64,
    /// Time of the data, in ns of CLOCK_MONOTONIC (or of the simulation clock).
    pub stamp_ns: u64,
    /// Identifier of the writer, see [`crate::topic::source_id`].
    pub source: u32,
    /// Keeps the header free of implicit padding; always 0.
    pub reserved: u32,
}

/// Implemented by every message type: access to its header, and a valid all-zero value.
///
/// # Safety
/// The implementing type must be `#[repr(C)]`, contain only integers, floats and arrays of
/// them (so that the all-zero bit pattern is a valid value), and have no implicit padding.
pub unsafe trait Message: Copy + ZeroCopySend + core::fmt::Debug + 'static {
    /// The message's header.
    fn header(&self) -> &Header;
    /// The message's header, to be filled by the writer.
    fn header_mut(&mut self) -> &mut Header;
    /// The all-zero message: sequence 0, "never written".
    fn zeroed() -> Self {
        // SAFETY: the trait's contract guarantees all-zero is a valid value.
        unsafe { core::mem::zeroed() }
    }
    /// The message's bytes (defined: the type has no padding).
    fn as_bytes(&self) -> &[u8] {
        // SAFETY: `Self` has no padding and only plain-data fields (trait contract).
        unsafe { core::slice::from_raw_parts(self as *const Self as *const u8, core::mem::size_of::<Self>()) }
    }
}

macro_rules! message {
    ($($t:ty),* $(,)?) => {$(
        // SAFETY: each listed type is repr(C), plain data, and padding-free (checked by the
        // `layout_has_no_padding` test).
        unsafe impl Message for $t {
            fn header(&self) -> &Header { &self.header }
            fn header_mut(&mut self) -> &mut Header { &mut self.header }
        }
        impl Default for $t {
            fn default() -> Self { <$t as Message>::zeroed() }
        }
    )*};
}

/// Number of arm joints.
pub const ARM_DOF: usize = 7;
/// Number of base virtual joints (x, y, yaw).
pub const BASE_DOF: usize = 3;
/// Number of BODY_25 keypoints.
pub const KEYPOINTS: usize = 25;
/// Maximum number of spline segments one trajectory message carries.
pub const MAX_TRAJECTORY_SEGMENTS: usize = 32;
/// Number of end-effector pose coordinates a trajectory interpolates (x, y, z, roll, pitch, yaw).
pub const POSE_DIM: usize = 6;
/// Control points of one quintic Bezier segment.
pub const BEZIER_POINTS: usize = 6;
/// Bytes of a loop name in [`LoopStatsMsg`].
pub const LOOP_NAME_LEN: usize = 32;

/// The arm's state, as the Panda FCI gives it every 1 ms (libfranka `RobotState`, subset).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.ArmState.v1")]
pub struct ArmState {
    /// Message header.
    pub header: Header,
    /// Measured joint positions (rad).
    pub q: [f64; ARM_DOF],
    /// Measured joint velocities (rad/s).
    pub dq: [f64; ARM_DOF],
    /// Measured link-side joint torques (Nm).
    pub tau_j: [f64; ARM_DOF],
    /// Derivative of the measured torques (Nm/s).
    pub dtau_j: [f64; ARM_DOF],
    /// End-effector pose in the arm base frame, column-major 4x4 (`O_T_EE`).
    pub o_t_ee: [f64; 16],
    /// Estimated external wrench on the end effector, in the base frame (`O_F_ext_hat_K`).
    pub o_f_ext_hat_k: [f64; 6],
    /// Estimated external wrench on the end effector, in the stiffness frame (`K_F_ext_hat_K`).
    pub k_f_ext_hat_k: [f64; 6],
    /// Filtered external torque estimate (`tau_ext_hat_filtered`, Nm).
    pub tau_ext_hat_filtered: [f64; ARM_DOF],
    /// Share of the last 100 commands that arrived in time (`control_command_success_rate`).
    pub control_command_success_rate: f64,
    /// The robot's time in ns (`time`).
    pub robot_time_ns: u64,
    /// `robot_mode`, see [`RobotMode`].
    pub robot_mode: u32,
    /// Keeps the layout padding-free; always 0.
    pub reserved: u32,
}

/// The FCI robot modes (libfranka `RobotMode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum RobotMode {
    /// Not connected or unknown.
    Other = 0,
    /// Brakes closed.
    Idle = 1,
    /// Moving under a motion generator or controller.
    Move = 2,
    /// Hand guiding.
    Guiding = 3,
    /// A reflex stopped the robot.
    Reflex = 4,
    /// User stop pressed.
    UserStopped = 5,
    /// Automatic error recovery running.
    AutomaticErrorRecovery = 6,
}

impl RobotMode {
    /// Decodes a mode code read from a message.
    pub fn from_code(code: u32) -> Option<Self> {
        Some(match code {
            0 => Self::Other,
            1 => Self::Idle,
            2 => Self::Move,
            3 => Self::Guiding,
            4 => Self::Reflex,
            5 => Self::UserStopped,
            6 => Self::AutomaticErrorRecovery,
            _ => return None,
        })
    }
}

/// A torque command for the arm (gravity is compensated by the robot, as in libfranka).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.ArmCommand.v1")]
pub struct ArmCommand {
    /// Message header; `stamp_ns` is the stamp of the state the command answers.
    pub header: Header,
    /// Commanded joint torques without gravity (Nm).
    pub tau: [f64; ARM_DOF],
    /// Non-zero when the controller flagged a fault and sends its safe command.
    pub fault: u32,
    /// Keeps the layout padding-free; always 0.
    pub reserved: u32,
}

/// The end-effector wrench the arm process estimates, world-aligned at the end effector.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.EeWrench.v1")]
pub struct EeWrench {
    /// Message header.
    pub header: Header,
    /// Force (N) then torque (Nm), in a frame at the end effector with the world's orientation.
    pub wrench: [f64; 6],
}

/// The base's odometry.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.BaseState.v1")]
pub struct BaseState {
    /// Message header.
    pub header: Header,
    /// Pose in the odometry frame: x (m), y (m), yaw (rad).
    pub pose: [f64; BASE_DOF],
    /// Velocity in the base frame: vx (m/s), vy (m/s), wz (rad/s).
    pub twist: [f64; BASE_DOF],
    /// Bit flags, see [`base_status`].
    pub status: u32,
    /// Keeps the layout padding-free; always 0.
    pub reserved: u32,
}

/// Bits of [`BaseState::status`] and [`BaseCommand::status`].
pub mod base_status {
    /// The command watchdog expired: the base holds zero velocity.
    pub const WATCHDOG: u32 = 1 << 0;
    /// An input of the base controller is stale: it commands zero velocity.
    pub const STALE_INPUT: u32 = 1 << 1;
    /// A velocity or acceleration limit clipped the command.
    pub const LIMITED: u32 = 1 << 2;
    /// The drive reported a fault.
    pub const DRIVE_FAULT: u32 = 1 << 3;
    /// The base is braking to rest (visual guidance ended) before following its torque.
    pub const BRAKING: u32 = 1 << 4;
    /// The collision monitor slowed the command.
    pub const SLOWED: u32 = 1 << 5;
}

/// A velocity command for the base.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.BaseCommand.v2")]
pub struct BaseCommand {
    /// Message header.
    pub header: Header,
    /// Desired velocity in the base frame: vx (m/s), vy (m/s), wz (rad/s).
    pub twist: [f64; BASE_DOF],
    /// Bit flags, see [`base_status`].
    pub status: u32,
    /// Cycles the collision monitor slowed since the base process started.
    pub slowed_cycles: u32,
}

/// The whole-body controller's torque on the base's virtual joints (input of eq. 7).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.BaseVirtualTorque.v1")]
pub struct BaseVirtualTorque {
    /// Message header.
    pub header: Header,
    /// Virtual torque on x (N), y (N), yaw (Nm).
    pub tau: [f64; BASE_DOF],
    /// Non-zero when the base admittance must use this torque (whole-body mode).
    pub active: u32,
    /// Keeps the layout padding-free; always 0.
    pub reserved: u32,
}

/// The follow-me mode and the controller parameters that go with it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.ModeMsg.v1")]
pub struct ModeMsg {
    /// Message header.
    pub header: Header,
    /// See [`Mode`].
    pub mode: u32,
    /// Phase of the experiment or primitive step, for the report.
    pub phase: u32,
    /// Whole-body base weight eta_B.
    pub eta_base: f64,
    /// Whole-body arm weight eta_A.
    pub eta_arm: f64,
    /// Cartesian stiffness diagonal: x, y, z (N/m), rx, ry, rz (Nm/rad).
    pub stiffness: [f64; 6],
    /// Null-space stiffness K0 (Nm/rad).
    pub nullspace_stiffness: f64,
    /// Admittance mass diagonal of the base: x, y (kg), yaw (kg m^2).
    pub admittance_mass: [f64; BASE_DOF],
    /// Admittance damping diagonal of the base.
    pub admittance_damping: [f64; BASE_DOF],
}

/// The follow-me modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Mode {
    /// Nothing commanded yet: hold.
    Idle = 0,
    /// Haptic guidance: arm impedance, base admittance on the hand's force.
    Haptic = 1,
    /// Visual guidance: whole-body impedance tracking the planned trajectory.
    Visual = 2,
    /// A manipulation primitive runs.
    Manipulation = 3,
    /// Safe stop: hold pose, zero base velocity.
    Stop = 4,
}

impl Mode {
    /// Decodes a mode code read from a message.
    pub fn from_code(code: u32) -> Option<Self> {
        Some(match code {
            0 => Self::Idle,
            1 => Self::Haptic,
            2 => Self::Visual,
            3 => Self::Manipulation,
            4 => Self::Stop,
            _ => return None,
        })
    }
}

/// A navigation goal: the end-effector goal and the base goal derived from it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.Goal.v1")]
pub struct Goal {
    /// Message header.
    pub header: Header,
    /// End-effector goal in the world: x, y, z (m), then the quaternion x, y, z, w.
    pub ee_pose: [f64; 7],
    /// Base goal in the world: x (m), y (m), yaw (rad).
    pub base_pose: [f64; BASE_DOF],
    /// Identifier of the goal, increasing; 0 cancels the current goal.
    pub goal_id: u32,
    /// Keeps the layout padding-free; always 0.
    pub reserved: u32,
}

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

/// A trajectory of the end effector in the world, as quintic Bezier segments.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.Trajectory.v1")]
pub struct Trajectory {
    /// Message header.
    pub header: Header,
    /// Start time of the first segment, ns on the header's clock.
    pub start_ns: u64,
    /// The goal this trajectory serves.
    pub goal_id: u32,
    /// Number of valid entries of `segments`.
    pub segment_count: u32,
    /// The segments, `segment_count` of them valid.
    pub segments: [BezierSegment; MAX_TRAJECTORY_SEGMENTS],
}

/// The tracked partner's 3D pose.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.HumanPose.v2")]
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

/// Beams one [`LaserScanMsg`] carries at the most (a 270 degree scanner at 0.25 degree).
pub const MAX_BEAMS: usize = 1081;
/// People one view of a [`StereoFrameMsg`] carries at the most.
pub const MAX_VIEW_PEOPLE: usize = 8;
/// Cells across (and up) an [`ObstacleWindowMsg`].
pub const OBSTACLE_WINDOW_CELLS: usize = 128;

/// A 2D laser scan (ROS `sensor_msgs/LaserScan`, the subset moca uses).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.LaserScan.v1")]
pub struct LaserScanMsg {
    /// Message header; `stamp_ns` is the scan's time.
    pub header: Header,
    /// Angle of the first beam (rad).
    pub angle_min: f64,
    /// Angle between beams (rad).
    pub angle_increment: f64,
    /// Maximum range (m).
    pub range_max: f64,
    /// Number of valid entries of `ranges`.
    pub count: u32,
    /// Keeps the layout padding-free; always 0.
    pub reserved: u32,
    /// Ranges (m); infinite when nothing is within `range_max`.
    pub ranges: [f64; MAX_BEAMS],
}

/// One stereo frame of 2D skeletons, BODY_25 (u, v, confidence) per keypoint and person.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.StereoFrame.v1")]
pub struct StereoFrameMsg {
    /// Message header; `stamp_ns` is the capture time.
    pub header: Header,
    /// Left view's people, `left_count` of them valid.
    pub left: [[[f64; 3]; KEYPOINTS]; MAX_VIEW_PEOPLE],
    /// Right view's people, `right_count` of them valid.
    pub right: [[[f64; 3]; KEYPOINTS]; MAX_VIEW_PEOPLE],
    /// Valid entries of `left`.
    pub left_count: u32,
    /// Valid entries of `right`.
    pub right_count: u32,
}

/// The hand's and the button's state.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.Devices.v1")]
pub struct DevicesMsg {
    /// Message header.
    pub header: Header,
    /// Non-zero while the button on the hand is pressed.
    pub button: u32,
    /// The gripper: 0 open, 1 closing, 2 closed empty, 3 holding, 4 opening.
    pub gripper: u32,
}

/// A command for the hand: each new message is one request.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.HandCommand.v1")]
pub struct HandCommand {
    /// Message header.
    pub header: Header,
    /// Non-zero: close the hand (grasp); zero: open it.
    pub close: u32,
    /// Keeps the layout padding-free; always 0.
    pub reserved: u32,
}

/// What the arm process computed in its cycle, for the follow-me, planner and recorder.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.ArmStatus.v1")]
pub struct ArmStatus {
    /// Message header; `stamp_ns` is the stamp of the state the cycle answered.
    pub header: Header,
    /// End effector in the world: x, y, z (m), roll, pitch, yaw (rad).
    pub ee_pose: [f64; 6],
    /// Estimated wrench at the end effector, world-aligned: force (N), torque (Nm).
    pub ee_wrench: [f64; 6],
    /// Commanded torques (Nm).
    pub tau: [f64; ARM_DOF],
    /// The target's position (m), in the frame `target_frame` says.
    pub target_position: [f64; 3],
    /// 0: the target is in the world, 1: in the base frame.
    pub target_frame: u32,
    /// 0: decoupled law (arm impedance, base admittance), 1: whole-body law.
    pub control_mode: u32,
    /// Cycles whose law failed (safe command sent), since start.
    pub law_failures: u32,
    /// Cycles the safety stage flagged a fault, since start.
    pub safety_faults: u32,
}

/// The follow-me process's decisions, for the arm, base, planner and vision processes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.FollowMe.v1")]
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
    /// Counts the brakes requested (visual guidance ended): the base brakes on each increment.
    pub brakes: u32,
    /// Counts the visual phases begun: the planner drops its trajectory on each increment.
    pub visual_phases: u32,
    /// Counts the goals turned to face the partner again.
    pub refaces: u32,
    /// Counts the goals sent.
    pub goals: u32,
    /// Keeps the layout padding-free; always 0.
    pub reserved: u32,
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

/// The simulation's ground truth, for the recorder and the run's report (never for a task).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.SimTruth.v1")]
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
    /// Non-zero once the scenario ended.
    pub finished: u32,
}

/// Distribution of one loop quantity, in ns.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize)]
#[type_name("moca.Distribution.v1")]
pub struct Distribution {
    /// Samples recorded.
    pub count: u64,
    /// Smallest sample.
    pub min: u64,
    /// Mean, rounded to ns.
    pub mean: u64,
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Largest sample.
    pub max: u64,
}

/// A periodic loop's statistics since it started, published once a second.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.LoopStatsMsg.v1")]
pub struct LoopStatsMsg {
    /// Message header.
    pub header: Header,
    /// Loop name, UTF-8, zero-padded.
    pub name: [u8; LOOP_NAME_LEN],
    /// The loop's period (ns).
    pub period_ns: u64,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles that ended after the next deadline.
    pub overruns: u64,
    /// Periods skipped by the overrun policy.
    pub missed_periods: u64,
    /// Wake-up latency: actual wake-up minus deadline.
    pub wakeup: Distribution,
    /// Compute time of the step.
    pub compute: Distribution,
    /// Time between successive wake-ups.
    pub period: Distribution,
    /// SCHED_FIFO priority the loop runs at, 0 when not real-time.
    pub priority: u32,
    /// CPU the loop is pinned to, or `u32::MAX`.
    pub cpu: u32,
}

impl LoopStatsMsg {
    /// The loop's name as text (up to the first zero byte).
    pub fn name_str(&self) -> &str {
        let end = self.name.iter().position(|&b| b == 0).unwrap_or(LOOP_NAME_LEN);
        core::str::from_utf8(&self.name[..end]).unwrap_or("?")
    }
}

/// Writes `name` into a fixed-size, zero-padded buffer, cut at a character boundary.
pub fn fixed_name(name: &str) -> [u8; LOOP_NAME_LEN] {
    let mut out = [0u8; LOOP_NAME_LEN];
    let mut end = name.len().min(LOOP_NAME_LEN);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&name.as_bytes()[..end]);
    out
}

/// The state the demo hard-real-time process publishes: every field derives from `seq`, and a
/// checksum covers them all, so a torn read is detected.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.DemoState.v1")]
pub struct DemoState {
    /// Message header.
    pub header: Header,
    /// Payload derived from the sequence number, see [`DemoState::fill`].
    pub values: [f64; 32],
    /// Sequence number of the last command the writer had received.
    pub last_command_seq: u64,
    /// FNV-1a over the sequence number and every byte between the header and this field
    /// (the writer stamps the rest of the header after the checksum is sealed).
    pub checksum: u64,
}

/// The command the demo soft-real-time process sends back.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.DemoCommand.v1")]
pub struct DemoCommand {
    /// Message header.
    pub header: Header,
    /// Sequence number of the state this command answers.
    pub state_seq: u64,
    /// A set-point for the demo loop.
    pub setpoint: f64,
}

impl DemoState {
    /// Fills the payload from the header's sequence number and seals it with the checksum.
    pub fn fill(&mut self) {
        let seq = self.header.seq;
        for (i, v) in self.values.iter_mut().enumerate() {
            *v = (seq as f64) * 0.5 + i as f64;
        }
        self.checksum = self.compute_checksum();
    }

    /// FNV-1a over the sequence number and the payload before the checksum.
    pub fn compute_checksum(&self) -> u64 {
        let bytes = self.as_bytes();
        let payload = &bytes[core::mem::size_of::<Header>()..bytes.len() - core::mem::size_of::<u64>()];
        let mut buf = [0u8; 8 + 32 * 8 + 8];
        buf[..8].copy_from_slice(&self.header.seq.to_le_bytes());
        buf[8..].copy_from_slice(payload);
        fnv1a(&buf)
    }

    /// True when the checksum matches and every value is the one `seq` implies.
    pub fn is_intact(&self) -> bool {
        let seq = self.header.seq as f64;
        self.checksum == self.compute_checksum()
            && self.values.iter().enumerate().all(|(i, &v)| v == seq * 0.5 + i as f64)
    }
}

/// FNV-1a 64-bit hash.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

message!(
    ArmState,
    ArmCommand,
    EeWrench,
    BaseState,
    BaseCommand,
    BaseVirtualTorque,
    ModeMsg,
    Goal,
    Trajectory,
    HumanPose,
    LaserScanMsg,
    StereoFrameMsg,
    DevicesMsg,
    HandCommand,
    ArmStatus,
    FollowMeMsg,
    PlannerStatus,
    ObstacleWindowMsg,
    SimTruth,
    LoopStatsMsg,
    DemoState,
    DemoCommand,
);

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::size_of;

    /// The sum of the field sizes equals the struct size: no implicit padding anywhere.
    #[test]
    fn layout_has_no_padding() {
        assert_eq!(size_of::<Header>(), 8 + 8 + 4 + 4);
        let h = size_of::<Header>();
        assert_eq!(size_of::<ArmState>(), h + 8 * (7 * 5 + 16 + 6 + 6 + 1) + 8 + 4 + 4);
        assert_eq!(size_of::<ArmCommand>(), h + 8 * 7 + 8);
        assert_eq!(size_of::<EeWrench>(), h + 8 * 6);
        assert_eq!(size_of::<BaseState>(), h + 8 * 6 + 8);
        assert_eq!(size_of::<BaseCommand>(), h + 8 * 3 + 8);
        assert_eq!(size_of::<BaseVirtualTorque>(), h + 8 * 3 + 8);
        assert_eq!(size_of::<ModeMsg>(), h + 8 + 8 * (2 + 6 + 1 + 3 + 3));
        assert_eq!(size_of::<Goal>(), h + 8 * 10 + 8);
        assert_eq!(size_of::<BezierSegment>(), 8 + 8 * 36);
        assert_eq!(
            size_of::<Trajectory>(),
            h + 8 + 8 + MAX_TRAJECTORY_SEGMENTS * size_of::<BezierSegment>()
        );
        assert_eq!(size_of::<HumanPose>(), h + 8 * 77 + 16);
        assert_eq!(size_of::<LaserScanMsg>(), h + 8 * 3 + 8 + 8 * MAX_BEAMS);
        assert_eq!(
            size_of::<StereoFrameMsg>(),
            h + 2 * 8 * MAX_VIEW_PEOPLE * KEYPOINTS * 3 + 8
        );
        assert_eq!(size_of::<DevicesMsg>(), h + 8);
        assert_eq!(size_of::<HandCommand>(), h + 8);
        assert_eq!(size_of::<ArmStatus>(), h + 8 * (6 + 6 + 7 + 3) + 16);
        assert_eq!(size_of::<FollowMeMsg>(), h + 8 + 8 * (6 + 2 + 1 + 7 + 7 + 2) + 24);
        assert_eq!(size_of::<PlannerStatus>(), h + 8 * 6 + 8);
        assert_eq!(
            size_of::<ObstacleWindowMsg>(),
            h + 8 * 3 + 8 + 4 * OBSTACLE_WINDOW_CELLS * OBSTACLE_WINDOW_CELLS
        );
        assert_eq!(size_of::<SimTruth>(), h + 8 + 8 * (3 + 3 + 14 + 3 + 3 + 1 + 2 + 1) + 16);
        assert_eq!(size_of::<Distribution>(), 7 * 8);
        assert_eq!(size_of::<LoopStatsMsg>(), h + 32 + 4 * 8 + 3 * 56 + 8);
        assert_eq!(size_of::<DemoState>(), h + 8 * 32 + 16);
        assert_eq!(size_of::<DemoCommand>(), h + 16);
    }

    #[test]
    fn zeroed_is_never_written() {
        assert_eq!(ArmState::default().header.seq, 0);
        assert_eq!(Trajectory::default().segment_count, 0);
    }

    #[test]
    fn demo_state_detects_a_torn_value() {
        let mut s = DemoState::default();
        s.header.seq = 42;
        s.fill();
        assert!(s.is_intact());
        let mut torn = s;
        torn.values[17] = 41.0 * 0.5 + 17.0; // one value from the previous message
        assert!(!torn.is_intact());
        let mut torn = s;
        torn.header.seq = 43;
        assert!(!torn.is_intact());
        let mut stamped = s;
        stamped.header.stamp_ns = 123;
        stamped.header.source = 9;
        assert!(stamped.is_intact(), "stamping the header after sealing keeps it intact");
        let mut torn = s;
        torn.last_command_seq = 5;
        assert!(!torn.is_intact());
    }

    #[test]
    fn fnv1a_known_vectors() {
        // Published FNV-1a 64 test vectors.
        assert_eq!(fnv1a(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(fnv1a(b"foobar"), 0x85944171f73967e8);
    }

    #[test]
    fn codes_round_trip_and_reject_unknown() {
        for m in [Mode::Idle, Mode::Haptic, Mode::Visual, Mode::Manipulation, Mode::Stop] {
            assert_eq!(Mode::from_code(m as u32), Some(m));
        }
        assert_eq!(Mode::from_code(99), None);
        assert_eq!(Tracking::from_code(2), Some(Tracking::Lost));
        assert_eq!(Tracking::from_code(3), Some(Tracking::Coasting));
        assert_eq!(Tracking::from_code(4), None);
        assert_eq!(RobotMode::from_code(6), Some(RobotMode::AutomaticErrorRecovery));
        assert_eq!(RobotMode::from_code(7), None);
    }

    #[test]
    fn fixed_name_cuts_at_char_boundary() {
        let n = fixed_name("arm");
        assert_eq!(&n[..4], b"arm\0");
        let long = "é".repeat(20); // 40 bytes
        let n = fixed_name(&long);
        let s = LoopStatsMsg {
            name: n,
            ..Default::default()
        };
        assert_eq!(s.name_str(), "é".repeat(16));
    }
}
