//! A year's session records for the state benches (state_open, state_codec): 365 daily
//! sessions over a 100,000-landmark map, each touching a random 20% of it. Each touched
//! landmark gets what a drive past it leaves (the bearing bins of a pass with their max
//! ranges, the swept bins around them, counts, evidence); each session a 10,000-point trail.

use map_scorer::core::bins::{BinSet, DetectedBins};
use map_scorer::core::{
    DataQuality, LandmarkAccumulator, LandmarkClass, LandmarkInfo, SessionCounts, SessionId,
    SessionRecord,
};
use map_scorer::rng::Rng;

pub const LANDMARKS: usize = 100_000;
pub const DAY_NS: i64 = 86_400_000_000_000;

/// The year's map: `LANDMARKS` poles on a 3 m grid, 1,000 to a row.
pub fn landmarks() -> Vec<LandmarkInfo> {
    (0..LANDMARKS as u64)
        .map(|i| LandmarkInfo {
            id: i,
            class: LandmarkClass::Pole,
            position: [(i % 1000) as f64 * 3.0, (i / 1000) as f64 * 3.0, 0.0],
            in_latest_map: true,
            map_stamp: None,
        })
        .collect()
}

/// A drive past a landmark: consecutive bins from a random start, ranges falling then
/// rising as the vehicle passes (f64 geometry cast to f32, as the core does).
pub fn pass(rng: &mut Rng) -> LandmarkAccumulator {
    let mut detected = DetectedBins::default();
    let first = (rng.next_u64() % 360) as i64;
    let bins = 10 + (rng.next_u64() % 60) as i64;
    let offset = rng.range(4.0, 25.0);
    for k in 0..bins {
        if rng.chance(0.1) {
            continue;
        }
        let angle = (k as f64 + rng.range(-0.5, 0.5)) / bins as f64 * 2.6 + 0.27;
        let range = offset / angle.sin();
        detected.record(((first + k) % 360) as u16, range as f32);
    }
    let mut possible = BinSet::default();
    possible.mark_span(
        ((first + 350) % 360) as u16,
        ((first + bins + 10) % 360) as u16,
        360,
    );
    LandmarkAccumulator {
        detections: detected.len() as u64 + rng.next_u64() % 20,
        detected,
        possible,
        distance_observed_um: rng.next_u64() % 60_000_000,
        sessions_observed: 1,
        sessions_exposed: 1,
    }
}

pub fn record(rng: &mut Rng, day: usize) -> SessionRecord {
    let mut landmarks = Vec::new();
    let mut evidence = Vec::new();
    for i in 0..LANDMARKS as u64 {
        if !rng.chance(0.2) {
            continue;
        }
        landmarks.push((i, pass(rng)));
        let in_reach = 1 + (rng.next_u64() % 200) as u32;
        evidence.push((i, in_reach, (rng.next_u64() % (in_reach as u64 + 1)) as u32));
    }
    // A loop of straight stretches and arcs, 0.3 m apart.
    let mut trail = Vec::with_capacity(10_000);
    let (mut x, mut y, mut heading) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..10_000 {
        if (k / 500) % 2 == 1 {
            heading += 0.01;
        }
        x += 0.3 * heading.cos();
        y += 0.3 * heading.sin();
        trail.push([x, y]);
    }
    SessionRecord {
        id: SessionId::new(
            format!("day_{day:03}.mcap"),
            1_700_000_000_000_000_000 + day as i64 * DAY_NS,
            "",
        ),
        last_stamp: 1_700_000_000_000_000_000 + day as i64 * DAY_NS + 1_800_000_000_000,
        distance_m: 3000.0 + day as f64,
        counts: SessionCounts::default(),
        quality: DataQuality::default(),
        trail,
        landmarks,
        evidence,
        sightings: Default::default(),
    }
}
