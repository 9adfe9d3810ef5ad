//! The score model (Berrio et al., Section III-B): standardised predictors, ridge and lasso
//! for predictor selection, a cross-validated elastic net, and the density threshold that
//! selects the robust landmarks.
//!
//! Pure computation on a [`Table`] (one row per landmark: predictor values and the label,
//! NaN where a landmark was never exposed). [`fit`] standardises each predictor once over
//! the labelled rows (`standardise.rs`: z-scores, 1/N variance, as glmnet and MATLAB do
//! internally), then fits and cross-validates (`cv.rs`) on those standardised values;
//! unlabelled rows are scored, not fitted.
//! Conventions follow glmnet/MATLAB (objective, lambda path, 1-SE rule) and agree with
//! scikit-learn's `ElasticNet` on the standardised data; the parity tests check both.

mod cv;
pub mod enet;
pub use crate::persistence;
mod predictor;
mod standardise;

pub use cv::{assign_folds, CvCurve};
pub use predictor::Predictor;

use crate::core::LandmarkPredictors;
use crate::selection::density::{RuleParams, SelectionRule};
use enet::{Problem, RowSums};
use serde::{Deserialize, Serialize};
use standardise::Standardised;

/// Parameters of the score model, by the names the config file uses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelParams {
    /// Predictors in the model.
    pub predictors: Vec<Predictor>,
    /// Elastic-net mixing values a tried (1 = lasso).
    pub alphas: Vec<f64>,
    /// Cross-validation folds.
    pub cv_folds: usize,
    /// Seed of the fold assignment.
    pub cv_seed: u64,
    /// Lambdas per path.
    pub lambda_count: usize,
    /// Smallest lambda as a fraction of lambda_max.
    pub lambda_min_ratio: f64,
    /// The threshold is the density minimum minus this many standard deviations.
    pub kde_std_factor: f64,
    /// The auto selection's density rule: the paper's or the robust one.
    pub selection_rule: SelectionRule,
    /// Robust rule: least share of the scored landmarks in a counted density peak's basin.
    pub selection_min_mode_share: f64,
    /// Robust rule: least prominence of a counted peak, as a fraction of the highest peak.
    pub selection_min_prominence: f64,
    /// The auto selection discards at most this fraction of the map's scored landmarks.
    pub max_drop_fraction: f64,
    /// The coverage floor: kept landmarks needed near every point of the stored trails...
    pub coverage_min_landmarks: u32,
    /// ... within this distance (m) ...
    pub coverage_radius_m: f64,
    /// ... counting only landmarks matched in one of their last this many exposing sessions.
    pub coverage_recent_sessions: u32,
    /// Persistence (`persistence.rs`): a of the Beta prior over a landmark's detection rate.
    pub detection_rate_prior_a: f64,
    /// b of that prior.
    pub detection_rate_prior_b: f64,
    /// Probability per scan in reach that a landmark that has gone is matched anyway.
    pub false_match_rate: f64,
    /// Half-life of the survival prior, days.
    pub removal_half_life_days: f64,
    /// Below this persistence probability a landmark is judged vanished.
    pub persistence_min: f64,
    /// The correlation of a landmark's detections between the scans of one session.
    pub scan_correlation: f64,
    /// What happens to a candidate that meets the proposal rule.
    pub candidate_policy: crate::selection::policy::CandidatePolicy,
}

impl Default for ModelParams {
    fn default() -> Self {
        ModelParams {
            predictors: Predictor::DEFAULT.to_vec(),
            alphas: vec![0.1, 0.5, 0.7, 0.9, 0.95, 0.99, 1.0],
            cv_folds: 10,
            cv_seed: 0,
            lambda_count: 100,
            lambda_min_ratio: 1e-4,
            kde_std_factor: RuleParams::DEFAULT.std_factor,
            selection_rule: RuleParams::DEFAULT.rule,
            selection_min_mode_share: RuleParams::DEFAULT.min_mode_share,
            selection_min_prominence: RuleParams::DEFAULT.min_prominence,
            max_drop_fraction: 0.5,
            coverage_min_landmarks: 3,
            coverage_radius_m: 30.0,
            coverage_recent_sessions: 3,
            detection_rate_prior_a: PERSISTENCE_DEFAULT.detection_rate_prior_a,
            detection_rate_prior_b: PERSISTENCE_DEFAULT.detection_rate_prior_b,
            false_match_rate: PERSISTENCE_DEFAULT.false_match_rate,
            removal_half_life_days: PERSISTENCE_DEFAULT.removal_half_life_days,
            persistence_min: PERSISTENCE_DEFAULT.persistence_min,
            scan_correlation: PERSISTENCE_DEFAULT.scan_correlation,
            candidate_policy: crate::selection::policy::CandidatePolicy::Propose,
        }
    }
}

const PERSISTENCE_DEFAULT: persistence::PersistenceParams = persistence::PersistenceParams::DEFAULT;

/// A model parameter value that cannot work.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("model parameter {name}: {reason}")]
pub struct ModelParamError {
    /// The parameter.
    pub name: &'static str,
    /// What is wrong.
    pub reason: String,
}

impl ModelParams {
    /// Checks every value.
    pub fn validate(&self) -> Result<(), ModelParamError> {
        let bad = |name, reason: String| Err(ModelParamError { name, reason });
        if self.predictors.is_empty() {
            return bad("predictors", "at least one predictor is needed".into());
        }
        if self.alphas.is_empty() || self.alphas.iter().any(|a| !(*a > 0.0 && *a <= 1.0)) {
            return bad(
                "alphas",
                format!("each alpha must lie in (0, 1], got {:?}", self.alphas),
            );
        }
        if self.cv_folds < 2 {
            return bad(
                "cv_folds",
                format!("at least 2 folds, got {}", self.cv_folds),
            );
        }
        if self.lambda_count == 0 {
            return bad("lambda_count", "at least 1".into());
        }
        if !(self.lambda_min_ratio > 0.0 && self.lambda_min_ratio < 1.0) {
            return bad(
                "lambda_min_ratio",
                format!("must lie in (0, 1), got {}", self.lambda_min_ratio),
            );
        }
        if !(self.kde_std_factor.is_finite() && self.kde_std_factor >= 0.0) {
            return bad(
                "kde_std_factor",
                format!("must be finite and >= 0, got {}", self.kde_std_factor),
            );
        }
        if !(0.0..1.0).contains(&self.selection_min_mode_share) {
            return bad(
                "selection_min_mode_share",
                format!("must lie in [0, 1), got {}", self.selection_min_mode_share),
            );
        }
        if !(0.0..1.0).contains(&self.selection_min_prominence) {
            return bad(
                "selection_min_prominence",
                format!("must lie in [0, 1), got {}", self.selection_min_prominence),
            );
        }
        if let Err((name, reason)) = self.rails().validate() {
            return bad(name, reason);
        }
        if let Err((name, reason)) = self.persistence().validate() {
            return bad(name, reason);
        }
        Ok(())
    }

    /// The auto selection's density rule and its parameters.
    pub fn rule(&self) -> RuleParams {
        RuleParams {
            rule: self.selection_rule,
            std_factor: self.kde_std_factor,
            min_mode_share: self.selection_min_mode_share,
            min_prominence: self.selection_min_prominence,
        }
    }

    /// The persistence model's parameters.
    pub fn persistence(&self) -> persistence::PersistenceParams {
        persistence::PersistenceParams {
            detection_rate_prior_a: self.detection_rate_prior_a,
            detection_rate_prior_b: self.detection_rate_prior_b,
            false_match_rate: self.false_match_rate,
            removal_half_life_days: self.removal_half_life_days,
            persistence_min: self.persistence_min,
            scan_correlation: self.scan_correlation,
        }
    }

    /// The selection's safety rails.
    pub fn rails(&self) -> crate::selection::RailParams {
        crate::selection::RailParams {
            max_drop_fraction: self.max_drop_fraction,
            coverage: crate::selection::coverage::CoverageParams {
                min_landmarks: self.coverage_min_landmarks,
                radius_m: self.coverage_radius_m,
                recent_sessions: self.coverage_recent_sessions,
            },
        }
    }
}

/// The model's input: one row per landmark.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Landmark ids, if known (for tie-breaking and output).
    pub ids: Option<Vec<u64>>,
    /// The predictors present, in column order.
    pub predictors: Vec<Predictor>,
    /// Row-major values: rows x predictors.
    pub values: Vec<f64>,
    /// The label per row; NaN when unlabelled.
    pub labels: Vec<f64>,
}

impl Table {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// No rows.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// One row's values.
    pub fn row(&self, i: usize) -> &[f64] {
        let p = self.predictors.len();
        &self.values[i * p..(i + 1) * p]
    }

    /// The table of the core's predictor rows.
    pub fn from_core(rows: &[LandmarkPredictors], predictors: &[Predictor]) -> Table {
        Table {
            ids: Some(rows.iter().map(|r| r.id).collect()),
            predictors: predictors.to_vec(),
            values: rows
                .iter()
                .flat_map(|r| predictors.iter().map(move |p| p.value(r)))
                .collect(),
            labels: rows.iter().map(|r| r.empirical_probability).collect(),
        }
    }
}

/// A fitted linear score on standardised predictors.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinearScore {
    /// The mixing value a.
    pub alpha: f64,
    /// The penalty lambda.
    pub lambda: f64,
    /// Intercept on the standardised predictors.
    pub intercept: f64,
    /// Coefficients on the standardised predictors, in `predictors` order.
    pub coefficients: Vec<f64>,
}

/// Everything a refit produces.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelFit {
    /// The predictors actually used (constant columns left out).
    pub predictors: Vec<Predictor>,
    /// Mean of each used predictor over the labelled rows.
    pub mean: Vec<f64>,
    /// Its standard deviation (1/N).
    pub std: Vec<f64>,
    /// The chosen model, or None when the fallback applies.
    pub model: Option<ChosenModel>,
    /// One score per table row.
    pub scores: Vec<f64>,
    /// R^2 of the chosen model on the labelled rows (NaN in the fallback).
    pub r_squared: f64,
    /// Correlation matrix of the used predictors over the labelled rows (row-major).
    pub correlation: Vec<f64>,
    /// Each used predictor's R^2 against the label (the paper's Table I).
    pub predictor_r_squared: Vec<f64>,
    /// Number of labelled rows fitted.
    pub labelled: usize,
    /// What the caller should know (dropped columns, fallbacks).
    pub warnings: Vec<String>,
}

/// The cross-validated choice.
#[derive(Debug, Clone, PartialEq)]
pub struct ChosenModel {
    /// At (chosen alpha, lambda_1se), fitted on every labelled row.
    pub fit: LinearScore,
    /// lambda_min of the chosen alpha.
    pub lambda_min: f64,
    /// One curve per alpha (empty for a fixed-point fit).
    pub cv: Vec<CvCurve>,
    /// Ridge (a = 0) at its lambda_1se, for predictor selection; None unless asked for
    /// (`FitMode::CrossValidate::reports`).
    pub ridge: Option<LinearScore>,
    /// Lasso (a = 1) at its lambda_1se; None unless asked for, like `ridge`.
    pub lasso: Option<LinearScore>,
}

/// How to fit.
#[derive(Debug, Clone, PartialEq)]
pub enum FitMode {
    /// Cross-validate over the alphas, choose lambda_1se.
    CrossValidate {
        /// Fold per table row (only labelled rows' entries are used); None: seeded folds.
        fold_ids: Option<Vec<usize>>,
        /// Also cross-validate ridge (a = 0) and lasso (a = 1) and report them at their
        /// lambda_1se ([`ChosenModel::ridge`], [`ChosenModel::lasso`]), for predictor
        /// selection. They never change the chosen model or the scores: `model fit` and the
        /// demo ask for them, the live refit does not (two more CV curves).
        reports: bool,
    },
    /// Fit one (alpha, lambda) on every labelled row.
    Fixed {
        /// Mixing value.
        alpha: f64,
        /// Penalty.
        lambda: f64,
    },
}

impl FitMode {
    /// The session-end refit of the pipeline (node and replay): seeded folds, no ridge or
    /// lasso reports (nothing live reads them).
    pub const LIVE: FitMode = FitMode::CrossValidate {
        fold_ids: None,
        reports: false,
    };
}

/// Coordinate descent stops when no coefficient moves by more than this times the largest
/// coefficient ([`enet::Problem::solve`]).
const TOLERANCE: f64 = 1e-13;

/// The fitted score as a function of new rows: what live republishing applies to the running
/// session's partial accumulators, with the model of the latest refit (the same arithmetic,
/// in the same order, as [`fit`]'s own scores).
#[derive(Debug, Clone, PartialEq)]
pub struct FittedScore {
    /// The predictors the model uses, with their standardisation.
    pub predictors: Vec<Predictor>,
    /// Mean of each predictor over the labelled rows fitted.
    pub mean: Vec<f64>,
    /// Its standard deviation (1/N).
    pub std: Vec<f64>,
    /// None in the fallback: the label where known, the mean label elsewhere.
    pub fit: Option<LinearScore>,
    /// Mean label of the table the model was fitted on.
    pub label_mean: f64,
}

impl FittedScore {
    /// One score per row of `table`.
    pub fn score(&self, table: &Table) -> Vec<f64> {
        let columns: Vec<Option<usize>> = self
            .predictors
            .iter()
            .map(|p| table.predictors.iter().position(|q| q == p))
            .collect();
        (0..table.len())
            .map(|i| match &self.fit {
                None if table.labels[i].is_finite() => table.labels[i],
                None => self.label_mean,
                Some(f) => {
                    let row = table.row(i);
                    f.intercept
                        + columns
                            .iter()
                            .enumerate()
                            .map(|(k, c)| {
                                let z = c.map_or(0.0, |j| (row[j] - self.mean[k]) / self.std[k]);
                                let z = if z.is_finite() { z } else { 0.0 };
                                z * f.coefficients[k]
                            })
                            .sum::<f64>()
                }
            })
            .collect()
    }
}

impl ModelFit {
    /// The score function of this fit; `table` is the one it was fitted on (for the mean label).
    pub fn fitted_score(&self, table: &Table) -> FittedScore {
        let labels: Vec<f64> = table
            .labels
            .iter()
            .copied()
            .filter(|y| y.is_finite())
            .collect();
        FittedScore {
            predictors: self.predictors.clone(),
            mean: self.mean.clone(),
            std: self.std.clone(),
            fit: self.model.as_ref().map(|m| m.fit.clone()),
            label_mean: if labels.is_empty() {
                0.0
            } else {
                labels.iter().sum::<f64>() / labels.len() as f64
            },
        }
    }
}

/// Refits the model on the labelled rows of `table` and scores every row: standardise,
/// fall back to the labels where no model can be fitted, otherwise fit (cross-validated or
/// at a fixed point) and score.
pub fn fit(
    table: &Table,
    params: &ModelParams,
    mode: &FitMode,
) -> Result<ModelFit, ModelParamError> {
    params.validate()?;
    let s = Standardised::new(table);
    if let Some(reason) = fallback_reason(&s, params, mode) {
        return Ok(fallback(table, s, &reason));
    }
    let z = s.labelled_z();
    let mut all = RowSums::zero(s.p());
    for (row, y) in z.iter().zip(&s.labels) {
        all.add(row, *y);
    }
    all.symmetrise();
    let full = Problem::new(&all);
    let chosen = match mode {
        FitMode::Fixed { alpha, lambda } => fixed_point(&full, s.p(), *alpha, *lambda),
        FitMode::CrossValidate { fold_ids, reports } => {
            let folds: Vec<usize> = match fold_ids {
                Some(ids) => s.labelled.iter().map(|&i| ids[i]).collect(),
                None => assign_folds(s.labelled.len(), params.cv_folds, params.cv_seed),
            };
            let fold_sums = cv::fold_sums(s.p(), &z, &s.labels, &folds);
            cv::cross_validate(&full, &all, &fold_sums, params, *reports)
        }
    };
    Ok(scored(table, s, &z, &all, chosen))
}

/// Why no model can be fitted, if so: no usable predictor, fewer labelled rows than the
/// mode needs (one per fold to cross-validate, two for a fixed point), or a label without
/// spread.
fn fallback_reason(s: &Standardised, params: &ModelParams, mode: &FitMode) -> Option<String> {
    let n = s.labelled.len();
    let min_rows = match mode {
        FitMode::CrossValidate { .. } => params.cv_folds,
        FitMode::Fixed { .. } => 2,
    };
    if s.p() == 0 {
        Some("no usable predictor".to_string())
    } else if n < min_rows {
        Some(format!(
            "{n} labelled landmarks, fewer than the {min_rows} needed"
        ))
    } else if !s.labels.iter().any(|y| *y != s.labels[0]) {
        Some(format!(
            "every label equals {}",
            s.labels.first().copied().unwrap_or(f64::NAN)
        ))
    } else {
        None
    }
}

/// The fallback fit: the label where known, the mean label elsewhere, so that a table that
/// cannot be fitted still scores every row with a finite value; the diagnostics as far as
/// they are defined.
fn fallback(table: &Table, s: Standardised, reason: &str) -> ModelFit {
    let scores = (0..table.len())
        .map(|i| {
            if table.labels[i].is_finite() {
                table.labels[i]
            } else {
                s.label_mean
            }
        })
        .collect();
    let p = s.p();
    let (correlation, predictor_r_squared) = if s.labelled.is_empty() {
        (vec![0.0; p * p], vec![f64::NAN; p])
    } else {
        correlation_and_r2(p, &s.labelled_z(), &s.labels, s.label_mean)
    };
    let mut warnings = s.warnings;
    warnings.push(format!(
        "{reason}: the score falls back to the label where known (the mean label elsewhere)"
    ));
    ModelFit {
        labelled: s.labelled.len(),
        predictors: s.predictors,
        mean: s.mean,
        std: s.std,
        model: None,
        scores,
        r_squared: f64::NAN,
        correlation,
        predictor_r_squared,
        warnings,
    }
}

/// One (alpha, lambda) fitted on every labelled row, from zero.
fn fixed_point(full: &Problem, p: usize, alpha: f64, lambda: f64) -> ChosenModel {
    let mut b = vec![0.0; p];
    let (intercept, _) = full.solve(alpha, lambda, &mut b, TOLERANCE);
    ChosenModel {
        fit: LinearScore {
            alpha,
            lambda,
            intercept,
            coefficients: b,
        },
        lambda_min: lambda,
        cv: Vec::new(),
        ridge: None,
        lasso: None,
    }
}

/// Scores every table row with the chosen model (b0 + z . b on the standardised row), and
/// its R^2 = 1 - RSS/TSS on the labelled rows (`z`, summed in `all`).
fn scored(
    table: &Table,
    s: Standardised,
    z: &[Vec<f64>],
    all: &RowSums,
    chosen: ChosenModel,
) -> ModelFit {
    let score_of = |row: &[f64]| {
        chosen.fit.intercept
            + row
                .iter()
                .zip(&chosen.fit.coefficients)
                .map(|(x, b)| x * b)
                .sum::<f64>()
    };
    let scores: Vec<f64> = (0..table.len()).map(|i| score_of(&s.z_row(i))).collect();
    let rss = all.residual_sum_of_squares(chosen.fit.intercept, &chosen.fit.coefficients);
    let tss = s
        .labels
        .iter()
        .map(|y| (y - s.label_mean).powi(2))
        .sum::<f64>();
    let (correlation, predictor_r_squared) = correlation_and_r2(s.p(), z, &s.labels, s.label_mean);
    ModelFit {
        labelled: s.labelled.len(),
        predictors: s.predictors,
        mean: s.mean,
        std: s.std,
        model: Some(chosen),
        scores,
        r_squared: 1.0 - rss / tss,
        correlation,
        predictor_r_squared,
        warnings: s.warnings,
    }
}

/// The correlation matrix of the `p` standardised columns of the labelled rows `z` (row-major; z-scores, so
/// the mean cross product), and each predictor's R^2 against the label: the squared
/// correlation cov(z_a, y)^2 / var(y) (the paper's Table I), NaN for a label without spread.
fn correlation_and_r2(
    p: usize,
    z: &[Vec<f64>],
    labels: &[f64],
    label_mean: f64,
) -> (Vec<f64>, Vec<f64>) {
    let n = labels.len();
    let mut corr = vec![0.0; p * p];
    for a in 0..p {
        for b in 0..p {
            corr[a * p + b] = z.iter().map(|r| r[a] * r[b]).sum::<f64>() / n as f64;
        }
    }
    let label_std =
        (labels.iter().map(|y| (y - label_mean).powi(2)).sum::<f64>() / n as f64).sqrt();
    let r2 = (0..p)
        .map(|a| {
            let cov = z
                .iter()
                .zip(labels)
                .map(|(r, y)| r[a] * (y - label_mean))
                .sum::<f64>()
                / n as f64;
            if label_std > 0.0 {
                (cov / label_std).powi(2)
            } else {
                f64::NAN
            }
        })
        .collect();
    (corr, r2)
}

impl ModelFit {
    /// Coefficients on the original predictor scale, and the matching intercept.
    pub fn original_scale(&self) -> Option<(f64, Vec<f64>)> {
        let m = self.model.as_ref()?;
        let coefficients: Vec<f64> = m
            .fit
            .coefficients
            .iter()
            .zip(&self.std)
            .map(|(b, s)| b / s)
            .collect();
        let intercept = m.fit.intercept
            - coefficients
                .iter()
                .zip(&self.mean)
                .map(|(b, mu)| b * mu)
                .sum::<f64>();
        Some((intercept, coefficients))
    }
}
