//! Exact is the rule of the binary records: a core restored from a stored state holds the
//! same bits as the core that lived through the sessions (predictors, labels, persistence,
//! the coverage floor's inputs), whatever the encoding did to the floats.

use map_scorer::core::Sessions;
use map_scorer::core::{
    Core, CoreOutput, CoreParams, LandmarkClass, Match, Pose, PriorLandmark, Scan, SessionRecord,
};
use map_scorer::model::persistence::PersistenceParams;
use map_scorer::rng::Rng;
use map_scorer::store::{RecordedParams, StateStore};
use std::fs;

/// Drives of a loop with straight stretches and arcs past 300 landmarks, matched with
/// misses, from a seeded generator: what the core keeps of them in memory, and the records.
fn live_core(params: &CoreParams) -> (Core, Vec<SessionRecord>) {
    let mut rng = Rng::new(5);
    let map: Vec<PriorLandmark> = (0..300u64)
        .map(|i| {
            let a = i as f64 / 300.0 * std::f64::consts::TAU;
            let r = 80.0 + rng.range(-15.0, 15.0);
            PriorLandmark {
                id: 1000 + i * 3,
                class: if i % 2 == 0 {
                    LandmarkClass::Pole
                } else {
                    LandmarkClass::Corner
                },
                position: [r * a.cos(), 0.6 * r * a.sin(), 0.0],
            }
        })
        .collect();
    let mut core = Core::new(params.clone()).unwrap();
    core.handle_prior_map(&map);
    let mut records = Vec::new();
    for session in 0..5i64 {
        core.set_source(format!("drive_{session}.mcap"));
        let start = 1_700_000_000_000_000_000 + session * 86_400_000_000_000;
        let lateral = rng.range(-1.0, 1.0);
        for k in 0..3000i64 {
            let stamp = start + k * 20_000_000;
            let a = k as f64 / 3000.0 * std::f64::consts::TAU * 1.5;
            let (x, y) = ((80.0 + lateral) * a.cos(), 0.6 * (80.0 + lateral) * a.sin());
            core.handle_pose(Pose {
                stamp,
                x,
                y,
                yaw: a + std::f64::consts::FRAC_PI_2,
                covariance: None,
            });
            if k % 5 == 0 {
                let matches = map
                    .iter()
                    .filter(|l| (l.position[0] - x).hypot(l.position[1] - y) < 25.0)
                    .filter(|l| (l.id % 7 != session as u64) && rng.range(0.0, 1.0) < 0.7)
                    .map(|l| Match {
                        landmark_id: l.id,
                        observed: [l.position[0] - x, l.position[1] - y, 0.0],
                    })
                    .collect();
                core.handle_scan(Scan {
                    stamp,
                    matches,
                    sensor: 0,
                    detections: Vec::new(),
                    frame_only: false,
                });
            }
        }
        core.end_session();
        while let Some(output) = core.poll_output() {
            if let CoreOutput::SessionCompleted(record) = output {
                records.push(record);
            }
        }
    }
    assert_eq!(records.len(), 5);
    (core, records)
}

/// Everything a restore derives, as bits.
fn fingerprint(core: &Core) -> Vec<String> {
    let mut out = Vec::new();
    for r in core.predictors(Sessions::Completed) {
        out.push(format!(
            "{} {:?} {:?} {} {} {:x} {:x} {:x} {:x} {:x} {:x} {:x} {} {} {:x}",
            r.id,
            r.class,
            r.position.map(f64::to_bits),
            r.in_latest_map,
            r.detections,
            r.spanned_angle_deg.to_bits(),
            r.track_length_m.to_bits(),
            r.detection_area_m2.to_bits(),
            r.possible_spanned_angle_deg.to_bits(),
            r.concentration_ratio.to_bits(),
            r.cr_x_detections.to_bits(),
            r.distance_observed_m.to_bits(),
            r.sessions_observed,
            r.sessions_exposed,
            r.empirical_probability.to_bits(),
        ));
    }
    for p in core.persistence(&PersistenceParams::default(), Sessions::Completed) {
        out.push(format!(
            "persistence {:x} {}",
            p.probability.to_bits(),
            p.sessions_since_observed
        ));
    }
    for r in 0..=64 {
        out.push(format!("recent {r} {:?}", core.recently_matched(r)));
    }
    out.push(format!("cells {:?}", core.trail_cells()));
    out.push(format!("quality {:?}", core.quality_total()));
    out.push(format!(
        "sessions {} {:?}",
        core.session_count(),
        core.completed_sessions()
    ));
    out.push(format!("totals {:?}", core.totals()));
    out
}

#[test]
fn a_core_restored_from_stored_records_is_the_live_core_bit_for_bit() {
    let params = CoreParams::default();
    let (live, records) = live_core(&params);
    let dir = std::env::temp_dir().join(format!("map_scorer_exact_{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    let (store, _) = StateStore::open(&dir, &RecordedParams::from_core(&params)).unwrap();
    store.save_landmarks(live.landmarks()).unwrap();
    for record in &records {
        let path = store.save_session(record).unwrap();
        assert_eq!(path.extension().unwrap(), "rec");
    }
    let (store, _) = StateStore::open_read_only(&dir).unwrap();
    let stored = store.sessions().unwrap();
    // The records themselves, float bits included (Debug prints every f32/f64 exactly).
    assert_eq!(format!("{stored:?}"), format!("{records:?}"));
    let restored = map_scorer::pipeline::restore_core(
        &CoreParams::default(),
        store.recorded_parameters(),
        store.landmarks().unwrap().unwrap(),
        &stored,
    )
    .unwrap();
    let (want, got) = (fingerprint(&live), fingerprint(&restored));
    assert_eq!(want.len(), got.len());
    for (w, g) in want.iter().zip(&got) {
        assert_eq!(w, g);
    }
    assert!(live.totals().iter().any(|a| a.detected.len() > 5));
    fs::remove_dir_all(&dir).unwrap();
}

/// The merged state, field for field (Debug prints every float exactly).
fn merged(core: &Core) -> String {
    format!("{:?}", core.merged())
}

fn snapshot_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("map_scorer_snap_{name}_{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    dir
}

fn restore(store: &StateStore, write: bool) -> (Core, Vec<String>) {
    map_scorer::pipeline::restore_stored(&CoreParams::default(), store, write).unwrap()
}

fn assert_same(a: &Core, b: &Core) {
    let (fa, fb) = (fingerprint(a), fingerprint(b));
    assert_eq!(fa.len(), fb.len());
    for (x, y) in fa.iter().zip(&fb) {
        assert_eq!(x, y);
    }
    assert_eq!(merged(a), merged(b));
}

/// A snapshot of sessions 0, 2 and 4, then sessions 1 and 3 (older than the newest covered
/// one): the core is the full restore's, and the live one's, bit for bit.
#[test]
fn a_snapshot_plus_the_sessions_since_is_the_full_restore_bit_for_bit() {
    let params = CoreParams::default();
    let (live, records) = live_core(&params);
    let dir = snapshot_dir("exact");
    let (store, _) = StateStore::open(&dir, &RecordedParams::from_core(&params)).unwrap();
    store.save_landmarks(live.landmarks()).unwrap();
    for k in [0, 2, 4] {
        store.save_session(&records[k]).unwrap();
    }
    let ids: Vec<u64> = live.landmarks().iter().map(|l| l.id).collect();
    assert!(store
        .load_for_restore(&ids, true)
        .unwrap()
        .snapshot
        .is_none());
    let (_, warnings) = restore(&store, true);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert!(
        store.snapshot_path().exists(),
        "a missing snapshot is written"
    );
    for k in [1, 3] {
        store.save_session(&records[k]).unwrap();
    }
    let loaded = store.load_for_restore(&ids, true).unwrap();
    assert!(loaded.snapshot.is_some() && loaded.ignored.is_none());
    assert_eq!(
        loaded.sessions.len(),
        2,
        "only the sessions since are decoded"
    );
    let (from_snapshot, warnings) = restore(&store, false);
    assert!(warnings.is_empty(), "{warnings:?}");
    let full = map_scorer::pipeline::restore_core(
        &params,
        store.recorded_parameters(),
        store.landmarks().unwrap().unwrap(),
        &store.sessions().unwrap(),
    )
    .unwrap();
    assert_same(&from_snapshot, &full);
    assert_same(&from_snapshot, &live);
    fs::remove_dir_all(&dir).unwrap();
}

/// Every way a snapshot stops holding: it is ignored with a warning, the core rebuilt from
/// the sessions (the full restore's), and a writable open writes a good one again.
#[test]
fn a_stale_or_damaged_snapshot_is_ignored_and_rebuilt() {
    let params = CoreParams::default();
    let (live, records) = live_core(&params);
    type Spoil = fn(&StateStore, &[SessionRecord]);
    let cases: [(&str, Spoil, &str); 6] = [
        (
            "removed",
            |store, records| fs::remove_file(store.session_path(&records[1].id)).unwrap(),
            "gone",
        ),
        (
            "replaced",
            |store, records| {
                let mut other = records[2].clone();
                other.distance_m += 1.0;
                let path = store.session_path(&other.id);
                fs::write(&path, map_scorer::store::record::encode(&other)).unwrap();
            },
            "changed",
        ),
        (
            "flipped",
            |store, _| {
                let path = store.snapshot_path();
                let mut bytes = fs::read(&path).unwrap();
                let at = bytes.len() / 2;
                bytes[at] ^= 0x04;
                fs::write(&path, bytes).unwrap();
            },
            "checksum",
        ),
        (
            "truncated",
            |store, _| {
                let path = store.snapshot_path();
                let bytes = fs::read(&path).unwrap();
                fs::write(&path, &bytes[..bytes.len() - 100]).unwrap();
            },
            "truncated",
        ),
        (
            "foreign",
            |store, _| fs::write(store.snapshot_path(), b"{}").unwrap(),
            "damaged",
        ),
        (
            "other table",
            |store, _| {
                let mut landmarks = store.landmarks().unwrap().unwrap();
                landmarks.swap(0, 1);
                store.save_landmarks(&landmarks).unwrap();
            },
            "landmark table",
        ),
    ];
    for (name, spoil, reason) in cases {
        let dir = snapshot_dir(&name.replace(' ', "_"));
        let (store, _) = StateStore::open(&dir, &RecordedParams::from_core(&params)).unwrap();
        store.save_landmarks(live.landmarks()).unwrap();
        for record in &records[..4] {
            store.save_session(record).unwrap();
        }
        restore(&store, true);
        let written = fs::read(store.snapshot_path()).unwrap();
        spoil(&store, &records);
        // And a session added since (which alone would not make it stale).
        store.save_session(&records[4]).unwrap();
        let full = || {
            map_scorer::pipeline::restore_core(
                &params,
                store.recorded_parameters(),
                store.landmarks().unwrap().unwrap(),
                &store.sessions().unwrap(),
            )
            .unwrap()
        };
        let before = fs::read(store.snapshot_path()).unwrap();
        let (core, warnings) = restore(&store, false);
        assert!(
            warnings.len() == 1 && warnings[0].contains("ignored") && warnings[0].contains(reason),
            "{name}: {warnings:?}"
        );
        assert_same(&core, &full());
        assert_eq!(
            fs::read(store.snapshot_path()).unwrap(),
            before,
            "{name}: a read-only restore writes nothing"
        );
        let (core, warnings) = restore(&store, true);
        assert_eq!(warnings.len(), 1, "{name}: {warnings:?}");
        assert_same(&core, &full());
        assert_ne!(fs::read(store.snapshot_path()).unwrap(), written, "{name}");
        let (core, warnings) = restore(&store, false);
        assert!(warnings.is_empty(), "{name}: rebuilt, {warnings:?}");
        assert_same(&core, &full());
        fs::remove_dir_all(&dir).unwrap();
    }
}

/// Two vehicles' drives of one name and start are two sessions: stored under their own
/// names, restored in session order (stamp, source, vehicle), and through the snapshot
/// (whose keys carry the vehicle) bit for bit the full restore. The vehicle in force is
/// the one a live session records.
#[test]
fn two_vehicles_drives_of_one_name_and_start_stay_two_sessions_through_the_snapshot() {
    let params = CoreParams {
        vehicle_id: "car_a".into(),
        ..CoreParams::default()
    };
    let (live, records) = live_core(&params);
    assert!(records.iter().all(|r| r.id.vehicle == "car_a"));
    let dir = snapshot_dir("vehicles");
    let (store, _) = StateStore::open(&dir, &RecordedParams::from_core(&params)).unwrap();
    store.save_landmarks(live.landmarks()).unwrap();
    for vehicle in ["car_b", "", "car_a"] {
        for r in &records[..3] {
            let mut r = r.clone();
            r.id.vehicle = vehicle.into();
            store.save_session(&r).unwrap();
        }
    }
    assert_eq!(fs::read_dir(dir.join("sessions")).unwrap().count(), 9);
    let stored = store.sessions().unwrap();
    let order: Vec<(&str, &str)> = stored
        .iter()
        .map(|s| (s.id.source.as_str(), s.id.vehicle.as_str()))
        .collect();
    assert_eq!(
        order[..3],
        [
            ("drive_0.mcap", ""),
            ("drive_0.mcap", "car_a"),
            ("drive_0.mcap", "car_b")
        ]
    );
    let (full, warnings) = restore(&store, true);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert_eq!(full.session_count(), 9);
    assert!(store.snapshot_path().exists());
    let ids: Vec<u64> = live.landmarks().iter().map(|l| l.id).collect();
    let loaded = store.load_for_restore(&ids, true).unwrap();
    assert!(loaded.snapshot.is_some() && loaded.ignored.is_none());
    assert!(loaded.sessions.is_empty(), "the snapshot covers all nine");
    let (from_snapshot, _) = restore(&store, false);
    assert_same(&from_snapshot, &full);
    assert_eq!(from_snapshot.completed_sessions().len(), 9);
    fs::remove_dir_all(&dir).unwrap();
}
