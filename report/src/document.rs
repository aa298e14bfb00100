//! A run's directory: `report.md` (the outcome against the paper's checks, the phase
//! timeline, collisions, the partner's impulse against carrying the toolbox by hand, the
//! per-task timing, the kernel), `paths.svg` (the paper's Fig. 4: the partner tracked, the
//! goals, the planned and executed paths, the obstacles) and `signals.svg` (Fig. 5: distance,
//! joint speed, end-effector force, tracked, mode over time).

use crate::record::{ModeChange, RunReport, TracePoint};
use crate::svg::{document, escape, nice_step, polylines, COLOURS};
use moca_hal::sim::world::{PartnerStep, Scenario};
use moca_tasks::followme::FollowMeConfig;
use std::fmt::Write as _;

/// When each of the paper's three phases began (s), if they came in order: phase 1 the first
/// visual guidance; phase 2 the haptic guidance that led to the grasp; phase 3 the first
/// visual guidance after the primitive returned.
pub fn phase_starts(timeline: &[ModeChange]) -> Option<[f64; 3]> {
    let first = |from: usize, mode: &str| timeline[from..].iter().position(|m| m.mode == mode).map(|i| from + i);
    let p1 = first(0, "visual")?;
    let grasp = first(p1, "grasp")?;
    let p2 = timeline[p1..grasp]
        .iter()
        .rposition(|m| m.mode == "haptic")
        .map(|i| p1 + i)?;
    let back = first(grasp, "return")?;
    let p3 = first(back, "visual")?;
    Some([timeline[p1].t, timeline[p2].t, timeline[p3].t])
}

/// "median X m, p95 Y m" of an error's two figures.
fn median_and_p95(e: [f64; 2]) -> String {
    if e.iter().all(|v| v.is_finite()) {
        format!("median {:.3} m, p95 {:.3} m", e[0], e[1])
    } else {
        "no estimate to compare".to_string()
    }
}

/// A check's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Met.
    Met,
    /// Not met: `moca sim` exits 2.
    Failed,
    /// Not judged: the run ended before the scenario did (`--duration`, a stop), and what it
    /// checks is the scenario's end.
    NotJudged,
}

impl Verdict {
    fn of(ok: bool) -> Self {
        if ok {
            Verdict::Met
        } else {
            Verdict::Failed
        }
    }

    /// How the report and the command line show it.
    pub fn label(self) -> &'static str {
        match self {
            Verdict::Met => "ok",
            Verdict::Failed => "FAILED",
            Verdict::NotJudged => "not judged",
        }
    }
}

/// What the end-to-end checks of the paper's experiment found, each with its verdict.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    /// What is checked.
    pub what: &'static str,
    /// The figure measured.
    pub value: String,
    /// What it must be.
    pub target: String,
    /// Whether it is.
    pub verdict: Verdict,
}

impl Check {
    /// Whether it was met.
    pub fn ok(&self) -> bool {
        self.verdict == Verdict::Met
    }
}

/// Whether the scenario has the paper's manipulation (the partner guides the hand to an
/// object): then the phase, toolbox and impulse checks apply.
pub fn has_manipulation(scenario: &Scenario) -> bool {
    scenario
        .partner
        .step
        .iter()
        .any(|s| matches!(s, PartnerStep::Guide { .. }))
}

/// Whether the run went to the scenario's end (within a tick).
pub fn ran_to_the_end(report: &RunReport, scenario: &Scenario) -> bool {
    report.simulated_s >= scenario.duration - 1e-3
}

/// The checks of the follow-me experiment on `report` (those of the manipulation only where
/// the scenario has one). On a run that ended before the scenario did, the checks of what
/// holds throughout (collisions, the interaction zone where there was visual guidance) are
/// judged and those of the scenario's end are not.
pub fn checks(report: &RunReport, followme: &FollowMeConfig, scenario: &Scenario) -> Vec<Check> {
    let manipulation = has_manipulation(scenario);
    let complete = ran_to_the_end(report, scenario);
    let at_the_end = |ok: bool| if complete { Verdict::of(ok) } else { Verdict::NotJudged };
    let phases = phase_starts(&report.timeline);
    let arrive = followme.delta_safety + crate::record::ARRIVAL_SLACK;
    let mut checks = Vec::with_capacity(6);
    if manipulation {
        checks.push(Check {
            what: "the three phases, in order",
            value: phases.map_or("not all".into(), |p| {
                format!("visual {:.1} s, haptic {:.1} s, visual {:.1} s", p[0], p[1], p[2])
            }),
            target: "1, 2, 3".into(),
            verdict: if phases.is_some() {
                Verdict::Met
            } else {
                at_the_end(false)
            },
        });
        checks.push(Check {
            what: "the toolbox",
            value: report.toolbox.clone(),
            target: "on_carriage".into(),
            verdict: at_the_end(report.toolbox == "on_carriage"),
        });
    }
    checks.push(Check {
        what: "collisions of the base",
        value: format!("{} ({:.2} s)", report.collisions, report.collision_s),
        target: "0".into(),
        verdict: Verdict::of(report.collisions == 0),
    });
    // A distance never measured (no visual guidance, no end) is no data, and meets no target.
    let closest = report.min_visual_partner_distance_m;
    checks.push(Check {
        what: "closest end effector to partner in visual guidance",
        value: metres(closest, "no data: no visual guidance"),
        target: format!("> delta_human = {:.2} m", followme.delta_human),
        verdict: if closest.is_finite() {
            Verdict::of(closest > followme.delta_human)
        } else {
            at_the_end(false)
        },
    });
    let last = report.final_partner_distance_m;
    checks.push(Check {
        what: "end effector to partner at the end",
        value: metres(last, "no data"),
        target: format!("<= delta_safety + 0.3 = {arrive:.2} m"),
        verdict: at_the_end(last.is_finite() && last <= arrive),
    });
    if manipulation {
        checks.push(Check {
            what: "partner's impulse in haptic guidance",
            value: format!("{:.1} N s", report.haptic_impulse_ns),
            target: format!("< by hand {:.1} N s", report.by_hand_impulse_ns),
            verdict: at_the_end(report.grasp_s.is_some() && report.haptic_impulse_ns < report.by_hand_impulse_ns),
        });
    }
    checks
}

/// `m` in metres, or `missing` when it was never measured (not finite).
fn metres(m: f64, missing: &str) -> String {
    if m.is_finite() {
        format!("{m:.2} m")
    } else {
        missing.to_string()
    }
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

/// `report.md`.
pub fn markdown(
    report: &RunReport,
    scenario: &Scenario,
    followme: &FollowMeConfig,
    wall_s: f64,
    kernel: &str,
    rt: bool,
) -> String {
    let mut s = String::new();
    let lockstep = report.loops.is_empty();
    let _ = writeln!(
        s,
        "# moca sim: {} ({}, seed {})\n",
        report.scenario,
        if lockstep { "lockstep" } else { "multi-process" },
        report.seed
    );
    let _ = writeln!(
        s,
        "{:.1} s simulated in {:.1} s of wall time ({:.1}x real time) on kernel {} ({}PREEMPT_RT). {}\n",
        report.simulated_s,
        wall_s,
        report.simulated_s / wall_s.max(1e-9),
        kernel,
        if rt { "" } else { "not " },
        if lockstep {
            "Every task ran in one process on a virtual clock, 1 ms per tick."
        } else {
            "Every task ran in its own process on the runtime (iceoryx2 topics, periodic loops on \
             CLOCK_MONOTONIC); the recorder sampled the topics at 100 Hz."
        }
    );
    s.push_str("## Outcome\n\n| check | measured | target | |\n| --- | --- | --- | --- |\n");
    for c in checks(report, followme, scenario) {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            c.what,
            c.value,
            c.target,
            match c.verdict {
                Verdict::Failed => "**FAILED**",
                v => v.label(),
            }
        );
    }
    if !ran_to_the_end(report, scenario) {
        let _ = writeln!(
            s,
            "\nThe run ended at {:.1} s of the scenario's {:.1} s: the checks of its end are not judged.",
            report.simulated_s, scenario.duration
        );
    }
    let _ = writeln!(
        s,
        "\nThe partner's impulse is the estimated end-effector force integrated over haptic guidance, \
         as the paper computes it ({:.1} N s from the push the sim's partner applied). By hand is m g T \
         for the {:.1} kg toolbox over T = {} (the paper: 441 N s by hand against 292.7 N s guided).\n",
        report.haptic_push_impulse_ns,
        scenario.toolbox.mass,
        match (report.grasp_s, report.arrival_s) {
            (Some(g), Some(a)) => format!("{:.1} s from the grasp ({g:.1} s) to the arrival ({a:.1} s)", a - g),
            (Some(g), None) => format!(
                "{:.1} s from the grasp to the end (the robot did not arrive)",
                report.simulated_s - g
            ),
            _ => "0 (no grasp)".into(),
        }
    );
    let _ = writeln!(
        s,
        "Clearance of the base's footprint: {:.2} m to the nearest obstacle, {:.2} m to the partner's body. \
         Base travel {:.2} m; {} goals sent, turned toward the partner {} times by {} rad; {} replans failed (the last trajectory kept); \
         the collision monitor slowed {} base cycles ({:.1} s).\n",
        report.min_obstacle_clearance_m,
        report.min_partner_clearance_m,
        report.base_travel_m,
        report.goals_sent.len(),
        report.refaces,
        moca_tasks::followme::REFACE_REPORTED,
        report.plan_failures,
        report.monitor_stops,
        report.monitor_stops as f64 * 1e-3
    );
    s.push_str("## Phase timeline\n\n| t (s) | mode |\n| --- | --- |\n");
    for m in &report.timeline {
        let _ = writeln!(s, "| {:.2} | {} |", m.t, m.mode);
    }
    if !report.hits.is_empty() {
        s.push_str("\n## Collisions\n\n| t (s) | base x, y, yaw | with |\n| --- | --- | --- |\n");
        for h in &report.hits {
            let _ = writeln!(
                s,
                "| {:.2} | {:.2}, {:.2}, {:.2} | {} |",
                h.t, h.pose[0], h.pose[1], h.pose[2], h.with
            );
        }
    }
    if !report.compute.is_empty() {
        s.push_str(
            "\n## Compute time per task step (us)\n\nWall-clock time of each task's step in the lockstep \
             process; there are no periodic loops to wake, so wake-up latency does not apply (the \
             multi-process run measures it).\n\n| task | rate (Hz) | steps | min | p50 | p99 | p99.9 | max |\n\
             | --- | --- | --- | --- | --- | --- | --- | --- |\n",
        );
        for t in &report.compute {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} |",
                t.task,
                t.rate_hz,
                t.count,
                us(t.min_ns),
                us(t.p50_ns),
                us(t.p99_ns),
                us(t.p999_ns),
                us(t.max_ns)
            );
        }
    }
    if !report.loops.is_empty() {
        s.push_str(
            "\n## Loop latency (us)\n\nEvery process's periodic loop: wake-up latency (wake-up minus \
             deadline) and compute time of its step; an overrun is a cycle that ended after the next \
             deadline.\n\n| loop | rate (Hz) | priority | cycles | overruns | wake-up min / p50 / p99 / \
             p99.9 / max | compute min / p50 / p99 / p99.9 / max |\n| --- | --- | --- | --- | --- | --- | --- |\n",
        );
        for l in &report.loops {
            // A loop whose process died: its figures end where it did.
            let died = report
                .processes
                .iter()
                .find(|p| p.name == l.name)
                .and_then(|p| p.first_failure())
                .map(|e| format!(" (died at {:.1} s: {})", e.at_s, e.how))
                .unwrap_or_default();
            let d = |x: &moca_runtime::msg::Distribution| {
                format!(
                    "{} / {} / {} / {} / {}",
                    us(x.min),
                    us(x.p50),
                    us(x.p99),
                    us(x.p999),
                    us(x.max)
                )
            };
            let _ = writeln!(
                s,
                "| {}{} | {} | {} | {} | {} ({:.3} %) | {} | {} |",
                l.name,
                died,
                l.rate_hz,
                if l.priority > 0 {
                    format!("FIFO {}", l.priority)
                } else {
                    "other".into()
                },
                l.cycles,
                l.overruns,
                100.0 * l.overrun_share(),
                d(&l.wakeup),
                d(&l.compute)
            );
        }
    }
    if !report.faults.is_empty() {
        s.push_str("\n## Faults injected\n\n| node | fault | asked at | injected at | process |\n| --- | --- | --- | --- | --- |\n");
        for f in &report.faults {
            let _ = writeln!(
                s,
                "| {} | {}{} | {:.2} s | {:.3} s | {} |",
                f.node,
                f.kind,
                f.for_s.map_or(String::new(), |d| format!(" for {d:.1} s")),
                f.at_s,
                f.injected_at_s,
                f.pid.map_or("-".to_string(), |p| format!("pid {p}"))
            );
        }
    }
    if !report.processes.is_empty() {
        s.push_str(
            "\n## Processes\n\nEvery process of the run and each of its exits (seconds since the \
             processes started).\n\n| process | restarts | exits |\n| --- | --- | --- |\n",
        );
        for p in &report.processes {
            let exits = p
                .exits
                .iter()
                .map(|e| {
                    format!(
                        "{:.1} s: pid {} {}{}",
                        e.at_s,
                        e.pid,
                        e.how,
                        if e.restarted { ", restarted" } else { "" }
                    )
                })
                .collect::<Vec<_>>()
                .join("; ");
            let _ = writeln!(
                s,
                "| {}{} | {} | {} |",
                p.name,
                if p.failed() { " (failed)" } else { "" },
                p.restarts,
                if exits.is_empty() { "none".to_string() } else { exits }
            );
        }
    }
    if let Some(f) = &report.fci {
        let _ = writeln!(
            s,
            "\n## The arm over FCI\n\nThe arm node drove the world's arm through a virtual Panda on the \
             Panda's own protocol (libfranka 0.9, protocol 5). Of {} states sent in the torque motion, \
             {} ({:.3} %) were answered in time by a command for that state; {} were not (the robot \
             kept the last torque), {} command(s) came late, {} datagram(s) were not a command; {} \
             reflex(es). The robot's `control_command_success_rate`: lowest {:.2}, mean {:.4}.",
            f.motion_states,
            f.answered,
            100.0 * f.answered_share(),
            f.lost,
            f.late,
            f.malformed,
            f.reflexes,
            f.success_rate[0],
            f.success_rate[1]
        );
    }
    if let Some(r) = &report.ros2 {
        let ms = |v: &[f64; 3]| {
            let one = |x: f64| {
                if x.is_finite() {
                    format!("{:.3}", x * 1e-3)
                } else {
                    ">200".to_string()
                }
            };
            format!("{} / {} / {} ms", one(v[0]), one(v[1]), one(v[2]))
        };
        let _ = writeln!(
            s,
            "\n## The base over ROS 2\n\nThe base node drove the world's base through a simulated \
             Robotnik driver over DDS (`geometry_msgs/Twist` in, `nav_msgs/Odometry` out at 100 Hz). \
             The driver took {} twist(s) and refused {} ({} that did not decode; {} peer endpoint(s) \
             of another type); its watchdog stopped the base {} time(s). Of {} odometry messages sent \
             from the first the base took (before it, DDS had not matched its reader), {} were \
             seen to reach the base.\n\n\
             | Over DDS (p50 / p99 / max) | |\n|---|---|\n\
             | a twist's delivery, base loop to driver | {} |\n\
             | an odometry message's delivery, driver to base | {} |\n\
             | command to odometry: base loop to the base holding odometry measured after the driver took the command ({} commands) | {} |",
            r.twists,
            r.refused,
            r.malformed,
            r.wrong_type_peers,
            r.watchdog_stops,
            r.odometry,
            r.odometry_seen,
            ms(&r.command_us),
            ms(&r.odometry_us),
            r.round_trips,
            ms(&r.command_to_odometry_us)
        );
    }
    let pose = |what: &str, m: [f64; 2], deg: [f64; 2]| {
        if m.iter().chain(&deg).all(|v| v.is_finite()) {
            format!(
                "{what}: position median {:.3} m, p95 {:.3} m; heading median {:.2} deg, p95 {:.2} deg",
                m[0], m[1], deg[0], deg[1]
            )
        } else {
            format!("{what}: nothing to compare")
        }
    };
    let localization = if report.localization_error_m.iter().all(|v| v.is_finite()) {
        format!(
            "{} (largest {:.3} m)",
            pose(
                "the localization's",
                report.localization_error_m,
                report.localization_heading_error_deg
            ),
            report.localization_max_error_m
        )
    } else {
        "the localization did not run (`[localization] enabled = false`): the robot believed its odometry".into()
    };
    let _ = writeln!(
        s,
        "\n## Where the base is\n\nAgainst the base's true pose, every 10 ms: {}; {}.",
        pose(
            "the odometry's",
            report.odometry_error_m,
            report.odometry_heading_error_deg
        ),
        localization
    );
    let margin = report.min_separation_margin_m;
    let _ = writeln!(
        s,
        "\n## Separation\n\nThe goal's distance from the partner: `{}`{}. In visual guidance, the true separation (the \
         nearer of the end effector and the footprint to the partner) against the protective separation distance S_p \
         the robot computed (ISO/TS 15066: the partner's approach at 1.6 m/s while the robot reacts and stops, the \
         robot's own, the intrusion and the uncertainties of both positions): {}.",
        report.separation_mode,
        if report.separation_mode == "fixed" {
            " (delta_safety; S_p computed, not acted on)".to_string()
        } else {
            " (S_p at rest; the base slows toward the partner to keep outside S_p)".to_string()
        },
        if margin.is_finite() {
            format!(
                "smallest margin {margin:.3} m; below S_p for {:.2} s, of which {:.2} s with the base approaching the \
                 partner (faster than {:.2} m/s), at up to {:.2} m/s{}",
                report.below_protective_s,
                report.approaching_inside_protective_s,
                crate::record::STILL_TOWARD,
                report.approach_inside_protective_m_s,
                if report.approach_inside_protective_at_s.is_finite() {
                    format!(" (at {:.1} s)", report.approach_inside_protective_at_s)
                } else {
                    String::new()
                }
            )
        } else {
            "never computed (no partner placed in visual guidance)".to_string()
        }
    );
    let _ = writeln!(
        s,
        "\n## Vision\n\n{} estimates at 10 Hz, the partner tracked in {}; {} identity change(s); against the truth, on the map as the robot believes it is (so the error of its pose counts), \
         the neck's error when seen: {}; where the partner stands (their track, seen or coasting) against the truth relative to the robot (the error of its pose taken out): {}.\n\n## Arm and base\n\n{} law failure(s), {} safety \
         fault(s) of the arm, {} base cycle(s) past its speed limits; largest push on the hand {:.1} N.",
        report.vision_estimates,
        report.partner_tracked,
        report.partner_switches,
        median_and_p95(report.neck_error_m),
        median_and_p95(report.position_error_m),
        report.law_failures,
        report.safety_faults,
        report.base_limit_faults,
        report.max_push_n
    );
    s
}

/// Maps world x-y (m) onto the plot's pixels with one scale for both axes.
struct Frame {
    lo: [f64; 2],
    scale: f64,
    left: f64,
    top: f64,
    height: f64,
}

impl Frame {
    fn px(&self, p: [f64; 2]) -> (f64, f64) {
        (
            self.left + (p[0] - self.lo[0]) * self.scale,
            self.top + self.height - (p[1] - self.lo[1]) * self.scale,
        )
    }
}

fn polyline(s: &mut String, f: &Frame, pts: impl Iterator<Item = [f64; 2]>, style: &str) {
    s.push_str(&polylines(
        pts.map(|p| {
            if p.iter().all(|v| v.is_finite()) {
                f.px(p)
            } else {
                (f64::NAN, f64::NAN)
            }
        }),
        style,
    ));
}

/// A walker's path as the scenario scripts it (looped back to its start when it loops).
fn walker_path(w: &moca_hal::sim::world::WalkerConfig) -> Vec<[f64; 2]> {
    let mut p = w.path.clone();
    if w.looped {
        p.extend(w.path.first().copied());
    }
    p
}

/// `paths.svg`: the x-y plane as the paper's Fig. 4 draws it: the obstacles (labelled), the
/// toolbox, the robot's start and the partner's final place, the partner's true path and as
/// tracked, the goals sent, the planned and executed end effector, the base, the walkers.
pub fn paths_svg(report: &RunReport, scenario: &Scenario) -> String {
    let trace = &report.trace;
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let mut grow = |p: [f64; 2]| {
        if p.iter().all(|v| v.is_finite()) {
            lo = [lo[0].min(p[0]), lo[1].min(p[1])];
            hi = [hi[0].max(p[0]), hi[1].max(p[1])];
        }
    };
    for t in trace {
        grow([t.base[0], t.base[1]]);
        grow(t.partner);
    }
    for o in &scenario.obstacle {
        grow(o.center);
    }
    for w in &scenario.walker {
        w.path.iter().for_each(|p| grow(*p));
    }
    if !lo[0].is_finite() {
        lo = [0.0; 2];
        hi = [1.0; 2];
    }
    let margin = 1.0;
    lo = [lo[0] - margin, lo[1] - margin];
    hi = [hi[0] + margin, hi[1] + margin];
    let (width, left, right, top, bottom) = (1000.0, 70.0, 20.0, 40.0, 130.0);
    let scale = (width - left - right) / (hi[0] - lo[0]);
    let height = (hi[1] - lo[1]) * scale;
    let f = Frame {
        lo,
        scale,
        left,
        top,
        height,
    };
    let total_h = top + height + bottom;
    let mut s = document(
        width,
        total_h,
        &format!(
            "{} (seed {}): partner tracked, goals, planned and executed paths",
            report.scenario, report.seed
        ),
    );
    // A 1 m grid, labelled on both axes.
    let mut x = lo[0].ceil();
    while x <= hi[0] {
        let (px, _) = f.px([x, lo[1]]);
        let _ = writeln!(
            s,
            "<line x1=\"{px:.1}\" y1=\"{top}\" x2=\"{px:.1}\" y2=\"{:.1}\" stroke=\"#eee\"/><text class=\"x-tick\" x=\"{px:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{x}</text>",
            top + height,
            top + height + 16.0
        );
        x += 1.0;
    }
    let mut y = lo[1].ceil();
    while y <= hi[1] {
        let (_, py) = f.px([lo[0], y]);
        let _ = writeln!(
            s,
            "<line x1=\"{left}\" y1=\"{py:.1}\" x2=\"{:.1}\" y2=\"{py:.1}\" stroke=\"#eee\"/><text class=\"y-tick\" x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{y}</text>",
            width - right,
            left - 6.0,
            py + 4.0
        );
        y += 1.0;
    }
    let _ = writeln!(
        s,
        "<text class=\"x-label\" x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">x (m), world frame</text>\
         <text class=\"y-label\" x=\"18\" y=\"{:.1}\" text-anchor=\"middle\" transform=\"rotate(-90 18 {:.1})\">y (m)</text>",
        left + (width - left - right) / 2.0,
        top + height + 34.0,
        top + height / 2.0,
        top + height / 2.0
    );
    for (i, o) in scenario.obstacle.iter().enumerate() {
        let (sn, cs) = o.yaw.sin_cos();
        let (hx, hy) = (o.size[0] / 2.0, o.size[1] / 2.0);
        let pts: Vec<String> = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
            .iter()
            .map(|(a, b)| {
                let (px, py) = f.px([o.center[0] + cs * a - sn * b, o.center[1] + sn * a + cs * b]);
                format!("{px:.1},{py:.1}")
            })
            .collect();
        let (cx, cy) = f.px(o.center);
        let _ = writeln!(
            s,
            "<polygon class=\"obstacle\" points=\"{}\" fill=\"#888\"/><text class=\"obstacle-label\" x=\"{cx:.1}\" y=\"{:.1}\" text-anchor=\"middle\" font-size=\"11\">obstacle[{i}]</text>",
            pts.join(" "),
            cy - hy.max(hx) * scale - 4.0
        );
    }
    for w in &scenario.walker {
        polyline(
            &mut s,
            &f,
            walker_path(w).into_iter(),
            "class=\"walker\" stroke=\"#9c6ade\" stroke-width=\"1.5\" stroke-dasharray=\"2,3\"",
        );
    }
    let styles = [
        ("partner", "stroke=\"#bbb\" stroke-width=\"1.5\""),
        ("base", "stroke=\"#9467bd\" stroke-width=\"1\""),
        (
            "planned",
            "stroke=\"#ff7f0e\" stroke-width=\"2\" stroke-dasharray=\"6,4\"",
        ),
        ("executed", "stroke=\"#d62728\" stroke-width=\"1.3\""),
    ];
    polyline(
        &mut s,
        &f,
        trace.iter().map(|t| t.partner),
        &format!("class=\"partner\" {}", styles[0].1),
    );
    polyline(
        &mut s,
        &f,
        trace.iter().map(|t| [t.base[0], t.base[1]]),
        &format!("class=\"base\" {}", styles[1].1),
    );
    polyline(
        &mut s,
        &f,
        trace.iter().map(|t| t.ee_planned),
        &format!("class=\"planned\" {}", styles[2].1),
    );
    polyline(
        &mut s,
        &f,
        trace.iter().map(|t| t.ee),
        &format!("class=\"executed\" {}", styles[3].1),
    );
    // The partner as tracked, a circle where it moved by 0.25 m at least.
    let mut last = [f64::INFINITY; 2];
    for t in trace.iter().filter(|t| t.partner_tracked) {
        if (t.tracked[0] - last[0]).hypot(t.tracked[1] - last[1]) >= 0.25 {
            last = t.tracked;
            let (px, py) = f.px(t.tracked);
            let _ = writeln!(
                s,
                "<circle class=\"tracked\" cx=\"{px:.1}\" cy=\"{py:.1}\" r=\"3\" fill=\"none\" stroke=\"{}\"/>",
                COLOURS[0]
            );
        }
    }
    for g in &report.goals_sent {
        let (px, py) = f.px([g[1], g[2]]);
        let _ = writeln!(
            s,
            "<circle class=\"goal\" cx=\"{px:.1}\" cy=\"{py:.1}\" r=\"5\" fill=\"{}\"/>",
            COLOURS[2]
        );
    }
    // The toolbox, the start and the end, marked and named.
    let tb = scenario.toolbox.position;
    let (start, end) = (scenario.base.initial_pose, scenario.partner_end());
    // Each label on its own side: the toolbox's below left (its stand's label is above), the
    // end's above right.
    for (class, at, shape, label, (dx, dy, anchor)) in [
        ("toolbox", [tb[0], tb[1]], "rect", "toolbox", (-8.0, 16.0, "end")),
        ("start", [start[0], start[1]], "triangle", "start", (8.0, -8.0, "start")),
        ("end", end, "star", "partner's end", (8.0, -10.0, "start")),
    ] {
        let (px, py) = f.px(at);
        let mark = match shape {
            "rect" => format!(
                "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"10\" height=\"8\" fill=\"#d62728\"/>",
                px - 5.0,
                py - 4.0
            ),
            "triangle" => format!(
                "<polygon points=\"{:.1},{:.1} {:.1},{:.1} {:.1},{:.1}\" fill=\"#2ca02c\"/>",
                px,
                py - 7.0,
                px - 6.0,
                py + 5.0,
                px + 6.0,
                py + 5.0
            ),
            _ => format!(
                "<circle cx=\"{px:.1}\" cy=\"{py:.1}\" r=\"6\" fill=\"none\" stroke=\"#e377c2\" stroke-width=\"2.5\"/>"
            ),
        };
        let _ = writeln!(
            s,
            "<g class=\"{class}\">{mark}<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"{anchor}\" font-size=\"11\">{}</text></g>",
            px + dx,
            py + dy,
            escape(label)
        );
    }
    // The carriage is on the robot: where it was at the end.
    if let Some(t) = trace.last() {
        let (sn, cs) = t.base[2].sin_cos();
        let k = scenario.carriage;
        let (px, py) = f.px([t.base[0] + cs * k[0] - sn * k[1], t.base[1] + sn * k[0] + cs * k[1]]);
        let _ = writeln!(
            s,
            "<g class=\"carriage\"><rect x=\"{:.1}\" y=\"{:.1}\" width=\"8\" height=\"8\" fill=\"#8c564b\"/><text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\" font-size=\"11\">carriage (end)</text></g>",
            px - 4.0,
            py - 4.0,
            px - 8.0,
            py - 8.0
        );
    }
    // The legend: each swatch drawn as what it stands for.
    let mut legend: Vec<(String, &str)> = vec![
        (
            format!(
                "<circle cx=\"7\" cy=\"-4\" r=\"3\" fill=\"none\" stroke=\"{}\"/>",
                COLOURS[0]
            ),
            "partner as tracked",
        ),
        (
            format!("<line x1=\"0\" y1=\"-4\" x2=\"24\" y2=\"-4\" {}/>", styles[0].1),
            "partner's true path",
        ),
        (
            format!("<circle cx=\"7\" cy=\"-4\" r=\"5\" fill=\"{}\"/>", COLOURS[2]),
            "goals sent",
        ),
        (
            format!("<line x1=\"0\" y1=\"-4\" x2=\"24\" y2=\"-4\" {}/>", styles[2].1),
            "planned end effector",
        ),
        (
            format!("<line x1=\"0\" y1=\"-4\" x2=\"24\" y2=\"-4\" {}/>", styles[3].1),
            "executed end effector",
        ),
        (
            format!("<line x1=\"0\" y1=\"-4\" x2=\"24\" y2=\"-4\" {}/>", styles[1].1),
            "base",
        ),
        (
            "<rect x=\"0\" y=\"-9\" width=\"14\" height=\"10\" fill=\"#888\"/>".into(),
            "obstacles",
        ),
    ];
    if !scenario.walker.is_empty() {
        legend.push((
            "<line x1=\"0\" y1=\"-4\" x2=\"24\" y2=\"-4\" stroke=\"#9c6ade\" stroke-width=\"1.5\" stroke-dasharray=\"2,3\"/>".into(),
            "walkers' scripted paths",
        ));
    }
    for (i, (swatch, label)) in legend.iter().enumerate() {
        let (col, row) = (i % 4, i / 4);
        let (lx, ly) = (left + col as f64 * 225.0, top + height + 70.0 + row as f64 * 22.0);
        let _ = writeln!(
            s,
            "<g class=\"legend\" transform=\"translate({lx:.1} {ly:.1})\">{swatch}<text x=\"30\" y=\"0\">{}</text></g>",
            escape(label)
        );
    }
    s.push_str("</svg>\n");
    s
}

/// The phases of the paper's Fig. 5 in `timeline`, each with its letter, start and end (s):
/// A the approach in visual guidance, B the haptic guidance to the object, C the manipulation
/// primitive, D the haptic guidance after it, E the visual guidance that follows the partner.
/// Those the run did not reach are left out.
pub fn phase_spans(timeline: &[ModeChange], t_end: f64) -> Vec<(char, f64, f64)> {
    let from = |start: usize, mode: &str| timeline[start..].iter().position(|m| m.mode == mode).map(|i| start + i);
    let mut spans = Vec::new();
    let Some(a) = from(0, "visual") else {
        return spans;
    };
    let grasp = from(a, "grasp");
    let b = grasp.and_then(|g| timeline[a..g].iter().rposition(|m| m.mode == "haptic").map(|i| a + i));
    let d = grasp.and_then(|g| from(g, "haptic"));
    let e = d.and_then(|d| from(d, "visual"));
    let t = |k: Option<usize>| k.map(|k| timeline[k].t);
    // E lasts to the end of the last visual guidance.
    let last_visual = timeline.iter().rposition(|m| m.mode == "visual");
    let e_end = match (e, last_visual) {
        (Some(e), Some(v)) if v >= e => timeline.get(v + 1).map_or(t_end, |m| m.t),
        _ => t_end,
    };
    let bounds = [t(Some(a)), t(b), t(grasp), t(d), t(e), Some(e_end)];
    for (k, letter) in ['A', 'B', 'C', 'D', 'E'].into_iter().enumerate() {
        if let (Some(lo), Some(hi)) = (bounds[k], bounds[k + 1..].iter().flatten().next().copied()) {
            if hi > lo {
                spans.push((letter, lo, hi));
            }
        }
    }
    spans
}

/// `signals.svg`: the paper's Fig. 5, the signals that switch the modes over time: the end
/// effector's distance to the partner with `delta_human` and `delta_safety`, the joint speed,
/// the end-effector force's components within the partner's bound, whether the partner is
/// tracked and the mode by name, under the phases A-E.
pub fn signals_svg(report: &RunReport, followme: &FollowMeConfig, scenario: &Scenario) -> String {
    let trace = &report.trace;
    // The paper's band where the scenario's partner does not guide.
    let bound = scenario.guide_max_force().unwrap_or(10.0);
    let modes: Vec<&str> = moca_tasks::followme::FollowMode::ALL.iter().map(|m| m.name()).collect();
    let (width, left, right, top, panel_h, gap) = (1000.0, 120.0, 150.0, 76.0, 100.0, 52.0);
    let t_end = trace.last().map_or(1.0, |t| t.t).max(1e-3);
    let plot_w = width - left - right;
    let panels = 5;
    let total_h = top + panels as f64 * (panel_h + gap) + 10.0;
    let mut s = document(
        width,
        total_h,
        &format!(
            "{} (seed {}): the signals that switch the modes",
            report.scenario, report.seed
        ),
    );
    let x_of = |t: f64| left + t / t_end * plot_w;
    let spans = phase_spans(&report.timeline, t_end);
    let bottom = top + panels as f64 * (panel_h + gap) - gap;
    // The phases, shaded across every panel, their letters above the first.
    for (k, (letter, lo, hi)) in spans.iter().enumerate() {
        let (x0, x1) = (x_of(*lo), x_of(*hi));
        let _ = writeln!(
            s,
            "<rect class=\"phase\" x=\"{x0:.1}\" y=\"{top}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{}\" fill-opacity=\"0.07\"/>\
             <text class=\"phase-label\" x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\" font-weight=\"bold\">{letter}</text>",
            x1 - x0,
            bottom - top,
            if k % 2 == 0 { "#1f77b4" } else { "#ff7f0e" },
            (x0 + x1) / 2.0,
            top - 26.0
        );
    }
    let ticks = nice_step(t_end / 10.0);
    type Series<'a> = (&'a str, &'a str, Box<dyn Fn(&TracePoint) -> f64 + 'a>);
    // Each panel: its title, its y range, labelled y ticks, reference lines, its series.
    struct Panel<'a> {
        title: &'a str,
        lo: f64,
        hi: f64,
        ticks: Vec<(f64, String)>,
        lines: Vec<(f64, String, &'a str)>,
        series: Vec<Series<'a>>,
        band: Option<(f64, f64)>,
    }
    let largest = |f: &dyn Fn(&TracePoint) -> f64, floor: f64| {
        trace.iter().map(f).filter(|v| v.is_finite()).fold(floor, f64::max)
    };
    let numeric = |lo: f64, hi: f64| {
        let step = nice_step((hi - lo) / 4.0);
        let hi = (hi / step).ceil() * step;
        let mut v = (lo / step).ceil() * step;
        let mut t = Vec::new();
        while v <= hi + 1e-9 {
            t.push((v, format!("{}", (v * 1000.0).round() / 1000.0)));
            v += step;
        }
        (hi, t)
    };
    let d_hi = largest(&|t| t.distance, followme.delta_safety) * 1.05;
    let (d_hi, d_ticks) = numeric(0.0, d_hi);
    let j_hi = largest(&|t| t.joint_speed, 0.1) * 1.05;
    let (j_hi, j_ticks) = numeric(0.0, j_hi);
    let f_hi = (bound * 1.5).max(5.0);
    let (_, f_ticks) = numeric(-f_hi, f_hi);
    let mode_of = |t: &TracePoint| t.mode;
    let panels_def = [
        Panel {
            title: "end effector to partner (m)",
            lo: 0.0,
            hi: d_hi,
            ticks: d_ticks,
            lines: vec![
                (
                    followme.delta_human,
                    format!("delta_human {:.2} m", followme.delta_human),
                    COLOURS[1],
                ),
                (
                    followme.delta_safety,
                    format!("delta_safety {:.2} m", followme.delta_safety),
                    COLOURS[3],
                ),
            ],
            series: vec![
                ("distance", COLOURS[0], Box::new(|t: &TracePoint| t.distance)),
                ("S_p", COLOURS[2], Box::new(|t: &TracePoint| t.protective)),
            ],
            band: None,
        },
        Panel {
            title: "joint speed, norm (rad/s)",
            lo: 0.0,
            hi: j_hi,
            ticks: j_ticks,
            lines: vec![],
            series: vec![("|dq|", COLOURS[4], Box::new(|t: &TracePoint| t.joint_speed))],
            band: None,
        },
        Panel {
            title: "end-effector force, world frame (N)",
            lo: -f_hi,
            hi: f_hi,
            ticks: f_ticks,
            lines: vec![
                (bound, format!("+{bound} N"), "#777"),
                (-bound, format!("-{bound} N"), "#777"),
            ],
            series: vec![
                ("F x", COLOURS[0], Box::new(|t: &TracePoint| t.ee_force_xyz[0])),
                ("F y", COLOURS[1], Box::new(|t: &TracePoint| t.ee_force_xyz[1])),
                ("F z", COLOURS[2], Box::new(|t: &TracePoint| t.ee_force_xyz[2])),
            ],
            band: Some((-bound, bound)),
        },
        Panel {
            title: "partner tracked",
            lo: -0.2,
            hi: 1.2,
            ticks: vec![(0.0, "no".into()), (1.0, "yes".into())],
            lines: vec![],
            series: vec![(
                "tracked",
                COLOURS[5],
                Box::new(|t: &TracePoint| f64::from(u8::from(t.partner_tracked))),
            )],
            band: None,
        },
        Panel {
            title: "follow-me mode",
            lo: -0.5,
            hi: modes.len() as f64 - 0.5,
            ticks: modes
                .iter()
                .enumerate()
                .map(|(k, m)| (k as f64, (*m).to_string()))
                .collect(),
            lines: vec![],
            series: vec![("mode", COLOURS[6], Box::new(mode_of))],
            band: None,
        },
    ];
    for (k, p) in panels_def.iter().enumerate() {
        let y0 = top + k as f64 * (panel_h + gap);
        let y_of = |v: f64| y0 + panel_h - (v.clamp(p.lo, p.hi) - p.lo) / (p.hi - p.lo) * panel_h;
        let _ = writeln!(
            s,
            "<g class=\"panel\"><rect x=\"{left}\" y=\"{y0}\" width=\"{plot_w}\" height=\"{panel_h}\" fill=\"none\" stroke=\"#999\"/>\
             <text class=\"panel-title\" x=\"{left}\" y=\"{:.1}\">{}</text>",
            y0 - 6.0,
            escape(p.title)
        );
        if let Some((lo, hi)) = p.band {
            let _ = writeln!(
                s,
                "<rect class=\"band\" x=\"{left}\" y=\"{:.1}\" width=\"{plot_w}\" height=\"{:.1}\" fill=\"#999\" fill-opacity=\"0.12\"/>",
                y_of(hi),
                y_of(lo) - y_of(hi)
            );
        }
        for (v, label) in &p.ticks {
            let _ = writeln!(
                s,
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text><line x1=\"{:.1}\" y1=\"{y:.1}\" x2=\"{left}\" y2=\"{y:.1}\" stroke=\"#999\"/>",
                left - 7.0,
                y_of(*v) + 4.0,
                escape(label),
                left - 4.0,
                y = y_of(*v)
            );
        }
        // Reference lines, labelled in the right margin (apart when close).
        let mut last_label_y = f64::NEG_INFINITY;
        let mut refs: Vec<&(f64, String, &str)> = p.lines.iter().collect();
        refs.sort_by(|a, b| b.0.total_cmp(&a.0));
        for (v, label, colour) in refs {
            let y = y_of(*v);
            let ly = (y + 4.0).max(last_label_y + 13.0);
            last_label_y = ly;
            // Labels in the right margin, where no curve is.
            let _ = writeln!(
                s,
                "<line class=\"reference\" x1=\"{left}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"{colour}\" stroke-dasharray=\"5,3\"/>\
                 <text class=\"reference-label\" x=\"{:.1}\" y=\"{ly:.1}\" fill=\"{colour}\" font-size=\"11\">{}</text>",
                left + plot_w,
                left + plot_w + 6.0,
                escape(label)
            );
        }
        for (n, (name, colour, value)) in p.series.iter().enumerate() {
            s.push_str(&polylines(
                trace.iter().map(|t| (x_of(t.t), y_of(value(t)))),
                &format!("class=\"series\" stroke=\"{colour}\" stroke-width=\"1.2\""),
            ));
            if p.series.len() > 1 {
                // The legend in the margin's middle, between the reference labels.
                let ly = y0 + panel_h / 2.0 + 4.0 + (n as f64 - (p.series.len() - 1) as f64 / 2.0) * 14.0;
                let lx = left + plot_w + 6.0;
                let _ = writeln!(
                    s,
                    "<line class=\"swatch\" x1=\"{lx:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"{colour}\" stroke-width=\"2\"/><text x=\"{:.1}\" y=\"{ly:.1}\">{}</text>",
                    ly - 4.0,
                    lx + 18.0,
                    ly - 4.0,
                    lx + 22.0,
                    escape(name)
                );
            }
        }
        // Time ticks under every panel.
        let mut t = 0.0;
        while t <= t_end + 1e-9 {
            let _ = writeln!(
                s,
                "<text class=\"x-tick\" x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{t}</text>",
                x_of(t),
                y0 + panel_h + 14.0
            );
            t += ticks;
        }
        let _ = writeln!(
            s,
            "<text class=\"x-label\" x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">time (s)</text></g>",
            left + plot_w,
            y0 + panel_h + 28.0
        );
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(t: f64, mode: &'static str) -> ModeChange {
        ModeChange { t, mode }
    }

    #[test]
    fn phases_are_found_only_in_order() {
        let tl = [
            at(0.01, "haptic"),
            at(1.0, "visual"),
            at(13.0, "haptic"),
            at(25.0, "grasp"),
            at(26.0, "place"),
            at(33.0, "release"),
            at(34.0, "return"),
            at(43.0, "haptic"),
            at(52.0, "visual"),
        ];
        assert_eq!(phase_starts(&tl), Some([1.0, 13.0, 52.0]));
        assert_eq!(phase_starts(&tl[..8]), None, "no phase 3");
        let mut shuffled = tl.to_vec();
        shuffled.swap(1, 3);
        assert_eq!(phase_starts(&shuffled), None, "a grasp before any visual guidance");
    }

    #[test]
    fn a_check_with_no_data_says_so_and_fails() {
        let scenario = Scenario::parse(include_str!("../../config/scenarios/follow_me.toml")).unwrap();
        let followme = FollowMeConfig::default();
        let observer = crate::record::RunObserver::new(&scenario, 1, &followme);
        // A run that never observed anything: no visual guidance, no distance.
        let report = observer.finish(&Default::default(), &Default::default(), Vec::new());
        let all = checks(&report, &followme, &scenario);
        let closest = all.iter().find(|c| c.what.starts_with("closest")).unwrap();
        assert_eq!(
            closest.verdict,
            Verdict::NotJudged,
            "a run that ended at once: {closest:?}"
        );
        let mut whole = report.clone();
        whole.simulated_s = scenario.duration;
        let all = checks(&whole, &followme, &scenario);
        let closest = all.iter().find(|c| c.what.starts_with("closest")).unwrap();
        assert_eq!(closest.verdict, Verdict::Failed, "{closest:?}");
        assert!(closest.value.contains("no data"), "{closest:?}");
    }

    /// A report of 180 s traced every 20 ms: the partner walking away and back, the base
    /// following, the modes of the paper's phases, forces within 10 N.
    fn traced() -> (RunReport, Scenario) {
        let scenario = Scenario::parse(include_str!("../../config/scenarios/follow_me.toml")).unwrap();
        let followme = FollowMeConfig::default();
        let observer = crate::record::RunObserver::new(&scenario, 1, &followme);
        let mut report = observer.finish(&Default::default(), &Default::default(), Vec::new());
        report.trace = (0..9000)
            .map(|k| {
                let t = k as f64 * 0.02;
                let w = t / 180.0 * std::f64::consts::TAU;
                TracePoint {
                    t,
                    base: [t / 15.0, 0.5 * w.sin(), 0.1],
                    ee: [t / 15.0 + 0.4, 0.5 * w.sin()],
                    ee_planned: if (10.0..40.0).contains(&t) {
                        [f64::NAN; 2]
                    } else {
                        [t / 15.0 + 0.4, 0.5 * w.sin()]
                    },
                    base_planned: [f64::NAN; 2],
                    partner: [t / 15.0 + 1.5, 0.5 * w.sin() + 0.2],
                    tracked: [t / 15.0 + 1.5, 0.5 * w.sin() + 0.2],
                    distance: 1.2 + 0.8 * (3.0 * w).sin(),
                    protective: 0.7 + 0.2 * (3.0 * w).cos(),
                    joint_speed: 0.3 * (7.0 * w).sin().abs(),
                    ee_force: 5.0,
                    ee_force_xyz: [8.0 * (40.0 * w).sin(), -6.0 * (30.0 * w).cos(), 3.0],
                    partner_tracked: (t % 20.0) < 12.0,
                    mode: if (12.0..24.0).contains(&t) { 1.0 } else { 0.0 },
                    partner_step: 0,
                }
            })
            .collect();
        report.timeline = [
            (0.0, "haptic"),
            (1.0, "visual"),
            (12.0, "haptic"),
            (24.0, "grasp"),
            (27.0, "place"),
            (33.0, "release"),
            (35.0, "return"),
            (43.0, "haptic"),
            (52.0, "visual"),
            (96.0, "haptic"),
        ]
        .into_iter()
        .map(|(t, mode)| ModeChange { t, mode })
        .collect();
        report.goals_sent = vec![[1.0, 2.0, 0.1], [30.0, 4.0, 0.3]];
        report.simulated_s = 180.0;
        (report, scenario)
    }

    fn count(svg: &str, needle: &str) -> usize {
        svg.matches(needle).count()
    }

    #[test]
    fn the_phases_are_the_papers_a_to_e() {
        let (report, _) = traced();
        let spans = phase_spans(&report.timeline, 180.0);
        let letters: String = spans.iter().map(|s| s.0).collect();
        assert_eq!(letters, "ABCDE");
        assert_eq!(spans[0].1, 1.0, "A from the first visual guidance");
        assert_eq!(
            (spans[1].1, spans[2].1),
            (12.0, 24.0),
            "B the haptic guidance, C from the grasp"
        );
        assert_eq!(
            (spans[3].1, spans[4].1),
            (43.0, 52.0),
            "D the haptic after the primitive, E after"
        );
        assert_eq!(spans[4].2, 96.0, "E ends with the last visual guidance");
        assert!(
            phase_spans(&report.timeline[..3], 180.0).len() == 1,
            "only A before the grasp"
        );
    }

    #[test]
    fn fig_5_has_its_phases_bands_names_and_axes_and_resolves_its_points() {
        let (report, scenario) = traced();
        let svg = signals_svg(&report, &FollowMeConfig::default(), &scenario);
        assert!(svg.len() < 100_000, "{} bytes", svg.len());
        assert_eq!(count(&svg, "class=\"phase\""), 5);
        for letter in ["A", "B", "C", "D", "E"] {
            assert!(
                svg.contains(&format!("font-weight=\"bold\">{letter}</text>")),
                "{letter}"
            );
        }
        assert_eq!(count(&svg, "class=\"panel\""), 5);
        assert_eq!(count(&svg, "class=\"x-label\""), 5, "time on every panel");
        assert!(count(&svg, "class=\"x-tick\"") >= 5 * 9, "ticks under every panel");
        assert!(svg.contains("class=\"band\""), "the +-10 N band");
        for label in [
            "delta_human 0.50 m",
            "delta_safety",
            "+10 N",
            "-10 N",
            ">F x<",
            ">F y<",
            ">F z<",
        ] {
            assert!(svg.contains(label), "{label}");
        }
        for mode in ["visual", "haptic", "grasp", "place", "stopped", "release", "return"] {
            assert!(svg.contains(&format!(">{mode}</text>")), "the mode's name {mode}");
        }
        // Labels of reference lines sit in the right margin, clear of the curves.
        let plot_right = 1000.0 - 150.0;
        for part in svg.split("class=\"reference-label\" x=\"").skip(1) {
            let x: f64 = part.split('"').next().unwrap().parse().unwrap();
            assert!(x > plot_right, "a reference label at x {x}, inside the plot");
        }
    }

    #[test]
    fn fig_4_has_both_axes_a_true_legend_the_landmarks_and_resolves_its_points() {
        let (report, scenario) = traced();
        let svg = paths_svg(&report, &scenario);
        assert!(svg.len() < 100_000, "{} bytes", svg.len());
        assert!(svg.contains("class=\"x-label\"") && svg.contains(">y (m)</text>"));
        for i in 0..scenario.obstacle.len() {
            assert!(svg.contains(&format!(">obstacle[{i}]</text>")), "obstacle[{i}] named");
        }
        for class in ["toolbox", "start", "end", "carriage"] {
            assert!(svg.contains(&format!("<g class=\"{class}\">")), "{class}");
        }
        assert_eq!(count(&svg, "class=\"walker\""), scenario.walker.len());
        // The legend draws the dashed planned path dashed, and every path as a line.
        let legend: Vec<&str> = svg.split("<g class=\"legend\"").skip(1).collect();
        assert_eq!(legend.len(), 8);
        assert!(legend
            .iter()
            .any(|g| g.contains("stroke-dasharray=\"6,4\"") && g.contains("planned end effector")));
        assert!(legend.iter().filter(|g| g.contains("<line")).count() >= 5);
        // The planned path breaks where there was none.
        assert!(count(&svg, "class=\"planned\"") >= 2);
    }
}
