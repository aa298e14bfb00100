//! The vision task of the paper's section III-B: BODY_25 keypoints from the two views of a
//! calibrated stereo pair to the partner's 3D pose, published at 10 Hz.
//!
//! Per frame: keypoints below the confidence threshold (p_th = 0.65) count as not detected;
//! left and right people are paired by the reprojection error of their common keypoints;
//! each keypoint of a pair is triangulated (DLT, with the paper's optional neighbour
//! averaging) and dropped if its reprojection error exceeds the consistency threshold, so a
//! left/right mismatch never updates the pose; the people go to the world frame with the
//! base's pose at capture and to the tracker, which keeps the partner's identity; the
//! partner's keypoints pass a per-keypoint median filter. The neck (keypoint 1) is the human
//! position. Every `1 / publish_hz` the task emits an estimate with the stamp of the newest
//! frame used and a valid flag per keypoint. Malformed input is a skipped frame counted by
//! reason, never a panic.

pub mod median;
pub mod tracker;
pub mod triangulate;

use median::MedianWindow;
use nalgebra::Vector3;
use serde::Deserialize;
use tracker::{PartnerState, Tracker, TrackerConfig};
use triangulate::{reprojection_error, triangulate_averaged, validate, Projection, ProjectionError};

/// BODY_25 keypoints.
pub const KEYPOINTS: usize = 25;
/// The neck, the human position.
pub const NECK: usize = 1;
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
    /// The neck (the human position), when valid.
    pub position: Option<[f64; 3]>,
    /// Floor velocity of the partner's track (m/s).
    pub velocity: [f64; 2],
    /// People triangulated in the last frame.
    pub people_seen: usize,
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
    tracker: Tracker,
    filters: [MedianWindow; KEYPOINTS],
    filtered_partner: Option<u32>,
    next_publish_ns: Option<u64>,
    publish_period_ns: u64,
    latest: Option<HumanEstimate>,
    skips: SkipCounts,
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
        Ok(Self {
            tracker: Tracker::new(cfg.tracking),
            filters: [MedianWindow::new(cfg.median_window); KEYPOINTS],
            filtered_partner: None,
            next_publish_ns: None,
            publish_period_ns: (1e9 / cfg.publish_hz).round() as u64,
            latest: None,
            skips: SkipCounts::default(),
            cfg,
            p_left,
            p_right,
        })
    }

    /// What was skipped so far.
    pub fn skips(&self) -> SkipCounts {
        self.skips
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
            out[k] = Some(x);
            n += 1;
        }
        n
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
        let mut floor = [[0.0; 2]; MAX_PEOPLE];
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
            let mut world = [None; KEYPOINTS];
            let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
            for k in 0..KEYPOINTS {
                if let Some(x) = &points[k] {
                    let w = to_world(x);
                    world[k] = Some(w);
                    sx += w[0];
                    sy += w[1];
                    n += 1.0;
                }
            }
            // The floor position: the neck's, else the mean of what was seen.
            floor[np] = match world[NECK] {
                Some(w) => [w[0], w[1]],
                None => [sx / n, sy / n],
            };
            people[np] = world;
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
        let mut estimate = HumanEstimate {
            stamp_ns: input.stamp_ns,
            state,
            partner_id: partner.unwrap_or(0),
            keypoints: [[0.0; 3]; KEYPOINTS],
            valid: [false; KEYPOINTS],
            position: None,
            velocity: partner
                .and_then(|id| self.tracker.track(id))
                .map_or([0.0; 2], |t| t.velocity),
            people_seen: np,
        };
        for (k, f) in self.filters.iter().enumerate() {
            if let Some((m, _)) = f.median() {
                estimate.keypoints[k] = m;
                estimate.valid[k] = true;
            }
        }
        if estimate.valid[NECK] {
            estimate.position = Some(estimate.keypoints[NECK]);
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
