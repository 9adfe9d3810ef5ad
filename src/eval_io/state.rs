//! What an evaluation takes from a state directory: its landmarks with our scores and the
//! baseline's, read-only, and the names of the sessions it was trained on.

use crate::core::Sessions;
use crate::eval::{Drive, EvalMap};
use crate::params::Params;
use crate::pipeline::{
    restore_stored, score, selection_inputs, ModelSummary, ScoredTable, StoredModel,
};
use crate::selection::modes::Scorer;
use crate::store::StateStore;
use anyhow::{bail, Context, Result};
use std::collections::HashMap;
use std::path::Path;

/// The sources (bag names) of the state's completed sessions.
pub(crate) fn session_sources(state: &Path) -> Result<Vec<String>> {
    let (store, _) = StateStore::open_read_only(state)
        .with_context(|| format!("opening state directory {}", state.display()))?;
    Ok(store.sessions()?.into_iter().map(|s| s.id.source).collect())
}

/// A warning for each drive named like a session the state was trained on: evaluating on
/// training data flatters every scorer.
pub(crate) fn training_bag_warnings(drives: &[Drive], sources: &[String]) -> Vec<String> {
    drives
        .iter()
        .filter(|d| sources.contains(&d.name))
        .map(|d| {
            format!(
                "--bag {} has the name of a session the state was trained on: the evaluation should use held-out drives",
                d.name
            )
        })
        .collect()
}

/// (score, kept) per landmark id.
pub(crate) type ScoresById = HashMap<u64, (f64, bool)>;

/// The model the pipeline stored in model.json and its scores and auto selection by id:
/// `Ok(None)` when the state holds no model; a stored NaN score (written as null) reads as
/// NaN.
pub(crate) fn stored_scores(store: &StateStore) -> Result<Option<(ModelSummary, ScoresById)>> {
    let Some(model) = store
        .model::<StoredModel>()
        .context("model.json in the state does not read as the pipeline's stored model")?
    else {
        return Ok(None);
    };
    let scores = model
        .scores
        .into_iter()
        .map(|(id, s, kept)| (id, (s, kept)))
        .collect();
    Ok(Some((model.summary, scores)))
}

/// The state's landmarks with our scores and the baseline's (distance driven while
/// observing), and the scored table they come from.
///
/// One source for the scores and the kept flags: those the pipeline stored in model.json
/// (the state's own parameters made them), with its summary, when it holds one for every
/// landmark; else a refit on the state's sessions, as the pipeline does (with a warning
/// when a stored model exists but does not cover the map). The core is restored with the
/// parameters the state recorded ([`restore_stored`]), not the run's: its sessions were
/// accumulated with those. Not through a [`crate::pipeline::Pipeline`]: that opens the
/// state for writing, and eval only reads it.
pub(crate) fn load_eval_map(state: &Path, params: &Params) -> Result<(EvalMap, ScoredTable)> {
    if !state.is_dir() {
        bail!("{}: no such state directory", state.display());
    }
    let (store, _) = StateStore::open_read_only(state)
        .with_context(|| format!("opening state directory {}", state.display()))?;
    // From the snapshot where one holds (a large state opens in about a second instead of
    // merging every session), never writing one: eval only reads.
    let (core, warnings) = restore_stored(&params.core, &store, false)?;
    for warning in warnings {
        eprintln!("map_scorer: warning: {warning}");
    }
    if core.landmarks().is_empty() || core.session_count() == 0 {
        bail!(
            "{}: the state holds no prior map or no completed session: replay the training drives into it first",
            state.display()
        );
    }
    let rows = core.predictors(Sessions::Completed);
    let policy = store.selection()?.unwrap_or_default();
    let mut table = score(
        &rows,
        &params.model,
        core.session_count(),
        &policy,
        &selection_inputs(&core, &params.model),
    )?;
    match stored_scores(&store)? {
        Some((summary, stored)) if rows.iter().all(|r| stored.contains_key(&r.id)) => {
            let differ = rows
                .iter()
                .zip(&table.kept)
                .filter(|(r, kept)| stored[&r.id].1 != **kept)
                .count();
            if differ > 0 {
                eprintln!(
                    "map_scorer: warning: {}: a refit on the {} sessions keeps {differ} landmark(s) differently from model.json; \
                     using model.json's scores and selection (the state's own parameters made them)",
                    state.display(),
                    core.session_count()
                );
            }
            for (i, r) in rows.iter().enumerate() {
                let (s, kept) = stored[&r.id];
                table.scores[i] = s;
                table.kept[i] = kept;
            }
            table.summary = summary;
        }
        Some((_, stored)) => {
            let missing = rows.iter().filter(|r| !stored.contains_key(&r.id)).count();
            eprintln!(
                "map_scorer: warning: {}: model.json holds no score for {missing} of the {} landmarks: using a refit on the {} sessions for every score",
                state.display(),
                rows.len(),
                core.session_count()
            );
        }
        None => {}
    }
    let map = EvalMap {
        ids: rows.iter().map(|r| r.id).collect(),
        positions: rows
            .iter()
            .map(|r| [r.position[0], r.position[1]])
            .collect(),
        classes: rows.iter().map(|r| r.class).collect(),
        score: table.scores.clone(),
        // The refit's persistence on the state's own sessions (model.json stores decisions
        // only for the selection in force, which a what-if drop rate replaces).
        vanished: table
            .decisions
            .iter()
            .map(|d| *d == crate::selection::Decision::DroppedVanished)
            .collect(),
        baseline: Scorer::baseline_scores(&rows),
    };
    Ok((map, table))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stored_model_reads_back_typed_with_nan_as_null() {
        let summary: ModelSummary = serde_json::from_str(
            r#"{"session_count": 2, "predictor_names": ["spanned_angle"], "coefficients": [0.5],
                "intercept": null, "alpha": 0.5, "lambda": 0.1, "r_squared": 0.9,
                "threshold": 0.3, "selection": "auto", "ignored_peaks": [], "labelled": 4,
                "warnings": []}"#,
        )
        .unwrap();
        assert!(summary.intercept.is_nan());
        let model = StoredModel {
            summary,
            scores: vec![(7, 0.25, true), (9, f64::NAN, false)],
            decisions: Vec::new(),
            selection: Default::default(),
        };
        let text = serde_json::to_string(&model).unwrap();
        assert!(
            text.contains(r#""scores":[[7,0.25,true],[9,null,false]]"#),
            "{text}"
        );
        let back: StoredModel = serde_json::from_str(&text).unwrap();
        assert_eq!(back.scores[0], (7, 0.25, true));
        assert!(back.scores[1].1.is_nan() && !back.scores[1].2);
        assert_eq!(back.summary.threshold, Some(0.3));
    }

    #[test]
    fn a_training_bag_is_warned_about() {
        let drive = |name: &str| Drive::new(name.into(), [0.0; 3], Vec::new());
        let sources = vec!["week_01".to_string(), "week_02".to_string()];
        let w = training_bag_warnings(&[drive("week_02"), drive("week_25")], &sources);
        assert_eq!(w.len(), 1);
        assert!(
            w[0].contains("week_02") && w[0].contains("trained on"),
            "{w:?}"
        );
    }
}
