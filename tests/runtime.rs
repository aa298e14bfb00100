//! End-to-end tests of the runtime: real processes under the supervisor, exchanging messages
//! over iceoryx2, one of them killed; and the command line's answers to bad input.
//!
//! The multi-process tests use the demo processes and run one at a time (they share the two
//! CPUs with SCHED_FIFO loops).

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::sync::Mutex;
use std::time::{Duration, Instant};

const MOCA: &str = env!("CARGO_BIN_EXE_moca");
static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn unique_instance(tag: &str) -> String {
    format!(
        "it{tag}{}x{}",
        std::process::id(),
        moca_runtime::clock::monotonic_now_ns() % 1_000_000_007
    )
}

fn write_config(tag: &str, body: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("moca-test-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("up.toml");
    std::fs::write(&path, body).unwrap();
    path
}

/// A `moca up` child whose stdout and stderr lines arrive on one channel, with arrival times.
struct Up {
    child: std::process::Child,
    lines: mpsc::Receiver<String>,
    seen: Vec<String>,
    /// `wait_for` looks at lines from this index on (lines of several processes interleave).
    from: usize,
}

impl Up {
    fn start(config: &std::path::Path, instance: &str) -> Up {
        let mut child = Command::new(MOCA)
            .args(["up", "--config"])
            .arg(config)
            .args(["--instance", instance])
            .env("RUST_LOG", "info")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start moca up");
        let (tx, rx) = mpsc::channel();
        for stream in [
            Box::new(child.stdout.take().unwrap()) as Box<dyn std::io::Read + Send>,
            Box::new(child.stderr.take().unwrap()),
        ] {
            let tx = tx.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(stream).lines().map_while(Result::ok) {
                    if tx.send(line).is_err() {
                        break;
                    }
                }
            });
        }
        Up {
            child,
            lines: rx,
            seen: Vec::new(),
            from: 0,
        }
    }

    /// From now on, `wait_for` only looks at lines printed after this call.
    fn mark(&mut self) {
        self.from = self.seen.len();
    }

    /// Waits for a line since the last mark containing every one of `needles`; returns it.
    fn wait_for(&mut self, needles: &[&str], timeout: Duration) -> String {
        if let Some(line) = self.seen[self.from..]
            .iter()
            .find(|l| needles.iter().all(|n| l.contains(n)))
        {
            return line.clone();
        }
        let end = Instant::now() + timeout;
        loop {
            let left = end.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    self.seen.push(line.clone());
                    if needles.iter().all(|n| line.contains(n)) {
                        return line;
                    }
                }
                Err(_) => panic!(
                    "no line with {needles:?} within {timeout:?}; output so far:\n{}",
                    self.seen.join("\n")
                ),
            }
        }
    }

    /// Waits for the supervisor to exit; returns its status and every line it printed.
    fn finish(mut self, timeout: Duration) -> (std::process::ExitStatus, Vec<String>) {
        let end = Instant::now() + timeout;
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            if Instant::now() > end {
                let _ = self.child.kill();
                panic!(
                    "moca up did not end within {timeout:?}; output:\n{}",
                    self.seen.join("\n")
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        // Drain what the reader threads still hold.
        while let Ok(line) = self.lines.recv_timeout(Duration::from_millis(300)) {
            self.seen.push(line);
        }
        (status, self.seen)
    }
}

fn field<'a>(line: &'a str, key: &str) -> &'a str {
    let start = line
        .find(&format!("{key}="))
        .unwrap_or_else(|| panic!("no {key}= in {line}"))
        + key.len()
        + 1;
    let rest = &line[start..];
    let end = rest.find(|c: char| c.is_whitespace()).unwrap_or(rest.len());
    rest[..end].trim_matches('"')
}

#[test]
fn two_processes_exchange_10000_states_at_1khz() {
    let _g = serial();
    let instance = unique_instance("x");
    let config = write_config(
        "exchange",
        r#"
[[process]]
name = "writer"
args = ["demo-rt", "--rate", "1000", "--priority", "80", "--cycles", "10000"]

[[process]]
name = "reader"
args = ["demo-soft", "--rate", "2000", "--priority", "70", "--until-seq", "10000", "--state-staleness-ms", "2"]
"#,
    );
    let up = Up::start(&config, &instance);
    let (status, lines) = up.finish(Duration::from_secs(60));
    let out = lines.join("\n");
    assert!(status.success(), "moca up failed:\n{out}");
    let summary_line = lines
        .iter()
        .find(|l| l.contains("reader_summary"))
        .unwrap_or_else(|| panic!("no reader summary:\n{out}"));
    let json: serde_json::Value = serde_json::from_str(summary_line.trim_start_matches("[reader] ")).unwrap();
    let s = &json["reader_summary"];
    let get = |k: &str| s[k].as_u64().unwrap_or_else(|| panic!("{k} missing in {s}"));
    assert_eq!(get("torn"), 0, "torn messages: {s}");
    assert_eq!(get("non_increasing"), 0, "sequence went back: {s}");
    assert!(get("last_seq") >= 10_000, "{s}");
    // A 2 kHz reader of a 1 kHz writer sees most samples; latest-value semantics may skip some.
    assert!(get("new_samples") >= 5_000, "{s}");
    // The writer ran its 10,000 cycles and the exit table lists both loops.
    let table_row = lines
        .iter()
        .find(|l| l.starts_with("writer "))
        .unwrap_or_else(|| panic!("no table row:\n{out}"));
    assert!(table_row.contains(" 10000 "), "{table_row}");
    // latest() is never older than two periods while the writer keeps its period. On a
    // machine that stalls the writer (a VM, no PREEMPT_RT) a sample is as old as the writer's
    // longest gap between two publications, which the writer measures itself (longest period
    // plus the longest compute before its publish): the bound then is that gap, no more.
    let writer_stats = lines
        .iter()
        .find(|l| l.starts_with("[writer] {\"loop_stats\""))
        .unwrap_or_else(|| panic!("no writer stats:\n{out}"));
    let w: serde_json::Value = serde_json::from_str(writer_stats.trim_start_matches("[writer] ")).unwrap();
    let longest_gap =
        w["loop_stats"]["period"]["max"].as_u64().unwrap() + w["loop_stats"]["compute"]["max"].as_u64().unwrap();
    let bound = longest_gap.max(2_000_000);
    eprintln!(
        "max age {} us, writer's longest gap {} us, bound {} us",
        get("max_age_ns") / 1000,
        longest_gap / 1000,
        bound / 1000
    );
    assert!(
        get("max_age_ns") <= bound,
        "latest() returned a sample older than the bound {bound} ns: {s}\nwriter: {w}"
    );
}

#[test]
fn a_killed_process_is_noticed_cleaned_and_restarted() {
    let _g = serial();
    let instance = unique_instance("k");
    let config = write_config(
        "kill",
        r#"
grace_ms = 3000
[[process]]
name = "hard"
args = ["demo-rt", "--rate", "1000", "--priority", "80", "--command-staleness-ms", "300"]

[[process]]
name = "soft"
args = ["demo-soft", "--rate", "10"]
restart = "on-failure"
restart_delay_ms = 1000
"#,
    );
    let mut up = Up::start(&config, &instance);
    let started = up.wait_for(&["started", "process=soft"], Duration::from_secs(20));
    let pid: i32 = field(&started, "pid").parse().unwrap();
    up.wait_for(&["[hard]", "input fresh", "command"], Duration::from_secs(20));

    up.mark();
    let killed_ns = moca_runtime::clock::monotonic_now_ns();
    // SAFETY: plain kill(2) of the child the supervisor reported.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);

    // The survivor notices through staleness within 10 periods of the dead writer (10 Hz).
    let stale = up.wait_for(&["[hard]", "input stale", "command"], Duration::from_secs(5));
    let noticed_ns: u64 = field(&stale, "noticed_ns").parse().unwrap();
    let last_stamp_ns: u64 = field(&stale, "last_stamp_ns").parse().unwrap();
    let period_ns = 100_000_000u64;
    assert!(noticed_ns - last_stamp_ns <= 10 * period_ns, "{stale}");
    assert!(
        noticed_ns.saturating_sub(killed_ns) <= 10 * period_ns,
        "noticed {} ms after the kill",
        (noticed_ns - killed_ns) / 1_000_000
    );

    // The supervisor reports the death, removes the dead node's resources and restarts it;
    // the restarted process opens the same services (a latest-value topic admits one writer,
    // so this fails if the dead writer's port were still registered).
    up.wait_for(&["killed by signal 9", "process=soft"], Duration::from_secs(5));
    up.wait_for(
        &["removed the iceoryx2 resources of 1 dead node"],
        Duration::from_secs(5),
    );
    up.wait_for(&["restarted", "process=soft"], Duration::from_secs(5));
    up.mark();
    up.wait_for(&["[hard]", "input fresh", "command"], Duration::from_secs(10));

    // SAFETY: SIGINT to our own child, the supervisor.
    unsafe { libc::kill(up.child.id() as i32, libc::SIGINT) };
    let (status, lines) = up.finish(Duration::from_secs(15));
    let out = lines.join("\n");
    assert!(status.success(), "moca up did not stop cleanly:\n{out}");
    let soft_row = lines
        .iter()
        .find(|l| l.starts_with("soft ") && l.contains("restarts"))
        .unwrap();
    assert!(soft_row.contains("restarts 1"), "{soft_row}");
}

fn moca(args: &[&str]) -> (i32, String) {
    let out = Command::new(MOCA).args(args).output().expect("run moca");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.code().unwrap_or(-1), text)
}

#[test]
fn check_rt_prints_every_item() {
    let (code, out) = moca(&["check-rt"]);
    let warned = out.lines().any(|l| l.starts_with("warn"));
    assert_eq!(code, if warned { 2 } else { 0 }, "a warning is not a success: {out}");
    assert_eq!(moca(&["check-rt", "--warn-ok"]).0, 0);
    for item in [
        "PREEMPT_RT kernel",
        "SCHED_FIFO permission",
        "memlock limit",
        "isolated CPUs",
        "CPU frequency governor",
        "/dev/cpu_dma_latency",
    ] {
        let line = out
            .lines()
            .find(|l| l.contains(item))
            .unwrap_or_else(|| panic!("{item} missing:\n{out}"));
        assert!(line.starts_with("ok") || line.starts_with("warn"), "{line}");
    }
    let out = Command::new(MOCA)
        .args(["check-rt", "--json", "--warn-ok"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v.as_array().unwrap().len() >= 6);
}

#[test]
fn an_unknown_config_key_is_named() {
    let config = write_config(
        "badkey",
        "[[process]]\nname = \"a\"\nargs = [\"demo-rt\"]\nrestrat = \"never\"\n",
    );
    let (code, out) = moca(&["up", "--config", config.to_str().unwrap()]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("unknown field `restrat`"), "{out}");
    assert!(!out.contains("panicked"), "{out}");
}

#[test]
fn a_rate_of_zero_is_an_error_naming_it() {
    let (code, out) = moca(&[
        "demo-rt",
        "--instance",
        &unique_instance("r0"),
        "--rate",
        "0",
        "--cycles",
        "1",
    ]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("rate 0 Hz"), "{out}");
    assert!(!out.contains("panicked"), "{out}");
}

#[test]
fn a_cpu_that_does_not_exist_is_an_error_naming_it() {
    let (code, out) = moca(&[
        "demo-rt",
        "--instance",
        &unique_instance("cpu"),
        "--cpu",
        "4096",
        "--cycles",
        "1",
    ]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("cpu = 4096") && out.contains("CPUs 0..="), "{out}");
    assert!(!out.contains("panicked"), "{out}");
}

#[test]
fn an_impossible_priority_is_an_error_naming_it() {
    let (code, out) = moca(&[
        "demo-rt",
        "--instance",
        &unique_instance("p"),
        "--priority",
        "150",
        "--cycles",
        "1",
    ]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("priority = 150") && out.contains("1..=99"), "{out}");
}

#[test]
fn a_priority_not_permitted_is_a_warning_and_the_loop_runs() {
    // Without CAP_SYS_NICE and CAP_IPC_LOCK (and RLIMIT_RTPRIO 0), SCHED_FIFO and mlockall are
    // refused: each is a warning naming the fix, and the loop still runs to its end.
    let out = Command::new("setpriv")
        .args([
            "--inh-caps",
            "-sys_nice,-ipc_lock",
            "--bounding-set",
            "-sys_nice,-ipc_lock",
            "--",
        ])
        .arg(MOCA)
        .args([
            "demo-rt",
            "--instance",
            &unique_instance("np"),
            "--priority",
            "80",
            "--cycles",
            "200",
        ])
        .env("RUST_LOG", "info")
        .output()
        .expect("run moca under setpriv (util-linux)");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("SCHED_FIFO priority 80 not permitted") && text.contains("Fix:"),
        "{text}"
    );
    if unsafe { libc::getuid() } == 0 {
        let mut rl = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut rl) };
        if rl.rlim_cur != libc::RLIM_INFINITY {
            assert!(text.contains("mlockall failed"), "{text}");
        }
    }
    let row = text
        .lines()
        .find(|l| l.starts_with("demo-rt "))
        .unwrap_or_else(|| panic!("no table:\n{text}"));
    assert!(row.contains(" 200 "), "{row}");
}
