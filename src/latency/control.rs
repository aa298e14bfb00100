//! `moca latency control`: the arm cycle (whole-body model bundle, the whole-body law, the
//! safety stage, its messages) and the base cycle (admittance, limits, its messages) run in
//! the runtime's periodic loop at 1 kHz for N cycles, talking through our topics as the arm
//! and base processes do, on the simulated Panda. Compute time is the cycle alone: the plant
//! advances, and its next state is read, after the cycle has finished (on the robot the state
//! arrives from the FCI before the cycle starts).

use super::plot::Buckets;
use super::{hold_idle_states, start_load, write_json, write_plot, Common, MachineInfo};
use anyhow::{bail, Context as _, Result};
use clap::Args;
use moca::arm::{ArmCommandSource, ArmCycle};
use moca::base::BaseCycle;
use moca::config::{MocaConfig, DEFAULT_MOCA_CONFIG};
use moca_hal::devices::Arm as _;
use moca_hal::sim::arm::{SimArm, SimArmConfig};
use moca_model::config::PANDA_URDF;
use moca_model::Model;
use moca_runtime::clock::{Clock as _, MonotonicClock};
use moca_runtime::msg::{BaseState, BaseVirtualTorque, Distribution, LoopStatsMsg};
use moca_runtime::periodic::{OverrunPolicy, PeriodicLoop};
use moca_runtime::rt::{self, RtSettings};
use moca_runtime::stats::{self, LoopStats};
use moca_runtime::topic::Context;
use moca_tasks::control::arm::ControlMode;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

const PERIOD_NS: u64 = 1_000_000;
const TS: f64 = 1e-3;
/// The base's virtual torque is stale after this long (ns).
const TORQUE_STALE_NS: u64 = 10_000_000;

/// `moca latency control`.
#[derive(Debug, Clone, Args)]
pub struct ControlArgs {
    /// Cycles of each loop.
    #[arg(short = 'l', long, default_value_t = 10_000)]
    pub loops: u64,
    /// SCHED_FIFO priority of the arm loop; the base loop runs one below (0: SCHED_OTHER).
    #[arg(short = 'p', long, default_value_t = 80)]
    pub priority: u8,
    /// CPU of the arm loop.
    #[arg(long)]
    pub arm_cpu: Option<usize>,
    /// CPU of the base loop.
    #[arg(long)]
    pub base_cpu: Option<usize>,
    /// Lock memory (mlockall current and future).
    #[arg(short = 'm', long)]
    pub mlockall: bool,
    #[command(flatten)]
    pub common: Common,
}

/// One loop's figures.
#[derive(Debug, Clone, Serialize)]
pub struct LoopResult {
    /// The loop's statistics, as its process publishes them.
    #[serde(skip)]
    pub stats: LoopStatsMsg,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles that ended after the next deadline.
    pub overruns: u64,
    /// Wake-up latency (ns).
    pub wakeup_ns: Distribution,
    /// Compute time of the cycle (ns).
    pub compute_ns: Distribution,
    /// Cycles whose output was the safe one (law failed, safety fault, stale input).
    pub safe_outputs: u64,
    /// What the real-time set-up did.
    pub rt: String,
    #[serde(skip)]
    recorders: LoopStats,
}

/// The whole run, as JSON.
#[derive(Debug, Clone, Serialize)]
pub struct ControlReport {
    /// Machine.
    pub machine: MachineInfo,
    /// The arm loop.
    pub arm: LoopResult,
    /// The base loop.
    pub base: LoopResult,
}

impl LoopResult {
    fn new(stats: &LoopStats, safe_outputs: u64, rt: String) -> Self {
        let msg = stats.to_msg();
        Self {
            stats: msg,
            cycles: msg.cycles,
            overruns: msg.overruns,
            wakeup_ns: msg.wakeup,
            compute_ns: msg.compute,
            safe_outputs,
            rt,
            recorders: stats.clone(),
        }
    }
}

fn rt_text(r: &rt::RtReport) -> String {
    [&r.priority, &r.affinity, &r.memory_lock, &r.stack]
        .iter()
        .map(|o| o.to_string())
        .collect::<Vec<_>>()
        .join("; ")
}

fn settings(priority: u8, cpu: Option<usize>, mlockall: bool) -> RtSettings {
    RtSettings {
        priority: (priority > 0).then_some(priority),
        cpu,
        lock_memory: mlockall,
        prefault_stack_bytes: 256 * 1024,
    }
}

/// The arm loop: the plant's state, the cycle, the messages; the plant steps after it.
fn arm_loop(a: &ControlArgs, instance: &str, cfg: &MocaConfig, stop: &AtomicBool) -> Result<LoopResult> {
    let report = rt::apply(&settings(a.priority, a.arm_cpu, a.mlockall));
    let ctx = Context::new(instance, "arm")?;
    let mut odometry = ctx.latest_reader::<BaseState>("base", "state", 10 * PERIOD_NS)?;
    let mut base_torque = ctx.latest_writer::<BaseVirtualTorque>("arm", "base_torque")?;
    let mut wrench = ctx.latest_writer::<moca_runtime::msg::EeWrench>("arm", "ee_wrench")?;
    let model = Model::from_urdf_str(PANDA_URDF)?;
    let mut plant = SimArm::new(model, &cfg.arm.frame, 0.0, SimArmConfig::default(), 1)?;
    let mut cycle = ArmCycle::new(cfg, TS)?;
    let mut source = ArmCommandSource::with_config_gains(cfg, ControlMode::WholeBody);
    // One cycle to learn where the hand is: the target circles 5 cm around it at 0.2 Hz.
    let state = plant.read_state()?;
    let first = cycle.step(&state, &BaseState::default(), &source);
    let centre = first.controller.ee_position;
    source.target.orientation = first.controller.ee_orientation;
    let mut safe = 0u64;
    let mut lp = PeriodicLoop::new("arm", MonotonicClock, PERIOD_NS, OverrunPolicy::SkipMissed)?;
    lp.stats_mut()
        .set_placement(report.effective_priority, report.effective_cpu);
    let omega = 2.0 * std::f64::consts::PI * 0.2;
    let mut state = plant.read_state()?;
    for k in 0..a.loops {
        let tick = lp.wait_next();
        let base = odometry.read_at(lp.clock());
        let base = base.fresh().map_or(BaseState::default(), |s| s.msg);
        let t = k as f64 * TS;
        let (s, c) = (omega * t).sin_cos();
        source.target.position = [centre[0] + 0.05 * c, centre[1] + 0.05 * s, centre[2]];
        source.target.twist = [-0.05 * omega * s, 0.05 * omega * c, 0.0, 0.0, 0.0, 0.0];
        let mut out = cycle.step(&state, &base, &source);
        base_torque.publish(tick.wake_ns, &mut out.base_torque);
        wrench.publish(tick.wake_ns, &mut out.wrench);
        safe += u64::from(out.command.fault != 0);
        lp.finish(&tick);
        // The plant, outside the measured cycle: the robot's side of the FCI.
        plant.write_torque(&out.command.tau)?;
        plant.step(TS);
        state = plant.read_state()?;
    }
    stop.store(true, Ordering::Relaxed);
    Ok(LoopResult::new(lp.stats(), safe, rt_text(&report)))
}

/// The base loop: the arm's virtual torque, the cycle, the command; a kinematic base follows
/// the command after the cycle and publishes its odometry.
fn base_loop(a: &ControlArgs, instance: &str, cfg: &MocaConfig, stop: &AtomicBool) -> Result<LoopResult> {
    let report = rt::apply(&settings(a.priority.saturating_sub(1), a.base_cpu, a.mlockall));
    let ctx = Context::new(instance, "base")?;
    let mut torque = ctx.latest_reader::<BaseVirtualTorque>("arm", "base_torque", TORQUE_STALE_NS)?;
    let mut state_writer = ctx.latest_writer::<BaseState>("base", "state")?;
    let mut cycle = BaseCycle::new(cfg, TS)?;
    let mut state = BaseState::default();
    let mut safe = 0u64;
    let mut lp = PeriodicLoop::new("base", MonotonicClock, PERIOD_NS, OverrunPolicy::SkipMissed)?;
    lp.stats_mut()
        .set_placement(report.effective_priority, report.effective_cpu);
    for _ in 0..a.loops {
        let tick = lp.wait_next();
        let input = torque.read_at(lp.clock());
        let cmd = cycle.step(&input, state.pose[2]);
        safe += u64::from(cmd.status & moca_runtime::msg::base_status::STALE_INPUT != 0);
        lp.finish(&tick);
        let end = lp.clock().now_ns();
        let (s, c) = state.pose[2].sin_cos();
        let v = cmd.twist;
        state.pose[0] += TS * (c * v[0] - s * v[1]);
        state.pose[1] += TS * (s * v[0] + c * v[1]);
        state.pose[2] += TS * v[2];
        state.twist = v;
        state_writer.publish(end, &mut state);
        if stop.load(Ordering::Relaxed) {
            break;
        }
    }
    Ok(LoopResult::new(lp.stats(), safe, rt_text(&report)))
}

/// Runs `moca latency control`.
pub fn run(a: ControlArgs) -> Result<()> {
    if a.loops == 0 {
        bail!("-l 0: give a number of cycles");
    }
    if a.priority > 99 {
        bail!("-p {}: a SCHED_FIFO priority is 1..99 (0 for SCHED_OTHER)", a.priority);
    }
    let n = rt::online_cpus();
    for (flag, cpu) in [("--arm-cpu", a.arm_cpu), ("--base-cpu", a.base_cpu)] {
        if let Some(c) = cpu.filter(|c| *c >= n) {
            bail!("{flag} {c}: this machine has CPUs 0..{}", n - 1);
        }
    }
    let cfg = MocaConfig::parse(DEFAULT_MOCA_CONFIG).context("config/moca.toml")?;
    let (load, machine) = start_load(a.common.load)?;
    let _held_idle = hold_idle_states(); // held until the run ends
    eprintln!(
        "moca latency control: arm and base cycles at 1 kHz, {} cycles, P:{}/{}; {}",
        a.loops,
        a.priority,
        a.priority.saturating_sub(1),
        machine.line()
    );
    let instance = format!("moca-latency-control-{}", std::process::id());
    let stop = Arc::new(AtomicBool::new(false));
    let base = {
        let (a, instance, cfg, stop) = (a.clone(), instance.clone(), cfg.clone(), stop.clone());
        std::thread::Builder::new()
            .name("base".into())
            .spawn(move || base_loop(&a, &instance, &cfg, &stop))?
    };
    let arm = arm_loop(&a, &instance, &cfg, &stop);
    stop.store(true, Ordering::Relaxed);
    let base = base.join().map_err(|_| anyhow::anyhow!("the base loop panicked"))?;
    drop(load);
    let (arm, base) = (arm.context("arm loop")?, base.context("base loop")?);
    eprintln!("arm: {}\nbase: {}", arm.rt, base.rt);
    println!("{}", stats::format_table(&[arm.stats, base.stats]));
    println!(
        "safe outputs: arm {} of {} cycles, base {} of {} cycles",
        arm.safe_outputs, arm.stats.cycles, base.safe_outputs, base.stats.cycles
    );
    let report = ControlReport { machine, arm, base };
    if let Some(path) = &a.common.json {
        write_json(path, &report)?;
    }
    if let Some(path) = &a.common.plot {
        let (arm, base) = (&report.arm.recorders, &report.base.recorders);
        let buckets = [
            ("arm compute", Buckets::of(&arm.compute, 100)),
            ("base compute", Buckets::of(&base.compute, 100)),
            ("arm wake-up", Buckets::of(&arm.wakeup, 100)),
            ("base wake-up", Buckets::of(&base.wakeup, 100)),
        ];
        let series: Vec<_> = buckets.iter().map(|(name, b)| b.plot(name)).collect();
        let title = format!("arm and base cycles at 1 kHz, {}", report.machine.line());
        write_plot(path, &title, "time (us)", &series)?;
    }
    Ok(())
}
