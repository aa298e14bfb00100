//! The stereo camera's model in the sim world, with its skeleton detector: a calibrated pair on
//! the robot (the same calibration the vision node reads, from config/cameras/) projecting each
//! person's 25 BODY_25 keypoints through `P_left` and `P_right`, with pixel noise,
//! per-keypoint confidences, dropouts, false positives, the field of view, and no detection of
//! a person closer than `min_distance` (the paper's worker cannot be tracked inside the
//! interaction zone).
//!
//! Frames: the calibration maps points in the robot's base frame (x forward, y left, z up)
//! to pixels.

use crate::calibration::optical_centre;
use crate::devices::StereoCalibration;
use crate::sim::rng::Rng;
use moca_msgs::{Skeleton2d, StereoFrame, View, KEYPOINTS};
use nalgebra::{Matrix3x4, Vector3, Vector4};
use serde::Deserialize;

/// A person's 25 keypoints in the world (m), BODY_25 order.
pub type Skeleton3d = [[f64; 3]; KEYPOINTS];

/// The camera's detector (`[camera]` of a scenario); a key left out takes its default.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraModelConfig {
    /// Frames per second.
    pub rate_hz: f64,
    /// Standard deviation of the keypoints' pixel noise (px).
    pub pixel_noise: f64,
    /// Probability that a keypoint is not detected in a view.
    pub dropout: f64,
    /// Probability per frame and view of a spurious skeleton.
    pub false_positive_rate: f64,
    /// People closer than this (horizontal distance to the camera) are not detected (m).
    pub min_distance: f64,
    /// Nor farther than this (m).
    pub max_distance: f64,
    /// Range of the confidences of detected keypoints.
    pub confidence: [f64; 2],
}

impl Default for CameraModelConfig {
    /// 25 frames per second; the noise and the detector's error rates are assumptions. Nobody
    /// closer than 0.6 m is detected: about where the 0.5 m interaction zone around the hand
    /// begins, seen from the camera 0.2 m behind the hand (the paper cannot track the worker
    /// inside it).
    fn default() -> Self {
        Self {
            rate_hz: 25.0,
            pixel_noise: 1.0,
            dropout: 0.05,
            false_positive_rate: 0.01,
            min_distance: 0.6,
            max_distance: 10.0,
            confidence: [0.5, 0.95],
        }
    }
}

/// A calibration the camera's model cannot image with.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("the stereo calibration has a projection matrix with no optical centre (singular 3x3 block)")]
pub struct SingularCalibration;

/// The camera's model.
#[derive(Debug, Clone)]
pub struct CameraModel {
    cfg: CameraModelConfig,
    calibration: StereoCalibration,
    p: [Matrix3x4<f64>; 2],
    centres: [Vector3<f64>; 2],
    next_capture_ns: u64,
    frame: Box<StereoFrame>,
    fresh: bool,
    rng: Rng,
}

impl CameraModel {
    /// The camera of `calibration` (in the base frame); its first frame is captured at time 0.
    pub fn new(cfg: CameraModelConfig, calibration: StereoCalibration, seed: u64) -> Result<Self, SingularCalibration> {
        let centre = |p: &[[f64; 4]; 3]| optical_centre(p).map(Vector3::from).ok_or(SingularCalibration);
        let matrix = |p: &[[f64; 4]; 3]| Matrix3x4::from_fn(|i, j| p[i][j]);
        Ok(Self {
            p: [matrix(&calibration.p_left), matrix(&calibration.p_right)],
            centres: [centre(&calibration.p_left)?, centre(&calibration.p_right)?],
            calibration,
            next_capture_ns: 0,
            frame: Box::default(),
            fresh: false,
            rng: Rng::new(seed, 0xCA3),
            cfg,
        })
    }

    /// The calibration it images with.
    pub fn calibration(&self) -> StereoCalibration {
        self.calibration
    }

    /// Pixel of a base-frame point in view `v` (0 left, 1 right) and its depth, noiseless.
    pub fn project(&self, v: usize, point: &Vector3<f64>) -> (f64, f64, f64) {
        let x = self.p[v] * Vector4::new(point.x, point.y, point.z, 1.0);
        (x[0] / x[2], x[1] / x[2], x[2])
    }

    fn view(&mut self, v: usize, people: &[Skeleton3d], base_pose: &[f64; 3]) {
        let c = self.cfg;
        let size = self.calibration.size;
        let side = if v == 0 { View::Left } else { View::Right };
        let (s, co) = base_pose[2].sin_cos();
        for person in people {
            // World to base frame.
            let to_base = |p: &[f64; 3]| {
                let (dx, dy) = (p[0] - base_pose[0], p[1] - base_pose[1]);
                Vector3::new(co * dx + s * dy, -s * dx + co * dy, p[2])
            };
            let neck = to_base(&person[1]);
            let d = (neck.x - self.centres[v].x).hypot(neck.y - self.centres[v].y);
            if d < c.min_distance || d > c.max_distance {
                continue;
            }
            let mut skeleton: Skeleton2d = [[0.0; 3]; KEYPOINTS];
            let mut seen = 0;
            for (k, p) in person.iter().enumerate() {
                let (u, w, depth) = self.project(v, &to_base(p));
                let (u, w) = (u + self.rng.normal(c.pixel_noise), w + self.rng.normal(c.pixel_noise));
                let inside = depth > 0.0 && u >= 0.0 && w >= 0.0 && u < f64::from(size[0]) && w < f64::from(size[1]);
                let dropped = self.rng.chance(c.dropout);
                let confidence = self.rng.uniform(c.confidence[0], c.confidence[1]);
                if inside && !dropped {
                    skeleton[k] = [u, w, confidence];
                    seen += 1;
                }
            }
            if seen > 0 {
                self.frame.push(side, skeleton);
            }
        }
        if self.rng.chance(c.false_positive_rate) {
            let mut ghost: Skeleton2d = [[0.0; 3]; KEYPOINTS];
            let (u0, v0) = (
                self.rng.uniform(0.0, f64::from(size[0])),
                self.rng.uniform(0.0, f64::from(size[1])),
            );
            for kp in ghost.iter_mut().take(15) {
                *kp = [
                    u0 + self.rng.normal(30.0),
                    v0 + self.rng.normal(60.0),
                    self.rng.uniform(0.1, 0.5),
                ];
            }
            self.frame.push(side, ghost);
        }
    }

    /// Captures a frame if one is due at `now_ns`: the people's keypoints in the world and the
    /// base's true pose.
    pub fn capture(&mut self, now_ns: u64, people: &[Skeleton3d], base_pose: &[f64; 3]) {
        if now_ns < self.next_capture_ns {
            return;
        }
        let period = (1e9 / self.cfg.rate_hz).round() as u64;
        self.next_capture_ns += period;
        *self.frame = StereoFrame::default();
        self.view(0, people, base_pose);
        self.view(1, people, base_pose);
        self.fresh = true;
    }

    /// The frame captured since the last call, if any (its header left for its writer).
    pub fn take_frame(&mut self) -> Option<&mut StereoFrame> {
        std::mem::take(&mut self.fresh).then_some(&mut *self.frame)
    }
}
