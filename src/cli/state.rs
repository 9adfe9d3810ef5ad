//! `map_scorer state inspect DIR`: a human summary of a state directory (`--json`: the
//! state itself); `map_scorer state merge --out DIR STATE...`: a fleet's states as one ([`crate::merge`]).

use crate::core::Sessions;
use crate::core::{Core, CoreParams, LandmarkClass, LandmarkInfo, SessionRecord, NANOS_PER_SEC};
use crate::merge::MergeOutput;
use crate::pipeline::StoredModel;
use crate::selection::policy::SelectionInForce;
use crate::store::StateStore;
use anyhow::{Context, Result};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    action: Action,
}

#[derive(Debug, clap::Subcommand)]
enum Action {
    /// Sessions, landmarks, data-quality drops and the model of a state directory.
    Inspect {
        /// The state directory.
        dir: PathBuf,
        /// Print the state itself as JSON (marker, parameters, every session with its
        /// counts, quality, trail and per-landmark accumulators) instead of the summary.
        #[arg(long)]
        json: bool,
    },
    /// Merges the states of several vehicles (one node or replay each, with its
    /// vehicle_id) into a new state, each session counted once, and refits the model on
    /// them: the state one replay of all their bags would leave. Give the states oldest
    /// first (the landmark table's order follows them).
    Merge {
        /// The new state directory (must not exist, or be empty).
        #[arg(long)]
        out: PathBuf,
        /// Take the operator selection (prune mode and pins) of this state, when the
        /// inputs' differ.
        #[arg(long)]
        selection_from: Option<PathBuf>,
        /// ROS 2 parameter file (the node's; section `map_scorer` or `/**`): the score
        /// model's parameters for the refit.
        #[arg(long)]
        params_file: Option<PathBuf>,
        /// Also write the merged state's scored_map.csv, pruned_map.csv and summary.json
        /// into this directory, as a replay of all their bags writes them (summary.json's
        /// reading figures count nothing: no bag was read). Created if missing.
        #[arg(long, conflicts_with = "no_refit")]
        tables: Option<PathBuf>,
        /// Leave the model unfitted (no model.json): the next open refits it (a node, a
        /// replay, the next merge). For the inner merges of a tree of merges, whose refit
        /// the root's makes moot.
        #[arg(long)]
        no_refit: bool,
        /// The states to merge.
        #[arg(required = true)]
        states: Vec<PathBuf>,
    },
}

pub fn run(args: Args) -> Result<ExitCode> {
    match args.action {
        Action::Inspect { dir, json: false } => {
            print!("{}", inspect(&dir)?);
            Ok(ExitCode::SUCCESS)
        }
        Action::Inspect { dir, json: true } => {
            println!("{}", inspect_json(&dir)?);
            Ok(ExitCode::SUCCESS)
        }
        Action::Merge {
            out,
            selection_from,
            params_file,
            tables,
            no_refit,
            states,
        } => {
            let mut params = crate::params::Params::default();
            if let Some(file) = &params_file {
                for warning in params.apply_file(file, "map_scorer")? {
                    eprintln!("map_scorer: warning: {warning}");
                }
            }
            let report = crate::merge::merge(
                &out,
                &states,
                selection_from.as_deref(),
                &params.core,
                &params.model,
                match (&tables, no_refit) {
                    (Some(dir), _) => MergeOutput::RefitAndTables(dir),
                    (None, true) => MergeOutput::NoRefit,
                    (None, false) => MergeOutput::Refit,
                },
            )?;
            for warning in &report.warnings {
                eprintln!("map_scorer: warning: {warning}");
            }
            for change in &report.position_changes {
                println!("moved: {change}");
            }
            let vehicles: Vec<&str> = report
                .vehicles
                .iter()
                .map(|v| {
                    if v.is_empty() {
                        "(unnamed)"
                    } else {
                        v.as_str()
                    }
                })
                .collect();
            println!(
                "merged {} state(s) into {}: {} session(s) ({} found twice, counted once) of \
                 vehicle(s) {}; {} landmark(s), {} position change(s); {}",
                states.len(),
                out.display(),
                report.sessions,
                report.duplicates,
                vehicles.join(", "),
                report.landmarks,
                report.position_changes.len(),
                if no_refit {
                    "model not refitted (--no-refit: the next open refits it)"
                } else {
                    "model refitted"
                }
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// The state as JSON: what the binary records hold, for people and `jq` (changes nothing).
pub fn inspect_json(dir: &PathBuf) -> Result<String> {
    let (store, report) = StateStore::open_read_only(dir)
        .with_context(|| format!("opening state directory {}", dir.display()))?;
    let sessions = store.sessions()?;
    let value = serde_json::json!({
        "dir": dir.display().to_string(),
        "format": crate::store::format::FORMAT_NAME,
        "version": crate::store::FORMAT_VERSION,
        "parameters": store.recorded_parameters(),
        "partial_writes": report.removed_partial_writes,
        "interrupted": report.interrupted,
        "landmarks": store.landmarks()?.map_or(0, |l| l.len()),
        "sessions": sessions,
    });
    Ok(serde_json::to_string_pretty(&value)?)
}

fn seconds(stamp: i64) -> f64 {
    stamp as f64 / NANOS_PER_SEC as f64
}

/// The core as replay and the node would restore it: with the parameters the state
/// records, from the sessions
/// whose bins fit them. Returns the core, the entries skipped for unknown ids, and the
/// text of the parameters and of each session left out.
fn restore(
    store: &StateStore,
    landmarks: &[LandmarkInfo],
    sessions: &[SessionRecord],
) -> Result<(Core, usize, String)> {
    let mut text = String::new();
    let assumed = store.recorded_parameters().clone();
    writeln!(text, "parameters (recorded): {}", assumed.describe())?;
    // Bins that do not fit would restore into garbage: say so and leave their sessions out.
    let mut fitting = Vec::with_capacity(sessions.len());
    for s in sessions {
        match store.check_bins(s, assumed.bin_count()) {
            Ok(()) => fitting.push(s),
            Err(e) => writeln!(text, "  left out: {e}")?,
        }
    }
    let (core, skipped) = if fitting.len() == sessions.len() {
        Core::restore(
            assumed.apply(CoreParams::default()),
            landmarks.to_vec(),
            sessions,
        )?
    } else {
        let fitting: Vec<SessionRecord> = fitting.into_iter().cloned().collect();
        Core::restore(
            assumed.apply(CoreParams::default()),
            landmarks.to_vec(),
            &fitting,
        )?
    };
    Ok((core, skipped, text))
}

/// The summary text (changes nothing in the directory). The core is restored with the
/// parameters the state records, so the figures are the ones replay and the node see.
pub fn inspect(dir: &PathBuf) -> Result<String> {
    let (store, report) = StateStore::open_read_only(dir)
        .with_context(|| format!("opening state directory {}", dir.display()))?;
    let landmarks = store.landmarks()?.unwrap_or_default();
    let sessions = store.sessions()?;
    let (core, skipped, parameters) = restore(&store, &landmarks, &sessions)?;
    let mut out = String::new();
    let w = &mut out;
    writeln!(
        w,
        "state {} (format {})",
        dir.display(),
        crate::store::FORMAT_VERSION
    )?;
    w.push_str(&parameters);
    if report.removed_partial_writes > 0 {
        writeln!(
            w,
            "  {} partial write(s) of an interrupted writer (removed on the next write)",
            report.removed_partial_writes
        )?;
    }
    if let Some(interrupted) = &report.interrupted {
        writeln!(
            w,
            "  session from {} was in progress when its writer stopped: it is discarded ({})",
            interrupted.source, interrupted.note
        )?;
    }
    let count = |class| landmarks.iter().filter(|l| l.class == class).count();
    writeln!(
        w,
        "prior map: {} landmarks ({} in the latest map; {} poles, {} corners, {} unknown)",
        landmarks.len(),
        landmarks.iter().filter(|l| l.in_latest_map).count(),
        count(LandmarkClass::Pole),
        count(LandmarkClass::Corner),
        count(LandmarkClass::Unknown),
    )?;
    sessions_table(w, &sessions)?;
    let reasons: Vec<String> = core
        .quality_total()
        .reasons()
        .iter()
        .filter(|(_, n)| *n > 0)
        .map(|(r, n)| format!("{r}={n}"))
        .collect();
    writeln!(
        w,
        "data quality (all sessions): {}",
        if reasons.is_empty() {
            "clean".to_string()
        } else {
            reasons.join(" ")
        }
    )?;
    let rows = core.predictors(Sessions::Completed);
    let exposed = rows.iter().filter(|r| r.sessions_exposed > 0).count();
    let observed = rows.iter().filter(|r| r.sessions_observed > 0).count();
    let bytes: usize = core.totals().iter().map(|a| a.bytes()).sum();
    writeln!(
        w,
        "landmarks: {exposed} exposed in some session (labelled), {observed} observed, {} never exposed",
        rows.len() - exposed
    )?;
    if !rows.is_empty() {
        writeln!(
            w,
            "accumulators: {bytes} bytes in memory, {} per landmark",
            bytes / rows.len()
        )?;
    }
    if skipped > 0 {
        writeln!(
            w,
            "  {skipped} session entries name landmarks missing from landmarks.json (ignored)"
        )?;
    }
    match store.model::<serde_json::Value>()? {
        None => writeln!(w, "model: none fitted yet")?,
        Some(model) => {
            let keys: Vec<String> = model
                .as_object()
                .map(|o| o.keys().cloned().collect())
                .unwrap_or_default();
            writeln!(w, "model: stored ({})", keys.join(", "))?;
        }
    }
    selection_lines(w, &store)?;
    Ok(out)
}

/// The selection in force, its pins, and the decisions of the latest refit.
fn selection_lines(w: &mut String, store: &StateStore) -> Result<()> {
    let policy: SelectionInForce = store.selection()?.unwrap_or_default();
    writeln!(w, "selection in force: {}", policy.describe())?;
    let ids = |set: &std::collections::BTreeSet<u64>| {
        set.iter().map(u64::to_string).collect::<Vec<_>>().join(" ")
    };
    if !policy.keep_ids.is_empty() {
        writeln!(w, "  pinned kept: {}", ids(&policy.keep_ids))?;
    }
    if !policy.drop_ids.is_empty() {
        writeln!(w, "  pinned dropped: {}", ids(&policy.drop_ids))?;
    }
    if let Some(model) = store.model::<StoredModel>()? {
        if !model.decisions.is_empty() {
            let counts: Vec<String> = crate::selection::decision::counts(&model.decisions)
                .into_iter()
                .map(|(name, n)| format!("{name}={n}"))
                .collect();
            writeln!(w, "decisions: {}", counts.join(" "))?;
        }
        if let Some(cap) = model.selection.cap {
            writeln!(
                w,
                "  the drop cap bound: the rule would discard {}, max_drop_fraction allowed {}",
                cap.wanted, cap.allowed
            )?;
        }
        let sel = &model.selection;
        writeln!(w, "vanished: {}", sel.vanished)?;
        if sel.vanished_over_cap {
            writeln!(
                w,
                "  error: more than max_drop_fraction of the map is judged vanished (a wrong map or frame?)"
            )?;
        }
        if sel.coverage_readmitted > 0 || sel.coverage_points_short > 0 {
            writeln!(
                w,
                "  coverage floor: {} re-admitted; {} of {} trail points short",
                sel.coverage_readmitted, sel.coverage_points_short, sel.coverage_points_checked
            )?;
        }
    }
    Ok(())
}

/// One line per stored session: where it came from, how long, how far, what it took in and
/// what it dropped.
fn sessions_table(w: &mut String, sessions: &[crate::core::SessionRecord]) -> std::fmt::Result {
    writeln!(w, "sessions: {}", sessions.len())?;
    if !sessions.is_empty() {
        writeln!(
            w,
            "  {:<28} {:>16} {:>9} {:>9} {:>8} {:>7} {:>17} {:>7}",
            "source [vehicle]",
            "first stamp (s)",
            "duration",
            "distance",
            "poses",
            "scans",
            "matches used/in",
            "dropped"
        )?;
    }
    for s in sessions {
        let q = &s.quality;
        let dropped = q.unknown_id
            + q.non_finite
            + q.late_pose
            + q.late_scan
            + q.duplicate_stamp
            + q.no_pose
            + q.wrong_frame;
        // A named vehicle is shown with the source: both are the session's key.
        let source = if s.id.vehicle.is_empty() {
            s.id.source.clone()
        } else {
            format!("{} [{}]", s.id.source, s.id.vehicle)
        };
        writeln!(
            w,
            "  {:<28} {:>16.3} {:>8.1}s {:>8.1}m {:>8} {:>7} {:>8}/{:<8} {:>7}",
            source,
            seconds(s.id.first_stamp),
            seconds(s.last_stamp - s.id.first_stamp),
            s.distance_m,
            s.counts.poses_used,
            s.counts.scans_in,
            s.counts.matches_used,
            s.counts.matches_in,
            dropped
        )?;
    }
    Ok(())
}
