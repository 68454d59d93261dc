//! Raw CDR DDS writers: publish already-encoded ROS messages (from a bag) byte for byte, as
//! `ros2 bag play` does, with any type name and QoS.

use ros2_client::qos::QosProfile;
use ros2_client::{Context, MessageTypeName};
use rustdds::bytes::Bytes;
use rustdds::no_key::{DataWriter, SerializerAdapter};
use rustdds::{DataWriterStatus, QosPolicies, RepresentationIdentifier, StatusEvented};

use crate::node::NodeError;

/// One CDR message body (little-endian), without its 4-byte encapsulation header.
#[derive(Debug, Clone)]
pub struct RawCdr(pub Bytes);

impl RawCdr {
    /// Strips the encapsulation header; `None` unless the buffer is little-endian plain CDR.
    pub fn from_encapsulated(cdr: &[u8]) -> Option<RawCdr> {
        if cdr.len() < 4 || cdr[0..2] != o3dsim_msgs::cdr::CDR_LE_HEADER[0..2] {
            return None;
        }
        Some(RawCdr(Bytes::copy_from_slice(&cdr[4..])))
    }
}

/// Serializer adapter that hands the bytes through (RustDDS writes the CDR_LE header).
pub struct RawCdrAdapter;

impl SerializerAdapter<RawCdr> for RawCdrAdapter {
    type Error = std::convert::Infallible;
    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }
    fn to_bytes(value: &RawCdr) -> Result<Bytes, Self::Error> {
        Ok(value.0.clone())
    }
}

/// A DDS writer of pre-encoded messages on one ROS topic.
pub struct RawWriter {
    writer: DataWriter<RawCdr, RawCdrAdapter>,
    matched: std::cell::Cell<i32>,
    /// Fully qualified ROS topic name.
    pub topic: String,
}

/// Splits `pkg/msg/Type` (or `pkg/Type`) into a ros2-client type name.
pub fn type_name_of(ros_type: &str) -> Option<MessageTypeName> {
    let parts: Vec<&str> = ros_type.split('/').collect();
    match parts.as_slice() {
        [pkg, _, ty] | [pkg, ty] if !pkg.is_empty() && !ty.is_empty() => Some(MessageTypeName::new(pkg, ty)),
        _ => None,
    }
}

impl RawWriter {
    /// A writer for ROS topic `topic` (absolute, e.g. `/tf`) of ROS type `ros_type`.
    pub fn new(context: &Context, topic: &str, ros_type: &str, qos: &QosProfile) -> Result<Self, NodeError> {
        let ty = type_name_of(ros_type)
            .ok_or_else(|| NodeError::Name { name: ros_type.into(), why: "not pkg/msg/Type".into() })?;
        let dds_name = format!("rt{}", if topic.starts_with('/') { topic.to_string() } else { format!("/{topic}") });
        let t = context
            .create_topic(dds_name, ty, qos)
            .map_err(|e| NodeError::Dds { what: "topic", message: format!("{e:?}") })?;
        let dds_qos: QosPolicies = qos.into();
        let publisher = context
            .domain_participant()
            .create_publisher(&dds_qos)
            .map_err(|e| NodeError::Dds { what: "publisher", message: format!("{e:?}") })?;
        let writer = publisher
            .create_datawriter_no_key::<RawCdr, RawCdrAdapter>(&t, Some(dds_qos))
            .map_err(|e| NodeError::Dds { what: "writer", message: format!("{e:?}") })?;
        Ok(Self { writer, matched: std::cell::Cell::new(0), topic: topic.to_string() })
    }

    /// Publishes one message body.
    pub fn write(&self, msg: RawCdr) -> Result<(), NodeError> {
        self.writer.write(msg, None).map_err(|e| NodeError::Dds { what: "write", message: format!("{e:?}") })
    }

    /// Subscriptions matched so far.
    pub fn matched_subscriptions(&self) -> usize {
        while let Some(status) = self.writer.try_recv_status() {
            if let DataWriterStatus::PublicationMatched { current, .. } = status {
                self.matched.set(current.count());
            }
        }
        self.matched.get().max(0) as usize
    }
}
