//! Our generated types through ros2-client over real DDS (rustdds on loopback, inside a
//! private network namespace): a large ScoredMap published reliable + transient-local
//! reaches a late-joining subscriber whole, with the DDS type name ROS expects; the node
//! refuses an enforced DDS Security strategy, and warns about a publisher of an input whose
//! QoS its reader cannot match.

mod common;

use common::arbitrary::arbitrary;
use common::canonical::to_canonical;
use common::isolation::require_isolation;
use map_scorer::msgs::map_scorer_msgs::{ScoredLandmark, ScoredMap};
use map_scorer::msgs::RosMessage;
use map_scorer::node::type_name;
use ros2_client::{
    qos::{Durability, History, WhenFull},
    Context, ContextOptions, Name, NodeName, NodeOptions, QosProfile,
};
use std::time::Duration;

/// A node of `context` named `name` in the root namespace, its spinner running (inside a
/// tokio runtime).
fn spun_node(context: &Context, name: &str) -> ros2_client::Node {
    let mut node = context
        .new_node(
            NodeName::new("/", name).unwrap(),
            NodeOptions::new().enable_rosout(false),
        )
        .unwrap();
    tokio::spawn(node.spinner().unwrap().spin());
    node
}

/// The node binary on `domain` with its state in `dir`, its output captured.
fn node_command(dir: &std::path::Path, domain: u16) -> std::process::Command {
    let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_map_scorer"));
    command
        .args(["node", "--ros-args", "-p"])
        .arg(format!("state_dir:={}", dir.display()))
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped());
    command
}

fn latched() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

#[test]
#[ignore = "opens DDS: scripts/test.sh runs it in a private network namespace"]
fn scored_map_crosses_dds_whole_to_a_late_subscriber() {
    require_isolation("scored_map_crosses_dds_whole_to_a_late_subscriber");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async {
        // A domain of its own, so parallel test binaries cannot hear each other.
        let domain = 17 + (std::process::id() % 100) as u16;
        let context = Context::with_options(ContextOptions::new().domain_id(domain)).unwrap();
        let mut node = spun_node(&context, "dds_pubsub_test");
        let topic = node
            .create_topic(
                &Name::new("/", "scored_map").unwrap(),
                type_name::<ScoredMap>(),
                &latched(),
            )
            .unwrap();
        let publisher = node
            .create_publisher::<ScoredMap>(&topic, Some(latched()))
            .unwrap();

        let mut map: ScoredMap = arbitrary(3);
        map.landmarks = (0..2000)
            .map(|i| ScoredLandmark {
                id: i,
                score: i as f64 / 2000.0,
                empirical_probability: if i % 7 == 0 { f64::NAN } else { 0.5 },
                ..arbitrary(i)
            })
            .collect();
        assert!(map.to_cdr().len() > 200_000, "large enough to fragment");
        publisher.publish(map.clone()).unwrap();

        // The subscriber joins after the sample was written.
        tokio::time::sleep(Duration::from_millis(300)).await;
        let subscription = node
            .create_subscription::<ScoredMap>(&topic, Some(latched()))
            .unwrap();
        let (received, _info) =
            tokio::time::timeout(Duration::from_secs(20), subscription.async_take())
                .await
                .expect("the latched map arrives within 20 s")
                .unwrap();
        assert_eq!(to_canonical(&received), to_canonical(&map));
        assert_eq!(
            type_name::<ScoredMap>().dds_msg_type(),
            ScoredMap::DDS_TYPE_NAME
        );
    });
}

/// Security enforced: the node refuses to start, saying why, before it opens anything;
/// permissive: it starts, unsecured, with a warning (stopped once it says so).
#[test]
#[ignore = "may open DDS: scripts/test.sh runs it in a private network namespace"]
fn an_enforced_security_strategy_refuses_to_start_the_node() {
    require_isolation("an_enforced_security_strategy_refuses_to_start_the_node");
    let dir = std::env::temp_dir().join(format!("map_scorer_security_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let node = |strategy: &str| {
        node_command(&dir, 40 + (std::process::id() % 50) as u16)
            .env("ROS_SECURITY_ENABLE", "true")
            .env("ROS_SECURITY_STRATEGY", strategy)
            .spawn()
            .unwrap()
    };
    let enforced = node("Enforce").wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&enforced.stderr);
    assert!(!enforced.status.success(), "{stderr}");
    assert!(
        stderr.contains("does not support DDS Security") && stderr.contains("Enforce"),
        "{stderr}"
    );
    assert!(!dir.exists(), "refused before the state was opened");
    // Permissive: runs unsecured, and says so.
    let mut permissive = node("Permissive");
    std::thread::sleep(Duration::from_secs(3));
    let running = permissive.try_wait().unwrap().is_none();
    let _ = permissive.kill();
    let out = permissive.wait_with_output().unwrap();
    let text =
        String::from_utf8_lossy(&out.stderr).to_string() + &String::from_utf8_lossy(&out.stdout);
    assert!(running, "the permissive node stopped: {text}");
    assert!(text.contains("running unsecured"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A best_effort publisher of the pose against the node's reliable reader: DDS delivers
/// nothing, and the node says so, naming the topic, both policies and the parameter.
#[test]
#[ignore = "opens DDS: scripts/test.sh runs it in a private network namespace"]
fn a_best_effort_publisher_against_the_reliable_reader_draws_a_warning() {
    require_isolation("a_best_effort_publisher_against_the_reliable_reader_draws_a_warning");
    use map_scorer::msgs::geometry_msgs::PoseWithCovarianceStamped;
    let dir = std::env::temp_dir().join(format!("map_scorer_qos_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let domain = 60 + (std::process::id() % 50) as u16;
    let mut child = node_command(&dir, domain).spawn().unwrap();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async {
        let context = Context::with_options(ContextOptions::new().domain_id(domain)).unwrap();
        let mut node = spun_node(&context, "best_effort_localiser");
        let best_effort = QosProfile::publisher_default()
            .reliability(ros2_client::qos::Reliability::BestEffort)
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 10 });
        let topic = node
            .create_topic(
                &Name::new("/localisation", "pose").unwrap(),
                type_name::<PoseWithCovarianceStamped>(),
                &best_effort,
            )
            .unwrap();
        let publisher = node
            .create_publisher::<PoseWithCovarianceStamped>(&topic, Some(best_effort))
            .unwrap();
        for _ in 0..16 {
            let _ = publisher.publish(PoseWithCovarianceStamped::default());
            tokio::time::sleep(Duration::from_millis(500)).await;
        }
    });
    let _ = child.kill();
    let out = child.wait_with_output().unwrap();
    let text =
        String::from_utf8_lossy(&out.stderr).to_string() + &String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("/localisation/pose")
            && text.contains("offers reliability best_effort")
            && text.contains("requests reliable")
            && text.contains("input_reliability"),
        "{text}"
    );
    assert_eq!(
        text.matches("incompatible QoS").count(),
        1,
        "warned once: {text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
