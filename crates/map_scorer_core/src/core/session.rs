//! One drive: reordering by stamp, matching scans to poses, the trail, and what the session
//! saw of each landmark.
//!
//! Everything runs on message stamps, and each input is judged against its own stream: poses
//! and scans come on different topics, and one stream may run far ahead of the other on the
//! way to us (a bag played fast over DDS, a node that falls behind), so what is "late" is
//! decided only from what has arrived on that input, never from the other one or a clock.
//!
//! - Poses wait in a stamp-ordered buffer until the newest pose stamp W has moved past them
//!   by H (`late_pose_wait_s`); a pose arriving with a stamp below W - H is dropped as late.
//! - A scan at stamp t is committed once every pose that could bracket it is final
//!   (t + tol <= W - H, tol = `match_pose_tolerance_s`) and no earlier scan can still come
//!   (t <= S - H, S the newest scan stamp). A scan arriving with a stamp below S - H is
//!   dropped as late. The committed poses a scan may still need are kept however far the
//!   scan stream lags the pose stream (up to [`MAX_POSE_WINDOW`] poses).
//!
//! So the arrival order of messages inside the horizon, and any lag of one stream behind the
//! other, never change the result: live and replayed data agree bit for bit.
use super::accumulator::LandmarkAccumulator;
use super::active_map::Exposure;
use super::bins::{bearing, bearing_bin, distance, quantise_range, BinEdges};
use super::candidates::Sightings;
use super::events::{Pose, RawDetection, Scan, Stamp};
use super::landmarks::LandmarkTable;
use super::sensor::{Footprint, SensorGeometry};
use super::spatial::Neighbourhood;
use frames::SensorAt;
use geometry::WithinRadius;
use std::collections::{BTreeMap, VecDeque};

mod associate;
mod frames;
mod geometry;
mod record;
mod sweep;

pub(crate) use associate::Associating;
pub use associate::{AssociatedScan, AssociationTally, UnassociatedDetection};

pub use record::{DataQuality, SessionCounts, SessionId, SessionKey, SessionRecord};

/// Most committed poses kept for scans that lag the pose stream: 500,000 poses (about 20 MB)
/// are 2.8 hours of a 50 Hz localiser. Only a scan topic that stalls for longer than that
/// within one drive loses matches to it (counted as no_pose).
pub const MAX_POSE_WINDOW: usize = 500_000;

/// How a session ended.
pub(crate) enum Finished {
    Record(SessionRecord),
    /// No pose was ever committed: nothing to count.
    NoPose {
        source: String,
        counts: SessionCounts,
        quality: DataQuality,
    },
}

/// Parameters in the units the session works in.
#[derive(Debug, Clone)]
pub(crate) struct Timing {
    pub horizon: Stamp,
    pub tolerance: Stamp,
    pub observe_gap: Stamp,
    pub trail_spacing: f64,
    pub radius: f64,
    pub bins: usize,
    pub edges: BinEdges,
    /// The configured sensors (empty: the paper's 360-degree reading within `radius`).
    /// None: a sensor mounted from tf whose mount the adapter has not resolved yet (its
    /// footprint covers nothing until then).
    pub sensors: Vec<Option<SensorGeometry>>,
    /// The farthest from the vehicle any sensor's footprint reaches.
    pub sensor_reach: f64,
    /// With `association_source: detections`: the association of the scans' detections.
    pub association: Option<Associating>,
    /// With the localiser's matches: how far a raw detection may lie from a match's observed
    /// position (both in the sensor frame) to be the detection the localiser matched,
    /// metres (see [`ActiveSession::handle_frame`]).
    pub pair_tolerance: f64,
}

#[derive(Debug, Clone, Copy)]
struct CommittedPose {
    stamp: Stamp,
    x: f64,
    y: f64,
    yaw: f64,
    /// Path length driven since the session's first pose.
    s: f64,
    /// The pose's (x, y, yaw) covariance, row-major, kept only for the core's own
    /// association.
    covariance: Option<[f64; 9]>,
}

#[derive(Debug, Clone, Default)]
struct SessionLandmark {
    acc: LandmarkAccumulator,
    exposed: bool,
    /// (stamp, path length) of the latest detection, for the driven-distance predictor.
    last_detection: Option<(Stamp, f64)>,
    /// (trail index, bin) of the last trail point seen inside the radius (with sensors:
    /// inside a footprint): consecutive segments share that end, so its bin is found once.
    swept_to: Option<(u32, u16)>,
    /// Persistence evidence: scans with the vehicle within `trajectory_radius_m` of it
    /// (with sensors: with it inside the footprint of the scan's sensor).
    scans_in_reach: u32,
    /// Of those, the scans that matched it.
    scans_matched: u32,
    /// The sequence number of the latest scan that matched it.
    matched_in_scan: u32,
    /// The bin of its latest match: the next match, from nearly the same place, is most
    /// often in it or next to it, which `BinEdges::near` tells without an atan2.
    detected_bin: Option<u16>,
}

/// Whether a landmark is in its session's record (and live scores): matched, or exposed while
/// in a localiser map in force during the session (see active_map.rs). One that was not in
/// any is left out whole: neither observed nor missed, its swept bins not counted either.
fn counted(l: &SessionLandmark, exposure: &Exposure, id: u64) -> bool {
    l.acc.detections > 0 || (l.exposed && exposure.admits(id))
}

/// Whether a landmark's scans in reach are persistence evidence: it was in the localiser's
/// map (a match proves that it was). A scan in reach of a landmark the localiser did not
/// have says nothing about whether it is there.
fn evidence_counts(l: &SessionLandmark, exposure: &Exposure, id: u64) -> bool {
    l.scans_in_reach > 0 && (l.acc.detections > 0 || exposure.admits(id))
}

/// The session in progress.
#[derive(Debug)]
pub(crate) struct ActiveSession {
    source: String,
    /// The vehicle driving it (`vehicle_id`).
    vehicle: String,
    first_stamp: Option<Stamp>,
    /// W: the newest pose stamp seen.
    watermark: Option<Stamp>,
    newest_scan: Option<Stamp>,
    pending_poses: BTreeMap<Stamp, Pose>,
    /// By (stamp, sensor): two sensors may take scans at one instant.
    pending_scans: BTreeMap<(Stamp, u16), Scan>,
    window: VecDeque<CommittedPose>,
    last_committed: Option<CommittedPose>,
    last_scan_done: Option<(Stamp, u16)>,
    trail: Vec<[f64; 2]>,
    landmarks: Vec<SessionLandmark>,
    /// The landmarks near the trail's end and near the latest scan (see `Neighbourhood`).
    trail_near: Neighbourhood,
    scan_near: Neighbourhood,
    /// The landmark index of each match of the scan being committed (reused).
    scan_indices: Vec<Option<u32>>,
    /// Scans committed with a pose (numbered from 1, for the once-per-scan match count).
    scan_sequence: u32,
    /// The sensors' footprints at the trail point being swept (reused).
    footprints: Vec<Footprint>,
    /// The associations of its scans' detections not yet taken by the adapter (kept only
    /// when it asks: [`Associating::keep_associations`]).
    pub associated: Vec<AssociatedScan>,
    /// Its detections no landmark took.
    pub unassociated: Vec<UnassociatedDetection>,
    /// What its association did.
    pub tally: AssociationTally,
    /// The frames of raw detections and what no landmark took of them (candidates' input).
    pub sightings: Sightings,
    /// With the localiser's matches: frames of raw detections waiting, by (stamp, sensor).
    pending_frames: BTreeMap<(Stamp, u16), Vec<RawDetection>>,
    newest_frame: Option<Stamp>,
    last_frame_done: Option<(Stamp, u16)>,
    /// The observed positions of the committed scans' matches, by (stamp, sensor), kept
    /// until the frame of the same scan has been paired with them.
    committed_matches: BTreeMap<(Stamp, u16), Vec<[f64; 3]>>,
    /// Which landmarks it may expose without matching them (the localiser's maps while it
    /// was open: see active_map.rs). Applied when it finishes, never while committing, so
    /// that when a map arrives within the session does not matter.
    pub exposure: Exposure,
    pub counts: SessionCounts,
    pub quality: DataQuality,
}

impl ActiveSession {
    pub fn new(source: String, vehicle: String, landmark_count: usize, exposure: Exposure) -> Self {
        ActiveSession {
            source,
            vehicle,
            first_stamp: None,
            watermark: None,
            newest_scan: None,
            pending_poses: BTreeMap::new(),
            pending_scans: BTreeMap::new(),
            window: VecDeque::new(),
            last_committed: None,
            last_scan_done: None,
            trail: Vec::new(),
            landmarks: vec![SessionLandmark::default(); landmark_count],
            trail_near: Neighbourhood::default(),
            scan_near: Neighbourhood::default(),
            scan_indices: Vec::new(),
            scan_sequence: 0,
            footprints: Vec::new(),
            associated: Vec::new(),
            unassociated: Vec::new(),
            tally: AssociationTally::default(),
            sightings: Sightings::default(),
            pending_frames: BTreeMap::new(),
            newest_frame: None,
            last_frame_done: None,
            committed_matches: BTreeMap::new(),
            exposure,
            counts: SessionCounts::default(),
            quality: DataQuality::default(),
        }
    }

    /// The newest pose stamp seen.
    pub fn watermark(&self) -> Option<Stamp> {
        self.watermark
    }

    /// Whether a scan of this session may still arrive in time: false once the scan stream
    /// has moved past the last pose by more than the horizon (tolerance included).
    pub fn may_take_scans(&self, t: &Timing) -> bool {
        match (self.watermark, self.newest_scan) {
            (Some(w), Some(s)) => s - t.horizon <= w + t.tolerance,
            _ => true,
        }
    }

    /// Follows a prior map that grew.
    pub fn grow(&mut self, landmark_count: usize) {
        if self.landmarks.len() < landmark_count {
            self.landmarks
                .resize(landmark_count, SessionLandmark::default());
        }
    }

    /// Takes a pose the engine has already checked against the session gap.
    pub fn handle_pose(&mut self, pose: Pose, table: &LandmarkTable, t: &Timing) {
        self.counts.poses_in += 1;
        if let Some(w) = self.watermark {
            if pose.stamp < w - t.horizon {
                self.quality.late_pose += 1;
                return;
            }
            if pose.stamp < w {
                self.quality.out_of_order += 1;
            }
        }
        let committed_dup = self.last_committed.is_some_and(|c| pose.stamp <= c.stamp);
        if committed_dup || self.pending_poses.contains_key(&pose.stamp) {
            self.quality.duplicate_stamp += 1;
            return;
        }
        self.pending_poses.insert(pose.stamp, pose);
        self.watermark = Some(self.watermark.map_or(pose.stamp, |w| w.max(pose.stamp)));
        self.advance(table, t);
    }

    /// Takes a scan (its non-finite matches already counted and removed by the engine).
    pub fn handle_scan(&mut self, scan: Scan, table: &LandmarkTable, t: &Timing) {
        self.counts.scans_in += 1;
        self.counts.matches_in += scan.matches.len() as u64;
        if let Some(newest) = self.newest_scan {
            // Out of order on its own topic by more than the horizon: the scans after it
            // may already be committed.
            if scan.stamp < newest - t.horizon {
                self.quality.late_scan += 1;
                self.quality.no_pose += scan.matches.len() as u64;
                return;
            }
        }
        if self.newest_scan.is_some_and(|n| scan.stamp < n) {
            self.quality.out_of_order += 1;
        }
        let key = (scan.stamp, scan.sensor);
        if self.pending_scans.contains_key(&key) || self.last_scan_done == Some(key) {
            self.quality.duplicate_stamp += 1;
            return;
        }
        self.newest_scan = Some(self.newest_scan.map_or(scan.stamp, |n| n.max(scan.stamp)));
        self.pending_scans.insert(key, scan);
        self.advance(table, t);
    }

    /// Commits whatever the watermark has made final.
    fn advance(&mut self, table: &LandmarkTable, t: &Timing) {
        let Some(w) = self.watermark else { return };
        let final_before = w - t.horizon;
        while let Some(entry) = self.pending_poses.first_entry() {
            if *entry.key() > final_before {
                break;
            }
            let pose = entry.remove();
            self.commit_pose(pose, table, t);
        }
        // Scans in stamp order: a scan is final once its poses are and no earlier scan can
        // still come on its own topic.
        let scans_final_before = self.newest_scan.map_or(Stamp::MIN, |s| s - t.horizon);
        while let Some(entry) = self.pending_scans.first_entry() {
            let stamp = entry.key().0;
            if stamp + t.tolerance > final_before || stamp > scans_final_before {
                break;
            }
            let scan = entry.remove();
            self.commit_scan(scan, table, t);
        }
        // Frames after the scans: final once their poses are, no earlier frame can still
        // come, and the scan of their stamp has had its chance to come.
        let frames_final_before = self.newest_frame.map_or(Stamp::MIN, |s| s - t.horizon);
        while let Some(entry) = self.pending_frames.first_entry() {
            let stamp = entry.key().0;
            if stamp + t.tolerance > final_before
                || stamp > frames_final_before
                || stamp > scans_final_before
            {
                break;
            }
            let (key, detections) = entry.remove_entry();
            self.commit_frame(key, detections, t);
        }
        self.forget_matches(t);
        // Keep the poses that a pending scan, or one still to come, could need: however far
        // the scan stream lags, up to MAX_POSE_WINDOW poses.
        let oldest_needed = self
            .pending_scans
            .first_key_value()
            .map_or(scans_final_before, |((s, _), _)| {
                (*s).min(scans_final_before)
            })
            .min(
                self.pending_frames
                    .first_key_value()
                    .map_or(Stamp::MAX, |((s, _), _)| *s),
            );
        let keep_from = oldest_needed.saturating_sub(t.tolerance);
        while self.window.len() > 1
            && (self.window[1].stamp < keep_from || self.window.len() > MAX_POSE_WINDOW)
        {
            self.window.pop_front();
        }
    }

    /// Commits everything still waiting: the end of the session.
    pub fn flush(&mut self, table: &LandmarkTable, t: &Timing) {
        while let Some((_, pose)) = self.pending_poses.pop_first() {
            self.commit_pose(pose, table, t);
        }
        while let Some((_, scan)) = self.pending_scans.pop_first() {
            self.commit_scan(scan, table, t);
        }
        while let Some((key, detections)) = self.pending_frames.pop_first() {
            self.commit_frame(key, detections, t);
        }
        self.committed_matches.clear();
        // The trail ends where the vehicle did.
        if let Some(last) = self.last_committed {
            let end = [last.x, last.y];
            if let Some(&prev) = self.trail.last() {
                if prev != end {
                    self.sweep_to(prev, &last, table, t);
                    self.trail.push(end);
                }
            }
        }
    }

    fn commit_pose(&mut self, pose: Pose, table: &LandmarkTable, t: &Timing) {
        let s = self
            .last_committed
            .map_or(0.0, |l| l.s + distance(pose.x - l.x, pose.y - l.y));
        let committed = CommittedPose {
            stamp: pose.stamp,
            x: pose.x,
            y: pose.y,
            yaw: pose.yaw,
            s,
            covariance: pose.covariance.filter(|_| t.association.is_some()),
        };
        self.first_stamp.get_or_insert(pose.stamp);
        self.window.push_back(committed);
        self.last_committed = Some(committed);
        self.counts.poses_used += 1;
        let here = [pose.x, pose.y];
        match self.trail.last() {
            None => {
                self.sweep_to(here, &committed, table, t);
                self.trail.push(here);
            }
            Some(&prev) if distance(here[0] - prev[0], here[1] - prev[1]) >= t.trail_spacing => {
                self.sweep_to(prev, &committed, table, t);
                self.trail.push(here);
            }
            _ => {}
        }
    }

    /// The vehicle pose at `stamp`: a pose with exactly that stamp, or the interpolation of
    /// the two bracketing poses when both lie within the tolerance (linear in position and
    /// path length, the shorter arc in yaw).
    fn pose_at(&self, stamp: Stamp, t: &Timing) -> Option<CommittedPose> {
        let i = self.window.partition_point(|p| p.stamp < stamp);
        if let Some(p) = self.window.get(i) {
            if p.stamp == stamp {
                return Some(*p);
            }
        }
        let before = self.window.get(i.checked_sub(1)?)?;
        let after = self.window.get(i)?;
        if stamp - before.stamp > t.tolerance || after.stamp - stamp > t.tolerance {
            return None;
        }
        let f = (stamp - before.stamp) as f64 / (after.stamp - before.stamp) as f64;
        let lerp = |a: f64, b: f64| a + f * (b - a);
        let dyaw = (after.yaw - before.yaw + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        let covariance = match (before.covariance, after.covariance) {
            (Some(a), Some(b)) => Some(std::array::from_fn(|k| lerp(a[k], b[k]))),
            _ => None,
        };
        Some(CommittedPose {
            stamp,
            x: lerp(before.x, after.x),
            y: lerp(before.y, after.y),
            yaw: before.yaw + f * dyaw,
            s: lerp(before.s, after.s),
            covariance,
        })
    }

    fn commit_scan(&mut self, mut scan: Scan, table: &LandmarkTable, t: &Timing) {
        self.last_scan_done = Some((scan.stamp, scan.sensor));
        let Some(vehicle) = self.pose_at(scan.stamp, t) else {
            self.quality.no_pose += (scan.matches.len() + scan.detections.len()) as u64;
            return;
        };
        // Every scan of detections, empty ones too: each is evidence, and each is published.
        if t.association.is_some() {
            self.associate_detections(&mut scan, &vehicle, table, t);
        } else {
            self.committed_matches.insert(
                (scan.stamp, scan.sensor),
                scan.matches.iter().map(|m| m.observed).collect(),
            );
        }
        // Persistence evidence: every landmark within reach of the vehicle at this scan;
        // a match counts once per scan, and only within reach (so matched <= in reach).
        self.scan_sequence += 1;
        let sequence = self.scan_sequence;
        let mut indices = std::mem::take(&mut self.scan_indices);
        indices.clear();
        indices.extend(scan.matches.iter().map(|m| table.index(m.landmark_id)));
        for n in indices.iter().flatten() {
            self.landmarks[*n as usize].matched_in_scan = sequence;
        }
        if !self.count_in_reach(&scan, &vehicle, sequence, table, t) {
            self.scan_indices = indices;
            return;
        }
        let positions = table.all();
        for n in &indices {
            let Some(n) = *n else {
                self.quality.unknown_id += 1;
                continue;
            };
            let f = positions[n as usize].position;
            let lm = &mut self.landmarks[n as usize];
            let acc = &mut lm.acc;
            // n_F
            acc.detections += 1;
            // theta_fn, rounded to its bin; mR_fn keeps the largest r_theta_fn of the bin.
            // Found from the bin of the previous match when the bearing is provably near it.
            let (dx, dy) = (vehicle.x - f[0], vehicle.y - f[1]);
            let bin = lm
                .detected_bin
                .and_then(|k| t.edges.near(k, dx, dy))
                .unwrap_or_else(|| bearing_bin(bearing(f[0], f[1], vehicle.x, vehicle.y), t.bins));
            lm.detected_bin = Some(bin);
            let range = quantise_range(distance(dx, dy));
            acc.detected.record(bin, range);
            // Distance driven while observing: path between consecutive detections, gaps
            // longer than observe_gap_s excluded.
            match lm.last_detection {
                Some((when, s)) if scan.stamp >= when => {
                    if scan.stamp - when <= t.observe_gap {
                        acc.distance_observed_um += ((vehicle.s - s).max(0.0) * 1e6).round() as u64;
                    }
                    lm.last_detection = Some((scan.stamp, vehicle.s));
                }
                Some(_) => {} // a late scan: older than the latest detection
                None => lm.last_detection = Some((scan.stamp, vehicle.s)),
            }
            lm.exposed = true;
            self.counts.matches_used += 1;
        }
        self.scan_indices = indices;
    }

    /// A committed scan's persistence evidence and exposure: every landmark it could have
    /// seen (inside its sensor's footprint, or within the radius with no sensors) counts a
    /// scan in reach, matched when the scan matched it. False when the scan cannot be placed
    /// (its sensor's mount is not known yet: counted as no_pose).
    fn count_in_reach(
        &mut self,
        scan: &Scan,
        vehicle: &CommittedPose,
        sequence: u32,
        table: &LandmarkTable,
        t: &Timing,
    ) -> bool {
        // The scan's sensor's footprint: what it could have seen. A scan of a sensor the
        // parameters do not hold never reaches the core (the router drops it).
        let footprint = if t.sensors.is_empty() {
            None
        } else {
            match t.sensors.get(scan.sensor as usize) {
                Some(Some(geometry)) => Some(geometry.at(vehicle.x, vehicle.y, vehicle.yaw)),
                Some(None) => {
                    // Mounted from tf and not resolved yet (the adapters hold such scans
                    // until the mount is known).
                    self.quality.no_pose += (scan.matches.len() + scan.detections.len()) as u64;
                    return false;
                }
                None => {
                    debug_assert!(
                        false,
                        "a scan of sensor {} of {}",
                        scan.sensor,
                        t.sensors.len()
                    );
                    return false;
                }
            }
        };
        let landmarks = &mut self.landmarks;
        let count_in_reach = |lm: &mut SessionLandmark| {
            lm.scans_in_reach += 1;
            lm.scans_matched += (lm.matched_in_scan == sequence) as u32;
        };
        let here = [vehicle.x, vehicle.y];
        if let Some(footprint) = footprint {
            let mut take = |i: u32, p: [f64; 2]| {
                if footprint.contains(p) {
                    let lm = &mut landmarks[i as usize];
                    count_in_reach(lm);
                    lm.exposed = true;
                }
            };
            // Every landmark within the sensors' reach of the vehicle (a superset of the
            // footprint), from the neighbourhood the scans near here share.
            let grid = table.grid();
            match self
                .scan_near
                .covering(grid, table.generation(), here, here, t.sensor_reach)
            {
                Some(members) => members.iter().for_each(|&(i, p)| take(i, p)),
                None => grid.within(here[0], here[1], t.sensor_reach, |i, _| {
                    take(i, grid.point(i))
                }),
            }
        } else {
            match self
                .scan_near
                .covering(table.grid(), table.generation(), here, here, t.radius)
            {
                Some(members) => {
                    let within = WithinRadius::new(t.radius);
                    for &(i, p) in members {
                        if within.test(p[0] - vehicle.x, p[1] - vehicle.y) {
                            count_in_reach(&mut landmarks[i as usize]);
                        }
                    }
                }
                None => table.grid().within(vehicle.x, vehicle.y, t.radius, |i, _| {
                    count_in_reach(&mut landmarks[i as usize])
                }),
            }
        }
        true
    }

    /// The partial accumulators so far, by landmark index (for live scores): those the
    /// session would count if it finished now.
    pub fn partial<'a>(
        &'a self,
        table: &'a LandmarkTable,
    ) -> impl Iterator<Item = (usize, &'a LandmarkAccumulator)> + 'a {
        let infos = table.all();
        self.landmarks
            .iter()
            .zip(infos)
            .enumerate()
            .filter(|(_, (l, info))| !l.acc.is_empty() && counted(l, &self.exposure, info.id))
            .map(|(i, (l, _))| (i, &l.acc))
    }

    /// The persistence evidence so far, (landmark index, scans in reach, scans matched), for
    /// live scores: what the session would record if it finished now.
    pub fn partial_evidence<'a>(
        &'a self,
        table: &'a LandmarkTable,
    ) -> impl Iterator<Item = (usize, u32, u32)> + 'a {
        let infos = table.all();
        self.landmarks
            .iter()
            .zip(infos)
            .enumerate()
            .filter(|(_, (l, info))| evidence_counts(l, &self.exposure, info.id))
            .map(|(i, (l, _))| (i, l.scans_in_reach, l.scans_matched))
    }

    /// Where its data comes from.
    /// Its [`SessionKey`]'s name.
    pub fn key_name(&self) -> String {
        SessionId::key_name(&self.source, &self.vehicle)
    }

    /// The session's start (its first committed pose), once it has one.
    pub fn first_stamp(&self) -> Option<Stamp> {
        self.first_stamp
    }

    /// Closes the session (after [`ActiveSession::flush`]).
    pub fn finish(self, table: &LandmarkTable) -> Finished {
        let Some(first_stamp) = self.first_stamp else {
            return Finished::NoPose {
                source: self.source,
                counts: self.counts,
                quality: self.quality,
            };
        };
        let last = self
            .last_committed
            .expect("a first pose implies a last one");
        let infos = table.all();
        let exposure = self.exposure;
        let evidence = self
            .landmarks
            .iter()
            .enumerate()
            .filter(|(i, l)| evidence_counts(l, &exposure, infos[*i].id))
            .map(|(i, l)| (infos[i].id, l.scans_in_reach, l.scans_matched))
            .collect();
        let landmarks = self
            .landmarks
            .into_iter()
            .enumerate()
            .filter(|(i, l)| counted(l, &exposure, infos[*i].id))
            .map(|(i, mut l)| {
                l.acc.sessions_observed = (l.acc.detections > 0) as u32;
                l.acc.sessions_exposed = 1;
                (infos[i].id, l.acc)
            })
            .collect();
        Finished::Record(SessionRecord {
            id: SessionId::new(self.source, first_stamp, self.vehicle),
            last_stamp: last.stamp,
            distance_m: last.s,
            counts: self.counts,
            quality: self.quality,
            trail: self.trail,
            landmarks,
            evidence,
            sightings: {
                let mut s = self.sightings;
                s.seal();
                s
            },
        })
    }
}

/// The sensor's pose (x, y, heading) in the map frame, the vehicle at `vehicle`.
fn sensor_pose(vehicle: &CommittedPose, mount: [f64; 3]) -> [f64; 3] {
    let (c, s) = (vehicle.yaw.cos(), vehicle.yaw.sin());
    [
        vehicle.x + c * mount[0] - s * mount[1],
        vehicle.y + s * mount[0] + c * mount[1],
        vehicle.yaw + mount[2],
    ]
}
