//! One update of the localization (the particle filter's motion, weighing and resampling) on
//! the follow_me scenario's map, with a scan of the sim's laser from the robot's start: the
//! default 500 particles and 60 returns, and 2000 particles; then 2000 updates of each timed
//! one by one, for their p50 and p99.

use criterion::{criterion_group, criterion_main, Criterion};
use moca::nodes::map::scenario_boxes;
use moca_hal::sim::geometry::Rect;
use moca_hal::sim::laser::{LaserModel, LaserModelConfig};
use moca_hal::sim::world::Scenario;
use moca_tasks::localization::field::LikelihoodField;
use moca_tasks::localization::grid::OccupancyGrid;
use moca_tasks::localization::{LocalizationConfig, LocalizationInput, Localizer};
use moca_tasks::vision::laser::Scan;

fn benches(c: &mut Criterion) {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/scenarios/follow_me.toml"))
        .expect("the follow_me scenario");
    let scenario = Scenario::parse(&text).expect("a valid scenario");
    let boxes = scenario_boxes(&scenario);
    let grid = OccupancyGrid::from_boxes([-4.0, -6.0], [18.0, 14.0], 0.05, &boxes).expect("a grid");
    let field = LikelihoodField::from_boxes(&grid, &boxes, LocalizationConfig::default().max_distance);
    let mount = [0.25, 0.0, 0.0];
    let mut laser = LaserModel::new(LaserModelConfig::default(), mount, 1);
    let rects: Vec<Rect> = boxes
        .iter()
        .map(|b| Rect {
            center: b.center,
            size: b.size,
            yaw: b.yaw,
        })
        .collect();
    let start = scenario.base.initial_pose;
    laser.capture(0, &start, &rects, &[]);
    let scan = *laser.take_scan().expect("a scan at time 0");
    let ranges: Vec<f64> = scan.valid_ranges().expect("a well-formed scan").to_vec();
    for particles in [500, 2000] {
        let cfg = LocalizationConfig {
            particles,
            ..LocalizationConfig::default()
        };
        let mut loc = Localizer::new(cfg, field.clone(), start, 3);
        let scan_of = || {
            Some((
                Scan {
                    angle_min: scan.angle_min,
                    angle_increment: scan.angle_increment,
                    ranges: &ranges,
                    range_max: scan.range_max,
                },
                mount,
            ))
        };
        loc.step(&LocalizationInput {
            odometry: [0.0; 3],
            scan: scan_of(),
            people: &[],
        });
        let mut x = 0.0;
        let mut times: Vec<f64> = (0..2000)
            .map(|_| {
                x = 0.06 - x;
                let t0 = std::time::Instant::now();
                let out = loc.step(&LocalizationInput {
                    odometry: [x, 0.0, 0.0],
                    scan: scan_of(),
                    people: &[],
                });
                assert!(out.updated);
                t0.elapsed().as_secs_f64() * 1e6
            })
            .collect();
        times.sort_by(f64::total_cmp);
        println!(
            "localization update, {particles} particles, {} returns: p50 {:.0} us, p99 {:.0} us, max {:.0} us over {} updates",
            loc.step(&LocalizationInput {
                odometry: [0.06 - x, 0.0, 0.0],
                scan: scan_of(),
                people: &[],
            })
            .beams,
            times[times.len() / 2],
            times[times.len() * 99 / 100],
            times[times.len() - 1],
            times.len()
        );
        x = 0.06 - x;
        c.bench_function(&format!("localization update, {particles} particles"), |b| {
            b.iter(|| {
                // Each update 6 cm back or forth: the filter moves and weighs every time.
                x = 0.06 - x;
                let out = loc.step(&LocalizationInput {
                    odometry: [x, 0.0, 0.0],
                    scan: scan_of(),
                    people: &[],
                });
                assert!(out.updated);
                out.pose
            })
        });
    }
}

criterion_group!(localization, benches);
criterion_main!(localization);
