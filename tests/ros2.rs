//! The Summit over ROS 2: moca's `ros2` base backend and `moca ros2 base-sim` against each other
//! and against Eclipse Cyclone DDS (PyPI `cyclonedds` 11, in the virtual environment `.ci/run`
//! makes at `target/venv-cyclone`), nobody's code here. Every test runs in a network namespace
//! of its own: it re-executes itself under `unshare --net` with only the loopback up (multicast
//! routed on it), so DDS discovery and data never leave the namespace. The tests run one at a
//! time. Each tests its peer on the wire: a wrong type name or QoS would match nothing.

use moca_hal::devices::{Base, HalError};
use moca_hal::summit::dds::Ros2Config;
use moca_hal::summit::ros2_base::{Ros2Base, Ros2BaseConfig, Ros2Counts};
use moca_runtime::clock::MonotonicClock;
use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

mod common;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());
const INSIDE: &str = "MOCA_TEST_IN_NETNS";
/// Brings the namespace's loopback up with multicast routed on it, then runs the test.
const SETUP: &str =
    "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo && exec \"$0\" \"$@\"";

/// Runs test `name`'s `body` in a network namespace of its own.
fn in_own_netns(name: &str, body: impl FnOnce()) {
    if std::env::var_os(INSIDE).is_some() {
        body();
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let status = Command::new("unshare")
        .args(["--net", "sh", "-c", SETUP])
        .arg(std::env::current_exe().unwrap())
        // The outer run chose to run it: inside, it runs whether or not it is ignored.
        .args([
            name,
            "--exact",
            "--include-ignored",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env(INSIDE, "1")
        .status()
        .expect("unshare (util-linux) runs the test in its own network namespace");
    assert!(status.success(), "{name} failed in its network namespace");
}

/// A `moca ros2 base-sim` of its own plant for `seconds`, killed when dropped; `finish` gives its
/// counters line.
fn driver(seconds: f64) -> common::Served {
    let seconds = seconds.to_string();
    common::Served::start(&["ros2", "base-sim", "--duration", &seconds], "simulated Summit driver")
}

fn backend() -> Ros2Base {
    Ros2Base::open(
        Ros2BaseConfig {
            ros: Ros2Config::default(),
            ..Ros2BaseConfig::default()
        },
        Box::new(MonotonicClock),
    )
    .unwrap()
}

/// Drives `base` with `twist` every 1 ms for `seconds`; the odometry it read last.
fn drive(base: &mut Ros2Base, twist: [f64; 3], seconds: f64) -> Option<moca_msgs::Odometry> {
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    let mut last = None;
    while Instant::now() < end {
        base.write_twist(&twist).unwrap();
        if let Ok(Some(o)) = base.read_odometry() {
            last = Some(o);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    last
}

/// The count after `what` in the driver's counters line (`cmd_vel taken 12, refused 3, ...`).
fn counted(line: &str, what: &str) -> u64 {
    let at = line
        .find(&format!("{what} "))
        .unwrap_or_else(|| panic!("no `{what}` in {line}"))
        + what.len()
        + 1;
    line[at..]
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no count after `{what}` in {line}"))
}

fn cyclone(mode: &str, seconds: f64) -> Value {
    let py = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/venv-cyclone/bin/python");
    assert!(
        py.exists(),
        "{} is missing: .ci/run makes it (python3 -m venv target/venv-cyclone && \
         target/venv-cyclone/bin/pip install 'cyclonedds==11.*')",
        py.display()
    );
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/ros2/cyclone_peer.py");
    let out = std::env::temp_dir().join(format!("moca-cyclone-{mode}-{}.json", std::process::id()));
    let run = Command::new(py)
        .arg(script)
        .arg(mode)
        .arg(&out)
        .arg(seconds.to_string())
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    let v = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let _ = std::fs::remove_file(out);
    v
}

#[test]
fn the_backend_drives_the_simulated_driver_whose_watchdog_stops_the_base() {
    in_own_netns(
        "the_backend_drives_the_simulated_driver_whose_watchdog_stops_the_base",
        || {
            let driver = driver(8.0);
            let mut base = backend();
            // Discovery, then 2 s at 0.3 m/s.
            drive(&mut base, [0.0; 3], 1.0);
            let start = drive(&mut base, [0.0; 3], 0.1).expect("odometry over DDS");
            let moving = drive(&mut base, [0.3, 0.0, 0.0], 2.0).unwrap();
            let travelled = moving.pose[0] - start.pose[0];
            assert!(
                (0.4..=0.65).contains(&travelled),
                "travelled {travelled} m in 2 s at 0.3 m/s"
            );
            assert!((moving.twist[0] - 0.3).abs() < 0.05, "{:?}", moving.twist);
            // Our commands stop: within the driver's 0.2 s watchdog and the drive's lag the
            // base stands.
            std::thread::sleep(Duration::from_millis(800));
            let o = base.read_odometry().unwrap().unwrap();
            assert!(
                o.twist[0].abs() < 0.02,
                "still moving at {:?} after the watchdog",
                o.twist
            );
            drop(base);
            // The driver gone, the odometry goes stale and says so.
            let mut base = backend();
            drive(&mut base, [0.0; 3], 0.5);
            drop(driver);
            std::thread::sleep(Duration::from_millis(300));
            match base.read_odometry() {
                Err(HalError::Stale { age_ms, .. }) => assert!(age_ms >= 100, "{age_ms}"),
                other => panic!("odometry of a dead driver: {other:?}"),
            }
        },
    );
}

#[test]
fn cyclone_dds_receives_mocas_cmd_vel() {
    in_own_netns("cyclone_dds_receives_mocas_cmd_vel", || {
        let writer = std::thread::spawn(move || {
            let mut base = backend();
            drive(&mut base, [0.25, -0.1, 0.3], 4.0);
        });
        let v = cyclone("listen-cmd-vel", 3.0);
        writer.join().unwrap();
        assert_eq!(v["twist_type"], "geometry_msgs::msg::dds_::Twist_");
        let twists = v["twists"].as_array().unwrap();
        assert!(twists.len() > 50, "{} twists", twists.len());
        for t in twists {
            let t: Vec<f64> = t.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            assert_eq!(t, [0.25, -0.1, 0.0, 0.0, 0.0, 0.3]);
        }
    });
}

#[test]
fn cyclone_dds_drives_the_simulated_driver() {
    in_own_netns("cyclone_dds_drives_the_simulated_driver", || {
        let driver = driver(6.0);
        let v = cyclone("drive", 4.0);
        let odometry = v["odometry"].as_array().unwrap();
        assert!(odometry.len() > 200, "{} odometry messages", odometry.len());
        let last = odometry.last().unwrap();
        let (x, yaw) = (last[0].as_f64().unwrap(), last[2].as_f64().unwrap());
        assert!(x > 0.5, "the base went {x} m");
        assert!((0.4..1.0).contains(&yaw), "turned {yaw} rad at 0.2 rad/s");
        assert_eq!(last[5], "odom");
        assert_eq!(last[6], "base_footprint");
        let out = driver.finish();
        assert!(out.contains("refused 0"), "{out}");
    });
}

#[test]
fn mocas_backend_takes_cyclones_odometry_and_sees_it_stop() {
    in_own_netns("mocas_backend_takes_cyclones_odometry_and_sees_it_stop", || {
        let mut base = backend();
        let peer = std::thread::spawn(|| cyclone("odometry", 3.0));
        // Until the peer has published its 3 s (after its discovery wait) and ended.
        let end = Instant::now() + Duration::from_secs(10);
        let mut xs = Vec::new();
        while Instant::now() < end && !peer.is_finished() {
            base.write_twist(&[0.1, 0.0, 0.0]).unwrap();
            if let Ok(Some(o)) = base.read_odometry() {
                xs.push(o.pose[0]);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let v = peer.join().unwrap();
        assert!(xs.len() > 500, "{} odometry readings", xs.len());
        assert!(xs.windows(2).all(|w| w[1] >= w[0]), "the pose went back");
        assert!(*xs.last().unwrap() > 0.5, "x {}", xs.last().unwrap());
        assert!(v["twists_while_publishing"].as_u64().unwrap() > 50, "{v}");
        // The peer stopped publishing (a second before it ended): stale.
        assert!(matches!(base.read_odometry(), Err(HalError::Stale { .. })));
    });
}

#[test]
fn the_simulated_driver_refuses_nan_and_absurd_twists() {
    in_own_netns("the_simulated_driver_refuses_nan_and_absurd_twists", || {
        let driver = driver(4.0);
        cyclone("bad-twists", 2.0);
        let out = driver.finish();
        assert_eq!(counted(&out, "refused"), 49, "{out}");
        assert!(!out.contains("taken 0,"), "{out}");
    });
}

#[test]
fn bad_twists_and_jumping_odometry_from_a_peer_are_refused() {
    use moca_hal::summit::dds;
    use moca_hal::summit::ros2_msgs::{self, Twist, Vector3};
    in_own_netns("bad_twists_and_jumping_odometry_from_a_peer_are_refused", || {
        // A peer of our own DDS stack sending what no driver should get: NaN and absurd twists.
        let driver = driver(4.0);
        let cfg = Ros2Config::default();
        let p = dds::participant(&cfg).unwrap();
        let twists = dds::writer::<Twist>(&p, &cfg.cmd_vel, ros2_msgs::TWIST_TYPE, 10).unwrap();
        std::thread::sleep(Duration::from_millis(1000));
        for k in 0..20 {
            let x = if k % 2 == 0 { f64::NAN } else { 1e6 };
            twists
                .write(
                    Twist {
                        linear: Vector3 { x, y: 0.0, z: 0.0 },
                        angular: Vector3::default(),
                    },
                    None,
                )
                .unwrap();
            std::thread::sleep(Duration::from_millis(10));
        }
        let out = driver.finish();
        assert_eq!(counted(&out, "refused"), 20, "{out}");
        assert!(out.contains("taken 0,"), "{out}");
        // And odometry that jumps 5 m between two messages, to the base backend.
        let mut base = backend();
        let odom = dds::writer::<ros2_msgs::Odometry>(&p, &cfg.odom, ros2_msgs::ODOMETRY_TYPE, 10).unwrap();
        std::thread::sleep(Duration::from_millis(1000));
        let mut seen = Vec::new();
        for k in 0..60 {
            let mut m = ros2_msgs::Odometry::default();
            m.pose.pose.orientation = ros2_msgs::quaternion_of_yaw(0.0);
            m.pose.pose.position.x = if k == 30 { 5.0 } else { 0.001 * k as f64 };
            if k == 40 {
                m.pose.pose.position.y = f64::NAN;
            }
            odom.write(m, None).unwrap();
            std::thread::sleep(Duration::from_millis(10));
            if let Ok(Some(o)) = base.read_odometry() {
                seen.push(o.pose[0]);
            }
        }
        std::thread::sleep(Duration::from_millis(50));
        assert!(!seen.is_empty());
        assert!(seen.iter().all(|x| *x < 1.0), "a jump was taken: {seen:?}");
        let c = base.counters();
        assert!(c.odometry >= 50, "{c:?}");
        // The jump out, the jump back, and the NaN.
        assert_eq!(c.refused, 3, "{c:?}");
    });
}

/// Reads `base`'s odometry every 10 ms for `seconds`; how many readings it gave.
fn odometry_readings(base: &mut Ros2Base, seconds: f64) -> usize {
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    let mut n = 0;
    while Instant::now() < end {
        if let Ok(Some(_)) = base.read_odometry() {
            n += 1;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    n
}

/// Cyclone's peer in `mode` for 2.5 s, first against the simulated driver, then against the
/// base backend: the driver's counters line and its log, the backend's counters and how many
/// odometry readings it gave.
fn against_driver_then_backend(mode: &'static str) -> (String, String, Ros2Counts, usize) {
    let driver = driver(4.0);
    let sent = cyclone(mode, 2.5)["sent"].as_u64().unwrap();
    assert!(sent > 100, "{mode}: Cyclone sent {sent}");
    let (out, log) = driver.finish_with_log();
    let mut base = backend();
    let peer = std::thread::spawn(move || cyclone(mode, 2.5));
    let readings = odometry_readings(&mut base, 3.0);
    peer.join().unwrap();
    (out, log, base.counters(), readings)
}

#[test]
fn cyclone_peers_of_another_type_are_named_and_never_taken() {
    in_own_netns("cyclone_peers_of_another_type_are_named_and_never_taken", || {
        // Cyclone publishes TwistStamped on cmd_vel and an Odometry named without its trailing
        // underscore on odom: DDS matches neither, and each side says so.
        let (out, log, c, readings) = against_driver_then_backend("wrong-types");
        assert!(out.contains("taken 0,"), "{out}");
        assert!(counted(&out, "peers of another type") >= 1, "{out}");
        assert!(
            log.contains(
                "writer on rt/robotnik_base_control/cmd_vel announces the type \
                 geometry_msgs::msg::dds_::TwistStamped_, not geometry_msgs::msg::dds_::Twist_"
            ),
            "{log}"
        );
        assert_eq!(readings, 0, "odometry of another type was taken");
        // Its odometry writer, and its TwistStamped writer on our cmd_vel.
        assert!(c.wrong_type_peers >= 2, "{c:?}");
        assert_eq!(c.odometry, 0, "{c:?}");
    });
}

#[test]
fn cdr_that_does_not_decode_is_refused_with_a_log_line() {
    in_own_netns("cdr_that_does_not_decode_is_refused_with_a_log_line", || {
        // Types of the right names with other fields (a peer built from another IDL): the
        // bytes do not decode as the messages.
        let (out, log, c, readings) = against_driver_then_backend("short-types");
        assert!(out.contains("taken 0,"), "{out}");
        assert!(counted(&out, "malformed") > 100, "{out}");
        assert!(
            log.contains("cmd_vel refused: a sample that does not decode as geometry_msgs::msg::dds_::Twist_"),
            "{log}"
        );
        assert_eq!(readings, 0, "odometry that did not decode was taken");
        assert!(c.malformed > 100, "{c:?}");
        assert_eq!(c.odometry, 0, "{c:?}");
    });
}

/// The round trip over DDS the report gives: every latency ordered p50 <= p99 <= max, each
/// named by its key; the command-to-odometry one as (p50, max) in ms.
fn dds_round_trip(report: &Value) -> (f64, f64) {
    let r = &report["run_report"]["ros2"];
    assert!(r.is_object(), "the report has no round trip over DDS: {report}");
    for key in ["command_us", "odometry_us", "command_to_odometry_us"] {
        let v: Vec<f64> = r[key]
            .as_array()
            .unwrap_or_else(|| panic!("{key}: {r}"))
            .iter()
            .map(|x| x.as_f64().unwrap_or(f64::INFINITY))
            .collect();
        assert!(
            v[0] > 0.0 && v[0] <= v[1] && v[1] <= v[2] && v[2].is_finite(),
            "{key}: {v:?}"
        );
    }
    let odometry = r["odometry"].as_u64().unwrap();
    assert!(
        r["odometry_seen"].as_u64().unwrap() as f64 >= 0.99 * odometry as f64,
        "{r}"
    );
    assert_eq!(r["refused"], 0, "{r}");
    assert_eq!(r["malformed"], 0, "{r}");
    let c = &r["command_to_odometry_us"];
    (c[0].as_f64().unwrap() * 1e-3, c[2].as_f64().unwrap() * 1e-3)
}

#[test]
fn the_papers_experiment_meets_its_checks_with_the_base_behind_dds() {
    in_own_netns(
        "the_papers_experiment_meets_its_checks_with_the_base_behind_dds",
        || {
            let pid = std::process::id();
            let dir = std::env::temp_dir().join(format!("moca-ros2-sim-{pid}"));
            let (stdout, report) = common::sim(
                &dir,
                &[
                    "--seed",
                    "1",
                    "--devices",
                    "base=ros2",
                    "--instance",
                    &format!("ros2{pid}"),
                ],
            );
            let failed: Vec<&str> = stdout.lines().filter(|l| l.trim_end().ends_with("FAILED")).collect();
            assert!(failed.is_empty(), "{stdout}");
            assert!(stdout.contains("on_carriage"), "{stdout}");
            // A command reaches odometry within the odometry's period and a few DDS hops.
            let (median, _) = dds_round_trip(&report);
            assert!(median < 20.0, "command to odometry median {median} ms");
            let r = &report["run_report"]["ros2"];
            assert!(r["round_trips"].as_u64().unwrap() > 150_000, "{r}");
            let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
            assert!(md.contains("## The base over ROS 2"), "{md}");
            let _ = std::fs::remove_dir_all(&dir);
        },
    );
}

#[test]
fn a_mixed_run_drives_the_arm_over_fci_and_the_base_over_dds() {
    in_own_netns("a_mixed_run_drives_the_arm_over_fci_and_the_base_over_dds", || {
        let pid = std::process::id();
        let dir = std::env::temp_dir().join(format!("moca-mixed-sim-{pid}"));
        let (_, report) = common::sim(
            &dir,
            &[
                "--seed",
                "1",
                "--duration",
                "30",
                "--devices",
                "arm=franka,base=ros2",
                "--instance",
                &format!("mixed{pid}"),
            ],
        );
        let run = &report["run_report"];
        let fci = &run["fci"];
        let states = fci["motion_states"]
            .as_u64()
            .expect("the report has the FCI's round trips");
        assert!(states > 25_000, "{fci}");
        assert!(
            fci["answered"].as_u64().unwrap() as f64 >= 0.99 * states as f64,
            "{fci}"
        );
        assert_eq!(fci["reflexes"], 0, "{fci}");
        dds_round_trip(&report);
        let r = &run["ros2"];
        assert!(r["twists"].as_u64().unwrap() > 20_000, "{r}");
        assert_eq!(r["watchdog_stops"], 0, "{r}");
        // The base followed the commands through the driver: it went somewhere.
        let travelled = run["base_travel_m"].as_f64().unwrap();
        assert!(travelled > 0.5, "the base travelled {travelled} m");
        let _ = std::fs::remove_dir_all(&dir);
    });
}
