//! The runtime's per-cycle path allocates nothing: a counting global allocator watches
//! 10,000 cycles of a periodic loop that reads and writes latest-value topics and publishes
//! its statistics summary, after set-up.

use moca_runtime::clock::VirtualClock;
use moca_runtime::msg::{ArmState, BaseCommand, LoopStatsMsg};
use moca_runtime::periodic::{OverrunPolicy, PeriodicLoop};
use moca_runtime::topic::Context;
use moca_testkit::{allocations_in, CountingAllocator};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn ten_thousand_cycles_allocate_nothing() {
    let instance = format!("na{}", std::process::id());
    let ctx = Context::new(&instance, "arm").unwrap();
    let mut state_w = ctx.latest_writer::<ArmState>("arm", "state").unwrap();
    let mut state_r = ctx.latest_reader::<ArmState>("arm", "state", 2_000_000).unwrap();
    let mut cmd_w = ctx.latest_writer::<BaseCommand>("base", "command").unwrap();
    let mut cmd_r = ctx.latest_reader::<BaseCommand>("base", "command", 2_000_000).unwrap();
    let mut stats_w = ctx.latest_writer::<LoopStatsMsg>("arm", "loop_stats").unwrap();
    let clock = VirtualClock::new(1_000_000_000);
    let mut lp = PeriodicLoop::new("arm", clock.clone(), 1_000_000, OverrunPolicy::SkipMissed).unwrap();
    let mut msg = ArmState::default();
    let mut cmd = BaseCommand::default();

    let mut fresh = 0u64;
    let allocations = allocations_in(|| {
        for k in 0..10_000u64 {
            let tick = lp.wait_next();
            msg.q[0] = k as f64;
            state_w.publish(tick.wake_ns, &mut msg);
            if state_r.read(tick.wake_ns).fresh().is_some() {
                fresh += 1;
            }
            cmd.twist[0] = 0.1;
            cmd_w.publish(tick.wake_ns, &mut cmd);
            let _ = cmd_r.read(tick.wake_ns);
            clock.advance_ns(10_000 + (k % 7) * 1_000);
            lp.finish(&tick);
            if tick.stats_due {
                let mut s = lp.stats().to_msg();
                stats_w.publish(tick.wake_ns, &mut s);
            }
        }
    });

    assert_eq!(allocations, 0, "allocations on the per-cycle path");
    assert_eq!(fresh, 10_000);
    assert_eq!(lp.stats().cycles, 10_000);
    assert_eq!(stats_w.seq(), 10);
}

#[test]
fn the_counter_sees_an_allocation() {
    let n = allocations_in(|| {
        let v: Vec<u64> = std::hint::black_box(Vec::with_capacity(4));
        drop(v);
    });
    assert_eq!(n, 1);
}
