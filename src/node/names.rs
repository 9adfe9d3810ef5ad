//! ROS names: how the node resolves its topic and service names (`~/x` under the node,
//! relative names under the namespace, then the `-r from:=to` remaps), as rclcpp does.

use super::args::{remap_rule, RosArgs, RosArgsError};
use anyhow::Result;
use ros2_client::Name;

/// The node's name, namespace and remaps: everything a name resolves against.
#[derive(Debug, Clone)]
pub struct Names {
    /// The node's name (`map_scorer` unless `-r __node:=`).
    pub node: String,
    /// Its namespace (`/` unless `-r __ns:=`).
    pub namespace: String,
    /// `-r from:=to` rules, in the order given.
    pub remaps: Vec<(String, String)>,
}

impl Names {
    /// The node as it runs without `-r` rules: `map_scorer` in the root namespace.
    pub fn root() -> Names {
        Names::of(&RosArgs::default())
    }

    /// The node named by these `--ros-args` rules, as [`RosArgs::naming`] reads them.
    pub fn of(ros: &RosArgs) -> Names {
        let naming = ros.naming(crate::topics::NODE_NAME);
        Names {
            namespace: naming.namespace,
            remaps: naming.remaps,
            node: naming.node,
        }
    }

    /// The node named by `-r` rules as written after `-r` (`from:=to`, `__ns:=/robot1`,
    /// `node:from:=to`): what the offline doors take to find a node's topics in its bags.
    pub fn from_rules(rules: &[String]) -> Result<Names, RosArgsError> {
        let remaps = rules
            .iter()
            .map(|r| remap_rule("--remap", r))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Names::of(&RosArgs {
            remaps,
            ..RosArgs::default()
        }))
    }

    /// A topic as this node resolves it; "" (no topic) stays "".
    pub fn resolve_topic(&self, name: &str) -> String {
        if name.is_empty() {
            String::new()
        } else {
            self.resolve(name)
        }
    }

    /// The fully qualified node name (`/ns/node`).
    pub fn fully_qualified(&self) -> String {
        resolve(&self.node, &self.namespace, &self.node, &[])
    }

    /// The node's logger name as rclcpp gives it: the fully qualified name without the
    /// leading `/`, with `.` between the parts (`robot1.map_scorer`).
    pub fn logger_name(&self) -> String {
        self.fully_qualified()
            .trim_start_matches('/')
            .replace('/', ".")
    }

    /// A topic or service name as ROS resolves it, remaps applied.
    pub fn resolve(&self, name: &str) -> String {
        resolve(name, &self.namespace, &self.node, &self.remaps)
    }

    /// The resolved name, parsed as ros2-client wants it.
    pub fn ros_name(&self, name: &str) -> Result<Name> {
        ros_name(&self.resolve(name))
    }
}

/// Resolves a topic or service name as ROS does: `~/x` under the node, relative names under
/// the namespace, then the remaps (matched against the name as written or as resolved).
pub fn resolve(name: &str, namespace: &str, node: &str, remaps: &[(String, String)]) -> String {
    let join = |a: &str, b: &str| {
        if a.ends_with('/') {
            format!("{a}{b}")
        } else {
            format!("{a}/{b}")
        }
    };
    let absolute = |n: &str| -> String {
        if let Some(rest) = n.strip_prefix("~/") {
            join(&join(namespace, node), rest)
        } else if n.starts_with('/') {
            n.to_string()
        } else {
            join(namespace, n)
        }
    };
    let resolved = absolute(name);
    for (from, to) in remaps {
        if from == name || absolute(from) == resolved {
            return absolute(to);
        }
    }
    resolved
}

/// A fully qualified name, parsed as ros2-client wants it.
pub fn ros_name(full: &str) -> Result<Name> {
    Name::parse(full).map_err(|e| anyhow::anyhow!("bad ROS name '{full}': {e:?}"))
}

#[cfg(test)]
mod tests {
    use super::resolve;

    #[test]
    fn names_resolve_as_ros_does() {
        let remaps = vec![
            ("/localisation/pose".to_string(), "/amcl_pose".to_string()),
            ("scored".to_string(), "/x".to_string()),
        ];
        assert_eq!(
            resolve("~/scored_map", "/", "map_scorer", &[]),
            "/map_scorer/scored_map"
        );
        assert_eq!(
            resolve("~/scored_map", "/robot1", "scorer", &[]),
            "/robot1/scorer/scored_map"
        );
        assert_eq!(
            resolve("relative", "/robot1", "scorer", &[]),
            "/robot1/relative"
        );
        assert_eq!(
            resolve("/localisation/pose", "/robot1", "scorer", &remaps),
            "/amcl_pose"
        );
        assert_eq!(resolve("scored", "/", "n", &remaps), "/x");
    }
}
