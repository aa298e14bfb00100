//! `moca vision replay` on recordings in OpenPose's format: the sim camera's detections of
//! people walking, written as `--write_json` files, with a KITTI-style calibration; the CSV
//! track's neck follows the person, and the track CSV places the partner on the floor where
//! they truly stood, through a bystander's crossing.

mod common;

use common::{write_openpose_view, MOCA};
use moca::config::MocaConfig;
use moca_hal::devices::StereoCalibration;
use moca_hal::sim::camera::{CameraModel, CameraModelConfig, Skeleton3d};
use moca_hal::sim::world::skeleton;
use moca_msgs::View;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The projections of a stereo pair as a KITTI `calib_cam_to_cam.txt`.
fn kitti(p_left: &[[f64; 4]; 3], p_right: &[[f64; 4]; 3]) -> String {
    let row = |p: &[[f64; 4]; 3]| {
        p.iter()
            .flatten()
            .map(|v| format!("{v:e}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    format!("P_rect_00: {}\nP_rect_01: {}\n", row(p_left), row(p_right))
}

/// A recording under the temporary directory: both views' OpenPose files and the shipped
/// cameras' calibration (with their mount: the points come out in the base's frame).
struct Recording {
    root: PathBuf,
    left: PathBuf,
    right: PathBuf,
    calib: PathBuf,
    cal: StereoCalibration,
}

impl Recording {
    /// `frames` frames at 25 Hz of the people `scene` places at each frame's time, as the sim
    /// camera with `camera`'s errors and `seed` detects them.
    fn write(
        name: &str,
        camera: CameraModelConfig,
        seed: u64,
        frames: usize,
        mut scene: impl FnMut(f64) -> Vec<Skeleton3d>,
    ) -> Self {
        let root = std::env::temp_dir().join(format!("moca-{name}-{}", std::process::id()));
        let (left, right) = (root.join("left"), root.join("right"));
        std::fs::create_dir_all(&left).unwrap();
        std::fs::create_dir_all(&right).unwrap();
        let mut cam = CameraModel::new(camera, MocaConfig::builtin().expect("config").calibration, seed)
            .expect("the shipped calibration");
        let cal = cam.calibration();
        let calib = root.join("calib_cam_to_cam.txt");
        std::fs::write(&calib, kitti(&cal.p_left, &cal.p_right)).unwrap();
        for k in 0..frames {
            let people = scene(k as f64 * 0.04);
            cam.capture(k as u64 * 40_000_000, &people, &[0.0, 0.0, 0.0]);
            let f = cam.take_frame().unwrap();
            write_openpose_view(&left, k, f.people(View::Left).unwrap());
            write_openpose_view(&right, k, f.people(View::Right).unwrap());
        }
        Self {
            root,
            left,
            right,
            calib,
            cal,
        }
    }

    /// `moca vision replay` on it with `calib` and `args`.
    fn replay(&self, calib: &Path, args: &[&OsStr]) -> Output {
        Command::new(MOCA)
            .args(["vision", "replay", "--calib"])
            .arg(calib)
            .arg("--left")
            .arg(&self.left)
            .arg("--right")
            .arg(&self.right)
            .args(args)
            .output()
            .unwrap()
    }
}

#[test]
fn replay_writes_the_partners_track() {
    let camera = CameraModelConfig {
        pixel_noise: 0.3,
        false_positive_rate: 0.0,
        ..CameraModelConfig::default()
    };
    let frames = 75;
    let mut truth = Vec::new();
    let rec = Recording::write("vision-replay", camera, 9, frames, |t| {
        let person = skeleton([3.0 + 0.5 * t, 0.4 - 0.2 * t], 0.0, 1.75);
        truth.push((t, person[1]));
        vec![person]
    });
    let csv = rec.root.join("track.csv");
    let out = rec.replay(&rec.calib, &["--csv".as_ref(), csv.as_ref()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("75 frames read, 0 unreadable"), "{stdout}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("time_s,person,keypoint,x,y,z,valid"));
    let mut necks = 0;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f[2] != "1" || f[6] != "1" {
            continue;
        }
        let time: f64 = f[0].parse().unwrap();
        let (x, y, z): (f64, f64, f64) = (f[3].parse().unwrap(), f[4].parse().unwrap(), f[5].parse().unwrap());
        let k = (time / 0.04).round() as usize;
        // The median window lags the walk by about two frames (0.08 s at 0.54 m/s).
        let lag = truth[k.saturating_sub(2)].1;
        assert!(
            (x - lag[0]).abs() < 0.15 && (y - lag[1]).abs() < 0.1 && (z - lag[2]).abs() < 0.1,
            "t {time}: ({x}, {y}, {z}) vs {lag:?}"
        );
        necks += 1;
    }
    assert!(necks >= 25, "{necks} published necks");
    assert!(
        stdout.contains("partner tracked;") && !stdout.contains("Some("),
        "{stdout}"
    );

    let replay = |calib: &Path| {
        let out = rec.replay(calib, &[]);
        (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    // Left and right swapped: it reads, and it is said to be wrong.
    let swapped = rec.root.join("swapped.txt");
    std::fs::write(&swapped, kitti(&rec.cal.p_right, &rec.cal.p_left)).unwrap();
    let (code, stderr) = replay(&swapped);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(
        stderr.contains("warning: calibration") && stderr.contains("swapped") && stderr.contains("-0."),
        "{stderr}"
    );
    // A frame that does not read.
    let unreadable = format!("rec_{frames:012}_keypoints.json");
    std::fs::write(rec.left.join(&unreadable), "{\"people\": [").unwrap();
    std::fs::write(rec.right.join(&unreadable), "{\"people\": []}").unwrap();
    let (code, stderr) = replay(&rec.calib);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("1 frame(s) unreadable"), "{stderr}");
    std::fs::remove_dir_all(&rec.root).unwrap();
}

/// A recording of the partner walking while a shorter bystander crosses through their path:
/// where the tracker places the partner (the track CSV) against where they truly stood, and
/// their identity kept through the crossing.
#[test]
fn replay_places_the_partner_on_the_floor_through_a_crossing() {
    let camera = CameraModelConfig {
        pixel_noise: 0.5,
        dropout: 0.05,
        false_positive_rate: 0.0,
        ..CameraModelConfig::default()
    };
    // The partner (1.82 m) walks from (3.2, 0.9) to (4.4, -0.7) over 6 s; from 1 s on, a
    // bystander (1.58 m) walks from (3.0, -1.0) to (4.6, 1.0), passing within 0.2 m of them
    // at about 3 s.
    let lerp = |a: [f64; 2], b: [f64; 2], s: f64| [a[0] + (b[0] - a[0]) * s, a[1] + (b[1] - a[1]) * s];
    let frames = 150;
    let mut truth = Vec::new();
    let mut closest = f64::INFINITY;
    let rec = Recording::write("vision-track", camera, 11, frames, |t| {
        let at = lerp([3.2, 0.9], [4.4, -0.7], t / 6.0);
        let mut people = vec![skeleton(at, (-1.6f64).atan2(1.2), 1.82)];
        if t >= 1.0 {
            let b = lerp([3.0, -1.0], [4.6, 1.0], (t - 1.0) / 4.0);
            closest = closest.min((b[0] - at[0]).hypot(b[1] - at[1]));
            people.push(skeleton(b, 2.0f64.atan2(1.6), 1.58));
        }
        truth.push(at);
        people
    });
    assert!(closest < 0.25, "the bystander passes through: {closest:.2} m");
    let track = rec.root.join("track.csv");
    let out = rec.replay(&rec.calib, &["--track-csv".as_ref(), track.as_ref()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = std::fs::read_to_string(&track).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("time_s,partner,state,x,y,sigma,seen,people"));
    let (mut errors, mut ids, mut late) = (Vec::new(), Vec::new(), Vec::new());
    let mut two_seen = false;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 8, "{line}");
        two_seen |= f[7] == "2";
        if f[3].is_empty() {
            continue;
        }
        let time: f64 = f[0].parse().unwrap();
        let p: [f64; 2] = [f[3].parse().unwrap(), f[4].parse().unwrap()];
        let sigma: f64 = f[5].parse().unwrap();
        assert!(sigma.is_finite() && sigma > 0.0 && sigma < 0.5, "{line}");
        let at = truth[((time / 0.04).round() as usize).min(frames - 1)];
        let e = (p[0] - at[0]).hypot(p[1] - at[1]);
        errors.push(e);
        ids.push(f[1].to_string());
        if time > 4.5 {
            late.push(e);
        }
    }
    assert!(two_seen, "the bystander is in the recording");
    assert!(errors.len() >= 50, "{} placed estimates of 60", errors.len());
    ids.dedup();
    assert_eq!(ids.len(), 1, "the partner's identity changed: {ids:?}");
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    let p95 = errors[errors.len() * 95 / 100];
    assert!(
        median < 0.05 && p95 < 0.15,
        "position error median {median:.3} m, p95 {p95:.3} m"
    );
    // After the crossing the two are over a metre apart: the track is on the partner.
    assert!(
        !late.is_empty() && late.iter().all(|e| *e < 0.2),
        "after the crossing: {late:?}"
    );
    std::fs::remove_dir_all(&rec.root).unwrap();
}
