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
    ///
    /// Coordinate descent finds the active set and the signs quickly, but with correlated
    /// predictors (n_F, Cr n_F and the track length move together) it then creeps towards
    /// the optimum for thousands of sweeps at small lambda. So whenever the sign pattern
    /// of `b` holds still, the optimum for that pattern is solved outright: on the active
    /// set A with signs s, the stationarity condition (G_AA + lambda (1 - a) I) b_A =
    /// c_A - lambda a s_A is a linear system (Cholesky, p is tiny). The candidate is taken
    /// only if it satisfies every KKT condition (the signs are s, and
    /// |c_j - G_jA b_A| <= lambda a off A), which makes it the exact minimiser (the
    /// objective is convex), not an approximation of it; otherwise the sweeps go on, so the
    /// result is never worse than descent to `tolerance` alone.
    pub fn solve(&self, a: f64, lambda: f64, b: &mut [f64], tolerance: f64) -> (f64, usize) {
        self.minimise(a, lambda, b, tolerance, true)
    }

    /// [`Problem::solve`], with the exact active-set step or by descent alone.
    fn minimise(
        &self,
        a: f64,
        lambda: f64,
        b: &mut [f64],
        tolerance: f64,
        exact_steps: bool,
    ) -> (f64, usize) {
        let p = self.p;
        let l1 = lambda * a;
        let l2 = lambda * (1.0 - a);
        let mut sweeps = 0;
        let mut tried: Option<u32> = None;
        let mut since_try = 0usize;
        let mut exact = ActiveSetScratch::default();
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
            // Try the exact solution when the pattern is new, or again every few sweeps
            // while it holds (a failed try means descent had not settled the signs yet).
            if !exact_steps {
                continue;
            }
            let pattern = sign_pattern(b);
            since_try += 1;
            if tried != Some(pattern) || since_try >= 16 {
                tried = Some(pattern);
                since_try = 0;
                if exact.solve(self, l1, l2, b) {
                    break;
                }
            }
        }
        let intercept = self.mean_y - b.iter().zip(&self.mean_x).map(|(b, m)| b * m).sum::<f64>();
        (intercept, sweeps)
    }
}

/// The sign of each coefficient, two bits each (p <= 16).
fn sign_pattern(b: &[f64]) -> u32 {
    b.iter().enumerate().fold(0, |acc, (j, &v)| {
        let s = if v > 0.0 {
            1
        } else if v < 0.0 {
            2
        } else {
            0
        };
        acc | (s << (2 * j))
    })
}

/// Buffers of the active-set solve, reused across tries.
#[derive(Default)]
struct ActiveSetScratch {
    active: Vec<usize>,
    matrix: Vec<f64>,
    rhs: Vec<f64>,
}

impl ActiveSetScratch {
    /// Solves the stationarity system on the active set and sign pattern of `b`; if the
    /// solution satisfies every KKT condition it is written to `b` and true returned, else
    /// `b` is left as it was.
    fn solve(&mut self, problem: &Problem, l1: f64, l2: f64, b: &mut [f64]) -> bool {
        let p = problem.p;
        let gram = &problem.gram;
        self.active.clear();
        self.active.extend((0..p).filter(|&j| b[j] != 0.0));
        let m = self.active.len();
        self.matrix.clear();
        self.rhs.clear();
        for &j in &self.active {
            for &k in &self.active {
                let ridge = if j == k { l2 } else { 0.0 };
                self.matrix.push(gram[j * p + k] + ridge);
            }
            self.rhs.push(problem.c[j] - l1 * b[j].signum());
        }
        if !cholesky_solve(&mut self.matrix, &mut self.rhs, m) {
            return false;
        }
        // KKT on A: each coefficient keeps its sign.
        let signs_hold = self
            .active
            .iter()
            .zip(&self.rhs)
            .all(|(&j, &x)| x != 0.0 && x.signum() == b[j].signum());
        if !signs_hold {
            return false;
        }
        // KKT off A: the correlation with the residual stays within the l1 penalty.
        let inactive_hold = (0..p).filter(|&j| b[j] == 0.0).all(|j| {
            if gram[j * p + j] <= 0.0 {
                return true;
            }
            let correlation: f64 = problem.c[j]
                - self
                    .active
                    .iter()
                    .zip(&self.rhs)
                    .map(|(&k, &x)| gram[j * p + k] * x)
                    .sum::<f64>();
            correlation.abs() <= l1
        });
        if !inactive_hold {
            return false;
        }
        for (&j, &x) in self.active.iter().zip(&self.rhs) {
            b[j] = x;
        }
        true
    }
}

/// Solves the m x m symmetric system in place (`rhs` becomes the solution) by Cholesky;
/// false when the matrix is not numerically positive definite (collinear predictors with
/// no ridge term), which leaves descent to carry on.
fn cholesky_solve(matrix: &mut [f64], rhs: &mut [f64], m: usize) -> bool {
    for j in 0..m {
        let mut d = matrix[j * m + j];
        for k in 0..j {
            d -= matrix[j * m + k] * matrix[j * m + k];
        }
        // Relative pivot floor: a pivot lost to cancellation means rank deficiency.
        if d.is_nan() || d <= 1e-12 * matrix[j * m + j].abs().max(f64::MIN_POSITIVE) {
            return false;
        }
        let d = d.sqrt();
        matrix[j * m + j] = d;
        for i in j + 1..m {
            let mut v = matrix[i * m + j];
            for k in 0..j {
                v -= matrix[i * m + k] * matrix[j * m + k];
            }
            matrix[i * m + j] = v / d;
        }
    }
    for i in 0..m {
        let mut v = rhs[i];
        for k in 0..i {
            v -= matrix[i * m + k] * rhs[k];
        }
        rhs[i] = v / matrix[i * m + i];
    }
    for i in (0..m).rev() {
        let mut v = rhs[i];
        for k in i + 1..m {
            v -= matrix[k * m + i] * rhs[k];
        }
        rhs[i] = v / matrix[i * m + i];
    }
    rhs.iter().all(|v| v.is_finite())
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

    /// Rows with strongly correlated predictors (as n_F, Cr n_F and the track length are),
    /// where descent alone needs many sweeps at small lambda.
    fn correlated_rows(n: usize) -> Vec<(Vec<f64>, f64)> {
        let mut rng = crate::rng::Rng::new(0x2545_F491_4F6C_DD1D);
        let mut uniform = move || rng.uniform();
        (0..n)
            .map(|_| {
                let q = uniform();
                let x0 = q + 0.01 * uniform();
                let x1 = q + 0.01 * uniform();
                let x2 = uniform();
                let x3 = x2 * q;
                let y = (q + 0.3 * x2 + 0.2 * (uniform() - 0.5)).clamp(0.0, 1.0);
                (vec![x0, x1, x2, x3], y)
            })
            .collect()
    }

    /// The centred objective, 1/2 b'Gb - c'b + lambda (a ||b||_1 + (1 - a)/2 ||b||^2).
    fn objective(problem: &Problem, a: f64, lambda: f64, b: &[f64]) -> f64 {
        let p = problem.p;
        let mut value = 0.0;
        for j in 0..p {
            for k in 0..p {
                value += 0.5 * b[j] * problem.gram[j * p + k] * b[k];
            }
            value -= problem.c[j] * b[j];
            value += lambda * (a * b[j].abs() + 0.5 * (1.0 - a) * b[j] * b[j]);
        }
        value
    }

    #[test]
    fn the_exact_step_finds_the_optimum_descent_converges_to() {
        let s = sums(&correlated_rows(500));
        let problem = Problem::new(&s);
        for a in [0.0, 0.1, 0.5, 0.9, 1.0] {
            let path = lambda_path(problem.lambda_max(a), 1e-4, 100);
            let (mut fast, mut slow) = (vec![0.0; 4], vec![0.0; 4]);
            let (mut fast_sweeps, mut slow_sweeps) = (0, 0);
            for &lambda in &path {
                let (b0_fast, n_fast) = problem.minimise(a, lambda, &mut fast, 1e-13, true);
                let (b0_slow, n_slow) = problem.minimise(a, lambda, &mut slow, 1e-15, false);
                fast_sweeps += n_fast;
                slow_sweeps += n_slow;
                for (f, s) in fast.iter().zip(&slow) {
                    assert!(
                        (f - s).abs() <= 1e-9 * s.abs().max(1.0),
                        "a {a} lambda {lambda}: {fast:?} vs {slow:?}"
                    );
                    // The same zeros: the exact step never invents or drops a coefficient.
                    assert_eq!(
                        *f == 0.0,
                        *s == 0.0,
                        "a {a} lambda {lambda}: {fast:?} vs {slow:?}"
                    );
                }
                assert!((b0_fast - b0_slow).abs() <= 1e-9);
                // And it is at least as good: the objective is no larger than descent's.
                let (f, s) = (
                    objective(&problem, a, lambda, &fast),
                    objective(&problem, a, lambda, &slow),
                );
                assert!(
                    f <= s + 1e-15 * s.abs().max(1.0),
                    "a {a} lambda {lambda}: {f} > {s}"
                );
            }
            assert!(
                fast_sweeps * 10 < slow_sweeps,
                "a {a}: {fast_sweeps} sweeps against {slow_sweeps}"
            );
        }
    }

    #[test]
    fn collinear_predictors_fall_back_to_descent() {
        // x1 = 2 x0 exactly: the lasso's active-set matrix is singular, descent still
        // converges and the exact step must not produce a non-finite answer.
        let rows: Vec<(Vec<f64>, f64)> = (0..30)
            .map(|i| {
                let x0 = (i % 7) as f64;
                (vec![x0, 2.0 * x0], 0.5 * x0 + ((i * 3) % 5) as f64 * 0.1)
            })
            .collect();
        let problem = Problem::new(&sums(&rows));
        let mut b = vec![0.0; 2];
        let (b0, _) = problem.solve(1.0, 1e-4, &mut b, 1e-13);
        assert!(b.iter().all(|v| v.is_finite()) && b0.is_finite(), "{b:?}");
        let mut reference = vec![0.0; 2];
        problem.minimise(1.0, 1e-4, &mut reference, 1e-15, false);
        // The fitted values agree (the split between collinear columns need not).
        let fitted = |b: &[f64]| b[0] + 2.0 * b[1];
        assert!((fitted(&b) - fitted(&reference)).abs() < 1e-9);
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
