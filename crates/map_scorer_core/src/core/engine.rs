//! [`Core`]: the deterministic state machine every adapter drives.

use super::accumulator::{LandmarkAccumulator, LandmarkPredictors};
use super::active_map::{ActiveMap, ActiveMapStatus, ActiveMapUpdate, Exposure, IdSet, InForce};
use super::bins::BinEdges;
use super::candidates::{CandidateSet, Sightings};
use super::events::{seconds, Pose, PriorLandmark, Scan, Stamp};
use super::evidence::EvidenceHistory;
use super::exposure::ExposureHistory;
use super::landmarks::{LandmarkInfo, LandmarkTable, MapUpdate};
use super::params::AssociationSource;
use super::params::{CoreParams, ParamError};
use super::session::SessionKey;
use super::session::{
    ActiveSession, AssociatedScan, Associating, AssociationTally, DataQuality, Finished,
    SessionCounts, SessionId, SessionRecord, Timing, UnassociatedDetection,
};
use super::trail_cells::TrailCells;
use std::collections::BTreeMap;
use std::collections::{BTreeSet, VecDeque};

mod associations;
mod candidates;
mod clock;
mod merge;
mod selection_inputs;
mod sensors;

use sensors::reach_of;

pub use candidates::CandidateRow;
pub use merge::{MergedParts, MergedView, RestoreError};

/// What the core asks its adapter to do, in the order it happened.
#[derive(Debug, Clone, PartialEq)]
pub enum CoreOutput {
    /// A session completed and was merged into the totals: persist it, then refit.
    SessionCompleted(SessionRecord),
    /// A session ended without being counted.
    SessionDiscarded {
        /// Its source.
        source: String,
        /// Why: no pose, or already completed (the same bag replayed).
        reason: DiscardReason,
        /// What it took in.
        counts: SessionCounts,
        /// Its data quality.
        quality: DataQuality,
    },
}

/// Why a session was not counted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DiscardReason {
    /// No pose was committed.
    NoPose,
    /// A session with this id is already complete.
    Duplicate(SessionId),
}

/// Which sessions a table ([`Core::predictors`], [`Core::persistence`]) is built from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sessions {
    /// The completed sessions only: what a refit fits and selects on.
    Completed,
    /// The completed sessions and the running one's partial accumulators and evidence: the
    /// live table between refits.
    WithRunning,
}

/// The scoring core: prior map, sessions, accumulators and labels. It does no I/O and reads
/// no clock; every input carries its stamp.
///
/// Call order: [`Core::set_source`] before a drive's events; [`Core::handle_prior_map`],
/// [`Core::handle_active_map`], [`Core::handle_pose`] and [`Core::handle_scan`] in any
/// interleaving; [`Core::end_session`] at the end of a drive (a pose gap over
/// `session_gap_s` also ends one); then drain [`Core::poll_output`]. [`Core::predictors`]
/// reads the current table at any time.
///
/// Time, the quinn-proto way: the core reads no clock. An adapter that knows when inputs
/// arrive tells it with [`Core::handle_tick`] (`now` on the adapter's clock: the node's clock,
/// or a bag's log time), before each input and whenever [`Core::poll_timeout`] falls due;
/// a session then also ends when no pose has arrived for `session_gap_s` of that clock. An
/// adapter that never ticks ends sessions by stamp gaps and explicit ends only.
///
/// ```
/// use map_scorer_core::core::{Core, CoreParams, Pose, PriorLandmark, LandmarkClass, Scan, Match, Sessions};
/// let mut core = Core::new(CoreParams::default()).unwrap();
/// core.handle_prior_map(&[PriorLandmark { id: 7, class: LandmarkClass::Pole, position: [10.0, 0.0, 0.0] }]);
/// core.set_source("example");
/// for i in 0..50 {
///     let stamp = i * 100_000_000; // 10 Hz
///     core.handle_pose(Pose { stamp, x: i as f64 * 0.5, y: -5.0, yaw: 0.0, covariance: None });
///     core.handle_scan(Scan { stamp, matches: vec![Match { landmark_id: 7, observed: [0.0; 3] }], sensor: 0, detections: vec![], frame_only: false });
/// }
/// core.end_session();
/// let rows = core.predictors(Sessions::Completed);
/// assert_eq!(rows[0].detections, 50);
/// assert_eq!(rows[0].empirical_probability, 1.0);
/// ```
#[derive(Debug)]
pub struct Core {
    params: CoreParams,
    timing: Timing,
    table: LandmarkTable,
    totals: Vec<LandmarkAccumulator>,
    completed: BTreeSet<SessionId>,
    session_count: u32,
    quality_total: DataQuality,
    /// The coverage floor's inputs, derived from the merged sessions (never stored).
    trail_cells: TrailCells,
    exposure: ExposureHistory,
    /// The persistence evidence, derived from the merged sessions (never stored apart).
    evidence: EvidenceHistory,
    source: String,
    /// The localiser's map in force (the reference map unless told otherwise).
    active: InForce,
    /// Sessions completed while the localiser's map was awaited and none came.
    sessions_without_map: u32,
    session: Option<ActiveSession>,
    /// Scans stamped more than `session_gap_s` past the running session's newest pose: they
    /// belong to the drive after a gap, whose first pose has not come yet (poses and scans
    /// come on different topics, so a scan can overtake the pose that starts its session).
    /// Handed to the session the next pose starts, or to the running one once its poses
    /// catch up; at an explicit end they go to the ending session (and count as no_pose).
    ahead: Vec<Scan>,
    /// A session ended by a forward pose gap whose scans may still be on their way (the
    /// scan stream can lag the pose stream): it takes the scans stamped up to its last pose
    /// plus the gap, and finishes once the scan stream has passed it, the next session
    /// ends, or `session_gap_s` of adapter clock has gone by.
    closing: Option<Closing>,
    /// The adapter's clock (see [`Core::handle_tick`]); None until it first ticks.
    clock: Option<Stamp>,
    /// The clock when the running session's latest pose arrived.
    last_pose_clock: Option<Stamp>,
    outputs: VecDeque<CoreOutput>,
    /// The associations of finished sessions not yet taken ([`Core::take_associations`]).
    associations: VecDeque<AssociatedScan>,
    /// What the association did in the sessions finished so far.
    association_tally: AssociationTally,
    /// The latest finished session's detections that no landmark took.
    last_unassociated: Vec<UnassociatedDetection>,
    /// Every completed session's sightings (those with frames), in session order: the
    /// candidates are folded from them.
    sightings: BTreeMap<SessionKey, Sightings>,
    /// The candidates of `sightings`: folded as sessions complete in session order; after a
    /// restore, a merge or a session out of order, refolded from the start when first read
    /// (a restore that only wants the landmarks, as the demo's week-by-week history makes
    /// one a week, then never pays for the fold).
    candidates: CandidateSet,
    /// Whether `candidates` must be refolded before it is read.
    candidates_stale: bool,
}

#[derive(Debug)]
struct Closing {
    session: ActiveSession,
    /// The adapter clock when it began closing (None when the adapter does not tick).
    since: Option<Stamp>,
}

/// Most scans held for the session after a gap; beyond, they go to the running session.
const MAX_AHEAD_SCANS: usize = 100_000;

impl Core {
    /// A core with no map and no history.
    pub fn new(params: CoreParams) -> Result<Core, ParamError> {
        params.validate()?;
        let sensors: Vec<_> = params.sensors.iter().map(|s| s.geometry()).collect();
        let timing = Timing {
            horizon: seconds(params.late_pose_wait_s),
            tolerance: seconds(params.match_pose_tolerance_s),
            observe_gap: seconds(params.observe_gap_s),
            trail_spacing: params.trail_spacing_m,
            radius: params.trajectory_radius_m,
            bins: params.bin_count(),
            edges: BinEdges::new(params.bin_count()),
            sensor_reach: reach_of(&sensors),
            sensors,
            association: (params.association_source == AssociationSource::Detections)
                .then(|| Associating::new(&params, &LandmarkTable::default(), &InForce::Reference)),
            pair_tolerance: 3.0 * params.detection_range_sd_m,
        };
        Ok(Core {
            params,
            timing,
            table: LandmarkTable::default(),
            totals: Vec::new(),
            completed: BTreeSet::new(),
            session_count: 0,
            quality_total: DataQuality::default(),
            trail_cells: TrailCells::default(),
            exposure: ExposureHistory::new(),
            evidence: EvidenceHistory::default(),
            source: "unnamed".into(),
            active: InForce::Reference,
            sessions_without_map: 0,
            session: None,
            ahead: Vec::new(),
            closing: None,
            clock: None,
            last_pose_clock: None,
            outputs: VecDeque::new(),
            associations: VecDeque::new(),
            association_tally: AssociationTally::default(),
            last_unassociated: Vec::new(),
            sightings: BTreeMap::new(),
            candidates: CandidateSet::default(),
            candidates_stale: false,
        })
    }

    fn neighbour_radius(&self) -> f64 {
        self.params.neighbour_radius_m
    }

    fn cell(&self) -> f64 {
        self.params
            .neighbour_radius_m
            .max(self.params.trajectory_radius_m)
    }

    /// The parameters in force.
    pub fn params(&self) -> &CoreParams {
        &self.params
    }

    /// Names the source of the events that follow (bag file name, node start): part of
    /// the next session's identity.
    pub fn set_source(&mut self, source: impl Into<String>) {
        self.source = source.into();
    }

    /// A (new) prior map. Known ids keep their history; ids left out are kept, marked absent.
    pub fn handle_prior_map(&mut self, map: &[PriorLandmark]) -> MapUpdate {
        self.handle_stamped_prior_map(map, None)
    }

    /// [`Core::handle_prior_map`] of a map with its header stamp (kept per landmark:
    /// [`LandmarkInfo::map_stamp`]).
    pub fn handle_stamped_prior_map(
        &mut self,
        map: &[PriorLandmark],
        stamp: Option<Stamp>,
    ) -> MapUpdate {
        let update = self
            .table
            .apply(map, stamp, self.neighbour_radius(), self.cell());
        self.totals
            .resize(self.table.len(), LandmarkAccumulator::default());
        if let Some(session) = &mut self.session {
            session.grow(self.table.len());
        }
        if let Some(closing) = &mut self.closing {
            closing.session.grow(self.table.len());
        }
        self.rebuild_association();
        update
    }

    /// The association's candidates follow the map in force.
    fn rebuild_association(&mut self) {
        if let Some(a) = &mut self.timing.association {
            a.rebuild(&self.table, &self.active);
        }
    }

    /// The localiser's active map (see [`super::active_map`]): a reference-map landmark
    /// outside every localiser map in force while a session is open gets no exposure from
    /// that session unless the localiser matched it. The map applies to the open sessions
    /// (running, and closing after a pose gap) and to those that start while it is in force;
    /// [`ActiveMap::Reference`] goes back to the reference map, [`ActiveMap::Awaited`] says
    /// the localiser's map comes separately and has not come yet.
    pub fn handle_active_map(&mut self, map: ActiveMap) -> ActiveMapUpdate {
        let mut update = ActiveMapUpdate::default();
        self.active = match map {
            ActiveMap::Reference => InForce::Reference,
            // A map already in force stays: awaiting adds nothing.
            ActiveMap::Awaited if matches!(self.active, InForce::Map(_)) => return update,
            ActiveMap::Awaited => InForce::Awaited,
            ActiveMap::Ids(ids) => {
                let (set, repeated) = IdSet::new(ids);
                update = self.describe(&set, repeated);
                match &self.active {
                    // The same map again (a latched map re-delivered): shared, not copied.
                    InForce::Map(m) if **m == set => InForce::Map(std::sync::Arc::clone(m)),
                    _ => InForce::Map(std::sync::Arc::new(set)),
                }
            }
        };
        let open = self.closing.iter_mut().map(|c| &mut c.session);
        for session in open.chain(self.session.as_mut()) {
            session.exposure.include(&self.active);
        }
        self.rebuild_association();
        update
    }

    /// A localiser map against the reference map.
    fn describe(&self, set: &IdSet, repeated: usize) -> ActiveMapUpdate {
        let mut update = ActiveMapUpdate {
            landmarks: set.len(),
            repeated,
            ..ActiveMapUpdate::default()
        };
        let known = self.table.all();
        let in_map = known
            .iter()
            .filter(|l| l.in_latest_map && set.contains(l.id))
            .count();
        update.left_out = known.iter().filter(|l| l.in_latest_map).count() - in_map;
        for id in set.iter() {
            if self.table.index(id).is_none() {
                update.unknown += 1;
                if update.unknown_examples.len() < 5 {
                    update.unknown_examples.push(id);
                }
            }
        }
        update
    }

    /// The localiser map in force.
    pub fn active_map_status(&self) -> ActiveMapStatus {
        ActiveMapStatus {
            in_force: self.active.name(),
            landmarks: match &self.active {
                InForce::Map(m) => m.len(),
                _ => 0,
            },
            sessions_without_map: self.sessions_without_map,
        }
    }

    /// A vehicle pose. Starts a session if none is running; a stamp gap over
    /// `session_gap_s`, forwards or backwards, ends the running one and starts another.
    pub fn handle_pose(&mut self, pose: Pose) {
        if self.clock.is_some() {
            self.last_pose_clock = self.clock;
        }
        if !(pose.x.is_finite() && pose.y.is_finite() && pose.yaw.is_finite()) {
            let session = self.session_mut();
            session.counts.poses_in += 1;
            session.quality.non_finite += 1;
            return;
        }
        let gap = seconds(self.params.session_gap_s);
        if let Some(w) = self.session.as_ref().and_then(|s| s.watermark()) {
            if pose.stamp > w + gap {
                // The scans that came ahead of this pose are the next session's; the ending
                // session's own scans may still be on their way.
                self.begin_closing();
            } else if pose.stamp < w - gap {
                self.session_mut().quality.time_jump_back += 1;
                self.end_session();
            }
        }
        self.session_mut();
        let (table, timing) = (&self.table, &self.timing);
        if let Some(session) = &mut self.session {
            session.handle_pose(pose, table, timing);
        }
        self.release_ahead();
    }

    /// A pose its adapter dropped because it is in another frame than the map's: counted
    /// (as a pose taken in, and as wrong_frame) by the session it arrived in.
    pub fn handle_wrong_frame_pose(&mut self) {
        let session = self.session_mut();
        session.counts.poses_in += 1;
        session.quality.wrong_frame += 1;
    }

    /// Hands the held scans that the running session's poses have caught up with to it, in
    /// arrival order.
    fn release_ahead(&mut self) {
        if self.ahead.is_empty() {
            return;
        }
        let gap = seconds(self.params.session_gap_s);
        let Some(w) = self.session.as_ref().and_then(|s| s.watermark()) else {
            return;
        };
        let (due, still): (Vec<Scan>, Vec<Scan>) = std::mem::take(&mut self.ahead)
            .into_iter()
            .partition(|s| s.stamp <= w + gap);
        self.ahead = still;
        let (table, timing) = (&self.table, &self.timing);
        if let Some(session) = &mut self.session {
            for scan in due {
                session.handle_scan(scan, table, timing);
            }
        }
    }

    /// Moves the running session into closing at a forward pose gap (finishing one that was
    /// already closing), or finishes it at once when none of its scans can still come.
    fn begin_closing(&mut self) {
        self.finish_closing();
        let Some(session) = self.session.take() else {
            return;
        };
        self.last_pose_clock = None;
        if session.may_take_scans(&self.timing) {
            self.closing = Some(Closing {
                session,
                since: self.clock,
            });
        } else {
            self.finish(session);
        }
    }

    /// Finishes the closing session, if any.
    fn finish_closing(&mut self) {
        if let Some(closing) = self.closing.take() {
            self.finish(closing.session);
        }
    }

    /// Whether a scan stamped `stamp` is the closing session's (stamped up to its last pose
    /// plus the gap). A later scan finishes that session: the scan stream has passed it.
    fn closing_owns(&mut self, stamp: Stamp) -> bool {
        let Some(closing) = &self.closing else {
            return false;
        };
        let gap = seconds(self.params.session_gap_s);
        let ends_at = closing.session.watermark().unwrap_or(Stamp::MIN);
        if stamp <= ends_at.saturating_add(gap) {
            return true;
        }
        self.finish_closing();
        false
    }

    /// The matches of one scan. Matches holding NaN or infinity are dropped and counted.
    pub fn handle_scan(&mut self, mut scan: Scan) {
        if scan.frame_only {
            return self.handle_detection_frame(scan);
        }
        let before = scan.matches.len();
        scan.matches
            .retain(|m| m.observed.iter().all(|v| v.is_finite()));
        let dropped = (before - scan.matches.len()) as u64;
        if self.closing_owns(scan.stamp) {
            let closing = self.closing.as_mut().expect("closing_owns saw it");
            let session = &mut closing.session;
            session.quality.non_finite += dropped;
            session.counts.matches_in += dropped;
            session.handle_scan(scan, &self.table, &self.timing);
            if !session.may_take_scans(&self.timing) {
                self.finish_closing();
            }
            return;
        }
        let gap = seconds(self.params.session_gap_s);
        let session = self.session_mut();
        session.quality.non_finite += dropped;
        session.counts.matches_in += dropped;
        if let Some(w) = session.watermark() {
            if scan.stamp > w + gap && self.ahead.len() < MAX_AHEAD_SCANS {
                self.ahead.push(scan);
                return;
            }
        }
        let (table, timing) = (&self.table, &self.timing);
        if let Some(session) = &mut self.session {
            session.handle_scan(scan, table, timing);
        }
    }

    /// A frame of raw detections beside the localiser's matches (its detections in the
    /// sensor frame, `matches` empty): paired with the scan of its stamp and sensor to find
    /// what the localiser left (see `ActiveSession::handle_frame`). With the core's own
    /// association the scans carry their detections, and no frame comes apart.
    pub fn handle_detection_frame(&mut self, frame: Scan) {
        if self.timing.association.is_some() {
            // The router sends none then; one that comes anyway is counted, not lost unseen.
            self.session_mut().quality.unpaired_frame += 1;
            return;
        }
        if self.closing_owns(frame.stamp) {
            let closing = self.closing.as_mut().expect("closing_owns saw it");
            closing
                .session
                .handle_frame(frame, &self.table, &self.timing);
            return;
        }
        self.session_mut();
        let (table, timing) = (&self.table, &self.timing);
        if let Some(session) = &mut self.session {
            session.handle_frame(frame, table, timing);
        }
    }

    fn session_mut(&mut self) -> &mut ActiveSession {
        let count = self.table.len();
        let (source, vehicle, active) = (&self.source, &self.params.vehicle_id, &self.active);
        self.session.get_or_insert_with(|| {
            ActiveSession::new(
                source.clone(),
                vehicle.clone(),
                count,
                Exposure::starting_under(active),
            )
        })
    }

    /// Whether a session is running (or closing: ended by a pose gap, taking its last scans).
    pub fn in_session(&self) -> bool {
        self.session.is_some() || self.closing.is_some()
    }

    /// The running session's newest pose stamp.
    pub fn session_watermark(&self) -> Option<i64> {
        self.session.as_ref().and_then(|s| s.watermark())
    }

    /// Ends the running session: everything waiting is committed, and the session is merged
    /// into the totals (or discarded when it had no pose or was already completed). The
    /// outcome is queued for [`Core::poll_output`] and returned.
    pub fn end_session(&mut self) -> Option<CoreOutput> {
        let closing = self.closing.take().map(|c| self.finish(c.session));
        let Some(mut session) = self.session.take() else {
            return closing;
        };
        self.last_pose_clock = None;
        // Scans held for a session that never started are this one's (and find no pose).
        for scan in std::mem::take(&mut self.ahead) {
            session.handle_scan(scan, &self.table, &self.timing);
        }
        Some(self.finish(session))
    }

    /// Commits what `session` still holds and merges it into the totals (or discards it);
    /// the outcome is queued and returned.
    fn finish(&mut self, mut session: ActiveSession) -> CoreOutput {
        session.flush(&self.table, &self.timing);
        self.associations.extend(session.associated.drain(..));
        self.association_tally = self.association_tally.plus(session.tally);
        self.last_unassociated = std::mem::take(&mut session.unassociated);
        let session_never_had_a_map = session.exposure.never_had_a_map();
        let output = match session.finish(&self.table) {
            Finished::Record(record) => self.count_completed(record, session_never_had_a_map),
            Finished::NoPose {
                source,
                counts,
                quality,
            } => CoreOutput::SessionDiscarded {
                source,
                reason: DiscardReason::NoPose,
                counts,
                quality,
            },
        };
        self.outputs.push_back(output.clone());
        output
    }

    /// A completed session counted once: merged into the totals, or discarded when this
    /// core already has it.
    fn count_completed(&mut self, record: SessionRecord, never_had_a_map: bool) -> CoreOutput {
        if self.completed.contains(&record.id) {
            return CoreOutput::SessionDiscarded {
                source: record.id.source.clone(),
                reason: DiscardReason::Duplicate(record.id.clone()),
                counts: record.counts,
                quality: record.quality,
            };
        }
        self.merge_record(&record);
        if never_had_a_map {
            self.sessions_without_map += 1;
        }
        CoreOutput::SessionCompleted(record)
    }

    /// Takes the outcome of a session that another core, holding the same landmark table
    /// and parameters and between sessions like this one, computed from the same events
    /// (the parallel replay runs on workers bags that way): counted exactly as if this core had
    /// finished the session itself, queued and returned. A session that found no
    /// localiser's map is not for taking (the caller replays that bag here instead).
    pub fn take_computed_session(&mut self, output: CoreOutput) -> CoreOutput {
        let output = match output {
            CoreOutput::SessionCompleted(record) => self.count_completed(record, false),
            discarded => discarded,
        };
        self.outputs.push_back(output.clone());
        output
    }

    /// Whether no session is running, closing or waiting for its first pose: what a core
    /// must be for another core to run its next events on a worker (see
    /// [`Core::take_computed_session`]).
    pub fn between_sessions(&self) -> bool {
        self.session.is_none() && self.closing.is_none() && self.ahead.is_empty()
    }

    /// The next thing the adapter must act on.
    pub fn poll_output(&mut self) -> Option<CoreOutput> {
        self.outputs.pop_front()
    }

    /// Completed sessions counted.
    pub fn session_count(&self) -> u32 {
        self.session_count
    }

    /// The ids of the completed sessions.
    pub fn completed_sessions(&self) -> &BTreeSet<SessionId> {
        &self.completed
    }

    /// Data-quality counters summed over completed sessions.
    pub fn quality_total(&self) -> &DataQuality {
        &self.quality_total
    }

    /// The counters so far of the sessions not yet completed (closing and running, summed).
    pub fn session_quality(&self) -> Option<(SessionCounts, DataQuality)> {
        let open = self.closing.iter().map(|c| &c.session).chain(&self.session);
        let mut sum: Option<(SessionCounts, DataQuality)> = None;
        for s in open {
            let (counts, quality) = sum.get_or_insert_with(Default::default);
            counts.add(&s.counts);
            quality.add(&s.quality);
        }
        sum
    }

    /// Every landmark known, by index.
    pub fn landmarks(&self) -> &[LandmarkInfo] {
        self.table.all()
    }

    /// The merged accumulators of the completed sessions, by landmark index.
    pub fn totals(&self) -> &[LandmarkAccumulator] {
        &self.totals
    }

    /// One predictor row per known landmark, from the completed sessions, plus the running
    /// session's partial accumulators with [`Sessions::WithRunning`] (labels count
    /// completed sessions only).
    pub fn predictors(&self, sessions: Sessions) -> Vec<LandmarkPredictors> {
        let mut accs = self.totals.clone();
        if sessions == Sessions::WithRunning {
            let open = self.closing.iter().map(|c| &c.session).chain(&self.session);
            for session in open {
                for (i, acc) in session.partial(&self.table) {
                    let mut partial = acc.clone();
                    partial.sessions_observed = 0;
                    partial.sessions_exposed = 0;
                    accs[i].merge(&partial);
                }
            }
        }
        let cr = self.table.concentration();
        self.table
            .all()
            .iter()
            .zip(&accs)
            .enumerate()
            .map(|(i, (info, acc))| {
                LandmarkPredictors::compute(
                    info,
                    acc,
                    cr[i],
                    self.params.bearing_bin_deg,
                    self.session_count,
                    self.params.label_mode,
                )
            })
            .collect()
    }
}
