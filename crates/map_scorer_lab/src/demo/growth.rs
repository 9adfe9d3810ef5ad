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
