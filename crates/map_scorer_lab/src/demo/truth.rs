//! How a selection compares with the simulator's ground truth. The demo's claims (the
//! score discards the transients and only them, and whether it caught the construction)
//! are precision and recall of the discarded landmarks against each landmark's true kind;
//! they live here, not in the CLI, so that they are tested on their own.

use crate::core::LandmarkPredictors;
use crate::sim::{Kind, Simulation};
use std::collections::HashMap;

/// The true kind of every landmark of a map and the week the removed ones went.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Truth {
    kinds: HashMap<u64, Kind>,
    construction_week: Option<u32>,
}

/// How many landmarks of each kind the map holds (summary.json's `truth`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct TruthCounts {
    /// Removed at the construction week.
    pub removed: usize,
    /// Present every week.
    #[serde(rename = "static")]
    pub statics: usize,
    /// Seen in the mapping drive, rarely or never again.
    pub transient: usize,
}

impl Truth {
    /// From (id, kind, week removed) per landmark; the construction week is that of the
    /// first removed landmark listed (the simulator removes all of them in one week).
    pub fn new(entries: impl IntoIterator<Item = (u64, Kind, Option<u32>)>) -> Truth {
        let mut truth = Truth::default();
        for (id, kind, removed_week) in entries {
            truth.kinds.insert(id, kind);
            truth.construction_week = truth.construction_week.or(removed_week);
        }
        truth
    }

    /// The ground truth of a simulation's prior map.
    pub fn from_simulation(sim: &Simulation) -> Truth {
        Truth::new(sim.map.iter().map(|m| (m.id, m.kind, m.removed_week)))
    }

    /// The kind of `id`; a landmark the truth does not know counts as static (a discarded
    /// unknown landmark is a false discard).
    pub fn kind(&self, id: u64) -> Kind {
        self.kinds.get(&id).copied().unwrap_or(Kind::Static)
    }

    /// The removed landmarks' ids, ascending.
    pub fn removed_ids(&self) -> Vec<u64> {
        let mut ids: Vec<u64> = self
            .kinds
            .iter()
            .filter(|(_, k)| **k == Kind::Removed)
            .map(|(id, _)| *id)
            .collect();
        ids.sort_unstable();
        ids
    }

    /// The week the removed landmarks went (None when there are none).
    pub fn construction_week(&self) -> Option<u32> {
        self.construction_week
    }

    /// Landmarks of each kind.
    pub fn counts(&self) -> TruthCounts {
        let count = |k: Kind| self.kinds.values().filter(|v| **v == k).count();
        TruthCounts {
            removed: count(Kind::Removed),
            statics: count(Kind::Static),
            transient: count(Kind::Transient),
        }
    }
}

/// How a kept/discarded split compares with the ground truth. A ratio with nothing to
/// count (no discards, no transients, no removed landmarks) is NaN.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Split {
    /// Landmarks discarded.
    pub discarded: usize,
    /// Of the discarded, the fraction truly transient or removed.
    pub discard_precision: f64,
    /// Of the truly transient, the fraction discarded.
    pub discard_recall: f64,
    /// Of the removed, the fraction discarded.
    pub removed_recall: f64,
    /// Static landmarks discarded.
    pub statics_discarded: usize,
}

/// Precision and recall of the split `kept` (one flag per row) against the ground truth.
pub fn split(rows: &[LandmarkPredictors], kept: &[bool], truth: &Truth) -> Split {
    let (mut discarded, mut discarded_bad) = (0usize, 0usize);
    let (mut transient, mut transient_hit, mut removed, mut removed_hit) = (0, 0, 0, 0);
    for (row, kept) in rows.iter().zip(kept) {
        let kind = truth.kind(row.id);
        if !kept {
            discarded += 1;
            discarded_bad += (kind != Kind::Static) as usize;
        }
        match kind {
            Kind::Transient => {
                transient += 1;
                transient_hit += (!kept) as usize;
            }
            Kind::Removed => {
                removed += 1;
                removed_hit += (!kept) as usize;
            }
            Kind::Static => {}
        }
    }
    Split {
        discarded,
        discard_precision: ratio(discarded_bad, discarded),
        discard_recall: ratio(transient_hit, transient),
        removed_recall: ratio(removed_hit, removed),
        statics_discarded: discarded - discarded_bad,
    }
}

fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        f64::NAN
    } else {
        a as f64 / b as f64
    }
}

/// The trivial rule the transient checks are measured against: keep exactly the landmarks
/// detected in some training week (one flag per row).
pub fn trivial_rule(rows: &[LandmarkPredictors]) -> Vec<bool> {
    rows.iter().map(|r| r.detections > 0).collect()
}

/// The week a session covers, from its source name: the simulator names its bags
/// `week_NN`, so `week_07` is week 7 (and a bare number is its own week); None for any
/// other name.
pub fn week_of_source(source: &str) -> Option<u32> {
    source.trim_start_matches("week_").parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(id: u64, detections: u64) -> LandmarkPredictors {
        LandmarkPredictors {
            id,
            class: crate::core::LandmarkClass::Pole,
            position: [0.0; 3],
            in_latest_map: true,
            detections,
            spanned_angle_deg: 0.0,
            track_length_m: 0.0,
            detection_area_m2: 0.0,
            possible_spanned_angle_deg: 0.0,
            concentration_ratio: 0.0,
            cr_x_detections: 0.0,
            distance_observed_m: 0.0,
            sessions_observed: 0,
            sessions_exposed: 0,
            empirical_probability: f64::NAN,
        }
    }

    fn truth() -> Truth {
        Truth::new([
            (1, Kind::Static, None),
            (2, Kind::Static, None),
            (3, Kind::Transient, None),
            (4, Kind::Transient, None),
            (5, Kind::Removed, Some(11)),
            (6, Kind::Removed, Some(11)),
        ])
    }

    #[test]
    fn split_counts_precision_and_recall_per_kind() {
        let rows: Vec<_> = (1..=6).map(|id| row(id, 1)).collect();
        // Discard one static, one transient, one removed.
        let kept = [false, true, false, true, false, true];
        let s = split(&rows, &kept, &truth());
        assert_eq!(s.discarded, 3);
        assert_eq!(s.statics_discarded, 1);
        assert!((s.discard_precision - 2.0 / 3.0).abs() < 1e-15);
        assert_eq!(s.discard_recall, 0.5);
        assert_eq!(s.removed_recall, 0.5);
    }

    #[test]
    fn nothing_to_count_is_nan_and_unknown_ids_are_static() {
        let rows = vec![row(1, 0), row(99, 0)];
        let s = split(&rows, &[true, false], &truth());
        assert_eq!((s.discarded, s.statics_discarded), (1, 1));
        assert_eq!(s.discard_precision, 0.0);
        assert!(s.discard_recall.is_nan() && s.removed_recall.is_nan());
        let none = split(&rows, &[true, true], &truth());
        assert!(none.discard_precision.is_nan());
    }

    #[test]
    fn truth_counts_removed_ids_and_construction_week() {
        let t = truth();
        assert_eq!(
            t.counts(),
            TruthCounts {
                removed: 2,
                statics: 2,
                transient: 2
            }
        );
        assert_eq!(t.removed_ids(), vec![5, 6]);
        assert_eq!(t.construction_week(), Some(11));
        assert_eq!(Truth::default().construction_week(), None);
        assert_eq!(t.kind(42), Kind::Static);
    }

    #[test]
    fn the_trivial_rule_keeps_what_was_detected() {
        assert_eq!(trivial_rule(&[row(1, 0), row(2, 3)]), vec![false, true]);
    }

    #[test]
    fn week_numbers_come_from_the_bag_names() {
        assert_eq!(week_of_source("week_07"), Some(7));
        assert_eq!(week_of_source("week_21"), Some(21));
        assert_eq!(week_of_source("12"), Some(12));
        assert_eq!(week_of_source("drive_3"), None);
        assert_eq!(week_of_source("week_"), None);
    }
}
