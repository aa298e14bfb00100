//! `moca plan` on the project's follow-me scenario: a path around o3/o4 (0.5 m apart), a
//! result code for a goal inside an obstacle, an error for a malformed pose.

use serde_json::Value;
use std::process::Command;

const MOCA: &str = env!("CARGO_BIN_EXE_moca");

#[test]
fn moca_plan_goes_around_the_narrow_gap_and_reports_codes() {
    // Across the gap between o3 and o4: its centre (8.25, 2.8), its axis at 0.46 rad.
    let (gap, axis) = ([8.25, 2.8], 0.46f64);
    let (s, c) = axis.sin_cos();
    let out = Command::new(MOCA)
        .args(["plan", "--from", "6.0,1.69,0.46", "--to", "9.86,3.6,0.46", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["result"], "found");
    assert!(v["min_clearance_m"].as_f64().unwrap() > 0.0);
    for p in v["path"].as_array().unwrap() {
        let (x, y) = (p[0].as_f64().unwrap() - gap[0], p[1].as_f64().unwrap() - gap[1]);
        let (along, across) = (c * x + s * y, -s * x + c * y);
        if along.abs() < 0.6 {
            assert!(
                across.abs() > 1.25,
                "through the 0.5 m gap at ({x}, {y}) from its centre"
            );
        }
    }
    let out = Command::new(MOCA)
        .args(["plan", "--from", "6.0,1.69,0.46", "--to", "7.917,3.472,0", "--json"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["result"], "goal_in_collision");
    let out = Command::new(MOCA)
        .args(["plan", "--from", "5.5,nan,0", "--to", "9,0,0"])
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--from"));
}

#[test]
fn open_space_has_no_clearance_figure_and_a_closed_pipe_ends_quietly() {
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/config/scenarios/turn_on_the_spot.toml");
    let out = Command::new(MOCA)
        .args(["plan", "--scenario", scenario, "--from", "0,0,0", "--to", "3,0,0"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        stdout.contains("no obstacle on the map") && !stdout.contains("inf"),
        "{stdout}"
    );
    // `moca plan ... | head -1`: the reader gone before the path is written.
    let mut child = Command::new(MOCA)
        .args(["plan", "--from", "0,0,0", "--to", "11,4,0"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    use std::os::unix::process::ExitStatusExt as _;
    assert!(
        out.status.success() || out.status.signal() == Some(libc::SIGPIPE),
        "{:?}: {stderr}",
        out.status
    );
}

/// The poses of `path`'s motions (straight, the yaw turning evenly), so that no point within
/// 0.6 m of the base frame moves more than 1 mm from one to the next.
fn sampled_poses(path: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let mut poses = vec![];
    for w in path.windows(2) {
        let n = (((w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) + 0.6 * (w[1][2] - w[0][2]).abs()) / 1e-3).ceil();
        for k in 0..=n as usize {
            let t = k as f64 / n.max(1.0);
            poses.push([0, 1, 2].map(|i| w[0][i] + t * (w[1][i] - w[0][i])));
        }
    }
    poses
}

/// The path of `moca plan --json`'s output.
fn path_of(v: &Value) -> Vec<[f64; 3]> {
    v["path"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| [0, 1, 2].map(|i| p[i].as_f64().unwrap()))
        .collect()
}

/// The padded footprint of the built-in config (length, width).
fn padded_footprint() -> [f64; 2] {
    let p = moca::config::MocaConfig::builtin().unwrap().planning.planner;
    [p.footprint[0] + 2.0 * p.padding, p.footprint[1] + 2.0 * p.padding]
}

/// Past o4's corner, where the raster check once let a pose's rectangle overlap it by
/// millimetres: from (9.253, 2.269, 1.874) the padded footprint already overlaps o4, and the
/// planner says so; from 0.1 m farther off, the path it returns keeps the padded footprint clear
/// of every obstacle of the scenario, at its poses and between them, sampled every
/// millimetre, and the clearance printed is at most the sampled one.
#[test]
fn moca_plan_keeps_the_footprint_clear_of_o4s_corner() {
    use moca_tasks::planning::costmap::Box2;
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/scenarios/follow_me.toml")).unwrap();
    let scenario = moca_hal::sim::world::Scenario::parse(&text).unwrap();
    let boxes = moca::nodes::map::scenario_boxes(&scenario);
    let size = padded_footprint();
    let plan = |from: &str| {
        let out = Command::new(MOCA)
            .args(["plan", "--from", from, "--to", "1.464,0.167,0.514", "--json"])
            .output()
            .unwrap();
        serde_json::from_slice::<Value>(&out.stdout).unwrap()
    };
    let start = Box2 {
        center: [9.253, 2.269],
        size,
        yaw: 1.874,
    };
    assert!(boxes.iter().any(|b| start.overlaps(b)));
    assert_eq!(plan("9.253,2.269,1.874")["result"], "start_in_collision");
    let v = plan("9.35,2.29,1.874");
    assert_eq!(v["result"], "found");
    let mut least = f64::INFINITY;
    for q in sampled_poses(&path_of(&v)) {
        let rect = Box2 {
            center: [q[0], q[1]],
            size,
            yaw: q[2],
        };
        least = boxes.iter().map(|b| rect.separation(b)).fold(least, f64::min);
    }
    assert!(least > 0.0, "the footprint touches an obstacle");
    let reported = v["min_clearance_m"].as_f64().unwrap();
    assert!(reported <= least, "reported {reported} above the sampled {least}");
}

/// A ROS map_server map: a 10 x 6 m room at 5 cm, a wall across it at x = 5 m with a 1 m door
/// at y = 2.5-3.5 m. `moca plan --map` goes through the door, its footprint clear of every
/// occupied cell's square (sampled every millimetre); a malformed map is named.
#[test]
fn moca_plan_plans_on_a_map_server_map() {
    use moca_tasks::planning::costmap::Box2;
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("plan_map_server");
    std::fs::create_dir_all(&dir).unwrap();
    let (w, h, res) = (200usize, 120usize, 0.05);
    let occupied = |ix: usize, iy: usize| {
        let (x, y) = ((ix as f64 + 0.5) * res, (iy as f64 + 0.5) * res);
        let border = ix == 0 || iy == 0 || ix == w - 1 || iy == h - 1;
        border || ((x - 5.0).abs() < 0.1 && !(2.5..3.5).contains(&y))
    };
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    // The image's first row is the map's top.
    for row in 0..h {
        for ix in 0..w {
            pgm.push(if occupied(ix, h - 1 - row) { 0 } else { 254 });
        }
    }
    std::fs::write(dir.join("room.pgm"), &pgm).unwrap();
    let yaml = dir.join("room.yaml");
    let map = "image: room.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n";
    std::fs::write(&yaml, format!("{map}occupied_thresh: 0.65\nfree_thresh: 0.196\n")).unwrap();
    let plan = || {
        Command::new(MOCA)
            .args([
                "plan",
                "--map",
                yaml.to_str().unwrap(),
                "--from",
                "2,3,0",
                "--to",
                "8,3,0",
                "--json",
            ])
            .output()
            .unwrap()
    };
    let out = plan();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let path = path_of(&serde_json::from_slice(&out.stdout).unwrap());
    let squares: Vec<Box2> = (0..w * h)
        .filter(|&i| occupied(i % w, i / w))
        .map(|i| Box2 {
            center: [((i % w) as f64 + 0.5) * res, ((i / w) as f64 + 0.5) * res],
            size: [res, res],
            yaw: 0.0,
        })
        .collect();
    let size = padded_footprint();
    let mut through = false;
    for q in sampled_poses(&path) {
        let rect = Box2 {
            center: [q[0], q[1]],
            size,
            yaw: q[2],
        };
        let mut near = squares
            .iter()
            .filter(|s| (s.center[0] - q[0]).hypot(s.center[1] - q[1]) < 1.0);
        assert!(near.all(|s| !rect.overlaps(s)), "the footprint at {q:?} touches a wall");
        through |= (q[0] - 5.0).abs() < 0.05 && (2.5..3.5).contains(&q[1]);
    }
    assert!(through, "not through the door: {path:?}");
    std::fs::write(&yaml, format!("{map}colour: 1\n")).unwrap();
    let out = plan();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("room.yaml") && stderr.contains("colour"),
        "{stderr}"
    );
}
