//! The trail's sweep (the paper's possible spanned angle, theta s_max_fn): each trail point
//! marks, around every landmark it could have seen, the bearing bins it was seen from.

use super::geometry::Segment;
use super::{ActiveSession, CommittedPose, Timing};
use crate::core::bins::{bearing, bearing_bin};
use crate::core::landmarks::LandmarkTable;

impl ActiveSession {
    /// Adds the trail point at `to` (after `prev`, the last one) to the possible spanned
    /// angle: the segment between them within the radius, or with sensors the landmarks
    /// inside a footprint at `to`.
    pub(super) fn sweep_to(
        &mut self,
        prev: [f64; 2],
        to: &CommittedPose,
        table: &LandmarkTable,
        t: &Timing,
    ) {
        if t.sensors.is_empty() {
            self.sweep(prev, [to.x, to.y], table, t);
        } else {
            self.sweep_footprints(to, table, t);
        }
    }

    /// theta s_max_fn with sensors: the bins, around each landmark, of the trail points
    /// from which it was inside some sensor's footprint (the vehicle's heading at the
    /// point orients them), joined along the trail where consecutive points both had it
    /// (as a segment within the radius joins its ends). Bearings are of the vehicle's
    /// position, as the detected bins' are. Exposure is the scans' to decide, not the
    /// trail's: a landmark the trail passed with no scan having it in view was not exposed.
    fn sweep_footprints(&mut self, at: &CommittedPose, table: &LandmarkTable, t: &Timing) {
        let index = self.trail.len() as u32;
        self.footprints.clear();
        self.footprints
            .extend(t.sensors.iter().flatten().map(|g| g.at(at.x, at.y, at.yaw)));
        let (landmarks, footprints) = (&mut self.landmarks, &self.footprints);
        let mut sweep = |i: u32, f: [f64; 2]| {
            if !footprints.iter().any(|fp| fp.contains(f)) {
                return;
            }
            let lm = &mut landmarks[i as usize];
            let bin = bearing_bin(bearing(f[0], f[1], at.x, at.y), t.bins);
            let from = match lm.swept_to {
                Some((k, b)) if k + 1 == index => b,
                _ => bin,
            };
            lm.acc.possible.mark_span(from, bin, t.bins);
            lm.swept_to = Some((index, bin));
        };
        // The landmarks within reach, from the neighbourhood of the last few metres (a
        // superset: the footprint test is exact), as the radius sweep gets them.
        let here = [at.x, at.y];
        let grid = table.grid();
        match self
            .trail_near
            .covering(grid, table.generation(), here, here, t.sensor_reach)
        {
            Some(members) => members.iter().for_each(|&(i, f)| sweep(i, f)),
            None => grid.within(at.x, at.y, t.sensor_reach, |i, _| sweep(i, grid.point(i))),
        }
    }

    /// Marks the bins swept by the trail segment a -> b for every landmark it passes within
    /// the trajectory radius of (theta s_max_fn), and marks those landmarks exposed. The
    /// segment is clipped to the radius disk first, so only the part within reach counts.
    fn sweep(&mut self, a: [f64; 2], b: [f64; 2], table: &LandmarkTable, t: &Timing) {
        // a is the last trail point (or the first one, for the single-point sweep), b the next.
        let segment = Segment {
            a,
            b,
            index_a: self.trail.len().saturating_sub(1) as u32,
            index_b: self.trail.len() as u32,
        };
        let landmarks = &mut self.landmarks;
        let grid = table.grid();
        match self
            .trail_near
            .covering(grid, table.generation(), a, b, t.radius)
        {
            Some(members) => {
                for &(i, f) in members {
                    segment.sweep(&mut landmarks[i as usize], f, t);
                }
            }
            None => {
                let r = t.radius;
                let (x0, x1) = (a[0].min(b[0]) - r, a[0].max(b[0]) + r);
                let (y0, y1) = (a[1].min(b[1]) - r, a[1].max(b[1]) + r);
                grid.candidates(x0, y0, x1, y1, |i| {
                    segment.sweep(&mut landmarks[i as usize], grid.point(i), t)
                });
            }
        }
    }
}
