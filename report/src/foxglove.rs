//! The recording's 3D scene in Foxglove's well-known message types (JSON encoding): frame
//! transforms, scene entities, the laser scan, the costmap grid, and the robot's model as a
//! URDF whose visuals are drawn from its kinematics. The schemas are Foxglove's published
//! ones (`report/schemas/foxglove/`, from the npm package `@foxglove/schemas`), as they are.

use moca_model::spatial::Se3;
use moca_model::Model;
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use serde_json::{json, Value};
use std::fmt::Write as _;

/// `foxglove.FrameTransforms`, as Foxglove publishes it.
pub const FRAME_TRANSFORMS: &str = include_str!("../schemas/foxglove/FrameTransforms.json");
/// `foxglove.SceneUpdate`.
pub const SCENE_UPDATE: &str = include_str!("../schemas/foxglove/SceneUpdate.json");
/// `foxglove.LaserScan`.
pub const LASER_SCAN: &str = include_str!("../schemas/foxglove/LaserScan.json");
/// `foxglove.Grid`.
pub const GRID: &str = include_str!("../schemas/foxglove/Grid.json");

/// Foxglove's `time`: whole seconds and nanoseconds.
pub fn time(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

/// `v` rounded to `digits` decimals, as JSON (a value not finite is `null`).
pub fn num(v: f64, digits: i32) -> Value {
    if !v.is_finite() {
        return Value::Null;
    }
    let scale = 10f64.powi(digits);
    let r = (v * scale).round() / scale;
    // Whole numbers print without a fraction, the rest with at most `digits` decimals.
    serde_json::Number::from_f64(if r == 0.0 { 0.0 } else { r }).map_or(Value::Null, Value::Number)
}

fn vec3(v: [f64; 3]) -> Value {
    json!({ "x": num(v[0], 5), "y": num(v[1], 5), "z": num(v[2], 5) })
}

fn quat(q: &UnitQuaternion<f64>) -> Value {
    json!({ "x": num(q.i, 6), "y": num(q.j, 6), "z": num(q.k, 6), "w": num(q.w, 6) })
}

/// A pose at `xyz` turned by `yaw` about z.
pub fn pose_xy_yaw(xyz: [f64; 3], yaw: f64) -> Value {
    json!({
        "position": vec3(xyz),
        "orientation": quat(&UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)),
    })
}

/// A `foxglove.FrameTransform` of `child` in `parent` at `ns`.
pub fn transform(ns: u64, parent: &str, child: &str, t: &Se3) -> Value {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(t.rotation));
    json!({
        "timestamp": time(ns),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": vec3([t.translation.x, t.translation.y, t.translation.z]),
        "rotation": quat(&q),
    })
}

/// The planar pose (x, y, yaw) as a transform.
pub fn planar(p: [f64; 3]) -> Se3 {
    Se3::from_xyz_rpy([p[0], p[1], 0.0], [0.0, 0.0, p[2]])
}

/// An RGBA colour.
pub fn colour(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({ "r": r, "g": g, "b": b, "a": a })
}

/// The lists of primitives a `foxglove.SceneEntity` has, every one required.
const PRIMITIVES: [&str; 8] = [
    "arrows",
    "cubes",
    "spheres",
    "cylinders",
    "lines",
    "triangles",
    "texts",
    "models",
];

/// A `foxglove.SceneEntity` with its primitives (each list named as the schema names it).
pub fn entity(ns: u64, frame: &str, id: &str, primitives: Value) -> Value {
    let mut e = json!({
        "timestamp": time(ns),
        "frame_id": frame,
        "id": id,
        "lifetime": { "sec": 0, "nsec": 0 },
        "frame_locked": false,
        "metadata": [],
    });
    if let Some(e) = e.as_object_mut() {
        for kind in PRIMITIVES {
            e.insert(kind.into(), primitives.get(kind).cloned().unwrap_or_else(|| json!([])));
        }
    }
    e
}

/// A line primitive through `points` (x, y, z): a strip, or with `closed` a loop.
pub fn line(points: &[[f64; 3]], thickness: f64, colour: Value, closed: bool) -> Value {
    json!({
        "type": if closed { 1 } else { 0 },
        "pose": pose_xy_yaw([0.0; 3], 0.0),
        "thickness": thickness,
        "scale_invariant": false,
        "points": points.iter().map(|p| vec3(*p)).collect::<Vec<_>>(),
        "color": colour,
        "colors": [],
        "indices": [],
    })
}

/// Separate segments: points 0-1, 2-3, ...
pub fn segments(points: &[[f64; 3]], thickness: f64, colour: Value) -> Value {
    let mut l = line(points, thickness, colour, false);
    l["type"] = json!(2);
    l
}

/// A circle of `radius` about (x, y) at height `z`, as a closed line.
pub fn circle(centre: [f64; 2], radius: f64, z: f64, thickness: f64, colour: Value) -> Value {
    let points: Vec<[f64; 3]> = (0..48)
        .map(|k| {
            let a = k as f64 / 48.0 * std::f64::consts::TAU;
            [centre[0] + radius * a.cos(), centre[1] + radius * a.sin(), z]
        })
        .collect();
    line(&points, thickness, colour, true)
}

/// A cube primitive.
pub fn cube(pose: Value, size: [f64; 3], colour: Value) -> Value {
    json!({ "pose": pose, "size": vec3(size), "color": colour })
}

/// A cylinder primitive standing on its base at `pose` (height along z).
pub fn cylinder(pose: Value, diameter: f64, height: f64, colour: Value) -> Value {
    json!({
        "pose": pose,
        "size": vec3([diameter, diameter, height]),
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": colour,
    })
}

/// A sphere primitive.
pub fn sphere(at: [f64; 3], diameter: f64, colour: Value) -> Value {
    json!({ "pose": pose_xy_yaw(at, 0.0), "size": vec3([diameter; 3]), "color": colour })
}

/// A text primitive at `at`, facing the viewer.
pub fn text(at: [f64; 3], text: &str, size: f64, colour: Value) -> Value {
    json!({
        "pose": pose_xy_yaw(at, 0.0),
        "billboard": true,
        "font_size": size,
        "scale_invariant": false,
        "color": colour,
        "text": text,
    })
}

/// Standard base64 of `bytes` (RFC 4648, with padding), as JSON carries Foxglove's `bytes`.
pub fn base64(bytes: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [chunk[0], *chunk.get(1).unwrap_or(&0), *chunk.get(2).unwrap_or(&0)];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for k in 0..4 {
            if k <= chunk.len() {
                s.push(ALPHABET[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// The frame of each of `model`'s frames but the root, and its parent frame, as the recording's
/// transforms and the display URDF both name them: a moving joint's link hangs from the link of
/// its parent joint, a fixed frame (the flange, the hand, the TCP) from its joint's link.
pub fn frame_tree(model: &Model) -> Vec<(usize, usize)> {
    let link_of_joint = |j: usize| model.frames.iter().position(|f| f.joint == j);
    model
        .frames
        .iter()
        .enumerate()
        .filter_map(|(k, f)| {
            let own = link_of_joint(f.joint)?;
            let parent = if own == k {
                if f.joint == 0 {
                    return None;
                }
                link_of_joint(model.joints[f.joint].parent)?
            } else {
                own
            };
            Some((k, parent))
        })
        .collect()
}

fn rpy(r: &Rotation3<f64>) -> [f64; 3] {
    let (roll, pitch, yaw) = r.euler_angles();
    [roll, pitch, yaw]
}

fn origin(t: &Se3) -> String {
    let r = rpy(&Rotation3::from_matrix_unchecked(t.rotation));
    format!(
        "<origin xyz=\"{:.6} {:.6} {:.6}\" rpy=\"{:.6} {:.6} {:.6}\"/>",
        t.translation.x, t.translation.y, t.translation.z, r[0], r[1], r[2]
    )
}

/// A cylinder visual from the frame's origin to `to` (in the frame), `radius` thick.
fn bone(to: Vector3<f64>, radius: f64) -> String {
    let length = to.norm();
    if length < 1e-3 {
        return String::new();
    }
    let (pitch, yaw) = (to.x.hypot(to.y).atan2(to.z), to.y.atan2(to.x));
    let mid = to * 0.5;
    format!(
        "<visual><origin xyz=\"{:.6} {:.6} {:.6}\" rpy=\"0 {pitch:.6} {yaw:.6}\"/><geometry><cylinder radius=\"{radius}\" length=\"{length:.6}\"/></geometry><material name=\"arm\"/></visual>",
        mid.x, mid.y, mid.z
    )
}

/// The robot as a URDF for Foxglove's 3D panel: the base as a box of its footprint, the arm's
/// links as cylinders between their joints (the kinematic tree of [`frame_tree`] at q = 0,
/// `panda_link0` on `base_link` at `arm_mount`), the camera and the laser as small boxes.
/// Frame names are those of the recording's transforms.
pub fn display_urdf(model: &Model, arm_mount: &Se3, footprint: [f64; 2], camera: &Se3, laser: &Se3) -> String {
    let tree = frame_tree(model);
    // Each frame's placement in its parent, at q = 0.
    let mut data = moca_model::Data::new(model);
    moca_model::algorithms::forward_kinematics(model, &mut data, &vec![0.0; model.nv()]);
    moca_model::algorithms::update_frame_placements(model, &mut data);
    let at = |k: usize| moca_model::algorithms::frame_placement(model, &data, k);
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<robot name=\"moca\">\n<material name=\"arm\"><color rgba=\"0.9 0.9 0.92 1\"/></material>\n\
         <material name=\"base\"><color rgba=\"0.25 0.3 0.35 1\"/></material>\n\
         <material name=\"sensor\"><color rgba=\"0.1 0.1 0.1 1\"/></material>\n",
    );
    let _ = writeln!(
        s,
        "<link name=\"base_link\"><visual><origin xyz=\"0 0 0.2\" rpy=\"0 0 0\"/><geometry><box size=\"{} {} 0.4\"/></geometry><material name=\"base\"/></visual></link>",
        footprint[0], footprint[1]
    );
    for (name, mount, size) in [("camera", camera, "0.05 0.16 0.05"), ("laser", laser, "0.08 0.08 0.08")] {
        let _ = writeln!(
            s,
            "<link name=\"{name}\"><visual><geometry><box size=\"{size}\"/></geometry><material name=\"sensor\"/></visual></link>\n\
             <joint name=\"{name}_mount\" type=\"fixed\"><parent link=\"base_link\"/><child link=\"{name}\"/>{}</joint>",
            origin(mount)
        );
    }
    for (k, f) in model.frames.iter().enumerate() {
        let radius = if f.name.contains("finger") { 0.012 } else { 0.055 };
        let bones: String = tree
            .iter()
            .filter(|(_, parent)| *parent == k)
            .map(|(child, _)| bone(at(k).inverse().compose(&at(*child)).translation, radius))
            .collect();
        let _ = writeln!(s, "<link name=\"{}\">{bones}</link>", f.name);
    }
    let root = &model.frames[0].name;
    let _ = writeln!(
        s,
        "<joint name=\"arm_mount\" type=\"fixed\"><parent link=\"base_link\"/><child link=\"{root}\"/>{}</joint>",
        origin(arm_mount)
    );
    for (child, parent) in &tree {
        let (c, p) = (&model.frames[*child], &model.frames[*parent]);
        let placement = at(*parent).inverse().compose(&at(*child));
        let moving = c.joint != p.joint && c.joint != 0;
        let axis = match &model.joints[c.joint].kind {
            moca_model::model::JointKind::Revolute(a) | moca_model::model::JointKind::Prismatic(a) => **a,
        };
        let (kind, limits) = if moving {
            let (lo, hi) = model.joints[c.joint].position_limits;
            (
                "revolute",
                format!("<limit lower=\"{lo}\" upper=\"{hi}\" effort=\"100\" velocity=\"3\"/>"),
            )
        } else {
            ("fixed", String::new())
        };
        let _ = writeln!(
            s,
            "<joint name=\"{}_joint\" type=\"{kind}\"><parent link=\"{}\"/><child link=\"{}\"/>{}<axis xyz=\"{} {} {}\"/>{limits}</joint>",
            c.name,
            p.name,
            c.name,
            origin(&placement),
            axis.x,
            axis.y,
            axis.z
        );
    }
    s.push_str("</robot>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_is_rfc_4648() {
        // RFC 4648, section 10.
        for (plain, coded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(plain.as_bytes()), coded);
        }
    }

    #[test]
    fn the_frame_tree_reaches_every_frame_from_the_root_and_the_urdf_draws_it() {
        let model = Model::from_urdf_str(moca_model::config::PANDA_URDF).unwrap();
        let tree = frame_tree(&model);
        assert_eq!(
            tree.len(),
            model.frames.len() - 1,
            "every frame but the root has a parent"
        );
        for (child, _) in &tree {
            let mut k = *child;
            for _ in 0..model.frames.len() {
                match tree.iter().find(|(c, _)| *c == k) {
                    Some((_, p)) => k = *p,
                    None => break,
                }
            }
            assert_eq!(k, 0, "{} does not reach the root", model.frames[*child].name);
        }
        let urdf = display_urdf(
            &model,
            &Se3::identity(),
            [0.6, 0.55],
            &Se3::identity(),
            &Se3::identity(),
        );
        // The display model reads back as a model with the same moving joints.
        let back = Model::from_urdf_str(&urdf).unwrap();
        assert_eq!(back.nv(), model.nv());
        assert!(urdf.matches("<cylinder").count() >= 8, "{urdf}");
    }

    #[test]
    fn a_bone_points_along_its_vector() {
        let to = Vector3::new(0.1f64, -0.2, 0.3);
        let (pitch, yaw) = (to.x.hypot(to.y).atan2(to.z), to.y.atan2(to.x));
        let r = Rotation3::from_euler_angles(0.0, pitch, yaw);
        let z = r * Vector3::z();
        assert!((z - to.normalize()).norm() < 1e-12, "{z}");
    }
}
