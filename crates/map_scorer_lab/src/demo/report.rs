//! What the demo writes about itself: summary.json as one typed struct (serde keeps the
//! keys in declaration order, so the fields are declared in the file's order) and report.md
//! rendered from it, the checks and the week-by-week history. Kept out of the CLI so that
//! the figures and the text stay one tested piece of library code.

use super::truth::{Split, TruthCounts};
use crate::scoring::ModelSummary;
use crate::selection::density::Peak;
use serde::{Serialize, Serializer};
use std::collections::BTreeMap;

/// The trivial rule's text, as summary.json and report.md name it.
pub const TRIVIAL_RULE: &str = "discard every landmark with no detection in the training weeks";

/// summary.json. Its keys are in alphabetical order (the order of the file since it was
/// first written), so new fields go where their names sort.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Of the last training week's proposed candidates, the share that are new permanent
    /// objects: re-erected poles or other statics the prior map lacks (null: none
    /// proposed; see `demo::growth`).
    #[serde(serialize_with = "crate::scoring::nan_as_null::serialize")]
    pub added_precision: f64,
    /// Of the re-erected poles, the share the last training week proposes (null: none).
    #[serde(serialize_with = "crate::scoring::nan_as_null::serialize")]
    pub added_recall: f64,
    /// With a sensor that does not see all round: what the same training bags give when
    /// it is taken for a 360-degree sensor at the vehicle's origin (no `sensors`
    /// configured); absent with the lidar.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub all_round: Option<AllRound>,
    /// How the evaluation's filter associated the held-out drives' detections: `map` (its
    /// own association against the map under evaluation) or `localiser`.
    pub association: &'static str,
    /// Candidates the last training week proposes.
    pub candidates_proposed: usize,
    /// The demo's checks, by name.
    #[serde(serialize_with = "checks_by_name")]
    pub checks: Vec<Check>,
    /// The week the removed landmarks went.
    pub construction_week: u32,
    /// Landmarks per decision (every decision name, zero included).
    pub decisions: BTreeMap<String, u64>,
    /// Of the discarded, the fraction truly transient or removed.
    pub discard_precision: f64,
    /// Of the truly transient, the fraction discarded.
    pub discard_recall: f64,
    /// Of the last week's proposals, those that are objects the prior map holds.
    pub duplicates_proposed: usize,
    /// Wall time of the whole demo, seconds.
    pub elapsed_s: f64,
    /// Failure drop rate per scorer.
    pub failure_drop_rate: FailureRates,
    /// Held-out weeks.
    pub heldout: u32,
    /// Landmarks kept at the auto threshold.
    pub kept: usize,
    /// Landmarks in the map.
    pub landmarks: usize,
    /// Largest position error on the held-out weeks with the auto map and the last training
    /// week's proposals added to it, metres.
    pub max_error_added_m: f64,
    /// Largest position error on the held-out weeks with the auto map, metres.
    pub max_error_auto_m: f64,
    /// ... with the full map.
    pub max_error_full_m: f64,
    /// The model in force.
    pub model: SummaryModel,
    /// Per re-erected pole (its world object's index as text): the training sessions from
    /// its erection until first proposed, that session included; null if never.
    pub proposal_delay_sessions: BTreeMap<String, Option<u32>>,
    /// Random's failure drop rate per seed.
    pub random_failure_rates: Vec<f64>,
    /// Per removed landmark (id as text): the training sessions from the construction week
    /// on until the first that discards it; null if none does.
    pub removal_delay_sessions: BTreeMap<String, Option<u32>>,
    /// Of the removed, the fraction discarded.
    pub removed_recall: f64,
    /// Position RMSE on the held-out weeks with the auto map (the worst drive's), metres.
    pub rmse_auto_m: f64,
    /// ... with the full map.
    pub rmse_full_m: f64,
    /// Seed of the simulated campus.
    pub seed: u64,
    /// The selection in force and the rails that bound.
    pub selection: crate::selection::SelectionReport,
    /// The simulated sensor: `lidar` (360 degrees, 30 m) or `camera` (90 degrees, 25 m).
    pub sensor: &'static str,
    /// sigma_max on the held-out weeks with the auto map and the last training week's
    /// proposals added to it (worst drive), metres.
    pub sigma_max_added_m: f64,
    /// sigma_max on the held-out weeks with the map kept at the auto threshold (worst
    /// drive), metres.
    pub sigma_max_auto_m: f64,
    /// ... with the full map.
    pub sigma_max_full_m: f64,
    /// Static landmarks discarded at the auto threshold.
    pub statics_discarded: usize,
    /// The auto threshold (None: keep all).
    pub threshold: Option<f64>,
    /// Of the last week's proposals, those that are no object of the world at all (parked
    /// cars, people, clutter).
    pub transients_proposed: usize,
    /// The trivial rule beside the auto selection.
    pub trivial_rule: TrivialRule,
    /// Landmarks of each kind.
    pub truth: TruthCounts,
    /// Landmarks judged vanished by the persistence estimate (decision dropped_vanished);
    /// `selection.vanished_over_cap` says when more than max_drop_fraction of the map is.
    pub vanished: usize,
    /// Weekly drives simulated.
    pub weeks: u32,
    /// The filter's wrong associations on the held-out weeks with the auto map (of its
    /// associations with ground truth, pooled over the drives).
    pub wrong_association_rate_auto: f64,
    /// ... with the full map.
    pub wrong_association_rate_full: f64,
}

/// The selection the 360-degree assumption makes of a camera's bags (summary.json's
/// `all_round`), beside the one with the camera described.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AllRound {
    /// Of the discarded, the fraction truly transient or removed.
    #[serde(serialize_with = "crate::scoring::nan_as_null::serialize")]
    pub discard_precision: f64,
    /// Of the truly transient, the fraction discarded.
    #[serde(serialize_with = "crate::scoring::nan_as_null::serialize")]
    pub discard_recall: f64,
    /// Landmarks kept.
    pub kept: usize,
    /// Transient and removed landmarks kept.
    pub non_statics_kept: usize,
    /// Of the removed, the fraction discarded.
    #[serde(serialize_with = "crate::scoring::nan_as_null::serialize")]
    pub removed_recall: f64,
    /// Static landmarks discarded.
    pub statics_discarded: usize,
    /// Landmarks judged vanished by the persistence estimate.
    pub vanished: usize,
}

impl AllRound {
    /// From the split of that replay's selection, its scored table and the truth.
    pub fn of(
        split: &Split,
        scored: &crate::scoring::ScoredTable,
        truth: &super::truth::Truth,
    ) -> AllRound {
        let non_statics_kept = scored
            .rows
            .iter()
            .zip(&scored.kept)
            .filter(|(r, k)| **k && truth.kind(r.id) != crate::sim::Kind::Static)
            .count();
        AllRound {
            discard_precision: split.discard_precision,
            discard_recall: split.discard_recall,
            kept: scored.kept.iter().filter(|k| **k).count(),
            non_statics_kept,
            removed_recall: split.removed_recall,
            statics_discarded: split.statics_discarded,
            vanished: scored.selection.vanished,
        }
    }
}

/// Failure drop rates (summary.json's `failure_drop_rate`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FailureRates {
    /// The baseline (distance observed).
    pub baseline: f64,
    /// Random orders, the mean of the seeds.
    pub random: f64,
    /// Our score.
    pub score: f64,
}

/// The model in force (summary.json's `model`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SummaryModel {
    /// L1 weight.
    pub alpha: f64,
    /// Coefficients on the standardised predictors.
    pub coefficients: Vec<f64>,
    /// Density peaks the selection rule left out (score and share of each).
    pub ignored_peaks: Vec<Peak>,
    /// Intercept.
    pub intercept: f64,
    /// Penalty.
    pub lambda: f64,
    /// Predictors used.
    pub predictors: Vec<String>,
    /// Training R^2.
    pub r_squared: f64,
}

impl SummaryModel {
    /// The figures of a stored model summary.
    pub fn of(m: &ModelSummary) -> SummaryModel {
        SummaryModel {
            alpha: m.alpha,
            coefficients: m.coefficients.clone(),
            ignored_peaks: m.ignored_peaks.clone(),
            intercept: m.intercept,
            lambda: m.lambda,
            predictors: m.predictor_names.clone(),
            r_squared: m.r_squared,
        }
    }
}

/// The trivial rule's split (summary.json's `trivial_rule`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrivialRule {
    /// Of the discarded, the fraction truly transient or removed.
    pub discard_precision: f64,
    /// Of the truly transient, the fraction discarded.
    pub discard_recall: f64,
    /// Landmarks discarded.
    pub discarded: usize,
    /// Of the removed, the fraction discarded.
    pub removed_recall: f64,
    /// The rule, in words.
    pub rule: String,
    /// Static landmarks discarded.
    pub statics_discarded: usize,
}

impl TrivialRule {
    /// The rule's split.
    pub fn of(s: &Split) -> TrivialRule {
        TrivialRule {
            discard_precision: s.discard_precision,
            discard_recall: s.discard_recall,
            discarded: s.discarded,
            removed_recall: s.removed_recall,
            rule: TRIVIAL_RULE.to_string(),
            statics_discarded: s.statics_discarded,
        }
    }
}

/// One of the demo's checks and how it came out.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    /// What is checked.
    pub name: &'static str,
    /// Whether it holds.
    pub ok: bool,
}

/// The demo's checks on the figures of `s` (its own `checks` are not read), in the
/// report's order.
pub fn checks(s: &Summary) -> Vec<Check> {
    let f = &s.failure_drop_rate;
    let delays: Vec<(u64, Option<u32>)> =
        s.removal_delay_sessions.values().map(|d| (0, *d)).collect();
    let median_delay = super::history::median_delay(&delays);
    let proposal_delays: Vec<(u64, Option<u32>)> = s
        .proposal_delay_sessions
        .values()
        .map(|d| (0, *d))
        .collect();
    [
        ("discard_precision >= 0.9", s.discard_precision >= 0.9),
        ("discard_recall >= 0.9", s.discard_recall >= 0.9),
        ("removed_recall >= 0.9", s.removed_recall >= 0.9),
        (
            "median removal delay <= 3 sessions",
            median_delay.is_some_and(|d| d <= 3.0),
        ),
        ("statics_discarded == 0", s.statics_discarded == 0),
        (
            "sigma_max_auto within 10% of sigma_max_full",
            (s.sigma_max_auto_m - s.sigma_max_full_m).abs() <= 0.1 * s.sigma_max_full_m,
        ),
        ("failure drop rate: score > baseline", f.score > f.baseline),
        (
            "failure drop rate: baseline > random",
            f.baseline > f.random,
        ),
        (
            "wrong_association_rate_full >= 0.01",
            s.wrong_association_rate_full >= 0.01,
        ),
        (
            "wrong_association_rate_auto <= half of full",
            s.wrong_association_rate_auto <= 0.5 * s.wrong_association_rate_full,
        ),
        (
            "max_error_auto at most 10% above max_error_full",
            s.max_error_auto_m <= 1.1 * s.max_error_full_m,
        ),
        ("added_recall >= 0.8", s.added_recall >= 0.8),
        ("added_precision >= 0.95", s.added_precision >= 0.95),
        (
            "median proposal delay <= 3 sessions",
            super::history::median_delay(&proposal_delays).is_some_and(|d| d <= 3.0),
        ),
        ("transients_proposed == 0", s.transients_proposed == 0),
        (
            "with the proposals added: sigma_max no worse",
            s.sigma_max_added_m <= s.sigma_max_auto_m * (1.0 + ADDED_TOLERANCE),
        ),
        (
            "with the proposals added: max error no worse",
            s.max_error_added_m <= s.max_error_auto_m * (1.0 + ADDED_TOLERANCE),
        ),
        ("elapsed_s < 120", s.elapsed_s < 120.0),
    ]
    .into_iter()
    .map(|(name, ok)| Check { name, ok })
    .collect()
}

/// How much worse than the auto map the map with the proposals added may localise and still
/// count as "no worse": the EKF's figures move by a few tenths of a percent when any
/// landmark is added or taken away, which is no effect of the proposals.
pub const ADDED_TOLERANCE: f64 = 0.01;

fn checks_by_name<S: Serializer>(checks: &[Check], s: S) -> Result<S::Ok, S::Error> {
    let map: BTreeMap<&str, bool> = checks.iter().map(|c| (c.name, c.ok)).collect();
    map.serialize(s)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A summary with round figures (its checks evaluated).
    pub(crate) fn summary() -> Summary {
        let mut s = Summary {
            added_precision: 1.0,
            added_recall: 0.8,
            all_round: None,
            association: "map",
            candidates_proposed: 4,
            checks: Vec::new(),
            construction_week: 11,
            decisions: crate::selection::decision::counts(&[]),
            discard_precision: 1.0,
            discard_recall: 0.95,
            duplicates_proposed: 0,
            elapsed_s: 30.0,
            failure_drop_rate: FailureRates {
                baseline: 0.8,
                random: 0.6,
                score: 0.9,
            },
            heldout: 4,
            kept: 150,
            landmarks: 252,
            max_error_added_m: 0.25,
            max_error_auto_m: 0.25,
            max_error_full_m: 0.25,
            model: SummaryModel {
                alpha: 0.5,
                coefficients: vec![0.25, 0.0],
                ignored_peaks: vec![Peak {
                    score: 1.5,
                    share: 0.0025,
                }],
                intercept: 0.5,
                lambda: f64::NAN,
                predictors: vec!["spanned_angle".into(), "track_length".into()],
                r_squared: 0.875,
            },
            proposal_delay_sessions: BTreeMap::from([
                ("300".to_string(), Some(3)),
                ("301".to_string(), Some(3)),
                ("302".to_string(), None),
            ]),
            random_failure_rates: vec![0.5, 0.7],
            removal_delay_sessions: BTreeMap::from([
                ("1003".to_string(), Some(2)),
                ("1010".to_string(), Some(3)),
                ("1020".to_string(), None),
            ]),
            removed_recall: 0.9,
            rmse_auto_m: 0.1,
            rmse_full_m: 0.09,
            seed: 7,
            sensor: "lidar",
            selection: Default::default(),
            sigma_max_added_m: 0.2,
            sigma_max_auto_m: 0.2,
            sigma_max_full_m: 0.19,
            statics_discarded: 0,
            threshold: Some(0.25),
            transients_proposed: 0,
            trivial_rule: TrivialRule::of(&Split {
                discarded: 49,
                discard_precision: 1.0,
                discard_recall: 0.5,
                removed_recall: 0.0,
                statics_discarded: 0,
            }),
            truth: TruthCounts {
                removed: 10,
                statics: 134,
                transient: 108,
            },
            vanished: 12,
            weeks: 26,
            wrong_association_rate_auto: 0.005,
            wrong_association_rate_full: 0.04,
        };
        s.checks = checks(&s);
        s
    }

    #[test]
    fn summary_json_keeps_its_keys_in_order_and_nan_as_null() {
        let v = serde_json::to_value(summary()).unwrap();
        let text = serde_json::to_string(&summary()).unwrap();
        let keys: Vec<&str> = [
            "added_precision",
            "added_recall",
            "association",
            "candidates_proposed",
            "checks",
            "construction_week",
            "decisions",
            "discard_precision",
            "discard_recall",
            "duplicates_proposed",
            "elapsed_s",
            "failure_drop_rate",
            "heldout",
            "kept",
            "landmarks",
            "max_error_added_m",
            "max_error_auto_m",
            "max_error_full_m",
            "model",
            "proposal_delay_sessions",
            "random_failure_rates",
            "removal_delay_sessions",
            "removed_recall",
            "rmse_auto_m",
            "rmse_full_m",
            "seed",
            "selection",
            "sigma_max_added_m",
            "sigma_max_auto_m",
            "sigma_max_full_m",
            "statics_discarded",
            "threshold",
            "transients_proposed",
            "trivial_rule",
            "truth",
            "vanished",
            "weeks",
            "wrong_association_rate_auto",
            "wrong_association_rate_full",
        ]
        .to_vec();
        let mut at = 0;
        for k in &keys {
            let found = text[at..].find(&format!("\"{k}\":")).expect(k);
            at += found;
        }
        assert!(text.contains(r#""truth":{"removed":10,"static":134,"transient":108}"#));
        assert!(text.contains(r#""failure_drop_rate":{"baseline":0.8,"random":0.6,"score":0.9}"#));
        assert!(text.contains(r#""lambda":null"#), "{text}");
        assert!(
            text.contains(r#""ignored_peaks":[{"score":1.5,"share":0.0025}]"#),
            "{text}"
        );
        assert_eq!(v["trivial_rule"]["rule"], TRIVIAL_RULE);
        assert_eq!(
            v["decisions"]["kept_coverage"], 0,
            "every name, zero included"
        );
        assert_eq!(v["decisions"].as_object().unwrap().len(), 11);
        // The checks: a map by name, sorted.
        let names: Vec<&String> = v["checks"].as_object().unwrap().keys().collect();
        let mut sorted = names.clone();
        sorted.sort();
        assert_eq!(names, sorted);
        assert_eq!(names.len(), 18);
        assert!(text.contains(r#""removal_delay_sessions":{"1003":2,"1010":3,"1020":null}"#));
    }

    #[test]
    fn checks_follow_the_figures() {
        let s = summary();
        assert!(s.checks.iter().all(|c| c.ok), "{:?}", s.checks);
        let worse = Summary {
            sigma_max_auto_m: 0.3,
            sigma_max_added_m: 0.31,
            max_error_added_m: 0.29,
            elapsed_s: 120.0,
            wrong_association_rate_auto: 0.021,
            max_error_auto_m: 0.28,
            removed_recall: 0.8,
            added_recall: 0.5,
            added_precision: 0.9,
            proposal_delay_sessions: BTreeMap::from([
                ("1".to_string(), Some(3)),
                ("2".to_string(), None),
            ]),
            transients_proposed: 1,
            statics_discarded: 1,
            removal_delay_sessions: BTreeMap::from([
                ("1".to_string(), Some(4)),
                ("2".to_string(), None),
            ]),
            failure_drop_rate: FailureRates {
                baseline: 0.9,
                random: 0.6,
                score: 0.9,
            },
            ..s
        };
        let failed: Vec<&str> = checks(&worse)
            .iter()
            .filter(|c| !c.ok)
            .map(|c| c.name)
            .collect();
        assert_eq!(
            failed,
            [
                "removed_recall >= 0.9",
                "median removal delay <= 3 sessions",
                "statics_discarded == 0",
                "sigma_max_auto within 10% of sigma_max_full",
                "failure drop rate: score > baseline",
                "wrong_association_rate_auto <= half of full",
                "max_error_auto at most 10% above max_error_full",
                "added_recall >= 0.8",
                "added_precision >= 0.95",
                "median proposal delay <= 3 sessions",
                "transients_proposed == 0",
                "with the proposals added: sigma_max no worse",
                "with the proposals added: max error no worse",
                "elapsed_s < 120"
            ]
        );
    }
}
