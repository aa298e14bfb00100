//! `moca process <node>`: one node of the graph in this process, on the iceoryx2 bus (the
//! supervisor starts each this way for `moca sim`; a bring-up starts them by hand, one at a
//! time: the world waits for every other node to answer before its scenario starts).

use super::sim::RunArgs;
use anyhow::{Context as _, Result};
use moca::exec::process::{run_node, ProcessOptions};
use moca::graph;
use moca_runtime::rt::RtSettings;

/// Arguments of `moca process`.
#[derive(Debug, clap::Args)]
pub struct ProcessArgs {
    /// Which node: world, arm, base, localization, vision, followme, planner.
    node: String,
    /// Instance name (first segment of every topic).
    #[arg(long, default_value = "default")]
    instance: String,
    /// This process's name (default: the node's).
    #[arg(long)]
    process_name: Option<String>,
    #[command(flatten)]
    run: RunArgs,
    /// SCHED_FIFO priority 1..=99 of the loop (omit for SCHED_OTHER).
    #[arg(long)]
    priority: Option<u8>,
    /// CPU to pin the loop to.
    #[arg(long)]
    cpu: Option<usize>,
}

/// Runs `moca process`.
pub fn run(args: ProcessArgs) -> Result<()> {
    let spec = graph::node(&args.node).with_context(|| {
        let names: Vec<&str> = graph::NODES.iter().map(|n| n.name).collect();
        format!("no node `{}`: the graph's nodes are {}", args.node, names.join(", "))
    })?;
    let run = args.run.load()?;
    let opts = ProcessOptions {
        instance: args.instance,
        process: args.process_name.unwrap_or_else(|| spec.name.to_owned()),
        rt: RtSettings::for_loop(args.priority, args.cpu),
    };
    run_node(spec, run, &opts)
}
