//! The simulated stereo camera with its skeleton detector: an rc_visard-like pair on the
//! robot (0.16 m baseline, configurable intrinsics) projecting each person's 25 BODY_25
//! keypoints through `P_left` and `P_right`, with pixel noise, per-keypoint confidences,
//! dropouts, false positives, the field of view, and no detection of a person closer than
//! `min_distance` (the paper's worker cannot be tracked inside the interaction zone).
//!
//! Frames: the calibration maps points in the robot's base frame (x forward, y left, z up)
//! to pixels; the cameras look along the base's x axis from `mount`, the right one
//! `baseline` to the right of the left one.

use crate::devices::{HalError, Skeleton2d, StereoCalibration, StereoCamera, StereoFrame, ViewDetections, KEYPOINTS};
use crate::sim::rng::Rng;
use nalgebra::{Matrix3, Matrix3x4, Rotation3, Vector3, Vector4};
use serde::Deserialize;

/// A person's 25 keypoints in the world (m), BODY_25 order.
pub type Skeleton3d = [[f64; 3]; KEYPOINTS];

/// The camera's parameters (`[camera]` of a scenario); a key left out takes its default.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimCameraConfig {
    /// Frames per second.
    pub rate_hz: f64,
    /// Left camera's optical centre in the base frame (m).
    pub mount_xyz: [f64; 3],
    /// Its orientation: roll, pitch, yaw of the viewing direction from the base's x axis.
    pub mount_rpy: [f64; 3],
    /// Distance between the optical centres (m).
    pub baseline: f64,
    /// Image size (px).
    pub size: [u32; 2],
    /// Focal lengths (px).
    pub focal: [f64; 2],
    /// Principal point (px).
    pub principal: [f64; 2],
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

impl Default for SimCameraConfig {
    /// An rc_visard 160-like pair (0.16 m baseline, about 61 x 48 degrees at 1280 x 960); the
    /// mount, the noise and the detector's error rates are assumptions. Nobody closer than
    /// 0.6 m is detected: about where the 0.5 m interaction zone around the hand begins, seen
    /// from the camera 0.2 m behind the hand (the paper cannot track the worker inside it).
    fn default() -> Self {
        Self {
            rate_hz: 25.0,
            mount_xyz: [0.25, 0.08, 1.1],
            mount_rpy: [0.0, 0.1, 0.0],
            baseline: 0.16,
            size: [1280, 960],
            focal: [1085.0, 1085.0],
            principal: [640.0, 480.0],
            pixel_noise: 1.0,
            dropout: 0.05,
            false_positive_rate: 0.01,
            min_distance: 0.6,
            max_distance: 10.0,
            confidence: [0.5, 0.95],
        }
    }
}

/// The simulated camera.
#[derive(Debug, Clone)]
pub struct SimCamera {
    cfg: SimCameraConfig,
    p: [Matrix3x4<f64>; 2],
    centres: [Vector3<f64>; 2],
    next_capture_ns: u64,
    pending: Option<StereoFrame>,
    rng: Rng,
}

impl SimCamera {
    /// The camera; its first frame is captured at time 0.
    pub fn new(cfg: SimCameraConfig, seed: u64) -> Self {
        // Optical axes: z forward (the base's x), x right (-y), y down (-z), then the mount's
        // rotation of the viewing direction.
        let optical_from_base = Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0);
        let view = Rotation3::from_euler_angles(cfg.mount_rpy[0], cfg.mount_rpy[1], cfg.mount_rpy[2]);
        let r = optical_from_base * view.matrix().transpose();
        let k = Matrix3::new(
            cfg.focal[0],
            0.0,
            cfg.principal[0],
            0.0,
            cfg.focal[1],
            cfg.principal[1],
            0.0,
            0.0,
            1.0,
        );
        let left = Vector3::from(cfg.mount_xyz);
        // The right camera sits `baseline` along the left camera's x axis (to its right).
        let right = left + r.transpose() * Vector3::new(cfg.baseline, 0.0, 0.0);
        let projection = |c: &Vector3<f64>| {
            let mut rt = Matrix3x4::zeros();
            rt.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
            rt.set_column(3, &(-(r * c)));
            k * rt
        };
        Self {
            p: [projection(&left), projection(&right)],
            centres: [left, right],
            next_capture_ns: 0,
            pending: None,
            rng: Rng::new(seed, 0xCA3),
            cfg,
        }
    }

    /// Pixel of a base-frame point in view `v` (0 left, 1 right) and its depth, noiseless.
    pub fn project(&self, v: usize, point: &Vector3<f64>) -> (f64, f64, f64) {
        let x = self.p[v] * Vector4::new(point.x, point.y, point.z, 1.0);
        (x[0] / x[2], x[1] / x[2], x[2])
    }

    fn view(&mut self, v: usize, people: &[Skeleton3d], base_pose: &[f64; 3]) -> ViewDetections {
        let c = self.cfg;
        let mut out = ViewDetections::default();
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
                let inside =
                    depth > 0.0 && u >= 0.0 && w >= 0.0 && u < f64::from(c.size[0]) && w < f64::from(c.size[1]);
                let dropped = self.rng.chance(c.dropout);
                let confidence = self.rng.uniform(c.confidence[0], c.confidence[1]);
                if inside && !dropped {
                    skeleton[k] = [u, w, confidence];
                    seen += 1;
                }
            }
            if seen > 0 {
                out.push(skeleton);
            }
        }
        if self.rng.chance(c.false_positive_rate) {
            let mut ghost: Skeleton2d = [[0.0; 3]; KEYPOINTS];
            let (u0, v0) = (
                self.rng.uniform(0.0, f64::from(c.size[0])),
                self.rng.uniform(0.0, f64::from(c.size[1])),
            );
            for kp in ghost.iter_mut().take(15) {
                *kp = [
                    u0 + self.rng.normal(30.0),
                    v0 + self.rng.normal(60.0),
                    self.rng.uniform(0.1, 0.5),
                ];
            }
            out.push(ghost);
        }
        out
    }

    /// Captures a frame if one is due at `now_ns`: the people's keypoints in the world and the
    /// base's true pose.
    pub fn capture(&mut self, now_ns: u64, people: &[Skeleton3d], base_pose: &[f64; 3]) {
        if now_ns < self.next_capture_ns {
            return;
        }
        let period = (1e9 / self.cfg.rate_hz).round() as u64;
        self.next_capture_ns += period;
        let left = self.view(0, people, base_pose);
        let right = self.view(1, people, base_pose);
        self.pending = Some(StereoFrame {
            left,
            right,
            stamp_ns: now_ns,
        });
    }
}

impl StereoCamera for SimCamera {
    fn calibration(&self) -> StereoCalibration {
        let rows = |m: &Matrix3x4<f64>| {
            let mut out = [[0.0; 4]; 3];
            for (r, row) in out.iter_mut().enumerate() {
                for (c, x) in row.iter_mut().enumerate() {
                    *x = m[(r, c)];
                }
            }
            out
        };
        StereoCalibration {
            p_left: rows(&self.p[0]),
            p_right: rows(&self.p[1]),
            size: self.cfg.size,
        }
    }

    fn read_frame(&mut self) -> Result<Option<StereoFrame>, HalError> {
        Ok(self.pending.take())
    }
}
