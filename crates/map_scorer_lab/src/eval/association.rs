//! Data association for the evaluation's filter: which landmark of the map under evaluation,
//! if any, each detection of a scan comes from, decided from the filter's own predicted
//! estimate. With the localiser's recorded matches a stale landmark costs the evaluation
//! nothing; associating here lets a pruned map be judged by the wrong associations it avoids
//! (a removed pole next to a new sign) as well as by its covariance.
//!
//! A pair (detection i, landmark j) is admissible when the classes agree
//! (`LandmarkClass::Unknown` agrees with any class) and the squared Mahalanobis distance of
//! the innovation, d^2 = y^T S^-1 y with S = H P H^T + R from the predicted state, is within
//! the chi-square gate (Thrun et al., Table 3.3 and Section 7.5; [`super::ekf::Predicted`]
//! holds the maths, shared with the update). Each landmark takes at most one detection and
//! each detection at most one landmark per scan.
//!
//! Among such assignments we take the one minimising the sum of d^2 over the pairs taken
//! plus the gate for every detection left unassociated: leaving a detection out costs as
//! much as the worst admissible pair, so the assignment never prefers a pair outside the
//! gate, and the cost is the negative log-likelihood of independent Gaussian innovations
//! with a constant clutter density. Why this and not the alternatives:
//! - greedy nearest neighbour by d^2 depends on the order it meets ties and makes the wrong
//!   choice on crossing pairs (two detections between two landmarks: the closest pair taken
//!   first can leave the other detection with nothing; see the tests);
//! - JCBB (joint compatibility branch and bound, Neira and Tardos 2001) also scores the
//!   pairs' correlation through the shared pose error, but its search is exponential in the
//!   number of detections; with ~100 detections a scan and a sweep of thousands of filter
//!   runs that is not affordable;
//! - the Hungarian algorithm (Kuhn-Munkres, O(n^2 m)) is exact for the independent-pairs
//!   cost and polynomial. It runs per connected component of the gated bipartite graph,
//!   which with a healthy filter holds one to a few detections, so a scan costs little more
//!   than computing its gated pairs.
//!
//! A component larger than [`MAX_EXACT`] detections or landmarks (only a lost filter, its
//! gates spanning many landmarks, makes one) falls back to greedy by d^2, O(E log E), so a
//! scan's cost stays bounded; such a drive has failed by its covariance anyway.
//!
//! Ties are deterministic: landmarks are columns in index order and detections rows in
//! index order, and the algorithm keeps the first of equal choices. A detection equidistant
//! from two landmarks goes to the lower landmark index; two detections equidistant from one
//! landmark, the lower detection index takes it.
//!
//! Candidates are the kept landmarks in a grid ([`Candidates`], built once per filter run);
//! a scan visits only those within reach of the predicted pose (the exact bound is in
//! [`associate`]), so a 2,000-landmark map costs what the landmarks near the car cost.

use super::ekf::{Ekf, Predicted};
use crate::core::events::LandmarkClass;
use crate::core::spatial::GridIndex;

/// One raw detection of a scan, in the vehicle frame (the sensor at the vehicle's origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// What the detector says it is (`Unknown` agrees with any landmark class).
    pub class: LandmarkClass,
    /// Metres.
    pub range: f64,
    /// Radians from the heading, counter-clockwise.
    pub bearing: f64,
}

impl Detection {
    /// A detection at (x, y) in the vehicle frame (x forward, y left), as
    /// `/perception/detections` gives its position: range = |(x, y)|, bearing = atan2(y, x).
    pub fn from_point(class: LandmarkClass, x: f64, y: f64) -> Detection {
        Detection {
            class,
            range: x.hypot(y),
            bearing: y.atan2(x),
        }
    }

    /// Whether range and bearing are finite numbers; the association drops (and counts) the
    /// others.
    pub fn is_finite(&self) -> bool {
        self.range.is_finite() && self.bearing.is_finite()
    }
}

/// Whether a detection of class `detected` may come from a landmark of class `mapped`.
pub fn classes_agree(detected: LandmarkClass, mapped: LandmarkClass) -> bool {
    detected == mapped || detected == LandmarkClass::Unknown || mapped == LandmarkClass::Unknown
}

/// Components above this many detections or landmarks are assigned greedily (see the
/// module doc): the Hungarian algorithm's O(n^2 m) is then ~4M steps at most.
pub const MAX_EXACT: usize = 128;

/// Grid cell, metres: about a detector's range (30 m), so a scan visits 3x3 cells.
const CELL_M: f64 = 30.0;

/// The landmarks an association may choose: the kept ones of the map under evaluation.
#[derive(Debug, Clone)]
pub struct Candidates {
    grid: GridIndex,
    /// The map index of each grid point.
    index: Vec<usize>,
    /// The class of each grid point.
    classes: Vec<LandmarkClass>,
}

impl Candidates {
    /// The landmarks at `positions` with `kept[i]` true (a missing flag counts as dropped,
    /// a missing class as unknown); landmarks with a non-finite position are left out.
    pub fn new(positions: &[[f64; 2]], classes: &[LandmarkClass], kept: &[bool]) -> Candidates {
        let index: Vec<usize> = (0..positions.len())
            .filter(|&i| kept.get(i).copied().unwrap_or(false))
            .filter(|&i| positions[i].iter().all(|v| v.is_finite()))
            .collect();
        Candidates {
            grid: GridIndex::build(index.iter().map(|&i| positions[i]).collect(), CELL_M),
            classes: index
                .iter()
                .map(|&i| classes.get(i).copied().unwrap_or_default())
                .collect(),
            index,
        }
    }

    /// How many landmarks may be chosen.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// Whether none may.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }
}

/// What one scan's association gave.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Association {
    /// (detection index, landmark map index), ascending by detection.
    pub pairs: Vec<(usize, usize)>,
    /// Detections left out because their range or bearing is not finite.
    pub non_finite: usize,
}

/// A gated pair: (detection row, landmark column, d^2), rows and columns local to a scan.
type Edge = (usize, usize, f64);

/// Associates `detections` with `candidates` from the filter's predicted state `ekf`, with
/// the chi-square gate `gate_chi2` on d^2 (2 degrees of freedom; the evaluation uses
/// `EkfParams::gate_chi2`, the update's own gate, so a pair chosen here passes the first
/// update of the scan).
///
/// Candidates are the landmarks within r_max of the predicted position, an exact bound, not
/// a tuning: a pair passes the gate only if (z_r - r̂)^2 / S_rr <= d^2 <= gate (a quadratic
/// form bounds each coordinate's squared over its marginal variance), and
/// S_rr = H_r P H_r^T + sigma_r^2 <= lambda_max(P_xy) + sigma_r^2 since H_r is a unit vector
/// in the position block; so r̂ <= max z_r + sqrt(gate (lambda_max(P_xy) + sigma_r^2)).
pub fn associate(
    ekf: &Ekf,
    detections: &[Detection],
    candidates: &Candidates,
    gate_chi2: f64,
) -> Association {
    let rows: Vec<usize> = (0..detections.len())
        .filter(|&i| detections[i].is_finite())
        .collect();
    let non_finite = detections.len() - rows.len();
    let none = Association {
        pairs: Vec::new(),
        non_finite,
    };
    let far = rows
        .iter()
        .map(|&i| detections[i].range)
        .fold(f64::NAN, f64::max);
    if rows.is_empty()
        || candidates.is_empty()
        || !ekf.is_finite()
        || gate_chi2.is_nan()
        || gate_chi2 < 0.0
    {
        return none;
    }
    let reach = (gate_chi2 * (ekf.position_sigma().powi(2) + ekf.params().range_sd.powi(2))).sqrt();
    let r_max = far + reach;
    if !r_max.is_finite() {
        return none;
    }
    // The landmarks within reach, in map index order (the columns).
    let mut near: Vec<u32> = Vec::new();
    candidates
        .grid
        .within(ekf.x[0], ekf.x[1], r_max, |k, _| near.push(k));
    near.sort_by_key(|&k| candidates.index[k as usize]);
    let columns: Vec<(usize, LandmarkClass, Predicted)> = near
        .into_iter()
        .filter_map(|k| {
            let predicted = ekf.predicted(candidates.grid.point(k))?;
            Some((
                candidates.index[k as usize],
                candidates.classes[k as usize],
                predicted,
            ))
        })
        .collect();
    let edges = gated_pairs(&rows, detections, &columns, gate_chi2);
    let mut pairs: Vec<(usize, usize)> = assign(&edges, rows.len(), columns.len(), gate_chi2)
        .into_iter()
        .map(|(r, c)| (rows[r], columns[c].0))
        .collect();
    pairs.sort_unstable();
    Association { pairs, non_finite }
}

/// Every admissible (row, column, d^2): classes agree and d^2 <= gate.
///
/// The range coordinate alone bounds d^2 from below (see [`associate`]): a pair needs
/// |z_r - r̂| <= sqrt(gate S_rr), so each detection visits only the columns whose predicted
/// range lies within the widest such window, found by binary search in range order (a few
/// of the ~100 in reach), before the bearing's wrap and the quadratic form.
fn gated_pairs(
    rows: &[usize],
    detections: &[Detection],
    columns: &[(usize, LandmarkClass, Predicted)],
    gate_chi2: f64,
) -> Vec<Edge> {
    let window = columns
        .iter()
        .map(|(_, _, p)| (gate_chi2 * p.s[(0, 0)]).sqrt())
        .fold(0.0, f64::max);
    let mut by_range: Vec<usize> = (0..columns.len()).collect();
    by_range.sort_by(|&a, &b| columns[a].2.range.total_cmp(&columns[b].2.range));
    let mut edges = Vec::new();
    for (r, &i) in rows.iter().enumerate() {
        let d = &detections[i];
        let first = by_range.partition_point(|&c| columns[c].2.range < d.range - window);
        for &c in &by_range[first..] {
            let (_, class, predicted) = &columns[c];
            if predicted.range > d.range + window {
                break;
            }
            let dr = d.range - predicted.range;
            if !classes_agree(d.class, *class) || dr * dr > gate_chi2 * predicted.s[(0, 0)] {
                continue;
            }
            let d2 = predicted.mahalanobis2(&predicted.innovation(d.range, d.bearing));
            if d2 <= gate_chi2 {
                edges.push((r, c, d2));
            }
        }
    }
    edges
}

/// The assignment of rows to columns minimising the sum of the pairs' d^2 plus `gate` per
/// unassigned row, over the admissible `edges`, solved per connected component: exactly
/// (Hungarian) up to [`MAX_EXACT`] rows and columns, greedily above.
pub fn assign(edges: &[Edge], n_rows: usize, n_cols: usize, gate: f64) -> Vec<(usize, usize)> {
    // Union-find over rows (0..n_rows) and columns (n_rows..).
    let mut parent: Vec<usize> = (0..n_rows + n_cols).collect();
    fn root(parent: &mut [usize], mut a: usize) -> usize {
        while parent[a] != a {
            parent[a] = parent[parent[a]];
            a = parent[a];
        }
        a
    }
    for &(r, c, _) in edges {
        let (a, b) = (root(&mut parent, r), root(&mut parent, n_rows + c));
        if a != b {
            parent[a.max(b)] = a.min(b);
        }
    }
    // Components keyed by their root, in order of their first edge (edges come by row).
    let mut components: Vec<(usize, Vec<Edge>)> = Vec::new();
    let mut slot: Vec<usize> = vec![usize::MAX; n_rows + n_cols];
    for &e in edges {
        let k = root(&mut parent, e.0);
        if slot[k] == usize::MAX {
            slot[k] = components.len();
            components.push((k, Vec::new()));
        }
        components[slot[k]].1.push(e);
    }
    let mut out = Vec::new();
    for (_, component) in components {
        out.extend(assign_component(&component, gate));
    }
    out
}

/// One connected component: local rows and columns in index order, then the exact or the
/// bounded assignment.
fn assign_component(edges: &[Edge], gate: f64) -> Vec<(usize, usize)> {
    if let [(r, c, _)] = edges {
        return vec![(*r, *c)];
    }
    let mut rows: Vec<usize> = edges.iter().map(|e| e.0).collect();
    let mut cols: Vec<usize> = edges.iter().map(|e| e.1).collect();
    rows.sort_unstable();
    rows.dedup();
    cols.sort_unstable();
    cols.dedup();
    if rows.len() > MAX_EXACT || cols.len() > MAX_EXACT {
        return greedy(edges);
    }
    let local = |all: &[usize], v: usize| all.binary_search(&v).expect("in the component");
    // Cost matrix: the component's columns, then one "unassigned" column per row at the
    // gate; a pair outside the gate is never admissible.
    let (n, m) = (rows.len(), cols.len() + rows.len());
    let mut cost = vec![f64::INFINITY; n * m];
    for row in cost.chunks_mut(m) {
        row[cols.len()..].fill(gate);
    }
    for &(r, c, d2) in edges {
        cost[local(&rows, r) * m + local(&cols, c)] = d2;
    }
    hungarian(&cost, n, m)
        .into_iter()
        .enumerate()
        .filter(|&(_, j)| j < cols.len())
        .map(|(i, j)| (rows[i], cols[j]))
        .collect()
}

/// Greedy by d^2 (then column, then row): the bounded fallback for a huge component, and
/// the comparison the tests make. O(E log E).
pub fn greedy(edges: &[Edge]) -> Vec<(usize, usize)> {
    let mut sorted = edges.to_vec();
    sorted.sort_by(|a, b| a.2.total_cmp(&b.2).then(a.1.cmp(&b.1)).then(a.0.cmp(&b.0)));
    let mut taken_rows = std::collections::HashSet::new();
    let mut taken_cols = std::collections::HashSet::new();
    let mut out = Vec::new();
    for (r, c, _) in sorted {
        if !taken_rows.contains(&r) && !taken_cols.contains(&c) {
            taken_rows.insert(r);
            taken_cols.insert(c);
            out.push((r, c));
        }
    }
    out
}

/// The Hungarian algorithm (Kuhn-Munkres, in the O(n^2 m) shortest augmenting path form
/// with dual potentials; Burkard, Dell'Amico and Martello, "Assignment Problems", chapter
/// 4): the minimum-cost assignment of each of `n` rows to a distinct one of `m >= n`
/// columns of the row-major `cost` (infinite: not allowed; every row must have a finite
/// column free, which the "unassigned" columns guarantee). Returns each row's column.
///
/// Strict comparisons keep the first of equal choices, so ties go to lower columns and to
/// the rows assigned first.
fn hungarian(cost: &[f64], n: usize, m: usize) -> Vec<usize> {
    // 1-based: row 0 and column 0 are the algorithm's sentinels.
    let mut u = vec![0.0f64; n + 1];
    let mut v = vec![0.0f64; m + 1];
    let mut owner = vec![0usize; m + 1]; // column -> row (0: free)
    let mut way = vec![0usize; m + 1];
    for i in 1..=n {
        owner[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            used[j0] = true;
            let i0 = owner[j0];
            let (mut delta, mut j1) = (f64::INFINITY, 0);
            for j in 1..=m {
                if used[j] {
                    continue;
                }
                // The reduced cost c_ij - u_i - v_j.
                let reduced = cost[(i0 - 1) * m + (j - 1)] - u[i0] - v[j];
                if reduced < minv[j] {
                    minv[j] = reduced;
                    way[j] = j0;
                }
                if minv[j] < delta {
                    delta = minv[j];
                    j1 = j;
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[owner[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if owner[j0] == 0 {
                break;
            }
        }
        // Flip the augmenting path.
        while j0 != 0 {
            let j1 = way[j0];
            owner[j0] = owner[j1];
            j0 = j1;
        }
    }
    let mut column = vec![0usize; n];
    for j in 1..=m {
        if owner[j] != 0 {
            column[owner[j] - 1] = j - 1;
        }
    }
    column
}

/// What the associations of a drive came to, against the ground truth where a scan has it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct AssociationCounts {
    /// Associations chosen (from the predicted state; the update's gate may still refuse
    /// one once earlier updates of the scan moved the state).
    pub associations: u64,
    /// Associations in scans with ground truth.
    pub judged: u64,
    /// Judged associations whose landmark is not the detection's true source (clutter and
    /// objects not in the map included).
    pub wrong: u64,
    /// Finite detections, in scans with ground truth, whose true source is a kept landmark.
    pub sourced: u64,
    /// Of those, the ones associated with no landmark at all.
    pub missed: u64,
    /// Detections dropped because their range or bearing is not finite.
    pub non_finite: u64,
}

impl AssociationCounts {
    /// Adds one scan: its detections, their association, and per detection its true source
    /// as a map index (None: clutter or not in the map) when the scan has ground truth.
    /// `sources` of another length than `detections` counts as no ground truth.
    pub fn add_scan(
        &mut self,
        detections: &[Detection],
        association: &Association,
        sources: Option<&[Option<u32>]>,
        kept: &[bool],
    ) {
        self.associations += association.pairs.len() as u64;
        self.non_finite += association.non_finite as u64;
        let Some(sources) = sources.filter(|s| s.len() == detections.len()) else {
            return;
        };
        let source = |d: usize| sources[d].map(|s| s as usize);
        self.judged += association.pairs.len() as u64;
        self.wrong += association
            .pairs
            .iter()
            .filter(|&&(d, l)| source(d) != Some(l))
            .count() as u64;
        let mut associated = vec![false; detections.len()];
        for &(d, _) in &association.pairs {
            associated[d] = true;
        }
        for (d, detection) in detections.iter().enumerate() {
            let kept_source = source(d).is_some_and(|s| kept.get(s).copied().unwrap_or(false));
            if detection.is_finite() && kept_source {
                self.sourced += 1;
                self.missed += !associated[d] as u64;
            }
        }
    }

    /// wrong / judged: NaN without ground truth or without a judged association.
    pub fn wrong_rate(&self) -> f64 {
        ratio(self.wrong, self.judged)
    }

    /// missed / sourced: NaN without ground truth or without a detection of a kept landmark.
    pub fn missed_rate(&self) -> f64 {
        ratio(self.missed, self.sourced)
    }
}

fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 {
        f64::NAN
    } else {
        a as f64 / b as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::ekf::EkfParams;
    use LandmarkClass::{Corner, Pole, Unknown};

    const GATE: f64 = 13.8;

    /// A filter at the origin heading east with the initial uncertainty: at 10 m the gate
    /// is about +-0.4 m in range and +-0.05 rad (0.5 m) in bearing.
    fn ekf() -> Ekf {
        Ekf::new([0.0, 0.0, 0.0], EkfParams::default())
    }

    fn at(class: LandmarkClass, x: f64, y: f64) -> Detection {
        Detection::from_point(class, x, y)
    }

    fn run(
        positions: &[[f64; 2]],
        classes: &[LandmarkClass],
        kept: &[bool],
        d: &[Detection],
    ) -> Association {
        associate(&ekf(), d, &Candidates::new(positions, classes, kept), GATE)
    }

    fn poles(n: usize) -> Vec<LandmarkClass> {
        vec![Pole; n]
    }

    #[test]
    fn a_detection_equidistant_from_two_landmarks_takes_the_lower_index() {
        // Expected: one association, to landmark 0, whichever of the two mirror-image
        // positions landmark 0 has (the tie goes to the lower index, not to geometry).
        let a = [10.0, 0.2];
        let b = [10.0, -0.2];
        let d = [at(Pole, 10.0, 0.0)];
        // The two d^2 really are equal.
        let e = ekf();
        let (pa, pb) = (e.predicted(a).unwrap(), e.predicted(b).unwrap());
        let (d2a, d2b) = (
            pa.mahalanobis2(&pa.innovation(d[0].range, d[0].bearing)),
            pb.mahalanobis2(&pb.innovation(d[0].range, d[0].bearing)),
        );
        assert_eq!(d2a, d2b);
        assert!(d2a < GATE, "{d2a}");
        assert_eq!(
            run(&[a, b], &poles(2), &[true, true], &d).pairs,
            vec![(0, 0)]
        );
        assert_eq!(
            run(&[b, a], &poles(2), &[true, true], &d).pairs,
            vec![(0, 0)]
        );
    }

    #[test]
    fn at_most_one_detection_per_landmark() {
        // Expected: three detections around one landmark, all inside its gate: exactly one
        // association, the nearest (detection 1, 0.05 m off); the others go unassociated.
        let d = [
            at(Pole, 10.2, 0.0),
            at(Pole, 10.05, 0.0),
            at(Pole, 9.8, 0.0),
        ];
        assert_eq!(
            run(&[[10.0, 0.0]], &poles(1), &[true], &d).pairs,
            vec![(1, 0)]
        );
        // Two detections equidistant from one landmark: the lower detection index takes it.
        let d = [at(Pole, 10.1, 0.0), at(Pole, 9.9, 0.0)];
        assert_eq!(
            run(&[[10.0, 0.0]], &poles(1), &[true], &d).pairs,
            vec![(0, 0)]
        );
    }

    #[test]
    fn crossing_pairs_are_assigned_globally_where_greedy_fails() {
        // Along the heading, S_rr = 0.05^2 + 0.1^2, so d^2 = 80 dr^2. Landmarks at 10.0 and
        // 10.3 m, detections at 10.2 and 10.6 m:
        //   d^2(D0, L0) = 3.2, d^2(D0, L1) = 0.8, d^2(D1, L1) = 7.2, d^2(D1, L0) = 28.8 > gate.
        // Expected: greedy takes (D0, L1) first and leaves D1 with nothing (cost 0.8 + 13.8);
        // the global assignment takes (D0, L0) and (D1, L1) (cost 3.2 + 7.2 = 10.4).
        let positions = [[10.0, 0.0], [10.3, 0.0]];
        let d = [at(Pole, 10.2, 0.0), at(Pole, 10.6, 0.0)];
        let columns: Vec<(usize, LandmarkClass, Predicted)> = positions
            .iter()
            .enumerate()
            .map(|(i, p)| (i, Pole, ekf().predicted(*p).unwrap()))
            .collect();
        let edges = gated_pairs(&[0, 1], &d, &columns, GATE);
        assert_eq!(edges.len(), 3, "{edges:?}");
        let mut g = greedy(&edges);
        g.sort_unstable();
        assert_eq!(g, vec![(0, 1)]);
        assert_eq!(
            run(&positions, &poles(2), &[true, true], &d).pairs,
            vec![(0, 0), (1, 1)]
        );
    }

    #[test]
    fn clutter_inside_the_gate_is_associated_and_counted_wrong() {
        // Expected: clutter 0.1 m beyond a pole is associated with it (nothing tells them
        // apart); with ground truth saying "clutter" it is one wrong association of one
        // judged; no detection has the pole as its source, so nothing is sourced or missed.
        let positions = [[10.0, 0.0]];
        let d = [at(Pole, 10.1, 0.0)];
        let a = run(&positions, &poles(1), &[true], &d);
        assert_eq!(a.pairs, vec![(0, 0)]);
        let mut counts = AssociationCounts::default();
        counts.add_scan(&d, &a, Some(&[None]), &[true]);
        assert_eq!(
            (counts.associations, counts.judged, counts.wrong),
            (1, 1, 1)
        );
        assert_eq!((counts.sourced, counts.missed), (0, 0));
        assert_eq!(counts.wrong_rate(), 1.0);
        assert!(counts.missed_rate().is_nan());
        // Without ground truth nothing is judged: both rates NaN.
        let mut blind = AssociationCounts::default();
        blind.add_scan(&d, &a, None, &[true]);
        assert_eq!((blind.associations, blind.judged), (1, 0));
        assert!(blind.wrong_rate().is_nan() && blind.missed_rate().is_nan());
    }

    #[test]
    fn clutter_outside_the_gate_is_not_associated() {
        // Expected: 1.5 m beyond the pole (d^2 = 180) and 2 m to its side: no association.
        let d = [at(Pole, 11.5, 0.0), at(Pole, 10.0, 2.0)];
        assert_eq!(run(&[[10.0, 0.0]], &poles(1), &[true], &d).pairs, vec![]);
    }

    #[test]
    fn a_pruned_landmarks_detection_goes_to_a_neighbour_or_nowhere_and_is_not_missed() {
        // Landmark 0 at (10, 0) is pruned; its detection (true source 0) is seen exactly.
        // Expected with a neighbour 0.3 m to its side (bearing 0.03 rad, inside the gate):
        // associated with the neighbour, a wrong association; with no neighbour: nothing.
        // Missed is not counted either way (its source is not kept).
        let d = [at(Pole, 10.0, 0.0)];
        let positions = [[10.0, 0.0], [10.0, 0.3]];
        let kept = [false, true];
        let a = run(&positions, &poles(2), &kept, &d);
        assert_eq!(a.pairs, vec![(0, 1)]);
        let mut counts = AssociationCounts::default();
        counts.add_scan(&d, &a, Some(&[Some(0)]), &kept);
        assert_eq!((counts.wrong, counts.sourced, counts.missed), (1, 0, 0));
        let lone = run(&positions[..1], &poles(1), &[false], &d);
        assert_eq!(lone.pairs, vec![]);
        let mut counts = AssociationCounts::default();
        counts.add_scan(&d, &lone, Some(&[Some(0)]), &[false]);
        assert_eq!((counts.judged, counts.sourced, counts.missed), (0, 0, 0));
        // Kept, it is associated; dropped from the scan's view it would count as missed.
        let mut counts = AssociationCounts::default();
        counts.add_scan(&d, &Association::default(), Some(&[Some(0)]), &[true]);
        assert_eq!((counts.sourced, counts.missed), (1, 1));
        assert_eq!(counts.missed_rate(), 1.0);
    }

    #[test]
    fn classes_must_agree_and_unknown_agrees_with_any() {
        // Expected: a corner detection on a pole is refused; an unknown detection on a pole
        // and a pole detection on an unknown landmark are accepted.
        let positions = [[10.0, 0.0]];
        assert_eq!(
            run(&positions, &[Pole], &[true], &[at(Corner, 10.0, 0.0)]).pairs,
            vec![]
        );
        assert_eq!(
            run(&positions, &[Pole], &[true], &[at(Unknown, 10.0, 0.0)]).pairs,
            vec![(0, 0)]
        );
        assert_eq!(
            run(&positions, &[Unknown], &[true], &[at(Pole, 10.0, 0.0)]).pairs,
            vec![(0, 0)]
        );
        // A class mismatch leaves the landmark to a detection of its class farther off.
        let d = [at(Corner, 10.0, 0.0), at(Pole, 10.2, 0.0)];
        assert_eq!(run(&positions, &[Pole], &[true], &d).pairs, vec![(1, 0)]);
    }

    #[test]
    fn an_empty_map_or_scan_associates_nothing() {
        // Expected: no pairs; an empty map still counts a non-finite detection.
        let d = [at(Pole, 10.0, 0.0), at(Pole, f64::NAN, 0.0)];
        let a = run(&[], &[], &[], &d);
        assert_eq!(
            a,
            Association {
                pairs: vec![],
                non_finite: 1
            }
        );
        // Every landmark pruned is an empty map too.
        assert_eq!(
            run(&[[10.0, 0.0]], &poles(1), &[false], &d[..1]).pairs,
            vec![]
        );
        assert_eq!(
            run(&[[10.0, 0.0]], &poles(1), &[true], &[]),
            Association::default()
        );
    }

    #[test]
    fn a_non_finite_detection_is_dropped_and_counted_and_the_others_associated() {
        // Expected: detections 1 (NaN range) and 2 (infinite bearing) dropped, counted 2;
        // detections 0 and 3 associated with landmarks 0 and 1, by their own indices.
        let positions = [[10.0, 0.0], [0.0, 10.0]];
        let d = [
            at(Pole, 10.0, 0.0),
            Detection {
                class: Pole,
                range: f64::NAN,
                bearing: 0.0,
            },
            Detection {
                class: Pole,
                range: 10.0,
                bearing: f64::INFINITY,
            },
            at(Pole, 0.0, 10.0),
        ];
        let a = run(&positions, &poles(2), &[true, true], &d);
        assert_eq!(
            a,
            Association {
                pairs: vec![(0, 0), (3, 1)],
                non_finite: 2
            }
        );
        let mut counts = AssociationCounts::default();
        counts.add_scan(
            &d,
            &a,
            Some(&[Some(0), Some(0), Some(1), Some(1)]),
            &[true, true],
        );
        // The dropped detections are neither sourced nor missed.
        assert_eq!(
            (
                counts.non_finite,
                counts.sourced,
                counts.missed,
                counts.wrong
            ),
            (2, 2, 0, 0)
        );
    }

    #[test]
    fn far_landmarks_are_not_candidates_and_near_ones_all_are() {
        // Expected: the grid query and the range window find every pair a brute-force gate
        // accepts, on a dense random map (both bounds are exact, not tunings).
        use crate::rng::Rng;
        let mut rng = Rng::new(5);
        let positions: Vec<[f64; 2]> = (0..400)
            .map(|_| [rng.range(-60.0, 60.0), rng.range(-60.0, 60.0)])
            .collect();
        let mut e = Ekf::new([3.0, -2.0, 0.7], EkfParams::default());
        e.predict(5.0, 0.1, 4.0); // a blurrier filter: metres of uncertainty
                                  // Detections of the landmarks within 35 m, 0.5 m off, and random clutter.
        let mut detections: Vec<Detection> = positions
            .iter()
            .filter(|p| (p[0] - e.x[0]).hypot(p[1] - e.x[1]) < 35.0)
            .map(|p| {
                let (dx, dy) = (
                    p[0] - e.x[0] + rng.gauss(0.5),
                    p[1] - e.x[1] + rng.gauss(0.5),
                );
                Detection {
                    class: Pole,
                    range: dx.hypot(dy),
                    bearing: dy.atan2(dx) - e.x[2],
                }
            })
            .collect();
        detections.extend((0..20).map(|_| Detection {
            class: Pole,
            range: rng.range(1.0, 35.0),
            bearing: rng.range(-3.1, 3.1),
        }));
        let kept = vec![true; positions.len()];
        let got = associate(
            &e,
            &detections,
            &Candidates::new(&positions, &poles(400), &kept),
            GATE,
        );
        let columns: Vec<(usize, LandmarkClass, Predicted)> = positions
            .iter()
            .enumerate()
            .filter_map(|(i, p)| Some((i, Pole, e.predicted(*p)?)))
            .collect();
        let rows: Vec<usize> = (0..detections.len()).collect();
        let edges = gated_pairs(&rows, &detections, &columns, GATE);
        // The range window drops no pair: every pair by brute force.
        let mut all = Vec::new();
        for (r, d) in detections.iter().enumerate() {
            for (c, (_, _, p)) in columns.iter().enumerate() {
                let d2 = p.mahalanobis2(&p.innovation(d.range, d.bearing));
                if d2 <= GATE {
                    all.push((r, c, d2));
                }
            }
        }
        let mut windowed = edges.clone();
        windowed.sort_by_key(|e| (e.0, e.1));
        assert_eq!(windowed, all);
        let mut want: Vec<(usize, usize)> = assign(&edges, rows.len(), columns.len(), GATE);
        want.sort_unstable();
        assert!(want.len() > 10, "{}", want.len());
        assert_eq!(got.pairs, want);
    }

    /// The least cost of any assignment by exhaustive search: each row takes a free admissible
    /// column or none (at the gate).
    fn brute_force(cost: &[Vec<Option<f64>>], row: usize, used: &mut Vec<bool>, gate: f64) -> f64 {
        if row == cost.len() {
            return 0.0;
        }
        let mut best = gate + brute_force(cost, row + 1, used, gate);
        for c in 0..used.len() {
            if let (Some(d2), false) = (cost[row][c], used[c]) {
                used[c] = true;
                best = best.min(d2 + brute_force(cost, row + 1, used, gate));
                used[c] = false;
            }
        }
        best
    }

    #[test]
    fn the_assignment_is_optimal_against_exhaustive_search() {
        // Expected: on random gated graphs of up to 5 x 5, the assignment's cost equals the
        // exhaustive minimum, and it is a matching (no row or column twice, only edges).
        use crate::rng::Rng;
        let mut rng = Rng::new(21);
        for _ in 0..500 {
            let (n, m) = (
                1 + (rng.uniform() * 5.0) as usize,
                1 + (rng.uniform() * 5.0) as usize,
            );
            let mut cost = vec![vec![None; m]; n];
            let mut edges = Vec::new();
            for (r, row) in cost.iter_mut().enumerate() {
                for (c, cell) in row.iter_mut().enumerate() {
                    if rng.chance(0.5) {
                        let d2 = (rng.uniform() * GATE * 8.0).round() / 8.0; // ties happen
                        *cell = Some(d2);
                        edges.push((r, c, d2));
                    }
                }
            }
            let pairs = assign(&edges, n, m, GATE);
            let mut rows: Vec<usize> = pairs.iter().map(|p| p.0).collect();
            let mut cols: Vec<usize> = pairs.iter().map(|p| p.1).collect();
            rows.sort_unstable();
            rows.dedup();
            cols.sort_unstable();
            cols.dedup();
            assert_eq!((rows.len(), cols.len()), (pairs.len(), pairs.len()));
            let got: f64 = pairs.iter().map(|&(r, c)| cost[r][c].unwrap()).sum::<f64>()
                + GATE * (n - pairs.len()) as f64;
            let want = brute_force(&cost, 0, &mut vec![false; m], GATE);
            assert!((got - want).abs() < 1e-9, "{got} vs {want}: {edges:?}");
        }
    }

    #[test]
    fn a_huge_component_is_assigned_greedily_and_still_a_matching() {
        // Expected: every detection inside every landmark's gate (one component of
        // MAX_EXACT + 1 rows): greedy is used, each row and column at most once.
        let n = MAX_EXACT + 1;
        let edges: Vec<Edge> = (0..n)
            .flat_map(|r| (0..n).map(move |c| (r, c, ((r * 7 + c * 3) % 11) as f64)))
            .collect();
        let pairs = assign(&edges, n, n, GATE);
        assert_eq!(pairs.len(), n);
        let mut cols: Vec<usize> = pairs.iter().map(|p| p.1).collect();
        cols.sort_unstable();
        cols.dedup();
        assert_eq!(cols.len(), n);
    }
}
