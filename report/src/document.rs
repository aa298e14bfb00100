//! A run's directory: `report.md` (the outcome against the paper's checks, the phase
//! timeline, collisions, the partner's impulse against carrying the toolbox by hand, the
//! per-task timing, the kernel), `paths.svg` (the paper's Fig. 4: the partner tracked, the
//! goals, the planned and executed paths, the obstacles) and `signals.svg` (Fig. 5: distance,
//! joint speed, end-effector force, tracked, mode over time).

use crate::record::{ModeChange, RunReport, TracePoint};
use crate::svg::{document, escape, nice_step, COLOURS};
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
         Base travel {:.2} m; {} goals sent, {} re-faced; {} replans failed (the last trajectory kept); \
         the collision monitor slowed {} base cycles ({:.1} s).\n",
        report.min_obstacle_clearance_m,
        report.min_partner_clearance_m,
        report.base_travel_m,
        report.goals_sent.len(),
        report.refaces,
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
             of another type); its watchdog stopped the base {} time(s). Of {} odometry messages, {} \
             were seen to reach the base.\n\n\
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
    let _ = writeln!(
        s,
        "\n## Vision\n\n{} estimates at 10 Hz, the partner tracked in {}; {} identity change(s); neck error (in the odometry frame the robot believes, so its drift counts) \
         against the truth: {}.\n\n## Arm and base\n\n{} law failure(s), {} safety \
         fault(s) of the arm, {} base cycle(s) past its speed limits; largest push on the hand {:.1} N.",
        report.vision_estimates,
        report.partner_tracked,
        report.partner_switches,
        if report.neck_error_m.iter().all(|v| v.is_finite()) {
            format!(
                "median {:.3} m, p95 {:.3} m",
                report.neck_error_m[0], report.neck_error_m[1]
            )
        } else {
            "no estimate to compare".to_string()
        },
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
    // NaN breaks the line.
    let mut run = String::new();
    let flush = |run: &mut String, s: &mut String| {
        if run.matches(' ').count() > 1 {
            let _ = writeln!(s, "<polyline fill=\"none\" {style} points=\"{}\"/>", run.trim());
        }
        run.clear();
    };
    for p in pts {
        if p.iter().all(|v| v.is_finite()) {
            let (x, y) = f.px(p);
            let _ = write!(run, "{x:.1},{y:.1} ");
        } else {
            flush(&mut run, s);
        }
    }
    flush(&mut run, s);
}

/// `paths.svg`: the x-y plane as the paper's Fig. 4 draws it.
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
    if !lo[0].is_finite() {
        lo = [0.0; 2];
        hi = [1.0; 2];
    }
    let margin = 1.0;
    lo = [lo[0] - margin, lo[1] - margin];
    hi = [hi[0] + margin, hi[1] + margin];
    let (width, left, right, top, bottom) = (1000.0, 60.0, 20.0, 40.0, 110.0);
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
    // A 1 m grid.
    let mut x = lo[0].ceil();
    while x <= hi[0] {
        let (px, _) = f.px([x, lo[1]]);
        let _ = writeln!(
            s,
            "<line x1=\"{px:.1}\" y1=\"{top}\" x2=\"{px:.1}\" y2=\"{:.1}\" stroke=\"#eee\"/><text x=\"{px:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{x}</text>",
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
            "<line x1=\"{left}\" y1=\"{py:.1}\" x2=\"{:.1}\" y2=\"{py:.1}\" stroke=\"#eee\"/><text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{y}</text>",
            width - right,
            left - 6.0,
            py + 4.0
        );
        y += 1.0;
    }
    for o in &scenario.obstacle {
        let (sn, cs) = o.yaw.sin_cos();
        let (hx, hy) = (o.size[0] / 2.0, o.size[1] / 2.0);
        let pts: Vec<String> = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
            .iter()
            .map(|(a, b)| {
                let (px, py) = f.px([o.center[0] + cs * a - sn * b, o.center[1] + sn * a + cs * b]);
                format!("{px:.1},{py:.1}")
            })
            .collect();
        let _ = writeln!(s, "<polygon points=\"{}\" fill=\"#888\"/>", pts.join(" "));
    }
    polyline(
        &mut s,
        &f,
        trace.iter().map(|t| t.partner),
        "stroke=\"#bbb\" stroke-width=\"1.5\"",
    );
    polyline(
        &mut s,
        &f,
        trace.iter().map(|t| [t.base[0], t.base[1]]),
        "stroke=\"#9467bd\" stroke-width=\"1\"",
    );
    polyline(
        &mut s,
        &f,
        trace.iter().map(|t| t.ee_planned),
        &format!("stroke=\"{}\" stroke-width=\"2\" stroke-dasharray=\"6,4\"", COLOURS[3]),
    );
    polyline(
        &mut s,
        &f,
        trace.iter().map(|t| t.ee),
        &format!("stroke=\"{}\" stroke-width=\"1.3\"", COLOURS[1]),
    );
    for (k, t) in trace.iter().enumerate().filter(|(_, t)| t.partner_tracked) {
        if k % 5 == 0 {
            let (px, py) = f.px(t.tracked);
            let _ = writeln!(
                s,
                "<circle cx=\"{px:.1}\" cy=\"{py:.1}\" r=\"3\" fill=\"none\" stroke=\"{}\"/>",
                COLOURS[0]
            );
        }
    }
    for g in &report.goals_sent {
        let (px, py) = f.px([g[1], g[2]]);
        let _ = writeln!(
            s,
            "<circle cx=\"{px:.1}\" cy=\"{py:.1}\" r=\"5\" fill=\"{}\"/>",
            COLOURS[2]
        );
    }
    let legend = [
        (COLOURS[0].to_string(), "partner as tracked (circles)"),
        ("#bbb".into(), "partner's true path"),
        (COLOURS[2].to_string(), "goals sent"),
        (COLOURS[3].to_string(), "planned end effector (dashed)"),
        (COLOURS[1].to_string(), "executed end effector"),
        ("#9467bd".into(), "base"),
        ("#888".into(), "obstacles"),
    ];
    for (i, (colour, label)) in legend.iter().enumerate() {
        let (col, row) = (i % 4, i / 4);
        let (lx, ly) = (left + col as f64 * 230.0, top + height + 56.0 + row as f64 * 22.0);
        let _ = writeln!(
            s,
            "<rect x=\"{lx}\" y=\"{:.1}\" width=\"14\" height=\"10\" fill=\"{colour}\"/><text x=\"{:.1}\" y=\"{ly:.1}\">{}</text>",
            ly - 9.0,
            lx + 20.0,
            escape(label)
        );
    }
    let _ = writeln!(
        s,
        "<text x=\"{}\" y=\"{:.1}\" text-anchor=\"middle\">x (m), y (m), world frame</text>",
        width / 2.0,
        top + height + 32.0
    );
    s.push_str("</svg>\n");
    s
}

/// `signals.svg`: the paper's Fig. 5 signals over time, one panel each.
pub fn signals_svg(report: &RunReport, followme: &FollowMeConfig) -> String {
    type Signal = (&'static str, fn(&TracePoint) -> f64);
    let panels: [Signal; 5] = [
        ("distance to partner (m)", |t| t.distance),
        ("joint speed norm (rad/s)", |t| t.joint_speed),
        ("end-effector force (N)", |t| t.ee_force),
        ("partner tracked", |t| f64::from(u8::from(t.partner_tracked))),
        ("mode (0 visual, 1 haptic, 2-6 primitive)", |t| t.mode),
    ];
    let trace = &report.trace;
    let (width, left, right, top, panel_h, gap) = (1000.0, 70.0, 20.0, 40.0, 110.0, 30.0);
    let t_end = trace.last().map_or(1.0, |t| t.t).max(1e-3);
    let plot_w = width - left - right;
    let total_h = top + panels.len() as f64 * (panel_h + gap) + 30.0;
    let mut s = document(
        width,
        total_h,
        &format!(
            "{} (seed {}): the signals that switch the modes",
            report.scenario, report.seed
        ),
    );
    let x_of = |t: f64| left + t / t_end * plot_w;
    for (k, (label, value)) in panels.iter().enumerate() {
        let y0 = top + k as f64 * (panel_h + gap);
        let hi = trace
            .iter()
            .map(value)
            .filter(|v| v.is_finite())
            .fold(if k == 0 { followme.delta_human } else { 1.0 }, f64::max);
        let step = nice_step(hi / 4.0);
        // Headroom, so a signal at its largest value is not drawn on the frame.
        let hi = (hi * 1.05 / step).ceil() * step;
        let y_of = |v: f64| y0 + panel_h - v / hi * panel_h;
        let _ = writeln!(
            s,
            "<rect x=\"{left}\" y=\"{y0}\" width=\"{plot_w}\" height=\"{panel_h}\" fill=\"none\" stroke=\"#999\"/><text x=\"{left}\" y=\"{:.1}\">{}</text>",
            y0 - 6.0,
            escape(label)
        );
        let mut v = 0.0;
        while v <= hi + 1e-9 {
            let _ = writeln!(
                s,
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>",
                left - 6.0,
                y_of(v) + 4.0,
                (v * 1000.0).round() / 1000.0
            );
            v += step;
        }
        if k == 0 {
            let y = y_of(followme.delta_human);
            let _ = writeln!(
                s,
                "<line x1=\"{left}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"{}\" stroke-dasharray=\"4,3\"/><text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">delta_human</text>",
                left + plot_w,
                COLOURS[1],
                left + plot_w - 4.0,
                y - 4.0
            );
        }
        let mut pts = String::new();
        for t in trace {
            let v = value(t);
            if v.is_finite() {
                let _ = write!(pts, "{:.1},{:.1} ", x_of(t.t), y_of(v.min(hi)));
            }
        }
        let _ = writeln!(
            s,
            "<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"1.2\" points=\"{}\"/>",
            COLOURS[k % COLOURS.len()],
            pts.trim()
        );
    }
    let bottom = top + panels.len() as f64 * (panel_h + gap) - gap;
    let step = nice_step(t_end / 10.0);
    let mut t = 0.0;
    while t <= t_end + 1e-9 {
        let _ = writeln!(
            s,
            "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{t}</text>",
            x_of(t),
            bottom + 16.0
        );
        t += step;
    }
    let _ = writeln!(
        s,
        "<text x=\"{}\" y=\"{:.1}\" text-anchor=\"middle\">time (s)</text>",
        left + plot_w / 2.0,
        bottom + 30.0
    );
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
}
