//! The project's scenario parses, a wrong one is refused by name, and the world's partner
//! guides the hand with a bounded push.

use moca_hal::calibration::{read_mounted, CameraMount};
use moca_hal::sim::world::{PartnerStep, Scenario, ScenarioError, World, WorldRobot};
use moca_model::config::{MobileBaseConfig, DEFAULT_MOBILE_BASE, PANDA_URDF};
use moca_model::Model;
use std::path::Path;

fn follow_me() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/scenarios/follow_me.toml"
    ))
    .unwrap()
}

/// The project's robot: its Panda on its base, its shipped stereo calibration, a front laser.
fn robot() -> WorldRobot {
    let cameras = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/cameras");
    let mount = CameraMount {
        xyz: [0.25, 0.08, 1.1],
        rpy: [0.0; 3],
    };
    WorldRobot {
        arm: Model::from_urdf_str(PANDA_URDF).unwrap(),
        tcp: "panda_hand_tcp".into(),
        arm_mount: MobileBaseConfig::parse(DEFAULT_MOBILE_BASE)
            .unwrap()
            .mobile_base()
            .mount,
        camera: read_mounted(
            &cameras.join("rc_visard_160_left.yaml"),
            &cameras.join("rc_visard_160_right.yaml"),
            &mount,
        )
        .unwrap(),
        laser_mount: [0.3, 0.0, 0.0],
    }
}

#[test]
fn the_follow_me_scenario_is_the_papers_experiment() {
    let s = Scenario::parse(&follow_me()).unwrap();
    assert_eq!(s.toolbox.mass, 1.8);
    assert!(s
        .partner
        .step
        .iter()
        .any(|p| matches!(p, PartnerStep::Guide { max_force, .. } if *max_force <= 10.0)));
    // o3 and o4, turned alike, side by side across their common axis, leave a 0.5 m gap,
    // narrower than the robot's footprint.
    let o3 = s.obstacle[3];
    let o4 = s.obstacle[4];
    assert_eq!(o3.yaw, o4.yaw);
    let (dx, dy) = (o3.center[0] - o4.center[0], o3.center[1] - o4.center[1]);
    let (sn, cs) = o3.yaw.sin_cos();
    assert!((cs * dx + sn * dy).abs() < 1e-3, "side by side");
    let gap = dx.hypot(dy) - (o3.size[1] + o4.size[1]) / 2.0;
    assert!((gap - 0.5).abs() < 1e-3, "{gap}");
    assert!(s.base.footprint[1] > gap);
}

#[test]
fn a_wrong_scenario_names_the_key() {
    let text = follow_me();
    for (bad, key) in [
        (text.replace("duration = 180.0", "duration = -1.0"), "duration"),
        (text.replace("max_force = 10.0", "max_force = 500.0"), "partner.step[3]"),
        (text.replace("mass = 1.8", "mass = 1.8\ncolour = \"red\""), "colour"),
        (
            text.replace("kind = \"pause\"\nseconds = 15.0", "kind = \"dance\"\nseconds = 15.0"),
            "dance",
        ),
        (text.replace("size = [0.5, 0.5]", "size = [0.5, 0.0]"), "obstacle[1]"),
    ] {
        let e = Scenario::parse(&bad).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains(key), "{key}: {msg}");
        let _: &ScenarioError = &e;
    }
}

#[test]
fn the_partner_pushes_the_hand_within_the_bound() {
    let s = Scenario::parse(&follow_me()).unwrap();
    let mut world = World::new(s, robot(), 3).unwrap();
    // Skip the pause, the step up to the robot and the short wait: until the partner guides.
    let guide = world
        .scenario()
        .partner
        .step
        .iter()
        .position(|s| matches!(s, PartnerStep::Guide { .. }))
        .unwrap();
    let mut ticks = 0;
    while world.partner().step < guide {
        world.step(1e-3);
        ticks += 1;
        assert!(ticks < 60_000, "the partner never started guiding");
    }
    world.step(1e-3);
    let push = world.partner().push;
    let f = (push[0] * push[0] + push[1] * push[1] + push[2] * push[2]).sqrt();
    assert!(f > 9.0 && f <= 10.0 + 1e-12, "{f} N");
}

#[test]
fn the_other_scenarios_parse_and_their_new_steps_are_checked() {
    for file in ["turn_on_the_spot.toml", "tracking_lost.toml"] {
        let text =
            std::fs::read_to_string(format!("{}/../config/scenarios/{file}", env!("CARGO_MANIFEST_DIR"))).unwrap();
        let s = Scenario::parse(&text).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert!(s
            .partner
            .step
            .iter()
            .any(|p| matches!(p, PartnerStep::Turn { .. } | PartnerStep::Unseen { .. })));
        let bad = text
            .replace(
                "speed = 0.5\n\n[[partner.step]]\nkind = \"pause\"\nseconds = 3.0",
                "speed = 0.0\n\n[[partner.step]]\nkind = \"pause\"\nseconds = 3.0",
            )
            .replace("kind = \"unseen\"\nseconds = 2.0", "kind = \"unseen\"\nseconds = -2.0");
        let e = Scenario::parse(&bad).unwrap_err().to_string();
        assert!(e.contains("partner.step["), "{file}: {e}");
    }
}

#[test]
fn a_walker_is_where_its_script_puts_it() {
    // A looped square and a path that stops, walked for 40 s.
    let text = follow_me().replace(
        "[[walker]]",
        "[[walker]]\npath = [[0.0, 8.0], [3.0, 8.0], [3.0, 11.0], [0.0, 11.0]]\nspeed = 1.3\nlooped = true\n\n[[walker]]",
    );
    let s = Scenario::parse(&text).unwrap();
    let walkers = s.walker.clone();
    assert!(walkers.len() >= 2 && walkers[0].looped);
    let mut world = World::new(s, robot(), 3).unwrap();
    let dt = 1e-3;
    for k in 1..=40_000u32 {
        world.step(dt);
        if k % 1000 != 0 {
            continue;
        }
        let t = f64::from(k) * dt;
        for (w, at) in walkers.iter().zip(world.walkers()) {
            let want = w.position_at(t);
            // The world loses at most a step's walk at each waypoint it reaches.
            let waypoints = (w.speed * t / 3.0).ceil() + 1.0;
            let bound = waypoints * w.speed * dt + 1e-9;
            let off = (at[0] - want[0]).hypot(at[1] - want[1]);
            assert!(off <= bound, "t {t}: {at:?} against {want:?} ({off} m, bound {bound})");
        }
    }
}
