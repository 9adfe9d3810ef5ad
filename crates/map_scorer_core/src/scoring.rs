//! Scoring without I/O: what a session end computes from a core (fit the model on every
//! completed session, score every landmark, apply the selection in force), the scored table
//! it gives ([`ScoredTable`]), what `model.json` stores of it ([`StoredModel`]), and the one way
//! to restore a core with the parameters a state recorded ([`restore_core`]). The pipeline
//! (in the `map_scorer` crate) calls these at every refit and prune; the demo's week-by-week
//! history calls them on a subset of the sessions.

use crate::core::params::RecordedParams;
use crate::core::{
    CandidateRow, Core, CoreParams, LandmarkPredictors, ParamError, SessionRecord, Sessions,
};
use crate::model::{fit, FitMode, ModelFit, ModelParamError, ModelParams, Table};
use crate::persistence::Persistence;
use crate::selection::coverage::TrailCells;
use crate::selection::modes::SelectError;
use crate::selection::policy::SelectionInForce;
use crate::selection::{decide, Candidates, Decision, SelectionReport};
use serde::{Deserialize, Serialize};

/// Why [`restore_core`] or [`score`] could not: parameters out of range.
#[derive(Debug, thiserror::Error)]
pub enum ScoringError {
    /// The core's parameters.
    #[error(transparent)]
    Params(#[from] ParamError),
    /// The model's parameters.
    #[error(transparent)]
    Model(#[from] ModelParamError),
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
    pub ignored_peaks: Vec<crate::selection::density::Peak>,
    /// Labelled landmarks fitted.
    pub labelled: usize,
    /// Dropped predictors, fallbacks.
    pub warnings: Vec<String>,
}

/// The scored table and the selection in force.
#[derive(Debug, Clone, PartialEq)]
pub struct ScoredTable {
    /// One row per known landmark.
    pub rows: Vec<LandmarkPredictors>,
    /// The score of each row.
    pub scores: Vec<f64>,
    /// The persistence estimate of each row (NaN probability: no evidence).
    pub persistence: Vec<Persistence>,
    /// The decision of each row (the selection in force: see [`crate::selection`]).
    pub decisions: Vec<Decision>,
    /// Whether each row goes into the pruned map (`decisions[i].kept()`).
    pub kept: Vec<bool>,
    /// The rails and pins at work in the selection.
    pub selection: SelectionReport,
    /// Model and selection summary.
    pub summary: ModelSummary,
    /// The model, to score rows it was not fitted on (live republishing).
    pub fitted: crate::model::FittedScore,
    /// Whether the scores come from a fitted model (false: the fallback, which prunes
    /// nothing automatically).
    pub fitted_model: bool,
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
    /// The decision per landmark, in the order of `scores`.
    pub decisions: Vec<Decision>,
    /// The selection in force and the rails at work.
    pub selection: SelectionReport,
}

/// A core restored from a state's landmark table and some of its sessions, with the
/// parameters the state recorded (`recorded`, applied over `base`). Eval and the demo's
/// week-by-week history restore cores outside the pipeline (read-only, or from a subset of
/// the sessions, which a pipeline's open does not offer); this is the one way they do it,
/// so a state is never restored with the run's parameters where it recorded others.
pub fn restore_core(
    base: &CoreParams,
    recorded: &RecordedParams,
    landmarks: Vec<crate::core::LandmarkInfo>,
    sessions: &[SessionRecord],
) -> Result<Core, ParamError> {
    let params = recorded.apply(base.clone());
    let (core, _skipped) = Core::restore(params, landmarks, sessions)?;
    Ok(core)
}

/// What the selection decides on beyond the scores: the completed sessions' trail cells
/// and exposure history (the coverage floor's inputs) and, through the core, each
/// landmark's persistence estimate.
pub struct SelectionInputs<'a> {
    /// The stored sessions' trails.
    pub trail: &'a TrailCells,
    /// Per core row: whether it can cover.
    pub can_cover: Vec<bool>,
    /// Per core row: the persistence estimate of the completed sessions.
    pub persistence: Vec<Persistence>,
}

/// The selection inputs of `core` (completed sessions only: what a refit decides on).
pub fn selection_inputs<'a>(core: &'a Core, params: &ModelParams) -> SelectionInputs<'a> {
    SelectionInputs {
        trail: core.trail_cells(),
        can_cover: can_cover(core, params.coverage_recent_sessions),
        persistence: core.persistence(&params.persistence(), Sessions::Completed),
    }
}

/// Per core row: whether the landmark may count toward the coverage floor. It must have been
/// matched in one of its last `recent_sessions` exposing sessions (it has not left) and in at
/// least half of all the sessions that exposed it (it is usually there). The second half
/// keeps out a parking spot where a car stood in the latest drive: seen in 1 of 21 sessions,
/// re-admitted for cover, it hands the localiser a landmark that is usually a stranger's car.
fn can_cover(core: &Core, recent_sessions: u32) -> Vec<bool> {
    core.recently_matched(recent_sessions)
        .into_iter()
        .zip(core.totals())
        .map(|(recent, acc)| recent && 2 * acc.sessions_observed >= acc.sessions_exposed)
        .collect()
}

/// The selection `policy` over a snapshot's scores (the model unchanged).
pub fn reselect(
    snapshot: &ScoredTable,
    params: &ModelParams,
    policy: &SelectionInForce,
    coverage: &SelectionInputs,
) -> Result<ScoredTable, SelectError> {
    let rows = &snapshot.rows;
    let ids: Vec<u64> = rows.iter().map(|r| r.id).collect();
    let in_map: Vec<bool> = rows.iter().map(|r| r.in_latest_map).collect();
    let positions: Vec<[f64; 2]> = rows
        .iter()
        .map(|r| [r.position[0], r.position[1]])
        .collect();
    let persistence_min = params.persistence_min;
    let vanished: Vec<bool> = coverage
        .persistence
        .iter()
        .map(|p| p.vanished(persistence_min))
        .collect();
    let decided = decide(
        &Candidates {
            ids: &ids,
            scores: &snapshot.scores,
            in_map: &in_map,
            positions: &positions,
            can_cover: &coverage.can_cover,
            vanished: &vanished,
            trail: coverage.trail,
            fitted: snapshot.fitted_model,
        },
        policy,
        &params.rule(),
        &params.rails(),
    )?;
    let mut out = snapshot.clone();
    out.persistence = coverage.persistence.clone();
    out.kept = decided.kept();
    out.decisions = decided.decisions;
    out.selection = decided.report;
    out.summary.threshold = decided.threshold;
    out.summary.selection = decided.message;
    out.summary.ignored_peaks = decided.ignored_peaks;
    Ok(out)
}

/// Fits, scores and selects: the session-end work, without I/O.
pub fn score(
    rows: &[LandmarkPredictors],
    params: &ModelParams,
    session_count: u32,
    policy: &SelectionInForce,
    coverage: &SelectionInputs,
) -> Result<ScoredTable, ModelParamError> {
    let table = Table::from_core(rows, &params.predictors);
    let result: ModelFit = fit(&table, params, &FitMode::LIVE)?;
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
        threshold: None,
        selection: String::new(),
        ignored_peaks: Vec::new(),
        labelled: result.labelled,
        warnings: result.warnings.clone(),
    };
    let unselected = ScoredTable {
        fitted: result.fitted_score(&table),
        fitted_model: result.model.is_some(),
        rows: rows.to_vec(),
        decisions: vec![Decision::Unknown; rows.len()],
        kept: vec![false; rows.len()],
        selection: SelectionReport::default(),
        persistence: vec![Persistence::NONE; rows.len()],
        scores: result.scores,
        summary,
    };
    Ok(reselect(&unselected, params, policy, coverage).expect("one score per row"))
}

/// The candidates as the outputs show them (`~/candidate_map`, candidate_map.csv): each
/// live candidate's row, scored by the model of the landmarks' latest refit (candidates are
/// not training rows until they are in a prior map), and its decision (see
/// [`candidate_decision`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ScoredCandidates {
    /// One row per live candidate, in founding order.
    pub rows: Vec<CandidateRow>,
    /// The score of each row.
    pub scores: Vec<f64>,
    /// The decision of each row.
    pub decisions: Vec<Decision>,
}

/// Scores `core`'s candidates with the model of `landmarks` and decides each under the
/// selection in force (see [`ScoredCandidates`]).
pub fn score_candidates(
    core: &mut Core,
    landmarks: &ScoredTable,
    params: &ModelParams,
    policy: &SelectionInForce,
) -> ScoredCandidates {
    let rows = core.candidate_rows(&params.persistence());
    let predictors: Vec<LandmarkPredictors> = rows.iter().map(|r| r.predictors).collect();
    let scores = landmarks
        .fitted
        .score(&Table::from_core(&predictors, &params.predictors));
    let mut scored = ScoredCandidates {
        rows,
        scores,
        decisions: Vec::new(),
    };
    redecide_candidates(&mut scored, params, policy);
    scored
}

/// Decides `candidates` again under `policy` and `params` (a prune_map call, a change of
/// `candidate_policy`); the rows and scores stay those of the latest refit.
pub fn redecide_candidates(
    candidates: &mut ScoredCandidates,
    params: &ModelParams,
    policy: &SelectionInForce,
) {
    candidates.decisions = candidates
        .rows
        .iter()
        .map(|r| candidate_decision(r, params, policy))
        .collect();
}

/// A candidate's decision. Rejected by an operator: `unknown`, whatever it does since.
/// Accepted, or proposed under `candidate_policy: add`: `added` (it joins the pruned map),
/// unless its persistence has fallen below `persistence_min`, which drops it as `vanished`
/// as it would a landmark. Otherwise `proposed` when it meets the proposal rule, else
/// `unknown`.
pub fn candidate_decision(
    row: &CandidateRow,
    params: &ModelParams,
    policy: &SelectionInForce,
) -> Decision {
    use crate::selection::policy::CandidatePolicy;
    if policy.rejected_candidates.contains(&row.id) {
        return Decision::Unknown;
    }
    let accepted = policy.accepted_candidates.contains(&row.id);
    let added = accepted || (row.proposed && params.candidate_policy == CandidatePolicy::Add);
    if added {
        if row.persistence.vanished(params.persistence_min) {
            Decision::DroppedVanished
        } else {
            Decision::Added
        }
    } else if row.proposed {
        Decision::Proposed
    } else {
        Decision::Unknown
    }
}

/// The candidates as a [`ScoredTable`] with the landmarks' model and selection report, so
/// that the outputs that draw a scored map draw them too (`~/candidate_map` is a
/// `ScoredMap`).
pub fn candidate_table(candidates: &ScoredCandidates, landmarks: &ScoredTable) -> ScoredTable {
    ScoredTable {
        rows: candidates.rows.iter().map(|r| r.predictors).collect(),
        scores: candidates.scores.clone(),
        persistence: candidates.rows.iter().map(|r| r.persistence).collect(),
        kept: candidates.decisions.iter().map(|d| d.kept()).collect(),
        decisions: candidates.decisions.clone(),
        selection: landmarks.selection.clone(),
        summary: landmarks.summary.clone(),
        fitted: landmarks.fitted.clone(),
        fitted_model: landmarks.fitted_model,
    }
}

/// The map the localiser gets: the landmarks, then the candidates an operator or the policy
/// added and those proposed (the latter not kept: markers draw them, the pruned map leaves
/// them out). Borrowed when no candidate is added or proposed.
pub fn map_with_candidates<'a>(
    landmarks: &'a ScoredTable,
    candidates: Option<&ScoredCandidates>,
) -> std::borrow::Cow<'a, ScoredTable> {
    use std::borrow::Cow;
    let shown = |d: &Decision| matches!(d, Decision::Added | Decision::Proposed);
    let Some(candidates) = candidates.filter(|c| c.decisions.iter().any(shown)) else {
        return Cow::Borrowed(landmarks);
    };
    let mut map = landmarks.clone();
    for ((row, score), decision) in candidates
        .rows
        .iter()
        .zip(&candidates.scores)
        .zip(&candidates.decisions)
        .filter(|(_, d)| shown(d))
    {
        map.rows.push(row.predictors);
        map.scores.push(*score);
        map.persistence.push(row.persistence);
        map.decisions.push(*decision);
        map.kept.push(decision.kept());
    }
    Cow::Owned(map)
}

/// JSON has no NaN: the one way this workspace writes a number that may not be finite
/// (NaN, an infinity) as null, and reads null back as NaN. `#[serde(with = "nan_as_null")]`
/// on a field; [`nan_as_null::finite`] where a value is built by hand.
pub mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    /// The value if finite (written as a number), None otherwise (written as null).
    pub fn finite(v: f64) -> Option<f64> {
        v.is_finite().then_some(v)
    }

    /// Serialises a finite value as itself, anything else as none (JSON null).
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        match finite(*v) {
            Some(v) => s.serialize_f64(v),
            None => s.serialize_none(),
        }
    }

    /// Reads null back as NaN.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }

    /// The same for the (id, score, kept) rows of `model.json`.
    pub mod scores {
        use super::finite;
        use serde::{Deserialize, Deserializer, Serialize, Serializer};

        /// Serialises the rows with NaN scores as null.
        pub fn serialize<S: Serializer>(
            rows: &[(u64, f64, bool)],
            s: S,
        ) -> Result<S::Ok, S::Error> {
            let rows: Vec<(u64, Option<f64>, bool)> = rows
                .iter()
                .map(|&(id, v, kept)| (id, finite(v), kept))
                .collect();
            rows.serialize(s)
        }

        /// Reads the rows with null scores back as NaN.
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{CoreParams, LandmarkClass, PriorLandmark};

    /// Five drives past two landmarks: 7 matched in the latest only (a spot where a car stood
    /// that day), 8 in the first, third and latest. Both were matched recently; only 8 is
    /// usually there, and only 8 can cover.
    #[test]
    fn a_landmark_matched_recently_but_seldom_cannot_cover() {
        let pole = |id, x| PriorLandmark {
            id,
            class: LandmarkClass::Pole,
            position: [x, 0.0, 0.0],
        };
        let mut core = Core::new(CoreParams::default()).unwrap();
        core.handle_prior_map(&[pole(7, 10.0), pole(8, 20.0)]);
        for session in 0..5i64 {
            let mut matched = Vec::new();
            if session == 4 {
                matched.push(7);
            }
            if session % 2 == 0 {
                matched.push(8);
            }
            crate::core::test_drives::drive_past(&mut core, session, -5.0, &matched);
        }
        let totals: Vec<(u32, u32)> = core
            .totals()
            .iter()
            .map(|a| (a.sessions_observed, a.sessions_exposed))
            .collect();
        assert_eq!(totals, vec![(1, 5), (3, 5)]);
        assert_eq!(core.recently_matched(3), vec![true, true]);
        let inputs = selection_inputs(&core, &ModelParams::default());
        assert_eq!(inputs.can_cover, vec![false, true]);
    }
}
