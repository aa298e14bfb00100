//! `moca ros2 base-sim`: a simulated Robotnik driver, the Summit's plant behind the driver's
//! ROS 2 topics (`cmd_vel` in with its 0.2 s watchdog, odometry out at 100 Hz), for the `ros2`
//! base backend (or any ROS 2 node) to drive over DDS. On its own the plant is the scenario's
//! base on this process's 1 kHz clock; with `--world` it is the base of a running `moca sim`'s
//! world.

use super::sim::RunArgs;
use anyhow::Result;
use moca_hal::devices::HalError;
use moca_hal::sim::base::BasePlant;
use moca_hal::summit::driver_sim::{ClockedBase, DriverPlant, SimDriver, WorldBase};
use moca_runtime::rt::{self, RtSettings};
use moca_runtime::signals;

/// The ROS 2 tools.
#[derive(Debug, clap::Subcommand)]
pub enum Ros2Command {
    /// Serve a simulated Summit driver on ROS 2 (the config's `[devices.ros2]` topics).
    BaseSim(BaseSimArgs),
}

/// Arguments of `moca ros2 base-sim`.
#[derive(Debug, clap::Args)]
pub struct BaseSimArgs {
    /// The scenario's `[base]` is the plant's, the config's `[devices.ros2]` the graph (domain,
    /// topics, interface); `--duration` serves that many seconds (default: until Ctrl-C).
    #[command(flatten)]
    pub run: RunArgs,
    /// Drive the base of the running world of `--instance` instead of a plant of its own.
    #[arg(long)]
    pub world: bool,
    /// The instance of the world (with `--world`).
    #[arg(long, default_value = "default")]
    pub instance: String,
    /// This process's name (its iceoryx2 node, with `--world`).
    #[arg(long, default_value = "ros2")]
    pub process_name: String,
    /// SCHED_FIFO priority 1..=99 of the driver's loop (omit for SCHED_OTHER).
    #[arg(long)]
    pub priority: Option<u8>,
    /// CPU to pin the loop to.
    #[arg(long)]
    pub cpu: Option<usize>,
}

/// Runs `moca ros2`.
pub fn run(cmd: Ros2Command) -> Result<()> {
    match cmd {
        Ros2Command::BaseSim(a) => base_sim(a),
    }
}

fn base_sim(args: BaseSimArgs) -> Result<()> {
    let run = args.run.load()?;
    let graph = run.config.devices.ros2.graph();
    let mut world = None;
    let plant: Box<dyn DriverPlant> = if args.world {
        let ctx = moca_runtime::topic::Context::new(&args.instance, &args.process_name)?;
        let base = WorldBase::open(&ctx)?;
        world = Some(ctx);
        Box::new(base)
    } else {
        Box::new(ClockedBase::new(BasePlant::new(run.scenario.base, run.seed)))
    };
    let mut driver = SimDriver::open(&graph, plant)?;
    signals::install_stop_handler();
    rt::warn_once_if_not_preempt_rt();
    rt::apply(&RtSettings::for_loop(args.priority, args.cpu)).log("ros2 base-sim");
    eprintln!(
        "simulated Summit driver on ROS 2 domain {}: rt/{} in, rt/{} out, {}; Ctrl-C stops",
        graph.domain_id,
        graph.cmd_vel.trim_start_matches('/'),
        graph.odom.trim_start_matches('/'),
        if args.world {
            format!("the base of world `{}`", args.instance)
        } else {
            "its own plant at 1 kHz".to_string()
        }
    );
    let end = (!args.world)
        .then_some(args.run.duration)
        .flatten()
        .map(|d| moca_runtime::clock::monotonic_now_ns() + (d * 1e9) as u64);
    while !signals::stop_requested() && end.is_none_or(|e| moca_runtime::clock::monotonic_now_ns() < e) {
        match driver.cycle() {
            Ok(()) => {}
            Err(e @ HalError::Fault { .. }) if world.is_some() => {
                tracing::info!("the world's base is gone ({e}): the driver ends");
                break;
            }
            Err(e) => return Err(e.into()),
        }
    }
    let c = driver.counters();
    println!(
        "cmd_vel taken {}, refused {}; watchdog stops {}; odometry sent {}",
        c.twists, c.refused, c.watchdog_stops, c.odometry
    );
    Ok(())
}
