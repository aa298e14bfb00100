//! The `franka` arm backend: a Panda over FCI, on this crate's protocol types. Opening it
//! connects (the version check), waits for the first state and starts a torque motion as
//! libfranka's `Robot::control(torques)` does (`Move` with the external controller and a
//! joint-velocity generator of zeros) at the first `read_state`. Then each `read_state` blocks on the robot's next state
//! datagram (the loop is paced by the robot, no second clock) and `write_torque` answers it,
//! limited to the robot's 1000 Nm/s and low-pass filtered against the last applied torque, as
//! libfranka's control loop does.
//!
//! Neither call allocates or takes a lock: the datagrams go through fixed buffers, and the TCP
//! channel is touched only when the motion ends. A reflex ends the motion: it is a
//! [`HalError::Fault`] naming the robot's errors, or, with `recover`, the backend asks for
//! `AutomaticErrorRecovery`, starts the motion again and counts it.

use crate::devices::{Arm, HalError};
use crate::franka::protocol::{
    error_names, status, Command, ConnectRequest, ControllerMode, Header, MoveControllerMode, MoveMotionGeneratorMode,
    MoveRequest, Request, Response, RobotCommand, RobotMode, RobotState, COMMAND_PORT, COMMAND_SIZE, DOF, HEADER_SIZE,
    STATE_SIZE, VERSION,
};
use crate::franka::wire::Wire;
use moca_msgs::{ArmState, ARM_DOF};
use moca_runtime::clock::monotonic_now_ns;
use std::io::{ErrorKind, Read, Write};
use std::net::{IpAddr, SocketAddr, TcpStream, UdpSocket};
use std::os::fd::AsRawFd;
use std::time::Duration;

const DEVICE: &str = "franka arm";
/// libfranka's `kMaxTorqueRate` (1000 Nm/s less its `kLimitEps`) over one 1 ms cycle.
const MAX_TORQUE_STEP: f64 = (1000.0 - 1e-3) * 1e-3;
/// libfranka's `kMaxCutoffFrequency`: at or above it the filter is off.
pub const FILTER_OFF_HZ: f64 = 1000.0;
/// How long a refused connection is tried again (ns).
const CONNECT_RETRY_NS: u64 = 3_000_000_000;
/// libfranka's default path and goal deviations for a `Move` (translation, rotation, elbow).
const DEFAULT_DEVIATION: [f64; 3] = [10.0, 3.12, 2.0 * std::f64::consts::PI];

/// How the backend reaches and drives the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct FrankaConfig {
    /// The robot's address (its TCP port is 1337).
    pub address: IpAddr,
    /// How long a state may take before a read gives up, and a command answer (ms).
    pub timeout_ms: u64,
    /// After a reflex, recover and start the motion again instead of failing.
    pub recover: bool,
    /// The commands' low-pass cutoff (Hz; libfranka's default 100, [`FILTER_OFF_HZ`] off).
    pub cutoff_hz: f64,
}

/// What the backend counted.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrankaCounters {
    /// States taken.
    pub states: u64,
    /// States the robot sent that this side never answered (gaps in their ids).
    pub skipped: u64,
    /// Commands sent.
    pub commands: u64,
    /// Datagrams that were not a state.
    pub malformed: u64,
    /// Recoveries after a reflex.
    pub recoveries: u64,
    /// The robot's `control_command_success_rate` in its last state.
    pub success_rate: f64,
    /// Its lowest while the motion ran.
    pub lowest_success_rate: f64,
}

/// A Panda over FCI.
pub struct FrankaArm {
    cfg: FrankaConfig,
    tcp: TcpStream,
    udp: UdpSocket,
    robot_udp: Option<SocketAddr>,
    next_id: u32,
    motion_id: u32,
    started: bool,
    last: RobotState,
    last_stamp_ns: u64,
    datagram: [u8; 2 * STATE_SIZE],
    counters: FrankaCounters,
    inbox: Vec<u8>,
}

fn fault(reason: impl Into<String>) -> HalError {
    HalError::Fault {
        device: DEVICE,
        reason: reason.into(),
    }
}

fn wrong_protocol(size: usize) -> HalError {
    fault(format!(
        "the robot sends datagrams of {size} bytes where a protocol-5 state has {STATE_SIZE}: it speaks another FCI \
         version (an FR3's?)"
    ))
}

fn io_fault(what: &str) -> impl Fn(std::io::Error) -> HalError + '_ {
    move |e| fault(format!("{what}: {e}"))
}

impl FrankaArm {
    /// Connects to the robot and takes its first state; the torque motion starts at the first
    /// `read_state`.
    pub fn open(cfg: FrankaConfig) -> Result<Self, HalError> {
        let timeout = Duration::from_millis(cfg.timeout_ms.max(1));
        let addr = SocketAddr::new(cfg.address, COMMAND_PORT);
        // A robot whose FCI is still starting refuses: asked again for a while.
        let refused_until = monotonic_now_ns() + CONNECT_RETRY_NS;
        let tcp = loop {
            match TcpStream::connect_timeout(&addr, timeout) {
                Ok(s) => break s,
                Err(e) if e.kind() == ErrorKind::ConnectionRefused && monotonic_now_ns() < refused_until => {
                    std::thread::sleep(Duration::from_millis(50));
                }
                Err(e) => {
                    return Err(fault(format!(
                        "cannot connect to the FCI at {addr}: {e} (is the robot on, FCI enabled in Desk, the \
                         brakes open?)"
                    )))
                }
            }
        };
        tcp.set_nodelay(true).ok();
        tcp.set_read_timeout(Some(timeout)).map_err(io_fault("TCP"))?;
        let local = tcp.local_addr().map_err(io_fault("TCP"))?.ip();
        let udp = UdpSocket::bind(SocketAddr::new(local, 0)).map_err(io_fault("UDP bind"))?;
        udp.set_read_timeout(Some(timeout)).map_err(io_fault("UDP"))?;
        let udp_port = udp.local_addr().map_err(io_fault("UDP"))?.port();
        let mut arm = Self {
            cfg,
            tcp,
            udp,
            robot_udp: None,
            next_id: 0,
            motion_id: 0,
            started: false,
            last: RobotState::default(),
            last_stamp_ns: 0,
            datagram: [0; 2 * STATE_SIZE],
            counters: FrankaCounters {
                lowest_success_rate: 1.0,
                ..FrankaCounters::default()
            },
            inbox: Vec::with_capacity(1024),
        };
        let id = arm.request(&Request::Connect(ConnectRequest {
            version: VERSION,
            udp_port,
        }))?;
        match arm.answer(Command::Connect, id)? {
            Response::Connect(c) if c.status == status::connect::SUCCESS => {}
            Response::Connect(c) => {
                return Err(fault(format!(
                    "the robot refused the connection: it speaks FCI protocol {}, this client {VERSION} \
                     (libfranka 0.9, the Panda's last; a robot on a newer system version needs its FCI downgraded \
                     or an FR3 client)",
                    c.version
                )))
            }
            r => return Err(fault(format!("unexpected answer to Connect: {r:?}"))),
        }
        arm.receive()?;
        if arm.last.robot_mode == RobotMode::Reflex {
            if !arm.cfg.recover {
                return Err(fault(format!(
                    "the robot is in a reflex ({}): recover it first (or set recover)",
                    error_names(&arm.last.errors)
                )));
            }
            arm.recover_once()?;
        }
        Ok(arm)
    }

    /// What it counted.
    pub fn counters(&self) -> FrankaCounters {
        self.counters
    }

    fn request(&mut self, r: &Request) -> Result<u32, HalError> {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1);
        self.tcp.write_all(&r.encode(id)).map_err(io_fault("TCP send"))?;
        Ok(id)
    }

    /// The answer to request `id` of `command` (others, such as a late `Move` answer, are
    /// passed over), waiting up to the timeout.
    fn answer(&mut self, command: Command, id: u32) -> Result<Response, HalError> {
        let deadline = monotonic_now_ns() + self.cfg.timeout_ms.max(1) * 1_000_000;
        loop {
            while self.inbox.len() >= HEADER_SIZE {
                let h =
                    Header::decode(&self.inbox[..HEADER_SIZE], "answer header").map_err(|e| fault(e.to_string()))?;
                let size = h.size as usize;
                if !(HEADER_SIZE..=4096).contains(&size) {
                    return Err(fault(format!("an answer of {size} bytes")));
                }
                if self.inbox.len() < size {
                    break;
                }
                let message: Vec<u8> = self.inbox.drain(..size).collect();
                let r = Response::decode(&h, &message[HEADER_SIZE..]).map_err(|e| fault(e.to_string()))?;
                if h.command == command && h.command_id == id {
                    return Ok(r);
                }
            }
            if monotonic_now_ns() > deadline {
                return Err(HalError::Timeout {
                    device: DEVICE,
                    waited_ms: self.cfg.timeout_ms,
                });
            }
            let mut buf = [0u8; 1024];
            match self.tcp.read(&mut buf) {
                Ok(0) => return Err(fault("the robot closed the connection")),
                Ok(n) => self.inbox.extend_from_slice(&buf[..n]),
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                    ) => {}
                Err(e) => return Err(fault(format!("TCP receive: {e}"))),
            }
        }
    }

    fn start_motion(&mut self) -> Result<(), HalError> {
        let id = self.request(&Request::Move(MoveRequest {
            controller_mode: MoveControllerMode::ExternalController,
            motion_generator_mode: MoveMotionGeneratorMode::JointVelocity,
            maximum_path_deviation: DEFAULT_DEVIATION,
            maximum_goal_pose_deviation: DEFAULT_DEVIATION,
        }))?;
        let s = self.answer(Command::Move, id)?.status();
        if s != status::moves::MOTION_STARTED {
            return Err(fault(format!("the robot refused the torque motion (Move status {s})")));
        }
        self.motion_id = id;
        // Its states show the motion from the next cycle on.
        for _ in 0..100 {
            self.receive()?;
            if self.in_motion() {
                return Ok(());
            }
        }
        Err(fault("the robot answered Move but its states never showed the motion"))
    }

    fn in_motion(&self) -> bool {
        self.last.robot_mode == RobotMode::Move && self.last.controller_mode == ControllerMode::ExternalController
    }

    fn recover_once(&mut self) -> Result<(), HalError> {
        let id = self.request(&Request::AutomaticErrorRecovery)?;
        let s = self.answer(Command::AutomaticErrorRecovery, id)?.status();
        if s != status::recovery::SUCCESS {
            return Err(fault(format!("automatic error recovery refused (status {s})")));
        }
        self.counters.recoveries += 1;
        for _ in 0..100 {
            self.receive()?;
            if self.last.robot_mode == RobotMode::Idle {
                return Ok(());
            }
        }
        Err(fault("the robot never left its reflex"))
    }

    /// The newest state: blocks for one, then takes any newer already queued.
    fn receive(&mut self) -> Result<(), HalError> {
        let mut got = false;
        let deadline = monotonic_now_ns() + self.cfg.timeout_ms.max(1) * 1_000_000;
        let mut wrong_size = None;
        loop {
            let n = if got {
                // SAFETY: the buffer is valid for its length; MSG_DONTWAIT makes this one call
                // non-blocking without changing the socket.
                let rc = unsafe {
                    libc::recv(
                        self.udp.as_raw_fd(),
                        self.datagram.as_mut_ptr().cast(),
                        self.datagram.len(),
                        libc::MSG_DONTWAIT,
                    )
                };
                if rc < 0 {
                    return Ok(());
                }
                rc as usize
            } else {
                match self.udp.recv_from(&mut self.datagram) {
                    // Only the robot's datagrams are its states.
                    Ok((_, from)) if from.ip() != self.cfg.address => {
                        self.counters.malformed += 1;
                        continue;
                    }
                    Ok((n, from)) => {
                        self.robot_udp.get_or_insert(from);
                        n
                    }
                    Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                        return Err(match wrong_size {
                            Some(n) => wrong_protocol(n),
                            None => HalError::Timeout {
                                device: DEVICE,
                                waited_ms: self.cfg.timeout_ms,
                            },
                        });
                    }
                    Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                    Err(e) => return Err(fault(format!("UDP receive: {e}"))),
                }
            };
            if n != STATE_SIZE {
                self.counters.malformed += 1;
                wrong_size = Some(n);
                // Datagrams that are never a state, past the timeout: the robot speaks another
                // protocol (or is not a Panda).
                if !got && monotonic_now_ns() > deadline {
                    return Err(wrong_protocol(n));
                }
                continue;
            }
            let Ok(s) = RobotState::decode(&self.datagram[..n], "robot state") else {
                self.counters.malformed += 1;
                continue;
            };
            if s.message_id <= self.last.message_id && self.counters.states > 0 {
                continue;
            }
            if self.counters.states > 0 && self.in_motion() {
                self.counters.skipped += s.message_id - self.last.message_id - 1;
            }
            self.last = s;
            self.last_stamp_ns = monotonic_now_ns();
            self.counters.states += 1;
            got = true;
        }
    }

    /// The motion ended: the robot's `Move` answer says why.
    fn motion_ended(&mut self) -> HalError {
        let why = match self.answer(Command::Move, self.motion_id) {
            Ok(r) => format!("Move status {}", r.status()),
            Err(e) => e.to_string(),
        };
        let errors = error_names(&self.last.reflex_reason);
        fault(format!(
            "the robot ended the motion ({why}; mode {:?}): {}",
            self.last.robot_mode,
            if errors.is_empty() { "no error given" } else { &errors }
        ))
    }
}

impl Arm for FrankaArm {
    fn read_state(&mut self) -> Result<ArmState, HalError> {
        if !self.started {
            // The motion starts with the loop's first read, as libfranka's `control` starts it:
            // from then on every state must be answered.
            self.start_motion()?;
            self.started = true;
        } else {
            self.receive()?;
        }
        if !self.in_motion() {
            let e = self.motion_ended();
            if !self.cfg.recover {
                return Err(e);
            }
            tracing::warn!("{e}; recovering");
            self.recover_once()?;
            self.start_motion()?;
        }
        let s = &self.last;
        if self.counters.states > 100 {
            self.counters.lowest_success_rate = self.counters.lowest_success_rate.min(s.control_command_success_rate);
        }
        self.counters.success_rate = s.control_command_success_rate;
        let mut out = ArmState {
            q: s.q,
            dq: s.dq,
            tau_j: s.tau_j,
            dtau_j: s.dtau_j,
            o_t_ee: s.o_t_ee,
            o_f_ext_hat_k: s.o_f_ext_hat_k,
            tau_ext_hat_filtered: s.tau_ext_hat_filtered,
            control_command_success_rate: s.control_command_success_rate,
            robot_time_ns: s.message_id * 1_000_000,
            ..ArmState::default()
        };
        out.header.stamp_ns = self.last_stamp_ns;
        Ok(out)
    }

    fn write_torque(&mut self, tau: &[f64; ARM_DOF]) -> Result<(), HalError> {
        if !tau.iter().all(|t| t.is_finite()) {
            return Err(fault("non-finite torque command"));
        }
        let Some(to) = self.robot_udp else {
            return Err(HalError::NoData { device: DEVICE });
        };
        let applied = self.last.tau_j_d;
        let cutoff = self.cfg.cutoff_hz;
        let mut c = RobotCommand {
            message_id: self.last.message_id,
            ..RobotCommand::default()
        };
        for i in 0..DOF {
            let mut t = tau[i];
            if cutoff < FILTER_OFF_HZ {
                // libfranka's lowpassFilter: first order at 1 kHz toward the new value.
                let gain = 1e-3 / (1e-3 + 1.0 / (2.0 * std::f64::consts::PI * cutoff));
                t = gain * t + (1.0 - gain) * applied[i];
            }
            c.tau_j_d[i] = t.clamp(applied[i] - MAX_TORQUE_STEP, applied[i] + MAX_TORQUE_STEP);
        }
        let mut bytes = [0u8; COMMAND_SIZE];
        c.encode(&mut bytes).map_err(|e| fault(e.to_string()))?;
        self.udp.send_to(&bytes, to).map_err(io_fault("UDP send"))?;
        self.counters.commands += 1;
        Ok(())
    }
}

impl Drop for FrankaArm {
    /// Ends the motion as libfranka's `finishMotion` would not be reached: a `StopMove`, so the
    /// robot holds the arm at once instead of waiting out its lost-command limit.
    fn drop(&mut self) {
        if self.in_motion() {
            let _ = self.request(&Request::StopMove);
        }
    }
}
