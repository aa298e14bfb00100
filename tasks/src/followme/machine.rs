//! The visuo-haptic Follow-Me state machine of the paper's section III-C, at 100 Hz.
//!
//! - **Visual guidance** while the partner is tracked and the x-y distance from the end
//!   effector to the partner's neck exceeds `delta_human`: the goal is the partner's position
//!   pulled back to the circle of radius `delta_safety` along the robot-partner axis, with
//!   the end effector's current orientation (it does not turn with the partner), and it is
//!   updated only when the partner has moved more than `delta_goal` since the last one.
//!   Whole-body control with the locomotion weight `eta_B^loc`.
//! - **Haptic guidance** otherwise: the arm holds its pose (in the base frame) with the z
//!   stiffness at 0 and the base follows the hand's force through its admittance. The
//!   machine stays here while the robot moves (the paper's joint-velocity rule, judged on the
//!   hand and the base: an arm settling in place after the primitive is still) or while the
//!   partner is not tracked; it goes back to visual guidance only when the partner is tracked
//!   farther than `delta_human` and the robot is still. A partner the camera stops seeing in
//!   visual guidance within `arrival_range` of the end effector (for `arrival_unseen`) has
//!   been reached: the camera cannot see a worker that close to the hand. That is arrival,
//!   and haptic guidance. Visual guidance needs the planner and
//!   the vision: one that stopped answering ends it at once (the debounce is for the frames a
//!   detector drops, not for a vision that is gone), and none begins until both answer.
//! - **Search** for a partner lost farther off, or placed (by the laser) farther than
//!   `arrival_range` where the camera does not see them while the robot stands still in
//!   haptic guidance: the base turns on the spot to face where they are or were last placed
//!   (the goal the follow-me task sets), for at most `search_timeout`; seen far off, visual
//!   guidance resumes at once; seen near, or not found, haptic guidance.
//! - **Manipulation** on the button, from haptic guidance: close the hand; follow a
//!   trajectory to the carriage with the whole-body weight favouring the arm
//!   (`eta_B^manip`) and K0 = 0, stopping the arm if the end-effector force exceeds `f_th`;
//!   open the hand; return; back to haptic guidance.
//!
//! The machine only decides: the trajectories come from the planner and the primitive's
//! spline, the motion from the controllers. Every threshold is in the config (Table I).

use super::FollowMeConfig;

/// The interface's mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FollowMode {
    /// Following the partner with whole-body control.
    Visual,
    /// The partner guides the hand.
    Haptic,
    /// The manipulation primitive runs.
    Manipulation(PrimitiveStep),
    /// Turning to find a partner lost in visual guidance.
    Search,
}

impl FollowMode {
    /// Every mode, in the order of their codes.
    pub const ALL: [FollowMode; 8] = [
        FollowMode::Visual,
        FollowMode::Haptic,
        FollowMode::Manipulation(PrimitiveStep::Grasp),
        FollowMode::Manipulation(PrimitiveStep::Place),
        FollowMode::Manipulation(PrimitiveStep::Stopped),
        FollowMode::Manipulation(PrimitiveStep::Release),
        FollowMode::Manipulation(PrimitiveStep::Return),
        FollowMode::Search,
    ];

    /// The mode as a number (in messages and recordings): 0 visual, 1 haptic, 2-6 the
    /// primitive's steps (grasp, place, stopped, release, return), 7 search.
    pub fn code(self) -> u32 {
        Self::ALL.iter().position(|m| *m == self).unwrap_or(0) as u32
    }

    /// The mode of a code; `None` for a code no mode has.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.get(code as usize).copied()
    }

    /// Whether the base follows the planner's trajectory with the whole-body law (visual
    /// guidance and the search).
    pub fn follows_plan(self) -> bool {
        matches!(self, FollowMode::Visual | FollowMode::Search)
    }

    /// The mode's name in reports: visual, haptic, grasp, place, stopped, release, return,
    /// search.
    pub fn name(self) -> &'static str {
        match self {
            FollowMode::Visual => "visual",
            FollowMode::Haptic => "haptic",
            FollowMode::Search => "search",
            FollowMode::Manipulation(s) => match s {
                PrimitiveStep::Grasp => "grasp",
                PrimitiveStep::Place => "place",
                PrimitiveStep::Stopped => "stopped",
                PrimitiveStep::Release => "release",
                PrimitiveStep::Return => "return",
            },
        }
    }
}

/// The manipulation primitive's steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PrimitiveStep {
    /// Closing the hand.
    Grasp,
    /// Following the trajectory to the carriage.
    Place,
    /// Stopped: the end-effector force exceeded `f_th`.
    Stopped,
    /// Opening the hand.
    Release,
    /// Back to the start posture.
    Return,
}

/// One step's input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowMeInput {
    /// Where the partner stands (world, x, y), when tracked or coasting.
    pub partner: Option<[f64; 2]>,
    /// The partner's velocity (world, m/s), when tracked.
    pub partner_velocity: [f64; 2],
    /// How long since the camera last saw the partner (s; 0 when it sees them now).
    pub partner_unseen: f64,
    /// The end effector's position in the world.
    pub ee_position: [f64; 3],
    /// The end effector's speed (m/s).
    pub hand_speed: f64,
    /// Base speed: planar (m/s) and yaw rate (rad/s).
    pub base_speed: [f64; 2],
    /// The end-effector button.
    pub button: bool,
    /// The hand has finished closing (holding or closed empty).
    pub hand_closed: bool,
    /// The hand has finished opening.
    pub hand_open: bool,
    /// The estimated external force's magnitude at the end effector (N).
    pub ee_force: f64,
    /// The primitive's current trajectory has finished.
    pub trajectory_done: bool,
    /// The planner is answering (its status is fresh): visual guidance follows its plan.
    pub planner_up: bool,
    /// The vision is answering (its estimate is fresh): `partner` is what it sees.
    pub vision_up: bool,
}

impl Default for FollowMeInput {
    /// Nothing sensed: no partner, the robot still at the origin, the hand open.
    fn default() -> Self {
        Self {
            partner: None,
            partner_velocity: [0.0; 2],
            partner_unseen: f64::INFINITY,
            ee_position: [0.0; 3],
            hand_speed: 0.0,
            base_speed: [0.0; 2],
            button: false,
            hand_closed: false,
            hand_open: true,
            ee_force: 0.0,
            trajectory_done: false,
            planner_up: true,
            vision_up: true,
        }
    }
}

/// What the machine asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowMeOutput {
    /// The mode.
    pub mode: FollowMode,
    /// A new goal for the planner (the end effector's position in the world), when it changed.
    pub new_goal: Option<[f64; 3]>,
    /// Whole-body control (false: the decoupled haptic law).
    pub whole_body: bool,
    /// eta_B and eta_A.
    pub eta: [f64; 2],
    /// Null-space stiffness scale (0 in the placement).
    pub nullspace_scale: f64,
    /// Hold the current pose (haptic guidance, a stop).
    pub hold_pose: bool,
    /// Close (true) or open (false) the hand, when it should change.
    pub hand: Option<bool>,
    /// Start the placement trajectory (to the carriage) now.
    pub start_place: bool,
    /// Start the return trajectory now.
    pub start_return: bool,
}

/// The machine.
#[derive(Debug, Clone)]
pub struct FollowMe {
    cfg: FollowMeConfig,
    mode: FollowMode,
    goal: Option<[f64; 3]>,
    goal_partner: Option<[f64; 2]>,
    button_was: bool,
    missing: u32,
    /// Where the partner stood when haptic guidance began where following ended (the zone
    /// entered, the partner reached): while they stay within `delta_human` of it, haptic
    /// guidance gives way to visual only once they are seen beyond `arrival_range`.
    reached_at: Option<[f64; 2]>,
    /// Where the partner has stood since `still_steps` steps ago.
    still_anchor: Option<[f64; 2]>,
    still_steps: u32,
    /// Where the partner was last placed.
    last_partner: Option<[f64; 2]>,
    /// Steps in the current search.
    search_steps: u32,
    /// The goal's distance from the partner (m): `delta_safety`, or ISO/TS 15066's
    /// protective separation at rest.
    goal_radius: f64,
}

fn xy_distance(a: &[f64], b: &[f64]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Whether the robot turns to face a partner at `partner` (x, y) with the hand at `hand`
/// (x, y, ...): not when they are within `delta_safety` of it, coming to guide it (turning
/// would swing the hand away from them, and the camera does not see that close).
pub fn turns_to_face(partner: &[f64; 2], hand: &[f64], delta_safety: f64) -> bool {
    xy_distance(partner, hand) > delta_safety
}

impl FollowMe {
    /// Starts in haptic guidance (the robot waits for the partner).
    pub fn new(cfg: FollowMeConfig) -> Self {
        Self {
            cfg,
            mode: FollowMode::Haptic,
            goal: None,
            goal_partner: None,
            button_was: false,
            missing: 0,
            reached_at: None,
            still_anchor: None,
            still_steps: 0,
            last_partner: None,
            search_steps: 0,
            goal_radius: cfg.delta_safety,
        }
    }

    /// Sets the distance from the partner the next goals keep (m; at least `delta_human`,
    /// outside the interaction zone).
    pub fn set_goal_radius(&mut self, radius: f64) {
        if radius.is_finite() {
            self.goal_radius = radius.max(self.cfg.delta_human);
        }
    }

    /// Where the partner was last placed (world, x, y): what a search turns toward.
    pub fn last_partner(&self) -> Option<[f64; 2]> {
        self.last_partner
    }

    /// The current mode.
    pub fn mode(&self) -> FollowMode {
        self.mode
    }

    fn still(&self, input: &FollowMeInput) -> bool {
        input.hand_speed < self.cfg.still_hand_speed
            && input.base_speed.iter().all(|v| v.abs() < self.cfg.still_base_speed)
    }

    /// The visual goal for the partner at `p`, seen from the end effector at `ee`: on the
    /// circle of radius delta_safety (or the radius set) around the partner, on the side of
    /// the robot.
    pub fn goal_for(&self, p: &[f64; 2], ee: &[f64; 3]) -> [f64; 3] {
        let (dx, dy) = (ee[0] - p[0], ee[1] - p[1]);
        let d = dx.hypot(dy).max(1e-9);
        [
            p[0] + dx / d * self.goal_radius,
            p[1] + dy / d * self.goal_radius,
            ee[2],
        ]
    }

    /// One step (100 Hz).
    pub fn step(&mut self, input: &FollowMeInput) -> FollowMeOutput {
        let pressed = input.button && !self.button_was;
        self.button_was = input.button;
        let c = self.cfg;
        let mut out = FollowMeOutput {
            mode: self.mode,
            new_goal: None,
            whole_body: false,
            eta: [c.eta_base_locomotion, c.eta_arm],
            nullspace_scale: 1.0,
            hold_pose: false,
            hand: None,
            start_place: false,
            start_return: false,
        };
        // A non-finite input is no partner and no force.
        let partner = input.partner.filter(|p| p.iter().all(|v| v.is_finite()));
        // Far enough to follow, and seen (not only predicted) there.
        let far = partner.is_some_and(|p| xy_distance(&p, &input.ee_position) > c.delta_human)
            && input.partner_unseen <= c.arrival_unseen;
        // In the zone, or walking into it within the lookahead.
        let v = input.partner_velocity;
        let near = partner.is_some_and(|p| {
            let ahead = if v.iter().all(|x| x.is_finite()) {
                [p[0] + v[0] * c.zone_lookahead, p[1] + v[1] * c.zone_lookahead]
            } else {
                p
            };
            xy_distance(&p, &input.ee_position).min(xy_distance(&ahead, &input.ee_position)) <= c.delta_human
        });
        // Reached: a worker standing at the camera's near edge is glimpsed there and placed from
        // one leg in between: not a departure unless they move off or away.
        let walked_off = far
            && partner.is_some_and(|p| {
                self.reached_at.is_none_or(|at| xy_distance(&p, &at) > c.delta_human)
                    || xy_distance(&p, &input.ee_position) > c.arrival_range
            });
        self.missing = if partner.is_some() {
            0
        } else {
            self.missing.saturating_add(1)
        };
        let lost_far = self
            .last_partner
            .is_some_and(|p| xy_distance(&p, &input.ee_position) > c.arrival_range);
        let arrived = !lost_far && self.last_partner.is_some() && input.partner_unseen > c.arrival_unseen;
        // Placed far off, but not by the camera: turn to look.
        let out_of_view = partner.is_some_and(|p| xy_distance(&p, &input.ee_position) > c.arrival_range)
            && input.partner_unseen > c.arrival_unseen;
        self.last_partner = partner.or(self.last_partner);
        let up = input.planner_up && input.vision_up;
        let search_steps = (c.search_timeout * 100.0).round() as u32;
        match (partner, self.still_anchor) {
            (Some(p), Some(a)) if xy_distance(&p, &a) <= c.settle_radius => {
                self.still_steps = self.still_steps.saturating_add(1);
            }
            (Some(p), _) => {
                self.still_anchor = Some(p);
                self.still_steps = 0;
            }
            (None, _) => {}
        }
        self.mode = match self.mode {
            FollowMode::Visual | FollowMode::Search if near || arrived || !up => FollowMode::Haptic,
            FollowMode::Visual if self.missing > c.loss_debounce_steps && lost_far => {
                self.search_steps = 0;
                out.new_goal = Some(input.ee_position);
                FollowMode::Search
            }
            FollowMode::Visual if self.missing > c.loss_debounce_steps => FollowMode::Haptic,
            FollowMode::Visual => FollowMode::Visual,
            FollowMode::Search if far => FollowMode::Visual,
            FollowMode::Search if self.search_steps >= search_steps => FollowMode::Haptic,
            FollowMode::Search => {
                self.search_steps += 1;
                FollowMode::Search
            }
            FollowMode::Haptic if pressed => {
                out.hand = Some(true);
                FollowMode::Manipulation(PrimitiveStep::Grasp)
            }
            FollowMode::Haptic if walked_off && up && self.still(input) => FollowMode::Visual,
            FollowMode::Haptic if out_of_view && up && self.still(input) => {
                self.search_steps = 0;
                out.new_goal = Some(input.ee_position);
                FollowMode::Search
            }
            FollowMode::Haptic => FollowMode::Haptic,
            FollowMode::Manipulation(step) => match step {
                PrimitiveStep::Grasp if input.hand_closed => {
                    out.start_place = true;
                    FollowMode::Manipulation(PrimitiveStep::Place)
                }
                PrimitiveStep::Place if input.ee_force.is_finite() && input.ee_force > c.f_th => {
                    FollowMode::Manipulation(PrimitiveStep::Stopped)
                }
                PrimitiveStep::Place if input.trajectory_done => {
                    out.hand = Some(false);
                    FollowMode::Manipulation(PrimitiveStep::Release)
                }
                PrimitiveStep::Stopped => {
                    // Stopped on contact: release where it is.
                    out.hand = Some(false);
                    FollowMode::Manipulation(PrimitiveStep::Release)
                }
                PrimitiveStep::Release if input.hand_open => {
                    out.start_return = true;
                    FollowMode::Manipulation(PrimitiveStep::Return)
                }
                PrimitiveStep::Return if input.trajectory_done => FollowMode::Haptic,
                other => FollowMode::Manipulation(other),
            },
        };
        match self.mode {
            FollowMode::Visual => {
                out.whole_body = true;
                if let Some(p) = partner {
                    let from_goal = self.goal_partner.map_or(f64::INFINITY, |g| xy_distance(&g, &p));
                    let settled = self.still_steps >= c.settle_steps && from_goal > c.settle_goal_change;
                    if from_goal > c.delta_goal || settled {
                        let goal = self.goal_for(&p, &input.ee_position);
                        self.goal = Some(goal);
                        self.goal_partner = Some(p);
                        out.new_goal = Some(goal);
                    }
                }
            }
            FollowMode::Search => {
                out.whole_body = true;
                self.goal_partner = None;
            }
            FollowMode::Haptic => {
                out.hold_pose = true;
                // A new visual phase starts from a fresh goal.
                self.goal_partner = None;
            }
            FollowMode::Manipulation(step) => {
                out.whole_body = true;
                out.eta = [c.eta_base_manipulation, c.eta_arm];
                out.nullspace_scale = 0.0;
                out.hold_pose = matches!(
                    step,
                    PrimitiveStep::Grasp | PrimitiveStep::Stopped | PrimitiveStep::Release
                );
            }
        }
        // Haptic guidance where following ended: the partner is reached, where they were last
        // placed.
        if self.mode != FollowMode::Haptic {
            self.reached_at = None;
        } else if out.mode.follows_plan() {
            self.reached_at = self.last_partner;
        }
        out.mode = self.mode;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mode_codes_round_trip_and_reject_unknown() {
        for (c, m) in FollowMode::ALL.iter().enumerate() {
            assert_eq!(m.code(), c as u32);
            assert_eq!(FollowMode::from_code(c as u32), Some(*m));
        }
        assert_eq!(FollowMode::from_code(8), None);
        assert_eq!(FollowMode::from_code(7), Some(FollowMode::Search));
        assert_eq!(FollowMode::Manipulation(PrimitiveStep::Release).name(), "release");
    }

    fn input() -> FollowMeInput {
        FollowMeInput {
            ee_position: [0.5, 0.0, 0.9],
            partner_unseen: 0.0,
            ..FollowMeInput::default()
        }
    }

    #[test]
    fn a_partner_walking_into_the_zone_is_in_it_a_lookahead_early() {
        let c = FollowMeConfig::default();
        // The hand at (0.5, 0); the partner 0.65 m ahead of it, standing or walking.
        let mode_with = |velocity: [f64; 2]| {
            let mut m = FollowMe::new(c);
            let mut i = input();
            i.partner = Some([1.15, 0.0]);
            assert_eq!(m.step(&i).mode, FollowMode::Visual);
            i.partner_velocity = velocity;
            m.step(&i).mode
        };
        assert_eq!(mode_with([0.0, 0.0]), FollowMode::Visual, "standing outside the zone");
        // Toward the hand at 0.6 m/s: within 0.5 m in 0.25 s, inside the lookahead.
        assert!(c.zone_lookahead > 0.25);
        assert_eq!(mode_with([-0.6, 0.0]), FollowMode::Haptic, "walking in");
        // Away, or across at a distance where the lookahead keeps them out of the zone.
        assert_eq!(mode_with([0.6, 0.0]), FollowMode::Visual, "walking away");
        assert_eq!(mode_with([0.0, 1.0]), FollowMode::Visual, "walking across");
        assert_eq!(mode_with([f64::NAN, 0.0]), FollowMode::Visual, "no velocity");
    }

    #[test]
    fn far_partner_visual_near_partner_haptic_and_goals_on_the_safety_circle() {
        let mut m = FollowMe::new(FollowMeConfig::default());
        let mut i = input();
        assert_eq!(m.step(&i).mode, FollowMode::Haptic, "nobody tracked: wait");
        i.partner = Some([4.5, 0.0]);
        let out = m.step(&i);
        assert_eq!(out.mode, FollowMode::Visual);
        let g = out.new_goal.unwrap();
        assert!(
            (g[0] - 3.8).abs() < 1e-12 && g[1].abs() < 1e-12,
            "0.7 m short of the partner: {g:?}"
        );
        // The partner moves 1 m: no new goal; 1.6 m: a new one.
        i.partner = Some([5.5, 0.0]);
        assert!(m.step(&i).new_goal.is_none());
        i.partner = Some([6.1, 0.0]);
        assert!(m.step(&i).new_goal.is_some());
        // Within delta_human: haptic.
        i.partner = Some([0.8, 0.2]);
        assert_eq!(m.step(&i).mode, FollowMode::Haptic);
    }

    #[test]
    fn haptic_guidance_lasts_while_the_robot_moves_or_nobody_is_tracked() {
        let mut m = FollowMe::new(FollowMeConfig::default());
        let mut i = input();
        i.partner = Some([3.0, 0.0]);
        i.hand_speed = 0.3;
        assert_eq!(m.step(&i).mode, FollowMode::Haptic, "moving: stay in haptic guidance");
        i.hand_speed = 0.0;
        i.base_speed = [0.2, 0.0];
        assert_eq!(m.step(&i).mode, FollowMode::Haptic);
        i.base_speed = [0.0; 2];
        i.partner = Some([f64::NAN, 0.0]);
        assert_eq!(m.step(&i).mode, FollowMode::Haptic, "a NaN partner is no partner");
        i.partner = Some([3.0, 0.0]);
        assert_eq!(m.step(&i).mode, FollowMode::Visual, "still and far: follow");
    }

    #[test]
    fn a_dropped_frame_is_not_a_loss_but_a_loss_stops_the_robot() {
        let mut m = FollowMe::new(FollowMeConfig::default());
        let mut i = input();
        i.partner = Some([3.0, 0.0]);
        assert_eq!(m.step(&i).mode, FollowMode::Visual);
        i.partner = None;
        for _ in 0..50 {
            assert_eq!(m.step(&i).mode, FollowMode::Visual, "within the debounce");
        }
        let out = m.step(&i);
        assert_eq!(out.mode, FollowMode::Search, "lost 2.5 m off: look for them");
        assert_eq!(out.new_goal, Some(i.ee_position), "turning where the hand is");
        assert_eq!(m.last_partner(), Some([3.0, 0.0]), "toward where they were");
        i.base_speed = [0.0, 0.3];
        i.partner = Some([3.0, 1.0]);
        assert_eq!(
            m.step(&i).mode,
            FollowMode::Visual,
            "found far off while turning: follow"
        );
        // Lost again, and not found: haptic guidance after the search's timeout.
        i.partner = None;
        let timeout = (FollowMeConfig::default().search_timeout * 100.0) as usize;
        for _ in 0..=50 + timeout {
            assert_ne!(m.step(&i).mode, FollowMode::Haptic, "searching");
        }
        assert_eq!(m.step(&i).mode, FollowMode::Haptic, "not found: wait for them");
        i.base_speed = [0.0; 2];
        i.partner = Some([3.0, 0.0]);
        assert_eq!(m.step(&i).mode, FollowMode::Visual, "found again, robot still: resume");
    }

    #[test]
    fn a_partner_placed_out_of_the_cameras_view_is_looked_for_from_haptic_guidance() {
        let mut m = FollowMe::new(FollowMeConfig::default());
        let mut i = input();
        // The laser places them 2 m off; the camera has not seen them for 5 s.
        i.partner = Some([1.0, -2.0]);
        i.partner_unseen = 5.0;
        i.hand_speed = 0.05;
        assert_eq!(m.step(&i).mode, FollowMode::Haptic, "the arm still moving: wait");
        i.hand_speed = 0.0;
        let out = m.step(&i);
        assert_eq!(out.mode, FollowMode::Search, "still: turn to look");
        assert_eq!(out.new_goal, Some(i.ee_position));
        i.partner_unseen = 0.05;
        assert_eq!(m.step(&i).mode, FollowMode::Visual, "in view: follow");
        // Out of view but close: no search.
        let mut m = FollowMe::new(FollowMeConfig::default());
        i.partner = Some([1.2, 0.0]);
        i.partner_unseen = 5.0;
        assert_eq!(m.step(&i).mode, FollowMode::Haptic);
    }

    #[test]
    fn a_partner_lost_close_to_the_hand_has_been_reached() {
        let mut m = FollowMe::new(FollowMeConfig::default());
        let mut i = input();
        i.partner = Some([3.0, 0.0]);
        assert_eq!(m.step(&i).mode, FollowMode::Visual);
        // They walk up toward the hand and leave the camera's view 1 m from it.
        i.partner = Some([1.5, 0.0]);
        assert_eq!(m.step(&i).mode, FollowMode::Visual);
        i.partner_unseen = 0.1;
        assert_eq!(m.step(&i).mode, FollowMode::Visual, "a frame dropped");
        i.partner_unseen = 0.4;
        assert_eq!(m.step(&i).mode, FollowMode::Haptic, "arrived: no search");
        // Glimpsed again where they stand, at the camera's near edge, outside the zone: still
        // reached. Seen walking off past the arrival range: followed again.
        // (The hand at (0.5, 0).)
        i.partner = Some([1.25, 0.0]);
        i.partner_unseen = 0.0;
        for _ in 0..50 {
            assert_eq!(
                m.step(&i).mode,
                FollowMode::Haptic,
                "a glimpse at 0.75 m is no departure"
            );
        }
        i.partner = Some([1.8, 0.0]);
        assert_eq!(m.step(&i).mode, FollowMode::Visual);
        // Reached again; they step aside, 0.6 m from where they stood, 0.9 m from the hand:
        // followed (to be met where they now stand).
        i.partner = Some([1.4, 0.0]);
        assert_eq!(m.step(&i).mode, FollowMode::Visual);
        i.partner_unseen = 0.4;
        assert_eq!(m.step(&i).mode, FollowMode::Haptic);
        i.partner = Some([1.2, -0.55]);
        i.partner_unseen = 0.0;
        assert_eq!(m.step(&i).mode, FollowMode::Visual);
    }

    #[test]
    fn a_planner_or_a_vision_that_stops_answering_ends_visual_guidance_at_once() {
        for down in [
            |i: &mut FollowMeInput, up: bool| i.planner_up = up,
            |i: &mut FollowMeInput, up: bool| i.vision_up = up,
        ] {
            let mut m = FollowMe::new(FollowMeConfig::default());
            let mut i = input();
            i.partner = Some([3.0, 0.0]);
            assert_eq!(m.step(&i).mode, FollowMode::Visual);
            down(&mut i, false);
            assert_eq!(m.step(&i).mode, FollowMode::Haptic, "stop, no debounce");
            for _ in 0..100 {
                assert_eq!(m.step(&i).mode, FollowMode::Haptic, "no visual guidance without it");
            }
            down(&mut i, true);
            assert_eq!(m.step(&i).mode, FollowMode::Visual, "it is back: follow");
        }
    }

    #[test]
    fn the_button_runs_the_primitive_and_a_contact_stops_it() {
        let mut m = FollowMe::new(FollowMeConfig::default());
        let mut i = input();
        i.button = true;
        let out = m.step(&i);
        assert_eq!(out.mode, FollowMode::Manipulation(PrimitiveStep::Grasp));
        assert_eq!(out.hand, Some(true));
        i.hand_closed = true;
        i.hand_open = false;
        let out = m.step(&i);
        assert!(out.start_place && out.whole_body && out.nullspace_scale == 0.0);
        assert!((out.eta[0] - 8f64.sqrt()).abs() < 1e-12);
        i.ee_force = 7.5;
        assert_eq!(m.step(&i).mode, FollowMode::Manipulation(PrimitiveStep::Stopped));
        let out = m.step(&i);
        assert_eq!(
            (out.mode, out.hand),
            (FollowMode::Manipulation(PrimitiveStep::Release), Some(false))
        );
        i.hand_open = true;
        i.hand_closed = false;
        assert!(m.step(&i).start_return);
        i.trajectory_done = true;
        // The button is still held: it must be released and pressed again to act.
        assert_eq!(m.step(&i).mode, FollowMode::Haptic);
        assert_eq!(
            m.step(&i).mode,
            FollowMode::Haptic,
            "a held button does not restart the primitive"
        );
    }
}
