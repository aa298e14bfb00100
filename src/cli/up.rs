//! `moca up --config FILE`: starts the processes a config names (the `moca` binary
//! re-executing itself), supervises them until they end or Ctrl-C, and prints every loop's
//! latency table at the end.

use anyhow::{Context as _, Result};
use moca::config::UpConfig;
use moca_runtime::msg::LoopStatsMsg;
use moca_runtime::port::{Bus, LatestRead};
use moca_runtime::process::loop_stats_topic;
use moca_runtime::supervisor::{self, SupervisorOptions};
use moca_runtime::{stats, topic};
use std::path::PathBuf;
use std::time::Duration;

/// Arguments of `moca up`.
#[derive(Debug, clap::Args)]
pub struct UpArgs {
    /// The config file (TOML; see config/demo.toml).
    #[arg(long)]
    config: PathBuf,
    /// Override the config's instance name.
    #[arg(long)]
    instance: Option<String>,
}

/// Runs `moca up`.
pub fn run(args: UpArgs) -> Result<()> {
    let mut cfg = UpConfig::load(&args.config)?;
    if let Some(i) = args.instance {
        cfg.instance = i;
    }
    // One run per instance, refused before anything starts; held to the end of the run.
    let _instance = moca_runtime::instance::InstanceLock::acquire(&cfg.instance)?;
    let opts = SupervisorOptions {
        exe: std::env::current_exe().context("cannot find the moca executable to re-execute")?,
        instance: cfg.instance.clone(),
        grace: Duration::from_millis(cfg.grace_ms),
    };
    // Clean what earlier runs left behind before anyone opens a service.
    let (cleaned, _) = topic::cleanup_dead_nodes();
    if cleaned > 0 {
        tracing::info!("removed the iceoryx2 resources of {cleaned} dead node(s) from earlier runs");
    }
    // The supervisor reads every loop's statistics topic, to print one table at the end.
    let ctx = topic::Context::new(&cfg.instance, "supervisor")?;
    let mut readers = Vec::new();
    for p in &cfg.process {
        readers.push(ctx.reader(&loop_stats_topic(&p.name))?);
    }
    let reports = supervisor::run(&cfg.process, &opts)?;
    // The last statistics each loop published, whatever their age.
    let loops: Vec<LoopStatsMsg> = readers
        .iter_mut()
        .filter_map(|r| r.read(0).sample().map(|s| s.msg))
        .collect();
    if !loops.is_empty() {
        println!("\n{}", stats::format_table(&loops));
    }
    let mut failed = Vec::new();
    for r in &reports {
        let how = match (r.code, r.signal) {
            (Some(c), _) => format!("exit code {c}"),
            (None, Some(s)) => format!("signal {s}"),
            _ => "ended".into(),
        };
        println!("{:<16} pid {:>7}  {how}  restarts {}", r.name, r.pid, r.restarts);
        // A process stopped by our own stop request ends cleanly with 0; anything else failed.
        if !r.success() {
            failed.push(r.name.clone());
        }
    }
    if !failed.is_empty() {
        anyhow::bail!("process(es) failed: {}", failed.join(", "));
    }
    Ok(())
}
