//! The runtime's own message: a periodic loop's statistics, published once a second.

use super::{Header, ZeroCopySend};

/// Bytes of a loop name in [`LoopStatsMsg`].
pub const LOOP_NAME_LEN: usize = 32;

/// Distribution of one loop quantity, in ns.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize)]
#[type_name("moca.Distribution.v1")]
pub struct Distribution {
    /// Samples recorded.
    pub count: u64,
    /// Smallest sample.
    pub min: u64,
    /// Mean, rounded to ns.
    pub mean: u64,
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Largest sample.
    pub max: u64,
}

/// A periodic loop's statistics since it started, published once a second.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("moca.LoopStatsMsg.v1")]
pub struct LoopStatsMsg {
    /// Message header.
    pub header: Header,
    /// Loop name, UTF-8, zero-padded.
    pub name: [u8; LOOP_NAME_LEN],
    /// The loop's period (ns).
    pub period_ns: u64,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles that ended after the next deadline.
    pub overruns: u64,
    /// Periods skipped by the overrun policy.
    pub missed_periods: u64,
    /// Wake-up latency: actual wake-up minus deadline.
    pub wakeup: Distribution,
    /// Compute time of the step.
    pub compute: Distribution,
    /// Time between successive wake-ups.
    pub period: Distribution,
    /// SCHED_FIFO priority the loop runs at, 0 when not real-time.
    pub priority: u32,
    /// CPU the loop is pinned to, or `u32::MAX`.
    pub cpu: u32,
}

impl LoopStatsMsg {
    /// The loop's name as text (up to the first zero byte).
    pub fn name_str(&self) -> &str {
        let end = self.name.iter().position(|&b| b == 0).unwrap_or(LOOP_NAME_LEN);
        core::str::from_utf8(&self.name[..end]).unwrap_or("?")
    }
}

/// Writes `name` into a fixed-size, zero-padded buffer, cut at a character boundary.
pub fn fixed_name(name: &str) -> [u8; LOOP_NAME_LEN] {
    let mut out = [0u8; LOOP_NAME_LEN];
    let mut end = name.len().min(LOOP_NAME_LEN);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&name.as_bytes()[..end]);
    out
}

crate::message!(LoopStatsMsg);

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::size_of;

    #[test]
    fn layout_has_no_padding() {
        let h = size_of::<Header>();
        assert_eq!(size_of::<Distribution>(), 7 * 8);
        assert_eq!(size_of::<LoopStatsMsg>(), h + 32 + 4 * 8 + 3 * 56 + 8);
    }

    #[test]
    fn fixed_name_cuts_at_char_boundary() {
        let n = fixed_name("arm");
        assert_eq!(&n[..4], b"arm\0");
        let long = "é".repeat(20); // 40 bytes
        let n = fixed_name(&long);
        let s = LoopStatsMsg {
            name: n,
            ..Default::default()
        };
        assert_eq!(s.name_str(), "é".repeat(16));
    }
}
