//! The selection in force: the prune mode an operator last asked for, the landmarks they
//! pinned and the candidates (new landmarks) they accepted or rejected. It is stored in the
//! state (`selection.json`) and re-applied to the new scores at every session end, refit and
//! restart, so a decision sticks until it is changed: a prune_map call sets it, mode auto
//! returns to the automatic selection, pins stay until cleared. A candidate's acceptance or
//! rejection stays until the other replaces it: `clear_pins` clears the landmarks' pins
//! only, so that clearing a map's pins never brings back a candidate an operator turned down.

use super::modes::PruneMode;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

/// The prune mode and pins in force.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectionInForce {
    /// The mode (and its argument).
    #[serde(with = "stored_mode")]
    pub mode: PruneMode,
    /// Ids an operator pinned to be kept, whatever their score.
    pub keep_ids: BTreeSet<u64>,
    /// Ids an operator pinned to be dropped, whatever their score.
    pub drop_ids: BTreeSet<u64>,
    /// Candidate ids an operator accepted: in the pruned map as `added` while the candidate
    /// lives and is not judged vanished.
    #[serde(default)]
    pub accepted_candidates: BTreeSet<u64>,
    /// Candidate ids an operator rejected: never proposed nor added again.
    #[serde(default)]
    pub rejected_candidates: BTreeSet<u64>,
}

impl Default for SelectionInForce {
    fn default() -> Self {
        SelectionInForce {
            mode: PruneMode::Auto,
            keep_ids: BTreeSet::new(),
            drop_ids: BTreeSet::new(),
            accepted_candidates: BTreeSet::new(),
            rejected_candidates: BTreeSet::new(),
        }
    }
}

/// What happens to a candidate that meets the proposal rule (`candidate_policy`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CandidatePolicy {
    /// Published as `proposed`; it joins the pruned map only when an operator accepts it.
    #[default]
    Propose,
    /// It joins the pruned map as `added` by itself.
    Add,
}

impl CandidatePolicy {
    /// Its parameter spelling.
    pub fn name(self) -> &'static str {
        match self {
            CandidatePolicy::Propose => "propose",
            CandidatePolicy::Add => "add",
        }
    }
}

impl std::str::FromStr for CandidatePolicy {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "propose" => Ok(CandidatePolicy::Propose),
            "add" => Ok(CandidatePolicy::Add),
            other => Err(format!(
                "unknown candidate policy '{other}' (known: propose, add)"
            )),
        }
    }
}

/// A change of pins, as a prune_map call asks for it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PinChange {
    /// Clear every pin first.
    pub clear: bool,
    /// Pin these to be kept.
    pub keep_ids: Vec<u64>,
    /// Pin these to be dropped.
    pub drop_ids: Vec<u64>,
    /// Accept these candidates into the pruned map.
    pub accept_ids: Vec<u64>,
    /// Reject these candidates for good.
    pub reject_ids: Vec<u64>,
}

/// Why a pin change was refused (nothing is changed then).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PinError {
    /// Ids no prior map ever held.
    #[error("unknown landmark ids {0:?}: no prior map holds them")]
    Unknown(Vec<u64>),
    /// Ids in both lists.
    #[error("ids {0:?} are in both keep_ids and drop_ids")]
    Both(Vec<u64>),
    /// Candidate ids that are neither a live candidate nor accepted or rejected before.
    #[error("unknown candidate ids {0:?}: no candidate has them")]
    UnknownCandidates(Vec<u64>),
    /// Ids in both accept_ids and reject_ids.
    #[error("ids {0:?} are in both accept_ids and reject_ids")]
    BothCandidates(Vec<u64>),
}

impl SelectionInForce {
    /// Applies `change`: clear first (when asked: the landmarks' pins only), then pin this
    /// call's ids; an id pinned one way and now pinned the other moves, and so does a
    /// candidate accepted and now rejected or the other way round. `known` says whether an
    /// id is a landmark of the reference map (current or past), `known_candidate` whether
    /// it is a live candidate; a candidate accepted or rejected before is known too (it may
    /// have been forgotten since, and an operator may still change their mind). All or
    /// nothing: an error changes nothing.
    pub fn change_pins(
        &mut self,
        change: &PinChange,
        known: impl Fn(u64) -> bool,
        known_candidate: impl Fn(u64) -> bool,
    ) -> Result<(), PinError> {
        let (keep, drop) = two_ways(&change.keep_ids, &change.drop_ids, known)
            .map_err(|e| e.either(PinError::Both, PinError::Unknown))?;
        let decided = |id: u64| {
            known_candidate(id)
                || self.accepted_candidates.contains(&id)
                || self.rejected_candidates.contains(&id)
        };
        let (accept, reject) = two_ways(&change.accept_ids, &change.reject_ids, decided)
            .map_err(|e| e.either(PinError::BothCandidates, PinError::UnknownCandidates))?;
        move_into(
            &accept,
            &mut self.accepted_candidates,
            &mut self.rejected_candidates,
        );
        move_into(
            &reject,
            &mut self.rejected_candidates,
            &mut self.accepted_candidates,
        );
        if change.clear {
            self.keep_ids.clear();
            self.drop_ids.clear();
        }
        move_into(&keep, &mut self.keep_ids, &mut self.drop_ids);
        move_into(&drop, &mut self.drop_ids, &mut self.keep_ids);
        Ok(())
    }

    /// One line for logs and `state inspect`.
    pub fn describe(&self) -> String {
        let mode = match self.mode {
            PruneMode::Auto => "auto".to_string(),
            PruneMode::DropFraction(f) => format!("drop_fraction {f}"),
            PruneMode::KeepCount(k) => format!("keep_count {k}"),
        };
        let mut line = format!(
            "mode {mode}; {} pinned kept, {} pinned dropped",
            self.keep_ids.len(),
            self.drop_ids.len()
        );
        if !self.accepted_candidates.is_empty() || !self.rejected_candidates.is_empty() {
            line += &format!(
                "; {} candidates accepted, {} rejected",
                self.accepted_candidates.len(),
                self.rejected_candidates.len()
            );
        }
        line
    }
}

/// Why a pair of id lists (one way, the other way) cannot be taken.
enum ListsError {
    /// Ids in both lists.
    Both(Vec<u64>),
    /// Ids not known.
    Unknown(Vec<u64>),
}

impl ListsError {
    fn either(self, both: fn(Vec<u64>) -> PinError, unknown: fn(Vec<u64>) -> PinError) -> PinError {
        match self {
            ListsError::Both(ids) => both(ids),
            ListsError::Unknown(ids) => unknown(ids),
        }
    }
}

/// The two lists as sets, when no id is in both and every id is `known`.
fn two_ways(
    one: &[u64],
    other: &[u64],
    known: impl Fn(u64) -> bool,
) -> Result<(BTreeSet<u64>, BTreeSet<u64>), ListsError> {
    let one: BTreeSet<u64> = one.iter().copied().collect();
    let other: BTreeSet<u64> = other.iter().copied().collect();
    let both: Vec<u64> = one.intersection(&other).copied().collect();
    if !both.is_empty() {
        return Err(ListsError::Both(both));
    }
    let unknown: Vec<u64> = one
        .union(&other)
        .copied()
        .filter(|&id| !known(id))
        .collect();
    if !unknown.is_empty() {
        return Err(ListsError::Unknown(unknown));
    }
    Ok((one, other))
}

/// Puts `ids` into `to`, taking them out of `from`.
fn move_into(ids: &BTreeSet<u64>, to: &mut BTreeSet<u64>, from: &mut BTreeSet<u64>) {
    for id in ids {
        from.remove(id);
        to.insert(*id);
    }
}

/// The mode as JSON: `{"mode": "auto"}`, `{"mode": "drop_fraction", "drop_fraction": F}`,
/// `{"mode": "keep_count", "keep_count": K}`.
mod stored_mode {
    use super::PruneMode;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
    enum Stored {
        Auto,
        DropFraction { drop_fraction: f64 },
        KeepCount { keep_count: u64 },
    }

    pub fn serialize<S: Serializer>(mode: &PruneMode, s: S) -> Result<S::Ok, S::Error> {
        match *mode {
            PruneMode::Auto => Stored::Auto,
            PruneMode::DropFraction(drop_fraction) => Stored::DropFraction { drop_fraction },
            PruneMode::KeepCount(keep_count) => Stored::KeepCount { keep_count },
        }
        .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<PruneMode, D::Error> {
        Ok(match Stored::deserialize(d)? {
            Stored::Auto => PruneMode::Auto,
            Stored::DropFraction { drop_fraction } => {
                if !(0.0..1.0).contains(&drop_fraction) {
                    return Err(serde::de::Error::custom(format!(
                        "drop_fraction must lie in [0, 1), got {drop_fraction}"
                    )));
                }
                PruneMode::DropFraction(drop_fraction)
            }
            Stored::KeepCount { keep_count } => PruneMode::KeepCount(keep_count),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn change(clear: bool, keep: &[u64], drop: &[u64]) -> PinChange {
        PinChange {
            clear,
            keep_ids: keep.to_vec(),
            drop_ids: drop.to_vec(),
            ..PinChange::default()
        }
    }

    fn candidates(clear: bool, accept: &[u64], reject: &[u64]) -> PinChange {
        PinChange {
            clear,
            accept_ids: accept.to_vec(),
            reject_ids: reject.to_vec(),
            ..PinChange::default()
        }
    }

    #[test]
    fn candidates_accepted_and_rejected_move_survive_clear_and_refuse_unknown_ids() {
        let known = |id: u64| id < 100;
        let live = |id: u64| (1000..1010).contains(&id);
        let mut s = SelectionInForce::default();
        s.change_pins(&candidates(false, &[1000, 1001], &[1002]), known, live)
            .unwrap();
        // Reject an accepted one: it leaves the accepted set.
        s.change_pins(&candidates(false, &[], &[1001]), known, live)
            .unwrap();
        assert_eq!(s.accepted_candidates, BTreeSet::from([1000]));
        assert_eq!(s.rejected_candidates, BTreeSet::from([1001, 1002]));
        // clear_pins clears the landmarks' pins, never a candidate's fate.
        s.change_pins(&change(false, &[5], &[6]), known, live)
            .unwrap();
        s.change_pins(&change(true, &[], &[]), known, live).unwrap();
        assert!(s.keep_ids.is_empty() && s.drop_ids.is_empty());
        assert_eq!(s.accepted_candidates, BTreeSet::from([1000]));
        assert_eq!(s.rejected_candidates, BTreeSet::from([1001, 1002]));
        let before = s.clone();
        // A landmark id is no candidate, a candidate id no landmark.
        assert_eq!(
            s.change_pins(&candidates(false, &[7, 1003], &[]), known, live),
            Err(PinError::UnknownCandidates(vec![7]))
        );
        assert_eq!(
            s.change_pins(&change(false, &[1003], &[]), known, live),
            Err(PinError::Unknown(vec![1003]))
        );
        assert_eq!(
            s.change_pins(&candidates(false, &[1004], &[1004]), known, live),
            Err(PinError::BothCandidates(vec![1004]))
        );
        assert_eq!(s, before, "a refused change changes nothing");
        // A candidate decided before stays known once it is no longer live.
        let none_live = |_: u64| false;
        s.change_pins(&candidates(false, &[1002], &[1000]), known, none_live)
            .unwrap();
        assert_eq!(s.accepted_candidates, BTreeSet::from([1002]));
        assert_eq!(s.rejected_candidates, BTreeSet::from([1000, 1001]));
        assert!(s.describe().ends_with("1 candidates accepted, 2 rejected"));
    }

    #[test]
    fn pins_move_clear_and_refuse_all_or_nothing() {
        let known = |id: u64| id < 100;
        let live = |_: u64| false;
        let mut s = SelectionInForce::default();
        s.change_pins(&change(false, &[1, 2], &[3]), known, live)
            .unwrap();
        s.change_pins(&change(false, &[3], &[1]), known, live)
            .unwrap();
        assert_eq!(s.keep_ids, BTreeSet::from([2, 3]));
        assert_eq!(s.drop_ids, BTreeSet::from([1]));
        let before = s.clone();
        assert_eq!(
            s.change_pins(&change(true, &[5, 500], &[]), known, live),
            Err(PinError::Unknown(vec![500]))
        );
        assert_eq!(
            s.change_pins(&change(true, &[5, 6], &[6]), known, live),
            Err(PinError::Both(vec![6]))
        );
        assert_eq!(s, before, "a refused change changes nothing");
        s.change_pins(&change(true, &[7], &[]), known, live)
            .unwrap();
        assert_eq!(s.keep_ids, BTreeSet::from([7]));
        assert!(s.drop_ids.is_empty());
    }

    #[test]
    fn the_mode_round_trips_through_json_and_bad_values_are_refused() {
        for mode in [
            PruneMode::Auto,
            PruneMode::DropFraction(0.25),
            PruneMode::KeepCount(12),
        ] {
            let s = SelectionInForce {
                mode,
                keep_ids: BTreeSet::from([4]),
                drop_ids: BTreeSet::new(),
                accepted_candidates: BTreeSet::from([1 << 52]),
                rejected_candidates: BTreeSet::from([(1 << 52) + 1]),
            };
            let json = serde_json::to_string(&s).unwrap();
            assert_eq!(serde_json::from_str::<SelectionInForce>(&json).unwrap(), s);
        }
        let json =
            r#"{"mode":{"mode":"drop_fraction","drop_fraction":1.5},"keep_ids":[],"drop_ids":[]}"#;
        assert!(serde_json::from_str::<SelectionInForce>(json).is_err());
    }
}
