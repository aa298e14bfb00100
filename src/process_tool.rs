//! `moca process <kind>`: one process of `moca sim` (the supervisor starts each this way; a
//! bring-up starts them by hand, one at a time).

use crate::sim_tool::{World, WorldArgs};
use anyhow::Result;
use moca::node::NodeOptions;
use moca_runtime::rt::RtSettings;
use std::path::PathBuf;

/// The process kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Kind {
    /// The world's plants and sensors (1 kHz).
    Sim,
    /// The arm's whole-body impedance control (1 kHz, hard real-time).
    Arm,
    /// The base's admittance and collision monitor (1 kHz, hard real-time).
    Base,
    /// The follow-me state machine and the manipulation primitive (100 Hz).
    Followme,
    /// Costmap, SE(2) planner, splines (10 Hz replans, 100 Hz base reference).
    Planner,
    /// Stereo triangulation and partner tracking (25 Hz in, 10 Hz out).
    Vision,
}

/// Arguments of `moca process`.
#[derive(Debug, clap::Args)]
pub struct ProcessArgs {
    /// Which process.
    #[arg(value_enum)]
    kind: Kind,
    /// Instance name (first segment of every topic).
    #[arg(long, default_value = "default")]
    instance: String,
    /// This process's name (default: the kind).
    #[arg(long)]
    process_name: Option<String>,
    #[command(flatten)]
    world: WorldArgs,
    /// Directory for what the process leaves for the report (the sim's sim.json).
    #[arg(long)]
    out: Option<PathBuf>,
    /// SCHED_FIFO priority 1..=99 of the loop (omit for SCHED_OTHER).
    #[arg(long)]
    priority: Option<u8>,
    /// CPU to pin the loop to.
    #[arg(long)]
    cpu: Option<usize>,
}

/// Runs `moca process`.
pub fn run(args: ProcessArgs) -> Result<()> {
    let World {
        scenario,
        config,
        seed,
        duration_s,
    } = args.world.load()?;
    let kind = args.kind;
    let name = format!("{kind:?}").to_lowercase();
    let opts = NodeOptions {
        instance: args.instance,
        process: args.process_name.unwrap_or(name),
        seed,
        scenario,
        config,
        duration_s,
        out: args.out,
        rt: RtSettings::for_loop(args.priority, args.cpu),
    };
    match kind {
        Kind::Sim => moca::sim::run_process(&opts),
        Kind::Arm => moca::arm::run_process(&opts),
        Kind::Base => moca::base::run_process(&opts),
        Kind::Followme => moca::followme::run_process(&opts),
        Kind::Planner => moca::planner::run_process(&opts),
        Kind::Vision => moca::vision::run_process(&opts),
    }
}
