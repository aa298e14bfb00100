//! `moca plan`: the base planner on a scenario's map, so that a user can debug it on their
//! own world: the path's poses, its length, the smallest footprint clearance, the planning
//! time and the result code.

use anyhow::{bail, Context as _, Result};
use moca::planner::scenario_costmap;
use moca_hal::sim::world::Scenario;
use moca_tasks::planning::planner::{PlanResult, Planner, PlannerConfig};
use serde_json::json;
use std::path::PathBuf;

/// Arguments of `moca plan`.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// The scenario whose obstacles make the map (default: config/scenarios/follow_me.toml).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Start pose "x,y,yaw" (m, m, rad).
    #[arg(long, allow_hyphen_values = true)]
    from: String,
    /// Goal pose "x,y,yaw".
    #[arg(long, allow_hyphen_values = true)]
    to: String,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

fn pose(flag: &str, text: &str) -> Result<[f64; 3]> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .with_context(|| format!("--{flag}: `{s}` is not a number"))
        })
        .collect::<Result<_>>()?;
    match v.as_slice() {
        [x, y, yaw] if v.iter().all(|c| c.is_finite()) => Ok([*x, *y, *yaw]),
        [_, _, _] => bail!("--{flag}: every value must be finite"),
        _ => bail!("--{flag}: {} values given, a pose is x,y,yaw", v.len()),
    }
}

/// Runs `moca plan`.
pub fn run(args: PlanArgs) -> Result<()> {
    let scenario = match &args.scenario {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read scenario {}", p.display()))?;
            Scenario::parse(&text).with_context(|| format!("scenario {}", p.display()))?
        }
        None => Scenario::parse(include_str!("../config/scenarios/follow_me.toml")).context("follow_me.toml")?,
    };
    let (start, goal) = (pose("from", &args.from)?, pose("to", &args.to)?);
    // The map: the obstacles' extent, the start and the goal, with a 3 m margin.
    let map = scenario_costmap(&scenario, &[[start[0], start[1]], [goal[0], goal[1]]])?;
    let mut planner = Planner::new(PlannerConfig::default(), &map);
    let mut path = Vec::new();
    let t0 = std::time::Instant::now();
    let result = planner.plan(&map, start, goal, &mut path);
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    let (length, clearance, expansions) = match result {
        PlanResult::Found {
            length,
            min_clearance,
            expansions,
        } => (Some(length), Some(min_clearance), Some(expansions)),
        PlanResult::BudgetExhausted { expansions } => (None, None, Some(expansions)),
        _ => (None, None, None),
    };
    if args.json {
        println!(
            "{}",
            json!({
                "scenario": scenario.name,
                "result": result.code(),
                "planning_ms": ms,
                "length_m": length,
                "min_clearance_m": clearance,
                "expansions": expansions,
                "path": path,
            })
        );
    } else {
        println!("{}: {} in {ms:.2} ms", scenario.name, result.code());
        if let (Some(l), Some(c)) = (length, clearance) {
            println!(
                "length {l:.2} m, smallest footprint clearance {c:.3} m, {} poses",
                path.len()
            );
            for p in &path {
                println!("  {:8.3} {:8.3} {:7.3}", p[0], p[1], p[2]);
            }
        }
    }
    if !matches!(result, PlanResult::Found { .. }) {
        std::process::exit(3);
    }
    Ok(())
}
