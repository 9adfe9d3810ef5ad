//! [`TrailCells`]: the places the coverage floor is checked, from every completed session's
//! decimated trail, de-duplicated on a square grid.
//!
//! A year of daily drives is ~15M raw trail points but covers the same roads again and
//! again: snapped to 1 m cells they are a few hundred thousand cells, bounded by the area
//! driven rather than by the number of sessions. A cell stands for every trail point in it:
//! each lies within [`TrailCells::half_diagonal`] of the cell's centre, which is what lets
//! the coverage pass check one conservative floor per cell (see
//! `selection::coverage`). The set is a function of the trails only, not of the order the
//! sessions were added in, so a restored core holds the same cells as a live one.

/// The default cell side, metres: small against the 30 m coverage radius (the conservative
/// check loses at most c·√2 = 1.41 m of it), large against the 0.25 m trail spacing (four
/// points a cell along a road).
pub const DEFAULT_CELL_M: f64 = 1.0;

/// The de-duplicated trail points of the completed sessions, as grid cells.
///
/// One sorted vector of cell keys: 8 bytes a cell, membership by binary search, iteration
/// in key order (x cell, then y cell). A hash set beside it would double the memory for a
/// faster add, which runs once per session and is not the bottleneck.
#[derive(Debug, Clone, PartialEq)]
pub struct TrailCells {
    cell: f64,
    /// The cell keys, sorted and distinct.
    sorted: Vec<u64>,
    points: u64,
    skipped: u64,
}

impl Default for TrailCells {
    fn default() -> TrailCells {
        TrailCells::new(DEFAULT_CELL_M)
    }
}

/// Cell coordinates are i32 so two fit one u64 key; biased so that the key's unsigned order
/// is (x, y) in signed order.
const BIAS: i64 = 1 << 31;

impl TrailCells {
    /// An empty set of cells of side `cell_m` metres (a side that is not finite and positive
    /// falls back to [`DEFAULT_CELL_M`]).
    pub fn new(cell_m: f64) -> TrailCells {
        let cell = if cell_m.is_finite() && cell_m > 0.0 {
            cell_m
        } else {
            DEFAULT_CELL_M
        };
        TrailCells {
            cell,
            sorted: Vec::new(),
            points: 0,
            skipped: 0,
        }
    }

    /// The cell side, metres.
    pub fn cell_m(&self) -> f64 {
        self.cell
    }

    /// The farthest a point of a cell lies from its centre: c·√2/2.
    pub fn half_diagonal(&self) -> f64 {
        self.cell * std::f64::consts::FRAC_1_SQRT_2
    }

    /// The cell of (x, y), None for a point that is not finite or lies beyond the i32 grid
    /// (±2.1e9 cells: far outside any map frame).
    fn key(&self, p: [f64; 2]) -> Option<u64> {
        let fx = (p[0] / self.cell).floor();
        let fy = (p[1] / self.cell).floor();
        let range = i32::MIN as f64..=i32::MAX as f64;
        if !(range.contains(&fx) && range.contains(&fy)) {
            return None; // NaN and infinity fail `contains` too
        }
        let (ix, iy) = (fx as i64 + BIAS, fy as i64 + BIAS);
        Some(((ix as u64) << 32) | iy as u64)
    }

    fn unpack(key: u64) -> (i64, i64) {
        ((key >> 32) as i64 - BIAS, (key & 0xFFFF_FFFF) as i64 - BIAS)
    }

    /// Adds one session's trail; points that are not finite (or off the grid) are skipped
    /// and counted. Returns the number of new cells.
    pub fn add(&mut self, trail: &[[f64; 2]]) -> usize {
        let mut keys = Vec::with_capacity(trail.len() / 2);
        for &p in trail {
            self.points += 1;
            match self.key(p) {
                // Consecutive points mostly share a cell.
                Some(key) if keys.last() != Some(&key) => keys.push(key),
                Some(_) => {}
                None => self.skipped += 1,
            }
        }
        keys.sort_unstable();
        keys.dedup();
        // Both sorted: find each key galloping on from the last one's place (a session's
        // cells are a sparse, local subset: a few cache lines a key, not a full search).
        let mut from = 0;
        keys.retain(|&k| {
            let at = gallop(&self.sorted, from, k);
            from = at;
            self.sorted.get(at) != Some(&k)
        });
        let added = keys.len();
        if added > 0 {
            // Two sorted runs: the stable sort finds them and merges in linear time.
            self.sorted.extend(keys);
            self.sorted.sort();
        }
        added
    }

    /// The number of cells.
    pub fn len(&self) -> usize {
        self.sorted.len()
    }

    /// No cell at all (no session, or only trails without a finite point).
    pub fn is_empty(&self) -> bool {
        self.sorted.is_empty()
    }

    /// Trail points given to [`TrailCells::add`], skipped ones included.
    pub fn points_added(&self) -> u64 {
        self.points
    }

    /// Trail points skipped: not finite, or off the grid.
    pub fn points_skipped(&self) -> u64 {
        self.skipped
    }

    /// Whether the point's cell is in the set.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        self.key(p)
            .is_some_and(|k| self.sorted.binary_search(&k).is_ok())
    }

    /// The cell centres, by x cell then y cell (the same order whatever order the trails
    /// were added in).
    pub fn centres(&self) -> impl ExactSizeIterator<Item = [f64; 2]> + '_ {
        let c = self.cell;
        self.sorted.iter().map(move |&k| {
            let (ix, iy) = Self::unpack(k);
            [(ix as f64 + 0.5) * c, (iy as f64 + 0.5) * c]
        })
    }

    /// Bytes held, struct and heap.
    pub fn bytes(&self) -> usize {
        std::mem::size_of::<Self>() + self.sorted.capacity() * 8
    }

    /// What the store's snapshot keeps: the cell keys (sorted, distinct), the points added
    /// and the points skipped. The cell side is [`TrailCells::cell_m`].
    pub fn parts(&self) -> (&[u64], u64, u64) {
        (&self.sorted, self.points, self.skipped)
    }

    /// The inverse of [`TrailCells::parts`] for cells of side `cell_m` (which must be finite
    /// and positive); None unless the keys are strictly increasing.
    pub fn from_parts(cell_m: f64, keys: Vec<u64>, points: u64, skipped: u64) -> Option<Self> {
        let valid = cell_m.is_finite() && cell_m > 0.0 && keys.windows(2).all(|w| w[0] < w[1]);
        valid.then_some(TrailCells {
            cell: cell_m,
            sorted: keys,
            points,
            skipped,
        })
    }
}

/// The first index at or after `from` whose key is not below `k` (all before `from` are).
fn gallop(sorted: &[u64], mut from: usize, k: u64) -> usize {
    let mut step = 1;
    let mut to = from;
    while to < sorted.len() && sorted[to] < k {
        from = to + 1;
        to = from + step;
        step *= 2;
    }
    let to = to.min(sorted.len());
    from + sorted[from..to].partition_point(|&x| x < k)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_deduplicate_and_ignore_add_order() {
        let a = [[0.1, 0.1], [0.4, 0.2], [1.2, 0.3], [-0.5, -3.7]];
        let b = [
            [5.5, 5.5],
            [0.3, 0.9],
            [f64::NAN, 1.0],
            [1.0, f64::INFINITY],
        ];
        let mut ab = TrailCells::new(1.0);
        ab.add(&a);
        ab.add(&b);
        let mut ba = TrailCells::new(1.0);
        ba.add(&b);
        ba.add(&a);
        assert_eq!(ab, ba);
        assert_eq!(ab.len(), 4);
        assert_eq!(ab.points_added(), 8);
        assert_eq!(ab.points_skipped(), 2);
        let centres: Vec<[f64; 2]> = ab.centres().collect();
        assert_eq!(
            centres,
            vec![[-0.5, -3.5], [0.5, 0.5], [1.5, 0.5], [5.5, 5.5]]
        );
        for p in a {
            assert!(ab.contains(p));
        }
    }

    #[test]
    fn every_point_lies_within_half_a_diagonal_of_its_cell_centre() {
        let cells = TrailCells::new(2.0);
        for p in [[-1e-12, 3.999_999], [1e6 + 0.3, -2e6 - 1.7], [0.0, 0.0]] {
            let (ix, iy) = TrailCells::unpack(cells.key(p).unwrap());
            let centre = [(ix as f64 + 0.5) * 2.0, (iy as f64 + 0.5) * 2.0];
            let d = (p[0] - centre[0]).hypot(p[1] - centre[1]);
            assert!(d <= cells.half_diagonal() + 1e-9, "{p:?} {centre:?} {d}");
        }
    }

    #[test]
    fn incremental_adds_hold_exactly_the_distinct_cells() {
        let mut rng = crate::rng::Rng::new(4);
        let mut cells = TrailCells::new(0.5);
        let mut want = std::collections::BTreeSet::new();
        for _ in 0..30 {
            let trail: Vec<[f64; 2]> = (0..300)
                .map(|_| [rng.range(-40.0, 40.0), rng.range(-40.0, 40.0)])
                .collect();
            let before = want.len();
            want.extend(trail.iter().map(|&p| cells.key(p).unwrap()));
            assert_eq!(cells.add(&trail), want.len() - before);
        }
        assert!(cells.sorted.iter().eq(want.iter()));
    }

    #[test]
    fn gallop_finds_the_insertion_point() {
        let sorted: Vec<u64> = (0..200).map(|k| k * 3).collect();
        for from in [0, 1, 50, 199, 200] {
            for k in 0..650 {
                let want = sorted.partition_point(|&x| x < k).max(from);
                if sorted[..from].iter().all(|&x| x < k) {
                    assert_eq!(gallop(&sorted, from, k), want, "from {from} k {k}");
                }
            }
        }
    }

    #[test]
    fn parts_round_trip_and_unsorted_keys_are_refused() {
        let mut cells = TrailCells::new(0.5);
        cells.add(&[[1.0, 2.0], [f64::NAN, 0.0], [-3.0, 7.5]]);
        let (keys, points, skipped) = cells.parts();
        let back = TrailCells::from_parts(0.5, keys.to_vec(), points, skipped).unwrap();
        assert_eq!(back, cells);
        assert!(TrailCells::from_parts(0.5, vec![3, 3], 0, 0).is_none());
        assert!(TrailCells::from_parts(f64::NAN, vec![], 0, 0).is_none());
    }

    #[test]
    fn points_off_the_grid_are_skipped() {
        let mut cells = TrailCells::new(1.0);
        assert_eq!(cells.add(&[[3e9, 0.0], [0.0, -3e9], [1.0, 1.0]]), 1);
        assert_eq!(cells.points_skipped(), 2);
        assert_eq!(TrailCells::new(f64::NAN).cell_m(), DEFAULT_CELL_M);
    }
}
