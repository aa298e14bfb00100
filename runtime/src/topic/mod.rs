//! The iceoryx2 bus: the port traits of [`crate::port`] over shared memory between processes.
//!
//! - [`name`]: service names `<instance>/moca/<domain>/<name>` and the writers' source ids;
//! - [`latest`]: latest-value topics on the iceoryx2 *blackboard* pattern;
//! - [`queue`]: queued topics on publish-subscribe with a history;
//! - [`event`]: event topics (notifier and listener);
//! - [`cleanup`]: the resources of dead nodes, and the live nodes of an instance;
//! - [`files`]: where the bus's files live, this user's alone.
//!
//! A process opens its ports through a [`Context`] (its iceoryx2 node), the [`Bus`] of this
//! transport. The instance name comes from the config or the command line, so two instances,
//! or tests running in parallel, never share a service.

pub mod cleanup;
pub mod event;
pub mod files;
pub mod latest;
pub mod name;
pub mod queue;

pub use cleanup::{cleanup_dead_nodes, live_nodes, nodes, NodeInfo};
pub use event::{Listener, Notifier};
pub use latest::{LatestReader, LatestWriter, MAX_READERS, WRITER_SLOTS};
pub use name::{source_id, topic_name};
pub use queue::{QueueReceiver, QueueSender};

use crate::msg::Message;
use crate::port::{Bus, EventTopic, LatestTopic, QueueTopic};
use iceoryx2::prelude::*;

pub(crate) type Ipc = ipc::Service;

/// The error a transport reports, kept as the source of a [`TopicError`].
pub type TransportError = Box<dyn std::error::Error + Send + Sync>;

/// A failure to create or use a topic; says which topic and why, with the transport's own
/// error as its source.
#[derive(Debug, thiserror::Error)]
pub enum TopicError {
    /// The instance, domain or name do not form a valid service name.
    #[error("invalid topic name `{name}`: {reason}")]
    InvalidName {
        /// The name given.
        name: String,
        /// Why.
        reason: String,
    },
    /// The bus's files or their directory are not this user's alone, or cannot be made.
    #[error("{path}: {reason}")]
    BusFiles {
        /// The file or directory.
        path: std::path::PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The iceoryx2 node could not be created.
    #[error("cannot create the iceoryx2 node `{node}`")]
    Node {
        /// Node name.
        node: String,
        /// The transport's error.
        #[source]
        source: TransportError,
    },
    /// A service could not be opened or created.
    #[error("topic `{topic}`: cannot open or create the service")]
    Service {
        /// Topic name.
        topic: String,
        /// The transport's error.
        #[source]
        source: TransportError,
    },
    /// A port could not be created.
    #[error("topic `{topic}`: cannot create the {port}")]
    Port {
        /// Topic name.
        topic: String,
        /// Which port, and what may be the cause.
        port: &'static str,
        /// The transport's error.
        #[source]
        source: TransportError,
    },
    /// Every writer slot of a latest-value topic is held by a writer that died (see
    /// [`latest`]).
    #[error(
        "topic `{topic}`: all {WRITER_SLOTS} writer slots are held by earlier writers that died \
         (iceoryx2 issue #2008); restart the readers of this topic to recreate it"
    )]
    WriterSlots {
        /// Topic name.
        topic: String,
    },
    /// Sending, receiving or waiting failed.
    #[error("topic `{topic}`: {op} failed")]
    Transfer {
        /// Topic name.
        topic: String,
        /// The operation.
        op: &'static str,
        /// The transport's error.
        #[source]
        source: TransportError,
    },
}

/// A process's handle on the iceoryx2 bus: its node and the instance its topics live in.
///
/// Ports borrow nothing from it but must be used on the thread that created them (the ipc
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
        name::validate_segment("instance", instance)?;
        name::validate_segment("process", process)?;
        let node_name = format!("{instance}/{process}");
        let node_error = |e: TransportError| TopicError::Node {
            node: node_name.clone(),
            source: e,
        };
        let name = NodeName::new(&node_name).map_err(|e| node_error(Box::new(e)))?;
        let config = files::checked_config()?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| node_error(Box::new(e)))?;
        files::checked_config()?;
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

    /// The full name and the iceoryx2 service name of `<domain>/<name>`.
    fn service_name(&self, domain: &str, name: &str) -> Result<(String, ServiceName), TopicError> {
        name::validate_segment("domain", domain)?;
        name::validate_segment("name", name)?;
        let full = self.topic_name(domain, name);
        let sn = ServiceName::new(&full).map_err(|e| TopicError::InvalidName {
            name: full.clone(),
            reason: e.to_string(),
        })?;
        Ok((full, sn))
    }
}

impl Bus for Context {
    type Writer<T: Message> = LatestWriter<T>;
    type Reader<T: Message> = LatestReader<T>;
    type Sender<T: Message> = QueueSender<T>;
    type Receiver<T: Message> = QueueReceiver<T>;
    type Notifier = Notifier;
    type Listener = Listener;

    fn writer<T: Message>(&self, topic: &LatestTopic<T>) -> Result<LatestWriter<T>, TopicError> {
        let (full, sn) = self.service_name(topic.domain(), topic.name())?;
        LatestWriter::open(&self.node, full, &sn, source_id(&self.process))
    }

    fn reader<T: Message>(&self, topic: &LatestTopic<T>) -> Result<LatestReader<T>, TopicError> {
        let (full, sn) = self.service_name(topic.domain(), topic.name())?;
        LatestReader::open(&self.node, full, &sn, topic.stale_ns())
    }

    fn sender<T: Message>(&self, topic: &QueueTopic<T>) -> Result<QueueSender<T>, TopicError> {
        let (full, sn) = self.service_name(topic.domain(), topic.name())?;
        QueueSender::open(&self.node, full, &sn, source_id(&self.process))
    }

    fn receiver<T: Message>(&self, topic: &QueueTopic<T>) -> Result<QueueReceiver<T>, TopicError> {
        let (full, sn) = self.service_name(topic.domain(), topic.name())?;
        QueueReceiver::open(&self.node, full, &sn)
    }

    fn notifier(&self, topic: &EventTopic) -> Result<Notifier, TopicError> {
        let (full, sn) = self.service_name(topic.domain(), topic.name())?;
        Notifier::open(&self.node, full, &sn)
    }

    fn listener(&self, topic: &EventTopic) -> Result<Listener, TopicError> {
        let (full, sn) = self.service_name(topic.domain(), topic.name())?;
        Listener::open(&self.node, full, &sn)
    }
}

/// iceoryx2 logs at Error unless `IOX2_LOG_LEVEL` says otherwise: its warning that no config
/// file was loaded (we use its defaults on purpose) would otherwise open every process's log.
pub(crate) fn quiet_iceoryx2() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| set_log_level_from_env_or(LogLevel::Error));
}

/// Maps an iceoryx2 port-creation error to a [`TopicError::Port`] naming the topic and port.
pub(crate) fn port_error<'a, E: std::error::Error + Send + Sync + 'static>(
    topic: &'a str,
    port: &'static str,
) -> impl FnOnce(E) -> TopicError + 'a {
    move |e| TopicError::Port {
        topic: topic.to_owned(),
        port,
        source: Box::new(e),
    }
}

/// Maps an iceoryx2 transfer error to a [`TopicError::Transfer`] naming the topic.
pub(crate) fn transfer_error<E: std::error::Error + Send + Sync + 'static>(
    topic: &str,
    op: &'static str,
    e: E,
) -> TopicError {
    TopicError::Transfer {
        topic: topic.to_owned(),
        op,
        source: Box::new(e),
    }
}

/// Attempts (1 ms apart) to open a service another process is creating.
pub(crate) const CREATION_RETRIES: usize = 1000;

/// A service that would neither open nor be created within [`CREATION_RETRIES`] attempts.
#[derive(Debug, thiserror::Error)]
#[error(
    "the service kept appearing and disappearing, or stayed half-created, for {CREATION_RETRIES} \
     attempts (another process creating and removing it, or one that died creating it?)"
)]
pub struct Unsettled {
    /// The last error seen.
    #[source]
    pub last: Option<TransportError>,
}
