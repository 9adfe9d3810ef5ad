//! Publishers of our inputs whose QoS our readers cannot match. DDS never delivers a sample
//! from a writer whose offered QoS is below what the reader requests (a best_effort
//! publisher against our reliable default, a volatile one against a transient_local map
//! reader); rustdds reports it only on a status channel that ros2-client's spinner consumes,
//! so the node would wait silently. Instead it compares, every few seconds, the writers
//! discovery has found on each input topic with what the input's reader requests (rustdds's
//! own compatibility rule), warns once per writer naming the topic, both policies and the
//! parameter to change, and counts the incompatible writers for /diagnostics.

use ros2_client::dds::rustdds::discovery::DiscoveredWriterData;
use ros2_client::dds::rustdds::policy::{Durability, Reliability};
use ros2_client::dds::rustdds::qos::QosPolicyId;
use ros2_client::dds::rustdds::QosPolicies;
use ros2_client::dds::rustdds::GUID;
use ros2_client::QosProfile;
use std::collections::BTreeSet;

/// An input reader to watch.
#[derive(Debug, Clone)]
pub struct Watched {
    /// The ROS topic name (`/localisation/pose`).
    pub topic: String,
    /// What its reader requests.
    pub requested: QosPolicies,
    /// The parameter that sets its QoS.
    pub parameter: &'static str,
}

impl Watched {
    /// An input reader of `topic` with the profile `requested`.
    pub fn new(topic: String, requested: &QosProfile, parameter: &'static str) -> Watched {
        Watched {
            topic,
            requested: requested.into(),
            parameter,
        }
    }

    /// The DDS topic ROS 2 maps the name to (`rt/` and the name without its leading slash).
    fn dds_topic(&self) -> String {
        format!("rt/{}", self.topic.trim_start_matches('/'))
    }
}

/// The writers found incompatible so far, for one warning each.
#[derive(Debug, Default)]
pub struct QosWatch {
    warned: BTreeSet<(String, GUID)>,
}

impl QosWatch {
    /// The writers incompatible now (their count) and a warning for each not warned about
    /// before.
    pub fn check(
        &mut self,
        writers: &[DiscoveredWriterData],
        watched: &[Watched],
    ) -> (u64, Vec<String>) {
        let mut now = 0;
        let mut warnings = Vec::new();
        for w in watched {
            let dds_topic = w.dds_topic();
            for writer in writers {
                let data = &writer.publication_topic_data;
                if data.topic_name != dds_topic {
                    continue;
                }
                let offered = data.qos();
                let Some(policy) = offered.compliance_failure_wrt(&w.requested) else {
                    continue;
                };
                now += 1;
                if self.warned.insert((w.topic.clone(), data.key)) {
                    warnings.push(incompatible(w, &offered, policy));
                }
            }
        }
        (now, warnings)
    }
}

/// The warning for one writer.
fn incompatible(w: &Watched, offered: &QosPolicies, policy: QosPolicyId) -> String {
    let (what, theirs, ours) = match policy {
        QosPolicyId::Reliability => (
            "reliability",
            reliability(offered.reliability()),
            reliability(w.requested.reliability()),
        ),
        QosPolicyId::Durability => (
            "durability",
            durability(offered.durability()),
            durability(w.requested.durability()),
        ),
        other => (
            "QoS",
            format!("{other:?} as offered"),
            format!("{other:?} as requested"),
        ),
    };
    format!(
        "{}: a publisher offers {what} {theirs} but this node's reader requests {ours}: DDS will \
         deliver nothing of it (incompatible QoS). Set {} (or qos_overrides.{}.subscription.{what}) \
         to match it, or change the publisher.",
        w.topic, w.parameter, w.topic, what = what
    )
}

fn reliability(r: Option<Reliability>) -> String {
    match r {
        Some(Reliability::Reliable { .. }) => "reliable".into(),
        Some(Reliability::BestEffort) => "best_effort".into(),
        None => "unset".into(),
    }
}

fn durability(d: Option<Durability>) -> String {
    match d {
        Some(Durability::Volatile) => "volatile".into(),
        Some(Durability::TransientLocal) => "transient_local".into(),
        Some(other) => format!("{other:?}").to_lowercase(),
        None => "unset".into(),
    }
}
