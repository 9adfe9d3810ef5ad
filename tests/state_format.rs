//! The one state format this build reads and writes: a committed fixture state under
//! `tests/fixtures/state/`, written through `Pipeline` (three drives of 100 poses past six
//! landmarks, 105 seen in the first drive only, with bins and spacings other than the
//! defaults), which must be exactly what this build writes, opens with what it holds, and
//! refuses other parameters; a state of another format version is refused, saying what to do.

use map_scorer::core::Sessions;
use map_scorer::core::{CoreParams, LandmarkPredictors};
use map_scorer::model::ModelParams;
use map_scorer::pipeline::{Pipeline, PipelineError};
use map_scorer::store::{StateStore, StoreError, FORMAT_VERSION};
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/state")
}

fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for entry in fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// A fresh copy of the fixture.
fn copy_of(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("map_scorer_format_{name}_{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    copy_dir(&fixture(), &dir);
    dir
}

fn open(dir: &Path, params: &CoreParams) -> Result<Pipeline, PipelineError> {
    Pipeline::open(dir, params.clone(), ModelParams::default()).map(|(p, report)| {
        assert!(report.warnings.is_empty(), "{:?}", report.warnings);
        p
    })
}

/// What the fixture holds.
fn check_contents(pipeline: &Pipeline) -> Vec<LandmarkPredictors> {
    let core = pipeline.core();
    assert_eq!(core.session_count(), 3);
    let sources: Vec<&str> = core
        .completed_sessions()
        .iter()
        .map(|s| s.source.as_str())
        .collect();
    assert_eq!(sources, ["week_00.mcap", "week_01.mcap", "week_02.mcap"]);
    let rows = core.predictors(Sessions::Completed);
    assert_eq!(
        rows.iter().map(|r| r.id).collect::<Vec<_>>(),
        (100..106).collect::<Vec<_>>()
    );
    // Every match of the three drives (`drives`), landmark 105's in the first only.
    assert_eq!(rows.iter().map(|r| r.detections).sum::<u64>(), 370);
    for r in &rows {
        let expected = if r.id == 105 { 1.0 / 3.0 } else { 1.0 };
        assert_eq!(r.empirical_probability, expected, "landmark {}", r.id);
    }
    assert_eq!(pipeline.scored_table().unwrap().summary.session_count, 3);
    rows
}

fn inspect(dir: &Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_map_scorer"))
        .args(["state", "inspect"])
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// The parameters the fixture was built with (not the defaults, so that a restore with
/// the defaults would show).
fn fixture_params() -> CoreParams {
    CoreParams {
        bearing_bin_deg: 2.0,
        trajectory_radius_m: 25.0,
        trail_spacing_m: 0.5,
        ..CoreParams::default()
    }
}

/// The fixture's drives, written by this build into `dir` through `Pipeline` with `params`.
fn write_state(dir: &Path, params: CoreParams) {
    let _ = fs::remove_dir_all(dir);
    let (mut pipeline, _) = Pipeline::open(dir, params, ModelParams::default()).unwrap();
    drives(&mut pipeline, 0..3);
}

/// Every file under `dir`, by its path relative to `dir`, sorted.
fn files_of(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut files = Vec::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(d) = pending.pop() {
        for entry in fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                pending.push(path);
            } else {
                let bytes = fs::read(&path).unwrap();
                files.push((path.strip_prefix(dir).unwrap().to_path_buf(), bytes));
            }
        }
    }
    files.sort();
    files
}

/// The fixture is exactly what this build writes, so a change to the encoding fails here
/// instead of silently making the fixture another format. After a deliberate format
/// change (a new version number: see `map_scorer::store::format`), write it with
/// `MAP_SCORER_WRITE_FIXTURE=1 cargo test --test state_format fixture_is_what`.
#[test]
fn the_fixture_is_what_this_build_writes() {
    let written =
        std::env::temp_dir().join(format!("map_scorer_format_written_{}", std::process::id()));
    write_state(&written, fixture_params());
    if std::env::var_os("MAP_SCORER_WRITE_FIXTURE").is_some() {
        write_state(&fixture(), fixture_params());
    }
    let expected = files_of(&fixture());
    let actual = files_of(&written);
    let names = |f: &[(PathBuf, Vec<u8>)]| f.iter().map(|(p, _)| p.clone()).collect::<Vec<_>>();
    assert_eq!(names(&actual), names(&expected));
    for ((path, a), (_, e)) in actual.iter().zip(&expected) {
        assert!(a == e, "{} differs from the fixture", path.display());
    }
    let marker = fs::read_to_string(fixture().join("state.json")).unwrap();
    assert!(
        marker.contains(&format!(r#""version":{FORMAT_VERSION}"#)),
        "{marker}"
    );
    fs::remove_dir_all(&written).unwrap();
}

/// The fixture opens with its persistence evidence, and restores what the same drives
/// give replayed now, bit for bit.
#[test]
fn the_fixture_opens_with_its_persistence_evidence() {
    let dir = copy_of("evidence");
    let pipeline = open(&dir, &fixture_params()).unwrap();
    check_contents(&pipeline);
    let snapshot = pipeline.scored_table().unwrap();
    let by_id = |id: u64| {
        let i = snapshot.rows.iter().position(|r| r.id == id).unwrap();
        snapshot.persistence[i]
    };
    // 100..104 matched in every scan in reach: present; 105 unmatched in two drives of
    // ~15 scans in reach each: judged vanished, and dropped as such.
    for id in 100..105 {
        assert!(by_id(id).probability > 0.99, "{id}: {:?}", by_id(id));
        assert_eq!(by_id(id).sessions_since_observed, 0);
    }
    assert!(by_id(105).probability < 0.5, "{:?}", by_id(105));
    assert_eq!(by_id(105).sessions_since_observed, 2);
    let i = snapshot.rows.iter().position(|r| r.id == 105).unwrap();
    assert_eq!(
        snapshot.decisions[i],
        map_scorer::selection::Decision::DroppedVanished
    );
    // Two-degree bins: every spanned angle is a multiple of 2.
    assert!(snapshot
        .rows
        .iter()
        .all(|r| r.spanned_angle_deg % 2.0 == 0.0));
    assert!(snapshot.rows.iter().any(|r| r.spanned_angle_deg > 0.0));
    let fresh =
        std::env::temp_dir().join(format!("map_scorer_format_fresh_{}", std::process::id()));
    write_state(&fresh, fixture_params());
    let (again, _) = Pipeline::open(&fresh, fixture_params(), ModelParams::default()).unwrap();
    let now = again.scored_table().unwrap();
    assert_eq!(now.persistence.len(), snapshot.persistence.len());
    for (a, b) in now.persistence.iter().zip(&snapshot.persistence) {
        assert_eq!(a.probability.to_bits(), b.probability.to_bits());
    }
    assert_eq!(
        format!("{:?}", again.core().predictors(Sessions::Completed)),
        format!("{:?}", pipeline.core().predictors(Sessions::Completed))
    );
    fs::remove_dir_all(&dir).unwrap();
    fs::remove_dir_all(&fresh).unwrap();
}

#[test]
fn the_fixture_opens_with_its_recorded_parameters_only() {
    let dir = copy_of("params");
    let e = open(&dir, &CoreParams::default()).unwrap_err();
    assert!(
        matches!(
            e,
            PipelineError::Store(StoreError::ParameterMismatch { .. })
        ),
        "{e}"
    );
    let text = e.to_string();
    for part in [
        "bearing_bin_deg = 2 but 1 is in force",
        "trajectory_radius_m = 25 but 30 is in force",
        "trail_spacing_m = 0.5 but 0.25 is in force",
        "use a new state directory or the recorded value",
    ] {
        assert!(text.contains(part), "{part}: {text}");
    }
    assert!(!text.contains("neighbour_radius_m"), "{text}");
    // Refused, nothing written.
    assert_eq!(files_of(&dir), files_of(&fixture()));
    // Inspect restores with what is recorded.
    let text = inspect(&dir);
    assert!(
        text.contains(&format!("(format {FORMAT_VERSION})")),
        "{text}"
    );
    assert!(
        text.contains("parameters (recorded): bearing_bin_deg = 2, trajectory_radius_m = 25"),
        "{text}"
    );
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_damaged_session_with_bins_of_another_count_is_refused_at_open() {
    let dir = copy_of("damaged");
    // A session file of a 1-degree state dropped into this 2-degree one.
    let other = std::env::temp_dir().join(format!("map_scorer_format_1deg_{}", std::process::id()));
    write_state(&other, CoreParams::default());
    let foreign = fs::read_dir(other.join("sessions"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap();
    fs::copy(
        foreign.path(),
        dir.join("sessions").join(foreign.file_name()),
    )
    .unwrap();
    let text = open(&dir, &fixture_params()).unwrap_err().to_string();
    assert!(
        text.contains("landmark") && text.contains("180 bins in force"),
        "{text}"
    );
    let text = inspect(&dir);
    assert!(text.contains("left out:"), "{text}");
    fs::remove_dir_all(&dir).unwrap();
    fs::remove_dir_all(&other).unwrap();
}

/// A state of an earlier format (or a later one) is refused, writable or read-only, with
/// what to do, and nothing in it is changed.
#[test]
fn a_state_of_another_format_is_refused_saying_what_to_do() {
    for (found, says) in [
        (1, "replay its bags into a new state directory"),
        (
            FORMAT_VERSION - 1,
            "replay its bags into a new state directory",
        ),
        (FORMAT_VERSION + 1, "upgrade map_scorer"),
    ] {
        let dir = copy_of(&format!("v{found}"));
        let marker = fs::read_to_string(dir.join("state.json")).unwrap().replace(
            &format!(r#""version":{FORMAT_VERSION}"#),
            &format!(r#""version":{found}"#),
        );
        fs::write(dir.join("state.json"), &marker).unwrap();
        let before = files_of(&dir);
        let e = open(&dir, &fixture_params()).unwrap_err().to_string();
        assert!(
            e.contains(&format!("format {found}")) && e.contains(says),
            "{found}: {e}"
        );
        let e = StateStore::open_read_only(&dir).unwrap_err().to_string();
        assert!(e.contains(says), "{found}: {e}");
        let out = Command::new(env!("CARGO_BIN_EXE_map_scorer"))
            .args(["state", "inspect"])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(!out.status.success());
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(says),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(files_of(&dir), before, "{found}: nothing changed");
        fs::remove_dir_all(&dir).unwrap();
    }
}

/// The weeks `weeks` of the fixture drives (0..3 are the fixtures').
fn drives(pipeline: &mut Pipeline, weeks: std::ops::Range<i64>) {
    use map_scorer::core::{LandmarkClass, Match, Pose, PriorLandmark, Scan};
    let map: Vec<PriorLandmark> = (0..6u64)
        .map(|i| PriorLandmark {
            id: 100 + i,
            class: if i % 3 == 0 {
                LandmarkClass::Corner
            } else {
                LandmarkClass::Pole
            },
            position: [8.0 * i as f64, if i % 2 == 0 { 5.0 } else { -6.0 }, 0.0],
        })
        .collect();
    pipeline.handle_prior_map(&map).unwrap();
    for week in weeks {
        pipeline
            .begin_source(&format!("week_{week:02}.mcap"))
            .unwrap();
        let start = 1_700_000_000_000_000_000 + week * 604_800_000_000_000;
        for k in 0..100i64 {
            let (stamp, x) = (start + k * 100_000_000, 0.4 * k as f64);
            pipeline
                .handle_pose(Pose {
                    stamp,
                    x,
                    y: 0.0,
                    yaw: 0.0,
                    covariance: None,
                })
                .unwrap();
            if k % 2 == 0 {
                let matches = map
                    .iter()
                    .filter(|l| (l.position[0] - x).hypot(l.position[1]) < 12.5)
                    .filter(|l| l.id != 105 || week == 0)
                    .map(|l| Match {
                        landmark_id: l.id,
                        observed: [l.position[0] - x, l.position[1], 0.0],
                    })
                    .collect();
                pipeline
                    .handle_scan(Scan {
                        stamp,
                        matches,
                        sensor: 0,
                        detections: Vec::new(),
                        frame_only: false,
                    })
                    .unwrap();
            }
        }
        pipeline.end_session().unwrap();
    }
}

/// A state marked with this format can still hold what an earlier build's upgrade kept
/// beside its records (a JSON session, a record of an older layout): refused, saying what
/// to do, never read without those sessions.
#[test]
fn sessions_an_earlier_upgrade_kept_are_refused_not_skipped() {
    let says = "replay the state's bags into a new state directory";
    let dir = copy_of("json_session");
    fs::write(dir.join("sessions/0123456789abcdef.json"), "{}").unwrap();
    let e = open(&dir, &fixture_params()).unwrap_err().to_string();
    assert!(
        e.contains("0123456789abcdef.json") && e.contains(says),
        "{e}"
    );
    fs::remove_dir_all(&dir).unwrap();

    let dir = copy_of("layout_5");
    let record = fs::read_dir(dir.join("sessions"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let mut bytes = fs::read(&record).unwrap();
    // The header's layout number (the CRC covers the payload only).
    bytes[4..8].copy_from_slice(&5u32.to_le_bytes());
    fs::write(&record, bytes).unwrap();
    let e = open(&dir, &fixture_params()).unwrap_err().to_string();
    assert!(e.contains(says), "{e}");
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn inspect_json_prints_the_binary_records() {
    let dir = copy_of("inspect_json");
    let out = Command::new(env!("CARGO_BIN_EXE_map_scorer"))
        .args(["state", "inspect", "--json"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let value: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(value["version"], FORMAT_VERSION);
    assert_eq!(value["parameters"]["bearing_bin_deg"], 2.0);
    let sessions = value["sessions"].as_array().unwrap();
    assert_eq!(sessions.len(), 3);
    assert_eq!(sessions[0]["id"]["source"], "week_00.mcap");
    assert!(sessions[0]["trail"].as_array().unwrap().len() > 10);
    assert!(!sessions[0]["landmarks"].as_array().unwrap().is_empty());
    assert!(!sessions[0]["evidence"].as_array().unwrap().is_empty());
    fs::remove_dir_all(&dir).unwrap();
}
