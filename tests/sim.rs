//! `map_scorer simulate` and `map_scorer eval` end to end on a small campus: determinism,
//! the topics of the bags (the raw detections and their truth with every scan), bags that
//! replay with the default configuration, the evaluation's outputs, clear errors.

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
    // Every topic a week's bag must carry, with its type.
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
        ("/perception/detections", "map_scorer_msgs/msg/Detections"),
        (
            "/ground_truth/detections",
            "map_scorer_msgs/msg/DetectionSources",
        ),
    ] {
        assert!(topics.contains(&(topic, ty)), "{topic} in\n{meta}");
    }
    // A training week and the held-out one carry the raw detections and their truth.
    let ids: Vec<i64> = rows.iter().map(|r| r[0].parse().unwrap()).collect();
    for week in ["week_01", "week_03"] {
        check_detection_topics(&a.join(week), &ids);
    }
}

/// Every scan of the bag at `dir` has one Detections and one DetectionSources message,
/// stamped (log time and header) like its MatchedLandmarks, with as many source ids as
/// detections; the ids are -1 or prior-map ids (`ids`); the matches are some of the
/// detections, mostly of their true sources.
fn check_detection_topics(dir: &Path, ids: &[i64]) {
    use map_scorer::msgs::map_scorer_msgs::{DetectionSources, Detections, MatchedLandmarks};
    use map_scorer::msgs::RosMessage;
    let (mut scans, mut detections, mut sources) = (Vec::new(), Vec::new(), Vec::new());
    for file in map_scorer::bag::open_bag(dir).unwrap().files {
        map_scorer::bag::reader::read_file(&file, |c, t, payload| {
            match (c.topic.as_str(), c.type_name.as_str()) {
                ("/localisation/matched_landmarks", "map_scorer_msgs/msg/MatchedLandmarks") => {
                    scans.push((t, MatchedLandmarks::from_cdr(payload).unwrap()))
                }
                ("/perception/detections", "map_scorer_msgs/msg/Detections") => {
                    detections.push((t, Detections::from_cdr(payload).unwrap()))
                }
                ("/ground_truth/detections", "map_scorer_msgs/msg/DetectionSources") => {
                    sources.push((t, DetectionSources::from_cdr(payload).unwrap()))
                }
                (topic, ty) => assert!(!topic.contains("detections"), "{topic}: {ty}"),
            }
            Ok(())
        })
        .unwrap();
    }
    assert!(scans.len() > 500, "{} scans", scans.len());
    assert_eq!(
        (detections.len(), sources.len()),
        (scans.len(), scans.len())
    );
    let (mut matched, mut matched_true, mut unmapped) = (0, 0, 0);
    for ((scan, det), src) in scans.iter().zip(&detections).zip(&sources) {
        assert_eq!((scan.0, scan.0), (det.0, src.0), "log times");
        assert_eq!(scan.1.header, det.1.header);
        assert_eq!(scan.1.header.stamp, src.1.header.stamp);
        assert_eq!(det.1.header.frame_id, "base_link");
        assert_eq!(det.1.detections.len(), src.1.source_ids.len());
        for (d, &id) in det.1.detections.iter().zip(&src.1.source_ids) {
            assert!(d.landmark_class == 1 || d.landmark_class == 2);
            assert_eq!(d.position.z, 0.0);
            assert!(id == -1 || ids.contains(&id), "{id}");
            unmapped += usize::from(id == -1);
        }
        for m in &scan.1.matches {
            let k = det
                .1
                .detections
                .iter()
                .position(|d| d.position == m.observed)
                .expect("a match is one of the scan's detections");
            matched += 1;
            matched_true += usize::from(src.1.source_ids[k] == m.landmark_id as i64);
        }
    }
    assert!(unmapped > 0 && matched > 1000, "{unmapped} {matched}");
    assert!(
        matched_true as f64 > 0.9 * matched as f64,
        "{matched_true} of {matched}"
    );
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
        Some(
            "scorer,drop_rate,bag,sigma_max_m,rmse_m,failed,wrong_association_rate,\
             missed_association_rate,max_error_m"
        )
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
    // The simulated bags carry raw detections and their truth: by default the filter
    // associates them itself, and every rate is a fraction; the largest error is a distance.
    for r in &rows {
        for (column, value) in [("wrong", &r[6]), ("missed", &r[7]), ("max_error", &r[8])] {
            let v: f64 = value.parse().unwrap();
            assert!(
                v >= 0.0 && (column == "max_error" || v <= 1.0),
                "{column}: {r:?}"
            );
        }
    }
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(eval_out.join("eval.json")).unwrap())
            .unwrap();
    assert_eq!(doc["association"], "map");
    for key in [
        "wrong_association_rate",
        "missed_association_rate",
        "max_error_m",
    ] {
        assert_eq!(doc[key]["score"].as_array().unwrap().len(), 3, "{key}");
    }
    assert!(doc["rows"][0]["wrong_association_rate"].is_number());
    // The recorded matches instead: no association of its own, so no rates.
    let localiser_out = base.join("eval_localiser");
    run(&[
        "eval",
        "--state",
        state.to_str().unwrap(),
        "--out",
        localiser_out.to_str().unwrap(),
        "--bag",
        heldout.to_str().unwrap(),
        "--drop-rates",
        "0,0.5",
        "--scorers",
        "score",
        "--association",
        "localiser",
    ])
    .unwrap();
    let doc_localiser: Value =
        serde_json::from_str(&std::fs::read_to_string(localiser_out.join("eval.json")).unwrap())
            .unwrap();
    assert_eq!(doc_localiser["association"], "localiser");
    assert!(doc_localiser["rows"][0]["wrong_association_rate"].is_null());
    let csv = std::fs::read_to_string(localiser_out.join("eval.csv")).unwrap();
    assert!(csv.lines().nth(1).unwrap().contains(",NaN,NaN,"), "{csv}");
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
    // Topics of other people's bags: a missing one the mode needs is named.
    assert!(eval(&["--bag", h, "--odom-topic", "/wheels"]).contains("no odometry on /wheels"));
    let no_detections = eval(&[
        "--bag",
        h,
        "--detections-topic",
        "/det",
        "--association",
        "map",
    ]);
    assert!(
        no_detections.contains("raw detections on /det"),
        "{no_detections}"
    );
    assert!(eval(&["--bag", h, "--pose-type", "Pose"]).contains("--pose-type Pose"));
    assert!(eval(&["--bag", h, "--gate-chi2", "0"]).contains("--gate-chi2 must be"));
    assert!(eval(&["--bag", h, "--range-sd", "NaN"]).contains("--range-sd must be"));
    // Without detections on the topic named and no --association: the recorded matches;
    // without ground truth: no error figures (the localiser's pose starts the filter).
    let other_out = base.join("eval_other_topics");
    run(&[
        "eval",
        "--state",
        state.to_str().unwrap(),
        "--out",
        other_out.to_str().unwrap(),
        "--bag",
        h,
        "--drop-rates",
        "0",
        "--scorers",
        "score",
        "--detections-topic",
        "/det",
        "--truth-topic",
        "/no_truth",
    ])
    .unwrap();
    let doc_other: Value =
        serde_json::from_str(&std::fs::read_to_string(other_out.join("eval.json")).unwrap())
            .unwrap();
    assert_eq!(doc_other["association"], "localiser");
    assert!(doc_other["rows"][0]["max_error_m"].is_null(), "{doc_other}");
    assert!(
        doc_other["rows"][0]["sigma_max_m"].is_number(),
        "{doc_other}"
    );
    assert!(eval(&["--bag", h, "--scorers", "best"]).contains("unknown scorer"));
    assert!(eval(&["--bag", h, "--seeds", "10001"]).contains("--seeds must be at most 10000"));
    // Odometry as geometry_msgs/msg/TwistStamped (the type read from the bag's schema): the
    // same twists give the same figures; a topic of a third type is refused, naming both.
    let twist_bag = twist_odometry_copy(&heldout, &base);
    let twist_out = base.join("eval_twist");
    let odom_out = base.join("eval_odom");
    for (bag, out, topic) in [
        (&twist_bag, &twist_out, "/odom_twist"),
        (&heldout, &odom_out, "/odom"),
    ] {
        run(&[
            "eval",
            "--state",
            state.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--bag",
            bag.to_str().unwrap(),
            "--drop-rates",
            "0,0.5",
            "--scorers",
            "score",
            "--odom-topic",
            topic,
        ])
        .unwrap();
    }
    let rows_without_bag = |dir: &Path| -> Vec<String> {
        let csv = std::fs::read_to_string(dir.join("eval.csv")).unwrap();
        csv.lines()
            .map(|l| {
                let mut f: Vec<&str> = l.split(',').collect();
                f.remove(2);
                f.join(",")
            })
            .collect()
    };
    assert_eq!(rows_without_bag(&twist_out), rows_without_bag(&odom_out));
    let wrong_type = eval(&["--bag", h, "--odom-topic", "/ground_truth/pose"]);
    assert!(
        wrong_type.contains("geometry_msgs/msg/PoseStamped")
            && wrong_type.contains("geometry_msgs/msg/TwistStamped"),
        "{wrong_type}"
    );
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

/// A copy of the bag at `bag` (a directory of .mcap files, no metadata.yaml) in
/// `base/name`, with one more file, `extra`: what `add` writes for each message of the bag
/// (channel topic, log time, payload).
fn bag_copy_with(
    bag: &Path,
    base: &Path,
    name: &str,
    extra: &str,
    mut add: impl FnMut(&str, u64, &[u8], &mut map_scorer::bag::writer::BagWriter),
) -> PathBuf {
    use map_scorer::bag::reader::read_file;
    use map_scorer::bag::writer::BagWriter;
    let copy = base.join(name);
    std::fs::create_dir_all(&copy).unwrap();
    let part = base.join(format!("{name}_part"));
    let mut writer = BagWriter::create(&part).unwrap();
    for file in map_scorer::bag::open_bag(bag).unwrap().files {
        std::fs::copy(&file, copy.join(file.file_name().unwrap())).unwrap();
        read_file(&file, |channel, time, payload| {
            add(&channel.topic, time, payload, &mut writer);
            Ok(())
        })
        .unwrap();
    }
    let written = writer.finish().unwrap();
    for entry in std::fs::read_dir(&written).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "mcap") {
            std::fs::rename(&path, copy.join(extra)).unwrap();
        }
    }
    copy
}

/// A copy of the bag at `bag` with one more file: its odometry's twists as
/// geometry_msgs/msg/TwistStamped on /odom_twist.
fn twist_odometry_copy(bag: &Path, base: &Path) -> PathBuf {
    use map_scorer::bag::writer::RecordedQos;
    use map_scorer::msgs::geometry_msgs::TwistStamped;
    use map_scorer::msgs::nav_msgs::Odometry;
    use map_scorer::msgs::RosMessage;
    bag_copy_with(
        bag,
        base,
        "twist_bag",
        "odom_twist.mcap",
        |topic, time, payload, writer| {
            if topic == "/odom" {
                let m = Odometry::from_cdr(payload).unwrap();
                let twist = TwistStamped {
                    header: m.header,
                    twist: m.twist.twist,
                };
                writer
                    .write("/odom_twist", RecordedQos::Reliable, time, &twist)
                    .unwrap();
            }
        },
    )
}

/// The simulated camera: its scans and detections in the camera frame, and a transform
/// tree (map -> odom -> base_link, base_link -> camera) consistent with the pose topic, so
/// that replay with poses and the mount from tf scores as replay with the pose topic and the
/// mount in the parameters does; every detection lies inside the camera's footprint.
#[test]
fn the_simulated_camera_writes_a_tree_that_replays_as_its_pose_topic() {
    let dir = temp("camera");
    let sim = dir.join("sim");
    let args = [
        "simulate",
        "--out",
        sim.to_str().unwrap(),
        "--seed",
        "3",
        "--weeks",
        "3",
    ];
    run(&[&args[..], &["--heldout", "1", "--sensor", "camera"]].concat()).unwrap();
    let camera = |extra: &str, mount: &str| {
        format!(
            "map_scorer:\n  ros__parameters:\n{extra}    sensors: [camera]\n    camera:\n      \
             fov_deg: 90.0\n      range_m: 25.0\n      min_range_m: 1.0\n{mount}"
        )
    };
    let replay = |name: &str, params: String| {
        let file = dir.join(format!("{name}.yaml"));
        std::fs::write(&file, params).unwrap();
        let out = dir.join(format!("out_{name}"));
        let bags: Vec<String> = (0..2)
            .map(|w| sim.join(format!("week_{w:02}")).display().to_string())
            .collect();
        let mut args = vec![
            "replay",
            "--quiet",
            "--state",
            Box::leak(
                dir.join(format!("state_{name}"))
                    .display()
                    .to_string()
                    .into_boxed_str(),
            ),
            "--out",
            Box::leak(out.display().to_string().into_boxed_str()),
            "--params-file",
            Box::leak(file.display().to_string().into_boxed_str()),
        ];
        args.extend(bags.iter().map(String::as_str));
        run(&args).unwrap();
        let summary: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        (
            std::fs::read_to_string(out.join("scored_map.csv")).unwrap(),
            summary,
        )
    };
    let (topic, s) = replay("topic", camera("", "      mount: [1.5, 0.0, 0.0]\n"));
    assert_eq!(s["messages"]["unknown_sensor"], 0, "{s}");
    // The mount from /tf_static: the same bytes as the mount in the parameters.
    let (mount_tf, s) = replay("mount_tf", camera("", ""));
    assert_eq!(s["messages"]["no_transform"], 0, "{s}");
    assert_eq!(mount_tf, topic, "the mount from tf");
    // Poses from the tree (map -> odom -> base_link at each scan's stamp): every scan placed,
    // the same detections and sessions; the trail is sampled at the scans' rate then, not
    // the pose topic's, so the trail's predictors differ a little.
    let (tf, s) = replay("tf", camera("    pose_source: tf\n", ""));
    assert_eq!(s["messages"]["no_transform"], 0, "{s}");
    assert_eq!(s["drops"]["no_pose"], 0, "{s}");
    assert!(s["messages"]["transforms"].as_u64().unwrap() > 5_000, "{s}");
    let columns = |table: &str| -> Vec<String> {
        let mut lines = table.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let pick = ["id", "detections", "sessions_observed", "sessions_exposed"]
            .map(|c| header.iter().position(|h| *h == c).unwrap());
        lines
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                pick.map(|i| f[i]).join(",")
            })
            .collect()
    };
    assert_eq!(columns(&tf), columns(&topic));

    // The same drives recorded from a robot in a namespace with its tree moved
    // (`-r __ns:=/robot1 -r /tf:=/robot1/tf ...`): replay given the node's rules reads them
    // as the plain recording, byte for byte; without the rules it finds none of its inputs.
    let spaced = dir.join("spaced");
    for w in 0..2 {
        let week = format!("week_{w:02}");
        namespaced_copy(&sim.join(&week), &spaced.join(&week), "/robot1");
    }
    let tf_params = dir.join("tf.yaml");
    let replay_spaced = |name: &str, rules: &[&str]| -> (PathBuf, Value) {
        let out = dir.join(format!("out_{name}"));
        let state = dir.join(format!("state_{name}"));
        let mut args: Vec<String> = ["replay", "--quiet", "--state"].map(String::from).to_vec();
        args.push(state.display().to_string());
        args.extend(["--out".to_string(), out.display().to_string()]);
        args.extend(["--params-file".to_string(), tf_params.display().to_string()]);
        for rule in rules {
            args.extend(["--remap".to_string(), rule.to_string()]);
        }
        args.extend((0..2).map(|w| spaced.join(format!("week_{w:02}")).display().to_string()));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        run(&args).unwrap();
        let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
        (out, serde_json::from_str(&summary).unwrap())
    };
    let rules = [
        "__ns:=/robot1",
        "/tf:=/robot1/tf",
        "/tf_static:=/robot1/tf_static",
    ];
    let (out, s) = replay_spaced("spaced", &rules);
    assert_eq!(s["messages"]["no_transform"], 0, "{s}");
    assert_eq!(
        std::fs::read_to_string(out.join("scored_map.csv")).unwrap(),
        tf,
        "a namespaced recording, replayed with the node's rules"
    );
    // The outputs are recorded where that node publishes them.
    let topics: Vec<String> = bag_topics(&out.join("bag"));
    assert!(
        topics.contains(&"/robot1/map_scorer/scored_map".to_string()),
        "{topics:?}"
    );
    let (out, s) = replay_spaced("spaced_no_rules", &[]);
    assert_eq!(s["messages"]["decoded"], 0, "{s}");
    assert!(
        !out.join("scored_map.csv").exists(),
        "no session without inputs"
    );
    // A rule that is not one is refused, naming the flag.
    let err = run(&[
        "replay",
        "--quiet",
        "--state",
        dir.join("state_bad_rule").to_str().unwrap(),
        "--out",
        dir.join("out_bad_rule").to_str().unwrap(),
        "--remap",
        "robot1",
        spaced.join("week_00").to_str().unwrap(),
    ])
    .unwrap_err();
    assert!(err.to_string().contains("--remap"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A copy of the bag at `bag` in `to` with every topic under `namespace`, as the same
/// robot recorded in a namespace would hold it (schemas, QoS metadata and times kept).
fn namespaced_copy(bag: &Path, to: &Path, namespace: &str) {
    use std::sync::Arc;
    std::fs::create_dir_all(to).unwrap();
    let out = std::fs::File::create(to.join("spaced_0.mcap")).unwrap();
    let mut writer = mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(out))
        .unwrap();
    let mut renamed: std::collections::BTreeMap<u16, Arc<mcap::Channel>> = Default::default();
    for file in map_scorer::bag::open_bag(bag).unwrap().files {
        let bytes = std::fs::read(&file).unwrap();
        for message in mcap::MessageStream::new(&bytes).unwrap() {
            let message = message.unwrap();
            let channel = renamed
                .entry(message.channel.id)
                .or_insert_with(|| {
                    Arc::new(mcap::Channel {
                        topic: format!("{namespace}{}", message.channel.topic),
                        ..(*message.channel).clone()
                    })
                })
                .clone();
            writer.write(&mcap::Message { channel, ..message }).unwrap();
        }
    }
    writer.finish().unwrap();
}

/// The topics of the bag at `bag`.
fn bag_topics(bag: &Path) -> Vec<String> {
    let mut topics = std::collections::BTreeSet::new();
    for file in map_scorer::bag::open_bag(bag).unwrap().files {
        map_scorer::bag::reader::read_file(&file, |channel, _, _| {
            topics.insert(channel.topic.clone());
            Ok(())
        })
        .unwrap();
    }
    topics.into_iter().collect()
}

/// A replay named `name` of `bags` with `params` (YAML lines) into a state (a fresh one when
/// None): scored_map.csv and summary.json.
type ReplayWith<'a> =
    dyn Fn(&str, &str, &[PathBuf], Option<&Path>) -> anyhow::Result<(String, Value)> + 'a;

/// The core's associations in replay's output bag are the node's `~/matched_landmarks`:
/// one a scan, in the scan's frame, on the bags' first worker-free and worker-run bags alike
/// (`--jobs` is the core count); fed back as a localiser's matches beside the same drives,
/// they score every landmark as the core's own association did.
fn relay_check(dir: &Path, weeks: &[PathBuf], own: &str, replay: &ReplayWith) {
    use map_scorer::bag::writer::RecordedQos;
    use map_scorer::msgs::map_scorer_msgs::MatchedLandmarks;
    use map_scorer::msgs::RosMessage;
    let mut relayed: Vec<(u64, MatchedLandmarks)> = Vec::new();
    for file in map_scorer::bag::open_bag(&dir.join("out_own/bag"))
        .unwrap()
        .files
    {
        map_scorer::bag::reader::read_file(&file, |channel, time, payload| {
            if channel.topic == "/map_scorer/matched_landmarks" {
                relayed.push((time, MatchedLandmarks::from_cdr(payload).unwrap()));
            }
            Ok(())
        })
        .unwrap();
    }
    assert!(relayed.len() > 1_000, "{} associated scans", relayed.len());
    assert!(relayed
        .iter()
        .all(|(_, m)| m.header.frame_id == "base_link"));
    relayed.sort_by_key(|(t, _)| *t);
    // Per drive: the drives are a week apart.
    let mut drives: Vec<Vec<(u64, MatchedLandmarks)>> = Vec::new();
    for (t, m) in relayed {
        match drives.last_mut() {
            Some(d) if t - d.last().unwrap().0 < 3_600_000_000_000 => d.push((t, m)),
            _ => drives.push(vec![(t, m)]),
        }
    }
    assert_eq!(drives.len(), weeks.len(), "every drive, the workers' too");
    let copies: Vec<PathBuf> = weeks
        .iter()
        .zip(drives)
        .enumerate()
        .map(|(i, (week, drive))| {
            let mut pending = Some(drive);
            bag_copy_with(
                week,
                dir,
                &format!("relayed_{i}"),
                "relayed.mcap",
                |_, _, _, writer| {
                    for (t, m) in pending.take().into_iter().flatten() {
                        writer
                            .write("/relayed/matches", RecordedQos::Reliable, t, &m)
                            .unwrap();
                    }
                },
            )
        })
        .collect();
    let (scored, _) = replay(
        "relayed",
        "    matches_topic: /relayed/matches\n",
        &copies,
        None,
    )
    .unwrap();
    assert_eq!(
        scored, own,
        "the relayed associations score as the core's own"
    );
}

/// A copy of the bag at `bag` with one more file: its raw detections as
/// vision_msgs/msg/Detection3DArray on /camera/objects, each detection's class as a
/// detector's class id (`pole_v2`, `corner_v2`, and `thing` for unknown), its position the
/// box centre.
fn detection3d_copy(bag: &Path, base: &Path, name: &str) -> PathBuf {
    use map_scorer::bag::writer::RecordedQos;
    use map_scorer::msgs::geometry_msgs::{Point, Pose, Quaternion};
    use map_scorer::msgs::map_scorer_msgs::Detections;
    use map_scorer::msgs::vision_msgs::{
        BoundingBox3D, Detection3D, Detection3DArray, ObjectHypothesis, ObjectHypothesisWithPose,
    };
    use map_scorer::msgs::RosMessage;
    bag_copy_with(
        bag,
        base,
        name,
        "objects.mcap",
        |topic, time, payload, writer| {
            if topic != "/perception/detections" {
                return;
            }
            let m = Detections::from_cdr(payload).unwrap();
            let detection = |d: &map_scorer::msgs::map_scorer_msgs::Detection| Detection3D {
                header: m.header.clone(),
                results: vec![ObjectHypothesisWithPose {
                    hypothesis: ObjectHypothesis {
                        class_id: ["thing", "pole_v2", "corner_v2"]
                            [d.landmark_class.min(2) as usize]
                            .into(),
                        score: 0.9,
                    },
                    ..Default::default()
                }],
                bbox: BoundingBox3D {
                    center: Pose {
                        position: Point { ..d.position },
                        orientation: Quaternion {
                            w: 1.0,
                            ..Default::default()
                        },
                    },
                    ..Default::default()
                },
                id: String::new(),
            };
            let array = Detection3DArray {
                header: m.header.clone(),
                detections: m.detections.iter().map(detection).collect(),
            };
            writer
                .write("/camera/objects", RecordedQos::Reliable, time, &array)
                .unwrap();
        },
    )
}

/// `association_source: detections` on the simulated drives: the core associates the raw
/// detections itself (clutter, parked cars and all) with the prior map from the localiser's
/// pose and its covariance. Its associations are not the simulated localiser's (a gated
/// nearest neighbour), but they find the same landmarks in the same sessions; the same
/// detections as vision_msgs/Detection3DArray with a class map give the same bytes; and a
/// state of the localiser's matches refuses to take the node's own associations.
#[test]
fn the_cores_own_association_of_simulated_detections_finds_what_the_localiser_matched() {
    let dir = temp("own_association");
    let sim = dir.join("sim");
    let args = [
        "simulate",
        "--out",
        sim.to_str().unwrap(),
        "--seed",
        "5",
        "--weeks",
        "4",
        "--heldout",
        "1",
    ];
    run(&args).unwrap();
    let weeks: Vec<PathBuf> = (0..3).map(|w| sim.join(format!("week_{w:02}"))).collect();
    let replay = |name: &str, params: &str, bags: &[PathBuf], state: Option<&Path>| {
        let file = dir.join(format!("{name}.yaml"));
        std::fs::write(&file, format!("map_scorer:\n  ros__parameters:\n{params}")).unwrap();
        let out = dir.join(format!("out_{name}"));
        let state = state.map_or(dir.join(format!("state_{name}")), Path::to_path_buf);
        let mut args: Vec<String> = vec![
            "replay".into(),
            "--quiet".into(),
            "--state".into(),
            state.display().to_string(),
            "--out".into(),
            out.display().to_string(),
            "--params-file".into(),
            file.display().to_string(),
        ];
        args.extend(bags.iter().map(|b| b.display().to_string()));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        run(&args).map(|_| {
            let summary: Value =
                serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                    .unwrap();
            (
                std::fs::read_to_string(out.join("scored_map.csv")).unwrap(),
                summary,
            )
        })
    };
    let (localiser, s_localiser) =
        replay("localiser", "    vehicle_id: car\n", &weeks, None).unwrap();
    assert!(
        s_localiser["messages"].get("detections").is_none(),
        "{s_localiser}"
    );
    let own_params = "    association_source: detections\n";
    let (own, s_own) = replay("own", own_params, &weeks, None).unwrap();
    let detections = s_own["messages"]["detections"].as_u64().unwrap();
    assert!(detections > 10_000, "{s_own}");
    // Per landmark: (detections, sessions observed) by id.
    let table = |csv: &str| -> std::collections::BTreeMap<String, (u64, u64)> {
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |c: &str| header.iter().position(|h| *h == c).unwrap();
        let (id, det, obs) = (col("id"), col("detections"), col("sessions_observed"));
        lines
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (
                    f[id].to_string(),
                    (f[det].parse().unwrap(), f[obs].parse().unwrap()),
                )
            })
            .collect()
    };
    relay_check(&dir, &weeks, &own, &replay);
    let (a, b) = (table(&localiser), table(&own));
    assert_eq!(a.len(), b.len());
    let total = |t: &std::collections::BTreeMap<String, (u64, u64)>| -> u64 {
        t.values().map(|v| v.0).sum()
    };
    let (ta, tb) = (total(&a) as f64, total(&b) as f64);
    eprintln!(
        "localiser {ta} matches, own {tb}; {} landmarks, {detections} detections",
        a.len()
    );
    assert!(
        (tb / ta - 1.0).abs() < 0.1,
        "localiser {ta} matches, own {tb}"
    );
    let same_sessions = a.iter().filter(|(id, v)| b[*id].1 == v.1).count();
    assert!(
        same_sessions as f64 >= 0.95 * a.len() as f64,
        "{same_sessions} of {} landmarks observed in as many sessions",
        a.len()
    );
    // The same detections as Detection3DArray, classes from their detector's ids.
    let copies: Vec<PathBuf> = weeks
        .iter()
        .enumerate()
        .map(|(i, w)| detection3d_copy(w, &dir, &format!("objects_{i}")))
        .collect();
    let vision = format!(
        "{own_params}    detections_topic: /camera/objects\n    detections_type: \
         vision_msgs/msg/Detection3DArray\n    detection_classes: [pole_v2=pole, corner_v2=corner]\n"
    );
    let (from_vision, _) = replay("vision", &vision, &copies, None).unwrap();
    assert_eq!(
        from_vision, own,
        "Detection3DArray and Detections read alike"
    );
    // Without the class map every detection is unknown and agrees with any landmark:
    // another association, other scores.
    let unmapped = format!(
        "{own_params}    detections_topic: /camera/objects\n    detections_type: \
         vision_msgs/msg/Detection3DArray\n"
    );
    let (unknown, _) = replay("unknown", &unmapped, &copies, None).unwrap();
    assert_ne!(unknown, own);
    // A state of the localiser's matches refuses the node's associations, naming why.
    let err = replay(
        "mixed",
        own_params,
        &weeks[..1],
        Some(&dir.join("state_localiser")),
    )
    .unwrap_err();
    assert!(format!("{err:#}").contains("association_source"), "{err:#}");
    let _ = std::fs::remove_dir_all(&dir);
}
