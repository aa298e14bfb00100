//! The costmap the base plans on: a static layer (the scenario's or the site's map), an
//! obstacle layer marked by laser returns and cleared along the beams, whose marks fade when
//! no longer seen (people walking, moved carts), and the inflation of Nav2 (REFERENCE.md):
//! lethal 254 on obstacles, 253 within the inscribed radius, `252 exp(-k (d - r_inscribed))`
//! beyond, to the inflation radius. The partner's own returns are not marked (they would
//! leave a trail of ghosts); the partner is kept out by the planner instead.

use serde::Deserialize;

/// Cost of an obstacle cell.
pub const LETHAL: u8 = 254;
/// Cost within the inscribed radius of an obstacle.
pub const INSCRIBED: u8 = 253;

/// An oriented box on the floor (m, rad).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Box2 {
    /// Centre.
    pub center: [f64; 2],
    /// Length (along its x) and width.
    pub size: [f64; 2],
    /// Orientation.
    #[serde(default)]
    pub yaw: f64,
}

impl Box2 {
    /// The sine and cosine of the box's yaw: what its frame is computed from.
    #[inline]
    fn frame(&self) -> (f64, f64) {
        self.yaw.sin_cos()
    }

    /// `p` in the box's frame, given [`Box2::frame`].
    #[inline]
    fn local(&self, p: [f64; 2], (s, c): (f64, f64)) -> [f64; 2] {
        let (dx, dy) = (p[0] - self.center[0], p[1] - self.center[1]);
        [c * dx + s * dy, -s * dx + c * dy]
    }

    /// Whether `p` is strictly inside.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let [lx, ly] = self.local(p, self.frame());
        lx.abs() < self.size[0] / 2.0 && ly.abs() < self.size[1] / 2.0
    }

    /// The distance from `p` to the box (0 inside).
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        self.distance_in(p, self.frame())
    }

    /// The distance from `p` to the box's outline, inside or out.
    pub fn outline_distance(&self, p: [f64; 2]) -> f64 {
        let [lx, ly] = self.local(p, self.frame());
        let (ex, ey) = (lx.abs() - self.size[0] / 2.0, ly.abs() - self.size[1] / 2.0);
        if ex <= 0.0 && ey <= 0.0 {
            -ex.max(ey)
        } else {
            (ex.max(0.0).powi(2) + ey.max(0.0).powi(2)).sqrt()
        }
    }

    #[inline]
    fn distance_in(&self, p: [f64; 2], frame: (f64, f64)) -> f64 {
        let [lx, ly] = self.local(p, frame);
        let ex = (lx.abs() - self.size[0] / 2.0).max(0.0);
        let ey = (ly.abs() - self.size[1] / 2.0).max(0.0);
        (ex * ex + ey * ey).sqrt()
    }

    /// The cells of a grid (cell (0, 0)'s lower-left corner at `origin`, `resolution` a side,
    /// `size` columns and rows) whose inside the box reaches into: each of the box's points
    /// lies in one of them. A cell it only touches along its border is left out: the cell
    /// across that border holds those points.
    pub fn reached_cells(
        &self,
        origin: [f64; 2],
        resolution: f64,
        size: (usize, usize),
    ) -> impl Iterator<Item = (usize, usize)> + '_ {
        let r = self.radius() + resolution;
        let range = |c: f64, o: f64, n: usize| {
            let lo = ((c - r - o) / resolution).floor().clamp(0.0, n as f64) as usize;
            let hi = ((c + r - o) / resolution).ceil().clamp(0.0, n as f64) as usize;
            lo..hi
        };
        let xs = range(self.center[0], origin[0], size.0);
        let ys = range(self.center[1], origin[1], size.1);
        ys.flat_map(move |iy| xs.clone().map(move |ix| (ix, iy)))
            .filter(move |&(ix, iy)| {
                self.overlaps(&Box2 {
                    center: [
                        origin[0] + (ix as f64 + 0.5) * resolution,
                        origin[1] + (iy as f64 + 0.5) * resolution,
                    ],
                    size: [resolution - 1e-9; 2],
                    yaw: 0.0,
                })
            })
    }

    /// The radius of the smallest circle about the centre that holds the box.
    #[inline]
    pub fn radius(&self) -> f64 {
        0.5 * (self.size[0] * self.size[0] + self.size[1] * self.size[1]).sqrt()
    }

    /// The four corners, counter-clockwise.
    pub fn corners(&self) -> [[f64; 2]; 4] {
        self.corners_in(self.frame())
    }

    #[inline]
    fn corners_in(&self, (s, c): (f64, f64)) -> [[f64; 2]; 4] {
        let (hl, hw) = (self.size[0] / 2.0, self.size[1] / 2.0);
        [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]
            .map(|(x, y)| [self.center[0] + c * x - s * y, self.center[1] + s * x + c * y])
    }

    /// Whether the two boxes share any point (touching counts): no axis of either separates
    /// them.
    pub fn overlaps(&self, other: &Box2) -> bool {
        let (fa, fb) = (self.frame(), other.frame());
        Self::overlaps_in(fa, fb, &self.corners_in(fa), &other.corners_in(fb))
    }

    #[inline]
    fn overlaps_in(fa: (f64, f64), fb: (f64, f64), a: &[[f64; 2]; 4], b: &[[f64; 2]; 4]) -> bool {
        let separated = |axis: [f64; 2]| {
            let project = |corners: &[[f64; 2]; 4]| {
                corners.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    let d = p[0] * axis[0] + p[1] * axis[1];
                    (lo.min(d), hi.max(d))
                })
            };
            let ((a0, a1), (b0, b1)) = (project(a), project(b));
            a1 < b0 || b1 < a0
        };
        ![fa, fb].iter().flat_map(|&(s, c)| [[c, s], [-s, c]]).any(separated)
    }

    /// The distance between the two boxes (0 when they overlap): for two convex polygons
    /// apart, the nearest points include a corner of one of them.
    pub fn separation(&self, other: &Box2) -> f64 {
        let (fa, fb) = (self.frame(), other.frame());
        let (a, b) = (self.corners_in(fa), other.corners_in(fb));
        if Self::overlaps_in(fa, fb, &a, &b) {
            return 0.0;
        }
        let to = |from: &Box2, frame, corners: &[[f64; 2]; 4]| {
            corners
                .iter()
                .map(|p| from.distance_in(*p, frame))
                .fold(f64::INFINITY, f64::min)
        };
        to(self, fa, &b).min(to(other, fb, &a))
    }
}

/// The costmap's parameters (`[planning.costmap]`); a key left out takes its default.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostmapConfig {
    /// Cell size (m); Nav2's benchmark uses 0.05.
    pub resolution: f64,
    /// Inflation radius (m).
    pub inflation_radius: f64,
    /// Nav2's cost scaling factor k (1/m).
    pub cost_scaling: f64,
    /// The robot's inscribed radius (m): half its footprint's width.
    pub inscribed_radius: f64,
    /// A laser mark not seen again for this long is cleared (s).
    pub fade_time: f64,
    /// Laser returns within this distance of the partner are the partner (m).
    pub partner_radius: f64,
    /// A person the laser sees (two legs, or a body) is marked as a disk of this radius
    /// around them (m): what of them is at the robot's height (hips, hands, a stride's feet)
    /// reaches farther than the legs the laser sees.
    pub person_radius: f64,
}

impl Default for CostmapConfig {
    fn default() -> Self {
        Self {
            resolution: 0.05,
            inflation_radius: 0.8,
            cost_scaling: 3.0,
            inscribed_radius: 0.275,
            fade_time: 2.0,
            partner_radius: 0.5,
            person_radius: 0.25,
        }
    }
}

/// The costmap. Sized once; updates allocate nothing.
#[derive(Debug, Clone)]
pub struct Costmap {
    cfg: CostmapConfig,
    origin: [f64; 2],
    width: usize,
    height: usize,
    static_lethal: Vec<bool>,
    /// The static boxes, as given.
    static_boxes: Vec<Box2>,
    /// For each square of `BUCKET` metres (row by row from the origin), the boxes that come
    /// within `BUCKET_REACH` of it.
    buckets: Vec<Vec<u32>>,
    buckets_wide: usize,
    /// Time (ns) a cell was last marked by the laser; 0 never.
    marked_ns: Vec<u64>,
    /// The cells whose `marked_ns` is not 0.
    marked: Vec<u32>,
    cost: Vec<u8>,
    distance: Vec<f32>,
    queue: Vec<u32>,
    keep_out: Option<([f64; 2], f64)>,
    fingerprint: u64,
}

/// The side of the squares the static boxes are indexed by (m).
const BUCKET: f64 = 1.0;
/// A box is listed in each square it comes within this distance of (m): [`Costmap::boxes_near`]
/// answers from one square's list up to it.
pub const BUCKET_REACH: f64 = 1.0;

/// Map cells per side of an index square.
fn cells_per_bucket(resolution: f64) -> usize {
    ((BUCKET / resolution).round() as usize).max(1)
}

/// A 64-bit hash of a map's size and costs: what [`Costmap::fingerprint`] returns.
fn fingerprint(width: usize, height: usize, cost: &[u8]) -> u64 {
    // A multiply-xorshift mix over 8 bytes at a time (SplitMix64's finaliser per word).
    let mix = |h: u64, w: u64| {
        let mut z = (h ^ w).wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    };
    let mut h = mix(width as u64, height as u64);
    let mut chunks = cost.chunks_exact(8);
    for c in &mut chunks {
        h = mix(h, u64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]));
    }
    let mut tail = [0u8; 8];
    tail[..chunks.remainder().len()].copy_from_slice(chunks.remainder());
    mix(h, u64::from_le_bytes(tail))
}

impl Costmap {
    /// A map of `size` metres with its lower-left corner at `origin`, all free.
    pub fn new(cfg: CostmapConfig, origin: [f64; 2], size: [f64; 2]) -> Self {
        let width = (size[0] / cfg.resolution).ceil().max(1.0) as usize;
        let height = (size[1] / cfg.resolution).ceil().max(1.0) as usize;
        let n = width * height;
        let cost = vec![0; n];
        let per_bucket = cells_per_bucket(cfg.resolution);
        let buckets_wide = width.div_ceil(per_bucket);
        Self {
            cfg,
            origin,
            width,
            height,
            static_lethal: vec![false; n],
            static_boxes: Vec::new(),
            buckets: vec![Vec::new(); buckets_wide * height.div_ceil(per_bucket)],
            buckets_wide,
            marked_ns: vec![0; n],
            marked: Vec::with_capacity(n.min(1 << 16)),
            fingerprint: fingerprint(width, height, &cost),
            cost,
            distance: vec![f32::INFINITY; n],
            queue: Vec::with_capacity(n),
            keep_out: None,
        }
    }

    /// A hash of the map's size and costs, recomputed at each [`Costmap::update`]: two maps
    /// (or one map at two times) with the same fingerprint have the same costs, but for a
    /// 64-bit hash's collisions. What a cache of the costs is keyed by.
    pub fn fingerprint(&self) -> u64 {
        self.fingerprint
    }

    /// Parameters.
    pub fn config(&self) -> &CostmapConfig {
        &self.cfg
    }

    /// World position of the map's lower-left corner (m).
    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }

    /// Cells across and up.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Cell size (m).
    pub fn resolution(&self) -> f64 {
        self.cfg.resolution
    }

    /// The cell of a world point, if on the map.
    pub fn cell(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let x = (p[0] - self.origin[0]) / self.cfg.resolution;
        let y = (p[1] - self.origin[1]) / self.cfg.resolution;
        (x >= 0.0
            && y >= 0.0
            && (x as usize) < self.width
            && (y as usize) < self.height
            && x.is_finite()
            && y.is_finite())
        .then_some((x as usize, y as usize))
    }

    /// The centre of a cell.
    pub fn center(&self, ix: usize, iy: usize) -> [f64; 2] {
        [
            self.origin[0] + (ix as f64 + 0.5) * self.cfg.resolution,
            self.origin[1] + (iy as f64 + 0.5) * self.cfg.resolution,
        ]
    }

    /// The cost of a cell (after [`Costmap::update`]).
    #[inline]
    pub fn cost(&self, ix: usize, iy: usize) -> u8 {
        self.cost[iy * self.width + ix]
    }

    /// Every cell's cost, row by row (`iy * width + ix`).
    #[inline]
    pub fn costs(&self) -> &[u8] {
        &self.cost
    }

    /// Whether a cell is an obstacle.
    #[inline]
    pub fn lethal(&self, ix: usize, iy: usize) -> bool {
        self.cost[iy * self.width + ix] == LETHAL
    }

    /// The static boxes marked so far.
    pub fn static_boxes(&self) -> &[Box2] {
        &self.static_boxes
    }

    /// The static boxes that may come within `radius` of `p`: every box that does, and some
    /// that do not (those listed for the index square `p` is in, for a radius up to
    /// [`BUCKET_REACH`]; all of them otherwise).
    pub fn boxes_near(&self, p: [f64; 2], radius: f64) -> impl Iterator<Item = &Box2> + '_ {
        let listed = self.cell(p).filter(|_| radius <= BUCKET_REACH).map(|(ix, iy)| {
            let per = cells_per_bucket(self.cfg.resolution);
            &self.buckets[iy / per * self.buckets_wide + ix / per]
        });
        let (some, all) = match listed {
            Some(list) => (Some(list.iter().map(|&k| &self.static_boxes[k as usize])), None),
            None => (None, Some(self.static_boxes.iter())),
        };
        some.into_iter().flatten().chain(all.into_iter().flatten())
    }

    /// The centres of the cells the laser has marked (each an obstacle square of the map's
    /// resolution).
    pub fn marked_cells(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        self.marked
            .iter()
            .map(|&i| self.center(i as usize % self.width, i as usize / self.width))
    }

    /// The squares of the marked cells whose centre is within `half` of `c` along x and along
    /// y (and of some others): from the cells of that window, or from the list of marked cells
    /// where it is shorter.
    pub fn marked_squares_near(&self, c: [f64; 2], half: f64) -> impl Iterator<Item = Box2> + '_ {
        let (xs, ys) = self.disk_cells(c, half);
        let from_window = xs.len() * ys.len() <= self.marked.len();
        let window = from_window.then(|| {
            ys.flat_map(move |iy| xs.clone().map(move |ix| (ix, iy)))
                .filter(|&(ix, iy)| self.is_marked(iy * self.width + ix))
        });
        let list = (!from_window).then(|| {
            self.marked
                .iter()
                .map(|&i| (i as usize % self.width, i as usize / self.width))
        });
        window
            .into_iter()
            .flatten()
            .chain(list.into_iter().flatten())
            .map(|(ix, iy)| self.square(ix, iy))
    }

    /// Marks a static box: every cell whose square's inside it reaches into is lethal, so that
    /// each of its points lies in a lethal cell and the costs' obstacle distance never reads
    /// farther than the box is (a box thinner than a cell still shows); the exact collision
    /// tests use the box itself ([`Costmap::static_boxes`]).
    pub fn add_static_box(&mut self, b: &Box2) {
        self.static_boxes.push(*b);
        let res = self.cfg.resolution;
        // The index squares whose centre is within half a square's diagonal, the reach and the
        // box's radius of the box's centre.
        let per = cells_per_bucket(res);
        let side = per as f64 * res;
        let within = b.radius() + BUCKET_REACH + side * std::f64::consts::FRAC_1_SQRT_2;
        let rows = self.buckets.len() / self.buckets_wide;
        let span = |c: f64, o: f64, n: usize| {
            let lo = ((c - within - o) / side - 0.5).ceil().clamp(0.0, n as f64) as usize;
            let hi = ((c + within - o) / side - 0.5).floor().clamp(-1.0, n as f64 - 1.0) as i64;
            lo..(hi + 1).max(lo as i64) as usize
        };
        for by in span(b.center[1], self.origin[1], rows) {
            for bx in span(b.center[0], self.origin[0], self.buckets_wide) {
                let c = [
                    self.origin[0] + (bx as f64 + 0.5) * side,
                    self.origin[1] + (by as f64 + 0.5) * side,
                ];
                if (c[0] - b.center[0]).hypot(c[1] - b.center[1]) <= within {
                    self.buckets[by * self.buckets_wide + bx].push(self.static_boxes.len() as u32 - 1);
                }
            }
        }
        for (ix, iy) in b.reached_cells(self.origin, res, (self.width, self.height)) {
            self.static_lethal[iy * self.width + ix] = true;
        }
    }

    /// The square of cell (`ix`, `iy`).
    pub fn square(&self, ix: usize, iy: usize) -> Box2 {
        let res = self.cfg.resolution;
        Box2 {
            center: self.center(ix, iy),
            size: [res, res],
            yaw: 0.0,
        }
    }

    /// Whether the laser has marked cell `i` (an index into the map's arrays): the cell's
    /// square is an obstacle.
    #[inline]
    pub fn is_marked(&self, i: usize) -> bool {
        self.marked_ns[i] != 0
    }

    /// How many cells the laser has marked.
    pub fn marked_count(&self) -> usize {
        self.marked.len()
    }

    /// The keep-out disk set by [`Costmap::set_keep_out`], if any: centre and radius (m).
    pub fn keep_out(&self) -> Option<([f64; 2], f64)> {
        self.keep_out
    }

    /// Marks the returns of a laser scan from `origin` (world x, y) with beam headings
    /// `heading + angle_min + k * increment`, skipping returns within `partner_radius` of the
    /// partner; and clears the marks the scan sees through: a marked cell whose nearest beam
    /// (in angle) reaches past it by more than a cell. Costs `O(marked cells + beams)`, not the
    /// beams' length: only a marked cell has anything to clear.
    #[allow(clippy::too_many_arguments)]
    pub fn add_scan(
        &mut self,
        now_ns: u64,
        origin: [f64; 2],
        heading: f64,
        angle_min: f64,
        increment: f64,
        ranges: &[f64],
        range_max: f64,
        partner: Option<[f64; 2]>,
    ) {
        let res = self.cfg.resolution;
        if !(origin
            .iter()
            .chain([&heading, &angle_min, &increment, &range_max])
            .all(|v| v.is_finite()))
        {
            return;
        }
        let reach = |r: f64| if r.is_finite() && r <= range_max { r } else { range_max };
        let mut k = 0;
        while k < self.marked.len() {
            let i = self.marked[k] as usize;
            let p = self.center(i % self.width, i / self.width);
            let (dx, dy) = (p[0] - origin[0], p[1] - origin[1]);
            let bearing = (dy.atan2(dx) - heading - angle_min).rem_euclid(std::f64::consts::TAU);
            let beam = if increment > 0.0 {
                (bearing / increment).round()
            } else {
                0.0
            };
            let seen_through = (beam as usize) < ranges.len() && dx.hypot(dy) < reach(ranges[beam as usize]) - res;
            if seen_through {
                self.marked_ns[i] = 0;
                self.marked.swap_remove(k);
            } else {
                k += 1;
            }
        }
        for (k, &r) in ranges.iter().enumerate() {
            if !(r.is_finite() && r <= range_max) {
                continue;
            }
            let (s, c) = (heading + angle_min + k as f64 * increment).sin_cos();
            let p = [origin[0] + c * r, origin[1] + s * r];
            let is_partner = partner.is_some_and(|q| (p[0] - q[0]).hypot(p[1] - q[1]) < self.cfg.partner_radius);
            if let (false, Some((ix, iy))) = (is_partner, self.cell(p)) {
                self.mark(iy * self.width + ix, now_ns);
            }
        }
    }

    /// Marks a disk of `radius` around `center` as the laser's returns are marked at `now_ns`
    /// (the cells whose centre is inside it; they fade and are seen through as returns are).
    pub fn mark_disk(&mut self, now_ns: u64, center: [f64; 2], radius: f64) {
        if !(center.iter().all(|v| v.is_finite()) && radius.is_finite() && radius > 0.0) {
            return;
        }
        let (xs, ys) = self.disk_cells(center, radius);
        for iy in ys {
            for ix in xs.clone() {
                let c = self.center(ix, iy);
                if (c[0] - center[0]).powi(2) + (c[1] - center[1]).powi(2) < radius * radius {
                    self.mark(iy * self.width + ix, now_ns);
                }
            }
        }
    }

    /// Marks cell `i` as seen occupied at `now_ns`.
    fn mark(&mut self, i: usize, now_ns: u64) {
        if self.marked_ns[i] == 0 {
            self.marked.push(i as u32);
        }
        self.marked_ns[i] = now_ns.max(1);
    }

    /// The columns and rows of the cells whose centre may be within `r` of `c`: those between
    /// `c - r` and `c + r`, clipped to the map.
    fn disk_cells(&self, c: [f64; 2], r: f64) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let res = self.cfg.resolution;
        let first = |lo: f64, origin: f64, n: usize| ((lo - origin) / res - 0.5).ceil().clamp(0.0, n as f64) as usize;
        (
            first(c[0] - r, self.origin[0], self.width)..first(c[0] + r, self.origin[0], self.width),
            first(c[1] - r, self.origin[1], self.height)..first(c[1] + r, self.origin[1], self.height),
        )
    }

    /// A disk the base must not enter (the partner's, `radius` around their position), applied
    /// at the next [`Costmap::update`]; `None` lifts it. The partner is no laser obstacle (see
    /// [`Costmap::add_scan`]) but no place to drive into either.
    pub fn set_keep_out(&mut self, disk: Option<([f64; 2], f64)>) {
        self.keep_out = disk.filter(|(c, r)| c.iter().all(|v| v.is_finite()) && r.is_finite() && *r > 0.0);
    }

    /// Fades old laser marks and recomputes the inflated costs (a brushfire from the
    /// obstacles, out to the inflation radius).
    pub fn update(&mut self, now_ns: u64) {
        let fade = (self.cfg.fade_time * 1e9) as u64;
        let res = self.cfg.resolution as f32;
        self.queue.clear();
        let mut k = 0;
        while k < self.marked.len() {
            let i = self.marked[k] as usize;
            if now_ns.saturating_sub(self.marked_ns[i]) > fade {
                self.marked_ns[i] = 0;
                self.marked.swap_remove(k);
            } else {
                k += 1;
            }
        }
        for i in 0..self.cost.len() {
            let obstacle = self.static_lethal[i] || self.marked_ns[i] != 0;
            self.distance[i] = if obstacle { 0.0 } else { f32::INFINITY };
            if obstacle {
                self.queue.push(i as u32);
            }
        }
        // The keep-out disk: the cells whose square it reaches into.
        if let Some((c, r)) = self.keep_out {
            let (xs, ys) = self.disk_cells(c, r + self.cfg.resolution);
            for iy in ys {
                for ix in xs.clone() {
                    let i = iy * self.width + ix;
                    if self.square(ix, iy).distance(c) < r && self.distance[i] != 0.0 {
                        self.distance[i] = 0.0;
                        self.queue.push(i as u32);
                    }
                }
            }
        }
        // Brushfire with 8-neighbour steps (a chamfer distance, within 8 % of Euclidean).
        let max = self.cfg.inflation_radius as f32;
        let (w, h) = (self.width as i64, self.height as i64);
        let mut head = 0;
        while head < self.queue.len() {
            let i = self.queue[head] as usize;
            head += 1;
            let (x, y) = ((i % self.width) as i64, (i / self.width) as i64);
            let d0 = self.distance[i];
            for (dx, dy, step) in [
                (1, 0, 1.0f32),
                (-1, 0, 1.0),
                (0, 1, 1.0),
                (0, -1, 1.0),
                (1, 1, std::f32::consts::SQRT_2),
                (1, -1, std::f32::consts::SQRT_2),
                (-1, 1, std::f32::consts::SQRT_2),
                (-1, -1, std::f32::consts::SQRT_2),
            ] {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= w || ny >= h {
                    continue;
                }
                let j = (ny * w + nx) as usize;
                let d = d0 + step * res;
                if d < self.distance[j] && d <= max + res {
                    self.distance[j] = d;
                    self.queue.push(j as u32);
                }
            }
        }
        let (r_in, k) = (self.cfg.inscribed_radius as f32, self.cfg.cost_scaling as f32);
        for i in 0..self.cost.len() {
            let d = self.distance[i];
            self.cost[i] = if d == 0.0 {
                LETHAL
            } else if d <= r_in {
                INSCRIBED
            } else if d <= max {
                (252.0 * (-k * (d - r_in)).exp()) as u8
            } else {
                0
            };
        }
        self.fingerprint = fingerprint(self.width, self.height, &self.cost);
    }

    /// Every cell's obstacle distance (see [`Costmap::obstacle_distance`]), row by row.
    #[inline]
    pub fn obstacle_distances(&self) -> &[f32] {
        &self.distance
    }

    /// The obstacle distance of cell (`ix`, `iy`) as far as it is known: beyond the inflation
    /// radius and a cell, where [`Costmap::obstacle_distance`] reads infinite, this much (m).
    pub fn known_obstacle_distance(&self, ix: usize, iy: usize) -> f64 {
        self.obstacle_distance(ix, iy)
            .min(self.cfg.inflation_radius + self.cfg.resolution)
    }

    /// Distance from the centre of a cell to the nearest obstacle, up to the inflation
    /// radius (m; infinite beyond).
    pub fn obstacle_distance(&self, ix: usize, iy: usize) -> f64 {
        f64::from(self.distance[iy * self.width + ix])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planning::obstacles::ObstacleField;

    #[test]
    fn inflation_follows_nav2s_law() {
        let cfg = CostmapConfig::default();
        let mut m = Costmap::new(cfg, [0.0, 0.0], [4.0, 4.0]);
        m.add_static_box(&Box2 {
            center: [2.0, 2.0],
            size: [0.2, 0.2],
            yaw: 0.0,
        });
        m.update(0);
        let (ix, iy) = m.cell([2.0, 2.0]).unwrap();
        assert_eq!(m.cost(ix, iy), LETHAL);
        // 0.2 m from the box's face: inscribed.
        let (ix, iy) = m.cell([2.31, 2.0]).unwrap();
        assert_eq!(m.cost(ix, iy), INSCRIBED);
        // 0.5 m from the face: 252 exp(-3 (d - 0.275)), d measured from cell to cell.
        let (ix, iy) = m.cell([2.62, 2.025]).unwrap();
        let d = m.obstacle_distance(ix, iy);
        let want = (252.0 * (-3.0 * (d - 0.275)).exp()) as u8;
        assert_eq!(m.cost(ix, iy), want);
        assert!(want > 50 && want < 200, "{want} at {d} m");
        let (ix, iy) = m.cell([3.9, 3.9]).unwrap();
        assert_eq!(m.cost(ix, iy), 0);
    }

    #[test]
    fn laser_marks_clear_and_fade_and_skip_the_partner() {
        let mut m = Costmap::new(CostmapConfig::default(), [0.0, 0.0], [10.0, 10.0]);
        // Two beams from (1, 5): one hits at 3 m (a person), one at 2 m along +y.
        let ranges = [3.0, 2.0];
        m.add_scan(
            1_000,
            [1.0, 5.0],
            0.0,
            0.0,
            std::f64::consts::FRAC_PI_2,
            &ranges,
            10.0,
            None,
        );
        m.update(1_000);
        let hit = m.cell([4.0, 5.0]).unwrap();
        assert_eq!(m.cost(hit.0, hit.1), LETHAL);
        // The person walks away: the next scan sees through where they were.
        m.add_scan(
            2_000,
            [1.0, 5.0],
            0.0,
            0.0,
            std::f64::consts::FRAC_PI_2,
            &[6.0, 2.0],
            10.0,
            None,
        );
        m.update(2_000);
        assert_eq!(m.cost(hit.0, hit.1), 0, "cleared along the beam");
        // Unseen marks fade after fade_time.
        let side = m.cell([1.0, 7.0]).unwrap();
        assert_eq!(m.cost(side.0, side.1), LETHAL);
        m.update(2_000 + 3_000_000_000);
        assert_eq!(m.cost(side.0, side.1), 0, "faded");
        // The partner's returns are not marked, but the partner's disk is kept out of.
        m.add_scan(5_000_000_000, [1.0, 5.0], 0.0, 0.0, 0.1, &[3.0], 10.0, Some([4.1, 5.0]));
        m.update(5_000_000_000);
        assert_eq!(m.cost(hit.0, hit.1), 0);
        m.set_keep_out(Some(([4.1, 5.0], 0.5)));
        m.update(5_000_000_000);
        assert_eq!(m.cost(hit.0, hit.1), LETHAL);
        m.set_keep_out(None);
        m.update(5_000_000_000);
        assert_eq!(m.cost(hit.0, hit.1), 0);
    }

    #[test]
    fn the_smooth_distance_reads_the_distance_to_an_edge_plus_half_a_cell() {
        // A wall whose face is at x = 1.0, on 5 cm cells: approaching it, the smooth read falls
        // linearly, 1:1 with the true distance, where the nearest-cell read steps by 5 cm.
        let mut m = Costmap::new(CostmapConfig::default(), [0.0, 0.0], [3.0, 3.0]);
        m.add_static_box(&Box2 {
            center: [1.5, 1.5],
            size: [1.0, 2.0],
            yaw: 0.0,
        });
        m.update(0);
        for k in 0..40 {
            let x = 0.55 + k as f64 * 0.01;
            let truth = 1.0 - x;
            let smooth = m.obstacle_distance_smooth([x, 1.5]) - 0.025;
            assert!((smooth - truth).abs() < 1e-6, "at x = {x}: {smooth} against {truth}");
        }
        assert_eq!(m.obstacle_distance_smooth([1.2, 1.5]), 0.0);
        assert_eq!(m.obstacle_distance_smooth([-1.0, 1.5]), 0.0, "off the map");
    }
}
