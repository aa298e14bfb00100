//! The robot's sensors: the laser's scan and the stereo camera's 2D skeletons.

use crate::KEYPOINTS;
use moca_runtime::msg::{Header, ZeroCopySend};

/// Beams one [`LaserScan`] carries at the most (a 270 degree scanner at 0.25 degree).
pub const MAX_BEAMS: usize = 1081;
/// People one view of a [`StereoFrame`] carries at the most.
pub const MAX_VIEW_PEOPLE: usize = 8;

/// One detected skeleton: per keypoint `(u, v, confidence)`, `(0, 0, 0)` when not detected, in
/// OpenPose's BODY_25 order.
pub type Skeleton2d = [[f64; 3]; KEYPOINTS];

/// A 2D laser scan: ranges at evenly spaced angles in the laser's frame (ROS
/// `sensor_msgs/LaserScan`, the subset moca uses). What a `Laser` device reports.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.LaserScan.v2")]
pub struct LaserScan {
    /// Message header; `stamp_ns` is the scan's time.
    pub header: Header,
    /// Angle of the first beam (rad).
    pub angle_min: f64,
    /// Angle between beams (rad).
    pub angle_increment: f64,
    /// Maximum range (m).
    pub range_max: f64,
    /// Number of valid entries of `ranges`.
    pub count: u32,
    /// Keeps the layout padding-free; always 0.
    pub reserved: u32,
    /// Ranges (m); infinite when nothing is within `range_max`.
    pub ranges: [f64; MAX_BEAMS],
}

impl LaserScan {
    /// The valid ranges; `None` when the count exceeds the beams a scan holds (a malformed
    /// message).
    pub fn valid_ranges(&self) -> Option<&[f64]> {
        self.ranges.get(..self.count as usize)
    }

    /// Sets the ranges; beams beyond [`MAX_BEAMS`] are cut (the count says how many went).
    pub fn set_ranges(&mut self, ranges: impl IntoIterator<Item = f64>) {
        let mut n = 0;
        for (slot, r) in self.ranges.iter_mut().zip(ranges) {
            *slot = r;
            n += 1;
        }
        self.count = n as u32;
    }
}

/// One stereo frame of 2D skeletons, BODY_25 per person and view. What a `StereoCamera`
/// device reports.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.StereoFrame.v2")]
pub struct StereoFrame {
    /// Message header; `stamp_ns` is the capture time.
    pub header: Header,
    /// Left view's people, `left_count` of them valid.
    pub left: [Skeleton2d; MAX_VIEW_PEOPLE],
    /// Right view's people, `right_count` of them valid.
    pub right: [Skeleton2d; MAX_VIEW_PEOPLE],
    /// Valid entries of `left`.
    pub left_count: u32,
    /// Valid entries of `right`.
    pub right_count: u32,
}

/// One view of a [`StereoFrame`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    /// The left camera.
    Left,
    /// The right camera.
    Right,
}

impl StereoFrame {
    /// The valid skeletons of `view`; `None` when its count exceeds the people a view holds (a
    /// malformed message).
    pub fn people(&self, view: View) -> Option<&[Skeleton2d]> {
        match view {
            View::Left => self.left.get(..self.left_count as usize),
            View::Right => self.right.get(..self.right_count as usize),
        }
    }

    /// Adds a skeleton to `view`; `false` (and nothing added) when the view is full.
    pub fn push(&mut self, view: View, skeleton: Skeleton2d) -> bool {
        let (people, count) = match view {
            View::Left => (&mut self.left, &mut self.left_count),
            View::Right => (&mut self.right, &mut self.right_count),
        };
        let Some(slot) = people.get_mut(*count as usize) else {
            return false;
        };
        *slot = skeleton;
        *count += 1;
        true
    }
}

moca_runtime::message!(LaserScan, StereoFrame);
