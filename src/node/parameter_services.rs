//! The rcl_interfaces parameter services (`~/list_parameters`, `~/get_parameters`,
//! `~/get_parameter_types`, `~/describe_parameters`, `~/set_parameters`,
//! `~/set_parameters_atomically`), served by the node itself: ros2-client 0.12 builds a
//! descriptor from the value alone, and ours come from the parameter table
//! (parameters.rs). An accepted change is announced on /parameter_events and, when it is a
//! run-time parameter of an active node, handed to the worker, which re-applies the
//! selection to the latest scores and republishes.

use super::names::Names;
use super::parameters::{self, ParameterStore};
use super::services::{answer, server};
use super::work::Work;
use anyhow::Result;
use ros2_client::parameters::{raw, ParameterValue};
use ros2_client::rcl_interfaces as rcl;
use ros2_client::{Context, Node, Publisher};
use std::sync::{mpsc, Arc, Mutex};

/// The parameters in force, shared by the services and the node's lifecycle steps.
#[derive(Clone)]
pub struct SharedParameters {
    store: Arc<Mutex<ParameterStore>>,
    /// The active worker, which takes run-time changes (None while not active).
    worker: Arc<Mutex<Option<mpsc::Sender<Work>>>>,
}

impl SharedParameters {
    /// Shares `store`.
    pub fn new(store: ParameterStore) -> SharedParameters {
        SharedParameters {
            store: Arc::new(Mutex::new(store)),
            worker: Arc::new(Mutex::new(None)),
        }
    }

    fn store(&self) -> std::sync::MutexGuard<'_, ParameterStore> {
        self.store.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The parameters in force now.
    pub fn params(&self) -> crate::params::Params {
        self.store().params().clone()
    }

    /// Whether start-up parameters may change (a managed node while unconfigured).
    pub fn set_unconfigured(&self, unconfigured: bool) {
        self.store().set_unconfigured(unconfigured);
    }

    /// The worker run-time changes go to (None: the node is not active).
    pub fn set_worker(&self, worker: Option<mpsc::Sender<Work>>) {
        *self.worker.lock().unwrap_or_else(|e| e.into_inner()) = worker;
    }

    /// Applies a set request (all or none), announces it and hands run-time changes on.
    fn set(
        &self,
        values: &[(String, ParameterValue)],
        events: &Publisher<raw::ParameterEvent>,
        node: &str,
    ) -> Result<(), String> {
        let change = self.store().set_all(values)?;
        if change.changed.is_empty() {
            return Ok(());
        }
        let names: Vec<&str> = change.changed.iter().map(|(n, _)| n.as_str()).collect();
        tracing::info!("parameters changed: {}", names.join(", "));
        let _ = events.publish(raw::ParameterEvent {
            stamp: ros2_client::builtin_interfaces::Time::now(),
            node: node.to_string(),
            new_parameters: Vec::new(),
            changed_parameters: change
                .changed
                .iter()
                .map(|(name, value)| raw::Parameter {
                    name: name.clone(),
                    value: value.clone().into(),
                })
                .collect(),
            deleted_parameters: Vec::new(),
        });
        if change.run_time {
            if let Some(worker) = self
                .worker
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .as_ref()
            {
                let _ = worker.send(Work::Parameters(Box::new(change.params)));
            }
        }
        Ok(())
    }
}

fn result(outcome: Result<(), String>) -> raw::SetParametersResult {
    match outcome {
        Ok(()) => raw::SetParametersResult {
            successful: true,
            reason: String::new(),
        },
        Err(reason) => raw::SetParametersResult {
            successful: false,
            reason,
        },
    }
}

fn request_values(request: rcl::SetParametersRequest) -> Vec<(String, ParameterValue)> {
    request
        .parameter
        .into_iter()
        .map(|p| (p.name, ParameterValue::from(p.value)))
        .collect()
}

/// Creates the six servers and the /parameter_events publisher, and serves them.
pub fn spawn(
    node: &mut Node,
    context: &Context,
    names: &Names,
    shared: &SharedParameters,
    tasks: &mut tokio::task::JoinSet<()>,
) -> Result<()> {
    let events = Arc::new(
        node.create_publisher::<raw::ParameterEvent>(&context.get_parameter_events_topic(), None)?,
    );
    let fqn = names.fully_qualified();

    let list = server::<rcl::ListParametersRequest, rcl::ListParametersResponse>(
        node,
        names,
        "list_parameters",
        "rcl_interfaces",
        "ListParameters",
    )?;
    let s = shared.clone();
    tasks.spawn(answer(list, move |r| {
        let (names, prefixes) = parameters::list(&s.store().names(), &r.prefixes, r.depth);
        rcl::ListParametersResponse {
            result: rcl::ListParametersResult { names, prefixes },
        }
    }));
    let get = server::<rcl::GetParametersRequest, rcl::GetParametersResponse>(
        node,
        names,
        "get_parameters",
        "rcl_interfaces",
        "GetParameters",
    )?;
    let s = shared.clone();
    tasks.spawn(answer(get, move |r| rcl::GetParametersResponse {
        values: r.names.iter().map(|n| s.store().get(n).into()).collect(),
    }));
    let types = server::<rcl::GetParameterTypesRequest, rcl::GetParameterTypesResponse>(
        node,
        names,
        "get_parameter_types",
        "rcl_interfaces",
        "GetParameterTypes",
    )?;
    let s = shared.clone();
    tasks.spawn(answer(types, move |r| rcl::GetParameterTypesResponse {
        values: r
            .names
            .iter()
            .map(|n| ParameterValue::to_parameter_type_raw(&s.store().get(n)))
            .collect(),
    }));
    let describe = server::<rcl::DescribeParametersRequest, rcl::DescribeParametersResponse>(
        node,
        names,
        "describe_parameters",
        "rcl_interfaces",
        "DescribeParameters",
    )?;
    let s = shared.clone();
    tasks.spawn(answer(describe, move |r| rcl::DescribeParametersResponse {
        values: r.names.iter().map(|n| s.store().describe(n)).collect(),
    }));
    let set = server::<rcl::SetParametersRequest, rcl::SetParametersResponse>(
        node,
        names,
        "set_parameters",
        "rcl_interfaces",
        "SetParameters",
    )?;
    let (s, e, n) = (shared.clone(), Arc::clone(&events), fqn.clone());
    // Each parameter on its own, as rclcpp's set_parameters does.
    tasks.spawn(answer(set, move |r| rcl::SetParametersResponse {
        results: request_values(r)
            .into_iter()
            .map(|value| result(s.set(&[value], &e, &n)))
            .collect(),
    }));
    let atomic = server::<rcl::SetParametersRequest, rcl::SetParametersAtomicallyResponse>(
        node,
        names,
        "set_parameters_atomically",
        "rcl_interfaces",
        "SetParametersAtomically",
    )?;
    let (s, e, n) = (shared.clone(), events, fqn);
    tasks.spawn(answer(atomic, move |r| {
        rcl::SetParametersAtomicallyResponse {
            result: result(s.set(&request_values(r), &e, &n)),
        }
    }));
    Ok(())
}
