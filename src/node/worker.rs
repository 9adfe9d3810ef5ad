//! The worker: the one thread that owns the pipeline. Everything the node does to it comes
//! through one queue, in arrival order: inputs (with the instant DDS delivered them), /clock,
//! service calls, the 1 Hz tick and shutdown.
//!
//! Falling behind costs latency, never data. The core decides what is late from the stamps
//! of each input alone, and the idle-gap rule runs on arrival times: each input moves the
//! core's clock to the node-clock instant it arrived, and the rule itself runs only at the
//! 1 Hz tick once every input's backlog is empty and nothing has arrived for a second. So a
//! worker held up by a refit (or a busy machine) never ends a session whose messages are
//! still queued, and a /clock that jumps ahead (the next bag of a playback) while a slower
//! reader still delivers the previous drive's scans does not cut that drive short.

use super::diagnostics::{self, Measurements};
use super::output::{OutputSender, Publication};
use super::services;
use super::work::{Backlog, Work};
use crate::convert;
use crate::core::{events::NANOS_PER_SEC, Stamp};
use crate::msgs::diagnostic_msgs::DiagnosticArray;
use crate::msgs::map_scorer_msgs::MatchedLandmarks;
use crate::msgs::map_scorer_msgs::{PruneMapRequest, PruneMapResponse, ScoredMap};
use crate::msgs::std_srvs::TriggerResponse;
use crate::outputs;
use crate::params::Params;
use crate::pipeline::{candidate_table, map_with_candidates, Pipeline, ScoredCandidates};
use crate::router::{Input, InputKind, Router};
use anyhow::Result;
use ros2_client::Publisher;
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant, SystemTime};

/// Where the worker's results go.
pub struct Outputs {
    pub latched: OutputSender,
    /// Resolved name of `~/scored_map`, for prune_map replies that point to its parts.
    pub scored_topic: String,
    pub diagnostics: Publisher<DiagnosticArray>,
    /// `~/matched_landmarks`, with `association_source: detections`.
    pub matched: Option<Publisher<MatchedLandmarks>>,
}

/// The node's clock: the system clock, or /clock with use_sim_time.
struct NodeClock {
    use_sim_time: bool,
    sim: Option<Stamp>,
    start: Instant,
    start_wall: Stamp,
}

fn wall_now() -> Stamp {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

impl NodeClock {
    /// Now, for stamping publications.
    fn now(&self) -> Stamp {
        match (self.use_sim_time, self.sim) {
            (true, Some(t)) => t,
            _ => wall_now(),
        }
    }

    /// The node-clock reading at `instant` (an arrival or a tick), for the core's idle-gap
    /// rule: monotonic on the system clock; the latest /clock with use_sim_time (None
    /// before the first one).
    fn at(&self, instant: Instant) -> Option<Stamp> {
        if self.use_sim_time {
            return self.sim;
        }
        let since = instant.saturating_duration_since(self.start).as_nanos() as i64;
        Some(self.start_wall.saturating_add(since))
    }
}

/// The worker's state (see the module doc).
pub struct Worker {
    pipeline: Pipeline,
    router: Router,
    params: Params,
    out: Outputs,
    backlogs: Vec<Arc<Backlog>>,
    /// Publishers of the inputs whose QoS the readers cannot match (see qos_check.rs).
    incompatible_qos: Arc<std::sync::atomic::AtomicU64>,
    clock: NodeClock,
    /// A session's source: the node's start time and a running number.
    source: String,
    source_started: bool,
    sessions_started: u64,
    last_input_at: Option<Instant>,
    last_refit: Option<Instant>,
    /// Node-clock stamp of the latest live (publish_period_s) publication.
    last_live_publish: Stamp,
    /// Stamp of the latest publication: each gets a later one, since consumers tell the parts
    /// of one map from another's by header.stamp (a paused /clock would repeat it).
    last_published: std::cell::Cell<Stamp>,
    measured: Measurements,
    /// The diagnostics window's figures at the latest tick.
    window: diagnostics::Window,
    /// When the inputs were subscribed (the node's start): STALE counts from here until the
    /// first input.
    subscribed_at: Instant,
    /// A test hook (`MAP_SCORER_TEST_WORK_DELAY_MS`): a delay per input item, to prove that a
    /// slow worker loses nothing.
    test_delay: Option<Duration>,
}

impl Worker {
    pub fn new(
        pipeline: Pipeline,
        params: Params,
        out: Outputs,
        backlogs: Vec<Arc<Backlog>>,
    ) -> Self {
        let start_wall = wall_now();
        let test_delay = std::env::var("MAP_SCORER_TEST_WORK_DELAY_MS")
            .ok()
            .and_then(|v| v.parse::<f64>().ok())
            .filter(|ms| ms.is_finite() && *ms > 0.0)
            .map(|ms| Duration::from_secs_f64(ms / 1e3));
        if let Some(d) = test_delay {
            tracing::warn!(
                "test hook: {:.3} ms of delay per input item",
                d.as_secs_f64() * 1e3
            );
        }
        Worker {
            router: Router::new(&params.input, &params.core),
            clock: NodeClock {
                use_sim_time: params.node.use_sim_time,
                sim: None,
                start: Instant::now(),
                start_wall,
            },
            pipeline,
            params,
            out,
            backlogs,
            incompatible_qos: Arc::new(std::sync::atomic::AtomicU64::new(0)),
            source: format!("node@{start_wall}"),
            source_started: false,
            sessions_started: 0,
            last_input_at: None,
            last_refit: None,
            last_live_publish: Stamp::MIN,
            last_published: std::cell::Cell::new(Stamp::MIN),
            measured: Measurements::default(),
            window: diagnostics::Window::default(),
            subscribed_at: Instant::now(),
            test_delay,
        }
    }

    /// Loads `prior_map_file`, when one is configured (before any input).
    pub fn load_prior_map_file(&mut self) -> Result<()> {
        if let Some(update) = self.router.load_prior_map_file(&mut self.pipeline)? {
            tracing::info!("prior map: {}", update.summary());
        }
        Ok(())
    }

    /// Handles work until shutdown (or until every sender is gone).
    /// The inputs' backlogs (new at each activation): the diagnostics report them, and the
    /// STALE clock starts now.
    /// The count of the inputs' publishers with incompatible QoS, kept by the QoS watch.
    pub fn set_incompatible_qos(&mut self, count: Arc<std::sync::atomic::AtomicU64>) {
        self.incompatible_qos = count;
    }

    pub fn set_backlogs(&mut self, backlogs: Vec<Arc<Backlog>>) {
        self.backlogs = backlogs;
        self.subscribed_at = Instant::now();
        self.last_input_at = None;
    }

    /// Handles work until `Work::Shutdown` (the session ended), then hands itself back (a
    /// lifecycle node may be activated again).
    pub fn run(mut self, rx: mpsc::Receiver<Work>) -> Result<Worker> {
        // The latest scores are there for late joiners from the start.
        if self.pipeline.scored_table().is_some() {
            self.publish();
        }
        while let Ok(work) = rx.recv() {
            let started = Instant::now();
            let kind = work.kind();
            let shutdown = matches!(work, Work::Shutdown(_));
            self.handle(work)?;
            // Input queues behind whatever the worker does: say when something held it up.
            let took = started.elapsed();
            if took > Duration::from_millis(250) {
                tracing::warn!(
                    "{kind} took {:.0} ms (input waits meanwhile)",
                    took.as_secs_f64() * 1e3
                );
            }
            if shutdown {
                break;
            }
        }
        Ok(self)
    }

    fn handle(&mut self, work: Work) -> Result<()> {
        match work {
            Work::Input(kind, input, taken) => self.input(kind, input, taken)?,
            Work::Clock(t) => self.clock.sim = Some(t),
            Work::Prune(request, reply) => {
                let response = self.prune(request);
                let _ = reply.send(response);
            }
            Work::Parameters(params) => self.set_parameters(*params)?,
            Work::SaveMap(request, reply) => {
                let response = services::save_map(
                    self.pipeline.map_table().as_deref(),
                    &request,
                    &self.params.node,
                );
                if response.success {
                    tracing::info!("save_map: {}", response.message);
                } else {
                    tracing::warn!("save_map: {}", response.message);
                }
                let _ = reply.send(response);
            }
            Work::EndSession(reply) => {
                let response = self.end_session()?;
                let _ = reply.send(response);
            }
            Work::Tick(due) => {
                if self.quiet(due) {
                    if let Some(now) = self.clock.at(due) {
                        self.pipeline.handle_tick(now)?;
                        self.after_pipeline();
                    }
                }
                self.measured.update_rates(due);
                let core = self.pipeline.core();
                let session = core.in_session().then(|| core.session_count());
                let counts = diagnostics::window_counts(core, self.router.counts());
                let span = Duration::from_secs_f64(self.params.node.diagnostics_window_s);
                self.window = self.measured.update_window(due, session, counts, span);
                for warning in self
                    .measured
                    .backlog_warnings(&self.backlogs, self.params.node.input_queue_depth)
                {
                    tracing::warn!("{warning}");
                }
                self.publish_diagnostics();
            }
            Work::Shutdown(done) => {
                self.end_session()?;
                let _ = done.send(());
            }
        }
        Ok(())
    }

    /// Whether the idle-gap rule may look at the clock: no input is queued, and none has
    /// arrived for a second (a reader can still hold what DDS is delivering).
    fn quiet(&self, due: Instant) -> bool {
        self.backlogs.iter().all(|b| b.queued() == 0)
            && self
                .last_input_at
                .is_none_or(|t| due.saturating_duration_since(t) >= Duration::from_secs(1))
    }

    fn input(&mut self, kind: InputKind, input: Input, taken: Instant) -> Result<()> {
        if let Some(b) = self.backlogs.iter().find(|b| b.kind == kind) {
            b.taken();
        }
        self.measured.arrived(kind);
        self.last_input_at = Some(taken);
        if let Some(delay) = self.test_delay {
            std::thread::sleep(delay);
        }
        let is_scan = matches!(input, Input::Scan(_));
        match &input {
            Input::Pose(_) | Input::Scan(_) => self.ensure_source()?,
            Input::Undecodable(what) => {
                tracing::warn!("dropped an undecodable {} message", what.name())
            }
            Input::MapPart(_) | Input::LocaliserMapPart(_) | Input::Transforms { .. } => {}
        }
        // The arrival instant moves the core's clock; only the quiet 1 Hz tick decides.
        if let Some(now) = self.clock.at(taken) {
            self.pipeline.advance_clock(now);
        }
        let parts_dropped = self.router.counts().map_parts_dropped;
        if let Some(update) = self.router.handle(&mut self.pipeline, input)? {
            tracing::info!("prior map: {}", update.summary());
        }
        if self.router.counts().map_parts_dropped > parts_dropped {
            tracing::warn!("dropped a part of a prior map published in parts");
        }
        for warning in self.router.take_warnings() {
            tracing::warn!("{warning}");
        }
        if is_scan {
            // Receipt to "taken by the core" (queueing and processing; the core then holds
            // the scan for the reorder horizon in stamp time).
            self.measured.scan_latency(taken.elapsed());
        }
        self.after_pipeline();
        Ok(())
    }

    /// The core's associations of the scans committed since the last call, on
    /// `~/matched_landmarks`, each in its sensor's frame (with no sensors configured, in
    /// `base_frame`: the detections are read as the vehicle's then).
    fn publish_associations(&mut self) {
        let Some(publisher) = &self.out.matched else {
            return;
        };
        for scan in self.pipeline.take_associations() {
            let frame = self.params.sensor_frame(scan.sensor);
            if let Err(e) = publisher.publish(convert::matched_landmarks(&scan, frame)) {
                tracing::warn!("publishing ~/matched_landmarks: {e:?}");
            }
        }
    }

    fn ensure_source(&mut self) -> Result<()> {
        if !self.source_started {
            // Restarts and successive drives are told apart by the running number.
            let source = format!("{}#{}", self.source, self.sessions_started);
            self.pipeline.begin_source(&source)?;
            self.source_started = true;
            self.sessions_started += 1;
        }
        Ok(())
    }

    /// Publishes what the pipeline's last step produced: the outcome of sessions it ended,
    /// and the live scores every publish_period_s of node clock.
    fn after_pipeline(&mut self) {
        self.log_pipeline_warnings();
        self.publish_associations();
        if !self.pipeline.take_completed().is_empty() {
            self.last_refit = Some(Instant::now());
            self.publish();
        }
        let period = (self.params.node.publish_period_s * NANOS_PER_SEC as f64) as Stamp;
        let now = self.clock.now();
        if period > 0
            && now.saturating_sub(self.last_live_publish) >= period
            && self.pipeline.scored_table().is_some()
        {
            self.last_live_publish = now;
            // The current model's scores of the accumulators as they stand.
            if let Some(live) = self.pipeline.live_scored_table() {
                self.publish_scored(&live);
            }
        }
    }

    /// What the pipeline could not do but carried on without (a snapshot not written).
    fn log_pipeline_warnings(&mut self) {
        for warning in self.pipeline.take_warnings() {
            tracing::warn!("{warning}");
        }
    }

    fn end_session(&mut self) -> Result<TriggerResponse> {
        // As at a bag's end in replay: what waits for transforms goes into this session or
        // is dropped, and the next drive resolves the sensors' mounts afresh.
        self.router.end_of_input(&mut self.pipeline)?;
        for warning in self.router.take_warnings() {
            tracing::warn!("{warning}");
        }
        let running = self.pipeline.core().in_session();
        self.pipeline.end_session()?;
        self.router.begin_input(&mut self.pipeline)?;
        self.log_pipeline_warnings();
        // The session's last scans, committed by its end.
        self.publish_associations();
        self.source_started = false;
        let completed = self.pipeline.take_completed();
        let discarded = self.pipeline.take_discarded();
        if !completed.is_empty() {
            self.last_refit = Some(Instant::now());
            self.publish();
        }
        let kept = self
            .pipeline
            .scored_table()
            .map_or(0, |s| s.kept.iter().filter(|k| **k).count());
        Ok(services::end_session_response(&services::SessionOutcome {
            running,
            completed: completed.last().map(|r| {
                (
                    r.id.source.as_str(),
                    r.counts.poses_used,
                    r.counts.matches_used,
                )
            }),
            discarded: discarded
                .last()
                .map(|(source, reason)| (source.as_str(), format!("{reason:?}"))),
            sessions: self.pipeline.core().session_count(),
            kept,
        }))
    }

    fn prune(&mut self, request: PruneMapRequest) -> PruneMapResponse {
        // Kept: the pruned map's landmarks, the added candidates among them.
        let counts = |pipeline: &Pipeline| {
            pipeline.map_table().map_or((0, 0), |map| {
                let kept = map.kept.iter().filter(|k| **k).count();
                let scored = pipeline.scored_table().map_or(0, |s| s.rows.len());
                (kept as u32, scored as u32)
            })
        };
        let failed = |pipeline: &Pipeline, message: String| {
            let (kept, all) = counts(pipeline);
            services::prune_failed(message, kept, all)
        };
        let asked = match services::prune_request(&request) {
            Ok(asked) => asked,
            Err(message) => return failed(&self.pipeline, message),
        };
        // No scores yet, or scores over a map that has changed since (the prior map arrived
        // after them): refit first.
        if request.refit || !self.pipeline.scores_are_current() {
            if let Err(e) = self.pipeline.refit() {
                return failed(&self.pipeline, format!("refit failed: {e}"));
            }
            self.last_refit = Some(Instant::now());
        }
        let message = match self.pipeline.prune(&asked) {
            Ok(table) => table.summary.selection.clone(),
            Err(e) => return failed(&self.pipeline, e.to_string()),
        };
        tracing::info!(
            "prune_map: {message} (in force: {})",
            self.pipeline.selection_in_force().describe()
        );
        let map = self.publish();
        let (kept_count, landmark_count) = counts(&self.pipeline);
        PruneMapResponse {
            success: true,
            message: services::parts_message(
                &message,
                kept_count as usize,
                &self.out.scored_topic,
                &map,
            ),
            map,
            kept_count,
            landmark_count,
        }
    }

    /// Publishes the scored map, the pruned map and the markers of the latest refit and the
    /// selection in force, in parts; returns what a prune_map reply carries: the scored map
    /// when it fits in one part, else its header and model fields with no landmarks and
    /// `parts` telling how many parts went out on `~/scored_map`.
    /// Takes the run-time parameters in force: the selection's go to the pipeline, which
    /// re-applies the selection to the latest scores; then everything is republished.
    fn set_parameters(&mut self, params: Params) -> Result<()> {
        self.params = params;
        match self.pipeline.set_model_params(self.params.model.clone()) {
            Ok(true) => {
                self.publish();
            }
            Ok(false) => {}
            Err(e) => tracing::warn!(
                "the new parameters hold from the next refit; re-selecting the latest scores \
                 failed: {e}"
            ),
        }
        Ok(())
    }

    fn publish(&self) -> ScoredMap {
        match self.pipeline.scored_table() {
            Some(table) => self.publish_scored(table),
            None => ScoredMap::default(),
        }
    }

    /// Publishes `table`; returns what a prune_map reply carries (see
    /// [`Worker::publish`]).
    fn publish_scored(&self, table: &crate::pipeline::ScoredTable) -> ScoredMap {
        let stamp = self
            .clock
            .now()
            .max(self.last_published.get().saturating_add(1));
        self.last_published.set(stamp);
        let frame = &self.params.core.map_frame;
        let part_bytes = self.params.node.output_part_bytes;
        let order = outputs::tile_order(table);
        let scored = outputs::scored_map_parts(table, stamp, frame, &order, part_bytes);
        let reply = if scored.len() == 1 {
            scored[0].clone()
        } else {
            ScoredMap {
                landmarks: Vec::new(),
                ..scored[0].clone()
            }
        };
        // The pruned map and the markers hold the added and proposed candidates too.
        let map = map_with_candidates(table, self.pipeline.scored_candidates());
        let map_order = match &map {
            std::borrow::Cow::Borrowed(_) => order,
            std::borrow::Cow::Owned(map) => outputs::tile_order(map),
        };
        let no_candidates = ScoredCandidates::default();
        let candidates = candidate_table(
            self.pipeline.scored_candidates().unwrap_or(&no_candidates),
            table,
        );
        let candidate_order = outputs::tile_order(&candidates);
        self.out.latched.publish(Publication {
            scored,
            pruned: outputs::pruned_map_parts(&map, stamp, frame, &map_order, part_bytes),
            markers: outputs::marker_parts(
                &map,
                stamp,
                frame,
                self.params.node.markers_text_max,
                &map_order,
                part_bytes,
            ),
            candidates: outputs::scored_map_parts(
                &candidates,
                stamp,
                frame,
                &candidate_order,
                part_bytes,
            ),
        });
        reply
    }

    fn publish_diagnostics(&self) {
        let status = diagnostics::status(&diagnostics::Report {
            core: self.pipeline.core(),
            counts: self.router.counts(),
            backlogs: &self.backlogs,
            dds_depth: self.params.node.input_queue_depth,
            measured: &self.measured,
            last_refit: self.last_refit,
            selection: self
                .pipeline
                .scored_table()
                .map(|s| (s.decisions.as_slice(), &s.selection)),
            window: self.window,
            window_s: self.params.node.diagnostics_window_s,
            drop_warn: self.params.node.diagnostics_drop_warn,
            input_age: Some((
                self.last_input_at.unwrap_or(self.subscribed_at).elapsed(),
                Duration::from_secs_f64(self.params.core.session_gap_s),
            )),
            incompatible_qos: self
                .incompatible_qos
                .load(std::sync::atomic::Ordering::Relaxed),
        });
        let _ = self.out.diagnostics.publish(DiagnosticArray {
            header: crate::msgs::std_msgs::Header {
                stamp: outputs::ros_time(self.clock.now()),
                frame_id: String::new(),
            },
            status: vec![status],
        });
    }
}
