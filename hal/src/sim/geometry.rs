//! Plane geometry of the world: oriented boxes and circles, their overlap (separating-axis
//! test), and ray casting for the laser.

use serde::Deserialize;

/// An oriented rectangle: centre, full size (length along its x, width along its y), yaw.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rect {
    /// Centre (m).
    pub center: [f64; 2],
    /// Length and width (m).
    pub size: [f64; 2],
    /// Orientation (rad).
    #[serde(default)]
    pub yaw: f64,
}

/// A circle (a person's body, seen from above).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// Centre (m).
    pub center: [f64; 2],
    /// Radius (m).
    pub radius: f64,
}

impl Rect {
    /// The unit axes of the rectangle.
    fn axes(&self) -> [[f64; 2]; 2] {
        let (s, c) = self.yaw.sin_cos();
        [[c, s], [-s, c]]
    }

    /// The four corners.
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let [ax, ay] = self.axes();
        let (hx, hy) = (self.size[0] / 2.0, self.size[1] / 2.0);
        let at = |sx: f64, sy: f64| {
            [
                self.center[0] + sx * hx * ax[0] + sy * hy * ay[0],
                self.center[1] + sx * hx * ax[1] + sy * hy * ay[1],
            ]
        };
        [at(1.0, 1.0), at(-1.0, 1.0), at(-1.0, -1.0), at(1.0, -1.0)]
    }

    /// `p` in the rectangle's own frame.
    fn local(&self, p: [f64; 2]) -> [f64; 2] {
        let [ax, ay] = self.axes();
        let d = [p[0] - self.center[0], p[1] - self.center[1]];
        [d[0] * ax[0] + d[1] * ax[1], d[0] * ay[0] + d[1] * ay[1]]
    }

    /// Whether two rectangles overlap (separating-axis test on the four edge normals).
    pub fn overlaps(&self, other: &Rect) -> bool {
        let (a, b) = (self.corners(), other.corners());
        for axis in self.axes().into_iter().chain(other.axes()) {
            let project = |pts: &[[f64; 2]; 4]| {
                pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    let d = p[0] * axis[0] + p[1] * axis[1];
                    (lo.min(d), hi.max(d))
                })
            };
            let ((alo, ahi), (blo, bhi)) = (project(&a), project(&b));
            if ahi < blo || bhi < alo {
                return false;
            }
        }
        true
    }

    /// Distance from `p` to the rectangle (0 inside).
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let l = self.local(p);
        let dx = (l[0].abs() - self.size[0] / 2.0).max(0.0);
        let dy = (l[1].abs() - self.size[1] / 2.0).max(0.0);
        dx.hypot(dy)
    }

    /// The distance to another rectangle (0 when they overlap): for two disjoint convex
    /// polygons it is reached at a corner of one of them.
    pub fn distance_to_rect(&self, other: &Rect) -> f64 {
        if self.overlaps(other) {
            return 0.0;
        }
        let a = self
            .corners()
            .iter()
            .map(|c| other.distance(*c))
            .fold(f64::INFINITY, f64::min);
        let b = other
            .corners()
            .iter()
            .map(|c| self.distance(*c))
            .fold(f64::INFINITY, f64::min);
        a.min(b)
    }

    /// Whether the rectangle overlaps a circle.
    pub fn overlaps_circle(&self, c: &Circle) -> bool {
        self.distance(c.center) <= c.radius
    }

    /// The distance along the ray from `origin` in direction `angle` to the rectangle's
    /// boundary, if it hits (slab test in the rectangle's frame).
    pub fn ray(&self, origin: [f64; 2], angle: f64) -> Option<f64> {
        let o = self.local(origin);
        let [ax, ay] = self.axes();
        let (s, c) = angle.sin_cos();
        let d = [c * ax[0] + s * ax[1], c * ay[0] + s * ay[1]];
        let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
        for k in 0..2 {
            let h = self.size[k] / 2.0;
            if d[k].abs() < 1e-12 {
                if o[k].abs() > h {
                    return None;
                }
            } else {
                let (a, b) = ((-h - o[k]) / d[k], (h - o[k]) / d[k]);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
        }
        if t1 < t0.max(0.0) {
            return None;
        }
        Some(if t0 >= 0.0 { t0 } else { t1 })
    }
}

impl Circle {
    /// The distance along the ray to the circle, if it hits.
    pub fn ray(&self, origin: [f64; 2], angle: f64) -> Option<f64> {
        let (s, c) = angle.sin_cos();
        let (ox, oy) = (origin[0] - self.center[0], origin[1] - self.center[1]);
        let b = ox * c + oy * s;
        let cc = ox * ox + oy * oy - self.radius * self.radius;
        let disc = b * b - cc;
        if disc < 0.0 {
            return None;
        }
        let r = disc.sqrt();
        let (t0, t1) = (-b - r, -b + r);
        if t1 < 0.0 {
            None
        } else {
            Some(if t0 >= 0.0 { t0 } else { t1 })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_4;

    #[test]
    fn rectangles_touch_when_their_edges_meet() {
        let a = Rect {
            center: [0.0, 0.0],
            size: [2.0, 1.0],
            yaw: 0.0,
        };
        let far = Rect {
            center: [1.6, 0.0],
            size: [1.0, 1.0],
            yaw: FRAC_PI_4,
        };
        // The rotated square's corner reaches 1.6 - 0.707 = 0.893 < 1: overlap.
        assert!(a.overlaps(&far));
        let farther = Rect {
            center: [1.75, 0.0],
            ..far
        };
        assert!(!a.overlaps(&farther), "corner at 1.043 > 1");
        assert!(a.overlaps_circle(&Circle {
            center: [1.3, 0.0],
            radius: 0.31
        }));
        assert!(!a.overlaps_circle(&Circle {
            center: [1.3, 0.6],
            radius: 0.3
        }));
    }

    #[test]
    fn rays_hit_at_the_boundary() {
        let a = Rect {
            center: [3.0, 0.0],
            size: [1.0, 2.0],
            yaw: 0.0,
        };
        assert!((a.ray([0.0, 0.0], 0.0).unwrap() - 2.5).abs() < 1e-12);
        assert!(a.ray([0.0, 0.0], std::f64::consts::PI).is_none());
        // From inside, the exit.
        assert!((a.ray([3.0, 0.0], 0.0).unwrap() - 0.5).abs() < 1e-12);
        let c = Circle {
            center: [0.0, 5.0],
            radius: 0.5,
        };
        assert!((c.ray([0.0, 0.0], std::f64::consts::FRAC_PI_2).unwrap() - 4.5).abs() < 1e-12);
        assert!(c.ray([0.0, 0.0], 0.0).is_none());
    }

    #[test]
    fn the_distance_between_rectangles_is_the_closest_pair_of_boundary_points() {
        // Against brute force: the smallest distance over dense samples of both boundaries.
        let boundary = |r: &Rect| {
            let c = r.corners();
            (0..4)
                .flat_map(move |k| {
                    let (a, b) = (c[k], c[(k + 1) % 4]);
                    (0..400).map(move |i| {
                        let t = i as f64 / 400.0;
                        [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
                    })
                })
                .collect::<Vec<_>>()
        };
        let base = Rect {
            center: [0.0, 0.0],
            size: [0.6, 0.55],
            yaw: 0.3,
        };
        for (center, yaw) in [
            ([1.5, 0.2], 0.0),
            ([0.9, 0.9], 0.7),
            ([-1.0, 2.0], 1.2),
            ([0.3, -1.1], 0.46),
        ] {
            let other = Rect {
                center,
                size: [0.6, 1.0],
                yaw,
            };
            let (pa, pb) = (boundary(&base), boundary(&other));
            let brute = pa
                .iter()
                .flat_map(|p| pb.iter().map(move |q| (p[0] - q[0]).hypot(p[1] - q[1])))
                .fold(f64::INFINITY, f64::min);
            let d = base.distance_to_rect(&other);
            assert!((d - brute).abs() < 5e-3, "{center:?}: {d} against {brute}");
        }
        let touching = Rect {
            center: [0.5, 0.0],
            size: [0.6, 0.55],
            yaw: 0.0,
        };
        assert_eq!(base.distance_to_rect(&touching), 0.0);
    }
}
