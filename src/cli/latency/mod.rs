//! `moca latency`: what the runtime's loops and shared-memory exchange deliver on this
//! machine, beside tools users already trust, in one run: the periodic loop against
//! cyclictest, the round trip of our topics against the cache-line floor and UDP loopback,
//! and the real arm and base cycles in the real-time loop.

mod control;
mod cyclictest;
mod fci;
pub(crate) mod hist;
mod ipc;
mod load;
mod plot;
mod wakeup;

use anyhow::{Context as _, Result};
use clap::{Args, Subcommand};
use std::path::PathBuf;

/// The `latency` subcommands.
#[derive(Debug, Subcommand)]
pub enum LatencyCommand {
    /// Wake-up latency of the runtime's periodic loop, with cyclictest's knobs and output.
    Loop(wakeup::LoopArgs),
    /// Round trip of the arm-state message between two processes over our topics, beside the
    /// cache-line floor and UDP loopback measured in the same run.
    Ipc(ipc::IpcArgs),
    /// The arm cycle (model bundle, whole-body law, safety) and the base cycle (admittance)
    /// in the real-time loop, with their compute time.
    Control(control::ControlArgs),
    /// The arm's round trip over the Panda's FCI on loopback (a virtual Panda), moca's
    /// backend beside the real libfranka 0.9.2 in the same run.
    Fci(fci::FciArgs),
    /// The other side of `moca latency ipc` (started by it).
    #[command(hide = true)]
    IpcEcho(ipc::EchoArgs),
    /// The CPU and memory load of `--load` (started by it).
    #[command(hide = true)]
    LoadWorker(load::LoadArgs),
}

/// Options every measurement shares.
#[derive(Debug, Clone, Args)]
pub struct Common {
    /// Run while a CPU and memory load keeps every core busy (stress-ng when installed, else
    /// moca's own generator).
    #[arg(long)]
    pub load: bool,
    /// Also write the results as JSON to this file.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Also write a latency histogram plot (SVG, log count scale) to this file.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

/// Runs one `latency` subcommand.
pub fn run(cmd: LatencyCommand) -> Result<()> {
    match cmd {
        LatencyCommand::Loop(a) => wakeup::run(a),
        LatencyCommand::Ipc(a) => ipc::run(a),
        LatencyCommand::Control(a) => control::run(a),
        LatencyCommand::Fci(a) => fci::run(a),
        LatencyCommand::IpcEcho(a) => ipc::echo(a),
        LatencyCommand::LoadWorker(a) => load::worker(a),
    }
}

/// What describes the machine a figure was measured on.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MachineInfo {
    /// `uname -r` and `uname -v`.
    pub kernel: String,
    /// Whether the kernel is PREEMPT_RT.
    pub preempt_rt: bool,
    /// Online CPUs.
    pub cpus: usize,
    /// The load that ran beside the measurement ("none", "moca", "stress-ng").
    pub load: String,
}

impl MachineInfo {
    fn now(load: &str) -> Self {
        Self {
            kernel: format!(
                "{} {}",
                moca_runtime::rt::kernel_release(),
                moca_runtime::rt::kernel_version()
            ),
            preempt_rt: moca_runtime::rt::kernel_is_preempt_rt(),
            cpus: moca_runtime::rt::online_cpus(),
            load: load.to_owned(),
        }
    }

    fn line(&self) -> String {
        format!(
            "kernel {} ({}), {} CPUs, load: {}",
            self.kernel,
            if self.preempt_rt {
                "PREEMPT_RT"
            } else {
                "not PREEMPT_RT"
            },
            self.cpus,
            self.load
        )
    }
}

/// Starts the `--load` generator when `on`, and describes the machine with it.
fn start_load(on: bool) -> Result<(Option<load::Load>, MachineInfo)> {
    let load = load::start_if(on)?;
    let machine = MachineInfo::now(load.as_ref().map_or("none", |l| l.name()));
    Ok((load, machine))
}

/// Holds the CPUs out of deep idle states while the value lives, as cyclictest does for
/// itself; says so on stderr when it cannot (the measurement goes on).
fn hold_idle_states() -> Result<moca_runtime::rt::CpuDmaLatency, String> {
    let dma = moca_runtime::rt::CpuDmaLatency::hold_zero();
    if let Err(e) = &dma {
        eprintln!("warning: cannot hold the CPUs out of deep idle states: {e}");
    }
    dma
}

/// Writes `value` as pretty JSON to `path`.
fn write_json(path: &std::path::Path, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    std::fs::write(path, text + "\n").with_context(|| format!("cannot write {}", path.display()))?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// Writes the plot of `series` to `path`.
fn write_plot(path: &std::path::Path, title: &str, x_label: &str, series: &[plot::PlotSeries]) -> Result<()> {
    let svg = plot::histogram_svg(title, x_label, series);
    std::fs::write(path, svg).with_context(|| format!("cannot write {}", path.display()))?;
    eprintln!("wrote {}", path.display());
    Ok(())
}
