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

#[cfg(test)]
mod tests {
    use super::*;
    use ros2_client::parameters::ParameterValue::{
        Boolean, Double, DoubleArray, Integer, String as Text, StringArray,
    };

    fn text(s: &str) -> ParameterValue {
        Text(s.into())
    }

    /// What the node declared before the parameter table existed, literally: the table must
    /// reproduce it (names, order, ROS types, values), since rclpy clients see exactly this.
    #[test]
    fn the_defaults_are_declared_in_todays_order_with_todays_types() {
        let expected = vec![
            ("map_frame", text("map")),
            ("match_pose_tolerance_s", Double(0.2)),
            ("late_pose_wait_s", Double(1.0)),
            ("bearing_bin_deg", Double(1.0)),
            ("neighbour_radius_m", Double(30.0)),
            ("trajectory_radius_m", Double(30.0)),
            ("trail_spacing_m", Double(0.25)),
            ("observe_gap_s", Double(2.0)),
            ("label_mode", text("exposed")),
            ("session_gap_s", Double(60.0)),
            ("state_dir", text("")),
            (
                "predictors",
                StringArray(
                    [
                        "spanned_angle",
                        "track_length",
                        "detection_area",
                        "cr_x_detections",
                    ]
                    .map(String::from)
                    .to_vec(),
                ),
            ),
            (
                "alphas",
                DoubleArray(vec![0.1, 0.5, 0.7, 0.9, 0.95, 0.99, 1.0]),
            ),
            ("cv_folds", Integer(10)),
            ("cv_seed", Integer(0)),
            ("lambda_count", Integer(100)),
            ("lambda_min_ratio", Double(1e-4)),
            ("kde_std_factor", Double(0.5)),
            ("pose_topic", text("/localisation/pose")),
            (
                "pose_type",
                text("geometry_msgs/msg/PoseWithCovarianceStamped"),
            ),
            ("matches_topic", text("/localisation/matched_landmarks")),
            ("prior_map_topic", text("/map/landmarks")),
            ("prior_map_file", text("")),
            ("input_reliability", text("reliable")),
            ("input_queue_depth", Integer(1000)),
            ("input_backlog_messages", Integer(100_000)),
            ("publish_period_s", Double(0.0)),
            ("markers_text_max", Integer(2000)),
            ("output_part_bytes", Integer(32768)),
            ("output_rate_bytes_per_s", Integer(8_000_000)),
            ("use_sim_time", Boolean(false)),
        ];
        assert_eq!(expected.len(), 31);
        assert_eq!(declared(&Params::default()), expected);
    }

    /// Values other than the defaults come out as they are in force: the enums by their
    /// parameter spelling, paths as text, an out-of-range rate clamped to i64.
    #[test]
    fn values_in_force_are_declared_not_the_defaults() {
        let mut p = Params::default();
        for (name, value) in [
            ("label_mode", "all"),
            ("state_dir", "/tmp/state"),
            ("prior_map_file", "map.csv"),
            ("pose_type", "nav_msgs/Odometry"),
            ("input_reliability", "best_effort"),
            ("predictors", "[detections]"),
            ("alphas", "[1, 0.5]"),
            ("cv_seed", "18446744073709551615"),
            ("output_rate_bytes_per_s", "18446744073709551615"),
            ("use_sim_time", "true"),
            ("session_gap_s", "30"),
        ] {
            p.set_from_text(name, value).unwrap();
        }
        let got = declared(&p);
        let value = |name: &str| got.iter().find(|(n, _)| *n == name).unwrap().1.clone();
        assert_eq!(value("label_mode"), text("all"));
        assert_eq!(value("state_dir"), text("/tmp/state"));
        assert_eq!(value("prior_map_file"), text("map.csv"));
        assert_eq!(value("pose_type"), text("nav_msgs/msg/Odometry"));
        assert_eq!(value("input_reliability"), text("best_effort"));
        assert_eq!(value("predictors"), StringArray(vec!["detections".into()]));
        assert_eq!(value("alphas"), DoubleArray(vec![1.0, 0.5]));
        // Today's conversion: cv_seed wraps (as i64), the rate saturates.
        assert_eq!(value("cv_seed"), Integer(-1));
        assert_eq!(value("output_rate_bytes_per_s"), Integer(i64::MAX));
        assert_eq!(value("use_sim_time"), Boolean(true));
        assert_eq!(value("session_gap_s"), Double(30.0));
    }
}
