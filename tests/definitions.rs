//! The generated Rust types against the interface files on disk, field by field: a change to
//! a `.msg` that the types do not follow (or the reverse) fails here.

mod common;

use common::canonical::field_names;
use map_scorer::msgs::idl::{self, MessageSpec};
use map_scorer::msgs::{map_scorer_msgs, visit_all_types, RosMessage, TypeVisitor};
use std::collections::BTreeMap;
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every interface file on disk, parsed: ROS name -> spec.
fn specs_on_disk() -> BTreeMap<String, MessageSpec> {
    let mut out = BTreeMap::new();
    let mut packages = vec![(root().join("msg"), "map_scorer_msgs".to_string())];
    for entry in std::fs::read_dir(root().join("src/msgs/ros_defs")).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        packages.push((path, name));
    }
    for (dir, package) in packages {
        for ns in ["msg", "srv"] {
            let Ok(entries) = std::fs::read_dir(dir.join(ns)) else {
                continue;
            };
            for entry in entries {
                let path = entry.unwrap().path();
                let name = path.file_stem().unwrap().to_str().unwrap().to_string();
                let text = std::fs::read_to_string(&path).unwrap();
                let parsed = if ns == "msg" {
                    vec![idl::parse_message(&package, ns, &name, &text).unwrap()]
                } else {
                    let (a, b) = idl::parse_service(&package, &name, &text).unwrap();
                    vec![a, b]
                };
                for spec in parsed {
                    out.insert(spec.ros_name(), spec);
                }
            }
        }
    }
    out
}

#[test]
fn every_type_matches_its_file_field_by_field() {
    struct Check {
        specs: BTreeMap<String, MessageSpec>,
        checked: usize,
    }
    impl TypeVisitor for Check {
        fn visit<T: RosMessage>(&mut self) {
            let spec = self
                .specs
                .get(T::ROS_NAME)
                .unwrap_or_else(|| panic!("{}: no interface file on disk", T::ROS_NAME));
            assert_eq!(T::DDS_TYPE_NAME, spec.dds_type_name());
            assert_eq!(T::DEFINITION, spec.text, "{}: definition text", T::ROS_NAME);
            let declared: Vec<(String, String)> = T::FIELDS
                .iter()
                .map(|f| (f.name.to_string(), f.ros_type.to_string()))
                .collect();
            let on_disk: Vec<(String, String)> = spec
                .fields
                .iter()
                .map(|f| (f.name.clone(), f.ros_type()))
                .collect();
            assert_eq!(declared, on_disk, "{}: fields", T::ROS_NAME);
            // What the Rust struct really holds, as serde (and so the codec) sees it.
            let mut expected: Vec<String> = spec.fields.iter().map(|f| f.name.clone()).collect();
            if expected.is_empty() {
                expected.push("structure_needs_at_least_one_member".into());
            }
            assert_eq!(
                field_names(&T::default()),
                expected,
                "{}: struct",
                T::ROS_NAME
            );
            self.checked += 1;
        }
    }
    let specs = specs_on_disk();
    let total = specs.len();
    let mut check = Check { specs, checked: 0 };
    visit_all_types(&mut check);
    assert_eq!(
        check.checked, total,
        "every file on disk has a generated type"
    );
}

#[test]
fn schemas_carry_every_dependency_once_as_rosbag2_writes_them() {
    let specs = specs_on_disk();
    let by_short: BTreeMap<String, &MessageSpec> = specs
        .values()
        .map(|s| (format!("{}/{}", s.package, s.name), s))
        .collect();
    struct Check<'a>(&'a BTreeMap<String, &'a MessageSpec>);
    impl TypeVisitor for Check<'_> {
        fn visit<T: RosMessage>(&mut self) {
            assert!(T::SCHEMA.starts_with(T::DEFINITION), "{}", T::ROS_NAME);
            // Walk the closure of dependencies independently of the generator.
            let root = self
                .0
                .values()
                .find(|s| s.ros_name() == T::ROS_NAME)
                .unwrap();
            let mut stack: Vec<String> = root.dependencies.iter().cloned().collect();
            let mut closure = std::collections::BTreeSet::new();
            while let Some(dep) = stack.pop() {
                if closure.insert(dep.clone()) {
                    stack.extend(self.0[&dep].dependencies.iter().cloned());
                }
            }
            let separator = format!("{}\nMSG: ", "=".repeat(80));
            assert_eq!(
                T::SCHEMA.matches(&separator).count(),
                closure.len(),
                "{}: one section per dependency",
                T::ROS_NAME
            );
            for dep in &closure {
                let section = format!("\n{separator}{dep}\n{}", self.0[dep].text);
                assert!(
                    T::SCHEMA.contains(&section),
                    "{}: section {dep}",
                    T::ROS_NAME
                );
            }
        }
    }
    visit_all_types(&mut Check(&by_short));
}

#[test]
fn marker_array_schema_order_is_depth_first_sorted() {
    let schema = map_scorer::msgs::visualization_msgs::MarkerArray::SCHEMA;
    let order: Vec<&str> = schema
        .lines()
        .filter_map(|l| l.strip_prefix("MSG: "))
        .collect();
    assert_eq!(
        order,
        [
            "visualization_msgs/Marker",
            "builtin_interfaces/Duration",
            "geometry_msgs/Point",
            "geometry_msgs/Pose",
            "geometry_msgs/Quaternion",
            "geometry_msgs/Vector3",
            "sensor_msgs/CompressedImage",
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "std_msgs/ColorRGBA",
            "visualization_msgs/MeshFile",
            "visualization_msgs/UVCoordinate",
        ]
    );
}

#[test]
fn our_fields_are_valid_in_every_rosidl_language() {
    // rosidl generates Python and C++ from these; a Python keyword stops the build
    // (why ScoredMap says elastic_net_lambda and not lambda).
    const PYTHON_KEYWORDS: &[&str] = &[
        "False", "None", "True", "and", "as", "assert", "async", "await", "break", "class",
        "continue", "def", "del", "elif", "else", "except", "finally", "for", "from", "global",
        "if", "import", "in", "is", "lambda", "nonlocal", "not", "or", "pass", "raise", "return",
        "try", "while", "with", "yield",
    ];
    for spec in specs_on_disk().values() {
        if spec.package != "map_scorer_msgs" {
            continue;
        }
        for field in &spec.fields {
            assert!(
                !PYTHON_KEYWORDS.contains(&field.name.as_str()),
                "{}: field {} is a Python keyword",
                spec.ros_name(),
                field.name
            );
        }
    }
}

#[test]
fn the_contract_fields_are_exactly_as_msg_names_them() {
    let names = |fields: &[map_scorer::msgs::FieldInfo]| -> Vec<String> {
        fields
            .iter()
            .map(|f| format!("{} {}", f.ros_type, f.name))
            .collect()
    };
    assert_eq!(
        names(map_scorer_msgs::ScoredLandmark::FIELDS),
        [
            "uint64 id",
            "uint8 landmark_class",
            "geometry_msgs/Point position",
            "float64 score",
            "bool kept",
            "uint32 detections",
            "float64 spanned_angle_deg",
            "float64 track_length_m",
            "float64 detection_area_m2",
            "float64 possible_spanned_angle_deg",
            "float64 concentration_ratio",
            "float64 distance_observed_m",
            "uint32 sessions_observed",
            "uint32 sessions_exposed",
            "float64 empirical_probability",
            "uint8 decision",
            "float64 persistence_probability",
            "uint32 sessions_since_observed",
        ]
    );
    use map_scorer::selection::Decision;
    type Sl = map_scorer_msgs::ScoredLandmark;
    let constants = [
        (Sl::DECISION_UNKNOWN, Decision::Unknown),
        (Sl::DECISION_KEPT_SCORE, Decision::KeptScore),
        (Sl::DECISION_KEPT_COVERAGE, Decision::KeptCoverage),
        (Sl::DECISION_KEPT_CAP, Decision::KeptCap),
        (Sl::DECISION_KEPT_OPERATOR, Decision::KeptOperator),
        (Sl::DECISION_DROPPED_SCORE, Decision::DroppedScore),
        (Sl::DECISION_DROPPED_OPERATOR, Decision::DroppedOperator),
        (Sl::DECISION_NOT_IN_MAP, Decision::NotInMap),
        (Sl::DECISION_DROPPED_VANISHED, Decision::DroppedVanished),
        (Sl::DECISION_PROPOSED, Decision::Proposed),
        (Sl::DECISION_ADDED, Decision::Added),
    ];
    for (i, (constant, decision)) in constants.into_iter().enumerate() {
        assert_eq!(constant as usize, i, "the constants' numbering");
        assert_eq!(decision.code(), constant, "{decision:?}");
    }
    assert_eq!(
        names(map_scorer_msgs::PruneMapRequest::FIELDS),
        [
            "uint8 mode",
            "float64 drop_fraction",
            "uint32 keep_count",
            "bool refit",
            "uint64[] keep_ids",
            "uint64[] drop_ids",
            "bool clear_pins",
            "uint64[] accept_ids",
            "uint64[] reject_ids",
        ]
    );
    assert_eq!(
        names(map_scorer_msgs::PruneMapResponse::FIELDS),
        [
            "bool success",
            "string message",
            "map_scorer_msgs/ScoredMap map",
            "uint32 kept_count",
            "uint32 landmark_count",
        ]
    );
    // The raw detections (for the evaluation's own data association) and their ground truth.
    assert_eq!(
        names(map_scorer_msgs::Detection::FIELDS),
        ["uint8 landmark_class", "geometry_msgs/Point position"]
    );
    assert_eq!(
        names(map_scorer_msgs::Detections::FIELDS),
        [
            "std_msgs/Header header",
            "map_scorer_msgs/Detection[] detections"
        ]
    );
    assert_eq!(
        names(map_scorer_msgs::DetectionSources::FIELDS),
        ["std_msgs/Header header", "int64[] source_ids"]
    );
    assert_eq!(
        map_scorer_msgs::Detections::DDS_TYPE_NAME,
        "map_scorer_msgs::msg::dds_::Detections_"
    );
    assert_eq!(map_scorer_msgs::PruneMapRequest::MODE_AUTO, 0);
    assert_eq!(map_scorer_msgs::PruneMapRequest::MODE_DROP_FRACTION, 1);
    assert_eq!(map_scorer_msgs::PruneMapRequest::MODE_KEEP_COUNT, 2);
    assert_eq!(map_scorer_msgs::PruneMapRequest::MODE_UNCHANGED, 3);
    assert_eq!(map_scorer_msgs::Landmark::CLASS_CORNER, 2);
    assert_eq!(
        <map_scorer_msgs::PruneMap as map_scorer::msgs::RosService>::ROS_NAME,
        "map_scorer_msgs/srv/PruneMap"
    );
    assert_eq!(
        map_scorer_msgs::PruneMapResponse::DDS_TYPE_NAME,
        "map_scorer_msgs::srv::dds_::PruneMap_Response_"
    );
}

#[test]
fn the_parser_names_the_line_of_a_bad_definition() {
    let cases = [
        ("float64 x\nfloat64\n", 2, "expected 'TYPE NAME'"),
        ("float64 Bad\n", 1, "bad field name"),
        ("uint8 lower=1\n", 1, "bad constant name"),
        ("# ok\nfloat64 x\nfloat64 x\n", 3, "duplicate field"),
        ("float64[abc] x\n", 1, "bad array size"),
        ("wstring w\n", 1, "wstring"),
        ("geometry_msgs/Point p 3\n", 1, "defaults"),
    ];
    for (text, line, message) in cases {
        let err = idl::parse_message("p", "msg", "T", text).unwrap_err();
        assert_eq!(err.line, line, "{text:?}: {err}");
        assert!(err.to_string().contains(message), "{text:?}: {err}");
        assert!(err.to_string().starts_with("p/msg/T:"), "{err}");
    }
    assert!(idl::parse_service("p", "S", "int32 a\n").is_err());
    let spec = idl::parse_message(
        "p",
        "msg",
        "T",
        "string<=8 s  # bounded\nint32[<=4] v\nfloat64 w 1\nstring NAME=\"a#b\" # c\n",
    )
    .unwrap();
    assert_eq!(spec.fields.len(), 3);
    assert_eq!(spec.fields[1].ros_type(), "int32[<=4]");
    assert_eq!(spec.constants[0].value, "\"a#b\"");
}

#[test]
fn the_parameter_file_documents_every_core_parameter_with_its_default() {
    let text = std::fs::read_to_string(root().join("config/map_scorer.yaml")).unwrap();
    let file: serde_json::Value = serde_yaml_ng::from_str(&text).unwrap();
    let documented = file["map_scorer"]["ros__parameters"]
        .as_object()
        .expect("map_scorer: ros__parameters:")
        .clone();
    let mut defaults = serde_json::to_value(map_scorer::core::CoreParams::default()).unwrap();
    let model = serde_json::to_value(map_scorer::model::ModelParams::default()).unwrap();
    defaults
        .as_object_mut()
        .unwrap()
        .extend(model.as_object().unwrap().clone());
    let defaults = defaults.as_object().unwrap();
    let mut missing: Vec<&String> = defaults
        .keys()
        .filter(|k| !documented.contains_key(*k) && *k != "sensors")
        .collect();
    missing.sort();
    assert!(
        missing.is_empty(),
        "parameters missing from config/map_scorer.yaml: {missing:?}"
    );
    for (name, value) in defaults {
        if name == "state_dir" {
            assert_eq!(documented[name], "", "state_dir has no default directory");
            continue;
        }
        if name == "sensors" {
            // ROS types no empty list: the file shows it commented out.
            assert_eq!(value, &serde_json::json!([]), "no sensors by default");
            assert!(text.contains("\n    # sensors: ["), "sensors is documented");
            continue;
        }
        assert_eq!(&documented[name], value, "default of {name}");
    }
}
