//! A control cycle allocates nothing: the arm controller in both modes and through a
//! cross-fade, its safe path, and the base admittance, 1000 cycles each, under a counting
//! global allocator.

use moca_model::config::{MobileBaseConfig, DEFAULT_MOBILE_BASE, PANDA_URDF};
use moca_model::Model;
use moca_tasks::control::admittance::{AdmittanceGains, BaseAdmittance, BaseLimits};
use moca_tasks::control::arm::{
    ArmControlConfig, ArmController, ArmInput, ArmTarget, ControlMode, GainTargets, TargetFrame,
};
use moca_testkit::{allocations_in, CountingAllocator};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn control_cycles_allocate_nothing() {
    let arm = Model::from_urdf_str(PANDA_URDF).unwrap();
    let base = MobileBaseConfig::parse(DEFAULT_MOBILE_BASE).unwrap().mobile_base();
    let wb = AdmittanceGains {
        mass: [32.5, 32.5, 6.5],
        damping: [65.0, 65.0, 13.0],
    };
    let mut ctl = ArmController::new(
        arm.on_mobile_base(&base).unwrap(),
        ArmControlConfig::default(),
        &wb,
        1e-3,
    )
    .unwrap();
    let mut input = ArmInput {
        q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785],
        dq: [0.05; 7],
        tau_ext: [0.1, -0.2, 0.1, 0.3, 0.0, 0.1, 0.0],
        base_pose: [0.5, -0.2, 0.1],
        base_velocity: [0.1, 0.0, 0.05],
        target: ArmTarget {
            position: [1.0, 0.0, 0.9],
            orientation: [1.0, 0.0, 0.0, 0.0],
            twist: [0.0; 6],
            frame: TargetFrame::World,
        },
        mode: ControlMode::Decoupled,
        gains: GainTargets {
            stiffness: [200.0, 200.0, 200.0, 10.0, 10.0, 10.0],
            eta_base: 8f64.sqrt(),
            eta_arm: 1.0,
            nullspace_scale: 1.0,
        },
        base_reference: None,
    };
    let mut adm = BaseAdmittance::new(1e-3, BaseLimits::default()).unwrap();
    let haptic = AdmittanceGains {
        mass: [20.0, 20.0, 4.0],
        damping: [40.0, 40.0, 8.0],
    };
    let mut checksum = 0.0;
    let n = allocations_in(|| {
        for k in 0..3000 {
            input.mode = if k < 1000 {
                ControlMode::Decoupled
            } else {
                ControlMode::WholeBody
            };
            input.q[0] = 0.001 * (k % 100) as f64;
            if k == 2500 {
                input.q[1] = f64::NAN;
            }
            let out = ctl.step(&input);
            let v = adm.step(Some(&out.base_torque), if k < 1000 { &haptic } else { &wb });
            checksum += out.tau[0] + v.velocity[0];
        }
    });
    assert!(checksum.is_finite());
    assert_eq!(n, 0, "allocations in 3000 control cycles");
}

#[test]
fn sampling_a_trajectory_and_allocating_its_times_allocate_nothing() {
    use moca_tasks::planning::spline::Boundary;
    use moca_tasks::planning::timing::{allocate, TimingConfig};
    use moca_tasks::planning::trajectory::{Trajectory, DIM};
    let points: Vec<[f64; DIM]> = (0..12)
        .map(|k| [k as f64 * 0.4, (k as f64 * 0.7).sin(), 0.9, 0.0, 0.0, 0.1 * k as f64])
        .collect();
    let mut t = Trajectory::default();
    let mut sum = 0.0;
    let n = allocations_in(|| {
        allocate(&points, &Boundary::default(), &TimingConfig::default(), 7, &mut t).unwrap();
        let mut time = 0.0;
        while time < t.duration() {
            sum += t.sample(time).unwrap().position[0];
            time += 1e-3;
        }
    });
    assert!(sum.is_finite());
    assert_eq!(n, 0, "allocations in Algorithm 1 and 1 kHz sampling");
}
