//! One full refit of the score model: 7 alphas x 100 lambdas x 10 folds on 2k landmarks x
//! the 4 default predictors and on 10k, 100k and 1M landmarks x all 7, and the density
//! selection over the scores, timed separately.
//! `cargo bench --bench model`. (scripts/bench_model.py compares with scikit-learn.)

use map_scorer::model::{fit, FitMode, ModelParams, Predictor, Table};
use map_scorer::selection::modes::{select, PruneMode};
use std::time::Instant;

fn table(n: usize, predictors: &[Predictor]) -> Table {
    let mut state = 0x1234_5678_9ABC_DEF1u64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut values = Vec::with_capacity(n * 7);
    let mut labels = Vec::with_capacity(n);
    for _ in 0..n {
        let q = uniform();
        let noise = |u: f64| (u - 0.5) * 2.0;
        let detections = (q * 200.0 + uniform() * 20.0).floor();
        let spanned = q * 120.0 + noise(uniform()) * 15.0;
        let track = spanned * 0.3 + noise(uniform()) * 4.0;
        let area = track * 5.0 + noise(uniform()) * 30.0;
        let possible = 150.0 + noise(uniform()) * 15.0;
        let cr = 0.1 + 0.9 * uniform();
        let all = [
            detections,
            spanned,
            track,
            area,
            possible,
            cr,
            cr * detections,
        ];
        values.extend(predictors.iter().map(|p| {
            let column = Predictor::ALL.iter().position(|a| a == p).unwrap();
            all[column]
        }));
        labels.push((q + noise(uniform()) * 0.2).clamp(0.0, 1.0));
    }
    Table {
        ids: Some((0..n as u64).collect()),
        predictors: predictors.to_vec(),
        values,
        labels,
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    println!("model refit: 7 alphas x 100 lambdas x 10 folds (the live refit)");
    let with_reports = FitMode::CrossValidate {
        fold_ids: None,
        reports: true,
    };
    let cases: [(usize, &[Predictor]); 4] = [
        (2_000, &Predictor::DEFAULT),
        (10_000, &Predictor::ALL),
        (100_000, &Predictor::ALL),
        (1_000_000, &Predictor::ALL),
    ];
    for (n, predictors) in cases {
        let params = ModelParams {
            predictors: predictors.to_vec(),
            ..ModelParams::default()
        };
        let t = table(n, predictors);
        let p = predictors.len();
        let (mut fits, mut reported, mut selects) = (Vec::new(), Vec::new(), Vec::new());
        let mut alpha = 0.0;
        let repeats = if n >= 1_000_000 { 3 } else { 7 };
        for _ in 0..repeats {
            // `model fit` and the demo: + the ridge and lasso CV paths.
            let start = Instant::now();
            std::hint::black_box(fit(&t, &params, &with_reports).unwrap());
            reported.push(start.elapsed().as_secs_f64());
            let start = Instant::now();
            let result = fit(&t, &params, &FitMode::LIVE).unwrap();
            fits.push(start.elapsed().as_secs_f64());
            let start = Instant::now();
            let selection = select(
                &result.scores,
                t.ids.as_ref().unwrap(),
                PruneMode::Auto,
                &params.rule(),
            )
            .unwrap();
            selects.push(start.elapsed().as_secs_f64());
            alpha = result.model.unwrap().fit.alpha;
            std::hint::black_box(selection);
        }
        let (live, reported) = (median(fits), median(reported));
        println!(
            "  {n:>7} landmarks x {p}: refit {:.1} ms (median of {repeats}; with the ridge and lasso reports {:.1} ms, x{:.2}), density selection {:.1} ms; chose alpha {alpha}",
            live * 1e3,
            reported * 1e3,
            reported / live,
            median(selects) * 1e3
        );
    }
}
