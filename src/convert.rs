//! ROS messages to core events: the one translation every adapter uses (the node on DDS
//! samples, replay on bag payloads), so live and replayed data reach the core identically.

use crate::core::events::stamp_from_ros;
use crate::core::{AssociatedScan, LandmarkClass, Match, Pose, PriorLandmark, RawDetection, Scan};
use crate::msgs::cdr::CdrError;
use crate::msgs::geometry_msgs::{
    Point, PoseStamped, PoseWithCovariance, PoseWithCovarianceStamped, Quaternion,
};
use crate::msgs::map_scorer_msgs::{Detections, LandmarkMap, MatchedLandmark, MatchedLandmarks};
use crate::msgs::nav_msgs::Odometry;
use crate::msgs::std_msgs::Header;
use crate::msgs::tf2_msgs::TFMessage;
use crate::msgs::vision_msgs::Detection3DArray;
use crate::msgs::RosMessage;
use crate::params::{DetectionClasses, PoseType};
use crate::tf::StampedTransform;

/// Heading of a quaternion (rotation about z), radians.
pub fn yaw(q: &Quaternion) -> f64 {
    (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z))
}

/// The (x, y, yaw) block of a 6x6 row-major pose covariance (x, y, z, roll, pitch, yaw).
fn planar_covariance(c: &[f64; 36]) -> [f64; 9] {
    let idx = [0usize, 1, 5];
    let mut out = [0.0; 9];
    for (a, &i) in idx.iter().enumerate() {
        for (b, &j) in idx.iter().enumerate() {
            out[a * 3 + b] = c[i * 6 + j];
        }
    }
    out
}

/// The transforms of a tf2_msgs/TFMessage, as the buffer takes them. Frame ids lose a
/// leading '/' (tf2 strips it too); a zero or non-finite rotation becomes a non-finite
/// transform, which the buffer drops and counts as invalid.
pub fn transforms(m: &TFMessage) -> Vec<StampedTransform> {
    use nalgebra::{Isometry3, Quaternion as Q, Translation3, UnitQuaternion};
    let strip = |f: &str| f.strip_prefix('/').unwrap_or(f).to_string();
    m.transforms
        .iter()
        .map(|t| {
            let (v, r) = (&t.transform.translation, &t.transform.rotation);
            let q = Q::new(r.w, r.x, r.y, r.z);
            let norm = q.norm();
            let rotation = if norm.is_finite() && norm > 1e-9 {
                UnitQuaternion::from_quaternion(q)
            } else {
                UnitQuaternion::new_unchecked(Q::new(f64::NAN, 0.0, 0.0, 0.0))
            };
            StampedTransform {
                parent: strip(&t.header.frame_id),
                child: strip(&t.child_frame_id),
                stamp: stamp_from_ros(t.header.stamp.sec, t.header.stamp.nanosec),
                transform: Isometry3::from_parts(Translation3::new(v.x, v.y, v.z), rotation),
            }
        })
        .collect()
}

/// A decoded pose message: the pose and its header's frame.
#[derive(Debug, Clone)]
pub struct PoseIn {
    /// The pose (stamp from the header).
    pub pose: Pose,
    /// header.frame_id.
    pub frame_id: String,
}

/// A core pose from a header's stamp and frame, a position, an orientation and (where the
/// message has one) a 6x6 covariance: every pose type's conversion, the direct
/// PoseWithCovarianceStamped walk's included.
fn planar_pose(
    (sec, nanosec): (i32, u32),
    frame_id: &str,
    position: [f64; 2],
    orientation: &Quaternion,
    covariance: Option<&[f64; 36]>,
) -> PoseIn {
    PoseIn {
        pose: Pose {
            stamp: stamp_from_ros(sec, nanosec),
            x: position[0],
            y: position[1],
            yaw: yaw(orientation),
            covariance: covariance.map(planar_covariance),
        },
        frame_id: frame_id.to_owned(),
    }
}

/// A header and a pose with covariance (what PoseWithCovarianceStamped and Odometry share).
fn with_covariance(header: &Header, p: &PoseWithCovariance) -> PoseIn {
    let position = [p.pose.position.x, p.pose.position.y];
    let stamp = (header.stamp.sec, header.stamp.nanosec);
    planar_pose(
        stamp,
        &header.frame_id,
        position,
        &p.pose.orientation,
        Some(&p.covariance),
    )
}

/// A PoseWithCovarianceStamped as a core pose.
pub fn pose_with_covariance(m: &PoseWithCovarianceStamped) -> PoseIn {
    with_covariance(&m.header, &m.pose)
}

/// A PoseStamped as a core pose.
pub fn pose_stamped(m: &PoseStamped) -> PoseIn {
    let position = [m.pose.position.x, m.pose.position.y];
    let stamp = (m.header.stamp.sec, m.header.stamp.nanosec);
    planar_pose(
        stamp,
        &m.header.frame_id,
        position,
        &m.pose.orientation,
        None,
    )
}

/// An Odometry's pose as a core pose.
pub fn odometry(m: &Odometry) -> PoseIn {
    with_covariance(&m.header, &m.pose)
}

/// Decodes a pose payload of the configured type.
pub fn decode_pose(pose_type: PoseType, payload: &[u8]) -> Result<PoseIn, CdrError> {
    Ok(match pose_type {
        PoseType::PoseWithCovarianceStamped => {
            // Read directly (see cdr::pose_with_covariance_stamped): what
            // `pose_with_covariance(&from_cdr(payload)?)` gives.
            let (stamp, frame_id, p, [x, y, z, w], covariance) =
                crate::msgs::cdr::pose_with_covariance_stamped(payload)?;
            let orientation = Quaternion { x, y, z, w };
            planar_pose(
                stamp,
                frame_id,
                [p[0], p[1]],
                &orientation,
                Some(&covariance),
            )
        }
        PoseType::PoseStamped => pose_stamped(&PoseStamped::from_cdr(payload)?),
        PoseType::Odometry => odometry(&Odometry::from_cdr(payload)?),
    })
}

/// A scan and its header's frame (the sensor that took it, see [`crate::router`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ScanIn {
    /// The scan (stamp from the header; its sensor is the router's to set).
    pub scan: Scan,
    /// header.frame_id.
    pub frame_id: String,
}

/// One scan's matches from a MatchedLandmarks payload: what `scan(&from_cdr(payload)?)`
/// gives, read without building the message (see [`crate::msgs::cdr::matched_landmarks`]).
pub fn decode_scan(payload: &[u8]) -> Result<ScanIn, CdrError> {
    let ((sec, nanosec), frame_id, matches) =
        crate::msgs::cdr::matched_landmarks(payload, |landmark_id, observed| Match {
            landmark_id,
            observed,
        })?;
    Ok(ScanIn {
        scan: Scan {
            stamp: stamp_from_ros(sec, nanosec),
            matches,
            sensor: 0,
            detections: Vec::new(),
            frame_only: false,
        },
        frame_id: frame_id.to_owned(),
    })
}

/// One scan's matches and frame.
pub fn scan(m: &MatchedLandmarks) -> ScanIn {
    ScanIn {
        scan: scan_of(m),
        frame_id: m.header.frame_id.clone(),
    }
}

fn scan_of(m: &MatchedLandmarks) -> Scan {
    Scan {
        stamp: stamp_from_ros(m.header.stamp.sec, m.header.stamp.nanosec),
        matches: m
            .matches
            .iter()
            .map(|x| Match {
                landmark_id: x.landmark_id,
                observed: [x.observed.x, x.observed.y, x.observed.z],
            })
            .collect(),
        sensor: 0,
        detections: Vec::new(),
        frame_only: false,
    }
}

/// One scan's raw detections (map_scorer_msgs/Detections) and frame: for the core to
/// associate (`association_source: detections`).
pub fn detections(m: &Detections) -> ScanIn {
    detection_scan(
        &m.header,
        m.detections.iter().map(|d| RawDetection {
            class: LandmarkClass::from_code(d.landmark_class),
            position: [d.position.x, d.position.y, d.position.z],
        }),
    )
}

/// One scan's raw detections from a vision_msgs/Detection3DArray and its frame: each
/// detection's position is its box centre, its class `results[0].hypothesis.class_id`
/// through `classes` (no result: unknown). The array's header gives stamp and frame (a
/// detector stamps one array per sensor frame; the detections' own headers repeat it).
pub fn detection3d_array(m: &Detection3DArray, classes: &DetectionClasses) -> ScanIn {
    detection_scan(
        &m.header,
        m.detections.iter().map(|d| {
            let p = &d.bbox.center.position;
            RawDetection {
                class: d.results.first().map_or(LandmarkClass::Unknown, |r| {
                    classes.class_of(&r.hypothesis.class_id)
                }),
                position: [p.x, p.y, p.z],
            }
        }),
    )
}

/// A scan of raw detections stamped and framed by `header` (its sensor is the router's to
/// set).
fn detection_scan(header: &Header, detections: impl Iterator<Item = RawDetection>) -> ScanIn {
    ScanIn {
        scan: Scan {
            stamp: stamp_from_ros(header.stamp.sec, header.stamp.nanosec),
            matches: Vec::new(),
            sensor: 0,
            detections: detections.collect(),
            frame_only: false,
        },
        frame_id: header.frame_id.clone(),
    }
}

/// The core's associations of one scan as the MatchedLandmarks a localiser would publish:
/// stamped with the scan, in the scan's (sensor) frame.
pub fn matched_landmarks(scan: &AssociatedScan, frame_id: &str) -> MatchedLandmarks {
    MatchedLandmarks {
        header: Header {
            stamp: crate::outputs::ros_time(scan.stamp),
            frame_id: frame_id.to_string(),
        },
        matches: scan
            .matches
            .iter()
            .map(|m| MatchedLandmark {
                landmark_id: m.landmark_id,
                observed: Point {
                    x: m.observed[0],
                    y: m.observed[1],
                    z: m.observed[2],
                },
            })
            .collect(),
    }
}

/// A prior map's landmarks.
pub fn prior_map(m: &LandmarkMap) -> Vec<PriorLandmark> {
    m.landmarks
        .iter()
        .map(|l| PriorLandmark {
            id: l.id,
            class: LandmarkClass::from_code(l.landmark_class),
            position: [l.position.x, l.position.y, l.position.z],
        })
        .collect()
}

/// Reassembles prior maps published in parts (`part` of `parts`, one `header.stamp`). A
/// whole map (`parts` 0 or 1) passes straight through; the parts of one stamp are held until
/// all have come, in any order; a part of a newer stamp abandons an older incomplete map,
/// and parts of a stamp older than the last completed map are ignored. What was abandoned or
/// ignored is counted, never silently lost.
#[derive(Debug, Default, Clone)]
pub struct MapAssembler {
    stamp: Option<crate::core::Stamp>,
    parts: Vec<Option<Vec<PriorLandmark>>>,
    completed: Option<crate::core::Stamp>,
    /// Parts dropped: of an abandoned map, of a stale map, duplicated, or out of range.
    pub dropped_parts: u64,
}

impl MapAssembler {
    /// Whether both would do the same with the same next parts (the drop count aside).
    pub fn same_state(&self, other: &MapAssembler) -> bool {
        self.stamp == other.stamp && self.parts == other.parts && self.completed == other.completed
    }

    /// Takes one message; returns the whole map once it is complete, with its header stamp.
    pub fn push(&mut self, m: &LandmarkMap) -> Option<(Vec<PriorLandmark>, crate::core::Stamp)> {
        let parts = m.parts.max(1) as usize;
        let stamp = crate::core::events::stamp_from_ros(m.header.stamp.sec, m.header.stamp.nanosec);
        if parts == 1 {
            return Some((prior_map(m), stamp));
        }
        let part = m.part as usize;
        if part >= parts || self.completed.is_some_and(|c| stamp <= c) {
            self.dropped_parts += 1;
            return None;
        }
        if self.stamp != Some(stamp) || self.parts.len() != parts {
            if self.stamp.is_some_and(|s| s > stamp) {
                // An older map's part arriving after a newer one started.
                self.dropped_parts += 1;
                return None;
            }
            self.dropped_parts += self.parts.iter().filter(|p| p.is_some()).count() as u64;
            self.stamp = Some(stamp);
            self.parts = vec![None; parts];
        }
        if self.parts[part].is_some() {
            self.dropped_parts += 1;
            return None;
        }
        self.parts[part] = Some(prior_map(m));
        if self.parts.iter().all(Option::is_some) {
            self.completed = self.stamp.take();
            let whole = std::mem::take(&mut self.parts)
                .into_iter()
                .flatten()
                .flatten()
                .collect();
            return Some((whole, stamp));
        }
        None
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Part `part` of `parts` of a map stamped `sec` s (the router's tests use it too).
    pub(crate) fn part(sec: i32, part: u32, parts: u32, ids: &[u64]) -> LandmarkMap {
        LandmarkMap {
            header: crate::msgs::std_msgs::Header {
                stamp: crate::msgs::builtin_interfaces::Time { sec, nanosec: 0 },
                frame_id: "map".into(),
            },
            landmarks: ids
                .iter()
                .map(|&id| crate::msgs::map_scorer_msgs::Landmark {
                    id,
                    ..Default::default()
                })
                .collect(),
            part,
            parts,
        }
    }

    fn ids(map: Option<(Vec<PriorLandmark>, crate::core::Stamp)>) -> Option<Vec<u64>> {
        map.map(|(m, _)| {
            let mut ids: Vec<u64> = m.iter().map(|l| l.id).collect();
            ids.sort_unstable();
            ids
        })
    }

    #[test]
    fn whole_maps_pass_through_and_parts_assemble_in_any_order() {
        let mut a = MapAssembler::default();
        assert_eq!(ids(a.push(&part(1, 0, 0, &[5]))), Some(vec![5]));
        assert_eq!(ids(a.push(&part(1, 0, 1, &[6]))), Some(vec![6]));
        assert_eq!(a.push(&part(2, 2, 3, &[3])), None);
        assert_eq!(a.push(&part(2, 0, 3, &[1])), None);
        assert_eq!(ids(a.push(&part(2, 1, 3, &[2]))), Some(vec![1, 2, 3]));
        assert_eq!(a.dropped_parts, 0);
    }

    #[test]
    fn newer_maps_abandon_older_ones_and_stale_parts_are_counted() {
        let mut a = MapAssembler::default();
        assert_eq!(a.push(&part(2, 0, 2, &[1])), None);
        // A newer map starts: the older incomplete one is abandoned (1 part counted).
        assert_eq!(a.push(&part(3, 1, 2, &[20])), None);
        assert_eq!(a.dropped_parts, 1);
        // The older map's last part comes too late.
        assert_eq!(a.push(&part(2, 1, 2, &[2])), None);
        assert_eq!(a.dropped_parts, 2);
        // Duplicates and out-of-range parts are counted.
        assert_eq!(a.push(&part(3, 1, 2, &[20])), None);
        assert_eq!(a.push(&part(3, 5, 2, &[9])), None);
        assert_eq!(a.dropped_parts, 4);
        assert_eq!(ids(a.push(&part(3, 0, 2, &[10]))), Some(vec![10, 20]));
        // Once a map completed, parts of it or of older stamps are stale.
        assert_eq!(a.push(&part(3, 0, 2, &[10])), None);
        assert_eq!(a.dropped_parts, 5);
    }

    #[test]
    fn yaw_of_a_rotation_about_z() {
        let half = 0.6f64 / 2.0;
        let q = Quaternion {
            x: 0.0,
            y: 0.0,
            z: half.sin(),
            w: half.cos(),
        };
        assert!((yaw(&q) - 0.6).abs() < 1e-12);
        assert_eq!(yaw(&Quaternion::default()), 0.0);
    }

    #[test]
    fn the_planar_block_of_a_pose_covariance() {
        let mut c = [0.0; 36];
        c[0] = 1.0; // xx
        c[7] = 2.0; // yy
        c[35] = 3.0; // yaw yaw
        c[5] = 0.5; // x yaw
        assert_eq!(
            planar_covariance(&c),
            [1.0, 0.0, 0.5, 0.0, 2.0, 0.0, 0.0, 0.0, 3.0]
        );
    }
}
