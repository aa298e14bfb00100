//! The planner process's steps: the costmap from the scenario's map and the laser (the
//! partner's returns left out, their zone kept out while following them), and the 10 Hz
//! replanner toward the follow-me goal, the base turned to face the partner. The lockstep
//! runner calls them; the base's collision monitor and reference read the same costmap.

use crate::node::{run_steps, NodeOptions};
use crate::topics::*;
use moca_hal::devices::LaserScan;
use moca_hal::sim::world::Scenario;
use moca_runtime::msg::{
    ArmStatus, BaseState, FollowMeMsg, HumanPose, LaserScanMsg, ObstacleWindowMsg, PlannerStatus,
    Trajectory as TrajectoryMsg, MAX_BEAMS, OBSTACLE_WINDOW_CELLS,
};
use moca_runtime::periodic::Tick;
use moca_runtime::topic::{Context, LatestReader, LatestWriter, TopicError};
use moca_tasks::followme::FollowMode;
use moca_tasks::planning::costmap::ObstacleWindow;
use moca_tasks::planning::costmap::{Box2, Costmap, CostmapConfig};
use moca_tasks::planning::goal::{relative, Pose6};
use moca_tasks::planning::planner::PlannerConfig;
use moca_tasks::planning::replan::{ReplanConfig, ReplanInput, ReplanStatus, Replanner};
use moca_tasks::planning::timing::TimingConfig;
use moca_tasks::vision::HumanEstimate;

/// Planned around the footprint: the whole-body controller tracks the end effector, and the
/// base follows the plan within a few centimetres (m).
pub const FOOTPRINT_PADDING: f64 = 0.1;
/// Cost of turning in the lattice search (m per rad): the base keeps its heading unless the
/// way needs a turn, so the spline does not wobble.
pub const ROTATION_COST: f64 = 1.0;
/// In visual guidance the base turns to face the partner by at most this much off its
/// planned heading (rad); the arm's first joint takes up the difference.
pub const MAX_FACING_TURN: f64 = 1.2;

/// A map too large for one costmap.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("the map would be {0:.0} x {1:.0} m: too large for one costmap")]
pub struct MapTooLarge(pub f64, pub f64);

/// Cells one costmap holds at the most (a 250 x 250 m hall at 0.05 m).
pub const MAX_CELLS: f64 = 25e6;

/// The costmap of a scenario's known obstacles, covering them and `points` with a 3 m margin.
pub fn scenario_costmap(scenario: &Scenario, points: &[[f64; 2]]) -> Result<Costmap, MapTooLarge> {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let mut grow = |p: [f64; 2], r: f64| {
        lo = [lo[0].min(p[0] - r), lo[1].min(p[1] - r)];
        hi = [hi[0].max(p[0] + r), hi[1].max(p[1] + r)];
    };
    for o in &scenario.obstacle {
        grow(o.center, 0.5 * o.size[0].hypot(o.size[1]));
    }
    for p in points {
        grow(*p, 0.0);
    }
    if !lo[0].is_finite() {
        lo = [-5.0, -5.0];
        hi = [5.0, 5.0];
    }
    let cfg = CostmapConfig::default();
    let size = [hi[0] - lo[0] + 6.0, hi[1] - lo[1] + 6.0];
    if size[0] * size[1] / (cfg.resolution * cfg.resolution) > MAX_CELLS {
        return Err(MapTooLarge(size[0], size[1]));
    }
    let mut map = Costmap::new(cfg, [lo[0] - 3.0, lo[1] - 3.0], size);
    for o in &scenario.obstacle {
        map.add_static_box(&Box2 {
            center: o.center,
            size: o.size,
            yaw: o.yaw,
        });
    }
    map.update(0);
    Ok(map)
}

/// The points the experiment's costmap must cover beyond the scenario's obstacles: the robot's
/// start, the partner's start and every place they walk to.
pub fn experiment_points(scenario: &Scenario) -> Vec<[f64; 2]> {
    let start = scenario.base.initial_pose;
    let mut points = vec![[start[0], start[1]], scenario.partner.start];
    points.extend(scenario.partner.step.iter().filter_map(|s| match s {
        moca_hal::sim::world::PartnerStep::Walk { to, .. } => Some(*to),
        _ => None,
    }));
    points
}

/// The costmap and the replanner.
pub struct PlannerNode {
    map: Costmap,
    replanner: Replanner,
    laser_mount: [f64; 3],
    delta_human: f64,
}

impl PlannerNode {
    /// On `map`, with the laser at `laser_mount` (x, y, yaw on the base) and the partner's
    /// zone `delta_human` (m).
    pub fn new(map: Costmap, laser_mount: [f64; 3], delta_human: f64) -> Self {
        let replanner = Replanner::new(
            ReplanConfig::default(),
            PlannerConfig {
                padding: FOOTPRINT_PADDING,
                rotation_cost: ROTATION_COST,
                ..PlannerConfig::default()
            },
            TimingConfig::default(),
            &map,
        );
        Self {
            map,
            replanner,
            laser_mount,
            delta_human,
        }
    }

    /// The costmap.
    pub fn map(&self) -> &Costmap {
        &self.map
    }

    /// The replanner (its active trajectory, the base reference).
    pub fn replanner(&self) -> &Replanner {
        &self.replanner
    }

    /// Drops the trajectory (a new visual phase starts from where the robot is).
    pub fn clear(&mut self) {
        self.replanner.clear();
    }

    /// A laser scan at `now_ns` from the base at `base_pose`, in follow-me `mode` with the end
    /// effector at `ee` and the vision's `estimate`.
    pub fn add_scan(
        &mut self,
        now_ns: u64,
        scan: &LaserScan,
        base_pose: &[f64; 3],
        mode: FollowMode,
        ee: &Pose6,
        estimate: Option<&HumanEstimate>,
    ) {
        let m = self.laser_mount;
        let (s, c) = base_pose[2].sin_cos();
        let origin = [base_pose[0] + c * m[0] - s * m[1], base_pose[1] + s * m[0] + c * m[1]];
        // In haptic guidance the partner is at the hand, guiding it (and out of the camera's
        // view): the laser's returns around the hand are theirs.
        let partner = match mode {
            FollowMode::Haptic => Some([ee[0], ee[1]]),
            _ => estimate.and_then(|e| e.position).map(|p| [p[0], p[1]]),
        };
        self.map.add_scan(
            now_ns,
            origin,
            base_pose[2] + m[2],
            scan.angle_min,
            scan.angle_increment,
            &scan.ranges,
            scan.range_max,
            partner,
        );
        // The partner's zone is no place to drive into while following them; in haptic
        // guidance they stand at the hand, guiding it.
        let following = mode == FollowMode::Visual;
        self.map
            .set_keep_out(partner.filter(|_| following).map(|p| (p, self.delta_human)));
        self.map.update(now_ns);
    }

    /// One replanning step toward the end-effector `goal`, facing the partner of `estimate`.
    pub fn replan(
        &mut self,
        now: f64,
        base_pose: &[f64; 3],
        ee: &Pose6,
        goal: &Pose6,
        estimate: Option<&HumanEstimate>,
    ) -> ReplanStatus {
        let rel = relative(base_pose, ee);
        self.replanner.step(&ReplanInput {
            now,
            base_pose: *base_pose,
            base_t_ee: &rel,
            ee_pose: *ee,
            ee_goal: *goal,
            map: &self.map,
            look_at: estimate.and_then(|e| e.position).map(|p| [p[0], p[1]]),
        })
    }

    /// Where the base should be now, facing `partner` where the footprint allows.
    pub fn base_reference(&self, now: f64, partner: Option<[f64; 2]>) -> Option<([f64; 3], [f64; 3])> {
        self.replanner.base_reference(now, partner, MAX_FACING_TURN, &self.map)
    }
}

/// Replans every this many cycles of the planner's 100 Hz loop (10 Hz).
const REPLAN_EVERY: u64 = 10;

struct PlannerProcess {
    node: PlannerNode,
    window: ObstacleWindow,
    scan: LaserScan,
    followme: LatestReader<FollowMeMsg>,
    arm_status: LatestReader<ArmStatus>,
    odometry: LatestReader<BaseState>,
    human: LatestReader<HumanPose>,
    scan_topic: LatestReader<LaserScanMsg>,
    trajectory_topic: LatestWriter<TrajectoryMsg>,
    status_topic: LatestWriter<PlannerStatus>,
    obstacles_topic: LatestWriter<ObstacleWindowMsg>,
    trajectory_msg: Box<TrajectoryMsg>,
    window_msg: Box<ObstacleWindowMsg>,
    visual_phases: u32,
    plan_failures: u32,
    cycles: u64,
}

impl PlannerProcess {
    fn step(&mut self, tick: &Tick) {
        let now_ns = tick.deadline_ns;
        let now = crate::node::seconds(tick);
        let (Some(fm), Some(arm), Some(odometry)) = (
            self.followme.latest(now_ns).map(|s| s.msg),
            self.arm_status.latest(now_ns).map(|s| s.msg),
            self.odometry.latest(now_ns).map(|s| s.msg),
        ) else {
            let mut status = PlannerStatus::default();
            self.status_topic.publish(now_ns, &mut status);
            return;
        };
        self.cycles += 1;
        let mode = crate::wire::mode_from_code(fm.mode).unwrap_or(FollowMode::Haptic);
        if fm.visual_phases != self.visual_phases {
            // The last phase's trajectory ended elsewhere.
            self.visual_phases = fm.visual_phases;
            self.node.clear();
        }
        let estimate = self.human.latest(now_ns).and_then(|s| crate::wire::estimate_of(&s.msg));
        let ee = arm.ee_pose;
        if let Some(m) = self.scan_topic.read_new() {
            if crate::wire::scan_from_msg(m, &mut self.scan) {
                let stamp = m.header.stamp_ns;
                self.node
                    .add_scan(stamp, &self.scan, &odometry.pose, mode, &ee, estimate.as_ref());
                self.window
                    .copy_from(self.node.map(), [odometry.pose[0], odometry.pose[1]]);
                crate::wire::window_to_msg(&self.window, &mut self.window_msg);
                self.obstacles_topic.publish(now_ns, &mut self.window_msg);
            }
        }
        if self.cycles.is_multiple_of(REPLAN_EVERY) {
            if let (FollowMode::Visual, true) = (mode, fm.has_goal != 0) {
                let status = self.node.replan(now, &odometry.pose, &ee, &fm.goal, estimate.as_ref());
                if matches!(status, ReplanStatus::Failed(_)) {
                    self.plan_failures += 1;
                    tracing::debug!(t = now, ?status, base = ?odometry.pose, goal = ?fm.goal, "replan failed");
                }
            }
            match self.node.replanner().active() {
                Some(t) => crate::wire::trajectory_to_msg(t, fm.goals, &mut self.trajectory_msg),
                None => self.trajectory_msg.segment_count = 0,
            }
            self.trajectory_topic.publish(now_ns, &mut self.trajectory_msg);
        }
        let reference = (mode == FollowMode::Visual)
            .then(|| {
                let partner = estimate.and_then(|e| e.position).map(|p| [p[0], p[1]]);
                self.node.base_reference(now, partner)
            })
            .flatten();
        let mut status = PlannerStatus {
            base_pose: reference.map_or([0.0; 3], |r| r.0),
            base_velocity: reference.map_or([0.0; 3], |r| r.1),
            reference_valid: u32::from(reference.is_some()),
            plan_failures: self.plan_failures,
            ..PlannerStatus::default()
        };
        self.status_topic.publish(now_ns, &mut status);
    }
}

/// The planner process: the costmap on each scan, a replan at 10 Hz in visual guidance, the
/// base reference at 100 Hz, the obstacle window for the base's monitor.
pub fn run_process(opts: &NodeOptions) -> anyhow::Result<()> {
    let map = scenario_costmap(&opts.scenario, &experiment_points(&opts.scenario))?;
    let node = PlannerNode::new(map, opts.scenario.laser.mount, opts.config.followme.delta_human);
    let setup = move |ctx: &Context| -> Result<PlannerProcess, TopicError> {
        Ok(PlannerProcess {
            node,
            window: ObstacleWindow::new(OBSTACLE_WINDOW_CELLS),
            scan: LaserScan {
                angle_min: 0.0,
                angle_increment: 0.0,
                ranges: Vec::with_capacity(MAX_BEAMS),
                range_max: 0.0,
                stamp_ns: 0,
            },
            followme: ctx.latest_reader(FOLLOWME.0, FOLLOWME.1, NEVER_STALE)?,
            arm_status: ctx.latest_reader(ARM_STATUS.0, ARM_STATUS.1, NEVER_STALE)?,
            odometry: ctx.latest_reader(ODOMETRY.0, ODOMETRY.1, NEVER_STALE)?,
            human: ctx.latest_reader(HUMAN.0, HUMAN.1, NEVER_STALE)?,
            scan_topic: ctx.latest_reader(SCAN.0, SCAN.1, NEVER_STALE)?,
            trajectory_topic: ctx.latest_writer(TRAJECTORY.0, TRAJECTORY.1)?,
            status_topic: ctx.latest_writer(PLANNER.0, PLANNER.1)?,
            obstacles_topic: ctx.latest_writer(OBSTACLES.0, OBSTACLES.1)?,
            trajectory_msg: Box::default(),
            window_msg: Box::default(),
            visual_phases: 0,
            plan_failures: 0,
            cycles: 0,
        })
    };
    run_steps(opts, 100.0, None, setup, PlannerProcess::step)
}
