//! `DIR/snapshot.bin`: what the core merged from a set of completed sessions
//! ([`crate::core::MergedParts`]), so that an open merges only the sessions stored since
//! instead of decoding and merging every one (a year of daily drives over a 100k-landmark
//! map: ~45 s from the records, under 2 s from a snapshot).
//!
//! A snapshot is a cache, never the truth: the sessions are. It names exactly the session
//! files it covers, each by its session id, its kind (record or JSON), its length and its
//! CRC-32 (a record's from its header; a JSON file's over its bytes), and it records the
//! parameters and the landmark ids (in table order) it was merged with. The store uses it
//! only when all of that still holds ([`super::StateStore::load_for_restore`]); otherwise
//! it is ignored, with a warning, and the core is rebuilt from the sessions.
//!
//! Layout: the 20-byte header of the records ([`super::record`]: magic `MSSN`, the layout
//! version, the payload length, the payload's CRC-32), then the payload, byte-oriented for
//! decoding speed (LEB128 varints, zigzag deltas; an accumulator's detected bins as a bitmap
//! and their f32 ranges and swept-bin words raw, since merged over many sessions they are
//! nearly all marked and their maxima leave little to predict): the parameters' bit patterns, the landmark ids, the
//! entries skipped, the summed data quality, the sessions, the trail cells, then the
//! per-landmark sections (exposure, evidence, totals) in blocks of [`BLOCK`] landmarks,
//! each prefixed by its byte length so that blocks encode and decode on every core. Every
//! value reads back bit for bit; the decoder is bounds-checked and never panics.

use super::bits::BitError;
use super::record::{frame, quality_from, unframe, RecordError};
use super::RecordedParams;
use crate::core::bins::{BinSet, DetectedBins};
use crate::core::evidence::EvidenceHistory;
use crate::core::exposure::{ExposureHistory, SessionKey};
use crate::core::trail_cells::TrailCells;
use crate::core::{
    AssociationSource, LandmarkAccumulator, MergedParts, MergedView, SensorModel, SessionId,
};

/// The first bytes of a snapshot file.
pub const MAGIC: [u8; 4] = *b"MSSN";
/// The layout this module writes.
pub const SNAPSHOT_VERSION: u32 = 4;
/// Landmarks per block of a per-landmark section.
pub const BLOCK: usize = 4096;

/// A session file as a snapshot names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileStamp {
    /// Its length in bytes.
    pub len: u64,
    /// The record's payload CRC-32 (from its header).
    pub crc: u32,
}

/// A decoded snapshot.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// The parameters it was merged with.
    pub params: RecordedParams,
    /// The landmark table's ids, in index order, when it was merged.
    pub landmark_ids: Vec<u64>,
    /// Accumulator entries of the covered sessions whose id the table did not hold.
    pub skipped: u64,
    /// The covered sessions, by handle (the histories' order), with their files.
    pub sessions: Vec<(SessionId, FileStamp)>,
    /// What they merged into.
    pub parts: MergedParts,
}

/// What a snapshot is written from.
#[derive(Debug, Clone, Copy)]
pub struct SnapshotSource<'a> {
    /// The parameters in force.
    pub params: &'a RecordedParams,
    /// The landmark ids in index order.
    pub landmark_ids: &'a [u64],
    /// Entries skipped.
    pub skipped: u64,
    /// Each covered session's file, by handle (the order of `merged`'s histories).
    pub files: &'a [FileStamp],
    /// The merged state.
    pub merged: MergedView<'a>,
}

/// The recorded parameters that are not numbers: the sensors alone (a JSON array) while the
/// association source is the localiser's, as every snapshot had them before there was a
/// choice; an object of both otherwise.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(untagged)]
enum Shapes {
    Sensors(Vec<SensorModel>),
    WithSource {
        sensors: Vec<SensorModel>,
        association_source: AssociationSource,
    },
}

/// The snapshot file's bytes.
pub fn encode(s: &SnapshotSource) -> Vec<u8> {
    let mut w = Vec::new();
    for (_, v) in s.params.numbers() {
        w.extend_from_slice(&v.to_bits().to_le_bytes());
    }
    // The sensors (and the association source, when not the localiser's) as state.json
    // records them (JSON: a handful of names and numbers).
    let shapes = if s.params.association_source.is_localiser() {
        Shapes::Sensors(s.params.sensors.clone())
    } else {
        Shapes::WithSource {
            sensors: s.params.sensors.clone(),
            association_source: s.params.association_source,
        }
    };
    let sensors = serde_json::to_vec(&shapes).expect("plain data serialises");
    varint(&mut w, sensors.len() as u64);
    w.extend_from_slice(&sensors);
    put_deltas(&mut w, s.landmark_ids.iter().copied());
    varint(&mut w, s.skipped);
    for (_, v) in s.merged.quality_total.reasons() {
        varint(&mut w, v);
    }
    let (keys, last_match, misses) = s.merged.exposure.parts();
    varint(&mut w, keys.len() as u64);
    let mut prev = 0i64;
    // A key's name: the source, or `source NUL vehicle` (see SessionKey), so layout 1
    // holds vehicles as they are.
    for ((stamp, name), file) in keys.iter().zip(s.files) {
        varint(&mut w, zigzag(stamp.wrapping_sub(prev)));
        prev = *stamp;
        varint(&mut w, name.len() as u64);
        w.extend_from_slice(name.as_bytes());
        varint(&mut w, file.len);
        w.extend_from_slice(&file.crc.to_le_bytes());
    }
    let cells = s.merged.trail_cells;
    let (cell_keys, points, skipped) = cells.parts();
    w.extend_from_slice(&cells.cell_m().to_bits().to_le_bytes());
    varint(&mut w, points);
    varint(&mut w, skipped);
    put_deltas(&mut w, cell_keys.iter().copied());
    let exposure: Vec<(u32, &Vec<u32>)> = last_match.iter().copied().zip(misses).collect();
    put_blocks(&mut w, &exposure, |w, (last, misses)| {
        varint(w, last.wrapping_add(1) as u64);
        varint(w, misses.len() as u64);
        for &m in *misses {
            varint(w, m as u64);
        }
    });
    put_blocks(&mut w, s.merged.evidence.parts().1, |w, list| {
        varint(w, list.len() as u64);
        let mut prev = 0u32;
        for &(h, n, k) in list {
            varint(w, zigzag(h as i64 - prev as i64));
            prev = h;
            varint(w, n as u64);
            varint(w, k as u64);
        }
    });
    put_blocks(&mut w, s.merged.totals, put_accumulator);
    // The sightings, by the session's position in the key list above.
    let position: std::collections::HashMap<&SessionKey, usize> =
        keys.iter().enumerate().map(|(i, k)| (k, i)).collect();
    varint(&mut w, s.merged.sightings.len() as u64);
    for (key, sightings) in s.merged.sightings {
        let at = position.get(key).copied().unwrap_or(keys.len());
        varint(&mut w, at as u64);
        let bytes = super::sightings::to_bytes(sightings);
        varint(&mut w, bytes.len() as u64);
        w.extend_from_slice(&bytes);
    }
    frame(MAGIC, SNAPSHOT_VERSION, &w)
}

/// A snapshot from a file's bytes.
pub fn decode(bytes: &[u8]) -> Result<Snapshot, RecordError> {
    let (version, _, payload) = unframe(MAGIC, bytes)?;
    if version != SNAPSHOT_VERSION {
        return Err(RecordError::Version(version));
    }
    Ok(decode_payload(payload)?)
}

fn decode_payload(payload: &[u8]) -> Result<Snapshot, BitError> {
    let mut r = Reader { data: payload };
    let mut p = [0f64; 6];
    for v in &mut p {
        *v = f64::from_bits(r.u64_le()?);
    }
    let params = RecordedParams {
        bearing_bin_deg: p[0],
        trajectory_radius_m: p[1],
        neighbour_radius_m: p[2],
        trail_spacing_m: p[3],
        observe_gap_s: p[4],
        match_pose_tolerance_s: p[5],
        sensors: Vec::new(),
        association_source: AssociationSource::Localiser,
    };
    let len = r.count()?;
    let shapes: Shapes =
        serde_json::from_slice(r.take(len)?).map_err(|_| BitError::Invalid("sensors"))?;
    let params = match shapes {
        Shapes::Sensors(sensors) => RecordedParams { sensors, ..params },
        Shapes::WithSource {
            sensors,
            association_source,
        } => RecordedParams {
            sensors,
            association_source,
            ..params
        },
    };
    let landmark_ids = get_deltas(&mut r)?;
    let skipped = r.varint()?;
    let mut q = [0u64; 10];
    for v in &mut q {
        *v = r.varint()?;
    }
    let quality_total = quality_from(q);
    let n = r.count()?;
    let mut sessions = Vec::with_capacity(n);
    let mut keys: Vec<SessionKey> = Vec::with_capacity(n);
    let mut prev = 0i64;
    for _ in 0..n {
        let stamp = prev.wrapping_add(unzigzag(r.varint()?));
        prev = stamp;
        let len = r.count()?;
        let name = String::from_utf8(r.take(len)?.to_vec())
            .map_err(|_| BitError::Invalid("session source"))?;
        let file = FileStamp {
            len: r.varint()?,
            crc: u32::from_le_bytes(r.take(4)?.try_into().expect("4 bytes")),
        };
        let key = (stamp, name);
        sessions.push((SessionId::from_key(&key), file));
        keys.push(key);
    }
    let cell = f64::from_bits(r.u64_le()?);
    let points = r.varint()?;
    let cells_skipped = r.varint()?;
    let cell_keys = get_deltas(&mut r)?;
    let trail_cells = TrailCells::from_parts(cell, cell_keys, points, cells_skipped)
        .ok_or(BitError::Invalid("trail cells"))?;
    let exposure = get_blocks(&mut r, |r| {
        let last = (r.varint()? as u32).wrapping_sub(1);
        let len = r.count()?;
        let misses = (0..len).map(|_| r.u32()).collect::<Result<Vec<u32>, _>>()?;
        Ok((last, misses))
    })?;
    let (last_match, misses) = exposure.into_iter().unzip();
    let exposure =
        ExposureHistory::from_parts(keys.clone(), last_match, misses).map_err(BitError::Invalid)?;
    let per_landmark = get_blocks(&mut r, |r| {
        let len = r.count()?;
        let mut list = Vec::with_capacity(len);
        let mut prev = 0i64;
        for _ in 0..len {
            let h = prev.wrapping_add(unzigzag(r.varint()?));
            prev = h;
            let h = u32::try_from(h).map_err(|_| BitError::Invalid("session handle"))?;
            list.push((h, r.u32()?, r.u32()?));
        }
        Ok(list)
    })?;
    let totals = get_blocks(&mut r, get_accumulator)?;
    let n = r.count()?;
    let mut sightings = std::collections::BTreeMap::new();
    for _ in 0..n {
        let at = r.varint()?;
        let key = keys
            .get(usize::try_from(at).unwrap_or(usize::MAX))
            .ok_or(BitError::Invalid("sightings of a session not listed"))?
            .clone();
        let len = r.count()?;
        sightings.insert(key, super::sightings::from_bytes(r.take(len)?)?);
    }
    let evidence = EvidenceHistory::from_parts(keys, per_landmark).map_err(BitError::Invalid)?;
    if !r.data.is_empty() {
        return Err(BitError::Invalid("trailing data after the snapshot"));
    }
    Ok(Snapshot {
        params,
        landmark_ids,
        skipped,
        sessions,
        parts: MergedParts {
            totals,
            quality_total,
            trail_cells,
            exposure,
            evidence,
            sightings,
        },
    })
}

fn put_accumulator(w: &mut Vec<u8>, acc: &LandmarkAccumulator) {
    varint(w, acc.detections);
    varint(w, acc.distance_observed_um);
    varint(w, acc.sessions_observed as u64);
    varint(w, acc.sessions_exposed as u64);
    // Merged over many sessions the detected bins are nearly all marked: a bitmap up to the
    // last one, then each range's bits raw (a max over passes leaves little to predict).
    let last = acc
        .detected
        .iter()
        .last()
        .map_or(0, |(bin, _)| bin as usize + 1);
    let mut bitmap = vec![0u8; last.div_ceil(8)];
    for (bin, _) in acc.detected.iter() {
        bitmap[bin as usize / 8] |= 1 << (bin % 8);
    }
    varint(w, bitmap.len() as u64);
    w.extend_from_slice(&bitmap);
    for (_, range) in acc.detected.iter() {
        w.extend_from_slice(&range.to_bits().to_le_bytes());
    }
    let words = acc.possible.words();
    varint(w, words.len() as u64);
    for word in words {
        w.extend_from_slice(&word.to_le_bytes());
    }
}

fn get_accumulator(r: &mut Reader) -> Result<LandmarkAccumulator, BitError> {
    let detections = r.varint()?;
    let distance_observed_um = r.varint()?;
    let sessions_observed = r.u32()?;
    let sessions_exposed = r.u32()?;
    let bytes = r.count()?;
    if bytes > (u16::MAX as usize + 1) / 8 {
        return Err(BitError::Invalid("detected bin bitmap"));
    }
    let bitmap = r.take(bytes)?;
    let len: usize = bitmap.iter().map(|b| b.count_ones() as usize).sum();
    let ranges = r.take(len * 4)?;
    let mut pairs = Vec::with_capacity(len);
    let mut ranges = ranges.chunks_exact(4);
    for (i, &byte) in bitmap.iter().enumerate() {
        let mut b = byte;
        while b != 0 {
            let bin = (i * 8 + b.trailing_zeros() as usize) as u16;
            b &= b - 1;
            let bits = u32::from_le_bytes(
                ranges
                    .next()
                    .expect("one per bit")
                    .try_into()
                    .expect("4 bytes"),
            );
            pairs.push((bin, f32::from_bits(bits)));
        }
    }
    let detected =
        DetectedBins::from_sorted(pairs).ok_or(BitError::Invalid("detected bin order"))?;
    let words = r.count()?;
    let words = r
        .take(
            words
                .checked_mul(8)
                .ok_or(BitError::Invalid("swept word count"))?,
        )?
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    Ok(LandmarkAccumulator {
        detections,
        detected,
        possible: BinSet::from_words(words),
        distance_observed_um,
        sessions_observed,
        sessions_exposed,
    })
}

fn varint(w: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        w.push(v as u8 | 0x80);
        v >>= 7;
    }
    w.push(v as u8);
}

fn zigzag(v: i64) -> u64 {
    super::bits::zigzag(v)
}

fn unzigzag(v: u64) -> i64 {
    super::bits::unzigzag(v)
}

/// A count, then each value as the zigzag delta from the one before.
fn put_deltas(w: &mut Vec<u8>, values: impl ExactSizeIterator<Item = u64>) {
    varint(w, values.len() as u64);
    let mut prev = 0u64;
    for v in values {
        varint(w, zigzag(v.wrapping_sub(prev) as i64));
        prev = v;
    }
}

fn get_deltas(r: &mut Reader) -> Result<Vec<u64>, BitError> {
    let n = r.count()?;
    let mut out = Vec::with_capacity(n);
    let mut prev = 0u64;
    for _ in 0..n {
        prev = prev.wrapping_add(unzigzag(r.varint()?) as u64);
        out.push(prev);
    }
    Ok(out)
}

/// The item count, then blocks of [`BLOCK`] items, each its byte length and its bytes,
/// encoded on every core.
fn put_blocks<T: Sync>(w: &mut Vec<u8>, items: &[T], put: impl Fn(&mut Vec<u8>, &T) + Sync) {
    let encode = |chunk: &[T]| {
        let mut out = Vec::new();
        for item in chunk {
            put(&mut out, item);
        }
        out
    };
    let blocks: Vec<Vec<u8>> = parallel_map(items.chunks(BLOCK).collect(), |c| encode(c));
    varint(w, items.len() as u64);
    for block in blocks {
        varint(w, block.len() as u64);
        w.extend_from_slice(&block);
    }
}

fn get_blocks<T: Send>(
    r: &mut Reader,
    get: impl Fn(&mut Reader) -> Result<T, BitError> + Sync,
) -> Result<Vec<T>, BitError> {
    let n = r.count()?;
    let mut blocks = Vec::with_capacity(n.div_ceil(BLOCK));
    for start in (0..n).step_by(BLOCK) {
        let len = r.count()?;
        blocks.push(((n - start).min(BLOCK), r.take(len)?));
    }
    let decoded = parallel_map(blocks, |&(count, data)| {
        let mut r = Reader { data };
        let items = (0..count)
            .map(|_| get(&mut r))
            .collect::<Result<Vec<T>, _>>()?;
        if !r.data.is_empty() {
            return Err(BitError::Invalid("trailing data in a block"));
        }
        Ok(items)
    });
    let mut out = Vec::with_capacity(n);
    for block in decoded {
        out.extend(block?);
    }
    Ok(out)
}

/// `f` of each item, on every core, in order.
pub(super) fn parallel_map<I: Sync, O: Send>(items: Vec<I>, f: impl Fn(&I) -> O + Sync) -> Vec<O> {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(items.len());
    if threads <= 1 {
        return items.iter().map(f).collect();
    }
    // Interleaved so that each thread takes a share of large and small items alike.
    let (f, items) = (&f, &items);
    let mut slots: Vec<Option<O>> = (0..items.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                scope.spawn(move || {
                    (t..items.len())
                        .step_by(threads)
                        .map(|i| (i, f(&items[i])))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for handle in handles {
            for (i, out) in handle.join().expect("a store thread panicked") {
                slots[i] = Some(out);
            }
        }
    });
    slots
        .into_iter()
        .map(|o| o.expect("every item mapped"))
        .collect()
}

/// A bounds-checked byte reader.
struct Reader<'a> {
    data: &'a [u8],
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], BitError> {
        if n > self.data.len() {
            return Err(BitError::Truncated);
        }
        let (head, tail) = self.data.split_at(n);
        self.data = tail;
        Ok(head)
    }

    fn u8(&mut self) -> Result<u8, BitError> {
        Ok(self.take(1)?[0])
    }

    fn u64_le(&mut self) -> Result<u64, BitError> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }

    fn varint(&mut self) -> Result<u64, BitError> {
        // Most values are one byte.
        if let Some(&b) = self.data.first() {
            if b < 0x80 {
                self.data = &self.data[1..];
                return Ok(b as u64);
            }
        }
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let b = self.u8()?;
            if shift == 63 && b > 1 {
                return Err(BitError::Invalid("varint"));
            }
            v |= ((b & 0x7f) as u64) << shift;
            if b & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err(BitError::Invalid("varint"))
    }

    fn u32(&mut self) -> Result<u32, BitError> {
        u32::try_from(self.varint()?).map_err(|_| BitError::Invalid("a 32-bit count"))
    }

    /// A count of items each taking at least one byte: refused when more than the bytes
    /// left, so that damaged data never makes a huge allocation.
    fn count(&mut self) -> Result<usize, BitError> {
        let n = self.varint()?;
        if n > self.data.len() as u64 {
            return Err(BitError::Invalid("count"));
        }
        Ok(n as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{
        Core, CoreParams, DataQuality, LandmarkClass, LandmarkInfo, SessionCounts, SessionRecord,
    };

    fn core() -> Core {
        let landmarks: Vec<LandmarkInfo> = (0..5u64)
            .map(|i| LandmarkInfo {
                id: 10 + i,
                class: LandmarkClass::Pole,
                position: [i as f64, 0.0, 0.0],
                in_latest_map: true,
                map_stamp: None,
            })
            .collect();
        let records: Vec<SessionRecord> = (0..3i64)
            .map(|s| {
                let mut acc = LandmarkAccumulator {
                    detections: 3 + s as u64,
                    distance_observed_um: 1 << 40,
                    sessions_observed: 1,
                    sessions_exposed: 1,
                    ..Default::default()
                };
                acc.detected.record(359, f32::NAN);
                acc.detected.record(s as u16, -0.0);
                acc.detected.record(100, 1.0 / 3.0);
                acc.possible.mark_span(350, 20, 360);
                SessionRecord {
                    id: SessionId::new(format!("é{s}"), -s * 1000, ""),
                    last_stamp: 0,
                    distance_m: 1.0,
                    counts: SessionCounts::default(),
                    quality: DataQuality {
                        late_scan: s as u64,
                        ..Default::default()
                    },
                    trail: vec![[0.5, -0.25 * s as f64], [f64::NAN, 1.0]],
                    landmarks: vec![(11, acc.clone()), (14, acc), (99, Default::default())],
                    evidence: vec![(10, 7, s as u32), (14, 1 << 20, 0)],
                    sightings: Default::default(),
                }
            })
            .collect();
        Core::restore(CoreParams::default(), landmarks, &records)
            .unwrap()
            .0
    }

    fn bytes(core: &Core) -> Vec<u8> {
        let files: Vec<FileStamp> = (0..3)
            .map(|i| FileStamp {
                len: 1000 + i,
                crc: 0xdead_beef,
            })
            .collect();
        let ids: Vec<u64> = core.landmarks().iter().map(|l| l.id).collect();
        encode(&SnapshotSource {
            params: &RecordedParams::from_core(core.params()),
            landmark_ids: &ids,
            skipped: 3,
            files: &files,
            merged: core.merged(),
        })
    }

    #[test]
    fn a_snapshot_round_trips_bit_for_bit() {
        let core = core();
        let snapshot = decode(&bytes(&core)).unwrap();
        assert_eq!(
            format!("{:?}", snapshot.parts),
            format!("{:?}", core.merged().to_parts())
        );
        assert_eq!(snapshot.skipped, 3);
        assert_eq!(snapshot.landmark_ids, vec![10, 11, 12, 13, 14]);
        assert_eq!(snapshot.sessions.len(), 3);
        assert_eq!(snapshot.sessions[1].1.len, 1001);
        assert_eq!(
            snapshot.params,
            RecordedParams::from_core(&CoreParams::default())
        );
    }

    #[test]
    fn damaged_bytes_are_an_error_never_a_panic() {
        let whole = bytes(&core());
        for cut in 0..whole.len() {
            assert!(decode(&whole[..cut]).is_err(), "cut at {cut}");
        }
        for at in 0..whole.len() {
            let mut flipped = whole.clone();
            flipped[at] ^= 0x21;
            assert!(decode(&flipped).is_err(), "flip at {at}");
            // And the payload decoder alone, past the checksum.
            let _ = decode_payload(&flipped[super::super::record::HEADER_LEN..]);
        }
        let payload = &whole[super::super::record::HEADER_LEN..];
        for cut in 0..payload.len() {
            assert!(decode_payload(&payload[..cut]).is_err());
        }
    }
}
