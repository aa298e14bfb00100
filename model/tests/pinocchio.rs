//! moca-model against Pinocchio: 200 random states of the Panda with hand and 100 of the
//! whole body (the arm on a base of three virtual joints), fixtures made by
//! `fixtures/make_pinocchio_fixtures.py` with Pinocchio 4.1 loading config/robots/panda.urdf.
//! Every quantity, from both the joint-frame algorithms and the world-frame
//! `compute_all_terms`, agrees to 1e-9: absolute for entries below 1, relative above.

use moca_model::algorithms::{
    coriolis_matrix, crba, forward_kinematics, frame_jacobian, frame_placement, rnea, ReferenceFrame,
};
use moca_model::spatial::{Inertia, Se3};
use moca_model::terms::compute_all_terms;
use moca_model::{Data, MobileBase, Model};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use serde_json::Value;

const TOL: f64 = 1e-9;

fn vec_of(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

fn mat_of(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(vec_of).collect()
}

fn fixtures() -> Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/pinocchio_panda.json"
    ))
    .unwrap();
    serde_json::from_str(&text).unwrap()
}

fn panda() -> Model {
    Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/robots/panda.urdf")).unwrap()
}

/// Compares and remembers the worst difference.
#[derive(Default)]
struct Checker {
    worst: f64,
}

impl Checker {
    fn scalar(&mut self, what: &str, k: usize, got: f64, want: f64) {
        let scaled = (got - want).abs() / want.abs().max(1.0);
        self.worst = self.worst.max(scaled);
        assert!(scaled <= TOL, "case {k}: {what}: ours {got} Pinocchio {want}");
    }

    fn vector(&mut self, what: &str, k: usize, got: &DVector<f64>, want: &Value) {
        let want = vec_of(want);
        assert_eq!(got.len(), want.len(), "{what}");
        for (r, w) in want.into_iter().enumerate() {
            self.scalar(&format!("{what}[{r}]"), k, got[r], w);
        }
    }

    fn matrix(&mut self, what: &str, k: usize, got: &DMatrix<f64>, want: &Value) {
        let want = mat_of(want);
        assert_eq!((got.nrows(), got.ncols()), (want.len(), want[0].len()), "{what}");
        for (r, row) in want.into_iter().enumerate() {
            for (c, w) in row.into_iter().enumerate() {
                self.scalar(&format!("{what}[{r},{c}]"), k, got[(r, c)], w);
            }
        }
    }

    fn placement(&mut self, what: &str, k: usize, m: &Se3, position: &Value, rotation: &Value) {
        self.vector(
            &format!("{what} position"),
            k,
            &DVector::from_column_slice(m.translation.as_slice()),
            position,
        );
        self.matrix(
            &format!("{what} rotation"),
            k,
            &DMatrix::from_fn(3, 3, |r, c| m.rotation[(r, c)]),
            rotation,
        );
    }

    /// M, g, C dq, the Coriolis matrix and RNEA of one state, by every path we have.
    fn dynamics(&mut self, model: &Model, data: &mut Data, k: usize, c: &Value) {
        let q = vec_of(&c["q"]);
        let dq = vec_of(&c["dq"]);
        let ddq = vec_of(&c["ddq"]);
        let zeros = vec![0.0; q.len()];
        crba(model, data, &q);
        self.matrix("M (crba)", k, &data.mass_matrix.clone(), &c["mass_matrix"]);
        rnea(model, data, &q, &zeros, &zeros);
        let g = data.tau.clone();
        self.vector("g (rnea)", k, &g, &c["gravity"]);
        rnea(model, data, &q, &dq, &zeros);
        self.vector("C dq (rnea)", k, &(&data.tau - &g), &c["coriolis"]);
        rnea(model, data, &q, &dq, &ddq);
        self.vector("rnea", k, &data.tau.clone(), &c["rnea"]);
        data.mass_matrix.fill(f64::NAN);
        compute_all_terms(model, data, &q, &dq);
        self.matrix("M (compute_all_terms)", k, &data.mass_matrix.clone(), &c["mass_matrix"]);
        self.vector("g (compute_all_terms)", k, &data.gravity_torque.clone(), &c["gravity"]);
        self.vector(
            "C dq (compute_all_terms)",
            k,
            &data.coriolis_torque.clone(),
            &c["coriolis"],
        );
        coriolis_matrix(model, data, &q, &dq);
        self.matrix(
            "coriolis matrix",
            k,
            &data.coriolis_matrix.clone(),
            &c["coriolis_matrix"],
        );
    }
}

#[test]
fn the_arm_agrees_with_pinocchio_on_200_random_states() {
    let fx = fixtures();
    let model = panda();
    let mut data = Data::new(&model);
    let cases = fx["cases"].as_array().unwrap();
    assert!(cases.len() >= 200);
    let mut check = Checker::default();
    for (k, c) in cases.iter().enumerate() {
        let q = vec_of(&c["q"]);
        forward_kinematics(&model, &mut data, &q);
        for (name, f) in c["frames"].as_object().unwrap() {
            let id = model.frame_id(name).unwrap();
            let m = frame_placement(&model, &data, id);
            check.placement(name, k, &m, &f["position"], &f["rotation"]);
            for (key, rf) in [
                ("jacobian_world_aligned", ReferenceFrame::WorldAligned),
                ("jacobian_local", ReferenceFrame::Local),
            ] {
                frame_jacobian(&model, &mut data, id, rf);
                check.matrix(&format!("{name} {key}"), k, &data.jacobian.clone(), &f[key]);
            }
        }
        check.dynamics(&model, &mut data, k, c);
    }
    eprintln!("arm: worst scaled difference against Pinocchio: {:.3e}", check.worst);
}

#[test]
fn the_whole_body_agrees_with_pinocchio_on_100_random_states() {
    let fx = fixtures();
    let wb = &fx["whole_body"];
    let arr3 = |v: &Value| {
        let v = vec_of(v);
        [v[0], v[1], v[2]]
    };
    let rows = mat_of(&wb["base_inertia"]);
    let base = MobileBase {
        mount: Se3::from_xyz_rpy(arr3(&wb["mount_xyz"]), arr3(&wb["mount_rpy"])),
        inertia: Inertia {
            mass: wb["base_mass"].as_f64().unwrap(),
            com: Vector3::from(arr3(&wb["base_com"])),
            inertia: Matrix3::from_fn(|r, c| rows[r][c]),
        },
        velocity_limits: [1.5, 1.5, 3.0],
    };
    let model = panda().on_mobile_base(&base).unwrap();
    assert_eq!(model.nv(), 10);
    let mut data = Data::new(&model);
    let frame = model.frame_id(wb["frame"].as_str().unwrap()).unwrap();
    let cases = wb["cases"].as_array().unwrap();
    assert!(cases.len() >= 100);
    let mut check = Checker::default();
    for (k, c) in cases.iter().enumerate() {
        forward_kinematics(&model, &mut data, &vec_of(&c["q"]));
        check.placement(
            "tcp",
            k,
            &frame_placement(&model, &data, frame),
            &c["position"],
            &c["rotation"],
        );
        frame_jacobian(&model, &mut data, frame, ReferenceFrame::WorldAligned);
        check.matrix("tcp jacobian", k, &data.jacobian.clone(), &c["jacobian_world_aligned"]);
        check.dynamics(&model, &mut data, k, c);
    }
    eprintln!(
        "whole body: worst scaled difference against Pinocchio: {:.3e}",
        check.worst
    );
}
