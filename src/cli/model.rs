//! `map_scorer model fit`: the score model from a table, for analysis and for comparing with
//! other tools on identical folds.

use crate::model::{fit, FitMode, LinearScore, ModelFit, ModelParams, Predictor, Table};
use crate::selection::density::{Density, Peak};
use crate::selection::modes::auto_selection;
use crate::tables::{CsvReader, ModelTableRecord};
use anyhow::{bail, Context, Result};
use serde::{Serialize, Serializer};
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
    /// The auto selection's density rule: paper (every density peak counts) or robust
    /// (default: only peaks with enough landmarks and prominence count).
    #[arg(long, value_name = "paper|robust")]
    selection_rule: Option<String>,
    /// Robust rule: least share of the scored landmarks in a counted peak's basin, in [0, 1)
    /// (default 0.05).
    #[arg(long, value_name = "F")]
    selection_min_mode_share: Option<f64>,
    /// Robust rule: least prominence of a counted peak as a fraction of the highest peak's
    /// density, in [0, 1) (default 0.1).
    #[arg(long, value_name = "F")]
    selection_min_prominence: Option<f64>,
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
    if let Some(rule) = &args.selection_rule {
        params.selection_rule = rule
            .parse()
            .map_err(|e: String| anyhow::anyhow!("--selection-rule: {e}"))?;
    }
    if let Some(share) = args.selection_min_mode_share {
        params.selection_min_mode_share = share;
    }
    if let Some(prominence) = args.selection_min_prominence {
        params.selection_min_prominence = prominence;
    }
    params.validate()?;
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
            // The ridge and lasso reports are part of this command's output.
            FitMode::CrossValidate {
                fold_ids,
                reports: true,
            }
        }
    };
    let result = fit(&table, &params, &mode)?;
    for warning in &result.warnings {
        eprintln!("map_scorer: warning: {warning}");
    }
    let original = result.original_scale();
    let json = to_json(&table, &params, &result, &original, &mode)?;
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

/// A map from predictor name to value, in the model's predictor order (a `{}` when there
/// are no values).
struct Named<'a> {
    names: &'a [Predictor],
    values: &'a [f64],
}

impl Serialize for Named<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_map(
            self.names
                .iter()
                .zip(self.values)
                .map(|(p, v)| (p.name(), v)),
        )
    }
}

/// A predictor-by-predictor matrix, row-major, as a map of [`Named`] rows.
struct NamedMatrix<'a> {
    names: &'a [Predictor],
    values: &'a [f64],
}

impl Serialize for NamedMatrix<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let p = self.names.len();
        s.collect_map(self.names.iter().enumerate().map(|(a, pa)| {
            let values = &self.values[a * p..(a + 1) * p];
            (
                pa.name(),
                Named {
                    names: self.names,
                    values,
                },
            )
        }))
    }
}

/// A coefficient path (per lambda, one value per predictor) as one array per predictor.
struct PathByPredictor<'a> {
    names: &'a [Predictor],
    path: &'a [Vec<f64>],
}

impl Serialize for PathByPredictor<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_map(self.names.iter().enumerate().map(|(j, p)| {
            let column: Vec<f64> = self.path.iter().map(|b| b[j]).collect();
            (p.name(), column)
        }))
    }
}

/// One alpha's CV curve in `model fit`'s JSON.
#[derive(Serialize)]
struct CvJson<'a> {
    alpha: f64,
    lambda: &'a [f64],
    mse_mean: &'a [f64],
    mse_se: &'a [f64],
    coefficient_path: PathByPredictor<'a>,
}

/// The ridge or lasso report at its lambda_1se.
#[derive(Serialize)]
struct ReportJson<'a> {
    lambda_1se: f64,
    coefficients: Named<'a>,
    intercept: f64,
}

/// `model fit --json`: keys in this order. serde_json writes a non-finite f64 as null (as
/// `json!` did), so NaN needs no special case. `Option<Option<_>>` fields are absent when
/// the outer is None (a fixed-point fit has no ridge, lasso or lasso_zeroed) and null when
/// the inner is (cross-validation that fell back).
#[derive(Serialize)]
struct FitJson<'a> {
    alpha: Option<f64>,
    lambda_min: Option<f64>,
    lambda_1se: Option<f64>,
    intercept: Option<f64>,
    coefficients: Named<'a>,
    coefficients_original: Named<'a>,
    #[serde(skip_serializing_if = "Option::is_none")]
    intercept_original: Option<f64>,
    mean: Named<'a>,
    std: Named<'a>,
    r_squared: f64,
    cv: Vec<CvJson<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    ridge: Option<Option<ReportJson<'a>>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    lasso: Option<Option<ReportJson<'a>>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    lasso_zeroed: Option<Vec<&'static str>>,
    correlation: NamedMatrix<'a>,
    predictor_r_squared: Named<'a>,
    scores: &'a [f64],
    kept: Vec<bool>,
    threshold: Option<f64>,
    selection: String,
    ignored_peaks: Vec<Peak>,
    #[serde(skip_serializing_if = "Option::is_none")]
    density: Option<Density>,
    #[serde(skip_serializing_if = "Option::is_none")]
    ids: Option<&'a [u64]>,
    labelled: usize,
    warnings: &'a [String],
}

/// The JSON document of a fit; `original` holds [`ModelFit::original_scale`].
fn to_json<'a>(
    table: &'a Table,
    params: &ModelParams,
    result: &'a ModelFit,
    original: &'a Option<(f64, Vec<f64>)>,
    mode: &FitMode,
) -> Result<FitJson<'a>> {
    let names = &result.predictors[..];
    let named = |values: &'a [f64]| Named { names, values };
    let ids: Vec<u64> = table
        .ids
        .clone()
        .unwrap_or_else(|| (0..table.len() as u64).collect());
    let selection = auto_selection(&result.scores, result.model.is_some(), &ids, &params.rule())?;
    let model = result.model.as_ref();
    let cross_validated = matches!(mode, FitMode::CrossValidate { .. });
    let report = |fit: Option<&'a LinearScore>| {
        cross_validated.then(|| {
            fit.map(|f| ReportJson {
                lambda_1se: f.lambda,
                coefficients: named(&f.coefficients),
                intercept: f.intercept,
            })
        })
    };
    let lasso = model.and_then(|m| m.lasso.as_ref());
    let lasso_zeroed = cross_validated.then(|| {
        lasso.map_or_else(Vec::new, |l| {
            names
                .iter()
                .zip(&l.coefficients)
                .filter(|(_, b)| **b == 0.0)
                .map(|(p, _)| p.name())
                .collect()
        })
    });
    Ok(FitJson {
        alpha: model.map(|m| m.fit.alpha),
        lambda_min: model.map(|m| m.lambda_min),
        lambda_1se: model.map(|m| m.fit.lambda),
        intercept: model.map(|m| m.fit.intercept),
        coefficients: named(model.map_or(&[][..], |m| &m.fit.coefficients)),
        coefficients_original: named(original.as_ref().map_or(&[][..], |(_, b)| &b[..])),
        intercept_original: original.as_ref().map(|(b0, _)| *b0),
        mean: named(&result.mean),
        std: named(&result.std),
        r_squared: result.r_squared,
        cv: model
            .map_or(&[][..], |m| &m.cv[..])
            .iter()
            .map(|c| CvJson {
                alpha: c.alpha,
                lambda: &c.lambda,
                mse_mean: &c.mse_mean,
                mse_se: &c.mse_se,
                coefficient_path: PathByPredictor {
                    names,
                    path: &c.path,
                },
            })
            .collect(),
        ridge: report(model.and_then(|m| m.ridge.as_ref())),
        lasso: report(lasso),
        lasso_zeroed,
        correlation: NamedMatrix {
            names,
            values: &result.correlation,
        },
        predictor_r_squared: named(&result.predictor_r_squared),
        scores: &result.scores,
        kept: selection.kept,
        threshold: selection.threshold,
        selection: selection.message,
        ignored_peaks: selection.ignored_peaks,
        density: selection.density,
        ids: table.ids.as_deref(),
        labelled: result.labelled,
        warnings: &result.warnings,
    })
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
