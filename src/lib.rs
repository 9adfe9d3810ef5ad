//! map_scorer keeps a vehicle's landmark map honest.
//!
//! It implements, and goes beyond, Berrio, Ward, Worrall and Nebot, "Identifying robust
//! landmarks in feature-based maps": per-landmark predictors accumulated from a localiser's
//! matched landmarks, labels from how often each landmark is re-observed across drives, a
//! cross-validated elastic-net score, and a density threshold that selects the robust ones.
//!
//! The crate is one pipeline with many doors (see ARCHITECTURE.md): a pure core fed with
//! timestamped events, and thin adapters around it (the ROS 2 node, bag replay, the
//! simulator, the CLI). See [`msgs`] for the generated ROS 2
//! message types with their CDR codec and schemas.

#![deny(missing_docs)]

pub mod bag;
pub mod cli;
pub mod convert;
pub mod core;
pub mod demo;
pub mod eval;
pub mod export;
pub mod logging;
pub mod mapfile;
pub mod merge;
pub mod model;
pub mod msgs;
pub mod node;
pub mod outputs;
pub mod params;
pub mod pipeline;
pub mod plot;
pub mod replay;
pub mod rng;
pub mod router;
pub mod selection;
pub mod sim;
pub mod store;
pub mod tables;
pub mod topics;
