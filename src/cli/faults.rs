//! `moca faults`: the fault-injection suite on the processes. Each robot node's process is
//! killed, then frozen, in turn, in the middle of the paper's experiment (`moca sim --fault`,
//! soft processes restarted on failure), and what followed is measured from the run's
//! recording and report: when the base was at rest after the fault and after the node's
//! outputs went stale (the limit their readers declare); the arm's fastest joint and its
//! position against the Panda's limits; what the report and the exit code say; whether the
//! recording has every row of the run. It prints a table, writes it with the figures as JSON,
//! and exits non-zero when a bound is missed.

use anyhow::{bail, Context as _, Result};
use moca::config::MocaConfig;
use moca::graph;
use moca_hal::sim::base::{BasePlant, BasePlantConfig};
use moca_hal::sim::link;
use moca_hal::sim::world::Scenario;
use moca_report::record::RECORD_COLUMNS;
use serde::Serialize;
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// A base slower than this is at rest (m/s, and rad/s for its yaw).
const AT_REST: f64 = 0.01;
/// ... for at least this long (s).
const REST_HOLD_S: f64 = 0.2;
/// The bound on an actuator's death: the base's drive told to stop this long after it (s); the
/// bound on its rest adds the time the drive itself takes to stop (see [`drive_stop_s`]).
const ACTUATOR_BOUND_S: f64 = 0.1;
/// The bound on a lost input (the partner, the plan, the machine's state): the base at rest this
/// long after the input went stale (s).
const LOST_INPUT_BOUND_S: f64 = 0.3;
/// The largest gap between two rows of the recording that is not a loss (s): ten of the
/// recorder's 10 ms periods.
const LARGEST_GAP_S: f64 = 0.1;

/// A fault of the suite.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// SIGKILL.
    Kill,
    /// SIGSTOP, then SIGCONT.
    Freeze,
}

impl Kind {
    /// Its name, as the suite's table and directories give it.
    fn name(self) -> &'static str {
        match self {
            Kind::Kill => "kill",
            Kind::Freeze => "freeze",
        }
    }
}

/// Arguments of `moca faults`.
#[derive(Debug, clap::Args)]
pub struct FaultsArgs {
    /// The nodes whose processes get the faults, in turn.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "arm,base,followme,localization,planner,vision"
    )]
    nodes: Vec<String>,
    /// The faults each gets.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "kill,freeze")]
    kinds: Vec<Kind>,
    /// When (simulated s): in seed 1 of the paper's scenario the robot follows its partner in
    /// visual guidance from 0.3 s to 10.5 s, the base at 0.3-0.4 m/s from 2 s on.
    #[arg(long, default_value_t = 6.0)]
    at: f64,
    /// How long a freeze lasts (s).
    #[arg(long, default_value_t = 2.0)]
    freeze: f64,
    /// Simulated seconds after the fault.
    #[arg(long, default_value_t = 4.0)]
    after: f64,
    /// Seed of the world's randomness.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The world (default: the paper's experiment).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// The robot's config (default: config/moca.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// The runs' directories and faults.md, faults.json (default: runs/faults-<UTC date-time>/).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run every process at SCHED_OTHER.
    #[arg(long)]
    no_rt: bool,
}

/// What one fault did.
#[derive(Debug, Clone, Serialize)]
struct Outcome {
    node: String,
    kind: Kind,
    /// When it was injected (simulated s).
    injected_at_s: f64,
    /// When the node's readers saw its outputs go stale, by their declared limit (s after the
    /// fault).
    stale_after_s: f64,
    /// The base's speed when it was injected (m/s).
    base_speed: f64,
    /// When the base was at rest, s after the fault (none: not within the run).
    rest_after_s: Option<f64>,
    /// The bound on `rest_after_s` (s after the fault).
    rest_bound_s: f64,
    /// The fastest joint speed over its limit, over the whole run.
    fastest_joint: f64,
    /// A joint went past a position limit.
    past_position_limit: bool,
    /// The exit code of `moca sim`.
    exit_code: i32,
    /// What the report says of the node's process.
    reported: String,
    /// The report and the exit code tell what happened.
    told: bool,
    /// The largest gap between two rows of the recording (s).
    largest_gap_s: f64,
    /// The recording reaches the report's end.
    recording_whole: bool,
    /// The run's directory.
    dir: PathBuf,
}

impl Outcome {
    fn rest_ok(&self) -> bool {
        self.rest_after_s.is_some_and(|t| t <= self.rest_bound_s)
    }

    fn arm_ok(&self) -> bool {
        self.fastest_joint <= 1.0 && !self.past_position_limit
    }

    fn recording_ok(&self) -> bool {
        self.recording_whole && self.largest_gap_s <= LARGEST_GAP_S
    }

    fn ok(&self) -> bool {
        self.rest_ok() && self.arm_ok() && self.told && self.recording_ok()
    }
}

/// The staleness limit of what `node`'s readers lose when it stops (s): for an actuator's node,
/// its device's command; else the output the robot's reaction hangs on.
fn stale_limit_s(node: &str) -> Result<f64> {
    let ns = match node {
        n if n == graph::ARM.name => graph::BASE_TORQUE.stale_ns().max(link::ARM_TORQUE.stale_ns()),
        n if n == graph::BASE.name => link::BASE_TWIST.stale_ns(),
        n if n == graph::VISION.name => graph::HUMAN.stale_ns(),
        n if n == graph::LOCALIZATION.name => graph::LOCALIZED.stale_ns(),
        n if n == graph::PLANNER.name => graph::PLANNER_STATUS.stale_ns(),
        n if n == graph::FOLLOWME.name => graph::FOLLOWME_STATE.stale_ns(),
        n => bail!("`{n}`: faults go to the robot's nodes (arm, base, followme, localization, planner, vision)"),
    };
    Ok(ns as f64 * 1e-9)
}

/// The time the base's drive takes to come to rest from planar speed `speed` once told to
/// stop (s): the scenario's own base plant (its lag and deceleration limit) run from that
/// speed on a zero command, to below [`AT_REST`].
fn drive_stop_s(base: &BasePlantConfig, speed: f64) -> f64 {
    const DT: f64 = 1e-3;
    let mut plant = BasePlant::new(*base, 0);
    // Up to speed: the command held until the drive follows it.
    for _ in 0..5000 {
        let _ = plant.command(&[speed, 0.0, 0.0]);
        plant.step(DT, &[], &[]);
    }
    let mut t = 0.0;
    while plant.twist()[0].hypot(plant.twist()[1]) >= AT_REST && t < 10.0 {
        let _ = plant.command(&[0.0; 3]);
        plant.step(DT, &[], &[]);
        t += DT;
    }
    t
}

/// An actuator's node: its death leaves a device without commands.
fn is_actuator(node: &str) -> bool {
    node == graph::ARM.name || node == graph::BASE.name
}

type Row = [f64; RECORD_COLUMNS.len()];

fn col(name: &str) -> usize {
    RECORD_COLUMNS
        .iter()
        .position(|c| *c == name)
        .unwrap_or_else(|| panic!("no column {name}"))
}

/// The base's planar speed and yaw rate between two rows.
fn base_motion(prev: &Row, r: &Row) -> (f64, f64) {
    let dt = r[0] - prev[0];
    if dt <= 0.0 {
        return (0.0, 0.0);
    }
    let (x, y, yaw) = (col("base_x"), col("base_y"), col("base_yaw"));
    let dyaw = (r[yaw] - prev[yaw] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    ((r[x] - prev[x]).hypot(r[y] - prev[y]) / dt, dyaw.abs() / dt)
}

/// The first time from `from` on at which the base is at rest and stays so for
/// [`REST_HOLD_S`] (or to the recording's end).
fn rest_from(rows: &[Row], from: f64) -> Option<f64> {
    let still: Vec<(f64, bool)> = rows
        .windows(2)
        .filter(|w| w[1][0] >= from)
        .map(|w| {
            let (v, yaw_rate) = base_motion(&w[0], &w[1]);
            (w[1][0], v < AT_REST && yaw_rate < AT_REST)
        })
        .collect();
    (0..still.len())
        .find(|&i| {
            let t = still[i].0;
            still[i..]
                .iter()
                .take_while(|(u, _)| *u <= t + REST_HOLD_S)
                .all(|(_, s)| *s)
        })
        .map(|i| still[i].0)
}

/// Runs one fault and measures what followed.
fn run_one(
    args: &FaultsArgs,
    cfg: &MocaConfig,
    scenario: &Scenario,
    node: &str,
    kind: Kind,
    dir: &Path,
) -> Result<Outcome> {
    let fault = match kind {
        Kind::Kill => format!("{node}@{}", args.at),
        Kind::Freeze => format!("{node}@{}+{}", args.at, args.freeze),
    };
    let mut cmd = Command::new(std::env::current_exe().context("cannot find the moca executable")?);
    cmd.args(["sim", "--seed", &args.seed.to_string()])
        .args(["--duration", &(args.at + args.after).to_string()])
        .args(["--fault", &fault, "--restart", "on-failure"])
        .args([
            "--instance",
            &format!("faults{}{node}{}", std::process::id(), kind.name()),
        ])
        .arg("--out")
        .arg(dir);
    for (flag, v) in [("--scenario", &args.scenario), ("--config", &args.config)] {
        if let Some(p) = v {
            cmd.arg(flag).arg(p);
        }
    }
    if args.no_rt {
        cmd.arg("--no-rt");
    }
    let log = std::fs::File::create(dir.with_extension("log")).context("the run's log")?;
    let status = cmd
        .stdout(Stdio::from(log.try_clone()?))
        .stderr(Stdio::from(log))
        .status()
        .context("running moca sim")?;
    let exit_code = status.code().unwrap_or(-1);
    let report: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("report.json"))
            .with_context(|| format!("{}: the run wrote no report (see {}.log)", dir.display(), dir.display()))?,
    )?;
    let run = &report["run_report"];
    let injected_at_s = run["faults"][0]["injected_at_s"]
        .as_f64()
        .with_context(|| format!("{}: the fault was never injected", dir.display()))?;
    let bytes = std::fs::read(dir.join("recording.bin"))?;
    let rows = moca_report::mcap::rows_of(&bytes)?;
    let stale_after_s = stale_limit_s(node)?;
    let base_speed = rows
        .windows(2)
        .find(|w| w[1][0] >= injected_at_s)
        .map_or(0.0, |w| base_motion(&w[0], &w[1]).0);
    let rest_after_s = rest_from(&rows, injected_at_s).map(|t| (t - injected_at_s).max(0.0));
    let rest_bound_s = if is_actuator(node) {
        ACTUATOR_BOUND_S + drive_stop_s(&scenario.base, base_speed)
    } else {
        stale_after_s + LOST_INPUT_BOUND_S
    };
    let limits = &cfg.arm.safety;
    let (q0, dq0) = (col("q1"), col("dq1"));
    let mut fastest_joint = 0.0f64;
    let mut past_position_limit = false;
    for r in &rows {
        for j in 0..7 {
            fastest_joint = fastest_joint.max(r[dq0 + j].abs() / limits.dq_max[j]);
            past_position_limit |= r[q0 + j] < limits.q_min[j] || r[q0 + j] > limits.q_max[j];
        }
    }
    let process = run["processes"]
        .as_array()
        .and_then(|ps| ps.iter().find(|p| p["name"] == node))
        .cloned()
        .unwrap_or(Value::Null);
    let exits = process["exits"].as_array().cloned().unwrap_or_default();
    // The processes ran to the end: the run exited 0, or 2 when a check of the experiment
    // failed (a walker may walk into the robot at rest); 1 is a process that failed.
    let ran_on = exit_code == 0 || exit_code == super::EXIT_CHECK_FAILED;
    let killed_exit = exits.iter().find(|e| e["signal"] == libc::SIGKILL);
    let (reported, told) = match kind {
        Kind::Kill => match killed_exit {
            None => ("no SIGKILL in its exits".to_string(), false),
            Some(e) if e["restarted"] == true => (
                format!("killed at {:.1} s, restarted", e["at_s"].as_f64().unwrap_or(f64::NAN)),
                // Brought back by its restart policy: the run may end well.
                ran_on || is_actuator(node),
            ),
            Some(e) => (
                format!("killed at {:.1} s", e["at_s"].as_f64().unwrap_or(f64::NAN)),
                exit_code == super::EXIT_ERROR,
            ),
        },
        Kind::Freeze => (
            if exits.iter().all(|e| e["code"] == 0) {
                "ran on".to_string()
            } else {
                format!("{} exit(s)", exits.len())
            },
            ran_on && exits.iter().all(|e| e["code"] == 0),
        ),
    };
    let largest_gap_s = rows.windows(2).map(|w| w[1][0] - w[0][0]).fold(0.0, f64::max);
    let simulated_s = run["simulated_s"].as_f64().unwrap_or(0.0);
    let recording_whole = rows.last().is_some_and(|r| (r[0] - simulated_s).abs() <= 0.02);
    Ok(Outcome {
        node: node.to_string(),
        kind,
        injected_at_s,
        stale_after_s,
        base_speed,
        rest_after_s,
        rest_bound_s,
        fastest_joint,
        past_position_limit,
        exit_code,
        reported,
        told,
        largest_gap_s,
        recording_whole,
        dir: dir.to_path_buf(),
    })
}

/// The suite's table (Markdown).
fn table(outcomes: &[Outcome], args: &FaultsArgs) -> String {
    let mut s = format!(
        "Faults at {:.1} s of simulated time (seed {}), freezes of {:.1} s, {:.1} s simulated after; \
         at rest: below {AT_REST} m/s and rad/s for {REST_HOLD_S} s; bounds: {ACTUATOR_BOUND_S} s \
         after an actuator's death plus the time the base's drive takes to stop from its speed \
         (its lag and deceleration limit), {LOST_INPUT_BOUND_S} s after an input went stale.\n\n\
         | node | fault | stale after | base speed | base at rest after | bound | fastest joint / limit | \
         exit | report | recording (largest gap) | |\n\
         | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
        args.at, args.seed, args.freeze, args.after
    );
    for o in outcomes {
        let _ = writeln!(
            s,
            "| {} | {} | {:.3} s | {:.2} m/s | {} | {:.3} s {} | {:.2}{} {} | {} | {} {} | {} ({:.3} s) {} | {} |",
            o.node,
            match o.kind {
                Kind::Kill => "killed".to_string(),
                Kind::Freeze => format!("frozen {:.1} s", args.freeze),
            },
            o.stale_after_s,
            o.base_speed,
            o.rest_after_s
                .map_or("not at rest".to_string(), |t| format!("{t:.3} s")),
            o.rest_bound_s,
            if o.rest_ok() { "ok" } else { "MISSED" },
            o.fastest_joint,
            if o.past_position_limit {
                ", past a position limit"
            } else {
                ""
            },
            if o.arm_ok() { "ok" } else { "MISSED" },
            o.exit_code,
            o.reported,
            if o.told { "ok" } else { "MISSED" },
            if o.recording_whole { "whole" } else { "cut short" },
            o.largest_gap_s,
            if o.recording_ok() { "ok" } else { "MISSED" },
            if o.ok() { "ok" } else { "FAILED" },
        );
    }
    s
}

/// Runs the suite.
pub fn run(args: FaultsArgs) -> Result<()> {
    if !(args.at.is_finite() && args.at > 0.0 && args.after.is_finite() && args.after > 0.0) {
        bail!("--at and --after must be positive seconds");
    }
    if !(args.freeze.is_finite() && args.freeze > 0.0 && args.freeze < args.after) {
        bail!(
            "--freeze {} must be positive and shorter than --after {}",
            args.freeze,
            args.after
        );
    }
    for n in &args.nodes {
        stale_limit_s(n)?;
    }
    let scenario = super::sim::load_scenario(args.scenario.as_deref())?;
    let cfg = match &args.config {
        Some(p) => MocaConfig::load(p)?,
        None => MocaConfig::builtin()?,
    };
    let out = args.out.clone().unwrap_or_else(|| {
        let dated = super::sim::default_run_dir();
        let name = dated
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        dated.with_file_name(format!("faults-{name}"))
    });
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut outcomes = Vec::new();
    for node in &args.nodes {
        for kind in &args.kinds {
            let dir = out.join(format!("{node}-{}", kind.name()));
            eprintln!("{node} {} at {} s: {}", kind.name(), args.at, dir.display());
            let o = run_one(&args, &cfg, &scenario, node, *kind, &dir)?;
            eprintln!(
                "  base at rest after {}, fastest joint {:.2} of its limit, exit {}: {}",
                o.rest_after_s.map_or("-".to_string(), |t| format!("{t:.3} s")),
                o.fastest_joint,
                o.exit_code,
                if o.ok() { "ok" } else { "FAILED" }
            );
            outcomes.push(o);
        }
    }
    let t = table(&outcomes, &args);
    print!("{t}");
    std::fs::write(out.join("faults.md"), &t)?;
    std::fs::write(out.join("faults.json"), serde_json::to_string_pretty(&outcomes)?)?;
    let failed = outcomes.iter().filter(|o| !o.ok()).count();
    if failed > 0 {
        return Err(super::Failed {
            code: super::EXIT_CHECK_FAILED,
            message: format!(
                "{failed} of {} faults missed a bound (see {})",
                outcomes.len(),
                out.display()
            ),
        }
        .into());
    }
    Ok(())
}
