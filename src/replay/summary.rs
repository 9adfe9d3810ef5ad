//! What a replay writes besides its state: the outputs of every session end into the
//! output bag (as the node publishes them) and, at the end, scored_map.csv, pruned_map.csv,
//! candidate_map.csv and summary.json, the last one a typed [`ReplaySummary`].

use super::{MessageCounts, Replay, ReplayReport};
use crate::bag::reader::FileReport;
use crate::bag::writer::{BagWriter, RecordedQos};
use crate::core::DataQuality;
use crate::node::names::Names;
use crate::outputs;
use crate::params::Params;
use crate::pipeline::Pipeline;
use crate::scoring::{nan_as_null, ModelSummary};
use crate::selection::density::Peak;
use crate::selection::SelectionReport;
use crate::topics::{CANDIDATE_MAP, MARKERS, PRUNED_MAP, SCORED_MAP};
use anyhow::{Context, Result};
use serde::ser::SerializeMap;
use serde::{Serialize, Serializer};
use std::collections::BTreeMap;
use std::path::Path;

/// Writes the four outputs of one session end into the bag, as the node named `names`
/// publishes them (same markers parameter, same drawing, the candidates in the pruned map
/// and the markers as the node puts them there). Nothing before the first refit.
pub(super) fn write_outputs(
    writer: &mut BagWriter,
    pipeline: &Pipeline,
    stamp: i64,
    params: &Params,
    names: &Names,
) -> Result<()> {
    let (Some(table), Some(map), Some(candidates)) = (
        pipeline.scored_table(),
        pipeline.map_table(),
        pipeline.candidate_table(),
    ) else {
        return Ok(());
    };
    let frame = &params.core.map_frame;
    let time = stamp.max(1) as u64;
    let scored = outputs::scored_map(table, stamp, frame);
    let pruned = outputs::pruned_map(&map, stamp, frame);
    let markers = outputs::markers(&map, stamp, frame, params.node.markers_text_max);
    let candidates = outputs::scored_map(&candidates, stamp, frame);
    // The node's output topics, recorded with the latched QoS they are offered with.
    let topic = |name: &str| names.resolve(name);
    writer.write(&topic(SCORED_MAP), RecordedQos::Latched, time, &scored)?;
    writer.write(&topic(PRUNED_MAP), RecordedQos::Latched, time, &pruned)?;
    writer.write(&topic(MARKERS), RecordedQos::Latched, time, &markers)?;
    writer.write(
        &topic(CANDIDATE_MAP),
        RecordedQos::Latched,
        time,
        &candidates,
    )?;
    Ok(())
}

/// Writes scored_map.csv, pruned_map.csv (when a model was fitted) and summary.json.
pub(super) fn write_tables(
    pipeline: &Pipeline,
    out: &Path,
    report: &ReplayReport,
    localiser_map: Option<LocaliserMapSummary>,
) -> Result<()> {
    let write = |name: &str, text: String| -> Result<()> {
        let path = out.join(name);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
    };
    if let (Some(table), Some(map)) = (pipeline.scored_table(), pipeline.map_table()) {
        write("scored_map.csv", outputs::scored_map_csv(table))?;
        write("pruned_map.csv", outputs::pruned_map_csv(&map))?;
    }
    if let Some(candidates) = pipeline.scored_candidates() {
        write("candidate_map.csv", outputs::candidate_map_csv(candidates))?;
    }
    let summary = ReplaySummary::of(pipeline, report, localiser_map);
    write(
        "summary.json",
        serde_json::to_string_pretty(&summary)? + "\n",
    )
}

/// scored_map.csv, pruned_map.csv and summary.json of a state that no bag was read into (a
/// merged one), as a replay writes them: its figures the state's, its reading (messages,
/// files, sessions completed now) none. `out` is created if missing.
pub fn write_state_tables(pipeline: &Pipeline, out: &Path) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_tables(pipeline, out, &ReplayReport::default(), None)
}

/// summary.json: what a replay leaves, in the order of the file (serde keeps the fields'
/// declaration order). Users' scripts read it: a key is renamed never, added at the end.
#[derive(Debug, Serialize)]
pub struct ReplaySummary {
    /// Completed sessions in the state.
    pub sessions: u32,
    /// Landmarks scored (the table's, when nothing is scored yet).
    pub landmarks: usize,
    /// Landmarks in the pruned map.
    pub kept: usize,
    /// The auto threshold (None: keep all).
    pub threshold: Option<f64>,
    /// Landmarks per decision, every decision named (null before the first score).
    pub decisions: Option<BTreeMap<String, u64>>,
    /// The selection in force and the rails at work (null before the first score).
    pub selection: Option<SelectionReport>,
    /// Inputs dropped, by reason, over the state's sessions and the one in progress.
    pub drops: BTreeMap<&'static str, u64>,
    /// The model in force (null before the first score).
    pub model: Option<ReplayModel>,
    /// Messages read, decoded, failed, ignored.
    pub messages: MessageCounts,
    /// The localiser's map from the bags (null without `localiser_map_topic`).
    pub localiser_map: Option<LocaliserMapSummary>,
    /// Sessions this replay completed.
    pub sessions_completed_now: usize,
    /// Sessions of these bags the state already held.
    pub sessions_already_known: usize,
    /// Per file read.
    pub files: Vec<FileSummary>,
}

/// summary.json's `model`.
#[derive(Debug, Serialize)]
pub struct ReplayModel {
    /// L1 weight (null in the fallback).
    #[serde(serialize_with = "nan_as_null::serialize")]
    pub alpha: f64,
    /// Penalty (null in the fallback).
    #[serde(serialize_with = "nan_as_null::serialize")]
    pub lambda: f64,
    /// Intercept on the standardised predictors.
    #[serde(serialize_with = "nan_as_null::serialize")]
    pub intercept: f64,
    /// Coefficient per predictor used, by name, in the model's order.
    #[serde(serialize_with = "by_name")]
    pub coefficients: Vec<(String, f64)>,
    /// Training R^2 (null in the fallback).
    #[serde(serialize_with = "nan_as_null::serialize")]
    pub r_squared: f64,
    /// How the selection was made.
    pub selection: String,
    /// Density peaks the selection rule left out.
    pub ignored_peaks: Vec<Peak>,
    /// Dropped predictors, fallbacks.
    pub warnings: Vec<String>,
}

/// summary.json's `localiser_map`.
#[derive(Debug, Serialize)]
pub struct LocaliserMapSummary {
    /// `localiser_map_topic`.
    pub topic: String,
    /// Localiser maps taken.
    pub maps: u64,
    /// Their parts that could not be used.
    pub parts_dropped: u64,
    /// Ids they named that the reference map does not hold.
    pub unknown_ids: u64,
    /// `reference`, `awaited` or `localiser`.
    pub in_force: &'static str,
    /// Landmarks of the localiser map in force.
    pub landmarks: usize,
    /// Sessions that ended before any localiser map came.
    pub sessions_without_map: u32,
}

/// One file of summary.json's `files`.
#[derive(Debug, Serialize)]
pub struct FileSummary {
    /// The file (lossy where its name is not UTF-8).
    pub path: String,
    /// Messages delivered.
    pub messages: u64,
    /// Chunks skipped as corrupt.
    pub corrupt_chunks: u64,
    /// Messages lost in them.
    pub lost_messages: u64,
    /// Messages of undeclared channels, skipped.
    pub orphan_messages: u64,
    /// Why reading stopped early, if it did.
    pub cut_short: Option<String>,
}

impl ReplaySummary {
    /// The summary of a finished replay: the pipeline's state and what the replay counted.
    pub fn of(
        pipeline: &Pipeline,
        report: &ReplayReport,
        localiser_map: Option<LocaliserMapSummary>,
    ) -> ReplaySummary {
        let core = pipeline.core();
        let table = pipeline.scored_table();
        let mut drops: DataQuality = core.quality_total().clone();
        if let Some((_, q)) = core.session_quality() {
            drops.add(&q);
        }
        ReplaySummary {
            sessions: core.session_count(),
            landmarks: table.map_or(core.landmarks().len(), |t| t.rows.len()),
            kept: table.map_or(core.landmarks().len(), |t| {
                t.kept.iter().filter(|k| **k).count()
            }),
            threshold: table.and_then(|t| t.summary.threshold),
            decisions: table.map(|t| crate::selection::decision::counts(&t.decisions)),
            selection: table.map(|t| t.selection.clone()),
            drops: drops.reasons().into_iter().collect(),
            model: table.map(|t| ReplayModel::of(&t.summary)),
            messages: report.messages.clone(),
            localiser_map,
            sessions_completed_now: report.completed,
            sessions_already_known: report.duplicates,
            files: report.files.iter().map(FileSummary::of).collect(),
        }
    }
}

impl ReplayModel {
    fn of(m: &ModelSummary) -> ReplayModel {
        ReplayModel {
            alpha: m.alpha,
            lambda: m.lambda,
            intercept: m.intercept,
            coefficients: m
                .predictor_names
                .iter()
                .cloned()
                .zip(m.coefficients.iter().copied())
                .collect(),
            r_squared: m.r_squared,
            selection: m.selection.clone(),
            ignored_peaks: m.ignored_peaks.clone(),
            warnings: m.warnings.clone(),
        }
    }
}

impl FileSummary {
    fn of(f: &FileReport) -> FileSummary {
        FileSummary {
            path: f.path.display().to_string(),
            messages: f.messages,
            corrupt_chunks: f.corrupt_chunks,
            lost_messages: f.lost_messages,
            orphan_messages: f.orphan_messages,
            cut_short: f.cut_short.clone(),
        }
    }
}

/// (name, value) pairs as a JSON object, in their order; NaN as null.
fn by_name<S: Serializer>(pairs: &[(String, f64)], s: S) -> Result<S::Ok, S::Error> {
    let mut map = s.serialize_map(Some(pairs.len()))?;
    for (name, value) in pairs {
        map.serialize_entry(name, &nan_as_null::finite(*value))?;
    }
    map.end()
}

impl Replay<'_> {
    /// summary.json's `localiser_map` (None without `localiser_map_topic`), and a warning
    /// for the sessions that found no localiser map in the bags.
    pub(super) fn localiser_map_summary(&mut self) -> Option<LocaliserMapSummary> {
        let options = self.options;
        let topic = &options.params.input.localiser_map_topic;
        if topic.is_empty() {
            return None;
        }
        let counts = self.router.counts().clone();
        let status = self.pipeline.core().active_map_status();
        if status.sessions_without_map > 0 {
            self.warnings.push(format!(
                "{} session(s) ended before any localiser map came on {topic}: they counted the \
                 whole reference map (record that topic, or leave localiser_map_topic empty)",
                status.sessions_without_map
            ));
        }
        Some(LocaliserMapSummary {
            topic: topic.clone(),
            maps: counts.localiser_maps,
            parts_dropped: counts.localiser_map_parts_dropped,
            unknown_ids: counts.localiser_map_unknown_ids,
            in_force: status.in_force,
            landmarks: status.landmarks,
            sessions_without_map: status.sessions_without_map,
        })
    }
}
