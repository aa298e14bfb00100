//! The port rules, on both buses: every test runs once on iceoryx2 shared memory and once on
//! the in-memory bus of the lockstep, so the in-memory bus is held to what iceoryx2 does (one
//! writer per latest-value topic, sequence numbers that go on across writers, a type per
//! topic, queues that deliver in order with a history and count what a slow receiver lost).

use moca_runtime::memory::MemoryBus;
use moca_runtime::msg::{DemoCommand, DemoState};
use moca_runtime::port::{
    Bus, EventTopic, Input, LatestRead, LatestTopic, LatestWrite, Notify, QueueReceive, QueueSend, QueueTopic, Wait,
    QUEUE_DEPTH,
};
use moca_runtime::topic::{source_id, Context};

/// Opens the contexts of one instance on one bus.
trait Harness {
    type B: Bus;
    fn node(&self, process: &str) -> Self::B;
    /// A wait's timeout that is short on a real bus.
    fn short_wait_ns(&self) -> u64 {
        1_000_000
    }
}

struct Shm(String);

impl Shm {
    fn new(tag: &str) -> Self {
        Shm(format!(
            "tp{tag}{}x{}",
            std::process::id(),
            moca_runtime::clock::monotonic_now_ns() % 1_000_000
        ))
    }
}

impl Harness for Shm {
    type B = Context;
    fn node(&self, process: &str) -> Context {
        Context::new(&self.0, process).unwrap()
    }
}

struct Mem(MemoryBus);

impl Mem {
    fn new(_tag: &str) -> Self {
        Mem(MemoryBus::new("lockstep").unwrap())
    }
}

impl Harness for Mem {
    type B = moca_runtime::memory::MemoryContext;
    fn node(&self, process: &str) -> Self::B {
        self.0.context(process).unwrap()
    }
}

const STATE: LatestTopic<DemoState> = LatestTopic::stale_after_ms("demo", "state", 2);
const COMMANDS: QueueTopic<DemoState> = QueueTopic::new("demo", "commands");
const READY: EventTopic = EventTopic::new("demo", "ready");

fn latest_round_trip_with_age_and_staleness(h: &impl Harness) {
    let writer_node = h.node("writer");
    let reader_node = h.node("reader");
    let mut r = reader_node.reader(&STATE).unwrap();
    assert_eq!(r.read(0), Input::NeverWritten);
    assert!(r.read_new().is_none());
    let mut w = writer_node.writer(&STATE).unwrap();
    let mut m = DemoState::default();
    m.values[3] = -1.5;
    w.publish(1_000_000, &mut m);
    assert_eq!(w.seq(), 1);
    let s = *r.read(1_500_000).fresh().unwrap();
    assert_eq!(s.msg.values[3], -1.5);
    assert_eq!(s.msg.header.seq, 1);
    assert_eq!(s.msg.header.source, source_id("writer"));
    assert_eq!(s.age_ns, 500_000);
    assert!(s.is_new);
    let again = *r.read(1_600_000).sample().unwrap();
    assert!(!again.is_new);
    assert!(r.read_new().is_none(), "read already");
    assert!(matches!(r.read(3_100_000), Input::Stale(_)), "older than 2 ms");
    m.values[3] = 2.0;
    w.publish(4_000_000, &mut m);
    assert_eq!(r.read_new().map(|m| (m.values[3], m.header.seq)), Some((2.0, 2)));
    assert!(r.read_new().is_none());
}

fn one_writer_and_the_sequence_goes_on(h: &impl Harness) {
    let a = h.node("a");
    let b = h.node("b");
    let mut r = b.reader(&STATE).unwrap();
    {
        let mut w = a.writer(&STATE).unwrap();
        let mut m = DemoState::default();
        w.publish(1, &mut m);
        w.publish(2, &mut m);
        let e = b.writer(&STATE).err().expect("a second writer");
        assert!(e.to_string().contains("demo/state"), "{e}");
        assert!(e.to_string().contains("one writer"), "{e}");
    }
    let mut w = b.writer(&STATE).unwrap();
    let mut m = DemoState::default();
    w.publish(3, &mut m);
    assert_eq!(r.read(3).sample().unwrap().msg.header.seq, 3);
}

fn another_type_is_refused(h: &impl Harness) {
    let n = h.node("p");
    let _w = n.writer(&STATE).unwrap();
    const SAME_NAME: LatestTopic<DemoCommand> = LatestTopic::stale_after_ms("demo", "state", 2);
    let e = n.reader(&SAME_NAME).err().expect("a reader of another type");
    assert!(e.to_string().contains("demo/state"), "{e}");
}

fn a_queue_delivers_in_order_keeps_a_history_and_counts_losses(h: &impl Harness) {
    let n = h.node("p");
    let mut tx = n.sender(&COMMANDS).unwrap();
    let mut rx = n.receiver(&COMMANDS).unwrap();
    let mut m = DemoState::default();
    for i in 0..3 {
        m.values[0] = f64::from(i);
        assert_eq!(tx.send(10 + i as u64, &mut m).unwrap(), 1);
    }
    for i in 0..3 {
        let got = rx.receive().unwrap().unwrap();
        assert_eq!(
            (got.values[0], got.header.seq, got.header.stamp_ns),
            (f64::from(i), i as u64 + 1, 10 + i as u64)
        );
    }
    assert!(rx.receive().unwrap().is_none());
    // A receiver that joins now gets the history (iceoryx2 delivers it with the sender's next
    // message), then what follows.
    let mut late = h.node("late").receiver(&COMMANDS).unwrap();
    m.values[0] = 3.0;
    assert_eq!(tx.send(13, &mut m).unwrap(), 2);
    let mut history = Vec::new();
    while let Some(m) = late.receive().unwrap() {
        history.push(m.values[0]);
    }
    assert_eq!(history, [0.0, 1.0, 2.0, 3.0]);
    assert_eq!(rx.receive().unwrap().map(|m| m.values[0]), Some(3.0));
    // Four more than the buffer holds: the oldest four are lost, and counted.
    for i in 0..(QUEUE_DEPTH as u32 + 4) {
        m.values[0] = f64::from(100 + i);
        tx.send(0, &mut m).unwrap();
    }
    let mut got = Vec::new();
    while let Some(m) = rx.receive().unwrap() {
        got.push(m.values[0]);
    }
    assert_eq!(got.len(), QUEUE_DEPTH);
    assert_eq!(rx.lost(), 4);
    assert_eq!(got[0], 104.0);
    assert_eq!(*got.last().unwrap(), f64::from(100 + QUEUE_DEPTH as u32 + 3));
}

fn an_event_wakes_a_listener_once(h: &impl Harness) {
    let n = h.node("p");
    let mut listener = n.listener(&READY).unwrap();
    let mut notifier = n.notifier(&READY).unwrap();
    assert!(!listener.wait(h.short_wait_ns()).unwrap(), "nothing pending");
    notifier.notify().unwrap();
    notifier.notify().unwrap();
    assert!(listener.wait(100 * h.short_wait_ns()).unwrap());
    assert!(
        !listener.wait(h.short_wait_ns()).unwrap(),
        "both wake-ups were taken by the first wait"
    );
}

fn bad_names_are_errors_naming_the_segment(h: &impl Harness) {
    let n = h.node("p");
    const BAD: LatestTopic<DemoState> = LatestTopic::stale_after_ms("demo", "st/ate", 2);
    let e = n.reader(&BAD).err().unwrap().to_string();
    assert!(e.contains("st/ate") && e.contains("name"), "{e}");
}

macro_rules! on_both_buses {
    ($($test:ident),* $(,)?) => {
        mod shm {
            $(#[test] fn $test() { super::$test(&super::Shm::new(stringify!($test))); })*
        }
        mod memory {
            $(#[test] fn $test() { super::$test(&super::Mem::new(stringify!($test))); })*
        }
    };
}

on_both_buses!(
    latest_round_trip_with_age_and_staleness,
    one_writer_and_the_sequence_goes_on,
    another_type_is_refused,
    a_queue_delivers_in_order_keeps_a_history_and_counts_losses,
    an_event_wakes_a_listener_once,
    bad_names_are_errors_naming_the_segment,
);

#[test]
fn a_bad_instance_or_process_is_named() {
    let e = Context::new("", "p").unwrap_err().to_string();
    assert!(e.contains("instance"), "{e}");
    let e = MemoryBus::new("a b").unwrap_err().to_string();
    assert!(e.contains("instance"), "{e}");
    let e = MemoryBus::new("x").unwrap().context("").unwrap_err().to_string();
    assert!(e.contains("process"), "{e}");
}
