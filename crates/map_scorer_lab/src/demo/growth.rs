//! The map's growth against the simulator's ground truth: which candidates the training
//! weeks proposed, and whether they are the world's new permanent objects.
//!
//! After the construction, some removed poles are put up again nearby (the world's statics
//! with an `added_week`); the prior map holds none of them. A proposal is matched to the
//! nearest world object of its class within [`MATCH_RADIUS_M`]: a new permanent object (a
//! re-erected pole, or another static the prior map lacks) makes it a true proposal, an
//! object the map holds makes it a duplicate (the landmark's own detections that the
//! association missed), and no object at all makes it a transient: a car parked near a
//! mapping-day spot, a person, clutter (the weeks' situational features are not world
//! objects).

use super::history::{History, Proposal};
use crate::core::LandmarkClass;
use crate::sim::{Kind, Simulation};
use serde::Serialize;
use std::collections::BTreeMap;

/// A proposal within this of an object is taken for it, metres (the default candidate
/// radius: a candidate's position is the mean of many detections, well inside it).
pub const MATCH_RADIUS_M: f64 = 0.5;

/// What a proposal turned out to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProposalTruth {
    /// A permanent object the prior map lacks (index into the world's objects).
    New(usize),
    /// An object the prior map holds.
    Duplicate(usize),
    /// No object: something that comes and goes.
    Transient,
}

/// The growth figures of summary.json.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Growth {
    /// Re-erected poles the world has.
    pub reerected: usize,
    /// Candidates the last training week proposes.
    pub proposed: usize,
    /// Of the re-erected poles, the share proposed by the last training week (null: none
    /// re-erected).
    #[serde(serialize_with = "crate::scoring::nan_as_null::serialize")]
    pub added_recall: f64,
    /// Of the last week's proposals, the share that are new permanent objects (null: none
    /// proposed).
    #[serde(serialize_with = "crate::scoring::nan_as_null::serialize")]
    pub added_precision: f64,
    /// Per re-erected pole (its world object index): the training sessions from its
    /// erection until it was first proposed, that session included (null: never).
    pub proposal_delay_sessions: BTreeMap<String, Option<u32>>,
    /// The median of `proposal_delay_sessions` (a never counts as longer than any delay;
    /// null when the median is a never or there is no re-erected pole).
    pub median_proposal_delay_sessions: Option<f64>,
    /// Last week's proposals that are no object at all.
    pub transients_proposed: usize,
    /// Last week's proposals that are objects the map already holds.
    pub duplicates_proposed: usize,
}

/// Classifies proposals against `sim`'s world.
pub struct GrowthTruth<'s> {
    sim: &'s Simulation,
    mapped: Vec<bool>,
}

impl<'s> GrowthTruth<'s> {
    /// The truth of `sim`.
    pub fn new(sim: &'s Simulation) -> GrowthTruth<'s> {
        let mut mapped = vec![false; sim.world.objects.len()];
        for m in &sim.map {
            mapped[m.object] = true;
        }
        GrowthTruth { sim, mapped }
    }

    /// What `p` is (see the module doc).
    pub fn classify(&self, p: &Proposal) -> ProposalTruth {
        let nearest = self
            .sim
            .world
            .objects
            .iter()
            .filter(|o| o.class() == p.class)
            .map(|o| {
                let d = (o.position[0] - p.position[0]).hypot(o.position[1] - p.position[1]);
                (d, o.index)
            })
            .filter(|(d, _)| *d <= MATCH_RADIUS_M)
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        match nearest {
            None => ProposalTruth::Transient,
            Some((_, i)) if self.mapped[i] => ProposalTruth::Duplicate(i),
            Some((_, i)) if self.sim.world.objects[i].kind == Kind::Static => ProposalTruth::New(i),
            // An unmapped transient or removed object of the mapping day.
            Some(_) => ProposalTruth::Transient,
        }
    }

    /// The re-erected poles: (object index, the week it went up).
    pub fn reerected(&self) -> Vec<(usize, u32)> {
        self.sim
            .world
            .objects
            .iter()
            .filter(|o| o.class() == LandmarkClass::Pole)
            .filter_map(|o| o.added_week.map(|w| (o.index, w)))
            .collect()
    }

    /// The growth figures of `history`'s proposals.
    pub fn figures(&self, history: &History) -> Growth {
        let reerected = self.reerected();
        let classified: Vec<Vec<ProposalTruth>> = history
            .proposed
            .iter()
            .map(|week| week.iter().map(|p| self.classify(p)).collect())
            .collect();
        let last: &[ProposalTruth] = classified.last().map_or(&[], |v| v.as_slice());
        let found_last = |object: usize| last.contains(&ProposalTruth::New(object));
        let recalled = reerected.iter().filter(|(o, _)| found_last(*o)).count();
        let true_new = last
            .iter()
            .filter(|t| matches!(t, ProposalTruth::New(_)))
            .count();
        let mut delays = BTreeMap::new();
        let mut delay_values = Vec::new();
        for &(object, added) in &reerected {
            let since: Vec<usize> = (0..history.weeks.len())
                .filter(|&k| history.weeks[k] >= added)
                .collect();
            let delay = since
                .iter()
                .position(|&k| classified[k].contains(&ProposalTruth::New(object)))
                .map(|p| p as u32 + 1);
            delays.insert(object.to_string(), delay);
            delay_values.push((object as u64, delay));
        }
        Growth {
            reerected: reerected.len(),
            proposed: last.len(),
            added_recall: ratio(recalled, reerected.len()),
            added_precision: ratio(true_new, last.len()),
            proposal_delay_sessions: delays,
            median_proposal_delay_sessions: super::history::median_delay(&delay_values),
            transients_proposed: last
                .iter()
                .filter(|t| **t == ProposalTruth::Transient)
                .count(),
            duplicates_proposed: last
                .iter()
                .filter(|t| matches!(t, ProposalTruth::Duplicate(_)))
                .count(),
        }
    }
}

fn ratio(num: usize, den: usize) -> f64 {
    if den == 0 {
        f64::NAN
    } else {
        num as f64 / den as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::SimConfig;

    #[test]
    fn proposals_are_judged_by_the_world_and_delays_count_from_the_erection() {
        // Expected: with proposals at the first re-erected pole from its erection week + 2
        // on, at a mapped static and far from everything in the last week: recall 1/n,
        // precision 1/3, one duplicate, one transient, delay 3 for the first pole and
        // never for the others (the median a never unless only one pole).
        let sim = Simulation::new(SimConfig::default());
        let truth = GrowthTruth::new(&sim);
        let poles = truth.reerected();
        assert!(!poles.is_empty());
        let (first, erected) = poles[0];
        let at = |p: [f64; 2]| Proposal {
            id: 1 << 52,
            class: LandmarkClass::Pole,
            position: [p[0] + 0.1, p[1] - 0.1],
        };
        let pole = at(sim.world.objects[first].position);
        let mapped = sim
            .map
            .iter()
            .find(|m| m.kind == Kind::Static && m.class == LandmarkClass::Pole)
            .unwrap();
        let duplicate = at(sim.world.objects[mapped.object].position);
        let nowhere = at([-1000.0, -1000.0]);
        assert_eq!(truth.classify(&pole), ProposalTruth::New(first));
        assert_eq!(
            truth.classify(&duplicate),
            ProposalTruth::Duplicate(mapped.object)
        );
        assert_eq!(truth.classify(&nowhere), ProposalTruth::Transient);
        // A corner proposal at the pole is not the pole.
        let corner = Proposal {
            class: LandmarkClass::Corner,
            ..pole
        };
        assert_ne!(truth.classify(&corner), ProposalTruth::New(first));

        let weeks: Vec<u32> = (1..=erected + 5).collect();
        let proposed: Vec<Vec<Proposal>> = weeks
            .iter()
            .map(|&w| {
                let mut v = Vec::new();
                if w >= erected + 2 {
                    v.push(pole);
                }
                if w == erected + 5 {
                    v.extend([duplicate, nowhere]);
                }
                v
            })
            .collect();
        let history = History {
            weeks,
            proposed,
            ..Default::default()
        };
        let g = truth.figures(&history);
        assert_eq!(g.reerected, poles.len());
        assert_eq!(g.proposed, 3);
        assert_eq!(g.added_recall, 1.0 / poles.len() as f64);
        assert_eq!(g.added_precision, 1.0 / 3.0);
        assert_eq!((g.transients_proposed, g.duplicates_proposed), (1, 1));
        assert_eq!(g.proposal_delay_sessions[&first.to_string()], Some(3));
        for &(other, _) in &poles[1..] {
            assert_eq!(g.proposal_delay_sessions[&other.to_string()], None);
        }
        let expected_median = (poles.len() == 1).then_some(3.0);
        assert_eq!(g.median_proposal_delay_sessions, expected_median);
        // Nothing proposed: precision undefined, recall 0.
        let empty = truth.figures(&History {
            weeks: vec![1],
            proposed: vec![Vec::new()],
            ..Default::default()
        });
        assert!(empty.added_precision.is_nan());
        assert_eq!(empty.added_recall, 0.0);
    }
}
