//! The simulated stereo camera against stereo geometry: noiseless projections triangulate
//! back to the keypoints (linear DLT, as OpenCV's triangulatePoints, written here
//! independently of the vision task), and with pixel noise the depth error grows with the
//! square of the distance, sigma_Z = Z^2 sqrt(2) sigma_px / (f B).

use moca_hal::calibration::{in_base_frame, CameraMount};
use moca_hal::sim::camera::{CameraModel, CameraModelConfig, Skeleton3d};
use moca_msgs::{View, KEYPOINTS};
use nalgebra::{Matrix4, Vector3};

/// The focal length (px) and the baseline (m) of the camera the tests image with.
const F: f64 = 1085.0;
const B: f64 = 0.16;

fn dlt(p1: &[[f64; 4]; 3], p2: &[[f64; 4]; 3], a: (f64, f64), b: (f64, f64)) -> Vector3<f64> {
    let row = |p: &[[f64; 4]; 3], x: f64, r: usize| [0, 1, 2, 3].map(|c| x * p[2][c] - p[r][c]);
    let rows = [row(p1, a.0, 0), row(p1, a.1, 1), row(p2, b.0, 0), row(p2, b.1, 1)];
    let m = Matrix4::from_fn(|r, c| rows[r][c]);
    let svd = m.svd(false, true);
    let vt = svd.v_t.unwrap();
    // The right singular vector of the smallest singular value.
    let k = (0..4)
        .min_by(|x, y| svd.singular_values[*x].total_cmp(&svd.singular_values[*y]))
        .unwrap();
    let x = vt.row(k);
    Vector3::new(x[0] / x[3], x[1] / x[3], x[2] / x[3])
}

/// A standing person: 25 points spread over a body at `distance` ahead of the camera.
fn person(distance: f64) -> Skeleton3d {
    let mut s = [[0.0; 3]; KEYPOINTS];
    for (k, p) in s.iter_mut().enumerate() {
        let t = k as f64 / (KEYPOINTS - 1) as f64;
        *p = [distance + 0.1 * (t * 7.0).sin(), 0.3 * (t * 11.0).cos(), 0.1 + 1.6 * t];
    }
    s
}

/// A level camera 1 m above the base's origin: 1280 x 960 px, focal length `F`, baseline `B`.
fn camera(noise: f64, seed: u64) -> CameraModel {
    let k = |tx: f64| [[F, 0.0, 640.0, tx], [0.0, F, 480.0, 0.0], [0.0, 0.0, 1.0, 0.0]];
    let mount = CameraMount {
        xyz: [0.0, 0.0, 1.0],
        rpy: [0.0; 3],
    };
    CameraModel::new(
        CameraModelConfig {
            pixel_noise: noise,
            dropout: 0.0,
            false_positive_rate: 0.0,
            ..CameraModelConfig::default()
        },
        in_base_frame(&k(0.0), &k(-F * B), [1280, 960], &mount),
        seed,
    )
    .unwrap()
}

#[test]
fn noiseless_projections_triangulate_to_the_keypoints() {
    let mut cam = camera(0.0, 1);
    let cal = cam.calibration();
    let mut checked = 0;
    for (k, distance) in [1.5, 3.0, 6.0, 9.0].into_iter().enumerate() {
        let truth = person(distance);
        cam.capture(k as u64 * 40_000_000, &[truth], &[0.0, 0.0, 0.0]);
        let frame = *cam.take_frame().expect("a frame every 40 ms");
        let (l, r) = (
            &frame.people(View::Left).unwrap()[0],
            &frame.people(View::Right).unwrap()[0],
        );
        for i in 0..KEYPOINTS {
            if l[i][2] == 0.0 || r[i][2] == 0.0 {
                continue; // out of the field of view
            }
            let x = dlt(&cal.p_left, &cal.p_right, (l[i][0], l[i][1]), (r[i][0], r[i][1]));
            let err = (x - Vector3::from(truth[i])).norm();
            assert!(err < 1e-9, "keypoint {i} at {distance} m: {err}");
            checked += 1;
        }
    }
    assert!(checked > 60, "{checked} keypoints checked");
}

#[test]
fn depth_error_grows_as_stereo_geometry_predicts() {
    let sigma = 1.0;
    let mut last = 0.0;
    for distance in [2.0, 4.0, 6.0, 8.0] {
        let mut cam = camera(sigma, 7);
        let cal = cam.calibration();
        let truth = person(distance);
        let mut sum_sq = 0.0;
        let mut n = 0;
        for frame_index in 0..400u64 {
            cam.capture(frame_index * 40_000_000, &[truth], &[0.0, 0.0, 0.0]);
            let f = *cam.take_frame().unwrap();
            let (l, r) = (&f.people(View::Left).unwrap()[0], &f.people(View::Right).unwrap()[0]);
            for i in 0..KEYPOINTS {
                if l[i][2] > 0.0 && r[i][2] > 0.0 {
                    let x = dlt(&cal.p_left, &cal.p_right, (l[i][0], l[i][1]), (r[i][0], r[i][1]));
                    sum_sq += (x.x - truth[i][0]).powi(2);
                    n += 1;
                }
            }
        }
        let rms = (sum_sq / n as f64).sqrt();
        let predicted = distance * distance * 2f64.sqrt() * sigma / (F * B);
        let ratio = rms / predicted;
        eprintln!("Z = {distance} m: depth RMS {rms:.4} m, predicted {predicted:.4} m, ratio {ratio:.3}");
        assert!(ratio > 0.85 && ratio < 1.2, "at {distance} m: {rms} vs {predicted}");
        assert!(rms > last);
        last = rms;
    }
}

#[test]
fn nobody_is_seen_inside_the_minimum_distance_or_outside_the_view() {
    let mut cam = camera(0.0, 1);
    cam.capture(0, &[person(0.5)], &[0.0, 0.0, 0.0]);
    assert_eq!(cam.take_frame().unwrap().left_count, 0);
    // Behind the robot.
    cam.capture(40_000_000, &[person(-3.0)], &[0.0, 0.0, 0.0]);
    assert_eq!(cam.take_frame().unwrap().left_count, 0);
    // Turning the base toward the person brings them in view: world (0, 3) seen at yaw 90 deg.
    let mut p = person(0.0);
    for k in p.iter_mut() {
        *k = [k[1], k[0] + 3.0, k[2]];
    }
    cam.capture(80_000_000, &[p], &[0.0, 0.0, std::f64::consts::FRAC_PI_2]);
    assert_eq!(cam.take_frame().unwrap().left_count, 1);
    // Between two capture times, no new frame.
    cam.capture(90_000_000, &[p], &[0.0, 0.0, 0.0]);
    assert!(cam.take_frame().is_none());
}
