//! Latest-value topics on the iceoryx2 *blackboard* pattern (one entry, one writer, many
//! readers): a copy in, a copy out, no queue to drain. It was chosen over publish-subscribe
//! with history 1, buffer 1 and safe overflow because its round trip is shorter here
//! (`moca latency ipc` measures both).
//!
//! A writer killed while holding its entry leaves the entry unwritable for as long as the
//! service lives, even after dead-node clean-up (iceoryx2 issue #2008, open in 0.10). So a
//! topic has [`WRITER_SLOTS`] entries: each writer incarnation takes the first free one and
//! continues the sequence numbers, readers follow the slot with the newest sequence number.
//! The one-writer rule still holds: the blackboard admits one live writer port, and its port
//! *is* cleaned when its process dies. Reading checks each slot's generation counter (one
//! atomic load) and copies only the slot that changed.

use super::{port_error, Ipc, TopicError, TransportError, Unsettled, CREATION_RETRIES};
use crate::msg::Message;
use crate::port::{Input, LatestRead, LatestWrite, Sample};
use iceoryx2::port::reader::{BlackboardValue, EntryHandle};
use iceoryx2::port::writer::EntryHandleMut;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::blackboard::{BlackboardCreateError, BlackboardOpenError};
use iceoryx2::service::port_factory::blackboard::PortFactory as BlackboardFactory;
use std::time::Duration;

/// Readers and nodes a latest-value topic admits.
pub const MAX_READERS: usize = 16;
/// Writer incarnations a latest-value topic survives while its service lives (see the module
/// documentation: one slot per incarnation, because a crashed writer's slot stays taken).
pub const WRITER_SLOTS: usize = 8;

fn open_or_create<T: Message>(
    node: &Node<Ipc>,
    topic: &str,
    sn: &ServiceName,
) -> Result<BlackboardFactory<Ipc, u64>, TopicError> {
    let err = |source: TransportError| TopicError::Service {
        topic: topic.to_owned(),
        source,
    };
    // Whoever comes first creates the entries with the all-zero "never written" message; a
    // creation race is resolved by opening again. A service another process is still
    // creating reads as corrupted until it is done: that, too, is retried, for up to a second.
    let mut last: Option<TransportError> = None;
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
                last = Some(Box::new(e));
                std::thread::sleep(Duration::from_millis(1));
                continue;
            }
            Err(e) => return Err(err(Box::new(e))),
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
            Err(
                e @ (BlackboardCreateError::AlreadyExists | BlackboardCreateError::IsBeingCreatedByAnotherInstance),
            ) => {
                last = Some(Box::new(e));
                std::thread::sleep(Duration::from_millis(1));
            }
            Err(e) => return Err(err(Box::new(e))),
        }
    }
    Err(err(Box::new(Unsettled { last })))
}

/// Writes the latest value of a topic over iceoryx2.
pub struct LatestWriter<T: Message> {
    entry: EntryHandleMut<Ipc, u64, T>,
    _writer: iceoryx2::port::writer::Writer<Ipc, u64>,
    _service: BlackboardFactory<Ipc, u64>,
    seq: u64,
    source: u32,
    topic: String,
}

impl<T: Message> LatestWriter<T> {
    pub(super) fn open(node: &Node<Ipc>, topic: String, sn: &ServiceName, source: u32) -> Result<Self, TopicError> {
        let service = open_or_create::<T>(node, &topic, sn)?;
        let writer = service.writer_builder().create().map_err(port_error(
            &topic,
            "writer (a latest-value topic has one writer; is another process writing it?)",
        ))?;
        // Continue the sequence of earlier writers (a restarted process), so readers see
        // sequence numbers keep increasing.
        let previous_seq = SlotReader::<T>::new(&service, &topic)?
            .refresh()
            .map_or(0, |m| m.header().seq);
        for slot in 0..WRITER_SLOTS as u64 {
            if let Ok(entry) = writer.entry::<T>(&slot) {
                return Ok(Self {
                    entry,
                    _writer: writer,
                    _service: service,
                    seq: previous_seq,
                    source,
                    topic,
                });
            }
        }
        Err(TopicError::WriterSlots { topic })
    }

    /// The topic's full name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

impl<T: Message> LatestWrite<T> for LatestWriter<T> {
    fn publish(&mut self, stamp_ns: u64, msg: &mut T) {
        self.seq += 1;
        msg.header_mut().stamp(self.seq, stamp_ns, self.source);
        self.entry.update_with_copy(*msg);
    }

    fn seq(&self) -> u64 {
        self.seq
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
}

/// Reads the latest value of a topic over iceoryx2.
pub struct LatestReader<T: Message> {
    slots: SlotReader<T>,
    _service: BlackboardFactory<Ipc, u64>,
    stale_ns: u64,
    last_seq: u64,
    topic: String,
}

impl<T: Message> LatestReader<T> {
    pub(super) fn open(node: &Node<Ipc>, topic: String, sn: &ServiceName, stale_ns: u64) -> Result<Self, TopicError> {
        let service = open_or_create::<T>(node, &topic, sn)?;
        let slots = SlotReader::new(&service, &topic)?;
        Ok(Self {
            slots,
            _service: service,
            stale_ns,
            last_seq: 0,
            topic,
        })
    }

    /// The topic's full name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

impl<T: Message> LatestRead<T> for LatestReader<T> {
    fn read_ref(&mut self, now_ns: u64) -> Input<&T> {
        if self.slots.refresh().is_none() {
            return Input::NeverWritten;
        }
        let msg = &*self.slots.values[self.slots.newest];
        Input::classify(Some(Sample::read_at(msg, now_ns, &mut self.last_seq)), self.stale_ns)
    }

    fn read_new(&mut self) -> Option<&T> {
        let msg = self.slots.refresh()?;
        let seq = msg.header().seq;
        if seq == self.last_seq {
            return None;
        }
        self.last_seq = seq;
        Some(msg)
    }

    fn stale_ns(&self) -> u64 {
        self.stale_ns
    }
}
