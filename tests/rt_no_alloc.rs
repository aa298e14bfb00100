//! The hard-real-time steps allocate nothing: 10,000 cycles of the arm step (its topics read,
//! the cycle with both laws and, in whole-body control, a base reference; its topics written)
//! and the base step with its collision monitor and a brake request, after start-up, on the
//! simulated Panda, under a counting global allocator. The plant runs between the steps,
//! outside the count.

use moca::arm::{ArmCommandSource, ArmCycle};
use moca::base::BaseCycle;
use moca::config::{MocaConfig, DEFAULT_MOCA_CONFIG};
use moca_hal::devices::Arm as _;
use moca_hal::sim::arm::{ArmPlant, ArmPlantConfig};
use moca_model::config::PANDA_URDF;
use moca_model::Model;
use moca_runtime::msg::{base_status, BaseState, BaseVirtualTorque, EeWrench};
use moca_runtime::topic::Context;
use moca_tasks::control::arm::{BaseReference, ControlMode};
use moca_tasks::planning::costmap::{Box2, Costmap, CostmapConfig};
use moca_testkit::{allocations_in, CountingAllocator};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// The simulated Panda the steps control.
fn plant(cfg: &MocaConfig) -> ArmPlant {
    ArmPlant::new(
        Model::from_urdf_str(PANDA_URDF).unwrap(),
        &cfg.arm.frame,
        0.0,
        ArmPlantConfig::default(),
        3,
    )
    .unwrap()
}

/// A costmap with a wall 0.2 m ahead of the front of a base at the origin: near enough that
/// every cycle runs the collision monitor's whole projection (no early exit).
fn wall_ahead() -> Costmap {
    let mut wall = Costmap::new(CostmapConfig::default(), [-3.0, -3.0], [6.0, 6.0]);
    wall.add_static_box(&Box2 {
        center: [0.6, 0.0],
        size: [0.2, 2.0],
        yaw: 0.0,
    });
    wall.update(0);
    wall
}

#[test]
fn ten_thousand_arm_and_base_steps_allocate_nothing() {
    let cfg = MocaConfig::parse(DEFAULT_MOCA_CONFIG).unwrap();
    let instance = format!("noalloc{}", std::process::id());
    let arm_ctx = Context::new(&instance, "arm").unwrap();
    let base_ctx = Context::new(&instance, "base").unwrap();
    let mut torque_out = arm_ctx
        .latest_writer::<BaseVirtualTorque>("arm", "base_torque")
        .unwrap();
    let mut wrench_out = arm_ctx.latest_writer::<EeWrench>("arm", "ee_wrench").unwrap();
    let mut odometry_in = arm_ctx.latest_reader::<BaseState>("base", "state", 10_000_000).unwrap();
    let mut torque_in = base_ctx
        .latest_reader::<BaseVirtualTorque>("arm", "base_torque", 10_000_000)
        .unwrap();
    let mut odometry_out = base_ctx.latest_writer::<BaseState>("base", "state").unwrap();

    let mut plant = plant(&cfg);
    let mut arm = ArmCycle::new(&cfg, 1e-3).unwrap();
    let mut base = BaseCycle::new(&cfg, 1e-3).unwrap();
    let mut source = ArmCommandSource::with_config_gains(&cfg, ControlMode::Decoupled);
    // Start-up: the first cycle tells where the hand is; the target is 10 cm ahead of it.
    let first = arm.step(&plant.read_state().unwrap(), &BaseState::default(), &source);
    let p = first.controller.ee_position;
    source.target.position = [p[0] + 0.1, p[1], p[2]];
    source.target.orientation = first.controller.ee_orientation;

    let mut odometry = BaseState::default();
    let (mut arm_allocs, mut base_allocs) = (0, 0);
    let (mut whole_body_torque, mut max_speed, mut stale, mut braking) = (0.0f64, 0.0f64, 0, 0);
    let monitors = moca::base::BaseMonitors::default();
    let wall = wall_ahead();
    for k in 0..10_000u64 {
        let now = k * 1_000_000;
        // Both laws, the cross-fade between them, and one cycle on a state with a NaN.
        source.mode = if (k / 2500) % 2 == 0 {
            ControlMode::Decoupled
        } else {
            ControlMode::WholeBody
        };
        // In whole-body control the base also follows a reference in the null space.
        source.base_reference = (source.mode == ControlMode::WholeBody).then_some(BaseReference {
            pose: [0.05, 0.0, 0.0],
            velocity: [0.0; 3],
        });
        let mut state = plant.read_state().unwrap();
        if k == 7000 {
            state.q[3] = f64::NAN;
        }
        let mut sent = [0.0; 7];
        arm_allocs += allocations_in(|| {
            let odo = odometry_in.read(now);
            let odo = odo.fresh().map_or(BaseState::default(), |s| s.msg);
            let mut out = arm.step(&state, &odo, &source);
            torque_out.publish(now, &mut out.base_torque);
            wrench_out.publish(now, &mut out.wrench);
            sent = out.command.tau;
        });
        base_allocs += allocations_in(|| {
            let input = torque_in.read(now);
            if let Some(s) = input.fresh() {
                if s.msg.active != 0 {
                    whole_body_torque = whole_body_torque.max(s.msg.tau[0].abs());
                }
            }
            if k == 5000 {
                base.brake();
            }
            let (cmd, _) = base.step_monitored(&input, &odometry.pose, &monitors, &wall);
            braking += u32::from(cmd.status & base_status::BRAKING != 0);
            stale += u32::from(cmd.status & base_status::STALE_INPUT != 0);
            odometry.twist = cmd.twist;
            for i in 0..3 {
                odometry.pose[i] += 1e-3 * cmd.twist[i];
            }
            max_speed = max_speed.max(cmd.twist[0].hypot(cmd.twist[1]));
            odometry_out.publish(now, &mut odometry);
        });
        plant.write_torque(&sent).unwrap();
        plant.step(1e-3);
    }
    assert_eq!(arm_allocs, 0, "allocations in 10,000 arm steps");
    assert_eq!(base_allocs, 0, "allocations in 10,000 base steps");
    // The steps did real work: the whole-body law pushed the base, which moved, on fresh input.
    assert!(whole_body_torque > 0.1, "whole-body base torque {whole_body_torque}");
    assert!(max_speed > 1e-3, "base speed {max_speed}");
    assert_eq!(stale, 0, "the base read a fresh torque every cycle");
    assert!(braking > 0, "the brake request was served");
}

/// The processes' cycles as `moca sim` runs them, their topics included: 10,000 cycles of the
/// arm process (haptic guidance, then visual guidance on a planner's trajectory with a base
/// reference) and of the base process (its collision monitor on an obstacle window, a brake
/// request) allocate nothing after start-up.
#[test]
fn ten_thousand_arm_and_base_process_cycles_allocate_nothing() {
    use moca::arm::ArmProcess;
    use moca::base::BaseProcess;
    use moca::topics::*;
    use moca::wire;
    use moca_runtime::msg::{
        ArmCommand, ArmState, BaseCommand, FollowMeMsg, ObstacleWindowMsg, PlannerStatus, Trajectory as TrajectoryMsg,
    };
    use moca_runtime::periodic::Tick;
    use moca_tasks::planning::costmap::ObstacleWindow;
    use moca_tasks::planning::spline::{spline, Boundary};
    use moca_tasks::planning::trajectory::Trajectory;

    let cfg = MocaConfig::parse(DEFAULT_MOCA_CONFIG).unwrap();
    let instance = format!("noallocp{}", std::process::id());
    let sim = Context::new(&instance, "sim").unwrap();
    let mut state_out = sim.latest_writer::<ArmState>(ARM_STATE.0, ARM_STATE.1).unwrap();
    let mut odometry_out = sim.latest_writer::<BaseState>(ODOMETRY.0, ODOMETRY.1).unwrap();
    let mut followme_out = sim.latest_writer::<FollowMeMsg>(FOLLOWME.0, FOLLOWME.1).unwrap();
    let mut trajectory_out = sim.latest_writer::<TrajectoryMsg>(TRAJECTORY.0, TRAJECTORY.1).unwrap();
    let mut planner_out = sim.latest_writer::<PlannerStatus>(PLANNER.0, PLANNER.1).unwrap();
    let mut obstacles_out = sim
        .latest_writer::<ObstacleWindowMsg>(OBSTACLES.0, OBSTACLES.1)
        .unwrap();
    let mut command_in = sim
        .latest_reader::<ArmCommand>(ARM_COMMAND.0, ARM_COMMAND.1, u64::MAX)
        .unwrap();
    let mut base_in = sim
        .latest_reader::<BaseCommand>(BASE_COMMAND.0, BASE_COMMAND.1, u64::MAX)
        .unwrap();
    let arm_ctx = Context::new(&instance, "arm").unwrap();
    let base_ctx = Context::new(&instance, "base").unwrap();
    let mut arm = ArmProcess::open(&arm_ctx, &cfg).unwrap();
    let mut base = BaseProcess::open(&base_ctx, &cfg).unwrap();

    let mut plant = plant(&cfg);
    // The wall, in the window the base's monitor reads.
    let wall = wall_ahead();
    let mut window = ObstacleWindow::new(moca_runtime::msg::OBSTACLE_WINDOW_CELLS);
    window.copy_from(&wall, [0.0, 0.0]);
    let mut window_msg = Box::<ObstacleWindowMsg>::default();
    wire::window_to_msg(&window, &mut window_msg);
    let start = 1_000_000_000u64;
    obstacles_out.publish(start, &mut window_msg);

    let mut odometry = BaseState::default();
    let (mut arm_allocs, mut base_allocs, mut commands, mut moving) = (0, 0, 0, 0);
    let mut fm = FollowMeMsg {
        mode: 1,
        eta: [1.0, 1.0],
        nullspace_scale: 1.0,
        ..FollowMeMsg::default()
    };
    let mut trajectory_msg = Box::<TrajectoryMsg>::default();
    for k in 0..12_000u64 {
        let now = start + k * 1_000_000;
        let tick = Tick {
            index: k,
            deadline_ns: now,
            wake_ns: now,
            stats_due: false,
        };
        if k == 5000 {
            // Visual guidance: a trajectory from where the hand is, 10 cm on in 5 s.
            fm.mode = 0;
            let from = [0.3, 0.0, 0.5, std::f64::consts::PI, 0.0, 0.0];
            let mut to = from;
            to[0] += 0.1;
            let mut t = Trajectory::default();
            spline(&[0.0, 5.0], &[from, to], &Boundary::default(), &mut t).unwrap();
            t.start_time = now as f64 * 1e-9;
            wire::trajectory_to_msg(&t, 1, &mut trajectory_msg);
            trajectory_out.publish(now, &mut trajectory_msg);
        }
        if k == 9000 {
            fm.brakes += 1;
        }
        let mut state = ArmState::default();
        wire::arm_state_to_msg(&plant.read_state().unwrap(), &mut state);
        state_out.publish(now, &mut state);
        if k % 10 == 0 {
            odometry_out.publish(now, &mut odometry);
        }
        followme_out.publish(now, &mut fm);
        let mut reference = PlannerStatus {
            base_pose: [0.02, 0.0, 0.0],
            reference_valid: u32::from(fm.mode == 0),
            ..PlannerStatus::default()
        };
        planner_out.publish(now, &mut reference);
        // After start-up (the first cycles open and fill what they read), every cycle counts.
        let counted = k >= 2000;
        let a = allocations_in(|| arm.step(&tick));
        let b = allocations_in(|| base.step(&tick));
        if counted {
            arm_allocs += a;
            base_allocs += b;
        }
        if let Some(c) = command_in.read_new() {
            commands += 1;
            plant.write_torque(&c.tau).unwrap();
        }
        if let Some(c) = base_in.read_new() {
            odometry.twist = c.twist;
            moving += u32::from(c.twist[0].hypot(c.twist[1]) > 1e-4);
            for i in 0..3 {
                odometry.pose[i] += 1e-3 * c.twist[i];
            }
        }
        plant.step(1e-3);
    }
    assert_eq!(arm_allocs, 0, "allocations in 10,000 arm process cycles");
    assert_eq!(base_allocs, 0, "allocations in 10,000 base process cycles");
    // They did their work: a command answered nearly every state, the base moved.
    assert!(commands > 11_000, "{commands} commands");
    assert!(moving > 0, "the base never moved");
}
