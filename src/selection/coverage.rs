//! PLACEHOLDER until the coverage branch merges: the brute-force coverage pass (every trail
//! point against every landmark), same API.

/// The coverage floor's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct CoverageParams {
    /// Kept covering landmarks every trail point needs.
    pub min_landmarks: u32,
    /// Within this distance.
    pub radius_m: f64,
    /// A landmark covers when matched in one of its last this many exposing sessions.
    pub recent_sessions: u32,
}

impl Default for CoverageParams {
    fn default() -> Self {
        CoverageParams {
            min_landmarks: 3,
            radius_m: 30.0,
            recent_sessions: 3,
        }
    }
}

/// Trail points.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrailCells {
    points: Vec<[f64; 2]>,
}

impl TrailCells {
    /// Adds a trail.
    pub fn add(&mut self, trail: &[[f64; 2]]) {
        self.points.extend(
            trail
                .iter()
                .filter(|p| p[0].is_finite() && p[1].is_finite()),
        );
    }
    /// Points held.
    pub fn len(&self) -> usize {
        self.points.len()
    }
    /// Whether none.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

/// What the pass did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CoverageReport {
    /// Re-admitted landmarks.
    pub readmitted: Vec<usize>,
    /// Points checked.
    pub points_checked: usize,
    /// Points short before.
    pub points_short_before: usize,
    /// Points short after.
    pub points_short_after: usize,
}

/// Brute force.
pub fn coverage_pass(
    positions: &[[f64; 2]],
    kept: &[bool],
    candidate: &[bool],
    can_cover: &[bool],
    ranking: &[usize],
    trail: &TrailCells,
    params: &CoverageParams,
) -> CoverageReport {
    let mut kept = kept.to_vec();
    let r2 = params.radius_m * params.radius_m;
    let near = |i: usize, p: [f64; 2]| {
        let d = [positions[i][0] - p[0], positions[i][1] - p[1]];
        d[0] * d[0] + d[1] * d[1] <= r2
    };
    let mut report = CoverageReport {
        points_checked: trail.points.len(),
        ..Default::default()
    };
    for &p in &trail.points {
        let mut have = (0..positions.len())
            .filter(|&i| kept[i] && can_cover[i] && near(i, p))
            .count() as u32;
        if have >= params.min_landmarks {
            continue;
        }
        report.points_short_before += 1;
        for &i in ranking {
            if have >= params.min_landmarks {
                break;
            }
            if !kept[i] && candidate[i] && can_cover[i] && near(i, p) {
                kept[i] = true;
                report.readmitted.push(i);
                have += 1;
            }
        }
        if have < params.min_landmarks {
            report.points_short_after += 1;
        }
    }
    report
}
