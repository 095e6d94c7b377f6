//! ROS 2 over DDS with `ros2-client` (RustDDS): a participant in a domain, one ROS node, topics with the
//! standard mangling (`/a/b` is the DDS topic `rt/a/b`, `pkg/Msg` the DDS type `pkg::msg::dds_::Msg_`),
//! and the QoS of each endpoint set explicitly.

use crate::msg::RosType;
use ros2_client::dds::rustdds;
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile};
use serde::Serialize;

/// Why the DDS side cannot be set up or used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    /// A topic or node name is not a valid ROS 2 name.
    #[error("`{0}` is not a valid ROS 2 name: {1}")]
    Name(String, String),
    /// The DDS participant, topic, reader or writer cannot be created.
    #[error("cannot create the DDS {0}: {1}")]
    Create(&'static str, String),
    /// A message cannot be written.
    #[error("cannot publish on {0}: {1}")]
    Write(String, String),
}

/// Default `sensor_msgs/Image` topic.
pub const IMAGE_TOPIC: &str = "/camera/image_raw";
/// Default `sensor_msgs/CameraInfo` topic.
pub const CAMERA_INFO_TOPIC: &str = "/camera/camera_info";
/// Default `geometry_msgs/TwistStamped` topic (MoveIt Servo's).
pub const TWIST_TOPIC: &str = "/servo_node/delta_twist_cmds";
/// Default status topic (`std_msgs/String`, JSON).
pub const STATUS_TOPIC: &str = "/servograsp/status";

/// The topics the servo node and the simulated cell share: what one publishes the other reads.
#[derive(Debug, Clone, PartialEq)]
pub struct Topics {
    /// `sensor_msgs/Image`: the camera's frames.
    pub image: String,
    /// `sensor_msgs/CameraInfo`: the camera's intrinsics and distortion.
    pub camera_info: String,
    /// `geometry_msgs/TwistStamped`: the gripper's body twist in G.
    pub twist: String,
    /// `std_msgs/String`: the servo's status (JSON).
    pub status: String,
}

impl Default for Topics {
    fn default() -> Self {
        Self {
            image: IMAGE_TOPIC.into(),
            camera_info: CAMERA_INFO_TOPIC.into(),
            twist: TWIST_TOPIC.into(),
            status: STATUS_TOPIC.into(),
        }
    }
}

/// Sensor data: best effort, keep last 5, volatile. A best-effort reader matches both best-effort
/// (camera drivers' sensor-data QoS) and reliable writers.
pub const SENSOR_QOS: QosProfile = QosProfile::subscription_default()
    .reliability_best_effort()
    .durability(Durability::Volatile)
    .history(History::KeepLast { depth: 5 });

/// Commands and status: reliable, keep last 10, volatile (set explicitly: `QosProfile::default()` is best
/// effort and `publisher_default()` keeps 1).
pub const COMMAND_QOS: QosProfile = QosProfile::publisher_default()
    .reliability_reliable(WhenFull::DEFAULT)
    .durability(Durability::Volatile)
    .history(History::KeepLast { depth: 10 });

/// Images published by the simulated camera: best effort, keep last 2 (as a camera driver's sensor QoS).
pub const CAMERA_QOS: QosProfile = QosProfile::publisher_default()
    .reliability_best_effort()
    .durability(Durability::Volatile)
    .history(History::KeepLast { depth: 2 });

/// A writer that can wait for its readers' acknowledgements (a plain DDS writer on the ROS topic).
pub type AckedWriter<M> = rustdds::no_key::DataWriterCdr<M>;

/// One ROS 2 node in one DDS domain.
pub struct Wire {
    context: Context,
    node: Node,
}

impl std::fmt::Debug for Wire {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Wire").field("node", &self.node.fully_qualified_name()).finish()
    }
}

fn topic_name(topic: &str) -> Result<Name, WireError> {
    Name::parse(topic).map_err(|e| WireError::Name(topic.into(), format!("{e:?}")))
}

impl Wire {
    /// Joins DDS domain `domain` as the ROS node `/<name>`.
    pub fn new(name: &str, domain: u16) -> Result<Self, WireError> {
        let context = Context::with_options(ContextOptions::new().domain_id(domain))
            .map_err(|e| WireError::Create("participant", format!("{e:?}")))?;
        let node_name =
            NodeName::new("/", name).map_err(|e| WireError::Name(name.into(), format!("{e:?}")))?;
        let node = context
            .new_node(node_name, NodeOptions::new().enable_rosout(false))
            .map_err(|e| WireError::Create("node", format!("{e:?}")))?;
        Ok(Self { context, node })
    }

    fn topic<M: RosType>(&mut self, topic: &str, qos: &QosProfile) -> Result<rustdds::Topic, WireError> {
        self.node
            .create_topic(&topic_name(topic)?, MessageTypeName::new(M::PACKAGE, M::NAME), qos)
            .map_err(|e| WireError::Create("topic", format!("{topic}: {e:?}")))
    }

    /// A subscription to `topic` with `qos`.
    pub fn subscription<M: RosType + 'static>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<ros2_client::Subscription<M>, WireError> {
        let t = self.topic::<M>(topic, qos)?;
        self.node
            .create_subscription::<M>(&t, Some(qos.clone()))
            .map_err(|e| WireError::Create("reader", format!("{topic}: {e:?}")))
    }

    /// A publisher on `topic` with `qos`.
    pub fn publisher<M: RosType + Serialize>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<ros2_client::Publisher<M>, WireError> {
        let t = self.topic::<M>(topic, qos)?;
        self.node
            .create_publisher::<M>(&t, Some(qos.clone()))
            .map_err(|e| WireError::Create("writer", format!("{topic}: {e:?}")))
    }

    /// A writer on `topic` with `qos` whose acknowledgements can be awaited
    /// ([`rustdds::no_key::DataWriter::wait_for_acknowledgments`]); `ros2-client`'s `Publisher` does not
    /// expose it, so this is a plain DDS writer on the same ROS topic and type.
    pub fn acked_writer<M: RosType + Serialize>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> Result<AckedWriter<M>, WireError> {
        let t = self.topic::<M>(topic, qos)?;
        let dds_qos = rustdds::QosPolicies::from(qos);
        let publisher = self
            .context
            .domain_participant()
            .create_publisher(&dds_qos)
            .map_err(|e| WireError::Create("publisher", format!("{e:?}")))?;
        publisher
            .create_datawriter_no_key_cdr::<M>(&t, Some(dds_qos))
            .map_err(|e| WireError::Create("writer", format!("{topic}: {e:?}")))
    }
}

/// Writes `msg` on an acknowledged writer, stamping the DDS source time now.
pub fn write<M: Serialize + std::fmt::Debug>(
    w: &AckedWriter<M>,
    msg: M,
    topic: &str,
) -> Result<(), WireError> {
    w.write(msg, Some(rustdds::Timestamp::now()))
        .map_err(|e| WireError::Write(topic.into(), format!("{e:?}")))
}

/// Publishes `msg`.
pub fn publish<M: Serialize + std::fmt::Debug>(
    p: &ros2_client::Publisher<M>,
    msg: M,
    topic: &str,
) -> Result<(), WireError> {
    p.publish(msg).map_err(|e| WireError::Write(topic.into(), format!("{e:?}")))
}

/// The DDS topic and type names of a ROS topic and message type (the standard mangling).
pub fn dds_names<M: RosType>(topic: &str) -> Result<(String, String), WireError> {
    let name = topic_name(topic)?;
    let node = NodeName::new("/", "n").map_err(|e| WireError::Name("n".into(), format!("{e:?}")))?;
    Ok((name.to_dds_name("rt", &node, ""), MessageTypeName::new(M::PACKAGE, M::NAME).dds_msg_type()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{CameraInfo, Image, TwistStamped};

    #[test]
    fn names_are_mangled_as_ros_2_does() {
        assert_eq!(
            dds_names::<TwistStamped>("/servo_node/delta_twist_cmds").unwrap(),
            (
                "rt/servo_node/delta_twist_cmds".to_string(),
                "geometry_msgs::msg::dds_::TwistStamped_".to_string()
            )
        );
        assert_eq!(dds_names::<Image>("/camera/image_raw").unwrap().1, "sensor_msgs::msg::dds_::Image_");
        assert_eq!(dds_names::<CameraInfo>("/cam/info").unwrap().0, "rt/cam/info");
        assert!(dds_names::<Image>("/bad//name").is_err());
    }
}
