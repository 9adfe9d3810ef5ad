//! What the core is fed: prior maps, vehicle poses and scans (matched landmarks, or raw
//! detections for the core to associate), each carrying its own stamp. Adapters translate ROS messages (or simulator state) into these.

use serde::{Deserialize, Serialize};

/// A message stamp: nanoseconds of ROS time (`sec * 1e9 + nanosec`). The core runs on
/// stamps alone and never reads a clock.
pub type Stamp = i64;

/// Nanoseconds per second.
pub const NANOS_PER_SEC: i64 = 1_000_000_000;

/// The stamp of a ROS `builtin_interfaces/Time`.
pub fn stamp_from_ros(sec: i32, nanosec: u32) -> Stamp {
    sec as i64 * NANOS_PER_SEC + nanosec as i64
}

/// Seconds as a stamp difference, rounded to the nanosecond.
pub fn seconds(s: f64) -> Stamp {
    (s * NANOS_PER_SEC as f64).round() as Stamp
}

/// The kind of a landmark, as `map_scorer_msgs/Landmark` numbers it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LandmarkClass {
    /// CLASS_UNKNOWN = 0.
    #[default]
    Unknown,
    /// CLASS_POLE = 1.
    Pole,
    /// CLASS_CORNER = 2.
    Corner,
}

impl LandmarkClass {
    /// From the message's `landmark_class`; values above 2 read as unknown.
    pub fn from_code(code: u8) -> LandmarkClass {
        match code {
            1 => LandmarkClass::Pole,
            2 => LandmarkClass::Corner,
            _ => LandmarkClass::Unknown,
        }
    }
    /// The message's `landmark_class`.
    pub fn code(self) -> u8 {
        match self {
            LandmarkClass::Unknown => 0,
            LandmarkClass::Pole => 1,
            LandmarkClass::Corner => 2,
        }
    }
    /// `pole`, `corner` or `unknown`, as files write it.
    pub fn name(self) -> &'static str {
        match self {
            LandmarkClass::Unknown => "unknown",
            LandmarkClass::Pole => "pole",
            LandmarkClass::Corner => "corner",
        }
    }
    /// Reads `pole`/`corner`/`unknown` or `0`-`2`.
    pub fn parse(text: &str) -> Option<LandmarkClass> {
        match text.trim().to_ascii_lowercase().as_str() {
            "unknown" | "0" => Some(LandmarkClass::Unknown),
            "pole" | "1" => Some(LandmarkClass::Pole),
            "corner" | "2" => Some(LandmarkClass::Corner),
            _ => None,
        }
    }
}

/// A landmark of the prior map, in the map frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PriorLandmark {
    /// The id matches refer to.
    pub id: u64,
    /// Pole, corner or unknown.
    pub class: LandmarkClass,
    /// x, y, z in metres.
    pub position: [f64; 3],
}

/// A vehicle pose in the map frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Header stamp.
    pub stamp: Stamp,
    /// Position, metres.
    pub x: f64,
    /// Position, metres.
    pub y: f64,
    /// Heading, radians.
    pub yaw: f64,
    /// Row-major 3x3 covariance of (x, y, yaw) where the source gives one.
    pub covariance: Option<[f64; 9]>,
}

/// One detection associated with a prior-map landmark.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Match {
    /// The prior-map landmark.
    pub landmark_id: u64,
    /// The detection in the sensor frame (kept for evaluation; predictors use the map
    /// position and the vehicle pose, as the paper does).
    pub observed: [f64; 3],
}

/// What the localiser matched in one scan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scan {
    /// Scan time.
    pub stamp: Stamp,
    /// The matches.
    pub matches: Vec<Match>,
    /// The sensor that took it: its index in `CoreParams::sensors` (0, and unused, when none
    /// are configured). Adapters find it from the scan's frame (see the router).
    #[serde(default)]
    pub sensor: u16,
    /// The scan's raw detections, for the core to associate itself
    /// (`association_source: detections`; empty with the localiser's matches).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub detections: Vec<RawDetection>,
    /// A frame of raw detections beside the localiser's matches (`matches` empty): not a
    /// scan of its own, but the detections of the localiser's scan of the same stamp and
    /// sensor, for the candidates ([`crate::core::Core::handle_detection_frame`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub frame_only: bool,
}

/// One feature a detector reported in a scan, before any association.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RawDetection {
    /// What the detector took it for (`Unknown` agrees with any landmark class).
    pub class: LandmarkClass,
    /// Its position in the scan's sensor frame, metres.
    pub position: [f64; 3],
}
