//! `moca`: the command line of the runtime. One subcommand per process kind (the supervisor
//! re-executes this binary for each), plus the tools around them.

mod demo;
mod latency;
mod model_tool;
mod plan_tool;
mod process_tool;
mod sim_processes;
mod sim_tool;
mod vision_tool;

use anyhow::{Context as _, Result};
use clap::{Parser, Subcommand};
use moca::config;
use moca_runtime::msg::LoopStatsMsg;
use moca_runtime::process::LOOP_STATS_TOPIC;
use moca_runtime::supervisor::{self, SupervisorOptions};
use moca_runtime::{check, signals, stats, topic};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Duration;

/// moca: a real-time runtime for the visuo-haptic Follow-Me interface of a mobile cobot.
#[derive(Debug, Parser)]
#[command(name = "moca", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Check whether this machine is ready for hard-real-time loops.
    CheckRt {
        /// Print the items as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Start the processes a config names and supervise them until they end or Ctrl-C.
    Up {
        /// The config file (TOML; see config/demo.toml).
        #[arg(long)]
        config: PathBuf,
        /// Override the config's instance name.
        #[arg(long)]
        instance: Option<String>,
    },
    /// The robot model's terms at one state: FK of a frame, its Jacobian, M, g, C(q, dq) dq
    /// and, with --ddq, RNEA.
    Model(model_tool::ModelArgs),
    /// The paper's experiment in simulation (`--lockstep`: one process, virtual clock).
    Sim(sim_tool::SimArgs),
    /// One process of `moca sim` (sim, arm, base, followme, planner, vision) on the runtime.
    Process(process_tool::ProcessArgs),
    /// The base planner on a scenario's map: path, length, clearance, time, result code.
    Plan(plan_tool::PlanArgs),
    /// The vision pipeline's tools.
    #[command(subcommand)]
    Vision(vision_tool::VisionCommand),
    /// Latency benchmarks: the periodic loop beside cyclictest, the topics' round trip beside
    /// the cache-line floor and UDP, the arm and base cycles in the real-time loop.
    #[command(subcommand)]
    Latency(latency::LatencyCommand),
    /// Demo hard-real-time process: 1 kHz state publisher that reads a command.
    DemoRt(demo::DemoRtArgs),
    /// Demo soft-real-time process: reads the state, checks it, answers with a command.
    DemoSoft(demo::DemoSoftArgs),
}

fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into());
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .init();
}

fn main() {
    init_tracing();
    let cli = Cli::parse();
    signals::install_stop_handler();
    if let Err(e) = run(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::CheckRt { json } => {
            let items = check::check_all();
            if json {
                println!("{}", serde_json::to_string_pretty(&items)?);
            } else {
                print!("{}", check::format_items(&items));
            }
            Ok(())
        }
        Command::Up { config, instance } => up(&config, instance),
        Command::Model(args) => model_tool::run(args),
        Command::Sim(args) => sim_tool::run(args),
        Command::Vision(cmd) => vision_tool::run(cmd),
        Command::Plan(args) => plan_tool::run(args),
        Command::Process(args) => process_tool::run(args),
        Command::Latency(cmd) => latency::run(cmd),
        Command::DemoRt(args) => demo::run_rt(args),
        Command::DemoSoft(args) => demo::run_soft(args),
    }
}

fn up(path: &std::path::Path, instance: Option<String>) -> Result<()> {
    let mut cfg = config::UpConfig::load(path)?;
    if let Some(i) = instance {
        cfg.instance = i;
    }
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
        readers.push(ctx.latest_reader::<LoopStatsMsg>(&p.name, LOOP_STATS_TOPIC, u64::MAX)?);
    }
    let reports = supervisor::run(&cfg.process, &opts)?;
    let loops: Vec<LoopStatsMsg> = readers.iter_mut().filter_map(|r| r.latest(0).map(|s| s.msg)).collect();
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
