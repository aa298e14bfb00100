//! The two demo processes: a hard-real-time 1 kHz loop and a soft-real-time reader that
//! exchange a state and a command over the runtime, so the runtime can be run and measured
//! before the robot's tasks exist (and so its tests have real processes to kill).

use anyhow::Result;
use clap::Args;
use moca_runtime::msg::{DemoCommand, DemoState};
use moca_runtime::port::{Bus, Input, LatestRead, LatestTopic, LatestWrite};
use moca_runtime::process::{spawn_loop, Freshness, InputMonitor, LoopHandle, LoopOutcome, LoopSpec};
use moca_runtime::rt::RtSettings;
use moca_runtime::stats::format_table;
use moca_runtime::topic::{LatestReader, LatestWriter};
use serde::Serialize;
use std::ops::ControlFlow;
use std::sync::Arc;
use std::time::Duration;

/// The demo's state, published by the hard loop (its readers' limit: `--state-staleness-ms`).
const STATE: LatestTopic<DemoState> = LatestTopic::stale_after_ms("demo", "state", 3);
/// The demo's command, answered by the soft loop (its readers' limit:
/// `--command-staleness-ms`).
const COMMAND: LatestTopic<DemoCommand> = LatestTopic::stale_after_ms("demo", "command", 300);

/// Arguments every process takes from the supervisor.
#[derive(Debug, Clone, Args)]
pub struct ProcessArgs {
    /// Instance name (first segment of every service name).
    #[arg(long, default_value = "default")]
    pub instance: String,
    /// This process's name (its iceoryx2 node and statistics topic).
    #[arg(long)]
    pub process_name: Option<String>,
}

/// Where and how a loop thread runs.
#[derive(Debug, Clone, Args)]
pub struct LoopArgs {
    /// Loop rate in Hz.
    #[arg(long)]
    pub rate: Option<f64>,
    /// SCHED_FIFO priority 1..=99 (omit for SCHED_OTHER).
    #[arg(long)]
    pub priority: Option<u8>,
    /// CPU to pin the loop to.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Stop after this many cycles.
    #[arg(long)]
    pub cycles: Option<u64>,
}

impl LoopArgs {
    fn rt(&self) -> RtSettings {
        RtSettings::for_loop(self.priority, self.cpu)
    }
}

/// `moca demo-rt`.
#[derive(Debug, Clone, Args)]
pub struct DemoRtArgs {
    #[command(flatten)]
    process: ProcessArgs,
    #[command(flatten)]
    lp: LoopArgs,
    /// A command older than this is stale: the loop holds its safe output.
    #[arg(long, default_value_t = 300.0)]
    command_staleness_ms: f64,
}

/// `moca demo-soft`.
#[derive(Debug, Clone, Args)]
pub struct DemoSoftArgs {
    #[command(flatten)]
    process: ProcessArgs,
    #[command(flatten)]
    lp: LoopArgs,
    /// A state older than this is stale.
    #[arg(long, default_value_t = 3.0)]
    state_staleness_ms: f64,
    /// Stop once a state with this sequence number (or later) was read.
    #[arg(long)]
    until_seq: Option<u64>,
}

fn staleness_ns(what: &str, ms: f64) -> Result<u64> {
    if !ms.is_finite() || ms <= 0.0 {
        anyhow::bail!("--{what} = {ms}: must be a positive number of milliseconds");
    }
    Ok((ms * 1e6) as u64)
}

/// Reports the freshness transitions the loop records, until the loop ends.
fn report_until_done<B>(handle: &LoopHandle<B>, what: &str, monitor: &InputMonitor) {
    let mut seen = 0;
    let report = |seen: &mut u64| {
        if let Some(t) = monitor.poll(seen) {
            let age_ms = t.noticed_ns.saturating_sub(t.last_stamp_ns) as f64 / 1e6;
            match t.to {
                Freshness::Fresh => tracing::info!(
                    input = what,
                    noticed_ns = t.noticed_ns,
                    last_seq = t.last_seq,
                    "input fresh"
                ),
                Freshness::Stale => tracing::warn!(
                    input = what,
                    noticed_ns = t.noticed_ns,
                    last_stamp_ns = t.last_stamp_ns,
                    last_seq = t.last_seq,
                    "input stale (age {age_ms:.1} ms): holding the safe output"
                ),
                Freshness::NeverWritten => {}
            }
        }
    };
    while !handle.is_finished() {
        report(&mut seen);
        std::thread::sleep(Duration::from_millis(2));
    }
    report(&mut seen);
}

/// Prints the loop's exit table, and its statistics as one JSON line for tools.
fn finish<B>(outcome: &LoopOutcome<B>) {
    let s = &outcome.stats;
    print!("{}", format_table(&[*s]));
    println!(
        "{}",
        serde_json::json!({ "loop_stats": {
            "name": s.name_str(), "period_ns": s.period_ns, "cycles": s.cycles,
            "overruns": s.overruns, "missed_periods": s.missed_periods,
            "wakeup": s.wakeup, "compute": s.compute, "period": s.period,
            "priority": s.priority,
        }})
    );
}

struct RtState {
    state: LatestWriter<DemoState>,
    command: LatestReader<DemoCommand>,
    msg: DemoState,
    monitor: Arc<InputMonitor>,
}

/// Runs `moca demo-rt`.
pub fn run_rt(args: DemoRtArgs) -> Result<()> {
    let process = args.process.process_name.clone().unwrap_or_else(|| "demo-rt".into());
    let limit = staleness_ns("command-staleness-ms", args.command_staleness_ms)?;
    let monitor = Arc::new(InputMonitor::default());
    let spec = LoopSpec {
        instance: args.process.instance.clone(),
        process: process.clone(),
        rate_hz: args.lp.rate.unwrap_or(1000.0),
        rt: args.lp.rt(),
        overrun: Default::default(),
        max_cycles: args.lp.cycles,
        phase_ns: None,
    };
    let m = monitor.clone();
    let handle = spawn_loop(
        spec,
        move |ctx| {
            Ok(RtState {
                state: ctx.writer(&STATE).map_err(|e| format!("{e:#}"))?,
                command: ctx
                    .reader(&COMMAND.with_stale_ns(limit))
                    .map_err(|e| format!("{e:#}"))?,
                msg: DemoState::default(),
                monitor: m,
            })
        },
        |s: &mut RtState, tick| {
            let input = s.command.read(tick.wake_ns);
            s.monitor.observe(&input, tick.wake_ns);
            // Safe output on a stale or missing command: answer no command (sequence 0).
            s.msg.last_command_seq = input.fresh().map_or(0, |c| c.msg.header.seq);
            s.msg.header.seq = s.state.seq() + 1;
            s.msg.fill();
            let mut out = s.msg;
            s.state.publish(tick.wake_ns, &mut out);
            ControlFlow::<()>::Continue(())
        },
        |_| None,
    )?;
    report_until_done(&handle, "command", &monitor);
    let outcome = handle.join()?;
    finish(&outcome);
    Ok(())
}

/// What the soft demo reader saw, printed as one JSON line at exit.
#[derive(Debug, Default, Clone, Copy, Serialize)]
pub struct ReaderSummary {
    /// Reads made.
    pub reads: u64,
    /// Reads that returned a sample not seen before.
    pub new_samples: u64,
    /// Samples whose checksum or payload did not match their sequence number.
    pub torn: u64,
    /// New samples whose sequence number was not greater than the previous one's.
    pub non_increasing: u64,
    /// Largest age of a sample read while the writer was running (ns).
    pub max_age_ns: u64,
    /// First sequence number read.
    pub first_seq: u64,
    /// Last sequence number read.
    pub last_seq: u64,
}

struct SoftState {
    state: LatestReader<DemoState>,
    command: LatestWriter<DemoCommand>,
    summary: ReaderSummary,
    until_seq: Option<u64>,
    monitor: Arc<InputMonitor>,
}

/// Runs `moca demo-soft`.
pub fn run_soft(args: DemoSoftArgs) -> Result<()> {
    let process = args.process.process_name.clone().unwrap_or_else(|| "demo-soft".into());
    let limit = staleness_ns("state-staleness-ms", args.state_staleness_ms)?;
    let monitor = Arc::new(InputMonitor::default());
    let spec = LoopSpec {
        instance: args.process.instance.clone(),
        process,
        rate_hz: args.lp.rate.unwrap_or(10.0),
        rt: args.lp.rt(),
        overrun: Default::default(),
        max_cycles: args.lp.cycles,
        phase_ns: None,
    };
    let m = monitor.clone();
    let until_seq = args.until_seq;
    let handle = spawn_loop(
        spec,
        move |ctx| {
            Ok(SoftState {
                state: ctx.reader(&STATE.with_stale_ns(limit)).map_err(|e| format!("{e:#}"))?,
                command: ctx.writer(&COMMAND).map_err(|e| format!("{e:#}"))?,
                summary: ReaderSummary::default(),
                until_seq,
                monitor: m,
            })
        },
        |s: &mut SoftState, tick| {
            let input = s.state.read(tick.wake_ns);
            s.monitor.observe(&input, tick.wake_ns);
            s.summary.reads += 1;
            let mut state_seq = 0;
            if let Some(sample) = input.sample() {
                let seq = sample.msg.header.seq;
                state_seq = seq;
                if !sample.msg.is_intact() {
                    s.summary.torn += 1;
                }
                if sample.is_new {
                    if s.summary.new_samples > 0 && seq <= s.summary.last_seq {
                        s.summary.non_increasing += 1;
                    }
                    if s.summary.new_samples == 0 {
                        s.summary.first_seq = seq;
                    }
                    s.summary.new_samples += 1;
                    s.summary.last_seq = seq;
                }
                // The age counts while the writer runs: from its first sample to the last one
                // asked for (or while fresh, when no end is given).
                let writer_running = match s.until_seq {
                    Some(_) => true,
                    None => matches!(input, Input::Fresh(_)),
                };
                if writer_running {
                    s.summary.max_age_ns = s.summary.max_age_ns.max(sample.age_ns);
                }
            }
            let mut cmd = DemoCommand {
                state_seq,
                setpoint: 1.0,
                ..Default::default()
            };
            s.command.publish(tick.wake_ns, &mut cmd);
            match s.until_seq {
                Some(n) if state_seq >= n => ControlFlow::Break(s.summary),
                _ => ControlFlow::Continue(()),
            }
        },
        // Stopped by a signal or the cycle count: the summary so far.
        |s| Some(s.summary),
    )?;
    report_until_done(&handle, "state", &monitor);
    let outcome = handle.join()?;
    finish(&outcome);
    if let Some(summary) = outcome.result {
        println!("{}", serde_json::json!({ "reader_summary": summary }));
    }
    Ok(())
}
