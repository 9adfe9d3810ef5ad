//! ROS 2 message types and their CDR codec.
//!
//! Every type here is generated at build time from an interface definition: our own
//! `map_scorer_msgs` package in `msg/`, and the standard definitions we use, vendored verbatim
//! from ROS 2 Jazzy under `src/msgs/ros_defs/`. Each type implements [`RosMessage`]: it knows
//! its ROS name (`geometry_msgs/msg/Point`), its DDS type name
//! (`geometry_msgs::msg::dds_::Point_`), its definition and its full `ros2msg` schema (as
//! rosbag2 writes it into a bag), and encodes and decodes itself as CDR through [`cdr`].
//!
//! ```
//! use map_scorer::msgs::{geometry_msgs::Point, RosMessage};
//! let p = Point { x: 1.0, y: 2.0, z: 0.0 };
//! let bytes = p.to_cdr();
//! assert_eq!(&bytes[..4], &[0, 1, 0, 0]); // CDR little-endian
//! assert_eq!(Point::from_cdr(&bytes).unwrap(), p);
//! assert_eq!(Point::ROS_NAME, "geometry_msgs/msg/Point");
//! ```

pub mod cdr;
pub mod idl;

use serde::de::DeserializeOwned;
use serde::Serialize;

include!(concat!(env!("OUT_DIR"), "/interfaces.rs"));

/// A field of a message as its definition declares it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldInfo {
    /// The field name.
    pub name: &'static str,
    /// The type as written, normalised (`float64[36]`, `map_scorer_msgs/Landmark[]`).
    pub ros_type: &'static str,
}

/// A ROS 2 message type with its names, definitions and CDR codec.
pub trait RosMessage:
    Serialize + DeserializeOwned + Clone + std::fmt::Debug + PartialEq + Default + Send + Sync + 'static
{
    /// `pkg/msg/Type` (services' parts: `pkg/srv/Type_Request`).
    const ROS_NAME: &'static str;
    /// `pkg::msg::dds_::Type_`, the type name DDS endpoints must agree on.
    const DDS_TYPE_NAME: &'static str;
    /// The definition text of this type alone, as in its file.
    const DEFINITION: &'static str;
    /// The full `ros2msg` schema: the definition, then each dependency after a separator.
    const SCHEMA: &'static str;
    /// The fields in wire order.
    const FIELDS: &'static [FieldInfo];

    /// Encodes as a CDR little-endian payload, encapsulation header included.
    fn to_cdr(&self) -> Vec<u8> {
        // Generated types hold only what CDR can carry, so encoding cannot fail.
        cdr::to_vec(self).expect("generated message types always encode")
    }

    /// Decodes a CDR payload (header included; little- or big-endian).
    fn from_cdr(payload: &[u8]) -> Result<Self, cdr::CdrError> {
        cdr::from_slice(payload)
    }
}

/// A ROS 2 service type: a request and a response message.
pub trait RosService {
    /// The request message.
    type Request: RosMessage;
    /// The response message.
    type Response: RosMessage;
    /// `pkg/srv/Type`.
    const ROS_NAME: &'static str;
}

/// Something done once per message type; see [`visit_all_types`].
pub trait TypeVisitor {
    /// Called with each type in turn.
    fn visit<T: RosMessage>(&mut self);
}

/// The names of every message type the crate knows, in a stable order.
pub fn all_type_names() -> Vec<&'static str> {
    struct Names(Vec<&'static str>);
    impl TypeVisitor for Names {
        fn visit<T: RosMessage>(&mut self) {
            self.0.push(T::ROS_NAME);
        }
    }
    let mut names = Names(Vec::new());
    visit_all_types(&mut names);
    names.0
}
