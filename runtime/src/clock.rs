//! Clocks: CLOCK_MONOTONIC with absolute-deadline sleeps, and a virtual clock for lockstep runs.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// A source of time in ns that a periodic loop can sleep on.
pub trait Clock {
    /// The current time in ns.
    fn now_ns(&self) -> u64;
    /// Blocks until the clock reads at least `deadline_ns` (returns at once if it already does).
    fn sleep_until_ns(&self, deadline_ns: u64);
}

/// CLOCK_MONOTONIC, read with `clock_gettime` and slept on with
/// `clock_nanosleep(TIMER_ABSTIME)`, as cyclictest does.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

/// Reads CLOCK_MONOTONIC in ns. The same clock in every process of the machine.
pub fn monotonic_now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid out-pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Reads CLOCK_REALTIME in ns since the epoch: the clock of ROS time and of DDS source
/// timestamps.
pub fn realtime_now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid out-pointer; CLOCK_REALTIME always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut ts) };
    ts.tv_sec.max(0) as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// A CLOCK_MONOTONIC time as CLOCK_REALTIME, by the two clocks' offset now.
pub fn monotonic_to_realtime_ns(monotonic_ns: u64) -> u64 {
    let (real, mono) = (realtime_now_ns(), monotonic_now_ns());
    (real + monotonic_ns).saturating_sub(mono)
}

/// A CLOCK_REALTIME time as CLOCK_MONOTONIC, by the two clocks' offset now.
pub fn realtime_to_monotonic_ns(realtime_ns: u64) -> u64 {
    let (mono, real) = (monotonic_now_ns(), realtime_now_ns());
    (mono + realtime_ns).saturating_sub(real)
}

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        monotonic_now_ns()
    }

    fn sleep_until_ns(&self, deadline_ns: u64) {
        let ts = libc::timespec {
            tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
            tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
        };
        loop {
            // SAFETY: `ts` is valid; the remaining-time pointer may be null with TIMER_ABSTIME.
            let rc = unsafe {
                libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, core::ptr::null_mut())
            };
            // EINTR: a signal arrived; the deadline is absolute, so sleeping again is exact.
            if rc != libc::EINTR {
                break;
            }
        }
    }
}

/// A clock that only moves when told to: sleeping until a deadline jumps to it.
///
/// Clones share the same time, so a lockstep runner and the tasks it drives read one clock.
#[derive(Debug, Clone, Default)]
pub struct VirtualClock {
    now: Arc<AtomicU64>,
}

impl VirtualClock {
    /// A virtual clock reading `start_ns`.
    pub fn new(start_ns: u64) -> Self {
        Self {
            now: Arc::new(AtomicU64::new(start_ns)),
        }
    }

    /// Moves the clock forward by `dt_ns` (models time spent computing).
    pub fn advance_ns(&self, dt_ns: u64) {
        self.now.fetch_add(dt_ns, Ordering::Relaxed);
    }

    /// Sets the clock to `t_ns` if that is later than now; time never goes back.
    pub fn advance_to_ns(&self, t_ns: u64) {
        self.now.fetch_max(t_ns, Ordering::Relaxed);
    }
}

impl Clock for VirtualClock {
    fn now_ns(&self) -> u64 {
        self.now.load(Ordering::Relaxed)
    }

    fn sleep_until_ns(&self, deadline_ns: u64) {
        self.advance_to_ns(deadline_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_sleep_reaches_deadline() {
        let c = MonotonicClock;
        let deadline = c.now_ns() + 2_000_000;
        c.sleep_until_ns(deadline);
        assert!(c.now_ns() >= deadline);
        let before = c.now_ns();
        c.sleep_until_ns(before - 1_000); // in the past: returns at once, time never goes back
        assert!(c.now_ns() >= before);
    }

    #[test]
    fn virtual_clock_never_goes_back() {
        let c = VirtualClock::new(100);
        c.sleep_until_ns(50);
        assert_eq!(c.now_ns(), 100);
        c.sleep_until_ns(1_000);
        assert_eq!(c.now_ns(), 1_000);
        let shared = c.clone();
        shared.advance_ns(5);
        assert_eq!(c.now_ns(), 1_005);
    }
}
