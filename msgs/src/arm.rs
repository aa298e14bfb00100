//! The arm: the Panda's state and torque command (the FCI's contract), the hand's command, and
//! what the arm node computed.

use crate::ARM_DOF;
use moca_runtime::msg::{Header, ZeroCopySend};

/// The arm's state, as the Panda FCI gives it every 1 ms (libfranka `RobotState`, the fields
/// moca uses). What an `Arm` device returns and the arm node publishes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.ArmState.v2")]
pub struct ArmState {
    /// Message header; `stamp_ns` is when the state was measured (the executor's clock).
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
    /// Estimated external wrench on the end effector, in the arm base frame (`O_F_ext_hat_K`).
    pub o_f_ext_hat_k: [f64; 6],
    /// Filtered external torque estimate (`tau_ext_hat_filtered`, Nm).
    pub tau_ext_hat_filtered: [f64; ARM_DOF],
    /// Share of the last 100 commands that arrived in time (`control_command_success_rate`).
    pub control_command_success_rate: f64,
    /// The robot's own clock (ns; libfranka's `time`).
    pub robot_time_ns: u64,
}

/// A torque command for the arm (gravity is compensated by the robot, as in libfranka).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.ArmCommand.v2")]
pub struct ArmCommand {
    /// Message header; `stamp_ns` is the stamp of the state the command answers.
    pub header: Header,
    /// Commanded joint torques without gravity (Nm).
    pub tau: [f64; ARM_DOF],
}

/// A command for the hand: close (grasp) or open.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.HandCommand.v2")]
pub struct HandCommand {
    /// Message header.
    pub header: Header,
    /// Non-zero: close the hand; zero: open it.
    pub close: u32,
    /// Keeps the layout padding-free; always 0.
    pub reserved: u32,
}

/// What the arm node computed in its cycle, for the follow-me and planner nodes and the
/// recorder.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.ArmStatus.v2")]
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
    /// The hand's state, as its device reports it (see `moca_hal::GripState::code`).
    pub gripper: u32,
    /// Keeps the layout padding-free; always 0.
    pub reserved: u32,
}

moca_runtime::message!(ArmState, ArmCommand, HandCommand, ArmStatus, FciStats);

/// What the robot's side of the FCI counted over a session's motions (a virtual Panda
/// publishes it once a second): the round trip as the robot sees it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.FciStats.v1")]
pub struct FciStats {
    /// Message header.
    pub header: Header,
    /// States sent while a torque motion ran.
    pub motion_states: u64,
    /// Of those, answered in time by a command for that state.
    pub answered: u64,
    /// Commands that came too late or for another state.
    pub late: u64,
    /// Datagrams that were not a command.
    pub malformed: u64,
    /// Reflexes raised.
    pub reflexes: u64,
    /// The lowest `control_command_success_rate` reported while a motion ran (after its first
    /// 100 states).
    pub lowest_success_rate: f64,
    /// Its mean over the same states.
    pub mean_success_rate: f64,
}
