//! People in a laser scan, for the tracker to follow them where the camera does not see: runs
//! of consecutive returns off the known map's obstacles' surfaces, each within `CLUSTER_GAP`
//! of the last, as wide as a person's body or legs, whose centre is not on a known obstacle
//! (what the drift of the odometry leaves of a wall). A run is placed at the mean of its
//! points pushed back by half its width along the beam (the laser sees a body's front), with
//! the uncertainty of where on a body of that width the centre lies.

use super::tracker::Observation;
use crate::planning::costmap::Box2;

/// Two neighbouring returns farther apart than this start a new run (m).
pub const CLUSTER_GAP: f64 = 0.12;
/// A run narrower than this is not a person (m).
pub const MIN_WIDTH: f64 = 0.08;
/// Nor wider than this (m).
pub const MAX_WIDTH: f64 = 0.7;
/// Returns in a run at least.
pub const MIN_RETURNS: usize = 3;
/// A run whose centre lies within this of a known obstacle is that obstacle (m: its surface,
/// the laser's noise, a little odometry drift; a person's centre stands a body's radius, about
/// 0.2 m, off any surface).
pub const MAP_MARGIN: f64 = 0.1;
/// A return within this of a known obstacle is that obstacle's, and splits the run it is in
/// (a person standing against a stand) (m).
pub const SURFACE_MARGIN: f64 = 0.05;
/// The observation's standard deviation (m).
pub const SIGMA: f64 = 0.1;

/// One scan, in the laser's frame.
#[derive(Debug, Clone, Copy)]
pub struct Scan<'a> {
    /// Angle of the first beam (rad).
    pub angle_min: f64,
    /// Angle between beams (rad).
    pub angle_increment: f64,
    /// Ranges (m); non-finite or at least `range_max` for no return.
    pub ranges: &'a [f64],
    /// Maximum range (m).
    pub range_max: f64,
}

impl Scan<'_> {
    /// The range of beam `i`, when it returned.
    fn range(&self, i: usize) -> Option<f64> {
        let r = *self.ranges.get(i)?;
        (r.is_finite() && r > 0.0 && r < self.range_max).then_some(r)
    }

    /// Where beam `i` returned from a laser at `sensor` (world), unless on a `known` box.
    fn point(&self, i: usize, sensor: [f64; 3], known: &[Box2]) -> Option<[f64; 2]> {
        let r = self.range(i)?;
        let a = sensor[2] + self.angle_min + self.angle_increment * i as f64;
        let p = [sensor[0] + r * a.cos(), sensor[1] + r * a.sin()];
        (!near_known(p, known, SURFACE_MARGIN)).then_some(p)
    }
}

fn near_known(p: [f64; 2], known: &[Box2], margin: f64) -> bool {
    known.iter().any(|b| b.distance(p) < margin)
}

/// The people-sized runs of `scan` from a laser at `sensor` (x, y, yaw in the world) into
/// `out`; returns how many (at most `out.len()`). A run is a person when it is as wide as a
/// person (a wall is wider) and its centre is not near a box of `known`.
pub fn people_in_scan(scan: &Scan, sensor: [f64; 3], known: &[Box2], out: &mut [Observation]) -> usize {
    let beams = scan.ranges.len();
    let mut n = 0;
    let mut i = 0;
    while i < beams && n < out.len() {
        let Some(first) = scan.point(i, sensor, known) else {
            i += 1;
            continue;
        };
        let (mut sum, mut last) = (first, first);
        let mut j = i + 1;
        while let Some(p) = scan.point(j, sensor, known) {
            if (p[0] - last[0]).hypot(p[1] - last[1]) > CLUSTER_GAP {
                break;
            }
            sum = [sum[0] + p[0], sum[1] + p[1]];
            last = p;
            j += 1;
        }
        let count = j - i;
        let width = (last[0] - first[0]).hypot(last[1] - first[1]);
        if count >= MIN_RETURNS && (MIN_WIDTH..=MAX_WIDTH).contains(&width) {
            let mean = [sum[0] / count as f64, sum[1] / count as f64];
            let (dx, dy) = (mean[0] - sensor[0], mean[1] - sensor[1]);
            let d = dx.hypot(dy).max(1e-9);
            let centre = [mean[0] + dx / d * width / 2.0, mean[1] + dy / d * width / 2.0];
            if !near_known(centre, known, MAP_MARGIN) {
                out[n] = Observation::at(centre, SIGMA);
                n += 1;
            }
        }
        i = j;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ranges of a laser at the origin looking along +x over 270 degrees at 0.5-degree steps,
    /// seeing circles (centre, radius) and nothing else within 20 m.
    fn scan_of(circles: &[([f64; 2], f64)]) -> Vec<f64> {
        (0..541)
            .map(|i| {
                let a = -135f64.to_radians() + (0.5f64).to_radians() * i as f64;
                let (ux, uy) = (a.cos(), a.sin());
                circles
                    .iter()
                    .filter_map(|(c, r)| {
                        let along = c[0] * ux + c[1] * uy;
                        let off2 = c[0] * c[0] + c[1] * c[1] - along * along;
                        (along > 0.0 && off2 <= r * r).then(|| along - (r * r - off2).sqrt())
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    }

    fn scan(ranges: &[f64]) -> Scan<'_> {
        Scan {
            angle_min: -135f64.to_radians(),
            angle_increment: 0.5f64.to_radians(),
            ranges,
            range_max: 20.0,
        }
    }

    #[test]
    fn a_body_beside_the_robot_is_found_at_its_centre_and_an_obstacle_is_not() {
        // A body of radius 0.22 at (0.5, 2.0) (90 degrees off the robot's heading) standing
        // 0.1 m from a 0.3 m stand known to the map, a wide obstacle ahead.
        let stand = ([0.97, 2.0], 0.15);
        let ranges = scan_of(&[([0.5, 2.0], 0.22), stand, ([4.0, 0.0], 1.0)]);
        let known = [Box2 {
            center: stand.0,
            size: [0.3, 0.3],
            yaw: 0.0,
        }];
        let mut out = [Observation::at([0.0; 2], 0.0); 8];
        let n = people_in_scan(&scan(&ranges), [0.0, 0.0, 0.0], &known, &mut out);
        assert_eq!(n, 1, "{:?}", &out[..n]);
        let p = out[0].position;
        assert!((p[0] - 0.5).hypot(p[1] - 2.0) < 0.1, "{p:?}");
        // A 2 m wide return is too wide for a person, known to the map or not.
        let wide = scan_of(&[([4.0, 0.0], 1.0)]);
        assert_eq!(people_in_scan(&scan(&wide), [0.0, 0.0, 0.0], &[], &mut out), 0);
    }

    #[test]
    fn the_sensor_pose_places_the_runs_in_the_world() {
        let ranges = scan_of(&[([2.0, 0.0], 0.2)]);
        let mut out = [Observation::at([0.0; 2], 0.0); 4];
        let half_pi = std::f64::consts::FRAC_PI_2;
        assert_eq!(people_in_scan(&scan(&ranges), [1.0, 1.0, half_pi], &[], &mut out), 1);
        let p = out[0].position;
        assert!((p[0] - 1.0).hypot(p[1] - 3.0) < 0.1, "{p:?}");
    }
}
