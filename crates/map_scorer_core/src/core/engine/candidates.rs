//! The core's candidates (see `core/candidates.rs`): the completed sessions' sightings kept
//! in session order, folded as they come (refolded from the start, when next read, after one
//! came out of order, a restore or a merge), and the rows the adapters publish.

use super::Core;
use crate::core::accumulator::LandmarkPredictors;
use crate::core::candidates::{Candidate, FoldGeometry, Sightings};
use crate::core::landmarks::LandmarkInfo;
use crate::core::session::SessionKey;
use crate::persistence::{persistence, Persistence, PersistenceParams, SessionEvidence};

/// A candidate as the outputs show it: its predictors (scored by the landmarks' model),
/// persistence and whether it is proposed.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateRow {
    /// Its id.
    pub id: u64,
    /// The class of its detections.
    pub class: crate::core::events::LandmarkClass,
    /// The mean of its detections, metres.
    pub position: [f64; 2],
    /// Sessions that detected it.
    pub sessions_detected: u32,
    /// Its predictor row (its label: the sessions that detected it over those that had it
    /// in reach).
    pub predictors: LandmarkPredictors,
    /// Its persistence estimate.
    pub persistence: Persistence,
    /// Frames that detected it over frames that had it in reach (see
    /// [`Candidate::detection_rate`]).
    pub detection_rate: f64,
    /// A landmark of the latest prior map, not judged vanished, within the candidate radius.
    /// Information, not a bar to the proposal: a landmark's detections that the association
    /// missed make a candidate here too, but at a detection rate far under the proposal's
    /// (at most 0.12 over the demo's seeds 1-5, against 0.3), while a pole put up 0.3 m from
    /// a removed one, which the localiser then matches to the stale landmark and keeps
    /// standing, makes one at 0.42 (seed 3): a proposal with `shadowed_by` set is most
    /// likely that landmark, moved.
    pub shadowed_by: Option<u64>,
    /// Whether it meets the proposal rule.
    pub proposed: bool,
}

impl Core {
    fn fold_geometry(&self) -> FoldGeometry {
        FoldGeometry {
            sensors: self.params.sensors.clone(),
            radius: self.params.trajectory_radius_m,
            bins: self.timing.bins,
            observe_gap: self.timing.observe_gap,
            edges: self.timing.edges.clone(),
        }
    }

    /// Keeps a completed session's sightings and folds them when they come in session
    /// order; otherwise marks the candidates for a refold ([`Core::settle_candidates`]).
    pub(super) fn add_sightings(&mut self, key: SessionKey, sightings: &Sightings) {
        if sightings.is_empty() {
            return;
        }
        let in_order = !self.candidates_stale
            && self
                .candidates
                .last_session()
                .is_none_or(|last| *last < key);
        if in_order {
            let g = self.fold_geometry();
            self.candidates
                .fold(&key, sightings, &self.params.candidates, &g);
        } else {
            self.candidates_stale = true;
        }
        self.sightings.insert(key, sightings.clone());
    }

    /// Refolds the candidates from the first session when they are stale.
    fn settle_candidates(&mut self) {
        if !self.candidates_stale {
            return;
        }
        let g = self.fold_geometry();
        let mut set = crate::core::candidates::CandidateSet::default();
        for (key, s) in &self.sightings {
            set.fold(key, s, &self.params.candidates, &g);
        }
        self.candidates = set;
        self.candidates_stale = false;
    }

    /// The candidates of the completed sessions, in founding order (folding them first when
    /// they are stale: hence `&mut`).
    pub fn candidates(&mut self) -> &[Candidate] {
        self.settle_candidates();
        self.candidates.all()
    }

    /// The completed sessions' sightings, by session.
    pub fn sightings(&self) -> &std::collections::BTreeMap<SessionKey, Sightings> {
        &self.sightings
    }

    /// Every live candidate's row: predictors, persistence (the landmarks' model, from the
    /// state's first session to its latest), detection rate and the proposal rule, over the
    /// completed sessions. A landmark near a candidate stands unless its own persistence
    /// (the completed sessions') judges it vanished.
    pub fn candidate_rows(&mut self, params: &PersistenceParams) -> Vec<CandidateRow> {
        self.settle_candidates();
        let landmark_persistence = self.persistence(params, super::Sessions::Completed);
        let c = &self.params.candidates;
        let starts = self.exposure.parts().0.iter().map(|k| k.0);
        let origin = starts.clone().min().unwrap_or(0);
        let now = starts.max().unwrap_or(0);
        let infos = self.table.all();
        let mut rows: Vec<CandidateRow> = self
            .candidates
            .all()
            .iter()
            .filter(|cand| !cand.forgotten && self.table.index(cand.id).is_none())
            .map(|cand| {
                let evidence: Vec<SessionEvidence> = cand
                    .evidence
                    .iter()
                    .map(|e| SessionEvidence {
                        start: e.start,
                        in_reach: e.in_reach,
                        matched: e.detected,
                    })
                    .collect();
                let estimate = persistence(&evidence, origin, now, params);
                let info = LandmarkInfo {
                    id: cand.id,
                    class: cand.class,
                    position: [cand.position[0], cand.position[1], 0.0],
                    in_latest_map: false,
                    map_stamp: None,
                };
                let cr = self
                    .table
                    .concentration_at(cand.position, self.params.neighbour_radius_m);
                let predictors = LandmarkPredictors::compute(
                    &info,
                    &cand.accumulator,
                    cr,
                    self.params.bearing_bin_deg,
                    self.session_count,
                    self.params.label_mode,
                );
                let mut shadowed_by: Option<(f64, u64)> = None;
                let p = cand.position;
                self.table.grid().within(p[0], p[1], c.radius_m, |i, d| {
                    let l = &infos[i as usize];
                    let standing = landmark_persistence
                        .get(i as usize)
                        .is_none_or(|e| !e.vanished(params.persistence_min));
                    if l.in_latest_map
                        && standing
                        && shadowed_by.is_none_or(|(bd, bid)| d < bd || (d == bd && l.id < bid))
                    {
                        shadowed_by = Some((d, l.id));
                    }
                });
                let detection_rate = cand.detection_rate(c.min_sessions);
                let proposed = cand.sessions_detected() >= c.min_sessions
                    && estimate.probability >= c.min_persistence
                    && detection_rate >= c.min_detection_rate;
                CandidateRow {
                    id: cand.id,
                    class: cand.class,
                    position: cand.position,
                    sessions_detected: cand.sessions_detected(),
                    predictors,
                    persistence: estimate,
                    detection_rate,
                    shadowed_by: shadowed_by.map(|(_, id)| id),
                    proposed,
                }
            })
            .collect();
        one_proposal_per_object(&mut rows, c.radius_m);
        rows
    }
}

/// Of proposed candidates of one class within `radius` of each other, only the one with the
/// most detections (then the lowest id) stays proposed. The clustering can split one object
/// in two when two candidates founded more than the radius apart drift together; proposing
/// both would put the object twice into a localiser's map, where its detections then match
/// either (on the camera demo, seed 5, such a pair 0.21 m apart made the held-out weeks'
/// largest error 7% worse). Merging the candidates themselves chains and loses real poles
/// (see `CandidateSet::fold`); this touches the proposals only.
fn one_proposal_per_object(rows: &mut [CandidateRow], radius: f64) {
    let mut order: Vec<usize> = (0..rows.len()).filter(|&i| rows[i].proposed).collect();
    order.sort_by_key(|&i| (std::cmp::Reverse(rows[i].predictors.detections), rows[i].id));
    let mut kept: Vec<usize> = Vec::new();
    for i in order {
        let duplicate = kept.iter().any(|&k| {
            rows[k].class == rows[i].class
                && (rows[k].position[0] - rows[i].position[0])
                    .hypot(rows[k].position[1] - rows[i].position[1])
                    <= radius
        });
        if duplicate {
            rows[i].proposed = false;
        } else {
            kept.push(i);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::events::LandmarkClass;

    fn row(id: u64, class: LandmarkClass, x: f64, detections: u64) -> CandidateRow {
        CandidateRow {
            id,
            class,
            position: [x, 0.0],
            sessions_detected: 3,
            predictors: LandmarkPredictors {
                id,
                class,
                position: [x, 0.0, 0.0],
                in_latest_map: false,
                detections,
                spanned_angle_deg: 0.0,
                track_length_m: 0.0,
                detection_area_m2: 0.0,
                possible_spanned_angle_deg: 0.0,
                concentration_ratio: 0.0,
                cr_x_detections: 0.0,
                distance_observed_m: 0.0,
                sessions_observed: 3,
                sessions_exposed: 3,
                empirical_probability: 1.0,
            },
            persistence: Persistence::NONE,
            detection_rate: 1.0,
            shadowed_by: None,
            proposed: true,
        }
    }

    #[test]
    fn an_object_split_in_two_is_proposed_once_two_objects_stay_two() {
        use LandmarkClass::{Corner, Pole};
        let mut rows = vec![
            row(1, Pole, 0.0, 40),
            // The same pole, split: fewer detections, 0.21 m away.
            row(2, Pole, 0.21, 90),
            // Another pole 0.6 m from the first.
            row(3, Pole, -0.6, 10),
            // A corner at the pole's place is another object.
            row(4, Corner, 0.1, 5),
        ];
        let mut unproposed = row(5, Pole, 0.1, 500);
        unproposed.proposed = false;
        rows.push(unproposed);
        one_proposal_per_object(&mut rows, 0.5);
        let proposed: Vec<u64> = rows.iter().filter(|r| r.proposed).map(|r| r.id).collect();
        // The one with more detections stays; an unproposed candidate suppresses nothing.
        assert_eq!(proposed, [2, 3, 4]);
    }
}
