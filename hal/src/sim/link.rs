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

/// The arm's state, every 1 ms (what the Panda's FCI sends); the arm's backend reads each new
/// one as it comes, and the arm node judges its age (`ARM_STATE` of the graph).
pub const ARM_STATE: LatestTopic<ArmState> = LatestTopic::stale_after_ms("world", "arm_state", 3);
/// Wakes the arm's backend when a new state is out: the arm's loop is paced by it.
pub const ARM_STATE_READY: EventTopic = EventTopic::new("world", "arm_state_ready");
/// The torque command answering the last state. Older than this, the arm is stopped, as the
/// Panda's communication reflex does.
pub const ARM_TORQUE: LatestTopic<ArmCommand> = LatestTopic::stale_after_ms("world", "arm_torque", 5);
/// What the hand is asked to do, stamped with the hand's state it was asked on: close (grasp)
/// or open; the hand moves on its own. A request is sent once: one older than 1 s when the
/// world first sees it is not applied (the arm's process stalled that long).
pub const HAND_COMMAND: LatestTopic<HandCommand> = LatestTopic::stale_after_ms("world", "hand_command", 1000);
/// The hand's state and the button on it, every 1 ms. Older than 100 ms (a gripper's own
/// update period, several times over) the hand and its button are not answering.
pub const HAND: LatestTopic<SimHand> = LatestTopic::stale_after_ms("world", "hand", 100);
/// The base's odometry, at the driver's rate (10 Hz at least); passed on with its stamp, judged
/// by the base node (`ODOMETRY` of the graph).
pub const ODOMETRY: LatestTopic<Odometry> = LatestTopic::stale_after_ms("world", "odometry", 100);
/// The base's velocity command, stamped with the odometry it answers. A command older than
/// 50 ms is not applied; the base's own watchdog stops it when fresh ones stop coming.
pub const BASE_TWIST: LatestTopic<BaseTwist> = LatestTopic::stale_after_ms("world", "base_twist", 50);
/// The laser's scans, at its rate; passed on with their stamps, judged by the planner (`SCAN`
/// of the graph).
pub const SCAN: LatestTopic<LaserScan> = LatestTopic::stale_after_ms("world", "scan", 300);
/// The stereo camera's 2D skeletons, at its rate; queued: each frame counts.
pub const STEREO: QueueTopic<StereoFrame> = QueueTopic::new("world", "stereo");
/// The ground truth, every 1 ms, for the recorder (never for a node). Older than 5 ms the world
/// has stopped.
pub const TRUTH: LatestTopic<SimTruth> = LatestTopic::stale_after_ms("world", "truth", 5);
/// The start of each collision of the footprint, for the recorder.
pub const HITS: QueueTopic<Hit> = QueueTopic::new("world", "hits");
