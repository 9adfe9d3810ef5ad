//! Standardisation: z-scores of each predictor over the labelled rows, 1/N variance (as
//! glmnet and MATLAB standardise internally), computed once per refit and shared by the
//! full fit and every fold; columns that cannot be standardised are left out with a warning.

use super::{Predictor, Table};

/// A table's labelled rows and usable columns, with each column's mean and standard deviation.
pub(crate) struct Standardised<'t> {
    table: &'t Table,
    /// Table rows with a finite label, in table order: the rows fitted.
    pub labelled: Vec<usize>,
    /// Table columns used (finite and not constant over the labelled rows).
    used: Vec<usize>,
    /// The predictors of `used`.
    pub predictors: Vec<Predictor>,
    /// Mean of each used column over the labelled rows.
    pub mean: Vec<f64>,
    /// Its standard deviation, 1/N.
    pub std: Vec<f64>,
    /// The labels of `labelled`.
    pub labels: Vec<f64>,
    /// Their mean (0 without labelled rows).
    pub label_mean: f64,
    /// The columns left out, and why.
    pub warnings: Vec<String>,
}

impl<'t> Standardised<'t> {
    /// Chooses the columns and their standardisation over the labelled rows of `table`.
    pub fn new(table: &'t Table) -> Standardised<'t> {
        let labelled: Vec<usize> = (0..table.len())
            .filter(|&i| table.labels[i].is_finite())
            .collect();
        let n = labelled.len();
        let mut warnings = Vec::new();
        let (mut used, mut mean, mut std) = (Vec::new(), Vec::new(), Vec::new());
        for j in 0..table.predictors.len() {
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
            // Constant relative to its own magnitude: z-scores would be noise over ~0.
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
        let labels: Vec<f64> = labelled.iter().map(|&i| table.labels[i]).collect();
        let label_mean = if n > 0 {
            labels.iter().sum::<f64>() / n as f64
        } else {
            0.0
        };
        Standardised {
            table,
            predictors: used.iter().map(|&j| table.predictors[j]).collect(),
            labelled,
            used,
            mean,
            std,
            labels,
            label_mean,
            warnings,
        }
    }

    /// Number of used predictors, p.
    pub fn p(&self) -> usize {
        self.used.len()
    }

    /// Table row `i` standardised; a value that turns non-finite (a NaN in an unlabelled row)
    /// becomes 0, the column's mean.
    pub fn z_row(&self, i: usize) -> Vec<f64> {
        let row = self.table.row(i);
        self.used
            .iter()
            .enumerate()
            .map(|(k, &j)| {
                let v = (row[j] - self.mean[k]) / self.std[k];
                if v.is_finite() {
                    v
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// The labelled rows standardised, in `labelled` order.
    pub fn labelled_z(&self) -> Vec<Vec<f64>> {
        self.labelled.iter().map(|&i| self.z_row(i)).collect()
    }
}
