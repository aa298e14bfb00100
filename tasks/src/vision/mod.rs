//! The vision task of the paper's section III-B: BODY_25 keypoints from the two views of a
//! calibrated stereo pair to the partner's 3D pose, published at 10 Hz.
//!
//! Per frame: keypoints below the confidence threshold (p_th = 0.65) count as not detected;
//! left and right people are paired by the reprojection error of their common keypoints;
//! each keypoint of a pair is triangulated (DLT, with the paper's optional neighbour
//! averaging) and dropped if its reprojection error exceeds the consistency threshold, so a
//! left/right mismatch never updates the pose; the people go to the world frame with the
//! base's pose at capture and to the tracker, which keeps the partner's identity; the
//! partner's keypoints pass a per-keypoint median filter.
//!
//! Where a person stands is their body's axis on the floor, from every torso keypoint seen
//! (the neck, the hips' centre, the midpoints of the shoulders and of the hips: a standing
//! person's are above one another), so the worker stays placed when the neck leaves the top
//! of the image; with no torso keypoint, the mean of what was seen. Its covariance is the
//! stereo error's: along the line of sight it grows with the square of the range, at the
//! pixel noise the task measures from the two views' disagreement. The partner's position is
//! their track's (a Kalman filter), predicted through short gaps.
//!
//! Every `1 / publish_hz` the task emits an estimate with the stamp of the newest frame used
//! and a valid flag per keypoint. Malformed input is a skipped frame counted by reason, never
//! a panic.

pub mod laser;
pub mod median;
pub mod tracker;
pub mod triangulate;

use crate::planning::costmap::Box2;
use median::MedianWindow;
use nalgebra::Vector3;
use serde::Deserialize;
use tracker::{Observation, PartnerState, Tracker, TrackerConfig};
use triangulate::{
    reprojection_error, reprojection_sq, triangulate_averaged, validate, Projection, ProjectionError, StereoGeometry,
};

/// BODY_25 keypoints.
pub const KEYPOINTS: usize = 25;
/// The neck.
pub const NECK: usize = 1;
/// The keypoints on a standing person's axis: neck, mid-hip.
const AXIS: [usize; 2] = [1, 8];
/// Pairs whose midpoint is on the axis: the shoulders, the hips.
const AXIS_PAIRS: [(usize, usize); 2] = [(2, 5), (9, 12)];
/// How far a standing person's torso keypoints stray from their axis on the floor (m, one
/// standard deviation: a lean, a turned torso).
const AXIS_SIGMA: f64 = 0.05;
/// How far the mean of any keypoints strays from the axis (m; arms and legs swing).
const BODY_SIGMA: f64 = 0.2;
/// Keypoints whose errors count as independent at most when averaged (a detector's errors on
/// one person correlate).
const INDEPENDENT_KEYPOINTS: f64 = 4.0;
/// Shoulder widths are measured only where the depth error is below this (m).
const WIDTH_DEPTH_SIGMA: f64 = 0.03;
/// The weight of one keypoint in the running estimate of the pixel noise.
const NOISE_GAIN: f64 = 0.002;
/// People per view at most.
pub const MAX_PEOPLE: usize = 8;

/// One person in one view: per keypoint `(u, v, confidence)`, `(0, 0, 0)` if not detected.
pub type Skeleton2d = [[f64; 3]; KEYPOINTS];

/// The vision task's parameters (`[vision]` in config/moca.toml); a key left out takes its
/// default.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VisionConfig {
    /// Keypoints with a lower confidence are not detected (the paper's p_th).
    pub confidence_threshold: f64,
    /// Neighbour averaging radius in pixels (1: the 3x3 neighbourhood; 0: off).
    pub neighbour_radius: i32,
    /// Largest reprojection error of a consistent keypoint (px).
    pub max_reprojection_px: f64,
    /// Common keypoints needed to pair a left and a right person.
    pub min_common_keypoints: usize,
    /// Median window (frames).
    pub median_window: usize,
    /// Output rate (Hz).
    pub publish_hz: f64,
    /// The keypoints' pixel noise (px, one standard deviation per coordinate) until the task
    /// has measured it from the two views' disagreement.
    pub pixel_noise: f64,
    /// The tracker.
    pub tracking: TrackerConfig,
}

impl Default for VisionConfig {
    fn default() -> Self {
        Self {
            confidence_threshold: 0.65,
            neighbour_radius: 1,
            max_reprojection_px: 6.0,
            min_common_keypoints: 4,
            median_window: 5,
            publish_hz: 10.0,
            pixel_noise: 1.0,
            tracking: TrackerConfig::default(),
        }
    }
}

/// One stereo frame of detections, with the base's pose when it was captured.
#[derive(Debug, Clone, Copy)]
pub struct VisionInput<'a> {
    /// Left view's people.
    pub left: &'a [Skeleton2d],
    /// Right view's people.
    pub right: &'a [Skeleton2d],
    /// Capture time (ns).
    pub stamp_ns: u64,
    /// Base pose (x, y, yaw) in the world at capture; the calibration maps base-frame points.
    pub base_pose: [f64; 3],
}

/// Why frames or keypoints were not used, counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SkipCounts {
    /// Frames with a non-finite number in them (the offending people skipped).
    pub non_finite: u64,
    /// People seen in one view without a consistent partner in the other.
    pub unpaired: u64,
    /// Keypoints dropped by the left/right consistency check.
    pub inconsistent_keypoints: u64,
    /// People with more than `MAX_PEOPLE` per view, ignored.
    pub too_many_people: u64,
}

/// The published estimate of the partner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HumanEstimate {
    /// Stamp of the newest frame the estimate uses (ns).
    pub stamp_ns: u64,
    /// Tracking state.
    pub state: PartnerState,
    /// The partner's track id (0: none).
    pub partner_id: u32,
    /// Filtered keypoints in the world (m).
    pub keypoints: [[f64; 3]; KEYPOINTS],
    /// Which keypoints are valid.
    pub valid: [bool; KEYPOINTS],
    /// Where the partner stands on the floor (world, m): their track at `stamp_ns`, also
    /// while coasting and, the last known, when lost.
    pub position: Option<[f64; 2]>,
    /// The position's standard deviation along its worst axis (m).
    pub position_sigma: f64,
    /// When the camera last saw the partner (ns; 0: never).
    pub seen_ns: u64,
    /// Floor velocity of the partner's track (m/s).
    pub velocity: [f64; 2],
    /// People triangulated in the last frame.
    pub people_seen: usize,
    /// Every person the tracker follows (the partner among them), predicted to `stamp_ns`
    /// (world, m), `people_count` of them.
    pub people: [[f64; 2]; tracker::MAX_TRACKS],
    /// See `people`.
    pub people_count: usize,
}

/// A configuration the task refuses, naming the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VisionError {
    /// A parameter out of range.
    #[error("vision `{key}`: {reason}")]
    Range {
        /// Key.
        key: &'static str,
        /// What it must be.
        reason: &'static str,
    },
    /// A projection matrix that is not a camera.
    #[error("{view} projection matrix: {error}")]
    Projection {
        /// "left" or "right".
        view: &'static str,
        /// Why.
        error: ProjectionError,
    },
}

/// The vision task.
pub struct VisionTask {
    cfg: VisionConfig,
    p_left: Projection,
    p_right: Projection,
    geometry: StereoGeometry,
    /// The running estimate of the pixel noise's variance (px^2).
    noise_var: f64,
    tracker: Tracker,
    filters: [MedianWindow; KEYPOINTS],
    filtered_partner: Option<u32>,
    next_publish_ns: Option<u64>,
    publish_period_ns: u64,
    latest: Option<HumanEstimate>,
    skips: SkipCounts,
    /// The known map's obstacles: the laser's returns on them are not people.
    known: Vec<Box2>,
}

fn finite_person(p: &Skeleton2d) -> bool {
    p.iter().flatten().all(|v| v.is_finite())
}

impl VisionTask {
    /// For the calibration `(P_left, P_right)`.
    pub fn new(cfg: VisionConfig, p_left: Projection, p_right: Projection) -> Result<Self, VisionError> {
        validate(&p_left).map_err(|error| VisionError::Projection { view: "left", error })?;
        validate(&p_right).map_err(|error| VisionError::Projection { view: "right", error })?;
        let range = |key, reason| Err(VisionError::Range { key, reason });
        if !(0.0..=1.0).contains(&cfg.confidence_threshold) {
            return range("confidence_threshold", "must be in [0, 1]");
        }
        if !(0..=5).contains(&cfg.neighbour_radius) {
            return range("neighbour_radius", "must be in 0..=5 px");
        }
        if !(cfg.max_reprojection_px.is_finite() && cfg.max_reprojection_px > 0.0) {
            return range("max_reprojection_px", "must be > 0");
        }
        if cfg.min_common_keypoints == 0 || cfg.min_common_keypoints > KEYPOINTS {
            return range("min_common_keypoints", "must be in 1..=25");
        }
        if cfg.median_window == 0 || cfg.median_window > median::MAX_WINDOW {
            return range("median_window", "must be in 1..=15 frames");
        }
        if !(cfg.publish_hz.is_finite() && cfg.publish_hz > 0.0) {
            return range("publish_hz", "must be > 0");
        }
        if !(cfg.pixel_noise.is_finite() && cfg.pixel_noise > 0.0) {
            return range("pixel_noise", "must be > 0 px");
        }
        if let Err((key, reason)) = cfg.tracking.validate() {
            return range(key, reason);
        }
        let geometry = StereoGeometry::of(&p_left, &p_right).ok_or(VisionError::Projection {
            view: "right",
            error: ProjectionError::Singular,
        })?;
        Ok(Self {
            geometry,
            noise_var: cfg.pixel_noise * cfg.pixel_noise,
            tracker: Tracker::new(cfg.tracking),
            filters: [MedianWindow::new(cfg.median_window); KEYPOINTS],
            filtered_partner: None,
            next_publish_ns: None,
            publish_period_ns: (1e9 / cfg.publish_hz).round() as u64,
            latest: None,
            skips: SkipCounts::default(),
            known: Vec::new(),
            cfg,
            p_left,
            p_right,
        })
    }

    /// With the known map's obstacles (the laser's returns on them are not people).
    pub fn with_known_obstacles(mut self, boxes: &[Box2]) -> Self {
        self.known = boxes.to_vec();
        self
    }

    /// One laser scan at `stamp_ns` from a laser at `sensor` (x, y, yaw in the world): the
    /// people in it keep their tracks placed where the camera does not see them.
    pub fn range(&mut self, stamp_ns: u64, scan: &laser::Scan, sensor: [f64; 3]) {
        if !sensor.iter().all(|v| v.is_finite()) {
            self.skips.non_finite += 1;
            return;
        }
        let mut people = [Observation::at([0.0; 2], 0.0); MAX_PEOPLE * 2];
        let n = laser::people_in_scan(scan, sensor, &self.known, &mut people);
        self.tracker.update_ranged(stamp_ns, &people[..n]);
    }

    /// What was skipped so far.
    pub fn skips(&self) -> SkipCounts {
        self.skips
    }

    /// The pixel noise measured so far (px, one standard deviation per coordinate).
    pub fn pixel_noise(&self) -> f64 {
        self.noise_var.sqrt()
    }

    /// The tracker (for reports and tests).
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// Forgets the partner: the next confirmed person closest to the robot becomes it.
    pub fn release_partner(&mut self) {
        self.tracker.release_partner();
    }

    /// Forgets the partner; the next one must be confirmed within `radius` (m) of `center`
    /// (x, y in the world), the closest to it.
    pub fn release_partner_near(&mut self, center: [f64; 2], radius: f64) {
        self.tracker.release_partner_near(center, radius);
    }

    /// Whether keypoint `k` of `p` counts as detected.
    fn detected(&self, p: &Skeleton2d, k: usize) -> bool {
        p[k][2] >= self.cfg.confidence_threshold && p[k][2] > 0.0
    }

    /// Triangulates the consistent keypoints of a left/right pair; returns the count.
    fn triangulate_pair(
        &mut self,
        l: &Skeleton2d,
        r: &Skeleton2d,
        out: &mut [Option<Vector3<f64>>; KEYPOINTS],
    ) -> usize {
        let mut n = 0;
        for k in 0..KEYPOINTS {
            out[k] = None;
            if !(self.detected(l, k) && self.detected(r, k)) {
                continue;
            }
            let (a, b) = ((l[k][0], l[k][1]), (r[k][0], r[k][1]));
            let Some(x) = triangulate_averaged(&self.p_left, &self.p_right, a, b, self.cfg.neighbour_radius) else {
                continue;
            };
            if reprojection_error(&self.p_left, &self.p_right, &x, a, b)
                > self.cfg.max_reprojection_px + self.cfg.neighbour_radius as f64
            {
                self.skips.inconsistent_keypoints += 1;
                continue;
            }
            let sq = reprojection_sq(&self.p_left, &self.p_right, &x, a, b);
            self.noise_var += NOISE_GAIN * (sq - self.noise_var);
            out[k] = Some(x);
            n += 1;
        }
        n
    }

    /// The floor observation of a person triangulated at `points` (base frame) on a base at
    /// `pose`: the mean of their axis points, with the stereo error's covariance in the world.
    fn observe(&self, points: &[Option<Vector3<f64>>; KEYPOINTS], pose: &[f64; 3]) -> Option<Observation> {
        let axis = AXIS.iter().filter_map(|&k| points[k]).chain(
            AXIS_PAIRS
                .iter()
                .filter_map(|&(a, b)| Some((points[a]? + points[b]?) * 0.5)),
        );
        let (sum, n) = axis.fold((Vector3::zeros(), 0.0), |(s, n), x| (s + x, n + 1.0));
        let (sum, n, body) = if n > 0.0 {
            (sum, n, AXIS_SIGMA)
        } else {
            let (s, n) = points
                .iter()
                .flatten()
                .fold((Vector3::zeros(), 0.0), |(s, n), x| (s + x, n + 1.0));
            (s, n, BODY_SIGMA)
        };
        if n == 0.0 {
            return None;
        }
        let mean = sum / n;
        // The line of sight on the floor, in the base frame, then the world.
        let sight = mean - self.geometry.centre;
        let range = sight.norm();
        let (along, across) = self.geometry.point_sigmas(range, self.pixel_noise());
        let independent = n.min(INDEPENDENT_KEYPOINTS);
        let (va, vc) = (
            along * along / independent + body * body,
            across * across / independent + body * body,
        );
        let (s, c) = pose[2].sin_cos();
        let flat = sight.x.hypot(sight.y).max(1e-9);
        let (ux, uy) = (sight.x / flat, sight.y / flat);
        let u = [c * ux - s * uy, s * ux + c * uy];
        let covariance = [
            [va * u[0] * u[0] + vc * u[1] * u[1], (va - vc) * u[0] * u[1]],
            [(va - vc) * u[0] * u[1], va * u[1] * u[1] + vc * u[0] * u[0]],
        ];
        let width_ok = along < WIDTH_DEPTH_SIGMA;
        Some(Observation {
            position: [pose[0] + c * mean.x - s * mean.y, pose[1] + s * mean.x + c * mean.y],
            covariance,
            height: points[NECK].map(|x| x.z),
            shoulder_width: match (points[2], points[5]) {
                (Some(a), Some(b)) if width_ok => Some((a - b).norm()),
                _ => None,
            },
        })
    }

    /// One frame; returns the estimate when one is due (every `1 / publish_hz`).
    pub fn step(&mut self, input: &VisionInput) -> Option<HumanEstimate> {
        let nl = input.left.len().min(MAX_PEOPLE);
        let nr = input.right.len().min(MAX_PEOPLE);
        if input.left.len() > MAX_PEOPLE || input.right.len() > MAX_PEOPLE {
            self.skips.too_many_people += 1;
        }
        let finite_pose = input.base_pose.iter().all(|v| v.is_finite());
        if !finite_pose {
            self.skips.non_finite += 1;
        }
        // Pair left and right people: the cost is the mean reprojection error of their
        // common keypoints (plain DLT), greedy by cost.
        let mut costs = [(f64::INFINITY, 0usize, 0usize); MAX_PEOPLE * MAX_PEOPLE];
        let mut count = 0;
        let mut any_non_finite = false;
        for (i, l) in input.left[..nl].iter().enumerate() {
            if !finite_person(l) {
                any_non_finite = true;
                continue;
            }
            for (j, r) in input.right[..nr].iter().enumerate() {
                if !finite_person(r) {
                    any_non_finite = true;
                    continue;
                }
                let (mut sum, mut n) = (0.0, 0);
                for k in 0..KEYPOINTS {
                    if self.detected(l, k) && self.detected(r, k) {
                        let (a, b) = ((l[k][0], l[k][1]), (r[k][0], r[k][1]));
                        if let Some(x) = triangulate::triangulate(&self.p_left, &self.p_right, a, b) {
                            sum += reprojection_error(&self.p_left, &self.p_right, &x, a, b);
                            n += 1;
                        }
                    }
                }
                if n >= self.cfg.min_common_keypoints {
                    let mean = sum / n as f64;
                    if mean <= self.cfg.max_reprojection_px {
                        costs[count] = (mean, i, j);
                        count += 1;
                    }
                }
            }
        }
        if any_non_finite {
            self.skips.non_finite += 1;
        }
        let costs = &mut costs[..count];
        costs.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        let (mut used_l, mut used_r) = ([false; MAX_PEOPLE], [false; MAX_PEOPLE]);
        let mut people = [[None; KEYPOINTS]; MAX_PEOPLE];
        let mut floor = [Observation::at([0.0; 2], 0.0); MAX_PEOPLE];
        let mut np = 0;
        let (s, c) = input.base_pose[2].sin_cos();
        let to_world = |x: &Vector3<f64>| {
            [
                input.base_pose[0] + c * x.x - s * x.y,
                input.base_pose[1] + s * x.x + c * x.y,
                x.z,
            ]
        };
        for &(_, i, j) in costs.iter() {
            if used_l[i] || used_r[j] || !finite_pose {
                continue;
            }
            used_l[i] = true;
            used_r[j] = true;
            let mut points = [None; KEYPOINTS];
            if self.triangulate_pair(&input.left[i], &input.right[j], &mut points) < self.cfg.min_common_keypoints {
                continue;
            }
            let Some(observation) = self.observe(&points, &input.base_pose) else {
                continue;
            };
            floor[np] = observation;
            people[np] = points.map(|x| x.as_ref().map(to_world));
            np += 1;
        }
        self.skips.unpaired += (nl - used_l[..nl].iter().filter(|u| **u).count()) as u64
            + (nr - used_r[..nr].iter().filter(|u| **u).count()) as u64;

        let mut assigned = [0u32; MAX_PEOPLE];
        let state = self.tracker.update(
            input.stamp_ns,
            &floor[..np],
            [input.base_pose[0], input.base_pose[1]],
            &mut assigned,
        );
        let partner = self.tracker.partner_id();
        if partner != self.filtered_partner {
            for f in &mut self.filters {
                f.clear();
            }
            self.filtered_partner = partner;
        }
        let seen = partner.and_then(|id| assigned[..np].iter().position(|a| *a == id));
        for (k, f) in self.filters.iter_mut().enumerate() {
            f.push(seen.and_then(|p| people[p][k]));
        }
        let placed = self.tracker.partner_at(input.stamp_ns);
        let mut estimate = HumanEstimate {
            stamp_ns: input.stamp_ns,
            state,
            partner_id: partner.unwrap_or(0),
            keypoints: [[0.0; 3]; KEYPOINTS],
            valid: [false; KEYPOINTS],
            position: placed.map(|(p, _)| p),
            position_sigma: placed.map_or(f64::NAN, |(_, c)| worst_sigma(&c)),
            seen_ns: partner
                .and_then(|id| self.tracker.track(id))
                .map_or(0, |t| t.last_seen_ns),
            velocity: partner
                .and_then(|id| self.tracker.track(id))
                .map_or([0.0; 2], |t| t.velocity),
            people_seen: np,
            people: [[0.0; 2]; tracker::MAX_TRACKS],
            people_count: 0,
        };
        for (slot, t) in estimate.people.iter_mut().zip(self.tracker.tracks()) {
            *slot = t.predicted(input.stamp_ns, self.cfg.tracking.acceleration_noise).0;
            estimate.people_count += 1;
        }
        for (k, f) in self.filters.iter().enumerate() {
            if let Some((m, _)) = f.median() {
                estimate.keypoints[k] = m;
                estimate.valid[k] = true;
            }
        }
        self.latest = Some(estimate);
        let due = *self.next_publish_ns.get_or_insert(input.stamp_ns);
        if input.stamp_ns >= due {
            self.next_publish_ns =
                Some(due + self.publish_period_ns * ((input.stamp_ns - due) / self.publish_period_ns + 1));
            return self.latest;
        }
        None
    }
}

/// The standard deviation along the worst axis of a 2x2 covariance.
pub fn worst_sigma(c: &[[f64; 2]; 2]) -> f64 {
    let (a, b, d) = (c[0][0], c[0][1], c[1][1]);
    let mean = (a + d) / 2.0;
    (mean + ((a - d) / 2.0).hypot(b)).max(0.0).sqrt()
}
