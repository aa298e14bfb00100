//! What the integration tests that run `moca sim` share.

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
