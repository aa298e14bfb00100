//! The DDS side of the Summit's ROS 2 interface, shared by the base backend and the simulated
//! driver: a participant on a domain, a topic with ROS 2's name (`rt/` + the ROS name) and DDS
//! type name, a writer or a reader with the QoS the Robotnik driver uses (reliable, volatile,
//! keep-last), on the transport's interface when one is named.

use dust_dds::configuration::DustDdsConfigurationBuilder;
use dust_dds::domain::domain_participant::DomainParticipant;
use dust_dds::domain::domain_participant_factory::DomainParticipantFactory;
use dust_dds::infrastructure::listener::NO_LISTENER;
use dust_dds::infrastructure::qos::{DataReaderQos, DataWriterQos, QosKind};
use dust_dds::infrastructure::qos_policy::{
    HistoryQosPolicy, HistoryQosPolicyKind, ReliabilityQosPolicy, ReliabilityQosPolicyKind,
};
use dust_dds::infrastructure::status::NO_STATUS;
use dust_dds::infrastructure::time::{Duration, DurationKind};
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
