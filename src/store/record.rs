//! The binary session record: one completed [`SessionRecord`], exactly.
//!
//! JSON spent ~1.8 KB per landmark and session (the bearing bins as `[bin, range]` text);
//! this spends a tenth of that and decodes without parsing text. Exact is the rule: every
//! value reads back bit for bit (floats as their bit patterns, never through decimal), so a
//! core restored from records is the core that wrote them. How each part is coded, and why:
//!
//! - Integers (counts, ids as deltas from the previous entry's, bins as gaps) in adaptive
//!   Rice codes, one state per field ([`super::bits`]): no field needs a fixed width.
//! - Max ranges (f32): the core keeps them as multiples of 2^-10 m
//!   ([`crate::core::bins::quantise_range`]), so a record whose ranges all are (every one
//!   written since) stores each as its count of quanta, predicted linearly from the two
//!   previous bins' counts (neighbouring bins see nearly the same range), the residual
//!   Rice-coded: ~8 bits a bin, mostly the jitter of where a scan fell inside its bin, and
//!   still the largest part of a record. A record holding any other range (an
//!   accumulator built outside the core) stores every range's f32 bit pattern the same way
//!   (for floats of one sign the pattern is monotonic in the value): ~17 bits a bin. One
//!   flag bit before the landmarks says which.
//! - Trail points (f64, not quantised in memory, so no quantisation here): each point
//!   predicted from the two before it by repeating their step turned and scaled as the step
//!   before turned into it (`p + d1 * d1 / d0` in complex numbers: a straight line or an arc
//!   at constant spacing continues exactly), in f64 +, -, *, / only (exact IEEE arithmetic,
//!   the same on every platform, so the decoder predicts the same bits); the difference of
//!   the bit patterns is Rice-coded. A linear prediction (`2 p[i-1] - p[i-2]`) would leave
//!   ~40 bits a coordinate on every curve.
//! - Swept-bin sets as run lengths over their words (the word count is kept: it is what
//!   [`crate::core::bins::BinSet::fits`] checks).
//!
//! File layout: a 20-byte header (magic `MSSR`, the format version that defined the layout
//! (u32 LE), the payload length (u64 LE), the CRC-32 of the payload (u32 LE)), then the
//! payload. A truncated or damaged file fails the length or checksum check and is reported
//! as such, before any decoding; the decoder itself is bounds-checked and never panics.

use super::bits::{Adaptive, BitError, BitReader, BitWriter};
use crate::core::bins::{BinSet, DetectedBins, RANGE_QUANTA_PER_M};
use crate::core::{DataQuality, LandmarkAccumulator, SessionCounts, SessionId, SessionRecord};

/// The first bytes of a record file.
pub const MAGIC: [u8; 4] = *b"MSSR";
/// The layout this module reads and writes, named by the state format that defined it (a
/// later format that keeps the records' layout keeps this number).
pub const RECORD_VERSION: u32 = 7;

/// Header bytes: magic, version, payload length, CRC-32.
pub const HEADER_LEN: usize = 20;

/// Why bytes are not a record.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RecordError {
    /// Not a record file at all.
    #[error("not a map_scorer binary file (magic {0:02x?})")]
    Magic([u8; 4]),
    /// A layout this build does not know.
    #[error("binary layout of format {0}, which this build does not read")]
    Version(u32),
    /// Shorter or longer than its header says.
    #[error("truncated: the header promises {promised} payload bytes, the file holds {found}")]
    Length {
        /// Bytes the header names.
        promised: u64,
        /// Bytes there.
        found: u64,
    },
    /// The checksum does not match.
    #[error("checksum mismatch (stored {stored:08x}, computed {computed:08x})")]
    Checksum {
        /// In the header.
        stored: u32,
        /// Of the payload found.
        computed: u32,
    },
    /// The payload does not decode.
    #[error("payload: {0}")]
    Payload(#[from] BitError),
}

/// The header of `payload` followed by it, for a file of `magic`.
pub(super) fn frame(magic: [u8; 4], version: u32, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&magic);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// The checked payload of a framed file; its version and stored CRC.
pub(super) fn unframe(magic: [u8; 4], bytes: &[u8]) -> Result<(u32, u32, &[u8]), RecordError> {
    if bytes.len() < HEADER_LEN {
        return Err(RecordError::Length {
            promised: HEADER_LEN as u64,
            found: bytes.len() as u64,
        });
    }
    let found_magic: [u8; 4] = bytes[0..4].try_into().expect("4 bytes");
    if found_magic != magic {
        return Err(RecordError::Magic(found_magic));
    }
    let version = u32::from_le_bytes(bytes[4..8].try_into().expect("4 bytes"));
    let promised = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes"));
    let stored = u32::from_le_bytes(bytes[16..20].try_into().expect("4 bytes"));
    let payload = &bytes[HEADER_LEN..];
    if promised != payload.len() as u64 {
        return Err(RecordError::Length {
            promised,
            found: payload.len() as u64,
        });
    }
    let computed = crc32fast::hash(payload);
    if computed != stored {
        return Err(RecordError::Checksum { stored, computed });
    }
    Ok((version, stored, payload))
}

/// One adaptive code per field.
#[derive(Default)]
struct Contexts {
    trail: [Adaptive; 2],
    id: Adaptive,
    detections: Adaptive,
    distance: Adaptive,
    bins: Adaptive,
    first_bin: Adaptive,
    gap: Adaptive,
    second_range: Adaptive,
    range: Adaptive,
    run: Adaptive,
    evidence_id: Adaptive,
    in_reach: Adaptive,
    matched: Adaptive,
    sightings: super::sightings::SightingContexts,
}

/// The record as a file's bytes.
pub fn encode(record: &SessionRecord) -> Vec<u8> {
    frame(MAGIC, RECORD_VERSION, &encode_payload(record))
}

/// A record from a file's bytes.
pub fn decode(bytes: &[u8]) -> Result<SessionRecord, RecordError> {
    decode_with_crc(bytes).map(|(record, _)| record)
}

/// A record from a file's bytes, with the CRC-32 its header holds.
pub fn decode_with_crc(bytes: &[u8]) -> Result<(SessionRecord, u32), RecordError> {
    let (version, crc, payload) = unframe(MAGIC, bytes)?;
    if version != RECORD_VERSION {
        return Err(RecordError::Version(version));
    }
    Ok((decode_payload(payload)?, crc))
}

/// Range quanta above this are not coded as quanta (no kept range comes near: 2^40 quanta
/// is a billion metres), so a count and the prediction residuals stay far inside i64.
const MAX_QUANTA: i64 = 1 << 40;

/// `range` as a count of 2^-10 m quanta, when it is one exactly (reads back bit for bit).
fn quanta(range: f32) -> Option<i64> {
    let scaled = range as f64 * RANGE_QUANTA_PER_M;
    if !(0.0..=MAX_QUANTA as f64).contains(&scaled) || scaled.fract() != 0.0 {
        return None;
    }
    let k = scaled as i64;
    (from_quanta(k).to_bits() == range.to_bits()).then_some(k)
}

/// The range `k` quanta make (exact: k < 2^40, and a power-of-two divisor).
fn from_quanta(k: i64) -> f32 {
    (k as f64 / RANGE_QUANTA_PER_M) as f32
}

fn encode_payload(r: &SessionRecord) -> Vec<u8> {
    let mut w = BitWriter::new();
    let mut c = Contexts::default();
    put_bytes(&mut w, r.id.source.as_bytes());
    put_bytes(&mut w, r.id.vehicle.as_bytes());
    w.put(r.id.first_stamp as u64, 64);
    w.gamma(super::bits::zigzag(
        r.last_stamp.wrapping_sub(r.id.first_stamp),
    ));
    w.put(r.distance_m.to_bits(), 64);
    for v in counts(&r.counts) {
        w.gamma(v);
    }
    for (_, v) in r.quality.reasons() {
        w.gamma(v);
    }
    put_trail(&mut w, &mut c, &r.trail);
    let as_quanta = r.landmarks.iter().all(|(_, acc)| {
        acc.detected
            .iter()
            .all(|(_, range)| quanta(range).is_some())
    });
    w.put(as_quanta as u64, 1);
    w.gamma(r.landmarks.len() as u64);
    let mut prev_id = 0u64;
    for (id, acc) in &r.landmarks {
        w.rice_signed(&mut c.id, id.wrapping_sub(prev_id) as i64);
        prev_id = *id;
        put_accumulator(&mut w, &mut c, acc, as_quanta);
    }
    w.gamma(r.evidence.len() as u64);
    let mut prev_id = 0u64;
    for &(id, in_reach, matched) in &r.evidence {
        w.rice_signed(&mut c.evidence_id, id.wrapping_sub(prev_id) as i64);
        prev_id = id;
        w.rice(&mut c.in_reach, in_reach as u64);
        w.rice(&mut c.matched, matched as u64);
    }
    super::sightings::put(&mut w, &mut c.sightings, &r.sightings);
    w.finish()
}

/// The payload of a record.
fn decode_payload(payload: &[u8]) -> Result<SessionRecord, BitError> {
    let mut r = BitReader::new(payload);
    let mut c = Contexts::default();
    let source = String::from_utf8(get_bytes(&mut r)?).map_err(|_| BitError::Invalid("source"))?;
    let vehicle =
        String::from_utf8(get_bytes(&mut r)?).map_err(|_| BitError::Invalid("vehicle"))?;
    let first_stamp = r.get(64)? as i64;
    let last_stamp = first_stamp.wrapping_add(super::bits::unzigzag(r.gamma()?));
    let distance_m = f64::from_bits(r.get(64)?);
    let mut n = [0u64; 5];
    for v in &mut n {
        *v = r.gamma()?;
    }
    let counts = SessionCounts {
        poses_in: n[0],
        poses_used: n[1],
        scans_in: n[2],
        matches_in: n[3],
        matches_used: n[4],
    };
    let mut q = [0u64; 10];
    for v in &mut q {
        *v = r.gamma()?;
    }
    let quality = quality_from(q);
    let trail = get_trail(&mut r, &mut c)?;
    let as_quanta = r.get(1)? == 1;
    let len = r.count("landmark count")?;
    let mut landmarks = Vec::with_capacity(len);
    let mut prev_id = 0u64;
    for _ in 0..len {
        let id = prev_id.wrapping_add(r.rice_signed(&mut c.id)? as u64);
        prev_id = id;
        landmarks.push((id, get_accumulator(&mut r, &mut c, as_quanta)?));
    }
    let len = r.count("evidence count")?;
    let mut evidence = Vec::with_capacity(len);
    let mut prev_id = 0u64;
    for _ in 0..len {
        let id = prev_id.wrapping_add(r.rice_signed(&mut c.evidence_id)? as u64);
        prev_id = id;
        let in_reach = to_u32(r.rice(&mut c.in_reach)?, "scans in reach")?;
        let matched = to_u32(r.rice(&mut c.matched)?, "scans matched")?;
        evidence.push((id, in_reach, matched));
    }
    let sightings = super::sightings::get(&mut r, &mut c.sightings)?;
    if !r.at_end() {
        return Err(BitError::Invalid("trailing data after the record"));
    }
    Ok(SessionRecord {
        // As stored, byte for byte (SessionId::new would clean a NUL no writer stores).
        id: SessionId {
            source,
            first_stamp,
            vehicle,
        },
        last_stamp,
        distance_m,
        counts,
        quality,
        trail,
        landmarks,
        evidence,
        sightings,
    })
}

fn counts(c: &SessionCounts) -> [u64; 5] {
    [
        c.poses_in,
        c.poses_used,
        c.scans_in,
        c.matches_in,
        c.matches_used,
    ]
}

/// In the order of [`DataQuality::reasons`].
pub(super) fn quality_from(q: [u64; 10]) -> DataQuality {
    DataQuality {
        unknown_id: q[0],
        non_finite: q[1],
        out_of_order: q[2],
        late_pose: q[3],
        late_scan: q[4],
        duplicate_stamp: q[5],
        time_jump_back: q[6],
        no_pose: q[7],
        wrong_frame: q[8],
        unpaired_frame: q[9],
    }
}

fn to_u32(v: u64, what: &'static str) -> Result<u32, BitError> {
    u32::try_from(v).map_err(|_| BitError::Invalid(what))
}

pub(super) fn put_bytes(w: &mut BitWriter, bytes: &[u8]) {
    w.gamma(bytes.len() as u64);
    for &b in bytes {
        w.put(b as u64, 8);
    }
}

pub(super) fn get_bytes(r: &mut BitReader) -> Result<Vec<u8>, BitError> {
    let len = r.count("string length")?;
    (0..len).map(|_| r.get(8).map(|b| b as u8)).collect()
}

/// The bit patterns predicted for trail point `i` from the points before it (see the
/// module doc). Where the step before is zero or the prediction is not finite, the linear
/// one, then the previous point.
fn predict(trail: &[[f64; 2]], i: usize) -> [u64; 2] {
    let bits = |p: [f64; 2]| [p[0].to_bits(), p[1].to_bits()];
    match i {
        0 => [0, 0],
        1 => bits(trail[0]),
        _ => {
            let (a, b, c) = (trail[i - 3.min(i)], trail[i - 2], trail[i - 1]);
            let d1 = [c[0] - b[0], c[1] - b[1]];
            let linear = [c[0] + d1[0], c[1] + d1[1]];
            let turned = if i >= 3 {
                let d0 = [b[0] - a[0], b[1] - a[1]];
                let norm = d0[0] * d0[0] + d0[1] * d0[1];
                // d1 / d0, then d1 times that.
                let q = [
                    (d1[0] * d0[0] + d1[1] * d0[1]) / norm,
                    (d1[1] * d0[0] - d1[0] * d0[1]) / norm,
                ];
                [
                    c[0] + (d1[0] * q[0] - d1[1] * q[1]),
                    c[1] + (d1[0] * q[1] + d1[1] * q[0]),
                ]
            } else {
                linear
            };
            if turned.iter().all(|v| v.is_finite()) {
                bits(turned)
            } else if linear.iter().all(|v| v.is_finite()) {
                bits(linear)
            } else {
                bits(c)
            }
        }
    }
}

fn put_trail(w: &mut BitWriter, c: &mut Contexts, trail: &[[f64; 2]]) {
    w.gamma(trail.len() as u64);
    for (i, p) in trail.iter().enumerate() {
        let predicted = predict(trail, i);
        for axis in 0..2 {
            let residual = p[axis].to_bits().wrapping_sub(predicted[axis]);
            w.rice_signed(&mut c.trail[axis], residual as i64);
        }
    }
}

fn get_trail(r: &mut BitReader, c: &mut Contexts) -> Result<Vec<[f64; 2]>, BitError> {
    let len = r.count("trail length")?;
    let mut trail: Vec<[f64; 2]> = Vec::with_capacity(len);
    for i in 0..len {
        let predicted = predict(&trail, i);
        let mut p = [0.0; 2];
        for (axis, value) in p.iter_mut().enumerate() {
            let residual = r.rice_signed(&mut c.trail[axis])? as u64;
            *value = f64::from_bits(predicted[axis].wrapping_add(residual));
        }
        trail.push(p);
    }
    Ok(trail)
}

/// One accumulator; its ranges as quanta when `as_quanta` (every one is: [`quanta`]),
/// otherwise as f32 bit patterns.
fn put_accumulator(
    w: &mut BitWriter,
    c: &mut Contexts,
    acc: &LandmarkAccumulator,
    as_quanta: bool,
) {
    w.rice(&mut c.detections, acc.detections);
    w.rice(&mut c.distance, acc.distance_observed_um);
    w.gamma(acc.sessions_observed as u64);
    w.gamma(acc.sessions_exposed as u64);
    w.rice(&mut c.bins, acc.detected.len() as u64);
    let mut prev_bin: Option<u16> = None;
    let mut patterns = [0i64; 2];
    for (i, (bin, range)) in acc.detected.iter().enumerate() {
        match prev_bin {
            None => w.rice(&mut c.first_bin, bin as u64),
            Some(p) => w.rice(&mut c.gap, (bin - p - 1) as u64),
        }
        prev_bin = Some(bin);
        let v = if as_quanta {
            quanta(range).expect("checked by the caller")
        } else {
            range.to_bits() as i64
        };
        match i {
            0 if as_quanta => w.gamma(v as u64),
            0 => w.put(v as u64, 32),
            1 => w.rice_signed(&mut c.second_range, v - patterns[1]),
            _ => w.rice_signed(&mut c.range, v - (2 * patterns[1] - patterns[0])),
        }
        patterns = [patterns[1], v];
    }
    put_bin_set(w, &mut c.run, acc.possible.words());
}

fn get_accumulator(
    r: &mut BitReader,
    c: &mut Contexts,
    as_quanta: bool,
) -> Result<LandmarkAccumulator, BitError> {
    let detections = r.rice(&mut c.detections)?;
    let distance_observed_um = r.rice(&mut c.distance)?;
    let sessions_observed = to_u32(r.gamma()?, "sessions observed")?;
    let sessions_exposed = to_u32(r.gamma()?, "sessions exposed")?;
    let len = r.rice(&mut c.bins)?;
    if len > u16::MAX as u64 + 1 {
        return Err(BitError::Invalid("detected bin count"));
    }
    let mut pairs = Vec::with_capacity(len as usize);
    let mut prev_bin: Option<u16> = None;
    let mut patterns = [0i64; 2];
    for i in 0..len {
        let bin = match prev_bin {
            None => r.rice(&mut c.first_bin)?,
            Some(p) => (p as u64)
                .saturating_add(1)
                .saturating_add(r.rice(&mut c.gap)?),
        };
        let bin = u16::try_from(bin).map_err(|_| BitError::Invalid("bearing bin"))?;
        prev_bin = Some(bin);
        let v = match i {
            0 if as_quanta => r.gamma()? as i64,
            0 => r.get(32)? as i64,
            1 => patterns[1].wrapping_add(r.rice_signed(&mut c.second_range)?),
            _ => patterns[1]
                .wrapping_mul(2)
                .wrapping_sub(patterns[0])
                .wrapping_add(r.rice_signed(&mut c.range)?),
        };
        let range = if as_quanta {
            if !(0..=MAX_QUANTA).contains(&v) {
                return Err(BitError::Invalid("range quanta"));
            }
            from_quanta(v)
        } else {
            f32::from_bits(u32::try_from(v).map_err(|_| BitError::Invalid("range"))?)
        };
        pairs.push((bin, range));
        patterns = [patterns[1], v];
    }
    let detected =
        DetectedBins::from_sorted(pairs).ok_or(BitError::Invalid("detected bin order"))?;
    let possible = BinSet::from_words(get_bin_set(r, &mut c.run)?);
    Ok(LandmarkAccumulator {
        detections,
        detected,
        possible,
        distance_observed_um,
        sessions_observed,
        sessions_exposed,
    })
}

/// The word count, then the bits as alternating runs (zeros first), each run length - 1.
pub(super) fn put_bin_set(w: &mut BitWriter, runs: &mut Adaptive, words: &[u64]) {
    w.gamma(words.len() as u64);
    let total = words.len() * 64;
    let bit = |k: usize| words[k / 64] >> (k % 64) & 1 == 1;
    let mut k = 0;
    let mut value = false;
    while k < total {
        let start = k;
        while k < total && bit(k) == value {
            k += 1;
        }
        // A run of zero length only at the start (the set begins with a one).
        w.rice(runs, (k - start) as u64);
        value = !value;
    }
}

pub(super) fn get_bin_set(r: &mut BitReader, runs: &mut Adaptive) -> Result<Vec<u64>, BitError> {
    let len = r.count("swept word count")?;
    let mut words = vec![0u64; len];
    let total = len * 64;
    let mut k = 0usize;
    let mut value = false;
    let mut first = true;
    while k < total {
        let run = r.rice(runs)?;
        if run > (total - k) as u64 || (run == 0 && !first) {
            return Err(BitError::Invalid("swept-bin run"));
        }
        if value {
            for b in k..k + run as usize {
                words[b / 64] |= 1 << (b % 64);
            }
        }
        k += run as usize;
        value = !value;
        first = false;
    }
    Ok(words)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn float32() -> impl Strategy<Value = f32> {
        prop_oneof![
            0.0f32..200.0,
            any::<u32>().prop_map(f32::from_bits),
            Just(f32::NAN),
            Just(-0.0f32),
        ]
    }

    fn float64() -> impl Strategy<Value = f64> {
        prop_oneof![
            -1e4f64..1e4,
            any::<u64>().prop_map(f64::from_bits),
            Just(f64::NAN),
            Just(-0.0),
        ]
    }

    fn accumulator() -> impl Strategy<Value = LandmarkAccumulator> {
        (
            any::<u64>(),
            prop::collection::btree_map(any::<u16>(), float32(), 0..40),
            prop::collection::vec(any::<u64>(), 0..8),
            any::<u64>(),
            any::<u32>(),
            any::<u32>(),
        )
            .prop_map(|(detections, bins, words, distance, obs, exp)| {
                LandmarkAccumulator {
                    detections,
                    detected: DetectedBins::from_sorted(bins.into_iter().collect()).unwrap(),
                    possible: BinSet::from_words(words),
                    distance_observed_um: distance,
                    sessions_observed: obs,
                    sessions_exposed: exp,
                }
            })
    }

    /// Sightings with any values, frames anywhere (the codec's deltas wrap), detections of
    /// recorded frames in frame order.
    fn sightings() -> impl Strategy<Value = crate::core::candidates::Sightings> {
        use crate::core::candidates::{Sighting, SightingFrame, Sightings, YAW_QUANTA_PER_TURN};
        (
            prop::collection::vec([float64(), float64(), float64()], 0..3),
            prop::collection::vec(
                (
                    any::<i64>(),
                    any::<i64>(),
                    any::<i64>(),
                    0..YAW_QUANTA_PER_TURN,
                    any::<u16>(),
                ),
                0..12,
            ),
            prop::collection::vec((any::<u32>(), 0u8..3, any::<i64>(), any::<i64>()), 0..12),
        )
            .prop_map(|(mounts, frames, detections)| {
                let frames: Vec<SightingFrame> = frames
                    .into_iter()
                    .map(|(stamp, x, y, yaw, sensor)| SightingFrame {
                        stamp,
                        x,
                        y,
                        yaw,
                        sensor,
                    })
                    .collect();
                let mut detections: Vec<Sighting> = if frames.is_empty() {
                    Vec::new()
                } else {
                    detections
                        .into_iter()
                        .map(|(f, class, x, y)| Sighting {
                            frame: f % frames.len() as u32,
                            class: crate::core::LandmarkClass::from_code(class),
                            x,
                            y,
                        })
                        .collect()
                };
                detections.sort_by_key(|d| d.frame);
                Sightings {
                    mounts,
                    frames,
                    detections,
                }
            })
    }

    fn record() -> impl Strategy<Value = SessionRecord> {
        (
            (".{0,12}", "[a-z0-9_-]{0,5}"),
            any::<i64>(),
            any::<i64>(),
            float64(),
            prop::array::uniform5(any::<u64>()),
            prop::array::uniform10(any::<u64>()),
            prop::collection::vec([float64(), float64()], 0..30),
            prop::collection::vec((any::<u64>(), accumulator()), 0..6),
            prop::collection::vec((any::<u64>(), any::<u32>(), any::<u32>()), 0..10),
            sightings(),
        )
            .prop_map(
                |((source, vehicle), first, last, distance, c, q, trail, lms, ev, sightings)| {
                    SessionRecord {
                        id: SessionId {
                            source,
                            first_stamp: first,
                            vehicle,
                        },
                        last_stamp: last,
                        distance_m: distance,
                        counts: SessionCounts {
                            poses_in: c[0],
                            poses_used: c[1],
                            scans_in: c[2],
                            matches_in: c[3],
                            matches_used: c[4],
                        },
                        quality: quality_from(q),
                        trail,
                        landmarks: lms,
                        evidence: ev,
                        sightings,
                    }
                },
            )
    }

    /// Equal bit for bit (PartialEq would call NaN unequal and -0.0 equal to 0.0).
    fn same(a: &SessionRecord, b: &SessionRecord) -> bool {
        let bits = |r: &SessionRecord| {
            (
                r.distance_m.to_bits(),
                r.trail
                    .iter()
                    .map(|p| [p[0].to_bits(), p[1].to_bits()])
                    .collect::<Vec<_>>(),
                r.landmarks
                    .iter()
                    .map(|(id, a)| {
                        (
                            *id,
                            a.detected
                                .iter()
                                .map(|(b, r)| (b, r.to_bits()))
                                .collect::<Vec<_>>(),
                            a.possible.words().to_vec(),
                            (a.detections, a.distance_observed_um),
                            (a.sessions_observed, a.sessions_exposed),
                        )
                    })
                    .collect::<Vec<_>>(),
            )
        };
        (&a.id, a.last_stamp, &a.counts, &a.quality, &a.evidence)
            == (&b.id, b.last_stamp, &b.counts, &b.quality, &b.evidence)
            && bits(a) == bits(b)
    }

    /// `r` with every range as the core keeps it (a quantised magnitude; 1 m for NaN).
    fn quantised(mut r: SessionRecord) -> SessionRecord {
        for (_, acc) in &mut r.landmarks {
            let pairs = acc
                .detected
                .iter()
                .map(|(bin, range)| {
                    let m = if range.is_nan() {
                        1.0
                    } else {
                        range.abs() as f64
                    };
                    (bin, crate::core::bins::quantise_range(m))
                })
                .collect();
            acc.detected = DetectedBins::from_sorted(pairs).unwrap();
        }
        r
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]
        #[test]
        fn any_record_round_trips_bit_for_bit(r in record()) {
            let bytes = encode(&r);
            let back = decode(&bytes).unwrap();
            prop_assert!(same(&r, &back), "{r:?}\n{back:?}");
        }

        #[test]
        fn any_record_of_kept_ranges_round_trips_bit_for_bit(r in record()) {
            // Infinite magnitudes stay infinite, which are not quanta: both codings.
            let r = quantised(r);
            let back = decode(&encode(&r)).unwrap();
            prop_assert!(same(&r, &back), "{r:?}\n{back:?}");
        }

        #[test]
        fn damaged_bytes_are_an_error_never_a_panic(r in record(), cut in any::<prop::sample::Index>(), flip in any::<prop::sample::Index>()) {
            let bytes = encode(&r);
            let cut = cut.index(bytes.len());
            prop_assert!(decode(&bytes[..cut]).is_err());
            let mut flipped = bytes.clone();
            let at = flip.index(flipped.len());
            flipped[at] ^= 0x10;
            prop_assert!(decode(&flipped).is_err());
            // And the payload decoder alone, past the checksum, on garbage.
            let _ = decode_payload(&flipped[HEADER_LEN.min(flipped.len())..]);
        }
    }

    /// A drive's ranges as the core keeps them are coded as quanta (a record a third
    /// smaller than with their f32 patterns), and one range off the grid (an accumulator
    /// built outside the core) puts the whole record back on patterns, still exact.
    #[test]
    fn kept_ranges_are_coded_as_quanta_and_any_other_as_patterns() {
        let bins: Vec<(u16, f32)> = (0..100u16)
            .map(|b| {
                // A straight pass 12 m off, with the jitter of where the scans fell.
                let theta = (b as f64 + 40.0).to_radians();
                let jitter = ((b as f64 * 7.3).sin() * 0.05).abs();
                let range = 12.0 / theta.sin() + jitter;
                (b, crate::core::bins::quantise_range(range))
            })
            .collect();
        let record = |bins: Vec<(u16, f32)>| SessionRecord {
            id: SessionId::new("drive", 1, ""),
            last_stamp: 2,
            distance_m: 100.0,
            counts: SessionCounts::default(),
            quality: DataQuality::default(),
            trail: vec![],
            landmarks: vec![(
                7,
                LandmarkAccumulator {
                    detections: 400,
                    detected: DetectedBins::from_sorted(bins).unwrap(),
                    possible: BinSet::from_words(vec![!0; 4]),
                    distance_observed_um: 1,
                    sessions_observed: 1,
                    sessions_exposed: 1,
                },
            )],
            evidence: vec![],
            sightings: Default::default(),
        };
        let kept = record(bins.clone());
        let mut off = bins;
        off[50].1 = f32::from_bits(off[50].1.to_bits() + 1);
        let off = record(off);
        let (a, b) = (encode(&kept), encode(&off));
        assert!(
            3 * a.len() < 2 * b.len(),
            "{} bytes as quanta, {} as patterns",
            a.len(),
            b.len()
        );
        assert!(same(&decode(&a).unwrap(), &kept));
        assert!(same(&decode(&b).unwrap(), &off));
    }

    #[test]
    fn damage_is_named() {
        let r = SessionRecord {
            id: SessionId::new("a", 1, ""),
            last_stamp: 2,
            distance_m: 0.5,
            counts: SessionCounts::default(),
            quality: DataQuality::default(),
            trail: vec![[1.0, 2.0]],
            landmarks: vec![],
            evidence: vec![],
            sightings: Default::default(),
        };
        let bytes = encode(&r);
        let e = decode(&bytes[..bytes.len() - 1]).unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
        let mut bad = bytes.clone();
        *bad.last_mut().unwrap() ^= 1;
        assert!(decode(&bad).unwrap_err().to_string().contains("checksum"));
        assert!(decode(b"{\"id\":1}").is_err());
        let mut newer = bytes;
        newer[4] = 9;
        assert_eq!(decode(&newer).unwrap_err(), RecordError::Version(9));
    }
}
