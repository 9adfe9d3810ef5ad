//! Bag replay: rosbag2 recordings through the same pipeline the live node runs.
//!
//! Each bag is one session (split further where pose stamps jump by more than
//! `session_gap_s`), bags are taken in order of their start time, and event time is the
//! header stamp (or the bag's log time). After each session the pipeline persists, refits,
//! scores and selects; the outputs of every session end go into a bag of our own, and the
//! final tables into CSV and JSON. Nothing persisted is lost when a replay fails half-way,
//! and a rerun counts no session twice (the core recognises completed sessions).

use crate::bag::reader::{read_file, FileReport, ReadError};
use crate::bag::writer::{BagWriter, RecordedQos};
use crate::bag::{open_bag, BagInput};
use crate::convert;
use crate::core::DataQuality;
use crate::msgs::map_scorer_msgs::{LandmarkMap, MatchedLandmarks};
use crate::msgs::RosMessage;
use crate::outputs;
use crate::params::Params;
use crate::pipeline::{Pipeline, Snapshot};
use anyhow::{bail, Context, Result};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Which clock gives event time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeSource {
    /// The messages' header stamps (the default: what the node uses).
    Header,
    /// The bag's log time (receive time at the recorder).
    Log,
}

/// How to replay.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// All parameters (core, model, inputs).
    pub params: Params,
    /// The state directory.
    pub state_dir: PathBuf,
    /// Where outputs go.
    pub out_dir: PathBuf,
    /// Event time.
    pub time: TimeSource,
    /// Called now and then with (messages done, messages expected if known).
    pub progress: Option<fn(u64, Option<u64>, f64)>,
}

/// Per-topic message counts.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct MessageCounts {
    /// Messages read from the bags (all topics).
    pub read: u64,
    /// Messages of the configured topics decoded.
    pub decoded: u64,
    /// Messages of the configured topics that did not decode.
    pub failed: u64,
    /// Messages of other topics, ignored.
    pub ignored: u64,
    /// Parts of prior maps published in parts that could not be used (stale, duplicated,
    /// or of a map abandoned for a newer one).
    pub map_parts_dropped: u64,
}

/// What a replay did.
#[derive(Debug, Clone)]
pub struct ReplayReport {
    /// Per file.
    pub files: Vec<FileReport>,
    /// Counts.
    pub messages: MessageCounts,
    /// Sessions completed by this replay.
    pub completed: usize,
    /// Sessions already in the state (not counted again).
    pub duplicates: usize,
    /// Warnings to show the user.
    pub warnings: Vec<String>,
    /// Seconds spent streaming (read, decode, accumulate).
    pub streaming_s: f64,
    /// Seconds spent at session ends (persist, refit, score, write outputs).
    pub session_end_s: f64,
    /// Matches taken by the core.
    pub matches: u64,
}

/// Replays `bags` into the state at `options.state_dir`, writing outputs to `options.out_dir`.
pub fn replay(bags: &[PathBuf], options: &ReplayOptions) -> Result<ReplayReport> {
    options.params.validate()?;
    let mut inputs: Vec<BagInput> = bags.iter().map(|b| open_bag(b)).collect::<Result<_, _>>()?;
    let mut warnings: Vec<String> = inputs.iter().flat_map(|b| b.warnings.clone()).collect();
    for input in &mut inputs {
        if input.starting_time.is_none() {
            input.starting_time = first_log_time(&input.files);
        }
    }
    // Sessions in order of start time (bags whose start cannot be read go last, by name).
    inputs.sort_by_key(|b| (b.starting_time.unwrap_or(u64::MAX), b.name.clone()));
    let expected: Option<u64> = inputs
        .iter()
        .flat_map(|b| &b.files)
        .map(|f| message_count(f))
        .sum::<Option<u64>>();

    std::fs::create_dir_all(&options.out_dir)
        .with_context(|| format!("creating {}", options.out_dir.display()))?;
    let bag_out = options.out_dir.join("bag");
    if bag_out.exists() {
        std::fs::remove_dir_all(&bag_out)
            .with_context(|| format!("replacing {}", bag_out.display()))?;
    }
    let mut writer = BagWriter::create(&bag_out)?;

    let params = &options.params;
    let (mut pipeline, open) = Pipeline::open(
        &options.state_dir,
        params.core.clone(),
        params.model.clone(),
    )
    .with_context(|| format!("opening state {}", options.state_dir.display()))?;
    if let Some(interrupted) = open.interrupted {
        warnings.push(format!(
            "the session from {} was in progress when the last writer stopped: it is discarded",
            interrupted.source
        ));
    }
    warnings.extend(open.warnings);
    if let Some(file) = &params.input.prior_map_file {
        let text = std::fs::read_to_string(file)
            .with_context(|| format!("reading prior map {}", file.display()))?;
        let map = crate::mapfile::parse_prior_map_csv(&text)
            .with_context(|| format!("prior map {}", file.display()))?;
        let update = pipeline.handle_prior_map(&map)?;
        if update.changed() {
            warnings.push(format!(
                "prior map {}: {}",
                file.display(),
                update.summary()
            ));
        }
    }

    let mut report = ReplayReport {
        files: Vec::new(),
        messages: MessageCounts::default(),
        completed: 0,
        duplicates: 0,
        warnings: Vec::new(),
        streaming_s: 0.0,
        session_end_s: 0.0,
        matches: 0,
    };
    let started = Instant::now();
    let mut session_end = 0.0f64;
    let mut last_progress = Instant::now();
    let frame = params.core.map_frame.clone();
    // The markers replay writes are the node's: same parameter, same drawing.
    let text_max = params.node.markers_text_max;
    let mut frame_warned: BTreeMap<String, String> = BTreeMap::new();
    // Prior maps published in parts are reassembled across files and bags, as the node does.
    let mut assembler = convert::MapAssembler::default();

    // Writes the three outputs of one session end into the bag.
    let write_outputs = |writer: &mut BagWriter, snapshot: &Snapshot, stamp: i64| -> Result<()> {
        let time = stamp.max(1) as u64;
        let threshold = snapshot.summary.threshold;
        let scored = outputs::scored_map(snapshot, &snapshot.kept, threshold, stamp, &frame);
        let pruned = outputs::pruned_map(snapshot, &snapshot.kept, stamp, &frame);
        let markers = outputs::markers(snapshot, &snapshot.kept, stamp, &frame, text_max);
        writer.write(
            "/map_scorer/scored_map",
            RecordedQos::Latched,
            time,
            &scored,
        )?;
        writer.write(
            "/map_scorer/pruned_map",
            RecordedQos::Latched,
            time,
            &pruned,
        )?;
        writer.write("/map_scorer/markers", RecordedQos::Latched, time, &markers)?;
        Ok(())
    };

    for input in &inputs {
        pipeline.begin_source(&input.name)?;
        let mut checked: BTreeMap<String, ()> = BTreeMap::new();
        for file in &input.files {
            let counts = &mut report.messages;
            let matches = &mut report.matches;
            let mut pending_error: Option<anyhow::Error> = None;
            let file_report = read_file(file, |channel, log_time, payload| {
                counts.read += 1;
                let topic = channel.topic.as_str();
                let expected_type = if topic == params.input.pose_topic {
                    params.input.pose_type.ros_name()
                } else if topic == params.input.matches_topic {
                    MatchedLandmarks::ROS_NAME
                } else if topic == params.input.prior_map_topic
                    && params.input.prior_map_file.is_none()
                {
                    LandmarkMap::ROS_NAME
                } else {
                    counts.ignored += 1;
                    return Ok(());
                };
                if !checked.contains_key(topic) {
                    let found = channel.type_name.replacen("/msg/", "/", 1);
                    if found != expected_type.replacen("/msg/", "/", 1) {
                        return Err(format!(
                            "{}: topic {topic} carries {}, but {expected_type} is expected (see pose_type and the topic parameters)",
                            file.display(),
                            channel.type_name
                        ));
                    }
                    checked.insert(topic.to_string(), ());
                }
                let time_override = |stamp: i64| match options.time {
                    TimeSource::Header => stamp,
                    TimeSource::Log => log_time as i64,
                };
                let step = if topic == params.input.pose_topic {
                    match convert::decode_pose(params.input.pose_type, payload) {
                        Ok(mut p) => {
                            if p.frame_id != frame && !frame_warned.contains_key(topic) {
                                frame_warned.insert(topic.to_string(), p.frame_id.clone());
                            }
                            p.pose.stamp = time_override(p.pose.stamp);
                            Some(pipeline.handle_pose(p.pose))
                        }
                        Err(_) => None,
                    }
                } else if topic == params.input.matches_topic {
                    match MatchedLandmarks::from_cdr(payload) {
                        Ok(m) => {
                            let mut scan = convert::scan(&m);
                            scan.stamp = time_override(scan.stamp);
                            *matches += scan.matches.len() as u64;
                            Some(pipeline.handle_scan(scan))
                        }
                        Err(_) => None,
                    }
                } else {
                    match LandmarkMap::from_cdr(payload) {
                        Ok(m) => {
                            let dropped = assembler.dropped_parts;
                            let whole = assembler.push(&m);
                            counts.map_parts_dropped += assembler.dropped_parts - dropped;
                            match whole {
                                Some(map) => Some(pipeline.handle_prior_map(&map[..]).map(|_| ())),
                                None => Some(Ok(())),
                            }
                        }
                        Err(_) => None,
                    }
                };
                match step {
                    None => counts.failed += 1,
                    Some(Ok(())) => counts.decoded += 1,
                    Some(Err(e)) => {
                        pending_error = Some(e.into());
                        return Err("the state store failed".into());
                    }
                }
                // A session that ended inside the bag (a pose gap) gets its outputs now.
                let completed = pipeline.take_completed();
                if !completed.is_empty() {
                    let t = Instant::now();
                    for record in &completed {
                        if let Some(snapshot) = pipeline.snapshot() {
                            if let Err(e) = write_outputs(&mut writer, snapshot, record.last_stamp)
                            {
                                pending_error = Some(e);
                                return Err("writing outputs failed".into());
                            }
                        }
                    }
                    session_end += t.elapsed().as_secs_f64();
                    report.completed += completed.len();
                }
                if let Some(progress) = options.progress {
                    if counts.read.is_multiple_of(4096)
                        && last_progress.elapsed().as_millis() >= 200
                    {
                        last_progress = Instant::now();
                        progress(counts.read, expected, started.elapsed().as_secs_f64());
                    }
                }
                Ok(())
            });
            if let Some(e) = pending_error {
                return Err(e);
            }
            let file_report = match file_report {
                Ok(r) => r,
                Err(ReadError::Rejected(message)) => bail!(message),
                Err(e) => return Err(e.into()),
            };
            if let Some(cut) = &file_report.cut_short {
                warnings.push(format!(
                    "{} ends early ({cut}): recovered the {} messages before the damage",
                    file.display(),
                    file_report.messages
                ));
            }
            if file_report.corrupt_chunks > 0 {
                warnings.push(format!(
                    "{}: skipped {} corrupt chunk(s), {} message(s) lost",
                    file.display(),
                    file_report.corrupt_chunks,
                    file_report.lost_messages
                ));
            }
            report.files.push(file_report);
        }
        let t = Instant::now();
        pipeline.end_session()?;
        for record in pipeline.take_completed() {
            if let Some(snapshot) = pipeline.snapshot() {
                write_outputs(&mut writer, snapshot, record.last_stamp)?;
            }
            report.completed += 1;
        }
        for (source, reason) in pipeline.take_discarded() {
            match reason {
                crate::core::DiscardReason::Duplicate(_) => {
                    report.duplicates += 1;
                    warnings.push(format!(
                        "{source}: this session is already in the state: not counted again"
                    ));
                }
                crate::core::DiscardReason::NoPose => warnings.push(format!(
                    "{source}: no usable pose on {}: no session",
                    params.input.pose_topic
                )),
            }
        }
        session_end += t.elapsed().as_secs_f64();
    }
    for (topic, found) in frame_warned {
        warnings.push(format!(
            "{topic}: poses are in frame '{found}', not map_frame '{frame}' (used as they are)"
        ));
    }
    let t = Instant::now();
    if report.completed == 0 {
        // Nothing new (a rerun over known sessions): the bag still shows the state's scores,
        // stamped at the end of the latest session.
        if let Some(snapshot) = pipeline.snapshot() {
            let last = pipeline
                .store()
                .sessions()?
                .iter()
                .map(|s| s.last_stamp)
                .max()
                .unwrap_or(1);
            write_outputs(&mut writer, snapshot, last)?;
        }
    }
    writer.finish()?;
    write_tables(&pipeline, &options.out_dir, &report)?;
    session_end += t.elapsed().as_secs_f64();
    report.session_end_s = session_end;
    report.streaming_s = started.elapsed().as_secs_f64() - session_end;
    report.warnings = warnings;
    Ok(report)
}

/// A read-only map of a file (bags can be far larger than memory).
fn map_file(path: &Path) -> Option<memmap2::Mmap> {
    let file = std::fs::File::open(path).ok()?;
    // SAFETY: read-only, local to the caller; a file changed underneath reads as damage.
    unsafe { memmap2::Mmap::map(&file) }.ok()
}

fn first_log_time(files: &[PathBuf]) -> Option<u64> {
    let file = files.first()?;
    let map = map_file(file)?;
    if let Ok(Some(summary)) = mcap::Summary::read(&map) {
        if let Some(stats) = summary.stats {
            return Some(stats.message_start_time);
        }
    }
    let mut first = None;
    let _ = read_file(file, |_, log_time, _| {
        first = Some(log_time);
        Err("stop".into())
    });
    first
}

fn message_count(file: &Path) -> Option<u64> {
    let map = map_file(file)?;
    mcap::Summary::read(&map)
        .ok()??
        .stats
        .map(|s| s.message_count)
}

fn write_tables(pipeline: &Pipeline, out: &Path, report: &ReplayReport) -> Result<()> {
    let core = pipeline.core();
    let snapshot = pipeline.snapshot();
    let write = |name: &str, text: String| -> Result<()> {
        let path = out.join(name);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
    };
    let mut drops: DataQuality = core.quality_total().clone();
    if let Some((_, q)) = core.session_quality() {
        drops.add(q);
    }
    let drops: BTreeMap<&str, u64> = drops.reasons().into_iter().collect();
    let (landmarks, kept, threshold, model) = match snapshot {
        Some(s) => {
            write("scored_map.csv", outputs::scored_map_csv(s, &s.kept))?;
            write("pruned_map.csv", outputs::pruned_map_csv(s, &s.kept))?;
            let m = &s.summary;
            let coefficients: serde_json::Map<String, serde_json::Value> = m
                .predictor_names
                .iter()
                .zip(&m.coefficients)
                .map(|(n, c)| (n.clone(), json!(c)))
                .collect();
            let finite = |v: f64| {
                if v.is_finite() {
                    json!(v)
                } else {
                    serde_json::Value::Null
                }
            };
            (
                s.rows.len(),
                s.kept.iter().filter(|k| **k).count(),
                m.threshold,
                json!({
                    "alpha": finite(m.alpha),
                    "lambda": finite(m.lambda),
                    "intercept": finite(m.intercept),
                    "coefficients": coefficients,
                    "r_squared": finite(m.r_squared),
                    "selection": m.selection,
                    "warnings": m.warnings,
                }),
            )
        }
        None => (
            core.landmarks().len(),
            core.landmarks().len(),
            None,
            serde_json::Value::Null,
        ),
    };
    let files: Vec<serde_json::Value> = report
        .files
        .iter()
        .map(|f| {
            json!({
                "path": f.path.display().to_string(),
                "messages": f.messages,
                "corrupt_chunks": f.corrupt_chunks,
                "lost_messages": f.lost_messages,
                "orphan_messages": f.orphan_messages,
                "cut_short": f.cut_short,
            })
        })
        .collect();
    let summary = json!({
        "sessions": core.session_count(),
        "landmarks": landmarks,
        "kept": kept,
        "threshold": threshold,
        "drops": drops,
        "model": model,
        "messages": {
            "read": report.messages.read,
            "decoded": report.messages.decoded,
            "failed": report.messages.failed,
            "ignored": report.messages.ignored,
            "map_parts_dropped": report.messages.map_parts_dropped,
        },
        "sessions_completed_now": report.completed,
        "sessions_already_known": report.duplicates,
        "files": files,
    });
    write(
        "summary.json",
        serde_json::to_string_pretty(&summary)? + "\n",
    )
}
