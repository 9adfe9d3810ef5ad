//! Opening a year's state: 365 daily sessions over a 100,000-landmark map, each touching a
//! random 20% of it, as binary records written by the store. Each touched landmark gets what
//! a drive past it leaves (the bearing bins of a pass with their max ranges, the swept bins
//! around them, counts, evidence); each session a 10,000-point trail. Prints the state's
//! size per landmark-session, the time one session's save takes, the time to open it as the
//! node does before its first refit (list, decode, check the bins, restore the core) without
//! a snapshot, the snapshot's write time and size, and the open with a fresh snapshot and
//! with the snapshot and 7 sessions stored since. `cargo bench --bench state_open`.

#[path = "common/year.rs"]
mod year;

use map_scorer::core::{Core, CoreParams};
use map_scorer::pipeline::restore_stored;
use map_scorer::rng::Rng;
use map_scorer::store::{RecordedParams, StateStore};
use std::time::Instant;

use year::{record, LANDMARKS};

const SESSIONS: usize = 365;

fn main() {
    let params = CoreParams::default();
    let recorded = RecordedParams::from_core(&params);
    let dir = std::env::temp_dir().join(format!("map_scorer_state_open_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (store, _) = StateStore::open(&dir, &recorded).unwrap();
    let landmarks = year::landmarks();
    store.save_landmarks(&landmarks).unwrap();
    let mut rng = Rng::new(16);
    let mut saves = Vec::new();
    let built = Instant::now();
    for day in 0..SESSIONS {
        let r = record(&mut rng, day);
        let t = Instant::now();
        store.save_session(&r).unwrap();
        saves.push(t.elapsed().as_secs_f64());
    }
    eprintln!(
        "built {SESSIONS} sessions in {:.1} s",
        built.elapsed().as_secs_f64()
    );
    let bytes: u64 = walk(&dir);
    println!(
        "state: {:.1} MB, {:.1} bytes per landmark-session ({} sessions x {} landmarks)",
        bytes as f64 / 1e6,
        bytes as f64 / (SESSIONS * LANDMARKS) as f64,
        SESSIONS,
        LANDMARKS
    );
    saves.sort_by(f64::total_cmp);
    println!(
        "save_session: median {:.1} ms, max {:.1} ms (encode, write, fsync, rename)",
        saves[saves.len() / 2] * 1e3,
        saves[saves.len() - 1] * 1e3
    );
    let (store, _) = StateStore::open(&dir, &recorded).unwrap();
    let ids: Vec<u64> = landmarks.iter().map(|l| l.id).collect();
    // Without a snapshot: what an open did before there was one (records decoded on
    // every core, checked, merged).
    let t = Instant::now();
    let stored = store.load_for_restore(&ids, true).unwrap();
    let decoded = t.elapsed().as_secs_f64();
    for r in &stored.sessions {
        store.check_bins(r, params.bin_count()).unwrap();
    }
    let (core, _) = Core::restore(params.clone(), landmarks.clone(), &stored.sessions).unwrap();
    println!(
        "open without snapshot: {:.2} s (decoding the records {decoded:.2} s), {} sessions",
        t.elapsed().as_secs_f64(),
        core.session_count()
    );
    let t = Instant::now();
    assert!(store
        .save_snapshot(core.merged(), &ids, 0, &stored.files)
        .unwrap());
    let size = std::fs::metadata(store.snapshot_path()).unwrap().len();
    println!(
        "snapshot write: {:.2} s (encode, write, fsync, rename), {:.1} MB ({:.1} bytes per landmark)",
        t.elapsed().as_secs_f64(),
        size as f64 / 1e6,
        size as f64 / LANDMARKS as f64
    );
    drop((core, stored));
    // As Pipeline::open restores (before its first refit).
    let open = |what: &str| {
        let t = Instant::now();
        let (store, _) = StateStore::open(&dir, &recorded).unwrap();
        let (core, warnings) = restore_stored(&params, &store, false).unwrap();
        assert!(warnings.is_empty(), "{warnings:?}");
        println!(
            "open {what}: {:.2} s, {} sessions restored",
            t.elapsed().as_secs_f64(),
            core.session_count()
        );
    };
    open("with a fresh snapshot");
    open("with a fresh snapshot (again)");
    let mut more = Vec::new();
    for day in SESSIONS..SESSIONS + 7 {
        let r = record(&mut rng, day);
        let t = Instant::now();
        store.save_session(&r).unwrap();
        more.push(t.elapsed().as_secs_f64() * 1e3);
    }
    println!("save_session with a snapshot there: {more:.1?} ms");
    open("with the snapshot + 7 new sessions");
    std::fs::remove_dir_all(&dir).unwrap();
}

fn walk(dir: &std::path::Path) -> u64 {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            if e.file_type().unwrap().is_dir() {
                walk(&e.path())
            } else {
                e.metadata().unwrap().len()
            }
        })
        .sum()
}
