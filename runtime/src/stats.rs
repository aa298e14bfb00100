//! Per-loop statistics: wake-up latency, compute time and period in hdrhistograms, overruns,
//! and the exit table whose latency columns read like cyclictest's.
//!
//! Recording is allocation-free: the histograms are sized once, at construction, for values
//! from 1 ns to 10 s at three significant digits, and values outside saturate.

use crate::msg::{fixed_name, Distribution, Header, LoopStatsMsg};
use hdrhistogram::Histogram;
use std::fmt::Write as _;

/// Largest value a histogram resolves (10 s, in ns); larger values are recorded as this.
pub const MAX_RECORDABLE_NS: u64 = 10_000_000_000;

/// One distribution: an hdrhistogram for the percentiles, plus exact min, max and sum.
#[derive(Debug, Clone)]
pub struct Recorder {
    hist: Histogram<u64>,
    sum: u128,
    min: u64,
    max: u64,
}

impl Default for Recorder {
    fn default() -> Self {
        Self::new()
    }
}

impl Recorder {
    /// An empty recorder for 1 ns .. 10 s at three significant digits.
    pub fn new() -> Self {
        let hist = Histogram::new_with_bounds(1, MAX_RECORDABLE_NS, 3).expect("constant histogram bounds are valid");
        Self {
            hist,
            sum: 0,
            min: u64::MAX,
            max: 0,
        }
    }

    /// Records one sample in ns (the histogram holds 1 ns .. 10 s; min and max are exact).
    pub fn record(&mut self, value_ns: u64) {
        self.hist.saturating_record(value_ns.max(1));
        self.sum += value_ns as u128;
        self.min = self.min.min(value_ns);
        self.max = self.max.max(value_ns);
    }

    /// Samples recorded.
    pub fn count(&self) -> u64 {
        self.hist.len()
    }

    /// The underlying histogram (for plots and exports).
    pub fn histogram(&self) -> &Histogram<u64> {
        &self.hist
    }

    /// Exact min, mean and max; p50, p99, p99.9 from one pass over the histogram (within
    /// 0.1 %, clamped to the exact max).
    pub fn distribution(&self) -> Distribution {
        let count = self.hist.len();
        if count == 0 {
            return Distribution::default();
        }
        let mut q = [0u64; 3];
        for (slot, v) in q.iter_mut().zip(self.hist.value_at_quantiles([0.5, 0.99, 0.999])) {
            *slot = v;
        }
        Distribution {
            count,
            min: self.min,
            mean: (self.sum / count as u128) as u64,
            p50: q[0].min(self.max),
            p99: q[1].min(self.max),
            p999: q[2].min(self.max),
            max: self.max,
        }
    }

    /// Forgets every sample.
    pub fn reset(&mut self) {
        self.hist.reset();
        self.sum = 0;
        self.min = u64::MAX;
        self.max = 0;
    }
}

/// The statistics of one periodic loop.
#[derive(Debug, Clone)]
pub struct LoopStats {
    name: String,
    period_ns: u64,
    priority: u32,
    cpu: Option<usize>,
    /// Actual wake-up minus deadline.
    pub wakeup: Recorder,
    /// Time from wake-up to the end of the step.
    pub compute: Recorder,
    /// Time between successive wake-ups.
    pub period: Recorder,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles that ended after the next deadline.
    pub overruns: u64,
    /// Periods skipped by the overrun policy.
    pub missed_periods: u64,
}

impl LoopStats {
    /// Empty statistics for a loop of the given name and period.
    pub fn new(name: &str, period_ns: u64) -> Self {
        Self {
            name: name.to_owned(),
            period_ns,
            priority: 0,
            cpu: None,
            wakeup: Recorder::new(),
            compute: Recorder::new(),
            period: Recorder::new(),
            cycles: 0,
            overruns: 0,
            missed_periods: 0,
        }
    }

    /// Records where the loop actually runs, for the table and the published summary.
    pub fn set_placement(&mut self, priority: u32, cpu: Option<usize>) {
        self.priority = priority;
        self.cpu = cpu;
    }

    /// The loop's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The loop's period in ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The summary as a message (header left for the writer to fill).
    pub fn to_msg(&self) -> LoopStatsMsg {
        LoopStatsMsg {
            header: Header::default(),
            name: fixed_name(&self.name),
            period_ns: self.period_ns,
            cycles: self.cycles,
            overruns: self.overruns,
            missed_periods: self.missed_periods,
            wakeup: self.wakeup.distribution(),
            compute: self.compute.distribution(),
            period: self.period.distribution(),
            priority: self.priority,
            cpu: self.cpu.map_or(u32::MAX, |c| c as u32),
        }
    }
}

fn us(ns: u64) -> f64 {
    ns as f64 / 1000.0
}

/// The exit table: one row per loop. The wake-up columns Min/Avg/Max are cyclictest's (in us);
/// p50/p99/p99.9 follow, then compute time and the overrun counts.
pub fn format_table(loops: &[LoopStatsMsg]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<16} {:>3} {:>7} {:>9} | {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} | {:>8} {:>8} {:>8} | {:>8} {:>8}",
        "loop",
        "P",
        "I(us)",
        "C",
        "Min",
        "Avg",
        "Max",
        "p50",
        "p99",
        "p99.9",
        "comp50",
        "comp99",
        "compMax",
        "overrun",
        "missed"
    );
    let _ = writeln!(
        s,
        "{:<16} {:>3} {:>7} {:>9} | {:^53} | {:^26} | {:>17}",
        "", "", "", "", "wake-up latency (us)", "compute (us)", "cycles"
    );
    for l in loops {
        let w = &l.wakeup;
        let c = &l.compute;
        let _ = writeln!(
            s,
            "{:<16} {:>3} {:>7} {:>9} | {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>8.1} | {:>8.1} {:>8.1} {:>8.1} | {:>8} {:>8}",
            l.name_str(),
            l.priority,
            l.period_ns / 1000,
            l.cycles,
            us(w.min),
            us(w.mean),
            us(w.max),
            us(w.p50),
            us(w.p99),
            us(w.p999),
            us(c.p50),
            us(c.p99),
            us(c.max),
            l.overruns,
            l.missed_periods
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distribution_matches_sorted_samples() {
        let mut r = Recorder::new();
        // 1..=1000 us: p50 = 500 us, p99 = 990 us, p99.9 = 999 us (to the histogram's 0.1 %).
        for i in 1..=1000u64 {
            r.record(i * 1000);
        }
        let d = r.distribution();
        assert_eq!(d.count, 1000);
        assert_eq!(d.mean, 500_500);
        let close = |got: u64, want: u64| (got as f64 - want as f64).abs() <= want as f64 * 1e-3;
        assert_eq!(d.min, 1_000);
        assert!(close(d.p50, 500_000), "{d:?}");
        assert!(close(d.p99, 990_000), "{d:?}");
        assert!(close(d.p999, 999_000), "{d:?}");
        assert_eq!(d.max, 1_000_000);
    }

    #[test]
    fn out_of_range_saturates() {
        let mut r = Recorder::new();
        r.record(0);
        r.record(u64::MAX / 4);
        let d = r.distribution();
        assert_eq!(d.count, 2);
        assert_eq!(d.min, 0);
        assert_eq!(d.max, u64::MAX / 4, "the exact max survives the histogram's saturation");
        assert!(d.p50 >= 1 && d.p50 <= 2, "{d:?}");
    }

    #[test]
    fn table_has_cyclictest_columns() {
        let mut st = LoopStats::new("arm", 1_000_000);
        st.wakeup.record(3_000);
        st.wakeup.record(45_000);
        st.cycles = 2;
        let t = format_table(&[st.to_msg()]);
        assert!(t.contains("Min") && t.contains("Avg") && t.contains("Max"));
        let row = t.lines().nth(2).unwrap();
        assert!(row.starts_with("arm"), "{row}");
        assert!(
            row.contains("3.0") && row.contains("24.0") && row.contains("45.0"),
            "{row}"
        );
    }
}
