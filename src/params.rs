//! Every parameter the tool takes, by name, from a ROS 2 parameter file (and, for the node,
//! from `-p name:=value`): one table, [`PARAMETERS`] (`table.rs`), so the node and replay
//! read `config/map_scorer.yaml` identically and the node declares exactly what they read.
//!
//! The file format is ROS 2's: a top-level key per node (`map_scorer`, `/map_scorer`, or a
//! namespaced `/ns/map_scorer`) or the wildcard `/**`, each holding `ros__parameters`; nested
//! mappings flatten to dotted names. Under the node's own name an unknown parameter is an
//! error; under `/**` (a file shared by many nodes) it is ignored with a warning. A value of
//! the wrong type is an error naming the parameter and the type it needs. Where ROS would
//! insist on `60.0`, an integer is accepted for a floating-point parameter.

use crate::core::CoreParams;
use crate::model::ModelParams;
use serde_yaml_ng::Value;
use std::path::{Path, PathBuf};

mod sensors;
mod table;
pub use sensors::{sensor_field, Declared, SensorField, SENSOR_FIELDS};
pub use table::{parameter, Access, ParamValue, Parameter, RosType, PARAMETERS};

/// The message type carrying the vehicle pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseType {
    /// geometry_msgs/msg/PoseWithCovarianceStamped (AMCL and most EKF localisers).
    PoseWithCovarianceStamped,
    /// geometry_msgs/msg/PoseStamped.
    PoseStamped,
    /// nav_msgs/msg/Odometry (robot_localization).
    Odometry,
}

impl PoseType {
    /// The ROS type name.
    pub fn ros_name(self) -> &'static str {
        match self {
            PoseType::PoseWithCovarianceStamped => "geometry_msgs/msg/PoseWithCovarianceStamped",
            PoseType::PoseStamped => "geometry_msgs/msg/PoseStamped",
            PoseType::Odometry => "nav_msgs/msg/Odometry",
        }
    }

    /// From a ROS type name (`pkg/msg/Type` or `pkg/Type`).
    pub fn parse(name: &str) -> Option<PoseType> {
        let name = name.replacen("/msg/", "/", 1);
        [
            PoseType::PoseWithCovarianceStamped,
            PoseType::PoseStamped,
            PoseType::Odometry,
        ]
        .into_iter()
        .find(|t| t.ros_name().replacen("/msg/", "/", 1) == name)
    }
}

/// The message type carrying raw detections (`association_source: detections`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DetectionsType {
    /// map_scorer_msgs/msg/Detections (the simulator's).
    Detections,
    /// vision_msgs/msg/Detection3DArray (most ROS 2 detectors).
    Detection3DArray,
}

impl DetectionsType {
    /// The ROS type name.
    pub fn ros_name(self) -> &'static str {
        match self {
            DetectionsType::Detections => "map_scorer_msgs/msg/Detections",
            DetectionsType::Detection3DArray => "vision_msgs/msg/Detection3DArray",
        }
    }

    /// From a ROS type name (`pkg/msg/Type` or `pkg/Type`).
    pub fn parse(name: &str) -> Option<DetectionsType> {
        let name = name.replacen("/msg/", "/", 1);
        [DetectionsType::Detections, DetectionsType::Detection3DArray]
            .into_iter()
            .find(|t| t.ros_name().replacen("/msg/", "/", 1) == name)
    }
}

/// `detection_classes`: which landmark class each Detection3D `class_id` is
/// (`results[0].hypothesis.class_id`); ids not listed are unknown, which agree with any
/// landmark's class.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DetectionClasses {
    by_id: Vec<(String, crate::core::LandmarkClass)>,
}

impl DetectionClasses {
    /// From `class_id=pole` / `class_id=corner` entries (`unknown` is accepted too). An
    /// entry without `=`, with an empty id, another class or an id given twice is an error.
    pub fn parse(entries: &[String]) -> Result<DetectionClasses, String> {
        use crate::core::LandmarkClass;
        let mut by_id: Vec<(String, LandmarkClass)> = Vec::new();
        for entry in entries {
            let Some((id, class)) = entry.split_once('=') else {
                return Err(format!("'{entry}' is not class_id=pole|corner"));
            };
            let class = match class.trim() {
                "pole" => LandmarkClass::Pole,
                "corner" => LandmarkClass::Corner,
                "unknown" => LandmarkClass::Unknown,
                other => {
                    return Err(format!(
                        "'{entry}': the class must be pole, corner or unknown, not '{other}'"
                    ))
                }
            };
            if id.is_empty() {
                return Err(format!("'{entry}': the class_id is empty"));
            }
            if by_id.iter().any(|(known, _)| known == id) {
                return Err(format!("class_id '{id}' is given twice"));
            }
            by_id.push((id.to_string(), class));
        }
        Ok(DetectionClasses { by_id })
    }

    /// The class of a detection's `class_id` (unknown when not listed).
    pub fn class_of(&self, class_id: &str) -> crate::core::LandmarkClass {
        self.by_id
            .iter()
            .find(|(id, _)| id == class_id)
            .map_or(crate::core::LandmarkClass::Unknown, |(_, c)| *c)
    }

    /// The entries as the parameter reads them.
    pub fn entries(&self) -> Vec<String> {
        self.by_id
            .iter()
            .map(|(id, class)| format!("{id}={}", class.name()))
            .collect()
    }
}

/// Where the inputs come from.
#[derive(Debug, Clone, PartialEq)]
pub struct InputParams {
    /// Vehicle pose topic.
    pub pose_topic: String,
    /// Its type.
    pub pose_type: PoseType,
    /// MatchedLandmarks topic.
    pub matches_topic: String,
    /// LandmarkMap topic of the prior map.
    pub prior_map_topic: String,
    /// Or a CSV file (`id,x,y,z,class`); empty = none.
    pub prior_map_file: Option<PathBuf>,
    /// LandmarkMap topic of the localiser's active map; empty = the reference map (the prior
    /// map) is what the localiser runs on.
    pub localiser_map_topic: String,
    /// The vehicle's frame, which the sensors' mounts are given in.
    pub base_frame: String,
    /// Where the vehicle's pose comes from: the pose topic or the transform tree.
    pub pose_source: crate::frames::PoseSource,
    /// How much /tf the transform buffer keeps, seconds (and how long a scan or pose waits
    /// for its transforms).
    pub tf_cache_s: f64,
    /// Raw detections per scan (with `association_source: detections`).
    pub detections_topic: String,
    /// Their type.
    pub detections_type: DetectionsType,
    /// The landmark class of each Detection3D class id.
    pub detection_classes: DetectionClasses,
}

impl InputParams {
    /// The topics as the offline doors find them in bags: relative names resolved against
    /// the root namespace ([`crate::topics::under_default_node`]), as a node started without
    /// a namespace subscribes to them.
    pub fn in_root_namespace(&self) -> InputParams {
        self.resolved_by(&crate::node::names::Names::root())
    }

    /// The topics as a node named `names` (its namespace, node name and `-r` remaps)
    /// subscribes to them, and so as its recording holds them.
    pub fn resolved_by(&self, names: &crate::node::names::Names) -> InputParams {
        let resolve = |t: &str| names.resolve_topic(t);
        InputParams {
            pose_topic: resolve(&self.pose_topic),
            matches_topic: resolve(&self.matches_topic),
            prior_map_topic: resolve(&self.prior_map_topic),
            localiser_map_topic: resolve(&self.localiser_map_topic),
            detections_topic: resolve(&self.detections_topic),
            ..self.clone()
        }
    }

    /// The localiser-map topic must not be another input's: which map a message on it is
    /// would be ambiguous. Compared as resolved in the root namespace, so `a` and `/a` clash.
    fn validate(&self) -> Result<(), ParamsError> {
        let resolved = self.in_root_namespace();
        let topic = &resolved.localiser_map_topic;
        let prior_topic = resolved
            .prior_map_file
            .is_none()
            .then_some(&resolved.prior_map_topic);
        let clash = [
            Some(&resolved.pose_topic),
            Some(&resolved.matches_topic),
            prior_topic,
        ]
        .into_iter()
        .flatten()
        .any(|t| t == topic);
        if !topic.is_empty() && clash {
            return Err(ParamsError::Invalid {
                name: "localiser_map_topic".into(),
                reason: format!(
                    "'{topic}' is already another input's topic (\"\" when the localiser runs \
                     on the reference map itself)"
                ),
            });
        }
        Ok(())
    }
}

impl Default for InputParams {
    fn default() -> Self {
        InputParams {
            // Relative, as nav2's are: `-r __ns:=/robot1` moves the inputs with the outputs.
            pose_topic: "localisation/pose".into(),
            pose_type: PoseType::PoseWithCovarianceStamped,
            matches_topic: "localisation/matched_landmarks".into(),
            prior_map_topic: "map/landmarks".into(),
            prior_map_file: None,
            localiser_map_topic: String::new(),
            base_frame: "base_link".into(),
            pose_source: crate::frames::PoseSource::Topic,
            tf_cache_s: crate::tf::DEFAULT_CACHE_S,
            detections_topic: "perception/detections".into(),
            detections_type: DetectionsType::Detections,
            detection_classes: DetectionClasses::default(),
        }
    }
}

/// The live node's own parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeParams {
    /// Input QoS: reliable (default) or best_effort (sensor-data localisers).
    pub input_reliable: bool,
    /// Reader history depth of the input subscriptions.
    pub input_queue_depth: usize,
    /// Most messages per input waiting for the pipeline while it is busy; past this the node
    /// stops taking from DDS (back-pressure), whose reader holds `input_queue_depth` more.
    pub input_backlog_messages: usize,
    /// Republish `~/scored_map` during a session every this many seconds (0: at session end only).
    pub publish_period_s: f64,
    /// Text markers (id and score) only while the map has at most this many landmarks.
    pub markers_text_max: usize,
    /// Largest output message, in bytes (about): bigger maps and marker sets go out in parts,
    /// so that a reader with default socket buffers is never flooded (Fast DDS: ~208 KB).
    pub output_part_bytes: usize,
    /// Pace published parts to at most this many bytes per second (0: unpaced). The default,
    /// 3 MB/s, is about half of what rclpy deserialises ScoredMap parts at (~6 MB/s measured
    /// on a loaded 2-core machine): a default rclpy subscriber (KEEP_LAST 10) that falls
    /// behind loses parts to its own history, and no DDS acknowledgement tells a writer so.
    pub output_rate_bytes_per_s: u64,
    /// Take time from /clock (rosgraph_msgs/Clock) instead of the system clock.
    pub use_sim_time: bool,
    /// What `~/save_map` writes: comma-separated formats of [`crate::export`].
    pub save_map_formats: String,
    /// The map frame's WGS84 origin for GeoJSON, degrees (ROS parameter NaN: not set).
    pub map_origin_lat: Option<f64>,
    /// ... longitude.
    pub map_origin_lon: Option<f64>,
    /// Start Unconfigured and follow the ROS 2 lifecycle (`~/change_state`).
    pub managed: bool,
    /// rclcpp's `qos_overrides./TOPIC.ENTITY.POLICY` parameters, by full name, in the order
    /// given (a later one for the same name replaces it).
    pub qos_overrides: Vec<(String, QosOverride)>,
    /// /diagnostics decides its level over this much of the running session, seconds.
    pub diagnostics_window_s: f64,
    /// /diagnostics is WARN when the window's dropped fraction exceeds this.
    pub diagnostics_drop_warn: f64,
}

/// One of rclcpp's QoS override parameters, `qos_overrides./TOPIC.ENTITY.POLICY`: read at
/// start-up (read-only, as in rclcpp). The node honours those for its input subscriptions,
/// where they win over input_reliability and input_queue_depth.
#[derive(Debug, Clone, PartialEq)]
pub struct QosOverride {
    /// The fully qualified topic (`/localisation/pose`).
    pub topic: String,
    /// `subscription` or `publisher`.
    pub entity: String,
    /// What it sets.
    pub policy: QosPolicy,
}

/// The policies an override may set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QosPolicy {
    /// `reliability`: reliable (true) or best_effort.
    Reliable(bool),
    /// `history`: keep_all (true) or keep_last.
    KeepAll(bool),
    /// `depth`: the keep_last depth.
    Depth(usize),
    /// `durability`: transient_local (true) or volatile.
    TransientLocal(bool),
}

impl QosOverride {
    /// Parses `qos_overrides./TOPIC.ENTITY.POLICY` = `value`.
    fn parse(name: &str, v: &Value) -> Result<QosOverride, ParamsError> {
        let bad = |reason: String| ParamsError::Invalid {
            name: name.to_string(),
            reason,
        };
        let rest = name.strip_prefix("qos_overrides.").unwrap_or(name);
        let mut parts = rest.rsplitn(3, '.');
        let (policy, entity, topic) =
            match (parts.next(), parts.next(), parts.next()) {
                (Some(p), Some(e), Some(t)) if t.starts_with('/') => (p, e, t),
                _ => return Err(bad(
                    "expected qos_overrides./TOPIC.subscription.POLICY (a fully qualified topic)"
                        .into(),
                )),
            };
        if entity != "subscription" && entity != "publisher" {
            return Err(bad(format!("'{entity}' is not subscription or publisher")));
        }
        let word = |choices: [&str; 2]| -> Result<bool, ParamsError> {
            match v.as_str() {
                Some(w) if w == choices[0] => Ok(true),
                Some(w) if w == choices[1] => Ok(false),
                _ => Err(bad(format!(
                    "must be {} or {}, got {}",
                    choices[0],
                    choices[1],
                    show(v)
                ))),
            }
        };
        let policy = match policy {
            "reliability" => QosPolicy::Reliable(word(["reliable", "best_effort"])?),
            "history" => QosPolicy::KeepAll(word(["keep_all", "keep_last"])?),
            "durability" => QosPolicy::TransientLocal(word(["transient_local", "volatile"])?),
            "depth" => match v.as_u64() {
                Some(d) if d >= 1 => QosPolicy::Depth(d as usize),
                _ => return Err(bad(format!("must be an integer >= 1, got {}", show(v)))),
            },
            other => {
                return Err(bad(format!(
                    "'{other}' is not one of reliability, history, depth, durability"
                )))
            }
        };
        Ok(QosOverride {
            topic: topic.to_string(),
            entity: entity.to_string(),
            policy,
        })
    }

    /// The value as the parameter services show it.
    pub fn value_text(&self) -> ParamValue {
        let word =
            |b: bool, yes: &str, no: &str| ParamValue::String(if b { yes } else { no }.into());
        match self.policy {
            QosPolicy::Reliable(b) => word(b, "reliable", "best_effort"),
            QosPolicy::KeepAll(b) => word(b, "keep_all", "keep_last"),
            QosPolicy::TransientLocal(b) => word(b, "transient_local", "volatile"),
            QosPolicy::Depth(d) => ParamValue::Integer(d as i64),
        }
    }
}

impl Default for NodeParams {
    fn default() -> Self {
        NodeParams {
            input_reliable: true,
            input_queue_depth: 1000,
            input_backlog_messages: 100_000,
            publish_period_s: 0.0,
            markers_text_max: 2000,
            output_part_bytes: 32768,
            output_rate_bytes_per_s: 3_000_000,
            use_sim_time: false,
            save_map_formats: "csv".into(),
            map_origin_lat: None,
            map_origin_lon: None,
            managed: false,
            qos_overrides: Vec::new(),
            diagnostics_window_s: 60.0,
            diagnostics_drop_warn: 0.01,
        }
    }
}

/// All parameters.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Params {
    /// The scoring core's.
    pub core: CoreParams,
    /// The score model's.
    pub model: ModelParams,
    /// The inputs'.
    pub input: InputParams,
    /// The live node's.
    pub node: NodeParams,
    /// Each sensor family's values as given (`N.range_m`...), by sensor name, whether or not
    /// `sensors` names it (yet): see `sensors.rs`.
    sensor_families: std::collections::BTreeMap<String, crate::core::SensorModel>,
}

/// A parameter that cannot be taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamsError {
    /// Not a parameter of map_scorer.
    #[error("unknown parameter '{0}'")]
    Unknown(String),
    /// The value has the wrong type.
    #[error("parameter '{name}' must be {expected}, got {found}")]
    Type {
        /// The parameter.
        name: String,
        /// What it needs.
        expected: &'static str,
        /// What was given.
        found: String,
    },
    /// The value is of the right type but cannot work.
    #[error("parameter '{name}': {reason}")]
    Invalid {
        /// The parameter.
        name: String,
        /// Why.
        reason: String,
    },
    /// The file cannot be read or is not a ROS parameter file.
    #[error("{path}: {reason}")]
    File {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

fn show(v: &Value) -> String {
    serde_yaml_ng::to_string(v)
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| format!("{v:?}"))
}

fn as_f64(name: &str, v: &Value) -> Result<f64, ParamsError> {
    v.as_f64().ok_or_else(|| ParamsError::Type {
        name: name.into(),
        expected: "a number",
        found: show(v),
    })
}

fn as_u64(name: &str, v: &Value) -> Result<u64, ParamsError> {
    v.as_u64().ok_or_else(|| ParamsError::Type {
        name: name.into(),
        expected: "a non-negative integer",
        found: show(v),
    })
}

fn as_str<'a>(name: &str, v: &'a Value) -> Result<&'a str, ParamsError> {
    v.as_str().ok_or_else(|| ParamsError::Type {
        name: name.into(),
        expected: "a string",
        found: show(v),
    })
}

fn as_list<'a>(
    name: &str,
    v: &'a Value,
    expected: &'static str,
) -> Result<&'a Vec<Value>, ParamsError> {
    v.as_sequence().ok_or_else(|| ParamsError::Type {
        name: name.into(),
        expected,
        found: show(v),
    })
}

impl Params {
    /// The frame a scan of `sensor` (an index into `core.sensors`) is in: the sensor's,
    /// or with no sensors configured `base_frame` (the detections are read as the vehicle's
    /// then). What `~/matched_landmarks` stamps on the node's associations.
    pub fn sensor_frame(&self, sensor: u16) -> &str {
        self.core
            .sensors
            .get(sensor as usize)
            .map_or(self.input.base_frame.as_str(), |s| s.frame_id.as_str())
    }

    /// Sets one parameter from a YAML value (its entry in [`PARAMETERS`] does).
    pub fn set(&mut self, name: &str, v: &Value) -> Result<(), ParamsError> {
        if name.starts_with("qos_overrides.") {
            let o = QosOverride::parse(name, v)?;
            let list = &mut self.node.qos_overrides;
            list.retain(|(n, _)| n != name);
            list.push((name.to_string(), o));
            return Ok(());
        }
        if self.set_sensor_field(name, v)? {
            return Ok(());
        }
        parameter(name)
            .ok_or_else(|| ParamsError::Unknown(name.to_string()))?
            .set(self, v)
    }

    /// Checks the whole set (ranges, consistency).
    pub fn validate(&self) -> Result<(), ParamsError> {
        self.validate_sensor_families()?;
        self.core.validate().map_err(|e| ParamsError::Invalid {
            name: e.name.into(),
            reason: format!("{} ({})", e.reason, e.value),
        })?;
        self.model.validate().map_err(|e| ParamsError::Invalid {
            name: e.name.into(),
            reason: e.reason,
        })?;
        self.input.validate()
    }

    /// Sets a parameter from a command-line value (`-p name:=value`), read as a YAML scalar
    /// as ROS reads it.
    pub fn set_from_text(&mut self, name: &str, text: &str) -> Result<(), ParamsError> {
        let value: Value = serde_yaml_ng::from_str(text).unwrap_or_else(|_| Value::from(text));
        self.set(name, &value)
    }

    /// Applies a ROS parameter file for node `node` (name, with or without namespace).
    /// Returns the warnings (unknown parameters under `/**`).
    pub fn apply_file(&mut self, path: &Path, node: &str) -> Result<Vec<String>, ParamsError> {
        let file_error = |reason: String| ParamsError::File {
            path: path.to_path_buf(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| file_error(e.to_string()))?;
        let doc: Value = serde_yaml_ng::from_str(&text).map_err(|e| file_error(e.to_string()))?;
        let top = doc.as_mapping().ok_or_else(|| {
            file_error(
                "not a ROS parameter file (expected `node_name: ros__parameters: ...`)".into(),
            )
        })?;
        let base = node.rsplit('/').next().unwrap_or(node);
        let mut sections: Vec<(bool, &Value)> = Vec::new(); // (wildcard, ros__parameters)
        for (key, section) in top {
            let key = key.as_str().unwrap_or_default();
            let wildcard = key == "/**";
            let ours = key == base
                || key == node
                || key.trim_start_matches('/') == node.trim_start_matches('/');
            if !(wildcard || ours) {
                continue; // another node's parameters
            }
            let params = section
                .get("ros__parameters")
                .ok_or_else(|| file_error(format!("section '{key}' has no ros__parameters")))?;
            sections.push((wildcard, params));
        }
        // The wildcard first, so the node's own section wins.
        sections.sort_by_key(|(wildcard, _)| !wildcard);
        let mut warnings = Vec::new();
        for (wildcard, params) in sections {
            let mut flat = Vec::new();
            flatten("", params, &mut flat);
            for (name, value) in flat {
                match self.set(&name, value) {
                    Err(ParamsError::Unknown(n)) if wildcard => warnings.push(format!(
                        "{}: ignoring parameter '{n}' under /** (not one of map_scorer's)",
                        path.display()
                    )),
                    Err(e) => return Err(file_error(e.to_string())),
                    Ok(()) => {}
                }
            }
        }
        Ok(warnings)
    }
}

fn flatten<'a>(prefix: &str, v: &'a Value, out: &mut Vec<(String, &'a Value)>) {
    match v.as_mapping() {
        Some(map) => {
            for (k, child) in map {
                let key = k.as_str().map(str::to_string).unwrap_or_else(|| show(k));
                let name = if prefix.is_empty() {
                    key
                } else {
                    format!("{prefix}.{key}")
                };
                flatten(&name, child, out);
            }
        }
        None => out.push((prefix.to_string(), v)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> PathBuf {
        let path = std::env::temp_dir().join(format!(
            "map_scorer_params_{name}_{}.yaml",
            std::process::id()
        ));
        std::fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn the_shipped_file_gives_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/map_scorer.yaml");
        let mut p = Params::default();
        assert!(p.apply_file(&path, "map_scorer").unwrap().is_empty());
        assert_eq!(p, Params::default());
    }

    #[test]
    fn own_section_wins_over_the_wildcard_and_unknowns_are_told_apart() {
        let path = write(
            "sections",
            "/**:\n  ros__parameters:\n    use_sim_time: true\n    robot_radius: 0.3\n    session_gap_s: 30\n    pose_topic: /a\n\
             map_scorer:\n  ros__parameters:\n    pose_topic: /b\n    pose_type: nav_msgs/Odometry\n    alphas: [1, 0.5]\n\
             other_node:\n  ros__parameters:\n    whatever: 1\n",
        );
        let mut p = Params::default();
        let warnings = p.apply_file(&path, "map_scorer").unwrap();
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(warnings[0].contains("robot_radius"));
        assert!(p.node.use_sim_time);
        assert_eq!(p.input.pose_topic, "/b");
        assert_eq!(p.input.pose_type, PoseType::Odometry);
        assert_eq!(p.core.session_gap_s, 30.0);
        assert_eq!(p.model.alphas, vec![1.0, 0.5]);
        let own = write(
            "unknown",
            "map_scorer:\n  ros__parameters:\n    sesion_gap_s: 3.0\n",
        );
        let e = Params::default()
            .apply_file(&own, "map_scorer")
            .unwrap_err();
        assert!(
            e.to_string().contains("unknown parameter 'sesion_gap_s'"),
            "{e}"
        );
    }

    #[test]
    fn ill_typed_values_name_the_parameter_and_the_type() {
        let path = write(
            "types",
            "map_scorer:\n  ros__parameters:\n    session_gap_s: soon\n",
        );
        let e = Params::default()
            .apply_file(&path, "/map_scorer")
            .unwrap_err();
        assert!(
            e.to_string()
                .contains("'session_gap_s' must be a number, got soon"),
            "{e}"
        );
        let mut p = Params::default();
        assert!(matches!(
            p.set("pose_type", &Value::from("sensor_msgs/msg/Imu")),
            Err(ParamsError::Invalid { .. })
        ));
        assert!(p
            .set("predictors", &serde_yaml_ng::from_str("[height]").unwrap())
            .is_err());
        assert!(p.set("cv_folds", &Value::from(-3)).is_err());
        let bad = write("notros", "- a\n- b\n");
        assert!(Params::default().apply_file(&bad, "map_scorer").is_err());
        let mut p = Params::default();
        p.set("bearing_bin_deg", &Value::from(7.0)).unwrap();
        assert!(p
            .validate()
            .unwrap_err()
            .to_string()
            .contains("bearing_bin_deg"));
    }

    #[test]
    fn qos_overrides_are_read_as_rclcpp_names_them() {
        let mut p = Params::default();
        let yaml = |s: &str| serde_yaml_ng::from_str::<Value>(s).unwrap();
        p.set(
            "qos_overrides./localisation/pose.subscription.reliability",
            &yaml("best_effort"),
        )
        .unwrap();
        p.set(
            "qos_overrides./localisation/pose.subscription.depth",
            &yaml("5"),
        )
        .unwrap();
        p.set(
            "qos_overrides./localisation/pose.subscription.depth",
            &yaml("7"),
        )
        .unwrap();
        assert_eq!(p.node.qos_overrides.len(), 2);
        let (_, depth) = &p.node.qos_overrides[1];
        assert_eq!(depth.topic, "/localisation/pose");
        assert_eq!(depth.policy, QosPolicy::Depth(7));
        assert_eq!(depth.value_text(), ParamValue::Integer(7));
        for (name, value) in [
            ("qos_overrides./x.subscription.reliability", "sometimes"),
            ("qos_overrides./x.subscription.depth", "0"),
            ("qos_overrides./x.subscription.lifespan", "1"),
            ("qos_overrides./x.client.depth", "1"),
            ("qos_overrides.relative.subscription.depth", "1"),
        ] {
            let err = p.set(name, &yaml(value)).unwrap_err().to_string();
            assert!(err.contains(name), "{err}");
        }
        // Nested, as in a parameter file.
        let dir = std::env::temp_dir().join(format!("qos_overrides_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("p.yaml");
        std::fs::write(
            &file,
            "map_scorer:\n  ros__parameters:\n    qos_overrides:\n      /localisation/pose:\n        \
             subscription:\n          history: keep_all\n",
        )
        .unwrap();
        let mut q = Params::default();
        q.apply_file(&file, "map_scorer").unwrap();
        assert_eq!(q.node.qos_overrides[0].1.policy, QosPolicy::KeepAll(true));
    }

    #[test]
    fn the_diagnostics_window_and_threshold_are_checked() {
        let mut p = Params::default();
        for (name, bad) in [
            ("diagnostics_window_s", "0.0"),
            ("diagnostics_window_s", "-5"),
            ("diagnostics_drop_warn", "1.5"),
            ("diagnostics_drop_warn", "-0.1"),
        ] {
            let err = p.set_from_text(name, bad).unwrap_err().to_string();
            assert!(err.contains(name), "{err}");
        }
        p.set_from_text("diagnostics_drop_warn", "0").unwrap();
        assert_eq!(p.node.diagnostics_drop_warn, 0.0);
    }

    #[test]
    fn relative_inputs_resolve_against_the_root_namespace_for_bags() {
        let bags = InputParams::default().in_root_namespace();
        assert_eq!(bags.pose_topic, "/localisation/pose");
        assert_eq!(bags.matches_topic, "/localisation/matched_landmarks");
        assert_eq!(bags.prior_map_topic, "/map/landmarks");
        assert_eq!(bags.localiser_map_topic, "");
    }

    #[test]
    fn inputs_resolve_as_a_namespaced_and_remapped_node_subscribes() {
        let names = crate::node::names::Names::from_rules(&[
            "__ns:=/robot1".into(),
            "/robot1/localisation/pose:=/amcl_pose".into(),
            "other_node:map/landmarks:=/nowhere".into(),
        ])
        .unwrap();
        let bags = InputParams::default().resolved_by(&names);
        assert_eq!(bags.pose_topic, "/amcl_pose");
        assert_eq!(bags.matches_topic, "/robot1/localisation/matched_landmarks");
        assert_eq!(bags.prior_map_topic, "/robot1/map/landmarks");
        assert_eq!(bags.localiser_map_topic, "", "no topic stays none");
        assert_eq!(
            names.resolve_topic("/tf"),
            "/tf",
            "absolute: a namespace does not move it"
        );
        let err = crate::node::names::Names::from_rules(&["no-assignment".into()]).unwrap_err();
        assert!(err.to_string().contains("--remap"), "{err}");
    }

    #[test]
    fn the_localiser_map_topic_must_not_be_another_inputs() {
        let mut p = Params::default();
        p.set_from_text("localiser_map_topic", "/localiser/map")
            .unwrap();
        p.validate().unwrap();
        p.set_from_text("localiser_map_topic", "/map/landmarks")
            .unwrap();
        let e = p.validate().unwrap_err().to_string();
        assert!(
            e.contains("localiser_map_topic") && e.contains("already"),
            "{e}"
        );
        // With the reference map from a file, its topic is free for the localiser's map.
        p.set_from_text("prior_map_file", "map.csv").unwrap();
        p.validate().unwrap();
        p.set_from_text("localiser_map_topic", "/localisation/pose")
            .unwrap();
        assert!(p.validate().is_err());
    }

    /// The error texts as they were before the table (users and tests match them).
    #[test]
    fn error_texts_are_unchanged() {
        let cases = [
            ("sesion_gap_s", "3.0", "unknown parameter 'sesion_gap_s'"),
            (
                "map_frame",
                "[a]",
                "parameter 'map_frame' must be a string, got - a",
            ),
            (
                "cv_folds",
                "-3",
                "parameter 'cv_folds' must be a non-negative integer, got -3",
            ),
            (
                "alphas",
                "0.5",
                "parameter 'alphas' must be a list of numbers, got 0.5",
            ),
            (
                "alphas",
                "[a]",
                "parameter 'alphas' must be a number, got a",
            ),
            (
                "predictors",
                "detections",
                "parameter 'predictors' must be a list of predictor names, got detections",
            ),
            (
                "predictors",
                "[height]",
                "parameter 'predictors': unknown predictor 'height' (known: detections, \
                 spanned_angle, track_length, detection_area, possible_spanned_angle, \
                 concentration_ratio, cr_x_detections)",
            ),
            (
                "label_mode",
                "some",
                "parameter 'label_mode': label_mode must be 'exposed' or 'all', not 'some'",
            ),
            (
                "pose_type",
                "sensor_msgs/msg/Imu",
                "parameter 'pose_type': 'sensor_msgs/msg/Imu' is not one of \
                 geometry_msgs/msg/PoseWithCovarianceStamped, geometry_msgs/msg/PoseStamped, \
                 nav_msgs/msg/Odometry",
            ),
            (
                "input_reliability",
                "fast",
                "parameter 'input_reliability': 'fast' is not reliable or best_effort",
            ),
            (
                "input_queue_depth",
                "0",
                "parameter 'input_queue_depth': must be at least 1",
            ),
            (
                "input_backlog_messages",
                "0",
                "parameter 'input_backlog_messages': must be at least 1",
            ),
            (
                "publish_period_s",
                "-1",
                "parameter 'publish_period_s': must be >= 0, got -1",
            ),
            (
                "output_part_bytes",
                "1000",
                "parameter 'output_part_bytes': must be at least 1024, got 1000",
            ),
            (
                "use_sim_time",
                "yes",
                "parameter 'use_sim_time' must be true or false, got yes",
            ),
        ];
        for (name, text, expected) in cases {
            let e = Params::default().set_from_text(name, text).unwrap_err();
            assert_eq!(e.to_string(), expected, "{name}: {text}");
        }
    }
}
