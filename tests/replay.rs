//! `map_scorer replay` end to end. Bags written here with our own writer test the command's
//! logic (sessions, resume, outputs); the fixtures written by independent writers (rosbags and
//! the `mcap` package: every storage variant, split, truncated, corrupt) are replayed by
//! tests/python/test_replay_fixtures.py, and our output bags decoded by rosbags in
//! tests/python/test_replay_outputs.py.

use map_scorer::bag::writer::{BagWriter, RecordedQos};
use map_scorer::msgs::builtin_interfaces::Time;
use map_scorer::msgs::geometry_msgs::{
    Point, PoseWithCovariance, PoseWithCovarianceStamped, Quaternion,
};
use map_scorer::msgs::map_scorer_msgs::{Landmark, LandmarkMap, MatchedLandmark, MatchedLandmarks};
use map_scorer::msgs::std_msgs::Header;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("map_scorer_replay_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn header(stamp_ns: i64, frame: &str) -> Header {
    Header {
        stamp: Time {
            sec: (stamp_ns / 1_000_000_000) as i32,
            nanosec: (stamp_ns % 1_000_000_000) as u32,
        },
        frame_id: frame.into(),
    }
}

fn landmarks() -> Vec<Landmark> {
    (0..80u64)
        .map(|i| Landmark {
            id: 500 + i,
            landmark_class: 1 + (i % 2) as u8,
            position: Point {
                x: i as f64 * 6.0,
                y: if i % 2 == 0 { 7.0 } else { -6.0 },
                z: 0.0,
            },
        })
        .collect()
}

/// One drive as a bag: the map, 20 Hz poses, 10 Hz scans; landmarks 560.. are seen only in
/// drive 0. A `gap_at` inserts a pose-stamp gap (a second session inside the bag).
fn write_drive(dir: &Path, drive: i64, gap_at: Option<i64>) -> PathBuf {
    let path = dir.join(format!("drive{drive}"));
    let mut bag = BagWriter::create(&path).unwrap();
    let start = 1_700_000_000_000_000_000 + drive * 86_400_000_000_000;
    let map = LandmarkMap {
        header: header(start, "map"),
        landmarks: landmarks(),
        ..Default::default()
    };
    bag.write("/map/landmarks", RecordedQos::Latched, start as u64, &map)
        .unwrap();
    let mut stamp = start;
    for k in 0..1000i64 {
        stamp += 50_000_000;
        if gap_at == Some(k) {
            stamp += 120_000_000_000;
        }
        let x = (k % 500) as f64 * 1.0;
        let pose = PoseWithCovarianceStamped {
            header: header(stamp, "map"),
            pose: PoseWithCovariance {
                pose: map_scorer::msgs::geometry_msgs::Pose {
                    position: Point { x, y: 0.0, z: 0.0 },
                    orientation: Quaternion::default(),
                },
                covariance: [0.01; 36],
            },
        };
        bag.write(
            "/localisation/pose",
            RecordedQos::Reliable,
            stamp as u64 + 1_000_000,
            &pose,
        )
        .unwrap();
        if k % 2 == 0 {
            let matches = landmarks()
                .iter()
                .filter(|l| (l.position.x - x).abs() < 20.0)
                .filter(|l| l.id < 560 || drive == 0)
                .filter(|l| (l.id as i64 + k + drive) % 5 != 0)
                .map(|l| MatchedLandmark {
                    landmark_id: l.id,
                    observed: Point {
                        x: l.position.x - x,
                        y: l.position.y,
                        z: 0.0,
                    },
                })
                .collect();
            let scan = MatchedLandmarks {
                header: header(stamp, "base_link"),
                matches,
            };
            bag.write(
                "/localisation/matched_landmarks",
                RecordedQos::Reliable,
                stamp as u64 + 2_000_000,
                &scan,
            )
            .unwrap();
        }
    }
    bag.finish().unwrap()
}

fn replay(state: &Path, out: &Path, bags: &[&Path], extra: &[&str]) -> (bool, String) {
    let mut command = Command::new(env!("CARGO_BIN_EXE_map_scorer"));
    command
        .arg("replay")
        .arg("--quiet")
        .arg("--state")
        .arg(state)
        .arg("--out")
        .arg(out)
        .args(extra);
    for b in bags {
        command.arg(b);
    }
    let output = command.output().unwrap();
    (
        output.status.success(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

fn summary(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn bags_replay_into_sessions_scores_and_outputs_and_a_rerun_counts_nothing_twice() {
    let dir = temp("basic");
    let bags: Vec<PathBuf> = (0..4)
        .map(|d| write_drive(&dir, d, if d == 3 { Some(600) } else { None }))
        .collect();
    let state = dir.join("state");
    let out = dir.join("out");
    // Given out of order: replay sorts them by start time.
    let order: Vec<&Path> = vec![&bags[2], &bags[0], &bags[3], &bags[1]];
    let (ok, err) = replay(&state, &out, &order, &[]);
    assert!(ok, "{err}");
    let s = summary(&out);
    assert_eq!(s["sessions"], 5, "4 bags, one split by a 120 s gap: {s}");
    assert_eq!(s["landmarks"], 80);
    assert_eq!(s["messages"]["failed"], 0);
    assert_eq!(s["messages"]["read"], 4 * (1 + 1000 + 500));
    let csv = std::fs::read_to_string(out.join("scored_map.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        map_scorer::outputs::SCORED_MAP_COLUMNS
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 80);
    let kept = |id: &str| rows.iter().find(|r| r[0] == id).unwrap()[16] == "true";
    assert!(
        !kept("570") && !kept("575"),
        "transient landmarks are pruned"
    );
    assert!(kept("510") && kept("520"), "persistent ones are kept");
    let pruned = std::fs::read_to_string(out.join("pruned_map.csv")).unwrap();
    let parsed = map_scorer::mapfile::parse_prior_map_csv(&pruned).unwrap();
    assert_eq!(parsed.len() as u64, s["kept"].as_u64().unwrap());
    let meta = std::fs::read_to_string(out.join("bag/metadata.yaml")).unwrap();
    assert!(
        meta.contains("version: 8") && meta.contains("/map_scorer/scored_map"),
        "{meta}"
    );

    // Again, same bags into the same state: no session counted twice, same scores.
    let out2 = dir.join("out2");
    let (ok, err) = replay(&state, &out2, &order, &[]);
    assert!(ok, "{err}");
    assert_eq!(summary(&out2)["sessions"], 5);
    assert_eq!(summary(&out2)["sessions_already_known"], 5);
    assert_eq!(
        std::fs::read_to_string(out2.join("scored_map.csv")).unwrap(),
        csv
    );

    // A fresh state from the same bags gives the same table, bit for bit.
    let (ok, err) = replay(&dir.join("state3"), &dir.join("out3"), &order, &[]);
    assert!(ok, "{err}");
    assert_eq!(
        std::fs::read_to_string(dir.join("out3/scored_map.csv")).unwrap(),
        csv
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_inputs_are_clear_errors() {
    let dir = temp("bad");
    let state = dir.join("state");
    let out = dir.join("out");
    let (ok, err) = replay(&state, &out, &[&dir.join("missing")], &[]);
    assert!(!ok && err.contains("no such file or directory"), "{err}");
    std::fs::create_dir_all(dir.join("notabag")).unwrap();
    std::fs::write(dir.join("notabag/readme.txt"), "hi").unwrap();
    let (ok, err) = replay(&state, &out, &[&dir.join("notabag")], &[]);
    assert!(!ok && err.contains("is not a rosbag2 bag"), "{err}");
    std::fs::write(dir.join("fake.mcap"), "not mcap at all").unwrap();
    let (ok, err) = replay(&state, &out, &[&dir.join("fake.mcap")], &[]);
    assert!(!ok && err.contains("not an MCAP file"), "{err}");
    // The pose topic with an unexpected type names topic, found and expected types.
    let bag = write_drive(&dir, 0, None);
    let (ok, err) = replay(
        &state,
        &out,
        &[&bag],
        &[
            "--params-file",
            write_params(&dir, "pose_type: geometry_msgs/msg/PoseStamped")
                .to_str()
                .unwrap(),
        ],
    );
    assert!(!ok, "{err}");
    assert!(
        err.contains("/localisation/pose carries geometry_msgs/msg/PoseWithCovarianceStamped")
            && err.contains("geometry_msgs/msg/PoseStamped is expected"),
        "{err}"
    );
    let (ok, err) = replay(
        &state,
        &out,
        &[&bag],
        &[
            "--params-file",
            write_params(&dir, "session_gap_s: soon").to_str().unwrap(),
        ],
    );
    assert!(
        !ok && err.contains("'session_gap_s' must be a number"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_replay_that_fails_half_way_keeps_what_it_persisted_and_a_rerun_resumes() {
    let dir = temp("resume");
    let good: Vec<PathBuf> = (0..2).map(|d| write_drive(&dir, d, None)).collect();
    // The last bag (by start time) has a pose topic of the wrong type: the replay stops there.
    let bad = dir.join("drive2");
    let mut bag = BagWriter::create(&bad).unwrap();
    let start = 1_700_000_000_000_000_000 + 2 * 86_400_000_000_000;
    let pose = map_scorer::msgs::geometry_msgs::PoseStamped {
        header: header(start, "map"),
        ..Default::default()
    };
    bag.write(
        "/localisation/pose",
        RecordedQos::Reliable,
        start as u64,
        &pose,
    )
    .unwrap();
    bag.finish().unwrap();
    let state = dir.join("state");
    let (ok, err) = replay(&state, &dir.join("out"), &[&good[0], &good[1], &bad], &[]);
    assert!(!ok && err.contains("PoseStamped"), "{err}");
    let (store, _) = map_scorer::store::StateStore::open_read_only(&state).unwrap();
    assert_eq!(
        store.sessions().unwrap().len(),
        2,
        "the two sessions before the failure are kept"
    );
    drop(store);
    // The bag fixed (a real third drive), the rerun counts the first two once and adds the third.
    std::fs::remove_dir_all(&bad).unwrap();
    let fixed = write_drive(&dir, 2, None);
    let out = dir.join("out2");
    let (ok, err) = replay(&state, &out, &[&good[0], &good[1], &fixed], &[]);
    assert!(ok, "{err}");
    let s = summary(&out);
    assert_eq!(
        (s["sessions"].as_u64(), s["sessions_already_known"].as_u64()),
        (Some(3), Some(2))
    );
    std::fs::remove_dir_all(&dir).ok();
}

fn write_params(dir: &Path, line: &str) -> PathBuf {
    let path = dir.join("params.yaml");
    std::fs::write(
        &path,
        format!("map_scorer:\n  ros__parameters:\n    {line}\n"),
    )
    .unwrap();
    path
}
