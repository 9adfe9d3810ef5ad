//! The ROS 2 adapter: everything that knows DDS, QoS and topic names lives here.
//!
//! - `run.rs`: the node itself: create, declare, run (unmanaged or managed), shut down;
//!   `app.rs`: the lifecycle steps (configure, activate, deactivate, cleanup);
//!   `lifecycle.rs`: the lifecycle state machine; `lifecycle_services.rs`: its services.
//! - `args.rs`: `--ros-args` parsing; `names.rs`: name resolution and remaps.
//! - `parameters.rs`: the parameters as the ROS parameter services show them (values,
//!   descriptors from the table, the rules for a change); `parameter_services.rs` serves them
//!   and announces changes on /parameter_events.
//! - `discovery.rs`: ROS_AUTOMATIC_DISCOVERY_RANGE and friends, as far as rustdds can;
//!   `security.rs`: ROS_SECURITY_* (not supported: Enforce refuses to start).
//! - `qos.rs`: the named QoS profiles every endpoint takes.
//! - `subscriptions.rs`: the one input loop (back-pressure, never loss); `work.rs`: the
//!   work items the worker takes and the bounded backlogs they wait in.
//! - `worker.rs`: the thread that owns the pipeline; `services.rs`: prune_map and
//!   end_session; `diagnostics.rs`: /diagnostics.
//! - `rosout.rs`: the node's log records on /rosout.
//! - `output.rs`: the latched outputs in paced parts; `ros_types.rs`: the glue between the
//!   generated message types and ros2-client.

mod app;
pub mod args;
mod diagnostics;
mod discovery;
pub mod lifecycle;
mod lifecycle_services;
pub mod names;
mod output;
mod parameter_services;
mod parameters;
mod qos;
mod qos_check;
mod ros_types;
mod rosout;
pub mod run;
mod security;
mod services;
mod subscriptions;
mod work;
mod worker;

pub use ros_types::type_name;
