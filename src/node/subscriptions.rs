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
use super::worker::Work;
use crate::msgs::RosMessage;
use crate::router::{Input, InputKind};
use anyhow::Result;
use futures::StreamExt;
use ros2_client::{Name, Node, QosProfile};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Instant;
use tokio::sync::Semaphore;

/// The items of one input queued for the worker, bounded (see the module doc).
#[derive(Debug)]
pub struct Backlog {
    /// The input.
    pub kind: InputKind,
    capacity: usize,
    queued: AtomicUsize,
    peak: AtomicUsize,
    permits: Semaphore,
}

impl Backlog {
    /// A backlog holding at most `capacity` items.
    pub fn new(kind: InputKind, capacity: usize) -> Arc<Backlog> {
        Arc::new(Backlog {
            kind,
            capacity,
            queued: AtomicUsize::new(0),
            peak: AtomicUsize::new(0),
            permits: Semaphore::new(capacity),
        })
    }

    /// Waits for room for one more item (back-pressure), then counts it in.
    async fn admit(&self) {
        if let Ok(permit) = self.permits.acquire().await {
            permit.forget();
        }
        let queued = self.queued.fetch_add(1, Ordering::SeqCst) + 1;
        self.peak.fetch_max(queued, Ordering::SeqCst);
    }

    /// The worker took one item: room for another.
    pub fn taken(&self) {
        self.queued.fetch_sub(1, Ordering::SeqCst);
        self.permits.add_permits(1);
    }

    /// Items waiting for the worker now.
    pub fn queued(&self) -> usize {
        self.queued.load(Ordering::SeqCst)
    }

    /// The most items that have waited at once.
    pub fn peak(&self) -> usize {
        self.peak.load(Ordering::SeqCst)
    }

    /// The most items it holds.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// queued / capacity.
    pub fn fill(&self) -> f64 {
        self.queued() as f64 / self.capacity.max(1) as f64
    }
}

/// Subscribes to `topic` with messages of type `M`, converted by `convert`; every sample
/// (or a decode failure) goes to the worker through `backlog`.
pub fn subscribe<M>(
    node: &mut Node,
    tasks: &mut tokio::task::JoinSet<()>,
    topic: &Name,
    qos: &QosProfile,
    backlog: Arc<Backlog>,
    tx: mpsc::Sender<Work>,
    convert: fn(M) -> Input,
) -> Result<()>
where
    M: RosMessage + serde::de::DeserializeOwned + Send + 'static,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test(flavor = "current_thread")]
    async fn a_full_backlog_holds_the_next_item_back_until_the_worker_takes_one() {
        let backlog = Backlog::new(InputKind::Pose, 2);
        backlog.admit().await;
        backlog.admit().await;
        assert_eq!((backlog.queued(), backlog.fill()), (2, 1.0));
        let third = {
            let b = Arc::clone(&backlog);
            tokio::spawn(async move { b.admit().await })
        };
        tokio::task::yield_now().await;
        assert!(!third.is_finished(), "waits: back-pressure, not loss");
        backlog.taken();
        third.await.unwrap();
        assert_eq!((backlog.queued(), backlog.peak()), (2, 2));
    }
}
