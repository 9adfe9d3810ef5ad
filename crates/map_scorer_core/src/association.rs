//! Data association: which landmark of a map, if any, each detection of a scan comes from,
//! decided from a belief about the sensor's pose (its mean and covariance) and the
//! detector's noise. One unit for every caller: the evaluation's filter associates from its
//! own predicted state ([`PoseBelief`] of the EKF), and with `association_source:
//! detections` the core associates each scan's raw detections with the localiser's map in
//! force from the pose at the scan's stamp. With the localiser's recorded matches a stale
//! landmark costs the evaluation nothing; associating here lets a pruned map be judged by
//! the wrong associations it avoids (a removed pole next to a new sign) as well as by its
//! covariance.
//!
//! A pair (detection i, landmark j) is admissible when the classes agree
//! (`LandmarkClass::Unknown` agrees with any class) and the squared Mahalanobis distance of
//! the innovation, d^2 = y^T S^-1 y with S = H P H^T + R from the belief, is within the
//! chi-square gate (Thrun et al., Table 3.3 and Section 7.5; [`PoseBelief::predicted`]
//! holds the maths, which the evaluation's EKF update shares). Each landmark takes at most
//! one detection and each detection at most one landmark per scan.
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
//! Candidates are the landmarks that may be chosen, in a grid ([`Candidates`], built once
//! per map); a scan visits only those within reach of the belief's position (the exact
//! bound is in [`associate`]), so a 2,000-landmark map costs what the landmarks near the
//! sensor cost.

use crate::core::events::LandmarkClass;
use crate::core::spatial::GridIndex;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector2, Vector3};

/// What an association knows of where the sensor is: the mean and covariance of its planar
/// pose (x, y, yaw) in the map frame, and the detector's noise in range and bearing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseBelief {
    /// (x, y, yaw): metres, metres, radians.
    pub pose: Vector3<f64>,
    /// The covariance of `pose`.
    pub covariance: Matrix3<f64>,
    /// Range noise of a detection, metres (detector plus mapping error).
    pub range_sd: f64,
    /// Bearing noise of a detection, radians.
    pub bearing_sd: f64,
}

/// A landmark's predicted observation from a belief: h(x), H = dh/dx and the innovation
/// covariance S = H P H^T + R (Thrun et al., Table 3.3; Table 7.2 for the range-bearing
/// model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Predicted {
    /// Predicted range, metres.
    pub range: f64,
    /// Predicted bearing from the heading, radians (not wrapped: innovations wrap).
    pub bearing: f64,
    /// The measurement Jacobian.
    pub h: Matrix2x3<f64>,
    /// The innovation covariance S = H P H^T + R.
    pub s: Matrix2<f64>,
    /// S^-1.
    pub s_inv: Matrix2<f64>,
}

impl Predicted {
    /// The innovation y = z - h(x) of an observation (range, bearing), the bearing wrapped.
    pub fn innovation(&self, range: f64, bearing: f64) -> Vector2<f64> {
        Vector2::new(range - self.range, wrap_angle(bearing - self.bearing))
    }

    /// The squared Mahalanobis distance d^2 = y^T S^-1 y of an innovation.
    pub fn mahalanobis2(&self, innovation: &Vector2<f64>) -> f64 {
        innovation.dot(&(self.s_inv * innovation))
    }
}

/// An angle in [-pi, pi).
pub fn wrap_angle(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

impl PoseBelief {
    /// The measurement noise R = diag(sigma_r^2, sigma_b^2).
    pub fn measurement_noise(&self) -> Matrix2<f64> {
        Matrix2::from_diagonal(&Vector2::new(
            self.range_sd.powi(2),
            self.bearing_sd.powi(2),
        ))
    }

    /// The predicted observation of the landmark at `landmark`, with its Jacobian and
    /// innovation covariance (what both an update and an association gate need, so the
    /// maths is written once). h(x) = (|l - p|, atan2(l_y - y, l_x - x) - yaw). None when
    /// the landmark sits on the sensor (h is not differentiable there) or S is not
    /// invertible.
    pub fn predicted(&self, landmark: [f64; 2]) -> Option<Predicted> {
        let (dx, dy) = (landmark[0] - self.pose[0], landmark[1] - self.pose[1]);
        let q = dx * dx + dy * dy;
        let r = q.sqrt();
        if r < 1e-6 {
            return None;
        }
        // H = dh/dx.
        #[rustfmt::skip]
        let h = Matrix2x3::new(
            -dx / r, -dy / r, 0.0,
            dy / q, -dx / q, -1.0,
        );
        // S = H P H^T + R
        let s = h * self.covariance * h.transpose() + self.measurement_noise();
        let det = s.determinant();
        if det <= 0.0 || !det.is_finite() {
            return None;
        }
        let s_inv = s.try_inverse()?;
        Some(Predicted {
            range: r,
            bearing: dy.atan2(dx) - self.pose[2],
            h,
            s,
            s_inv,
        })
    }

    /// Whether the mean, the covariance and the noise are all finite numbers.
    pub fn is_finite(&self) -> bool {
        self.pose
            .iter()
            .chain(self.covariance.iter())
            .all(|v| v.is_finite())
            && self.range_sd.is_finite()
            && self.bearing_sd.is_finite()
    }

    /// The semi-major axis of the 1-sigma position ellipse ([`position_sigma`]).
    pub fn position_sigma(&self) -> f64 {
        position_sigma(&self.covariance)
    }

    /// The belief about a sensor mounted at `mount` = (x, y, yaw) in the frame this belief
    /// is of (the vehicle's): the mean composed with the mount, the covariance carried
    /// through the composition's Jacobian J = d(sensor pose)/d(vehicle pose), J P J^T (the
    /// mount itself is taken as exact).
    pub fn through_mount(&self, mount: [f64; 3]) -> PoseBelief {
        let [mx, my, myaw] = mount;
        let (c, s) = (self.pose[2].cos(), self.pose[2].sin());
        let pose = Vector3::new(
            self.pose[0] + c * mx - s * my,
            self.pose[1] + s * mx + c * my,
            wrap_angle(self.pose[2] + myaw),
        );
        #[rustfmt::skip]
        let j = Matrix3::new(
            1.0, 0.0, -s * mx - c * my,
            0.0, 1.0, c * mx - s * my,
            0.0, 0.0, 1.0,
        );
        PoseBelief {
            pose,
            covariance: j * self.covariance * j.transpose(),
            ..*self
        }
    }
}

/// sqrt of the largest eigenvalue of the 2x2 position block of a pose covariance: the
/// semi-major axis of the 1-sigma position ellipse; infinite when the block is not finite
/// (never a small number for a broken filter).
pub fn position_sigma(covariance: &Matrix3<f64>) -> f64 {
    let position = covariance.fixed_view::<2, 2>(0, 0);
    if !position.iter().all(|v| v.is_finite()) {
        return f64::INFINITY;
    }
    // The larger root of the characteristic polynomial of [[a, b], [b, d]] (b the mean of
    // the two off-diagonal entries): (a + d) / 2 + sqrt((a - d)^2 / 4 + b^2).
    let (a, b, d) = (
        position[(0, 0)],
        0.5 * (position[(0, 1)] + position[(1, 0)]),
        position[(1, 1)],
    );
    let mean = 0.5 * (a + d);
    let spread = (0.25 * (a - d).powi(2) + b * b).sqrt();
    (mean + spread).max(0.0).sqrt()
}

/// One raw detection of a scan, in polar coordinates of the frame the belief is of (the
/// sensor's).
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
    /// A detection at (x, y) in the sensor frame (x forward, y left), as
    /// `perception/detections` gives its position: range = |(x, y)|, bearing = atan2(y, x).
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

/// The landmarks an association may choose (the kept ones of a map under evaluation, the
/// landmarks of the localiser's map in force).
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

/// Associates `detections` with `candidates` from `belief` (the evaluation's: the filter's
/// predicted state), with the chi-square gate `gate_chi2` on d^2 (2 degrees of freedom; the
/// evaluation uses its filter's update gate, so a pair chosen there passes the first update
/// of the scan).
///
/// Candidates are the landmarks within r_max of the predicted position, an exact bound, not
/// a tuning: a pair passes the gate only if (z_r - r̂)^2 / S_rr <= d^2 <= gate (a quadratic
/// form bounds each coordinate's squared over its marginal variance), and
/// S_rr = H_r P H_r^T + sigma_r^2 <= lambda_max(P_xy) + sigma_r^2 since H_r is a unit vector
/// in the position block; so r̂ <= max z_r + sqrt(gate (lambda_max(P_xy) + sigma_r^2)).
pub fn associate(
    belief: &PoseBelief,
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
        || !belief.is_finite()
        || gate_chi2.is_nan()
        || gate_chi2 < 0.0
    {
        return none;
    }
    let reach = (gate_chi2 * (belief.position_sigma().powi(2) + belief.range_sd.powi(2))).sqrt();
    let r_max = far + reach;
    if !r_max.is_finite() {
        return none;
    }
    // The landmarks within reach, in map index order (the columns).
    let mut near: Vec<u32> = Vec::new();
    candidates
        .grid
        .within(belief.pose[0], belief.pose[1], r_max, |k, _| near.push(k));
    near.sort_by_key(|&k| candidates.index[k as usize]);
    let columns: Vec<(usize, LandmarkClass, Predicted)> = near
        .into_iter()
        .filter_map(|k| {
            let predicted = belief.predicted(candidates.grid.point(k))?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use LandmarkClass::{Corner, Pole, Unknown};

    const GATE: f64 = 13.8;

    /// A belief at the origin heading east with the evaluation filter's initial uncertainty
    /// (0.05 m, 0.5 degrees) and its detector noise (0.1 m, 0.5 degrees): at 10 m the gate
    /// is about +-0.4 m in range and +-0.05 rad (0.5 m) in bearing.
    fn belief() -> PoseBelief {
        let yaw_sd = 0.5f64.to_radians();
        PoseBelief {
            pose: Vector3::zeros(),
            covariance: Matrix3::from_diagonal(&Vector3::new(
                0.05f64.powi(2),
                0.05f64.powi(2),
                yaw_sd.powi(2),
            )),
            range_sd: 0.1,
            bearing_sd: yaw_sd,
        }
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
        associate(
            &belief(),
            d,
            &Candidates::new(positions, classes, kept),
            GATE,
        )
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
        let e = belief();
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
            .map(|(i, p)| (i, Pole, belief().predicted(*p).unwrap()))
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
    fn clutter_outside_the_gate_is_not_associated() {
        // Expected: 1.5 m beyond the pole (d^2 = 180) and 2 m to its side: no association.
        let d = [at(Pole, 11.5, 0.0), at(Pole, 10.0, 2.0)];
        assert_eq!(run(&[[10.0, 0.0]], &poles(1), &[true], &d).pairs, vec![]);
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
    fn far_landmarks_are_not_candidates_and_near_ones_all_are() {
        // Expected: the grid query and the range window find every pair a brute-force gate
        // accepts, on a dense random map (both bounds are exact, not tunings).
        use crate::rng::Rng;
        let mut rng = Rng::new(5);
        let positions: Vec<[f64; 2]> = (0..400)
            .map(|_| [rng.range(-60.0, 60.0), rng.range(-60.0, 60.0)])
            .collect();
        // A blurrier belief: metres of uncertainty.
        #[rustfmt::skip]
        let e = PoseBelief {
            pose: Vector3::new(3.0, -2.0, 0.7),
            covariance: Matrix3::new(
                4.0, 1.0, 0.05,
                1.0, 2.5, 0.08,
                0.05, 0.08, 0.02,
            ),
            ..belief()
        };
        // Detections of the landmarks within 35 m, 0.5 m off, and random clutter.
        let mut detections: Vec<Detection> = positions
            .iter()
            .filter(|p| (p[0] - e.pose[0]).hypot(p[1] - e.pose[1]) < 35.0)
            .map(|p| {
                let (dx, dy) = (
                    p[0] - e.pose[0] + rng.gauss(0.5),
                    p[1] - e.pose[1] + rng.gauss(0.5),
                );
                Detection {
                    class: Pole,
                    range: dx.hypot(dy),
                    bearing: dy.atan2(dx) - e.pose[2],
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
    #[test]
    fn a_mounted_sensor_is_where_the_mount_puts_it_and_its_position_takes_the_yaw_error() {
        // Expected: a vehicle at (2, 1) heading north (yaw 90 degrees) with a sensor mounted
        // 1.5 m ahead and 0.5 m to the left, yawed -90 degrees: the sensor sits at
        // (2 - 0.5, 1 + 1.5) heading east. With only yaw uncertainty sigma, the sensor's
        // position error is the lever arm (1.5, 0.5) rotated by the yaw error: variance
        // |arm|^2 sigma^2 spread across x and y by the arm's direction.
        let sigma: f64 = 0.1;
        let vehicle = PoseBelief {
            pose: Vector3::new(2.0, 1.0, std::f64::consts::FRAC_PI_2),
            covariance: Matrix3::from_diagonal(&Vector3::new(0.0, 0.0, sigma * sigma)),
            ..belief()
        };
        let sensor = vehicle.through_mount([1.5, 0.5, -std::f64::consts::FRAC_PI_2]);
        assert!(
            (sensor.pose - Vector3::new(1.5, 2.5, 0.0)).norm() < 1e-12,
            "{}",
            sensor.pose
        );
        // The arm in the map frame is (-0.5, 1.5); d(position)/d(yaw) = (-1.5, -0.5).
        let p = sensor.covariance;
        assert!((p[(0, 0)] - 2.25 * sigma * sigma).abs() < 1e-15, "{p}");
        assert!((p[(1, 1)] - 0.25 * sigma * sigma).abs() < 1e-15, "{p}");
        assert!((p[(0, 1)] - 0.75 * sigma * sigma).abs() < 1e-15, "{p}");
        assert_eq!(p[(2, 2)], sigma * sigma);
        // A landmark 10 m ahead of the sensor is predicted at range 10, bearing 0.
        let predicted = sensor.predicted([11.5, 2.5]).unwrap();
        assert!((predicted.range - 10.0).abs() < 1e-12 && predicted.bearing.abs() < 1e-12);
        // No mount is the vehicle's own belief.
        assert_eq!(vehicle.through_mount([0.0, 0.0, 0.0]), vehicle);
    }
}
