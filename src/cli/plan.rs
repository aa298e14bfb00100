//! `moca plan`: the base planner, as the robot's config sets it up, on a scenario's map or a
//! ROS `map_server` map, so that a user can debug it on their own world: the path's poses, its
//! length, the smallest footprint clearance, the planning time and the result code.

use anyhow::{bail, Context as _, Result};
use moca::config::MocaConfig;
use moca::nodes::map::scenario_boxes;
use moca_tasks::planning::planner::{PlanResult, Planner};
use moca_tasks::planning::task::known_map;
use serde_json::json;
use std::path::PathBuf;

/// Arguments of `moca plan`.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// The scenario whose obstacles make the map (default: config/scenarios/follow_me.toml).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// The robot's config: its planner and costmap (default: config/moca.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// A ROS map_server map (its YAML; the image beside it) to plan on instead of a
    /// scenario's obstacles: its occupied cells are the obstacles.
    #[arg(long, conflicts_with = "scenario")]
    map: Option<PathBuf>,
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
    let scenario = super::sim::load_scenario(args.scenario.as_deref())?;
    let config = match &args.config {
        Some(p) => MocaConfig::load(p)?,
        None => MocaConfig::builtin()?,
    };
    let (start, goal) = (pose("from", &args.from)?, pose("to", &args.to)?);
    // The map: the obstacles' extent, the start and the goal, with the config's margin.
    let p = &config.planning;
    let points = [[start[0], start[1]], [goal[0], goal[1]]];
    let boxes = match &args.map {
        Some(yaml) => moca::nodes::map::KnownMap::load(yaml)?.boxes,
        None => scenario_boxes(&scenario),
    };
    let map = known_map(p.costmap, &boxes, &points, p.map_margin)?;
    let name = args
        .map
        .as_ref()
        .map_or(scenario.name.clone(), |m| m.display().to_string());
    let mut planner = Planner::new(p.planner, &map);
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
                "scenario": name,
                "result": result.code(),
                "planning_ms": ms,
                "length_m": length,
                "min_clearance_m": clearance,
                "expansions": expansions,
                "path": path,
            })
        );
    } else {
        println!("{name}: {} in {ms:.2} ms", result.code());
        if let (Some(l), Some(c)) = (length, clearance) {
            let clearance = if c >= moca_tasks::planning::exact::REACH && c.is_finite() {
                format!("smallest footprint clearance at least {c:.3} m")
            } else if c.is_finite() {
                format!("smallest footprint clearance {c:.3} m")
            } else {
                "no obstacle on the map".to_string()
            };
            println!("length {l:.2} m, {clearance}, {} poses", path.len());
            for p in &path {
                println!("  {:8.3} {:8.3} {:7.3}", p[0], p[1], p[2]);
            }
        }
    }
    if !matches!(result, PlanResult::Found { .. }) {
        return Err(super::Failed {
            code: super::EXIT_NO_PATH,
            message: format!("no path: {}", result.code()),
        }
        .into());
    }
    Ok(())
}
