//! `map_scorer model fit`: the score model from a table, for analysis and for comparing with
//! other tools on identical folds.

use crate::model::select::auto_selection;
use crate::model::{fit, FitMode, ModelFit, ModelParams, Predictor, Table};
use crate::tables::{CsvReader, ModelTableRecord};
use anyhow::{bail, Context, Result};
use serde_json::{json, Map, Value};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    action: Action,
}

#[derive(Debug, clap::Subcommand)]
enum Action {
    /// Fit the score model to a CSV table and write the result as JSON.
    Fit(FitArgs),
}

#[derive(Debug, clap::Args)]
struct FitArgs {
    /// One row per landmark: predictor columns by name (or replay's scored_map.csv with
    /// units), `label` (or `empirical_probability`), optionally `id`.
    #[arg(long)]
    csv: PathBuf,
    /// Predictors, comma-separated (default: spanned_angle,track_length,detection_area,cr_x_detections).
    #[arg(long, value_delimiter = ',')]
    predictors: Option<Vec<String>>,
    /// Elastic-net mixing values, comma-separated (default .1,.5,.7,.9,.95,.99,1).
    #[arg(long, value_delimiter = ',')]
    alphas: Option<Vec<f64>>,
    /// Cross-validation folds (default 10).
    #[arg(long)]
    folds: Option<usize>,
    /// Seed of the fold assignment (default 0).
    #[arg(long)]
    seed: Option<u64>,
    /// Each row's fold, one integer 0..K-1 per line in the CSV's row order.
    #[arg(long)]
    fold_ids: Option<PathBuf>,
    /// Fit this single lambda (with --alpha) instead of cross-validating.
    #[arg(long, requires = "alpha")]
    lambda: Option<f64>,
    /// The mixing value of a single fit (with --lambda).
    #[arg(long, requires = "lambda")]
    alpha: Option<f64>,
    /// Where to write the JSON result.
    #[arg(long)]
    json: PathBuf,
}

pub fn run(args: Args) -> Result<ExitCode> {
    let Action::Fit(args) = args.action;
    let mut params = ModelParams::default();
    if let Some(names) = &args.predictors {
        params.predictors = names
            .iter()
            .map(|n| {
                Predictor::parse(n).with_context(|| {
                    format!(
                        "unknown predictor '{n}' (known: {})",
                        Predictor::ALL.map(|p| p.name()).join(", ")
                    )
                })
            })
            .collect::<Result<_>>()?;
    }
    if let Some(alphas) = &args.alphas {
        params.alphas = alphas.clone();
    }
    if let Some(folds) = args.folds {
        params.cv_folds = folds;
    }
    if let Some(seed) = args.seed {
        params.cv_seed = seed;
    }
    let text = std::fs::read_to_string(&args.csv)
        .with_context(|| format!("reading {}", args.csv.display()))?;
    let table = read_table(&text, &params.predictors)
        .with_context(|| format!("reading {}", args.csv.display()))?;
    let mode = match (args.alpha, args.lambda) {
        (Some(alpha), Some(lambda)) => {
            if !(alpha.is_finite()
                && (0.0..=1.0).contains(&alpha)
                && lambda.is_finite()
                && lambda >= 0.0)
            {
                bail!("--alpha must lie in [0, 1] and --lambda be >= 0, got {alpha} and {lambda}");
            }
            FitMode::Fixed { alpha, lambda }
        }
        _ => {
            let fold_ids = match &args.fold_ids {
                Some(path) => Some(read_fold_ids(path, table.len())?),
                None => None,
            };
            if let Some(ids) = &fold_ids {
                params.cv_folds = ids.iter().copied().max().unwrap_or(0) + 1;
            }
            FitMode::CrossValidate { fold_ids }
        }
    };
    let result = fit(&table, &params, &mode)?;
    for warning in &result.warnings {
        eprintln!("map_scorer: warning: {warning}");
    }
    let json = to_json(&table, &params, &result, &mode)?;
    std::fs::write(&args.json, serde_json::to_string_pretty(&json)? + "\n")
        .with_context(|| format!("writing {}", args.json.display()))?;
    Ok(ExitCode::SUCCESS)
}

/// Reads the table: a header row, then one row per landmark. Missing predictor columns and
/// bad numbers are errors with line numbers; an empty or NaN label leaves the row unlabelled.
pub fn read_table(text: &str, predictors: &[Predictor]) -> Result<Table> {
    let reader =
        CsvReader::new(text, str::to_string).context("empty file: expected a header row")?;
    let header = reader.header_text();
    let has = |names: &[&str]| reader.headers().any(|c| names.contains(&c));
    for p in predictors {
        if !has(&[p.name(), p.column_with_units()]) {
            bail!(
                "no column '{}' (or '{}') in the header '{header}'",
                p.name(),
                p.column_with_units()
            );
        }
    }
    if !has(&["label", "empirical_probability"]) {
        bail!("no 'label' (or 'empirical_probability') column in '{header}'");
    }
    let mut table = Table {
        ids: has(&["id"]).then(Vec::new),
        predictors: predictors.to_vec(),
        values: Vec::new(),
        labels: Vec::new(),
    };
    for row in reader.rows::<ModelTableRecord>() {
        let (line_no, row) = row?;
        for p in predictors {
            let cell = row.predictor(*p);
            let v: f64 = cell.parse().map_err(|_| {
                anyhow::anyhow!("line {line_no}: {} '{cell}' is not a number", p.name())
            })?;
            table.values.push(v);
        }
        let label = match row.label.as_deref().unwrap_or("") {
            "" => f64::NAN,
            s => s
                .parse::<f64>()
                .map_err(|_| anyhow::anyhow!("line {line_no}: label '{s}' is not a number"))?,
        };
        table.labels.push(label);
        if let Some(ids) = &mut table.ids {
            let cell = row.id.as_deref().unwrap_or("");
            ids.push(cell.parse().map_err(|_| {
                anyhow::anyhow!("line {line_no}: id '{cell}' is not an unsigned integer")
            })?);
        }
    }
    Ok(table)
}

fn read_fold_ids(path: &Path, rows: usize) -> Result<Vec<usize>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let ids: Vec<usize> = text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, l)| {
            l.trim().parse().map_err(|_| {
                anyhow::anyhow!(
                    "{} line {}: '{l}' is not a fold number",
                    path.display(),
                    i + 1
                )
            })
        })
        .collect::<Result<_>>()?;
    if ids.len() != rows {
        bail!("{}: {} fold ids for {rows} rows", path.display(), ids.len());
    }
    Ok(ids)
}

fn number(v: f64) -> Value {
    serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number)
}

fn named(names: &[Predictor], values: &[f64]) -> Value {
    Value::Object(
        names
            .iter()
            .zip(values)
            .map(|(p, v)| (p.name().to_string(), number(*v)))
            .collect(),
    )
}

fn to_json(
    table: &Table,
    params: &ModelParams,
    result: &ModelFit,
    mode: &FitMode,
) -> Result<Value> {
    let names = &result.predictors;
    let ids: Vec<u64> = table
        .ids
        .clone()
        .unwrap_or_else(|| (0..table.len() as u64).collect());
    let selection = auto_selection(result, &ids, params.kde_std_factor)?;
    let mut out = Map::new();
    let model = result.model.as_ref();
    out.insert(
        "alpha".into(),
        model.map_or(Value::Null, |m| number(m.fit.alpha)),
    );
    out.insert(
        "lambda_min".into(),
        model.map_or(Value::Null, |m| number(m.lambda_min)),
    );
    out.insert(
        "lambda_1se".into(),
        model.map_or(Value::Null, |m| number(m.fit.lambda)),
    );
    out.insert(
        "intercept".into(),
        model.map_or(Value::Null, |m| number(m.fit.intercept)),
    );
    out.insert(
        "coefficients".into(),
        model.map_or(json!({}), |m| named(names, &m.fit.coefficients)),
    );
    if let Some((intercept, coefficients)) = result.original_scale() {
        out.insert("coefficients_original".into(), named(names, &coefficients));
        out.insert("intercept_original".into(), number(intercept));
    } else {
        out.insert("coefficients_original".into(), json!({}));
    }
    out.insert("mean".into(), named(names, &result.mean));
    out.insert("std".into(), named(names, &result.std));
    out.insert("r_squared".into(), number(result.r_squared));
    let cv: Vec<Value> = model
        .map(|m| {
            m.cv.iter()
                .map(|c| {
                    let path: Map<String, Value> = names
                        .iter()
                        .enumerate()
                        .map(|(j, p)| {
                            (
                                p.name().to_string(),
                                json!(c.path.iter().map(|b| b[j]).collect::<Vec<f64>>()),
                            )
                        })
                        .collect();
                    json!({
                        "alpha": c.alpha,
                        "lambda": c.lambda,
                        "mse_mean": c.mse_mean,
                        "mse_se": c.mse_se,
                        "coefficient_path": path,
                    })
                })
                .collect()
        })
        .unwrap_or_default();
    out.insert("cv".into(), Value::Array(cv));
    for (key, fit) in [
        ("ridge", model.and_then(|m| m.ridge.as_ref())),
        ("lasso", model.and_then(|m| m.lasso.as_ref())),
    ] {
        if let Some(f) = fit {
            out.insert(
                key.into(),
                json!({"lambda_1se": number(f.lambda), "coefficients": named(names, &f.coefficients), "intercept": number(f.intercept)}),
            );
        } else if matches!(mode, FitMode::CrossValidate { .. }) {
            out.insert(key.into(), Value::Null);
        }
    }
    if matches!(mode, FitMode::CrossValidate { .. }) {
        let lasso_zero: Vec<&str> = model
            .and_then(|m| m.lasso.as_ref())
            .map(|l| {
                names
                    .iter()
                    .zip(&l.coefficients)
                    .filter(|(_, b)| **b == 0.0)
                    .map(|(p, _)| p.name())
                    .collect()
            })
            .unwrap_or_default();
        out.insert("lasso_zeroed".into(), json!(lasso_zero));
    }
    let p = names.len();
    let correlation: Map<String, Value> = names
        .iter()
        .enumerate()
        .map(|(a, pa)| {
            (
                pa.name().to_string(),
                named(names, &result.correlation[a * p..(a + 1) * p]),
            )
        })
        .collect();
    out.insert("correlation".into(), Value::Object(correlation));
    out.insert(
        "predictor_r_squared".into(),
        named(names, &result.predictor_r_squared),
    );
    out.insert(
        "scores".into(),
        Value::Array(result.scores.iter().map(|s| number(*s)).collect()),
    );
    out.insert("kept".into(), json!(selection.kept));
    out.insert(
        "threshold".into(),
        selection.threshold.map_or(Value::Null, number),
    );
    out.insert("selection".into(), json!(selection.message));
    if let Some(d) = &selection.density {
        out.insert(
            "density".into(),
            json!({"x": d.x, "y": d.y, "bandwidth": d.bandwidth}),
        );
    }
    if let Some(ids) = &table.ids {
        out.insert("ids".into(), json!(ids));
    }
    out.insert("labelled".into(), json!(result.labelled));
    out.insert("warnings".into(), json!(result.warnings));
    Ok(Value::Object(out))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_read_by_name_with_quotes_units_and_line_numbers() {
        let predictors = [Predictor::SpannedAngle, Predictor::Detections];
        // Columns with units as scored_map.csv has them, a quoted cell, an unused column with
        // a comma in it, an empty and a NaN label, a blank line.
        let text = "id,note,spanned_angle_deg,detections,empirical_probability\n\
                    7,\"a, b\",\"12.5\",3,0.25\n\n8,x, 1 ,0,\n9,,2,1,NaN\n";
        let table = read_table(text, &predictors).unwrap();
        assert_eq!(table.ids, Some(vec![7, 8, 9]));
        assert_eq!(table.values, [12.5, 3.0, 1.0, 0.0, 2.0, 1.0]);
        assert_eq!(table.labels[0], 0.25);
        assert!(table.labels[1].is_nan() && table.labels[2].is_nan());
        let bad = text.replace("9,,2", "9,,two");
        let err = read_table(&bad, &predictors).unwrap_err().to_string();
        assert_eq!(err, "line 5: spanned_angle 'two' is not a number");
        let err = read_table("id,label\n1,0.5\n", &predictors).unwrap_err();
        assert!(
            err.to_string().contains("no column 'spanned_angle'"),
            "{err}"
        );
        assert!(read_table("", &predictors).is_err());
    }
}
