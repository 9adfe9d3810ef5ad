//! The live node, in the shape of nav2's map_server: create the node and declare its
//! parameters; then either (unmanaged, the default) configure and activate at once and run
//! until SIGINT or SIGTERM, or (`managed: true`) follow the ROS 2 lifecycle from Unconfigured
//! as `~/change_state` asks (lifecycle.rs, lifecycle_services.rs); the steps themselves are
//! app.rs's. Either way the shutdown goes in order.
//!
//! ros2-client runs on tokio; the pipeline lives on one worker thread (worker.rs) fed by one
//! queue, so that refits never stop DDS intake and service calls queue behind a refit; the
//! latched outputs go out from their own thread (output.rs).

use super::app::App;
use super::args::{self, RosArgs};
use super::lifecycle::{self, LifecycleState, Outcome, Request};
use super::lifecycle_services::{self, ChangeRequest, Lifecycle};
use super::names::Names;
use super::parameter_services::{self, SharedParameters};
use super::parameters::{self, ParameterStore};
use crate::msgs::lifecycle_msgs::Transition;
use crate::params::Params;
use anyhow::{bail, Context as _, Result};
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::{Context, NodeName, NodeOptions};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::task::JoinSet;

/// Runs the node until SIGINT or SIGTERM. `argv` is everything after the program name.
pub fn run(argv: &[String]) -> Result<ExitCode> {
    crate::logging::hold_rosout();
    let (ros, rest) = args::parse(argv)?;
    if let Some(extra) = rest.iter().find(|a| *a != "node") {
        bail!("unexpected argument '{extra}' (node options go after --ros-args)");
    }
    let names = Names::of(&ros);
    apply_log_levels(&ros.log_levels, &names.logger_name())?;
    for flag in &ros.ignored {
        tracing::warn!("--ros-args {flag}: not supported by map_scorer, ignored");
    }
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

/// `--log-level LEVEL` and `--log-level LOGGER:=LEVEL` as rcl takes them: the last of each
/// wins, and the node's own logger's level beats the default. The node has one logger (its
/// name, as rclcpp names it); a level for any other logger draws a warning.
fn apply_log_levels(levels: &[(Option<String>, String)], logger: &str) -> Result<()> {
    let mut default = None;
    let mut ours = None;
    for (name, level) in levels {
        let parsed = crate::logging::ros_level(level).with_context(|| {
            format!("--log-level {level}: not one of debug, info, warn, error, fatal")
        })?;
        match name.as_deref() {
            None => default = Some(parsed),
            Some(n) if n == logger => ours = Some(parsed),
            Some(n) => tracing::warn!(
                "--log-level {n}:={level}: map_scorer has no logger '{n}' (its logger is \
                 '{logger}'), ignored"
            ),
        }
    }
    if let Some(level) = ours.or(default) {
        crate::logging::set_filter(&crate::logging::filter_for(level))
            .map_err(|e| anyhow::anyhow!("--log-level: {e}"))?;
    }
    Ok(())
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
    let mut signals = Signals::listen()?;
    // Create and declare. Security first: an enforced one must not see a participant opened.
    match super::security::unsecured_start(|name| std::env::var(name).ok()) {
        Ok(None) => {}
        Ok(Some(warning)) => tracing::warn!("{warning}"),
        Err(refusal) => anyhow::bail!(refusal),
    }
    let domain = domain_id()?;
    let discovery = super::discovery::Discovery::from_env(|name| std::env::var(name).ok());
    for warning in &discovery.warnings {
        tracing::warn!("{warning}");
    }
    let mut participant = DomainParticipantBuilder::new(domain);
    if let Some(networks) = discovery.only_networks() {
        tracing::info!(
            "discovery over loopback only (ROS_AUTOMATIC_DISCOVERY_RANGE / ROS_LOCALHOST_ONLY)"
        );
        participant = participant.with_only_networks(networks);
    }
    let context = Context::from_domain_participant(participant.build()?)?;
    // /rosout is ours (rosout.rs): ros2-client's writer would echo each record to stderr.
    // The parameter services too (parameter_services.rs): ros2-client's descriptors come
    // from the values alone.
    let options = NodeOptions::new()
        .enable_rosout(false)
        .start_parameter_services(false);
    let mut node = context.new_node(
        NodeName::new(&names.namespace, &names.node)
            .map_err(|e| anyhow::anyhow!("bad node name: {e:?}"))?,
        options,
    )?;
    let rosout = super::rosout::spawn(&mut node, &context, names.logger_name())?;
    tracing::info!(
        "map_scorer {} on domain {domain}{}",
        names.fully_qualified(),
        if params.node.managed {
            ": managed, unconfigured until ~/change_state configures it"
        } else {
            ""
        }
    );
    // Every task is kept, so that shutdown can drop servers before the node and the node
    // before the DDS participant: then the participant tells its peers it is gone, instead
    // of lingering in their graph until its lease expires.
    let mut tasks = JoinSet::new();
    let spinner = node.spinner()?;
    tasks.spawn(async move {
        let _ = spinner.spin().await;
    });
    warn_about_qos_overrides(&names, &params);
    let read_only = params
        .node
        .qos_overrides
        .iter()
        .map(|(name, o)| (name.clone(), parameters::ros_value(o.value_text())))
        .collect();
    let managed = params.node.managed;
    let shared = SharedParameters::new(ParameterStore::new(params, read_only));
    shared.set_unconfigured(managed);
    parameter_services::spawn(&mut node, &context, &names, &shared, &mut tasks)?;
    let lifecycle = if managed {
        Some(lifecycle_services::spawn(&mut node, &names, &mut tasks)?)
    } else {
        None
    };
    let node = Arc::new(Mutex::new(node));
    let mut app = App::new(
        names,
        shared,
        state_dir,
        Arc::clone(&node),
        context.domain_participant(),
    );
    let result = match lifecycle {
        None => run_unmanaged(&mut app, &mut signals).await,
        Some((lifecycle, requests)) => {
            run_managed(&mut app, &lifecycle, requests, &mut signals).await
        }
    };
    tasks.shutdown().await;
    rosout.stop();
    drop(app);
    drop(node);
    drop(context);
    tokio::time::sleep(Duration::from_millis(100)).await;
    result
}

/// A qos_overrides parameter the node does not honour (not one of its input subscriptions)
/// draws a warning naming it.
fn warn_about_qos_overrides(names: &Names, params: &Params) {
    let inputs = &params.input;
    let topics: Vec<String> = [
        &inputs.pose_topic,
        &inputs.matches_topic,
        &inputs.prior_map_topic,
        &inputs.localiser_map_topic,
        &crate::router::TF_TOPIC.to_string(),
        &crate::router::TF_STATIC_TOPIC.to_string(),
    ]
    .into_iter()
    .filter(|t| !t.is_empty())
    .map(|t| names.resolve(t))
    .collect();
    for (name, o) in &params.node.qos_overrides {
        if o.entity != "subscription" || !topics.contains(&o.topic) {
            tracing::warn!(
                "{name}: not honoured: map_scorer takes QoS overrides for its input \
                 subscriptions only ({})",
                topics.join(", ")
            );
        }
    }
}

/// SIGINT and SIGTERM, listened for from the node's first moment: one that comes while the
/// node is still starting (opening DDS, the state) is kept and answered once it runs, by the
/// same clean shutdown, instead of killing the process half-way through its start.
struct Signals {
    interrupt: tokio::signal::unix::Signal,
    terminate: tokio::signal::unix::Signal,
}

impl Signals {
    fn listen() -> Result<Signals> {
        use tokio::signal::unix::{signal, SignalKind};
        Ok(Signals {
            interrupt: signal(SignalKind::interrupt())?,
            terminate: signal(SignalKind::terminate())?,
        })
    }

    /// The next SIGINT or SIGTERM (at once for one that came before).
    async fn signalled(&mut self) {
        tokio::select! {
            _ = self.interrupt.recv() => {},
            _ = self.terminate.recv() => {},
        }
    }
}

/// An unmanaged node: configured and active from the start; at SIGINT or SIGTERM the
/// session ends cleanly and the node exits 0.
async fn run_unmanaged(app: &mut App, signals: &mut Signals) -> Result<ExitCode> {
    let started = app.configure().and_then(|()| app.activate());
    if let Err(e) = started {
        app.cleanup().await;
        return Err(e);
    }
    signals.signalled().await;
    app.shut_down().await?;
    Ok(ExitCode::SUCCESS)
}

/// A managed node: each `~/change_state` request carried out in turn; SIGINT or SIGTERM
/// shuts down from wherever it is. Exits once Finalized.
async fn run_managed(
    app: &mut App,
    lifecycle: &Lifecycle,
    mut requests: tokio::sync::mpsc::Receiver<ChangeRequest>,
    signals: &mut Signals,
) -> Result<ExitCode> {
    loop {
        tokio::select! {
            () = signals.signalled() => {
                let shutdown = Transition { id: 0, label: "shutdown".into() };
                let (_, failure) = change_state(app, lifecycle, &shutdown).await;
                return failure.map_or(Ok(ExitCode::SUCCESS), Err);
            }
            request = requests.recv() => {
                let Some((transition, reply, sent)) = request else {
                    anyhow::bail!("the lifecycle service stopped");
                };
                let (success, _) = change_state(app, lifecycle, &transition).await;
                app.shared
                    .set_unconfigured(lifecycle.state() == LifecycleState::Unconfigured);
                let _ = reply.send(success);
                if lifecycle.state() == LifecycleState::Finalized {
                    // The shutdown's answer reaches the client before the node goes.
                    let _ = tokio::time::timeout(Duration::from_secs(2), sent).await;
                    tokio::time::sleep(Duration::from_millis(200)).await;
                    return Ok(ExitCode::SUCCESS);
                }
            }
        }
    }
}

/// Carries out one requested transition: into its transition state, the step, then out by
/// its outcome, each announced on `~/transition_event`. Returns whether it succeeded, and
/// the failure if there was one.
async fn change_state(
    app: &mut App,
    lifecycle: &Lifecycle,
    transition: &Transition,
) -> (bool, Option<anyhow::Error>) {
    let from = lifecycle.state();
    let Some((request, step)) = lifecycle::requested(from, transition) else {
        tracing::warn!(
            "lifecycle: transition {} '{}' is not available from {}",
            transition.id,
            transition.label,
            from.label()
        );
        return (false, None);
    };
    tracing::info!(
        "lifecycle: {} ({} -> {})",
        step.label,
        from.label(),
        step.goal.label()
    );
    lifecycle.take(step);
    let done = match request {
        Request::Configure => app.configure().map_err(|e| (Outcome::Failure, e)),
        Request::Activate => app.activate().map_err(|e| (Outcome::Failure, e)),
        // A worker that failed is gone with its session: the node must clean up.
        Request::Deactivate => app.deactivate().await.map_err(|e| (Outcome::Error, e)),
        Request::Cleanup => {
            app.cleanup().await;
            Ok(())
        }
        Request::Shutdown => app.shut_down().await.map_err(|e| (Outcome::Error, e)),
    };
    match done {
        Ok(()) => {
            lifecycle.take(lifecycle::result(step.goal, Outcome::Success));
            (true, None)
        }
        Err((outcome, e)) => {
            tracing::error!("lifecycle: {} failed: {e:#}", step.label);
            let out = lifecycle::result(step.goal, outcome);
            lifecycle.take(out);
            if out.goal == LifecycleState::ErrorProcessing {
                app.cleanup().await;
                lifecycle.take(lifecycle::ERROR_HANDLED);
            }
            (false, Some(e))
        }
    }
}
