//! Real-time thread set-up: SCHED_FIFO priority, CPU pinning, `mlockall`, stack pre-faulting.
//!
//! Each step reports what it did. A step the system does not permit (not root, no
//! `CAP_SYS_NICE`, a memlock limit) is a warning and the loop still runs, without that
//! guarantee; a setting that can never be right (priority 150, a CPU the machine does not
//! have) is an error from [`RtSettings::validate`] before anything starts.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::sync::Once;

/// How a thread should run. Lives in each process's config section.
#[derive(Debug, Clone, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct RtSettings {
    /// SCHED_FIFO priority 1..=99; `None` keeps SCHED_OTHER.
    pub priority: Option<u8>,
    /// CPU index to pin the thread to; `None` leaves it to the scheduler.
    pub cpu: Option<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` and no heap trimming, so no page fault on the path.
    pub lock_memory: bool,
    /// Bytes of stack to touch before the loop starts (0: none).
    pub prefault_stack_bytes: usize,
}

impl RtSettings {
    /// A loop's settings from a command line: [`RtSettings::hard`] at `priority` when one is
    /// given, else SCHED_OTHER, pinned to `cpu` either way when one is given.
    pub fn for_loop(priority: Option<u8>, cpu: Option<usize>) -> Self {
        match priority {
            Some(p) => Self::hard(p, cpu),
            None => Self { cpu, ..Self::default() },
        }
    }

    /// Settings for a hard-real-time loop: SCHED_FIFO at `priority`, memory locked, 256 KiB of
    /// stack pre-faulted.
    pub fn hard(priority: u8, cpu: Option<usize>) -> Self {
        Self {
            priority: Some(priority),
            cpu,
            lock_memory: true,
            prefault_stack_bytes: 256 * 1024,
        }
    }

    /// Checks what can be checked before starting; `what` names the config section in errors.
    pub fn validate(&self, what: &str) -> Result<(), RtError> {
        if let Some(p) = self.priority {
            if !(1..=99).contains(&p) {
                return Err(RtError::Priority {
                    what: what.to_owned(),
                    priority: p,
                });
            }
        }
        if let Some(cpu) = self.cpu {
            let n = online_cpus();
            if cpu >= n {
                return Err(RtError::NoSuchCpu {
                    what: what.to_owned(),
                    cpu,
                    online: n,
                });
            }
        }
        if self.prefault_stack_bytes > MAX_PREFAULT {
            return Err(RtError::Prefault {
                what: what.to_owned(),
                bytes: self.prefault_stack_bytes,
            });
        }
        Ok(())
    }
}

/// Largest stack pre-fault: the default 2 MiB thread stack minus headroom.
const MAX_PREFAULT: usize = 1024 * 1024;

/// A real-time setting that can never be applied.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum RtError {
    /// Priority outside SCHED_FIFO's range.
    #[error("{what}.priority = {priority}: SCHED_FIFO priorities are 1..=99")]
    Priority {
        /// Config section.
        what: String,
        /// The priority given.
        priority: u8,
    },
    /// CPU index that does not exist.
    #[error("{what}.cpu = {cpu}: this machine has CPUs 0..={} online", online.saturating_sub(1))]
    NoSuchCpu {
        /// Config section.
        what: String,
        /// The CPU given.
        cpu: usize,
        /// CPUs online.
        online: usize,
    },
    /// Stack pre-fault larger than a thread's stack.
    #[error("{what}.prefault_stack_bytes = {bytes}: at most {MAX_PREFAULT} (a thread's stack is 2 MiB)")]
    Prefault {
        /// Config section.
        what: String,
        /// The size given.
        bytes: usize,
    },
}

/// The outcome of one set-up step.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StepOutcome {
    /// Done.
    Ok(String),
    /// Not done; the loop runs without it. The text says why and how to fix it.
    Warn(String),
    /// Not asked for; the text says what the settings left out.
    Skipped(&'static str),
}

/// What [`apply`] did, step by step.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtReport {
    /// SCHED_FIFO priority.
    pub priority: StepOutcome,
    /// CPU pinning.
    pub affinity: StepOutcome,
    /// mlockall.
    pub memory_lock: StepOutcome,
    /// Stack pre-fault.
    pub stack: StepOutcome,
    /// The priority actually in force (0 when SCHED_OTHER).
    pub effective_priority: u32,
    /// The CPU actually pinned to.
    pub effective_cpu: Option<usize>,
}

impl RtReport {
    /// True when some requested step could not be done.
    pub fn has_warnings(&self) -> bool {
        [&self.priority, &self.affinity, &self.memory_lock, &self.stack]
            .iter()
            .any(|s| matches!(s, StepOutcome::Warn(_)))
    }

    /// Logs each step: info for done, warn for not done.
    pub fn log(&self, thread: &str) {
        for (step, outcome) in [
            ("priority", &self.priority),
            ("affinity", &self.affinity),
            ("memory lock", &self.memory_lock),
            ("stack prefault", &self.stack),
        ] {
            match outcome {
                StepOutcome::Ok(m) => tracing::info!(thread, step, "{m}"),
                StepOutcome::Warn(m) => tracing::warn!(thread, step, "{m}"),
                StepOutcome::Skipped(_) => {}
            }
        }
    }
}

/// Each step by name, `; `-separated: `priority ok: SCHED_FIFO priority 80; affinity not
/// asked: no cpu set; ...`.
impl fmt::Display for RtReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let steps = [
            ("priority", &self.priority),
            ("affinity", &self.affinity),
            ("memory lock", &self.memory_lock),
            ("stack prefault", &self.stack),
        ];
        for (k, (step, outcome)) in steps.iter().enumerate() {
            let sep = if k == 0 { "" } else { "; " };
            write!(f, "{sep}{step} {outcome}")?;
        }
        Ok(())
    }
}

impl fmt::Display for StepOutcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepOutcome::Ok(m) => write!(f, "ok: {m}"),
            StepOutcome::Warn(m) => write!(f, "warn: {m}"),
            StepOutcome::Skipped(why) => write!(f, "not asked: {why}"),
        }
    }
}

/// CPUs online (`sysconf(_SC_NPROCESSORS_ONLN)`).
pub fn online_cpus() -> usize {
    // SAFETY: sysconf has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    if n < 1 {
        1
    } else {
        n as usize
    }
}

/// True when the running kernel is PREEMPT_RT (`/sys/kernel/realtime` or `uname -v`).
pub fn kernel_is_preempt_rt() -> bool {
    if let Ok(s) = std::fs::read_to_string("/sys/kernel/realtime") {
        if s.trim() == "1" {
            return true;
        }
    }
    kernel_version().contains("PREEMPT_RT")
}

fn uname_field(field: fn(&libc::utsname) -> &[libc::c_char]) -> String {
    // SAFETY: utsname is plain data; uname fills it.
    let mut u: libc::utsname = unsafe { core::mem::zeroed() };
    if unsafe { libc::uname(&mut u) } != 0 {
        return String::new();
    }
    let bytes: Vec<u8> = field(&u).iter().take_while(|&&c| c != 0).map(|&c| c as u8).collect();
    String::from_utf8_lossy(&bytes).into_owned()
}

/// `uname -v` of the running kernel (its build string, which names PREEMPT_RT).
pub fn kernel_version() -> String {
    uname_field(|u| &u.version)
}

/// `uname -r` of the running kernel (its release, e.g. `6.1.0-28-rt-amd64`).
pub fn kernel_release() -> String {
    uname_field(|u| &u.release)
}

static KERNEL_WARNING: Once = Once::new();

/// Warns once per process when the kernel is not PREEMPT_RT.
pub fn warn_once_if_not_preempt_rt() {
    KERNEL_WARNING.call_once(|| {
        if !kernel_is_preempt_rt() {
            tracing::warn!(
                kernel = %kernel_version(),
                "kernel is not PREEMPT_RT: loops run, but wake-up latency is not bounded"
            );
        }
    });
}

/// Keeps the CPUs out of deep idle states while it lives, by holding `/dev/cpu_dma_latency`
/// open with a target of 0 us (the PM QoS interface cyclictest uses for the same reason).
#[derive(Debug)]
pub struct CpuDmaLatency {
    _file: std::fs::File,
}

impl CpuDmaLatency {
    /// Requests 0 us; `Err` says why not (no such file, not permitted): wake-ups from deep
    /// idle states then add their exit latency.
    pub fn hold_zero() -> Result<Self, String> {
        use std::io::Write as _;
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/cpu_dma_latency")
            .map_err(|e| format!("/dev/cpu_dma_latency: {e}"))?;
        file.write_all(&0i32.to_ne_bytes())
            .map_err(|e| format!("/dev/cpu_dma_latency: {e}"))?;
        Ok(Self { _file: file })
    }
}

fn errno_text() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Applies `settings` to the calling thread (memory locking applies to the whole process).
pub fn apply(settings: &RtSettings) -> RtReport {
    warn_once_if_not_preempt_rt();
    let mut report = RtReport {
        priority: StepOutcome::Skipped("no priority set, SCHED_OTHER"),
        affinity: StepOutcome::Skipped("no cpu set"),
        memory_lock: StepOutcome::Skipped("memory locking off"),
        stack: StepOutcome::Skipped("no stack to prefault"),
        effective_priority: 0,
        effective_cpu: None,
    };

    if settings.lock_memory {
        report.memory_lock = lock_memory();
    }

    if let Some(cpu) = settings.cpu {
        // Any online CPU the cpuset allows, not only those of the inherited mask (a supervisor
        // keeps its children off the real-time CPU; their real-time threads move onto it).
        report.affinity = match pin_current_thread(cpu) {
            Ok(()) => {
                report.effective_cpu = Some(cpu);
                StepOutcome::Ok(format!("pinned to CPU {cpu}"))
            }
            Err(e) => StepOutcome::Warn(format!(
                "could not pin to CPU {cpu} ({e}); is it online and in the process's cpuset?"
            )),
        };
    }

    if let Some(p) = settings.priority {
        report.priority = set_fifo(p);
        if matches!(report.priority, StepOutcome::Ok(_)) {
            report.effective_priority = p as u32;
        }
    }

    if settings.prefault_stack_bytes > 0 {
        prefault_stack(settings.prefault_stack_bytes);
        report.stack = StepOutcome::Ok(format!("{} KiB of stack touched", settings.prefault_stack_bytes / 1024));
    }
    report
}

/// Pins the calling thread to `cpu` (`sched_setaffinity`).
fn pin_current_thread(cpu: usize) -> Result<(), String> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(format!("CPU {cpu} is beyond the {} a CPU set holds", libc::CPU_SETSIZE));
    }
    // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET writes within it (cpu checked
    // above); sched_setaffinity reads size_of::<cpu_set_t>() bytes of it.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(errno_text())
    }
}

fn set_fifo(priority: u8) -> StepOutcome {
    use thread_priority::unix::{
        set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy, ThreadSchedulePolicy,
    };
    use thread_priority::{ThreadPriority, ThreadPriorityValue};
    let value = match ThreadPriorityValue::try_from(priority) {
        Ok(v) => v,
        Err(e) => return StepOutcome::Warn(format!("priority {priority} rejected: {e}")),
    };
    match set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    ) {
        Ok(()) => StepOutcome::Ok(format!("SCHED_FIFO priority {priority}")),
        Err(e) => StepOutcome::Warn(format!(
            "SCHED_FIFO priority {priority} not permitted ({e:?}); running SCHED_OTHER. \
             Fix: run as root, `setcap cap_sys_nice+ep`, or raise `rtprio` in /etc/security/limits.conf"
        )),
    }
}

fn lock_memory() -> StepOutcome {
    // SAFETY: mlockall has no memory-safety preconditions.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc != 0 {
        return StepOutcome::Warn(format!(
            "mlockall failed ({}); pages may fault on the real-time path. \
             Fix: raise `memlock` in /etc/security/limits.conf or run as root",
            errno_text()
        ));
    }
    // Keep freed heap in the process: no trimming, no mmap'd chunks that come and go.
    // SAFETY: mallopt only changes glibc malloc parameters.
    unsafe {
        libc::mallopt(libc::M_TRIM_THRESHOLD, -1);
        libc::mallopt(libc::M_MMAP_MAX, 0);
    }
    StepOutcome::Ok("memory locked (mlockall current|future), heap trimming off".to_owned())
}

/// Touches `bytes` of the calling thread's stack so later calls do not page-fault.
#[inline(never)]
pub fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 16 * 1024;
    fn touch(remaining: usize) {
        let mut buf = [0u8; CHUNK];
        // SAFETY: writing within a local buffer; volatile keeps the write from being elided.
        unsafe { core::ptr::write_volatile(buf.as_mut_ptr(), 1) };
        for i in (0..CHUNK).step_by(4096) {
            // SAFETY: index within the buffer.
            unsafe { core::ptr::write_volatile(buf.as_mut_ptr().add(i), 1) };
        }
        if remaining > CHUNK {
            touch(remaining - CHUNK);
        }
        core::hint::black_box(&buf);
    }
    touch(bytes);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation_names_the_key() {
        let s = RtSettings {
            priority: Some(150),
            ..Default::default()
        };
        let e = s.validate("arm.rt").unwrap_err();
        assert_eq!(e.to_string(), "arm.rt.priority = 150: SCHED_FIFO priorities are 1..=99");
        let s = RtSettings {
            cpu: Some(4096),
            ..Default::default()
        };
        let e = s.validate("base.rt").unwrap_err().to_string();
        assert!(e.starts_with("base.rt.cpu = 4096"), "{e}");
        assert!(RtSettings::hard(80, Some(0)).validate("x").is_ok());
        let s = RtSettings {
            priority: Some(0),
            ..Default::default()
        };
        assert!(s.validate("x").is_err());
    }

    #[test]
    fn apply_runs_every_step_and_reports() {
        // In a plain thread so the test harness's thread is not changed.
        let report = std::thread::spawn(|| {
            apply(&RtSettings {
                priority: None,
                cpu: Some(0),
                lock_memory: false,
                prefault_stack_bytes: 64 * 1024,
            })
        })
        .join()
        .unwrap();
        assert!(matches!(report.affinity, StepOutcome::Ok(_) | StepOutcome::Warn(_)));
        assert!(matches!(report.stack, StepOutcome::Ok(_)));
        assert_eq!(report.priority, StepOutcome::Skipped("no priority set, SCHED_OTHER"));
        let text = report.to_string();
        assert!(
            text.contains("priority not asked: no priority set")
                && text.contains("memory lock not asked: memory locking off")
                && text.contains("stack prefault ok: 64 KiB"),
            "{text}"
        );
        assert_eq!(report.effective_priority, 0);
    }
}
