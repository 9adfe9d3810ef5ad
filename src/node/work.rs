//! What flows into the worker: the work items, in arrival order on one queue, and the
//! bounded backlog each input's items wait in (see `subscriptions.rs` for why bounded).
//! Its own module so that the worker, the subscriptions and the services each depend on
//! it, and none on another's loop.

use crate::core::Stamp;
use crate::msgs::map_scorer_msgs::{
    PruneMapRequest, PruneMapResponse, SaveMapRequest, SaveMapResponse,
};
use crate::msgs::std_srvs::TriggerResponse;
use crate::params::Params;
use crate::router::{Input, InputKind};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;
use tokio::sync::oneshot;
use tokio::sync::Semaphore;

/// What the worker is asked to do, in arrival order.
pub enum Work {
    /// An input message, with the instant it was taken from DDS.
    Input(InputKind, Input, Instant),
    /// /clock (with use_sim_time).
    Clock(Stamp),
    Prune(PruneMapRequest, oneshot::Sender<PruneMapResponse>),
    SaveMap(SaveMapRequest, oneshot::Sender<SaveMapResponse>),
    EndSession(oneshot::Sender<TriggerResponse>),
    /// Run-time parameters changed (the parameter services accepted them): re-select and
    /// republish.
    Parameters(Box<Params>),
    /// The 1 Hz tick, with the instant it was due.
    Tick(Instant),
    Shutdown(oneshot::Sender<()>),
}

impl Work {
    pub(super) fn kind(&self) -> &'static str {
        match self {
            Work::Input(InputKind::Pose, ..) => "a pose",
            Work::Input(InputKind::Matches, ..) => "a scan",
            Work::Input(InputKind::Detections, ..) => "a scan of detections",
            Work::Input(InputKind::PriorMap, ..) => "a prior map",
            Work::Input(InputKind::LocaliserMap, ..) => "a localiser map",
            Work::Input(InputKind::Tf, ..) => "a transform message",
            Work::Input(InputKind::TfStatic, ..) => "a static transform message",
            Work::Clock(_) => "a clock tick",
            Work::Prune(..) => "prune_map",
            Work::SaveMap(..) => "save_map",
            Work::EndSession(_) => "end_session",
            Work::Tick(_) => "the 1 Hz tick",
            Work::Parameters(_) => "a parameter change",
            Work::Shutdown(_) => "shutdown",
        }
    }
}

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
    pub(super) async fn admit(&self) {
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
