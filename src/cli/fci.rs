//! `moca fci serve`: the virtual Panda, the sim arm plant behind the Panda's own protocol
//! (libfranka 0.9's FCI, protocol 5), for a client (libfranka, `franka-rs`, moca's own `franka`
//! arm backend) to drive as it drives the robot. On its own the plant runs on this process's
//! 1 kHz clock with the scenario's arm and a Franka Hand on port 1338; with `--world` it is the
//! arm of a running `moca sim`'s world (the world's clock paces it, the world's hand stays its
//! own).

use super::sim::RunArgs;
use anyhow::{Context as _, Result};
use moca::graph;
use moca::nodes::world::world_robot;
use moca_hal::devices::{Arm, HalError};
use moca_hal::franka::server::{ClockedPlant, ServeConfig, ServeCounters, ServeError, VirtualPanda};
use moca_hal::franka::JointLimits;
use moca_hal::sim::arm::ArmPlant;
use moca_hal::sim::backend::SimArm;
use moca_msgs::FciStats;
use moca_runtime::port::{Bus as _, LatestWrite};
use moca_runtime::rt::{self, RtSettings};
use moca_runtime::signals;
use std::net::Ipv4Addr;

/// The FCI's tools.
#[derive(Debug, clap::Subcommand)]
pub enum FciCommand {
    /// Serve a virtual Panda on the FCI (TCP 1337 and UDP, the hand on 1338).
    Serve(ServeArgs),
}

/// Arguments of `moca fci serve`.
#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// The address to serve on (default: the config's `devices.franka.address`; libfranka's
    /// port is fixed: run several servers on 127.0.0.x).
    #[arg(long)]
    pub address: Option<Ipv4Addr>,
    /// The scenario's `[arm]` is the plant's, the config's arm model and TCP its model, the
    /// seed its estimator's noise; `--duration` serves that many seconds (default: until
    /// Ctrl-C).
    #[command(flatten)]
    pub run: RunArgs,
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

fn publish(w: &mut impl LatestWrite<FciStats>, c: &ServeCounters) {
    let mut m = FciStats {
        motion_states: c.motion_states,
        answered: c.answered,
        late: c.late,
        malformed: c.malformed,
        reflexes: c.reflexes,
        lowest_success_rate: c.lowest_success_rate,
        mean_success_rate: c.mean_success_rate(),
        ..FciStats::default()
    };
    w.publish(moca_runtime::clock::monotonic_now_ns(), &mut m);
}

fn serve(args: ServeArgs) -> Result<()> {
    let run = args.run.load()?;
    let robot = world_robot(&run.config)?;
    let address = match args.address {
        Some(a) => a,
        None => match run.config.devices.franka.address {
            std::net::IpAddr::V4(a) => a,
            a => anyhow::bail!("devices.franka.address = {a}: the virtual Panda serves on IPv4"),
        },
    };
    let limits = JointLimits::of_model(&robot.arm).context("the arm model has no finite limits on its seven joints")?;
    if let Some(w) = args.object_width {
        anyhow::ensure!(
            w.is_finite() && (0.0..=moca_hal::franka::hand::MAX_WIDTH).contains(&w),
            "--object-width {w}: must be a width in 0..=0.08 m"
        );
    }
    let mut cfg = ServeConfig::new(address, limits);
    cfg.protocol_version = args.protocol_version;
    anyhow::ensure!(
        args.lost_commands >= 1,
        "--lost-commands 0: the robot allows at least one"
    );
    cfg.lost_command_limit = args.lost_commands;
    // With the world: its context, and where the round trip's counts go for its report.
    let mut world = None;
    let plant: Box<dyn Arm> = if args.world {
        let ctx = moca_runtime::topic::Context::new(&args.instance, &args.process_name)?;
        let arm = SimArm::open(&ctx, 100_000_000)?;
        let stats = ctx.writer(&graph::FCI_STATS)?;
        world = Some((ctx, stats));
        Box::new(arm)
    } else {
        cfg.hand = Some(args.object_width);
        let plant = ArmPlant::new(
            robot.arm,
            &robot.tcp,
            run.scenario.toolbox.mass,
            run.scenario.arm,
            run.seed,
        )?;
        Box::new(ClockedPlant::new(plant))
    };
    let mut panda = VirtualPanda::bind(cfg.clone(), plant)?;
    signals::install_stop_handler();
    rt::warn_once_if_not_preempt_rt();
    rt::apply(&RtSettings::for_loop(args.priority, args.cpu)).log("fci serve");
    eprintln!(
        "virtual Panda on {} (FCI protocol {}, TCP 1337{}), {}; Ctrl-C stops",
        address,
        cfg.protocol_version,
        if cfg.hand.is_some() { ", hand on 1338" } else { "" },
        if args.world {
            format!("the arm of world `{}`", args.instance)
        } else {
            "its own plant at 1 kHz".to_string()
        }
    );
    // With the world, the world's end (the supervisor's stop) ends it.
    let end = (!args.world)
        .then_some(args.run.duration)
        .flatten()
        .map(|d| moca_runtime::clock::monotonic_now_ns() + (d * 1e9) as u64);
    let stop = || signals::stop_requested() || end.is_some_and(|e| moca_runtime::clock::monotonic_now_ns() >= e);
    let mut cycles = 0u64;
    while !stop() {
        cycles += 1;
        if let (Some((_, stats)), true) = (&mut world, cycles.is_multiple_of(1000)) {
            publish(stats, &panda.counters());
        }
        match panda.cycle() {
            Ok(()) => {}
            // The world not stepping (starting, or stopped under a debugger): the robot waits.
            Err(ServeError::Plant(HalError::Timeout { .. })) if args.world => {}
            // Its topics gone: the world has ended, and its end is the supervisor's to report.
            Err(ServeError::Plant(e)) if args.world => {
                tracing::info!("the world's arm is gone ({e}): serving ends");
                break;
            }
            Err(e) => return Err(e.into()),
        }
    }
    let counters = panda.finish();
    if let Some((_, stats)) = &mut world {
        publish(stats, &counters);
    }
    let rate = |n: u64, of: u64| if of == 0 { 0.0 } else { 100.0 * n as f64 / of as f64 };
    println!(
        "states {} (in motion {}), answered in time {} ({:.2} %), late {}, malformed {}, reflexes {}, sessions {}, \
         refused {}, success rate reported: lowest {:.2}, mean {:.4}",
        counters.states,
        counters.motion_states,
        counters.answered,
        rate(counters.answered, counters.motion_states),
        counters.late,
        counters.malformed,
        counters.reflexes,
        counters.sessions,
        counters.refused,
        counters.lowest_success_rate,
        counters.mean_success_rate()
    );
    Ok(())
}
