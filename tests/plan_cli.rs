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
