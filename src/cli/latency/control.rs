//! `moca latency control`: the arm node's step (the trajectory's sample, the whole-body model
//! bundle, the whole-body law, the safety stage) and the base node's step (admittance, limits,
//! the collision monitor) run in the runtime's periodic loop at 1 kHz for N cycles, talking
//! through our topics as their processes do, on the Panda's plant. The base node has no
//! obstacle window: every point is off it, which its monitor takes for an obstacle, so each
//! cycle runs the monitor's whole projection (its slowest path) and the base is held still. The arm tracks a 5 cm
//! circle around its hand, re-sent every 5 s as a replanning planner would. Compute time is
//! the step and its topics: the plant advances, and its next state is read, after the cycle
//! has finished (on the robot the state arrives from the FCI before the cycle starts).

use super::plot::Buckets;
use super::{hold_idle_states, start_load, write_json, write_plot, Common, MachineInfo};
use anyhow::{bail, Context as _, Result};
use clap::Args;
use moca::config::MocaConfig;
use moca::graph;
use moca::nodes::arm::{ArmIn, ArmNode, ArmOut};
use moca::nodes::base::{BaseIn, BaseNode, BaseOut};
use moca::nodes::{wire, Node};
use moca_hal::sim::arm::{ArmPlant, ArmPlantConfig};
use moca_model::config::PANDA_URDF;
use moca_model::Model;
use moca_msgs::{base_status, BaseVirtualTorque, FollowMeMsg, Odometry};
use moca_runtime::clock::{Clock as _, MonotonicClock};
use moca_runtime::msg::{Distribution, LoopStatsMsg};
use moca_runtime::periodic::{OverrunPolicy, PeriodicLoop};
use moca_runtime::port::{Bus, LatestRead, LatestTopic, LatestWrite};
use moca_runtime::rt::{self, RtSettings};
use moca_runtime::stats::{self, LoopStats};
use moca_runtime::topic::Context;
use moca_tasks::followme::FollowMode;
use moca_tasks::planning::spline::{spline, Boundary};
use moca_tasks::planning::trajectory::Trajectory;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// The base's odometry, from the base loop to the arm loop.
const ODOMETRY: LatestTopic<Odometry> = LatestTopic::stale_after_ms("latency", "odometry", 10);
/// The arm's torque on the base, from the arm loop to the base loop.
const BASE_TORQUE: LatestTopic<BaseVirtualTorque> = LatestTopic::stale_after_ms("latency", "base_torque", 10);
/// The circle the hand tracks: its radius (m) and its period (s).
const CIRCLE: (f64, f64) = (0.05, 5.0);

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
    /// Cycles whose output was the safe one (law failed, safety fault; the base: stale input).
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

fn settings(priority: u8, cpu: Option<usize>, mlockall: bool) -> RtSettings {
    RtSettings {
        priority: (priority > 0).then_some(priority),
        cpu,
        lock_memory: mlockall,
        prefault_stack_bytes: 256 * 1024,
    }
}

/// A circle of the hand around `centre` (x, y, z, roll, pitch, yaw in the world), starting at
/// `start` (s), as quintic segments through 16 points.
fn circle(centre: &[f64; 6], start: f64) -> Trajectory {
    let (r, period) = CIRCLE;
    let n = 16;
    let times: Vec<f64> = (0..=n).map(|k| k as f64 * period / n as f64).collect();
    let points: Vec<[f64; 6]> = (0..=n)
        .map(|k| {
            let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            let mut p = *centre;
            p[0] += r * (a.cos() - 1.0);
            p[1] += r * a.sin();
            p
        })
        .collect();
    let mut t = Trajectory::default();
    spline(&times, &points, &Boundary::default(), &mut t).expect("a finite circle");
    t.start_time = start;
    t
}

/// The arm loop: the plant's state, the node's step and its messages; the plant steps after.
fn arm_loop(a: &ControlArgs, instance: &str, cfg: &MocaConfig, stop: &AtomicBool) -> Result<LoopResult> {
    let report = rt::apply(&settings(a.priority, a.arm_cpu, a.mlockall));
    let ctx = Context::new(instance, "arm")?;
    let mut odometry = ctx.reader(&ODOMETRY)?;
    let mut base_torque = ctx.writer(&BASE_TORQUE)?;
    let model = Model::from_urdf_str(PANDA_URDF)?;
    let mut plant = ArmPlant::new(model, &cfg.arm.frame, 0.0, ArmPlantConfig::default(), 1)?;
    let mut node = ArmNode::new(cfg)?;
    let (mut input, mut out) = (Box::<ArmIn>::default(), Box::<ArmOut>::default());
    // Visual guidance: the whole-body law on the planner's trajectory.
    input.followme = Some(FollowMeMsg {
        mode: FollowMode::Visual.code(),
        eta: [cfg.followme.eta_base_locomotion, cfg.followme.eta_arm],
        nullspace_scale: 1.0,
        ..FollowMeMsg::default()
    });
    input.odometry = Some(Odometry::default());
    let mut lp = PeriodicLoop::new("arm", MonotonicClock, graph::ARM.period_ns(), OverrunPolicy::SkipMissed)?;
    lp.stats_mut()
        .set_placement(report.effective_priority, report.effective_cpu);
    // The first step tells the node where the hand is (it holds it there); the circle starts
    // from that pose.
    input.state = plant.state();
    node.step(lp.clock().now_ns(), &input, &mut out);
    node.step(lp.clock().now_ns(), &input, &mut out);
    let centre = out.status.context("the arm node held no pose")?.ee_pose;
    let mut next_circle = 0.0;
    let mut safe = 0u64;
    input.state = plant.state();
    for _ in 0..a.loops {
        let tick = lp.wait_next();
        let now = moca::nodes::seconds(tick.deadline_ns);
        let o = odometry.read(tick.wake_ns);
        input.odometry = o.sample().map(|s| s.msg).or(input.odometry);
        input.odometry_stale = o.fresh().is_none();
        input.new_trajectory = now >= next_circle;
        if input.new_trajectory {
            wire::trajectory_to_msg(Some(&circle(&centre, now)), &mut input.trajectory);
            next_circle = now + CIRCLE.1;
        }
        node.step(tick.deadline_ns, &input, &mut out);
        if let Some(mut t) = out.base_torque {
            base_torque.publish(tick.wake_ns, &mut t);
        }
        let (law_failures, safety_faults) = out.status.map_or((0, 0), |s| (s.law_failures, s.safety_faults));
        safe = u64::from(law_failures + safety_faults);
        lp.finish(&tick);
        // The plant, outside the measured cycle: the robot's side of the FCI.
        if let Some(tau) = &out.torque {
            plant.command(tau)?;
        }
        plant.step(1.0 / graph::ARM.rate_hz);
        input.state = plant.state();
        input.state.header.stamp_ns = lp.clock().now_ns();
    }
    stop.store(true, Ordering::Relaxed);
    Ok(LoopResult::new(lp.stats(), safe, report.to_string()))
}

/// The base loop: the arm's virtual torque, the node's step and its command; a kinematic base
/// follows the command after the cycle and publishes its odometry.
fn base_loop(a: &ControlArgs, instance: &str, cfg: &MocaConfig, stop: &AtomicBool) -> Result<LoopResult> {
    let report = rt::apply(&settings(a.priority.saturating_sub(1), a.base_cpu, a.mlockall));
    let ctx = Context::new(instance, "base")?;
    let mut torque = ctx.reader(&BASE_TORQUE)?;
    let mut odometry_out = ctx.writer(&ODOMETRY)?;
    let mut node = BaseNode::new(cfg)?;
    let ts = 1.0 / graph::BASE.rate_hz;
    let (mut input, mut out) = (Box::<BaseIn>::default(), Box::<BaseOut>::default());
    let mut state = Odometry::default();
    let mut safe = 0u64;
    let mut lp = PeriodicLoop::new(
        "base",
        MonotonicClock,
        graph::BASE.period_ns(),
        OverrunPolicy::SkipMissed,
    )?;
    lp.stats_mut()
        .set_placement(report.effective_priority, report.effective_cpu);
    for _ in 0..a.loops {
        let tick = lp.wait_next();
        input.torque = torque.read(tick.wake_ns).fresh().map(|s| s.msg);
        input.pose = Some(state.pose);
        node.step(tick.deadline_ns, &input, &mut out);
        let cmd = out.command;
        safe += u64::from(cmd.status & base_status::STALE_INPUT != 0);
        lp.finish(&tick);
        let end = lp.clock().now_ns();
        let (s, c) = state.pose[2].sin_cos();
        let v = cmd.twist;
        state.pose[0] += ts * (c * v[0] - s * v[1]);
        state.pose[1] += ts * (s * v[0] + c * v[1]);
        state.pose[2] += ts * v[2];
        state.twist = v;
        odometry_out.publish(end, &mut state);
        if stop.load(Ordering::Relaxed) {
            break;
        }
    }
    Ok(LoopResult::new(lp.stats(), safe, report.to_string()))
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
    let cfg = MocaConfig::builtin()?;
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
