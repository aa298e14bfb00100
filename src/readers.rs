//! Every reader of outside input, each as one function of bytes, with the valid input its
//! mutants start from: for the coverage-guided fuzzers (`fuzz/`, one target per reader) and the
//! seeded mutation tests (`tests/readers_fuzz.rs`). A reader answers any bytes with a value or
//! an error; what it answers is dropped here.

use crate::config::MocaConfig;
use moca_hal::franka::protocol::{self, Header, Request, Response, RobotCommand, RobotState};
use moca_hal::franka::wire::Wire;
use moca_hal::sim::world::Scenario;
use moca_model::config::MobileBaseConfig;
use moca_model::Model;
use std::path::Path;

/// One reader: its name, what it reads, and a valid input (the repository's file, or one made
/// here).
pub struct Reader {
    /// The name (the fuzz target's).
    pub name: &'static str,
    /// Reads `bytes`, its answer dropped.
    pub read: fn(&[u8]),
    /// A valid input.
    pub seed: fn() -> Vec<u8>,
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

const KITTI: &str = "P_rect_00: 7.215377e+02 0.000000e+00 6.095593e+02 0.000000e+00 0.000000e+00 7.215377e+02 \
                     1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00\n\
                     P_rect_01: 7.215377e+02 0.000000e+00 6.095593e+02 -3.875744e+02 0.000000e+00 \
                     7.215377e+02 1.728540e+02 0.000000e+00 0.000000e+00 0.000000e+00 1.000000e+00 0.000000e+00\n";

const RIGHT_CAMERA: &str = include_str!("../config/cameras/rc_visard_160_right.yaml");

fn arm_replay_csv() -> Vec<u8> {
    let mut csv = String::from("t,q1,q2,q3,q4,q5,q6,q7,dq1,dq2,dq3,dq4,dq5,dq6,dq7\n");
    for k in 0..5 {
        csv.push_str(&format!(
            "{},0,-0.785,0,-2.356,0,1.571,0.785,0,0,0,0,0,0,0\n",
            0.001 * k as f64
        ));
    }
    csv.into_bytes()
}

fn fci_message(b: &[u8]) {
    if let Ok(h) = Header::decode(&b[..b.len().min(Header::SIZE)], "header") {
        let body = b.get(Header::SIZE..).unwrap_or(&[]);
        let _ = Request::decode(&h, body);
        let _ = Response::decode(&h, body);
    }
}

/// The readers.
pub const READERS: [Reader; 11] = [
    Reader {
        name: "scenario",
        read: |b| drop(Scenario::parse(&text(b))),
        seed: || include_bytes!("../config/scenarios/follow_me.toml").to_vec(),
    },
    Reader {
        name: "config",
        read: |b| drop(MocaConfig::parse(&text(b))),
        seed: || include_bytes!("../config/moca.toml").to_vec(),
    },
    Reader {
        name: "mobile_base",
        read: |b| drop(MobileBaseConfig::parse(&text(b))),
        seed: || include_bytes!("../config/robots/mobile_base.toml").to_vec(),
    },
    Reader {
        name: "urdf",
        read: |b| drop(Model::from_urdf_str(&text(b))),
        seed: || include_bytes!("../config/robots/panda.urdf").to_vec(),
    },
    Reader {
        name: "camera_info",
        read: |b| {
            let mount = moca_hal::calibration::CameraMount {
                xyz: [0.3, 0.1, 1.1],
                rpy: [0.0; 3],
            };
            let _ = moca_hal::calibration::mounted(
                (&text(b), Path::new("left.yaml")),
                (RIGHT_CAMERA, Path::new("right.yaml")),
                &mount,
            );
        },
        seed: || include_bytes!("../config/cameras/rc_visard_160_left.yaml").to_vec(),
    },
    Reader {
        name: "kitti",
        read: |b| {
            let _ = moca_hal::calibration::parse_kitti(&text(b), Path::new("calib.txt"), "P_rect_00", "P_rect_01");
        },
        seed: || KITTI.as_bytes().to_vec(),
    },
    Reader {
        name: "openpose",
        read: |b| {
            drop(moca_hal::replay::openpose::parse_openpose(
                &text(b),
                Path::new("keypoints.json"),
            ))
        },
        seed: || include_bytes!("../hal/tests/fixtures/openpose/kabeposter_000000000000_keypoints.json").to_vec(),
    },
    Reader {
        name: "arm_replay",
        read: |b| {
            let _ = moca_hal::replay::arm::ArmReplay::parse(
                &text(b),
                Path::new("states.csv"),
                Box::new(moca_runtime::clock::MonotonicClock),
                moca_hal::replay::arm::ArmReplayPacing::PerRead,
            );
        },
        seed: arm_replay_csv,
    },
    Reader {
        name: "fci_state",
        read: |b| drop(RobotState::decode(b, "state")),
        seed: || {
            let mut state = vec![0; RobotState::SIZE];
            let _ = RobotState::zero().encode(&mut state);
            state
        },
    },
    Reader {
        name: "fci_command",
        read: |b| drop(RobotCommand::decode(b, "command")),
        seed: || {
            let mut command = vec![0; RobotCommand::SIZE];
            let _ = RobotCommand::zero().encode(&mut command);
            command
        },
    },
    Reader {
        name: "fci_message",
        read: fci_message,
        seed: || {
            Request::Connect(protocol::ConnectRequest {
                version: protocol::VERSION,
                udp_port: 1338,
            })
            .encode(1)
        },
    },
];

/// The reader named `name`.
pub fn reader(name: &str) -> Option<&'static Reader> {
    READERS.iter().find(|r| r.name == name)
}
