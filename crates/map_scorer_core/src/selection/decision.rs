//! The decision behind each landmark's `kept` flag, as published in ScoredLandmark.decision
//! (the `DECISION_*` constants of `msg/msg/ScoredLandmark.msg`) and written to scored_map.csv.
//!
//! Candidates (see `core::candidates`) take the last two: `proposed` or `added`; a
//! candidate that is neither is `unknown`.
//!
//! Precedence, highest first: the operator's pins, then a vanished landmark (persistence),
//! then a landmark no longer in the prior map, then the coverage floor, then the drop cap,
//! then the score.

use serde::{Deserialize, Serialize};

/// Why a landmark is kept or dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum Decision {
    /// No selection has been made (no scores yet).
    Unknown = 0,
    /// Kept by the selection rule or prune mode in force.
    KeptScore = 1,
    /// Dropped by the rule, re-admitted so a stretch of road keeps its coverage floor.
    KeptCoverage = 2,
    /// Dropped by the rule, kept because the auto selection may drop no more than the cap.
    KeptCap = 3,
    /// Pinned by an operator to be kept.
    KeptOperator = 4,
    /// Dropped by the selection rule or prune mode in force.
    DroppedScore = 5,
    /// Pinned by an operator to be dropped.
    DroppedOperator = 6,
    /// Known from an earlier prior map but not in the latest one.
    NotInMap = 7,
    /// Judged gone from the world (persistence).
    DroppedVanished = 8,
    /// A candidate that meets the proposal rule, not (yet) in the pruned map.
    Proposed = 9,
    /// A candidate accepted into the pruned map (by `prune_map` or `candidate_policy: add`).
    Added = 10,
}

impl Decision {
    /// Every decision, in the order of its code.
    pub const ALL: [Decision; 11] = [
        Decision::Unknown,
        Decision::KeptScore,
        Decision::KeptCoverage,
        Decision::KeptCap,
        Decision::KeptOperator,
        Decision::DroppedScore,
        Decision::DroppedOperator,
        Decision::NotInMap,
        Decision::DroppedVanished,
        Decision::Proposed,
        Decision::Added,
    ];

    /// The message constant's value.
    pub fn code(self) -> u8 {
        self as u8
    }

    /// The decision of a message constant's value.
    pub fn from_code(code: u8) -> Option<Decision> {
        Decision::ALL.get(code as usize).copied()
    }

    /// Whether the landmark goes into the pruned map.
    pub fn kept(self) -> bool {
        matches!(
            self,
            Decision::KeptScore
                | Decision::KeptCoverage
                | Decision::KeptCap
                | Decision::KeptOperator
                | Decision::Added
        )
    }

    /// The name in CSV files, summary.json and `state inspect`: the constant's name in lower
    /// case without the `DECISION_` prefix.
    pub fn name(self) -> &'static str {
        match self {
            Decision::Unknown => "unknown",
            Decision::KeptScore => "kept_score",
            Decision::KeptCoverage => "kept_coverage",
            Decision::KeptCap => "kept_cap",
            Decision::KeptOperator => "kept_operator",
            Decision::DroppedScore => "dropped_score",
            Decision::DroppedOperator => "dropped_operator",
            Decision::NotInMap => "not_in_map",
            Decision::DroppedVanished => "dropped_vanished",
            Decision::Proposed => "proposed",
            Decision::Added => "added",
        }
    }

    /// The decision of a name (see [`Decision::name`]).
    pub fn from_name(name: &str) -> Option<Decision> {
        Decision::ALL.into_iter().find(|d| d.name() == name)
    }
}

/// Counts per decision name, every name present (zero included); a JSON object in
/// summary.json and `state inspect`.
pub fn counts(decisions: &[Decision]) -> std::collections::BTreeMap<String, u64> {
    let mut counts: std::collections::BTreeMap<String, u64> = Decision::ALL
        .iter()
        .map(|d| (d.name().to_string(), 0))
        .collect();
    for d in decisions {
        *counts.get_mut(d.name()).expect("every name is present") += 1;
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_names_and_kept_agree() {
        for (i, d) in Decision::ALL.into_iter().enumerate() {
            assert_eq!(d.code() as usize, i);
            assert_eq!(Decision::from_code(d.code()), Some(d));
            assert_eq!(Decision::from_name(d.name()), Some(d));
            assert_eq!(
                d.kept(),
                d.name().starts_with("kept_") || d == Decision::Added
            );
            let json = serde_json::to_string(&d).unwrap();
            assert_eq!(json, format!("\"{}\"", d.name()));
        }
        assert_eq!(Decision::from_code(11), None);
    }
}
