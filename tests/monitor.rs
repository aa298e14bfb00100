//! `moca ps`, `moca topics` and `moca top` on a running `moca sim`: the processes and topics
//! listed, and the live monitor drawn in a terminal (tmux holds it; capture-pane reads the
//! screen), ended with `q`. In its own test binary: the run's loops are real time.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const MOCA: &str = env!("CARGO_BIN_EXE_moca");

fn moca(args: &[&str]) -> (bool, String) {
    let out = Command::new(MOCA).args(args).output().unwrap();
    (
        out.status.success(),
        format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ),
    )
}

/// A tmux server of this test's own.
fn tmux(socket: &str, args: &[&str]) -> std::process::Output {
    Command::new("tmux").args(["-L", socket]).args(args).output().unwrap()
}

struct Run(Child);

impl Drop for Run {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn a_running_sim_is_listed_and_monitored_live() {
    let pid = std::process::id();
    let instance = format!("monitor{pid}");
    let dir = std::env::temp_dir().join(format!("moca-monitor-{pid}"));
    let mut run = Run(Command::new(MOCA)
        .args(["sim", "--duration", "30", "--instance", &instance, "--out"])
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap());
    let nodes = ["arm", "base", "followme", "planner", "vision", "world"];
    let give_up = Instant::now() + Duration::from_secs(60);
    let ps = loop {
        let (ok, out) = moca(&["ps", "--instance", &instance]);
        if ok
            && nodes
                .iter()
                .all(|n| out.lines().any(|l| l.starts_with(n) && l.contains("alive")))
        {
            break out;
        }
        assert!(run.0.try_wait().unwrap().is_none(), "the run ended early");
        assert!(Instant::now() < give_up, "the processes never all came up: {out}");
        std::thread::sleep(Duration::from_millis(500));
    };
    // Each a pid of its own, a live one.
    for n in nodes {
        let line = ps.lines().find(|l| l.starts_with(n)).unwrap();
        let pid: u32 = line.split_whitespace().nth(2).unwrap().parse().unwrap();
        assert!(std::path::Path::new(&format!("/proc/{pid}")).exists(), "{line}");
    }
    std::thread::sleep(Duration::from_secs(3));
    let (ok, topics) = moca(&["topics", "--instance", &instance]);
    assert!(ok, "{topics}");
    for t in ["arm/state", "base/odometry", "followme/output", "world/truth"] {
        let line = topics
            .lines()
            .find(|l| l.starts_with(t))
            .unwrap_or_else(|| panic!("{t}: {topics}"));
        assert!(line.ends_with("fresh"), "{line}");
    }

    let socket = format!("moca-test-{pid}");
    let top = format!("{MOCA} top --instance {instance}");
    let started = tmux(
        &socket,
        &["new-session", "-d", "-s", "top", "-x", "160", "-y", "50", &top],
    );
    assert!(started.status.success(), "{}", String::from_utf8_lossy(&started.stderr));
    std::thread::sleep(Duration::from_secs(4));
    let screen = String::from_utf8_lossy(&tmux(&socket, &["capture-pane", "-t", "top", "-p"]).stdout).into_owned();
    assert!(screen.contains("loops (us)") && screen.contains(" topics "), "{screen}");
    for n in ["arm", "base", "world"] {
        assert!(
            screen
                .lines()
                .any(|l| l.contains(&format!("│{n} ")) && l.contains("running") && l.contains("1000")),
            "{n} at 1000 Hz: {screen}"
        );
    }
    let modes = [
        "visual", "haptic", "grasp", "place", "stopped", "release", "return", "search",
    ];
    let follow = screen.lines().find(|l| l.contains("follow-me")).unwrap_or("");
    assert!(modes.iter().any(|m| follow.contains(m)), "{screen}");
    assert!(
        screen.contains("partner (sim truth)") && screen.contains("m from the hand"),
        "{screen}"
    );
    // Two captures a second and more apart: it refreshes.
    std::thread::sleep(Duration::from_millis(1500));
    let later = String::from_utf8_lossy(&tmux(&socket, &["capture-pane", "-t", "top", "-p"]).stdout).into_owned();
    assert_ne!(screen, later, "the screen did not change");
    // q ends it.
    tmux(&socket, &["send-keys", "-t", "top", "q"]);
    let give_up = Instant::now() + Duration::from_secs(5);
    while tmux(&socket, &["has-session", "-t", "top"]).status.success() {
        assert!(Instant::now() < give_up, "moca top did not end on q");
        std::thread::sleep(Duration::from_millis(100));
    }
    tmux(&socket, &["kill-server"]);
    let status = run.0.wait().unwrap();
    assert!(status.code().is_some(), "{status:?}");
    let (ok, out) = moca(&["ps", "--instance", &instance]);
    assert!(!ok && out.contains("no process"), "{out}");
    let _ = std::fs::remove_dir_all(&dir);
}
