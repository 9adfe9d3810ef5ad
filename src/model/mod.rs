//! The score model (Berrio et al., Section III-B): standardised predictors, ridge and lasso
//! for predictor selection, a cross-validated elastic net, and the density threshold that
//! selects the robust landmarks.
//!
//! Pure computation on a [`Table`] (one row per landmark: predictor values and the label,
//! NaN where a landmark was never exposed). [`fit`] standardises each predictor once over
//! the labelled rows (z-scores, 1/N variance, as glmnet and MATLAB do internally), then fits
//! and cross-validates on those standardised values; unlabelled rows are scored, not fitted.
//! Conventions follow glmnet/MATLAB (objective, lambda path, 1-SE rule) and agree with
//! scikit-learn's `ElasticNet` on the standardised data; the parity tests check both.

pub mod density;
pub mod enet;
pub mod select;

use crate::core::LandmarkPredictors;
use crate::rng::Rng;
use enet::{lambda_path, Problem, RowSums};
use serde::{Deserialize, Serialize};

/// A predictor the model can use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Predictor {
    /// n_F.
    Detections,
    /// Detected spanned angle, degrees.
    SpannedAngle,
    /// Ml, metres.
    TrackLength,
    /// Ma, square metres.
    DetectionArea,
    /// Possible spanned angle, degrees.
    PossibleSpannedAngle,
    /// Cr.
    ConcentrationRatio,
    /// Cr x n_F.
    CrXDetections,
}

impl Predictor {
    /// Every predictor, in table order.
    pub const ALL: [Predictor; 7] = [
        Predictor::Detections,
        Predictor::SpannedAngle,
        Predictor::TrackLength,
        Predictor::DetectionArea,
        Predictor::PossibleSpannedAngle,
        Predictor::ConcentrationRatio,
        Predictor::CrXDetections,
    ];

    /// The paper's final model.
    pub const DEFAULT: [Predictor; 4] = [
        Predictor::SpannedAngle,
        Predictor::TrackLength,
        Predictor::DetectionArea,
        Predictor::CrXDetections,
    ];

    /// The parameter and column name.
    pub fn name(self) -> &'static str {
        match self {
            Predictor::Detections => "detections",
            Predictor::SpannedAngle => "spanned_angle",
            Predictor::TrackLength => "track_length",
            Predictor::DetectionArea => "detection_area",
            Predictor::PossibleSpannedAngle => "possible_spanned_angle",
            Predictor::ConcentrationRatio => "concentration_ratio",
            Predictor::CrXDetections => "cr_x_detections",
        }
    }

    /// The column name with units, as `scored_map.csv` writes it.
    pub fn column_with_units(self) -> &'static str {
        match self {
            Predictor::Detections => "detections",
            Predictor::SpannedAngle => "spanned_angle_deg",
            Predictor::TrackLength => "track_length_m",
            Predictor::DetectionArea => "detection_area_m2",
            Predictor::PossibleSpannedAngle => "possible_spanned_angle_deg",
            Predictor::ConcentrationRatio => "concentration_ratio",
            Predictor::CrXDetections => "cr_x_detections",
        }
    }

    /// By name (with or without units).
    pub fn parse(name: &str) -> Option<Predictor> {
        let name = name.trim();
        Predictor::ALL
            .into_iter()
            .find(|p| p.name() == name || p.column_with_units() == name)
    }

    /// Its value in a core row.
    pub fn value(self, row: &LandmarkPredictors) -> f64 {
        match self {
            Predictor::Detections => row.detections as f64,
            Predictor::SpannedAngle => row.spanned_angle_deg,
            Predictor::TrackLength => row.track_length_m,
            Predictor::DetectionArea => row.detection_area_m2,
            Predictor::PossibleSpannedAngle => row.possible_spanned_angle_deg,
            Predictor::ConcentrationRatio => row.concentration_ratio,
            Predictor::CrXDetections => row.cr_x_detections,
        }
    }
}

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
            kde_std_factor: 0.5,
        }
    }
}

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
        Ok(())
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

/// One alpha's cross-validation curve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CvCurve {
    /// The mixing value.
    pub alpha: f64,
    /// The lambda path, descending.
    pub lambda: Vec<f64>,
    /// Fold-size-weighted mean of the fold MSEs.
    pub mse_mean: Vec<f64>,
    /// Its standard error (glmnet's cvsd).
    pub mse_se: Vec<f64>,
    /// The coefficient path on all labelled rows: per lambda, one value per predictor
    /// (the paper's trace plot).
    pub path: Vec<Vec<f64>>,
    /// Index of the minimum.
    #[serde(skip)]
    pub index_min: usize,
    /// Index of lambda_1se.
    #[serde(skip)]
    pub index_1se: usize,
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
    /// Ridge (a = 0) at its lambda_1se, for predictor selection.
    pub ridge: Option<LinearScore>,
    /// Lasso (a = 1) at its lambda_1se.
    pub lasso: Option<LinearScore>,
}

/// Fold of each labelled row: a seeded shuffle dealt round the folds (as glmnet's
/// `sample(rep(1:K, length = N))`), the same for every alpha.
pub fn assign_folds(labelled: usize, folds: usize, seed: u64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..labelled).collect();
    // The seed is offset so that seed 0 does not start from SplitMix64's zero state.
    let mut rng = Rng::new(seed ^ 0x9E37_79B9_7F4A_7C15);
    for i in (1..labelled).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        order.swap(i, j);
    }
    let mut fold = vec![0; labelled];
    for (position, &row) in order.iter().enumerate() {
        fold[row] = position % folds;
    }
    fold
}

/// How to fit.
#[derive(Debug, Clone, PartialEq)]
pub enum FitMode {
    /// Cross-validate over the alphas, choose lambda_1se.
    CrossValidate {
        /// Fold per table row (only labelled rows' entries are used); None: seeded folds.
        fold_ids: Option<Vec<usize>>,
    },
    /// Fit one (alpha, lambda) on every labelled row.
    Fixed {
        /// Mixing value.
        alpha: f64,
        /// Penalty.
        lambda: f64,
    },
}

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

/// Refits the model on the labelled rows of `table` and scores every row.
pub fn fit(
    table: &Table,
    params: &ModelParams,
    mode: &FitMode,
) -> Result<ModelFit, ModelParamError> {
    params.validate()?;
    let labelled: Vec<usize> = (0..table.len())
        .filter(|&i| table.labels[i].is_finite())
        .collect();
    let n = labelled.len();
    let mut warnings = Vec::new();
    let p_all = table.predictors.len();

    // z-scores over the labelled rows, 1/N variance; constant columns are left out.
    let mut used = Vec::new();
    let (mut mean, mut std) = (Vec::new(), Vec::new());
    for j in 0..p_all {
        let column: Vec<f64> = labelled.iter().map(|&i| table.row(i)[j]).collect();
        let name = table.predictors[j].name();
        if column.iter().any(|v| !v.is_finite()) {
            warnings.push(format!(
                "predictor {name} holds non-finite values: left out"
            ));
            continue;
        }
        if n == 0 {
            continue;
        }
        let m = column.iter().sum::<f64>() / n as f64;
        let s = (column.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n as f64).sqrt();
        if s.is_nan() || s <= 1e-12 * m.abs().max(1.0) {
            warnings.push(format!(
                "predictor {name} is constant over the labelled landmarks: left out"
            ));
            continue;
        }
        used.push(j);
        mean.push(m);
        std.push(s);
    }
    let p = used.len();
    let predictors: Vec<Predictor> = used.iter().map(|&j| table.predictors[j]).collect();
    let z_row = |i: usize| -> Vec<f64> {
        let row = table.row(i);
        used.iter()
            .enumerate()
            .map(|(k, &j)| {
                let v = (row[j] - mean[k]) / std[k];
                if v.is_finite() {
                    v
                } else {
                    0.0
                }
            })
            .collect()
    };
    let labels: Vec<f64> = labelled.iter().map(|&i| table.labels[i]).collect();
    let label_mean = if n > 0 {
        labels.iter().sum::<f64>() / n as f64
    } else {
        0.0
    };
    let label_spread = labels.iter().any(|y| *y != labels[0]);

    let min_rows = match mode {
        FitMode::CrossValidate { .. } => params.cv_folds,
        FitMode::Fixed { .. } => 2,
    };
    let fallback_reason = if p == 0 {
        Some("no usable predictor".to_string())
    } else if n < min_rows {
        Some(format!(
            "{n} labelled landmarks, fewer than the {min_rows} needed"
        ))
    } else if !label_spread {
        Some(format!(
            "every label equals {}",
            labels.first().copied().unwrap_or(f64::NAN)
        ))
    } else {
        None
    };
    let correlation_and_r2 = |z: &[Vec<f64>]| {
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
                    .zip(&labels)
                    .map(|(r, y)| r[a] * (y - label_mean))
                    .sum::<f64>()
                    / n as f64;
                if label_std > 0.0 {
                    (cov / label_std).powi(2)
                } else {
                    f64::NAN
                }
            })
            .collect::<Vec<f64>>();
        (corr, r2)
    };
    if let Some(reason) = fallback_reason {
        warnings.push(format!(
            "{reason}: the score falls back to the label where known (the mean label elsewhere)"
        ));
        let scores = (0..table.len())
            .map(|i| {
                if table.labels[i].is_finite() {
                    table.labels[i]
                } else {
                    label_mean
                }
            })
            .collect();
        let z: Vec<Vec<f64>> = if n > 0 {
            labelled.iter().map(|&i| z_row(i)).collect()
        } else {
            Vec::new()
        };
        let (correlation, predictor_r_squared) = if n > 0 {
            correlation_and_r2(&z)
        } else {
            (vec![0.0; p * p], vec![f64::NAN; p])
        };
        return Ok(ModelFit {
            predictors,
            mean,
            std,
            model: None,
            scores,
            r_squared: f64::NAN,
            correlation,
            predictor_r_squared,
            labelled: n,
            warnings,
        });
    }

    let z: Vec<Vec<f64>> = labelled.iter().map(|&i| z_row(i)).collect();
    let mut all = RowSums::zero(p);
    for (row, y) in z.iter().zip(&labels) {
        all.add(row, *y);
    }
    all.symmetrise();
    let full = Problem::new(&all);

    let chosen = match mode {
        FitMode::Fixed { alpha, lambda } => {
            let mut b = vec![0.0; p];
            let (intercept, _) = full.solve(*alpha, *lambda, &mut b, TOLERANCE);
            ChosenModel {
                fit: LinearScore {
                    alpha: *alpha,
                    lambda: *lambda,
                    intercept,
                    coefficients: b,
                },
                lambda_min: *lambda,
                cv: Vec::new(),
                ridge: None,
                lasso: None,
            }
        }
        FitMode::CrossValidate { fold_ids } => {
            let folds: Vec<usize> = match fold_ids {
                Some(ids) => labelled.iter().map(|&i| ids[i]).collect(),
                None => assign_folds(n, params.cv_folds, params.cv_seed),
            };
            let k = folds.iter().copied().max().unwrap_or(0) + 1;
            let mut fold_sums = vec![RowSums::zero(p); k];
            for ((row, y), &f) in z.iter().zip(&labels).zip(&folds) {
                fold_sums[f].add(row, *y);
            }
            for s in &mut fold_sums {
                s.symmetrise();
            }
            let fold_sums: Vec<RowSums> = fold_sums.into_iter().filter(|s| s.n > 0.0).collect();
            let curve = |alpha: f64| cv_curve(&full, &all, &fold_sums, alpha, params);
            let curves: Vec<CvCurve> = params.alphas.iter().map(|&a| curve(a)).collect();
            let best = curves
                .iter()
                .enumerate()
                .min_by(|(_, a), (_, b)| {
                    a.mse_mean[a.index_min].total_cmp(&b.mse_mean[b.index_min])
                })
                .map(|(i, _)| i)
                .expect("at least one alpha");
            let at_1se = |c: &CvCurve| {
                // The path was fitted with warm starts down to lambda_1se; polish that point.
                let mut b = c.path[c.index_1se].clone();
                let (intercept, _) = full.solve(c.alpha, c.lambda[c.index_1se], &mut b, TOLERANCE);
                LinearScore {
                    alpha: c.alpha,
                    lambda: c.lambda[c.index_1se],
                    intercept,
                    coefficients: b,
                }
            };
            let c = &curves[best];
            let ridge = at_1se(&curve(0.0));
            let lasso = at_1se(&curve(1.0));
            ChosenModel {
                fit: at_1se(c),
                lambda_min: c.lambda[c.index_min],
                ridge: Some(ridge),
                lasso: Some(lasso),
                cv: curves,
            }
        }
    };
    let score_of = |row: &[f64]| {
        chosen.fit.intercept
            + row
                .iter()
                .zip(&chosen.fit.coefficients)
                .map(|(x, b)| x * b)
                .sum::<f64>()
    };
    let scores: Vec<f64> = (0..table.len()).map(|i| score_of(&z_row(i))).collect();
    let rss = all.residual_sum_of_squares(chosen.fit.intercept, &chosen.fit.coefficients);
    let tss = labels.iter().map(|y| (y - label_mean).powi(2)).sum::<f64>();
    let (correlation, predictor_r_squared) = correlation_and_r2(&z);
    Ok(ModelFit {
        predictors,
        mean,
        std,
        model: Some(chosen),
        scores,
        r_squared: 1.0 - rss / tss,
        correlation,
        predictor_r_squared,
        labelled: n,
        warnings,
    })
}

/// The CV curve of one alpha: the path from the full data, every fold fitted along it with
/// warm starts, the held-out MSE from the fold's sums.
fn cv_curve(
    full: &Problem,
    all: &RowSums,
    folds: &[RowSums],
    alpha: f64,
    params: &ModelParams,
) -> CvCurve {
    let p = all.x.len();
    let path = lambda_path(
        full.lambda_max(alpha),
        params.lambda_min_ratio,
        params.lambda_count,
    );
    let mut mse = vec![vec![0.0; path.len()]; folds.len()];
    for (f, held_out) in folds.iter().enumerate() {
        let train = Problem::new(&all.minus(held_out));
        let mut b = vec![0.0; p];
        for (l, &lambda) in path.iter().enumerate() {
            let (b0, _) = train.solve(alpha, lambda, &mut b, TOLERANCE);
            mse[f][l] = held_out.residual_sum_of_squares(b0, &b) / held_out.n;
        }
    }
    let weights: Vec<f64> = folds.iter().map(|s| s.n).collect();
    let total: f64 = weights.iter().sum();
    let k = folds.len() as f64;
    let mut mse_mean = Vec::with_capacity(path.len());
    let mut mse_se = Vec::with_capacity(path.len());
    #[allow(clippy::needless_range_loop)] // l indexes every fold's curve at once
    for l in 0..path.len() {
        let m = (0..folds.len())
            .map(|f| weights[f] * mse[f][l])
            .sum::<f64>()
            / total;
        let v = (0..folds.len())
            .map(|f| weights[f] * (mse[f][l] - m).powi(2))
            .sum::<f64>()
            / total;
        mse_mean.push(m);
        mse_se.push((v / (k - 1.0)).sqrt());
    }
    let mut b = vec![0.0; p];
    let coefficient_path = path
        .iter()
        .map(|&lambda| {
            full.solve(alpha, lambda, &mut b, TOLERANCE);
            b.clone()
        })
        .collect();
    let index_min = (0..path.len())
        .min_by(|&a, &b| mse_mean[a].total_cmp(&mse_mean[b]).then(a.cmp(&b)))
        .unwrap_or(0);
    let bound = mse_mean[index_min] + mse_se[index_min];
    // The largest lambda (the path descends) whose error is within one SE of the minimum.
    let index_1se = (0..=index_min)
        .find(|&l| mse_mean[l] <= bound)
        .unwrap_or(index_min);
    CvCurve {
        alpha,
        lambda: path,
        mse_mean,
        mse_se,
        path: coefficient_path,
        index_min,
        index_1se,
    }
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
