//! What the integration tests that run `moca` share (each test binary uses a part of it).
#![allow(dead_code)]

use serde_json::Value;
use std::path::Path;
use std::process::Command;

/// The binary under test.
pub const MOCA: &str = env!("CARGO_BIN_EXE_moca");

/// `moca sim` with `args` into a fresh `dir`, which must succeed: its standard output and its
/// `report.json`.
pub fn sim(dir: &Path, args: &[&str]) -> (String, Value) {
    let _ = std::fs::remove_dir_all(dir);
    let out = Command::new(MOCA)
        .arg("sim")
        .args(args)
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report = std::fs::read_to_string(dir.join("report.json")).unwrap();
    (stdout, serde_json::from_str(&report).unwrap())
}

/// Writes frame `k` of one view in OpenPose's `--write_json` format into `dir`: `people`'s 25
/// keypoints each, (u, v, confidence).
pub fn write_openpose_view(dir: &Path, k: usize, people: &[[[f64; 3]; 25]]) {
    let persons: Vec<String> = people
        .iter()
        .map(|p| {
            let flat: Vec<String> = p.iter().flatten().map(|v| format!("{v}")).collect();
            format!("{{\"person_id\":[-1],\"pose_keypoints_2d\":[{}]}}", flat.join(","))
        })
        .collect();
    let text = format!("{{\"version\":1.3,\"people\":[{}]}}", persons.join(","));
    std::fs::write(dir.join(format!("rec_{k:012}_keypoints.json")), text).unwrap();
}
