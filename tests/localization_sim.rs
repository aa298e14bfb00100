//! The localization in the robot: the paper's experiment on a worn Summit's odometry (2 %
//! scale, 0.01 rad/m yaw drift) with the laser localization on and off, against the sim's
//! truth; and `moca sim --map` on a ROS map_server map of the same floor.

mod common;

use moca::config::MocaConfig;
use moca_hal::sim::world::Scenario;
use moca_report::document::{checks, Verdict};
use moca_report::record::RunReport;
use std::process::Command;

fn worn_scenario() -> Scenario {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/scenarios/follow_me_worn_odometry.toml"
    );
    Scenario::parse(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn worn_run(localization: bool) -> (RunReport, MocaConfig, Scenario) {
    let scenario = worn_scenario();
    let mut config = MocaConfig::builtin().unwrap();
    config.localization.enabled = localization;
    (common::lockstep_report(&scenario, config.clone()), config, scenario)
}

#[test]
fn on_worn_odometry_the_localized_robot_knows_where_it_is_and_the_other_does_not() {
    let (on, config, scenario) = worn_run(true);
    for c in checks(&on, &config.followme, &scenario) {
        assert_eq!(c.verdict, Verdict::Met, "{}: {} (target {})", c.what, c.value, c.target);
    }
    let [_, p95] = on.localization_error_m;
    let [_, heading] = on.localization_heading_error_deg;
    assert!(p95 < 0.05, "localization p95 {p95:.3} m");
    assert!(heading < 2.0, "localization heading p95 {heading:.2} deg");
    assert!(
        on.odometry_error_m[1] > 0.3,
        "the odometry drifted only {:?} m",
        on.odometry_error_m
    );
    // Off, the robot believes its odometry: decimetres off, with nothing to correct it.
    let (off, ..) = worn_run(false);
    assert!(off.localization_error_m.iter().all(|v| v.is_nan()));
    assert!(
        off.odometry_error_m[1] > 6.0 * p95,
        "off, the pose it believed was {:?} m off",
        off.odometry_error_m
    );
}

/// The follow-me floor's obstacles as a map_server map (a cell occupied when its centre is in
/// a box, or a box's centre in the cell): `moca sim --map` plans and localizes on it.
#[test]
fn moca_sim_localizes_on_a_map_server_map_and_names_a_bad_one() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("sim_map_server");
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = worn_scenario();
    let (origin, res, w, h) = ([-4.0, -5.0], 0.05, 360usize, 240usize);
    let inside = |x: f64, y: f64| {
        scenario.obstacle.iter().any(|o| {
            let (s, c) = o.yaw.sin_cos();
            let (dx, dy) = (x - o.center[0], y - o.center[1]);
            (c * dx + s * dy).abs() <= o.size[0] / 2.0 && (-s * dx + c * dy).abs() <= o.size[1] / 2.0
        })
    };
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    for row in 0..h {
        let iy = h - 1 - row;
        for ix in 0..w {
            let (x, y) = (origin[0] + (ix as f64 + 0.5) * res, origin[1] + (iy as f64 + 0.5) * res);
            pgm.push(if inside(x, y) { 0 } else { 254 });
        }
    }
    std::fs::write(dir.join("floor.pgm"), &pgm).unwrap();
    let yaml = dir.join("floor.yaml");
    std::fs::write(
        &yaml,
        "image: floor.pgm\nresolution: 0.05\norigin: [-4.0, -5.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\n",
    )
    .unwrap();
    let scenario_path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/scenarios/follow_me_worn_odometry.toml"
    );
    let (_, report) = common::sim(
        &dir.join("run"),
        &[
            "--lockstep",
            "--scenario",
            scenario_path,
            "--map",
            yaml.to_str().unwrap(),
            "--duration",
            "40",
        ],
    );
    let r = &report["run_report"];
    let p95 = r["localization_error_m"][1].as_f64().unwrap();
    assert!(p95 < 0.05, "on the map_server map: p95 {p95:.3} m");
    assert_eq!(r["collisions"].as_u64(), Some(0));
    let md = std::fs::read_to_string(dir.join("run/report.md")).unwrap();
    assert!(
        md.contains("## Where the base is") && md.contains("the localization's"),
        "{md}"
    );
    // A map that is not there is named before anything runs.
    let out = Command::new(common::MOCA)
        .args(["sim", "--lockstep", "--map", "no/such/map.yaml", "--out"])
        .arg(dir.join("bad"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("no/such/map.yaml"), "{stderr}");
}
