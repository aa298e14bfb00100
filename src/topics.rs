//! The topics the processes of `moca sim` exchange (`<instance>/moca/<domain>/<name>`), with
//! the staleness each reader allows. One table, so a writer and its readers agree.

/// A topic's domain and name.
pub type TopicId = (&'static str, &'static str);

/// The sim's arm state, every 1 ms (`ArmState`; what the Panda FCI sends).
pub const ARM_STATE: TopicId = ("sim", "arm_state");
/// The base's odometry, every 10 ms (`BaseState`; what the Summit publishes).
pub const ODOMETRY: TopicId = ("sim", "odometry");
/// The laser's scan, every 100 ms (`LaserScanMsg`).
pub const SCAN: TopicId = ("sim", "scan");
/// The stereo camera's 2D skeletons, 25 Hz, queued: each frame counts (`StereoFrameMsg`).
pub const STEREO: TopicId = ("sim", "stereo");
/// The hand's and the button's state, every 1 ms (`DevicesMsg`).
pub const DEVICES: TopicId = ("sim", "devices");
/// The world's truth, every 1 ms, for the recorder only (`SimTruth`).
pub const TRUTH: TopicId = ("sim", "truth");
/// The arm's torque command (`ArmCommand`).
pub const ARM_COMMAND: TopicId = ("arm", "command");
/// The whole-body law's torque on the base's virtual joints (`BaseVirtualTorque`).
pub const BASE_TORQUE: TopicId = ("arm", "base_torque");
/// What the arm cycle computed: pose, wrench, target, counters (`ArmStatus`).
pub const ARM_STATUS: TopicId = ("arm", "status");
/// The base's velocity command (`BaseCommand`).
pub const BASE_COMMAND: TopicId = ("base", "command");
/// The follow-me machine's output, 100 Hz (`FollowMeMsg`).
pub const FOLLOWME: TopicId = ("followme", "output");
/// The manipulation primitive's trajectory in the base frame (`Trajectory`).
pub const PRIMITIVE: TopicId = ("followme", "primitive");
/// Requests to the hand (`HandCommand`).
pub const HAND: TopicId = ("followme", "hand");
/// The planner's trajectory in the world, 10 Hz (`Trajectory`; no segments: none).
pub const TRAJECTORY: TopicId = ("planner", "trajectory");
/// The planner's base reference and counters, 100 Hz (`PlannerStatus`).
pub const PLANNER: TopicId = ("planner", "status");
/// The costmap's obstacle distances around the base, 10 Hz (`ObstacleWindowMsg`).
pub const OBSTACLES: TopicId = ("planner", "obstacles");
/// The tracked partner, 10 Hz (`HumanPose`).
pub const HUMAN: TopicId = ("vision", "human");

/// ms to ns.
pub const fn ms(v: u64) -> u64 {
    v * 1_000_000
}

/// The arm state older than this is stale: the arm sends nothing (as the FCI would stop).
pub const ARM_STATE_STALE_NS: u64 = ms(3);
/// Odometry older than this is stale (ten periods).
pub const ODOMETRY_STALE_NS: u64 = ms(100);
/// The arm's torque on the base older than this is stale: the base stops.
pub const BASE_TORQUE_STALE_NS: u64 = ms(5);
/// A command older than this is stale: the sim's drives stop (zero torque, zero twist).
pub const COMMAND_STALE_NS: u64 = ms(5);
/// The follow-me output older than this is stale: the arm holds its pose in the base frame.
pub const FOLLOWME_STALE_NS: u64 = ms(100);
/// The base reference older than this is dropped.
pub const PLANNER_STALE_NS: u64 = ms(300);
/// The arm status older than this is stale: the follow-me machine waits.
pub const ARM_STATUS_STALE_NS: u64 = ms(20);
/// Anything else a soft loop reads (the partner, the devices): never stale for its purpose,
/// the estimate says itself whether the partner is tracked.
pub const NEVER_STALE: u64 = u64::MAX;
