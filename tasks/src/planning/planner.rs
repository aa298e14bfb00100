//! The base's SE(2) planner: an A* over (x, y, yaw) on a coarse lattice of the costmap, with
//! the omnidirectional base's motion primitives (a step in any of 8 directions, turning by
//! one yaw bin or not while stepping, or turning in place), the robot's true rectangular
//! footprint checked at every state, and a bounded number of expansions.
//!
//! The heuristic is the 2D relaxation's cost-to-goal ([`Heuristic2d`]), plus the least cost of
//! the turning still needed to bring the yaw within the goal's tolerance: a step's cost is its
//! length's plus its turn's, so the sum stays admissible. Without it the search learnt of the
//! goal's yaw only on arriving, and expanded three times as many states. A state is queued on
//! a lower bound of it, and given the exact value when it comes out of the queue (and queued
//! again if that raised its priority): the states the search only queues, behind the start
//! or off to the side, cost the heuristic nothing.
//!
//! Footprint checks ([`Footprint`]): a lattice state is checked when it first comes out of the
//! queue, not when queued: most queued states never come out. The checks are exact, against
//! the obstacles as they are; so is the check of the path found, which covers the motions
//! between its states too (see [`Planner::plan`]).

use crate::planning::costmap::Costmap;
use crate::planning::footprint::{Footprint, SUMMIT_FOOTPRINT};
use crate::planning::heuristic::Heuristic2d;
use serde::Deserialize;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::f64::consts::PI;

/// The eight lattice neighbours of a cell (the heuristic's moves too).
pub(crate) const NEIGHBOURS: [(i64, i64); 8] = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)];

/// The planner's parameters (`[planning.planner]`); a key left out takes its default.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Footprint length and width (m), centred on the base frame.
    pub footprint: [f64; 2],
    /// Added around the footprint for the collision check (m); the inflation cost already
    /// keeps paths away from obstacles where there is room.
    pub padding: f64,
    /// Yaw bins of the lattice.
    pub yaw_bins: usize,
    /// Lattice step, in costmap cells.
    pub step_cells: usize,
    /// Expansions before giving up. The default bounds a failing replan to about 20 ms here;
    /// the hardest plan that succeeded in the benchmark and the follow-me runs took 22,491.
    pub max_expansions: usize,
    /// Weight of the inflation cost: a step costs `length (1 + w cost / 252)`; a negative
    /// weight counts as 0.
    pub cost_weight: f64,
    /// Cost of turning, in metres per radian.
    pub rotation_cost: f64,
    /// Weight on the heuristic (1: optimal A*; above 1: weighted A*, a path at most this
    /// many times the optimal cost, found with far fewer expansions).
    pub heuristic_weight: f64,
    /// The goal is reached within this distance (m) ...
    pub goal_tolerance: f64,
    /// ... and this yaw (rad).
    pub goal_yaw_tolerance: f64,
}

impl Default for PlannerConfig {
    /// What the robot plans with: the Summit-XL Steel's footprint as the sim models it (0.6 x
    /// 0.55 m) with a 0.1 m padding (the whole-body controller tracks the end effector, and the
    /// base follows the plan within a few centimetres), and a turning cost of 1 m per rad (the
    /// base keeps its heading unless the way needs a turn, so the spline does not wobble).
    fn default() -> Self {
        Self {
            padding: 0.1,
            rotation_cost: 1.0,
            ..Self::unpadded()
        }
    }
}

impl PlannerConfig {
    /// The footprint unpadded and a light turning cost (0.2 m per rad): the planner benchmark's
    /// parameters, and its tests'.
    pub fn unpadded() -> Self {
        Self {
            footprint: SUMMIT_FOOTPRINT,
            padding: 0.0,
            yaw_bins: 16,
            step_cells: 2,
            max_expansions: 40_000,
            cost_weight: 0.5,
            rotation_cost: 0.2,
            heuristic_weight: 1.3,
            goal_tolerance: 0.15,
            goal_yaw_tolerance: 0.4,
        }
    }
}

/// How a plan ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlanResult {
    /// A path, its length (m), its smallest footprint clearance (m) and the expansions used.
    Found {
        /// Path length in the plane (m).
        length: f64,
        /// Smallest distance from the padded footprint to an obstacle along the path, the
        /// motions between its poses included (m): never above the true one, at most a few
        /// millimetres below it, and read as [`REACH`](crate::planning::exact::REACH) where
        /// it is larger than that (infinite on a map without obstacles).
        min_clearance: f64,
        /// Expansions used.
        expansions: usize,
    },
    /// The map is not of the size and resolution the planner was made for.
    WrongMap,
    /// A start or goal coordinate is not finite.
    NonFinite,
    /// The start is off the map.
    StartOffMap,
    /// The goal is off the map.
    GoalOffMap,
    /// The footprint collides at the start.
    StartInCollision,
    /// The footprint collides at the goal, at every yaw within the tolerance.
    GoalInCollision,
    /// No path exists (the goal is not reachable even by the inscribed circle).
    NoPath,
    /// The budget ran out.
    BudgetExhausted {
        /// Expansions used.
        expansions: usize,
    },
}

impl PlanResult {
    /// A short code for reports.
    pub fn code(&self) -> &'static str {
        match self {
            PlanResult::Found { .. } => "found",
            PlanResult::WrongMap => "wrong_map",
            PlanResult::NonFinite => "non_finite",
            PlanResult::StartOffMap => "start_off_map",
            PlanResult::GoalOffMap => "goal_off_map",
            PlanResult::StartInCollision => "start_in_collision",
            PlanResult::GoalInCollision => "goal_in_collision",
            PlanResult::NoPath => "no_path",
            PlanResult::BudgetExhausted { .. } => "budget_exhausted",
        }
    }
}

/// A state's flags: its cost and parent are set (otherwise the cost is infinite), it is
/// expanded, its footprint was checked, and the check found a collision.
const SEEN: u8 = 1;
const CLOSED: u8 = 2;
const CHECKED: u8 = 4;
const BLOCKED: u8 = 8;

/// The [`Planner::path_states`] entry of the exact goal appended to a path.
const GOAL: u32 = u32::MAX;
/// Searches of one plan at the most: a path whose exact check finds a motion touching an
/// obstacle is searched again without that motion.
const MAX_ROUNDS: usize = 16;

/// The planner and its preallocated search state, for one map size.
pub struct Planner {
    cfg: PlannerConfig,
    /// The size and resolution of the maps it plans on.
    map_size: (usize, usize),
    resolution: f64,
    cw: usize,
    ch: usize,
    step: f64,
    /// The footprint, padded, per yaw bin.
    footprint: Footprint,
    /// The search's states, (cell, yaw bin) with the bin innermost: their flags (a byte each,
    /// so that the whole lattice's stay in cache), and their cost and parent, read only where
    /// the flags say they are set.
    flags: Vec<u8>,
    /// Cost from the start and the state reached from, side by side (one cache line to write).
    reached: Vec<(f32, u32)>,
    heuristic: Heuristic2d,
    /// A step's cost factor, `1 + cost_weight cost / 252`, by the cost of the cell it enters.
    inflation: [f64; 256],
    /// The open states, keyed by their priority's bits above their index.
    heap: BinaryHeap<Reverse<u64>>,
    touched: Vec<u32>,
    /// The lattice state of each pose of the last path found ([`GOAL`] for the exact goal).
    path_states: Vec<u32>,
    /// Motions between two lattice states (from, to) that the exact check of a path found
    /// touching an obstacle: the search of the same plan does not take them again.
    forbidden: Vec<(u32, u32)>,
    /// Per yaw bin, for the current goal, [`Planner::least_turning_cost`].
    turn_left: Vec<f32>,
}

/// A queue entry: a non-negative priority's bits above the state's index, so that entries
/// order as (priority, index) pairs in one integer comparison.
#[inline]
fn queue_key(priority: f32, state: u32) -> u64 {
    (u64::from(priority.to_bits()) << 32) | u64::from(state)
}

fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(2.0 * PI);
    if d > PI {
        2.0 * PI - d
    } else {
        d
    }
}

impl Planner {
    /// A planner for maps of `map`'s size and resolution.
    pub fn new(cfg: PlannerConfig, map: &Costmap) -> Self {
        let (w, h) = map.size();
        let s = cfg.step_cells.max(1);
        let (cw, ch) = (w.div_ceil(s), h.div_ceil(s));
        let bins = cfg.yaw_bins.max(1);
        let n = cw * ch * bins;
        let res = map.resolution();
        let inflation = std::array::from_fn(|c| 1.0 + cfg.cost_weight.max(0.0) * c as f64 / 252.0);
        Self {
            cfg,
            map_size: map.size(),
            resolution: res,
            cw,
            ch,
            step: s as f64 * res,
            footprint: Footprint::new(cfg.footprint, cfg.padding, bins, map),
            flags: vec![0; n],
            reached: vec![(f32::INFINITY, u32::MAX); n],
            heuristic: Heuristic2d::new(cw, ch, s, s as f64 * res, &inflation),
            inflation,
            heap: BinaryHeap::with_capacity(cfg.max_expansions * 4),
            touched: Vec::with_capacity(cfg.max_expansions * 8),
            path_states: Vec::with_capacity(1024),
            forbidden: Vec::with_capacity(MAX_ROUNDS),
            turn_left: vec![0.0; bins],
        }
    }

    /// The parameters.
    pub fn config(&self) -> &PlannerConfig {
        &self.cfg
    }

    /// The footprint it checks states with (padded).
    pub fn footprint(&self) -> &Footprint {
        &self.footprint
    }

    fn yaw_of(&self, b: usize) -> f64 {
        b as f64 * 2.0 * PI / self.cfg.yaw_bins as f64
    }

    fn bin_of(&self, yaw: f64) -> usize {
        let bins = self.cfg.yaw_bins as f64;
        ((yaw.rem_euclid(2.0 * PI) / (2.0 * PI) * bins).round() as usize) % self.cfg.yaw_bins
    }

    /// A search state's lattice cell and yaw bin (states are indexed with the bin innermost).
    #[inline]
    fn state_of(&self, i: usize) -> ((usize, usize), usize) {
        let bins = self.cfg.yaw_bins;
        let cell = i / bins;
        ((cell % self.cw, cell / self.cw), i % bins)
    }

    /// The costmap cell a lattice point sits on.
    #[inline]
    fn lattice_map_cell(&self, map: &Costmap, cx: usize, cy: usize) -> (usize, usize) {
        let s = self.cfg.step_cells.max(1);
        let (w, h) = map.size();
        ((cx * s).min(w - 1), (cy * s).min(h - 1))
    }

    fn lattice_center(&self, map: &Costmap, cx: usize, cy: usize) -> [f64; 2] {
        let (ix, iy) = self.lattice_map_cell(map, cx, cy);
        map.center(ix, iy)
    }

    /// A lower bound on the cost of the turning that yaw bin `b` still needs to come within the
    /// goal's yaw tolerance of `goal_yaw` (m): the rotation cost of the angle left beyond the
    /// tolerance. Turning costs add to a step's length cost, so this adds to the 2D heuristic.
    fn least_turning_cost(&self, b: usize, goal_yaw: f64) -> f32 {
        let left = angle_diff(self.yaw_of(b), goal_yaw) - self.cfg.goal_yaw_tolerance;
        (self.cfg.rotation_cost * left.max(0.0)) as f32
    }

    fn lattice_cell(&self, map: &Costmap, p: [f64; 2]) -> Option<(usize, usize)> {
        let (ix, iy) = map.cell(p)?;
        let s = self.cfg.step_cells.max(1);
        Some((((ix + s / 2) / s).min(self.cw - 1), ((iy + s / 2) / s).min(self.ch - 1)))
    }

    /// The heuristic's cost-to-goal at `p` for the last plan's goal (m; infinite where the
    /// inscribed circle cannot reach the goal), for diagnostics.
    pub fn heuristic_at(&mut self, map: &Costmap, p: [f64; 2]) -> f64 {
        match self.lattice_cell(map, p) {
            Some(c) => f64::from(self.heuristic.exact(c)),
            None => f64::INFINITY,
        }
    }

    /// Plans from `start` to `goal` (x, y, yaw in the world) on `map`; the path's poses go
    /// to `path` (cleared first), the exact goal last. The padded footprint touches no obstacle
    /// at any pose of the path nor on the motions between them (straight, the yaw turning
    /// evenly), under the exact test of [`ExactClearance`](crate::planning::exact): a path
    /// whose check finds a motion touching one is searched again without that motion, within
    /// the same budget of expansions. The clearance reported is that exact check's.
    pub fn plan(&mut self, map: &Costmap, start: [f64; 3], goal: [f64; 3], path: &mut Vec<[f64; 3]>) -> PlanResult {
        path.clear();
        if map.size() != self.map_size || map.resolution() != self.resolution {
            return PlanResult::WrongMap;
        }
        if !start.iter().chain(goal.iter()).all(|v| v.is_finite()) {
            return PlanResult::NonFinite;
        }
        let Some(s_cell) = self.lattice_cell(map, [start[0], start[1]]) else {
            return PlanResult::StartOffMap;
        };
        let Some(g_cell) = self.lattice_cell(map, [goal[0], goal[1]]) else {
            return PlanResult::GoalOffMap;
        };
        if self.footprint.pose_collides(map, start) {
            return PlanResult::StartInCollision;
        }
        let bins = self.cfg.yaw_bins;
        let goal_ok = (0..bins)
            .filter(|b| angle_diff(self.yaw_of(*b), goal[2]) <= self.cfg.goal_yaw_tolerance.max(PI / bins as f64))
            .any(|b| !self.footprint.collides(map, [goal[0], goal[1]], b));
        if !goal_ok {
            return PlanResult::GoalInCollision;
        }
        self.heuristic.start(map, g_cell, s_cell);
        if !self.heuristic.exact(s_cell).is_finite() {
            return PlanResult::NoPath;
        }
        // Reset only what the last plan touched.
        for &i in &self.touched {
            self.flags[i as usize] = 0;
        }
        self.touched.clear();
        self.forbidden.clear();
        let start_i = ((s_cell.1 * self.cw + s_cell.0) * bins + self.bin_of(start[2])) as u32;
        let mut expansions = 0;
        for _ in 0..MAX_ROUNDS {
            let end = match self.search(map, start, goal, start_i, &mut expansions) {
                Ok(end) => end,
                Err(result) => return result,
            };
            self.trace(map, start, goal, start_i, end, path);
            match self.footprint.path_clearance(map, path) {
                Ok(min_clearance) => {
                    let length = path
                        .windows(2)
                        .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
                        .sum();
                    return PlanResult::Found {
                        length,
                        min_clearance,
                        expansions,
                    };
                }
                Err(k) => {
                    path.clear();
                    let (from, Some(&to)) = (self.path_states[k], self.path_states.get(k + 1)) else {
                        // A path of the start alone, which its exact check finds touching.
                        return PlanResult::StartInCollision;
                    };
                    self.forbidden.push((from, to));
                    // The states stay checked; the search starts over.
                    for &i in &self.touched {
                        self.flags[i as usize] &= CHECKED | BLOCKED;
                    }
                }
            }
        }
        PlanResult::BudgetExhausted { expansions }
    }

    /// One A* search from `start_i` toward `goal`, counting its expansions into `expansions`:
    /// the state it reached the goal at, or how it ended.
    fn search(
        &mut self,
        map: &Costmap,
        start: [f64; 3],
        goal: [f64; 3],
        start_i: u32,
        expansions: &mut usize,
    ) -> Result<usize, PlanResult> {
        let bins = self.cfg.yaw_bins;
        self.heap.clear();
        let cw = self.cw;
        let index = move |cx: usize, cy: usize, b: usize| ((cy * cw + cx) * bins + b) as u32;
        // The start's exact pose was checked; its lattice state is not checked again.
        if self.flags[start_i as usize] == 0 {
            self.touched.push(start_i);
        }
        self.flags[start_i as usize] = SEEN | CHECKED;
        self.reached[start_i as usize] = (0.0, start_i);
        let eps = self.cfg.heuristic_weight.max(1.0) as f32;
        // The heuristic's second term, by yaw bin.
        for b in 0..bins {
            self.turn_left[b] = self.least_turning_cost(b, goal[2]);
        }
        let s_cell = self.state_of(start_i as usize).0;
        let h0 = (self.heuristic.exact(s_cell) + self.turn_left[self.bin_of(start[2])]) * eps;
        self.heap.push(Reverse(queue_key(h0, start_i)));
        // The moves: staying in the cell (a turn on the spot), then the eight neighbours.
        let moves: [(i64, i64, f64); 9] = std::array::from_fn(|k| {
            let (dx, dy) = if k == 0 { (0, 0) } else { NEIGHBOURS[k - 1] };
            (dx, dy, self.step * ((dx * dx + dy * dy) as f64).sqrt())
        });
        let turn_cost = self.cfg.rotation_cost * 2.0 * PI / bins as f64;
        let goal_tolerance_squared = self.cfg.goal_tolerance.powi(2);
        while let Some(Reverse(key)) = self.heap.pop() {
            let (queued, i) = (f32::from_bits((key >> 32) as u32), key as u32);
            let iu = i as usize;
            if self.flags[iu] & CLOSED != 0 {
                continue;
            }
            let ((cx, cy), b) = self.state_of(iu);
            // A state's footprint is checked when it first comes out of the queue: most queued
            // states never do.
            if self.flags[iu] & CHECKED == 0 {
                let (mx, my) = self.lattice_map_cell(map, cx, cy);
                let blocked = self.footprint.cell_collides(map, mx, my, b);
                self.flags[iu] |= CHECKED | if blocked { BLOCKED } else { 0 };
            }
            if self.flags[iu] & BLOCKED != 0 {
                continue;
            }
            // A state queued on a lower bound of its heuristic gets the exact value now, and
            // goes back in the queue if that raised its priority.
            let f = self.reached[iu].0 + (self.heuristic.exact((cx, cy)) + self.turn_left[b]) * eps;
            if !f.is_finite() {
                self.flags[iu] |= CLOSED;
                continue;
            }
            if f > queued {
                self.heap.push(Reverse(queue_key(f, i)));
                continue;
            }
            self.flags[iu] |= CLOSED;
            *expansions += 1;
            let p = self.lattice_center(map, cx, cy);
            if (p[0] - goal[0]).powi(2) + (p[1] - goal[1]).powi(2) <= goal_tolerance_squared
                && angle_diff(self.yaw_of(b), goal[2]) <= self.cfg.goal_yaw_tolerance
            {
                return Ok(iu);
            }
            if *expansions >= self.cfg.max_expansions {
                return Err(PlanResult::BudgetExhausted {
                    expansions: *expansions,
                });
            }
            let g0 = self.reached[iu].0;
            for (k, &(dx, dy, dist)) in moves.iter().enumerate() {
                let (nx, ny) = (cx as i64 + dx, cy as i64 + dy);
                if nx < 0 || ny < 0 || nx >= self.cw as i64 || ny >= self.ch as i64 {
                    continue;
                }
                let (ux, uy) = (nx as usize, ny as usize);
                let (h, cost) = self.heuristic.bound_and_cost((ux, uy));
                if !h.is_finite() {
                    continue;
                }
                let inflation = self.inflation[usize::from(cost)];
                let base = index(ux, uy, 0) as usize;
                // Turning one bin either way, or (not on the spot) keeping the heading.
                for turn in [-1i64, 0, 1] {
                    if k == 0 && turn == 0 {
                        continue;
                    }
                    let nb = match turn {
                        -1 if b == 0 => bins - 1,
                        -1 => b - 1,
                        1 if b + 1 == bins => 0,
                        1 => b + 1,
                        _ => b,
                    };
                    let j = base + nb;
                    let flags = self.flags[j];
                    if flags & (CLOSED | BLOCKED) != 0
                        || !self.forbidden.is_empty() && self.forbidden.contains(&(i, j as u32))
                    {
                        continue;
                    }
                    let rotation = if turn == 0 { 0.0 } else { turn_cost };
                    let step_cost = dist * inflation + rotation;
                    let ng = g0 + step_cost as f32;
                    if flags & SEEN == 0 || ng < self.reached[j].0 {
                        if flags == 0 {
                            self.touched.push(j as u32);
                        }
                        self.flags[j] = flags | SEEN;
                        self.reached[j] = (ng, i);
                        self.heap
                            .push(Reverse(queue_key(ng + (h + self.turn_left[nb]) * eps, j as u32)));
                    }
                }
            }
        }
        Err(PlanResult::NoPath)
    }

    /// The path the search reached `end` by, from the exact `start` to the exact `goal` where
    /// the footprint is free there and on the way there from the last state (at the goal's
    /// yaw, or else at the last state's; otherwise the path ends on that state, within the
    /// goal's tolerance), into `path`, and each pose's lattice state into `path_states`.
    fn trace(
        &mut self,
        map: &Costmap,
        start: [f64; 3],
        goal: [f64; 3],
        start_i: u32,
        end: usize,
        path: &mut Vec<[f64; 3]>,
    ) {
        path.clear();
        self.path_states.clear();
        let mut i = end;
        loop {
            let ((cx, cy), b) = self.state_of(i);
            let p = self.lattice_center(map, cx, cy);
            path.push([p[0], p[1], self.yaw_of(b)]);
            self.path_states.push(i as u32);
            if i == start_i as usize {
                break;
            }
            i = self.reached[i].1 as usize;
        }
        path.reverse();
        self.path_states.reverse();
        path[0] = start;
        // Unwrap the yaws so consecutive poses differ by less than pi: the motions' checks
        // turn the yaw evenly from one pose to the next.
        let unwrapped = |from: f64, yaw: f64| from + (yaw - from + PI).rem_euclid(2.0 * PI) - PI;
        for k in 1..path.len() {
            path[k][2] = unwrapped(path[k - 1][2], path[k][2]);
        }
        let last = path[path.len() - 1];
        let goal = [goal[0], goal[1], unwrapped(last[2], goal[2])];
        if let Some(end) = [goal, [goal[0], goal[1], last[2]]].into_iter().find(|end| {
            !self.footprint.pose_collides(map, *end) && self.footprint.path_clearance(map, &[last, *end]).is_ok()
        }) {
            path.push(end);
            self.path_states.push(GOAL);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::costmap::CostmapConfig;

    /// The turning term against the lattice's own cheapest turning, found by brute force:
    /// from each bin, the fewest one-bin turns to any bin the goal test accepts, each at the
    /// planner's turn cost. The term must never exceed it, and stay within one turn of it.
    #[test]
    fn the_turning_term_never_overestimates_the_lattices_cheapest_turning() {
        let map = Costmap::new(CostmapConfig::default(), [0.0, 0.0], [2.0, 2.0]);
        let mut rng = moca_testkit::SplitMix64(5);
        for bins in [8, 16, 36] {
            let cfg = PlannerConfig {
                yaw_bins: bins,
                ..PlannerConfig::unpadded()
            };
            let planner = Planner::new(cfg, &map);
            let turn_cost = cfg.rotation_cost * 2.0 * PI / bins as f64;
            for _ in 0..200 {
                let goal_yaw = rng.uniform(-4.0 * PI, 4.0 * PI);
                let accepted: Vec<usize> = (0..bins)
                    .filter(|&g| angle_diff(planner.yaw_of(g), goal_yaw) <= cfg.goal_yaw_tolerance)
                    .collect();
                for b in 0..bins {
                    let fewest = accepted
                        .iter()
                        .map(|&g| {
                            let d = b.abs_diff(g);
                            d.min(bins - d)
                        })
                        .min();
                    let Some(fewest) = fewest else { continue };
                    let cheapest = fewest as f64 * turn_cost;
                    let term = f64::from(planner.least_turning_cost(b, goal_yaw));
                    assert!(
                        term <= cheapest + 1e-6,
                        "{bins} bins, bin {b}, goal {goal_yaw}: {term} > {cheapest}"
                    );
                    assert!(
                        term >= cheapest - turn_cost - 1e-6,
                        "{bins} bins, bin {b}, goal {goal_yaw}: {term} far below {cheapest}"
                    );
                }
            }
        }
    }
}
