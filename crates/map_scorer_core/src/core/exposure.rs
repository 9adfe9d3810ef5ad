//! [`ExposureHistory`]: per landmark, whether it was matched in its recent exposing sessions,
//! for the coverage floor's rule that a landmark can cover only if it was matched in at least
//! one of the last R sessions that exposed it (a parked car that left covers nothing).
//!
//! Session order is the store's: first stamp, then source, then vehicle. Completion order can differ (an
//! older bag replayed into a state after newer ones), and a restored core merges the stored
//! sessions in the store's order, so the history must not depend on the order sessions are
//! added in, or a restart could change the selection. A shift register of matched bits
//! would; this keeps instead, per landmark, the newest session that matched it and the
//! sessions after that one that exposed it without matching (its misses). "Matched in one of
//! the last R exposing sessions" is exactly "fewer than R misses after the newest match", and
//! both parts update exactly whatever order the sessions come in:
//! - a miss older than the newest match changes nothing; a newer one joins the misses;
//! - a match older than the newest match changes nothing; a newer one becomes the newest
//!   match, and only the misses newer than it remain.
//!
//! Both parts, as sets of sessions, are the same whatever the order (a miss dropped for
//! being past the 64 newest is older than 64 kept ones, which only a match newer than all of
//! them could remove). Only the handles sessions are numbered by follow the order they came
//! in; [`ExposureHistory::in_session_order`] renumbers them in session order, which makes
//! the history equal, field for field, to one built in session order (a restore from the
//! store's snapshot plus newer sessions does, so that it is the full restore's bit for bit).
//!
//! Only the 64 newest misses are kept (R is at most [`MAX_RECENT`]): a dropped miss is older
//! than every kept one, so whenever it would still count, 64 kept ones count already.
//! Memory: a healthy landmark holds no miss; one that keeps being missed holds up to 64 u32
//! session handles.

use super::events::Stamp;
use super::session::SessionRecord;

/// The most recent sessions the rule can look back over.
pub const MAX_RECENT: u32 = 64;

/// The handle of "no session" in [`ExposureHistory::parts`] (never matched).
pub const NEVER: u32 = u32::MAX;
const NONE: u32 = NEVER;

pub use super::session::SessionKey;

/// Per handle, its rank among `sessions` in session order; None when the handles already
/// are in session order (the usual case: sessions come in order). Keys are distinct (one
/// session each).
pub(super) fn session_order_ranks(sessions: &[SessionKey]) -> Option<Vec<u32>> {
    fn key(k: &SessionKey) -> (Stamp, &str) {
        (k.0, k.1.as_str())
    }
    if sessions.windows(2).all(|w| key(&w[0]) < key(&w[1])) {
        return None;
    }
    let mut order: Vec<u32> = (0..sessions.len() as u32).collect();
    order.sort_by(|&a, &b| key(&sessions[a as usize]).cmp(&key(&sessions[b as usize])));
    let mut rank = vec![0u32; sessions.len()];
    for (r, &h) in order.iter().enumerate() {
        rank[h as usize] = r as u32;
    }
    Some(rank)
}

/// `sessions` permuted so that handle `h` moves to `rank[h]`.
pub(super) fn reorder_sessions(sessions: &mut Vec<SessionKey>, rank: &[u32]) {
    let mut sorted = vec![(0, String::new()); sessions.len()];
    for (h, key) in std::mem::take(sessions).into_iter().enumerate() {
        sorted[rank[h] as usize] = key;
    }
    *sessions = sorted;
}

/// Per landmark (by table index): its newest matching session and its misses after it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExposureHistory {
    /// The sessions added, by handle (the order they were added in); compared by key.
    sessions: Vec<SessionKey>,
    /// Per landmark, the handle of the newest session that matched it (NONE: never).
    last_match: Vec<u32>,
    /// Per landmark, the handles of the sessions newer than `last_match` that exposed it
    /// without matching, newest first, at most MAX_RECENT.
    misses: Vec<Vec<u32>>,
}

impl ExposureHistory {
    /// An empty history.
    pub fn new() -> ExposureHistory {
        ExposureHistory::default()
    }

    /// Sessions added.
    pub fn session_count(&self) -> usize {
        self.sessions.len()
    }

    /// What the store's snapshot keeps: the sessions by handle, per landmark the handle of
    /// its newest match ([`NEVER`]: none) and the handles of its misses since, newest first.
    pub fn parts(&self) -> (&[SessionKey], &[u32], &[Vec<u32>]) {
        (&self.sessions, &self.last_match, &self.misses)
    }

    /// The inverse of [`ExposureHistory::parts`], checked: every handle names a session,
    /// keys are distinct, each list of misses holds at most [`MAX_RECENT`], newest first,
    /// all newer than the landmark's newest match.
    pub fn from_parts(
        sessions: Vec<SessionKey>,
        last_match: Vec<u32>,
        misses: Vec<Vec<u32>>,
    ) -> Result<ExposureHistory, &'static str> {
        let n = sessions.len() as u32;
        let key = |h: u32| (sessions[h as usize].0, sessions[h as usize].1.as_str());
        let mut keys: Vec<_> = (0..n).map(key).collect();
        keys.sort_unstable();
        if keys.windows(2).any(|w| w[0] == w[1]) {
            return Err("a session repeated in the exposure history");
        }
        if last_match.len() != misses.len() {
            return Err("exposure history: matches and misses of unequal length");
        }
        for (&last, list) in last_match.iter().zip(&misses) {
            if (last != NEVER && last >= n)
                || list.len() > MAX_RECENT as usize
                || list.iter().any(|&m| m >= n)
                || list.windows(2).any(|w| key(w[0]) <= key(w[1]))
                || (last != NEVER && list.last().is_some_and(|&m| key(m) <= key(last)))
            {
                return Err("an exposure history entry out of place");
            }
        }
        Ok(ExposureHistory {
            sessions,
            last_match,
            misses,
        })
    }

    /// Renumbers the sessions in session order (see the module doc): the same history,
    /// equal to one built in that order.
    pub fn in_session_order(&mut self) {
        let Some(rank) = session_order_ranks(&self.sessions) else {
            return;
        };
        reorder_sessions(&mut self.sessions, &rank);
        for last in &mut self.last_match {
            if *last != NONE {
                *last = rank[*last as usize];
            }
        }
        for list in &mut self.misses {
            // Newest first stays newest first: ranks follow the keys.
            for m in list {
                *m = rank[*m as usize];
            }
        }
    }

    /// Adds one session, by its key, with its exposures: (landmark index,
    /// matched). The caller adds each session once (the core refuses duplicates first); an
    /// index repeated within a session counts as matched if any of its entries is.
    pub fn add_session(
        &mut self,
        key: SessionKey,
        exposures: impl IntoIterator<Item = (u32, bool)>,
    ) {
        let handle = self.sessions.len() as u32;
        self.sessions.push(key);
        let sessions = &self.sessions;
        // a newer than b, in session order.
        let newer = |a: u32, b: u32| {
            let (ka, kb) = (&sessions[a as usize], &sessions[b as usize]);
            (ka.0, ka.1.as_str()) > (kb.0, kb.1.as_str())
        };
        for (index, matched) in exposures {
            let i = index as usize;
            if i >= self.last_match.len() {
                self.last_match.resize(i + 1, NONE);
                self.misses.resize(i + 1, Vec::new());
            }
            let last = self.last_match[i];
            let misses = &mut self.misses[i];
            if matched {
                if last == NONE || newer(handle, last) {
                    self.last_match[i] = handle;
                    misses.retain(|&m| newer(m, handle));
                }
            } else if last == NONE || newer(handle, last) {
                let at = misses.partition_point(|&m| newer(m, handle));
                // A repeated index of this session whose miss is already recorded.
                if misses.get(at) != Some(&handle) {
                    misses.insert(at, handle);
                    misses.truncate(MAX_RECENT as usize);
                }
            }
        }
    }

    /// Adds a completed session's record: an entry that was exposed (or matched) is an
    /// exposure, matched when it matched at least once; `index` maps an id to its table
    /// index (entries whose id it does not know are left out, as the totals leave them).
    pub fn add_record(&mut self, record: &SessionRecord, index: impl Fn(u64) -> Option<u32>) {
        let exposures = record.landmarks.iter().filter_map(|(id, acc)| {
            let matched = acc.sessions_observed > 0 || acc.detections > 0;
            let exposed = matched || acc.sessions_exposed > 0;
            exposed.then(|| index(*id)).flatten().map(|i| (i, matched))
        });
        self.add_session(record.id.key(), exposures);
    }

    /// Per landmark index `0..landmarks`: matched in at least one of its last
    /// `recent_sessions` exposing sessions (clamped to 1..=64; 0 answers false everywhere).
    /// A landmark never matched (never exposed included) has no evidence it is there: false.
    pub fn recently_matched(&self, recent_sessions: u32, landmarks: usize) -> Vec<bool> {
        let recent = recent_sessions.min(MAX_RECENT) as usize;
        (0..landmarks)
            .map(|i| {
                self.last_match.get(i).is_some_and(|&l| l != NONE) && self.misses[i].len() < recent
            })
            .collect()
    }

    /// The misses after the newest match of landmark `index` (at most 64), None when it was
    /// never matched.
    pub fn misses_since_match(&self, index: usize) -> Option<usize> {
        match self.last_match.get(index) {
            Some(&l) if l != NONE => Some(self.misses[index].len()),
            _ => None,
        }
    }

    /// Bytes held, struct and heap.
    pub fn bytes(&self) -> usize {
        std::mem::size_of::<Self>()
            + self
                .sessions
                .iter()
                .map(|s| std::mem::size_of_val(s) + s.1.capacity())
                .sum::<usize>()
            + self.last_match.capacity() * 4
            + self.misses.capacity() * std::mem::size_of::<Vec<u32>>()
            + self.misses.iter().map(|m| m.capacity() * 4).sum::<usize>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One landmark's sessions: (first stamp, matched).
    fn history(sessions: &[(Stamp, bool)]) -> ExposureHistory {
        let mut h = ExposureHistory::new();
        for &(stamp, matched) in sessions {
            h.add_session((stamp, "s".into()), [(0, matched)]);
        }
        h
    }

    #[test]
    fn matched_then_missed_three_times() {
        let h = history(&[(1, true), (2, false), (3, false), (4, false)]);
        assert_eq!(h.recently_matched(3, 1), vec![false]);
        assert_eq!(h.recently_matched(4, 1), vec![true]);
        assert_eq!(h.misses_since_match(0), Some(3));
        // Unexposed rows, and R = 0.
        assert_eq!(h.recently_matched(4, 3), vec![true, false, false]);
        assert_eq!(h.recently_matched(0, 1), vec![false]);
    }

    #[test]
    fn never_matched_is_false() {
        let h = history(&[(1, false), (2, false)]);
        assert_eq!(h.recently_matched(64, 1), vec![false]);
        assert_eq!(h.misses_since_match(0), None);
    }

    #[test]
    fn any_order_gives_the_same_history() {
        // Landmark 0's pattern over 80 sessions, landmark 1 matched only in session 5.
        let pattern: Vec<(Stamp, bool)> = (0..80).map(|k| (k * 10, k % 7 == 3)).collect();
        let build = |order: &[usize]| {
            let mut h = ExposureHistory::new();
            for &k in order {
                let (stamp, matched) = pattern[k];
                let other = (k == 5, k % 2 == 0);
                let mut exposures = vec![(0, matched)];
                if other.0 || other.1 {
                    exposures.push((1, other.0));
                }
                h.add_session((stamp, "bag".into()), exposures);
            }
            (0..=64)
                .map(|r| h.recently_matched(r, 2))
                .collect::<Vec<_>>()
        };
        let in_order: Vec<usize> = (0..80).collect();
        let want = build(&in_order);
        let mut rng = crate::rng::Rng::new(11);
        for _ in 0..20 {
            let mut order = in_order.clone();
            for i in (1..order.len()).rev() {
                order.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
            }
            assert_eq!(build(&order), want);
        }
        // Landmark 0: the newest match is session 73, then 6 misses (74..=79).
        assert!(!want[6][0] && want[7][0]);
        // Landmark 1: matched in session 5, then exposed by the 37 even sessions after it.
        assert!(!want[37][1] && want[38][1]);
    }

    #[test]
    fn only_64_misses_are_kept_and_that_is_enough() {
        let mut sessions: Vec<(Stamp, bool)> = (1..=100).map(|k| (k, false)).collect();
        sessions.push((0, true));
        let h = history(&sessions);
        assert_eq!(h.misses_since_match(0), Some(64));
        assert_eq!(h.recently_matched(64, 1), vec![false]);
        // A match arriving late, just after the miss at 40 ("z" sorts after "s"): the 60
        // misses 41..=100 remain.
        let mut h = h;
        h.add_session((40, "z".into()), [(0, true)]);
        assert_eq!(h.misses_since_match(0), Some(60));
        assert_eq!(h.recently_matched(61, 1), vec![true]);
    }

    #[test]
    fn renumbered_in_session_order_equals_built_in_order_and_parts_round_trip() {
        let pattern: Vec<(Stamp, bool)> = (0..90).map(|k| (k * 10, k % 9 == 2)).collect();
        let build = |order: &[usize]| {
            let mut h = ExposureHistory::new();
            for &k in order {
                let (stamp, matched) = pattern[k];
                h.add_session((stamp, "bag".into()), [(0, matched), (2, k % 2 == 0)]);
            }
            h
        };
        let in_order = build(&(0..90).collect::<Vec<_>>());
        let mut shuffled = build(&(0..90).rev().collect::<Vec<_>>());
        assert_ne!(shuffled, in_order, "handles follow the order of adding");
        shuffled.in_session_order();
        assert_eq!(shuffled, in_order);
        let (s, l, m) = in_order.parts();
        let back = ExposureHistory::from_parts(s.to_vec(), l.to_vec(), m.to_vec()).unwrap();
        assert_eq!(back, in_order);
        let mut bad = m.to_vec();
        bad[1] = vec![0, 0];
        assert!(ExposureHistory::from_parts(s.to_vec(), l.to_vec(), bad).is_err());
        assert!(ExposureHistory::from_parts(s.to_vec(), vec![999; l.len()], m.to_vec()).is_err());
    }

    #[test]
    fn sources_break_stamp_ties() {
        let mut h = ExposureHistory::new();
        h.add_session((5, "b".into()), [(0, false)]);
        h.add_session((5, "a".into()), [(0, true)]);
        // (5, "b") is newer than (5, "a"): one miss after the match.
        assert_eq!(h.misses_since_match(0), Some(1));
    }

    /// Through the core: landmark 7 matched in the first drive past it, then passed three
    /// times unmatched; the same history and trail cells from the live core and from its
    /// records restored in any order.
    #[test]
    fn the_core_keeps_the_same_history_live_and_restored() {
        use crate::core::{Core, CoreParams, LandmarkClass, PriorLandmark};
        let params = CoreParams::default();
        let map = [
            PriorLandmark {
                id: 7,
                class: LandmarkClass::Pole,
                position: [10.0, 0.0, 0.0],
            },
            PriorLandmark {
                id: 9,
                class: LandmarkClass::Pole,
                position: [500.0, 0.0, 0.0],
            },
        ];
        let mut core = Core::new(params.clone()).unwrap();
        core.handle_prior_map(&map);
        let mut records = Vec::new();
        for session in 0..4i64 {
            let matched: &[u64] = if session == 0 { &[7] } else { &[] };
            let y = -5.0 - session as f64 * 0.3;
            records.extend(crate::core::test_drives::drive_past(
                &mut core, session, y, matched,
            ));
        }
        assert_eq!(records.len(), 4);
        // Landmark 9 was never near: no evidence it is there.
        assert_eq!(core.recently_matched(3), vec![false, false]);
        assert_eq!(core.recently_matched(4), vec![true, false]);
        assert!(!core.trail_cells().is_empty());
        let all = |c: &Core| (0..=64).map(|r| c.recently_matched(r)).collect::<Vec<_>>();
        for order in [[0, 1, 2, 3], [3, 1, 0, 2], [2, 3, 1, 0]] {
            let stored: Vec<SessionRecord> = order.iter().map(|&k| records[k].clone()).collect();
            let (restored, skipped) =
                Core::restore(params.clone(), core.landmarks().to_vec(), &stored).unwrap();
            assert_eq!(skipped, 0);
            assert_eq!(restored.trail_cells(), core.trail_cells());
            assert_eq!(all(&restored), all(&core));
        }
        // A duplicate is not counted twice.
        let mut twice = records.clone();
        twice.push(records[3].clone());
        let (restored, _) = Core::restore(params, core.landmarks().to_vec(), &twice).unwrap();
        assert_eq!(all(&restored), all(&core));
        assert_eq!(restored.trail_cells(), core.trail_cells());
    }
}
