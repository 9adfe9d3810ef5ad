//! The pipeline every adapter drives: the core, the state store and the score model wired
//! together, so that the node, bag replay and the simulator do the same thing at a session's
//! end (persist the session, refit, score, select) and cannot drift apart.
//!
//! The core stays pure; this layer owns the I/O that follows from its outputs. Adapters
//! translate messages into [`Pipeline::handle_pose`] and friends and publish what
//! [`Pipeline::scored_table`] holds.
//!
//! `sink.rs` is what the router feeds (this pipeline, or a replay's [`BagWorker`]);
//! `restore.rs` restores the core on open and writes the store's snapshot when it pays.

use crate::core::Sessions;
use crate::core::{
    Core, CoreOutput, CoreParams, DiscardReason, MapUpdate, Pose, PriorLandmark, RestoreError,
    Scan, SessionRecord,
};
use crate::model::{ModelParams, Table};
use crate::selection::modes::{PruneMode, SelectError};
use crate::selection::policy::{PinChange, PinError, SelectionInForce};
use crate::selection::Decision;
use crate::store::{InProgress, OpenReport, RecordedParams, StateStore, StoreError};
use std::path::Path;

mod restore;
mod sink;

pub use restore::{restore_stored, SNAPSHOT_AFTER_SESSIONS, SNAPSHOT_MIN_LANDMARK_SESSIONS};
use restore::{restore_with_basis, snapshot_pays, write_snapshot, SnapshotBasis};
use sink::{release_held, take, WaitingEvent, WaitsForMap};
pub use sink::{BagWorker, EventSink, WorkerStep, MAX_WAITING_FOR_MAP};

// The session end's pure part lives in the core crate; the adapters reach it through here.
pub use crate::scoring::{
    candidate_table, map_with_candidates, redecide_candidates, reselect, restore_core, score,
    score_candidates, selection_inputs, ModelSummary, ScoredCandidates, ScoredTable,
    SelectionInputs, StoredModel,
};

/// What can go wrong beyond bad input (which is counted, never an error).
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The state store failed (disk full, read-only, damaged...).
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A core parameter is invalid.
    #[error(transparent)]
    Params(#[from] crate::core::ParamError),
    /// A model parameter is invalid.
    #[error(transparent)]
    Model(#[from] crate::model::ModelParamError),
}

/// Why a prune request was refused (nothing changed then).
#[derive(Debug, thiserror::Error)]
pub enum PruneError {
    /// No scores yet.
    #[error("no scores yet: no session has completed")]
    NoScores,
    /// The mode cannot be met.
    #[error(transparent)]
    Select(#[from] SelectError),
    /// The pins cannot be taken.
    #[error(transparent)]
    Pins(#[from] PinError),
    /// The selection could not be stored.
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// A prune request: a new mode (None: the mode in force stays) and a change of pins.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PruneRequest {
    /// The mode to put in force.
    pub mode: Option<PruneMode>,
    /// Pins to set or clear.
    pub pins: PinChange,
}

/// Core + store + model.
#[derive(Debug)]
pub struct Pipeline {
    waiting_for_map: Vec<WaitingEvent>,
    core: Core,
    store: StateStore,
    model_params: ModelParams,
    scored: Option<ScoredTable>,
    /// The candidates scored at the latest refit.
    candidates: Option<ScoredCandidates>,
    completed: Vec<SessionRecord>,
    discarded: Vec<(String, DiscardReason)>,
    policy: SelectionInForce,
    /// What the next snapshot covers: written at a session end once
    /// [`SNAPSHOT_AFTER_SESSIONS`] are uncovered (in a state large enough for it to pay),
    /// so a node that runs for a year, or a long replay, leaves a state that opens fast.
    snapshot_basis: SnapshotBasis,
    warnings: Vec<String>,
}

impl Pipeline {
    /// Opens the state at `dir` and restores the core from it. The state must have been
    /// built with the same recorded parameters as `core_params` (a new state records
    /// them: see [`crate::store`]), and every stored session's bins must fit them.
    pub fn open(
        dir: impl AsRef<Path>,
        core_params: CoreParams,
        model_params: ModelParams,
    ) -> Result<(Pipeline, OpenReport), PipelineError> {
        // Checked before the store records them in a new state.
        core_params.validate()?;
        model_params.validate()?;
        let (store, mut report) = StateStore::open(dir, &RecordedParams::from_core(&core_params))?;
        let (core, warnings, snapshot_basis) =
            restore_with_basis(&core_params, &store, true, SNAPSHOT_MIN_LANDMARK_SESSIONS)?;
        report.warnings.extend(warnings);
        let policy = store.selection()?.unwrap_or_default();
        let mut pipeline = Pipeline {
            policy,
            waiting_for_map: Vec::new(),
            core,
            store,
            model_params,
            scored: None,
            candidates: None,
            completed: Vec::new(),
            discarded: Vec::new(),
            snapshot_basis,
            warnings: Vec::new(),
        };
        if pipeline.core.session_count() > 0 {
            pipeline.refit()?;
        }
        Ok((pipeline, report))
    }

    /// The core (read-only).
    pub fn core(&self) -> &Core {
        &self.core
    }

    /// Whether the core keeps each scan's own associations for
    /// [`Pipeline::take_associations`] (see [`Core::keep_associations`]).
    pub fn keep_associations(&mut self, keep: bool) {
        self.core.keep_associations(keep);
    }

    /// The core's associations of raw detections made since the last call.
    pub fn take_associations(&mut self) -> Vec<crate::core::AssociatedScan> {
        self.core.take_associations()
    }

    /// The store.
    pub fn store(&self) -> &StateStore {
        &self.store
    }

    /// Names the source of the next events and marks a session in progress.
    pub fn begin_source(&mut self, source: &str) -> Result<(), PipelineError> {
        self.core.set_source(source);
        self.store.mark_in_progress(&InProgress {
            source: source.to_string(),
            note: "events were being taken".into(),
        })?;
        Ok(())
    }

    /// A (new) prior map; the landmark table is persisted when it changed. Events held while
    /// no map was known are fed now, in the order they came.
    pub fn handle_prior_map(&mut self, map: &[PriorLandmark]) -> Result<MapUpdate, PipelineError> {
        self.handle_stamped_prior_map(map, None)
    }

    /// [`Pipeline::handle_prior_map`] of a map with its header stamp.
    pub fn handle_stamped_prior_map(
        &mut self,
        map: &[PriorLandmark],
        stamp: Option<crate::core::Stamp>,
    ) -> Result<MapUpdate, PipelineError> {
        let update = self.core.handle_stamped_prior_map(map, stamp);
        if update.changed() || update.restamped || self.store.landmarks()?.is_none() {
            self.store.save_landmarks(self.core.landmarks())?;
        }
        if !self.core.landmarks().is_empty() {
            release_held(self)?;
        }
        Ok(update)
    }

    /// The localiser's active map (see [`crate::core::active_map`]); nothing is stored.
    pub fn handle_active_map(
        &mut self,
        map: crate::core::ActiveMap,
    ) -> crate::core::ActiveMapUpdate {
        self.core.handle_active_map(map)
    }

    /// Events waiting for the first prior map.
    pub fn waiting_for_map(&self) -> usize {
        self.waiting_for_map.len()
    }

    /// A pose; a session it ends is persisted and refitted before this returns.
    pub fn handle_pose(&mut self, pose: Pose) -> Result<(), PipelineError> {
        take(self, WaitingEvent::Pose(pose))
    }

    /// A scan.
    pub fn handle_scan(&mut self, scan: Scan) -> Result<(), PipelineError> {
        take(self, WaitingEvent::Scan(scan))
    }

    /// A session another core computed from the same events with the same landmark table
    /// (see [`BagWorker`] and [`Core::take_computed_session`]): counted, persisted and
    /// refitted exactly as if this pipeline's core had ended it.
    pub fn take_computed_session(&mut self, output: CoreOutput) -> Result<(), PipelineError> {
        self.core.take_computed_session(output);
        self.drain()
    }

    /// A pose dropped by its adapter for its frame (see [`crate::router`]): counted.
    pub fn handle_wrong_frame_pose(&mut self) {
        self.core.handle_wrong_frame_pose();
    }

    /// The adapter's clock reached `now` (see [`Core::handle_tick`]): a session it ends is
    /// persisted and refitted before this returns.
    pub fn handle_tick(&mut self, now: crate::core::Stamp) -> Result<(), PipelineError> {
        self.core.handle_tick(now);
        self.drain()
    }

    /// The adapter's clock reads `now` (see [`Core::advance_clock`]); nothing is decided.
    pub fn advance_clock(&mut self, now: crate::core::Stamp) {
        self.core.advance_clock(now);
    }

    /// When [`Pipeline::handle_tick`] must next be called if nothing else arrives.
    pub fn poll_timeout(&self) -> Option<crate::core::Stamp> {
        self.core.poll_timeout()
    }

    /// Ends the running session: persist, refit, score. Events still waiting for a prior
    /// map go in first (their matches then count as unknown ids).
    pub fn end_session(&mut self) -> Result<(), PipelineError> {
        release_held(self)?;
        self.core.end_session();
        self.drain()?;
        self.store.clear_in_progress()?;
        Ok(())
    }

    /// Sessions completed (and persisted) since the last call.
    pub fn take_completed(&mut self) -> Vec<SessionRecord> {
        std::mem::take(&mut self.completed)
    }

    /// Warnings raised since the last call (a snapshot that could not be written).
    pub fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    /// Sessions discarded since the last call: (source, why).
    pub fn take_discarded(&mut self) -> Vec<(String, DiscardReason)> {
        std::mem::take(&mut self.discarded)
    }

    /// Refits the model on every completed session, scores every landmark, applies the
    /// selection in force and stores the result.
    pub fn refit(&mut self) -> Result<&ScoredTable, PipelineError> {
        let rows = self.core.predictors(Sessions::Completed);
        let table = score(
            &rows,
            &self.model_params,
            self.core.session_count(),
            &self.policy,
            &selection_inputs(&self.core, &self.model_params),
        )?;
        self.candidates = Some(score_candidates(
            &mut self.core,
            &table,
            &self.model_params,
            &self.policy,
        ));
        self.store_scored(table)?;
        Ok(self.scored.as_ref().expect("just set"))
    }

    /// The candidates scored at the latest refit (None before the first), decided under the
    /// selection in force.
    pub fn scored_candidates(&self) -> Option<&ScoredCandidates> {
        self.candidates.as_ref()
    }

    /// The map the localiser gets (the pruned map, the markers, export and save_map): the
    /// latest scored landmarks, then the candidates added or proposed (see
    /// [`map_with_candidates`]). None before the first refit.
    pub fn map_table(&self) -> Option<std::borrow::Cow<'_, ScoredTable>> {
        let table = self.scored.as_ref()?;
        Some(map_with_candidates(table, self.candidates.as_ref()))
    }

    /// `~/candidate_map` as a scored table (see [`candidate_table`]). None before the first
    /// refit.
    pub fn candidate_table(&self) -> Option<ScoredTable> {
        Some(candidate_table(
            self.candidates.as_ref()?,
            self.scored.as_ref()?,
        ))
    }

    /// Refits when the latest scores were computed over another landmark table than the
    /// one in force (a landmark added, moved, reclassified, left out of the map or back in
    /// it: what a row takes from the table); true if it did. A replay ends with this, so
    /// that its scores and `model.json` are those of the state it leaves (every stored
    /// session over the stored table) however the bags' maps came: a rerun over known
    /// sessions replays old maps and then the newest again, with no session end to refit
    /// after them.
    pub fn refit_if_map_changed(&mut self) -> Result<bool, PipelineError> {
        let landmarks = self.core.landmarks();
        let scored_over_table = self.scored.as_ref().is_none_or(|s| {
            s.rows.len() == landmarks.len()
                && s.rows.iter().zip(landmarks).all(|(r, l)| {
                    (r.id, r.class, r.position, r.in_latest_map)
                        == (l.id, l.class, l.position, l.in_latest_map)
                })
        });
        if scored_over_table || self.core.session_count() == 0 {
            return Ok(false);
        }
        self.refit()?;
        Ok(true)
    }

    fn store_scored(&mut self, table: ScoredTable) -> Result<(), StoreError> {
        self.store.save_model(&StoredModel {
            summary: table.summary.clone(),
            scores: table
                .rows
                .iter()
                .zip(&table.scores)
                .zip(&table.kept)
                .map(|((r, s), k)| (r.id, *s, *k))
                .collect(),
            decisions: table.decisions.clone(),
            selection: table.selection.clone(),
        })?;
        self.scored = Some(table);
        Ok(())
    }

    /// Whether the latest scores are over the reference map in force: a prior map that
    /// arrived or changed since the latest refit leaves them over other landmarks, and the
    /// selection's inputs (one per landmark of the core) no longer line up with them.
    pub fn scores_are_current(&self) -> bool {
        let landmarks = self.core.landmarks();
        self.scored.as_ref().is_some_and(|s| {
            s.rows.len() == landmarks.len()
                && s.rows.iter().zip(landmarks).all(|(r, l)| r.id == l.id)
        })
    }

    /// The selection in force (mode and pins).
    pub fn selection_in_force(&self) -> &SelectionInForce {
        &self.policy
    }

    /// The latest scored table (None before the first completed session).
    pub fn scored_table(&self) -> Option<&ScoredTable> {
        self.scored.as_ref()
    }

    /// The table as it stands now: the running session's partial accumulators and
    /// persistence evidence merged in, scored by the model of the latest refit, with the
    /// decisions of the latest refit (the
    /// selection the localiser has; a landmark new since then: unknown). Labels still count
    /// completed sessions only. None before the first refit.
    pub fn live_scored_table(&self) -> Option<ScoredTable> {
        let latest = self.scored.as_ref()?;
        let rows = self.core.predictors(Sessions::WithRunning);
        let table = Table::from_core(&rows, &self.model_params.predictors);
        let scores = latest.fitted.score(&table);
        let by_id: std::collections::HashMap<u64, Decision> = latest
            .rows
            .iter()
            .zip(&latest.decisions)
            .map(|(r, d)| (r.id, *d))
            .collect();
        let decisions: Vec<Decision> = rows
            .iter()
            .map(|r| by_id.get(&r.id).copied().unwrap_or(Decision::Unknown))
            .collect();
        Some(ScoredTable {
            kept: decisions.iter().map(|d| d.kept()).collect(),
            decisions,
            selection: latest.selection.clone(),
            persistence: self
                .core
                .persistence(&self.model_params.persistence(), Sessions::WithRunning),
            rows,
            scores,
            summary: latest.summary.clone(),
            fitted: latest.fitted.clone(),
            fitted_model: latest.fitted_model,
        })
    }

    /// Takes new model parameters (the node's run-time changes: the selection's rule, rails
    /// and persistence threshold) and re-applies the selection in force to the latest
    /// scores with them, stored; the fit itself waits for the next refit. Returns whether
    /// there were scores to re-select. The caller has validated them (the parameter
    /// services do, before they accept a change).
    pub fn set_model_params(&mut self, params: ModelParams) -> Result<bool, PruneError> {
        debug_assert!(params.validate().is_ok());
        self.model_params = params;
        // Scores over another map wait for the next refit.
        let Some(latest) = self.scored.as_ref().filter(|_| self.scores_are_current()) else {
            return Ok(false);
        };
        let table = reselect(
            latest,
            &self.model_params,
            &self.policy,
            &selection_inputs(&self.core, &self.model_params),
        )?;
        if let Some(candidates) = self.candidates.as_mut() {
            redecide_candidates(candidates, &self.model_params, &self.policy);
        }
        self.store_scored(table)?;
        Ok(true)
    }

    /// Puts a new selection in force (a prune_map call): the mode (or the one in force) and
    /// the pins, applied to the latest scores, stored in the state and re-applied at every
    /// refit from now on. Nothing changes when the request is refused.
    pub fn prune(&mut self, request: &PruneRequest) -> Result<&ScoredTable, PruneError> {
        let latest = self.scored.as_ref().ok_or(PruneError::NoScores)?;
        let mut policy = self.policy.clone();
        if let Some(mode) = request.mode {
            policy.mode = mode;
        }
        let known = self.core.landmarks();
        let live: std::collections::HashSet<u64> = self
            .candidates
            .iter()
            .flat_map(|c| c.rows.iter().map(|r| r.id))
            .collect();
        policy.change_pins(
            &request.pins,
            |id| known.iter().any(|l| l.id == id),
            |id| live.contains(&id),
        )?;
        let table = reselect(
            latest,
            &self.model_params,
            &policy,
            &selection_inputs(&self.core, &self.model_params),
        )?;
        if policy != self.policy {
            self.store.save_selection(&policy)?;
            self.policy = policy;
        }
        if let Some(candidates) = self.candidates.as_mut() {
            redecide_candidates(candidates, &self.model_params, &self.policy);
        }
        self.store_scored(table)?;
        Ok(self.scored.as_ref().expect("just set"))
    }
}
