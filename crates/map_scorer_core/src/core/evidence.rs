//! [`EvidenceHistory`]: per landmark, its persistence evidence session by session (scans in
//! reach, scans matched), in session order, for the persistence posterior
//! ([`crate::persistence`]).
//!
//! Session order is the store's (first stamp, then source, then vehicle), not the order sessions are
//! added in: an older bag replayed after newer ones, or a restore that reads the sessions in
//! another order, must give the same posterior bit for bit. Each landmark's list is kept
//! sorted by that key as entries come (an insertion at the right place; sessions usually
//! come in order, so it is an append), so an estimate walks it once: O(sessions with
//! evidence) per landmark. The lists hold the same entries in the same order whatever order
//! the sessions came in; only the handles that number the sessions follow it, and
//! [`EvidenceHistory::in_session_order`] renumbers them in session order (so that a restore
//! from the store's snapshot plus newer sessions equals the full restore field for field). Memory: 12 bytes per landmark and session with evidence.

use super::events::Stamp;
use super::exposure::{reorder_sessions, session_order_ranks, SessionKey};
use super::session::SessionRecord;
use crate::persistence::{persistence, Persistence, PersistenceParams, SessionEvidence};

/// (session key (first stamp, key name), scans in reach, scans matched).
type KeyedCounts<'a> = ((Stamp, &'a str), u32, u32);

/// One landmark's evidence: (session handle, scans in reach, scans matched), in session order.
pub type LandmarkEvidence = Vec<(u32, u32, u32)>;

/// The evidence of every completed session, by landmark (table index).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EvidenceHistory {
    /// The sessions added, by handle, by key.
    sessions: Vec<SessionKey>,
    /// Per landmark: (session handle, scans in reach, scans matched), in session order.
    per_landmark: Vec<LandmarkEvidence>,
}

/// The running session's evidence, for live estimates.
#[derive(Debug, Clone, Copy)]
pub struct RunningEvidence<'a> {
    /// Its first pose stamp.
    pub first_stamp: Stamp,
    /// Its key's name ([`super::session::SessionKey`]).
    pub name: &'a str,
    /// (landmark index, scans in reach, scans matched).
    pub entries: &'a [(usize, u32, u32)],
}

impl EvidenceHistory {
    /// Adds a completed session (each once: the core refuses duplicates first); entries of
    /// ids the table does not hold (`index_of` None) are skipped.
    pub fn add_record(&mut self, record: &SessionRecord, index_of: impl Fn(u64) -> Option<u32>) {
        let handle = self.sessions.len() as u32;
        self.sessions.push(record.id.key());
        let sessions = &self.sessions;
        let key_of = |h: u32| {
            let (stamp, source) = &sessions[h as usize];
            (*stamp, source.as_str())
        };
        let new_key = key_of(handle);
        for &(id, in_reach, matched) in &record.evidence {
            let Some(i) = index_of(id) else { continue };
            let i = i as usize;
            if i >= self.per_landmark.len() {
                self.per_landmark.resize(i + 1, Vec::new());
            }
            let list = &mut self.per_landmark[i];
            let at = list.partition_point(|&(h, _, _)| key_of(h) < new_key);
            list.insert(at, (handle, in_reach, matched));
        }
    }

    /// Sessions added.
    pub fn session_count(&self) -> usize {
        self.sessions.len()
    }

    /// What the store's snapshot keeps: the sessions by handle and, per landmark, its
    /// (session handle, scans in reach, scans matched) in session order.
    pub fn parts(&self) -> (&[SessionKey], &[LandmarkEvidence]) {
        (&self.sessions, &self.per_landmark)
    }

    /// The inverse of [`EvidenceHistory::parts`], checked: every handle names a session and
    /// each landmark's list is in strict session order.
    pub fn from_parts(
        sessions: Vec<SessionKey>,
        per_landmark: Vec<LandmarkEvidence>,
    ) -> Result<EvidenceHistory, &'static str> {
        let n = sessions.len() as u32;
        let key = |h: u32| (sessions[h as usize].0, sessions[h as usize].1.as_str());
        for list in &per_landmark {
            if list.iter().any(|&(h, _, _)| h >= n)
                || list.windows(2).any(|w| key(w[0].0) >= key(w[1].0))
            {
                return Err("an evidence history entry out of place");
            }
        }
        Ok(EvidenceHistory {
            sessions,
            per_landmark,
        })
    }

    /// Renumbers the sessions in session order (see the module doc).
    pub fn in_session_order(&mut self) {
        let Some(rank) = session_order_ranks(&self.sessions) else {
            return;
        };
        reorder_sessions(&mut self.sessions, &rank);
        for list in &mut self.per_landmark {
            for entry in list {
                entry.0 = rank[entry.0 as usize];
            }
        }
    }

    /// The persistence estimate of every landmark (`landmark_count` of them, by table
    /// index): the completed sessions' evidence and the open sessions' (`running`, for live
    /// estimates; empty at a refit). The origin is the first session's start, the time of
    /// the estimate the latest one's.
    pub fn estimates(
        &self,
        landmark_count: usize,
        running: &[RunningEvidence],
        params: &PersistenceParams,
    ) -> Vec<Persistence> {
        let starts = self
            .sessions
            .iter()
            .map(|(stamp, _)| *stamp)
            .chain(running.iter().map(|r| r.first_stamp));
        let (Some(origin), Some(now)) = (starts.clone().min(), starts.max()) else {
            return vec![Persistence::NONE; landmark_count];
        };
        // The open sessions' entries by landmark: (session key, in reach, matched).
        let mut open: Vec<Vec<KeyedCounts>> = vec![Vec::new(); landmark_count];
        for r in running {
            for &(i, in_reach, matched) in r.entries {
                if i < landmark_count {
                    open[i].push(((r.first_stamp, r.name), in_reach, matched));
                }
            }
        }
        let open = &open;
        // Landmarks are independent: large maps are estimated on every core, in contiguous
        // chunks joined in order (the same bits as one thread).
        let estimate_range = |range: std::ops::Range<usize>| -> Vec<Persistence> {
            let mut keyed: Vec<((Stamp, &str), SessionEvidence)> = Vec::new();
            let mut evidence: Vec<SessionEvidence> = Vec::new();
            range
                .map(|i| {
                    self.gather(i, &open[i], &mut keyed, &mut evidence);
                    persistence(&evidence, origin, now, params)
                })
                .collect()
        };
        let threads = std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .min(landmark_count / PARALLEL_MIN_LANDMARKS)
            .max(1);
        if threads == 1 {
            return estimate_range(0..landmark_count);
        }
        let chunk = landmark_count.div_ceil(threads);
        std::thread::scope(|scope| {
            let handles: Vec<_> = (0..threads)
                .map(|t| {
                    let range =
                        (t * chunk).min(landmark_count)..((t + 1) * chunk).min(landmark_count);
                    scope.spawn(move || estimate_range(range))
                })
                .collect();
            handles
                .into_iter()
                .flat_map(|h| h.join().expect("an estimate thread panicked"))
                .collect()
        })
    }

    /// Landmark `i`'s evidence in session order into `evidence`, the open sessions' entries
    /// (`open`) put in their places.
    fn gather<'a>(
        &'a self,
        i: usize,
        open: &[KeyedCounts<'a>],
        keyed: &mut Vec<((Stamp, &'a str), SessionEvidence)>,
        evidence: &mut Vec<SessionEvidence>,
    ) {
        let stored = self.per_landmark.get(i).map_or(&[][..], |l| l.as_slice());
        let as_evidence = |start: Stamp, in_reach: u32, matched: u32| SessionEvidence {
            start,
            in_reach,
            matched,
        };
        evidence.clear();
        if open.is_empty() {
            // Already in session order.
            evidence.extend(
                stored
                    .iter()
                    .map(|&(h, n, k)| as_evidence(self.sessions[h as usize].0, n, k)),
            );
            return;
        }
        keyed.clear();
        keyed.extend(stored.iter().map(|&(h, n, k)| {
            let (stamp, source) = &self.sessions[h as usize];
            ((*stamp, source.as_str()), as_evidence(*stamp, n, k))
        }));
        keyed.extend(
            open.iter()
                .map(|&(key, n, k)| (key, as_evidence(key.0, n, k))),
        );
        keyed.sort_by(|x, y| x.0.cmp(&y.0));
        evidence.extend(keyed.iter().map(|(_, e)| *e));
    }
}

/// Below this many landmarks per thread the estimate runs on one (threads cost more than
/// they save).
const PARALLEL_MIN_LANDMARKS: usize = 20_000;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::session::{DataQuality, SessionCounts, SessionId};

    const WEEK: i64 = 7 * 86_400_000_000_000;

    fn record(source: &str, week: i64, evidence: Vec<(u64, u32, u32)>) -> SessionRecord {
        SessionRecord {
            id: SessionId::new(source, week * WEEK, ""),
            last_stamp: week * WEEK + 1,
            distance_m: 0.0,
            counts: SessionCounts::default(),
            quality: DataQuality::default(),
            trail: Vec::new(),
            landmarks: Vec::new(),
            evidence,
            sightings: Default::default(),
        }
    }

    fn records() -> Vec<SessionRecord> {
        (0..8)
            .map(|w| {
                // Landmark 10 matched until week 4, then not; 11 always; 12 never in reach.
                let gone = if w < 4 { 40 } else { 1 };
                record(&format!("week_{w}"), w, vec![(10, 100, gone), (11, 50, 20)])
            })
            .collect()
    }

    fn index_of(id: u64) -> Option<u32> {
        (10..13).contains(&id).then(|| (id - 10) as u32)
    }

    /// [`records`] added in order, and in reverse.
    fn forward_and_backward() -> (EvidenceHistory, EvidenceHistory) {
        let mut forward = EvidenceHistory::default();
        for r in records() {
            forward.add_record(&r, index_of);
        }
        let mut backward = EvidenceHistory::default();
        for r in records().iter().rev() {
            backward.add_record(r, index_of);
        }
        (forward, backward)
    }

    #[test]
    fn any_order_of_sessions_gives_the_same_bits() {
        let params = PersistenceParams::default();
        let (forward, backward) = forward_and_backward();
        let (a, b) = (
            forward.estimates(3, &[], &params),
            backward.estimates(3, &[], &params),
        );
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.probability.to_bits(), y.probability.to_bits());
            assert_eq!(x.sessions_since_observed, y.sessions_since_observed);
        }
        assert!(a[0].probability < 0.5, "{:?}", a[0]);
        assert!(a[1].probability > 0.99, "{:?}", a[1]);
        assert!(a[2].probability.is_nan());
        assert_eq!(a[0].sessions_since_observed, 0, "a wrong match is a match");
    }

    #[test]
    fn the_running_session_counts_as_if_it_had_completed() {
        let params = PersistenceParams::default();
        let all = records();
        let mut history = EvidenceHistory::default();
        for r in &all[..7] {
            history.add_record(r, index_of);
        }
        let last = &all[7];
        let entries: Vec<(usize, u32, u32)> = last
            .evidence
            .iter()
            .map(|&(id, n, k)| ((id - 10) as usize, n, k))
            .collect();
        let live = history.estimates(
            3,
            &[RunningEvidence {
                first_stamp: last.id.first_stamp,
                name: &last.id.source,
                entries: &entries,
            }],
            &params,
        );
        history.add_record(last, index_of);
        let done = history.estimates(3, &[], &params);
        for (x, y) in live.iter().zip(&done) {
            assert_eq!(x.probability.to_bits(), y.probability.to_bits());
        }
        // A running session older than stored ones takes its place in time order.
        let mut later = EvidenceHistory::default();
        for r in &all[1..] {
            later.add_record(r, index_of);
        }
        let first = &all[0];
        let entries: Vec<(usize, u32, u32)> = first
            .evidence
            .iter()
            .map(|&(id, n, k)| ((id - 10) as usize, n, k))
            .collect();
        let live = later.estimates(
            3,
            &[RunningEvidence {
                first_stamp: first.id.first_stamp,
                name: &first.id.source,
                entries: &entries,
            }],
            &params,
        );
        for (x, y) in live.iter().zip(&done) {
            assert_eq!(x.probability.to_bits(), y.probability.to_bits());
        }
    }

    #[test]
    fn renumbered_in_session_order_equals_built_in_order_and_parts_round_trip() {
        let (forward, mut backward) = forward_and_backward();
        assert_ne!(backward, forward);
        backward.in_session_order();
        assert_eq!(backward, forward);
        let (s, l) = forward.parts();
        assert_eq!(
            EvidenceHistory::from_parts(s.to_vec(), l.to_vec()).unwrap(),
            forward
        );
        let mut bad = l.to_vec();
        bad[0].swap(0, 1);
        assert!(EvidenceHistory::from_parts(s.to_vec(), bad).is_err());
    }

    #[test]
    fn unknown_ids_are_skipped_and_no_sessions_mean_no_estimate() {
        let mut history = EvidenceHistory::default();
        assert!(history.estimates(2, &[], &PersistenceParams::default())[0]
            .probability
            .is_nan());
        history.add_record(&record("a", 0, vec![(99, 10, 5)]), index_of);
        let e = history.estimates(3, &[], &PersistenceParams::default());
        assert!(e.iter().all(|p| p.probability.is_nan()));
        assert_eq!(history.session_count(), 1);
    }

    #[test]
    fn a_large_map_estimated_on_several_threads_gives_one_thread_s_bits() {
        let n = 3 * PARALLEL_MIN_LANDMARKS + 7;
        let mut history = EvidenceHistory::default();
        for w in 0..4u32 {
            let evidence = (0..n as u64)
                .filter(|i| !(i + w as u64).is_multiple_of(3))
                .map(|i| (i, 10 + (i % 50) as u32, ((i * 7 + w as u64) % 11) as u32))
                .collect();
            history.add_record(&record(&format!("w{w}"), w as i64, evidence), |id| {
                Some(id as u32)
            });
        }
        let params = PersistenceParams::default();
        let all = history.estimates(n, &[], &params);
        let (mut keyed, mut evidence) = (Vec::new(), Vec::new());
        let origin = 0;
        let now = 3 * WEEK;
        for (i, p) in all.iter().enumerate() {
            history.gather(i, &[], &mut keyed, &mut evidence);
            let one = persistence(&evidence, origin, now, &params);
            assert_eq!(
                p.probability.to_bits(),
                one.probability.to_bits(),
                "landmark {i}"
            );
        }
    }
}
