//! Per-landmark predictor accumulators (Berrio et al., Section III-A) and the predictor row
//! computed from them.
//!
//! An accumulator holds what one session (or a merge of many) saw of one landmark. Merging is
//! exactly associative and commutative: counts add as integers, bins are a union with max
//! ranges, swept bins a bitset union, and the driven distance adds in whole micrometres (a
//! float sum would depend on the order of the merge).
//!
//! Merging needs both sides built for the same bin count; the bins do not carry theirs, so
//! [`LandmarkAccumulator::merge_checked`] checks what can be checked and refuses the rest
//! of a mismatched merge instead of adding bins that mean different angles.

use super::bins::{BinMismatch, BinSet, DetectedBins};
use super::events::LandmarkClass;
use super::landmarks::LandmarkInfo;
use super::params::LabelMode;
use serde::{Deserialize, Serialize};

/// What was seen of one landmark.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LandmarkAccumulator {
    /// n_F: number of matches.
    pub detections: u64,
    /// theta_dfn with mR_fn: the bearing bins matched from, with the largest range of each.
    pub detected: DetectedBins,
    /// The bins the trajectory swept within the trajectory radius, detected or not (with
    /// sensors: the bins of the trail points from which it was inside a footprint).
    pub possible: BinSet,
    /// Distance driven while observing (Dymczyk et al.), micrometres.
    pub distance_observed_um: u64,
    /// Sessions that matched the landmark at least once.
    pub sessions_observed: u32,
    /// Sessions whose trajectory came within the trajectory radius (with sensors: with a
    /// scan that had it inside a footprint), or that matched it.
    pub sessions_exposed: u32,
}

impl LandmarkAccumulator {
    /// Adds everything `other` saw. Both must be built for the same bin count: use
    /// [`LandmarkAccumulator::merge_checked`] for anything that did not come from this
    /// process's own core (stored sessions).
    pub fn merge(&mut self, other: &LandmarkAccumulator) {
        self.detections += other.detections;
        self.detected.merge(&other.detected);
        self.possible.union(&other.possible);
        self.distance_observed_um += other.distance_observed_um;
        self.sessions_observed += other.sessions_observed;
        self.sessions_exposed += other.sessions_exposed;
    }

    /// Adds everything `other` saw if its bins fit `bins` bins; on a mismatch nothing is
    /// added and `self` is unchanged.
    pub fn merge_checked(
        &mut self,
        other: &LandmarkAccumulator,
        bins: usize,
    ) -> Result<(), BinMismatch> {
        other.fits(bins)?;
        self.merge(other);
        Ok(())
    }

    /// Whether the bins can have been built for `bins` bins (see [`BinSet::fits`] for what
    /// this can and cannot tell apart).
    pub fn fits(&self, bins: usize) -> Result<(), BinMismatch> {
        self.detected.fits(bins)?;
        self.possible.fits(bins)
    }

    /// Nothing seen at all.
    pub fn is_empty(&self) -> bool {
        *self == LandmarkAccumulator::default()
    }

    /// Bytes held, struct and heap.
    pub fn bytes(&self) -> usize {
        std::mem::size_of::<Self>() + self.detected.heap_bytes() + self.possible.heap_bytes()
    }
}

/// The predictors of one landmark, with its label: one row of the model's table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LandmarkPredictors {
    /// Prior-map id.
    pub id: u64,
    /// Pole, corner or unknown.
    pub class: LandmarkClass,
    /// Map-frame position.
    pub position: [f64; 3],
    /// Whether the latest prior map holds it.
    pub in_latest_map: bool,
    /// n_F.
    pub detections: u64,
    /// theta d_m_fn = sum(theta_dfn), in degrees (marked bins times the bin width).
    pub spanned_angle_deg: f64,
    /// Ml_fn = mR_fn . A_r.
    pub track_length_m: f64,
    /// Ma_fn = 1/2 mR_fn^2 . A_r.
    pub detection_area_m2: f64,
    /// theta s_max_fn: bins swept by the trajectory within the radius, degrees.
    pub possible_spanned_angle_deg: f64,
    /// Cr_n.
    pub concentration_ratio: f64,
    /// Cr_n * n_F, the paper's transformed predictor.
    pub cr_x_detections: f64,
    /// The baseline's score: distance driven while observing, metres.
    pub distance_observed_m: f64,
    /// Sessions that matched it.
    pub sessions_observed: u32,
    /// Sessions that came within the radius.
    pub sessions_exposed: u32,
    /// The label: observed / exposed sessions (or / all sessions); NaN when never exposed.
    pub empirical_probability: f64,
}

impl LandmarkPredictors {
    /// The row for one landmark.
    pub fn compute(
        info: &LandmarkInfo,
        acc: &LandmarkAccumulator,
        concentration_ratio: f64,
        bin_width_deg: f64,
        sessions_total: u32,
        label_mode: LabelMode,
    ) -> Self {
        let width_rad = bin_width_deg.to_radians();
        let empirical_probability = if acc.sessions_exposed == 0 {
            f64::NAN
        } else {
            let denominator = match label_mode {
                LabelMode::Exposed => acc.sessions_exposed,
                LabelMode::All => sessions_total.max(acc.sessions_exposed),
            };
            acc.sessions_observed as f64 / denominator as f64
        };
        LandmarkPredictors {
            id: info.id,
            class: info.class,
            position: info.position,
            in_latest_map: info.in_latest_map,
            detections: acc.detections,
            spanned_angle_deg: acc.detected.len() as f64 * bin_width_deg,
            track_length_m: acc.detected.track_length(width_rad),
            detection_area_m2: acc.detected.detection_area(width_rad),
            possible_spanned_angle_deg: acc.possible.count() as f64 * bin_width_deg,
            concentration_ratio,
            cr_x_detections: concentration_ratio * acc.detections as f64,
            distance_observed_m: acc.distance_observed_um as f64 * 1e-6,
            sessions_observed: acc.sessions_observed,
            sessions_exposed: acc.sessions_exposed,
            empirical_probability,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seen(bins: usize) -> LandmarkAccumulator {
        let mut acc = LandmarkAccumulator {
            detections: 3,
            sessions_observed: 1,
            sessions_exposed: 1,
            ..Default::default()
        };
        acc.detected.record((bins - 1) as u16, 4.0);
        acc.possible.mark_span(0, (bins / 3) as u16, bins);
        acc
    }

    #[test]
    fn a_checked_merge_of_another_bin_count_is_refused_and_changes_nothing() {
        let mut total = seen(360);
        let before = total.clone();
        let e = total.merge_checked(&seen(180), 360).unwrap_err();
        assert!(matches!(e, BinMismatch::SweptSize { words: 3, .. }), "{e}");
        assert_eq!(total, before);
        let e = total.merge_checked(&seen(360), 180).unwrap_err();
        assert!(
            matches!(e, BinMismatch::DetectedOutOfRange { bin: 359, .. }),
            "{e}"
        );
        assert_eq!(total, before);
        total.merge_checked(&seen(360), 360).unwrap();
        assert_eq!(total.detections, 6);
        assert_eq!(total.sessions_observed, 2);
        assert_eq!(total.possible.count(), 121);
    }
}
