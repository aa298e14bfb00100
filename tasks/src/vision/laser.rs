//! People in a laser scan, for the tracker to follow them where the camera does not see: runs
//! of consecutive returns off the known map's obstacles' surfaces, each within `CLUSTER_GAP`
//! of the last, as wide as a person's body or legs, whose centre is not on a known obstacle
//! (what the drift of the odometry leaves of a wall). A run is placed at the mean of its
//! points pushed back by half its width along the beam (the laser sees a body's front, or a
//! leg's). A laser at knee height sees a person as two legs: two leg-wide runs within a
//! stride of each other are one person, at their midpoint; a leg alone (the other hidden
//! behind it) is a person too, less certainly placed.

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
/// A run at most this wide may be a leg (m; a body is wider, a leg 0.1-0.15 m).
pub const LEG_WIDTH: f64 = 0.2;
/// Two legs' centres are at most this far apart (m: a long stride, 0.4 m, and the hips' width).
pub const LEG_SPAN: f64 = 0.5;
/// A leg alone places its person less certainly: their centre is up to half a stride and
/// half the hips' width off it (m).
pub const LEG_SIGMA: f64 = 0.2;
/// Person-sized runs in one scan at the most.
const MAX_RUNS: usize = 64;

/// Where a laser mounted at `mount` (x, y, yaw on the base) is in the world on a base at
/// `base_pose` (x, y, yaw).
pub fn sensor_pose(base_pose: &[f64; 3], mount: &[f64; 3]) -> [f64; 3] {
    let (s, c) = base_pose[2].sin_cos();
    [
        base_pose[0] + c * mount[0] - s * mount[1],
        base_pose[1] + s * mount[0] + c * mount[1],
        base_pose[2] + mount[2],
    ]
}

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

/// The people in `scan` from a laser at `sensor` (x, y, yaw in the world) into `out`; returns
/// how many (at most `out.len()`). A run is a person's body or leg when it is as wide as one
/// (a wall is wider) and its centre is not near a box of `known`; two legs a stride apart are
/// one person.
pub fn people_in_scan(scan: &Scan, sensor: [f64; 3], known: &[Box2], out: &mut [Observation]) -> usize {
    let mut runs = [([0.0; 2], 0.0); MAX_RUNS];
    let count = runs_in_scan(scan, sensor, known, &mut runs);
    let runs = &runs[..count];
    let leg = |k: usize| runs[k].1 <= LEG_WIDTH;
    let apart = |a: usize, b: usize| (runs[a].0[0] - runs[b].0[0]).hypot(runs[a].0[1] - runs[b].0[1]);
    let mut paired = [None::<usize>; MAX_RUNS];
    // Legs pair with their nearest free leg within a span, the closest pairs first.
    loop {
        let mut best: Option<(f64, usize, usize)> = None;
        for a in (0..count).filter(|&a| leg(a) && paired[a].is_none()) {
            for b in (a + 1..count).filter(|&b| leg(b) && paired[b].is_none()) {
                let d = apart(a, b);
                if d <= LEG_SPAN && best.is_none_or(|(bd, ..)| d < bd) {
                    best = Some((d, a, b));
                }
            }
        }
        let Some((_, a, b)) = best else { break };
        paired[a] = Some(b);
        paired[b] = Some(a);
    }
    let mut n = 0;
    for k in 0..count {
        if n == out.len() {
            break;
        }
        let (centre, width) = runs[k];
        out[n] = match paired[k] {
            Some(other) if other < k => continue,
            Some(other) => {
                let c = runs[other].0;
                Observation::at([(centre[0] + c[0]) / 2.0, (centre[1] + c[1]) / 2.0], SIGMA)
            }
            None if width <= LEG_WIDTH => Observation::at(centre, LEG_SIGMA),
            None => Observation::at(centre, SIGMA),
        };
        n += 1;
    }
    n
}

/// The body- or leg-sized runs of `scan` off `known` boxes into `out` (each centre, width);
/// returns how many.
fn runs_in_scan(scan: &Scan, sensor: [f64; 3], known: &[Box2], out: &mut [([f64; 2], f64)]) -> usize {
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
        let mean = [sum[0] / count as f64, sum[1] / count as f64];
        let (dx, dy) = (mean[0] - sensor[0], mean[1] - sensor[1]);
        let d = dx.hypot(dy).max(1e-9);
        // The outermost returns are up to a beam's spacing inside the object's edges.
        let width = (last[0] - first[0]).hypot(last[1] - first[1]) + d * scan.angle_increment.abs();
        if count >= MIN_RETURNS && (MIN_WIDTH..=MAX_WIDTH).contains(&width) {
            let centre = [mean[0] + dx / d * width / 2.0, mean[1] + dy / d * width / 2.0];
            if !near_known(centre, known, MAP_MARGIN) {
                out[n] = (centre, width);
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

    /// A person's two legs (radius 0.06 m) at `centre`, facing `heading`, the hips 0.2 m wide,
    /// the feet `stride` apart along the heading.
    fn legs(centre: [f64; 2], heading: f64, stride: f64) -> [([f64; 2], f64); 2] {
        let (s, c) = heading.sin_cos();
        let at = |side: f64, ahead: f64| {
            (
                [centre[0] + ahead * c - side * s, centre[1] + ahead * s + side * c],
                0.06,
            )
        };
        [at(0.1, stride / 2.0), at(-0.1, -stride / 2.0)]
    }

    #[test]
    fn two_legs_are_one_person_at_their_midpoint_and_two_people_are_two() {
        let mut out = [Observation::at([0.0; 2], 0.0); 8];
        // Standing, mid-stride, across the beams and along them, at 1.5 to 4 m.
        for (centre, heading, stride) in [
            ([2.0, 0.5], 0.0, 0.0),
            ([1.5, -1.0], 1.0, 0.4),
            ([3.0, 1.0], 2.5, 0.35),
            ([4.0, 0.0], std::f64::consts::FRAC_PI_2, 0.3),
        ] {
            let ranges = scan_of(&legs(centre, heading, stride));
            let n = people_in_scan(&scan(&ranges), [0.0; 3], &[], &mut out);
            assert_eq!(n, 1, "{centre:?} {heading} {stride}: {:?}", &out[..n]);
            let p = out[0].position;
            assert!((p[0] - centre[0]).hypot(p[1] - centre[1]) < 0.1, "{centre:?}: {p:?}");
        }
        // Two people 0.8 m apart, each on two legs: two, each at their own centre.
        let (a, b) = ([2.5, 0.4], [2.5, -0.4]);
        let both: Vec<_> = legs(a, 0.3, 0.3).into_iter().chain(legs(b, -0.2, 0.1)).collect();
        let ranges = scan_of(&both);
        let n = people_in_scan(&scan(&ranges), [0.0; 3], &[], &mut out);
        assert_eq!(n, 2, "{:?}", &out[..n]);
        for truth in [a, b] {
            let nearest = out[..n]
                .iter()
                .map(|o| (o.position[0] - truth[0]).hypot(o.position[1] - truth[1]))
                .fold(f64::INFINITY, f64::min);
            assert!(nearest < 0.1, "{truth:?}: {:?}", &out[..n]);
        }
    }

    #[test]
    fn a_leg_alone_is_a_person_placed_less_certainly() {
        // One leg hidden behind the other (the person walks along the beam).
        let ranges = scan_of(&[([2.0, 0.0], 0.06)]);
        let mut out = [Observation::at([0.0; 2], 0.0); 4];
        assert_eq!(people_in_scan(&scan(&ranges), [0.0; 3], &[], &mut out), 1);
        let body = scan_of(&[([2.0, 0.0], 0.22)]);
        let mut body_out = [Observation::at([0.0; 2], 0.0); 4];
        assert_eq!(people_in_scan(&scan(&body), [0.0; 3], &[], &mut body_out), 1);
        assert!(out[0].covariance[0][0] > body_out[0].covariance[0][0]);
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
