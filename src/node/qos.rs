//! The node's QoS profiles, named in one place (as nav2_ros_common's qos_profiles.hpp does):
//! every endpoint the node creates takes one of these.

use crate::params::{NodeParams, QosPolicy};
use ros2_client::{
    qos::{Durability, History, Reliability, WhenFull},
    QosProfile,
};

/// The inputs (pose, matches): reliable or best effort as `input_reliability` says,
/// volatile, a reader history of `input_queue_depth`.
pub fn input(params: &NodeParams) -> QosProfile {
    let reliability = if params.input_reliable {
        Reliability::Reliable {
            when_full: WhenFull::DEFAULT,
        }
    } else {
        Reliability::BestEffort
    };
    QosProfile::subscription_default()
        .reliability(reliability)
        .durability(Durability::Volatile)
        .history(History::KeepLast {
            depth: params.input_queue_depth,
        })
}

/// Latched (reliable, transient-local) with a history of `depth` samples: the maps. An
/// output writer holds exactly its publication's parts; the prior-map and localiser-map
/// readers hold `input_queue_depth`, so that every part of a map published in parts is kept.
pub fn latched(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast {
            depth: depth.max(1),
        })
}

/// /tf as tf2_ros's listener takes it (`DynamicListenerQoS`: reliable, volatile, 100
/// deep), at least `input_queue_depth` deep so that a burst (a bag played fast) is kept.
pub fn tf(params: &NodeParams) -> QosProfile {
    QosProfile::subscription_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast {
            depth: params.input_queue_depth.max(100),
        })
}

/// /tf_static as tf2_ros's listener takes it (`StaticListenerQoS`: reliable,
/// transient-local, 100 deep), so that the statics published before the node started reach it.
pub fn tf_static(params: &NodeParams) -> QosProfile {
    latched(params.input_queue_depth.max(100))
}

/// Reliable, volatile, `depth` deep: /diagnostics (10, ROS's default).
pub fn standard(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// The services: deep, so that a burst of calls (100 at once, say) is queued, not dropped
/// by the reader.
pub fn services() -> QosProfile {
    standard(1000)
}

/// /clock as rclcpp's ClockQoS: best effort, the latest sample only.
pub fn clock() -> QosProfile {
    QosProfile::subscription_default()
        .reliability(Reliability::BestEffort)
        .history(History::KeepLast { depth: 1 })
}

/// `profile` with the node's `qos_overrides./TOPIC.subscription.*` parameters for `topic`
/// (fully qualified) applied, in the order given: as in rclcpp they win over the node's own
/// QoS parameters.
pub fn with_overrides(profile: QosProfile, topic: &str, params: &NodeParams) -> QosProfile {
    let (mut depth, mut keep_all) = match profile.history {
        History::KeepLast { depth } => (depth, false),
        History::KeepAll => (1000, true),
    };
    let mut profile = profile;
    for (_, o) in &params.qos_overrides {
        if o.topic != topic || o.entity != "subscription" {
            continue;
        }
        match o.policy {
            QosPolicy::Reliable(true) => {
                profile = profile.reliability(Reliability::Reliable {
                    when_full: WhenFull::DEFAULT,
                })
            }
            QosPolicy::Reliable(false) => profile = profile.reliability(Reliability::BestEffort),
            QosPolicy::TransientLocal(true) => {
                profile = profile.durability(Durability::TransientLocal)
            }
            QosPolicy::TransientLocal(false) => profile = profile.durability(Durability::Volatile),
            QosPolicy::KeepAll(all) => keep_all = all,
            QosPolicy::Depth(d) => depth = d,
        }
    }
    profile.history(if keep_all {
        History::KeepAll
    } else {
        History::KeepLast { depth }
    })
}
