//! Small helpers shared by the SVG plots (latency histograms, the run's paths and signals):
//! text escaping, tick steps, the palette.

/// The plots' line colours, in order.
pub const COLOURS: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

/// The start of an SVG document `width` x `height` px: white background, `title` (escaped
/// here) centred at the top, in a font small enough to fit the width (sans-serif glyphs are
/// about 0.56 em wide on average). The caller appends the drawing and `</svg>`.
pub fn document(width: f64, height: f64, title: &str) -> String {
    let fits = 0.94 * width / (0.56 * title.chars().count().max(1) as f64);
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\" \
         viewBox=\"0 0 {width:.0} {height:.0}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{:.1}\" y=\"22\" text-anchor=\"middle\" font-size=\"{:.1}\">{}</text>\n",
        width / 2.0,
        fits.min(15.0),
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

/// The runs of finite points of `points` (pixel coordinates; a point not finite ends a run),
/// each simplified to what a picture resolves (Ramer-Douglas-Peucker): every point dropped is
/// within `tolerance` px of the polyline kept, whose ends are the run's.
pub fn thin(points: impl IntoIterator<Item = (f64, f64)>, tolerance: f64) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut run: Vec<(f64, f64)> = Vec::new();
    let mut close = |run: &mut Vec<(f64, f64)>| {
        if run.len() >= 2 {
            runs.push(simplify(run, tolerance));
        }
        run.clear();
    };
    for p in points {
        if p.0.is_finite() && p.1.is_finite() {
            run.push(p);
        } else {
            close(&mut run);
        }
    }
    close(&mut run);
    runs
}

fn simplify(pts: &[(f64, f64)], tolerance: f64) -> Vec<(f64, f64)> {
    let mut keep = vec![false; pts.len()];
    keep[0] = true;
    keep[pts.len() - 1] = true;
    let mut stack = vec![(0, pts.len() - 1)];
    while let Some((i, j)) = stack.pop() {
        let (a, b) = (pts[i], pts[j]);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len2 = dx * dx + dy * dy;
        let distance = |p: (f64, f64)| {
            let t = if len2 > 0.0 {
                (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (p.0 - a.0 - t * dx).hypot(p.1 - a.1 - t * dy)
        };
        let far = (i + 1..j)
            .map(|k| (k, distance(pts[k])))
            .fold((0, 0.0), |m, d| if d.1 > m.1 { d } else { m });
        if far.1 > tolerance {
            keep[far.0] = true;
            stack.push((i, far.0));
            stack.push((far.0, j));
        }
    }
    pts.iter().zip(&keep).filter(|(_, k)| **k).map(|(p, _)| *p).collect()
}

/// `<polyline>`s of `points` (pixels), thinned by [`thin`] to half a pixel, with `style`.
pub fn polylines(points: impl IntoIterator<Item = (f64, f64)>, style: &str) -> String {
    let mut s = String::new();
    for run in thin(points, 0.5) {
        s.push_str("<polyline fill=\"none\" ");
        s.push_str(style);
        s.push_str(" points=\"");
        for (k, (x, y)) in run.iter().enumerate() {
            if k > 0 {
                s.push(' ');
            }
            s.push_str(&format!("{x:.1},{y:.1}"));
        }
        s.push_str("\"/>\n");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_keeps_the_shape_to_a_pixel_and_breaks_at_nan() {
        // A sine drawn at 10 000 points over 800 px, a gap in the middle.
        let pts: Vec<(f64, f64)> = (0..10_000)
            .map(|k| {
                let x = k as f64 * 0.08;
                if (4000..4100).contains(&k) {
                    (x, f64::NAN)
                } else {
                    (x, 100.0 + 80.0 * (x / 50.0).sin())
                }
            })
            .collect();
        let runs = thin(pts.iter().copied(), 0.5);
        assert_eq!(runs.len(), 2, "the NaN splits it");
        let kept: usize = runs.iter().map(Vec::len).sum();
        assert!(kept < 600, "{kept} points kept of 10000");
        // Every original point is within a pixel of the thinned polyline.
        let near = |p: (f64, f64)| {
            runs.iter().flat_map(|r| r.windows(2)).any(|w| {
                let (a, b) = (w[0], w[1]);
                let (dx, dy) = (b.0 - a.0, b.1 - a.1);
                let t = (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / (dx * dx + dy * dy).max(1e-12)).clamp(0.0, 1.0);
                (p.0 - a.0 - t * dx).hypot(p.1 - a.1 - t * dy) <= 0.5 + 1e-9
            })
        };
        assert!(pts.iter().filter(|p| p.1.is_finite()).all(|p| near(*p)));
        // The ends stay.
        assert_eq!(runs[1].last().copied(), pts.last().copied());
        // A step signal keeps its corners only.
        let step: Vec<(f64, f64)> = (0..1000)
            .map(|k| (k as f64, if k < 500 { 10.0 } else { 20.0 }))
            .collect();
        assert!(thin(step, 0.5)[0].len() <= 4);
    }

    #[test]
    fn steps_are_one_two_five_and_text_is_escaped() {
        assert_eq!(nice_step(7.3), 10.0);
        assert_eq!(nice_step(0.2), 0.2);
        assert_eq!(nice_step(0.03), 0.05);
        assert_eq!(escape("a <b> & c"), "a &lt;b&gt; &amp; c");
        let d = document(300.0, 200.0, "x < y");
        assert!(d.starts_with("<svg") && d.contains("viewBox=\"0 0 300 200\"") && d.contains(">x &lt; y</text>"));
        assert!(d.contains("font-size=\"15.0\""), "a short title at full size: {d}");
        let long = document(300.0, 200.0, &"a".repeat(100));
        let size: f64 = long
            .split("font-size=\"")
            .nth(2)
            .unwrap()
            .split('"')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!(
            size * 0.56 * 100.0 <= 0.95 * 300.0,
            "a long title shrinks to fit: {size}"
        );
    }
}
