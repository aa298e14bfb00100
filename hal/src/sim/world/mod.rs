//! The simulated world of a scenario: the robot's plants and sensors (the Panda and its hand,
//! the Summit, the stereo camera, the laser), box obstacles, people walking paths, the partner
//! and their script ([`partner`]), the toolbox and the robot's carriage, stepped together at
//! 1 kHz; and its ground truth, what the run's report is measured against.
//!
//! The world is what the world node runs; the robot's nodes see it only through their devices'
//! sim backends (`crate::sim::backend`), as they would see the real robot.

pub mod partner;
pub mod scenario;

pub use partner::{PartnerStatus, BODY_RADIUS, GUIDE_REACH};
pub use scenario::*;

use crate::devices::{GripState, StereoCalibration};
use crate::sim::arm::ArmPlant;
use crate::sim::base::{BasePlant, Hit};
use crate::sim::camera::{CameraModel, Skeleton3d};
use crate::sim::geometry::Circle;
use crate::sim::gripper::GripperPlant;
use crate::sim::laser::LaserModel;
use moca_model::spatial::Se3;
use moca_model::Model;
use moca_msgs::{SimTruth, KEYPOINTS};
use partner::{Partner, Surroundings};

/// Where the toolbox is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ToolboxPlace {
    /// Resting in the world (grasp point, m).
    Resting([f64; 3]),
    /// In the hand.
    InHand,
    /// On the robot's carriage.
    OnCarriage,
}

/// The BODY_25 skeleton of a standing person 1.75 m tall, in their frame (x forward, y left,
/// z up, origin on the floor between the feet).
const SKELETON_175: [[f64; 3]; KEYPOINTS] = [
    [0.10, 0.0, 1.62],
    [0.0, 0.0, 1.50],
    [0.0, -0.19, 1.47],
    [0.02, -0.23, 1.18],
    [0.05, -0.24, 0.93],
    [0.0, 0.19, 1.47],
    [0.02, 0.23, 1.18],
    [0.05, 0.24, 0.93],
    [0.0, 0.0, 0.98],
    [0.0, -0.10, 0.98],
    [0.02, -0.10, 0.52],
    [0.0, -0.10, 0.09],
    [0.0, 0.10, 0.98],
    [0.02, 0.10, 0.52],
    [0.0, 0.10, 0.09],
    [0.08, -0.035, 1.66],
    [0.08, 0.035, 1.66],
    [0.0, -0.075, 1.63],
    [0.0, 0.075, 1.63],
    [0.15, 0.12, 0.02],
    [0.13, 0.16, 0.02],
    [-0.05, 0.10, 0.03],
    [0.15, -0.12, 0.02],
    [0.13, -0.16, 0.02],
    [-0.05, -0.10, 0.03],
];

/// The skeleton of a person of `height` at `position` facing `heading`.
pub fn skeleton(position: [f64; 2], heading: f64, height: f64) -> Skeleton3d {
    let (s, c) = heading.sin_cos();
    let k = height / 1.75;
    SKELETON_175.map(|p| {
        let (x, y) = (p[0] * k, p[1] * k);
        [position[0] + c * x - s * y, position[1] + s * x + c * y, p[2] * k]
    })
}

#[derive(Debug, Clone)]
struct Walker {
    cfg: WalkerConfig,
    position: [f64; 2],
    /// The way it walks (rad).
    heading: f64,
    next: usize,
    done: bool,
}

/// The robot the world simulates, as its config describes it: what the plants share with the
/// nodes that drive them (the same model, the same calibration, the same mounts).
#[derive(Debug, Clone)]
pub struct WorldRobot {
    /// The arm with its hand.
    pub arm: Model,
    /// Its TCP frame.
    pub tcp: String,
    /// The arm's base on the mobile base.
    pub arm_mount: Se3,
    /// The stereo camera's calibration, in the base frame.
    pub camera: StereoCalibration,
    /// The laser's mount on the base (x, y, yaw).
    pub laser_mount: [f64; 3],
}

/// A walker does not step closer than this to the robot's footprint (m).
pub const YIELD_GAP: f64 = 0.1;

/// A leg seen from above, at the laser's height (m): the radius of a calf in trousers.
pub const LEG_RADIUS: f64 = 0.06;
/// Half the distance between the legs across the walking direction (m).
const HIP_HALF_WIDTH: f64 = 0.1;
/// How far a foot swings ahead of and behind the body's centre in a stride (m).
const STEP_REACH: f64 = 0.2;
/// The distance walked over one full stride, both legs (m).
const STRIDE: f64 = 1.3;

/// How far a person has walked (their legs' phase), from their last position.
#[derive(Debug, Clone, Copy)]
struct Gait {
    last: [f64; 2],
    walked: f64,
}

impl Gait {
    fn new(at: [f64; 2]) -> Self {
        Self { last: at, walked: 0.0 }
    }

    /// The two legs of a person now at `at`, facing `heading`: side by side, each swinging
    /// ahead and back as they walk (opposite to each other), still where they stopped.
    fn legs(&mut self, at: [f64; 2], heading: f64) -> [Circle; 2] {
        self.walked += (at[0] - self.last[0]).hypot(at[1] - self.last[1]);
        self.last = at;
        let swing = STEP_REACH * (std::f64::consts::TAU * self.walked / STRIDE).sin();
        let (s, c) = heading.sin_cos();
        let leg = |side: f64, ahead: f64| Circle {
            center: [at[0] + ahead * c - side * s, at[1] + ahead * s + side * c],
            radius: LEG_RADIUS,
        };
        [leg(HIP_HALF_WIDTH, swing), leg(-HIP_HALF_WIDTH, -swing)]
    }
}

/// Clearances are measured every this many steps (they cost a footprint against every
/// obstacle).
const CLEARANCE_EVERY: u64 = 10;

/// The world and every plant and sensor in it.
pub struct World {
    scenario: Scenario,
    /// The arm's plant.
    pub arm: ArmPlant,
    /// The base's plant.
    pub base: BasePlant,
    /// The camera's model.
    pub camera: CameraModel,
    /// The laser's model.
    pub laser: LaserModel,
    /// The hand's plant.
    pub gripper: GripperPlant,
    mount: Se3,
    partner: Partner,
    walkers: Vec<Walker>,
    toolbox: ToolboxPlace,
    time_ns: u64,
    steps: u64,
    people: Vec<Skeleton3d>,
    /// The people's bodies (what the base collides with).
    circles: Vec<Circle>,
    /// Their legs (what the laser sees), and each one's gait: the partner's, then the
    /// walkers'.
    legs: Vec<Circle>,
    gaits: Vec<Gait>,
    truth: SimTruth,
    last_base: [f64; 3],
}

impl World {
    /// The world of `scenario` with `robot`; all randomness from `seed`.
    pub fn new(scenario: Scenario, robot: WorldRobot, seed: u64) -> Result<Self, ScenarioError> {
        let arm = ArmPlant::new(robot.arm, &robot.tcp, scenario.toolbox.mass, scenario.arm, seed)?;
        let camera = CameraModel::new(scenario.camera, robot.camera, seed)?;
        let walkers = scenario
            .walker
            .iter()
            .map(|w| Walker {
                position: w.path[0],
                heading: (w.path[1][1] - w.path[0][1]).atan2(w.path[1][0] - w.path[0][0]),
                next: 1,
                done: false,
                cfg: w.clone(),
            })
            .collect();
        let base = BasePlant::new(scenario.base, seed);
        let mut world = Self {
            last_base: base.pose(),
            base,
            camera,
            laser: LaserModel::new(scenario.laser, robot.laser_mount, seed),
            gripper: GripperPlant::new(scenario.gripper),
            arm,
            mount: robot.arm_mount,
            partner: Partner::new(scenario.partner.clone()),
            walkers,
            toolbox: ToolboxPlace::Resting(scenario.toolbox.position),
            time_ns: 0,
            steps: 0,
            people: Vec::with_capacity(1 + scenario.walker.len()),
            circles: Vec::with_capacity(1 + scenario.walker.len()),
            legs: Vec::with_capacity(2 * (1 + scenario.walker.len())),
            gaits: std::iter::once(scenario.partner.start)
                .chain(scenario.walker.iter().map(|w| w.path[0]))
                .map(Gait::new)
                .collect(),
            truth: SimTruth {
                min_clearance: [f64::INFINITY; 2],
                ..SimTruth::default()
            },
            scenario,
        };
        world.account(false);
        Ok(world)
    }

    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Simulated time (ns).
    pub fn time_ns(&self) -> u64 {
        self.time_ns
    }

    /// Where the toolbox is.
    pub fn toolbox(&self) -> ToolboxPlace {
        self.toolbox
    }

    /// The partner's state.
    pub fn partner(&self) -> PartnerStatus {
        self.partner.status()
    }

    /// Whether the button on the hand is pressed.
    pub fn button_pressed(&self) -> bool {
        self.partner.pressing(self.time_ns)
    }

    /// Where each walker is (m).
    pub fn walkers(&self) -> impl Iterator<Item = [f64; 2]> + '_ {
        self.walkers.iter().map(|w| w.position)
    }

    /// The ground truth after the last step (header left for its writer).
    pub fn truth(&self) -> &SimTruth {
        &self.truth
    }

    /// The footprint's collisions so far (their starts; the count goes on past the log).
    pub fn hits(&self) -> &[Hit] {
        self.base.hits()
    }

    /// The base footprint's clearance (m) to the nearest obstacle and to the partner's body
    /// (0 when touching), at the true pose.
    pub fn base_clearance(&self) -> (f64, f64) {
        let fp = self.base.footprint();
        let obstacles = self
            .scenario
            .obstacle
            .iter()
            .map(|o| fp.distance_to_rect(o))
            .fold(f64::INFINITY, f64::min);
        let partner = (fp.distance(self.partner.status().position) - BODY_RADIUS).max(0.0);
        (obstacles, partner)
    }

    /// The end effector's position in the world (from the true base pose).
    pub fn tcp_world(&mut self) -> [f64; 3] {
        let tcp = self.arm.tcp_placement();
        let p = self.mount.act_point(&tcp.translation);
        let [x, y, yaw] = self.base.pose();
        let (s, c) = yaw.sin_cos();
        [x + c * p.x - s * p.y, y + s * p.x + c * p.y, p.z]
    }

    fn carriage_world(&self) -> [f64; 3] {
        let [x, y, yaw] = self.base.pose();
        let (s, c) = yaw.sin_cos();
        let k = self.scenario.carriage;
        [x + c * k[0] - s * k[1], y + s * k[0] + c * k[1], k[2]]
    }

    /// Walks the walkers along their paths. A walker yields to the robot as people do: it does
    /// not take a step that brings its body within `YIELD_GAP` of the base's footprint; it waits
    /// until the way is clear. The robot that drives into a walker still hits them.
    fn step_walkers(&mut self, dt: f64) {
        let footprint = self.base.footprint();
        for w in &mut self.walkers {
            if w.done {
                continue;
            }
            let to = w.cfg.path[w.next];
            let (dx, dy) = (to[0] - w.position[0], to[1] - w.position[1]);
            let d = dx.hypot(dy);
            let step = (w.cfg.speed * dt).min(d) / d.max(1e-12);
            let next = [w.position[0] + dx * step, w.position[1] + dy * step];
            let gap = |p: [f64; 2]| footprint.distance(p) - BODY_RADIUS;
            if gap(next) < YIELD_GAP && gap(next) < gap(w.position) {
                continue;
            }
            if d > 1e-9 {
                w.heading = dy.atan2(dx);
            }
            w.position = next;
            if d <= w.cfg.speed * dt {
                w.position = to;
                w.next += 1;
                if w.next == w.cfg.path.len() {
                    if w.cfg.looped {
                        w.next = 0;
                    } else {
                        w.done = true;
                    }
                }
            }
        }
    }

    /// Advances everything by `dt` with the commands the plants last received.
    pub fn step(&mut self, dt: f64) {
        let tcp = self.tcp_world();
        let toolbox = self.toolbox;
        let happened = move |e: WorldEvent| match e {
            WorldEvent::ToolboxHeld => toolbox == ToolboxPlace::InHand,
            WorldEvent::ToolboxOnCarriage => toolbox == ToolboxPlace::OnCarriage,
        };
        self.partner.step(
            dt,
            &Surroundings {
                time_ns: self.time_ns,
                tcp,
                base_pose: self.base.pose(),
                footprint: self.base.footprint(),
                happened: &happened,
            },
        );
        self.step_walkers(dt);
        // The push, from world axes to the arm base's (yaw of the base, then the mount).
        let push = self.partner.status().push;
        let yaw = self.base.pose()[2];
        let (s, c) = yaw.sin_cos();
        let in_base = nalgebra::Vector3::new(c * push[0] + s * push[1], -s * push[0] + c * push[1], push[2]);
        let in_arm = self.mount.rotation.transpose() * in_base;
        self.arm
            .set_external_wrench([in_arm.x, in_arm.y, in_arm.z, 0.0, 0.0, 0.0]);
        self.arm.step(dt);
        self.people.clear();
        self.circles.clear();
        let partner = self.partner.status();
        if !self.partner.unseen() {
            self.people
                .push(skeleton(partner.position, partner.heading, self.partner.height()));
        }
        self.circles.push(Circle {
            center: partner.position,
            radius: BODY_RADIUS,
        });
        self.legs.clear();
        self.legs.extend(self.gaits[0].legs(partner.position, partner.heading));
        for (w, gait) in self.walkers.iter().zip(&mut self.gaits[1..]) {
            self.people.push(skeleton(w.position, w.heading, w.cfg.height));
            self.circles.push(Circle {
                center: w.position,
                radius: BODY_RADIUS,
            });
            self.legs.extend(gait.legs(w.position, w.heading));
        }
        self.base.step(dt, &self.scenario.obstacle, &self.circles);
        // The toolbox follows the hand.
        let in_reach = match self.toolbox {
            ToolboxPlace::Resting(p) => {
                let d = ((p[0] - tcp[0]).powi(2) + (p[1] - tcp[1]).powi(2) + (p[2] - tcp[2]).powi(2)).sqrt();
                d < self.gripper.config().grasp_tolerance
            }
            _ => false,
        };
        let before = self.toolbox;
        let state = self.gripper.step(dt, in_reach);
        match (before, state) {
            (ToolboxPlace::Resting(_), GripState::Holding) => {
                self.toolbox = ToolboxPlace::InHand;
                self.arm.set_holding(true);
            }
            (ToolboxPlace::InHand, GripState::Opening | GripState::Open) => {
                let k = self.carriage_world();
                let d = ((k[0] - tcp[0]).powi(2) + (k[1] - tcp[1]).powi(2)).sqrt();
                self.toolbox = if d < 0.15 && tcp[2] > k[2] - 0.05 {
                    ToolboxPlace::OnCarriage
                } else {
                    ToolboxPlace::Resting([tcp[0], tcp[1], 0.0])
                };
                self.arm.set_holding(false);
            }
            _ => {}
        }
        self.time_ns += (dt * 1e9).round() as u64;
        let pose = self.base.pose();
        self.camera.capture(self.time_ns, &self.people, &pose);
        self.laser
            .capture(self.time_ns, &pose, &self.scenario.obstacle, &self.legs);
        self.steps += 1;
        self.account((self.steps - 1).is_multiple_of(CLEARANCE_EVERY));
    }

    /// Updates the truth after a step (the clearances when `clearance`).
    fn account(&mut self, clearance: bool) {
        let pose = self.base.pose();
        let tcp = self.tcp_world();
        let (q, dq) = self.arm.joints();
        let p = self.partner.status();
        let (collisions, collision_s) = self.base.collisions();
        let t = &mut self.truth;
        t.base_travel += (pose[0] - self.last_base[0]).hypot(pose[1] - self.last_base[1]);
        self.last_base = pose;
        t.sim_time_ns = self.time_ns;
        t.base_pose = pose;
        t.tcp = tcp;
        (t.q, t.dq) = (q, dq);
        t.partner = [p.position[0], p.position[1], p.heading];
        t.push = p.push;
        (t.collisions, t.collision_s) = (collisions, collision_s);
        t.partner_step = p.step as u32;
        t.toolbox = match self.toolbox {
            ToolboxPlace::Resting(_) => 0,
            ToolboxPlace::InHand => 1,
            ToolboxPlace::OnCarriage => 2,
        };
        if clearance {
            let (obstacle, person) = self.base_clearance();
            let t = &mut self.truth;
            t.min_clearance = [t.min_clearance[0].min(obstacle), t.min_clearance[1].min(person)];
        }
    }
}
