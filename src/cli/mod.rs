//! The command line: one module per subcommand. The supervisor re-executes this binary for
//! each process (`moca process <node>`, or a `moca up` config's commands).

mod check_files;
mod demo;
mod faults;
mod fci;
mod latency;
mod model;
mod monitor;
mod plan;
mod process;
mod recording;
mod ros2;
mod sim;
mod suite;
mod up;
mod vision;

use anyhow::Result;
use clap::{Parser, Subcommand};
use moca_runtime::check;

/// A command that ran but whose outcome is not a success: a check failed, a warning was found,
/// no path exists. `main` prints the message and exits with the code.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct Failed {
    /// The exit code.
    pub code: i32,
    /// What failed.
    pub message: String,
}

/// Exit code of an error: bad input, a run that could not go on.
pub const EXIT_ERROR: i32 = 1;
/// Exit code of a check that failed (`moca sim`, `moca check`), a warning (`moca check-rt`
/// without `--warn-ok`), an input that reads but is implausible (`moca vision replay`).
pub const EXIT_CHECK_FAILED: i32 = 2;
/// Exit code of `moca plan` when no path was found.
pub const EXIT_NO_PATH: i32 = 3;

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
    /// Exits 2 when an item warns, unless `--warn-ok`.
    CheckRt {
        /// Print the items as JSON.
        #[arg(long)]
        json: bool,
        /// Exit 0 with warnings (a development machine, known not to be real-time).
        #[arg(long)]
        warn_ok: bool,
    },
    /// Check scenario, config, URDF and calibration files as the commands that use them
    /// would, running nothing; exits 2 when one is refused.
    Check(check_files::CheckArgs),
    /// A running instance's processes: pid, alive or dead, age, memory.
    Ps(monitor::InstanceArg),
    /// A running instance's topics: each one's newest sample's age against its staleness limit.
    Topics(monitor::InstanceArg),
    /// A live monitor of a running instance: every loop's rate, wake-up, compute and overruns,
    /// the follow-me mode and phase, the partner, the base and the hand, the topics' ages.
    Top(monitor::TopArgs),
    /// Start the processes a config names and supervise them until they end or Ctrl-C.
    Up(up::UpArgs),
    /// The robot model's terms at one state: FK of a frame, its Jacobian, M, g, C(q, dq) dq
    /// and, with --ddq, RNEA.
    Model(model::ModelArgs),
    /// The paper's experiment in simulation (`--lockstep`: one process, virtual clock).
    Sim(sim::SimArgs),
    /// The follow-me experiment on a suite of worlds times seeds, in lockstep: one table of
    /// every check of every run; exits 2 when a run fails one.
    Suite(suite::SuiteArgs),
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
    /// A shell's completions for moca, on stdout (e.g. `moca completions bash >
    /// /etc/bash_completion.d/moca`).
    Completions {
        /// The shell.
        shell: clap_complete::Shell,
    },
    /// Demo hard-real-time process: 1 kHz state publisher that reads a command.
    DemoRt(demo::DemoRtArgs),
    /// Demo soft-real-time process: reads the state, checks it, answers with a command.
    DemoSoft(demo::DemoSoftArgs),
}

impl Cli {
    /// Whether the command writes only to its output and its files, so that a closed pipe
    /// (`moca plan ... | head -1`) may end it quietly, as it ends `cat`. The others (the
    /// nodes, the device servers, the latency benches) talk over sockets, where a write to a
    /// closed peer must be an error they handle, not a signal that kills them.
    pub fn ends_on_a_closed_pipe(&self) -> bool {
        !matches!(
            self.command,
            Command::Process(_)
                | Command::Fci(_)
                | Command::Ros2(_)
                | Command::Latency(_)
                | Command::DemoRt(_)
                | Command::DemoSoft(_)
        )
    }
}

/// Runs the subcommand.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::CheckRt { json, warn_ok } => {
            let items = check::check_all();
            if json {
                println!("{}", serde_json::to_string_pretty(&items)?);
            } else {
                print!("{}", check::format_items(&items));
            }
            let warned: Vec<&str> = items
                .iter()
                .filter(|i| i.level == check::Level::Warn)
                .map(|i| i.item)
                .collect();
            if warned.is_empty() || warn_ok {
                return Ok(());
            }
            Err(Failed {
                code: EXIT_CHECK_FAILED,
                message: format!(
                    "{} warning(s): {}; not ready for hard-real-time loops (--warn-ok to accept)",
                    warned.len(),
                    warned.join(", ")
                ),
            }
            .into())
        }
        Command::Check(args) => check_files::run(args),
        Command::Ps(args) => monitor::ps(args),
        Command::Topics(args) => monitor::topics(args),
        Command::Top(args) => monitor::top(args),
        Command::Up(args) => up::run(args),
        Command::Model(args) => model::run(args),
        Command::Sim(args) => sim::run(args),
        Command::Suite(args) => suite::run(args),
        Command::Vision(cmd) => vision::run(cmd),
        Command::Recording(cmd) => recording::run(cmd),
        Command::Plan(args) => plan::run(args),
        Command::Faults(args) => faults::run(args),
        Command::Process(args) => process::run(args),
        Command::Latency(cmd) => latency::run(cmd),
        Command::Fci(cmd) => fci::run(cmd),
        Command::Ros2(cmd) => ros2::run(cmd),
        Command::Completions { shell } => {
            let mut cmd = <Cli as clap::CommandFactory>::command();
            clap_complete::generate(shell, &mut cmd, "moca", &mut std::io::stdout());
            Ok(())
        }
        Command::DemoRt(args) => demo::run_rt(args),
        Command::DemoSoft(args) => demo::run_soft(args),
    }
}
