//! `moca latency loop`: the runtime's periodic loop (absolute deadlines on CLOCK_MONOTONIC,
//! skip-missed overruns, the same loop the arm and base processes run) with an empty step,
//! measured as cyclictest measures: wake-up minus deadline per cycle, per thread, and, with
//! `--with-cyclictest`, cyclictest itself right before and after with the same settings.

use super::cyclictest::{self, LoopSettings};
use super::hist::{Summary, UsHistogram};
use super::{hold_idle_states, start_load, write_json, write_plot, Common, MachineInfo};
use anyhow::{bail, Result};
use clap::Args;
use moca_runtime::clock::MonotonicClock;
use moca_runtime::periodic::{OverrunPolicy, PeriodicLoop};
use moca_runtime::rt::{self, RtSettings};
use serde::Serialize;

/// Histogram buckets of our loop (us), as many as cyclictest gets.
const HISTOGRAM_US: usize = cyclictest::CYCLICTEST_HISTOGRAM_US;

/// `moca latency loop` (cyclictest's flags; `-h` is the histogram, so help is `--help` only).
#[derive(Debug, Clone, Args)]
#[command(disable_help_flag = true)]
pub struct LoopArgs {
    /// Print help.
    #[arg(long, action = clap::ArgAction::Help)]
    help: Option<bool>,
    /// SCHED_FIFO priority of the threads (0: SCHED_OTHER, as cyclictest's default).
    #[arg(short = 'p', long, default_value_t = 0)]
    pub priority: u8,
    /// Period in us.
    #[arg(short = 'i', long, default_value_t = 1000)]
    pub interval: u64,
    /// Cycles per thread.
    #[arg(short = 'l', long, default_value_t = 10_000)]
    pub loops: u64,
    /// Pin every thread to this CPU.
    #[arg(short = 'a', long)]
    pub affinity: Option<usize>,
    /// Threads.
    #[arg(short = 't', long, default_value_t = 1)]
    pub threads: usize,
    /// Print a histogram of this many 1 us buckets (cyclictest's -h).
    #[arg(short = 'h', long, value_name = "US")]
    pub histogram: Option<usize>,
    /// Lock memory (mlockall current and future).
    #[arg(short = 'm', long)]
    pub mlockall: bool,
    /// Run cyclictest with the same settings right before and right after, side by side.
    #[arg(long)]
    pub with_cyclictest: bool,
    #[command(flatten)]
    pub common: Common,
}

/// One thread's result.
#[derive(Debug, Clone, Serialize)]
pub struct ThreadResult {
    /// Who measured: "moca" or "cyclictest (before)" / "cyclictest (after)".
    pub tool: String,
    /// Thread index.
    pub thread: usize,
    /// Wake-up latency.
    pub wakeup: Summary,
    /// Cycles that ended after the next deadline (ours only).
    pub overruns: Option<u64>,
    /// What the real-time set-up did (ours only).
    pub rt: Option<String>,
    #[serde(skip)]
    histogram: UsHistogram,
}

/// The whole run, as JSON.
#[derive(Debug, Clone, Serialize)]
pub struct LoopReport {
    /// Machine.
    pub machine: MachineInfo,
    /// Priority, interval (us), loops, threads, CPU, mlockall.
    pub settings: SettingsJson,
    /// Every thread of every tool, in the order run.
    pub threads: Vec<ThreadResult>,
    /// Our p99 over cyclictest's (the mean of its before and after runs), per thread.
    pub p99_ratio: Vec<Option<f64>>,
}

/// The settings, for the JSON.
#[derive(Debug, Clone, Serialize)]
pub struct SettingsJson {
    priority: u8,
    interval_us: u64,
    loops: u64,
    threads: usize,
    cpu: Option<usize>,
    mlockall: bool,
    cpu_dma_latency_zero: bool,
}

fn validate(a: &LoopArgs) -> Result<()> {
    if a.priority > 99 {
        bail!("-p {}: a SCHED_FIFO priority is 1..99 (0 for SCHED_OTHER)", a.priority);
    }
    if a.interval == 0 || a.interval > 10_000_000 {
        bail!("-i {}: the interval is 1..10,000,000 us", a.interval);
    }
    if a.loops == 0 {
        bail!("-l 0: give a number of loops (moca latency does not run endlessly)");
    }
    if a.threads == 0 || a.threads > 64 {
        bail!("-t {}: 1..64 threads", a.threads);
    }
    if let Some(cpu) = a.affinity {
        let n = rt::online_cpus();
        if cpu >= n {
            bail!("-a {cpu}: this machine has CPUs 0..{}", n - 1);
        }
    }
    if a.histogram == Some(0) {
        bail!("-h 0: give the number of 1 us buckets to print");
    }
    Ok(())
}

/// Runs our loop in `threads` threads and returns each thread's result.
pub fn measure_ours(s: &LoopSettings) -> Result<Vec<ThreadResult>> {
    let settings = RtSettings {
        priority: (s.priority > 0).then_some(s.priority),
        cpu: s.cpu,
        lock_memory: s.mlockall,
        prefault_stack_bytes: 64 * 1024,
    };
    let handles: Vec<_> = (0..s.threads)
        .map(|t| {
            let settings = settings.clone();
            let s = *s;
            std::thread::Builder::new()
                .name(format!("latency-{t}"))
                .spawn(move || -> Result<ThreadResult> {
                    let report = rt::apply(&settings);
                    // Everything the loop touches exists before the first deadline.
                    let mut hist = UsHistogram::new(HISTOGRAM_US);
                    let mut lp = PeriodicLoop::new(
                        &format!("latency-{t}"),
                        MonotonicClock,
                        s.interval_us * 1000,
                        OverrunPolicy::SkipMissed,
                    )?;
                    for _ in 0..s.loops {
                        let tick = lp.wait_next();
                        hist.record_ns(tick.wake_ns - tick.deadline_ns);
                        lp.finish(&tick);
                    }
                    let d = lp.stats().wakeup.distribution();
                    let us = |ns: u64| ns as f64 / 1000.0;
                    let rt_text = report.to_string();
                    Ok(ThreadResult {
                        tool: "moca".into(),
                        thread: t,
                        wakeup: hist.summary(us(d.min), us(d.mean), us(d.max)),
                        overruns: Some(lp.stats().overruns),
                        rt: Some(rt_text),
                        histogram: hist,
                    })
                })
        })
        .collect::<std::io::Result<_>>()?;
    handles
        .into_iter()
        .map(|h| h.join().map_err(|_| anyhow::anyhow!("a latency thread panicked"))?)
        .collect()
}

fn cyclictest_results(s: &LoopSettings, when: &str) -> Result<Vec<ThreadResult>> {
    Ok(cyclictest::run(s)?
        .into_iter()
        .enumerate()
        .map(|(t, c)| ThreadResult {
            tool: format!("cyclictest ({when})"),
            thread: t,
            wakeup: c.histogram.summary(c.min_us, c.avg_us, c.max_us),
            overruns: None,
            rt: None,
            histogram: c.histogram,
        })
        .collect())
}

/// The summary of each row; its overflows are those past `histograms` (the one printed).
fn table(rows: &[ThreadResult], histograms: &[UsHistogram]) -> String {
    use std::fmt::Write as _;
    let limit = histograms.first().map_or(0, |h| h.counts().len());
    let mut s = format!(
        "{:<22} {:>3} {:>9} | {:>7} {:>8} {:>7} {:>7} {:>7} {:>9} | {:>9}\n",
        "wake-up latency (us)",
        "T",
        "C",
        "Min",
        "Avg",
        "p50",
        "p99",
        "p99.9",
        "Max",
        format!(">= {limit} us")
    );
    for (r, h) in rows.iter().zip(histograms) {
        let w = &r.wakeup;
        let _ = writeln!(
            s,
            "{:<22} {:>3} {:>9} | {:>7.1} {:>8.1} {:>7} {:>7} {:>7} {:>9.1} | {:>9}",
            r.tool,
            r.thread,
            w.count,
            w.min_us,
            w.avg_us,
            w.cell(w.p50_us),
            w.cell(w.p99_us),
            w.cell(w.p999_us),
            w.max_us,
            h.overflows()
        );
    }
    s
}

/// Runs `moca latency loop`.
pub fn run(a: LoopArgs) -> Result<()> {
    validate(&a)?;
    let s = LoopSettings {
        priority: a.priority,
        interval_us: a.interval,
        loops: a.loops,
        threads: a.threads,
        cpu: a.affinity,
        mlockall: a.mlockall,
    };
    let (load, machine) = start_load(a.common.load)?;
    // What cyclictest does for itself; ours holds it for its own run.
    let dma = hold_idle_states();
    eprintln!(
        "moca latency loop: {} thread(s), P:{} I:{} us C:{} per thread, CPU {}, mlockall {}; {}",
        s.threads,
        s.priority,
        s.interval_us,
        s.loops,
        s.cpu.map_or("any".into(), |c| c.to_string()),
        if s.mlockall { "yes" } else { "no" },
        machine.line()
    );
    let mut rows = Vec::new();
    if a.with_cyclictest {
        eprintln!("cyclictest {} (before)", cyclictest::command_line(&s).join(" "));
        rows.extend(cyclictest_results(&s, "before")?);
    }
    eprintln!("moca (the runtime's PeriodicLoop)");
    rows.extend(measure_ours(&s)?);
    if a.with_cyclictest {
        eprintln!("cyclictest (after)");
        rows.extend(cyclictest_results(&s, "after")?);
    }
    drop(load);
    for r in rows.iter().filter(|r| r.tool == "moca") {
        if let Some(rt) = &r.rt {
            eprintln!("thread {}: {rt}", r.thread);
        }
    }
    // With -h, the histogram printed below and the table's overflows past it.
    let printed: Vec<UsHistogram> = rows
        .iter()
        .map(|r| match a.histogram {
            Some(buckets) => r.histogram.cut(buckets),
            None => r.histogram.clone(),
        })
        .collect();
    print!("{}", table(&rows, &printed));
    let p99_ratio: Vec<Option<f64>> = (0..s.threads)
        .map(|t| {
            let ours = rows.iter().find(|r| r.tool == "moca" && r.thread == t)?.wakeup.p99_us?;
            let theirs: Vec<u64> = rows
                .iter()
                .filter(|r| r.tool.starts_with("cyclictest") && r.thread == t)
                .map(|r| r.wakeup.p99_us)
                .collect::<Option<_>>()?;
            if theirs.is_empty() {
                return None;
            }
            let mean = theirs.iter().sum::<u64>() as f64 / theirs.len() as f64;
            Some(ours as f64 / mean.max(1.0))
        })
        .collect();
    if a.with_cyclictest {
        for (t, r) in p99_ratio.iter().enumerate() {
            match r {
                Some(r) => println!("thread {t}: p99 moca / cyclictest (mean of before and after) = {r:.2}"),
                None => println!("thread {t}: p99 ratio not available (a p99 past the histogram)"),
            }
        }
    }
    if a.histogram.is_some() {
        println!(
            "# columns: {}",
            rows.iter()
                .map(|r| format!("{} T{}", r.tool, r.thread))
                .collect::<Vec<_>>()
                .join(", ")
        );
        print!("{}", UsHistogram::dump(&printed.iter().collect::<Vec<_>>()));
    }
    let report = LoopReport {
        machine,
        settings: SettingsJson {
            priority: s.priority,
            interval_us: s.interval_us,
            loops: s.loops,
            threads: s.threads,
            cpu: s.cpu,
            mlockall: s.mlockall,
            cpu_dma_latency_zero: dma.is_ok(),
        },
        threads: rows,
        p99_ratio,
    };
    if let Some(path) = &a.common.json {
        write_json(path, &report)?;
    }
    if let Some(path) = &a.common.plot {
        let names: Vec<String> = report
            .threads
            .iter()
            .map(|r| format!("{} T{}", r.tool, r.thread))
            .collect();
        let series: Vec<_> = names
            .iter()
            .zip(&report.threads)
            .map(|(n, r)| r.histogram.plot(n))
            .collect();
        let title = format!(
            "wake-up latency, P:{} I:{} us C:{}, {}",
            s.priority,
            s.interval_us,
            s.loops,
            report.machine.line()
        );
        write_plot(path, &title, "latency (us)", &series)?;
    }
    Ok(())
}
