//! The follow-me task: the state machine of [`super::machine`] and what drives it and is
//! driven by it, at 100 Hz. The partner is where the vision's track places them, carried on
//! at their velocity from the frame's time to when the next estimate is due (the estimates'
//! measured interval; at most `MAX_EXTRAPOLATION` in all): the interaction zone is judged
//! where the worker will be before the machine can know better, not where they were a frame
//! and a broadcast ago. The goal is turned to face the partner (and re-faced as they move); a search's goal
//! is the end effector where it is, turned toward where the partner was last placed; the holds are taken on entering a mode;
//! the manipulation primitive's splines run in the base frame; visual guidance that ends
//! brakes the base; a lost partner is searched for again near the hand or where they were
//! last seen. Every step the separation from the partner and ISO/TS 15066's protective
//! separation distance are sensed ([`Separation`]); in the `iso_ts_15066` mode the goal keeps
//! the distance at rest from the partner and, while following, the base's speed toward them
//! is limited to what keeps the distance at that speed within the separation.

use super::primitive::{place_trajectory, return_trajectory};
use super::separation::SeparationMode;
use super::{turns_to_face, FollowMe, FollowMeConfig, FollowMeInput, FollowMeOutput, FollowMode};
use crate::control::arm::{ArmTarget, TargetFrame};
use crate::planning::costmap::Box2;
use crate::planning::goal::{in_base_frame, Pose6};
use crate::planning::trajectory::Trajectory;
use crate::vision::tracker::PartnerState;
use crate::vision::HumanEstimate;
use std::f64::consts::{PI, TAU};

/// The longest the partner's position is carried on at their velocity past its frame (s).
pub const MAX_EXTRAPOLATION: f64 = 0.5;
/// The weight of one interval in the running estimate of the estimates' interval.
const PERIOD_GAIN: f64 = 0.1;

/// The goal's turn toward the partner is an event (the timeline's and the report's
/// re-facings) each time it adds up to this much (rad).
pub const REFACE_REPORTED: f64 = 0.1;

/// What the task reads each step.
#[derive(Debug, Clone, Copy)]
pub struct FollowMeTaskInput {
    /// Now (s, the trajectories' clock).
    pub now: f64,
    /// The vision's latest estimate.
    pub estimate: Option<HumanEstimate>,
    /// The end effector's pose in the world (x, y, z, roll, pitch, yaw).
    pub ee: Pose6,
    /// The norm of the estimated end-effector force (N).
    pub ee_force: f64,
    /// The base's pose (odometry: x, y, yaw).
    pub base_pose: [f64; 3],
    /// The base's planar speed and yaw rate (m/s, rad/s).
    pub base_speed: [f64; 2],
    /// The base's velocity on the floor (world x, y; m/s).
    pub base_velocity: [f64; 2],
    /// The standard deviation of the base's position along its worst axis as the localization
    /// estimates it (m), when it runs.
    pub base_position_sigma: Option<f64>,
    /// The button on the hand.
    pub button: bool,
    /// The hand has finished closing (holding or closed empty).
    pub hand_closed: bool,
    /// The hand has finished opening.
    pub hand_open: bool,
    /// The planner is answering (its status is fresh).
    pub planner_up: bool,
    /// The vision is answering (its estimate is fresh).
    pub vision_up: bool,
}

/// What a step decided, beyond the mode, the goal and the targets (see the accessors).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FollowMeTaskOutput {
    /// The mode changed.
    pub mode_changed: bool,
    /// Visual guidance began: the planner drops the last phase's trajectory.
    pub entered_visual: bool,
    /// Close (true) or open (false) the hand.
    pub hand: Option<bool>,
    /// A new goal was set (see [`FollowMeTask::goal`]).
    pub new_goal: bool,
    /// The goal has turned by `REFACE_REPORTED` toward the partner since it was set or last
    /// reported so.
    pub refaced: bool,
    /// A new primitive trajectory starts (see [`FollowMeTask::primitive`]).
    pub new_primitive: bool,
    /// Visual guidance ended: the base stops at its deceleration limit.
    pub brake: bool,
    /// Release the partner; the next one must appear near this point (x, y) within the
    /// config's `reacquire_radius`.
    pub release_near: Option<[f64; 2]>,
}

/// The robot's separation from the partner as it senses it, each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Separation {
    /// The nearer of the end effector and the footprint to the partner, on the floor (m; NaN
    /// with no partner placed).
    pub separation: f64,
    /// ISO/TS 15066's protective separation distance at the base's speed toward them now (m;
    /// NaN with no partner placed), in either separation mode.
    pub protective: f64,
    /// The same with the robot at rest (m; NaN with no partner placed).
    pub protective_at_rest: f64,
    /// The fastest the base may move toward the partner (m/s): infinite unless the mode is
    /// `iso_ts_15066` and the robot follows them.
    pub approach_limit: f64,
    /// Where the partner is placed (x, y; NaN with none).
    pub partner: [f64; 2],
}

impl Separation {
    const NONE: Self = Self {
        separation: f64::NAN,
        protective: f64::NAN,
        protective_at_rest: f64::NAN,
        approach_limit: f64::INFINITY,
        partner: [f64::NAN; 2],
    };
}

/// The follow-me task.
#[derive(Debug, Clone)]
pub struct FollowMeTask {
    machine: FollowMe,
    cfg: FollowMeConfig,
    carriage: [f64; 3],
    out: FollowMeOutput,
    goal: Option<Pose6>,
    primitive: Option<Trajectory>,
    start_posture: Pose6,
    hold: ArmTarget,
    visual_hold: ArmTarget,
    partner_known: bool,
    search_at_hand: bool,
    /// The newest estimate's stamp (ns).
    last_stamp_ns: Option<u64>,
    /// The end effector's position at the last step, and when (s).
    last_ee: Option<(f64, [f64; 3])>,
    /// The running mean of the interval between estimates (s).
    estimate_period: f64,
    /// The goal's heading when it was set or its turn last reported (rad).
    reported_yaw: f64,
    /// The base's footprint (length, width; m).
    footprint: [f64; 2],
    separation: Separation,
}

impl FollowMeTask {
    /// With the parameters `cfg`, the carriage's place on the base (x, y, z) and the base's
    /// footprint (length, width; m).
    pub fn new(cfg: FollowMeConfig, carriage: [f64; 3], footprint: [f64; 2]) -> Self {
        let mut machine = FollowMe::new(cfg);
        // The output before the first real step: what the machine makes of nothing sensed.
        let out = machine.step(&FollowMeInput::default());
        let hold = ArmTarget::at(&[0.0; 6], &[0.0; 6], TargetFrame::Base);
        Self {
            machine,
            cfg,
            carriage,
            out,
            goal: None,
            primitive: None,
            start_posture: [0.0; 6],
            hold,
            visual_hold: hold,
            partner_known: false,
            search_at_hand: true,
            last_stamp_ns: None,
            last_ee: None,
            estimate_period: 0.0,
            reported_yaw: 0.0,
            footprint,
            separation: Separation::NONE,
        }
    }

    /// The separation from the partner sensed at the last step.
    pub fn separation(&self) -> Separation {
        self.separation
    }

    /// The separation from the partner placed at `partner` (or none), the robot's part of it
    /// from `input`, with the uncertainty of the partner's place `partner_sigma` (m).
    fn sense_separation(&self, input: &FollowMeTaskInput, partner: Option<[f64; 2]>, partner_sigma: f64) -> Separation {
        let Some(p) = partner else {
            return Separation::NONE;
        };
        let (ee, base) = (input.ee, input.base_pose);
        let body = Box2 {
            center: [base[0], base[1]],
            size: self.footprint,
            yaw: base[2],
        };
        let separation = (ee[0] - p[0]).hypot(ee[1] - p[1]).min(body.distance(p));
        // Along the line from the base to the partner: the base's speed toward them, theirs
        // toward it.
        let (dx, dy) = (p[0] - base[0], p[1] - base[1]);
        let d = dx.hypot(dy).max(1e-9);
        let u = [dx / d, dy / d];
        let v = input.base_velocity;
        let robot_speed = v[0] * u[0] + v[1] * u[1];
        let partner_speed = input.estimate.map(|e| -(e.velocity[0] * u[0] + e.velocity[1] * u[1]));
        let iso = &self.cfg.iso_ts_15066;
        let z_r = input.base_position_sigma.unwrap_or(iso.odometry_uncertainty);
        let limited = self.cfg.separation == SeparationMode::IsoTs15066;
        Separation {
            separation,
            protective: iso.protective(partner_speed, robot_speed, partner_sigma, z_r).total(),
            protective_at_rest: iso.protective(partner_speed, 0.0, partner_sigma, z_r).total(),
            approach_limit: if limited {
                iso.approach_limit(partner_speed, separation, partner_sigma, z_r)
            } else {
                f64::INFINITY
            },
            partner: p,
        }
    }

    /// The arm's start posture: the end effector at `ee` (world) on a base at `base_pose`;
    /// the first hold, and where the primitive returns.
    pub fn set_start(&mut self, ee: &Pose6, base_pose: &[f64; 3]) {
        self.start_posture = in_base_frame(ee, base_pose);
        self.hold = ArmTarget::at(&self.start_posture, &[0.0; 6], TargetFrame::Base);
        self.visual_hold = ArmTarget::at(ee, &[0.0; 6], TargetFrame::World);
    }

    /// A vision estimate arrived: whether a partner was ever chosen, and the estimates'
    /// interval.
    pub fn observe(&mut self, estimate: &HumanEstimate) {
        self.partner_known |= estimate.partner_id != 0;
        let stamp = estimate.stamp_ns;
        if let Some(last) = self.last_stamp_ns.filter(|l| stamp > *l) {
            let interval = ((stamp - last) as f64 * 1e-9).min(MAX_EXTRAPOLATION);
            self.estimate_period += PERIOD_GAIN * (interval - self.estimate_period);
        }
        self.last_stamp_ns = Some(self.last_stamp_ns.map_or(stamp, |l| l.max(stamp)));
    }

    /// The machine's latest output (mode, weights, hold flag).
    pub fn output(&self) -> &FollowMeOutput {
        &self.out
    }

    /// The end-effector goal of visual guidance (x, y, z, roll, pitch, yaw), if any.
    pub fn goal(&self) -> Option<Pose6> {
        self.goal
    }

    /// The primitive's trajectory (base frame), if one runs.
    pub fn primitive(&self) -> Option<&Trajectory> {
        self.primitive.as_ref()
    }

    /// The held pose in the base frame (haptic guidance, the primitive's holds).
    pub fn hold(&self) -> ArmTarget {
        self.hold
    }

    /// The held pose in the world (visual guidance with no trajectory yet).
    pub fn visual_hold(&self) -> ArmTarget {
        self.visual_hold
    }

    /// One step (100 Hz).
    pub fn step(&mut self, input: &FollowMeTaskInput) -> FollowMeTaskOutput {
        let mut step = FollowMeTaskOutput::default();
        let now = input.now;
        let ee = input.ee;
        // Coasting (a frame or two without the partner) still counts; lost does not.
        let tracked = input
            .estimate
            .filter(|e| matches!(e.state, PartnerState::Tracked | PartnerState::Coasting))
            .and_then(|e| {
                let p = e.position?;
                let ahead = now - e.stamp_ns as f64 * 1e-9 + self.estimate_period;
                let dt = ahead.clamp(0.0, MAX_EXTRAPOLATION);
                Some([p[0] + e.velocity[0] * dt, p[1] + e.velocity[1] * dt])
            })
            .filter(|p| p.iter().all(|v| v.is_finite()));
        let primitive_done = self
            .primitive
            .as_ref()
            .and_then(|t| t.sample(now))
            .is_some_and(|s| s.finished);
        let position = [ee[0], ee[1], ee[2]];
        let hand_speed = match self.last_ee.replace((now, position)) {
            Some((t, p)) if now > t => {
                ((position[0] - p[0]).powi(2) + (position[1] - p[1]).powi(2) + (position[2] - p[2]).powi(2)).sqrt()
                    / (now - t)
            }
            _ => f64::INFINITY,
        };
        let sigma = input.estimate.map_or(f64::NAN, |e| e.position_sigma);
        self.separation = self.sense_separation(input, tracked, sigma);
        if self.cfg.separation == SeparationMode::IsoTs15066 {
            // The goal is where the robot comes to rest: S_p at rest from the partner.
            self.machine.set_goal_radius(self.separation.protective_at_rest);
        }
        let partner_unseen = match (tracked, input.estimate) {
            (Some(_), Some(e)) if e.seen_ns > 0 => (now - e.seen_ns as f64 * 1e-9).max(0.0),
            _ => f64::INFINITY,
        };
        let fm = self.machine.step(&FollowMeInput {
            partner: tracked,
            partner_velocity: input.estimate.map_or([0.0; 2], |e| e.velocity),
            partner_unseen,
            ee_position: position,
            hand_speed,
            base_speed: input.base_speed,
            button: input.button,
            hand_closed: input.hand_closed,
            hand_open: input.hand_open,
            ee_force: input.ee_force,
            trajectory_done: primitive_done,
            planner_up: input.planner_up,
            vision_up: input.vision_up,
        });
        let ee_in_base = in_base_frame(&ee, &input.base_pose);
        if fm.mode != self.out.mode {
            step.mode_changed = true;
            step.entered_visual = fm.mode.follows_plan();
            // Entering a holding mode: hold where the hand is, in the base frame.
            self.hold = ArmTarget::at(&ee_in_base, &[0.0; 6], TargetFrame::Base);
            self.visual_hold = ArmTarget::at(&ee, &[0.0; 6], TargetFrame::World);
        }
        step.hand = fm.hand;
        let p = &self.cfg.primitive;
        if fm.start_place {
            self.primitive = place_trajectory(p, &ee_in_base, &self.carriage, now);
            step.new_primitive = true;
        }
        if fm.start_return {
            self.primitive = return_trajectory(p, &ee_in_base, &self.start_posture, now);
            step.new_primitive = true;
        }
        // Face the partner at the goal (the camera must keep them in view): the base's yaw
        // toward them, the end effector keeping its yaw relative to the base. The position
        // changes only past delta_goal (the machine's rule); the yaw follows the partner at
        // every step the robot turns to face them (the planner replaces its trajectory when it
        // has turned enough, and the base reference turns toward them in between,
        // rate-limited).
        let facing = |g: &[f64; 3], p: &[f64; 2]| (p[1] - g[1]).atan2(p[0] - g[0]) + (ee[5] - input.base_pose[2]);
        if let Some(g) = fm.new_goal {
            let toward = tracked
                .or(self.machine.last_partner())
                .unwrap_or([g[0] + (input.base_pose[2]).cos(), g[1] + (input.base_pose[2]).sin()]);
            let yaw = facing(&g, &toward);
            self.goal = Some([g[0], g[1], g[2], ee[3], ee[4], yaw]);
            self.reported_yaw = yaw;
            step.new_goal = true;
        } else if let (FollowMode::Visual | FollowMode::Search, Some(p), Some(g)) = (
            fm.mode,
            tracked.filter(|p| turns_to_face(p, &ee, self.cfg.delta_safety)),
            self.goal.as_mut(),
        ) {
            g[5] = facing(&[g[0], g[1], g[2]], &p);
            if ((g[5] - self.reported_yaw + PI).rem_euclid(TAU) - PI).abs() > REFACE_REPORTED {
                self.reported_yaw = g[5];
                step.refaced = true;
            }
        }
        // Where a lost partner will be looked for: at the hand if they went there (the
        // interaction zone, the primitive), else where they were last placed (the camera and
        // the laser lost them while following; the search turns toward there).
        if self.out.mode.follows_plan() && fm.mode == FollowMode::Haptic {
            // Visual guidance ended: the robot stops where it is before the partner guides it.
            step.brake = true;
            self.search_at_hand = self
                .machine
                .last_partner()
                .is_none_or(|p| (p[0] - ee[0]).hypot(p[1] - ee[1]) <= self.cfg.delta_human + 0.3);
        } else if matches!(fm.mode, FollowMode::Manipulation(_)) {
            self.search_at_hand = true;
        }
        // In haptic guidance a lost partner is searched for again: the next person to appear
        // near there (the worker stepping back from the hand or out from where they were
        // hidden, not a bystander walking up from farther off) is them.
        let searching = input
            .estimate
            .is_some_and(|e| matches!(e.state, PartnerState::Lost | PartnerState::Searching));
        if matches!(fm.mode, FollowMode::Haptic | FollowMode::Search) && self.partner_known && searching {
            let last_placed = self
                .machine
                .last_partner()
                .filter(|_| fm.mode == FollowMode::Search || !self.search_at_hand);
            step.release_near = Some(last_placed.unwrap_or([ee[0], ee[1]]));
        }
        if !fm.mode.follows_plan() {
            // Speed and separation monitoring is for following; in haptic guidance and the
            // primitive the partner is meant to be at the hand.
            self.separation.approach_limit = f64::INFINITY;
        }
        self.out = fm;
        step
    }
}
