//! A bag's `metadata.yaml` as one serde type, shared by the writer and the reader.
//!
//! rosbag2 keeps a bag's directory listing, timing and per-topic counts in this file, and
//! `ros2 bag`, rosbags and Foxglove read it before they open the storage. One struct for both
//! directions means the layout we write is the layout we read, field for field. We write
//! rosbag2's version 8 (what Humble, Jazzy and rosbags all read); we read any version from
//! 4 on: everything we do not need defaults when absent, and the QoS field keeps whatever YAML
//! it holds (a string up to version 8, a list from version 9).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The file: everything sits under one top-level key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetadataFile {
    /// The bag's description.
    pub rosbag2_bagfile_information: BagInfo,
}

/// `rosbag2_bagfile_information`, in rosbag2's key order.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct BagInfo {
    /// Metadata version (8 when we write).
    pub version: u32,
    /// The storage plugin: `mcap` is the only one we read.
    pub storage_identifier: String,
    /// Last message time minus the first.
    pub duration: Nanoseconds,
    /// The first message's time; None when absent (replay then orders the bag by its first
    /// message's log time).
    pub starting_time: Option<Epoch>,
    /// Messages over all topics and files.
    pub message_count: u64,
    /// Per topic: its metadata and message count.
    pub topics_with_message_count: Vec<TopicWithCount>,
    /// Empty: we compress MCAP chunks, not files or messages.
    pub compression_format: String,
    /// Empty, as `compression_format`.
    pub compression_mode: String,
    /// The storage files, relative to the bag directory, in recording order.
    pub relative_file_paths: Vec<String>,
    /// Per file: its timing and count (version 5 on).
    pub files: Vec<FileInfo>,
    /// User key-value pairs (version 6 on); rosbag2 writes `~` when there are none.
    pub custom_data: Option<BTreeMap<String, String>>,
    /// The distribution that recorded the bag (version 8 on).
    pub ros_distro: Option<String>,
}

/// `{nanoseconds: N}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Nanoseconds {
    /// Nanoseconds.
    pub nanoseconds: u64,
}

/// `{nanoseconds_since_epoch: N}`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Epoch {
    /// Nanoseconds since the Unix epoch.
    pub nanoseconds_since_epoch: u64,
}

/// One entry of `topics_with_message_count`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopicWithCount {
    /// The topic's description.
    pub topic_metadata: TopicMetadata,
    /// Messages on it.
    #[serde(default)]
    pub message_count: u64,
}

/// `topic_metadata`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopicMetadata {
    /// The topic name.
    pub name: String,
    /// The ROS type, `pkg/msg/Type`.
    #[serde(rename = "type")]
    pub type_name: String,
    /// `cdr`.
    #[serde(default)]
    pub serialization_format: String,
    /// The offered QoS: up to version 8 a YAML document in a string (what we write), from
    /// version 9 a YAML list; kept as found, since we never read it.
    #[serde(default)]
    pub offered_qos_profiles: serde_yaml_ng::Value,
    /// RIHS01 hash of the type description (version 7 on); empty when unknown.
    #[serde(default)]
    pub type_description_hash: String,
}

/// One entry of `files`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileInfo {
    /// Relative to the bag directory.
    pub path: String,
    /// The file's first message time.
    #[serde(default)]
    pub starting_time: Epoch,
    /// The file's last message time minus its first.
    #[serde(default)]
    pub duration: Nanoseconds,
    /// Messages in the file.
    #[serde(default)]
    pub message_count: u64,
}

impl MetadataFile {
    /// Parses `metadata.yaml`; the error says what is wrong and where (serde_yaml_ng's line
    /// and column).
    pub fn parse(text: &str) -> Result<MetadataFile, String> {
        serde_yaml_ng::from_str(text).map_err(|e| e.to_string())
    }

    /// The file's text.
    pub fn to_yaml(&self) -> String {
        // Serializing plain structs of strings, integers and maps cannot fail.
        serde_yaml_ng::to_string(self).expect("metadata.yaml serializes")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> MetadataFile {
        let qos = "- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n  deadline:\n    sec: 9223372036\n    nsec: 854775807";
        MetadataFile {
            rosbag2_bagfile_information: BagInfo {
                version: 8,
                storage_identifier: "mcap".into(),
                duration: Nanoseconds { nanoseconds: 5 },
                starting_time: Some(Epoch {
                    nanoseconds_since_epoch: 1_700_000_000_000_000_000,
                }),
                message_count: 3,
                topics_with_message_count: vec![TopicWithCount {
                    topic_metadata: TopicMetadata {
                        name: "/map_scorer/scored_map".into(),
                        type_name: "map_scorer_msgs/msg/ScoredMap".into(),
                        serialization_format: "cdr".into(),
                        offered_qos_profiles: serde_yaml_ng::Value::String(qos.into()),
                        type_description_hash: String::new(),
                    },
                    message_count: 3,
                }],
                compression_format: String::new(),
                compression_mode: String::new(),
                relative_file_paths: vec!["bag_0.mcap".into()],
                files: vec![FileInfo {
                    path: "bag_0.mcap".into(),
                    starting_time: Epoch {
                        nanoseconds_since_epoch: 1_700_000_000_000_000_000,
                    },
                    duration: Nanoseconds { nanoseconds: 5 },
                    message_count: 3,
                }],
                custom_data: None,
                ros_distro: Some("jazzy".into()),
            },
        }
    }

    #[test]
    fn round_trips_and_reads_as_the_hand_written_layout_did() {
        let m = sample();
        let text = m.to_yaml();
        assert_eq!(MetadataFile::parse(&text).unwrap(), m);
        // The layout the writer produced by hand before this struct: the same document.
        let before = "rosbag2_bagfile_information:\n  version: 8\n  storage_identifier: mcap\n  \
            duration:\n    nanoseconds: 5\n  starting_time:\n    nanoseconds_since_epoch: 1700000000000000000\n  \
            message_count: 3\n  topics_with_message_count:\n    - topic_metadata:\n        \
            name: /map_scorer/scored_map\n        type: map_scorer_msgs/msg/ScoredMap\n        \
            serialization_format: cdr\n        offered_qos_profiles: \"- history: 1\\n  depth: 1\\n  \
            reliability: 1\\n  durability: 1\\n  deadline:\\n    sec: 9223372036\\n    nsec: 854775807\"\n        \
            type_description_hash: \"\"\n      message_count: 3\n  compression_format: \"\"\n  \
            compression_mode: \"\"\n  relative_file_paths:\n    - bag_0.mcap\n  files:\n    - path: bag_0.mcap\n      \
            starting_time:\n        nanoseconds_since_epoch: 1700000000000000000\n      duration:\n        \
            nanoseconds: 5\n      message_count: 3\n  custom_data: ~\n  ros_distro: jazzy\n";
        let as_value = |t: &str| serde_yaml_ng::from_str::<serde_yaml_ng::Value>(t).unwrap();
        assert_eq!(as_value(&text), as_value(before), "{text}");
        assert_eq!(MetadataFile::parse(before).unwrap(), m);
    }

    #[test]
    fn reads_other_versions_and_says_what_is_wrong() {
        // Version 9 (Kilted) writes the QoS as a list; version 4 has no files or distro.
        let v9 = "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n  \
            relative_file_paths: [a_0.mcap]\n  topics_with_message_count:\n    - topic_metadata:\n        \
            name: /t\n        type: std_msgs/msg/String\n        offered_qos_profiles:\n          - depth: 0\n      \
            message_count: 2\n  custom_data: {k: v}\n";
        let m = MetadataFile::parse(v9).unwrap().rosbag2_bagfile_information;
        assert_eq!(m.version, 9);
        assert_eq!(m.relative_file_paths, ["a_0.mcap"]);
        assert_eq!(m.topics_with_message_count[0].message_count, 2);
        assert_eq!(m.starting_time, None);
        let err =
            MetadataFile::parse("rosbag2_bagfile_information:\n  version: eight\n").unwrap_err();
        assert!(err.contains("version") && err.contains("line 2"), "{err}");
        assert!(MetadataFile::parse("something_else: 1\n").is_err());
    }
}
