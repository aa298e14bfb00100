//! What every process of `moca sim` is started with (the scenario, the config, the seed, its
//! real-time placement), and the one way they run their loop: on the runtime's periodic loop,
//! aligned to the clock's grid so that, within each millisecond, the sim publishes first, the
//! arm answers, then the base.

use crate::config::MocaConfig;
use moca_hal::sim::world::Scenario;
use moca_runtime::periodic::Tick;
use moca_runtime::process::{spawn_loop, LoopSpec};
use moca_runtime::rt::RtSettings;
use moca_runtime::topic::Context;
use std::ops::ControlFlow;
use std::path::PathBuf;

/// A process's options.
#[derive(Debug, Clone)]
pub struct NodeOptions {
    /// Instance name (first segment of every topic).
    pub instance: String,
    /// This process's name (its node and its statistics topic's domain).
    pub process: String,
    /// The world.
    pub scenario: Scenario,
    /// The controllers' parameters.
    pub config: MocaConfig,
    /// Seed of the world's randomness.
    pub seed: u64,
    /// Simulated seconds (the sim process ends the run after them).
    pub duration_s: f64,
    /// Where the process writes what it leaves for the report (the sim: `sim.json`).
    pub out: Option<PathBuf>,
    /// Real-time placement of the loop thread.
    pub rt: RtSettings,
}

/// The phase (ns into each period) of the 1 kHz loops: the sim publishes the state, the arm
/// answers with its torque, the base with its velocity, and the sim applies both next period.
/// (On the 2-core VM of benches/README.md the arm at 0.25 ms woke with a p99 latency three
/// times that at 0.5 ms, 146 against 51 us in 40 s runs.)
pub mod phase {
    /// The sim.
    pub const SIM: u64 = 0;
    /// The arm.
    pub const ARM: u64 = 500_000;
    /// The base.
    pub const BASE: u64 = 750_000;
}

/// Runs `step` at `rate_hz` (at `phase_ns` of each period, when given) until a stop is
/// requested or the step breaks; returns what it broke with, or what `on_stop` made of the
/// state at a stop.
pub fn run_loop<S: 'static, B: Send + 'static>(
    opts: &NodeOptions,
    rate_hz: f64,
    phase_ns: Option<u64>,
    setup: impl FnOnce(&Context) -> Result<S, String> + Send + 'static,
    step: impl FnMut(&mut S, &Tick) -> ControlFlow<B> + Send + 'static,
    on_stop: impl FnOnce(&mut S) -> Option<B> + Send + 'static,
) -> anyhow::Result<Option<B>> {
    let spec = LoopSpec {
        instance: opts.instance.clone(),
        process: opts.process.clone(),
        rate_hz,
        rt: opts.rt.clone(),
        overrun: Default::default(),
        max_cycles: None,
        phase_ns,
    };
    let outcome = spawn_loop(spec, setup, step, on_stop)?.join()?;
    let s = &outcome.stats;
    tracing::info!(
        cycles = s.cycles,
        overruns = s.overruns,
        wakeup_p99_us = s.wakeup.p99 as f64 / 1e3,
        compute_p99_us = s.compute.p99 as f64 / 1e3,
        "loop ended"
    );
    Ok(outcome.result)
}

/// Runs `step` at `rate_hz` (at `phase_ns` of each period, when given) on what `setup` opens,
/// until a stop is requested: the shape of every process but the sim, which ends the run.
pub fn run_steps<S: 'static, E: std::fmt::Display>(
    opts: &NodeOptions,
    rate_hz: f64,
    phase_ns: Option<u64>,
    setup: impl FnOnce(&Context) -> Result<S, E> + Send + 'static,
    mut step: impl FnMut(&mut S, &Tick) + Send + 'static,
) -> anyhow::Result<()> {
    run_loop(
        opts,
        rate_hz,
        phase_ns,
        move |ctx| setup(ctx).map_err(|e| format!("{e:#}")),
        move |s: &mut S, tick| {
            step(s, tick);
            ControlFlow::<()>::Continue(())
        },
        |_| None,
    )?;
    Ok(())
}

/// The tasks' clock in a process: seconds of CLOCK_MONOTONIC at the cycle's deadline, the clock
/// every process stamps with (trajectories start and are sampled on it).
pub fn seconds(tick: &Tick) -> f64 {
    tick.deadline_ns as f64 * 1e-9
}
