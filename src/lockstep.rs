//! The lockstep runner: the world's plants and sensors and the tasks of every process in one
//! process on a virtual clock, in a fixed order per 1 ms tick, each task at its own rate.
//! Randomness comes from the seed only, so a run is a pure function of (scenario, config,
//! seed): the same seed gives the same recording, byte for byte.
//!
//! Per tick: read the devices (the arm's state every tick, odometry at 100 Hz as the Summit
//! publishes it); the follow-me process's step (`crate::followme`, 100 Hz: mode, goal,
//! hand, the primitive, the brake, where to look for a lost partner); the costmap from the
//! laser and the planner (`crate::planner`, 10 Hz, in visual guidance); the arm task (1
//! kHz) on the target of the mode (the planner's trajectory in the world, the held pose or
//! the primitive's trajectory in the base frame); the base task (1 kHz); actuate; advance
//! the world by 1 ms; the vision task on each camera frame (25 Hz in, 10 Hz out); record
//! every `record_every` ticks.
use crate::arm::{mode_target, ModeTargets};
use crate::base::BaseCycle;
use crate::config::MocaConfig;
use crate::followme::{FollowMeNode, FollowMeStepInput, REACQUIRE_RADIUS};
use crate::planner::{scenario_costmap, PlannerNode};
use moca_hal::devices::{Arm, Base, GripState, Gripper};
use moca_hal::sim::world::{Scenario, ScenarioError, ToolboxPlace, World};
use moca_model::config::{MobileBaseConfig, DEFAULT_MOBILE_BASE, PANDA_URDF};
use moca_model::{Model, ModelError};
use moca_runtime::msg::BaseVirtualTorque;
use moca_runtime::stats::Recorder;
use moca_runtime::topic::{Input, Sample};
use moca_tasks::control::admittance::AdmittanceError;
use moca_tasks::control::arm::{
    ArmControlError, ArmController, ArmInput, BaseReference, ControlMode, GainTargets, TargetFrame,
};
use moca_tasks::followme::{FollowMode, PrimitiveStep};
use moca_tasks::planning::goal::Pose6;
use moca_tasks::planning::monitor::{CollisionMonitor, MonitorConfig};
use moca_tasks::vision::tracker::PartnerState;
use moca_tasks::vision::{VisionError, VisionInput, VisionTask};
use nalgebra::{Quaternion, UnitQuaternion};
use serde::Serialize;
use std::io::Write;

/// The tick (ns).
pub const TICK_NS: u64 = 1_000_000;
const TICK_S: f64 = 1e-3;
/// Odometry arrives every 10 ticks (100 Hz).
const ODOMETRY_EVERY: u64 = 10;
/// The follow-me machine runs every 10 ticks (100 Hz).
const FOLLOWME_EVERY: u64 = 10;
/// The planner runs every 100 ticks (10 Hz).
const PLANNER_EVERY: u64 = 100;
/// The robot has arrived when its end effector is within `delta_safety` + this of the
/// partner at their final place (m), as the end-to-end test asks.
pub const ARRIVAL_SLACK: f64 = 0.3;
/// Clearances are measured every this many ticks.
const CLEARANCE_EVERY: u64 = 10;
/// Standard gravity (m/s^2).
const GRAVITY: f64 = 9.80665;
/// Magic of a recording file, then the number of f64 per record (u32 LE), then records.
pub const RECORDING_MAGIC: &[u8; 8] = b"MOCASIM1";

/// The recorded columns, in order (one f64 each, little-endian).
pub const RECORD_COLUMNS: [&str; 55] = [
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
    "tracked",
    "tracked_x",
    "tracked_y",
    "goal_x",
    "goal_y",
    "ee_force",
    "ee_des_x",
    "ee_des_y",
    "base_ref_x",
    "base_ref_y",
    "base_ref_yaw",
];

/// What can stop a run before it starts.
#[derive(Debug, thiserror::Error)]
pub enum LockstepError {
    /// The scenario.
    #[error("scenario: {0}")]
    Scenario(#[from] ScenarioError),
    /// The robot model.
    #[error("model: {0}")]
    Model(#[from] ModelError),
    /// The mobile base description.
    #[error("mobile base: {0}")]
    Base(#[from] moca_model::config::ConfigError),
    /// The arm controller's parameters.
    #[error(transparent)]
    Arm(#[from] ArmControlError),
    /// The base controller's parameters.
    #[error("base controller: {0}")]
    Admittance(#[from] AdmittanceError),
    /// The scenario's map.
    #[error(transparent)]
    Map(#[from] crate::planner::MapTooLarge),
    /// The vision task's parameters or the camera's calibration.
    #[error(transparent)]
    Vision(#[from] VisionError),
    /// Writing the recording.
    #[error("recording: {0}")]
    Io(#[from] std::io::Error),
}

/// A run's summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LockstepReport {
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
    /// Times a goal was turned to face the partner again.
    pub refaces: u64,
    /// The goals sent: when (s), x, y (the end effector's, m).
    pub goals_sent: Vec<[f64; 3]>,
    /// Replans that failed.
    pub plan_failures: u64,
    /// Base cycles the collision monitor slowed.
    pub monitor_stops: u64,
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
    /// Wall-clock compute time of each task's step in this process (the lockstep has no
    /// periodic loops to wake: wake-up latency does not apply).
    pub compute: Vec<TaskTiming>,
    /// Collisions of the footprint: when, where, what.
    pub hits: Vec<HitReport>,
    /// Sampled signals for the plots (every `trace_every` ticks; not serialised).
    #[serde(skip)]
    pub trace: Vec<TracePoint>,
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
#[derive(Debug, Clone, PartialEq, Serialize)]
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
    /// Norm of the joint velocities (rad/s).
    pub joint_speed: f64,
    /// Norm of the estimated end-effector force (N).
    pub ee_force: f64,
    /// The partner tracked in the latest estimate.
    pub partner_tracked: bool,
    /// The follow-me mode (see `mode_code`).
    pub mode: f64,
    /// The partner's script step.
    pub partner_step: usize,
}

/// A run's parameters.
#[derive(Debug, Clone)]
pub struct LockstepOptions {
    /// The world.
    pub scenario: Scenario,
    /// The controllers' parameters.
    pub config: MocaConfig,
    /// Seed of all randomness.
    pub seed: u64,
    /// Simulated time (s).
    pub duration_s: f64,
    /// Record every this many ticks (10: 100 Hz).
    pub record_every: u64,
    /// Sample the plots' signals every this many ticks (0: none).
    pub trace_every: u64,
}

/// The mode's name in reports.
pub fn mode_name(m: FollowMode) -> &'static str {
    match m {
        FollowMode::Visual => "visual",
        FollowMode::Haptic => "haptic",
        FollowMode::Manipulation(s) => match s {
            PrimitiveStep::Grasp => "grasp",
            PrimitiveStep::Place => "place",
            PrimitiveStep::Stopped => "stopped",
            PrimitiveStep::Release => "release",
            PrimitiveStep::Return => "return",
        },
    }
}

/// Compute-time recorders of the tasks, in the order reported.
struct Timers {
    tasks: [(&'static str, f64, Recorder); 5],
}

impl Timers {
    fn new() -> Self {
        Self {
            tasks: [
                ("arm", 1000.0, Recorder::new()),
                ("base", 1000.0, Recorder::new()),
                ("followme", 100.0, Recorder::new()),
                ("planner", 10.0, Recorder::new()),
                ("vision", 25.0, Recorder::new()),
            ],
        }
    }

    /// Runs `f`, recording its wall time against task `k`.
    fn time<T>(&mut self, k: usize, f: impl FnOnce() -> T) -> T {
        let start = std::time::Instant::now();
        let out = f();
        self.tasks[k].2.record(start.elapsed().as_nanos() as u64);
        out
    }

    fn report(&self) -> Vec<TaskTiming> {
        self.tasks
            .iter()
            .map(|(task, rate_hz, r)| {
                let d = r.distribution();
                TaskTiming {
                    task,
                    rate_hz: *rate_hz,
                    count: d.count,
                    min_ns: d.min,
                    p50_ns: d.p50,
                    p99_ns: d.p99,
                    p999_ns: d.p999,
                    max_ns: d.max,
                }
            })
            .collect()
    }
}

fn toolbox_code(t: ToolboxPlace) -> f64 {
    match t {
        ToolboxPlace::Resting(_) => 0.0,
        ToolboxPlace::InHand => 1.0,
        ToolboxPlace::OnCarriage => 2.0,
    }
}

/// 0 visual, 1 haptic, 2-6 the primitive's steps (grasp, place, stopped, release, return).
fn mode_code(m: FollowMode) -> f64 {
    match m {
        FollowMode::Visual => 0.0,
        FollowMode::Haptic => 1.0,
        FollowMode::Manipulation(s) => match s {
            PrimitiveStep::Grasp => 2.0,
            PrimitiveStep::Place => 3.0,
            PrimitiveStep::Stopped => 4.0,
            PrimitiveStep::Release => 5.0,
            PrimitiveStep::Return => 6.0,
        },
    }
}

fn gripper_code(g: GripState) -> f64 {
    match g {
        GripState::Open => 0.0,
        GripState::Closing => 1.0,
        GripState::ClosedEmpty => 2.0,
        GripState::Holding => 3.0,
        GripState::Opening => 4.0,
    }
}

/// The end effector's pose (x, y, z, roll, pitch, yaw) from the controller's output.
fn ee_pose6(position: &[f64; 3], orientation: &[f64; 4]) -> Pose6 {
    let q = UnitQuaternion::from_quaternion(Quaternion::new(
        orientation[3],
        orientation[0],
        orientation[1],
        orientation[2],
    ));
    let (r, p, y) = q.euler_angles();
    [position[0], position[1], position[2], r, p, y]
}

/// Runs the scenario, writing the recording to `out` (nothing when `None`).
pub fn run(opts: &LockstepOptions, mut out: Option<&mut dyn Write>) -> Result<LockstepReport, LockstepError> {
    let arm_model = Model::from_urdf_str(PANDA_URDF)?;
    let base = MobileBaseConfig::parse(DEFAULT_MOBILE_BASE)?.mobile_base();
    let whole_body = arm_model.on_mobile_base(&base)?;
    let cfg = &opts.config;
    let tcp = cfg.arm.frame.clone();
    let mut world = World::new(opts.scenario.clone(), arm_model, &tcp, base.mount, opts.seed)?;
    let mut arm_ctl = ArmController::new(whole_body, cfg.arm.clone(), &cfg.base.whole_body, TICK_S)?;
    let mut base = BaseCycle::new(cfg, TICK_S)?;
    let monitor = CollisionMonitor::new(MonitorConfig::default());

    if let Some(w) = out.as_deref_mut() {
        w.write_all(RECORDING_MAGIC)?;
        w.write_all(&(RECORD_COLUMNS.len() as u32).to_le_bytes())?;
    }
    let ticks = (opts.duration_s * 1000.0).round() as u64;
    let mut report = LockstepReport {
        scenario: opts.scenario.name.clone(),
        seed: opts.seed,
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
        refaces: 0,
        goals_sent: Vec::new(),
        plan_failures: 0,
        monitor_stops: 0,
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
        hits: Vec::new(),
        trace: Vec::new(),
    };
    let mut timers = Timers::new();
    // The partner's last script step: they have arrived at the final place.
    let final_step = opts.scenario.partner.step.len().saturating_sub(1);
    let calibration = moca_hal::devices::StereoCamera::calibration(&world.camera);
    let mut vision = VisionTask::new(cfg.vision, calibration.p_left, calibration.p_right)?;
    let mut neck_errors = Vec::new();
    let mut partner_id = 0;
    let mut odometry = world.base.read_odometry().unwrap_or_default();
    let start = world.base.pose();
    let mut points = vec![[start[0], start[1]], opts.scenario.partner.start];
    points.extend(opts.scenario.partner.step.iter().filter_map(|s| match s {
        moca_hal::sim::world::PartnerStep::Walk { to, .. } => Some(*to),
        _ => None,
    }));
    let mut planner = PlannerNode::new(
        scenario_costmap(&opts.scenario, &points)?,
        opts.scenario.laser.mount,
        cfg.followme.delta_human,
    );
    let mut followme = FollowMeNode::new(cfg.followme, opts.scenario.carriage);
    let mut estimate: Option<moca_tasks::vision::HumanEstimate> = None;
    let mut brake = false;
    let mut last_out = moca_tasks::control::arm::ArmOutput::default();
    let mut last_base = world.base.pose();
    let mut record = [0.0f64; RECORD_COLUMNS.len()];
    for tick in 0..ticks {
        // Devices.
        let state = world.arm.read_state().unwrap_or_default();
        if tick % ODOMETRY_EVERY == 0 {
            odometry = world.base.read_odometry().unwrap_or(odometry);
        }
        let (s, c) = odometry.pose[2].sin_cos();
        let t = odometry.twist;
        let base_velocity = [c * t[0] - s * t[1], s * t[0] + c * t[1], t[2]];
        let now = tick as f64 * TICK_S;
        let ee_now = ee_pose6(&last_out.ee_position, &last_out.ee_orientation);
        // The follow-me machine (100 Hz).
        if tick % FOLLOWME_EVERY == 0 && tick > 0 {
            let w = last_out.ee_wrench;
            let step = timers.time(2, || {
                followme.step(&FollowMeStepInput {
                    now,
                    estimate,
                    partner_known: partner_id != 0,
                    ee: ee_now,
                    ee_force: (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt(),
                    joint_speeds: state.dq,
                    base_pose: odometry.pose,
                    base_speed: [odometry.twist[0].hypot(odometry.twist[1]), odometry.twist[2]],
                    button: world.button.pressed,
                    gripper: world.gripper.state().unwrap_or_default(),
                })
            });
            let mode = followme.output().mode;
            if step.mode_changed || tick == FOLLOWME_EVERY {
                report.timeline.push(ModeChange {
                    t: now,
                    mode: mode_name(mode),
                });
            }
            if step.entered_visual {
                // The last phase's trajectory ended elsewhere.
                planner.clear();
            }
            match step.hand {
                Some(true) => {
                    let _ = world.gripper.close();
                }
                Some(false) => {
                    let _ = world.gripper.open();
                }
                None => {}
            }
            if let Some(g) = step.new_goal {
                report.goals_sent.push([now, g[0], g[1]]);
            }
            report.refaces += u64::from(step.refaced);
            brake |= step.brake;
            if let Some(center) = step.release_near {
                vision.release_partner_near(center, REACQUIRE_RADIUS);
            }
        }
        let fm_out = *followme.output();
        let goal = followme.goal();
        // The planner (10 Hz), in visual guidance.
        if tick % PLANNER_EVERY == 0 {
            if let Ok(scan) = moca_hal::devices::Laser::read_scan(&mut world.laser) {
                planner.add_scan(
                    world.time_ns(),
                    &scan,
                    &odometry.pose,
                    fm_out.mode,
                    &ee_now,
                    estimate.as_ref(),
                );
            }
            if let (FollowMode::Visual, Some(g)) = (fm_out.mode, goal) {
                let status = timers.time(3, || {
                    planner.replan(now, &odometry.pose, &ee_now, &g, estimate.as_ref())
                });
                if matches!(status, moca_tasks::planning::replan::ReplanStatus::Failed(_)) {
                    report.plan_failures += 1;
                    tracing::debug!(t = now, ?status, base = ?odometry.pose, goal = ?g, "replan failed");
                }
            }
        }
        // The arm task's target, by mode.
        let (mode, target) = mode_target(
            fm_out.mode,
            now,
            &ModeTargets {
                trajectory: planner.replanner().active(),
                primitive: followme.primitive(),
                hold: followme.hold(),
                visual_hold: followme.visual_hold(),
            },
        );
        let base_reference = (fm_out.mode == FollowMode::Visual)
            .then(|| {
                let partner = estimate.and_then(|e| e.position).map(|p| [p[0], p[1]]);
                planner.base_reference(now, partner)
            })
            .flatten()
            .map(|(pose, velocity)| BaseReference { pose, velocity });
        let input = ArmInput {
            q: state.q,
            dq: state.dq,
            tau_ext: state.tau_ext_hat_filtered,
            base_pose: odometry.pose,
            base_velocity,
            target,
            mode,
            gains: GainTargets {
                stiffness: cfg.arm.stiffness,
                eta_base: fm_out.eta[0],
                eta_arm: fm_out.eta[1],
                nullspace_scale: fm_out.nullspace_scale,
            },
            base_reference,
        };
        let arm_out = timers.time(0, || arm_ctl.step(&input));
        if tick == 0 {
            // The first cycle tells where the hand is: that is the first hold.
            followme.set_start(&ee_pose6(&arm_out.ee_position, &arm_out.ee_orientation), &odometry.pose);
        }
        last_out = arm_out;
        report.law_failures += u64::from(arm_out.law_failed);
        report.safety_faults += u64::from(arm_out.safety.fault);
        // The base task: the whole-body gains for the whole-body law's torque, else haptic.
        if brake {
            base.brake();
            brake = false;
        }
        let torque = Input::Fresh(Sample {
            msg: BaseVirtualTorque {
                tau: arm_out.base_torque,
                active: u32::from(mode == ControlMode::WholeBody),
                ..BaseVirtualTorque::default()
            },
            age_ns: 0,
            is_new: true,
        });
        let (command, kept) = timers.time(1, || {
            base.step_monitored(&torque, &odometry.pose, &monitor, planner.map())
        });
        report.monitor_stops += u64::from(kept < 1.0);
        let twist = command.twist;
        // Actuate: a command the devices refuse leaves the previous one (the safety stage
        // guarantees finite torques).
        let _ = world.arm.write_torque(&arm_out.tau);
        let _ = world.base.write_twist(&twist);
        world.step(TICK_S);

        if let Ok(Some(frame)) = moca_hal::devices::StereoCamera::read_frame(&mut world.camera) {
            // The robot's belief of where it is, at the frame's time: the latest odometry.
            let input = VisionInput {
                left: frame.left.people(),
                right: frame.right.people(),
                stamp_ns: frame.stamp_ns,
                base_pose: odometry.pose,
            };
            if let Some(est) = timers.time(4, || vision.step(&input)) {
                estimate = Some(est);
                report.vision_estimates += 1;
                if est.partner_id != 0 && partner_id != 0 && est.partner_id != partner_id {
                    report.partner_switches += 1;
                }
                if est.partner_id != 0 {
                    partner_id = est.partner_id;
                }
                followme.observe(&est);
                if est.state == PartnerState::Tracked {
                    report.partner_tracked += 1;
                    if let Some(p) = est.position {
                        let s = world.partner();
                        let truth =
                            moca_hal::sim::world::skeleton(s.position, s.heading, opts.scenario.partner.height)[1];
                        neck_errors.push(
                            ((p[0] - truth[0]).powi(2) + (p[1] - truth[1]).powi(2) + (p[2] - truth[2]).powi(2)).sqrt(),
                        );
                    }
                }
            }
        }
        let pose = world.base.pose();
        report.base_travel_m += (pose[0] - last_base[0]).hypot(pose[1] - last_base[1]);
        last_base = pose;
        let partner = world.partner();
        let push = partner.push;
        let push_n = (push[0] * push[0] + push[1] * push[1] + push[2] * push[2]).sqrt();
        report.max_push_n = report.max_push_n.max(push_n);
        let tcp = world.tcp_world();
        let partner_distance = (tcp[0] - partner.position[0]).hypot(tcp[1] - partner.position[1]);
        let f = arm_out.ee_wrench;
        let ee_force = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
        match fm_out.mode {
            FollowMode::Visual => {
                report.min_visual_partner_distance_m = report.min_visual_partner_distance_m.min(partner_distance);
            }
            FollowMode::Haptic => {
                report.haptic_impulse_ns += ee_force * TICK_S;
                report.haptic_push_impulse_ns += push_n * TICK_S;
            }
            FollowMode::Manipulation(_) => {}
        }
        let now_s = world.time_ns() as f64 * 1e-9;
        if report.grasp_s.is_none() && world.toolbox() == ToolboxPlace::InHand {
            report.grasp_s = Some(now_s);
        }
        if report.arrival_s.is_none()
            && partner.step >= final_step
            && partner_distance <= cfg.followme.delta_safety + ARRIVAL_SLACK
        {
            report.arrival_s = Some(now_s);
        }
        if tick % CLEARANCE_EVERY == 0 {
            let (obstacle, person) = world.base_clearance();
            report.min_obstacle_clearance_m = report.min_obstacle_clearance_m.min(obstacle);
            report.min_partner_clearance_m = report.min_partner_clearance_m.min(person);
        }
        if opts.trace_every > 0 && tick % opts.trace_every == 0 {
            let planned = (target.frame == TargetFrame::World && fm_out.mode == FollowMode::Visual)
                .then_some([target.position[0], target.position[1]]);
            let seen = estimate
                .filter(|e| e.state == PartnerState::Tracked)
                .and_then(|e| e.position);
            report.trace.push(TracePoint {
                t: now_s,
                base: pose,
                ee: [tcp[0], tcp[1]],
                ee_planned: planned.unwrap_or([f64::NAN; 2]),
                base_planned: base_reference.map_or([f64::NAN; 2], |r| [r.pose[0], r.pose[1]]),
                partner: partner.position,
                tracked: seen.map_or([f64::NAN; 2], |p| [p[0], p[1]]),
                distance: partner_distance,
                joint_speed: state.dq.iter().map(|v| v * v).sum::<f64>().sqrt(),
                ee_force,
                partner_tracked: seen.is_some(),
                mode: mode_code(fm_out.mode),
                partner_step: partner.step,
            });
        }
        if let Some(w) = out.as_deref_mut() {
            if (tick + 1) % opts.record_every == 0 {
                let (q, dq) = world.arm.joints();
                let tcp = world.tcp_world();
                let (collisions, _) = world.base.collisions();
                let gripper = world.gripper.state().unwrap_or_default();
                let mut k = 0;
                let mut put = |v: f64| {
                    record[k] = v;
                    k += 1;
                };
                put(world.time_ns() as f64 * 1e-9);
                pose.iter().for_each(|v| put(*v));
                odometry.pose.iter().for_each(|v| put(*v));
                q.iter().chain(dq.iter()).for_each(|v| put(*v));
                tcp.iter().for_each(|v| put(*v));
                arm_out.tau.iter().for_each(|v| put(*v));
                arm_out.base_torque.iter().for_each(|v| put(*v));
                push.iter().for_each(|v| put(*v));
                put(f64::from(collisions));
                put(partner.step as f64);
                put(toolbox_code(world.toolbox()));
                put(gripper_code(gripper));
                put(mode_code(fm_out.mode));
                put(partner.position[0]);
                put(partner.position[1]);
                let tracked = estimate
                    .filter(|e| e.state == PartnerState::Tracked)
                    .and_then(|e| e.position);
                put(f64::from(u8::from(tracked.is_some())));
                let shown = estimate.and_then(|e| e.position).unwrap_or([f64::NAN; 3]);
                put(shown[0]);
                put(shown[1]);
                put(goal.map_or(f64::NAN, |g| g[0]));
                put(goal.map_or(f64::NAN, |g| g[1]));
                let f = arm_out.ee_wrench;
                put((f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt());
                let planned = (target.frame == TargetFrame::World).then_some(target.position);
                put(planned.map_or(f64::NAN, |p| p[0]));
                put(planned.map_or(f64::NAN, |p| p[1]));
                let r = base_reference.map_or([f64::NAN; 3], |r| r.pose);
                r.iter().for_each(|v| put(*v));
                debug_assert_eq!(k, RECORD_COLUMNS.len());
                for v in &record {
                    w.write_all(&v.to_le_bytes())?;
                }
                report.records += 1;
            }
        }
        report.ticks += 1;
    }
    let (collisions, collision_s) = world.base.collisions();
    let walkers = opts.scenario.walker.len();
    report.hits = world
        .base
        .hits()
        .iter()
        .map(|h| HitReport {
            t: h.time_s,
            pose: h.pose,
            with: match (h.obstacle, h.person) {
                (Some(i), _) => format!("obstacle[{i}]"),
                (None, Some(0)) => "partner".into(),
                (None, Some(i)) if i <= walkers => format!("walker[{}]", i - 1),
                _ => "unknown".into(),
            },
        })
        .collect();
    let tcp = world.tcp_world();
    let p = world.partner().position;
    report.final_partner_distance_m = (tcp[0] - p[0]).hypot(tcp[1] - p[1]);
    if let Some(grasp) = report.grasp_s {
        let end = report.arrival_s.unwrap_or(world.time_ns() as f64 * 1e-9);
        report.by_hand_impulse_ns = opts.scenario.toolbox.mass * GRAVITY * (end - grasp).max(0.0);
    }
    report.compute = timers.report();
    report.collisions = collisions;
    report.collision_s = collision_s;
    report.partner_step = world.partner().step;
    report.simulated_s = report.ticks as f64 * TICK_S;
    report.toolbox = match world.toolbox() {
        ToolboxPlace::Resting(_) => "resting",
        ToolboxPlace::InHand => "in_hand",
        ToolboxPlace::OnCarriage => "on_carriage",
    }
    .into();
    if !neck_errors.is_empty() {
        neck_errors.sort_by(f64::total_cmp);
        let at = |q: f64| neck_errors[((neck_errors.len() - 1) as f64 * q).round() as usize];
        report.neck_error_m = [at(0.5), at(0.95)];
    }
    Ok(report)
}
