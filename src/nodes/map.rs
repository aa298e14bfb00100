//! The map the robot knows: the scenario's obstacles, or a ROS `map_server` map (`moca sim
//! --map`, `moca plan --map`) whose occupied cells are the obstacles. The planner's costmap,
//! the vision's laser (what is not on the map may be a person) and the localization's
//! likelihood field are all made from it.

use crate::config::MocaConfig;
use anyhow::{Context as _, Result};
use moca_hal::sim::world::{PartnerStep, Scenario};
use moca_tasks::localization::field::LikelihoodField;
use moca_tasks::localization::grid::{MapYaml, OccupancyGrid};
use moca_tasks::planning::costmap::{Box2, Costmap};
use moca_tasks::planning::task::{known_map, MapTooLarge};
use std::path::Path;

/// The known map.
#[derive(Debug, Clone)]
pub struct KnownMap {
    /// The obstacles as boxes: the scenario's, or each row's runs of a grid's occupied cells.
    pub boxes: Vec<Box2>,
    /// The `map_server` grid the boxes came from, if they came from one.
    pub grid: Option<OccupancyGrid>,
}

impl KnownMap {
    /// The obstacles of `scenario`.
    pub fn of_scenario(scenario: &Scenario) -> Self {
        Self {
            boxes: scenario_boxes(scenario),
            grid: None,
        }
    }

    /// The `map_server` map whose YAML is at `yaml` (the image beside it); errors name the
    /// file and what is wrong.
    pub fn load(yaml: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(yaml).with_context(|| format!("cannot read the map {}", yaml.display()))?;
        let params = MapYaml::parse(&text).with_context(|| format!("the map {}", yaml.display()))?;
        let image = yaml.parent().unwrap_or(Path::new(".")).join(&params.image);
        let pgm = std::fs::read(&image).with_context(|| format!("cannot read the map's image {}", image.display()))?;
        let grid = OccupancyGrid::from_map_server(&params, &pgm)
            .with_context(|| format!("the map's image {}", image.display()))?;
        Ok(Self {
            boxes: grid.runs(),
            grid: Some(grid),
        })
    }

    /// The map of a run: `map` when given, else `scenario`'s obstacles.
    pub fn of_run(scenario: &Scenario, map: Option<&Path>) -> Result<Self> {
        match map {
            Some(p) => Self::load(p),
            None => Ok(Self::of_scenario(scenario)),
        }
    }

    /// The planner's costmap: the obstacles, covering them, the robot's start, the partner's
    /// start and every place they walk to, with the config's margin.
    pub fn costmap(&self, config: &MocaConfig, scenario: &Scenario) -> Result<Costmap, MapTooLarge> {
        let start = scenario.base.initial_pose;
        let mut points = vec![[start[0], start[1]], scenario.partner.start];
        points.extend(scenario.partner.step.iter().filter_map(|s| match s {
            PartnerStep::Walk { to, .. } => Some(*to),
            _ => None,
        }));
        let p = &config.planning;
        known_map(p.costmap, &self.boxes, &points, p.map_margin)
    }

    /// The localization's likelihood field over `costmap`'s extent, capped at `cap` (m): of a
    /// grid, its distance transform; of boxes, the exact distance to their outlines.
    pub fn field(&self, costmap: &Costmap, cap: f64) -> Result<LikelihoodField> {
        if let Some(grid) = &self.grid {
            return Ok(LikelihoodField::new(grid, cap));
        }
        let (w, h) = costmap.size();
        let r = costmap.resolution();
        let grid = OccupancyGrid::from_boxes(costmap.origin(), [w as f64 * r, h as f64 * r], r, &self.boxes)
            .context("the localization's map")?;
        Ok(LikelihoodField::from_boxes(&grid, &self.boxes, cap))
    }
}

/// A scenario's obstacles as the costmap's boxes.
pub fn scenario_boxes(scenario: &Scenario) -> Vec<Box2> {
    scenario
        .obstacle
        .iter()
        .map(|o| Box2 {
            center: o.center,
            size: o.size,
            yaw: o.yaw,
        })
        .collect()
}
