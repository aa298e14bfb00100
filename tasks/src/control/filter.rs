//! The per-cycle filters of the controllers: franka_ros's exponential approach of a parameter
//! toward its target, and libfranka's first-order low-pass of a command.

use std::f64::consts::PI;

/// Moves `current` a share `alpha` of the way to `target` (franka_ros's example uses 0.005
/// per 1 ms cycle: a time constant of about 0.2 s).
#[inline]
pub fn approach(current: &mut f64, target: f64, alpha: f64) {
    *current += alpha * (target - *current);
}

/// [`approach`] for every element.
#[inline]
pub fn approach_all<const N: usize>(current: &mut [f64; N], target: &[f64; N], alpha: f64) {
    for (c, t) in current.iter_mut().zip(target) {
        approach(c, *t, alpha);
    }
}

/// The gain of libfranka's first-order low-pass at sampling time `ts` and cutoff `cutoff_hz`:
/// `ts / (ts + 1 / (2 pi fc))`; the filter is `y += gain (x - y)`.
pub fn lowpass_gain(ts: f64, cutoff_hz: f64) -> f64 {
    ts / (ts + 1.0 / (2.0 * PI * cutoff_hz))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn approach_is_a_first_order_lag() {
        // After n steps, the remaining gap is (1 - alpha)^n.
        let mut x = 0.0;
        for _ in 0..200 {
            approach(&mut x, 1.0, 0.005);
        }
        assert!((1.0 - x - 0.995f64.powi(200)).abs() < 1e-12);
    }

    #[test]
    fn lowpass_gain_is_libfrankas() {
        // libfranka: cutoff 100 Hz at 1 kHz gives 0.3859.
        assert!((lowpass_gain(1e-3, 100.0) - 0.385869545).abs() < 1e-8);
        assert!(lowpass_gain(1e-3, 1e9) > 0.999);
    }
}
