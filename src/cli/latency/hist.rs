//! Latency histograms with cyclictest's conventions: one bucket per whole microsecond (a
//! latency of 12.7 us counts in bucket 12), values past the last bucket counted as overflows,
//! and percentiles read from the buckets, so ours and cyclictest's are computed alike.

use serde::Serialize;

/// Counts per whole microsecond, `0..limit_us`, and the overflows past it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UsHistogram {
    counts: Vec<u64>,
    overflows: u64,
}

impl UsHistogram {
    /// An empty histogram of `limit_us` buckets (at least 1).
    pub fn new(limit_us: usize) -> Self {
        Self {
            counts: vec![0; limit_us.max(1)],
            overflows: 0,
        }
    }

    /// From bucket counts and an overflow count, as cyclictest prints them.
    pub fn from_counts(counts: Vec<u64>, overflows: u64) -> Self {
        let mut h = Self { counts, overflows };
        if h.counts.is_empty() {
            h.counts.push(0);
        }
        h
    }

    /// Records `ns`. Allocates nothing.
    pub fn record_ns(&mut self, ns: u64) {
        match self.counts.get_mut((ns / 1000) as usize) {
            Some(c) => *c += 1,
            None => self.overflows += 1,
        }
    }

    /// The bucket counts.
    pub fn counts(&self) -> &[u64] {
        &self.counts
    }

    /// The first `buckets` buckets, the samples past them overflows (cyclictest's `-h`).
    pub fn cut(&self, buckets: usize) -> UsHistogram {
        let n = buckets.min(self.counts.len());
        let past: u64 = self.counts[n..].iter().sum();
        UsHistogram::from_counts(self.counts[..n].to_vec(), self.overflows + past)
    }

    /// Samples past the last bucket.
    pub fn overflows(&self) -> u64 {
        self.overflows
    }

    /// Samples in the buckets and past them.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum::<u64>() + self.overflows
    }

    /// The smallest bucket (us) at or below which a share `q` of all samples lies; `None` when
    /// it lies among the overflows (or there are no samples).
    pub fn quantile_us(&self, q: f64) -> Option<u64> {
        let total = self.total();
        if total == 0 {
            return None;
        }
        let need = (q * total as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (us, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= need {
                return Some(us as u64);
            }
        }
        None
    }

    /// The histogram's own summary (whole microseconds), given the exact min, mean and max.
    pub fn summary(&self, min_us: f64, avg_us: f64, max_us: f64) -> Summary {
        Summary {
            count: self.total(),
            min_us,
            avg_us,
            p50_us: self.quantile_us(0.5),
            p99_us: self.quantile_us(0.99),
            p999_us: self.quantile_us(0.999),
            max_us,
            overflows: self.overflows,
            histogram_limit_us: self.counts.len() as u64,
        }
    }

    /// The histogram as a plot line named `name`.
    pub fn plot<'a>(&'a self, name: &'a str) -> super::plot::PlotSeries<'a> {
        super::plot::PlotSeries {
            name,
            counts: &self.counts,
            overflows: self.overflows,
            bucket_us: 1.0,
        }
    }

    /// cyclictest's `-h` dump: one line per bucket up to the last non-empty one.
    pub fn dump(columns: &[&UsHistogram]) -> String {
        use std::fmt::Write as _;
        let last = columns
            .iter()
            .filter_map(|h| h.counts.iter().rposition(|c| *c > 0))
            .max()
            .unwrap_or(0);
        let mut s = String::from("# Histogram\n");
        for us in 0..=last {
            let _ = write!(s, "{us:06}");
            for h in columns {
                let _ = write!(s, " {:06}", h.counts.get(us).copied().unwrap_or(0));
            }
            s.push('\n');
        }
        s.push_str("# Histogram Overflows:");
        for h in columns {
            let _ = write!(s, " {:05}", h.overflows);
        }
        s.push('\n');
        s
    }
}

/// One distribution in microseconds. Percentiles are whole microseconds as cyclictest
/// reports them (`None`: past the histogram's limit); min, mean and max are exact.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    /// Samples.
    pub count: u64,
    /// Smallest (us).
    pub min_us: f64,
    /// Mean (us).
    pub avg_us: f64,
    /// Median (us).
    pub p50_us: Option<u64>,
    /// 99th percentile (us).
    pub p99_us: Option<u64>,
    /// 99.9th percentile (us).
    pub p999_us: Option<u64>,
    /// Largest (us).
    pub max_us: f64,
    /// Samples past the histogram's limit.
    pub overflows: u64,
    /// The histogram's limit (us).
    pub histogram_limit_us: u64,
}

impl Summary {
    /// A percentile for a table: the value, or `>limit` when it is among the overflows.
    pub fn cell(&self, p: Option<u64>) -> String {
        p.map_or_else(|| format!(">{}", self.histogram_limit_us), |v| v.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_and_percentiles_follow_cyclictest() {
        let mut h = UsHistogram::new(100);
        // 1000 samples: 990 at 5.x us, 9 at 40.x us, 1 past the limit.
        for i in 0..990 {
            h.record_ns(5_000 + i % 1000);
        }
        for _ in 0..9 {
            h.record_ns(40_900);
        }
        h.record_ns(250_000);
        assert_eq!(h.total(), 1000);
        assert_eq!(h.counts()[5], 990);
        assert_eq!(h.counts()[40], 9);
        assert_eq!(h.overflows(), 1);
        assert_eq!(h.quantile_us(0.5), Some(5));
        assert_eq!(h.quantile_us(0.99), Some(5));
        assert_eq!(h.quantile_us(0.999), Some(40));
        assert_eq!(h.quantile_us(1.0), None, "the largest sample is an overflow");
        let s = h.summary(5.0, 6.0, 250.0);
        assert_eq!(s.cell(s.p999_us), "40");
        assert_eq!(s.cell(None), ">100");
        assert_eq!(UsHistogram::new(0).quantile_us(0.5), None);
    }

    #[test]
    fn the_dump_reads_like_cyclictest() {
        let mut a = UsHistogram::new(10);
        a.record_ns(2_500);
        let mut b = UsHistogram::new(10);
        b.record_ns(1_000);
        b.record_ns(99_000);
        let d = UsHistogram::dump(&[&a, &b]);
        assert_eq!(
            d,
            "# Histogram\n000000 000000 000000\n000001 000000 000001\n000002 000001 000000\n\
             # Histogram Overflows: 00000 00001\n"
        );
    }
}
