//! Exact clearances of the base's rectangle to a costmap's obstacles as they are, not as
//! rastered: its static boxes, and each laser-marked cell as the square it is. A path's
//! clearance covers the motion between its poses too: every point of the rectangle moves at
//! most `|dxy| + r |dyaw|` (r its circumscribed radius) from one pose to the next, and the
//! clearance changes no faster than its points move, so an interval whose end clearances are
//! `a` and `b` keeps at least `(a + b - d) / 2`; intervals where that bound is below the least
//! clearance found are halved until it is within `TOLERANCE` of it, or `MAX_DEPTH` times, when
//! the bound itself is taken (for a 0.2 m step, 3 mm apart: at most about 1.5 mm low, plus
//! what the turn swings the corners).

use crate::planning::costmap::{Box2, Costmap};

/// How far below the true least clearance a path's is allowed to be before an interval is
/// halved again (m).
pub const TOLERANCE: f64 = 1e-3;
/// Halvings of one interval at the most (a 0.2 m step to 3 mm).
const MAX_DEPTH: u32 = 6;

/// The obstacles of a costmap and a rectangle to measure against them.
#[derive(Debug, Clone, Copy)]
pub struct ExactClearance<'a> {
    map: &'a Costmap,
    /// Length and width (m).
    size: [f64; 2],
    /// The circumscribed radius (m).
    radius: f64,
}

impl<'a> ExactClearance<'a> {
    /// For a rectangle of `size` (length, width, m) on `map`.
    pub fn new(map: &'a Costmap, size: [f64; 2]) -> Self {
        Self {
            map,
            size,
            radius: 0.5 * size[0].hypot(size[1]),
        }
    }

    /// The distance from the rectangle at `pose` (x, y, yaw) to the nearest obstacle (0 when
    /// it touches one; infinite when there is none).
    pub fn at(&self, pose: [f64; 3]) -> f64 {
        let rect = Box2 {
            center: [pose[0], pose[1]],
            size: self.size,
            yaw: pose[2],
        };
        let reach = self.radius;
        let mut min = f64::INFINITY;
        // A box whose centre is farther than both radii beyond the least so far cannot be
        // nearer.
        let consider = |b: &Box2, min: &mut f64| {
            let apart = (b.center[0] - pose[0]).hypot(b.center[1] - pose[1]) - reach - 0.5 * b.size[0].hypot(b.size[1]);
            if apart < *min {
                *min = min.min(rect.separation(b));
            }
        };
        for b in self.map.static_boxes() {
            consider(b, &mut min);
        }
        let res = self.map.resolution();
        for c in self.map.marked_cells() {
            let square = Box2 {
                center: c,
                size: [res, res],
                yaw: 0.0,
            };
            consider(&square, &mut min);
        }
        min
    }

    /// A lower bound on the least clearance along `path` (poses x, y, yaw, joined by straight
    /// motions with the yaw turning evenly), close to it (see the module's note): 0 when the
    /// rectangle touches an obstacle anywhere on it.
    pub fn along(&self, path: &[[f64; 3]]) -> f64 {
        let Some(first) = path.first() else {
            return f64::INFINITY;
        };
        let mut min = self.at(*first);
        let mut last = (*first, min);
        for p in &path[1..] {
            let c = self.at(*p);
            min = min.min(c);
            min = min.min(self.between(last, (*p, c), min, 0));
            last = (*p, c);
        }
        min
    }

    /// The least clearance on the motion from `a` to `b` (each a pose and its clearance) as
    /// far as it can be below `min`; infinite when it cannot.
    fn between(&self, a: ([f64; 3], f64), b: ([f64; 3], f64), min: f64, depth: u32) -> f64 {
        let (pa, pb) = (a.0, b.0);
        let moved = (pb[0] - pa[0]).hypot(pb[1] - pa[1]) + self.radius * (pb[2] - pa[2]).abs();
        let bound = (a.1 + b.1 - moved) / 2.0;
        if bound >= min - TOLERANCE {
            return f64::INFINITY;
        }
        if depth == MAX_DEPTH {
            return bound.max(0.0);
        }
        let mid = [(pa[0] + pb[0]) / 2.0, (pa[1] + pb[1]) / 2.0, (pa[2] + pb[2]) / 2.0];
        let c = self.at(mid);
        let min = min.min(c);
        let left = self.between(a, (mid, c), min, depth + 1);
        let min = min.min(left);
        min.min(self.between((mid, c), b, min, depth + 1))
    }
}
