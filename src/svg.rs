//! Small helpers shared by the SVG plots (latency histograms, the run's paths and signals):
//! text escaping, tick steps, the palette.

/// The plots' line colours, in order.
pub const COLOURS: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

/// `s` safe inside SVG text.
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// 1, 2 or 5 times a power of ten, at least `raw`.
pub fn nice_step(raw: f64) -> f64 {
    let p = 10f64.powf(raw.max(1e-9).log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|v| *v >= raw)
        .unwrap_or(10.0 * p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_are_one_two_five_and_text_is_escaped() {
        assert_eq!(nice_step(7.3), 10.0);
        assert_eq!(nice_step(0.2), 0.2);
        assert_eq!(nice_step(0.03), 0.05);
        assert_eq!(escape("a <b> & c"), "a &lt;b&gt; &amp; c");
    }
}
