//! The two executors of the one graph (`crate::graph`), on the same nodes (`crate::nodes`):
//!
//! - [`lockstep`]: every node in this process on the in-memory bus and a virtual clock, in the
//!   graph's order per 1 ms tick: deterministic, faster than real time;
//! - [`process`]: one node in its process on iceoryx2, on its real-time loop (paced by the
//!   clock or by its device); [`processes`] starts them all under the supervisor and records
//!   the run.
//!
//! [`recorder`] is how both see a run; [`fault`] is what can be injected into one;
//! [`progress`] how a run shows how far it is.

pub mod fault;
pub mod lockstep;
pub mod process;
pub mod processes;
pub mod progress;
pub mod recorder;

use crate::config::MocaConfig;
use crate::graph::{self, NodeSpec};
use crate::nodes::arm::{ArmEdge, ArmNode};
use crate::nodes::base::{BaseEdge, BaseNode};
use crate::nodes::devices::{Devices, ExecutorClock};
use crate::nodes::followme::{FollowMeEdge, FollowMeNode};
use crate::nodes::localization::{LocalizationEdge, LocalizationNode};
use crate::nodes::map::KnownMap;
use crate::nodes::planner::{PlannerEdge, PlannerNode};
use crate::nodes::vision::{VisionEdge, VisionNode};
use crate::nodes::world::{WorldEdge, WorldNode};
use crate::nodes::{Cycle, Running};
use anyhow::{Context as _, Result};
use moca_hal::sim::world::Scenario;
use moca_runtime::port::{Bus, LatestRead};
use std::path::PathBuf;

/// What a run is: the world, the robot's config and map, the seed, how long.
#[derive(Debug, Clone)]
pub struct Run {
    /// The world.
    pub scenario: Scenario,
    /// The map the robot knows, a `map_server` YAML (none: the scenario's obstacles).
    pub map: Option<PathBuf>,
    /// The robot's config.
    pub config: MocaConfig,
    /// Seed of the world's randomness.
    pub seed: u64,
    /// Simulated seconds.
    pub duration_s: f64,
}

/// Whether node `spec` runs in `run`: the world when a device is simulated, the localization
/// when the config turns it on, every other node always.
pub fn runs(spec: &NodeSpec, run: &Run) -> bool {
    match spec.name {
        n if n == graph::WORLD.name => run.config.devices.any_sim(),
        n if n == graph::LOCALIZATION.name => run.config.localization.enabled,
        _ => true,
    }
}

/// Opens node `spec` of `run` on `bus`, with its devices on the config's backends; `now_ns` is
/// the executor's time of the opening. An error names the node.
pub fn open_node<B: Bus + 'static>(
    spec: &NodeSpec,
    run: &Run,
    bus: &B,
    clock: ExecutorClock,
    now_ns: u64,
) -> Result<Box<dyn Cycle>> {
    open(spec, run, bus, clock, now_ns).with_context(|| format!("the {} node", spec.name))
}

fn open<B: Bus + 'static>(
    spec: &NodeSpec,
    run: &Run,
    bus: &B,
    clock: ExecutorClock,
    now_ns: u64,
) -> Result<Box<dyn Cycle>> {
    let cfg = &run.config;
    let devices = Devices {
        bus,
        config: cfg,
        clock: clock.clone(),
    };
    let node: Box<dyn Cycle> = match spec.name {
        n if n == graph::WORLD.name => Box::new(Running::new(
            WorldNode::new(cfg, run.scenario.clone(), run.seed, run.duration_s)?,
            WorldEdge::open(bus, cfg, clock)?,
        )),
        n if n == graph::ARM.name => Box::new(Running::new(ArmNode::new(cfg)?, ArmEdge::open(&devices)?)),
        n if n == graph::BASE.name => Box::new(Running::new(BaseNode::new(cfg)?, BaseEdge::open(&devices)?)),
        n if n == graph::LOCALIZATION.name => {
            let map = KnownMap::of_run(&run.scenario, run.map.as_deref())?;
            let field = map.field(&map.costmap(cfg, &run.scenario)?, cfg.localization.max_distance)?;
            // The start is known, as AMCL's initial pose is given; a localization started again
            // resumes from the correction it last published.
            let start = run.scenario.base.initial_pose;
            let resume = bus
                .reader(&graph::LOCALIZED)?
                .read(now_ns)
                .sample()
                .map(|s| s.msg.correction);
            Box::new(Running::new(
                LocalizationNode::new(cfg, field, start, resume, run.seed)?,
                LocalizationEdge::open(bus)?,
            ))
        }
        n if n == graph::VISION.name => {
            let map = KnownMap::of_run(&run.scenario, run.map.as_deref())?;
            Box::new(Running::new(
                VisionNode::new(cfg, &map.boxes)?,
                VisionEdge::open(&devices, now_ns)?,
            ))
        }
        n if n == graph::FOLLOWME.name => Box::new(Running::new(
            FollowMeNode::new(cfg, run.scenario.carriage)?,
            FollowMeEdge::open(&devices)?,
        )),
        n if n == graph::PLANNER.name => {
            let map = KnownMap::of_run(&run.scenario, run.map.as_deref())?;
            Box::new(Running::new(
                PlannerNode::new(cfg, map.costmap(cfg, &run.scenario)?),
                PlannerEdge::open(bus, cfg)?,
            ))
        }
        n => anyhow::bail!("no node `{n}` in the graph"),
    };
    Ok(node)
}
