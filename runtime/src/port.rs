//! Typed topics and the ports that carry them, whatever the transport.
//!
//! A topic is declared once, as a constant: its domain and name, its message type, its
//! pattern and, for a latest-value topic, the age past which a sample is stale.
//!
//! - [`LatestTopic`]: state read at high rate, where only the newest sample matters. One
//!   writer, many readers; a reader gets the sample, its age and whether it is fresh.
//! - [`QueueTopic`]: messages where each one counts (a trajectory, a hand command, an event).
//!   Every receiver gets every message in order, up to [`QUEUE_DEPTH`] behind the sender; a
//!   receiver that falls further behind loses the oldest and counts them.
//! - [`EventTopic`]: a wake-up without data (a new state is ready).
//!
//! A [`Bus`] opens the ports of a topic. Two buses implement it: iceoryx2 shared memory
//! between processes ([`crate::topic::Context`]) and an in-memory bus on one thread
//! ([`crate::memory::MemoryContext`]), on which the lockstep executor runs every node of the
//! graph. Code written against the port traits runs unchanged on both.

use crate::msg::Message;
use std::borrow::Cow;
use std::marker::PhantomData;

/// Messages a queued topic buffers per receiver (and replays to a receiver that joins late).
pub const QUEUE_DEPTH: usize = 16;

/// A topic's domain and name: `'static` for a topic declared as a constant, owned for one
/// named at run time (a loop's statistics, in its process's domain).
type Segment = Cow<'static, str>;

/// A latest-value topic of messages `T`.
pub struct LatestTopic<T> {
    domain: Segment,
    name: Segment,
    stale_ns: u64,
    _message: PhantomData<fn() -> T>,
}

/// A queued topic of messages `T`.
pub struct QueueTopic<T> {
    domain: Segment,
    name: Segment,
    _message: PhantomData<fn() -> T>,
}

/// An event topic: wake-ups without data.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EventTopic {
    domain: Segment,
    name: Segment,
}

// Manual impls: a topic is `Clone` and `Debug` whatever its message type is.
impl<T> Clone for LatestTopic<T> {
    fn clone(&self) -> Self {
        Self {
            domain: self.domain.clone(),
            name: self.name.clone(),
            stale_ns: self.stale_ns,
            _message: PhantomData,
        }
    }
}

impl<T> Clone for QueueTopic<T> {
    fn clone(&self) -> Self {
        Self {
            domain: self.domain.clone(),
            name: self.name.clone(),
            _message: PhantomData,
        }
    }
}

impl<T> std::fmt::Debug for LatestTopic<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "LatestTopic({}/{}, stale after {} ns)",
            self.domain, self.name, self.stale_ns
        )
    }
}

impl<T> std::fmt::Debug for QueueTopic<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "QueueTopic({}/{})", self.domain, self.name)
    }
}

/// Every latest-value topic declares the age past which its samples are stale: a reader
/// always learns whether what it read can still be used.
impl<T: Message> LatestTopic<T> {
    /// The topic `<domain>/<name>` named at run time, its samples stale once older than
    /// `stale_ns`.
    pub fn named(domain: impl Into<String>, name: impl Into<String>, stale_ns: u64) -> Self {
        Self {
            domain: Cow::Owned(domain.into()),
            name: Cow::Owned(name.into()),
            stale_ns,
            _message: PhantomData,
        }
    }

    /// The topic `<domain>/<name>`, its samples stale once older than `ms` milliseconds.
    pub const fn stale_after_ms(domain: &'static str, name: &'static str, ms: u64) -> Self {
        Self {
            domain: Cow::Borrowed(domain),
            name: Cow::Borrowed(name),
            stale_ns: ms * 1_000_000,
            _message: PhantomData,
        }
    }

    /// The same topic, its samples stale once older than `ns` (a limit given at run time).
    pub fn with_stale_ns(self, ns: u64) -> Self {
        Self { stale_ns: ns, ..self }
    }

    /// The topic's domain.
    pub fn domain(&self) -> &str {
        &self.domain
    }

    /// The topic's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The age past which a sample is stale (ns).
    pub const fn stale_ns(&self) -> u64 {
        self.stale_ns
    }
}

impl<T: Message> QueueTopic<T> {
    /// The topic `<domain>/<name>`.
    pub const fn new(domain: &'static str, name: &'static str) -> Self {
        Self {
            domain: Cow::Borrowed(domain),
            name: Cow::Borrowed(name),
            _message: PhantomData,
        }
    }

    /// The topic's domain.
    pub fn domain(&self) -> &str {
        &self.domain
    }

    /// The topic's name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

impl EventTopic {
    /// The topic `<domain>/<name>`.
    pub const fn new(domain: &'static str, name: &'static str) -> Self {
        Self {
            domain: Cow::Borrowed(domain),
            name: Cow::Borrowed(name),
        }
    }

    /// The topic's domain.
    pub fn domain(&self) -> &str {
        &self.domain
    }

    /// The topic's name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

/// A sample read from a latest-value topic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample<T> {
    /// The message.
    pub msg: T,
    /// Reader's clock minus the message's stamp (0 if the stamp is in the future).
    pub age_ns: u64,
    /// True when this sample was not returned by an earlier read.
    pub is_new: bool,
}

impl<'a, T: Message> Sample<&'a T> {
    /// `msg` read at `now_ns` by a reader that last returned sequence number `last_seq`,
    /// which becomes this message's.
    pub fn read_at(msg: &'a T, now_ns: u64, last_seq: &mut u64) -> Self {
        let h = *msg.header();
        let is_new = h.seq != *last_seq;
        *last_seq = h.seq;
        Sample {
            msg,
            age_ns: now_ns.saturating_sub(h.stamp_ns),
            is_new,
        }
    }
}

impl<T: Copy> Sample<&T> {
    /// The sample with its message copied.
    pub fn copied(&self) -> Sample<T> {
        Sample {
            msg: *self.msg,
            age_ns: self.age_ns,
            is_new: self.is_new,
        }
    }
}

/// What a reader got: the data, and whether it can be used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Input<T> {
    /// Nothing was ever written.
    NeverWritten,
    /// A sample within the staleness limit.
    Fresh(Sample<T>),
    /// A sample older than the staleness limit: the writer stopped or is late.
    Stale(Sample<T>),
}

impl<T> Input<T> {
    /// The sample when fresh.
    pub fn fresh(&self) -> Option<&Sample<T>> {
        match self {
            Input::Fresh(s) => Some(s),
            _ => None,
        }
    }

    /// The sample, fresh or stale.
    pub fn sample(&self) -> Option<&Sample<T>> {
        match self {
            Input::Fresh(s) | Input::Stale(s) => Some(s),
            Input::NeverWritten => None,
        }
    }

    /// The newest sample of `latest`, classified against `stale_ns`.
    pub fn classify(latest: Option<Sample<T>>, stale_ns: u64) -> Self {
        match latest {
            None => Input::NeverWritten,
            Some(s) if s.age_ns > stale_ns => Input::Stale(s),
            Some(s) => Input::Fresh(s),
        }
    }
}

impl<T: Copy> Input<&T> {
    /// The input with its message copied.
    pub fn copied(&self) -> Input<T> {
        match self {
            Input::NeverWritten => Input::NeverWritten,
            Input::Fresh(s) => Input::Fresh(s.copied()),
            Input::Stale(s) => Input::Stale(s.copied()),
        }
    }
}

/// Writes the latest value of a topic.
pub trait LatestWrite<T: Message> {
    /// Stamps `msg` (next sequence number, `stamp_ns`, this writer as source) and makes it the
    /// topic's latest value. Copies once; allocates nothing; takes no lock.
    fn publish(&mut self, stamp_ns: u64, msg: &mut T);
    /// Sequence number of the last message published (0: none yet).
    fn seq(&self) -> u64;
}

/// Reads the latest value of a topic. Every read is classified against the topic's staleness
/// limit: a reader always learns whether what it got can still be used.
pub trait LatestRead<T: Message> {
    /// The newest sample at `now_ns` by reference, classified against the topic's staleness
    /// limit. Copies a message only when it changed; allocates nothing; takes no lock.
    fn read_ref(&mut self, now_ns: u64) -> Input<&T>;
    /// The newest message if no read has returned it yet, by reference, whatever its age
    /// (for one-shot use of each sample, such as republishing it).
    fn read_new(&mut self) -> Option<&T>;
    /// The topic's staleness limit (ns).
    fn stale_ns(&self) -> u64;
    /// The newest sample at `now_ns`, copied, classified against the topic's staleness limit.
    fn read(&mut self, now_ns: u64) -> Input<T> {
        self.read_ref(now_ns).copied()
    }
}

/// Sends messages where each one counts.
pub trait QueueSend<T: Message> {
    /// Stamps and sends `msg`; returns how many receivers it reached.
    fn send(&mut self, stamp_ns: u64, msg: &mut T) -> Result<usize, crate::topic::TopicError>;
}

/// Receives messages where each one counts, and counts the ones it missed.
pub trait QueueReceive<T: Message> {
    /// The next message in order, or `None` when the queue is empty.
    fn receive(&mut self) -> Result<Option<T>, crate::topic::TopicError>;
    /// Messages skipped because this receiver fell more than [`QUEUE_DEPTH`] behind.
    fn lost(&self) -> u64;
}

/// Wakes the listeners of an event topic.
pub trait Notify {
    /// Wakes every listener.
    fn notify(&mut self) -> Result<(), crate::topic::TopicError>;
}

/// Waits on an event topic.
pub trait Wait {
    /// Blocks until woken or `timeout_ns` passes; true when woken (all pending wake-ups
    /// consumed). A bus without real time (the in-memory one) never blocks: it says whether a
    /// wake-up is pending.
    fn wait(&mut self, timeout_ns: u64) -> Result<bool, crate::topic::TopicError>;
}

/// Opens the ports of topics on one transport, as one node (the writer's `source`).
///
/// Ports are used on the thread that opened them.
pub trait Bus {
    /// A latest-value writer.
    type Writer<T: Message>: LatestWrite<T> + 'static;
    /// A latest-value reader.
    type Reader<T: Message>: LatestRead<T> + 'static;
    /// A queued sender.
    type Sender<T: Message>: QueueSend<T> + 'static;
    /// A queued receiver.
    type Receiver<T: Message>: QueueReceive<T> + 'static;
    /// An event notifier.
    type Notifier: Notify + 'static;
    /// An event listener.
    type Listener: Wait + 'static;

    /// The writer of `topic` (a latest-value topic admits one live writer).
    fn writer<T: Message>(&self, topic: &LatestTopic<T>) -> Result<Self::Writer<T>, crate::topic::TopicError>;
    /// A reader of `topic`.
    fn reader<T: Message>(&self, topic: &LatestTopic<T>) -> Result<Self::Reader<T>, crate::topic::TopicError>;
    /// A sender on `topic`.
    fn sender<T: Message>(&self, topic: &QueueTopic<T>) -> Result<Self::Sender<T>, crate::topic::TopicError>;
    /// A receiver of `topic`.
    fn receiver<T: Message>(&self, topic: &QueueTopic<T>) -> Result<Self::Receiver<T>, crate::topic::TopicError>;
    /// A notifier of `topic`.
    fn notifier(&self, topic: &EventTopic) -> Result<Self::Notifier, crate::topic::TopicError>;
    /// A listener of `topic`.
    fn listener(&self, topic: &EventTopic) -> Result<Self::Listener, crate::topic::TopicError>;
}
