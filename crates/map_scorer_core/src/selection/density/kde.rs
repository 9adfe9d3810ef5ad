//! The kernel density estimate behind the threshold rules of [`super`]: MATLAB `ksdensity`'s
//! bandwidth and the robust rule's capped one, and the Gaussian density on a grid, summed
//! exactly or, for large score sets, from linear bins. Apart from the rules, which only read
//! the density this computes.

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

/// Grid points the density is evaluated on (MATLAB uses 100); at least 512, so that the peaks
/// and valleys the threshold is taken from are grid points at most 1/511 of the span apart.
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
    reference_bandwidth(values, false)
}

/// The robust rule's bandwidth: MATLAB's, with its robust sigma capped at the interquartile
/// one, IQR / 1.349, and at Rousseeuw and Croux's Qn (as Silverman's rule of thumb takes the
/// smaller of two spreads: Silverman 1986, Section 3.4.2). The MAD of a map whose landmarks
/// fall in two groups of nearly equal size jumps when one landmark moves the median from the
/// gap between them to a group's far edge (by 2x or more, enough to blur the two groups into
/// one peak); the quartiles stay in their groups and do not jump. Neither sees the groups
/// themselves: with three groups 0.4 apart both measure the distance between groups, and the
/// bandwidth (~0.25 there) melts the middle group into a shoulder of its neighbour, where one
/// landmark more or less decides whether it is a peak. Qn, the first quartile of the pairwise
/// distances, is a within-group spread as soon as a quarter of the pairs lie inside groups
/// (two or three groups of any sizes above 10%, one dominant group), and for one group it is
/// the group's spread (0.30 against 0.37 for the other two on uniform scores). The cap is
/// [`QN_BANDWIDTH_FACTOR`] x Qn. All three ignore outliers. Where the MAD is the smallest (one
/// normal group, say) this is MATLAB's.
pub fn capped_bandwidth(values: &[f64]) -> Option<f64> {
    reference_bandwidth(values, true)
}

/// The robust rule's sigma is at most this many Qn: at Qn itself a group of 10 landmarks in
/// a map of 100 is smoothed at about 0.4 of its own spread and breaks into bumps too small
/// to count each (the property test found such sets); twice Qn keeps such groups whole and is
/// still a fifth of the MAD-based sigma of three groups 0.4 apart.
const QN_BANDWIDTH_FACTOR: f64 = 2.0;

/// Qn's consistency factor for the normal distribution (Rousseeuw and Croux 1993, eq. 3.4).
const QN_NORMAL_FACTOR: f64 = 2.2219;

/// Rousseeuw and Croux's (1993) Qn scale of `sorted` (ascending, n >= 2): 2.2219 x the k-th
/// smallest of the n (n - 1) / 2 distances |x_i - x_j|, i < j, with k = h (h - 1) / 2 and
/// h = n / 2 + 1 (integer division), about the first quartile. Exact: the distances are
/// non-negative floats, whose order is that of their bit patterns, so a bisection over the
/// bits finds the smallest computed distance d with at least k distances <= d in 64 steps,
/// each counting with two pointers in O(n): O(n) memory and 64 n steps rather than n^2 / 2.
/// Without the small-sample correction factors (their effect is a few percent at n = 10 and
/// vanishes with n; a bandwidth is no finer than that).
pub fn qn_scale(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    let half = n / 2 + 1;
    let k = (half * (half - 1) / 2) as u64;
    // Pairs (i, j), i < j, with sorted[j] - sorted[i] <= d.
    let pairs_within = |d: f64| -> u64 {
        let mut count = 0u64;
        let mut i = 0;
        for j in 0..n {
            while sorted[j] - sorted[i] > d {
                i += 1;
            }
            count += (j - i) as u64;
        }
        count
    };
    // The smallest bit pattern b (a non-negative float) with pairs_within(b) >= k.
    let (mut lo, mut hi) = (0u64, (sorted[n - 1] - sorted[0]).to_bits());
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if pairs_within(f64::from_bits(mid)) >= k {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    QN_NORMAL_FACTOR * f64::from_bits(lo)
}

/// The `q` quantile of `sorted` (ascending), linearly interpolated (R's type 7, numpy's default).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let at = q * (sorted.len() - 1) as f64;
    let (i, f) = (at.floor() as usize, at.fract());
    match sorted.get(i + 1) {
        Some(next) => sorted[i] + f * (next - sorted[i]),
        None => sorted[i],
    }
}

fn reference_bandwidth(values: &[f64], cap_at_iqr: bool) -> Option<f64> {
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
        let sigma = mad / 0.6745;
        let iqr = quantile(&sorted, 0.75) - quantile(&sorted, 0.25);
        let sigma = if cap_at_iqr && iqr > 0.0 {
            let qn = qn_scale(&sorted);
            let sigma = sigma.min(iqr / 1.349);
            if qn > 0.0 {
                sigma.min(QN_BANDWIDTH_FACTOR * qn)
            } else {
                sigma
            }
        } else {
            sigma
        };
        sigma * (4.0 / (3.0 * n as f64)).powf(0.2)
    } else {
        1.06 * sample_std(values) * (n as f64).powf(-0.2)
    };
    (h > 0.0 && h.is_finite()).then_some(h)
}

/// Above this many values the density is computed from linear bins ([`binned_kde`]): the
/// exact sum costs N x 512 exp calls (6 s at a million scores, too slow for a prune_map
/// reply), the binned one a fixed ~17M multiply-adds whatever N. At and below it, every
/// density is the exact one, bit for bit what it always was.
pub const KDE_EXACT_MAX: usize = 100_000;

/// Fine bins per grid step of the binned density.
const BINS_PER_STEP: usize = 64;

/// exp(-u^2 / 2) is exactly 0.0 in f64 beyond |u| = 38.6 (below the least subnormal):
/// kernel terms further out add nothing, in the exact sum as in the binned one.
const KERNEL_REACH: f64 = 38.7;

/// Below this many values the exact density runs on one thread.
const PARALLEL_MIN_VALUES: usize = 20_000;

/// The Gaussian kernel density of `values` with bandwidth `h`, on `points` points over
/// [min - 3h, max + 3h]: f(x) = 1 / (N h) sum_i phi((x - x_i) / h). Evaluated exactly up to
/// [`KDE_EXACT_MAX`] values (large sets on every core, each point's sum in the values'
/// order, so the same bits as one thread); binned above it.
pub fn kde(values: &[f64], h: f64, points: usize) -> Density {
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min) - 3.0 * h;
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max) + 3.0 * h;
    let step = (hi - lo) / (points - 1) as f64;
    let norm = 1.0 / (values.len() as f64 * h * (2.0 * std::f64::consts::PI).sqrt());
    let x: Vec<f64> = (0..points).map(|i| lo + step * i as f64).collect();
    let y = if values.len() > KDE_EXACT_MAX {
        binned_kde(values, h, lo, step, points, norm)
    } else {
        exact_kde(values, h, &x, norm)
    };
    Density { x, y, bandwidth: h }
}

fn exact_kde(values: &[f64], h: f64, x: &[f64], norm: f64) -> Vec<f64> {
    let inv_h = 1.0 / h;
    let at = |g: f64| {
        values
            .iter()
            .map(|&v| {
                let u = (g - v) * inv_h;
                (-0.5 * u * u).exp()
            })
            .sum::<f64>()
            * norm
    };
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(x.len());
    if values.len() < PARALLEL_MIN_VALUES || threads < 2 {
        return x.iter().map(|&g| at(g)).collect();
    }
    let chunk = x.len().div_ceil(threads);
    std::thread::scope(|scope| {
        let handles: Vec<_> = x
            .chunks(chunk)
            .map(|part| scope.spawn(move || part.iter().map(|&g| at(g)).collect::<Vec<f64>>()))
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("a density thread panicked"))
            .collect()
    })
}

/// The density from linear binning: each value split between the two fine bins around it
/// ([`BINS_PER_STEP`] per grid step) in proportion to its distance, then the bins' weights
/// summed under the kernel at each grid point. The grid points are bin centres, so the
/// kernel is one table of distances in bins. Linear binning keeps each value's mass and
/// mean; what it changes is second order in the bin width d: a relative error of about
/// (d / h)^2 / 8 of the density, with d / h ~ 0.004 at a million normal scores (h shrinks
/// as N^-1/5): ~2e-6, far below the density's own sampling noise (the robust rule's
/// [`kde_noise`](super::kde_noise)).
fn binned_kde(values: &[f64], h: f64, lo: f64, step: f64, points: usize, norm: f64) -> Vec<f64> {
    let bins = (points - 1) * BINS_PER_STEP + 1;
    let width = step / BINS_PER_STEP as f64;
    let mut weight = vec![0.0f64; bins + 1];
    for &v in values {
        let t = ((v - lo) / width).clamp(0.0, (bins - 1) as f64);
        let b = t.floor() as usize;
        let f = t - b as f64;
        weight[b] += 1.0 - f;
        weight[b + 1] += f;
    }
    let reach = ((KERNEL_REACH * h / width).ceil() as usize).min(bins - 1);
    let kernel: Vec<f64> = (0..=reach)
        .map(|d| {
            let u = d as f64 * width / h;
            (-0.5 * u * u).exp()
        })
        .collect();
    (0..points)
        .map(|g| {
            let centre = g * BINS_PER_STEP;
            let (first, last) = (centre.saturating_sub(reach), (centre + reach).min(bins - 1));
            (first..=last)
                .map(|b| weight[b] * kernel[b.abs_diff(centre)])
                .sum::<f64>()
                * norm
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::selection::density::{rule_threshold, RuleParams};

    #[test]
    fn qn_is_the_kth_smallest_pairwise_distance() {
        // Expected: 2.2219 x the k-th smallest |x_i - x_j|, k = h (h - 1) / 2, h = n / 2 + 1,
        // exactly as a sort of all n (n - 1) / 2 distances finds it, for n = 2..60.
        let mut rng = crate::rng::Rng::new(5);
        for n in 2..60usize {
            let mut v: Vec<f64> = (0..n).map(|_| rng.gauss(1.0)).collect();
            if n % 7 == 0 {
                v[1] = v[0]; // ties
            }
            v.sort_by(f64::total_cmp);
            let mut d: Vec<f64> = Vec::new();
            for i in 0..n {
                for j in i + 1..n {
                    d.push(v[j] - v[i]);
                }
            }
            d.sort_by(f64::total_cmp);
            let half = n / 2 + 1;
            let k = half * (half - 1) / 2;
            assert_eq!(qn_scale(&v), QN_NORMAL_FACTOR * d[k - 1], "n = {n}");
        }
    }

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
    fn the_parallel_exact_density_is_the_one_thread_sum_bit_for_bit() {
        let v: Vec<f64> = (0..30_000).map(|i| (i as f64 * 0.37).sin() * 3.0).collect();
        let d = kde(&v, 0.05, 97);
        let norm = 1.0 / (v.len() as f64 * 0.05 * (2.0 * std::f64::consts::PI).sqrt());
        for (g, y) in d.x.iter().zip(&d.y) {
            let sum: f64 = v
                .iter()
                .map(|&x| {
                    let u = (g - x) * (1.0 / 0.05);
                    (-0.5 * u * u).exp()
                })
                .sum();
            assert_eq!((sum * norm).to_bits(), y.to_bits());
        }
    }

    /// Two clusters of 300k scores: the binned density is the exact one to 1e-5 of its
    /// peak everywhere, its valley is at the same grid point, and the rule cuts there.
    #[test]
    fn the_binned_density_is_the_exact_one_to_its_bin_error() {
        let mut rng = crate::rng::Rng::new(11);
        let v: Vec<f64> = (0..300_000)
            .map(|i| {
                let u = rng.range(0.0, 1.0) + rng.range(0.0, 1.0) + rng.range(0.0, 1.0);
                if i % 3 == 0 {
                    0.2 + 0.05 * u
                } else {
                    0.6 + 0.08 * u
                }
            })
            .collect();
        assert!(v.len() > KDE_EXACT_MAX);
        let h = matlab_bandwidth(&v).unwrap();
        let binned = kde(&v, h, GRID_POINTS);
        let norm = 1.0 / (v.len() as f64 * h * (2.0 * std::f64::consts::PI).sqrt());
        let exact = exact_kde(&v, h, &binned.x, norm);
        let peak = exact.iter().copied().fold(0.0, f64::max);
        let worst = binned
            .y
            .iter()
            .zip(&exact)
            .map(|(b, e)| (b - e).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-5 * peak, "{worst} vs peak {peak}");
        let valley = |y: &[f64]| {
            let (a, b) = (GRID_POINTS / 5, 4 * GRID_POINTS / 5);
            (a..b).min_by(|&i, &j| y[i].total_cmp(&y[j])).unwrap()
        };
        assert_eq!(valley(&binned.y), valley(&exact));
        // The rule cuts below that valley: kde_std_factor standard deviations, at most
        // halfway down to the exact density's peak below it.
        let cut = rule_threshold(&v, &RuleParams::default());
        let at = valley(&exact);
        let below = (0..at)
            .max_by(|&i, &j| exact[i].total_cmp(&exact[j]))
            .unwrap();
        let (xv, xp) = (binned.x[at], binned.x[below]);
        let expected = (xv - 0.5 * sample_std(&v)).max(xv - (xv - xp) / 2.0);
        let t = cut.threshold.unwrap();
        assert!(
            (t - expected).abs() < 1e-12,
            "{t} vs {expected}: {}",
            cut.reason
        );
    }

    #[test]
    fn the_density_integrates_to_one() {
        let v: Vec<f64> = (0..50).map(|i| (i as f64 * 0.37).sin()).collect();
        let d = kde(&v, 0.2, 2048);
        let step = d.x[1] - d.x[0];
        let integral: f64 = d.y.iter().sum::<f64>() * step;
        assert!((integral - 1.0).abs() < 2e-3, "{integral}");
    }
}
