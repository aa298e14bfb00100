//! The periodic loop: absolute deadlines, an explicit overrun policy, per-cycle statistics.
//!
//! Deadline k is `start + k * period`. The loop sleeps until the deadline on its [`Clock`]
//! (`clock_nanosleep(TIMER_ABSTIME)` for the monotonic clock), records the wake-up latency,
//! runs the step, records the compute time, and decides the next deadline. A cycle whose step
//! ends after the next deadline is an *overrun*; what happens then is the [`OverrunPolicy`].

use crate::clock::Clock;
use crate::stats::LoopStats;
use std::ops::ControlFlow;

/// What the loop does when a cycle ends after the next deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum OverrunPolicy {
    /// Count the overrun and skip every deadline already past: the next cycle runs at the
    /// first deadline still in the future, on the original grid (no drift). Skipped deadlines
    /// are counted as missed periods. What a controller wants: never run on stale time.
    #[default]
    SkipMissed,
    /// Count the overrun and run the late cycles back to back until the loop is on time again.
    /// What a logger or an integrator that must see every period wants.
    CatchUp,
}

/// The timing of one cycle, handed to the step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Cycle number since the loop started, counting skipped periods (the deadline index).
    pub index: u64,
    /// The deadline this cycle was due at (ns).
    pub deadline_ns: u64,
    /// When the cycle actually started (ns).
    pub wake_ns: u64,
    /// True on the cycle where a once-a-second statistics summary is due.
    pub stats_due: bool,
}

/// A loop with a fixed period on absolute deadlines, or woken by its device once a period.
#[derive(Debug)]
pub struct PeriodicLoop<C: Clock> {
    clock: C,
    period_ns: u64,
    policy: OverrunPolicy,
    next_index: u64,
    start_ns: u64,
    last_wake_ns: Option<u64>,
    last_release_ns: Option<u64>,
    stats_every: u64,
    stats: LoopStats,
}

/// A bad loop parameter.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LoopError {
    /// The period is zero (a rate of 0 Hz or an infinite rate).
    #[error("loop `{0}`: the period must be greater than 0 ns (a rate of 0 Hz has no period)")]
    ZeroPeriod(String),
    /// The rate does not give a whole number of ns, or is not finite and positive.
    #[error("loop `{name}`: rate {rate_hz} Hz is not a finite number of Hz in (0, 1e9]")]
    BadRate {
        /// Loop name.
        name: String,
        /// The rate given.
        rate_hz: f64,
    },
}

/// The period in ns of a loop running at `rate_hz`, or an error naming the loop.
pub fn period_from_rate(name: &str, rate_hz: f64) -> Result<u64, LoopError> {
    if !rate_hz.is_finite() || rate_hz <= 0.0 || rate_hz > 1e9 {
        return Err(LoopError::BadRate {
            name: name.to_owned(),
            rate_hz,
        });
    }
    Ok((1e9 / rate_hz).round() as u64)
}

impl<C: Clock> PeriodicLoop<C> {
    /// A loop named `name` with period `period_ns`, whose first deadline is one period from now.
    pub fn new(name: &str, clock: C, period_ns: u64, policy: OverrunPolicy) -> Result<Self, LoopError> {
        if period_ns == 0 {
            return Err(LoopError::ZeroPeriod(name.to_owned()));
        }
        let start_ns = clock.now_ns();
        Ok(Self {
            clock,
            period_ns,
            policy,
            next_index: 1,
            start_ns,
            last_wake_ns: None,
            last_release_ns: None,
            stats_every: (1_000_000_000 / period_ns).max(1),
            stats: LoopStats::new(name, period_ns),
        })
    }

    /// The same loop with its deadlines on the clock's grid of `period_ns`, shifted by
    /// `phase_ns`: deadline k is at `n * period + phase` for whole n. Loops of one period
    /// aligned this way keep a fixed order within each period (a plant's state at phase 0,
    /// its controller at 0.25 ms, ...) whenever each wakes and computes within its share.
    pub fn aligned(mut self, phase_ns: u64) -> Self {
        let p = self.period_ns;
        let now = self.start_ns;
        // The grid point at or before now, so that the first deadline (one period on) comes
        // within one period of now.
        let base = now - now % p + phase_ns % p;
        self.start_ns = if base > now { base - p } else { base };
        self
    }

    /// The deadline of cycle `index`.
    pub fn deadline_of(&self, index: u64) -> u64 {
        self.start_ns + index * self.period_ns
    }

    /// The next deadline the loop will sleep to.
    pub fn next_deadline_ns(&self) -> u64 {
        self.deadline_of(self.next_index)
    }

    /// The loop's clock.
    pub fn clock(&self) -> &C {
        &self.clock
    }

    /// The statistics so far.
    pub fn stats(&self) -> &LoopStats {
        &self.stats
    }

    /// The statistics, to record placement.
    pub fn stats_mut(&mut self) -> &mut LoopStats {
        &mut self.stats
    }

    /// Sleeps to the next deadline and returns the cycle's timing; records wake-up and period.
    pub fn wait_next(&mut self) -> Tick {
        let deadline_ns = self.next_deadline_ns();
        self.clock.sleep_until_ns(deadline_ns);
        let wake_ns = self.clock.now_ns();
        self.stats.wakeup.record(wake_ns.saturating_sub(deadline_ns));
        if let Some(last) = self.last_wake_ns {
            self.stats.period.record(wake_ns.saturating_sub(last));
        }
        self.last_wake_ns = Some(wake_ns);
        self.stats.cycles += 1;
        Tick {
            index: self.next_index,
            deadline_ns,
            wake_ns,
            stats_due: self.stats.cycles.is_multiple_of(self.stats_every),
        }
    }

    /// Starts a cycle woken by the loop's device instead of the clock (the Panda sends a state
    /// every 1 ms and the controller answers it, as libfranka's loop does): the device's data
    /// for it was released at `release_ns` (its stamp) and the loop woke at `wake_ns`. The
    /// release is the cycle's deadline: the wake-up latency is `wake - release`, the cycle
    /// overruns when it ends after `release + period`, and releases the loop never saw (it
    /// was late, or the device skipped) count as missed periods.
    pub fn woken(&mut self, release_ns: u64, wake_ns: u64) -> Tick {
        self.stats.wakeup.record(wake_ns.saturating_sub(release_ns));
        if let Some(last) = self.last_wake_ns {
            self.stats.period.record(wake_ns.saturating_sub(last));
        }
        if let Some(last) = self.last_release_ns {
            let periods = (release_ns.saturating_sub(last) + self.period_ns / 2) / self.period_ns;
            self.stats.missed_periods += periods.saturating_sub(1);
        }
        self.last_wake_ns = Some(wake_ns);
        self.last_release_ns = Some(release_ns);
        self.stats.cycles += 1;
        self.next_index += 1;
        Tick {
            index: self.next_index - 1,
            deadline_ns: release_ns,
            wake_ns,
            stats_due: self.stats.cycles.is_multiple_of(self.stats_every),
        }
    }

    /// Ends a cycle started by [`Self::woken`]: records compute time and counts an overrun
    /// when it ended after the next release was due. The device paces the next cycle.
    pub fn finish_woken(&mut self, tick: &Tick) {
        let end_ns = self.clock.now_ns();
        self.stats.compute.record(end_ns.saturating_sub(tick.wake_ns));
        if end_ns > tick.deadline_ns + self.period_ns {
            self.stats.overruns += 1;
        }
    }

    /// Ends the cycle started by `tick`: records compute time, detects an overrun, applies the
    /// overrun policy to choose the next deadline.
    pub fn finish(&mut self, tick: &Tick) {
        let end_ns = self.clock.now_ns();
        self.stats.compute.record(end_ns.saturating_sub(tick.wake_ns));
        let next = tick.index + 1;
        let next_deadline = self.deadline_of(next);
        if end_ns <= next_deadline {
            self.next_index = next;
            return;
        }
        self.stats.overruns += 1;
        self.next_index = match self.policy {
            OverrunPolicy::CatchUp => next,
            OverrunPolicy::SkipMissed => {
                // First deadline strictly after `end_ns`.
                let first_future = (end_ns - self.start_ns) / self.period_ns + 1;
                self.stats.missed_periods += first_future - next;
                first_future
            }
        };
    }

    /// Runs `step` once per period until it returns `ControlFlow::Break`.
    pub fn run<B>(&mut self, mut step: impl FnMut(&Tick, &LoopStats) -> ControlFlow<B>) -> B {
        loop {
            let tick = self.wait_next();
            let flow = step(&tick, &self.stats);
            self.finish(&tick);
            if let ControlFlow::Break(b) = flow {
                return b;
            }
        }
    }
}

/// A [`PeriodicLoop`] driven from inside a callee that returns between cycles (a plant that a
/// server steps in its own call): each [`Pacer::next_cycle`] ends the cycle before (its compute time,
/// the overrun policy) and sleeps to the next deadline.
#[derive(Debug)]
pub struct Pacer<C: Clock> {
    inner: PeriodicLoop<C>,
    open: Option<Tick>,
}

impl<C: Clock> Pacer<C> {
    /// Paces `inner`'s deadlines.
    pub fn new(inner: PeriodicLoop<C>) -> Self {
        Self { inner, open: None }
    }

    /// Ends the open cycle, sleeps to the next deadline and opens that cycle.
    pub fn next_cycle(&mut self) -> Tick {
        if let Some(t) = self.open.take() {
            self.inner.finish(&t);
        }
        let t = self.inner.wait_next();
        self.open = Some(t);
        t
    }

    /// The statistics so far.
    pub fn stats(&self) -> &LoopStats {
        self.inner.stats()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::VirtualClock;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_pacer_ends_each_cycle_at_the_next_and_skips_what_a_stall_missed() {
        let (clock, l) = virtual_loop(OverrunPolicy::SkipMissed);
        let mut pacer = Pacer::new(l);
        assert_eq!(pacer.next_cycle().deadline_ns, 11 * MS);
        clock.advance_ns(MS / 4);
        assert_eq!(pacer.next_cycle().deadline_ns, 12 * MS);
        // The caller stalls 2.5 ms in its cycle: the deadlines it slept through are skipped.
        clock.advance_ns(5 * MS / 2);
        let t = pacer.next_cycle();
        assert_eq!(t.deadline_ns, 15 * MS);
        assert_eq!((pacer.stats().overruns, pacer.stats().missed_periods), (1, 2));
        assert_eq!(pacer.stats().cycles, 3);
    }

    fn virtual_loop(policy: OverrunPolicy) -> (VirtualClock, PeriodicLoop<VirtualClock>) {
        let clock = VirtualClock::new(10 * MS);
        let l = PeriodicLoop::new("test", clock.clone(), MS, policy).unwrap();
        (clock, l)
    }

    #[test]
    fn on_time_cycles_follow_the_grid() {
        let (clock, mut l) = virtual_loop(OverrunPolicy::SkipMissed);
        for k in 1..=5u64 {
            let t = l.wait_next();
            assert_eq!(t.index, k);
            assert_eq!(t.deadline_ns, 10 * MS + k * MS);
            assert_eq!(t.wake_ns, t.deadline_ns);
            clock.advance_ns(MS / 4);
            l.finish(&t);
        }
        assert_eq!(l.stats().overruns, 0);
        assert_eq!(l.stats().missed_periods, 0);
        assert_eq!(l.stats().compute.distribution().max, MS / 4);
        assert_eq!(l.stats().period.distribution().min, MS);
    }

    #[test]
    fn skip_missed_counts_and_resumes_on_the_grid() {
        let (clock, mut l) = virtual_loop(OverrunPolicy::SkipMissed);
        let t1 = l.wait_next(); // deadline 11 ms
        clock.advance_ns(2 * MS + MS / 2); // ends at 13.5 ms: deadlines 12 and 13 are past
        l.finish(&t1);
        assert_eq!(l.stats().overruns, 1);
        assert_eq!(l.stats().missed_periods, 2);
        assert_eq!(l.next_deadline_ns(), 14 * MS);
        let t = l.wait_next();
        assert_eq!(t.index, 4);
        assert_eq!(t.wake_ns, 14 * MS);
        l.finish(&t);
        assert_eq!(l.stats().overruns, 1);
    }

    #[test]
    fn ending_exactly_on_the_next_deadline_is_not_an_overrun() {
        let (clock, mut l) = virtual_loop(OverrunPolicy::SkipMissed);
        let t = l.wait_next();
        clock.advance_ns(MS);
        l.finish(&t);
        assert_eq!(l.stats().overruns, 0);
        assert_eq!(l.next_deadline_ns(), 12 * MS);
    }

    #[test]
    fn catch_up_runs_late_cycles_back_to_back() {
        let (clock, mut l) = virtual_loop(OverrunPolicy::CatchUp);
        let t1 = l.wait_next();
        clock.advance_ns(2 * MS + MS / 2); // ends at 13.5 ms
        l.finish(&t1);
        assert_eq!(l.stats().overruns, 1);
        assert_eq!(l.stats().missed_periods, 0);
        // Deadlines 12 and 13 are past: they run at once, late, and the loop is on time at 14.
        let t2 = l.wait_next();
        assert_eq!((t2.index, t2.deadline_ns, t2.wake_ns), (2, 12 * MS, 13 * MS + MS / 2));
        l.finish(&t2);
        let t3 = l.wait_next();
        assert_eq!((t3.index, t3.wake_ns), (3, 13 * MS + MS / 2));
        l.finish(&t3);
        let t4 = l.wait_next();
        assert_eq!((t4.index, t4.wake_ns), (4, 14 * MS));
        assert_eq!(l.stats().wakeup.distribution().max, 3 * MS / 2);
    }

    #[test]
    fn run_stops_on_break_and_flags_stats_once_a_second() {
        let (_clock, mut l) = virtual_loop(OverrunPolicy::SkipMissed);
        let mut due = 0;
        let n = l.run(|t, _| {
            if t.stats_due {
                due += 1;
            }
            if t.index == 2500 {
                ControlFlow::Break(t.index)
            } else {
                ControlFlow::Continue(())
            }
        });
        assert_eq!(n, 2500);
        assert_eq!(due, 2);
        assert_eq!(l.stats().cycles, 2500);
    }

    #[test]
    fn an_aligned_loop_wakes_on_the_clocks_grid_at_its_phase() {
        let clock = VirtualClock::new(10 * MS + 700_000);
        let mut l = PeriodicLoop::new("a", clock.clone(), MS, OverrunPolicy::SkipMissed)
            .unwrap()
            .aligned(250_000);
        let t = l.wait_next();
        assert_eq!(t.deadline_ns, 11 * MS + 250_000);
        clock.advance_ns(10);
        l.finish(&t);
        assert_eq!(l.wait_next().deadline_ns, 12 * MS + 250_000);
        // Started just before its phase: the first deadline is the phase within this period.
        let clock = VirtualClock::new(10 * MS + 200_000);
        let mut l = PeriodicLoop::new("b", clock, MS, OverrunPolicy::SkipMissed)
            .unwrap()
            .aligned(250_000);
        assert_eq!(l.wait_next().deadline_ns, 10 * MS + 250_000);
    }

    #[test]
    fn a_device_paced_cycle_is_late_from_its_release_and_counts_what_it_missed() {
        let clock = VirtualClock::new(0);
        let mut l = PeriodicLoop::new("arm", clock.clone(), MS, OverrunPolicy::SkipMissed).unwrap();
        // Released at 1 ms, woken 30 us later, computed 200 us.
        clock.advance_to_ns(MS + 30_000);
        let t = l.woken(MS, MS + 30_000);
        assert_eq!((t.deadline_ns, t.wake_ns), (MS, MS + 30_000));
        clock.advance_ns(200_000);
        l.finish_woken(&t);
        assert_eq!(l.stats().overruns, 0);
        // The next release at 2 ms, but this cycle ends at 3.5 ms: an overrun ...
        clock.advance_to_ns(2 * MS);
        let t = l.woken(2 * MS, 2 * MS);
        clock.advance_to_ns(3 * MS + MS / 2);
        l.finish_woken(&t);
        assert_eq!(l.stats().overruns, 1);
        // ... and the device's next state it sees is the one of 4 ms: 3 ms was missed.
        let t = l.woken(4 * MS, 4 * MS);
        l.finish_woken(&t);
        assert_eq!(l.stats().missed_periods, 1);
        assert_eq!(l.stats().cycles, 3);
        assert_eq!(l.stats().wakeup.distribution().max, 30_000);
        assert_eq!(l.stats().period.distribution().max, 2 * MS);
    }

    #[test]
    fn bad_rates_are_errors_naming_the_loop() {
        let e = period_from_rate("arm", 0.0).unwrap_err();
        assert!(e.to_string().contains("arm") && e.to_string().contains("0 Hz"), "{e}");
        assert!(period_from_rate("x", f64::NAN).is_err());
        assert!(period_from_rate("x", -5.0).is_err());
        assert_eq!(period_from_rate("x", 1000.0), Ok(MS));
        let e = PeriodicLoop::new("base", VirtualClock::new(0), 0, OverrunPolicy::SkipMissed).unwrap_err();
        assert!(e.to_string().contains("base"));
    }
}
