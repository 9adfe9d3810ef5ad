//! The live node: ros2-client on tokio for DDS, and one worker thread that owns the pipeline.
//!
//! Subscription tasks only decode and forward: every sample goes into the worker's queue the
//! moment DDS delivers it, so messages keep being taken while the worker refits at a session
//! end; a service call queues behind the refit and is answered when it completes. The worker
//! is the only place that touches the pipeline, so the order it sees is the order of arrival,
//! and the core's stamp ordering does the rest (live and replay agree).

use super::args::{self, RosArgs};
use super::type_name;
use crate::convert;
use crate::core::{events::NANOS_PER_SEC, PriorLandmark, Stamp};
use crate::model::select::{PruneMode, Selection};
use crate::msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use crate::msgs::geometry_msgs::{PoseStamped, PoseWithCovarianceStamped};
use crate::msgs::map_scorer_msgs::{
    LandmarkMap, MatchedLandmarks, PruneMapRequest, PruneMapResponse, ScoredMap,
};
use crate::msgs::nav_msgs::Odometry;
use crate::msgs::rosgraph_msgs::Clock;
use crate::msgs::std_srvs::{TriggerRequest, TriggerResponse};
use crate::msgs::visualization_msgs::MarkerArray;
use crate::outputs;
use crate::params::{Params, PoseType};
use crate::pipeline::Pipeline;
use anyhow::{bail, Context as _, Result};
use futures::StreamExt;
use ros2_client::{
    parameters::ParameterValue,
    qos::{Durability, History, Reliability, WhenFull},
    Context, ContextOptions, Name, Node, NodeName, NodeOptions, Publisher, QosProfile,
    ServiceMapping, ServiceTypeName,
};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime};
use tokio::sync::oneshot;

/// What the worker is asked to do, in arrival order.
///
/// Inputs carry the instant they were taken from DDS, the tick the instant it was due: the
/// worker reasons about arrival times, never about when it got round to an item (a refit
/// holds it up while input keeps queueing).
enum Work {
    Pose(crate::core::Pose, Instant),
    Scan(crate::core::Scan, Instant),
    Map(Vec<PriorLandmark>),
    Clock(Stamp),
    Undecodable(&'static str),
    /// A part of a prior map published in parts that could not be used (stale, duplicated,
    /// abandoned for a newer map).
    MapPartDropped,
    Prune(PruneMapRequest, oneshot::Sender<PruneMapResponse>),
    EndSession(oneshot::Sender<TriggerResponse>),
    Tick(Instant),
    Shutdown(oneshot::Sender<()>),
}

impl Work {
    fn kind(&self) -> &'static str {
        match self {
            Work::Pose(..) => "a pose",
            Work::Scan(..) => "a scan",
            Work::Map(_) => "a prior map",
            Work::Clock(_) => "a clock tick",
            Work::Undecodable(_) => "an undecodable message",
            Work::MapPartDropped => "a prior-map part",
            Work::Prune(..) => "prune_map",
            Work::EndSession(_) => "end_session",
            Work::Tick(_) => "the 1 Hz tick",
            Work::Shutdown(_) => "shutdown",
        }
    }
}

/// Resolves a topic or service name as ROS does: `~/x` under the node, relative names under
/// the namespace, then the remaps (matched against the name as written or as resolved).
fn resolve(name: &str, namespace: &str, node: &str, remaps: &[(String, String)]) -> String {
    let join = |a: &str, b: &str| {
        if a.ends_with('/') {
            format!("{a}{b}")
        } else {
            format!("{a}/{b}")
        }
    };
    let absolute = |n: &str| -> String {
        if let Some(rest) = n.strip_prefix("~/") {
            join(&join(namespace, node), rest)
        } else if n.starts_with('/') {
            n.to_string()
        } else {
            join(namespace, n)
        }
    };
    let resolved = absolute(name);
    for (from, to) in remaps {
        if from == name || absolute(from) == resolved {
            return absolute(to);
        }
    }
    resolved
}

fn ros_name(full: &str) -> Result<Name> {
    Name::parse(full).map_err(|e| anyhow::anyhow!("bad ROS name '{full}': {e:?}"))
}

fn input_qos(params: &Params) -> QosProfile {
    let reliability = if params.node.input_reliable {
        Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        }
    } else {
        Reliability::BestEffort
    };
    QosProfile::subscription_default()
        .reliability(reliability)
        .durability(Durability::Volatile)
        .history(History::KeepLast {
            depth: params.node.input_queue_depth,
        })
}

use super::output::{latched, OutputSender, OutputTopics, Publication};

fn reliable(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// Runs the node until SIGINT or SIGTERM. `argv` is everything after the program name.
pub fn run(argv: &[String]) -> Result<ExitCode> {
    let (ros, rest) = args::parse(argv)?;
    if let Some(extra) = rest.iter().find(|a| *a != "node") {
        bail!("unexpected argument '{extra}' (node options go after --ros-args)");
    }
    let node_name = ros.node_name.clone().unwrap_or_else(|| "map_scorer".into());
    let namespace = ros.namespace.clone().unwrap_or_else(|| "/".into());
    let fqn = resolve(&node_name, &namespace, &node_name, &[]);
    let params = load_params(&ros, &fqn)?;
    let state_dir = params
        .core
        .state_dir
        .clone()
        .unwrap_or_else(default_state_dir);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    runtime.block_on(serve(ros, params, node_name, namespace, state_dir))
}

fn default_state_dir() -> PathBuf {
    let ros_home = std::env::var_os("ROS_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".ros")))
        .unwrap_or_else(|| PathBuf::from("."));
    ros_home.join("map_scorer")
}

fn load_params(ros: &RosArgs, fqn: &str) -> Result<Params> {
    let mut params = Params::default();
    for file in &ros.params_files {
        for warning in params.apply_file(file, fqn)? {
            tracing::warn!("{warning}");
        }
    }
    for (name, value) in &ros.params {
        params
            .set_from_text(name, value)
            .with_context(|| format!("-p {name}:={value}"))?;
    }
    params.validate()?;
    Ok(params)
}

async fn serve(
    ros: RosArgs,
    params: Params,
    node_name: String,
    namespace: String,
    state_dir: PathBuf,
) -> Result<ExitCode> {
    let domain = match std::env::var("ROS_DOMAIN_ID") {
        Ok(v) if !v.is_empty() => v
            .parse::<u16>()
            .with_context(|| format!("ROS_DOMAIN_ID '{v}' is not a domain number"))?,
        _ => 0,
    };
    let context = Context::with_options(ContextOptions::new().domain_id(domain))?;
    // Every parameter is visible through the ROS parameter services (get, list, describe);
    // they are read at start-up, so setting one at run time is refused with the reason.
    let in_force = declared(&params);
    let initial = in_force.clone();
    let mut options = NodeOptions::new()
        .enable_rosout(true)
        .parameter_validator(Box::new(move |name, value| {
            // The declarations themselves pass; any change is refused.
            if initial.iter().any(|(n, v)| *n == name && v == value) {
                Ok(())
            } else {
                Err(format!(
                    "map_scorer reads '{name}' at start-up only: restart the node with -p {name}:=VALUE"
                ))
            }
        }));
    for (name, value) in in_force {
        options = options.declare_parameter(name, value);
    }
    let mut node = context.new_node(
        NodeName::new(&namespace, &node_name)
            .map_err(|e| anyhow::anyhow!("bad node name: {e:?}"))?,
        options,
    )?;
    // Every task is kept, so that shutdown can drop subscriptions and servers before the node
    // and the node before the DDS participant: then the participant tells its peers it is
    // gone, instead of lingering in their graph until its lease expires.
    let mut tasks = tokio::task::JoinSet::new();
    let spinner = node.spinner()?;
    tasks.spawn(async move {
        let _ = spinner.spin().await;
    });
    let r = |n: &str| resolve(n, &namespace, &node_name, &ros.remaps);

    let (tx, rx) = mpsc::channel::<Work>();
    let inputs = &params.input;

    // Inputs.
    let qos = input_qos(&params);
    spawn_pose_subscription(
        &mut node,
        &mut tasks,
        &r(&inputs.pose_topic),
        inputs.pose_type,
        qos.clone(),
        tx.clone(),
    )?;
    {
        let topic = node.create_topic(
            &ros_name(&r(&inputs.matches_topic))?,
            type_name::<MatchedLandmarks>(),
            &qos,
        )?;
        let sub = node.create_subscription::<MatchedLandmarks>(&topic, Some(qos.clone()))?;
        let tx = tx.clone();
        tasks.spawn(async move {
            let mut stream = Box::pin(sub.async_stream());
            while let Some(item) = stream.next().await {
                let work = match item {
                    Ok((m, _)) => Work::Scan(convert::scan(&m), Instant::now()),
                    Err(_) => Work::Undecodable("matches"),
                };
                if tx.send(work).is_err() {
                    break;
                }
            }
        });
    }
    if let Some(file) = &inputs.prior_map_file {
        let text = std::fs::read_to_string(file)
            .with_context(|| format!("reading prior map {}", file.display()))?;
        let map = crate::mapfile::parse_prior_map_csv(&text)
            .with_context(|| format!("prior map {}", file.display()))?;
        tx.send(Work::Map(map)).ok();
    } else {
        // Deep, so that every part of a map published in parts is kept.
        let map_qos = latched(params.node.input_queue_depth);
        let topic = node.create_topic(
            &ros_name(&r(&inputs.prior_map_topic))?,
            type_name::<LandmarkMap>(),
            &map_qos,
        )?;
        let sub = node.create_subscription::<LandmarkMap>(&topic, Some(map_qos))?;
        let tx = tx.clone();
        tasks.spawn(async move {
            let mut assembler = convert::MapAssembler::default();
            let mut stream = Box::pin(sub.async_stream());
            while let Some(item) = stream.next().await {
                let work = match item {
                    Ok((m, _)) => {
                        let dropped = assembler.dropped_parts;
                        match assembler.push(&m) {
                            Some(map) => Work::Map(map),
                            None if assembler.dropped_parts > dropped => Work::MapPartDropped,
                            None => continue,
                        }
                    }
                    Err(_) => Work::Undecodable("prior_map"),
                };
                if tx.send(work).is_err() {
                    break;
                }
            }
        });
    }
    if params.node.use_sim_time {
        // rosgraph_msgs/Clock ourselves: the spinner's /clock type name is wrong for Fast DDS.
        let clock_qos = QosProfile::subscription_default()
            .reliability(Reliability::BestEffort)
            .history(History::KeepLast { depth: 1 });
        let topic = node.create_topic(&ros_name("/clock")?, type_name::<Clock>(), &clock_qos)?;
        let sub = node.create_subscription::<Clock>(&topic, Some(clock_qos))?;
        let tx = tx.clone();
        tasks.spawn(async move {
            let mut stream = Box::pin(sub.async_stream());
            while let Some(Ok((c, _))) = stream.next().await {
                let t = crate::core::events::stamp_from_ros(c.clock.sec, c.clock.nanosec);
                if tx.send(Work::Clock(t)).is_err() {
                    break;
                }
            }
        });
    }

    // Outputs. The latched ones get a fresh writer per publication (see output.rs).
    let output_topic =
        |name: &str, type_name| -> Result<(ros2_client::dds::rustdds::Topic, String)> {
            let resolved = r(name);
            Ok((
                node.create_topic(&ros_name(&resolved)?, type_name, &latched(1))?,
                resolved,
            ))
        };
    let topics = OutputTopics {
        scored: output_topic("~/scored_map", type_name::<ScoredMap>())?,
        pruned: output_topic("~/pruned_map", type_name::<LandmarkMap>())?,
        markers: output_topic("~/markers", type_name::<MarkerArray>())?,
    };
    let scored_topic_name = r("~/scored_map");
    let diagnostics = {
        let t = node.create_topic(
            &ros_name(&r("/diagnostics"))?,
            type_name::<DiagnosticArray>(),
            &reliable(10),
        )?;
        node.create_publisher(&t, Some(reliable(10)))?
    };

    // Services.
    // Deep, so that a burst of calls (100 at once, say) is queued, not dropped by the reader.
    let service_qos = reliable(1000);
    let prune = node.create_server::<PruneMapRequest, PruneMapResponse>(
        ServiceMapping::Enhanced,
        &ros_name(&r("~/prune_map"))?,
        &ServiceTypeName::new("map_scorer_msgs", "PruneMap"),
        service_qos.clone(),
        service_qos.clone(),
    )?;
    let end = node.create_server::<TriggerRequest, TriggerResponse>(
        ServiceMapping::Enhanced,
        &ros_name(&r("~/end_session"))?,
        &ServiceTypeName::new("std_srvs", "Trigger"),
        service_qos.clone(),
        service_qos,
    )?;
    {
        let tx = tx.clone();
        tasks.spawn(async move {
            let mut requests = Box::pin(prune.receive_request_stream());
            while let Some(item) = requests.next().await {
                // A request that does not decode is skipped; the service stays up.
                let Ok((id, request)) = item else { continue };
                let (reply, answer) = oneshot::channel();
                if tx.send(Work::Prune(request, reply)).is_err() {
                    break;
                }
                if let Ok(response) = answer.await {
                    let _ = prune.async_send_response(id, response).await;
                }
            }
        });
    }
    {
        let tx = tx.clone();
        tasks.spawn(async move {
            let mut requests = Box::pin(end.receive_request_stream());
            while let Some(item) = requests.next().await {
                let Ok((id, _)) = item else { continue };
                let (reply, answer) = oneshot::channel();
                if tx.send(Work::EndSession(reply)).is_err() {
                    break;
                }
                if let Ok(response) = answer.await {
                    let _ = end.async_send_response(id, response).await;
                }
            }
        });
    }
    {
        let tx = tx.clone();
        tasks.spawn(async move {
            let mut interval = tokio::time::interval(Duration::from_secs(1));
            loop {
                interval.tick().await;
                if tx.send(Work::Tick(Instant::now())).is_err() {
                    break;
                }
            }
        });
    }

    // The worker.
    let (pipeline, report) = Pipeline::open(&state_dir, params.core.clone(), params.model.clone())
        .with_context(|| format!("opening state {}", state_dir.display()))?;
    if let Some(interrupted) = report.interrupted {
        tracing::warn!(
            "the session from {} was in progress when the node last stopped: it is discarded",
            interrupted.source
        );
    }
    for warning in &report.warnings {
        tracing::warn!("{warning}");
    }
    tracing::info!(
        "map_scorer {} on domain {domain}: {} sessions in {}, {} landmarks",
        resolve(&node_name, &namespace, &node_name, &[]),
        pipeline.core().session_count(),
        state_dir.display(),
        pipeline.core().landmarks().len()
    );
    let started = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0);
    // From here on only the output thread creates endpoints (a writer per publication).
    let node = std::sync::Arc::new(std::sync::Mutex::new(node));
    let (output, output_thread) = super::output::spawn(
        std::sync::Arc::clone(&node),
        topics,
        params.node.output_rate_bytes_per_s,
    )?;
    let out = Outputs {
        latched: output.clone(),
        scored_topic: scored_topic_name,
        diagnostics,
    };
    let worker_params = params.clone();
    let worker = std::thread::Builder::new()
        .name("map_scorer-pipeline".into())
        .spawn(move || {
            Worker::new(pipeline, worker_params, out, format!("node@{started}")).run(rx)
        })?;

    // Until SIGINT or SIGTERM: then end the session cleanly and exit 0.
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {},
        _ = term.recv() => {},
    }
    tracing::info!("shutting down: ending the session");
    let (done, finished) = oneshot::channel();
    tx.send(Work::Shutdown(done)).ok();
    let _ = finished.await;
    // Give the latched outputs time to reach their readers: rustdds repairs a late or lossy
    // reader at about 3 MB/s (one part per 10 ms round), so wait in proportion, up to 15 s.
    let flushed = tokio::task::spawn_blocking(move || output.flush(Duration::from_secs(60)))
        .await
        .ok()
        .flatten();
    let bytes = flushed.map_or(0, |f| f.bytes);
    let wait = Duration::from_millis(300) + Duration::from_secs_f64(bytes as f64 / 3e6);
    tokio::time::sleep(wait.min(Duration::from_secs(15))).await;
    drop(tx);
    let result = match worker.join() {
        Ok(Ok(())) => Ok(ExitCode::SUCCESS),
        Ok(Err(e)) => Err(e),
        Err(_) => Err(anyhow::anyhow!("the pipeline thread panicked")),
    };
    // The worker held the last sender: the output thread drops its writers and ends.
    let _ = output_thread.join();
    tasks.shutdown().await;
    drop(node);
    drop(context);
    tokio::time::sleep(Duration::from_millis(100)).await;
    result
}

/// The parameters in force, as ROS parameter values.
fn declared(params: &Params) -> Vec<(&'static str, ParameterValue)> {
    use ParameterValue::{Boolean, Double, DoubleArray, Integer, String as Text, StringArray};
    let c = &params.core;
    let m = &params.model;
    let i = &params.input;
    let n = &params.node;
    let path = |p: &Option<PathBuf>| {
        Text(
            p.as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
        )
    };
    vec![
        ("map_frame", Text(c.map_frame.clone())),
        ("match_pose_tolerance_s", Double(c.match_pose_tolerance_s)),
        ("late_pose_wait_s", Double(c.late_pose_wait_s)),
        ("bearing_bin_deg", Double(c.bearing_bin_deg)),
        ("neighbour_radius_m", Double(c.neighbour_radius_m)),
        ("trajectory_radius_m", Double(c.trajectory_radius_m)),
        ("trail_spacing_m", Double(c.trail_spacing_m)),
        ("observe_gap_s", Double(c.observe_gap_s)),
        (
            "label_mode",
            Text(match c.label_mode {
                crate::core::LabelMode::Exposed => "exposed".into(),
                crate::core::LabelMode::All => "all".into(),
            }),
        ),
        ("session_gap_s", Double(c.session_gap_s)),
        ("state_dir", path(&c.state_dir)),
        (
            "predictors",
            StringArray(m.predictors.iter().map(|p| p.name().to_string()).collect()),
        ),
        ("alphas", DoubleArray(m.alphas.clone())),
        ("cv_folds", Integer(m.cv_folds as i64)),
        ("cv_seed", Integer(m.cv_seed as i64)),
        ("lambda_count", Integer(m.lambda_count as i64)),
        ("lambda_min_ratio", Double(m.lambda_min_ratio)),
        ("kde_std_factor", Double(m.kde_std_factor)),
        ("pose_topic", Text(i.pose_topic.clone())),
        ("pose_type", Text(i.pose_type.ros_name().into())),
        ("matches_topic", Text(i.matches_topic.clone())),
        ("prior_map_topic", Text(i.prior_map_topic.clone())),
        ("prior_map_file", path(&i.prior_map_file)),
        (
            "input_reliability",
            Text(
                if n.input_reliable {
                    "reliable"
                } else {
                    "best_effort"
                }
                .into(),
            ),
        ),
        ("input_queue_depth", Integer(n.input_queue_depth as i64)),
        ("publish_period_s", Double(n.publish_period_s)),
        ("markers_text_max", Integer(n.markers_text_max as i64)),
        ("output_part_bytes", Integer(n.output_part_bytes as i64)),
        (
            "output_rate_bytes_per_s",
            Integer(n.output_rate_bytes_per_s.min(i64::MAX as u64) as i64),
        ),
        ("use_sim_time", Boolean(n.use_sim_time)),
    ]
}

fn spawn_pose_subscription(
    node: &mut Node,
    tasks: &mut tokio::task::JoinSet<()>,
    topic_name: &str,
    pose_type: PoseType,
    qos: QosProfile,
    tx: mpsc::Sender<Work>,
) -> Result<()> {
    macro_rules! subscribe {
        ($ty:ty, $convert:expr) => {{
            let topic = node.create_topic(&ros_name(topic_name)?, type_name::<$ty>(), &qos)?;
            let sub = node.create_subscription::<$ty>(&topic, Some(qos.clone()))?;
            tasks.spawn(async move {
                let mut stream = Box::pin(sub.async_stream());
                while let Some(item) = stream.next().await {
                    let work = match item {
                        Ok((m, _)) => Work::Pose($convert(&m), Instant::now()),
                        Err(_) => Work::Undecodable("pose"),
                    };
                    if tx.send(work).is_err() {
                        break;
                    }
                }
            });
        }};
    }
    // The same conversions replay uses.
    match pose_type {
        PoseType::PoseWithCovarianceStamped => {
            subscribe!(
                PoseWithCovarianceStamped,
                |m: &PoseWithCovarianceStamped| convert::pose_with_covariance(m).pose
            )
        }
        PoseType::PoseStamped => {
            subscribe!(PoseStamped, |m: &PoseStamped| convert::pose_stamped(m).pose)
        }
        PoseType::Odometry => subscribe!(Odometry, |m: &Odometry| convert::odometry(m).pose),
    }
    Ok(())
}

struct Outputs {
    latched: OutputSender,
    /// Resolved name of `~/scored_map`, for prune_map replies that point to its parts.
    scored_topic: String,
    diagnostics: Publisher<DiagnosticArray>,
}

struct Worker {
    pipeline: Pipeline,
    params: Params,
    out: Outputs,
    source: String,
    source_started: bool,
    counts: [u64; 4], // poses, scans, maps, undecodable
    map_parts_dropped: u64,
    last_pose_at: Option<(Instant, Option<Stamp>)>,
    sim_now: Option<Stamp>,
    last_refit: Option<Instant>,
    /// Node-clock stamp of the latest live (publish_period_s) publication.
    last_live_publish: Stamp,
    /// Stamp of the latest publication: each gets a later one, since consumers tell the parts
    /// of one map from another's by header.stamp (a paused /clock would repeat it).
    last_published: std::cell::Cell<Stamp>,
    sessions_started: u64,
    latencies: std::collections::VecDeque<f64>,
}

/// Scans whose receipt-to-core latency the diagnostics summarise.
const LATENCY_WINDOW: usize = 10_000;

fn percentile(values: &std::collections::VecDeque<f64>, q: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v: Vec<f64> = values.iter().copied().collect();
    v.sort_by(f64::total_cmp);
    Some(v[((v.len() - 1) as f64 * q).round() as usize])
}

impl Worker {
    fn new(pipeline: Pipeline, params: Params, out: Outputs, source: String) -> Self {
        Worker {
            pipeline,
            params,
            out,
            source,
            source_started: false,
            counts: [0; 4],
            map_parts_dropped: 0,
            last_pose_at: None,
            sim_now: None,
            last_refit: None,
            last_live_publish: Stamp::MIN,
            last_published: std::cell::Cell::new(Stamp::MIN),
            sessions_started: 0,
            latencies: std::collections::VecDeque::with_capacity(LATENCY_WINDOW),
        }
    }

    fn now_stamp(&self) -> Stamp {
        match (self.params.node.use_sim_time, self.sim_now) {
            (true, Some(t)) => t,
            _ => SystemTime::now()
                .duration_since(SystemTime::UNIX_EPOCH)
                .map(|d| d.as_nanos() as i64)
                .unwrap_or(0),
        }
    }

    fn run(mut self, rx: mpsc::Receiver<Work>) -> Result<()> {
        // The latest scores are there for late joiners from the start.
        if self.pipeline.snapshot().is_some() {
            self.publish(None);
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
        Ok(())
    }

    fn handle(&mut self, work: Work) -> Result<()> {
        match work {
            Work::Pose(pose, taken) => {
                self.counts[0] += 1;
                self.ensure_source()?;
                self.last_pose_at = Some((taken, Some(pose.stamp)));
                self.pipeline.handle_pose(pose)?;
                self.after_input()?;
            }
            Work::Scan(scan, taken) => {
                self.counts[1] += 1;
                self.ensure_source()?;
                self.pipeline.handle_scan(scan)?;
                // Receipt to "taken by the core" (queueing and processing; the core then
                // holds the scan for the reorder horizon in stamp time).
                if self.latencies.len() == LATENCY_WINDOW {
                    self.latencies.pop_front();
                }
                self.latencies.push_back(taken.elapsed().as_secs_f64());
                self.after_input()?;
            }
            Work::Map(map) => {
                self.counts[2] += 1;
                let update = self.pipeline.handle_prior_map(&map)?;
                tracing::info!("prior map: {}", update.summary());
            }
            Work::Clock(t) => self.sim_now = Some(t),
            Work::MapPartDropped => {
                self.map_parts_dropped += 1;
                tracing::warn!("dropped a part of a prior map published in parts");
            }
            Work::Undecodable(what) => {
                self.counts[3] += 1;
                tracing::warn!("dropped an undecodable {what} message");
            }
            Work::Prune(request, reply) => {
                let response = self.prune(request);
                let _ = reply.send(response);
            }
            Work::EndSession(reply) => {
                let response = self.end_session()?;
                let _ = reply.send(response);
            }
            Work::Tick(due) => {
                self.check_gap(due)?;
                self.publish_diagnostics();
            }
            Work::Shutdown(done) => {
                self.end_session()?;
                let _ = done.send(());
            }
        }
        Ok(())
    }

    fn ensure_source(&mut self) -> Result<()> {
        if !self.source_started {
            // A session's source: the node's start time and a running number, so that
            // restarts and successive drives are told apart.
            let source = format!("{}#{}", self.source, self.sessions_started);
            self.pipeline.begin_source(&source)?;
            self.source_started = true;
            self.sessions_started += 1;
        }
        Ok(())
    }

    fn after_input(&mut self) -> Result<()> {
        if !self.pipeline.take_completed().is_empty() {
            // A pose-stamp gap ended a session: publish its outcome.
            self.last_refit = Some(Instant::now());
            self.publish(None);
        }
        // Every publish_period_s of node clock (the simulated one with use_sim_time).
        let period = (self.params.node.publish_period_s * NANOS_PER_SEC as f64) as Stamp;
        let now = self.now_stamp();
        if period > 0
            && now.saturating_sub(self.last_live_publish) >= period
            && self.pipeline.snapshot().is_some()
        {
            self.last_live_publish = now;
            // The current model's scores of the accumulators as they stand.
            if let Some(live) = self.pipeline.live_snapshot() {
                self.publish_snapshot(&live, &live.kept, live.summary.threshold);
            }
        }
        Ok(())
    }

    /// Ends the session when no pose has come for session_gap_s of node clock, as of the
    /// tick's due time `due` (everything taken before it has been handled by now).
    fn check_gap(&mut self, due: Instant) -> Result<()> {
        let Some((at, stamp)) = self.last_pose_at else {
            return Ok(());
        };
        let gap = self.params.core.session_gap_s;
        let wall_idle = due.saturating_duration_since(at);
        let idle = if self.params.node.use_sim_time {
            match (self.sim_now, stamp) {
                // /clock comes on its own reader and can overtake poses still in DDS (a bag
                // played fast): only a clock gap while poses have stopped coming counts.
                (Some(now), Some(s)) if wall_idle >= Duration::from_secs(1) => {
                    (now - s) as f64 / NANOS_PER_SEC as f64
                }
                (Some(_), Some(_)) => 0.0,
                _ => wall_idle.as_secs_f64(),
            }
        } else {
            wall_idle.as_secs_f64()
        };
        if idle > gap && self.pipeline.core().in_session() {
            tracing::info!("no pose for {idle:.0} s: ending the session");
            self.end_session()?;
        }
        Ok(())
    }

    fn end_session(&mut self) -> Result<TriggerResponse> {
        let running = self.pipeline.core().in_session();
        self.pipeline.end_session()?;
        self.source_started = false;
        self.last_pose_at = None;
        let completed = self.pipeline.take_completed();
        let discarded = self.pipeline.take_discarded();
        if !completed.is_empty() {
            self.last_refit = Some(Instant::now());
            self.publish(None);
        }
        Ok(match (running, completed.last(), discarded.last()) {
            (_, Some(record), _) => {
                let kept = self
                    .pipeline
                    .snapshot()
                    .map_or(0, |s| s.kept.iter().filter(|k| **k).count());
                TriggerResponse {
                    success: true,
                    message: format!(
                        "session {} completed ({} poses, {} matches used); {} sessions in all, {kept} landmarks kept",
                        record.id.source,
                        record.counts.poses_used,
                        record.counts.matches_used,
                        self.pipeline.core().session_count()
                    ),
                }
            }
            (_, None, Some((source, reason))) => TriggerResponse {
                success: false,
                message: format!("session {source} not counted: {reason:?}"),
            },
            (false, None, None) => TriggerResponse {
                success: false,
                message: "no session in progress".into(),
            },
            (true, None, None) => TriggerResponse {
                success: false,
                message: "the session ended without a result".into(),
            },
        })
    }

    fn prune(&mut self, request: PruneMapRequest) -> PruneMapResponse {
        let fail = |message: String| PruneMapResponse {
            success: false,
            message,
            map: ScoredMap::default(),
        };
        let mode = match request.mode {
            PruneMapRequest::MODE_AUTO => PruneMode::Auto,
            PruneMapRequest::MODE_DROP_FRACTION => {
                if !(0.0..1.0).contains(&request.drop_fraction) {
                    return fail(format!(
                        "drop_fraction must lie in [0, 1), got {}",
                        request.drop_fraction
                    ));
                }
                PruneMode::DropFraction(request.drop_fraction)
            }
            PruneMapRequest::MODE_KEEP_COUNT => PruneMode::KeepCount(request.keep_count as u64),
            other => {
                return fail(format!(
                    "unknown mode {other} (0 auto, 1 drop fraction, 2 keep count)"
                ))
            }
        };
        if request.refit || self.pipeline.snapshot().is_none() {
            if let Err(e) = self.pipeline.refit() {
                return fail(format!("refit failed: {e}"));
            }
            self.last_refit = Some(Instant::now());
        }
        match self.pipeline.prune(mode) {
            Some(Ok(selection)) => {
                let map = self.publish(Some(&selection));
                let message = if map.parts > 1 {
                    format!(
                        "{}; the map ({} landmarks) is on {} in {} parts with header.stamp {}.{:09}",
                        selection.message,
                        selection.kept.len(),
                        self.out.scored_topic,
                        map.parts,
                        map.header.stamp.sec,
                        map.header.stamp.nanosec
                    )
                } else {
                    selection.message.clone()
                };
                PruneMapResponse {
                    success: true,
                    message,
                    map,
                }
            }
            Some(Err(e)) => fail(e.to_string()),
            None => fail("no scores yet".into()),
        }
    }

    /// Publishes the scored map, the pruned map and the markers for `selection` (or the
    /// auto selection of the latest refit), in parts; returns what a prune_map reply carries:
    /// the scored map when it fits in one part, else its header and model fields with no
    /// landmarks and `parts` telling how many parts went out on `~/scored_map`.
    fn publish(&self, selection: Option<&Selection>) -> ScoredMap {
        let Some(snapshot) = self.pipeline.snapshot() else {
            return ScoredMap::default();
        };
        let (kept, threshold) = match selection {
            Some(s) => (&s.kept, s.threshold),
            None => (&snapshot.kept, snapshot.summary.threshold),
        };
        self.publish_snapshot(snapshot, kept, threshold)
    }

    /// Publishes `snapshot` with `kept` and `threshold`; returns what a prune_map reply
    /// carries (see [`Worker::publish`]).
    fn publish_snapshot(
        &self,
        snapshot: &crate::pipeline::Snapshot,
        kept: &[bool],
        threshold: Option<f64>,
    ) -> ScoredMap {
        let stamp = self
            .now_stamp()
            .max(self.last_published.get().saturating_add(1));
        self.last_published.set(stamp);
        let frame = &self.params.core.map_frame;
        let part_bytes = self.params.node.output_part_bytes;
        // One tile order for the three outputs.
        let order = outputs::tile_order(snapshot);
        let scored =
            outputs::scored_map_parts(snapshot, kept, threshold, stamp, frame, &order, part_bytes);
        let reply = if scored.len() == 1 {
            scored[0].clone()
        } else {
            ScoredMap {
                landmarks: Vec::new(),
                ..scored[0].clone()
            }
        };
        self.out.latched.publish(Publication {
            scored,
            pruned: outputs::pruned_map_parts(snapshot, kept, stamp, frame, &order, part_bytes),
            markers: outputs::marker_parts(
                snapshot,
                kept,
                stamp,
                frame,
                self.params.node.markers_text_max,
                &order,
                part_bytes,
            ),
        });
        reply
    }

    fn publish_diagnostics(&self) {
        let core = self.pipeline.core();
        let mut values = vec![
            KeyValue {
                key: "session".into(),
                value: if core.in_session() {
                    "in progress"
                } else {
                    "idle"
                }
                .into(),
            },
            KeyValue {
                key: "sessions_completed".into(),
                value: core.session_count().to_string(),
            },
            KeyValue {
                key: "landmarks".into(),
                value: core.landmarks().len().to_string(),
            },
            KeyValue {
                key: "poses_in".into(),
                value: self.counts[0].to_string(),
            },
            KeyValue {
                key: "scans_in".into(),
                value: self.counts[1].to_string(),
            },
            KeyValue {
                key: "prior_maps_in".into(),
                value: self.counts[2].to_string(),
            },
            KeyValue {
                key: "undecodable".into(),
                value: self.counts[3].to_string(),
            },
            KeyValue {
                key: "prior_map_parts_dropped".into(),
                value: self.map_parts_dropped.to_string(),
            },
            KeyValue {
                key: "model_age_s".into(),
                value: self.last_refit.map_or("none".into(), |t| {
                    format!("{:.0}", t.elapsed().as_secs_f64())
                }),
            },
        ];
        for (key, q) in [("scan_latency_p50_ms", 0.5), ("scan_latency_p99_ms", 0.99)] {
            values.push(KeyValue {
                key: key.into(),
                value: percentile(&self.latencies, q)
                    .map_or("none".into(), |s| format!("{:.3}", s * 1e3)),
            });
        }
        let mut drops = core.quality_total().clone();
        if let Some((_, q)) = core.session_quality() {
            drops.add(q);
        }
        let mut dropped = 0;
        for (reason, count) in drops.reasons() {
            if reason != "out_of_order" && reason != "time_jump_back" {
                dropped += count;
            }
            values.push(KeyValue {
                key: format!("drops.{reason}"),
                value: count.to_string(),
            });
        }
        let status = DiagnosticStatus {
            level: if dropped > 0 || self.counts[3] > 0 {
                DiagnosticStatus::WARN
            } else {
                DiagnosticStatus::OK
            },
            name: "map_scorer: pipeline".into(),
            message: format!(
                "{} sessions; {dropped} messages dropped",
                core.session_count()
            ),
            hardware_id: "map_scorer".into(),
            values,
        };
        let stamp = self.now_stamp();
        let _ = self.out.diagnostics.publish(DiagnosticArray {
            header: crate::msgs::std_msgs::Header {
                stamp: outputs::ros_time(stamp),
                frame_id: String::new(),
            },
            status: vec![status],
        });
    }
}

#[cfg(test)]
mod tests {
    use super::resolve;

    #[test]
    fn names_resolve_as_ros_does() {
        let remaps = vec![
            ("/localisation/pose".to_string(), "/amcl_pose".to_string()),
            ("scored".to_string(), "/x".to_string()),
        ];
        assert_eq!(
            resolve("~/scored_map", "/", "map_scorer", &[]),
            "/map_scorer/scored_map"
        );
        assert_eq!(
            resolve("~/scored_map", "/robot1", "scorer", &[]),
            "/robot1/scorer/scored_map"
        );
        assert_eq!(
            resolve("relative", "/robot1", "scorer", &[]),
            "/robot1/relative"
        );
        assert_eq!(
            resolve("/localisation/pose", "/robot1", "scorer", &remaps),
            "/amcl_pose"
        );
        assert_eq!(resolve("scored", "/", "n", &remaps), "/x");
    }
}
