//! Another local user beside the robot: they can neither enter moca's directory nor write into
//! a run's shared memory, and a file they plant with the run's prefix does not keep the next
//! run from starting. The test makes the user (`useradd`) and removes it after, and runs as
//! root; moca's directory is the test's own (`MOCA_RUNTIME_DIR`), so are the files it checks and
//! removes.

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const MOCA: &str = env!("CARGO_BIN_EXE_moca");
const SHM: &str = "/dev/shm";

/// A local user made for the test, removed when dropped.
struct OtherUser {
    name: String,
    uid: u32,
}

impl OtherUser {
    fn make() -> Self {
        // SAFETY: geteuid cannot fail.
        assert_eq!(unsafe { libc::geteuid() }, 0, "this test makes a user: it runs as root");
        let name = format!("mocat{}", std::process::id() % 100_000);
        let made = Command::new("useradd")
            .args(["--system", "--no-create-home", "--shell", "/usr/sbin/nologin", &name])
            .output()
            .expect("useradd (Debian's passwd) makes the second user");
        assert!(
            made.status.success(),
            "useradd: {}",
            String::from_utf8_lossy(&made.stderr)
        );
        let id = Command::new("id").args(["-u", &name]).output().unwrap();
        let uid = String::from_utf8_lossy(&id.stdout).trim().parse().unwrap();
        Self { name, uid }
    }

    /// `script` run by `sh` as this user, with no groups.
    fn sh(&self, script: &str) -> Output {
        Command::new("setpriv")
            .args([
                &format!("--reuid={}", self.name),
                &format!("--regid={}", self.name),
                "--clear-groups",
                "sh",
                "-c",
                script,
            ])
            .output()
            .expect("setpriv (util-linux) runs a command as the second user")
    }
}

impl Drop for OtherUser {
    fn drop(&mut self) {
        let _ = Command::new("userdel").arg(&self.name).status();
    }
}

/// The test's moca directory and the bus files of its prefix, removed when dropped.
struct Home(PathBuf);

impl Home {
    fn prefix(&self) -> String {
        std::fs::read_to_string(self.0.join("bus-prefix"))
            .unwrap()
            .trim()
            .to_owned()
    }

    fn bus_files(&self) -> Vec<PathBuf> {
        let Ok(prefix) = std::fs::read_to_string(self.0.join("bus-prefix")) else {
            return Vec::new();
        };
        let prefix = prefix.trim().to_owned();
        std::fs::read_dir(SHM)
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
            .map(|e| e.path())
            .collect()
    }
}

impl Drop for Home {
    fn drop(&mut self) {
        for f in self.bus_files() {
            let _ = std::fs::remove_file(f);
        }
        let _ = std::fs::remove_dir_all(&self.0);
        let _ = std::fs::remove_dir_all(configs(&self.0));
    }
}

/// Where the runs' configs go: beside `home`, removed with it.
fn configs(home: &Path) -> PathBuf {
    home.with_extension("configs")
}

/// `moca up` of a 1 kHz writer and a reader for `cycles` cycles, in `home`.
fn up(home: &Path, tag: &str, cycles: u32) -> Child {
    let config = configs(home).join(format!("{tag}.toml"));
    std::fs::create_dir_all(config.parent().unwrap()).unwrap();
    std::fs::write(
        &config,
        format!(
            r#"
[[process]]
name = "writer"
args = ["demo-rt", "--rate", "1000", "--cycles", "{cycles}"]

[[process]]
name = "reader"
args = ["demo-soft", "--rate", "100", "--until-seq", "{cycles}"]
"#
        ),
    )
    .unwrap();
    Command::new(MOCA)
        .args(["up", "--config"])
        .arg(&config)
        .args(["--instance", &format!("users{tag}{}", std::process::id())])
        .env("MOCA_RUNTIME_DIR", home)
        .env("RUST_LOG", "info")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn finished(child: Child) -> (bool, String) {
    let out = child.wait_with_output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

#[test]
fn another_user_can_neither_write_into_a_run_nor_keep_one_from_starting() {
    let user = OtherUser::make();
    let home = Home(PathBuf::from(format!("/run/moca-users-test-{}", std::process::id())));

    let (ok, out) = finished(up(&home.0, "first", 500));
    assert!(ok, "the first run failed:\n{out}");
    let meta = std::fs::symlink_metadata(&home.0).unwrap();
    assert_eq!(meta.permissions().mode() & 0o777, 0o700, "moca's directory");
    let prefix = home.prefix();
    let left = home.bus_files();
    assert!(
        left.iter().any(|f| f.to_string_lossy().ends_with(".global_mgmt")),
        "iceoryx2's global management segment has this user's prefix: {left:?}"
    );
    for f in &left {
        let m = std::fs::metadata(f).unwrap();
        assert_eq!(m.permissions().mode() & 0o077, 0, "{} is open to others", f.display());
    }

    // While a run runs, every file of its bus is closed to the other user, and so is moca's
    // directory.
    let running = up(&home.0, "second", 4000);
    let since = Instant::now();
    while home.bus_files().len() <= left.len() {
        assert!(
            since.elapsed() < Duration::from_secs(20),
            "the second run made no bus files"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    let files = home.bus_files();
    let list: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    let tries = user.sh(&format!(
        "for f in {}; do if printf 0123456789abcdef >> \"$f\" 2>/dev/null; then echo \"wrote $f\"; fi; done; \
         if ls {} >/dev/null 2>&1; then echo 'entered the directory'; fi; \
         if ls {}/iceoryx2 >/dev/null 2>&1; then echo 'entered the bus directory'; fi",
        list.join(" "),
        home.0.display(),
        home.0.display(),
    ));
    let said = String::from_utf8_lossy(&tries.stdout);
    assert!(said.trim().is_empty(), "as uid {}: {said}", user.uid);
    let (ok, out) = finished(running);
    assert!(ok, "the second run failed:\n{out}");

    // Before the next run, the other user plants files with the run's prefix for it to open:
    // iceoryx2's global management segment under its own name (as after a reboot, before moca
    // made it), 16 bytes that stopped every start when the segment was world-writable, and a
    // data segment.
    let global = left
        .iter()
        .find(|f| f.to_string_lossy().ends_with(".global_mgmt"))
        .unwrap()
        .clone();
    std::fs::remove_file(&global).unwrap();
    let planted = [global, PathBuf::from(format!("{SHM}/{prefix}planted.data"))];
    for p in &planted {
        let made = user.sh(&format!(
            "printf 0123456789abcdef > {} && chmod 666 {}",
            p.display(),
            p.display()
        ));
        assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
        assert_eq!(std::fs::metadata(p).unwrap().uid(), user.uid);
    }
    // The next run starts, and says what it removed.
    let (ok, out) = finished(up(&home.0, "third", 500));
    assert!(ok, "the third run failed:\n{out}");
    for p in &planted {
        assert!(out.contains(&format!("removed {}", p.display())), "{out}");
        // Gone, or made again by the run, its own alone.
        if let Ok(m) = std::fs::symlink_metadata(p) {
            assert_eq!((m.uid(), m.permissions().mode() & 0o077), (0, 0), "{}", p.display());
        }
    }
}
