//! `moca ps`, `moca topics` and `moca top`: a running instance seen from outside, off every
//! node's path. `ps` lists its processes (from the bus's node registry and /proc), `topics`
//! its latest-value topics with their age against their staleness limit, and `top` shows
//! both with every loop's statistics (its `loop_stats`, once a second) and what the robot is
//! doing (the follow-me mode and phase, the partner's distance, the base's and the hand's
//! speed), refreshed every second in a terminal (ratatui).

use anyhow::{bail, Context as _, Result};
use moca::graph;
use moca::nodes::wire;
use moca_hal::sim::link;
use moca_msgs::{ArmState, ArmStatus, FollowMeMsg, HumanPose, Odometry, SimTruth};
use moca_report::document::phase_spans;
use moca_report::record::ModeChange;
use moca_runtime::clock::monotonic_now_ns;
use moca_runtime::msg::{LoopStatsMsg, Message};
use moca_runtime::port::{Bus, LatestRead, LatestTopic};
use moca_runtime::process::loop_stats_topic;
use moca_runtime::topic::{Context, NodeInfo};
use moca_tasks::followme::FollowMode;
use moca_tasks::vision::tracker::PartnerState;

/// `--instance` of the three commands.
#[derive(Debug, Clone, clap::Args)]
pub struct InstanceArg {
    /// The instance (default: the one running, if only one is).
    #[arg(long)]
    instance: Option<String>,
}

/// Arguments of `moca top`.
#[derive(Debug, clap::Args)]
pub struct TopArgs {
    #[command(flatten)]
    instance: InstanceArg,
    /// Print one screen as text and exit (no terminal needed).
    #[arg(long)]
    once: bool,
}

/// The instance `arg` names, or the only one running.
fn instance(arg: &InstanceArg) -> Result<String> {
    if let Some(i) = &arg.instance {
        return Ok(i.clone());
    }
    let mut running: Vec<String> = moca_runtime::topic::nodes()
        .into_iter()
        .filter(|n| n.alive)
        .map(|n| n.instance)
        .collect();
    running.dedup();
    match running.as_slice() {
        [one] => Ok(one.clone()),
        [] => bail!("no moca instance is running (start one with `moca sim` or `moca up`)"),
        many => bail!(
            "{} instances are running ({}): give --instance",
            many.len(),
            many.join(", ")
        ),
    }
}

/// One process of the instance.
#[derive(Debug, Clone)]
struct ProcessRow {
    name: String,
    pid: Option<u32>,
    alive: bool,
    /// Seconds since it started (from /proc).
    uptime_s: Option<f64>,
    /// Resident memory (KiB).
    rss_kib: Option<u64>,
}

/// Seconds since boot at which `pid` started, and its resident set, from /proc.
fn proc_stat(pid: u32) -> Option<(f64, u64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The fields after the command's closing parenthesis; start time is field 22.
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let start_ticks: f64 = fields.get(19)?.parse().ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    let uptime: f64 = std::fs::read_to_string("/proc/uptime")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let rss = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap_or(0);
    Some((uptime - start_ticks / hz, rss))
}

fn processes(instance: &str) -> Vec<ProcessRow> {
    moca_runtime::topic::nodes()
        .into_iter()
        .filter(|n: &NodeInfo| n.instance == instance && !n.process.starts_with("monitor"))
        .map(|n| {
            let stat = n.pid.filter(|_| n.alive).and_then(proc_stat);
            ProcessRow {
                name: n.process,
                pid: n.pid,
                alive: n.alive,
                uptime_s: stat.map(|s| s.0),
                rss_kib: stat.map(|s| s.1),
            }
        })
        .collect()
}

/// A latest-value topic's newest sample's age.
trait Probe {
    fn path(&self) -> String;
    fn stale_ns(&self) -> u64;
    /// The age of the newest sample (ns), if there is one.
    fn age_ns(&mut self, now_ns: u64) -> Option<u64>;
}

struct Reader<T: Message> {
    path: String,
    reader: <Context as Bus>::Reader<T>,
}

impl<T: Message> Probe for Reader<T> {
    fn path(&self) -> String {
        self.path.clone()
    }
    fn stale_ns(&self) -> u64 {
        self.reader.stale_ns()
    }
    fn age_ns(&mut self, now_ns: u64) -> Option<u64> {
        self.reader.read_ref(now_ns).sample().map(|s| s.age_ns)
    }
}

fn probe<T: Message>(ctx: &Context, topic: &LatestTopic<T>) -> Result<Box<dyn Probe>> {
    Ok(Box::new(Reader {
        path: format!("{}/{}", topic.domain(), topic.name()),
        reader: ctx.reader(topic)?,
    }))
}

/// What the monitor reads of a running instance.
struct Monitor {
    instance: String,
    ctx: Context,
    probes: Vec<Box<dyn Probe>>,
    loops: Vec<(String, <Context as Bus>::Reader<LoopStatsMsg>)>,
    followme: <Context as Bus>::Reader<FollowMeMsg>,
    human: <Context as Bus>::Reader<HumanPose>,
    status: <Context as Bus>::Reader<ArmStatus>,
    arm: <Context as Bus>::Reader<ArmState>,
    odometry: <Context as Bus>::Reader<Odometry>,
    truth: <Context as Bus>::Reader<SimTruth>,
    timeline: Vec<ModeChange>,
    first_ns: u64,
    hand_at: Option<(u64, [f64; 3])>,
}

/// One screen's worth.
#[derive(Debug, Clone, Default)]
struct Screen {
    header: String,
    loops: Vec<Vec<String>>,
    robot: Vec<(String, String)>,
    topics: Vec<Vec<String>>,
}

const LOOP_COLUMNS: [&str; 12] = [
    "process",
    "state",
    "pid",
    "rate Hz",
    "cycles",
    "wake p50",
    "wake p99",
    "wake max",
    "compute p50",
    "overruns",
    "stale out",
    "prio/cpu",
];
const TOPIC_COLUMNS: [&str; 4] = ["topic", "age ms", "stale after ms", "state"];

impl Monitor {
    fn open(instance: &str) -> Result<Self> {
        let ctx = Context::new(instance, &format!("monitor{}", std::process::id()))
            .with_context(|| format!("cannot join instance {instance}"))?;
        let probes = vec![
            probe(&ctx, &graph::ARM_STATE)?,
            probe(&ctx, &graph::ARM_STATUS)?,
            probe(&ctx, &graph::BASE_TORQUE)?,
            probe(&ctx, &graph::ODOMETRY)?,
            probe(&ctx, &graph::LOCALIZED)?,
            probe(&ctx, &graph::SCAN)?,
            probe(&ctx, &graph::BASE_COMMAND)?,
            probe(&ctx, &graph::HUMAN)?,
            probe(&ctx, &graph::FOLLOWME_STATE)?,
            probe(&ctx, &graph::PLANNER_STATUS)?,
            probe(&ctx, &graph::OBSTACLES)?,
            probe(&ctx, &link::ARM_STATE)?,
            probe(&ctx, &link::ARM_TORQUE)?,
            probe(&ctx, &link::BASE_TWIST)?,
            probe(&ctx, &link::ODOMETRY)?,
            probe(&ctx, &link::SCAN)?,
            probe(&ctx, &link::HAND)?,
            probe(&ctx, &link::TRUTH)?,
        ];
        Ok(Self {
            instance: instance.to_string(),
            probes,
            loops: Vec::new(),
            followme: ctx.reader(&graph::FOLLOWME_STATE)?,
            human: ctx.reader(&graph::HUMAN)?,
            status: ctx.reader(&graph::ARM_STATUS)?,
            arm: ctx.reader(&graph::ARM_STATE)?,
            odometry: ctx.reader(&graph::ODOMETRY)?,
            truth: ctx.reader(&link::TRUTH)?,
            ctx,
            timeline: Vec::new(),
            first_ns: monotonic_now_ns(),
            hand_at: None,
        })
    }

    /// Reads everything once.
    fn screen(&mut self) -> Result<Screen> {
        let now = monotonic_now_ns();
        let procs = processes(&self.instance);
        for p in &procs {
            if !self.loops.iter().any(|(n, _)| *n == p.name) {
                if let Ok(r) = self.ctx.reader(&loop_stats_topic(&p.name)) {
                    self.loops.push((p.name.clone(), r));
                }
            }
        }
        let topics: Vec<Vec<String>> = self
            .probes
            .iter_mut()
            .map(|p| {
                let (age, limit) = (p.age_ns(now), p.stale_ns());
                vec![
                    p.path(),
                    age.map_or("-".into(), |a| format!("{:.0}", a as f64 / 1e6)),
                    format!("{:.0}", limit as f64 / 1e6),
                    match age {
                        None => "never written",
                        Some(a) if a > limit => "STALE",
                        Some(_) => "fresh",
                    }
                    .to_string(),
                ]
            })
            .collect();
        // A process's own topics (its domain's) that went stale: it stopped publishing them.
        let stale_out = |process: &str| {
            let own: Vec<&Vec<String>> = topics
                .iter()
                .filter(|t| t[0].split('/').next() == Some(process))
                .collect();
            if own.is_empty() {
                "-".to_string()
            } else {
                format!("{} of {}", own.iter().filter(|t| t[3] == "STALE").count(), own.len())
            }
        };
        let us = |ns: u64| format!("{:.1}", ns as f64 / 1e3);
        let mut loops = Vec::new();
        for p in &procs {
            let stats = self
                .loops
                .iter_mut()
                .find(|(n, _)| *n == p.name)
                .and_then(|(_, r)| r.read_ref(now).sample().map(|s| (*s.msg, s.age_ns)));
            let state = match (p.alive, &stats) {
                (false, _) => "dead".to_string(),
                (true, Some((_, age))) if *age > 3_000_000_000 => format!("silent {:.0} s", *age as f64 * 1e-9),
                (true, Some(_)) => "running".to_string(),
                (true, None) => "no loop".to_string(),
            };
            let mut row = vec![p.name.clone(), state, p.pid.map_or("-".into(), |v| v.to_string())];
            match stats {
                Some((m, _)) => row.extend([
                    if m.period_ns > 0 {
                        format!("{:.0}", 1e9 / m.period_ns as f64)
                    } else {
                        "-".into()
                    },
                    m.cycles.to_string(),
                    us(m.wakeup.p50),
                    us(m.wakeup.p99),
                    us(m.wakeup.max),
                    us(m.compute.p50),
                    m.overruns.to_string(),
                    stale_out(&p.name),
                    format!(
                        "{}/{}",
                        m.priority,
                        if m.cpu == u32::MAX {
                            "-".to_string()
                        } else {
                            m.cpu.to_string()
                        }
                    ),
                ]),
                None => row.extend(std::iter::repeat_n("-".to_string(), LOOP_COLUMNS.len() - 3)),
            }
            loops.push(row);
        }
        Ok(Screen {
            header: self.header(now, &procs),
            loops,
            robot: self.robot(now),
            topics,
        })
    }

    fn header(&self, now: u64, procs: &[ProcessRow]) -> String {
        let alive = procs.iter().filter(|p| p.alive).count();
        format!(
            "moca top: instance {}, {alive} of {} processes alive, watching for {:.0} s",
            self.instance,
            procs.len(),
            now.saturating_sub(self.first_ns) as f64 * 1e-9
        )
    }

    fn robot(&mut self, now: u64) -> Vec<(String, String)> {
        let mut rows = Vec::new();
        let fm = self.followme.read_ref(now).fresh().map(|s| *s.msg);
        let mode = fm.and_then(|m| FollowMode::from_code(m.mode));
        let t = now.saturating_sub(self.first_ns) as f64 * 1e-9;
        if let Some(m) = mode {
            if self.timeline.last().is_none_or(|c| c.mode != m.name()) {
                self.timeline.push(ModeChange { t, mode: m.name() });
            }
        }
        let phase = phase_spans(&self.timeline, t).last().map(|s| s.0);
        rows.push((
            "follow-me".to_string(),
            match mode {
                Some(m) => format!(
                    "{}{}",
                    m.name(),
                    phase.map_or(String::new(), |p| format!(", phase {p} (as seen since top started)"))
                ),
                None => "no fresh output".to_string(),
            },
        ));
        let status = self.status.read_ref(now).fresh().map(|s| *s.msg);
        let estimate = self.human.read_ref(now).fresh().and_then(|s| wire::estimate_of(s.msg));
        let partner = match (estimate, status) {
            (Some(e), Some(s)) => match (e.state, e.position) {
                (PartnerState::Tracked | PartnerState::Coasting, Some(p)) => format!(
                    "{:.2} m from the hand ({})",
                    (p[0] - s.ee_pose[0]).hypot(p[1] - s.ee_pose[1]),
                    e.state.label()
                ),
                (state, _) => state.label().to_string(),
            },
            (None, _) => "no fresh estimate".to_string(),
            (Some(e), None) => e.state.label().to_string(),
        };
        rows.push(("partner".to_string(), partner));
        if let Some(truth) = self.truth.read_ref(now).fresh().map(|s| *s.msg) {
            rows.push((
                "partner (sim truth)".to_string(),
                format!(
                    "{:.2} m from the hand, at {:.1} s of the scenario",
                    (truth.partner[0] - truth.tcp[0]).hypot(truth.partner[1] - truth.tcp[1]),
                    truth.sim_time_ns as f64 * 1e-9
                ),
            ));
        }
        rows.push((
            "base".to_string(),
            match self.odometry.read_ref(now).fresh() {
                Some(s) => format!(
                    "{:.2} m/s, {:.2} rad/s at ({:.2}, {:.2}) m",
                    s.msg.twist[0].hypot(s.msg.twist[1]),
                    s.msg.twist[2].abs(),
                    s.msg.pose[0],
                    s.msg.pose[1]
                ),
                None => "no fresh odometry".to_string(),
            },
        ));
        let joints = self
            .arm
            .read_ref(now)
            .fresh()
            .map(|s| s.msg.dq.iter().map(|v| v * v).sum::<f64>().sqrt());
        let hand = status.map(|s| [s.ee_pose[0], s.ee_pose[1], s.ee_pose[2]]);
        let hand_speed = match (hand, self.hand_at) {
            (Some(p), Some((t0, p0))) if now > t0 => {
                let d = ((p[0] - p0[0]).powi(2) + (p[1] - p0[1]).powi(2) + (p[2] - p0[2]).powi(2)).sqrt();
                Some(d / ((now - t0) as f64 * 1e-9))
            }
            _ => None,
        };
        self.hand_at = hand.map(|p| (now, p));
        rows.push((
            "hand".to_string(),
            format!(
                "{} (mean since the last refresh), joints {}",
                hand_speed.map_or("-".into(), |v| format!("{v:.2} m/s")),
                joints.map_or("-".into(), |v| format!("{v:.2} rad/s"))
            ),
        ));
        rows
    }
}

fn text_table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut widths: Vec<usize> = header.iter().map(|h| h.len()).collect();
    for r in rows {
        for (w, c) in widths.iter_mut().zip(r) {
            *w = (*w).max(c.len());
        }
    }
    let line = |cells: Vec<&str>| {
        cells
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:<w$}"))
            .collect::<Vec<_>>()
            .join("  ")
            .trim_end()
            .to_string()
    };
    let mut s = line(header.to_vec());
    s.push('\n');
    for r in rows {
        s.push_str(&line(r.iter().map(String::as_str).collect()));
        s.push('\n');
    }
    s
}

impl Screen {
    fn text(&self) -> String {
        let mut s = format!("{}\n\n", self.header);
        s.push_str(&text_table(&LOOP_COLUMNS, &self.loops));
        s.push('\n');
        for (k, v) in &self.robot {
            s.push_str(&format!("{k:<20} {v}\n"));
        }
        s.push('\n');
        s.push_str(&text_table(&TOPIC_COLUMNS, &self.topics));
        s
    }
}

/// `moca ps`.
pub fn ps(arg: InstanceArg) -> Result<()> {
    let instance = instance(&arg)?;
    let rows: Vec<Vec<String>> = processes(&instance)
        .into_iter()
        .map(|p| {
            vec![
                p.name,
                if p.alive { "alive" } else { "dead" }.to_string(),
                p.pid.map_or("-".into(), |v| v.to_string()),
                p.uptime_s.map_or("-".into(), |v| format!("{v:.0}")),
                p.rss_kib.map_or("-".into(), |v| format!("{:.1}", v as f64 / 1024.0)),
            ]
        })
        .collect();
    if rows.is_empty() {
        bail!("instance {instance}: no process on the bus");
    }
    print!(
        "{}",
        text_table(&["process", "state", "pid", "age s", "RSS MiB"], &rows)
    );
    Ok(())
}

/// `moca topics`.
pub fn topics(arg: InstanceArg) -> Result<()> {
    let instance = instance(&arg)?;
    let mut m = Monitor::open(&instance)?;
    print!("{}", text_table(&TOPIC_COLUMNS, &m.screen()?.topics));
    Ok(())
}

/// `moca top`.
pub fn top(args: TopArgs) -> Result<()> {
    let instance = instance(&args.instance)?;
    let mut m = Monitor::open(&instance)?;
    if args.once {
        print!("{}", m.screen()?.text());
        return Ok(());
    }
    let mut terminal = ratatui::init();
    let result = (|| -> Result<()> {
        loop {
            let screen = m.screen()?;
            terminal.draw(|f| draw(f, &screen))?;
            // Refresh once a second; q, Esc or Ctrl-C ends it.
            if ratatui::crossterm::event::poll(std::time::Duration::from_secs(1))? {
                use ratatui::crossterm::event::{Event, KeyCode, KeyModifiers};
                if let Event::Key(k) = ratatui::crossterm::event::read()? {
                    let ctrl_c = k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL);
                    if matches!(k.code, KeyCode::Char('q') | KeyCode::Esc) || ctrl_c {
                        return Ok(());
                    }
                }
            }
            if moca_runtime::signals::stop_requested() || processes(&instance).iter().all(|p| !p.alive) {
                return Ok(());
            }
        }
    })();
    ratatui::restore();
    result
}

fn draw(f: &mut ratatui::Frame, s: &Screen) {
    use ratatui::layout::{Constraint, Layout};
    use ratatui::style::{Modifier, Style};
    use ratatui::widgets::{Block, Borders, Cell, Paragraph, Row, Table};
    let [head, loops, robot, topics] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(s.loops.len() as u16 + 3),
        Constraint::Length(s.robot.len() as u16 + 2),
        Constraint::Min(3),
    ])
    .areas(f.area());
    f.render_widget(Paragraph::new(s.header.as_str()), head);
    fn table<'a>(header: &[&'static str], rows: &[Vec<String>], title: &'static str) -> Table<'a> {
        let bold = Style::default().add_modifier(Modifier::BOLD);
        let widths: Vec<Constraint> = (0..header.len())
            .map(|k| {
                let w = rows
                    .iter()
                    .map(|r| r[k].len())
                    .chain([header[k].len()])
                    .max()
                    .unwrap_or(4);
                Constraint::Length(w as u16)
            })
            .collect();
        Table::new(
            rows.iter().map(|r| Row::new(r.iter().map(|c| Cell::from(c.clone())))),
            widths,
        )
        .header(Row::new(header.iter().map(|h| Cell::from(*h))).style(bold))
        .column_spacing(2)
        .block(Block::default().borders(Borders::ALL).title(title))
    }
    f.render_widget(table(&LOOP_COLUMNS, &s.loops, " loops (us) "), loops);
    let robot_text: Vec<ratatui::text::Line> = s
        .robot
        .iter()
        .map(|(k, v)| ratatui::text::Line::from(format!("{k:<20} {v}")))
        .collect();
    f.render_widget(
        Paragraph::new(robot_text).block(Block::default().borders(Borders::ALL).title(" robot ")),
        robot,
    );
    f.render_widget(table(&TOPIC_COLUMNS, &s.topics, " topics "), topics);
}
