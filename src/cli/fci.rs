//! `moca fci serve`: the virtual Panda, the sim arm plant behind the Panda's own protocol
//! (libfranka 0.9's FCI, protocol 5), for a client (libfranka, `franka-rs`, moca's own `franka`
//! arm backend) to drive as it drives the robot. On its own the plant runs on this process's
//! 1 kHz clock with the scenario's arm and a Franka Hand on port 1338; with `--world` it is the
//! arm of a running `moca sim`'s world (the world's clock paces it, the world's hand stays its
//! own).

use super::sim::load_scenario;
use anyhow::{Context as _, Result};
use moca::config::MocaConfig;
use moca::nodes::world::world_robot;
use moca_hal::devices::Arm;
use moca_hal::franka::server::{ClockedPlant, ServeConfig, VirtualPanda};
use moca_hal::franka::JointLimits;
use moca_hal::sim::arm::ArmPlant;
use moca_hal::sim::backend::SimArm;
use moca_runtime::rt::{self, RtSettings};
use moca_runtime::signals;
use std::net::Ipv4Addr;
use std::path::PathBuf;

/// The FCI's tools.
#[derive(Debug, clap::Subcommand)]
pub enum FciCommand {
    /// Serve a virtual Panda on the FCI (TCP 1337 and UDP, the hand on 1338).
    Serve(ServeArgs),
}

/// Arguments of `moca fci serve`.
#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// The address to serve on (libfranka's port is fixed: run several servers on 127.0.0.x).
    #[arg(long, default_value = "127.0.0.1")]
    pub address: Ipv4Addr,
    /// The world whose `[arm]` the plant takes (default: config/scenarios/follow_me.toml).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// The robot's config (default: config/moca.toml): the arm's model and TCP frame.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seed of the plant's estimator noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Serve the arm of the running world of `--instance` instead of a plant of its own.
    #[arg(long)]
    pub world: bool,
    /// The instance of the world (with `--world`).
    #[arg(long, default_value = "default")]
    pub instance: String,
    /// This process's name (its iceoryx2 node, with `--world`).
    #[arg(long, default_value = "fci")]
    pub process_name: String,
    /// The protocol version to speak (a client of another is refused, as the robot refuses).
    #[arg(long, default_value_t = moca_hal::franka::protocol::VERSION)]
    pub protocol_version: u16,
    /// Unanswered states in a row that stop the motion.
    #[arg(long, default_value_t = 20)]
    pub lost_commands: u32,
    /// The width of an object between the hand's fingers (m); none if not given.
    #[arg(long)]
    pub object_width: Option<f64>,
    /// Serve this many seconds, then stop (default: until Ctrl-C).
    #[arg(long)]
    pub duration: Option<f64>,
    /// SCHED_FIFO priority 1..=99 of the server's loop (omit for SCHED_OTHER).
    #[arg(long)]
    pub priority: Option<u8>,
    /// CPU to pin the loop to.
    #[arg(long)]
    pub cpu: Option<usize>,
}

/// Runs `moca fci`.
pub fn run(cmd: FciCommand) -> Result<()> {
    match cmd {
        FciCommand::Serve(args) => serve(args),
    }
}

fn serve(args: ServeArgs) -> Result<()> {
    let config = match &args.config {
        Some(p) => MocaConfig::load(p)?,
        None => MocaConfig::builtin()?,
    };
    let robot = world_robot(&config)?;
    let limits = JointLimits::of_model(&robot.arm).context("the arm model has no finite limits on its seven joints")?;
    if let Some(w) = args.object_width {
        anyhow::ensure!(
            w.is_finite() && (0.0..=moca_hal::franka::hand::MAX_WIDTH).contains(&w),
            "--object-width {w}: must be a width in 0..=0.08 m"
        );
    }
    if let Some(d) = args.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration {d}: must be a positive number of seconds"
        );
    }
    let mut cfg = ServeConfig::new(args.address, limits);
    cfg.protocol_version = args.protocol_version;
    anyhow::ensure!(
        args.lost_commands >= 1,
        "--lost-commands 0: the robot allows at least one"
    );
    cfg.lost_command_limit = args.lost_commands;
    // Holds the world's context for as long as its arm is served.
    let mut _world_ctx = None;
    let plant: Box<dyn Arm> = if args.world {
        let ctx = moca_runtime::topic::Context::new(&args.instance, &args.process_name)?;
        let arm = SimArm::open(&ctx, 100_000_000)?;
        _world_ctx = Some(ctx);
        Box::new(arm)
    } else {
        let scenario = load_scenario(args.scenario.as_deref())?;
        cfg.hand = Some(args.object_width);
        let plant = ArmPlant::new(robot.arm, &robot.tcp, scenario.toolbox.mass, scenario.arm, args.seed)?;
        Box::new(ClockedPlant::new(plant))
    };
    let mut panda = VirtualPanda::bind(cfg.clone(), plant)?;
    signals::install_stop_handler();
    rt::warn_once_if_not_preempt_rt();
    rt::apply(&RtSettings::for_loop(args.priority, args.cpu)).log("fci serve");
    eprintln!(
        "virtual Panda on {} (FCI protocol {}, TCP 1337{}), {}; Ctrl-C stops",
        args.address,
        cfg.protocol_version,
        if cfg.hand.is_some() { ", hand on 1338" } else { "" },
        if args.world {
            format!("the arm of world `{}`", args.instance)
        } else {
            "its own plant at 1 kHz".to_string()
        }
    );
    let end = args
        .duration
        .map(|d| moca_runtime::clock::monotonic_now_ns() + (d * 1e9) as u64);
    let counters =
        panda.run(|| signals::stop_requested() || end.is_some_and(|e| moca_runtime::clock::monotonic_now_ns() >= e))?;
    let rate = |n: u64, of: u64| if of == 0 { 0.0 } else { 100.0 * n as f64 / of as f64 };
    println!(
        "states {} (in motion {}), answered in time {} ({:.2} %), late {}, malformed {}, reflexes {}, sessions {}, refused {}",
        counters.states,
        counters.motion_states,
        counters.answered,
        rate(counters.answered, counters.motion_states),
        counters.late,
        counters.malformed,
        counters.reflexes,
        counters.sessions,
        counters.refused
    );
    Ok(())
}
