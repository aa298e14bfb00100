//! Hardware in the loop by configuration: `moca sim --devices arm=replay` plays a recorded
//! joint-state stream as the arm while the rest of the robot (base, laser, camera, hand,
//! button) stays simulated, on both executors. The arm node drives the replayed arm as it would
//! the real one: its impedance pulls the hand back where it held it when the stream turns the
//! arm's first joint away (and does not when the stream stands still), and its loop is paced
//! by the replay's states. A config with `camera = "replay"` plays OpenPose files as the
//! camera, and the vision node places the person they show where the files put them.

mod common;

use common::{recording_csv, sim, write_openpose_view, MOCA};
use moca::config::{MocaConfig, DEFAULT_MOCA_CONFIG};
use moca_hal::sim::camera::{CameraModel, CameraModelConfig};
use moca_hal::sim::world::skeleton;
use moca_msgs::View;
use std::path::Path;
use std::process::Command;

/// A stream of 10 s at 100 Hz from the ready pose, the first joint turning `turn` rad over
/// the first 4 s, then still.
fn stream(turn: f64) -> String {
    let mut lines = vec![{
        let mut h = vec!["t".to_string()];
        h.extend((1..=7).map(|i| format!("q{i}")));
        h.extend((1..=7).map(|i| format!("dq{i}")));
        h.join(",")
    }];
    for k in 0..=1000 {
        let t = k as f64 * 0.01;
        let s = (t / 4.0).min(1.0);
        // The sim arm's start posture, the Panda's ready pose.
        let mut q = moca_hal::sim::arm::ArmPlantConfig::default().initial_q;
        q[0] += turn * s;
        let mut dq = [0.0; 7];
        dq[0] = if t < 4.0 { turn / 4.0 } else { 0.0 };
        let row: Vec<String> = std::iter::once(t).chain(q).chain(dq).map(|v| v.to_string()).collect();
        lines.push(row.join(","));
    }
    lines.join("\n") + "\n"
}

/// A world where the partner stands out of the camera's sight behind the robot: the follow-me
/// machine stays in haptic guidance, the arm holding the hand where it found it.
const QUIET: &str = r#"
name = "quiet"
duration = 10.0
carriage = [-0.15, 0.0, 0.45]
[partner]
start = [-4.0, 0.0]
[[partner.step]]
kind = "pause"
seconds = 1000.0
[toolbox]
position = [3.0, 3.0, 0.6]
mass = 1.8
"#;

/// The recorded commanded torque of the first joint (Nm) while the replay stood still at its
/// end (t in 6..8 s), from a run directory's recording.
fn late_tau1(dir: &Path) -> f64 {
    let csv = recording_csv(dir);
    let (t, tau1) = (csv.col("t"), csv.col("tau1"));
    let late: Vec<f64> = csv
        .rows
        .iter()
        .filter(|r| (6.0..8.0).contains(&r[t]))
        .map(|r| r[tau1])
        .collect();
    assert!(late.len() > 100, "{} samples", late.len());
    late.iter().sum::<f64>() / late.len() as f64
}

#[test]
fn the_replayed_arm_is_driven_by_the_arm_node_with_the_rest_simulated() {
    let root = std::env::temp_dir().join(format!("moca-hil-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let scenario = root.join("quiet.toml");
    std::fs::write(&scenario, QUIET).unwrap();
    let (turning, still) = (root.join("turning.csv"), root.join("still.csv"));
    std::fs::write(&turning, stream(0.3)).unwrap();
    std::fs::write(&still, stream(0.0)).unwrap();
    let scenario = scenario.to_str().unwrap();

    // In lockstep: the hand, held where the replay's first state put it, is pulled back as the
    // stream turns the first joint away: the torque on it opposes the turn. Standing still, the
    // arm is held with next to no torque.
    let mut tau1 = Vec::new();
    for (name, stream) in [("turning", &turning), ("still", &still)] {
        let dir = root.join(format!("lockstep-{name}"));
        let (_, report) = sim(
            &dir,
            &[
                "--lockstep",
                "--scenario",
                scenario,
                "--duration",
                "9",
                "--devices",
                "arm=replay",
                "--arm-replay",
                stream.to_str().unwrap(),
            ],
        );
        let r = &report["run_report"];
        assert_eq!(r["timeline"][0]["mode"], "haptic", "{r}");
        assert_eq!(
            (r["law_failures"].as_u64(), r["safety_faults"].as_u64()),
            (Some(0), Some(0))
        );
        tau1.push(late_tau1(&dir));
    }
    eprintln!(
        "tau1 held against the turn: {:.2} Nm, standing still: {:.3} Nm",
        tau1[0], tau1[1]
    );
    assert!(tau1[0] < -1.0, "{tau1:?}");
    assert!(tau1[1].abs() < 0.1 * tau1[0].abs(), "{tau1:?}");

    // On the processes, in real time: the arm's loop is paced by the replay (a state a
    // millisecond), the world waits for no arm, the run ends when the world's time is up, and
    // the arm node holds the replayed arm as it did in lockstep.
    let dir = root.join("processes");
    let (stdout, report) = sim(
        &dir,
        &[
            "--no-rt",
            "--scenario",
            scenario,
            "--duration",
            "9",
            "--devices",
            "arm=replay",
            "--arm-replay",
            turning.to_str().unwrap(),
        ],
    );
    let r = &report["run_report"];
    let arm = r["loops"]
        .as_array()
        .unwrap()
        .iter()
        .find(|l| l["name"] == "arm")
        .unwrap();
    let cycles = arm["cycles"].as_f64().unwrap();
    // The replay starts with the arm's process, a little before the world's 9 s: at least those,
    // at most the stream's 10 s.
    assert!((8_500.0..=10_001.0).contains(&cycles), "{arm}\n{stdout}");
    assert_eq!(arm["rate_hz"], 1000.0);
    let held = late_tau1(&dir);
    assert!(
        held < -1.0 && (held - tau1[0]).abs() < 0.5 * tau1[0].abs(),
        "{held} against {}",
        tau1[0]
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// A device that cannot be opened is named, with its backend and why, on both executors; on
/// the processes the run stops at once (the supervisor stops every node when one fails), and
/// `moca sim` says which process failed.
#[test]
fn a_device_that_cannot_be_opened_is_named_and_the_run_stops() {
    let root = std::env::temp_dir().join(format!("moca-hil-missing-{}", std::process::id()));
    let missing = root.join("nowhere").join("states.csv");
    for executor in [&["--lockstep"][..], &["--no-rt", "--duration", "30"][..]] {
        let out = Command::new(MOCA)
            .arg("sim")
            .args(executor)
            .args(["--devices", "arm=replay", "--arm-replay"])
            .arg(&missing)
            .arg("--out")
            .arg(&root)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{stderr}");
        assert!(
            stderr.contains("the arm (replay backend) cannot be opened") && stderr.contains("states.csv"),
            "{stderr}"
        );
        if executor.len() > 1 {
            assert!(stderr.contains("the arm process failed"), "{stderr}");
            let report: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(root.join("report.json")).unwrap()).unwrap();
            assert!(report["run_report"]["simulated_s"].as_f64().unwrap() < 30.0);
        }
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// The camera on its replay backend by configuration, everything else simulated: OpenPose
/// files of a person standing still 3 m ahead of the robot and 0.3 m to its left (the sim
/// camera's projection of them, with pixel noise) go through the vision node, whose estimate
/// keeps them there in the world frame as the robot moves, as a real camera would see them.
#[test]
fn the_replayed_camera_is_read_by_the_vision_node_with_the_rest_simulated() {
    let root = std::env::temp_dir().join(format!("moca-hil-camera-{}", std::process::id()));
    let (left, right) = (root.join("left"), root.join("right"));
    std::fs::create_dir_all(&left).unwrap();
    std::fs::create_dir_all(&right).unwrap();
    let builtin = MocaConfig::builtin().unwrap();
    let mut cam = CameraModel::new(
        CameraModelConfig {
            pixel_noise: 0.3,
            false_positive_rate: 0.0,
            ..CameraModelConfig::default()
        },
        builtin.calibration,
        4,
    )
    .unwrap();
    let at_robot = [3.0, 0.3];
    for k in 0..150 {
        cam.capture(k as u64 * 40_000_000, &[skeleton(at_robot, 0.0, 1.75)], &[0.0; 3]);
        let f = cam.take_frame().unwrap();
        write_openpose_view(&left, k, f.people(View::Left).unwrap());
        write_openpose_view(&right, k, f.people(View::Right).unwrap());
    }
    // The shipped config with the camera on its replay; the calibration files where they are.
    let cameras = format!("{}/config/cameras/", env!("CARGO_MANIFEST_DIR"));
    let text = DEFAULT_MOCA_CONFIG
        .replacen("camera = \"sim\"", "camera = \"replay\"", 1)
        .replace("\"cameras/", &format!("\"{cameras}"))
        .replacen(
            "[devices.replay]\n",
            &format!("[devices.replay]\ncamera = [{left:?}, {right:?}]\n"),
            1,
        );
    let config = root.join("moca.toml");
    std::fs::write(&config, text).unwrap();
    let dir = root.join("run");
    let _ = sim(
        &dir,
        &["--lockstep", "--config", config.to_str().unwrap(), "--duration", "6"],
    );
    let csv = recording_csv(&dir);
    let [base_x, base_y, yaw, tracked, tracked_x, tracked_y] =
        ["base_x", "base_y", "base_yaw", "tracked", "tracked_x", "tracked_y"].map(|c| csv.col(c));
    let (mut seen, mut rows, mut moved) = (0, 0, 0.0f64);
    let mut start = None;
    for v in &csv.rows {
        rows += 1;
        let base = [v[base_x], v[base_y], v[yaw]];
        let s = *start.get_or_insert(base);
        moved = moved.max((base[0] - s[0]).hypot(base[1] - s[1]));
        if v[tracked] != 1.0 {
            continue;
        }
        seen += 1;
        // Where the files put the person, from where the robot stands now.
        let (sn, cs) = base[2].sin_cos();
        let want = [
            base[0] + cs * at_robot[0] - sn * at_robot[1],
            base[1] + sn * at_robot[0] + cs * at_robot[1],
        ];
        let error = (v[tracked_x] - want[0]).hypot(v[tracked_y] - want[1]);
        assert!(error < 0.25, "{v:?}: tracked {error:.3} m from {want:?}");
    }
    eprintln!("tracked in {seen} of {rows} rows; the base moved {moved:.2} m");
    assert!(seen * 2 > rows, "tracked in {seen} of {rows} rows");
    // The robot followed the person it was shown, who stays 3 m ahead of it.
    assert!(moved > 0.1, "the base moved {moved:.3} m");
    std::fs::remove_dir_all(&root).unwrap();
}
