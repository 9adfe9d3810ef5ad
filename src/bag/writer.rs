//! Writing rosbag2 bags: a directory with `metadata.yaml` (version 8, which Humble, Jazzy and
//! rosbags all read) beside one MCAP file with profile `ros2`, full `ros2msg` schemas, zstd
//! chunks, statistics and indexes. metadata.yaml goes through [`super::metadata`], the type
//! the reader parses.

use super::metadata::{
    BagInfo, Epoch, FileInfo, MetadataFile, Nanoseconds, TopicMetadata, TopicWithCount,
};
use crate::msgs::RosMessage;
use mcap::records::{MessageHeader, Metadata};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// Offered QoS of a topic, for the bag's metadata (rosbag2 replays with it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordedQos {
    /// reliable, transient_local, keep_last(1): maps and other latched topics.
    Latched,
    /// reliable, volatile, keep_last(10).
    Reliable,
}

impl RecordedQos {
    /// The version-8 YAML string (integers for the enums, "infinite" durations).
    fn yaml(self) -> String {
        let (depth, durability) = match self {
            RecordedQos::Latched => (1, 1),
            RecordedQos::Reliable => (10, 2),
        };
        let infinite = "\n    sec: 9223372036\n    nsec: 854775807";
        format!(
            "- history: 1\n  depth: {depth}\n  reliability: 1\n  durability: {durability}\n  deadline:{infinite}\n  \
             lifespan:{infinite}\n  liveliness: 1\n  liveliness_lease_duration:{infinite}\n  \
             avoid_ros_namespace_conventions: false"
        )
    }
}

/// A write that failed (the message says where).
#[derive(Debug, thiserror::Error)]
#[error("writing bag {path}: {reason}")]
pub struct WriteError {
    /// The bag directory.
    pub path: PathBuf,
    /// Why.
    pub reason: String,
}

struct Topic {
    name: String,
    type_name: &'static str,
    qos: RecordedQos,
    channel: u16,
    count: u64,
}

/// A bag being written. Call [`BagWriter::finish`]: dropping it leaves no metadata.yaml.
pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    writer: mcap::Writer<BufWriter<File>>,
    topics: Vec<Topic>,
    first_time: Option<u64>,
    last_time: u64,
}

impl BagWriter {
    /// Creates the bag directory `dir` (which must not exist yet, as with `ros2 bag record`).
    pub fn create(dir: &Path) -> Result<BagWriter, WriteError> {
        let err = |reason: String| WriteError {
            path: dir.to_path_buf(),
            reason,
        };
        if dir.exists() {
            return Err(err("it already exists".into()));
        }
        std::fs::create_dir_all(dir).map_err(|e| err(e.to_string()))?;
        let stem = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "bag".into());
        let file_name = format!("{stem}_0.mcap");
        let file = File::create(dir.join(&file_name)).map_err(|e| err(e.to_string()))?;
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .compression(Some(mcap::Compression::Zstd))
            .create(BufWriter::new(file))
            .map_err(|e| err(e.to_string()))?;
        writer
            .write_metadata(&Metadata {
                name: "rosbag2".into(),
                metadata: BTreeMap::from([("ROS_DISTRO".to_string(), "jazzy".to_string())]),
            })
            .map_err(|e| err(e.to_string()))?;
        Ok(BagWriter {
            dir: dir.to_path_buf(),
            file_name,
            writer,
            topics: Vec::new(),
            first_time: None,
            last_time: 0,
        })
    }

    fn err(&self, reason: impl ToString) -> WriteError {
        WriteError {
            path: self.dir.clone(),
            reason: reason.to_string(),
        }
    }

    /// Writes one message on `topic` at `time` (nanoseconds; log and publish time alike).
    pub fn write<T: RosMessage>(
        &mut self,
        topic: &str,
        qos: RecordedQos,
        time: u64,
        message: &T,
    ) -> Result<(), WriteError> {
        let index = match self.topics.iter().position(|t| t.name == topic) {
            Some(i) => {
                if self.topics[i].type_name != T::ROS_NAME {
                    return Err(self.err(format!(
                        "topic {topic} already carries {}",
                        self.topics[i].type_name
                    )));
                }
                i
            }
            None => {
                let schema = self
                    .writer
                    .add_schema(T::ROS_NAME, "ros2msg", T::SCHEMA.as_bytes())
                    .map_err(|e| self.err(e))?;
                let metadata = BTreeMap::from([
                    ("offered_qos_profiles".to_string(), qos.yaml()),
                    ("topic_type_hash".to_string(), String::new()),
                ]);
                let channel = self
                    .writer
                    .add_channel(schema, topic, "cdr", &metadata)
                    .map_err(|e| self.err(e))?;
                self.topics.push(Topic {
                    name: topic.to_string(),
                    type_name: T::ROS_NAME,
                    qos,
                    channel,
                    count: 0,
                });
                self.topics.len() - 1
            }
        };
        // rosbags skips chunks whose log time is 0 in older versions: never write 0.
        let time = time.max(1);
        let header = MessageHeader {
            channel_id: self.topics[index].channel,
            sequence: 0,
            log_time: time,
            publish_time: time,
        };
        self.writer
            .write_to_known_channel(&header, &message.to_cdr())
            .map_err(|e| self.err(e))?;
        self.topics[index].count += 1;
        self.first_time = Some(self.first_time.map_or(time, |t| t.min(time)));
        self.last_time = self.last_time.max(time);
        Ok(())
    }

    /// Finishes the MCAP file (summary, indexes, statistics) and writes metadata.yaml.
    pub fn finish(mut self) -> Result<PathBuf, WriteError> {
        self.writer.finish().map_err(|e| self.err(e))?;
        let start = self.first_time.unwrap_or(0);
        let duration = self.last_time.saturating_sub(start);
        let total: u64 = self.topics.iter().map(|t| t.count).sum();
        let duration = Nanoseconds {
            nanoseconds: duration,
        };
        let starting_time = Epoch {
            nanoseconds_since_epoch: start,
        };
        let info = BagInfo {
            version: 8,
            storage_identifier: "mcap".into(),
            duration,
            starting_time: Some(starting_time),
            message_count: total,
            topics_with_message_count: self
                .topics
                .iter()
                .map(|t| TopicWithCount {
                    topic_metadata: TopicMetadata {
                        name: t.name.clone(),
                        type_name: t.type_name.into(),
                        serialization_format: "cdr".into(),
                        offered_qos_profiles: serde_yaml_ng::Value::String(t.qos.yaml()),
                        type_description_hash: String::new(),
                    },
                    message_count: t.count,
                })
                .collect(),
            compression_format: String::new(),
            compression_mode: String::new(),
            relative_file_paths: vec![self.file_name.clone()],
            files: vec![FileInfo {
                path: self.file_name.clone(),
                starting_time,
                duration,
                message_count: total,
            }],
            custom_data: None,
            ros_distro: Some("jazzy".into()),
        };
        let yaml = MetadataFile {
            rosbag2_bagfile_information: info,
        }
        .to_yaml();
        let path = self.dir.join("metadata.yaml");
        std::fs::write(&path, yaml).map_err(|e| self.err(e))?;
        Ok(self.dir.clone())
    }
}
