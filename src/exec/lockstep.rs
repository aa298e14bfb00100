//! The lockstep executor: every node of the graph in this process, on the in-memory bus and a
//! virtual clock, in a fixed order per 1 ms tick (each node when its rate and phase make it
//! due, in the order of its phase within the tick), the recorder after each tick. Randomness
//! comes from the seed only, so a run is a pure function of (scenario, config, seed): the same
//! seed gives the same recording, byte for byte. Faults can be injected: a node killed or
//! frozen at a simulated time stops being stepped, and the others see its outputs go stale,
//! as they would in the processes.

use super::fault::Fault;
use super::recorder::Recorder;
use super::{open_node, Run};
use crate::graph::{self, NodeSpec};
use crate::nodes::devices::ExecutorClock;
use crate::nodes::world::START_TIMEOUT_NS;
use crate::nodes::{Cycle, Read};
use anyhow::{bail, Context as _, Result};
use moca_report::record::{RunCounters, RunObserver, RunReport, TaskTiming, RECORDING_MAGIC, RECORD_COLUMNS};
use moca_runtime::clock::VirtualClock;
use moca_runtime::memory::MemoryBus;
use moca_runtime::stats::Recorder as Timer;
use std::io::Write;

/// A lockstep run's parameters.
#[derive(Debug, Clone)]
pub struct LockstepOptions {
    /// The run.
    pub run: Run,
    /// Record every this many ticks (10: 100 Hz).
    pub record_every: u64,
    /// Sample the plots' signals every this many ticks (0: none).
    pub trace_every: u64,
    /// Faults to inject.
    pub faults: Vec<Fault>,
    /// Show the run's progress on stderr ([`super::progress`]).
    pub progress: bool,
}

/// One node in the lockstep: when it is due, and its compute time.
struct Scheduled {
    spec: &'static NodeSpec,
    node: Box<dyn Cycle>,
    timer: Timer,
}

impl Scheduled {
    /// Whether the node is due in tick `tick`, and at what time.
    fn due(&self, tick: u64) -> Option<u64> {
        let t = tick * graph::TICK_NS;
        let (period, phase) = (self.spec.period_ns(), self.spec.phase_ns);
        let tick_of_phase = phase - phase % graph::TICK_NS;
        (t % period == tick_of_phase).then_some(t + phase % graph::TICK_NS)
    }
}

/// Runs `opts`, writing the recording to `out` (nothing when `None`).
pub fn run(opts: &LockstepOptions, mut out: Option<&mut dyn Write>) -> Result<RunReport> {
    let run = &opts.run;
    if opts.record_every == 0 {
        bail!("record_every = 0: record at least every tick");
    }
    let bus = MemoryBus::new("lockstep")?;
    let clock = VirtualClock::new(0);
    let mut nodes: Vec<Scheduled> = graph::NODES
        .iter()
        .filter(|spec| super::runs(spec, run))
        .map(|spec| {
            Ok(Scheduled {
                spec,
                node: open_node(
                    spec,
                    run,
                    &bus.context(spec.name)?,
                    ExecutorClock::Virtual(clock.clone()),
                    0,
                )?,
                timer: Timer::new(),
            })
        })
        .collect::<Result<_>>()?;
    // Within a tick, in the order of the nodes' phases (the graph's order between equals).
    nodes.sort_by_key(|n| n.spec.phase_ns % graph::TICK_NS);
    let mut recorder = Recorder::open(&bus.context("recorder")?, &run.scenario)?;

    if let Some(w) = out.as_deref_mut() {
        w.write_all(RECORDING_MAGIC)?;
        w.write_all(&(RECORD_COLUMNS.len() as u32).to_le_bytes())?;
    }
    let mut observer = RunObserver::new(&run.scenario, run.seed, &run.config.followme);
    let mut counters = RunCounters::default();
    let mut last_truth = None;
    let mut last_time = 0;
    let mut samples = 0u64;
    let mut progress = opts
        .progress
        .then(|| super::progress::Progress::new("lockstep", run.duration_s));
    // The world starts once every node has answered, within its start timeout.
    let max_ticks = (run.duration_s * 1e9) as u64 / graph::TICK_NS + START_TIMEOUT_NS / graph::TICK_NS;
    for tick in 0..=max_ticks {
        for n in &mut nodes {
            let Some(now) = n.due(tick) else { continue };
            if opts
                .faults
                .iter()
                .any(|f| f.node == n.spec.name && f.down_at(last_time))
            {
                continue;
            }
            clock.advance_to_ns(now);
            let started = std::time::Instant::now();
            let read = n.node.cycle(now);
            n.timer.record(started.elapsed().as_nanos() as u64);
            if let Read::Failed(e) = read {
                return Err(e)
                    .with_context(|| format!("the {} node failed at {:.3} s", n.spec.name, now as f64 * 1e-9));
            }
        }
        // The recorder: every tick the world stepped.
        if let Some(truth) = recorder.truth_after(last_time) {
            let dt = (truth.sim_time_ns - last_time) as f64 * 1e-9;
            last_time = truth.sim_time_ns;
            let s = recorder.sample(truth);
            counters = s.counters;
            if let Some(e) = s.new_estimate {
                observer.estimate(&e, &truth, &s.observation.believed());
            }
            observer.observe(&s.observation, dt);
            recorder.scene(&s.observation, &mut observer);
            if opts.trace_every > 0 && samples.is_multiple_of(opts.trace_every) {
                observer.trace(&s.observation);
            }
            samples += 1;
            if let Some(p) = progress
                .as_mut()
                .filter(|_| truth.sim_time_ns.is_multiple_of(1_000_000_000))
            {
                let o = &s.observation;
                p.update(
                    truth.sim_time_ns as f64 * 1e-9,
                    &format!(
                        "{:<8} partner {:4.2} m from the hand",
                        o.followme.map_or("-", |f| f.mode.name()),
                        (truth.tcp[0] - truth.partner[0]).hypot(truth.tcp[1] - truth.partner[1])
                    ),
                );
            }
            if let Some(w) = out.as_deref_mut() {
                if samples.is_multiple_of(opts.record_every) {
                    for v in &observer.row(&s.observation) {
                        w.write_all(&v.to_le_bytes())?;
                    }
                }
            }
            last_truth = Some(truth);
        }
        if nodes.iter().any(|n| n.node.finished()) {
            break;
        }
    }
    if let Some(p) = &progress {
        p.finish();
    }
    let truth = last_truth.context("the world never stepped")?;
    if truth.finished == 0 {
        bail!("the scenario did not finish within {max_ticks} ticks");
    }
    let mut report = observer.finish(&truth, &counters, recorder.hits().to_vec());
    report.faults = opts.faults.iter().map(|f| f.report(f.at_s, None)).collect();
    report.compute = nodes
        .iter()
        .map(|n| {
            let d = n.timer.distribution();
            TaskTiming {
                task: n.spec.name,
                rate_hz: n.spec.rate_hz,
                count: d.count,
                min_ns: d.min,
                p50_ns: d.p50,
                p99_ns: d.p99,
                p999_ns: d.p999,
                max_ns: d.max,
            }
        })
        .collect();
    Ok(report)
}
