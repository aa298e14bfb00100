//! The base: the Summit's odometry and velocity command, what the base node sent and why, and
//! the whole-body law's torque on the base's virtual joints.

use crate::BASE_DOF;
use moca_runtime::msg::{Header, ZeroCopySend};

/// The base's odometry (what a `Base` device reports; ROS `nav_msgs/Odometry`, planar).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.Odometry.v1")]
pub struct Odometry {
    /// Message header; `stamp_ns` is the reading's time.
    pub header: Header,
    /// Pose in the odometry frame: x (m), y (m), yaw (rad).
    pub pose: [f64; BASE_DOF],
    /// Velocity in the base frame: vx (m/s), vy (m/s), wz (rad/s).
    pub twist: [f64; BASE_DOF],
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
}

/// What the base node sent its drive, and why.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.BaseCommand.v3")]
pub struct BaseCommand {
    /// Message header.
    pub header: Header,
    /// Desired velocity in the base frame: vx (m/s), vy (m/s), wz (rad/s).
    pub twist: [f64; BASE_DOF],
    /// Bit flags, see [`base_status`].
    pub status: u32,
    /// Cycles the collision monitor slowed since the base node started.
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

moca_runtime::message!(Odometry, BaseTwist, BaseCommand, BaseVirtualTorque);
