//! The localiser's association with raw detections beside it: a frame of raw detections
//! (its own topic, judged against its own stream as scans are) is paired, once final, with
//! the committed scan of its stamp and sensor, and what the localiser did not match is
//! recorded in the session's sightings (the candidates' raw material). Also the sensor
//! placement both associations share.

use super::{sensor_pose, ActiveSession, Timing};
use crate::core::bins::distance;
use crate::core::events::{RawDetection, Scan, Stamp};
use crate::core::landmarks::LandmarkTable;

impl ActiveSession {
    /// Takes a frame of raw detections that comes beside the localiser's matches (on its
    /// own topic, judged against its own stream as scans are). Committed after the scan of
    /// the same stamp and sensor, it is paired with that scan's matches: each raw detection
    /// within `pair_tolerance` of a match's observed position is the one the localiser
    /// matched (one to one, nearest first); the rest are what no landmark took. A frame
    /// whose scan never came says nothing of what was matched: dropped, counted as
    /// `unpaired_frame`.
    pub fn handle_frame(&mut self, frame: Scan, table: &LandmarkTable, t: &Timing) {
        if let Some(newest) = self.newest_frame {
            if frame.stamp < newest - t.horizon {
                self.quality.late_scan += 1;
                return;
            }
        }
        let key = (frame.stamp, frame.sensor);
        if self.pending_frames.contains_key(&key) || self.last_frame_done == Some(key) {
            self.quality.duplicate_stamp += 1;
            return;
        }
        self.newest_frame = Some(
            self.newest_frame
                .map_or(frame.stamp, |n| n.max(frame.stamp)),
        );
        self.pending_frames.insert(key, frame.detections);
        self.advance(table, t);
    }

    /// The matches kept for pairing that no frame can still need: older than the frames'
    /// final point (or, before any frame came, than the scans' horizon twice over).
    pub(super) fn forget_matches(&mut self, t: &Timing) {
        let oldest_pending = self
            .pending_frames
            .first_key_value()
            .map_or(Stamp::MAX, |((s, _), _)| *s);
        let before = match (self.newest_frame, self.newest_scan) {
            (Some(f), _) => (f - t.horizon).min(oldest_pending),
            (None, Some(s)) => s - 2 * t.horizon - t.tolerance,
            (None, None) => return,
        };
        while let Some(entry) = self.committed_matches.first_entry() {
            if entry.key().0 >= before {
                break;
            }
            entry.remove();
        }
    }

    /// Pairs a frame of raw detections with the committed scan of its stamp and sensor (see
    /// [`ActiveSession::handle_frame`]) and records what the localiser left.
    pub(super) fn commit_frame(
        &mut self,
        key: (Stamp, u16),
        detections: Vec<RawDetection>,
        t: &Timing,
    ) {
        self.last_frame_done = Some(key);
        let Some(observed) = self.committed_matches.remove(&key) else {
            self.quality.unpaired_frame += 1;
            return;
        };
        let Some(vehicle) = self.pose_at(key.0, t) else {
            self.quality.no_pose += detections.len() as u64;
            return;
        };
        let Some(mount) = mount_of(t, key.1) else {
            self.quality.no_pose += detections.len() as u64;
            return;
        };
        let finite = |d: &RawDetection| d.position.iter().all(|v| v.is_finite());
        // Nearest pairs first, each detection and each match at most once.
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (i, d) in detections.iter().enumerate().filter(|(_, d)| finite(d)) {
            for (j, o) in observed.iter().enumerate() {
                let gap = distance(d.position[0] - o[0], d.position[1] - o[1]);
                if gap <= t.pair_tolerance {
                    pairs.push((gap, i, j));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut taken = vec![false; detections.len()];
        let mut used = vec![false; observed.len()];
        for &(_, i, j) in &pairs {
            if !taken[i] && !used[j] {
                taken[i] = true;
                used[j] = true;
            }
        }
        let non_finite = detections.iter().filter(|d| !finite(d)).count() as u64;
        self.quality.non_finite += non_finite;
        let sensor = SensorAt::new(sensor_pose(&vehicle, mount));
        let frame =
            self.sightings
                .push_frame(key.0, [vehicle.x, vehicle.y, vehicle.yaw], key.1, mount);
        let mut left = 0u64;
        for (d, _) in detections
            .iter()
            .zip(&taken)
            .filter(|(d, &t)| !t && finite(d))
        {
            self.sightings
                .push_detection(frame, d.class, sensor.to_map(d.position));
            left += 1;
        }
        self.tally.scans += 1;
        self.tally.detections += detections.len() as u64;
        self.tally.associated += (detections.len() as u64 - non_finite) - left;
        self.tally.unassociated += left;
        self.tally.non_finite += non_finite;
    }
}

/// The mount (x, y, yaw) of the scans of `sensor`: the origin without sensors; None for a
/// sensor mounted from tf whose mount is not known yet.
pub(super) fn mount_of(t: &Timing, sensor: u16) -> Option<[f64; 3]> {
    if t.sensors.is_empty() {
        return Some([0.0; 3]);
    }
    match t.sensors.get(sensor as usize) {
        Some(Some(g)) => Some([g.mount[0], g.mount[1], g.mount_yaw]),
        _ => None,
    }
}

/// A sensor's pose in the map frame, its rotation computed once for the points it places.
pub(super) struct SensorAt {
    origin: [f64; 2],
    cos: f64,
    sin: f64,
}

impl SensorAt {
    /// The sensor at (x, y, heading) in the map frame.
    pub(super) fn new(pose: [f64; 3]) -> SensorAt {
        SensorAt {
            origin: [pose[0], pose[1]],
            cos: pose[2].cos(),
            sin: pose[2].sin(),
        }
    }

    /// A point of its frame, in the map frame.
    pub(super) fn to_map(&self, p: [f64; 3]) -> [f64; 2] {
        [
            self.origin[0] + self.cos * p[0] - self.sin * p[1],
            self.origin[1] + self.sin * p[0] + self.cos * p[1],
        ]
    }
}
