//! What a scored state looks like to the outside: the `ScoredMap`, the pruned `LandmarkMap`
//! and the `MarkerArray` (the node publishes them, replay writes them into its bag), and the
//! CSV tables replay writes. One place, so that the node and replay show the same thing.

use crate::core::{events::NANOS_PER_SEC, PriorLandmark, Stamp};
use crate::msgs::builtin_interfaces::{Duration, Time};
use crate::msgs::geometry_msgs::{Point, Pose, Quaternion, Vector3};
use crate::msgs::map_scorer_msgs::{Landmark, LandmarkMap, ScoredLandmark, ScoredMap};
use crate::msgs::std_msgs::{ColorRGBA, Header};
use crate::msgs::visualization_msgs::{Marker, MarkerArray};
use crate::pipeline::Snapshot;
use std::fmt::Write as _;

/// The ROS time of a stamp.
pub fn ros_time(stamp: Stamp) -> Time {
    Time {
        sec: stamp.div_euclid(NANOS_PER_SEC) as i32,
        nanosec: stamp.rem_euclid(NANOS_PER_SEC) as u32,
    }
}

fn header(stamp: Stamp, frame: &str) -> Header {
    Header {
        stamp: ros_time(stamp),
        frame_id: frame.to_string(),
    }
}

fn point(p: [f64; 3]) -> Point {
    Point {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

/// The scored map, with `kept` as given (the auto selection, or a prune request's).
pub fn scored_map(
    snapshot: &Snapshot,
    kept: &[bool],
    threshold: Option<f64>,
    stamp: Stamp,
    frame: &str,
) -> ScoredMap {
    let s = &snapshot.summary;
    ScoredMap {
        header: header(stamp, frame),
        landmarks: snapshot
            .rows
            .iter()
            .zip(&snapshot.scores)
            .zip(kept)
            .map(|((r, score), kept)| ScoredLandmark {
                id: r.id,
                landmark_class: r.class.code(),
                position: point(r.position),
                score: *score,
                kept: *kept,
                detections: r.detections.min(u32::MAX as u64) as u32,
                spanned_angle_deg: r.spanned_angle_deg,
                track_length_m: r.track_length_m,
                detection_area_m2: r.detection_area_m2,
                possible_spanned_angle_deg: r.possible_spanned_angle_deg,
                concentration_ratio: r.concentration_ratio,
                distance_observed_m: r.distance_observed_m,
                sessions_observed: r.sessions_observed,
                sessions_exposed: r.sessions_exposed,
                empirical_probability: r.empirical_probability,
            })
            .collect(),
        session_count: s.session_count,
        predictor_names: s.predictor_names.clone(),
        coefficients: s.coefficients.clone(),
        intercept: s.intercept,
        elastic_net_alpha: s.alpha,
        elastic_net_lambda: s.lambda,
        r_squared: s.r_squared,
        threshold: threshold.unwrap_or(f64::NAN),
    }
}

/// The kept landmarks as a prior map the localiser can load.
pub fn pruned_map(snapshot: &Snapshot, kept: &[bool], stamp: Stamp, frame: &str) -> LandmarkMap {
    LandmarkMap {
        header: header(stamp, frame),
        landmarks: snapshot
            .rows
            .iter()
            .zip(kept)
            .filter(|(_, k)| **k)
            .map(|(r, _)| Landmark {
                id: r.id,
                landmark_class: r.class.code(),
                position: point(r.position),
            })
            .collect(),
    }
}

/// Markers for RViz and Foxglove: one SPHERE_LIST per class and kept/discarded (kept green,
/// discarded red), and a text marker with id and score per landmark while the map has at
/// most `text_max` landmarks. The first marker clears what an earlier array drew.
pub fn markers(
    snapshot: &Snapshot,
    kept: &[bool],
    stamp: Stamp,
    frame: &str,
    text_max: usize,
) -> MarkerArray {
    let mut out = vec![Marker {
        header: header(stamp, frame),
        action: Marker::DELETEALL,
        ..Default::default()
    }];
    let green = ColorRGBA {
        r: 0.1,
        g: 0.8,
        b: 0.2,
        a: 1.0,
    };
    let red = ColorRGBA {
        r: 0.9,
        g: 0.15,
        b: 0.1,
        a: 1.0,
    };
    let classes = [
        crate::core::LandmarkClass::Pole,
        crate::core::LandmarkClass::Corner,
        crate::core::LandmarkClass::Unknown,
    ];
    let mut id = 0;
    for class in classes {
        for keep in [true, false] {
            let points: Vec<Point> = snapshot
                .rows
                .iter()
                .zip(kept)
                .filter(|(r, k)| r.class == class && **k == keep)
                .map(|(r, _)| point(r.position))
                .collect();
            if points.is_empty() {
                continue;
            }
            out.push(Marker {
                header: header(stamp, frame),
                ns: format!(
                    "{}_{}",
                    if keep { "kept" } else { "discarded" },
                    class.name()
                ),
                id,
                r#type: Marker::SPHERE_LIST,
                action: Marker::ADD,
                pose: Pose {
                    orientation: Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w: 1.0,
                    },
                    ..Default::default()
                },
                scale: Vector3 {
                    x: 0.6,
                    y: 0.6,
                    z: 0.6,
                },
                color: if keep { green.clone() } else { red.clone() },
                lifetime: Duration::default(),
                points,
                ..Default::default()
            });
            id += 1;
        }
    }
    if snapshot.rows.len() <= text_max {
        for (i, (r, score)) in snapshot.rows.iter().zip(&snapshot.scores).enumerate() {
            out.push(Marker {
                header: header(stamp, frame),
                ns: "labels".into(),
                id: i as i32,
                r#type: Marker::TEXT_VIEW_FACING,
                action: Marker::ADD,
                pose: Pose {
                    position: point([r.position[0], r.position[1], r.position[2] + 1.0]),
                    orientation: Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w: 1.0,
                    },
                },
                scale: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: 0.5,
                },
                color: ColorRGBA {
                    r: 1.0,
                    g: 1.0,
                    b: 1.0,
                    a: 1.0,
                },
                text: format!("{} {:.2}", r.id, score),
                ..Default::default()
            });
        }
    }
    MarkerArray { markers: out }
}

/// The columns of `scored_map.csv`.
pub const SCORED_MAP_COLUMNS: &str = "id,x,y,class,detections,spanned_angle_deg,track_length_m,detection_area_m2,\
possible_spanned_angle_deg,concentration_ratio,cr_x_detections,distance_observed_m,sessions_observed,sessions_exposed,\
empirical_probability,score,kept";

/// `scored_map.csv`: one row per landmark, NaN where undefined.
pub fn scored_map_csv(snapshot: &Snapshot, kept: &[bool]) -> String {
    let mut out = String::with_capacity(snapshot.rows.len() * 160);
    out.push_str(SCORED_MAP_COLUMNS);
    out.push('\n');
    for ((r, score), kept) in snapshot.rows.iter().zip(&snapshot.scores).zip(kept) {
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.id,
            r.position[0],
            r.position[1],
            r.class.name(),
            r.detections,
            r.spanned_angle_deg,
            r.track_length_m,
            r.detection_area_m2,
            r.possible_spanned_angle_deg,
            r.concentration_ratio,
            r.cr_x_detections,
            r.distance_observed_m,
            r.sessions_observed,
            r.sessions_exposed,
            r.empirical_probability,
            score,
            kept
        );
    }
    out
}

/// `pruned_map.csv`: the kept landmarks, readable as a prior map again.
pub fn pruned_map_csv(snapshot: &Snapshot, kept: &[bool]) -> String {
    let landmarks: Vec<PriorLandmark> = snapshot
        .rows
        .iter()
        .zip(kept)
        .filter(|(_, k)| **k)
        .map(|(r, _)| PriorLandmark {
            id: r.id,
            class: r.class,
            position: r.position,
        })
        .collect();
    crate::mapfile::write_prior_map_csv(&landmarks)
}
