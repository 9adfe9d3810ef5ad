//! ROS messages to core events: the one translation every adapter uses (the node on DDS
//! samples, replay on bag payloads), so live and replayed data reach the core identically.

use crate::core::events::stamp_from_ros;
use crate::core::{LandmarkClass, Match, Pose, PriorLandmark, Scan};
use crate::msgs::cdr::CdrError;
use crate::msgs::geometry_msgs::{
    PoseStamped, PoseWithCovariance, PoseWithCovarianceStamped, Quaternion,
};
use crate::msgs::map_scorer_msgs::{LandmarkMap, MatchedLandmarks};
use crate::msgs::nav_msgs::Odometry;
use crate::msgs::std_msgs::Header;
use crate::msgs::RosMessage;
use crate::params::PoseType;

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

/// A decoded pose message: the pose and its header's frame.
pub struct PoseIn {
    /// The pose (stamp from the header).
    pub pose: Pose,
    /// header.frame_id.
    pub frame_id: String,
}

/// A header and a pose with covariance (what PoseWithCovarianceStamped and Odometry share).
fn with_covariance(header: &Header, p: &PoseWithCovariance) -> PoseIn {
    PoseIn {
        pose: Pose {
            stamp: stamp_from_ros(header.stamp.sec, header.stamp.nanosec),
            x: p.pose.position.x,
            y: p.pose.position.y,
            yaw: yaw(&p.pose.orientation),
            covariance: Some(planar_covariance(&p.covariance)),
        },
        frame_id: header.frame_id.clone(),
    }
}

/// A PoseWithCovarianceStamped as a core pose.
pub fn pose_with_covariance(m: &PoseWithCovarianceStamped) -> PoseIn {
    with_covariance(&m.header, &m.pose)
}

/// A PoseStamped as a core pose.
pub fn pose_stamped(m: &PoseStamped) -> PoseIn {
    PoseIn {
        pose: Pose {
            stamp: stamp_from_ros(m.header.stamp.sec, m.header.stamp.nanosec),
            x: m.pose.position.x,
            y: m.pose.position.y,
            yaw: yaw(&m.pose.orientation),
            covariance: None,
        },
        frame_id: m.header.frame_id.clone(),
    }
}

/// An Odometry's pose as a core pose.
pub fn odometry(m: &Odometry) -> PoseIn {
    with_covariance(&m.header, &m.pose)
}

/// Decodes a pose payload of the configured type.
pub fn decode_pose(pose_type: PoseType, payload: &[u8]) -> Result<PoseIn, CdrError> {
    Ok(match pose_type {
        PoseType::PoseWithCovarianceStamped => {
            pose_with_covariance(&PoseWithCovarianceStamped::from_cdr(payload)?)
        }
        PoseType::PoseStamped => pose_stamped(&PoseStamped::from_cdr(payload)?),
        PoseType::Odometry => odometry(&Odometry::from_cdr(payload)?),
    })
}

/// One scan's matches.
pub fn scan(m: &MatchedLandmarks) -> Scan {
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

#[cfg(test)]
mod tests {
    use super::*;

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
