//! An evaluation's outputs: eval.csv, eval.json and the plots of sigma_max and of the
//! association's errors against the drop rate.

use crate::eval::{AssociationMode, Drive, ScorerKind, Sweep, SweepConfig};
use crate::plot::{self, colour, Series};
use crate::scoring::nan_as_null;
use crate::tables::{write_csv, EvalRow, EVAL_COLUMNS};
use anyhow::{Context, Result};
use serde_json::json;
use std::path::Path;

/// Per scorer, one value per drop rate: `combine` of `field` over the drives' rows (null
/// where nothing finite is left).
fn by_drop_rate(
    result: &Sweep,
    config: &SweepConfig,
    field: impl Fn(&crate::eval::Row) -> f64,
    combine: fn(&[f64]) -> f64,
) -> serde_json::Value {
    let curves: serde_json::Map<String, serde_json::Value> = config
        .scorers
        .iter()
        .map(|k| {
            let values: Vec<serde_json::Value> = config
                .drop_rates
                .iter()
                .map(|&rate| {
                    json!(nan_as_null::finite(combine(
                        &result.per_drive(*k, rate, &field)
                    )))
                })
                .collect();
            (k.name().to_string(), json!(values))
        })
        .collect();
    serde_json::Value::Object(curves)
}

/// The mean of the finite values (NaN when there are none).
fn mean_of_finite(values: &[f64]) -> f64 {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    finite.iter().sum::<f64>() / finite.len() as f64
}

/// The largest value, infinite ones included (a broken filter's error); NaN when all are NaN.
fn max_not_nan(values: &[f64]) -> f64 {
    values
        .iter()
        .copied()
        .filter(|v| !v.is_nan())
        .fold(f64::NAN, f64::max)
}

/// eval.csv, eval.json and the sigma_max plot.
pub(crate) fn write_outputs(
    out: &Path,
    result: &Sweep,
    config: &SweepConfig,
    drives: &[Drive],
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let write = |name: &str, bytes: &[u8]| -> Result<()> {
        let path = out.join(name);
        std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))
    };
    let rows = result.rows.iter().map(|r| EvalRow {
        scorer: r.scorer.name().into(),
        drop_rate: r.drop_rate,
        bag: r.bag.clone(),
        sigma_max_m: r.sigma_max_m,
        rmse_m: r.rmse_m,
        failed: r.failed,
        wrong_association_rate: r.wrong_association_rate,
        missed_association_rate: r.missed_association_rate,
        max_error_m: r.max_error_m,
    });
    let csv = write_csv(EVAL_COLUMNS, rows);
    write("eval.csv", csv.as_bytes())?;
    let failure: serde_json::Map<String, serde_json::Value> = result
        .failure_drop_rate
        .iter()
        .map(|(k, r)| (k.name().to_string(), json!(r)))
        .collect();
    // sigma_max per scorer and drop rate: the largest over the drives.
    let curves = by_drop_rate(result, config, |r| r.sigma_max_m, max_not_nan);
    let rows: Vec<serde_json::Value> = result
        .rows
        .iter()
        .map(|r| {
            json!({
                "scorer": r.scorer.name(), "drop_rate": r.drop_rate, "bag": r.bag, "kept": r.kept,
                "sigma_max_m": nan_as_null::finite(r.sigma_max_m), "rmse_m": nan_as_null::finite(r.rmse_m),
                "max_error_m": nan_as_null::finite(r.max_error_m), "failed": r.failed,
                "wrong_association_rate": nan_as_null::finite(r.wrong_association_rate),
                "missed_association_rate": nan_as_null::finite(r.missed_association_rate),
            })
        })
        .collect();
    let doc = json!({
        "drop_rates": config.drop_rates,
        "scorers": config.scorers.iter().map(|k| k.name()).collect::<Vec<_>>(),
        "seeds": config.seeds,
        "sigma_fail_m": config.sigma_fail_m,
        "error_fail_m": config.error_fail_m,
        "bags": drives.iter().map(|d| d.name.clone()).collect::<Vec<_>>(),
        "non_finite_odometry": drives.iter().map(|d| d.non_finite_odometry).collect::<Vec<_>>(),
        "failure_drop_rate": failure,
        "random_failure_rates": result.random_failure_rates,
        "sigma_max_m_by_drop_rate": curves,
        "association": config.association.name(),
        "non_finite_detections": drives.iter().map(|d| d.non_finite_detections).collect::<Vec<_>>(),
        "wrong_association_rate": by_drop_rate(result, config, |r| r.wrong_association_rate, mean_of_finite),
        "missed_association_rate": by_drop_rate(result, config, |r| r.missed_association_rate, mean_of_finite),
        "max_error_m": by_drop_rate(result, config, |r| r.max_error_m, max_not_nan),
        "rows": rows,
    });
    write(
        "eval.json",
        (serde_json::to_string_pretty(&doc)? + "\n").as_bytes(),
    )?;
    write("sigma_vs_drop_rate.png", &sigma_plot(result, config))?;
    if config.association == AssociationMode::Map {
        write(
            "association_vs_drop_rate.png",
            &association_plot(result, config),
        )?;
    }
    Ok(())
}

/// One curve per scorer of `value(scorer, drop rate)`, in the scorers' colours.
fn scorer_series(config: &SweepConfig, value: impl Fn(ScorerKind, f64) -> f64) -> Vec<Series> {
    config
        .scorers
        .iter()
        .map(|&k| Series {
            label: match k {
                ScorerKind::Score => "our score".to_string(),
                ScorerKind::Baseline => "baseline (distance observed)".to_string(),
                ScorerKind::Random => format!("random (mean of {})", config.seeds),
            },
            colour: match k {
                ScorerKind::Score => colour::GREEN,
                ScorerKind::Baseline => colour::BLUE,
                ScorerKind::Random => colour::ORANGE,
            },
            points: config
                .drop_rates
                .iter()
                .map(|&r| (r, value(k, r)))
                .collect(),
            dashed: false,
        })
        .collect()
}

/// sigma_max (the worst held-out drive) against drop rate, per scorer; clipped at three
/// times the failure level so that the curves stay readable after a failure.
pub(crate) fn sigma_plot(result: &Sweep, config: &SweepConfig) -> Vec<u8> {
    let clip = 3.0 * config.sigma_fail_m;
    let series = scorer_series(config, |k, r| {
        result.sigma_max(k, r).unwrap_or(f64::NAN).min(clip)
    });
    plot::line_chart(
        "Localisation covariance versus feature drop rate",
        "drop rate (fraction of the map dropped, lowest scores first)",
        &format!("sigma_max (m, worst held-out drive, clipped at {clip} m)"),
        &series,
        &[],
        &[(config.sigma_fail_m, colour::RED, "failure level".into())],
    )
}

/// The wrong-association rate (mean over the held-out drives) against drop rate, per
/// scorer: what the filter's own association against the pruned map got wrong.
pub(crate) fn association_plot(result: &Sweep, config: &SweepConfig) -> Vec<u8> {
    let series = scorer_series(config, |k, rate| {
        mean_of_finite(&result.per_drive(k, rate, |r| r.wrong_association_rate))
    });
    plot::line_chart(
        "Wrong data associations versus feature drop rate",
        "drop rate (fraction of the map dropped, lowest scores first)",
        "wrong-association rate (of the filter's associations, mean over the drives)",
        &series,
        &[],
        &[],
    )
}
