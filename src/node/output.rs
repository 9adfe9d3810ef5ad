//! The latched outputs (`~/scored_map`, `~/pruned_map`, `~/markers`, `~/candidate_map`): one
//! thread that sends
//! each publication in bounded parts, paced, from a fresh writer.
//!
//! Why this shape (measured against rclpy over Fast DDS, see `launch_notes/README.md`):
//! - rustdds cuts a large sample into 256-byte fragments and sends them unpaced; a Fast DDS
//!   reader with default socket buffers drops most and repairs slowly (a 1.1 MB sample took
//!   6 s). So no message is larger than `output_part_bytes`, and parts go out at most
//!   `output_rate_bytes_per_s`.
//! - A late joiner is served from the writer's history by rustdds' repair rounds, which send
//!   one bounded batch (or one fragmented sample) per round: paced as well.
//! - DDS history counts samples, not maps, and a rustdds transient-local writer keeps
//!   unacknowledged samples past its KEEP_LAST depth while it has no reader, so a late joiner
//!   would receive every older map too. A publication therefore gets a fresh writer whose
//!   KEEP_LAST depth is exactly its part count whenever the current writer has no matched
//!   reader (its old samples would linger) or a different part count; a writer with readers
//!   and the same part count is reused (its readers acknowledge, and KEEP_LAST drops the
//!   older parts). Reusing matters: ros2-client never takes a dropped writer out of the node's
//!   graph information, which grows by one GID per replaced writer.
//! - Bursts (many prune_map calls) coalesce: only the newest waiting publication is sent.

use super::qos::latched;
use crate::msgs::map_scorer_msgs::{LandmarkMap, ScoredMap};
use crate::msgs::visualization_msgs::MarkerArray;
use crate::msgs::RosMessage;
use ros2_client::{dds::rustdds::Topic, Node, Publisher};
use serde::Serialize;
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

/// One complete publication of the latched outputs.
pub struct Publication {
    pub scored: Vec<ScoredMap>,
    pub pruned: Vec<LandmarkMap>,
    pub markers: Vec<MarkerArray>,
    pub candidates: Vec<ScoredMap>,
}

enum Job {
    Publish(Publication),
    /// Answered once everything asked before it has been written.
    Flush(mpsc::Sender<Flushed>),
}

/// What a flush reports: the size of the latest publication, in bytes (what a reader that
/// is still catching up has to fetch: sizes the wait at shutdown).
pub struct Flushed {
    /// Bytes of the latest publication.
    pub bytes: u64,
}

/// The four output topics, created once (topics may be reused by many writers), with their
/// fully qualified ROS names.
pub struct OutputTopics {
    pub scored: (Topic, String),
    pub pruned: (Topic, String),
    pub markers: (Topic, String),
    pub candidates: (Topic, String),
}

/// Hands publications to the output thread.
#[derive(Clone)]
pub struct OutputSender {
    tx: mpsc::Sender<Job>,
}

impl OutputSender {
    /// Queues a publication; a newer one queued before this is sent replaces it.
    pub fn publish(&self, publication: Publication) {
        let _ = self.tx.send(Job::Publish(publication));
    }

    /// Waits until everything queued so far has been written (at most `timeout`).
    pub fn flush(&self, timeout: Duration) -> Option<Flushed> {
        let (tx, rx) = mpsc::channel();
        self.tx.send(Job::Flush(tx)).ok()?;
        rx.recv_timeout(timeout).ok()
    }
}

/// Starts the output thread. It ends when every [`OutputSender`] is dropped.
pub fn spawn(
    node: Arc<Mutex<Node>>,
    topics: OutputTopics,
    rate_bytes_per_s: u64,
) -> std::io::Result<(OutputSender, std::thread::JoinHandle<()>)> {
    // Writers from the start, so that the outputs are in the ROS graph before the first map.
    let (scored, pruned, markers, candidates) = {
        let mut n = node
            .lock()
            .map_err(|_| std::io::Error::other("node lock poisoned"))?;
        let e = |e: ros2_client::CreateError| std::io::Error::other(format!("{e:?}"));
        let scored = n.create_publisher::<ScoredMap>(&topics.scored.0, Some(latched(1)));
        let pruned = n.create_publisher::<LandmarkMap>(&topics.pruned.0, Some(latched(1)));
        let markers = n.create_publisher::<MarkerArray>(&topics.markers.0, Some(latched(1)));
        let candidates = n.create_publisher::<ScoredMap>(&topics.candidates.0, Some(latched(1)));
        (
            scored.map_err(e)?,
            pruned.map_err(e)?,
            markers.map_err(e)?,
            candidates.map_err(e)?,
        )
    };
    let (tx, rx) = mpsc::channel();
    let handle = std::thread::Builder::new()
        .name("map_scorer-output".into())
        .spawn(move || {
            Writers {
                node,
                topics,
                pacer: Pacer::new(rate_bytes_per_s),
                scored: Some((scored, 1)),
                pruned: Some((pruned, 1)),
                markers: Some((markers, 1)),
                candidates: Some((candidates, 1)),
                latest_bytes: 0,
            }
            .run(rx)
        })?;
    Ok((OutputSender { tx }, handle))
}

/// Token bucket in bytes: after `sent` bytes since `start`, the next write waits until
/// `start + sent / rate`. Bursts up to one part go out at once.
struct Pacer {
    rate: u64,
    start: Instant,
    sent: u64,
}

impl Pacer {
    fn new(rate: u64) -> Self {
        Pacer {
            rate,
            start: Instant::now(),
            sent: 0,
        }
    }

    fn restart(&mut self) {
        self.start = Instant::now();
        self.sent = 0;
    }

    fn before_write(&mut self, bytes: u64) {
        if self.rate > 0 {
            let due = self.start + Duration::from_secs_f64(self.sent as f64 / self.rate as f64);
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        self.sent += bytes;
    }
}

struct Writers {
    node: Arc<Mutex<Node>>,
    topics: OutputTopics,
    pacer: Pacer,
    scored: Option<(Publisher<ScoredMap>, usize)>,
    pruned: Option<(Publisher<LandmarkMap>, usize)>,
    markers: Option<(Publisher<MarkerArray>, usize)>,
    candidates: Option<(Publisher<ScoredMap>, usize)>,
    latest_bytes: u64,
}

impl Writers {
    fn run(mut self, rx: mpsc::Receiver<Job>) {
        while let Ok(first) = rx.recv() {
            // Take everything waiting: the newest publication wins, flushes wait for it.
            let mut newest = None;
            let mut flushes = Vec::new();
            for job in std::iter::once(first).chain(rx.try_iter()) {
                match job {
                    Job::Publish(p) => newest = Some(p),
                    Job::Flush(reply) => flushes.push(reply),
                }
            }
            if let Some(publication) = newest {
                self.send(publication);
            }
            for reply in flushes {
                let _ = reply.send(Flushed {
                    bytes: self.latest_bytes,
                });
            }
        }
        // Dropped in order: writers before the node that made them.
        self.scored = None;
        self.pruned = None;
        self.markers = None;
        self.candidates = None;
    }

    fn send(&mut self, publication: Publication) {
        self.pacer.restart();
        let node = Arc::clone(&self.node);
        let Ok(mut node) = node.lock() else { return };
        self.latest_bytes = replace_and_write(
            &mut node,
            &self.topics.scored,
            &mut self.scored,
            publication.scored,
            &mut self.pacer,
        );
        self.latest_bytes += replace_and_write(
            &mut node,
            &self.topics.pruned,
            &mut self.pruned,
            publication.pruned,
            &mut self.pacer,
        );
        self.latest_bytes += replace_and_write(
            &mut node,
            &self.topics.markers,
            &mut self.markers,
            publication.markers,
            &mut self.pacer,
        );
        self.latest_bytes += replace_and_write(
            &mut node,
            &self.topics.candidates,
            &mut self.candidates,
            publication.candidates,
            &mut self.pacer,
        );
    }
}

/// Writes `parts` paced, from a writer whose history holds exactly that many (a fresh one
/// unless the current one has readers and that depth); returns the bytes written.
fn replace_and_write<M: RosMessage + Serialize + Clone + 'static>(
    node: &mut Node,
    topic: &(Topic, String),
    writer: &mut Option<(Publisher<M>, usize)>,
    parts: Vec<M>,
    pacer: &mut Pacer,
) -> u64 {
    // Readers discovered on the topic (ros2-client's per-writer count logs an error for a
    // writer no reader has matched yet).
    let reuse = writer
        .as_ref()
        .is_some_and(|(_, depth)| *depth == parts.len() && node.subscription_count(&topic.1) > 0);
    if !reuse {
        *writer = None;
        match node.create_publisher::<M>(&topic.0, Some(latched(parts.len()))) {
            Ok(p) => *writer = Some((p, parts.len())),
            Err(e) => {
                tracing::error!("creating the publisher of {}: {e:?}", topic.1);
                return 0;
            }
        }
    }
    let Some((publisher, _)) = writer.as_ref() else {
        return 0;
    };
    let mut bytes = 0;
    for part in parts {
        let size = part.to_cdr().len() as u64;
        pacer.before_write(size);
        if let Err(e) = publisher.publish(part) {
            tracing::warn!("publishing on {}: {e:?}", topic.1);
        }
        bytes += size;
    }
    bytes
}
