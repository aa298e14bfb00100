//! `moca plan` on the project's follow-me scenario: a path around o3/o4 (0.5 m apart), a
//! result code for a goal inside an obstacle, an error for a malformed pose.

use serde_json::Value;
use std::process::Command;

const MOCA: &str = env!("CARGO_BIN_EXE_moca");

#[test]
fn moca_plan_goes_around_the_narrow_gap_and_reports_codes() {
    let out = Command::new(MOCA)
        .args(["plan", "--from", "5.5,0,0", "--to", "9.5,0,0", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["result"], "found");
    assert!(v["min_clearance_m"].as_f64().unwrap() > 0.0);
    for p in v["path"].as_array().unwrap() {
        let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        if (x - 7.5).abs() < 0.6 {
            assert!(y.abs() > 1.25, "through the 0.5 m gap at ({x}, {y})");
        }
    }
    let out = Command::new(MOCA)
        .args(["plan", "--from", "5.5,0,0", "--to", "7.5,0.75,0", "--json"])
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
