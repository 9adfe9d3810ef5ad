//! The input subscriptions: one loop for every input, and the backlog that turns a busy
//! worker into back-pressure instead of loss.
//!
//! A subscription task takes each sample from DDS the moment it can, converts it into a
//! router [`Input`] and queues it for the worker with the instant it was taken (the worker
//! reasons about arrival times, never about when it got round to an item). Each input has a
//! [`Backlog`] of at most `input_backlog_messages` queued items: when the worker falls that
//! far behind, the task stops taking from DDS, whose reader then holds `input_queue_depth`
//! more; only past both can a message be lost. The worker reports each backlog's fill in
//! the diagnostics and warns long before it is full.

use super::type_name;
use super::work::{Backlog, Work};
use crate::msgs::RosMessage;
use crate::router::Input;
use anyhow::Result;
use futures::StreamExt;
use ros2_client::{Name, Node, QosProfile};
use std::sync::{mpsc, Arc};
use std::time::Instant;

/// Subscribes to `topic` with messages of type `M`, converted by `convert`; every sample
/// (or a decode failure) goes to the worker through `backlog`.
pub fn subscribe<M, F>(
    node: &mut Node,
    tasks: &mut tokio::task::JoinSet<()>,
    topic: &Name,
    qos: &QosProfile,
    backlog: Arc<Backlog>,
    tx: mpsc::Sender<Work>,
    convert: F,
) -> Result<()>
where
    M: RosMessage + serde::de::DeserializeOwned + Send + 'static,
    F: Fn(M) -> Input + Send + 'static,
{
    let dds_topic = node.create_topic(topic, type_name::<M>(), qos)?;
    let subscription = node.create_subscription::<M>(&dds_topic, Some(qos.clone()))?;
    let kind = backlog.kind;
    tasks.spawn(async move {
        let mut stream = Box::pin(subscription.async_stream());
        while let Some(item) = stream.next().await {
            let taken = Instant::now();
            let input = match item {
                Ok((message, _)) => convert(message),
                Err(_) => Input::Undecodable(kind),
            };
            backlog.admit().await;
            if tx.send(Work::Input(kind, input, taken)).is_err() {
                break;
            }
        }
    });
    Ok(())
}
