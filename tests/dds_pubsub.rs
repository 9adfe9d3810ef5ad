//! Our generated types through ros2-client over real DDS (rustdds on loopback, inside a
//! private network namespace): a large ScoredMap published reliable + transient-local
//! reaches a late-joining subscriber whole, with the DDS type name ROS expects.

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
        let mut node = context
            .new_node(
                NodeName::new("/", "dds_pubsub_test").unwrap(),
                NodeOptions::new().enable_rosout(false),
            )
            .unwrap();
        tokio::spawn(node.spinner().unwrap().spin());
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
        std::process::Command::new(env!("CARGO_BIN_EXE_map_scorer"))
            .args(["node", "--ros-args", "-p"])
            .arg(format!("state_dir:={}", dir.display()))
            .env("ROS_SECURITY_ENABLE", "true")
            .env("ROS_SECURITY_STRATEGY", strategy)
            .env("ROS_DOMAIN_ID", (40 + std::process::id() % 50).to_string())
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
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
