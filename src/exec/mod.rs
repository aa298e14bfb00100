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
use crate::nodes::planner::{scenario_map, PlannerEdge, PlannerNode};
use crate::nodes::vision::{VisionEdge, VisionNode};
use crate::nodes::world::{WorldEdge, WorldNode};
use crate::nodes::{Cycle, Running};
use anyhow::{Context as _, Result};
use moca_hal::sim::world::Scenario;
use moca_runtime::port::Bus;

/// What a run is: the world, the robot's config, the seed, how long.
#[derive(Debug, Clone)]
pub struct Run {
    /// The world.
    pub scenario: Scenario,
    /// The robot's config.
    pub config: MocaConfig,
    /// Seed of the world's randomness.
    pub seed: u64,
    /// Simulated seconds.
    pub duration_s: f64,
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
        n if n == graph::VISION.name => {
            let known = crate::nodes::planner::scenario_boxes(&run.scenario);
            Box::new(Running::new(
                VisionNode::new(cfg, &known)?,
                VisionEdge::open(&devices, now_ns)?,
            ))
        }
        n if n == graph::FOLLOWME.name => Box::new(Running::new(
            FollowMeNode::new(cfg, run.scenario.carriage)?,
            FollowMeEdge::open(&devices)?,
        )),
        n if n == graph::PLANNER.name => Box::new(Running::new(
            PlannerNode::new(cfg, scenario_map(cfg, &run.scenario)?),
            PlannerEdge::open(bus)?,
        )),
        n => anyhow::bail!("no node `{n}` in the graph"),
    };
    Ok(node)
}
