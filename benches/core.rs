//! Accumulator throughput of the scoring core: matches per second through the whole path a
//! scan takes (reorder buffer, pose association, bins, driven distance), and bytes of state
//! per landmark. `cargo bench --bench core`.
//!
//! Scenario: a 10,000-landmark map along a 3 km road, 200 matches per scan at 10 scans/s,
//! 20 poses/s, 10 m/s; two sessions of 3,000 scans (600,000 matches) each.

use map_scorer::core::Sessions;
use map_scorer::core::{Core, CoreParams, LandmarkClass, Match, Pose, PriorLandmark, Scan};
use std::hint::black_box;
use std::time::Instant;

const LANDMARKS: usize = 10_000;
const MATCHES_PER_SCAN: usize = 200;
const SCANS: i64 = 3_000;

fn map() -> Vec<PriorLandmark> {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..LANDMARKS as u64)
        .map(|id| PriorLandmark {
            id: id * 7 + 1_000_000, // sparse ids, as real maps have
            class: LandmarkClass::Pole,
            position: [id as f64 * 0.3 + next() * 0.3, (next() - 0.5) * 50.0, 0.0],
        })
        .collect()
}

enum Event {
    Pose(Pose),
    Scan(Scan),
}

fn session(map: &[PriorLandmark], start: i64) -> Vec<Event> {
    let mut events = Vec::new();
    for k in 0..SCANS * 2 {
        let stamp = start + k * 50_000_000;
        let x = k as f64 * 0.5;
        events.push(Event::Pose(Pose {
            stamp,
            x,
            y: 0.0,
            yaw: 0.0,
            covariance: None,
        }));
        if k % 2 == 0 {
            // The 200 landmarks nearest along the road (ids sorted by x).
            let centre = ((x / 0.3) as usize).min(LANDMARKS - MATCHES_PER_SCAN / 2);
            let first = centre.saturating_sub(MATCHES_PER_SCAN / 2);
            let matches = map[first..first + MATCHES_PER_SCAN]
                .iter()
                .map(|l| Match {
                    landmark_id: l.id,
                    observed: [1.0, 2.0, 0.0],
                })
                .collect();
            events.push(Event::Scan(Scan {
                stamp: stamp + 3_000_000,
                matches,
                sensor: 0,
                detections: Vec::new(),
                frame_only: false,
            }));
        }
    }
    events
}

fn main() {
    let map = map();
    let sessions = [session(&map, 0), session(&map, 10_000_000_000_000)];
    let matches: usize = sessions
        .iter()
        .flatten()
        .map(|e| match e {
            Event::Scan(s) => s.matches.len(),
            _ => 0,
        })
        .sum();
    println!("core accumulator benchmark: {LANDMARKS} landmarks, {MATCHES_PER_SCAN} matches/scan, {matches} matches in 2 sessions");
    let (rates, core) = measure(&map, &sessions, CoreParams::default(), matches);
    report(
        "default trail spacing (0.25 m): whole path, trajectory sweep included",
        &rates,
    );
    let coarse = CoreParams {
        trail_spacing_m: 5.0,
        ..CoreParams::default()
    };
    let (coarse_rates, coarse_core) = measure(&map, &sessions, coarse, matches);
    report(
        "trail spacing 5 m: mostly the per-match path",
        &coarse_rates,
    );
    assert_eq!(
        coarse_core.predictors(Sessions::Completed),
        core.predictors(Sessions::Completed),
        "a straight drive sweeps the same bins at any trail spacing"
    );
    state_figures(&map, &sessions, &core);
}

fn report(what: &str, rates: &[f64]) {
    let median = rates[rates.len() / 2];
    println!(
        "  {what}: median {:.2} M matches/s ({:.0} ns/match), min {:.2}, max {:.2} over {} runs",
        median / 1e6,
        1e9 / median,
        rates[0] / 1e6,
        rates[rates.len() - 1] / 1e6,
        rates.len()
    );
}

fn measure(
    map: &[PriorLandmark],
    sessions: &[Vec<Event>],
    params: CoreParams,
    matches: usize,
) -> (Vec<f64>, Core) {
    let mut rates = Vec::new();
    let mut last_core = None;
    for _run in 0..7 {
        // Events are cloned outside the timed region.
        let batches: Vec<Vec<Event>> = sessions
            .iter()
            .map(|s| {
                s.iter()
                    .map(|e| match e {
                        Event::Pose(p) => Event::Pose(*p),
                        Event::Scan(s) => Event::Scan(s.clone()),
                    })
                    .collect()
            })
            .collect();
        let mut core = Core::new(params.clone()).unwrap();
        core.handle_prior_map(map);
        let start = Instant::now();
        for (i, batch) in batches.into_iter().enumerate() {
            core.set_source(format!("bench_{i}"));
            for e in batch {
                match e {
                    Event::Pose(p) => core.handle_pose(p),
                    Event::Scan(s) => core.handle_scan(s),
                }
            }
            black_box(core.end_session());
        }
        let elapsed = start.elapsed().as_secs_f64();
        rates.push(matches as f64 / elapsed);
        last_core = Some(core);
    }
    rates.sort_by(f64::total_cmp);
    (rates, last_core.unwrap())
}

fn state_figures(map: &[PriorLandmark], sessions: &[Vec<Event>], core: &Core) {
    let totals = core.totals();
    let observed: Vec<_> = totals.iter().filter(|a| a.detections > 0).collect();
    let bytes: usize = totals.iter().map(|a| a.bytes()).sum();
    let bins: usize = observed.iter().map(|a| a.detected.len()).sum();
    println!(
        "  state: {} bytes of accumulators in memory, {} per landmark ({} landmarks observed, {:.0} detected bins each)",
        bytes,
        bytes / totals.len(),
        observed.len(),
        bins as f64 / observed.len().max(1) as f64
    );
    let mut one = Core::new(CoreParams::default()).unwrap();
    one.handle_prior_map(map);
    one.set_source("bytes");
    for e in &sessions[0] {
        match e {
            Event::Pose(p) => one.handle_pose(*p),
            Event::Scan(s) => one.handle_scan(s.clone()),
        }
    }
    if let Some(map_scorer::core::CoreOutput::SessionCompleted(record)) = one.end_session() {
        let json = serde_json::to_vec(&record).unwrap();
        println!(
            "  stored session: {} bytes of JSON, {} per landmark it saw",
            json.len(),
            json.len() / record.landmarks.len().max(1)
        );
    }
}
