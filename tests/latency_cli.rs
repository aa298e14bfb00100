//! `moca latency`: each measurement runs briefly and writes what it says (table, JSON with
//! every figure, the SVG plot); bad settings are errors naming the flag. No figure is judged
//! here: speed is for `moca latency` itself to report, not for a test to assert.

use serde_json::Value;
use std::process::Command;
use std::sync::Mutex;

const MOCA: &str = env!("CARGO_BIN_EXE_moca");
/// The measurements keep both CPUs busy; one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(MOCA).args(args).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn temp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("moca-latency-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn json(path: &std::path::Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn ordered(s: &Value) {
    let f = |k: &str| s[k].as_f64().unwrap_or_else(|| panic!("{k} in {s}"));
    let p = |k: &str| s[k].as_u64().map(|v| v as f64);
    assert!(f("min_us") <= f("avg_us") && f("avg_us") <= f("max_us"), "{s}");
    if let (Some(p50), Some(p99)) = (p("p50_us"), p("p99_us")) {
        assert!(f("min_us").floor() <= p50 && p50 <= p99 && p99 <= f("max_us"), "{s}");
    }
}

#[test]
fn loop_beside_cyclictest_writes_the_table_json_and_plot() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let (j, svg) = (temp("loop.json"), temp("loop.svg"));
    let (ok, stdout, stderr) = run(&[
        "latency",
        "loop",
        "-p",
        "80",
        "-i",
        "1000",
        "-l",
        "300",
        "-m",
        "-h",
        "50",
        "--with-cyclictest",
        "--json",
        j.to_str().unwrap(),
        "--plot",
        svg.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    for row in [
        "cyclictest (before)",
        "moca ",
        "cyclictest (after)",
        "# Histogram",
        "p99 moca / cyclictest",
    ] {
        assert!(stdout.contains(row), "no `{row}` in\n{stdout}");
    }
    // The table's overflows are the printed histogram's, column by column.
    let table: Vec<u64> = stdout
        .lines()
        .filter(|l| l.matches(" | ").count() == 2 && !l.starts_with("wake-up"))
        .map(|l| l.rsplit('|').next().unwrap().trim().parse().unwrap())
        .collect();
    let dumped: Vec<u64> = stdout
        .lines()
        .find_map(|l| l.strip_prefix("# Histogram Overflows:"))
        .unwrap()
        .split_whitespace()
        .map(|c| c.parse().unwrap())
        .collect();
    assert_eq!(table.len(), 3, "{stdout}");
    assert_eq!(table, dumped, "{stdout}");
    // Every real-time step says what it did, or why it was not asked for.
    let rt = stderr.lines().find(|l| l.starts_with("thread 0: ")).unwrap();
    assert!(
        rt.contains("priority ") && rt.contains("affinity not asked: no cpu set") && !rt.contains("skipped"),
        "{rt}"
    );
    let v = json(&j);
    let threads = v["threads"].as_array().unwrap();
    assert_eq!(threads.len(), 3);
    assert!(stdout.contains(" >= 50 us\n"), "{stdout}");
    for t in threads {
        assert_eq!(t["wakeup"]["count"], 300, "{t}");
        ordered(&t["wakeup"]);
    }
    assert_eq!(threads[1]["tool"], "moca");
    assert_eq!(v["settings"]["priority"], 80);
    assert_eq!(v["p99_ratio"].as_array().unwrap().len(), 1);
    let svg = std::fs::read_to_string(&svg).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("cyclictest (after) T0"));
}

#[test]
fn ipc_measures_every_transport_with_the_same_count() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let j = temp("ipc.json");
    let (ok, stdout, stderr) = run(&[
        "latency",
        "ipc",
        "-l",
        "2000",
        "--rounds",
        "1",
        "--warmup",
        "100",
        "--json",
        j.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("p50 latest-value topic / atomic floor"), "{stdout}");
    let v = json(&j);
    let names: Vec<&str> = v["transports"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            assert_eq!(t["count"], 2000, "{t}");
            let f = |k: &str| t[k].as_f64().unwrap();
            assert!(f("min_us") <= f("p50_us") && f("p50_us") <= f("p99_us") && f("p99_us") <= f("max_us"));
            t["transport"].as_str().unwrap()
        })
        .collect();
    // The CLDEMOTE variant runs where the CPU has the instruction (the kernel's flags say).
    let cldemote =
        std::fs::read_to_string("/proc/cpuinfo").is_ok_and(|c| c.split_whitespace().any(|w| w == "cldemote"));
    let mut want = vec![
        "atomic",
        "seqlock",
        "seqlock-demote",
        "ring",
        "latest",
        "queue",
        "udp",
        "udp-blocking",
    ];
    if !cldemote {
        want.retain(|t| *t != "seqlock-demote");
    }
    assert_eq!(names, want);
    assert_eq!(v["seqlock_demote_over_floor_p50"].is_f64(), cldemote);
    assert!(v["ring_over_floor_p50"].as_f64().unwrap() > 0.0);
    assert_eq!(v["payload_bytes"], std::mem::size_of::<moca_msgs::ArmState>());
    assert!(v["latest_over_floor_p50"].as_f64().unwrap() > 0.0);
}

#[test]
fn control_runs_both_cycles_in_the_loop() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let j = temp("control.json");
    let (ok, stdout, stderr) = run(&["latency", "control", "-l", "500", "--json", j.to_str().unwrap()]);
    assert!(ok, "{stderr}");
    assert!(stdout.contains("arm ") && stdout.contains("base "), "{stdout}");
    let v = json(&j);
    assert_eq!(v["arm"]["cycles"], 500);
    assert_eq!(
        v["arm"]["safe_outputs"], 0,
        "the arm law never fell back to its safe command"
    );
    assert!(v["base"]["cycles"].as_u64().unwrap() >= 1);
    assert!(v["arm"]["compute_ns"]["p50"].as_u64().unwrap() > 0);
}

#[test]
fn bad_settings_name_the_flag() {
    for (args, flag) in [
        (&["latency", "loop", "-p", "150", "-l", "10"][..], "-p 150"),
        (&["latency", "loop", "-l", "0"][..], "-l 0"),
        (&["latency", "loop", "-a", "64", "-l", "10"][..], "-a 64"),
        (&["latency", "ipc", "--cpu-b", "64"][..], "--cpu-b 64"),
        (&["latency", "control", "--arm-cpu", "64"][..], "--arm-cpu 64"),
    ] {
        let (ok, _, stderr) = run(args);
        assert!(!ok, "{args:?} succeeded");
        assert!(stderr.contains(flag), "{args:?}: {stderr}");
    }
}
