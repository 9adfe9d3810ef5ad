//! The node's parameters as the ROS parameter services show them, from the parameter table
//! (`params::PARAMETERS`, with each configured sensor's family: `Params::declared`): every parameter with the value in force, its descriptor
//! (description with the unit, type, range, read_only for those read at start-up), and the
//! rules for a change. Pure: `parameter_services.rs` serves it over DDS.
//!
//! A change to a run-time parameter is checked by its entry's setter and `Params::validate`
//! on a copy of the parameters in force, so a refusal says why and changes nothing; an
//! accepted change is what the node then applies (re-selects, republishes) and announces on
//! /parameter_events. A start-up parameter is refused while the node runs, with the reason;
//! a managed node takes it while unconfigured (it reads its parameters at configure). The
//! `qos_overrides.*` parameters (rclcpp's) are read-only.

#[cfg(test)]
use crate::params::PARAMETERS;
use crate::params::{Access, ParamValue, Params, RosType};
use ros2_client::parameters::{raw, ParameterValue};
use serde_yaml_ng::Value;

/// The parameters in force and the rules for changing them.
#[derive(Debug, Clone)]
pub struct ParameterStore {
    params: Params,
    /// Read-only parameters outside the table (`qos_overrides.*`), as given at start-up.
    read_only: Vec<(String, ParameterValue)>,
    /// A managed node that is unconfigured takes start-up parameters too.
    unconfigured: bool,
}

/// What an accepted change did: the parameters now in force, and the changed ones.
#[derive(Debug, Clone, PartialEq)]
pub struct Change {
    /// The parameters in force after it.
    pub params: Params,
    /// The parameters whose value changed, with the new value.
    pub changed: Vec<(String, ParameterValue)>,
    /// Whether a run-time parameter changed (the node re-applies the selection).
    pub run_time: bool,
}

impl ParameterStore {
    /// The store of `params`, with the read-only extras.
    pub fn new(params: Params, read_only: Vec<(String, ParameterValue)>) -> ParameterStore {
        ParameterStore {
            params,
            read_only,
            unconfigured: false,
        }
    }

    /// The parameters in force.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Whether start-up parameters may change (a managed node while unconfigured).
    pub fn set_unconfigured(&mut self, unconfigured: bool) {
        self.unconfigured = unconfigured;
    }

    /// Every parameter's name: the table's (with the sensors' families), then the extras.
    pub fn names(&self) -> Vec<String> {
        self.params
            .declared_names()
            .into_iter()
            .chain(self.read_only.iter().map(|(n, _)| n.clone()))
            .collect()
    }

    /// The value of `name` (NotSet when there is no such parameter).
    pub fn get(&self, name: &str) -> ParameterValue {
        match self.params.declared(name) {
            Some(p) => ros_value(p.value(&self.params)),
            None => self
                .read_only
                .iter()
                .find(|(n, _)| n == name)
                .map_or(ParameterValue::NotSet, |(_, v)| v.clone()),
        }
    }

    /// `name`'s descriptor, as rcl_interfaces/ParameterDescriptor carries it (a bare one with
    /// only the name when there is no such parameter).
    pub fn describe(&self, name: &str) -> raw::ParameterDescriptor {
        let mut d = raw::ParameterDescriptor {
            name: name.to_string(),
            r#type: 0,
            description: String::new(),
            additional_constraints: String::new(),
            read_only: false,
            dynamic_typing: false,
            floating_point_range: Vec::new(),
            integer_range: Vec::new(),
        };
        if let Some(p) = self.params.declared(name) {
            d.r#type = ParameterValue::to_parameter_type_raw(&ros_value(p.value(&self.params)));
            d.description = match p.unit() {
                Some(unit) => format!("[{unit}] {}", p.description()),
                None => p.description().to_string(),
            };
            d.read_only = p.access() == Access::StartUp;
            if d.read_only {
                d.additional_constraints =
                    "read at start-up (a managed node also takes it while unconfigured)".into();
            }
            if let Some((from_value, to_value)) = p.range() {
                d.floating_point_range.push(raw::FloatingPointRange {
                    from_value,
                    to_value,
                    step: 0.0,
                });
            }
        } else if let Some((_, v)) = self.read_only.iter().find(|(n, _)| n == name) {
            d.r#type = ParameterValue::to_parameter_type_raw(v);
            d.description = "rclcpp's QoS override of an input subscription".into();
            d.read_only = true;
        }
        d
    }

    /// Sets one parameter; see [`ParameterStore::set_all`].
    #[cfg(test)]
    pub fn set(&mut self, name: &str, value: &ParameterValue) -> Result<Change, String> {
        self.set_all(&[(name.to_string(), value.clone())])
    }

    /// Sets the parameters together, all or none: each must exist, keep its type, be
    /// changeable now and pass its setter, and the whole set must validate. Nothing changes
    /// when one is refused; the error says which and why.
    pub fn set_all(&mut self, values: &[(String, ParameterValue)]) -> Result<Change, String> {
        let mut next = self.params.clone();
        let mut changed = Vec::new();
        let mut run_time = false;
        for (name, value) in values {
            if same_value(&self.get(name), value) {
                continue;
            }
            let Some((ros_type, access)) = next.declared(name).map(|d| (d.ros_type(), d.access()))
            else {
                return Err(if self.read_only.iter().any(|(n, _)| n == name) {
                    format!("parameter '{name}' is read-only: it is read at start-up")
                } else {
                    format!("parameter '{name}' cannot be set because it was not declared")
                });
            };
            if !type_matches(ros_type, value) {
                return Err(format!(
                    "Wrong parameter type, parameter {{{name}}} is of type {{{}}}, setting it \
                     to {{{}}} is not allowed.",
                    ros_type.name(),
                    type_name(value)
                ));
            }
            if access == Access::StartUp && !self.unconfigured {
                return Err(format!(
                    "map_scorer reads '{name}' at start-up only: restart the node with \
                     -p {name}:=VALUE (a managed node takes it while unconfigured)"
                ));
            }
            let yaml = yaml_value(value).ok_or_else(|| format!("'{name}' cannot be unset"))?;
            next.set(name, &yaml).map_err(|e| e.to_string())?;
            run_time |= access == Access::RunTime;
            changed.push((name.clone(), value.clone()));
        }
        next.validate().map_err(|e| e.to_string())?;
        self.params = next.clone();
        Ok(Change {
            params: next,
            changed,
            run_time,
        })
    }
}

fn type_matches(ros_type: RosType, value: &ParameterValue) -> bool {
    use ParameterValue as P;
    matches!(
        (ros_type, value),
        (RosType::String, P::String(_))
            | (RosType::Double, P::Double(_))
            | (RosType::Integer, P::Integer(_))
            | (RosType::Bool, P::Boolean(_))
            | (RosType::StringArray, P::StringArray(_))
            | (RosType::DoubleArray, P::DoubleArray(_))
    )
}

fn type_name(value: &ParameterValue) -> &'static str {
    use ParameterValue as P;
    match value {
        P::NotSet => "not set",
        P::Boolean(_) => "bool",
        P::Integer(_) => "integer",
        P::Double(_) => "double",
        P::String(_) => "string",
        P::ByteArray(_) => "byte array",
        P::BooleanArray(_) => "bool array",
        P::IntegerArray(_) => "integer array",
        P::DoubleArray(_) => "double array",
        P::StringArray(_) => "string array",
    }
}

/// rclcpp's list_parameters: with no prefixes, the names with fewer than `depth` dots (0:
/// any); else the names equal to a prefix or under `prefix.` within `depth` more levels;
/// and the namespaces (up to the last dot) of the names listed.
pub fn list(names: &[String], prefixes: &[String], depth: u64) -> (Vec<String>, Vec<String>) {
    let within = |s: &str| depth == 0 || (s.matches('.').count() as u64) < depth;
    let (mut listed, mut namespaces): (Vec<String>, Vec<String>) = (Vec::new(), Vec::new());
    for name in names {
        let all = prefixes.is_empty() && within(name);
        let under = prefixes.iter().any(|prefix| {
            name == prefix
                || name
                    .strip_prefix(prefix.as_str())
                    .and_then(|rest| rest.strip_prefix('.'))
                    .is_some_and(|rest| within(&format!(".{rest}")))
        });
        if all || under {
            listed.push(name.clone());
            if let Some((ns, _)) = name.rsplit_once('.') {
                if !namespaces.iter().any(|p| p == ns) {
                    namespaces.push(ns.to_string());
                }
            }
        }
    }
    (listed, namespaces)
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
#[cfg(test)]
pub fn declared(params: &Params) -> Vec<(&'static str, ParameterValue)> {
    PARAMETERS
        .iter()
        .map(|p| (p.name, ros_value(p.value(params))))
        .collect()
}

/// A table value as a ROS parameter value.
pub fn ros_value(value: ParamValue) -> ParameterValue {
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
            ("sensors", StringArray(Vec::new())),
            ("trail_spacing_m", Double(0.25)),
            ("observe_gap_s", Double(2.0)),
            ("label_mode", text("exposed")),
            ("session_gap_s", Double(60.0)),
            ("state_dir", text("")),
            ("vehicle_id", text("")),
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
            ("scan_correlation", Double(0.0)),
            ("persistence_min", Double(0.5)),
            ("candidate_radius_m", Double(0.5)),
            ("candidate_min_sessions", Integer(3)),
            ("candidate_min_persistence", Double(0.9)),
            ("candidate_min_detection_rate", Double(0.3)),
            ("candidate_policy", text("propose")),
            ("pose_topic", text("localisation/pose")),
            (
                "pose_type",
                text("geometry_msgs/msg/PoseWithCovarianceStamped"),
            ),
            ("matches_topic", text("localisation/matched_landmarks")),
            ("prior_map_topic", text("map/landmarks")),
            ("prior_map_file", text("")),
            ("localiser_map_topic", text("")),
            ("base_frame", text("base_link")),
            ("pose_source", text("topic")),
            ("tf_cache_s", Double(10.0)),
            ("association_source", text("localiser")),
            ("detections_topic", text("perception/detections")),
            ("detections_type", text("map_scorer_msgs/msg/Detections")),
            ("detection_classes", StringArray(vec![])),
            ("association_gate_chi2", Double(9.21)),
            ("pose_sd_xy_m", Double(0.1)),
            ("pose_sd_yaw_deg", Double(0.5)),
            ("detection_range_sd_m", Double(0.1)),
            ("detection_bearing_sd_deg", Double(0.5)),
            ("input_reliability", text("reliable")),
            ("input_queue_depth", Integer(1000)),
            ("input_backlog_messages", Integer(100_000)),
            ("publish_period_s", Double(0.0)),
            ("markers_text_max", Integer(2000)),
            ("output_part_bytes", Integer(32768)),
            ("output_rate_bytes_per_s", Integer(3_000_000)),
            ("save_map_formats", text("csv")),
            ("map_origin_lat", Double(f64::NAN)),
            ("map_origin_lon", Double(f64::NAN)),
            ("managed", Boolean(false)),
            ("diagnostics_window_s", Double(60.0)),
            ("diagnostics_drop_warn", Double(0.01)),
            ("use_sim_time", Boolean(false)),
        ];
        assert_eq!(expected.len(), 70);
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
    fn a_start_up_parameter_refuses_a_change_with_the_reason_and_keeps_its_value() {
        let mut store = ParameterStore::new(Params::default(), Vec::new());
        // Its own value is no change.
        assert!(store.set("session_gap_s", &Double(60.0)).is_ok());
        let err = store.set("session_gap_s", &Double(30.0)).unwrap_err();
        assert!(
            err.contains("reads 'session_gap_s' at start-up only"),
            "{err}"
        );
        assert_eq!(store.get("session_gap_s"), Double(60.0));
        // The NaN origin ("not set") is its own value too.
        assert!(store.set("map_origin_lat", &Double(f64::NAN)).is_ok());
        // A managed node takes it while unconfigured.
        store.set_unconfigured(true);
        let change = store.set("session_gap_s", &Double(30.0)).unwrap();
        assert!(!change.run_time);
        assert_eq!(store.params().core.session_gap_s, 30.0);
        assert!(store
            .set("robot_radius", &Double(0.3))
            .unwrap_err()
            .contains("not declared"));
    }

    #[test]
    fn a_run_time_change_is_checked_by_its_setter_and_validate_and_all_or_nothing() {
        let mut store = ParameterStore::new(Params::default(), Vec::new());
        let change = store.set("max_drop_fraction", &Double(0.25)).unwrap();
        assert!(change.run_time);
        assert_eq!(
            change.changed,
            vec![("max_drop_fraction".into(), Double(0.25))]
        );
        assert_eq!(store.params().model.max_drop_fraction, 0.25);
        assert_eq!(
            store.set("publish_period_s", &Double(-1.0)).unwrap_err(),
            "parameter 'publish_period_s': must be >= 0, got -1"
        );
        assert!(store
            .set("markers_text_max", &text("many"))
            .unwrap_err()
            .contains("Wrong parameter type"));
        assert!(store
            .set("persistence_min", &Double(1.5))
            .unwrap_err()
            .contains("persistence_min"));
        // All or none: the good one is not taken with the bad one.
        let err = store
            .set_all(&[
                ("persistence_min".into(), Double(0.4)),
                ("false_match_rate".into(), Double(0.0)),
            ])
            .unwrap_err();
        assert!(err.contains("false_match_rate"), "{err}");
        assert_eq!(store.params().model.persistence_min, 0.5);
        assert!(store.set("alphas", &ParameterValue::NotSet).is_err());
    }

    #[test]
    fn descriptors_come_from_the_table() {
        let extra = vec![(
            "qos_overrides./localisation/pose.subscription.depth".to_string(),
            Integer(50),
        )];
        let store = ParameterStore::new(Params::default(), extra);
        let d = store.describe("max_drop_fraction");
        assert_eq!(d.r#type, 3);
        assert!(!d.read_only);
        assert_eq!(d.floating_point_range.len(), 1);
        assert_eq!(d.floating_point_range[0].to_value, 1.0);
        let d = store.describe("session_gap_s");
        assert!(d.read_only && d.description.starts_with("[s] "), "{d:?}");
        let d = store.describe("qos_overrides./localisation/pose.subscription.depth");
        assert!(d.read_only && d.r#type == 2);
        assert_eq!(store.describe("nothing").r#type, 0);
        assert_eq!(store.names().len(), PARAMETERS.len() + 1);
    }

    /// Each configured sensor's family is declared beside the table's parameters: listed
    /// after `sensors`, described with its unit, read at start-up; another sensor's is not.
    #[test]
    fn the_sensors_families_are_declared_read_only_with_their_units() {
        let mut params = Params::default();
        for (name, text) in [
            ("sensors", "[camera]"),
            ("camera.fov_deg", "64.0"),
            ("camera.mount", "[0.0, 0.0, 0.0]"),
        ] {
            params.set_from_text(name, text).unwrap();
        }
        params.validate().unwrap();
        let mut store = ParameterStore::new(params, Vec::new());
        let names = store.names();
        assert_eq!(names.len(), PARAMETERS.len() + 5);
        let at = names.iter().position(|n| n == "sensors").unwrap();
        assert_eq!(
            names[at + 1..at + 6],
            [
                "camera.frame_id",
                "camera.range_m",
                "camera.min_range_m",
                "camera.fov_deg",
                "camera.mount"
            ]
        );
        let d = store.describe("camera.fov_deg");
        assert!(
            d.read_only && d.description.starts_with("[deg] ") && d.r#type == 3,
            "{d:?}"
        );
        assert!(matches!(store.get("camera.fov_deg"), Double(v) if v == 64.0));
        assert!(matches!(store.get("camera.mount"), DoubleArray(ref v) if v == &[0.0; 3]));
        assert_eq!(store.get("radar.fov_deg"), ParameterValue::NotSet);
        let e = store.set("camera.fov_deg", &Double(90.0)).unwrap_err();
        assert!(e.contains("at start-up"), "{e}");
        let e = store.set("radar.fov_deg", &Double(90.0)).unwrap_err();
        assert!(e.contains("not declared"), "{e}");
        // A managed node, unconfigured, takes it (checked as any start-up parameter).
        store.set_unconfigured(true);
        store.set("camera.fov_deg", &Double(90.0)).unwrap();
        assert_eq!(store.params().core.sensors[0].fov_deg, 90.0);
        let e = store.set("camera.fov_deg", &Double(400.0)).unwrap_err();
        assert!(e.contains("fov_deg"), "{e}");
    }

    #[test]
    fn list_parameters_goes_as_rclcpp() {
        let names: Vec<String> = ["a", "b.c", "b.d.e", "qos_overrides./x.subscription.depth"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        assert_eq!(list(&names, &[], 1).0, vec!["a"]);
        assert_eq!(list(&names, &[], 0).0.len(), 4);
        // rclcpp counts the separators after the prefix, its own included.
        assert!(list(&names, &["b".into()], 1).0.is_empty());
        let (listed, ns) = list(&names, &["b".into()], 2);
        assert_eq!(listed, vec!["b.c"]);
        assert_eq!(ns, vec!["b"]);
    }
}
