//! One run per instance: a second `moca sim` on an instance in use is refused before it starts
//! anything, and says which process holds it.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const MOCA: &str = env!("CARGO_BIN_EXE_moca");

#[test]
fn a_second_run_on_an_instance_in_use_is_refused_naming_the_first() {
    let instance = format!("lock{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("moca-instance-test-{}", std::process::id()));
    let mut first = Command::new(MOCA)
        .args(["sim", "--no-rt", "--duration", "3", "--instance", &instance, "--out"])
        .arg(dir.join("first"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The first run holds the lock once its pid is in the lock file.
    let lock = moca_runtime::instance::lock_dir().join(format!("{instance}.lock"));
    let since = Instant::now();
    let holds = || std::fs::read_to_string(&lock).is_ok_and(|t| t.trim() == first.id().to_string());
    while !holds() {
        assert!(
            since.elapsed() < Duration::from_secs(20),
            "the first run never took {}",
            lock.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let second = Command::new(MOCA)
        .args(["sim", "--no-rt", "--duration", "1", "--instance", &instance, "--out"])
        .arg(dir.join("second"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success());
    assert!(
        stderr.contains(&format!("instance `{instance}` is in use by pid {}", first.id())),
        "{stderr}"
    );
    assert!(
        !dir.join("second").join("recording.bin").exists(),
        "the second run recorded"
    );
    assert!(first.wait().unwrap().success(), "the first run went on to its end");
    std::fs::remove_dir_all(&dir).unwrap();
}
