//! `association_source: detections`: each scan's raw detections associated, when the scan
//! is committed, with the localiser's map in force, from the vehicle pose at the scan's
//! stamp carried through the sensor's mount ([`crate::association`], the unit the
//! evaluation's filter uses too). The associations then count exactly as a localiser's
//! matches would; what no landmark took is kept in the map frame.
//!
//! The pose's uncertainty is its own covariance where it carries a usable one (the (x, y,
//! yaw) block finite, its three variances above 0; interpolated linearly between the two
//! bracketing poses, which keeps it positive semi-definite), else `pose_sd_xy_m` and
//! `pose_sd_yaw_deg`. The map in force is the one at the scan's commit: the latest
//! localiser map, else the reference map's landmarks in the latest prior map.

use super::frames::mount_of;
use super::{CommittedPose, Timing};
use crate::association::{associate, Candidates, Detection, PoseBelief};
use crate::core::active_map::InForce;
use crate::core::events::{LandmarkClass, Match, RawDetection, Scan, Stamp};
use crate::core::landmarks::LandmarkTable;
use crate::core::params::CoreParams;
use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

/// What the association of a scan needs beyond the pose: the candidates (the map in force)
/// and the noise model.
#[derive(Debug, Clone)]
pub(crate) struct Associating {
    candidates: Candidates,
    gate_chi2: f64,
    /// The covariance of a pose that carries none (`pose_sd_*`).
    pose_covariance: Matrix3<f64>,
    range_sd: f64,
    bearing_sd: f64,
    /// Whether each scan's associations are kept for the adapter to publish.
    pub keep_associations: bool,
}

impl Associating {
    /// The association of `params` against the map in force.
    pub fn new(params: &CoreParams, table: &LandmarkTable, in_force: &InForce) -> Associating {
        let (xy, yaw) = (params.pose_sd_xy_m, params.pose_sd_yaw_deg.to_radians());
        Associating {
            candidates: candidates(table, in_force),
            gate_chi2: params.association_gate_chi2,
            pose_covariance: Matrix3::from_diagonal(&Vector3::new(xy * xy, xy * xy, yaw * yaw)),
            range_sd: params.detection_range_sd_m,
            bearing_sd: params.detection_bearing_sd_deg.to_radians(),
            keep_associations: false,
        }
    }

    /// Follows a new prior map or localiser map.
    pub fn rebuild(&mut self, table: &LandmarkTable, in_force: &InForce) {
        self.candidates = candidates(table, in_force);
    }
}

/// The landmarks a detection may be associated with: those of the latest prior map, and of
/// the localiser's map when one is in force. Map indices are the table's.
fn candidates(table: &LandmarkTable, in_force: &InForce) -> Candidates {
    let all = table.all();
    let positions: Vec<[f64; 2]> = all.iter().map(|l| [l.position[0], l.position[1]]).collect();
    let classes: Vec<LandmarkClass> = all.iter().map(|l| l.class).collect();
    let kept: Vec<bool> = all
        .iter()
        .map(|l| {
            l.in_latest_map
                && match in_force {
                    InForce::Map(set) => set.contains(l.id),
                    InForce::Reference | InForce::Awaited => true,
                }
        })
        .collect();
    Candidates::new(&positions, &classes, &kept)
}

/// One scan's associations, as the core took them: for the adapter to publish as
/// MatchedLandmarks (`~/matched_landmarks`).
#[derive(Debug, Clone, PartialEq)]
pub struct AssociatedScan {
    /// The scan's stamp.
    pub stamp: Stamp,
    /// Its sensor (an index into `CoreParams::sensors`; 0 when none are configured).
    pub sensor: u16,
    /// The detections associated, each with its landmark, in the sensor frame.
    pub matches: Vec<Match>,
}

/// A detection no landmark of the map in force took.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct UnassociatedDetection {
    /// Its scan's stamp.
    pub stamp: Stamp,
    /// Its scan's sensor.
    pub sensor: u16,
    /// What the detector took it for.
    pub class: LandmarkClass,
    /// Where it is in the map frame (from the pose at the stamp and the mount), metres.
    pub position: [f64; 2],
}

/// What the core's association did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct AssociationTally {
    /// Scans of detections associated (with a pose).
    pub scans: u64,
    /// Their detections.
    pub detections: u64,
    /// Detections a landmark took.
    pub associated: u64,
    /// Finite detections no landmark took.
    pub unassociated: u64,
    /// Detections whose position is not finite (left out).
    pub non_finite: u64,
}

impl AssociationTally {
    /// The two tallies together.
    pub fn plus(self, other: AssociationTally) -> AssociationTally {
        AssociationTally {
            scans: self.scans + other.scans,
            detections: self.detections + other.detections,
            associated: self.associated + other.associated,
            unassociated: self.unassociated + other.unassociated,
            non_finite: self.non_finite + other.non_finite,
        }
    }
}

/// Whether a pose's covariance can be the association's: finite, with the three variances
/// above 0 (a zero covariance is a localiser's "not given").
fn usable(covariance: &[f64; 9]) -> bool {
    covariance.iter().all(|v| v.is_finite())
        && covariance[0] > 0.0
        && covariance[4] > 0.0
        && covariance[8] > 0.0
}

/// The association of one scan's detections from the vehicle pose `vehicle` and the
/// sensor's `mount` (x, y, yaw in the vehicle frame): the matches (in detection order),
/// the detections no landmark took, and how many were not finite.
pub(super) fn associate_scan(
    a: &Associating,
    vehicle: &CommittedPose,
    mount: [f64; 3],
    stamp: Stamp,
    sensor: u16,
    detections: &[RawDetection],
    table: &LandmarkTable,
) -> (Vec<Match>, Vec<UnassociatedDetection>, u64) {
    let covariance = vehicle
        .covariance
        .filter(usable)
        .map(|c| Matrix3::from_row_slice(&c))
        .unwrap_or(a.pose_covariance);
    let belief = PoseBelief {
        pose: Vector3::new(vehicle.x, vehicle.y, vehicle.yaw),
        covariance,
        range_sd: a.range_sd,
        bearing_sd: a.bearing_sd,
    }
    .through_mount(mount);
    let finite = |d: &RawDetection| d.position.iter().all(|v| v.is_finite());
    let polar: Vec<Detection> = detections
        .iter()
        .map(|d| {
            if finite(d) {
                Detection::from_point(d.class, d.position[0], d.position[1])
            } else {
                Detection {
                    class: d.class,
                    range: f64::NAN,
                    bearing: f64::NAN,
                }
            }
        })
        .collect();
    let association = associate(&belief, &polar, &a.candidates, a.gate_chi2);
    let infos = table.all();
    let mut taken = vec![false; detections.len()];
    let matches = association
        .pairs
        .iter()
        .map(|&(d, l)| {
            taken[d] = true;
            Match {
                landmark_id: infos[l].id,
                observed: detections[d].position,
            }
        })
        .collect();
    let sensor_at = super::SensorAt::new([belief.pose[0], belief.pose[1], belief.pose[2]]);
    let unassociated = detections
        .iter()
        .zip(&taken)
        .filter(|(d, &t)| !t && finite(d))
        .map(|(d, _)| UnassociatedDetection {
            stamp,
            sensor,
            class: d.class,
            position: sensor_at.to_map(d.position),
        })
        .collect();
    let non_finite = detections.iter().filter(|d| !finite(d)).count() as u64;
    (matches, unassociated, non_finite)
}

impl super::ActiveSession {
    /// The core's own association of a scan's detections (see `associate.rs`): their
    /// associations become the scan's matches. Without an association in force (the
    /// localiser's matches are the source) the detections are left alone; a sensor whose
    /// mount is not known yet cannot place them (the scan is then dropped as no_pose).
    pub(super) fn associate_detections(
        &mut self,
        scan: &mut Scan,
        vehicle: &CommittedPose,
        table: &LandmarkTable,
        t: &Timing,
    ) {
        let Some(a) = &t.association else { return };
        let Some(mount) = mount_of(t, scan.sensor) else {
            return;
        };
        let detections = std::mem::take(&mut scan.detections);
        let (matches, unassociated, non_finite) = associate_scan(
            a,
            vehicle,
            mount,
            scan.stamp,
            scan.sensor,
            &detections,
            table,
        );
        self.tally.scans += 1;
        self.tally.detections += detections.len() as u64;
        self.tally.associated += matches.len() as u64;
        self.tally.unassociated += unassociated.len() as u64;
        self.tally.non_finite += non_finite;
        self.quality.non_finite += non_finite;
        self.counts.matches_in += matches.len() as u64;
        if a.keep_associations {
            self.associated.push(AssociatedScan {
                stamp: scan.stamp,
                sensor: scan.sensor,
                matches: matches.clone(),
            });
        }
        let frame = self.sightings.push_frame(
            scan.stamp,
            [vehicle.x, vehicle.y, vehicle.yaw],
            scan.sensor,
            mount,
        );
        for u in &unassociated {
            self.sightings.push_detection(frame, u.class, u.position);
        }
        self.unassociated.extend(unassociated);
        scan.matches = matches;
    }
}

#[cfg(test)]
mod tests {
    use crate::core::events::{LandmarkClass, Match, Pose, PriorLandmark, RawDetection, Scan};
    use crate::core::params::{AssociationSource, CoreParams};
    use crate::core::sensor::SensorModel;
    use crate::core::{Core, Sessions};
    use LandmarkClass::{Corner, Pole};

    /// Three poles and a corner along y = 5 and y = -5.
    fn map() -> Vec<PriorLandmark> {
        [
            (1, Pole, 10.0, 5.0),
            (2, Pole, 20.0, -5.0),
            (3, Corner, 30.0, 5.0),
            (4, Pole, 40.0, -5.0),
        ]
        .into_iter()
        .map(|(id, class, x, y)| PriorLandmark {
            id,
            class,
            position: [x, y, 0.0],
        })
        .collect()
    }

    fn detections_params() -> CoreParams {
        CoreParams {
            association_source: AssociationSource::Detections,
            ..CoreParams::default()
        }
    }

    /// The detections of the landmarks within 15 m of (x, 0) heading east, as a sensor at
    /// `mount` sees them, each `offset` metres off along x, and one clutter detection 3 m
    /// to the left of the sensor.
    fn seen_from(x: f64, mount: [f64; 3], offset: f64) -> (Vec<RawDetection>, Vec<u64>) {
        let (c, s) = (mount[2].cos(), mount[2].sin());
        let mut detections = Vec::new();
        let mut ids = Vec::new();
        for l in map() {
            let (dx, dy) = (l.position[0] - x - mount[0], l.position[1] - mount[1]);
            if dx.hypot(dy) < 15.0 {
                // Into the sensor frame: rotate by -mount yaw.
                detections.push(RawDetection {
                    class: l.class,
                    position: [c * dx + s * dy + offset, -s * dx + c * dy, 0.0],
                });
                ids.push(l.id);
            }
        }
        detections.push(RawDetection {
            class: Pole,
            position: [0.0, 3.0, 0.0],
        });
        (detections, ids)
    }

    /// One drive at 1 m/s from x = 0 to 50, a pose and a scan every 0.5 s.
    fn drive(core: &mut Core, mount: [f64; 3], offset: f64, raw: bool) {
        core.handle_prior_map(&map());
        core.set_source("drive");
        for i in 0..=100 {
            let stamp = i * 500_000_000;
            let x = i as f64 * 0.5;
            core.handle_pose(Pose {
                stamp,
                x,
                y: 0.0,
                yaw: 0.0,
                covariance: None,
            });
            let (detections, ids) = seen_from(x, mount, offset);
            let scan = if raw {
                Scan {
                    stamp,
                    matches: Vec::new(),
                    sensor: 0,
                    detections,
                    frame_only: false,
                }
            } else {
                Scan {
                    stamp,
                    matches: ids
                        .iter()
                        .zip(&detections)
                        .map(|(&landmark_id, d)| Match {
                            landmark_id,
                            observed: d.position,
                        })
                        .collect(),
                    sensor: 0,
                    detections: Vec::new(),
                    frame_only: false,
                }
            };
            core.handle_scan(scan);
        }
        core.end_session();
    }

    #[test]
    fn detections_associated_by_the_core_count_as_the_localisers_matches_would() {
        // Expected: exact detections plus one clutter detection a scan: every landmark
        // detection is associated with its landmark, the clutter (3 m from any landmark,
        // far outside the gate) with none, and the predictors equal those of a localiser
        // that matched exactly the landmark detections.
        let mut own = Core::new(detections_params()).unwrap();
        own.keep_associations(true);
        drive(&mut own, [0.0; 3], 0.0, true);
        let mut localiser = Core::new(CoreParams::default()).unwrap();
        drive(&mut localiser, [0.0; 3], 0.0, false);
        assert_eq!(
            own.predictors(Sessions::Completed),
            localiser.predictors(Sessions::Completed)
        );
        let tally = own.association_tally();
        assert_eq!((tally.scans, tally.non_finite), (101, 0));
        assert_eq!(tally.unassociated, 101, "{tally:?}");
        assert_eq!(tally.associated + tally.unassociated, tally.detections);
        assert!(tally.associated > 200, "{tally:?}");
        // The clutter, in the map frame: 3 m to the left of each pose.
        let clutter = own.unassociated_detections();
        assert_eq!(clutter.len(), 101);
        assert!(clutter
            .iter()
            .all(|u| (u.position[1] - 3.0).abs() < 1e-12 && u.class == Pole));
        assert_eq!(clutter[4].position[0], 2.0);
        // Every scan's associations, in order, for the adapter to publish.
        let published = own.take_associations();
        assert_eq!(published.len(), 101);
        assert!(published.windows(2).all(|w| w[0].stamp < w[1].stamp));
        let matches: usize = published.iter().map(|s| s.matches.len()).sum();
        assert_eq!(matches as u64, tally.associated);
        assert!(own.take_associations().is_empty());
        // Not asked to keep them: none kept.
        let mut quiet = Core::new(detections_params()).unwrap();
        drive(&mut quiet, [0.0; 3], 0.0, true);
        assert!(quiet.take_associations().is_empty());
    }

    #[test]
    fn a_mounted_sensors_detections_are_associated_from_where_it_sits() {
        // Expected: a sensor 1.5 m ahead, yawed 90 degrees to the left, sees the same
        // landmarks: with its mount configured, the core associates all of them (the
        // predictors equal the localiser's matches). Without a mount (a 360-degree sensor
        // at the origin) the detections land 1.5 m and a quarter turn away: none associated.
        let mount = [1.5, 0.0, std::f64::consts::FRAC_PI_2];
        let camera = SensorModel {
            mount: Some([1.5, 0.0, 90.0]),
            ..SensorModel::named("camera")
        };
        let with_sensor = |source| CoreParams {
            association_source: source,
            sensors: vec![camera.clone()],
            ..CoreParams::default()
        };
        let mut own = Core::new(with_sensor(AssociationSource::Detections)).unwrap();
        drive(&mut own, mount, 0.0, true);
        let mut localiser = Core::new(with_sensor(AssociationSource::Localiser)).unwrap();
        drive(&mut localiser, mount, 0.0, false);
        assert_eq!(
            own.predictors(Sessions::Completed),
            localiser.predictors(Sessions::Completed)
        );
        assert!(own.association_tally().associated > 200);
        let mut unmounted = Core::new(detections_params()).unwrap();
        drive(&mut unmounted, mount, 0.0, true);
        assert_eq!(unmounted.association_tally().associated, 0);
    }

    #[test]
    fn the_gate_takes_the_poses_covariance_else_the_configured_sd() {
        // Expected: detections 0.6 m beyond their landmarks. With the default pose and
        // detection noise (0.1 m each: S_rr ~ 0.02, d^2 ~ 18 > 9.21) none is associated;
        // with pose_sd_xy_m = 0.5 (S_rr ~ 0.26, d^2 ~ 1.4) all are.
        let mut tight = Core::new(detections_params()).unwrap();
        drive(&mut tight, [0.0; 3], 0.6, true);
        assert_eq!(tight.association_tally().associated, 0);
        let mut loose = Core::new(CoreParams {
            pose_sd_xy_m: 0.5,
            ..detections_params()
        })
        .unwrap();
        drive(&mut loose, [0.0; 3], 0.6, true);
        let loose_tally = loose.association_tally();
        assert!(loose_tally.associated > 200, "{loose_tally:?}");
        // The same looseness from the poses' own covariance, with the tight defaults.
        let mut own_cov = Core::new(detections_params()).unwrap();
        own_cov.handle_prior_map(&map());
        own_cov.set_source("drive");
        for i in 0..=100 {
            let stamp = i * 500_000_000;
            let x = i as f64 * 0.5;
            let mut covariance = [0.0; 9];
            covariance[0] = 0.25;
            covariance[4] = 0.25;
            covariance[8] = 0.5f64.to_radians().powi(2);
            own_cov.handle_pose(Pose {
                stamp,
                x,
                y: 0.0,
                yaw: 0.0,
                covariance: Some(covariance),
            });
            own_cov.handle_scan(Scan {
                stamp,
                matches: Vec::new(),
                sensor: 0,
                detections: seen_from(x, [0.0; 3], 0.6).0,
                frame_only: false,
            });
        }
        own_cov.end_session();
        assert_eq!(own_cov.association_tally(), loose_tally);
        assert_eq!(
            own_cov.predictors(Sessions::Completed),
            loose.predictors(Sessions::Completed)
        );
    }

    #[test]
    fn classes_must_agree_and_non_finite_detections_are_counted() {
        // Expected: a corner detected as a pole where only a corner stands is left
        // unassociated; a NaN detection is counted as non_finite and in the session's data
        // quality, and the finite ones are still associated.
        let mut core = Core::new(detections_params()).unwrap();
        core.handle_prior_map(&map());
        core.set_source("drive");
        for i in 0..=4 {
            let stamp = i * 500_000_000;
            core.handle_pose(Pose {
                stamp,
                x: 30.0,
                y: 0.0,
                yaw: 0.0,
                covariance: None,
            });
        }
        core.handle_scan(Scan {
            stamp: 1_000_000_000,
            matches: Vec::new(),
            sensor: 0,
            detections: vec![
                RawDetection {
                    class: Pole,
                    position: [0.0, 5.0, 0.0],
                },
                RawDetection {
                    class: Pole,
                    position: [f64::NAN, 0.0, 0.0],
                },
                RawDetection {
                    class: Pole,
                    position: [-10.0, -5.0, 0.0],
                },
            ],
            frame_only: false,
        });
        let output = core.end_session();
        let tally = core.association_tally();
        assert_eq!(
            (
                tally.detections,
                tally.associated,
                tally.unassociated,
                tally.non_finite
            ),
            (3, 1, 1, 1)
        );
        match output {
            Some(crate::core::CoreOutput::SessionCompleted(record)) => {
                assert_eq!(record.quality.non_finite, 1);
                assert_eq!(record.counts.matches_in, 1);
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(core.unassociated_detections()[0].class, Pole);
        assert_eq!(core.unassociated_detections()[0].position, [30.0, 5.0]);
    }
}
