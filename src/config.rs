//! The configs of the `moca` binary: `config/moca.toml` (every node's parameters, read into
//! the tasks' own config structs; the robot's sensors' calibration and mounts; which backend
//! each device runs on; where the loops run) and `moca up`'s process list.

use anyhow::{bail, Context as _, Result};
use moca_hal::calibration::{mounted, CameraMount};
use moca_hal::devices::StereoCalibration;
use moca_runtime::supervisor::{self, ProcessSpec};
use moca_tasks::control::admittance::BaseControlConfig;
use moca_tasks::control::arm::ArmControlConfig;
use moca_tasks::followme::FollowMeConfig;
use moca_tasks::localization::LocalizationConfig;
use moca_tasks::planning::task::PlanningConfig;
use moca_tasks::vision::VisionConfig;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// `moca up`'s config file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UpConfig {
    /// Instance name: the first segment of every service name.
    #[serde(default = "default_instance")]
    pub instance: String,
    /// Milliseconds processes get to stop after SIGINT/SIGTERM before SIGKILL.
    #[serde(default = "default_grace_ms")]
    pub grace_ms: u64,
    /// The processes, started in this order.
    #[serde(default)]
    pub process: Vec<ProcessSpec>,
}

fn default_instance() -> String {
    "default".to_owned()
}

fn default_grace_ms() -> u64 {
    3000
}

impl UpConfig {
    /// Reads and validates `path`; errors name the file and the offending key.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read config {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("config {}", path.display()))
    }

    /// Parses and validates a config text.
    pub fn parse(text: &str) -> Result<Self> {
        let cfg: UpConfig = toml::from_str(text)?;
        supervisor::validate(&cfg.process)?;
        if cfg.grace_ms == 0 {
            bail!("grace_ms = 0: processes need time to stop cleanly (e.g. 3000)");
        }
        Ok(cfg)
    }
}

/// The stereo camera on the robot (`[camera]`): each view's ROS `camera_info` file (relative
/// to the config file's directory) and where the left camera is mounted on the base.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// The left view's `camera_info` YAML.
    pub left: PathBuf,
    /// The right view's `camera_info` YAML.
    pub right: PathBuf,
    /// The left camera's optical centre in the base frame (m).
    pub mount_xyz: [f64; 3],
    /// Roll, pitch, yaw of its viewing direction from the base's x axis (rad).
    pub mount_rpy: [f64; 3],
}

/// The laser on the robot (`[laser]`).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaserConfig {
    /// Position (x, y) and yaw of the laser in the base frame.
    pub mount: [f64; 3],
}

/// A device's backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Backend {
    /// A client of the world node, which simulates the robot and the people.
    Sim,
    /// A recording played back (`[devices.replay]` names it).
    Replay,
    /// The Panda over its FCI (`[devices.franka]` says where).
    Franka,
    /// The Summit's driver over ROS 2 (`[devices.ros2]` says where).
    Ros2,
}

impl Backend {
    /// The backend of a name (`sim`, `replay`).
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "sim" => Some(Backend::Sim),
            "replay" => Some(Backend::Replay),
            "franka" => Some(Backend::Franka),
            "ros2" => Some(Backend::Ros2),
            _ => None,
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Sim => "sim",
            Backend::Replay => "replay",
            Backend::Franka => "franka",
            Backend::Ros2 => "ros2",
        }
    }
}

/// Which backend each device runs on (`[devices]`), and what the replays play.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DevicesConfig {
    /// The Panda (the arm node's): `sim`, `replay` or `franka`.
    pub arm: Backend,
    /// The hand (the arm node's): `sim`.
    pub gripper: Backend,
    /// The Summit (the base node's): `sim` or `ros2`.
    pub base: Backend,
    /// The laser (the base node's): `sim`.
    pub laser: Backend,
    /// The stereo camera and its detector (the vision node's): `sim` or `replay`.
    pub camera: Backend,
    /// The button on the hand (the follow-me node's): `sim`.
    pub button: Backend,
    /// The arm waits this long for a state before its read times out (ms).
    pub arm_timeout_ms: u64,
    /// What the replay backends play.
    pub replay: ReplayConfig,
    /// Where the `franka` arm is, and how it is driven.
    pub franka: FrankaDeviceConfig,
    /// Where the `ros2` base's driver is.
    pub ros2: Ros2DeviceConfig,
}

/// The `ros2` base backend (`[devices.ros2]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2DeviceConfig {
    /// `ROS_DOMAIN_ID` (0..=232, ROS 2's range).
    pub domain_id: i32,
    /// The driver's velocity topic.
    pub cmd_vel: String,
    /// The driver's odometry topic.
    pub odom: String,
    /// The network interface DDS runs on (none: the transport's choice).
    pub interface: Option<String>,
    /// Odometry older than this is stale: the base commands zero (ms).
    pub odometry_timeout_ms: u64,
    /// `moca sim` serves the sim world's base behind the driver's topics itself (`moca ros2
    /// base-sim --world`); off, the driver is the robot's, or one started by hand.
    pub simulate: bool,
}

impl Default for Ros2DeviceConfig {
    fn default() -> Self {
        let r = moca_hal::summit::dds::Ros2Config::default();
        Self {
            domain_id: r.domain_id,
            cmd_vel: r.cmd_vel,
            odom: r.odom,
            interface: None,
            odometry_timeout_ms: 100,
            simulate: true,
        }
    }
}

impl Ros2DeviceConfig {
    /// The graph it names.
    pub fn graph(&self) -> moca_hal::summit::dds::Ros2Config {
        moca_hal::summit::dds::Ros2Config {
            domain_id: self.domain_id,
            cmd_vel: self.cmd_vel.clone(),
            odom: self.odom.clone(),
            interface: self.interface.clone(),
        }
    }
}

/// The `franka` arm backend (`[devices.franka]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrankaDeviceConfig {
    /// The robot's address (its FCI's TCP port is 1337).
    pub address: std::net::IpAddr,
    /// `moca sim` serves the sim world's arm on `address` itself (`moca fci serve --world`), so
    /// the experiment runs through the protocol; off, the arm at `address` is a real Panda or a
    /// server started by hand.
    pub simulate: bool,
    /// After a reflex, recover and start the torque motion again instead of failing the arm.
    pub recover: bool,
    /// The commands' low-pass cutoff (Hz; libfranka's default 100, 1000 turns it off).
    pub cutoff_hz: f64,
}

impl Default for FrankaDeviceConfig {
    fn default() -> Self {
        Self {
            address: std::net::IpAddr::V4(std::net::Ipv4Addr::new(127, 0, 0, 1)),
            simulate: true,
            recover: false,
            cutoff_hz: 100.0,
        }
    }
}

/// What the replay backends play (`[devices.replay]`; paths relative to the config file's
/// directory, or as given on the command line).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplayConfig {
    /// The arm's joint-state stream (CSV: `t`, `q1`..`q7`, `dq1`..`dq7`, optionally
    /// `tau_ext1`..`tau_ext7`).
    pub arm: Option<PathBuf>,
    /// The camera's OpenPose `--write_json` directories, left and right.
    pub camera: Option<[PathBuf; 2]>,
    /// The camera replay's frame rate (Hz).
    pub camera_rate_hz: f64,
}

impl Default for ReplayConfig {
    /// No recordings; the camera's frames at the rc_visard's 25 Hz.
    fn default() -> Self {
        Self {
            arm: None,
            camera: None,
            camera_rate_hz: 25.0,
        }
    }
}

impl Default for DevicesConfig {
    fn default() -> Self {
        Self {
            arm: Backend::Sim,
            gripper: Backend::Sim,
            base: Backend::Sim,
            laser: Backend::Sim,
            camera: Backend::Sim,
            button: Backend::Sim,
            arm_timeout_ms: 100,
            replay: ReplayConfig::default(),
            franka: FrankaDeviceConfig::default(),
            ros2: Ros2DeviceConfig::default(),
        }
    }
}

/// The devices, by their name in `[devices]`.
pub const DEVICES: [&str; 6] = ["arm", "gripper", "base", "laser", "camera", "button"];

impl DevicesConfig {
    /// The backend of device `name`.
    pub fn backend(&self, name: &str) -> Option<Backend> {
        Some(match name {
            "arm" => self.arm,
            "gripper" => self.gripper,
            "base" => self.base,
            "laser" => self.laser,
            "camera" => self.camera,
            "button" => self.button,
            _ => return None,
        })
    }

    /// Sets device `name`'s backend.
    pub fn set(&mut self, name: &str, backend: Backend) -> Result<()> {
        let slot = match name {
            "arm" => &mut self.arm,
            "gripper" => &mut self.gripper,
            "base" => &mut self.base,
            "laser" => &mut self.laser,
            "camera" => &mut self.camera,
            "button" => &mut self.button,
            _ => bail!("no device `{name}`: the devices are {}", DEVICES.join(", ")),
        };
        *slot = backend;
        Ok(())
    }

    /// Applies `arm=replay,base=sim`-style settings.
    pub fn apply(&mut self, settings: &str) -> Result<()> {
        for item in settings.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (device, backend) = item
                .split_once('=')
                .with_context(|| format!("--devices `{item}`: give device=backend, e.g. arm=replay"))?;
            let b = Backend::parse(backend.trim())
                .with_context(|| format!("--devices `{item}`: no backend `{backend}` (sim, replay, franka, ros2)"))?;
            self.set(device.trim(), b)?;
        }
        self.validate()
    }

    /// Every device is on a backend it has, and every replay has its recording.
    pub fn validate(&self) -> Result<()> {
        for name in DEVICES {
            let backend = self.backend(name).expect("a listed device");
            let has = match name {
                "arm" => &[Backend::Sim, Backend::Replay, Backend::Franka][..],
                "camera" => &[Backend::Sim, Backend::Replay][..],
                "base" => &[Backend::Sim, Backend::Ros2][..],
                _ => &[Backend::Sim][..],
            };
            if !has.contains(&backend) {
                bail!(
                    "devices.{name} = \"{}\": the {name} has no such backend (it has: {})",
                    backend.name(),
                    has.iter().map(|b| b.name()).collect::<Vec<_>>().join(", ")
                );
            }
        }
        if self.arm == Backend::Replay && self.replay.arm.is_none() {
            bail!("devices.arm = \"replay\" needs the recording to play: devices.replay.arm (or --arm-replay FILE)");
        }
        if self.camera == Backend::Replay && self.replay.camera.is_none() {
            bail!("devices.camera = \"replay\" needs the OpenPose directories: devices.replay.camera = [LEFT, RIGHT]");
        }
        let rate = self.replay.camera_rate_hz;
        if !(rate.is_finite() && rate > 0.0) {
            bail!("devices.replay.camera_rate_hz = {rate}: must be a finite number of Hz > 0");
        }
        let cutoff = self.franka.cutoff_hz;
        if !(cutoff.is_finite() && cutoff > 0.0) {
            bail!("devices.franka.cutoff_hz = {cutoff}: must be a finite number of Hz > 0 (1000 turns the filter off)");
        }
        if self.arm == Backend::Franka && self.franka.simulate && !self.franka.address.is_loopback() {
            bail!(
                "devices.franka.address = {}: a simulated Panda (devices.franka.simulate) is served on loopback only (127.0.0.0/8)",
                self.franka.address
            );
        }
        let r = &self.ros2;
        if !(0..=232).contains(&r.domain_id) {
            bail!("devices.ros2.domain_id = {}: ROS 2's domains are 0..=232", r.domain_id);
        }
        for (key, topic) in [("cmd_vel", &r.cmd_vel), ("odom", &r.odom)] {
            let ok = !topic.is_empty()
                && topic
                    .trim_start_matches('/')
                    .split('/')
                    .all(|t| !t.is_empty() && t.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'));
            if !ok {
                bail!("devices.ros2.{key} = {topic:?}: not a ROS topic name (letters, digits, _ and /)");
            }
        }
        if !(1..=10_000).contains(&r.odometry_timeout_ms) {
            bail!(
                "devices.ros2.odometry_timeout_ms = {}: must be in 1..=10000",
                r.odometry_timeout_ms
            );
        }
        if !(1..=10_000).contains(&self.arm_timeout_ms) {
            bail!("devices.arm_timeout_ms = {}: must be in 1..=10000", self.arm_timeout_ms);
        }
        Ok(())
    }

    /// Whether any device runs on the sim world (then the world node runs too).
    pub fn any_sim(&self) -> bool {
        DEVICES.iter().any(|d| self.backend(d) == Some(Backend::Sim))
            || self.simulated_franka()
            || self.simulated_ros2()
    }

    /// The base is a `ros2` one that `moca sim` serves on the sim world's base.
    pub fn simulated_ros2(&self) -> bool {
        self.base == Backend::Ros2 && self.ros2.simulate
    }

    /// The world's base plant is driven (by the sim base backend, or a simulated driver on it).
    pub fn world_drives_base(&self) -> bool {
        self.base == Backend::Sim || self.simulated_ros2()
    }

    /// The arm is a `franka` one that `moca sim` serves on the sim world's arm.
    pub fn simulated_franka(&self) -> bool {
        self.arm == Backend::Franka && self.franka.simulate
    }

    /// The world's arm plant is driven (by the sim arm backend, or a virtual Panda on it).
    pub fn world_drives_arm(&self) -> bool {
        self.arm == Backend::Sim || self.simulated_franka()
    }
}

/// Where one node's loop runs in `moca sim`'s processes (where permitted).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Placement {
    /// SCHED_FIFO priority 1..=99.
    pub priority: u8,
    /// The CPU it is pinned to.
    pub cpu: usize,
}

/// The real-time placement of the loops in `moca sim`'s processes (`[realtime]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// The arm's loop.
    pub arm: Placement,
    /// The base's loop.
    pub base: Placement,
    /// The world's loop (the plants).
    pub world: Placement,
    /// The CPU of everything else: the soft loops, the recorder, every process's other threads.
    pub soft_cpu: usize,
}

impl Default for RealtimeConfig {
    /// On a 2-core machine: the arm and the base at SCHED_FIFO 80 and 79 on CPU 1 (as
    /// `isolcpus` would keep it theirs), the world at 70 and the rest on CPU 0.
    fn default() -> Self {
        Self {
            arm: Placement { priority: 80, cpu: 1 },
            base: Placement { priority: 79, cpu: 1 },
            world: Placement { priority: 70, cpu: 0 },
            soft_cpu: 0,
        }
    }
}

impl RealtimeConfig {
    /// The real-time nodes' placements, by node name.
    fn placements(&self) -> [(&'static str, Placement); 3] {
        use crate::graph::{ARM, BASE, WORLD};
        [(ARM.name, self.arm), (BASE.name, self.base), (WORLD.name, self.world)]
    }

    /// The placement of node `name`, if it is a real-time one.
    pub fn of(&self, name: &str) -> Option<Placement> {
        self.placements().into_iter().find(|(n, _)| *n == name).map(|(_, p)| p)
    }

    fn validate(&self) -> Result<()> {
        for (name, p) in self.placements() {
            if !(1..=99).contains(&p.priority) {
                bail!(
                    "realtime.{name}.priority = {}: a SCHED_FIFO priority is 1..=99",
                    p.priority
                );
            }
        }
        Ok(())
    }
}

/// `config/moca.toml`: every node's parameters, the robot's sensors, its devices' backends and
/// its loops' placement.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MocaConfig {
    /// The arm controller.
    pub arm: ArmControlConfig,
    /// The base controller.
    pub base: BaseControlConfig,
    /// The vision task (defaults when the table is absent).
    #[serde(default)]
    pub vision: VisionConfig,
    /// The follow-me task (Table I defaults when the table is absent).
    #[serde(default)]
    pub followme: FollowMeConfig,
    /// The costmap, the planner and the replanning.
    #[serde(default)]
    pub planning: PlanningConfig,
    /// The localization on the map (AMCL's defaults when the table is absent).
    #[serde(default)]
    pub localization: LocalizationConfig,
    /// The stereo camera.
    pub camera: CameraConfig,
    /// The laser.
    pub laser: LaserConfig,
    /// The devices' backends.
    #[serde(default)]
    pub devices: DevicesConfig,
    /// Where the loops run.
    #[serde(default)]
    pub realtime: RealtimeConfig,
    /// The camera's calibration in the base frame, from `camera`'s files and mount.
    #[serde(skip)]
    pub calibration: StereoCalibration,
}

/// The project's `config/moca.toml`, built in.
pub const DEFAULT_MOCA_CONFIG: &str = include_str!("../config/moca.toml");

/// The files the built-in config names, built in with it.
const BUILTIN_FILES: [(&str, &str); 2] = [
    (
        "cameras/rc_visard_160_left.yaml",
        include_str!("../config/cameras/rc_visard_160_left.yaml"),
    ),
    (
        "cameras/rc_visard_160_right.yaml",
        include_str!("../config/cameras/rc_visard_160_right.yaml"),
    ),
];

/// Where a config's relative paths are found.
enum Dir<'a> {
    /// The built-in config: its files are built in too.
    Builtin,
    /// A config file's directory.
    Of(&'a Path),
}

impl Dir<'_> {
    /// The path a config names, resolved.
    fn path(&self, p: &Path) -> PathBuf {
        match self {
            Dir::Of(dir) if p.is_relative() => dir.join(p),
            _ => p.to_path_buf(),
        }
    }

    /// The text of a file the config names.
    fn read(&self, p: &Path) -> Result<String> {
        if let Dir::Builtin = self {
            if let Some((_, text)) = BUILTIN_FILES.iter().find(|(name, _)| Path::new(name) == p) {
                return Ok((*text).to_owned());
            }
        }
        let path = self.path(p);
        std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))
    }
}

impl MocaConfig {
    /// Reads `path`; its relative paths are relative to its directory; errors name the file
    /// and the key.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read config {}", path.display()))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::parse_in(&text, &Dir::Of(dir)).with_context(|| format!("config {}", path.display()))
    }

    /// The built-in config (`config/moca.toml`, with its camera files).
    pub fn builtin() -> Result<Self> {
        Self::parse(DEFAULT_MOCA_CONFIG).context("config/moca.toml (built in)")
    }

    /// The numbers the robot's own checks above do not bound: each within what it can mean.
    fn ranges(&self) -> Result<(), moca_model::values::OutOfRange> {
        use moca_model::values::{within, Low::Closed, Low::Open};
        let m = &self.base.monitor;
        let t = &self.vision.tracking;
        let p = &self.planning.planner;
        let checks: [(&str, f64, moca_model::values::Low, f64, &str); 14] = [
            ("base.haptic_margin", self.base.haptic_margin, Closed(0.0), 1.0, "m"),
            ("base.monitor.margin", m.margin, Closed(0.0), 1.0, "m"),
            ("base.monitor.horizon", m.horizon, Closed(0.01), 10.0, "s"),
            ("base.monitor.steps", m.steps as f64, Closed(1.0), 1000.0, ""),
            ("vision.tracking.gate", t.gate, Open(0.0), 10.0, "m"),
            ("vision.tracking.max_speed", t.max_speed, Closed(0.01), 10.0, "m/s"),
            (
                "vision.tracking.confirm_hits",
                t.confirm_hits as f64,
                Closed(1.0),
                1000.0,
                "frames",
            ),
            ("vision.tracking.lost_after", t.lost_after, Open(0.0), 3600.0, "s"),
            (
                "vision.tracking.gate_sigmas",
                t.gate_sigmas,
                Open(0.0),
                100.0,
                "standard deviations",
            ),
            (
                "vision.tracking.acceleration_noise",
                t.acceleration_noise,
                Open(0.0),
                100.0,
                "m^2/s^3",
            ),
            (
                "vision.tracking.appearance_sigma",
                t.appearance_sigma,
                Open(0.0),
                1.0,
                "m",
            ),
            ("planning.planner.padding", p.padding, Closed(0.0), 1.0, "m"),
            (
                "planning.planner.rotation_cost",
                p.rotation_cost,
                Closed(0.0),
                1000.0,
                "",
            ),
            ("arm.damping_ratio", self.arm.damping_ratio, Open(0.0), 10.0, ""),
        ];
        for (key, value, low, hi, why) in checks {
            within(key, value, low, hi, why)?;
        }
        Ok(())
    }

    /// Parses a config text whose relative paths are the built-in config's.
    pub fn parse(text: &str) -> Result<Self> {
        Self::parse_in(text, &Dir::Builtin)
    }

    fn parse_in(text: &str, dir: &Dir) -> Result<Self> {
        let mut cfg: MocaConfig = toml::from_str(text)?;
        if let Some(e) = moca_model::values::first_not_finite(text) {
            return Err(e.into());
        }
        cfg.ranges()?;
        cfg.base.haptic.validate("base.haptic")?;
        cfg.base.whole_body.validate("base.whole_body")?;
        cfg.followme.validate()?;
        cfg.planning.validate()?;
        cfg.localization.validate()?;
        cfg.realtime.validate()?;
        if !cfg.laser.mount.iter().all(|v| v.is_finite()) {
            bail!("laser.mount: must be finite");
        }
        let c = &cfg.camera;
        let mount = CameraMount {
            xyz: c.mount_xyz,
            rpy: c.mount_rpy,
        };
        let (left, right) = (dir.read(&c.left)?, dir.read(&c.right)?);
        cfg.calibration =
            mounted((&left, &dir.path(&c.left)), (&right, &dir.path(&c.right)), &mount).context("camera")?;
        let r = &mut cfg.devices.replay;
        r.arm = r.arm.as_deref().map(|p| dir.path(p));
        r.camera = r.camera.as_ref().map(|[l, rr]| [dir.path(l), dir.path(rr)]);
        cfg.devices.validate()?;
        publishes_fresh("vision.publish_hz", cfg.vision.publish_hz, &crate::graph::HUMAN)?;
        publishes_fresh(
            "planning.costmap_period",
            1.0 / cfg.planning.costmap_period,
            &crate::graph::OBSTACLES,
        )?;
        if cfg.devices.camera == Backend::Replay {
            publishes_fresh(
                "devices.replay.camera_rate_hz",
                cfg.devices.replay.camera_rate_hz,
                &crate::graph::HUMAN,
            )?;
        }
        Ok(cfg)
    }
}

/// Samples a publisher must fit within its topic's staleness limit, so that one late or lost
/// sample does not make its readers take their safe output.
pub const SAMPLES_WITHIN_STALENESS: f64 = 3.0;

/// An error unless `rate_hz` (the config's `key`) publishes [`SAMPLES_WITHIN_STALENESS`]
/// samples within `topic`'s staleness limit.
fn publishes_fresh<T: moca_msgs::Message>(
    key: &str,
    rate_hz: f64,
    topic: &moca_runtime::port::LatestTopic<T>,
) -> Result<()> {
    let limit_s = topic.stale_ns() as f64 * 1e-9;
    let min_hz = SAMPLES_WITHIN_STALENESS / limit_s;
    if !(rate_hz.is_finite() && rate_hz >= min_hz - 1e-9) {
        bail!(
            "{key}: {rate_hz} Hz is too slow for `{}/{}`, whose readers take a sample older than {} ms \
             as stale: at least {min_hz} Hz",
            topic.domain(),
            topic.name(),
            topic.stale_ns() / 1_000_000
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_key_is_named() {
        let e = UpConfig::parse("instance = \"x\"\nbogus = 1\n").unwrap_err();
        let msg = format!("{e:#}");
        assert!(msg.contains("bogus"), "{msg}");
        let e = UpConfig::parse("[[process]]\nname = \"a\"\nargs = [\"demo-rt\"]\nretsart = \"never\"\n").unwrap_err();
        assert!(format!("{e:#}").contains("retsart"), "{e:#}");
    }

    #[test]
    fn a_parameter_out_of_range_is_named() {
        for (from, to, key) in [
            ("delta_safety = 0.7", "delta_safety = 0.4", "followme.delta_safety"),
            ("delta_goal = 1.5", "delta_goal = nan", "followme.delta_goal"),
            ("facing_rate = 1.0", "facing_rate = -1.0", "planning.facing_rate"),
            ("replan_period = 0.1", "replan_period = 0.0", "planning.replan_period"),
            ("priority = 80", "priority = 0", "realtime.arm.priority"),
            ("arm = \"sim\"", "arm = \"fci\"", "fci"),
            ("base = \"sim\"", "base = \"replay\"", "devices.base"),
            ("publish_hz = 10.0", "publish_hz = 5.0", "vision.publish_hz"),
            (
                "costmap_period = 0.1",
                "costmap_period = 0.5",
                "planning.costmap_period",
            ),
        ] {
            assert!(DEFAULT_MOCA_CONFIG.contains(from), "{from}");
            let e = MocaConfig::parse(&DEFAULT_MOCA_CONFIG.replace(from, to)).unwrap_err();
            assert!(format!("{e:#}").contains(key), "{key}: {e:#}");
        }
        assert!(MocaConfig::builtin().is_ok());
    }

    #[test]
    fn the_camera_files_are_read_and_checked() {
        let cfg = MocaConfig::builtin().unwrap();
        assert_eq!(cfg.calibration.size, [1280, 960]);
        let swapped = DEFAULT_MOCA_CONFIG
            .replace("rc_visard_160_left.yaml", "LEFT")
            .replace("rc_visard_160_right.yaml", "rc_visard_160_left.yaml")
            .replace("LEFT", "rc_visard_160_right.yaml");
        let e = format!("{:#}", MocaConfig::parse(&swapped).unwrap_err());
        assert!(e.contains("swapped"), "{e}");
        let missing = DEFAULT_MOCA_CONFIG.replace("rc_visard_160_left.yaml", "nowhere.yaml");
        let e = format!("{:#}", MocaConfig::parse(&missing).unwrap_err());
        assert!(e.contains("nowhere.yaml"), "{e}");
    }

    #[test]
    fn devices_are_set_by_name_and_a_replay_needs_its_recording() {
        let mut d = DevicesConfig::default();
        let e = d.apply("arm=replay").unwrap_err().to_string();
        assert!(e.contains("devices.replay.arm"), "{e}");
        d.replay.arm = Some("states.csv".into());
        d.apply("arm=replay, base=sim").unwrap();
        assert_eq!((d.arm, d.base), (Backend::Replay, Backend::Sim));
        assert!(d
            .apply("wheel=sim")
            .unwrap_err()
            .to_string()
            .contains("no device `wheel`"));
        assert!(d.apply("arm=fci").unwrap_err().to_string().contains("no backend `fci`"));
        assert!(d
            .apply("laser=replay")
            .unwrap_err()
            .to_string()
            .contains("devices.laser"));
        assert!(d.apply("arm").unwrap_err().to_string().contains("device=backend"));
    }

    #[test]
    fn the_shipped_demo_config_parses() {
        let cfg = UpConfig::load(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/demo.toml"))).unwrap();
        assert_eq!(cfg.process.len(), 2);
    }

    #[test]
    fn empty_process_list_is_an_error() {
        let e = UpConfig::parse("instance = \"x\"\n").unwrap_err();
        assert!(format!("{e:#}").contains("[[process]]"), "{e:#}");
    }
}
