//! What a run records, whichever runner ran it (the lockstep or the processes on the
//! runtime): the observer that turns what the robot and the world did in one tick into the
//! recording's rows, the plots' trace and the report's figures.

use moca_hal::devices::GripState;
use moca_hal::sim::world::Scenario;
use moca_msgs::SimTruth;
use moca_runtime::msg::{Distribution, LoopStatsMsg};
use moca_tasks::followme::separation::SeparationMode;
use moca_tasks::followme::{FollowMeConfig, FollowMode};
use moca_tasks::planning::costmap::Box2;
use moca_tasks::planning::goal::Pose6;
use moca_tasks::vision::tracker::PartnerState;
use moca_tasks::vision::HumanEstimate;
use serde::Serialize;

/// The robot has arrived when its end effector is within `delta_safety` + this of the
/// partner at their final place (m), as the end-to-end test asks.
pub const ARRIVAL_SLACK: f64 = 0.3;
/// Standard gravity (m/s^2).
const GRAVITY: f64 = 9.80665;

/// Magic of a recording file, then the number of f64 per record (u32 LE), then records.
pub const RECORDING_MAGIC: &[u8; 8] = b"MOCASIM1";

/// The recorded columns, in order (one f64 each, little-endian).
pub const RECORD_COLUMNS: [&str; 62] = [
    "t",
    "base_x",
    "base_y",
    "base_yaw",
    "odom_x",
    "odom_y",
    "odom_yaw",
    "q1",
    "q2",
    "q3",
    "q4",
    "q5",
    "q6",
    "q7",
    "dq1",
    "dq2",
    "dq3",
    "dq4",
    "dq5",
    "dq6",
    "dq7",
    "tcp_x",
    "tcp_y",
    "tcp_z",
    "tau1",
    "tau2",
    "tau3",
    "tau4",
    "tau5",
    "tau6",
    "tau7",
    "base_torque_x",
    "base_torque_y",
    "base_torque_yaw",
    "push_x",
    "push_y",
    "push_z",
    "collisions",
    "partner_step",
    "toolbox",
    "gripper",
    "mode",
    "partner_x",
    "partner_y",
    "partner_yaw",
    "tracked",
    "tracked_x",
    "tracked_y",
    "goal_x",
    "goal_y",
    "ee_force",
    "ee_fx",
    "ee_fy",
    "ee_fz",
    "ee_des_x",
    "ee_des_y",
    "base_ref_x",
    "base_ref_y",
    "base_ref_yaw",
    "loc_x",
    "loc_y",
    "loc_yaw",
];

/// A run's summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Simulated time (s).
    pub simulated_s: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Collisions of the base's footprint.
    pub collisions: u32,
    /// Time in collision (s).
    pub collision_s: f64,
    /// Distance the base travelled (m).
    pub base_travel_m: f64,
    /// The partner's script step at the end.
    pub partner_step: usize,
    /// Arm cycles whose law failed (safe command sent).
    pub law_failures: u64,
    /// Arm cycles where the safety stage flagged a fault.
    pub safety_faults: u64,
    /// Largest push of the partner on the hand (N).
    pub max_push_n: f64,
    /// Records written.
    pub records: u64,
    /// Vision estimates published (10 Hz).
    pub vision_estimates: u64,
    /// Of those, with the partner tracked (seen in that frame).
    pub partner_tracked: u64,
    /// Times the published partner identity changed.
    pub partner_switches: u64,
    /// Median and 95th percentile of the tracked neck's error against the truth (m).
    pub neck_error_m: [f64; 2],
    /// Median and 95th percentile of the partner's floor position's error, tracked or coasting,
    /// against the truth relative to the robot (placed from the odometry's pose: the drift
    /// taken out) (m).
    pub position_error_m: [f64; 2],
    /// Median and 95th percentile of the odometry's position error against the base's true
    /// pose (m), sampled every 10 ms of the run.
    pub odometry_error_m: [f64; 2],
    /// The same of its heading error (degrees).
    pub odometry_heading_error_deg: [f64; 2],
    /// Median and 95th percentile of the localization's position error against the truth
    /// (m), sampled with the odometry's; NaN when the localization did not run.
    pub localization_error_m: [f64; 2],
    /// The same of its heading error (degrees).
    pub localization_heading_error_deg: [f64; 2],
    /// The largest localization position error over the run (m; NaN when it did not run).
    pub localization_max_error_m: f64,
    /// How the goal's distance from the partner was chosen: `fixed` or `iso_ts_15066`.
    pub separation_mode: &'static str,
    /// In visual guidance, the smallest margin of the true separation (the nearer of the end
    /// effector and the footprint to the partner) over the protective separation distance the
    /// robot computed (m; negative: inside it; infinite when never computed).
    pub min_separation_margin_m: f64,
    /// Time in visual guidance with the true separation below the protective separation
    /// distance (s).
    pub below_protective_s: f64,
    /// Of that time, with the base moving toward the partner faster than
    /// [`STILL_TOWARD`] (s): what speed and separation monitoring must prevent (a robot at
    /// rest inside S_p is what it asks for).
    pub approaching_inside_protective_s: f64,
    /// The base's fastest true speed toward the partner while the separation was below the
    /// protective separation distance in visual guidance (m/s; 0 if it never was) ...
    pub approach_inside_protective_m_s: f64,
    /// ... and when (s).
    pub approach_inside_protective_at_s: f64,
    /// Times a goal was turned to face the partner again.
    pub refaces: u64,
    /// The goals sent: when (s), x, y (the end effector's, m).
    pub goals_sent: Vec<[f64; 3]>,
    /// Replans that failed.
    pub plan_failures: u64,
    /// Base cycles the collision monitor slowed.
    pub monitor_stops: u64,
    /// Base cycles past the base's speed limits (measured, or the command before its last
    /// check).
    pub base_limit_faults: u64,
    /// Where the toolbox ended (resting, in_hand, on_carriage).
    pub toolbox: String,
    /// Every mode the follow-me machine entered, with when (s).
    pub timeline: Vec<ModeChange>,
    /// Smallest clearance of the base's footprint to an obstacle (m, 0: touching).
    pub min_obstacle_clearance_m: f64,
    /// Smallest clearance of the footprint to the partner's body (m).
    pub min_partner_clearance_m: f64,
    /// Smallest x-y distance from the end effector to the partner in visual guidance (m;
    /// the interaction zone is `delta_human`). Infinite if never in visual guidance.
    pub min_visual_partner_distance_m: f64,
    /// The end effector's x-y distance to the partner at the end (m).
    pub final_partner_distance_m: f64,
    /// The partner's impulse in haptic guidance from the estimated end-effector force, as the
    /// paper computes it (N s).
    pub haptic_impulse_ns: f64,
    /// The same from the push the sim's partner applied (N s).
    pub haptic_push_impulse_ns: f64,
    /// When the hand took the toolbox (s), if it did.
    pub grasp_s: Option<f64>,
    /// When the robot first came within `delta_safety + 0.3` m of the partner at their final
    /// place (s), if it did.
    pub arrival_s: Option<f64>,
    /// Carrying the toolbox by hand over the same time, from the grasp to the arrival (or to the
    /// end): m g T (N s).
    pub by_hand_impulse_ns: f64,
    /// Wall-clock compute time of each task's step in the lockstep process (it has no
    /// periodic loops to wake: wake-up latency does not apply); empty on the runtime.
    pub compute: Vec<TaskTiming>,
    /// Every process's loop statistics, on the multi-process runtime; empty in the lockstep.
    pub loops: Vec<LoopReport>,
    /// Every process of the multi-process runtime and its exits; empty in the lockstep.
    pub processes: Vec<ProcessReport>,
    /// The faults injected into the run (`moca sim --fault`).
    pub faults: Vec<FaultReport>,
    /// The arm's round trips over FCI, as the virtual Panda serving the world's arm counted
    /// them; none when the arm is not behind the protocol.
    pub fci: Option<FciReport>,
    /// The base's round trip over DDS, as the simulated driver serving the world's base
    /// measured it; none when the base is not behind ROS 2.
    pub ros2: Option<Ros2Report>,
    /// Collisions of the footprint: when, where, what.
    pub hits: Vec<HitReport>,
    /// Sampled signals for the plots (every `trace_every` ticks; not serialised).
    #[serde(skip)]
    pub trace: Vec<TracePoint>,
    /// The 3D scene's samples (10 Hz; not serialised).
    #[serde(skip)]
    pub scene: Vec<SceneSample>,
}

/// What the 3D scene shows of one instant beyond the recording's rows (10 Hz): the laser's
/// scan and the partner's skeleton as the vision tracked it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SceneSample {
    /// Sim time (s).
    pub t: f64,
    /// The newest scan, in the laser's frame.
    pub scan: Option<ScanSample>,
    /// The tracked partner's keypoints in the world (m; NaN where not valid), when the
    /// latest estimate saw them.
    pub tracked: Option<[[f32; 3]; moca_tasks::vision::KEYPOINTS]>,
}

/// A laser scan, as [`SceneSample`] keeps it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ScanSample {
    /// Angle of the first beam and between beams (rad).
    pub angle_min: f64,
    /// See `angle_min`.
    pub angle_increment: f64,
    /// Maximum range (m).
    pub range_max: f64,
    /// Ranges (m; infinite: nothing within range).
    pub ranges: Vec<f32>,
}

/// A mode the follow-me machine entered.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModeChange {
    /// When (s).
    pub t: f64,
    /// visual, haptic, grasp, place, stopped, release, return.
    pub mode: &'static str,
}

/// One task's compute time per step (ns).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TaskTiming {
    /// The task.
    pub task: &'static str,
    /// Its rate (Hz).
    pub rate_hz: f64,
    /// Steps timed, min, p50, p99, p99.9, max (ns).
    pub count: u64,
    /// See `count`.
    pub min_ns: u64,
    /// See `count`.
    pub p50_ns: u64,
    /// See `count`.
    pub p99_ns: u64,
    /// See `count`.
    pub p999_ns: u64,
    /// See `count`.
    pub max_ns: u64,
}

/// A collision of the footprint.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct HitReport {
    /// When (s).
    pub t: f64,
    /// The base's true pose (x, y, yaw).
    pub pose: [f64; 3],
    /// What it touched: `obstacle[i]`, `partner` or `walker[i]`.
    pub with: String,
}

/// Signals sampled for the plots.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TracePoint {
    /// Sim time (s).
    pub t: f64,
    /// The base's true pose.
    pub base: [f64; 3],
    /// The end effector (x, y).
    pub ee: [f64; 2],
    /// The planned end effector in visual guidance (NaN otherwise).
    pub ee_planned: [f64; 2],
    /// The planned base in visual guidance (NaN otherwise).
    pub base_planned: [f64; 2],
    /// The partner's true position.
    pub partner: [f64; 2],
    /// The partner as tracked (NaN when not seen in the latest estimate).
    pub tracked: [f64; 2],
    /// x-y distance from the end effector to the partner (truth, m).
    pub distance: f64,
    /// The protective separation distance the robot computed (m; NaN when none).
    pub protective: f64,
    /// Norm of the joint velocities (rad/s).
    pub joint_speed: f64,
    /// Norm of the estimated end-effector force (N).
    pub ee_force: f64,
    /// The estimated end-effector force, world x, y, z (N).
    pub ee_force_xyz: [f64; 3],
    /// The partner tracked in the latest estimate.
    pub partner_tracked: bool,
    /// The follow-me mode (its code, see `FollowMode::code`).
    pub mode: f64,
    /// The partner's script step.
    pub partner_step: usize,
}

/// The arm's round trips over FCI, as the robot's side counted them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FciReport {
    /// States sent while the torque motion ran.
    pub motion_states: u64,
    /// Of those, answered in time by a command for that state.
    pub answered: u64,
    /// Unanswered (the robot kept the last torque).
    pub lost: u64,
    /// Commands too late or for another state.
    pub late: u64,
    /// Datagrams that were not a command.
    pub malformed: u64,
    /// Reflexes.
    pub reflexes: u64,
    /// The lowest and the mean `control_command_success_rate` the robot reported.
    pub success_rate: [f64; 2],
}

impl FciReport {
    /// The report of the robot's counts.
    pub fn of(m: &moca_msgs::FciStats) -> Self {
        Self {
            motion_states: m.motion_states,
            answered: m.answered,
            lost: m.motion_states.saturating_sub(m.answered),
            late: m.late,
            malformed: m.malformed,
            reflexes: m.reflexes,
            success_rate: [m.lowest_success_rate, m.mean_success_rate],
        }
    }

    /// The share of states answered in time.
    pub fn answered_share(&self) -> f64 {
        if self.motion_states == 0 {
            0.0
        } else {
            self.answered as f64 / self.motion_states as f64
        }
    }
}

/// The base's round trip over DDS, as the simulated Robotnik driver measured it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Ros2Report {
    /// Twists the driver took.
    pub twists: u64,
    /// Twists it refused (not finite, or absurd).
    pub refused: u64,
    /// Twist samples that did not decode.
    pub malformed: u64,
    /// Peers on the driver's topics that announced another type.
    pub wrong_type_peers: u64,
    /// Times the driver's watchdog stopped the base.
    pub watchdog_stops: u64,
    /// Odometry messages sent from the first the base took (before it, DDS had not matched
    /// the base's reader).
    pub odometry: u64,
    /// Of those, seen to reach the base.
    pub odometry_seen: u64,
    /// Commands whose command-to-odometry latency was measured.
    pub round_trips: u64,
    /// A twist's delivery, base loop to driver: p50, p99, max (us).
    pub command_us: [f64; 3],
    /// An odometry message's delivery, driver to base: p50, p99, max (us).
    pub odometry_us: [f64; 3],
    /// Command to odometry, base loop to the base holding odometry measured after the driver
    /// took the command: p50, p99, max (us).
    pub command_to_odometry_us: [f64; 3],
}

impl Ros2Report {
    /// The report of the driver's counts and latencies.
    pub fn of(m: &moca_msgs::Ros2Stats) -> Self {
        Self {
            twists: m.twists,
            refused: m.refused,
            malformed: m.malformed,
            wrong_type_peers: m.wrong_type_peers,
            watchdog_stops: m.watchdog_stops,
            odometry: m.odometry,
            odometry_seen: m.odometry_seen,
            round_trips: m.round_trips,
            command_us: m.command_us,
            odometry_us: m.odometry_us,
            command_to_odometry_us: m.command_to_odometry_us,
        }
    }
}

/// One exit of a process of the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProcessExitReport {
    /// When, in seconds since the processes started.
    pub at_s: f64,
    /// The pid that exited.
    pub pid: u32,
    /// Its exit code, if it exited.
    pub code: Option<i32>,
    /// The signal that killed it, if one did.
    pub signal: Option<i32>,
    /// How, in words (`exited with code 1`, `killed by signal 9 (SIGKILL)`).
    pub how: String,
    /// The supervisor started it again.
    pub restarted: bool,
}

/// A fault injected into the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultReport {
    /// The node.
    pub node: String,
    /// `killed` or `frozen`.
    pub kind: String,
    /// When it was asked for (simulated s).
    pub at_s: f64,
    /// How long a freeze lasts (s).
    pub for_s: Option<f64>,
    /// When it was injected (simulated s): `at_s` in the lockstep; in the processes, the
    /// recorder's newest sample when it signalled the node's process.
    pub injected_at_s: f64,
    /// The process signalled (none in the lockstep).
    pub pid: Option<u32>,
}

/// One process of the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProcessReport {
    /// Its name (the node's, or the device server's).
    pub name: String,
    /// Times it was restarted.
    pub restarts: u32,
    /// Its exits in order; the last is how it ended.
    pub exits: Vec<ProcessExitReport>,
}

impl ProcessReport {
    /// It ended with anything but exit code 0 (a restart did not bring it back to a clean end).
    pub fn failed(&self) -> bool {
        self.exits.last().is_none_or(|e| e.code != Some(0))
    }

    /// Its first exit that was not a clean one, if any.
    pub fn first_failure(&self) -> Option<&ProcessExitReport> {
        self.exits.iter().find(|e| e.code != Some(0))
    }
}

/// One loop's statistics on the runtime.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoopReport {
    /// The loop (its process).
    pub name: String,
    /// Its rate (Hz).
    pub rate_hz: f64,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles that ended after the next deadline.
    pub overruns: u64,
    /// Periods skipped after an overrun.
    pub missed_periods: u64,
    /// Wake-up latency: wake-up minus deadline (ns).
    pub wakeup: Distribution,
    /// Compute time of the step (ns).
    pub compute: Distribution,
    /// SCHED_FIFO priority, 0 when not real-time.
    pub priority: u32,
}

impl LoopReport {
    /// The report of a loop's statistics message.
    pub fn of(m: &LoopStatsMsg) -> Self {
        Self {
            name: m.name_str().to_owned(),
            rate_hz: if m.period_ns > 0 { 1e9 / m.period_ns as f64 } else { 0.0 },
            cycles: m.cycles,
            overruns: m.overruns,
            missed_periods: m.missed_periods,
            wakeup: m.wakeup,
            compute: m.compute,
            priority: m.priority,
        }
    }

    /// Overruns per cycle.
    pub fn overrun_share(&self) -> f64 {
        self.overruns as f64 / self.cycles.max(1) as f64
    }
}

/// What the follow-me process last decided, as the observer sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowMeView {
    /// The mode.
    pub mode: FollowMode,
    /// The end-effector goal of visual guidance.
    pub goal: Option<Pose6>,
    /// Goals sent so far.
    pub goals: u32,
    /// Goals turned to face the partner again so far.
    pub refaces: u32,
}

/// Everything one tick shows: the world's truth and what each process last published.
#[derive(Debug, Clone, Copy)]
pub struct Observation {
    /// The world (after the tick's step).
    pub truth: SimTruth,
    /// The base's odometry, when fresh.
    pub odometry: Option<[f64; 3]>,
    /// The base's pose on the map as the localization places it (its correction on the
    /// odometry), when it runs and is fresh.
    pub localized: Option<[f64; 3]>,
    /// The protective separation distance the follow-me machine computed, when it placed a
    /// partner.
    pub protective_separation: Option<f64>,
    /// The mode the arm tracks (before the follow-me process's first step: its initial one).
    pub mode: FollowMode,
    /// The follow-me process's output, once it has stepped.
    pub followme: Option<FollowMeView>,
    /// The vision's latest estimate.
    pub estimate: Option<HumanEstimate>,
    /// The arm's torque command (Nm).
    pub tau: [f64; 7],
    /// The arm's torque on the base's virtual joints.
    pub base_torque: [f64; 3],
    /// The estimated end-effector wrench.
    pub ee_wrench: [f64; 6],
    /// The arm's target position when it is in the world (a planned trajectory or a hold).
    pub target_world: Option<[f64; 3]>,
    /// The planner's base reference (x, y, yaw), when there is one.
    pub base_reference: Option<[f64; 3]>,
    /// The hand.
    pub gripper: GripState,
}

/// The observer of a run: fed every tick (or every sample of a recorder), it keeps the
/// report's figures and builds the recording's rows and the plots' trace.
#[derive(Debug, Clone)]
pub struct RunObserver {
    report: RunReport,
    delta_safety: f64,
    toolbox_mass: f64,
    partner_height: f64,
    final_step: usize,
    partner_id: u32,
    goals_seen: u32,
    neck_errors: Vec<f64>,
    position_errors: Vec<f64>,
    /// Position and heading errors of the odometry and of the localization, every
    /// [`POSE_ERROR_EVERY_NS`].
    pose_errors: [Vec<f64>; 4],
    next_pose_error_ns: u64,
    footprint: [f64; 2],
    last_base: Option<[f64; 3]>,
}

/// A base slower than this toward the partner (m/s) is at rest for speed and separation
/// monitoring: the odometry's noise and the admittance's last creep.
pub const STILL_TOWARD: f64 = 0.05;

/// The pose errors are sampled every this many ns of simulated time (100 Hz).
pub const POSE_ERROR_EVERY_NS: u64 = 10_000_000;

impl Observation {
    /// Where the robot believes its base is on the map: the localization's pose, or the
    /// odometry's without it.
    pub fn believed(&self) -> [f64; 3] {
        self.localized.or(self.odometry).unwrap_or_default()
    }
}

/// The position (m) and heading (rad) error of `pose` against `truth`.
fn pose_error(pose: &[f64; 3], truth: &[f64; 3]) -> (f64, f64) {
    let d = moca_tasks::localization::filter::wrap(pose[2] - truth[2]);
    ((pose[0] - truth[0]).hypot(pose[1] - truth[1]), d.abs())
}

impl RunObserver {
    /// For a run of `scenario` with `seed` and the follow-me parameters `followme`.
    pub fn new(scenario: &Scenario, seed: u64, followme: &FollowMeConfig) -> Self {
        Self {
            report: RunReport {
                scenario: scenario.name.clone(),
                seed,
                simulated_s: 0.0,
                ticks: 0,
                collisions: 0,
                collision_s: 0.0,
                base_travel_m: 0.0,
                partner_step: 0,
                law_failures: 0,
                safety_faults: 0,
                max_push_n: 0.0,
                records: 0,
                vision_estimates: 0,
                partner_tracked: 0,
                partner_switches: 0,
                neck_error_m: [f64::NAN; 2],
                position_error_m: [f64::NAN; 2],
                odometry_error_m: [f64::NAN; 2],
                odometry_heading_error_deg: [f64::NAN; 2],
                localization_error_m: [f64::NAN; 2],
                localization_heading_error_deg: [f64::NAN; 2],
                localization_max_error_m: f64::NAN,
                separation_mode: match followme.separation {
                    SeparationMode::Fixed => "fixed",
                    SeparationMode::IsoTs15066 => "iso_ts_15066",
                },
                min_separation_margin_m: f64::INFINITY,
                below_protective_s: 0.0,
                approaching_inside_protective_s: 0.0,
                approach_inside_protective_m_s: 0.0,
                approach_inside_protective_at_s: f64::NAN,
                refaces: 0,
                goals_sent: Vec::new(),
                plan_failures: 0,
                monitor_stops: 0,
                base_limit_faults: 0,
                toolbox: String::new(),
                timeline: Vec::new(),
                min_obstacle_clearance_m: f64::INFINITY,
                min_partner_clearance_m: f64::INFINITY,
                min_visual_partner_distance_m: f64::INFINITY,
                final_partner_distance_m: f64::NAN,
                haptic_impulse_ns: 0.0,
                haptic_push_impulse_ns: 0.0,
                grasp_s: None,
                arrival_s: None,
                by_hand_impulse_ns: 0.0,
                compute: Vec::new(),
                loops: Vec::new(),
                processes: Vec::new(),
                faults: Vec::new(),
                fci: None,
                ros2: None,
                hits: Vec::new(),
                trace: Vec::new(),
                scene: Vec::new(),
            },
            delta_safety: followme.delta_safety,
            toolbox_mass: scenario.toolbox.mass,
            partner_height: scenario.partner.height,
            // The partner's last script step: they have arrived at the final place.
            final_step: scenario.partner.step.len().saturating_sub(1),
            partner_id: 0,
            goals_seen: 0,
            neck_errors: Vec::new(),
            position_errors: Vec::new(),
            pose_errors: Default::default(),
            next_pose_error_ns: 0,
            footprint: scenario.base.footprint,
            last_base: None,
        }
    }

    /// The true separation from the partner: the nearer of the end effector and the
    /// footprint to them, on the floor (m).
    fn true_separation(footprint: [f64; 2], t: &SimTruth) -> f64 {
        let body = Box2 {
            center: [t.base_pose[0], t.base_pose[1]],
            size: footprint,
            yaw: t.base_pose[2],
        };
        partner_distance(t).min(body.distance([t.partner[0], t.partner[1]]))
    }

    /// Whether a partner was ever chosen (a lost one is then searched for again).
    pub fn partner_known(&self) -> bool {
        self.partner_id != 0
    }

    /// One tick of `dt` seconds: the impulses, the distances, the grasp and the arrival, the
    /// modes entered and the goals sent.
    pub fn observe(&mut self, o: &Observation, dt: f64) {
        let r = &mut self.report;
        let t = &o.truth;
        let now = t.sim_time_ns as f64 * 1e-9;
        let push_n = norm3(&t.push);
        r.max_push_n = r.max_push_n.max(push_n);
        let distance = partner_distance(t);
        if let Some(fm) = o.followme {
            if r.timeline.last().is_none_or(|m| m.mode != fm.mode.name()) {
                r.timeline.push(ModeChange {
                    t: now,
                    mode: fm.mode.name(),
                });
            }
            if fm.goals != self.goals_seen {
                self.goals_seen = fm.goals;
                if let Some(g) = fm.goal {
                    r.goals_sent.push([now, g[0], g[1]]);
                }
            }
            r.refaces = u64::from(fm.refaces);
            match fm.mode {
                FollowMode::Visual | FollowMode::Search => {
                    r.min_visual_partner_distance_m = r.min_visual_partner_distance_m.min(distance);
                    if let Some(s_p) = o.protective_separation {
                        let margin = Self::true_separation(self.footprint, t) - s_p;
                        r.min_separation_margin_m = r.min_separation_margin_m.min(margin);
                        if margin < 0.0 {
                            r.below_protective_s += dt;
                            let b = t.base_pose;
                            if let Some(last) = self.last_base.filter(|_| dt > 0.0) {
                                let (dx, dy) = (t.partner[0] - b[0], t.partner[1] - b[1]);
                                let d = dx.hypot(dy).max(1e-9);
                                let toward = ((b[0] - last[0]) * dx + (b[1] - last[1]) * dy) / (d * dt);
                                if toward > STILL_TOWARD {
                                    r.approaching_inside_protective_s += dt;
                                }
                                if toward > r.approach_inside_protective_m_s {
                                    r.approach_inside_protective_m_s = toward;
                                    r.approach_inside_protective_at_s = now;
                                }
                            }
                        }
                    }
                }
                FollowMode::Haptic => {
                    r.haptic_impulse_ns += norm3(&o.ee_wrench) * dt;
                    r.haptic_push_impulse_ns += push_n * dt;
                }
                FollowMode::Manipulation(_) => {}
            }
        }
        if r.grasp_s.is_none() && t.toolbox == 1 {
            r.grasp_s = Some(now);
        }
        if r.arrival_s.is_none()
            && t.partner_step as usize >= self.final_step
            && distance <= self.delta_safety + ARRIVAL_SLACK
        {
            r.arrival_s = Some(now);
        }
        r.min_obstacle_clearance_m = t.min_clearance[0];
        r.min_partner_clearance_m = t.min_clearance[1];
        r.ticks += 1;
        self.last_base = Some(t.base_pose);
        if t.sim_time_ns >= self.next_pose_error_ns {
            self.next_pose_error_ns = t.sim_time_ns - t.sim_time_ns % POSE_ERROR_EVERY_NS + POSE_ERROR_EVERY_NS;
            // A stale odometry (a stopped base process) is no pose to judge.
            if let Some(odometry) = o.odometry {
                let (p, h) = pose_error(&odometry, &t.base_pose);
                self.pose_errors[0].push(p);
                self.pose_errors[1].push(h.to_degrees());
            }
            if let Some(l) = o.localized {
                let (p, h) = pose_error(&l, &t.base_pose);
                self.pose_errors[2].push(p);
                self.pose_errors[3].push(h.to_degrees());
            }
        }
    }

    /// A new vision estimate, seen with the world at `truth` and the base where the robot
    /// believes it is (on the map: the localization's pose, or the odometry's).
    pub fn estimate(&mut self, est: &HumanEstimate, truth: &SimTruth, believed: &[f64; 3]) {
        let r = &mut self.report;
        r.vision_estimates += 1;
        if est.partner_id != 0 && self.partner_id != 0 && est.partner_id != self.partner_id {
            r.partner_switches += 1;
        }
        if est.partner_id != 0 {
            self.partner_id = est.partner_id;
        }
        if est.state == PartnerState::Tracked {
            r.partner_tracked += 1;
            if est.valid[moca_tasks::vision::NECK] {
                let p = est.keypoints[moca_tasks::vision::NECK];
                let neck = moca_hal::sim::world::skeleton(
                    [truth.partner[0], truth.partner[1]],
                    truth.partner[2],
                    self.partner_height,
                )[1];
                self.neck_errors
                    .push(((p[0] - neck[0]).powi(2) + (p[1] - neck[1]).powi(2) + (p[2] - neck[2]).powi(2)).sqrt());
            }
        }
        if let (PartnerState::Tracked | PartnerState::Coasting, Some(p)) = (est.state, est.position) {
            // The truth as the robot would place it, from where it believes it is: the
            // tracker's own error, the error of the base's pose taken out.
            let [bx, by, byaw] = truth.base_pose;
            let (s, c) = byaw.sin_cos();
            let (dx, dy) = (truth.partner[0] - bx, truth.partner[1] - by);
            let rel = [c * dx + s * dy, -s * dx + c * dy];
            let (s, c) = believed[2].sin_cos();
            let seen = [
                believed[0] + c * rel[0] - s * rel[1],
                believed[1] + s * rel[0] + c * rel[1],
            ];
            self.position_errors.push((p[0] - seen[0]).hypot(p[1] - seen[1]));
        }
    }

    /// The 3D scene's sample at `t` (s): the newest `scan`, the latest `estimate`'s keypoints.
    pub fn scene(&mut self, t: f64, scan: Option<&moca_msgs::LaserScan>, estimate: Option<&HumanEstimate>) {
        let scan = scan.and_then(|s| {
            Some(ScanSample {
                angle_min: s.angle_min,
                angle_increment: s.angle_increment,
                range_max: s.range_max,
                ranges: s.valid_ranges()?.iter().map(|r| *r as f32).collect(),
            })
        });
        let tracked = estimate.filter(|e| e.state == PartnerState::Tracked).map(|e| {
            let mut k = [[f32::NAN; 3]; moca_tasks::vision::KEYPOINTS];
            for ((out, p), valid) in k.iter_mut().zip(&e.keypoints).zip(&e.valid) {
                if *valid {
                    *out = p.map(|v| v as f32);
                }
            }
            k
        });
        self.report.scene.push(SceneSample { t, scan, tracked });
    }

    /// The plots' signals at this tick.
    pub fn trace(&mut self, o: &Observation) {
        let t = &o.truth;
        let visual = o.followme.is_some_and(|f| f.mode.follows_plan());
        let seen = tracked(o.estimate);
        self.report.trace.push(TracePoint {
            t: t.sim_time_ns as f64 * 1e-9,
            base: t.base_pose,
            ee: [t.tcp[0], t.tcp[1]],
            ee_planned: o
                .target_world
                .filter(|_| visual)
                .map_or([f64::NAN; 2], |p| [p[0], p[1]]),
            base_planned: o.base_reference.map_or([f64::NAN; 2], |p| [p[0], p[1]]),
            partner: [t.partner[0], t.partner[1]],
            tracked: seen.map_or([f64::NAN; 2], |p| [p[0], p[1]]),
            distance: partner_distance(t),
            protective: o.protective_separation.unwrap_or(f64::NAN),
            joint_speed: norm(&t.dq),
            ee_force: norm3(&o.ee_wrench),
            ee_force_xyz: [o.ee_wrench[0], o.ee_wrench[1], o.ee_wrench[2]],
            partner_tracked: seen.is_some(),
            mode: f64::from(o.mode.code()),
            partner_step: t.partner_step as usize,
        });
    }

    /// The recording's row at this tick ([`RECORD_COLUMNS`]).
    pub fn row(&mut self, o: &Observation) -> [f64; RECORD_COLUMNS.len()] {
        let t = &o.truth;
        let mut row = [0.0; RECORD_COLUMNS.len()];
        let mut k = 0;
        let mut put = |v: f64| {
            row[k] = v;
            k += 1;
        };
        put(t.sim_time_ns as f64 * 1e-9);
        t.base_pose.iter().for_each(|v| put(*v));
        o.odometry.unwrap_or_default().iter().for_each(|v| put(*v));
        t.q.iter().chain(t.dq.iter()).for_each(|v| put(*v));
        t.tcp.iter().for_each(|v| put(*v));
        o.tau.iter().for_each(|v| put(*v));
        o.base_torque.iter().for_each(|v| put(*v));
        t.push.iter().for_each(|v| put(*v));
        put(f64::from(t.collisions));
        put(f64::from(t.partner_step));
        put(f64::from(t.toolbox));
        put(f64::from(o.gripper.code()));
        put(f64::from(o.mode.code()));
        t.partner.iter().for_each(|v| put(*v));
        put(f64::from(u8::from(tracked(o.estimate).is_some())));
        let shown = o.estimate.and_then(|e| e.position).unwrap_or([f64::NAN; 2]);
        put(shown[0]);
        put(shown[1]);
        let goal = o.followme.and_then(|f| f.goal);
        put(goal.map_or(f64::NAN, |g| g[0]));
        put(goal.map_or(f64::NAN, |g| g[1]));
        put(norm3(&o.ee_wrench));
        o.ee_wrench[..3].iter().for_each(|v| put(*v));
        put(o.target_world.map_or(f64::NAN, |p| p[0]));
        put(o.target_world.map_or(f64::NAN, |p| p[1]));
        o.base_reference.unwrap_or([f64::NAN; 3]).iter().for_each(|v| put(*v));
        o.localized.unwrap_or([f64::NAN; 3]).iter().for_each(|v| put(*v));
        debug_assert_eq!(k, RECORD_COLUMNS.len());
        self.report.records += 1;
        row
    }

    /// The report at the end, with the world's last truth and the counters the processes
    /// kept.
    pub fn finish(mut self, truth: &SimTruth, counters: &RunCounters, hits: Vec<HitReport>) -> RunReport {
        let r = &mut self.report;
        r.final_partner_distance_m = partner_distance(truth);
        if let Some(grasp) = r.grasp_s {
            let end = r.arrival_s.unwrap_or(truth.sim_time_ns as f64 * 1e-9);
            r.by_hand_impulse_ns = self.toolbox_mass * GRAVITY * (end - grasp).max(0.0);
        }
        r.collisions = truth.collisions;
        r.collision_s = truth.collision_s;
        r.base_travel_m = truth.base_travel;
        r.partner_step = truth.partner_step as usize;
        r.simulated_s = truth.sim_time_ns as f64 * 1e-9;
        r.law_failures = counters.law_failures;
        r.safety_faults = counters.safety_faults;
        r.plan_failures = counters.plan_failures;
        r.monitor_stops = counters.monitor_stops;
        r.base_limit_faults = counters.base_limit_faults;
        r.toolbox = match truth.toolbox {
            1 => "in_hand",
            2 => "on_carriage",
            _ => "resting",
        }
        .into();
        r.hits = hits;
        r.neck_error_m = median_and_p95(&mut self.neck_errors);
        r.position_error_m = median_and_p95(&mut self.position_errors);
        let [op, oh, lp, lh] = &mut self.pose_errors;
        r.odometry_error_m = median_and_p95(op);
        r.odometry_heading_error_deg = median_and_p95(oh);
        r.localization_error_m = median_and_p95(lp);
        r.localization_heading_error_deg = median_and_p95(lh);
        // Sorted by now: the last is the largest.
        r.localization_max_error_m = lp.last().copied().unwrap_or(f64::NAN);
        self.report
    }
}

/// What the processes counted over the run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunCounters {
    /// Arm cycles whose law failed.
    pub law_failures: u64,
    /// Arm cycles the safety stage flagged.
    pub safety_faults: u64,
    /// Replans that failed.
    pub plan_failures: u64,
    /// Base cycles the collision monitor slowed.
    pub monitor_stops: u64,
    /// Base cycles past the base's speed limits.
    pub base_limit_faults: u64,
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn norm3(v: &[f64]) -> f64 {
    norm(&v[..3])
}

/// The end effector's x-y distance to the partner.
fn partner_distance(t: &SimTruth) -> f64 {
    (t.tcp[0] - t.partner[0]).hypot(t.tcp[1] - t.partner[1])
}

/// The median and the 95th percentile of `e` (NaN when empty).
fn median_and_p95(e: &mut [f64]) -> [f64; 2] {
    if e.is_empty() {
        return [f64::NAN; 2];
    }
    e.sort_by(f64::total_cmp);
    let at = |q: f64| e[((e.len() - 1) as f64 * q).round() as usize];
    [at(0.5), at(0.95)]
}

/// The partner's position when seen in the estimate.
fn tracked(e: Option<HumanEstimate>) -> Option<[f64; 2]> {
    e.filter(|e| e.state == PartnerState::Tracked).and_then(|e| e.position)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn observation(t_ms: u64, base: [f64; 3], odometry: Option<[f64; 3]>, localized: Option<[f64; 3]>) -> Observation {
        let truth = SimTruth {
            sim_time_ns: t_ms * 1_000_000,
            base_pose: base,
            ..SimTruth::default()
        };
        Observation {
            truth,
            odometry,
            localized,
            protective_separation: None,
            mode: FollowMode::Haptic,
            followme: None,
            estimate: None,
            tau: [0.0; 7],
            base_torque: [0.0; 3],
            ee_wrench: [0.0; 6],
            target_world: None,
            base_reference: None,
            gripper: GripState::default(),
        }
    }

    /// Every 10 ms: the odometry's and the localization's errors against the truth, the
    /// heading's across the wrap; a stale odometry (a stopped base process) is not judged.
    #[test]
    fn the_pose_errors_are_the_truths_every_10_ms_and_a_stale_odometry_is_none() {
        let scenario = Scenario::parse(include_str!("../../config/scenarios/follow_me.toml")).unwrap();
        let mut o = RunObserver::new(&scenario, 1, &FollowMeConfig::default());
        let base = [1.0, 2.0, 3.1];
        for ms in 1..=100 {
            // Odometry 0.3 m and 0.1 rad off (across the yaw's wrap), the localization 0.04 m.
            let stale = ms > 50;
            let odometry = (!stale).then_some([1.3, 2.0, 3.1 + 0.1 - std::f64::consts::TAU]);
            o.observe(&observation(ms, base, odometry, Some([1.0, 2.04, 3.1])), 0.001);
        }
        let r = o.finish(&SimTruth::default(), &RunCounters::default(), Vec::new());
        // Sampled at 1 ms and every 10 ms after; the odometry only while fresh (the first half:
        // judged as [0, 0, 0] it would be 2.2 m off).
        assert!((r.odometry_error_m[1] - 0.3).abs() < 1e-9, "{:?}", r.odometry_error_m);
        assert!((r.odometry_heading_error_deg[1] - 0.1f64.to_degrees()).abs() < 1e-6);
        assert!((r.localization_error_m[1] - 0.04).abs() < 1e-9);
        assert!((r.localization_max_error_m - 0.04).abs() < 1e-9);
    }
}
