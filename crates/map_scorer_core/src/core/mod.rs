//! The scoring core: a pure, deterministic state machine fed with timestamped events.
//!
//! No I/O, no clock, no tokio, no ros2-client: the live node, bag replay and the simulator
//! all drive the same [`Core`], so the same messages give the same result through any door.
//!
//! - [`events`]: what goes in (prior map, poses, matched scans), with stamps in nanoseconds.
//! - [`session`]: one drive: reordering by stamp, scan-to-pose association, the trail.
//! - [`active_map`]: the localiser's active map, and which landmarks a session may expose.
//! - [`accumulator`]: per-landmark predictor accumulators (Berrio et al., Section III-A),
//!   mergeable across sessions, and the predictor row with its label.
//! - [`landmarks`]: the prior map, its history and the concentration ratio Cr_n.
//! - [`sensor`]: what a sensor could have seen (its footprint at a pose).
//! - [`bins`], [`spatial`]: bearing bins and the grid index behind the radius queries.
//! - [`trail_cells`], [`exposure`]: what the coverage floor needs from the sessions (where
//!   the trails went; which landmarks were matched recently), derived, never stored.

pub mod accumulator;
pub mod active_map;
pub mod bins;
pub mod candidates;
pub mod engine;
pub mod events;
pub mod evidence;
pub mod exposure;
pub mod landmarks;
pub mod params;
pub mod sensor;
pub mod session;
pub mod spatial;
#[cfg(test)]
pub(crate) mod test_drives;
pub mod trail_cells;

pub use accumulator::{LandmarkAccumulator, LandmarkPredictors};
pub use active_map::{ActiveMap, ActiveMapStatus, ActiveMapUpdate};
pub use engine::{
    CandidateRow, Core, CoreOutput, DiscardReason, MergedParts, MergedView, RestoreError, Sessions,
};
pub use events::{
    LandmarkClass, Match, Pose, PriorLandmark, RawDetection, Scan, Stamp, NANOS_PER_SEC,
};
pub use landmarks::{LandmarkInfo, MapUpdate};
pub use params::{AssociationSource, CoreParams, LabelMode, ParamError};
pub use sensor::SensorModel;
pub use session::{
    AssociatedScan, AssociationTally, DataQuality, SessionCounts, SessionId, SessionRecord,
    UnassociatedDetection,
};
