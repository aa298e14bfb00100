//! The base: the Summit's odometry and velocity command, what the base node sent and why, and
//! the whole-body law's torque on the base's virtual joints.

use crate::BASE_DOF;
use moca_runtime::msg::{Header, ZeroCopySend};

/// The base's odometry (what a `Base` device reports; ROS `nav_msgs/Odometry`, planar).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.Odometry.v2")]
pub struct Odometry {
    /// Message header; `stamp_ns` is the reading's time (for a device over a network, when it
    /// arrived).
    pub header: Header,
    /// Pose in the odometry frame: x (m), y (m), yaw (rad).
    pub pose: [f64; BASE_DOF],
    /// Velocity in the base frame: vx (m/s), vy (m/s), wz (rad/s).
    pub twist: [f64; BASE_DOF],
    /// The device's own stamp of the reading, ns on its clock (a ROS driver's `header.stamp`,
    /// ROS time); 0 for a device with no clock of its own.
    pub device_stamp_ns: u64,
}

/// A velocity command to the base's drive (ROS `geometry_msgs/Twist`, planar).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.BaseTwist.v1")]
pub struct BaseTwist {
    /// Message header.
    pub header: Header,
    /// Velocity in the base frame: vx (m/s), vy (m/s), wz (rad/s).
    pub twist: [f64; BASE_DOF],
}

/// Bits of [`BaseCommand::status`].
pub mod base_status {
    /// An input of the base controller is stale: it commands zero velocity.
    pub const STALE_INPUT: u32 = 1 << 1;
    /// A velocity or acceleration limit clipped the command.
    pub const LIMITED: u32 = 1 << 2;
    /// The base is braking to rest (visual guidance ended) before following its torque.
    pub const BRAKING: u32 = 1 << 4;
    /// The collision monitor slowed the command.
    pub const SLOWED: u32 = 1 << 5;
    /// The drive refused the command or reported a fault.
    pub const DEVICE_FAULT: u32 = 1 << 6;
    /// The base's measured velocity, or the command before the last check, was past a speed
    /// limit, or the command sped up faster than the acceleration limits: a fault (the command
    /// sent is within the speed limits).
    pub const PAST_LIMITS: u32 = 1 << 7;
    /// The approach limit of the follow-me machine (ISO/TS 15066's speed and separation
    /// monitoring) slowed the base's speed toward the partner.
    pub const SEPARATION: u32 = 1 << 8;
}

/// What the base node sent its drive, and why.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.BaseCommand.v4")]
pub struct BaseCommand {
    /// Message header.
    pub header: Header,
    /// Desired velocity in the base frame: vx (m/s), vy (m/s), wz (rad/s).
    pub twist: [f64; BASE_DOF],
    /// Bit flags, see [`base_status`].
    pub status: u32,
    /// Cycles the collision monitor slowed since the base node started.
    pub slowed_cycles: u32,
    /// Cycles past the base's speed limits since the base node started (see
    /// [`base_status::PAST_LIMITS`]).
    pub limit_faults: u64,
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

/// The base's pose on the map, as the localization estimated it from a laser scan: the map's
/// pose of the odometry's frame (`correction`), so that a reader places the base at
/// `correction * odometry` with its own, newer odometry.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.LocalizedPose.v2")]
pub struct LocalizedPose {
    /// Message header.
    pub header: Header,
    /// The newest scan matched or passed over (ns; 0: none yet).
    pub scan_stamp_ns: u64,
    /// The base's pose on the map at the newest odometry (the correction placing it): x (m),
    /// y (m), yaw (rad).
    pub pose: [f64; BASE_DOF],
    /// Its covariance at the last update (row-major 3 x 3: x, y, yaw).
    pub covariance: [f64; 9],
    /// The position's standard deviation along its worst axis at the last update (m).
    pub position_sigma: f64,
    /// The map's pose of the odometry's frame: x (m), y (m), yaw (rad).
    pub correction: [f64; BASE_DOF],
    /// The share of particles drawn afresh at the last update (the filter recovering).
    pub recovering: f64,
    /// Updates (scans weighed) since start.
    pub updates: u32,
    /// Returns weighed at the last update.
    pub beams: u32,
}

moca_runtime::message!(
    Odometry,
    BaseTwist,
    BaseCommand,
    BaseVirtualTorque,
    LocalizedPose,
    Ros2Stats
);

/// What a simulated Robotnik driver counted and measured of the base's round trip over DDS
/// (published once a second, over the whole session so far). Latencies are in us: the median
/// and the 99th percentile as whole microseconds (infinite when past the measured range), the
/// largest exact; all zero before the first sample.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.Ros2Stats.v1")]
pub struct Ros2Stats {
    /// Message header.
    pub header: Header,
    /// Twists taken.
    pub twists: u64,
    /// Twists refused (not finite, or absurd).
    pub refused: u64,
    /// Twist samples that did not decode.
    pub malformed: u64,
    /// Peers on the driver's topics announcing another type.
    pub wrong_type_peers: u64,
    /// Times the driver's watchdog stopped the base.
    pub watchdog_stops: u64,
    /// Odometry messages sent from the first the base took (before it, DDS had not matched
    /// the base's reader).
    pub odometry: u64,
    /// Of those, seen to reach the base.
    pub odometry_seen: u64,
    /// Commands whose command-to-odometry latency was measured.
    pub round_trips: u64,
    /// A twist's delivery, base loop to driver: p50, p99, max (us).
    pub command_us: [f64; 3],
    /// An odometry message's delivery, driver to base: p50, p99, max (us).
    pub odometry_us: [f64; 3],
    /// Command to odometry, base loop to base: p50, p99, max (us).
    pub command_to_odometry_us: [f64; 3],
}
