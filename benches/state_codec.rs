//! Would a serde binary format plus zstd do for the state store's session records what the
//! hand-made codec does (`store::record`: adaptive Rice codes, float bit patterns)? For a
//! set of [`SessionRecord`]s, per codec: total bytes, bytes per landmark-session (a
//! landmark-session is one entry of a record's `landmarks`), encode and decode time (the
//! sum over the records, each record on its own as the store writes and reads one file, best
//! of 3 runs), each record checked to round-trip equal. Codecs: today's `record::encode` /
//! `decode` (framed: header + CRC-32 over the payload, checked on decode); postcard, then
//! zstd level 3 and 19; the bare postcard bytes as context. (bincode 2 + zstd 3 measured
//! within 3% of postcard + zstd 3 and is unmaintained: left out.) zstd compresses each record alone (one file each),
//! with one reused compression / decompression context per codec.
//!
//! Inputs: (a) "a 100k-landmark year": benches/common/year.rs, as state_open uses it (365 daily
//! sessions over 100,000 landmarks, each touching 20%), of which the first 30 days are
//! measured (memory and time; nothing is scaled, everything is per landmark-session);
//! (b) "the bench workload": every session of the state directory `STATE_CODEC_DIR` (a
//! `map_scorer replay` of scripts/bench_fleet.sh's workload), skipped with a note when unset.
//!
//! The open (`Pipeline::open` without a snapshot) is decode + merge into a core; the merge is
//! the same for every codec, so the open's ratio is given as decode only (the merge's time is
//! printed once beside it, for scale).
//!
//! Note: `SessionId::vehicle` is `skip_serializing_if = "String::is_empty"`, which a
//! non-self-describing format (postcard) cannot read back: the field is left out
//! when empty and the decoder then reads the next field as it. The derive is tried once as
//! is (and reported); the codecs serialize a mirror of the record that always writes the
//! vehicle (what dropping that attribute, or a wire struct, would do in the store).
//!
//! `STATE_CODEC_DIR=/path/to/state cargo bench --bench state_codec`.

#[path = "common/year.rs"]
mod year;

use map_scorer::core::{
    Core, CoreParams, DataQuality, LandmarkAccumulator, LandmarkInfo, SessionCounts, SessionId,
    SessionRecord, Stamp,
};
use map_scorer::rng::Rng;
use map_scorer::store::{record, StateStore};
use serde::{Deserialize, Serialize};
use std::time::Instant;

use year::record as year_record;
/// Of state_open's 365 days, the first this many (the same records state_open stores first).
const MEASURED_DAYS: usize = 30;
const RUNS: usize = 3;

// ---- The serde mirror: SessionRecord's fields in order, the id's vehicle always written. ----

#[derive(Serialize)]
struct WireRef<'a> {
    source: &'a str,
    first_stamp: Stamp,
    vehicle: &'a str,
    last_stamp: Stamp,
    distance_m: f64,
    counts: &'a SessionCounts,
    quality: &'a DataQuality,
    trail: &'a [[f64; 2]],
    landmarks: &'a [(u64, LandmarkAccumulator)],
    evidence: &'a [(u64, u32, u32)],
}

#[derive(Deserialize)]
struct Wire {
    source: String,
    first_stamp: Stamp,
    vehicle: String,
    last_stamp: Stamp,
    distance_m: f64,
    counts: SessionCounts,
    quality: DataQuality,
    trail: Vec<[f64; 2]>,
    landmarks: Vec<(u64, LandmarkAccumulator)>,
    evidence: Vec<(u64, u32, u32)>,
}

fn wire(r: &SessionRecord) -> WireRef<'_> {
    WireRef {
        source: &r.id.source,
        first_stamp: r.id.first_stamp,
        vehicle: &r.id.vehicle,
        last_stamp: r.last_stamp,
        distance_m: r.distance_m,
        counts: &r.counts,
        quality: &r.quality,
        trail: &r.trail,
        landmarks: &r.landmarks,
        evidence: &r.evidence,
    }
}

fn unwire(w: Wire) -> SessionRecord {
    SessionRecord {
        // The fields as they were: SessionId::new would also replace NULs, which a record
        // the store wrote has none of.
        id: SessionId {
            source: w.source,
            first_stamp: w.first_stamp,
            vehicle: w.vehicle,
        },
        last_stamp: w.last_stamp,
        distance_m: w.distance_m,
        counts: w.counts,
        quality: w.quality,
        trail: w.trail,
        landmarks: w.landmarks,
        evidence: w.evidence,
        sightings: Default::default(),
    }
}

// ---- Codecs. ----

#[derive(Clone, Copy, PartialEq)]
enum Format {
    Today,
    Postcard,
}

struct Codec {
    name: &'static str,
    format: Format,
    /// zstd level over the format's bytes; None: the bytes as they are.
    zstd: Option<i32>,
    /// A row to judge (else context only).
    candidate: bool,
}

const CODECS: &[Codec] = &[
    Codec {
        name: "today: store::record",
        format: Format::Today,
        zstd: None,
        candidate: false,
    },
    Codec {
        name: "postcard (bare)",
        format: Format::Postcard,
        zstd: None,
        candidate: false,
    },
    Codec {
        name: "postcard + zstd 3",
        format: Format::Postcard,
        zstd: Some(3),
        candidate: true,
    },
    Codec {
        name: "postcard + zstd 19",
        format: Format::Postcard,
        zstd: Some(19),
        candidate: true,
    },
];

struct Contexts {
    compressor: Option<zstd::bulk::Compressor<'static>>,
    decompressor: zstd::bulk::Decompressor<'static>,
}

impl Codec {
    fn contexts(&self) -> Contexts {
        Contexts {
            compressor: self
                .zstd
                .map(|level| zstd::bulk::Compressor::new(level).unwrap()),
            decompressor: zstd::bulk::Decompressor::new().unwrap(),
        }
    }

    fn encode(&self, ctx: &mut Contexts, r: &SessionRecord) -> Vec<u8> {
        let bytes = match self.format {
            Format::Today => record::encode(r),
            Format::Postcard => postcard::to_stdvec(&wire(r)).unwrap(),
        };
        match &mut ctx.compressor {
            Some(c) => c.compress(&bytes).unwrap(),
            None => bytes,
        }
    }

    fn decode(&self, ctx: &mut Contexts, bytes: &[u8]) -> SessionRecord {
        let inflated;
        let bytes = if self.zstd.is_some() {
            // The frame records its size (bulk compression pledges it): the buffer is exact.
            inflated = ctx.decompressor.decompress(bytes, 1 << 32).unwrap();
            &inflated[..]
        } else {
            bytes
        };
        match self.format {
            Format::Today => record::decode(bytes).unwrap(),
            Format::Postcard => unwire(postcard::from_bytes::<Wire>(bytes).unwrap()),
        }
    }
}

struct Row {
    name: &'static str,
    candidate: bool,
    bytes: u64,
    encode_s: f64,
    decode_s: f64,
}

/// Every codec over `records`: bytes, best-of-RUNS encode and decode sums, round trips.
fn measure(records: &[SessionRecord]) -> Vec<Row> {
    let mut rows = Vec::new();
    for codec in CODECS {
        let mut ctx = codec.contexts();
        let mut best_encode = f64::INFINITY;
        let mut best_decode = f64::INFINITY;
        let mut bytes = 0u64;
        for run in 0..RUNS {
            let mut encoded = Vec::with_capacity(records.len());
            let mut encode_s = 0.0;
            for r in records {
                let t = Instant::now();
                let e = codec.encode(&mut ctx, r);
                encode_s += t.elapsed().as_secs_f64();
                encoded.push(e);
            }
            let total: u64 = encoded.iter().map(|e| e.len() as u64).sum();
            if run > 0 {
                assert_eq!(total, bytes, "{}: not deterministic", codec.name);
            }
            bytes = total;
            let mut decode_s = 0.0;
            for (e, r) in encoded.iter().zip(records) {
                let t = Instant::now();
                let d = codec.decode(&mut ctx, e);
                decode_s += t.elapsed().as_secs_f64();
                // Outside the timing: the check, and the drop of the decoded record.
                if run == 0 {
                    assert_eq!(&d, r, "{}: {} does not round-trip", codec.name, r.id.source);
                }
                drop(d);
            }
            best_encode = best_encode.min(encode_s);
            best_decode = best_decode.min(decode_s);
        }
        eprintln!("  measured {}", codec.name);
        rows.push(Row {
            name: codec.name,
            candidate: codec.candidate,
            bytes,
            encode_s: best_encode,
            decode_s: best_decode,
        });
    }
    rows
}

/// The derived Serialize/Deserialize of SessionRecord as is, through postcard.
fn derive_as_is(r: &SessionRecord) -> String {
    let bytes = postcard::to_stdvec(r).unwrap();
    match postcard::from_bytes::<SessionRecord>(&bytes) {
        Ok(d) if &d == r => "round-trips".to_string(),
        Ok(_) => "decodes to a different record".to_string(),
        Err(e) => format!("does not decode ({e})"),
    }
}

fn report(title: &str, records: &[SessionRecord], merge_s: Option<f64>) {
    let landmark_sessions: usize = records.iter().map(|r| r.landmarks.len()).sum();
    let bins: usize = records
        .iter()
        .flat_map(|r| &r.landmarks)
        .map(|(_, a)| a.detected.len())
        .sum();
    let trail: usize = records.iter().map(|r| r.trail.len()).sum();
    println!();
    println!("== {title} ==");
    println!(
        "{} records, {} landmark-sessions, {:.1} detected bins per landmark-session, {} trail points, {} evidence entries",
        records.len(),
        landmark_sessions,
        bins as f64 / landmark_sessions as f64,
        trail,
        records.iter().map(|r| r.evidence.len()).sum::<usize>()
    );
    let vehicles = records.iter().filter(|r| r.id.vehicle.is_empty()).count();
    println!(
        "SessionRecord's own derive through postcard ({} of {} records with no vehicle): {}",
        vehicles,
        records.len(),
        derive_as_is(&records[0])
    );
    let rows = measure(records);
    let today = &rows[0];
    println!(
        "{:<22} {:>10} {:>9} {:>10} {:>10} {:>12} {:>13}",
        "codec", "B/lm-sess", "total MB", "encode ms", "decode ms", "bytes/today", "decode/today"
    );
    for r in &rows {
        println!(
            "{:<22} {:>10.1} {:>9.2} {:>10.1} {:>10.1} {:>11.2}x {:>12.2}x",
            r.name,
            r.bytes as f64 / landmark_sessions as f64,
            r.bytes as f64 / 1e6,
            r.encode_s * 1e3,
            r.decode_s * 1e3,
            r.bytes as f64 / today.bytes as f64,
            r.decode_s / today.decode_s
        );
    }
    match merge_s {
        Some(m) => println!(
            "open (decode only; the merge into a core, {:.1} ms here once, is the same for every codec):",
            m * 1e3
        ),
        None => println!("open (decode only; the merge into a core is the same for every codec):"),
    }
    for r in rows.iter().filter(|r| r.candidate) {
        let b = r.bytes as f64 / today.bytes as f64;
        let d = r.decode_s / today.decode_s;
        let with_merge = merge_s
            .map(|m| {
                format!(
                    ", open with the merge {:.2}x",
                    (r.decode_s + m) / (today.decode_s + m)
                )
            })
            .unwrap_or_default();
        println!(
            "  {:<20} open {:.2}x{with_merge}; within 1.25x of bytes and decode: {} (bytes {:.2}x{}, decode {:.2}x{})",
            r.name,
            d,
            if b <= 1.25 && d <= 1.25 { "yes" } else { "NO" },
            b,
            if b > 1.25 { " > 1.25" } else { "" },
            d,
            if d > 1.25 { " > 1.25" } else { "" },
        );
    }
}

fn merge_time(
    params: CoreParams,
    landmarks: Vec<LandmarkInfo>,
    records: &[SessionRecord],
) -> Option<f64> {
    let t = Instant::now();
    match Core::restore(params, landmarks, records) {
        Ok((core, _)) => {
            let s = t.elapsed().as_secs_f64();
            drop(core);
            Some(s)
        }
        Err(e) => {
            eprintln!("  (no merge timing: {e})");
            None
        }
    }
}

fn main() {
    println!(
        "postcard 1 (use-std), zstd crate 0.14 (libzstd {}); {RUNS} runs, best of each",
        zstd::zstd_safe::version_string()
    );

    // (a) The year: its first MEASURED_DAYS days.
    let t = Instant::now();
    let mut rng = Rng::new(16);
    let year: Vec<SessionRecord> = (0..MEASURED_DAYS)
        .map(|day| year_record(&mut rng, day))
        .collect();
    eprintln!(
        "built {MEASURED_DAYS} of state_open's 365 sessions in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let landmarks = year::landmarks();
    let merge = merge_time(CoreParams::default(), landmarks, &year);
    report(
        &format!(
            "(a) a 100k-landmark year: state_open's generator, days 0..{MEASURED_DAYS} of 365 (not scaled)"
        ),
        &year,
        merge,
    );
    drop(year);

    // (b) The bench workload, from a state directory.
    match std::env::var_os("STATE_CODEC_DIR") {
        None => {
            println!();
            println!("(b) the bench workload: skipped, STATE_CODEC_DIR is not set (a state directory, e.g. a replay of scripts/bench_fleet.sh's bags)");
        }
        Some(dir) => {
            let (store, _) = StateStore::open_read_only(&dir).unwrap();
            let records = store.sessions().unwrap();
            assert!(!records.is_empty(), "no sessions in {dir:?}");
            // The merge's time is context only: the default parameters (a replay's).
            let merge = match store.landmarks().unwrap() {
                Some(l) => merge_time(CoreParams::default(), l, &records),
                None => None,
            };
            report(
                &format!(
                    "(b) the bench workload: {}",
                    std::path::Path::new(&dir).display()
                ),
                &records,
                merge,
            );
        }
    }
}
