//! Queued topics on iceoryx2 publish-subscribe: a history of [`QUEUE_DEPTH`] for receivers
//! that join late, a buffer of as many per receiver, the oldest overwritten when a receiver
//! falls behind (and counted, from the sequence numbers).

use super::{port_error, transfer_error, Ipc, TopicError, TransportError, Unsettled, CREATION_RETRIES};
use crate::msg::Message;
use crate::port::{QueueReceive, QueueSend, QUEUE_DEPTH};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use std::time::Duration;

/// Senders a queued topic admits.
const MAX_SENDERS: usize = 4;

/// Whether `e` says the service is being created by another process right now.
fn transient(e: &PublishSubscribeOpenOrCreateError) -> bool {
    matches!(
        e,
        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
            PublishSubscribeOpenError::ServiceInCorruptedState | PublishSubscribeOpenError::IsMarkedForDestruction
        ) | PublishSubscribeOpenOrCreateError::PublishSubscribeCreateError(
            PublishSubscribeCreateError::IsBeingCreatedByAnotherInstance
                | PublishSubscribeCreateError::AlreadyExists
                | PublishSubscribeCreateError::ServiceInCorruptedState
        ) | PublishSubscribeOpenOrCreateError::SystemInFlux
    )
}

fn open_or_create<T: Message>(
    node: &Node<Ipc>,
    topic: &str,
    sn: &ServiceName,
) -> Result<PortFactory<Ipc, T, ()>, TopicError> {
    // As for the blackboard: a service another process is still creating is retried.
    let mut last: Option<TransportError> = None;
    for _ in 0..CREATION_RETRIES {
        let result = node
            .service_builder(sn)
            .publish_subscribe::<T>()
            .history_size(QUEUE_DEPTH)
            .subscriber_max_buffer_size(QUEUE_DEPTH)
            .enable_safe_overflow(true)
            .max_publishers(MAX_SENDERS)
            .max_subscribers(super::MAX_READERS)
            .open_or_create();
        match result {
            Ok(s) => return Ok(s),
            Err(e) if transient(&e) => {
                last = Some(Box::new(e));
                std::thread::sleep(Duration::from_millis(1));
            }
            Err(e) => {
                return Err(TopicError::Service {
                    topic: topic.to_owned(),
                    source: Box::new(e),
                })
            }
        }
    }
    Err(TopicError::Service {
        topic: topic.to_owned(),
        source: Box::new(Unsettled { last }),
    })
}

/// Sends messages where each one counts, over iceoryx2.
pub struct QueueSender<T: Message> {
    publisher: Publisher<Ipc, T, ()>,
    seq: u64,
    source: u32,
    topic: String,
}

impl<T: Message> QueueSender<T> {
    pub(super) fn open(node: &Node<Ipc>, topic: String, sn: &ServiceName, source: u32) -> Result<Self, TopicError> {
        let service = open_or_create::<T>(node, &topic, sn)?;
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(port_error(&topic, "publisher"))?;
        Ok(Self {
            publisher,
            seq: 0,
            source,
            topic,
        })
    }

    /// The topic's full name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

impl<T: Message> QueueSend<T> for QueueSender<T> {
    fn send(&mut self, stamp_ns: u64, msg: &mut T) -> Result<usize, TopicError> {
        self.seq += 1;
        msg.header_mut().stamp(self.seq, stamp_ns, self.source);
        self.publisher
            .send_copy(*msg)
            .map_err(|e| transfer_error(&self.topic, "send", e))
    }
}

/// Receives messages where each one counts over iceoryx2, and counts the ones it missed.
pub struct QueueReceiver<T: Message> {
    subscriber: Subscriber<Ipc, T, ()>,
    last_seq: u64,
    lost: u64,
    topic: String,
}

impl<T: Message> QueueReceiver<T> {
    pub(super) fn open(node: &Node<Ipc>, topic: String, sn: &ServiceName) -> Result<Self, TopicError> {
        let service = open_or_create::<T>(node, &topic, sn)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(QUEUE_DEPTH)
            .create()
            .map_err(port_error(&topic, "subscriber"))?;
        Ok(Self {
            subscriber,
            last_seq: 0,
            lost: 0,
            topic,
        })
    }

    /// The topic's full name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

impl<T: Message> QueueReceive<T> for QueueReceiver<T> {
    fn receive(&mut self) -> Result<Option<T>, TopicError> {
        let sample = self
            .subscriber
            .receive()
            .map_err(|e| transfer_error(&self.topic, "receive", e))?;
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

    fn lost(&self) -> u64 {
        self.lost
    }
}
