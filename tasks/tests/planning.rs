//! Splines and Algorithm 1 against their definitions: C2 continuity at every waypoint,
//! boundary conditions, derivatives against finite differences, the time allocation never
//! longer than the uniform one and within the base's limits; bad input refused.

use moca_tasks::planning::spline::{spline, Boundary, SplineError};
use moca_tasks::planning::timing::{allocate, TimingConfig};
use moca_tasks::planning::trajectory::{Trajectory, DIM};

struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn random_waypoints(rng: &mut Rng, n: usize) -> (Vec<f64>, Vec<[f64; DIM]>) {
    let mut times = vec![0.0];
    let mut points = vec![[0.0; DIM]];
    for k in 1..n {
        times.push(times[k - 1] + 0.2 + 2.0 * rng.unit());
        let mut p = points[k - 1];
        for v in p.iter_mut() {
            *v += 2.0 * rng.unit() - 1.0;
        }
        points.push(p);
    }
    (times, points)
}

#[test]
fn splines_are_c2_at_every_waypoint_and_meet_their_boundary_conditions() {
    let mut rng = Rng(1);
    for _ in 0..50 {
        let n = 2 + (rng.unit() * 20.0) as usize;
        let (times, points) = random_waypoints(&mut rng, n);
        let mut b = Boundary::default();
        for d in 0..DIM {
            b.v0[d] = rng.unit() - 0.5;
            b.a0[d] = rng.unit() - 0.5;
            b.v1[d] = rng.unit() - 0.5;
            b.a1[d] = rng.unit() - 0.5;
        }
        let mut t = Trajectory::default();
        spline(&times, &points, &b, &mut t).unwrap();
        assert_eq!(t.segment_count, n - 1);
        let segs = &t.segments[..t.segment_count];
        for k in 0..n - 1 {
            let (start, end) = (segs[k].eval(0.0), segs[k].eval(1.0));
            for d in 0..DIM {
                assert!((start.position[d] - points[k][d]).abs() < 1e-12);
                assert!((end.position[d] - points[k + 1][d]).abs() < 1e-12);
            }
            if k + 1 < n - 1 {
                let next = segs[k + 1].eval(0.0);
                for d in 0..DIM {
                    let scale = 1.0 + end.acceleration[d].abs();
                    assert!(
                        (end.velocity[d] - next.velocity[d]).abs() < 1e-10 * scale,
                        "velocity jump at {k}"
                    );
                    assert!(
                        (end.acceleration[d] - next.acceleration[d]).abs() < 1e-9 * scale,
                        "acceleration jump at {k}"
                    );
                }
            }
        }
        let (first, last) = (segs[0].eval(0.0), segs[n - 2].eval(1.0));
        for d in 0..DIM {
            assert!((first.velocity[d] - b.v0[d]).abs() < 1e-12 && (first.acceleration[d] - b.a0[d]).abs() < 1e-10);
            assert!((last.velocity[d] - b.v1[d]).abs() < 1e-12 && (last.acceleration[d] - b.a1[d]).abs() < 1e-10);
        }
    }
}

#[test]
fn sampled_derivatives_are_finite_differences_of_the_position() {
    let mut rng = Rng(2);
    let (times, points) = random_waypoints(&mut rng, 8);
    let mut t = Trajectory::default();
    spline(&times, &points, &Boundary::default(), &mut t).unwrap();
    let h = 1e-5;
    let mut s = 0.05;
    while s < t.duration() - 0.05 {
        let (m, c, p) = (t.sample(s - h).unwrap(), t.sample(s).unwrap(), t.sample(s + h).unwrap());
        for d in 0..DIM {
            let v = (p.position[d] - m.position[d]) / (2.0 * h);
            let a = (p.velocity[d] - m.velocity[d]) / (2.0 * h);
            assert!((v - c.velocity[d]).abs() < 1e-5 * (1.0 + v.abs()), "velocity at {s}");
            assert!(
                (a - c.acceleration[d]).abs() < 1e-4 * (1.0 + a.abs()),
                "acceleration at {s}"
            );
        }
        s += 0.137;
    }
    let end = t.sample(t.duration() + 5.0).unwrap();
    assert!(end.finished && end.velocity == [0.0; DIM] && end.position == points[7]);
}

#[test]
fn algorithm_one_is_never_longer_than_uniform_and_keeps_the_limits() {
    let mut rng = Rng(3);
    let cfg = TimingConfig::default();
    for seed in 0..30 {
        // Unevenly spaced planar waypoints (a path from a planner), yaw varying.
        let mut points = vec![[0.0; DIM]];
        for k in 1..10 {
            let mut p = points[k - 1];
            let step = if k % 3 == 0 { 1.5 } else { 0.2 };
            let heading = rng.unit() * 1.5 - 0.75;
            p[0] += step * heading.cos();
            p[1] += step * heading.sin();
            p[5] += 0.1;
            points.push(p);
        }
        let mut t = Trajectory::default();
        let r = allocate(&points, &Boundary::default(), &cfg, seed, &mut t).unwrap();
        assert!(
            r.length <= r.uniform_length + 1e-12,
            "seed {seed}: {} > {}",
            r.length,
            r.uniform_length
        );
        let (v, a) = t.planar_extremes(200);
        assert!(
            v <= cfg.max_speed * 1.02 && a <= cfg.max_acceleration * 1.03,
            "seed {seed}: v {v}, a {a}"
        );
        // The same seed gives the same trajectory.
        let mut again = Trajectory::default();
        allocate(&points, &Boundary::default(), &cfg, seed, &mut again).unwrap();
        assert_eq!(t, again);
        // The spline passes through every waypoint.
        let mut time = t.start_time;
        for (k, seg) in t.segments[..t.segment_count].iter().enumerate() {
            let s = t.sample(time).unwrap();
            assert!((s.position[0] - points[k][0]).abs() < 1e-9);
            time += seg.duration;
        }
    }
}

#[test]
fn bad_waypoints_are_refused_with_a_reason() {
    let mut t = Trajectory::default();
    let b = Boundary::default();
    assert_eq!(
        spline(&[0.0], &[[0.0; DIM]], &b, &mut t),
        Err(SplineError::TooFewWaypoints)
    );
    assert_eq!(
        spline(&[0.0, 0.0], &[[0.0; DIM]; 2], &b, &mut t),
        Err(SplineError::BadTimes(1))
    );
    let mut p = [[0.0; DIM]; 3];
    p[2][1] = f64::NAN;
    assert_eq!(spline(&[0.0, 1.0, 2.0], &p, &b, &mut t), Err(SplineError::NonFinite(2)));
    let many = vec![[0.0; DIM]; 40];
    let times: Vec<f64> = (0..40).map(|k| k as f64).collect();
    assert_eq!(spline(&times, &many, &b, &mut t), Err(SplineError::TooManySegments(39)));
    assert_eq!(
        allocate(&[], &b, &TimingConfig::default(), 0, &mut t),
        Err(SplineError::TooFewWaypoints)
    );
    assert!(Trajectory::default().sample(0.0).is_none());
}

mod se2 {
    use moca_tasks::planning::costmap::{Box2, Costmap, CostmapConfig};
    use moca_tasks::planning::planner::{PlanResult, Planner, PlannerConfig};

    /// The paper's phase-3 layout: o3 and o4, `gap` apart around y = 0 at x = 7.5.
    fn gap_map(gap: f64) -> Costmap {
        let mut m = Costmap::new(CostmapConfig::default(), [0.0, -5.0], [15.0, 10.0]);
        for sign in [1.0, -1.0] {
            m.add_static_box(&Box2 {
                center: [7.5, sign * (gap / 2.0 + 0.5)],
                size: [0.6, 1.0],
                yaw: 0.0,
            });
        }
        m.update(0);
        m
    }

    fn plan(m: &Costmap) -> (PlanResult, Vec<[f64; 3]>) {
        let mut p = Planner::new(PlannerConfig::default(), m);
        let mut path = Vec::new();
        let r = p.plan(m, [5.5, 0.0, 0.0], [9.5, 0.0, 0.0], &mut path);
        (r, path)
    }

    #[test]
    fn a_gap_narrower_than_the_robot_is_gone_around() {
        let m = gap_map(0.5);
        let (r, path) = plan(&m);
        let PlanResult::Found {
            min_clearance,
            expansions,
            ..
        } = r
        else {
            panic!("{r:?}")
        };
        assert!(min_clearance > 0.0, "clearance {min_clearance}");
        for p in &path {
            if (p[0] - 7.5).abs() < 0.6 {
                assert!(p[1].abs() > 1.25, "through the gap at {p:?}");
            }
        }
        // The heuristic knows the gap is closed: no budget burnt in front of it.
        assert!(expansions < 20_000, "{expansions} expansions");
    }

    #[test]
    fn a_gap_ten_centimetres_wider_than_the_robot_is_gone_through() {
        let m = gap_map(0.55 + 0.10);
        let (r, path) = plan(&m);
        let PlanResult::Found { min_clearance, .. } = r else {
            panic!("{r:?}")
        };
        assert!(min_clearance > 0.0, "clearance {min_clearance}");
        let through = path.iter().any(|p| (p[0] - 7.5).abs() < 0.1 && p[1].abs() < 0.1);
        assert!(through, "did not take the gap: {path:?}");
    }

    #[test]
    fn bad_requests_get_a_result_code() {
        let m = gap_map(0.5);
        let mut p = Planner::new(PlannerConfig::default(), &m);
        let mut path = Vec::new();
        assert_eq!(
            p.plan(&m, [5.5, 0.0, 0.0], [7.5, 1.0, 0.0], &mut path),
            PlanResult::GoalInCollision
        );
        assert_eq!(
            p.plan(&m, [7.5, -1.0, 0.0], [9.5, 0.0, 0.0], &mut path),
            PlanResult::StartInCollision
        );
        assert_eq!(
            p.plan(&m, [5.5, 0.0, 0.0], [50.0, 0.0, 0.0], &mut path),
            PlanResult::GoalOffMap
        );
        assert_eq!(
            p.plan(&m, [f64::NAN, 0.0, 0.0], [9.5, 0.0, 0.0], &mut path),
            PlanResult::NonFinite
        );
        assert!(path.is_empty());
        // A goal walled in: no path, found without searching.
        let mut walled = Costmap::new(CostmapConfig::default(), [0.0, -5.0], [15.0, 10.0]);
        for b in [
            ([12.0, 0.0], [0.1, 3.0]),
            ([14.0, 0.0], [0.1, 3.0]),
            ([13.0, 1.5], [2.1, 0.1]),
            ([13.0, -1.5], [2.1, 0.1]),
        ] {
            walled.add_static_box(&Box2 {
                center: b.0,
                size: b.1,
                yaw: 0.0,
            });
        }
        walled.update(0);
        let mut p = Planner::new(PlannerConfig::default(), &walled);
        assert_eq!(
            p.plan(&walled, [5.5, 0.0, 0.0], [13.0, 0.0, 0.0], &mut path),
            PlanResult::NoPath
        );
    }
}
