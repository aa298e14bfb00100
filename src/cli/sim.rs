//! `moca sim`: the paper's experiment in simulation, into a run directory (report, plots,
//! recording). Without `--lockstep` every node of the graph runs in its own process under the
//! supervisor (`moca::exec::processes`); `--lockstep` runs them in this process on a virtual
//! clock (`moca::exec::lockstep`: deterministic, faster than real time).

use anyhow::{bail, Context as _, Result};
use moca::config::MocaConfig;
use moca::exec::lockstep::{self, LockstepOptions};
use moca::exec::{processes, Run};
use moca_hal::sim::world::Scenario;
use moca_report::document as run_report;
use moca_runtime::supervisor::RestartPolicy;
use std::path::{Path, PathBuf};

/// The project's scenario of the paper's experiment, built in.
const FOLLOW_ME: &str = include_str!("../../config/scenarios/follow_me.toml");

/// The world, the robot and the parameters of a run, as `moca sim` and `moca process` take
/// them.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// The world (default: config/scenarios/follow_me.toml).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// The map the robot knows: a ROS map_server map (its YAML; the image beside it) whose
    /// occupied cells are the obstacles the planner and the localization know (default: the
    /// scenario's obstacles). The world stays the scenario's.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// The robot's config (default: config/moca.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seed of the world's randomness (default: the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulated seconds (default: the scenario's duration).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Devices on other backends than the config's, e.g. `arm=replay,base=sim`.
    #[arg(long)]
    pub devices: Option<String>,
    /// The arm's recording for `arm=replay` (CSV: t, q1..q7, dq1..dq7[, tau_ext1..7]).
    #[arg(long)]
    pub arm_replay: Option<PathBuf>,
}

impl RunArgs {
    /// Loads the scenario and the config (the built-in ones when not given), applies the
    /// devices, and checks the duration.
    pub fn load(&self) -> Result<Run> {
        let scenario = load_scenario(self.scenario.as_deref())?;
        let mut config = match &self.config {
            Some(p) => MocaConfig::load(p)?,
            None => MocaConfig::builtin()?,
        };
        if let Some(p) = &self.arm_replay {
            config.devices.replay.arm = Some(p.clone());
        }
        if let Some(d) = &self.devices {
            config.devices.apply(d)?;
        } else {
            config.devices.validate()?;
        }
        if let Some(map) = &self.map {
            // A map that does not read fails here, before any node starts on it.
            moca::nodes::map::KnownMap::load(map)?;
        }
        let duration_s = self.duration.unwrap_or(scenario.duration);
        if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= 86_400.0) {
            bail!("--duration {duration_s}: must be a positive number of seconds, at most a day (86400)");
        }
        Ok(Run {
            seed: self.seed.unwrap_or(scenario.seed),
            scenario,
            map: self.map.clone(),
            config,
            duration_s,
        })
    }

    /// The arguments that give a node's process this run.
    pub fn node_args(&self, run: &Run) -> Vec<String> {
        processes::node_args(
            self.scenario.as_deref(),
            self.map.as_deref(),
            self.config.as_deref(),
            self.devices.as_deref(),
            self.arm_replay.as_deref(),
            run.seed,
            run.duration_s,
        )
    }
}

/// Arguments of `moca sim`.
#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// All tasks in one process on a virtual clock, in a fixed order per 1 ms tick.
    #[arg(long)]
    lockstep: bool,
    /// Kill a node at a simulated time, NODE@SECONDS (e.g. vision@60), or freeze it,
    /// NODE@SECONDS+SECONDS (e.g. planner@60+5). In the processes, SIGKILL to the node's
    /// process, or SIGSTOP and SIGCONT. Repeatable.
    #[arg(long = "fault", value_name = "NODE@S[+S]")]
    faults: Vec<moca::exec::fault::Fault>,
    #[command(flatten)]
    run: RunArgs,
    /// The run's directory: report.md, report.json, paths.svg, signals.svg, recording.bin,
    /// recording.mcap (default: runs/<UTC date-time>/).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Record every this many ms (recording.bin; columns in moca::run_record::RECORD_COLUMNS).
    #[arg(long, default_value_t = 10)]
    record_every_ms: u64,
    /// The instance name of the processes' topics (default: sim<pid>).
    #[arg(long)]
    instance: Option<String>,
    /// Run every process at SCHED_OTHER (default: the placement of the config's `[realtime]`,
    /// where permitted).
    #[arg(long)]
    no_rt: bool,
    /// What the supervisor does when a soft process (vision, follow-me, planner) fails:
    /// `never` (the run ends, failed) or `on-failure` (started again after 0.5 s, up to 3
    /// times; the run fails only if it stays down).
    #[arg(long, value_enum, default_value = "never", conflicts_with = "lockstep")]
    restart: Restart,
}

/// `--restart`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Restart {
    Never,
    OnFailure,
}

/// `runs/<UTC date-time>`, e.g. `runs/20261215-013000`.
pub(super) fn default_run_dir() -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rest) = ((secs / 86_400) as i64, secs % 86_400);
    // Howard Hinnant's civil-from-days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    PathBuf::from(format!(
        "runs/{year:04}{month:02}{day:02}-{:02}{:02}{:02}",
        rest / 3600,
        rest / 60 % 60,
        rest % 60
    ))
}

/// The scenario in `path`, or the built-in follow-me scenario.
pub fn load_scenario(path: Option<&Path>) -> Result<Scenario> {
    match path {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read scenario {}", p.display()))?;
            Scenario::parse(&text).with_context(|| format!("scenario {}", p.display()))
        }
        None => Scenario::parse(FOLLOW_ME).context("config/scenarios/follow_me.toml"),
    }
}

/// Runs `moca sim`.
pub fn run(args: SimArgs) -> Result<()> {
    let run = args.run.load()?;
    if args.record_every_ms == 0 {
        bail!("--record-every-ms 0: must be at least 1");
    }
    let dir = args.out.clone().unwrap_or_else(default_run_dir);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create the run directory {}", dir.display()))?;
    let followme = run.config.followme;
    let scenario = run.scenario.clone();
    let duration_s = run.duration_s;
    let started = std::time::Instant::now();
    let epoch_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let config = run.config.clone();
    let mut bytes = Vec::new();
    let recording = dir.join("recording.bin");
    let (report, ended) = if args.lockstep {
        let opts = LockstepOptions {
            run,
            record_every: args.record_every_ms,
            trace_every: TRACE_EVERY,
            faults: args.faults.clone(),
            progress: true,
        };
        (lockstep::run(&opts, Some(&mut bytes))?, processes::Ended::Completed)
    } else {
        processes::run(
            &processes::Options {
                node_args: args.run.node_args(&run),
                run: &run,
                instance: args.instance.clone(),
                realtime: !args.no_rt,
                record_every_ms: args.record_every_ms,
                trace_every_ms: TRACE_EVERY,
                restart: match args.restart {
                    Restart::Never => RestartPolicy::Never,
                    Restart::OnFailure => RestartPolicy::OnFailure,
                },
                stream_to: Some(&recording),
                faults: &args.faults,
            },
            &mut bytes,
        )?
    };
    let wall = started.elapsed().as_secs_f64();
    // Whole, whatever the stream managed while the processes ran.
    std::fs::write(&recording, &bytes).with_context(|| format!("cannot write {}", recording.display()))?;
    let kernel = moca_runtime::rt::kernel_release();
    let mcap_path = dir.join("recording.mcap");
    let file = std::fs::File::create(&mcap_path).with_context(|| format!("cannot create {}", mcap_path.display()))?;
    let texts = [
        ("scenario", &args.run.scenario, FOLLOW_ME),
        ("config", &args.run.config, moca::config::DEFAULT_MOCA_CONFIG),
    ];
    let mut metadata = std::collections::BTreeMap::from([
        ("scenario".to_string(), report.scenario.clone()),
        ("seed".to_string(), report.seed.to_string()),
        ("moca".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ("kernel".to_string(), kernel.clone()),
        (
            "executor".to_string(),
            if args.lockstep { "lockstep" } else { "processes" }.to_string(),
        ),
    ]);
    for (key, path, builtin) in texts {
        let text = match path {
            Some(p) => std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?,
            None => builtin.to_string(),
        };
        metadata.insert(format!("{key}.toml"), text);
    }
    let arm = moca_model::Model::from_urdf_str(moca_model::config::PANDA_URDF)?;
    let base = moca_model::config::MobileBaseConfig::parse(moca_model::config::DEFAULT_MOBILE_BASE)?;
    let costmap = moca::nodes::map::KnownMap::of_run(&scenario, args.run.map.as_deref())
        .ok()
        .and_then(|m| m.costmap(&config, &scenario).ok());
    let se3 = moca_model::spatial::Se3::from_xyz_rpy;
    let laser = config.laser.mount;
    let ctx = moca_report::mcap::SceneContext {
        scenario: &scenario,
        followme: &followme,
        arm: &arm,
        arm_mount: se3(base.mount.xyz, base.mount.rpy),
        camera_mount: se3(config.camera.mount_xyz, config.camera.mount_rpy),
        laser_mount: se3([laser[0], laser[1], 0.3], [0.0, 0.0, laser[2]]),
        footprint: scenario.base.footprint,
        costmap: costmap.as_ref(),
        epoch_ns,
        metadata,
    };
    moca_report::mcap::write(
        std::io::BufWriter::new(file),
        &moca_report::mcap::rows_of(&bytes)?,
        &report.scene,
        &ctx,
    )
    .with_context(|| format!("writing {}", mcap_path.display()))?;
    let rt = moca_runtime::rt::kernel_is_preempt_rt();
    let write = |name: &str, text: String| {
        let path = dir.join(name);
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))
    };
    write(
        "report.md",
        run_report::markdown(&report, &scenario, &followme, wall, &kernel, rt),
    )?;
    write("paths.svg", run_report::paths_svg(&report, &scenario))?;
    write("signals.svg", run_report::signals_svg(&report, &followme, &scenario))?;
    let checks = run_report::checks(&report, &followme, &scenario);
    let verdicts: Vec<serde_json::Value> = checks
        .iter()
        .map(|c| serde_json::json!({ "what": c.what, "value": c.value, "target": c.target, "verdict": c.verdict.label() }))
        .collect();
    let json = serde_json::json!({
        "run_report": report,
        "checks": verdicts,
        "wall_s": wall,
        "kernel": kernel,
        "preempt_rt": rt,
    });
    write("report.json", format!("{json:#}\n"))?;
    println!(
        "{}: {:.1} s simulated in {:.2} s ({:.1}x real time), seed {}, {}",
        report.scenario,
        report.simulated_s,
        wall,
        report.simulated_s / wall,
        report.seed,
        if args.lockstep { "lockstep" } else { "multi-process" }
    );
    for c in &checks {
        println!("  {:<52} {:>28}  {}", c.what, c.value, c.verdict.label());
    }
    for l in &report.loops {
        println!(
            "  loop {:<10} {:>5} Hz  wake-up p99 {:>8.1} us  max {:>8.1} us  overruns {} of {}",
            l.name,
            l.rate_hz,
            l.wakeup.p99 as f64 / 1e3,
            l.wakeup.max as f64 / 1e3,
            l.overruns,
            l.cycles
        );
    }
    println!("run directory: {}", dir.display());
    let why = match ended {
        processes::Ended::Completed => {
            let failed: Vec<&str> = checks
                .iter()
                .filter(|c| c.verdict == run_report::Verdict::Failed)
                .map(|c| c.what)
                .collect();
            if failed.is_empty() {
                return Ok(());
            }
            return Err(super::Failed {
                code: super::EXIT_CHECK_FAILED,
                message: format!(
                    "{} of {} checks failed: {}; see {}",
                    failed.len(),
                    checks.len(),
                    failed.join(", "),
                    dir.join("report.md").display()
                ),
            }
            .into());
        }
        processes::Ended::Stopped => "a stop was requested".to_owned(),
        processes::Ended::Failed(names) => format!("the {} process failed (see above)", names.join(", ")),
    };
    bail!(
        "the run stopped after {:.1} of {:.1} simulated seconds: {why}; the run directory has what was \
         recorded",
        report.simulated_s,
        duration_s
    )
}

/// The plots sample the run every this many ticks (20 ms).
const TRACE_EVERY: u64 = 20;
