//! The one description of moca's graph, read by both executors: its nodes (their rate, their
//! phase within a period, what paces them) and the topics between them (message type, pattern,
//! staleness). The topics between the world and the devices' sim backends are the world's own
//! (`moca_hal::sim::link`).
//!
//! Within each 1 ms, the world publishes the arm's state first, the arm answers it, the base
//! follows; the soft nodes run once every 10 ms at their phase: the localization on the base's
//! scans, the vision, then the follow-me machine on the vision's estimate, then the planner on
//! the machine's goal.

use moca_msgs::{
    ArmState, ArmStatus, BaseCommand, BaseVirtualTorque, FciStats, FollowMeEvent, FollowMeMsg, HandCommand, HumanPose,
    LaserScan, LocalizedPose, ObstacleWindowMsg, Odometry, PlannerStatus, Ros2Stats, Trajectory,
};
use moca_runtime::port::{LatestTopic, QueueTopic};

/// What starts a node's cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// The clock: absolute deadlines at the node's rate and phase.
    Clock,
    /// The node's device: a cycle per state it sends (the Panda's, every 1 ms). In the
    /// lockstep it runs at its phase, after the world has published the state.
    Device,
}

/// One node of the graph.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeSpec {
    /// Its name: its process's, its loop's, its topics' domain.
    pub name: &'static str,
    /// Cycles per second.
    pub rate_hz: f64,
    /// Where in each period it runs (ns from the period's start on the clock's grid).
    pub phase_ns: u64,
    /// What starts its cycles.
    pub pacing: Pacing,
}

impl NodeSpec {
    /// The period (ns).
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }
}

/// The sim world: the robot's plants and sensors and the people (simulation only).
pub const WORLD: NodeSpec = NodeSpec {
    name: "world",
    rate_hz: 1000.0,
    phase_ns: 0,
    pacing: Pacing::Clock,
};
/// The arm: whole-body impedance control at 1 kHz, paced by the Panda's states.
pub const ARM: NodeSpec = NodeSpec {
    name: "arm",
    rate_hz: 1000.0,
    phase_ns: 500_000,
    pacing: Pacing::Device,
};
/// The base: the admittance and the collision monitor at 1 kHz.
pub const BASE: NodeSpec = NodeSpec {
    name: "base",
    rate_hz: 1000.0,
    phase_ns: 750_000,
    pacing: Pacing::Clock,
};
/// The localization: the odometry corrected with each laser scan against the map (drained at
/// 100 Hz). Off in the config, it does not run and the readers believe the odometry.
pub const LOCALIZATION: NodeSpec = NodeSpec {
    name: "localization",
    rate_hz: 100.0,
    phase_ns: 1_250_000,
    pacing: Pacing::Clock,
};
/// The vision: stereo triangulation and partner tracking on each frame (drained at 100 Hz).
pub const VISION: NodeSpec = NodeSpec {
    name: "vision",
    rate_hz: 100.0,
    phase_ns: 2_250_000,
    pacing: Pacing::Clock,
};
/// The follow-me machine and the manipulation primitive at 100 Hz.
pub const FOLLOWME: NodeSpec = NodeSpec {
    name: "followme",
    rate_hz: 100.0,
    phase_ns: 4_250_000,
    pacing: Pacing::Clock,
};
/// The costmap, the planner (replans at the config's rate) and the base reference at 100 Hz.
pub const PLANNER: NodeSpec = NodeSpec {
    name: "planner",
    rate_hz: 100.0,
    phase_ns: 6_250_000,
    pacing: Pacing::Clock,
};

/// Every node; the lockstep runs the ones due in a tick in order of their phase within it.
pub const NODES: [NodeSpec; 7] = [WORLD, ARM, BASE, LOCALIZATION, VISION, FOLLOWME, PLANNER];

/// The node called `name`.
pub fn node(name: &str) -> Option<&'static NodeSpec> {
    NODES.iter().find(|n| n.name == name)
}

/// The lockstep's tick (ns): every node's period and phase are whole ticks from their
/// millisecond (checked by a test).
pub const TICK_NS: u64 = 1_000_000;

/// The arm's state as its device reported it, every 1 ms. Older than 20 ms (two periods of its
/// 100 Hz reader, the follow-me machine) the machine waits.
pub const ARM_STATE: LatestTopic<ArmState> = LatestTopic::stale_after_ms("arm", "state", 20);
/// What the arm cycle computed: pose, wrench, target, the hand, counters. Older than 20 ms the
/// follow-me machine waits.
pub const ARM_STATUS: LatestTopic<ArmStatus> = LatestTopic::stale_after_ms("arm", "status", 20);
/// What a virtual Panda serving the world's arm counted of its round trips, once a second
/// (read at the run's end, whatever its age).
pub const FCI_STATS: LatestTopic<FciStats> = LatestTopic::stale_after_ms("fci", "stats", 3000);
/// What a simulated Summit driver serving the world's base counted and measured of the round
/// trip over DDS, once a second (read at the run's end, whatever its age).
pub const ROS2_STATS: LatestTopic<Ros2Stats> = LatestTopic::stale_after_ms("ros2", "stats", 3000);
/// The whole-body law's torque on the base's virtual joints. Older than 5 ms the base stops.
pub const BASE_TORQUE: LatestTopic<BaseVirtualTorque> = LatestTopic::stale_after_ms("arm", "base_torque", 5);
/// The base's odometry as its device reported it. Older than 100 ms (ten of its periods) it
/// is stale.
pub const ODOMETRY: LatestTopic<Odometry> = LatestTopic::stale_after_ms("base", "odometry", 100);
/// The laser's scans as the device reported them. Older than 300 ms (three periods of a 10 Hz
/// laser) a scan is not marked: the costmap stops changing, and its obstacle window, no longer
/// sent, goes stale.
pub const SCAN: LatestTopic<LaserScan> = LatestTopic::stale_after_ms("base", "scan", 300);
/// The base's pose on the map, 100 Hz (with each odometry), corrected with each scan the
/// localization weighed. With the localization on, its readers place the base at `correction *
/// odometry`; older than 100 ms (ten of its periods, as the odometry it comes with) they cannot
/// tell where on the map the base is, and take their safe output as for stale odometry, before
/// a restarted localization is back (the supervisor waits 0.5 s).
pub const LOCALIZED: LatestTopic<LocalizedPose> = LatestTopic::stale_after_ms("localization", "pose", 100);
/// What the base node sent its drive, and why, every 1 ms. Older than 5 ms it is not shown.
pub const BASE_COMMAND: LatestTopic<BaseCommand> = LatestTopic::stale_after_ms("base", "command", 5);
/// The follow-me machine's state, 100 Hz. Older than 100 ms the arm holds its pose in the base
/// frame.
pub const FOLLOWME_STATE: LatestTopic<FollowMeMsg> = LatestTopic::stale_after_ms("followme", "output", 100);
/// The follow-me machine's one-shot decisions: brakes, visual phases begun, goals sent and
/// re-faced.
pub const FOLLOWME_EVENTS: QueueTopic<FollowMeEvent> = QueueTopic::new("followme", "events");
/// The manipulation primitive's trajectory in the base frame, each time one starts.
pub const PRIMITIVE: QueueTopic<Trajectory> = QueueTopic::new("followme", "primitive");
/// Requests to the hand: close or open.
pub const HAND: QueueTopic<HandCommand> = QueueTopic::new("followme", "hand");
/// The planner's trajectory in the world, each time it changes (no segments: none).
pub const TRAJECTORY: QueueTopic<Trajectory> = QueueTopic::new("planner", "trajectory");
/// The planner's base reference and counters, 100 Hz. Older than 300 ms the reference is
/// dropped.
pub const PLANNER_STATUS: LatestTopic<PlannerStatus> = LatestTopic::stale_after_ms("planner", "status", 300);
/// The costmap's obstacle distances around the base, each time the scans changed the costmap
/// (every `costmap_period`, 0.1 s at most). Older than 300 ms the base's collision monitor
/// cannot tell what is around it, and the base stops.
pub const OBSTACLES: LatestTopic<ObstacleWindowMsg> = LatestTopic::stale_after_ms("planner", "obstacles", 300);
/// The tracked partner, at `publish_hz` (10 Hz at least), stamped with its newest frame (the
/// estimate says itself whether the partner is tracked). Older than 300 ms the partner is lost.
pub const HUMAN: LatestTopic<HumanPose> = LatestTopic::stale_after_ms("vision", "human", 300);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_node_runs_on_whole_ticks_within_its_period() {
        for n in NODES {
            assert_eq!(n.period_ns() % TICK_NS, 0, "{}", n.name);
            assert!(n.phase_ns < n.period_ns(), "{}", n.name);
            assert_eq!(node(n.name), Some(&n));
        }
        let mut names: Vec<_> = NODES.iter().map(|n| n.name).collect();
        names.dedup();
        assert_eq!(names.len(), NODES.len());
    }
}
