//! The recording opens as Foxglove reads it: `tests/foxglove/validate.py`, with the official
//! Python `mcap` reader and `jsonschema`, checks every message of every channel of a run's
//! `recording.mcap` against its schema, the Foxglove schemas against the ones published in
//! `@foxglove/schemas`, and that the scene is there and consistent (the hand through the
//! frame tree where the world had it), and that the shipped Foxglove layout
//! (`config/foxglove/layout.json`) names only what the recording has.

use std::path::{Path, PathBuf};
use std::process::Command;

const MOCA: &str = env!("CARGO_BIN_EXE_moca");

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

#[test]
fn a_recording_validates_against_its_schemas_and_foxglove_s_published_ones() {
    let python = repo("target/venv-foxglove/bin/python");
    let published = repo("target/foxglove-published");
    assert!(
        python.exists() && published.join("SceneUpdate.json").exists(),
        "{} or {} is missing: .ci/run makes them (a venv with mcap and jsonschema; \
         report/schemas/foxglove/fetch.sh 2.1.0 target/foxglove-published)",
        python.display(),
        published.display()
    );
    let dir = std::env::temp_dir().join(format!("moca-foxglove-{}", std::process::id()));
    // 30 s: the approach in visual guidance and the haptic guidance to the toolbox.
    let out = Command::new(MOCA)
        .args(["sim", "--lockstep", "--duration", "30", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let found = dir.join("validated.json");
    let v = Command::new(&python)
        .arg(repo("tests/foxglove/validate.py"))
        .arg(dir.join("recording.mcap"))
        .arg(&published)
        .arg(&found)
        .arg(repo("config/foxglove/layout.json"))
        .output()
        .unwrap();
    assert!(v.status.success(), "{}", String::from_utf8_lossy(&v.stderr));
    let found: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&found).unwrap()).unwrap();
    // Every recorded row on each signal topic; the scene at its rates (20 Hz, 10 Hz).
    assert_eq!(found["topics"]["/moca/arm/state"], 3000, "{found}");
    assert!(found["topics"]["/tf"].as_u64().unwrap() >= 600, "{found}");
    assert!(found["topics"]["/laser"].as_u64().unwrap() >= 290, "{found}");
    assert_eq!(found["laser_beams"], 541);
    assert!(found["layout_named"].as_array().unwrap().len() >= 10, "{found}");
    std::fs::remove_dir_all(&dir).unwrap();
}
