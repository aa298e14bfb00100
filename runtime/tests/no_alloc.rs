//! The runtime's per-cycle path allocates nothing: a counting global allocator watches
//! 10,000 cycles of a periodic loop that reads and writes latest-value topics, receives from a
//! queue, notifies and waits on an event and publishes its statistics summary, after set-up,
//! on both buses (iceoryx2 and the lockstep's in-memory one). Sending on a queue is outside the
//! count on iceoryx2, whose publisher allocates a reference count per sample (0.10): a hard
//! loop receives from queues and never sends on one. The in-memory bus is counted sending too.

use moca_runtime::clock::VirtualClock;
use moca_runtime::memory::MemoryBus;
use moca_runtime::msg::{DemoCommand, DemoState, LoopStatsMsg};
use moca_runtime::periodic::{OverrunPolicy, PeriodicLoop};
use moca_runtime::port::{
    Bus, EventTopic, LatestRead, LatestTopic, LatestWrite, Notify, QueueReceive, QueueSend, QueueTopic, Wait,
};
use moca_runtime::topic::Context;
use moca_testkit::{allocations_in, CountingAllocator};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

const STATE: LatestTopic<DemoState> = LatestTopic::stale_after_ms("demo", "state", 2);
const COMMAND: LatestTopic<DemoCommand> = LatestTopic::stale_after_ms("demo", "command", 2);
const STATS: LatestTopic<LoopStatsMsg> = LatestTopic::stale_after_ms("demo", "loop_stats", 3000);
const EVENTS: QueueTopic<DemoCommand> = QueueTopic::new("demo", "events");
const READY: EventTopic = EventTopic::new("demo", "ready");

fn ten_thousand_cycles(bus: &impl Bus, count_sends: bool) {
    let mut state_w = bus.writer(&STATE).unwrap();
    let mut state_r = bus.reader(&STATE).unwrap();
    let mut cmd_w = bus.writer(&COMMAND).unwrap();
    let mut cmd_r = bus.reader(&COMMAND).unwrap();
    let mut stats_w = bus.writer(&STATS).unwrap();
    let mut events_tx = bus.sender(&EVENTS).unwrap();
    let mut events_rx = bus.receiver(&EVENTS).unwrap();
    let mut notifier = bus.notifier(&READY).unwrap();
    let mut listener = bus.listener(&READY).unwrap();
    // Set-up: iceoryx2 connects a notifier to its listeners on its first notification.
    notifier.notify().unwrap();
    listener.wait(0).unwrap();
    let clock = VirtualClock::new(1_000_000_000);
    let mut lp = PeriodicLoop::new("demo", clock.clone(), 1_000_000, OverrunPolicy::SkipMissed).unwrap();
    let mut msg = DemoState::default();
    let mut cmd = DemoCommand::default();

    let (mut fresh, mut received, mut woken) = (0u64, 0u64, 0u64);
    let mut allocations = 0;
    for k in 0..10_000u64 {
        let send = |tx: &mut _, cmd: &mut DemoCommand, now| QueueSend::send(tx, now, cmd).unwrap();
        if !count_sends && k % 10 == 0 {
            send(&mut events_tx, &mut cmd, k);
        }
        allocations += allocations_in(|| {
            let tick = lp.wait_next();
            msg.values[0] = k as f64;
            state_w.publish(tick.wake_ns, &mut msg);
            if state_r.read(tick.wake_ns).fresh().is_some() {
                fresh += 1;
            }
            cmd.setpoint = 0.1;
            cmd_w.publish(tick.wake_ns, &mut cmd);
            let _ = cmd_r.read(tick.wake_ns);
            let _ = cmd_r.read_new();
            if k % 10 == 0 {
                if count_sends {
                    send(&mut events_tx, &mut cmd, tick.wake_ns);
                }
                notifier.notify().unwrap();
            }
            while events_rx.receive().unwrap().is_some() {
                received += 1;
            }
            woken += u64::from(listener.wait(0).unwrap());
            clock.advance_ns(10_000 + (k % 7) * 1_000);
            lp.finish(&tick);
            if tick.stats_due {
                let mut s = lp.stats().to_msg();
                stats_w.publish(tick.wake_ns, &mut s);
            }
        });
    }

    assert_eq!(allocations, 0, "allocations on the per-cycle path");
    assert_eq!((fresh, received, woken), (10_000, 1_000, 1_000));
    assert_eq!(lp.stats().cycles, 10_000);
    assert_eq!(stats_w.seq(), 10);
}

#[test]
fn ten_thousand_cycles_allocate_nothing_on_iceoryx2() {
    ten_thousand_cycles(
        &Context::new(&format!("na{}", std::process::id()), "demo").unwrap(),
        false,
    );
}

#[test]
fn ten_thousand_cycles_allocate_nothing_in_memory() {
    ten_thousand_cycles(&MemoryBus::new("na").unwrap().context("demo").unwrap(), true);
}

#[test]
fn the_counter_sees_an_allocation() {
    let n = allocations_in(|| {
        let v: Vec<u64> = std::hint::black_box(Vec::with_capacity(4));
        drop(v);
    });
    assert_eq!(n, 1);
}
