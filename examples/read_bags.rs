//! The floor a replay is measured against: every message of the given rosbag2 bags read and
//! CDR-decoded, every match walked, nothing accumulated. It reads as `map_scorer replay`
//! does, the fastest way this crate has: `bag::reader::read_file` (records borrowed from the
//! mapped file) and the direct CDR walks of the two hot types (`msgs::cdr`), so the ratio of
//! a replay to this is what the accumulating costs. Bags are read in parallel on `--jobs N`
//! threads (default: the core count), as `map_scorer replay --jobs` reads them. Prints one
//! line: messages, matches, seconds.
//!
//! `cargo run --release --example read_bags -- [--jobs N] BAG...` (scripts/bench_fleet.sh).

use map_scorer::bag::reader::read_file;
use map_scorer::msgs::cdr;
use map_scorer::msgs::map_scorer_msgs::LandmarkMap;
use map_scorer::msgs::RosMessage;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// (messages, matches) of one bag directory or .mcap file.
fn read_bag(bag: &PathBuf) -> Result<(u64, u64), String> {
    let files: Vec<PathBuf> = if bag.is_dir() {
        let mut files: Vec<PathBuf> = std::fs::read_dir(bag)
            .map_err(|e| format!("{}: {e}", bag.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
            .collect();
        files.sort();
        files
    } else {
        vec![bag.clone()]
    };
    let (mut messages, mut matches) = (0u64, 0u64);
    for path in files {
        let report = read_file(&path, |channel, _, data| {
            let decoded = match channel.type_name.as_str() {
                "geometry_msgs/msg/PoseWithCovarianceStamped" => {
                    cdr::pose_with_covariance_stamped(data).map(|_| ())
                }
                "map_scorer_msgs/msg/MatchedLandmarks" => {
                    cdr::matched_landmarks(data, |id, xyz| (id, xyz)).map(|(_, _, m)| {
                        matches += m.len() as u64;
                    })
                }
                "map_scorer_msgs/msg/LandmarkMap" => LandmarkMap::from_cdr(data).map(|_| ()),
                _ => Ok(()),
            };
            decoded.map_err(|e| format!("{}: {e}", channel.type_name))
        })
        .map_err(|e| format!("{}: {e}", path.display()))?;
        if let Some(why) = report.cut_short {
            return Err(format!("{}: cut short: {why}", path.display()));
        }
        messages += report.messages;
    }
    Ok((messages, matches))
}

fn main() {
    let mut args = std::env::args().skip(1);
    let mut jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut bags = Vec::new();
    while let Some(arg) = args.next() {
        if arg == "--jobs" {
            jobs = args
                .next()
                .and_then(|v| v.parse().ok())
                .filter(|&n| n > 0)
                .expect("--jobs takes a positive number");
        } else {
            bags.push(PathBuf::from(arg));
        }
    }
    if bags.is_empty() {
        eprintln!("usage: read_bags [--jobs N] BAG...");
        std::process::exit(2);
    }
    let start = Instant::now();
    let next = AtomicUsize::new(0);
    let totals: Vec<Result<(u64, u64), String>> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..jobs.min(bags.len()))
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(bag) = bags.get(i) else { break };
                        done.push(read_bag(bag));
                    }
                    done
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().expect("reader thread"))
            .collect()
    });
    let (mut messages, mut matches) = (0, 0);
    for total in totals {
        match total {
            Ok((m, k)) => {
                messages += m;
                matches += k;
            }
            Err(e) => {
                eprintln!("read_bags: {e}");
                std::process::exit(1);
            }
        }
    }
    println!(
        "read {messages} messages ({matches} matches) from {} bags on {jobs} threads in {:.3} s",
        bags.len(),
        start.elapsed().as_secs_f64()
    );
}
