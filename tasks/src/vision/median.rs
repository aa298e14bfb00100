//! The median filter over a fixed moving window of frames, per keypoint and per axis: one
//! outlier frame in the window does not move the output. A frame where the keypoint was not
//! measured leaves a gap in the window, so an old measurement ages out.

/// The longest window.
pub const MAX_WINDOW: usize = 15;

/// One keypoint's window: the last `window` frames, `None` where it was not measured.
#[derive(Debug, Clone, Copy)]
pub struct MedianWindow {
    samples: [Option<[f64; 3]>; MAX_WINDOW],
    window: usize,
    next: usize,
}

impl MedianWindow {
    /// An empty window of `window` frames (1..=15).
    pub fn new(window: usize) -> Self {
        Self {
            samples: [None; MAX_WINDOW],
            window: window.clamp(1, MAX_WINDOW),
            next: 0,
        }
    }

    /// Pushes this frame's measurement (or its absence).
    pub fn push(&mut self, sample: Option<[f64; 3]>) {
        self.samples[self.next] = sample;
        self.next = (self.next + 1) % self.window;
    }

    /// Forgets everything.
    pub fn clear(&mut self) {
        self.samples = [None; MAX_WINDOW];
    }

    /// The per-axis median of the measurements in the window, with how many there are;
    /// `None` when there are none. An even count takes the mean of the middle two.
    pub fn median(&self) -> Option<([f64; 3], usize)> {
        let mut buf = [[0.0f64; MAX_WINDOW]; 3];
        let mut n = 0;
        for s in self.samples[..self.window].iter().flatten() {
            for axis in 0..3 {
                buf[axis][n] = s[axis];
            }
            n += 1;
        }
        if n == 0 {
            return None;
        }
        let mut out = [0.0; 3];
        for axis in 0..3 {
            let v = &mut buf[axis][..n];
            v.sort_unstable_by(f64::total_cmp);
            out[axis] = if n % 2 == 1 {
                v[n / 2]
            } else {
                0.5 * (v[n / 2 - 1] + v[n / 2])
            };
        }
        Some((out, n))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_outlier_does_not_move_it() {
        let mut w = MedianWindow::new(5);
        for k in 0..5 {
            let x = if k == 2 { 50.0 } else { 1.0 + 0.001 * k as f64 };
            w.push(Some([x, 2.0, 3.0]));
        }
        let (m, n) = w.median().unwrap();
        assert_eq!(n, 5);
        assert!((m[0] - 1.003).abs() < 1e-12, "{m:?}");
        // Gaps age the old samples out.
        for _ in 0..5 {
            w.push(None);
        }
        assert!(w.median().is_none());
    }
}
