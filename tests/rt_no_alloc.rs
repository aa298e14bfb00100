//! The hard-real-time steps allocate nothing: 10,000 cycles of the arm step (its topics read,
//! the cycle with both laws and, in whole-body control, a base reference; its topics written)
//! and the base step with its collision monitor and a brake request, after start-up, on the
//! simulated Panda, under a counting global allocator. The plant runs between the steps,
//! outside the count.

use moca::arm::{ArmCommandSource, ArmCycle};
use moca::base::BaseCycle;
use moca::config::{MocaConfig, DEFAULT_MOCA_CONFIG};
use moca_hal::devices::Arm as _;
use moca_hal::sim::arm::{SimArm, SimArmConfig};
use moca_model::config::PANDA_URDF;
use moca_model::Model;
use moca_runtime::msg::{base_status, BaseState, BaseVirtualTorque, EeWrench};
use moca_runtime::topic::Context;
use moca_tasks::control::arm::{BaseReference, ControlMode};
use moca_tasks::planning::costmap::{Box2, Costmap, CostmapConfig};
use moca_tasks::planning::monitor::{CollisionMonitor, MonitorConfig};
use moca_testkit::{allocations_in, CountingAllocator};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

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

    let mut plant = SimArm::new(
        Model::from_urdf_str(PANDA_URDF).unwrap(),
        &cfg.arm.frame,
        0.0,
        SimArmConfig::default(),
        3,
    )
    .unwrap();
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
    // The base's collision monitor on a map with a wall 0.2 m ahead of the base's front: near
    // enough that every cycle runs the monitor's whole projection (no early exit).
    let monitor = CollisionMonitor::new(MonitorConfig::default());
    let mut wall = Costmap::new(CostmapConfig::default(), [-3.0, -3.0], [6.0, 6.0]);
    wall.add_static_box(&Box2 {
        center: [0.6, 0.0],
        size: [0.2, 2.0],
        yaw: 0.0,
    });
    wall.update(0);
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
            let (cmd, _) = base.step_monitored(&input, &odometry.pose, &monitor, &wall);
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
