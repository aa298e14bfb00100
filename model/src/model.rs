//! The immutable kinematic tree built from a URDF: one-DoF joints in depth-first order, the
//! bodies they carry (fixed joints merged into their parent, as Pinocchio does), and a frame
//! for every link.

use crate::spatial::{Inertia, Se3};
use nalgebra::{Matrix3, Unit, Vector3};
use std::collections::HashMap;
use std::path::Path;

/// Standard gravity (m/s^2), the figure REFERENCE.md's spot values use.
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// The motion a joint allows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointKind {
    /// Rotation about a unit axis of the joint frame (URDF revolute and continuous).
    Revolute(Unit<Vector3<f64>>),
    /// Translation along a unit axis of the joint frame.
    Prismatic(Unit<Vector3<f64>>),
}

/// A moving joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// URDF name.
    pub name: String,
    /// Kind and axis.
    pub kind: JointKind,
    /// Parent joint index (0: the universe).
    pub parent: usize,
    /// Placement of the joint frame in the parent joint's frame at q = 0.
    pub placement: Se3,
    /// Inertia of everything rigidly attached to this joint, in its frame.
    pub inertia: Inertia,
    /// Position limits (lower, upper); infinite for continuous joints.
    pub position_limits: (f64, f64),
    /// Velocity limit.
    pub velocity_limit: f64,
    /// Effort limit.
    pub effort_limit: f64,
}

/// A named frame attached to a joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Link name.
    pub name: String,
    /// Joint the frame moves with (0: the universe).
    pub joint: usize,
    /// Placement in that joint's frame.
    pub placement: Se3,
}

/// A URDF that cannot become a model; says which joint or link.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read or is not URDF.
    #[error("cannot read URDF {path}: {reason}")]
    Read {
        /// File.
        path: String,
        /// Why.
        reason: String,
    },
    /// A joint type the model does not support.
    #[error("joint `{joint}` is of type {kind}: only revolute, continuous, prismatic and fixed joints are supported")]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// Its type.
        kind: String,
    },
    /// A joint names a link that does not exist.
    #[error("joint `{joint}` names {role} link `{link}`, which the URDF does not define")]
    UnknownLink {
        /// Joint name.
        joint: String,
        /// "parent" or "child".
        role: &'static str,
        /// Link name.
        link: String,
    },
    /// A link is the child of two joints, or the tree has no single root.
    #[error("the links do not form a tree: {0}")]
    NotATree(String),
    /// A zero or non-finite axis, mass or inertia.
    #[error("{what} `{name}`: {reason}")]
    BadValue {
        /// "joint" or "link".
        what: &'static str,
        /// Its name.
        name: String,
        /// Why.
        reason: String,
    },
    /// Two frames with one name.
    #[error("two frames are named `{0}`")]
    DuplicateFrame(String),
    /// A frame name that does not exist.
    #[error("no frame named `{0}` (frames are the URDF's link names)")]
    UnknownFrame(String),
}

/// The kinematic tree and its inertias. Joint 0 is the universe (the root link's frame).
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// Robot name from the URDF.
    pub name: String,
    /// Joints, index 0 the universe placeholder, then depth-first order (parent before child).
    pub joints: Vec<Joint>,
    /// Frames, one per link.
    pub frames: Vec<Frame>,
    /// Gravity in the universe frame.
    pub gravity: Vector3<f64>,
}

impl Model {
    /// Number of degrees of freedom (one per moving joint).
    pub fn nv(&self) -> usize {
        self.joints.len() - 1
    }

    /// Index of the frame named `name`.
    pub fn frame_id(&self, name: &str) -> Result<usize, ModelError> {
        self.frames
            .iter()
            .position(|f| f.name == name)
            .ok_or_else(|| ModelError::UnknownFrame(name.to_owned()))
    }

    /// Velocity index of joint `j` (1-based joint index).
    pub fn idx_v(&self, j: usize) -> usize {
        j - 1
    }

    /// Reads a URDF file.
    pub fn from_urdf_file(path: impl AsRef<Path>) -> Result<Model, ModelError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| ModelError::Read {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_urdf_str(&text).map_err(|e| match e {
            ModelError::Read { reason, .. } => ModelError::Read {
                path: path.display().to_string(),
                reason,
            },
            other => other,
        })
    }

    /// Builds the model from URDF text. Text larger than 16 MB or nested deeper than 64
    /// elements is refused before it is parsed (a URDF nests 3 deep).
    pub fn from_urdf_str(text: &str) -> Result<Model, ModelError> {
        let read = |reason: String| ModelError::Read {
            path: "<string>".into(),
            reason,
        };
        if text.len() > MAX_URDF_BYTES {
            return Err(read(format!(
                "{} bytes: larger than a URDF's {MAX_URDF_BYTES}",
                text.len()
            )));
        }
        let depth = element_depth(text);
        if depth > MAX_URDF_DEPTH {
            return Err(read(format!(
                "elements nested {depth} deep: a URDF nests at most {MAX_URDF_DEPTH}"
            )));
        }
        let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::Read {
            path: "<string>".into(),
            reason: e.to_string(),
        })?;
        build(&robot)
    }
}

/// The omnidirectional base as the model sees it: three virtual joints (x and y translations
/// of the universe, then a yaw), carrying the base's own inertia and, at `mount`, the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MobileBase {
    /// Placement of the arm's root link (`panda_link0`) in the base frame.
    pub mount: Se3,
    /// Inertia of the base body in the base frame (zero: the arm's dynamics on a massless base).
    pub inertia: Inertia,
    /// Speed limits of the virtual joints: (x, y in m/s, yaw in rad/s).
    pub velocity_limits: [f64; 3],
}

/// Names of the base's virtual joints, in velocity order.
pub const BASE_JOINTS: [&str; 3] = ["base_x", "base_y", "base_yaw"];
/// Frame of the universe in a whole-body model.
pub const WORLD_FRAME: &str = "world";
/// Frame of the base (on the yaw joint) in a whole-body model.
pub const BASE_FRAME: &str = "base";

impl Model {
    /// The whole-body model: `self` (a fixed-base arm) mounted on `base`. Velocities are
    /// `[x, y, yaw, arm...]`, the base's in the world frame; frames `world` and `base` are
    /// added and every arm frame keeps its name.
    pub fn on_mobile_base(&self, base: &MobileBase) -> Result<Model, ModelError> {
        for name in [WORLD_FRAME, BASE_FRAME] {
            if self.frames.iter().any(|f| f.name == name) {
                return Err(ModelError::DuplicateFrame(name.to_owned()));
            }
        }
        let virtual_joint = |name: &str, kind, parent, velocity_limit| Joint {
            name: name.to_owned(),
            kind,
            parent,
            placement: Se3::identity(),
            inertia: Inertia::zero(),
            position_limits: (f64::NEG_INFINITY, f64::INFINITY),
            velocity_limit,
            effort_limit: f64::INFINITY,
        };
        let [vx, vy, vyaw] = base.velocity_limits;
        let mut joints = vec![
            self.joints[0].clone(),
            virtual_joint(BASE_JOINTS[0], JointKind::Prismatic(Vector3::x_axis()), 0, vx),
            virtual_joint(BASE_JOINTS[1], JointKind::Prismatic(Vector3::y_axis()), 1, vy),
            virtual_joint(BASE_JOINTS[2], JointKind::Revolute(Vector3::z_axis()), 2, vyaw),
        ];
        let carrier = joints.len() - 1;
        // The base body and whatever the arm's root link carries ride on the yaw joint.
        joints[carrier].inertia = base.inertia.add(&base.mount.act_inertia(&self.joints[0].inertia));
        let shift = |j: usize| if j == 0 { carrier } else { j + carrier };
        for j in &self.joints[1..] {
            let mut j = j.clone();
            if j.parent == 0 {
                j.placement = base.mount.compose(&j.placement);
            }
            j.parent = shift(j.parent);
            joints.push(j);
        }
        let mut frames = vec![
            Frame {
                name: WORLD_FRAME.into(),
                joint: 0,
                placement: Se3::identity(),
            },
            Frame {
                name: BASE_FRAME.into(),
                joint: carrier,
                placement: Se3::identity(),
            },
        ];
        frames.extend(self.frames.iter().map(|f| Frame {
            name: f.name.clone(),
            joint: shift(f.joint),
            placement: if f.joint == 0 {
                base.mount.compose(&f.placement)
            } else {
                f.placement
            },
        }));
        Ok(Model {
            name: format!("{}_on_mobile_base", self.name),
            joints,
            frames,
            gravity: self.gravity,
        })
    }
}

/// The largest URDF text read (bytes).
const MAX_URDF_BYTES: usize = 16 << 20;
/// The deepest element nesting read.
const MAX_URDF_DEPTH: usize = 64;
/// The heaviest link (kg).
const MAX_LINK_MASS: f64 = 1e4;
/// The farthest an origin may place a frame from its parent's (m).
const MAX_OFFSET: f64 = 100.0;

/// How deeply the XML elements of `text` nest, by its tags alone (comments, declarations and
/// processing instructions skipped; an unclosed tag counts to the end).
fn element_depth(text: &str) -> usize {
    let (mut depth, mut deepest) = (0usize, 0usize);
    let mut rest = text;
    while let Some(i) = rest.find('<') {
        rest = &rest[i + 1..];
        let end = rest.find('>').map_or(rest.len(), |e| e + 1);
        let tag = &rest[..end];
        if tag.starts_with("!--") {
            rest = rest.find("-->").map_or("", |e| &rest[e + 3..]);
            continue;
        }
        if tag.starts_with('/') {
            depth = depth.saturating_sub(1);
        } else if !(tag.starts_with('?') || tag.starts_with('!') || tag.ends_with("/>")) {
            depth += 1;
            deepest = deepest.max(depth);
        }
        rest = &rest[end..];
    }
    deepest
}

/// An origin's numbers finite and within [`MAX_OFFSET`], or why not.
fn check_pose(p: &urdf_rs::Pose) -> Result<(), String> {
    if !p.xyz.0.iter().chain(&p.rpy.0).all(|v| v.is_finite()) {
        return Err(format!("origin xyz {:?} rpy {:?} is not finite", p.xyz.0, p.rpy.0));
    }
    if p.xyz.0.iter().any(|v| v.abs() > MAX_OFFSET) {
        return Err(format!("origin xyz {:?} is farther than {MAX_OFFSET} m", p.xyz.0));
    }
    Ok(())
}

fn pose_to_se3(p: &urdf_rs::Pose) -> Se3 {
    Se3::from_xyz_rpy(p.xyz.0, p.rpy.0)
}

fn link_inertia(link: &urdf_rs::Link) -> Result<Inertia, ModelError> {
    let i = &link.inertial;
    let m = i.mass.value;
    let bad = |reason: String| ModelError::BadValue {
        what: "link",
        name: link.name.clone(),
        reason,
    };
    let t = &i.inertia;
    let local = Matrix3::new(t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz);
    if local.iter().any(|v| !v.is_finite()) {
        return Err(bad("inertia has a non-finite entry".into()));
    }
    check_pose(&i.origin).map_err(|r| bad(format!("inertial {r}")))?;
    // A link without an <inertial> reads as mass 0 and inertia 0: a massless frame.
    let massless = m == 0.0 && local.iter().all(|v| *v == 0.0);
    if !massless {
        if !(m.is_finite() && m > 0.0 && m <= MAX_LINK_MASS) {
            return Err(bad(format!(
                "mass {}: a link with an inertia needs a mass in (0, {MAX_LINK_MASS}] kg",
                crate::values::show(m)
            )));
        }
        // Principal moments: non-negative, and each at most the sum of the others (a body's
        // moments satisfy the triangle inequality).
        let e = local.symmetric_eigen().eigenvalues;
        let (a, b, c) = (e[0], e[1], e[2]);
        let tol = 1e-9 * (a.abs() + b.abs() + c.abs()).max(1e-12);
        if a < -tol || b < -tol || c < -tol {
            return Err(bad(format!(
                "inertia's principal moments {a:.3e}, {b:.3e}, {c:.3e}: not positive semi-definite"
            )));
        }
        if a > b + c + tol || b > a + c + tol || c > a + b + tol {
            return Err(bad(format!(
                "inertia's principal moments {a:.3e}, {b:.3e}, {c:.3e} break the triangle inequality"
            )));
        }
    }
    // The inertial origin places the COM frame in the link frame; its axes may be rotated.
    let origin = pose_to_se3(&i.origin);
    Ok(Inertia {
        mass: m,
        com: origin.translation,
        inertia: origin.rotation * local * origin.rotation.transpose(),
    })
}

fn build(robot: &urdf_rs::Robot) -> Result<Model, ModelError> {
    let links: HashMap<&str, &urdf_rs::Link> = robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
    let mut child_of: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
    let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    for j in &robot.joints {
        for (role, link) in [("parent", &j.parent.link), ("child", &j.child.link)] {
            if !links.contains_key(link.as_str()) {
                return Err(ModelError::UnknownLink {
                    joint: j.name.clone(),
                    role,
                    link: link.clone(),
                });
            }
        }
        if let Some(other) = child_of.insert(j.child.link.as_str(), j) {
            return Err(ModelError::NotATree(format!(
                "link `{}` is the child of both `{}` and `{}`",
                j.child.link, other.name, j.name
            )));
        }
        children.entry(j.parent.link.as_str()).or_default().push(j);
    }
    let roots: Vec<&str> = robot
        .links
        .iter()
        .map(|l| l.name.as_str())
        .filter(|n| !child_of.contains_key(n))
        .collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => {
            return Err(ModelError::NotATree(
                "every link has a parent: the joints form a cycle".into(),
            ))
        }
        many => return Err(ModelError::NotATree(format!("several root links: {}", many.join(", ")))),
    };

    let universe = Joint {
        name: "universe".into(),
        kind: JointKind::Revolute(Vector3::z_axis()),
        parent: 0,
        placement: Se3::identity(),
        inertia: Inertia::zero(),
        position_limits: (0.0, 0.0),
        velocity_limit: 0.0,
        effort_limit: 0.0,
    };
    let mut model = Model {
        name: robot.name.clone(),
        joints: vec![universe],
        frames: Vec::new(),
        gravity: Vector3::new(0.0, 0.0, -STANDARD_GRAVITY),
    };
    // Depth-first: (link, joint it moves with, placement of the link in that joint's frame).
    let mut stack: Vec<(&str, usize, Se3)> = vec![(root, 0, Se3::identity())];
    let mut visited = 0usize;
    while let Some((link_name, joint, placement)) = stack.pop() {
        visited += 1;
        let link = links[link_name];
        let inertia = link_inertia(link)?;
        let attached = placement.act_inertia(&inertia);
        model.joints[joint].inertia = model.joints[joint].inertia.add(&attached);
        model.frames.push(Frame {
            name: link_name.to_owned(),
            joint,
            placement,
        });
        let mut kids = children.get(link_name).cloned().unwrap_or_default();
        kids.reverse(); // pop in URDF order
        for j in kids {
            let bad_joint = |reason: String| ModelError::BadValue {
                what: "joint",
                name: j.name.clone(),
                reason,
            };
            check_pose(&j.origin).map_err(&bad_joint)?;
            let origin = placement.compose(&pose_to_se3(&j.origin));
            let axis = || -> Result<Unit<Vector3<f64>>, ModelError> {
                let a = Vector3::from(j.axis.xyz.0);
                if !(a.iter().all(|v| v.is_finite()) && a.norm() > 1e-9) {
                    return Err(ModelError::BadValue {
                        what: "joint",
                        name: j.name.clone(),
                        reason: format!("axis {a:?} is zero or not finite"),
                    });
                }
                Ok(Unit::new_normalize(a))
            };
            let (kind, limits) = match j.joint_type {
                urdf_rs::JointType::Fixed => {
                    stack.push((j.child.link.as_str(), joint, origin));
                    continue;
                }
                urdf_rs::JointType::Revolute => (JointKind::Revolute(axis()?), (j.limit.lower, j.limit.upper)),
                urdf_rs::JointType::Continuous => (JointKind::Revolute(axis()?), (f64::NEG_INFINITY, f64::INFINITY)),
                urdf_rs::JointType::Prismatic => (JointKind::Prismatic(axis()?), (j.limit.lower, j.limit.upper)),
                ref other => {
                    return Err(ModelError::UnsupportedJoint {
                        joint: j.name.clone(),
                        kind: format!("{other:?}"),
                    })
                }
            };
            let l = &j.limit;
            let continuous = matches!(j.joint_type, urdf_rs::JointType::Continuous);
            if !(continuous || l.lower.is_finite() && l.upper.is_finite() && l.lower <= l.upper) {
                return Err(bad_joint(format!(
                    "limits lower {} and upper {}: must be finite, lower <= upper",
                    l.lower, l.upper
                )));
            }
            if !(l.velocity.is_finite() && l.velocity > 0.0 && l.effort.is_finite() && l.effort > 0.0) {
                return Err(bad_joint(format!(
                    "velocity limit {} and effort limit {}: must be finite and > 0",
                    l.velocity, l.effort
                )));
            }
            model.joints.push(Joint {
                name: j.name.clone(),
                kind,
                parent: joint,
                placement: origin,
                inertia: Inertia::zero(),
                position_limits: limits,
                velocity_limit: j.limit.velocity,
                effort_limit: j.limit.effort,
            });
            let idx = model.joints.len() - 1;
            stack.push((j.child.link.as_str(), idx, Se3::identity()));
        }
    }
    if visited != robot.links.len() {
        return Err(ModelError::NotATree(format!(
            "{} of {} links are not reachable from the root `{root}`",
            robot.links.len() - visited,
            robot.links.len()
        )));
    }
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;

    const PANDA: &str = include_str!("../../config/robots/panda.urdf");

    #[test]
    fn panda_has_seven_joints_and_every_link_as_a_frame() {
        let m = Model::from_urdf_str(PANDA).unwrap();
        assert_eq!(m.nv(), 7);
        assert_eq!(m.joints[1].name, "panda_joint1");
        assert_eq!(m.joints[7].name, "panda_joint7");
        for (i, j) in m.joints.iter().enumerate().skip(1) {
            assert_eq!(j.parent, i - 1);
        }
        assert!(m.frame_id("panda_hand_tcp").is_ok());
        assert!(m.frame_id("panda_link8").is_ok());
        // Link 7 carries the hand and fingers: 0.735522 + 0.73 + 2 x 0.015 kg.
        assert!((m.joints[7].inertia.mass - (0.735522 + 0.73 + 0.03)).abs() < 1e-12);
        assert!(matches!(m.frame_id("nope"), Err(ModelError::UnknownFrame(_))));
    }

    fn urdf(joints: &str, links: &str) -> String {
        format!("<robot name=\"t\">{links}{joints}</robot>")
    }

    /// The Panda's URDF with its first occurrence of `from` replaced by `to`.
    fn panda_with(from: &str, to: &str) -> Result<Model, String> {
        assert!(PANDA.contains(from), "{from}");
        Model::from_urdf_str(&PANDA.replacen(from, to, 1)).map_err(|e| e.to_string())
    }

    #[test]
    fn physically_impossible_numbers_are_refused_naming_the_link_or_joint() {
        let mass = r#"<mass value="4.970684"/>"#;
        let origin = r#"<origin xyz="0.0 0.0 0.333" rpy="0.0 0 0"/>"#;
        let cases = [
            (mass, r#"<mass value="0"/>"#, "panda_link1", "mass 0"),
            (mass, r#"<mass value="1e300"/>"#, "panda_link1", "mass 1e300"),
            (mass, r#"<mass value="nan"/>"#, "panda_link1", "mass NaN"),
            (r#"ixx="0.70337""#, r#"ixx="-1""#, "panda_link1", "semi-definite"),
            (r#"ixx="0.70337""#, r#"ixx="5""#, "panda_link1", "triangle"),
            (
                origin,
                r#"<origin xyz="0 nan 0.333" rpy="0 0 0"/>"#,
                "panda_joint1",
                "not finite",
            ),
            (
                origin,
                r#"<origin xyz="0 0 1e400" rpy="0 0 0"/>"#,
                "panda_joint1",
                "not finite",
            ),
            (
                origin,
                r#"<origin xyz="0 0 333" rpy="0 0 0"/>"#,
                "panda_joint1",
                "farther",
            ),
            (r#"lower="-2.8973""#, r#"lower="3""#, "panda_joint1", "lower <= upper"),
            (
                r#"velocity="2.175""#,
                r#"velocity="-2.175""#,
                "panda_joint1",
                "velocity limit",
            ),
            (r#"effort="87.0""#, r#"effort="0""#, "panda_joint1", "effort limit"),
        ];
        for (from, to, name, why) in cases {
            let e = panda_with(from, to).expect_err(to);
            assert!(e.contains(&format!("`{name}`")) && e.contains(why), "{to}: {e}");
        }
    }

    #[test]
    fn deep_nesting_is_refused_before_it_is_parsed() {
        let deep = format!(
            "<robot name=\"t\">{}{}</robot>",
            "<a>".repeat(100_000),
            "</a>".repeat(100_000)
        );
        let e = Model::from_urdf_str(&deep).unwrap_err().to_string();
        assert!(e.contains("nested 100001 deep"), "{e}");
        assert_eq!(element_depth(PANDA), 3);
        assert_eq!(
            element_depth("<?xml version=\"1.0\"?><!-- <a><b> --><r><s/><t></t></r>"),
            2
        );
    }

    #[test]
    fn a_floating_joint_is_refused_by_name() {
        let s = urdf(
            r#"<joint name="free" type="floating"><parent link="a"/><child link="b"/></joint>"#,
            r#"<link name="a"/><link name="b"/>"#,
        );
        let e = Model::from_urdf_str(&s).unwrap_err().to_string();
        assert!(e.contains("`free`") && e.contains("only revolute"), "{e}");
    }

    #[test]
    fn a_joint_naming_a_missing_link_is_refused() {
        let s = urdf(
            r#"<joint name="j" type="revolute"><parent link="a"/><child link="ghost"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>"#,
            r#"<link name="a"/>"#,
        );
        let e = Model::from_urdf_str(&s).unwrap_err().to_string();
        assert!(e.contains("`j`") && e.contains("`ghost`"), "{e}");
    }

    #[test]
    fn two_roots_are_refused() {
        let s = urdf("", r#"<link name="a"/><link name="b"/>"#);
        let e = Model::from_urdf_str(&s).unwrap_err().to_string();
        assert!(e.contains("several root links"), "{e}");
    }

    #[test]
    fn a_zero_axis_is_refused() {
        let s = urdf(
            r#"<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 0"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint>"#,
            r#"<link name="a"/><link name="b"/>"#,
        );
        let e = Model::from_urdf_str(&s).unwrap_err().to_string();
        assert!(e.contains("joint `j`") && e.contains("axis"), "{e}");
    }

    #[test]
    fn the_mobile_base_carries_the_arm() {
        let arm = Model::from_urdf_str(PANDA).unwrap();
        let base = MobileBase {
            mount: Se3::translation(Vector3::new(0.1, 0.0, 0.4)),
            inertia: Inertia {
                mass: 40.0,
                com: Vector3::zeros(),
                inertia: Matrix3::identity(),
            },
            velocity_limits: [1.5, 1.5, 3.0],
        };
        let wb = arm.on_mobile_base(&base).unwrap();
        assert_eq!(wb.nv(), 10);
        let names: Vec<&str> = wb.joints[1..4].iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names, BASE_JOINTS);
        assert_eq!(wb.joints[4].parent, 3);
        assert_eq!(wb.joints[4].placement.translation.z, 0.4 + 0.333);
        assert!((wb.joints[3].inertia.mass - 40.0).abs() < 1e-12);
        assert_eq!(wb.frames[wb.frame_id("panda_link0").unwrap()].joint, 3);
        assert_eq!(wb.frames[wb.frame_id("panda_hand_tcp").unwrap()].joint, 10);
        let again = wb.on_mobile_base(&base).unwrap_err();
        assert!(
            matches!(again, ModelError::DuplicateFrame(ref n) if n == WORLD_FRAME),
            "{again}"
        );
    }

    #[test]
    fn malformed_xml_is_a_read_error() {
        assert!(matches!(Model::from_urdf_str("<robot"), Err(ModelError::Read { .. })));
    }
}
