//! The pipeline every adapter drives: the core, the state store and the score model wired
//! together, so that the node, bag replay and the simulator do the same thing at a session's
//! end (persist the session, refit, score, select) and cannot drift apart.
//!
//! The core stays pure; this layer owns the I/O that follows from its outputs. Adapters
//! translate messages into [`Pipeline::handle_pose`] and friends and publish what
//! [`Pipeline::snapshot`] holds.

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

// The session end's pure part lives in the core crate; the adapters reach it through here.
pub use crate::scoring::{
    reselect, restore_core, score, selection_inputs, ModelSummary, SelectionInputs, Snapshot,
    StoredModel,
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

/// A writable open whose snapshot leaves at least this many stored sessions uncovered (or
/// that finds none, or a stale one) writes a new one once the core is restored: merging
/// fewer costs an open less than rewriting the snapshot would (~0.15 s a session against
/// ~1.5 s a write on a year of daily sessions at 100k landmarks (benches/state_open.rs); see
/// `crate::store`).
pub const SNAPSHOT_AFTER_SESSIONS: usize = 4;

/// Below this many landmark-sessions (sessions x landmarks) a state opens in well under a
/// second from its sessions alone (~1.5 us each on a year of daily sessions at 100k
/// landmarks, benches/state_open.rs), so it gets no snapshot: one would only add its ~1.8 KB
/// a landmark to a small state's size.
pub const SNAPSHOT_MIN_LANDMARK_SESSIONS: u64 = 500_000;

/// Whether `core`'s state is large enough for a snapshot to pay (see
/// [`SNAPSHOT_MIN_LANDMARK_SESSIONS`]).
fn snapshot_pays(core: &Core, min_landmark_sessions: u64) -> bool {
    core.session_count() as u64 * core.landmarks().len() as u64 >= min_landmark_sessions
}

/// What [`restore_stored`] gives besides the core: what a later snapshot needs.
#[derive(Debug, Default)]
struct SnapshotBasis {
    /// Every merged session's file.
    files: std::collections::BTreeMap<crate::core::SessionId, crate::store::snapshot::FileStamp>,
    /// Accumulator entries skipped for unknown ids.
    skipped: u64,
    /// Merged sessions the snapshot on disk does not cover.
    uncovered: usize,
    /// False once a saved session's file could not be stamped: no snapshot can name it
    /// until the next open.
    named_all: bool,
}

/// The core of every session stored in `store` (its landmark table, its recorded parameters
/// applied over `base`), from its snapshot and the sessions the snapshot does not cover
/// when the snapshot holds, else from every session. A writable open (`write`) checks every
/// session it merges against the bins in force and writes a new snapshot when there was none
/// that held or it left [`SNAPSHOT_AFTER_SESSIONS`] or more uncovered; a read-only one
/// (`state inspect`, eval, export) never writes. Returns the core and what its caller must
/// tell the user (a snapshot ignored, or not written).
pub fn restore_stored(
    base: &CoreParams,
    store: &StateStore,
    write: bool,
) -> Result<(Core, Vec<String>), PipelineError> {
    restore_with_basis(base, store, write, 0).map(|(core, warnings, _)| (core, warnings))
}

/// [`restore_stored`], with what a later snapshot needs; a snapshot is written only for a
/// state of at least `min_landmark_sessions` (`Pipeline::open` asks
/// [`SNAPSHOT_MIN_LANDMARK_SESSIONS`]; an explicit [`restore_stored`] none).
fn restore_with_basis(
    base: &CoreParams,
    store: &StateStore,
    write: bool,
    min_landmark_sessions: u64,
) -> Result<(Core, Vec<String>, SnapshotBasis), PipelineError> {
    let params = store.recorded_parameters().apply(base.clone());
    let landmarks = store.landmarks()?.unwrap_or_default();
    let ids: Vec<u64> = landmarks.iter().map(|l| l.id).collect();
    let mut warnings = Vec::new();
    let mut stored = store.load_for_restore(&ids, true)?;
    let check = |sessions: &[SessionRecord]| -> Result<(), StoreError> {
        // The core merges stored sessions unchecked: a damaged one stops here instead.
        if write {
            for record in sessions {
                store.check_bins(record, params.bin_count())?;
            }
        }
        Ok(())
    };
    check(&stored.sessions)?;
    let mut restored = None;
    if let Some(snapshot) = stored.snapshot.take() {
        let skipped = snapshot.skipped as usize;
        match Core::restore_merged(
            params.clone(),
            landmarks.clone(),
            snapshot.parts,
            &stored.sessions,
        ) {
            Ok((core, more)) => restored = Some((core, skipped + more, stored.sessions.len())),
            Err(RestoreError::Params(e)) => return Err(e.into()),
            Err(RestoreError::Parts(reason)) => {
                warnings.push(format!(
                    "{} ignored ({reason}): the core is rebuilt from the sessions",
                    store.snapshot_path().display()
                ));
                stored = store.load_for_restore(&ids, false)?;
                check(&stored.sessions)?;
            }
        }
    }
    warnings.extend(stored.ignored.take());
    let (core, skipped, uncovered) = match restored {
        Some(r) => r,
        None => {
            let (core, skipped) = Core::restore(params, landmarks, &stored.sessions)?;
            (core, skipped, usize::MAX)
        }
    };
    let mut basis = SnapshotBasis {
        files: stored.files,
        skipped: skipped as u64,
        uncovered: uncovered.min(core.session_count() as usize),
        named_all: true,
    };
    if write && snapshot_pays(&core, min_landmark_sessions) && uncovered >= SNAPSHOT_AFTER_SESSIONS
    {
        warnings.extend(write_snapshot(store, &core, &mut basis));
    }
    Ok((core, warnings, basis))
}

/// Writes the snapshot of `core` (the sessions of `basis`); a warning when it could not be
/// written. The sessions are the state: a snapshot that cannot be written costs the next
/// open time, nothing else.
fn write_snapshot(store: &StateStore, core: &Core, basis: &mut SnapshotBasis) -> Option<String> {
    let ids: Vec<u64> = core.landmarks().iter().map(|l| l.id).collect();
    match store.save_snapshot(core.merged(), &ids, basis.skipped, &basis.files) {
        Ok(true) => {
            basis.uncovered = 0;
            None
        }
        Ok(false) => None,
        Err(e) => Some(format!("snapshot not written: {e}")),
    }
}

/// Events held until the first prior map arrives (a latched map can reach a live node a few
/// seconds after the first poses and scans); beyond this many they are let through, and
/// their matches count as unknown ids.
pub const MAX_WAITING_FOR_MAP: usize = 2_000_000;

#[derive(Debug)]
enum WaitingEvent {
    Pose(Pose),
    Scan(Scan),
}

/// What an adapter's router feeds (see [`crate::router`]): the pipeline, or a [`BagWorker`]
/// of one bag's events for the parallel replay. Both hold events back while no prior map
/// is known, by the same code (`take`, `release_held`).
pub trait EventSink {
    /// A pose; a session it ends is concluded before this returns.
    fn handle_pose(&mut self, pose: Pose) -> Result<(), PipelineError>;
    /// A scan.
    fn handle_scan(&mut self, scan: Scan) -> Result<(), PipelineError>;
    /// A pose dropped by its adapter for its frame: counted.
    fn handle_wrong_frame_pose(&mut self);
    /// A (new) prior map with its header stamp (None: a map file's); events held for it
    /// are fed now.
    fn handle_prior_map(
        &mut self,
        map: &[PriorLandmark],
        stamp: Option<crate::core::Stamp>,
    ) -> Result<MapUpdate, PipelineError>;
    /// The localiser's active map.
    fn handle_active_map(&mut self, map: crate::core::ActiveMap) -> crate::core::ActiveMapUpdate;
    /// The adapter's clock reached `now` (see [`Core::handle_tick`]).
    fn handle_tick(&mut self, now: crate::core::Stamp) -> Result<(), PipelineError>;
    /// The core (read-only).
    fn core(&self) -> &Core;
}

/// The parts a sink holds events with: its core, its held events, and what it does with
/// the core's outputs.
trait WaitsForMap {
    fn core_and_held(&mut self) -> (&mut Core, &mut Vec<WaitingEvent>);
    fn drain(&mut self) -> Result<(), PipelineError>;
}

/// Feeds the events held for the first prior map, in the order they came.
fn release_held(sink: &mut impl WaitsForMap) -> Result<(), PipelineError> {
    let held = std::mem::take(sink.core_and_held().1);
    for event in held {
        event.feed(sink.core_and_held().0);
        sink.drain()?;
    }
    Ok(())
}

/// Whether an event must wait for a prior map (once too many wait, they all go in).
fn must_hold(sink: &mut impl WaitsForMap) -> Result<bool, PipelineError> {
    let (core, held) = sink.core_and_held();
    if !core.landmarks().is_empty() {
        return Ok(false);
    }
    if held.len() < MAX_WAITING_FOR_MAP {
        return Ok(true);
    }
    release_held(sink)?;
    Ok(false)
}

/// A pose or scan: held while no prior map is known, else fed and its outputs drained.
fn take(sink: &mut impl WaitsForMap, event: WaitingEvent) -> Result<(), PipelineError> {
    if must_hold(sink)? {
        sink.core_and_held().1.push(event);
        return Ok(());
    }
    event.feed(sink.core_and_held().0);
    sink.drain()
}

impl WaitingEvent {
    fn feed(self, core: &mut Core) {
        match self {
            WaitingEvent::Pose(p) => core.handle_pose(p),
            WaitingEvent::Scan(s) => core.handle_scan(s),
        }
    }
}

/// What a bag run on a worker did, in order: what the main pipeline repeats to end up exactly
/// where it would have been had it taken the events itself.
#[derive(Debug)]
pub enum WorkerStep {
    /// A whole prior map was taken, with its header stamp.
    PriorMap(Vec<PriorLandmark>, Option<crate::core::Stamp>),
    /// A session ended (completed or discarded).
    Session(Box<CoreOutput>),
}

/// One bag's events through a core of its own, no store and no model: the parallel
/// replay's worker. Given a core restored with the main pipeline's landmark table, between
/// sessions, it computes the sessions the main core would, and records the
/// [`WorkerStep`]s for [`Pipeline::take_computed_session`] and
/// [`Pipeline::handle_prior_map`] to repeat in order. (Whether its start still matches the main pipeline is the caller's check.)
#[derive(Debug)]
pub struct BagWorker {
    core: Core,
    waiting_for_map: Vec<WaitingEvent>,
    steps: Vec<WorkerStep>,
}

impl BagWorker {
    /// A worker run on `core`.
    pub fn new(core: Core) -> Self {
        BagWorker {
            core,
            waiting_for_map: Vec::new(),
            steps: Vec::new(),
        }
    }

    /// Names the source of the next events.
    pub fn begin_source(&mut self, source: &str) {
        self.core.set_source(source);
    }

    /// Ends the running session, as [`Pipeline::end_session`] does.
    pub fn end_session(&mut self) -> Result<(), PipelineError> {
        release_held(self)?;
        self.core.end_session();
        self.drain()
    }

    /// What happened, in order, and the core it happened to.
    pub fn finish(self) -> (Vec<WorkerStep>, Core) {
        (self.steps, self.core)
    }
}

impl WaitsForMap for BagWorker {
    fn core_and_held(&mut self) -> (&mut Core, &mut Vec<WaitingEvent>) {
        (&mut self.core, &mut self.waiting_for_map)
    }

    fn drain(&mut self) -> Result<(), PipelineError> {
        while let Some(output) = self.core.poll_output() {
            self.steps.push(WorkerStep::Session(Box::new(output)));
        }
        Ok(())
    }
}

impl EventSink for BagWorker {
    fn handle_pose(&mut self, pose: Pose) -> Result<(), PipelineError> {
        take(self, WaitingEvent::Pose(pose))
    }
    fn handle_scan(&mut self, scan: Scan) -> Result<(), PipelineError> {
        take(self, WaitingEvent::Scan(scan))
    }
    fn handle_wrong_frame_pose(&mut self) {
        self.core.handle_wrong_frame_pose();
    }
    fn handle_prior_map(
        &mut self,
        map: &[PriorLandmark],
        stamp: Option<crate::core::Stamp>,
    ) -> Result<MapUpdate, PipelineError> {
        let update = self.core.handle_stamped_prior_map(map, stamp);
        self.steps.push(WorkerStep::PriorMap(map.to_vec(), stamp));
        if !self.core.landmarks().is_empty() {
            release_held(self)?;
        }
        Ok(update)
    }
    fn handle_active_map(&mut self, map: crate::core::ActiveMap) -> crate::core::ActiveMapUpdate {
        self.core.handle_active_map(map)
    }
    fn handle_tick(&mut self, now: crate::core::Stamp) -> Result<(), PipelineError> {
        self.core.handle_tick(now);
        self.drain()
    }
    fn core(&self) -> &Core {
        &self.core
    }
}

/// Core + store + model.
#[derive(Debug)]
pub struct Pipeline {
    waiting_for_map: Vec<WaitingEvent>,
    core: Core,
    store: StateStore,
    model_params: ModelParams,
    snapshot: Option<Snapshot>,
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
            snapshot: None,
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
    pub fn refit(&mut self) -> Result<&Snapshot, PipelineError> {
        let rows = self.core.predictors(Sessions::Completed);
        let snapshot = score(
            &rows,
            &self.model_params,
            self.core.session_count(),
            &self.policy,
            &selection_inputs(&self.core, &self.model_params),
        )?;
        self.store_snapshot(snapshot)?;
        Ok(self.snapshot.as_ref().expect("just set"))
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
        let scored_over_table = self.snapshot.as_ref().is_none_or(|s| {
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

    fn store_snapshot(&mut self, snapshot: Snapshot) -> Result<(), StoreError> {
        self.store.save_model(&StoredModel {
            summary: snapshot.summary.clone(),
            scores: snapshot
                .rows
                .iter()
                .zip(&snapshot.scores)
                .zip(&snapshot.kept)
                .map(|((r, s), k)| (r.id, *s, *k))
                .collect(),
            decisions: snapshot.decisions.clone(),
            selection: snapshot.selection.clone(),
        })?;
        self.snapshot = Some(snapshot);
        Ok(())
    }

    /// Whether the latest scores are over the reference map in force: a prior map that
    /// arrived or changed since the latest refit leaves them over other landmarks, and the
    /// selection's inputs (one per landmark of the core) no longer line up with them.
    pub fn scores_are_current(&self) -> bool {
        let landmarks = self.core.landmarks();
        self.snapshot.as_ref().is_some_and(|s| {
            s.rows.len() == landmarks.len()
                && s.rows.iter().zip(landmarks).all(|(r, l)| r.id == l.id)
        })
    }

    /// The selection in force (mode and pins).
    pub fn selection_in_force(&self) -> &SelectionInForce {
        &self.policy
    }

    /// The latest scored table (None before the first completed session).
    pub fn snapshot(&self) -> Option<&Snapshot> {
        self.snapshot.as_ref()
    }

    /// The table as it stands now: the running session's partial accumulators and
    /// persistence evidence merged in, scored by the model of the latest refit, with the
    /// decisions of the latest refit (the
    /// selection the localiser has; a landmark new since then: unknown). Labels still count
    /// completed sessions only. None before the first refit.
    pub fn live_snapshot(&self) -> Option<Snapshot> {
        let latest = self.snapshot.as_ref()?;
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
        Some(Snapshot {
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
        let Some(latest) = self.snapshot.as_ref().filter(|_| self.scores_are_current()) else {
            return Ok(false);
        };
        let snapshot = reselect(
            latest,
            &self.model_params,
            &self.policy,
            &selection_inputs(&self.core, &self.model_params),
        )?;
        self.store_snapshot(snapshot)?;
        Ok(true)
    }

    /// Puts a new selection in force (a prune_map call): the mode (or the one in force) and
    /// the pins, applied to the latest scores, stored in the state and re-applied at every
    /// refit from now on. Nothing changes when the request is refused.
    pub fn prune(&mut self, request: &PruneRequest) -> Result<&Snapshot, PruneError> {
        let latest = self.snapshot.as_ref().ok_or(PruneError::NoScores)?;
        let mut policy = self.policy.clone();
        if let Some(mode) = request.mode {
            policy.mode = mode;
        }
        let known = self.core.landmarks();
        policy.change_pins(&request.pins, |id| known.iter().any(|l| l.id == id))?;
        let snapshot = reselect(
            latest,
            &self.model_params,
            &policy,
            &selection_inputs(&self.core, &self.model_params),
        )?;
        if policy != self.policy {
            self.store.save_selection(&policy)?;
            self.policy = policy;
        }
        self.store_snapshot(snapshot)?;
        Ok(self.snapshot.as_ref().expect("just set"))
    }
}

impl WaitsForMap for Pipeline {
    fn core_and_held(&mut self) -> (&mut Core, &mut Vec<WaitingEvent>) {
        (&mut self.core, &mut self.waiting_for_map)
    }

    fn drain(&mut self) -> Result<(), PipelineError> {
        let mut refit = false;
        while let Some(output) = self.core.poll_output() {
            match output {
                CoreOutput::SessionCompleted(record) => {
                    self.store.save_session(&record)?;
                    match self.store.session_stamp(&record.id) {
                        Some(stamp) => {
                            self.snapshot_basis.files.insert(record.id.clone(), stamp);
                            self.snapshot_basis.uncovered += 1;
                        }
                        None => self.snapshot_basis.named_all = false,
                    }
                    self.completed.push(record);
                    refit = true;
                }
                CoreOutput::SessionDiscarded { source, reason, .. } => {
                    self.discarded.push((source, reason));
                }
            }
        }
        if refit {
            let basis = &mut self.snapshot_basis;
            if basis.uncovered >= SNAPSHOT_AFTER_SESSIONS
                && basis.named_all
                && snapshot_pays(&self.core, SNAPSHOT_MIN_LANDMARK_SESSIONS)
            {
                self.warnings
                    .extend(write_snapshot(&self.store, &self.core, basis));
            }
            self.refit()?;
        }
        Ok(())
    }
}

impl EventSink for Pipeline {
    fn handle_pose(&mut self, pose: Pose) -> Result<(), PipelineError> {
        Pipeline::handle_pose(self, pose)
    }
    fn handle_scan(&mut self, scan: Scan) -> Result<(), PipelineError> {
        Pipeline::handle_scan(self, scan)
    }
    fn handle_wrong_frame_pose(&mut self) {
        Pipeline::handle_wrong_frame_pose(self)
    }
    fn handle_prior_map(
        &mut self,
        map: &[PriorLandmark],
        stamp: Option<crate::core::Stamp>,
    ) -> Result<MapUpdate, PipelineError> {
        Pipeline::handle_stamped_prior_map(self, map, stamp)
    }
    fn handle_active_map(&mut self, map: crate::core::ActiveMap) -> crate::core::ActiveMapUpdate {
        Pipeline::handle_active_map(self, map)
    }
    fn handle_tick(&mut self, now: crate::core::Stamp) -> Result<(), PipelineError> {
        Pipeline::handle_tick(self, now)
    }
    fn core(&self) -> &Core {
        Pipeline::core(self)
    }
}
