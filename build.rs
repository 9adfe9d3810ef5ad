//! Generates the Rust message types from the interface definitions: our own package in
//! `msg/` (map_scorer_msgs) and the standard ROS 2 definitions we use, vendored verbatim from
//! the Jazzy packages under `src/msgs/ros_defs/`. The `.msg`/`.srv` files are the single
//! source of truth; nothing about a message's layout is written by hand.

#[path = "src/msgs/idl.rs"]
mod idl;

use idl::{Arity, BaseType, MessageSpec};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

/// One interface file found on disk.
struct Source {
    package: String,
    namespace: String, // msg or srv
    name: String,
    path: PathBuf,
}

fn collect(package_dir: &Path, package: &str, out: &mut Vec<Source>) {
    for namespace in ["msg", "srv"] {
        let dir = package_dir.join(namespace);
        let Ok(entries) = fs::read_dir(&dir) else {
            continue;
        };
        let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
        paths.sort();
        for path in paths {
            if path.extension().and_then(|e| e.to_str()) != Some(namespace) {
                continue;
            }
            let name = path.file_stem().unwrap().to_str().unwrap().to_string();
            out.push(Source {
                package: package.to_string(),
                namespace: namespace.to_string(),
                name,
                path,
            });
        }
    }
}

const RUST_KEYWORDS: &[&str] = &[
    "as", "break", "const", "continue", "else", "enum", "extern", "false", "fn", "for", "if",
    "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return", "static",
    "struct", "trait", "true", "type", "unsafe", "use", "where", "while", "async", "await", "dyn",
    "abstract", "become", "box", "do", "final", "macro", "override", "priv", "typeof", "unsized",
    "virtual", "yield", "try", "gen",
];

fn rust_ident(name: &str) -> String {
    if RUST_KEYWORDS.contains(&name) {
        format!("r#{name}")
    } else {
        name.to_string()
    }
}

/// A literal of a primitive type from a `.msg` value (`1` for a float64 becomes `1.0`).
fn literal(base: &BaseType, value: &str) -> String {
    match base {
        BaseType::Float32 | BaseType::Float64 => {
            let v = value.trim();
            let parsed: f64 = v
                .parse()
                .unwrap_or_else(|_| panic!("bad float literal '{v}'"));
            format!("{parsed:?}")
        }
        BaseType::Bool => match value.trim() {
            "true" | "True" | "1" => "true".into(),
            "false" | "False" | "0" => "false".into(),
            v => panic!("bad bool literal '{v}'"),
        },
        BaseType::String => {
            let v = value.trim();
            let unquoted = v
                .strip_prefix('"')
                .and_then(|s| s.strip_suffix('"'))
                .or_else(|| v.strip_prefix('\'').and_then(|s| s.strip_suffix('\'')))
                .unwrap_or(v);
            format!("{unquoted:?}")
        }
        BaseType::Message { .. } => panic!("message types have no literals"),
        _ => {
            let v = value.trim();
            v.parse::<i128>()
                .unwrap_or_else(|_| panic!("bad integer literal '{v}'"));
            v.to_string()
        }
    }
}

/// The trailing comment of each field line, used as its doc comment.
fn field_comments(text: &str) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for line in text.lines() {
        if let Some((code, comment)) = line.split_once('#') {
            let mut words = code.split_whitespace();
            if let (Some(_ty), Some(name)) = (words.next(), words.next()) {
                if !name.contains('=') {
                    out.insert(name.to_string(), comment.trim().to_string());
                }
            }
        }
    }
    out
}

fn field_rust_type(field: &idl::Field) -> String {
    let element = field.base.rust_name();
    match field.arity {
        Arity::Single => element,
        Arity::Fixed(n) => format!("[{element}; {n}]"),
        Arity::Sequence { .. } => format!("Vec<{element}>"),
    }
}

fn field_default(field: &idl::Field) -> String {
    match (&field.arity, &field.default) {
        (Arity::Single, Some(value)) => {
            let lit = literal(&field.base, value);
            if field.base == BaseType::String {
                format!("String::from({lit})")
            } else {
                lit
            }
        }
        (Arity::Fixed(_), _) => "core::array::from_fn(|_| Default::default())".into(),
        _ => "Default::default()".into(),
    }
}

fn generate_struct(spec: &MessageSpec, schema: &str, out: &mut String) {
    let rust_name = idl::rust_type_name(&spec.name);
    let comments = field_comments(&spec.text);
    let ros_name = spec.ros_name();
    writeln!(
        out,
        "/// `{ros_name}`, generated from its interface definition."
    )
    .unwrap();
    writeln!(
        out,
        "#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]"
    )
    .unwrap();
    writeln!(out, "pub struct {rust_name} {{").unwrap();
    for field in &spec.fields {
        if let Some(comment) = comments.get(&field.name) {
            writeln!(out, "    /// {comment}").unwrap();
        }
        if let Arity::Fixed(n) = field.arity {
            if n > 32 {
                writeln!(
                    out,
                    "    #[serde(with = \"crate::msgs::cdr::fixed_array\")]"
                )
                .unwrap();
            }
        }
        writeln!(
            out,
            "    pub {}: {},",
            rust_ident(&field.name),
            field_rust_type(field)
        )
        .unwrap();
    }
    if spec.fields.is_empty() {
        // rosidl gives an empty message one u8 member, and so does the wire format.
        writeln!(
            out,
            "    /// Placeholder member of an empty message (rosidl's convention).\n    pub structure_needs_at_least_one_member: u8,"
        )
        .unwrap();
    }
    writeln!(out, "}}\n").unwrap();

    writeln!(out, "impl Default for {rust_name} {{").unwrap();
    writeln!(out, "    fn default() -> Self {{").unwrap();
    writeln!(out, "        Self {{").unwrap();
    for field in &spec.fields {
        writeln!(
            out,
            "            {}: {},",
            rust_ident(&field.name),
            field_default(field)
        )
        .unwrap();
    }
    if spec.fields.is_empty() {
        writeln!(out, "            structure_needs_at_least_one_member: 0,").unwrap();
    }
    writeln!(out, "        }}\n    }}\n}}\n").unwrap();

    if !spec.constants.is_empty() {
        writeln!(out, "impl {rust_name} {{").unwrap();
        for constant in &spec.constants {
            let ty = if constant.base == BaseType::String {
                "&'static str".to_string()
            } else {
                constant.base.rust_name()
            };
            writeln!(
                out,
                "    pub const {}: {ty} = {};",
                constant.name,
                literal(&constant.base, &constant.value)
            )
            .unwrap();
        }
        writeln!(out, "}}\n").unwrap();
    }

    writeln!(out, "impl crate::msgs::RosMessage for {rust_name} {{").unwrap();
    writeln!(out, "    const ROS_NAME: &'static str = {ros_name:?};").unwrap();
    writeln!(
        out,
        "    const DDS_TYPE_NAME: &'static str = {:?};",
        spec.dds_type_name()
    )
    .unwrap();
    writeln!(out, "    const DEFINITION: &'static str = {:?};", spec.text).unwrap();
    writeln!(out, "    const SCHEMA: &'static str = {schema:?};").unwrap();
    writeln!(
        out,
        "    const FIELDS: &'static [crate::msgs::FieldInfo] = &["
    )
    .unwrap();
    for field in &spec.fields {
        writeln!(
            out,
            "        crate::msgs::FieldInfo {{ name: {:?}, ros_type: {:?} }},",
            field.name,
            field.ros_type()
        )
        .unwrap();
    }
    writeln!(out, "    ];\n}}\n").unwrap();
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=src/msgs/idl.rs");
    println!("cargo:rerun-if-changed=msg");
    println!("cargo:rerun-if-changed=src/msgs/ros_defs");

    let mut sources = Vec::new();
    collect(&root.join("msg"), "map_scorer_msgs", &mut sources);
    let defs = root.join("src/msgs/ros_defs");
    let mut packages: Vec<PathBuf> = fs::read_dir(&defs)
        .expect("src/msgs/ros_defs")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    packages.sort();
    for dir in packages {
        let package = dir.file_name().unwrap().to_str().unwrap().to_string();
        collect(&dir, &package, &mut sources);
    }

    // Parse everything; services become two messages plus a service marker.
    let mut specs: Vec<MessageSpec> = Vec::new();
    let mut services: Vec<(String, String)> = Vec::new(); // (package, name)
    for source in &sources {
        println!("cargo:rerun-if-changed={}", source.path.display());
        let text = fs::read_to_string(&source.path).unwrap();
        let result = if source.namespace == "msg" {
            idl::parse_message(&source.package, "msg", &source.name, &text).map(|s| vec![s])
        } else {
            services.push((source.package.clone(), source.name.clone()));
            idl::parse_service(&source.package, &source.name, &text).map(|(a, b)| vec![a, b])
        };
        match result {
            Ok(parsed) => specs.extend(parsed),
            Err(e) => panic!("{}: {e}", source.path.display()),
        }
    }

    let by_name: BTreeMap<String, &MessageSpec> = specs
        .iter()
        .filter(|s| s.namespace == "msg")
        .map(|s| (format!("{}/{}", s.package, s.name), s))
        .collect();
    let lookup = |dep: &str| by_name.get(&idl::normalise_dependency(dep)).copied();

    let mut by_package: BTreeMap<String, String> = BTreeMap::new();
    let mut all_types: Vec<String> = Vec::new();
    for spec in &specs {
        for field in &spec.fields {
            if let BaseType::Message { package, name } = &field.base {
                if !by_name.contains_key(&format!("{package}/{name}")) {
                    panic!(
                        "{}: field '{}' has unknown type {package}/{name}",
                        spec.ros_name(),
                        field.name
                    );
                }
            }
        }
        let schema = idl::full_schema_text(spec, &lookup)
            .unwrap_or_else(|e| panic!("{}: {e}", spec.ros_name()));
        let code = by_package.entry(spec.package.clone()).or_default();
        generate_struct(spec, &schema, code);
        all_types.push(format!(
            "{}::{}",
            spec.package,
            idl::rust_type_name(&spec.name)
        ));
    }
    for (package, name) in &services {
        let code = by_package.entry(package.clone()).or_default();
        let rust = idl::rust_type_name(name);
        writeln!(
            code,
            "/// The `{package}/srv/{name}` service.\n#[derive(Debug, Clone, Copy, Default)]\npub struct {rust};\n\n\
             impl crate::msgs::RosService for {rust} {{\n    type Request = {rust}Request;\n    type Response = {rust}Response;\n    \
             const ROS_NAME: &'static str = \"{package}/srv/{name}\";\n}}\n"
        )
        .unwrap();
    }

    let mut out = String::new();
    out.push_str("// Generated by build.rs from the interface definitions. Do not edit.\n\n");
    for (package, code) in &by_package {
        writeln!(
            out,
            "/// Types of the `{package}` interface package.\n#[allow(missing_docs, clippy::all)]\npub mod {package} {{\n{code}}}\n"
        )
        .unwrap();
    }
    out.push_str(
        "/// Calls `visitor.visit::<T>()` for every message type the crate knows, services' \
         request and response types included.\npub fn visit_all_types<V: crate::msgs::TypeVisitor>(visitor: &mut V) {\n",
    );
    for ty in &all_types {
        writeln!(out, "    visitor.visit::<{ty}>();").unwrap();
    }
    out.push_str("}\n");

    // ros2-client's marker trait, kept out of `msgs` so that only the node module knows DDS.
    let mut impls = String::from("// Generated by build.rs. Do not edit.\n");
    for ty in &all_types {
        writeln!(
            impls,
            "impl ros2_client::Message for crate::msgs::{ty} {{}}"
        )
        .unwrap();
    }

    let out_dir = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    fs::write(out_dir.join("interfaces.rs"), out).unwrap();
    fs::write(out_dir.join("ros2_client_impls.rs"), impls).unwrap();
}
