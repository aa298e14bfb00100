//! The multi-process `moca sim`: the six processes under the supervisor (the arm and base
//! loops at SCHED_FIFO where permitted), and this process as the recorder: it samples every
//! topic off the real-time path into the run's observer (rows, trace, report figures), shows
//! progress, and collects each loop's statistics at the end.

use anyhow::{Context as _, Result};
use moca::run_record::{FollowMeView, HitReport, LoopReport, Observation, RunCounters, RunObserver, RunReport};
use moca::run_record::{RECORDING_MAGIC, RECORD_COLUMNS};
use moca::sim::SimSummary;
use moca::topics::*;
use moca::wire;
use moca_hal::sim::world::Scenario;
use moca_runtime::msg::{
    ArmStatus, BaseCommand, BaseState, BaseVirtualTorque, DevicesMsg, FollowMeMsg, HumanPose, LoopStatsMsg,
    PlannerStatus, SimTruth,
};
use moca_runtime::process::LOOP_STATS_TOPIC;
use moca_runtime::supervisor::{self, ProcessSpec, RestartPolicy, SupervisorOptions};
use moca_runtime::topic::{self, Context, LatestReader};
use moca_tasks::followme::FollowMode;
use std::io::IsTerminal;
use std::path::Path;
use std::time::{Duration, Instant};

/// What a multi-process run is given.
pub struct Options<'a> {
    /// The world.
    pub scenario: &'a Scenario,
    /// Its file, passed on to the processes (none: the built-in one).
    pub scenario_path: Option<&'a Path>,
    /// The controllers' parameters.
    pub config: &'a moca::config::MocaConfig,
    /// Its file (none: the built-in defaults).
    pub config_path: Option<&'a Path>,
    /// Seed.
    pub seed: u64,
    /// Simulated seconds.
    pub duration_s: f64,
    /// The run directory.
    pub dir: &'a Path,
    /// Instance name (default: `sim<pid>`).
    pub instance: Option<String>,
    /// SCHED_FIFO for the sim, arm and base loops (where permitted).
    pub realtime: bool,
    /// The recorder's period (ms).
    pub record_every_ms: u64,
    /// The plots' period (ms).
    pub trace_every_ms: u64,
}

/// The processes, in start order (the consumers first, the sim last: it starts the world once
/// every other one answers), with their real-time placement: SCHED_FIFO priority and CPU.
/// With `realtime`, everything else (the soft loops, the recorder, the processes' other
/// threads) stays on CPU 0, so CPU 1 is the arm's and the base's, as `isolcpus` would make it.
const PROCESSES: [(&str, Option<(u8, usize)>); 6] = [
    ("vision", None),
    ("planner", None),
    ("followme", None),
    ("base", Some((79, RT_CPU))),
    ("arm", Some((80, RT_CPU))),
    ("sim", Some((70, 0))),
];
/// The arm's and the base's entries in [`PROCESSES`].
const BASE: usize = 3;
/// See [`BASE`].
const ARM: usize = 4;
/// The CPU of the arm and base loops.
const RT_CPU: usize = 1;

fn specs(o: &Options) -> Vec<ProcessSpec> {
    PROCESSES
        .iter()
        .map(|(name, rt)| {
            let mut args: Vec<String> = vec!["process".into(), (*name).into()];
            let mut push = |k: &str, v: String| {
                args.push(k.into());
                args.push(v);
            };
            push("--seed", o.seed.to_string());
            push("--duration", o.duration_s.to_string());
            if let Some(p) = o.scenario_path {
                push("--scenario", p.display().to_string());
            }
            if let Some(p) = o.config_path {
                push("--config", p.display().to_string());
            }
            if *name == "sim" {
                push("--out", o.dir.display().to_string());
            }
            if let (true, Some((priority, cpu))) = (o.realtime, rt) {
                push("--priority", priority.to_string());
                push("--cpu", cpu.to_string());
            }
            ProcessSpec {
                name: (*name).into(),
                args,
                restart: RestartPolicy::Never,
                max_restarts: 0,
                restart_delay_ms: 0,
                stops_all: *name == "sim",
            }
        })
        .collect()
}

/// The recorder's view of the topics.
struct Recorder {
    truth: LatestReader<SimTruth>,
    odometry: LatestReader<BaseState>,
    followme: LatestReader<FollowMeMsg>,
    human: LatestReader<HumanPose>,
    arm: LatestReader<ArmStatus>,
    base_torque: LatestReader<BaseVirtualTorque>,
    base: LatestReader<BaseCommand>,
    planner: LatestReader<PlannerStatus>,
    devices: LatestReader<DevicesMsg>,
    loops: Vec<LatestReader<LoopStatsMsg>>,
}

impl Recorder {
    fn new(ctx: &Context) -> Result<Self, topic::TopicError> {
        fn r<T: moca_runtime::msg::Message>(ctx: &Context, t: TopicId) -> Result<LatestReader<T>, topic::TopicError> {
            ctx.latest_reader(t.0, t.1, NEVER_STALE)
        }
        Ok(Self {
            truth: r(ctx, TRUTH)?,
            odometry: r(ctx, ODOMETRY)?,
            followme: r(ctx, FOLLOWME)?,
            human: r(ctx, HUMAN)?,
            arm: r(ctx, ARM_STATUS)?,
            base_torque: r(ctx, BASE_TORQUE)?,
            base: r(ctx, BASE_COMMAND)?,
            planner: r(ctx, PLANNER)?,
            devices: r(ctx, DEVICES)?,
            loops: PROCESSES
                .iter()
                .map(|(name, _)| ctx.latest_reader(name, LOOP_STATS_TOPIC, NEVER_STALE))
                .collect::<Result<_, _>>()?,
        })
    }

    /// What every topic shows now, with the truth `truth`; and whether the vision's estimate
    /// is one not seen before.
    fn observe(&mut self, truth: SimTruth) -> (Observation, RunCounters, bool) {
        let now = truth.header.stamp_ns;
        let human = self.human.latest(now);
        let fm = self.followme.latest(now).map(|s| s.msg);
        let fm_mode = fm.and_then(|m| wire::mode_from_code(m.mode));
        let arm = self.arm.latest(now).map(|s| s.msg).unwrap_or_default();
        let planner = self.planner.latest(now).map(|s| s.msg).unwrap_or_default();
        let base = self.base.latest(now).map(|s| s.msg).unwrap_or_default();
        let o = Observation {
            truth,
            odometry: self.odometry.latest(now).map_or([0.0; 3], |s| s.msg.pose),
            mode: fm_mode.unwrap_or(FollowMode::Haptic),
            followme: fm.zip(fm_mode).map(|(m, mode)| FollowMeView {
                mode,
                goal: (m.has_goal != 0).then_some(m.goal),
                goals: m.goals,
                refaces: m.refaces,
            }),
            estimate: human.and_then(|s| wire::estimate_of(&s.msg)),
            tau: arm.tau,
            base_torque: self.base_torque.latest(now).map_or([0.0; 3], |s| s.msg.tau),
            ee_wrench: arm.ee_wrench,
            target_world: (arm.header.seq > 0 && arm.target_frame == 0).then_some(arm.target_position),
            base_reference: (planner.reference_valid != 0).then_some(planner.base_pose),
            gripper: self
                .devices
                .latest(now)
                .and_then(|s| wire::grip_from_code(s.msg.gripper))
                .unwrap_or_default(),
        };
        let counters = RunCounters {
            law_failures: u64::from(arm.law_failures),
            safety_faults: u64::from(arm.safety_faults),
            plan_failures: u64::from(planner.plan_failures),
            monitor_stops: u64::from(base.slowed_cycles),
        };
        (o, counters, human.is_some_and(|s| s.is_new))
    }
}

fn mode_label(o: &Observation) -> &'static str {
    o.followme.map_or("-", |f| moca::run_record::mode_name(f.mode))
}

/// Runs the processes and records them into `bytes` (the recording's format); returns the
/// report, and whether the scenario ran to its end (not stopped by Ctrl-C or a failure).
pub fn run(o: &Options, bytes: &mut Vec<u8>) -> Result<(RunReport, bool)> {
    let instance = o
        .instance
        .clone()
        .unwrap_or_else(|| format!("sim{}", std::process::id()));
    let (cleaned, _) = topic::cleanup_dead_nodes();
    if cleaned > 0 {
        tracing::info!("removed the iceoryx2 resources of {cleaned} dead node(s) from earlier runs");
    }
    let _ = std::fs::remove_file(o.dir.join("sim.json"));
    let ctx = Context::new(&instance, "recorder")?;
    let mut rec = Recorder::new(&ctx)?;
    let specs = specs(o);
    supervisor::validate(&specs)?;
    let sup = SupervisorOptions {
        exe: std::env::current_exe().context("cannot find the moca executable to re-execute")?,
        instance: instance.clone(),
        grace: Duration::from_secs(3),
    };
    if o.realtime {
        // The children inherit this thread's CPU set; their hard loops move to RT_CPU.
        let others = core_affinity::get_core_ids()
            .unwrap_or_default()
            .into_iter()
            .find(|c| c.id != RT_CPU);
        match others {
            Some(c) if core_affinity::set_for_current(c) => {}
            _ => tracing::warn!("could not keep the soft processes off CPU {RT_CPU}"),
        }
    }
    let supervisor = std::thread::spawn(move || supervisor::run(&specs, &sup));

    bytes.extend_from_slice(RECORDING_MAGIC);
    bytes.extend_from_slice(&(RECORD_COLUMNS.len() as u32).to_le_bytes());
    let mut observer = RunObserver::new(o.scenario, o.seed, &o.config.followme);
    let mut counters = RunCounters::default();
    let period = Duration::from_millis(o.record_every_ms);
    let trace_every = (o.trace_every_ms / o.record_every_ms).max(1);
    let mut last_time = 0;
    let mut samples = 0u64;
    let mut last_truth = SimTruth::default();
    let interactive = std::io::stderr().is_terminal();
    let mut next_progress = Instant::now();
    let mut next = Instant::now();
    loop {
        let done = supervisor.is_finished();
        if let Some(t) = rec.truth.latest(0).map(|s| s.msg) {
            if t.sim_time_ns > last_time {
                let dt = (t.sim_time_ns - last_time) as f64 * 1e-9;
                last_time = t.sim_time_ns;
                last_truth = t;
                let (obs, c, new_estimate) = rec.observe(t);
                counters = c;
                // The estimate there at the first sample was published before the world started:
                // the vision saying it is up.
                if let (true, true, Some(e)) = (new_estimate, samples > 0, obs.estimate) {
                    observer.estimate(&e, &t);
                }
                observer.observe(&obs, dt);
                if samples.is_multiple_of(trace_every) {
                    observer.trace(&obs);
                }
                for v in &observer.row(&obs) {
                    bytes.extend_from_slice(&v.to_le_bytes());
                }
                samples += 1;
                if Instant::now() >= next_progress {
                    next_progress += Duration::from_secs(if interactive { 1 } else { 10 });
                    let mut health = |k: usize| {
                        rec.loops[k].latest(0).map_or("-".to_string(), |s| {
                            let m = s.msg;
                            format!(
                                "{} wake-up p99 {:.0} max {:.0} us, {} overruns",
                                m.name_str(),
                                m.wakeup.p99 as f64 / 1e3,
                                m.wakeup.max as f64 / 1e3,
                                m.overruns
                            )
                        })
                    };
                    let tracked = obs
                        .estimate
                        .is_some_and(|e| e.state == moca_tasks::vision::tracker::PartnerState::Tracked);
                    let line = format!(
                        "t {:6.1}/{:.0} s  {:<8} partner {:4.2} m {:<9} collisions {}  {}; {}",
                        t.sim_time_ns as f64 * 1e-9,
                        o.duration_s,
                        mode_label(&obs),
                        (t.tcp[0] - t.partner[0]).hypot(t.tcp[1] - t.partner[1]),
                        if tracked { "tracked" } else { "not seen" },
                        t.collisions,
                        health(ARM),
                        health(BASE),
                    );
                    if interactive {
                        eprint!("\r{line}");
                    } else {
                        eprintln!("{line}");
                    }
                }
            }
        }
        if done {
            break;
        }
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
    }
    if interactive {
        eprintln!();
    }
    let reports = supervisor
        .join()
        .map_err(|_| anyhow::anyhow!("the supervisor thread panicked"))??;
    let loops: Vec<LoopReport> = rec
        .loops
        .iter_mut()
        .filter_map(|r| r.latest(0).map(|s| LoopReport::of(&s.msg)))
        .collect();
    let summary_path = o.dir.join("sim.json");
    let summary: Option<SimSummary> = std::fs::read_to_string(&summary_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let hits: Vec<HitReport> = summary.as_ref().map_or_else(Vec::new, |s| s.hits.clone());
    let mut report = observer.finish(&last_truth, &counters, hits);
    report.loops = loops;
    let failed: Vec<String> = reports
        .iter()
        .filter(|r| !r.success())
        .map(|r| format!("{} ({:?}, signal {:?})", r.name, r.code, r.signal))
        .collect();
    if !failed.is_empty() {
        tracing::warn!("process(es) failed: {}", failed.join(", "));
    }
    let completed = summary.is_some_and(|s| s.completed);
    Ok((report, completed))
}
