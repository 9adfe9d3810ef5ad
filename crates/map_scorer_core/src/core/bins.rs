//! Bearing bins around a landmark: the discretised angles of the paper's Section III-A.
//!
//! The bearing of the vehicle seen from landmark n is theta = atan2(y_v - y_fn, x_v - x_fn),
//! "calculated and rounded" to a bin of `bearing_bin_deg` (1 degree in the paper):
//! bin = round(theta / w) mod B, so 359.6 and -0.2 degrees both fall in bin 0.
//! Two structures hold bins: [`DetectedBins`], the paper's vector mR_fn of the largest range
//! seen in each bin (only marked bins are stored), and [`BinSet`], a bitset for the bins the
//! trajectory swept (the maximum possible spanned angle).
//!
//! Neither structure stores its bin count (it would cost every stored accumulator a field),
//! so merging sets built for different counts would add up bins that mean different angles.
//! [`DetectedBins::fits`] and [`BinSet::fits`] tell whether a set can have been built for a
//! given count, for the checked merge ([`super::accumulator::LandmarkAccumulator::merge_checked`])
//! and for data read from disk.

use serde::{Deserialize, Serialize};

/// Bins built for another bin count than the one in force (another `bearing_bin_deg`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BinMismatch {
    /// A detected bin index beyond the count.
    #[error("detected bearing bin {bin} lies outside the {bins} bins in force")]
    DetectedOutOfRange {
        /// The bin found.
        bin: u16,
        /// The bins in force.
        bins: usize,
    },
    /// A swept-bin set sized (or marked) for another count.
    #[error("a swept-bin set of {words} 64-bit words does not fit the {bins} bins in force (that takes {expected} words, no bit beyond bin {last})", expected = .bins.div_ceil(64), last = .bins.saturating_sub(1))]
    SweptSize {
        /// Words found.
        words: usize,
        /// The bins in force.
        bins: usize,
    },
}

/// Rounds half away from zero, exactly as `f64::round`, without the libm call that
/// `round` costs on baseline x86-64 (no SSE4.1): the truncation is one instruction and the
/// fraction `x - trunc(x)` is exact. For |x| < 2^53.
#[inline]
pub fn round_half_away(x: f64) -> i64 {
    let t = x as i64;
    let frac = x - t as f64;
    if frac >= 0.5 {
        t + 1
    } else if frac <= -0.5 {
        t - 1
    } else {
        t
    }
}

/// Euclidean distance of (dx, dy). `f64::hypot` guards against overflow that map-frame
/// coordinates never reach, at several times the cost.
#[inline]
pub fn distance(dx: f64, dy: f64) -> f64 {
    (dx * dx + dy * dy).sqrt()
}

/// The bin of bearing `theta` (radians) for `bins` bins around the circle.
#[inline]
pub fn bearing_bin(theta: f64, bins: usize) -> u16 {
    let units = theta * (bins as f64 / std::f64::consts::TAU);
    round_half_away(units).rem_euclid(bins as i64) as u16
}

/// The resolution mR_fn is kept at: 2^-10 m (about 1 mm). A power of two, so quantising is
/// exact arithmetic, every kept range is an f32 (up to 16 km, where f32's own spacing is
/// coarser still), and a stored range is a small integer count of quanta: the jitter of
/// where a scan fell inside its bin costs ~8 bits a bin in a session record instead of the
/// ~17 of an f32's low bits. A millimetre is far below any range sensor's noise, and the
/// predictors built on mR_fn (Ml_fn, Ma_fn) move by less than 1e-4 of themselves.
pub const RANGE_QUANTA_PER_M: f64 = 1024.0;

/// `range` (metres) as mR_fn keeps it: the nearest multiple of 1 / [`RANGE_QUANTA_PER_M`]
/// (half away from zero), as f32.
#[inline]
pub fn quantise_range(range: f64) -> f32 {
    let quanta = range * RANGE_QUANTA_PER_M;
    // At and beyond 2^52 every f64 is an integer already.
    let whole = if quanta.abs() < 4_503_599_627_370_496.0 {
        round_half_away(quanta) as f64
    } else {
        quanta
    };
    (whole / RANGE_QUANTA_PER_M) as f32
}

/// The bearing from a landmark at (xf, yf) to the vehicle at (xv, yv), radians.
#[inline]
pub fn bearing(xf: f64, yf: f64, xv: f64, yv: f64) -> f64 {
    (yv - yf).atan2(xv - xf)
}

/// mR_fn: for each marked bearing bin, the largest landmark-vehicle distance seen from it.
/// Sorted by bin; only marked bins are stored.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DetectedBins(Vec<(u16, f32)>);

impl DetectedBins {
    /// Marks `bin`, keeping the larger of the stored and the new range.
    #[inline]
    pub fn record(&mut self, bin: u16, range: f32) {
        match self.0.binary_search_by_key(&bin, |&(b, _)| b) {
            Ok(i) => {
                if range > self.0[i].1 {
                    self.0[i].1 = range;
                }
            }
            Err(i) => self.0.insert(i, (bin, range)),
        }
    }

    /// The bins of `pairs` (bin, max range), which must be strictly increasing by bin (as
    /// [`DetectedBins::iter`] gives them); None otherwise. For the store's decoder.
    pub fn from_sorted(pairs: Vec<(u16, f32)>) -> Option<DetectedBins> {
        pairs
            .windows(2)
            .all(|w| w[0].0 < w[1].0)
            .then_some(DetectedBins(pairs))
    }

    /// Number of marked bins.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    /// No bin marked.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// (bin, max range) pairs in bin order.
    pub fn iter(&self) -> impl Iterator<Item = (u16, f32)> + '_ {
        self.0.iter().copied()
    }

    /// The union of two bin vectors, with the larger range where both marked a bin.
    pub fn merge(&mut self, other: &DetectedBins) {
        if other.0.is_empty() {
            return;
        }
        let mut out = Vec::with_capacity(self.0.len() + other.0.len());
        let (mut i, mut j) = (0, 0);
        let (a, b) = (&self.0, &other.0);
        while i < a.len() && j < b.len() {
            match a[i].0.cmp(&b[j].0) {
                std::cmp::Ordering::Less => {
                    out.push(a[i]);
                    i += 1;
                }
                std::cmp::Ordering::Greater => {
                    out.push(b[j]);
                    j += 1;
                }
                std::cmp::Ordering::Equal => {
                    out.push((a[i].0, a[i].1.max(b[j].1)));
                    i += 1;
                    j += 1;
                }
            }
        }
        out.extend_from_slice(&a[i..]);
        out.extend_from_slice(&b[j..]);
        out.shrink_to_fit();
        self.0 = out;
    }

    /// Ml_fn = mR_fn . A_r: the sum of the max ranges times the bin width in radians.
    pub fn track_length(&self, bin_width_rad: f64) -> f64 {
        self.0.iter().map(|&(_, r)| r as f64).sum::<f64>() * bin_width_rad
    }

    /// Ma_fn = 1/2 mR_fn^2 . A_r (the paper prints this equation under the name Ml).
    pub fn detection_area(&self, bin_width_rad: f64) -> f64 {
        0.5 * self
            .0
            .iter()
            .map(|&(_, r)| (r as f64) * (r as f64))
            .sum::<f64>()
            * bin_width_rad
    }

    /// Heap bytes held.
    pub fn heap_bytes(&self) -> usize {
        self.0.capacity() * std::mem::size_of::<(u16, f32)>()
    }

    /// Whether every marked bin lies inside `bins` bins. A set built for fewer bins passes
    /// (its indices are valid ones); the swept set beside it ([`BinSet::fits`]) is what
    /// tells most such counts apart.
    pub fn fits(&self, bins: usize) -> Result<(), BinMismatch> {
        // Sorted by bin: the last is the largest.
        match self.0.last() {
            Some(&(bin, _)) if bin as usize >= bins => {
                Err(BinMismatch::DetectedOutOfRange { bin, bins })
            }
            _ => Ok(()),
        }
    }
}

/// The edges of the bins as unit vectors, so that "is this direction still in bin k" costs
/// two cross products instead of an atan2. Each bin holds its lower and upper edge side by
/// side (the upper being the next bin's lower), so a test reads one entry with no wrap-around
/// at the last bin.
#[derive(Debug, Clone)]
pub struct BinEdges(Vec<[[f64; 2]; 2]>);

impl BinEdges {
    /// Edges of `bins` bins: bin k spans bearings [(k - 1/2) w, (k + 1/2) w).
    pub fn new(bins: usize) -> Self {
        let w = std::f64::consts::TAU / bins as f64;
        let lower: Vec<[f64; 2]> = (0..bins)
            .map(|k| {
                let a = (k as f64 - 0.5) * w;
                [a.cos(), a.sin()]
            })
            .collect();
        BinEdges(
            (0..bins)
                .map(|k| [lower[k], lower[if k + 1 == bins { 0 } else { k + 1 }]])
                .collect(),
        )
    }

    /// The margin `side` requires of direction (dx, dy): see there.
    #[inline]
    fn margin(dx: f64, dy: f64) -> f64 {
        1e-12 * (dx.abs() + dy.abs())
    }

    /// Where direction (dx, dy) lies against bin `k`, judged clear of rounding: the cross
    /// products with its edges are sin(angle to the edge) |d|, and requiring them beyond
    /// `margin` = 1e-12 |d|_1 (an angle of 1e-12 rad at least) dwarfs every rounding
    /// involved: the edges' cos/sin and the products (~1e-16 relative), atan2 (~1e-16 rad)
    /// and the scaling to bin units in `bearing_bin` (~1e-13 units, 1e-15 rad at 1-degree
    /// bins). So `Inside` means `bearing_bin(atan2(dy, dx))` is provably `k`. A direction
    /// nearer an edge than that, or a zero one, is `Unclear` and the caller computes the
    /// bearing.
    #[inline]
    fn side(&self, k: usize, dx: f64, dy: f64, margin: f64) -> Side {
        let [lo, hi] = self.0[k];
        let above_lo = lo[0] * dy - lo[1] * dx;
        let below_hi = hi[0] * dy - hi[1] * dx;
        match (above_lo > margin, below_hi < -margin) {
            (true, true) => Side::Inside,
            // Past the upper edge; short of the lower edge. (A direction outside both,
            // possible only for bins wider than half the circle, or on an edge, is unclear.)
            (true, false) if below_hi > margin => Side::After,
            (false, true) if above_lo < -margin => Side::Before,
            _ => Side::Unclear,
        }
    }

    /// Whether direction (dx, dy) lies inside bin `k` clear of both edges, so that
    /// `bearing_bin(atan2(dy, dx))` is provably `k` without calling atan2 (see `side`).
    #[inline]
    pub fn strictly_inside(&self, k: u16, dx: f64, dy: f64) -> bool {
        self.side(k as usize, dx, dy, Self::margin(dx, dy)) == Side::Inside
    }

    /// The bin of direction (dx, dy), found by stepping from bin `k` towards it while it is
    /// clearly past an edge (so provably `bearing_bin`'s answer), or None when it is not
    /// within a few bins of `k` or lies at an edge: the caller computes the bearing. A
    /// vehicle that moves a little between two calls moves the bearing by a bin or two.
    #[inline]
    pub fn near(&self, k: u16, dx: f64, dy: f64) -> Option<u16> {
        let n = self.0.len();
        let margin = Self::margin(dx, dy);
        let mut k = k as usize;
        for _ in 0..4 {
            k = match self.side(k, dx, dy, margin) {
                Side::Inside => return Some(k as u16),
                Side::After if k + 1 == n => 0,
                Side::After => k + 1,
                Side::Before if k == 0 => n - 1,
                Side::Before => k - 1,
                Side::Unclear => return None,
            };
        }
        None
    }
}

/// Where a direction lies against a bin (see `BinEdges::side`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    Inside,
    After,
    Before,
    Unclear,
}

/// A set of bearing bins, as a bitset allocated on first use.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct BinSet(Vec<u64>);

impl BinSet {
    #[inline]
    fn ensure(&mut self, bins: usize) {
        let words = bins.div_ceil(64);
        if self.0.len() < words {
            self.0.resize(words, 0);
        }
    }

    /// Marks one bin.
    #[inline]
    pub fn mark(&mut self, bin: u16, bins: usize) {
        self.ensure(bins);
        self.0[bin as usize / 64] |= 1 << (bin % 64);
    }

    /// Whether a bin is marked.
    pub fn contains(&self, bin: u16) -> bool {
        self.0
            .get(bin as usize / 64)
            .is_some_and(|w| w & (1 << (bin % 64)) != 0)
    }

    /// Marks every bin the bearing passes through going from `from` to `to` (radians) the
    /// shorter way round: the bins of round(from / w) to round(to / w).
    pub fn mark_arc(&mut self, from: f64, to: f64, bins: usize) {
        let scale = bins as f64 / std::f64::consts::TAU;
        let start = from * scale;
        let mut delta = (to - from) * scale;
        // Wrap the difference into (-B/2, B/2]: the shorter arc.
        let half = bins as f64 / 2.0;
        delta -= round_half_away(delta / bins as f64) as f64 * bins as f64;
        if delta <= -half {
            delta += bins as f64;
        }
        let first = round_half_away(start);
        let last = round_half_away(start + delta);
        let step = if last >= first { 1 } else { -1 };
        let mut k = first;
        loop {
            self.mark(k.rem_euclid(bins as i64) as u16, bins);
            if k == last {
                break;
            }
            k += step;
        }
    }

    /// Marks the bins from `from` to `to` inclusive, stepping the shorter way round.
    pub fn mark_span(&mut self, from: u16, to: u16, bins: usize) {
        self.ensure(bins);
        if from == to {
            // Most trail segments stay in one bin.
            self.0[from as usize / 64] |= 1 << (from % 64);
            return;
        }
        // The shorter way round from `from` to `to` (forward on a tie) covers the bins that
        // going forward from its lower end does: d bins from `from`, or n - d from `to`.
        // Word masks and no integer division: this runs for every landmark near every
        // trail segment.
        let n = bins;
        let (from, to) = (from as usize, to as usize);
        let d = if to >= from { to - from } else { to + n - from };
        let (start, steps) = if d > n / 2 { (to, n - d) } else { (from, d) };
        let end = start + steps;
        if end < n {
            self.mark_range(start, end);
        } else {
            self.mark_range(start, n - 1);
            self.mark_range(0, end - n);
        }
    }

    /// Marks bins `lo..=hi` (lo <= hi, inside the allocated words).
    #[inline]
    fn mark_range(&mut self, lo: usize, hi: usize) {
        let (first, last) = (lo / 64, hi / 64);
        let low_mask = u64::MAX << (lo % 64);
        let high_mask = u64::MAX >> (63 - hi % 64);
        if first == last {
            self.0[first] |= low_mask & high_mask;
        } else {
            self.0[first] |= low_mask;
            for word in &mut self.0[first + 1..last] {
                *word = u64::MAX;
            }
            self.0[last] |= high_mask;
        }
    }

    /// The 64-bit words, bin k in bit k % 64 of word k / 64 (for the store's encoder:
    /// the word count is part of what [`BinSet::fits`] checks, so it is kept as it is).
    pub fn words(&self) -> &[u64] {
        &self.0
    }

    /// The set with exactly these words (the inverse of [`BinSet::words`]).
    pub fn from_words(words: Vec<u64>) -> BinSet {
        BinSet(words)
    }

    /// Number of marked bins.
    pub fn count(&self) -> usize {
        self.0.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Adds every bin of `other`.
    pub fn union(&mut self, other: &BinSet) {
        if self.0.len() < other.0.len() {
            self.0.resize(other.0.len(), 0);
        }
        for (a, b) in self.0.iter_mut().zip(&other.0) {
            *a |= b;
        }
    }

    /// Heap bytes held.
    pub fn heap_bytes(&self) -> usize {
        self.0.capacity() * 8
    }

    /// Whether the set can have been built for `bins` bins: empty, or exactly the words
    /// `bins` bins take (marking allocates exactly that many, and a union of equal sets
    /// keeps it) with no bit at or beyond `bins`. So 360 and 180 bins (6 and 3 words) are
    /// told apart whichever way round, and 330 vs 360 when a bin beyond 329 is marked.
    pub fn fits(&self, bins: usize) -> Result<(), BinMismatch> {
        if self.0.is_empty() {
            return Ok(());
        }
        let words = bins.div_ceil(64);
        let spill = bins % 64;
        let beyond = spill != 0 && self.0.last().is_some_and(|w| w >> spill != 0);
        if self.0.len() != words || beyond {
            return Err(BinMismatch::SweptSize {
                words: self.0.len(),
                bins,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deg(d: f64) -> f64 {
        d.to_radians()
    }

    #[test]
    fn fast_rounding_is_exactly_f64_round() {
        let mut x = -1000.0f64;
        while x < 1000.0 {
            for v in [x, x + 0.5, x - 0.5, f64::from_bits((x + 0.5).to_bits() - 1)] {
                assert_eq!(round_half_away(v), v.round() as i64, "{v}");
            }
            x += 0.123;
        }
        assert_eq!(round_half_away(-0.5), -1);
        assert_eq!(round_half_away(0.49999999999999994), 0);
    }

    /// `mark_span` against the plain stepping it replaced (one bin at a time, the shorter
    /// way, forward on a tie), for every pair of bins at bin counts either side of a word.
    #[test]
    fn a_span_marks_the_bins_stepped_the_shorter_way() {
        fn stepped(from: u16, to: u16, bins: usize) -> Vec<u64> {
            let n = bins as i64;
            let mut d = (to as i64 - from as i64).rem_euclid(n);
            if d > n / 2 {
                d -= n;
            }
            let mut words = vec![0u64; bins.div_ceil(64)];
            let mut k = from as i64;
            for _ in 0..=d.abs() {
                words[k as usize / 64] |= 1 << (k % 64);
                k = (k + d.signum()).rem_euclid(n);
            }
            words
        }
        for bins in [1usize, 2, 3, 7, 63, 64, 65, 72, 128, 129, 360] {
            for from in 0..bins as u16 {
                for to in 0..bins as u16 {
                    let mut set = BinSet::default();
                    set.mark_span(from, to, bins);
                    assert_eq!(
                        set.words(),
                        stepped(from, to, bins),
                        "{from} -> {to} of {bins}"
                    );
                }
            }
        }
    }

    #[test]
    fn rounding_wraps_at_zero_and_360() {
        assert_eq!(bearing_bin(deg(359.6), 360), 0);
        assert_eq!(bearing_bin(deg(-0.2), 360), 0);
        assert_eq!(bearing_bin(deg(0.49), 360), 0);
        assert_eq!(bearing_bin(deg(0.51), 360), 1);
        assert_eq!(bearing_bin(deg(-1.0), 360), 359);
        assert_eq!(bearing_bin(deg(180.0), 360), 180);
        assert_eq!(bearing_bin(deg(-180.0), 360), 180);
        // 5-degree bins: 72 of them.
        assert_eq!(bearing_bin(deg(12.4), 72), 2);
        assert_eq!(bearing_bin(deg(357.6), 72), 0);
    }

    /// `BinEdges::near` and `strictly_inside` against the atan2 they stand in for: random
    /// directions, directions a few ulps either side of every bin edge, axis directions,
    /// from every hint within a few bins, for several bin counts. Where they answer, the
    /// answer must be bearing_bin's; and away from the edges they must answer.
    #[test]
    fn the_bin_found_without_atan2_is_the_bin_atan2_gives() {
        let mut rng = crate::rng::Rng::new(0x853C_49E6_748F_EA9B);
        let mut uniform = move || rng.uniform();
        for bins in [360usize, 720, 72, 7, 3] {
            let edges = BinEdges::new(bins);
            let w = std::f64::consts::TAU / bins as f64;
            let mut directions: Vec<(f64, f64)> = Vec::new();
            for _ in 0..20_000 {
                let a = (uniform() - 0.5) * std::f64::consts::TAU;
                let r = 10f64.powf(uniform() * 6.0 - 3.0);
                directions.push((r * a.cos(), r * a.sin()));
            }
            for k in 0..bins {
                let edge = (k as f64 - 0.5) * w;
                for ulps in [-3i64, -1, 0, 1, 3] {
                    let a = f64::from_bits((edge.to_bits() as i64 + ulps) as u64);
                    directions.push((a.cos() * 7.0, a.sin() * 7.0));
                }
            }
            directions.extend([(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0), (0.0, 0.0)]);
            let (mut answered, mut total) = (0usize, 0usize);
            for (n, &(dx, dy)) in directions.iter().enumerate() {
                let random = n < 20_000;
                let want = bearing_bin(dy.atan2(dx), bins);
                for step in -3i64..=3 {
                    let hint = (want as i64 + step).rem_euclid(bins as i64) as u16;
                    if let Some(got) = edges.near(hint, dx, dy) {
                        assert_eq!(got, want, "bins {bins} hint {hint} direction ({dx}, {dy})");
                        answered += random as usize;
                    }
                    if edges.strictly_inside(hint, dx, dy) {
                        assert_eq!(hint, want, "bins {bins} direction ({dx}, {dy})");
                    }
                    total += random as usize;
                }
            }
            if bins >= 72 {
                // Random directions: all but those within 1e-12 rad of an edge. (With a few
                // wide bins, a hint three bins away can lie on the far side of the circle,
                // where the edges do not say which way to step.)
                assert!(
                    answered * 1000 > total * 999,
                    "bins {bins}: {answered} of {total}"
                );
            }
        }
    }

    #[test]
    fn bearing_points_from_landmark_to_vehicle() {
        assert!((bearing(0.0, 0.0, 10.0, 0.0) - 0.0).abs() < 1e-12);
        assert!((bearing(0.0, 0.0, 0.0, 10.0) - deg(90.0)).abs() < 1e-12);
        assert!((bearing(5.0, 5.0, 5.0, 0.0) - deg(-90.0)).abs() < 1e-12);
    }

    #[test]
    fn the_same_bin_from_two_ranges_keeps_the_larger() {
        let mut b = DetectedBins::default();
        b.record(10, 5.0);
        b.record(10, 12.0);
        b.record(10, 7.0);
        b.record(3, 2.0);
        assert_eq!(b.iter().collect::<Vec<_>>(), vec![(3, 2.0), (10, 12.0)]);
        let w = deg(1.0);
        assert!((b.track_length(w) - 14.0 * w).abs() < 1e-12);
        assert!((b.detection_area(w) - 0.5 * (4.0 + 144.0) * w).abs() < 1e-12);
    }

    #[test]
    fn merge_is_union_with_max() {
        let mut a = DetectedBins::default();
        a.record(1, 1.0);
        a.record(5, 9.0);
        let mut b = DetectedBins::default();
        b.record(5, 10.0);
        b.record(7, 3.0);
        let mut ab = a.clone();
        ab.merge(&b);
        let mut ba = b.clone();
        ba.merge(&a);
        assert_eq!(ab, ba);
        assert_eq!(
            ab.iter().collect::<Vec<_>>(),
            vec![(1, 1.0), (5, 10.0), (7, 3.0)]
        );
    }

    #[test]
    fn arcs_take_the_shorter_way_and_wrap() {
        let mut s = BinSet::default();
        s.mark_arc(deg(350.2), deg(10.4), 360);
        // bins 350..359 and 0..10: 21 bins
        assert_eq!(s.count(), 21);
        assert!(s.contains(355) && s.contains(0) && s.contains(10) && !s.contains(11));
        let mut r = BinSet::default();
        r.mark_arc(deg(10.4), deg(350.2), 360); // the same arc, backwards
        assert_eq!(r, s);
        let mut one = BinSet::default();
        one.mark_arc(deg(42.1), deg(42.3), 360);
        assert_eq!(one.count(), 1);
        let mut half = BinSet::default();
        half.mark_arc(deg(0.0), deg(179.0), 360);
        assert_eq!(half.count(), 180);
    }

    #[test]
    fn spans_and_edges_agree_with_bearing_bins() {
        let edges = BinEdges::new(360);
        let mut state = 11u64;
        for _ in 0..20_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let theta = (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 * std::f64::consts::TAU
                - std::f64::consts::TAU;
            let (dx, dy) = (theta.cos() * 7.0, theta.sin() * 7.0);
            let bin = bearing_bin(dy.atan2(dx), 360);
            if edges.strictly_inside(bin, dx, dy) {
                for other in [bin.wrapping_add(1) % 360, (bin + 359) % 360] {
                    assert!(!edges.strictly_inside(other, dx, dy));
                }
            } else {
                // Only right on an edge may the test decline.
                let units = dy.atan2(dx).to_degrees();
                assert!((units - units.floor() - 0.5).abs() < 1e-9, "{units}");
            }
        }
        let mut a = BinSet::default();
        a.mark_span(355, 3, 360);
        let mut b = BinSet::default();
        b.mark_arc(355f64.to_radians(), 3f64.to_radians(), 360);
        assert_eq!(a, b);
        assert_eq!(a.count(), 9);
        let mut c = BinSet::default();
        c.mark_span(3, 355, 360);
        assert_eq!(c, a);
    }

    #[test]
    fn union_counts_once() {
        let mut a = BinSet::default();
        a.mark(3, 360);
        a.mark(300, 360);
        let mut b = BinSet::default();
        b.mark(3, 360);
        a.union(&b);
        assert_eq!(a.count(), 2);
        assert!(BinSet::default().count() == 0);
    }

    #[test]
    fn sets_of_another_bin_count_do_not_fit() {
        let mut fine = BinSet::default();
        fine.mark_span(350, 5, 360);
        let mut coarse = BinSet::default();
        coarse.mark_span(170, 5, 180);
        assert_eq!(fine.fits(360), Ok(()));
        assert_eq!(coarse.fits(180), Ok(()));
        assert_eq!(BinSet::default().fits(7), Ok(()), "empty fits anything");
        assert_eq!(
            fine.fits(180),
            Err(BinMismatch::SweptSize {
                words: 6,
                bins: 180
            })
        );
        assert!(coarse.fits(360).is_err(), "fewer words than 360 bins take");
        // Same word count, a bit beyond the count: 330 bins take 6 words too.
        assert!(fine.fits(330).is_err());
        let mut low = BinSet::default();
        low.mark(3, 360);
        assert_eq!(low.fits(330), Ok(()), "undetectable, and harmless to count");
        let e = fine.fits(180).unwrap_err().to_string();
        assert!(
            e.contains("6 64-bit words") && e.contains("180 bins"),
            "{e}"
        );

        let mut detected = DetectedBins::default();
        assert_eq!(detected.fits(1), Ok(()));
        detected.record(4, 1.0);
        detected.record(300, 2.0);
        assert_eq!(detected.fits(360), Ok(()));
        assert_eq!(
            detected.fits(72),
            Err(BinMismatch::DetectedOutOfRange { bin: 300, bins: 72 })
        );
    }
}
