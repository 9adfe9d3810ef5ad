//! The stored side of a session: the [`SessionRecord`] the store keeps of a completed one,
//! with its identity ([`SessionId`], [`SessionKey`]), intake counts and data-quality
//! counters. Apart from the session in progress (`session.rs`), which fills them in: the
//! store and the histories need these types only.

use crate::core::accumulator::LandmarkAccumulator;
use crate::core::candidates::Sightings;
use crate::core::events::Stamp;
use serde::{Deserialize, Serialize};

/// A session's identity: its source (bag file name, or the node's start), the stamp of its
/// first pose and the vehicle that drove it (the `vehicle_id` parameter; empty for one
/// vehicle). The same bag replayed twice gives the same id,
/// so it is counted once; two vehicles' bags of the same name and start stay two sessions.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct SessionId {
    /// Where the data came from.
    pub source: String,
    /// Stamp of the first pose.
    pub first_stamp: Stamp,
    /// The vehicle (empty: not named).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub vehicle: String,
}

/// Separates the source from the vehicle in a [`SessionKey`]'s name. No source or vehicle
/// holds it ([`SessionId::new`] replaces it), and it sorts before every other character,
/// so names compare as (source, vehicle) do.
const KEY_SEPARATOR: char = '\0';

/// A session's place in session order (the store's: first stamp, then source, then
/// vehicle) as one comparable value: (first stamp, name), the name being the source, or
/// `source NUL vehicle` when a vehicle is named (so a state of one unnamed vehicle keys
/// its sessions as every format before 5 did).
pub type SessionKey = (Stamp, String);

impl SessionId {
    /// An id; a NUL in `source` or `vehicle` (which no file name holds) becomes U+FFFD, so
    /// that [`SessionId::key`] can be read back.
    pub fn new(source: impl Into<String>, first_stamp: Stamp, vehicle: impl Into<String>) -> Self {
        let clean = |s: String| {
            if s.contains(KEY_SEPARATOR) {
                s.replace(KEY_SEPARATOR, "\u{fffd}")
            } else {
                s
            }
        };
        SessionId {
            source: clean(source.into()),
            first_stamp,
            vehicle: clean(vehicle.into()),
        }
    }

    /// The key's name of `source` driven by `vehicle` (see [`SessionKey`]).
    pub fn key_name(source: &str, vehicle: &str) -> String {
        if vehicle.is_empty() {
            source.to_owned()
        } else {
            format!("{source}{KEY_SEPARATOR}{vehicle}")
        }
    }

    /// Its place in session order.
    pub fn key(&self) -> SessionKey {
        (
            self.first_stamp,
            SessionId::key_name(&self.source, &self.vehicle),
        )
    }

    /// The id of a key made by [`SessionId::key`].
    pub fn from_key(key: &SessionKey) -> SessionId {
        let (source, vehicle) = key.1.split_once(KEY_SEPARATOR).unwrap_or((&key.1, ""));
        SessionId {
            source: source.to_owned(),
            first_stamp: key.0,
            vehicle: vehicle.to_owned(),
        }
    }

    /// Compares in session order.
    pub fn session_order(&self, other: &SessionId) -> std::cmp::Ordering {
        (self.first_stamp, &self.source, &self.vehicle).cmp(&(
            other.first_stamp,
            &other.source,
            &other.vehicle,
        ))
    }
}

/// Data-quality counters of a session. Fields marked "dropped" lost the message (or match);
/// the others are informational. None of these ever corrupts an accumulator.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct DataQuality {
    /// Dropped matches whose landmark id is not in the prior map.
    pub unknown_id: u64,
    /// Dropped poses or matches holding NaN or infinity.
    pub non_finite: u64,
    /// Poses or scans that arrived after a later-stamped one (accepted: within the horizon).
    pub out_of_order: u64,
    /// Dropped poses older than the reorder horizon behind the newest pose.
    pub late_pose: u64,
    /// Dropped scans older than the reorder horizon behind the newest scan (their matches
    /// count in no_pose).
    pub late_scan: u64,
    /// Dropped poses or scans repeating a stamp already seen.
    pub duplicate_stamp: u64,
    /// Pose stamps that jumped back by more than the session gap (a bag looped): the
    /// session ended there and a new one began.
    pub time_jump_back: u64,
    /// Dropped matches with no pose within the tolerance of their stamp.
    pub no_pose: u64,
    /// Dropped poses whose header.frame_id is neither `map_frame` nor empty (a pose in the
    /// odom frame scored against map-frame landmarks would be garbage).
    pub wrong_frame: u64,
    /// Dropped frames of raw detections (beside the localiser's matches) whose scan of the
    /// same stamp and sensor never came: what the localiser matched of them is unknown.
    pub unpaired_frame: u64,
}

impl DataQuality {
    /// Adds another session's counters.
    pub fn add(&mut self, other: &DataQuality) {
        self.unknown_id += other.unknown_id;
        self.non_finite += other.non_finite;
        self.out_of_order += other.out_of_order;
        self.late_pose += other.late_pose;
        self.late_scan += other.late_scan;
        self.duplicate_stamp += other.duplicate_stamp;
        self.time_jump_back += other.time_jump_back;
        self.no_pose += other.no_pose;
        self.wrong_frame += other.wrong_frame;
        self.unpaired_frame += other.unpaired_frame;
    }

    /// (reason, count) pairs, in a stable order.
    pub fn reasons(&self) -> [(&'static str, u64); 10] {
        [
            ("unknown_id", self.unknown_id),
            ("non_finite", self.non_finite),
            ("out_of_order", self.out_of_order),
            ("late_pose", self.late_pose),
            ("late_scan", self.late_scan),
            ("duplicate_stamp", self.duplicate_stamp),
            ("time_jump_back", self.time_jump_back),
            ("no_pose", self.no_pose),
            ("wrong_frame", self.wrong_frame),
            ("unpaired_frame", self.unpaired_frame),
        ]
    }
}

/// How much a session took in and used.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct SessionCounts {
    /// Poses received.
    pub poses_in: u64,
    /// Poses committed to the trajectory.
    pub poses_used: u64,
    /// Scans received.
    pub scans_in: u64,
    /// Matches received.
    pub matches_in: u64,
    /// Matches that updated an accumulator.
    pub matches_used: u64,
}

impl SessionCounts {
    /// Adds another session's counts.
    pub fn add(&mut self, other: &SessionCounts) {
        self.poses_in += other.poses_in;
        self.poses_used += other.poses_used;
        self.scans_in += other.scans_in;
        self.matches_in += other.matches_in;
        self.matches_used += other.matches_used;
    }
}

/// A completed session, as the store keeps it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionRecord {
    /// Identity.
    pub id: SessionId,
    /// Last committed pose stamp.
    pub last_stamp: Stamp,
    /// Path length driven, metres.
    pub distance_m: f64,
    /// Intake.
    pub counts: SessionCounts,
    /// Data quality.
    pub quality: DataQuality,
    /// The decimated trail, (x, y) every `trail_spacing_m`.
    pub trail: Vec<[f64; 2]>,
    /// What the session saw of each landmark it matched or came near: (id, accumulator).
    pub landmarks: Vec<(u64, LandmarkAccumulator)>,
    /// The persistence evidence: (id, scans in reach, of those the scans that matched it)
    /// for every landmark within reach of at least one scan while in the localiser's map,
    /// by id.
    pub evidence: Vec<(u64, u32, u32)>,
    /// The frames of raw detections and what no landmark took of them: the candidates'
    /// input (see `core/candidates.rs`).
    #[serde(default)]
    pub sightings: Sightings,
}
