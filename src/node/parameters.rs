//! The node's parameters on the ROS parameter services: every parameter in force is
//! declared (so `ros2 param list/get/describe` show them); they are read at start-up, so a
//! change at run time is refused with the reason.

use crate::params::Params;
use ros2_client::parameters::ParameterValue;
use ros2_client::NodeOptions;
use std::path::PathBuf;

/// `options` with every parameter in force declared, and a validator that refuses changes.
pub fn declare(options: NodeOptions, params: &Params) -> NodeOptions {
    let in_force = declared(params);
    let initial = in_force.clone();
    let mut options = options.parameter_validator(Box::new(move |name, value| {
        // The declarations themselves pass; any change is refused.
        if initial.iter().any(|(n, v)| *n == name && v == value) {
            Ok(())
        } else {
            Err(format!(
                "map_scorer reads '{name}' at start-up only: restart the node with -p {name}:=VALUE"
            ))
        }
    }));
    for (name, value) in in_force {
        options = options.declare_parameter(name, value);
    }
    options
}

/// The parameters in force, as ROS parameter values.
pub fn declared(params: &Params) -> Vec<(&'static str, ParameterValue)> {
    use ParameterValue::{Boolean, Double, DoubleArray, Integer, String as Text, StringArray};
    let c = &params.core;
    let m = &params.model;
    let i = &params.input;
    let n = &params.node;
    let path = |p: &Option<PathBuf>| {
        Text(
            p.as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
        )
    };
    vec![
        ("map_frame", Text(c.map_frame.clone())),
        ("match_pose_tolerance_s", Double(c.match_pose_tolerance_s)),
        ("late_pose_wait_s", Double(c.late_pose_wait_s)),
        ("bearing_bin_deg", Double(c.bearing_bin_deg)),
        ("neighbour_radius_m", Double(c.neighbour_radius_m)),
        ("trajectory_radius_m", Double(c.trajectory_radius_m)),
        ("trail_spacing_m", Double(c.trail_spacing_m)),
        ("observe_gap_s", Double(c.observe_gap_s)),
        (
            "label_mode",
            Text(match c.label_mode {
                crate::core::LabelMode::Exposed => "exposed".into(),
                crate::core::LabelMode::All => "all".into(),
            }),
        ),
        ("session_gap_s", Double(c.session_gap_s)),
        ("state_dir", path(&c.state_dir)),
        (
            "predictors",
            StringArray(m.predictors.iter().map(|p| p.name().to_string()).collect()),
        ),
        ("alphas", DoubleArray(m.alphas.clone())),
        ("cv_folds", Integer(m.cv_folds as i64)),
        ("cv_seed", Integer(m.cv_seed as i64)),
        ("lambda_count", Integer(m.lambda_count as i64)),
        ("lambda_min_ratio", Double(m.lambda_min_ratio)),
        ("kde_std_factor", Double(m.kde_std_factor)),
        ("pose_topic", Text(i.pose_topic.clone())),
        ("pose_type", Text(i.pose_type.ros_name().into())),
        ("matches_topic", Text(i.matches_topic.clone())),
        ("prior_map_topic", Text(i.prior_map_topic.clone())),
        ("prior_map_file", path(&i.prior_map_file)),
        (
            "input_reliability",
            Text(
                if n.input_reliable {
                    "reliable"
                } else {
                    "best_effort"
                }
                .into(),
            ),
        ),
        ("input_queue_depth", Integer(n.input_queue_depth as i64)),
        (
            "input_backlog_messages",
            Integer(n.input_backlog_messages as i64),
        ),
        ("publish_period_s", Double(n.publish_period_s)),
        ("markers_text_max", Integer(n.markers_text_max as i64)),
        ("output_part_bytes", Integer(n.output_part_bytes as i64)),
        (
            "output_rate_bytes_per_s",
            Integer(n.output_rate_bytes_per_s.min(i64::MAX as u64) as i64),
        ),
        ("use_sim_time", Boolean(n.use_sim_time)),
    ]
}
