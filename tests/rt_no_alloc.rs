//! The hard-real-time nodes allocate nothing: 12,000 cycles of the arm node and of the base
//! node as their processes run them (their edges on iceoryx2, their devices on the sim
//! backends, the nodes' steps) under a counting global allocator, after start-up: the arm in
//! haptic guidance, then in visual guidance on a planner's trajectory with a base reference; the
//! base with its collision monitor on an obstacle window near a wall, and a brake. The test
//! plays the world (the Panda's plant, a kinematic base) and the other nodes between the
//! cycles, outside the count.

use moca::config::MocaConfig;
use moca::graph;
use moca::nodes::arm::{ArmEdge, ArmNode};
use moca::nodes::base::{BaseEdge, BaseNode};
use moca::nodes::devices::{Devices, ExecutorClock};
use moca::nodes::{wire, Cycle, Read, Running};
use moca_hal::sim::arm::{ArmPlant, ArmPlantConfig};
use moca_hal::sim::link;
use moca_model::config::PANDA_URDF;
use moca_model::Model;
use moca_msgs::{
    followme_event, ArmStatus, BaseCommand, FollowMeEvent, FollowMeMsg, LaserScan, LocalizedPose, ObstacleWindowMsg,
    Odometry, PlannerStatus, SimHand, Trajectory as TrajectoryMsg, OBSTACLE_WINDOW_CELLS,
};
use moca_runtime::clock::VirtualClock;
use moca_runtime::port::{Bus, LatestRead, LatestWrite, Notify, QueueSend};
use moca_runtime::topic::Context;
use moca_tasks::followme::FollowMode;
use moca_tasks::planning::costmap::{Box2, Costmap, CostmapConfig};
use moca_tasks::planning::obstacles::ObstacleWindow;
use moca_tasks::planning::spline::{spline, Boundary};
use moca_tasks::planning::trajectory::Trajectory;
use moca_testkit::{allocations_in, CountingAllocator};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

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
fn twelve_thousand_arm_and_base_node_cycles_allocate_nothing() {
    let cfg = MocaConfig::builtin().unwrap();
    let instance = format!("noalloc{}", std::process::id());
    let (arm_bus, base_bus) = (
        Context::new(&instance, "arm").unwrap(),
        Context::new(&instance, "base").unwrap(),
    );
    let world = Context::new(&instance, "world").unwrap();
    let others = Context::new(&instance, "others").unwrap();
    // What the world node and the soft nodes would publish.
    let mut state_out = world.writer(&link::ARM_STATE).unwrap();
    let mut ready = world.notifier(&link::ARM_STATE_READY).unwrap();
    let mut torque_in = world.reader(&link::ARM_TORQUE).unwrap();
    let mut hand_out = world.writer(&link::HAND).unwrap();
    let mut odometry_out = world.writer(&link::ODOMETRY).unwrap();
    let mut twist_in = world.reader(&link::BASE_TWIST).unwrap();
    let mut scan_out = world.writer(&link::SCAN).unwrap();
    let mut followme_out = others.writer(&graph::FOLLOWME_STATE).unwrap();
    let mut planner_out = others.writer(&graph::PLANNER_STATUS).unwrap();
    let mut obstacles_out = others.writer(&graph::OBSTACLES).unwrap();
    let mut localized_out = others.writer(&graph::LOCALIZED).unwrap();
    let mut trajectory_out = others.sender(&graph::TRAJECTORY).unwrap();
    let mut events_out = others.sender(&graph::FOLLOWME_EVENTS).unwrap();
    let mut status_in = others.reader(&graph::ARM_STATUS).unwrap();
    let mut command_in = others.reader(&graph::BASE_COMMAND).unwrap();

    // The test's clock, on which it stamps what it publishes and the devices judge it.
    let clock = VirtualClock::new(0);
    let devices = |bus| Devices {
        bus,
        config: &cfg,
        clock: ExecutorClock::Virtual(clock.clone()),
    };
    let mut arm = Running::new(ArmNode::new(&cfg).unwrap(), ArmEdge::open(&devices(&arm_bus)).unwrap());
    let mut base = Running::new(
        BaseNode::new(&cfg).unwrap(),
        BaseEdge::open(&devices(&base_bus)).unwrap(),
    );
    let mut plant = ArmPlant::new(
        Model::from_urdf_str(PANDA_URDF).unwrap(),
        &cfg.arm.frame,
        0.0,
        ArmPlantConfig::default(),
        3,
    )
    .unwrap();

    // The wall, in the window the base's monitor reads.
    let mut window = ObstacleWindow::new(OBSTACLE_WINDOW_CELLS);
    window.copy_from(&wall_ahead(), [0.0, 0.0]);
    let mut window_msg = Box::<ObstacleWindowMsg>::default();
    wire::window_to_msg(&window, &mut window_msg);
    let start = 1_000_000_000u64;
    obstacles_out.publish(start, &mut window_msg);
    // Set-up: iceoryx2 connects a notifier to its listeners on its first notification.
    ready.notify().unwrap();

    let mut odometry = Odometry::default();
    let mut scan = Box::new(LaserScan {
        angle_min: -1.0,
        angle_increment: 0.01,
        range_max: 10.0,
        ..LaserScan::default()
    });
    scan.set_ranges((0..200).map(|_| 2.0));
    let mut fm = FollowMeMsg {
        mode: FollowMode::Haptic.code(),
        eta: [1.0, 1.0],
        nullspace_scale: 1.0,
        ..FollowMeMsg::default()
    };
    let mut trajectory_msg = Box::<TrajectoryMsg>::default();
    let (mut arm_allocs, mut base_allocs, mut commands, mut moving, mut braking) = (0, 0, 0, 0, 0);
    let mut whole_body = 0;
    for k in 0..12_000u64 {
        let now = start + k * 1_000_000;
        clock.advance_to_ns(now);
        // The other nodes and the world, outside the count.
        if k == 5000 {
            // Visual guidance: a trajectory from where the hand is, 10 cm on in 5 s.
            fm.mode = FollowMode::Visual.code();
            let from = status_in.read(now).sample().unwrap().msg.ee_pose;
            let mut to = from;
            to[0] += 0.1;
            let mut t = Trajectory::default();
            spline(&[0.0, 5.0], &[from, to], &Boundary::default(), &mut t).unwrap();
            t.start_time = now as f64 * 1e-9;
            wire::trajectory_to_msg(Some(&t), &mut trajectory_msg);
            trajectory_out.send(now, &mut trajectory_msg).unwrap();
        }
        if k == 9000 {
            let mut brake = FollowMeEvent {
                kind: followme_event::BRAKE,
                ..FollowMeEvent::default()
            };
            events_out.send(now, &mut brake).unwrap();
        }
        let mut state = plant.state();
        state_out.publish(now, &mut state);
        ready.notify().unwrap();
        if k % 10 == 0 {
            odometry_out.publish(now, &mut odometry);
            // The localization's correction: the odometry is right.
            localized_out.publish(now, &mut LocalizedPose::default());
        }
        if k % 40 == 0 {
            scan_out.publish(now, &mut scan);
        }
        if k % 100 == 0 {
            obstacles_out.publish(now, &mut window_msg);
        }
        hand_out.publish(now, &mut SimHand::default());
        followme_out.publish(now, &mut fm);
        let mut reference = PlannerStatus {
            base_pose: [0.02, 0.0, 0.0],
            reference_valid: u32::from(fm.mode == FollowMode::Visual.code()),
            ..PlannerStatus::default()
        };
        planner_out.publish(now, &mut reference);
        // After start-up (the first cycles open and fill what they read), every cycle counts.
        let counted = k >= 2000;
        let (mut a_read, mut b_read) = (Read::Idle, Read::Idle);
        let a = allocations_in(|| a_read = arm.cycle(now));
        let b = allocations_in(|| b_read = base.cycle(now + 750_000));
        assert!(matches!(a_read, Read::Released(_)), "{a_read:?}");
        assert_eq!(b_read, Read::Ready);
        if counted {
            arm_allocs += a;
            base_allocs += b;
        }
        if let Some(c) = torque_in.read_new() {
            commands += 1;
            plant.command(&c.tau).unwrap();
        }
        whole_body += u32::from(arm.output().base_torque.is_some_and(|t| t.active != 0));
        if let Some(c) = twist_in.read_new() {
            odometry.twist = c.twist;
            moving += u32::from(c.twist[0].hypot(c.twist[1]) > 1e-4);
            for i in 0..3 {
                odometry.pose[i] += 1e-3 * c.twist[i];
            }
        }
        let command: Option<BaseCommand> = command_in.read(now).fresh().map(|s| s.msg);
        braking += u32::from(command.is_some_and(|c| c.status & moca_msgs::base_status::BRAKING != 0));
        plant.step(1e-3);
    }
    assert_eq!(arm_allocs, 0, "allocations in 10,000 arm node cycles");
    assert_eq!(base_allocs, 0, "allocations in 10,000 base node cycles");
    // They did their work: a command answered every state (the first two with the safe
    // command: before the base node had published an odometry, and where the arm learns where
    // its hand is), the whole-body law ran, the base moved, the brake was served, and the arm's
    // status went out.
    assert_eq!(commands, 12_000);
    assert!(whole_body > 6000, "{whole_body} whole-body cycles");
    assert!(moving > 0, "the base never moved");
    assert!(braking > 0, "the brake was not served");
    let status: ArmStatus = status_in.read(0).sample().unwrap().msg;
    assert_eq!((status.law_failures, status.safety_faults), (0, 0));
}

/// A hand that stopped answering is reported to the arm node's 1 kHz edge every cycle, and the
/// report allocates nothing.
#[test]
fn a_stale_hand_is_reported_without_allocating() {
    use moca::nodes::devices::Devices;
    use moca_hal::devices::HalError;
    use moca_runtime::memory::MemoryBus;
    let bus = MemoryBus::new("stale-hand").unwrap();
    let (arm_bus, world) = (bus.context("arm").unwrap(), bus.context("world").unwrap());
    let cfg = MocaConfig::builtin().unwrap();
    let clock = VirtualClock::new(0);
    let devices = Devices {
        bus: &arm_bus,
        config: &cfg,
        clock: ExecutorClock::Virtual(clock.clone()),
    };
    let mut gripper = devices.gripper().unwrap();
    let mut hand_out = world.writer(&link::HAND).unwrap();
    // Set-up, outside the count: the first error of each kind (its formatting machinery).
    assert!(matches!(gripper.state(), Err(HalError::NoData { .. })));
    hand_out.publish(0, &mut SimHand::default());
    assert!(gripper.state().is_ok(), "fresh");
    clock.advance_to_ns(link::HAND.stale_ns() + 1_000_000);
    let mut result = None;
    let allocations = allocations_in(|| result = Some(gripper.state()));
    assert!(
        matches!(result, Some(Err(HalError::Stale { age_ms: 101, .. }))),
        "{result:?}"
    );
    assert_eq!(allocations, 0, "allocations reporting a stale hand");
}

#[test]
fn the_franka_backend_reads_and_answers_states_without_allocating() {
    use moca_hal::devices::Arm;
    use moca_hal::franka::client::{FrankaArm, FrankaConfig};
    use moca_hal::franka::server::{ClockedPlant, ServeConfig, VirtualPanda};
    use moca_hal::franka::JointLimits;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;

    // A virtual Panda in a thread of its own (the count is this thread's).
    let address = std::net::Ipv4Addr::new(127, 0, 0, 71);
    let stop = Arc::new(AtomicBool::new(false));
    let (ready, started) = std::sync::mpsc::channel();
    let server = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            let model = Model::from_urdf_str(PANDA_URDF).unwrap();
            let limits = JointLimits::of_model(&model).unwrap();
            let plant = ArmPlant::new(model, "panda_hand_tcp", 0.0, ArmPlantConfig::default(), 1).unwrap();
            let mut panda =
                VirtualPanda::bind(ServeConfig::new(address, limits), Box::new(ClockedPlant::new(plant))).unwrap();
            ready.send(()).unwrap();
            while !stop.load(Ordering::Relaxed) {
                panda.cycle().unwrap();
            }
            panda.finish()
        })
    };
    started.recv().unwrap();
    let mut arm = FrankaArm::open(FrankaConfig {
        address: address.into(),
        timeout_ms: 100,
        recover: false,
        cutoff_hz: 100.0,
    })
    .unwrap();
    // The first read starts the motion (TCP, outside the count), as the loop's first cycle.
    arm.read_state().unwrap();
    arm.write_torque(&[0.0; 7]).unwrap();
    let mut failures = 0;
    let allocations = allocations_in(|| {
        for i in 0..2000 {
            let s = arm.read_state();
            let tau = [0.01 * (i % 7) as f64; 7];
            failures += u64::from(s.is_err() || arm.write_torque(&tau).is_err());
        }
    });
    stop.store(true, Ordering::Relaxed);
    let served = server.join().unwrap();
    assert_eq!(failures, 0);
    assert_eq!(
        allocations, 0,
        "the franka backend allocated {allocations} times in 2000 cycles"
    );
    assert!(served.answered >= 1900, "{served:?}");
}
