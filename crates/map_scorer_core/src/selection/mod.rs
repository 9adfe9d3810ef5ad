//! Which landmarks the localiser keeps: the selection rule over the scores, the safety rails
//! that bound what any rule may discard, the operator's pins, and the decision each landmark
//! ends up with. Pure computation, like the model it follows.
//!
//! [`decide`] runs the steps in this order, each on what the previous one left:
//! 1. the mode in force ([`policy`]) over the landmarks of the latest prior map: the density
//!    rule (auto), a drop fraction or a landmark budget ([`modes`]);
//!    then every landmark judged vanished (persistence below `persistence_min`) is
//!    dropped (`dropped_vanished`), whatever its score; the drop fraction and the budget
//!    rank them lowest;
//! 2. the drop cap (auto only): never more than `max_drop_fraction` of the map's scored
//!    landmarks that are still there discarded (the vanished ones do not count: they are
//!    not there); the best-ranked of the rest are kept (`kept_cap`);
//! 3. the operator's pins (kept or dropped whatever the score);
//! 4. the coverage floor ([`coverage`]), in every mode: the best-ranked discarded landmarks
//!    that can cover a short stretch of the stored trails are re-admitted (`kept_coverage`).
//!
//! Each landmark's [`Decision`] names the step that settled it, with the precedence of
//! [`decision`] (pins, vanished, not in the map, coverage, cap, score).
//!
//! - `density.rs`: the score density (MATLAB's `ksdensity` bandwidth) and the threshold rules;
//! - `modes.rs`: the prune modes (auto, drop fraction, keep count) and the ranking;
//! - `coverage.rs`: the coverage floor over the stored sessions' trails;
//! - `policy.rs`: the selection in force (mode and pins), as stored in the state;
//! - `decision.rs`: the per-landmark decision and its precedence.

pub mod coverage;
pub mod decision;
pub mod density;
pub mod modes;
pub mod policy;

pub use decision::Decision;

use coverage::{coverage_pass, CoverageParams, CoverageReport, TrailCells};
use density::{Density, Peak};
use modes::{PruneMode, SelectError};
use policy::SelectionInForce;
use serde::{Deserialize, Serialize};

/// The safety rails' parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct RailParams {
    /// The auto selection discards at most this fraction of the map's scored landmarks.
    pub max_drop_fraction: f64,
    /// The coverage floor.
    pub coverage: CoverageParams,
}

impl Default for RailParams {
    fn default() -> Self {
        RailParams {
            max_drop_fraction: 0.5,
            coverage: CoverageParams::default(),
        }
    }
}

/// What the selection is made from, one entry per landmark in the same order.
#[derive(Debug, Clone, Copy)]
pub struct Candidates<'a> {
    /// Landmark ids.
    pub ids: &'a [u64],
    /// Scores (NaN: none).
    pub scores: &'a [f64],
    /// Whether the latest prior map holds it.
    pub in_map: &'a [bool],
    /// Map-frame (x, y).
    pub positions: &'a [[f64; 2]],
    /// Whether it may count toward the coverage floor (matched recently enough).
    pub can_cover: &'a [bool],
    /// Whether it is judged vanished (persistence below `persistence_min`): dropped in
    /// every mode, outside the drop cap, never re-admitted; only a keep pin keeps it.
    pub vanished: &'a [bool],
    /// The stored sessions' trails.
    pub trail: &'a TrailCells,
    /// Whether the scores come from a fitted model: without one the auto selection keeps
    /// all (unlabelled landmarks would be judged on a placeholder).
    pub fitted: bool,
}

/// When the drop cap bound.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CapReport {
    /// Landmarks the rule wanted to discard.
    pub wanted: usize,
    /// Landmarks the cap allowed to discard.
    pub allowed: usize,
}

/// How the selection went, beside the decisions: what summary.json and the diagnostics say.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SelectionReport {
    /// The selection in force, in a line.
    pub policy: String,
    /// Set when the drop cap bound.
    pub cap: Option<CapReport>,
    /// Landmarks the coverage floor re-admitted.
    pub coverage_readmitted: usize,
    /// Trail points (cells) checked.
    pub coverage_points_checked: usize,
    /// Trail points still short after re-admission (no candidate left near them).
    pub coverage_points_short: usize,
    /// Landmarks judged vanished (decision dropped_vanished).
    #[serde(default)]
    pub vanished: usize,
    /// Set when more than `max_drop_fraction` of the map's landmarks are judged vanished:
    /// a wrong map or frame is likelier than a vanished city (the diagnostics go to ERROR).
    #[serde(default)]
    pub vanished_over_cap: bool,
}

/// The outcome of [`decide`].
#[derive(Debug, Clone, PartialEq)]
pub struct Decided {
    /// One per landmark, in input order.
    pub decisions: Vec<Decision>,
    /// The score threshold of the auto rule (None: none applies).
    pub threshold: Option<f64>,
    /// The density it came from.
    pub density: Option<Density>,
    /// Density peaks the rule left out.
    pub ignored_peaks: Vec<Peak>,
    /// A sentence for logs and service replies.
    pub message: String,
    /// The rails and pins at work.
    pub report: SelectionReport,
}

impl Decided {
    /// Whether each landmark goes into the pruned map.
    pub fn kept(&self) -> Vec<bool> {
        self.decisions.iter().map(|d| d.kept()).collect()
    }
}

/// Decides every landmark: the mode of `policy`, the cap, the pins, the coverage floor (see
/// the module doc).
pub fn decide(
    c: &Candidates,
    policy: &SelectionInForce,
    rule: &density::RuleParams,
    rails: &RailParams,
) -> Result<Decided, SelectError> {
    let n = c.ids.len();
    for len in [
        c.scores.len(),
        c.in_map.len(),
        c.positions.len(),
        c.can_cover.len(),
        c.vanished.len(),
    ] {
        if len != n {
            return Err(SelectError::Mismatch {
                scores: len,
                ids: n,
            });
        }
    }
    // 1. The mode, over the landmarks of the latest prior map only.
    let in_map: Vec<usize> = (0..n).filter(|&i| c.in_map[i]).collect();
    let scores: Vec<f64> = in_map.iter().map(|&i| c.scores[i]).collect();
    let ids: Vec<u64> = in_map.iter().map(|&i| c.ids[i]).collect();
    let vanished: Vec<bool> = in_map.iter().map(|&i| c.vanished[i]).collect();
    let selection = if policy.mode == PruneMode::Auto && !c.fitted {
        modes::Selection {
            kept: vec![true; in_map.len()],
            threshold: None,
            density: None,
            ignored_peaks: Vec::new(),
            message: "no fitted model (see the warnings): every landmark kept".into(),
        }
    } else {
        modes::select_vanished_last(&scores, &ids, &vanished, policy.mode, rule)?
    };
    let mut decisions = vec![Decision::NotInMap; n];
    for (&i, &kept) in in_map.iter().zip(&selection.kept) {
        decisions[i] = if kept {
            Decision::KeptScore
        } else {
            Decision::DroppedScore
        };
    }
    let order = modes::ranking_vanished_last(c.scores, c.ids, c.vanished);
    let mut report = SelectionReport {
        policy: policy.describe(),
        ..Default::default()
    };
    let mut message = selection.message.clone();
    // 1b. Vanished landmarks: dropped whatever the mode made of their score (they are not
    // there), before the cap, which they do not count toward.
    let vanished_in_map = apply_vanished(&mut decisions, c, &vanished, rails, &mut report);
    if let Some(note) = vanished_note(&report, vanished_in_map, in_map.len(), rails) {
        message.push_str(&note);
    }
    // 2. The drop cap over what is there: the lowest-ranked `allowed` stay dropped.
    if policy.mode == PruneMode::Auto {
        report.cap = apply_cap(
            &mut decisions,
            &order,
            in_map.len() - vanished_in_map,
            rails.max_drop_fraction,
        );
        if let Some(cap) = report.cap {
            message.push_str(&format!(
                "; the rule would discard {} but max_drop_fraction {} allows {}: the best-ranked {} of them kept",
                cap.wanted,
                rails.max_drop_fraction,
                cap.allowed,
                cap.wanted - cap.allowed
            ));
        }
    }
    // 3. The pins.
    for (i, id) in c.ids.iter().enumerate() {
        if policy.keep_ids.contains(id) {
            decisions[i] = Decision::KeptOperator;
        } else if policy.drop_ids.contains(id) {
            decisions[i] = Decision::DroppedOperator;
        }
    }
    // 4. The coverage floor.
    let coverage = apply_coverage(&mut decisions, c, &order, &rails.coverage);
    report.coverage_readmitted = coverage.readmitted.len();
    report.coverage_points_checked = coverage.points_checked;
    report.coverage_points_short = coverage.points_short_after;
    if !coverage.readmitted.is_empty() || coverage.points_short_after > 0 {
        message.push_str(&format!(
            "; coverage floor ({} within {} m): {} re-admitted, {} of {} trail points still short",
            rails.coverage.min_landmarks,
            rails.coverage.radius_m,
            coverage.readmitted.len(),
            coverage.points_short_after,
            coverage.points_checked
        ));
    }
    if !(policy.keep_ids.is_empty() && policy.drop_ids.is_empty()) {
        message.push_str(&format!(
            "; pins: {} kept, {} dropped",
            policy.keep_ids.len(),
            policy.drop_ids.len()
        ));
    }
    let kept = decisions.iter().filter(|d| d.kept()).count();
    Ok(Decided {
        message: format!("{kept} of {n} kept; {message}"),
        decisions,
        threshold: selection.threshold,
        density: selection.density,
        ignored_peaks: selection.ignored_peaks,
        report,
    })
}

/// Marks every vanished landmark `dropped_vanished` and reports the count, and whether more
/// than `max_drop_fraction` of the map's landmarks are vanished. `map_vanished` holds one
/// flag per landmark of the latest prior map; returns how many of those are vanished.
fn apply_vanished(
    decisions: &mut [Decision],
    c: &Candidates,
    map_vanished: &[bool],
    rails: &RailParams,
    report: &mut SelectionReport,
) -> usize {
    for (d, gone) in decisions.iter_mut().zip(c.vanished) {
        if *gone {
            *d = Decision::DroppedVanished;
        }
    }
    report.vanished = c.vanished.iter().filter(|v| **v).count();
    let vanished_in_map = map_vanished.iter().filter(|v| **v).count();
    report.vanished_over_cap =
        vanished_in_map as f64 > rails.max_drop_fraction * map_vanished.len() as f64;
    vanished_in_map
}

/// The message's words on the vanished landmarks, if any.
fn vanished_note(
    report: &SelectionReport,
    vanished_in_map: usize,
    map_size: usize,
    rails: &RailParams,
) -> Option<String> {
    if report.vanished == 0 {
        return None;
    }
    let mut note = format!("; {} judged vanished (dropped)", report.vanished);
    if report.vanished_over_cap {
        note.push_str(&format!(
            "; error: {vanished_in_map} of the map's {map_size} landmarks judged vanished, more than \
             max_drop_fraction {}: a wrong map or frame is likelier than a vanished city",
            rails.max_drop_fraction
        ));
    }
    Some(note)
}

/// Keeps (as `kept_cap`) the best-ranked score-dropped landmarks beyond the cap:
/// floor(max_drop_fraction x scored) may be discarded. Returns the cap when it bound.
fn apply_cap(
    decisions: &mut [Decision],
    order: &[usize],
    scored: usize,
    max_drop_fraction: f64,
) -> Option<CapReport> {
    let dropped: Vec<usize> = order
        .iter()
        .copied()
        .filter(|&i| decisions[i] == Decision::DroppedScore)
        .collect();
    let allowed = (max_drop_fraction * scored as f64).floor() as usize;
    if dropped.len() <= allowed {
        return None;
    }
    // `dropped` is best first: all but the last `allowed` are kept.
    for &i in &dropped[..dropped.len() - allowed] {
        decisions[i] = Decision::KeptCap;
    }
    Some(CapReport {
        wanted: dropped.len(),
        allowed,
    })
}

/// Re-admits (as `kept_coverage`) score-dropped landmarks where the trails fall short.
fn apply_coverage(
    decisions: &mut [Decision],
    c: &Candidates,
    order: &[usize],
    params: &CoverageParams,
) -> CoverageReport {
    let kept: Vec<bool> = decisions.iter().map(|d| d.kept()).collect();
    let candidate: Vec<bool> = decisions
        .iter()
        .map(|d| *d == Decision::DroppedScore)
        .collect();
    let report = coverage_pass(
        c.positions,
        &kept,
        &candidate,
        c.can_cover,
        order,
        c.trail,
        params,
    );
    for &i in &report.readmitted {
        decisions[i] = Decision::KeptCoverage;
    }
    report
}

impl RailParams {
    /// Checks the values; the error names the parameter.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if !(0.0..=1.0).contains(&self.max_drop_fraction) {
            return Err((
                "max_drop_fraction",
                format!("must lie in [0, 1], got {}", self.max_drop_fraction),
            ));
        }
        self.coverage.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeSet;

    /// `n` landmarks on a straight road every 10 m, scores falling along it.
    struct Road {
        ids: Vec<u64>,
        scores: Vec<f64>,
        in_map: Vec<bool>,
        positions: Vec<[f64; 2]>,
        can_cover: Vec<bool>,
        vanished: Vec<bool>,
        trail: TrailCells,
    }

    impl Road {
        fn new(scores: Vec<f64>) -> Road {
            let n = scores.len();
            Road {
                ids: (0..n as u64).map(|i| 100 + i).collect(),
                scores,
                in_map: vec![true; n],
                positions: (0..n).map(|i| [i as f64 * 10.0, 3.0]).collect(),
                can_cover: vec![true; n],
                vanished: vec![false; n],
                trail: TrailCells::default(),
            }
        }

        fn decide(&self, policy: &SelectionInForce, rails: &RailParams) -> Decided {
            decide(
                &Candidates {
                    ids: &self.ids,
                    scores: &self.scores,
                    in_map: &self.in_map,
                    positions: &self.positions,
                    can_cover: &self.can_cover,
                    vanished: &self.vanished,
                    trail: &self.trail,
                    fitted: true,
                },
                policy,
                &density::RuleParams::DEFAULT,
                rails,
            )
            .unwrap()
        }
    }

    fn count(d: &Decided, which: Decision) -> usize {
        d.decisions.iter().filter(|x| **x == which).count()
    }

    fn mode(mode: PruneMode) -> SelectionInForce {
        SelectionInForce {
            mode,
            ..Default::default()
        }
    }

    /// 30 landmarks around 0.9 and 70 around 0.1: the rule wants to drop 70 of 100.
    fn two_clusters() -> Vec<f64> {
        (0..100)
            .map(|i| {
                if i < 30 {
                    0.9 + (i % 5) as f64 * 0.01
                } else {
                    0.1 + (i % 5) as f64 * 0.01
                }
            })
            .collect()
    }

    #[test]
    fn the_cap_keeps_the_best_ranked_beyond_max_drop_fraction_in_auto_only() {
        // Expected: the rule drops the 70 low ones; a cap of 0.5 allows 50: the 20
        // best-ranked of the 70 are kept_cap, 50 dropped_score.
        let road = Road::new(two_clusters());
        let d = road.decide(&SelectionInForce::default(), &RailParams::default());
        assert_eq!(count(&d, Decision::KeptScore), 30, "{}", d.message);
        assert_eq!(count(&d, Decision::KeptCap), 20);
        assert_eq!(count(&d, Decision::DroppedScore), 50);
        assert_eq!(
            d.report.cap,
            Some(CapReport {
                wanted: 70,
                allowed: 50
            })
        );
        assert!(d.message.contains("max_drop_fraction"), "{}", d.message);
        let order = modes::ranking(&road.scores, &road.ids);
        let worst_kept = order.iter().rposition(|&i| d.decisions[i].kept()).unwrap();
        let best_dropped = order
            .iter()
            .position(|&i| d.decisions[i] == Decision::DroppedScore)
            .unwrap();
        assert!(worst_kept < best_dropped, "the cap keeps the best-ranked");
        // No cap at 1, and none on an explicit mode.
        let free = RailParams {
            max_drop_fraction: 1.0,
            ..Default::default()
        };
        let d = road.decide(&SelectionInForce::default(), &free);
        assert_eq!(
            (count(&d, Decision::DroppedScore), d.report.cap),
            (70, None)
        );
        let d = road.decide(&mode(PruneMode::KeepCount(10)), &RailParams::default());
        assert_eq!(count(&d, Decision::DroppedScore), 90);
    }

    #[test]
    fn pins_come_first_then_not_in_the_map_then_the_score() {
        // Expected: 100 (best) pinned dropped, 199 (worst) pinned kept, 150 not in the
        // latest map (not_in_map even though a score would drop or keep it), 101 pinned
        // kept and not in the map: the pin wins.
        let mut road = Road::new(two_clusters());
        road.in_map[50] = false;
        road.in_map[1] = false;
        let policy = SelectionInForce {
            mode: PruneMode::KeepCount(40),
            keep_ids: BTreeSet::from([199, 101]),
            drop_ids: BTreeSet::from([100]),
            ..Default::default()
        };
        let d = road.decide(&policy, &RailParams::default());
        assert_eq!(d.decisions[0], Decision::DroppedOperator);
        assert_eq!(d.decisions[99], Decision::KeptOperator);
        assert_eq!(d.decisions[1], Decision::KeptOperator);
        assert_eq!(d.decisions[50], Decision::NotInMap);
        // The mode counts the 98 landmarks of the map: 40 kept by score, of which the pin
        // on 100 takes one.
        assert_eq!(count(&d, Decision::KeptScore), 39);
        assert_eq!(d.kept().iter().filter(|k| **k).count(), 41);
    }

    #[test]
    fn nan_scores_are_kept_by_auto_and_dropped_last_by_budgets() {
        let mut scores = two_clusters();
        scores[3] = f64::NAN;
        let road = Road::new(scores);
        let free = RailParams {
            max_drop_fraction: 1.0,
            ..Default::default()
        };
        let d = road.decide(&SelectionInForce::default(), &free);
        assert_eq!(d.decisions[3], Decision::KeptScore, "{}", d.message);
        let d = road.decide(&mode(PruneMode::KeepCount(99)), &free);
        assert_eq!(d.decisions[3], Decision::DroppedScore);
    }

    #[test]
    fn the_coverage_floor_readmits_the_best_ranked_near_a_short_stretch_in_every_mode() {
        // Expected: a trail along the whole road (0..1000 m); keep_count 5 keeps the first
        // five (scores fall along the road), so the far stretch has none within 30 m; the
        // floor re-admits the best-ranked near each short point until 3 are within 30 m.
        let scores: Vec<f64> = (0..100).map(|i| 1.0 - i as f64 / 100.0).collect();
        let mut road = Road::new(scores);
        let trail: Vec<[f64; 2]> = (0..=1000).map(|x| [x as f64, 0.0]).collect();
        road.trail.add(&trail);
        // Landmarks 60..70 cannot cover (not matched lately): none of them may be
        // re-admitted, and the stretch around them must then use its neighbours.
        for i in 60..70 {
            road.can_cover[i] = false;
        }
        let d = road.decide(&mode(PruneMode::KeepCount(5)), &RailParams::default());
        assert_eq!(count(&d, Decision::KeptScore), 5);
        assert!(count(&d, Decision::KeptCoverage) > 50, "{}", d.message);
        assert!((60..70).all(|i| d.decisions[i] == Decision::DroppedScore));
        let near = |i: usize, p: [f64; 2], r: f64| {
            let q = road.positions[i];
            ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt() <= r
        };
        let covering = |p: [f64; 2], kept_only: bool, r: f64| {
            (0..100)
                .filter(|&i| road.can_cover[i] && (!kept_only || d.decisions[i].kept()))
                .filter(|&i| near(i, p, r))
                .count()
        };
        let short: Vec<[f64; 2]> = trail
            .iter()
            .copied()
            .filter(|&p| covering(p, true, 30.0) < 3)
            .collect();
        // A point stays short only when every landmark that could cover it from within the
        // radius less the trail cells' diagonal (1.42 m: the floor is checked per 1 m cell,
        // conservatively) is kept: around the non-covering 600..690 m, and at the road's end
        // (990 m is the last landmark).
        assert!(d.report.coverage_points_short > 0);
        let reach = 30.0 - 2f64.sqrt();
        assert!(short
            .iter()
            .all(|&p| covering(p, true, 30.0) >= covering(p, false, reach).min(3)));
        assert!(short.iter().any(|p| p[0] == 645.0) && short.iter().any(|p| p[0] == 1000.0));
        assert!(d.message.contains("coverage floor"), "{}", d.message);
    }

    #[test]
    fn vanished_landmarks_are_dropped_in_every_mode_outside_the_cap_and_only_a_keep_pin_keeps_one()
    {
        // 100 landmarks, scores falling along the road; 10 of the best judged vanished.
        let scores: Vec<f64> = (0..100).map(|i| 1.0 - i as f64 / 100.0).collect();
        let mut road = Road::new(scores);
        for i in 0..10 {
            road.vanished[i] = true;
        }
        for policy in [
            mode(PruneMode::Auto),
            mode(PruneMode::KeepCount(95)),
            mode(PruneMode::DropFraction(0.05)),
        ] {
            let d = road.decide(&policy, &RailParams::default());
            assert!(
                (0..10).all(|i| d.decisions[i] == Decision::DroppedVanished),
                "{}",
                d.message
            );
            assert_eq!(d.report.vanished, 10);
            assert!(!d.report.vanished_over_cap);
        }
        // A budget of 95 keeps the 90 that are there: the vanished rank last, not the
        // lowest scores.
        let d = road.decide(&mode(PruneMode::KeepCount(95)), &RailParams::default());
        assert_eq!(count(&d, Decision::KeptScore), 90);
        // Outside the cap: a cap of 0 keeps every score-dropped landmark, but not these.
        let no_drops = RailParams {
            max_drop_fraction: 0.0,
            ..RailParams::default()
        };
        let d = road.decide(&mode(PruneMode::Auto), &no_drops);
        assert_eq!(count(&d, Decision::DroppedVanished), 10);
        assert_eq!(count(&d, Decision::DroppedScore), 0);
        assert!(d.report.vanished_over_cap, "10 of 100 > 0 x 100");
        assert!(d.message.contains("wrong map or frame"), "{}", d.message);
        // Never re-admitted by the coverage floor, even where the trail is short.
        road.trail
            .add(&(0..=1000).map(|x| [x as f64, 0.0]).collect::<Vec<_>>());
        let d = road.decide(&mode(PruneMode::KeepCount(5)), &RailParams::default());
        assert!(count(&d, Decision::KeptCoverage) > 0);
        assert!((0..10).all(|i| d.decisions[i] == Decision::DroppedVanished));
        // A keep pin overrides it; a drop pin stays a drop pin.
        let mut pinned = mode(PruneMode::Auto);
        pinned.keep_ids.insert(road.ids[0]);
        pinned.drop_ids.insert(road.ids[1]);
        let d = road.decide(&pinned, &RailParams::default());
        assert_eq!(d.decisions[0], Decision::KeptOperator);
        assert_eq!(d.decisions[1], Decision::DroppedOperator);
        assert_eq!(d.decisions[2], Decision::DroppedVanished);
    }
}
