//! The lab of map_scorer: the built-in data set and what measures the method on it, pure and
//! seeded like the core they run on.
//!
//! - [`sim`]: the simulated campus (world, weekly drives, detector, localiser).
//! - [`eval`]: the paper's drop-rate evaluation (an EKF localising on a pruned map).
//! - [`demo`]: the demo's domain logic (ground truth, week-by-week history, summary.json and
//!   report.md).
//! - [`plot`]: PNG charts without a system font.
//!
//! It depends on `map_scorer_core` only; the `map_scorer` crate's CLI writes the bags and
//! files these produce.

#![deny(missing_docs)]

// The core's modules under the names the lab's code uses (`crate::core::...`).
use map_scorer_core::{association, core, model, rng, scoring, selection};

pub mod demo;
pub mod eval;
pub mod plot;
pub mod sim;
