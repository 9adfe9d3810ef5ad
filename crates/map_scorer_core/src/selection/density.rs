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

mod kde;

pub use kde::{
    capped_bandwidth, kde, matlab_bandwidth, qn_scale, sample_std, Density, GRID_POINTS,
    KDE_EXACT_MAX,
};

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
