//! The evaluation's localiser: an extended Kalman filter on the planar pose (x, y, yaw),
//! predicted with wheel odometry (forward speed, yaw rate) and updated with range-bearing
//! observations of known landmarks. The paper judges a pruned map by the largest position
//! covariance such a filter reaches while driving with it (Berrio et al., Section IV,
//! "Localisation covariance versus feature drop rate").
//!
//! The maths is written with nalgebra's fixed-size matrices so each line reads as the
//! textbook formula it implements (Thrun, Burgard, Fox, "Probabilistic Robotics", Table 3.3).

use crate::association::{position_sigma, wrap_angle as wrap, PoseBelief, Predicted};
use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector2, Vector3};

/// Noise model of the filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfParams {
    /// Speed noise density, m/sqrt(s): the along-track variance grows by q_v dt per step
    /// (covers white noise and the odometry's scale error over a gap).
    pub speed_noise: f64,
    /// Yaw-rate noise density, rad/sqrt(s) (covers the gyro's bias over a gap).
    pub yaw_rate_noise: f64,
    /// Range noise of an observation, metres (detector plus mapping error).
    pub range_sd: f64,
    /// Bearing noise, radians.
    pub bearing_sd: f64,
    /// Initial standard deviations (x, y in metres, yaw in radians): small, as each drive
    /// starts from a known pose, so that sigma_max measures the drive and not the start.
    pub initial_sd: [f64; 3],
    /// Observations with a squared Mahalanobis innovation above this are rejected
    /// (9.21: the 99 % point of chi-square with 2 degrees of freedom). The same gate bounds
    /// the filter's own association (`--association map`): at the 99.9 % point (13.8) a
    /// filter associating from its own estimate in the simulated world, where parked cars,
    /// new poles and people stand within a few metres of mapped landmarks, lost its way (errors
    /// of 9-40 m) in 3 of the 48 runs of the demo's full and auto maps over the 24 held-out
    /// drives of seeds 1-5 and 7, one of them with the auto map, and seed 1's auto map erred
    /// 1.1 m against the full map's 0.57; at 99 % also in 3, all with the full map (whose
    /// stale landmarks capture new objects), and every auto-map run stayed within 0.51 m.
    pub gate_chi2: f64,
}

impl Default for EkfParams {
    fn default() -> Self {
        EkfParams {
            speed_noise: 0.15,
            yaw_rate_noise: 0.01,
            range_sd: 0.1,
            bearing_sd: 0.5f64.to_radians(),
            initial_sd: [0.05, 0.05, 0.5f64.to_radians()],
            gate_chi2: 9.21,
        }
    }
}

/// The filter state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ekf {
    /// (x, y, yaw).
    pub x: Vector3<f64>,
    /// Covariance.
    pub p: Matrix3<f64>,
    params: EkfParams,
}

impl Ekf {
    /// A filter at `pose` with the initial uncertainty.
    pub fn new(pose: [f64; 3], params: EkfParams) -> Ekf {
        let sd = Vector3::from(params.initial_sd);
        Ekf {
            x: Vector3::from(pose),
            p: Matrix3::from_diagonal(&sd.component_mul(&sd)),
            params,
        }
    }

    /// The measurement noise R = diag(sigma_r^2, sigma_b^2).
    fn measurement_noise(&self) -> Matrix2<f64> {
        Matrix2::from_diagonal(&Vector2::new(
            self.params.range_sd.powi(2),
            self.params.bearing_sd.powi(2),
        ))
    }

    /// Prediction over `dt` seconds with speed `v` and yaw rate `omega`:
    /// x' = x + v dt cos(yaw), y' = y + v dt sin(yaw), yaw' = yaw + omega dt.
    pub fn predict(&mut self, v: f64, omega: f64, dt: f64) {
        if dt <= 0.0 || !v.is_finite() || !omega.is_finite() {
            return;
        }
        let (c, s) = (self.x[2].cos(), self.x[2].sin());
        self.x[0] += v * dt * c;
        self.x[1] += v * dt * s;
        self.x[2] = wrap(self.x[2] + omega * dt);
        // F = d(x')/d(x), G = d(x')/d(v dt, omega dt), both at the prior heading.
        #[rustfmt::skip]
        let f = Matrix3::new(
            1.0, 0.0, -v * dt * s,
            0.0, 1.0, v * dt * c,
            0.0, 0.0, 1.0,
        );
        #[rustfmt::skip]
        let g = Matrix3x2::new(
            c, 0.0,
            s, 0.0,
            0.0, 1.0,
        );
        // Distance and turn noise grow with dt: Q = diag(q_v dt, q_w dt).
        let q = Matrix2::from_diagonal(&Vector2::new(
            self.params.speed_noise.powi(2) * dt,
            self.params.yaw_rate_noise.powi(2) * dt,
        ));
        // P' = F P F^T + G Q G^T
        self.p = f * self.p * f.transpose() + g * q * g.transpose();
    }

    /// What an association knows from the current state: the pose, its covariance and
    /// the filter's observation noise.
    pub fn belief(&self) -> PoseBelief {
        PoseBelief {
            pose: self.x,
            covariance: self.p,
            range_sd: self.params.range_sd,
            bearing_sd: self.params.bearing_sd,
        }
    }

    /// The predicted observation of the landmark at `landmark` from the current state
    /// ([`PoseBelief::predicted`]: the maths an association gate shares).
    pub fn predicted(&self, landmark: [f64; 2]) -> Option<Predicted> {
        self.belief().predicted(landmark)
    }

    /// Update with a landmark at `landmark` observed at `range` and `bearing` (from the
    /// heading, counter-clockwise); see [`Ekf::predicted`] for h(x).
    /// Returns false when the innovation fails the gate (nothing changes).
    pub fn update(&mut self, landmark: [f64; 2], range: f64, bearing: f64) -> bool {
        if !range.is_finite() || !bearing.is_finite() {
            return false;
        }
        let Some(predicted) = self.predicted(landmark) else {
            return false;
        };
        let innovation = predicted.innovation(range, bearing);
        // The squared Mahalanobis distance d^2 = y^T S^-1 y against the chi-square gate.
        if predicted.mahalanobis2(&innovation) > self.params.gate_chi2 {
            return false;
        }
        let Predicted { h, s_inv, .. } = predicted;
        // K = P H^T S^-1
        let k = self.p * h.transpose() * s_inv;
        // x' = x + K y
        self.x += k * innovation;
        self.x[2] = wrap(self.x[2]);
        // Joseph form, P' = (I - K H) P (I - K H)^T + K R K^T, keeps P symmetric positive.
        let a = Matrix3::identity() - k * h;
        let noise = self.measurement_noise();
        self.p = a * self.p * a.transpose() + k * noise * k.transpose();
        true
    }

    /// The noise model the filter runs with.
    pub fn params(&self) -> &EkfParams {
        &self.params
    }

    /// Whether the state and the covariance are all finite numbers (a NaN odometry value or
    /// starting pose poisons the filter for good).
    pub fn is_finite(&self) -> bool {
        self.x.iter().chain(self.p.iter()).all(|v| v.is_finite())
    }

    /// sqrt of the largest eigenvalue of the 2x2 position covariance: the semi-major axis
    /// of the 1-sigma position ellipse; infinite when the covariance is not finite (never a
    /// small number for a broken filter).
    pub fn position_sigma(&self) -> f64 {
        position_sigma(&self.p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix2x3;

    #[test]
    fn covariance_grows_without_updates_and_shrinks_with_them() {
        let mut ekf = Ekf::new([0.0, 0.0, 0.0], EkfParams::default());
        let start = ekf.position_sigma();
        let mut last = start;
        for _ in 0..400 {
            ekf.predict(5.0, 0.0, 0.05);
            let s = ekf.position_sigma();
            assert!(s >= last - 1e-12);
            last = s;
        }
        assert!(last > 3.0 * start, "{last}");
        // The state moved 100 m east.
        assert!((ekf.x[0] - 100.0).abs() < 1e-9);
        let landmarks = [[110.0, 5.0], [105.0, -8.0], [120.0, 0.0]];
        for _ in 0..20 {
            for l in landmarks {
                let (dx, dy) = (l[0] - ekf.x[0], l[1] - ekf.x[1]);
                assert!(ekf.update(l, dx.hypot(dy), dy.atan2(dx) - ekf.x[2]));
            }
        }
        assert!(ekf.position_sigma() < 0.2, "{}", ekf.position_sigma());
    }

    #[test]
    fn a_filter_with_landmarks_stays_consistent() {
        // Drive a straight past poles every 10 m with noisy odometry and observations:
        // the true error stays within 3 sigma nearly always (normalised error squared).
        use crate::rng::Rng;
        let mut rng = Rng::new(11);
        let params = EkfParams::default();
        let truth_start = [0.0, 0.0, 0.0];
        let mut ekf = Ekf::new(truth_start, params);
        let poles: Vec<[f64; 2]> = (0..60)
            .map(|i| [i as f64 * 10.0, if i % 2 == 0 { 6.0 } else { -6.0 }])
            .collect();
        let mut truth = truth_start;
        let (dt, v) = (0.05, 5.0);
        let mut outside = 0;
        let steps = 2000;
        for step in 0..steps {
            truth[0] += v * dt;
            ekf.predict(v + rng.gauss(0.05), rng.gauss(0.01), dt);
            if step % 2 == 0 {
                for p in &poles {
                    let (dx, dy) = (p[0] - truth[0], p[1] - truth[1]);
                    let r = dx.hypot(dy);
                    if r < 30.0 {
                        ekf.update(*p, r + rng.gauss(0.05), dy.atan2(dx) + rng.gauss(0.005));
                    }
                }
            }
            let e = [ekf.x[0] - truth[0], ekf.x[1] - truth[1]];
            let (a, b, d) = (ekf.p[(0, 0)], ekf.p[(0, 1)], ekf.p[(1, 1)]);
            let det = a * d - b * b;
            let nees = (d * e[0] * e[0] - 2.0 * b * e[0] * e[1] + a * e[1] * e[1]) / det;
            if nees > 11.8 {
                outside += 1; // outside the 99.7 % ellipse
            }
            assert!(ekf.position_sigma() < 0.3);
        }
        assert!(outside < steps / 50, "{outside}");
    }

    #[test]
    fn a_broken_covariance_is_infinitely_uncertain() {
        let mut ekf = Ekf::new([0.0, 0.0, 0.0], EkfParams::default());
        assert!(ekf.is_finite());
        ekf.p[(0, 0)] = f64::NAN;
        assert!(!ekf.is_finite());
        assert_eq!(ekf.position_sigma(), f64::INFINITY);
    }

    /// `Ekf::update` as it was before the predicted observation became its own function
    /// (shared with the evaluation's own data association), verbatim: the refactor must not
    /// move a bit.
    fn update_as_before_map_association(
        ekf: &mut Ekf,
        landmark: [f64; 2],
        range: f64,
        bearing: f64,
    ) -> bool {
        let (dx, dy) = (landmark[0] - ekf.x[0], landmark[1] - ekf.x[1]);
        let q = dx * dx + dy * dy;
        let r = q.sqrt();
        if r < 1e-6 || !range.is_finite() || !bearing.is_finite() {
            return false;
        }
        let innovation = Vector2::new(range - r, wrap(bearing - (dy.atan2(dx) - ekf.x[2])));
        #[rustfmt::skip]
        let h = Matrix2x3::new(
            -dx / r, -dy / r, 0.0,
            dy / q, -dx / q, -1.0,
        );
        let noise = ekf.measurement_noise();
        let s = h * ekf.p * h.transpose() + noise;
        let det = s.determinant();
        if det <= 0.0 || !det.is_finite() {
            return false;
        }
        let Some(s_inv) = s.try_inverse() else {
            return false;
        };
        if innovation.dot(&(s_inv * innovation)) > ekf.params.gate_chi2 {
            return false;
        }
        let k = ekf.p * h.transpose() * s_inv;
        ekf.x += k * innovation;
        ekf.x[2] = wrap(ekf.x[2]);
        let a = Matrix3::identity() - k * h;
        ekf.p = a * ekf.p * a.transpose() + k * noise * k.transpose();
        true
    }

    #[test]
    fn update_is_bit_identical_to_the_code_before_map_association() {
        // Expected: the same accept/reject and the same state and covariance, bit for bit,
        // over random observations (some outside the gate, some non-finite, one on the car).
        use crate::rng::Rng;
        let mut rng = Rng::new(13);
        let mut new = Ekf::new([1.0, -2.0, 0.3], EkfParams::default());
        let mut old = new;
        let bits = |e: &Ekf| {
            e.x.iter()
                .chain(e.p.iter())
                .map(|v| v.to_bits())
                .collect::<Vec<_>>()
        };
        let mut accepted = 0;
        for step in 0..2000 {
            new.predict(4.0, 0.05, 0.05);
            old.predict(4.0, 0.05, 0.05);
            let l = match step % 97 {
                0 => [new.x[0], new.x[1]],
                _ => [
                    new.x[0] + rng.range(-30.0, 30.0),
                    new.x[1] + rng.range(-30.0, 30.0),
                ],
            };
            let (dx, dy) = (l[0] - new.x[0], l[1] - new.x[1]);
            let mut range = dx.hypot(dy) + rng.gauss(if step % 5 == 0 { 2.0 } else { 0.1 });
            let bearing = dy.atan2(dx) - new.x[2] + rng.gauss(0.01);
            if step % 89 == 0 {
                range = f64::NAN;
            }
            let (a, b) = (
                new.update(l, range, bearing),
                update_as_before_map_association(&mut old, l, range, bearing),
            );
            assert_eq!(a, b, "step {step}");
            accepted += a as usize;
            assert_eq!(bits(&new), bits(&old), "step {step}");
        }
        assert!(accepted > 1000 && accepted < 2000, "{accepted}");
    }

    #[test]
    fn the_gate_rejects_a_wild_observation() {
        let mut ekf = Ekf::new([0.0, 0.0, 0.0], EkfParams::default());
        assert!(!ekf.update([10.0, 0.0], 25.0, 0.0));
        assert_eq!(ekf.x, Vector3::zeros());
    }
}
