//! What the node is at each lifecycle step, and the steps themselves (lifecycle.rs says which
//! step leads where). An unmanaged node takes configure and activate at start and the
//! shutdown path at SIGINT, so both kinds run the same code.
//!
//! - configure: open the state, load the prior map file, create the output writers and the
//!   worker (not running: nothing is published while inactive).
//! - activate: subscribe to the inputs, serve the services, start the tick, run the worker
//!   on its thread (it publishes the latest scores at once, for late joiners).
//! - deactivate: stop intake and the services, then end the open session (persisted,
//!   refitted, published) and take the worker back.
//! - cleanup: drop the worker and the writers; the state is closed.

use super::names::Names;
use super::output::{self, OutputSender, OutputTopics};
use super::parameter_services::SharedParameters;
use super::qos;
use super::qos_check::{QosWatch, Watched};
use super::subscriptions::subscribe;
use super::type_name;
use super::work::Backlog;
use super::work::Work;
use super::worker::{Outputs, Worker};
use crate::convert;
use crate::core::AssociationSource;
use crate::msgs::diagnostic_msgs::DiagnosticArray;
use crate::msgs::geometry_msgs::{PoseStamped, PoseWithCovarianceStamped};
use crate::msgs::map_scorer_msgs::{Detections, LandmarkMap, MatchedLandmarks, ScoredMap};
use crate::msgs::nav_msgs::Odometry;
use crate::msgs::rosgraph_msgs::Clock;
use crate::msgs::tf2_msgs::TFMessage;
use crate::msgs::vision_msgs::Detection3DArray;
use crate::msgs::visualization_msgs::MarkerArray;
use crate::params::{DetectionsType, Params, PoseType};
use crate::pipeline::Pipeline;
use crate::router::{Input, InputKind, TF_STATIC_TOPIC, TF_TOPIC};
use crate::topics;
use anyhow::{Context as _, Result};
use futures::StreamExt;
use ros2_client::Node;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::oneshot;
use tokio::task::JoinSet;

/// Configured: the worker (here while inactive, on its thread while active) and the output
/// thread.
struct Configured {
    worker: Option<Worker>,
    latched: OutputSender,
    output_thread: std::thread::JoinHandle<()>,
}

/// Active: the worker on its thread, fed by the subscriptions, services and tick.
struct Active {
    tx: mpsc::Sender<Work>,
    worker: std::thread::JoinHandle<Result<Worker>>,
    tasks: JoinSet<()>,
}

/// The node's parts, built and torn down step by step.
pub struct App {
    pub names: Names,
    /// The parameters as read at the latest configure.
    pub params: Params,
    /// The parameters in force, which the parameter services change.
    pub shared: SharedParameters,
    pub state_dir: PathBuf,
    pub node: Arc<Mutex<Node>>,
    /// The DDS participant, for what discovery found (the inputs' publishers' QoS).
    participant: ros2_client::dds::rustdds::DomainParticipant,
    configured: Option<Configured>,
    active: Option<Active>,
}

impl App {
    /// An unconfigured node.
    pub fn new(
        names: Names,
        shared: SharedParameters,
        state_dir: PathBuf,
        node: Arc<Mutex<Node>>,
        participant: ros2_client::dds::rustdds::DomainParticipant,
    ) -> App {
        App {
            names,
            params: shared.params(),
            shared,
            state_dir,
            node,
            participant,
            configured: None,
            active: None,
        }
    }

    fn lock(&self) -> Result<std::sync::MutexGuard<'_, Node>> {
        self.node
            .lock()
            .map_err(|_| anyhow::anyhow!("node lock poisoned"))
    }

    /// Opens the state, loads the prior map file, creates the writers and the worker.
    pub fn configure(&mut self) -> Result<()> {
        // A managed node may have been given new start-up parameters while unconfigured.
        self.params = self.shared.params();
        let (pipeline, report) = Pipeline::open(
            &self.state_dir,
            self.params.core.clone(),
            self.params.model.clone(),
        )
        .with_context(|| format!("opening state {}", self.state_dir.display()))?;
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
            "map_scorer {}: {} sessions in {}, {} landmarks",
            self.names.fully_qualified(),
            pipeline.core().session_count(),
            self.state_dir.display(),
            pipeline.core().landmarks().len()
        );
        let (output_topics, diagnostics, matched) = {
            let mut node = self.lock()?;
            let names = &self.names;
            let output_topics = OutputTopics {
                scored: output_topic(
                    &mut node,
                    names,
                    topics::SCORED_MAP,
                    type_name::<ScoredMap>(),
                )?,
                pruned: output_topic(
                    &mut node,
                    names,
                    topics::PRUNED_MAP,
                    type_name::<LandmarkMap>(),
                )?,
                markers: output_topic(
                    &mut node,
                    names,
                    topics::MARKERS,
                    type_name::<MarkerArray>(),
                )?,
                candidates: output_topic(
                    &mut node,
                    names,
                    topics::CANDIDATE_MAP,
                    type_name::<ScoredMap>(),
                )?,
            };
            let topic = node.create_topic(
                &names.ros_name("/diagnostics")?,
                type_name::<DiagnosticArray>(),
                &qos::standard(10),
            )?;
            let diagnostics = node.create_publisher(&topic, Some(qos::standard(10)))?;
            // The node's own associations, one MatchedLandmarks a scan, as a localiser
            // publishes its matches (reliable, volatile).
            let matched = if self.params.core.association_source == AssociationSource::Detections {
                let depth = self.params.node.input_queue_depth;
                let topic = node.create_topic(
                    &names.ros_name(topics::MATCHED_LANDMARKS)?,
                    type_name::<MatchedLandmarks>(),
                    &qos::standard(depth),
                )?;
                Some(node.create_publisher(&topic, Some(qos::standard(depth)))?)
            } else {
                None
            };
            (output_topics, diagnostics, matched)
        };
        // From here on the output thread creates writers too (a writer per publication).
        let (latched, output_thread) = output::spawn(
            Arc::clone(&self.node),
            output_topics,
            self.params.node.output_rate_bytes_per_s,
        )?;
        let mut pipeline = pipeline;
        pipeline.keep_associations(matched.is_some());
        let out = Outputs {
            latched: latched.clone(),
            scored_topic: self.names.resolve(topics::SCORED_MAP),
            diagnostics,
            matched,
        };
        let mut worker = Worker::new(pipeline, self.params.clone(), out, Vec::new());
        worker.load_prior_map_file()?;
        self.configured = Some(Configured {
            worker: Some(worker),
            latched,
            output_thread,
        });
        Ok(())
    }

    /// Subscribes, serves and runs the worker.
    pub fn activate(&mut self) -> Result<()> {
        let (tx, rx) = mpsc::channel::<Work>();
        let mut tasks = JoinSet::new();
        let mut watched = Vec::new();
        let backlogs = {
            let mut node = self.lock()?;
            let backlogs = subscribe_inputs(
                &mut node,
                &self.names,
                &self.params,
                &mut tasks,
                &tx,
                &mut watched,
            )?;
            super::services::spawn(&mut node, &self.names, &mut tasks, &tx)?;
            backlogs
        };
        spawn_tick(&mut tasks, tx.clone());
        let incompatible = Arc::new(AtomicU64::new(0));
        spawn_qos_watch(
            &mut tasks,
            self.participant.clone(),
            watched,
            Arc::clone(&incompatible),
        );
        let Some(mut worker) = self.configured.as_mut().and_then(|c| c.worker.take()) else {
            anyhow::bail!("activate: not configured");
        };
        worker.set_backlogs(backlogs);
        worker.set_incompatible_qos(incompatible);
        let worker = std::thread::Builder::new()
            .name("map_scorer-pipeline".into())
            .spawn(move || worker.run(rx))?;
        self.shared.set_worker(Some(tx.clone()));
        self.active = Some(Active { tx, worker, tasks });
        Ok(())
    }

    /// Stops intake and the services, ends the open session, takes the worker back.
    pub async fn deactivate(&mut self) -> Result<()> {
        let Some(Active {
            tx,
            worker,
            mut tasks,
        }) = self.active.take()
        else {
            anyhow::bail!("deactivate: not active");
        };
        self.shared.set_worker(None);
        // Intake first, so that nothing arrives after the session's end; what was taken is
        // queued before the end and handled first.
        tasks.shutdown().await;
        let (done, finished) = oneshot::channel();
        tx.send(Work::Shutdown(done)).ok();
        let _ = finished.await;
        drop(tx);
        let worker = tokio::task::spawn_blocking(move || worker.join())
            .await
            .map_err(|e| anyhow::anyhow!("joining the pipeline thread: {e}"))?;
        match worker {
            Ok(Ok(worker)) => {
                if let Some(c) = self.configured.as_mut() {
                    c.worker = Some(worker);
                }
                Ok(())
            }
            Ok(Err(e)) => {
                // The worker is gone with its state: only cleanup is left.
                self.configured = None;
                Err(e)
            }
            Err(_) => {
                self.configured = None;
                Err(anyhow::anyhow!("the pipeline thread panicked"))
            }
        }
    }

    /// Lets the latest latched outputs reach their readers: rustdds repairs a late or lossy
    /// reader at about 3 MB/s (one part per 10 ms round), so wait in proportion, up to 15 s.
    pub async fn flush_outputs(&self) {
        let Some(c) = self.configured.as_ref() else {
            return;
        };
        let latched = c.latched.clone();
        let flushed = tokio::task::spawn_blocking(move || latched.flush(Duration::from_secs(60)))
            .await
            .ok()
            .flatten();
        let bytes = flushed.map_or(0, |f| f.bytes);
        let wait = Duration::from_millis(300) + Duration::from_secs_f64(bytes as f64 / 3e6);
        tokio::time::sleep(wait.min(Duration::from_secs(15))).await;
    }

    /// Drops the worker and the writers (the state closes with the pipeline).
    pub async fn cleanup(&mut self) {
        if let Some(Configured {
            worker,
            latched,
            output_thread,
        }) = self.configured.take()
        {
            // The worker and this hold the last senders: the output thread drops its writers
            // and ends.
            drop(worker);
            drop(latched);
            let _ = tokio::task::spawn_blocking(move || output_thread.join()).await;
        }
    }

    /// Whatever is up, torn down in order: deactivate, flush, cleanup.
    pub async fn shut_down(&mut self) -> Result<()> {
        let mut result = Ok(());
        if self.active.is_some() {
            tracing::info!("shutting down: ending the session");
            result = self.deactivate().await;
            self.flush_outputs().await;
        }
        self.cleanup().await;
        result
    }
}

/// The pose, the scans (the localiser's matches or raw detections), /tf and /tf_static, the
/// prior map (unless it comes from a file), the localiser's map (when its topic is set) and,
/// with use_sim_time, /clock; returns the inputs' backlogs. With pose_source tf the pose
/// topic is not read, and its (empty) backlog is left out of /diagnostics.
fn subscribe_inputs(
    node: &mut Node,
    names: &Names,
    params: &Params,
    tasks: &mut JoinSet<()>,
    tx: &mpsc::Sender<Work>,
    watched: &mut Vec<Watched>,
) -> Result<Vec<Arc<Backlog>>> {
    let mut s = Subscriber {
        node,
        names,
        params,
        tasks,
        tx,
        watched,
    };
    let inputs = &params.input;
    let mut backlogs: Vec<Arc<Backlog>> = s.pose()?.into_iter().collect();
    backlogs.push(s.scans()?);
    backlogs.extend(s.transforms()?);
    // The reference map, unless it comes from a file, and the localiser's active map, when
    // it has a topic.
    if inputs.prior_map_file.is_none() {
        backlogs.push(s.map(&inputs.prior_map_topic, InputKind::PriorMap, Input::MapPart)?);
    }
    if !inputs.localiser_map_topic.is_empty() {
        if let Some(warning) = crate::core::active_map::label_mode_warning(&params.core) {
            tracing::warn!("{warning}");
        }
        let kind = InputKind::LocaliserMap;
        backlogs.push(s.map(&inputs.localiser_map_topic, kind, Input::LocaliserMapPart)?);
    }
    if params.node.use_sim_time {
        subscribe_clock(s.node, names, s.tasks, tx)?;
    }
    Ok(backlogs)
}

/// What subscribing an input takes: the node, its names and parameters, the tasks that read
/// the subscriptions, the worker's queue, and the QoS watch's list.
struct Subscriber<'a> {
    node: &'a mut Node,
    names: &'a Names,
    params: &'a Params,
    tasks: &'a mut JoinSet<()>,
    tx: &'a mpsc::Sender<Work>,
    watched: &'a mut Vec<Watched>,
}

impl Subscriber<'_> {
    /// The node's input QoS, with rclcpp's qos_overrides parameters for the topic over it.
    fn input_qos(&self, topic: &str) -> ros2_client::QosProfile {
        let node_params = &self.params.node;
        qos::with_overrides(
            qos::input(node_params),
            &self.names.resolve(topic),
            node_params,
        )
    }

    /// The QoS watch compares what discovery finds on `topic` with `requested`.
    fn watch(&mut self, topic: &str, requested: &ros2_client::QosProfile, parameter: &'static str) {
        let resolved = self.names.resolve(topic);
        self.watched
            .push(Watched::new(resolved, requested, parameter));
    }

    /// A subscription of `topic` with `qos` feeding a new backlog of `kind`.
    fn subscribe<M, F>(
        &mut self,
        topic: &str,
        qos: &ros2_client::QosProfile,
        kind: InputKind,
        convert: F,
    ) -> Result<Arc<Backlog>>
    where
        M: crate::msgs::RosMessage + serde::de::DeserializeOwned + Send + 'static,
        F: Fn(M) -> Input + Send + 'static,
    {
        let backlog = Backlog::new(kind, self.params.node.input_backlog_messages);
        let name = self.names.ros_name(topic)?;
        let (b, t) = (Arc::clone(&backlog), self.tx.clone());
        subscribe(self.node, self.tasks, &name, qos, b, t, convert)?;
        Ok(backlog)
    }

    /// The pose topic, of `pose_type` (None with pose_source tf). The conversions are
    /// replay's (router.rs decodes bags with them).
    fn pose(&mut self) -> Result<Option<Arc<Backlog>>> {
        let inputs = &self.params.input;
        if inputs.pose_source != crate::frames::PoseSource::Topic {
            return Ok(None);
        }
        let (topic, qos) = (&inputs.pose_topic, self.input_qos(&inputs.pose_topic));
        self.watch(topic, &qos, "input_reliability");
        let kind = InputKind::Pose;
        let backlog = match inputs.pose_type {
            PoseType::PoseWithCovarianceStamped => {
                self.subscribe(topic, &qos, kind, |m: PoseWithCovarianceStamped| {
                    Input::Pose(convert::pose_with_covariance(&m))
                })?
            }
            PoseType::PoseStamped => self.subscribe(topic, &qos, kind, |m: PoseStamped| {
                Input::Pose(convert::pose_stamped(&m))
            })?,
            PoseType::Odometry => self.subscribe(topic, &qos, kind, |m: Odometry| {
                Input::Pose(convert::odometry(&m))
            })?,
        };
        Ok(Some(backlog))
    }

    /// The one scan input: the localiser's matches, or the raw detections the node
    /// associates itself (`association_source: detections`).
    fn scans(&mut self) -> Result<Arc<Backlog>> {
        let inputs = &self.params.input;
        if self.params.core.association_source != AssociationSource::Detections {
            let (topic, qos) = (&inputs.matches_topic, self.input_qos(&inputs.matches_topic));
            self.watch(topic, &qos, "input_reliability");
            return self.subscribe(topic, &qos, InputKind::Matches, |m: MatchedLandmarks| {
                Input::Scan(convert::scan(&m))
            });
        }
        let (topic, qos) = (
            &inputs.detections_topic,
            self.input_qos(&inputs.detections_topic),
        );
        self.watch(topic, &qos, "input_reliability");
        let kind = InputKind::Detections;
        match inputs.detections_type {
            DetectionsType::Detections => self.subscribe(topic, &qos, kind, |m: Detections| {
                Input::Scan(convert::detections(&m))
            }),
            DetectionsType::Detection3DArray => {
                let classes = inputs.detection_classes.clone();
                self.subscribe(topic, &qos, kind, move |m: Detection3DArray| {
                    Input::Scan(convert::detection3d_array(&m, &classes))
                })
            }
        }
    }

    /// /tf and /tf_static as tf2's listener reads them; absolute, so `-r /tf:=/robot1/tf`
    /// moves them (a namespace does not).
    fn transforms(&mut self) -> Result<Vec<Arc<Backlog>>> {
        let dynamic: fn(TFMessage) -> Input = |m| Input::Transforms {
            transforms: convert::transforms(&m),
            is_static: false,
        };
        let statics: fn(TFMessage) -> Input = |m| Input::Transforms {
            transforms: convert::transforms(&m),
            is_static: true,
        };
        let node_params = &self.params.node;
        let mut backlogs = Vec::new();
        for (name, kind, profile, convert) in [
            (TF_TOPIC, InputKind::Tf, qos::tf(node_params), dynamic),
            (
                TF_STATIC_TOPIC,
                InputKind::TfStatic,
                qos::tf_static(node_params),
                statics,
            ),
        ] {
            let profile = qos::with_overrides(profile, &self.names.resolve(name), node_params);
            self.watch(name, &profile, "qos_overrides");
            backlogs.push(self.subscribe(name, &profile, kind, convert)?);
        }
        Ok(backlogs)
    }

    /// A map topic: latched, and deep, so that every part of a map published in parts is
    /// kept.
    fn map(
        &mut self,
        topic: &str,
        kind: InputKind,
        convert: fn(LandmarkMap) -> Input,
    ) -> Result<Arc<Backlog>> {
        let node_params = &self.params.node;
        let map_qos = qos::with_overrides(
            qos::latched(node_params.input_queue_depth),
            &self.names.resolve(topic),
            node_params,
        );
        self.watch(topic, &map_qos, "qos_overrides");
        self.subscribe(topic, &map_qos, kind, convert)
    }
}

/// /clock as rosgraph_msgs/Clock, ourselves: the spinner's /clock type name is wrong for
/// Fast DDS. Resolved like any name, so `-r /clock:=/sim/clock` moves it.
fn subscribe_clock(
    node: &mut Node,
    names: &Names,
    tasks: &mut JoinSet<()>,
    tx: &mpsc::Sender<Work>,
) -> Result<()> {
    let topic = node.create_topic(
        &names.ros_name("/clock")?,
        type_name::<Clock>(),
        &qos::clock(),
    )?;
    let sub = node.create_subscription::<Clock>(&topic, Some(qos::clock()))?;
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
    Ok(())
}

/// An output topic (latched outputs get a fresh writer per publication, see output.rs) and
/// its resolved name.
fn output_topic(
    node: &mut Node,
    names: &Names,
    name: &str,
    type_name: ros2_client::MessageTypeName,
) -> Result<(ros2_client::dds::rustdds::Topic, String)> {
    let resolved = names.resolve(name);
    let topic = node.create_topic(&names.ros_name(name)?, type_name, &qos::latched(1))?;
    Ok((topic, resolved))
}

/// Every 2 s: the inputs' publishers whose QoS the readers cannot match (see qos_check.rs),
/// warned about once each and counted for /diagnostics.
fn spawn_qos_watch(
    tasks: &mut JoinSet<()>,
    participant: ros2_client::dds::rustdds::DomainParticipant,
    watched: Vec<Watched>,
    incompatible: Arc<AtomicU64>,
) {
    tasks.spawn(async move {
        let mut watch = QosWatch::default();
        let mut interval = tokio::time::interval(Duration::from_secs(2));
        loop {
            interval.tick().await;
            let (now, warnings) = watch.check(&participant.discovered_writers(), &watched);
            incompatible.store(now, Ordering::Relaxed);
            for w in warnings {
                tracing::warn!("{w}");
            }
        }
    });
}

/// The 1 Hz tick: diagnostics, and the idle-gap rule on the node's clock.
fn spawn_tick(tasks: &mut JoinSet<()>, tx: mpsc::Sender<Work>) {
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
