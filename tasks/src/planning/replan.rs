//! The planner task at 10 Hz: replans the base's route to the goal on the current costmap,
//! and decides when the trajectory the controller tracks is replaced: at once when it is
//! blocked or the goal moved or turned, otherwise at most every `replace_period` (0.3 Hz) and only if
//! the new route is clearly better (hysteresis: a route must cost `hysteresis` less than what
//! is left of the current one), so the robot does not flip between two similar routes. A new
//! trajectory starts from the current desired state (position, velocity and acceleration of
//! the one being replaced), so the motion stays C2 through the switch. Bad input or a failed
//! plan keeps the last valid trajectory and says why.

use crate::planning::costmap::Costmap;
use crate::planning::goal::{base_goal, ee_waypoints, Pose6};
use crate::planning::planner::{PlanResult, Planner, PlannerConfig};
use crate::planning::spline::Boundary;
use crate::planning::timing::{allocate, TimingConfig};
use crate::planning::trajectory::{Trajectory, MAX_SEGMENTS};
use nalgebra::Isometry3;
use serde::Deserialize;
use std::f64::consts::{PI, TAU};

/// Clearance beyond the padding that a heading turned off the plan's must keep (m).
const TURN_MARGIN: f64 = 0.05;

/// The longest step of the facing turn's rate limit (s): a reference not asked for longer
/// (a phase without a trajectory) starts its turn over at the rate, not with a jump.
const MAX_FACING_STEP: f64 = 0.1;

/// How the base turns to face a point off the plan's heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FacingLimits {
    /// At most this far off the planned heading (rad).
    pub max_turn: f64,
    /// At most this fast (rad/s), beside the plan's own turn.
    pub turn_rate: f64,
}

/// The replanning policy (`[planning.replan]`); a key left out takes its default.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplanConfig {
    /// Least time between two replacements of a trajectory that is not blocked (s).
    pub replace_period: f64,
    /// A new route replaces the current one only if it is this share shorter than what is
    /// left of it.
    pub hysteresis: f64,
    /// A goal that moved by more than this is a new goal (m).
    pub goal_change: f64,
    /// Or that turned by more than this (rad).
    pub goal_turn: f64,
    /// A base farther than this from the active trajectory's base pose (m) gets a new
    /// trajectory from where it is, not from the desired state.
    pub max_deviation: f64,
    /// A base goal in collision is moved to the nearest free pose within this distance (m) on
    /// the robot's side of it: the robot stops short or beside it, never nearer the partner.
    pub goal_retreat: f64,
    /// A start the footprint collides at (the costmap's cells and the laser's noise can
    /// put an obstacle cell under a base that does not touch anything) is planned from the
    /// nearest free pose within this distance (m), the trajectory beginning where the robot is.
    pub start_escape: f64,
    /// A start inside the planning padding is planned with this smaller padding instead (m).
    /// Above the base's collision monitor's margin (0.06 m), so that such a path is one the
    /// monitor lets the base follow: a path hugging an obstacle closer than the margin is one
    /// it stops the base on, for good.
    pub escape_padding: f64,
    /// Spacing of the trajectory's waypoints along the planned path (m).
    pub waypoint_spacing: f64,
    /// Step of the blocked-trajectory check along the remaining trajectory (s).
    pub check_step: f64,
}

impl Default for ReplanConfig {
    fn default() -> Self {
        Self {
            replace_period: 1.0 / 0.3,
            hysteresis: 0.15,
            goal_change: 0.3,
            goal_turn: 0.1,
            max_deviation: 0.25,
            goal_retreat: 1.0,
            start_escape: 0.2,
            escape_padding: 0.08,
            waypoint_spacing: 0.5,
            check_step: 0.2,
        }
    }
}

/// What a replanning step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReplanStatus {
    /// The trajectory was replaced; why.
    Replaced(ReplaceReason),
    /// The current trajectory was kept.
    Kept,
    /// The plan failed (its code); the last valid trajectory, if any, is kept.
    Failed(PlanResult),
    /// The input was not finite; the last valid trajectory is kept.
    BadInput,
}

/// Why a trajectory was replaced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplaceReason {
    /// There was none.
    First,
    /// The goal moved.
    NewGoal,
    /// The current one runs into an obstacle.
    Blocked,
    /// The new route is clearly shorter, and the replacement period has passed.
    Better,
    /// The robot is farther than `max_deviation` from where the trajectory wants it (held
    /// back by the collision monitor, or pushed): a new one starts from where it is.
    Diverged,
}

/// The planner task.
pub struct Replanner {
    cfg: ReplanConfig,
    timing: TimingConfig,
    planner: Planner,
    /// The same with the smaller `escape_padding`, for a start inside the padding (the robot
    /// stands closer to an obstacle than the margin, as after reaching for something): it plans
    /// the way out instead of refusing. `None` when the padding is not larger.
    escape_planner: Option<Planner>,
    path: Vec<[f64; 3]>,
    base_path: Vec<[f64; 3]>,
    waypoints: Vec<Pose6>,
    active: Option<Trajectory>,
    active_goal: Option<Pose6>,
    /// The end effector's pose relative to the base that the active trajectory keeps.
    active_base_t_ee: Isometry3<f64>,
    last_replace: f64,
    /// The base reference's turn off the planned heading toward the point it faces (rad), and
    /// when it was last computed (s).
    facing_turn: f64,
    facing_at: Option<f64>,
    seed: u64,
}

/// One replanning step's input.
pub struct ReplanInput<'a> {
    /// Now (s, the trajectory clock).
    pub now: f64,
    /// The base's pose (x, y, yaw).
    pub base_pose: [f64; 3],
    /// The end effector's pose relative to the base, to keep.
    pub base_t_ee: &'a Isometry3<f64>,
    /// The end effector's current pose (z, roll, pitch are kept along the way).
    pub ee_pose: Pose6,
    /// The end-effector goal.
    pub ee_goal: Pose6,
    /// The costmap.
    pub map: &'a Costmap,
    /// A point (world x, y) the base should face along the way where its footprint allows:
    /// the partner, so the camera keeps them in view while the holonomic base goes around an
    /// obstacle. `None`: the planner's headings.
    pub look_at: Option<[f64; 2]>,
}

impl Replanner {
    /// For maps like `map`.
    pub fn new(cfg: ReplanConfig, planner: PlannerConfig, timing: TimingConfig, map: &Costmap) -> Self {
        Self {
            cfg,
            timing,
            escape_planner: (planner.padding > cfg.escape_padding).then(|| {
                Planner::new(
                    PlannerConfig {
                        padding: cfg.escape_padding,
                        ..planner
                    },
                    map,
                )
            }),
            planner: Planner::new(planner, map),
            path: Vec::with_capacity(8192),
            base_path: Vec::with_capacity(MAX_SEGMENTS),
            waypoints: Vec::with_capacity(MAX_SEGMENTS + 1),
            active: None,
            active_goal: None,
            active_base_t_ee: Isometry3::identity(),
            last_replace: f64::NEG_INFINITY,
            facing_turn: 0.0,
            facing_at: None,
            seed: 1,
        }
    }

    /// Drops the trajectory and the goal (a new visual phase starts from where the robot is).
    pub fn clear(&mut self) {
        self.active = None;
        self.active_goal = None;
        self.last_replace = f64::NEG_INFINITY;
        self.facing_turn = 0.0;
        self.facing_at = None;
    }

    /// The trajectory the controller should track.
    pub fn active(&self) -> Option<&Trajectory> {
        self.active.as_ref()
    }

    /// Where the base should be at `now` on the active trajectory (x, y, yaw) and its rates:
    /// the end effector's sample with the relative pose the plan kept, undone.
    fn planned_base(&self, now: f64) -> Option<([f64; 3], [f64; 3])> {
        let s = self.active.as_ref()?.sample(now)?;
        let pose = base_goal(&s.position, &self.active_base_t_ee);
        // A rigid offset r from the base to the end effector: v_base = v_ee - w x r.
        let w = s.velocity[5];
        let r = [s.position[0] - pose[0], s.position[1] - pose[1]];
        Some((pose, [s.velocity[0] + w * r[1], s.velocity[1] - w * r[0], w]))
    }

    /// The base's reference at `now`: the planned pose, its heading turned toward `look_at`
    /// (by at most `max_turn` off the plan's, and only where the padded footprint stays clear
    /// with a margin) at up to `turn_rate` (rad/s). The rates are the plan's: the point moves
    /// in steps (the partner's estimates at 10 Hz), and the turn's rate would be a train of
    /// spikes. The camera keeps the partner in view from wherever the detour goes, the arm
    /// taking up the turn. A turn whose pose the footprint itself collides at is dropped at once.
    pub fn base_reference(
        &mut self,
        now: f64,
        look_at: Option<[f64; 2]>,
        facing: &FacingLimits,
        map: &Costmap,
    ) -> Option<([f64; 3], [f64; 3])> {
        let (mut pose, velocity) = self.planned_base(now)?;
        let footprint = self.planner.footprint();
        let wanted = look_at
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .map(|p| {
                let off = ((p[1] - pose[1]).atan2(p[0] - pose[0]) - pose[2] + PI).rem_euclid(TAU) - PI;
                off.clamp(-facing.max_turn, facing.max_turn)
            })
            .filter(|off| {
                let turned = [pose[0], pose[1], pose[2] + off];
                !footprint.pose_collides(map, turned) && footprint.pose_clearance(map, turned) >= TURN_MARGIN
            })
            .unwrap_or(0.0);
        let dt = self
            .facing_at
            .map(|t| now - t)
            .filter(|d| d.is_finite())
            .map_or(0.0, |d| d.clamp(0.0, MAX_FACING_STEP));
        self.facing_at = Some(now).filter(|t| t.is_finite()).or(self.facing_at);
        let step = facing.turn_rate * dt;
        let mut turn = self.facing_turn + (wanted - self.facing_turn).clamp(-step, step);
        if turn != 0.0 && footprint.pose_collides(map, [pose[0], pose[1], pose[2] + turn]) {
            turn = 0.0;
        }
        self.facing_turn = turn;
        pose[2] += turn;
        Some((pose, velocity))
    }

    /// Whether the remaining part of the active trajectory collides, mapping its samples
    /// back to base poses (the footprint itself: the planning padding is a margin).
    fn blocked(&self, now: f64, base_t_ee: &Isometry3<f64>, map: &Costmap) -> bool {
        let Some(t) = &self.active else { return false };
        let ee_to_base = base_t_ee.inverse();
        let end = t.start_time + t.duration();
        let mut time = now;
        while time <= end {
            if let Some(s) = t.sample(time) {
                let p = s.position;
                let e = Isometry3::from_parts(
                    nalgebra::Translation3::new(p[0], p[1], p[2]),
                    nalgebra::UnitQuaternion::from_euler_angles(p[3], p[4], p[5]),
                );
                let b = e * ee_to_base;
                let x = b.rotation * nalgebra::Vector3::x();
                if self
                    .planner
                    .footprint()
                    .unpadded_collides(map, [b.translation.x, b.translation.y, x.y.atan2(x.x)])
                {
                    return true;
                }
            }
            time += self.cfg.check_step;
        }
        false
    }

    /// The length of what is left of the active trajectory in the plane (m).
    fn remaining_length(&self, now: f64) -> f64 {
        let Some(t) = &self.active else { return f64::INFINITY };
        let (mut length, mut last) = (0.0, None);
        let end = t.start_time + t.duration();
        let mut time = now;
        while time <= end + self.cfg.check_step {
            if let Some(s) = t.sample(time.min(end)) {
                if let Some(l) = last {
                    let [x0, y0]: [f64; 2] = l;
                    length += (s.position[0] - x0).hypot(s.position[1] - y0);
                }
                last = Some([s.position[0], s.position[1]]);
            }
            time += self.cfg.check_step / 4.0;
        }
        length
    }

    /// The shift (x, y) that moves a base goal in collision to the nearest free pose within
    /// `goal_retreat`, on the robot's side of it (the shift's component toward `start` is not
    /// negative: with the partner beyond the goal, the goal never comes nearer to them);
    /// rings a map cell apart, 16 headings each, the one nearest the way back to `start`
    /// first. `None` when the goal is free or none is found (the planner then says
    /// `GoalInCollision`).
    fn retreat(&self, map: &Costmap, start: [f64; 3], goal: [f64; 3]) -> Option<[f64; 2]> {
        if !self.planner.footprint().pose_collides(map, goal) {
            return None;
        }
        let (dx, dy) = (start[0] - goal[0], start[1] - goal[1]);
        let d = dx.hypot(dy);
        if d < 1e-9 {
            return None;
        }
        let back = dy.atan2(dx);
        let step = map.resolution();
        let mut r = step;
        while r <= self.cfg.goal_retreat {
            // 0, +-22.5, +-45, ..., +-90 degrees off the way back.
            for k in 0..9 {
                let off = (k as f64 + 1.0).div_euclid(2.0)
                    * std::f64::consts::FRAC_PI_8
                    * if k % 2 == 0 { 1.0 } else { -1.0 };
                let a = back + off;
                let shift = [r * a.cos(), r * a.sin()];
                if !self
                    .planner
                    .footprint()
                    .pose_collides(map, [goal[0] + shift[0], goal[1] + shift[1], goal[2]])
                {
                    return Some(shift);
                }
            }
            r += step;
        }
        None
    }

    /// The nearest pose within `start_escape` of `start` where the footprint with the escape
    /// padding is free: rings a map cell apart, 16 directions each, the heading kept. `None`
    /// when none is.
    fn escape(&self, map: &Costmap, start: [f64; 3]) -> Option<[f64; 3]> {
        let planner = self.escape_planner.as_ref().unwrap_or(&self.planner);
        let step = map.resolution();
        let mut r = step;
        while r <= self.cfg.start_escape {
            for k in 0..16 {
                let (s, c) = (k as f64 * std::f64::consts::FRAC_PI_8).sin_cos();
                let p = [start[0] + r * c, start[1] + r * s, start[2]];
                if !planner.footprint().pose_collides(map, p) {
                    return Some(p);
                }
            }
            r += step;
        }
        None
    }

    /// One step (10 Hz).
    pub fn step(&mut self, input: &ReplanInput) -> ReplanStatus {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !(input.now.is_finite() && finite(&input.base_pose) && finite(&input.ee_pose) && finite(&input.ee_goal)) {
            return ReplanStatus::BadInput;
        }
        let goal_moved = self.active_goal.is_none_or(|g| {
            let turn = (g[5] - input.ee_goal[5] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            (g[0] - input.ee_goal[0]).hypot(g[1] - input.ee_goal[1]) > self.cfg.goal_change
                || turn.abs() > self.cfg.goal_turn
        });
        let blocked = self.blocked(input.now, input.base_t_ee, input.map);
        // Start from the current desired state, else from where the robot is.
        let diverged = self.planned_base(input.now).is_some_and(|(p, _)| {
            (p[0] - input.base_pose[0]).hypot(p[1] - input.base_pose[1]) > self.cfg.max_deviation
        });
        let desired = self
            .active
            .as_ref()
            .and_then(|t| t.sample(input.now))
            .filter(|s| !s.finished && !diverged);
        let start_ee = desired.map_or(input.ee_pose, |s| s.position);
        let start_base = {
            let e = Isometry3::from_parts(
                nalgebra::Translation3::new(start_ee[0], start_ee[1], start_ee[2]),
                nalgebra::UnitQuaternion::from_euler_angles(start_ee[3], start_ee[4], start_ee[5]),
            ) * input.base_t_ee.inverse();
            let x = e.rotation * nalgebra::Vector3::x();
            [e.translation.x, e.translation.y, x.y.atan2(x.x)]
        };
        let mut goal = base_goal(&input.ee_goal, input.base_t_ee);
        let mut ee_goal = input.ee_goal;
        if let Some(shift) = self.retreat(input.map, start_base, goal) {
            goal[0] += shift[0];
            goal[1] += shift[1];
            ee_goal[0] += shift[0];
            ee_goal[1] += shift[1];
        }
        let mut result = self.planner.plan(input.map, start_base, goal, &mut self.path);
        if let (PlanResult::StartInCollision, Some(escape)) = (result, self.escape_planner.as_mut()) {
            result = escape.plan(input.map, start_base, goal, &mut self.path);
        }
        if result == PlanResult::StartInCollision {
            if let Some(free) = self.escape(input.map, start_base) {
                let planner = self.escape_planner.as_mut().unwrap_or(&mut self.planner);
                result = planner.plan(input.map, free, goal, &mut self.path);
            }
        }
        let PlanResult::Found { length, .. } = result else {
            return ReplanStatus::Failed(result);
        };
        let reason = if self.active.is_none() {
            Some(ReplaceReason::First)
        } else if goal_moved {
            Some(ReplaceReason::NewGoal)
        } else if diverged {
            Some(ReplaceReason::Diverged)
        } else if blocked {
            Some(ReplaceReason::Blocked)
        } else if input.now - self.last_replace >= self.cfg.replace_period
            && length < self.remaining_length(input.now) * (1.0 - self.cfg.hysteresis)
        {
            Some(ReplaceReason::Better)
        } else {
            None
        };
        let Some(reason) = reason else {
            return ReplanStatus::Kept;
        };
        // Waypoints every `waypoint_spacing` along the path, at most MAX_SEGMENTS of them.
        self.base_path.clear();
        let spacing = self.cfg.waypoint_spacing.max(length / (MAX_SEGMENTS - 2) as f64);
        let mut since = 0.0;
        self.base_path.push(self.path[0]);
        for k in 1..self.path.len() - 1 {
            since += (self.path[k][0] - self.path[k - 1][0]).hypot(self.path[k][1] - self.path[k - 1][1]);
            if since >= spacing && self.base_path.len() < MAX_SEGMENTS - 1 {
                self.base_path.push(self.path[k]);
                since = 0.0;
            }
        }
        self.base_path.push(self.path[self.path.len() - 1]);
        if let Some(p) = input.look_at.filter(|p| p.iter().all(|v| v.is_finite())) {
            let last = self.base_path.len() - 1;
            for b in &mut self.base_path[1..last] {
                let facing = [b[0], b[1], (p[1] - b[1]).atan2(p[0] - b[0])];
                if !self.planner.footprint().pose_collides(input.map, facing) {
                    *b = facing;
                }
            }
        }
        ee_waypoints(
            &self.base_path,
            input.base_t_ee,
            &start_ee,
            &ee_goal,
            &mut self.waypoints,
        );
        // The base goal maps back onto the EE goal: drop the duplicate.
        let n = self.waypoints.len();
        if n >= 2 {
            let (a, b) = (self.waypoints[n - 2], self.waypoints[n - 1]);
            if (a[0] - b[0]).hypot(a[1] - b[1]) < 0.05 {
                self.waypoints.remove(n - 2);
            }
        }
        self.waypoints[0] = start_ee;
        let mut boundary = Boundary::default();
        if let Some(s) = desired {
            boundary.v0 = s.velocity;
            boundary.a0 = s.acceleration;
        }
        let mut t = Trajectory::default();
        self.seed = self.seed.wrapping_add(1);
        if let Err(_e) = allocate(&self.waypoints, &boundary, &self.timing, self.seed, &mut t) {
            return ReplanStatus::Failed(PlanResult::NoPath);
        }
        t.start_time = input.now;
        self.active = Some(t);
        self.active_goal = Some(input.ee_goal);
        self.active_base_t_ee = *input.base_t_ee;
        self.last_replace = input.now;
        ReplanStatus::Replaced(reason)
    }
}
