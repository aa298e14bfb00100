//! The lockstep simulation: deterministic (the same seed gives byte-identical recordings,
//! another seed does not), and `moca sim` on the command line.

use moca::config::MocaConfig;
use moca::exec::lockstep::{run, LockstepOptions};
use moca::exec::Run;
use moca_hal::sim::world::Scenario;
use moca_report::document::{checks, phase_starts};
use moca_report::record::{RunReport, TracePoint, RECORDING_MAGIC, RECORD_COLUMNS};
use std::process::Command;

mod common;

const MOCA: &str = env!("CARGO_BIN_EXE_moca");

fn options(seed: u64, duration_s: f64) -> LockstepOptions {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/scenarios/follow_me.toml")).unwrap();
    LockstepOptions {
        run: Run {
            map: None,
            scenario: Scenario::parse(&text).unwrap(),
            config: MocaConfig::builtin().unwrap(),
            seed,
            duration_s,
        },
        record_every: 10,
        trace_every: 0,
        faults: Vec::new(),
        progress: false,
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
    let dir = std::env::temp_dir().join(format!("moca-sim-{}", std::process::id()));
    let out = Command::new(MOCA)
        .args(["sim", "--lockstep", "--duration", "0.2", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("run directory"), "{stdout}");
    let bytes = std::fs::read(dir.join("recording.bin")).unwrap();
    assert_eq!(bytes.len(), 12 + 20 * RECORD_COLUMNS.len() * 8);
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["run_report"]["ticks"], 200);
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("| collisions of the base |"), "{md}");
    let mcap = std::fs::read(dir.join("recording.mcap")).unwrap();
    assert_eq!(&mcap[..8], b"\x89MCAP0\r\n", "an MCAP file");
    for svg in ["paths.svg", "signals.svg"] {
        let text = std::fs::read_to_string(dir.join(svg)).unwrap();
        assert!(text.starts_with("<svg") && text.trim_end().ends_with("</svg>"), "{svg}");
    }
    std::fs::remove_dir_all(&dir).unwrap();

    let out = Command::new(MOCA).args(["sim", "--duration=-1"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--duration"));

    let bad = std::env::temp_dir().join(format!("moca-sim-bad-{}.toml", std::process::id()));
    std::fs::write(&bad, "name = \"x\"\nduration = 1.0\nspeed = 3\n").unwrap();
    let out = Command::new(MOCA)
        .args(["sim", "--lockstep", "--scenario"])
        .arg(&bad)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success() && err.contains("speed"), "{err}");
    assert_eq!(
        err.matches("unknown field `speed`").count(),
        1,
        "each error once: {err}"
    );
    std::fs::remove_file(&bad).unwrap();
}

#[test]
fn moca_sim_exits_2_when_a_check_fails_and_does_not_judge_a_run_cut_short() {
    let pid = std::process::id();
    // The paper's scenario, over after 2 s: it ended without its phases, at 4 m from the
    // partner.
    let short = std::env::temp_dir().join(format!("moca-sim-short-{pid}.toml"));
    let text = include_str!("../config/scenarios/follow_me.toml").replace("duration = 180.0", "duration = 2.0");
    std::fs::write(&short, text).unwrap();
    let dir = std::env::temp_dir().join(format!("moca-sim-failed-{pid}"));
    let out = Command::new(MOCA)
        .args(["sim", "--lockstep", "--scenario"])
        .arg(&short)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert_eq!(out.status.code(), Some(2), "{stdout}{stderr}");
    assert!(
        stdout.contains("FAILED") && stderr.contains("checks failed: the three phases"),
        "{stderr}"
    );
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("**FAILED**"), "{md}");
    // The same 2 s of the whole scenario: cut short, its end not judged; no collision.
    let out = Command::new(MOCA)
        .args(["sim", "--lockstep", "--duration", "2", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}{stderr}");
    assert!(stdout.contains("not judged") && !stdout.contains("FAILED"), "{stdout}");
    // Not on a terminal: its progress as lines, while it runs.
    assert!(stderr.contains("lockstep: t    1.0/2 s"), "{stderr}");
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("The run ended at 2.0 s of the scenario's 180.0 s"), "{md}");
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::remove_file(&short).unwrap();
}

#[test]
fn the_papers_experiment_runs_end_to_end_in_lockstep() {
    // config/scenarios/follow_me.toml on the defaults, its own seed: the three phases in
    // order, the toolbox on the carriage, no collision, never inside the interaction zone in
    // visual guidance, at the end within delta_safety + 0.3 m of the partner, and less effort
    // for the partner than carrying the toolbox by hand.
    let opts = options(1, 180.0);
    let report = run(&opts, None).unwrap();
    let followme = opts.run.config.followme;
    for c in checks(&report, &followme, &opts.run.scenario) {
        assert!(c.ok(), "{}: {} (target {}); {report:#?}", c.what, c.value, c.target);
    }
    assert_eq!(
        (report.safety_faults, report.base_limit_faults),
        (0, 0),
        "neither the arm nor the base went past its limits"
    );
    let phases = phase_starts(&report.timeline).unwrap();
    assert!(phases[0] < phases[1] && phases[1] < phases[2]);
    assert!(report.min_visual_partner_distance_m > followme.delta_human);
    assert!(report.final_partner_distance_m <= followme.delta_safety + 0.3);
    assert!(report.haptic_impulse_ns < report.by_hand_impulse_ns);
    assert_eq!(
        (report.collisions, report.law_failures, report.safety_faults),
        (0, 0, 0)
    );
    assert!(report.hits.is_empty());
}

/// The shipped config with the camera pitched up 0.2 rad (the scenarios below were made for it:
/// the partner stays tracked at the goal).
fn camera_pitched_up() -> MocaConfig {
    let level = "mount_rpy = [0.0, 0.0, 0.0]";
    assert!(moca::config::DEFAULT_MOCA_CONFIG.contains(level));
    MocaConfig::parse(&moca::config::DEFAULT_MOCA_CONFIG.replace(level, "mount_rpy = [0.0, -0.2, 0.0]")).unwrap()
}

fn scenario_run(file: &str) -> (LockstepOptions, RunReport) {
    let text = std::fs::read_to_string(format!("{}/config/scenarios/{file}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let scenario = Scenario::parse(&text).unwrap();
    let opts = LockstepOptions {
        run: Run {
            map: None,
            seed: scenario.seed,
            duration_s: scenario.duration,
            scenario,
            config: camera_pitched_up(),
        },
        record_every: 10,
        trace_every: 10,
        faults: Vec::new(),
        progress: false,
    };
    let report = run(&opts, None).unwrap();
    (opts, report)
}

/// The trace's points while the partner runs script steps `steps`.
fn during(report: &RunReport, steps: std::ops::RangeInclusive<usize>) -> Vec<TracePoint> {
    report
        .trace
        .iter()
        .filter(|t| steps.contains(&t.partner_step))
        .copied()
        .collect()
}

#[test]
fn a_partner_turning_on_the_spot_does_not_move_the_robot() {
    let (_, report) = scenario_run("turn_on_the_spot.toml");
    // Steps 1-3: the turn away, the pause, the turn back (about 16 s).
    let turning = during(&report, 1..=3);
    assert!(turning.len() > 1000, "{} samples", turning.len());
    let (first, last) = (turning[0], turning[turning.len() - 1]);
    assert!(last.t - first.t > 15.0);
    // The machine follows the partner all along (visual guidance, partner in view) ...
    assert!(turning.iter().all(|t| t.mode == 0.0), "left visual guidance");
    let seen = turning.iter().filter(|t| t.partner_tracked).count();
    assert!(seen * 2 > turning.len(), "tracked in {seen} of {}", turning.len());
    // ... sends no goal, and the base stays where it is.
    assert!(
        report.goals_sent.iter().all(|g| g[0] < first.t || g[0] > last.t),
        "{:?}",
        report.goals_sent
    );
    let moved = turning
        .iter()
        .map(|t| (t.base[0] - first.base[0]).hypot(t.base[1] - first.base[1]))
        .fold(0.0, f64::max);
    let turned = turning
        .iter()
        .map(|t| (t.base[2] - first.base[2]).abs())
        .fold(0.0, f64::max);
    assert!(
        moved < 0.02 && turned < 0.02,
        "the base moved {moved:.3} m, turned {turned:.3} rad"
    );
    assert_eq!(report.collisions, 0);
}

#[test]
fn a_partner_the_camera_loses_and_the_laser_keeps_is_still_followed() {
    let (opts, report) = scenario_run("tracking_lost.toml");
    // Step 2: 2 s out of the camera's sight, standing still; the laser still sees them.
    let unseen = during(&report, 2..=2);
    let (start, end) = (unseen[0].t, unseen[unseen.len() - 1].t);
    assert!((end - start - 2.0).abs() < 0.05);
    let before = report.trace.iter().rev().find(|t| t.t < start).unwrap();
    assert_eq!(before.mode, 0.0, "following when the camera loses them");
    // The camera does not see them, but the tracker keeps them placed (the laser): visual
    // guidance goes on, no search, no stop ...
    assert!(unseen.iter().skip(5).all(|t| !t.partner_tracked), "the camera saw them");
    assert!(unseen.iter().all(|t| t.mode == 0.0), "left visual guidance");
    // ... and the robot, closing in on its goal by the standing partner, keeps out of their
    // interaction zone.
    let closest = unseen.iter().map(|t| t.distance).fold(f64::INFINITY, f64::min);
    assert!(
        closest > opts.run.config.followme.delta_human,
        "the end effector {closest:.2} m from the unseen partner"
    );
    assert!(
        report.final_partner_distance_m <= opts.run.config.followme.delta_safety + 0.3,
        "{:.2} m",
        report.final_partner_distance_m
    );
    assert_eq!(report.collisions, 0);
}

/// ISO/TS 15066's speed and separation monitoring: a worker walks straight at the robot at the
/// standard's 1.6 m/s while it comes up to them. With the paper's fixed distance the base is
/// still approaching when the separation falls below the protective separation distance; with
/// `separation = "iso_ts_15066"` it has slowed to rest outside it and touches no one.
#[test]
fn a_worker_walking_at_the_robot_at_1_6_m_s_finds_it_stopped_outside_s_p() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/scenarios/approach_at_iso_speed.toml"
    ))
    .unwrap();
    let scenario = Scenario::parse(&text).unwrap();
    let report = |separation| {
        let mut config = MocaConfig::builtin().unwrap();
        config.followme.separation = separation;
        common::lockstep_report(&scenario, config)
    };
    use moca_report::record::STILL_TOWARD;
    use moca_tasks::followme::separation::SeparationMode;
    let fixed = report(SeparationMode::Fixed);
    assert!(
        fixed.approach_inside_protective_m_s > 2.0 * STILL_TOWARD,
        "the scenario never brings a moving robot inside S_p: {:.3} m/s",
        fixed.approach_inside_protective_m_s
    );
    let iso = report(SeparationMode::IsoTs15066);
    assert_eq!(iso.separation_mode, "iso_ts_15066");
    assert!(iso.min_separation_margin_m.is_finite(), "S_p never computed");
    assert_eq!(
        iso.approaching_inside_protective_s, 0.0,
        "approached the partner inside S_p, at up to {:.3} m/s at {:.1} s",
        iso.approach_inside_protective_m_s, iso.approach_inside_protective_at_s
    );
    assert!(iso.min_partner_clearance_m > 0.0 && iso.collisions == 0);
}
