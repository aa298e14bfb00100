//! The planning kernels a loop runs: sampling the trajectory (the arm's 1 kHz target in
//! visual guidance), and one replan (the planner's 10 Hz cycle: lattice search, splines,
//! Algorithm 1) on the follow_me scenario's map, from the robot's start around o3/o4.

use criterion::{criterion_group, criterion_main, Criterion};
use moca::nodes::map::scenario_boxes;
use moca_hal::sim::world::Scenario;
use moca_tasks::planning::costmap::CostmapConfig;
use moca_tasks::planning::goal::{relative, Pose6};
use moca_tasks::planning::planner::PlannerConfig;
use moca_tasks::planning::replan::{ReplanConfig, ReplanInput, ReplanStatus, Replanner};
use moca_tasks::planning::spline::{spline, Boundary};
use moca_tasks::planning::task::known_map;
use moca_tasks::planning::timing::TimingConfig;
use moca_tasks::planning::trajectory::Trajectory;
use std::hint::black_box;

fn ee_at(base: [f64; 3]) -> Pose6 {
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

fn benches(c: &mut Criterion) {
    // A 20-waypoint spline through a winding path, sampled across its whole duration.
    let times: Vec<f64> = (0..20).map(|i| i as f64 * 0.7).collect();
    let points: Vec<Pose6> = (0..20)
        .map(|i| {
            let t = i as f64 * 0.4;
            [t, t.sin(), 0.9, std::f64::consts::PI, 0.0, 0.3 * t.cos()]
        })
        .collect();
    let mut traj = Trajectory::default();
    spline(&times, &points, &Boundary::default(), &mut traj).expect("a valid spline");
    let end = times[times.len() - 1];
    let mut t = 0.0;
    c.bench_function("trajectory sample (19 quintic segments)", |b| {
        b.iter(|| {
            t = if t > end { 0.0 } else { t + 0.001 };
            black_box(traj.sample(black_box(t)))
        })
    });

    let scenario = Scenario::parse(include_str!("../config/scenarios/follow_me.toml")).expect("follow_me.toml");
    let start = [0.0, 0.0, 0.0];
    let goals = [ee_at([9.5, 0.0, 0.0]), ee_at([9.0, 2.2, 0.5])];
    let points = [[0.0, 0.0], [9.5, 0.0], [9.0, 2.2]];
    let map = known_map(CostmapConfig::default(), &scenario_boxes(&scenario), &points, 3.0).expect("map");
    let ee = ee_at(start);
    let rel = relative(&start, &ee);
    let mut replanner = Replanner::new(
        ReplanConfig::default(),
        PlannerConfig::unpadded(),
        TimingConfig::default(),
        &map,
    );
    let mut k = 0usize;
    let mut now = 0.0;
    c.bench_function("one replan: follow_me map, start to a goal past o3/o4", |b| {
        b.iter(|| {
            // The goal alternates, so every step plans anew.
            k += 1;
            now += 0.1;
            let status = replanner.step(&ReplanInput {
                now,
                base_pose: start,
                base_t_ee: &rel,
                ee_pose: ee,
                ee_goal: goals[k % 2],
                map: &map,
                look_at: None,
            });
            assert!(matches!(status, ReplanStatus::Replaced(_)), "{status:?}");
            black_box(status)
        })
    });
}

criterion_group!(planning_benches, benches);
criterion_main!(planning_benches);
