//! `map_scorer replay` end to end. Bags written here with our own writer test the command's
//! logic (sessions, resume, outputs); the fixtures written by independent writers (rosbags and
//! the `mcap` package: every storage variant, split, truncated, corrupt) are replayed by
//! tests/python/test_replay_fixtures.py, and our output bags decoded by rosbags in
//! tests/python/test_replay_outputs.py.

use map_scorer::bag::writer::{BagWriter, RecordedQos};
use map_scorer::msgs::builtin_interfaces::Time;
use map_scorer::msgs::geometry_msgs::{
    Point, PoseWithCovariance, PoseWithCovarianceStamped, Quaternion, Transform, TransformStamped,
    Vector3,
};
use map_scorer::msgs::map_scorer_msgs::{Landmark, LandmarkMap, MatchedLandmark, MatchedLandmarks};
use map_scorer::msgs::std_msgs::Header;
use map_scorer::msgs::tf2_msgs::TFMessage;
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
    let messages = recorded_drive(drive, gap_at, None, None);
    write_recorded(&dir.join(format!("drive{drive}")), &messages)
}

/// One recorded message of a drive.
enum Recorded {
    Map(&'static str, LandmarkMap),
    Pose(Box<PoseWithCovarianceStamped>),
    Scan(MatchedLandmarks),
}

const LOCALISER_MAP: &str = "/localiser/map";

/// A drive as recorded messages (log time, message): the reference map first, 20 Hz poses,
/// 10 Hz scans; landmarks 560.. are seen only in drive 0, and the localiser matches only what
/// it `loaded` (everything when None). A `gap_at` inserts a pose-stamp gap (a second session
/// inside the bag). With `localiser_map_at`, the localiser's map (the loaded landmarks and one
/// id the reference map does not hold) is recorded in two parts, after that many poses and
/// 100 poses later.
fn recorded_drive(
    drive: i64,
    gap_at: Option<i64>,
    loaded: Option<&[u64]>,
    localiser_map_at: Option<i64>,
) -> Vec<(u64, Recorded)> {
    let start = 1_700_000_000_000_000_000 + drive * 86_400_000_000_000;
    let in_map = |id: u64| loaded.is_none_or(|ids| ids.contains(&id));
    let mut out = vec![(
        start as u64,
        Recorded::Map(
            "/map/landmarks",
            LandmarkMap {
                header: header(start, "map"),
                landmarks: landmarks(),
                ..Default::default()
            },
        ),
    )];
    let mut localiser: Vec<Landmark> = landmarks().into_iter().filter(|l| in_map(l.id)).collect();
    localiser.push(Landmark {
        id: 9000,
        ..Default::default()
    });
    let half = localiser.len() / 2;
    let part = |k: u32, landmarks: &[Landmark]| LandmarkMap {
        header: header(start, "map"),
        landmarks: landmarks.to_vec(),
        part: k,
        parts: 2,
    };
    let mut stamp = start;
    for k in 0..1000i64 {
        stamp += 50_000_000;
        if gap_at == Some(k) {
            stamp += 120_000_000_000;
        }
        if let Some(at) = localiser_map_at {
            if k == at {
                out.push((
                    stamp as u64,
                    Recorded::Map(LOCALISER_MAP, part(0, &localiser[..half])),
                ));
            }
            if k == at + 100 {
                out.push((
                    stamp as u64,
                    Recorded::Map(LOCALISER_MAP, part(1, &localiser[half..])),
                ));
            }
        }
        let x = (k % 500) as f64;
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
        out.push((stamp as u64 + 1_000_000, Recorded::Pose(Box::new(pose))));
        if k % 2 == 0 {
            let matches = landmarks()
                .iter()
                .filter(|l| (l.position.x - x).abs() < 20.0 && in_map(l.id))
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
            out.push((stamp as u64 + 2_000_000, Recorded::Scan(scan)));
        }
    }
    out
}

fn write_recorded(path: &Path, messages: &[(u64, Recorded)]) -> PathBuf {
    let mut bag = BagWriter::create(path).unwrap();
    for (time, m) in messages {
        match m {
            Recorded::Map(topic, map) => bag.write(topic, RecordedQos::Latched, *time, map),
            Recorded::Pose(p) => {
                bag.write("/localisation/pose", RecordedQos::Reliable, *time, &**p)
            }
            Recorded::Scan(s) => bag.write(
                "/localisation/matched_landmarks",
                RecordedQos::Reliable,
                *time,
                s,
            ),
        }
        .unwrap();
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

/// A drive whose reference map has every landmark moved by `dx` metres along x (the
/// observations are those of [`write_drive`]): a map surveyed again between drives.
fn write_drive_with_moved_map(dir: &Path, drive: i64, dx: f64) -> PathBuf {
    let mut messages = recorded_drive(drive, None, None, None);
    for (_, m) in &mut messages {
        if let Recorded::Map("/map/landmarks", map) = m {
            for l in &mut map.landmarks {
                l.position.x += dx;
            }
        }
    }
    write_recorded(&dir.join(format!("drive{drive}")), &messages)
}

/// A replay leaves the scores of the state it leaves: every stored session over the stored
/// landmark table, however the bags' maps came. A rerun over known sessions replays the
/// older bag's map and then the newer one with no session end after them; killed between
/// the two, it leaves the older map's table stored. The rerun after that must still score
/// the newest map, as the first replay did: model.json, landmarks.json and
/// scored_map.csv byte for byte.
#[test]
fn a_rerun_over_known_sessions_scores_the_stored_map_as_the_first_replay_did() {
    let dir = temp("rerun_maps");
    let older = write_drive(&dir, 0, None);
    let newer = write_drive_with_moved_map(&dir, 1, 0.4);
    let clean = dir.join("clean");
    let (ok, err) = replay(&clean, &dir.join("clean_out"), &[&older, &newer], &[]);
    assert!(ok, "{err}");
    let state = dir.join("state");
    let (ok, err) = replay(&state, &dir.join("out1"), &[&older, &newer], &[]);
    assert!(ok, "{err}");
    // What a rerun killed after its first bag leaves: the older map stored, no new session.
    let (ok, err) = replay(&state, &dir.join("out2"), &[&older], &[]);
    assert!(ok, "{err}");
    let out = dir.join("out3");
    let (ok, err) = replay(&state, &out, &[&older, &newer], &[]);
    assert!(ok, "{err}");
    assert_eq!(summary(&out)["sessions_already_known"].as_u64(), Some(2));
    for (got, want) in [
        (state.join("model.json"), clean.join("model.json")),
        (state.join("landmarks.json"), clean.join("landmarks.json")),
        (
            out.join("scored_map.csv"),
            dir.join("clean_out/scored_map.csv"),
        ),
        (
            out.join("pruned_map.csv"),
            dir.join("clean_out/pruned_map.csv"),
        ),
    ] {
        assert!(
            std::fs::read(&got).unwrap() == std::fs::read(&want).unwrap(),
            "{} differs from the first replay's",
            got.display()
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A replay killed (SIGKILL) at random instants, several times over, then run to its end,
/// leaves what one uninterrupted replay leaves: model.json, landmarks.json, scored_map.csv
/// and pruned_map.csv byte for byte, at `--jobs` 1 and 2. The bags are two surveys of one
/// map (the second moved), two drives each; kills land in the first bag, between bags, in
/// session ends and after the last bag (the instants span 1.2 times a clean replay).
/// `MAP_SCORER_KILL_RUNS` sets the runs per `--jobs` (default 12; the stress form: hundreds).
#[test]
fn a_replay_killed_at_random_instants_resumes_to_the_uninterrupted_result() {
    let runs: usize = std::env::var("MAP_SCORER_KILL_RUNS")
        .ok()
        .map(|v| v.parse().expect("MAP_SCORER_KILL_RUNS is a count"))
        .unwrap_or(12);
    let dir = temp("kills");
    let bags = [
        write_drive(&dir, 0, None),
        write_drive(&dir, 1, None),
        write_drive_with_moved_map(&dir, 2, 0.4),
        write_drive_with_moved_map(&dir, 3, 0.4),
    ];
    let compared = |state: &Path, out: &Path| -> Vec<Vec<u8>> {
        [
            state.join("model.json"),
            state.join("landmarks.json"),
            out.join("scored_map.csv"),
            out.join("pruned_map.csv"),
        ]
        .iter()
        .map(|f| std::fs::read(f).unwrap_or_default())
        .collect()
    };
    let start = |state: &Path, out: &Path, jobs: &str| {
        let mut command = Command::new(env!("CARGO_BIN_EXE_map_scorer"));
        command
            .args(["replay", "--quiet", "--jobs", jobs, "--state"])
            .arg(state)
            .arg("--out")
            .arg(out)
            .args(&bags)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped());
        command.spawn().unwrap()
    };
    let mut rng = 0x9E37_79B9_7F4A_7C15u64;
    let mut uniform = move || {
        // SplitMix64: the kill instants are the same on every run of the test.
        rng = rng.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = rng;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    for jobs in ["1", "2"] {
        let clean_state = dir.join(format!("clean{jobs}"));
        let clean_out = dir.join(format!("clean_out{jobs}"));
        let began = std::time::Instant::now();
        let output = start(&clean_state, &clean_out, jobs)
            .wait_with_output()
            .unwrap();
        let clean_s = began.elapsed().as_secs_f64();
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        let want = compared(&clean_state, &clean_out);
        // Where the kills left the state: sessions stored at each kill (0 to 4).
        let mut stored_at_kill = [0usize; 5];
        for run in 0..runs {
            let state = dir.join(format!("state{jobs}_{run}"));
            let out = dir.join(format!("out{jobs}_{run}"));
            let mut instants = Vec::new();
            for _ in 0..4 {
                let at = uniform() * 1.2 * clean_s;
                instants.push(format!("{at:.3}"));
                let mut child = start(&state, &out, jobs);
                std::thread::sleep(std::time::Duration::from_secs_f64(at));
                child.kill().ok();
                child.wait().unwrap();
                let stored = std::fs::read_dir(state.join("sessions"))
                    .map(|d| {
                        d.filter(|e| {
                            e.as_ref()
                                .unwrap()
                                .path()
                                .extension()
                                .is_some_and(|x| x == "rec")
                        })
                        .count()
                    })
                    .unwrap_or(0);
                stored_at_kill[stored.min(4)] += 1;
            }
            let output = start(&state, &out, jobs).wait_with_output().unwrap();
            assert!(
                output.status.success(),
                "{}",
                String::from_utf8_lossy(&output.stderr)
            );
            let got = compared(&state, &out);
            for (k, name) in [
                "model.json",
                "landmarks.json",
                "scored_map.csv",
                "pruned_map.csv",
            ]
            .iter()
            .enumerate()
            {
                assert!(
                    got[k] == want[k],
                    "--jobs {jobs}, run {run}: {name} differs from the uninterrupted replay's \
                     after kills at {instants:?} s (state kept in {})",
                    state.display()
                );
            }
            std::fs::remove_dir_all(&state).ok();
            std::fs::remove_dir_all(&out).ok();
        }
        eprintln!(
            "--jobs {jobs}: {runs} runs of 4 kills, a clean replay {clean_s:.2} s; sessions \
             stored at the kills (0..4): {stored_at_kill:?}"
        );
    }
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

/// The localiser's map taken from the bags (in parts, recorded mid-drive, with an id the
/// reference map does not hold) gives what the pipeline gives when fed the same drives
/// directly with the localiser's map handed over before each drive starts; without the
/// parameter the same bags give today's result, which differs.
#[test]
fn a_localiser_map_in_the_bags_gives_what_the_core_fed_directly_gives() {
    use map_scorer::convert;
    use map_scorer::core::{ActiveMap, CoreParams};
    let dir = temp("localiser_map");
    // Drives 0-2 on the full map (no localiser map recorded), 3 and 4 on a pruned one.
    let loaded: Vec<u64> = (500..540).chain(560..570).collect();
    let drives: Vec<(String, Vec<(u64, Recorded)>)> = (0..5)
        .map(|d| {
            let on_pruned = d >= 3;
            let messages = recorded_drive(
                d,
                None,
                on_pruned.then_some(&loaded[..]),
                on_pruned.then_some(if d == 3 { 400 } else { 0 }),
            );
            (format!("drive{d}"), messages)
        })
        .collect();
    let bags: Vec<PathBuf> = drives
        .iter()
        .map(|(name, m)| write_recorded(&dir.join(name), m))
        .collect();
    let bag_refs: Vec<&Path> = bags.iter().map(PathBuf::as_path).collect();
    let params = write_params(&dir, &format!("localiser_map_topic: {LOCALISER_MAP}"));
    let out = dir.join("out");
    let (ok, err) = replay(
        &dir.join("state"),
        &out,
        &bag_refs,
        &["--params-file", params.to_str().unwrap()],
    );
    assert!(ok, "{err}");
    let s = summary(&out);
    let localiser = &s["localiser_map"];
    assert_eq!(localiser["maps"], 2, "{s}");
    assert_eq!(localiser["unknown_ids"], 2);
    assert_eq!(localiser["parts_dropped"], 0);
    assert_eq!(localiser["landmarks"], loaded.len() + 1);
    assert_eq!(localiser["sessions_without_map"], 3);
    let replayed = std::fs::read_to_string(out.join("scored_map.csv")).unwrap();

    // The same drives fed to a pipeline directly.
    let (mut pipeline, _) = map_scorer::pipeline::Pipeline::open(
        dir.join("state_direct"),
        CoreParams::default(),
        map_scorer::model::ModelParams::default(),
    )
    .unwrap();
    for (d, (name, messages)) in drives.iter().enumerate() {
        pipeline.begin_source(name).unwrap();
        if d >= 3 {
            let mut ids = loaded.clone();
            ids.push(9000);
            pipeline.handle_active_map(ActiveMap::Ids(ids));
        }
        for (_, m) in messages {
            match m {
                Recorded::Map(LOCALISER_MAP, _) => {} // handed over above
                Recorded::Map(_, map) => {
                    pipeline.handle_prior_map(&convert::prior_map(map)).unwrap();
                }
                Recorded::Pose(p) => pipeline
                    .handle_pose(convert::pose_with_covariance(p).pose)
                    .unwrap(),
                Recorded::Scan(s) => pipeline.handle_scan(convert::scan(s).scan).unwrap(),
            }
        }
        pipeline.end_session().unwrap();
    }
    let snapshot = pipeline.scored_table().unwrap();
    assert_eq!(map_scorer::outputs::scored_map_csv(snapshot), replayed);

    // Without the parameter the pruned-out landmarks count as missed in drives 3 and 4.
    let plain = dir.join("out_plain");
    let (ok, err) = replay(&dir.join("state_plain"), &plain, &bag_refs, &[]);
    assert!(ok, "{err}");
    assert!(summary(&plain)["localiser_map"].is_null());
    let today = std::fs::read_to_string(plain.join("scored_map.csv")).unwrap();
    assert_ne!(today, replayed);
    std::fs::remove_dir_all(&dir).ok();
}

/// Every file under `dir`, by relative path, with its bytes.
fn tree(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let bytes = std::fs::read(&path).unwrap();
                files.push((path.strip_prefix(dir).unwrap().to_path_buf(), bytes));
            }
        }
    }
    files.sort();
    files
}

/// Two trees hold the same files with the same bytes.
fn same_files(got: &[(PathBuf, Vec<u8>)], want: &[(PathBuf, Vec<u8>)], what: &str) {
    let names = |t: &[(PathBuf, Vec<u8>)]| t.iter().map(|(p, _)| p.clone()).collect::<Vec<_>>();
    assert_eq!(names(got), names(want), "{what}");
    for ((path, bytes), (_, wanted)) in got.iter().zip(want) {
        assert!(bytes == wanted, "{what}: {} differs", path.display());
    }
}

/// `replay --jobs N` runs on workers bags in parallel and takes their sessions in bag order; the
/// state, the tables, summary.json and the output bag must be byte for byte those of a
/// one-by-one replay, also where a worker run goes stale: the first bag brings the map, the
/// third moves a landmark and adds one, the fourth has no map (run on a worker with the map before
/// the third, it must be done again), a bag holds two sessions (a pose gap), one has poses
/// in a wrong frame (warned once), and a bag that is already in the state comes again.
#[test]
fn any_number_of_jobs_gives_the_one_by_one_result_byte_for_byte() {
    let dir = temp("jobs");
    let mut bags = Vec::new();
    for drive in 0..7i64 {
        let mut messages = recorded_drive(drive, (drive == 1).then_some(400), None, None);
        for (_, m) in messages.iter_mut() {
            match m {
                Recorded::Map(_, map) if drive >= 2 => {
                    map.landmarks[3].position.x += 0.5;
                    if !map.landmarks.iter().any(|l| l.id == 700) {
                        map.landmarks.push(Landmark {
                            id: 700,
                            landmark_class: 1,
                            position: Point {
                                x: 100.0,
                                y: 3.0,
                                z: 0.0,
                            },
                        });
                    }
                }
                Recorded::Pose(p) if drive == 4 && p.header.stamp.nanosec % 7 == 0 => {
                    p.header.frame_id = "odom".into();
                }
                _ => {}
            }
        }
        if drive == 3 {
            // No map in this bag: it needs the one the bags before it left in force.
            messages.retain(|(_, m)| !matches!(m, Recorded::Map(..)));
        }
        bags.push(write_recorded(
            &dir.join(format!("drive{drive}")),
            &messages,
        ));
    }
    // drive 1 again, under its own name: a duplicate of a session the state has.
    bags.push(bags[1].clone());
    let refs: Vec<&Path> = bags.iter().map(|b| b.as_path()).collect();
    let run = |jobs: &str| {
        let (state, out) = (
            dir.join(format!("state{jobs}")),
            dir.join(format!("out{jobs}")),
        );
        // Not --quiet: the warnings must come the same, in the same order.
        let output = Command::new(env!("CARGO_BIN_EXE_map_scorer"))
            .args(["replay", "--jobs", jobs, "--state"])
            .arg(&state)
            .arg("--out")
            .arg(&out)
            .args(&refs)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&output.stderr).into_owned();
        assert!(output.status.success(), "--jobs {jobs}: {err}");
        // All but the last line's timings.
        let warnings: Vec<String> = err
            .lines()
            .filter(|l| !l.starts_with("replayed "))
            .map(String::from)
            .collect();
        (tree(&state), tree(&out), warnings)
    };
    let (state1, out1, err1) = run("1");
    let s = summary(&dir.join("out1"));
    assert_eq!(s["sessions_completed_now"], 8, "{s}");
    assert_eq!(s["sessions_already_known"], 2, "{s}"); // drive 1 holds two
    assert!(
        err1.iter().any(|l| l.contains("'odom'"))
            && err1.iter().any(|l| l.contains("already in the state")),
        "{err1:?}"
    );
    for jobs in ["2", "3", "8"] {
        let (state, out, err) = run(jobs);
        assert_eq!(err, err1, "--jobs {jobs}: another account on stderr");
        same_files(&state, &state1, &format!("--jobs {jobs}: state"));
        same_files(&out, &out1, &format!("--jobs {jobs}: outputs"));
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Bags that each carry the map (stamped at their own start) and hold one session each
/// are taken from their worker runs once the first map is known: `--jobs` buys its speed.
/// (Every bag's map restamps the landmark table; a worker run compared with its stamps was
/// always stale, which made --jobs N run like --jobs 1 plus wasted work.)
#[test]
fn worker_runs_of_bags_with_their_own_stamped_maps_are_taken() {
    use map_scorer::replay::{replay, ReplayOptions};
    let dir = temp("worker_runs");
    let bags: Vec<PathBuf> = (0..6).map(|d| write_drive(&dir, d, None)).collect();
    let run = |jobs: usize| {
        replay(
            &bags,
            &ReplayOptions {
                jobs,
                ..ReplayOptions::new(
                    map_scorer::params::Params::default(),
                    dir.join(format!("state{jobs}")),
                    dir.join(format!("out{jobs}")),
                )
            },
        )
        .unwrap()
    };
    let one = run(1);
    let three = run(3);
    assert_eq!((one.completed, three.completed), (6, 6));
    // Bag 0, which brings the map, is replayed alone (no map was known: a worker run
    // beside it would start without one); every other bag is taken from its worker run,
    // started from that map, and none is redone.
    assert_eq!((one.worker_runs_taken, three.worker_runs_taken), (0, 5));
    assert_eq!(three.worker_runs_redone, 0);
    assert_eq!(
        std::fs::read(dir.join("out1/scored_map.csv")).unwrap(),
        std::fs::read(dir.join("out3/scored_map.csv")).unwrap()
    );
}

/// Sensors through replay: scans of the configured frame are the sensor's, scans of any
/// other frame are dropped and counted, the sensors are recorded in the state and a replay
/// with other sensors into it is refused, naming the field.
#[test]
fn replay_takes_scans_by_their_sensors_frame_and_records_the_sensors() {
    let dir = temp("sensors");
    let bags = [write_drive(&dir, 0, None), write_drive(&dir, 1, None)];
    let bags: Vec<&Path> = bags.iter().map(PathBuf::as_path).collect();
    let sensor = |frame: &str, fov: f64| {
        let path = dir.join(format!("sensors_{frame}_{fov}.yaml"));
        std::fs::write(
            &path,
            format!(
                "map_scorer:\n  ros__parameters:\n    sensors: [front]\n    front:\n      \
                 frame_id: {frame}\n      fov_deg: {fov:?}\n      range_m: 15.0\n      \
                 mount: [0.5, 0.0, 0.0]\n"
            ),
        )
        .unwrap();
        path
    };
    let params = sensor("base_link", 90.0);
    let (ok, err) = replay(
        &dir.join("state"),
        &dir.join("out"),
        &bags,
        &["--params-file", params.to_str().unwrap()],
    );
    assert!(ok, "{err}");
    let s = summary(&dir.join("out"));
    assert_eq!(s["sessions"], 2);
    assert_eq!(s["messages"]["unknown_sensor"], 0);
    let marker = std::fs::read_to_string(dir.join("state/state.json")).unwrap();
    assert!(marker.contains(r#""frame_id":"base_link""#), "{marker}");
    // Without sensors the same bags give a summary without the key, and other evidence.
    let (ok, err) = replay(&dir.join("plain"), &dir.join("plain_out"), &bags, &[]);
    assert!(ok, "{err}");
    let plain = summary(&dir.join("plain_out"));
    assert!(plain["messages"].get("unknown_sensor").is_none(), "{plain}");
    let table = |out: &str| std::fs::read_to_string(dir.join(out).join("scored_map.csv")).unwrap();
    assert_ne!(table("out"), table("plain_out"));
    // Another field of view into the same state: refused, the field named, nothing changed.
    let wider = sensor("base_link", 120.0);
    let (ok, err) = replay(
        &dir.join("state"),
        &dir.join("out2"),
        &bags,
        &["--params-file", wider.to_str().unwrap()],
    );
    assert!(
        !ok && err.contains("front.fov_deg = 90 but 120 is in force"),
        "{err}"
    );
    // A frame that no sensor has: every scan dropped, counted and warned about once.
    let camera = sensor("camera", 90.0);
    let (ok, err) = replay(
        &dir.join("state_camera"),
        &dir.join("out_camera"),
        &bags,
        &["--params-file", camera.to_str().unwrap()],
    );
    assert!(ok, "{err}");
    let s = summary(&dir.join("out_camera"));
    assert_eq!(s["messages"]["unknown_sensor"], 1000, "{s}");
    let summary_text = std::fs::read_to_string(dir.join("out_camera/summary.json")).unwrap();
    assert!(
        summary_text.contains("\"unknown_sensor\": 1000"),
        "{summary_text}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// How a drive's vehicle pose and sensor mount reach a [`tf_drive`] bag.
#[derive(Clone, Copy, PartialEq)]
enum Feed {
    /// Poses on the pose topic in the map frame; the mount in the parameters.
    MapPoses,
    /// Poses on the pose topic in the odom frame, brought into the map frame through /tf.
    OdomPoses,
    /// No pose topic: /tf (map -> odom at 1 Hz, odom -> base_link with every pose) and
    /// /tf_static (base_link -> camera), `pose_source: tf` and the mount from tf.
    TfOnly,
}

/// The camera's mount on the vehicle.
const CAMERA_MOUNT: [f64; 3] = [0.5, 0.25, 30.0];

/// map -> odom at `t` seconds into the drive: the odometry's drift, growing linearly (so
/// the buffer's linear interpolation between the 1 Hz transforms is exact).
fn odom_in_map(t: f64) -> (f64, f64, f64) {
    (5.0 + 0.02 * t, -2.0 + 0.01 * t, 0.3)
}

fn transform(
    parent: &str,
    child: &str,
    stamp: i64,
    (x, y, yaw): (f64, f64, f64),
) -> TransformStamped {
    TransformStamped {
        header: header(stamp, parent),
        child_frame_id: child.into(),
        transform: Transform {
            translation: Vector3 { x, y, z: 0.0 },
            rotation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: (yaw / 2.0).sin(),
                w: (yaw / 2.0).cos(),
            },
        },
    }
}

/// A drive of `drive` with 20 Hz poses, each with a scan in the camera frame (so a pose
/// from tf at each scan stamp is the pose the topic carries), fed as `feed` says.
fn tf_drive(dir: &Path, drive: i64, feed: Feed) -> PathBuf {
    let start = 1_700_000_000_000_000_000 + drive * 86_400_000_000_000;
    let mut bag = BagWriter::create(&dir.join(format!("tf_drive{drive}"))).unwrap();
    let map = LandmarkMap {
        header: header(start, "map"),
        landmarks: landmarks(),
        ..Default::default()
    };
    bag.write("/map/landmarks", RecordedQos::Latched, start as u64, &map)
        .unwrap();
    if feed == Feed::TfOnly {
        let (x, y, yaw) = (
            CAMERA_MOUNT[0],
            CAMERA_MOUNT[1],
            CAMERA_MOUNT[2].to_radians(),
        );
        let statics = TFMessage {
            transforms: vec![transform("base_link", "camera", start, (x, y, yaw))],
        };
        bag.write("/tf_static", RecordedQos::Latched, start as u64, &statics)
            .unwrap();
    }
    for k in 0..1000i64 {
        let stamp = start + 50_000_000 * (k + 1);
        let t = (stamp - start) as f64 / 1e9;
        let (x, y, yaw) = ((k % 500) as f64 * 0.5, 0.2 * (k as f64 / 40.0).sin(), 0.05);
        let log = stamp as u64 + 1_000_000;
        // The vehicle in odom: the map pose seen from the drifting odom frame.
        let (ox, oy, oyaw) = odom_in_map(t);
        let (s, c) = (-oyaw).sin_cos();
        let in_odom = (
            c * (x - ox) - s * (y - oy),
            s * (x - ox) + c * (y - oy),
            yaw - oyaw,
        );
        if feed != Feed::MapPoses && (k % 20 == 0 || k == 999) {
            // map -> odom once a second (and at the end): the poses and scans between two
            // wait for the later one.
            let m = TFMessage {
                transforms: vec![transform("map", "odom", stamp, odom_in_map(t))],
            };
            bag.write("/tf", RecordedQos::Reliable, log, &m).unwrap();
        }
        match feed {
            Feed::TfOnly => {
                let m = TFMessage {
                    transforms: vec![transform("odom", "base_link", stamp, in_odom)],
                };
                bag.write("/tf", RecordedQos::Reliable, log, &m).unwrap();
            }
            Feed::MapPoses | Feed::OdomPoses => {
                let (frame, (px, py, pyaw)) = if feed == Feed::MapPoses {
                    ("map", (x, y, yaw))
                } else {
                    ("odom", in_odom)
                };
                let pose = PoseWithCovarianceStamped {
                    header: header(stamp, frame),
                    pose: PoseWithCovariance {
                        pose: map_scorer::msgs::geometry_msgs::Pose {
                            position: Point {
                                x: px,
                                y: py,
                                z: 0.0,
                            },
                            orientation: Quaternion {
                                x: 0.0,
                                y: 0.0,
                                z: (pyaw / 2.0).sin(),
                                w: (pyaw / 2.0).cos(),
                            },
                        },
                        covariance: [0.01; 36],
                    },
                };
                bag.write("/localisation/pose", RecordedQos::Reliable, log, &pose)
                    .unwrap();
            }
        }
        let matches = landmarks()
            .iter()
            .filter(|l| (l.position.x - x).abs() < 12.0)
            .filter(|l| l.id < 560 || drive == 0)
            .filter(|l| (l.id as i64 + k + drive) % 4 != 0)
            .map(|l| MatchedLandmark {
                landmark_id: l.id,
                observed: Point {
                    x: l.position.x - x,
                    y: l.position.y - y,
                    z: 0.0,
                },
            })
            .collect();
        let scan = MatchedLandmarks {
            header: header(stamp, "camera"),
            matches,
        };
        bag.write(
            "/localisation/matched_landmarks",
            RecordedQos::Reliable,
            log + 1_000_000,
            &scan,
        )
        .unwrap();
    }
    bag.finish().unwrap()
}

/// The numbers of two scored_map.csv files agree within `tol` (relative), the rest exactly.
fn assert_tables_close(a: &str, b: &str, tol: f64, what: &str) {
    let (la, lb): (Vec<&str>, Vec<&str>) = (a.lines().collect(), b.lines().collect());
    assert_eq!(la.len(), lb.len(), "{what}: rows");
    assert_eq!(la[0], lb[0], "{what}: header");
    for (ra, rb) in la.iter().zip(&lb).skip(1) {
        for (x, y) in ra.split(',').zip(rb.split(',')) {
            match (x.parse::<f64>(), y.parse::<f64>()) {
                (Ok(u), Ok(v)) => assert!(
                    (u.is_nan() && v.is_nan())
                        || (u - v).abs() <= tol * u.abs().max(v.abs()).max(1.0),
                    "{what}: {u} vs {v} in\n{ra}\n{rb}"
                ),
                _ => assert_eq!(x, y, "{what}:\n{ra}\n{rb}"),
            }
        }
    }
}

/// The transform tree: poses from /tf alone (`pose_source: tf`), poses in the odom frame
/// brought into the map frame, and a camera mounted where /tf_static says give the scores
/// and decisions that map-frame poses and the mount in the parameters give; a link that
/// never comes drops the scans as no_transform, counted and warned about.
#[test]
fn the_transform_tree_gives_what_map_poses_and_a_configured_mount_give() {
    let dir = temp("tf");
    let params = |name: &str, extra: &str, mount: bool| {
        let path = dir.join(format!("{name}.yaml"));
        let mount = if mount {
            format!("      mount: {CAMERA_MOUNT:?}\n")
        } else {
            String::new()
        };
        std::fs::write(
            &path,
            format!(
                "map_scorer:\n  ros__parameters:\n{extra}    sensors: [camera]\n    camera:\n      \
                 fov_deg: 90.0\n      range_m: 15.0\n{mount}"
            ),
        )
        .unwrap();
        path
    };
    let run = |name: &str, feed: Feed, params: &Path| {
        let bag_dir = dir.join(format!("bags_{name}"));
        std::fs::create_dir_all(&bag_dir).unwrap();
        let bags = [
            tf_drive(&bag_dir, 0, feed),
            tf_drive(&bag_dir, 1, feed),
            tf_drive(&bag_dir, 2, feed),
        ];
        let bags: Vec<&Path> = bags.iter().map(PathBuf::as_path).collect();
        let out = dir.join(format!("out_{name}"));
        let (ok, err) = replay(
            &dir.join(format!("state_{name}")),
            &out,
            &bags,
            &["--params-file", params.to_str().unwrap()],
        );
        assert!(ok, "{name}: {err}");
        (
            std::fs::read_to_string(out.join("scored_map.csv")).unwrap(),
            summary(&out),
            err,
        )
    };
    let (reference, s, _) = run("map", Feed::MapPoses, &params("map", "", true));
    assert!(
        s["messages"].get("no_transform").is_none(),
        "no tf in play: {s}"
    );
    assert_eq!(s["sessions"], 3);
    let (odom, s, err) = run("odom", Feed::OdomPoses, &params("odom", "", true));
    assert_eq!(s["messages"]["no_transform"], 0, "{s} {err}");
    assert_tables_close(&reference, &odom, 1e-9, "poses in odom");
    let tf_params = params("tf", "    pose_source: tf\n", false);
    let (tf, s, err) = run("tf", Feed::TfOnly, &tf_params);
    assert_eq!(s["messages"]["no_transform"], 0, "{s} {err}");
    assert!(s["messages"]["transforms"].as_u64().unwrap() > 3000, "{s}");
    assert_tables_close(&reference, &tf, 1e-9, "poses and the mount from tf");
    // Worker runs of the same bags give the same bytes (the mounts resolved afresh per bag).
    let bags: Vec<PathBuf> = (0..3)
        .map(|k| dir.join(format!("bags_tf/tf_drive{k}")))
        .collect();
    let bags: Vec<&Path> = bags.iter().map(PathBuf::as_path).collect();
    let (ok, err) = replay(
        &dir.join("state_tf_jobs"),
        &dir.join("out_tf_jobs"),
        &bags,
        &["--params-file", tf_params.to_str().unwrap(), "--jobs", "2"],
    );
    assert!(ok, "{err}");
    let jobs = std::fs::read_to_string(dir.join("out_tf_jobs/scored_map.csv")).unwrap();
    assert_eq!(jobs, tf, "--jobs 2");
    // A base frame the tree does not have: every scan waits, then is dropped as
    // no_transform with one warning naming the link.
    let missing = dir.join("missing.yaml");
    let bag = tf_drive(&dir, 5, Feed::TfOnly);
    std::fs::write(
        &missing,
        "map_scorer:\n  ros__parameters:\n    pose_source: tf\n    base_frame: chassis\n",
    )
    .unwrap();
    // Not --quiet: the warnings are what is checked.
    let output = Command::new(env!("CARGO_BIN_EXE_map_scorer"))
        .args(["replay", "--state"])
        .arg(dir.join("state_missing"))
        .arg("--out")
        .arg(dir.join("out_missing"))
        .arg("--params-file")
        .arg(&missing)
        .arg(&bag)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(output.status.success(), "{err}");
    let s = summary(&dir.join("out_missing"));
    assert_eq!(s["messages"]["no_transform"], 1000, "{s}");
    assert_eq!(
        err.matches("counted as no_transform").count(),
        1,
        "one warning per link: {err}"
    );
    assert!(
        err.contains("map -> chassis") && err.contains("'chassis'"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
