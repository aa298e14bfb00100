//! The paper's experiment on the multi-process runtime: `moca sim` starts the six processes
//! under the supervisor (arm and base at SCHED_FIFO where permitted), records every topic and
//! writes the run directory. In its own test binary, so that no other test competes for the
//! two cores while the loops run in real time (about three minutes).

use serde_json::Value;
use std::process::Command;

const MOCA: &str = env!("CARGO_BIN_EXE_moca");

#[test]
fn the_papers_experiment_runs_on_the_multi_process_runtime() {
    let pid = std::process::id();
    let dir = std::env::temp_dir().join(format!("moca-sim-processes-{pid}"));
    let _ = std::fs::remove_dir_all(&dir);
    let out = Command::new(MOCA)
        .args(["sim", "--instance", &format!("test{pid}"), "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    // The same checks as the lockstep's end-to-end test, all met.
    let checks: Vec<&str> = stdout
        .lines()
        .filter(|l| l.trim_end().ends_with(" ok") || l.trim_end().ends_with("FAILED"))
        .collect();
    assert_eq!(checks.len(), 6, "{stdout}");
    assert!(checks.iter().all(|l| l.trim_end().ends_with(" ok")), "{stdout}");
    let json: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    let r = &json["run_report"];
    let phases: Vec<&str> = r["timeline"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["mode"].as_str().unwrap())
        .collect();
    let first_visual = phases.iter().position(|m| *m == "visual").unwrap();
    let grasp = phases.iter().position(|m| *m == "grasp").unwrap();
    assert!(
        first_visual < grasp && phases[grasp..].contains(&"visual"),
        "{phases:?}"
    );
    assert_eq!(r["toolbox"], "on_carriage");
    assert_eq!(r["collisions"], 0);
    assert!(r["min_visual_partner_distance_m"].as_f64().unwrap() > 0.5);
    assert!(r["final_partner_distance_m"].as_f64().unwrap() <= 1.0);
    assert!(r["haptic_impulse_ns"].as_f64().unwrap() < r["by_hand_impulse_ns"].as_f64().unwrap());
    // The latency table: every loop ran through the whole scenario at its rate and reports its
    // wake-up latency, compute time and overruns. (How many overruns is a wall-time figure of
    // the machine, measured by the run and quoted in benches/README.md, not asserted here.)
    let loops = r["loops"].as_array().unwrap();
    let names: Vec<&str> = loops.iter().map(|l| l["name"].as_str().unwrap()).collect();
    for p in ["sim", "arm", "base", "followme", "planner", "vision"] {
        assert!(names.contains(&p), "{names:?}");
    }
    for l in loops {
        let rate = l["rate_hz"].as_f64().unwrap();
        let cycles = l["cycles"].as_u64().unwrap() as f64;
        // The loop's deadlines spanned the scenario: the cycles it ran and the periods it
        // skipped after an overrun (the sim, whose every cycle is a step, skips too).
        let spanned = cycles + l["missed_periods"].as_u64().unwrap() as f64;
        assert!(spanned >= 180.0 * rate, "{l}");
        // Every overrun skipped at least the period it ran into (the loops skip missed
        // deadlines), and every cycle's wake-up was recorded.
        assert!(
            l["missed_periods"].as_u64().unwrap() >= l["overruns"].as_u64().unwrap(),
            "{l}"
        );
        let wakeup = &l["wakeup"];
        assert!(wakeup["count"].as_u64().unwrap() as f64 == cycles, "{l}");
        eprintln!(
            "{}: {} overruns in {cycles} cycles ({:.3} %), wake-up p99 {} ns",
            l["name"],
            l["overruns"],
            100.0 * l["overruns"].as_f64().unwrap() / cycles,
            wakeup["p99"]
        );
    }
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(
        md.contains("## Loop latency (us)") && md.contains("multi-process"),
        "{md}"
    );
    let mcap = std::fs::read(dir.join("recording.mcap")).unwrap();
    assert_eq!(&mcap[..8], b"\x89MCAP0\r\n");
    let _ = std::fs::remove_dir_all(&dir);
}
