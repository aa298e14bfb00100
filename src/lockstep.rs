//! The lockstep runner: the world's plants and sensors and the tasks of every process in one
//! process on a virtual clock, in a fixed order per 1 ms tick, each task at its own rate.
//! Randomness comes from the seed only, so a run is a pure function of (scenario, config,
//! seed): the same seed gives the same recording, byte for byte.
//!
//! Per tick: read the devices (the arm's state every tick, odometry at 100 Hz as the Summit
//! publishes it); the arm task (1 kHz); the base task (1 kHz); actuate; advance the world by
//! 1 ms; the vision task on each camera frame (25 Hz in, 10 Hz out); record every
//! `record_every` ticks. The follow-me and planner tasks join this order as their issues
//! land; until then the arm holds its pose in the base frame in haptic guidance, so the
//! partner's push moves the robot through the base admittance.

use crate::config::MocaConfig;
use moca_hal::devices::{Arm, Base, GripState, Gripper};
use moca_hal::sim::world::{Scenario, ScenarioError, ToolboxPlace, World};
use moca_model::config::{MobileBaseConfig, DEFAULT_MOBILE_BASE, PANDA_URDF};
use moca_model::{Model, ModelError};
use moca_tasks::control::admittance::{world_to_body, AdmittanceError, BaseAdmittance};
use moca_tasks::control::arm::{
    ArmControlError, ArmController, ArmInput, ArmTarget, ControlMode, GainTargets, TargetFrame,
};
use moca_tasks::vision::tracker::PartnerState;
use moca_tasks::vision::{VisionError, VisionInput, VisionTask};
use serde::Serialize;
use std::io::Write;

/// The tick (ns).
pub const TICK_NS: u64 = 1_000_000;
const TICK_S: f64 = 1e-3;
/// Odometry arrives every 10 ticks (100 Hz).
const ODOMETRY_EVERY: u64 = 10;
/// Magic of a recording file, then the number of f64 per record (u32 LE), then records.
pub const RECORDING_MAGIC: &[u8; 8] = b"MOCASIM1";

/// The recorded columns, in order (one f64 each, little-endian).
pub const RECORD_COLUMNS: [&str; 41] = [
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
}

fn toolbox_code(t: ToolboxPlace) -> f64 {
    match t {
        ToolboxPlace::Resting(_) => 0.0,
        ToolboxPlace::InHand => 1.0,
        ToolboxPlace::OnCarriage => 2.0,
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

/// Runs the scenario, writing the recording to `out` (nothing when `None`).
pub fn run(opts: &LockstepOptions, mut out: Option<&mut dyn Write>) -> Result<LockstepReport, LockstepError> {
    let arm_model = Model::from_urdf_str(PANDA_URDF)?;
    let base = MobileBaseConfig::parse(DEFAULT_MOBILE_BASE)?.mobile_base();
    let whole_body = arm_model.on_mobile_base(&base)?;
    let cfg = &opts.config;
    let tcp = cfg.arm.frame.clone();
    let mut world = World::new(opts.scenario.clone(), arm_model, &tcp, base.mount, opts.seed)?;
    let mut arm_ctl = ArmController::new(whole_body, cfg.arm.clone(), &cfg.base.whole_body, TICK_S)?;
    let mut admittance = BaseAdmittance::new(TICK_S, cfg.base.limits)?;
    cfg.base.haptic.validate()?;
    cfg.base.whole_body.validate()?;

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
    };
    let calibration = moca_hal::devices::StereoCamera::calibration(&world.camera);
    let mut vision = VisionTask::new(cfg.vision, calibration.p_left, calibration.p_right)?;
    let mut neck_errors = Vec::new();
    let mut partner_id = 0;
    let mut odometry = world.base.read_odometry().unwrap_or_default();
    let mut target: Option<ArmTarget> = None;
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
        // The arm task: hold the pose it starts in, in the base frame (haptic guidance).
        let hold = *target.get_or_insert(ArmTarget {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
            twist: [0.0; 6],
            frame: TargetFrame::Base,
        });
        let input = ArmInput {
            q: state.q,
            dq: state.dq,
            tau_ext: state.tau_ext_hat_filtered,
            base_pose: odometry.pose,
            base_velocity,
            target: hold,
            mode: ControlMode::Decoupled,
            gains: GainTargets {
                stiffness: cfg.arm.stiffness,
                eta_base: 1.0,
                eta_arm: 1.0,
                nullspace_scale: 1.0,
            },
        };
        let arm_out = arm_ctl.step(&input);
        if tick == 0 {
            // The first cycle tells where the hand is: that, in the base frame, is the hold.
            let (x, y, yaw) = (odometry.pose[0], odometry.pose[1], odometry.pose[2]);
            let (s, c) = yaw.sin_cos();
            let p = arm_out.ee_position;
            let (dx, dy) = (p[0] - x, p[1] - y);
            let q = arm_out.ee_orientation;
            let turn = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), -yaw)
                * nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]));
            let tq = turn.quaternion();
            target = Some(ArmTarget {
                position: [c * dx + s * dy, -s * dx + c * dy, p[2]],
                orientation: [tq.i, tq.j, tq.k, tq.w],
                twist: [0.0; 6],
                frame: TargetFrame::Base,
            });
        }
        report.law_failures += u64::from(arm_out.law_failed);
        report.safety_faults += u64::from(arm_out.safety.fault);
        // The base task.
        let gains = match input.mode {
            ControlMode::Decoupled => &cfg.base.haptic,
            ControlMode::WholeBody => &cfg.base.whole_body,
        };
        let base_out = admittance.step(Some(&arm_out.base_torque), gains);
        let twist = world_to_body(&base_out.velocity, odometry.pose[2]);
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
            if let Some(est) = vision.step(&input) {
                report.vision_estimates += 1;
                if est.partner_id != 0 && partner_id != 0 && est.partner_id != partner_id {
                    report.partner_switches += 1;
                }
                if est.partner_id != 0 {
                    partner_id = est.partner_id;
                }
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
        report.max_push_n = report
            .max_push_n
            .max((push[0] * push[0] + push[1] * push[1] + push[2] * push[2]).sqrt());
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
    report.collisions = collisions;
    report.collision_s = collision_s;
    report.partner_step = world.partner().step;
    report.simulated_s = report.ticks as f64 * TICK_S;
    if !neck_errors.is_empty() {
        neck_errors.sort_by(f64::total_cmp);
        let at = |q: f64| neck_errors[((neck_errors.len() - 1) as f64 * q).round() as usize];
        report.neck_error_m = [at(0.5), at(0.95)];
    }
    Ok(report)
}
