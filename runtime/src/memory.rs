//! The in-memory bus: the port traits of [`crate::port`] on one thread, with no shared memory
//! and no clock of its own. The lockstep executor runs every node of the graph on it.
//!
//! It keeps the rules of the iceoryx2 bus, so that a graph that runs here runs there: one live
//! writer per latest-value topic (a new writer continues the sequence), one message type and
//! one pattern per topic, queues of [`QUEUE_DEPTH`] per receiver with a history of as many for
//! a receiver that joins late, the oldest overwritten and counted when a receiver falls
//! behind. Where iceoryx2 blocks (an event listener's wait) this bus cannot, and says at once
//! whether a wake-up is pending: the lockstep runs nodes in an order in which it always is.
//!
//! Every port allocates at its creation only; publishing, reading, sending and receiving
//! copy the message and allocate nothing.

use crate::msg::Message;
use crate::port::{
    Bus, EventTopic, Input, LatestRead, LatestTopic, LatestWrite, Notify, QueueReceive, QueueSend, QueueTopic, Sample,
    Wait, QUEUE_DEPTH,
};
use crate::topic::{name, TopicError};
use std::any::Any;
use std::cell::{Cell, RefCell};
use std::collections::{HashMap, VecDeque};
use std::rc::{Rc, Weak};

/// Why the in-memory bus refused a port.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MemoryError {
    /// A latest-value topic has one live writer.
    #[error("the topic has a live writer already")]
    SecondWriter,
    /// The topic exists with another message type or pattern.
    #[error("the topic carries {existing}, not {requested}")]
    Mismatch {
        /// What the topic was created with.
        existing: &'static str,
        /// What the port asked for.
        requested: &'static str,
    },
}

/// One topic of the bus: what it carries, for the error when a port asks for another type.
struct Entry {
    kind: &'static str,
    state: Rc<dyn Any>,
}

/// The bus: every topic of one instance, shared by the contexts of its nodes.
#[derive(Clone)]
pub struct MemoryBus {
    instance: String,
    topics: Rc<RefCell<HashMap<String, Entry>>>,
}

impl std::fmt::Debug for MemoryBus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MemoryBus").field("instance", &self.instance).finish()
    }
}

impl MemoryBus {
    /// An empty bus whose topics are named in `instance`.
    pub fn new(instance: &str) -> Result<Self, TopicError> {
        name::validate_segment("instance", instance)?;
        Ok(Self {
            instance: instance.to_owned(),
            topics: Rc::new(RefCell::new(HashMap::new())),
        })
    }

    /// The context of the node `process`: its ports stamp its source id.
    pub fn context(&self, process: &str) -> Result<MemoryContext, TopicError> {
        name::validate_segment("process", process)?;
        Ok(MemoryContext {
            bus: self.clone(),
            source: name::source_id(process),
        })
    }

    /// The state of topic `<domain>/<name>` as `S`, created by `make` if the topic is new.
    fn state<S: Any>(
        &self,
        domain: &str,
        topic_name: &str,
        port: &'static str,
        make: impl FnOnce() -> S,
    ) -> Result<(String, Rc<S>), TopicError> {
        name::validate_segment("domain", domain)?;
        name::validate_segment("name", topic_name)?;
        let full = name::topic_name(&self.instance, domain, topic_name);
        let kind = std::any::type_name::<S>();
        let mut topics = self.topics.borrow_mut();
        let entry = topics.entry(full.clone()).or_insert_with(|| Entry {
            kind,
            state: Rc::new(make()),
        });
        match entry.state.clone().downcast::<S>() {
            Ok(state) => Ok((full, state)),
            Err(_) => Err(TopicError::Port {
                topic: full,
                port,
                source: Box::new(MemoryError::Mismatch {
                    existing: entry.kind,
                    requested: kind,
                }),
            }),
        }
    }
}

/// A node's handle on the in-memory bus.
#[derive(Debug, Clone)]
pub struct MemoryContext {
    bus: MemoryBus,
    source: u32,
}

/// A latest-value topic's one value.
struct LatestState<T> {
    value: RefCell<Box<T>>,
    seq: Cell<u64>,
    writer: Cell<bool>,
}

impl<T: Message> LatestState<T> {
    fn new() -> Self {
        Self {
            value: RefCell::new(Box::new(T::zeroed())),
            seq: Cell::new(0),
            writer: Cell::new(false),
        }
    }
}

/// Writes the latest value of a topic on the in-memory bus.
pub struct MemoryWriter<T: Message> {
    state: Rc<LatestState<T>>,
    source: u32,
}

impl<T: Message> Drop for MemoryWriter<T> {
    fn drop(&mut self) {
        self.state.writer.set(false);
    }
}

impl<T: Message> LatestWrite<T> for MemoryWriter<T> {
    fn publish(&mut self, stamp_ns: u64, msg: &mut T) {
        let seq = self.state.seq.get() + 1;
        msg.header_mut().stamp(seq, stamp_ns, self.source);
        **self.state.value.borrow_mut() = *msg;
        self.state.seq.set(seq);
    }

    fn seq(&self) -> u64 {
        self.state.seq.get()
    }
}

/// Reads the latest value of a topic on the in-memory bus.
pub struct MemoryReader<T: Message> {
    state: Rc<LatestState<T>>,
    copy: Box<T>,
    copied_seq: u64,
    last_seq: u64,
    stale_ns: u64,
}

impl<T: Message> MemoryReader<T> {
    /// The newest message, copied if it changed since the last copy; `None` if never written.
    fn refresh(&mut self) -> Option<&T> {
        let seq = self.state.seq.get();
        if seq == 0 {
            return None;
        }
        if seq != self.copied_seq {
            *self.copy = **self.state.value.borrow();
            self.copied_seq = seq;
        }
        Some(&self.copy)
    }
}

impl<T: Message> LatestRead<T> for MemoryReader<T> {
    fn read_ref(&mut self, now_ns: u64) -> Input<&T> {
        if self.refresh().is_none() {
            return Input::NeverWritten;
        }
        Input::classify(
            Some(Sample::read_at(&*self.copy, now_ns, &mut self.last_seq)),
            self.stale_ns,
        )
    }

    fn read_new(&mut self) -> Option<&T> {
        if self.state.seq.get() == self.last_seq {
            return None;
        }
        self.last_seq = self.state.seq.get();
        self.refresh()
    }

    fn stale_ns(&self) -> u64 {
        self.stale_ns
    }
}

/// A queued topic: the history for late receivers and every receiver's buffer.
struct QueueState<T> {
    history: RefCell<VecDeque<T>>,
    receivers: RefCell<Vec<Weak<RefCell<VecDeque<T>>>>>,
}

/// Pushes `msg` onto a buffer of at most [`QUEUE_DEPTH`], dropping the oldest when full.
fn push_bounded<T>(buffer: &mut VecDeque<T>, msg: T) {
    if buffer.len() == QUEUE_DEPTH {
        buffer.pop_front();
    }
    buffer.push_back(msg);
}

/// Sends messages where each one counts, on the in-memory bus.
pub struct MemorySender<T: Message> {
    state: Rc<QueueState<T>>,
    seq: u64,
    source: u32,
}

impl<T: Message> QueueSend<T> for MemorySender<T> {
    fn send(&mut self, stamp_ns: u64, msg: &mut T) -> Result<usize, TopicError> {
        self.seq += 1;
        msg.header_mut().stamp(self.seq, stamp_ns, self.source);
        push_bounded(&mut self.state.history.borrow_mut(), *msg);
        let mut reached = 0;
        for r in self.state.receivers.borrow().iter() {
            if let Some(buffer) = r.upgrade() {
                push_bounded(&mut buffer.borrow_mut(), *msg);
                reached += 1;
            }
        }
        Ok(reached)
    }
}

/// Receives messages where each one counts on the in-memory bus, and counts the ones it
/// missed.
pub struct MemoryReceiver<T: Message> {
    buffer: Rc<RefCell<VecDeque<T>>>,
    last_seq: u64,
    lost: u64,
}

impl<T: Message> QueueReceive<T> for MemoryReceiver<T> {
    fn receive(&mut self) -> Result<Option<T>, TopicError> {
        let msg = self.buffer.borrow_mut().pop_front();
        if let Some(m) = &msg {
            let seq = m.header().seq;
            if self.last_seq != 0 && seq > self.last_seq + 1 {
                self.lost += seq - self.last_seq - 1;
            }
            self.last_seq = seq;
        }
        Ok(msg)
    }

    fn lost(&self) -> u64 {
        self.lost
    }
}

/// An event topic: the wake-ups so far.
#[derive(Default)]
struct EventState {
    count: Cell<u64>,
}

/// Wakes the listeners of an event topic on the in-memory bus.
pub struct MemoryNotifier {
    state: Rc<EventState>,
}

impl Notify for MemoryNotifier {
    fn notify(&mut self) -> Result<(), TopicError> {
        self.state.count.set(self.state.count.get() + 1);
        Ok(())
    }
}

/// Waits on an event topic on the in-memory bus: never blocks.
pub struct MemoryListener {
    state: Rc<EventState>,
    seen: u64,
}

impl Wait for MemoryListener {
    fn wait(&mut self, _timeout_ns: u64) -> Result<bool, TopicError> {
        let count = self.state.count.get();
        let woken = count != self.seen;
        self.seen = count;
        Ok(woken)
    }
}

impl Bus for MemoryContext {
    type Writer<T: Message> = MemoryWriter<T>;
    type Reader<T: Message> = MemoryReader<T>;
    type Sender<T: Message> = MemorySender<T>;
    type Receiver<T: Message> = MemoryReceiver<T>;
    type Notifier = MemoryNotifier;
    type Listener = MemoryListener;

    fn writer<T: Message>(&self, topic: &LatestTopic<T>) -> Result<MemoryWriter<T>, TopicError> {
        let (full, state) = self
            .bus
            .state(topic.domain(), topic.name(), "writer", LatestState::<T>::new)?;
        if state.writer.replace(true) {
            return Err(TopicError::Port {
                topic: full,
                port: "writer (a latest-value topic has one writer; is another node writing it?)",
                source: Box::new(MemoryError::SecondWriter),
            });
        }
        Ok(MemoryWriter {
            state,
            source: self.source,
        })
    }

    fn reader<T: Message>(&self, topic: &LatestTopic<T>) -> Result<MemoryReader<T>, TopicError> {
        let (_, state) = self
            .bus
            .state(topic.domain(), topic.name(), "reader", LatestState::<T>::new)?;
        Ok(MemoryReader {
            state,
            copy: Box::new(T::zeroed()),
            copied_seq: 0,
            last_seq: 0,
            stale_ns: topic.stale_ns(),
        })
    }

    fn sender<T: Message>(&self, topic: &QueueTopic<T>) -> Result<MemorySender<T>, TopicError> {
        let (_, state) = self
            .bus
            .state(topic.domain(), topic.name(), "sender", || QueueState::<T> {
                history: RefCell::new(VecDeque::with_capacity(QUEUE_DEPTH)),
                receivers: RefCell::new(Vec::new()),
            })?;
        Ok(MemorySender {
            state,
            seq: 0,
            source: self.source,
        })
    }

    fn receiver<T: Message>(&self, topic: &QueueTopic<T>) -> Result<MemoryReceiver<T>, TopicError> {
        let (_, state) = self
            .bus
            .state(topic.domain(), topic.name(), "receiver", || QueueState::<T> {
                history: RefCell::new(VecDeque::with_capacity(QUEUE_DEPTH)),
                receivers: RefCell::new(Vec::new()),
            })?;
        let mut buffer = VecDeque::with_capacity(QUEUE_DEPTH);
        buffer.extend(state.history.borrow().iter().copied());
        let buffer = Rc::new(RefCell::new(buffer));
        let mut receivers = state.receivers.borrow_mut();
        receivers.retain(|r| r.strong_count() > 0);
        receivers.push(Rc::downgrade(&buffer));
        Ok(MemoryReceiver {
            buffer,
            last_seq: 0,
            lost: 0,
        })
    }

    fn notifier(&self, topic: &EventTopic) -> Result<MemoryNotifier, TopicError> {
        let (_, state) = self
            .bus
            .state(topic.domain(), topic.name(), "notifier", EventState::default)?;
        Ok(MemoryNotifier { state })
    }

    fn listener(&self, topic: &EventTopic) -> Result<MemoryListener, TopicError> {
        let (_, state) = self
            .bus
            .state(topic.domain(), topic.name(), "listener", EventState::default)?;
        let seen = state.count.get();
        Ok(MemoryListener { state, seen })
    }
}
