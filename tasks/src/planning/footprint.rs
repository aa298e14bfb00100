//! The base's footprint on a costmap: its rotated rectangle, padded, and the collision tests
//! the planner, the replanner and the collision monitor make with it. A pose is free when the
//! obstacle distance at its centre proves it (beyond the circumscribed radius), blocked when it
//! proves the opposite (within the inscribed radius), and otherwise decided exactly: the
//! rectangle against the static boxes and the keep-out disk as they are, and against each
//! laser-marked cell's square (per yaw bin of the planner's lattice, the cells a rectangle
//! at a cell's centre overlaps are found once).

use crate::planning::costmap::{Box2, Costmap};
use crate::planning::exact::ExactClearance;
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

/// Whether the rectangle `rect` touches an obstacle of `map`, exactly: a static box, the
/// keep-out disk, a marked cell's square, or the map's edge.
pub fn rect_collides(map: &Costmap, rect: &Box2) -> bool {
    let corners = rect.corners();
    if corners.iter().any(|c| map.cell(*c).is_none()) {
        return true;
    }
    if rect_collides_unmarked(map, rect) {
        return true;
    }
    if map.marked_count() == 0 {
        return false;
    }
    map.marked_squares_near(rect.center, rect.radius() + map.resolution())
        .any(|square| rect.overlaps(&square))
}

/// The footprint, padded, for maps of one size and resolution and one number of yaw bins.
#[derive(Debug, Clone)]
pub struct Footprint {
    /// Length and width without the padding (m).
    size: [f64; 2],
    /// Length and width with the padding (m).
    padded: [f64; 2],
    bins: usize,
    /// Per yaw bin, the cells the padded rectangle overlaps when the base frame is at a cell's
    /// centre, as offsets in the map's arrays (`dy * width + dx`).
    cells: Vec<Vec<isize>>,
    /// The largest |dx| or |dy| of those cells.
    reach: usize,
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
        let padded = [size[0] + 2.0 * padding, size[1] + 2.0 * padding];
        let circumscribed = 0.5 * padded[0].hypot(padded[1]);
        let n = (circumscribed / res).ceil() as i64 + 1;
        let mut reach = 0;
        let cells = (0..bins)
            .map(|b| {
                let rect = Box2 {
                    center: [0.0, 0.0],
                    size: padded,
                    yaw: b as f64 * 2.0 * PI / bins as f64,
                };
                let mut offsets = Vec::new();
                for dy in -n..=n {
                    for dx in -n..=n {
                        let square = Box2 {
                            center: [dx as f64 * res, dy as f64 * res],
                            size: [res, res],
                            yaw: 0.0,
                        };
                        if rect.overlaps(&square) {
                            reach = reach.max(dx.unsigned_abs() as usize).max(dy.unsigned_abs() as usize);
                            offsets.push((dy * w as i64 + dx) as isize);
                        }
                    }
                }
                offsets
            })
            .collect();
        Self {
            size,
            padded,
            bins,
            cells,
            reach,
            inscribed: 0.5 * padded[0].min(padded[1]),
            circumscribed,
        }
    }

    /// Length and width with the padding (m).
    pub fn padded_size(&self) -> [f64; 2] {
        self.padded
    }

    /// The yaw of bin `b` (rad).
    pub fn yaw_of(&self, b: usize) -> f64 {
        b as f64 * 2.0 * PI / self.bins as f64
    }

    /// Whether the footprint at `p` with yaw bin `b` collides.
    pub fn collides(&self, map: &Costmap, p: [f64; 2], b: usize) -> bool {
        self.pose_collides(map, [p[0], p[1], self.yaw_of(b)])
    }

    /// Whether the footprint with yaw bin `b` collides with its base frame at the centre of
    /// cell (`ix`, `iy`): the test of [`Footprint::pose_collides`], with the marked cells
    /// under it read from the offsets found once per yaw bin.
    pub fn cell_collides(&self, map: &Costmap, ix: usize, iy: usize, b: usize) -> bool {
        if let Some(collides) = self.decided_at_centre(map, ix, iy) {
            return collides;
        }
        let Some(base) = self.interior_index(map, ix, iy) else {
            return self.collides(map, map.center(ix, iy), b);
        };
        let rect = Box2 {
            center: map.center(ix, iy),
            size: self.padded,
            yaw: self.yaw_of(b),
        };
        rect_collides_unmarked(map, &rect)
            || map.marked_count() > 0 && self.cells[b].iter().any(|&o| map.is_marked((base + o) as usize))
    }

    /// What the obstacle distance at the centre of cell (`ix`, `iy`) decides for a footprint
    /// with its base frame anywhere in that cell, at any yaw. The distance is the chamfer
    /// distance (up to 8 % over the Euclidean one) between cell centres, known out to the
    /// inflation radius and a cell, and an obstacle touches each lethal cell somewhere in its
    /// square: free when even so nothing can reach the circumscribed radius, colliding when
    /// the cell is lethal (the rectangle covers its own cell) or an obstacle must lie within
    /// the inscribed radius; `None` in between.
    pub fn decided_at_centre(&self, map: &Costmap, ix: usize, iy: usize) -> Option<bool> {
        let (d, res) = (map.known_obstacle_distance(ix, iy), map.resolution());
        if d > (self.circumscribed + 1.5 * res) * 1.09 {
            Some(false)
        } else if map.lethal(ix, iy) || d < self.inscribed - 1.5 * res {
            Some(true)
        } else {
            None
        }
    }

    /// The index of cell (`ix`, `iy`) in the map's arrays when every cell a footprint there
    /// overlaps lies on the map.
    fn interior_index(&self, map: &Costmap, ix: usize, iy: usize) -> Option<isize> {
        let (w, h) = map.size();
        let r = self.reach;
        (ix >= r && iy >= r && ix + r < w && iy + r < h).then_some((iy * w + ix) as isize)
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
        rect_collides(
            map,
            &Box2 {
                center: [p[0], p[1]],
                size: self.padded,
                yaw: p[2],
            },
        )
    }

    /// Whether the footprint itself, without the padding, collides at the exact pose `p`:
    /// what a trajectory that is already being tracked must avoid (the padding is a margin for
    /// planning, and a plan's spline may cut into it).
    pub fn unpadded_collides(&self, map: &Costmap, p: [f64; 3]) -> bool {
        rect_collides(
            map,
            &Box2 {
                center: [p[0], p[1]],
                size: self.size,
                yaw: p[2],
            },
        )
    }

    /// The exact distance from the padded footprint at the pose `p` to the nearest obstacle
    /// (m; see [`ExactClearance::at`]).
    pub fn pose_clearance(&self, map: &Costmap, p: [f64; 3]) -> f64 {
        ExactClearance::new(map, self.padded).at(p)
    }

    /// The exact clearance of the padded footprint along `path`, motions included, or the
    /// first motion it touches an obstacle on ([`ExactClearance::first_touch`]).
    pub fn path_clearance(&self, map: &Costmap, path: &[[f64; 3]]) -> Result<f64, usize> {
        ExactClearance::new(map, self.padded).first_touch(path)
    }
}

/// Whether `rect` touches a static box or the keep-out disk of `map`.
fn rect_collides_unmarked(map: &Costmap, rect: &Box2) -> bool {
    let radius = rect.radius();
    map.boxes_near(rect.center, radius).any(|b| {
        let (dx, dy) = (b.center[0] - rect.center[0], b.center[1] - rect.center[1]);
        dx * dx + dy * dy <= (radius + b.radius()).powi(2) && rect.overlaps(b)
    }) || map.keep_out().is_some_and(|(c, r)| rect.distance(c) < r)
}
