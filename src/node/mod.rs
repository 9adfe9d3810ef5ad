//! The ROS 2 adapter: everything that knows DDS, QoS and topic names lives here.
//!
//! For now it holds the glue between the generated message types and ros2-client; the live
//! node itself (parameters, topics, services, diagnostics) lands with its own issue.

pub mod args;
mod ros_types;
pub mod run;

pub use ros_types::type_name;
