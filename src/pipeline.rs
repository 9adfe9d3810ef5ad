//! The pipeline every adapter drives: the core, the state store and the score model wired
//! together, so that the node, bag replay and the simulator do the same thing at a session's
//! end (persist the session, refit, score, select) and cannot drift apart.
//!
//! The core stays pure; this layer owns the I/O that follows from its outputs. Adapters
//! translate messages into [`Pipeline::handle_pose`] and friends and publish what
//! [`Pipeline::snapshot`] holds.

use crate::core::{
    Core, CoreOutput, CoreParams, DiscardReason, LandmarkPredictors, MapUpdate, Pose,
    PriorLandmark, Scan, SessionRecord,
};
use crate::model::{fit, FitMode, ModelFit, ModelParams, Table};
use crate::selection::modes::{auto_selection, select, PruneMode, Selection};
use crate::store::{InProgress, OpenReport, RecordedParams, StateStore, StoreError};
use serde::{Deserialize, Serialize};
use std::path::Path;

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

/// The model and scores in force, as stored in `model.json` and published.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelSummary {
    /// Completed sessions the model was fitted on.
    pub session_count: u32,
    /// Predictors used (after leaving out constant ones).
    pub predictor_names: Vec<String>,
    /// Coefficients on the standardised predictors.
    pub coefficients: Vec<f64>,
    /// Intercept on the standardised predictors.
    #[serde(with = "nan_as_null")]
    pub intercept: f64,
    /// L1 weight in force (NaN in the fallback).
    #[serde(with = "nan_as_null")]
    pub alpha: f64,
    /// Penalty in force (NaN in the fallback).
    #[serde(with = "nan_as_null")]
    pub lambda: f64,
    /// Training R^2 (NaN in the fallback).
    #[serde(with = "nan_as_null")]
    pub r_squared: f64,
    /// The auto threshold (None: keep all).
    pub threshold: Option<f64>,
    /// How the selection was made.
    pub selection: String,
    /// Density peaks the selection rule left out (score and share of each).
    #[serde(default)]
    pub ignored_peaks: Vec<crate::selection::density::Peak>,
    /// Labelled landmarks fitted.
    pub labelled: usize,
    /// Dropped predictors, fallbacks.
    pub warnings: Vec<String>,
}

/// The scored table in force.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// One row per known landmark.
    pub rows: Vec<LandmarkPredictors>,
    /// The score of each row.
    pub scores: Vec<f64>,
    /// The auto selection.
    pub kept: Vec<bool>,
    /// Model and selection summary.
    pub summary: ModelSummary,
    /// The model, to score rows it was not fitted on (live republishing).
    pub fitted: crate::model::FittedScore,
}

/// `model.json`: what the pipeline stored at the latest refit, read back typed by eval (so
/// the writer and the reader cannot disagree on the layout).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredModel {
    /// The model and selection in force.
    pub summary: ModelSummary,
    /// (id, score, kept) per landmark; a NaN score is written as null and read back as NaN.
    #[serde(with = "nan_as_null::scores")]
    pub scores: Vec<(u64, f64, bool)>,
}

/// A core restored from a state's landmark table and some of its sessions, with the
/// parameters the state recorded (`recorded`, applied over `base`; `base` alone for a
/// format-1 state, which records none). Eval and the demo's week-by-week history restore
/// cores outside a [`Pipeline`] (read-only, or from a subset of the sessions, which
/// [`Pipeline::open`] does not offer); this is the one way they do it, so a state is never
/// restored with the run's parameters where it recorded others.
pub fn restore_core(
    base: &CoreParams,
    recorded: Option<&RecordedParams>,
    landmarks: Vec<crate::core::LandmarkInfo>,
    sessions: &[SessionRecord],
) -> Result<Core, PipelineError> {
    let params = recorded.map_or_else(|| base.clone(), |r| r.apply(base.clone()));
    let (core, _skipped) = Core::restore(params, landmarks, sessions)?;
    Ok(core)
}

/// Events held until the first prior map arrives (a latched map can reach a live node a few
/// seconds after the first poses and scans); beyond this many they are let through, and
/// their matches count as unknown ids.
pub const MAX_WAITING_FOR_MAP: usize = 2_000_000;

#[derive(Debug)]
enum Held {
    Pose(Pose),
    Scan(Scan),
}

/// Core + store + model.
#[derive(Debug)]
pub struct Pipeline {
    waiting_for_map: Vec<Held>,
    core: Core,
    store: StateStore,
    model_params: ModelParams,
    snapshot: Option<Snapshot>,
    completed: Vec<SessionRecord>,
    discarded: Vec<(String, DiscardReason)>,
}

impl Pipeline {
    /// Opens the state at `dir` and restores the core from it. The state must have been
    /// built with the same recorded parameters as `core_params` (a new state records
    /// them, a format-1 one is upgraded: see [`crate::store`]), and every stored session's
    /// bins must fit them; the report's warnings say what an upgrade assumed.
    pub fn open(
        dir: impl AsRef<Path>,
        core_params: CoreParams,
        model_params: ModelParams,
    ) -> Result<(Pipeline, OpenReport), PipelineError> {
        // Checked before the store records them in a new state.
        core_params.validate()?;
        model_params.validate()?;
        let (store, report) = StateStore::open(dir, &RecordedParams::from_core(&core_params))?;
        let landmarks = store.landmarks()?.unwrap_or_default();
        let sessions = store.sessions()?;
        // The core merges stored sessions unchecked: a damaged one stops here instead.
        for record in &sessions {
            store.check_bins(record, core_params.bin_count())?;
        }
        let (core, _skipped) = Core::restore(core_params, landmarks, &sessions)?;
        let mut pipeline = Pipeline {
            waiting_for_map: Vec::new(),
            core,
            store,
            model_params,
            snapshot: None,
            completed: Vec::new(),
            discarded: Vec::new(),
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
        let update = self.core.handle_prior_map(map);
        if update.changed() || self.store.landmarks()?.is_none() {
            self.store.save_landmarks(self.core.landmarks())?;
        }
        if !self.core.landmarks().is_empty() {
            self.release_held()?;
        }
        Ok(update)
    }

    /// Events waiting for the first prior map.
    pub fn waiting_for_map(&self) -> usize {
        self.waiting_for_map.len()
    }

    fn release_held(&mut self) -> Result<(), PipelineError> {
        for held in std::mem::take(&mut self.waiting_for_map) {
            match held {
                Held::Pose(p) => self.core.handle_pose(p),
                Held::Scan(s) => self.core.handle_scan(s),
            }
            self.drain()?;
        }
        Ok(())
    }

    /// Whether events must wait for a prior map.
    fn hold(&mut self) -> Result<bool, PipelineError> {
        if !self.core.landmarks().is_empty() {
            return Ok(false);
        }
        if self.waiting_for_map.len() < MAX_WAITING_FOR_MAP {
            return Ok(true);
        }
        self.release_held()?;
        Ok(false)
    }

    /// A pose; a session it ends is persisted and refitted before this returns.
    pub fn handle_pose(&mut self, pose: Pose) -> Result<(), PipelineError> {
        if self.hold()? {
            self.waiting_for_map.push(Held::Pose(pose));
            return Ok(());
        }
        self.core.handle_pose(pose);
        self.drain()
    }

    /// A scan.
    pub fn handle_scan(&mut self, scan: Scan) -> Result<(), PipelineError> {
        if self.hold()? {
            self.waiting_for_map.push(Held::Scan(scan));
            return Ok(());
        }
        self.core.handle_scan(scan);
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
        self.release_held()?;
        self.core.end_session();
        self.drain()?;
        self.store.clear_in_progress()?;
        Ok(())
    }

    /// Sessions completed (and persisted) since the last call.
    pub fn take_completed(&mut self) -> Vec<SessionRecord> {
        std::mem::take(&mut self.completed)
    }

    /// Sessions discarded since the last call: (source, why).
    pub fn take_discarded(&mut self) -> Vec<(String, DiscardReason)> {
        std::mem::take(&mut self.discarded)
    }

    fn drain(&mut self) -> Result<(), PipelineError> {
        let mut refit = false;
        while let Some(output) = self.core.poll_output() {
            match output {
                CoreOutput::SessionCompleted(record) => {
                    self.store.save_session(&record)?;
                    self.completed.push(record);
                    refit = true;
                }
                CoreOutput::SessionDiscarded { source, reason, .. } => {
                    self.discarded.push((source, reason));
                }
            }
        }
        if refit {
            self.refit()?;
        }
        Ok(())
    }

    /// Refits the model on every completed session, scores every landmark, applies the
    /// auto selection and stores the result.
    pub fn refit(&mut self) -> Result<&Snapshot, PipelineError> {
        let rows = self.core.predictors(false);
        let snapshot = score(&rows, &self.model_params, self.core.session_count())?;
        self.store.save_model(&StoredModel {
            summary: snapshot.summary.clone(),
            scores: rows
                .iter()
                .zip(&snapshot.scores)
                .zip(&snapshot.kept)
                .map(|((r, s), k)| (r.id, *s, *k))
                .collect(),
        })?;
        self.snapshot = Some(snapshot);
        Ok(self.snapshot.as_ref().expect("just set"))
    }

    /// The latest scored table (None before the first completed session).
    pub fn snapshot(&self) -> Option<&Snapshot> {
        self.snapshot.as_ref()
    }

    /// The table as it stands now: the running session's partial accumulators merged in,
    /// scored by the model of the latest refit and selected by its threshold (score above
    /// it). Labels still count completed sessions only. None before the first refit.
    pub fn live_snapshot(&self) -> Option<Snapshot> {
        let latest = self.snapshot.as_ref()?;
        let rows = self.core.predictors(true);
        let table = Table::from_core(&rows, &self.model_params.predictors);
        let scores = latest.fitted.score(&table);
        let kept = scores
            .iter()
            .map(|s| latest.summary.threshold.is_none_or(|t| *s > t))
            .collect();
        Some(Snapshot {
            rows,
            scores,
            kept,
            summary: latest.summary.clone(),
            fitted: latest.fitted.clone(),
        })
    }

    /// A selection by `mode` over the latest scores (a view: nothing is deleted).
    pub fn prune(
        &self,
        mode: PruneMode,
    ) -> Option<Result<Selection, crate::selection::modes::SelectError>> {
        let snapshot = self.snapshot.as_ref()?;
        let ids: Vec<u64> = snapshot.rows.iter().map(|r| r.id).collect();
        Some(select(
            &snapshot.scores,
            &ids,
            mode,
            &self.model_params.rule(),
        ))
    }
}

/// Fits, scores and selects: the session-end work, without I/O.
pub fn score(
    rows: &[LandmarkPredictors],
    params: &ModelParams,
    session_count: u32,
) -> Result<Snapshot, PipelineError> {
    let table = Table::from_core(rows, &params.predictors);
    let result: ModelFit = fit(&table, params, &FitMode::LIVE)?;
    let ids: Vec<u64> = rows.iter().map(|r| r.id).collect();
    let selection = auto_selection(&result, &ids, &params.rule()).expect("one score per row");
    let chosen = result.model.as_ref().map(|m| &m.fit);
    let summary = ModelSummary {
        session_count,
        predictor_names: result
            .predictors
            .iter()
            .map(|p| p.name().to_string())
            .collect(),
        coefficients: chosen.map_or(vec![0.0; result.predictors.len()], |f| {
            f.coefficients.clone()
        }),
        intercept: chosen.map_or(f64::NAN, |f| f.intercept),
        alpha: chosen.map_or(f64::NAN, |f| f.alpha),
        lambda: chosen.map_or(f64::NAN, |f| f.lambda),
        r_squared: result.r_squared,
        threshold: selection.threshold,
        selection: selection.message.clone(),
        ignored_peaks: selection.ignored_peaks.clone(),
        labelled: result.labelled,
        warnings: result.warnings.clone(),
    };
    Ok(Snapshot {
        fitted: result.fitted_score(&table),
        rows: rows.to_vec(),
        scores: result.scores,
        kept: selection.kept,
        summary,
    })
}

/// JSON has no NaN: store it as null and read null back as NaN.
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }

    /// The same for the (id, score, kept) rows of `model.json`.
    pub mod scores {
        use serde::{Deserialize, Deserializer, Serialize, Serializer};

        pub fn serialize<S: Serializer>(
            rows: &[(u64, f64, bool)],
            s: S,
        ) -> Result<S::Ok, S::Error> {
            let rows: Vec<(u64, Option<f64>, bool)> = rows
                .iter()
                .map(|&(id, v, kept)| (id, v.is_finite().then_some(v), kept))
                .collect();
            rows.serialize(s)
        }

        pub fn deserialize<'de, D: Deserializer<'de>>(
            d: D,
        ) -> Result<Vec<(u64, f64, bool)>, D::Error> {
            let rows = Vec::<(u64, Option<f64>, bool)>::deserialize(d)?;
            Ok(rows
                .into_iter()
                .map(|(id, v, kept)| (id, v.unwrap_or(f64::NAN), kept))
                .collect())
        }
    }
}
