//! What the base's collision monitor reads of a map ([`ObstacleField`]): the obstacle distance
//! on a grid of cells, read from the whole costmap or from a window of it around the base
//! ([`ObstacleWindow`], what the planner node sends the base node, on the map's own grid).

use crate::planning::costmap::Costmap;

/// What the base's collision monitor reads of a map: the distance to the nearest obstacle,
/// on a grid of cells.
pub trait ObstacleField {
    /// Cell size (m).
    fn resolution(&self) -> f64;
    /// World position of the grid's lower-left corner (m).
    fn grid_origin(&self) -> [f64; 2];
    /// Distance (m) from the centre of cell (ix, iy) to the nearest obstacle: 0 on an obstacle
    /// or off the field, infinite beyond the inflation radius.
    fn cell_distance(&self, ix: i64, iy: i64) -> f64;

    /// The distance of the cell holding `p` (see [`ObstacleField::cell_distance`]).
    fn obstacle_distance_at(&self, p: [f64; 2]) -> f64 {
        let (o, r) = (self.grid_origin(), self.resolution());
        let (x, y) = ((p[0] - o[0]) / r, (p[1] - o[1]) / r);
        if !(x.is_finite() && y.is_finite()) {
            return 0.0;
        }
        self.cell_distance(x.floor() as i64, y.floor() as i64)
    }

    /// The distance at `p` interpolated bilinearly between the four nearest cell centres, so
    /// that it changes smoothly as `p` moves (a nearest-cell read stays flat across a cell).
    /// Next to an obstacle it reads the distance to the obstacle's edge plus half a cell.
    /// Where a neighbour lies beyond the inflation radius, the smallest of the four.
    fn obstacle_distance_smooth(&self, p: [f64; 2]) -> f64 {
        let (o, r) = (self.grid_origin(), self.resolution());
        let (x, y) = ((p[0] - o[0]) / r - 0.5, (p[1] - o[1]) / r - 0.5);
        if !(x.is_finite() && y.is_finite()) {
            return 0.0;
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (ix, iy) = (x0 as i64, y0 as i64);
        let d = [
            self.cell_distance(ix, iy),
            self.cell_distance(ix + 1, iy),
            self.cell_distance(ix, iy + 1),
            self.cell_distance(ix + 1, iy + 1),
        ];
        if d.iter().all(|v| v.is_finite()) {
            (d[0] * (1.0 - fx) + d[1] * fx) * (1.0 - fy) + (d[2] * (1.0 - fx) + d[3] * fx) * fy
        } else {
            d.iter().copied().fold(f64::INFINITY, f64::min)
        }
    }
}

impl ObstacleField for Costmap {
    fn resolution(&self) -> f64 {
        Costmap::resolution(self)
    }

    fn grid_origin(&self) -> [f64; 2] {
        Costmap::origin(self)
    }

    fn cell_distance(&self, ix: i64, iy: i64) -> f64 {
        let (w, h) = self.size();
        if ix < 0 || iy < 0 || ix as usize >= w || iy as usize >= h {
            return 0.0;
        }
        self.obstacle_distance(ix as usize, iy as usize)
    }
}

/// A window of a costmap's obstacle distances, on the map's own grid: what the planner
/// process sends the base process's collision monitor. Its buffer is sized once.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleWindow {
    origin: [f64; 2],
    resolution: f64,
    width: usize,
    height: usize,
    capacity: usize,
    distance: Vec<f32>,
}

/// A window that cannot be taken as given.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WindowError {
    /// More cells than the window holds, or fewer distances than cells.
    #[error("obstacle window {width} x {height} with {given} distances: holds {capacity} cells")]
    Size {
        /// Cells across.
        width: usize,
        /// Cells up.
        height: usize,
        /// Distances given.
        given: usize,
        /// Cells the window holds.
        capacity: usize,
    },
    /// A non-finite origin or a resolution that is not positive.
    #[error("obstacle window: origin {origin:?} and resolution {resolution} must be finite, the resolution > 0")]
    Geometry {
        /// Origin.
        origin: [f64; 2],
        /// Resolution.
        resolution: f64,
    },
}

impl ObstacleWindow {
    /// An empty window (every point off it) that holds up to `cells` x `cells`.
    pub fn new(cells: usize) -> Self {
        Self {
            origin: [0.0; 2],
            resolution: 1.0,
            width: 0,
            height: 0,
            capacity: cells * cells,
            distance: vec![0.0; cells * cells],
        }
    }

    /// The part of `map` within `cells / 2` cells of `centre` (as much as the window holds).
    /// Allocates nothing.
    pub fn copy_from(&mut self, map: &Costmap, centre: [f64; 2]) {
        let side = (self.capacity as f64).sqrt() as usize;
        let res = map.resolution();
        let (mw, mh) = map.size();
        let at = |c: f64, o: f64, n: usize| {
            let i = ((c - o) / res).floor() as i64 - (side / 2) as i64;
            i.clamp(0, n.saturating_sub(side) as i64) as usize
        };
        if !(centre[0].is_finite() && centre[1].is_finite()) {
            self.width = 0;
            self.height = 0;
            return;
        }
        let (x0, y0) = (at(centre[0], map.origin()[0], mw), at(centre[1], map.origin()[1], mh));
        self.width = side.min(mw);
        self.height = side.min(mh);
        self.resolution = res;
        self.origin = [map.origin()[0] + x0 as f64 * res, map.origin()[1] + y0 as f64 * res];
        for y in 0..self.height {
            let row = (y0 + y) * mw + x0;
            self.distance[y * self.width..(y + 1) * self.width]
                .copy_from_slice(&map.obstacle_distances()[row..row + self.width]);
        }
    }

    /// Takes the window a message carried. Allocates nothing.
    pub fn set(
        &mut self,
        origin: [f64; 2],
        resolution: f64,
        width: usize,
        height: usize,
        distance: &[f32],
    ) -> Result<(), WindowError> {
        let n = width.saturating_mul(height);
        if n > self.capacity || distance.len() < n {
            return Err(WindowError::Size {
                width,
                height,
                given: distance.len(),
                capacity: self.capacity,
            });
        }
        if !(origin.iter().all(|v| v.is_finite()) && resolution.is_finite() && resolution > 0.0) {
            return Err(WindowError::Geometry { origin, resolution });
        }
        self.origin = origin;
        self.resolution = resolution;
        self.width = width;
        self.height = height;
        self.distance[..n].copy_from_slice(&distance[..n]);
        Ok(())
    }

    /// World position of the lower-left corner (m).
    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }

    /// Cells across and up.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The distances, row-major.
    pub fn distances(&self) -> &[f32] {
        &self.distance[..self.width * self.height]
    }
}

impl ObstacleField for ObstacleWindow {
    fn resolution(&self) -> f64 {
        self.resolution
    }

    fn grid_origin(&self) -> [f64; 2] {
        self.origin
    }

    fn cell_distance(&self, ix: i64, iy: i64) -> f64 {
        let (w, h) = self.size();
        if ix < 0 || iy < 0 || ix as usize >= w || iy as usize >= h {
            return 0.0;
        }
        f64::from(self.distance[iy as usize * self.width + ix as usize])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::costmap::{Box2, CostmapConfig};

    #[test]
    fn a_window_reads_what_the_map_reads_and_refuses_a_bad_message() {
        let mut m = Costmap::new(CostmapConfig::default(), [-3.0, -2.0], [12.0, 9.0]);
        m.add_static_box(&Box2 {
            center: [2.0, 1.0],
            size: [0.5, 0.3],
            yaw: 0.4,
        });
        m.update(0);
        let mut w = ObstacleWindow::new(64);
        w.copy_from(&m, [1.3, 0.2]);
        assert_eq!(w.size(), (64, 64));
        // Inside the window every point reads the map's distance; off it, 0.
        for i in 0..400 {
            let p = [-0.2 + i as f64 * 0.0071, -1.2 + (i % 37) as f64 * 0.071];
            assert_eq!(w.obstacle_distance_at(p), m.obstacle_distance_at(p), "at {p:?}");
        }
        assert_eq!(w.obstacle_distance_at([-2.9, 1.0]), 0.0);
        // Away from the window's edge the smooth read agrees too (to the rounding of the
        // window's own origin).
        for i in 0..100 {
            let p = [0.5 + i as f64 * 0.013, -0.5 + i as f64 * 0.009];
            let (a, b) = (w.obstacle_distance_smooth(p), m.obstacle_distance_smooth(p));
            assert!((a - b).abs() < 1e-9 || a == b, "at {p:?}: {a} against {b}");
        }
        // Near the map's edge the window stays on the map.
        w.copy_from(&m, [-2.9, -1.9]);
        assert_eq!(w.origin(), [-3.0, -2.0]);
        let mut back = ObstacleWindow::new(64);
        let copy = w.distances().to_vec();
        back.set(w.origin(), 0.05, 64, 64, &copy).unwrap();
        assert_eq!(back, w);
        assert!(matches!(
            back.set([0.0; 2], 0.05, 65, 64, &copy),
            Err(WindowError::Size { .. })
        ));
        assert!(matches!(
            back.set([f64::NAN, 0.0], 0.05, 8, 8, &copy),
            Err(WindowError::Geometry { .. })
        ));
    }
}
