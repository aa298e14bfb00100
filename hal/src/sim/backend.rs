//! The sim backends of the robot's devices: each a client of the world node over the runtime's
//! bus (`crate::sim::link`), in the node that owns the device, so that a node drives the
//! simulated robot exactly as it drives the real one. On the in-memory bus of the lockstep
//! nothing blocks: the world has run first in the tick, and what it published is there.

use crate::devices::{Arm, Base, Button, GripState, Gripper, HalError, Laser, StereoCalibration, StereoCamera};
use crate::sim::link;
use moca_msgs::{ArmCommand, ArmState, BaseTwist, HandCommand, LaserScan, Odometry, SimHand, StereoFrame, ARM_DOF};
use moca_runtime::clock::Clock;
use moca_runtime::port::{Bus, Input, LatestRead, LatestWrite, QueueReceive, Wait};
use moca_runtime::topic::TopicError;

/// A wake-up of the arm's listener that found no new state (the state it announces was read
/// before the wait) is waited past this many times before the read gives up.
const SPURIOUS_WAKES: usize = 3;

/// The arm, simulated by the world: a new state every 1 ms, the torque answering it.
pub struct SimArm<B: Bus> {
    state: B::Reader<ArmState>,
    ready: B::Listener,
    torque: B::Writer<ArmCommand>,
    command: ArmCommand,
    timeout_ns: u64,
    last_stamp_ns: u64,
}

impl<B: Bus> SimArm<B> {
    /// The arm's backend on `bus`; a read waits up to `timeout_ns` for the next state.
    pub fn open(bus: &B, timeout_ns: u64) -> Result<Self, TopicError> {
        Ok(Self {
            state: bus.reader(&link::ARM_STATE)?,
            ready: bus.listener(&link::ARM_STATE_READY)?,
            torque: bus.writer(&link::ARM_TORQUE)?,
            command: ArmCommand::default(),
            timeout_ns,
            last_stamp_ns: 0,
        })
    }
}

impl<B: Bus> Arm for SimArm<B> {
    fn read_state(&mut self) -> Result<ArmState, HalError> {
        let fault = |e: TopicError| HalError::Fault {
            device: "sim arm",
            reason: format!("{e:#}"),
        };
        for _ in 0..=SPURIOUS_WAKES {
            if let Some(s) = self.state.read_new() {
                self.last_stamp_ns = s.header.stamp_ns;
                return Ok(*s);
            }
            if !self.ready.wait(self.timeout_ns).map_err(fault)? {
                break;
            }
        }
        Err(HalError::Timeout {
            device: "sim arm",
            waited_ms: self.timeout_ns / 1_000_000,
        })
    }

    fn write_torque(&mut self, tau: &[f64; ARM_DOF]) -> Result<(), HalError> {
        if !tau.iter().all(|t| t.is_finite()) {
            return Err(HalError::Fault {
                device: "sim arm",
                reason: "non-finite torque command".into(),
            });
        }
        self.command.tau = *tau;
        self.torque.publish(self.last_stamp_ns, &mut self.command);
        Ok(())
    }
}

/// The hand and its button, simulated by the world.
pub struct SimGripper<B: Bus> {
    hand: B::Reader<SimHand>,
    clock: Box<dyn Clock>,
    command: B::Writer<HandCommand>,
    stamp_ns: u64,
}

impl<B: Bus> SimGripper<B> {
    /// The hand's backend on `bus`, judging the world's messages by `clock`.
    pub fn open(bus: &B, clock: Box<dyn Clock>) -> Result<Self, TopicError> {
        Ok(Self {
            hand: bus.reader(&link::HAND)?,
            clock,
            command: bus.writer(&link::HAND_COMMAND)?,
            stamp_ns: 0,
        })
    }

    fn ask(&mut self, close: bool) -> Result<(), HalError> {
        let mut m = HandCommand {
            close: u32::from(close),
            ..HandCommand::default()
        };
        self.command.publish(self.stamp_ns, &mut m);
        Ok(())
    }
}

/// The newest of the world's hand messages at `now_ns`, if it is fresh.
fn hand_state<R: LatestRead<SimHand>>(hand: &mut R, now_ns: u64, device: &'static str) -> Result<SimHand, HalError> {
    match hand.read(now_ns) {
        Input::Fresh(s) => Ok(s.msg),
        Input::Stale(s) => Err(HalError::Stale {
            device,
            age_ms: s.age_ns / 1_000_000,
        }),
        Input::NeverWritten => Err(HalError::NoData { device }),
    }
}

impl<B: Bus> Gripper for SimGripper<B> {
    fn close(&mut self) -> Result<(), HalError> {
        self.ask(true)
    }

    fn open(&mut self) -> Result<(), HalError> {
        self.ask(false)
    }

    fn state(&mut self) -> Result<GripState, HalError> {
        let m = hand_state(&mut self.hand, self.clock.now_ns(), "sim gripper")?;
        self.stamp_ns = m.header.stamp_ns;
        GripState::from_code(m.gripper).ok_or_else(|| HalError::Fault {
            device: "sim gripper",
            reason: format!("unknown gripper state {}", m.gripper),
        })
    }
}

/// The button on the hand, simulated by the world.
pub struct SimButton<B: Bus> {
    hand: B::Reader<SimHand>,
    clock: Box<dyn Clock>,
}

impl<B: Bus> SimButton<B> {
    /// The button's backend on `bus`, judging the world's messages by `clock`.
    pub fn open(bus: &B, clock: Box<dyn Clock>) -> Result<Self, TopicError> {
        Ok(Self {
            hand: bus.reader(&link::HAND)?,
            clock,
        })
    }
}

impl<B: Bus> Button for SimButton<B> {
    fn pressed(&mut self) -> Result<bool, HalError> {
        hand_state(&mut self.hand, self.clock.now_ns(), "sim button").map(|m| m.button != 0)
    }
}

/// The base, simulated by the world.
pub struct SimBase<B: Bus> {
    odometry: B::Reader<Odometry>,
    clock: Box<dyn Clock>,
    twist: B::Writer<BaseTwist>,
    command: BaseTwist,
    stamp_ns: u64,
}

impl<B: Bus> SimBase<B> {
    /// The base's backend on `bus`, judging the world's messages by `clock`.
    pub fn open(bus: &B, clock: Box<dyn Clock>) -> Result<Self, TopicError> {
        Ok(Self {
            odometry: bus.reader(&link::ODOMETRY)?,
            clock,
            twist: bus.writer(&link::BASE_TWIST)?,
            command: BaseTwist::default(),
            stamp_ns: 0,
        })
    }
}

impl<B: Bus> Base for SimBase<B> {
    fn write_twist(&mut self, twist: &[f64; 3]) -> Result<(), HalError> {
        if !twist.iter().all(|v| v.is_finite()) {
            return Err(HalError::Fault {
                device: "sim base",
                reason: "non-finite velocity command".into(),
            });
        }
        self.command.twist = *twist;
        self.twist.publish(self.stamp_ns, &mut self.command);
        Ok(())
    }

    fn read_odometry(&mut self) -> Result<Option<Odometry>, HalError> {
        // Odometry the world stopped sending is no odometry.
        let odometry = self.odometry.read(self.clock.now_ns()).fresh().map(|s| s.msg);
        if let Some(o) = &odometry {
            self.stamp_ns = o.header.stamp_ns;
        }
        Ok(odometry)
    }
}

/// The laser, simulated by the world.
pub struct SimLaser<B: Bus> {
    scan: B::Reader<LaserScan>,
    clock: Box<dyn Clock>,
}

impl<B: Bus> SimLaser<B> {
    /// The laser's backend on `bus`, judging the world's messages by `clock`.
    pub fn open(bus: &B, clock: Box<dyn Clock>) -> Result<Self, TopicError> {
        Ok(Self {
            scan: bus.reader(&link::SCAN)?,
            clock,
        })
    }
}

impl<B: Bus> Laser for SimLaser<B> {
    /// A new scan, if the world made one that is still fresh.
    fn read_scan(&mut self, out: &mut LaserScan) -> Result<bool, HalError> {
        match self.scan.read_ref(self.clock.now_ns()) {
            Input::Fresh(s) if s.is_new => {
                *out = *s.msg;
                Ok(true)
            }
            _ => Ok(false),
        }
    }
}

/// The stereo camera and its detector, simulated by the world.
pub struct SimCamera<B: Bus> {
    frames: B::Receiver<StereoFrame>,
    calibration: StereoCalibration,
}

impl<B: Bus> SimCamera<B> {
    /// The camera's backend on `bus`, calibrated as `calibration` says (the same file the
    /// world's camera images with).
    pub fn open(bus: &B, calibration: StereoCalibration) -> Result<Self, TopicError> {
        Ok(Self {
            frames: bus.receiver(&link::STEREO)?,
            calibration,
        })
    }

    /// Frames the world sent that this backend missed (it fell more than a queue behind).
    pub fn lost(&self) -> u64 {
        self.frames.lost()
    }
}

impl<B: Bus> StereoCamera for SimCamera<B> {
    fn calibration(&self) -> StereoCalibration {
        self.calibration
    }

    fn read_frame(&mut self, out: &mut StereoFrame) -> Result<bool, HalError> {
        match self.frames.receive() {
            Ok(Some(f)) => {
                *out = f;
                Ok(true)
            }
            Ok(None) => Ok(false),
            Err(e) => Err(HalError::Fault {
                device: "sim camera",
                reason: format!("{e:#}"),
            }),
        }
    }
}
