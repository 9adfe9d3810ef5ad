//! map_scorer keeps a vehicle's landmark map honest.
//!
//! It implements, and goes beyond, Berrio, Ward, Worrall and Nebot, "Identifying robust
//! landmarks in feature-based maps": per-landmark predictors accumulated from a localiser's
//! matched landmarks, labels from how often each landmark is re-observed across drives, a
//! cross-validated elastic-net score, and a density threshold that selects the robust ones.
//!
//! The crate is one pipeline with many doors (see ARCHITECTURE.md): a pure core fed with
//! timestamped events (the `map_scorer_core` crate), and thin adapters around it (the ROS 2
//! node, bag replay, the CLI; the simulator and the evaluation are `map_scorer_lab`). See [`msgs`] for the generated ROS 2
//! message types with their CDR codec and schemas.

#![deny(missing_docs)]

// The pure core and the lab are crates of their own (crates/): their modules keep their
// paths here (`map_scorer::core`, `map_scorer::sim`, ...).
pub use map_scorer_core::{
    association, core, frames, model, persistence, rng, scoring, selection, tf,
};
pub use map_scorer_lab::{demo, eval, plot, sim};

pub mod bag;
pub mod cli;
pub mod convert;
pub mod eval_io;
pub mod export;
pub mod logging;
pub mod mapfile;
pub mod merge;
pub mod msgs;
pub mod node;
pub mod outputs;
pub mod params;
pub mod pipeline;
pub mod replay;
pub mod router;
pub mod store;
pub mod tables;
pub mod topics;
