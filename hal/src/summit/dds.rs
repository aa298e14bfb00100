//! The DDS side of the Summit's ROS 2 interface, shared by the base backend and the simulated
//! driver: a participant on a domain, a topic with ROS 2's name (`rt/` + the ROS name) and DDS
//! type name, a writer or a reader with the QoS the Robotnik driver uses (reliable, volatile,
//! keep-last), on the transport's interface when one is named; a take that names the samples
//! that did not decode, and a watch that names peers announcing another type on our topics.

use dust_dds::builtin_topics::{
    PublicationBuiltinTopicData, SubscriptionBuiltinTopicData, DCPS_PUBLICATION, DCPS_SUBSCRIPTION,
};
use dust_dds::configuration::DustDdsConfigurationBuilder;
use dust_dds::domain::domain_participant::DomainParticipant;
use dust_dds::domain::domain_participant_factory::DomainParticipantFactory;
use dust_dds::infrastructure::listener::NO_LISTENER;
use dust_dds::infrastructure::qos::{DataReaderQos, DataWriterQos, QosKind};
use dust_dds::infrastructure::qos_policy::{
    HistoryQosPolicy, HistoryQosPolicyKind, ReliabilityQosPolicy, ReliabilityQosPolicyKind,
};
use dust_dds::infrastructure::sample_info::{SampleStateKind, ANY_INSTANCE_STATE, ANY_SAMPLE_STATE, ANY_VIEW_STATE};
use dust_dds::infrastructure::status::NO_STATUS;
use dust_dds::infrastructure::time::{Duration, DurationKind, Time};
use dust_dds::publication::data_writer::DataWriter;
use dust_dds::subscription::data_reader::DataReader;
use dust_dds::topic_definition::topic::Topic;
use dust_dds::xtypes::type_support::TypeSupport;

/// Where the ROS 2 graph is.
#[derive(Debug, Clone, PartialEq)]
pub struct Ros2Config {
    /// `ROS_DOMAIN_ID`.
    pub domain_id: i32,
    /// The velocity command's ROS topic.
    pub cmd_vel: String,
    /// The odometry's ROS topic.
    pub odom: String,
    /// The network interface DDS uses (`None`: the transport's choice).
    pub interface: Option<String>,
}

impl Default for Ros2Config {
    /// Robotnik's topics on domain 0.
    fn default() -> Self {
        Self {
            domain_id: 0,
            cmd_vel: "robotnik_base_control/cmd_vel".into(),
            odom: "robotnik_base_control/odom".into(),
            interface: None,
        }
    }
}

/// A DDS call that failed, naming what it was for.
#[derive(Debug, Clone, thiserror::Error)]
#[error("DDS: {what}: {reason}")]
pub struct DdsError {
    /// What was being made.
    pub what: String,
    /// dust_dds's error.
    pub reason: String,
}

fn dds<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> DdsError {
    let what = what.into();
    move |e| DdsError {
        what,
        reason: format!("{e:?}"),
    }
}

/// ROS 2's DDS topic name of a ROS topic: `rt/` and the name without its leading slash.
pub fn dds_topic_name(ros_topic: &str) -> String {
    format!("rt/{}", ros_topic.trim_start_matches('/'))
}

/// A participant on `cfg`'s domain. It announces its endpoints without XTypes type
/// information, as ROS 2's middleware does: peers match them by topic and type name.
pub fn participant(cfg: &Ros2Config) -> Result<DomainParticipant, DdsError> {
    let factory = DomainParticipantFactory::get_instance();
    let configuration = DustDdsConfigurationBuilder::new()
        .enable_type_information(false)
        .build()
        .map_err(dds("configuration"))?;
    *factory.get_mut_configuration() = configuration;
    if let Some(i) = &cfg.interface {
        factory.get_mut_transport().set_interface_name(Some(i.clone()));
    }
    factory
        .create_participant(cfg.domain_id, QosKind::Default, NO_LISTENER, NO_STATUS)
        .map_err(dds(format!("participant on domain {}", cfg.domain_id)))
}

/// The driver's QoS: reliable (blocking a write at most 1 ms), keeping the last `depth`.
fn driver_qos(depth: u32) -> (ReliabilityQosPolicy, HistoryQosPolicy) {
    (
        ReliabilityQosPolicy {
            kind: ReliabilityQosPolicyKind::Reliable,
            max_blocking_time: DurationKind::Finite(Duration::new(0, 1_000_000)),
        },
        HistoryQosPolicy {
            kind: HistoryQosPolicyKind::KeepLast(depth),
        },
    )
}

/// The DDS topic of ROS topic `ros_topic` with type `T` named `type_name`, and its DDS name.
fn topic<T: TypeSupport>(p: &DomainParticipant, ros_topic: &str, type_name: &str) -> Result<(Topic, String), DdsError> {
    let name = dds_topic_name(ros_topic);
    let topic = p
        .create_topic::<T>(&name, type_name, QosKind::Default, NO_LISTENER, NO_STATUS)
        .map_err(dds(format!("topic {name}")))?;
    Ok((topic, name))
}

/// A writer of `T` on ROS topic `ros_topic` with type name `type_name`, keeping the last
/// `depth` samples.
pub fn writer<T>(p: &DomainParticipant, ros_topic: &str, type_name: &str, depth: u32) -> Result<DataWriter<T>, DdsError>
where
    T: TypeSupport + Send + 'static,
{
    let (topic, name) = topic::<T>(p, ros_topic, type_name)?;
    let (reliability, history) = driver_qos(depth);
    let qos = DataWriterQos {
        reliability,
        history,
        ..Default::default()
    };
    p.create_publisher(QosKind::Default, NO_LISTENER, NO_STATUS)
        .map_err(dds("publisher"))?
        .create_datawriter::<T>(&topic, QosKind::Specific(qos), NO_LISTENER, NO_STATUS)
        .map_err(dds(format!("writer on {name}")))
}

/// A reader of `T` on ROS topic `ros_topic` with type name `type_name`, keeping the last
/// `depth` samples.
pub fn reader<T>(p: &DomainParticipant, ros_topic: &str, type_name: &str, depth: u32) -> Result<DataReader<T>, DdsError>
where
    T: TypeSupport + Send + 'static,
{
    let (topic, name) = topic::<T>(p, ros_topic, type_name)?;
    let (reliability, history) = driver_qos(depth);
    let qos = DataReaderQos {
        reliability,
        history,
        ..Default::default()
    };
    p.create_subscriber(QosKind::Default, NO_LISTENER, NO_STATUS)
        .map_err(dds("subscriber"))?
        .create_datareader::<T>(&topic, QosKind::Specific(qos), NO_LISTENER, NO_STATUS)
        .map_err(dds(format!("reader on {name}")))
}

/// A DDS time (seconds and nanoseconds since the epoch, as DDS source timestamps are) in ns.
pub fn time_ns(t: &Time) -> u64 {
    (t.sec().max(0) as u64) * 1_000_000_000 + t.nanosec() as u64
}

/// A time in ns since the epoch as a DDS time.
pub fn ns_time(ns: u64) -> Time {
    Time::new((ns / 1_000_000_000) as i32, (ns % 1_000_000_000) as u32)
}

/// What one take gave.
#[derive(Debug)]
pub struct Taken<T> {
    /// The samples that decoded, each with its source timestamp (ns since the epoch on the
    /// writer's clock; 0 when the writer sent none).
    pub samples: Vec<(T, u64)>,
    /// Samples that carried data that does not decode as `T` (malformed CDR, or a peer's type
    /// of the same name with other fields).
    pub malformed: u64,
}

/// Takes up to `max` samples from `reader`.
pub fn take<T: TypeSupport + Send + 'static>(reader: &DataReader<T>, max: i32) -> Result<Taken<T>, DdsError> {
    let got = reader
        .take(max, ANY_SAMPLE_STATE, ANY_VIEW_STATE, ANY_INSTANCE_STATE)
        .or_else(|e| match e {
            dust_dds::infrastructure::error::DdsError::NoData => Ok(Vec::new()),
            e => Err(e),
        })
        .map_err(dds("take"))?;
    let mut taken = Taken {
        samples: Vec::with_capacity(got.len()),
        malformed: 0,
    };
    for s in got {
        match s.data {
            Some(d) => taken
                .samples
                .push((d, s.sample_info.source_timestamp.as_ref().map_or(0, time_ns))),
            // A sample that said it had data: its bytes did not decode.
            None if s.sample_info.valid_data => taken.malformed += 1,
            None => {}
        }
    }
    Ok(taken)
}

/// A peer's endpoint on one of our topics that announces another type: DDS never matches it, so
/// without this its data would simply not arrive.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TypeMismatch {
    /// `"writer"` or `"reader"`.
    pub endpoint: &'static str,
    /// The DDS topic.
    pub topic: String,
    /// The type it announces.
    pub announced: String,
    /// The type we use.
    pub expected: &'static str,
}

impl std::fmt::Display for TypeMismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "a peer's {} on {} announces the type {}, not {}: it is not matched",
            self.endpoint, self.topic, self.announced, self.expected
        )
    }
}

/// Whether the `n`th occurrence of a repeated warning is logged: the first, then every
/// hundredth, so a peer that sends nothing but garbage is named without flooding the log.
pub fn log_now_and_then(n: u64) -> bool {
    n == 1 || n.is_multiple_of(100)
}

/// The participant's built-in reader of discovery topic `name`.
fn builtin_reader<T: TypeSupport + Send + 'static>(
    p: &DomainParticipant,
    name: &str,
) -> Result<DataReader<T>, DdsError> {
    p.get_builtin_subscriber()
        .lookup_datareader::<T>(name)
        .map_err(dds(format!("the built-in reader of {name}")))?
        .ok_or_else(|| DdsError {
            what: format!("the built-in reader of {name}"),
            reason: "none".into(),
        })
}

/// Watches discovery for peers whose endpoints on our topics announce another type name.
pub struct PeerTypeWatch {
    publications: DataReader<PublicationBuiltinTopicData>,
    subscriptions: DataReader<SubscriptionBuiltinTopicData>,
    topics: Vec<(String, &'static str)>,
}

impl PeerTypeWatch {
    /// A watch on `p`'s discovery for the ROS topics `topics`, each with its type name.
    pub fn new(p: &DomainParticipant, topics: &[(&str, &'static str)]) -> Result<Self, DdsError> {
        Ok(Self {
            publications: builtin_reader(p, DCPS_PUBLICATION)?,
            subscriptions: builtin_reader(p, DCPS_SUBSCRIPTION)?,
            topics: topics.iter().map(|(t, ty)| (dds_topic_name(t), *ty)).collect(),
        })
    }

    fn judge(&self, endpoint: &'static str, topic: &str, announced: &str) -> Option<TypeMismatch> {
        let (_, expected) = self.topics.iter().find(|(t, _)| t == topic)?;
        (announced != *expected).then(|| TypeMismatch {
            endpoint,
            topic: topic.to_string(),
            announced: announced.to_string(),
            expected,
        })
    }

    /// The endpoints discovered since the last call that announce another type on our topics.
    pub fn poll(&self) -> Vec<TypeMismatch> {
        let new = [SampleStateKind::NotRead];
        let mut found = Vec::new();
        if let Ok(samples) = self.publications.read(64, &new, ANY_VIEW_STATE, ANY_INSTANCE_STATE) {
            found.extend(
                samples
                    .into_iter()
                    .filter_map(|s| s.data)
                    .filter_map(|d| self.judge("writer", d.topic_name(), d.get_type_name())),
            );
        }
        if let Ok(samples) = self.subscriptions.read(64, &new, ANY_VIEW_STATE, ANY_INSTANCE_STATE) {
            found.extend(
                samples
                    .into_iter()
                    .filter_map(|s| s.data)
                    .filter_map(|d| self.judge("reader", d.topic_name(), d.get_type_name())),
            );
        }
        found
    }
}
