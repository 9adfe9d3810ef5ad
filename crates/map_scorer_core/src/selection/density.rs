//! The auto selection's threshold rules over the predicted scores: the paper's, and a robust
//! one that does not let a handful of landmarks move the threshold.
//!
//! Both fit a kernel density to the finite scores. The paper used MATLAB's `ksdensity`, whose
//! default normal-kernel bandwidth is h = sigma (4 / 3N)^(1/5) with the robust
//! sigma = MAD / 0.6745 (MAD: the median absolute deviation from the median); it is evaluated
//! on [`GRID_POINTS`] points over [min - 3h, max + 3h]. A *peak* is a grid point higher than
//! its left neighbour and at least as high as its right one.
//!
//! **The paper's rule** ([`SelectionRule::Paper`], Berrio et al., Section III-C): find the
//! lowest density between the lowest-score and the highest-score peaks and keep the landmarks
//! whose score is above (that minimum - 0.5 * standard deviation of the scores). "Its
//! standard deviation" we read as the standard deviation of the predicted scores, with
//! MATLAB's `std` (N - 1). A single peak keeps every landmark. Every peak counts, so one far
//! landmark makes a peak of its own and the "lowest density between the extreme peaks" moves
//! into the empty gap beside it: 400 landmarks in two clusters plus one scoring far above
//! them keep 1 landmark of 401.
//!
//! **The robust rule** ([`SelectionRule::Robust`], the default) counts only the peaks that
//! stand for a real group of landmarks, then applies the paper's threshold between them:
//!
//! 0. *Density*: as the paper's, except that the robust sigma of the bandwidth is capped at
//!    IQR / 1.349 and at 2 x Qn ([`capped_bandwidth`]): the MAD of a map in two groups of
//!    nearly equal size jumps when one landmark moves the median, and the bandwidth with it;
//!    with three groups the MAD and the IQR both measure the distances between groups and
//!    blur a middle group into its neighbour's shoulder, while Qn measures within groups.
//! 1. *Prominence* (topographic): from a peak of height H walk each way to the first density
//!    above H and note the lowest density on the way; the key col is the higher of those
//!    (a side that reaches no higher density before the grid ends does not count; the
//!    highest peak's prominence is H). Prominence = H - key col. A peak whose prominence is
//!    below `min_prominence` x the highest peak's density is a wiggle, not a group: it is
//!    *merged* into the neighbouring group across its key col, which in one dimension is the
//!    same as cutting the grid only at the lowest density between consecutive prominent
//!    peaks. So is a peak that is sampling noise by two tests ([`significant_peaks`]): its
//!    rise above its key col is under [`SIGNIFICANCE_Z`] standard errors of the density
//!    difference, and its basin holds fewer than that many sqrt(m) landmarks above what a flat
//!    density at the col would hold. On uniform scores at N ~ 1,000 the floor of 0.1 is only
//!    ~1.5 standard errors, and a noise bump passed it in one set in ten; in large maps the
//!    errors are small and the floor decides.
//! 2. *Share*: the basin of a prominent peak is the grid interval between those cuts on either
//!    side of it (the grid ends outermost); its share is the fraction of the finite scores
//!    that fall in it (a score on a cut belongs to the basin below). A prominent peak whose
//!    share is below `min_mode_share` is a small group (outliers, a stop-line landmark with
//!    thousands of detections) and does not count either; it is not merged, so its landmarks
//!    do not swell a neighbour's share.
//! 3. *Threshold*: one counted peak (or none) keeps every landmark, as the paper's single
//!    peak does. Otherwise take the valleys (lowest density) between consecutive counted
//!    peaks; the deepest one is the paper's "lowest density between" the extreme counted
//!    peaks, except that valleys within `min_prominence` x the highest peak of the deepest
//!    count as equally deep and the lowest-score one of them is taken (two empty gaps both
//!    have density ~0, and which is "lower" is rounding; the lower one keeps more landmarks,
//!    the safe side for a localiser). The threshold is that valley's score minus
//!    `std_factor` x std of all finite scores, but never below halfway from the valley down to
//!    the counted peak below it: in an empty gap the offset would otherwise cut the group
//!    below through its middle, where one landmark more moves many.
//!
//! Why merge the wiggles before counting shares: a cluster's density often has a shallow
//! secondary maximum on its shoulder; cutting at it would split the cluster's landmarks
//! between two basins and could push a real, 10%-sized cluster under the share floor. Why
//! not merge the small prominent groups: they are separate from their neighbours by a real
//! density valley, so their landmarks belong to no neighbour. The peaks left out are reported
//! ([`DensityThreshold::ignored_peaks`]) with the share the rule judged: a wiggle's own basin
//! between the density minima on either side of it, a small group's basin as in step 2.
//! Fewer than [`MIN_DENSITY_LANDMARKS`] finite scores keep every landmark: too few to fit a
//! density at all.
//!
//! What is left: the standard deviation of step 3 is that of all finite scores, so far
//! outliers widen the offset (by 0.5 x their added spread). A group of 10% of N beside one of
//! 90% has a peak about 0.11 of the highest (the ratio of their counts at equal spreads), just
//! above the prominence floor, and at N ~ 100 the bandwidth, fit to the large group, leaves
//! the small one's ten-odd landmarks in bumps: one landmark more or less can flip it in or
//! out. The property test (`tests/selection.rs`) passes its 256 fixed cases and proptest's
//! saved ones; on 6,000 more generated sets (seeds 1-4 of a counting harness) 2 failed, both
//! such a 10%/90% split (before the Qn cap and the noise tests: about 1 set in 100 failed).

use serde::{Deserialize, Serialize};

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
/// [`kde_noise`]).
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

/// A density peak a selection rule left out of the threshold.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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

/// Which rule turns the score density into a threshold (parameter `selection_rule`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SelectionRule {
    /// The paper's: every density peak counts.
    Paper,
    /// Only peaks with enough landmarks and prominence count (the module doc).
    #[default]
    Robust,
}

impl SelectionRule {
    /// Its parameter spelling.
    pub fn name(self) -> &'static str {
        match self {
            SelectionRule::Paper => "paper",
            SelectionRule::Robust => "robust",
        }
    }
}

impl std::str::FromStr for SelectionRule {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "paper" => Ok(SelectionRule::Paper),
            "robust" => Ok(SelectionRule::Robust),
            other => Err(format!(
                "unknown selection rule '{other}' (known: paper, robust)"
            )),
        }
    }
}

/// What the auto selection's threshold rule needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RuleParams {
    /// The rule.
    pub rule: SelectionRule,
    /// The threshold is the density minimum minus this many standard deviations.
    pub std_factor: f64,
    /// Robust rule: least share of the scored landmarks in a counted peak's basin.
    pub min_mode_share: f64,
    /// Robust rule: least prominence of a counted peak, as a fraction of the highest peak.
    pub min_prominence: f64,
}

impl RuleParams {
    /// The defaults of the parameters `selection_rule`, `kde_std_factor`,
    /// `selection_min_mode_share` and `selection_min_prominence`.
    pub const DEFAULT: RuleParams = RuleParams {
        rule: SelectionRule::Robust,
        std_factor: 0.5,
        min_mode_share: 0.05,
        min_prominence: 0.1,
    };
}

impl Default for RuleParams {
    fn default() -> Self {
        RuleParams::DEFAULT
    }
}

/// Fewer finite scores than this keep every landmark under the robust rule: a density of
/// five points says nothing about groups.
pub const MIN_DENSITY_LANDMARKS: usize = 6;

/// Applies `params.rule` to `scores` (finite ones: the caller leaves the others out).
pub fn rule_threshold(scores: &[f64], params: &RuleParams) -> DensityThreshold {
    match params.rule {
        SelectionRule::Paper => density_threshold(scores, params.std_factor),
        SelectionRule::Robust => robust_density_threshold(
            scores,
            params.std_factor,
            params.min_mode_share,
            params.min_prominence,
        ),
    }
}

/// Keep-all outcomes.
fn keep_all(
    density: Option<Density>,
    ignored_peaks: Vec<Peak>,
    reason: String,
) -> DensityThreshold {
    DensityThreshold {
        ignored_peaks,
        threshold: None,
        density,
        reason,
    }
}

const NO_SPREAD: &str = "the scores do not spread (standard deviation 0): every landmark kept";

/// The density's peaks: grid points above the left neighbour and not below the right one.
fn peak_indices(y: &[f64]) -> Vec<usize> {
    (1..y.len() - 1)
        .filter(|&i| y[i] > y[i - 1] && y[i] >= y[i + 1])
        .collect()
}

/// The grid point of lowest density in [a, b] (the first one on ties).
fn lowest_between(y: &[f64], a: usize, b: usize) -> usize {
    (a..=b)
        .min_by(|&i, &j| y[i].total_cmp(&y[j]).then(i.cmp(&j)))
        .expect("a <= b")
}

/// The paper's threshold at the grid point `lowest` between the peaks `first` and `last`.
fn threshold_between(
    density: &Density,
    scores: &[f64],
    std_factor: f64,
    (first, lowest, last): (usize, usize, usize),
    peaks: &str,
) -> (f64, String) {
    let (x, y) = (&density.x, &density.y);
    let spread = sample_std(scores);
    let threshold = x[lowest] - std_factor * spread;
    let reason = format!(
        "{peaks}; lowest density {:.4} at score {:.4} between the peaks at {:.4} and {:.4}; \
         threshold = {:.4} - {std_factor} x std {:.4} = {:.4}",
        y[lowest], x[lowest], x[first], x[last], x[lowest], spread, threshold
    );
    (threshold, reason)
}

/// Applies the paper's rule to `scores`.
pub fn density_threshold(scores: &[f64], std_factor: f64) -> DensityThreshold {
    let Some(h) = matlab_bandwidth(scores) else {
        return keep_all(None, Vec::new(), NO_SPREAD.into());
    };
    let density = kde(scores, h, GRID_POINTS);
    let peaks = peak_indices(&density.y);
    if peaks.len() < 2 {
        return keep_all(
            Some(density),
            Vec::new(),
            "the score density has a single peak: every landmark kept".into(),
        );
    }
    let (first, last) = (peaks[0], peaks[peaks.len() - 1]);
    let lowest = lowest_between(&density.y, first, last);
    let (threshold, reason) = threshold_between(
        &density,
        scores,
        std_factor,
        (first, lowest, last),
        &format!("{} density peaks", peaks.len()),
    );
    DensityThreshold {
        ignored_peaks: Vec::new(),
        threshold: Some(threshold),
        density: Some(density),
        reason,
    }
}

/// The topographic prominence of the peak at `p`: its height minus its key col, the higher of
/// the lowest densities met on the way to higher ground on either side (a side that reaches
/// no higher density before the grid ends leads nowhere and does not count; the highest
/// peak's prominence is its height).
fn prominence(y: &[f64], p: usize) -> f64 {
    let h = y[p];
    let col = |range: &mut dyn Iterator<Item = usize>| {
        let mut lowest = h;
        for i in range {
            if y[i] > h {
                return Some(lowest);
            }
            lowest = lowest.min(y[i]);
        }
        None
    };
    match (col(&mut (0..p).rev()), col(&mut (p + 1..y.len()))) {
        (Some(a), Some(b)) => h - a.max(b),
        (Some(a), None) | (None, Some(a)) => h - a,
        (None, None) => h,
    }
}

/// The fraction of `sorted` (ascending) in each basin cut at the scores `cuts` (ascending): a
/// score on a cut belongs to the basin below it.
fn basin_shares(sorted: &[f64], cuts: &[f64]) -> Vec<f64> {
    let n = sorted.len() as f64;
    let mut below: Vec<usize> = cuts
        .iter()
        .map(|&c| sorted.partition_point(|&s| s <= c))
        .collect();
    below.push(sorted.len());
    let mut previous = 0;
    below
        .into_iter()
        .map(|b| {
            let share = (b - previous) as f64 / n;
            previous = b;
            share
        })
        .collect()
}

/// How many standard errors a peak must stand out by to be more than sampling noise, in
/// either test of [`significant_peaks`] (step 1 of the module doc).
pub const SIGNIFICANCE_Z: f64 = 3.0;

/// The standard error of the difference between the density estimates at a peak of height
/// `peak` and its key col of height `col`: a Gaussian KDE's pointwise variance is about
/// f(x) R(K) / (N h) with R(K) = 1 / (2 sqrt(pi)) (Silverman 1986, eq. 3.18); the two are taken
/// as independent, which overstates the variance of a difference between nearby points: the
/// test is conservative, it calls a group noise sooner than an exact one would, and a group
/// called noise keeps its landmarks (the safe side for a localiser).
fn kde_noise(density: &Density, n: usize) -> impl Fn(f64, f64) -> f64 {
    let per_unit = 1.0 / (n as f64 * density.bandwidth * 2.0 * std::f64::consts::PI.sqrt());
    move |peak: f64, col: f64| ((peak + col).max(0.0) * per_unit).sqrt()
}

/// The prominent peaks (indices into `peaks`, ascending) that are more than sampling noise,
/// by either of two tests on the peak's basin (cut at the lowest density between consecutive
/// prominent peaks, the grid ends outermost): its prominence is at least [`SIGNIFICANCE_Z`]
/// standard errors of the density difference to its key col ([`kde_noise`]), or the basin,
/// of width w and holding m of the N scores, holds at least [`SIGNIFICANCE_Z`] sqrt(m) more
/// landmarks than a flat density at the key col c would put there (m - N c w; a count varies
/// by about sqrt(m)). The first test judges a peak at the bandwidth's scale and fails a small
/// group that a fine bandwidth leaves in bumps; the second judges the group's landmarks and
/// fails where groups overlap. The highest peak (density `top`) always stands. A peak found
/// to be noise is merged like a wiggle, and the cuts are redrawn without it until every peak
/// left stands. Returns those peaks and their basins' shares (step 2's).
fn significant_peaks(
    density: &Density,
    sorted: &[f64],
    peaks: &[usize],
    top: f64,
    mut prominent: Vec<usize>,
) -> (Vec<usize>, Vec<f64>) {
    let (x, y) = (&density.x, &density.y);
    let n = sorted.len() as f64;
    let noise = kde_noise(density, sorted.len());
    loop {
        let at: Vec<usize> = prominent.iter().map(|&k| peaks[k]).collect();
        let cuts = cuts_between(density, &at);
        let shares = basin_shares(sorted, &cuts);
        let mut edges = vec![x[0]];
        edges.extend(&cuts);
        edges.push(x[x.len() - 1]);
        let before = prominent.len();
        let mut k = 0;
        prominent.retain(|&peak| {
            let (p, m) = (peaks[peak], shares[k] * n);
            let col = y[p] - prominence(y, p);
            let expected = n * col * (edges[k + 1] - edges[k]);
            k += 1;
            y[p] >= top
                || y[p] - col >= SIGNIFICANCE_Z * noise(y[p], col)
                || m - expected >= SIGNIFICANCE_Z * m.sqrt()
        });
        if prominent.len() == before {
            return (prominent, shares);
        }
    }
}

/// The basins' cuts between consecutive peaks `at` (grid indices, ascending): the score of
/// the lowest density between each two.
fn cuts_between(density: &Density, at: &[usize]) -> Vec<f64> {
    at.windows(2)
        .map(|w| density.x[lowest_between(&density.y, w[0], w[1])])
        .collect()
}

/// The peaks the robust rule counts (grid indices, ascending), the ones it ignores, and a
/// sentence on them: steps 1 and 2 of the module doc.
fn count_peaks(
    density: &Density,
    scores: &[f64],
    peaks: &[usize],
    min_mode_share: f64,
    min_prominence: f64,
) -> (Vec<usize>, Vec<Peak>, String) {
    let (x, y) = (&density.x, &density.y);
    let mut sorted = scores.to_vec();
    sorted.sort_by(f64::total_cmp);
    let top = peaks.iter().map(|&p| y[p]).fold(0.0, f64::max);
    // Step 1: the wiggles, with the share of their own basin (for the report).
    let own_shares = basin_shares(&sorted, &cuts_between(density, peaks));
    let high: Vec<usize> = (0..peaks.len())
        .filter(|&k| prominence(y, peaks[k]) >= min_prominence * top)
        .collect();
    // Step 2's basins, cut only between the prominent peaks, come with them.
    let (prominent, shares) = significant_peaks(density, &sorted, peaks, top, high);
    let wiggles: Vec<usize> = (0..peaks.len())
        .filter(|k| !prominent.contains(k))
        .collect();
    let mut ignored: Vec<(usize, f64)> = wiggles.iter().map(|&k| (k, own_shares[k])).collect();
    let mut counted = Vec::new();
    for (&k, &share) in prominent.iter().zip(&shares) {
        if share >= min_mode_share {
            counted.push(peaks[k]);
        } else {
            ignored.push((k, share));
        }
    }
    ignored.sort_by_key(|&(k, _)| k);
    let ignored_peaks: Vec<Peak> = ignored
        .iter()
        .map(|&(k, share)| Peak {
            score: x[peaks[k]],
            share,
        })
        .collect();
    let summary = format!(
        "{} density peaks, {} counted (basin share >= {min_mode_share}, prominence >= \
         {min_prominence} of the highest){}",
        peaks.len(),
        counted.len(),
        describe_ignored(&ignored_peaks)
    );
    (counted, ignored_peaks, summary)
}

/// The robust rule (the module doc): only peaks holding at least `min_mode_share` of the
/// scores in their basin, with a prominence of at least `min_prominence` x the highest peak's
/// density, count; the paper's threshold between the extreme counted peaks.
pub fn robust_density_threshold(
    scores: &[f64],
    std_factor: f64,
    min_mode_share: f64,
    min_prominence: f64,
) -> DensityThreshold {
    if scores.len() < MIN_DENSITY_LANDMARKS {
        return keep_all(
            None,
            Vec::new(),
            format!(
                "{} scored landmarks are too few to fit a density (at least \
                 {MIN_DENSITY_LANDMARKS}): every landmark kept",
                scores.len()
            ),
        );
    }
    let Some(h) = capped_bandwidth(scores) else {
        return keep_all(None, Vec::new(), NO_SPREAD.into());
    };
    let density = kde(scores, h, GRID_POINTS);
    let peaks = peak_indices(&density.y);
    if peaks.len() < 2 {
        return keep_all(
            Some(density),
            Vec::new(),
            "the score density has a single peak: every landmark kept".into(),
        );
    }
    let (counted, ignored_peaks, summary) =
        count_peaks(&density, scores, &peaks, min_mode_share, min_prominence);
    if counted.len() < 2 {
        let reason = format!("{summary}: every landmark kept");
        return keep_all(Some(density), ignored_peaks, reason);
    }
    // Step 3: the valley between consecutive counted peaks that is the lowest, or as low as
    // the lowest within min_prominence x the highest peak (then the lowest-score one).
    let (x, y) = (&density.x, &density.y);
    let top = peaks.iter().map(|&p| y[p]).fold(0.0, f64::max);
    let valleys: Vec<usize> = counted
        .windows(2)
        .map(|w| lowest_between(y, w[0], w[1]))
        .collect();
    let deepest = valleys.iter().map(|&g| y[g]).fold(f64::INFINITY, f64::min);
    let k = valleys
        .iter()
        .position(|&g| y[g] <= deepest + min_prominence * top)
        .expect("the deepest valley qualifies");
    let (valley, below) = (valleys[k], counted[k]);
    let spread = sample_std(scores);
    let offset = x[valley] - std_factor * spread;
    let halfway = 0.5 * (x[valley] + x[below]);
    let threshold = offset.max(halfway);
    let reason = format!(
        "{summary}; valley (density {:.4}) at score {:.4} between the counted peaks at {:.4} \
         and {:.4}; threshold = max({:.4} - {std_factor} x std {:.4}, halfway down to the \
         peak below {:.4}) = {:.4}",
        y[valley],
        x[valley],
        x[below],
        x[counted[k + 1]],
        x[valley],
        spread,
        halfway,
        threshold
    );
    DensityThreshold {
        ignored_peaks,
        threshold: Some(threshold),
        density: Some(density),
        reason,
    }
}

/// "; ignored the peaks at 1.6000 (share 0.2%), ..." (the first five), or "".
fn describe_ignored(peaks: &[Peak]) -> String {
    if peaks.is_empty() {
        return String::new();
    }
    let mut listed: Vec<String> = peaks
        .iter()
        .take(5)
        .map(|p| format!("{:.4} (share {:.1}%)", p.score, 100.0 * p.share))
        .collect();
    if peaks.len() > 5 {
        listed.push(format!("and {} more", peaks.len() - 5));
    }
    format!("; ignored the peaks at {}", listed.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn prominence_and_shares_by_hand() {
        // Peaks at 1 (height 1), 3 (2, the highest) and 5 (0.8). Peak 1 reaches higher ground
        // only to the right, past 0.5: prominence 0.5. Peak 3 is the highest: 2. Peak 5
        // reaches higher ground only to the left, past 0.2: 0.6 (the grid end does not count).
        let y = [0.0, 1.0, 0.5, 2.0, 0.2, 0.8, 0.0];
        assert_eq!(peak_indices(&y), vec![1, 3, 5]);
        assert_eq!(prominence(&y, 1), 0.5);
        assert_eq!(prominence(&y, 3), 2.0);
        assert!((prominence(&y, 5) - 0.6).abs() < 1e-15);
        // Cuts at 1 and 2: a score on a cut belongs to the basin below.
        let shares = basin_shares(&[0.0, 1.0, 1.5, 2.0, 2.5], &[1.0, 2.0]);
        assert_eq!(shares, vec![0.4, 0.4, 0.2]);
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
