//! One full arm cycle as the arm process runs it each 1 ms (model bundle of the 10-DoF whole
//! body, the control law, the safety stage), in each mode and while cross-fading between
//! them; and one base admittance cycle.

use criterion::{criterion_group, criterion_main, Criterion};
use moca_model::config::{MobileBaseConfig, DEFAULT_MOBILE_BASE, PANDA_URDF};
use moca_model::Model;
use moca_tasks::control::admittance::{AdmittanceGains, BaseAdmittance, BaseLimits};
use moca_tasks::control::arm::{
    ArmControlConfig, ArmController, ArmInput, ArmTarget, ControlMode, GainTargets, TargetFrame,
};
use std::hint::black_box;

fn controller() -> ArmController {
    let arm = Model::from_urdf_str(PANDA_URDF).expect("panda");
    let base = MobileBaseConfig::parse(DEFAULT_MOBILE_BASE)
        .expect("base")
        .mobile_base();
    let wb = AdmittanceGains {
        mass: [32.5, 32.5, 6.5],
        damping: [65.0, 65.0, 13.0],
    };
    ArmController::new(
        arm.on_mobile_base(&base).expect("whole body"),
        ArmControlConfig::default(),
        &wb,
        1e-3,
    )
    .expect("controller")
}

fn input(mode: ControlMode) -> ArmInput {
    ArmInput {
        q: [0.3, -0.7, 0.2, -2.0, 0.4, 1.8, -0.6],
        dq: [0.5, -0.4, 0.3, 0.6, -0.7, 0.8, -0.9],
        tau_ext: [0.1, -0.2, 0.1, 0.3, 0.0, 0.1, 0.0],
        base_pose: [1.0, -0.5, 0.3],
        base_velocity: [0.4, 0.2, -0.3],
        target: ArmTarget {
            position: [1.6, -0.3, 0.9],
            orientation: [1.0, 0.0, 0.0, 0.0],
            twist: [0.0; 6],
            frame: TargetFrame::World,
        },
        mode,
        gains: GainTargets {
            stiffness: [200.0, 200.0, 200.0, 10.0, 10.0, 10.0],
            eta_base: 8f64.sqrt(),
            eta_arm: 1.0,
            nullspace_scale: 1.0,
        },
        base_reference: None,
    }
}

fn benches(c: &mut Criterion) {
    for (name, mode) in [
        ("arm cycle, decoupled (impedance + null space)", ControlMode::Decoupled),
        ("arm cycle, whole body (weighted, 10 DoF)", ControlMode::WholeBody),
    ] {
        let mut ctl = controller();
        let inp = input(mode);
        // Settle the cross-fade first: the steady state of the mode is what is timed.
        for _ in 0..1000 {
            ctl.step(&inp);
        }
        c.bench_function(name, |b| b.iter(|| black_box(ctl.step(black_box(&inp)))));
    }
    // Both laws run while the modes cross-fade: the worst case of a cycle.
    let mut ctl = controller();
    let mut inp = input(ControlMode::WholeBody);
    c.bench_function("arm cycle, cross-fading (both laws)", |b| {
        b.iter(|| {
            let out = ctl.step(black_box(&inp));
            // Turn around before the fade completes, so every timed cycle runs both laws.
            if out.blend > 0.9 {
                inp.mode = ControlMode::Decoupled;
            } else if out.blend < 0.1 {
                inp.mode = ControlMode::WholeBody;
            }
            black_box(out)
        })
    });
    let mut adm = BaseAdmittance::new(1e-3, BaseLimits::default()).expect("admittance");
    let gains = AdmittanceGains {
        mass: [20.0, 20.0, 4.0],
        damping: [40.0, 40.0, 8.0],
    };
    let tau = [8.0, -3.0, 0.5];
    c.bench_function("base admittance cycle", |b| {
        b.iter(|| black_box(adm.step(Some(black_box(&tau)), &gains)))
    });
}

criterion_group!(control_benches, benches);
criterion_main!(control_benches);
