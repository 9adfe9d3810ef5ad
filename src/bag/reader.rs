//! Reading rosbag2 MCAP files robustly: chunked (uncompressed, lz4, zstd) or not, indexed or
//! not, whole or cut short.
//!
//! One linear pass over the file, which needs no summary or index, so a bag cut short by a
//! crash reads like any other up to the damage. Each chunk is decompressed and its CRC checked
//! before any of its messages is handed on: a corrupt chunk is skipped whole and the messages
//! lost are counted from the message indexes that follow it. A record that cannot be read
//! (the cut) ends the file with a warning; everything before it has been delivered.
//!
//! The pass borrows from the mapped file wherever it is regular (see [`plain_record`] and
//! [`borrowed_chunk`]): a clean file's messages reach the callback as slices of the map, never
//! copied. At the first record that is not plainly whole, or that needs the reader's own
//! bookkeeping (DataEnd, the footer), the mcap crate's reader takes over from that record in
//! the state it would have been in there, so damage reads exactly as that reader reads it.

use mcap::read::ChunkReader;
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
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
    on_message: impl FnMut(&ChannelInfo, u64, &[u8]) -> Result<(), String>,
) -> Result<FileReport, ReadError> {
    read_walked(path, on_message).map(|(report, _)| report)
}

/// [`read_file`], also telling how much of the file was read without copies.
fn read_walked(
    path: &Path,
    on_message: impl FnMut(&ChannelInfo, u64, &[u8]) -> Result<(), String>,
) -> Result<(FileReport, Walked), ReadError> {
    let map = map_mcap(path)?;
    let mut pass = Pass {
        report: FileReport {
            path: path.to_path_buf(),
            ..Default::default()
        },
        schemas: HashMap::new(),
        channels: summary_channels(&map),
        counting_lost: false,
        on_message,
        walked: Walked::default(),
    };
    let mut at = mcap::MAGIC.len();
    while let Some((opcode, body, next)) = plain_record(&map, at) {
        // A record that does not parse is left to the reader below, which reports it.
        let Ok(record) = mcap::parse_record(opcode, body) else {
            break;
        };
        pass.walked.plain_records += 1;
        if !pass.record(record)? {
            return Ok((pass.report, pass.walked));
        }
        at = next;
    }
    pass.resume(&map, at)?;
    Ok((pass.report, pass.walked))
}

/// MCAP's record framing: an opcode byte and the body's length as a u64.
const OPCODE_LEN_SIZE: usize = 9;

/// The record at `at` when it is plainly whole and needs none of the reader's bookkeeping:
/// (opcode, body, offset of the next record). None for DataEnd and the footer (their CRC
/// and end-magic state live in the reader), a length the reader would refuse (over the
/// file's size) or a record running past the end of the file: the reader takes those.
fn plain_record(map: &[u8], at: usize) -> Option<(u8, &[u8], usize)> {
    const DATA_END: u8 = 0x0F;
    const FOOTER: u8 = 0x02;
    // A length over the file's size (which the reader refuses) runs past its end too.
    let (opcode, body, next) = framed(map, at)?;
    (opcode != DATA_END && opcode != FOOTER).then_some((opcode, body, next))
}

/// The record framed at `at` in `buf` (opcode, body, offset of the next record), when its
/// framing and whole body are inside `buf`.
fn framed(buf: &[u8], at: usize) -> Option<(u8, &[u8], usize)> {
    let framing = buf.get(at..at.checked_add(OPCODE_LEN_SIZE)?)?;
    let len = usize::try_from(u64::from_le_bytes(framing[1..].try_into().ok()?)).ok()?;
    let start = at + OPCODE_LEN_SIZE;
    let end = start.checked_add(len)?;
    Some((framing[0], buf.get(start..end)?, end))
}

/// The records of an uncompressed chunk, borrowed from it, when the chunk is plainly whole:
/// its size as recorded, its CRC right (or 0, unrecorded, which the reader does not check),
/// and records that fill it exactly and each parse. None otherwise: [`ChunkReader`] then
/// decides, as it always has. What it would accept of a whole chunk is exactly this.
fn borrowed_chunk<'a>(
    header: &mcap::records::ChunkHeader,
    data: &'a [u8],
) -> Option<Vec<Record<'a>>> {
    if !header.compression.is_empty() || header.uncompressed_size != data.len() as u64 {
        return None;
    }
    if header.uncompressed_crc != 0 && crc32fast::hash(data) != header.uncompressed_crc {
        return None;
    }
    let mut records = Vec::new();
    let mut at = 0;
    while at < data.len() {
        let (opcode, body, next) = framed(data, at)?;
        records.push(mcap::parse_record(opcode, body).ok()?);
        at = next;
    }
    Some(records)
}

/// Maps the file at `path` and checks its MCAP magic, so that a file that is no bag at all is
/// refused up front rather than read as one cut short at its first byte.
fn map_mcap(path: &Path) -> Result<memmap2::Mmap, ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    // SAFETY: the map is read-only and lives only inside `read_file`. A bag file rewritten
    // in place underneath us by another process gives garbage records, which read as damage;
    // one truncated underneath us makes the pages past its new end unbacked, and reading
    // them raises SIGBUS, which kills the process (a recorder still writing a bag appends,
    // it does not truncate: replay only finished bags).
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io)?;
    if map.len() < mcap::MAGIC.len() || map[..mcap::MAGIC.len()] != *mcap::MAGIC {
        return Err(ReadError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    Ok(map)
}

/// The channels the summary declares, when the file has one (none when it is cut short or
/// was written without). Declaring every channel up front means messages after a corrupt
/// chunk that declared their channel are still placed.
fn summary_channels(map: &[u8]) -> HashMap<u16, Arc<ChannelInfo>> {
    let mut channels = HashMap::new();
    if let Ok(Some(summary)) = mcap::Summary::read(map) {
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
    channels
}

/// One linear pass over a file: what it has declared so far, what it found, and where the
/// messages go.
struct Pass<F> {
    report: FileReport,
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, Arc<ChannelInfo>>,
    /// Set by a corrupt chunk, so that the message indexes that follow it count what was
    /// lost; any other record but a message index ends them.
    counting_lost: bool,
    on_message: F,
    walked: Walked,
}

/// How much of a pass went without copies (for the tests: a clean file must go all the way).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
struct Walked {
    /// Top-level records taken straight from the map.
    plain_records: u64,
    /// Chunks whose records were borrowed from the map.
    borrowed_chunks: u64,
    /// Records handed to the mcap crate's reader (from the first irregular one on).
    resumed_records: u64,
}

/// Largest uncompressed chunk taken: rosbag2 writes chunks of a few MiB; 1 GiB is far past any.
const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// Whether a compressed chunk's recorded uncompressed size cannot be true: over
/// [`MAX_CHUNK_BYTES`], or more than lz4's and zstd's practical ratio (4096:1 here, with 1 MiB
/// of slack) above its compressed size. A flipped bit there made the decompressor ask for
/// terabytes and abort the process. (An uncompressed chunk's size is checked by the reader.)
fn implausible_size(uncompressed: u64, compressed: usize, compression: &str) -> bool {
    let compressed = compressed as u64;
    !compression.is_empty()
        && (uncompressed > MAX_CHUNK_BYTES
            || uncompressed > compressed.saturating_mul(4096) + (1 << 20))
}

impl<F: FnMut(&ChannelInfo, u64, &[u8]) -> Result<(), String>> Pass<F> {
    /// Handles one top-level record; false at the end of the data section (the summary that
    /// follows holds no messages).
    fn record(&mut self, record: Record) -> Result<bool, ReadError> {
        match record {
            Record::Chunk { header, data } => {
                self.counting_lost = false;
                if let Some(records) = borrowed_chunk(&header, &data) {
                    self.walked.borrowed_chunks += 1;
                    for inner in records {
                        self.chunk_record(inner)?;
                    }
                    return Ok(true);
                }
                // Decompress and check the whole chunk before trusting any of it; a size no
                // real chunk has is damage (the decompressor would try to allocate it).
                let records: Result<Vec<Record>, String> = if implausible_size(
                    header.uncompressed_size,
                    data.len(),
                    &header.compression,
                ) {
                    Err("implausible uncompressed size".into())
                } else {
                    ChunkReader::new(header, &data)
                        .map_err(|e| e.to_string())
                        .and_then(|r| r.collect::<Result<Vec<_>, _>>().map_err(|e| e.to_string()))
                };
                match records {
                    Err(_) => {
                        self.report.corrupt_chunks += 1;
                        self.counting_lost = true;
                    }
                    Ok(records) => {
                        for inner in records {
                            self.chunk_record(inner)?;
                        }
                    }
                }
            }
            Record::MessageIndex(index) if self.counting_lost => {
                self.report.lost_messages += index.records.len() as u64;
            }
            Record::Schema { header, .. } => {
                self.counting_lost = false;
                self.schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                self.counting_lost = false;
                declare(&mut self.channels, &self.schemas, c);
            }
            Record::Message { header, data } => {
                self.counting_lost = false;
                self.deliver(header.channel_id, header.log_time, &data)?
            }
            Record::DataEnd(_) => return Ok(false),
            _ => {}
        }
        Ok(true)
    }

    /// The rest of the file from offset `at`, a record boundary, through the mcap crate's
    /// reader: set up as a whole-file read is (the file's size as the length limit, chunks
    /// yielded whole, no end magic required) and in the state such a read is in between two
    /// ordinary records, so it reads from here exactly what it would have read reading it all.
    fn resume(&mut self, map: &[u8], at: usize) -> Result<(), ReadError> {
        let mut reader = LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_record_length_limit(map.len())
                .with_skip_start_magic(true)
                .with_skip_end_magic(true)
                .with_emit_chunks(true),
        );
        let mut rest = &map[at..];
        while let Some(event) = reader.next_event() {
            match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    let len = need.min(rest.len());
                    reader.insert(len).copy_from_slice(&rest[..len]);
                    reader.notify_read(len);
                    rest = &rest[len..];
                }
                Ok(LinearReadEvent::Record { data, opcode }) => {
                    match mcap::parse_record(opcode, data) {
                        Ok(record) => {
                            self.walked.resumed_records += 1;
                            if !self.record(record)? {
                                return Ok(());
                            }
                        }
                        // The cut: everything before it has been delivered.
                        Err(e) => {
                            self.report.cut_short = Some(e.to_string());
                            return Ok(());
                        }
                    }
                }
                Err(e) => {
                    self.report.cut_short = Some(e.to_string());
                    return Ok(());
                }
            }
        }
        Ok(())
    }

    /// Handles one record of a chunk that decompressed and passed its CRC. Unlike a
    /// top-level record it leaves the lost-message count alone: the chunk itself ended it.
    fn chunk_record(&mut self, record: Record) -> Result<(), ReadError> {
        match record {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => declare(&mut self.channels, &self.schemas, c),
            Record::Message { header, data } => {
                self.deliver(header.channel_id, header.log_time, &data)?
            }
            _ => {}
        }
        Ok(())
    }

    /// Hands a message of a declared channel to the callback and counts it; a message whose
    /// channel was never declared is counted as an orphan and skipped.
    fn deliver(&mut self, channel_id: u16, log_time: u64, data: &[u8]) -> Result<(), ReadError> {
        match self.channels.get(&channel_id) {
            Some(channel) => {
                (self.on_message)(channel, log_time, data).map_err(ReadError::Rejected)?;
                self.report.messages += 1;
            }
            None => self.report.orphan_messages += 1,
        }
        Ok(())
    }
}

/// Declares channel `c` with its schema's name, unless the summary (or an earlier record)
/// already did: the first declaration wins.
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

#[cfg(test)]
mod tests {
    use super::*;
    use mcap::records::MessageHeader;
    use mcap::{Compression, WriteOptions};
    use std::collections::BTreeMap;
    use std::io::Cursor;

    /// FNV-1a, 64 bit: a fixed digest (std's hashers may change between releases).
    fn fnv1a(bytes: &[u8]) -> u64 {
        bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
            (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
        })
    }

    /// A small bag written by the mcap crate: three channels, 300 messages in chunks of
    /// about 2 kB (so cuts and flips land in many chunks), with or without chunks and the
    /// summary. One compression thread: zstd's multi-threaded frames differ.
    fn bag(compression: Option<Compression>, chunked: bool, summary: bool) -> Vec<u8> {
        let options = WriteOptions::new()
            .compression(compression)
            .compression_threads(0)
            .chunk_size(Some(2000))
            .use_chunks(chunked)
            .emit_summary_records(summary)
            .emit_summary_offsets(summary)
            .emit_statistics(summary)
            .emit_chunk_indexes(summary);
        let mut w = options.create(Cursor::new(Vec::new())).unwrap();
        let mut ids = Vec::new();
        for (topic, ty) in [("/a", "p/msg/A"), ("/b", "p/msg/B"), ("/c", "p/msg/C")] {
            let schema = w.add_schema(ty, "ros2msg", ty.as_bytes()).unwrap();
            ids.push(
                w.add_channel(schema, topic, "cdr", &BTreeMap::new())
                    .unwrap(),
            );
        }
        for i in 0..300u32 {
            let header = MessageHeader {
                channel_id: ids[(i % 3) as usize],
                sequence: i,
                log_time: 1_000 + 7 * i as u64,
                publish_time: 1_000 + 7 * i as u64,
            };
            let payload: Vec<u8> = (0..(20 + i % 17)).map(|k| (i + k) as u8).collect();
            w.write_to_known_channel(&header, &payload).unwrap();
        }
        w.finish().unwrap();
        w.into_inner().into_inner()
    }

    /// The byte ranges of every chunk's uncompressed_size field and compressed records: MCAP
    /// records are an opcode byte and a u64 length after the 8-byte magic; a chunk (0x06)
    /// holds its start and end times, the size, a u32 CRC, the compression string (u32
    /// length first) and the records (u64 length first).
    fn fragile_chunk_fields(bytes: &[u8]) -> Vec<std::ops::Range<usize>> {
        let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap()) as usize;
        let u64_at = |i: usize| u64::from_le_bytes(bytes[i..i + 8].try_into().unwrap()) as usize;
        let mut out = Vec::new();
        let mut at = 8;
        while at + 9 <= bytes.len() {
            let len = u64_at(at + 1);
            if bytes[at] == 0x06 {
                out.push(at + 25..at + 33);
                let records = at + 37 + 4 + u32_at(at + 37) + 8;
                out.push(records..at + 9 + len);
            }
            at += 9 + len;
        }
        out
    }

    /// A whole bag is read from the map without copies up to its DataEnd, where the mcap
    /// reader takes the rest (DataEnd's CRC is its business); a compressed chunk goes through
    /// its ChunkReader; a cut hands over at the record it falls in. Each way, the messages
    /// are the same as the whole file's up to the damage.
    #[test]
    fn a_clean_bag_is_borrowed_from_the_map_up_to_its_data_end() {
        let dir = std::env::temp_dir().join(format!("map_scorer_walk_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bag.mcap");
        let read = |bytes: &[u8]| {
            std::fs::write(&path, bytes).unwrap();
            let mut seen = Vec::new();
            let (report, walked) = read_walked(&path, |c, t, data| {
                seen.push((c.topic.clone(), t, data.to_vec()));
                Ok(())
            })
            .unwrap();
            (report, walked, seen)
        };
        // Uncompressed, chunked and not: every message borrowed, one record resumed (DataEnd).
        for chunked in [true, false] {
            let (report, walked, seen) = read(&bag(None, chunked, true));
            assert_eq!((report.messages, report.cut_short.clone()), (300, None));
            assert_eq!(seen.len(), 300);
            assert_eq!(walked.resumed_records, 1, "chunked {chunked}: {walked:?}");
            assert!(walked.plain_records > 3, "{walked:?}");
            assert_eq!(walked.borrowed_chunks > 0, chunked, "{walked:?}");
        }
        // Compressed: the chunks are decompressed by ChunkReader, never borrowed.
        let (report, walked, _) = read(&bag(Some(Compression::Zstd), true, true));
        assert_eq!(report.messages, 300);
        assert_eq!(walked.borrowed_chunks, 0);
        // Cut inside the data: the messages before the cut, as a whole read delivers them.
        let whole = bag(None, true, false);
        let (_, _, all) = read(&whole);
        let (report, walked, seen) = read(&whole[..whole.len() / 2]);
        assert!(report.cut_short.is_some(), "{report:?}");
        assert!(walked.resumed_records <= 1, "{walked:?}");
        assert!(!seen.is_empty() && seen.len() < 300);
        assert_eq!(seen[..], all[..seen.len()]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A flipped byte in a compressed chunk's uncompressed_size is a corrupt chunk, counted,
    /// never an abort (such a flip made the decompressor ask for terabytes).
    #[test]
    fn flipped_bytes_in_compressed_chunks_are_counted_never_fatal() {
        let dir = std::env::temp_dir().join(format!("map_scorer_flip_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bag.mcap");
        for compression in [Compression::Zstd, Compression::Lz4] {
            let whole = bag(Some(compression), true, true);
            let fields = fragile_chunk_fields(&whole);
            assert!(!fields.is_empty());
            // The uncompressed_size fields (every other range; the compressed records between
            // them can still make the zstd decoder abort: see the known limitation above).
            let flips: Vec<usize> = fields.iter().step_by(2).flat_map(|r| r.clone()).collect();
            for at in flips {
                for mask in [0x5Au8, 0x80, 0xFF] {
                    let mut v = whole.clone();
                    v[at] ^= mask;
                    std::fs::write(&path, &v).unwrap();
                    let report =
                        read_file(&path, |_, _, _| Ok(())).expect("a damaged chunk is no error");
                    let whole_count = 300;
                    assert!(
                        report.corrupt_chunks > 0
                            || report.cut_short.is_some()
                            || report.messages == whole_count,
                        "{compression:?} flip {mask:#x} at {at}: {report:?}"
                    );
                }
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// What `read_file` makes of `bytes` (written to `path`), as text without the path: the
    /// messages delivered (a callback that refuses the 100th when `refuse`) and the report
    /// or the error.
    fn outcome(path: &Path, bytes: &[u8], refuse: bool) -> String {
        std::fs::write(path, bytes).unwrap();
        let mut out = String::new();
        let mut n = 0;
        let result = read_file(path, |c, t, data| {
            n += 1;
            if refuse && n == 100 {
                return Err(format!("refused {} at {t}", c.topic));
            }
            out += &format!("{c:?} {t} {data:?}\n");
            Ok(())
        });
        match result {
            Ok(mut report) => {
                report.path = PathBuf::new();
                out += &format!("{report:?}\n");
            }
            Err(ReadError::Io { .. }) => out += "io error\n",
            Err(ReadError::NotMcap { .. }) => out += "not mcap\n",
            Err(ReadError::Rejected(why)) => out += &format!("rejected: {why}\n"),
        }
        out
    }

    /// Pins what the reader recovers from whole, truncated, corrupted and refused bags of
    /// every storage variant, so that a restructuring of `read_file` is proven to recover
    /// exactly what it did (counts, cut reasons and every message delivered). The digest also
    /// depends on the mcap crate's writer bytes: should an mcap upgrade change it, check the
    /// reader against tests/python/test_replay_fixtures.py before pinning the new value.
    #[test]
    fn recovery_from_damaged_bags_is_pinned_to_its_digest() {
        let dir = std::env::temp_dir().join(format!("map_scorer_reader_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bag.mcap");
        let mut text = String::new();
        let (mut cut, mut corrupt, mut lost, mut orphans) = (0, 0, 0, 0);
        for compression in [None, Some(Compression::Zstd), Some(Compression::Lz4)] {
            for (chunked, summary) in [(true, true), (true, false), (false, true), (false, false)] {
                if !chunked && compression.is_some() {
                    continue;
                }
                let whole = bag(compression, chunked, summary);
                let mut variants: Vec<Vec<u8>> = vec![whole.clone()];
                // Cuts at 61 places, from inside the magic to just short of the end.
                for k in 0..=60 {
                    variants.push(whole[..(whole.len() - 1) * k / 60].to_vec());
                }
                // A byte flipped at 97 places (every record kind gets hit somewhere), but not
                // in a compressed chunk's uncompressed size (its own test below) or compressed
                // records: from some such flips the zstd/lz4 decoding inside the mcap crate
                // allocates terabytes and the process aborts (a known limitation, not what
                // this test pins).
                let sizes = fragile_chunk_fields(&whole);
                for k in 0..97 {
                    let mut v = whole.clone();
                    let mut at = 8 + (v.len() - 9) * k / 96;
                    while compression.is_some() && sizes.iter().any(|r| r.contains(&at)) {
                        at += 1;
                    }
                    v[at] ^= 0x5A;
                    variants.push(v);
                }
                for v in &variants {
                    text += &outcome(&path, v, false);
                }
                text += &outcome(&path, &whole, true);
                for v in &variants {
                    std::fs::write(&path, v).unwrap();
                    if let Ok(r) = read_file(&path, |_, _, _| Ok(())) {
                        cut += r.cut_short.is_some() as u64;
                        corrupt += r.corrupt_chunks;
                        lost += r.lost_messages;
                        orphans += r.orphan_messages;
                    }
                }
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
        // Every recovery path is exercised.
        assert!(
            cut > 0 && corrupt > 0 && lost > 0 && orphans > 0,
            "{cut} {corrupt} {lost} {orphans}"
        );
        assert_eq!(
            fnv1a(text.as_bytes()),
            17579933303470010137,
            "{} bytes",
            text.len()
        );
    }
}
