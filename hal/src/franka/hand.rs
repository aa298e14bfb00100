//! The virtual Franka Hand beside the virtual Panda: TCP port 1338, its state over UDP every
//! 10 ms. Its fingers move at the commanded speed between 0 and 8 cm; a grasp closes until it
//! meets the object (when one is between the fingers) and succeeds when the object's width
//! lies within the grasp's tolerances (libfranka's rule), and is answered when the fingers
//! stop, as the hand answers.

use crate::franka::protocol::gripper::{self, status, Command, GripperState, Header, Request, HEADER_SIZE};
use crate::franka::server::ServeError;
use crate::franka::wire::Wire;
use std::io::{ErrorKind, Read, Write};
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpListener, TcpStream, UdpSocket};

/// The hand's widest opening (m).
pub const MAX_WIDTH: f64 = 0.08;
/// Its state goes out every this many cycles.
const STATE_EVERY: u64 = 10;
/// The speed of homing (m/s).
const HOMING_SPEED: f64 = 0.05;

/// What the fingers are doing, and the request they answer when they stop.
#[derive(Debug, Clone, Copy)]
enum Job {
    Moving { target: f64, speed: f64 },
    Grasping { request: gripper::GraspRequest },
}

/// The hand.
pub struct VirtualHand {
    listener: TcpListener,
    udp: UdpSocket,
    stream: Option<(TcpStream, IpAddr, Vec<u8>)>,
    to: Option<SocketAddr>,
    object: Option<f64>,
    width: f64,
    grasped: bool,
    job: Option<(Job, Command, u32)>,
    cycles: u64,
}

impl VirtualHand {
    /// The hand on `address`, with an object of width `object` between its fingers.
    pub fn bind(address: Ipv4Addr, object: Option<f64>) -> Result<Self, ServeError> {
        let tcp = SocketAddr::new(IpAddr::V4(address), gripper::COMMAND_PORT);
        let err = |address| move |source| ServeError::Bind { address, source };
        let listener = TcpListener::bind(tcp).map_err(err(tcp))?;
        listener.set_nonblocking(true).map_err(err(tcp))?;
        let udp_addr = SocketAddr::new(IpAddr::V4(address), 0);
        let udp = UdpSocket::bind(udp_addr).map_err(err(udp_addr))?;
        Ok(Self {
            listener,
            udp,
            stream: None,
            to: None,
            object,
            width: MAX_WIDTH,
            grasped: false,
            job: None,
            cycles: 0,
        })
    }

    /// The fingers' opening (m).
    pub fn width(&self) -> f64 {
        self.width
    }

    fn respond(&mut self, command: Command, id: u32, status: u16) {
        if let Some((s, _, _)) = &mut self.stream {
            s.set_nonblocking(false).ok();
            if s.write_all(&gripper::encode_response(command, id, status)).is_err() {
                self.stream = None;
                self.to = None;
                return;
            }
            s.set_nonblocking(true).ok();
        }
    }

    /// One cycle of `dt_ns`: the command channel, the fingers, the state.
    pub fn cycle(&mut self, dt_ns: u64) {
        self.cycles += 1;
        self.service();
        self.move_fingers(dt_ns as f64 * 1e-9);
        if self.cycles.is_multiple_of(STATE_EVERY) {
            if let Some(to) = self.to {
                let state = GripperState {
                    message_id: (self.cycles & u64::from(u32::MAX)) as u32,
                    width: self.width,
                    max_width: MAX_WIDTH,
                    is_grasped: self.grasped,
                    temperature: 30,
                };
                let mut bytes = [0u8; GripperState::SIZE];
                if state.encode(&mut bytes).is_ok() {
                    let _ = self.udp.send_to(&bytes, to);
                }
            }
        }
    }

    fn move_fingers(&mut self, dt: f64) {
        let Some((job, command, id)) = self.job else { return };
        let (target, speed) = match job {
            Job::Moving { target, speed } => (target, speed),
            Job::Grasping { request } => (request.width.min(self.width), request.speed),
        };
        // Closing, the fingers stop on the object.
        let floor = self.object.filter(|o| *o <= self.width + 1e-12).unwrap_or(0.0);
        let goal = target.max(floor);
        let step = speed * dt;
        let blocked = target < floor;
        if (goal - self.width).abs() <= step {
            self.width = goal;
            let answer = match job {
                Job::Moving { .. } if blocked => status::UNSUCCESSFUL,
                Job::Moving { .. } => status::SUCCESS,
                Job::Grasping { request } => {
                    let on_object = self.object.is_some_and(|o| (o - self.width).abs() < 1e-9);
                    let held = on_object
                        && (request.width - request.epsilon_inner..=request.width + request.epsilon_outer)
                            .contains(&self.width);
                    self.grasped = held;
                    if held {
                        status::SUCCESS
                    } else {
                        status::UNSUCCESSFUL
                    }
                }
            };
            self.job = None;
            self.respond(command, id, answer);
        } else {
            self.width += step * (goal - self.width).signum();
        }
    }

    fn service(&mut self) {
        if self.stream.is_none() {
            if let Ok((s, peer)) = self.listener.accept() {
                s.set_nonblocking(true).ok();
                s.set_nodelay(true).ok();
                self.stream = Some((s, peer.ip(), Vec::new()));
            }
        }
        let Some((s, peer, inbox)) = &mut self.stream else {
            return;
        };
        let peer = *peer;
        let mut buf = [0u8; 512];
        let mut gone = false;
        loop {
            match s.read(&mut buf) {
                Ok(0) => {
                    gone = true;
                    break;
                }
                Ok(n) => inbox.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(_) => {
                    gone = true;
                    break;
                }
            }
        }
        let mut requests = Vec::new();
        while inbox.len() >= HEADER_SIZE {
            let Ok(h) = Header::decode(&inbox[..HEADER_SIZE], "hand header") else {
                gone = true;
                break;
            };
            let size = h.size as usize;
            if !(HEADER_SIZE..=512).contains(&size) {
                gone = true;
                break;
            }
            if inbox.len() < size {
                break;
            }
            let m: Vec<u8> = inbox.drain(..size).collect();
            match Request::decode(&h, &m[HEADER_SIZE..]) {
                Ok(r) => requests.push((h.command_id, r)),
                Err(_) => {
                    gone = true;
                    break;
                }
            }
        }
        for (id, r) in requests {
            self.handle(peer, id, r);
        }
        if gone {
            self.stream = None;
            self.to = None;
            self.job = None;
        }
    }

    fn handle(&mut self, peer: IpAddr, id: u32, request: Request) {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite() && *x >= 0.0);
        // A new motion preempts the one running: that one is answered aborted.
        let start = |hand: &mut Self, job: Job, command: Command| {
            if let Some((_, c, old)) = hand.job.take() {
                hand.respond(c, old, status::ABORTED);
            }
            hand.grasped = false;
            hand.job = Some((job, command, id));
        };
        match request {
            Request::Connect { version, udp_port } => {
                let ok = version == gripper::VERSION;
                self.respond(
                    Command::Connect,
                    id,
                    if ok {
                        status::SUCCESS
                    } else {
                        status::INCOMPATIBLE_LIBRARY_VERSION
                    },
                );
                if ok {
                    self.to = Some(SocketAddr::new(peer, udp_port));
                } else {
                    self.stream = None;
                }
            }
            Request::Homing => start(
                self,
                Job::Moving {
                    target: MAX_WIDTH,
                    speed: HOMING_SPEED,
                },
                Command::Homing,
            ),
            Request::Move(m) if finite(&[m.width, m.speed]) && m.width <= MAX_WIDTH && m.speed > 0.0 => start(
                self,
                Job::Moving {
                    target: m.width,
                    speed: m.speed,
                },
                Command::Move,
            ),
            Request::Grasp(g)
                if finite(&[g.width, g.speed, g.force, g.epsilon_inner, g.epsilon_outer])
                    && g.width <= MAX_WIDTH
                    && g.speed > 0.0 =>
            {
                start(self, Job::Grasping { request: g }, Command::Grasp)
            }
            Request::Move(_) | Request::Grasp(_) => self.respond(request.command(), id, status::FAIL),
            Request::Stop => {
                if let Some((_, c, old)) = self.job.take() {
                    self.respond(c, old, status::ABORTED);
                }
                self.respond(Command::Stop, id, status::SUCCESS);
            }
        }
    }
}
