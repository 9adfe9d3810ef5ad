//! How the table's entries take a value from a parameter file: the conversions and checks
//! that more than one entry shares, and the setters too long to write inline.

use super::ParamValue;
use crate::core::LabelMode;
use crate::model::Predictor;
use crate::params::{as_f64, as_list, as_str, as_u64, show, Params, ParamsError, PoseType};
use serde_yaml_ng::Value;
use std::path::{Path, PathBuf};

pub(super) fn invalid(name: &str, reason: impl Into<String>) -> ParamsError {
    ParamsError::Invalid {
        name: name.into(),
        reason: reason.into(),
    }
}

/// At least 1, for the depths and counts where 0 would stall the node.
pub(super) fn positive(name: &str, v: &Value) -> Result<usize, ParamsError> {
    match as_u64(name, v)? {
        0 => Err(invalid(name, "must be at least 1")),
        n => Ok(n as usize),
    }
}

pub(super) fn as_u32(name: &str, v: &Value) -> Result<u32, ParamsError> {
    u32::try_from(as_u64(name, v)?).map_err(|_| invalid(name, "must fit in 32 bits"))
}

/// Degrees within [-limit, limit], or NaN for "not set" (None).
pub(super) fn origin_degrees(
    name: &str,
    v: &Value,
    limit: f64,
) -> Result<Option<f64>, ParamsError> {
    let x = as_f64(name, v)?;
    if x.is_nan() {
        Ok(None)
    } else if (-limit..=limit).contains(&x) {
        Ok(Some(x))
    } else {
        Err(invalid(
            name,
            format!("must lie in [-{limit}, {limit}] (or be NaN: not set)"),
        ))
    }
}

/// An empty string means "none given" for the optional paths.
pub(super) fn optional_path(name: &str, v: &Value) -> Result<Option<PathBuf>, ParamsError> {
    let s = as_str(name, v)?;
    Ok((!s.is_empty()).then(|| PathBuf::from(s)))
}

pub(super) fn path_text(p: Option<&Path>) -> ParamValue {
    ParamValue::String(p.map(|p| p.display().to_string()).unwrap_or_default())
}

/// ROS integers are i64; a count beyond it is declared as the largest one.
pub(super) fn saturating(n: u64) -> ParamValue {
    ParamValue::Integer(n.min(i64::MAX as u64) as i64)
}

pub(super) fn set_label_mode(p: &mut Params, name: &str, v: &Value) -> Result<(), ParamsError> {
    p.core.label_mode = as_str(name, v)?
        .parse::<LabelMode>()
        .map_err(|reason| invalid(name, reason))?;
    Ok(())
}

pub(super) fn set_predictors(p: &mut Params, name: &str, v: &Value) -> Result<(), ParamsError> {
    p.model.predictors = as_list(name, v, "a list of predictor names")?
        .iter()
        .map(|item| {
            let s = as_str(name, item)?;
            Predictor::parse(s).ok_or_else(|| {
                invalid(
                    name,
                    format!(
                        "unknown predictor '{s}' (known: {})",
                        Predictor::ALL.map(|p| p.name()).join(", ")
                    ),
                )
            })
        })
        .collect::<Result<_, _>>()?;
    Ok(())
}

pub(super) fn set_selection_rule(p: &mut Params, name: &str, v: &Value) -> Result<(), ParamsError> {
    p.model.selection_rule = as_str(name, v)?
        .parse()
        .map_err(|reason: String| invalid(name, reason))?;
    Ok(())
}

pub(super) fn set_candidate_policy(
    p: &mut Params,
    name: &str,
    v: &Value,
) -> Result<(), ParamsError> {
    p.model.candidate_policy = as_str(name, v)?
        .parse()
        .map_err(|reason: String| invalid(name, reason))?;
    Ok(())
}

pub(super) fn set_pose_type(p: &mut Params, name: &str, v: &Value) -> Result<(), ParamsError> {
    let s = as_str(name, v)?;
    p.input.pose_type = PoseType::parse(s).ok_or_else(|| {
        invalid(
            name,
            format!(
                "'{s}' is not one of geometry_msgs/msg/PoseWithCovarianceStamped, \
                 geometry_msgs/msg/PoseStamped, nav_msgs/msg/Odometry"
            ),
        )
    })?;
    Ok(())
}

pub(super) fn set_input_reliability(
    p: &mut Params,
    name: &str,
    v: &Value,
) -> Result<(), ParamsError> {
    p.node.input_reliable = match as_str(name, v)? {
        "reliable" => true,
        "best_effort" => false,
        other => {
            return Err(invalid(
                name,
                format!("'{other}' is not reliable or best_effort"),
            ))
        }
    };
    Ok(())
}

pub(super) fn set_publish_period(p: &mut Params, name: &str, v: &Value) -> Result<(), ParamsError> {
    let period = as_f64(name, v)?;
    if !(period.is_finite() && period >= 0.0) {
        return Err(invalid(name, format!("must be >= 0, got {period}")));
    }
    p.node.publish_period_s = period;
    Ok(())
}

pub(super) fn as_bool(name: &str, v: &Value) -> Result<bool, ParamsError> {
    v.as_bool().ok_or_else(|| ParamsError::Type {
        name: name.into(),
        expected: "true or false",
        found: show(v),
    })
}

pub(super) fn set_diagnostics_window(
    p: &mut Params,
    name: &str,
    v: &Value,
) -> Result<(), ParamsError> {
    let window = as_f64(name, v)?;
    if !(window.is_finite() && window > 0.0) {
        return Err(invalid(name, format!("must be > 0, got {window}")));
    }
    p.node.diagnostics_window_s = window;
    Ok(())
}

pub(super) fn set_diagnostics_drop_warn(
    p: &mut Params,
    name: &str,
    v: &Value,
) -> Result<(), ParamsError> {
    let fraction = as_f64(name, v)?;
    if !(0.0..=1.0).contains(&fraction) {
        return Err(invalid(name, format!("must lie in [0, 1], got {fraction}")));
    }
    p.node.diagnostics_drop_warn = fraction;
    Ok(())
}

pub(super) fn set_output_part_bytes(
    p: &mut Params,
    name: &str,
    v: &Value,
) -> Result<(), ParamsError> {
    let bytes = as_u64(name, v)?;
    if bytes < 1024 {
        return Err(invalid(name, format!("must be at least 1024, got {bytes}")));
    }
    p.node.output_part_bytes = bytes as usize;
    Ok(())
}
