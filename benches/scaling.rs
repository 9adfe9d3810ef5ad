//! How each part of the pipeline grows with the map: 10k, 100k and 1M landmarks on a city
//! lattice (4 m apart, jittered), one drive of a fixed length through it. Printed as one
//! table per size, with the ratio to the size before, so that a part that grows faster than
//! the map (or, for the drive, at all) shows. `cargo bench --bench scaling` (1M takes a
//! minute; `SCALING_MAX=100000` stops before it).
//!
//! - map build: the landmark table from a prior map (grid index, Cr_n of every landmark);
//!   a second map of the same landmarks rebuilds both.
//! - drive: one session of 3,000 scans x ~100 matches and 6,000 poses (the core's
//!   throughput; the map's size should not matter), and its end (merge into the totals).
//! - refit inputs: the predictor rows, the persistence estimates, the coverage inputs.
//! - selection: the prune modes over scores of every landmark (what a prune_map reply
//!   computes): the density rule (auto), a drop fraction, a budget; the coverage floor
//!   included (the drive's trail cells).
//! - outputs: the scored map, pruned map and markers in 32 KiB parts, and their CDR.
//! - the node's path through a `Pipeline` on a state directory: the session end (persist,
//!   refit, score, select, store model.json) and a prune_map reply (`Pipeline::prune`:
//!   select, store the selection and model.json) in each mode.
//!
//! The refit itself (cross-validated elastic net) at these sizes is `cargo bench --bench model`.

use map_scorer::core::Sessions;
use map_scorer::core::{Core, CoreParams, LandmarkClass, Match, Pose, PriorLandmark, Scan};
use map_scorer::model::ModelParams;
use map_scorer::msgs::RosMessage;
use map_scorer::outputs;
use map_scorer::pipeline::{
    reselect, selection_inputs, ModelSummary, Pipeline, PruneRequest, ScoredTable,
};
use map_scorer::selection::modes::PruneMode;
use map_scorer::selection::policy::{PinChange, SelectionInForce};
use map_scorer::selection::{Decision, SelectionReport};
use std::time::Instant;

const SPACING_M: f64 = 4.0;

fn lattice(n: usize) -> (Vec<PriorLandmark>, usize) {
    let side = (n as f64).sqrt().ceil() as usize;
    let mut rng = map_scorer::rng::Rng::new(23);
    let map = (0..n)
        .map(|i| PriorLandmark {
            id: i as u64 * 3 + 17,
            class: if i % 3 == 0 {
                LandmarkClass::Corner
            } else {
                LandmarkClass::Pole
            },
            position: [
                (i % side) as f64 * SPACING_M + rng.range(-0.5, 0.5),
                (i / side) as f64 * SPACING_M + rng.range(-0.5, 0.5),
                0.0,
            ],
        })
        .collect();
    (map, side)
}

enum Event {
    Pose(Pose),
    Scan(Scan),
}

/// 6,000 poses at 20 Hz along the middle street (0.5 m apart, 3 km or the map's width),
/// a scan every other pose matching the lattice points within 25 m (every third missed).
fn drive(map: &[PriorLandmark], side: usize) -> Vec<Event> {
    let y = (side / 2) as f64 * SPACING_M + 2.0;
    let width = side as f64 * SPACING_M;
    let mut events = Vec::new();
    for k in 0..6000i64 {
        let stamp = 1_000_000_000_000 + k * 50_000_000;
        let x = (k as f64 * 0.5) % width;
        events.push(Event::Pose(Pose {
            stamp,
            x,
            y,
            yaw: 0.0,
            covariance: None,
        }));
        if k % 2 == 0 {
            let (cx, cy) = ((x / SPACING_M) as i64, (y / SPACING_M) as i64);
            let mut matches = Vec::new();
            for j in (cy - 7).max(0)..(cy + 8).min(side as i64) {
                for i in (cx - 7).max(0)..(cx + 8).min(side as i64) {
                    let index = j as usize * side + i as usize;
                    let Some(l) = map.get(index) else { continue };
                    let (dx, dy) = (l.position[0] - x, l.position[1] - y);
                    if dx.hypot(dy) < 25.0 && !(index + k as usize).is_multiple_of(3) {
                        matches.push(Match {
                            landmark_id: l.id,
                            observed: [dx, dy, 0.0],
                        });
                    }
                }
            }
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

/// A snapshot of the core's rows with made-up scores (two clusters, as real maps have), so
/// that the selection has a valley to find.
fn scored(core: &Core, params: &ModelParams) -> ScoredTable {
    let rows = core.predictors(Sessions::Completed);
    let n = rows.len();
    let scores: Vec<f64> = (0..n)
        .map(|i| {
            let u =
                ((i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 11) as f64 / (1u64 << 53) as f64;
            if i % 4 == 0 {
                0.2 + 0.1 * u
            } else {
                0.7 + 0.2 * u
            }
        })
        .collect();
    let fitted = map_scorer::model::FittedScore {
        predictors: params.predictors.clone(),
        mean: vec![0.0; params.predictors.len()],
        std: vec![1.0; params.predictors.len()],
        fit: None,
        label_mean: 0.5,
    };
    ScoredTable {
        rows,
        scores,
        kept: vec![true; n],
        decisions: vec![Decision::Unknown; n],
        selection: SelectionReport::default(),
        persistence: vec![map_scorer::model::persistence::Persistence::NONE; n],
        fitted_model: true,
        summary: ModelSummary {
            session_count: 1,
            predictor_names: Vec::new(),
            coefficients: Vec::new(),
            intercept: 0.0,
            alpha: 1.0,
            lambda: 0.01,
            r_squared: f64::NAN,
            threshold: None,
            selection: String::new(),
            ignored_peaks: Vec::new(),
            labelled: n,
            warnings: Vec::new(),
        },
        fitted,
    }
}

/// Seconds of `f`, the best of `reps` runs (the machine is shared: the minimum is the cost).
fn time<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..reps {
        let t = Instant::now();
        let v = f();
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(v);
    }
    (best, out.expect("at least one run"))
}

/// The session end and the prune_map replies of a pipeline on a state directory (seconds).
fn through_a_pipeline(n: usize, map: &[PriorLandmark], events: Vec<Event>) -> Vec<f64> {
    let dir = std::env::temp_dir().join(format!("map_scorer_scaling_{n}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (mut pipeline, _) =
        Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
    pipeline.handle_stamped_prior_map(map, Some(1)).unwrap();
    pipeline.begin_source("drive").unwrap();
    for e in events {
        match e {
            Event::Pose(p) => pipeline.handle_pose(p).unwrap(),
            Event::Scan(s) => pipeline.handle_scan(s).unwrap(),
        }
    }
    let start = Instant::now();
    pipeline.end_session().unwrap();
    let mut times = vec![start.elapsed().as_secs_f64()];
    for mode in [
        PruneMode::Auto,
        PruneMode::DropFraction(0.3),
        PruneMode::KeepCount(n as u64 / 2),
    ] {
        let request = PruneRequest {
            mode: Some(mode),
            pins: PinChange::default(),
        };
        let (t, _) = time(2, || pipeline.prune(&request).unwrap().kept.len());
        times.push(t);
    }
    std::fs::remove_dir_all(&dir).unwrap();
    times
}

fn main() {
    let max: usize = std::env::var("SCALING_MAX")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1_000_000);
    let params = ModelParams::default();
    let mut previous: Option<(usize, Vec<f64>)> = None;
    let names = [
        "map build (grid + Cr_n)",
        "map rebuild (same map again)",
        "drive: 3,000 scans (commit)",
        "drive: session end",
        "refit inputs: predictor rows",
        "refit inputs: persistence + coverage",
        "prune: auto (density rule)",
        "prune: drop fraction 0.3",
        "prune: budget N/2",
        "outputs: tile order + parts",
        "outputs: CDR of all parts",
        "pipeline: session end (store, refit, select)",
        "pipeline: prune_map reply, auto",
        "pipeline: prune_map reply, drop fraction",
        "pipeline: prune_map reply, budget",
    ];
    for n in [10_000usize, 100_000, 1_000_000] {
        if n > max {
            break;
        }
        let reps = if n >= 1_000_000 { 2 } else { 5 };
        let (map, side) = lattice(n);
        let mut events = drive(&map, side);
        let matches: usize = events
            .iter()
            .map(|e| match e {
                Event::Scan(s) => s.matches.len(),
                Event::Pose(_) => 0,
            })
            .sum();
        let mut row = Vec::new();
        let (t, _) = time(reps, || {
            let mut core = Core::new(CoreParams::default()).unwrap();
            core.handle_prior_map(&map);
            core
        });
        row.push(t);
        let mut core = Core::new(CoreParams::default()).unwrap();
        core.handle_prior_map(&map);
        let (t, _) = time(reps, || core.handle_prior_map(&map));
        row.push(t);
        // The drive, once (a second would be a duplicate session).
        core.set_source("drive");
        let start = Instant::now();
        for e in std::mem::replace(&mut events, drive(&map, side)) {
            match e {
                Event::Pose(p) => core.handle_pose(p),
                Event::Scan(s) => core.handle_scan(s),
            }
        }
        row.push(start.elapsed().as_secs_f64());
        let start = Instant::now();
        core.end_session();
        while core.poll_output().is_some() {}
        row.push(start.elapsed().as_secs_f64());
        let (t, _) = time(reps, || core.predictors(Sessions::Completed));
        row.push(t);
        let (t, inputs) = time(reps, || selection_inputs(&core, &params));
        row.push(t);
        let snapshot = scored(&core, &params);
        let mut kept = 0;
        for mode in [
            PruneMode::Auto,
            PruneMode::DropFraction(0.3),
            PruneMode::KeepCount(n as u64 / 2),
        ] {
            let policy = SelectionInForce {
                mode,
                ..SelectionInForce::default()
            };
            let (t, s) = time(reps, || {
                reselect(&snapshot, &params, &policy, &inputs).unwrap()
            });
            kept = s.kept.iter().filter(|k| **k).count();
            row.push(t);
        }
        let (t, parts) = time(reps, || {
            let order = outputs::tile_order(&snapshot);
            (
                outputs::scored_map_parts(&snapshot, 0, "map", &order, 32768),
                outputs::pruned_map_parts(&snapshot, 0, "map", &order, 32768),
                outputs::marker_parts(&snapshot, 0, "map", 2000, &order, 32768),
            )
        });
        row.push(t);
        let (t, bytes) = time(reps, || {
            parts.0.iter().map(|m| m.to_cdr().len()).sum::<usize>()
                + parts.1.iter().map(|m| m.to_cdr().len()).sum::<usize>()
                + parts.2.iter().map(|m| m.to_cdr().len()).sum::<usize>()
        });
        row.push(t);
        row.extend(through_a_pipeline(n, &map, events));
        println!(
            "\n{n} landmarks ({side} x {side} lattice), drive of {matches} matches; budget kept {kept}; outputs {} + {} + {} parts, {:.1} MB",
            parts.0.len(),
            parts.1.len(),
            parts.2.len(),
            bytes as f64 / 1e6
        );
        for (k, name) in names.iter().enumerate() {
            let ratio = previous.as_ref().map_or(String::new(), |(m, p)| {
                format!("  x{:.1} for x{} landmarks", row[k] / p[k], n / m)
            });
            println!("  {name:<40} {:>10.2} ms{ratio}", row[k] * 1e3);
        }
        println!(
            "  drive throughput: {:.2} M matches/s",
            matches as f64 / row[2] / 1e6
        );
        previous = Some((n, row));
    }
}
