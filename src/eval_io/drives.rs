//! Held-out drives from bags: the odometry, the localiser's matches or the raw detections
//! with their ground truth, and the true pose, as the lab's filter takes them.

use crate::bag::open_bag;
use crate::bag::reader::{read_file, ReadError};
use crate::convert;
use crate::core::events::LandmarkClass;
use crate::eval::association::Detection;
use crate::eval::{Drive, EvalMap, Event};
use crate::msgs::builtin_interfaces;
use crate::msgs::geometry_msgs::{PoseStamped, TwistStamped};
use crate::msgs::map_scorer_msgs::{DetectionSources, Detections, MatchedLandmarks};
use crate::msgs::nav_msgs::Odometry;
use crate::msgs::RosMessage;
use crate::params::{InputParams, PoseType};
use crate::topics::{
    DETECTIONS as DETECTIONS_TOPIC, GROUND_TRUTH_DETECTIONS as DETECTIONS_TRUTH_TOPIC,
    GROUND_TRUTH_POSE as TRUTH_TOPIC, ODOM as ODOM_TOPIC,
};
use anyhow::{bail, Result};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Where a held-out drive's inputs are in its bag.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalTopics {
    /// The localiser's pose and its type.
    pub pose_topic: String,
    /// ...
    pub pose_type: PoseType,
    /// The localiser's matches (`--association localiser`).
    pub matches_topic: String,
    /// Odometry.
    pub odom_topic: String,
    /// Raw detections.
    pub detections_topic: String,
    /// Their ground truth.
    pub detections_truth_topic: String,
    /// The true pose.
    pub truth_topic: String,
    /// The vehicle's frame: matches and detections in another frame are brought into it.
    pub base_frame: String,
    /// The configured mounts, by sensor frame: (x, y) metres and yaw radians in
    /// `base_frame`, for frames the bag's /tf_static does not place.
    pub sensor_mounts: Vec<(String, [f64; 3])>,
}

impl EvalTopics {
    /// The node's input topics (as a node in the root namespace resolves them: the bags'
    /// names) and the simulator's names for the rest.
    pub fn of(input: &InputParams) -> EvalTopics {
        let input = input.in_root_namespace();
        EvalTopics {
            pose_topic: input.pose_topic.clone(),
            pose_type: input.pose_type,
            matches_topic: input.matches_topic.clone(),
            odom_topic: ODOM_TOPIC.into(),
            detections_topic: DETECTIONS_TOPIC.into(),
            detections_truth_topic: DETECTIONS_TRUTH_TOPIC.into(),
            truth_topic: TRUTH_TOPIC.into(),
            base_frame: input.base_frame.clone(),
            sensor_mounts: Vec::new(),
        }
    }

    /// The same with the configured sensors' mounts (those given in the parameters).
    pub fn with_sensors(mut self, sensors: &[crate::core::SensorModel]) -> EvalTopics {
        self.sensor_mounts = sensors
            .iter()
            .filter_map(|s| {
                let [x, y, yaw_deg] = s.mount?;
                Some((s.frame_id.clone(), [x, y, yaw_deg.to_radians()]))
            })
            .collect();
        self
    }
}

/// Where each sensor frame sits in the vehicle frame: the bag's /tf_static first (the chain
/// from `base_frame`), then the configured mounts; a frame neither places is taken for the
/// vehicle's own (the sensor at its origin, as a 360-degree sensor on the roof is).
struct Mounts {
    statics: crate::tf::TransformBuffer,
    configured: Vec<(String, [f64; 3])>,
    base_frame: String,
}

impl Mounts {
    fn of(&self, frame: &str) -> Option<[f64; 3]> {
        if frame.is_empty() || frame == self.base_frame {
            return None;
        }
        if let Ok(t) = self.statics.lookup(&self.base_frame, frame, 0) {
            let (x, y, yaw) = crate::tf::to_planar(&t);
            return Some([x, y, yaw]);
        }
        self.configured
            .iter()
            .find(|(f, _)| f == frame)
            .map(|(_, m)| *m)
    }

    /// A point (x, y) of `frame` in the vehicle frame.
    fn place(&self, frame: &str, x: f64, y: f64) -> (f64, f64) {
        match self.of(frame) {
            None => (x, y),
            Some([mx, my, myaw]) => {
                let (s, c) = myaw.sin_cos();
                (mx + c * x - s * y, my + s * x + c * y)
            }
        }
    }
}

/// Reads the held-out drives.
pub(crate) fn load_drives(
    bags: &[PathBuf],
    map: &EvalMap,
    topics: &EvalTopics,
) -> Result<Vec<Drive>> {
    let index: HashMap<u64, u32> = map
        .ids
        .iter()
        .enumerate()
        .map(|(i, id)| (*id, i as u32))
        .collect();
    bags.iter().map(|b| load_drive(b, &index, topics)).collect()
}

/// The filter's odometry from either type a bag may carry on the odometry topic (read from
/// the channel's schema): the header stamp, the forward speed and the yaw rate.
pub(crate) fn decode_odometry(
    type_name: &str,
    payload: &[u8],
) -> std::result::Result<(builtin_interfaces::Time, f64, f64), String> {
    if type_name == Odometry::ROS_NAME {
        let m = Odometry::from_cdr(payload)
            .map_err(|_| "a nav_msgs/msg/Odometry message does not decode".to_string())?;
        Ok((
            m.header.stamp,
            m.twist.twist.linear.x,
            m.twist.twist.angular.z,
        ))
    } else if type_name == TwistStamped::ROS_NAME {
        let m = TwistStamped::from_cdr(payload)
            .map_err(|_| "a geometry_msgs/msg/TwistStamped message does not decode".to_string())?;
        Ok((m.header.stamp, m.twist.linear.x, m.twist.angular.z))
    } else {
        Err(format!(
            "odometry of type {type_name}: the evaluation reads nav_msgs/msg/Odometry or \
             geometry_msgs/msg/TwistStamped"
        ))
    }
}

/// One held-out drive from a bag: odometry, matches with known ids, ground truth.
pub(crate) fn load_drive(
    path: &Path,
    index: &HashMap<u64, u32>,
    topics: &EvalTopics,
) -> Result<Drive> {
    let input = open_bag(path)?;
    let mut raw: Vec<(i64, Event)> = Vec::new();
    let mut initial_truth: Option<(i64, [f64; 3])> = None;
    let mut initial_pose: Option<(i64, [f64; 3])> = None;
    // DetectionSources by stamp, paired with the Detections of the same stamp afterwards
    // (the two topics need not interleave in the bag).
    let mut truth_by_stamp: HashMap<i64, Vec<i64>> = HashMap::new();
    let (pose_topic, matches_topic) = (topics.pose_topic.as_str(), topics.matches_topic.as_str());
    let mut mounts = Mounts {
        statics: crate::tf::TransformBuffer::default(),
        configured: topics.sensor_mounts.clone(),
        base_frame: topics.base_frame.clone(),
    };
    // The frame of each scan and detections event in `raw` that is not the vehicle's.
    let mut framed: Vec<(usize, String)> = Vec::new();
    for file in &input.files {
        let result = read_file(file, |channel, _, payload| {
            let topic = channel.topic.as_str();
            let bad = |what: &str| {
                format!(
                    "{}: a {what} message on {topic} does not decode",
                    file.display()
                )
            };
            if topic == topics.odom_topic {
                let (stamp, v, omega) = decode_odometry(&channel.type_name, payload)
                    .map_err(|e| format!("{}: {e} on {topic}", file.display()))?;
                let t = crate::core::events::stamp_from_ros(stamp.sec, stamp.nanosec);
                raw.push((t, Event::Odom { t: 0.0, v, omega }));
            } else if topic == topics.truth_topic {
                let m =
                    PoseStamped::from_cdr(payload).map_err(|_| bad("geometry_msgs/PoseStamped"))?;
                let p = convert::pose_stamped(&m).pose;
                if initial_truth.is_none_or(|(t0, _)| p.stamp < t0) {
                    initial_truth = Some((p.stamp, [p.x, p.y, p.yaw]));
                }
                raw.push((
                    p.stamp,
                    Event::Truth {
                        t: 0.0,
                        x: p.x,
                        y: p.y,
                    },
                ));
            } else if topic == pose_topic {
                if let Ok(p) = convert::decode_pose(topics.pose_type, payload) {
                    let p = p.pose;
                    if initial_pose.is_none_or(|(t0, _)| p.stamp < t0) {
                        initial_pose = Some((p.stamp, [p.x, p.y, p.yaw]));
                    }
                }
            } else if topic == matches_topic {
                let m = MatchedLandmarks::from_cdr(payload).map_err(|_| bad("MatchedLandmarks"))?;
                if !m.header.frame_id.is_empty() && m.header.frame_id != mounts.base_frame {
                    framed.push((raw.len(), m.header.frame_id.clone()));
                }
                raw.push(scan_event(&m, index));
            } else if topic == topics.detections_topic {
                let (stamp, event, frame) =
                    decode_detections(payload).ok_or_else(|| bad("Detections"))?;
                if !frame.is_empty() && frame != mounts.base_frame {
                    framed.push((raw.len(), frame));
                }
                raw.push((stamp, event));
            } else if topic == crate::router::TF_STATIC_TOPIC {
                let m = crate::msgs::tf2_msgs::TFMessage::from_cdr(payload)
                    .map_err(|_| bad("tf2_msgs/TFMessage"))?;
                for t in convert::transforms(&m) {
                    mounts.statics.insert(t, true);
                }
            } else if topic == topics.detections_truth_topic {
                let m = DetectionSources::from_cdr(payload).map_err(|_| bad("DetectionSources"))?;
                let t =
                    crate::core::events::stamp_from_ros(m.header.stamp.sec, m.header.stamp.nanosec);
                truth_by_stamp.insert(t, m.source_ids);
            }
            Ok(())
        });
        match result {
            Ok(_) => {}
            Err(ReadError::Rejected(message)) => bail!(message),
            Err(e) => return Err(e.into()),
        }
    }
    if !raw.iter().any(|(_, e)| matches!(e, Event::Odom { .. })) {
        bail!(
            "{}: no odometry on {}: the evaluation's EKF predicts with it (--odom-topic)",
            path.display(),
            topics.odom_topic
        );
    }
    let Some((_, initial)) = initial_truth.or(initial_pose) else {
        bail!(
            "{}: neither {} nor {pose_topic} gives a starting pose (--truth-topic, --pose-topic)",
            path.display(),
            topics.truth_topic
        );
    };
    into_vehicle_frame(&mut raw, framed, &mounts);
    attach_sources(&mut raw, &truth_by_stamp, index);
    let drive = Drive::new(input.name, initial, in_time_order(raw));
    if drive.non_finite_odometry > 0 {
        eprintln!(
            "map_scorer: warning: {}: {} odometry message(s) on {} with a non-finite speed or yaw rate left out",
            path.display(),
            topics.odom_topic,
            drive.non_finite_odometry
        );
    }
    Ok(drive)
}

/// A MatchedLandmarks as a scan event at its stamp: range and bearing of each match whose
/// landmark the evaluation map holds (`index`), in the message's frame.
fn scan_event(m: &MatchedLandmarks, index: &HashMap<u64, u32>) -> (i64, Event) {
    let scan = convert::scan(m).scan;
    let obs = scan
        .matches
        .iter()
        .filter_map(|x| {
            let i = index.get(&x.landmark_id)?;
            let (ox, oy) = (x.observed[0], x.observed[1]);
            Some((*i, ox.hypot(oy), oy.atan2(ox)))
        })
        .collect();
    (scan.stamp, Event::Scan { t: 0.0, obs })
}

/// The events of `raw` that `framed` names (index, sensor frame), brought from their sensor's
/// frame into the vehicle's: the filter's ranges and bearings are from the vehicle's origin.
fn into_vehicle_frame(raw: &mut [(i64, Event)], framed: Vec<(usize, String)>, mounts: &Mounts) {
    for (i, frame) in framed {
        match &mut raw[i].1 {
            Event::Scan { obs, .. } => {
                for (_, range, bearing) in obs.iter_mut() {
                    let (s, c) = bearing.sin_cos();
                    let (x, y) = mounts.place(&frame, *range * c, *range * s);
                    (*range, *bearing) = (x.hypot(y), y.atan2(x));
                }
            }
            Event::Detections { detections, .. } => {
                for d in detections.iter_mut() {
                    let (s, c) = d.bearing.sin_cos();
                    let (x, y) = mounts.place(&frame, d.range * c, d.range * s);
                    *d = Detection::from_point(d.class, x, y);
                }
            }
            _ => {}
        }
    }
}

/// The events in stamp order, timed in seconds from the first.
pub(crate) fn in_time_order(mut raw: Vec<(i64, Event)>) -> Vec<Event> {
    raw.sort_by_key(|(t, _)| *t);
    let t0 = raw.first().map_or(0, |(t, _)| *t);
    raw.into_iter()
        .map(|(t, mut e)| {
            let secs = (t - t0) as f64 * 1e-9;
            match &mut e {
                Event::Odom { t, .. }
                | Event::Scan { t, .. }
                | Event::Detections { t, .. }
                | Event::Truth { t, .. } => *t = secs,
            }
            e
        })
        .collect()
}

/// A Detections message as (stamp, an event without sources, its frame): positions in its
/// frame as range and bearing, classes by their codes; None when it does not decode.
pub(crate) fn decode_detections(payload: &[u8]) -> Option<(i64, Event, String)> {
    let m = Detections::from_cdr(payload).ok()?;
    let t = crate::core::events::stamp_from_ros(m.header.stamp.sec, m.header.stamp.nanosec);
    let detections = m
        .detections
        .iter()
        .map(|d| {
            let class = LandmarkClass::from_code(d.landmark_class);
            Detection::from_point(class, d.position.x, d.position.y)
        })
        .collect();
    let event = Event::Detections {
        t: 0.0,
        detections,
        sources: None,
    };
    Some((t, event, m.header.frame_id))
}

/// Gives each scan's detections the true sources of the DetectionSources of the same stamp:
/// prior-map ids as indices into the evaluation map (-1, and ids the map does not hold, as
/// None). A scan without truth, or with a list of another length, keeps `sources: None`.
pub(crate) fn attach_sources(
    raw: &mut [(i64, Event)],
    truth_by_stamp: &HashMap<i64, Vec<i64>>,
    index: &HashMap<u64, u32>,
) {
    for (stamp, event) in raw.iter_mut() {
        if let Event::Detections {
            detections,
            sources,
            ..
        } = event
        {
            *sources = truth_by_stamp
                .get(stamp)
                .filter(|ids| ids.len() == detections.len())
                .map(|ids| {
                    ids.iter()
                        .map(|&id| {
                            u64::try_from(id)
                                .ok()
                                .and_then(|id| index.get(&id).copied())
                        })
                        .collect()
                });
        }
    }
}
