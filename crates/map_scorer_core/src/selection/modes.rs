//! Which landmarks to keep: the density threshold (the paper's rule or the robust one), a
//! drop fraction or a landmark budget, over the scores of any scorer (the model, or the baseline's distance driven while
//! observing, so that pruning and evaluation can compare them).

use super::density::{rule_threshold, Density, Peak, RuleParams};
use crate::core::LandmarkPredictors;

/// How to prune (the PruneMap service's modes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PruneMode {
    /// The density threshold of the selection rule in force.
    Auto,
    /// Drop the floor(f N) lowest-scoring landmarks; f in [0, 1).
    DropFraction(f64),
    /// Keep the best min(K, N).
    KeepCount(u64),
}

/// A prune request that cannot be met.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SelectError {
    /// A drop fraction outside [0, 1).
    #[error("drop_fraction must lie in [0, 1), got {0}")]
    DropFraction(f64),
    /// Scores and ids of different lengths.
    #[error("{scores} scores for {ids} landmarks")]
    Mismatch {
        /// Scores given.
        scores: usize,
        /// Ids given.
        ids: usize,
    },
}

/// What to keep, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// One flag per landmark, in input order.
    pub kept: Vec<bool>,
    /// The score threshold in force (Auto only; None when none applies).
    pub threshold: Option<f64>,
    /// The density the threshold came from.
    pub density: Option<Density>,
    /// Density peaks the rule left out (Auto only).
    pub ignored_peaks: Vec<Peak>,
    /// A sentence for logs and service replies.
    pub message: String,
}

/// Input order sorted best first: higher score first, ties to the lower id. NaN scores
/// rank last.
pub fn ranking(scores: &[f64], ids: &[u64]) -> Vec<usize> {
    ranking_vanished_last(scores, ids, &[])
}

/// [`ranking`], except that landmarks judged vanished (`vanished[i]`; an empty slice: none)
/// rank below every other, in the same order among themselves: a landmark that is not there
/// is the first to go whatever its paper score.
pub fn ranking_vanished_last(scores: &[f64], ids: &[u64], vanished: &[bool]) -> Vec<usize> {
    let gone = |i: usize| vanished.get(i).copied().unwrap_or(false);
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| {
        let (sa, sb) = (scores[a], scores[b]);
        gone(a)
            .cmp(&gone(b))
            .then(match (sa.is_nan(), sb.is_nan()) {
                (true, false) => std::cmp::Ordering::Greater,
                (false, true) => std::cmp::Ordering::Less,
                _ => sb.total_cmp(&sa),
            })
            .then(ids[a].cmp(&ids[b]))
    });
    order
}

/// Applies `mode` to `scores` (one per landmark, with its id); `rule` is the density rule of
/// [`PruneMode::Auto`].
pub fn select(
    scores: &[f64],
    ids: &[u64],
    mode: PruneMode,
    rule: &RuleParams,
) -> Result<Selection, SelectError> {
    select_vanished_last(scores, ids, &[], mode, rule)
}

/// [`select`] with the drop fraction and the budget ranking vanished landmarks
/// (`vanished[i]`) lowest ([`ranking_vanished_last`]); the auto rule's density is the
/// scores' alone (the caller drops the vanished ones whatever the threshold says).
pub fn select_vanished_last(
    scores: &[f64],
    ids: &[u64],
    vanished: &[bool],
    mode: PruneMode,
    rule: &RuleParams,
) -> Result<Selection, SelectError> {
    if scores.len() != ids.len() {
        return Err(SelectError::Mismatch {
            scores: scores.len(),
            ids: ids.len(),
        });
    }
    let n = scores.len();
    let keep_best = |count: usize| {
        let mut kept = vec![false; n];
        for &i in ranking_vanished_last(scores, ids, vanished)
            .iter()
            .take(count)
        {
            kept[i] = true;
        }
        kept
    };
    Ok(match mode {
        PruneMode::Auto => auto(scores, rule),
        PruneMode::DropFraction(f) => {
            if !(0.0..1.0).contains(&f) {
                return Err(SelectError::DropFraction(f));
            }
            let drop = (f * n as f64).floor() as usize;
            Selection {
                kept: keep_best(n - drop),
                threshold: None,
                density: None,
                ignored_peaks: Vec::new(),
                message: format!("dropped the {drop} lowest-scoring of {n} (fraction {f})"),
            }
        }
        PruneMode::KeepCount(k) => {
            let keep = (k as usize).min(n);
            Selection {
                kept: keep_best(keep),
                threshold: None,
                density: None,
                ignored_peaks: Vec::new(),
                message: format!("kept the {keep} best-scoring of {n}"),
            }
        }
    })
}

/// The density threshold over the finite scores. A landmark without a finite score (a NaN
/// from a predictor that could not be computed) says nothing about the density, and
/// dropping it would discard it for a missing value rather than a low score: it is left out
/// of the density, kept, and counted in the message.
fn auto(scores: &[f64], rule: &RuleParams) -> Selection {
    let n = scores.len();
    let finite: Vec<f64> = scores.iter().copied().filter(|s| s.is_finite()).collect();
    let unscored = n - finite.len();
    let threshold = rule_threshold(&finite, rule);
    let kept: Vec<bool> = match threshold.threshold {
        Some(t) => scores.iter().map(|&s| !s.is_finite() || s > t).collect(),
        None => vec![true; n],
    };
    let count = kept.iter().filter(|k| **k).count();
    let mut message = format!(
        "kept {count} of {n} ({} rule): {}",
        rule.rule.name(),
        threshold.reason
    );
    if unscored > 0 {
        message.push_str(&format!(
            "; warning: {unscored} landmark{} with no finite score kept (left out of the density)",
            if unscored == 1 { "" } else { "s" }
        ));
    }
    Selection {
        message,
        kept,
        threshold: threshold.threshold,
        density: threshold.density,
        ignored_peaks: threshold.ignored_peaks,
    }
}

/// The auto selection of a refit: the density threshold over its `scores`, except that a
/// model that fell back (`fitted` false: too few labels, no usable predictor) prunes
/// nothing: without a fitted score, unlabelled landmarks would be judged on a placeholder.
pub fn auto_selection(
    scores: &[f64],
    fitted: bool,
    ids: &[u64],
    rule: &RuleParams,
) -> Result<Selection, SelectError> {
    if !fitted {
        return Ok(Selection {
            kept: vec![true; scores.len()],
            threshold: None,
            density: None,
            ignored_peaks: Vec::new(),
            message: "no fitted model (see the warnings): every landmark kept".into(),
        });
    }
    select(scores, ids, PruneMode::Auto, rule)
}

/// Where scores come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scorer {
    /// The fitted score model.
    Model,
    /// The baseline (Dymczyk et al.): distance driven while observing.
    DistanceObserved,
}

impl Scorer {
    /// The baseline's scores of the core's rows (the model's come from the model's fit).
    pub fn baseline_scores(rows: &[LandmarkPredictors]) -> Vec<f64> {
        rows.iter().map(|r| r.distance_observed_m).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::selection::density::SelectionRule;

    const RULE: RuleParams = RuleParams::DEFAULT;

    fn paper(std_factor: f64) -> RuleParams {
        RuleParams {
            rule: SelectionRule::Paper,
            std_factor,
            ..RULE
        }
    }

    #[test]
    fn ties_go_to_the_lower_id_and_nan_ranks_last() {
        let scores = [0.5, 0.9, 0.5, f64::NAN, 0.1];
        let ids = [30, 10, 20, 5, 40];
        assert_eq!(ranking(&scores, &ids), vec![1, 2, 0, 4, 3]);
    }

    #[test]
    fn vanished_landmarks_rank_last_whatever_their_score() {
        let scores = [0.5, 0.9, 0.5, f64::NAN, 0.1];
        let ids = [30, 10, 20, 5, 40];
        let vanished = [false, true, false, false, true];
        assert_eq!(
            ranking_vanished_last(&scores, &ids, &vanished),
            vec![2, 0, 3, 1, 4]
        );
        let s =
            select_vanished_last(&scores, &ids, &vanished, PruneMode::KeepCount(3), &RULE).unwrap();
        assert_eq!(s.kept, [true, false, true, true, false]);
        let s = select_vanished_last(
            &scores,
            &ids,
            &vanished,
            PruneMode::DropFraction(0.2),
            &RULE,
        )
        .unwrap();
        assert_eq!(
            s.kept,
            [true, true, true, true, false],
            "the vanished 40 goes first"
        );
    }

    #[test]
    fn drop_fraction_and_keep_count() {
        let scores: Vec<f64> = (0..10).map(|i| i as f64).collect();
        let ids: Vec<u64> = (0..10).collect();
        let s = select(&scores, &ids, PruneMode::DropFraction(0.35), &RULE).unwrap();
        // floor(3.5) = 3 dropped: 0, 1, 2.
        assert_eq!(s.kept.iter().filter(|k| **k).count(), 7);
        assert!(!s.kept[2] && s.kept[3]);
        let s = select(&scores, &ids, PruneMode::KeepCount(4), &RULE).unwrap();
        assert_eq!(
            s.kept,
            [false, false, false, false, false, false, true, true, true, true]
        );
        let s = select(&scores, &ids, PruneMode::KeepCount(99), &RULE).unwrap();
        assert!(s.kept.iter().all(|k| *k));
        assert!(select(&scores, &ids, PruneMode::DropFraction(1.0), &RULE).is_err());
        assert!(select(&scores, &ids, PruneMode::DropFraction(-0.1), &RULE).is_err());
        assert!(select(&scores, &ids, PruneMode::DropFraction(f64::NAN), &RULE).is_err());
        assert!(select(&scores, &ids, PruneMode::DropFraction(0.0), &RULE)
            .unwrap()
            .kept
            .iter()
            .all(|k| *k));
    }

    #[test]
    fn auto_splits_two_clusters() {
        let mut scores: Vec<f64> = (0..30).map(|i| 0.1 + (i % 5) as f64 * 0.01).collect();
        scores.extend((0..70).map(|i| 0.9 + (i % 5) as f64 * 0.01));
        let ids: Vec<u64> = (0..100).collect();
        let s = select(&scores, &ids, PruneMode::Auto, &paper(0.0)).unwrap();
        assert_eq!(s.kept.iter().filter(|k| **k).count(), 70, "{}", s.message);
        assert!(s.threshold.is_some());
    }
}
