//! The process supervisor: starts the configured processes (the `moca` binary re-executing
//! itself, one subcommand per process), prefixes their output, forwards SIGINT/SIGTERM,
//! reports each exit with its time, removes the iceoryx2 resources of processes that died, and
//! restarts the ones whose policy says so. Its children end with it: each is sent SIGTERM when
//! the supervisor's thread that started it dies (`PR_SET_PDEATHSIG`), and one whose
//! supervisor is already gone when it starts does not run.

use crate::signals;
use crate::topic::cleanup_dead_nodes;
use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader, Read};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// What to do when a process exits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// Leave it stopped; the others go on.
    #[default]
    Never,
    /// Restart it when it died by a signal or exited non-zero.
    OnFailure,
}

/// One process to supervise.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessSpec {
    /// Name shown in logs; also the iceoryx2 node's process name.
    pub name: String,
    /// The `moca` subcommand and its arguments (`--instance` is added by the supervisor).
    pub args: Vec<String>,
    /// Restart policy.
    #[serde(default)]
    pub restart: RestartPolicy,
    /// Restarts allowed before the supervisor gives up on the process.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// Milliseconds to wait before a restart (lets the survivors see the failure as staleness
    /// and take their safe output, instead of racing a process that comes straight back).
    #[serde(default = "default_restart_delay_ms")]
    pub restart_delay_ms: u64,
    /// When this process ends with success, stop the others too (the end of a scenario).
    #[serde(default)]
    pub stops_all: bool,
    /// When this process fails and is not restarted, stop the others too (a run that cannot go
    /// on without it).
    #[serde(default)]
    pub stops_all_on_failure: bool,
    /// Milliseconds after the others that a stop reaches this process (a simulated world's
    /// physics runs on while the robot comes to rest, on the record).
    #[serde(default)]
    pub stop_delay_ms: u64,
}

fn default_max_restarts() -> u32 {
    3
}

fn default_restart_delay_ms() -> u64 {
    500
}

/// A supervisor configuration error.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum SupervisorError {
    /// No process given.
    #[error("no process to start: the config has no [[process]] entry")]
    Empty,
    /// Two processes with one name.
    #[error("process name `{0}` is used twice")]
    DuplicateName(String),
    /// A process without a subcommand.
    #[error("process `{0}`: `args` is empty; it must start with the moca subcommand to run")]
    NoArgs(String),
    /// A name unfit for logs and iceoryx2.
    #[error("process name `{0}` must be non-empty ASCII letters, digits, '_' or '-'")]
    BadName(String),
}

/// Checks names and arguments before anything starts.
pub fn validate(specs: &[ProcessSpec]) -> Result<(), SupervisorError> {
    if specs.is_empty() {
        return Err(SupervisorError::Empty);
    }
    for (i, s) in specs.iter().enumerate() {
        if s.name.is_empty()
            || !s
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return Err(SupervisorError::BadName(s.name.clone()));
        }
        if s.args.is_empty() {
            return Err(SupervisorError::NoArgs(s.name.clone()));
        }
        if specs[..i].iter().any(|o| o.name == s.name) {
            return Err(SupervisorError::DuplicateName(s.name.clone()));
        }
    }
    Ok(())
}

/// One exit of a process.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ProcessExit {
    /// The pid that exited.
    pub pid: u32,
    /// When, since the supervisor started its processes.
    pub after: Duration,
    /// Exit code, if it exited.
    pub code: Option<i32>,
    /// Signal, if a signal killed it.
    pub signal: Option<i32>,
    /// The supervisor started the process again after this exit.
    pub restarted: bool,
}

impl ProcessExit {
    /// True for exit code 0.
    pub fn success(&self) -> bool {
        self.code == Some(0)
    }

    /// How it ended: `exited with code 1`, `killed by signal 9 (SIGKILL)`.
    pub fn how(&self) -> String {
        describe(self.code, self.signal)
    }
}

/// How one process ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExitReport {
    /// Process name.
    pub name: String,
    /// Its last pid.
    pub pid: u32,
    /// Exit code, if it exited.
    pub code: Option<i32>,
    /// Signal, if a signal killed it.
    pub signal: Option<i32>,
    /// Times it was restarted.
    pub restarts: u32,
    /// Every exit, in order (the last is how it ended).
    pub exits: Vec<ProcessExit>,
}

impl ExitReport {
    /// True for exit code 0.
    pub fn success(&self) -> bool {
        self.code == Some(0)
    }
}

fn describe(code: Option<i32>, signal: Option<i32>) -> String {
    match (code, signal) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(s)) => format!("killed by signal {s} ({})", signal_name(s)),
        _ => "ended".to_owned(),
    }
}

/// A signal's name.
pub fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGINT => "SIGINT",
        libc::SIGTERM => "SIGTERM",
        libc::SIGKILL => "SIGKILL",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGHUP => "SIGHUP",
        libc::SIGQUIT => "SIGQUIT",
        libc::SIGFPE => "SIGFPE",
        libc::SIGILL => "SIGILL",
        libc::SIGPIPE => "SIGPIPE",
        libc::SIGSTOP => "SIGSTOP",
        _ => "?",
    }
}

struct Running {
    spec: ProcessSpec,
    child: Option<Child>,
    pid: u32,
    restarts: u32,
    exit: Option<ExitStatus>,
    exits: Vec<ProcessExit>,
    restart_at: Option<Instant>,
    /// When the stop's signal is due, once a stop began, and whether it was sent.
    stop_at: Option<(Instant, bool)>,
}

/// Options of a supervised run.
#[derive(Debug, Clone)]
pub struct SupervisorOptions {
    /// The binary to re-execute (normally `std::env::current_exe()`).
    pub exe: PathBuf,
    /// Instance name passed to every process as `--instance`.
    pub instance: String,
    /// Time children get to stop after SIGTERM/SIGINT before SIGKILL.
    pub grace: Duration,
}

/// Supervises `specs` until every process has ended; returns how each ended.
///
/// On SIGINT/SIGTERM to the supervisor (see [`signals::install_stop_handler`]) the same signal
/// goes to every child, then SIGKILL after the grace period. Each child runs in its own process
/// group, so a terminal's Ctrl-C reaches the children once, through the supervisor.
pub fn run(specs: &[ProcessSpec], opts: &SupervisorOptions) -> std::io::Result<Vec<ExitReport>> {
    let started = Instant::now();
    let mut procs: Vec<Running> = Vec::new();
    for spec in specs {
        let (child, pid) = spawn(spec, opts)?;
        procs.push(Running {
            spec: spec.clone(),
            child: Some(child),
            pid,
            restarts: 0,
            exit: None,
            exits: Vec::new(),
            restart_at: None,
            stop_at: None,
        });
    }

    // The stop's signal, once a stop began, and when the last process's turn came.
    let mut stopping: Option<i32> = None;
    let mut last_turn: Option<Instant> = None;
    let mut killed = false;
    loop {
        if signals::stop_requested() && stopping.is_none() {
            let sig = match signals::last_signal() {
                0 => libc::SIGTERM,
                s => s,
            };
            tracing::info!("stopping: sending {} to every process", signal_name(sig));
            last_turn = Some(begin_stop(&mut procs));
            stopping = Some(sig);
        }
        if let Some(sig) = stopping {
            send_due_stops(&mut procs, sig);
        }
        if let Some(t) = last_turn {
            if !killed && t.elapsed() > opts.grace {
                tracing::warn!(
                    "processes still running {} ms after the stop request: SIGKILL",
                    opts.grace.as_millis()
                );
                signal_all(&procs, libc::SIGKILL);
                killed = true;
            }
        }

        let mut stop_all = false;
        for p in procs.iter_mut() {
            if let Some(at) = p.restart_at {
                if stopping.is_some() {
                    p.restart_at = None;
                } else if Instant::now() >= at {
                    p.restart_at = None;
                    p.restarts += 1;
                    match spawn(&p.spec, opts) {
                        Ok((c, pid)) => {
                            tracing::info!(process = %p.spec.name, pid, "restarted ({} of {})", p.restarts, p.spec.max_restarts);
                            p.child = Some(c);
                            p.pid = pid;
                            p.exit = None;
                            if let Some(e) = p.exits.last_mut() {
                                e.restarted = true;
                            }
                        }
                        Err(e) => tracing::error!(process = %p.spec.name, "restart failed: {e}"),
                    }
                }
            }
            let Some(child) = p.child.as_mut() else { continue };
            let status = match child.try_wait()? {
                Some(s) => s,
                None => continue,
            };
            p.child = None;
            p.exit = Some(status);
            p.exits.push(ProcessExit {
                pid: p.pid,
                after: started.elapsed(),
                code: status.code(),
                signal: status.signal(),
                restarted: false,
            });
            tracing::info!(process = %p.spec.name, pid = p.pid, "{}", describe(status.code(), status.signal()));
            if !status.success() {
                let (cleaned, failed) = cleanup_dead_nodes();
                if cleaned + failed > 0 {
                    tracing::info!("removed the iceoryx2 resources of {cleaned} dead node(s), {failed} failed");
                }
            }
            let wants_restart = p.spec.restart == RestartPolicy::OnFailure && !status.success();
            if stopping.is_none() && wants_restart {
                if p.restarts < p.spec.max_restarts {
                    p.restart_at = Some(Instant::now() + Duration::from_millis(p.spec.restart_delay_ms));
                } else {
                    tracing::error!(process = %p.spec.name, "gave up after {} restarts", p.restarts);
                    stop_all |= p.spec.stops_all_on_failure;
                }
            } else if status.success() {
                stop_all |= p.spec.stops_all;
            } else {
                stop_all |= p.spec.stops_all_on_failure;
            }
        }
        if stop_all && stopping.is_none() {
            tracing::info!("a process that ends the run ended: stopping the others");
            last_turn = Some(begin_stop(&mut procs));
            stopping = Some(libc::SIGTERM);
            send_due_stops(&mut procs, libc::SIGTERM);
        }
        if procs.iter().all(|p| p.child.is_none() && p.restart_at.is_none()) {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // Children that were killed leave their nodes behind; a clean stop leaves nothing.
    cleanup_dead_nodes();
    Ok(procs
        .into_iter()
        .map(|p| {
            let status = p.exit.expect("every process has ended");
            ExitReport {
                name: p.spec.name,
                pid: p.pid,
                code: status.code(),
                signal: status.signal(),
                restarts: p.restarts,
                exits: p.exits,
            }
        })
        .collect())
}

/// Sets when each process's stop is due (now, or its `stop_delay_ms` later); returns the
/// latest of those times.
fn begin_stop(procs: &mut [Running]) -> Instant {
    let now = Instant::now();
    let mut last = now;
    for p in procs.iter_mut() {
        let at = now + Duration::from_millis(p.spec.stop_delay_ms);
        last = last.max(at);
        p.stop_at = Some((at, false));
    }
    last
}

/// Sends `sig` to each live process whose stop is due and not yet sent.
fn send_due_stops(procs: &mut [Running], sig: i32) {
    let now = Instant::now();
    for p in procs.iter_mut() {
        if let Some((at, sent @ false)) = p.stop_at.as_mut() {
            if now >= *at {
                *sent = true;
                if p.child.is_some() {
                    // SAFETY: kill has no memory-safety preconditions; the pid is our own live
                    // child.
                    unsafe { libc::kill(p.pid as libc::pid_t, sig) };
                }
            }
        }
    }
}

fn signal_all(procs: &[Running], sig: i32) {
    for p in procs.iter().filter(|p| p.child.is_some()) {
        // SAFETY: kill has no memory-safety preconditions; the pid is our own live child.
        unsafe { libc::kill(p.pid as libc::pid_t, sig) };
    }
}

fn spawn(spec: &ProcessSpec, opts: &SupervisorOptions) -> std::io::Result<(Child, u32)> {
    let mut cmd = Command::new(&opts.exe);
    cmd.args(&spec.args)
        .arg("--instance")
        .arg(&opts.instance)
        .arg("--process-name")
        .arg(&spec.name)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0);
    let supervisor = std::process::id() as libc::pid_t;
    // SAFETY: the hook runs in the child between fork and exec and calls only prctl(2) and
    // getppid(2), both async-signal-safe; it touches no memory of the parent's.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM as libc::c_ulong) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The supervisor died before the death signal was armed: the child is an orphan.
            if libc::getppid() != supervisor {
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
    let mut child = cmd.spawn()?;
    let pid = child.id();
    tracing::info!(process = %spec.name, pid, "started: {}", spec.args.join(" "));
    if let Some(out) = child.stdout.take() {
        forward(out, spec.name.clone(), false);
    }
    if let Some(err) = child.stderr.take() {
        forward(err, spec.name.clone(), true);
    }
    Ok((child, pid))
}

fn forward(stream: impl Read + Send + 'static, name: String, is_err: bool) {
    std::thread::spawn(move || {
        for line in BufReader::new(stream).lines() {
            let Ok(line) = line else { break };
            if is_err {
                eprintln!("[{name}] {line}");
            } else {
                println!("[{name}] {line}");
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(name: &str, args: &[&str]) -> ProcessSpec {
        ProcessSpec {
            name: name.into(),
            args: args.iter().map(|s| s.to_string()).collect(),
            restart: RestartPolicy::Never,
            max_restarts: 3,
            restart_delay_ms: 500,
            stops_all: false,
            stops_all_on_failure: false,
            stop_delay_ms: 0,
        }
    }

    #[test]
    fn validation_names_the_problem() {
        assert_eq!(validate(&[]), Err(SupervisorError::Empty));
        assert_eq!(
            validate(&[spec("a", &["x"]), spec("a", &["y"])]),
            Err(SupervisorError::DuplicateName("a".into()))
        );
        assert_eq!(validate(&[spec("a", &[])]), Err(SupervisorError::NoArgs("a".into())));
        assert_eq!(
            validate(&[spec("a b", &["x"])]),
            Err(SupervisorError::BadName("a b".into()))
        );
        assert!(validate(&[spec("arm", &["demo-rt"])]).is_ok());
    }
}
