//! The score model end to end through `map_scorer model fit`, and its fallbacks. Parity with
//! scikit-learn and scipy is proven in tests/python/test_model_parity.py.

use map_scorer::model::{assign_folds, fit, FitMode, ModelParams, Predictor, Table};
use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("map_scorer_model_{name}_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A table where the label is a known linear function of two predictors plus small noise.
fn linear_table(n: usize) -> Table {
    let mut values = Vec::new();
    let mut labels = Vec::new();
    for i in 0..n {
        let a = (i as f64 * 0.618).fract();
        let b = (i as f64 * 0.414).fract();
        let noise = ((i * 7919) % 101) as f64 / 101.0 - 0.5;
        values.extend_from_slice(&[a * 100.0, b * 10.0, 3.0]);
        labels.push(0.2 + 0.5 * a - 0.3 * b + 0.001 * noise);
    }
    Table {
        ids: Some((0..n as u64).collect()),
        predictors: vec![
            Predictor::SpannedAngle,
            Predictor::TrackLength,
            Predictor::ConcentrationRatio,
        ],
        values,
        labels,
    }
}

#[test]
fn a_known_linear_model_is_recovered_and_a_constant_column_is_left_out() {
    let table = linear_table(500);
    let params = ModelParams {
        predictors: table.predictors.clone(),
        ..ModelParams::default()
    };
    let result = fit(
        &table,
        &params,
        &FitMode::Fixed {
            alpha: 1.0,
            lambda: 1e-9,
        },
    )
    .unwrap();
    assert_eq!(
        result.predictors,
        vec![Predictor::SpannedAngle, Predictor::TrackLength]
    );
    assert!(
        result
            .warnings
            .iter()
            .any(|w| w.contains("concentration_ratio is constant")),
        "{:?}",
        result.warnings
    );
    let (intercept, original) = result.original_scale().unwrap();
    assert!((original[0] - 0.005).abs() < 1e-4, "{original:?}");
    assert!((original[1] + 0.03).abs() < 1e-4, "{original:?}");
    assert!((intercept - 0.2).abs() < 1e-3);
    assert!(result.r_squared > 0.999);
    // Cross-validated: the 1-SE lambda shrinks a little but keeps both signs.
    let cv = fit(&table, &params, &FitMode::LIVE).unwrap();
    let chosen = cv.model.as_ref().unwrap();
    // The live refit leaves the ridge and lasso reports out; asking for them adds them and
    // changes nothing else, bit for bit.
    assert!(chosen.ridge.is_none() && chosen.lasso.is_none());
    let reported = fit(
        &table,
        &params,
        &FitMode::CrossValidate {
            fold_ids: None,
            reports: true,
        },
    )
    .unwrap();
    let with = reported.model.as_ref().unwrap();
    let (ridge, lasso) = (with.ridge.as_ref().unwrap(), with.lasso.as_ref().unwrap());
    assert_eq!((ridge.alpha, lasso.alpha), (0.0, 1.0));
    assert!(ridge.coefficients.iter().all(|b| *b != 0.0), "{ridge:?}");
    assert_eq!(with.fit, chosen.fit);
    assert_eq!(with.cv, chosen.cv);
    assert_eq!(with.lambda_min.to_bits(), chosen.lambda_min.to_bits());
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&reported.scores), bits(&cv.scores));
    assert_eq!(reported.r_squared.to_bits(), cv.r_squared.to_bits());
    assert_eq!(chosen.cv.len(), 7);
    assert!(chosen.fit.lambda >= chosen.lambda_min);
    assert!(chosen.fit.coefficients[0] > 0.0 && chosen.fit.coefficients[1] < 0.0);
    assert!(cv.r_squared > 0.99, "{}", cv.r_squared);
    for curve in &chosen.cv {
        assert_eq!(curve.lambda.len(), 100);
        assert_eq!(curve.path.len(), 100);
        assert!(curve
            .mse_mean
            .iter()
            .chain(&curve.mse_se)
            .all(|v| v.is_finite()));
    }
}

#[test]
fn folds_are_seeded_balanced_and_the_same_for_every_alpha() {
    let a = assign_folds(103, 10, 0);
    assert_eq!(a, assign_folds(103, 10, 0));
    assert_ne!(a, assign_folds(103, 10, 1));
    let mut sizes = [0usize; 10];
    for f in &a {
        sizes[*f] += 1;
    }
    assert!(sizes.iter().all(|s| *s == 10 || *s == 11), "{sizes:?}");
    // Pinned (from an independent SplitMix64 in Python): stored models and the parity
    // tests' folds depend on this exact assignment.
    assert_eq!(assign_folds(12, 3, 0), [2, 1, 1, 0, 0, 0, 2, 2, 1, 2, 0, 1]);
    assert_eq!(assign_folds(10, 4, 42), [0, 1, 0, 1, 3, 0, 2, 3, 1, 2]);
}

#[test]
fn degenerate_inputs_fall_back_to_the_label_never_to_nan() {
    let params = ModelParams::default();
    // Fewer labelled rows than folds.
    let mut table = linear_table(30);
    table.predictors = Predictor::DEFAULT[..3].to_vec();
    for l in table.labels.iter_mut().skip(5) {
        *l = f64::NAN;
    }
    let few = fit(&table, &params, &FitMode::LIVE).unwrap();
    assert!(few.model.is_none());
    assert!(
        few.warnings.iter().any(|w| w.contains("fewer than")),
        "{:?}",
        few.warnings
    );
    assert!(few.scores.iter().all(|s| s.is_finite()));
    assert_eq!(few.scores[0], table.labels[0]);
    // All labels equal.
    let mut table = linear_table(50);
    table.labels.iter_mut().for_each(|l| *l = 1.0);
    let equal = fit(&table, &params, &FitMode::LIVE).unwrap();
    assert!(equal.model.is_none() && equal.scores.iter().all(|s| *s == 1.0));
    // No usable predictor: every column constant.
    let mut table = linear_table(50);
    table.values.iter_mut().for_each(|v| *v = 2.0);
    let none = fit(&table, &params, &FitMode::LIVE).unwrap();
    assert!(none.model.is_none());
    assert!(none
        .warnings
        .iter()
        .any(|w| w.contains("no usable predictor")));
    assert!(none.scores.iter().all(|s| s.is_finite()));
}

#[test]
fn bad_model_parameters_are_refused_by_name() {
    let table = linear_table(50);
    for (params, name) in [
        (
            ModelParams {
                alphas: vec![0.0],
                ..Default::default()
            },
            "alphas",
        ),
        (
            ModelParams {
                cv_folds: 1,
                ..Default::default()
            },
            "cv_folds",
        ),
        (
            ModelParams {
                lambda_min_ratio: 2.0,
                ..Default::default()
            },
            "lambda_min_ratio",
        ),
        (
            ModelParams {
                predictors: vec![],
                ..Default::default()
            },
            "predictors",
        ),
    ] {
        let e = fit(&table, &params, &FitMode::LIVE).unwrap_err();
        assert_eq!(e.name, name);
    }
}

fn run(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_map_scorer"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_command_reads_scored_map_csv_and_writes_every_key() {
    let dir = temp("cli");
    let csv = dir.join("scored_map.csv");
    let mut text = String::from(
        "id,x,y,class,detections,spanned_angle_deg,track_length_m,detection_area_m2,possible_spanned_angle_deg,concentration_ratio,cr_x_detections,distance_observed_m,sessions_observed,sessions_exposed,empirical_probability,score,kept\n",
    );
    for i in 0..200u64 {
        let q = (i as f64 * 0.618).fract();
        let label = if i % 9 == 0 {
            "NaN".to_string()
        } else {
            format!(
                "{}",
                (q + 0.1 * ((i % 5) as f64 / 5.0 - 0.5)).clamp(0.0, 1.0)
            )
        };
        text.push_str(&format!(
            "{},0,0,pole,{},{},{},{},{},{},{},0,1,1,{label},0,true\n",
            i + 100,
            (q * 50.0) as u64 + i % 3,
            q * 90.0 + (i % 7) as f64,
            q * 20.0 + (i % 3) as f64,
            q * 400.0 + (i % 11) as f64,
            120.0 + (i % 13) as f64,
            0.2 + (i % 17) as f64 / 20.0,
            (0.2 + (i % 17) as f64 / 20.0) * ((q * 50.0) as u64 + i % 3) as f64,
        ));
    }
    std::fs::write(&csv, text).unwrap();
    let json = dir.join("out.json");
    let (ok, err) = run(&[
        "model",
        "fit",
        "--csv",
        csv.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for key in [
        "alpha",
        "lambda_min",
        "lambda_1se",
        "intercept",
        "coefficients",
        "coefficients_original",
        "mean",
        "std",
        "r_squared",
        "cv",
        "ridge",
        "lasso",
        "scores",
        "kept",
        "threshold",
        "ids",
    ] {
        assert!(v.get(key).is_some(), "missing key {key}");
    }
    assert_eq!(v["scores"].as_array().unwrap().len(), 200);
    assert_eq!(v["ids"][0], 100);
    assert_eq!(v["cv"].as_array().unwrap().len(), 7);
    assert_eq!(v["labelled"], 200 - 23);
    assert!(v["scores"]
        .as_array()
        .unwrap()
        .iter()
        .all(|s| s.as_f64().is_some_and(f64::is_finite)));
    let coefficients = v["coefficients"].as_object().unwrap();
    assert_eq!(coefficients.len(), 4);

    // A single point.
    let (ok, err) = run(&[
        "model",
        "fit",
        "--csv",
        csv.to_str().unwrap(),
        "--lambda",
        "0.01",
        "--alpha",
        "0.5",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["lambda_1se"], 0.01);
    assert_eq!(v["alpha"], 0.5);
    assert_eq!(v["cv"].as_array().unwrap().len(), 0);

    // Bad input is a clear error.
    let (ok, err) = run(&[
        "model",
        "fit",
        "--csv",
        csv.to_str().unwrap(),
        "--predictors",
        "height",
        "--json",
        "x.json",
    ]);
    assert!(!ok && err.contains("unknown predictor 'height'"), "{err}");
    std::fs::write(
        dir.join("bad.csv"),
        "id,spanned_angle,track_length,detection_area,cr_x_detections,label\n1,2,3,x,5,0.5\n",
    )
    .unwrap();
    let (ok, err) = run(&[
        "model",
        "fit",
        "--csv",
        dir.join("bad.csv").to_str().unwrap(),
        "--json",
        "x.json",
    ]);
    assert!(
        !ok && err.contains("line 2: detection_area 'x' is not a number"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `model fit --json`'s bytes, pinned: keys, their order, nesting, number text and null for
/// non-finite values (NaN r_squared, undefined predictor R^2), for a cross-validated fit (with
/// the ridge and lasso reports), a single point, a too-small table and a constant label
/// (non-finite column left out, no id column). The golden files were written by the
/// hand-built `json!` writer this output replaced; the fitted numbers of the two
/// model_fit_small files were rewritten when the solver gained its exact active-set step
/// (crates/map_scorer_core/src/model/enet.rs), which moved them by at most 6e-9 relative, towards the optimum.
#[test]
fn the_command_writes_the_pinned_json() {
    let dir = temp("golden");
    let golden = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden");
    for (csv, extra, expected) in [
        (
            "model_fit_small.csv",
            &["--alphas", "0.5,1"][..],
            "model_fit_small_cv.json",
        ),
        (
            "model_fit_small.csv",
            &["--alpha", "0.5", "--lambda", "0.01"][..],
            "model_fit_small_fixed.json",
        ),
        ("model_fit_few.csv", &[][..], "model_fit_few.json"),
        ("model_fit_equal.csv", &[][..], "model_fit_equal.json"),
    ] {
        let out = dir.join(expected);
        let csv = golden.join(csv);
        let mut args = vec!["model", "fit", "--csv", csv.to_str().unwrap()];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--json", out.to_str().unwrap()]);
        let (ok, err) = run(&args);
        assert!(ok, "{err}");
        let got = std::fs::read_to_string(&out).unwrap();
        let want = std::fs::read_to_string(golden.join(expected)).unwrap();
        assert!(
            got == want,
            "{expected}: the output differs from the golden file"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}
