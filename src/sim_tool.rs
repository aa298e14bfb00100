//! `moca sim`: the paper's experiment in simulation, into a run directory (report, plots,
//! recording). `--lockstep` runs every task in this process on a virtual clock
//! (deterministic, faster than real time).

use anyhow::{bail, Context as _, Result};
use moca::config::{MocaConfig, DEFAULT_MOCA_CONFIG};
use moca::lockstep::{self, LockstepOptions};
use moca::run_report;
use moca_hal::sim::world::Scenario;
use std::path::PathBuf;

/// The project's scenario of the paper's experiment, built in.
const FOLLOW_ME: &str = include_str!("../config/scenarios/follow_me.toml");

/// Arguments of `moca sim`.
#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// All tasks in one process on a virtual clock, in a fixed order per 1 ms tick.
    #[arg(long)]
    lockstep: bool,
    /// The world (default: config/scenarios/follow_me.toml).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// The controllers' parameters (default: config/moca.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Seed of the randomness (default: the scenario's).
    #[arg(long)]
    seed: Option<u64>,
    /// Simulated seconds (default: the scenario's duration).
    #[arg(long)]
    duration: Option<f64>,
    /// The run's directory: report.md, report.json, paths.svg, signals.svg, recording.bin,
    /// recording.mcap (default: runs/<UTC date-time>/).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Record every this many ms (recording.bin; columns in moca::lockstep::RECORD_COLUMNS).
    #[arg(long, default_value_t = 10)]
    record_every_ms: u64,
}

/// `runs/<UTC date-time>`, e.g. `runs/20261215-013000`.
fn default_run_dir() -> PathBuf {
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

/// Runs `moca sim`.
pub fn run(args: SimArgs) -> Result<()> {
    if !args.lockstep {
        bail!(
            "the multi-process `moca sim` (every task in its own process on the runtime) is not built yet; \
             run `moca sim --lockstep`"
        );
    }
    let scenario = match &args.scenario {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read scenario {}", p.display()))?;
            Scenario::parse(&text).with_context(|| format!("scenario {}", p.display()))?
        }
        None => Scenario::parse(FOLLOW_ME).context("config/scenarios/follow_me.toml")?,
    };
    let config = match &args.config {
        Some(p) => MocaConfig::load(p)?,
        None => MocaConfig::parse(DEFAULT_MOCA_CONFIG).context("config/moca.toml")?,
    };
    let duration_s = args.duration.unwrap_or(scenario.duration);
    if !(duration_s.is_finite() && duration_s > 0.0) {
        bail!("--duration {duration_s}: must be a positive number of seconds");
    }
    if args.record_every_ms == 0 {
        bail!("--record-every-ms 0: must be at least 1");
    }
    let dir = args.out.clone().unwrap_or_else(default_run_dir);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create the run directory {}", dir.display()))?;
    let followme = config.followme;
    let opts = LockstepOptions {
        seed: args.seed.unwrap_or(scenario.seed),
        scenario,
        config,
        duration_s,
        record_every: args.record_every_ms,
        trace_every: TRACE_EVERY,
    };
    let started = std::time::Instant::now();
    let mut bytes = Vec::new();
    let report = lockstep::run(&opts, Some(&mut bytes))?;
    let wall = started.elapsed().as_secs_f64();
    let recording = dir.join("recording.bin");
    std::fs::write(&recording, &bytes).with_context(|| format!("cannot write {}", recording.display()))?;
    let mcap_path = dir.join("recording.mcap");
    let file = std::fs::File::create(&mcap_path).with_context(|| format!("cannot create {}", mcap_path.display()))?;
    moca::mcap_log::write(std::io::BufWriter::new(file), &moca::mcap_log::rows_of(&bytes)?)
        .with_context(|| format!("writing {}", mcap_path.display()))?;
    let kernel = moca_runtime::rt::kernel_release();
    let rt = moca_runtime::rt::kernel_is_preempt_rt();
    let write = |name: &str, text: String| {
        let path = dir.join(name);
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))
    };
    write(
        "report.md",
        run_report::markdown(&report, &opts.scenario, &followme, wall, &kernel, rt),
    )?;
    write("paths.svg", run_report::paths_svg(&report, &opts.scenario))?;
    write("signals.svg", run_report::signals_svg(&report, &followme))?;
    let json = serde_json::json!({ "lockstep_report": report, "wall_s": wall, "kernel": kernel, "preempt_rt": rt });
    write("report.json", format!("{json:#}\n"))?;
    println!(
        "{}: {:.1} s simulated in {:.2} s ({:.0}x real time), seed {}",
        report.scenario,
        report.simulated_s,
        wall,
        report.simulated_s / wall,
        report.seed
    );
    let checks = run_report::checks(&report, &followme, run_report::has_manipulation(&opts.scenario));
    for c in &checks {
        println!(
            "  {:<52} {:>28}  {}",
            c.what,
            c.value,
            if c.ok { "ok" } else { "FAILED" }
        );
    }
    println!("run directory: {}", dir.display());
    Ok(())
}

/// The plots sample the run every this many ticks (20 ms).
const TRACE_EVERY: u64 = 20;
