//! Topic names that are not parameters, in one place: the node's outputs (relative to the
//! node, resolved by it under its name and namespace; replay records them under the default
//! node name, as a node started without remaps would publish them) and the simulator's
//! odometry, raw detections and ground truth, which `eval` reads back. The inputs are parameters, with their
//! defaults in [`crate::params::InputParams`].

/// The node's default name.
pub const NODE_NAME: &str = "map_scorer";
/// The scored map (map_scorer_msgs/ScoredMap), latched.
pub const SCORED_MAP: &str = "~/scored_map";
/// The pruned map (map_scorer_msgs/LandmarkMap), latched.
pub const PRUNED_MAP: &str = "~/pruned_map";
/// The markers (visualization_msgs/MarkerArray), latched.
pub const MARKERS: &str = "~/markers";
/// The candidates, new landmarks (map_scorer_msgs/ScoredMap), latched.
pub const CANDIDATE_MAP: &str = "~/candidate_map";
/// The node's own associations of raw detections (map_scorer_msgs/MatchedLandmarks, one per
/// scan, with `association_source: detections`), volatile.
pub const MATCHED_LANDMARKS: &str = "~/matched_landmarks";
/// Wheel odometry (nav_msgs/Odometry) in the simulated bags: the evaluation's EKF predicts
/// with it.
pub const ODOM: &str = "/odom";
/// The simulated vehicle's true pose (geometry_msgs/PoseStamped): the evaluation's start
/// and its error reference.
pub const GROUND_TRUTH_POSE: &str = "/ground_truth/pose";
/// What the simulated detector saw per scan, unassociated (map_scorer_msgs/Detections, in
/// the sensor frame): the raw input of an evaluation that does its own data association.
pub const DETECTIONS: &str = "/perception/detections";
/// The truth of each scan's detections (map_scorer_msgs/DetectionSources): per detection the
/// prior-map id of its source, -1 for clutter and objects the map does not hold.
pub const GROUND_TRUTH_DETECTIONS: &str = "/ground_truth/detections";

/// A topic name as a node with the default name in the root namespace, started without
/// remaps, resolves it: `~/x` under the node, relative names under `/`. The offline doors
/// (replay, simulate, eval) read and write bag topics by these names, so that the node's
/// relative default inputs (`localisation/pose`) are the bags' `/localisation/pose`, and
/// the node's outputs are recorded where the node publishes them. "" stays "" (no topic).
pub fn under_default_node(name: &str) -> String {
    if name.is_empty() || name.starts_with('/') {
        name.to_string()
    } else if let Some(rest) = name.strip_prefix("~/") {
        format!("/{NODE_NAME}/{rest}")
    } else {
        format!("/{name}")
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn outputs_resolve_under_the_default_node_as_the_node_resolves_them() {
        for t in [
            super::SCORED_MAP,
            super::PRUNED_MAP,
            super::MARKERS,
            super::CANDIDATE_MAP,
        ] {
            assert_eq!(
                super::under_default_node(t),
                crate::node::names::resolve(t, "/", super::NODE_NAME, &[])
            );
        }
        for t in ["/odom", "localisation/pose", "a/b", "~/x"] {
            assert_eq!(
                super::under_default_node(t),
                crate::node::names::resolve(t, "/", super::NODE_NAME, &[])
            );
        }
        assert_eq!(super::under_default_node("/odom"), "/odom");
        assert_eq!(
            super::under_default_node("localisation/pose"),
            "/localisation/pose"
        );
        assert_eq!(super::under_default_node(""), "");
    }
}
