//! Exact clearances of the base's rectangle to a costmap's obstacles as they are, not as
//! rastered: its static boxes, each laser-marked cell as the square it is, and the keep-out
//! disk. A path's clearance covers the motions between its poses too. A motion that does not
//! turn sweeps the convex hull of the rectangle's two places, measured exactly against each
//! obstacle. On a turning motion every point of the rectangle moves at most `|dxy| + r |dyaw|`
//! (r its circumscribed radius), and the clearance changes no faster than its points move, so
//! an interval whose end clearances are `a` and `b` keeps at least `(a + b - d) / 2`; intervals
//! where that bound is below the least clearance found are halved until it is within
//! `TOLERANCE` of it, or `MAX_DEPTH` times. The bounds are what is reported, so a path's
//! clearance is never above the true least, and one that cannot be told from touching within
//! `MAX_DEPTH` halvings counts as touching.

use crate::planning::costmap::{Box2, Costmap};

/// How far below the true least clearance a path's is allowed to be before an interval is
/// halved again (m).
pub const TOLERANCE: f64 = 1e-3;
/// Halvings of one interval at the most (a 0.2 m step to 3 mm).
const MAX_DEPTH: u32 = 6;
/// A clearance below this is measured exactly (m); one above it may read as this much: the
/// obstacles are looked for only this far beyond the rectangle.
pub const REACH: f64 = 0.3;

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
            radius: 0.5 * (size[0] * size[0] + size[1] * size[1]).sqrt(),
        }
    }

    /// The distance from the rectangle at `pose` (x, y, yaw) to the nearest obstacle (0 when
    /// it touches one; infinite when the map has none), exactly below [`REACH`], and at least
    /// [`REACH`] above it.
    pub fn at(&self, pose: [f64; 3]) -> f64 {
        if self.nothing_to_meet() {
            return f64::INFINITY;
        }
        let rect = Box2 {
            center: [pose[0], pose[1]],
            size: self.size,
            yaw: pose[2],
        };
        self.obstacles_clearance(rect.center, self.radius, |o| rect.separation(o), |p| rect.distance(p))
    }

    /// The least distance from a shape held in the circle of `radius` about `centre` to the
    /// obstacles, exactly below [`REACH`] and at least [`REACH`] above it: `separation` to a
    /// box or a marked cell's square, `distance` to a point (the keep-out disk's centre). The
    /// box whose centre is nearest first; then an obstacle whose bounding circle is farther
    /// than the least so far cannot be nearer.
    fn obstacles_clearance(
        &self,
        centre: [f64; 2],
        radius: f64,
        separation: impl Fn(&Box2) -> f64,
        distance: impl Fn([f64; 2]) -> f64,
    ) -> f64 {
        let map = self.map;
        let squared = |b: &Box2| (b.center[0] - centre[0]).powi(2) + (b.center[1] - centre[1]).powi(2);
        let near = || map.boxes_near(centre, radius + REACH);
        let nearest = near().min_by(|a, b| squared(a).total_cmp(&squared(b)));
        let mut min = nearest.map_or(REACH, |b| separation(b).min(REACH));
        for b in near() {
            if apart(b, centre, radius) < min {
                min = min.min(separation(b));
            }
        }
        if let Some((c, r)) = map.keep_out() {
            min = min.min((distance(c) - r).max(0.0));
        }
        if map.marked_count() > 0 {
            for square in map.marked_squares_near(centre, radius + REACH + map.resolution()) {
                if apart(&square, centre, radius) < min {
                    min = min.min(separation(&square));
                }
            }
        }
        min
    }

    /// A lower bound on the least clearance along `path` (poses x, y, yaw, joined by straight
    /// motions with the yaw turning evenly), close to it (see the module's note): 0 when the
    /// rectangle touches an obstacle anywhere on it.
    pub fn along(&self, path: &[[f64; 3]]) -> f64 {
        self.first_touch(path).unwrap_or(0.0)
    }

    /// [`ExactClearance::along`] when the rectangle stays clear of every obstacle along `path`;
    /// otherwise the first motion it touches one on (or comes too near to be told from
    /// touching, within a few millimetres): `k` for the motion from `path[k]` to `path[k + 1]`
    /// (0 for a first pose that touches).
    pub fn first_touch(&self, path: &[[f64; 3]]) -> Result<f64, usize> {
        let Some(first) = path.first() else {
            return Ok(f64::INFINITY);
        };
        // The least clearance evaluated at a pose (the poses' first: the motions are refined
        // only as far as that least needs), and the least bound reported.
        let mut best = path.iter().map(|p| self.at(*p)).fold(f64::INFINITY, f64::min);
        let first = (*first, self.at(*first));
        let mut least = first.1;
        if least <= 0.0 {
            return Err(0);
        }
        let mut last = first;
        for (k, p) in path[1..].iter().enumerate() {
            let c = self.at(*p);
            least = least.min(c).min(self.between(last, (*p, c), &mut best, 0));
            if least <= 0.0 {
                return Err(k);
            }
            last = (*p, c);
        }
        Ok(least)
    }

    /// A lower bound on the least clearance on the motion from `a` to `b` (each a pose and its
    /// clearance), refined until it is within `TOLERANCE` of `best` (the least clearance
    /// evaluated so far, which it lowers) or above it, and above 0 unless the motion touches
    /// (or `MAX_DEPTH` halvings could not tell).
    fn between(&self, a: ([f64; 3], f64), b: ([f64; 3], f64), best: &mut f64, depth: u32) -> f64 {
        let (pa, pb) = (a.0, b.0);
        if pa[2] == pb[2] {
            return self.swept(pa, pb);
        }
        let moved = (pb[0] - pa[0]).hypot(pb[1] - pa[1]) + self.radius * (pb[2] - pa[2]).abs();
        let bound = (a.1 + b.1 - moved) / 2.0;
        if bound >= *best - TOLERANCE && bound > 0.0 || depth == MAX_DEPTH {
            return bound.max(0.0);
        }
        let mid = [(pa[0] + pb[0]) / 2.0, (pa[1] + pb[1]) / 2.0, (pa[2] + pb[2]) / 2.0];
        let c = self.at(mid);
        *best = best.min(c);
        let left = self.between(a, (mid, c), best, depth + 1);
        let right = self.between((mid, c), b, best, depth + 1);
        left.min(right).min(c)
    }
}

impl ExactClearance<'_> {
    /// The clearance of the area the rectangle sweeps moving from `a` to `b` without turning
    /// (the convex hull of its two places), exactly below [`REACH`], at least [`REACH`] above.
    fn swept(&self, a: [f64; 3], b: [f64; 3]) -> f64 {
        if self.nothing_to_meet() {
            return f64::INFINITY;
        }
        let at = |p: [f64; 3]| {
            Box2 {
                center: [p[0], p[1]],
                size: self.size,
                yaw: p[2],
            }
            .corners()
        };
        let hull = Hull::of(&at(a), &at(b));
        let mid = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
        let reach = self.radius + 0.5 * (b[0] - a[0]).hypot(b[1] - a[1]);
        let min = self.obstacles_clearance(mid, reach, |o| hull.separation(&o.corners()), |p| hull.distance(p));
        // Below what the same distance reads at the motion's nearest pose, whatever the
        // rounding.
        if min < REACH {
            (min - 1e-9).max(0.0)
        } else {
            REACH
        }
    }

    /// Whether the map has no obstacle at all.
    fn nothing_to_meet(&self) -> bool {
        let map = self.map;
        map.static_boxes().is_empty() && map.marked_count() == 0 && map.keep_out().is_none()
    }
}

/// A convex polygon, counter-clockwise, of at most 8 vertices.
struct Hull {
    points: [[f64; 2]; 8],
    n: usize,
}

impl Hull {
    /// The convex hull of two rectangles' corners (Andrew's monotone chain).
    fn of(a: &[[f64; 2]; 4], b: &[[f64; 2]; 4]) -> Self {
        let mut all = [[0.0; 2]; 8];
        all[..4].copy_from_slice(a);
        all[4..].copy_from_slice(b);
        all.sort_by(|p, q| p[0].total_cmp(&q[0]).then(p[1].total_cmp(&q[1])));
        let cross =
            |o: [f64; 2], p: [f64; 2], q: [f64; 2]| (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0]);
        let mut hull = [[0.0; 2]; 16];
        let mut n = 0;
        for pass in 0..2 {
            let floor = n;
            for k in 0..8 {
                let p = if pass == 0 { all[k] } else { all[7 - k] };
                while n >= floor + 2 && cross(hull[n - 2], hull[n - 1], p) <= 0.0 {
                    n -= 1;
                }
                hull[n] = p;
                n += 1;
            }
            // The last point of each chain is the first of the next.
            n -= 1;
        }
        let mut points = [[0.0; 2]; 8];
        let n = n.min(8);
        points[..n].copy_from_slice(&hull[..n]);
        Self { points, n }
    }

    fn edges(&self) -> impl Iterator<Item = ([f64; 2], [f64; 2])> + '_ {
        (0..self.n).map(|k| (self.points[k], self.points[(k + 1) % self.n]))
    }

    /// Whether `p` is inside or on the boundary.
    fn contains(&self, p: [f64; 2]) -> bool {
        self.edges()
            .all(|(a, b)| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= 0.0)
    }

    /// The distance from `p` to the polygon (0 inside).
    fn distance(&self, p: [f64; 2]) -> f64 {
        if self.contains(p) {
            return 0.0;
        }
        self.edges()
            .map(|(a, b)| segment_distance(p, a, b))
            .fold(f64::INFINITY, f64::min)
    }

    /// The distance to the convex quadrilateral `q` (counter-clockwise; 0 when they share a
    /// point): no edge normal of either separates them, or the nearest points include a vertex
    /// of one of them.
    fn separation(&self, q: &[[f64; 2]; 4]) -> f64 {
        let pts = &self.points[..self.n];
        let separated = |(a, b): ([f64; 2], [f64; 2])| {
            let axis = [a[1] - b[1], b[0] - a[0]];
            let project = |ps: &[[f64; 2]]| {
                ps.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    let d = p[0] * axis[0] + p[1] * axis[1];
                    (lo.min(d), hi.max(d))
                })
            };
            let ((a0, a1), (b0, b1)) = (project(pts), project(q));
            a1 < b0 || b1 < a0
        };
        let q_edges = (0..4).map(|k| (q[k], q[(k + 1) % 4]));
        if !self.edges().chain(q_edges.clone()).any(separated) {
            return 0.0;
        }
        let from_q = pts
            .iter()
            .flat_map(|p| q_edges.clone().map(move |(a, b)| segment_distance(*p, a, b)));
        let from_self = q
            .iter()
            .flat_map(|p| self.edges().map(move |(a, b)| segment_distance(*p, a, b)));
        from_q.chain(from_self).fold(f64::INFINITY, f64::min)
    }
}

/// The distance from `p` to the segment from `a` to `b`.
fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let length2 = dx * dx + dy * dy;
    let t = if length2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / length2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (ex, ey) = (a[0] + t * dx - p[0], a[1] + t * dy - p[1]);
    (ex * ex + ey * ey).sqrt()
}

/// How far apart `b`'s bounding circle and a circle of `radius` about `center` are: a lower
/// bound on their boxes' separation.
#[inline]
fn apart(b: &Box2, center: [f64; 2], radius: f64) -> f64 {
    let (dx, dy) = (b.center[0] - center[0], b.center[1] - center[1]);
    (dx * dx + dy * dy).sqrt() - radius - b.radius()
}

/// The least clearance of a rectangle of `size` along `path` by brute force, the reference
/// the bound above is checked against: every motion sampled so that no point of the rectangle
/// moves more than `step` between samples, each sample against every box, marked cell and the
/// keep-out disk. At most `step / 2` above the true least (m).
pub fn sampled(map: &Costmap, size: [f64; 2], path: &[[f64; 3]], step: f64) -> f64 {
    let radius = 0.5 * size[0].hypot(size[1]);
    let res = map.resolution();
    let squares: Vec<Box2> = map
        .marked_cells()
        .map(|c| Box2 {
            center: c,
            size: [res, res],
            yaw: 0.0,
        })
        .collect();
    let at = |q: [f64; 3]| {
        let rect = Box2 {
            center: [q[0], q[1]],
            size,
            yaw: q[2],
        };
        let disk = map
            .keep_out()
            .map_or(f64::INFINITY, |(c, r)| (rect.distance(c) - r).max(0.0));
        // A box whose bounding circle is farther than the least so far is skipped.
        map.static_boxes().iter().chain(&squares).fold(disk, |min, b| {
            if apart(b, rect.center, radius) < min {
                min.min(rect.separation(b))
            } else {
                min
            }
        })
    };
    let mut min = path.first().map_or(f64::INFINITY, |p| at(*p));
    for w in path.windows(2) {
        let moved = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) + radius * (w[1][2] - w[0][2]).abs();
        let n = (moved / step).ceil().max(1.0) as usize;
        for k in 1..=n {
            let t = k as f64 / n as f64;
            min = min.min(at([0, 1, 2].map(|i| w[0][i] + t * (w[1][i] - w[0][i]))));
        }
    }
    min
}
