//! The entries of the parameter table, in the order the node declares them.

use super::values::*;
use super::{Access, ParamValue, Parameter, RosType};
use crate::core::LabelMode;
use crate::params::{
    as_f64, as_list, as_str, as_u64, DetectionClasses, DetectionsType, Params, ParamsError,
};
use serde_yaml_ng::Value;

/// An entry read at start-up only.
const fn start_up(
    name: &'static str,
    ros_type: RosType,
    unit: Option<&'static str>,
    description: &'static str,
    setter: fn(&mut Params, &str, &Value) -> Result<(), ParamsError>,
    getter: fn(&Params) -> ParamValue,
) -> Parameter {
    Parameter {
        name,
        ros_type,
        unit,
        description,
        access: Access::StartUp,
        range: None,
        setter,
        getter,
    }
}

/// An entry that may change while the node runs: the selection's and the outputs' (a
/// change re-applies the selection to the latest scores and republishes).
const fn run_time(
    name: &'static str,
    ros_type: RosType,
    unit: Option<&'static str>,
    description: &'static str,
    setter: fn(&mut Params, &str, &Value) -> Result<(), ParamsError>,
    getter: fn(&Params) -> ParamValue,
) -> Parameter {
    Parameter {
        access: Access::RunTime,
        ..start_up(name, ros_type, unit, description, setter, getter)
    }
}

use ParamValue::{Bool, Double, DoubleArray, Integer, String as Text, StringArray};

/// Every parameter, in the order the node declares them (the order clients list them in).
pub static PARAMETERS: &[Parameter] = &[
    // ---- the scoring core ----
    start_up(
        "map_frame",
        RosType::String,
        None,
        "Frame of the prior map and of the vehicle poses.",
        |p, n, v| {
            p.core.map_frame = as_str(n, v)?.to_string();
            Ok(())
        },
        |p| Text(p.core.map_frame.clone()),
    ),
    start_up(
        "match_pose_tolerance_s",
        RosType::Double,
        Some("s"),
        "A match uses the pose at its stamp, or interpolates two poses this close to it.",
        |p, n, v| {
            p.core.match_pose_tolerance_s = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.match_pose_tolerance_s),
    ),
    start_up(
        "late_pose_wait_s",
        RosType::Double,
        Some("s"),
        "Reorder horizon in stamp time: later matches and poses are dropped.",
        |p, n, v| {
            p.core.late_pose_wait_s = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.late_pose_wait_s),
    ),
    start_up(
        "bearing_bin_deg",
        RosType::Double,
        Some("deg"),
        "Width of a bearing bin around a landmark; must divide 360.",
        |p, n, v| {
            p.core.bearing_bin_deg = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.bearing_bin_deg),
    ),
    start_up(
        "neighbour_radius_m",
        RosType::Double,
        Some("m"),
        "Radius of the concentration ratio's neighbourhood.",
        |p, n, v| {
            p.core.neighbour_radius_m = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.neighbour_radius_m),
    ),
    start_up(
        "trajectory_radius_m",
        RosType::Double,
        Some("m"),
        "The trajectory within this radius counts for the possible spanned angle and exposure.",
        |p, n, v| {
            p.core.trajectory_radius_m = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.trajectory_radius_m),
    ),
    start_up(
        "sensors",
        RosType::StringArray,
        None,
        "Sensors whose footprints decide what a scan could see (family N.*); none: 360 deg within trajectory_radius_m.",
        |p, n, v| {
            let names = as_list(n, v, "a list of sensor names")?
                .iter()
                .map(|x| as_str(n, x).map(str::to_string))
                .collect::<Result<Vec<_>, _>>()?;
            p.set_sensor_names(names);
            Ok(())
        },
        |p| StringArray(p.core.sensors.iter().map(|s| s.name.clone()).collect()),
    ),
    start_up(
        "trail_spacing_m",
        RosType::Double,
        Some("m"),
        "Spacing of each session's decimated trail.",
        |p, n, v| {
            p.core.trail_spacing_m = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.trail_spacing_m),
    ),
    start_up(
        "observe_gap_s",
        RosType::Double,
        Some("s"),
        "Detections further apart than this add no driven distance (the baseline score).",
        |p, n, v| {
            p.core.observe_gap_s = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.observe_gap_s),
    ),
    start_up(
        "label_mode",
        RosType::String,
        None,
        "Label = sessions observed / sessions exposed (\"exposed\") or / all sessions (\"all\").",
        set_label_mode,
        |p| {
            Text(match p.core.label_mode {
                LabelMode::Exposed => "exposed".into(),
                LabelMode::All => "all".into(),
            })
        },
    ),
    start_up(
        "session_gap_s",
        RosType::Double,
        Some("s"),
        "A gap in pose stamps longer than this ends a session.",
        |p, n, v| {
            p.core.session_gap_s = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.session_gap_s),
    ),
    start_up(
        "state_dir",
        RosType::String,
        None,
        "Directory of the state store; \"\" = none (then --state DIR is required).",
        |p, n, v| {
            p.core.state_dir = optional_path(n, v)?;
            Ok(())
        },
        |p| path_text(p.core.state_dir.as_deref()),
    ),
    start_up(
        "vehicle_id",
        RosType::String,
        None,
        "The vehicle driving (\"\" = unnamed): recorded with every session and part of its key, so that fleet states merge (map_scorer state merge).",
        |p, n, v| {
            p.core.vehicle_id = as_str(n, v)?.to_string();
            Ok(())
        },
        |p| Text(p.core.vehicle_id.clone()),
    ),
    // ---- the score model ----
    start_up(
        "predictors",
        RosType::StringArray,
        None,
        "Predictors of the elastic net.",
        set_predictors,
        |p| {
            StringArray(
                p.model
                    .predictors
                    .iter()
                    .map(|x| x.name().to_string())
                    .collect(),
            )
        },
    ),
    start_up(
        "alphas",
        RosType::DoubleArray,
        None,
        "Elastic-net L1 weights tried by cross-validation (1 = lasso).",
        |p, n, v| {
            p.model.alphas = as_list(n, v, "a list of numbers")?
                .iter()
                .map(|a| as_f64(n, a))
                .collect::<Result<_, _>>()?;
            Ok(())
        },
        |p| DoubleArray(p.model.alphas.clone()),
    ),
    start_up(
        "cv_folds",
        RosType::Integer,
        None,
        "Cross-validation folds.",
        |p, n, v| {
            p.model.cv_folds = as_u64(n, v)? as usize;
            Ok(())
        },
        |p| Integer(p.model.cv_folds as i64),
    ),
    start_up(
        "cv_seed",
        RosType::Integer,
        None,
        "Seed of the fold assignment (the same folds for every alpha).",
        |p, n, v| {
            p.model.cv_seed = as_u64(n, v)?;
            Ok(())
        },
        // As declared before the table: a seed past i64::MAX wraps (it is only a seed).
        |p| Integer(p.model.cv_seed as i64),
    ),
    start_up(
        "lambda_count",
        RosType::Integer,
        None,
        "Lambdas per path.",
        |p, n, v| {
            p.model.lambda_count = as_u64(n, v)? as usize;
            Ok(())
        },
        |p| Integer(p.model.lambda_count as i64),
    ),
    start_up(
        "lambda_min_ratio",
        RosType::Double,
        None,
        "Smallest lambda of a path, as a fraction of lambda_max.",
        |p, n, v| {
            p.model.lambda_min_ratio = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.model.lambda_min_ratio),
    ),
    run_time(
        "kde_std_factor",
        RosType::Double,
        None,
        "Auto selection keeps scores above density minimum - this factor * std of scores.",
        |p, n, v| {
            p.model.kde_std_factor = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.model.kde_std_factor),
    ),
    run_time(
        "selection_rule",
        RosType::String,
        None,
        "Auto selection's density rule: robust (only peaks with enough landmarks and \
         prominence count) or paper (every peak counts).",
        set_selection_rule,
        |p| Text(p.model.selection_rule.name().into()),
    ),
    run_time(
        "selection_min_mode_share",
        RosType::Double,
        None,
        "Robust rule: a density peak counts only with this share of the scored landmarks \
         in its basin, in [0, 1).",
        |p, n, v| {
            p.model.selection_min_mode_share = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.model.selection_min_mode_share),
    )
    .within(0.0, 1.0),
    run_time(
        "selection_min_prominence",
        RosType::Double,
        None,
        "Robust rule: a density peak counts only with this prominence, as a fraction of \
         the highest peak's density, in [0, 1).",
        |p, n, v| {
            p.model.selection_min_prominence = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.model.selection_min_prominence),
    )
    .within(0.0, 1.0),
    // ---- the selection's safety rails ----
    run_time(
        "max_drop_fraction",
        RosType::Double,
        None,
        "The auto selection never discards more than this fraction of the scored landmarks.",
        |p, n, v| {
            p.model.max_drop_fraction = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.model.max_drop_fraction),
    )
    .within(0.0, 1.0),
    run_time(
        "coverage_min_landmarks",
        RosType::Integer,
        Some("landmarks"),
        "Kept landmarks every point of the stored trails needs within coverage_radius_m.",
        |p, n, v| {
            p.model.coverage_min_landmarks = as_u32(n, v)?;
            Ok(())
        },
        |p| Integer(p.model.coverage_min_landmarks as i64),
    ),
    run_time(
        "coverage_radius_m",
        RosType::Double,
        Some("m"),
        "Radius of the coverage floor.",
        |p, n, v| {
            p.model.coverage_radius_m = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.model.coverage_radius_m),
    ),
    run_time(
        "coverage_recent_sessions",
        RosType::Integer,
        Some("sessions"),
        "A landmark covers only if matched in one of its last this many exposing sessions.",
        |p, n, v| {
            p.model.coverage_recent_sessions = as_u32(n, v)?;
            Ok(())
        },
        |p| Integer(p.model.coverage_recent_sessions as i64),
    ),
    // ---- persistence (is the landmark still there?) ----
    run_time(
        "detection_rate_prior_a",
        RosType::Double,
        None,
        "Persistence: a of the Beta prior over each landmark's own detection rate (scans in reach that match it).",
        |p, n, v| {
            p.model.detection_rate_prior_a = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.model.detection_rate_prior_a),
    ),
    run_time(
        "detection_rate_prior_b",
        RosType::Double,
        None,
        "Persistence: b of the Beta prior over each landmark's own detection rate.",
        |p, n, v| {
            p.model.detection_rate_prior_b = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.model.detection_rate_prior_b),
    ),
    run_time(
        "false_match_rate",
        RosType::Double,
        None,
        "Persistence: probability per scan in reach that a landmark that has gone is matched anyway (a wrong match).",
        |p, n, v| {
            p.model.false_match_rate = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.model.false_match_rate),
    )
    .within(0.0, 1.0),
    run_time(
        "removal_half_life_days",
        RosType::Double,
        Some("days"),
        "Persistence: half-life of the prior over when landmarks disappear (survives this long with probability one half).",
        |p, n, v| {
            p.model.removal_half_life_days = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.model.removal_half_life_days),
    ),
    run_time(
        "scan_correlation",
        RosType::Double,
        None,
        "Persistence: correlation of a landmark's detections between the scans of one session (an occluded pass); each session weighs n / (1 + (n - 1) rho) scans.",
        |p, n, v| {
            p.model.scan_correlation = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.model.scan_correlation),
    )
    .within(0.0, 1.0),
    run_time(
        "persistence_min",
        RosType::Double,
        None,
        "Below this persistence probability a landmark is judged vanished and dropped in every prune mode (an operator's keep pin overrides it).",
        |p, n, v| {
            p.model.persistence_min = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.model.persistence_min),
    )
    .within(0.0, 1.0),
    // ---- the inputs ----
    start_up(
        "pose_topic",
        RosType::String,
        None,
        "Vehicle pose topic.",
        |p, n, v| {
            p.input.pose_topic = as_str(n, v)?.to_string();
            Ok(())
        },
        |p| Text(p.input.pose_topic.clone()),
    ),
    start_up(
        "pose_type",
        RosType::String,
        None,
        "Message type of the pose topic.",
        set_pose_type,
        |p| Text(p.input.pose_type.ros_name().into()),
    ),
    start_up(
        "matches_topic",
        RosType::String,
        None,
        "MatchedLandmarks topic, one message per scan.",
        |p, n, v| {
            p.input.matches_topic = as_str(n, v)?.to_string();
            Ok(())
        },
        |p| Text(p.input.matches_topic.clone()),
    ),
    start_up(
        "prior_map_topic",
        RosType::String,
        None,
        "LandmarkMap topic of the prior map.",
        |p, n, v| {
            p.input.prior_map_topic = as_str(n, v)?.to_string();
            Ok(())
        },
        |p| Text(p.input.prior_map_topic.clone()),
    ),
    start_up(
        "prior_map_file",
        RosType::String,
        None,
        "Or a CSV prior map (id,x,y,z,class); \"\" = none.",
        |p, n, v| {
            p.input.prior_map_file = optional_path(n, v)?;
            Ok(())
        },
        |p| path_text(p.input.prior_map_file.as_deref()),
    ),
    start_up(
        "localiser_map_topic",
        RosType::String,
        None,
        "LandmarkMap topic of the localiser's active map; \"\" = the reference map.",
        |p, n, v| {
            p.input.localiser_map_topic = as_str(n, v)?.to_string();
            Ok(())
        },
        |p| Text(p.input.localiser_map_topic.clone()),
    ),
    start_up(
        "base_frame",
        RosType::String,
        None,
        "The vehicle's frame: the sensors' mounts are in it.",
        |p, n, v| {
            p.input.base_frame = as_str(n, v)?.to_string();
            Ok(())
        },
        |p| Text(p.input.base_frame.clone()),
    ),
    start_up(
        "pose_source",
        RosType::String,
        None,
        "topic (pose_topic) or tf (base_frame in map_frame at each scan's stamp).",
        |p, n, v| {
            let s = as_str(n, v)?;
            p.input.pose_source = s.parse().map_err(|reason| invalid(n, reason))?;
            Ok(())
        },
        |p| Text(p.input.pose_source.name().into()),
    ),
    start_up(
        "tf_cache_s",
        RosType::Double,
        Some("s"),
        "How much /tf the transform buffer keeps; also how long a scan waits for its transforms.",
        |p, n, v| {
            let s = as_f64(n, v)?;
            if !(s.is_finite() && s > 0.0) {
                return Err(invalid(n, "must be a finite number above 0"));
            }
            p.input.tf_cache_s = s;
            Ok(())
        },
        |p| Double(p.input.tf_cache_s),
    ),
    // ---- the core's own association ----
    start_up(
        "association_source",
        RosType::String,
        None,
        "localiser (matches_topic) or detections (detections_topic, associated by the node with the localiser's map in force).",
        |p, n, v| {
            let s = as_str(n, v)?;
            p.core.association_source = s.parse().map_err(|reason| invalid(n, reason))?;
            Ok(())
        },
        |p| Text(p.core.association_source.name().into()),
    ),
    start_up(
        "detections_topic",
        RosType::String,
        None,
        "Raw detections per scan, in the sensor frame (with association_source detections).",
        |p, n, v| {
            p.input.detections_topic = as_str(n, v)?.to_string();
            Ok(())
        },
        |p| Text(p.input.detections_topic.clone()),
    ),
    start_up(
        "detections_type",
        RosType::String,
        None,
        "map_scorer_msgs/msg/Detections or vision_msgs/msg/Detection3DArray.",
        |p, n, v| {
            let s = as_str(n, v)?;
            p.input.detections_type = DetectionsType::parse(s).ok_or_else(|| {
                invalid(
                    n,
                    format!(
                        "'{s}' is not one of {} or {}",
                        DetectionsType::Detections.ros_name(),
                        DetectionsType::Detection3DArray.ros_name()
                    ),
                )
            })?;
            Ok(())
        },
        |p| Text(p.input.detections_type.ros_name().into()),
    ),
    start_up(
        "detection_classes",
        RosType::StringArray,
        None,
        "Detection3DArray class_id=pole|corner entries; other class ids are unknown (agree with any landmark).",
        |p, n, v| {
            let entries = as_list(n, v, "a list of class_id=pole|corner entries")?
                .iter()
                .map(|x| as_str(n, x).map(str::to_string))
                .collect::<Result<Vec<_>, _>>()?;
            p.input.detection_classes =
                DetectionClasses::parse(&entries).map_err(|reason| invalid(n, reason))?;
            Ok(())
        },
        |p| StringArray(p.input.detection_classes.entries()),
    ),
    start_up(
        "association_gate_chi2",
        RosType::Double,
        None,
        "Chi-square gate on a detection's squared Mahalanobis distance (2 dof; 9.21 = 99 %).",
        |p, n, v| {
            p.core.association_gate_chi2 = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.association_gate_chi2),
    ),
    start_up(
        "pose_sd_xy_m",
        RosType::Double,
        Some("m"),
        "Pose position sd where the pose carries no usable covariance.",
        |p, n, v| {
            p.core.pose_sd_xy_m = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.pose_sd_xy_m),
    ),
    start_up(
        "pose_sd_yaw_deg",
        RosType::Double,
        Some("deg"),
        "Pose heading sd where the pose carries no usable covariance.",
        |p, n, v| {
            p.core.pose_sd_yaw_deg = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.pose_sd_yaw_deg),
    ),
    start_up(
        "detection_range_sd_m",
        RosType::Double,
        Some("m"),
        "A detection's range noise (detector plus mapping error).",
        |p, n, v| {
            p.core.detection_range_sd_m = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.detection_range_sd_m),
    ),
    start_up(
        "detection_bearing_sd_deg",
        RosType::Double,
        Some("deg"),
        "A detection's bearing noise.",
        |p, n, v| {
            p.core.detection_bearing_sd_deg = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.detection_bearing_sd_deg),
    ),
    // ---- the live node ----
    start_up(
        "input_reliability",
        RosType::String,
        None,
        "Input QoS: reliable or best_effort.",
        set_input_reliability,
        |p| {
            Text(
                if p.node.input_reliable {
                    "reliable"
                } else {
                    "best_effort"
                }
                .into(),
            )
        },
    ),
    start_up(
        "input_queue_depth",
        RosType::Integer,
        Some("messages"),
        "Reader history depth of the inputs.",
        |p, n, v| {
            p.node.input_queue_depth = positive(n, v)?;
            Ok(())
        },
        |p| Integer(p.node.input_queue_depth as i64),
    ),
    start_up(
        "input_backlog_messages",
        RosType::Integer,
        Some("messages"),
        "Most messages per input waiting for the pipeline before back-pressure.",
        |p, n, v| {
            p.node.input_backlog_messages = positive(n, v)?;
            Ok(())
        },
        |p| Integer(p.node.input_backlog_messages as i64),
    ),
    run_time(
        "publish_period_s",
        RosType::Double,
        Some("s"),
        "Republish ~/scored_map during a session this often; 0 = at session end only.",
        set_publish_period,
        |p| Double(p.node.publish_period_s),
    ),
    run_time(
        "markers_text_max",
        RosType::Integer,
        Some("landmarks"),
        "Text markers (id, score) only while the map has at most this many landmarks.",
        |p, n, v| {
            p.node.markers_text_max = as_u64(n, v)? as usize;
            Ok(())
        },
        |p| Integer(p.node.markers_text_max as i64),
    ),
    start_up(
        "output_part_bytes",
        RosType::Integer,
        Some("bytes"),
        "Largest output message (about); bigger ones go out in parts.",
        set_output_part_bytes,
        |p| Integer(p.node.output_part_bytes as i64),
    ),
    start_up(
        "output_rate_bytes_per_s",
        RosType::Integer,
        Some("bytes/s"),
        "Pace published parts to at most this rate; 0 = unpaced.",
        |p, n, v| {
            p.node.output_rate_bytes_per_s = as_u64(n, v)?;
            Ok(())
        },
        |p| saturating(p.node.output_rate_bytes_per_s),
    ),
    run_time(
        "save_map_formats",
        RosType::String,
        None,
        "What ~/save_map writes, comma-separated: csv, geojson (needs map_origin_lat/lon).",
        |p, n, v| {
            let text = as_str(n, v)?;
            crate::export::parse_formats(text).map_err(|e| invalid(n, e.to_string()))?;
            p.node.save_map_formats = text.to_string();
            Ok(())
        },
        |p| Text(p.node.save_map_formats.clone()),
    ),
    run_time(
        "map_origin_lat",
        RosType::Double,
        Some("deg"),
        "WGS84 latitude of the map frame's origin (east-north-up metres); NaN = not set.",
        |p, n, v| {
            p.node.map_origin_lat = origin_degrees(n, v, 90.0)?;
            Ok(())
        },
        |p| Double(p.node.map_origin_lat.unwrap_or(f64::NAN)),
    ),
    run_time(
        "map_origin_lon",
        RosType::Double,
        Some("deg"),
        "WGS84 longitude of the map frame's origin; NaN = not set.",
        |p, n, v| {
            p.node.map_origin_lon = origin_degrees(n, v, 180.0)?;
            Ok(())
        },
        |p| Double(p.node.map_origin_lon.unwrap_or(f64::NAN)),
    ),
    start_up(
        "managed",
        RosType::Bool,
        None,
        "Start Unconfigured and follow the ROS 2 lifecycle (~/change_state); false = active at once.",
        |p, n, v| {
            p.node.managed = as_bool(n, v)?;
            Ok(())
        },
        |p| Bool(p.node.managed),
    ),
    run_time(
        "diagnostics_window_s",
        RosType::Double,
        Some("s"),
        "/diagnostics decides its level over this much of the running session.",
        set_diagnostics_window,
        |p| Double(p.node.diagnostics_window_s),
    ),
    run_time(
        "diagnostics_drop_warn",
        RosType::Double,
        None,
        "/diagnostics is WARN when the window's dropped fraction exceeds this.",
        set_diagnostics_drop_warn,
        |p| Double(p.node.diagnostics_drop_warn),
    )
    .within(0.0, 1.0),
    start_up(
        "use_sim_time",
        RosType::Bool,
        None,
        "Take time from /clock instead of the system clock.",
        |p, n, v| {
            p.node.use_sim_time = as_bool(n, v)?;
            Ok(())
        },
        |p| Bool(p.node.use_sim_time),
    ),
];
