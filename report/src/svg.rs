//! Small helpers shared by the SVG plots (latency histograms, the run's paths and signals):
//! text escaping, tick steps, the palette.

/// The plots' line colours, in order.
pub const COLOURS: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

/// The start of an SVG document `width` x `height` px: white background, `title` (escaped
/// here) centred at the top. The caller appends the drawing and `</svg>`.
pub fn document(width: f64, height: f64, title: &str) -> String {
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\" \
         viewBox=\"0 0 {width:.0} {height:.0}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{:.1}\" y=\"22\" text-anchor=\"middle\" font-size=\"15\">{}</text>\n",
        width / 2.0,
        escape(title)
    )
}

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
        let d = document(300.0, 200.0, "x < y");
        assert!(d.starts_with("<svg") && d.contains("viewBox=\"0 0 300 200\"") && d.contains(">x &lt; y</text>"));
    }
}
