//! The goal mapping of the paper's section III-A. A 6D end-effector goal becomes the base's
//! 3D goal by keeping the end effector's pose relative to the base as it is now
//! (`wT_b_goal = wT_ee_goal (bT_ee)^-1`, projected on x, y, yaw); the base's waypoints come
//! back as end-effector waypoints with that same relative pose for x, y and yaw, and roll,
//! pitch and z kept as the end effector's are at the start; the end-effector goal is
//! appended, so that it is reached exactly.

use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// A pose as x, y, z (m), roll, pitch, yaw (rad, fixed axes X then Y then Z).
pub type Pose6 = [f64; 6];

fn iso(p: &Pose6) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_euler_angles(p[3], p[4], p[5]),
    )
}

fn planar(x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

fn yaw_of(r: &UnitQuaternion<f64>) -> f64 {
    // The heading of the rotated x axis in the plane.
    let x = r * Vector3::x();
    x.y.atan2(x.x)
}

/// `pose` (world) in the frame of the base at `base` (x, y, yaw): the same point and
/// orientation seen from the base.
pub fn in_base_frame(pose: &Pose6, base: &[f64; 3]) -> Pose6 {
    let (s, c) = base[2].sin_cos();
    let (dx, dy) = (pose[0] - base[0], pose[1] - base[1]);
    let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -base[2])
        * UnitQuaternion::from_euler_angles(pose[3], pose[4], pose[5]);
    let (r, p, y) = q.euler_angles();
    [c * dx + s * dy, -s * dx + c * dy, pose[2], r, p, y]
}

/// The end effector's pose relative to the base, from both in the world.
pub fn relative(base: &[f64; 3], ee: &Pose6) -> Isometry3<f64> {
    planar(base[0], base[1], base[2]).inverse() * iso(ee)
}

/// The base goal (x, y, yaw) for the end-effector goal, keeping `base_t_ee`.
pub fn base_goal(ee_goal: &Pose6, base_t_ee: &Isometry3<f64>) -> [f64; 3] {
    let b = iso(ee_goal) * base_t_ee.inverse();
    [b.translation.x, b.translation.y, yaw_of(&b.rotation)]
}

/// The end-effector waypoints of the base's waypoints into `out` (cleared first): x, y and
/// yaw from the base pose composed with `base_t_ee`, z, roll and pitch from `ee_start`; then
/// `ee_goal`.
pub fn ee_waypoints(
    base_path: &[[f64; 3]],
    base_t_ee: &Isometry3<f64>,
    ee_start: &Pose6,
    ee_goal: &Pose6,
    out: &mut Vec<Pose6>,
) {
    out.clear();
    let mut last_yaw = ee_start[5];
    for b in base_path {
        let e = planar(b[0], b[1], b[2]) * base_t_ee;
        let mut yaw = yaw_of(&e.rotation);
        // Continuous yaw along the path.
        yaw = last_yaw + (yaw - last_yaw + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
            - std::f64::consts::PI;
        last_yaw = yaw;
        out.push([
            e.translation.x,
            e.translation.y,
            ee_start[2],
            ee_start[3],
            ee_start[4],
            yaw,
        ]);
    }
    let mut goal = *ee_goal;
    goal[5] = last_yaw + (goal[5] - last_yaw + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
        - std::f64::consts::PI;
    out.push(goal);
}

/// Roll, pitch, yaw of a rotation matrix (fixed axes), for building `Pose6` values.
pub fn rpy(r: &Rotation3<f64>) -> [f64; 3] {
    let (roll, pitch, yaw) = r.euler_angles();
    [roll, pitch, yaw]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_base_goal_keeps_the_relative_pose_and_maps_back_to_the_goal() {
        let base = [1.0, 2.0, 0.3];
        let ee = [1.6, 2.3, 0.9, 3.0, 0.1, 0.5];
        let rel = relative(&base, &ee);
        // An end-effector goal elsewhere, with the same roll and pitch.
        let goal = [6.0, -1.0, 0.9, 3.0, 0.1, 2.0];
        let b = base_goal(&goal, &rel);
        let back = planar(b[0], b[1], b[2]) * rel;
        assert!((back.translation.x - goal[0]).abs() < 1e-9 && (back.translation.y - goal[1]).abs() < 1e-9);
        assert!((yaw_of(&back.rotation) - yaw_of(&iso(&goal).rotation)).abs() < 1e-9);
        let mut out = Vec::new();
        ee_waypoints(&[base, [3.0, 1.0, 1.0], b], &rel, &ee, &goal, &mut out);
        assert_eq!(out.len(), 4);
        // The first waypoint is where the end effector is; z, roll, pitch kept; the goal last.
        assert!((out[0][0] - ee[0]).abs() < 1e-9 && (out[0][1] - ee[1]).abs() < 1e-9);
        assert!(out[1][2] == ee[2] && out[1][3] == ee[3] && out[1][4] == ee[4]);
        assert!((out[2][0] - goal[0]).abs() < 1e-9 && (out[2][1] - goal[1]).abs() < 1e-9);
        assert_eq!(&out[3][..5], &goal[..5]);
    }
}
