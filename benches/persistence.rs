//! The persistence estimate at a year's scale: a 100,000-landmark state of 365 daily
//! sessions, each touching a random 20% of the landmarks (scans in reach 1-200, the landmark
//! matched at its own rate; one in ten gone after day 300, matched then only at the
//! false-match rate). Measures adding the sessions' evidence (what a restore does) and one
//! refit's estimate of every landmark. `cargo bench --bench persistence`.

use map_scorer::core::evidence::EvidenceHistory;
use map_scorer::core::session::{DataQuality, SessionCounts, SessionId, SessionRecord};
use map_scorer::model::persistence::PersistenceParams;
use map_scorer::rng::Rng;
use std::hint::black_box;
use std::time::Instant;

const LANDMARKS: usize = 100_000;
const SESSIONS: usize = 365;
const DAY_NS: i64 = 86_400_000_000_000;

fn records() -> Vec<SessionRecord> {
    let mut rng = Rng::new(14);
    let rates: Vec<f64> = (0..LANDMARKS).map(|_| rng.range(0.2, 0.95)).collect();
    (0..SESSIONS)
        .map(|day| {
            let mut evidence = Vec::new();
            for (i, rate) in rates.iter().enumerate() {
                if !rng.chance(0.2) {
                    continue;
                }
                let in_reach = 1 + (rng.next_u64() % 200) as u32;
                let gone = i % 10 == 0 && day >= 300;
                let p = if gone { 0.01 } else { *rate };
                // A binomial draw by its normal approximation, clamped: the counts'
                // distribution does not matter to the cost.
                let mean = in_reach as f64 * p;
                let sd = (mean * (1.0 - p)).sqrt();
                let matched = (mean + sd * rng.normal())
                    .round()
                    .clamp(0.0, in_reach as f64);
                evidence.push((i as u64, in_reach, matched as u32));
            }
            SessionRecord {
                id: SessionId::new(format!("day_{day:03}"), day as i64 * DAY_NS, ""),
                last_stamp: day as i64 * DAY_NS + 1,
                distance_m: 0.0,
                counts: SessionCounts::default(),
                quality: DataQuality::default(),
                trail: Vec::new(),
                landmarks: Vec::new(),
                evidence,
                sightings: Default::default(),
            }
        })
        .collect()
}

fn main() {
    let records = records();
    let entries: usize = records.iter().map(|r| r.evidence.len()).sum();
    println!("{LANDMARKS} landmarks, {SESSIONS} sessions, {entries} evidence entries");
    let index = |id: u64| Some(id as u32);
    for (name, order) in [("in order", false), ("reversed", true)] {
        let t = Instant::now();
        let mut history = EvidenceHistory::default();
        if order {
            for r in records.iter().rev() {
                history.add_record(r, index);
            }
        } else {
            for r in &records {
                history.add_record(r, index);
            }
        }
        let add_s = t.elapsed().as_secs_f64();
        let params = PersistenceParams::default();
        let mut times = Vec::new();
        let mut vanished = 0;
        for _ in 0..5 {
            let t = Instant::now();
            let estimates = black_box(history.estimates(LANDMARKS, &[], &params));
            times.push(t.elapsed().as_secs_f64());
            vanished = estimates.iter().filter(|p| p.vanished(0.5)).count();
        }
        times.sort_by(f64::total_cmp);
        println!(
            "sessions added {name}: {add_s:.2} s; estimate of every landmark: median {:.0} ms \
             (min {:.0}, max {:.0}); {vanished} judged vanished (10,000 gone after day 300)",
            times[2] * 1e3,
            times[0] * 1e3,
            times[4] * 1e3
        );
    }
}
