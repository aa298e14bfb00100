//! Running one periodic task as a process's loop: a dedicated thread with its real-time
//! settings, the topics the task opens, the loop on absolute deadlines, and the loop's
//! statistics published once a second on `<instance>/moca/<process>/loop_stats`.
//!
//! The step runs on the loop thread and must not log, allocate or block; what the rest of the
//! process needs to know it shares through atomics (see the demo processes).

use crate::clock::{Clock, MonotonicClock};
use crate::msg::LoopStatsMsg;
use crate::periodic::{period_from_rate, LoopError, OverrunPolicy, PeriodicLoop, Tick};
use crate::port::{Bus, Input, LatestTopic, LatestWrite};
use crate::rt::{self, RtError, RtReport, RtSettings};
use crate::signals;
use crate::topic::{Context, TopicError};
use std::ops::ControlFlow;
use std::thread::JoinHandle;

/// Name of the statistics topic every loop publishes, in its process's domain.
pub const LOOP_STATS_TOPIC: &str = "loop_stats";

/// A loop's statistics older than this (three of their periods) are stale: the loop stopped.
pub const LOOP_STATS_STALE_NS: u64 = 3_000_000_000;

/// The statistics topic of the loop of `process`: `<process>/loop_stats`.
pub fn loop_stats_topic(process: &str) -> LatestTopic<LoopStatsMsg> {
    LatestTopic::named(process, LOOP_STATS_TOPIC, LOOP_STATS_STALE_NS)
}

/// How a loop runs.
#[derive(Debug, Clone)]
pub struct LoopSpec {
    /// Instance the topics live in.
    pub instance: String,
    /// Process name: the iceoryx2 node name and the statistics topic's domain.
    pub process: String,
    /// Rate in Hz.
    pub rate_hz: f64,
    /// Real-time settings of the loop thread.
    pub rt: RtSettings,
    /// What to do on an overrun.
    pub overrun: OverrunPolicy,
    /// Stop after this many cycles (None: until a stop is requested or the step breaks).
    pub max_cycles: Option<u64>,
    /// Deadlines on the monotonic clock's grid of the period at this offset (ns), so loops
    /// of one rate in different processes keep their order within a period; `None`: the
    /// first deadline is one period after the start. A device-paced loop has none.
    pub phase_ns: Option<u64>,
}

/// A loop that could not start.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// Bad rate.
    #[error(transparent)]
    Loop(#[from] LoopError),
    /// Bad real-time settings.
    #[error(transparent)]
    Rt(#[from] RtError),
    /// A topic could not be opened.
    #[error(transparent)]
    Topic(#[from] TopicError),
    /// The task's own set-up failed.
    #[error("set-up of `{process}` failed: {reason}")]
    Setup {
        /// Process.
        process: String,
        /// Why.
        reason: String,
    },
    /// The loop thread could not be spawned or panicked.
    #[error("loop thread of `{process}`: {reason}")]
    Thread {
        /// Process.
        process: String,
        /// Why.
        reason: String,
    },
}

/// How a loop ended.
#[derive(Debug)]
pub struct LoopOutcome<B> {
    /// Final statistics.
    pub stats: LoopStatsMsg,
    /// What the real-time set-up did.
    pub rt: RtReport,
    /// What the step returned when it broke the loop, or else what the loop's `on_stop` made of
    /// its state when a stop signal or the cycle count ended it.
    pub result: Option<B>,
}

/// A running loop.
pub struct LoopHandle<B> {
    handle: JoinHandle<Result<LoopOutcome<B>, ProcessError>>,
    process: String,
}

impl<B> LoopHandle<B> {
    /// True once the loop thread has ended.
    pub fn is_finished(&self) -> bool {
        self.handle.is_finished()
    }

    /// Waits for the loop to end.
    pub fn join(self) -> Result<LoopOutcome<B>, ProcessError> {
        self.handle.join().map_err(|_| ProcessError::Thread {
            process: self.process.clone(),
            reason: "the loop thread panicked".into(),
        })?
    }
}

/// What a device-paced loop's wait found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeviceWait<B> {
    /// The device's next data, released at this time (its stamp, ns): a cycle starts.
    Released(u64),
    /// Nothing within the device's timeout: the loop checks for a stop and waits again.
    TimedOut,
    /// The device failed: the loop ends with this.
    Break(B),
}

/// What paces a loop's cycles.
enum Pace<W> {
    /// The clock: absolute deadlines at the spec's rate and phase.
    Clock,
    /// The device: `W` blocks until the device's next data.
    Device(W),
}

/// Starts `step` at `spec.rate_hz` on its own thread. `setup` runs on that thread after the
/// real-time set-up and before the first deadline: it opens topics and preallocates. When a
/// stop signal or the cycle count ends the loop (not a break of the step), `on_stop` makes the
/// outcome's result from the state, on the loop thread, after the last step: what the state
/// counted is not lost with it.
pub fn spawn_loop<S, B, Setup, Step, OnStop>(
    spec: LoopSpec,
    setup: Setup,
    step: Step,
    on_stop: OnStop,
) -> Result<LoopHandle<B>, ProcessError>
where
    S: 'static,
    B: Send + 'static,
    Setup: FnOnce(&Context) -> Result<S, String> + Send + 'static,
    Step: FnMut(&mut S, &Tick) -> ControlFlow<B> + Send + 'static,
    OnStop: FnOnce(&mut S) -> Option<B> + Send + 'static,
{
    spawn(spec, setup, Pace::<fn(&mut S) -> DeviceWait<B>>::Clock, step, on_stop)
}

/// [`spawn_loop`] for a loop paced by its device: each cycle starts when `wait` returns the
/// release time of the device's next data (it blocks for it, with a timeout of its own so that
/// a stop is seen). The cycle's deadline is the release: the loop records the wake-up latency
/// from it, and an overrun when a cycle ends after the next release was due (`spec.phase_ns`
/// does not apply).
pub fn spawn_device_loop<S, B, Setup, DeviceWaitFn, Step, OnStop>(
    spec: LoopSpec,
    setup: Setup,
    wait: DeviceWaitFn,
    step: Step,
    on_stop: OnStop,
) -> Result<LoopHandle<B>, ProcessError>
where
    S: 'static,
    B: Send + 'static,
    Setup: FnOnce(&Context) -> Result<S, String> + Send + 'static,
    DeviceWaitFn: FnMut(&mut S) -> DeviceWait<B> + Send + 'static,
    Step: FnMut(&mut S, &Tick) -> ControlFlow<B> + Send + 'static,
    OnStop: FnOnce(&mut S) -> Option<B> + Send + 'static,
{
    spawn(spec, setup, Pace::Device(wait), step, on_stop)
}

fn spawn<S, B, Setup, DeviceWaitFn, Step, OnStop>(
    spec: LoopSpec,
    setup: Setup,
    mut pace: Pace<DeviceWaitFn>,
    mut step: Step,
    on_stop: OnStop,
) -> Result<LoopHandle<B>, ProcessError>
where
    S: 'static,
    B: Send + 'static,
    Setup: FnOnce(&Context) -> Result<S, String> + Send + 'static,
    DeviceWaitFn: FnMut(&mut S) -> DeviceWait<B> + Send + 'static,
    Step: FnMut(&mut S, &Tick) -> ControlFlow<B> + Send + 'static,
    OnStop: FnOnce(&mut S) -> Option<B> + Send + 'static,
{
    let period_ns = period_from_rate(&spec.process, spec.rate_hz)?;
    spec.rt.validate(&format!("{}.rt", spec.process))?;
    let process = spec.process.clone();
    let handle = std::thread::Builder::new()
        .name(spec.process.clone())
        .spawn(move || -> Result<LoopOutcome<B>, ProcessError> {
            let report = rt::apply(&spec.rt);
            report.log(&spec.process);
            // A hard loop keeps the CPUs out of deep idle states while it runs, as cyclictest
            // does: waking a vCPU or a core from them costs up to milliseconds.
            let _idle_guard = spec
                .rt
                .priority
                .is_some()
                .then(|| match rt::CpuDmaLatency::hold_zero() {
                    Ok(g) => {
                        tracing::info!(thread = %spec.process, "holding /dev/cpu_dma_latency at 0 us");
                        Some(g)
                    }
                    Err(e) => {
                        tracing::warn!(thread = %spec.process, "deep idle states stay allowed: {e}");
                        None
                    }
                });
            let ctx = Context::new(&spec.instance, &spec.process)?;
            let mut stats_writer = ctx.writer(&loop_stats_topic(&spec.process))?;
            let mut state = setup(&ctx).map_err(|reason| ProcessError::Setup {
                process: spec.process.clone(),
                reason,
            })?;
            let mut lp = PeriodicLoop::new(&spec.process, MonotonicClock, period_ns, spec.overrun)?;
            if let (Pace::Clock, Some(phase)) = (&pace, spec.phase_ns) {
                lp = lp.aligned(phase);
            }
            lp.stats_mut()
                .set_placement(report.effective_priority, report.effective_cpu);
            let mut result = None;
            loop {
                let tick = match &mut pace {
                    Pace::Clock => lp.wait_next(),
                    Pace::Device(wait) => match wait(&mut state) {
                        DeviceWait::Released(release_ns) => lp.woken(release_ns, lp.clock().now_ns()),
                        DeviceWait::TimedOut if signals::stop_requested() => break,
                        DeviceWait::TimedOut => continue,
                        DeviceWait::Break(b) => {
                            result = Some(b);
                            break;
                        }
                    },
                };
                if signals::stop_requested() {
                    break;
                }
                let flow = step(&mut state, &tick);
                match pace {
                    Pace::Clock => lp.finish(&tick),
                    Pace::Device(_) => lp.finish_woken(&tick),
                }
                if tick.stats_due {
                    let mut msg = lp.stats().to_msg();
                    stats_writer.publish(tick.wake_ns, &mut msg);
                }
                if let ControlFlow::Break(b) = flow {
                    result = Some(b);
                    break;
                }
                if spec.max_cycles.is_some_and(|n| lp.stats().cycles >= n) {
                    break;
                }
            }
            if result.is_none() {
                result = on_stop(&mut state);
            }
            let mut stats = lp.stats().to_msg();
            stats_writer.publish(lp.clock().now_ns(), &mut stats);
            Ok(LoopOutcome {
                stats,
                rt: report,
                result,
            })
        })
        .map_err(|e| ProcessError::Thread {
            process: process.clone(),
            reason: e.to_string(),
        })?;
    Ok(LoopHandle { handle, process })
}

/// Freshness of one input, as the loop last saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Freshness {
    /// Nothing received yet.
    NeverWritten = 0,
    /// Within the staleness limit.
    Fresh = 1,
    /// Older than the staleness limit.
    Stale = 2,
}

/// A transition of an input's freshness, as reported by [`InputMonitor::poll`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Transition {
    /// The new freshness.
    pub to: Freshness,
    /// Loop time at which the loop noticed (ns).
    pub noticed_ns: u64,
    /// Stamp of the newest sample then (ns; 0 if none).
    pub last_stamp_ns: u64,
    /// Sequence number of the newest sample then.
    pub last_seq: u64,
}

/// Carries an input's freshness transitions from a loop thread to the thread that reports
/// them: the loop calls [`InputMonitor::observe`] (a few relaxed atomic stores on a change,
/// one load otherwise), the reporting thread polls. No lock, no allocation.
#[derive(Debug, Default)]
pub struct InputMonitor {
    generation: std::sync::atomic::AtomicU64,
    to: std::sync::atomic::AtomicU32,
    noticed_ns: std::sync::atomic::AtomicU64,
    last_stamp_ns: std::sync::atomic::AtomicU64,
    last_seq: std::sync::atomic::AtomicU64,
}

impl InputMonitor {
    /// Records the freshness seen at `now_ns` (loop side); stores only on a change.
    pub fn observe<T: crate::msg::Message>(&self, input: &Input<T>, now_ns: u64) {
        use std::sync::atomic::Ordering::{Acquire, Relaxed, Release};
        let (to, stamp, seq) = match input {
            Input::NeverWritten => (Freshness::NeverWritten, 0, 0),
            Input::Fresh(s) => (Freshness::Fresh, s.msg.header().stamp_ns, s.msg.header().seq),
            Input::Stale(s) => (Freshness::Stale, s.msg.header().stamp_ns, s.msg.header().seq),
        };
        if self.to.load(Relaxed) == to as u32 {
            return;
        }
        // Odd generation: a writer is mid-update (a seqlock; the only writer is the loop).
        let g = self.generation.load(Acquire);
        self.generation.store(g + 1, Release);
        self.noticed_ns.store(now_ns, Relaxed);
        self.last_stamp_ns.store(stamp, Relaxed);
        self.last_seq.store(seq, Relaxed);
        self.to.store(to as u32, Relaxed);
        self.generation.store(g + 2, Release);
    }

    /// The latest transition if one happened since generation `*seen` (reporting side).
    pub fn poll(&self, seen: &mut u64) -> Option<Transition> {
        use std::sync::atomic::Ordering::{Acquire, Relaxed};
        loop {
            let g = self.generation.load(Acquire);
            if g == *seen {
                return None;
            }
            if g % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let t = Transition {
                to: match self.to.load(Relaxed) {
                    1 => Freshness::Fresh,
                    2 => Freshness::Stale,
                    _ => Freshness::NeverWritten,
                },
                noticed_ns: self.noticed_ns.load(Relaxed),
                last_stamp_ns: self.last_stamp_ns.load(Relaxed),
                last_seq: self.last_seq.load(Relaxed),
            };
            std::sync::atomic::fence(Acquire);
            if self.generation.load(Relaxed) == g {
                *seen = g;
                return Some(t);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::DemoState;
    use crate::port::Sample;

    fn spec(tag: &str, max_cycles: u64) -> LoopSpec {
        LoopSpec {
            instance: format!("tloop{tag}{}", std::process::id()),
            process: format!("loop-{tag}"),
            rate_hz: 1000.0,
            rt: RtSettings::default(),
            overrun: Default::default(),
            max_cycles: Some(max_cycles),
            phase_ns: None,
        }
    }

    /// A loop ended by its cycle count hands its state to `on_stop`: what the steps counted
    /// comes back in the outcome.
    #[test]
    fn a_stopped_loop_returns_what_on_stop_makes_of_its_state() {
        let outcome = spawn_loop(
            spec("stop", 20),
            |_| Ok(0u64),
            |steps: &mut u64, _| {
                *steps += 1;
                ControlFlow::<u64>::Continue(())
            },
            |steps| Some(*steps),
        )
        .unwrap()
        .join()
        .unwrap();
        assert_eq!(outcome.result, Some(20));
        assert_eq!(outcome.stats.cycles, 20);
    }

    /// A step's break wins: `on_stop` is not asked.
    #[test]
    fn a_broken_loop_returns_the_break_not_on_stop() {
        let outcome = spawn_loop(
            spec("break", 20),
            |_| Ok(0u64),
            |steps: &mut u64, _| {
                *steps += 1;
                if *steps == 3 {
                    ControlFlow::Break(100 + *steps)
                } else {
                    ControlFlow::Continue(())
                }
            },
            |_| panic!("on_stop called after a break"),
        )
        .unwrap()
        .join()
        .unwrap();
        assert_eq!(outcome.result, Some(103));
    }

    /// A device-paced loop runs a cycle per release its device reports, not per period of
    /// the clock, and sleeps through the device's timeouts.
    #[test]
    fn a_device_paced_loop_runs_once_per_release() {
        let outcome = spawn_device_loop(
            spec("device", 10),
            |_| Ok((0u64, 0u64)),
            |(waits, _): &mut (u64, u64)| {
                // Every other wait times out; a release is 2 ms apart and 100 us old.
                *waits += 1;
                std::thread::sleep(std::time::Duration::from_millis(1));
                let now = crate::clock::monotonic_now_ns();
                if waits.is_multiple_of(2) {
                    DeviceWait::Released(now - 100_000)
                } else {
                    DeviceWait::TimedOut
                }
            },
            |(_, steps): &mut (u64, u64), _| {
                *steps += 1;
                ControlFlow::<(u64, u64)>::Continue(())
            },
            |s| Some(*s),
        )
        .unwrap()
        .join()
        .unwrap();
        let (waits, steps) = outcome.result.unwrap();
        assert_eq!((waits, steps), (20, 10));
        assert_eq!(outcome.stats.cycles, 10);
        assert!(outcome.stats.wakeup.min >= 100_000, "{:?}", outcome.stats.wakeup);
        assert!(outcome.stats.period.min >= 2_000_000, "{:?}", outcome.stats.period);
    }

    #[test]
    fn monitor_reports_each_change_once() {
        let m = InputMonitor::default();
        let mut seen = 0;
        assert_eq!(m.poll(&mut seen), None);
        let mut msg = DemoState::default();
        msg.header.seq = 7;
        msg.header.stamp_ns = 100;
        let fresh = Input::Fresh(Sample {
            msg,
            age_ns: 1,
            is_new: true,
        });
        m.observe(&fresh, 101);
        m.observe(&fresh, 102);
        let t = m.poll(&mut seen).unwrap();
        assert_eq!(
            (t.to, t.noticed_ns, t.last_seq, t.last_stamp_ns),
            (Freshness::Fresh, 101, 7, 100)
        );
        assert_eq!(m.poll(&mut seen), None);
        m.observe(
            &Input::Stale(Sample {
                msg,
                age_ns: 500,
                is_new: false,
            }),
            600,
        );
        let t = m.poll(&mut seen).unwrap();
        assert_eq!((t.to, t.noticed_ns), (Freshness::Stale, 600));
    }
}
