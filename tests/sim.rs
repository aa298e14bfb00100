//! The lockstep simulation: deterministic (the same seed gives byte-identical recordings,
//! another seed does not), and `moca sim` on the command line.

use moca::config::{MocaConfig, DEFAULT_MOCA_CONFIG};
use moca::lockstep::{run, LockstepOptions, RECORDING_MAGIC, RECORD_COLUMNS};
use moca_hal::sim::world::Scenario;
use std::process::Command;

const MOCA: &str = env!("CARGO_BIN_EXE_moca");

fn options(seed: u64, duration_s: f64) -> LockstepOptions {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/scenarios/follow_me.toml")).unwrap();
    LockstepOptions {
        scenario: Scenario::parse(&text).unwrap(),
        config: MocaConfig::parse(DEFAULT_MOCA_CONFIG).unwrap(),
        seed,
        duration_s,
        record_every: 10,
    }
}

fn recording(seed: u64, duration_s: f64) -> Vec<u8> {
    let mut bytes = Vec::new();
    let report = run(&options(seed, duration_s), Some(&mut bytes)).unwrap();
    assert_eq!(report.ticks, (duration_s * 1000.0) as u64);
    assert_eq!(report.records, (duration_s * 100.0) as u64);
    bytes
}

#[test]
fn the_same_seed_gives_the_same_bytes_and_another_seed_does_not() {
    // 20 s: the partner's pause, then 5 s of haptic guidance moving the base.
    let a = recording(5, 20.0);
    let b = recording(5, 20.0);
    let c = recording(6, 20.0);
    assert_eq!(&a[..8], RECORDING_MAGIC);
    assert_eq!(a.len(), 12 + 2000 * RECORD_COLUMNS.len() * 8);
    assert!(a == b, "two runs with seed 5 differ");
    assert!(a != c, "seeds 5 and 6 gave the same recording");
}

#[test]
fn the_partner_moves_the_robot_in_haptic_guidance() {
    let report = run(&options(1, 20.0), None).unwrap();
    // 5 s of a 10 N push on admittance D = 40 N s/m: up to about 1.25 m.
    assert!(report.base_travel_m > 0.5, "{report:?}");
    assert!(report.max_push_n <= 10.0 + 1e-9);
    assert_eq!(report.law_failures, 0);
    assert_eq!(report.safety_faults, 0);
}

#[test]
fn moca_sim_runs_and_refuses_what_it_cannot_do() {
    let path = std::env::temp_dir().join(format!("moca-sim-{}.bin", std::process::id()));
    let out = Command::new(MOCA)
        .args(["sim", "--lockstep", "--duration", "0.2", "--record"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("\"lockstep_report\""), "{stdout}");
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(bytes.len(), 12 + 20 * RECORD_COLUMNS.len() * 8);
    std::fs::remove_file(&path).unwrap();

    let out = Command::new(MOCA).args(["sim"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--lockstep"));

    let bad = std::env::temp_dir().join(format!("moca-sim-bad-{}.toml", std::process::id()));
    std::fs::write(&bad, "name = \"x\"\nduration = 1.0\nspeed = 3\n").unwrap();
    let out = Command::new(MOCA)
        .args(["sim", "--lockstep", "--scenario"])
        .arg(&bad)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success() && err.contains("speed"), "{err}");
    std::fs::remove_file(&bad).unwrap();
}

#[test]
fn the_robot_approaches_is_guided_to_the_toolbox_and_places_it_on_its_carriage() {
    // Phase 1 (visual guidance to the standing worker) and phase 2 (haptic guidance, the
    // button, the grasp and the placement) of the paper's experiment; phase 3 is not yet
    // reliable (see the closing note of this work).
    let report = run(&options(1, 60.0), None).unwrap();
    assert!(report.goals >= 1, "the follow-me machine sent a goal: {report:?}");
    assert!(
        report.mode_changes >= 4,
        "visual, haptic, manipulation, haptic: {report:?}"
    );
    assert_eq!(report.toolbox, "on_carriage", "{report:?}");
    assert_eq!((report.law_failures, report.safety_faults), (0, 0));
}
