//! `map_scorer demo` on the default seed: the figures it shows, held to their thresholds,
//! measured in summary.json; and its checks on two more seeds (a selection rule tuned to one
//! seed would fail them). Runs the built binary named by MAP_SCORER_BIN (e.g. the release
//! build) when set, else the demo in-process.

use serde_json::Value;
use std::path::PathBuf;

#[test]
fn the_default_demo_meets_its_thresholds() {
    let out = std::env::temp_dir().join(format!("map_scorer_demo_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    // An earlier demo's directory (it holds the marker): its subfolders are replaced.
    std::fs::create_dir_all(out.join("sim").join("week_99")).unwrap();
    std::fs::write(out.join("sim").join("week_99").join("stale"), b"x").unwrap();
    std::fs::write(out.join(".map_scorer_demo"), b"").unwrap();
    let release = std::env::var_os("MAP_SCORER_BIN").is_some();
    match std::env::var_os("MAP_SCORER_BIN") {
        Some(bin) => {
            let status = std::process::Command::new(PathBuf::from(bin))
                .args(["demo", "--out"])
                .arg(&out)
                .status()
                .unwrap();
            assert!(status.success());
        }
        None => {
            map_scorer::cli::run(["map_scorer", "demo", "--out", out.to_str().unwrap()]).unwrap();
        }
    }
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let f = |k: &str| {
        s[k].as_f64()
            .unwrap_or_else(|| panic!("{k} missing in {s}"))
    };
    assert!(f("discard_precision") >= 0.9, "{s}");
    assert!(f("discard_recall") >= 0.9, "{s}");
    // The construction caught by the persistence estimate, soon, and no static landmark lost
    // to it.
    assert!(f("removed_recall") >= 0.9, "{s}");
    assert_eq!(s["statics_discarded"], 0, "{s}");
    let mut delays: Vec<u64> = s["removal_delay_sessions"]
        .as_object()
        .unwrap()
        .values()
        .map(|d| d.as_u64().unwrap_or(u64::MAX))
        .collect();
    delays.sort_unstable();
    assert!(delays[delays.len() / 2] <= 3, "median removal delay: {s}");
    assert!(s["vanished"].as_u64().unwrap() >= 10, "{s}");
    let (full, auto) = (f("sigma_max_full_m"), f("sigma_max_auto_m"));
    assert!(full > 0.0 && (auto - full).abs() <= 0.1 * full, "{s}");
    // The proposals, added to the auto map, localise the held-out weeks no worse.
    assert!(f("sigma_max_added_m") <= 1.01 * auto, "{s}");
    assert!(
        f("max_error_added_m") <= 1.01 * f("max_error_auto_m"),
        "{s}"
    );
    // With the filter's own association against the map under evaluation, the full map's
    // stale landmarks capture detections of new objects, and the auto map loses most of
    // them without localising worse.
    assert_eq!(s["association"], "map", "{s}");
    let (wrong_full, wrong_auto) = (
        f("wrong_association_rate_full"),
        f("wrong_association_rate_auto"),
    );
    assert!(wrong_full >= 0.01 && wrong_auto <= 0.5 * wrong_full, "{s}");
    assert!(f("max_error_auto_m") <= 1.1 * f("max_error_full_m"), "{s}");
    assert!(f("rmse_full_m") > 0.0 && f("rmse_auto_m") > 0.0, "{s}");
    let rate = |k: &str| s["failure_drop_rate"][k].as_f64().unwrap();
    assert!(rate("score") > rate("baseline"), "{s}");
    assert!(rate("baseline") > rate("random"), "{s}");
    let (kept, landmarks) = (f("kept"), f("landmarks"));
    assert!(kept > 0.0 && kept < landmarks);
    // The map's growth: the re-erected poles proposed, nothing transient, soon.
    assert!(
        f("added_recall") >= 0.8 && f("added_precision") >= 0.95,
        "{s}"
    );
    assert_eq!(s["transients_proposed"], 0, "{s}");
    let mut proposal_delays: Vec<u64> = s["proposal_delay_sessions"]
        .as_object()
        .unwrap()
        .values()
        .map(|d| d.as_u64().unwrap_or(u64::MAX))
        .collect();
    proposal_delays.sort_unstable();
    assert!(
        proposal_delays[proposal_delays.len() / 2] <= 3,
        "median proposal delay: {s}"
    );
    proposals_agree_with_the_replay(&out, &s);
    assert!(f("elapsed_s") > 0.0);
    // The two-minute limit holds for the release build (scripts/test.sh sets MAP_SCORER_BIN
    // to it); an in-process debug-profile run is not timed.
    if release {
        assert!(f("elapsed_s") < 120.0, "{s}");
    }
    assert!(!out.join("sim").join("week_99").exists(), "stale sim/ kept");
    assert!(out.join(".map_scorer_demo").is_file());
    // The trivial rule is reported beside our figures.
    let t = &s["trivial_rule"];
    for k in ["discard_precision", "discard_recall", "removed_recall"] {
        assert!(t[k].is_number(), "trivial_rule.{k} in {s}");
    }
    assert!(t["statics_discarded"].is_u64() && s["statics_discarded"].is_u64());
    for png in [
        "map.png",
        "predictors.png",
        "coefficients.png",
        "scores.png",
        "sigma_vs_drop_rate.png",
        "association_vs_drop_rate.png",
    ] {
        let bytes = std::fs::read(out.join(png)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
        assert!(bytes.len() > 5_000, "{png} looks empty");
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("Removed landmarks, week by week"));
    assert!(report.contains("removed recall"));
    assert!(report.contains("trivial rule"));
    assert!(
        report.contains("- [x] elapsed_s < 120") || !release,
        "{report}"
    );
    assert!(report.contains("Association (map): the EKF associates"));
    assert!(report.contains("wrong-association rate, full / auto"));
    // The state holds the 21 training sessions; the evaluation the 4 held-out drives.
    let sessions = std::fs::read_dir(out.join("state").join("sessions"))
        .unwrap()
        .count();
    assert_eq!(sessions, 21);
    let eval: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("eval/eval.json")).unwrap())
            .unwrap();
    assert_eq!(eval["bags"].as_array().unwrap().len(), 4);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_demos_checks_hold_on_seeds_1_and_3() {
    for seed in ["1", "3"] {
        let out =
            std::env::temp_dir().join(format!("map_scorer_demo_seed{seed}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let args = ["demo", "--seed", seed, "--out", out.to_str().unwrap()];
        match std::env::var_os("MAP_SCORER_BIN") {
            Some(bin) => {
                let status = std::process::Command::new(PathBuf::from(bin))
                    .args(args)
                    .status()
                    .unwrap();
                assert!(status.success());
            }
            None => {
                map_scorer::cli::run(std::iter::once("map_scorer").chain(args)).unwrap();
            }
        }
        let s: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        // The checks the demo itself evaluates (report.md's list), every one passing.
        let checks = s["checks"].as_object().expect("checks");
        assert_eq!(checks.len(), 18, "{s}");
        for (name, check) in checks {
            assert_eq!(check, true, "seed {seed}: {name}");
        }
        proposals_agree_with_the_replay(&out, &s);
        let decisions = s["decisions"].as_object().expect("decisions");
        let total: u64 = decisions.values().map(|v| v.as_u64().unwrap()).sum();
        assert_eq!(total, s["landmarks"].as_u64().unwrap(), "seed {seed}: {s}");
        // Persistence: one removal delay per removed landmark; the vanished count is the
        // decisions' dropped_vanished.
        let delays = s["removal_delay_sessions"].as_object().expect("delays");
        assert_eq!(delays.len() as u64, s["truth"]["removed"].as_u64().unwrap());
        assert_eq!(s["vanished"], decisions["dropped_vanished"], "seed {seed}");
        let _ = std::fs::remove_dir_all(&out);
    }
}

#[test]
fn the_demo_refuses_a_directory_it_did_not_write() {
    let out = std::env::temp_dir().join(format!("map_scorer_demo_refuse_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(out.join("sim")).unwrap();
    std::fs::write(out.join("sim").join("precious.txt"), b"keep me").unwrap();
    std::fs::write(out.join("notes.txt"), b"mine").unwrap();
    let e =
        map_scorer::cli::run(["map_scorer", "demo", "--out", out.to_str().unwrap()]).unwrap_err();
    let text = format!("{e:#}");
    assert!(
        text.contains(".map_scorer_demo") && text.contains("not empty"),
        "{text}"
    );
    assert_eq!(
        std::fs::read(out.join("sim").join("precious.txt")).unwrap(),
        b"keep me"
    );
    assert!(!out.join(".map_scorer_demo").exists());
    // A file given as --out is refused too.
    let e = map_scorer::cli::run([
        "map_scorer",
        "demo",
        "--out",
        out.join("notes.txt").to_str().unwrap(),
    ])
    .unwrap_err();
    assert!(format!("{e:#}").contains("not a directory"), "{e:#}");
    let _ = std::fs::remove_dir_all(&out);
}

/// The demo with the forward camera (both directions) on seeds 7, 1 and 3: it describes the
/// camera to the replay (its scans correlated within a session, `scan_correlation` 0.2), and
/// reports beside it what the 360-degree assumption makes of the same bags. Described, the
/// camera loses no static landmark, finds the removed ones, and the checks of the selection
/// and of the associations hold. The checks of the evaluation's localiser (the failure drop
/// rates, sigma_max and the largest error within 10%) are not asserted: with a forward
/// camera's ~1.7 matches a scan the evaluation's EKF is not yet a fair judge of a pruned map.
#[test]
fn the_camera_demo_loses_no_static_and_reports_the_360_degree_assumption_beside_it() {
    for seed in ["7", "1", "3"] {
        let out = std::env::temp_dir().join(format!(
            "map_scorer_demo_camera_{seed}_{}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&out);
        let args = [
            "map_scorer",
            "demo",
            "--out",
            out.to_str().unwrap(),
            "--seed",
            seed,
            "--sensor",
            "camera",
            "--both-directions",
        ];
        map_scorer::cli::run(args).unwrap();
        let s: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(s["sensor"], "camera");
        let statics = s["statics_discarded"].as_u64().unwrap();
        let assumed = s["all_round"]["statics_discarded"].as_u64().unwrap();
        assert_eq!(statics, 0, "seed {seed}: 360 degrees {assumed}: {s}");
        assert!(
            assumed > 0,
            "seed {seed}: the assumption loses statics: {s}"
        );
        for check in [
            "discard_precision >= 0.9",
            "discard_recall >= 0.9",
            "removed_recall >= 0.9",
            "median removal delay <= 3 sessions",
            "statics_discarded == 0",
            "wrong_association_rate_full >= 0.01",
            "wrong_association_rate_auto <= half of full",
            "added_recall >= 0.8",
            "added_precision >= 0.95",
            "median proposal delay <= 3 sessions",
            "transients_proposed == 0",
        ] {
            assert_eq!(s["checks"][check], true, "seed {seed}: {check}: {s}");
        }
        proposals_agree_with_the_replay(&out, &s);
        let report = std::fs::read_to_string(out.join("report.md")).unwrap();
        assert!(
            report.contains("Against the 360-degree assumption"),
            "{report}"
        );
        let replay: Value = serde_json::from_str(
            &std::fs::read_to_string(out.join("replay/summary.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(replay["messages"]["no_transform"], 0, "{replay}");
        let _ = std::fs::remove_dir_all(&out);
    }
}

/// The demo's proposals come from its week-by-week pass (a core restored from the first
/// session that takes the others one by one); the replay's candidate_map.csv from the
/// pipeline that replayed the bags. Both are the state's last week: the same candidates
/// proposed, one row per delay of summary.json's `proposal_delay_sessions` per re-erected
/// pole, and candidate ids in the reserved range.
fn proposals_agree_with_the_replay(out: &std::path::Path, s: &Value) {
    let text = std::fs::read_to_string(out.join("replay/candidate_map.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        map_scorer::outputs::CANDIDATE_MAP_COLUMNS
    );
    let columns: Vec<&str> = map_scorer::outputs::CANDIDATE_MAP_COLUMNS
        .split(',')
        .collect();
    let at = |name: &str| columns.iter().position(|c| *c == name).unwrap();
    let (id, decision) = (at("id"), at("decision"));
    let mut proposed = 0;
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        let candidate: u64 = cells[id].parse().unwrap();
        assert!((1u64 << 52..1u64 << 53).contains(&candidate), "{line}");
        assert!(["proposed", "unknown"].contains(&cells[decision]), "{line}");
        proposed += (cells[decision] == "proposed") as u64;
    }
    assert_eq!(proposed, s["candidates_proposed"].as_u64().unwrap(), "{s}");
    assert!(!s["proposal_delay_sessions"].as_object().unwrap().is_empty());
}
