//! A short subset of the follow-me suite (`moca suite` runs all of it), in lockstep, seed 1: the
//! hand-made worlds that each need one of the follow-me behaviours. The corridor's turn takes
//! the worker out of the camera's view (the search); the far, off-axis start puts them at the
//! edge of the view and 6 m off, where the stereo depth scatters (the tracker's range-grown
//! gate); the crossing colleagues pass in the camera's view (the partner's identity). Every
//! check of the paper's experiment must hold, and the tracked position must stay close to the
//! sim's truth.

use moca::config::MocaConfig;
use moca::exec::lockstep::{run, LockstepOptions};
use moca::exec::Run;
use moca_hal::sim::world::Scenario;
use moca_report::document::{checks, Verdict};

fn world(name: &str) {
    let path = format!("{}/config/scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let scenario = Scenario::parse(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let config = MocaConfig::builtin().unwrap();
    let opts = LockstepOptions {
        run: Run {
            map: None,
            duration_s: scenario.duration,
            scenario: scenario.clone(),
            config: config.clone(),
            seed: 1,
        },
        record_every: 10,
        trace_every: 0,
        faults: Vec::new(),
        progress: false,
    };
    let report = run(&opts, None).unwrap();
    let failed: Vec<String> = checks(&report, &config.followme, &scenario)
        .into_iter()
        .filter(|c| c.verdict != Verdict::Met)
        .map(|c| format!("{}: {} (target {})", c.what, c.value, c.target))
        .collect();
    assert!(failed.is_empty(), "{name}: {failed:?}");
    assert_eq!(report.partner_switches, 0, "{name}: the partner's identity changed");
    // Where the partner stands, as tracked (seen or coasting) against the truth, in the
    // odometry frame (its drift counts): the stereo error at 6 m is 0.29 m per keypoint.
    let [median, p95] = report.position_error_m;
    assert!(
        median < 0.15 && p95 < 0.4,
        "{name}: position error median {median} m, p95 {p95} m"
    );
}

#[test]
fn a_corridor_with_a_turn() {
    world("follow_me_corridor_turn");
}

#[test]
fn a_worker_far_off_to_one_side() {
    world("follow_me_far_off_axis");
}

#[test]
fn colleagues_crossing_in_view() {
    world("follow_me_crossing_walkers");
}
