//! Event topics on iceoryx2: a notifier wakes every listener.

use super::{port_error, transfer_error, Ipc, TopicError};
use crate::port::{Notify, Wait};
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::event::PortFactory;
use std::time::Duration;

fn open_or_create(node: &Node<Ipc>, topic: &str, sn: &ServiceName) -> Result<PortFactory<Ipc>, TopicError> {
    node.service_builder(sn)
        .event()
        .open_or_create()
        .map_err(|e| TopicError::Service {
            topic: topic.to_owned(),
            source: Box::new(e),
        })
}

/// Wakes the listeners of an event topic over iceoryx2.
pub struct Notifier {
    notifier: iceoryx2::port::notifier::Notifier<Ipc>,
    topic: String,
}

impl Notifier {
    pub(super) fn open(node: &Node<Ipc>, topic: String, sn: &ServiceName) -> Result<Self, TopicError> {
        let notifier = open_or_create(node, &topic, sn)?
            .notifier_builder()
            .create()
            .map_err(port_error(&topic, "notifier"))?;
        Ok(Self { notifier, topic })
    }
}

impl Notify for Notifier {
    fn notify(&mut self) -> Result<(), TopicError> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| transfer_error(&self.topic, "notify", e))
    }
}

/// Waits on an event topic over iceoryx2.
pub struct Listener {
    listener: iceoryx2::port::listener::Listener<Ipc>,
    topic: String,
}

impl Listener {
    pub(super) fn open(node: &Node<Ipc>, topic: String, sn: &ServiceName) -> Result<Self, TopicError> {
        let listener = open_or_create(node, &topic, sn)?
            .listener_builder()
            .create()
            .map_err(port_error(&topic, "listener"))?;
        Ok(Self { listener, topic })
    }
}

impl Wait for Listener {
    fn wait(&mut self, timeout_ns: u64) -> Result<bool, TopicError> {
        // A zero timeout is a poll: iceoryx2's socket-based wait would block for good on it
        // (a receive timeout of 0 means none).
        let woken = if timeout_ns == 0 {
            self.listener.try_wait(|_| {})
        } else {
            self.listener.timed_wait(|_| {}, Duration::from_nanos(timeout_ns))
        };
        match woken {
            Ok(n) => Ok(n > 0),
            // A signal cut the wait short (SIGCONT after a stop, a profiler's): not woken; the
            // caller's next wait sees any notification.
            Err(ListenerWaitError::InterruptSignal) => Ok(false),
            Err(e) => Err(transfer_error(&self.topic, "wait", e)),
        }
    }
}
