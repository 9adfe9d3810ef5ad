//! Every state format ever written opens with this build: one committed fixture state per
//! version under `tests/fixtures/state_vN/`, each written by the build of its time through
//! `Pipeline` (three drives of 100 poses past six landmarks, 105 seen in the first drive
//! only), and a test per version that opens a copy (opening upgrades) and checks what it
//! holds. A new format version adds its fixture and its test here.

use map_scorer::core::{CoreParams, LandmarkPredictors};
use map_scorer::model::ModelParams;
use map_scorer::pipeline::{Pipeline, PipelineError};
use map_scorer::store::{RecordedParams, StateStore, StoreError, FORMAT_VERSION};
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

fn fixture(version: u32) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("tests/fixtures/state_v{version}"))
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

/// A fresh copy of the fixture of `version`.
fn copy_of(version: u32, name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("map_scorer_formats_{name}_{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    copy_dir(&fixture(version), &dir);
    dir
}

fn open(dir: &Path, params: &CoreParams) -> Result<Pipeline, PipelineError> {
    Pipeline::open(dir, params.clone(), ModelParams::default()).map(|(p, report)| {
        assert!(report.warnings.is_empty(), "{:?}", report.warnings);
        p
    })
}

/// What both fixtures hold, whatever the parameters they were built with.
fn check_contents(pipeline: &Pipeline) -> Vec<LandmarkPredictors> {
    let core = pipeline.core();
    assert_eq!(core.session_count(), 3);
    let sources: Vec<&str> = core
        .completed_sessions()
        .iter()
        .map(|s| s.source.as_str())
        .collect();
    assert_eq!(sources, ["week_00.mcap", "week_01.mcap", "week_02.mcap"]);
    let rows = core.predictors(false);
    assert_eq!(
        rows.iter().map(|r| r.id).collect::<Vec<_>>(),
        (100..106).collect::<Vec<_>>()
    );
    assert_eq!(
        rows.iter().map(|r| r.detections).sum::<u64>(),
        136 + 122 + 122
    );
    for r in &rows {
        let expected = if r.id == 105 { 1.0 / 3.0 } else { 1.0 };
        assert_eq!(r.empirical_probability, expected, "landmark {}", r.id);
    }
    assert_eq!(pipeline.snapshot().unwrap().summary.session_count, 3);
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

#[test]
fn every_format_version_has_a_fixture() {
    for version in 1..=FORMAT_VERSION {
        let marker = fs::read_to_string(fixture(version).join("state.json")).unwrap();
        assert!(
            marker.contains(&format!(r#""version":{version}"#)),
            "version {version}: {marker}"
        );
    }
}

#[test]
fn format_1_is_upgraded_once_recording_the_values_in_force() {
    let dir = copy_of(1, "v1");
    let defaults = CoreParams::default();
    let (pipeline, report) =
        Pipeline::open(&dir, defaults.clone(), ModelParams::default()).unwrap();
    assert_eq!(report.upgraded_from, Some(1));
    assert_eq!(report.warnings.len(), 1, "{:?}", report.warnings);
    let warning = &report.warnings[0];
    assert!(
        warning.contains("format 1")
            && warning.contains(&format!("upgraded to format {FORMAT_VERSION}"))
            && warning.contains("bearing_bin_deg = 1")
            && warning.contains("match_pose_tolerance_s = 0.2"),
        "{warning}"
    );
    let rows = check_contents(&pipeline);
    assert!(rows.iter().all(|r| r.spanned_angle_deg.fract() == 0.0));
    assert_eq!(pipeline.store().format_version(), FORMAT_VERSION);
    drop(pipeline);

    // On disk now: the current format with the defaults; the second open says nothing.
    let (store, _) = StateStore::open_read_only(&dir).unwrap();
    assert_eq!(store.format_version(), FORMAT_VERSION);
    assert_eq!(
        store.recorded_parameters(),
        Some(&RecordedParams::from_core(&defaults))
    );
    let (again, report) = Pipeline::open(&dir, defaults.clone(), ModelParams::default()).unwrap();
    assert_eq!((report.upgraded_from, report.warnings.len()), (None, 0));
    assert_eq!(check_contents(&again), rows);
    drop(again);

    // And from now on it opens only with those values.
    let other = CoreParams {
        observe_gap_s: 3.0,
        ..defaults
    };
    let e = open(&dir, &other).unwrap_err().to_string();
    assert!(e.contains("observe_gap_s = 2 but 3 is in force"), "{e}");
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn format_1_opened_with_bins_it_was_not_built_with_is_refused_not_upgraded() {
    let dir = copy_of(1, "v1_bins");
    let coarse = CoreParams {
        bearing_bin_deg: 2.0,
        ..CoreParams::default()
    };
    let e = open(&dir, &coarse).unwrap_err();
    assert!(
        matches!(e, PipelineError::Store(StoreError::Bins { .. })),
        "{e}"
    );
    let text = e.to_string();
    assert!(
        text.contains("records no parameters") && text.contains("bearing_bin_deg than 2"),
        "{text}"
    );
    assert_eq!(
        fs::read(dir.join("state.json")).unwrap(),
        fs::read(fixture(1).join("state.json")).unwrap(),
        "still format 1"
    );
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn inspect_shows_format_1_with_the_defaults_assumed_and_upgrades_nothing() {
    let dir = copy_of(1, "v1_inspect");
    let text = inspect(&dir);
    assert!(text.contains("(format 1)"), "{text}");
    assert!(
        text.contains("none recorded")
            && text.contains("assumed the defaults: bearing_bin_deg = 1"),
        "{text}"
    );
    assert!(text.contains("sessions: 3"), "{text}");
    assert_eq!(
        fs::read(dir.join("state.json")).unwrap(),
        fs::read(fixture(1).join("state.json")).unwrap(),
        "inspect opens read-only"
    );
    fs::remove_dir_all(&dir).unwrap();
}

/// The parameters the format-2 fixture was built with (not the defaults, so that a
/// restore with the defaults would show).
fn v2_params() -> CoreParams {
    CoreParams {
        bearing_bin_deg: 2.0,
        trajectory_radius_m: 25.0,
        trail_spacing_m: 0.5,
        ..CoreParams::default()
    }
}

#[test]
fn format_2_opens_with_its_recorded_parameters_only() {
    let dir = copy_of(2, "v2");
    let text = inspect(&dir);
    assert!(text.contains("(format 2)"), "{text}");
    let (pipeline, report) = Pipeline::open(&dir, v2_params(), ModelParams::default()).unwrap();
    // Upgraded to 3: its sessions hold no persistence evidence, so none is estimated.
    assert_eq!(report.upgraded_from, Some(2));
    assert_eq!(report.warnings.len(), 1, "{:?}", report.warnings);
    assert!(
        report.warnings[0].contains("3 stored session(s) hold no persistence evidence"),
        "{:?}",
        report.warnings
    );
    let rows = check_contents(&pipeline);
    let snapshot = pipeline.snapshot().unwrap();
    assert!(snapshot
        .persistence
        .iter()
        .all(|p| p.probability.is_nan() && p.sessions_since_observed == 0));
    // Two-degree bins: every spanned angle is a multiple of 2.
    assert!(rows.iter().all(|r| r.spanned_angle_deg % 2.0 == 0.0));
    assert!(rows.iter().any(|r| r.spanned_angle_deg > 0.0));
    drop(pipeline);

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

    // Inspect restores with what is recorded: the same table the pipeline restored.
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
    let dir = copy_of(2, "v2_damaged");
    // A session file from a 1-degree state dropped into this 2-degree one.
    let foreign = fs::read_dir(fixture(1).join("sessions"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap();
    fs::copy(
        foreign.path(),
        dir.join("sessions").join(foreign.file_name()),
    )
    .unwrap();
    let text = open(&dir, &v2_params()).unwrap_err().to_string();
    assert!(
        text.contains("landmark") && text.contains("180 bins in force"),
        "{text}"
    );
    let text = inspect(&dir);
    assert!(text.contains("left out:"), "{text}");
    fs::remove_dir_all(&dir).unwrap();
}

/// The drives of the format-3 fixture: three weekly drives of 100 poses at 10 Hz along
/// y = 0 (0.4 m apart), a scan with every other pose matching each landmark within 12.5 m;
/// landmark 105 is matched in the first drive only (in reach in all three).
fn v3_drives(pipeline: &mut Pipeline) {
    drives(pipeline, 0..3);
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
                pipeline.handle_scan(Scan { stamp, matches }).unwrap();
            }
        }
        pipeline.end_session().unwrap();
    }
}

/// The drives of `v3_drives`, written by this build into `dir` through `Pipeline`.
fn write_state(dir: &Path) {
    let _ = fs::remove_dir_all(dir);
    let (mut pipeline, _) = Pipeline::open(dir, v2_params(), ModelParams::default()).unwrap();
    v3_drives(&mut pipeline);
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

/// The fixture of the current format is exactly what this build writes, so a change to
/// the encoding that keeps the version number fails here instead of silently making
/// the fixture a different format. After a deliberate new format version (add its
/// fixture; the older ones stay frozen), write it with
/// `MAP_SCORER_WRITE_FIXTURE=1 cargo test --test state_formats current_formats_fixture`.
#[test]
fn the_current_formats_fixture_is_what_this_build_writes() {
    let written =
        std::env::temp_dir().join(format!("map_scorer_formats_current_{}", std::process::id()));
    write_state(&written);
    if std::env::var_os("MAP_SCORER_WRITE_FIXTURE").is_some() {
        write_state(&fixture(FORMAT_VERSION));
    }
    let expected = files_of(&fixture(FORMAT_VERSION));
    let actual = files_of(&written);
    let names = |f: &[(PathBuf, Vec<u8>)]| f.iter().map(|(p, _)| p.clone()).collect::<Vec<_>>();
    assert_eq!(names(&actual), names(&expected));
    for ((path, a), (_, e)) in actual.iter().zip(&expected) {
        assert!(a == e, "{} differs from the fixture", path.display());
    }
}

#[test]
fn format_3_opens_as_it_is_with_its_persistence_evidence() {
    format_3_or_4_opens_with_its_persistence_evidence(3);
}

#[test]
fn format_4_opens_as_it_is_with_its_persistence_evidence() {
    format_3_or_4_opens_with_its_persistence_evidence(4);
}

#[test]
fn format_5_opens_as_it_is_with_its_persistence_evidence() {
    format_3_or_4_opens_with_its_persistence_evidence(5);
}

#[test]
fn format_6_opens_as_it_is_with_its_persistence_evidence() {
    format_3_or_4_opens_with_its_persistence_evidence(6);
}

/// Format 5's records hold ranges as the drives gave them, format 6's as the core keeps
/// them now (multiples of 2^-10 m): each restores what it holds, bit for bit, and a state
/// of both (an old state driven on) keeps the old ranges exactly beside the new.
#[test]
fn format_5_ranges_read_as_stored_and_format_6_ranges_are_quanta() {
    let ranges = |version: u32| -> Vec<f32> {
        let (store, _) = StateStore::open_read_only(fixture(version)).unwrap();
        store
            .sessions()
            .unwrap()
            .iter()
            .flat_map(|s| s.landmarks.iter())
            .flat_map(|(_, acc)| acc.detected.iter().map(|(_, r)| r))
            .collect()
    };
    let on_grid = |r: &f32| (*r as f64 * 1024.0).fract() == 0.0;
    let (old, new) = (ranges(5), ranges(6));
    assert!(!old.is_empty() && old.len() == new.len());
    assert!(old.iter().filter(|r| !on_grid(r)).count() > old.len() / 2);
    assert!(new.iter().all(on_grid));
    // Each within half a quantum of the range it was before.
    for (a, b) in old.iter().zip(&new) {
        assert!((a - b).abs() <= 0.5 / 1024.0 + 1e-6, "{a} -> {b}");
    }
    // Format 5 driven on: its sessions stay as stored, bit for bit, beside a new one in
    // layout 6, and the state restores the core that drove it.
    let dir = copy_of(5, "v5_driven_on");
    let (mut pipeline, report) = Pipeline::open(&dir, v2_params(), ModelParams::default()).unwrap();
    assert_eq!(report.upgraded_from, Some(5));
    drives(&mut pipeline, 3..4);
    let in_memory = format!("{:?}", pipeline.core().predictors(false));
    drop(pipeline);
    let bits = |sessions: &[map_scorer::core::SessionRecord]| -> Vec<(String, Vec<u32>)> {
        sessions
            .iter()
            .map(|s| {
                let ranges = s.landmarks.iter().flat_map(|(_, a)| a.detected.iter());
                (
                    s.id.source.clone(),
                    ranges.map(|(_, r)| r.to_bits()).collect(),
                )
            })
            .collect()
    };
    let (old_store, _) = StateStore::open_read_only(fixture(5)).unwrap();
    let (store, _) = StateStore::open_read_only(&dir).unwrap();
    assert_eq!(store.format_version(), FORMAT_VERSION);
    let now = bits(&store.sessions().unwrap());
    assert_eq!(now[..3], bits(&old_store.sessions().unwrap())[..]);
    assert_eq!(now[3].0, "week_03.mcap");
    assert!(now[3].1.iter().all(|&r| on_grid(&f32::from_bits(r))));
    let record = fs::read_dir(dir.join("sessions"))
        .unwrap()
        .map(|e| fs::read(e.unwrap().path()).unwrap())
        .find(|b| b[4..8] == 6u32.to_le_bytes())
        .expect("one record of layout 6");
    let decoded = map_scorer::store::record::decode(&record).unwrap();
    assert_eq!(decoded.id.source, "week_03.mcap");
    assert_eq!(
        format!("{:?}", restored_core(&dir).predictors(false)),
        in_memory
    );
    fs::remove_dir_all(&dir).unwrap();
}

/// Format 3 (JSON records) is upgraded to 4 by a marker write that assumes nothing (its
/// records stay JSON and read as they are), so it says nothing; both hold the evidence.
fn format_3_or_4_opens_with_its_persistence_evidence(version: u32) {
    let dir = copy_of(version, &format!("v{version}"));
    let (pipeline, report) = Pipeline::open(&dir, v2_params(), ModelParams::default()).unwrap();
    assert_eq!(
        report.upgraded_from,
        (version < FORMAT_VERSION).then_some(version)
    );
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);
    let core = pipeline.core();
    assert_eq!(core.session_count(), 3);
    let snapshot = pipeline.snapshot().unwrap();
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
    // The same from the fixture's files as from the drives replayed now.
    let fresh = std::env::temp_dir().join(format!(
        "map_scorer_formats_v{version}_fresh_{}",
        std::process::id()
    ));
    let _ = fs::remove_dir_all(&fresh);
    let (mut again, _) = Pipeline::open(&fresh, v2_params(), ModelParams::default()).unwrap();
    v3_drives(&mut again);
    let now = again.snapshot().unwrap();
    assert_eq!(now.persistence.len(), snapshot.persistence.len());
    for (a, b) in now.persistence.iter().zip(&snapshot.persistence) {
        assert_eq!(a.probability.to_bits(), b.probability.to_bits());
    }
    fs::remove_dir_all(&dir).unwrap();
    fs::remove_dir_all(&fresh).unwrap();
}

/// The core a state restores.
fn restored_core(dir: &Path) -> map_scorer::core::Core {
    let (store, _) = StateStore::open_read_only(dir).unwrap();
    map_scorer::pipeline::restore_core(
        &CoreParams::default(),
        store.recorded_parameters(),
        store.landmarks().unwrap().unwrap(),
        &store.sessions().unwrap(),
    )
    .unwrap()
}

/// The core a state restores, as text with every float's bits (Debug prints them exactly).
fn restored(dir: &Path) -> String {
    let core = restored_core(dir);
    let persistence: Vec<u64> = core
        .persistence(&Default::default(), false)
        .iter()
        .map(|p| p.probability.to_bits())
        .collect();
    format!(
        "{:?} {:?} {:?} {:?} {:?} {persistence:?}",
        core.predictors(false),
        core.totals(),
        core.trail_cells(),
        (0..=64)
            .map(|r| core.recently_matched(r))
            .collect::<Vec<_>>(),
        core.completed_sessions()
    )
}

#[test]
fn state_upgrade_rewrites_older_sessions_as_records_restoring_the_same_core() {
    for version in [2, 3] {
        let dir = copy_of(version, &format!("upgrade_v{version}"));
        let before = restored(&dir);
        let out = Command::new(env!("CARGO_BIN_EXE_map_scorer"))
            .args(["state", "upgrade"])
            .arg(&dir)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            text.contains(&format!("format {version} -> {FORMAT_VERSION}"))
                && text.contains("3 JSON session file(s) rewritten"),
            "{text}"
        );
        let names: Vec<String> = fs::read_dir(dir.join("sessions"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names.len(), 3, "{names:?}");
        assert!(names.iter().all(|n| n.ends_with(".rec")), "{names:?}");
        assert_eq!(restored(&dir), before, "format {version}");
        let (store, _) = StateStore::open_read_only(&dir).unwrap();
        assert_eq!(store.format_version(), FORMAT_VERSION);
        // Interrupted between a record and the removal of its JSON file: still one
        // session each, and the next upgrade tidies up.
        let json = fixture(version).join("sessions");
        let first = fs::read_dir(&json).unwrap().next().unwrap().unwrap();
        fs::copy(first.path(), dir.join("sessions").join(first.file_name())).unwrap();
        assert_eq!(store.sessions().unwrap().len(), 3);
        assert_eq!(restored(&dir), before);
        let out = Command::new(env!("CARGO_BIN_EXE_map_scorer"))
            .args(["state", "upgrade"])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(out.status.success());
        assert_eq!(fs::read_dir(dir.join("sessions")).unwrap().count(), 3);
        fs::remove_dir_all(&dir).unwrap();
    }
}

#[test]
fn inspect_json_prints_the_binary_records() {
    let dir = copy_of(FORMAT_VERSION, "inspect_json");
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
