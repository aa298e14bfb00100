//! Splines and Algorithm 1 against their definitions: C2 continuity at every waypoint,
//! boundary conditions, derivatives against finite differences, the time allocation never
//! longer than the uniform one and within the base's limits; bad input refused.

use moca_tasks::planning::spline::{spline, Boundary, SplineError};
use moca_tasks::planning::timing::{allocate, TimingConfig};
use moca_tasks::planning::trajectory::{Trajectory, DIM};
use moca_testkit::SplitMix64 as Rng;

/// A 10 x 10 m map (origin 0, 0) with `n` random rotated boxes 0.2-1.2 m a side, their
/// centres 0.5 m or more inside its edges; its costs not yet updated.
fn random_box_map(rng: &mut Rng, n: usize) -> moca_tasks::planning::costmap::Costmap {
    use moca_tasks::planning::costmap::{Box2, Costmap, CostmapConfig};
    let mut m = Costmap::new(CostmapConfig::default(), [0.0, 0.0], [10.0, 10.0]);
    for _ in 0..n {
        m.add_static_box(&Box2 {
            center: [rng.uniform(0.5, 9.5), rng.uniform(0.5, 9.5)],
            size: [rng.uniform(0.2, 1.2), rng.uniform(0.2, 1.2)],
            yaw: rng.uniform(0.0, 3.1),
        });
    }
    m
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

#[allow(clippy::needless_range_loop)] // parallel arrays, indexed alike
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
        let mut p = Planner::new(PlannerConfig::unpadded(), m);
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

    /// On random maps of rotated boxes, walls of laser-marked cells and a keep-out disk, for
    /// the bench's unpadded footprint and the robot's padded one: no path found touches an
    /// obstacle anywhere along it, at its poses or between them, and the clearance reported is
    /// never above the least found by sampling every motion at 2 mm and measuring each sample
    /// against every obstacle (Box2's separation, checked against GEOS below), nor more than a
    /// few millimetres below it.
    #[test]
    fn no_path_touches_an_obstacle_and_its_clearance_is_a_lower_bound() {
        use moca_tasks::planning::exact::{sampled, REACH, TOLERANCE};
        let mut rng = moca_testkit::SplitMix64(11);
        let (mut found, mut near, mut plans) = (0, 0, 0);
        let mut codes = std::collections::BTreeMap::new();
        for round in 0..24 {
            let mut m = super::random_box_map(&mut rng, 14);
            for _ in 0..2 {
                let (wall, along) = ([rng.uniform(1.0, 9.0), rng.uniform(1.0, 9.0)], rng.uniform(0.0, 3.1));
                for k in 0..12 {
                    let d = 0.05 * k as f64;
                    m.mark_disk(1, [wall[0] + d * along.cos(), wall[1] + d * along.sin()], 0.02);
                }
            }
            if round % 2 == 0 {
                m.set_keep_out(Some((
                    [rng.uniform(1.0, 9.0), rng.uniform(1.0, 9.0)],
                    rng.uniform(0.2, 0.6),
                )));
            }
            m.update(1);
            let cfg = if round % 3 == 0 {
                PlannerConfig::default()
            } else {
                PlannerConfig::unpadded()
            };
            let mut p = Planner::new(cfg, &m);
            let size = p.footprint().padded_size();
            let mut path = Vec::new();
            for _ in 0..60 {
                let s = [rng.uniform(0.5, 9.5), rng.uniform(0.5, 9.5), rng.uniform(-3.1, 3.1)];
                let g = [rng.uniform(0.5, 9.5), rng.uniform(0.5, 9.5), rng.uniform(-3.1, 3.1)];
                if p.footprint().pose_collides(&m, s) || p.footprint().pose_collides(&m, g) {
                    continue;
                }
                plans += 1;
                let r = p.plan(&m, s, g, &mut path);
                *codes.entry(r.code()).or_insert(0) += 1;
                let PlanResult::Found { min_clearance, .. } = r else {
                    continue;
                };
                found += 1;
                let truth = sampled(&m, size, &path, 2e-3);
                assert!(
                    truth > 0.0,
                    "the path from {s:?} to {g:?} touches an obstacle: {path:?}"
                );
                assert!(
                    min_clearance <= truth,
                    "reported {min_clearance} above the sampled {truth}, from {s:?} to {g:?}"
                );
                if truth < REACH {
                    near += 1;
                    assert!(
                        min_clearance >= truth - 1e-3 - TOLERANCE - 2e-3,
                        "reported {min_clearance}, sampled {truth}, from {s:?} to {g:?}"
                    );
                }
            }
        }
        // Most requests are found, and most found paths pass near an obstacle.
        assert!(found * 4 >= plans * 3, "{found} of {plans} found: {codes:?}");
        assert!(
            near * 2 >= found,
            "{near} of {found} came within {REACH} m of an obstacle"
        );
    }

    /// A goal heading of -3.1 rad reached heading pi along a corridor too narrow to turn in:
    /// the last motion's check turns the 0.04 rad between them, not the other way round, so
    /// the path ends on the exact goal.
    #[test]
    fn a_goal_across_the_yaws_wrap_is_reached_without_turning_round() {
        let mut m = Costmap::new(CostmapConfig::default(), [0.0, -2.0], [10.0, 4.0]);
        for sign in [1.0, -1.0] {
            m.add_static_box(&Box2 {
                center: [5.0, sign * 0.5],
                size: [9.0, 0.3],
                yaw: 0.0,
            });
        }
        m.update(0);
        let mut p = Planner::new(PlannerConfig::unpadded(), &m);
        let mut path = Vec::new();
        let r = p.plan(&m, [8.0, 0.0, std::f64::consts::PI], [2.0, 0.0, -3.1], &mut path);
        assert!(matches!(r, PlanResult::Found { .. }), "{r:?}");
        let end = path.last().unwrap();
        let off = (end[2] + 3.1 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        assert!(end[0] == 2.0 && end[1] == 0.0 && off.abs() < 1e-9, "ends at {end:?}");
    }

    #[test]
    fn bad_requests_get_a_result_code() {
        let m = gap_map(0.5);
        let mut p = Planner::new(PlannerConfig::unpadded(), &m);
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
        // A map of another size than the planner's: named, not indexed out of bounds.
        let small = Costmap::new(CostmapConfig::default(), [0.0, -5.0], [5.0, 5.0]);
        assert_eq!(
            p.plan(&small, [1.0, -2.0, 0.0], [4.0, -2.0, 0.0], &mut path),
            PlanResult::WrongMap
        );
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
        let mut p = Planner::new(PlannerConfig::unpadded(), &walled);
        assert_eq!(
            p.plan(&walled, [5.5, 0.0, 0.0], [13.0, 0.0, 0.0], &mut path),
            PlanResult::NoPath
        );
    }
}

mod replanning {
    use moca_tasks::planning::costmap::{Box2, Costmap, CostmapConfig};
    use moca_tasks::planning::planner::{PlanResult, Planner, PlannerConfig};
    use moca_tasks::planning::replan::{ReplaceReason, ReplanConfig, ReplanInput, ReplanStatus, Replanner};
    use moca_tasks::planning::timing::TimingConfig;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    fn rel() -> Isometry3<f64> {
        // The end effector 0.6 m ahead of the base, 0.9 m up, pointing down.
        Isometry3::from_parts(
            Translation3::new(0.6, 0.0, 0.9),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        )
    }

    fn map_with(boxes: &[Box2]) -> Costmap {
        let mut m = Costmap::new(CostmapConfig::default(), [-2.0, -6.0], [16.0, 12.0]);
        for b in boxes {
            m.add_static_box(b);
        }
        m.update(0);
        m
    }

    fn ee_at(base: [f64; 3]) -> [f64; 6] {
        let (s, c) = base[2].sin_cos();
        [
            base[0] + 0.6 * c,
            base[1] + 0.6 * s,
            0.9,
            std::f64::consts::PI,
            0.0,
            base[2],
        ]
    }

    /// A replanning step's input for the robot at `base` with its end effector at `ee`,
    /// heading for `goal` on `m`, with no point to look at.
    fn input<'a>(
        m: &'a Costmap,
        rel: &'a Isometry3<f64>,
        now: f64,
        base: [f64; 3],
        ee: [f64; 6],
        goal: [f64; 6],
    ) -> ReplanInput<'a> {
        ReplanInput {
            now,
            base_pose: base,
            base_t_ee: rel,
            ee_pose: ee,
            ee_goal: goal,
            map: m,
            look_at: None,
        }
    }

    /// The same for the robot standing at the origin.
    fn at_origin<'a>(m: &'a Costmap, rel: &'a Isometry3<f64>, now: f64, goal: [f64; 6]) -> ReplanInput<'a> {
        input(m, rel, now, [0.0; 3], ee_at([0.0; 3]), goal)
    }

    fn replanner(m: &Costmap) -> Replanner {
        Replanner::new(
            ReplanConfig::default(),
            PlannerConfig::unpadded(),
            TimingConfig::default(),
            m,
        )
    }

    #[test]
    fn a_new_trajectory_starts_from_the_current_desired_state() {
        let m = map_with(&[]);
        let mut r = replanner(&m);
        let rel = rel();
        // The robot tracks the trajectory: its base is where the trajectory wants it.
        let step = |r: &mut Replanner, now: f64, goal: [f64; 6]| {
            let (base, ee) = r
                .active()
                .and_then(|t| t.sample(now))
                .map_or(([0.0; 3], ee_at([0.0; 3])), |s| {
                    let e = s.position;
                    ([e[0] - 0.6 * e[5].cos(), e[1] - 0.6 * e[5].sin(), e[5]], e)
                });
            r.step(&input(&m, &rel, now, base, ee, goal))
        };
        assert_eq!(
            step(&mut r, 0.0, ee_at([6.0, 0.0, 0.0])),
            ReplanStatus::Replaced(ReplaceReason::First)
        );
        let before = r.active().unwrap().sample(2.0).unwrap();
        assert!(before.velocity[0] > 0.1, "moving at the switch");
        assert_eq!(
            step(&mut r, 2.0, ee_at([6.0, 3.0, 0.5])),
            ReplanStatus::Replaced(ReplaceReason::NewGoal)
        );
        let after = r.active().unwrap().sample(2.0).unwrap();
        for d in 0..6 {
            assert!((before.position[d] - after.position[d]).abs() < 1e-9, "position {d}");
            assert!((before.velocity[d] - after.velocity[d]).abs() < 1e-9, "velocity {d}");
            assert!(
                (before.acceleration[d] - after.acceleration[d]).abs() < 1e-9,
                "acceleration {d}"
            );
        }
        // The same goal, nothing better: kept.
        assert_eq!(step(&mut r, 2.1, ee_at([6.0, 3.0, 0.5])), ReplanStatus::Kept);
    }

    #[test]
    fn a_blocked_trajectory_is_replaced_at_once_and_bad_input_keeps_the_last() {
        let rel = rel();
        let free = map_with(&[]);
        let mut r = replanner(&free);
        let goal = ee_at([8.0, 0.0, 0.0]);
        r.step(&at_origin(&free, &rel, 0.0, goal));
        let first = *r.active().unwrap();
        // A cart appears across the straight route.
        let cart = map_with(&[Box2 {
            center: [4.0, 0.0],
            size: [0.8, 1.6],
            yaw: 0.0,
        }]);
        assert_eq!(
            r.step(&at_origin(&cart, &rel, 0.1, goal)),
            ReplanStatus::Replaced(ReplaceReason::Blocked)
        );
        assert_ne!(*r.active().unwrap(), first);
        let kept = *r.active().unwrap();
        let mut nan_goal = goal;
        nan_goal[1] = f64::NAN;
        assert_eq!(r.step(&at_origin(&cart, &rel, 0.2, nan_goal)), ReplanStatus::BadInput);
        assert_eq!(*r.active().unwrap(), kept);
        // The base goal at the cart's far edge: more than `goal_retreat` from a free pose.
        let inside = ee_at([4.4, 0.0, 0.0]);
        assert_eq!(
            r.step(&at_origin(&cart, &rel, 0.3, inside)),
            ReplanStatus::Failed(PlanResult::GoalInCollision)
        );
        assert_eq!(
            *r.active().unwrap(),
            kept,
            "the controller keeps the last valid trajectory"
        );
    }

    #[test]
    fn two_similar_routes_do_not_flip_from_one_replan_to_the_next() {
        let rel = rel();
        // A pillar on the straight line: around the left or the right is the same length.
        let m = map_with(&[Box2 {
            center: [5.0, 0.0],
            size: [1.0, 1.0],
            yaw: 0.0,
        }]);
        let mut r = replanner(&m);
        let goal = ee_at([10.0, 0.0, 0.0]);
        let mut base = [0.0, 0.0, 0.0];
        let mut side = None;
        let mut replaced = 0;
        for k in 0..200 {
            let now = k as f64 * 0.1;
            let ee = r
                .active()
                .and_then(|t| t.sample(now))
                .map_or(ee_at(base), |s| s.position);
            // The base follows the desired end effector exactly.
            base = [ee[0] - 0.6 * ee[5].cos(), ee[1] - 0.6 * ee[5].sin(), ee[5]];
            let status = r.step(&input(&m, &rel, now, base, ee, goal));
            if let ReplanStatus::Replaced(_) = status {
                replaced += 1;
            }
            // Which side of the pillar the active trajectory passes.
            let t = r.active().unwrap();
            let mut time = t.start_time;
            while time < t.start_time + t.duration() {
                let p = t.sample(time).unwrap().position;
                if (p[0] - 0.6 - 5.0).abs() < 0.1 {
                    let s = p[1].signum();
                    assert_eq!(*side.get_or_insert(s), s, "the route flipped at t = {now:.1} s");
                }
                time += 0.05;
            }
        }
        assert!(side.is_some(), "the route must pass the pillar");
        assert!(replaced <= 3, "{replaced} replacements of a route that was fine");
    }

    #[test]
    fn with_a_point_to_look_at_the_base_faces_it_along_the_way() {
        let rel = rel();
        let m = map_with(&[Box2 {
            center: [5.0, 0.0],
            size: [1.0, 1.0],
            yaw: 0.0,
        }]);
        let partner = [5.0, 4.0];
        // The worst heading error toward the partner along the trajectory, past its first
        // waypoint (the start heading is the robot's, and the turn toward the partner begins
        // at the first waypoint), before the goal's last metre.
        let worst = |look_at: Option<[f64; 2]>| {
            let mut r = replanner(&m);
            let status = r.step(&ReplanInput {
                look_at,
                ..at_origin(&m, &rel, 0.0, ee_at([10.0, 0.0, 0.0]))
            });
            assert_eq!(status, ReplanStatus::Replaced(ReplaceReason::First));
            let t = r.active().unwrap();
            let mut worst: f64 = 0.0;
            let mut time = 0.0;
            while time < t.duration() {
                let p = t.sample(time).unwrap().position;
                let base = [p[0] - 0.6 * p[5].cos(), p[1] - 0.6 * p[5].sin()];
                time += 0.05;
                if base[0].hypot(base[1]) < ReplanConfig::default().waypoint_spacing {
                    continue;
                }
                if base[0] > 8.0 {
                    break;
                }
                let facing = (partner[1] - base[1]).atan2(partner[0] - base[0]);
                let e = (p[5] - facing + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
                worst = worst.max(e.abs());
            }
            worst
        };
        let (facing, planned) = (worst(Some(partner)), worst(None));
        assert!(facing < 0.35, "facing the partner: worst heading error {facing:.2} rad");
        assert!(
            planned > 0.6,
            "the planner's own headings do not face them ({planned:.2} rad)"
        );
    }

    #[test]
    fn the_base_reference_turns_toward_a_point_at_its_rate_and_no_farther_than_its_limit() {
        use moca_tasks::planning::replan::FacingLimits;
        let rel = rel();
        let m = map_with(&[]);
        let mut r = replanner(&m);
        r.step(&at_origin(&m, &rel, 0.0, ee_at([8.0, 0.0, 0.0])));
        let limits = FacingLimits {
            max_turn: 1.0,
            turn_rate: 0.5,
        };
        let dt = 0.01;
        // The point to face jumps from ahead to the base's left at 1 s, then behind it at 4 s.
        let mut last: Option<f64> = None;
        let (mut at_two, mut at_four) = (f64::NAN, f64::NAN);
        let mut largest_step: f64 = 0.0;
        for k in 0..1000 {
            let now = k as f64 * dt;
            let e = r
                .active()
                .and_then(|t| t.sample(now))
                .expect("on the trajectory")
                .position;
            let pose = [e[0] - 0.6 * e[5].cos(), e[1] - 0.6 * e[5].sin(), e[5]];
            let planned = pose[2];
            let look_at = if now < 1.0 {
                [pose[0] + 5.0, pose[1]]
            } else if now < 4.0 {
                [pose[0], pose[1] + 5.0]
            } else {
                [pose[0] - 5.0, pose[1] - 0.01]
            };
            let (pose, _) = r.base_reference(now, Some(look_at), &limits, &m).unwrap();
            let turn = pose[2] - planned;
            if let Some(l) = last {
                largest_step = largest_step.max((turn - l).abs());
            }
            last = Some(turn);
            if (now - 2.0).abs() < 1e-9 {
                at_two = turn;
            }
            if (now - 3.99).abs() < 1e-9 {
                at_four = turn;
            }
        }
        assert!(
            largest_step <= limits.turn_rate * dt + 1e-9,
            "a step of {largest_step:.4} rad in {dt} s"
        );
        assert!((at_two - 0.5).abs() < 0.01, "1 s after the jump: {at_two:.3} rad");
        assert!((at_four - 1.0).abs() < 1e-9, "held at the limit: {at_four:.3} rad");
        // Just behind the base to its right: the turn goes to the limit on that side.
        assert!((last.unwrap() + 1.0).abs() < 1e-9, "{:?}", last);
    }

    #[test]
    fn a_base_goal_just_inside_an_obstacle_is_moved_back_toward_the_robot() {
        let rel = rel();
        let cart = map_with(&[Box2 {
            center: [4.0, 0.0],
            size: [0.8, 1.6],
            yaw: 0.0,
        }]);
        let planner = Planner::new(PlannerConfig::unpadded(), &cart);
        let goal_base = [3.5, 0.0, 0.0];
        assert!(
            planner.footprint().pose_collides(&cart, goal_base),
            "the requested base goal is in the cart"
        );
        let mut r = replanner(&cart);
        let status = r.step(&at_origin(&cart, &rel, 0.0, ee_at(goal_base)));
        assert_eq!(status, ReplanStatus::Replaced(ReplaceReason::First));
        let t = r.active().unwrap();
        let end = t.sample(t.duration()).unwrap().position;
        let base_end = [end[0] - 0.6, end[1], end[5]];
        assert!(
            !planner.footprint().pose_collides(&cart, base_end),
            "ends free: {base_end:?}"
        );
        let short = goal_base[0] - base_end[0];
        assert!(
            end[1].abs() < 1e-6 && short > 0.0 && short <= 1.0,
            "stops short on the way, by {short:.2} m"
        );
    }

    #[test]
    fn a_start_the_map_calls_a_collision_is_planned_from_the_nearest_free_pose() {
        // A post a few centimetres inside the footprint's front-left corner (0.3, 0.275): laser
        // noise or the grid put it there, and the robot can back away from it.
        let rel = rel();
        let post = map_with(&[Box2 {
            center: [0.3, 0.25],
            size: [0.12, 0.12],
            yaw: 0.0,
        }]);
        let planner = Planner::new(PlannerConfig::unpadded(), &post);
        assert!(planner.footprint().pose_collides(&post, [0.0; 3]), "the start collides");
        let mut r = Replanner::new(
            ReplanConfig {
                start_escape: 0.0,
                ..ReplanConfig::default()
            },
            PlannerConfig::unpadded(),
            TimingConfig::default(),
            &post,
        );
        let goal = ee_at([4.0, 0.0, 0.0]);
        assert_eq!(
            r.step(&at_origin(&post, &rel, 0.0, goal)),
            ReplanStatus::Failed(PlanResult::StartInCollision),
            "without the escape"
        );
        let mut r = replanner(&post);
        assert_eq!(
            r.step(&at_origin(&post, &rel, 0.0, goal)),
            ReplanStatus::Replaced(ReplaceReason::First)
        );
        // The trajectory begins where the end effector is and its base path moves clear
        // within start_escape (its second waypoint, mapped back to the base, is free).
        let t = r.active().unwrap();
        let first = t.sample(0.0).unwrap().position;
        assert!((first[0] - 0.6).abs() < 1e-9 && first[1].abs() < 1e-9, "{first:?}");
        let end = t.sample(t.duration()).unwrap().position;
        assert!((end[0] - goal[0]).hypot(end[1] - goal[1]) < 1e-6, "{end:?}");
        let away = (1..40)
            .map(|k| t.sample(k as f64 * 0.05).unwrap().position)
            .map(|p| [p[0] - 0.6 * p[5].cos(), p[1] - 0.6 * p[5].sin(), p[5]])
            .find(|b| !planner.footprint().pose_collides(&post, *b));
        assert!(away.is_some(), "the base never gets clear in the first 2 s");
    }

    #[test]
    fn a_robot_held_back_far_from_its_trajectory_gets_one_from_where_it_is() {
        // The collision monitor (or a push) keeps the base at the origin while the trajectory
        // runs on: past max_deviation the replanner starts over from the robot.
        let m = map_with(&[]);
        let mut r = replanner(&m);
        let rel = rel();
        let goal = ee_at([6.0, 0.0, 0.0]);
        assert_eq!(
            r.step(&at_origin(&m, &rel, 0.0, goal)),
            ReplanStatus::Replaced(ReplaceReason::First)
        );
        assert_eq!(
            r.step(&at_origin(&m, &rel, 0.1, goal)),
            ReplanStatus::Kept,
            "still close to the plan"
        );
        let far = (1..100)
            .map(|k| k as f64 * 0.1)
            .find(|t| r.step(&at_origin(&m, &rel, *t, goal)) == ReplanStatus::Replaced(ReplaceReason::Diverged))
            .expect("never replaced");
        let start = r.active().unwrap().sample(far).unwrap();
        assert!(
            (start.position[0] - 0.6).abs() < 1e-9 && start.velocity.iter().all(|v| v.abs() < 1e-9),
            "the new trajectory starts at the robot, at rest: {start:?}"
        );
    }
}

mod people {
    use moca_tasks::followme::FollowMode;
    use moca_tasks::planning::costmap::{Costmap, CostmapConfig};
    use moca_tasks::planning::task::{PlannerTask, PlanningConfig};
    use moca_tasks::vision::laser::Scan;

    /// The ranges of a laser at `origin` looking along +x over 270 degrees at 0.5-degree steps
    /// among circles (centre, radius), nothing else within 20 m.
    fn scan_of(origin: [f64; 2], circles: &[([f64; 2], f64)]) -> Vec<f64> {
        (0..541)
            .map(|i| {
                let a = (-135.0 + 0.5 * i as f64).to_radians();
                let (ux, uy) = (a.cos(), a.sin());
                circles
                    .iter()
                    .filter_map(|(c, r)| {
                        let (cx, cy) = (c[0] - origin[0], c[1] - origin[1]);
                        let along = cx * ux + cy * uy;
                        let off2 = cx * cx + cy * cy - along * along;
                        (along > 0.0 && off2 <= r * r).then(|| along - (r * r - off2).sqrt())
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    }

    /// Whether the costmap's cell at `p` is an obstacle.
    fn lethal(m: &Costmap, p: [f64; 2]) -> bool {
        let (ix, iy) = m.cell(p).unwrap();
        m.lethal(ix, iy)
    }

    #[test]
    fn a_person_the_laser_sees_by_their_legs_is_marked_as_their_body_and_the_partner_is_not() {
        let map = Costmap::new(CostmapConfig::default(), [-2.0, -5.0], [12.0, 10.0]);
        let person_radius = map.config().person_radius;
        // The laser on the base's centre (no mount offset), the base at the origin.
        let mut task = PlannerTask::new(PlanningConfig::default(), map, [0.0; 3], 0.5, 0.7);
        // A bystander's legs at (3, 1) and the partner's at (3, -1.5), the hips 0.2 m wide.
        let legs = |c: [f64; 2]| [([c[0], c[1] + 0.1], 0.06), ([c[0], c[1] - 0.1], 0.06)];
        let (bystander, partner) = ([3.0, 1.0], [3.0, -1.5]);
        let circles: Vec<_> = legs(bystander).into_iter().chain(legs(partner)).collect();
        let ranges = scan_of([0.0, 0.0], &circles);
        let scan = Scan {
            angle_min: (-135f64).to_radians(),
            angle_increment: 0.5f64.to_radians(),
            ranges: &ranges,
            range_max: 20.0,
        };
        let ee = [0.6, 0.0, 0.9, std::f64::consts::PI, 0.0, 0.0];
        let stamp_ns = 1_000_000_000;
        task.add_scan(stamp_ns, &scan, &[0.0; 3], FollowMode::Visual, &ee, Some(partner));
        task.update_map(stamp_ns, FollowMode::Haptic, Some(partner));
        let m = task.map();
        // The bystander's body around their legs: their centre between the legs and a point
        // behind them the laser never saw, but not beyond the person radius.
        assert!(lethal(m, bystander), "between the legs");
        assert!(lethal(m, [bystander[0] + 0.15, bystander[1] + 0.1]), "behind them");
        assert!(!lethal(m, [bystander[0], bystander[1] + person_radius + 0.1]));
        // The partner's returns are theirs, not an obstacle (their zone is kept otherwise).
        assert!(!lethal(m, partner) && !lethal(m, [partner[0] - 0.06, partner[1] + 0.1]));
    }
}

mod exact {
    use moca_tasks::planning::costmap::Box2;
    use moca_tasks::planning::exact::{ExactClearance, REACH, TOLERANCE};
    use moca_testkit::SplitMix64 as Rng;

    #[test]
    fn a_paths_clearance_bounds_its_motions_densely_sampled() {
        let mut rng = Rng(21);
        let size = [0.6, 0.55];
        let mut checked = 0;
        for _ in 0..40 {
            let mut map = super::random_box_map(&mut rng, 12);
            // A laser's marks: a short wall of cells.
            let wall = [rng.uniform(1.0, 9.0), rng.uniform(1.0, 9.0)];
            for k in 0..10 {
                map.mark_disk(1, [wall[0] + 0.05 * k as f64, wall[1]], 0.01);
            }
            map.update(1);
            let exact = ExactClearance::new(&map, size);
            // A path of 6 poses 0.1-0.3 m and up to 0.4 rad apart.
            let mut p = [rng.uniform(1.0, 9.0), rng.uniform(1.0, 9.0), rng.uniform(-3.1, 3.1)];
            let mut path = vec![p];
            for _ in 0..5 {
                let (step, turn, dir) = (rng.uniform(0.1, 0.3), rng.uniform(-0.4, 0.4), rng.uniform(-3.1, 3.1));
                p = [p[0] + step * dir.cos(), p[1] + step * dir.sin(), p[2] + turn];
                path.push(p);
            }
            let reported = exact.along(&path);
            // The oracle: every motion at 1 mm steps (and each pose's clearance against every
            // box and marked cell, by brute force).
            let mut dense = f64::INFINITY;
            for w in path.windows(2) {
                let n = ((w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) / 1e-3).ceil() as usize;
                for k in 0..=n {
                    let t = k as f64 / n as f64;
                    let q = [0, 1, 2].map(|i| w[0][i] + t * (w[1][i] - w[0][i]));
                    let rect = Box2 {
                        center: [q[0], q[1]],
                        size,
                        yaw: q[2],
                    };
                    let cells = map.marked_cells().map(|c| Box2 {
                        center: c,
                        size: [0.05, 0.05],
                        yaw: 0.0,
                    });
                    let nearest = map
                        .static_boxes()
                        .iter()
                        .copied()
                        .chain(cells)
                        .map(|b| rect.separation(&b))
                        .fold(f64::INFINITY, f64::min);
                    let at = exact.at(q);
                    if nearest < REACH {
                        assert!((at - nearest).abs() < 1e-12, "{at} against {nearest}");
                    } else {
                        assert!(at >= REACH && at <= nearest + 1e-12, "{at} against {nearest}");
                    }
                    dense = dense.min(nearest);
                }
            }
            assert!(
                reported <= dense + 1e-9,
                "reported {reported} above the sampled {dense}"
            );
            // 1 mm steps of the centre can miss a little of the corners' sweep.
            if dense < REACH {
                assert!(
                    reported >= dense - TOLERANCE - 2e-3,
                    "reported {reported}, sampled {dense}"
                );
                checked += 1;
            }
        }
        assert!(checked >= 10, "{checked} paths came near an obstacle");
    }

    /// 3000 random pairs of rotated boxes, their distance and whether they intersect, by
    /// Shapely (GEOS): `fixtures/make_box_pairs.py`.
    const PAIRS: &str = include_str!("fixtures/box_pairs.csv");

    #[test]
    fn box_overlap_and_separation_agree_with_geos() {
        let (mut pairs, mut near) = (0, 0);
        for line in PAIRS.lines().skip(1) {
            let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
            let boxed = |o: usize| Box2 {
                center: [v[o], v[o + 1]],
                size: [v[o + 2], v[o + 3]],
                yaw: v[o + 4],
            };
            let (a, b) = (boxed(0), boxed(5));
            let (distance, intersects) = (v[10], v[11] == 1.0);
            assert_eq!(a.overlaps(&b), intersects, "{line}");
            assert_eq!(b.overlaps(&a), intersects, "{line}");
            let ours = a.separation(&b);
            assert!((ours - distance).abs() < 1e-9, "{line}: {ours}");
            assert!((b.separation(&a) - ours).abs() < 1e-12, "{line}");
            pairs += 1;
            near += usize::from(distance > 0.0 && distance < 0.05);
        }
        assert_eq!(pairs, 3000);
        assert!(near >= 20, "{near} pairs within 5 cm of touching");
    }
}
