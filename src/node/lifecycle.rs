//! The ROS 2 lifecycle state machine (design: "Managed nodes", ros2/design), as rcl_lifecycle
//! defines it: primary states, the transition states a transition passes through, and the
//! transitions between them with their ids and labels from lifecycle_msgs. Pure: the node
//! (run.rs) carries out each step and reports whether it worked; this module says where that
//! leads and what `~/get_available_*` and `~/transition_event` report.

use crate::msgs::lifecycle_msgs::{State, Transition, TransitionDescription};

/// A lifecycle state: the primary ones and the transition states between them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum LifecycleState {
    /// Created, nothing read or opened.
    Unconfigured,
    /// Configured: parameters read, the state open, the prior map file loaded; no intake.
    Inactive,
    /// Subscribed, publishing, serving.
    Active,
    /// Shut down: the process exits.
    Finalized,
    /// Transition states.
    Configuring,
    /// ...
    CleaningUp,
    /// ...
    ShuttingDown,
    /// ...
    Activating,
    /// ...
    Deactivating,
    /// ...
    ErrorProcessing,
}

use LifecycleState as S;

impl LifecycleState {
    /// Every state, as `~/get_available_states` lists them.
    pub const ALL: [LifecycleState; 10] = [
        S::Unconfigured,
        S::Inactive,
        S::Active,
        S::Finalized,
        S::Configuring,
        S::CleaningUp,
        S::ShuttingDown,
        S::Activating,
        S::Deactivating,
        S::ErrorProcessing,
    ];

    /// lifecycle_msgs/State's id.
    pub fn id(self) -> u8 {
        match self {
            S::Unconfigured => State::PRIMARY_STATE_UNCONFIGURED,
            S::Inactive => State::PRIMARY_STATE_INACTIVE,
            S::Active => State::PRIMARY_STATE_ACTIVE,
            S::Finalized => State::PRIMARY_STATE_FINALIZED,
            S::Configuring => State::TRANSITION_STATE_CONFIGURING,
            S::CleaningUp => State::TRANSITION_STATE_CLEANINGUP,
            S::ShuttingDown => State::TRANSITION_STATE_SHUTTINGDOWN,
            S::Activating => State::TRANSITION_STATE_ACTIVATING,
            S::Deactivating => State::TRANSITION_STATE_DEACTIVATING,
            S::ErrorProcessing => State::TRANSITION_STATE_ERRORPROCESSING,
        }
    }

    /// rcl_lifecycle's label.
    pub fn label(self) -> &'static str {
        match self {
            S::Unconfigured => "unconfigured",
            S::Inactive => "inactive",
            S::Active => "active",
            S::Finalized => "finalized",
            S::Configuring => "configuring",
            S::CleaningUp => "cleaningup",
            S::ShuttingDown => "shuttingdown",
            S::Activating => "activating",
            S::Deactivating => "deactivating",
            S::ErrorProcessing => "errorprocessing",
        }
    }

    /// As the message carries it.
    pub fn msg(self) -> State {
        State {
            id: self.id(),
            label: self.label().into(),
        }
    }
}

/// A transition a client can ask for (`~/change_state`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Request {
    /// Unconfigured -> Inactive.
    Configure,
    /// Inactive -> Unconfigured.
    Cleanup,
    /// Inactive -> Active.
    Activate,
    /// Active -> Inactive.
    Deactivate,
    /// Any primary state but Finalized -> Finalized.
    Shutdown,
}

/// How a step the node carried out ended (rcl's callback results).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Done: on to the goal state.
    Success,
    /// Refused or failed cleanly: back to where the transition started.
    Failure,
    /// Failed and left the node broken: to ErrorProcessing, where the node cleans up and
    /// goes on to Unconfigured ([`ERROR_HANDLED`]).
    Error,
}

/// ErrorProcessing -> Unconfigured once the node has cleaned up (rcl's on_error_success).
pub const ERROR_HANDLED: Step = step(
    Transition::TRANSITION_ON_ERROR_SUCCESS,
    "transition_success",
    S::ErrorProcessing,
    S::Unconfigured,
);

/// One transition: its id and label, from and to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Step {
    /// lifecycle_msgs/Transition id.
    pub id: u8,
    /// rcl_lifecycle's label.
    pub label: &'static str,
    /// ...
    pub start: LifecycleState,
    /// ...
    pub goal: LifecycleState,
}

impl Step {
    /// As `~/transition_event` and the transition lists carry it.
    pub fn transition(&self) -> Transition {
        Transition {
            id: self.id,
            label: self.label.into(),
        }
    }

    /// As a TransitionDescription.
    pub fn description(&self) -> TransitionDescription {
        TransitionDescription {
            transition: self.transition(),
            start_state: self.start.msg(),
            goal_state: self.goal.msg(),
        }
    }
}

const fn step(id: u8, label: &'static str, start: LifecycleState, goal: LifecycleState) -> Step {
    Step {
        id,
        label,
        start,
        goal,
    }
}

/// The primary transitions, from a primary state into a transition state.
const REQUESTED: [(Request, Step); 7] = [
    (
        Request::Configure,
        step(
            Transition::TRANSITION_CONFIGURE,
            "configure",
            S::Unconfigured,
            S::Configuring,
        ),
    ),
    (
        Request::Cleanup,
        step(
            Transition::TRANSITION_CLEANUP,
            "cleanup",
            S::Inactive,
            S::CleaningUp,
        ),
    ),
    (
        Request::Activate,
        step(
            Transition::TRANSITION_ACTIVATE,
            "activate",
            S::Inactive,
            S::Activating,
        ),
    ),
    (
        Request::Deactivate,
        step(
            Transition::TRANSITION_DEACTIVATE,
            "deactivate",
            S::Active,
            S::Deactivating,
        ),
    ),
    (
        Request::Shutdown,
        step(
            Transition::TRANSITION_UNCONFIGURED_SHUTDOWN,
            "shutdown",
            S::Unconfigured,
            S::ShuttingDown,
        ),
    ),
    (
        Request::Shutdown,
        step(
            Transition::TRANSITION_INACTIVE_SHUTDOWN,
            "shutdown",
            S::Inactive,
            S::ShuttingDown,
        ),
    ),
    (
        Request::Shutdown,
        step(
            Transition::TRANSITION_ACTIVE_SHUTDOWN,
            "shutdown",
            S::Active,
            S::ShuttingDown,
        ),
    ),
];

/// The result transitions, out of a transition state (rcl's on_*_success / failure / error).
const RESULTS: [(Outcome, Step); 15] = [
    (
        Outcome::Success,
        step(
            Transition::TRANSITION_ON_CONFIGURE_SUCCESS,
            "transition_success",
            S::Configuring,
            S::Inactive,
        ),
    ),
    (
        Outcome::Failure,
        step(
            Transition::TRANSITION_ON_CONFIGURE_FAILURE,
            "transition_failure",
            S::Configuring,
            S::Unconfigured,
        ),
    ),
    (
        Outcome::Success,
        step(
            Transition::TRANSITION_ON_CLEANUP_SUCCESS,
            "transition_success",
            S::CleaningUp,
            S::Unconfigured,
        ),
    ),
    (
        Outcome::Failure,
        step(
            Transition::TRANSITION_ON_CLEANUP_FAILURE,
            "transition_failure",
            S::CleaningUp,
            S::Inactive,
        ),
    ),
    (
        Outcome::Success,
        step(
            Transition::TRANSITION_ON_ACTIVATE_SUCCESS,
            "transition_success",
            S::Activating,
            S::Active,
        ),
    ),
    (
        Outcome::Failure,
        step(
            Transition::TRANSITION_ON_ACTIVATE_FAILURE,
            "transition_failure",
            S::Activating,
            S::Inactive,
        ),
    ),
    (
        Outcome::Success,
        step(
            Transition::TRANSITION_ON_DEACTIVATE_SUCCESS,
            "transition_success",
            S::Deactivating,
            S::Inactive,
        ),
    ),
    (
        Outcome::Failure,
        step(
            Transition::TRANSITION_ON_DEACTIVATE_FAILURE,
            "transition_failure",
            S::Deactivating,
            S::Active,
        ),
    ),
    (
        Outcome::Success,
        step(
            Transition::TRANSITION_ON_SHUTDOWN_SUCCESS,
            "transition_success",
            S::ShuttingDown,
            S::Finalized,
        ),
    ),
    (
        Outcome::Failure,
        step(
            Transition::TRANSITION_ON_SHUTDOWN_FAILURE,
            "transition_failure",
            S::ShuttingDown,
            S::Finalized,
        ),
    ),
    (
        Outcome::Error,
        step(
            Transition::TRANSITION_ON_CONFIGURE_ERROR,
            "transition_error",
            S::Configuring,
            S::ErrorProcessing,
        ),
    ),
    (
        Outcome::Error,
        step(
            Transition::TRANSITION_ON_CLEANUP_ERROR,
            "transition_error",
            S::CleaningUp,
            S::ErrorProcessing,
        ),
    ),
    (
        Outcome::Error,
        step(
            Transition::TRANSITION_ON_ACTIVATE_ERROR,
            "transition_error",
            S::Activating,
            S::ErrorProcessing,
        ),
    ),
    (
        Outcome::Error,
        step(
            Transition::TRANSITION_ON_DEACTIVATE_ERROR,
            "transition_error",
            S::Deactivating,
            S::ErrorProcessing,
        ),
    ),
    // rcl takes a failed shutdown to Finalized all the same.
    (
        Outcome::Error,
        step(
            Transition::TRANSITION_ON_SHUTDOWN_ERROR,
            "transition_error",
            S::ShuttingDown,
            S::Finalized,
        ),
    ),
];

/// The transitions from `state` a client may ask for (`~/get_available_transitions`).
pub fn available(state: LifecycleState) -> Vec<Step> {
    REQUESTED
        .iter()
        .filter(|(_, s)| s.start == state)
        .map(|(_, s)| *s)
        .collect()
}

/// Every transition (`~/get_transition_graph`).
pub fn graph() -> Vec<Step> {
    REQUESTED
        .iter()
        .map(|(_, s)| *s)
        .chain(RESULTS.iter().map(|(_, s)| *s))
        .chain([ERROR_HANDLED])
        .collect()
}

/// What a `~/change_state` request asks for from `state`: by id, or by label when the id is
/// 0 (as rclcpp reads it). None: not a transition available from `state`.
pub fn requested(state: LifecycleState, t: &Transition) -> Option<(Request, Step)> {
    REQUESTED.iter().copied().find(|(_, s)| {
        s.start == state
            && if t.id == 0 {
                s.label == t.label
            } else {
                s.id == t.id
            }
    })
}

/// The step out of transition state `state` for `outcome`.
pub fn result(state: LifecycleState, outcome: Outcome) -> Step {
    RESULTS
        .iter()
        .find(|(o, s)| *o == outcome && s.start == state)
        .map(|(_, s)| *s)
        .unwrap_or_else(|| panic!("{state:?} is not a transition state"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn by_label(label: &str) -> Transition {
        Transition {
            id: 0,
            label: label.into(),
        }
    }

    #[test]
    fn the_lifecycle_goes_as_nav2s_lifecycle_manager_drives_it() {
        let mut state = S::Unconfigured;
        for (label, goal) in [
            ("configure", S::Inactive),
            ("activate", S::Active),
            ("deactivate", S::Inactive),
            ("cleanup", S::Unconfigured),
            ("configure", S::Inactive),
            ("shutdown", S::Finalized),
        ] {
            let (_, step) = requested(state, &by_label(label)).expect(label);
            assert_eq!(step.start, state);
            let done = result(step.goal, Outcome::Success);
            assert_eq!(done.goal, goal, "{label}");
            state = done.goal;
        }
        assert!(available(S::Finalized).is_empty());
    }

    #[test]
    fn refused_and_failed_transitions_change_nothing_or_go_back() {
        // Not available from Unconfigured: refused.
        assert!(requested(S::Unconfigured, &by_label("activate")).is_none());
        let by_id = Transition {
            id: Transition::TRANSITION_DEACTIVATE,
            label: String::new(),
        };
        assert!(requested(S::Inactive, &by_id).is_none());
        assert_eq!(
            requested(S::Active, &by_id).map(|(r, _)| r),
            Some(Request::Deactivate)
        );
        // A failed step goes back to where it started.
        for (request, from) in [
            ("configure", S::Unconfigured),
            ("activate", S::Inactive),
            ("deactivate", S::Active),
            ("cleanup", S::Inactive),
        ] {
            let (_, step) = requested(from, &by_label(request)).unwrap();
            assert_eq!(result(step.goal, Outcome::Failure).goal, from, "{request}");
        }
    }

    #[test]
    fn the_lists_hold_what_rcl_lifecycle_lists() {
        assert_eq!(LifecycleState::ALL.len(), 10);
        let labels: Vec<&str> = available(S::Inactive).iter().map(|s| s.label).collect();
        assert_eq!(labels, ["cleanup", "activate", "shutdown"]);
        let ids: Vec<u8> = available(S::Active).iter().map(|s| s.id).collect();
        assert_eq!(ids, [4, 7]);
        assert_eq!(graph().len(), 23);
        assert_eq!(
            result(S::Deactivating, Outcome::Error).goal,
            S::ErrorProcessing
        );
        assert_eq!(ERROR_HANDLED.goal, S::Unconfigured);
        let d = available(S::Unconfigured)[0].description();
        assert_eq!((d.start_state.id, d.goal_state.id), (1, 10));
        assert_eq!(d.goal_state.label, "configuring");
    }
}
