//! The planner node, 100 Hz: the costmap from the known map and the laser's scans (each scan
//! marked, the costs updated at the config's rate), a replan
//! toward the follow-me goal at the config's rate in visual guidance, the trajectory out each
//! time it changes, the base's reference on it every step, and the obstacle window around the
//! base for the base node's collision monitor. A visual phase begun drops the last phase's
//! trajectory.

use super::localization::MapOdometry;
use super::{wire, Edge, Node, Read};
use crate::config::MocaConfig;
use crate::graph;
use anyhow::Result;
use moca_msgs::{
    followme_event, ArmStatus, FollowMeEvent, FollowMeMsg, HumanPose, LaserScan, ObstacleWindowMsg, Odometry,
    PlannerStatus, Trajectory as TrajectoryMsg, OBSTACLE_WINDOW_CELLS,
};
use moca_runtime::port::{Bus, Input, LatestRead, LatestWrite, QueueReceive, QueueSend};
use moca_tasks::followme::FollowMode;
use moca_tasks::planning::costmap::Costmap;
use moca_tasks::planning::obstacles::ObstacleWindow;
use moca_tasks::planning::replan::ReplanStatus;
use moca_tasks::planning::task::PlannerTask;
use moca_tasks::vision::tracker::PartnerState;

/// What the planner node reads each step.
#[derive(Debug, Clone, Default)]
pub struct PlannerIn {
    /// The follow-me machine's state, when fresh.
    pub followme: Option<FollowMeMsg>,
    /// The arm's status (the end effector's pose), when fresh.
    pub arm: Option<ArmStatus>,
    /// The base's odometry, its pose on the map, when fresh.
    pub odometry: Option<Odometry>,
    /// The partner's position (x, y) in the vision's estimate, when it is fresh and has one.
    pub partner: Option<[f64; 2]>,
    /// A new, fresh scan ...
    pub scan: Box<LaserScan>,
    /// ... when true.
    pub new_scan: bool,
    /// A visual phase began since the last step.
    pub visual_begun: bool,
}

/// What the planner node decides each step.
#[derive(Debug, Clone, Default)]
pub struct PlannerOut {
    /// The base reference and the counters.
    pub status: PlannerStatus,
    /// The trajectory, when it changed ...
    pub trajectory: Box<TrajectoryMsg>,
    /// ... this step.
    pub new_trajectory: bool,
    /// The obstacle window around the base, when the costmap changed ...
    pub window: Box<ObstacleWindowMsg>,
    /// ... this step.
    pub new_window: bool,
}

/// The planner node.
pub struct PlannerNode {
    task: PlannerTask,
    window: ObstacleWindow,
    /// The last trajectory sent (its segments and start), to send only changes.
    sent: Box<TrajectoryMsg>,
    replan_every: u64,
    costmap_every: u64,
    /// The stamp of the newest scan marked since the costmap's last update.
    unmapped_scan_ns: Option<u64>,
    steps: u64,
    plan_failures: u32,
}

impl PlannerNode {
    /// On `map`, with `config`'s parameters.
    pub fn new(config: &MocaConfig, map: Costmap) -> Self {
        let p = &config.planning;
        Self {
            task: PlannerTask::new(
                *p,
                map,
                config.laser.mount,
                config.followme.delta_human,
                config.followme.delta_safety,
            ),
            window: ObstacleWindow::new(OBSTACLE_WINDOW_CELLS),
            sent: Box::default(),
            replan_every: ((p.replan_period * graph::PLANNER.rate_hz).round() as u64).max(1),
            costmap_every: ((p.costmap_period * graph::PLANNER.rate_hz).round() as u64).max(1),
            unmapped_scan_ns: None,
            steps: 0,
            plan_failures: 0,
        }
    }

    /// The costmap.
    pub fn map(&self) -> &Costmap {
        self.task.map()
    }
}

/// Whether two trajectory messages carry the same trajectory (their headers aside).
fn same_trajectory(a: &TrajectoryMsg, b: &TrajectoryMsg) -> bool {
    let n = a.segment_count as usize;
    a.segment_count == b.segment_count && (n == 0 || (a.start_ns == b.start_ns && a.segments[..n] == b.segments[..n]))
}

impl Node for PlannerNode {
    type Input = PlannerIn;
    type Output = PlannerOut;

    fn step(&mut self, now_ns: u64, input: &PlannerIn, out: &mut PlannerOut) {
        out.new_trajectory = false;
        out.new_window = false;
        out.status = PlannerStatus {
            plan_failures: self.plan_failures,
            ..PlannerStatus::default()
        };
        let (Some(fm), Some(arm), Some(odometry)) = (input.followme, input.arm, input.odometry) else {
            return;
        };
        let now = super::seconds(now_ns);
        if self.steps == 0 {
            // The first pose is the start posture: the hand's nominal place on the base.
            self.task.set_nominal_offset(&odometry.pose, &arm.ee_pose);
        }
        self.steps += 1;
        let mode = FollowMode::from_code(fm.mode).unwrap_or(FollowMode::Haptic);
        if input.visual_begun {
            // The last phase's trajectory ended elsewhere.
            self.task.clear();
        }
        let ee = arm.ee_pose;
        if let (true, Some(scan)) = (input.new_scan, wire::scan_of(&input.scan)) {
            let stamp = input.scan.header.stamp_ns;
            self.task
                .add_scan(stamp, &scan, &odometry.pose, mode, &ee, input.partner);
            self.unmapped_scan_ns = Some(stamp);
        }
        if let (Some(stamp), true) = (self.unmapped_scan_ns, self.steps.is_multiple_of(self.costmap_every)) {
            self.task.update_map(stamp, mode, input.partner);
            self.unmapped_scan_ns = None;
            self.window
                .copy_from(self.task.map(), [odometry.pose[0], odometry.pose[1]]);
            wire::window_to_msg(&self.window, &mut out.window);
            out.new_window = true;
        }
        if self.steps.is_multiple_of(self.replan_every) && mode.follows_plan() && fm.has_goal != 0 {
            let status = self.task.replan(now, &odometry.pose, &ee, &fm.goal, input.partner);
            if matches!(status, ReplanStatus::Failed(_)) {
                self.plan_failures += 1;
            }
        }
        wire::trajectory_to_msg(self.task.active(), &mut out.trajectory);
        if !same_trajectory(&out.trajectory, &self.sent) {
            *self.sent = *out.trajectory;
            out.new_trajectory = true;
        }
        let reference = mode
            .follows_plan()
            .then(|| self.task.base_reference(now, input.partner, &ee))
            .flatten();
        out.status = PlannerStatus {
            base_pose: reference.map_or([0.0; 3], |r| r.0),
            base_velocity: reference.map_or([0.0; 3], |r| r.1),
            reference_valid: u32::from(reference.is_some()),
            plan_failures: self.plan_failures,
            ..PlannerStatus::default()
        };
    }
}

/// The planner node's edge: its topics (it owns no device).
pub struct PlannerEdge<B: Bus> {
    followme: B::Reader<FollowMeMsg>,
    arm_status: B::Reader<ArmStatus>,
    odometry: MapOdometry<B>,
    human: B::Reader<HumanPose>,
    scan: B::Reader<LaserScan>,
    events: B::Receiver<FollowMeEvent>,
    trajectory_out: B::Sender<TrajectoryMsg>,
    status_out: B::Writer<PlannerStatus>,
    obstacles_out: B::Writer<ObstacleWindowMsg>,
    window: Box<ObstacleWindowMsg>,
    trajectory: Box<TrajectoryMsg>,
    /// Sends that failed, since start.
    pub errors: u64,
}

impl<B: Bus> PlannerEdge<B> {
    /// On `bus`, with the localization when `config` runs it.
    pub fn open(bus: &B, config: &MocaConfig) -> Result<Self> {
        Ok(Self {
            followme: bus.reader(&graph::FOLLOWME_STATE)?,
            arm_status: bus.reader(&graph::ARM_STATUS)?,
            odometry: MapOdometry::open(bus, config)?,
            human: bus.reader(&graph::HUMAN)?,
            scan: bus.reader(&graph::SCAN)?,
            events: bus.receiver(&graph::FOLLOWME_EVENTS)?,
            trajectory_out: bus.sender(&graph::TRAJECTORY)?,
            status_out: bus.writer(&graph::PLANNER_STATUS)?,
            obstacles_out: bus.writer(&graph::OBSTACLES)?,
            window: Box::default(),
            trajectory: Box::default(),
            errors: 0,
        })
    }
}

impl<B: Bus> Edge for PlannerEdge<B> {
    type Input = PlannerIn;
    type Output = PlannerOut;

    fn read(&mut self, now_ns: u64, input: &mut PlannerIn) -> Read {
        input.followme = self.followme.read(now_ns).fresh().map(|s| s.msg);
        input.arm = self.arm_status.read(now_ns).fresh().map(|s| s.msg);
        input.odometry = self.odometry.fresh(now_ns);
        input.partner = self
            .human
            .read_ref(now_ns)
            .fresh()
            .and_then(|s| wire::estimate_of(s.msg))
            .filter(|e| matches!(e.state, PartnerState::Tracked | PartnerState::Coasting))
            .and_then(|e| e.position)
            .map(|p| [p[0], p[1]]);
        input.new_scan = match self.scan.read_ref(now_ns) {
            Input::Fresh(s) if s.is_new => {
                *input.scan = *s.msg;
                true
            }
            _ => false,
        };
        input.visual_begun = false;
        while let Ok(Some(e)) = self.events.receive() {
            input.visual_begun |= e.kind == followme_event::VISUAL_BEGUN;
        }
        Read::Ready
    }

    fn write(&mut self, now_ns: u64, out: &PlannerOut) {
        if out.new_window {
            self.window.clone_from(&out.window);
            self.obstacles_out.publish(now_ns, &mut self.window);
        }
        if out.new_trajectory {
            self.trajectory.clone_from(&out.trajectory);
            self.errors += u64::from(self.trajectory_out.send(now_ns, &mut self.trajectory).is_err());
        }
        let mut status = out.status;
        self.status_out.publish(now_ns, &mut status);
    }
}
