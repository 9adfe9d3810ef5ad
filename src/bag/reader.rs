//! Reading rosbag2 MCAP files robustly: chunked (uncompressed, lz4, zstd) or not, indexed or
//! not, whole or cut short.
//!
//! One linear pass over the file, which needs no summary or index, so a bag cut short by a
//! crash reads like any other up to the damage. Each chunk is decompressed and its CRC checked
//! before any of its messages is handed on: a corrupt chunk is skipped whole and the messages
//! lost are counted from the message indexes that follow it. A record that cannot be read
//! (the cut) ends the file with a warning; everything before it has been delivered.

use mcap::read::{ChunkReader, LinearReader, Options};
use mcap::records::Record;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A channel: a topic with its type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Topic name.
    pub topic: String,
    /// The schema name: the ROS type, `pkg/msg/Type`.
    pub type_name: String,
    /// Message encoding (`cdr` for ROS 2).
    pub encoding: String,
}

/// What reading one file found.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FileReport {
    /// The file.
    pub path: PathBuf,
    /// Messages delivered.
    pub messages: u64,
    /// Chunks that failed to decompress or failed their CRC, skipped.
    pub corrupt_chunks: u64,
    /// Messages in those chunks, where the file's message indexes tell.
    pub lost_messages: u64,
    /// Messages whose channel was never declared, skipped.
    pub orphan_messages: u64,
    /// Why reading stopped early (a bag cut short), if it did.
    pub cut_short: Option<String>,
}

/// A file that cannot be read at all.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// Missing or unreadable.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not MCAP.
    #[error("{path} is not an MCAP file (no MCAP magic at its start)")]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// The callback refused a message (e.g. a topic with an unexpected type).
    #[error("{0}")]
    Rejected(String),
}

/// Calls `on_message(channel, log_time, payload)` for every message that can be recovered
/// from the MCAP file at `path`, in file order. `on_message` may stop the read by returning
/// an error, which is passed back as [`ReadError::Rejected`].
pub fn read_file(
    path: &Path,
    mut on_message: impl FnMut(&ChannelInfo, u64, &[u8]) -> Result<(), String>,
) -> Result<FileReport, ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    // SAFETY: the map is read-only and lives only inside this function; a bag file changed
    // underneath us by another process would give garbage records, which read as damage.
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io)?;
    if map.len() < mcap::MAGIC.len() || map[..mcap::MAGIC.len()] != *mcap::MAGIC {
        return Err(ReadError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    let mut report = FileReport {
        path: path.to_path_buf(),
        ..Default::default()
    };
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: HashMap<u16, Arc<ChannelInfo>> = HashMap::new();
    // The summary, when the file has one, declares every channel up front: messages after a
    // corrupt chunk that declared their channel are still placed.
    if let Ok(Some(summary)) = mcap::Summary::read(&map) {
        for (id, channel) in &summary.channels {
            channels.insert(
                *id,
                Arc::new(ChannelInfo {
                    topic: channel.topic.clone(),
                    type_name: channel
                        .schema
                        .as_ref()
                        .map(|s| s.name.clone())
                        .unwrap_or_default(),
                    encoding: channel.message_encoding.clone(),
                }),
            );
        }
    }
    let reader =
        LinearReader::new_with_options(&map, Options::IgnoreEndMagic.into()).map_err(|e| {
            ReadError::Io {
                path: path.to_path_buf(),
                source: std::io::Error::other(e),
            }
        })?;
    // After a corrupt chunk, the message indexes that follow it count what was lost.
    let mut counting_lost = false;
    let mut deliver = |report: &mut FileReport,
                       channels: &HashMap<u16, Arc<ChannelInfo>>,
                       channel_id: u16,
                       log_time: u64,
                       data: &[u8]|
     -> Result<(), ReadError> {
        match channels.get(&channel_id) {
            Some(channel) => {
                on_message(channel, log_time, data).map_err(ReadError::Rejected)?;
                report.messages += 1;
            }
            None => report.orphan_messages += 1,
        }
        Ok(())
    };
    for record in reader {
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                report.cut_short = Some(e.to_string());
                break;
            }
        };
        match record {
            Record::Chunk { header, data } => {
                counting_lost = false;
                // Decompress and check the whole chunk before trusting any of it.
                let records: Result<Vec<Record>, String> = ChunkReader::new(header, &data)
                    .map_err(|e| e.to_string())
                    .and_then(|r| r.collect::<Result<Vec<_>, _>>().map_err(|e| e.to_string()));
                match records {
                    Err(_) => {
                        report.corrupt_chunks += 1;
                        counting_lost = true;
                    }
                    Ok(records) => {
                        for inner in records {
                            match inner {
                                Record::Schema { header, .. } => {
                                    schemas.insert(header.id, header.name);
                                }
                                Record::Channel(c) => {
                                    declare(&mut channels, &schemas, c);
                                }
                                Record::Message { header, data } => deliver(
                                    &mut report,
                                    &channels,
                                    header.channel_id,
                                    header.log_time,
                                    &data,
                                )?,
                                _ => {}
                            }
                        }
                    }
                }
            }
            Record::MessageIndex(index) if counting_lost => {
                report.lost_messages += index.records.len() as u64;
            }
            Record::Schema { header, .. } => {
                counting_lost = false;
                schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                counting_lost = false;
                declare(&mut channels, &schemas, c);
            }
            Record::Message { header, data } => {
                counting_lost = false;
                deliver(
                    &mut report,
                    &channels,
                    header.channel_id,
                    header.log_time,
                    &data,
                )?
            }
            Record::DataEnd(_) => break,
            _ => {}
        }
    }
    Ok(report)
}

fn declare(
    channels: &mut HashMap<u16, Arc<ChannelInfo>>,
    schemas: &HashMap<u16, String>,
    c: mcap::records::Channel,
) {
    channels.entry(c.id).or_insert_with(|| {
        Arc::new(ChannelInfo {
            topic: c.topic,
            type_name: schemas.get(&c.schema_id).cloned().unwrap_or_default(),
            encoding: c.message_encoding,
        })
    });
}
