//! The ROS 2 adapter: everything that knows DDS, QoS and topic names lives here.
//!
//! `args.rs` parses `--ros-args`; `run.rs` is the node (subscriptions, services, diagnostics,
//! the worker that owns the pipeline); `output.rs` sends the latched outputs in paced parts;
//! `ros_types.rs` is the glue between the generated message types and ros2-client.

pub mod args;
mod output;
mod ros_types;
pub mod run;

pub use ros_types::type_name;
