//! The live node, in the shape of nav2's map_server: create the node, declare its
//! parameters, wire its subscriptions, outputs and services, then spin until SIGINT or
//! SIGTERM and shut down in order.
//!
//! ros2-client runs on tokio; the pipeline lives on one worker thread (worker.rs) fed by one
//! queue, so that refits never stop DDS intake and service calls queue behind a refit; the
//! latched outputs go out from their own thread (output.rs).

use super::args::{self, RosArgs};
use super::names::Names;
use super::output::{self, OutputTopics};
use super::subscriptions::{subscribe, Backlog};
use super::type_name;
use super::worker::{Outputs, Work, Worker};
use super::{parameters, qos};
use crate::convert;
use crate::msgs::diagnostic_msgs::DiagnosticArray;
use crate::msgs::geometry_msgs::{PoseStamped, PoseWithCovarianceStamped};
use crate::msgs::map_scorer_msgs::{LandmarkMap, MatchedLandmarks, ScoredMap};
use crate::msgs::nav_msgs::Odometry;
use crate::msgs::rosgraph_msgs::Clock;
use crate::msgs::visualization_msgs::MarkerArray;
use crate::params::{Params, PoseType};
use crate::pipeline::Pipeline;
use crate::router::{Input, InputKind};
use crate::topics;
use anyhow::{bail, Context as _, Result};
use futures::StreamExt;
use ros2_client::{Context, ContextOptions, Node, NodeName, NodeOptions};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::oneshot;
use tokio::task::JoinSet;

/// Runs the node until SIGINT or SIGTERM. `argv` is everything after the program name.
pub fn run(argv: &[String]) -> Result<ExitCode> {
    let (ros, rest) = args::parse(argv)?;
    if let Some(extra) = rest.iter().find(|a| *a != "node") {
        bail!("unexpected argument '{extra}' (node options go after --ros-args)");
    }
    let node = ros
        .node_name
        .clone()
        .unwrap_or_else(|| topics::NODE_NAME.into());
    let names = Names {
        namespace: ros.namespace.clone().unwrap_or_else(|| "/".into()),
        remaps: ros.remaps.clone(),
        node,
    };
    let params = load_params(&ros, &names.fully_qualified())?;
    let state_dir = params
        .core
        .state_dir
        .clone()
        .unwrap_or_else(default_state_dir);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    runtime.block_on(serve(names, params, state_dir))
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

fn domain_id() -> Result<u16> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(v) if !v.is_empty() => v
            .parse::<u16>()
            .with_context(|| format!("ROS_DOMAIN_ID '{v}' is not a domain number")),
        _ => Ok(0),
    }
}

async fn serve(names: Names, params: Params, state_dir: PathBuf) -> Result<ExitCode> {
    // Create and declare.
    let domain = domain_id()?;
    let context = Context::with_options(ContextOptions::new().domain_id(domain))?;
    let options = parameters::declare(NodeOptions::new().enable_rosout(true), &params);
    let mut node = context.new_node(
        NodeName::new(&names.namespace, &names.node)
            .map_err(|e| anyhow::anyhow!("bad node name: {e:?}"))?,
        options,
    )?;
    // Every task is kept, so that shutdown can drop subscriptions and servers before the node
    // and the node before the DDS participant: then the participant tells its peers it is
    // gone, instead of lingering in their graph until its lease expires.
    let mut tasks = JoinSet::new();
    let spinner = node.spinner()?;
    tasks.spawn(async move {
        let _ = spinner.spin().await;
    });

    // Wire: inputs, outputs, services, the tick.
    let (tx, rx) = mpsc::channel::<Work>();
    let backlogs = subscribe_inputs(&mut node, &names, &params, &mut tasks, &tx)?;
    let output_topics = OutputTopics {
        scored: output_topic(
            &mut node,
            &names,
            topics::SCORED_MAP,
            type_name::<ScoredMap>(),
        )?,
        pruned: output_topic(
            &mut node,
            &names,
            topics::PRUNED_MAP,
            type_name::<LandmarkMap>(),
        )?,
        markers: output_topic(
            &mut node,
            &names,
            topics::MARKERS,
            type_name::<MarkerArray>(),
        )?,
    };
    let diagnostics = {
        let topic = node.create_topic(
            &names.ros_name("/diagnostics")?,
            type_name::<DiagnosticArray>(),
            &qos::standard(10),
        )?;
        node.create_publisher(&topic, Some(qos::standard(10)))?
    };
    super::services::spawn(&mut node, &names, &mut tasks, &tx)?;
    spawn_tick(&mut tasks, tx.clone());

    // The worker, on the state.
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
        names.fully_qualified(),
        pipeline.core().session_count(),
        state_dir.display(),
        pipeline.core().landmarks().len()
    );
    // From here on only the output thread creates endpoints (a writer per publication).
    let node = Arc::new(Mutex::new(node));
    let (latched, output_thread) = output::spawn(
        Arc::clone(&node),
        output_topics,
        params.node.output_rate_bytes_per_s,
    )?;
    let out = Outputs {
        latched: latched.clone(),
        scored_topic: names.resolve(topics::SCORED_MAP),
        diagnostics,
    };
    let mut worker = Worker::new(pipeline, params, out, backlogs);
    worker.load_prior_map_file()?;
    let worker = std::thread::Builder::new()
        .name("map_scorer-pipeline".into())
        .spawn(move || worker.run(rx))?;

    // Spin until SIGINT or SIGTERM: then end the session cleanly and exit 0.
    let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {},
        _ = term.recv() => {},
    }
    shut_down(Running {
        tx,
        latched,
        worker,
        output_thread,
        tasks,
        node,
        context,
    })
    .await
}

/// What runs once the node is wired: torn down in order by [`shut_down`].
struct Running {
    tx: mpsc::Sender<Work>,
    latched: output::OutputSender,
    worker: std::thread::JoinHandle<Result<()>>,
    output_thread: std::thread::JoinHandle<()>,
    tasks: JoinSet<()>,
    node: Arc<Mutex<Node>>,
    context: Context,
}

/// Ends the session cleanly, lets the latched outputs reach their readers, then drops
/// subscriptions and servers before the node and the node before the DDS participant (so
/// peers see it leave at once instead of when its lease expires).
async fn shut_down(r: Running) -> Result<ExitCode> {
    let Running {
        tx,
        latched,
        worker,
        output_thread,
        mut tasks,
        node,
        context,
    } = r;
    tracing::info!("shutting down: ending the session");
    let (done, finished) = oneshot::channel();
    tx.send(Work::Shutdown(done)).ok();
    let _ = finished.await;
    // Give the latched outputs time to reach their readers: rustdds repairs a late or lossy
    // reader at about 3 MB/s (one part per 10 ms round), so wait in proportion, up to 15 s.
    let flushed = tokio::task::spawn_blocking(move || latched.flush(Duration::from_secs(60)))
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

/// The pose, the matches, the prior map (unless it comes from a file), the localiser's map
/// (when its topic is set) and, with use_sim_time, /clock; returns the inputs' backlogs.
fn subscribe_inputs(
    node: &mut Node,
    names: &Names,
    params: &Params,
    tasks: &mut JoinSet<()>,
    tx: &mpsc::Sender<Work>,
) -> Result<Vec<Arc<Backlog>>> {
    let inputs = &params.input;
    let input_qos = qos::input(&params.node);
    let capacity = params.node.input_backlog_messages;
    let pose = Backlog::new(InputKind::Pose, capacity);
    let matches = Backlog::new(InputKind::Matches, capacity);
    let pose_topic = names.ros_name(&inputs.pose_topic)?;
    // The same conversions replay uses (router.rs decodes bags with them).
    let (b, t) = (Arc::clone(&pose), tx.clone());
    match inputs.pose_type {
        PoseType::PoseWithCovarianceStamped => subscribe(
            node,
            tasks,
            &pose_topic,
            &input_qos,
            b,
            t,
            |m: PoseWithCovarianceStamped| Input::Pose(convert::pose_with_covariance(&m)),
        )?,
        PoseType::PoseStamped => subscribe(
            node,
            tasks,
            &pose_topic,
            &input_qos,
            b,
            t,
            |m: PoseStamped| Input::Pose(convert::pose_stamped(&m)),
        )?,
        PoseType::Odometry => {
            subscribe(node, tasks, &pose_topic, &input_qos, b, t, |m: Odometry| {
                Input::Pose(convert::odometry(&m))
            })?
        }
    }
    subscribe(
        node,
        tasks,
        &names.ros_name(&inputs.matches_topic)?,
        &input_qos,
        Arc::clone(&matches),
        tx.clone(),
        |m: MatchedLandmarks| Input::Scan(convert::scan(&m)),
    )?;
    let mut backlogs = vec![pose, matches];
    // The reference map, unless it comes from a file, and the localiser's active map, when
    // it has a topic: latched, and in parts when large.
    let mut map = |topic: &str, kind: InputKind, convert: fn(LandmarkMap) -> Input| {
        // Deep, so that every part of a map published in parts is kept.
        let backlog = Backlog::new(kind, capacity);
        let map_qos = qos::latched(params.node.input_queue_depth);
        let (b, t) = (Arc::clone(&backlog), tx.clone());
        subscribe(
            node,
            tasks,
            &names.ros_name(topic)?,
            &map_qos,
            b,
            t,
            convert,
        )?;
        backlogs.push(backlog);
        anyhow::Ok(())
    };
    if inputs.prior_map_file.is_none() {
        map(&inputs.prior_map_topic, InputKind::PriorMap, Input::MapPart)?;
    }
    if !inputs.localiser_map_topic.is_empty() {
        if let Some(warning) = crate::core::active_map::label_mode_warning(&params.core) {
            tracing::warn!("{warning}");
        }
        let kind = InputKind::LocaliserMap;
        map(&inputs.localiser_map_topic, kind, Input::LocaliserMapPart)?;
    }
    if params.node.use_sim_time {
        // rosgraph_msgs/Clock ourselves: the spinner's /clock type name is wrong for Fast DDS.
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
    }
    Ok(backlogs)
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
