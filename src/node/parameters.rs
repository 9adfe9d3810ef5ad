//! The node's parameters on the ROS parameter services: every parameter of the table
//! (`params::PARAMETERS`) is declared with the value in force (so `ros2 param
//! list/get/describe` show them); a change at run time is refused, with the reason, for every
//! parameter the table says is read at start-up (today: all of them).

use crate::params::{parameter, Access, ParamValue, Params, PARAMETERS};
use ros2_client::parameters::ParameterValue;
use ros2_client::NodeOptions;
use serde_yaml_ng::Value;

/// `options` with every parameter in force declared, and a validator that refuses changes
/// to start-up parameters.
pub fn declare(options: NodeOptions, params: &Params) -> NodeOptions {
    let in_force = declared(params);
    let initial = in_force.clone();
    let start = params.clone();
    let mut options = options.parameter_validator(Box::new(move |name, value| {
        vet(
            &start,
            &initial,
            parameter(name).map(|p| p.access),
            name,
            value,
        )
    }));
    for (name, value) in in_force {
        options = options.declare_parameter(name, value);
    }
    options
}

/// Whether the node takes `value` for `name`, whose table entry has `access` (None: no such
/// parameter). The declarations themselves pass; so does a run-time parameter's value that
/// its entry's setter and `Params::validate` accept. Anything else is refused, an unknown name
/// with the start-up text as before the table existed.
fn vet(
    start: &Params,
    initial: &[(&'static str, ParameterValue)],
    access: Option<Access>,
    name: &str,
    value: &ParameterValue,
) -> Result<(), String> {
    if initial
        .iter()
        .any(|(n, v)| *n == name && same_value(v, value))
    {
        return Ok(());
    }
    match access {
        Some(Access::RunTime) => {
            let yaml = yaml_value(value).ok_or_else(|| format!("'{name}' cannot be unset"))?;
            let mut p = start.clone();
            p.set(name, &yaml)
                .and_then(|()| p.validate())
                .map_err(|e| e.to_string())
        }
        Some(Access::StartUp) | None => Err(format!(
            "map_scorer reads '{name}' at start-up only: restart the node with -p {name}:=VALUE"
        )),
    }
}

/// Whether two values are the same declaration. A double that is NaN is the same as NaN
/// (the "not set" of map_origin_lat/lon): `==` on doubles never matches NaN, which made the
/// node refuse its own declarations and fail to start with the default parameters.
fn same_value(a: &ParameterValue, b: &ParameterValue) -> bool {
    use ParameterValue as P;
    let same = |x: f64, y: f64| x == y || (x.is_nan() && y.is_nan());
    match (a, b) {
        (P::Double(x), P::Double(y)) => same(*x, *y),
        (P::DoubleArray(x), P::DoubleArray(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(x, y)| same(*x, *y))
        }
        _ => a == b,
    }
}

/// A ROS value as a parameter file would hold it, for the table's setters.
fn yaml_value(value: &ParameterValue) -> Option<Value> {
    use ParameterValue as P;
    let list = |items: Vec<Value>| Some(Value::Sequence(items));
    match value {
        P::NotSet => None,
        P::Boolean(b) => Some(Value::from(*b)),
        P::Integer(i) => Some(Value::from(*i)),
        P::Double(x) => Some(Value::from(*x)),
        P::String(s) => Some(Value::from(s.as_str())),
        P::ByteArray(v) => list(v.iter().map(|&b| Value::from(b)).collect()),
        P::BooleanArray(v) => list(v.iter().map(|&b| Value::from(b)).collect()),
        P::IntegerArray(v) => list(v.iter().map(|&i| Value::from(i)).collect()),
        P::DoubleArray(v) => list(v.iter().map(|&x| Value::from(x)).collect()),
        P::StringArray(v) => list(v.iter().map(|s| Value::from(s.as_str())).collect()),
    }
}

/// The parameters in force, as ROS parameter values, in the table's order.
pub fn declared(params: &Params) -> Vec<(&'static str, ParameterValue)> {
    PARAMETERS
        .iter()
        .map(|p| (p.name, ros_value(p.value(params))))
        .collect()
}

fn ros_value(value: ParamValue) -> ParameterValue {
    match value {
        ParamValue::String(s) => ParameterValue::String(s),
        ParamValue::Double(x) => ParameterValue::Double(x),
        ParamValue::Integer(i) => ParameterValue::Integer(i),
        ParamValue::Bool(b) => ParameterValue::Boolean(b),
        ParamValue::StringArray(v) => ParameterValue::StringArray(v),
        ParamValue::DoubleArray(v) => ParameterValue::DoubleArray(v),
    }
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
            ("selection_rule", text("robust")),
            ("selection_min_mode_share", Double(0.05)),
            ("selection_min_prominence", Double(0.1)),
            ("max_drop_fraction", Double(0.5)),
            ("coverage_min_landmarks", Integer(3)),
            ("coverage_radius_m", Double(30.0)),
            ("coverage_recent_sessions", Integer(3)),
            ("detection_rate_prior_a", Double(1.0)),
            ("detection_rate_prior_b", Double(1.0)),
            ("false_match_rate", Double(0.01)),
            ("removal_half_life_days", Double(365.0)),
            ("persistence_min", Double(0.5)),
            ("pose_topic", text("localisation/pose")),
            (
                "pose_type",
                text("geometry_msgs/msg/PoseWithCovarianceStamped"),
            ),
            ("matches_topic", text("localisation/matched_landmarks")),
            ("prior_map_topic", text("map/landmarks")),
            ("prior_map_file", text("")),
            ("localiser_map_topic", text("")),
            ("input_reliability", text("reliable")),
            ("input_queue_depth", Integer(1000)),
            ("input_backlog_messages", Integer(100_000)),
            ("publish_period_s", Double(0.0)),
            ("markers_text_max", Integer(2000)),
            ("output_part_bytes", Integer(32768)),
            ("output_rate_bytes_per_s", Integer(8_000_000)),
            ("save_map_formats", text("csv")),
            ("map_origin_lat", Double(f64::NAN)),
            ("map_origin_lon", Double(f64::NAN)),
            ("managed", Boolean(false)),
            ("diagnostics_window_s", Double(60.0)),
            ("diagnostics_drop_warn", Double(0.01)),
            ("use_sim_time", Boolean(false)),
        ];
        assert_eq!(expected.len(), 50);
        // As text: the origin's "not set" is NaN, which `==` never matches.
        assert_eq!(
            format!("{:?}", declared(&Params::default())),
            format!("{expected:?}")
        );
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

    #[test]
    fn a_start_up_parameter_keeps_its_declared_value_and_refuses_a_change() {
        let start = Params::default();
        let initial = declared(&start);
        let startup = parameter("session_gap_s").map(|p| p.access);
        assert_eq!(startup, Some(Access::StartUp));
        assert_eq!(
            vet(&start, &initial, startup, "session_gap_s", &Double(60.0)),
            Ok(())
        );
        let refusal = "map_scorer reads 'session_gap_s' at start-up only: \
                       restart the node with -p session_gap_s:=VALUE";
        assert_eq!(
            vet(&start, &initial, startup, "session_gap_s", &Double(30.0)),
            Err(refusal.to_string())
        );
        // The declared value under another name is still a change.
        assert!(vet(&start, &initial, startup, "late_pose_wait_s", &Double(60.0)).is_err());
        // Every default declaration passes, the NaN origin ("not set") included: ros2-client
        // runs the validator on each declaration when it creates the node.
        for (name, value) in &initial {
            let access = parameter(name).map(|p| p.access);
            assert_eq!(vet(&start, &initial, access, name, value), Ok(()), "{name}");
        }
        let origin = parameter("map_origin_lat").map(|p| p.access);
        assert!(vet(&start, &initial, origin, "map_origin_lat", &Double(45.0)).is_err());
        assert_eq!(
            vet(&start, &initial, None, "robot_radius", &Double(0.3)),
            Err("map_scorer reads 'robot_radius' at start-up only: \
                 restart the node with -p robot_radius:=VALUE"
                .to_string())
        );
    }

    /// What a parameter the table marks run-time would get: its entry's setter and the whole
    /// set's validation decide, with their own texts.
    #[test]
    fn a_run_time_parameter_is_checked_by_its_setter_and_validate() {
        let start = Params::default();
        let initial = declared(&start);
        let run = Some(Access::RunTime);
        assert_eq!(
            vet(&start, &initial, run, "publish_period_s", &Double(5.0)),
            Ok(())
        );
        assert_eq!(
            vet(&start, &initial, run, "publish_period_s", &Double(-1.0)),
            Err("parameter 'publish_period_s': must be >= 0, got -1".to_string())
        );
        assert_eq!(
            vet(&start, &initial, run, "markers_text_max", &text("many")),
            Err("parameter 'markers_text_max' must be a non-negative integer, got many".into())
        );
        assert!(vet(&start, &initial, run, "bearing_bin_deg", &Double(7.0))
            .unwrap_err()
            .contains("bearing_bin_deg"));
        assert!(vet(&start, &initial, run, "alphas", &ParameterValue::NotSet).is_err());
    }
}
