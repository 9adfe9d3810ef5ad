//! `map_scorer simulate`: the built-in campus, one rosbag2 bag per weekly drive, written
//! with our bag writer on the topics a localiser and its vehicle would publish, plus the
//! ground truth of every prior-map landmark.

use crate::bag::writer::{BagWriter, RecordedQos};
use crate::core::NANOS_PER_SEC;
use crate::eval::parallel_map;
use crate::msgs::builtin_interfaces::Time;
use crate::msgs::geometry_msgs::{
    Point, Pose, PoseStamped, PoseWithCovariance, PoseWithCovarianceStamped, Quaternion, Transform,
    TransformStamped, Twist, TwistWithCovariance, Vector3,
};
use crate::msgs::map_scorer_msgs::{
    Detection, DetectionSources, Detections, Landmark, LandmarkMap, MatchedLandmark,
    MatchedLandmarks,
};
use crate::msgs::nav_msgs::Odometry;
use crate::msgs::std_msgs::Header;
use crate::msgs::tf2_msgs::TFMessage;
use crate::router::{TF_STATIC_TOPIC, TF_TOPIC};
use crate::sim::{drive, SimConfig, Simulation, Week, DEFAULT_SEED};
use crate::tables::{write_csv, GroundTruthRow, GROUND_TRUTH_COLUMNS};
use crate::topics::{
    DETECTIONS, GROUND_TRUTH_DETECTIONS, GROUND_TRUTH_POSE as TRUTH_TOPIC, ODOM as ODOM_TOPIC,
};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Week 0 starts at this ROS time (14 Nov 2023); week k a week later each.
const EPOCH_S: i64 = 1_700_000_000;

/// The simulated sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Default)]
pub enum SensorKind {
    /// The VLP-16 of the paper: 360 degrees, 30 m, at base_link's origin; scans in
    /// base_link, no /tf written (the bags of earlier versions).
    #[default]
    Lidar,
    /// A forward camera: 90 degrees, 25 m, 1.5 m ahead of base_link; scans and detections
    /// in its frame `camera`, with /tf (map -> odom -> base_link, the odometry's drift in
    /// map -> odom) and /tf_static (base_link -> camera).
    Camera,
}

impl SensorKind {
    /// The drive parameters with this sensor.
    pub fn apply(self, drive: crate::sim::DriveParams) -> crate::sim::DriveParams {
        match self {
            SensorKind::Lidar => drive,
            SensorKind::Camera => drive.with_camera(),
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output directory: week_NN/ bags and ground_truth.csv (created; must not already hold
    /// a simulation).
    #[arg(long)]
    out: PathBuf,
    /// Seed of the world and the drives.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    seed: u64,
    /// Weekly drives, week 0 (the mapping drive) included.
    #[arg(long, default_value_t = 26)]
    weeks: u32,
    /// The last this many weeks are held out for evaluation.
    #[arg(long, default_value_t = 4)]
    heldout: u32,
    /// Drive the loop in the other direction in odd weeks.
    #[arg(long)]
    both_directions: bool,
    /// The vehicle's sensor.
    #[arg(long, value_enum, default_value_t = SensorKind::Lidar)]
    sensor: SensorKind,
}

pub fn run(args: Args) -> Result<ExitCode> {
    let mut config = SimConfig::new(args.seed, args.weeks, args.heldout)?;
    config.drive.both_directions = args.both_directions;
    config.drive = args.sensor.apply(config.drive);
    let sim = Simulation::new(config);
    let written = write_simulation(&sim, &args.out, |week| {
        eprint!("\r  simulated week {week:>2}   ");
    })?;
    eprintln!();
    println!("{}", describe(&sim, &args.out, &written));
    Ok(ExitCode::SUCCESS)
}

/// One line about what was written.
pub(crate) fn describe(sim: &Simulation, out: &Path, written: &[PathBuf]) -> String {
    let c = &sim.config;
    let count = |k| sim.map.iter().filter(|m| m.kind == k).count();
    format!(
        "simulated {} weeks (seed {}) into {}: prior map {} landmarks ({} static, {} transient, {} removed in week {}); \
         training weeks {}..={}, held-out weeks {}..={}; {} bags",
        c.weeks,
        c.seed,
        out.display(),
        sim.map.len(),
        count(crate::sim::Kind::Static),
        count(crate::sim::Kind::Transient),
        count(crate::sim::Kind::Removed),
        c.world.construction_week,
        c.training_weeks().start,
        c.training_weeks().end - 1,
        c.heldout_weeks().start,
        c.heldout_weeks().end - 1,
        written.len()
    )
}

/// The bag directory of `week`.
pub fn week_dir(out: &Path, week: u32) -> PathBuf {
    out.join(format!("week_{week:02}"))
}

/// Writes every week's bag and ground_truth.csv into `out`; `progress(week)` after each.
pub(crate) fn write_simulation(
    sim: &Simulation,
    out: &Path,
    progress: impl Fn(u32) + Sync,
) -> Result<Vec<PathBuf>> {
    if out.is_file() {
        bail!("{} is a file, not a directory", out.display());
    }
    if week_dir(out, 0).exists() || out.join("ground_truth.csv").exists() {
        bail!(
            "{} already holds a simulation (week_00/ or ground_truth.csv): choose an empty directory",
            out.display()
        );
    }
    // Header stamps are 32-bit seconds: the last drive (a day at most) must fit.
    let last = stamp(sim.config.weeks.saturating_sub(1), 86_400.0).div_euclid(NANOS_PER_SEC);
    if last > i32::MAX as i64 {
        bail!(
            "{} weeks from the simulation's start run past the 32-bit ROS stamps of 2038: use fewer --weeks",
            sim.config.weeks
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let weeks: Vec<u32> = (0..sim.config.weeks).collect();
    let results = parallel_map(&weeks, 2, |&week| -> Result<PathBuf> {
        let dir = week_dir(out, week);
        write_week(sim, week, &dir)?;
        progress(week);
        Ok(dir)
    });
    let written = results.into_iter().collect::<Result<Vec<_>>>()?;
    let rows = sim.map.iter().map(|m| GroundTruthRow {
        id: m.id,
        kind: m.kind.name().into(),
        removed_week: m.removed_week.map_or(-1, i64::from),
    });
    let csv = write_csv(GROUND_TRUTH_COLUMNS, rows);
    let path = out.join("ground_truth.csv");
    std::fs::write(&path, csv).with_context(|| format!("writing {}", path.display()))?;
    Ok(written)
}

fn header(stamp: i64, frame: &str) -> Header {
    Header {
        stamp: Time {
            sec: stamp.div_euclid(NANOS_PER_SEC) as i32,
            nanosec: stamp.rem_euclid(NANOS_PER_SEC) as u32,
        },
        frame_id: frame.into(),
    }
}

fn pose(x: f64, y: f64, yaw: f64) -> Pose {
    Pose {
        position: Point { x, y, z: 0.0 },
        orientation: Quaternion {
            x: 0.0,
            y: 0.0,
            z: (0.5 * yaw).sin(),
            w: (0.5 * yaw).cos(),
        },
    }
}

/// A 6x6 covariance with the planar diagonal (x, y, yaw) given and the rest tiny.
fn covariance(xy: f64, yaw: f64) -> [f64; 36] {
    let mut c = [0.0; 36];
    let diag = [xy, xy, 1e-6, 1e-6, 1e-6, yaw];
    for (i, v) in diag.iter().enumerate() {
        c[i * 6 + i] = *v;
    }
    c
}

/// The stamp (ns) of time `t` seconds into `week`'s drive (each drive starts at 10:00).
pub fn stamp(week: u32, t: f64) -> i64 {
    (EPOCH_S + week as i64 * 7 * 86_400 + 36_000) * NANOS_PER_SEC + (t * 1e9).round() as i64
}

fn write_week(sim: &Simulation, week: u32, dir: &Path) -> Result<()> {
    let w = sim.week(week);
    let log = &w.log;
    let p = &sim.config.drive;
    let mut bag = BagWriter::create(dir)?;
    let t0 = stamp(week, 0.0);
    let map = LandmarkMap {
        header: header(t0, "map"),
        landmarks: sim
            .map
            .iter()
            .map(|m| Landmark {
                id: m.id,
                landmark_class: m.class.code(),
                position: Point {
                    x: m.position[0],
                    y: m.position[1],
                    z: 0.0,
                },
            })
            .collect(),
        part: 0,
        parts: 1,
    };
    // The bags carry the inputs on their default topics (config/map_scorer.yaml's), as a
    // node in the root namespace subscribes to them.
    let inputs = crate::params::InputParams::default().in_root_namespace();
    bag.write(
        &inputs.prior_map_topic,
        RecordedQos::Latched,
        t0 as u64,
        &map,
    )?;
    let (loc_xy, loc_yaw) = (p.localiser_sd.0.powi(2), p.localiser_sd.1.powi(2));
    // A sensor away from base_link's origin has a frame of its own, and the tree with it.
    let with_tf = p.sensor.frame != "base_link";
    if with_tf {
        let [x, y, yaw] = p.sensor.mount;
        let statics = TFMessage {
            transforms: vec![transform(t0, "base_link", &p.sensor.frame, x, y, yaw)],
        };
        bag.write(TF_STATIC_TOPIC, RecordedQos::Latched, t0 as u64, &statics)?;
    }
    let mut scans = log.scans.iter().enumerate().peekable();
    for i in 0..log.truth.len() {
        let (truth, loc, odom) = (log.truth[i], log.localiser[i], log.odom[i]);
        let t = stamp(week, truth.t);
        if with_tf {
            // The localiser's correction of the odometry (map -> odom), and the odometry
            // (odom -> base_link): together the localiser's pose.
            let (ox, oy, oyaw) = (odom.pose.x, odom.pose.y, odom.pose.yaw);
            let map_odom_yaw = loc.yaw - oyaw;
            let (s, c) = map_odom_yaw.sin_cos();
            let (mx, my) = (loc.x - (c * ox - s * oy), loc.y - (s * ox + c * oy));
            let tf = TFMessage {
                transforms: vec![
                    transform(t, "map", "odom", mx, my, map_odom_yaw),
                    transform(t, "odom", "base_link", ox, oy, oyaw),
                ],
            };
            bag.write(TF_TOPIC, RecordedQos::Reliable, t as u64, &tf)?;
        }
        bag.write(
            &inputs.pose_topic,
            RecordedQos::Reliable,
            t as u64,
            &PoseWithCovarianceStamped {
                header: header(t, "map"),
                pose: PoseWithCovariance {
                    pose: pose(loc.x, loc.y, loc.yaw),
                    covariance: covariance(loc_xy, loc_yaw),
                },
            },
        )?;
        bag.write(
            ODOM_TOPIC,
            RecordedQos::Reliable,
            t as u64,
            &Odometry {
                header: header(t, "odom"),
                child_frame_id: "base_link".into(),
                pose: PoseWithCovariance {
                    pose: pose(odom.pose.x, odom.pose.y, odom.pose.yaw),
                    covariance: covariance(0.0, 0.0),
                },
                twist: TwistWithCovariance {
                    twist: Twist {
                        linear: Vector3 {
                            x: odom.v,
                            y: 0.0,
                            z: 0.0,
                        },
                        angular: Vector3 {
                            x: 0.0,
                            y: 0.0,
                            z: odom.omega,
                        },
                    },
                    covariance: covariance(p.odom_sd.0.powi(2), p.odom_sd.1.powi(2)),
                },
            },
        )?;
        bag.write(
            TRUTH_TOPIC,
            RecordedQos::Reliable,
            t as u64,
            &PoseStamped {
                header: header(t, "map"),
                pose: pose(truth.x, truth.y, truth.yaw),
            },
        )?;
        while let Some((k, _)) = scans.next_if(|(_, s)| s.pose_index <= i) {
            write_scan(&mut bag, sim, &w, k, &inputs.matches_topic)?;
        }
    }
    bag.finish()?;
    Ok(())
}

/// A planar transform: `child` at (x, y) in `parent`, turned by `yaw`.
fn transform(stamp: i64, parent: &str, child: &str, x: f64, y: f64, yaw: f64) -> TransformStamped {
    let p = pose(x, y, yaw);
    TransformStamped {
        header: header(stamp, parent),
        child_frame_id: child.into(),
        transform: Transform {
            translation: Vector3 { x, y, z: 0.0 },
            rotation: p.orientation,
        },
    }
}

/// A detection in the sensor frame (x forward, y left).
fn observed(d: &drive::Detection) -> Point {
    Point {
        x: d.range * d.bearing.cos(),
        y: d.range * d.bearing.sin(),
        z: 0.0,
    }
}

/// Scan `k` of the week: the localiser's matches, the detector's raw detections and their
/// truth, all stamped with the scan's time and (but the truth) in the vehicle frame. Every
/// scan gets all three, an empty one too, so a reader can pair them by stamp.
fn write_scan(
    bag: &mut BagWriter,
    sim: &Simulation,
    w: &Week,
    k: usize,
    matches_topic: &str,
) -> Result<()> {
    let scan = &w.log.scans[k];
    let ts = stamp(w.log.week, scan.t);
    let frame = sim.config.drive.sensor.frame.as_str();
    let matches = MatchedLandmarks {
        header: header(ts, frame),
        matches: w.matches[k]
            .iter()
            .map(|(i, d)| MatchedLandmark {
                landmark_id: sim.map[*i].id,
                observed: observed(d),
            })
            .collect(),
    };
    bag.write(matches_topic, RecordedQos::Reliable, ts as u64, &matches)?;
    let detections = Detections {
        header: header(ts, frame),
        detections: scan
            .detections
            .iter()
            .map(|d| Detection {
                landmark_class: d.class.code(),
                position: observed(d),
            })
            .collect(),
    };
    bag.write(DETECTIONS, RecordedQos::Reliable, ts as u64, &detections)?;
    let sources = DetectionSources {
        header: header(ts, frame),
        source_ids: w.sources[k].clone(),
    };
    bag.write(
        GROUND_TRUTH_DETECTIONS,
        RecordedQos::Reliable,
        ts as u64,
        &sources,
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::RosMessage;

    #[test]
    fn an_empty_scan_is_written_as_empty_messages_on_all_three_topics() {
        let sim = Simulation::new(SimConfig::new(11, 3, 1).unwrap());
        let mut w = sim.week(1);
        w.log.scans[0].detections.clear();
        w.matches[0].clear();
        w.sources[0] = sim.sources(&w.log.scans[0]);
        let dir =
            std::env::temp_dir().join(format!("map_scorer_empty_scan_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut bag = BagWriter::create(&dir).unwrap();
        write_scan(&mut bag, &sim, &w, 0, "/matches").unwrap();
        write_scan(&mut bag, &sim, &w, 1, "/matches").unwrap();
        bag.finish().unwrap();
        let files = crate::bag::open_bag(&dir).unwrap().files;
        let mut seen = Vec::new();
        crate::bag::reader::read_file(&files[0], |c, _, payload| {
            let len = match c.topic.as_str() {
                "/matches" => MatchedLandmarks::from_cdr(payload).unwrap().matches.len(),
                DETECTIONS => Detections::from_cdr(payload).unwrap().detections.len(),
                GROUND_TRUTH_DETECTIONS => DetectionSources::from_cdr(payload)
                    .unwrap()
                    .source_ids
                    .len(),
                other => panic!("{other}"),
            };
            seen.push((c.topic.clone(), len));
            Ok(())
        })
        .unwrap();
        let n = w.log.scans[1].detections.len();
        assert!(n > 0);
        assert_eq!(
            seen,
            [
                ("/matches".to_string(), 0),
                (DETECTIONS.to_string(), 0),
                (GROUND_TRUTH_DETECTIONS.to_string(), 0),
                ("/matches".to_string(), w.matches[1].len()),
                (DETECTIONS.to_string(), n),
                (GROUND_TRUTH_DETECTIONS.to_string(), n),
            ]
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
