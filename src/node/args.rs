//! `--ros-args` as ROS users type them (ros2-client parses none of them): `-p name:=value`,
//! `--params-file FILE`, `-r __ns:=/ns`, `-r __node:=name`, `-r from:=to`, and
//! `--log-level LEVEL`; ROS's other flags are accepted and ignored with a warning. Several
//! `--ros-args` blocks may follow each other; `--` ends one.

use std::path::PathBuf;

/// One `-r [node:]from:=to` rule: a topic or service remap, or `__ns` / `__node` (`__name`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Remap {
    /// `node:` before the rule: it applies to that node only (rcl's node-specific remap).
    pub node: Option<String>,
    /// The name as written (`__ns`, `__node`, or a topic or service name).
    pub from: String,
    /// What it becomes.
    pub to: String,
}

impl Remap {
    /// Whether the rule applies to a node named `node`: unscoped rules apply to every node.
    fn applies_to(&self, node: &str) -> bool {
        self.node.as_deref().is_none_or(|n| n == node)
    }
}

/// What `--ros-args` said.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    /// `-p name:=value`, values as written (parsed as YAML scalars later, as ROS does).
    pub params: Vec<(String, String)>,
    /// `--params-file FILE`, in order (later files override earlier ones, `-p` overrides all).
    pub params_files: Vec<PathBuf>,
    /// `-r [node:]from:=to` rules in the order given, `__ns` and `__node` included.
    pub remaps: Vec<Remap>,
    /// `--log-level LEVEL` (logger None) and `--log-level LOGGER:=LEVEL`, in order.
    pub log_levels: Vec<(Option<String>, String)>,
    /// Flags taken and ignored (map_scorer does not support them): warned about at start.
    pub ignored: Vec<String>,
}

/// The node's name, namespace and the topic remaps that apply to it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Naming {
    /// The node's name after `__node`.
    pub node: String,
    /// Its namespace (`/` unless `__ns`).
    pub namespace: String,
    /// The topic and service rules for this node, as (from, to).
    pub remaps: Vec<(String, String)>,
}

impl RosArgs {
    /// How a node whose code calls it `default_node` is named under these rules, as rcl does
    /// it: the first matching rule wins; the `node:` prefix of a `__node` rule is matched
    /// against the name in the code, every other rule's against the name after `__node`
    /// (rclcpp's NodeBase remaps the name, then the namespace with the new name); a rule for
    /// another node (`other:from:=to`) is not applied to this one.
    pub fn naming(&self, default_node: &str) -> Naming {
        let first = |what: &[&str], node: &str| {
            self.remaps
                .iter()
                .find(|r| what.contains(&r.from.as_str()) && r.applies_to(node))
                .map(|r| r.to.clone())
        };
        let node =
            first(&["__node", "__name"], default_node).unwrap_or_else(|| default_node.into());
        let namespace = first(&["__ns"], &node)
            .map(|ns| {
                if ns.starts_with('/') {
                    ns
                } else {
                    format!("/{ns}")
                }
            })
            .unwrap_or_else(|| "/".into());
        let remaps = self
            .remaps
            .iter()
            .filter(|r| !matches!(r.from.as_str(), "__node" | "__name" | "__ns"))
            .filter(|r| r.applies_to(&node))
            .map(|r| (r.from.clone(), r.to.clone()))
            .collect();
        Naming {
            node,
            namespace,
            remaps,
        }
    }
}

/// A `--ros-args` block that cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--ros-args: {0}")]
pub struct RosArgsError(String);

fn split_assignment(flag: &str, item: &str) -> Result<(String, String), RosArgsError> {
    match item.split_once(":=") {
        Some((name, value)) if !name.is_empty() => Ok((name.to_string(), value.to_string())),
        _ => Err(RosArgsError(format!(
            "{flag} expects NAME:=VALUE, got '{item}'"
        ))),
    }
}

/// `[node:]from:=to`: the node prefix is what stands before the first `:` of the left side.
pub(crate) fn remap_rule(flag: &str, item: &str) -> Result<Remap, RosArgsError> {
    let (from, to) = split_assignment(flag, item)?;
    let (node, from) = match from.split_once(':') {
        Some((node, rule)) if !node.is_empty() && !rule.is_empty() => {
            (Some(node.to_string()), rule.to_string())
        }
        _ => (None, from),
    };
    Ok(Remap { node, from, to })
}

/// Parses the arguments after the program name; everything outside `--ros-args` blocks is
/// returned as the remaining (non-ROS) arguments.
pub fn parse(args: &[String]) -> Result<(RosArgs, Vec<String>), RosArgsError> {
    let mut out = RosArgs::default();
    let mut rest = Vec::new();
    let mut i = 0;
    let mut in_ros = false;
    let need = |i: usize, flag: &str| -> Result<&String, RosArgsError> {
        args.get(i + 1)
            .ok_or_else(|| RosArgsError(format!("{flag} needs a value")))
    };
    while i < args.len() {
        let a = args[i].as_str();
        if a == "--ros-args" {
            in_ros = true;
            i += 1;
            continue;
        }
        if !in_ros {
            rest.push(args[i].clone());
            i += 1;
            continue;
        }
        match a {
            "--" => in_ros = false,
            "-p" | "--param" => {
                let v = need(i, a)?;
                out.params.push(split_assignment(a, v)?);
                i += 1;
            }
            "--params-file" => {
                out.params_files.push(PathBuf::from(need(i, a)?));
                i += 1;
            }
            "-r" | "--remap" => {
                out.remaps.push(remap_rule(a, need(i, a)?)?);
                i += 1;
            }
            "--log-level" => {
                let v = need(i, a)?;
                out.log_levels.push(match v.split_once(":=") {
                    Some((logger, level)) => (Some(logger.to_string()), level.to_string()),
                    None => (None, v.clone()),
                });
                i += 1;
            }
            "-e" | "--enclave" | "--log-config-file" | "--log-file-name" => {
                out.ignored.push(format!("{a} {}", need(i, a)?));
                i += 1;
            }
            "--enable-rosout-logs"
            | "--disable-rosout-logs"
            | "--enable-stdout-logs"
            | "--disable-stdout-logs"
            | "--enable-external-lib-logs"
            | "--disable-external-lib-logs" => out.ignored.push(a.to_string()),
            other => return Err(RosArgsError(format!("unknown argument '{other}'"))),
        }
        i += 1;
    }
    Ok((out, rest))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(args: &[&str]) -> Vec<String> {
        args.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn reads_what_launch_ros_passes() {
        let (ros, rest) = parse(&v(&[
            "node",
            "--ros-args",
            "-r",
            "__node:=scorer",
            "-r",
            "__ns:=robot1",
            "--params-file",
            "/tmp/p.yaml",
            "-p",
            "session_gap_s:=30.0",
            "-r",
            "/localisation/pose:=/amcl_pose",
            "-r",
            "scorer:/map/landmarks:=/prior",
            "--log-level",
            "debug",
            "--",
            "--extra",
        ]))
        .unwrap();
        assert_eq!(rest, v(&["node", "--extra"]));
        let naming = ros.naming("map_scorer");
        assert_eq!(naming.node, "scorer");
        assert_eq!(naming.namespace, "/robot1");
        assert_eq!(ros.params_files, vec![PathBuf::from("/tmp/p.yaml")]);
        assert_eq!(
            ros.params,
            vec![("session_gap_s".to_string(), "30.0".to_string())]
        );
        assert_eq!(
            naming.remaps,
            vec![
                ("/localisation/pose".to_string(), "/amcl_pose".to_string()),
                ("/map/landmarks".to_string(), "/prior".to_string())
            ]
        );
        assert_eq!(ros.log_levels, vec![(None, "debug".to_string())]);
    }

    #[test]
    fn node_scoped_rules_apply_to_that_node_only() {
        let (ros, _) = parse(&v(&[
            "--ros-args",
            "-r",
            "localiser:/localisation/pose:=/elsewhere",
            "-r",
            "localiser:__ns:=/other",
            "-r",
            "localiser:__node:=renamed",
            "-r",
            "map_scorer:/clock:=/sim/clock",
            "-r",
            "map/landmarks:=/prior",
            "--log-level",
            "map_scorer:=DEBUG",
        ]))
        .unwrap();
        let ours = ros.naming("map_scorer");
        assert_eq!(ours.node, "map_scorer");
        assert_eq!(ours.namespace, "/");
        assert_eq!(
            ours.remaps,
            vec![
                ("/clock".to_string(), "/sim/clock".to_string()),
                ("map/landmarks".to_string(), "/prior".to_string())
            ]
        );
        let theirs = ros.naming("localiser");
        assert_eq!(theirs.node, "renamed");
        // Its `localiser:` rules are matched against its new name, so they no longer apply.
        assert_eq!(theirs.namespace, "/");
        assert_eq!(
            theirs.remaps,
            vec![("map/landmarks".to_string(), "/prior".to_string())]
        );
        assert_eq!(
            ros.log_levels,
            vec![(Some("map_scorer".to_string()), "DEBUG".to_string())]
        );
        // The first rule that matches wins, as in rcl.
        let (ros, _) = parse(&v(&["--ros-args", "-r", "__ns:=a", "-r", "__ns:=/b"])).unwrap();
        assert_eq!(ros.naming("map_scorer").namespace, "/a");
    }

    #[test]
    fn bad_blocks_are_clear_errors() {
        assert!(parse(&v(&["--ros-args", "-p"]))
            .unwrap_err()
            .to_string()
            .contains("-p needs a value"));
        assert!(parse(&v(&["--ros-args", "-p", "x=1"]))
            .unwrap_err()
            .to_string()
            .contains("NAME:=VALUE"));
        assert!(parse(&v(&["--ros-args", "--bogus"]))
            .unwrap_err()
            .to_string()
            .contains("'--bogus'"));
        let (ros, _) = parse(&v(&["--ros-args", "--enable-rosout-logs", "-e", "/x"])).unwrap();
        assert_eq!(ros.ignored.len(), 2);
    }
}
