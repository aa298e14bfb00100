//! The base's footprint on a costmap: its rotated rectangle's boundary (sampled every half
//! cell, per yaw bin of the planner's lattice, and the cells those samples fall in), and the
//! collision and clearance tests the planner, the replanner and the collision monitor make with
//! it. A pose is free when the obstacle distance at its centre exceeds the footprint's
//! circumscribed radius, blocked when it is below the inscribed radius, and otherwise decided by
//! the boundary.

use crate::planning::costmap::{Costmap, LETHAL};
use std::f64::consts::PI;

/// The Summit-XL Steel's footprint as the sim models it: length, width (m).
pub const SUMMIT_FOOTPRINT: [f64; 2] = [0.6, 0.55];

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

/// The footprint, padded, for maps of one size and resolution and one number of yaw bins.
#[derive(Debug, Clone)]
pub struct Footprint {
    /// Length and width without the padding (m).
    size: [f64; 2],
    /// Half length and half width with the padding, 1 mm inside (m).
    half_length: f64,
    half_width: f64,
    bins: usize,
    /// Boundary samples per yaw bin, in the base frame (m).
    boundary: Vec<Vec<[f64; 2]>>,
    /// The cells those samples fall in when the base frame is at a cell's centre, as offsets
    /// in the cost array (`dy * width + dx`), each cell once.
    boundary_cells: Vec<Vec<isize>>,
    /// The largest |dx| or |dy| of those cells, and their largest octile distance from the
    /// centre (m).
    boundary_reach: usize,
    boundary_reach_octile: f64,
    inscribed: f64,
    circumscribed: f64,
}

impl Footprint {
    /// The footprint of `size` (length, width) padded by `padding` (m), with `bins` yaw bins,
    /// for maps of `map`'s size and resolution.
    pub fn new(size: [f64; 2], padding: f64, bins: usize, map: &Costmap) -> Self {
        let bins = bins.max(1);
        let (w, _) = map.size();
        let res = map.resolution();
        // The boundary is sampled 1 mm inside the footprint, so that an edge lying exactly on
        // a cell border does not flip with rounding.
        let (hl, hw) = (size[0] / 2.0 + padding - 1e-3, size[1] / 2.0 + padding - 1e-3);
        let boundary: Vec<Vec<[f64; 2]>> = (0..bins)
            .map(|b| {
                let yaw = b as f64 * 2.0 * PI / bins as f64;
                let mut pts = Vec::new();
                any_boundary_point(hl, hw, [0.0, 0.0, yaw], res / 2.0, |q| {
                    pts.push(q);
                    false
                });
                pts
            })
            .collect();
        let mut boundary_reach = 0;
        let mut boundary_reach_octile: f64 = 0.0;
        let boundary_cells = boundary
            .iter()
            .map(|pts| {
                let mut cells: Vec<(i64, i64)> = pts
                    .iter()
                    .map(|o| ((0.5 + o[0] / res).floor() as i64, (0.5 + o[1] / res).floor() as i64))
                    .collect();
                cells.sort_unstable();
                cells.dedup();
                for &(dx, dy) in &cells {
                    let (ax, ay) = (dx.unsigned_abs() as f64, dy.unsigned_abs() as f64);
                    boundary_reach_octile =
                        boundary_reach_octile.max(res * (ax.max(ay) + (std::f64::consts::SQRT_2 - 1.0) * ax.min(ay)));
                    boundary_reach = boundary_reach
                        .max(dx.unsigned_abs() as usize)
                        .max(dy.unsigned_abs() as usize);
                }
                cells.iter().map(|&(dx, dy)| (dy * w as i64 + dx) as isize).collect()
            })
            .collect();
        Self {
            size,
            half_length: hl,
            half_width: hw,
            bins,
            boundary,
            boundary_cells,
            boundary_reach,
            boundary_reach_octile,
            inscribed: hw.min(hl),
            circumscribed: hl.hypot(hw),
        }
    }

    /// The largest octile distance of a boundary cell from the footprint's centre cell (m):
    /// how much less than the centre's obstacle distance the boundary's can be.
    pub fn reach_octile(&self) -> f64 {
        self.boundary_reach_octile
    }

    /// The yaw of bin `b` (rad).
    pub fn yaw_of(&self, b: usize) -> f64 {
        b as f64 * 2.0 * PI / self.bins as f64
    }

    /// Whether the footprint at `p` with yaw bin `b` collides.
    pub fn collides(&self, map: &Costmap, p: [f64; 2], b: usize) -> bool {
        let Some((ix, iy)) = map.cell(p) else { return true };
        if let Some(collides) = self.decided_at_centre(map, ix, iy) {
            return collides;
        }
        self.boundary[b]
            .iter()
            .any(|o| match map.cell([p[0] + o[0], p[1] + o[1]]) {
                Some((x, y)) => map.lethal(x, y),
                None => true,
            })
    }

    /// Whether the footprint with yaw bin `b` collides with its base frame at the centre of
    /// cell (`ix`, `iy`): the test of [`Footprint::collides`], on the boundary's cells found
    /// once per yaw bin instead of each sample's cell.
    pub fn cell_collides(&self, map: &Costmap, ix: usize, iy: usize, b: usize) -> bool {
        if let Some(collides) = self.decided_at_centre(map, ix, iy) {
            return collides;
        }
        let Some(base) = self.interior_index(map, ix, iy) else {
            return self.collides(map, map.center(ix, iy), b);
        };
        let costs = map.costs();
        self.boundary_cells[b]
            .iter()
            .any(|&o| costs[(base + o) as usize] == LETHAL)
    }

    /// [`Footprint::pose_clearance`] of the footprint with yaw bin `b` and its base frame at
    /// the centre of cell (`ix`, `iy`), on the boundary's cells.
    pub fn cell_clearance(&self, map: &Costmap, ix: usize, iy: usize, b: usize) -> f64 {
        let Some(base) = self.interior_index(map, ix, iy) else {
            let c = map.center(ix, iy);
            return self.pose_clearance(map, [c[0], c[1], self.yaw_of(b)]);
        };
        let distances = map.obstacle_distances();
        let min = self.boundary_cells[b]
            .iter()
            .map(|&o| distances[(base + o) as usize])
            .fold(f32::INFINITY, f32::min);
        f64::from(min) - map.resolution() / 2.0
    }

    /// What the obstacle distance at the centre of cell (`ix`, `iy`) decides for a footprint
    /// there at any yaw: free beyond the circumscribed radius (the costmap's distance is a
    /// chamfer distance, up to 8 % over the Euclidean one), colliding on an obstacle or within
    /// the inscribed radius; `None` in between, where the boundary decides.
    pub fn decided_at_centre(&self, map: &Costmap, ix: usize, iy: usize) -> Option<bool> {
        let d = map.obstacle_distance(ix, iy);
        if d > (self.circumscribed + map.resolution()) * 1.09 {
            Some(false)
        } else if map.lethal(ix, iy) || d < self.inscribed - map.resolution() {
            Some(true)
        } else {
            None
        }
    }

    /// The index of cell (`ix`, `iy`) in the map's arrays when every boundary cell of a
    /// footprint there lies on the map.
    fn interior_index(&self, map: &Costmap, ix: usize, iy: usize) -> Option<isize> {
        let (w, h) = map.size();
        let r = self.boundary_reach;
        (ix >= r && iy >= r && ix + r < w && iy + r < h).then_some((iy * w + ix) as isize)
    }

    /// The padded boundary at the exact pose `p`, sampled every half cell, passed to `f` until
    /// it returns true; whether it did.
    fn any_boundary_point(&self, map: &Costmap, p: [f64; 3], f: impl FnMut([f64; 2]) -> bool) -> bool {
        any_boundary_point(self.half_length, self.half_width, p, map.resolution() / 2.0, f)
    }

    /// Whether the footprint at the exact pose `p` (x, y, yaw) collides: the start and the
    /// goal, which need not sit on a yaw bin.
    pub fn pose_collides(&self, map: &Costmap, p: [f64; 3]) -> bool {
        let Some((ix, iy)) = map.cell([p[0], p[1]]) else {
            return true;
        };
        if let Some(collides) = self.decided_at_centre(map, ix, iy) {
            return collides;
        }
        self.any_boundary_point(map, p, |q| map.cell(q).is_none_or(|(x, y)| map.lethal(x, y)))
    }

    /// Whether the footprint itself, without the padding, collides at the exact pose `p`:
    /// what a trajectory that is already being tracked must avoid (the padding is a margin for
    /// planning, and a plan's spline may cut into it).
    pub fn unpadded_collides(&self, map: &Costmap, p: [f64; 3]) -> bool {
        let (hl, hw) = (self.size[0] / 2.0 - 1e-3, self.size[1] / 2.0 - 1e-3);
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
}
