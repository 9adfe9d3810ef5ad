//! Which landmarks the localiser keeps: the selection rule over the scores, the safety rails
//! that bound what any rule may discard, the operator's pins, and the decision each landmark
//! ends up with. Pure computation, like the model it follows.
//!
//! - `density.rs`: the score density (MATLAB's `ksdensity` bandwidth) and the threshold rules
//!   (the paper's, and the robust one that ignores minor peaks);
//! - `modes.rs`: the prune modes (auto, drop fraction, keep count) and the ranking;
//! - `decision.rs`: the per-landmark decision and its precedence.

pub mod coverage;
pub mod decision;
pub mod density;
pub mod modes;

pub use decision::Decision;
