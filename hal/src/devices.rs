//! The device traits, and what they exchange: the catalogue's messages (`moca_msgs`) where a
//! device's data is also what its node publishes (the arm's state, the odometry, a scan, a
//! stereo frame), plain arrays otherwise. No linear-algebra type crosses the HAL.

use moca_msgs::{ArmState, LaserScan, Odometry, StereoFrame, ARM_DOF};

/// A device error, naming the device and what happened.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HalError {
    /// The device gave no data within its deadline.
    #[error("{device}: no answer for {waited_ms} ms")]
    Timeout {
        /// Device.
        device: &'static str,
        /// How long.
        waited_ms: u64,
    },
    /// The device's newest data is older than its limit: it is not answering. Like
    /// [`HalError::NoData`], it carries nothing allocated, so a 1 kHz loop can meet it every
    /// cycle.
    #[error("{device}: its data is {age_ms} ms old: not answering")]
    Stale {
        /// Device.
        device: &'static str,
        /// How old its newest data is (ms).
        age_ms: u64,
    },
    /// The device has sent no data yet.
    #[error("{device}: no data yet")]
    NoData {
        /// Device.
        device: &'static str,
    },
    /// The device refused a command or reported a fault.
    #[error("{device}: {reason}")]
    Fault {
        /// Device.
        device: &'static str,
        /// What it said.
        reason: String,
    },
    /// The device's data ran out (a replay at its end).
    #[error("{device}: {reason}")]
    Ended {
        /// Device.
        device: &'static str,
        /// What ended.
        reason: String,
    },
}

/// The torque-controlled arm (the Panda through its FCI).
pub trait Arm {
    /// The next state: blocks until the robot sends it, up to the device's own timeout
    /// ([`HalError::Timeout`]). A real arm sends one every 1 ms; the loop is paced by it.
    fn read_state(&mut self) -> Result<ArmState, HalError>;
    /// The torque command (Nm, gravity excluded: the robot adds it) answering the last state.
    fn write_torque(&mut self, tau: &[f64; ARM_DOF]) -> Result<(), HalError>;
}

/// The velocity-controlled omnidirectional base (the Summit-XL's driver).
pub trait Base {
    /// Commands a body twist (vx, vy in m/s, yaw rate in rad/s); the drive applies its own
    /// limits and stops when commands stop coming (its watchdog).
    fn write_twist(&mut self, twist: &[f64; 3]) -> Result<(), HalError>;
    /// The latest odometry (its header's sequence number says whether it is new), or `None`
    /// before the first.
    fn read_odometry(&mut self) -> Result<Option<Odometry>, HalError>;
}

/// What the gripper is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GripState {
    /// Open and still.
    #[default]
    Open,
    /// Closing.
    Closing,
    /// Closed on nothing.
    ClosedEmpty,
    /// Closed on an object.
    Holding,
    /// Opening.
    Opening,
}

impl GripState {
    /// The state as it travels in a message: 0 open, 1 closing, 2 closed empty, 3 holding,
    /// 4 opening.
    pub fn code(self) -> u32 {
        match self {
            GripState::Open => 0,
            GripState::Closing => 1,
            GripState::ClosedEmpty => 2,
            GripState::Holding => 3,
            GripState::Opening => 4,
        }
    }

    /// The state of a code read from a message; `None` for a code no state has.
    pub fn from_code(code: u32) -> Option<Self> {
        Some(match code {
            0 => GripState::Open,
            1 => GripState::Closing,
            2 => GripState::ClosedEmpty,
            3 => GripState::Holding,
            4 => GripState::Opening,
            _ => return None,
        })
    }

    /// Finished closing, on an object or on nothing.
    pub fn closed(self) -> bool {
        matches!(self, GripState::Holding | GripState::ClosedEmpty)
    }
}

/// The hand (the paper's SoftHand; the sim's is a generic gripper). Commands return at once:
/// the hand moves on its own and [`Gripper::state`] says how far it got.
pub trait Gripper {
    /// Starts closing.
    fn close(&mut self) -> Result<(), HalError>;
    /// Starts opening.
    fn open(&mut self) -> Result<(), HalError>;
    /// Its state now.
    fn state(&mut self) -> Result<GripState, HalError>;
}

/// A calibrated stereo pair: 3x4 projection matrices (row-major) of both views mapping points
/// in the robot's base frame to pixels.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StereoCalibration {
    /// Left projection matrix.
    pub p_left: [[f64; 4]; 3],
    /// Right projection matrix.
    pub p_right: [[f64; 4]; 3],
    /// Image width and height (px).
    pub size: [u32; 2],
}

/// The stereo camera with its skeleton detector.
pub trait StereoCamera {
    /// Its calibration.
    fn calibration(&self) -> StereoCalibration;
    /// The next frame into `out`; `false` when none is ready yet.
    fn read_frame(&mut self, out: &mut StereoFrame) -> Result<bool, HalError>;
}

/// A 2D laser scanner.
pub trait Laser {
    /// The newest scan into `out` if there is one not read before; `false` otherwise.
    fn read_scan(&mut self, out: &mut LaserScan) -> Result<bool, HalError>;
}

/// The button on the end effector.
pub trait Button {
    /// Whether it is pressed now.
    fn pressed(&mut self) -> Result<bool, HalError>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grip_codes_round_trip_and_reject_unknown() {
        for c in 0..5 {
            assert_eq!(GripState::from_code(c).map(GripState::code), Some(c));
        }
        assert_eq!(GripState::from_code(5), None);
        assert!(GripState::Holding.closed() && GripState::ClosedEmpty.closed() && !GripState::Closing.closed());
    }
}
