//! The paper's selection rule: fit a kernel density to the predicted scores, find the lowest
//! density between the lowest-score and the highest-score peaks, and keep the landmarks whose
//! score is above (that minimum - 0.5 * standard deviation of the scores).
//!
//! The paper used MATLAB's `ksdensity`, whose default normal-kernel bandwidth is
//! h = sigma (4 / 3N)^(1/5) with the robust sigma = MAD / 0.6745 (MAD: the median absolute
//! deviation from the median). "Its standard deviation" we read as the standard deviation of
//! the predicted scores, with MATLAB's `std` (N - 1).

use serde::Serialize;

/// A density evaluated on a grid.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Density {
    /// Grid points, ascending.
    pub x: Vec<f64>,
    /// Density at each grid point.
    pub y: Vec<f64>,
    /// The kernel bandwidth h.
    pub bandwidth: f64,
}

/// Grid points the density is evaluated on (MATLAB uses 100; the issue asks for >= 512).
pub const GRID_POINTS: usize = 512;

fn median(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    }
}

/// Sample standard deviation (N - 1), as MATLAB's `std`.
pub fn sample_std(values: &[f64]) -> f64 {
    let n = values.len() as f64;
    if values.len() < 2 {
        return 0.0;
    }
    let mean = values.iter().sum::<f64>() / n;
    (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

/// MATLAB ksdensity's default bandwidth; when the MAD is 0, 1.06 std N^(-1/5) (Silverman's
/// rule of thumb); None when the standard deviation is 0 too (all scores equal).
pub fn matlab_bandwidth(values: &[f64]) -> Option<f64> {
    let n = values.len();
    if n < 2 {
        return None;
    }
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    if sorted[0] == sorted[n - 1] {
        return None; // all equal: no spread at all (a computed std may round to 1e-17)
    }
    let m = median(&sorted);
    let mut deviations: Vec<f64> = sorted.iter().map(|v| (v - m).abs()).collect();
    deviations.sort_by(f64::total_cmp);
    let mad = median(&deviations);
    let h = if mad > 0.0 {
        mad / 0.6745 * (4.0 / (3.0 * n as f64)).powf(0.2)
    } else {
        1.06 * sample_std(values) * (n as f64).powf(-0.2)
    };
    (h > 0.0 && h.is_finite()).then_some(h)
}

/// The Gaussian kernel density of `values` with bandwidth `h`, on `points` points over
/// [min - 3h, max + 3h]: f(x) = 1 / (N h) sum_i phi((x - x_i) / h). Evaluated exactly.
pub fn kde(values: &[f64], h: f64, points: usize) -> Density {
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min) - 3.0 * h;
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max) + 3.0 * h;
    let step = (hi - lo) / (points - 1) as f64;
    let norm = 1.0 / (values.len() as f64 * h * (2.0 * std::f64::consts::PI).sqrt());
    let inv_h = 1.0 / h;
    let x: Vec<f64> = (0..points).map(|i| lo + step * i as f64).collect();
    let y = x
        .iter()
        .map(|&g| {
            values
                .iter()
                .map(|&v| {
                    let u = (g - v) * inv_h;
                    (-0.5 * u * u).exp()
                })
                .sum::<f64>()
                * norm
        })
        .collect();
    Density { x, y, bandwidth: h }
}

/// A density peak a selection rule left out of the threshold.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct Peak {
    /// The score at the peak.
    pub score: f64,
    /// The share of the scored landmarks in its basin.
    pub share: f64,
}

/// The outcome of the density rule.
#[derive(Debug, Clone, PartialEq)]
pub struct DensityThreshold {
    /// Peaks the rule did not count (empty for the paper's rule).
    pub ignored_peaks: Vec<Peak>,
    /// Keep scores above this; None keeps all.
    pub threshold: Option<f64>,
    /// The density it came from (None when the scores do not spread at all).
    pub density: Option<Density>,
    /// How the threshold was found, for logs and reports.
    pub reason: String,
}

/// Applies the paper's rule to `scores`.
pub fn density_threshold(scores: &[f64], std_factor: f64) -> DensityThreshold {
    let Some(h) = matlab_bandwidth(scores) else {
        return DensityThreshold {
            ignored_peaks: Vec::new(),
            threshold: None,
            density: None,
            reason: "the scores do not spread (standard deviation 0): every landmark kept".into(),
        };
    };
    let density = kde(scores, h, GRID_POINTS);
    let y = &density.y;
    let peaks: Vec<usize> = (1..y.len() - 1)
        .filter(|&i| y[i] > y[i - 1] && y[i] >= y[i + 1])
        .collect();
    if peaks.len() < 2 {
        return DensityThreshold {
            ignored_peaks: Vec::new(),
            threshold: None,
            density: Some(density),
            reason: "the score density has a single peak: every landmark kept".into(),
        };
    }
    let (first, last) = (peaks[0], peaks[peaks.len() - 1]);
    let lowest = (first..=last)
        .min_by(|&a, &b| y[a].total_cmp(&y[b]).then(a.cmp(&b)))
        .expect("first <= last");
    let spread = sample_std(scores);
    let threshold = density.x[lowest] - std_factor * spread;
    let reason = format!(
        "{} density peaks; lowest density {:.4} at score {:.4} between the peaks at {:.4} and {:.4}; \
         threshold = {:.4} - {std_factor} x std {:.4} = {:.4}",
        peaks.len(),
        y[lowest],
        density.x[lowest],
        density.x[first],
        density.x[last],
        density.x[lowest],
        spread,
        threshold
    );
    DensityThreshold {
        ignored_peaks: Vec::new(),
        threshold: Some(threshold),
        density: Some(density),
        reason,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bandwidth_by_hand() {
        // 1..=5: median 3, |dev| = 2 1 0 1 2 -> MAD 1; sigma = 1/0.6745.
        let h = matlab_bandwidth(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert!((h - (1.0 / 0.6745) * (4.0f64 / 15.0).powf(0.2)).abs() < 1e-12);
        // MAD 0 but spread: Silverman on the sample std.
        let v = [1.0, 1.0, 1.0, 1.0, 5.0];
        let h = matlab_bandwidth(&v).unwrap();
        assert!((h - 1.06 * sample_std(&v) * 5f64.powf(-0.2)).abs() < 1e-12);
        assert_eq!(matlab_bandwidth(&[2.0; 6]), None);
    }

    #[test]
    fn the_density_integrates_to_one() {
        let v: Vec<f64> = (0..50).map(|i| (i as f64 * 0.37).sin()).collect();
        let d = kde(&v, 0.2, 2048);
        let step = d.x[1] - d.x[0];
        let integral: f64 = d.y.iter().sum::<f64>() * step;
        assert!((integral - 1.0).abs() < 2e-3, "{integral}");
    }

    #[test]
    fn two_clusters_split_between_them_and_one_cluster_keeps_all() {
        let mut v: Vec<f64> = (0..60).map(|i| 0.1 + (i % 10) as f64 * 0.01).collect();
        v.extend((0..140).map(|i| 0.8 + (i % 10) as f64 * 0.01));
        let t = density_threshold(&v, 0.0);
        let threshold = t.threshold.unwrap();
        assert!(
            threshold > 0.25 && threshold < 0.75,
            "{threshold}: {}",
            t.reason
        );
        let with_std = density_threshold(&v, 0.5).threshold.unwrap();
        assert!((threshold - with_std - 0.5 * sample_std(&v)).abs() < 1e-12);
        let one: Vec<f64> = (0..100).map(|i| (i as f64 / 100.0).powi(2)).collect();
        let single = density_threshold(&one, 0.5);
        assert!(single.threshold.is_none(), "{}", single.reason);
        assert!(density_threshold(&[0.3; 10], 0.5).threshold.is_none());
    }
}
