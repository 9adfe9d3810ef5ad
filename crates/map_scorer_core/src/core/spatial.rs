//! A uniform grid over landmark positions, for the radius queries the predictors need
//! (neighbours within 30 m, landmarks near a trail segment) without visiting all pairs.
//! With the cell as large as the query radius, a query visits 3x3 cells: O(N) to build,
//! O(k) per query for k landmarks nearby.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// A multiply-shift hasher for integer keys (landmark ids, grid cells): the std SipHash is
/// built to resist adversaries, which these keys are not, and costs several times more.
#[derive(Default, Clone, Copy)]
pub struct IntHasher(u64);

impl Hasher for IntHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    #[inline]
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
    #[inline]
    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64)
    }
}

/// A HashMap keyed by integers, hashed with [`IntHasher`].
pub type IntMap<K, V> = HashMap<K, V, BuildHasherDefault<IntHasher>>;

/// The points near a small neighbourhood of the vehicle, kept while it stays there: the
/// trail advances 0.25 m per segment and scans come 10 times a second, so one grid query
/// (3x3 cells, about three times the disk's points) serves the dozens of radius tests that
/// follow within [`Neighbourhood::REACH_M`] of its centre, each against a list that is
/// nearly the disk itself.
///
/// Exactness: every point within `radius` of any point of a segment whose ends both lie
/// within the reach of the centre is within `radius + reach` of the centre (triangle
/// inequality, the segment being inside the reach's disk by convexity), and the members
/// are all points within that (plus a micrometre against rounding). Callers apply their own
/// exact test to each member, so they find the same points as a grid query would, in
/// another order; every per-point update is independent of the order.
#[derive(Debug, Clone, Default)]
pub struct Neighbourhood {
    /// (centre, radius, table generation) the members were gathered for.
    key: Option<([f64; 2], f64, u64)>,
    members: Vec<(u32, [f64; 2])>,
}

impl Neighbourhood {
    /// How far the queries may stray from the centre before the members are gathered again.
    pub const REACH_M: f64 = 4.0;

    /// Points that include every point within `radius` of the segment p-q, as (index,
    /// position); None when the segment is longer than the reach (the caller queries the
    /// grid itself). `generation` names the grid's contents: another one gathers again.
    pub fn covering(
        &mut self,
        grid: &GridIndex,
        generation: u64,
        p: [f64; 2],
        q: [f64; 2],
        radius: f64,
    ) -> Option<&[(u32, [f64; 2])]> {
        let reach = Self::REACH_M;
        let near =
            |c: [f64; 2], x: [f64; 2]| super::bins::distance(x[0] - c[0], x[1] - c[1]) <= reach;
        if !(near(p, q) && p[0].is_finite() && p[1].is_finite()) {
            return None;
        }
        let fresh = self
            .key
            .is_some_and(|(c, r, g)| r == radius && g == generation && near(c, p) && near(c, q));
        if !fresh {
            self.members.clear();
            let gather = radius + reach + 1e-6;
            let members = &mut self.members;
            grid.within(p[0], p[1], gather, |i, _| members.push((i, grid.point(i))));
            self.key = Some((p, radius, generation));
        }
        Some(&self.members)
    }
}

/// Landmark indices bucketed by grid cell.
#[derive(Debug, Clone, Default)]
pub struct GridIndex {
    cell: f64,
    cells: IntMap<(i64, i64), Vec<u32>>,
    points: Vec<[f64; 2]>,
}

impl GridIndex {
    /// Builds the grid over `points` (x, y) with square cells of side `cell`.
    pub fn build(points: Vec<[f64; 2]>, cell: f64) -> GridIndex {
        let mut cells: IntMap<(i64, i64), Vec<u32>> = IntMap::default();
        for (i, p) in points.iter().enumerate() {
            if p[0].is_finite() && p[1].is_finite() {
                cells
                    .entry(Self::key(p[0], p[1], cell))
                    .or_default()
                    .push(i as u32);
            }
        }
        GridIndex {
            cell,
            cells,
            points,
        }
    }

    #[inline]
    fn key(x: f64, y: f64, cell: f64) -> (i64, i64) {
        ((x / cell).floor() as i64, (y / cell).floor() as i64)
    }

    /// The position of point `i`.
    pub fn point(&self, i: u32) -> [f64; 2] {
        self.points[i as usize]
    }

    /// Calls `f(i, distance)` for every point within `radius` of (x, y).
    pub fn within(&self, x: f64, y: f64, radius: f64, mut f: impl FnMut(u32, f64)) {
        self.candidates(x - radius, y - radius, x + radius, y + radius, |i| {
            let p = self.points[i as usize];
            let d = super::bins::distance(p[0] - x, p[1] - y);
            if d <= radius {
                f(i, d);
            }
        });
    }

    /// Calls `f(i)` for every point in the cells that overlap the box; callers filter.
    pub fn candidates(&self, x0: f64, y0: f64, x1: f64, y1: f64, mut f: impl FnMut(u32)) {
        if self.cells.is_empty()
            || !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite())
        {
            return;
        }
        let (cx0, cy0) = Self::key(x0, y0, self.cell);
        let (cx1, cy1) = Self::key(x1, y1, self.cell);
        for cx in cx0..=cx1 {
            for cy in cy0..=cy1 {
                if let Some(list) = self.cells.get(&(cx, cy)) {
                    for &i in list {
                        f(i);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radius_queries_match_brute_force() {
        let mut points = Vec::new();
        let mut state = 7u64;
        for _ in 0..500 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let x = (state >> 33) as f64 / (1u64 << 31) as f64 * 300.0 - 150.0;
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let y = (state >> 33) as f64 / (1u64 << 31) as f64 * 300.0 - 150.0;
            points.push([x, y]);
        }
        let grid = GridIndex::build(points.clone(), 30.0);
        for q in [[0.0, 0.0], [-149.0, 149.0], [75.5, -12.25]] {
            let mut got = Vec::new();
            grid.within(q[0], q[1], 30.0, |i, _| got.push(i));
            got.sort();
            let want: Vec<u32> = (0..points.len() as u32)
                .filter(|&i| {
                    let p = points[i as usize];
                    (p[0] - q[0]).hypot(p[1] - q[1]) <= 30.0
                })
                .collect();
            assert_eq!(got, want);
        }
    }
}
