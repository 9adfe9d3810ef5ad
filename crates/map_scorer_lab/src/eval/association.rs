//! What the evaluation's associations came to against the simulator's ground truth. The
//! association itself is the core's ([`crate::association`]), the one unit the node's
//! `association_source: detections` runs too; the evaluation gives it its filter's
//! predicted state ([`super::ekf::Ekf::belief`]).

pub use crate::association::{associate, classes_agree, Association, Candidates, Detection};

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
    use crate::core::events::LandmarkClass;
    use crate::eval::ekf::{Ekf, EkfParams};
    use LandmarkClass::Pole;

    const GATE: f64 = 13.8;

    fn at(class: LandmarkClass, x: f64, y: f64) -> Detection {
        Detection::from_point(class, x, y)
    }

    /// Associated from a filter at the origin heading east with the initial uncertainty.
    fn run(
        positions: &[[f64; 2]],
        classes: &[LandmarkClass],
        kept: &[bool],
        d: &[Detection],
    ) -> Association {
        let ekf = Ekf::new([0.0, 0.0, 0.0], EkfParams::default());
        associate(
            &ekf.belief(),
            d,
            &Candidates::new(positions, classes, kept),
            GATE,
        )
    }

    fn poles(n: usize) -> Vec<LandmarkClass> {
        vec![Pole; n]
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
}
