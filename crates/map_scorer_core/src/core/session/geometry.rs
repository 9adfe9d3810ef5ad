//! The radius geometry of the paper's reading (no sensors): whether a landmark is within
//! the trajectory radius of a point, and the part of a trail segment within it, whose
//! bearings are the possible spanned angle.

use super::{SessionLandmark, Timing};
use crate::core::bins::{bearing, bearing_bin};

/// `distance(dx, dy) <= radius` (GridIndex::within's test, so the same landmarks count)
/// without the square root where the squared distance decides it: sqrt is correctly
/// rounded, so a square clear of r^2 by 1e-12 relative gives a distance on the same side
/// of r; only the rest take the root.
pub(super) struct WithinRadius {
    radius: f64,
    surely_in: f64,
    surely_out: f64,
}

impl WithinRadius {
    pub(super) fn new(radius: f64) -> Self {
        let square = radius * radius;
        WithinRadius {
            radius,
            surely_in: square * (1.0 - 1e-12),
            surely_out: square * (1.0 + 1e-12),
        }
    }

    #[inline]
    pub(super) fn test(&self, dx: f64, dy: f64) -> bool {
        let square = dx * dx + dy * dy;
        if square < self.surely_in {
            true
        } else if square > self.surely_out {
            false
        } else {
            square.sqrt() <= self.radius
        }
    }
}

/// One trail segment a -> b, the `index_a`-th trail point to the next.
pub(super) struct Segment {
    pub(super) a: [f64; 2],
    pub(super) b: [f64; 2],
    pub(super) index_a: u32,
    pub(super) index_b: u32,
}

impl Segment {
    /// Marks the bins the segment sweeps for the landmark at `f` if it passes within the
    /// trajectory radius of it (theta s_max_fn), and marks the landmark exposed. The segment
    /// is clipped to the radius disk first, so only the part within reach counts.
    #[inline]
    pub(super) fn sweep(&self, lm: &mut SessionLandmark, f: [f64; 2], t: &Timing) {
        let (a, b, r) = (self.a, self.b, t.radius);
        let d = [b[0] - a[0], b[1] - a[1]];
        let m = [a[0] - f[0], a[1] - f[1]];
        let dd = d[0] * d[0] + d[1] * d[1];
        let md = m[0] * d[0] + m[1] * d[1];
        let mm = m[0] * m[0] + m[1] * m[1];
        let (t0, t1) = if dd == 0.0 {
            if mm > r * r {
                return;
            }
            (0.0, 0.0)
        } else if let Some(inside) = Self::well_inside(mm, b, f, r) {
            // Both ends well inside the disk, the common case: what the roots below give
            // there, without the square root.
            debug_assert_eq!(inside, Self::clip(dd, md, mm, r).unwrap());
            inside
        } else {
            match Self::clip(dd, md, mm, r) {
                Some(range) => range,
                None => return,
            }
        };
        // theta s_max_fn: the arc from the bearing at the segment's entry into the disk to
        // the bearing at its exit; only bins matter, so a point within a few bins of the
        // previous trail point's bin needs no atan2 (BinEdges::near).
        let bin_of = |x: f64, y: f64, hint: Option<u16>| {
            hint.and_then(|k| t.edges.near(k, x - f[0], y - f[1]))
                .unwrap_or_else(|| bearing_bin(bearing(f[0], f[1], x, y), t.bins))
        };
        let from = match lm.swept_to {
            Some((index, bin)) if t0 == 0.0 && index == self.index_a => bin,
            _ => bin_of(a[0] + t0 * d[0], a[1] + t0 * d[1], None),
        };
        let to = if t1 == 0.0 {
            from
        } else {
            bin_of(a[0] + t1 * d[0], a[1] + t1 * d[1], Some(from))
        };
        lm.swept_to = (t1 == 1.0 || dd == 0.0).then_some((self.index_b, to));
        lm.acc.possible.mark_span(from, to, t.bins);
        lm.exposed = true;
    }

    /// The part [t0, t1] of the segment inside the disk of radius r around f, from the roots
    /// of |m + t d|^2 = r^2 (m = a - f); None if it misses the disk.
    #[inline]
    fn clip(dd: f64, md: f64, mm: f64, r: f64) -> Option<(f64, f64)> {
        let disc = md * md - dd * (mm - r * r);
        if disc < 0.0 {
            return None;
        }
        let root = disc.sqrt();
        let t0 = ((-md - root) / dd).max(0.0);
        let t1 = ((-md + root) / dd).min(1.0);
        (t0 <= t1).then_some((t0, t1))
    }

    /// (0, 1) when both ends lie inside the disk by a relative margin of 1e-9 of r^2, where
    /// `clip` provably gives exactly that: with |m|^2 < r^2 the smaller root is negative
    /// (clamped to 0), and the larger exceeds 1 by at least (r^2 - |b - f|^2) / (2 |d| r),
    /// far beyond the rounding of its computation. Checked against `clip` in debug builds.
    #[inline]
    fn well_inside(mm: f64, b: [f64; 2], f: [f64; 2], r: f64) -> Option<(f64, f64)> {
        let limit = r * r * (1.0 - 1e-9);
        let (bx, by) = (b[0] - f[0], b[1] - f[1]);
        (mm < limit && bx * bx + by * by < limit).then_some((0.0, 1.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::bins::distance;

    #[test]
    fn the_radius_test_without_a_root_agrees_with_the_distance() {
        let mut rng = crate::rng::Rng::new(0x9E37_79B9_7F4A_7C15);
        let mut uniform = move || rng.uniform();
        for radius in [30.0, 0.25, 1e-3, 7.3, 1e4] {
            let within = WithinRadius::new(radius);
            for _ in 0..100_000 {
                let a = uniform() * std::f64::consts::TAU;
                // Half of them within a few ulps of the circle.
                let r = if uniform() < 0.5 {
                    radius * (1.0 + (uniform() - 0.5) * 1e-14)
                } else {
                    radius * uniform() * 2.0
                };
                let (dx, dy) = (r * a.cos(), r * a.sin());
                assert_eq!(
                    within.test(dx, dy),
                    distance(dx, dy) <= radius,
                    "radius {radius}: ({dx}, {dy})"
                );
            }
        }
    }
}
