//! Replay throughput on a bag of over a million messages, beside the raw read-and-decode
//! rate of the same bag with the mcap crate. `cargo bench --bench replay [-- BAG_DIR]`;
//! scripts/bench_replay.sh adds a Python rosbags read of the same bag, in one run.
//!
//! The bag: one 40-minute drive, poses at 50 Hz, scans at 25 Hz with 20 matches each, a
//! 3,000-landmark map, zstd chunks: 120,000 poses + 60,000 scans... repeated over 6 drives
//! of one bag each, 1.08 M messages in all.

use map_scorer::bag::writer::{BagWriter, RecordedQos};
use map_scorer::msgs::builtin_interfaces::Time;
use map_scorer::msgs::geometry_msgs::{
    Point, Pose, PoseWithCovariance, PoseWithCovarianceStamped, Quaternion,
};
use map_scorer::msgs::map_scorer_msgs::{Landmark, LandmarkMap, MatchedLandmark, MatchedLandmarks};
use map_scorer::msgs::std_msgs::Header;
use map_scorer::msgs::RosMessage;
use map_scorer::params::Params;
use map_scorer::replay::{replay, ReplayOptions};
use std::path::{Path, PathBuf};
use std::time::Instant;

const DRIVES: i64 = 6;
const POSES_PER_DRIVE: i64 = 120_000;
const LANDMARKS: u64 = 3000;

fn header(ns: i64, frame: &str) -> Header {
    Header {
        stamp: Time {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        },
        frame_id: frame.into(),
    }
}

fn make_bags(root: &Path) -> Vec<PathBuf> {
    let landmarks: Vec<Landmark> = (0..LANDMARKS)
        .map(|i| Landmark {
            id: i,
            landmark_class: 1,
            position: Point {
                x: (i / 2) as f64 * 2.0,
                y: if i % 2 == 0 { 8.0 } else { -8.0 },
                z: 0.0,
            },
        })
        .collect();
    (0..DRIVES)
        .map(|d| {
            let path = root.join(format!("drive{d}"));
            if path.join("metadata.yaml").exists() {
                return path;
            }
            let _ = std::fs::remove_dir_all(&path);
            let mut bag = BagWriter::create(&path).unwrap();
            let start = 1_700_000_000_000_000_000i64 + d * 86_400_000_000_000;
            bag.write(
                "/map/landmarks",
                RecordedQos::Latched,
                start as u64,
                &LandmarkMap {
                    header: header(start, "map"),
                    landmarks: landmarks.clone(),
                    ..Default::default()
                },
            )
            .unwrap();
            for k in 0..POSES_PER_DRIVE {
                let stamp = start + k * 20_000_000;
                // Back and forth along the 3 km road at 2.5 m/s.
                let x = (k as f64 * 0.05) % 3000.0;
                let pose = PoseWithCovarianceStamped {
                    header: header(stamp, "map"),
                    pose: PoseWithCovariance {
                        pose: Pose {
                            position: Point { x, y: 0.0, z: 0.0 },
                            orientation: Quaternion::default(),
                        },
                        covariance: [0.0; 36],
                    },
                };
                bag.write(
                    "/localisation/pose",
                    RecordedQos::Reliable,
                    stamp as u64,
                    &pose,
                )
                .unwrap();
                if k % 2 == 0 {
                    let first = ((x / 2.0) as u64 * 2)
                        .saturating_sub(10)
                        .min(LANDMARKS - 20);
                    let matches = (first..first + 20)
                        .map(|id| MatchedLandmark {
                            landmark_id: id,
                            observed: Point::default(),
                        })
                        .collect();
                    bag.write(
                        "/localisation/matched_landmarks",
                        RecordedQos::Reliable,
                        stamp as u64 + 1_000_000,
                        &MatchedLandmarks {
                            header: header(stamp, "base_link"),
                            matches,
                        },
                    )
                    .unwrap();
                }
            }
            bag.finish().unwrap()
        })
        .collect()
}

/// The raw rate: every message read with the mcap crate and CDR-decoded into its type.
fn raw_read(bags: &[PathBuf]) -> (u64, f64) {
    let start = Instant::now();
    let mut count = 0;
    for bag in bags {
        for entry in std::fs::read_dir(bag).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_none_or(|e| e != "mcap") {
                continue;
            }
            let file = std::fs::File::open(&path).unwrap();
            let map = unsafe { memmap2::Mmap::map(&file) }.unwrap();
            for message in mcap::MessageStream::new(&map).unwrap() {
                let message = message.unwrap();
                let ok = match message.channel.topic.as_str() {
                    "/localisation/pose" => {
                        PoseWithCovarianceStamped::from_cdr(&message.data).is_ok()
                    }
                    "/localisation/matched_landmarks" => {
                        MatchedLandmarks::from_cdr(&message.data).is_ok()
                    }
                    _ => LandmarkMap::from_cdr(&message.data).is_ok(),
                };
                assert!(ok);
                count += 1;
            }
        }
    }
    (count, start.elapsed().as_secs_f64())
}

fn main() {
    let root = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with('-'))
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench/replay_bags")
        });
    std::fs::create_dir_all(&root).unwrap();
    let bags = make_bags(&root);
    let bytes: u64 = bags
        .iter()
        .flat_map(|b| std::fs::read_dir(b).unwrap())
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum();
    let (count, raw) = raw_read(&bags);
    let (_, raw2) = raw_read(&bags);
    let raw = raw.min(raw2);
    let state = root.join("state");
    let mut best: Option<map_scorer::replay::ReplayReport> = None;
    for _ in 0..3 {
        let _ = std::fs::remove_dir_all(&state);
        let options = ReplayOptions {
            jobs: 1,
            ..ReplayOptions::new(Params::default(), state.clone(), root.join("out"))
        };
        let report = replay(&bags, &options).unwrap();
        if best
            .as_ref()
            .is_none_or(|b| report.streaming_s < b.streaming_s)
        {
            best = Some(report);
        }
    }
    let r = best.unwrap();
    println!(
        "replay benchmark: {} bags, {count} messages, {:.1} MB (zstd chunks); bags in {}",
        bags.len(),
        bytes as f64 / 1e6,
        root.display()
    );
    println!(
        "  raw read + CDR decode (mcap crate): {:.3} s = {:.2} M msg/s",
        raw,
        count as f64 / raw / 1e6
    );
    println!(
        "  replay streaming part: {:.3} s = {:.2} M msg/s, {:.2} M matches/s ({:.2}x the raw read time)",
        r.streaming_s,
        r.messages.read as f64 / r.streaming_s / 1e6,
        r.matches as f64 / r.streaming_s / 1e6,
        r.streaming_s / raw
    );
    println!(
        "  replay session ends ({} sessions: persist, refit, score, write outputs): {:.3} s",
        r.completed, r.session_end_s
    );
    println!(
        "RAW_SECONDS={raw} MESSAGES={count} STREAMING_SECONDS={} BAGS={}",
        r.streaming_s,
        root.display()
    );
}
