//! Latency histograms as SVG, as OSADL draws them: latency on x (us), the number of samples
//! on a log scale on y, one line per series.
use moca_report::svg::{document, escape, nice_step, COLOURS};

use moca_runtime::stats::Recorder;
use std::fmt::Write as _;

/// One line of a plot: bucket counts of a fixed width and the samples past the last bucket.
#[derive(Debug, Clone, Copy)]
pub struct PlotSeries<'a> {
    /// Legend.
    pub name: &'a str,
    /// Samples per bucket.
    pub counts: &'a [u64],
    /// Samples past the last bucket.
    pub overflows: u64,
    /// Width of a bucket (us).
    pub bucket_us: f64,
}

/// Fixed-width buckets of a [`Recorder`]'s samples, up to twice its p99.9; the rest overflow.
#[derive(Debug, Clone)]
pub struct Buckets {
    counts: Vec<u64>,
    overflows: u64,
    bucket_ns: u64,
}

impl Buckets {
    /// `rec`'s samples in buckets of `bucket_ns`.
    pub fn of(rec: &Recorder, bucket_ns: u64) -> Self {
        let bucket_ns = bucket_ns.max(1);
        let limit = (rec.distribution().p999 * 2).max(bucket_ns);
        let mut counts = vec![0u64; (limit / bucket_ns) as usize + 1];
        let mut overflows = 0;
        for v in rec.histogram().iter_recorded() {
            match counts.get_mut((v.value_iterated_to() / bucket_ns) as usize) {
                Some(c) => *c += v.count_at_value(),
                None => overflows += v.count_at_value(),
            }
        }
        Self {
            counts,
            overflows,
            bucket_ns,
        }
    }

    /// The buckets as a plot line named `name`.
    pub fn plot<'a>(&'a self, name: &'a str) -> PlotSeries<'a> {
        PlotSeries {
            name,
            counts: &self.counts,
            overflows: self.overflows,
            bucket_us: self.bucket_ns as f64 / 1000.0,
        }
    }
}

impl PlotSeries<'_> {
    fn total(&self) -> u64 {
        self.counts.iter().sum::<u64>() + self.overflows
    }
}

const WIDTH: f64 = 900.0;
const HEIGHT: f64 = 520.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 20.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 60.0;

/// The SVG of `series`. The x axis (us) ends past the last non-empty bucket of any series;
/// overflows are given in the legend.
pub fn histogram_svg(title: &str, x_label: &str, series: &[PlotSeries]) -> String {
    let x_max = series
        .iter()
        .filter_map(|p| {
            p.counts
                .iter()
                .rposition(|c| *c > 0)
                .map(|i| (i + 1) as f64 * p.bucket_us)
        })
        .fold(0.0, f64::max)
        .max(1e-3);
    let peak = series
        .iter()
        .flat_map(|p| p.counts.iter().copied())
        .max()
        .unwrap_or(1)
        .max(1);
    let decades = (peak as f64).log10().ceil().max(1.0);
    let plot_w = WIDTH - LEFT - RIGHT;
    let plot_h = HEIGHT - TOP - BOTTOM;
    let x = |us: f64| LEFT + us / x_max * plot_w;
    // Count c at log10(c) of `decades`; 0 sits on the axis (below 1).
    let y = |c: u64| {
        let v = if c == 0 { -0.3 } else { (c as f64).log10() };
        TOP + plot_h - (v + 0.3) / (decades + 0.3) * plot_h
    };
    let mut s = document(WIDTH, HEIGHT, title);
    // Axes, decades and x ticks.
    let _ = writeln!(
        s,
        r#"<path d="M{LEFT},{TOP} V{} H{}" fill="none" stroke="black"/>"#,
        TOP + plot_h,
        LEFT + plot_w
    );
    for d in 0..=decades as u32 {
        let yy = y(10u64.pow(d));
        let _ = writeln!(
            s,
            r##"<line x1="{LEFT}" y1="{yy:.1}" x2="{}" y2="{yy:.1}" stroke="#ddd"/><text x="{}" y="{:.1}" text-anchor="end">1e{d}</text>"##,
            LEFT + plot_w,
            LEFT - 6.0,
            yy + 4.0
        );
    }
    let step = nice_step(x_max / 8.0);
    let mut k = 0u32;
    while f64::from(k) * step <= x_max * (1.0 + 1e-9) {
        let t = f64::from(k) * step;
        let xx = x(t);
        let _ = writeln!(
            s,
            r#"<line x1="{xx:.1}" y1="{}" x2="{xx:.1}" y2="{}" stroke="black"/><text x="{xx:.1}" y="{}" text-anchor="middle">{t}</text>"#,
            TOP + plot_h,
            TOP + plot_h + 5.0,
            TOP + plot_h + 18.0
        );
        k += 1;
    }
    let _ = writeln!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
        LEFT + plot_w / 2.0,
        HEIGHT - 15.0,
        escape(x_label)
    );
    let _ = writeln!(
        s,
        r#"<text transform="translate(18,{}) rotate(-90)" text-anchor="middle">samples (log)</text>"#,
        TOP + plot_h / 2.0
    );
    for (i, p) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let mut d = String::new();
        let shown = ((x_max / p.bucket_us).ceil() as usize).min(p.counts.len());
        for (b, c) in p.counts.iter().take(shown).enumerate() {
            let (x0, x1, yy) = (x(b as f64 * p.bucket_us), x((b + 1) as f64 * p.bucket_us), y(*c));
            let _ = write!(d, "{}{x0:.1},{yy:.1} H{x1:.1} ", if b == 0 { "M" } else { "L" });
        }
        let _ = writeln!(s, r#"<path d="{d}" fill="none" stroke="{colour}" stroke-width="1.2"/>"#);
        let ly = TOP + 14.0 + 16.0 * i as f64;
        let _ = writeln!(
            s,
            r#"<line x1="{}" y1="{ly}" x2="{}" y2="{ly}" stroke="{colour}" stroke-width="2"/><text x="{}" y="{}">{} ({} samples, {} past {} us)</text>"#,
            LEFT + plot_w - 330.0,
            LEFT + plot_w - 310.0,
            LEFT + plot_w - 305.0,
            ly + 4.0,
            escape(p.name),
            p.total(),
            p.overflows,
            p.counts.len() as f64 * p.bucket_us
        );
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::latency::hist::UsHistogram;

    #[test]
    fn the_plot_has_a_line_per_series_and_names_them() {
        let mut a = UsHistogram::new(100);
        let mut b = UsHistogram::new(100);
        for i in 0..1000u64 {
            a.record_ns(3_000 + i * 17);
            b.record_ns(5_000 + i * 31);
        }
        b.record_ns(1_000_000);
        let svg = histogram_svg("t <1>", "latency (us)", &[a.plot("moca"), b.plot("cyclictest")]);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("stroke-width=\"1.2\"").count(), 2);
        assert!(svg.contains("moca (1000 samples, 0 past 100 us)"));
        assert!(svg.contains("cyclictest (1001 samples, 1 past 100 us)"));
        assert!(svg.contains("t &lt;1&gt;"), "titles are escaped");
    }
}
