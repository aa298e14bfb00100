//! The virtual Panda (`moca fci serve`) against clients nobody here wrote: the real libfranka
//! 0.9.2 (PyPI `panda-python` 1.1.1, in the virtual environment `.ci/run` makes at
//! `target/venv-panda`), and the robot's reactions to bad input on the wire, driven by a raw
//! client on the protocol types. Every socket is on 127.0.0.0/8; each test has its own
//! address (the FCI's port is fixed). The tests run one at a time: a 1 kHz Python loop on two
//! cores is not to share them with another test's.

use moca_hal::franka::protocol::{
    error, status, Command, ConnectRequest, Header, MoveControllerMode, MoveMotionGeneratorMode, MoveRequest, Request,
    Response, RobotCommand, RobotMode, RobotState, COMMAND_SIZE, HEADER_SIZE, STATE_SIZE, VERSION,
};
use moca_hal::franka::wire::Wire;
use serde_json::Value;
use std::io::{Read, Write};
use std::net::{TcpStream, UdpSocket};
use std::path::PathBuf;
use std::process::Command as Process;
use std::sync::Mutex;
use std::time::{Duration, Instant};

mod common;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// A `moca fci serve` on `address`, killed when dropped.
fn serve(address: &str, extra: &[&str]) -> common::Served {
    let mut args = vec!["fci", "serve", "--address", address, "--duration", "120"];
    args.extend_from_slice(extra);
    common::Served::start(&args, "virtual Panda on")
}

fn panda_python() -> PathBuf {
    let py = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/venv-panda/bin/python");
    assert!(
        py.exists(),
        "{} is missing: .ci/run makes it (python3 -m venv target/venv-panda && \
         target/venv-panda/bin/pip install panda-python==1.1.1)",
        py.display()
    );
    py
}

/// One state of the client's log: time (ms), q, dq, tau_J_d, the success rate.
type LogRow = (f64, Vec<f64>, Vec<f64>, Vec<f64>, f64);

#[test]
fn libfranka_drives_the_virtual_panda() {
    let _one = serial();
    let _server = serve("127.0.0.61", &["--object-width", "0.03"]);
    let out = std::env::temp_dir().join(format!("moca-fci-libfranka-{}.json", std::process::id()));
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fci/libfranka_client.py");
    let run = Process::new(panda_python())
        .arg(&script)
        .arg("127.0.0.61")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let _ = std::fs::remove_file(&out);

    assert_eq!(v["server_version"], 5);
    assert_eq!(v["read_once"]["mode"], "RobotMode.kIdle");
    let initial = moca_hal::sim::arm::ArmPlantConfig::default().initial_q;
    for (q, q0) in v["read_once"]["q"].as_array().unwrap().iter().zip(initial) {
        assert!((q.as_f64().unwrap() - q0).abs() < 1e-3, "{q} against {q0}");
    }

    let tl = &v["torque_loop"];
    assert_eq!(tl["cycles"], 5001);
    let log: Vec<LogRow> = tl["log"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let arr = |i: usize| {
                r[i].as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect::<Vec<_>>()
            };
            (r[0].as_f64().unwrap(), arr(1), arr(2), arr(3), r[4].as_f64().unwrap())
        })
        .collect();
    // With zero torques the robot's own gravity compensation holds the arm.
    let q0 = log[0].1.clone();
    let hold: Vec<_> = log.iter().take(2000).collect();
    let drift = hold
        .iter()
        .flat_map(|r| r.1.iter().zip(&q0).map(|(a, b)| (a - b).abs()))
        .fold(0.0f64, f64::max);
    assert!(drift < 1e-3, "the arm drifted {drift} rad with zero torque");

    // The push on joint 1 against the plant's dynamics: from the torques the robot applied
    // (each state's tau_J_d), joint 1's velocity integrated with M(q)_11 and Gaz et al.'s
    // friction, checked at the end of the push.
    let model = moca_model::Model::from_urdf_str(moca_model::config::PANDA_URDF).unwrap();
    let mut data = moca_model::Data::new(&model);
    let start = log
        .iter()
        .position(|r| r.3[0] > 0.0)
        .expect("the push reached the robot");
    let end = log
        .iter()
        .position(|r| r.3[0] < 0.0)
        .expect("the brake reached the robot");
    assert!(end > start + 400, "the push lasted {} states", end - start);
    let mut predicted = log[start - 1].2[0];
    let mut friction = [0.0; 7];
    for r in &log[start..end] {
        moca_model::algorithms::crba(&model, &mut data, &r.1);
        let m11 = data.mass_matrix[(0, 0)];
        let mut dq = [0.0; 7];
        dq[0] = predicted;
        moca_model::friction::friction_torques(&moca_model::friction::PANDA_FRICTION, &dq, &mut friction);
        predicted += 1e-3 * (r.3[0] - friction[0]) / m11;
    }
    let measured = log[end - 1].2[0];
    assert!(measured > 0.5, "joint 1 reached {measured} rad/s");
    assert!(
        (measured - predicted).abs() < 0.05 * predicted.abs(),
        "joint 1 at {measured} rad/s where the dynamics give {predicted}"
    );
    let mean_rate = log[200..].iter().map(|r| r.4).sum::<f64>() / (log.len() - 200) as f64;
    assert!(mean_rate > 0.9, "mean control_command_success_rate {mean_rate}");

    // Commands withheld: libfranka's own error, then the robot in its reflex until recovered.
    let withheld = v["withheld"]["error"]
        .as_str()
        .expect("withholding commands must end the motion");
    assert!(withheld.contains("communication_constraints_violation"), "{withheld}");
    assert_eq!(v["after_withheld_mode"], "RobotMode.kReflex");
    assert_eq!(v["after_recovery"]["mode"], "RobotMode.kIdle");
    assert_eq!(v["after_recovery"]["errors"], "[]");
    assert_eq!(v["after_recovery"]["cycles"], 500);

    let hand = &v["hand"];
    assert_eq!(hand["version"], 3);
    assert_eq!(hand["homing"], true);
    assert_eq!(hand["grasp_object"], true);
    assert!((hand["grasped_width"].as_f64().unwrap() - 0.03).abs() < 1e-6);
    assert_eq!(hand["is_grasped"], true);
    assert_eq!(hand["open"], true);
    assert_eq!(hand["grasp_wrong_width"], false);
}

#[test]
fn libfranka_is_refused_by_a_robot_of_another_protocol() {
    let _one = serial();
    let _server = serve("127.0.0.62", &["--protocol-version", "4"]);
    let run = Process::new(panda_python())
        .args([
            "-c",
            "import panda_py.libfranka as lf\n\
             try:\n    lf.Robot('127.0.0.62')\n    print('connected')\n\
             except Exception as e:\n    print(type(e).__name__, e)",
        ])
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&run.stdout);
    // libfranka's IncompatibleVersionException, as panda-python words it.
    assert!(
        said.starts_with("IncompatibleVersion") && said.contains("protocol version 4") && said.contains("version 5"),
        "{said}{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

/// A client on the raw protocol: the tests' own, to send what libfranka never would.
struct RawClient {
    tcp: TcpStream,
    udp: UdpSocket,
    robot: Option<std::net::SocketAddr>,
    next: u32,
    inbox: Vec<u8>,
}

impl RawClient {
    fn connect(address: &str) -> RawClient {
        let tcp = TcpStream::connect((address, 1337)).unwrap();
        tcp.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        let udp = UdpSocket::bind("127.0.0.1:0").unwrap();
        udp.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        let mut c = RawClient {
            tcp,
            udp,
            robot: None,
            next: 0,
            inbox: Vec::new(),
        };
        let port = c.udp.local_addr().unwrap().port();
        let id = c.send(&Request::Connect(ConnectRequest {
            version: VERSION,
            udp_port: port,
        }));
        assert_eq!(c.answer(Command::Connect, id).status(), status::connect::SUCCESS);
        c
    }

    fn send(&mut self, r: &Request) -> u32 {
        let id = self.next;
        self.next += 1;
        self.tcp.write_all(&r.encode(id)).unwrap();
        id
    }

    fn answer(&mut self, command: Command, id: u32) -> Response {
        loop {
            if self.inbox.len() >= HEADER_SIZE {
                let h = Header::decode(&self.inbox[..HEADER_SIZE], "header").unwrap();
                if self.inbox.len() >= h.size as usize {
                    let m: Vec<u8> = self.inbox.drain(..h.size as usize).collect();
                    let r = Response::decode(&h, &m[HEADER_SIZE..]).unwrap();
                    if h.command == command && h.command_id == id {
                        return r;
                    }
                    continue;
                }
            }
            let mut buf = [0u8; 256];
            let n = self.tcp.read(&mut buf).expect("an answer in time");
            assert!(n > 0, "the robot closed the connection");
            self.inbox.extend_from_slice(&buf[..n]);
        }
    }

    fn state(&mut self) -> RobotState {
        let mut buf = [0u8; STATE_SIZE];
        let (n, from) = self.udp.recv_from(&mut buf).unwrap();
        self.robot = Some(from);
        RobotState::decode(&buf[..n], "state").unwrap()
    }

    /// The newest state: the next one, then any queued behind it (a test that answers must
    /// answer the newest, as libfranka does, or its answers come late).
    fn newest_state(&mut self) -> RobotState {
        let mut s = self.state();
        self.udp.set_nonblocking(true).unwrap();
        let mut buf = [0u8; STATE_SIZE];
        while let Ok((n, _)) = self.udp.recv_from(&mut buf) {
            s = RobotState::decode(&buf[..n], "state").unwrap();
        }
        self.udp.set_nonblocking(false).unwrap();
        s
    }

    fn start_torque_motion(&mut self) -> u32 {
        let id = self.send(&Request::Move(MoveRequest {
            controller_mode: MoveControllerMode::ExternalController,
            motion_generator_mode: MoveMotionGeneratorMode::JointVelocity,
            maximum_path_deviation: [10.0, 3.12, std::f64::consts::TAU],
            maximum_goal_pose_deviation: [10.0, 3.12, std::f64::consts::TAU],
        }));
        assert_eq!(self.answer(Command::Move, id).status(), status::moves::MOTION_STARTED);
        while self.state().robot_mode != RobotMode::Move {}
        id
    }

    fn raw(&self, bytes: &[u8]) {
        self.udp.send_to(bytes, self.robot.unwrap()).unwrap();
    }

    fn command(&self, message_id: u64, tau: [f64; 7]) {
        let c = RobotCommand {
            message_id,
            tau_j_d: tau,
            ..RobotCommand::default()
        };
        let mut bytes = [0u8; COMMAND_SIZE];
        c.encode(&mut bytes).unwrap();
        self.raw(&bytes);
    }

    /// Answers the newest states with `reply` until the robot leaves its motion; the state
    /// that shows it, and how many states the robot sent from the first answered to it.
    fn until_reflex(&mut self, mut reply: impl FnMut(&RawClient, &RobotState)) -> (RobotState, u64) {
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut first = None;
        loop {
            let s = self.newest_state();
            let first = *first.get_or_insert(s.message_id);
            if s.robot_mode != RobotMode::Move {
                return (s, s.message_id - first);
            }
            assert!(Instant::now() < deadline, "no reflex");
            reply(self, &s);
        }
    }
}

#[test]
fn bad_datagrams_count_as_lost_commands_and_stop_the_motion() {
    let _one = serial();
    let _server = serve("127.0.0.63", &[]);
    let mut c = RawClient::connect("127.0.0.63");
    let motion = c.start_torque_motion();
    // A few good answers first, then only datagrams the robot cannot take: short, oversized,
    // and well-formed ones answering another state.
    for _ in 0..50 {
        let s = c.newest_state();
        c.command(s.message_id, [0.0; 7]);
    }
    let mut kind = 0;
    let (s, unanswered) = c.until_reflex(|c, s| {
        kind += 1;
        match kind % 3 {
            0 => c.raw(&[0u8; 100]),
            1 => c.raw(&[0u8; COMMAND_SIZE + 8]),
            _ => c.command(s.message_id + 1000, [0.0; 7]),
        }
    });
    assert_eq!(s.robot_mode, RobotMode::Reflex);
    assert!(s.errors[error::COMMUNICATION_CONSTRAINTS_VIOLATION]);
    assert!(s.reflex_reason[error::COMMUNICATION_CONSTRAINTS_VIOLATION]);
    // The robot's limit is 20 in a row; a state may cross a send in flight.
    assert!((19..=21).contains(&unanswered), "{unanswered} unanswered states");
    assert_eq!(c.answer(Command::Move, motion).status(), status::moves::REFLEX_ABORTED);
    // Recovered, it takes a motion again.
    let id = c.send(&Request::AutomaticErrorRecovery);
    assert_eq!(
        c.answer(Command::AutomaticErrorRecovery, id).status(),
        status::recovery::SUCCESS
    );
    while c.state().robot_mode != RobotMode::Idle {}
    c.start_torque_motion();
}

#[test]
fn a_nan_or_a_torque_jump_is_a_reflex_and_the_arm_is_held() {
    let _one = serial();
    let _server = serve("127.0.0.64", &[]);
    let mut c = RawClient::connect("127.0.0.64");
    for (tau, reflex) in [
        ([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], error::TAU_J_RANGE_VIOLATION),
        ([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1e3], error::TAU_J_RANGE_VIOLATION),
        (
            [0.0, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            error::CONTROLLER_TORQUE_DISCONTINUITY,
        ),
    ] {
        let motion = c.start_torque_motion();
        let mut sent = 0;
        let (s, _) = c.until_reflex(|c, s| {
            sent += 1;
            c.command(s.message_id, if sent > 10 { tau } else { [0.0; 7] });
        });
        assert!(
            s.errors[reflex],
            "{tau:?}: {:?}",
            moca_hal::franka::protocol::error_names(&s.errors)
        );
        assert_eq!(c.answer(Command::Move, motion).status(), status::moves::REFLEX_ABORTED);
        // In its reflex the robot holds the arm.
        let q = c.state().q;
        for _ in 0..200 {
            c.state();
        }
        let held = c.state().q;
        assert!(
            q.iter().zip(held).all(|(a, b)| (a - b).abs() < 1e-3),
            "{q:?} -> {held:?}"
        );
        let id = c.send(&Request::AutomaticErrorRecovery);
        assert_eq!(
            c.answer(Command::AutomaticErrorRecovery, id).status(),
            status::recovery::SUCCESS
        );
        while c.state().robot_mode != RobotMode::Idle {}
    }
}

#[test]
fn an_unknown_command_ends_the_session_and_the_robot_serves_the_next() {
    let _one = serial();
    let _server = serve("127.0.0.65", &[]);
    let mut c = RawClient::connect("127.0.0.65");
    let mut bogus = Request::StopMove.encode(7);
    bogus[0] = 99;
    c.tcp.write_all(&bogus).unwrap();
    let mut buf = [0u8; 16];
    assert_eq!(c.tcp.read(&mut buf).unwrap(), 0, "the robot must close the session");
    // A setter with a size that is not its own ends a session too; the next client is served.
    let mut c = RawClient::connect("127.0.0.65");
    let mut short = Request::SetJointImpedance([1.0; 7]).encode(1);
    short[8] = 20;
    c.tcp.write_all(&short[..20]).unwrap();
    assert_eq!(c.tcp.read(&mut buf).unwrap(), 0);
    let mut c = RawClient::connect("127.0.0.65");
    let s = c.state();
    assert_eq!(s.robot_mode, RobotMode::Idle);
}

#[test]
fn the_papers_experiment_meets_its_checks_with_the_arm_behind_fci() {
    let _one = serial();
    // The robot config with the arm on FCI at its own loopback address.
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(repo.join("config/moca.toml"))
        .unwrap()
        .replace("arm = \"sim\"", "arm = \"franka\"")
        .replace("\"cameras/", &format!("\"{}/config/cameras/", repo.display()))
        .replace("address = \"127.0.0.1\"", "address = \"127.0.0.66\"");
    let pid = std::process::id();
    let config = std::env::temp_dir().join(format!("moca-fci-config-{pid}.toml"));
    std::fs::write(&config, text).unwrap();
    let dir = std::env::temp_dir().join(format!("moca-fci-sim-{pid}"));
    let (stdout, report) = common::sim(
        &dir,
        &[
            "--seed",
            "1",
            "--config",
            config.to_str().unwrap(),
            "--instance",
            &format!("fci{pid}"),
        ],
    );
    let _ = std::fs::remove_file(&config);
    let failed: Vec<&str> = stdout.lines().filter(|l| l.trim_end().ends_with("FAILED")).collect();
    assert!(failed.is_empty(), "{stdout}");
    assert!(stdout.contains("on_carriage"), "{stdout}");
    let fci = &report["run_report"]["fci"];
    let states = fci["motion_states"]
        .as_u64()
        .expect("the report has the FCI's round trips");
    let answered = fci["answered"].as_u64().unwrap();
    assert!(states > 170_000, "{fci}");
    assert!(answered as f64 >= 0.99 * states as f64, "{fci}");
    assert_eq!(fci["reflexes"], 0, "{fci}");
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("## The arm over FCI"), "{md}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn franka_rs_finds_protocol_5_and_drives_the_virtual_panda() {
    let _one = serial();
    let _server = serve("127.0.0.67", &[]);
    // Its default policy asks for the FR3's protocol 10 first: the robot refuses with its
    // version, and the crate connects again as protocol 5.
    let robot = franka::Robot::new("127.0.0.67", franka::RealtimeConfig::Ignore).unwrap();
    assert_eq!(robot.fci_version(), franka::FciVersion::V5);
    assert_eq!(robot.server_version(), 5);
    let q0 = robot.read_once().unwrap().q;
    let mut cycles = 0;
    robot
        .control_torques(
            |_, _| {
                cycles += 1;
                let t = franka::Torques::new([0.0; 7]);
                if cycles >= 1000 {
                    franka::motion_finished(t)
                } else {
                    t
                }
            },
            true,
            100.0,
        )
        .unwrap();
    assert_eq!(cycles, 1000);
    let s = robot.read_once().unwrap();
    assert_eq!(s.robot_mode, franka::RobotMode::Idle);
    for (a, b) in q0.iter().zip(s.q) {
        assert!((a - b).abs() < 1e-3, "{q0:?} -> {:?}", s.q);
    }
}

#[test]
fn the_franka_backend_names_why_a_robot_cannot_be_driven() {
    use moca_hal::franka::client::{FrankaArm, FrankaConfig};
    let _one = serial();
    let open = |address: &str| {
        FrankaArm::open(FrankaConfig {
            address: address.parse().unwrap(),
            timeout_ms: 100,
            recover: false,
            cutoff_hz: 100.0,
        })
        .err()
        .expect("the backend must refuse")
        .to_string()
    };
    // A robot of another system version refuses the connection with its own version.
    {
        let _server = serve("127.0.0.68", &["--protocol-version", "10"]);
        let e = open("127.0.0.68");
        assert!(e.contains("speaks FCI protocol 10"), "{e}");
    }
    // A server that accepts protocol 5 but sends states of another size (as a simulator of the
    // FR3 that checks no version would).
    let listener = std::net::TcpListener::bind("127.0.0.69:1337").unwrap();
    let robot = std::thread::spawn(move || {
        let (mut tcp, peer) = listener.accept().unwrap();
        let mut request = [0u8; HEADER_SIZE + 4];
        tcp.read_exact(&mut request).unwrap();
        let h = Header::decode(&request[..HEADER_SIZE], "header").unwrap();
        let port = u16::from_le_bytes([request[HEADER_SIZE + 2], request[HEADER_SIZE + 3]]);
        let answer = Response::Connect(moca_hal::franka::protocol::ConnectResponse {
            status: status::connect::SUCCESS,
            version: VERSION,
        });
        tcp.write_all(&answer.encode(h.command_id)).unwrap();
        let udp = UdpSocket::bind("127.0.0.69:0").unwrap();
        for _ in 0..400 {
            let _ = udp.send_to(&[0u8; 3000], (peer.ip(), port));
            std::thread::sleep(Duration::from_millis(1));
        }
    });
    let e = open("127.0.0.69");
    assert!(e.contains("datagrams of 3000 bytes"), "{e}");
    robot.join().unwrap();
    // Nobody there: the connection is refused, and the error says what to check.
    let e = open("127.0.0.70");
    assert!(
        e.contains("cannot connect to the FCI") && e.contains("FCI enabled in Desk"),
        "{e}"
    );
}

#[test]
fn virtual_pandas_run_side_by_side_on_loopback_addresses() {
    let _one = serial();
    // The test's own loop is not real-time: the robot in motion tolerates its stalls.
    let _a = serve("127.0.0.72", &["--lost-commands", "1000"]);
    let _b = serve("127.0.0.73", &[]);
    let mut a = RawClient::connect("127.0.0.72");
    let mut b = RawClient::connect("127.0.0.73");
    a.start_torque_motion();
    // One robot in motion, the other idle: each its own.
    for _ in 0..100 {
        let s = a.newest_state();
        a.command(s.message_id, [0.0; 7]);
        assert_eq!(b.newest_state().robot_mode, RobotMode::Idle);
    }
    assert_eq!(a.newest_state().robot_mode, RobotMode::Move);
    assert_eq!(a.robot.unwrap().ip().to_string(), "127.0.0.72");
    assert_eq!(b.robot.unwrap().ip().to_string(), "127.0.0.73");
}

#[test]
fn the_franka_backend_fails_on_a_reflex_or_recovers_when_told_to() {
    use moca_hal::devices::Arm;
    use moca_hal::franka::client::{FrankaArm, FrankaConfig};
    let _one = serial();
    let _server = serve("127.0.0.74", &[]);
    for recover in [false, true] {
        let mut arm = FrankaArm::open(FrankaConfig {
            address: "127.0.0.74".parse().unwrap(),
            timeout_ms: 100,
            recover,
            cutoff_hz: 100.0,
        })
        .unwrap();
        for _ in 0..200 {
            arm.read_state().unwrap();
            arm.write_torque(&[0.0; 7]).unwrap();
        }
        // The loop stalls for 50 ms: more than 20 states go unanswered.
        std::thread::sleep(Duration::from_millis(50));
        let next = arm.read_state();
        if recover {
            next.unwrap();
            arm.write_torque(&[0.0; 7]).unwrap();
            for _ in 0..200 {
                arm.read_state().unwrap();
                arm.write_torque(&[0.0; 7]).unwrap();
            }
            // One at opening (the robot still in the reflex of the run before), one now.
            assert_eq!(arm.counters().recoveries, 2);
        } else {
            let e = next.expect_err("a reflex must fail the arm").to_string();
            assert!(e.contains("communication_constraints_violation"), "{e}");
            // The robot stays in its reflex until someone recovers it: the next client must.
            drop(arm);
            let e = FrankaArm::open(FrankaConfig {
                address: "127.0.0.74".parse().unwrap(),
                timeout_ms: 100,
                recover: false,
                cutoff_hz: 100.0,
            })
            .err()
            .expect("a robot in its reflex")
            .to_string();
            assert!(e.contains("reflex"), "{e}");
        }
    }
}
