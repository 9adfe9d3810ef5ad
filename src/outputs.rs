//! What a scored state looks like to the outside: the `ScoredMap`, the pruned `LandmarkMap`
//! and the `MarkerArray` (the node publishes them, replay writes them into its bag), and the
//! CSV tables replay writes. One place, so that the node and replay show the same thing.

use crate::core::{events::NANOS_PER_SEC, LandmarkPredictors, PriorLandmark, Stamp};
use crate::msgs::builtin_interfaces::{Duration, Time};
use crate::msgs::geometry_msgs::{Point, Pose, Quaternion, Vector3};
use crate::msgs::map_scorer_msgs::{Landmark, LandmarkMap, ScoredLandmark, ScoredMap};
use crate::msgs::std_msgs::{ColorRGBA, Header};
use crate::msgs::visualization_msgs::{Marker, MarkerArray};
use crate::persistence::Persistence;
use crate::pipeline::{ScoredCandidates, ScoredTable};
use crate::selection::Decision;
use crate::tables::{write_csv, CandidateColumns, ScoredMapRow};
pub use crate::tables::{CANDIDATE_MAP_COLUMNS, SCORED_MAP_COLUMNS};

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

/// The scored map, with the decisions of the selection in force.
pub fn scored_map(table: &ScoredTable, stamp: Stamp, frame: &str) -> ScoredMap {
    let s = &table.summary;
    ScoredMap {
        header: header(stamp, frame),
        landmarks: table
            .rows
            .iter()
            .zip(&table.scores)
            .zip(&table.decisions)
            .zip(&table.persistence)
            .map(|(((r, score), decision), persistence)| ScoredLandmark {
                id: r.id,
                landmark_class: r.class.code(),
                position: point(r.position),
                score: *score,
                kept: decision.kept(),
                decision: decision.code(),
                persistence_probability: persistence.probability,
                sessions_since_observed: persistence.sessions_since_observed,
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
        threshold: s.threshold.unwrap_or(f64::NAN),
        part: 0,
        parts: 1,
    }
}

fn landmark(r: &LandmarkPredictors) -> Landmark {
    Landmark {
        id: r.id,
        landmark_class: r.class.code(),
        position: point(r.position),
    }
}

/// The kept landmarks as a prior map the localiser can load.
pub fn pruned_map(table: &ScoredTable, stamp: Stamp, frame: &str) -> LandmarkMap {
    LandmarkMap {
        header: header(stamp, frame),
        landmarks: table
            .rows
            .iter()
            .zip(&table.kept)
            .filter(|(_, k)| **k)
            .map(|(r, _)| landmark(r))
            .collect(),
        part: 0,
        parts: 1,
    }
}

/// Markers for RViz and Foxglove: one SPHERE_LIST per class and decision group (kept green,
/// re-admitted for coverage blue, pinned by an operator amber, discarded red; candidates, new
/// landmarks, in their own colours: proposed cyan, added white), and a text marker with id
/// and score per landmark while the map has at most `text_max` landmarks. The first marker
/// clears what an earlier array drew.
pub fn markers(table: &ScoredTable, stamp: Stamp, frame: &str, text_max: usize) -> MarkerArray {
    let order: Vec<usize> = (0..table.rows.len()).collect();
    MarkerArray {
        markers: markers_in(table, stamp, frame, text_max, &order, usize::MAX),
    }
}

/// The markers of [`markers`], rows taken in `order`, sphere lists of at most `list_max`
/// points.
fn markers_in(
    table: &ScoredTable,
    stamp: Stamp,
    frame: &str,
    text_max: usize,
    order: &[usize],
    list_max: usize,
) -> Vec<Marker> {
    let mut out = vec![Marker {
        header: header(stamp, frame),
        action: Marker::DELETEALL,
        ..Default::default()
    }];
    let colour = |r, g, b| ColorRGBA { r, g, b, a: 1.0 };
    // Kept by score (or the cap) green, re-admitted for coverage blue, pinned by an
    // operator amber, judged vanished (persistence) purple, discarded otherwise (by score,
    // pin, or no longer in the map) red.
    let groups = [
        ("kept", colour(0.1, 0.8, 0.2)),
        ("kept_coverage", colour(0.15, 0.45, 0.95)),
        ("kept_operator", colour(1.0, 0.7, 0.0)),
        ("vanished", colour(0.6, 0.2, 0.8)),
        ("discarded", colour(0.9, 0.15, 0.1)),
        ("proposed", colour(0.0, 0.9, 0.9)),
        ("added", colour(1.0, 1.0, 1.0)),
    ];
    let group_of = |d: Decision| match d {
        Decision::KeptScore | Decision::KeptCap => "kept",
        Decision::KeptCoverage => "kept_coverage",
        Decision::KeptOperator => "kept_operator",
        Decision::DroppedVanished => "vanished",
        Decision::Proposed => "proposed",
        Decision::Added => "added",
        _ => "discarded",
    };
    let classes = [
        crate::core::LandmarkClass::Pole,
        crate::core::LandmarkClass::Corner,
        crate::core::LandmarkClass::Unknown,
    ];
    let mut id = 0;
    for class in classes {
        for (group, color) in &groups {
            let points: Vec<Point> = order
                .iter()
                .filter(|&&i| {
                    table.rows[i].class == class && group_of(table.decisions[i]) == *group
                })
                .map(|&i| point(table.rows[i].position))
                .collect();
            for points in points.chunks(list_max.max(1)) {
                out.push(Marker {
                    header: header(stamp, frame),
                    ns: format!("{group}_{}", class.name()),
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
                    color: color.clone(),
                    lifetime: Duration::default(),
                    points: points.to_vec(),
                    ..Default::default()
                });
                id += 1;
            }
        }
    }
    if table.rows.len() <= text_max {
        for &i in order {
            let (r, score) = (&table.rows[i], table.scores[i]);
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
    out
}

/// Side of the square tiles that parts are cut along, metres.
pub const TILE_M: f64 = 50.0;
/// Serialized CDR size of one `ScoredLandmark` (fixed: it holds no string or sequence).
pub const SCORED_LANDMARK_BYTES: usize = 144;
/// Serialized CDR size of one `Landmark`.
pub const LANDMARK_BYTES: usize = 40;
/// Room left in each part for the header, the model fields and the sequence lengths.
const PART_OVERHEAD_BYTES: usize = 1024;

/// Row indices in tile order: by square tile of [`TILE_M`] (row-major), then by id, so that
/// consecutive rows, and therefore each part, cover a compact area.
pub fn tile_order(table: &ScoredTable) -> Vec<usize> {
    let tile = |v: f64| {
        let t = (v / TILE_M).floor();
        if t.is_finite() {
            t as i64
        } else {
            i64::MAX
        }
    };
    let mut order: Vec<usize> = (0..table.rows.len()).collect();
    order.sort_by_key(|&i| {
        let r = &table.rows[i];
        (tile(r.position[1]), tile(r.position[0]), r.id)
    });
    order
}

/// Items of `item_bytes` each that fit in one part of `part_bytes`.
fn per_part(part_bytes: usize, item_bytes: usize) -> usize {
    (part_bytes.saturating_sub(PART_OVERHEAD_BYTES) / item_bytes).max(1)
}

/// `order` cut into runs of `chunk`: at least one run, empty for an empty map.
fn runs(order: &[usize], chunk: usize) -> Vec<&[usize]> {
    if order.is_empty() {
        vec![order]
    } else {
        order.chunks(chunk).collect()
    }
}

/// The scored map cut into parts of at most about `part_bytes` bytes each, in `order` (the
/// rows in [`tile_order`], computed once for all the outputs of a publication): every part
/// carries the header and the model fields, `part` and `parts` tell the reassembly. An
/// empty map is one part without landmarks.
pub fn scored_map_parts(
    table: &ScoredTable,
    stamp: Stamp,
    frame: &str,
    order: &[usize],
    part_bytes: usize,
) -> Vec<ScoredMap> {
    let mut whole = scored_map(table, stamp, frame);
    let mut landmarks: Vec<Option<ScoredLandmark>> = std::mem::take(&mut whole.landmarks)
        .into_iter()
        .map(Some)
        .collect();
    let runs = runs(order, per_part(part_bytes, SCORED_LANDMARK_BYTES));
    let parts = runs.len();
    runs.into_iter()
        .enumerate()
        .map(|(p, run)| ScoredMap {
            landmarks: run.iter().filter_map(|&i| landmarks[i].take()).collect(),
            part: p as u32,
            parts: parts as u32,
            // `whole` holds no landmarks any more: the header and model fields only.
            ..whole.clone()
        })
        .collect()
}

/// The pruned map (the kept landmarks) cut into parts like [`scored_map_parts`].
pub fn pruned_map_parts(
    table: &ScoredTable,
    stamp: Stamp,
    frame: &str,
    order: &[usize],
    part_bytes: usize,
) -> Vec<LandmarkMap> {
    let order: Vec<usize> = order.iter().copied().filter(|&i| table.kept[i]).collect();
    let runs = runs(&order, per_part(part_bytes, LANDMARK_BYTES));
    let parts = runs.len();
    runs.into_iter()
        .enumerate()
        .map(|(p, run)| LandmarkMap {
            header: header(stamp, frame),
            landmarks: run.iter().map(|&i| landmark(&table.rows[i])).collect(),
            part: p as u32,
            parts: parts as u32,
        })
        .collect()
}

/// About how many bytes a marker takes serialized.
fn marker_bytes(m: &Marker) -> usize {
    320 + m.ns.len() + m.text.len() + m.header.frame_id.len() + 24 * m.points.len()
}

/// The markers of [`markers`] spread over several arrays of at most about `part_bytes` bytes
/// each (a sphere list longer than that is split into several, in tile order). The first
/// array starts with the DELETEALL; RViz and Foxglove accumulate the rest by namespace and id.
pub fn marker_parts(
    table: &ScoredTable,
    stamp: Stamp,
    frame: &str,
    text_max: usize,
    order: &[usize],
    part_bytes: usize,
) -> Vec<MarkerArray> {
    let all = markers_in(
        table,
        stamp,
        frame,
        text_max,
        order,
        per_part(part_bytes, 24),
    );
    let mut arrays: Vec<MarkerArray> = Vec::new();
    let mut size = 0;
    for m in all {
        let b = marker_bytes(&m);
        match arrays.last_mut() {
            Some(a) if size + b <= part_bytes => a.markers.push(m),
            _ => {
                arrays.push(MarkerArray { markers: vec![m] });
                size = 0;
            }
        }
        size += b;
    }
    arrays
}

/// One landmark's (or candidate's) row of scored_map.csv.
fn scored_map_row<'a>(
    r: &'a LandmarkPredictors,
    score: f64,
    decision: Decision,
    persistence: &Persistence,
) -> ScoredMapRow<'a> {
    ScoredMapRow {
        id: r.id,
        x: r.position[0],
        y: r.position[1],
        class: r.class.name(),
        detections: r.detections,
        spanned_angle_deg: r.spanned_angle_deg,
        track_length_m: r.track_length_m,
        detection_area_m2: r.detection_area_m2,
        possible_spanned_angle_deg: r.possible_spanned_angle_deg,
        concentration_ratio: r.concentration_ratio,
        cr_x_detections: r.cr_x_detections,
        distance_observed_m: r.distance_observed_m,
        sessions_observed: r.sessions_observed,
        sessions_exposed: r.sessions_exposed,
        empirical_probability: r.empirical_probability,
        score,
        kept: decision.kept(),
        decision: decision.name(),
        persistence_probability: persistence.probability,
        sessions_since_observed: persistence.sessions_since_observed,
    }
}

/// `scored_map.csv`: one row per landmark, NaN where undefined.
pub fn scored_map_csv(table: &ScoredTable) -> String {
    let rows = table
        .rows
        .iter()
        .zip(&table.scores)
        .zip(&table.decisions)
        .zip(&table.persistence)
        .map(|(((r, score), decision), persistence)| {
            scored_map_row(r, *score, *decision, persistence)
        });
    write_csv(SCORED_MAP_COLUMNS, rows)
}

/// `candidate_map.csv`: one row per live candidate, NaN where undefined: scored_map.csv's
/// columns, then the candidate's own.
pub fn candidate_map_csv(candidates: &ScoredCandidates) -> String {
    let rows = candidates
        .rows
        .iter()
        .zip(&candidates.scores)
        .zip(&candidates.decisions)
        .map(|((c, score), decision)| {
            (
                scored_map_row(&c.predictors, *score, *decision, &c.persistence),
                CandidateColumns {
                    detection_rate: c.detection_rate,
                    shadowed_by: c.shadowed_by,
                },
            )
        });
    write_csv(CANDIDATE_MAP_COLUMNS, rows)
}

/// `pruned_map.csv`: the kept landmarks, readable as a prior map again.
pub fn pruned_map_csv(table: &ScoredTable) -> String {
    let landmarks: Vec<PriorLandmark> = table
        .rows
        .iter()
        .zip(&table.kept)
        .filter(|(_, k)| **k)
        .map(|(r, _)| PriorLandmark {
            id: r.id,
            class: r.class,
            position: r.position,
        })
        .collect();
    crate::mapfile::write_prior_map_csv(&landmarks)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{LandmarkClass, LandmarkPredictors};
    use crate::msgs::RosMessage;
    use crate::pipeline::ModelSummary;

    /// `n` landmarks on a jittered grid 3 m apart, scores falling with the id.
    fn table(n: usize) -> ScoredTable {
        let side = (n as f64).sqrt().ceil() as usize;
        let rows: Vec<LandmarkPredictors> = (0..n)
            .map(|i| LandmarkPredictors {
                id: (i as u64 * 7919) % 1_000_003,
                class: if i % 3 == 0 {
                    LandmarkClass::Corner
                } else {
                    LandmarkClass::Pole
                },
                position: [
                    (i % side) as f64 * 3.0 + (i % 7) as f64 * 0.1,
                    (i / side) as f64 * 3.0 - 400.0,
                    0.5,
                ],
                in_latest_map: true,
                detections: i as u64,
                spanned_angle_deg: 10.0,
                track_length_m: 1.0,
                detection_area_m2: 2.0,
                possible_spanned_angle_deg: 30.0,
                concentration_ratio: 0.1,
                cr_x_detections: 0.1 * i as f64,
                distance_observed_m: 5.0,
                sessions_observed: 1,
                sessions_exposed: 2,
                empirical_probability: 0.5,
            })
            .collect();
        ScoredTable {
            scores: (0..n).map(|i| 1.0 - i as f64 / n as f64).collect(),
            kept: (0..n).map(|i| i % 4 != 0 && i % 5 != 4).collect(),
            decisions: (0..n)
                .map(|i| match (i % 4, i % 5) {
                    (0, _) => Decision::DroppedScore,
                    (_, 4) => Decision::DroppedVanished,
                    (1, _) => Decision::KeptScore,
                    (2, _) => Decision::KeptCoverage,
                    _ => Decision::KeptOperator,
                })
                .collect(),
            persistence: (0..n)
                .map(|i| crate::model::persistence::Persistence {
                    probability: if i % 5 == 4 { 0.1 } else { 0.97 },
                    sessions_since_observed: (i % 5) as u32,
                })
                .collect(),
            selection: Default::default(),
            fitted_model: true,
            summary: ModelSummary {
                session_count: 3,
                predictor_names: vec!["detections".into(), "spanned_angle".into()],
                coefficients: vec![0.5, -0.25],
                intercept: 0.6,
                alpha: 0.5,
                lambda: 0.01,
                r_squared: 0.7,
                threshold: Some(0.3),
                selection: "test".into(),
                ignored_peaks: Vec::new(),
                labelled: n,
                warnings: Vec::new(),
            },
            fitted: crate::model::FittedScore {
                predictors: Vec::new(),
                mean: Vec::new(),
                std: Vec::new(),
                fit: None,
                label_mean: 0.5,
            },
            rows,
        }
    }

    #[test]
    fn the_csv_tables_are_the_hand_formatted_text() {
        // The text the tables had when they were written with format!: other tools and
        // byte-for-byte tests read it, so the csv crate must not change a byte.
        let mut s = table(40);
        s.rows[1].empirical_probability = f64::NAN;
        s.rows[2].concentration_ratio = f64::INFINITY;
        s.rows[3].position = [1e-7, -1e21, 0.1 + 0.2];
        s.rows[4].track_length_m = f64::NEG_INFINITY;
        s.scores[5] = -0.0;
        s.scores[6] = 1.0 / 3.0;
        s.persistence[7].probability = f64::NAN;
        let mut want = format!("{SCORED_MAP_COLUMNS}\n");
        for (((r, score), decision), persistence) in s
            .rows
            .iter()
            .zip(&s.scores)
            .zip(&s.decisions)
            .zip(&s.persistence)
        {
            want.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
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
                decision.kept(),
                decision.name(),
                if persistence.probability.is_nan() {
                    "NaN".to_string()
                } else {
                    persistence.probability.to_string()
                },
                persistence.sessions_since_observed
            ));
        }
        assert_eq!(scored_map_csv(&s), want);
        let mut want = String::from("id,x,y,z,class\n");
        for (r, _) in s.rows.iter().zip(&s.kept).filter(|(_, k)| **k) {
            let p = r.position;
            let class = r.class.name();
            want.push_str(&format!("{},{},{},{},{class}\n", r.id, p[0], p[1], p[2]));
        }
        assert_eq!(pruned_map_csv(&s), want);
        let empty = table(0);
        assert_eq!(scored_map_csv(&empty), format!("{SCORED_MAP_COLUMNS}\n"));
    }

    #[test]
    fn candidate_map_csv_is_scored_map_csv_then_the_candidates_columns() {
        let s = table(3);
        let candidates = ScoredCandidates {
            rows: s
                .rows
                .iter()
                .zip(&s.persistence)
                .enumerate()
                .map(|(i, (r, p))| crate::core::CandidateRow {
                    id: r.id,
                    class: r.class,
                    position: [r.position[0], r.position[1]],
                    sessions_detected: 3,
                    predictors: *r,
                    persistence: *p,
                    detection_rate: [0.25, f64::NAN, 1.0 / 3.0][i],
                    shadowed_by: (i == 2).then_some(1017),
                    proposed: i == 0,
                })
                .collect(),
            scores: s.scores.clone(),
            decisions: vec![Decision::Proposed, Decision::Unknown, Decision::Added],
        };
        let scored = scored_map_csv(&ScoredTable {
            decisions: candidates.decisions.clone(),
            ..s
        });
        let extra = ["0.25,", "NaN,", "0.3333333333333333,1017"];
        let want: String = std::iter::once(format!("{CANDIDATE_MAP_COLUMNS}\n"))
            .chain(
                scored
                    .lines()
                    .skip(1)
                    .zip(extra)
                    .map(|(row, extra)| format!("{row},{extra}\n")),
            )
            .collect();
        assert_eq!(candidate_map_csv(&candidates), want);
    }

    #[test]
    fn fixed_sizes_are_what_cdr_writes() {
        let one = |l: Vec<ScoredLandmark>| ScoredMap {
            landmarks: l,
            ..Default::default()
        };
        let with = one(vec![ScoredLandmark::default(); 3]).to_cdr().len();
        let without = one(vec![ScoredLandmark::default(); 1]).to_cdr().len();
        assert_eq!((with - without) / 2, SCORED_LANDMARK_BYTES);
        let map = |n| LandmarkMap {
            landmarks: vec![Landmark::default(); n],
            ..Default::default()
        };
        assert_eq!(
            (map(3).to_cdr().len() - map(1).to_cdr().len()) / 2,
            LANDMARK_BYTES
        );
    }

    #[test]
    fn parts_are_bounded_and_reassemble_into_the_whole_map() {
        for (n, part_bytes) in [
            (0, 32768),
            (1, 32768),
            (200, 32768),
            (10_000, 32768),
            (5_000, 4096),
        ] {
            let s = table(n);
            let stamp = 1_700_000_000_123_456_789;
            let whole = scored_map(&s, stamp, "map");
            let order = tile_order(&s);
            let parts = scored_map_parts(&s, stamp, "map", &order, part_bytes);
            assert!(!parts.is_empty());
            let mut got = Vec::new();
            for (k, p) in parts.iter().enumerate() {
                assert!(p.to_cdr().len() <= part_bytes, "{n}: part {k} too big");
                assert_eq!((p.part as usize, p.parts as usize), (k, parts.len()));
                assert_eq!(p.header, whole.header);
                assert_eq!(p.coefficients, whole.coefficients);
                assert_eq!(p.session_count, whole.session_count);
                got.extend(p.landmarks.iter().cloned());
            }
            let key = |l: &ScoredLandmark| l.id;
            let mut want = whole.landmarks.clone();
            want.sort_by_key(key);
            got.sort_by_key(key);
            // Debug text: persistence_probability is NaN, which `==` never matches.
            assert_eq!(
                format!("{got:?}"),
                format!("{want:?}"),
                "{n} landmarks in {} parts",
                parts.len()
            );
            if n == 10_000 {
                // 10k landmarks of 144 bytes in parts of 32 KiB.
                assert_eq!(parts.len(), 10_000usize.div_ceil((32768 - 1024) / 144));
            }

            let pruned = pruned_map_parts(&s, stamp, "map", &order, part_bytes);
            let mut got: Vec<u64> = Vec::new();
            for (k, p) in pruned.iter().enumerate() {
                assert!(p.to_cdr().len() <= part_bytes);
                assert_eq!((p.part as usize, p.parts as usize), (k, pruned.len()));
                got.extend(p.landmarks.iter().map(|l| l.id));
            }
            got.sort_unstable();
            let mut want: Vec<u64> = pruned_map(&s, stamp, "map")
                .landmarks
                .iter()
                .map(|l| l.id)
                .collect();
            want.sort_unstable();
            assert_eq!(got, want);

            let arrays = marker_parts(&s, stamp, "map", 2000, &order, part_bytes);
            let whole_markers = markers(&s, stamp, "map", 2000);
            assert_eq!(arrays[0].markers[0].action, Marker::DELETEALL);
            let mut points = 0;
            let mut texts = 0;
            let mut seen = std::collections::BTreeSet::new();
            for a in &arrays {
                assert!(a.to_cdr().len() <= part_bytes.max(4096));
                for m in &a.markers {
                    points += m.points.len();
                    texts += usize::from(m.r#type == Marker::TEXT_VIEW_FACING);
                    if m.action == Marker::ADD {
                        assert!(seen.insert((m.ns.clone(), m.id)), "marker ids repeat");
                    }
                }
            }
            let want_points: usize = whole_markers.markers.iter().map(|m| m.points.len()).sum();
            assert_eq!(points, want_points);
            assert_eq!(texts, if n <= 2000 { n } else { 0 });
        }
    }

    #[test]
    fn markers_colour_each_decision_group_apart() {
        // The test table cycles dropped, kept by score, kept for coverage, kept by an
        // operator, and every fifth vanished: five groups per class, each its own namespace
        // and colour; two poles turned into candidates (proposed, added) add two more.
        let mut s = table(40);
        let poles: Vec<usize> = (0..s.rows.len())
            .filter(|&i| s.rows[i].class == LandmarkClass::Pole)
            .collect();
        for (&i, d) in poles
            .iter()
            .rev()
            .zip([Decision::Proposed, Decision::Added])
        {
            s.decisions[i] = d;
            s.kept[i] = d.kept();
        }
        let m = markers(&s, 0, "map", 0);
        let lists: Vec<&Marker> = m
            .markers
            .iter()
            .filter(|m| m.r#type == Marker::SPHERE_LIST)
            .collect();
        let namespaces: std::collections::BTreeSet<&str> =
            lists.iter().map(|m| m.ns.as_str()).collect();
        for ns in [
            "kept_pole",
            "kept_coverage_pole",
            "kept_operator_pole",
            "vanished_pole",
            "discarded_pole",
            "proposed_pole",
            "added_pole",
        ] {
            assert!(namespaces.contains(ns), "{namespaces:?}");
        }
        let colours: std::collections::BTreeSet<String> = lists
            .iter()
            .filter(|m| m.ns.ends_with("_pole"))
            .map(|m| format!("{:?}", m.color))
            .collect();
        assert_eq!(colours.len(), 7);
        let points: usize = lists
            .iter()
            .filter(|m| m.ns == "kept_coverage_pole" || m.ns == "kept_coverage_corner")
            .map(|m| m.points.len())
            .sum();
        let want = s
            .decisions
            .iter()
            .filter(|d| **d == Decision::KeptCoverage)
            .count();
        assert_eq!(points, want);
    }

    #[test]
    fn parts_cover_compact_areas() {
        // 10k landmarks over ~300 m x 300 m in parts of 264: each part spans few tiles.
        let s = table(10_000);
        let parts = scored_map_parts(&s, 0, "map", &tile_order(&s), 32768);
        for p in &parts {
            let rows: std::collections::BTreeSet<i64> = p
                .landmarks
                .iter()
                .map(|l| (l.position.y / TILE_M).floor() as i64)
                .collect();
            assert!(rows.len() <= 2, "a part spans {} tile rows", rows.len());
        }
    }
}
