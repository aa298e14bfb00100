//! Deaths on the multi-process runtime of `moca sim`: a process killed in the paper's
//! experiment is in the outcome (the report's processes and loop table, the exit code), a soft
//! one comes back under `--restart on-failure`, and the supervisor's own death ends its
//! children and leaves the recording it streamed. The runs are timed by the recording the run
//! streams to its directory, so a kill lands at a simulated time, not a wall-clock guess. The
//! suite of `moca faults` kills and freezes each robot node in turn and checks its bounds.

use moca_report::record::RECORD_COLUMNS;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

const MOCA: &str = env!("CARGO_BIN_EXE_moca");

/// One run at a time: each is the whole robot on this machine's two cores.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

type Row = [f64; RECORD_COLUMNS.len()];

fn col(name: &str) -> usize {
    RECORD_COLUMNS.iter().position(|c| *c == name).unwrap()
}

/// The rows `dir`'s recording has so far.
fn recorded(dir: &Path) -> Vec<Row> {
    std::fs::read(dir.join("recording.bin"))
        .ok()
        .and_then(|b| moca_report::mcap::rows_of(&b).ok())
        .unwrap_or_default()
}

/// Waits until `dir`'s recording reaches simulated time `t` (s), or `child` ends.
fn wait_for_sim_time(child: &mut Child, dir: &Path, t: f64) {
    let give_up = Instant::now() + Duration::from_secs_f64(t + 120.0);
    loop {
        assert!(child.try_wait().unwrap().is_none(), "the run ended before {t} s");
        if recorded(dir).last().is_some_and(|r| r[0] >= t) {
            return;
        }
        assert!(Instant::now() < give_up, "the recording never reached {t} s");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The pids of the processes whose command line has every one of `words` as an argument.
fn pids_with(words: &[&str]) -> Vec<i32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse::<i32>().ok())
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| {
                let args: Vec<&[u8]> = c.split(|b| *b == 0).collect();
                words.iter().all(|w| args.contains(&w.as_bytes()))
            })
        })
        .collect()
}

fn kill(pid: i32) {
    // SAFETY: kill(2) has no memory-safety preconditions.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0, "kill {pid}");
}

/// Starts `moca sim` on instance `instance` into `dir` with `args`.
fn start(instance: &str, dir: &Path, args: &[&str]) -> Child {
    let _ = std::fs::remove_dir_all(dir);
    Command::new(MOCA)
        .args(["sim", "--seed", "1", "--instance", instance, "--out"])
        .arg(dir)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn run_dir(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("moca-{name}-{}", std::process::id()))
}

fn report(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap()
}

/// The report's entry for process `name`.
fn process<'a>(report: &'a Value, name: &str) -> &'a Value {
    report["run_report"]["processes"]
        .as_array()
        .expect("the report lists the processes")
        .iter()
        .find(|p| p["name"] == name)
        .unwrap_or_else(|| panic!("no process {name} in {}", report["run_report"]["processes"]))
}

/// Kills the vision process of `instance`, at once.
fn kill_vision(instance: &str) {
    let pids = pids_with(&["process", "vision", "--instance", instance]);
    assert_eq!(pids.len(), 1, "one vision process: {pids:?}");
    kill(pids[0]);
}

#[test]
fn a_killed_process_ends_the_run_and_the_outcome_says_what_died() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let instance = format!("died{}", std::process::id());
    let dir = run_dir("died");
    let mut run = start(&instance, &dir, &["--duration", "60"]);
    wait_for_sim_time(&mut run, &dir, 15.0);
    kill_vision(&instance);
    let out = run.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the run exited 0 with its vision killed");
    assert!(stderr.contains("the vision process failed"), "{stderr}");
    let report = report(&dir);
    let vision = process(&report, "vision");
    let exits = vision["exits"].as_array().unwrap();
    assert_eq!(exits.len(), 1, "{vision}");
    assert_eq!(exits[0]["signal"], libc::SIGKILL, "{vision}");
    assert_eq!(exits[0]["restarted"], false, "{vision}");
    // The others were stopped by the supervisor, cleanly, soon after.
    let world = process(&report, "world");
    assert_eq!(world["exits"][0]["code"], 0, "{world}");
    assert!(report["run_report"]["simulated_s"].as_f64().unwrap() < 25.0);
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("| vision (died at "), "{md}");
    assert!(md.contains("| vision (failed) | 0 |"), "{md}");
    // What was recorded up to the end is in the recording.
    let rows = recorded(&dir);
    assert!(rows.last().unwrap()[0] >= 15.0);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_killed_vision_is_restarted_and_finds_the_partner_again() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let instance = format!("restart{}", std::process::id());
    let dir = run_dir("restart");
    // Killed in the second visual phase of seed 1 (about 52 s to 80 s), the partner in view.
    let kill_at = 60.0;
    let mut run = start(&instance, &dir, &["--duration", "72", "--restart", "on-failure"]);
    wait_for_sim_time(&mut run, &dir, kill_at);
    kill_vision(&instance);
    let out = run.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let report = report(&dir);
    let vision = process(&report, "vision");
    assert_eq!(vision["restarts"], 1, "{vision}");
    let exits = vision["exits"].as_array().unwrap();
    assert_eq!(exits[0]["signal"], libc::SIGKILL, "{vision}");
    assert_eq!(exits[0]["restarted"], true, "{vision}");
    assert_eq!(exits.last().unwrap()["code"], 0, "{vision}");
    let rows = recorded(&dir);
    let tracked = col("tracked");
    let (before, after): (Vec<&Row>, Vec<&Row>) = rows
        .iter()
        .filter(|r| r[0] >= kill_at - 2.0)
        .partition(|r| r[0] < kill_at);
    assert!(
        before.iter().any(|r| r[tracked] == 1.0),
        "the partner was tracked before the kill"
    );
    // The longest stretch without the partner after the kill is the restart's: lost 0.3 s
    // after the kill (the estimate's staleness), found again by the new process after the
    // supervisor's 0.5 s restart delay and its start. (The kill's own time is known only to
    // the recording's flush, about a second, so a shorter gap may come before it.)
    let mut gaps: Vec<(f64, f64)> = Vec::new();
    let mut since = None;
    for r in &after {
        match (r[tracked] == 0.0, since) {
            (true, None) => since = Some(r[0]),
            (false, Some(s)) => {
                gaps.push((s, r[0]));
                since = None;
            }
            _ => {}
        }
    }
    let (lost, found) = gaps
        .into_iter()
        .max_by(|a, b| (a.1 - a.0).total_cmp(&(b.1 - b.0)))
        .expect("the partner was never lost and found again after the kill");
    assert!(found - lost >= 0.2, "lost at {lost} s, found at {found} s");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_supervisors_death_ends_its_children_and_leaves_the_recording() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let instance = format!("orphans{}", std::process::id());
    let dir = run_dir("orphans");
    let mut run = start(&instance, &dir, &["--duration", "60"]);
    wait_for_sim_time(&mut run, &dir, 5.0);
    assert!(
        pids_with(&["--instance", &instance]).len() >= 6,
        "the run's processes are up"
    );
    kill(run.id() as i32);
    let _ = run.wait();
    let give_up = Instant::now() + Duration::from_secs(10);
    let mut left = pids_with(&["--instance", &instance]);
    while !left.is_empty() && Instant::now() < give_up {
        std::thread::sleep(Duration::from_millis(100));
        left = pids_with(&["--instance", &instance]);
    }
    assert!(left.is_empty(), "children outlived their supervisor: {left:?}");
    // The recording is readable up to its last flush, about a second before the kill.
    let csv = Command::new(MOCA)
        .args(["recording", "csv"])
        .arg(dir.join("recording.bin"))
        .output()
        .unwrap();
    assert!(csv.status.success(), "{}", String::from_utf8_lossy(&csv.stderr));
    let rows = recorded(&dir);
    assert!(
        rows.last().unwrap()[0] >= 3.9,
        "recorded to {} s",
        rows.last().unwrap()[0]
    );
    // The children's nodes died with them; their resources are ours to remove.
    moca_runtime::topic::cleanup_dead_nodes();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_robot_node_killed_or_frozen_leaves_the_robot_at_rest_within_its_bounds() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = run_dir("suite");
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(MOCA).args(["faults", "--out"]).arg(&dir).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let outcomes: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("faults.json")).unwrap()).unwrap();
    let outcomes = outcomes.as_array().unwrap();
    assert_eq!(outcomes.len(), 12, "six nodes, killed and frozen: {stdout}");
    for o in outcomes {
        // The base was moving when the fault came: the rest is the robot's reaction.
        assert!(o["base_speed"].as_f64().unwrap() > 0.1, "{o}");
        let (rest, bound) = (o["rest_after_s"].as_f64().unwrap(), o["rest_bound_s"].as_f64().unwrap());
        assert!(rest <= bound, "{o}");
        assert!(o["fastest_joint"].as_f64().unwrap() <= 1.0, "{o}");
        assert_eq!(o["past_position_limit"], false, "{o}");
        assert_eq!(o["told"], true, "{o}");
        assert_eq!(o["recording_whole"], true, "{o}");
    }
    // An actuator's death fails the run (1); a soft process's is healed by its restart, and the
    // run ends as its checks say (0, or 2 when one failed: a walker may walk into the robot at
    // rest).
    let exit = |node: &str, kind: &str| {
        outcomes
            .iter()
            .find(|o| o["node"] == node && o["kind"] == kind)
            .unwrap()["exit_code"]
            .as_i64()
            .unwrap()
    };
    assert_eq!(exit("arm", "kill"), 1);
    assert_eq!(exit("base", "kill"), 1);
    assert!(matches!(exit("vision", "kill"), 0 | 2));
    assert!(matches!(exit("planner", "freeze"), 0 | 2));
    let _ = std::fs::remove_dir_all(&dir);
}
