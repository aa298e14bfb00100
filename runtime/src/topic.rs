//! Typed topics over iceoryx2 shared memory.
//!
//! Three kinds of port, each with its QoS fixed here so every process agrees:
//!
//! - **latest value** ([`LatestWriter`], [`LatestReader`]): state read at high rate, where
//!   only the newest sample matters. Built on the iceoryx2 *blackboard* pattern (one entry,
//!   one writer, many readers): a copy in, a copy out, no queue to drain. It was chosen over
//!   publish-subscribe with history 1, buffer 1 and safe overflow because its round trip is
//!   shorter here (first probe: 1.5 us against 2.6 us; `moca latency ipc` measures both).
//!   [`LatestReader::read`] returns the sample with its age and says when it is stale: staleness
//!   is data for the caller to act on (safe output), never a panic.
//!
//!   A writer killed while holding its entry leaves the entry unwritable for as long as the
//!   service lives, even after dead-node clean-up (iceoryx2 issue #2008, open in 0.10). So a
//!   topic has [`WRITER_SLOTS`] entries: each writer incarnation takes the first free one and
//!   continues the sequence numbers, readers follow the slot with the newest sequence number.
//!   The one-writer rule still holds: the blackboard admits one live writer port, and its
//!   port *is* cleaned when its process dies. Reading checks each slot's generation counter
//!   (one atomic load) and copies only the slot that changed.
//! - **queued** ([`QueueSender`], [`QueueReceiver`]): messages where each one counts (a new
//!   trajectory, a mode change). Publish-subscribe with a history, so a late subscriber gets the
//!   recent ones, and a buffer of [`QUEUE_DEPTH`]; a receiver that falls behind by more loses
//!   the oldest and *counts* the loss from the sequence numbers.
//! - **events** ([`Wake`], [`Waiter`]): wake a waiter (a new goal for the planner).
//!
//! Service names are `<instance>/moca/<domain>/<name>`: the instance comes from the config or
//! the command line, so two instances, or tests running in parallel, never share a service.

use crate::clock::Clock;
use crate::msg::{fnv1a, Message};
use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::reader::{BlackboardValue, EntryHandle};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::writer::EntryHandleMut;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::blackboard::{BlackboardCreateError, BlackboardOpenError};
use iceoryx2::service::port_factory::blackboard::PortFactory as BlackboardFactory;
use std::time::Duration;

/// Messages a queued topic buffers per receiver (and replays to a late one).
pub const QUEUE_DEPTH: usize = 16;
/// Readers and nodes a latest-value topic admits.
pub const MAX_READERS: usize = 16;
/// Writer incarnations a latest-value topic survives while its service lives (see the module
/// documentation: one slot per incarnation, because a crashed writer's slot stays taken).
pub const WRITER_SLOTS: usize = 8;

type Ipc = ipc::Service;

/// A failure to create or use a topic; says which topic and why.
#[derive(Debug, thiserror::Error)]
pub enum TopicError {
    /// The instance, domain or name do not form a valid iceoryx2 service name.
    #[error("invalid topic name `{name}`: {reason}")]
    InvalidName {
        /// The full name.
        name: String,
        /// Why.
        reason: String,
    },
    /// The iceoryx2 node could not be created.
    #[error("cannot create the iceoryx2 node `{node}`: {reason}")]
    Node {
        /// Node name.
        node: String,
        /// Why.
        reason: String,
    },
    /// A service could not be opened or created.
    #[error("topic `{topic}`: cannot open or create the service: {reason}")]
    Service {
        /// Topic name.
        topic: String,
        /// Why (the iceoryx2 error).
        reason: String,
    },
    /// A port could not be created.
    #[error("topic `{topic}`: cannot create the {port}: {reason}")]
    Port {
        /// Topic name.
        topic: String,
        /// Which port.
        port: &'static str,
        /// Why (the iceoryx2 error; e.g. a second writer on a latest-value topic).
        reason: String,
    },
    /// Sending or receiving failed.
    #[error("topic `{topic}`: {op} failed: {reason}")]
    Transfer {
        /// Topic name.
        topic: String,
        /// The operation.
        op: &'static str,
        /// Why.
        reason: String,
    },
}

/// The `source` a writer puts in its headers: a hash of its process name, stable across runs.
pub fn source_id(process: &str) -> u32 {
    fnv1a(process.as_bytes()) as u32
}

/// A process's handle on the runtime: its iceoryx2 node and the instance its topics live in.
///
/// Ports borrow nothing from it but must be created on the thread that uses them (the ipc
/// service is single-threaded, which keeps locks off the real-time path).
pub struct Context {
    node: Node<Ipc>,
    instance: String,
    process: String,
}

impl std::fmt::Debug for Context {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Context")
            .field("instance", &self.instance)
            .field("process", &self.process)
            .finish()
    }
}

impl Context {
    /// Creates the node `<instance>/<process>`. Signal handling is left to the caller
    /// ([`crate::signals`]), so iceoryx2 installs no handler of its own.
    pub fn new(instance: &str, process: &str) -> Result<Self, TopicError> {
        quiet_iceoryx2();
        validate_segment("instance", instance)?;
        validate_segment("process", process)?;
        let node_name = format!("{instance}/{process}");
        let name = NodeName::new(&node_name).map_err(|e| TopicError::Node {
            node: node_name.clone(),
            reason: format!("{e:?}"),
        })?;
        let node = NodeBuilder::new()
            .name(&name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| TopicError::Node {
                node: node_name.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            node,
            instance: instance.to_owned(),
            process: process.to_owned(),
        })
    }

    /// The instance name.
    pub fn instance(&self) -> &str {
        &self.instance
    }

    /// The process name.
    pub fn process(&self) -> &str {
        &self.process
    }

    /// The full topic name `<instance>/moca/<domain>/<name>`.
    pub fn topic_name(&self, domain: &str, name: &str) -> String {
        topic_name(&self.instance, domain, name)
    }

    fn service_name(&self, domain: &str, name: &str) -> Result<(String, ServiceName), TopicError> {
        validate_segment("domain", domain)?;
        validate_segment("name", name)?;
        let full = self.topic_name(domain, name);
        let sn = ServiceName::new(&full).map_err(|e| TopicError::InvalidName {
            name: full.clone(),
            reason: format!("{e:?}"),
        })?;
        Ok((full, sn))
    }

    /// A latest-value writer for `<instance>/moca/<domain>/<name>`.
    pub fn latest_writer<T: Message>(&self, domain: &str, name: &str) -> Result<LatestWriter<T>, TopicError> {
        let (topic, sn) = self.service_name(domain, name)?;
        let service = open_or_create_blackboard::<T>(&self.node, &topic, &sn)?;
        let writer = service.writer_builder().create().map_err(port_error(
            &topic,
            "writer (a latest-value topic has one writer; is another process writing it?)",
        ))?;
        // Continue the sequence of earlier writers (a restarted process), so readers see
        // sequence numbers keep increasing.
        let previous_seq = SlotReader::<T>::new(&service, &topic)?
            .newest()
            .map_or(0, |m| m.header().seq);
        let mut last_err = None;
        for slot in 0..WRITER_SLOTS as u64 {
            match writer.entry::<T>(&slot) {
                Ok(entry) => {
                    return Ok(LatestWriter {
                        entry,
                        _writer: writer,
                        _service: service,
                        seq: previous_seq,
                        source: source_id(&self.process),
                        topic,
                    })
                }
                Err(e) => last_err = Some(e),
            }
        }
        Err(TopicError::Port {
            topic,
            port: "writer entry",
            reason: format!(
                "all {WRITER_SLOTS} writer slots are held by earlier writers that died \
                 (iceoryx2 issue #2008); restart the readers of this topic to recreate it ({last_err:?})"
            ),
        })
    }

    /// A latest-value reader for `<instance>/moca/<domain>/<name>`; samples older than
    /// `staleness_limit_ns` are reported stale.
    pub fn latest_reader<T: Message>(
        &self,
        domain: &str,
        name: &str,
        staleness_limit_ns: u64,
    ) -> Result<LatestReader<T>, TopicError> {
        let (topic, sn) = self.service_name(domain, name)?;
        let service = open_or_create_blackboard::<T>(&self.node, &topic, &sn)?;
        let slots = SlotReader::new(&service, &topic)?;
        Ok(LatestReader {
            slots,
            _service: service,
            staleness_limit_ns,
            last_seq: 0,
            topic,
        })
    }

    /// A queued sender for `<instance>/moca/<domain>/<name>`.
    pub fn queue_sender<T: Message>(&self, domain: &str, name: &str) -> Result<QueueSender<T>, TopicError> {
        let (topic, sn) = self.service_name(domain, name)?;
        let service = open_or_create_queue::<T>(&self.node, &topic, &sn)?;
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(port_error(&topic, "publisher"))?;
        Ok(QueueSender {
            publisher,
            seq: 0,
            source: source_id(&self.process),
            topic,
        })
    }

    /// A queued receiver for `<instance>/moca/<domain>/<name>`.
    pub fn queue_receiver<T: Message>(&self, domain: &str, name: &str) -> Result<QueueReceiver<T>, TopicError> {
        let (topic, sn) = self.service_name(domain, name)?;
        let service = open_or_create_queue::<T>(&self.node, &topic, &sn)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(QUEUE_DEPTH)
            .create()
            .map_err(port_error(&topic, "subscriber"))?;
        Ok(QueueReceiver {
            subscriber,
            last_seq: 0,
            lost: 0,
            topic,
        })
    }

    fn event_service(
        &self,
        domain: &str,
        name: &str,
    ) -> Result<(String, iceoryx2::service::port_factory::event::PortFactory<Ipc>), TopicError> {
        let (topic, sn) = self.service_name(domain, name)?;
        let service = self
            .node
            .service_builder(&sn)
            .event()
            .open_or_create()
            .map_err(|e| TopicError::Service {
                topic: topic.clone(),
                reason: format!("{e:?}"),
            })?;
        Ok((topic, service))
    }

    /// An event sender for `<instance>/moca/<domain>/<name>`.
    pub fn wake(&self, domain: &str, name: &str) -> Result<Wake, TopicError> {
        let (topic, service) = self.event_service(domain, name)?;
        let notifier = service
            .notifier_builder()
            .create()
            .map_err(port_error(&topic, "notifier"))?;
        Ok(Wake { notifier, topic })
    }

    /// An event waiter for `<instance>/moca/<domain>/<name>`.
    pub fn waiter(&self, domain: &str, name: &str) -> Result<Waiter, TopicError> {
        let (topic, service) = self.event_service(domain, name)?;
        let listener = service
            .listener_builder()
            .create()
            .map_err(port_error(&topic, "listener"))?;
        Ok(Waiter { listener, topic })
    }
}

/// iceoryx2 logs at Error unless `IOX2_LOG_LEVEL` says otherwise: its warning that no config
/// file was loaded (we use its defaults on purpose) would otherwise open every process's log.
fn quiet_iceoryx2() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| set_log_level_from_env_or(LogLevel::Error));
}

/// Maps an iceoryx2 port-creation error to a [`TopicError::Port`] naming the topic and port.
fn port_error<'a, E: std::fmt::Debug>(topic: &'a str, port: &'static str) -> impl FnOnce(E) -> TopicError + 'a {
    move |e| TopicError::Port {
        topic: topic.to_owned(),
        port,
        reason: format!("{e:?}"),
    }
}

/// `<instance>/moca/<domain>/<name>`.
pub fn topic_name(instance: &str, domain: &str, name: &str) -> String {
    format!("{instance}/moca/{domain}/{name}")
}

fn validate_segment(what: &str, s: &str) -> Result<(), TopicError> {
    let ok = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.');
    if ok {
        Ok(())
    } else {
        Err(TopicError::InvalidName {
            name: s.to_owned(),
            reason: format!("the {what} must be non-empty ASCII letters, digits, '_', '-' or '.'"),
        })
    }
}

fn open_or_create_blackboard<T: Message>(
    node: &Node<Ipc>,
    topic: &str,
    sn: &ServiceName,
) -> Result<BlackboardFactory<Ipc, u64>, TopicError> {
    let err = |reason: String| TopicError::Service {
        topic: topic.to_owned(),
        reason,
    };
    // Whoever comes first creates the entry with the all-zero "never written" message; a
    // creation race is resolved by opening again. A service another process is still
    // creating reads as corrupted until it is done: that, too, is retried, for up to a second.
    let mut last = String::new();
    for _ in 0..CREATION_RETRIES {
        match node
            .service_builder(sn)
            .blackboard_opener::<u64>()
            .max_readers(MAX_READERS)
            .open()
        {
            Ok(s) => return Ok(s),
            Err(BlackboardOpenError::DoesNotExist) => {}
            Err(e @ BlackboardOpenError::ServiceInCorruptedState) => {
                last = format!("open: {e:?}");
                std::thread::sleep(Duration::from_millis(1));
                continue;
            }
            Err(e) => return Err(err(format!("open: {e:?}"))),
        }
        let mut creator = node
            .service_builder(sn)
            .blackboard_creator::<u64>()
            .max_readers(MAX_READERS)
            .max_nodes(MAX_READERS);
        for slot in 0..WRITER_SLOTS as u64 {
            creator = creator.add::<T>(slot, T::zeroed());
        }
        match creator.create() {
            Ok(s) => return Ok(s),
            Err(BlackboardCreateError::AlreadyExists | BlackboardCreateError::IsBeingCreatedByAnotherInstance) => {
                std::thread::sleep(Duration::from_millis(1));
            }
            Err(e) => return Err(err(format!("create: {e:?}"))),
        }
    }
    Err(err(format!(
        "the service kept appearing and disappearing, or stayed half-created, for {CREATION_RETRIES} \
         attempts (another process creating and removing it, or one that died creating it?); last: {last}"
    )))
}

/// Attempts (1 ms apart) to open a service another process is creating.
const CREATION_RETRIES: usize = 1000;

fn open_or_create_queue<T: Message>(
    node: &Node<Ipc>,
    topic: &str,
    sn: &ServiceName,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>, TopicError> {
    // As for the blackboard: a service another process is still creating is retried.
    let mut attempt = 0;
    loop {
        let result = node
            .service_builder(sn)
            .publish_subscribe::<T>()
            .history_size(QUEUE_DEPTH)
            .subscriber_max_buffer_size(QUEUE_DEPTH)
            .enable_safe_overflow(true)
            .max_publishers(4)
            .max_subscribers(MAX_READERS)
            .open_or_create();
        match result {
            Ok(s) => return Ok(s),
            Err(e) => {
                let reason = format!("{e:?}");
                attempt += 1;
                let transient = reason.contains("CorruptedState") || reason.contains("BeingCreated");
                if !transient || attempt >= CREATION_RETRIES {
                    return Err(TopicError::Service {
                        topic: topic.to_owned(),
                        reason,
                    });
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    }
}

/// Writes the latest value of a topic.
pub struct LatestWriter<T: Message> {
    entry: EntryHandleMut<Ipc, u64, T>,
    _writer: iceoryx2::port::writer::Writer<Ipc, u64>,
    _service: BlackboardFactory<Ipc, u64>,
    seq: u64,
    source: u32,
    topic: String,
}

impl<T: Message> LatestWriter<T> {
    /// Stamps `msg` (next sequence number, `stamp_ns`, this process as source) and makes it the
    /// topic's latest value. Copies once; allocates nothing; takes no lock.
    pub fn publish(&mut self, stamp_ns: u64, msg: &mut T) {
        self.seq += 1;
        let h = msg.header_mut();
        h.seq = self.seq;
        h.stamp_ns = stamp_ns;
        h.source = self.source;
        h.reserved = 0;
        self.entry.update_with_copy(*msg);
    }

    /// Sequence number of the last message published (0: none yet).
    pub fn seq(&self) -> u64 {
        self.seq
    }

    /// The topic's full name.
    pub fn topic(&self) -> &str {
        &self.topic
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
}

/// The reading side of a topic's writer slots: one entry handle per slot and the last value
/// copied from each.
struct SlotReader<T: Message> {
    entries: Vec<EntryHandle<Ipc, u64, T>>,
    values: Vec<BlackboardValue<T>>,
    newest: usize,
    _reader: iceoryx2::port::reader::Reader<Ipc, u64>,
}

impl<T: Message> SlotReader<T> {
    fn new(service: &BlackboardFactory<Ipc, u64>, topic: &str) -> Result<Self, TopicError> {
        let reader = service.reader_builder().create().map_err(port_error(topic, "reader"))?;
        let mut entries = Vec::with_capacity(WRITER_SLOTS);
        for slot in 0..WRITER_SLOTS as u64 {
            entries.push(reader.entry::<T>(&slot).map_err(port_error(
                topic,
                "reader entry (message type differs from the topic's?)",
            ))?);
        }
        let values = entries.iter().map(|e| e.get()).collect();
        let mut s = Self {
            entries,
            values,
            newest: 0,
            _reader: reader,
        };
        s.refresh();
        Ok(s)
    }

    /// Copies the slots that changed and returns the message with the newest sequence number,
    /// or `None` if no slot was ever written. Allocates nothing.
    fn refresh(&mut self) -> Option<&T> {
        let mut newest_seq = 0;
        for (i, (entry, value)) in self.entries.iter().zip(self.values.iter_mut()).enumerate() {
            if !entry.is_up_to_date(value) {
                *value = entry.get();
            }
            let seq = value.header().seq;
            if seq > newest_seq {
                newest_seq = seq;
                self.newest = i;
            }
        }
        (newest_seq > 0).then(|| &*self.values[self.newest])
    }

    fn newest(&mut self) -> Option<T> {
        self.refresh().copied()
    }
}

/// Reads the latest value of a topic.
pub struct LatestReader<T: Message> {
    slots: SlotReader<T>,
    _service: BlackboardFactory<Ipc, u64>,
    staleness_limit_ns: u64,
    last_seq: u64,
    topic: String,
}

impl<T: Message> LatestReader<T> {
    /// The newest sample and its age at `now_ns`, or `None` if nothing was ever written.
    /// Copies at most once; allocates nothing; takes no lock.
    pub fn latest(&mut self, now_ns: u64) -> Option<Sample<T>> {
        let msg = *self.slots.refresh()?;
        let h = *msg.header();
        let is_new = h.seq != self.last_seq;
        self.last_seq = h.seq;
        Some(Sample {
            msg,
            age_ns: now_ns.saturating_sub(h.stamp_ns),
            is_new,
        })
    }

    /// The newest message if no read has returned it yet, by reference: no copy beyond the
    /// one out of shared memory. What a poller waiting for the next message wants.
    pub fn read_new(&mut self) -> Option<&T> {
        let msg = self.slots.refresh()?;
        let seq = msg.header().seq;
        if seq == self.last_seq {
            return None;
        }
        self.last_seq = seq;
        Some(msg)
    }

    /// The newest sample, classified against the staleness limit.
    pub fn read(&mut self, now_ns: u64) -> Input<T> {
        match self.latest(now_ns) {
            None => Input::NeverWritten,
            Some(s) if s.age_ns > self.staleness_limit_ns => Input::Stale(s),
            Some(s) => Input::Fresh(s),
        }
    }

    /// [`Self::read`] at the time of `clock`.
    pub fn read_at(&mut self, clock: &impl Clock) -> Input<T> {
        self.read(clock.now_ns())
    }

    /// The staleness limit in ns.
    pub fn staleness_limit_ns(&self) -> u64 {
        self.staleness_limit_ns
    }

    /// The topic's full name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// Sends messages where each one counts.
pub struct QueueSender<T: Message> {
    publisher: Publisher<Ipc, T, ()>,
    seq: u64,
    source: u32,
    topic: String,
}

impl<T: Message> QueueSender<T> {
    /// Stamps and sends `msg`; returns how many receivers it reached.
    pub fn send(&mut self, stamp_ns: u64, msg: &mut T) -> Result<usize, TopicError> {
        self.seq += 1;
        let h = msg.header_mut();
        h.seq = self.seq;
        h.stamp_ns = stamp_ns;
        h.source = self.source;
        h.reserved = 0;
        self.publisher.send_copy(*msg).map_err(|e| TopicError::Transfer {
            topic: self.topic.clone(),
            op: "send",
            reason: format!("{e:?}"),
        })
    }

    /// The topic's full name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// Receives messages where each one counts, and counts the ones it missed.
pub struct QueueReceiver<T: Message> {
    subscriber: Subscriber<Ipc, T, ()>,
    last_seq: u64,
    lost: u64,
    topic: String,
}

impl<T: Message> QueueReceiver<T> {
    /// The next message in order, or `None` when the queue is empty.
    pub fn receive(&mut self) -> Result<Option<T>, TopicError> {
        let sample = self.subscriber.receive().map_err(|e| TopicError::Transfer {
            topic: self.topic.clone(),
            op: "receive",
            reason: format!("{e:?}"),
        })?;
        Ok(sample.map(|s| {
            let msg = *s;
            let seq = msg.header().seq;
            if self.last_seq != 0 && seq > self.last_seq + 1 {
                self.lost += seq - self.last_seq - 1;
            }
            self.last_seq = seq;
            msg
        }))
    }

    /// Messages skipped because this receiver fell more than [`QUEUE_DEPTH`] behind.
    pub fn lost(&self) -> u64 {
        self.lost
    }

    /// The topic's full name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// Wakes the waiters of an event topic.
pub struct Wake {
    notifier: Notifier<Ipc>,
    topic: String,
}

impl Wake {
    /// Wakes every waiter.
    pub fn notify(&self) -> Result<(), TopicError> {
        self.notifier.notify().map(|_| ()).map_err(|e| TopicError::Transfer {
            topic: self.topic.clone(),
            op: "notify",
            reason: format!("{e:?}"),
        })
    }
}

/// Waits on an event topic.
pub struct Waiter {
    listener: Listener<Ipc>,
    topic: String,
}

impl Waiter {
    /// Blocks until woken or `timeout` passes; true when woken (all pending wakes consumed).
    pub fn wait(&self, timeout: Duration) -> Result<bool, TopicError> {
        self.listener
            .timed_wait(|_| {}, timeout)
            .map(|n| n > 0)
            .map_err(|e| TopicError::Transfer {
                topic: self.topic.clone(),
                op: "wait",
                reason: format!("{e:?}"),
            })
    }
}

/// Removes the iceoryx2 resources of every dead node (a process that died without cleaning up).
/// Returns how many nodes were cleaned and how many could not be.
pub fn cleanup_dead_nodes() -> (usize, usize) {
    quiet_iceoryx2();
    let mut cleaned = 0;
    let mut failed = 0;
    let _ = Node::<Ipc>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            match view.try_remove_stale_resources() {
                Ok(()) => cleaned += 1,
                Err(e) => {
                    tracing::warn!("could not clean a dead iceoryx2 node: {e:?}");
                    failed += 1;
                }
            }
        }
        CallbackProgression::Continue
    });
    (cleaned, failed)
}

/// Names of the live nodes of `instance` (for diagnostics and tests).
pub fn live_nodes(instance: &str) -> Vec<String> {
    let prefix = format!("{instance}/");
    let mut out = Vec::new();
    let _ = Node::<Ipc>::list(Config::global_config(), |state| {
        if let NodeState::Alive(view) = state {
            if let Some(details) = view.details().as_ref() {
                let name = details.name().to_string();
                if name.starts_with(&prefix) {
                    out.push(name);
                }
            }
        }
        CallbackProgression::Continue
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{ArmState, DemoState, Trajectory};

    fn unique_instance(tag: &str) -> String {
        format!(
            "t{}{}{}",
            tag,
            std::process::id(),
            crate::clock::monotonic_now_ns() % 1_000_000
        )
    }

    #[test]
    fn latest_value_round_trip_with_age_and_staleness() {
        let inst = unique_instance("lv");
        let ctx = Context::new(&inst, "writer").unwrap();
        let mut r = ctx.latest_reader::<ArmState>("arm", "state", 2_000_000).unwrap();
        assert_eq!(r.read(0), Input::NeverWritten);
        let mut w = ctx.latest_writer::<ArmState>("arm", "state").unwrap();
        let mut m = ArmState::default();
        m.q[3] = -1.5;
        w.publish(1_000_000, &mut m);
        let s = *r.read(1_500_000).fresh().unwrap();
        assert_eq!(s.msg.q[3], -1.5);
        assert_eq!(s.msg.header.seq, 1);
        assert_eq!(s.msg.header.source, source_id("writer"));
        assert_eq!(s.age_ns, 500_000);
        assert!(s.is_new);
        let again = r.latest(1_600_000).unwrap();
        assert!(!again.is_new);
        assert!(matches!(r.read(3_100_000), Input::Stale(_)));
        assert_eq!(r.topic(), format!("{inst}/moca/arm/state"));
    }

    #[test]
    fn a_second_writer_is_refused_with_the_topic_named() {
        let inst = unique_instance("w2");
        let ctx = Context::new(&inst, "p").unwrap();
        let _w = ctx.latest_writer::<DemoState>("demo", "state").unwrap();
        let err = ctx
            .latest_writer::<DemoState>("demo", "state")
            .err()
            .unwrap()
            .to_string();
        assert!(
            err.contains(&format!("{inst}/moca/demo/state")) && err.contains("one writer"),
            "{err}"
        );
    }

    #[test]
    fn a_reader_of_another_type_is_refused() {
        let inst = unique_instance("ty");
        let ctx = Context::new(&inst, "p").unwrap();
        let _w = ctx.latest_writer::<DemoState>("demo", "state").unwrap();
        assert!(ctx.latest_reader::<ArmState>("demo", "state", 1).is_err());
    }

    #[test]
    fn a_new_writer_continues_the_sequence() {
        let inst = unique_instance("sq");
        let ctx = Context::new(&inst, "p").unwrap();
        let mut r = ctx.latest_reader::<DemoState>("demo", "state", u64::MAX).unwrap();
        {
            let mut w = ctx.latest_writer::<DemoState>("demo", "state").unwrap();
            let mut m = DemoState::default();
            w.publish(1, &mut m);
            w.publish(2, &mut m);
        }
        let mut w = ctx.latest_writer::<DemoState>("demo", "state").unwrap();
        let mut m = DemoState::default();
        w.publish(3, &mut m);
        assert_eq!(r.latest(3).unwrap().msg.header.seq, 3);
    }

    #[test]
    fn queue_delivers_in_order_and_counts_losses() {
        let inst = unique_instance("q");
        let ctx = Context::new(&inst, "p").unwrap();
        let mut rx = ctx.queue_receiver::<Trajectory>("planner", "trajectory").unwrap();
        let mut tx = ctx.queue_sender::<Trajectory>("planner", "trajectory").unwrap();
        let mut t = Trajectory::default();
        for i in 0..3u32 {
            t.goal_id = i;
            assert_eq!(tx.send(i as u64, &mut t).unwrap(), 1);
        }
        for i in 0..3u32 {
            assert_eq!(rx.receive().unwrap().unwrap().goal_id, i);
        }
        assert!(rx.receive().unwrap().is_none());
        for i in 0..(QUEUE_DEPTH as u32 + 4) {
            t.goal_id = 100 + i;
            tx.send(0, &mut t).unwrap();
        }
        let mut got = Vec::new();
        while let Some(m) = rx.receive().unwrap() {
            got.push(m.goal_id);
        }
        assert_eq!(got.len(), QUEUE_DEPTH);
        assert_eq!(rx.lost(), 4);
        assert_eq!(*got.last().unwrap(), 100 + QUEUE_DEPTH as u32 + 3);
    }

    #[test]
    fn events_wake_a_waiter() {
        let inst = unique_instance("ev");
        let ctx = Context::new(&inst, "p").unwrap();
        let waiter = ctx.waiter("planner", "goal").unwrap();
        let wake = ctx.wake("planner", "goal").unwrap();
        assert!(!waiter.wait(Duration::from_millis(1)).unwrap());
        wake.notify().unwrap();
        assert!(waiter.wait(Duration::from_millis(100)).unwrap());
    }

    #[test]
    fn bad_names_are_errors() {
        let e = Context::new("", "p").unwrap_err().to_string();
        assert!(e.contains("instance"), "{e}");
        let ctx = Context::new(&unique_instance("bn"), "p").unwrap();
        let e = ctx
            .latest_reader::<ArmState>("arm", "st/ate", 1)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("st/ate"), "{e}");
    }
}
