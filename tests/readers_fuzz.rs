//! Every reader of outside input, fed mutations of a valid input: the scenario and robot config
//! TOML, the URDF, the mobile base file, a camera_info YAML, a KITTI calibration, OpenPose
//! JSON, an arm replay CSV, and the FCI's TCP and UDP messages. Each mutant gets an answer, a
//! value or an error, never a panic. The mutations are random (byte flips, cut and copied
//! spans, and the tokens that break readers: `nan`, `inf`, `1e400`, huge and negative numbers,
//! deep nesting, unbalanced brackets), seeded, so a failure reproduces; this is not coverage
//! guided. `MOCA_FUZZ_ITERATIONS` sets the mutants per reader (default 2000).

use moca::config::MocaConfig;
use moca_hal::franka::protocol::{self, Header, Request, Response, RobotCommand, RobotState};
use moca_hal::franka::wire::Wire;
use moca_hal::sim::world::Scenario;
use moca_model::config::MobileBaseConfig;
use moca_model::Model;
use moca_testkit::SplitMix64;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

const TOKENS: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "1e400",
    "-1e400",
    "1e-320",
    "-1",
    "0",
    "18446744073709551616",
    "-0.0",
    "[[",
    "]]",
    "[",
    "]",
    "{",
    "}",
    "<",
    ">",
    "</",
    "/>",
    "\"",
    "'",
    "=",
    ",",
    ":",
    "\n",
    "#",
    "<a><a><a><a><a><a><a><a>",
    "[[[[[[[[[[[[",
    "\u{0}",
    "\u{feff}",
    "é",
];

fn iterations() -> usize {
    std::env::var("MOCA_FUZZ_ITERATIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000)
}

fn pick(rng: &mut SplitMix64, n: usize) -> usize {
    ((rng.unit() * n as f64) as usize).min(n.saturating_sub(1))
}

/// One to four random edits of `seed`.
fn mutate(rng: &mut SplitMix64, seed: &[u8]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..1 + pick(rng, 4) {
        let at = pick(rng, b.len() + 1);
        match pick(rng, 6) {
            0 if !b.is_empty() => {
                let i = at.min(b.len() - 1);
                b[i] ^= 1 << pick(rng, 8);
            }
            1 => {
                let end = (at + pick(rng, 64)).min(b.len());
                b.drain(at..end);
            }
            2 => {
                let end = (at + pick(rng, 64)).min(b.len());
                let span = b[at..end].to_vec();
                let to = pick(rng, b.len() + 1);
                b.splice(to..to, span);
            }
            3 => {
                // A number of the input replaced by a token.
                let from = b[at..].iter().position(|c| c.is_ascii_digit()).map(|p| at + p);
                if let Some(s) = from {
                    let e = s + b[s..]
                        .iter()
                        .position(|c| !(c.is_ascii_digit() || *c == b'.' || *c == b'e'))
                        .unwrap_or(b.len() - s);
                    b.splice(s..e, TOKENS[pick(rng, 10)].bytes());
                }
            }
            _ => {
                let t = TOKENS[pick(rng, TOKENS.len())];
                b.splice(at..at, t.bytes());
            }
        }
    }
    b
}

/// Feeds `reader` mutants of `seed` and fails on the first panic, showing the mutant.
fn fuzz(name: &str, seed: &[u8], reader: impl Fn(&[u8])) {
    let mut rng = SplitMix64(name.bytes().fold(7, |h, c| h.wrapping_mul(31).wrapping_add(c as u64)));
    for i in 0..iterations() {
        let input = mutate(&mut rng, seed);
        if catch_unwind(AssertUnwindSafe(|| reader(&input))).is_err() {
            panic!(
                "{name}: mutant {i} panicked the reader:\n{}",
                String::from_utf8_lossy(&input)
            );
        }
    }
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn repo(path: &str) -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join(path)).unwrap()
}

#[test]
fn the_toml_readers_answer_every_mutant() {
    fuzz("scenario", &repo("config/scenarios/follow_me.toml"), |b| {
        let _ = Scenario::parse(&text(b));
    });
    fuzz("config", &repo("config/moca.toml"), |b| {
        let _ = MocaConfig::parse(&text(b));
    });
    fuzz("mobile base", &repo("config/robots/mobile_base.toml"), |b| {
        let _ = MobileBaseConfig::parse(&text(b));
    });
}

#[test]
fn the_urdf_reader_answers_every_mutant() {
    fuzz("urdf", &repo("config/robots/panda.urdf"), |b| {
        let _ = Model::from_urdf_str(&text(b));
    });
}

#[test]
fn the_calibration_and_replay_readers_answer_every_mutant() {
    let left = repo("config/cameras/rc_visard_160_left.yaml");
    let right = text(&repo("config/cameras/rc_visard_160_right.yaml"));
    let mount = moca_hal::calibration::CameraMount {
        xyz: [0.3, 0.1, 1.1],
        rpy: [0.0; 3],
    };
    fuzz("camera_info", &left, |b| {
        let _ = moca_hal::calibration::mounted((&text(b), Path::new("l.yaml")), (&right, Path::new("r.yaml")), &mount);
    });
    let kitti = "P_rect_00: 7.215377e+02 0.000000e+00 6.095593e+02 0.000000e+00 0.000000e+00 7.215377e+02 \
                 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00\n\
                 P_rect_01: 7.215377e+02 0.000000e+00 6.095593e+02 -3.875744e+02 0.000000e+00 \
                 7.215377e+02 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00\n";
    fuzz("kitti", kitti.as_bytes(), |b| {
        let _ = moca_hal::calibration::parse_kitti(&text(b), Path::new("calib.txt"), "P_rect_00", "P_rect_01");
    });
    fuzz(
        "openpose",
        &repo("hal/tests/fixtures/openpose/kabeposter_000000000000_keypoints.json"),
        |b| {
            let _ = moca_hal::replay::openpose::parse_openpose(&text(b), Path::new("k.json"));
        },
    );
    let mut csv = String::from("t,q1,q2,q3,q4,q5,q6,q7,dq1,dq2,dq3,dq4,dq5,dq6,dq7\n");
    for k in 0..5 {
        csv.push_str(&format!(
            "{},0,-0.785,0,-2.356,0,1.571,0.785,0,0,0,0,0,0,0\n",
            0.001 * k as f64
        ));
    }
    fuzz("arm replay", csv.as_bytes(), |b| {
        let _ = moca_hal::replay::arm::ArmReplay::parse(
            &text(b),
            Path::new("states.csv"),
            Box::new(moca_runtime::clock::MonotonicClock),
            moca_hal::replay::arm::ArmReplayPacing::PerRead,
        );
    });
}

#[test]
fn the_fci_decoders_answer_every_mutant() {
    let mut state = vec![0; RobotState::SIZE];
    RobotState::zero().encode(&mut state).unwrap();
    fuzz("robot state", &state, |b| {
        let _ = RobotState::decode(b, "state");
    });
    let mut command = vec![0; RobotCommand::SIZE];
    RobotCommand::zero().encode(&mut command).unwrap();
    fuzz("robot command", &command, |b| {
        let _ = RobotCommand::decode(b, "command");
    });
    let connect = Request::Connect(protocol::ConnectRequest {
        version: protocol::VERSION,
        udp_port: 1338,
    })
    .encode(1);
    fuzz("request", &connect, |b| {
        if let Ok(h) = Header::decode(&b[..b.len().min(Header::SIZE)], "header") {
            let _ = Request::decode(&h, b.get(Header::SIZE..).unwrap_or(&[]));
            let _ = Response::decode(&h, b.get(Header::SIZE..).unwrap_or(&[]));
        }
    });
}
