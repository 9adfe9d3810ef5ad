//! `--ros-args` as ROS users type them (ros2-client parses none of them): `-p name:=value`,
//! `--params-file FILE`, `-r __ns:=/ns`, `-r __node:=name`, `-r from:=to`, and
//! `--log-level LEVEL`; ROS's other flags are accepted and ignored with a warning. Several
//! `--ros-args` blocks may follow each other; `--` ends one.

use std::path::PathBuf;

/// What `--ros-args` said.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    /// `-p name:=value`, values as written (parsed as YAML scalars later, as ROS does).
    pub params: Vec<(String, String)>,
    /// `--params-file FILE`, in order (later files override earlier ones, `-p` overrides all).
    pub params_files: Vec<PathBuf>,
    /// `-r from:=to` topic and service remaps.
    pub remaps: Vec<(String, String)>,
    /// `-r __ns:=/ns`.
    pub namespace: Option<String>,
    /// `-r __node:=name` (or `__name`).
    pub node_name: Option<String>,
    /// `--log-level LEVEL` (or `name:=LEVEL`).
    pub log_level: Option<String>,
    /// Flags taken and ignored.
    pub ignored: Vec<String>,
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
                let v = need(i, a)?;
                let (from, to) = split_assignment(a, v)?;
                // `node:from:=to` remaps for one node; ours is the only one in the process.
                let from = match from.split_once(':') {
                    Some((_node, rule)) if !rule.starts_with('=') => rule.to_string(),
                    _ => from,
                };
                match from.as_str() {
                    "__ns" => {
                        let ns = if to.starts_with('/') {
                            to
                        } else {
                            format!("/{to}")
                        };
                        out.namespace = Some(ns);
                    }
                    "__node" | "__name" => out.node_name = Some(to),
                    _ => out.remaps.push((from, to)),
                }
                i += 1;
            }
            "--log-level" => {
                let v = need(i, a)?;
                out.log_level = Some(
                    v.split_once(":=")
                        .map_or(v.as_str(), |(_, l)| l)
                        .to_string(),
                );
                i += 1;
            }
            "-e" | "--enclave" | "--log-config-file" => {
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
        assert_eq!(ros.node_name.as_deref(), Some("scorer"));
        assert_eq!(ros.namespace.as_deref(), Some("/robot1"));
        assert_eq!(ros.params_files, vec![PathBuf::from("/tmp/p.yaml")]);
        assert_eq!(
            ros.params,
            vec![("session_gap_s".to_string(), "30.0".to_string())]
        );
        assert_eq!(
            ros.remaps,
            vec![
                ("/localisation/pose".to_string(), "/amcl_pose".to_string()),
                ("/map/landmarks".to_string(), "/prior".to_string())
            ]
        );
        assert_eq!(ros.log_level.as_deref(), Some("debug"));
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
