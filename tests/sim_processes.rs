//! The paper's experiment on both executors of the one graph, with the same seed: in lockstep
//! (twice: the same bytes) and on the processes (`moca sim` starts a process per node under the
//! supervisor, the arm and base at SCHED_FIFO where permitted, records every topic and writes the
//! run directory). Both meet every check of the paper's experiment. In its own test binary, so
//! that no other test competes for the two cores while the loops run in real time (about three
//! minutes).

mod common;

use common::sim;

/// The checks `moca sim` printed (their names), each met or not.
fn checks(stdout: &str) -> Vec<(String, bool)> {
    stdout
        .lines()
        .filter(|l| l.trim_end().ends_with(" ok") || l.trim_end().ends_with("FAILED"))
        .map(|l| {
            let name = l.trim().split("  ").next().unwrap_or("").to_owned();
            (name, l.trim_end().ends_with(" ok"))
        })
        .collect()
}

#[test]
fn the_same_seed_meets_the_papers_checks_on_both_executors() {
    let pid = std::process::id();
    let root = std::env::temp_dir().join(format!("moca-executors-{pid}"));
    // The lockstep, twice: the same bytes.
    let (a, b) = (root.join("lockstep-a"), root.join("lockstep-b"));
    let (lockstep, _) = sim(&a, &["--lockstep", "--seed", "1"]);
    sim(&b, &["--lockstep", "--seed", "1"]);
    let bytes = |d: &std::path::Path| std::fs::read(d.join("recording.bin")).unwrap();
    assert!(bytes(&a) == bytes(&b), "two lockstep runs of seed 1 differ");
    // The processes, in real time.
    let dir = root.join("processes");
    let (stdout, json) = sim(&dir, &["--seed", "1", "--instance", &format!("test{pid}")]);
    // The same checks on both, all met.
    let (on_lockstep, on_processes) = (checks(&lockstep), checks(&stdout));
    assert_eq!(on_lockstep.len(), 6, "{lockstep}");
    assert!(on_lockstep.iter().all(|(_, ok)| *ok), "{lockstep}");
    let names = |c: &[(String, bool)]| c.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&on_lockstep), names(&on_processes));
    assert!(on_processes.iter().all(|(_, ok)| *ok), "{stdout}");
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
    for p in ["world", "arm", "base", "followme", "planner", "vision"] {
        assert!(names.contains(&p), "{names:?}");
    }
    for l in loops {
        let rate = l["rate_hz"].as_f64().unwrap();
        let cycles = l["cycles"].as_u64().unwrap() as f64;
        // The loop's deadlines spanned the scenario: the cycles it ran and the periods it
        // skipped after an overrun (the world, whose every cycle is a step, skips too; the arm
        // counts the states it did not see).
        let spanned = cycles + l["missed_periods"].as_u64().unwrap() as f64;
        assert!(spanned >= 180.0 * rate, "{l}");
        // Every overrun of a clock-paced loop skipped at least the period it ran into (the
        // loops skip missed deadlines; the arm, paced by its device, takes the newest state
        // whenever it is late), and every cycle's wake-up was recorded.
        if l["name"] != "arm" {
            assert!(
                l["missed_periods"].as_u64().unwrap() >= l["overruns"].as_u64().unwrap(),
                "{l}"
            );
        }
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
    let _ = std::fs::remove_dir_all(&root);
}
