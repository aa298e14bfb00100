//! The likelihood field of a map: at each cell's centre, the distance to the nearest obstacle's
//! surface, up to a cap, read between cell centres bilinearly. For an occupancy grid, from a
//! free cell the distance to the nearest occupied cell's square and from an occupied cell the
//! distance to the nearest free cell's square (the exact distance transform of Felzenszwalb
//! and Huttenlocher to the cells' centres, a lower envelope of parabolas per column, then per
//! row, less half a cell); for a map of boxes, the exact distance to their outlines, inside
//! them too. A laser sees an obstacle's surface: a field of zeros inside (AMCL's) would let a
//! scan's returns sink into a deep obstacle at no cost, pulling the estimate toward it.

use super::grid::OccupancyGrid;
use crate::planning::costmap::Box2;

/// The distance field of an [`OccupancyGrid`].
#[derive(Debug, Clone)]
pub struct LikelihoodField {
    origin: [f64; 2],
    resolution: f64,
    width: usize,
    height: usize,
    /// Distance to the nearest occupied cell's centre (m), at most `cap`, row by row.
    distance: Vec<f32>,
    cap: f64,
}

/// The squared distance transform of one line (`f`: 0 on an occupied cell, a large value
/// elsewhere) into `d`, with the scratch `v` (parabola sites) and `z` (their bounds).
fn transform_line(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    let mut k = 0;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let intersect = |q: usize, p: usize| {
            ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * q as f64 - 2.0 * p as f64)
        };
        let mut s = intersect(q, v[k]);
        while s <= z[k] {
            k -= 1;
            s = intersect(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, dq) in d.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let dx = q as f64 - v[k] as f64;
        *dq = dx * dx + f[v[k]];
    }
}

impl LikelihoodField {
    /// The field of `grid`: from a free cell the distance to the nearest occupied cell's
    /// square, from an occupied one to the nearest free cell's, capped at `cap` (m).
    pub fn new(grid: &OccupancyGrid, cap: f64) -> Self {
        let mut field = Self::to_centres(grid, cap, true);
        let inside = Self::to_centres(grid, cap, false);
        let half = 0.5 * grid.resolution;
        for ((d, &occupied), &d_in) in field.distance.iter_mut().zip(&grid.occupied).zip(&inside.distance) {
            let to_centre = if occupied { d_in } else { *d };
            *d = if f64::from(to_centre) < cap {
                (f64::from(to_centre) - half).max(0.0) as f32
            } else {
                to_centre
            };
        }
        field
    }

    /// The field of `boxes` on `grid`'s cells (`grid` being their raster: the cells they reach
    /// into occupied): the exact distance to the nearest box's outline, capped at `cap` (m).
    pub fn from_boxes(grid: &OccupancyGrid, boxes: &[Box2], cap: f64) -> Self {
        let mut field = Self::to_centres(grid, cap, true);
        let reach = cap + grid.resolution;
        for i in 0..field.distance.len() {
            // A cell farther than the cap and a cell from every occupied centre is farther
            // than the cap from every box.
            if f64::from(field.distance[i]) >= reach {
                continue;
            }
            let c = grid.center(i % grid.width, i / grid.width);
            let exact = boxes.iter().map(|b| b.outline_distance(c)).fold(cap, f64::min);
            field.distance[i] = exact as f32;
        }
        field
    }

    /// The distance from each cell's centre to the nearest centre of a cell whose occupancy
    /// is `to_occupied`, capped at `cap` (m).
    fn to_centres(grid: &OccupancyGrid, cap: f64, to_occupied: bool) -> Self {
        let (w, h) = (grid.width, grid.height);
        // In cells squared; "far" stays finite so that the envelope's arithmetic does too.
        let far = ((w + h) as f64).powi(2) + 1.0;
        let mut squared: Vec<f64> = grid
            .occupied
            .iter()
            .map(|&o| if o == to_occupied { 0.0 } else { far })
            .collect();
        let n = w.max(h);
        let (mut f, mut d, mut v, mut z) = (vec![0.0; n], vec![0.0; n], vec![0; n], vec![0.0; n + 1]);
        for x in 0..w {
            for y in 0..h {
                f[y] = squared[y * w + x];
            }
            transform_line(&f[..h], &mut d[..h], &mut v, &mut z);
            for y in 0..h {
                squared[y * w + x] = d[y];
            }
        }
        for y in 0..h {
            f[..w].copy_from_slice(&squared[y * w..(y + 1) * w]);
            transform_line(&f[..w], &mut d[..w], &mut v, &mut z);
            squared[y * w..(y + 1) * w].copy_from_slice(&d[..w]);
        }
        let distance = squared
            .iter()
            .map(|s| (s.sqrt() * grid.resolution).min(cap) as f32)
            .collect();
        Self {
            origin: grid.origin,
            resolution: grid.resolution,
            width: w,
            height: h,
            distance,
            cap,
        }
    }

    /// The largest distance the field holds (m).
    pub fn cap(&self) -> f64 {
        self.cap
    }

    /// The distance at cell (`ix`, `iy`) (m).
    #[cfg(test)]
    fn cell(&self, ix: usize, iy: usize) -> f64 {
        f64::from(self.distance[iy * self.width + ix])
    }

    /// The distance at `p` (m), bilinear between the four nearest cell centres; the cap off
    /// the map or for a non-finite point.
    #[inline]
    pub fn at(&self, p: [f64; 2]) -> f64 {
        let x = (p[0] - self.origin[0]) / self.resolution - 0.5;
        let y = (p[1] - self.origin[1]) / self.resolution - 0.5;
        if !(x >= 0.0 && y >= 0.0 && x < (self.width - 1) as f64 && y < (self.height - 1) as f64) {
            return self.cap;
        }
        let (ix, iy) = (x as usize, y as usize);
        let (fx, fy) = ((x - ix as f64) as f32, (y - iy as f64) as f32);
        let i = iy * self.width + ix;
        let d = &self.distance;
        let bottom = d[i] + (d[i + 1] - d[i]) * fx;
        let top = d[i + self.width] + (d[i + self.width + 1] - d[i + self.width]) * fx;
        f64::from(bottom + (top - bottom) * fy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the distance to the box's outline, everywhere near it.
    #[test]
    fn a_field_of_boxes_is_their_exact_distance() {
        let boxes = [Box2 {
            center: [1.0, 1.2],
            size: [0.7, 0.3],
            yaw: 0.6,
        }];
        let grid = OccupancyGrid::from_boxes([0.0, 0.0], [3.0, 3.0], 0.05, &boxes).unwrap();
        let field = LikelihoodField::from_boxes(&grid, &boxes, 1.0);
        for i in 0..grid.width * grid.height {
            let c = grid.center(i % grid.width, i / grid.width);
            let exact = boxes[0].outline_distance(c).min(1.0);
            assert!((field.distance[i] as f64 - exact).abs() < 1e-6, "{c:?}");
        }
    }

    /// Against brute force: every cell's distance to every occupied (and every free) cell's centre.
    #[test]
    fn the_transform_is_the_distance_to_the_nearest_occupied_centre_and_inside_to_a_free_one() {
        let (w, h) = (23, 17);
        let mut occupied = vec![false; w * h];
        let mut x: u64 = 12345;
        for o in occupied.iter_mut() {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            *o = (x >> 33).is_multiple_of(13);
        }
        let grid = OccupancyGrid {
            origin: [-1.0, 0.5],
            resolution: 0.1,
            width: w,
            height: h,
            occupied: occupied.clone(),
        };
        let field = LikelihoodField::to_centres(&grid, 10.0, true);
        let inside = LikelihoodField::to_centres(&grid, 10.0, false);
        for iy in 0..h {
            for ix in 0..w {
                let brute = |to: bool| {
                    (0..w * h)
                        .filter(|&i| occupied[i] == to)
                        .map(|i| {
                            let (dx, dy) = ((i % w) as f64 - ix as f64, (i / w) as f64 - iy as f64);
                            0.1 * (dx * dx + dy * dy).sqrt()
                        })
                        .fold(f64::INFINITY, f64::min)
                };
                assert!((field.cell(ix, iy) - brute(true)).abs() < 1e-5, "({ix}, {iy})");
                assert!((inside.cell(ix, iy) - brute(false)).abs() < 1e-5, "({ix}, {iy}) inside");
            }
        }
        // Capped, and the cap off the map; to the squares' outlines, half a cell less.
        assert!((0..w * h).all(|i| LikelihoodField::new(&grid, 0.15).distance[i] <= 0.15));
        assert_eq!(field.at([-5.0, 0.0]), 10.0);
        let squares = LikelihoodField::new(&grid, 10.0);
        for (i, &o) in occupied.iter().enumerate() {
            let to = if o { inside.distance[i] } else { field.distance[i] };
            assert!((squares.distance[i] - (to - 0.05)).abs() < 1e-6);
        }
    }
}
