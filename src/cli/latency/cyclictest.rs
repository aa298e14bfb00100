//! Running cyclictest (Debian `rt-tests`) with our settings and reading its summary and
//! histogram, so its figures and ours are computed the same way.

use super::hist::UsHistogram;
use anyhow::{bail, Context as _, Result};
use std::process::Command;

/// Histogram buckets we ask cyclictest for (us): wide enough that a VM's stalls rarely
/// overflow it, so its p99.9 stays readable.
pub const CYCLICTEST_HISTOGRAM_US: usize = 20_000;

/// The settings both loops run with.
#[derive(Debug, Clone, Copy)]
pub struct LoopSettings {
    /// SCHED_FIFO priority (0: SCHED_OTHER).
    pub priority: u8,
    /// Period (us).
    pub interval_us: u64,
    /// Cycles per thread.
    pub loops: u64,
    /// Threads.
    pub threads: usize,
    /// CPU every thread is pinned to.
    pub cpu: Option<usize>,
    /// mlockall.
    pub mlockall: bool,
}

/// One cyclictest thread's results.
#[derive(Debug, Clone)]
pub struct CyclictestThread {
    /// Min latency (us, whole).
    pub min_us: f64,
    /// Average (us, whole).
    pub avg_us: f64,
    /// Max (us, whole).
    pub max_us: f64,
    /// Its histogram.
    pub histogram: UsHistogram,
}

/// The command line that runs cyclictest with `s`.
pub fn command_line(s: &LoopSettings) -> Vec<String> {
    let mut args = vec![
        "-q".to_owned(),
        format!("-p{}", s.priority),
        format!("-i{}", s.interval_us),
        format!("-l{}", s.loops),
        format!("-t{}", s.threads),
        format!("-h{CYCLICTEST_HISTOGRAM_US}"),
    ];
    if let Some(cpu) = s.cpu {
        args.push(format!("-a{cpu}"));
    }
    if s.mlockall {
        args.push("-m".to_owned());
    }
    args
}

/// Runs cyclictest with `s` and reads its results.
pub fn run(s: &LoopSettings) -> Result<Vec<CyclictestThread>> {
    let args = command_line(s);
    let out = Command::new("cyclictest")
        .args(&args)
        .output()
        .context("cannot run cyclictest (install the Debian package `rt-tests`, or leave out --with-cyclictest)")?;
    let text = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        bail!(
            "cyclictest {} failed ({}): {}",
            args.join(" "),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    parse(&text, s.threads).with_context(|| format!("reading the output of cyclictest {}", args.join(" ")))
}

fn numbers_after<'a>(text: &'a str, key: &str) -> Option<impl Iterator<Item = &'a str>> {
    text.lines()
        .find_map(|l| l.strip_prefix(key))
        .map(|rest| rest.split_whitespace())
}

/// Reads cyclictest's `-q -h` output for `threads` threads.
pub fn parse(text: &str, threads: usize) -> Result<Vec<CyclictestThread>> {
    let mut counts: Vec<Vec<u64>> = vec![Vec::new(); threads];
    for line in text.lines().filter(|l| !l.starts_with('#') && !l.trim().is_empty()) {
        let mut cols = line.split_whitespace();
        let Some(bucket) = cols.next().and_then(|b| b.parse::<usize>().ok()) else {
            continue;
        };
        for (t, c) in counts.iter_mut().enumerate() {
            let v: u64 = cols
                .next()
                .with_context(|| format!("histogram line {bucket} has no column for thread {t}"))?
                .parse()
                .with_context(|| format!("histogram line {bucket}, thread {t}: not a count"))?;
            if c.len() != bucket {
                bail!("histogram line {bucket} is out of order");
            }
            c.push(v);
        }
    }
    if counts.iter().any(|c| c.is_empty()) {
        bail!("no histogram in the output (was -h given?)");
    }
    let column = |key: &str| -> Result<Vec<f64>> {
        let v: Vec<f64> = numbers_after(text, key)
            .with_context(|| format!("no `{key}` line"))?
            .take(threads)
            .map(|n| {
                n.parse::<f64>()
                    .with_context(|| format!("`{key}`: `{n}` is not a number"))
            })
            .collect::<Result<_>>()?;
        if v.len() != threads {
            bail!("`{key}` has {} values for {threads} threads", v.len());
        }
        Ok(v)
    };
    let min = column("# Min Latencies:")?;
    let avg = column("# Avg Latencies:")?;
    let max = column("# Max Latencies:")?;
    let overflows = column("# Histogram Overflows:")?;
    Ok(counts
        .into_iter()
        .enumerate()
        .map(|(t, c)| CyclictestThread {
            min_us: min[t],
            avg_us: avg[t],
            max_us: max[t],
            histogram: UsHistogram::from_counts(c, overflows[t] as u64),
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Real output of `cyclictest -q -m -p80 -i1000 -l2000 -h 30` (cyclictest V 2.40, this VM),
    /// the long "Overflow at cycle number" line shortened.
    const REAL: &str = include_str!("../../../tests/fixtures/cyclictest_q_h30.txt");

    #[test]
    fn reads_real_cyclictest_output() {
        let t = parse(REAL, 1).unwrap();
        assert_eq!(t.len(), 1);
        let h = &t[0].histogram;
        assert_eq!(h.counts().len(), 30);
        assert_eq!(h.overflows(), 769);
        assert_eq!(h.counts().iter().sum::<u64>(), 1231, "the file's `# Total`");
        assert_eq!(h.total(), 2000, "every loop is in a bucket or an overflow");
        assert_eq!((t[0].min_us, t[0].avg_us, t[0].max_us), (14.0, 37.0, 2125.0));
        // With 769 of 2000 samples past 30 us, the median is in range and p99 is not.
        assert!(h.quantile_us(0.5).is_some());
        assert_eq!(h.quantile_us(0.99), None);
    }

    #[test]
    fn malformed_output_is_an_error_naming_what_is_missing() {
        let e = parse("# Histogram\n000000 000001\n", 1).unwrap_err();
        assert!(format!("{e:#}").contains("Min Latencies"), "{e:#}");
        let e = parse(REAL, 2).unwrap_err();
        assert!(format!("{e:#}").contains("thread 1"), "{e:#}");
        assert!(parse("nothing here", 1).is_err());
    }

    #[test]
    fn the_command_line_carries_every_setting() {
        let s = LoopSettings {
            priority: 80,
            interval_us: 1000,
            loops: 20000,
            threads: 2,
            cpu: Some(1),
            mlockall: true,
        };
        assert_eq!(
            command_line(&s),
            ["-q", "-p80", "-i1000", "-l20000", "-t2", "-h20000", "-a1", "-m"]
        );
    }
}
