//! Stereo calibrations from the files users have: a ROS `camera_info` YAML per camera, or a
//! KITTI `calib_cam_to_cam.txt`; and the calibration in the robot's base frame from the
//! cameras' `camera_info` and where the left camera is mounted on the base.

use crate::devices::StereoCalibration;
use crate::file::{format_error, read, FileError};
use nalgebra::{Matrix3, Matrix3x4, Rotation3, Vector3};
use serde::Deserialize;
use std::path::Path;

/// A ROS `camera_info` YAML's 3x4 `projection_matrix`.
pub fn parse_ros_camera_info(text: &str, path: &Path) -> Result<[[f64; 4]; 3], FileError> {
    let docs = yaml_rust2::YamlLoader::load_from_str(text).map_err(|e| format_error(path, format!("not YAML: {e}")))?;
    let doc = docs.first().ok_or_else(|| format_error(path, "empty file"))?;
    let p = &doc["projection_matrix"];
    if p.is_badvalue() {
        return Err(format_error(path, "no `projection_matrix`"));
    }
    let (rows, cols) = (p["rows"].as_i64(), p["cols"].as_i64());
    if rows != Some(3) || cols != Some(4) {
        return Err(format_error(
            path,
            format!("`projection_matrix` is {rows:?} x {cols:?}, not 3 x 4"),
        ));
    }
    let data = p["data"]
        .as_vec()
        .ok_or_else(|| format_error(path, "`projection_matrix.data` is not a list"))?;
    if data.len() != 12 {
        return Err(format_error(
            path,
            format!("`projection_matrix.data` has {} numbers, not 12", data.len()),
        ));
    }
    let mut m = [[0.0; 4]; 3];
    for (k, d) in data.iter().enumerate() {
        let x = d
            .as_f64()
            .or_else(|| d.as_i64().map(|i| i as f64))
            .filter(|x| x.is_finite())
            .ok_or_else(|| format_error(path, format!("`projection_matrix.data[{k}]` is not a finite number")))?;
        m[k / 4][k % 4] = x;
    }
    check_projection(&m, path, "projection_matrix")?;
    Ok(m)
}

/// A rectified camera's projection `m` (named `key` in `path`): focal lengths in (0, 1e5] px
/// and the last row [0, 0, 1, 0].
fn check_projection(m: &[[f64; 4]; 3], path: &Path, key: &str) -> Result<(), FileError> {
    for (k, name) in [(0, "fx"), (1, "fy")] {
        let f = m[k][k];
        if !(f > 0.0 && f <= 1e5) {
            return Err(format_error(
                path,
                format!("`{key}` {name} = {f}: a focal length in (0, 1e5] px"),
            ));
        }
    }
    if m[2] != [0.0, 0.0, 1.0, 0.0] {
        return Err(format_error(
            path,
            format!(
                "`{key}`'s last row is {:?}, not [0, 0, 1, 0] (a rectified camera's)",
                m[2]
            ),
        ));
    }
    Ok(())
}

/// The two 3x4 matrices `left_key` and `right_key` (e.g. `P_rect_00`, `P_rect_01`) of a
/// KITTI calibration text (`key: 12 numbers` per line).
pub fn parse_kitti(text: &str, path: &Path, left_key: &str, right_key: &str) -> Result<[[[f64; 4]; 3]; 2], FileError> {
    let find = |key: &str| -> Result<[[f64; 4]; 3], FileError> {
        let line = text
            .lines()
            .find_map(|l| l.strip_prefix(key).and_then(|rest| rest.strip_prefix(':')))
            .ok_or_else(|| format_error(path, format!("no `{key}:` line")))?;
        let numbers: Vec<f64> = line
            .split_whitespace()
            .map(|t| t.parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect::<Option<Vec<f64>>>()
            .ok_or_else(|| format_error(path, format!("`{key}` has a value that is not a finite number")))?;
        if numbers.len() != 12 {
            return Err(format_error(
                path,
                format!("`{key}` has {} numbers, not 12 (3 x 4)", numbers.len()),
            ));
        }
        let mut m = [[0.0; 4]; 3];
        for (k, x) in numbers.into_iter().enumerate() {
            m[k / 4][k % 4] = x;
        }
        Ok(m)
    };
    Ok([find(left_key)?, find(right_key)?])
}

/// A stereo calibration from files: a KITTI text, or a ROS YAML per camera.
pub fn read_calibration(left: &Path, right: Option<&Path>, size: [u32; 2]) -> Result<StereoCalibration, FileError> {
    let yaml = |p: &Path| matches!(p.extension().and_then(|e| e.to_str()), Some("yaml" | "yml"));
    let [p_left, p_right] = match right {
        Some(r) if yaml(left) && yaml(r) => [
            parse_ros_camera_info(&read(left)?, left)?,
            parse_ros_camera_info(&read(r)?, r)?,
        ],
        Some(r) => {
            return Err(format_error(
                r,
                "a right-camera file goes with ROS camera_info YAML (.yaml) files",
            ));
        }
        None if yaml(left) => {
            return Err(format_error(
                left,
                "a ROS camera_info YAML needs the right camera's too",
            ))
        }
        None => parse_kitti(&read(left)?, left, "P_rect_00", "P_rect_01")?,
    };
    Ok(StereoCalibration { p_left, p_right, size })
}

/// A ROS `camera_info` YAML's image size (`image_width`, `image_height`).
pub fn parse_ros_image_size(text: &str, path: &Path) -> Result<[u32; 2], FileError> {
    let docs = yaml_rust2::YamlLoader::load_from_str(text).map_err(|e| format_error(path, format!("not YAML: {e}")))?;
    let doc = docs.first().ok_or_else(|| format_error(path, "empty file"))?;
    let side = |key: &str| {
        doc[key]
            .as_i64()
            .and_then(|v| u32::try_from(v).ok())
            .filter(|v| *v > 0)
            .ok_or_else(|| format_error(path, format!("`{key}` is not a positive whole number of pixels")))
    };
    Ok([side("image_width")?, side("image_height")?])
}

/// Where the stereo camera is on the robot (`[camera]` of moca.toml): the left camera's optical
/// centre in the base frame and the direction it looks.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraMount {
    /// The left camera's optical centre in the base frame (m).
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw of the viewing direction from the base's x axis (rad).
    pub rpy: [f64; 3],
}

/// The rotation from the base's axes (x forward, y left, z up) to the optical axes of a camera
/// looking along `rpy` from the base's x axis (z along the view, x to its right, y down).
fn optical_from_base(rpy: &[f64; 3]) -> Matrix3<f64> {
    let axes = Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0);
    let view = Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]);
    axes * view.matrix().transpose()
}

/// The calibration in the base frame of a stereo pair whose `camera_info` projections are
/// `p_left` and `p_right` (in the left camera's rectified optical frame, as ROS gives them:
/// `P_left = K [I | 0]`, `P_right = K [I | (-B, 0, 0)]` for a baseline B), the left camera
/// mounted at `mount`: `P_base = P [R | -R c]`, with R the rotation from the base's axes to the
/// optical ones and c the left optical centre.
pub fn in_base_frame(
    p_left: &[[f64; 4]; 3],
    p_right: &[[f64; 4]; 3],
    size: [u32; 2],
    mount: &CameraMount,
) -> StereoCalibration {
    let r = optical_from_base(&mount.rpy);
    let t = -(r * Vector3::from(mount.xyz));
    let mut rt = Matrix3x4::zeros();
    rt.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    rt.set_column(3, &t);
    let mut extrinsic = nalgebra::Matrix4::identity();
    extrinsic.fixed_view_mut::<3, 4>(0, 0).copy_from(&rt);
    let base = |p: &[[f64; 4]; 3]| {
        let m = Matrix3x4::from_fn(|i, j| p[i][j]) * extrinsic;
        let mut out = [[0.0; 4]; 3];
        for (i, row) in out.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = m[(i, j)];
            }
        }
        out
    };
    StereoCalibration {
        p_left: base(p_left),
        p_right: base(p_right),
        size,
    }
}

/// The optical centre of the camera with projection `p`: the point it maps to nothing,
/// `P [c; 1] = 0`; `None` when `p`'s left 3x3 block is singular (no finite centre).
pub fn optical_centre(p: &[[f64; 4]; 3]) -> Option<[f64; 3]> {
    let m = Matrix3::from_fn(|i, j| p[i][j]);
    let p4 = Vector3::new(p[0][3], p[1][3], p[2][3]);
    let c = m.try_inverse()? * -p4;
    Some([c.x, c.y, c.z])
}

/// The left camera's image x axis in the frame its projection maps from: the first row of `R`
/// in `P = K [R | t]`, by Gram-Schmidt on the rows of `K R` from the last (`K` upper
/// triangular with positive focal lengths).
fn image_x_axis(p: &[[f64; 4]; 3]) -> Option<Vector3<f64>> {
    let row = |i: usize| Vector3::new(p[i][0], p[i][1], p[i][2]);
    let r3 = row(2).try_normalize(1e-12)?;
    let m2 = row(1);
    let r2 = (m2 - r3 * m2.dot(&r3)).try_normalize(1e-12)?;
    let m1 = row(0);
    (m1 - r2 * m1.dot(&r2) - r3 * m1.dot(&r3)).try_normalize(1e-12)
}

/// The stereo baseline (m): how far the right camera's optical centre lies along the left
/// camera's image x axis. Positive for a pair given in order; negative for left and right
/// swapped, near zero for one camera given twice; `None` for a projection with no centre.
pub fn stereo_baseline(cal: &StereoCalibration) -> Option<f64> {
    let (cl, cr) = (optical_centre(&cal.p_left)?, optical_centre(&cal.p_right)?);
    Some((Vector3::from(cr) - Vector3::from(cl)).dot(&image_x_axis(&cal.p_left)?))
}

/// The shortest baseline taken as two cameras (m): below it, one camera given twice.
pub const MIN_BASELINE: f64 = 1e-3;

/// What makes a stereo calibration unusable although it reads: its baseline (`None` when it
/// is usable).
pub fn implausible_baseline(cal: &StereoCalibration) -> Option<String> {
    match stereo_baseline(cal) {
        Some(b) if b >= MIN_BASELINE => None,
        Some(b) if b <= -MIN_BASELINE => Some(format!(
            "the baseline is {b:.3} m: the right camera is to the left camera's left (left and right swapped?)"
        )),
        Some(b) => Some(format!("the baseline is {b:.4} m: the same camera given twice?")),
        None => Some("a projection matrix with no optical centre".into()),
    }
}

/// The stereo calibration in the base frame from a ROS `camera_info` YAML per camera and the
/// mount; the image size from the left camera's file (both must agree).
pub fn read_mounted(left: &Path, right: &Path, mount: &CameraMount) -> Result<StereoCalibration, FileError> {
    mounted((&read(left)?, left), (&read(right)?, right), mount)
}

/// One camera's ROS `camera_info` text: its projection (checked as [`parse_ros_camera_info`]
/// does) and its image size, the principal point inside the image.
pub fn camera_info(text: &str, path: &Path) -> Result<([[f64; 4]; 3], [u32; 2]), FileError> {
    let size = parse_ros_image_size(text, path)?;
    let p = parse_ros_camera_info(text, path)?;
    let (cx, cy) = (p[0][2], p[1][2]);
    if !((0.0..=size[0] as f64).contains(&cx) && (0.0..=size[1] as f64).contains(&cy)) {
        return Err(format_error(
            path,
            format!(
                "the principal point ({cx}, {cy}) px is outside the {} x {} image",
                size[0], size[1]
            ),
        ));
    }
    Ok((p, size))
}

/// [`read_mounted`] on the files' texts (each with the path that names it in errors).
pub fn mounted(left: (&str, &Path), right: (&str, &Path), mount: &CameraMount) -> Result<StereoCalibration, FileError> {
    let ((l, left), (r, right)) = (left, right);
    let (p_left, size) = camera_info(l, left)?;
    let (p_right, right_size) = camera_info(r, right)?;
    if right_size != size {
        return Err(format_error(
            right,
            format!("its image size differs from {}'s", left.display()),
        ));
    }
    if !mount.xyz.iter().chain(&mount.rpy).all(|v| v.is_finite()) {
        return Err(format_error(left, "the camera's mount is not finite"));
    }
    let cal = in_base_frame(&p_left, &p_right, size, mount);
    // Left and right swapped (or one camera given twice) is a calibration the vision cannot
    // use.
    match implausible_baseline(&cal) {
        None => Ok(cal),
        Some(why) => Err(format_error(right, why)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const F: f64 = 1000.0;
    const B: f64 = 0.2;

    fn rig(rpy: [f64; 3]) -> StereoCalibration {
        let k = |tx: f64| [[F, 0.0, 640.0, tx], [0.0, F, 480.0, 0.0], [0.0, 0.0, 1.0, 0.0]];
        in_base_frame(
            &k(0.0),
            &k(-F * B),
            [1280, 960],
            &CameraMount {
                xyz: [0.3, 0.1, 1.2],
                rpy,
            },
        )
    }

    fn project(p: &[[f64; 4]; 3], x: [f64; 3]) -> [f64; 2] {
        let h = |r: usize| p[r][0] * x[0] + p[r][1] * x[1] + p[r][2] * x[2] + p[r][3];
        [h(0) / h(2), h(1) / h(2)]
    }

    #[test]
    fn a_point_ahead_of_a_level_camera_projects_as_a_pinhole_does() {
        let cal = rig([0.0; 3]);
        // 3 m ahead of the left camera, 0.5 m to its left and 0.3 m above it.
        let p = [3.3, 0.6, 1.5];
        let [u, v] = project(&cal.p_left, p);
        assert!((u - (640.0 - F * 0.5 / 3.0)).abs() < 1e-9 && (v - (480.0 - F * 0.3 / 3.0)).abs() < 1e-9);
        // The right camera sees it shifted by the disparity f B / Z.
        let [ur, vr] = project(&cal.p_right, p);
        assert!((u - ur - F * B / 3.0).abs() < 1e-9 && (vr - v).abs() < 1e-9);
        let c = optical_centre(&cal.p_right).unwrap();
        assert!((c[0] - 0.3).abs() < 1e-12 && (c[1] - (0.1 - B)).abs() < 1e-12 && (c[2] - 1.2).abs() < 1e-12);
    }

    #[test]
    fn swapped_cameras_are_refused_by_name() {
        let info = |tx: f64| {
            format!(
                "image_width: 1280\nimage_height: 960\nprojection_matrix:\n  rows: 3\n  cols: 4\n  data: [{F}, 0, 640, {tx}, 0, {F}, 480, 0, 0, 0, 1, 0]\n"
            )
        };
        let mount = CameraMount {
            xyz: [0.2, 0.0, 1.0],
            rpy: [0.0; 3],
        };
        let (l, r) = (info(0.0), info(-F * B));
        assert!(mounted((&l, Path::new("l.yaml")), (&r, Path::new("r.yaml")), &mount).is_ok());
        let e = mounted((&r, Path::new("r.yaml")), (&l, Path::new("l.yaml")), &mount)
            .unwrap_err()
            .to_string();
        assert!(e.contains("swapped") && e.contains("l.yaml"), "{e}");
        let small = l.replace("960", "480");
        let e = mounted((&l, Path::new("l.yaml")), (&small, Path::new("s.yaml")), &mount)
            .unwrap_err()
            .to_string();
        assert!(e.contains("s.yaml") && e.contains("size"), "{e}");
    }

    #[test]
    fn the_baseline_is_found_whatever_the_mount_and_its_sign_tells_a_swap() {
        for rpy in [[0.0; 3], [0.1, -0.2, 0.7], [0.0, 0.0, std::f64::consts::PI]] {
            let cal = rig(rpy);
            assert!((stereo_baseline(&cal).unwrap() - B).abs() < 1e-9, "{rpy:?}");
            assert_eq!(implausible_baseline(&cal), None);
            let swapped = StereoCalibration {
                p_left: cal.p_right,
                p_right: cal.p_left,
                ..cal
            };
            assert!((stereo_baseline(&swapped).unwrap() + B).abs() < 1e-9, "{rpy:?}");
            assert!(implausible_baseline(&swapped).unwrap().contains("swapped"));
            let twice = StereoCalibration {
                p_right: cal.p_left,
                ..cal
            };
            assert!(implausible_baseline(&twice).unwrap().contains("twice"));
        }
    }

    #[test]
    fn a_camera_turned_left_sees_to_the_left() {
        let cal = rig([0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        // 2 m to the base's left of the camera is straight ahead of it.
        let [u, v] = project(&cal.p_left, [0.3, 2.1, 1.2]);
        assert!((u - 640.0).abs() < 1e-9 && (v - 480.0).abs() < 1e-9);
    }

    #[test]
    fn impossible_projections_are_refused_naming_what_is_wrong() {
        const LEFT: &str = include_str!("../../config/cameras/rc_visard_160_left.yaml");
        const RIGHT: &str = include_str!("../../config/cameras/rc_visard_160_right.yaml");
        let p = "data: [1085.0, 0.0, 640.0, 0.0, 0.0, 1085.0, 480.0, 0.0, 0.0, 0.0, 1.0, 0.0]";
        assert!(LEFT.contains(p));
        let mount = CameraMount {
            xyz: [0.3, 0.1, 1.1],
            rpy: [0.0; 3],
        };
        let read = |left: &str| {
            mounted((left, Path::new("l.yaml")), (RIGHT, Path::new("r.yaml")), &mount).map_err(|e| e.to_string())
        };
        assert!(read(LEFT).is_ok());
        for (bad, why) in [
            (
                "data: [-1085.0, 0.0, 640.0, 0.0, 0.0, 1085.0, 480.0, 0.0, 0.0, 0.0, 1.0, 0.0]",
                "fx = -1085",
            ),
            (
                "data: [1085.0, 0.0, 640.0, 0.0, 0.0, 0.0, 480.0, 0.0, 0.0, 0.0, 1.0, 0.0]",
                "fy = 0",
            ),
            (
                "data: [1085.0, 0.0, 640.0, 0.0, 0.0, 1085.0, 480.0, 0.0, 0.0, 0.0, 2.0, 0.0]",
                "last row",
            ),
            (
                "data: [1085.0, 0.0, 9640.0, 0.0, 0.0, 1085.0, 480.0, 0.0, 0.0, 0.0, 1.0, 0.0]",
                "principal point",
            ),
        ] {
            let e = read(&LEFT.replace(p, bad)).expect_err(bad);
            assert!(e.contains("l.yaml") && e.contains(why), "{bad}: {e}");
        }
    }
}
