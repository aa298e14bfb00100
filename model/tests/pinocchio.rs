//! moca-model against Pinocchio: 200 random states of the Panda with hand (fixtures made by
//! `fixtures/make_pinocchio_fixtures.py` with Pinocchio 4.1 loading config/robots/panda.urdf).
//! Every quantity agrees to 1e-9, absolute for entries below 1 and relative above.

use moca_model::algorithms::{crba, forward_kinematics, frame_jacobian, frame_placement, rnea, ReferenceFrame};
use moca_model::{Data, Model};
use serde_json::Value;

const TOL: f64 = 1e-9;

fn close(got: f64, want: f64) -> bool {
    (got - want).abs() <= TOL * want.abs().max(1.0)
}

fn vec_of(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

fn mat_of(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(vec_of).collect()
}

#[test]
fn agrees_with_pinocchio_on_200_random_states() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/pinocchio_panda.json"
    ))
    .unwrap();
    let fx: Value = serde_json::from_str(&text).unwrap();
    let model = Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/robots/panda.urdf")).unwrap();
    let mut data = Data::new(&model);
    let cases = fx["cases"].as_array().unwrap();
    assert!(cases.len() >= 200);
    let mut worst = 0.0f64;
    let mut check = |what: &str, k: usize, got: f64, want: f64| {
        worst = worst.max((got - want).abs() / want.abs().max(1.0));
        assert!(close(got, want), "case {k}: {what}: ours {got} Pinocchio {want}");
    };
    for (k, c) in cases.iter().enumerate() {
        let q = vec_of(&c["q"]);
        let dq = vec_of(&c["dq"]);
        let ddq = vec_of(&c["ddq"]);
        let zeros = vec![0.0; q.len()];
        forward_kinematics(&model, &mut data, &q);
        for (name, f) in c["frames"].as_object().unwrap() {
            let id = model.frame_id(name).unwrap();
            let m = frame_placement(&model, &data, id);
            for (r, want) in vec_of(&f["position"]).into_iter().enumerate() {
                check(&format!("{name} position[{r}]"), k, m.translation[r], want);
            }
            for (r, row) in mat_of(&f["rotation"]).into_iter().enumerate() {
                for (col, want) in row.into_iter().enumerate() {
                    check(&format!("{name} rotation[{r},{col}]"), k, m.rotation[(r, col)], want);
                }
            }
            for (key, rf) in [
                ("jacobian_world_aligned", ReferenceFrame::WorldAligned),
                ("jacobian_local", ReferenceFrame::Local),
            ] {
                frame_jacobian(&model, &mut data, id, rf);
                for (r, row) in mat_of(&f[key]).into_iter().enumerate() {
                    for (col, want) in row.into_iter().enumerate() {
                        check(&format!("{name} {key}[{r},{col}]"), k, data.jacobian[(r, col)], want);
                    }
                }
            }
        }
        crba(&model, &mut data, &q);
        for (r, row) in mat_of(&c["mass_matrix"]).into_iter().enumerate() {
            for (col, want) in row.into_iter().enumerate() {
                check(&format!("M[{r},{col}]"), k, data.mass_matrix[(r, col)], want);
            }
        }
        rnea(&model, &mut data, &q, &zeros, &zeros);
        let g = data.tau.clone();
        for (r, want) in vec_of(&c["gravity"]).into_iter().enumerate() {
            check(&format!("g[{r}]"), k, g[r], want);
        }
        rnea(&model, &mut data, &q, &dq, &zeros);
        for (r, want) in vec_of(&c["coriolis"]).into_iter().enumerate() {
            check(&format!("C dq[{r}]"), k, data.tau[r] - g[r], want);
        }
        rnea(&model, &mut data, &q, &dq, &ddq);
        for (r, want) in vec_of(&c["rnea"]).into_iter().enumerate() {
            check(&format!("rnea[{r}]"), k, data.tau[r], want);
        }
    }
    eprintln!("worst relative/absolute difference against Pinocchio: {worst:.3e}");
}
