//! The base's SE(2) planner: an A* over (x, y, yaw) on a coarse lattice of the costmap, with
//! the omnidirectional base's motion primitives (a step in any of 8 directions, turning by
//! one yaw bin or not while stepping, or turning in place), the robot's true rectangular
//! footprint checked at every state, and a bounded number of expansions.
//!
//! The heuristic is the cost-to-goal of the 2D relaxation on the cells where the footprint's
//! inscribed circle fits (a reverse-resumable A* from the goal, computed lazily, with the
//! search's own step costs, inflation included): it never overestimates (the footprint always covers its
//! inscribed circle, and turning only adds cost), it is tight where yaw does not matter, and
//! it is infinite behind a gap narrower than the footprint's width, so the search does not
//! spend its budget trying to squeeze through one.
//!
//! Footprint checks: a state is free when the obstacle distance at its centre exceeds the
//! footprint's circumscribed radius, blocked when it is below the inscribed radius, and
//! otherwise decided by the rotated rectangle's boundary, sampled every half cell.

use crate::planning::costmap::{Costmap, INSCRIBED};
use serde::Deserialize;
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::f64::consts::PI;

/// The Summit-XL Steel's footprint as the sim models it: length, width (m).
pub const SUMMIT_FOOTPRINT: [f64; 2] = [0.6, 0.55];

/// The eight lattice neighbours of a cell.
const NEIGHBOURS: [(i64, i64); 8] = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)];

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
    /// Expansions before giving up.
    pub max_expansions: usize,
    /// Weight of the inflation cost: a step costs `length (1 + w cost / 252)`.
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
    /// The Summit-XL Steel's footprint as the sim models it (0.6 x 0.55 m).
    fn default() -> Self {
        Self {
            footprint: SUMMIT_FOOTPRINT,
            padding: 0.0,
            yaw_bins: 16,
            step_cells: 2,
            max_expansions: 150_000,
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
        /// Smallest distance from the footprint to an obstacle along the path (m).
        min_clearance: f64,
        /// Expansions used.
        expansions: usize,
    },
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

const UNKNOWN: u8 = 0;
const FREE: u8 = 1;
const BLOCKED: u8 = 2;

/// The planner and its preallocated search state, for one map size.
pub struct Planner {
    cfg: PlannerConfig,
    cw: usize,
    ch: usize,
    step: f64,
    /// Boundary samples of the footprint per yaw bin, in the base frame (m).
    boundary: Vec<Vec<[f64; 2]>>,
    inscribed: f64,
    circumscribed: f64,
    half_length: f64,
    half_width: f64,
    g: Vec<f32>,
    parent: Vec<u32>,
    closed: Vec<bool>,
    collision: Vec<u8>,
    heuristic: Vec<f32>,
    settled: Vec<bool>,
    rev_target: (usize, usize),
    rev_touched: Vec<u32>,
    heap: BinaryHeap<Reverse<(u32, u32)>>,
    dijkstra: BinaryHeap<Reverse<(u32, u32)>>,
    touched: Vec<u32>,
}

/// Whether `f` holds at any of the points `spacing` apart along the boundary of a rectangle
/// of half sizes `hl` x `hw` at pose `p` (world x, y, yaw).
pub fn any_boundary_point(hl: f64, hw: f64, p: [f64; 3], spacing: f64, mut f: impl FnMut([f64; 2]) -> bool) -> bool {
    let (sn, cs) = p[2].sin_cos();
    [
        (-hl, -hw, hl, -hw),
        (hl, -hw, hl, hw),
        (hl, hw, -hl, hw),
        (-hl, hw, -hl, -hw),
    ]
    .iter()
    .any(|&(x0, y0, x1, y1)| {
        let k = (f64::hypot(x1 - x0, y1 - y0) / spacing).ceil() as usize;
        (0..k).any(|i| {
            let t = i as f64 / k as f64;
            let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
            f([p[0] + cs * x - sn * y, p[1] + sn * x + cs * y])
        })
    })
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
        // The boundary is sampled 1 mm inside the footprint, so that an edge lying exactly on
        // a cell border does not flip with rounding.
        let (hl, hw) = (
            cfg.footprint[0] / 2.0 + cfg.padding - 1e-3,
            cfg.footprint[1] / 2.0 + cfg.padding - 1e-3,
        );
        let boundary = (0..bins)
            .map(|b| {
                let yaw = b as f64 * 2.0 * PI / bins as f64;
                let (sn, cs) = yaw.sin_cos();
                let mut pts = Vec::new();
                let spacing = res / 2.0;
                for (x0, y0, x1, y1) in [
                    (-hl, -hw, hl, -hw),
                    (hl, -hw, hl, hw),
                    (hl, hw, -hl, hw),
                    (-hl, hw, -hl, -hw),
                ] {
                    let len = f64::hypot(x1 - x0, y1 - y0);
                    let k = (len / spacing).ceil() as usize;
                    for i in 0..k {
                        let t = i as f64 / k as f64;
                        let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
                        pts.push([cs * x - sn * y, sn * x + cs * y]);
                    }
                }
                pts
            })
            .collect();
        Self {
            cfg,
            cw,
            ch,
            step: s as f64 * res,
            boundary,
            inscribed: hw.min(hl),
            circumscribed: hl.hypot(hw),
            half_length: hl,
            half_width: hw,
            g: vec![f32::INFINITY; n],
            parent: vec![u32::MAX; n],
            closed: vec![false; n],
            collision: vec![UNKNOWN; n],
            heuristic: vec![f32::INFINITY; cw * ch],
            settled: vec![false; cw * ch],
            rev_target: (0, 0),
            rev_touched: Vec::with_capacity(cw * ch),
            heap: BinaryHeap::with_capacity(cfg.max_expansions * 4),
            dijkstra: BinaryHeap::with_capacity(cw * ch),
            touched: Vec::with_capacity(cfg.max_expansions * 8),
        }
    }

    /// The parameters.
    pub fn config(&self) -> &PlannerConfig {
        &self.cfg
    }

    fn yaw_of(&self, b: usize) -> f64 {
        b as f64 * 2.0 * PI / self.cfg.yaw_bins as f64
    }

    fn bin_of(&self, yaw: f64) -> usize {
        let bins = self.cfg.yaw_bins as f64;
        ((yaw.rem_euclid(2.0 * PI) / (2.0 * PI) * bins).round() as usize) % self.cfg.yaw_bins
    }

    fn lattice_center(&self, map: &Costmap, cx: usize, cy: usize) -> [f64; 2] {
        let s = self.cfg.step_cells.max(1);
        let (w, h) = map.size();
        map.center((cx * s).min(w - 1), (cy * s).min(h - 1))
    }

    /// Whether the footprint at `p` with yaw bin `b` collides.
    pub fn footprint_collides(&self, map: &Costmap, p: [f64; 2], b: usize) -> bool {
        let Some((ix, iy)) = map.cell(p) else { return true };
        let d = map.obstacle_distance(ix, iy);
        // The costmap's distance is a chamfer distance, up to 8 % over the Euclidean one.
        if d > (self.circumscribed + map.resolution()) * 1.09 {
            return false;
        }
        if map.lethal(ix, iy) || d < self.inscribed - map.resolution() {
            return true;
        }
        self.boundary[b]
            .iter()
            .any(|o| match map.cell([p[0] + o[0], p[1] + o[1]]) {
                Some((x, y)) => map.lethal(x, y),
                None => true,
            })
    }

    /// The footprint's boundary at the exact pose `p`, sampled every half cell, passed to `f`
    /// until it returns true; whether it did.
    fn any_boundary_point(&self, map: &Costmap, p: [f64; 3], f: impl FnMut([f64; 2]) -> bool) -> bool {
        any_boundary_point(self.half_length, self.half_width, p, map.resolution() / 2.0, f)
    }

    /// Whether the footprint at the exact pose `p` (x, y, yaw) collides: the start and the
    /// goal, which need not sit on a yaw bin.
    pub fn pose_collides(&self, map: &Costmap, p: [f64; 3]) -> bool {
        let Some((ix, iy)) = map.cell([p[0], p[1]]) else {
            return true;
        };
        let d = map.obstacle_distance(ix, iy);
        if d > (self.circumscribed + map.resolution()) * 1.09 {
            return false;
        }
        if map.lethal(ix, iy) || d < self.inscribed - map.resolution() {
            return true;
        }
        self.any_boundary_point(map, p, |q| map.cell(q).is_none_or(|(x, y)| map.lethal(x, y)))
    }

    /// Whether the footprint itself, without the padding, collides at the exact pose `p`:
    /// what a trajectory that is already being tracked must avoid (the padding is a margin for
    /// planning, and a plan's spline may cut into it).
    pub fn unpadded_collides(&self, map: &Costmap, p: [f64; 3]) -> bool {
        let (hl, hw) = (self.cfg.footprint[0] / 2.0 - 1e-3, self.cfg.footprint[1] / 2.0 - 1e-3);
        any_boundary_point(hl, hw, p, map.resolution() / 2.0, |q| {
            map.cell(q).is_none_or(|(ix, iy)| map.lethal(ix, iy))
        })
    }

    /// The smallest distance from the footprint at the exact pose `p` to an obstacle (m), up
    /// to the inflation radius; half a cell is taken off for the grid.
    pub fn pose_clearance(&self, map: &Costmap, p: [f64; 3]) -> f64 {
        let mut min = f64::INFINITY;
        self.any_boundary_point(map, p, |q| {
            if let Some((x, y)) = map.cell(q) {
                min = min.min(map.obstacle_distance(x, y));
            }
            false
        });
        min - map.resolution() / 2.0
    }

    fn lattice_cell(&self, map: &Costmap, p: [f64; 2]) -> Option<(usize, usize)> {
        let (ix, iy) = map.cell(p)?;
        let s = self.cfg.step_cells.max(1);
        Some((((ix + s / 2) / s).min(self.cw - 1), ((iy + s / 2) / s).min(self.ch - 1)))
    }

    /// Starts the heuristic: the cost-to-goal of the 2D relaxation (the same step costs,
    /// inflation included, yaw ignored) on the lattice cells the inscribed circle fits in,
    /// computed lazily by a reverse-resumable A* (Silver 2005): a search from the goal
    /// toward the start, resumed whenever the SE(2) search asks for a cell it has not
    /// settled yet, so that only the cells the search needs are computed.
    fn start_heuristic(&mut self, goal: (usize, usize), start: (usize, usize)) {
        for &i in &self.rev_touched {
            self.heuristic[i as usize] = f32::INFINITY;
            self.settled[i as usize] = false;
        }
        self.rev_touched.clear();
        self.dijkstra.clear();
        self.rev_target = start;
        let gi = goal.1 * self.cw + goal.0;
        self.heuristic[gi] = 0.0;
        self.rev_touched.push(gi as u32);
        let f = self.octile(goal);
        self.dijkstra.push(Reverse((f.to_bits(), gi as u32)));
    }

    /// The octile distance from a lattice cell to the reverse search's target (m).
    #[inline]
    fn octile(&self, c: (usize, usize)) -> f32 {
        let dx = (c.0 as f64 - self.rev_target.0 as f64).abs();
        let dy = (c.1 as f64 - self.rev_target.1 as f64).abs();
        (self.step * (dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy))) as f32
    }

    /// The heuristic of a lattice cell: resumes the reverse search until the cell is settled
    /// (infinite if it never is: the goal is not reachable from it).
    fn h(&mut self, map: &Costmap, cell: usize) -> f32 {
        let s = self.cfg.step_cells.max(1);
        let (w, hgt) = map.size();
        while !self.settled[cell] {
            let Some(Reverse((_, i))) = self.dijkstra.pop() else {
                return f32::INFINITY;
            };
            let i = i as usize;
            if self.settled[i] {
                continue;
            }
            self.settled[i] = true;
            let d = self.heuristic[i];
            let (x, y) = ((i % self.cw) as i64, (i / self.cw) as i64);
            let cost_at = |cx: usize, cy: usize| map.cost((cx * s).min(w - 1), (cy * s).min(hgt - 1));
            // The step into cell i costs by i's inflation (as in the search).
            let weight = 1.0 + self.cfg.cost_weight * f64::from(cost_at(x as usize, y as usize)) / 252.0;
            for (dx, dy) in NEIGHBOURS {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= self.cw as i64 || ny >= self.ch as i64 {
                    continue;
                }
                let (ux, uy) = (nx as usize, ny as usize);
                let j = uy * self.cw + ux;
                if self.settled[j] || cost_at(ux, uy) >= INSCRIBED {
                    continue;
                }
                let nd = d + (self.step * ((dx * dx + dy * dy) as f64).sqrt() * weight) as f32;
                if nd < self.heuristic[j] {
                    if !self.heuristic[j].is_finite() {
                        self.rev_touched.push(j as u32);
                    }
                    self.heuristic[j] = nd;
                    let f = nd + self.octile((ux, uy));
                    self.dijkstra.push(Reverse((f.to_bits(), j as u32)));
                }
            }
        }
        self.heuristic[cell]
    }

    /// The heuristic's cost-to-goal at `p` for the last plan's goal (m; infinite where the
    /// inscribed circle cannot reach the goal), for diagnostics.
    pub fn heuristic_at(&mut self, map: &Costmap, p: [f64; 2]) -> f64 {
        match self.lattice_cell(map, p) {
            Some((cx, cy)) => f64::from(self.h(map, cy * self.cw + cx)),
            None => f64::INFINITY,
        }
    }

    /// Plans from `start` to `goal` (x, y, yaw in the world) on `map`; the path's poses go
    /// to `path` (cleared first), the exact goal last.
    pub fn plan(&mut self, map: &Costmap, start: [f64; 3], goal: [f64; 3], path: &mut Vec<[f64; 3]>) -> PlanResult {
        path.clear();
        if !start.iter().chain(goal.iter()).all(|v| v.is_finite()) {
            return PlanResult::NonFinite;
        }
        let Some(s_cell) = self.lattice_cell(map, [start[0], start[1]]) else {
            return PlanResult::StartOffMap;
        };
        let Some(g_cell) = self.lattice_cell(map, [goal[0], goal[1]]) else {
            return PlanResult::GoalOffMap;
        };
        if self.pose_collides(map, start) {
            return PlanResult::StartInCollision;
        }
        let bins = self.cfg.yaw_bins;
        let goal_ok = (0..bins)
            .filter(|b| angle_diff(self.yaw_of(*b), goal[2]) <= self.cfg.goal_yaw_tolerance.max(PI / bins as f64))
            .any(|b| !self.footprint_collides(map, [goal[0], goal[1]], b));
        if !goal_ok {
            return PlanResult::GoalInCollision;
        }
        self.start_heuristic(g_cell, s_cell);
        if !self.h(map, s_cell.1 * self.cw + s_cell.0).is_finite() {
            return PlanResult::NoPath;
        }
        // Reset only what the last search touched.
        for &i in &self.touched {
            let i = i as usize;
            self.g[i] = f32::INFINITY;
            self.parent[i] = u32::MAX;
            self.closed[i] = false;
            self.collision[i] = UNKNOWN;
        }
        self.touched.clear();
        self.heap.clear();
        let cw = self.cw;
        let index = move |cx: usize, cy: usize, b: usize| ((cy * cw + cx) * bins + b) as u32;
        let start_i = index(s_cell.0, s_cell.1, self.bin_of(start[2]));
        self.g[start_i as usize] = 0.0;
        self.touched.push(start_i);
        let eps = self.cfg.heuristic_weight.max(1.0) as f32;
        let h0 = self.h(map, s_cell.1 * self.cw + s_cell.0) * eps;
        self.heap.push(Reverse((h0.to_bits(), start_i)));
        let mut expansions = 0;
        let mut reached = None;
        while let Some(Reverse((_, i))) = self.heap.pop() {
            let iu = i as usize;
            if self.closed[iu] {
                continue;
            }
            self.closed[iu] = true;
            expansions += 1;
            let b = iu % bins;
            let cell = iu / bins;
            let (cx, cy) = (cell % self.cw, cell / self.cw);
            let p = self.lattice_center(map, cx, cy);
            if (p[0] - goal[0]).hypot(p[1] - goal[1]) <= self.cfg.goal_tolerance
                && angle_diff(self.yaw_of(b), goal[2]) <= self.cfg.goal_yaw_tolerance
            {
                reached = Some(iu);
                break;
            }
            if expansions >= self.cfg.max_expansions {
                return PlanResult::BudgetExhausted { expansions };
            }
            let g0 = self.g[iu];
            // Staying in the cell (a turn on the spot), then the eight neighbours.
            for (dx, dy) in std::iter::once((0, 0)).chain(NEIGHBOURS) {
                let (nx, ny) = (cx as i64 + dx, cy as i64 + dy);
                if nx < 0 || ny < 0 || nx >= self.cw as i64 || ny >= self.ch as i64 {
                    continue;
                }
                let (ux, uy) = (nx as usize, ny as usize);
                let h = self.h(map, uy * self.cw + ux) * eps;
                if !h.is_finite() {
                    continue;
                }
                let dist = self.step * ((dx * dx + dy * dy) as f64).sqrt();
                let q = self.lattice_center(map, ux, uy);
                let cell_cost = map.cell(q).map_or(0.0, |(x, y)| f64::from(map.cost(x, y)));
                for turn in [-1i64, 0, 1] {
                    if dx == 0 && dy == 0 && turn == 0 {
                        continue;
                    }
                    let nb = ((b as i64 + turn).rem_euclid(bins as i64)) as usize;
                    let j = index(ux, uy, nb) as usize;
                    if self.closed[j] {
                        continue;
                    }
                    if self.collision[j] == UNKNOWN {
                        self.collision[j] = if self.footprint_collides(map, q, nb) {
                            BLOCKED
                        } else {
                            FREE
                        };
                        self.touched.push(j as u32);
                    }
                    if self.collision[j] == BLOCKED {
                        continue;
                    }
                    let step_cost = dist * (1.0 + self.cfg.cost_weight * cell_cost / 252.0)
                        + self.cfg.rotation_cost * (turn.abs() as f64) * 2.0 * PI / bins as f64;
                    let ng = g0 + step_cost as f32;
                    if ng < self.g[j] {
                        if !self.g[j].is_finite() {
                            self.touched.push(j as u32);
                        }
                        self.g[j] = ng;
                        self.parent[j] = i;
                        self.heap.push(Reverse(((ng + h).to_bits(), j as u32)));
                    }
                }
            }
        }
        let Some(end) = reached else {
            return PlanResult::NoPath;
        };
        // Walk back, then reverse in place.
        let mut i = end;
        loop {
            let b = i % bins;
            let cell = i / bins;
            let p = self.lattice_center(map, cell % self.cw, cell / self.cw);
            path.push([p[0], p[1], self.yaw_of(b)]);
            if i == start_i as usize {
                break;
            }
            i = self.parent[i] as usize;
        }
        path.reverse();
        path[0] = start;
        let last = path.len() - 1;
        let end_yaw = path[last][2];
        if !self.pose_collides(map, goal) {
            path.push(goal);
        } else if !self.pose_collides(map, [goal[0], goal[1], end_yaw]) {
            path.push([goal[0], goal[1], end_yaw]);
        }
        // Unwrap the yaws so consecutive poses differ by less than pi.
        for k in 1..path.len() {
            let d = (path[k][2] - path[k - 1][2] + PI).rem_euclid(2.0 * PI) - PI;
            path[k][2] = path[k - 1][2] + d;
        }
        let mut length = 0.0;
        let mut min_clearance = f64::INFINITY;
        for k in 0..path.len() {
            if k > 0 {
                length += (path[k][0] - path[k - 1][0]).hypot(path[k][1] - path[k - 1][1]);
            }
            min_clearance = min_clearance.min(self.pose_clearance(map, path[k]));
        }
        PlanResult::Found {
            length,
            min_clearance,
            expansions,
        }
    }
}
