//! The process executor's one node: the node `moca process <name>` runs, on the iceoryx2 bus,
//! on the runtime's loop in its own real-time thread, paced as the graph says (the clock at the
//! node's rate and phase, or its device). A device that fails ends the process with the error
//! naming it. However the loop ends, the node's edge first sends its actuators' safe command.

use super::{open_node, Run};
use crate::graph::{NodeSpec, Pacing};
use crate::nodes::devices::ExecutorClock;
use crate::nodes::{Cycle, Read};
use anyhow::Result;
use moca_runtime::clock::monotonic_now_ns;
use moca_runtime::process::{spawn_device_loop, spawn_loop, DeviceWait, LoopOutcome, LoopSpec};
use moca_runtime::rt::RtSettings;
use std::ops::ControlFlow;

/// How one node's process runs.
#[derive(Debug, Clone)]
pub struct ProcessOptions {
    /// The instance its topics live in.
    pub instance: String,
    /// Its process's name (its iceoryx2 node and its statistics topic's domain).
    pub process: String,
    /// Its loop thread's real-time placement.
    pub rt: RtSettings,
}

/// Why a node's loop ended early.
#[derive(Debug)]
enum End {
    /// The node finished its work (the world: the scenario's time is up).
    Finished,
    /// A device failed.
    Failed(moca_hal::devices::HalError),
}

/// A device failed: the node's actuators get their safe command, the loop ends on the error.
fn failed(node: &mut Box<dyn Cycle>, e: moca_hal::devices::HalError) -> End {
    node.stop(monotonic_now_ns());
    End::Failed(e)
}

/// Runs node `spec` of `run` in this process until a stop is requested, it finishes or a device
/// fails.
pub fn run_node(spec: &'static NodeSpec, run: Run, opts: &ProcessOptions) -> Result<()> {
    let loop_spec = LoopSpec {
        instance: opts.instance.clone(),
        process: opts.process.clone(),
        rate_hz: spec.rate_hz,
        rt: opts.rt.clone(),
        overrun: Default::default(),
        max_cycles: None,
        phase_ns: Some(spec.phase_ns),
    };
    let setup = move |ctx: &moca_runtime::topic::Context| {
        open_node(spec, &run, ctx, ExecutorClock::Monotonic, monotonic_now_ns()).map_err(|e| format!("{e:#}"))
    };
    // Whatever ends the loop, the node's actuators get their safe command first.
    let after = |node: &mut Box<dyn Cycle>| {
        node.stop(monotonic_now_ns());
        node.finished().then_some(End::Finished)
    };

    let outcome: LoopOutcome<End> = match spec.pacing {
        Pacing::Clock => spawn_loop(
            loop_spec,
            setup,
            |node: &mut Box<dyn Cycle>, tick| match node.cycle(tick.deadline_ns) {
                Read::Failed(e) => ControlFlow::Break(failed(node, e)),
                _ if node.finished() => {
                    node.stop(tick.deadline_ns);
                    ControlFlow::Break(End::Finished)
                }
                _ => ControlFlow::Continue(()),
            },
            after,
        )?
        .join()?,
        Pacing::Device => spawn_device_loop(
            loop_spec,
            setup,
            |node: &mut Box<dyn Cycle>| match node.read(0) {
                Read::Released(at) => DeviceWait::Released(at),
                Read::Ready => DeviceWait::Released(monotonic_now_ns()),
                Read::Idle => DeviceWait::TimedOut,
                Read::Failed(e) => DeviceWait::Break(failed(node, e)),
            },
            |node: &mut Box<dyn Cycle>, tick| {
                node.step(tick.deadline_ns);
                ControlFlow::Continue(())
            },
            after,
        )?
        .join()?,
    };
    let s = &outcome.stats;
    tracing::info!(
        cycles = s.cycles,
        overruns = s.overruns,
        wakeup_p99_us = s.wakeup.p99 as f64 / 1e3,
        compute_p99_us = s.compute.p99 as f64 / 1e3,
        "loop ended"
    );
    match outcome.result {
        Some(End::Failed(e)) => Err(anyhow::Error::new(e).context(format!("the {} node stopped", spec.name))),
        Some(End::Finished) | None => Ok(()),
    }
}
