//! The node's services, `~/prune_map` (map_scorer_msgs/srv/PruneMap) and `~/end_session`
//! (std_srvs/srv/Trigger): server tasks that queue each request for the worker and send its
//! answer back, and the translation of requests and outcomes.
//!
//! A request that does not decode is skipped and the service stays up; requests queue
//! behind whatever the worker is doing (a refit) and are answered in order.

use super::names::Names;
use super::qos;
use super::worker::Work;
use crate::msgs::map_scorer_msgs::{PruneMapRequest, PruneMapResponse, ScoredMap};
use crate::msgs::std_srvs::{TriggerRequest, TriggerResponse};
use crate::selection::modes::PruneMode;
use anyhow::Result;
use futures::StreamExt;
use ros2_client::{Node, ServiceMapping, ServiceTypeName};
use std::sync::mpsc;
use tokio::sync::oneshot;

/// Creates both servers and the tasks that serve them.
pub fn spawn(
    node: &mut Node,
    names: &Names,
    tasks: &mut tokio::task::JoinSet<()>,
    tx: &mpsc::Sender<Work>,
) -> Result<()> {
    let prune = node.create_server::<PruneMapRequest, PruneMapResponse>(
        ServiceMapping::Enhanced,
        &names.ros_name("~/prune_map")?,
        &ServiceTypeName::new("map_scorer_msgs", "PruneMap"),
        qos::services(),
        qos::services(),
    )?;
    let end = node.create_server::<TriggerRequest, TriggerResponse>(
        ServiceMapping::Enhanced,
        &names.ros_name("~/end_session")?,
        &ServiceTypeName::new("std_srvs", "Trigger"),
        qos::services(),
        qos::services(),
    )?;
    let worker = tx.clone();
    tasks.spawn(async move {
        let mut requests = Box::pin(prune.receive_request_stream());
        while let Some(item) = requests.next().await {
            let Ok((id, request)) = item else { continue };
            let (reply, answer) = oneshot::channel();
            if worker.send(Work::Prune(request, reply)).is_err() {
                break;
            }
            if let Ok(response) = answer.await {
                let _ = prune.async_send_response(id, response).await;
            }
        }
    });
    let worker = tx.clone();
    tasks.spawn(async move {
        let mut requests = Box::pin(end.receive_request_stream());
        while let Some(item) = requests.next().await {
            let Ok((id, _)) = item else { continue };
            let (reply, answer) = oneshot::channel();
            if worker.send(Work::EndSession(reply)).is_err() {
                break;
            }
            if let Ok(response) = answer.await {
                let _ = end.async_send_response(id, response).await;
            }
        }
    });
    Ok(())
}

/// The prune mode a request asks for, or why it cannot be served.
pub fn prune_mode(request: &PruneMapRequest) -> Result<PruneMode, String> {
    match request.mode {
        PruneMapRequest::MODE_AUTO => Ok(PruneMode::Auto),
        PruneMapRequest::MODE_DROP_FRACTION => {
            if !(0.0..1.0).contains(&request.drop_fraction) {
                return Err(format!(
                    "drop_fraction must lie in [0, 1), got {}",
                    request.drop_fraction
                ));
            }
            Ok(PruneMode::DropFraction(request.drop_fraction))
        }
        PruneMapRequest::MODE_KEEP_COUNT => Ok(PruneMode::KeepCount(request.keep_count as u64)),
        other => Err(format!(
            "unknown mode {other} (0 auto, 1 drop fraction, 2 keep count)"
        )),
    }
}

/// A failed prune_map reply.
pub fn prune_failed(message: String) -> PruneMapResponse {
    PruneMapResponse {
        success: false,
        message,
        map: ScoredMap::default(),
    }
}

/// The message of a prune_map reply whose map went out in parts: where to find them.
pub fn parts_message(selection_message: &str, kept: usize, topic: &str, map: &ScoredMap) -> String {
    if map.parts > 1 {
        format!(
            "{selection_message}; the map ({kept} landmarks) is on {topic} in {} parts with header.stamp {}.{:09}",
            map.parts, map.header.stamp.sec, map.header.stamp.nanosec
        )
    } else {
        selection_message.to_string()
    }
}

/// How an end_session call went.
pub struct SessionOutcome<'a> {
    /// Whether a session was running when it was called.
    pub running: bool,
    /// The latest session completed by it: (source, poses used, matches used).
    pub completed: Option<(&'a str, u64, u64)>,
    /// The latest session it discarded, and why.
    pub discarded: Option<(&'a str, String)>,
    /// Completed sessions in all.
    pub sessions: u32,
    /// Landmarks the auto selection keeps.
    pub kept: usize,
}

/// The end_session reply.
pub fn end_session_response(o: &SessionOutcome) -> TriggerResponse {
    let (success, message) = match (o.running, o.completed, &o.discarded) {
        (_, Some((source, poses, matches)), _) => (
            true,
            format!(
                "session {source} completed ({poses} poses, {matches} matches used); {} sessions in all, {} landmarks kept",
                o.sessions, o.kept
            ),
        ),
        (_, None, Some((source, reason))) => {
            (false, format!("session {source} not counted: {reason}"))
        }
        (false, None, None) => (false, "no session in progress".into()),
        (true, None, None) => (false, "the session ended without a result".into()),
    };
    TriggerResponse { success, message }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prune_requests_map_to_modes_or_say_why_not() {
        let req = |mode, drop_fraction, keep_count| PruneMapRequest {
            mode,
            drop_fraction,
            keep_count,
            ..Default::default()
        };
        assert_eq!(prune_mode(&req(0, 0.0, 0)), Ok(PruneMode::Auto));
        assert_eq!(
            prune_mode(&req(1, 0.3, 0)),
            Ok(PruneMode::DropFraction(0.3))
        );
        assert_eq!(prune_mode(&req(2, 0.0, 7)), Ok(PruneMode::KeepCount(7)));
        assert!(prune_mode(&req(1, 1.0, 0)).unwrap_err().contains("[0, 1)"));
        assert!(prune_mode(&req(1, f64::NAN, 0)).is_err());
        assert!(prune_mode(&req(9, 0.0, 0))
            .unwrap_err()
            .contains("unknown mode 9"));
    }
}
