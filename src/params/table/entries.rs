//! The entries of the parameter table, in the order the node declares them.

use super::values::*;
use super::{Access, ParamValue, Parameter, RosType};
use crate::core::LabelMode;
use crate::params::{as_f64, as_list, as_str, as_u64, Params, ParamsError};
use serde_yaml_ng::Value;
use std::sync::LazyLock;

mod io;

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

use ParamValue::{Double, DoubleArray, Integer, String as Text, StringArray};

/// Every parameter, in the order the node declares them (the order clients list them in):
/// the scoring's, then the inputs' and the node's (`io.rs`).
pub static PARAMETERS: LazyLock<Vec<Parameter>> = LazyLock::new(|| [SCORING, io::IO].concat());

/// The core's, the model's, the selection's, persistence's and the candidates'.
const SCORING: &[Parameter] = &[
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
    // ---- candidates (new landmarks; folded from the stored sightings when read, so not
    // recorded in the state: a change refolds them) ----
    start_up(
        "candidate_radius_m",
        RosType::Double,
        Some("m"),
        "A detection no landmark took joins the nearest candidate of its class within this, else founds one.",
        |p, n, v| {
            p.core.candidates.radius_m = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.candidates.radius_m),
    ),
    start_up(
        "candidate_min_sessions",
        RosType::Integer,
        Some("sessions"),
        "A candidate is proposed once detected in at least this many sessions.",
        |p, n, v| {
            p.core.candidates.min_sessions = as_u32(n, v)?;
            Ok(())
        },
        |p| Integer(p.core.candidates.min_sessions as i64),
    ),
    start_up(
        "candidate_min_persistence",
        RosType::Double,
        None,
        "... and its persistence (the landmarks' model on its evidence) is at least this.",
        |p, n, v| {
            p.core.candidates.min_persistence = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.candidates.min_persistence),
    )
    .within(0.0, 1.0),
    start_up(
        "candidate_min_detection_rate",
        RosType::Double,
        None,
        "... and its detection rate (frames that detected it over frames that had it in a footprint since its first detection, or over its latest candidate_min_sessions sessions when each detected it) is at least this.",
        |p, n, v| {
            p.core.candidates.min_detection_rate = as_f64(n, v)?;
            Ok(())
        },
        |p| Double(p.core.candidates.min_detection_rate),
    )
    .within(0.0, 1.0),
    run_time(
        "candidate_policy",
        RosType::String,
        None,
        "What a proposed candidate becomes: propose (published as proposed; it joins the pruned map when prune_map accepts it) or add (it joins the pruned map as added by itself).",
        set_candidate_policy,
        |p| Text(p.model.candidate_policy.name().into()),
    ),
];
