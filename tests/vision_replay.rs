//! `moca vision replay` on a recording in OpenPose's format: the sim camera's detections of
//! a person walking, written as `--write_json` files, with a KITTI-style calibration; the
//! CSV track's neck follows the person.

mod common;

use common::{write_openpose_view, MOCA};
use moca::config::MocaConfig;
use moca_hal::sim::camera::{CameraModel, CameraModelConfig};
use moca_hal::sim::world::skeleton;
use moca_msgs::View;
use std::process::Command;

#[test]
fn replay_writes_the_partners_track() {
    let root = std::env::temp_dir().join(format!("moca-vision-replay-{}", std::process::id()));
    let (l, r) = (root.join("left"), root.join("right"));
    std::fs::create_dir_all(&l).unwrap();
    std::fs::create_dir_all(&r).unwrap();
    let mut cam = CameraModel::new(
        CameraModelConfig {
            pixel_noise: 0.3,
            false_positive_rate: 0.0,
            ..CameraModelConfig::default()
        },
        MocaConfig::builtin().expect("config").calibration,
        9,
    )
    .expect("the shipped calibration");
    let cal = cam.calibration();
    let row = |p: &[[f64; 4]; 3]| {
        p.iter()
            .flatten()
            .map(|v| format!("{v:e}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let calib = root.join("calib_cam_to_cam.txt");
    std::fs::write(
        &calib,
        format!("P_rect_00: {}\nP_rect_01: {}\n", row(&cal.p_left), row(&cal.p_right)),
    )
    .unwrap();
    let frames = 75;
    let mut truth = Vec::new();
    for k in 0..frames {
        let t = k as f64 * 0.04;
        let at = [3.0 + 0.5 * t, 0.4 - 0.2 * t];
        let person = skeleton(at, 0.0, 1.75);
        truth.push((t, person[1]));
        cam.capture(k as u64 * 40_000_000, &[person], &[0.0, 0.0, 0.0]);
        let f = cam.take_frame().unwrap();
        write_openpose_view(&l, k, f.people(View::Left).unwrap());
        write_openpose_view(&r, k, f.people(View::Right).unwrap());
    }
    let csv = root.join("track.csv");
    let out = Command::new(MOCA)
        .args(["vision", "replay", "--calib"])
        .arg(&calib)
        .arg("--left")
        .arg(&l)
        .arg("--right")
        .arg(&r)
        .arg("--csv")
        .arg(&csv)
        .output()
        .unwrap();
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

    let replay = |calib: &std::path::Path| {
        let out = Command::new(MOCA)
            .args(["vision", "replay", "--calib"])
            .arg(calib)
            .arg("--left")
            .arg(&l)
            .arg("--right")
            .arg(&r)
            .output()
            .unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    // Left and right swapped: it reads, and it is said to be wrong.
    let swapped = root.join("swapped.txt");
    std::fs::write(
        &swapped,
        format!("P_rect_00: {}\nP_rect_01: {}\n", row(&cal.p_right), row(&cal.p_left)),
    )
    .unwrap();
    let (code, stderr) = replay(&swapped);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(
        stderr.contains("warning: calibration") && stderr.contains("swapped") && stderr.contains("-0."),
        "{stderr}"
    );
    // A frame that does not read.
    std::fs::write(l.join(format!("rec_{:012}_keypoints.json", frames)), "{\"people\": [").unwrap();
    std::fs::write(r.join(format!("rec_{:012}_keypoints.json", frames)), "{\"people\": []}").unwrap();
    let (code, stderr) = replay(&calib);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("1 frame(s) unreadable"), "{stderr}");
    std::fs::remove_dir_all(&root).unwrap();
}
