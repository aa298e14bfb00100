//! The robot model's per-cycle bundle, as the arm loop runs it each 1 ms: FK, the TCP's
//! world-aligned Jacobian, M, g and C(q, dq) dq, for the Panda with hand (7 DoF) and for the
//! whole body on the mobile base (10 DoF); and the separate algorithms, for comparison.
//! `benches/pinocchio/run.sh` times Pinocchio's C++ on the same arm bundle.

use criterion::{criterion_group, criterion_main, Criterion};
use moca_model::algorithms::{
    coriolis_matrix, crba, forward_kinematics, frame_jacobian, frame_placement, rnea, ReferenceFrame,
};
use moca_model::spatial::{Inertia, Se3};
use moca_model::terms::compute_all_terms;
use moca_model::{Data, MobileBase, Model};
use std::hint::black_box;

const Q: [f64; 7] = [0.3, -0.7, 0.2, -2.0, 0.4, 1.8, -0.6];
const DQ: [f64; 7] = [0.5, -0.4, 0.3, 0.6, -0.7, 0.8, -0.9];

fn arm() -> Model {
    Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/config/robots/panda.urdf")).expect("panda.urdf")
}

fn bundle(c: &mut Criterion, name: &str, model: &Model, q: &[f64], dq: &[f64]) {
    let mut data = Data::new(model);
    let tcp = model.frame_id("panda_hand_tcp").expect("tcp frame");
    c.bench_function(name, |b| {
        b.iter(|| {
            compute_all_terms(model, &mut data, black_box(q), black_box(dq));
            let pose = frame_placement(model, &data, tcp);
            frame_jacobian(model, &mut data, tcp, ReferenceFrame::WorldAligned);
            black_box((
                &pose,
                &data.jacobian,
                &data.mass_matrix,
                &data.gravity_torque,
                &data.coriolis_torque,
            ));
        })
    });
}

fn benches(c: &mut Criterion) {
    let arm = arm();
    bundle(c, "arm bundle (7 DoF)", &arm, &Q, &DQ);
    let base = MobileBase {
        mount: Se3::from_xyz_rpy([0.15, 0.0, 0.4], [0.0, 0.0, 0.0]),
        inertia: Inertia::zero(),
        velocity_limits: [1.5, 1.5, 3.0],
    };
    let whole = arm.on_mobile_base(&base).expect("whole body");
    let qw: Vec<f64> = [1.0, -0.5, 0.3].iter().chain(&Q).copied().collect();
    let dqw: Vec<f64> = [0.4, 0.2, -0.3].iter().chain(&DQ).copied().collect();
    bundle(c, "whole-body bundle (10 DoF)", &whole, &qw, &dqw);

    let mut data = Data::new(&arm);
    let zeros = [0.0; 7];
    c.bench_function("arm forward kinematics", |b| {
        b.iter(|| forward_kinematics(&arm, &mut data, black_box(&Q)))
    });
    c.bench_function("arm crba", |b| b.iter(|| crba(&arm, &mut data, black_box(&Q))));
    c.bench_function("arm rnea", |b| {
        b.iter(|| rnea(&arm, &mut data, black_box(&Q), black_box(&DQ), black_box(&zeros)))
    });
    c.bench_function("arm coriolis matrix", |b| {
        b.iter(|| coriolis_matrix(&arm, &mut data, black_box(&Q), black_box(&DQ)))
    });
}

criterion_group!(model_benches, benches);
criterion_main!(model_benches);
