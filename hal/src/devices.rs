//! The device traits and the data they exchange (plain arrays: no linear-algebra type
//! crosses the HAL).

/// Arm joints.
pub const ARM_DOF: usize = 7;
/// OpenPose BODY_25 keypoints.
pub const KEYPOINTS: usize = 25;

/// A device error, naming the device and what happened.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HalError {
    /// The device stopped answering within its deadline.
    #[error("{device}: no answer for {waited_ms} ms")]
    Timeout {
        /// Device.
        device: &'static str,
        /// How long.
        waited_ms: u64,
    },
    /// The device refused a command or reported a fault.
    #[error("{device}: {reason}")]
    Fault {
        /// Device.
        device: &'static str,
        /// What it said.
        reason: String,
    },
}

/// What the Panda reports every 1 ms (the FCI's `RobotState` fields moca uses).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmState {
    /// Joint positions (rad).
    pub q: [f64; ARM_DOF],
    /// Joint velocities (rad/s).
    pub dq: [f64; ARM_DOF],
    /// Measured link-side torques (Nm).
    pub tau_j: [f64; ARM_DOF],
    /// Their derivative (Nm/s).
    pub dtau_j: [f64; ARM_DOF],
    /// End-effector pose in the arm's base frame, column-major 4x4 (`O_T_EE`).
    pub o_t_ee: [f64; 16],
    /// Estimated external wrench on the end effector, arm base frame (`O_F_ext_hat_K`).
    pub o_f_ext_hat_k: [f64; 6],
    /// Filtered external torque estimate (`tau_ext_hat_filtered`).
    pub tau_ext_hat_filtered: [f64; ARM_DOF],
    /// Share of recent commands that arrived in time.
    pub control_command_success_rate: f64,
    /// The robot's clock (ns).
    pub time_ns: u64,
}

/// The torque-controlled arm.
pub trait Arm {
    /// The next state: blocks until the robot sends it (real), or is the state after the
    /// last step (sim).
    fn read_state(&mut self) -> Result<ArmState, HalError>;
    /// The torque command (Nm, gravity excluded: the robot adds it) answering the last state.
    fn write_torque(&mut self, tau: &[f64; ARM_DOF]) -> Result<(), HalError>;
}

/// The base's odometry.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Odometry {
    /// Pose (x, y, yaw) in the odometry frame.
    pub pose: [f64; 3],
    /// Twist in the base frame (vx, vy, yaw rate).
    pub twist: [f64; 3],
    /// Time of the reading (ns, the device's or the sim's clock).
    pub stamp_ns: u64,
}

/// The velocity-controlled omnidirectional base.
pub trait Base {
    /// Commands a body twist (vx, vy in m/s, yaw rate in rad/s); the drive applies its own
    /// limits and stops when commands stop coming (its watchdog).
    fn write_twist(&mut self, twist: &[f64; 3]) -> Result<(), HalError>;
    /// The latest odometry.
    fn read_odometry(&mut self) -> Result<Odometry, HalError>;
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

/// The hand (the paper's SoftHand; the sim's is a generic gripper).
pub trait Gripper {
    /// Starts closing.
    fn close(&mut self) -> Result<(), HalError>;
    /// Starts opening.
    fn open(&mut self) -> Result<(), HalError>;
    /// Its state now.
    fn state(&mut self) -> Result<GripState, HalError>;
}

/// People a view reports at most.
pub const MAX_PEOPLE: usize = 8;

/// One detected skeleton: per keypoint `(u, v, confidence)`, `(0, 0, 0)` when not detected,
/// in OpenPose's BODY_25 order.
pub type Skeleton2d = [[f64; 3]; KEYPOINTS];

/// One view's detections, fixed-size: the first `count` entries of `people` are valid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewDetections {
    /// Skeletons.
    pub people: [Skeleton2d; MAX_PEOPLE],
    /// How many are valid.
    pub count: usize,
}

impl Default for ViewDetections {
    fn default() -> Self {
        Self {
            people: [[[0.0; 3]; KEYPOINTS]; MAX_PEOPLE],
            count: 0,
        }
    }
}

impl ViewDetections {
    /// The valid skeletons.
    pub fn people(&self) -> &[Skeleton2d] {
        &self.people[..self.count]
    }

    /// Adds one; `false` (and nothing added) when full.
    pub fn push(&mut self, s: Skeleton2d) -> bool {
        if self.count == MAX_PEOPLE {
            return false;
        }
        self.people[self.count] = s;
        self.count += 1;
        true
    }
}

/// A stereo frame of detections.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StereoFrame {
    /// Left camera.
    pub left: ViewDetections,
    /// Right camera.
    pub right: ViewDetections,
    /// Capture time (ns).
    pub stamp_ns: u64,
}

/// A calibrated stereo pair: 3x4 projection matrices (row-major) of both views, in the
/// frame the camera is calibrated to (for moca, the robot's base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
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
    /// The next frame, `None` when none is ready yet.
    fn read_frame(&mut self) -> Result<Option<StereoFrame>, HalError>;
}

/// One 2D laser scan: ranges at evenly spaced angles in the laser's frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LaserScan {
    /// Angle of the first beam (rad).
    pub angle_min: f64,
    /// Angle between beams (rad).
    pub angle_increment: f64,
    /// Ranges (m); `f64::INFINITY` when nothing is within `range_max`.
    pub ranges: Vec<f64>,
    /// Maximum range (m).
    pub range_max: f64,
    /// Time (ns).
    pub stamp_ns: u64,
}

/// A 2D laser scanner.
pub trait Laser {
    /// The latest scan, into `out` (its ranges keep their capacity: a reading allocates
    /// nothing once `out` holds a scan's worth).
    fn read_scan(&mut self, out: &mut LaserScan) -> Result<(), HalError>;
}

/// The button on the end effector.
pub trait Button {
    /// Whether it is pressed now.
    fn pressed(&mut self) -> Result<bool, HalError>;
}
