//! The state's format versions: one sequence, a reader for every version ever written, and
//! the steps that bring an older state up to the current one.
//!
//! A state outlives the build that wrote it (a vehicle's history is months of drives), so
//! every build must read every older format, and each change to what the state holds gets
//! the next version number here rather than an ad-hoc check somewhere else. The version
//! lives in `DIR/state.json`, the file that also marks a directory as a state:
//!
//! | version | `state.json` holds | what changed |
//! |---|---|---|
//! | 1 | `{"format": "map_scorer-state", "version": 1}` | the first format: landmarks, sessions, model |
//! | 2 | version 1's fields and `"parameters": {...}` ([`RecordedParams`]) | the parameters that shape the accumulators are recorded |
//! | 3 | version 2's fields | session records carry `evidence` (persistence: scans in reach and matched per landmark); older sessions read as no evidence |
//! | 4 | version 2's fields | new sessions are binary records, `sessions/<hash>.rec` ([`super::record`]); the JSON ones of older versions stay readable beside them until `state upgrade` rewrites them; `snapshot.bin` may hold the merged totals |
//! | 5 | version 2's fields | sessions carry the vehicle that drove them (`vehicle_id`, part of the session key: [`crate::core::SessionId`]); records of layout 5; version 4's records read as sessions of no vehicle |
//! | 6 | version 2's fields | the core keeps max ranges as multiples of 2^-10 m ([`crate::core::bins::quantise_range`]), and records of layout 6 store them as counts of quanta (~150 instead of ~260 bytes a landmark and session); older records read as they are, with their ranges as stored |
//!
//! A writable open of an older state upgrades it, one step per version, and says so once;
//! a read-only open changes nothing and reports the version found. A newer version than
//! [`FORMAT_VERSION`] is refused. Adding a version: a `MarkerVn` and its reader in
//! `read_marker`, a step in the upgrade (`StateStore::upgrade`), a line in the table above,
//! and a fixture state written by the build before the change under
//! `tests/fixtures/state_vN/` with a test that opens it (`tests/state_formats.rs`).

use crate::core::CoreParams;
use serde::{Deserialize, Serialize};
use std::path::Path;

use super::StoreError;

/// The format this build writes; it reads every version from 1 up to this one.
pub const FORMAT_VERSION: u32 = 6;
/// The `format` field of `state.json`: what tells a state from any other directory.
pub const FORMAT_NAME: &str = "map_scorer-state";

/// The parameters that shape what a state's sessions hold, recorded in the state (format
/// 2 on) so that it is never extended or restored with other values: bins of another
/// width, trails of another spacing or radii of another size would merge or compare
/// silently into numbers that mean nothing. Only these: the others (label mode, session
/// gap, reorder horizon...) change how new data is read or labelled, not what is stored.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
            ..base
        }
    }

    /// Number of bearing bins.
    pub fn bin_count(&self) -> usize {
        self.apply(CoreParams::default()).bin_count()
    }

    /// (name, value) of each, in a fixed order.
    pub fn named(&self) -> [(&'static str, f64); 6] {
        [
            ("bearing_bin_deg", self.bearing_bin_deg),
            ("trajectory_radius_m", self.trajectory_radius_m),
            ("neighbour_radius_m", self.neighbour_radius_m),
            ("trail_spacing_m", self.trail_spacing_m),
            ("observe_gap_s", self.observe_gap_s),
            ("match_pose_tolerance_s", self.match_pose_tolerance_s),
        ]
    }

    /// `name = value, ...`, for messages.
    pub fn describe(&self) -> String {
        self.named()
            .iter()
            .map(|(name, value)| format!("{name} = {value}"))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Every parameter whose value in force differs from the recorded one: (name,
    /// recorded, in force). Exact comparison is right: both come from the same decimal
    /// text, and JSON round-trips f64 bit for bit (serde_json's `float_roundtrip`).
    pub fn differences(&self, in_force: &RecordedParams) -> Vec<Mismatch> {
        self.named()
            .iter()
            .zip(in_force.named())
            .filter(|((_, recorded), (_, now))| recorded.to_bits() != now.to_bits())
            .map(|((name, recorded), (_, now))| Mismatch {
                name,
                recorded: *recorded,
                in_force: now,
            })
            .collect()
    }
}

/// One recorded parameter that differs from the value in force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mismatch {
    /// The parameter.
    pub name: &'static str,
    /// The value the state was built with.
    pub recorded: f64,
    /// The value in force now.
    pub in_force: f64,
}

/// `bearing_bin_deg = 1 but 2 is in force, ...`, for the error.
pub(super) fn describe_mismatches(mismatches: &[Mismatch]) -> String {
    mismatches
        .iter()
        .map(|m| format!("{} = {} but {} is in force", m.name, m.recorded, m.in_force))
        .collect::<Vec<_>>()
        .join(", ")
}

/// What `state.json` says, whichever version wrote it.
#[derive(Debug, Clone, PartialEq)]
pub struct Format {
    /// The version found.
    pub version: u32,
    /// The recorded parameters (None before version 2).
    pub parameters: Option<RecordedParams>,
}

/// Enough of any version to know whose and which it is.
#[derive(Deserialize)]
struct Head {
    format: String,
    version: u32,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MarkerV1 {
    #[allow(dead_code)] // read to check the shape; the head already gave it
    format: String,
    #[allow(dead_code)]
    version: u32,
}

/// The current marker, as written.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct MarkerV2 {
    format: String,
    version: u32,
    parameters: RecordedParams,
}

impl MarkerV2 {
    pub(super) fn new(parameters: RecordedParams) -> Self {
        MarkerV2 {
            format: FORMAT_NAME.into(),
            version: FORMAT_VERSION,
            parameters,
        }
    }
}

/// Reads `state.json` (its text `text`, at `path` in the state `dir`) with the reader of
/// the version it names.
pub(super) fn read_marker(dir: &Path, path: &Path, text: &str) -> Result<Format, StoreError> {
    let marker = "state.json";
    let head: Head = serde_json::from_str(text).map_err(|e| StoreError::Foreign {
        path: dir.to_path_buf(),
        reason: format!("{marker} is not ours: {e}"),
    })?;
    if head.format != FORMAT_NAME {
        return Err(StoreError::Foreign {
            path: dir.to_path_buf(),
            reason: format!("{marker} names format '{}'", head.format),
        });
    }
    let corrupt = |reason: String| StoreError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    match head.version {
        1 => {
            serde_json::from_str::<MarkerV1>(text)
                .map_err(|e| corrupt(format!("not a version-1 marker: {e}")))?;
            Ok(Format {
                version: 1,
                parameters: None,
            })
        }
        // Versions 3 to 6 changed the session records only (see the table): the same
        // marker.
        version @ (2..=6) => {
            let marker: MarkerV2 = serde_json::from_str(text)
                .map_err(|e| corrupt(format!("not a version-{version} marker: {e}")))?;
            marker
                .parameters
                .apply(CoreParams::default())
                .validate()
                .map_err(|e| corrupt(format!("recorded {e}")))?;
            Ok(Format {
                version,
                parameters: Some(marker.parameters),
            })
        }
        found if found > FORMAT_VERSION => Err(StoreError::Newer {
            path: path.to_path_buf(),
            found,
        }),
        found => Err(corrupt(format!("format version {found} never existed"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recorded_parameters_round_trip_and_name_each_difference() {
        let params = CoreParams {
            bearing_bin_deg: 2.0,
            match_pose_tolerance_s: 0.1,
            ..CoreParams::default()
        };
        let recorded = RecordedParams::from_core(&params);
        assert_eq!(recorded.apply(CoreParams::default()), params);
        assert_eq!(recorded.bin_count(), 180);
        let text = serde_json::to_string(&MarkerV2::new(recorded)).unwrap();
        let read = read_marker(Path::new("d"), Path::new("d/state.json"), &text).unwrap();
        assert_eq!(read.version, FORMAT_VERSION);
        assert_eq!(read.parameters, Some(recorded));

        let now = RecordedParams::from_core(&CoreParams::default());
        let diff = recorded.differences(&now);
        assert_eq!(diff.len(), 2);
        assert_eq!(
            describe_mismatches(&diff),
            "bearing_bin_deg = 2 but 1 is in force, match_pose_tolerance_s = 0.1 but 0.2 is in force"
        );
        assert!(now.differences(&now).is_empty());
    }

    #[test]
    fn every_version_has_a_reader_and_bad_markers_are_clear() {
        let read = |text: &str| read_marker(Path::new("d"), Path::new("d/state.json"), text);
        assert_eq!(
            read(r#"{"format":"map_scorer-state","version":1}"#).unwrap(),
            Format {
                version: 1,
                parameters: None
            }
        );
        let e = read(r#"{"format":"map_scorer-state","version":2}"#).unwrap_err();
        assert!(
            matches!(e, StoreError::Corrupt { .. }) && e.to_string().contains("parameters"),
            "{e}"
        );
        let e = read(r#"{"format":"map_scorer-state","version":0}"#).unwrap_err();
        assert!(e.to_string().contains("never existed"), "{e}");
        let newer = FORMAT_VERSION + 1;
        let e = read(&format!(
            r#"{{"format":"map_scorer-state","version":{newer}}}"#
        ))
        .unwrap_err();
        assert!(
            matches!(e, StoreError::Newer { found, .. } if found == newer),
            "{e}"
        );
        // The current version has version 2's marker.
        let v3 = read(
            &serde_json::to_string(&MarkerV2::new(RecordedParams::from_core(
                &CoreParams::default(),
            )))
            .unwrap(),
        )
        .unwrap();
        assert_eq!(v3.version, FORMAT_VERSION);
        let e = read(r#"{"format":"other","version":1}"#).unwrap_err();
        assert!(matches!(e, StoreError::Foreign { .. }), "{e}");
        // Recorded values this build could not work with are damage, not a state.
        let bad = serde_json::to_string(&MarkerV2::new(RecordedParams {
            bearing_bin_deg: 7.0,
            ..RecordedParams::from_core(&CoreParams::default())
        }))
        .unwrap();
        let e = read(&bad).unwrap_err();
        assert!(e.to_string().contains("bearing_bin_deg = 7"), "{e}");
    }
}
