//! The devices of a node, on the backends the config chose: what each node's edge owns. A
//! device that cannot be opened is an error naming the device, its backend and why.

use crate::config::{Backend, MocaConfig};
use anyhow::{Context as _, Result};
use moca_hal::devices::{Arm, Base, Button, Gripper, Laser, StereoCamera};
use moca_hal::franka::client::{FrankaArm, FrankaConfig};
use moca_hal::replay::{ArmReplay, ArmReplayPacing, OpenPoseReplay};
use moca_hal::sim::backend::{SimArm, SimBase, SimButton, SimCamera, SimGripper, SimLaser};
use moca_hal::summit::ros2_base::{Ros2Base, Ros2BaseConfig};
use moca_runtime::clock::{Clock, MonotonicClock, VirtualClock};
use moca_runtime::port::Bus;

/// The clock the executor runs on, for the devices that keep time themselves (a replay).
#[derive(Debug, Clone)]
pub enum ExecutorClock {
    /// CLOCK_MONOTONIC: the processes, in real time.
    Monotonic,
    /// The lockstep's virtual clock: a device yields its data per cycle, never sleeping.
    Virtual(VirtualClock),
}

impl ExecutorClock {
    /// The time now on it (ns).
    pub fn now_ns(&self) -> u64 {
        match self {
            ExecutorClock::Monotonic => MonotonicClock.now_ns(),
            ExecutorClock::Virtual(c) => c.now_ns(),
        }
    }

    /// The clock, for a device to read.
    pub fn boxed(&self) -> Box<dyn Clock> {
        match self {
            ExecutorClock::Monotonic => Box::new(MonotonicClock),
            ExecutorClock::Virtual(c) => Box::new(c.clone()),
        }
    }

    fn replay(&self) -> (Box<dyn Clock>, ArmReplayPacing) {
        let pacing = match self {
            ExecutorClock::Monotonic => ArmReplayPacing::RealTime,
            ExecutorClock::Virtual(_) => ArmReplayPacing::PerRead,
        };
        (self.boxed(), pacing)
    }
}

/// What a node's devices are opened with.
pub struct Devices<'a, B: Bus> {
    /// The node's bus (the sim backends reach the world on it).
    pub bus: &'a B,
    /// The config: the backends, the replays, the calibration.
    pub config: &'a MocaConfig,
    /// The executor's clock.
    pub clock: ExecutorClock,
}

impl<B: Bus + 'static> Devices<'_, B> {
    fn opened<T>(name: &str, backend: Backend, r: Result<T>) -> Result<T> {
        r.with_context(|| format!("the {name} ({} backend) cannot be opened", backend.name()))
    }

    /// The arm.
    pub fn arm(&self) -> Result<Box<dyn Arm>> {
        let d = &self.config.devices;
        let r: Result<Box<dyn Arm>> = match d.arm {
            Backend::Sim => SimArm::open(self.bus, d.arm_timeout_ms * 1_000_000)
                .map(|a| Box::new(a) as Box<dyn Arm>)
                .map_err(Into::into),
            Backend::Replay => {
                let path = d
                    .replay
                    .arm
                    .as_deref()
                    .context("no recording given (devices.replay.arm)")?;
                let (clock, pacing) = self.clock.replay();
                ArmReplay::open(path, clock, pacing)
                    .map(|a| Box::new(a) as Box<dyn Arm>)
                    .map_err(Into::into)
            }
            Backend::Franka => {
                let f = &d.franka;
                if matches!(self.clock, ExecutorClock::Virtual(_)) {
                    anyhow::bail!(
                        "a Panda over FCI runs in real time: not in the lockstep (run moca sim without --lockstep)"
                    );
                }
                FrankaArm::open(FrankaConfig {
                    address: f.address,
                    timeout_ms: d.arm_timeout_ms,
                    recover: f.recover,
                    cutoff_hz: f.cutoff_hz,
                })
                .map(|a| Box::new(a) as Box<dyn Arm>)
                .map_err(Into::into)
            }
            other => Err(anyhow::anyhow!("the arm has no {} backend", other.name())),
        };
        Self::opened("arm", d.arm, r)
    }

    /// The hand.
    pub fn gripper(&self) -> Result<Box<dyn Gripper>> {
        let b = self.config.devices.gripper;
        Self::opened(
            "gripper",
            b,
            SimGripper::open(self.bus, self.clock.boxed())
                .map(|g| Box::new(g) as Box<dyn Gripper>)
                .map_err(Into::into),
        )
    }

    /// The button on the hand.
    pub fn button(&self) -> Result<Box<dyn Button>> {
        let b = self.config.devices.button;
        Self::opened(
            "button",
            b,
            SimButton::open(self.bus, self.clock.boxed())
                .map(|g| Box::new(g) as Box<dyn Button>)
                .map_err(Into::into),
        )
    }

    /// The base.
    pub fn base(&self) -> Result<Box<dyn Base>> {
        let d = &self.config.devices;
        let r: Result<Box<dyn Base>> = match d.base {
            Backend::Ros2 => {
                if matches!(self.clock, ExecutorClock::Virtual(_)) {
                    anyhow::bail!(
                        "a base over ROS 2 runs in real time: not in the lockstep (run moca sim without --lockstep)"
                    );
                }
                Ros2Base::open(
                    Ros2BaseConfig {
                        ros: d.ros2.graph(),
                        odometry_timeout_ms: d.ros2.odometry_timeout_ms,
                        ..Ros2BaseConfig::default()
                    },
                    self.clock.boxed(),
                )
                .map(|b| Box::new(b) as Box<dyn Base>)
                .map_err(Into::into)
            }
            Backend::Sim => SimBase::open(self.bus, self.clock.boxed())
                .map(|g| Box::new(g) as Box<dyn Base>)
                .map_err(Into::into),
            other => Err(anyhow::anyhow!("the base has no {} backend", other.name())),
        };
        Self::opened("base", d.base, r)
    }

    /// The laser.
    pub fn laser(&self) -> Result<Box<dyn Laser>> {
        let b = self.config.devices.laser;
        Self::opened(
            "laser",
            b,
            SimLaser::open(self.bus, self.clock.boxed())
                .map(|g| Box::new(g) as Box<dyn Laser>)
                .map_err(Into::into),
        )
    }

    /// The stereo camera with its detector.
    pub fn camera(&self) -> Result<Box<dyn StereoCamera>> {
        let d = &self.config.devices;
        let calibration = self.config.calibration;
        let r: Result<Box<dyn StereoCamera>> = match d.camera {
            Backend::Sim => SimCamera::open(self.bus, calibration)
                .map(|c| Box::new(c) as Box<dyn StereoCamera>)
                .map_err(Into::into),
            Backend::Replay => {
                let [left, right] = d
                    .replay
                    .camera
                    .as_ref()
                    .context("no directories given (devices.replay.camera)")?;
                let (clock, _) = self.clock.replay();
                OpenPoseReplay::new(calibration, left, right, d.replay.camera_rate_hz)
                    .map(|c| Box::new(c.on_clock(clock)) as Box<dyn StereoCamera>)
                    .map_err(Into::into)
            }
            other => Err(anyhow::anyhow!("the camera has no {} backend", other.name())),
        };
        Self::opened("camera", d.camera, r)
    }
}
