//! Candidates: the new landmarks a map may grow by, found in the detections no landmark took.
//!
//! A session records what its sensors saw that no landmark explained ([`Sightings`]: every
//! frame of raw detections, with the vehicle pose and the sensor, and the detections left
//! over, all in the map frame and quantised so that a stored session reads back bit for
//! bit). Candidates are *derived* from those records, never stored apart: folding the
//! sessions in session order (the store's: first stamp, then source, then vehicle) gives the
//! same candidates, ids and evidence whatever order the sessions came in, so a live node, a
//! replay and a `state merge` of several vehicles' states agree bit for bit, as they do for
//! landmarks.
//!
//! The fold, per session:
//!
//! 1. Clustering. Each left-over detection, in frame order, joins the nearest candidate of
//!    its class within `candidate_radius_m`, else founds one. A candidate's position is the
//!    mean of its detections. A grid of `candidate_radius_m` cells finds the nearest in
//!    O(1) per detection on average.
//! 2. Evidence, for every candidate founded by then (a candidate collects evidence from its
//!    first detection on, as a landmark does from the prior map's first drive): the frames
//!    of the session that had its position inside their sensor's footprint or detected it
//!    (in reach) and, of those, the frames that detected it; and the accumulator the paper's
//!    predictors read, built as a session builds a landmark's from its matches: n_F the
//!    detections, theta_dfn and mR_fn the bearing bins and ranges of the vehicle from the
//!    candidate at each detecting frame, theta s_max_fn the bins of the frames that had it
//!    in a footprint (joined between consecutive frames, as consecutive trail points join),
//!    the driven distance between detecting frames at most `observe_gap_s` apart. The
//!    frames stand where a landmark's session has the trail (a frame is a scan; the trail
//!    is a point every `trail_spacing_m`): what is recorded is a frame's pose, so the
//!    possible spanned angle of a candidate is sampled at the frame rate.
//!
//! Ids are taken from the range `[2^52, 2^53)`, which a prior map's own landmarks may not use
//! (a map that came back from map_scorer holds the candidates it added there, which are then
//! landmarks: a candidate whose id the landmark table holds is no longer a candidate): the
//! founding detection's session (its first stamp and vehicle, not its source: a node and a
//! replay of its recording name their sources apart but found the same candidates) and index,
//! hashed (FNV-1a), give the id, the next free one on a collision. They fit a double exactly, so JSON tools
//! read them back. A candidate's id does not depend on the sessions after its founding, so
//! restarts and replays keep it; a merge of states that both founded a candidate for one
//! object keeps the one founded first in session order (the later state's detections join
//! it, as they would in one replay of every bag).
//!
//! Proposal ([`CandidateParams`]): detected in at least `candidate_min_sessions` sessions, a
//! persistence of at least `candidate_min_persistence` (the landmarks' persistence model on
//! its evidence) and a detection rate (frames that detected it over frames that had it in
//! reach since its first detection, or over its latest `candidate_min_sessions` sessions when
//! each detected it: see [`Candidate::detection_rate`]) of at least
//! `candidate_min_detection_rate`. A standing landmark
//! within `candidate_radius_m` does not bar it (see `CandidateRow::shadowed_by`).

use super::accumulator::LandmarkAccumulator;
use super::bins::{bearing, bearing_bin, distance, quantise_range, BinEdges};
use super::events::{LandmarkClass, Stamp};
use super::sensor::{Footprint, SensorGeometry};
use super::session::SessionKey;
use super::spatial::IntMap;
use serde::{Deserialize, Serialize};

/// The first candidate id: candidates take ids in `[CANDIDATE_ID_BASE, 2 * CANDIDATE_ID_BASE)`.
pub const CANDIDATE_ID_BASE: u64 = 1 << 52;

/// Positions are recorded in 2^-10 m (about 1 mm), as the bins' ranges are.
pub const POSITION_QUANTA_PER_M: f64 = 1024.0;

/// Headings are recorded in 2^-20 of a turn (about 6e-6 rad).
pub const YAW_QUANTA_PER_TURN: u32 = 1 << 20;

/// Whether `id` lies in the candidates' range.
pub fn is_candidate_id(id: u64) -> bool {
    (CANDIDATE_ID_BASE..2 * CANDIDATE_ID_BASE).contains(&id)
}

/// A map-frame coordinate as a count of quanta (saturating far outside any map).
pub fn quantise_position(v: f64) -> i64 {
    (v * POSITION_QUANTA_PER_M).round() as i64
}

/// The coordinate `q` quanta make (exact: a power-of-two divisor).
pub fn position_of(q: i64) -> f64 {
    q as f64 / POSITION_QUANTA_PER_M
}

/// A heading (radians) as its quanta of a turn, in `[0, YAW_QUANTA_PER_TURN)`.
pub fn quantise_yaw(yaw: f64) -> u32 {
    let turns = (yaw / std::f64::consts::TAU).rem_euclid(1.0);
    ((turns * YAW_QUANTA_PER_TURN as f64).round() as u32) % YAW_QUANTA_PER_TURN
}

/// The heading `q` quanta make, radians.
pub fn yaw_of(q: u32) -> f64 {
    q as f64 / YAW_QUANTA_PER_TURN as f64 * std::f64::consts::TAU
}

/// A frame of raw detections: where the vehicle was and which sensor took it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SightingFrame {
    /// The frame's stamp.
    pub stamp: Stamp,
    /// The vehicle's position, quanta of [`POSITION_QUANTA_PER_M`].
    pub x: i64,
    /// See `x`.
    pub y: i64,
    /// The vehicle's heading, quanta of [`YAW_QUANTA_PER_TURN`].
    pub yaw: u32,
    /// The sensor (an index into `CoreParams::sensors`; 0 without sensors).
    pub sensor: u16,
}

/// A detection no landmark took, in the map frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Sighting {
    /// Its frame's index in [`Sightings::frames`].
    pub frame: u32,
    /// What the detector took it for.
    pub class: LandmarkClass,
    /// Position, quanta of [`POSITION_QUANTA_PER_M`].
    pub x: i64,
    /// See `x`.
    pub y: i64,
}

/// What a session's sensors saw that no landmark explained: the raw material of candidates.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Sightings {
    /// Each sensor's mount in the vehicle frame (x m, y m, yaw rad) as the session first
    /// placed a frame of it, by sensor index (unused entries zero).
    pub mounts: Vec<[f64; 3]>,
    /// The frames of raw detections, in commit order (stamps increasing).
    pub frames: Vec<SightingFrame>,
    /// The detections no landmark took, in frame order.
    pub detections: Vec<Sighting>,
}

impl Sightings {
    /// Nothing recorded.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Records a frame of `sensor` mounted at `mount` with the vehicle at (x, y, yaw);
    /// returns its index. Frames come in stamp order.
    pub fn push_frame(
        &mut self,
        stamp: Stamp,
        vehicle: [f64; 3],
        sensor: u16,
        mount: [f64; 3],
    ) -> u32 {
        let s = sensor as usize;
        if self.mounts.len() <= s {
            self.mounts.resize(s + 1, [f64::NAN; 3]);
            self.mounts[s] = mount;
        } else if self.mounts[s][0].is_nan() {
            self.mounts[s] = mount;
        }
        self.frames.push(SightingFrame {
            stamp,
            x: quantise_position(vehicle[0]),
            y: quantise_position(vehicle[1]),
            yaw: quantise_yaw(vehicle[2]),
            sensor,
        });
        (self.frames.len() - 1) as u32
    }

    /// Records a detection of `frame` no landmark took, at map-frame `position`.
    pub fn push_detection(&mut self, frame: u32, class: LandmarkClass, position: [f64; 2]) {
        self.detections.push(Sighting {
            frame,
            class,
            x: quantise_position(position[0]),
            y: quantise_position(position[1]),
        });
    }

    /// Mounts never placed are recorded as zeros (NaN would not compare equal to itself
    /// after a store round trip).
    pub fn seal(&mut self) {
        for m in &mut self.mounts {
            if m[0].is_nan() {
                *m = [0.0; 3];
            }
        }
    }
}

/// When a candidate is proposed (the doc beside [`CandidateParams::default`] says why these
/// defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CandidateParams {
    /// A detection within this of a candidate joins it, metres.
    pub radius_m: f64,
    /// Sessions that detected it.
    pub min_sessions: u32,
    /// Its persistence.
    pub min_persistence: f64,
    /// Frames that detected it over frames that had it in reach.
    pub min_detection_rate: f64,
}

impl Default for CandidateParams {
    /// 0.5 m: twice the spread of a detector's positions around an object (0.1 m each axis,
    /// plus the pose's), and under the 0.6 m two poles stand apart at the least in the
    /// simulated campus. 3 sessions: a week's parked car or a person waiting is seen in
    /// one, at most two, of the weeks; a pole put up is seen in every one after. 0.9: the
    /// persistence default that judges a landmark vanished is 0.5; a candidate must be
    /// surely there. 0.3: a permanent object in view is detected in most frames (the
    /// simulated detector: 0.7-0.95 a frame), a spot people return to now and then in far
    /// fewer of the frames that had it in view.
    fn default() -> Self {
        CandidateParams {
            radius_m: 0.5,
            min_sessions: 3,
            min_persistence: 0.9,
            min_detection_rate: 0.3,
        }
    }
}

/// One session's evidence about a candidate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct CandidateEvidence {
    /// The session's start.
    pub start: Stamp,
    /// Frames that had it inside their footprint, or detected it.
    pub in_reach: u32,
    /// Of those, the frames that detected it.
    pub detected: u32,
}

/// A candidate landmark.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Candidate {
    /// Its id, in the candidates' range.
    pub id: u64,
    /// The class of its detections.
    pub class: LandmarkClass,
    /// The mean of its detections, metres.
    pub position: [f64; 2],
    /// Its detections (all sessions).
    pub detections: u64,
    /// Sum of its detections' positions (the mean's numerator).
    #[serde(skip)]
    sum: [f64; 2],
    /// The session it was founded in (its key).
    pub founded: SessionKey,
    /// Per session from its founding on that had it in reach: the evidence.
    pub evidence: Vec<CandidateEvidence>,
    /// What the sessions saw of it, merged (the predictors' input).
    pub accumulator: LandmarkAccumulator,
    /// Forgotten: detected in fewer than `candidate_min_sessions` sessions and missed by
    /// the last [`FORGET_AFTER_MISSED_SESSIONS`] that had it in reach. It then takes no
    /// detection and no evidence (a detection there founds a new candidate): clutter, a
    /// parked car or a person would otherwise be tracked for ever.
    pub forgotten: bool,
}

/// Sessions in a row that had a candidate in reach and did not detect it, after which a
/// candidate detected in fewer than `candidate_min_sessions` sessions is forgotten.
pub const FORGET_AFTER_MISSED_SESSIONS: usize = 3;

impl Candidate {
    /// Sessions that detected it.
    pub fn sessions_detected(&self) -> u32 {
        self.evidence.iter().filter(|e| e.detected > 0).count() as u32
    }

    /// Frames that detected it over frames that had it in reach, over every session since
    /// its first detection; or, when each of its latest `min_sessions` sessions detected it,
    /// over those. NaN with none in reach.
    ///
    /// Why the latest sessions: a pole put up beside a landmark founds no candidate of its
    /// own but joins the one that landmark's missed detections founded weeks before (at
    /// 0.02-0.1 a session, as such candidates are), and over every session its rate stays
    /// under any useful threshold (0.26 on the demo's seed 3 with the camera); once up, it
    /// is detected in every session, at its own rate. A spot a car or a person comes back
    /// to now and then has sessions without a detection among its latest and is judged on
    /// its whole history: over the sessions from its third-latest detection instead, a
    /// parked-car spot detected in 4 of 7 weeks was proposed (camera, seed 7); over a fixed
    /// window of the latest 6 sessions, a re-erected pole waited 4-5 sessions (seed 1).
    pub fn detection_rate(&self, min_sessions: u32) -> f64 {
        let (mut reach, mut hit) = (0u64, 0u64);
        let run = self
            .evidence
            .iter()
            .rev()
            .take_while(|e| e.detected > 0)
            .count();
        let latest = min_sessions.max(1) as usize;
        let from = if run >= latest {
            self.evidence.len() - latest
        } else {
            0
        };
        for e in &self.evidence[from..] {
            reach += e.in_reach as u64;
            hit += e.detected as u64;
        }
        if reach == 0 {
            f64::NAN
        } else {
            hit as f64 / reach as f64
        }
    }
}

/// How a session's frames are judged: the footprint of each sensor, the bins, the gap.
#[derive(Debug, Clone)]
pub struct FoldGeometry {
    /// Each configured sensor's model (empty: one 360-degree sensor at the origin reaching
    /// `radius`).
    pub sensors: Vec<crate::core::sensor::SensorModel>,
    /// The trajectory radius (without sensors).
    pub radius: f64,
    /// Bearing bins around the circle.
    pub bins: usize,
    /// `observe_gap_s` in ns.
    pub observe_gap: Stamp,
    /// The edges of the `bins` bins.
    pub edges: BinEdges,
}

impl FoldGeometry {
    fn geometry(&self, sensor: u16, mounts: &[[f64; 3]]) -> SensorGeometry {
        match self.sensors.get(sensor as usize) {
            Some(model) => {
                let m = mounts.get(sensor as usize).copied().unwrap_or([0.0; 3]);
                model.mounted_at(m[0], m[1], m[2])
            }
            None => SensorGeometry {
                mount: [0.0; 2],
                mount_yaw: 0.0,
                range: self.radius,
                min_range: 0.0,
                half_fov: std::f64::consts::PI,
                full_circle: true,
            },
        }
    }
}

/// Every candidate of the sessions folded so far, with the grid that finds them.
#[derive(Debug, Clone, Default)]
pub struct CandidateSet {
    candidates: Vec<Candidate>,
    /// By (class code, cell): candidate indices, for the nearest-candidate search.
    cells: IntMap<(u8, i64, i64), Vec<u32>>,
    /// Ids taken (for the collision probe).
    ids: IntMap<u64, u32>,
    /// The key of the last session folded.
    last: Option<SessionKey>,
}

impl CandidateSet {
    /// The candidates, in founding order.
    pub fn all(&self) -> &[Candidate] {
        &self.candidates
    }

    /// The candidate of id `id`.
    pub fn find(&self, id: u64) -> Option<&Candidate> {
        self.ids.get(&id).map(|&i| &self.candidates[i as usize])
    }

    /// The key of the last session folded.
    pub fn last_session(&self) -> Option<&SessionKey> {
        self.last.as_ref()
    }

    fn cell(p: [f64; 2], radius: f64) -> (i64, i64) {
        (
            (p[0] / radius).floor() as i64,
            (p[1] / radius).floor() as i64,
        )
    }

    /// The nearest candidate of `class` within `radius` of `p` (ties: the first founded).
    fn nearest(&self, class: LandmarkClass, p: [f64; 2], radius: f64) -> Option<u32> {
        let (cx, cy) = Self::cell(p, radius);
        let mut best: Option<(f64, u32)> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                let Some(members) = self.cells.get(&(class.code(), cx + dx, cy + dy)) else {
                    continue;
                };
                for &i in members {
                    let q = self.candidates[i as usize].position;
                    let d = distance(q[0] - p[0], q[1] - p[1]);
                    if d <= radius && best.is_none_or(|(bd, bi)| d < bd || (d == bd && i < bi)) {
                        best = Some((d, i));
                    }
                }
            }
        }
        best.map(|(_, i)| i)
    }

    fn unlink(&mut self, i: u32, radius: f64) {
        let c = &self.candidates[i as usize];
        let (x, y) = Self::cell(c.position, radius);
        if let Some(members) = self.cells.get_mut(&(c.class.code(), x, y)) {
            members.retain(|&m| m != i);
        }
    }

    fn link(&mut self, i: u32, radius: f64) {
        let c = &self.candidates[i as usize];
        let (x, y) = Self::cell(c.position, radius);
        self.cells
            .entry((c.class.code(), x, y))
            .or_default()
            .push(i);
    }

    /// The id of the candidate founded by detection `index` of session `key`: of its first
    /// stamp and vehicle, so that the node and a replay of its recording (whose sources are
    /// named apart) give one candidate one id.
    fn id_for(&self, key: &SessionKey, index: usize) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |bytes: &[u8]| {
            for &b in bytes {
                h ^= b as u64;
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        let vehicle = key.1.split_once('\0').map_or("", |(_, vehicle)| vehicle);
        eat(&key.0.to_le_bytes());
        eat(vehicle.as_bytes());
        eat(&[0xff]);
        eat(&(index as u64).to_le_bytes());
        let mut id = CANDIDATE_ID_BASE + (h % CANDIDATE_ID_BASE);
        while self.ids.contains_key(&id) {
            id = CANDIDATE_ID_BASE + ((id - CANDIDATE_ID_BASE + 1) % CANDIDATE_ID_BASE);
        }
        id
    }

    /// Folds the next session in session order (see the module doc). A session whose key
    /// is not after the last one folded is the caller's to refold from the start.
    pub fn fold(
        &mut self,
        key: &SessionKey,
        s: &Sightings,
        params: &CandidateParams,
        g: &FoldGeometry,
    ) {
        debug_assert!(self.last.as_ref().is_none_or(|last| last < key));
        self.last = Some(key.clone());
        let start = key.0;
        if s.frames.is_empty() {
            return;
        }
        let radius = params.radius_m;
        // 1. Clustering: (candidate, frame) of every detection, in order.
        let mut joined: Vec<(u32, u32)> = Vec::with_capacity(s.detections.len());
        for (k, d) in s.detections.iter().enumerate() {
            if d.frame as usize >= s.frames.len() {
                continue;
            }
            let p = [position_of(d.x), position_of(d.y)];
            let i = match self.nearest(d.class, p, radius) {
                Some(i) => {
                    self.unlink(i, radius);
                    let c = &mut self.candidates[i as usize];
                    c.sum = [c.sum[0] + p[0], c.sum[1] + p[1]];
                    c.detections += 1;
                    let n = c.detections as f64;
                    c.position = [c.sum[0] / n, c.sum[1] / n];
                    i
                }
                None => {
                    let id = self.id_for(key, k);
                    let i = self.candidates.len() as u32;
                    self.candidates.push(Candidate {
                        id,
                        class: d.class,
                        position: p,
                        detections: 1,
                        sum: p,
                        founded: key.clone(),
                        evidence: Vec::new(),
                        accumulator: LandmarkAccumulator::default(),
                        forgotten: false,
                    });
                    self.ids.insert(id, i);
                    i
                }
            };
            self.link(i, radius);
            joined.push((i, d.frame));
        }
        joined.sort_unstable();
        // 2. Evidence. The frames by coarse cell, and their path length.
        let reach = frames_reach(g, &s.mounts);
        // Cells of half the reach, searched two either way: a square of 5 by 5 half-reaches
        // around a candidate holds every frame within reach of it (with half the frames to
        // reject of a 3 by 3 search over cells of the reach).
        let frame_cell = reach / 2.0;
        let mut path = Vec::with_capacity(s.frames.len());
        let mut along = 0.0;
        let mut prev: Option<[f64; 2]> = None;
        let mut frame_cells: IntMap<(i64, i64), Vec<u32>> = IntMap::default();
        for (f, frame) in s.frames.iter().enumerate() {
            let here = [position_of(frame.x), position_of(frame.y)];
            if let Some(p) = prev {
                along += distance(here[0] - p[0], here[1] - p[1]);
            }
            prev = Some(here);
            path.push(along);
            frame_cells
                .entry(Self::cell(here, frame_cell))
                .or_default()
                .push(f as u32);
        }
        let geometries: Vec<SensorGeometry> = (0..s.mounts.len().max(1))
            .map(|k| g.geometry(k as u16, &s.mounts))
            .collect();
        // Each frame's footprint, once.
        let footprints: Vec<Footprint> = s
            .frames
            .iter()
            .map(|frame| {
                geometries
                    .get(frame.sensor as usize)
                    .copied()
                    .unwrap_or_else(|| g.geometry(frame.sensor, &s.mounts))
                    .at(
                        position_of(frame.x),
                        position_of(frame.y),
                        yaw_of(frame.yaw),
                    )
            })
            .collect();
        let reach_sq = reach * reach;
        let mut near: Vec<u32> = Vec::new();
        let mut detected_at = joined.iter().peekable();
        for i in 0..self.candidates.len() as u32 {
            if self.candidates[i as usize].forgotten {
                continue;
            }
            let p = self.candidates[i as usize].position;
            // This candidate's detecting frames (with their detection counts).
            let mut hits: Vec<(u32, u32)> = Vec::new();
            while let Some(&&(c, f)) = detected_at.peek() {
                if c != i {
                    break;
                }
                match hits.last_mut() {
                    Some((lf, n)) if *lf == f => *n += 1,
                    _ => hits.push((f, 1)),
                }
                detected_at.next();
            }
            near.clear();
            let (cx, cy) = Self::cell(p, frame_cell);
            for dx in -2..=2 {
                for dy in -2..=2 {
                    if let Some(members) = frame_cells.get(&(cx + dx, cy + dy)) {
                        near.extend_from_slice(members);
                    }
                }
            }
            if near.is_empty() && hits.is_empty() {
                continue;
            }
            near.extend(hits.iter().map(|&(f, _)| f));
            near.sort_unstable();
            near.dedup();
            let mut acc = LandmarkAccumulator::default();
            let (mut in_reach, mut detected) = (0u32, 0u32);
            let mut last_exposed: Option<(u32, u16)> = None;
            let mut last_detection: Option<(Stamp, f64)> = None;
            let mut hit_iter = hits.iter().peekable();
            let mut last_bin: Option<u16> = None;
            for &f in &near {
                let frame = &s.frames[f as usize];
                let v = [position_of(frame.x), position_of(frame.y)];
                let (dx, dy) = (p[0] - v[0], p[1] - v[1]);
                let count = match hit_iter.peek() {
                    Some(&&(hf, n)) if hf == f => {
                        hit_iter.next();
                        n
                    }
                    _ => 0,
                };
                let inside =
                    dx * dx + dy * dy <= reach_sq && footprints[f as usize].contains_squared(p);
                if !inside && count == 0 {
                    continue;
                }
                in_reach += 1;
                // The bearing moves a bin or so between a candidate's frames: stepping from
                // the last bin finds it without atan2 where provably the same.
                let bin = last_bin
                    .and_then(|k| g.edges.near(k, v[0] - p[0], v[1] - p[1]))
                    .unwrap_or_else(|| bearing_bin(bearing(p[0], p[1], v[0], v[1]), g.bins));
                last_bin = Some(bin);
                if inside {
                    let from = match last_exposed {
                        Some((k, b)) if k + 1 == f => b,
                        _ => bin,
                    };
                    acc.possible.mark_span(from, bin, g.bins);
                    last_exposed = Some((f, bin));
                }
                if count > 0 {
                    detected += 1;
                    acc.detections += count as u64;
                    let range = quantise_range(distance(v[0] - p[0], v[1] - p[1]));
                    acc.detected.record(bin, range);
                    let s_here = path[f as usize];
                    if let Some((when, s_then)) = last_detection {
                        if frame.stamp - when <= g.observe_gap {
                            acc.distance_observed_um +=
                                ((s_here - s_then).max(0.0) * 1e6).round() as u64;
                        }
                    }
                    last_detection = Some((frame.stamp, s_here));
                }
            }
            if in_reach == 0 {
                continue;
            }
            acc.sessions_observed = (detected > 0) as u32;
            acc.sessions_exposed = 1;
            let c = &mut self.candidates[i as usize];
            c.accumulator.merge(&acc);
            c.evidence.push(CandidateEvidence {
                start,
                in_reach,
                detected,
            });
            let missed = c.evidence.len() >= FORGET_AFTER_MISSED_SESSIONS
                && c.evidence[c.evidence.len() - FORGET_AFTER_MISSED_SESSIONS..]
                    .iter()
                    .all(|e| e.detected == 0);
            if missed && c.sessions_detected() < params.min_sessions {
                c.forgotten = true;
                self.unlink(i, radius);
            }
        }
    }
}

/// The farthest from the vehicle any frame's footprint reaches (the coarse cell's side).
fn frames_reach(g: &FoldGeometry, mounts: &[[f64; 3]]) -> f64 {
    if g.sensors.is_empty() {
        return g.radius.max(1.0);
    }
    (0..g.sensors.len())
        .map(|k| g.geometry(k as u16, mounts).reach())
        .fold(1.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::events::LandmarkClass::{Corner, Pole};
    use crate::core::{Core, CoreParams, DataQuality, SessionCounts, SessionId, SessionRecord};

    const SECOND: Stamp = 1_000_000_000;

    fn geometry() -> FoldGeometry {
        FoldGeometry {
            sensors: Vec::new(),
            radius: 30.0,
            bins: 360,
            observe_gap: 2 * SECOND,
            edges: BinEdges::new(360),
        }
    }

    /// A drive east along y = 0 from x = 0 to 40, a frame every 0.5 m, that detects each
    /// `(class, x, y)` object from every frame within 20 m of it, with a deterministic
    /// jitter of up to `jitter` metres.
    fn sightings(start: Stamp, objects: &[(LandmarkClass, f64, f64)], jitter: f64) -> Sightings {
        let mut s = Sightings::default();
        for k in 0..=80 {
            let x = k as f64 * 0.5;
            let f = s.push_frame(start + k * SECOND / 10, [x, 0.0, 0.0], 0, [0.0; 3]);
            for (n, &(class, ox, oy)) in objects.iter().enumerate() {
                if (ox - x).hypot(oy) <= 20.0 {
                    let a = (k as f64 * 1.7 + n as f64 * 0.3).sin() * jitter;
                    let b = (k as f64 * 2.3 + n as f64 * 0.7).cos() * jitter;
                    s.push_detection(f, class, [ox + a, oy + b]);
                }
            }
        }
        s.seal();
        s
    }

    fn key(week: i64, source: &str) -> SessionKey {
        (week * 7 * 86_400 * SECOND, source.to_string())
    }

    fn fold_all(sessions: &[(SessionKey, Sightings)]) -> CandidateSet {
        let mut set = CandidateSet::default();
        for (k, s) in sessions {
            set.fold(k, s, &CandidateParams::default(), &geometry());
        }
        set
    }

    #[test]
    fn two_objects_apart_stay_two_one_object_stays_one_and_classes_stay_apart() {
        // Expected: poles 0.6 m apart (above the 0.5 m radius, with 0.1 m jitter) are two
        // candidates; a corner at the same place as one of them is a third; each holds
        // every detection of its object (33 frames within 20 m at 0.5 m steps, and more).
        let objects = [(Pole, 20.0, 5.0), (Pole, 20.6, 5.0), (Corner, 20.0, 5.0)];
        let s = sightings(0, &objects, 0.1);
        let set = fold_all(&[(key(0, "a"), s.clone())]);
        assert_eq!(set.all().len(), 3, "{:?}", set.all());
        let total: u64 = set.all().iter().map(|c| c.detections).sum();
        assert_eq!(total, s.detections.len() as u64);
        for &(class, x, y) in &objects {
            // Founding order follows the first frame in range, not the list: find each.
            let c = set
                .all()
                .iter()
                .filter(|c| c.class == class)
                .min_by(|a, b| {
                    let da = (a.position[0] - x).hypot(a.position[1] - y);
                    let db = (b.position[0] - x).hypot(b.position[1] - y);
                    da.total_cmp(&db)
                })
                .unwrap();
            assert!(c.detections >= 70, "{c:?}");
            assert!((c.position[0] - x).abs() < 0.05 && (c.position[1] - y).abs() < 0.05);
            assert!(is_candidate_id(c.id));
            assert_eq!(c.evidence.len(), 1);
            assert_eq!(c.evidence[0].detected as u64, c.detections);
            assert!(c.evidence[0].in_reach >= c.evidence[0].detected);
        }
    }

    #[test]
    fn ids_and_evidence_do_not_depend_on_the_order_sessions_come_in() {
        // Expected: two vehicles each see the same new pole in two weeks; folded in session
        // order, one candidate holds all four sessions, and a core given the records in
        // any order (the merge of the two vehicles' states) holds the same candidate, id
        // and evidence bit for bit.
        let pole = [(Pole, 25.0, -4.0)];
        let records: Vec<SessionRecord> = [
            (1, "a", 0.05),
            (1, "b", 0.08),
            (2, "a", 0.02),
            (3, "b", 0.1),
        ]
        .into_iter()
        .map(|(week, vehicle, jitter)| {
            let (start, name) = key(week, "drive");
            SessionRecord {
                id: SessionId::new(name, start, vehicle),
                last_stamp: start + 8 * SECOND,
                distance_m: 40.0,
                counts: SessionCounts::default(),
                quality: DataQuality::default(),
                trail: vec![[0.0, 0.0], [40.0, 0.0]],
                landmarks: Vec::new(),
                evidence: Vec::new(),
                sightings: sightings(start, &pole, jitter),
            }
        })
        .collect();
        let restore = |order: &[usize]| {
            let rs: Vec<SessionRecord> = order.iter().map(|&i| records[i].clone()).collect();
            Core::restore(CoreParams::default(), Vec::new(), &rs)
                .unwrap()
                .0
        };
        let mut in_order = restore(&[0, 1, 2, 3]);
        assert_eq!(
            in_order.candidates().len(),
            1,
            "{:?}",
            in_order.candidates()
        );
        assert_eq!(in_order.candidates()[0].evidence.len(), 4);
        assert_eq!(in_order.candidates()[0].sessions_detected(), 4);
        for order in [[3, 2, 1, 0], [1, 3, 0, 2], [2, 0, 3, 1]] {
            assert_eq!(restore(&order).candidates(), in_order.candidates());
        }
        // The same sessions taken one by one as a live core completes them, out of order.
        let mut live = Core::new(CoreParams::default()).unwrap();
        for i in [2, 0, 3, 1] {
            live.take_computed_session(crate::core::CoreOutput::SessionCompleted(
                records[i].clone(),
            ));
        }
        assert_eq!(live.candidates(), in_order.candidates());
        // Vehicle a's state alone founds the candidate under the id the merge keeps (its
        // session comes first in session order).
        let mut a_only = restore(&[0, 2]);
        assert_eq!(a_only.candidates()[0].id, in_order.candidates()[0].id);
    }

    #[test]
    fn a_candidate_missed_three_sessions_after_one_detection_is_forgotten() {
        // Expected: a pedestrian seen in week 1 only; weeks 2-4 drive past without a
        // detection: forgotten after week 4; a detection there in week 5 founds a new one.
        let person = [(Pole, 15.0, 6.0)];
        let mut sessions = vec![(key(1, "w1"), sightings(key(1, "").0, &person, 0.05))];
        for week in 2..=4 {
            sessions.push((key(week, "w"), sightings(key(week, "").0, &[], 0.0)));
        }
        let set = fold_all(&sessions);
        assert_eq!(set.all().len(), 1);
        assert!(set.all()[0].forgotten);
        assert_eq!(set.all()[0].evidence.len(), 4);
        sessions.push((key(5, "w5"), sightings(key(5, "").0, &person, 0.05)));
        let set = fold_all(&sessions);
        assert_eq!(set.all().len(), 2);
        assert!(!set.all()[1].forgotten);
        assert_ne!(set.all()[0].id, set.all()[1].id);
    }

    #[test]
    fn the_detection_rate_is_the_latest_sessions_when_each_detected_it() {
        // Expected: (in reach, detected) per session. A landmark's missed detections for
        // six sessions, then a pole detected in the three latest: those three's rate (90
        // of 150). Two only: the whole history's. A spot detected now and then: the whole
        // history's. Nothing in reach: NaN.
        let with = |evidence: &[(u32, u32)]| Candidate {
            id: CANDIDATE_ID_BASE,
            class: Pole,
            position: [0.0; 2],
            detections: 0,
            sum: [0.0; 2],
            founded: key(0, "a"),
            evidence: evidence
                .iter()
                .enumerate()
                .map(|(k, &(in_reach, detected))| CandidateEvidence {
                    start: k as Stamp,
                    in_reach,
                    detected,
                })
                .collect(),
            accumulator: LandmarkAccumulator::default(),
            forgotten: false,
        };
        let missed = [(50, 2), (50, 0), (50, 2), (50, 0), (50, 2), (50, 0)];
        let pole = [missed.as_slice(), &[(50, 30); 3]].concat();
        assert_eq!(with(&pole).detection_rate(3), 90.0 / 150.0);
        let short = [missed.as_slice(), &[(50, 30); 2]].concat();
        assert_eq!(with(&short).detection_rate(3), 66.0 / 400.0);
        let gaps = [(50, 0), (50, 2), (50, 0), (50, 30), (50, 30)];
        assert_eq!(with(&gaps).detection_rate(3), 62.0 / 250.0);
        let spot = [
            (80, 32),
            (39, 0),
            (91, 0),
            (41, 24),
            (72, 37),
            (45, 0),
            (86, 42),
        ];
        assert_eq!(with(&spot).detection_rate(3), 135.0 / 454.0);
        assert!(with(&[]).detection_rate(3).is_nan());
    }

    #[test]
    fn quantised_values_read_back_exactly() {
        for v in [0.0, 1.0 / 1024.0, -123.456, 98_765.432_1] {
            let q = quantise_position(v);
            assert_eq!(quantise_position(position_of(q)), q);
        }
        for yaw in [0.0, -3.0, 2.5, 7.0] {
            let q = quantise_yaw(yaw);
            assert!(q < YAW_QUANTA_PER_TURN);
            assert_eq!(quantise_yaw(yaw_of(q)), q);
        }
    }
}
