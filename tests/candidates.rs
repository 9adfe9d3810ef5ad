//! Candidates (new landmarks) under an operator and the policy, end to end: simulated weekly
//! drives replayed into a state, then the pipeline the node runs: a candidate accepted by
//! prune_map joins the pruned map as `added` and stays after a restart and a new session; a
//! rejected one is never proposed again, though it still meets the rule; unknown ids are
//! refused naming them; `candidate_policy: add` adds the proposals by itself; replay and
//! export write the pruned map with the added landmarks.

use map_scorer::params::Params;
use map_scorer::pipeline::{Pipeline, PruneRequest, ScoredCandidates};
use map_scorer::selection::policy::{CandidatePolicy, PinChange};
use map_scorer::selection::Decision;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

fn temp(name: &str) -> PathBuf {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("candidates");
    fs::create_dir_all(&root).unwrap();
    let dir = root.join(name);
    let _ = fs::remove_dir_all(&dir);
    dir
}

fn ok(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_map_scorer"))
        .args(args)
        .output()
        .unwrap();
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

fn replay(state: &Path, out: &Path, bags: &[PathBuf]) {
    let mut args = vec![
        "replay",
        "--quiet",
        "--jobs",
        "2",
        "--state",
        path(state),
        "--out",
        path(out),
    ];
    args.extend(bags.iter().map(|b| path(b)));
    ok(&args);
}

fn decision_of(c: &ScoredCandidates, id: u64) -> Option<Decision> {
    c.rows
        .iter()
        .position(|r| r.id == id)
        .map(|i| c.decisions[i])
}

fn candidates(accept: &[u64], reject: &[u64]) -> PruneRequest {
    PruneRequest {
        mode: None,
        pins: PinChange {
            accept_ids: accept.to_vec(),
            reject_ids: reject.to_vec(),
            ..PinChange::default()
        },
    }
}

/// The ids of pruned_map.csv (the prior-map CSV: id first).
fn pruned_ids(file: &Path) -> Vec<u64> {
    fs::read_to_string(file)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect()
}

#[test]
fn accepted_candidates_join_the_map_and_stay_rejected_ones_never_come_back() {
    let sim = temp("sim");
    ok(&[
        "simulate",
        "--out",
        path(&sim),
        "--seed",
        "3",
        "--weeks",
        "8",
        "--heldout",
        "1",
    ]);
    let weeks: Vec<PathBuf> = (0..8).map(|w| sim.join(format!("week_{w:02}"))).collect();
    let state = temp("state");
    replay(&state, &temp("out_a"), &weeks[..7]);

    let params = Params::default();
    let open = || {
        Pipeline::open(&state, params.core.clone(), params.model.clone())
            .unwrap()
            .0
    };
    let mut pipeline = open();
    let scored = pipeline.scored_candidates().unwrap().clone();
    let proposed: Vec<u64> = scored
        .rows
        .iter()
        .zip(&scored.decisions)
        .filter(|(_, d)| **d == Decision::Proposed)
        .map(|(r, _)| r.id)
        .collect();
    assert!(proposed.len() >= 2, "{proposed:?}");
    // A candidate the rule does not propose (seen in one session), accepted by hand, and
    // a proposed one rejected.
    let unproposed = scored
        .rows
        .iter()
        .find(|r| !r.proposed && !r.persistence.vanished(params.model.persistence_min))
        .unwrap()
        .id;
    let (rejected, kept_proposed) = (proposed[0], proposed[1]);
    let kept_before = pipeline
        .map_table()
        .unwrap()
        .kept
        .iter()
        .filter(|k| **k)
        .count();

    // Unknown ids are refused, naming them; a landmark id is no candidate; nothing changes.
    let unknown = (1u64 << 52) + 7;
    let err = pipeline
        .prune(&candidates(&[unproposed, unknown], &[]))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains(&unknown.to_string()) && !err.contains(&unproposed.to_string()),
        "{err}"
    );
    let landmark = pipeline.scored_table().unwrap().rows[0].id;
    assert!(pipeline.prune(&candidates(&[], &[landmark])).is_err());
    assert!(pipeline
        .prune(&candidates(&[rejected], &[rejected]))
        .is_err());
    assert_eq!(pipeline.scored_candidates().unwrap(), &scored);

    pipeline
        .prune(&candidates(&[unproposed], &[rejected]))
        .unwrap();
    let check = |pipeline: &Pipeline, when: &str| {
        let c = pipeline.scored_candidates().unwrap();
        assert_eq!(decision_of(c, unproposed), Some(Decision::Added), "{when}");
        assert_eq!(decision_of(c, rejected), Some(Decision::Unknown), "{when}");
        assert_eq!(
            decision_of(c, kept_proposed),
            Some(Decision::Proposed),
            "{when}"
        );
        let map = pipeline.map_table().unwrap();
        let kept: Vec<u64> = map
            .rows
            .iter()
            .zip(&map.kept)
            .filter(|(_, k)| **k)
            .map(|(r, _)| r.id)
            .collect();
        assert!(kept.contains(&unproposed), "{when}");
        assert!(
            !kept.contains(&rejected) && !kept.contains(&kept_proposed),
            "{when}"
        );
        let policy = pipeline.selection_in_force();
        assert!(policy.accepted_candidates.contains(&unproposed), "{when}");
        assert!(policy.rejected_candidates.contains(&rejected), "{when}");
    };
    check(&pipeline, "after prune_map");
    assert_eq!(
        pipeline
            .map_table()
            .unwrap()
            .kept
            .iter()
            .filter(|k| **k)
            .count(),
        kept_before + 1
    );
    // clear_pins leaves the candidates' fate alone.
    pipeline
        .prune(&PruneRequest {
            mode: None,
            pins: PinChange {
                clear: true,
                ..PinChange::default()
            },
        })
        .unwrap();
    check(&pipeline, "after clear_pins");
    drop(pipeline);
    check(&open(), "after a restart");

    // One more week: the rejected candidate still meets the rule and is still not proposed;
    // the replay's pruned_map.csv holds the accepted one.
    let out = temp("out_b");
    replay(&state, &out, &weeks[7..]);
    let mut pipeline = open();
    assert_eq!(pipeline.core().session_count(), 8);
    check(&pipeline, "after a new session");
    let c = pipeline.scored_candidates().unwrap();
    let row = c.rows.iter().find(|r| r.id == rejected).unwrap();
    assert!(row.proposed, "the rejected candidate still meets the rule");
    let replayed = pruned_ids(&out.join("pruned_map.csv"));
    assert!(replayed.contains(&unproposed) && !replayed.contains(&rejected));
    let candidate_csv = fs::read_to_string(out.join("candidate_map.csv")).unwrap();
    assert!(candidate_csv
        .lines()
        .any(|l| l.starts_with(&format!("{unproposed},")) && l.contains(",added,")));

    // export writes the same pruned map.
    let exported = temp("export");
    ok(&["export", "--state", path(&state), "--out", path(&exported)]);
    assert_eq!(
        fs::read(exported.join("pruned_map.csv")).unwrap(),
        fs::read(out.join("pruned_map.csv")).unwrap()
    );

    // Rejecting the accepted one takes it out of the map.
    pipeline.prune(&candidates(&[], &[unproposed])).unwrap();
    let c = pipeline.scored_candidates().unwrap();
    assert_eq!(decision_of(c, unproposed), Some(Decision::Unknown));

    // candidate_policy add: every proposal not rejected joins the map by itself.
    let mut model = params.model.clone();
    model.candidate_policy = CandidatePolicy::Add;
    assert!(pipeline.set_model_params(model).unwrap());
    let c = pipeline.scored_candidates().unwrap().clone();
    for (r, d) in c.rows.iter().zip(&c.decisions) {
        let rejected_by_hand = [rejected, unproposed].contains(&r.id);
        let want = if rejected_by_hand {
            Decision::Unknown
        } else if r.proposed {
            Decision::Added
        } else {
            Decision::Unknown
        };
        assert_eq!(*d, want, "{}", r.id);
    }
    assert!(c.decisions.contains(&Decision::Added));
}
