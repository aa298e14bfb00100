//! What the integration tests that run `moca` share (each test binary uses a part of it).
#![allow(dead_code)]

use serde_json::Value;
use std::path::Path;
use std::process::Command;

/// The binary under test.
pub const MOCA: &str = env!("CARGO_BIN_EXE_moca");

/// `scenario`'s whole run on its own seed in the lockstep with `config`, recording nothing: its
/// report.
pub fn lockstep_report(
    scenario: &moca_hal::sim::world::Scenario,
    config: moca::config::MocaConfig,
) -> moca_report::record::RunReport {
    let opts = moca::exec::lockstep::LockstepOptions {
        run: moca::exec::Run {
            map: None,
            seed: scenario.seed,
            duration_s: scenario.duration,
            scenario: scenario.clone(),
            config,
        },
        record_every: 10,
        trace_every: 0,
        faults: Vec::new(),
        progress: false,
    };
    moca::exec::lockstep::run(&opts, None).unwrap()
}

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

/// A run directory's recording as `moca recording csv` writes it.
pub struct RecordingCsv {
    /// The column names.
    pub header: Vec<String>,
    /// The rows, a value per column.
    pub rows: Vec<Vec<f64>>,
}

impl RecordingCsv {
    /// The index of column `name`.
    pub fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column `{name}`"))
    }
}

/// `moca recording csv` of `dir`'s recording.bin, which must succeed, parsed.
pub fn recording_csv(dir: &Path) -> RecordingCsv {
    let out = Command::new(MOCA)
        .args(["recording", "csv"])
        .arg(dir.join("recording.bin"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(str::to_string).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    RecordingCsv { header, rows }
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

/// A `moca` process serving something (a virtual Panda, a simulated driver), killed when
/// dropped.
pub struct Served {
    child: std::process::Child,
    log: Option<std::thread::JoinHandle<String>>,
}

impl Served {
    /// `moca args`, once its standard error says `ready`; its further standard error is kept
    /// (drained, so that it never blocks on a full pipe) for [`Served::finish_with_log`], its
    /// standard output for [`Served::finish`].
    pub fn start(args: &[&str], ready: &str) -> Served {
        use std::io::{BufRead, BufReader};
        let mut child = Command::new(MOCA)
            .args(args)
            .stderr(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
        loop {
            let line = lines
                .next()
                .unwrap_or_else(|| panic!("moca {} ended before it said {ready:?}", args.join(" ")))
                .unwrap();
            if line.contains(ready) {
                break;
            }
        }
        let log = std::thread::spawn(move || {
            let mut log = String::new();
            for line in lines.map_while(Result::ok) {
                log.push_str(&line);
                log.push('\n');
            }
            log
        });
        Served { child, log: Some(log) }
    }

    /// Waits for its end; what it printed on standard output.
    pub fn finish(self) -> String {
        self.finish_with_log().0
    }

    /// Waits for its end; what it printed on standard output, and on standard error after it
    /// was ready.
    pub fn finish_with_log(mut self) -> (String, String) {
        let mut out = String::new();
        std::io::Read::read_to_string(self.child.stdout.as_mut().unwrap(), &mut out).unwrap();
        let _ = self.child.wait();
        let log = self
            .log
            .take()
            .map(|t| t.join().unwrap_or_default())
            .unwrap_or_default();
        (out, log)
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
