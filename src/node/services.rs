//! The node's services, `~/prune_map` (map_scorer_msgs/srv/PruneMap), `~/save_map`
//! (map_scorer_msgs/srv/SaveMap) and `~/end_session` (std_srvs/srv/Trigger): server tasks
//! that queue each request for the worker and send its answer back, and the translation of
//! requests and outcomes.
//!
//! A request that does not decode is skipped and the service stays up; requests queue
//! behind whatever the worker is doing (a refit) and are answered in order.

use super::names::Names;
use super::qos;
use super::work::Work;
use crate::export;
use crate::msgs::map_scorer_msgs::{
    PruneMapRequest, PruneMapResponse, SaveMapRequest, SaveMapResponse, ScoredMap,
};
use crate::msgs::std_srvs::{TriggerRequest, TriggerResponse};
use crate::pipeline::PruneRequest;
use crate::selection::modes::PruneMode;
use crate::selection::policy::PinChange;
use anyhow::Result;
use futures::StreamExt;
use ros2_client::{Message, Node, Server, ServiceMapping, ServiceTypeName};
use std::sync::mpsc;
use tokio::sync::oneshot;

/// Creates the servers and the tasks that serve them.
pub fn spawn(
    node: &mut Node,
    names: &Names,
    tasks: &mut tokio::task::JoinSet<()>,
    tx: &mpsc::Sender<Work>,
) -> Result<()> {
    let prune = server::<PruneMapRequest, PruneMapResponse>(
        node,
        names,
        "prune_map",
        "map_scorer_msgs",
        "PruneMap",
    )?;
    let end = server::<TriggerRequest, TriggerResponse>(
        node,
        names,
        "end_session",
        "std_srvs",
        "Trigger",
    )?;
    let save = server::<SaveMapRequest, SaveMapResponse>(
        node,
        names,
        "save_map",
        "map_scorer_msgs",
        "SaveMap",
    )?;
    tasks.spawn(serve(prune, tx.clone(), Work::Prune));
    tasks.spawn(serve(end, tx.clone(), |_, reply| Work::EndSession(reply)));
    tasks.spawn(serve(save, tx.clone(), Work::SaveMap));
    Ok(())
}

/// A server of `package/srv/type_name` at `~/name` (resolved as every name is), on the
/// services' QoS and rmw_fastrtps' request/reply mapping.
pub fn server<Req, Resp>(
    node: &mut Node,
    names: &Names,
    name: &str,
    package: &str,
    type_name: &str,
) -> Result<Server<Req, Resp>>
where
    Req: Message + Clone + 'static,
    Resp: Message + 'static,
{
    Ok(node.create_server::<Req, Resp>(
        ServiceMapping::Enhanced,
        &names.ros_name(&format!("~/{name}"))?,
        &ServiceTypeName::new(package, type_name),
        qos::services(),
        qos::services(),
    )?)
}

/// A server's loop for requests answered at once (no worker): each by `respond`; one that
/// does not decode is skipped.
pub async fn answer<Req, Resp>(server: Server<Req, Resp>, respond: impl Fn(Req) -> Resp)
where
    Req: Message + Clone + 'static,
    Resp: Message + 'static,
{
    let mut requests = Box::pin(server.receive_request_stream());
    while let Some(item) = requests.next().await {
        let Ok((id, request)) = item else { continue };
        let _ = server.async_send_response(id, respond(request)).await;
    }
}

/// One server's loop: each request goes to the worker as the work `to_work` makes of it,
/// and its answer back; a request that does not decode is skipped.
async fn serve<Req, Resp>(
    server: Server<Req, Resp>,
    worker: mpsc::Sender<Work>,
    to_work: impl Fn(Req, oneshot::Sender<Resp>) -> Work,
) where
    Req: Message + Clone + 'static,
    Resp: Message + 'static,
{
    let mut requests = Box::pin(server.receive_request_stream());
    while let Some(item) = requests.next().await {
        let Ok((id, request)) = item else { continue };
        let (reply, answer) = oneshot::channel();
        if worker.send(to_work(request, reply)).is_err() {
            break;
        }
        if let Ok(response) = answer.await {
            let _ = server.async_send_response(id, response).await;
        }
    }
}

/// The save_map reply for a directory: the files written, or why none were.
pub fn save_map(
    table: Option<&crate::pipeline::ScoredTable>,
    request: &SaveMapRequest,
    node: &crate::params::NodeParams,
) -> SaveMapResponse {
    let failed = |message: String| SaveMapResponse {
        success: false,
        message,
        files: Vec::new(),
    };
    let dir = std::path::Path::new(&request.directory);
    if !dir.is_absolute() {
        return failed(format!(
            "directory must be an absolute path, got '{}'",
            request.directory
        ));
    }
    let Some(table) = table else {
        return failed("no scores yet: no session has completed".into());
    };
    let origin = match (node.map_origin_lat, node.map_origin_lon) {
        (Some(lat), Some(lon)) => match export::Origin::new(lat, lon) {
            Ok(o) => Some(o),
            Err(e) => return failed(e.to_string()),
        },
        _ => None,
    };
    let written = export::parse_formats(&node.save_map_formats)
        .and_then(|formats| export::files(table, &formats, origin))
        .and_then(|files| export::write_all(dir, &files));
    match written {
        Ok(paths) => {
            let kept = table.kept.iter().filter(|k| **k).count();
            let added = table
                .decisions
                .iter()
                .filter(|d| **d == crate::selection::Decision::Added)
                .count();
            let shown_candidates = table
                .decisions
                .iter()
                .filter(|d| {
                    matches!(
                        d,
                        crate::selection::Decision::Added | crate::selection::Decision::Proposed
                    )
                })
                .count();
            SaveMapResponse {
                success: true,
                message: format!(
                    "wrote {} file(s): {} of {} landmarks kept and {added} candidates added ({})",
                    paths.len(),
                    kept - added,
                    table.rows.len() - shown_candidates,
                    table.selection.policy
                ),
                files: paths.iter().map(|p| p.display().to_string()).collect(),
            }
        }
        Err(e) => failed(e.to_string()),
    }
}

/// The selection a request asks for, or why it cannot be served.
pub fn prune_request(request: &PruneMapRequest) -> Result<PruneRequest, String> {
    let mode = match request.mode {
        PruneMapRequest::MODE_AUTO => Some(PruneMode::Auto),
        PruneMapRequest::MODE_DROP_FRACTION => {
            if !(0.0..1.0).contains(&request.drop_fraction) {
                return Err(format!(
                    "drop_fraction must lie in [0, 1), got {}",
                    request.drop_fraction
                ));
            }
            Some(PruneMode::DropFraction(request.drop_fraction))
        }
        PruneMapRequest::MODE_KEEP_COUNT => Some(PruneMode::KeepCount(request.keep_count as u64)),
        PruneMapRequest::MODE_UNCHANGED => None,
        other => {
            return Err(format!(
                "unknown mode {other} (0 auto, 1 drop fraction, 2 keep count, 3 unchanged)"
            ))
        }
    };
    Ok(PruneRequest {
        mode,
        pins: PinChange {
            clear: request.clear_pins,
            keep_ids: request.keep_ids.clone(),
            drop_ids: request.drop_ids.clone(),
            accept_ids: request.accept_ids.clone(),
            reject_ids: request.reject_ids.clone(),
        },
    })
}

/// A failed prune_map reply (nothing changed): the counts of the selection still in force.
pub fn prune_failed(message: String, kept_count: u32, landmark_count: u32) -> PruneMapResponse {
    PruneMapResponse {
        success: false,
        message,
        map: ScoredMap::default(),
        kept_count,
        landmark_count,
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
        let mode = |r: &PruneMapRequest| prune_request(r).map(|p| p.mode);
        assert_eq!(mode(&req(0, 0.0, 0)), Ok(Some(PruneMode::Auto)));
        assert_eq!(
            mode(&req(1, 0.3, 0)),
            Ok(Some(PruneMode::DropFraction(0.3)))
        );
        assert_eq!(mode(&req(2, 0.0, 7)), Ok(Some(PruneMode::KeepCount(7))));
        assert_eq!(mode(&req(3, 5.0, 7)), Ok(None));
        assert!(mode(&req(1, 1.0, 0)).unwrap_err().contains("[0, 1)"));
        assert!(mode(&req(1, f64::NAN, 0)).is_err());
        assert!(mode(&req(9, 0.0, 0))
            .unwrap_err()
            .contains("unknown mode 9"));
        let pins = prune_request(&PruneMapRequest {
            mode: PruneMapRequest::MODE_UNCHANGED,
            keep_ids: vec![4, 5],
            drop_ids: vec![6],
            clear_pins: true,
            accept_ids: vec![1 << 52],
            reject_ids: vec![(1 << 52) + 3],
            ..Default::default()
        })
        .unwrap()
        .pins;
        assert_eq!(
            pins,
            PinChange {
                clear: true,
                keep_ids: vec![4, 5],
                drop_ids: vec![6],
                accept_ids: vec![1 << 52],
                reject_ids: vec![(1 << 52) + 3],
            }
        );
    }
}
