//! The command line: one module per subcommand. The supervisor re-executes this binary for
//! each process (`moca process <node>`, or a `moca up` config's commands).

mod demo;
mod faults;
mod fci;
mod latency;
mod model;
mod plan;
mod process;
mod recording;
mod ros2;
mod sim;
mod up;
mod vision;

use anyhow::Result;
use clap::{Parser, Subcommand};
use moca_runtime::check;

/// moca: a real-time runtime for the visuo-haptic Follow-Me interface of a mobile cobot.
#[derive(Debug, Parser)]
#[command(name = "moca", version, about)]
pub struct Cli {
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
    Up(up::UpArgs),
    /// The robot model's terms at one state: FK of a frame, its Jacobian, M, g, C(q, dq) dq
    /// and, with --ddq, RNEA.
    Model(model::ModelArgs),
    /// The paper's experiment in simulation (`--lockstep`: one process, virtual clock).
    Sim(sim::SimArgs),
    /// One node of the graph in this process (world, arm, base, vision, followme, planner).
    Process(process::ProcessArgs),
    /// The fault-injection suite: each robot node's process killed and frozen in turn in the
    /// paper's experiment, and how the robot came to rest, measured.
    Faults(faults::FaultsArgs),
    /// The base planner on a scenario's map: path, length, clearance, time, result code.
    Plan(plan::PlanArgs),
    /// The vision pipeline's tools.
    #[command(subcommand)]
    Vision(vision::VisionCommand),
    /// A run's recording in other formats.
    #[command(subcommand)]
    Recording(recording::RecordingCommand),
    /// Latency benchmarks: the periodic loop beside cyclictest, the topics' round trip beside
    /// the cache-line floor and UDP, the arm and base nodes in their real-time loops.
    #[command(subcommand)]
    Latency(latency::LatencyCommand),
    /// The Panda's FCI: `serve` a virtual Panda on it.
    #[command(subcommand)]
    Fci(fci::FciCommand),
    /// The Summit over ROS 2: `base-sim`, a simulated Robotnik driver.
    #[command(subcommand)]
    Ros2(ros2::Ros2Command),
    /// Demo hard-real-time process: 1 kHz state publisher that reads a command.
    DemoRt(demo::DemoRtArgs),
    /// Demo soft-real-time process: reads the state, checks it, answers with a command.
    DemoSoft(demo::DemoSoftArgs),
}

/// Runs the subcommand.
pub fn run(cli: Cli) -> Result<()> {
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
        Command::Up(args) => up::run(args),
        Command::Model(args) => model::run(args),
        Command::Sim(args) => sim::run(args),
        Command::Vision(cmd) => vision::run(cmd),
        Command::Recording(cmd) => recording::run(cmd),
        Command::Plan(args) => plan::run(args),
        Command::Faults(args) => faults::run(args),
        Command::Process(args) => process::run(args),
        Command::Latency(cmd) => latency::run(cmd),
        Command::Fci(cmd) => fci::run(cmd),
        Command::Ros2(cmd) => ros2::run(cmd),
        Command::DemoRt(args) => demo::run_rt(args),
        Command::DemoSoft(args) => demo::run_soft(args),
    }
}
