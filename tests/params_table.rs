//! The parameter table (`map_scorer::params::PARAMETERS`) is the one source of the parameters:
//! its entries are consistent with themselves, and `config/map_scorer.yaml`, which documents
//! them by hand, says what the table says: the same names, each value the table's default with
//! the ROS type the node declares it with, and the table's unit as the `[unit]` prefix of the
//! comment block above the key (none for a unitless parameter).

use map_scorer::params::{Access, ParamValue, Params, RosType, PARAMETERS};
use serde_yaml_ng::Value;
use std::collections::BTreeSet;
use std::path::Path;

fn shipped_yaml() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/map_scorer.yaml");
    std::fs::read_to_string(path).unwrap()
}

/// The value as ROS 2 types a parameter-file scalar or list: `60` is an integer, `60.0` a
/// double (a node declaring a double refuses `60`), a list takes the type of its items.
fn ros_typed(v: &Value) -> Result<ParamValue, String> {
    let scalar = |v: &Value| match v {
        Value::Bool(b) => Ok(ParamValue::Bool(*b)),
        Value::Number(n) if n.is_f64() => Ok(ParamValue::Double(n.as_f64().unwrap())),
        Value::Number(n) => n
            .as_i64()
            .map(ParamValue::Integer)
            .ok_or_else(|| format!("{n} is no i64")),
        Value::String(s) => Ok(ParamValue::String(s.clone())),
        other => Err(format!("{other:?} is no ROS parameter value")),
    };
    let Value::Sequence(items) = v else {
        return scalar(v);
    };
    let items = items.iter().map(scalar).collect::<Result<Vec<_>, _>>()?;
    let strings: Option<Vec<String>> = items
        .iter()
        .map(|i| match i {
            ParamValue::String(s) => Some(s.clone()),
            _ => None,
        })
        .collect();
    let doubles: Option<Vec<f64>> = items
        .iter()
        .map(|i| match i {
            ParamValue::Double(x) => Some(*x),
            _ => None,
        })
        .collect();
    match (items.is_empty(), strings, doubles) {
        (true, ..) => Err("an empty list has no ROS type".into()),
        (false, Some(s), _) => Ok(ParamValue::StringArray(s)),
        (false, _, Some(d)) => Ok(ParamValue::DoubleArray(d)),
        _ => Err(format!("{items:?} is no string or double array")),
    }
}

/// The parameters of the file's `map_scorer` section, in file order.
fn yaml_parameters(text: &str) -> Vec<(String, Value)> {
    let doc: Value = serde_yaml_ng::from_str(text).unwrap();
    let section = doc["map_scorer"]["ros__parameters"].as_mapping().unwrap();
    section
        .iter()
        .map(|(k, v)| (k.as_str().unwrap().to_string(), v.clone()))
        .collect()
}

/// Each key under `ros__parameters` with the `[unit]` prefix of the comment block right above
/// it (if any). A blank line ends a block, and `# ---- ... ----` section headers belong to no
/// parameter, so the block of the first key after a header starts below the header.
fn yaml_units(text: &str) -> Vec<(String, Option<String>)> {
    let mut out = Vec::new();
    let mut block: Vec<&str> = Vec::new();
    let mut key_indent = None;
    let mut inside = false;
    for line in text.lines() {
        let trimmed = line.trim_start();
        let indent = line.len() - trimmed.len();
        if trimmed.starts_with("ros__parameters:") {
            inside = true;
            continue;
        }
        if !inside || trimmed.is_empty() {
            block.clear();
            continue;
        }
        if let Some(comment) = trimmed.strip_prefix('#') {
            let comment = comment.trim();
            if comment.starts_with("----") {
                block.clear();
            } else {
                block.push(comment);
            }
            continue;
        }
        if *key_indent.get_or_insert(indent) == indent {
            let key = trimmed.split(':').next().unwrap().trim().to_string();
            let unit = block
                .first()
                .and_then(|first| first.strip_prefix('['))
                .map(|rest| rest.split(']').next().unwrap().to_string());
            out.push((key, unit));
        }
        block.clear();
    }
    out
}

/// Everything in which the file and the table disagree, one line each.
fn disagreements(text: &str) -> Vec<String> {
    let mut problems = Vec::new();
    let yaml = yaml_parameters(text);
    let in_yaml: BTreeSet<&str> = yaml.iter().map(|(n, _)| n.as_str()).collect();
    let in_table: BTreeSet<&str> = PARAMETERS.iter().map(|p| p.name).collect();
    for name in in_table.difference(&in_yaml) {
        // ROS types no empty list: a parameter whose default is one is documented by a
        // commented-out line of it.
        let empty_list = match PARAMETERS
            .iter()
            .find(|p| p.name == *name)
            .unwrap()
            .default_value()
        {
            ParamValue::StringArray(v) => v.is_empty(),
            ParamValue::DoubleArray(v) => v.is_empty(),
            _ => false,
        };
        if !(empty_list && text.contains(&format!("\n    # {name}: "))) {
            problems.push(format!("{name}: in the table, not in the file"));
        }
    }
    for name in in_yaml.difference(&in_table) {
        problems.push(format!("{name}: in the file, not in the table"));
    }
    for (name, value) in &yaml {
        let Some(p) = PARAMETERS.iter().find(|p| p.name == name) else {
            continue;
        };
        match ros_typed(value) {
            Ok(v) if v == p.default_value() => {}
            Ok(v) => problems.push(format!(
                "{name}: the file says {v:?} ({}), the table's default is {:?} ({})",
                v.ros_type().name(),
                p.default_value(),
                p.ros_type.name()
            )),
            Err(e) => problems.push(format!("{name}: {e}")),
        }
    }
    let units = yaml_units(text);
    let scanned: BTreeSet<&str> = units.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(scanned, in_yaml, "the comment scan missed keys");
    for (name, unit) in &units {
        let Some(p) = PARAMETERS.iter().find(|p| p.name == name) else {
            continue;
        };
        if unit.as_deref() != p.unit {
            problems.push(format!(
                "{name}: the comment's unit prefix is {unit:?}, the table's unit {:?}",
                p.unit
            ));
        }
    }
    problems
}

#[test]
fn the_shipped_file_and_the_table_agree() {
    let problems = disagreements(&shipped_yaml());
    assert!(
        problems.is_empty(),
        "config/map_scorer.yaml and params::PARAMETERS disagree:\n{}",
        problems.join("\n")
    );
}

/// The check above finds each kind of disagreement (so its silence means something).
#[test]
fn each_kind_of_disagreement_is_found() {
    let shipped = shipped_yaml();
    // Only what the edit adds counts, so a disagreement of the file itself is reported once,
    // by the test above, not here too.
    let base = disagreements(&shipped);
    let edit = |from: &str, to: &str| {
        assert!(shipped.contains(from), "{from}");
        let mut found = disagreements(&shipped.replacen(from, to, 1));
        found.retain(|p| !base.contains(p));
        found
    };
    let one = |problems: Vec<String>, needle: &str| {
        assert_eq!(problems.len(), 1, "{problems:#?}");
        assert!(problems[0].contains(needle), "{problems:#?}");
    };
    // A double written as an integer is an integer to ROS.
    one(
        edit("session_gap_s: 60.0", "session_gap_s: 60"),
        "session_gap_s: the file says Integer(60) (integer)",
    );
    one(edit("cv_folds: 10", "cv_folds: 10.0"), "cv_folds");
    one(edit("session_gap_s: 60.0", "session_gap_s: 61.0"), "61.0");
    one(
        edit("alphas: [0.1,", "alphas: [1,"),
        "alphas: [Integer(1), Double(0.5)",
    );
    one(
        edit("    cv_seed: 0\n", ""),
        "cv_seed: in the table, not in the file",
    );
    one(
        edit("    cv_seed: 0\n", "    cv_seed: 0\n    cv_sed: 0\n"),
        "cv_sed: in the file, not in the table",
    );
    one(
        edit("# [s] A gap in pose stamps", "# A gap in pose stamps, s"),
        "session_gap_s: the comment's unit prefix is None",
    );
    one(
        edit("# [s] A gap in pose stamps", "# [ms] A gap in pose stamps"),
        "session_gap_s: the comment's unit prefix is Some(\"ms\")",
    );
    one(
        edit("# Frame of the prior map", "# [m] Frame of the prior map"),
        "map_frame",
    );
    // A blank line parts a comment from the key below it.
    one(
        edit(
            "# [s] A gap in pose stamps longer than this ends a session (one drive).\n",
            "# [s] A gap in pose stamps longer than this ends a session (one drive).\n\n",
        ),
        "session_gap_s",
    );
}

#[test]
fn names_are_unique_and_every_value_has_its_entrys_type() {
    let names: BTreeSet<_> = PARAMETERS.iter().map(|p| p.name).collect();
    assert_eq!(names.len(), PARAMETERS.len(), "a name appears twice");
    let mut other = Params::default();
    for (name, text) in [
        ("state_dir", "/s"),
        ("vehicle_id", "car_7"),
        ("predictors", "[detections]"),
        ("use_sim_time", "true"),
    ] {
        other.set_from_text(name, text).unwrap();
    }
    for p in PARAMETERS.iter() {
        for params in [&Params::default(), &other] {
            assert_eq!(p.value(params).ros_type(), p.ros_type, "{}", p.name);
        }
        assert!(!p.description.is_empty() && !p.description.contains('\n'));
        assert_ne!(p.unit, Some(""), "{}: no unit is None", p.name);
    }
}

/// Every parameter set to a value other than its default.
fn changed_params() -> Params {
    let mut changed = Params::default();
    for (name, text) in [
        ("map_frame", "odom"),
        ("match_pose_tolerance_s", "0.3"),
        ("late_pose_wait_s", "2.0"),
        ("bearing_bin_deg", "2.0"),
        ("neighbour_radius_m", "20.0"),
        ("trajectory_radius_m", "25.0"),
        ("sensors", "[front]"),
        ("trail_spacing_m", "0.5"),
        ("observe_gap_s", "3.0"),
        ("label_mode", "all"),
        ("session_gap_s", "90.0"),
        ("state_dir", "/state"),
        ("vehicle_id", "car_7"),
        ("predictors", "[detections, spanned_angle]"),
        ("alphas", "[0.5]"),
        ("cv_folds", "5"),
        ("cv_seed", "7"),
        ("lambda_count", "50"),
        ("lambda_min_ratio", "0.001"),
        ("kde_std_factor", "1.0"),
        ("selection_rule", "paper"),
        ("selection_min_mode_share", "0.1"),
        ("selection_min_prominence", "0.2"),
        ("max_drop_fraction", "0.25"),
        ("coverage_min_landmarks", "5"),
        ("coverage_radius_m", "12.5"),
        ("coverage_recent_sessions", "4"),
        ("detection_rate_prior_a", "2.0"),
        ("detection_rate_prior_b", "0.5"),
        ("false_match_rate", "0.02"),
        ("removal_half_life_days", "90.0"),
        ("scan_correlation", "0.1"),
        ("persistence_min", "0.3"),
        ("pose_topic", "/p"),
        ("pose_type", "geometry_msgs/PoseStamped"),
        ("matches_topic", "/m"),
        ("prior_map_topic", "/map"),
        ("prior_map_file", "map.csv"),
        ("localiser_map_topic", "/localiser/map"),
        ("base_frame", "chassis"),
        ("pose_source", "tf"),
        ("tf_cache_s", "5.0"),
        ("association_source", "detections"),
        ("detections_topic", "/d"),
        ("detections_type", "vision_msgs/msg/Detection3DArray"),
        ("detection_classes", "[lamp=pole, wall=corner]"),
        ("association_gate_chi2", "13.8"),
        ("pose_sd_xy_m", "0.3"),
        ("pose_sd_yaw_deg", "2.0"),
        ("detection_range_sd_m", "0.2"),
        ("detection_bearing_sd_deg", "1.0"),
        ("input_reliability", "best_effort"),
        ("input_queue_depth", "10"),
        ("input_backlog_messages", "10"),
        ("publish_period_s", "5.0"),
        ("markers_text_max", "10"),
        ("output_part_bytes", "2048"),
        ("output_rate_bytes_per_s", "1000"),
        ("save_map_formats", "csv,geojson"),
        ("map_origin_lat", "-33.9"),
        ("map_origin_lon", "151.2"),
        ("candidate_radius_m", "0.75"),
        ("candidate_min_sessions", "4"),
        ("candidate_min_persistence", "0.8"),
        ("candidate_min_detection_rate", "0.25"),
        ("candidate_policy", "add"),
        ("managed", "true"),
        ("diagnostics_window_s", "30.0"),
        ("diagnostics_drop_warn", "0.05"),
        ("use_sim_time", "true"),
    ] {
        changed.set_from_text(name, text).unwrap();
    }
    changed
}

/// Each entry's setter writes the field its getter reads: setting the value read back from a
/// changed parameter set onto the defaults reproduces it there, and moves nothing else.
#[test]
fn setter_and_getter_of_each_entry_agree() {
    let changed = changed_params();

    for p in PARAMETERS.iter() {
        let value = p.value(&changed);
        assert_ne!(value, p.default_value(), "{}: not changed", p.name);
        let yaml = match value.clone() {
            ParamValue::String(s) => Value::from(s),
            ParamValue::Double(x) => Value::from(x),
            ParamValue::Integer(i) => Value::from(i),
            ParamValue::Bool(b) => Value::from(b),
            ParamValue::StringArray(v) => Value::Sequence(v.into_iter().map(Value::from).collect()),
            ParamValue::DoubleArray(v) => Value::Sequence(v.into_iter().map(Value::from).collect()),
        };
        let mut one = Params::default();
        p.set(&mut one, &yaml).unwrap();
        for q in PARAMETERS.iter() {
            let expected = if q.name == p.name {
                value.clone()
            } else {
                q.default_value()
            };
            assert_eq!(
                q.value(&one),
                expected,
                "setting {} moved {}",
                p.name,
                q.name
            );
        }
    }
}

/// The running node applies a run-time change by handing the model parameters to the
/// pipeline (which re-selects) and taking the node parameters as they are; the core's and the
/// inputs' are read once, at configure. So a run-time entry must move nothing else, and the
/// model parameters it moves must not need a refit (the predictors, the CV path).
#[test]
fn run_time_parameters_touch_only_what_the_running_node_applies() {
    let changed = changed_params();
    let defaults = Params::default();
    let mut run_time = 0;
    for p in PARAMETERS.iter().filter(|p| p.access == Access::RunTime) {
        run_time += 1;
        let mut q = Params::default();
        let value = p.value(&changed);
        let yaml = match value {
            ParamValue::String(s) => Value::from(s),
            ParamValue::Double(x) => Value::from(x),
            ParamValue::Integer(i) => Value::from(i),
            ParamValue::Bool(b) => Value::from(b),
            _ => panic!("{}: a run-time list", p.name),
        };
        p.set(&mut q, &yaml).unwrap();
        assert_eq!(q.core, defaults.core, "{} moves the core's", p.name);
        assert_eq!(q.input, defaults.input, "{} moves the inputs'", p.name);
        let m = (&q.model, &defaults.model);
        assert_eq!(m.0.predictors, m.1.predictors, "{}", p.name);
        assert_eq!(m.0.alphas, m.1.alphas, "{}", p.name);
        assert_eq!(
            (m.0.cv_folds, m.0.cv_seed, m.0.lambda_count),
            (m.1.cv_folds, m.1.cv_seed, m.1.lambda_count),
            "{}",
            p.name
        );
        assert_ne!(q, defaults, "{}: not changed", p.name);
    }
    assert_eq!(run_time, 22);
}

#[test]
fn ros_types_are_named_as_ros_does() {
    assert_eq!(RosType::StringArray.name(), "string array");
    assert_eq!(
        ros_typed(&serde_yaml_ng::from_str("[a, b]").unwrap()),
        Ok(ParamValue::StringArray(vec!["a".into(), "b".into()]))
    );
    assert!(ros_typed(&serde_yaml_ng::from_str("[1, 2]").unwrap()).is_err());
    assert!(ros_typed(&serde_yaml_ng::from_str("[]").unwrap()).is_err());
}
