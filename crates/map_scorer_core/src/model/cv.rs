//! K-fold cross-validation over the alphas with glmnet's conventions: one lambda path per
//! alpha from the full data (`lambda_path`), every fold fitted along it with warm starts,
//! the fold-size-weighted mean MSE (glmnet's `cvm`) and its standard error (`cvsd`), and
//! the 1-SE rule (`lambda.1se`). Folds are sufficient statistics, so a fold's training
//! problem is the full sums minus the held-out fold's.

use super::enet::{lambda_path, Problem, RowSums};
use super::{ChosenModel, LinearScore, ModelParams, TOLERANCE};
use crate::rng::Rng;
use serde::Serialize;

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

/// The sufficient statistics (over `p` predictors) of each non-empty fold; `folds` gives each labelled row's fold
/// (any numbering 0..K-1; a number no row has is skipped).
pub(crate) fn fold_sums(p: usize, z: &[Vec<f64>], labels: &[f64], folds: &[usize]) -> Vec<RowSums> {
    let k = folds.iter().copied().max().unwrap_or(0) + 1;
    let mut sums = vec![RowSums::zero(p); k];
    for ((row, y), &f) in z.iter().zip(labels).zip(folds) {
        sums[f].add(row, *y);
    }
    for s in &mut sums {
        s.symmetrise();
    }
    sums.into_iter().filter(|s| s.n > 0.0).collect()
}

/// Cross-validates every alpha of `params` and chooses the one with the smallest CV error
/// (the first on ties), at its lambda_1se. With `reports`, ridge (a = 0) and lasso (a = 1)
/// are cross-validated too, for predictor selection (the paper's Section III-B); they do not
/// affect the choice.
pub(crate) fn cross_validate(
    full: &Problem,
    all: &RowSums,
    folds: &[RowSums],
    params: &ModelParams,
    reports: bool,
) -> ChosenModel {
    let curve = |alpha: f64| cv_curve(full, all, folds, alpha, params);
    let curves: Vec<CvCurve> = params.alphas.iter().map(|&a| curve(a)).collect();
    let best = curves
        .iter()
        .enumerate()
        .min_by(|(_, a), (_, b)| a.mse_mean[a.index_min].total_cmp(&b.mse_mean[b.index_min]))
        .map(|(i, _)| i)
        .expect("at least one alpha");
    let c = &curves[best];
    let (ridge, lasso) = if reports {
        (
            Some(at_1se(full, &curve(0.0))),
            Some(at_1se(full, &curve(1.0))),
        )
    } else {
        (None, None)
    };
    ChosenModel {
        fit: at_1se(full, c),
        lambda_min: c.lambda[c.index_min],
        ridge,
        lasso,
        cv: curves,
    }
}

/// A curve's model at lambda_1se on all labelled rows. The path was fitted with warm starts
/// down to lambda_1se; this polishes that point from there.
fn at_1se(full: &Problem, c: &CvCurve) -> LinearScore {
    let mut b = c.path[c.index_1se].clone();
    let (intercept, _) = full.solve(c.alpha, c.lambda[c.index_1se], &mut b, TOLERANCE);
    LinearScore {
        alpha: c.alpha,
        lambda: c.lambda[c.index_1se],
        intercept,
        coefficients: b,
    }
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
    let (mse_mean, mse_se) = weighted_mean_and_se(&mse, folds, path.len());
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

/// glmnet's `cvm` and `cvsd` at each of `lambdas` path points: the fold MSEs' mean weighted
/// by fold size N_f, and sqrt(weighted variance / (K - 1)).
fn weighted_mean_and_se(
    mse: &[Vec<f64>],
    folds: &[RowSums],
    lambdas: usize,
) -> (Vec<f64>, Vec<f64>) {
    let weights: Vec<f64> = folds.iter().map(|s| s.n).collect();
    let total: f64 = weights.iter().sum();
    let k = folds.len() as f64;
    let mut mse_mean = Vec::with_capacity(lambdas);
    let mut mse_se = Vec::with_capacity(lambdas);
    #[allow(clippy::needless_range_loop)] // l indexes every fold's curve at once
    for l in 0..lambdas {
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
    (mse_mean, mse_se)
}
