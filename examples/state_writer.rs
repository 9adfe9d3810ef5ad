//! Test support for the state store's crash tests: drives synthetic sessions through the real
//! core and persists each as replay and the node do, printing `committed N` once a session is
//! durable, and a snapshot of the merged state after every third (so that kills land in
//! snapshot writes too). The tests kill it at random instants and check what survives.
//!
//!     state_writer DIR SESSIONS LANDMARKS

use map_scorer::core::{CoreOutput, CoreParams, LandmarkClass, Match, Pose, PriorLandmark, Scan};
use map_scorer::store::{InProgress, RecordedParams, StateStore};
use std::io::Write;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    anyhow::ensure!(
        args.len() == 4,
        "usage: state_writer DIR SESSIONS LANDMARKS"
    );
    let dir = &args[1];
    let sessions: u64 = args[2].parse()?;
    let landmark_count: u64 = args[3].parse()?;
    let params = CoreParams::default();
    let (store, report) = StateStore::open(dir, &RecordedParams::from_core(&params))?;
    if let Some(interrupted) = report.interrupted {
        eprintln!(
            "discarding the interrupted session from {}",
            interrupted.source
        );
    }
    // Landmarks on both sides of a 500 m road.
    let map: Vec<PriorLandmark> = (0..landmark_count)
        .map(|i| PriorLandmark {
            id: i,
            class: LandmarkClass::Pole,
            position: [
                (i as f64 * 500.0 / landmark_count as f64),
                if i % 2 == 0 { 8.0 } else { -8.0 } + (i % 7) as f64,
                0.0,
            ],
        })
        .collect();
    // As the pipeline opens: from the snapshot when it holds.
    let (mut core, _) = map_scorer::pipeline::restore_stored(&params, &store, true)?;
    core.handle_prior_map(&map);
    store.save_landmarks(core.landmarks())?;
    let mut files: std::collections::BTreeMap<_, _> = core
        .completed_sessions()
        .iter()
        .filter_map(|id| Some((id.clone(), store.session_stamp(id)?)))
        .collect();
    let mut out = std::io::stdout().lock();
    // Resume after whatever survived: the next session number is the count stored.
    let first = core.session_count() as u64;
    for s in first..first + sessions {
        let source = "state_writer".to_string();
        let start = s as i64 * 1_000_000_000_000;
        store.mark_in_progress(&InProgress {
            source: format!("{source}@{start}"),
            note: format!("session {s}"),
        })?;
        core.set_source(source);
        for k in 0..1000i64 {
            let stamp = start + k * 50_000_000;
            let x = k as f64 * 0.5;
            core.handle_pose(Pose {
                stamp,
                x,
                y: 0.0,
                yaw: 0.0,
                covariance: None,
            });
            if k % 2 == 0 {
                let matches = map
                    .iter()
                    .filter(|l| {
                        (l.position[0] - x).abs() < 20.0 && !(l.id + s + k as u64).is_multiple_of(5)
                    })
                    .map(|l| Match {
                        landmark_id: l.id,
                        observed: [0.0; 3],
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
                store.save_session(&record)?;
                writeln!(out, "committed {s}")?;
                out.flush()?;
                if let Some(stamp) = store.session_stamp(&record.id) {
                    files.insert(record.id.clone(), stamp);
                }
                if s % 3 == 2 {
                    let ids: Vec<u64> = core.landmarks().iter().map(|l| l.id).collect();
                    store.save_snapshot(core.merged(), &ids, 0, &files)?;
                }
            }
        }
        store.clear_in_progress()?;
    }
    Ok(())
}
