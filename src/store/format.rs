//! The state's format: its version, the marker that tells a state from any other
//! directory, and the parameters a state records.
//!
//! Before the first release there is one format, the one this build writes
//! ([`FORMAT_VERSION`]); a state of any other version is refused, saying what to do (replay
//! its bags into a new state directory: sessions are re-derived exactly from the bags). The
//! version lives in `DIR/state.json`: `{"format": "map_scorer-state", "version": N,
//! "parameters": {...}}` ([`RecordedParams`]). From the first release on, every change to
//! what a state holds takes the next version number here, ships the step that upgrades the
//! one before it on a writable open, and a fixture state written by the release before it
//! with a test that opens it (`tests/state_format.rs` holds the current one).

use crate::core::CoreParams;
use serde::{Deserialize, Serialize};
use std::path::Path;

use super::StoreError;

/// The one format this build reads and writes.
pub const FORMAT_VERSION: u32 = 7;
/// The `format` field of `state.json`: what tells a state from any other directory.
pub const FORMAT_NAME: &str = "map_scorer-state";

pub use crate::core::params::{Mismatch, RecordedParams};

/// `bearing_bin_deg = 1 but 2 is in force, ...`, for the error.
pub(super) fn describe_mismatches(mismatches: &[Mismatch]) -> String {
    mismatches
        .iter()
        .map(|m| format!("{} = {} but {} is in force", m.name, m.recorded, m.in_force))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Enough of any marker to know whose and which it is.
#[derive(Deserialize)]
struct Head {
    format: String,
    version: u32,
}

/// The marker, as written.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Marker {
    format: String,
    version: u32,
    parameters: RecordedParams,
}

impl Marker {
    pub(super) fn new(parameters: RecordedParams) -> Self {
        Marker {
            format: FORMAT_NAME.into(),
            version: FORMAT_VERSION,
            parameters,
        }
    }
}

/// Reads `state.json` (its text `text`, at `path` in the state `dir`): the parameters it
/// records, once its version is checked to be this build's.
pub(super) fn read_marker(
    dir: &Path,
    path: &Path,
    text: &str,
) -> Result<RecordedParams, StoreError> {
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
        FORMAT_VERSION => {
            let marker: Marker = serde_json::from_str(text)
                .map_err(|e| corrupt(format!("not a version-{FORMAT_VERSION} marker: {e}")))?;
            marker
                .parameters
                .apply(CoreParams::default())
                .validate()
                .map_err(|e| corrupt(format!("recorded {e}")))?;
            Ok(marker.parameters)
        }
        found if found > FORMAT_VERSION => Err(StoreError::Newer {
            path: path.to_path_buf(),
            found,
        }),
        found => Err(StoreError::Older {
            path: dir.to_path_buf(),
            found,
        }),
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
        let text = serde_json::to_string(&Marker::new(recorded.clone())).unwrap();
        let read = read_marker(Path::new("d"), Path::new("d/state.json"), &text).unwrap();
        assert_eq!(read, recorded);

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
    fn sensors_are_recorded_named_field_by_field_and_absent_when_there_are_none() {
        use crate::core::SensorModel;
        let camera = SensorModel {
            fov_deg: 64.0,
            range_m: 8.0,
            mount: Some([0.1, 0.0, 0.0]),
            ..SensorModel::named("camera")
        };
        let with = RecordedParams::from_core(&CoreParams {
            sensors: vec![camera.clone()],
            ..CoreParams::default()
        });
        let text = serde_json::to_string(&Marker::new(with.clone())).unwrap();
        assert!(text.contains(r#""sensors":[{"name":"camera""#), "{text}");
        let read = read_marker(Path::new("d"), Path::new("d/state.json"), &text).unwrap();
        assert_eq!(read, with);
        // No sensors: state.json as it always was, with no sensors key.
        let none = RecordedParams::from_core(&CoreParams::default());
        let plain = serde_json::to_string(&Marker::new(none.clone())).unwrap();
        assert!(!plain.contains("sensors"), "{plain}");
        // Another field of the same sensor, then other sensors.
        let wider = RecordedParams {
            sensors: vec![SensorModel {
                fov_deg: 90.0,
                ..camera.clone()
            }],
            ..with.clone()
        };
        assert_eq!(
            describe_mismatches(&with.differences(&wider)),
            "camera.fov_deg = 64 but 90 is in force"
        );
        assert_eq!(
            describe_mismatches(&with.differences(&none)),
            "sensors = [camera] but [] is in force"
        );
    }

    #[test]
    fn only_this_builds_version_is_read_and_bad_markers_are_clear() {
        let read = |text: &str| read_marker(Path::new("d"), Path::new("d/state.json"), text);
        let current = serde_json::to_string(&Marker::new(RecordedParams::from_core(
            &CoreParams::default(),
        )))
        .unwrap();
        assert!(read(&current).is_ok());
        let older = FORMAT_VERSION - 1;
        let e = read(&format!(
            r#"{{"format":"map_scorer-state","version":{older}}}"#
        ))
        .unwrap_err();
        assert!(
            matches!(e, StoreError::Older { found, .. } if found == older)
                && e.to_string()
                    .contains("replay its bags into a new state directory"),
            "{e}"
        );
        let newer = FORMAT_VERSION + 1;
        let e = read(&format!(
            r#"{{"format":"map_scorer-state","version":{newer}}}"#
        ))
        .unwrap_err();
        assert!(
            matches!(e, StoreError::Newer { found, .. } if found == newer),
            "{e}"
        );
        let e = read(&format!(
            r#"{{"format":"map_scorer-state","version":{FORMAT_VERSION}}}"#
        ))
        .unwrap_err();
        assert!(
            matches!(e, StoreError::Corrupt { .. }) && e.to_string().contains("parameters"),
            "{e}"
        );
        let e = read(r#"{"format":"other","version":1}"#).unwrap_err();
        assert!(matches!(e, StoreError::Foreign { .. }), "{e}");
        // Recorded values this build could not work with are damage, not a state.
        let bad = serde_json::to_string(&Marker::new(RecordedParams {
            bearing_bin_deg: 7.0,
            ..RecordedParams::from_core(&CoreParams::default())
        }))
        .unwrap();
        let e = read(&bad).unwrap_err();
        assert!(e.to_string().contains("bearing_bin_deg = 7"), "{e}");
    }
}
