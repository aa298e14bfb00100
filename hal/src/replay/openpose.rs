//! The camera's replay backend: OpenPose `--write_json` output, one file per frame and view,
//! replayed in file-name order.

use crate::devices::{HalError, StereoCalibration, StereoCamera};
use crate::file::{format_error, read, FileError};
use moca_msgs::{Skeleton2d, StereoFrame, View, KEYPOINTS, MAX_VIEW_PEOPLE};
use moca_runtime::clock::Clock;
use std::path::{Path, PathBuf};

/// One view's people from an OpenPose JSON text: `people[i].pose_keypoints_2d` must hold 75
/// numbers (BODY_25); people beyond the view's capacity are reported as an error, not dropped.
pub fn parse_openpose(text: &str, path: &Path) -> Result<Vec<Skeleton2d>, FileError> {
    let v: serde_json::Value = serde_json::from_str(text).map_err(|e| format_error(path, format!("not JSON: {e}")))?;
    let people = v
        .get("people")
        .and_then(|p| p.as_array())
        .ok_or_else(|| format_error(path, "no `people` array"))?;
    let mut out = Vec::with_capacity(people.len());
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
        if out.len() == MAX_VIEW_PEOPLE {
            return Err(format_error(
                path,
                format!("more than {MAX_VIEW_PEOPLE} people in one view"),
            ));
        }
        out.push(s);
    }
    Ok(out)
}

/// The `*.json` files of a directory, in name order.
fn json_files(dir: &Path) -> Result<Vec<PathBuf>, FileError> {
    let entries = std::fs::read_dir(dir).map_err(|e| FileError::Io {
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
/// (the caller counts and skips it); the replay goes on with the next. On a clock
/// ([`OpenPoseReplay::on_clock`]) frame `k` is ready `k / rate_hz` after the first read, as a
/// camera's frames come; without one, every read takes the next frame.
pub struct OpenPoseReplay {
    calibration: StereoCalibration,
    left: Vec<PathBuf>,
    right: Vec<PathBuf>,
    next: usize,
    period_ns: u64,
    clock: Option<(Box<dyn Clock>, Option<u64>)>,
}

impl OpenPoseReplay {
    /// The replay of `left_dir` and `right_dir` (the same number of JSON files).
    pub fn new(
        calibration: StereoCalibration,
        left_dir: &Path,
        right_dir: &Path,
        rate_hz: f64,
    ) -> Result<Self, FileError> {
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
            clock: None,
        })
    }

    /// The same replay, its frames ready at their times on `clock` from the first read, and
    /// stamped with them.
    pub fn on_clock(self, clock: Box<dyn Clock>) -> Self {
        Self {
            clock: Some((clock, None)),
            ..self
        }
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

    fn read_frame(&mut self, out: &mut StereoFrame) -> Result<bool, HalError> {
        let k = self.next;
        if k >= self.left.len() {
            return Ok(false);
        }
        let mut start_ns = 0;
        if let Some((clock, start)) = &mut self.clock {
            let now = clock.now_ns();
            start_ns = *start.get_or_insert(now);
            if now < start_ns + k as u64 * self.period_ns {
                return Ok(false);
            }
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
        let (left, right) = (view(&self.left[k])?, view(&self.right[k])?);
        *out = StereoFrame::default();
        for (people, side) in [(left, View::Left), (right, View::Right)] {
            for s in people {
                out.push(side, s);
            }
        }
        out.header.stamp_ns = start_ns + k as u64 * self.period_ns;
        Ok(true)
    }
}
