//! The topics between the world node, which simulates the robot's physics, its sensors and the
//! people, and the sim backends of the robot's devices, each in the node that owns its device:
//! what a real robot's drivers would carry, here carried by the runtime's bus.
//!
//! The world publishes every 1 ms what the plants show (the arm's state, with a wake-up for
//! the arm's device-paced loop; the hand and its button) and each sensor's data at its own
//! rate (odometry, scans, stereo frames); it applies the newest command of each actuator at
//! its next step. Its truth and the footprint's collisions are for the recorder only.

use moca_msgs::{
    ArmCommand, ArmState, BaseTwist, HandCommand, Hit, LaserScan, Odometry, SimHand, SimTruth, StereoFrame,
};
use moca_runtime::port::{EventTopic, LatestTopic, QueueTopic};

/// The arm's state, every 1 ms (what the Panda's FCI sends).
pub const ARM_STATE: LatestTopic<ArmState> = LatestTopic::new("world", "arm_state");
/// Wakes the arm's backend when a new state is out: the arm's loop is paced by it.
pub const ARM_STATE_READY: EventTopic = EventTopic::new("world", "arm_state_ready");
/// The torque command answering the last state. Older than this, the arm is stopped, as the
/// Panda's communication reflex does.
pub const ARM_TORQUE: LatestTopic<ArmCommand> = LatestTopic::stale_after_ms("world", "arm_torque", 5);
/// What the hand is asked to do: close (grasp) or open; the hand moves on its own.
pub const HAND_COMMAND: LatestTopic<HandCommand> = LatestTopic::new("world", "hand_command");
/// The hand's state and the button on it, every 1 ms.
pub const HAND: LatestTopic<SimHand> = LatestTopic::new("world", "hand");
/// The base's odometry, at the driver's rate.
pub const ODOMETRY: LatestTopic<Odometry> = LatestTopic::new("world", "odometry");
/// The base's velocity command; the base's own watchdog stops it when they stop coming.
pub const BASE_TWIST: LatestTopic<BaseTwist> = LatestTopic::new("world", "base_twist");
/// The laser's scans, at its rate.
pub const SCAN: LatestTopic<LaserScan> = LatestTopic::new("world", "scan");
/// The stereo camera's 2D skeletons, at its rate; queued: each frame counts.
pub const STEREO: QueueTopic<StereoFrame> = QueueTopic::new("world", "stereo");
/// The ground truth, every 1 ms, for the recorder (never for a node).
pub const TRUTH: LatestTopic<SimTruth> = LatestTopic::new("world", "truth");
/// The start of each collision of the footprint, for the recorder.
pub const HITS: QueueTopic<Hit> = QueueTopic::new("world", "hits");
