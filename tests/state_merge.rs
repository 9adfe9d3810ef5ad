//! `map_scorer state merge` and `vehicle_id` end to end: simulated weekly drives split
//! between two vehicles, each replayed into its own state, merge into the state one replay
//! of all the drives leaves (model, scores, selection and prior map byte for byte); the
//! same bag driven by two vehicles stays two sessions; what must not merge is refused.

use map_scorer::core::LandmarkInfo;
use map_scorer::selection::policy::SelectionInForce;
use map_scorer::store::StateStore;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// A fresh path for `name` under the target directory's scratch space (Cargo's
/// CARGO_TARGET_TMPDIR, one test process of this file at a time): each run replaces the
/// last run's, and nothing is left in the system's temporary directory.
fn temp(name: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("state_merge");
    fs::create_dir_all(&root).unwrap();
    let dir = root.join(name);
    let _ = fs::remove_dir_all(&dir);
    dir
}

/// The path of `name` under the scratch space as a replay left it (not cleared).
fn temp_kept(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("state_merge")
        .join(name)
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_map_scorer"))
        .args(args)
        .output()
        .unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = run(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Seven simulated weekly drives (seed 3), simulated once for the whole file.
fn weeks() -> &'static Vec<PathBuf> {
    static WEEKS: OnceLock<Vec<PathBuf>> = OnceLock::new();
    WEEKS.get_or_init(|| {
        let dir = temp("sim");
        ok(&[
            "simulate",
            "--out",
            path(&dir),
            "--seed",
            "3",
            "--weeks",
            "7",
            "--heldout",
            "1",
        ]);
        (0..7).map(|w| dir.join(format!("week_{w:02}"))).collect()
    })
}

/// A parameter file naming the vehicle (and any other lines).
fn params_file(name: &str, lines: &str) -> PathBuf {
    let file = temp(name).with_extension("yaml");
    fs::write(&file, format!("map_scorer:\n  ros__parameters:\n{lines}")).unwrap();
    file
}

/// Replays `bags` into the new state `name`, with the parameter file's lines.
fn replay(name: &str, lines: &str, bags: &[&PathBuf]) -> PathBuf {
    let state = temp(name);
    let out = temp(&format!("{name}_out"));
    let file = params_file(name, lines);
    let mut args = vec![
        "replay",
        "--quiet",
        "--jobs",
        "1",
        "--params-file",
        path(&file),
        "--state",
        path(&state),
        "--out",
        path(&out),
    ];
    args.extend(bags.iter().map(|b| path(b)));
    ok(&args);
    state
}

fn vehicle(id: &str) -> String {
    format!("    vehicle_id: \"{id}\"\n")
}

fn merge(out: &Path, extra: &[&str], states: &[&PathBuf]) -> Output {
    let mut args = vec!["state", "merge", "--out", path(out)];
    args.extend_from_slice(extra);
    args.extend(states.iter().map(|s| path(s)));
    run(&args)
}

/// The stdout of a merge that must succeed.
fn merged_ok(out: &Path, states: &[&PathBuf]) -> String {
    let done = merge(out, &[], states);
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    String::from_utf8_lossy(&done.stdout).into_owned()
}

fn read(dir: &Path, file: &str) -> Vec<u8> {
    fs::read(dir.join(file)).unwrap_or_else(|e| panic!("{}/{file}: {e}", dir.display()))
}

fn vehicles_of(dir: &Path) -> Vec<String> {
    let (store, _) = StateStore::open_read_only(dir).unwrap();
    store
        .sessions()
        .unwrap()
        .into_iter()
        .map(|s| s.id.vehicle)
        .collect()
}

#[test]
fn two_vehicles_states_merge_into_what_one_replay_of_all_their_bags_leaves() {
    let w = weeks();
    // Vehicle a drove the even weeks, b the odd ones.
    let a = replay("a", &vehicle("car_a"), &[&w[0], &w[2], &w[4], &w[6]]);
    let b = replay("b", &vehicle("car_b"), &[&w[1], &w[3], &w[5]]);
    let one = replay(
        "one",
        "    session_gap_s: 60.0\n",
        &w.iter().collect::<Vec<_>>(),
    );
    let merged = temp("ab");
    let text = merged_ok(&merged, &[&a, &b]);
    assert!(
        text.contains("7 session(s) (0 found twice, counted once) of vehicle(s) car_a, car_b"),
        "{text}"
    );
    assert_eq!(
        vehicles_of(&merged),
        ["car_a", "car_b", "car_a", "car_b", "car_a", "car_b", "car_a"]
    );
    let inspect = ok(&["state", "inspect", path(&merged)]);
    assert!(
        inspect.contains("[car_a]") && inspect.contains("[car_b]"),
        "{inspect}"
    );
    // The sessions carry their vehicle; everything derived from them is the one replay's.
    for file in ["model.json", "landmarks.json"] {
        assert!(
            read(&merged, file) == read(&one, file),
            "{file} differs from the one replay's"
        );
    }
    // The merged state goes on like any other: a replay of another drive into it and into
    // the one replay's state gives the same model again.
    let extra = temp("extra_drive");
    for state in [&merged, &one] {
        let f = params_file("extra", &vehicle("car_a"));
        ok(&[
            "replay",
            "--quiet",
            "--params-file",
            path(&f),
            "--state",
            path(state),
            "--out",
            path(&extra),
            path(&w[3]),
        ]);
    }
    // Week 3 by car_a is a new session in both (car_b drove it in the merge's inputs).
    assert_eq!(vehicles_of(&merged).len(), 8);
    assert!(read(&merged, "model.json") == read(&one, "model.json"));
}

/// `state merge --tables`: the merged state's tables are the one replay's, byte for byte, and
/// summary.json's figures of the state too; its reading counts nothing (no bag was read).
#[test]
fn merge_tables_are_what_one_replay_of_all_the_bags_writes() {
    let w = weeks();
    let a = replay("tables_a", &vehicle("car_a"), &[&w[0], &w[2], &w[4], &w[6]]);
    let b = replay("tables_b", &vehicle("car_b"), &[&w[1], &w[3], &w[5]]);
    replay(
        "tables_one",
        "    session_gap_s: 60.0\n",
        &w.iter().collect::<Vec<_>>(),
    );
    let one_out = temp_kept("tables_one_out");
    let merged = temp("tables_ab");
    let tables = temp("tables_ab_tables");
    let done = merge(&merged, &["--tables", path(&tables)], &[&a, &b]);
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    for file in ["scored_map.csv", "pruned_map.csv"] {
        assert!(
            read(&tables, file) == read(&one_out, file),
            "{file} differs from the one replay's"
        );
    }
    // candidate_map.csv, but for the ids: a candidate's id hashes the session that founded
    // it, whose identity holds the vehicle, and the one replay names none.
    let without_ids = |dir: &Path| -> Vec<String> {
        String::from_utf8(read(dir, "candidate_map.csv"))
            .unwrap()
            .lines()
            .map(|l| l.split_once(',').unwrap().1.to_string())
            .collect()
    };
    assert!(
        without_ids(&tables) == without_ids(&one_out),
        "candidate_map.csv differs from the one replay's"
    );
    // Both vehicles saw the new objects: each proposal of the merged state is a candidate in
    // each vehicle's own state, and the merged state holds one proposal there, over the
    // sessions of both.
    let candidates = |dir: &Path| -> Vec<(String, f64, f64, String, u64)> {
        String::from_utf8(read(dir, "candidate_map.csv"))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| {
                let c: Vec<&str> = l.split(',').collect();
                // id, x, y, class, ... sessions_observed (12), ... decision (17)
                let at = |i: usize| c[i].to_string();
                (
                    at(3),
                    c[1].parse().unwrap(),
                    c[2].parse().unwrap(),
                    at(17),
                    c[12].parse().unwrap(),
                )
            })
            .collect()
    };
    let near = |rows: &[(String, f64, f64, String, u64)], class: &str, x: f64, y: f64| {
        rows.iter()
            .filter(|r| r.0 == class && (r.1 - x).hypot(r.2 - y) <= 0.5)
            .cloned()
            .collect::<Vec<_>>()
    };
    let (in_a, in_b, in_merged) = (
        candidates(&temp_kept("tables_a_out")),
        candidates(&temp_kept("tables_b_out")),
        candidates(&tables),
    );
    let proposed: Vec<_> = in_merged.iter().filter(|r| r.3 == "proposed").collect();
    assert!(!proposed.is_empty());
    let mut seen_by_both = 0;
    for (class, x, y, _, sessions) in proposed {
        let here = near(&in_merged, class, *x, *y);
        assert_eq!(
            here.iter().filter(|r| r.3 == "proposed").count(),
            1,
            "{here:?}"
        );
        // Each vehicle's candidate of this object: its nearest one (a landmark's missed
        // detections may have founded another within the radius).
        let nearest = |rows: &[(String, f64, f64, String, u64)]| {
            near(rows, class, *x, *y).into_iter().min_by(|p, q| {
                let d = |r: &(String, f64, f64, String, u64)| (r.1 - x).hypot(r.2 - y);
                d(p).total_cmp(&d(q))
            })
        };
        if let (Some(a_here), Some(b_here)) = (nearest(&in_a), nearest(&in_b)) {
            seen_by_both += 1;
            // The sessions of both vehicles: more than either's, at most their sum.
            assert!(
                *sessions > a_here.4.max(b_here.4) && *sessions <= a_here.4 + b_here.4,
                "merged {sessions} sessions; a {a_here:?}; b {b_here:?}"
            );
        }
    }
    assert!(seen_by_both > 0, "no proposal was seen by both vehicles");
    let json = |dir: &Path| -> serde_json::Value {
        serde_json::from_slice(&read(dir, "summary.json")).unwrap()
    };
    let (merged_summary, one_summary) = (json(&tables), json(&one_out));
    for key in [
        "sessions",
        "landmarks",
        "kept",
        "threshold",
        "decisions",
        "selection",
        "drops",
        "model",
    ] {
        assert_eq!(merged_summary[key], one_summary[key], "summary.json {key}");
    }
    assert_eq!(merged_summary["messages"]["read"], 0);
    assert_eq!(merged_summary["files"], serde_json::json!([]));
    assert_eq!(merged_summary["sessions_completed_now"], 0);

    // --no-refit leaves no model; a merge of such merges (a tree) refits at its root to the
    // same bytes as the flat merge.
    let (half_a, half_b) = (temp("tables_nr_a"), temp("tables_nr_b"));
    for (out, input) in [(&half_a, &a), (&half_b, &b)] {
        let done = merge(out, &["--no-refit"], &[input]);
        assert!(
            done.status.success(),
            "{}",
            String::from_utf8_lossy(&done.stderr)
        );
        assert!(String::from_utf8_lossy(&done.stdout).contains("model not refitted"));
        assert!(!out.join("model.json").exists());
    }
    let root = temp("tables_nr_root");
    merged_ok(&root, &[&half_a, &half_b]);
    for file in ["model.json", "landmarks.json"] {
        assert!(
            read(&root, file) == read(&merged, file),
            "{file}: tree vs flat"
        );
    }
    let both = merge(
        &temp("tables_nr_both"),
        &["--no-refit", "--tables", path(&tables)],
        &[&a],
    );
    assert!(!both.status.success(), "--tables needs the refit");
}

#[test]
fn the_same_bag_driven_by_two_vehicles_is_two_sessions_and_a_state_merged_with_itself_counts_each_once(
) {
    let w = weeks();
    let a = replay("same_a", &vehicle("car_a"), &[&w[0], &w[1]]);
    let b = replay("same_b", &vehicle("car_b"), &[&w[0], &w[1]]);
    let merged = temp("same_ab");
    assert!(merge(&merged, &[], &[&a, &b]).status.success());
    assert_eq!(vehicles_of(&merged), ["car_a", "car_b", "car_a", "car_b"]);
    let names: Vec<_> = fs::read_dir(merged.join("sessions")).unwrap().collect();
    assert_eq!(names.len(), 4, "one file per vehicle's session");
    // A state merged with itself (or a copy of it): each session once, the same model.
    let twice = temp("same_aa");
    let out = merge(&twice, &[], &[&a, &a]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("2 session(s) (2 found twice, counted once)"),
        "{text}"
    );
    assert!(read(&twice, "model.json") == read(&a, "model.json"));
    // The same bag replayed again into one vehicle's state is the same session (the
    // vehicle given by the flag this time); by another vehicle, another one.
    let again = temp("again_out");
    for vehicle in ["car_a", "car_c"] {
        ok(&[
            "replay",
            "--quiet",
            "--vehicle-id",
            vehicle,
            "--state",
            path(&a),
            "--out",
            path(&again),
            path(&w[1]),
        ]);
    }
    assert_eq!(vehicles_of(&a), ["car_a", "car_a", "car_c"]);
}

#[test]
fn states_of_other_accumulator_parameters_do_not_merge_and_nothing_is_written() {
    let w = weeks();
    let a = replay("params_a", &vehicle("car_a"), &[&w[0]]);
    let b = replay(
        "params_b",
        &format!("{}    bearing_bin_deg: 2.0\n", vehicle("car_b")),
        &[&w[1]],
    );
    let merged = temp("params_ab");
    let out = merge(&merged, &[], &[&a, &b]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("bearing_bin_deg"), "{err}");
    assert!(!merged.exists(), "nothing written on a refusal");
    // Nor over a directory that holds something.
    fs::create_dir_all(&merged).unwrap();
    fs::write(merged.join("keep.txt"), "x").unwrap();
    let out = merge(&merged, &[], &[&a]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("not empty"));
    assert!(merged.join("keep.txt").exists());
}

#[test]
fn operator_selections_must_agree_or_one_is_named() {
    let w = weeks();
    let a = replay("sel_a", &vehicle("car_a"), &[&w[0], &w[2]]);
    let b = replay("sel_b", &vehicle("car_b"), &[&w[1]]);
    let ids: Vec<u64> = {
        let (store, _) = StateStore::open_read_only(&b).unwrap();
        let landmarks: Vec<LandmarkInfo> = store.landmarks().unwrap().unwrap();
        landmarks.iter().take(3).map(|l| l.id).collect()
    };
    let pinned = SelectionInForce {
        keep_ids: ids.iter().copied().collect(),
        ..SelectionInForce::default()
    };
    {
        // The operator pinned three landmarks on vehicle b's node.
        let params = StateStore::open_read_only(&b)
            .unwrap()
            .0
            .recorded_parameters()
            .clone();
        let (store, _) = StateStore::open(&b, &params).unwrap();
        store.save_selection(&pinned).unwrap();
    }
    let merged = temp("sel_ab");
    let out = merge(&merged, &[], &[&a, &b]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("--selection-from"), "{err}");
    assert!(!merged.exists());
    let out = merge(&merged, &["--selection-from", path(&b)], &[&a, &b]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (store, _) = StateStore::open_read_only(&merged).unwrap();
    assert_eq!(store.selection::<SelectionInForce>().unwrap(), Some(pinned));
    // The pins are in force in the merged model: those landmarks are kept.
    let model: serde_json::Value = serde_json::from_slice(&read(&merged, "model.json")).unwrap();
    for id in ids {
        let row = model["scores"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r[0] == id)
            .unwrap();
        assert_eq!(row[2], true, "pinned landmark {id}");
    }
}

#[test]
fn each_landmark_comes_from_its_newest_map_and_every_position_change_is_reported() {
    let w = weeks();
    let a = replay("map_a", &vehicle("car_a"), &[&w[0], &w[2]]);
    let b = replay("map_b", &vehicle("car_b"), &[&w[1]]);
    let (store_a, _) = StateStore::open_read_only(&a).unwrap();
    let table_a: Vec<LandmarkInfo> = store_a.landmarks().unwrap().unwrap();
    let newest = table_a.iter().filter_map(|l| l.map_stamp).max().unwrap();
    // Vehicle b got a newer map that moves one landmark and leaves out another.
    let (store_b, _) = StateStore::open_read_only(&b).unwrap();
    let mut table_b: Vec<LandmarkInfo> = store_b.landmarks().unwrap().unwrap();
    let (moved, left_out) = (table_b[4].id, table_b[5].id);
    for l in &mut table_b {
        l.map_stamp = Some(newest + 1);
    }
    table_b[4].position[0] += 2.5;
    table_b[5].in_latest_map = false;
    table_b[5].map_stamp = table_a[5].map_stamp;
    let (writable, _) = StateStore::open(&b, store_b.recorded_parameters()).unwrap();
    writable.save_landmarks(&table_b).unwrap();
    let merged = temp("map_ab");
    let text = merged_ok(&merged, &[&a, &b]);
    assert!(
        text.contains(&format!("moved: landmark {moved}:")),
        "{text}"
    );
    assert!(text.contains("1 position change(s)"), "{text}");
    let (store, _) = StateStore::open_read_only(&merged).unwrap();
    let table: Vec<LandmarkInfo> = store.landmarks().unwrap().unwrap();
    let by_id = |id: u64| *table.iter().find(|l| l.id == id).unwrap();
    assert_eq!(by_id(moved).position, table_b[4].position);
    assert!(by_id(moved).in_latest_map);
    // Left out of the newest map: not in the merged latest map.
    assert!(!by_id(left_out).in_latest_map);
    // The order is a's table, then what b added (nothing here).
    assert_eq!(
        table.iter().map(|l| l.id).collect::<Vec<_>>(),
        table_a.iter().map(|l| l.id).collect::<Vec<_>>()
    );
}

/// One session id with two contents in two states is damage or a foreign writer, never two
/// drives: refused, naming the session and both states, and nothing is written.
#[test]
fn one_session_with_two_contents_is_refused() {
    let w = weeks();
    let a = replay("twice_a", &vehicle("car_a"), &[&w[0]]);
    let b = replay("twice_b", &vehicle("car_a"), &[&w[0]]);
    let params = StateStore::open_read_only(&b)
        .unwrap()
        .0
        .recorded_parameters()
        .clone();
    let (store, _) = StateStore::open(&b, &params).unwrap();
    let mut record = store.sessions().unwrap().remove(0);
    record.distance_m += 1.0;
    // A stored session is never rewritten: remove it, then store the altered one.
    fs::remove_file(store.stored_session_path(&record.id).unwrap()).unwrap();
    store.save_session(&record).unwrap();
    let merged = temp("twice_ab");
    let out = merge(&merged, &[], &[&a, &b]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("different contents") && err.contains("vehicle 'car_a'"),
        "{err}"
    );
    assert!(!merged.exists(), "nothing written on a refusal");
}
