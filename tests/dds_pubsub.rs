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
