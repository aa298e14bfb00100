//! Faults injected into the lockstep run of the paper's experiment: a node killed or frozen in
//! the middle of visual guidance. The others see its outputs go stale and take their
//! documented reactions: a stale partner estimate is a lost partner, a stale planner ends visual
//! guidance; either way the base comes to rest and the arm stays within its limits.

use moca::config::MocaConfig;
use moca::exec::fault::Fault;
use moca::exec::lockstep::{run, LockstepOptions};
use moca::exec::Run;
use moca_hal::sim::world::Scenario;
use moca_report::record::RECORD_COLUMNS;
use moca_tasks::control::safety::SafetyConfig;
use moca_tasks::followme::FollowMode;

/// In the second visual phase of seed 1 (it runs from about 52 s to 80 s), the base moving.
const FAULT_AT: f64 = 60.0;
/// The run goes on this long after the fault.
const AFTER: f64 = 8.0;
/// A base slower than this is at rest (m/s); the recording's rows are 10 ms apart.
const AT_REST: f64 = 0.01;

type Row = [f64; RECORD_COLUMNS.len()];

fn col(name: &str) -> usize {
    RECORD_COLUMNS.iter().position(|c| *c == name).unwrap()
}

/// The recording's rows of seed 1 with `faults`.
fn rows(faults: &[&str]) -> Vec<Row> {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/scenarios/follow_me.toml")).unwrap();
    let opts = LockstepOptions {
        run: Run {
            map: None,
            scenario: Scenario::parse(&text).unwrap(),
            config: MocaConfig::builtin().unwrap(),
            seed: 1,
            duration_s: FAULT_AT + AFTER,
        },
        record_every: 10,
        trace_every: 0,
        faults: faults.iter().map(|f| f.parse().unwrap()).collect(),
        progress: false,
    };
    let mut bytes = Vec::new();
    run(&opts, Some(&mut bytes)).unwrap();
    moca_report::mcap::rows_of(&bytes).unwrap()
}

fn mode(r: &Row) -> Option<FollowMode> {
    FollowMode::from_code(r[col("mode")] as u32)
}

/// The base's true speed at each row after the first (m/s).
fn speed(prev: &Row, r: &Row) -> f64 {
    let (x, y) = (col("base_x"), col("base_y"));
    (r[x] - prev[x]).hypot(r[y] - prev[y]) / (r[0] - prev[0])
}

/// The first time after `from` at which `holds` holds for every row from then to the end.
fn settled_from(rows: &[Row], from: f64, holds: impl Fn(&Row, &Row) -> bool) -> Option<f64> {
    let mut since = None;
    for w in rows.windows(2).filter(|w| w[1][0] >= from) {
        match (holds(&w[0], &w[1]), since) {
            (true, None) => since = Some(w[1][0]),
            (false, _) => since = None,
            _ => {}
        }
    }
    since
}

/// Every joint within the Panda's velocity limits on every row.
fn assert_within_joint_speed_limits(rows: &[Row]) {
    let dq_max = SafetyConfig::default().dq_max;
    let dq = col("dq1");
    for r in rows {
        for (j, max) in dq_max.iter().enumerate() {
            assert!(
                r[dq + j].abs() <= *max,
                "joint {} at {:.3} rad/s at t = {:.2} s (limit {max})",
                j + 1,
                r[dq + j],
                r[0]
            );
        }
    }
}

/// Before the fault the robot follows, moving; after it, visual guidance ends and the base
/// comes to rest and stays there. Returns when visual guidance ended and when the base was at
/// rest (s after the fault).
fn ends_visual_guidance_and_stops(rows: &[Row]) -> (f64, f64) {
    let before: Vec<&Row> = rows
        .iter()
        .filter(|r| (FAULT_AT - 1.0..FAULT_AT).contains(&r[0]))
        .collect();
    assert!(
        before.iter().all(|r| mode(r) == Some(FollowMode::Visual)),
        "following before the fault"
    );
    let ended = rows
        .iter()
        .find(|r| r[0] >= FAULT_AT && mode(r) != Some(FollowMode::Visual))
        .map(|r| r[0] - FAULT_AT)
        .expect("visual guidance never ended");
    let rest =
        settled_from(rows, FAULT_AT, |p, r| speed(p, r) < AT_REST).expect("the base never came to rest") - FAULT_AT;
    assert!(
        rows.iter()
            .filter(|r| r[0] >= FAULT_AT + ended)
            .all(|r| mode(r) != Some(FollowMode::Visual)),
        "visual guidance began again without the node"
    );
    (ended, rest)
}

#[test]
fn a_killed_vision_is_a_lost_partner_and_the_base_stops() {
    let rows = rows(&["vision@60"]);
    let (ended, rest) = ends_visual_guidance_and_stops(&rows);
    // The estimate goes stale 300 ms after its last frame (the vision publishes at 10 Hz).
    assert!(ended <= 0.31, "visual guidance ended {ended:.2} s after the kill");
    assert!(rest <= ended + 0.3, "the base at rest {rest:.2} s after the kill");
    let tracked = col("tracked");
    assert!(
        rows.iter()
            .filter(|r| r[0] >= FAULT_AT + ended)
            .all(|r| r[tracked] == 0.0),
        "a stale estimate is recorded as tracked"
    );
    assert_within_joint_speed_limits(&rows);
}

#[test]
fn a_killed_planner_ends_visual_guidance_and_the_base_stops() {
    let rows = rows(&["planner@60"]);
    let (ended, rest) = ends_visual_guidance_and_stops(&rows);
    // The planner's status goes stale 300 ms after its last step.
    assert!(ended <= 0.32, "visual guidance ended {ended:.2} s after the kill");
    assert!(rest <= ended + 0.3, "the base at rest {rest:.2} s after the kill");
    assert_within_joint_speed_limits(&rows);
}

#[test]
fn a_frozen_planner_stops_the_robot_and_it_follows_again_when_the_planner_is_back() {
    let rows = rows(&["planner@60+3"]);
    let ended = rows
        .iter()
        .find(|r| r[0] >= FAULT_AT && mode(r) != Some(FollowMode::Visual))
        .map(|r| r[0] - FAULT_AT)
        .expect("visual guidance never ended");
    assert!(ended <= 0.32, "visual guidance ended {ended:.2} s after the freeze");
    let frozen: Vec<Row> = rows
        .iter()
        .filter(|r| (FAULT_AT + ended..FAULT_AT + 3.0).contains(&r[0]))
        .copied()
        .collect();
    assert!(frozen.iter().all(|r| mode(r) != Some(FollowMode::Visual)));
    assert!(
        frozen
            .windows(2)
            .filter(|w| w[1][0] >= FAULT_AT + ended + 0.3)
            .all(|w| speed(&w[0], &w[1]) < AT_REST),
        "the base moved while the planner was frozen"
    );
    assert!(
        rows.iter()
            .any(|r| r[0] > FAULT_AT + 3.0 && mode(r) == Some(FollowMode::Visual)),
        "visual guidance never resumed after the planner came back"
    );
    assert_within_joint_speed_limits(&rows);
}

#[test]
fn a_fault_names_a_node_of_the_graph_and_a_time() {
    for (bad, says) in [
        ("camera@3", "no node `camera`"),
        ("world@3", "the world is the simulation"),
        ("vision", "NODE@SECONDS"),
        ("vision@soon", "not a number"),
        ("vision@-1", "must be finite and >= 0"),
        ("vision@3+0", "a freeze of 0 s"),
        ("vision@3+nan", "must be finite"),
    ] {
        let e = bad.parse::<Fault>().unwrap_err();
        assert!(format!("{e:#}").contains(says), "{bad}: {e:#}");
    }
    let f: Fault = "planner@60+5".parse().unwrap();
    assert_eq!((f.node, f.at_s, f.for_s), ("planner", 60.0, Some(5.0)));
}
