//! Properties every rigid-body model must have, checked on the Panda with hand and on the
//! whole body (the arm on the mobile base) at seeded random states: M symmetric positive
//! definite and equal to RNEA's columns, RNEA = M ddq + C dq + g, dM/dt = C + C^T, the
//! Jacobian against finite differences of FK, and energy conserved under zero torque.

use moca_model::algorithms::{
    coriolis_matrix, crba, forward_kinematics, frame_jacobian, frame_placement, kinetic_energy, potential_energy, rnea,
    ReferenceFrame,
};
use moca_model::spatial::{Inertia, Se3};
use moca_model::terms::compute_all_terms;
use moca_model::{Data, MobileBase, Model};
use moca_testkit::SplitMix64 as Rng;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

fn panda() -> Model {
    Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/robots/panda.urdf")).unwrap()
}

fn whole_body() -> Model {
    let base = MobileBase {
        mount: Se3::from_xyz_rpy([0.15, 0.02, 0.4], [0.0, 0.0, 0.2]),
        inertia: Inertia {
            mass: 60.0,
            com: Vector3::new(-0.05, 0.0, 0.2),
            inertia: Matrix3::from_diagonal(&Vector3::new(2.5, 3.5, 4.5)),
        },
        velocity_limits: [1.5, 1.5, 3.0],
    };
    panda().on_mobile_base(&base).unwrap()
}

/// A random state inside the position and velocity limits (base positions within 5 m).
fn random_state(model: &Model, rng: &mut Rng) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut q = Vec::new();
    let mut dq = Vec::new();
    let mut ddq = Vec::new();
    for j in &model.joints[1..] {
        let (lo, hi) = j.position_limits;
        let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (-5.0, 5.0) };
        q.push(rng.uniform(lo, hi));
        dq.push(rng.uniform(-j.velocity_limit, j.velocity_limit));
        ddq.push(rng.uniform(-5.0, 5.0));
    }
    (q, dq, ddq)
}

fn models() -> [(&'static str, Model); 2] {
    [("arm", panda()), ("whole body", whole_body())]
}

const STATES: usize = 50;

#[test]
fn mass_matrix_is_symmetric_positive_definite_and_the_columns_of_rnea() {
    for (name, m) in models() {
        let mut d = Data::new(&m);
        let mut rng = Rng(1);
        let zeros = vec![0.0; m.nv()];
        for _ in 0..STATES {
            let (q, _, _) = random_state(&m, &mut rng);
            crba(&m, &mut d, &q);
            let mm = d.mass_matrix.clone();
            assert!(
                (&mm - mm.transpose()).norm() < 1e-12 * mm.norm(),
                "{name}: M not symmetric"
            );
            let eig = mm.clone().symmetric_eigen();
            assert!(eig.eigenvalues.min() > 0.0, "{name}: M not positive definite at {q:?}");
            rnea(&m, &mut d, &q, &zeros, &zeros);
            let g = d.tau.clone();
            for i in 0..m.nv() {
                let mut e = zeros.clone();
                e[i] = 1.0;
                rnea(&m, &mut d, &q, &zeros, &e);
                let col = &d.tau - &g;
                assert!((col - mm.column(i)).norm() < 1e-11 * mm.norm(), "{name}: M column {i}");
            }
        }
    }
}

#[test]
fn rnea_is_m_ddq_plus_c_dq_plus_g() {
    for (name, m) in models() {
        let mut d = Data::new(&m);
        let mut rng = Rng(2);
        for _ in 0..STATES {
            let (q, dq, ddq) = random_state(&m, &mut rng);
            coriolis_matrix(&m, &mut d, &q, &dq);
            let c = d.coriolis_matrix.clone();
            compute_all_terms(&m, &mut d, &q, &dq);
            let (dqv, ddqv) = (DVector::from_column_slice(&dq), DVector::from_column_slice(&ddq));
            let c_dq = &c * &dqv;
            assert!(
                (&c_dq - &d.coriolis_torque).norm() < 1e-10 * (1.0 + c_dq.norm()),
                "{name}: C dq"
            );
            let sum = &d.mass_matrix * &ddqv + &c_dq + &d.gravity_torque;
            rnea(&m, &mut d, &q, &dq, &ddq);
            assert!((&sum - &d.tau).norm() < 1e-10 * (1.0 + sum.norm()), "{name}: RNEA");
        }
    }
}

#[test]
fn the_time_derivative_of_m_is_c_plus_c_transpose() {
    for (name, m) in models() {
        let mut d = Data::new(&m);
        let mut rng = Rng(3);
        let h = 1e-6;
        for _ in 0..STATES {
            let (q, dq, _) = random_state(&m, &mut rng);
            let at = |d: &mut Data, s: f64| {
                let qs: Vec<f64> = q.iter().zip(&dq).map(|(q, v)| q + s * v).collect();
                crba(&m, d, &qs);
                d.mass_matrix.clone()
            };
            let dm: DMatrix<f64> = (at(&mut d, h) - at(&mut d, -h)) / (2.0 * h);
            coriolis_matrix(&m, &mut d, &q, &dq);
            let c = d.coriolis_matrix.clone();
            let err = (&dm - (&c + c.transpose())).norm();
            assert!(err < 1e-6 * (1.0 + dm.norm()), "{name}: |dM/dt - C - C^T| = {err}");
            let n = &dm - &c * 2.0;
            assert!(
                (&n + n.transpose()).norm() < 1e-6 * (1.0 + dm.norm()),
                "{name}: dM/dt - 2C not skew"
            );
        }
    }
}

/// Angular velocity from two rotations h apart on either side: the axial vector of dR R^T.
fn angular_rate(rp: &Matrix3<f64>, rm: &Matrix3<f64>, h: f64) -> Vector3<f64> {
    let w = (rp - rm) / (2.0 * h) * ((rp + rm) * 0.5).transpose();
    Vector3::new(w[(2, 1)] - w[(1, 2)], w[(0, 2)] - w[(2, 0)], w[(1, 0)] - w[(0, 1)]) * 0.5
}

#[test]
fn jacobians_are_finite_differences_of_forward_kinematics() {
    for (name, m) in models() {
        let mut d = Data::new(&m);
        let mut rng = Rng(4);
        let tcp = m.frame_id("panda_hand_tcp").unwrap();
        let h = 1e-6;
        for _ in 0..STATES {
            let (q, _, _) = random_state(&m, &mut rng);
            forward_kinematics(&m, &mut d, &q);
            let centre = frame_placement(&m, &d, tcp);
            frame_jacobian(&m, &mut d, tcp, ReferenceFrame::WorldAligned);
            let world = d.jacobian.clone();
            frame_jacobian(&m, &mut d, tcp, ReferenceFrame::Local);
            let local = d.jacobian.clone();
            for k in 0..m.nv() {
                let mut place = |s: f64| {
                    let mut qs = q.clone();
                    qs[k] += s;
                    forward_kinematics(&m, &mut d, &qs);
                    frame_placement(&m, &d, tcp)
                };
                let (tp, tm) = (place(h), place(-h));
                let v = (tp.translation - tm.translation) / (2.0 * h);
                let w = angular_rate(&tp.rotation, &tm.rotation, h);
                let rt = centre.rotation.transpose();
                for r in 0..3 {
                    assert!((world[(r, k)] - v[r]).abs() < 1e-7, "{name}: J linear [{r},{k}]");
                    assert!((world[(r + 3, k)] - w[r]).abs() < 1e-7, "{name}: J angular [{r},{k}]");
                    assert!(
                        (local[(r, k)] - (rt * v)[r]).abs() < 1e-7,
                        "{name}: local J linear [{r},{k}]"
                    );
                    assert!(
                        (local[(r + 3, k)] - (rt * w)[r]).abs() < 1e-7,
                        "{name}: local J angular"
                    );
                }
            }
        }
    }
}

/// ddq = M^-1 (-C dq - g): the free motion, with no torque and no friction.
fn free_acceleration(m: &Model, d: &mut Data, q: &[f64], dq: &[f64]) -> DVector<f64> {
    compute_all_terms(m, d, q, dq);
    let rhs = -(&d.coriolis_torque + &d.gravity_torque);
    d.mass_matrix
        .clone()
        .cholesky()
        .expect("M is positive definite")
        .solve(&rhs)
}

fn total_energy(m: &Model, d: &mut Data, q: &[f64], dq: &[f64]) -> f64 {
    let t = kinetic_energy(m, d, q, dq);
    t + potential_energy(m, d)
}

#[test]
fn energy_is_conserved_under_zero_torque() {
    for (name, m) in models() {
        let mut d = Data::new(&m);
        let mut rng = Rng(5);
        let (mut q, dq0, _) = random_state(&m, &mut rng);
        let mut dq: DVector<f64> = DVector::from_column_slice(&dq0) * 0.5;
        let e0 = total_energy(&m, &mut d, &q, dq.as_slice());
        // Energy scale: the initial kinetic energy plus the work gravity can do over 1 m.
        let scale = kinetic_energy(&m, &mut d, &q, dq.as_slice()) + 18.0 * 9.81;
        let dt = 2.5e-4;
        let mut worst = 0.0f64;
        for _ in 0..4000 {
            let qv = DVector::from_column_slice(&q);
            let shift = |a: &DVector<f64>, b: &DVector<f64>, s: f64| a + b * s;
            let k1v = free_acceleration(&m, &mut d, &q, dq.as_slice());
            let k1q = dq.clone();
            let (q2, v2) = (shift(&qv, &k1q, dt / 2.0), shift(&dq, &k1v, dt / 2.0));
            let k2v = free_acceleration(&m, &mut d, q2.as_slice(), v2.as_slice());
            let (q3, v3) = (shift(&qv, &v2, dt / 2.0), shift(&dq, &k2v, dt / 2.0));
            let k3v = free_acceleration(&m, &mut d, q3.as_slice(), v3.as_slice());
            let (q4, v4) = (shift(&qv, &v3, dt), shift(&dq, &k3v, dt));
            let k4v = free_acceleration(&m, &mut d, q4.as_slice(), v4.as_slice());
            let qn = &qv + (&k1q + &v2 * 2.0 + &v3 * 2.0 + &v4) * (dt / 6.0);
            dq += (&k1v + &k2v * 2.0 + &k3v * 2.0 + &k4v) * (dt / 6.0);
            q = qn.as_slice().to_vec();
            let e = total_energy(&m, &mut d, &q, dq.as_slice());
            worst = worst.max((e - e0).abs() / scale);
        }
        eprintln!("{name}: worst energy drift over 1 s of free motion: {worst:.2e} of {scale:.1} J");
        assert!(worst < 1e-8, "{name}: energy drifted by {worst:.2e} of {scale:.1} J");
    }
}
