//! The core's parameters, by the names the node, replay and `config/map_scorer.yaml` share.

use super::candidates::CandidateParams;
use super::sensor::SensorModel;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// How the empirical-probability label is normalised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LabelMode {
    /// Sessions observed / sessions in which the vehicle came within the trajectory radius.
    #[default]
    Exposed,
    /// Sessions observed / all sessions: the paper's definition (identical when every
    /// session drives the whole route).
    All,
}

impl std::str::FromStr for LabelMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "exposed" => Ok(LabelMode::Exposed),
            "all" => Ok(LabelMode::All),
            other => Err(format!(
                "label_mode must be 'exposed' or 'all', not '{other}'"
            )),
        }
    }
}

/// Where a scan's matches come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AssociationSource {
    /// The localiser's matched landmarks (MatchedLandmarks).
    #[default]
    Localiser,
    /// Raw detections, associated by the core with the localiser's map in force from the
    /// pose at each scan's stamp ([`crate::association`]).
    Detections,
}

impl AssociationSource {
    /// `localiser` or `detections`, as the parameter reads.
    pub fn name(self) -> &'static str {
        match self {
            AssociationSource::Localiser => "localiser",
            AssociationSource::Detections => "detections",
        }
    }

    /// Whether this is the default (a state that records nothing holds it).
    pub fn is_localiser(&self) -> bool {
        *self == AssociationSource::Localiser
    }
}

impl std::str::FromStr for AssociationSource {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "localiser" => Ok(AssociationSource::Localiser),
            "detections" => Ok(AssociationSource::Detections),
            other => Err(format!(
                "association_source must be 'localiser' or 'detections', not '{other}'"
            )),
        }
    }
}

/// Parameters of the scoring core (Berrio et al. defaults where the paper gives them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CoreParams {
    /// Frame of the prior map and of the vehicle poses.
    pub map_frame: String,
    /// A pose may be used for a match when it lies within this many seconds of the match
    /// stamp (both bracketing poses must, for interpolation).
    pub match_pose_tolerance_s: f64,
    /// Reorder horizon in stamp time: a match waits this long for its bracketing poses, and
    /// a pose older than the newest pose by more than this is dropped as late.
    pub late_pose_wait_s: f64,
    /// Width of a bearing bin (the paper: 1 degree); must divide 360.
    pub bearing_bin_deg: f64,
    /// Radius of the concentration ratio's neighbourhood (the paper: 30 m).
    pub neighbour_radius_m: f64,
    /// Radius within which the trajectory counts for the possible spanned angle and for
    /// exposure (the paper: 30 m), and each scan's reach for the persistence evidence:
    /// the footprint of a 360-degree sensor at the vehicle's origin. Unused with `sensors`.
    pub trajectory_radius_m: f64,
    /// The sensors whose scans the core takes (empty: the paper's reading, one 360-degree
    /// sensor at the vehicle's origin reaching `trajectory_radius_m`, any frame accepted).
    /// A scan names its sensor by index ([`super::Scan::sensor`]).
    pub sensors: Vec<SensorModel>,
    /// Spacing of the decimated per-session trail.
    pub trail_spacing_m: f64,
    /// Detections further apart than this do not add driven distance (the baseline score).
    pub observe_gap_s: f64,
    /// How labels are normalised.
    pub label_mode: LabelMode,
    /// A pose-stamp gap longer than this ends a session.
    pub session_gap_s: f64,
    /// Where the state store lives (`--state` overrides it).
    pub state_dir: Option<PathBuf>,
    /// The vehicle whose drives these are (empty: unnamed), recorded with every session
    /// and part of its key, so that the states of a fleet merge without two vehicles'
    /// bags of one name and start being taken for one session. Not a recorded
    /// parameter: it shapes no accumulator, and a state may hold several vehicles.
    pub vehicle_id: String,
    /// Where the scans' matches come from: the localiser's, or the core's own association
    /// of raw detections. Recorded in the state: the two are different evidence.
    pub association_source: AssociationSource,
    /// The association's chi-square gate on the squared Mahalanobis distance of a
    /// detection's innovation (2 degrees of freedom; 9.21 is the 99 % point).
    pub association_gate_chi2: f64,
    /// The pose's position standard deviation, metres, where the pose carries no usable
    /// covariance (each of x and y).
    pub pose_sd_xy_m: f64,
    /// The pose's heading standard deviation, degrees, where it carries none.
    pub pose_sd_yaw_deg: f64,
    /// A detection's range noise, metres (detector plus mapping error).
    pub detection_range_sd_m: f64,
    /// A detection's bearing noise, degrees.
    pub detection_bearing_sd_deg: f64,
    /// The candidates' clustering and proposal (see `core/candidates.rs`). Not recorded:
    /// candidates are derived from the sessions' sightings, which no value of these shapes.
    /// Not yet in the parameter table (the defaults hold): skipped by serde so that the
    /// table's completeness check stays about the parameters users can set.
    #[serde(skip)]
    pub candidates: CandidateParams,
}

impl Default for CoreParams {
    fn default() -> Self {
        CoreParams {
            map_frame: "map".into(),
            match_pose_tolerance_s: 0.2,
            late_pose_wait_s: 1.0,
            bearing_bin_deg: 1.0,
            neighbour_radius_m: 30.0,
            trajectory_radius_m: 30.0,
            sensors: Vec::new(),
            trail_spacing_m: 0.25,
            observe_gap_s: 2.0,
            label_mode: LabelMode::Exposed,
            session_gap_s: 60.0,
            state_dir: None,
            vehicle_id: String::new(),
            association_source: AssociationSource::Localiser,
            association_gate_chi2: 9.21,
            pose_sd_xy_m: 0.1,
            pose_sd_yaw_deg: 0.5,
            detection_range_sd_m: 0.1,
            detection_bearing_sd_deg: 0.5,
            candidates: CandidateParams::default(),
        }
    }
}

/// A parameter value that cannot work.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("parameter {name} = {value}: {reason}")]
pub struct ParamError {
    /// The parameter's name.
    pub name: &'static str,
    /// The value given.
    pub value: String,
    /// What is wrong with it.
    pub reason: String,
}

impl CoreParams {
    /// Checks every value; the first bad one is the error.
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ParamError {
                    name,
                    value: v.to_string(),
                    reason: "must be a finite number above 0".into(),
                })
            }
        };
        let non_negative = |name: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(ParamError {
                    name,
                    value: v.to_string(),
                    reason: "must be a finite number, 0 or more".into(),
                })
            }
        };
        non_negative("match_pose_tolerance_s", self.match_pose_tolerance_s)?;
        non_negative("late_pose_wait_s", self.late_pose_wait_s)?;
        positive("bearing_bin_deg", self.bearing_bin_deg)?;
        positive("neighbour_radius_m", self.neighbour_radius_m)?;
        positive("trajectory_radius_m", self.trajectory_radius_m)?;
        positive("trail_spacing_m", self.trail_spacing_m)?;
        non_negative("observe_gap_s", self.observe_gap_s)?;
        positive("session_gap_s", self.session_gap_s)?;
        positive("association_gate_chi2", self.association_gate_chi2)?;
        positive("candidate_radius_m", self.candidates.radius_m)?;
        let fraction = |name: &'static str, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(ParamError {
                    name,
                    value: v.to_string(),
                    reason: "must be within [0, 1]".into(),
                })
            }
        };
        fraction("candidate_min_persistence", self.candidates.min_persistence)?;
        fraction(
            "candidate_min_detection_rate",
            self.candidates.min_detection_rate,
        )?;
        positive("pose_sd_xy_m", self.pose_sd_xy_m)?;
        positive("pose_sd_yaw_deg", self.pose_sd_yaw_deg)?;
        positive("detection_range_sd_m", self.detection_range_sd_m)?;
        positive("detection_bearing_sd_deg", self.detection_bearing_sd_deg)?;
        let bins = 360.0 / self.bearing_bin_deg;
        if self.bearing_bin_deg > 360.0 || (bins - bins.round()).abs() > 1e-9 {
            return Err(ParamError {
                name: "bearing_bin_deg",
                value: self.bearing_bin_deg.to_string(),
                reason: "must divide 360 degrees into a whole number of bins".into(),
            });
        }
        if self.vehicle_id.contains('\0') {
            return Err(ParamError {
                name: "vehicle_id",
                value: self.vehicle_id.escape_debug().to_string(),
                reason: "must not hold a NUL character".into(),
            });
        }
        if self.session_gap_s <= self.late_pose_wait_s {
            return Err(ParamError {
                name: "session_gap_s",
                value: self.session_gap_s.to_string(),
                reason: format!(
                    "must exceed late_pose_wait_s ({}), or every late pose would end a session",
                    self.late_pose_wait_s
                ),
            });
        }
        for (i, s) in self.sensors.iter().enumerate() {
            if let Some((name, value, reason)) = s.problem() {
                return Err(ParamError {
                    name: "sensors",
                    value,
                    reason: format!("{name} {reason}"),
                });
            }
            let before = &self.sensors[..i];
            if s.name.is_empty() || before.iter().any(|o| o.name == s.name) {
                return Err(ParamError {
                    name: "sensors",
                    value: s.name.clone(),
                    reason: "sensor names must be non-empty and distinct".into(),
                });
            }
            if let Some(o) = before.iter().find(|o| o.frame_id == s.frame_id) {
                return Err(ParamError {
                    name: "sensors",
                    value: s.frame_id.clone(),
                    reason: format!(
                        "{} and {} have the same frame_id: a scan must name one sensor",
                        o.name, s.name
                    ),
                });
            }
        }
        if self.map_frame.is_empty() {
            return Err(ParamError {
                name: "map_frame",
                value: String::new(),
                reason: "must not be empty".into(),
            });
        }
        Ok(())
    }

    /// Number of bearing bins around a landmark.
    pub fn bin_count(&self) -> usize {
        (360.0 / self.bearing_bin_deg).round() as usize
    }
}

/// The parameters that shape what a state's sessions hold, recorded in the state so that it is never extended or restored with other values: bins of another
/// width, trails of another spacing or radii of another size would merge or compare
/// silently into numbers that mean nothing. Only these: the others (label mode, session
/// gap, reorder horizon...) change how new data is read or labelled, not what is stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordedParams {
    /// Width of a bearing bin, degrees.
    pub bearing_bin_deg: f64,
    /// Radius for the possible spanned angle and exposure, metres.
    pub trajectory_radius_m: f64,
    /// Radius of the concentration ratio's neighbourhood, metres.
    pub neighbour_radius_m: f64,
    /// Spacing of the stored trail, metres.
    pub trail_spacing_m: f64,
    /// Detection gap that stops the driven distance, seconds.
    pub observe_gap_s: f64,
    /// Pose-to-match tolerance, seconds.
    pub match_pose_tolerance_s: f64,
    /// The sensors (their footprints decide what each scan could have seen). Absent from
    /// `state.json` when there are none: the paper's 360-degree reading.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sensors: Vec<SensorModel>,
    /// Where the sessions' matches came from. Absent from `state.json` for the
    /// localiser's (the default).
    #[serde(default, skip_serializing_if = "AssociationSource::is_localiser")]
    pub association_source: AssociationSource,
}

impl RecordedParams {
    /// The recorded subset of `params`.
    pub fn from_core(params: &CoreParams) -> Self {
        RecordedParams {
            bearing_bin_deg: params.bearing_bin_deg,
            trajectory_radius_m: params.trajectory_radius_m,
            neighbour_radius_m: params.neighbour_radius_m,
            trail_spacing_m: params.trail_spacing_m,
            observe_gap_s: params.observe_gap_s,
            match_pose_tolerance_s: params.match_pose_tolerance_s,
            sensors: params.sensors.clone(),
            association_source: params.association_source,
        }
    }

    /// `base` with the recorded values put in.
    pub fn apply(&self, base: CoreParams) -> CoreParams {
        CoreParams {
            bearing_bin_deg: self.bearing_bin_deg,
            trajectory_radius_m: self.trajectory_radius_m,
            neighbour_radius_m: self.neighbour_radius_m,
            trail_spacing_m: self.trail_spacing_m,
            observe_gap_s: self.observe_gap_s,
            match_pose_tolerance_s: self.match_pose_tolerance_s,
            sensors: self.sensors.clone(),
            association_source: self.association_source,
            ..base
        }
    }

    /// Number of bearing bins.
    pub fn bin_count(&self) -> usize {
        self.apply(CoreParams::default()).bin_count()
    }

    /// (name, value) of each number, in a fixed order.
    pub fn numbers(&self) -> [(&'static str, f64); 6] {
        [
            ("bearing_bin_deg", self.bearing_bin_deg),
            ("trajectory_radius_m", self.trajectory_radius_m),
            ("neighbour_radius_m", self.neighbour_radius_m),
            ("trail_spacing_m", self.trail_spacing_m),
            ("observe_gap_s", self.observe_gap_s),
            ("match_pose_tolerance_s", self.match_pose_tolerance_s),
        ]
    }

    /// `sensors`' value as text: the names in order.
    fn sensor_names(&self) -> String {
        let names: Vec<&str> = self.sensors.iter().map(|s| s.name.as_str()).collect();
        format!("[{}]", names.join(", "))
    }

    /// `name = value, ...`, for messages.
    pub fn describe(&self) -> String {
        let mut parts: Vec<String> = self
            .numbers()
            .iter()
            .map(|(name, value)| format!("{name} = {value}"))
            .collect();
        if !self.association_source.is_localiser() {
            parts.push(format!(
                "association_source = {}",
                self.association_source.name()
            ));
        }
        if !self.sensors.is_empty() {
            parts.push(format!("sensors = {}", self.sensor_names()));
            for s in &self.sensors {
                parts.extend(s.named_fields().iter().map(|(n, v)| format!("{n} = {v}")));
            }
        }
        parts.join(", ")
    }

    /// Every parameter whose value in force differs from the recorded one: (name,
    /// recorded, in force). Numbers compare exactly: both come from the same decimal
    /// text, and JSON round-trips f64 bit for bit (serde_json's `float_roundtrip`). Sensors
    /// of other names differ as `sensors`; of the same names, field by field.
    pub fn differences(&self, in_force: &RecordedParams) -> Vec<Mismatch> {
        let mut out: Vec<Mismatch> = self
            .numbers()
            .iter()
            .zip(in_force.numbers())
            .filter(|((_, recorded), (_, now))| recorded.to_bits() != now.to_bits())
            .map(|((name, recorded), (_, now))| Mismatch {
                name: name.to_string(),
                recorded: recorded.to_string(),
                in_force: now.to_string(),
            })
            .collect();
        if self.association_source != in_force.association_source {
            out.push(Mismatch {
                name: "association_source".into(),
                recorded: self.association_source.name().into(),
                in_force: in_force.association_source.name().into(),
            });
        }
        let names = |p: &RecordedParams| -> Vec<String> {
            p.sensors.iter().map(|s| s.name.clone()).collect()
        };
        if names(self) != names(in_force) {
            out.push(Mismatch {
                name: "sensors".into(),
                recorded: self.sensor_names(),
                in_force: in_force.sensor_names(),
            });
            return out;
        }
        for (recorded, now) in self.sensors.iter().zip(&in_force.sensors) {
            for ((name, a), (_, b)) in recorded.named_fields().into_iter().zip(now.named_fields()) {
                if a != b {
                    out.push(Mismatch {
                        name,
                        recorded: a,
                        in_force: b,
                    });
                }
            }
        }
        out
    }
}

/// One recorded parameter that differs from the value in force.
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch {
    /// The parameter.
    pub name: String,
    /// The value the state was built with, as text.
    pub recorded: String,
    /// The value in force now, as text.
    pub in_force: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_and_valid() {
        let p = CoreParams::default();
        p.validate().unwrap();
        assert_eq!(p.bin_count(), 360);
        assert_eq!(p.neighbour_radius_m, 30.0);
    }

    #[test]
    fn bad_values_name_the_parameter() {
        let p = CoreParams {
            bearing_bin_deg: 7.0,
            ..CoreParams::default()
        };
        assert_eq!(p.validate().unwrap_err().name, "bearing_bin_deg");
        let p = CoreParams {
            trajectory_radius_m: f64::NAN,
            ..CoreParams::default()
        };
        let e = p.validate().unwrap_err();
        assert_eq!(e.name, "trajectory_radius_m");
        assert!(e.to_string().contains("NaN"), "{e}");
        let p = CoreParams {
            session_gap_s: 0.5,
            ..CoreParams::default()
        };
        assert_eq!(p.validate().unwrap_err().name, "session_gap_s");
        assert!("sometimes".parse::<LabelMode>().is_err());
    }
}
