//! A managed node's lifecycle interface, as rclcpp_lifecycle serves it: `~/change_state`,
//! `~/get_state`, `~/get_available_states`, `~/get_available_transitions`,
//! `~/get_transition_graph` (lifecycle_msgs/srv/GetAvailableTransitions, as in rclcpp) and
//! `~/transition_event`. A change request goes to the node's main loop (run.rs), which
//! carries out the step and answers; the queries are answered here from the state in force.

use super::lifecycle::{self, LifecycleState, Step};
use super::names::Names;
use super::qos;
use super::services::{answer, server};
use super::type_name;
use crate::msgs::lifecycle_msgs::{
    ChangeStateRequest, ChangeStateResponse, GetAvailableStatesRequest, GetAvailableStatesResponse,
    GetAvailableTransitionsRequest, GetAvailableTransitionsResponse, GetStateRequest,
    GetStateResponse, Transition, TransitionEvent,
};
use anyhow::Result;
use futures::StreamExt;
use ros2_client::{Node, Publisher};
use std::sync::{Arc, Mutex};
use tokio::sync::{mpsc, oneshot};

/// A `~/change_state` request waiting for the main loop, with where its answer goes and
/// word that the answer was sent.
pub type ChangeRequest = (Transition, oneshot::Sender<bool>, oneshot::Receiver<()>);

/// The lifecycle state in force, shared with the query servers, and the event publisher.
pub struct Lifecycle {
    state: Arc<Mutex<LifecycleState>>,
    events: Publisher<TransitionEvent>,
}

impl Lifecycle {
    /// The state in force.
    pub fn state(&self) -> LifecycleState {
        *self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Takes `step` (the state moves to its goal) and announces it on `~/transition_event`.
    pub fn take(&self, step: Step) {
        *self.state.lock().unwrap_or_else(|e| e.into_inner()) = step.goal;
        let timestamp = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        let _ = self.events.publish(TransitionEvent {
            timestamp,
            transition: step.transition(),
            start_state: step.start.msg(),
            goal_state: step.goal.msg(),
        });
    }
}

/// Creates the servers and the event publisher; change requests arrive on the receiver.
pub fn spawn(
    node: &mut Node,
    names: &Names,
    tasks: &mut tokio::task::JoinSet<()>,
) -> Result<(Lifecycle, mpsc::Receiver<ChangeRequest>)> {
    let state = Arc::new(Mutex::new(LifecycleState::Unconfigured));
    let topic = node.create_topic(
        &names.ros_name("~/transition_event")?,
        type_name::<TransitionEvent>(),
        &qos::standard(10),
    )?;
    let events = node.create_publisher(&topic, Some(qos::standard(10)))?;
    let (tx, rx) = mpsc::channel::<ChangeRequest>(16);

    let change = server::<ChangeStateRequest, ChangeStateResponse>(
        node,
        names,
        "change_state",
        "lifecycle_msgs",
        "ChangeState",
    )?;
    tasks.spawn(async move {
        let mut requests = Box::pin(change.receive_request_stream());
        while let Some(item) = requests.next().await {
            let Ok((id, request)) = item else { continue };
            let (reply, answer) = oneshot::channel();
            let (sent, was_sent) = oneshot::channel();
            if tx
                .send((request.transition, reply, was_sent))
                .await
                .is_err()
            {
                break;
            }
            let success = answer.await.unwrap_or(false);
            let _ = change
                .async_send_response(id, ChangeStateResponse { success })
                .await;
            let _ = sent.send(());
        }
    });

    let get = server::<GetStateRequest, GetStateResponse>(
        node,
        names,
        "get_state",
        "lifecycle_msgs",
        "GetState",
    )?;
    let s = Arc::clone(&state);
    tasks.spawn(answer(get, move |_| GetStateResponse {
        current_state: current(&s).msg(),
    }));
    let states = server::<GetAvailableStatesRequest, GetAvailableStatesResponse>(
        node,
        names,
        "get_available_states",
        "lifecycle_msgs",
        "GetAvailableStates",
    )?;
    tasks.spawn(answer(states, |_| GetAvailableStatesResponse {
        available_states: LifecycleState::ALL.iter().map(|s| s.msg()).collect(),
    }));
    let transitions = server::<GetAvailableTransitionsRequest, GetAvailableTransitionsResponse>(
        node,
        names,
        "get_available_transitions",
        "lifecycle_msgs",
        "GetAvailableTransitions",
    )?;
    let s = Arc::clone(&state);
    tasks.spawn(answer(transitions, move |_| {
        GetAvailableTransitionsResponse {
            available_transitions: lifecycle::available(current(&s))
                .iter()
                .map(Step::description)
                .collect(),
        }
    }));
    let graph = server::<GetAvailableTransitionsRequest, GetAvailableTransitionsResponse>(
        node,
        names,
        "get_transition_graph",
        "lifecycle_msgs",
        "GetAvailableTransitions",
    )?;
    tasks.spawn(answer(graph, |_| GetAvailableTransitionsResponse {
        available_transitions: lifecycle::graph().iter().map(Step::description).collect(),
    }));
    Ok((Lifecycle { state, events }, rx))
}

fn current(state: &Mutex<LifecycleState>) -> LifecycleState {
    *state.lock().unwrap_or_else(|e| e.into_inner())
}
