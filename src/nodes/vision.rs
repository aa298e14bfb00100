//! The vision node, 100 Hz: the stereo camera's frames of 2D skeletons (25 Hz; one a step, in
//! order: each frame counts), triangulation, filters and partner tracking
//! (`moca_tasks::vision`), the partner's pose out at its publishing rate. A partner the
//! follow-me machine releases is searched for again where it says. It owns the camera; its
//! calibration is the camera's (`[camera]` of the config). The base's laser scans (off the
//! known map's obstacles) keep the people's tracks placed where the camera does not see them.
//! A frame or a scan that comes without fresh odometry cannot be placed in the world and is
//! skipped: the estimate goes stale, and the follow-me machine takes the partner as lost.

use super::localization::MapOdometry;
use super::{devices::Devices, wire, Edge, Node, Read};
use crate::config::MocaConfig;
use crate::graph;
use anyhow::Result;
use moca_hal::devices::StereoCamera;
use moca_msgs::{FollowMeMsg, HumanPose, LaserScan, StereoFrame, View};
use moca_runtime::port::{Bus, Input, LatestRead, LatestWrite};
use moca_tasks::planning::costmap::Box2;
use moca_tasks::vision::{laser, VisionInput, VisionTask};

/// What the vision node reads each step.
#[derive(Debug, Clone, Default)]
pub struct VisionIn {
    /// A frame ...
    pub frame: Box<StereoFrame>,
    /// ... when one came.
    pub new_frame: bool,
    /// The base's pose at the frame (the latest odometry), when fresh.
    pub base_pose: Option<[f64; 3]>,
    /// Where the follow-me machine searches for a lost partner, if it does.
    pub release_near: Option<[f64; 2]>,
    /// A laser scan ...
    pub scan: Box<LaserScan>,
    /// ... when a new one came.
    pub new_scan: bool,
}

/// What the vision node decides each step.
#[derive(Debug, Clone, Copy, Default)]
pub struct VisionOut {
    /// The partner's pose, when the task published one.
    pub pose: Option<HumanPose>,
    /// The frame was malformed (a view's count over its capacity) and was skipped.
    pub malformed: bool,
    /// The frame came without fresh odometry and was skipped.
    pub unplaced: bool,
}

/// The vision node.
pub struct VisionNode {
    task: VisionTask,
    reacquire_radius: f64,
    laser_mount: [f64; 3],
    /// Frames skipped as malformed, since start.
    pub malformed: u64,
    /// Frames skipped for want of fresh odometry, since start.
    pub unplaced: u64,
}

impl VisionNode {
    /// With `config`'s parameters and its camera's calibration, on a map of `known` obstacles.
    pub fn new(config: &MocaConfig, known: &[Box2]) -> Result<Self> {
        let c = &config.calibration;
        Ok(Self {
            task: VisionTask::new(config.vision, c.p_left, c.p_right)?.with_known_obstacles(known),
            reacquire_radius: config.followme.reacquire_radius,
            laser_mount: config.laser.mount,
            malformed: 0,
            unplaced: 0,
        })
    }
}

impl Node for VisionNode {
    type Input = VisionIn;
    type Output = VisionOut;

    fn step(&mut self, _now_ns: u64, input: &VisionIn, out: &mut VisionOut) {
        *out = VisionOut::default();
        if let Some(p) = input.release_near.filter(|p| p.iter().all(|v| v.is_finite())) {
            self.task.release_partner_near(p, self.reacquire_radius);
        }
        if let (true, Some(pose), Some(scan)) = (input.new_scan, input.base_pose, wire::scan_of(&input.scan)) {
            let sensor = laser::sensor_pose(&pose, &self.laser_mount);
            self.task.range(input.scan.header.stamp_ns, &scan, sensor);
        }
        if !input.new_frame {
            return;
        }
        let Some(base_pose) = input.base_pose else {
            self.unplaced += 1;
            out.unplaced = true;
            return;
        };
        let f = &input.frame;
        let (Some(left), Some(right)) = (f.people(View::Left), f.people(View::Right)) else {
            self.malformed += 1;
            out.malformed = true;
            return;
        };
        // The robot's belief of where it is, at the frame's time: the latest odometry.
        let estimate = self.task.step(&VisionInput {
            left,
            right,
            stamp_ns: f.header.stamp_ns,
            base_pose,
        });
        out.pose = estimate.map(|e| {
            let mut pose = wire::human_pose_of(&e);
            pose.header.stamp_ns = e.stamp_ns;
            pose
        });
    }
}

/// The vision node's edge: the camera, and its topics.
pub struct VisionEdge<B: Bus> {
    camera: Box<dyn StereoCamera>,
    odometry: MapOdometry<B>,
    scan: B::Reader<LaserScan>,
    followme: B::Reader<FollowMeMsg>,
    human_out: B::Writer<HumanPose>,
    /// Frames the camera could not deliver, since start.
    pub device_errors: u64,
}

impl<B: Bus + 'static> VisionEdge<B> {
    /// On `devices.bus`, with the camera the config names. Publishes an empty pose at once:
    /// the vision is up (the world waits for it before it starts).
    pub fn open(devices: &Devices<B>, now_ns: u64) -> Result<Self> {
        let bus = devices.bus;
        let mut human_out = bus.writer(&graph::HUMAN)?;
        human_out.publish(now_ns, &mut HumanPose::default());
        Ok(Self {
            camera: devices.camera()?,
            odometry: MapOdometry::open(bus, devices.config)?,
            scan: bus.reader(&graph::SCAN)?,
            followme: bus.reader(&graph::FOLLOWME_STATE)?,
            human_out,
            device_errors: 0,
        })
    }
}

impl<B: Bus> Edge for VisionEdge<B> {
    type Input = VisionIn;
    type Output = VisionOut;

    fn read(&mut self, now_ns: u64, input: &mut VisionIn) -> Read {
        input.release_near = self
            .followme
            .read(now_ns)
            .fresh()
            .filter(|s| s.msg.release != 0)
            .map(|s| s.msg.release_near);
        input.base_pose = self.odometry.fresh(now_ns).map(|o| o.pose);
        input.new_scan = match self.scan.read_ref(now_ns) {
            Input::Fresh(s) if s.is_new => {
                *input.scan = *s.msg;
                true
            }
            _ => false,
        };
        input.new_frame = self.camera.read_frame(&mut input.frame).unwrap_or_else(|_| {
            self.device_errors += 1;
            false
        });
        Read::Ready
    }

    fn write(&mut self, _now_ns: u64, out: &VisionOut) {
        if let Some(mut pose) = out.pose {
            let stamp = pose.header.stamp_ns;
            self.human_out.publish(stamp, &mut pose);
        }
    }
}
