//! The SE(2) planner's heuristic: the cost-to-goal of the 2D relaxation of its search (the
//! same step costs, inflation included, yaw ignored) on the lattice cells where the
//! footprint's inscribed circle fits. It never overestimates (the footprint always covers
//! its inscribed circle, and turning only adds cost), it is tight where yaw does not matter,
//! and it is infinite behind a gap narrower than the footprint's width, so the search does
//! not spend its budget trying to squeeze through one.
//!
//! It is computed lazily by a reverse-resumable A* (Silver 2005): a search from the goal
//! toward the start, resumed whenever the planner asks for a cell it has not settled yet,
//! so that only the cells the planner needs are computed. Where the planner can do with a
//! lower bound (a state it only queues), [`Heuristic2d::bound`] gives one without resuming.
//!
//! Costs are whole units of 1/1024 of a lattice step, each step's cost rounded down, so
//! that the values stay below the planner's costs, and the reverse search's keys tie exactly
//! where its paths do (its queue pops those last in, first out: the search runs straight at
//! the start along a tie instead of widening).

use crate::planning::costmap::{Costmap, INSCRIBED};
use crate::planning::planner::NEIGHBOURS;
use crate::planning::radix_heap::RadixHeap;

/// Cost units in a lattice step.
const UNITS: f64 = 1024.0;

/// A cell's entry in [`Heuristic2d`]'s values: its cost-to-goal so far (units) in the low 31
/// bits, and above them a bit that closes it to the search (its value is final, or the
/// inscribed circle does not fit there), so that a neighbour is tested with one read.
const CLOSED: u32 = 1 << 31;
/// No value yet.
const NONE: u32 = CLOSED - 1;
/// Closed without a value: the inscribed circle does not fit.
const BLOCKED: u32 = u32::MAX;

/// The lazily computed 2D cost-to-goal on a planner's lattice, and its preallocated state.
pub struct Heuristic2d {
    /// Lattice cells across and up.
    cw: usize,
    ch: usize,
    /// Lattice step in costmap cells.
    step_cells: usize,
    /// Metres per cost unit.
    metres: f32,
    /// Costs of a straight and a diagonal step into a cell, by the cell's inflation cost
    /// (units).
    step_cost: [[u32; 2]; 256],
    /// The costmap's costs at the lattice cells, with a border of blocked cells one wide
    /// (rows of `cw + 2`), and the map fingerprint they were read at.
    cost: Vec<u8>,
    fingerprint: Option<u64>,
    /// Per bordered lattice cell: its cost-to-goal so far and whether it is closed
    /// ([`CLOSED`]).
    value: Vec<u32>,
    /// Cells given a value by the current search (to reset the next).
    touched: Vec<u32>,
    queue: RadixHeap,
    /// Offsets of the eight moves in the bordered layout.
    offsets: [isize; 8],
    goal: (usize, usize),
    target: (usize, usize),
}

impl Heuristic2d {
    /// For a lattice of `cw` x `ch` cells `step_cells` costmap cells apart, `step` metres; a
    /// step costs its length times `inflation[cost]`, the cost of the cell it enters (the
    /// planner's factors, each at least 1).
    pub fn new(cw: usize, ch: usize, step_cells: usize, step: f64, inflation: &[f64; 256]) -> Self {
        let pw = cw + 2;
        let n = pw * (ch + 2);
        let offsets = NEIGHBOURS.map(|(dx, dy)| dy as isize * pw as isize + dx as isize);
        let step_cost = inflation.map(|f| [UNITS * f, UNITS * std::f64::consts::SQRT_2 * f].map(|v| v.floor() as u32));
        Self {
            cw,
            ch,
            step_cells: step_cells.max(1),
            metres: (step / UNITS) as f32,
            step_cost,
            cost: vec![u8::MAX; n],
            fingerprint: None,
            value: vec![BLOCKED; n],
            touched: Vec::with_capacity(n),
            queue: RadixHeap::with_capacity(1024),
            offsets,
            goal: (0, 0),
            target: (0, 0),
        }
    }

    #[inline]
    fn index(&self, c: (usize, usize)) -> usize {
        (c.1 + 1) * (self.cw + 2) + c.0 + 1
    }

    /// The entry of a cell that no search has reached, by its cost.
    #[inline]
    fn unreached(cost: u8) -> u32 {
        if cost >= INSCRIBED {
            BLOCKED
        } else {
            NONE
        }
    }

    /// Reads the lattice's costs from `map` unless they were read from costs of the same
    /// fingerprint. A
    /// cell that becomes blocked or free gets the matching unreached entry; the others keep
    /// theirs (the cells the last search touched are reset by the next start).
    fn read_costs(&mut self, map: &Costmap) {
        if self.fingerprint == Some(map.fingerprint()) {
            return;
        }
        let (w, s) = (map.size().0, self.step_cells);
        let costs = map.costs();
        let pw = self.cw + 2;
        for cy in 0..self.ch {
            let row = &costs[cy * s * w..];
            let start = (cy + 1) * pw + 1;
            let out = &mut self.cost[start..start + self.cw];
            let entries = &mut self.value[start..start + self.cw];
            for (cx, (c, entry)) in out.iter_mut().zip(entries).enumerate() {
                // cx < cw = ceil(width / s) keeps cx s on the map.
                let new = row[cx * s];
                if (*c >= INSCRIBED) != (new >= INSCRIBED) {
                    *entry = Self::unreached(new);
                }
                *c = new;
            }
        }
        self.fingerprint = Some(map.fingerprint());
    }

    /// Starts a search for the lattice cell `goal`, guided toward `start`.
    pub fn start(&mut self, map: &Costmap, goal: (usize, usize), start: (usize, usize)) {
        self.read_costs(map);
        for &i in &self.touched {
            self.value[i as usize] = Self::unreached(self.cost[i as usize]);
        }
        self.touched.clear();
        self.queue.clear();
        self.goal = goal;
        self.target = start;
        let gi = self.index(goal);
        self.value[gi] = 0;
        self.touched.push(gi as u32);
        self.queue.push(self.octile(goal, start), gi as u32);
    }

    /// The octile distance between two lattice cells (units): no more than the cost of any
    /// path between them.
    #[inline]
    fn octile(&self, a: (usize, usize), b: (usize, usize)) -> u32 {
        let dx = a.0.abs_diff(b.0) as u32;
        let dy = a.1.abs_diff(b.1) as u32;
        let [straight, diagonal] = self.step_cost[0];
        straight * dx.max(dy) + (diagonal - straight) * dx.min(dy)
    }

    /// A final value in metres (infinite for none).
    #[inline]
    fn to_metres(&self, units: u32) -> f32 {
        if units >= NONE {
            f32::INFINITY
        } else {
            units as f32 * self.metres
        }
    }

    /// The final value of a cell's entry, if it has one.
    #[inline]
    fn settled(entry: u32) -> Option<u32> {
        (entry & CLOSED != 0 && entry != BLOCKED).then_some(entry & NONE)
    }

    /// A lower bound on the cost-to-goal of a lattice cell, without resuming the search: its
    /// value if settled; else the larger of the octile distance to the goal (every step costs
    /// at least its length) and the search's last popped key less the cell's octile distance
    /// to the start (the search settles in the order of that key, so an unsettled cell's key
    /// is no smaller); infinite where the inscribed circle does not fit.
    #[inline]
    pub fn bound(&self, c: (usize, usize)) -> f32 {
        self.bound_and_cost(c).0
    }

    /// [`Heuristic2d::bound`], and the costmap's cost at the cell (read at the search's start).
    #[inline]
    pub fn bound_and_cost(&self, c: (usize, usize)) -> (f32, u8) {
        let i = self.index(c);
        (self.bound_at(i, c), self.cost[i])
    }

    #[inline]
    fn bound_at(&self, i: usize, c: (usize, usize)) -> f32 {
        let entry = self.value[i];
        if let Some(v) = Self::settled(entry) {
            return self.to_metres(v);
        }
        if entry == BLOCKED {
            return f32::INFINITY;
        }
        let frontier = self.queue.last_popped().saturating_sub(self.octile(c, self.target));
        self.to_metres(self.octile(c, self.goal).max(frontier))
    }

    /// The cost-to-goal of a lattice cell (m): resumes the search until the cell is settled
    /// (infinite if it never is: the goal is not reachable from it).
    #[inline]
    pub fn exact(&mut self, c: (usize, usize)) -> f32 {
        let i = self.index(c);
        if let Some(v) = Self::settled(self.value[i]) {
            return self.to_metres(v);
        }
        let units = self.resume(i);
        self.to_metres(units)
    }

    /// Resumes the search until `cell` is settled; its value (units).
    fn resume(&mut self, cell: usize) -> u32 {
        // A blocked cell is never queued (the goal is, whatever its cost).
        if self.value[cell] == BLOCKED {
            return NONE;
        }
        let pw = self.cw + 2;
        while self.value[cell] & CLOSED == 0 {
            let Some((_, i)) = self.queue.pop() else {
                return NONE;
            };
            let i = i as usize;
            let d = self.value[i];
            if d & CLOSED != 0 {
                continue;
            }
            self.value[i] = d | CLOSED;
            let (x, y) = (i % pw - 1, i / pw - 1);
            // The step into cell i costs by i's inflation (as in the planner's search).
            let [straight, diagonal] = self.step_cost[usize::from(self.cost[i])];
            for (k, &(dx, dy)) in NEIGHBOURS.iter().enumerate() {
                // The border is blocked, which keeps j on the lattice.
                let j = (i as isize + self.offsets[k]) as usize;
                let entry = self.value[j];
                let nd = d + if dx != 0 && dy != 0 { diagonal } else { straight };
                // Read as signed, a closed entry is negative: below any value.
                if (nd as i32) < (entry as i32) {
                    if entry == NONE {
                        self.touched.push(j as u32);
                    }
                    self.value[j] = nd;
                    let c = ((x as i64 + dx) as usize, (y as i64 + dy) as usize);
                    self.queue.push(nd + self.octile(c, self.target), j as u32);
                }
            }
        }
        self.value[cell] & NONE
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::costmap::{Box2, CostmapConfig};
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    /// Plain Dijkstra from the goal over the lattice cells the inscribed circle fits in, in
    /// f64, the step into a cell costing by that cell's inflation: the values the lazy search
    /// must reproduce.
    fn dijkstra(map: &Costmap, s: usize, cw: usize, ch: usize, step: f64, w: f64, goal: (usize, usize)) -> Vec<f64> {
        let width = map.size().0;
        let cost = |x: usize, y: usize| map.costs()[y * s * width + x * s];
        let mut value = vec![f64::INFINITY; cw * ch];
        let mut heap = BinaryHeap::new();
        value[goal.1 * cw + goal.0] = 0.0;
        heap.push(Reverse((0u64, goal.1 * cw + goal.0)));
        while let Some(Reverse((bits, i))) = heap.pop() {
            let d = f64::from_bits(bits);
            if d > value[i] {
                continue;
            }
            let (x, y) = ((i % cw) as i64, (i / cw) as i64);
            let weight = 1.0 + w * f64::from(cost(x as usize, y as usize)) / 252.0;
            for (dx, dy) in NEIGHBOURS {
                let diag = dx != 0 && dy != 0;
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= cw as i64 || ny >= ch as i64 {
                    continue;
                }
                let j = ny as usize * cw + nx as usize;
                if cost(nx as usize, ny as usize) >= INSCRIBED {
                    continue;
                }
                let nd = d + step * if diag { std::f64::consts::SQRT_2 } else { 1.0 } * weight;
                if nd < value[j] {
                    value[j] = nd;
                    heap.push(Reverse((nd.to_bits(), j)));
                }
            }
        }
        value
    }

    #[test]
    fn the_lazy_values_are_dijkstras_and_the_bounds_stay_below_them() {
        let mut rng = moca_testkit::SplitMix64(7);
        // One heuristic for every round's map: each round reads new costs over the last
        // round's search state.
        let mut reused: Option<Heuristic2d> = None;
        for round in 0..6 {
            let mut map = Costmap::new(CostmapConfig::default(), [0.0, 0.0], [8.0, 6.0]);
            for _ in 0..12 {
                map.add_static_box(&Box2 {
                    center: [rng.uniform(0.0, 8.0), rng.uniform(0.0, 6.0)],
                    size: [rng.uniform(0.2, 1.2), rng.uniform(0.2, 1.2)],
                    yaw: rng.uniform(0.0, 3.0),
                });
            }
            map.update(0);
            let (s, cost_weight) = (2, 0.5);
            let (w, h) = map.size();
            let (cw, ch) = (w.div_ceil(s), h.div_ceil(s));
            let step = s as f64 * map.resolution();
            let inflation = std::array::from_fn(|c| 1.0 + cost_weight * c as f64 / 252.0);
            let heuristic = reused.get_or_insert_with(|| Heuristic2d::new(cw, ch, s, step, &inflation));
            let cell = |rng: &mut moca_testkit::SplitMix64| {
                (
                    (rng.unit() * cw as f64) as usize % cw,
                    (rng.unit() * ch as f64) as usize % ch,
                )
            };
            let (goal, start) = (cell(&mut rng), cell(&mut rng));
            let want = dijkstra(&map, s, cw, ch, step, cost_weight, goal);
            heuristic.start(&map, goal, start);
            let cells: Vec<(usize, usize)> = (0..cw * ch).map(|i| (i % cw, i / cw)).collect();
            let below = |heuristic: &Heuristic2d| {
                for &c in &cells {
                    let (b, v) = (f64::from(heuristic.bound(c)), want[c.1 * cw + c.0]);
                    assert!(
                        b <= v * (1.0 + 1e-5) + 1e-6,
                        "round {round}: bound {b} above {v} at {c:?}"
                    );
                }
            };
            below(heuristic);
            // Asked in a random order, so that the search is resumed from many places.
            let mut order = cells.clone();
            for k in (1..order.len()).rev() {
                order.swap(k, (rng.unit() * (k + 1) as f64) as usize % (k + 1));
            }
            for (n, &c) in order.iter().enumerate() {
                let (got, v) = (f64::from(heuristic.exact(c)), want[c.1 * cw + c.0]);
                if v.is_infinite() {
                    assert!(
                        got.is_infinite(),
                        "round {round}: {got} where the goal is unreachable, {c:?}"
                    );
                } else {
                    // Each step's cost is rounded down to a 1024th of a step, so at most one
                    // part in 1024 under the planner's cost; never over it.
                    assert!(
                        got <= v * (1.0 + 1e-6) + 1e-6 && got >= v * (1.0 - 1.0 / 1024.0) - 1e-6,
                        "round {round}: {got} against {v} at {c:?}"
                    );
                }
                if n % 500 == 0 {
                    below(heuristic);
                }
            }
        }
    }
}
