//! `moca sim`: the paper's experiment in simulation. `--lockstep` runs every task in this
//! process on a virtual clock (deterministic, faster than real time).

use anyhow::{bail, Context as _, Result};
use moca::config::{MocaConfig, DEFAULT_MOCA_CONFIG};
use moca::lockstep::{self, LockstepOptions};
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
    /// Write the recording here (see moca::lockstep::RECORD_COLUMNS).
    #[arg(long)]
    record: Option<PathBuf>,
    /// Record every this many ms.
    #[arg(long, default_value_t = 10)]
    record_every_ms: u64,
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
    let opts = LockstepOptions {
        seed: args.seed.unwrap_or(scenario.seed),
        scenario,
        config,
        duration_s,
        record_every: args.record_every_ms,
    };
    let started = std::time::Instant::now();
    let report = match &args.record {
        Some(path) => {
            let file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
            let mut w = std::io::BufWriter::new(file);
            let r = lockstep::run(&opts, Some(&mut w))?;
            std::io::Write::flush(&mut w).with_context(|| format!("writing {}", path.display()))?;
            r
        }
        None => lockstep::run(&opts, None)?,
    };
    let wall = started.elapsed().as_secs_f64();
    println!(
        "{}: {:.1} s simulated in {:.2} s ({:.0}x real time), seed {}; base travelled {:.2} m, {} collision(s) \
         ({:.2} s), partner at step {}, max push {:.1} N, {} law failure(s), {} safety fault(s); vision: {} \
         estimates, partner tracked in {}, {} identity switch(es), neck error median {:.3} m, p95 {:.3} m",
        report.scenario,
        report.simulated_s,
        wall,
        report.simulated_s / wall,
        report.seed,
        report.base_travel_m,
        report.collisions,
        report.collision_s,
        report.partner_step,
        report.max_push_n,
        report.law_failures,
        report.safety_faults,
        report.vision_estimates,
        report.partner_tracked,
        report.partner_switches,
        report.neck_error_m[0],
        report.neck_error_m[1]
    );
    println!("{}", serde_json::json!({ "lockstep_report": report, "wall_s": wall }));
    Ok(())
}
