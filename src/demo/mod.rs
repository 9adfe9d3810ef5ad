//! The demo's domain logic, kept out of `cli/` so that it is plain, tested library code: the
//! CLI's `demo` command only builds the stages' inputs and writes files, while everything it
//! measures and states is computed here.
//!
//! `truth` compares a selection with the simulator's ground truth (precision and recall of
//! the discarded landmarks), `history` restores the state week by week to follow the removed
//! landmarks' labels and scores, and `report` holds the typed summary.json and the text of
//! report.md. Like `eval`, this module does no I/O and reads no clock: the caller passes the
//! state's records and the elapsed time in.

pub mod history;
pub mod markdown;
pub mod report;
pub mod truth;

use crate::eval::ekf::EkfParams;
use crate::eval::{localise, AssociationMode, Drive, EvalMap};

/// The worst held-out drive with the landmarks `kept` of `map`: its largest sigma_max and
/// its largest position error, metres (each the maximum over the drives).
pub fn worst_drive(
    drives: &[Drive],
    map: &EvalMap,
    kept: &[bool],
    ekf: &EkfParams,
    mode: AssociationMode,
) -> (f64, f64) {
    drives
        .iter()
        .map(|d| localise(d, map, kept, ekf, mode))
        .fold((0.0f64, 0.0f64), |(s, e), m| {
            (s.max(m.sigma_max_m), e.max(m.max_error_m))
        })
}
