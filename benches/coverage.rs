//! The coverage floor at a year's scale: building the trail cells of 365 daily sessions, the
//! exposure history behind "can cover", and the coverage pass itself (which runs at every
//! session end). `cargo bench --bench coverage`.
//!
//! Scenario: a street grid of 11 x 11 streets 500 m apart (220 blocks of 500 m, 110 km of
//! road) with 100,000 landmarks beside the roads (3-12 m either side); 365 daily drives, each
//! a random walk of 30 blocks (15 km) from a random intersection, no U-turns, in the
//! right-hand lane (1.75 m off the centre line) with a lateral drift of 0.5 m standard
//! deviation (AR(1), ~10 m correlation), a trail point every 0.25 m (~22M raw points). A
//! landmark is exposed by each drive over its block and matched with probability 0.8; one in
//! ten is gone after day 300 (never matched again). The selection keeps a seeded ~50% at
//! random, minus 20 stretches of 300 m where it keeps nothing; the pass refills them.

use map_scorer::core::exposure::ExposureHistory;
use map_scorer::rng::Rng;
use map_scorer::selection::coverage::{coverage_pass, CoverageParams, TrailCells};
use map_scorer::selection::modes::ranking;
use std::hint::black_box;
use std::time::Instant;

const STREETS: usize = 11;
const BLOCK_M: f64 = 500.0;
const LANDMARKS: usize = 100_000;
const SESSIONS: usize = 365;
const BLOCKS_PER_DRIVE: usize = 30;
const SPACING_M: f64 = 0.25;

/// A block: from intersection `a` to the next one east (horizontal) or north.
#[derive(Clone, Copy)]
struct Block {
    a: (usize, usize),
    horizontal: bool,
}

fn blocks() -> Vec<Block> {
    let mut all = Vec::new();
    for j in 0..STREETS {
        for k in 0..STREETS - 1 {
            all.push(Block {
                a: (k, j),
                horizontal: true,
            });
            all.push(Block {
                a: (j, k),
                horizontal: false,
            });
        }
    }
    all
}

fn corner(c: (usize, usize)) -> [f64; 2] {
    [c.0 as f64 * BLOCK_M, c.1 as f64 * BLOCK_M]
}

/// Landmarks, each with its block and its distance along it.
fn landmarks(blocks: &[Block], rng: &mut Rng) -> (Vec<[f64; 2]>, Vec<(usize, f64)>) {
    let mut positions = Vec::with_capacity(LANDMARKS);
    let mut along = Vec::with_capacity(LANDMARKS);
    for i in 0..LANDMARKS {
        let b = i % blocks.len();
        let s = rng.range(0.0, BLOCK_M);
        let side = if rng.chance(0.5) { 1.0 } else { -1.0 };
        let off = side * rng.range(3.0, 12.0);
        let [x, y] = corner(blocks[b].a);
        positions.push(if blocks[b].horizontal {
            [x + s, y + off]
        } else {
            [x + off, y + s]
        });
        along.push((b, s));
    }
    (positions, along)
}

/// One drive: its trail and the blocks it drove.
fn drive(blocks: &[Block], rng: &mut Rng) -> (Vec<[f64; 2]>, Vec<usize>) {
    let n = STREETS as i64;
    let mut at = (
        (rng.next_u64() % STREETS as u64) as i64,
        (rng.next_u64() % STREETS as u64) as i64,
    );
    let mut heading = (0i64, 0i64);
    let mut trail = Vec::with_capacity(BLOCKS_PER_DRIVE * (BLOCK_M / SPACING_M) as usize);
    let mut driven = Vec::with_capacity(BLOCKS_PER_DRIVE);
    let mut drift = 0.0;
    // AR(1): 0.25 m steps, correlation length ~10 m, stationary sd 0.5 m.
    let rho: f64 = (-SPACING_M / 10.0).exp();
    let kick = 0.5 * (1.0 - rho * rho).sqrt();
    for _ in 0..BLOCKS_PER_DRIVE {
        let options: Vec<(i64, i64)> = [(1, 0), (-1, 0), (0, 1), (0, -1)]
            .into_iter()
            .filter(|&(dx, dy)| (dx, dy) != (-heading.0, -heading.1))
            .filter(|&(dx, dy)| (0..n).contains(&(at.0 + dx)) && (0..n).contains(&(at.1 + dy)))
            .collect();
        let d = options[(rng.next_u64() % options.len() as u64) as usize];
        let next = (at.0 + d.0, at.1 + d.1);
        let low = (at.0.min(next.0) as usize, at.1.min(next.1) as usize);
        let horizontal = d.1 == 0;
        let b = blocks
            .iter()
            .position(|bl| bl.a == low && bl.horizontal == horizontal)
            .expect("every step is a block");
        driven.push(b);
        let start = corner((at.0 as usize, at.1 as usize));
        // Right-hand lane: the right of the heading (dx, dy) is (dy, -dx).
        let right = [d.1 as f64, -d.0 as f64];
        for k in 0..(BLOCK_M / SPACING_M) as usize {
            drift = rho * drift + kick * rng.normal();
            let s = k as f64 * SPACING_M;
            let lateral = 1.75 + drift;
            trail.push([
                start[0] + d.0 as f64 * s + right[0] * lateral,
                start[1] + d.1 as f64 * s + right[1] * lateral,
            ]);
        }
        heading = d;
        at = next;
    }
    (trail, driven)
}

fn main() {
    let mut rng = Rng::new(12);
    let blocks = blocks();
    let (positions, along) = landmarks(&blocks, &mut rng);
    let mut by_block: Vec<Vec<u32>> = vec![Vec::new(); blocks.len()];
    for (i, &(b, _)) in along.iter().enumerate() {
        by_block[b].push(i as u32);
    }
    let gone: Vec<bool> = (0..LANDMARKS).map(|_| rng.chance(0.1)).collect();
    let drives: Vec<(Vec<[f64; 2]>, Vec<usize>)> =
        (0..SESSIONS).map(|_| drive(&blocks, &mut rng)).collect();
    let raw: usize = drives.iter().map(|d| d.0.len()).sum();

    // Trail cells, one session at a time as the core adds them.
    let started = Instant::now();
    let mut cells = TrailCells::default();
    for (trail, _) in &drives {
        cells.add(trail);
    }
    let cells_s = started.elapsed().as_secs_f64();
    // One more session over known roads (no new cell): the cost at a session end.
    let started = Instant::now();
    cells.add(&drives[0].0);
    let last = started.elapsed().as_secs_f64();

    // The exposure history: one session's exposures are the landmarks of the blocks it drove.
    let started = Instant::now();
    let mut history = ExposureHistory::new();
    let mut exposures_total = 0usize;
    for (day, (_, driven)) in drives.iter().enumerate() {
        let mut exposed: Vec<u32> = driven
            .iter()
            .flat_map(|&b| by_block[b].iter().copied())
            .collect();
        exposed.sort_unstable();
        exposed.dedup();
        exposures_total += exposed.len();
        let list: Vec<(u32, bool)> = exposed
            .into_iter()
            .map(|i| (i, !(gone[i as usize] && day >= 300) && rng.chance(0.8)))
            .collect();
        history.add_session((day as i64 * 86_400_000_000_000, "daily".into()), list);
    }
    let history_s = started.elapsed().as_secs_f64();
    let started = Instant::now();
    let can_cover = history.recently_matched(3, LANDMARKS);
    let recent_s = started.elapsed().as_secs_f64();

    // The selection: ~50% at random, nothing in 20 stretches of 300 m.
    let stretch_blocks: Vec<usize> = (0..20).map(|k| (k * 37 + 5) % blocks.len()).collect();
    let in_stretch = |i: usize| {
        let (b, s) = along[i];
        stretch_blocks.contains(&b) && (100.0..400.0).contains(&s)
    };
    let kept: Vec<bool> = (0..LANDMARKS)
        .map(|i| rng.chance(0.5) && !in_stretch(i))
        .collect();
    let candidate: Vec<bool> = kept.iter().map(|k| !k).collect();
    let scores: Vec<f64> = (0..LANDMARKS).map(|_| rng.uniform()).collect();
    let ids: Vec<u64> = (0..LANDMARKS as u64).collect();
    let order = ranking(&scores, &ids);
    let params = CoverageParams::default();

    let mut times = Vec::new();
    let mut report = None;
    for _ in 0..5 {
        let started = Instant::now();
        let r = coverage_pass(
            &positions, &kept, &candidate, &can_cover, &order, &cells, &params,
        );
        times.push(started.elapsed().as_secs_f64());
        report = Some(black_box(r));
    }
    times.sort_by(f64::total_cmp);
    let report = report.expect("five runs");

    println!("coverage floor: {LANDMARKS} landmarks, {SESSIONS} sessions of {BLOCKS_PER_DRIVE} blocks x {BLOCK_M} m");
    println!("  raw trail points          {raw}");
    println!(
        "  trail cells               {} ({} m), built in {:.3} s ({:.2} ms per session; one more over known roads {:.2} ms)",
        cells.len(),
        cells.cell_m(),
        cells_s,
        cells_s * 1e3 / SESSIONS as f64,
        last * 1e3
    );
    println!(
        "  trail cells memory        {:.1} MB",
        cells.bytes() as f64 / 1e6
    );
    println!(
        "  exposure history          {exposures_total} exposures in {:.3} s ({:.2} ms per session), {:.1} MB; recently_matched {:.2} ms, {} can cover",
        history_s,
        history_s * 1e3 / SESSIONS as f64,
        history.bytes() as f64 / 1e6,
        recent_s * 1e3,
        can_cover.iter().filter(|c| **c).count()
    );
    println!(
        "  coverage pass             median {:.1} ms (min {:.1}, max {:.1}) over 5 runs",
        times[2] * 1e3,
        times[0] * 1e3,
        times[4] * 1e3
    );
    println!(
        "  kept {} -> {} re-admitted; cells short {} -> {} of {}",
        kept.iter().filter(|k| **k).count(),
        report.readmitted.len(),
        report.points_short_before,
        report.points_short_after,
        report.points_checked
    );
}
