//! The localiser's active map: which landmarks of the reference map a session can expose.
//!
//! The reference map is every landmark the scorer scores (the prior map). The localiser may
//! run on less, typically the pruned map: a landmark it has not loaded can never be matched,
//! so counting it as missed would lower its label session after session, and the pruning
//! would confirm itself. So a reference-map landmark that is not in the localiser's map
//! during a session gets no exposure that session: neither observed nor missed, its
//! accumulators (sessions, detections, bins, swept bins, distance) untouched by it.
//!
//! "In the localiser's map during a session" is the union of the localiser maps in force
//! while the session was open (from its first input until it finished, including the time
//! it spends after a pose gap taking its lagging scans): the map in force when it began and
//! every map that arrived while it was open. A landmark the localiser matched in the session
//! is evidently in its map and counts whatever the maps said. A map arriving between sessions
//! applies from the next one on.
//!
//! Why the union, decided when the session finishes: the active map comes as a latched
//! message with no meaningful order against the stamped poses and scans, and the core commits
//! those a reorder horizon after they arrive. Anything decided at the moment a pose or scan
//! is committed would depend on how far each stream lagged the map on the way (a bag replay
//! and a live node differ there); the union depends only on which sessions were open when the
//! map arrived. For the same reason, while the localiser's map is awaited (the adapter has a
//! localiser-map input and nothing has come yet) the first map that arrives counts from the
//! start of every open session: a latched map reaching a live node a second after the first
//! poses gives the same session as a bag that recorded it first. A session that finishes
//! before any localiser map arrived counts the whole reference map (what it would have done
//! without the input), and is counted in [`ActiveMapStatus::sessions_without_map`].
//!
//! Nothing here is stored: sessions record only what they counted, so the stored state and
//! its format are the same with or without a localiser map.
//!
//! One gap: with `label_mode: all` the label divides by every completed session, and a session
//! that left a landmark out still adds to that count, so the landmark's label still falls.
//! Leaving such sessions out of its denominator would need each stored session to say which
//! landmarks its localiser maps left out (a state-format change): not done; the default
//! `label_mode: exposed` is unaffected, and [`label_mode_warning`] says so at start-up.

use super::params::{CoreParams, LabelMode};
use serde::Serialize;
use std::sync::Arc;

/// The warning an adapter with a localiser-map input gives when `label_mode` is `all` (see
/// the module doc); None otherwise.
pub fn label_mode_warning(params: &CoreParams) -> Option<String> {
    (params.label_mode == LabelMode::All).then(|| {
        "label_mode is 'all': landmarks outside the localiser's map get no exposure, but each \
         session still counts in their label's denominator, so their labels still fall; use \
         label_mode 'exposed' with localiser_map_topic"
            .to_string()
    })
}

/// Which landmarks the localiser can match, as an adapter tells [`super::Core`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ActiveMap {
    /// The reference map itself: every landmark can be exposed (no separate localiser map;
    /// the core's state until told otherwise).
    Reference,
    /// The localiser's map comes separately and has not arrived yet (see the module doc).
    Awaited,
    /// The localiser's map: the ids of its landmarks (positions do not matter; repeated ids
    /// count once; ids the reference map does not hold change nothing).
    Ids(Vec<u64>),
}

/// What a localiser map holds, against the reference map when it arrived.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct ActiveMapUpdate {
    /// Distinct ids.
    pub landmarks: usize,
    /// Ids listed more than once (counted once).
    pub repeated: usize,
    /// Ids the reference map does not hold: ignored (they can be neither matched nor
    /// scored).
    pub unknown: usize,
    /// A few of the unknown ids, for a warning.
    pub unknown_examples: Vec<u64>,
    /// Landmarks of the latest reference map it leaves out: they get no exposure while it
    /// is in force.
    pub left_out: usize,
}

/// The localiser map in force, as the core reports it.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct ActiveMapStatus {
    /// `reference`, `awaited` or `localiser`.
    pub in_force: &'static str,
    /// Landmarks (distinct ids) of the localiser map in force; 0 unless `localiser`.
    pub landmarks: usize,
    /// Sessions that finished while the localiser map was awaited, none having arrived: they
    /// counted the whole reference map. Since this core started (not stored).
    pub sessions_without_map: u32,
}

/// A set of landmark ids, sorted: compact, and its union and lookups deterministic.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub(crate) struct IdSet(Vec<u64>);

impl IdSet {
    /// The set of `ids` and how many were repeats.
    pub fn new(mut ids: Vec<u64>) -> (IdSet, usize) {
        let listed = ids.len();
        ids.sort_unstable();
        ids.dedup();
        let repeated = listed - ids.len();
        (IdSet(ids), repeated)
    }

    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn iter(&self) -> impl Iterator<Item = u64> + '_ {
        self.0.iter().copied()
    }

    pub fn contains(&self, id: u64) -> bool {
        self.0.binary_search(&id).is_ok()
    }

    /// Both sets' ids (maps change rarely: a sort is cheap enough).
    fn union(&self, other: &IdSet) -> IdSet {
        IdSet::new([&self.0[..], &other.0[..]].concat()).0
    }
}

/// The localiser map in force in the core.
#[derive(Debug, Clone, Default)]
pub(crate) enum InForce {
    /// The reference map.
    #[default]
    Reference,
    /// Awaited, none arrived yet.
    Awaited,
    /// This map (shared with the sessions that started under it).
    Map(Arc<IdSet>),
}

impl InForce {
    pub fn name(&self) -> &'static str {
        match self {
            InForce::Reference => "reference",
            InForce::Awaited => "awaited",
            InForce::Map(_) => "localiser",
        }
    }
}

/// Which landmarks one session can expose: the union of the maps in force while it was open.
#[derive(Debug, Clone)]
pub(crate) enum Exposure {
    /// Every landmark: the reference map was in force at some moment.
    All,
    /// The union of the localiser maps in force so far; None: the session began while the
    /// map was awaited and none has come yet.
    Union(Option<Arc<IdSet>>),
}

impl Exposure {
    /// What a session beginning now can expose.
    pub fn starting_under(in_force: &InForce) -> Exposure {
        match in_force {
            InForce::Reference => Exposure::All,
            InForce::Awaited => Exposure::Union(None),
            InForce::Map(m) => Exposure::Union(Some(Arc::clone(m))),
        }
    }

    /// `in_force` has just come into force while the session is open.
    pub fn include(&mut self, in_force: &InForce) {
        match (&mut *self, in_force) {
            (Exposure::All, _) | (_, InForce::Awaited) => {}
            (_, InForce::Reference) => *self = Exposure::All,
            (Exposure::Union(held), InForce::Map(m)) => {
                *held = Some(match held.take() {
                    None => Arc::clone(m),
                    Some(h) if Arc::ptr_eq(&h, m) || *h == **m => h,
                    Some(h) => Arc::new(h.union(m)),
                });
            }
        }
    }

    /// Whether no localiser map came while the session was awaiting one (it then counts the
    /// whole reference map).
    pub fn never_had_a_map(&self) -> bool {
        matches!(self, Exposure::Union(None))
    }

    /// Whether the session may expose landmark `id` without having matched it.
    pub fn admits(&self, id: u64) -> bool {
        match self {
            Exposure::All | Exposure::Union(None) => true,
            Exposure::Union(Some(ids)) => ids.contains(id),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(ids: &[u64]) -> InForce {
        InForce::Map(Arc::new(IdSet::new(ids.to_vec()).0))
    }

    #[test]
    fn id_sets_dedup_and_unite() {
        let (a, repeated) = IdSet::new(vec![5, 1, 5, 3, 1]);
        assert_eq!((a.len(), repeated), (3, 2));
        let (b, _) = IdSet::new(vec![2, 3, 9]);
        assert_eq!(a.union(&b), IdSet(vec![1, 2, 3, 5, 9]));
        assert!(a.contains(3) && !a.contains(2));
    }

    #[test]
    fn a_session_exposes_the_union_of_the_maps_in_force_while_it_was_open() {
        let mut e = Exposure::starting_under(&map(&[1, 2]));
        assert!(e.admits(1) && !e.admits(3));
        e.include(&map(&[3]));
        assert!(e.admits(1) && e.admits(3) && !e.admits(4));
        e.include(&InForce::Awaited);
        assert!(!e.admits(4), "awaiting adds nothing");
        e.include(&InForce::Reference);
        assert!(e.admits(4), "the reference map in force: everything");
        e.include(&map(&[1]));
        assert!(e.admits(4), "a union never shrinks");
    }

    #[test]
    fn the_first_map_counts_from_the_start_of_a_session_that_awaited_it() {
        let mut e = Exposure::starting_under(&InForce::Awaited);
        assert!(
            e.never_had_a_map() && e.admits(7),
            "none yet: the reference map"
        );
        e.include(&map(&[1]));
        assert!(!e.never_had_a_map() && e.admits(1) && !e.admits(7));
    }
}
