//! `map_scorer state merge`: the states of a fleet (one node or replay per vehicle, each
//! with its `vehicle_id`) as one state, exactly as one replay of all the vehicles' bags
//! would have left it.
//!
//! Exact because everything a state derives is a merge of its session records that is
//! exact in any order (the totals, the trail cells, the exposure and evidence histories:
//! see [`crate::core`]), so the merged sessions restore the core that one replay of them
//! builds, and the model is refitted on it. What is not a session is merged by rule:
//!
//! - Sessions: each counted once by its id (source, first stamp, vehicle). The same id in
//!   two states is the same drive (a state copied, or merged before): taken once if its
//!   records are equal, an error if they are not.
//! - Accumulator parameters (those a state records): must be equal, or the sessions'
//!   accumulators would not mean the same; an error names each difference.
//! - Prior maps, by landmark id: the entry of the newest map that held it wins (by the map's
//!   header stamp, [`LandmarkInfo::map_stamp`]; unstamped entries, from map files, are the
//!   oldest, and of equals the later input wins); each position that changes is reported. A
//!   landmark is in the merged latest map when the newest map of all holds it. The table's
//!   order (which orders the model's rows, so its folds) is the first input's, then the ids
//!   new in each next one: give the inputs oldest first, as one replay would read the bags.
//! - The operator's selection (mode and pins, `selection.json`): the inputs' must agree, or
//!   `--selection-from STATE` names the state whose selection is taken.
//!
//! The output is a new state directory; the inputs are only read.

use crate::core::{CoreParams, LandmarkInfo, SessionId, SessionRecord, Stamp};
use crate::model::ModelParams;
use crate::pipeline::Pipeline;
use crate::selection::policy::SelectionInForce;
use crate::store::{RecordedParams, StateStore};
use anyhow::{bail, Context, Result};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};

/// What a merge did.
#[derive(Debug, Default)]
pub struct MergeReport {
    /// Sessions in the merged state.
    pub sessions: usize,
    /// Sessions found in more than one input (counted once).
    pub duplicates: usize,
    /// The vehicles whose sessions it holds ("" for unnamed).
    pub vehicles: BTreeSet<String>,
    /// Landmarks in the merged table.
    pub landmarks: usize,
    /// One line per landmark whose position differs between the inputs: which won.
    pub position_changes: Vec<String>,
    /// What opening the inputs reported (partial writes, interrupted sessions).
    pub warnings: Vec<String>,
}

/// One input, read.
struct Input {
    dir: PathBuf,
    store: StateStore,
    params: RecordedParams,
}

/// What a merge leaves besides the merged sessions, landmarks and selection.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MergeOutput<'a> {
    /// The model refitted on the merged sessions (model.json, and the snapshot when it pays).
    Refit,
    /// The same, and the merged state's scored_map.csv, pruned_map.csv and summary.json in
    /// this directory.
    RefitAndTables(&'a Path),
    /// No refit: the state holds no model until something opens it (a node, a replay, the
    /// next merge). Inner merges of a tree: a refit there restores the core from every
    /// session, as costly as the merge itself, and the root refits anyway.
    NoRefit,
}

/// Merges the states `inputs` into the new state `out`, then (see [`MergeOutput`]) refits
/// the model with `model_params` (`base` gives the parameters a state does not record).
pub fn merge(
    out: &Path,
    inputs: &[PathBuf],
    selection_from: Option<&Path>,
    base: &CoreParams,
    model_params: &ModelParams,
    output: MergeOutput,
) -> Result<MergeReport> {
    if inputs.is_empty() {
        bail!("no state to merge");
    }
    if out.exists()
        && std::fs::read_dir(out)
            .with_context(|| format!("reading {}", out.display()))?
            .next()
            .is_some()
    {
        bail!(
            "{} exists and is not empty: merge into a new directory (an existing state \
             merges as one of the inputs)",
            out.display()
        );
    }
    let mut report = MergeReport::default();
    let mut read = Vec::with_capacity(inputs.len());
    for dir in inputs {
        let (store, opened) = StateStore::open_read_only(dir)
            .with_context(|| format!("opening state directory {}", dir.display()))?;
        if opened.removed_partial_writes > 0 {
            report.warnings.push(format!(
                "{}: {} partial write(s) of an interrupted writer are left out",
                dir.display(),
                opened.removed_partial_writes
            ));
        }
        if let Some(marker) = &opened.interrupted {
            report.warnings.push(format!(
                "{}: session {} was interrupted before it was stored ({}); it is not in \
                 the merge",
                dir.display(),
                marker.source,
                marker.note
            ));
        }
        let params = store.recorded_parameters().clone();
        read.push(Input {
            dir: dir.clone(),
            store,
            params,
        });
    }
    let first = &read[0];
    for other in &read[1..] {
        let differences = other.params.differences(&first.params);
        if !differences.is_empty() {
            let named: Vec<String> = differences
                .iter()
                .map(|m| format!("{} = {} vs {}", m.name, m.recorded, m.in_force))
                .collect();
            bail!(
                "{} and {} were built with other accumulator parameters: {}; their sessions \
                 do not merge",
                other.dir.display(),
                first.dir.display(),
                named.join(", ")
            );
        }
    }
    let sessions = merged_sessions(&read, &mut report)?;
    let landmarks = merged_landmarks(&read, &mut report)?;
    let selection = merged_selection(&read, selection_from)?;

    let recorded = first.params.clone();
    let (store, _) = StateStore::open(out, &recorded)
        .with_context(|| format!("creating state directory {}", out.display()))?;
    if let Some(landmarks) = &landmarks {
        store.save_landmarks(landmarks)?;
    }
    for record in &sessions {
        store.save_session(record)?;
    }
    if let Some(selection) = &selection {
        store.save_selection(selection)?;
    }
    drop(store);
    report.sessions = sessions.len();
    report.vehicles = sessions.iter().map(|s| s.id.vehicle.clone()).collect();
    report.landmarks = landmarks.as_ref().map_or(0, Vec::len);
    if output == MergeOutput::NoRefit {
        return Ok(report);
    }
    // Opening restores the core from the merged sessions, refits the model on them, stores
    // model.json, and writes the snapshot when the state is large enough for it to pay.
    let (pipeline, opened) =
        Pipeline::open(out, recorded.apply(base.clone()), model_params.clone())
            .with_context(|| format!("refitting the merged state {}", out.display()))?;
    report.warnings.extend(opened.warnings);
    if let MergeOutput::RefitAndTables(dir) = output {
        crate::replay::write_state_tables(&pipeline, dir)?;
    }
    Ok(report)
}

/// Every input's sessions, each once, in session order.
fn merged_sessions(read: &[Input], report: &mut MergeReport) -> Result<Vec<SessionRecord>> {
    let mut by_id: BTreeMap<SessionId, (SessionRecord, usize)> = BTreeMap::new();
    for (k, input) in read.iter().enumerate() {
        let sessions = input
            .store
            .sessions()
            .with_context(|| format!("reading the sessions of {}", input.dir.display()))?;
        for record in sessions {
            match by_id.get(&record.id) {
                Some((known, _)) if *known == record => report.duplicates += 1,
                Some((_, from)) => bail!(
                    "session {} (first stamp {}{}) is in {} and in {} with different contents: \
                     one of them is damaged, or was written by other means",
                    record.id.source,
                    record.id.first_stamp,
                    vehicle_text(&record.id.vehicle),
                    read[*from].dir.display(),
                    input.dir.display()
                ),
                None => {
                    by_id.insert(record.id.clone(), (record, k));
                }
            }
        }
    }
    let mut sessions: Vec<SessionRecord> = by_id.into_values().map(|(r, _)| r).collect();
    sessions.sort_by(|a, b| a.id.session_order(&b.id));
    Ok(sessions)
}

fn vehicle_text(vehicle: &str) -> String {
    if vehicle.is_empty() {
        String::new()
    } else {
        format!(", vehicle '{vehicle}'")
    }
}

/// The inputs' landmark tables merged by id (see the module doc); None when no input has
/// a prior map.
fn merged_landmarks(read: &[Input], report: &mut MergeReport) -> Result<Option<Vec<LandmarkInfo>>> {
    let mut tables = Vec::with_capacity(read.len());
    for input in read {
        tables.push(
            input
                .store
                .landmarks()
                .with_context(|| format!("reading the prior map of {}", input.dir.display()))?,
        );
    }
    if tables.iter().all(Option::is_none) {
        return Ok(None);
    }
    let newest: Option<Stamp> = tables
        .iter()
        .flatten()
        .flatten()
        .filter_map(|l| l.map_stamp)
        .max();
    // Per id, in first-seen order: (the winning entry, its input).
    let mut order: Vec<u64> = Vec::new();
    let mut winner: HashMap<u64, (LandmarkInfo, usize)> = HashMap::new();
    for (k, table) in tables.iter().enumerate() {
        for lm in table.iter().flatten() {
            match winner.get_mut(&lm.id) {
                None => {
                    order.push(lm.id);
                    winner.insert(lm.id, (*lm, k));
                }
                Some((held, from)) => {
                    let newer = lm.map_stamp >= held.map_stamp;
                    if lm.position != held.position {
                        let (old, new, old_k, new_k) = if newer {
                            (*held, *lm, *from, k)
                        } else {
                            (*lm, *held, k, *from)
                        };
                        report.position_changes.push(format!(
                            "landmark {}: {} in {} -> {} in {} (its newer map{})",
                            lm.id,
                            position_text(&old.position),
                            read[old_k].dir.display(),
                            position_text(&new.position),
                            read[new_k].dir.display(),
                            new.map_stamp
                                .map_or(String::new(), |s| format!(", stamp {s}"))
                        ));
                    }
                    if newer {
                        *held = *lm;
                        *from = k;
                    }
                }
            }
        }
    }
    Ok(Some(
        order
            .iter()
            .map(|id| {
                let (mut lm, _) = winner[id];
                if newest.is_some() {
                    lm.in_latest_map &= lm.map_stamp == newest;
                }
                lm
            })
            .collect(),
    ))
}

fn position_text(p: &[f64; 3]) -> String {
    format!("({}, {}, {})", p[0], p[1], p[2])
}

/// The selection in force of the merged state: `selection_from`'s, or the one the inputs
/// agree on (None: none was ever set, the default).
fn merged_selection(
    read: &[Input],
    selection_from: Option<&Path>,
) -> Result<Option<SelectionInForce>> {
    if let Some(dir) = selection_from {
        let (store, _) = StateStore::open_read_only(dir)
            .with_context(|| format!("opening state directory {}", dir.display()))?;
        return Ok(Some(store.selection()?.unwrap_or_default()));
    }
    let mut stored = Vec::with_capacity(read.len());
    for input in read {
        stored.push(input.store.selection::<SelectionInForce>()?);
    }
    let any_stored = stored.iter().any(Option::is_some);
    let selections: Vec<SelectionInForce> =
        stored.into_iter().map(Option::unwrap_or_default).collect();
    let (first, rest) = selections.split_first().expect("at least one input");
    if let Some(k) = rest.iter().position(|s| s != first) {
        bail!(
            "the operator selections differ: {} has {}, {} has {}; name the state whose \
             selection the merge takes with --selection-from STATE",
            read[0].dir.display(),
            describe(first),
            read[k + 1].dir.display(),
            describe(&rest[k])
        );
    }
    Ok(any_stored.then(|| first.clone()))
}

fn describe(s: &SelectionInForce) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| format!("{s:?}"))
}
