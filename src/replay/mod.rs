//! Bag replay: rosbag2 recordings through the same pipeline the live node runs.
//!
//! Each bag is one session (split further where pose stamps jump by more than
//! `session_gap_s`), bags are taken in order of their start time, and event time is the
//! header stamp (or the bag's log time). After each session the pipeline persists, refits,
//! scores and selects; the outputs of every session end go into a bag of our own, and the
//! final tables into CSV and JSON. Nothing persisted is lost when a replay fails half-way,
//! and a rerun counts no session twice (the core recognises completed sessions).
//!
//! With `localiser_map_topic` set, the localiser's map comes from the bags through the same
//! router as the node's: where in a bag it was recorded does not matter within a session
//! (see [`crate::core::active_map`]), and the one in force carries over to the next bags as
//! it does in a node that keeps running.
//!
//! `read.rs` reads a bag and routes its messages; `workers.rs` runs bags on worker threads
//! for `--jobs` above 1; `summary.rs` writes the output bag and the tables.

mod read;
mod summary;
mod workers;

pub use summary::{
    write_state_tables, FileSummary, LocaliserMapSummary, ReplayModel, ReplaySummary,
};

use crate::bag::reader::{ChannelInfo, FileReport};
use crate::bag::writer::{BagWriter, RecordedQos};
use crate::bag::{open_bag, BagInput};
use crate::core::AssociatedScan;
use crate::node::names::Names;
use crate::params::Params;
use crate::pipeline::Pipeline;
use crate::router::{Router, TF_STATIC_TOPIC, TF_TOPIC};
use crate::topics::MATCHED_LANDMARKS;
use anyhow::{Context, Result};
use read::{damage_warnings, first_log_time, message_count, read_bag, BagEvent, Intake};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;
use summary::{write_outputs, write_tables};

/// Which clock gives event time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeSource {
    /// The messages' header stamps (the default: what the node uses).
    Header,
    /// The bag's log time (receive time at the recorder).
    Log,
}

/// Whether the core's associations are kept for the output bag: only it makes them.
pub(super) fn keeps_associations(params: &Params) -> bool {
    params.core.association_source == crate::core::AssociationSource::Detections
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
    /// Bags read and accumulated at once (see [`replay`]); 1 replays them one by one.
    pub jobs: usize,
    /// The node whose recording this is, as its `-r` rules named it: its inputs (tf too)
    /// are read, and its outputs written to the output bag, on the topics that node
    /// resolves them to ([`Names::root`]: a node started without rules).
    pub names: Names,
}

impl ReplayOptions {
    /// Replays with `params` into `state_dir`, outputs into `out_dir`, as `map_scorer
    /// replay` does by default: header stamps, no progress, as many jobs as cores, and the
    /// recording of a node started without `-r` rules.
    pub fn new(params: Params, state_dir: PathBuf, out_dir: PathBuf) -> ReplayOptions {
        ReplayOptions {
            params,
            state_dir,
            out_dir,
            time: TimeSource::Header,
            progress: None,
            jobs: default_jobs(),
            names: Names::root(),
        }
    }
}

/// The default of `replay --jobs`: the core count.
pub fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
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
    /// Scans whose frame names none of the configured sensors, dropped (None, and left out
    /// of summary.json, when no sensors are configured: every scan is taken then).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unknown_sensor: Option<u64>,
    /// Transforms of /tf and /tf_static taken into the buffer, those it dropped (too old,
    /// repeated, invalid), and the poses and scans dropped because their transforms never
    /// came: None, and left out of summary.json, when the transform tree played no part
    /// (no transform read, poses from the topic, every mount configured).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub transforms: Option<u64>,
    /// See `transforms`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub transforms_dropped: Option<u64>,
    /// See `transforms`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub no_transform: Option<u64>,
    /// Raw detections in the scans taken (None, and left out of summary.json, unless
    /// `association_source` is `detections`; the associations made are the sessions'
    /// matches).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detections: Option<u64>,
}

impl MessageCounts {
    fn add(&mut self, other: &MessageCounts) {
        self.read += other.read;
        self.decoded += other.decoded;
        self.failed += other.failed;
        self.ignored += other.ignored;
        self.map_parts_dropped += other.map_parts_dropped;
    }
}

/// What a replay did.
#[derive(Debug, Clone, Default)]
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
    /// Bags run on a worker thread whose run could not be taken (it started from a
    /// state the pipeline had left: another map, a session open across bags) and was
    /// redone: the cost of `--jobs`, never its result. Workers run ahead of the bag being
    /// taken, so how many depends on timing: at most 2 x jobs per change of state.
    pub worker_runs_redone: usize,
    /// Bags taken from their worker runs (the rest were replayed on the main thread).
    pub worker_runs_taken: usize,
}

/// Replays `bags` into the state at `options.state_dir`, writing outputs to `options.out_dir`.
pub fn replay(bags: &[PathBuf], options: &ReplayOptions) -> Result<ReplayReport> {
    options.params.validate()?;
    let (inputs, mut warnings) = open_in_start_order(bags)?;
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
    let params = &options.params;
    let (pipeline, open) = Pipeline::open(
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
    if !params.input.localiser_map_topic.is_empty() {
        warnings.extend(crate::core::active_map::label_mode_warning(&params.core));
    }
    let mut pipeline = pipeline;
    pipeline.keep_associations(keeps_associations(params));
    let mut run = Replay {
        options,
        pipeline,
        // Bag topics are the names the recorded node subscribed to.
        router: Router::new(&params.input.resolved_by(&options.names), &params.core)
            .with_tf_topics(
                &options.names.resolve(TF_TOPIC),
                &options.names.resolve(TF_STATIC_TOPIC),
            ),
        writer: BagWriter::create(&bag_out)?,
        report: ReplayReport::default(),
        warnings,
        session_end_s: 0.0,
        started: Instant::now(),
        last_progress: Instant::now(),
        expected,
    };
    if let Some(update) = run.router.load_prior_map_file(&mut run.pipeline)? {
        if update.changed() {
            let file = params
                .input
                .prior_map_file
                .as_ref()
                .expect("loaded from it");
            run.warnings.push(format!(
                "prior map {}: {}",
                file.display(),
                update.summary()
            ));
        }
    }
    run.bags(&inputs)?;
    run.finish()
}

/// The bags in order of start time (bags whose start cannot be read go last, by name), and
/// the warnings found opening them.
fn open_in_start_order(bags: &[PathBuf]) -> Result<(Vec<BagInput>, Vec<String>)> {
    let mut inputs: Vec<BagInput> = bags.iter().map(|b| open_bag(b)).collect::<Result<_, _>>()?;
    let warnings = inputs.iter().flat_map(|b| b.warnings.clone()).collect();
    for input in &mut inputs {
        if input.starting_time.is_none() {
            input.starting_time = first_log_time(&input.files);
        }
    }
    inputs.sort_by_key(|b| (b.starting_time.unwrap_or(u64::MAX), b.name.clone()));
    Ok((inputs, warnings))
}

/// One replay in progress: the pipeline and the router every adapter uses, the output bag,
/// and what has been counted.
struct Replay<'a> {
    options: &'a ReplayOptions,
    pipeline: Pipeline,
    router: Router,
    writer: BagWriter,
    report: ReplayReport,
    warnings: Vec<String>,
    session_end_s: f64,
    started: Instant,
    last_progress: Instant,
    expected: Option<u64>,
}

impl Replay<'_> {
    /// One bag: one session (or more, where pose stamps jump by more than session_gap_s).
    fn bag(&mut self, input: &BagInput) -> Result<()> {
        self.pipeline.begin_source(&input.name)?;
        self.router.begin_input(&mut self.pipeline)?;
        let mut checked: BTreeSet<String> = BTreeSet::new();
        read_bag(input, |event| match event {
            BagEvent::Message(channel, log_time, payload, file) => {
                self.message(channel, log_time, payload, &mut checked, file)
            }
            BagEvent::FileDone(file, report) => {
                self.warnings.extend(damage_warnings(file, &report));
                self.report.files.push(report);
                Ok(())
            }
        })?;
        self.router.end_of_input(&mut self.pipeline)?;
        self.warnings.extend(self.router.take_warnings());
        self.end_bag()
    }

    /// The end of a bag: the session still running ends (persisted, refitted, written).
    fn end_bag(&mut self) -> Result<()> {
        let t = Instant::now();
        self.pipeline.end_session()?;
        self.write_completed()?;
        // After the bag's session outputs, so that a worker run's commit writes the same
        // sequence (its sessions, then its associations).
        let scans = self.pipeline.take_associations();
        self.write_associations(scans)?;
        self.warnings.extend(self.pipeline.take_warnings());
        for (source, reason) in self.pipeline.take_discarded() {
            match reason {
                crate::core::DiscardReason::Duplicate(_) => {
                    self.report.duplicates += 1;
                    self.warnings.push(format!(
                        "{source}: this session is already in the state: not counted again"
                    ));
                }
                crate::core::DiscardReason::NoPose => self.warnings.push(format!(
                    "{source}: no usable pose on {}: no session",
                    self.options.params.input.pose_topic
                )),
            }
        }
        self.session_end_s += t.elapsed().as_secs_f64();
        Ok(())
    }

    /// One message of a bag, through [`route_message`]; a session that ended inside the bag
    /// (a pose gap) gets its outputs at once.
    fn message(
        &mut self,
        channel: &ChannelInfo,
        log_time: u64,
        payload: &[u8],
        checked: &mut BTreeSet<String>,
        file: &Path,
    ) -> Result<()> {
        let mut intake = Intake {
            router: &mut self.router,
            counts: &mut self.report.messages,
            checked,
            warnings: &mut self.warnings,
            time: self.options.time,
        };
        intake.message(&mut self.pipeline, channel, log_time, payload, file)?;
        let t = Instant::now();
        if self.write_completed()? {
            self.session_end_s += t.elapsed().as_secs_f64();
        }
        self.progress();
        Ok(())
    }

    /// The core's associations of raw detections (`association_source: detections`), one
    /// MatchedLandmarks a scan on `~/matched_landmarks`, as the node publishes them.
    fn write_associations(&mut self, scans: Vec<AssociatedScan>) -> Result<()> {
        if scans.is_empty() {
            return Ok(());
        }
        let topic = self.options.names.resolve(MATCHED_LANDMARKS);
        let params = &self.options.params;
        for scan in &scans {
            let message = crate::convert::matched_landmarks(scan, params.sensor_frame(scan.sensor));
            let time = scan.stamp.max(1) as u64;
            self.writer
                .write(&topic, RecordedQos::Reliable, time, &message)?;
        }
        Ok(())
    }

    /// Writes the outputs of the sessions completed since the last call; true if any.
    fn write_completed(&mut self) -> Result<bool> {
        let completed = self.pipeline.take_completed();
        for record in &completed {
            write_outputs(
                &mut self.writer,
                &self.pipeline,
                record.last_stamp,
                &self.options.params,
                &self.options.names,
            )?;
        }
        self.report.completed += completed.len();
        Ok(!completed.is_empty())
    }

    fn progress(&mut self) {
        let Some(progress) = self.options.progress else {
            return;
        };
        let read = self.report.messages.read;
        if read.is_multiple_of(4096) && self.last_progress.elapsed().as_millis() >= 200 {
            self.last_progress = Instant::now();
            progress(read, self.expected, self.started.elapsed().as_secs_f64());
        }
    }

    /// The final bag message (when nothing new completed) and the tables.
    fn finish(mut self) -> Result<ReplayReport> {
        let t = Instant::now();
        let localiser = self.localiser_map_summary();
        let refitted = self.pipeline.refit_if_map_changed()?;
        if self.report.completed == 0 || refitted {
            // Nothing new (a rerun over known sessions), or a map that changed after the
            // last session end: the bag ends with the state's scores, stamped at the end
            // of the latest session.
            if self.pipeline.scored_table().is_some() {
                let last = self
                    .pipeline
                    .store()
                    .sessions()?
                    .iter()
                    .map(|s| s.last_stamp)
                    .max()
                    .unwrap_or(1);
                write_outputs(
                    &mut self.writer,
                    &self.pipeline,
                    last,
                    &self.options.params,
                    &self.options.names,
                )?;
            }
        }
        self.writer.finish()?;
        // What the router counted is the one account of matches and map parts.
        let counts = self.router.counts();
        self.report.matches = counts.matches;
        self.report.messages.map_parts_dropped = counts.map_parts_dropped;
        if !self.options.params.core.sensors.is_empty() {
            self.report.messages.unknown_sensor = Some(counts.unknown_sensor);
        }
        let params = &self.options.params;
        if params.core.association_source == crate::core::AssociationSource::Detections {
            self.report.messages.detections = Some(counts.detections);
        }
        let tf_in_play = counts.transforms + counts.transforms_dropped + counts.no_transform > 0
            || params.input.pose_source != crate::frames::PoseSource::Topic
            || params.core.sensors.iter().any(|s| s.mount.is_none());
        if tf_in_play {
            self.report.messages.transforms = Some(counts.transforms);
            self.report.messages.transforms_dropped = Some(counts.transforms_dropped);
            self.report.messages.no_transform = Some(counts.no_transform);
        }
        write_tables(
            &self.pipeline,
            &self.options.out_dir,
            &self.report,
            localiser,
        )?;
        self.session_end_s += t.elapsed().as_secs_f64();
        let mut report = self.report;
        report.session_end_s = self.session_end_s;
        report.streaming_s = self.started.elapsed().as_secs_f64() - self.session_end_s;
        report.warnings = self.warnings;
        Ok(report)
    }
}
