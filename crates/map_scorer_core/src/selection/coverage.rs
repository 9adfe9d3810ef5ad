//! The coverage floor (after maplab's per-keyframe minimum): whatever a selection rule keeps,
//! every point of the stored sessions' trails keeps `min_landmarks` landmarks that can cover
//! it within `radius_m`. Where a selection leaves a stretch short, the best-ranked discarded
//! landmarks that can cover it are re-admitted (DECISION_KEPT_COVERAGE), until it has enough
//! or none is left.
//!
//! A landmark *can cover* when it was matched in at least one of the last `recent_sessions`
//! sessions that exposed it (`core::exposure`) and in at least half of all the sessions that
//! exposed it (`scoring::selection_inputs`): a parked car that left covers nothing, nor does
//! a spot where cars park now and then, and a kept landmark that cannot cover does not count
//! toward anyone's floor.
//!
//! # Where the floor is checked: trail cells
//!
//! A year of daily drives is ~15M raw trail points over the same roads, so the points are
//! snapped to square cells of side c ([`TrailCells`], 1 m by default) and the floor is
//! checked once per cell, conservatively: with h = c·√2/2 (the farthest a point of a cell
//! lies from its centre) and the *reach* ρ = r − h − ε (ε = 1 µm of rounding allowance), a
//! cell is *covered* when at least m covering kept landmarks lie within ρ of its centre.
//! Each of them lies within ρ + h < r of every trail point in the cell, so a covered cell's
//! points are all covered, whichever points they were.
//!
//! # The order re-admission goes in
//!
//! The eligible landmarks (candidate, can cover, not kept, finite position, listed in the
//! ranking) are taken once each, in ranking order (best first); each is re-admitted if, at
//! its turn, some cell within ρ of it is still short, and then counts for every cell within
//! ρ of it. Ranking order rather than trail order because the cells have no meaningful order
//! (they merge many sessions, each driving the roads in its own direction), so a result
//! that depended on which short cell went first would be arbitrary; this one depends on the
//! ranking and the geometry only, and explains itself: a landmark was re-admitted because,
//! at its rank, a place near it still lacked cover.
//!
//! # Guarantees
//!
//! With N(p, d) the landmarks that can cover (kept, or eligible) within d of a point p:
//! - **Floor.** Every trail point p ends with at least min(m, N(p, r − c·√2)) kept covering
//!   landmarks within r of it. (A cell left short was short throughout, so every eligible
//!   landmark within ρ of its centre was re-admitted at its turn; and the disk of radius
//!   r − 2h − ε around p lies inside the disk of radius ρ around its cell's centre.) So a
//!   point stays short only when fewer than m landmarks that could cover it lie within
//!   r − c·√2 (28.6 m of the default 30): the cells cost at most c·√2 of the radius.
//! - **Best first.** When a landmark is re-admitted for a short cell, every better-ranked
//!   eligible landmark within ρ of that cell was re-admitted before it (the cell was short
//!   at their turns too: counts only grow).
//! - **Conservative, not minimal.** A cell counts only what lies within ρ of its centre, so
//!   a few landmarks more than the exact per-point rule needs can be re-admitted near the
//!   edge of the radius; and one re-admitted early is kept even if later ones would have
//!   sufficed for its cell.
//! - **Deterministic.** The result is a function of the values given and the ranking's
//!   order: cells are a set, the grids are sorted, and no hash map is ever iterated.
//!
//! Bad input never panics: landmarks whose position is not finite are never counted nor
//! re-admitted (counted in the report), indices out of range or repeated in the ranking are
//! skipped, and flags missing from a short slice read as false.

pub use crate::core::trail_cells::{TrailCells, DEFAULT_CELL_M};

use crate::core::exposure::MAX_RECENT;
use crate::core::spatial::IntMap;

/// The floor's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoverageParams {
    /// Kept covering landmarks each trail point needs (0: no floor).
    pub min_landmarks: u32,
    /// Within this distance, metres.
    pub radius_m: f64,
    /// A landmark covers when matched in one of its last this-many exposing sessions.
    pub recent_sessions: u32,
}

impl Default for CoverageParams {
    fn default() -> CoverageParams {
        CoverageParams {
            min_landmarks: 3,
            radius_m: 30.0,
            recent_sessions: 3,
        }
    }
}

impl CoverageParams {
    /// Checks the ranges: radius finite and positive, recent sessions 1..=64 (the exposure
    /// history keeps 64); an error names the parameter and says what is wrong with it.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if !(self.radius_m.is_finite() && self.radius_m > 0.0) {
            return Err((
                "coverage_radius_m",
                format!("must be finite and positive, got {}", self.radius_m),
            ));
        }
        if !(1..=MAX_RECENT).contains(&self.recent_sessions) {
            return Err((
                "coverage_recent_sessions",
                format!("must lie in 1..={MAX_RECENT}, got {}", self.recent_sessions),
            ));
        }
        Ok(())
    }
}

/// What the pass did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CoverageReport {
    /// The landmarks re-admitted, in the order they were (ranking order).
    pub readmitted: Vec<usize>,
    /// Trail cells checked (each stands for the trail points in it).
    pub points_checked: usize,
    /// Cells short before the pass.
    pub points_short_before: usize,
    /// Cells still short after it: no eligible landmark was left near them.
    pub points_short_after: usize,
    /// Landmarks left out because their position is not finite.
    pub positions_skipped: usize,
}

/// Rounding allowance on the reach, metres: distances in a map frame (|x| up to ~1e7 m) are
/// exact to ~1e-9 m, far below this.
const EPS_M: f64 = 1e-6;

/// Points bucketed on a square grid, stored sorted by bucket (compact, and iterated in a
/// fixed order): the landmark and short-cell lookups of the pass.
struct Buckets {
    size: f64,
    /// Bucket -> range of `items`.
    ranges: IntMap<(i64, i64), (u32, u32)>,
    /// (item, position), grouped by bucket, each bucket by item.
    items: Vec<(u32, [f64; 2])>,
}

impl Buckets {
    /// Buckets of side `size` (at least the query reach, so a query visits 3x3 buckets).
    fn build(points: impl Iterator<Item = (u32, [f64; 2])>, size: f64) -> Buckets {
        let key = |p: [f64; 2]| Self::key(p, size);
        let mut items: Vec<(u32, [f64; 2])> = points.collect();
        items.sort_by_key(|&(i, p)| (key(p), i));
        let mut ranges = IntMap::default();
        let mut start = 0;
        while start < items.len() {
            let k = key(items[start].1);
            let end = start + items[start..].partition_point(|&(_, p)| key(p) == k);
            ranges.insert(k, (start as u32, end as u32));
            start = end;
        }
        Buckets {
            size,
            ranges,
            items,
        }
    }

    fn key(p: [f64; 2], size: f64) -> (i64, i64) {
        // `as` saturates: absurd coordinates share an edge bucket, never panic.
        ((p[0] / size).floor() as i64, (p[1] / size).floor() as i64)
    }

    /// Calls `f(item)` for each item within `reach` of `q` until it returns false; the
    /// bucket holding `q` first (where an early stop is likeliest), then the others.
    fn within(&self, q: [f64; 2], reach: f64, mut f: impl FnMut(u32) -> bool) {
        let (x0, y0) = Self::key([q[0] - reach, q[1] - reach], self.size);
        let (x1, y1) = Self::key([q[0] + reach, q[1] + reach], self.size);
        let home = Self::key(q, self.size);
        let reach2 = reach * reach;
        let mut visit = |bucket: (i64, i64)| {
            let Some(&(a, b)) = self.ranges.get(&bucket) else {
                return true;
            };
            self.items[a as usize..b as usize].iter().all(|&(i, p)| {
                let (dx, dy) = (p[0] - q[0], p[1] - q[1]);
                dx * dx + dy * dy > reach2 || f(i)
            })
        };
        if !visit(home) {
            return;
        }
        for bx in x0..=x1 {
            for by in y0..=y1 {
                if (bx, by) != home && !visit((bx, by)) {
                    return;
                }
            }
        }
    }
}

fn finite(p: [f64; 2]) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

/// Re-admits the best-ranked dropped landmarks that can cover until every trail cell has
/// `min_landmarks` kept covering landmarks within the radius, or no candidate is left near
/// it (see the module doc for the cells, the order and the guarantees).
///
/// `kept[i]`: kept by the selection so far; `candidate[i]`: may be re-admitted (the caller
/// leaves out operator-dropped and not-in-map landmarks); `can_cover[i]`: matched recently
/// enough; `ranking`: indices best first (a candidate missing from it is never
/// re-admitted). All indexed like `positions`.
pub fn coverage_pass(
    positions: &[[f64; 2]],
    kept: &[bool],
    candidate: &[bool],
    can_cover: &[bool],
    ranking: &[usize],
    trail: &TrailCells,
    params: &CoverageParams,
) -> CoverageReport {
    let flag = |v: &[bool], i: usize| v.get(i).copied().unwrap_or(false);
    let mut report = CoverageReport {
        points_checked: trail.len(),
        positions_skipped: positions.iter().filter(|&&p| !finite(p)).count(),
        ..CoverageReport::default()
    };
    let need = params.min_landmarks;
    if need == 0 || trail.is_empty() {
        return report;
    }
    let reach = params.radius_m - trail.half_diagonal() - EPS_M;
    if reach.is_nan() || reach < 0.0 {
        // A radius inside a cell's half-diagonal (or not a number): nothing can be shown to
        // cover any cell.
        report.points_short_before = trail.len();
        report.points_short_after = trail.len();
        return report;
    }
    let size = reach.max(1.0);
    let covering = Buckets::build(
        (0..positions.len())
            .filter(|&i| flag(kept, i) && flag(can_cover, i) && finite(positions[i]))
            .map(|i| (i as u32, positions[i])),
        size,
    );
    // The short cells, with their counts (< need).
    let mut short: Vec<([f64; 2], u32)> = Vec::new();
    for centre in trail.centres() {
        let mut count = 0;
        covering.within(centre, reach, |_| {
            count += 1;
            count < need
        });
        if count < need {
            short.push((centre, count));
        }
    }
    report.points_short_before = short.len();
    let mut remaining = short.len();
    if remaining > 0 {
        report.readmitted = readmit(
            positions,
            |i| flag(candidate, i) && flag(can_cover, i) && !flag(kept, i),
            ranking,
            &mut short,
            &mut remaining,
            reach,
            need,
        );
    }
    report.points_short_after = remaining;
    report
}

/// The sweep over the eligible landmarks in ranking order: re-admits each that a short cell
/// within `reach` still needs, counting it for every short cell within reach.
fn readmit(
    positions: &[[f64; 2]],
    eligible: impl Fn(usize) -> bool,
    ranking: &[usize],
    short: &mut [([f64; 2], u32)],
    remaining: &mut usize,
    reach: f64,
    need: u32,
) -> Vec<usize> {
    let index = Buckets::build(
        short.iter().enumerate().map(|(j, s)| (j as u32, s.0)),
        reach.max(1.0),
    );
    let mut seen = vec![false; positions.len()];
    let mut near: Vec<u32> = Vec::new();
    let mut readmitted = Vec::new();
    for &i in ranking {
        if *remaining == 0 {
            break;
        }
        if i >= positions.len() || std::mem::replace(&mut seen[i], true) {
            continue;
        }
        if !(eligible(i) && finite(positions[i])) {
            continue;
        }
        near.clear();
        index.within(positions[i], reach, |j| {
            if short[j as usize].1 < need {
                near.push(j);
            }
            true
        });
        if near.is_empty() {
            continue;
        }
        readmitted.push(i);
        for &j in &near {
            let count = &mut short[j as usize].1;
            *count += 1;
            if *count == need {
                *remaining -= 1;
            }
        }
    }
    readmitted
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use proptest::prelude::*;

    /// Kept covering landmarks within `r` of `p` (brute force).
    fn covered(p: [f64; 2], positions: &[[f64; 2]], counts: impl Fn(usize) -> bool, r: f64) -> u32 {
        (0..positions.len())
            .filter(|&i| counts(i))
            .filter(|&i| (positions[i][0] - p[0]).hypot(positions[i][1] - p[1]) <= r)
            .count() as u32
    }

    /// The straight road: x in [0, 1000] at 0.25 m, landmarks every 10 m at y = 5.
    fn road() -> (Vec<[f64; 2]>, TrailCells, Vec<[f64; 2]>) {
        let points: Vec<[f64; 2]> = (0..=4000).map(|k| [k as f64 * 0.25, 0.0]).collect();
        let mut trail = TrailCells::default();
        trail.add(&points);
        let positions = (0..=100).map(|k| [k as f64 * 10.0, 5.0]).collect();
        (points, trail, positions)
    }

    /// The selection that drops the 200 m stretch 400 < x < 600 (19 landmarks): (kept,
    /// candidate).
    fn drop_stretch(positions: &[[f64; 2]]) -> (Vec<bool>, Vec<bool>) {
        let kept: Vec<bool> = positions
            .iter()
            .map(|p| !(p[0] > 400.0 && p[0] < 600.0))
            .collect();
        let candidate = kept.iter().map(|k| !k).collect();
        (kept, candidate)
    }

    /// A seeded shuffle of 0..n.
    fn shuffled(n: usize, seed: u64) -> Vec<usize> {
        let mut rng = Rng::new(seed);
        let mut order: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            order.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
        order
    }

    #[test]
    fn a_dropped_stretch_is_refilled_best_ranked_first() {
        let (points, trail, positions) = road();
        let n = positions.len();
        let (kept, candidate) = drop_stretch(&positions);
        let can_cover = vec![true; n];
        let ranking = shuffled(n, 5);
        let params = CoverageParams::default();
        let report = coverage_pass(
            &positions, &kept, &candidate, &can_cover, &ranking, &trail, &params,
        );
        assert_eq!(report.points_checked, 1001);
        assert!(report.points_short_before > 150, "{report:?}");
        assert_eq!(report.points_short_after, 0);
        assert!(!report.readmitted.is_empty() && report.readmitted.iter().all(|&i| candidate[i]));
        // In ranking order.
        let rank = |i: usize| ranking.iter().position(|&j| j == i).unwrap();
        assert!(report
            .readmitted
            .windows(2)
            .all(|w| rank(w[0]) < rank(w[1])));
        let mut now = kept.clone();
        for &i in &report.readmitted {
            now[i] = true;
        }
        // Every raw point has 3 within the radius.
        for &p in &points {
            assert!(covered(p, &positions, |i| now[i], 30.0) >= 3, "{p:?}");
        }
        // Best first: each re-admitted landmark's short cell had no better-ranked candidate
        // near it left out.
        let reach = 30.0 - trail.half_diagonal() - EPS_M;
        for &i in &report.readmitted {
            let ok = trail.centres().any(|c| {
                let near =
                    |j: usize| (positions[j][0] - c[0]).hypot(positions[j][1] - c[1]) <= reach;
                near(i) && (0..n).all(|j| !(candidate[j] && near(j) && rank(j) < rank(i)) || now[j])
            });
            assert!(ok, "landmark {i}");
        }
    }

    #[test]
    fn one_place_takes_exactly_the_best_ranked() {
        let mut trail = TrailCells::default();
        trail.add(&[[0.2, 0.2]]);
        let positions = vec![
            [5.0, 0.0],
            [0.0, 5.0],
            [-5.0, 0.0],
            [0.0, -5.0],
            [3.0, 3.0],
            [40.0, 0.0],
        ];
        let ranking = vec![5, 3, 1, 4, 0, 2];
        let report = coverage_pass(
            &positions,
            &[false; 6],
            &[true; 6],
            &[true; 6],
            &ranking,
            &trail,
            &CoverageParams::default(),
        );
        // 5 is best ranked but 40 m away: 3, 1, 4.
        assert_eq!(report.readmitted, vec![3, 1, 4]);
        assert_eq!(
            (report.points_short_before, report.points_short_after),
            (1, 0)
        );
    }

    #[test]
    fn candidates_that_cannot_cover_leave_the_stretch_short() {
        let (_, trail, positions) = road();
        let n = positions.len();
        let (kept, candidate) = drop_stretch(&positions);
        // The dropped ones left (a parked row): none can cover. And a kept landmark that
        // cannot cover counts for nobody: 300, 310 and 320 kept, but gone.
        let can_cover: Vec<bool> = (0..n)
            .map(|i| kept[i] && !(300.0..=320.0).contains(&positions[i][0]))
            .collect();
        let ranking: Vec<usize> = (0..n).collect();
        let params = CoverageParams::default();
        let report = coverage_pass(
            &positions, &kept, &candidate, &can_cover, &ranking, &trail, &params,
        );
        assert!(report.readmitted.is_empty());
        assert_eq!(report.points_short_after, report.points_short_before);
        // The stretch, and around 310 where only two covering landmarks remain in reach.
        let short_near_310 = {
            let all_cover = vec![true; n];
            let without = coverage_pass(
                &positions, &kept, &candidate, &all_cover, &ranking, &trail, &params,
            );
            assert_eq!(without.points_short_after, 0);
            report.points_short_after > without.points_short_before
        };
        assert!(short_near_310, "{report:?}");
    }

    #[test]
    fn input_order_does_not_change_what_is_readmitted() {
        let mut rng = Rng::new(3);
        let n = 400;
        let positions: Vec<[f64; 2]> = (0..n)
            .map(|_| [rng.range(0.0, 300.0), rng.range(-20.0, 20.0)])
            .collect();
        let ids: Vec<u64> = (0..n as u64).map(|i| i * 13 + 7).collect();
        // Sparse enough (~2.6 kept within reach of a place on average) to leave places short.
        let kept: Vec<bool> = (0..n).map(|_| rng.chance(0.03)).collect();
        let can_cover: Vec<bool> = (0..n).map(|_| rng.chance(0.8)).collect();
        let scores: Vec<f64> = (0..n).map(|_| rng.uniform()).collect();
        let sessions: Vec<Vec<[f64; 2]>> = (0..5)
            .map(|s| {
                (0..1200)
                    .map(|k| [k as f64 * 0.25, s as f64 * 0.3 - 0.6])
                    .collect()
            })
            .collect();
        let run = |perm: &[usize], session_order: &[usize]| {
            let pick = |v: &[bool]| perm.iter().map(|&i| v[i]).collect::<Vec<bool>>();
            let pos: Vec<[f64; 2]> = perm.iter().map(|&i| positions[i]).collect();
            let pid: Vec<u64> = perm.iter().map(|&i| ids[i]).collect();
            let psc: Vec<f64> = perm.iter().map(|&i| scores[i]).collect();
            let k = pick(&kept);
            let cand: Vec<bool> = k.iter().map(|x| !x).collect();
            let ranking = crate::selection::modes::ranking(&psc, &pid);
            let mut trail = TrailCells::default();
            for &s in session_order {
                trail.add(&sessions[s]);
            }
            let r = coverage_pass(
                &pos,
                &k,
                &cand,
                &pick(&can_cover),
                &ranking,
                &trail,
                &CoverageParams::default(),
            );
            let mut got: Vec<u64> = r.readmitted.iter().map(|&i| pid[i]).collect();
            got.sort();
            (got, r.points_short_before, r.points_short_after)
        };
        let identity: Vec<usize> = (0..n).collect();
        let want = run(&identity, &[0, 1, 2, 3, 4]);
        assert!(!want.0.is_empty() && want.1 > 0, "{want:?}");
        for seed in 0..5 {
            assert_eq!(run(&shuffled(n, seed), &shuffled(5, seed + 100)), want);
        }
    }

    #[test]
    fn bad_input_is_skipped_not_fatal() {
        let mut trail = TrailCells::default();
        trail.add(&[[0.0, 0.0], [f64::NAN, 0.0]]);
        let positions = vec![[f64::NAN, 1.0], [1.0, 1.0], [2.0, f64::INFINITY]];
        let report = coverage_pass(
            &positions,
            &[true],
            &[false, true, true],
            &[true, true, true],
            &[7, 1, 1, 0, 2],
            &trail,
            &CoverageParams::default(),
        );
        assert_eq!(report.readmitted, vec![1]);
        assert_eq!(report.positions_skipped, 2);
        assert_eq!(
            (report.points_short_before, report.points_short_after),
            (1, 1)
        );
        assert_eq!(trail.points_skipped(), 1);
        // A radius inside the cell: nothing can be shown to cover.
        let tiny = CoverageParams {
            radius_m: 0.5,
            ..CoverageParams::default()
        };
        let report = coverage_pass(
            &positions,
            &[true; 3],
            &[true; 3],
            &[true; 3],
            &[0, 1, 2],
            &trail,
            &tiny,
        );
        assert_eq!(
            (report.points_short_before, report.points_short_after),
            (1, 1)
        );
        // An infinite radius, and a landmark at 1e300 m: no panic, no endless grid walk.
        let far = [[1e300, -1e300], [1.0, 1.0]];
        let huge = CoverageParams {
            radius_m: f64::INFINITY,
            ..CoverageParams::default()
        };
        let report = coverage_pass(
            &far,
            &[false; 2],
            &[true; 2],
            &[true; 2],
            &[0, 1],
            &trail,
            &huge,
        );
        assert_eq!(report.readmitted, vec![0, 1]);
        let report = coverage_pass(
            &far,
            &[false; 2],
            &[true; 2],
            &[true; 2],
            &[0, 1],
            &trail,
            &CoverageParams::default(),
        );
        assert_eq!((report.readmitted, report.points_short_after), (vec![1], 1));
        // No floor.
        let none = CoverageParams {
            min_landmarks: 0,
            ..CoverageParams::default()
        };
        let report = coverage_pass(&positions, &[], &[], &[], &[], &trail, &none);
        assert_eq!(report.points_short_before, 0);
    }

    #[test]
    fn params_are_checked() {
        assert_eq!(CoverageParams::default().validate(), Ok(()));
        for bad in [
            CoverageParams {
                radius_m: 0.0,
                ..CoverageParams::default()
            },
            CoverageParams {
                radius_m: f64::NAN,
                ..CoverageParams::default()
            },
            CoverageParams {
                recent_sessions: 0,
                ..CoverageParams::default()
            },
            CoverageParams {
                recent_sessions: 65,
                ..CoverageParams::default()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        /// The floor guarantee over raw trail points, by brute force: every point ends with
        /// min(m, N(p, r - c·√2)) kept covering landmarks within r.
        #[test]
        fn no_raw_trail_point_is_left_under_covered(
            seed in any::<u64>(),
            n in 0usize..120,
            need in 1u32..6,
            radius in 3.0f64..40.0,
            cell in 0.25f64..3.0,
        ) {
            let mut rng = Rng::new(seed);
            let positions: Vec<[f64; 2]> =
                (0..n).map(|_| [rng.range(-60.0, 60.0), rng.range(-60.0, 60.0)]).collect();
            let kept: Vec<bool> = (0..n).map(|_| rng.chance(0.3)).collect();
            let candidate: Vec<bool> = kept.iter().map(|&k| !k && rng.chance(0.8)).collect();
            let can_cover: Vec<bool> = (0..n).map(|_| rng.chance(0.8)).collect();
            let ranking = shuffled(n, seed ^ 1);
            let mut trail = TrailCells::new(cell);
            let mut points = Vec::new();
            for _ in 0..3 {
                let (mut x, mut y) = (rng.range(-50.0, 50.0), rng.range(-50.0, 50.0));
                let heading = rng.range(0.0, std::f64::consts::TAU);
                let session: Vec<[f64; 2]> = (0..200)
                    .map(|_| {
                        x += 0.25 * heading.cos() + rng.normal() * 0.1;
                        y += 0.25 * heading.sin() + rng.normal() * 0.1;
                        [x, y]
                    })
                    .collect();
                trail.add(&session);
                points.extend(session);
            }
            let params = CoverageParams { min_landmarks: need, radius_m: radius, recent_sessions: 3 };
            let report = coverage_pass(&positions, &kept, &candidate, &can_cover, &ranking, &trail, &params);
            let mut now = kept.clone();
            for &i in &report.readmitted {
                prop_assert!(candidate[i] && can_cover[i] && !kept[i]);
                now[i] = true;
            }
            let pool = |i: usize| can_cover[i] && (kept[i] || candidate[i]);
            let inner = radius - cell * std::f64::consts::SQRT_2;
            for &p in &points {
                let have = covered(p, &positions, |i| now[i] && can_cover[i], radius);
                let could = if inner > 0.0 { covered(p, &positions, pool, inner) } else { 0 };
                prop_assert!(have >= need.min(could), "{:?}: {} < min({}, {})", p, have, need, could);
            }
        }
    }
}
