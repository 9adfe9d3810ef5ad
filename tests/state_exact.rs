//! Exact is the rule of the binary records: a core restored from a stored state holds the
//! same bits as the core that lived through the sessions (predictors, labels, persistence,
//! the coverage floor's inputs), whatever the encoding did to the floats.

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
                core.handle_scan(Scan { stamp, matches });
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
    for r in core.predictors(false) {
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
    for p in core.persistence(&PersistenceParams::default(), false) {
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
