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

use crate::bag::reader::{read_file, ChannelInfo, FileReport, ReadError};
use crate::bag::writer::{BagWriter, RecordedQos};
use crate::bag::{open_bag, BagInput};
use crate::core::DataQuality;
use crate::core::{Core, LandmarkInfo};
use crate::outputs;
use crate::params::Params;
use crate::pipeline::{BagWorker, EventSink, Pipeline, Snapshot, WorkerStep};
use crate::router::{Input, Router};
use crate::topics::{MARKERS, PRUNED_MAP, SCORED_MAP};
use anyhow::{bail, Context, Result};
use serde_json::json;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Condvar, Mutex};
use std::time::Instant;

/// How many bags per job a round's workers may run ahead of the bag being taken: enough
/// that a worker never waits on the taking of one slow bag, few enough that the sessions
/// held in finished worker runs stay a handful of bags' worth.
const AHEAD_PER_JOB: usize = 2;

/// How far a round's workers may run ahead (see [`Replay::round`]): a worker may start bag
/// `i` once fewer than `ahead` bags before it are still to be taken, and none after a stop.
struct Gate {
    ahead: usize,
    /// (bags taken, stopped).
    state: Mutex<(usize, bool)>,
    changed: Condvar,
}

impl Gate {
    fn new(ahead: usize) -> Self {
        Gate {
            ahead,
            state: Mutex::new((0, false)),
            changed: Condvar::new(),
        }
    }

    /// Waits until bag `i` may be started: true, or false once stopped.
    fn wait_for(&self, i: usize) -> bool {
        let mut state = self.state.lock().unwrap_or_else(|p| p.into_inner());
        while !state.1 && i >= state.0 + self.ahead {
            state = self.changed.wait(state).unwrap_or_else(|p| p.into_inner());
        }
        !state.1
    }

    /// `taken` bags have been taken.
    fn advance(&self, taken: usize) {
        self.state.lock().unwrap_or_else(|p| p.into_inner()).0 = taken;
        self.changed.notify_all();
    }

    fn stop(&self) {
        self.state.lock().unwrap_or_else(|p| p.into_inner()).1 = true;
        self.changed.notify_all();
    }
}

/// Stops a [`Gate`] when dropped.
struct StopOnDrop<'a>(&'a Gate);

impl Drop for StopOnDrop<'_> {
    fn drop(&mut self) {
        self.0.stop();
    }
}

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
    /// Bags read and accumulated at once (see [`replay`]); 1 replays them one by one.
    pub jobs: usize,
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
    let mut run = Replay {
        options,
        pipeline,
        // Bag topics are the names a node in the root namespace would subscribe to.
        router: Router::new(&params.input.in_root_namespace(), &params.core.map_frame),
        writer: BagWriter::create(&bag_out)?,
        report: ReplayReport {
            files: Vec::new(),
            messages: MessageCounts::default(),
            completed: 0,
            duplicates: 0,
            warnings: Vec::new(),
            streaming_s: 0.0,
            session_end_s: 0.0,
            matches: 0,
            worker_runs_redone: 0,
            worker_runs_taken: 0,
        },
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
    /// Every bag, in order. With `jobs` > 1 the bags are run on `jobs` worker threads, each
    /// through a core that starts from this pipeline's landmark table
    /// (`pipeline::BagWorker`): reading, decoding and accumulating, the bulk of a replay,
    /// run in parallel, while this thread takes the finished ones in bag order
    /// ([`Replay::commit`]: persisted, refitted, written) exactly as if this pipeline had
    /// taken the events. That holds while the state a bag's events meet is the one the
    /// worker run started from: the same landmark table, no session open, the same router
    /// state, a clock not past the bag's first message. A bag whose worker run no longer
    /// matches (an earlier bag changed the map, say) starts a new round of worker runs from
    /// the new state, or is replayed here when it is the first of its round (the first bag
    /// is, when no map is known before it: it most likely brings one); with a
    /// localiser-map topic every bag is replayed here (that map's state spans bags). So any
    /// `jobs` gives the same state and outputs, bit for bit.
    fn bags(&mut self, inputs: &[BagInput]) -> Result<()> {
        let jobs = self.options.jobs.max(1);
        if jobs == 1
            || inputs.len() < 2
            || !self.options.params.input.localiser_map_topic.is_empty()
        {
            for input in inputs {
                self.bag(input)?;
            }
            return Ok(());
        }
        let mut next = 0;
        if self.pipeline.core().landmarks().is_empty() {
            // No map known yet: the first bag most likely brings one, which every worker run
            // started beside it would miss (and be redone). It is replayed here, alone.
            self.bag(&inputs[0])?;
            next = 1;
        }
        while next < inputs.len() {
            next += self.round(&inputs[next..], jobs)?;
        }
        Ok(())
    }

    /// One round of [`Replay::bags`]: `jobs` workers run `bags` in order from the
    /// state the pipeline is in now, at most [`AHEAD_PER_JOB`] x `jobs` bags ahead of the
    /// one being taken (each finished worker run holds its bag's sessions), while this thread
    /// takes them in order. Returns how many bags it took: all, or up to the first whose
    /// worker run no longer matches.
    fn round(&mut self, bags: &[BagInput], jobs: usize) -> Result<usize> {
        let start = WorkerStart {
            landmarks: self.pipeline.core().landmarks().to_vec(),
            router: self.router.for_worker(),
        };
        let options = self.options;
        let gate = Gate::new(AHEAD_PER_JOB * jobs);
        let claimed = AtomicUsize::new(0);
        let finished_runs = AtomicUsize::new(0);
        let (tx, rx) = mpsc::channel::<(usize, Result<WorkerResult>)>();
        let (taken, outcome) = std::thread::scope(|scope| {
            for _ in 0..jobs.min(bags.len()) {
                let (tx, gate, claimed, finished_runs, start) =
                    (tx.clone(), &gate, &claimed, &finished_runs, &start);
                scope.spawn(move || loop {
                    let i = claimed.fetch_add(1, Ordering::Relaxed);
                    if i >= bags.len() || !gate.wait_for(i) {
                        break;
                    }
                    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        run_on_worker(&bags[i], start, options)
                    }))
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a replay worker panicked")));
                    finished_runs.fetch_add(1, Ordering::Relaxed);
                    if tx.send((i, result)).is_err() {
                        break;
                    }
                });
            }
            drop(tx);
            // Stops the workers however this returns (an error included), so that the
            // scope's join never waits on a worker held at the gate.
            let _stop = StopOnDrop(&gate);
            self.take_in_order(bags, &start, rx, &gate)
        });
        // Worker runs done but not taken: the bag that ended the round and any after it.
        self.report.worker_runs_redone += finished_runs.into_inner() - taken;
        self.report.worker_runs_taken += taken;
        outcome
    }

    /// Takes the worker runs of `bags` from `results` in bag order (see [`Replay::round`]):
    /// (worker runs taken, bags taken or the error that stopped it).
    fn take_in_order(
        &mut self,
        bags: &[BagInput],
        start: &WorkerStart,
        results: mpsc::Receiver<(usize, Result<WorkerResult>)>,
        gate: &Gate,
    ) -> (usize, Result<usize>) {
        let mut waiting: BTreeMap<usize, Result<WorkerResult>> = BTreeMap::new();
        let mut taken = 0;
        for (position, input) in bags.iter().enumerate() {
            let outcome = loop {
                if let Some(r) = waiting.remove(&position) {
                    break r;
                }
                match results.recv() {
                    Ok((i, r)) => {
                        waiting.insert(i, r);
                    }
                    // Every worker gone before this bag's worker run: cannot happen (each
                    // claimed bag is sent), but if it did, the bag is replayed here.
                    Err(_) => break Err(anyhow::anyhow!("no worker run")),
                }
            };
            let step = match outcome {
                Ok(r) if self.still_matches(start, &r) => {
                    taken += 1;
                    self.commit(input, r)
                }
                // Replayed here: exactly what one-by-one does, errors included.
                _ if position == 0 => self.bag(input),
                _ => return (taken, Ok(position)),
            };
            if let Err(e) = step {
                return (taken, Err(e));
            }
            gate.advance(position + 1);
        }
        (taken, Ok(bags.len()))
    }

    /// Whether a worker run's start is the state the pipeline is in now (see [`Replay::bags`]).
    fn still_matches(&self, start: &WorkerStart, r: &WorkerResult) -> bool {
        let core = self.pipeline.core();
        let clock_ok = match (core.clock(), r.first_tick) {
            (Some(now), Some(first)) => now <= first,
            _ => true,
        };
        r.ended_between_sessions
            && core.between_sessions()
            && clock_ok
            && same_but_stamps(core.landmarks(), &start.landmarks)
            && self.router.runs_like(&start.router)
    }

    /// Takes a bag run on a worker: its maps and sessions in the order they happened, then the
    /// bag's end as [`Replay::bag`] has it.
    fn commit(&mut self, input: &BagInput, r: WorkerResult) -> Result<()> {
        self.pipeline.begin_source(&input.name)?;
        self.report.messages.add(&r.counts);
        for effect in r.steps {
            match effect {
                WorkerStep::PriorMap(map, stamp) => {
                    self.pipeline.handle_stamped_prior_map(&map, stamp)?;
                }
                WorkerStep::Session(output) => {
                    let t = Instant::now();
                    self.pipeline.take_computed_session(*output)?;
                    self.write_completed()?;
                    self.session_end_s += t.elapsed().as_secs_f64();
                }
            }
        }
        if let Some(clock) = r.last_clock {
            self.pipeline.advance_clock(clock);
        }
        self.router.take_worker_state(r.router);
        self.warnings.extend(r.warnings);
        self.report.files.extend(r.files);
        if let Some(progress) = self.options.progress {
            progress(
                self.report.messages.read,
                self.expected,
                self.started.elapsed().as_secs_f64(),
            );
        }
        self.end_bag()
    }

    /// One bag: one session (or more, where pose stamps jump by more than session_gap_s).
    fn bag(&mut self, input: &BagInput) -> Result<()> {
        self.pipeline.begin_source(&input.name)?;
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
        self.end_bag()
    }

    /// The end of a bag: the session still running ends (persisted, refitted, written).
    fn end_bag(&mut self) -> Result<()> {
        let t = Instant::now();
        self.pipeline.end_session()?;
        self.write_completed()?;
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

    /// Writes the outputs of the sessions completed since the last call; true if any.
    fn write_completed(&mut self) -> Result<bool> {
        let completed = self.pipeline.take_completed();
        for record in &completed {
            if let Some(snapshot) = self.pipeline.snapshot() {
                write_outputs(
                    &mut self.writer,
                    snapshot,
                    record.last_stamp,
                    &self.options.params,
                )?;
            }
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

    /// summary.json's `localiser_map` (null without `localiser_map_topic`), and a warning for
    /// the sessions that found no localiser map in the bags.
    fn localiser_map_summary(&mut self) -> serde_json::Value {
        let options = self.options;
        let topic = &options.params.input.localiser_map_topic;
        if topic.is_empty() {
            return serde_json::Value::Null;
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
        json!({
            "topic": topic,
            "maps": counts.localiser_maps,
            "parts_dropped": counts.localiser_map_parts_dropped,
            "unknown_ids": counts.localiser_map_unknown_ids,
            "in_force": status.in_force,
            "landmarks": status.landmarks,
            "sessions_without_map": status.sessions_without_map,
        })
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
            if let Some(snapshot) = self.pipeline.snapshot() {
                let last = self
                    .pipeline
                    .store()
                    .sessions()?
                    .iter()
                    .map(|s| s.last_stamp)
                    .max()
                    .unwrap_or(1);
                write_outputs(&mut self.writer, snapshot, last, &self.options.params)?;
            }
        }
        self.writer.finish()?;
        // What the router counted is the one account of matches and map parts.
        let counts = self.router.counts();
        self.report.matches = counts.matches;
        self.report.messages.map_parts_dropped = counts.map_parts_dropped;
        write_tables(
            &self.pipeline,
            &self.options.out_dir,
            &self.report,
            &localiser,
        )?;
        self.session_end_s += t.elapsed().as_secs_f64();
        let mut report = self.report;
        report.session_end_s = self.session_end_s;
        report.streaming_s = self.started.elapsed().as_secs_f64() - self.session_end_s;
        report.warnings = self.warnings;
        Ok(report)
    }
}

/// Where a group of worker runs starts (see [`Replay::bags`]).
struct WorkerStart {
    landmarks: Vec<LandmarkInfo>,
    router: Router,
}

/// One bag run on a worker thread: what [`Replay::commit`] takes over.
struct WorkerResult {
    steps: Vec<WorkerStep>,
    router: Router,
    counts: MessageCounts,
    files: Vec<FileReport>,
    warnings: Vec<String>,
    /// The clock at the bag's first routed message, and at its end.
    first_tick: Option<i64>,
    last_clock: Option<i64>,
    ended_between_sessions: bool,
}

/// Runs one bag on a worker from `start` (see [`Replay::bags`]); pure but for reading the bag.
fn run_on_worker(
    input: &BagInput,
    start: &WorkerStart,
    options: &ReplayOptions,
) -> Result<WorkerResult> {
    let (core, _) = Core::restore(options.params.core.clone(), start.landmarks.clone(), &[])?;
    let mut sink = BagWorker::new(core);
    sink.begin_source(&input.name);
    let mut router = start.router.clone();
    let (mut counts, mut warnings) = (MessageCounts::default(), Vec::new());
    let mut checked = BTreeSet::new();
    let mut first_tick = None;
    let mut files = Vec::new();
    read_bag(input, |event| {
        match event {
            BagEvent::Message(channel, log_time, payload, file) => {
                let mut intake = Intake {
                    router: &mut router,
                    counts: &mut counts,
                    checked: &mut checked,
                    warnings: &mut warnings,
                    time: options.time,
                };
                if let Some(tick) = intake.message(&mut sink, channel, log_time, payload, file)? {
                    first_tick.get_or_insert(tick);
                }
            }
            BagEvent::FileDone(file, report) => {
                warnings.extend(damage_warnings(file, &report));
                files.push(report);
            }
        }
        Ok(())
    })?;
    sink.end_session()?;
    let last_clock = sink.core().clock();
    let ended_between_sessions = sink.core().between_sessions();
    let (steps, _) = sink.finish();
    Ok(WorkerResult {
        steps,
        router,
        counts,
        files,
        warnings,
        first_tick,
        last_clock,
        ended_between_sessions,
    })
}

/// What reading a bag yields, in order.
enum BagEvent<'a> {
    /// One message: its channel, log time, payload and file.
    Message(&'a ChannelInfo, u64, &'a [u8], &'a Path),
    /// A file read to its end (or to its damage).
    FileDone(&'a Path, FileReport),
}

/// Reads every file of a bag, handing each message and then each file's report to
/// `on_event`; an error it returns stops the read and is returned.
fn read_bag(input: &BagInput, mut on_event: impl FnMut(BagEvent) -> Result<()>) -> Result<()> {
    for file in &input.files {
        let mut failure: Option<anyhow::Error> = None;
        let read = read_file(file, |channel, log_time, payload| {
            on_event(BagEvent::Message(channel, log_time, payload, file)).map_err(|e| {
                let message = format!("{e:#}");
                failure = Some(e);
                message
            })
        });
        if let Some(e) = failure {
            return Err(e);
        }
        match read {
            Ok(report) => on_event(BagEvent::FileDone(file, report))?,
            Err(ReadError::Rejected(message)) => bail!(message),
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

/// What a file's damage means for the user.
fn damage_warnings(file: &Path, file_report: &FileReport) -> Vec<String> {
    let mut warnings = Vec::new();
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
    warnings
}

/// What routing a bag's messages into a sink takes besides the sink.
struct Intake<'a> {
    router: &'a mut Router,
    counts: &'a mut MessageCounts,
    checked: &'a mut BTreeSet<String>,
    warnings: &'a mut Vec<String>,
    time: TimeSource,
}

impl Intake<'_> {
    /// One message of a bag: routed, fed to the sink with the bag's log time as the
    /// adapter clock (what the recorder saw is what a node beside it would have seen).
    /// Returns the clock it ticked to (None: not one of our topics).
    fn message(
        &mut self,
        sink: &mut impl EventSink,
        channel: &ChannelInfo,
        log_time: u64,
        payload: &[u8],
        file: &Path,
    ) -> Result<Option<i64>> {
        self.counts.read += 1;
        let topic = channel.topic.as_str();
        let Some(kind) = self.router.input_of(topic) else {
            self.counts.ignored += 1;
            return Ok(None);
        };
        if !self.checked.contains(topic) {
            let expected = self.router.expected_type(kind);
            let found = channel.type_name.replacen("/msg/", "/", 1);
            if found != expected.replacen("/msg/", "/", 1) {
                bail!(
                    "{}: topic {topic} carries {}, but {expected} is expected (see pose_type and the topic parameters)",
                    file.display(),
                    channel.type_name
                );
            }
            self.checked.insert(topic.to_string());
        }
        let mut input = self.router.decode(kind, payload);
        if self.time == TimeSource::Log {
            match &mut input {
                Input::Pose(p) => p.pose.stamp = log_time as i64,
                Input::Scan(s) => s.stamp = log_time as i64,
                _ => {}
            }
        }
        match &input {
            Input::Undecodable(_) => self.counts.failed += 1,
            _ => self.counts.decoded += 1,
        }
        sink.handle_tick(log_time as i64)?;
        self.router.handle(sink, input)?;
        self.warnings.extend(self.router.take_warnings());
        Ok(Some(log_time as i64))
    }
}

/// Writes the three outputs of one session end into the bag, as the node publishes them
/// (same markers parameter, same drawing).
fn write_outputs(
    writer: &mut BagWriter,
    snapshot: &Snapshot,
    stamp: i64,
    params: &Params,
) -> Result<()> {
    let frame = &params.core.map_frame;
    let time = stamp.max(1) as u64;
    let scored = outputs::scored_map(snapshot, stamp, frame);
    let pruned = outputs::pruned_map(snapshot, stamp, frame);
    let markers = outputs::markers(snapshot, stamp, frame, params.node.markers_text_max);
    // The node's output topics, recorded with the latched QoS they are offered with.
    let topic = crate::topics::under_default_node;
    writer.write(&topic(SCORED_MAP), RecordedQos::Latched, time, &scored)?;
    writer.write(&topic(PRUNED_MAP), RecordedQos::Latched, time, &pruned)?;
    writer.write(&topic(MARKERS), RecordedQos::Latched, time, &markers)?;
    Ok(())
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

fn write_tables(
    pipeline: &Pipeline,
    out: &Path,
    report: &ReplayReport,
    localiser_map: &serde_json::Value,
) -> Result<()> {
    let core = pipeline.core();
    let snapshot = pipeline.snapshot();
    let write = |name: &str, text: String| -> Result<()> {
        let path = out.join(name);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
    };
    let mut drops: DataQuality = core.quality_total().clone();
    if let Some((_, q)) = core.session_quality() {
        drops.add(&q);
    }
    let drops: BTreeMap<&str, u64> = drops.reasons().into_iter().collect();
    let (decisions, selection) = match snapshot {
        Some(s) => (
            json!(crate::selection::decision::counts(&s.decisions)),
            json!(s.selection),
        ),
        None => (serde_json::Value::Null, serde_json::Value::Null),
    };
    let (landmarks, kept, threshold, model) = match snapshot {
        Some(s) => {
            write("scored_map.csv", outputs::scored_map_csv(s))?;
            write("pruned_map.csv", outputs::pruned_map_csv(s))?;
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
                    "ignored_peaks": m.ignored_peaks,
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
        "decisions": decisions,
        "selection": selection,
        "drops": drops,
        "model": model,
        "messages": {
            "read": report.messages.read,
            "decoded": report.messages.decoded,
            "failed": report.messages.failed,
            "ignored": report.messages.ignored,
            "map_parts_dropped": report.messages.map_parts_dropped,
        },
        "localiser_map": localiser_map,
        "sessions_completed_now": report.completed,
        "sessions_already_known": report.duplicates,
        "files": files,
    });
    write(
        "summary.json",
        serde_json::to_string_pretty(&summary)? + "\n",
    )
}

/// The same landmark tables but for the maps' stamps ([`LandmarkInfo::map_stamp`]): every
/// bag's map restamps the table, but nothing the core computes reads a stamp, and the
/// commit applies the bag's maps (stamps included) to the pipeline itself, so a worker run
/// that started under other stamps did exactly what the pipeline would have done.
fn same_but_stamps(a: &[LandmarkInfo], b: &[LandmarkInfo]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            x.id == y.id
                && x.class == y.class
                && x.position == y.position
                && x.in_latest_map == y.in_latest_map
        })
}
