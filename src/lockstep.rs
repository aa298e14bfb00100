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
use crate::arm::{ee_pose6, mode_target, ModeTargets};
use crate::base::BaseCycle;
use crate::config::MocaConfig;
use crate::followme::{FollowMeNode, FollowMeStepInput, REACQUIRE_RADIUS};
use crate::planner::{experiment_points, scenario_costmap, PlannerNode};
use crate::run_record::{
    Observation, RunCounters, RunObserver, RunReport, TaskTiming, RECORDING_MAGIC, RECORD_COLUMNS,
};
use crate::sim::{SimError, SimNode, TICK_S};
use moca_hal::devices::{Arm, Base, Gripper};
use moca_hal::sim::world::Scenario;
use moca_model::config::{MobileBaseConfig, DEFAULT_MOBILE_BASE, PANDA_URDF};
use moca_model::{Model, ModelError};
use moca_runtime::msg::BaseVirtualTorque;
use moca_runtime::stats::Recorder;
use moca_runtime::topic::{Input, Sample};
use moca_tasks::control::admittance::AdmittanceError;
use moca_tasks::control::arm::{
    ArmControlError, ArmController, ArmInput, BaseReference, ControlMode, GainTargets, TargetFrame,
};
use moca_tasks::followme::FollowMode;
use moca_tasks::vision::{VisionError, VisionInput, VisionTask};
use std::io::Write;

/// The tick (ns).
pub const TICK_NS: u64 = 1_000_000;
/// Odometry arrives every 10 ticks (100 Hz).
const ODOMETRY_EVERY: u64 = 10;
/// The follow-me machine runs every 10 ticks (100 Hz).
const FOLLOWME_EVERY: u64 = 10;
/// The planner runs every 100 ticks (10 Hz).
const PLANNER_EVERY: u64 = 100;
/// What can stop a run before it starts.
#[derive(Debug, thiserror::Error)]
pub enum LockstepError {
    /// The world.
    #[error(transparent)]
    Sim(#[from] SimError),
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

/// Runs the scenario, writing the recording to `out` (nothing when `None`).
pub fn run(opts: &LockstepOptions, mut out: Option<&mut dyn Write>) -> Result<RunReport, LockstepError> {
    let arm_model = Model::from_urdf_str(PANDA_URDF)?;
    let base = MobileBaseConfig::parse(DEFAULT_MOBILE_BASE)?.mobile_base();
    let whole_body = arm_model.on_mobile_base(&base)?;
    let cfg = &opts.config;
    let mut sim = SimNode::new(opts.scenario.clone(), &cfg.arm.frame, opts.seed)?;
    let mut arm_ctl = ArmController::new(whole_body, cfg.arm.clone(), &cfg.base.whole_body, TICK_S)?;
    let mut base = BaseCycle::new(cfg, TICK_S)?;
    let monitors = crate::base::BaseMonitors::default();

    if let Some(w) = out.as_deref_mut() {
        w.write_all(RECORDING_MAGIC)?;
        w.write_all(&(RECORD_COLUMNS.len() as u32).to_le_bytes())?;
    }
    let ticks = (opts.duration_s * 1000.0).round() as u64;
    let mut observer = RunObserver::new(&opts.scenario, opts.seed, &cfg.followme);
    let mut counters = RunCounters::default();
    let mut timers = Timers::new();
    let calibration = moca_hal::devices::StereoCamera::calibration(&sim.world.camera);
    let mut vision = VisionTask::new(cfg.vision, calibration.p_left, calibration.p_right)?;
    let mut odometry = sim.world.base.read_odometry().unwrap_or_default();
    let mut planner = PlannerNode::new(
        scenario_costmap(&opts.scenario, &experiment_points(&opts.scenario))?,
        opts.scenario.laser.mount,
        cfg.followme.delta_human,
    );
    let mut followme = FollowMeNode::new(cfg.followme, opts.scenario.carriage);
    let mut estimate: Option<moca_tasks::vision::HumanEstimate> = None;
    let mut brake = false;
    let mut last_out = moca_tasks::control::arm::ArmOutput::default();
    let mut scan = moca_hal::devices::LaserScan::default();
    for tick in 0..ticks {
        let world = &mut sim.world;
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
                    partner_known: observer.partner_known(),
                    ee: ee_now,
                    ee_force: (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt(),
                    joint_speeds: state.dq,
                    base_pose: odometry.pose,
                    base_speed: [odometry.twist[0].hypot(odometry.twist[1]), odometry.twist[2]],
                    button: world.button.pressed,
                    gripper: world.gripper.state().unwrap_or_default(),
                })
            });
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
            brake |= step.brake;
            if let Some(center) = step.release_near {
                vision.release_partner_near(center, REACQUIRE_RADIUS);
            }
        }
        let fm_out = *followme.output();
        let goal = followme.goal();
        // The planner (10 Hz), in visual guidance.
        if tick % PLANNER_EVERY == 0 {
            if moca_hal::devices::Laser::read_scan(&mut world.laser, &mut scan).is_ok() {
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
                    counters.plan_failures += 1;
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
        counters.law_failures += u64::from(arm_out.law_failed);
        counters.safety_faults += u64::from(arm_out.safety.fault);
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
            base.step_monitored(&torque, &odometry.pose, &monitors, planner.map())
        });
        counters.monitor_stops += u64::from(kept < 1.0);
        // Actuate: a command the devices refuse leaves the previous one (the safety stage
        // guarantees finite torques).
        let _ = world.arm.write_torque(&arm_out.tau);
        let _ = world.base.write_twist(&command.twist);
        sim.step();
        let world = &mut sim.world;

        let mut new_estimate = None;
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
                new_estimate = Some(est);
                followme.observe(&est);
            }
        }
        let observation = Observation {
            truth: *sim.truth(),
            odometry: odometry.pose,
            mode: fm_out.mode,
            followme: followme.view(),
            estimate,
            tau: arm_out.tau,
            base_torque: arm_out.base_torque,
            ee_wrench: arm_out.ee_wrench,
            target_world: (target.frame == TargetFrame::World).then_some(target.position),
            base_reference: base_reference.map(|r| r.pose),
            gripper: sim.world.gripper.state().unwrap_or_default(),
        };
        if let Some(est) = new_estimate {
            observer.estimate(&est, &observation.truth);
        }
        observer.observe(&observation, TICK_S);
        if opts.trace_every > 0 && tick % opts.trace_every == 0 {
            observer.trace(&observation);
        }
        if let Some(w) = out.as_deref_mut() {
            if (tick + 1) % opts.record_every == 0 {
                for v in &observer.row(&observation) {
                    w.write_all(&v.to_le_bytes())?;
                }
            }
        }
    }
    let hits = sim.hits();
    let mut report = observer.finish(sim.truth(), &counters, hits);
    report.compute = timers.report();
    Ok(report)
}
