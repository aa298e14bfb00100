//! `moca check-rt`: is this machine ready for hard-real-time loops? One item per line, each
//! ok or warn, and for a warn the fix.

use serde::Serialize;
use std::fs;

/// The verdict on one item.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Level {
    /// As a real-time machine should be.
    Ok,
    /// Loops run, but latency is not what it could be.
    Warn,
}

/// One checked item.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct CheckItem {
    /// What was checked.
    pub item: &'static str,
    /// The verdict.
    pub level: Level,
    /// What was found.
    pub found: String,
    /// How to fix a warning (empty when ok).
    pub fix: String,
}

fn ok(item: &'static str, found: String) -> CheckItem {
    CheckItem {
        item,
        level: Level::Ok,
        found,
        fix: String::new(),
    }
}

fn warn(item: &'static str, found: String, fix: &str) -> CheckItem {
    CheckItem {
        item,
        level: Level::Warn,
        found,
        fix: fix.to_owned(),
    }
}

/// Runs every check.
pub fn check_all() -> Vec<CheckItem> {
    vec![
        check_kernel(),
        check_sched_fifo(),
        check_memlock(),
        check_isolated_cpus(),
        check_governor(),
        check_dma_latency(),
        check_rt_throttling(),
    ]
}

fn check_kernel() -> CheckItem {
    let version = crate::rt::kernel_version();
    let realtime = fs::read_to_string("/sys/kernel/realtime").map(|s| s.trim().to_owned());
    if crate::rt::kernel_is_preempt_rt() {
        ok("PREEMPT_RT kernel", format!("yes ({version})"))
    } else {
        let rt = match realtime {
            Ok(v) => format!("/sys/kernel/realtime = {v}"),
            Err(_) => "/sys/kernel/realtime absent".to_owned(),
        };
        warn(
            "PREEMPT_RT kernel",
            format!("no: {rt}; uname -v: {version}"),
            "install a PREEMPT_RT kernel (Debian: linux-image-rt-amd64; Ubuntu: `pro enable realtime-kernel`)",
        )
    }
}

/// Tries SCHED_FIFO priority 1 on a short-lived thread (the caller's thread is not touched).
fn check_sched_fifo() -> CheckItem {
    let result = std::thread::spawn(|| {
        let param = libc::sched_param { sched_priority: 1 };
        // SAFETY: pthread_self is this thread; param is valid.
        unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) }
    })
    .join();
    let mut rlim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: valid out-pointer.
    unsafe { libc::getrlimit(libc::RLIMIT_RTPRIO, &mut rlim) };
    let limit = if rlim.rlim_cur == libc::RLIM_INFINITY {
        "unlimited".to_owned()
    } else {
        rlim.rlim_cur.to_string()
    };
    match result {
        Ok(0) => ok("SCHED_FIFO permission", format!("permitted (RLIMIT_RTPRIO {limit}, euid {})", euid())),
        Ok(rc) => warn(
            "SCHED_FIFO permission",
            format!("refused: {} (RLIMIT_RTPRIO {limit})", std::io::Error::from_raw_os_error(rc)),
            "run as root, `setcap cap_sys_nice+ep $(which moca)`, or add `@realtime - rtprio 99` to /etc/security/limits.conf",
        ),
        Err(_) => warn("SCHED_FIFO permission", "probe thread panicked".into(), "report this as a bug"),
    }
}

fn euid() -> u32 {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() }
}

fn check_memlock() -> CheckItem {
    let mut rlim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: valid out-pointer.
    unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut rlim) };
    let is_root = euid() == 0;
    if rlim.rlim_cur == libc::RLIM_INFINITY {
        ok("memlock limit", "unlimited".into())
    } else if is_root {
        ok(
            "memlock limit",
            format!(
                "{} KiB, but root (CAP_IPC_LOCK) may lock all memory",
                rlim.rlim_cur / 1024
            ),
        )
    } else {
        warn(
            "memlock limit",
            format!(
                "{} KiB: mlockall of a real-time process will fail",
                rlim.rlim_cur / 1024
            ),
            "add `@realtime - memlock unlimited` to /etc/security/limits.conf (or `ulimit -l unlimited`)",
        )
    }
}

fn check_isolated_cpus() -> CheckItem {
    let isolated = fs::read_to_string("/sys/devices/system/cpu/isolated")
        .unwrap_or_default()
        .trim()
        .to_owned();
    let cmdline = fs::read_to_string("/proc/cmdline").unwrap_or_default();
    let nohz = cmdline
        .split_whitespace()
        .find(|w| w.starts_with("nohz_full="))
        .unwrap_or("")
        .to_owned();
    if !isolated.is_empty() {
        ok(
            "isolated CPUs",
            format!(
                "isolcpus {isolated}{}",
                if nohz.is_empty() {
                    String::new()
                } else {
                    format!(", {nohz}")
                }
            ),
        )
    } else {
        warn(
            "isolated CPUs",
            format!(
                "none ({} CPUs online, all shared with the rest of the system)",
                crate::rt::online_cpus()
            ),
            "boot with `isolcpus=N nohz_full=N rcu_nocbs=N` and pin the arm and base loops to N (rt.cpu)",
        )
    }
}

fn check_governor() -> CheckItem {
    let mut governors: Vec<String> = Vec::new();
    for cpu in 0..crate::rt::online_cpus() {
        let path = format!("/sys/devices/system/cpu/cpu{cpu}/cpufreq/scaling_governor");
        if let Ok(g) = fs::read_to_string(&path) {
            governors.push(format!("cpu{cpu}={}", g.trim()));
        }
    }
    if governors.is_empty() {
        ok(
            "CPU frequency governor",
            "no cpufreq control exposed (fixed frequency or a VM)".into(),
        )
    } else if governors.iter().all(|g| g.ends_with("=performance")) {
        ok("CPU frequency governor", governors.join(" "))
    } else {
        warn(
            "CPU frequency governor",
            governors.join(" "),
            "`cpupower frequency-set -g performance` (frequency changes add wake-up latency)",
        )
    }
}

fn check_dma_latency() -> CheckItem {
    let path = "/dev/cpu_dma_latency";
    match fs::OpenOptions::new().write(true).open(path) {
        Ok(_) => ok(
            "/dev/cpu_dma_latency",
            "writable: moca can hold it at 0 to keep CPUs out of deep C-states".into(),
        ),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => warn(
            "/dev/cpu_dma_latency",
            "absent: C-state exit latency cannot be bounded from user space".into(),
            "enable CONFIG_PM_QOS / boot with `processor.max_cstate=1 intel_idle.max_cstate=0`",
        ),
        Err(e) => warn(
            "/dev/cpu_dma_latency",
            format!("not writable ({e})"),
            "run as root or grant write access to the device",
        ),
    }
}

fn check_rt_throttling() -> CheckItem {
    let runtime = fs::read_to_string("/proc/sys/kernel/sched_rt_runtime_us")
        .unwrap_or_default()
        .trim()
        .to_owned();
    let period = fs::read_to_string("/proc/sys/kernel/sched_rt_period_us")
        .unwrap_or_default()
        .trim()
        .to_owned();
    match runtime.parse::<i64>() {
        Ok(-1) => warn(
            "RT throttling",
            "disabled (sched_rt_runtime_us = -1)".into(),
            "a busy SCHED_FIFO thread can now freeze the machine; keep throttling on unless the loops are proven to sleep",
        ),
        Ok(r) => ok("RT throttling", format!("on: {r} us of every {period} us for real-time tasks")),
        Err(_) => ok("RT throttling", "not exposed".into()),
    }
}

/// The items as aligned lines: `ok   item: found` / `warn item: found -> fix: ...`.
pub fn format_items(items: &[CheckItem]) -> String {
    let width = items.iter().map(|i| i.item.len()).max().unwrap_or(0);
    let mut s = String::new();
    for i in items {
        let tag = match i.level {
            Level::Ok => "ok  ",
            Level::Warn => "warn",
        };
        s.push_str(&format!("{tag} {:<width$}  {}", i.item, i.found));
        if !i.fix.is_empty() {
            s.push_str(&format!("\n     {:<width$}  fix: {}", "", i.fix));
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_item_is_checked_and_warnings_carry_a_fix() {
        let items = check_all();
        let names: Vec<_> = items.iter().map(|i| i.item).collect();
        for want in [
            "PREEMPT_RT kernel",
            "SCHED_FIFO permission",
            "memlock limit",
            "isolated CPUs",
            "CPU frequency governor",
            "/dev/cpu_dma_latency",
        ] {
            assert!(names.contains(&want), "missing {want}");
        }
        for i in &items {
            assert!(!i.found.is_empty(), "{i:?}");
            assert_eq!(i.level == Level::Warn, !i.fix.is_empty(), "{i:?}");
        }
        // The kernel verdict agrees with an independent read of the same facts.
        let kernel = items.iter().find(|i| i.item == "PREEMPT_RT kernel").unwrap();
        let rt = std::fs::read_to_string("/sys/kernel/realtime")
            .map(|s| s.trim() == "1")
            .unwrap_or(false)
            || String::from_utf8(std::process::Command::new("uname").arg("-v").output().unwrap().stdout)
                .unwrap()
                .contains("PREEMPT_RT");
        assert_eq!(kernel.level == Level::Ok, rt);
    }
}
