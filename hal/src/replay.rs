//! The camera's replay backend and the files users have: OpenPose `--write_json` output (one
//! file per frame and view, replayed in file-name order) and stereo calibrations from a ROS
//! `camera_info` YAML pair or a KITTI `calib_cam_to_cam.txt`. A file that cannot be read is
//! an error naming the file and what is wrong in it.

use crate::devices::{HalError, Skeleton2d, StereoCalibration, StereoCamera, StereoFrame, ViewDetections, KEYPOINTS};
use std::path::{Path, PathBuf};

/// A file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file could not be read.
    #[error("{path}: {reason}")]
    Io {
        /// File or directory.
        path: String,
        /// Why.
        reason: String,
    },
    /// The file's content is wrong.
    #[error("{path}: {reason}")]
    Format {
        /// File.
        path: String,
        /// What is wrong, naming the field.
        reason: String,
    },
}

fn format_error(path: &Path, reason: impl Into<String>) -> ReplayError {
    ReplayError::Format {
        path: path.display().to_string(),
        reason: reason.into(),
    }
}

fn read(path: &Path) -> Result<String, ReplayError> {
    std::fs::read_to_string(path).map_err(|e| ReplayError::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    })
}

/// One view's people from an OpenPose JSON text: `people[i].pose_keypoints_2d` must hold 75
/// numbers (BODY_25); people beyond the view's capacity are reported as an error, not dropped.
pub fn parse_openpose(text: &str, path: &Path) -> Result<ViewDetections, ReplayError> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| format_error(path, format!("not JSON: {e}")))?;
    let people = v
        .get("people")
        .and_then(|p| p.as_array())
        .ok_or_else(|| format_error(path, "no `people` array"))?;
    let mut out = ViewDetections::default();
    for (i, person) in people.iter().enumerate() {
        let kp = person
            .get("pose_keypoints_2d")
            .and_then(|k| k.as_array())
            .ok_or_else(|| format_error(path, format!("people[{i}] has no `pose_keypoints_2d` array")))?;
        if kp.len() != 3 * KEYPOINTS {
            return Err(format_error(
                path,
                format!(
                    "people[{i}].pose_keypoints_2d has {} numbers; BODY_25 has 75 (is this another model, e.g. COCO's 54?)",
                    kp.len()
                ),
            ));
        }
        let mut s: Skeleton2d = [[0.0; 3]; KEYPOINTS];
        for (k, value) in kp.iter().enumerate() {
            let x = value.as_f64().filter(|x| x.is_finite()).ok_or_else(|| {
                format_error(
                    path,
                    format!("people[{i}].pose_keypoints_2d[{k}] is not a finite number"),
                )
            })?;
            s[k / 3][k % 3] = x;
        }
        if let Some(k) = s.iter().position(|p| !(0.0..=1.0).contains(&p[2])) {
            return Err(format_error(
                path,
                format!("people[{i}] keypoint {k}: confidence {} outside [0, 1]", s[k][2]),
            ));
        }
        if !out.push(s) {
            return Err(format_error(
                path,
                format!("more than {} people in one view", crate::devices::MAX_PEOPLE),
            ));
        }
    }
    Ok(out)
}

/// A ROS `camera_info` YAML's 3x4 `projection_matrix`.
pub fn parse_ros_camera_info(text: &str, path: &Path) -> Result<[[f64; 4]; 3], ReplayError> {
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
    Ok(m)
}

/// The two 3x4 matrices `left_key` and `right_key` (e.g. `P_rect_00`, `P_rect_01`) of a
/// KITTI calibration text (`key: 12 numbers` per line).
pub fn parse_kitti(
    text: &str,
    path: &Path,
    left_key: &str,
    right_key: &str,
) -> Result<[[[f64; 4]; 3]; 2], ReplayError> {
    let find = |key: &str| -> Result<[[f64; 4]; 3], ReplayError> {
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
pub fn read_calibration(left: &Path, right: Option<&Path>, size: [u32; 2]) -> Result<StereoCalibration, ReplayError> {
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

/// The `*.json` files of a directory, in name order.
fn json_files(dir: &Path) -> Result<Vec<PathBuf>, ReplayError> {
    let entries = std::fs::read_dir(dir).map_err(|e| ReplayError::Io {
        path: dir.display().to_string(),
        reason: e.to_string(),
    })?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().and_then(|e| e.to_str()) == Some("json"))
        .collect();
    files.sort();
    Ok(files)
}

/// Replays OpenPose output: frame `k` is the `k`-th file of each directory, stamped
/// `k / rate_hz`. A frame whose file is malformed is returned as an error by `read_frame`
/// (the caller counts and skips it); the replay goes on with the next.
pub struct OpenPoseReplay {
    calibration: StereoCalibration,
    left: Vec<PathBuf>,
    right: Vec<PathBuf>,
    next: usize,
    period_ns: u64,
}

impl OpenPoseReplay {
    /// The replay of `left_dir` and `right_dir` (the same number of JSON files).
    pub fn new(
        calibration: StereoCalibration,
        left_dir: &Path,
        right_dir: &Path,
        rate_hz: f64,
    ) -> Result<Self, ReplayError> {
        let (left, right) = (json_files(left_dir)?, json_files(right_dir)?);
        if left.len() != right.len() {
            return Err(format_error(
                right_dir,
                format!(
                    "{} JSON files here, {} in {}: the views must pair frame by frame",
                    right.len(),
                    left.len(),
                    left_dir.display()
                ),
            ));
        }
        if left.is_empty() {
            return Err(format_error(left_dir, "no JSON files"));
        }
        Ok(Self {
            calibration,
            left,
            right,
            next: 0,
            period_ns: (1e9 / rate_hz).round() as u64,
        })
    }

    /// Frames in the replay.
    pub fn len(&self) -> usize {
        self.left.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.left.is_empty()
    }
}

impl StereoCamera for OpenPoseReplay {
    fn calibration(&self) -> StereoCalibration {
        self.calibration
    }

    fn read_frame(&mut self) -> Result<Option<StereoFrame>, HalError> {
        let k = self.next;
        if k >= self.left.len() {
            return Ok(None);
        }
        self.next += 1;
        let view = |p: &Path| {
            read(p)
                .and_then(|t| parse_openpose(&t, p))
                .map_err(|e| HalError::Fault {
                    device: "openpose replay",
                    reason: e.to_string(),
                })
        };
        Ok(Some(StereoFrame {
            left: view(&self.left[k])?,
            right: view(&self.right[k])?,
            stamp_ns: k as u64 * self.period_ns,
        }))
    }
}
