//! The localization against the truth of a world it did not make: the paper's five obstacles,
//! a laser simulated here by exact ray casting against the rotated boxes (with range noise),
//! and a worn Summit's odometry (2 % scale, 0.01 rad/m yaw drift, noise). Along a drive
//! through the experiment's floor the corrected pose stays within 5 cm and 2 degrees (p95)
//! where the odometry alone drifts by decimetres; after a 0.5 m kidnapping it finds the base
//! again; returns from a person standing by are left out.

use moca_model::rng::Rng;
use moca_tasks::localization::field::LikelihoodField;
use moca_tasks::localization::grid::OccupancyGrid;
use moca_tasks::localization::{compose, relative, LocalizationConfig, LocalizationInput, Localizer};
use moca_tasks::planning::costmap::Box2;
use moca_tasks::vision::laser::{sensor_pose, Scan};

/// config/scenarios/follow_me.toml's obstacles.
fn boxes() -> Vec<Box2> {
    [
        ([4.15, 0.8], [0.6, 0.4], 0.0),
        ([2.0, 1.6], [0.5, 0.5], 0.0),
        ([2.2, -1.4], [0.6, 0.4], 0.3),
        ([7.917, 3.472], [0.6, 1.0], 0.46),
        ([8.583, 2.128], [0.6, 1.0], 0.46),
    ]
    .map(|(center, size, yaw)| Box2 { center, size, yaw })
    .to_vec()
}

const MOUNT: [f64; 3] = [0.25, 0.0, 0.0];
const BEAMS: usize = 541;
const WORN: f64 = 1.02;
const RANGE_MAX: f64 = 10.0;

/// Where a ray from `o` along `a` first meets a box, or a disk (people), by the slab method.
fn cast(o: [f64; 2], a: f64, boxes: &[Box2], disks: &[([f64; 2], f64)]) -> f64 {
    let (dy, dx) = a.sin_cos();
    let mut best = f64::INFINITY;
    for b in boxes {
        let (s, c) = b.yaw.sin_cos();
        let (px, py) = (o[0] - b.center[0], o[1] - b.center[1]);
        let (lo, ld) = ([c * px + s * py, -s * px + c * py], [c * dx + s * dy, -s * dx + c * dy]);
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for k in 0..2 {
            let h = b.size[k] / 2.0;
            if ld[k].abs() < 1e-12 {
                if lo[k].abs() > h {
                    t1 = -1.0;
                }
                continue;
            }
            let (ta, tb) = ((-h - lo[k]) / ld[k], (h - lo[k]) / ld[k]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        if t0 <= t1 && t1 > 0.0 {
            best = best.min(t0);
        }
    }
    for (c, r) in disks {
        let (px, py) = (o[0] - c[0], o[1] - c[1]);
        let bq = px * dx + py * dy;
        let disc = bq * bq - (px * px + py * py - r * r);
        if disc >= 0.0 {
            let t = -bq - disc.sqrt();
            if t > 0.0 {
                best = best.min(t);
            }
        }
    }
    best
}

fn scan_at(truth: [f64; 3], disks: &[([f64; 2], f64)], rng: &mut Rng, ranges: &mut [f64]) {
    let sensor = sensor_pose(&truth, &MOUNT);
    let fov = 270f64.to_radians();
    for (k, r) in ranges.iter_mut().enumerate() {
        let a = -fov / 2.0 + fov * k as f64 / (BEAMS - 1) as f64;
        let t = cast([sensor[0], sensor[1]], sensor[2] + a, &boxes(), disks);
        *r = if t < RANGE_MAX {
            t + rng.normal(0.01)
        } else {
            f64::INFINITY
        };
    }
}

fn field() -> LikelihoodField {
    let grid = OccupancyGrid::from_boxes([-4.0, -5.0], [18.0, 12.0], 0.05, &boxes()).unwrap();
    LikelihoodField::from_boxes(&grid, &boxes(), LocalizationConfig::default().max_distance)
}

/// The drive: waypoints on the floor, at 0.5 m/s, headings along the way.
const WAYPOINTS: [[f64; 2]; 6] = [
    [0.0, 0.0],
    [3.0, 0.0],
    [5.0, -0.2],
    [8.0, 0.0],
    [10.0, 0.5],
    [10.8, 2.5],
];

/// Drives the waypoints with worn odometry, a scan every 40 ms; `kidnap` moves the truth
/// 0.5 m sideways at that time (s). The pose error (m, rad) of every update after `from`
/// s, and the odometry's own at the end.
fn drive(kidnap: Option<f64>, from: f64, disks: &[([f64; 2], f64)]) -> (Vec<(f64, f64, f64)>, f64) {
    let people: Vec<[f64; 2]> = disks.iter().map(|d| d.0).collect();
    drive_with(LocalizationConfig::default(), kidnap, from, disks, &people)
}

/// [`drive`] with `cfg`, among `disks` of which the tracker reports `people`.
fn drive_with(
    cfg: LocalizationConfig,
    kidnap: Option<f64>,
    from: f64,
    disks: &[([f64; 2], f64)],
    people: &[[f64; 2]],
) -> (Vec<(f64, f64, f64)>, f64) {
    let mut rng = Rng::new(5, 1);
    let start = [0.0, 0.0, 0.0];
    let mut loc = Localizer::new(cfg, field(), start, 7);
    let (mut truth, mut odometry) = (start, [0.0; 3]);
    let mut ranges = vec![0.0; BEAMS];
    let dt = 0.01;
    let (mut t, mut errors) = (0.0, vec![]);
    let mut kidnapped = false;
    for w in WAYPOINTS.windows(2) {
        let heading = (w[1][1] - w[0][1]).atan2(w[1][0] - w[0][0]);
        let length = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        let steps = (length / (0.5 * dt)).ceil() as usize;
        for k in 0..steps {
            // Turning toward the leg's heading at up to 0.5 rad/s while driving along it.
            let turn =
                (heading - truth[2] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            let dyaw = turn.clamp(-0.5 * dt, 0.5 * dt);
            let step = length / steps as f64;
            let (s, c) = (heading - truth[2]).sin_cos();
            let body = [c * step, s * step, dyaw];
            truth = compose(truth, body);
            // The worn odometry: 2 % long, 0.01 rad per metre of yaw drift, and noise.
            let worn = [
                body[0] * WORN + rng.normal(2e-4),
                body[1] * WORN + rng.normal(2e-4),
                body[2] + 0.01 * step + rng.normal(2e-4),
            ];
            odometry = compose(odometry, worn);
            t += dt;
            if kidnap.is_some_and(|at| t >= at) && !kidnapped {
                kidnapped = true;
                truth = compose(truth, [0.0, 0.5, 0.0]);
            }
            let scan_due = k % 4 == 0;
            if scan_due {
                scan_at(truth, disks, &mut rng, &mut ranges);
            }
            let scan = scan_due.then(|| {
                (
                    Scan {
                        angle_min: -135f64.to_radians(),
                        angle_increment: 270f64.to_radians() / (BEAMS - 1) as f64,
                        ranges: &ranges,
                        range_max: RANGE_MAX,
                    },
                    MOUNT,
                )
            });
            let out = loc.step(&LocalizationInput { odometry, scan, people });
            if out.updated && t >= from {
                let e = relative(truth, out.pose);
                errors.push((t, e[0].hypot(e[1]), e[2].abs()));
            }
        }
    }
    let drift = relative(truth, odometry);
    (errors, drift[0].hypot(drift[1]))
}

fn p95(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[(v.len() * 95 / 100).min(v.len() - 1)]
}

#[test]
fn a_drive_through_the_experiments_floor_stays_within_5_cm_and_2_degrees() {
    let (errors, drift) = drive(None, 0.0, &[]);
    assert!(errors.len() > 150, "{} updates", errors.len());
    let (position, heading) = (
        p95(errors.iter().map(|e| e.1).collect()),
        p95(errors.iter().map(|e| e.2).collect()),
    );
    assert!(position < 0.05, "p95 position error {position:.3} m");
    assert!(
        heading < 2f64.to_radians(),
        "p95 heading error {:.2} deg",
        heading.to_degrees()
    );
    // The odometry alone is far off by then.
    assert!(drift > 0.2, "the odometry drifted only {drift:.3} m");
}

#[test]
fn a_base_moved_half_a_metre_unseen_is_found_again() {
    let kidnap = 10.0;
    let (errors, _) = drive(Some(kidnap), kidnap, &[]);
    let first = errors.first().unwrap();
    assert!(first.1 > 0.3, "the kidnapping was not felt: {first:?}");
    // Within 5 s it is back within 5 cm and stays there.
    let after: Vec<_> = errors.iter().filter(|e| e.0 > kidnap + 5.0).collect();
    assert!(!after.is_empty());
    let worst = after.iter().map(|e| e.1).fold(0.0, f64::max);
    assert!(worst < 0.05, "{worst:.3} m off after recovering");
}

#[test]
fn a_person_standing_by_is_left_out_of_the_match() {
    // A person beside the route, where nothing is on the map: the returns off them are not
    // weighed, and the drive is as good as without them.
    let person = [([3.0, 0.9], 0.2)];
    let (errors, _) = drive(None, 0.0, &person);
    let position = p95(errors.iter().map(|e| e.1).collect());
    assert!(position < 0.05, "p95 position error {position:.3} m beside a person");
    let mut ranges = vec![0.0; BEAMS];
    scan_at([1.5, 0.0, 0.0], &person, &mut Rng::new(1, 1), &mut ranges);
    let weighed = |people: &[[f64; 2]]| {
        let mut loc = Localizer::new(LocalizationConfig::default(), field(), [1.5, 0.0, 0.0], 7);
        let scan = Scan {
            angle_min: -135f64.to_radians(),
            angle_increment: 270f64.to_radians() / (BEAMS - 1) as f64,
            ranges: &ranges,
            range_max: RANGE_MAX,
        };
        for odometry in [[0.0; 3], [0.1, 0.0, 0.0]] {
            loc.step(&LocalizationInput {
                odometry,
                scan: Some((scan, MOUNT)),
                people,
            });
        }
        let points = loc.last_returns().to_vec();
        points
    };
    let (all, without) = (weighed(&[]), weighed(&[person[0].0]));
    assert!(
        without.len() < all.len(),
        "{} returns of {} left",
        without.len(),
        all.len()
    );
    // None left within 0.4 m of the person (placed from the believed pose, 0.1 m on).
    for q in &without {
        let w = compose([1.6, 0.0, 0.0], [q[0], q[1], 0.0]);
        assert!((w[0] - 3.0).hypot(w[1] - 0.9) >= 0.35, "a return at {w:?}");
    }
}

#[test]
fn what_is_not_on_the_map_and_no_track_is_left_out_of_the_weighing() {
    // Crates and people the tracker does not report, beside the route and close to it: their
    // returns land far from the map's obstacles for nearly every particle and are skipped.
    let unmapped = [
        ([2.0, 0.7], 0.3),
        ([4.0, -0.8], 0.25),
        ([6.5, 0.8], 0.3),
        ([9.0, -0.6], 0.3),
    ];
    let p95_of = |cfg| {
        let (errors, _) = drive_with(cfg, None, 0.0, &unmapped, &[]);
        p95(errors.iter().map(|e| e.1).collect())
    };
    let skipping = p95_of(LocalizationConfig::default());
    let weighing_all = p95_of(LocalizationConfig {
        beam_skip_threshold: 0.0,
        ..LocalizationConfig::default()
    });
    assert!(
        skipping < 0.05,
        "p95 position error {skipping:.3} m among unmapped things"
    );
    // Weighed, the same returns pull the estimate off (measured: 1.4 m against 3.7 cm).
    assert!(
        weighing_all > 0.1,
        "weighing every return: p95 {weighing_all:.3} m, as good as skipping"
    );
}
