//! Merging completed sessions into a [`Core`]'s totals, and restoring a core from stored
//! state: from every completed session ([`Core::restore`]), or from the merged parts of a
//! snapshot and the sessions added since ([`Core::restore_merged`]). Apart from the event
//! handling in `engine.rs`, which hands each session it completes to `Core::merge_record`.

use super::Core;
use crate::core::accumulator::LandmarkAccumulator;
use crate::core::candidates::Sightings;
use crate::core::evidence::EvidenceHistory;
use crate::core::exposure::ExposureHistory;
use crate::core::landmarks::{LandmarkInfo, LandmarkTable};
use crate::core::params::{CoreParams, ParamError};
use crate::core::session::SessionKey;
use crate::core::session::{DataQuality, SessionId, SessionRecord};
use crate::core::trail_cells::TrailCells;
use std::collections::BTreeMap;

/// What [`Core::restore`] derives from the completed sessions, for the store's snapshot:
/// restored with the sessions added since ([`Core::restore_merged`]) it gives the core a
/// restore from every session gives, bit for bit. The sessions themselves are the
/// histories' (`exposure.parts().0`, the same list in `evidence`).
#[derive(Debug, Clone, PartialEq)]
pub struct MergedParts {
    /// The merged accumulators, by landmark index (at most the table's length: landmarks
    /// added since the snapshot have none).
    pub totals: Vec<LandmarkAccumulator>,
    /// Data-quality counters summed over the sessions.
    pub quality_total: DataQuality,
    /// The trails' cells.
    pub trail_cells: TrailCells,
    /// The coverage floor's exposure history.
    pub exposure: ExposureHistory,
    /// The persistence evidence.
    pub evidence: EvidenceHistory,
    /// The sessions' sightings (the candidates are folded from them).
    pub sightings: BTreeMap<SessionKey, Sightings>,
}

/// [`MergedParts`] borrowed from a core, to encode.
#[derive(Debug, Clone, Copy)]
pub struct MergedView<'a> {
    /// See [`MergedParts::totals`].
    pub totals: &'a [LandmarkAccumulator],
    /// See [`MergedParts::quality_total`].
    pub quality_total: &'a DataQuality,
    /// See [`MergedParts::trail_cells`].
    pub trail_cells: &'a TrailCells,
    /// See [`MergedParts::exposure`].
    pub exposure: &'a ExposureHistory,
    /// See [`MergedParts::evidence`].
    pub evidence: &'a EvidenceHistory,
    /// See [`MergedParts::sightings`].
    pub sightings: &'a BTreeMap<SessionKey, Sightings>,
}

impl MergedView<'_> {
    /// The parts, copied.
    pub fn to_parts(&self) -> MergedParts {
        MergedParts {
            totals: self.totals.to_vec(),
            quality_total: self.quality_total.clone(),
            trail_cells: self.trail_cells.clone(),
            exposure: self.exposure.clone(),
            evidence: self.evidence.clone(),
            sightings: self.sightings.clone(),
        }
    }
}

/// Why merged parts cannot be restored (the store then rebuilds from the sessions).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RestoreError {
    /// A core parameter is invalid.
    #[error(transparent)]
    Params(#[from] ParamError),
    /// The parts do not hang together.
    #[error("merged state: {0}")]
    Parts(&'static str),
}

impl Core {
    /// A core restored from stored state: the landmark table and the completed sessions
    /// (merged in any order: the result is the same). Returns the core and the number of
    /// accumulator entries whose landmark id the table does not hold (skipped).
    pub fn restore(
        params: CoreParams,
        landmarks: Vec<LandmarkInfo>,
        sessions: &[SessionRecord],
    ) -> Result<(Core, usize), ParamError> {
        let mut core = Core::new(params)?;
        core.table = LandmarkTable::restore(landmarks, core.neighbour_radius(), core.cell());
        core.rebuild_association();
        core.totals = vec![LandmarkAccumulator::default(); core.table.len()];
        let skipped = core.merge_stored(sessions);
        Ok((core, skipped))
    }

    /// A core restored from the landmark table, the merged parts of some completed sessions
    /// ([`Core::merged`], as the store's snapshot keeps them) and the sessions completed
    /// since (`sessions`): the same core, bit for bit, as [`Core::restore`] from all of
    /// them, since every merge is exact in any order and the histories are renumbered in
    /// session order at the end. Returns the core and the entries skipped in `sessions`.
    pub fn restore_merged(
        params: CoreParams,
        landmarks: Vec<LandmarkInfo>,
        parts: MergedParts,
        sessions: &[SessionRecord],
    ) -> Result<(Core, usize), RestoreError> {
        let mut core = Core::new(params)?;
        core.table = LandmarkTable::restore(landmarks, core.neighbour_radius(), core.cell());
        core.rebuild_association();
        let MergedParts {
            mut totals,
            quality_total,
            trail_cells,
            exposure,
            evidence,
            sightings,
        } = parts;
        let (keys, last_match, _) = exposure.parts();
        if keys != evidence.parts().0 {
            return Err(RestoreError::Parts(
                "the exposure and evidence histories name other sessions",
            ));
        }
        let table_len = core.table.len();
        if totals.len() > table_len
            || last_match.len() > table_len
            || evidence.parts().1.len() > table_len
        {
            return Err(RestoreError::Parts(
                "more landmarks than the landmark table holds",
            ));
        }
        if trail_cells.cell_m().to_bits() != core.trail_cells.cell_m().to_bits() {
            return Err(RestoreError::Parts("trail cells of another side"));
        }
        if totals.iter().any(|acc| acc.fits(core.timing.bins).is_err()) {
            return Err(RestoreError::Parts("bearing bins of another bin count"));
        }
        let known: std::collections::BTreeSet<&SessionKey> = keys.iter().collect();
        if sightings.keys().any(|k| !known.contains(k)) {
            return Err(RestoreError::Parts(
                "sightings of a session the parts do not hold",
            ));
        }
        core.completed = keys.iter().map(SessionId::from_key).collect();
        if core.completed.len() != keys.len() {
            return Err(RestoreError::Parts("a session repeated"));
        }
        core.session_count = u32::try_from(keys.len())
            .map_err(|_| RestoreError::Parts("more sessions than a count holds"))?;
        totals.resize(table_len, LandmarkAccumulator::default());
        core.totals = totals;
        core.quality_total = quality_total;
        core.trail_cells = trail_cells;
        core.exposure = exposure;
        core.evidence = evidence;
        core.sightings = sightings;
        core.candidates_stale = !core.sightings.is_empty();
        let skipped = core.merge_stored(sessions);
        Ok((core, skipped))
    }

    /// What the completed sessions merged into (see [`MergedParts`]).
    pub fn merged(&self) -> MergedView<'_> {
        MergedView {
            totals: &self.totals,
            quality_total: &self.quality_total,
            trail_cells: &self.trail_cells,
            exposure: &self.exposure,
            evidence: &self.evidence,
            sightings: &self.sightings,
        }
    }

    /// Merges stored sessions (any order) and numbers the histories' sessions in session
    /// order, as a restore from every session in the store's order would; returns the
    /// entries skipped.
    fn merge_stored(&mut self, sessions: &[SessionRecord]) -> usize {
        // Folded when first read, not once per record (see `candidates`).
        self.candidates_stale |= sessions.iter().any(|r| !r.sightings.is_empty());
        let skipped = sessions.iter().map(|r| self.merge_record(r)).sum();
        self.exposure.in_session_order();
        self.evidence.in_session_order();
        skipped
    }

    /// Adds a completed session to the totals; returns entries skipped for unknown ids. A
    /// stored record whose bin sets were built for another bin count is refused whole (all
    /// its entries count as skipped): a session counts entirely or not at all.
    pub(super) fn merge_record(&mut self, record: &SessionRecord) -> usize {
        if record
            .landmarks
            .iter()
            .any(|(_, acc)| acc.fits(self.timing.bins).is_err())
        {
            return record.landmarks.len();
        }
        if !self.completed.insert(record.id.clone()) {
            return 0;
        }
        self.session_count += 1;
        self.quality_total.add(&record.quality);
        self.trail_cells.add(&record.trail);
        let table = &self.table;
        self.exposure.add_record(record, |id| table.index(id));
        self.evidence.add_record(record, |id| table.index(id));
        self.add_sightings(record.id.key(), &record.sightings);
        let mut skipped = 0;
        for (id, acc) in &record.landmarks {
            match self.table.index(*id) {
                Some(i) => self.totals[i as usize].merge(acc),
                None => skipped += 1,
            }
        }
        skipped
    }
}
