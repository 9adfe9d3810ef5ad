//! ROS 2's discovery settings (`ROS_AUTOMATIC_DISCOVERY_RANGE`, `ROS_STATIC_PEERS`, and the
//! older `ROS_LOCALHOST_ONLY`) as far as rustdds can honour them. rustdds reads none of
//! them itself; what it can do is restrict the interfaces it uses for multicast and
//! advertises (`with_only_networks`), which is how LOCALHOST is honoured. It cannot turn
//! automatic discovery off, and it has no static peers: those draw a warning at start-up
//! (launch_notes/README.md, "Discovery").

use std::net::{IpAddr, Ipv4Addr};

/// What the environment asks of discovery, and what rustdds cannot do of it.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Discovery {
    /// Use and advertise loopback only.
    pub localhost_only: bool,
    /// What could not be honoured, one sentence each.
    pub warnings: Vec<String>,
}

impl Discovery {
    /// The settings `var` gives (the environment, in the node).
    pub fn from_env(var: impl Fn(&str) -> Option<String>) -> Discovery {
        let mut d = Discovery::default();
        let set = |name: &str| var(name).filter(|v| !v.is_empty());
        let range = set("ROS_AUTOMATIC_DISCOVERY_RANGE");
        match range.as_deref().map(str::to_ascii_uppercase).as_deref() {
            None => {
                // Jazzy still reads the deprecated variable when the range is not set.
                if set("ROS_LOCALHOST_ONLY").as_deref() == Some("1") {
                    d.localhost_only = true;
                }
            }
            Some("SUBNET") | Some("SYSTEM_DEFAULT") => {}
            Some("LOCALHOST") => d.localhost_only = true,
            Some("OFF") => {
                d.localhost_only = true;
                d.warnings.push(
                    "ROS_AUTOMATIC_DISCOVERY_RANGE=OFF: rustdds cannot turn automatic discovery \
                     off; discovering over loopback only (as LOCALHOST)"
                        .into(),
                );
            }
            Some(other) => d.warnings.push(format!(
                "ROS_AUTOMATIC_DISCOVERY_RANGE={other}: not one of SUBNET, LOCALHOST, OFF, \
                 SYSTEM_DEFAULT; ignored"
            )),
        }
        if let Some(peers) = set("ROS_STATIC_PEERS") {
            d.warnings.push(format!(
                "ROS_STATIC_PEERS={peers}: rustdds has no static peers; ignored (peers are \
                 found by multicast discovery only)"
            ));
        }
        d
    }

    /// The interfaces rustdds may use, when restricted.
    pub fn only_networks(&self) -> Option<Vec<IpAddr>> {
        self.localhost_only
            .then(|| vec![IpAddr::V4(Ipv4Addr::LOCALHOST)])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(pairs: &[(&str, &str)]) -> Discovery {
        let pairs: Vec<(String, String)> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        Discovery::from_env(|name| {
            pairs
                .iter()
                .find(|(k, _)| k == name)
                .map(|(_, v)| v.clone())
        })
    }

    #[test]
    fn the_ros_discovery_variables_are_read_as_jazzy_reads_them() {
        assert_eq!(env(&[]), Discovery::default());
        assert!(env(&[("ROS_LOCALHOST_ONLY", "1")]).localhost_only);
        assert!(!env(&[("ROS_LOCALHOST_ONLY", "0")]).localhost_only);
        // The range wins over the old variable.
        let d = env(&[
            ("ROS_LOCALHOST_ONLY", "1"),
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"),
        ]);
        assert!(!d.localhost_only);
        let d = env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "localhost")]);
        assert_eq!((d.localhost_only, d.warnings.len()), (true, 0));
        assert_eq!(
            d.only_networks(),
            Some(vec![IpAddr::V4(Ipv4Addr::LOCALHOST)])
        );
        let d = env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")]);
        assert!(d.localhost_only && d.warnings[0].contains("cannot turn"));
        let d = env(&[
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "GALAXY"),
            ("ROS_STATIC_PEERS", "192.168.0.2"),
        ]);
        assert!(!d.localhost_only);
        assert!(d.warnings[0].contains("GALAXY") && d.warnings[1].contains("ROS_STATIC_PEERS"));
    }
}
