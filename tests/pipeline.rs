//! The session-end work through the pipeline: persist, refit, score, select; and a restart
//! that gives the same scores bit for bit.

use map_scorer::core::Sessions;
use map_scorer::core::{
    ActiveMap, CoreParams, LandmarkClass, LandmarkPredictors, Match, Pose, PriorLandmark, Scan,
};
use map_scorer::model::ModelParams;
use map_scorer::pipeline::{Pipeline, PruneRequest};
use map_scorer::selection::modes::PruneMode;

fn mode(mode: PruneMode) -> PruneRequest {
    PruneRequest {
        mode: Some(mode),
        ..Default::default()
    }
}

fn world() -> Vec<PriorLandmark> {
    (0..90u64)
        .map(|i| PriorLandmark {
            id: 1000 + i,
            class: if i % 3 == 0 {
                LandmarkClass::Corner
            } else {
                LandmarkClass::Pole
            },
            position: [
                i as f64 * 6.0,
                if i % 2 == 0 { 6.0 } else { -7.0 } + (i % 5) as f64,
                0.0,
            ],
        })
        .collect()
}

/// Landmarks 1000..1059 persist; 1060..1089 are transient: seen only in session 0.
fn drive(pipeline: &mut Pipeline, session: u64) {
    drive_on(pipeline, session, None);
}

/// A drive whose localiser has loaded only `loaded` (all when None): it matches nothing else.
fn drive_on(pipeline: &mut Pipeline, session: u64, loaded: Option<&[u64]>) {
    pipeline.begin_source(&format!("drive_{session}")).unwrap();
    let map = world();
    let start = session as i64 * 10_000_000_000_000;
    for k in 0..1100i64 {
        let stamp = start + k * 50_000_000;
        let x = k as f64 * 0.5;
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
                .filter(|l| (l.position[0] - x).abs() < 18.0)
                .filter(|l| l.id < 1060 || session == 0)
                .filter(|l| !(l.id + k as u64 + session).is_multiple_of(4))
                .filter(|l| loaded.is_none_or(|ids| ids.contains(&l.id)))
                .map(|l| Match {
                    landmark_id: l.id,
                    observed: [0.0; 3],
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

#[test]
fn sessions_refit_score_select_and_survive_a_restart() {
    let dir = std::env::temp_dir().join(format!("map_scorer_pipeline_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (mut pipeline, _) =
        Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
    pipeline.handle_prior_map(&world()).unwrap();
    for session in 0..6 {
        drive(&mut pipeline, session);
        assert_eq!(pipeline.take_completed().len(), 1);
    }
    let snapshot = pipeline.scored_table().unwrap().clone();
    assert_eq!(snapshot.summary.session_count, 6);
    assert!(snapshot.summary.r_squared > 0.5, "{:?}", snapshot.summary);
    assert!(snapshot.scores.iter().all(|s| s.is_finite()));
    let score_of =
        |id: u64| snapshot.scores[snapshot.rows.iter().position(|r| r.id == id).unwrap()];
    let persistent: f64 = (1005..1055).map(score_of).sum::<f64>() / 50.0;
    let transient: f64 = (1062..1088).map(score_of).sum::<f64>() / 26.0;
    assert!(
        persistent > transient + 0.3,
        "persistent {persistent}, transient {transient}"
    );
    // Every transient landmark is dropped by the auto selection, most persistent ones kept.
    let kept = |id: u64| snapshot.kept[snapshot.rows.iter().position(|r| r.id == id).unwrap()];
    assert!(
        (1062..1088).all(|id| !kept(id)),
        "{}",
        snapshot.summary.selection
    );
    assert!(
        (1005..1055).filter(|&id| kept(id)).count() >= 45,
        "{}",
        snapshot.summary.selection
    );
    // A prune mode becomes the selection in force; a refused request changes nothing.
    // (The budget's 10 by score, and what the coverage floor re-admits beside them.)
    let budget = pipeline.prune(&mode(PruneMode::KeepCount(10))).unwrap();
    let by_score = |s: &map_scorer::pipeline::ScoredTable| {
        s.decisions
            .iter()
            .filter(|d| **d == map_scorer::selection::Decision::KeptScore)
            .count()
    };
    assert_eq!(by_score(budget), 10);
    let budget_kept = budget.kept.iter().filter(|k| **k).count();
    assert_eq!(budget.scores, snapshot.scores, "the same scores");
    assert!(pipeline.prune(&mode(PruneMode::DropFraction(1.5))).is_err());
    assert_eq!(pipeline.selection_in_force().mode, PruneMode::KeepCount(10));
    drop(pipeline);

    // A restart restores the same state and the same scores, bit for bit.
    let (again, report) =
        Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
    assert!(report.interrupted.is_none());
    let restored = again.scored_table().unwrap();
    assert_eq!(restored.rows, snapshot.rows);
    assert_eq!(
        restored
            .scores
            .iter()
            .map(|s| s.to_bits())
            .collect::<Vec<_>>(),
        snapshot
            .scores
            .iter()
            .map(|s| s.to_bits())
            .collect::<Vec<_>>()
    );
    let stored: serde_json::Value = again.store().model().unwrap().unwrap();
    assert_eq!(stored["summary"]["session_count"], 6);
    // ... and the selection in force sticks across it.
    assert_eq!(again.selection_in_force().mode, PruneMode::KeepCount(10));
    assert_eq!(by_score(restored), 10);
    assert_eq!(restored.kept.iter().filter(|k| **k).count(), budget_kept);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_first_session_too_small_to_fit_falls_back_and_stores_cleanly() {
    let dir =
        std::env::temp_dir().join(format!("map_scorer_pipeline_small_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (mut pipeline, _) =
        Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
    pipeline.handle_prior_map(&world()[..5]).unwrap();
    drive(&mut pipeline, 1);
    let snapshot = pipeline.scored_table().unwrap();
    assert!(snapshot.summary.alpha.is_nan(), "fallback: no model");
    assert!(snapshot.scores.iter().all(|s| s.is_finite()));
    drop(pipeline);
    let (again, _) = Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
    assert!(again.scored_table().unwrap().summary.alpha.is_nan());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn live_scores_apply_the_model_in_force_to_the_running_session() {
    let dir = std::env::temp_dir().join(format!("map_scorer_live_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (mut pipeline, _) =
        Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
    pipeline.handle_prior_map(&world()).unwrap();
    assert!(
        pipeline.live_scored_table().is_none(),
        "no model before a refit"
    );
    for session in 0..4 {
        drive(&mut pipeline, session);
    }
    let snapshot = pipeline.scored_table().unwrap().clone();
    // Between sessions the live table is the refit's, bit for bit.
    let live = pipeline.live_scored_table().unwrap();
    assert_eq!(live.rows, snapshot.rows);
    let bits = |v: &[f64]| v.iter().map(|s| s.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&live.scores), bits(&snapshot.scores));
    assert_eq!(live.kept, snapshot.kept);
    let persistence = |s: &map_scorer::pipeline::ScoredTable| {
        s.persistence
            .iter()
            .map(|p| p.probability)
            .collect::<Vec<f64>>()
    };
    assert_eq!(bits(&persistence(&live)), bits(&persistence(&snapshot)));

    // A drive (not ended) that sees only the transient landmarks: their predictors grow, the model
    // (and its threshold) stay those of the last refit, labels count completed sessions only.
    pipeline.begin_source("partial").unwrap();
    let map = world();
    let start = 9 * 10_000_000_000_000i64;
    for k in 0..1100i64 {
        let stamp = start + k * 50_000_000;
        let x = k as f64 * 0.5;
        pipeline
            .handle_pose(Pose {
                stamp,
                x,
                y: 0.0,
                yaw: 0.0,
                covariance: None,
            })
            .unwrap();
        let matches = map
            .iter()
            .filter(|l| l.id >= 1060 && (l.position[0] - x).abs() < 18.0)
            .map(|l| Match {
                landmark_id: l.id,
                observed: [0.0; 3],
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
    let t = std::time::Instant::now();
    let live = pipeline.live_scored_table().unwrap();
    eprintln!("live_scored_table took {:?}", t.elapsed());
    assert_eq!(live.summary, snapshot.summary);
    let row = |s: &map_scorer::pipeline::ScoredTable, id: u64| {
        s.rows.iter().position(|r| r.id == id).unwrap()
    };
    let mut grew = 0;
    for id in 1060..1090u64 {
        let (a, b) = (
            &snapshot.rows[row(&snapshot, id)],
            &live.rows[row(&live, id)],
        );
        assert!(b.detections >= a.detections);
        assert_eq!(
            b.empirical_probability.to_bits(),
            a.empirical_probability.to_bits()
        );
        grew += usize::from(b.detections > a.detections);
    }
    assert!(grew > 10, "{grew} transient landmarks seen again");
    // The live scores are the refit model applied to the live rows; the decisions stay the
    // latest refit's (the map the localiser has) until the session ends.
    for ((r, d), k) in live.rows.iter().zip(&live.decisions).zip(&live.kept) {
        assert_eq!(*d, snapshot.decisions[row(&snapshot, r.id)]);
        assert_eq!(*k, d.kept());
    }
    let changed = (1060..1090u64)
        .filter(|&id| live.scores[row(&live, id)] != snapshot.scores[row(&snapshot, id)])
        .count();
    assert!(changed > 0, "the new detections move the scores");
    // The running session's evidence is in the live persistence: the transients, judged
    // vanished after three drives without a match, are matched again in every scan; the
    // others are in reach and not matched.
    let (before, now) = (persistence(&snapshot), persistence(&live));
    let back = (1060..1090u64)
        .filter(|&id| before[row(&snapshot, id)] < 0.5 && now[row(&live, id)] > 0.5)
        .count();
    assert!(back > 10, "{back} transients back above persistence_min");
    let fell = (1000..1060u64)
        .filter(|&id| now[row(&live, id)] < before[row(&snapshot, id)])
        .count();
    assert!(fell > 10, "{fell} unmatched landmarks fell");
    std::fs::remove_dir_all(&dir).ok();
}

/// The feedback loop: after a prune, the localiser runs on the kept landmarks only and can no
/// longer match the discarded ones. With its map on the localiser-map input, the discarded
/// landmarks' labels and predictors do not change, session after session; without it they
/// would be counted as missed and their labels would fall, confirming the prune.
#[test]
fn pruned_landmarks_keep_their_labels_and_predictors_while_the_localiser_runs_without_them() {
    let run = |active_map: bool| {
        let dir = std::env::temp_dir().join(format!(
            "map_scorer_pipeline_loop_{active_map}_{}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        let (mut pipeline, _) =
            Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
        pipeline.handle_prior_map(&world()).unwrap();
        for session in 0..6 {
            drive(&mut pipeline, session);
        }
        // Prune: the localiser loads the kept landmarks.
        let snapshot = pipeline.scored_table().unwrap().clone();
        let kept: Vec<u64> = snapshot
            .rows
            .iter()
            .zip(&snapshot.kept)
            .filter(|(_, k)| **k)
            .map(|(r, _)| r.id)
            .collect();
        if active_map {
            let update = pipeline.handle_active_map(ActiveMap::Ids(kept.clone()));
            assert_eq!(update.unknown, 0);
            assert_eq!(update.left_out, snapshot.rows.len() - kept.len());
        }
        for session in 6..10 {
            drive_on(&mut pipeline, session, Some(&kept));
        }
        let after = pipeline.core().predictors(Sessions::Completed);
        // Persistence evidence counts only landmarks in the localiser's map: the sessions
        // since each was last observed, by id, before and after.
        let since = |rows: &[LandmarkPredictors],
                     p: &[map_scorer::model::persistence::Persistence]| {
            rows.iter()
                .zip(p)
                .map(|(r, p)| (r.id, p.sessions_since_observed))
                .collect::<std::collections::HashMap<u64, u32>>()
        };
        let since_before = since(&snapshot.rows, &snapshot.persistence);
        let params = ModelParams::default().persistence();
        let since_after = since(
            &after,
            &pipeline.core().persistence(&params, Sessions::Completed),
        );
        std::fs::remove_dir_all(&dir).ok();
        (snapshot.rows, kept, after, since_before, since_after)
    };
    let text = |r: &LandmarkPredictors| format!("{r:?}"); // NaN-proof, bit-exact floats
    let (before, kept, after, since_before, since_after) = run(true);
    let discarded: Vec<&LandmarkPredictors> =
        before.iter().filter(|r| !kept.contains(&r.id)).collect();
    assert!(discarded.len() >= 20, "{} discarded", discarded.len());
    for old in &discarded {
        let new = after.iter().find(|r| r.id == old.id).unwrap();
        assert_eq!(text(new), text(old), "discarded landmark {}", old.id);
        assert_eq!(
            since_after[&old.id], since_before[&old.id],
            "no evidence: {}",
            old.id
        );
    }
    // The kept ones were driven past four more times.
    for id in &kept {
        let (old, new) = (
            before.iter().find(|r| r.id == *id).unwrap(),
            after.iter().find(|r| r.id == *id).unwrap(),
        );
        assert_eq!(new.sessions_exposed, old.sessions_exposed + 4, "kept {id}");
    }

    // Without the localiser's map the same sessions count the discarded ones as missed.
    let (before, kept, after, since_before, since_after) = run(false);
    let missed = before
        .iter()
        .filter(|r| !kept.contains(&r.id))
        .filter(|r| since_after[&r.id] == since_before[&r.id] + 4)
        .count();
    assert!(
        missed >= 20,
        "only {missed} counted as unmatched in reach 4 more times"
    );
    let fell = before
        .iter()
        .filter(|r| !kept.contains(&r.id))
        .filter(|old| {
            let new = after.iter().find(|r| r.id == old.id).unwrap();
            new.empirical_probability < old.empirical_probability
        })
        .count();
    assert!(
        fell >= 20,
        "only {fell} labels fell: the test would not see the loop"
    );
}

/// A state of six drives (90 landmarks on a 550 m road; 1060..1089 seen only in the first).
fn six_drive_state(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("map_scorer_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (mut pipeline, _) =
        Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
    pipeline.handle_prior_map(&world()).unwrap();
    for session in 0..6 {
        drive(&mut pipeline, session);
    }
    dir
}

fn kept_ids(snapshot: &map_scorer::pipeline::ScoredTable) -> Vec<u64> {
    snapshot
        .rows
        .iter()
        .zip(&snapshot.kept)
        .filter(|(_, k)| **k)
        .map(|(r, _)| r.id)
        .collect()
}

#[test]
fn pins_stick_refused_changes_change_nothing_and_every_mode_honours_the_coverage_floor() {
    use map_scorer::selection::policy::PinChange;
    use map_scorer::selection::Decision;
    let dir = six_drive_state("pins");
    let (mut pipeline, _) =
        Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
    let auto = pipeline.scored_table().unwrap().clone();
    let decision = |s: &map_scorer::pipeline::ScoredTable, id: u64| {
        s.decisions[s.rows.iter().position(|r| r.id == id).unwrap()]
    };
    // Expected: the transient 1070 is dropped by score, the persistent 1010 kept; pinning
    // 1070 kept and 1010 dropped makes them kept_operator / dropped_operator, nothing else
    // moves.
    assert!(!decision(&auto, 1070).kept() && decision(&auto, 1010).kept());
    let pins = |keep: &[u64], drop: &[u64], clear: bool| PruneRequest {
        mode: None,
        pins: PinChange {
            clear,
            keep_ids: keep.to_vec(),
            drop_ids: drop.to_vec(),
            ..PinChange::default()
        },
    };
    let pinned = pipeline
        .prune(&pins(&[1070], &[1010], false))
        .unwrap()
        .clone();
    assert_eq!(decision(&pinned, 1070), Decision::KeptOperator);
    assert_eq!(decision(&pinned, 1010), Decision::DroppedOperator);
    let moved = (0..auto.rows.len())
        .filter(|&i| auto.decisions[i] != pinned.decisions[i])
        .count();
    assert_eq!(moved, 2);
    // Refused: an unknown id, an id in both lists; nothing changes.
    assert!(pipeline.prune(&pins(&[424242], &[], true)).is_err());
    assert!(pipeline.prune(&pins(&[1001], &[1001], true)).is_err());
    assert_eq!(pipeline.scored_table().unwrap().decisions, pinned.decisions);
    // A budget of 2 on a 550 m road: the coverage floor re-admits until every trail point
    // has 3 covering landmarks within 30 m, so far more than 2 are kept.
    let budget = pipeline
        .prune(&mode(PruneMode::KeepCount(2)))
        .unwrap()
        .clone();
    let count = |d: Decision| budget.decisions.iter().filter(|x| **x == d).count();
    assert!(
        count(Decision::KeptScore) <= 2,
        "the 2 best, less any pinned dropped"
    );
    assert!(
        count(Decision::KeptCoverage) > 20,
        "{}",
        budget.summary.selection
    );
    assert_eq!(decision(&budget, 1070), Decision::KeptOperator, "pins stay");
    drop(pipeline);
    // A restart keeps the mode and the pins, and the same decisions.
    let (again, _) = Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
    assert_eq!(again.scored_table().unwrap().decisions, budget.decisions);
    let stored: map_scorer::pipeline::StoredModel = again.store().model().unwrap().unwrap();
    assert_eq!(stored.decisions, budget.decisions);
    std::fs::remove_dir_all(&dir).ok();
}

/// Export (like eval) only reads a state, from its snapshot where one holds: the same files
/// with the snapshot, without it, and with a damaged one (ignored, with a warning), and
/// none written by it.
#[test]
fn export_reads_the_snapshot_and_gives_what_the_sessions_give() {
    let dir = six_drive_state("export_snapshot");
    let recorded = map_scorer::store::RecordedParams::from_core(&CoreParams::default());
    let store = map_scorer::store::StateStore::open(&dir, &recorded)
        .unwrap()
        .0;
    let (_, warnings) =
        map_scorer::pipeline::restore_stored(&CoreParams::default(), &store, true).unwrap();
    assert!(warnings.is_empty(), "{warnings:?}");
    let snapshot = store.snapshot_path();
    assert!(
        snapshot.exists(),
        "six sessions uncovered: a writable open writes one"
    );
    drop(store);
    let whole = std::fs::read(&snapshot).unwrap();
    let export = |tag: &str| {
        let out = dir.join(format!("export_{tag}"));
        let done = std::process::Command::new(env!("CARGO_BIN_EXE_map_scorer"))
            .args([
                "export",
                "--format",
                "csv,geojson",
                "--origin",
                "-33.8688,151.2093",
            ])
            .arg("--state")
            .arg(&dir)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            done.status.success(),
            "{}",
            String::from_utf8_lossy(&done.stderr)
        );
        let scored =
            ["scored_map.geojson", "pruned_map.csv"].map(|f| std::fs::read(out.join(f)).unwrap());
        (scored, String::from_utf8_lossy(&done.stderr).into_owned())
    };
    let (with, said) = export("with");
    assert!(!said.contains("ignored"), "{said}");
    std::fs::remove_file(&snapshot).unwrap();
    let (without, _) = export("without");
    assert!(!snapshot.exists(), "a read-only export writes no snapshot");
    assert_eq!(with, without);
    let mut damaged = whole.clone();
    let middle = damaged.len() / 2;
    damaged[middle] ^= 0x5A;
    std::fs::write(&snapshot, &damaged).unwrap();
    let (from_damaged, said) = export("damaged");
    assert_eq!(from_damaged, without);
    assert!(said.contains("ignored"), "{said}");
    assert_eq!(std::fs::read(&snapshot).unwrap(), damaged, "left as it was");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn export_writes_the_selection_in_force_or_a_what_if_and_refuses_geojson_without_an_origin() {
    let dir = six_drive_state("export");
    let (mut pipeline, _) =
        Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
    let in_force = pipeline
        .prune(&mode(PruneMode::DropFraction(0.2)))
        .unwrap()
        .clone();
    drop(pipeline);
    let out = dir.join("export");
    let run = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_map_scorer"))
            .arg("export")
            .arg("--state")
            .arg(&dir)
            .arg("--out")
            .arg(&out)
            .args(args)
            .output()
            .unwrap()
    };
    let done = run(&["--format", "csv,geojson", "--origin", "-33.8688,151.2093"]);
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    let csv = std::fs::read_to_string(out.join("pruned_map.csv")).unwrap();
    let ids: Vec<u64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(ids, kept_ids(&in_force));
    let geo: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("scored_map.geojson")).unwrap())
            .unwrap();
    assert_eq!(geo["type"], "FeatureCollection");
    let features = geo["features"].as_array().unwrap();
    assert_eq!(features.len(), in_force.rows.len());
    let first = &features[0];
    let lon = first["geometry"]["coordinates"][0].as_f64().unwrap();
    let lat = first["geometry"]["coordinates"][1].as_f64().unwrap();
    assert!(
        (lon - 151.2093).abs() < 0.01 && (lat + 33.8688).abs() < 0.01,
        "{lon} {lat}"
    );
    assert!(first["properties"]["decision"].is_string());
    let pruned: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("pruned_map.geojson")).unwrap())
            .unwrap();
    assert_eq!(pruned["features"].as_array().unwrap().len(), ids.len());
    // A what-if budget, stored nowhere.
    let exported_lines = |budget: &str| {
        let what_if = run(&["--mode", "keep_count", "--keep-count", budget]);
        assert!(
            what_if.status.success(),
            "{}",
            String::from_utf8_lossy(&what_if.stderr)
        );
        std::fs::read_to_string(out.join("pruned_map.csv"))
            .unwrap()
            .lines()
            .count()
    };
    assert_eq!(exported_lines("50"), 1 + 50);
    // The 30 transients, matched in the first drive only and in reach in five more, are
    // judged vanished: a budget of 85 keeps the 60 that are still there.
    assert_eq!(exported_lines("85"), 1 + 60);
    let (again, _) = Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
    assert_eq!(
        again.selection_in_force().mode,
        PruneMode::DropFraction(0.2)
    );
    drop(again);
    // Refused with a clear message: GeoJSON without an origin, a bad origin, a bad mode.
    for (args, says) in [
        (&["--format", "geojson"][..], "origin"),
        (
            &["--format", "geojson", "--origin", "95,0"][..],
            "bad origin",
        ),
        (&["--mode", "drop_fraction"][..], "--drop-fraction"),
        (&["--format", "kml"][..], "unknown format"),
    ] {
        let refused = run(args);
        let stderr = String::from_utf8_lossy(&refused.stderr);
        assert!(
            !refused.status.success() && stderr.contains(says),
            "{args:?}: {stderr}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A refit before the prior map came (the node's first prune_map, say) scores no landmark;
/// once the map is in, those scores are not current, and what the node does then (refit,
/// then prune) works instead of failing on rows that do not line up.
#[test]
fn scores_from_before_the_prior_map_are_not_current() {
    let dir = std::env::temp_dir().join(format!("map_scorer_stale_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (mut p, _) = Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
    assert!(!p.scores_are_current());
    p.refit().unwrap();
    assert!(p.scores_are_current());
    let map = world();
    p.handle_prior_map(&map).unwrap();
    assert!(!p.scores_are_current());
    assert!(!p.set_model_params(ModelParams::default()).unwrap());
    p.refit().unwrap();
    assert!(p.scores_are_current());
    let pruned = p.prune(&PruneRequest::default()).unwrap();
    assert_eq!(pruned.rows.len(), map.len());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A long-running pipeline writes the snapshot itself once a few sessions are uncovered and
/// the state is large enough for it to pay (`SNAPSHOT_MIN_LANDMARK_SESSIONS`): here the
/// world plus 110k far-away landmarks, six drives. A reopen then restores from it, and the
/// core equals one merged from the sessions alone.
#[test]
fn a_long_run_leaves_a_snapshot_that_restores_what_the_sessions_do() {
    let dir = std::env::temp_dir().join(format!("map_scorer_pipeline_snap_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut map = world();
    map.extend((0..110_000u64).map(|i| PriorLandmark {
        id: 100_000 + i,
        class: LandmarkClass::Pole,
        position: [
            5_000.0 + (i % 300) as f64 * 3.0,
            5_000.0 + (i / 300) as f64 * 3.0,
            0.0,
        ],
    }));
    {
        let (mut pipeline, _) =
            Pipeline::open(&dir, CoreParams::default(), ModelParams::default()).unwrap();
        pipeline.handle_prior_map(&map).unwrap();
        for session in 0..3 {
            drive(&mut pipeline, session);
        }
        // 3 x 110k landmark-sessions: too small to pay, none written yet.
        assert!(!dir.join("snapshot.bin").exists());
        for session in 3..6 {
            drive(&mut pipeline, session);
        }
        assert!(pipeline.take_warnings().is_empty());
    }
    assert!(
        dir.join("snapshot.bin").exists(),
        "no snapshot after six sessions"
    );
    let (store, _) = map_scorer::store::StateStore::open_read_only(&dir).unwrap();
    let (from_snapshot, warnings) =
        map_scorer::pipeline::restore_stored(&CoreParams::default(), &store, false).unwrap();
    assert!(warnings.is_empty(), "{warnings:?}");
    let full = map_scorer::pipeline::restore_core(
        &CoreParams::default(),
        store.recorded_parameters(),
        store.landmarks().unwrap().unwrap(),
        &store.sessions().unwrap(),
    )
    .unwrap();
    assert_eq!(from_snapshot.session_count(), 6);
    let bits = |rows: Vec<LandmarkPredictors>| format!("{rows:?}");
    assert_eq!(
        bits(from_snapshot.predictors(Sessions::Completed)),
        bits(full.predictors(Sessions::Completed))
    );
    std::fs::remove_dir_all(&dir).ok();
}
