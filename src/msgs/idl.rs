//! A parser for ROS 2 `.msg` and `.srv` interface definitions.
//!
//! The `.msg`/`.srv` files are the single source of truth for every message the tool speaks.
//! This module reads them; `build.rs` includes this very file (with `#[path]`) to generate the
//! Rust types at build time, and the tests use it again to check the generated types against the
//! files field by field. It therefore depends on nothing but `std`.
//!
//! Supported: the primitive types of the ROS 2 interface specification except `wstring`
//! (whose CDR form we do not implement), `T[]`, `T[N]`, `T[<=N]`, `string<=N`, constants
//! (`TYPE NAME=VALUE`), scalar defaults (`TYPE name VALUE`) and comments.

#![allow(dead_code)]
// build.rs uses a subset of this module
// The variants and fields carry the names of the ROS 2 interface specification itself.
#![allow(missing_docs)]

use std::collections::BTreeSet;
use std::fmt;

/// The element type of a field, before any array suffix.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BaseType {
    Bool,
    Byte,
    Char,
    Int8,
    Uint8,
    Int16,
    Uint16,
    Int32,
    Uint32,
    Int64,
    Uint64,
    Float32,
    Float64,
    /// `string` or `string<=N` (the bound does not change the wire format).
    String,
    /// A nested message, `package/Type`.
    Message {
        package: String,
        name: String,
    },
}

impl BaseType {
    fn primitive(token: &str) -> Option<BaseType> {
        Some(match token {
            "bool" => BaseType::Bool,
            "byte" => BaseType::Byte,
            "char" => BaseType::Char,
            "int8" => BaseType::Int8,
            "uint8" => BaseType::Uint8,
            "int16" => BaseType::Int16,
            "uint16" => BaseType::Uint16,
            "int32" => BaseType::Int32,
            "uint32" => BaseType::Uint32,
            "int64" => BaseType::Int64,
            "uint64" => BaseType::Uint64,
            "float32" => BaseType::Float32,
            "float64" => BaseType::Float64,
            "string" => BaseType::String,
            _ => return None,
        })
    }

    /// The name as written in a `.msg` file (`float64`, `geometry_msgs/Point`).
    pub fn ros_name(&self) -> String {
        match self {
            BaseType::Bool => "bool".into(),
            BaseType::Byte => "byte".into(),
            BaseType::Char => "char".into(),
            BaseType::Int8 => "int8".into(),
            BaseType::Uint8 => "uint8".into(),
            BaseType::Int16 => "int16".into(),
            BaseType::Uint16 => "uint16".into(),
            BaseType::Int32 => "int32".into(),
            BaseType::Uint32 => "uint32".into(),
            BaseType::Int64 => "int64".into(),
            BaseType::Uint64 => "uint64".into(),
            BaseType::Float32 => "float32".into(),
            BaseType::Float64 => "float64".into(),
            BaseType::String => "string".into(),
            BaseType::Message { package, name } => format!("{package}/{name}"),
        }
    }

    /// The Rust type that carries this element (nested messages by their generated path).
    pub fn rust_name(&self) -> String {
        match self {
            BaseType::Bool => "bool".into(),
            BaseType::Byte | BaseType::Char | BaseType::Uint8 => "u8".into(),
            BaseType::Int8 => "i8".into(),
            BaseType::Int16 => "i16".into(),
            BaseType::Uint16 => "u16".into(),
            BaseType::Int32 => "i32".into(),
            BaseType::Uint32 => "u32".into(),
            BaseType::Int64 => "i64".into(),
            BaseType::Uint64 => "u64".into(),
            BaseType::Float32 => "f32".into(),
            BaseType::Float64 => "f64".into(),
            BaseType::String => "String".into(),
            BaseType::Message { package, name } => {
                format!("crate::msgs::{package}::{}", rust_type_name(name))
            }
        }
    }

    pub fn is_primitive(&self) -> bool {
        !matches!(self, BaseType::Message { .. })
    }
}

/// How many elements a field holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arity {
    Single,
    /// `T[N]`: exactly N elements, no length prefix on the wire.
    Fixed(usize),
    /// `T[]` or `T[<=N]`: a u32 length prefix, then the elements.
    Sequence {
        bound: Option<usize>,
    },
}

/// One field of a message.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    pub name: String,
    pub base: BaseType,
    pub arity: Arity,
    /// The default value as written (scalars only), e.g. `1` for `float64 w 1`.
    pub default: Option<String>,
}

impl Field {
    /// The field type as written in a `.msg` file, normalised (`float64[36]`, `Landmark[]`
    /// becomes `map_scorer_msgs/Landmark[]`).
    pub fn ros_type(&self) -> String {
        let base = self.base.ros_name();
        match self.arity {
            Arity::Single => base,
            Arity::Fixed(n) => format!("{base}[{n}]"),
            Arity::Sequence { bound: None } => format!("{base}[]"),
            Arity::Sequence { bound: Some(n) } => format!("{base}[<={n}]"),
        }
    }
}

/// A constant (`uint8 CLASS_POLE=1`).
#[derive(Debug, Clone, PartialEq)]
pub struct Constant {
    pub name: String,
    pub base: BaseType,
    pub value: String,
}

/// A parsed message definition.
#[derive(Debug, Clone, PartialEq)]
pub struct MessageSpec {
    pub package: String,
    /// `msg` or `srv`.
    pub namespace: String,
    /// `Point`, or `PruneMap_Request` for a service part.
    pub name: String,
    pub fields: Vec<Field>,
    pub constants: Vec<Constant>,
    /// The definition text exactly as in the file (for a service part: that part).
    pub text: String,
    /// Non-primitive field types as written, qualified with the package where relative
    /// (`geometry_msgs/Point`, `map_scorer_msgs/Landmark`): what rosbag2 lists as dependencies.
    pub dependencies: BTreeSet<String>,
}

impl MessageSpec {
    /// `geometry_msgs/msg/Point`.
    pub fn ros_name(&self) -> String {
        format!("{}/{}/{}", self.package, self.namespace, self.name)
    }
    /// `geometry_msgs::msg::dds_::Point_`, the type name on the DDS wire.
    pub fn dds_type_name(&self) -> String {
        format!("{}::{}::dds_::{}_", self.package, self.namespace, self.name)
    }
}

/// A definition that could not be read, with the 1-based line where it went wrong.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParseError {
    pub source: String,
    pub line: usize,
    pub message: String,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}: {}", self.source, self.line, self.message)
    }
}

impl std::error::Error for ParseError {}

/// The Rust struct name for a ROS type name (`PruneMap_Request` -> `PruneMapRequest`).
pub fn rust_type_name(ros_name: &str) -> String {
    ros_name.replace('_', "")
}

/// Removes a `#` comment, leaving `#` inside a quoted string value alone.
fn strip_comment(line: &str) -> &str {
    let mut quote: Option<char> = None;
    for (i, c) in line.char_indices() {
        match (quote, c) {
            (None, '"') | (None, '\'') => quote = Some(c),
            (Some(q), c) if c == q => quote = None,
            (None, '#') => return &line[..i],
            _ => {}
        }
    }
    line
}

fn valid_field_name(name: &str) -> bool {
    let mut chars = name.chars();
    matches!(chars.next(), Some('a'..='z'))
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        && !name.ends_with('_')
        && !name.contains("__")
}

fn valid_constant_name(name: &str) -> bool {
    let mut chars = name.chars();
    matches!(chars.next(), Some('A'..='Z'))
        && name
            .chars()
            .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
}

/// Parses a field type token such as `float64[36]`, `Landmark[]` or `string<=8`.
fn parse_type(token: &str, package: &str) -> Result<(BaseType, Arity), String> {
    let (element, arity) = match token.find('[') {
        None => (token, Arity::Single),
        Some(open) => {
            let inner = token[open + 1..]
                .strip_suffix(']')
                .ok_or_else(|| format!("unterminated array suffix in '{token}'"))?;
            let arity = if inner.is_empty() {
                Arity::Sequence { bound: None }
            } else if let Some(bound) = inner.strip_prefix("<=") {
                Arity::Sequence {
                    bound: Some(
                        bound
                            .parse()
                            .map_err(|_| format!("bad sequence bound in '{token}'"))?,
                    ),
                }
            } else {
                Arity::Fixed(
                    inner
                        .parse()
                        .map_err(|_| format!("bad array size in '{token}'"))?,
                )
            };
            (&token[..open], arity)
        }
    };
    // `string<=N`: a bounded string is a string on the wire.
    let element = match element.split_once("<=") {
        Some(("string", bound)) if bound.parse::<usize>().is_ok() => "string",
        Some(_) => return Err(format!("bad bounded type '{element}'")),
        None => element,
    };
    if element == "wstring" {
        return Err("wstring is not supported".into());
    }
    if let Some(base) = BaseType::primitive(element) {
        return Ok((base, arity));
    }
    let parts: Vec<&str> = element.split('/').collect();
    let (pkg, name) = match parts.as_slice() {
        [name] => (package, *name),
        [pkg, name] => (*pkg, *name),
        [pkg, "msg", name] => (*pkg, *name),
        _ => return Err(format!("cannot read type '{element}'")),
    };
    let ident_ok = |s: &str| {
        !s.is_empty()
            && s.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
            && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
    };
    if !ident_ok(pkg) || !ident_ok(name) {
        return Err(format!("cannot read type '{element}'"));
    }
    Ok((
        BaseType::Message {
            package: pkg.to_string(),
            name: name.to_string(),
        },
        arity,
    ))
}

/// Parses one message definition (a `.msg` file, or one part of a `.srv`).
pub fn parse_message(
    package: &str,
    namespace: &str,
    name: &str,
    text: &str,
) -> Result<MessageSpec, ParseError> {
    let source = format!("{package}/{namespace}/{name}");
    let err = |line: usize, message: String| ParseError {
        source: source.clone(),
        line,
        message,
    };
    let mut fields: Vec<Field> = Vec::new();
    let mut constants: Vec<Constant> = Vec::new();
    let mut dependencies = BTreeSet::new();
    for (index, raw) in text.lines().enumerate() {
        let line_no = index + 1;
        let line = strip_comment(raw).trim();
        if line.is_empty() {
            continue;
        }
        let (type_token, rest) = line
            .split_once(char::is_whitespace)
            .ok_or_else(|| err(line_no, format!("expected 'TYPE NAME', found '{line}'")))?;
        let rest = rest.trim();
        let (base, arity) = parse_type(type_token, package).map_err(|m| err(line_no, m))?;
        if let Some((const_name, value)) = rest.split_once('=') {
            let const_name = const_name.trim();
            if !valid_constant_name(const_name) {
                return Err(err(line_no, format!("bad constant name '{const_name}'")));
            }
            if arity != Arity::Single || !base.is_primitive() {
                return Err(err(line_no, "constants must be primitive scalars".into()));
            }
            constants.push(Constant {
                name: const_name.to_string(),
                base,
                value: value.trim().to_string(),
            });
            continue;
        }
        let (field_name, default) = match rest.split_once(char::is_whitespace) {
            Some((n, d)) => (n, Some(d.trim().to_string())),
            None => (rest, None),
        };
        if !valid_field_name(field_name) {
            return Err(err(line_no, format!("bad field name '{field_name}'")));
        }
        if fields.iter().any(|f| f.name == field_name) {
            return Err(err(line_no, format!("duplicate field '{field_name}'")));
        }
        if default.is_some() && (arity != Arity::Single || !base.is_primitive()) {
            return Err(err(
                line_no,
                "defaults are supported on primitive scalars only".into(),
            ));
        }
        if !base.is_primitive() {
            // rosbag2 lists the type as written, qualified with the package where relative.
            let written = type_token.split('[').next().unwrap_or(type_token);
            let dep = if written.contains('/') {
                written.to_string()
            } else {
                format!("{package}/{written}")
            };
            dependencies.insert(dep);
        }
        fields.push(Field {
            name: field_name.to_string(),
            base,
            arity,
            default,
        });
    }
    Ok(MessageSpec {
        package: package.to_string(),
        namespace: namespace.to_string(),
        name: name.to_string(),
        fields,
        constants,
        text: text.to_string(),
        dependencies,
    })
}

/// Splits a `.srv` text into its request and response parts at the `---` line.
pub fn split_service(text: &str) -> Option<(String, String)> {
    let mut request = String::new();
    let mut response = String::new();
    let mut seen = false;
    for line in text.split_inclusive('\n') {
        if !seen && line.trim_end() == "---" {
            seen = true;
            continue;
        }
        if seen {
            response.push_str(line);
        } else {
            request.push_str(line);
        }
    }
    seen.then_some((request, response))
}

/// Parses a `.srv` file into its `Name_Request` and `Name_Response` message specs.
pub fn parse_service(
    package: &str,
    name: &str,
    text: &str,
) -> Result<(MessageSpec, MessageSpec), ParseError> {
    let (request, response) = split_service(text).ok_or_else(|| ParseError {
        source: format!("{package}/srv/{name}"),
        line: 0,
        message: "no '---' separator".into(),
    })?;
    Ok((
        parse_message(package, "srv", &format!("{name}_Request"), &request)?,
        parse_message(package, "srv", &format!("{name}_Response"), &response)?,
    ))
}

/// The rosbag2 `ros2msg` schema of a type: its own text, then every dependency once, depth
/// first in sorted order, each after a line of 80 `=` and `MSG: pkg/Type` (as
/// rosbag2_storage_mcap's `MessageDefinitionCache::get_full_text` writes it).
///
/// `lookup` maps a dependency name as written (`geometry_msgs/Point`) to its spec.
pub fn full_schema_text<'a>(
    root: &'a MessageSpec,
    lookup: &dyn Fn(&str) -> Option<&'a MessageSpec>,
) -> Result<String, String> {
    fn append<'a>(
        spec: &'a MessageSpec,
        lookup: &dyn Fn(&str) -> Option<&'a MessageSpec>,
        seen: &mut BTreeSet<String>,
        depth: usize,
    ) -> Result<String, String> {
        if depth == 0 {
            return Err(format!("dependency cycle below {}", spec.ros_name()));
        }
        let mut out = spec.text.clone();
        for dep in &spec.dependencies {
            let key = normalise_dependency(dep);
            if seen.insert(key) {
                let dep_spec = lookup(dep).ok_or_else(|| format!("unknown dependency '{dep}'"))?;
                out.push('\n');
                out.push_str(&"=".repeat(80));
                out.push_str("\nMSG: ");
                out.push_str(dep);
                out.push('\n');
                out.push_str(&append(dep_spec, lookup, seen, depth - 1)?);
            }
        }
        Ok(out)
    }
    append(root, lookup, &mut BTreeSet::new(), 50)
}

/// `pkg/msg/Type` and `pkg/Type` name the same message.
pub fn normalise_dependency(dep: &str) -> String {
    dep.replace("/msg/", "/")
}
