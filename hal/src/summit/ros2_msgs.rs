//! The ROS 2 messages the Summit's driver speaks, as their DDS types: the IDL of
//! `geometry_msgs/Twist` and `nav_msgs/Odometry` (with what they contain), field for field,
//! under ROS 2's DDS type names (`<package>::msg::dds_::<Type>_`), the nested ones too: a peer
//! that checks XTypes type information (Cyclone DDS does) compares them.

use dust_dds::infrastructure::type_support::DdsType;

/// ROS 2's DDS name of `geometry_msgs/msg/Twist`.
pub const TWIST_TYPE: &str = "geometry_msgs::msg::dds_::Twist_";
/// ROS 2's DDS name of `nav_msgs/msg/Odometry`.
pub const ODOMETRY_TYPE: &str = "nav_msgs::msg::dds_::Odometry_";

/// `geometry_msgs/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, DdsType)]
#[dust_dds(name = "geometry_msgs::msg::dds_::Vector3_")]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/Twist`: the body velocity (m/s, rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Default, DdsType)]
#[dust_dds(name = "geometry_msgs::msg::dds_::Twist_")]
pub struct Twist {
    /// Linear velocity.
    pub linear: Vector3,
    /// Angular velocity.
    pub angular: Vector3,
}

/// `builtin_interfaces/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Default, DdsType)]
#[dust_dds(name = "builtin_interfaces::msg::dds_::Time_")]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Default, DdsType)]
#[dust_dds(name = "std_msgs::msg::dds_::Header_")]
pub struct Header {
    /// When.
    pub stamp: Time,
    /// The frame.
    pub frame_id: String,
}

/// `geometry_msgs/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Default, DdsType)]
#[dust_dds(name = "geometry_msgs::msg::dds_::Point_")]
pub struct Point {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Default, DdsType)]
#[dust_dds(name = "geometry_msgs::msg::dds_::Quaternion_")]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, DdsType)]
#[dust_dds(name = "geometry_msgs::msg::dds_::Pose_")]
pub struct Pose {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/PoseWithCovariance`.
#[derive(Debug, Clone, PartialEq, DdsType)]
#[dust_dds(name = "geometry_msgs::msg::dds_::PoseWithCovariance_")]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Row-major 6x6 covariance of (x, y, z, roll, pitch, yaw).
    pub covariance: [f64; 36],
}

/// `geometry_msgs/TwistWithCovariance`.
#[derive(Debug, Clone, PartialEq, DdsType)]
#[dust_dds(name = "geometry_msgs::msg::dds_::TwistWithCovariance_")]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Row-major 6x6 covariance.
    pub covariance: [f64; 36],
}

/// `nav_msgs/Odometry`: the pose in `header.frame_id`, the twist in `child_frame_id`.
#[derive(Debug, Clone, PartialEq, Default, DdsType)]
#[dust_dds(name = "nav_msgs::msg::dds_::Odometry_")]
pub struct Odometry {
    /// Stamp and odometry frame.
    pub header: Header,
    /// The body frame.
    pub child_frame_id: String,
    /// The pose.
    pub pose: PoseWithCovariance,
    /// The twist.
    pub twist: TwistWithCovariance,
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        Self {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

/// The yaw of a unit quaternion about z (rad).
pub fn yaw_of(q: &Quaternion) -> f64 {
    (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z))
}

/// The quaternion of a yaw about z.
pub fn quaternion_of_yaw(yaw: f64) -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: (yaw / 2.0).sin(),
        w: (yaw / 2.0).cos(),
    }
}

/// A ROS time in ns (a time before the epoch reads as 0).
pub fn stamp_ns(t: &Time) -> u64 {
    (t.sec.max(0) as u64) * 1_000_000_000 + t.nanosec.min(999_999_999) as u64
}

/// ns since the epoch as a ROS time.
pub fn time_of_ns(ns: u64) -> Time {
    Time {
        sec: (ns / 1_000_000_000) as i32,
        nanosec: (ns % 1_000_000_000) as u32,
    }
}
