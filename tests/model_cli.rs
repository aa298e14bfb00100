//! `moca model --json` against Pinocchio: the first cases of model/tests/fixtures (made by
//! Pinocchio 4.1 from the same URDF), every key to 1e-9; and its errors on bad input.

use serde_json::Value;
use std::process::Command;

const MOCA: &str = env!("CARGO_BIN_EXE_moca");

fn fixtures() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/model/tests/fixtures/pinocchio_panda.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn csv(v: &Value) -> String {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| format!("{:e}", x.as_f64().unwrap()))
        .collect::<Vec<_>>()
        .join(",")
}

fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(MOCA).arg("model").args(args).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Every number of `got` equals `want`'s to 1e-9 (absolute below 1, relative above).
fn assert_close(what: &str, got: &Value, want: &Value) {
    match (got, want) {
        (Value::Array(g), Value::Array(w)) => {
            assert_eq!(g.len(), w.len(), "{what}: shape");
            for (k, (g, w)) in g.iter().zip(w).enumerate() {
                assert_close(&format!("{what}[{k}]"), g, w);
            }
        }
        _ => {
            let (g, w) = (got.as_f64().unwrap(), want.as_f64().unwrap());
            assert!(
                (g - w).abs() <= 1e-9 * w.abs().max(1.0),
                "{what}: moca {g} Pinocchio {w}"
            );
        }
    }
}

#[test]
fn the_arm_matches_pinocchio() {
    let fx = fixtures();
    for case in fx["cases"].as_array().unwrap().iter().take(5) {
        let (q, dq, ddq) = (csv(&case["q"]), csv(&case["dq"]), csv(&case["ddq"]));
        let (ok, out, err) = run(&["--q", &q, "--dq", &dq, "--ddq", &ddq, "--json"]);
        assert!(ok, "{err}");
        let got: Value = serde_json::from_str(&out).unwrap();
        let tcp = &case["frames"]["panda_hand_tcp"];
        assert_close("position", &got["position"], &tcp["position"]);
        assert_close("rotation", &got["rotation"], &tcp["rotation"]);
        assert_close("jacobian", &got["jacobian"], &tcp["jacobian_world_aligned"]);
        for key in ["mass_matrix", "gravity", "coriolis", "rnea"] {
            assert_close(key, &got[key], &case[key]);
        }
        let (ok, out, err) = run(&["--q", &q, "--frame", "panda_link8", "--local", "--json"]);
        assert!(ok, "{err}");
        let got: Value = serde_json::from_str(&out).unwrap();
        let flange = &case["frames"]["panda_link8"];
        assert_close("flange position", &got["position"], &flange["position"]);
        assert_close("flange local jacobian", &got["jacobian"], &flange["jacobian_local"]);
        assert!(got.get("rnea").is_none(), "rnea only with --ddq");
    }
}

#[test]
fn the_whole_body_matches_pinocchio() {
    let fx = fixtures();
    let wb = &fx["whole_body"];
    // The fixture's own base, written as a mobile_base.toml.
    let inertia = &wb["base_inertia"];
    let i = |r: usize, c: usize| inertia[r][c].as_f64().unwrap();
    let toml = format!(
        "velocity_limits = [1.5, 1.5, 3.0]\n[mount]\nxyz = [{}]\nrpy = [{}]\n[body]\nmass = {}\ncom = [{}]\ninertia = [{}, {}, {}, {}, {}, {}]\n",
        csv(&wb["mount_xyz"]),
        csv(&wb["mount_rpy"]),
        wb["base_mass"],
        csv(&wb["base_com"]),
        i(0, 0),
        i(0, 1),
        i(0, 2),
        i(1, 1),
        i(1, 2),
        i(2, 2)
    );
    let path = std::env::temp_dir().join(format!("moca-model-cli-base-{}.toml", std::process::id()));
    std::fs::write(&path, toml).unwrap();
    for case in wb["cases"].as_array().unwrap().iter().take(3) {
        let (q, dq, ddq) = (csv(&case["q"]), csv(&case["dq"]), csv(&case["ddq"]));
        let base = path.to_str().unwrap();
        let (ok, out, err) = run(&[
            "--whole-body",
            "--base",
            base,
            "--q",
            &q,
            "--dq",
            &dq,
            "--ddq",
            &ddq,
            "--json",
        ]);
        assert!(ok, "{err}");
        let got: Value = serde_json::from_str(&out).unwrap();
        assert_close("position", &got["position"], &case["position"]);
        assert_close("jacobian", &got["jacobian"], &case["jacobian_world_aligned"]);
        for key in ["mass_matrix", "gravity", "coriolis", "rnea"] {
            assert_close(key, &got[key], &case[key]);
        }
    }
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn bad_input_is_named() {
    let (ok, _, err) = run(&["--q", "0,0,0"]);
    assert!(
        !ok && err.contains("--q: 3 values given, the model has 7 joints"),
        "{err}"
    );
    let (ok, _, err) = run(&["--q", "0,0,0,0,0,0,x"]);
    assert!(!ok && err.contains("`x` is not a number"), "{err}");
    let (ok, _, err) = run(&["--q", "0,0,0,0,0,0,0", "--dq", "0,0,0,0,0,inf,0"]);
    assert!(
        !ok && err.contains("panda_joint6") && err.contains("not finite"),
        "{err}"
    );
    let (ok, _, err) = run(&["--q", "0,0,0,0,0,0,0", "--frame", "gripper"]);
    assert!(!ok && err.contains("no frame named `gripper`"), "{err}");
    let (ok, _, err) = run(&["--urdf", "/nonexistent.urdf", "--q", "0"]);
    assert!(!ok && err.contains("/nonexistent.urdf"), "{err}");
}
