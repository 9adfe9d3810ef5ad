//! Elastic-net regression by coordinate descent on sufficient statistics.
//!
//! The objective is glmnet's, MATLAB's and scikit-learn's (with sklearn's `alpha` = lambda
//! and `l1_ratio` = a):
//!
//!   (1 / 2n) sum_i (y_i - b0 - x_i . b)^2 + lambda * ((1 - a) / 2 ||b||_2^2 + a ||b||_1)
//!
//! with the intercept b0 unpenalised. Centering within the training rows turns it into
//! 1/2 b'Gb - c'b + penalty, with G = Xc'Xc / n and c = Xc'yc / n, so one coordinate update
//! is b_j = S(c_j - sum_{k != j} G_jk b_k, lambda a) / (G_jj + lambda (1 - a)), S the soft
//! threshold. With a handful of predictors that costs O(p^2) per sweep whatever n is: the
//! rows are touched once, to sum G and c (and, for cross-validation, once more per fold).

/// Sums over a set of rows, from which any fit's statistics and any residual sum follow.
#[derive(Debug, Clone, PartialEq)]
pub struct RowSums {
    /// Number of rows.
    pub n: f64,
    /// sum x (p).
    pub x: Vec<f64>,
    /// sum y.
    pub y: f64,
    /// sum y^2.
    pub yy: f64,
    /// sum x y (p).
    pub xy: Vec<f64>,
    /// sum x x' (p x p, row-major).
    pub xx: Vec<f64>,
}

impl RowSums {
    /// Empty sums for p predictors.
    pub fn zero(p: usize) -> Self {
        RowSums {
            n: 0.0,
            x: vec![0.0; p],
            y: 0.0,
            yy: 0.0,
            xy: vec![0.0; p],
            xx: vec![0.0; p * p],
        }
    }

    /// Adds one row.
    #[inline]
    pub fn add(&mut self, x: &[f64], y: f64) {
        let p = x.len();
        self.n += 1.0;
        self.y += y;
        self.yy += y * y;
        for j in 0..p {
            self.x[j] += x[j];
            self.xy[j] += x[j] * y;
            let row = &mut self.xx[j * p..(j + 1) * p];
            for k in j..p {
                row[k] += x[j] * x[k];
            }
        }
    }

    /// Fills the lower triangle from the upper (after the last `add`).
    pub fn symmetrise(&mut self) {
        let p = self.x.len();
        for j in 0..p {
            for k in 0..j {
                self.xx[j * p + k] = self.xx[k * p + j];
            }
        }
    }

    /// `self - other` (the training rows of a fold: all rows minus the held-out ones).
    pub fn minus(&self, other: &RowSums) -> RowSums {
        let sub = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(a, b)| a - b).collect();
        RowSums {
            n: self.n - other.n,
            x: sub(&self.x, &other.x),
            y: self.y - other.y,
            yy: self.yy - other.yy,
            xy: sub(&self.xy, &other.xy),
            xx: sub(&self.xx, &other.xx),
        }
    }

    /// Sum of squared residuals of (b0, b) over these rows.
    pub fn residual_sum_of_squares(&self, b0: f64, b: &[f64]) -> f64 {
        let p = b.len();
        let mut quad = 0.0;
        for (j, bj) in b.iter().enumerate() {
            let row: f64 = self.xx[j * p..(j + 1) * p]
                .iter()
                .zip(b)
                .map(|(g, bk)| g * bk)
                .sum();
            quad += bj * row;
        }
        let bxy: f64 = b.iter().zip(&self.xy).map(|(b, s)| b * s).sum();
        let bx: f64 = b.iter().zip(&self.x).map(|(b, s)| b * s).sum();
        let rss = self.yy - 2.0 * b0 * self.y - 2.0 * bxy + self.n * b0 * b0 + 2.0 * b0 * bx + quad;
        rss.max(0.0)
    }
}

/// The centred problem of a set of rows.
#[derive(Debug, Clone)]
pub struct Problem {
    p: usize,
    mean_x: Vec<f64>,
    mean_y: f64,
    gram: Vec<f64>,
    c: Vec<f64>,
}

impl Problem {
    /// Centres the sums.
    pub fn new(sums: &RowSums) -> Problem {
        let p = sums.x.len();
        let n = sums.n;
        let mean_x: Vec<f64> = sums.x.iter().map(|s| s / n).collect();
        let mean_y = sums.y / n;
        let mut gram = vec![0.0; p * p];
        for j in 0..p {
            for k in 0..p {
                gram[j * p + k] = sums.xx[j * p + k] / n - mean_x[j] * mean_x[k];
            }
        }
        let c = (0..p)
            .map(|j| sums.xy[j] / n - mean_x[j] * mean_y)
            .collect();
        Problem {
            p,
            mean_x,
            mean_y,
            gram,
            c,
        }
    }

    /// lambda_max = max_j |x_j . (y - ybar)| / (n a): the smallest lambda at which every
    /// coefficient is zero (glmnet's, with a floored at 1e-3 so that ridge has a path too).
    pub fn lambda_max(&self, a: f64) -> f64 {
        self.c.iter().fold(0.0f64, |m, c| m.max(c.abs())) / a.max(1e-3)
    }

    /// Minimises the objective at (a, lambda), starting from `b` (warm start) and leaving
    /// the solution there; returns the intercept and the number of sweeps.
    pub fn solve(&self, a: f64, lambda: f64, b: &mut [f64], tolerance: f64) -> (f64, usize) {
        let p = self.p;
        let l1 = lambda * a;
        let l2 = lambda * (1.0 - a);
        let mut sweeps = 0;
        loop {
            sweeps += 1;
            let mut max_change = 0.0f64;
            let mut max_coef = 0.0f64;
            for j in 0..p {
                let gjj = self.gram[j * p + j];
                if gjj <= 0.0 {
                    b[j] = 0.0;
                    continue;
                }
                let row = &self.gram[j * p..(j + 1) * p];
                let mut partial = self.c[j];
                for k in 0..p {
                    if k != j {
                        partial -= row[k] * b[k];
                    }
                }
                let new = soft_threshold(partial, l1) / (gjj + l2);
                max_change = max_change.max((new - b[j]).abs());
                max_coef = max_coef.max(new.abs());
                b[j] = new;
            }
            if max_change <= tolerance * max_coef.max(1e-3) || sweeps >= 1_000_000 {
                break;
            }
        }
        let intercept = self.mean_y - b.iter().zip(&self.mean_x).map(|(b, m)| b * m).sum::<f64>();
        (intercept, sweeps)
    }
}

#[inline]
fn soft_threshold(z: f64, gamma: f64) -> f64 {
    if z > gamma {
        z - gamma
    } else if z < -gamma {
        z + gamma
    } else {
        0.0
    }
}

/// `count` values from `max` down to `ratio * max`, evenly spaced in log.
pub fn lambda_path(max: f64, ratio: f64, count: usize) -> Vec<f64> {
    if count == 1 {
        return vec![max];
    }
    let (lo, hi) = ((max * ratio).ln(), max.ln());
    (0..count)
        .map(|i| (hi + (lo - hi) * i as f64 / (count - 1) as f64).exp())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sums(rows: &[(Vec<f64>, f64)]) -> RowSums {
        let mut s = RowSums::zero(rows[0].0.len());
        for (x, y) in rows {
            s.add(x, *y);
        }
        s.symmetrise();
        s
    }

    #[test]
    fn unpenalised_fit_is_least_squares() {
        // y = 1 + 2 x0 - 3 x1 exactly.
        let rows: Vec<(Vec<f64>, f64)> = (0..20)
            .map(|i| {
                let x0 = i as f64 * 0.3 - 2.0;
                let x1 = ((i * 7) % 11) as f64 * 0.2;
                (vec![x0, x1], 1.0 + 2.0 * x0 - 3.0 * x1)
            })
            .collect();
        let s = sums(&rows);
        let problem = Problem::new(&s);
        let mut b = vec![0.0; 2];
        let (b0, _) = problem.solve(0.5, 0.0, &mut b, 1e-14);
        assert!(
            (b[0] - 2.0).abs() < 1e-9 && (b[1] + 3.0).abs() < 1e-9,
            "{b:?}"
        );
        assert!((b0 - 1.0).abs() < 1e-9);
        assert!(s.residual_sum_of_squares(b0, &b) < 1e-12);
        // At lambda_max every coefficient is zero, just below it one is not.
        let lmax = problem.lambda_max(1.0);
        let mut z = vec![0.0; 2];
        problem.solve(1.0, lmax, &mut z, 1e-14);
        assert_eq!(z, vec![0.0, 0.0]);
        problem.solve(1.0, lmax * 0.99, &mut z, 1e-14);
        assert!(z.iter().any(|v| *v != 0.0));
    }

    #[test]
    fn the_path_is_log_spaced_and_descending() {
        let path = lambda_path(2.0, 1e-4, 100);
        assert_eq!(path.len(), 100);
        assert!((path[0] - 2.0).abs() < 1e-15);
        assert!((path[99] - 2e-4).abs() < 1e-15);
        assert!(path.windows(2).all(|w| w[0] > w[1]));
        let r = path[1] / path[0];
        assert!(path.windows(2).all(|w| (w[1] / w[0] - r).abs() < 1e-12));
    }

    #[test]
    fn residuals_from_sums_match_direct() {
        let rows: Vec<(Vec<f64>, f64)> = (0..9)
            .map(|i| (vec![i as f64, (i * i) as f64 * 0.1], (i % 3) as f64))
            .collect();
        let s = sums(&rows);
        let (b0, b) = (0.3, [0.2, -0.1]);
        let direct: f64 = rows
            .iter()
            .map(|(x, y)| (y - b0 - x[0] * b[0] - x[1] * b[1]).powi(2))
            .sum();
        assert!((s.residual_sum_of_squares(b0, &b) - direct).abs() < 1e-10);
    }
}
