//! The virtual Panda: an arm plant behind the FCI, as the robot serves it. One client at a
//! time on TCP port 1337 of the server's address (libfranka's port is fixed: several servers
//! run side by side on 127.0.0.x), its states over UDP every 1 ms, its torque commands back.
//!
//! The robot's rules, as REFERENCE.md and libfranka 0.9 give them:
//! - a command answers a state when its `message_id` is that state's; it counts only if it
//!   arrives within the cycle (the command window). A state left unanswered keeps the last
//!   torques; `lost_command_limit` unanswered in a row raise
//!   `communication_constraints_violation` and stop the motion;
//! - a torque that changes faster than 1000 Nm/s raises `controller_torque_discontinuity`; a
//!   torque beyond the joint's range or not finite raises `tau_J_range_violation`; a joint past
//!   its position or velocity limit raises `joint_position_limits_violation` or
//!   `joint_velocity_violation`. A reflex ends the motion (`Move` answered `ReflexAborted`),
//!   puts the robot in `Reflex` and holds the arm until `AutomaticErrorRecovery`;
//! - outside a motion the robot holds the arm where it stopped (a joint impedance with
//!   libfranka's example gains), as the real robot's controller does;
//! - setters are refused while a motion runs; the model library is not served.
//!
//! This virtual Panda runs the client's torques (`ExternalController`) only: a `Move` that asks
//! for the robot's own impedance controllers is refused as not possible. Contact and collision
//! flags are reported against the thresholds set, with no collision reflex.

use crate::devices::{Arm, HalError};
use crate::franka::hand::VirtualHand;
use crate::franka::protocol::{
    error, status, Command, ConnectResponse, ControllerMode, Header, MotionGeneratorMode, MoveControllerMode,
    MoveMotionGeneratorMode, Request, Response, RobotCommand, RobotMode, RobotState, COMMAND_PORT, COMMAND_SIZE, DOF,
    ERROR_COUNT, ERROR_NAMES, HEADER_SIZE, STATE_SIZE, VERSION,
};
use crate::franka::wire::Wire;
use crate::franka::{ppoll_readable, JointLimits};
use moca_msgs::ArmState;
use moca_runtime::clock::monotonic_now_ns;
use std::io::{ErrorKind, Read, Write};
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::os::fd::AsRawFd;

/// libfranka's joint impedance example gains, with which the robot holds the arm outside a
/// motion (Nm/rad, Nm s/rad).
const HOLD_STIFFNESS: [f64; DOF] = [600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0];
const HOLD_DAMPING: [f64; DOF] = [50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0];
/// The Panda's default joint impedance (`setJointImpedance`'s default in libfranka's docs).
const DEFAULT_JOINT_IMPEDANCE: [f64; DOF] = [3000.0, 3000.0, 3000.0, 2500.0, 2500.0, 2000.0, 2000.0];
/// The cycle (ns).
const CYCLE_NS: u64 = 1_000_000;
/// Largest TCP message taken (the largest request is 428 bytes).
const MAX_MESSAGE: usize = 4096;

/// How the virtual Panda serves.
#[derive(Debug, Clone, PartialEq)]
pub struct ServeConfig {
    /// The address it listens on (TCP 1337, the hand on 1338).
    pub address: Ipv4Addr,
    /// The protocol version it speaks; a client of another is refused.
    pub protocol_version: u16,
    /// Unanswered states in a row that stop the motion.
    pub lost_command_limit: u32,
    /// How long after a state's measurement its command may arrive (ns).
    pub command_window_ns: u64,
    /// The arm's limits.
    pub limits: JointLimits,
    /// Serve the Franka Hand as well, with an object of this width between its fingers
    /// (`Some(None)`: the hand, no object).
    pub hand: Option<Option<f64>>,
}

impl ServeConfig {
    /// The Panda's rules on `address`, with limits `limits`.
    pub fn new(address: Ipv4Addr, limits: JointLimits) -> Self {
        Self {
            address,
            protocol_version: VERSION,
            lost_command_limit: 20,
            command_window_ns: 900_000,
            limits,
            hand: None,
        }
    }
}

/// What the virtual Panda counted.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ServeCounters {
    /// States sent.
    pub states: u64,
    /// States sent while a motion ran.
    pub motion_states: u64,
    /// Of those, answered in time.
    pub answered: u64,
    /// Commands that arrived after their cycle, or for another state.
    pub late: u64,
    /// Datagrams of the wrong size or content, or from another host.
    pub malformed: u64,
    /// Reflexes raised.
    pub reflexes: u64,
    /// Sessions opened (clients connected).
    pub sessions: u64,
    /// Clients refused for their protocol version.
    pub refused: u64,
    /// The lowest `control_command_success_rate` sent while a motion ran, after its first 100
    /// states (1 before any).
    pub lowest_success_rate: f64,
    /// The sum of the same rates, and how many: their mean.
    pub success_rate_sum: f64,
    /// See `success_rate_sum`.
    pub success_rate_samples: u64,
}

impl ServeCounters {
    /// The mean success rate reported (1 before any).
    pub fn mean_success_rate(&self) -> f64 {
        if self.success_rate_samples == 0 {
            1.0
        } else {
            self.success_rate_sum / self.success_rate_samples as f64
        }
    }
}

/// The virtual Panda cannot serve.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// Its sockets cannot be opened.
    #[error("cannot listen on {address}: {source}")]
    Bind {
        /// Where.
        address: SocketAddr,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The plant failed.
    #[error("the arm plant: {0}")]
    Plant(#[from] HalError),
}

/// A client's session.
struct Session {
    stream: TcpStream,
    peer: IpAddr,
    udp: Option<SocketAddr>,
    inbox: Vec<u8>,
    closing: bool,
}

/// A running motion: the `Move` it answers when it ends.
#[derive(Debug, Clone, Copy)]
struct Motion {
    command_id: u32,
    generator: MoveMotionGeneratorMode,
}

/// The virtual Panda over a plant (any [`Arm`]: its `read_state` paces the server).
pub struct VirtualPanda {
    cfg: ServeConfig,
    plant: Box<dyn Arm>,
    listener: TcpListener,
    udp: UdpSocket,
    session: Option<Session>,
    id: u64,
    mode: RobotMode,
    motion: Option<Motion>,
    errors: [bool; ERROR_COUNT],
    reflex_reason: [bool; ERROR_COUNT],
    tau_d: [f64; DOF],
    hold_q: Option<[f64; DOF]>,
    last: ArmState,
    on_time: u128,
    lost_in_a_row: u32,
    answered: bool,
    motion_age: u64,
    joint_impedance: [f64; DOF],
    collision_lower: [f64; DOF],
    collision_upper: [f64; DOF],
    force_lower: [f64; 6],
    force_upper: [f64; 6],
    load: crate::franka::protocol::Load,
    ee_t_k: [f64; 16],
    ne_t_ee: [f64; 16],
    hand: Option<VirtualHand>,
    counters: ServeCounters,
    sent_ns: u64,
    round_trips: Vec<u64>,
    datagram: [u8; 2 * STATE_SIZE],
}

/// The Franka Hand's TCP in the flange frame (franka_description: 0.1034 m along z, turned
/// -pi/4 about it), column-major.
const HAND_F_T_NE: [f64; 16] = {
    let c = std::f64::consts::FRAC_1_SQRT_2;
    [
        c, -c, 0.0, 0.0, c, c, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.1034, 1.0,
    ]
};

/// The product of two column-major 4x4 matrices.
fn multiply(a: &[f64; 16], b: &[f64; 16]) -> [f64; 16] {
    let mut m = [0.0; 16];
    for c in 0..4 {
        for r in 0..4 {
            m[c * 4 + r] = (0..4).map(|k| a[k * 4 + r] * b[c * 4 + k]).sum();
        }
    }
    m
}

fn identity() -> [f64; 16] {
    let mut m = [0.0; 16];
    for i in 0..4 {
        m[i * 5] = 1.0;
    }
    m
}

impl VirtualPanda {
    /// Binds the robot's sockets on `cfg.address` (TCP 1337; the hand's on 1338) and serves
    /// `plant`.
    pub fn bind(cfg: ServeConfig, plant: Box<dyn Arm>) -> Result<Self, ServeError> {
        let tcp = SocketAddr::new(IpAddr::V4(cfg.address), COMMAND_PORT);
        let bind_err = |address| move |source| ServeError::Bind { address, source };
        let listener = TcpListener::bind(tcp).map_err(bind_err(tcp))?;
        listener.set_nonblocking(true).map_err(bind_err(tcp))?;
        let udp_addr = SocketAddr::new(IpAddr::V4(cfg.address), 0);
        let udp = UdpSocket::bind(udp_addr).map_err(bind_err(udp_addr))?;
        udp.set_nonblocking(true).map_err(bind_err(udp_addr))?;
        let hand = match cfg.hand {
            Some(object) => Some(VirtualHand::bind(cfg.address, object)?),
            None => None,
        };
        Ok(Self {
            cfg,
            plant,
            listener,
            udp,
            session: None,
            id: 0,
            mode: RobotMode::Idle,
            motion: None,
            errors: [false; ERROR_COUNT],
            reflex_reason: [false; ERROR_COUNT],
            tau_d: [0.0; DOF],
            hold_q: None,
            last: ArmState::default(),
            on_time: 0,
            lost_in_a_row: 0,
            answered: false,
            motion_age: 0,
            joint_impedance: DEFAULT_JOINT_IMPEDANCE,
            collision_lower: [20.0; DOF],
            collision_upper: [20.0; DOF],
            force_lower: [20.0; 6],
            force_upper: [20.0; 6],
            load: Default::default(),
            ee_t_k: identity(),
            ne_t_ee: identity(),
            hand,
            sent_ns: 0,
            round_trips: Vec::new(),
            counters: ServeCounters {
                lowest_success_rate: 1.0,
                ..ServeCounters::default()
            },
            datagram: [0; 2 * STATE_SIZE],
        })
    }

    /// What it counted so far.
    pub fn counters(&self) -> ServeCounters {
        self.counters
    }

    /// Keeps the round trip (a state sent to its command received, ns) of the next
    /// `capacity` answered states; the room is taken now, so the cycle never allocates.
    pub fn record_round_trips(&mut self, capacity: usize) {
        self.round_trips = Vec::with_capacity(capacity);
    }

    /// The round trips kept so far, taken out.
    pub fn take_round_trips(&mut self) -> Vec<u64> {
        let capacity = self.round_trips.capacity();
        std::mem::replace(&mut self.round_trips, Vec::with_capacity(capacity))
    }

    /// The robot's mode now.
    pub fn mode(&self) -> RobotMode {
        self.mode
    }

    /// One cycle: the plant's next state (its `read_state` blocks to it), the command
    /// channel, the state to the client, its command back within the window.
    pub fn cycle(&mut self) -> Result<(), ServeError> {
        let state = self.plant.read_state()?;
        let window_end = monotonic_now_ns() + self.cfg.command_window_ns;
        self.id += 1;
        self.last = state;
        if self.hold_q.is_none() {
            self.hold_q = Some(state.q);
        }
        self.service_tcp();
        if self.motion.is_some() {
            self.check_joint_limits();
        }
        if self.motion.is_none() {
            let tau = self.hold_torque();
            self.plant.write_torque(&tau)?;
        }
        self.send_state();
        self.answered = false;
        self.receive_commands(window_end);
        if self.motion.is_some() {
            self.counters.motion_states += 1;
            self.on_time = (self.on_time << 1) | u128::from(self.answered);
            if self.answered {
                self.counters.answered += 1;
                self.lost_in_a_row = 0;
            } else {
                self.lost_in_a_row += 1;
                if self.lost_in_a_row >= self.cfg.lost_command_limit {
                    self.reflex(error::COMMUNICATION_CONSTRAINTS_VIOLATION);
                }
            }
        }
        if let Some(hand) = &mut self.hand {
            hand.cycle(CYCLE_NS);
        }
        Ok(())
    }

    /// Stops serving: a motion running is aborted (its `Move` answered so), the session ends;
    /// what was counted.
    pub fn finish(&mut self) -> ServeCounters {
        // The robot's own stop: the motion is aborted, not ended by a reflex.
        self.end_motion(status::moves::ABORTED);
        self.end_session("the server stops");
        self.counters
    }

    fn hold_torque(&self) -> [f64; DOF] {
        let hold = self.hold_q.unwrap_or(self.last.q);
        let mut tau = [0.0; DOF];
        for i in 0..DOF {
            let t = HOLD_STIFFNESS[i] * (hold[i] - self.last.q[i]) - HOLD_DAMPING[i] * self.last.dq[i];
            tau[i] = t.clamp(-self.cfg.limits.tau_max[i], self.cfg.limits.tau_max[i]);
        }
        tau
    }

    fn reflex(&mut self, which: usize) {
        self.errors[which] = true;
        self.reflex_reason = self.errors;
        self.mode = RobotMode::Reflex;
        self.counters.reflexes += 1;
        tracing::warn!("reflex: {}", ERROR_NAMES[which]);
        if let Some(m) = self.motion.take() {
            self.respond(
                Response::Status(Command::Move, status::moves::REFLEX_ABORTED),
                m.command_id,
            );
        }
        self.hold_q = Some(self.last.q);
        self.tau_d = [0.0; DOF];
    }

    fn end_motion(&mut self, answer: u8) {
        if let Some(m) = self.motion.take() {
            self.respond(Response::Status(Command::Move, answer), m.command_id);
        }
        if self.mode == RobotMode::Move {
            self.mode = RobotMode::Idle;
        }
        self.hold_q = Some(self.last.q);
        self.tau_d = [0.0; DOF];
    }

    fn check_joint_limits(&mut self) {
        let l = &self.cfg.limits;
        let q = self.last.q;
        let dq = self.last.dq;
        if (0..DOF).any(|i| q[i] < l.q_min[i] || q[i] > l.q_max[i]) {
            self.reflex(error::JOINT_POSITION_LIMITS_VIOLATION);
        } else if (0..DOF).any(|i| dq[i].abs() > l.dq_max[i]) {
            self.reflex(error::JOINT_VELOCITY_VIOLATION);
        }
    }

    fn respond(&mut self, response: Response, command_id: u32) {
        if let Some(s) = &mut self.session {
            let bytes = response.encode(command_id);
            // A small message on a local socket; a client that cannot take it has gone.
            s.stream.set_nonblocking(false).ok();
            if s.stream.write_all(&bytes).is_err() {
                s.closing = true;
            }
            s.stream.set_nonblocking(true).ok();
        }
    }

    fn end_session(&mut self, why: &str) {
        if let Some(s) = self.session.take() {
            tracing::info!(peer = %s.peer, "session ends: {why}");
            if self.motion.is_some() {
                // The client is gone mid-motion: its commands stop, as on the real robot.
                self.reflex(error::COMMUNICATION_CONSTRAINTS_VIOLATION);
            }
        }
    }

    fn service_tcp(&mut self) {
        if self.session.is_none() {
            match self.listener.accept() {
                Ok((stream, peer)) => {
                    stream.set_nonblocking(true).ok();
                    stream.set_nodelay(true).ok();
                    self.session = Some(Session {
                        stream,
                        peer: peer.ip(),
                        udp: None,
                        inbox: Vec::with_capacity(MAX_MESSAGE),
                        closing: false,
                    });
                    tracing::info!(%peer, "client connected");
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => return,
                Err(e) => {
                    tracing::warn!("accept: {e}");
                    return;
                }
            }
        }
        let Some(s) = &mut self.session else { return };
        let mut buf = [0u8; MAX_MESSAGE];
        let mut gone = s.closing;
        loop {
            match s.stream.read(&mut buf) {
                Ok(0) => {
                    gone = true;
                    break;
                }
                Ok(n) => s.inbox.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(_) => {
                    gone = true;
                    break;
                }
            }
        }
        loop {
            let Some(s) = &mut self.session else { return };
            if s.inbox.len() < HEADER_SIZE {
                break;
            }
            let header = match Header::decode(&s.inbox[..HEADER_SIZE], "command header") {
                Ok(h) if (HEADER_SIZE..=MAX_MESSAGE).contains(&(h.size as usize)) => h,
                Ok(h) => {
                    tracing::warn!("a message of {} bytes: closing the session", h.size);
                    gone = true;
                    break;
                }
                Err(e) => {
                    tracing::warn!("{e}: closing the session");
                    gone = true;
                    break;
                }
            };
            let size = header.size as usize;
            if s.inbox.len() < size {
                break;
            }
            let message: Vec<u8> = s.inbox.drain(..size).collect();
            match Request::decode(&header, &message[HEADER_SIZE..]) {
                Ok(r) => self.handle(header.command_id, r),
                Err(e) => {
                    tracing::warn!("{e}: closing the session");
                    gone = true;
                    break;
                }
            }
        }
        if gone || self.session.as_ref().is_some_and(|s| s.closing) {
            self.end_session("the connection closed");
        }
    }

    fn handle(&mut self, id: u32, request: Request) {
        let connected = self.session.as_ref().is_some_and(|s| s.udp.is_some());
        let moving = self.motion.is_some();
        let setter = |ok: bool| {
            if moving {
                status::getter_setter::COMMAND_NOT_POSSIBLE_REJECTED
            } else if ok {
                status::getter_setter::SUCCESS
            } else {
                status::getter_setter::INVALID_ARGUMENT_REJECTED
            }
        };
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let command = request.command();
        if !connected && command != Command::Connect {
            // Every command's status 1 is "not possible" (rejected).
            self.respond(Response::with_status(command, 1), id);
            return;
        }
        let answer = match request {
            Request::Connect(c) => {
                let ok = c.version == self.cfg.protocol_version;
                self.respond(
                    Response::Connect(ConnectResponse {
                        status: if ok {
                            status::connect::SUCCESS
                        } else {
                            status::connect::INCOMPATIBLE_LIBRARY_VERSION
                        },
                        version: self.cfg.protocol_version,
                    }),
                    id,
                );
                if let Some(s) = &mut self.session {
                    if ok {
                        s.udp = Some(SocketAddr::new(s.peer, c.udp_port));
                        self.counters.sessions += 1;
                        tracing::info!(peer = %s.peer, udp = c.udp_port, "connected, protocol {}", c.version);
                    } else {
                        s.closing = true;
                        self.counters.refused += 1;
                        tracing::warn!(
                            "refused a client of protocol version {} (this robot speaks {})",
                            c.version,
                            self.cfg.protocol_version
                        );
                    }
                }
                return;
            }
            Request::Move(m) => {
                let answer = if self.mode != RobotMode::Idle || moving {
                    status::moves::COMMAND_NOT_POSSIBLE_REJECTED
                } else if m.controller_mode != MoveControllerMode::ExternalController {
                    tracing::warn!("a Move with the robot's own controller: this virtual Panda runs torques only");
                    status::moves::COMMAND_NOT_POSSIBLE_REJECTED
                } else if !finite(&m.maximum_path_deviation) || !finite(&m.maximum_goal_pose_deviation) {
                    status::moves::INVALID_ARGUMENT_REJECTED
                } else {
                    self.motion = Some(Motion {
                        command_id: id,
                        generator: m.motion_generator_mode,
                    });
                    self.mode = RobotMode::Move;
                    self.reflex_reason = [false; ERROR_COUNT];
                    self.on_time = 0;
                    self.motion_age = 0;
                    self.lost_in_a_row = 0;
                    self.tau_d = [0.0; DOF];
                    status::moves::MOTION_STARTED
                };
                Response::Status(Command::Move, answer)
            }
            Request::StopMove => {
                let answer = if moving {
                    self.end_motion(status::moves::ABORTED);
                    status::stop_move::SUCCESS
                } else if self.mode == RobotMode::Reflex {
                    status::stop_move::REFLEX_ABORTED
                } else {
                    status::stop_move::SUCCESS
                };
                Response::Status(command, answer)
            }
            Request::AutomaticErrorRecovery => {
                let answer = if moving {
                    status::recovery::COMMAND_NOT_POSSIBLE_REJECTED
                } else {
                    if self.mode == RobotMode::Reflex {
                        tracing::info!("recovered from: {}", crate::franka::protocol::error_names(&self.errors));
                    }
                    self.errors = [false; ERROR_COUNT];
                    self.mode = RobotMode::Idle;
                    self.hold_q = Some(self.last.q);
                    status::recovery::SUCCESS
                };
                Response::Status(command, answer)
            }
            Request::GetCartesianLimit(_) => {
                Response::CartesianLimit(crate::franka::protocol::CartesianLimitResponse {
                    status: status::getter_setter::SUCCESS,
                    ..Default::default()
                })
            }
            Request::SetCollisionBehavior(c) => {
                let all = [
                    &c.lower_torque_thresholds_acceleration[..],
                    &c.upper_torque_thresholds_acceleration,
                    &c.lower_torque_thresholds_nominal,
                    &c.upper_torque_thresholds_nominal,
                    &c.lower_force_thresholds_acceleration,
                    &c.upper_force_thresholds_acceleration,
                    &c.lower_force_thresholds_nominal,
                    &c.upper_force_thresholds_nominal,
                ];
                let ok = all.iter().all(|v| v.iter().all(|x| x.is_finite() && *x >= 0.0));
                let answer = setter(ok);
                if answer == status::getter_setter::SUCCESS {
                    self.collision_lower = c.lower_torque_thresholds_nominal;
                    self.collision_upper = c.upper_torque_thresholds_nominal;
                    self.force_lower = c.lower_force_thresholds_nominal;
                    self.force_upper = c.upper_force_thresholds_nominal;
                }
                Response::Status(command, answer)
            }
            Request::SetJointImpedance(k) => {
                let answer = setter(k.iter().all(|x| x.is_finite() && *x >= 0.0));
                if answer == status::getter_setter::SUCCESS {
                    self.joint_impedance = k;
                }
                Response::Status(command, answer)
            }
            Request::SetCartesianImpedance(k) => {
                Response::Status(command, setter(k.iter().all(|x| x.is_finite() && *x >= 0.0)))
            }
            Request::SetGuidingMode(_) | Request::SetFilters(_) => Response::Status(command, setter(true)),
            Request::SetEEToK(m) => {
                let answer = setter(finite(&m));
                if answer == status::getter_setter::SUCCESS {
                    self.ee_t_k = m;
                }
                Response::Status(command, answer)
            }
            Request::SetNEToEE(m) => {
                let answer = setter(finite(&m));
                if answer == status::getter_setter::SUCCESS {
                    self.ne_t_ee = m;
                }
                Response::Status(command, answer)
            }
            Request::SetLoad(l) => {
                let ok = l.m_load.is_finite()
                    && (0.0..=3.0).contains(&l.m_load)
                    && finite(&l.f_x_cload)
                    && finite(&l.i_load);
                let answer = setter(ok);
                if answer == status::getter_setter::SUCCESS {
                    self.load = l;
                }
                Response::Status(command, answer)
            }
            Request::LoadModelLibrary(_) => Response::Status(command, status::model_library::ERROR),
        };
        self.respond(answer, id);
    }

    fn state_message(&self) -> RobotState {
        let s = &self.last;
        let moving = self.motion.is_some();
        let mut r = RobotState {
            message_id: self.id,
            o_t_ee: s.o_t_ee,
            o_t_ee_d: s.o_t_ee,
            o_t_ee_c: s.o_t_ee,
            f_t_ee: multiply(&HAND_F_T_NE, &self.ne_t_ee),
            ee_t_k: self.ee_t_k,
            f_t_ne: HAND_F_T_NE,
            ne_t_ee: self.ne_t_ee,
            m_ee: 0.73,
            i_ee: [0.001, 0.0, 0.0, 0.0, 0.0025, 0.0, 0.0, 0.0, 0.0017],
            f_x_cee: [-0.01, 0.0, 0.03],
            m_load: self.load.m_load,
            i_load: self.load.i_load,
            f_x_cload: self.load.f_x_cload,
            elbow: [s.q[2], s.q[3].signum()],
            elbow_d: [s.q[2], s.q[3].signum()],
            elbow_c: [s.q[2], s.q[3].signum()],
            tau_j: s.tau_j,
            tau_j_d: self.tau_d,
            dtau_j: s.dtau_j,
            q: s.q,
            q_d: s.q,
            dq: s.dq,
            theta: s.q,
            dtheta: s.dq,
            tau_ext_hat_filtered: s.tau_ext_hat_filtered,
            o_f_ext_hat_k: s.o_f_ext_hat_k,
            o_ddp_o: [0.0, 0.0, -moca_model::model::STANDARD_GRAVITY],
            motion_generator_mode: match self.motion.map(|m| m.generator) {
                None => MotionGeneratorMode::Idle,
                Some(MoveMotionGeneratorMode::JointPosition) => MotionGeneratorMode::JointPosition,
                Some(MoveMotionGeneratorMode::JointVelocity) => MotionGeneratorMode::JointVelocity,
                Some(MoveMotionGeneratorMode::CartesianPosition) => MotionGeneratorMode::CartesianPosition,
                Some(MoveMotionGeneratorMode::CartesianVelocity) => MotionGeneratorMode::CartesianVelocity,
            },
            controller_mode: if moving {
                ControllerMode::ExternalController
            } else {
                ControllerMode::Other
            },
            errors: self.errors,
            reflex_reason: self.reflex_reason,
            robot_mode: self.mode,
            control_command_success_rate: f64::from((self.on_time & ((1u128 << 100) - 1)).count_ones()) / 100.0,
            ..RobotState::default()
        };
        // The wrench in the stiffness frame (EE_T_K taken as the end effector's): R^T f.
        for block in 0..2 {
            for row in 0..3 {
                let mut v = 0.0;
                for k in 0..3 {
                    v += s.o_t_ee[row * 4 + k] * s.o_f_ext_hat_k[block * 3 + k];
                }
                r.k_f_ext_hat_k[block * 3 + row] = v;
            }
        }
        for i in 0..DOF {
            let t = s.tau_ext_hat_filtered[i].abs();
            r.joint_contact[i] = f64::from(u8::from(t > self.collision_lower[i]));
            r.joint_collision[i] = f64::from(u8::from(t > self.collision_upper[i]));
        }
        for i in 0..6 {
            let f = s.o_f_ext_hat_k[i].abs();
            r.cartesian_contact[i] = f64::from(u8::from(f > self.force_lower[i]));
            r.cartesian_collision[i] = f64::from(u8::from(f > self.force_upper[i]));
        }
        r
    }

    fn send_state(&mut self) {
        let Some(to) = self.session.as_ref().and_then(|s| s.udp) else {
            return;
        };
        let state = self.state_message();
        if self.motion.is_some() {
            self.motion_age += 1;
            if self.motion_age > 100 {
                let rate = state.control_command_success_rate;
                let c = &mut self.counters;
                c.lowest_success_rate = c.lowest_success_rate.min(rate);
                c.success_rate_sum += rate;
                c.success_rate_samples += 1;
            }
        }
        let mut bytes = [0u8; STATE_SIZE];
        // Stamped before the send: the client may answer before the send returns.
        self.sent_ns = monotonic_now_ns();
        if state.encode(&mut bytes).is_ok() && self.udp.send_to(&bytes, to).is_ok() {
            self.counters.states += 1;
        }
    }

    /// Takes the commands that arrive until `until_ns`: the one answering this cycle's state
    /// is applied and ends the wait.
    fn receive_commands(&mut self, until_ns: u64) {
        let peer = self.session.as_ref().and_then(|s| s.udp).map(|a| a.ip());
        loop {
            loop {
                match self.udp.recv_from(&mut self.datagram) {
                    Ok((n, from)) => {
                        if Some(from.ip()) != peer || n != COMMAND_SIZE {
                            self.counters.malformed += 1;
                            continue;
                        }
                        let Ok(c) = RobotCommand::decode(&self.datagram[..n], "robot command") else {
                            self.counters.malformed += 1;
                            continue;
                        };
                        if c.message_id != self.id || self.motion.is_none() {
                            self.counters.late += 1;
                            continue;
                        }
                        if self.round_trips.len() < self.round_trips.capacity() {
                            self.round_trips.push(monotonic_now_ns() - self.sent_ns);
                        }
                        self.apply(&c);
                        self.answered = true;
                        return;
                    }
                    Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                    Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                    // An ICMP error from a client that has gone; its session ends on TCP.
                    Err(_) => break,
                }
            }
            let now = monotonic_now_ns();
            if now >= until_ns || !ppoll_readable(self.udp.as_raw_fd(), until_ns - now) {
                return;
            }
        }
    }

    fn apply(&mut self, c: &RobotCommand) {
        let l = &self.cfg.limits;
        let tau = c.tau_j_d;
        if !(0..DOF).all(|i| tau[i].is_finite() && tau[i].abs() <= l.tau_max[i]) {
            self.reflex(error::TAU_J_RANGE_VIOLATION);
            return;
        }
        // 1000 Nm/s over the 1 ms cycle, with room for the rounding of a client's limiter.
        let step = l.dtau_max * (CYCLE_NS as f64 * 1e-9) * (1.0 + 1e-6);
        if (0..DOF).any(|i| (tau[i] - self.tau_d[i]).abs() > step) {
            self.reflex(error::CONTROLLER_TORQUE_DISCONTINUITY);
            return;
        }
        self.tau_d = tau;
        if self.plant.write_torque(&tau).is_err() {
            self.reflex(error::TAU_J_RANGE_VIOLATION);
            return;
        }
        if c.motion.motion_generation_finished {
            self.end_motion(status::moves::SUCCESS);
        }
    }
}

/// The sim arm plant on its own clock: `read_state` sleeps to the next 1 ms deadline and steps
/// the plant, as the robot's own 1 kHz cycle does.
pub struct ClockedPlant {
    plant: crate::sim::arm::ArmPlant,
    pacer: moca_runtime::periodic::Pacer<moca_runtime::clock::MonotonicClock>,
}

impl ClockedPlant {
    /// `plant` paced from now.
    pub fn new(plant: crate::sim::arm::ArmPlant) -> Self {
        Self {
            plant,
            pacer: crate::sim::millisecond_pacer("virtual panda"),
        }
    }
}

impl Arm for ClockedPlant {
    fn read_state(&mut self) -> Result<ArmState, HalError> {
        let tick = self.pacer.next_cycle();
        self.plant.step(CYCLE_NS as f64 * 1e-9);
        let mut s = self.plant.state();
        s.header.stamp_ns = tick.wake_ns;
        Ok(s)
    }

    fn write_torque(&mut self, tau: &[f64; DOF]) -> Result<(), HalError> {
        self.plant.command(tau)
    }
}
