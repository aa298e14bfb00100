//! The Summit-XL Steel's real interface: its Robotnik driver over ROS 2 on a pure-Rust DDS
//! (dust_dds): the messages it speaks ([`ros2_msgs`]), the DDS entities with ROS 2's naming and
//! the driver's QoS ([`dds`]), the HAL's `ros2` base backend ([`ros2_base`]) and a simulated
//! driver behind the same topics ([`driver_sim`]).

pub mod dds;
pub mod driver_sim;
pub mod ros2_base;
pub mod ros2_msgs;
