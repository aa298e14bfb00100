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
