//! The inputs' and the live node's entries of the parameter table (see `entries.rs`).

use super::{run_time, start_up};
use crate::params::table::values::*;
use crate::params::table::{ParamValue, Parameter, RosType};
use crate::params::{as_f64, as_list, as_str, as_u64, DetectionClasses, DetectionsType};
use ParamValue::{Bool, Double, Integer, String as Text, StringArray};

/// In the order the node declares them, after the scoring's.
pub(super) const IO: &[Parameter] = &[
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
