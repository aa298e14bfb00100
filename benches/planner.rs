//! The planner benchmark, in the style of Nav2's: a seeded 20 m x 20 m map at 0.05 m per
//! cell with random boxes, 100 random start/goal pairs more than 3 m apart (both poses free
//! for the footprint); for each, the SE(2) planner with the 0.6 x 0.55 m footprint, and a
//! plain 8-connected grid A* (the `pathfinding` crate) on the same map's cells where the
//! inscribed circle fits. Prints success rate, path length, planning time p50/p99/mean (each
//! pair's median of a few plans, the two planners alternating), on how many pairs ours was
//! faster, and the minimum footprint clearance the planner reports beside the true one (by
//! brute force: every motion sampled so that no point of the rectangle moves more than 1 mm,
//! each sample against every box), how many paths the rectangle touches an obstacle on, and
//! on how many the reported clearance is above the sampled one, as a table and a JSON line. Run with
//! `cargo bench --bench planner`; `cargo bench --bench planner -- scaling` times both planners
//! on maps of 10 to 100 m and two densities instead, and plots `benches/planner_scaling.svg`.

use moca_tasks::planning::costmap::{Box2, Costmap, CostmapConfig, INSCRIBED};
use moca_tasks::planning::exact::{sampled, REACH};
use moca_tasks::planning::footprint::SUMMIT_FOOTPRINT;
use moca_tasks::planning::planner::{PlanResult, Planner, PlannerConfig};
use moca_tasks::planning::spline::Boundary;
use moca_tasks::planning::timing::{allocate, TimingConfig};
use moca_tasks::planning::trajectory::Trajectory;
use moca_testkit::SplitMix64 as Rng;
use std::time::Instant;

/// Each pair is planned this many times by each planner, alternating; its time is the median.
const REPEATS: usize = 5;

/// The plain 8-connected grid A* (the `pathfinding` crate) on the cells where the inscribed
/// circle fits, costs 1000 per cell straight and 1414 diagonal, the octile heuristic.
fn grid_astar(map: &Costmap, start: (usize, usize), goal: (usize, usize)) -> Option<(Vec<(usize, usize)>, u32)> {
    let (w, h) = map.size();
    pathfinding::prelude::astar(
        &start,
        |&(x, y)| {
            let mut out = Vec::with_capacity(8);
            for (dx, dy, c) in [
                (1i64, 0i64, 1000u32),
                (-1, 0, 1000),
                (0, 1, 1000),
                (0, -1, 1000),
                (1, 1, 1414),
                (1, -1, 1414),
                (-1, 1, 1414),
                (-1, -1, 1414),
            ] {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                if nx >= 0
                    && ny >= 0
                    && (nx as usize) < w
                    && (ny as usize) < h
                    && map.cost(nx as usize, ny as usize) < INSCRIBED
                {
                    out.push(((nx as usize, ny as usize), c));
                }
            }
            out
        },
        |&(x, y)| {
            let (dx, dy) = ((x as i64 - goal.0 as i64).abs(), (y as i64 - goal.1 as i64).abs());
            (1000 * (dx.max(dy) - dx.min(dy)) + 1414 * dx.min(dy)) as u32
        },
        |&p| p == goal,
    )
}

fn median(v: &mut [f64]) -> f64 {
    percentile(v, 0.5)
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Map sides (m) and box densities (per 100 m^2) of the scaling run; the bench's own map is
/// 20 m with 11.25 boxes per 100 m^2.
const SCALING: [(f64, f64); 6] = [
    (10.0, 11.25),
    (20.0, 11.25),
    (50.0, 11.25),
    (100.0, 11.25),
    (20.0, 22.5),
    (50.0, 22.5),
];
/// Start/goal pairs per map of the scaling run, each at least a third of the side apart.
const SCALING_PAIRS: usize = 10;

/// How planning time grows with the map: for each side and density of `SCALING`, a seeded map
/// of random boxes, `SCALING_PAIRS` pairs planned once by each planner; a table, a JSON line
/// per map and `benches/planner_scaling.svg` (p50 against the side, both planners).
fn scaling() {
    println!(
        "{:>6} {:>9} {:>6} {:>10} {:>8} {:>11} {:>11} {:>11} {:>11} {:>10}",
        "side m", "boxes/100", "boxes", "cells", "found", "ours p50", "ours max", "grid p50", "grid max", "setup ms"
    );
    let mut rows = Vec::new();
    for (k, &(side, density)) in SCALING.iter().enumerate() {
        let mut rng = Rng(7 + k as u64);
        let mut map = Costmap::new(CostmapConfig::default(), [0.0, 0.0], [side, side]);
        let boxes = (density * side * side / 100.0).round() as usize;
        for _ in 0..boxes {
            map.add_static_box(&Box2 {
                center: [rng.uniform(0.5, side - 0.5), rng.uniform(0.5, side - 0.5)],
                size: [rng.uniform(0.3, 2.0), rng.uniform(0.3, 2.0)],
                yaw: rng.uniform(0.0, std::f64::consts::PI),
            });
        }
        let t0 = Instant::now();
        map.update(0);
        let mut planner = Planner::new(PlannerConfig::unpadded(), &map);
        let setup_ms = t0.elapsed().as_secs_f64() * 1e3;
        let mut path = Vec::with_capacity(1 << 16);
        let (mut ours, mut grid, mut found, mut grid_found) = (vec![], vec![], 0, 0);
        let mut codes = std::collections::BTreeMap::new();
        while ours.len() < SCALING_PAIRS {
            let pick = |rng: &mut Rng| {
                [
                    rng.uniform(0.5, side - 0.5),
                    rng.uniform(0.5, side - 0.5),
                    rng.uniform(-3.1, 3.1),
                ]
            };
            let (s, g) = (pick(&mut rng), pick(&mut rng));
            if (s[0] - g[0]).hypot(s[1] - g[1]) < side / 3.0
                || planner.footprint().pose_collides(&map, s)
                || planner.footprint().pose_collides(&map, g)
            {
                continue;
            }
            let t0 = Instant::now();
            let r = planner.plan(&map, s, g, &mut path);
            ours.push(t0.elapsed().as_secs_f64() * 1e3);
            found += usize::from(matches!(r, PlanResult::Found { .. }));
            *codes.entry(r.code()).or_insert(0) += 1;
            let (start, goal) = (map.cell([s[0], s[1]]).unwrap(), map.cell([g[0], g[1]]).unwrap());
            let t0 = Instant::now();
            grid_found += usize::from(grid_astar(&map, start, goal).is_some());
            grid.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        let (w, h) = map.size();
        let (o50, omax) = (percentile(&mut ours.clone(), 0.5), percentile(&mut ours, 1.0));
        let (g50, gmax) = (percentile(&mut grid.clone(), 0.5), percentile(&mut grid, 1.0));
        println!(
            "{side:>6.0} {density:>9.2} {boxes:>6} {:>10} {:>3}/{:<4} {o50:>8.2} ms {omax:>8.2} ms {g50:>8.2} ms {gmax:>8.2} ms {setup_ms:>10.1}",
            w * h,
            found,
            grid_found
        );
        println!(
            "{{\"planner_scaling\":{{\"side_m\":{side},\"boxes_per_100m2\":{density},\"boxes\":{boxes},\"cells\":{},\"pairs\":{SCALING_PAIRS},\"ours_found\":{found},\"grid_found\":{grid_found},\"ours_p50_ms\":{o50:.3},\"ours_max_ms\":{omax:.3},\"grid_p50_ms\":{g50:.3},\"grid_max_ms\":{gmax:.3},\"setup_ms\":{setup_ms:.1},\"codes\":{{{}}}}}}}",
            w * h,
            codes
                .iter()
                .map(|(k, v)| format!("\"{k}\":{v}"))
                .collect::<Vec<_>>()
                .join(",")
        );
        rows.push((side, density, o50, g50));
    }
    let svg = scaling_svg(&rows);
    let out = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/planner_scaling.svg");
    std::fs::write(out, svg).expect("writing the plot");
    println!("plot: {out}");
}

/// A log-log plot of the p50 planning time against the map's side, at the bench's density:
/// ours and the grid A*.
fn scaling_svg(rows: &[(f64, f64, f64, f64)]) -> String {
    let (w, h, left, bottom, top, right) = (560.0, 360.0, 70.0, 50.0, 30.0, 150.0);
    let base: Vec<_> = rows.iter().filter(|r| r.1 == SCALING[0].1).collect();
    let (x0, x1) = (5f64.log10(), 200f64.log10());
    let times = base.iter().flat_map(|r| [r.2, r.3]).filter(|t| *t > 0.0);
    let lo = times.clone().fold(f64::INFINITY, f64::min).log10().floor();
    let hi = times.fold(f64::NEG_INFINITY, f64::max).log10().ceil();
    let x = |v: f64| left + (v.log10() - x0) / (x1 - x0) * (w - left - right);
    let y = |v: f64| h - bottom - (v.max(1e-6).log10() - lo) / (hi - lo).max(1.0) * (h - bottom - top);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n"
    );
    s += &format!(
        "<text x=\"{left}\" y=\"18\">Planning time (p50 of the pairs) against the map's side, log-log</text>\n"
    );
    for side in [10.0, 20.0, 50.0, 100.0] {
        s += &format!(
            "<line x1=\"{0:.1}\" y1=\"{1}\" x2=\"{0:.1}\" y2=\"{2}\" stroke=\"#ddd\"/><text x=\"{0:.1}\" y=\"{3}\" text-anchor=\"middle\">{side} m</text>\n",
            x(side),
            top,
            h - bottom,
            h - bottom + 18.0
        );
    }
    let mut e = lo;
    while e <= hi {
        let t = 10f64.powf(e);
        s += &format!(
            "<line x1=\"{left}\" y1=\"{0:.1}\" x2=\"{1}\" y2=\"{0:.1}\" stroke=\"#ddd\"/><text x=\"{2}\" y=\"{3:.1}\" text-anchor=\"end\">{t} ms</text>\n",
            y(t),
            w - right,
            left - 6.0,
            y(t) + 4.0
        );
        e += 1.0;
    }
    for (k, (name, color)) in [("SE(2) lattice A* (ours)", "#1f77b4"), ("grid A* 8-conn", "#d62728")]
        .iter()
        .enumerate()
    {
        let pts: Vec<String> = base
            .iter()
            .map(|r| format!("{:.1},{:.1}", x(r.0), y(if k == 0 { r.2 } else { r.3 })))
            .collect();
        s += &format!(
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{color}\" stroke-width=\"2\"/>\n",
            pts.join(" ")
        );
        for p in &pts {
            let (px, py) = p.split_once(',').unwrap();
            s += &format!("<circle cx=\"{px}\" cy=\"{py}\" r=\"3\" fill=\"{color}\"/>\n");
        }
        s += &format!(
            "<text x=\"{0}\" y=\"{1}\" fill=\"{color}\">{name}</text>\n",
            w - right + 8.0,
            top + 20.0 + 18.0 * k as f64
        );
    }
    s + "</svg>\n"
}

fn main() {
    if std::env::args().any(|a| a == "scaling") {
        scaling();
        return;
    }
    let seed = 20261214;
    let mut rng = Rng(seed);
    let mut map = Costmap::new(CostmapConfig::default(), [0.0, 0.0], [20.0, 20.0]);
    for _ in 0..45 {
        map.add_static_box(&Box2 {
            center: [rng.uniform(0.5, 19.5), rng.uniform(0.5, 19.5)],
            size: [rng.uniform(0.3, 2.0), rng.uniform(0.3, 2.0)],
            yaw: rng.uniform(0.0, std::f64::consts::PI),
        });
    }
    let build = Instant::now();
    map.update(0);
    let inflation_ms = build.elapsed().as_secs_f64() * 1e3;
    let mut planner = Planner::new(PlannerConfig::unpadded(), &map);
    let mut path = Vec::with_capacity(4096);
    let (w, h) = map.size();
    let free = |p: [f64; 3], planner: &Planner| !planner.footprint().pose_collides(&map, p);
    let (mut ours_ms, mut grid_ms, mut lengths, mut grid_lengths, mut clearances) =
        (vec![], vec![], vec![], vec![], vec![]);
    let mut exact_clearances = vec![];
    let (mut found, mut grid_found, mut collisions, mut pose_collisions, mut above_exact) = (0, 0, 0, 0, 0);
    let mut widest_gap: f64 = 0.0;
    let mut codes = std::collections::BTreeMap::new();
    let mut pairs = 0;
    let mut trajectory = Trajectory::default();
    let mut timing_ms = Vec::new();
    let mut never_longer = true;
    while pairs < 100 {
        let s = [rng.uniform(0.5, 19.5), rng.uniform(0.5, 19.5), rng.uniform(-3.1, 3.1)];
        let g = [rng.uniform(0.5, 19.5), rng.uniform(0.5, 19.5), rng.uniform(-3.1, 3.1)];
        if (s[0] - g[0]).hypot(s[1] - g[1]) <= 3.0 || !free(s, &planner) || !free(g, &planner) {
            continue;
        }
        pairs += 1;
        let t0 = Instant::now();
        let r = planner.plan(&map, s, g, &mut path);
        let ours_first = t0.elapsed().as_secs_f64() * 1e3;
        *codes.entry(r.code()).or_insert(0) += 1;
        if let PlanResult::Found {
            length, min_clearance, ..
        } = r
        {
            found += 1;
            lengths.push(length);
            clearances.push(min_clearance);
            // Algorithm 1 on the path's waypoints every 0.5 m (as the replanner does).
            let mut wps = vec![[path[0][0], path[0][1], 0.9, 3.1, 0.0, path[0][2]]];
            let mut since = 0.0;
            for k in 1..path.len() {
                since += (path[k][0] - path[k - 1][0]).hypot(path[k][1] - path[k - 1][1]);
                if (since >= 0.5 && wps.len() < 31) || k == path.len() - 1 {
                    wps.push([path[k][0], path[k][1], 0.9, 3.1, 0.0, path[k][2]]);
                    since = 0.0;
                }
            }
            let t0 = Instant::now();
            let timed = allocate(
                &wps,
                &Boundary::default(),
                &TimingConfig::default(),
                pairs as u64,
                &mut trajectory,
            );
            timing_ms.push(t0.elapsed().as_secs_f64() * 1e3);
            if let Ok(t) = timed {
                never_longer &= t.length <= t.uniform_length + 1e-12;
            }
            // Independent check: the rectangle along the path and its motions, sampled.
            let truth = sampled(&map, SUMMIT_FOOTPRINT, &path, 1e-3);
            exact_clearances.push(truth);
            collisions += usize::from(truth <= 0.0);
            pose_collisions += usize::from(path.iter().any(|p| sampled(&map, SUMMIT_FOOTPRINT, &[*p], 1e-3) <= 0.0));
            above_exact += usize::from(min_clearance > truth);
            if truth < REACH {
                widest_gap = widest_gap.max(truth - min_clearance);
            }
        }
        // The plain grid A*: 8-connected cells where the inscribed circle fits.
        let start = map.cell([s[0], s[1]]).unwrap();
        let goal = map.cell([g[0], g[1]]).unwrap();
        let t0 = Instant::now();
        let res = grid_astar(&map, start, goal);
        let mut grid_times = vec![t0.elapsed().as_secs_f64() * 1e3];
        // Both planners again, alternating, for the median of their times.
        let mut ours_times = vec![ours_first];
        for _ in 1..REPEATS {
            let t0 = Instant::now();
            planner.plan(&map, s, g, &mut path);
            ours_times.push(t0.elapsed().as_secs_f64() * 1e3);
            let t0 = Instant::now();
            std::hint::black_box(grid_astar(&map, start, goal));
            grid_times.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        ours_ms.push(median(&mut ours_times));
        grid_ms.push(median(&mut grid_times));
        if let Some((cells, _)) = res {
            grid_found += 1;
            let len: f64 = cells
                .windows(2)
                .map(|c| ((c[1].0 as f64 - c[0].0 as f64).hypot(c[1].1 as f64 - c[0].1 as f64)) * map.resolution())
                .sum();
            grid_lengths.push(len);
        }
    }
    let (o50, o99) = (
        percentile(&mut ours_ms.clone(), 0.5),
        percentile(&mut ours_ms.clone(), 0.99),
    );
    let (g50, g99) = (
        percentile(&mut grid_ms.clone(), 0.5),
        percentile(&mut grid_ms.clone(), 0.99),
    );
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let (o_mean, g_mean) = (mean(&ours_ms), mean(&grid_ms));
    let ours_faster = ours_ms.iter().zip(&grid_ms).filter(|(o, g)| o < g).count();
    let min_clear = clearances.iter().copied().fold(f64::INFINITY, f64::min);
    let min_exact = exact_clearances.iter().copied().fold(f64::INFINITY, f64::min);
    println!(
        "map 20 x 20 m at 0.05 m/cell ({} x {} cells), 45 seeded boxes, inflation {:.1} ms; 100 pairs > 3 m apart",
        w, h, inflation_ms
    );
    println!(
        "{:<34} {:>8} {:>10} {:>10} {:>10} {:>10} {:>12}",
        "planner", "success", "length m", "p50 ms", "p99 ms", "mean ms", "clearance m"
    );
    println!(
        "{:<34} {:>7}% {:>10.2} {:>10.2} {:>10.2} {:>10.2} {:>12.3}",
        "SE(2) lattice A*, 0.6x0.55 box",
        found,
        mean(&lengths),
        o50,
        o99,
        o_mean,
        min_clear
    );
    println!(
        "{:<34} {:>7}% {:>10.2} {:>10.2} {:>10.2} {:>10.2} {:>12}",
        "grid A* 8-conn (pathfinding)",
        grid_found,
        mean(&grid_lengths),
        g50,
        g99,
        g_mean,
        "-"
    );
    println!(
        "times are each pair's median of {REPEATS} plans per planner, alternating; ours faster on {ours_faster} of {pairs} pairs"
    );
    println!("result codes: {codes:?}");
    println!(
        "check of the found paths (the 0.6 x 0.55 m rectangle against the boxes, every motion sampled at 1 mm): \
         smallest clearance {min_exact:.4} m; {collisions} paths touch an obstacle ({pose_collisions} at a pose \
         of the path, the others between two); on {above_exact} the reported clearance is above the sampled one, \
         and where that is below {REACH} m, at most {:.2} mm below it",
        widest_gap * 1e3
    );
    println!(
        "Algorithm 1 (N = {}, alpha = {}) on each path's waypoints: p50 {:.2} ms, p99 {:.2} ms; never longer than uniform: {never_longer}",
        TimingConfig::default().samples,
        TimingConfig::default().alpha,
        percentile(&mut timing_ms.clone(), 0.5),
        percentile(&mut timing_ms.clone(), 0.99)
    );
    println!(
        "{}",
        format_args!(
            "{{\"planner_bench\":{{\"seed\":{seed},\"ours\":{{\"success\":{found},\"mean_length_m\":{:.3},\"p50_ms\":{o50:.3},\"p99_ms\":{o99:.3},\"mean_ms\":{o_mean:.3},\"min_clearance_m\":{min_clear:.3},\"sampled_min_clearance_m\":{min_exact:.4},\"colliding_paths\":{collisions},\"clearance_above_sampled\":{above_exact},\"widest_gap_mm\":{:.2}}},\"grid_astar\":{{\"success\":{grid_found},\"mean_length_m\":{:.3},\"p50_ms\":{g50:.3},\"p99_ms\":{g99:.3},\"mean_ms\":{g_mean:.3}}},\"ours_faster_pairs\":{ours_faster}}}}}",
            mean(&lengths),
            widest_gap * 1e3,
            mean(&grid_lengths)
        )
    );
}
