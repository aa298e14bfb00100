//! `moca sim` on the processes: one process per node of the graph under the supervisor (the
//! real-time ones at their configured SCHED_FIFO priority and CPU where permitted), and this
//! process as the recorder: it samples the topics off every node's path into the run's
//! observer, shows progress, and collects each loop's statistics at the end.

use super::fault::Fault;
use super::recorder::Recorder;
use super::Run;
use crate::graph;
use anyhow::{Context as _, Result};
use moca_report::record::{
    FaultReport, LoopReport, ProcessExitReport, ProcessReport, RunCounters, RunObserver, RunReport, RECORDING_MAGIC,
    RECORD_COLUMNS,
};
use moca_runtime::msg::LoopStatsMsg;
use moca_runtime::port::{Bus, LatestRead};
use moca_runtime::process::loop_stats_topic;
use moca_runtime::signals;
use moca_runtime::supervisor::{self, ProcessSpec, RestartPolicy, SupervisorOptions};
use moca_runtime::topic::{self, Context};
use moca_tasks::vision::tracker::PartnerState;
use std::path::Path;
use std::time::{Duration, Instant};

/// What a multi-process run is given beyond the run itself: how its processes find it.
pub struct Options<'a> {
    /// The run.
    pub run: &'a Run,
    /// Arguments every node's process gets: the scenario, the config, the devices, the seed,
    /// the duration, as `moca sim` was given them.
    pub node_args: Vec<String>,
    /// Instance name (default: `sim<pid>`).
    pub instance: Option<String>,
    /// Real-time placement of the loops (where permitted).
    pub realtime: bool,
    /// The recorder's period (ms).
    pub record_every_ms: u64,
    /// The plots' period (ms).
    pub trace_every_ms: u64,
    /// What the supervisor does when a soft process (vision, follow-me, planner) fails.
    pub restart: RestartPolicy,
    /// The file the recording streams to as it is recorded (once a second), if any.
    pub stream_to: Option<&'a Path>,
    /// Faults to inject into the nodes' processes.
    pub faults: &'a [Fault],
}

/// Where a fault is: waiting for its time, or a freeze waiting for its end.
enum Injection {
    Due,
    Frozen { pid: i32, until: Instant },
    Done,
}

/// Injects the run's faults into the nodes' processes: at a fault's simulated time, SIGKILL, or
/// SIGSTOP and, its duration later (wall time, as the others' staleness is), SIGCONT.
struct Injector<'a> {
    faults: Vec<(&'a Fault, Injection)>,
    /// What was injected, for the report.
    injected: Vec<FaultReport>,
}

impl<'a> Injector<'a> {
    fn new(faults: &'a [Fault]) -> Self {
        Self {
            faults: faults.iter().map(|f| (f, Injection::Due)).collect(),
            injected: Vec::new(),
        }
    }

    /// At simulated time `sim_ns`: the faults that are due, and the freezes that end.
    fn at(&mut self, sim_ns: u64) {
        let now = Instant::now();
        for (fault, state) in &mut self.faults {
            match state {
                Injection::Due if fault.down_at(sim_ns) => {
                    let Some(pid) = node_process(fault.node) else {
                        tracing::warn!("fault {}: no process of node `{}` to signal", fault.kind(), fault.node);
                        *state = Injection::Done;
                        continue;
                    };
                    let sig = if fault.for_s.is_some() {
                        libc::SIGSTOP
                    } else {
                        libc::SIGKILL
                    };
                    // SAFETY: kill(2) has no memory-safety preconditions; the pid is our child.
                    unsafe { libc::kill(pid, sig) };
                    tracing::info!(
                        "fault: {} {} (pid {pid}) at {:.3} s",
                        fault.kind(),
                        fault.node,
                        sim_ns as f64 * 1e-9
                    );
                    self.injected.push(fault.report(sim_ns as f64 * 1e-9, Some(pid as u32)));
                    *state = match fault.for_s {
                        Some(d) => Injection::Frozen {
                            pid,
                            until: now + Duration::from_secs_f64(d),
                        },
                        None => Injection::Done,
                    };
                }
                Injection::Frozen { pid, until } if now >= *until => {
                    // SAFETY: as above.
                    unsafe { libc::kill(*pid, libc::SIGCONT) };
                    *state = Injection::Done;
                }
                _ => {}
            }
        }
    }

    /// Every frozen process thawed (the run is ending).
    fn thaw_all(&mut self) {
        for (_, state) in &mut self.faults {
            if let Injection::Frozen { pid, .. } = state {
                // SAFETY: as above.
                unsafe { libc::kill(*pid, libc::SIGCONT) };
                *state = Injection::Done;
            }
        }
    }
}

/// The pid of this process's child that runs node `node` (`moca process NODE ...`).
fn node_process(node: &str) -> Option<i32> {
    let me = std::process::id().to_string();
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: i32 = e.file_name().to_str()?.parse().ok()?;
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
        // The parent is the fourth field, after the command's `(...)`.
        let ppid = stat.rsplit_once(')')?.1.split_whitespace().nth(1)?;
        if ppid != me {
            return None;
        }
        let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
        let args: Vec<&[u8]> = cmdline.split(|b| *b == 0).collect();
        (args.get(1) == Some(&b"process".as_slice()) && args.get(2) == Some(&node.as_bytes())).then_some(pid)
    })
}

/// The soft processes: their readers take a gap in their outputs as staleness, so the
/// supervisor may start them again.
const SOFT: [&str; 4] = [
    graph::LOCALIZATION.name,
    graph::VISION.name,
    graph::FOLLOWME.name,
    graph::PLANNER.name,
];

/// Restarts of a soft process before the run gives up on it.
const MAX_RESTARTS: u32 = 3;
/// The wait before a restart (ms): the survivors see the gap as staleness and take their safe
/// outputs first.
const RESTART_DELAY_MS: u64 = 500;

/// How long the world runs on after the robot's processes (the device servers on its plants
/// among them) were stopped (ms): the physics does not stop with the software, and the
/// recording shows how the robot came to rest, its plants told to stop by their commands'
/// staleness.
const WORLD_RUNS_ON_MS: u64 = 1000;

/// A server of a device's protocol on the world's plant (`moca <subcommand> --world`), at the
/// world's real-time placement; its failure ends the run.
fn device_server(o: &Options, name: &str, subcommand: [&str; 2]) -> ProcessSpec {
    let cfg = &o.run.config;
    let mut args: Vec<String> = subcommand.iter().map(|a| (*a).to_owned()).collect();
    args.push("--world".into());
    args.extend(o.node_args.iter().cloned());
    if let (true, Some(p)) = (o.realtime, cfg.realtime.of(graph::WORLD.name)) {
        args.extend([
            "--priority".into(),
            p.priority.to_string(),
            "--cpu".into(),
            p.cpu.to_string(),
        ]);
    }
    ProcessSpec {
        name: name.into(),
        args,
        restart: RestartPolicy::Never,
        max_restarts: 0,
        restart_delay_ms: 0,
        stops_all: false,
        stops_all_on_failure: true,
        stop_delay_ms: 0,
    }
}

/// The processes, in start order: the consumers first, the world last (it starts the scenario
/// once every other node answers).
fn specs(o: &Options) -> Vec<ProcessSpec> {
    let cfg = &o.run.config;
    // The device servers on the world's arm and base, before the nodes that connect to them.
    let fci = cfg
        .devices
        .simulated_franka()
        .then(|| device_server(o, FCI_PROCESS, ["fci", "serve"]));
    let ros2 = cfg
        .devices
        .simulated_ros2()
        .then(|| device_server(o, ROS2_PROCESS, ["ros2", "base-sim"]));
    let nodes = graph::NODES.iter().rev().filter(|n| super::runs(n, o.run)).map(|n| {
        let mut args: Vec<String> = vec!["process".into(), n.name.into()];
        args.extend(o.node_args.iter().cloned());
        if let (true, Some(p)) = (o.realtime, cfg.realtime.of(n.name)) {
            args.extend([
                "--priority".into(),
                p.priority.to_string(),
                "--cpu".into(),
                p.cpu.to_string(),
            ]);
        }
        let restart = if SOFT.contains(&n.name) {
            o.restart
        } else {
            RestartPolicy::Never
        };
        ProcessSpec {
            name: n.name.into(),
            args,
            restart,
            max_restarts: if restart == RestartPolicy::Never {
                0
            } else {
                MAX_RESTARTS
            },
            restart_delay_ms: RESTART_DELAY_MS,
            // The world ends the run; any node that fails for good ends it too.
            stops_all: n.name == graph::WORLD.name,
            stops_all_on_failure: true,
            stop_delay_ms: if n.name == graph::WORLD.name {
                WORLD_RUNS_ON_MS
            } else {
                0
            },
        }
    });
    fci.into_iter().chain(ros2).chain(nodes).collect()
}

/// The process of the simulated Summit driver that serves the world's base
/// (`devices.ros2.simulate`).
pub const ROS2_PROCESS: &str = "ros2";

/// The process of the virtual Panda that serves the world's arm (`devices.franka.simulate`).
pub const FCI_PROCESS: &str = "fci";

/// The report of one process's exits.
fn process_report(r: &supervisor::ExitReport) -> ProcessReport {
    ProcessReport {
        name: r.name.clone(),
        restarts: r.restarts,
        exits: r
            .exits
            .iter()
            .map(|e| ProcessExitReport {
                at_s: e.after.as_secs_f64(),
                pid: e.pid,
                code: e.code,
                signal: e.signal,
                how: e.how(),
                restarted: e.restarted,
            })
            .collect(),
    }
}

/// The last statistics node `name`'s loop published, whatever their age.
fn stats_of<R: LatestRead<LoopStatsMsg>>(loops: &mut [(&str, R)], name: &str) -> Option<LoopStatsMsg> {
    loops
        .iter_mut()
        .find(|(n, _)| *n == name)
        .and_then(|(_, r)| r.read(0).sample().map(|s| s.msg))
}

/// The progress line of a loop's statistics.
fn health(stats: Option<LoopStatsMsg>) -> String {
    stats.map_or("-".to_string(), |m| {
        format!(
            "{} wake-up p99 {:.0} max {:.0} us, {} overruns",
            m.name_str(),
            m.wakeup.p99 as f64 / 1e3,
            m.wakeup.max as f64 / 1e3,
            m.overruns
        )
    })
}

/// How a multi-process run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Ended {
    /// The scenario ran to its end.
    Completed,
    /// A stop was requested (Ctrl-C) before.
    Stopped,
    /// These processes failed (their names).
    Failed(Vec<String>),
}

/// Appends what `bytes` gained since `flushed` to `file`: once written, it outlives this
/// process (the kernel's page cache has it if the process is killed). A write that fails
/// (a full disk) is named once and streaming stops; the run keeps its recording in memory.
fn stream(file: &mut Option<(std::fs::File, &Path)>, bytes: &[u8], flushed: &mut usize) {
    use std::io::Write as _;
    if let Some((f, path)) = file {
        if let Err(e) = f.write_all(&bytes[*flushed..]) {
            tracing::warn!(
                "cannot stream the recording to {}: {e}; it is written at the end",
                path.display()
            );
            *file = None;
            return;
        }
        *flushed = bytes.len();
    }
}

/// Runs the processes and records them into `bytes` (the recording's format, streamed to
/// `stream_to` as it grows; the caller writes it whole at the end); returns the report, and
/// how the run ended.
pub fn run(o: &Options, bytes: &mut Vec<u8>) -> Result<(RunReport, Ended)> {
    let run = o.run;
    let instance = o
        .instance
        .clone()
        .unwrap_or_else(|| format!("sim{}", std::process::id()));
    // One run per instance, refused before anything starts; held to the end of the run.
    let _instance = moca_runtime::instance::InstanceLock::acquire(&instance)?;
    let (cleaned, _) = topic::cleanup_dead_nodes();
    if cleaned > 0 {
        tracing::info!("removed the iceoryx2 resources of {cleaned} dead node(s) from earlier runs");
    }
    let ctx = Context::new(&instance, "recorder")?;
    let mut rec = Recorder::open(&ctx, &run.scenario)?;
    let specs = specs(o);
    supervisor::validate(&specs)?;
    // Each node's loop statistics, in the graph's order.
    let mut fci_stats = run
        .config
        .devices
        .simulated_franka()
        .then(|| ctx.reader(&graph::FCI_STATS))
        .transpose()?;
    let mut ros2_stats = run
        .config
        .devices
        .simulated_ros2()
        .then(|| ctx.reader(&graph::ROS2_STATS))
        .transpose()?;
    let mut loops = graph::NODES
        .iter()
        .filter(|n| specs.iter().any(|s| s.name == n.name))
        .map(|n| Ok((n.name, ctx.reader(&loop_stats_topic(n.name))?)))
        .collect::<Result<Vec<_>, topic::TopicError>>()?;
    let sup = SupervisorOptions {
        exe: std::env::current_exe().context("cannot find the moca executable to re-execute")?,
        instance: instance.clone(),
        grace: Duration::from_secs(3),
    };
    if o.realtime {
        // The children inherit this thread's CPU set; their hard loops move to their own CPUs.
        let soft = run.config.realtime.soft_cpu;
        let placed = core_affinity::get_core_ids()
            .unwrap_or_default()
            .into_iter()
            .find(|c| c.id == soft)
            .is_some_and(core_affinity::set_for_current);
        if !placed {
            tracing::warn!("could not keep the soft processes on CPU {soft}");
        }
    }
    let supervisor = std::thread::spawn(move || supervisor::run(&specs, &sup));

    bytes.extend_from_slice(RECORDING_MAGIC);
    bytes.extend_from_slice(&(RECORD_COLUMNS.len() as u32).to_le_bytes());
    let mut streamed = o
        .stream_to
        .map(|p| {
            std::fs::File::create(p)
                .map(|f| (f, p))
                .with_context(|| format!("cannot create {}", p.display()))
        })
        .transpose()?;
    let mut flushed = 0;
    let mut next_flush = Instant::now();
    let mut observer = RunObserver::new(&run.scenario, run.seed, &run.config.followme);
    let mut counters = RunCounters::default();
    let period = Duration::from_millis(o.record_every_ms);
    let trace_every = (o.trace_every_ms / o.record_every_ms).max(1);
    let mut last_time = 0;
    let mut samples = 0u64;
    let mut last_truth = None;
    let mut progress = super::progress::Progress::new("processes", run.duration_s);
    let mut next_progress = Instant::now();
    let mut next = Instant::now();
    let mut injector = Injector::new(o.faults);
    loop {
        let done = supervisor.is_finished();
        injector.at(last_time);
        if let Some(t) = rec.truth_after(last_time) {
            let dt = (t.sim_time_ns - last_time) as f64 * 1e-9;
            last_time = t.sim_time_ns;
            last_truth = Some(t);
            let s = rec.sample(t);
            counters = s.counters;
            if let Some(e) = s.new_estimate {
                observer.estimate(&e, &t, &s.observation.believed());
            }
            let obs = s.observation;
            observer.observe(&obs, dt);
            rec.scene(&obs, &mut observer);
            if samples.is_multiple_of(trace_every) {
                observer.trace(&obs);
            }
            for v in &observer.row(&obs) {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
            samples += 1;
            if Instant::now() >= next_progress {
                next_progress += Duration::from_secs(1);
                let tracked = obs.estimate.is_some_and(|e| e.state == PartnerState::Tracked);
                let line = format!(
                    "{:<8} partner {:4.2} m {:<9} collisions {}  {}; {}",
                    obs.followme.map_or("-", |f| f.mode.name()),
                    (t.tcp[0] - t.partner[0]).hypot(t.tcp[1] - t.partner[1]),
                    if tracked { "tracked" } else { "not seen" },
                    t.collisions,
                    health(stats_of(&mut loops, graph::ARM.name)),
                    health(stats_of(&mut loops, graph::BASE.name)),
                );
                progress.update(t.sim_time_ns as f64 * 1e-9, &line);
            }
        }
        if Instant::now() >= next_flush {
            next_flush += Duration::from_secs(1);
            stream(&mut streamed, bytes, &mut flushed);
        }
        if done {
            break;
        }
        if signals::stop_requested() {
            injector.thaw_all();
        }
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
    }
    progress.finish();
    let reports = supervisor
        .join()
        .map_err(|_| anyhow::anyhow!("the supervisor thread panicked"))??;
    // What is left on the topics after the last sample: the hits, the counters.
    if let Some(t) = rec.truth_after(0) {
        counters = rec.sample(t).counters;
    }
    let loop_reports: Vec<LoopReport> = loops
        .iter_mut()
        .filter_map(|(_, r)| r.read(0).sample().map(|s| LoopReport::of(&s.msg)))
        .collect();
    let failed: Vec<String> = reports
        .iter()
        .filter(|r| !r.success())
        .map(|r| r.name.clone())
        .collect();
    let truth = last_truth.unwrap_or_default();
    let mut report = observer.finish(&truth, &counters, rec.hits().to_vec());
    report.loops = loop_reports;
    report.processes = reports.iter().map(process_report).collect();
    report.faults = injector.injected;
    report.fci = fci_stats
        .as_mut()
        .and_then(|r| r.read(0).sample().map(|s| moca_report::record::FciReport::of(&s.msg)));
    report.ros2 = ros2_stats
        .as_mut()
        .and_then(|r| r.read(0).sample().map(|s| moca_report::record::Ros2Report::of(&s.msg)));
    let ended = match (failed.is_empty(), truth.finished != 0) {
        (false, _) => Ended::Failed(failed),
        (true, true) => Ended::Completed,
        (true, false) => Ended::Stopped,
    };
    Ok((report, ended))
}

/// The arguments that give a node's process the same run as `moca sim`'s.
pub fn node_args(
    scenario: Option<&Path>,
    map: Option<&Path>,
    config: Option<&Path>,
    devices: Option<&str>,
    arm_replay: Option<&Path>,
    seed: u64,
    duration_s: f64,
) -> Vec<String> {
    let mut args = vec![
        "--seed".into(),
        seed.to_string(),
        "--duration".into(),
        duration_s.to_string(),
    ];
    for (flag, value) in [
        ("--scenario", scenario.map(|p| p.display().to_string())),
        ("--map", map.map(|p| p.display().to_string())),
        ("--config", config.map(|p| p.display().to_string())),
        ("--devices", devices.map(str::to_owned)),
        ("--arm-replay", arm_replay.map(|p| p.display().to_string())),
    ] {
        if let Some(v) = value {
            args.extend([flag.into(), v]);
        }
    }
    args
}
