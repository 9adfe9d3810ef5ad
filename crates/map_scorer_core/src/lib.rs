//! The pure core of map_scorer: everything that turns timestamped poses and matched-landmark
//! scans into per-landmark predictors, labels, a persistence estimate, a fitted score and a
//! selection, after Berrio, Ward, Worrall and Nebot, "Identifying robust landmarks in
//! feature-based maps".
//!
//! Sans-IO, as `quinn-proto` is under `quinn`: nothing here reads a file, a socket or the
//! clock, and the crate depends on none of tokio, ros2-client or mcap (scripts/check-layers.sh
//! holds it to that). The adapters in the `map_scorer` crate (the ROS 2 node, bag replay,
//! the CLI) feed it events and carry out what it returns.
//!
//! - [`core`]: the event-driven state machine (sessions, accumulators, the prior map, the
//!   persistence evidence) and its parameters.
//! - [`persistence`]: the persistence posterior (is a landmark still there?).
//! - [`model`]: the score model (standardised predictors, the cross-validated elastic net).
//! - [`selection`]: which landmarks the localiser keeps (density thresholds, prune modes,
//!   the rails, the coverage floor, the selection in force).
//! - [`scoring`]: a session end's work on top of them: fit, score, select.
//! - [`association`]: which map landmark each detection of a scan comes from (the
//!   Mahalanobis gate and a global assignment), for the node and the evaluation alike.
//! - [`frames`]: poses and scans brought into the map frame through the transform tree.
//! - [`tf`]: a transform buffer with tf2's semantics (chains, interpolation, no
//!   extrapolation, statics).
//! - [`rng`]: the one seeded generator.

#![deny(missing_docs)]

pub mod association;
pub mod core;
pub mod frames;
pub mod model;
pub mod persistence;
pub mod rng;
pub mod scoring;
pub mod selection;
pub mod tf;
