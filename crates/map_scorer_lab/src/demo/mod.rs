//! The demo's domain logic, kept out of `cli/` so that it is plain, tested library code: the
//! CLI's `demo` command only builds the stages' inputs and writes files, while everything it
//! measures and states is computed here.
//!
//! `growth` compares the candidates the weeks proposed with the world's new objects, `truth` compares a selection with the simulator's ground truth (precision and recall of
//! the discarded landmarks), `history` restores the state week by week to follow the removed
//! landmarks' labels and scores, and `report` holds the typed summary.json and the text of
//! report.md. Like `eval`, this module does no I/O and reads no clock: the caller passes the
//! state's records and the elapsed time in.

pub mod growth;
pub mod history;
pub mod markdown;
pub mod report;
pub mod truth;

use crate::eval::association::AssociationCounts;
use crate::eval::ekf::EkfParams;
use crate::eval::{localise, AssociationMode, Drive, EvalMap};
use history::Proposal;

/// How the held-out drives localise with the landmarks `kept` of `map`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapFigures {
    /// The largest sigma_max over the drives, metres.
    pub sigma_max_m: f64,
    /// The largest position error over the drives, metres.
    pub max_error_m: f64,
    /// The largest of the drives' position RMSEs (the worst drive's), metres.
    pub rmse_m: f64,
    /// The filter's wrong associations over all drives' judged associations (pooled: each
    /// association weighs the same); NaN with the localiser's matches or no ground truth.
    pub wrong_association_rate: f64,
}

/// The held-out drives localised with the landmarks `kept` of `map` in `mode`.
pub fn map_figures(
    drives: &[Drive],
    map: &EvalMap,
    kept: &[bool],
    ekf: &EkfParams,
    mode: AssociationMode,
) -> MapFigures {
    let mut counts = AssociationCounts::default();
    let mut figures = MapFigures {
        sigma_max_m: 0.0,
        max_error_m: 0.0,
        rmse_m: 0.0,
        wrong_association_rate: f64::NAN,
    };
    for m in drives.iter().map(|d| localise(d, map, kept, ekf, mode)) {
        figures.sigma_max_m = figures.sigma_max_m.max(m.sigma_max_m);
        figures.max_error_m = figures.max_error_m.max(m.max_error_m);
        figures.rmse_m = figures.rmse_m.max(m.rmse_m);
        counts.judged += m.association.judged;
        counts.wrong += m.association.wrong;
    }
    figures.wrong_association_rate = counts.wrong_rate();
    figures
}

/// `map` and its `kept` with `proposals` appended, kept (what a localiser loads once they are
/// accepted).
pub fn with_proposals(
    map: &EvalMap,
    kept: &[bool],
    proposals: &[Proposal],
) -> (EvalMap, Vec<bool>) {
    let mut grown = map.clone();
    let mut grown_kept = kept.to_vec();
    for p in proposals {
        grown.ids.push(p.id);
        grown.positions.push(p.position);
        grown.classes.push(p.class);
        grown.score.push(f64::NAN);
        if !grown.vanished.is_empty() {
            grown.vanished.push(false);
        }
        grown.baseline.push(f64::NAN);
        grown_kept.push(true);
    }
    (grown, grown_kept)
}
