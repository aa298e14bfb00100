//! The planner task: the costmap from the known map and the laser (the partner's returns
//! left out, their zone kept out while following them, other people marked as their bodies),
//! the replanner toward the follow-me goal, and the base's reference on its trajectory, turned
//! to face the partner.

use crate::followme::{turns_to_face, FollowMode};
use crate::planning::costmap::{Box2, Costmap, CostmapConfig};
use crate::planning::goal::{relative, Pose6};
use crate::planning::planner::PlannerConfig;
use crate::planning::replan::{FacingLimits, ReplanConfig, ReplanInput, ReplanStatus, Replanner};
use crate::planning::timing::TimingConfig;
use crate::planning::trajectory::Trajectory;
use crate::vision::laser::{people_in_scan, sensor_pose, Scan};
use crate::vision::tracker::Observation;
use serde::Deserialize;

/// People marked from one scan at the most.
const MAX_SCAN_PEOPLE: usize = 16;

/// The planning's parameters (`[planning]`); a key left out takes its default.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlanningConfig {
    /// The costmap.
    pub costmap: CostmapConfig,
    /// The SE(2) lattice planner.
    pub planner: PlannerConfig,
    /// The replanning policy.
    pub replan: ReplanConfig,
    /// The trajectory's time allocation (Algorithm 1).
    pub timing: TimingConfig,
    /// Time between two replans in visual guidance (s).
    pub replan_period: f64,
    /// Time between two updates of the costmap's inflation from the scans that came (s; Nav2's
    /// `update_frequency`): a laser faster than this marks every scan, the brushfire runs at
    /// this rate.
    pub costmap_period: f64,
    /// In visual guidance the base turns to face the partner by at most this much off its
    /// planned heading (rad); the arm's first joint takes up the difference.
    pub max_facing_turn: f64,
    /// And turns toward them at most this fast (rad/s) beside the plan's own turns.
    pub facing_rate: f64,
    /// The known map covers its obstacles and the places the robot and the partner go with
    /// this margin (m).
    pub map_margin: f64,
    /// Each replan moves the hand's planned reach from the base's centre back toward its
    /// nominal one (at the start) at this speed at most (m/s): the whole-body law's tracking
    /// errors do not pile up into a hand that drifts toward the base.
    pub offset_restore_speed: f64,
}

impl Default for PlanningConfig {
    /// Each part's defaults; 10 Hz replans.
    fn default() -> Self {
        Self {
            costmap: CostmapConfig::default(),
            planner: PlannerConfig::default(),
            replan: ReplanConfig::default(),
            timing: TimingConfig::default(),
            replan_period: 0.1,
            costmap_period: 0.1,
            max_facing_turn: 1.2,
            facing_rate: 1.0,
            map_margin: 3.0,
            offset_restore_speed: 0.1,
        }
    }
}

/// A planning parameter out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("planning.{key}: {reason}")]
pub struct PlanningConfigError {
    /// The key.
    pub key: &'static str,
    /// What it must be.
    pub reason: &'static str,
}

impl PlanningConfig {
    /// Checks the ranges of the task's own keys; the error names the key.
    pub fn validate(&self) -> Result<(), PlanningConfigError> {
        let positive = |key, v: f64| {
            (v.is_finite() && v > 0.0).then_some(()).ok_or(PlanningConfigError {
                key,
                reason: "must be a finite number > 0",
            })
        };
        positive("replan_period", self.replan_period)?;
        positive("costmap_period", self.costmap_period)?;
        positive("max_facing_turn", self.max_facing_turn)?;
        positive("facing_rate", self.facing_rate)?;
        positive("offset_restore_speed", self.offset_restore_speed)?;
        positive("costmap.resolution", self.costmap.resolution)?;
        if !(self.map_margin.is_finite() && self.map_margin >= 0.0) {
            return Err(PlanningConfigError {
                key: "map_margin",
                reason: "must be a finite number >= 0",
            });
        }
        Ok(())
    }
}

/// A map too large for one costmap.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("the map would be {0:.0} x {1:.0} m: too large for one costmap")]
pub struct MapTooLarge(pub f64, pub f64);

/// Cells one costmap holds at the most (a 250 x 250 m hall at 0.05 m).
pub const MAX_CELLS: f64 = 25e6;

/// The costmap of known obstacles `boxes`, covering them and `points` with a `margin` (m);
/// a 10 x 10 m map around the origin when there is nothing to cover.
pub fn known_map(cfg: CostmapConfig, boxes: &[Box2], points: &[[f64; 2]], margin: f64) -> Result<Costmap, MapTooLarge> {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let mut grow = |p: [f64; 2], r: f64| {
        lo = [lo[0].min(p[0] - r), lo[1].min(p[1] - r)];
        hi = [hi[0].max(p[0] + r), hi[1].max(p[1] + r)];
    };
    for b in boxes {
        grow(b.center, 0.5 * b.size[0].hypot(b.size[1]));
    }
    for p in points {
        grow(*p, 0.0);
    }
    if !lo[0].is_finite() {
        lo = [-5.0, -5.0];
        hi = [5.0, 5.0];
    }
    let size = [hi[0] - lo[0] + 2.0 * margin, hi[1] - lo[1] + 2.0 * margin];
    let cells = size[0] * size[1] / (cfg.resolution * cfg.resolution);
    if cells.is_nan() || cells > MAX_CELLS {
        return Err(MapTooLarge(size[0], size[1]));
    }
    let mut map = Costmap::new(cfg, [lo[0] - margin, lo[1] - margin], size);
    for b in boxes {
        map.add_static_box(b);
    }
    map.update(0);
    Ok(map)
}

/// The costmap and the replanner.
pub struct PlannerTask {
    cfg: PlanningConfig,
    map: Costmap,
    replanner: Replanner,
    laser_mount: [f64; 3],
    delta_human: f64,
    delta_safety: f64,
    /// The hand's nominal place on the base (x, y in the base frame, m): its reach is kept.
    nominal_offset: Option<[f64; 2]>,
}

impl PlannerTask {
    /// On `map`, with the laser at `laser_mount` (x, y, yaw on the base), the partner's zone
    /// `delta_human` and the safety distance `delta_safety` (m).
    pub fn new(cfg: PlanningConfig, map: Costmap, laser_mount: [f64; 3], delta_human: f64, delta_safety: f64) -> Self {
        let replanner = Replanner::new(cfg.replan, cfg.planner, cfg.timing, &map);
        Self {
            cfg,
            map,
            replanner,
            laser_mount,
            delta_human,
            delta_safety,
            nominal_offset: None,
        }
    }

    /// The hand's nominal place on the base: the end effector at `ee` on a base at `base_pose`
    /// (the start posture).
    pub fn set_nominal_offset(&mut self, base_pose: &[f64; 3], ee: &Pose6) {
        let t = relative(base_pose, ee).translation;
        self.nominal_offset = Some([t.x, t.y]);
    }

    /// The costmap.
    pub fn map(&self) -> &Costmap {
        &self.map
    }

    /// The trajectory being followed, if any.
    pub fn active(&self) -> Option<&Trajectory> {
        self.replanner.active()
    }

    /// Drops the trajectory (a new visual phase starts from where the robot is).
    pub fn clear(&mut self) {
        self.replanner.clear();
    }

    /// Marks a laser scan taken at `stamp_ns` from the base at `base_pose` in the costmap, in
    /// follow-me `mode` with the end effector at `ee` and the partner at `partner` (x, y) if
    /// tracked, and a disk of the costmap's `person_radius` around every other person in it;
    /// the costs change at the next [`Self::update_map`].
    pub fn add_scan(
        &mut self,
        stamp_ns: u64,
        scan: &Scan,
        base_pose: &[f64; 3],
        mode: FollowMode,
        ee: &Pose6,
        partner: Option<[f64; 2]>,
    ) {
        let sensor = sensor_pose(base_pose, &self.laser_mount);
        // In haptic guidance the partner is at the hand, guiding it (and out of the camera's
        // view): the laser's returns around the hand are theirs.
        let partner = match mode {
            FollowMode::Haptic => Some([ee[0], ee[1]]),
            _ => partner,
        };
        self.map.add_scan(
            stamp_ns,
            [sensor[0], sensor[1]],
            sensor[2],
            scan.angle_min,
            scan.angle_increment,
            scan.ranges,
            scan.range_max,
            partner,
        );
        // People, not only the legs the laser sees: a disk around each but the partner.
        let mut people = [Observation::at([0.0; 2], 0.0); MAX_SCAN_PEOPLE];
        let n = people_in_scan(scan, sensor, self.map.static_boxes(), &mut people);
        let (radius, partner_radius) = (self.map.config().person_radius, self.map.config().partner_radius);
        for person in &people[..n] {
            let p = person.position;
            if partner.is_none_or(|q| (p[0] - q[0]).hypot(p[1] - q[1]) >= partner_radius) {
                self.map.mark_disk(stamp_ns, p, radius);
            }
        }
    }

    /// Recomputes the costs from the marks so far at `now_ns` (the last scan's time), in
    /// follow-me `mode` with the partner at `partner`: their zone is no place to drive into while
    /// following them (in haptic guidance they stand at the hand, guiding it).
    pub fn update_map(&mut self, now_ns: u64, mode: FollowMode, partner: Option<[f64; 2]>) {
        let following = mode.follows_plan();
        self.map
            .set_keep_out(partner.filter(|_| following).map(|p| (p, self.delta_human)));
        self.map.update(now_ns);
    }

    /// One replanning step at `now` (s) toward the end-effector `goal`, facing `partner`.
    pub fn replan(
        &mut self,
        now: f64,
        base_pose: &[f64; 3],
        ee: &Pose6,
        goal: &Pose6,
        partner: Option<[f64; 2]>,
    ) -> ReplanStatus {
        let mut rel = relative(base_pose, ee);
        if let Some(nominal) = self.nominal_offset {
            // The hand's reach from the base's centre back toward the nominal one; its bearing
            // stays (the base turns to face the partner and the arm's first joint takes up the
            // difference).
            let t = &mut rel.translation;
            let reach = t.x.hypot(t.y);
            let step = self.cfg.offset_restore_speed * self.cfg.replan_period;
            let target = reach + (nominal[0].hypot(nominal[1]) - reach).clamp(-step, step);
            if reach > 1e-6 {
                t.x *= target / reach;
                t.y *= target / reach;
            }
        }
        self.replanner.step(&ReplanInput {
            now,
            base_pose: *base_pose,
            base_t_ee: &rel,
            ee_pose: *ee,
            ee_goal: *goal,
            map: &self.map,
            look_at: self.face(partner, ee),
        })
    }

    /// The point the base turns to face: the partner, where the follow-me rule has it turn.
    fn face(&self, partner: Option<[f64; 2]>, ee: &Pose6) -> Option<[f64; 2]> {
        partner.filter(|p| turns_to_face(p, ee, self.delta_safety))
    }

    /// Where the base should be at `now` (x, y, yaw) and its rates, turning to face `partner`
    /// where the footprint allows, with the hand at `ee`.
    pub fn base_reference(&mut self, now: f64, partner: Option<[f64; 2]>, ee: &Pose6) -> Option<([f64; 3], [f64; 3])> {
        let look_at = self.face(partner, ee);
        let facing = FacingLimits {
            max_turn: self.cfg.max_facing_turn,
            turn_rate: self.cfg.facing_rate,
        };
        self.replanner.base_reference(now, look_at, &facing, &self.map)
    }
}
