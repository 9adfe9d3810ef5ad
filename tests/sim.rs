//! `map_scorer simulate` and `map_scorer eval` end to end on a small campus: determinism,
//! bags that replay with the default configuration, the evaluation's outputs, clear errors.

use map_scorer::cli;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("map_scorer_sim_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn run(args: &[&str]) -> anyhow::Result<std::process::ExitCode> {
    let mut all = vec!["map_scorer"];
    all.extend_from_slice(args);
    cli::run(all)
}

/// Every file under `dir` with its bytes, by relative path.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn the_same_seed_writes_the_same_bytes_and_another_seed_does_not() {
    let base = temp("determinism");
    let (a, b, c) = (base.join("a"), base.join("b"), base.join("c"));
    for (dir, seed) in [(&a, "3"), (&b, "3"), (&c, "4")] {
        run(&[
            "simulate",
            "--out",
            dir.to_str().unwrap(),
            "--seed",
            seed,
            "--weeks",
            "4",
            "--heldout",
            "1",
        ])
        .unwrap();
    }
    let (fa, fb, fc) = (files(&a), files(&b), files(&c));
    let names: Vec<&str> = fa.iter().map(|(n, _)| n.as_str()).collect();
    assert!(names.contains(&"ground_truth.csv"), "{names:?}");
    assert!(
        names.contains(&"week_00/metadata.yaml") && names.contains(&"week_03/week_03_0.mcap"),
        "{names:?}"
    );
    assert_eq!(fa, fb, "same seed, different bytes");
    assert_ne!(fa, fc);
    // The ground truth: a header and all three kinds.
    let gt = String::from_utf8(
        fa.iter()
            .find(|(n, _)| n == "ground_truth.csv")
            .unwrap()
            .1
            .clone(),
    )
    .unwrap();
    let mut lines = gt.lines();
    assert_eq!(lines.next(), Some("id,kind,removed_week"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    for kind in ["static", "transient", "removed"] {
        assert!(rows.iter().any(|r| r[1] == kind), "no {kind}");
    }
    assert!(rows.iter().all(|r| (r[1] == "removed") == (r[2] != "-1")));
    // Every topic the issue names, with its type.
    let meta = String::from_utf8(
        fa.iter()
            .find(|(n, _)| n == "week_01/metadata.yaml")
            .unwrap()
            .1
            .clone(),
    )
    .unwrap();
    let info = map_scorer::bag::metadata::MetadataFile::parse(&meta)
        .unwrap()
        .rosbag2_bagfile_information;
    let topics: Vec<(&str, &str)> = info
        .topics_with_message_count
        .iter()
        .map(|t| {
            (
                t.topic_metadata.name.as_str(),
                t.topic_metadata.type_name.as_str(),
            )
        })
        .collect();
    for (topic, ty) in [
        (
            "/localisation/pose",
            "geometry_msgs/msg/PoseWithCovarianceStamped",
        ),
        (
            "/localisation/matched_landmarks",
            "map_scorer_msgs/msg/MatchedLandmarks",
        ),
        ("/odom", "nav_msgs/msg/Odometry"),
        ("/ground_truth/pose", "geometry_msgs/msg/PoseStamped"),
        ("/map/landmarks", "map_scorer_msgs/msg/LandmarkMap"),
    ] {
        assert!(topics.contains(&(topic, ty)), "{topic} in\n{meta}");
    }
}

#[test]
fn bad_simulate_arguments_are_refused_clearly() {
    let base = temp("bad_sim");
    let out = base.join("x");
    let e = run(&["simulate", "--out", out.to_str().unwrap(), "--weeks", "2"]).unwrap_err();
    assert!(format!("{e:#}").contains("--weeks"), "{e:#}");
    let e = run(&[
        "simulate",
        "--out",
        out.to_str().unwrap(),
        "--weeks",
        "5",
        "--heldout",
        "4",
    ])
    .unwrap_err();
    assert!(format!("{e:#}").contains("--heldout"), "{e:#}");
    // Huge counts: a clear error, no overflow (the heldout check once added 2 to it).
    let e = run(&[
        "simulate",
        "--out",
        out.to_str().unwrap(),
        "--weeks",
        "5",
        "--heldout",
        "4294967295",
    ])
    .unwrap_err();
    assert!(format!("{e:#}").contains("--heldout"), "{e:#}");
    let e = run(&[
        "simulate",
        "--out",
        out.to_str().unwrap(),
        "--weeks",
        "4000000",
    ])
    .unwrap_err();
    assert!(
        format!("{e:#}").contains("--weeks must be at most"),
        "{e:#}"
    );
    assert!(!out.exists(), "nothing is written for a refused config");
    run(&[
        "simulate",
        "--out",
        out.to_str().unwrap(),
        "--weeks",
        "3",
        "--heldout",
        "1",
    ])
    .unwrap();
    let e = run(&[
        "simulate",
        "--out",
        out.to_str().unwrap(),
        "--weeks",
        "3",
        "--heldout",
        "1",
    ])
    .unwrap_err();
    assert!(
        format!("{e:#}").contains("already holds a simulation"),
        "{e:#}"
    );
}

#[test]
fn simulated_bags_replay_with_the_defaults_and_evaluate() {
    let base = temp("eval");
    let sim = base.join("sim");
    run(&[
        "simulate",
        "--out",
        sim.to_str().unwrap(),
        "--seed",
        "5",
        "--weeks",
        "6",
        "--heldout",
        "1",
    ])
    .unwrap();
    let state = base.join("state");
    let replay_out = base.join("replay");
    let mut args = vec![
        "replay".to_string(),
        "--quiet".into(),
        "--state".into(),
        state.display().to_string(),
        "--out".into(),
        replay_out.display().to_string(),
    ];
    for w in 1..5 {
        args.push(sim.join(format!("week_{w:02}")).display().to_string());
    }
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    run(&refs).unwrap();
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(replay_out.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["sessions"], 4);
    assert_eq!(summary["messages"]["failed"], 0);
    assert!(summary["landmarks"].as_u64().unwrap() > 100);

    let eval_out = base.join("eval");
    let heldout = sim.join("week_05");
    run(&[
        "eval",
        "--state",
        state.to_str().unwrap(),
        "--out",
        eval_out.to_str().unwrap(),
        "--bag",
        heldout.to_str().unwrap(),
        "--drop-rates",
        "0,0.5,0.9",
        "--seeds",
        "2",
    ])
    .unwrap();
    let csv = std::fs::read_to_string(eval_out.join("eval.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("scorer,drop_rate,bag,sigma_max_m,rmse_m,failed")
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    assert_eq!(rows.len(), 3 * 3);
    // With the whole map the held-out drive localises well.
    let full = rows
        .iter()
        .find(|r| r[0] == "score" && r[1] == "0")
        .unwrap();
    let (sigma, rmse): (f64, f64) = (full[3].parse().unwrap(), full[4].parse().unwrap());
    assert!(sigma < 0.5 && rmse < 0.5, "{full:?}");
    assert_eq!(full[5], "0");
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(eval_out.join("eval.json")).unwrap())
            .unwrap();
    for k in ["score", "baseline", "random"] {
        let r = doc["failure_drop_rate"][k].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&r), "{k}: {r}");
    }
    assert_eq!(doc["random_failure_rates"].as_array().unwrap().len(), 2);
    let png = std::fs::read(eval_out.join("sigma_vs_drop_rate.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");

    // Bad input: clear errors, no panic.
    let eval = |extra: &[&str]| {
        let mut a = vec![
            "eval",
            "--state",
            state.to_str().unwrap(),
            "--out",
            eval_out.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        format!("{:#}", run(&a).unwrap_err())
    };
    let h = heldout.to_str().unwrap();
    assert!(eval(&["--bag", h, "--drop-rates", "0:1.5"]).contains("--drop-rates"));
    assert!(eval(&["--bag", h, "--drop-rates", "0,1"]).contains("outside [0, 1)"));
    assert!(eval(&["--bag", h, "--scorers", "best"]).contains("unknown scorer"));
    assert!(eval(&["--bag", h, "--seeds", "10001"]).contains("--seeds must be at most 10000"));
    let missing = base.join("nothing");
    assert!(eval(&["--bag", missing.to_str().unwrap()]).contains("no such file"));
    // A bag without odometry: the replay's output bag holds only maps.
    let no_odom = replay_out.join("bag");
    assert!(eval(&["--bag", no_odom.to_str().unwrap()]).contains("no odometry"));
    let e = run(&[
        "eval",
        "--state",
        missing.to_str().unwrap(),
        "--out",
        eval_out.to_str().unwrap(),
        "--bag",
        h,
    ])
    .unwrap_err();
    assert!(
        format!("{e:#}").contains("no such state directory"),
        "{e:#}"
    );
    let empty = base.join("empty_state");
    std::fs::create_dir_all(&empty).unwrap();
    let e = run(&[
        "eval",
        "--state",
        empty.to_str().unwrap(),
        "--out",
        eval_out.to_str().unwrap(),
        "--bag",
        h,
    ])
    .unwrap_err();
    assert!(
        format!("{e:#}").contains("not a map_scorer state directory"),
        "{e:#}"
    );
}
