//! The one table of parameters: each entry's name, ROS type, unit, description, when it is
//! read, how it takes a value from a parameter file and how it reads back the value in force.
//! `Params::set` looks names up here and the node declares exactly these, in this order, so
//! a parameter exists once; defaults are read back from `Params::default()`, never written
//! twice. `config/map_scorer.yaml` is checked against this table by `tests/params_table.rs`.

mod entries;
mod values;

pub use entries::PARAMETERS;

use super::{Params, ParamsError};
use serde_yaml_ng::Value;

/// A parameter's type as ROS 2 declares it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RosType {
    /// `string`.
    String,
    /// `double`.
    Double,
    /// `integer` (i64).
    Integer,
    /// `bool`.
    Bool,
    /// `string_array`.
    StringArray,
    /// `double_array`.
    DoubleArray,
}

impl RosType {
    /// The name `ros2 param describe` gives it.
    pub fn name(self) -> &'static str {
        match self {
            RosType::String => "string",
            RosType::Double => "double",
            RosType::Integer => "integer",
            RosType::Bool => "bool",
            RosType::StringArray => "string array",
            RosType::DoubleArray => "double array",
        }
    }
}

impl PartialEq for ParamValue {
    /// Doubles compare as values, NaN equal to NaN ("not set" is a default like any other).
    fn eq(&self, other: &Self) -> bool {
        let same = |a: &f64, b: &f64| a == b || (a.is_nan() && b.is_nan());
        match (self, other) {
            (ParamValue::Double(a), ParamValue::Double(b)) => same(a, b),
            (ParamValue::DoubleArray(a), ParamValue::DoubleArray(b)) => {
                a.len() == b.len() && a.iter().zip(b).all(|(a, b)| same(a, b))
            }
            (ParamValue::String(a), ParamValue::String(b)) => a == b,
            (ParamValue::Integer(a), ParamValue::Integer(b)) => a == b,
            (ParamValue::Bool(a), ParamValue::Bool(b)) => a == b,
            (ParamValue::StringArray(a), ParamValue::StringArray(b)) => a == b,
            _ => false,
        }
    }
}

/// A parameter's value as ROS carries it. Ours rather than ros2-client's, because only
/// `src/node/` may know ros2-client; the node maps this one-to-one onto its `ParameterValue`.
#[derive(Debug, Clone)]
pub enum ParamValue {
    /// A string.
    String(String),
    /// A double.
    Double(f64),
    /// An integer.
    Integer(i64),
    /// A boolean.
    Bool(bool),
    /// A list of strings.
    StringArray(Vec<String>),
    /// A list of doubles.
    DoubleArray(Vec<f64>),
}

impl ParamValue {
    /// Its ROS type.
    pub fn ros_type(&self) -> RosType {
        match self {
            ParamValue::String(_) => RosType::String,
            ParamValue::Double(_) => RosType::Double,
            ParamValue::Integer(_) => RosType::Integer,
            ParamValue::Bool(_) => RosType::Bool,
            ParamValue::StringArray(_) => RosType::StringArray,
            ParamValue::DoubleArray(_) => RosType::DoubleArray,
        }
    }
}

/// When the tool reads a parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Read once at start-up: a change on the parameter services is refused.
    StartUp,
    /// May be changed on the parameter services while the node runs.
    RunTime,
}

/// One parameter.
#[derive(Debug, Clone, Copy)]
pub struct Parameter {
    /// Its name (also the key in a parameter file).
    pub name: &'static str,
    /// The type the node declares it with.
    pub ros_type: RosType,
    /// Its unit ("s", "m", "deg", "bytes", ...), or none for names, counts of nothing in
    /// particular, ratios and flags.
    pub unit: Option<&'static str>,
    /// One line on what it does.
    pub description: &'static str,
    /// When it is read.
    pub access: Access,
    /// The closed interval its value lies in, when the table can say (ROS descriptors carry
    /// it as a floating_point_range); the setter and `Params::validate` may refuse more (an
    /// open end, say).
    pub range: Option<(f64, f64)>,
    /// Takes a value from a parameter file or `-p`; the name is passed for the error texts.
    pub(crate) setter: fn(&mut Params, &str, &Value) -> Result<(), ParamsError>,
    /// Reads back the value in force.
    pub(crate) getter: fn(&Params) -> ParamValue,
}

impl Parameter {
    /// Sets this parameter in `params` from a YAML value.
    pub fn set(&self, params: &mut Params, value: &Value) -> Result<(), ParamsError> {
        (self.setter)(params, self.name, value)
    }

    /// The value in force in `params`.
    pub fn value(&self, params: &Params) -> ParamValue {
        (self.getter)(params)
    }

    /// The default, read from `Params::default()` (the defaults' one source).
    pub fn default_value(&self) -> ParamValue {
        self.value(&Params::default())
    }
}

impl Parameter {
    /// This entry with `range`.
    const fn within(self, from: f64, to: f64) -> Parameter {
        Parameter {
            range: Some((from, to)),
            ..self
        }
    }
}

/// The parameter called `name`, if there is one.
pub fn parameter(name: &str) -> Option<&'static Parameter> {
    PARAMETERS.iter().find(|p| p.name == name)
}
