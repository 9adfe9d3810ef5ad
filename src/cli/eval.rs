//! `map_scorer eval`: how far the map in a state directory can be pruned before an EKF
//! localising the held-out drives breaks, for our score, the baseline and random orders.

use crate::bag::open_bag;
use crate::bag::reader::{read_file, ReadError};
use crate::convert;
use crate::core::events::LandmarkClass;
use crate::core::Sessions;
use crate::eval::association::Detection;
use crate::eval::ekf::EkfParams;
use crate::eval::{
    parse_drop_rates, sweep, AssociationMode, Drive, EvalMap, Event, ScorerKind, Sweep, SweepConfig,
};
use crate::msgs::builtin_interfaces;
use crate::msgs::geometry_msgs::{PoseStamped, TwistStamped};
use crate::msgs::map_scorer_msgs::{DetectionSources, Detections, MatchedLandmarks};
use crate::msgs::nav_msgs::Odometry;
use crate::msgs::RosMessage;
use crate::params::{InputParams, Params, PoseType};
use crate::pipeline::{
    restore_stored, score, selection_inputs, ModelSummary, Snapshot, StoredModel,
};
use crate::plot::{self, colour, Series};
use crate::selection::modes::Scorer;
use crate::store::StateStore;
use crate::tables::{write_csv, EvalRow, EVAL_COLUMNS};
use crate::topics::{
    DETECTIONS as DETECTIONS_TOPIC, GROUND_TRUTH_DETECTIONS as DETECTIONS_TRUTH_TOPIC,
    GROUND_TRUTH_POSE as TRUTH_TOPIC, ODOM as ODOM_TOPIC,
};
use anyhow::{bail, Context, Result};
use serde_json::json;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The state directory of a replay (its sessions give the scores).
    #[arg(long)]
    state: PathBuf,
    /// Output directory: eval.csv, eval.json, sigma_vs_drop_rate.png and, with
    /// `--association map`, association_vs_drop_rate.png.
    #[arg(long)]
    out: PathBuf,
    /// Held-out drives (rosbag2 directories or .mcap files) with odometry on /odom,
    /// matches, and ground truth on /ground_truth/pose where available.
    #[arg(long = "bag", required = true, num_args = 1..)]
    bags: Vec<PathBuf>,
    /// Drop rates: start:stop:step (stop included) or a list (0,0.2,0.5); each in [0, 1).
    #[arg(long, default_value = "0:0.95:0.05")]
    drop_rates: String,
    /// Scorers to compare: any of score, baseline, random.
    #[arg(long, default_value = "score,baseline,random")]
    scorers: String,
    /// Random orders averaged for the random scorer.
    #[arg(long, default_value_t = 10)]
    seeds: u32,
    /// A drive fails when sigma_max exceeds this many metres...
    #[arg(long, default_value_t = 1.0)]
    sigma_fail: f64,
    /// ... or its position error exceeds this many metres.
    #[arg(long, default_value_t = 2.0)]
    error_fail: f64,
    /// ROS 2 parameter file (core and model parameters, the matches topic).
    #[arg(long)]
    params_file: Option<PathBuf>,
    /// Which associations the EKF updates with: `map` (it associates each scan's raw
    /// detections on /perception/detections with the landmarks of the map under evaluation,
    /// from its own estimate) or `localiser` (the recorded matches of the kept landmarks).
    /// Default: map when every bag carries detections, localiser when none does.
    #[arg(long, value_enum)]
    association: Option<AssociationArg>,
    /// The localiser's pose topic (its starting pose without ground truth); default the
    /// parameter file's `pose_topic`.
    #[arg(long)]
    pose_topic: Option<String>,
    /// Its type: geometry_msgs/msg/PoseWithCovarianceStamped, geometry_msgs/msg/PoseStamped
    /// or nav_msgs/msg/Odometry; default the parameter file's `pose_type`.
    #[arg(long)]
    pose_type: Option<String>,
    /// The odometry the filter predicts with: nav_msgs/msg/Odometry or
    /// geometry_msgs/msg/TwistStamped (the type read from the bag's schema).
    #[arg(long, default_value = ODOM_TOPIC)]
    odom_topic: String,
    /// The raw detections (map_scorer_msgs/msg/Detections) for `--association map`.
    #[arg(long, default_value = DETECTIONS_TOPIC)]
    detections_topic: String,
    /// Their ground truth (map_scorer_msgs/msg/DetectionSources): without it no
    /// association rates.
    #[arg(long, default_value = DETECTIONS_TRUTH_TOPIC)]
    detections_truth_topic: String,
    /// The true pose (geometry_msgs/msg/PoseStamped): without it no error figures.
    #[arg(long, default_value = TRUTH_TOPIC)]
    truth_topic: String,
    /// EKF: speed noise density, m/sqrt(s) (the simulator's odometry: 0.15).
    #[arg(long, default_value_t = EkfParams::default().speed_noise)]
    speed_noise: f64,
    /// EKF: yaw-rate noise density, rad/sqrt(s).
    #[arg(long, default_value_t = EkfParams::default().yaw_rate_noise)]
    yaw_rate_noise: f64,
    /// EKF: range noise of a detection, metres (detector plus mapping error).
    #[arg(long, default_value_t = EkfParams::default().range_sd)]
    range_sd: f64,
    /// EKF: bearing noise of a detection, degrees.
    #[arg(long, default_value_t = EkfParams::default().bearing_sd.to_degrees())]
    bearing_sd_deg: f64,
    /// EKF: the gate on the squared Mahalanobis innovation, for the association and the
    /// update (9.21: the 99% point of chi-square with 2 degrees of freedom).
    #[arg(long, default_value_t = EkfParams::default().gate_chi2)]
    gate_chi2: f64,
}

/// Where a held-out drive's inputs are in its bag.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct EvalTopics {
    /// The localiser's pose and its type.
    pub pose_topic: String,
    /// ...
    pub pose_type: PoseType,
    /// The localiser's matches (`--association localiser`).
    pub matches_topic: String,
    /// Odometry.
    pub odom_topic: String,
    /// Raw detections.
    pub detections_topic: String,
    /// Their ground truth.
    pub detections_truth_topic: String,
    /// The true pose.
    pub truth_topic: String,
}

impl EvalTopics {
    /// The node's input topics (as a node in the root namespace resolves them: the bags'
    /// names) and the simulator's names for the rest.
    pub(crate) fn of(input: &InputParams) -> EvalTopics {
        let input = input.in_root_namespace();
        EvalTopics {
            pose_topic: input.pose_topic.clone(),
            pose_type: input.pose_type,
            matches_topic: input.matches_topic.clone(),
            odom_topic: ODOM_TOPIC.into(),
            detections_topic: DETECTIONS_TOPIC.into(),
            detections_truth_topic: DETECTIONS_TRUTH_TOPIC.into(),
            truth_topic: TRUTH_TOPIC.into(),
        }
    }

    /// The parameter file's topics with the command line's over them.
    fn from_args(input: &InputParams, args: &Args) -> Result<EvalTopics> {
        let mut topics = EvalTopics::of(input);
        if let Some(t) = &args.pose_topic {
            topics.pose_topic = crate::topics::under_default_node(t);
        }
        if let Some(t) = &args.pose_type {
            topics.pose_type = PoseType::parse(t).with_context(|| {
                format!(
                    "--pose-type {t}: not one of geometry_msgs/msg/PoseWithCovarianceStamped, \
                     geometry_msgs/msg/PoseStamped, nav_msgs/msg/Odometry"
                )
            })?;
        }
        topics.odom_topic = args.odom_topic.clone();
        topics.detections_topic = args.detections_topic.clone();
        topics.detections_truth_topic = args.detections_truth_topic.clone();
        topics.truth_topic = args.truth_topic.clone();
        Ok(topics)
    }
}

/// The filter's noise model from the command line, each value finite and positive.
fn ekf_from_args(args: &Args) -> Result<EkfParams> {
    let values = [
        ("--speed-noise", args.speed_noise),
        ("--yaw-rate-noise", args.yaw_rate_noise),
        ("--range-sd", args.range_sd),
        ("--bearing-sd-deg", args.bearing_sd_deg),
        ("--gate-chi2", args.gate_chi2),
    ];
    if let Some((flag, v)) = values.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
        bail!("{flag} must be a finite positive number, got {v}");
    }
    Ok(EkfParams {
        speed_noise: args.speed_noise,
        yaw_rate_noise: args.yaw_rate_noise,
        range_sd: args.range_sd,
        bearing_sd: args.bearing_sd_deg.to_radians(),
        gate_chi2: args.gate_chi2,
        ..EkfParams::default()
    })
}

/// `--association`'s values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AssociationArg {
    /// Associate the raw detections against the evaluated map.
    Map,
    /// Use the localiser's recorded matches.
    Localiser,
}

/// The association mode for `drives`: the one asked for, which the bags must support, or
/// map when every drive carries detections and localiser when none does. A bag set in
/// which only some drives carry detections is an error unless the mode is given: the
/// figures of the two kinds of drive would not compare.
pub(crate) fn association_mode(
    asked: Option<AssociationArg>,
    drives: &[Drive],
    detections_topic: &str,
) -> Result<AssociationMode> {
    let without: Vec<&str> = drives
        .iter()
        .filter(|d| {
            !d.events
                .iter()
                .any(|e| matches!(e, Event::Detections { .. }))
        })
        .map(|d| d.name.as_str())
        .collect();
    match asked {
        Some(AssociationArg::Localiser) => Ok(AssociationMode::Localiser),
        Some(AssociationArg::Map) if without.is_empty() => Ok(AssociationMode::Map),
        Some(AssociationArg::Map) => bail!(
            "--association map needs raw detections on {detections_topic}, and these bags have none: {}",
            without.join(", ")
        ),
        None if without.is_empty() => Ok(AssociationMode::Map),
        None if without.len() == drives.len() => Ok(AssociationMode::Localiser),
        None => bail!(
            "only some bags carry raw detections on {detections_topic} (not: {}): give --association localiser \
             to evaluate all of them on the recorded matches",
            without.join(", ")
        ),
    }
}

/// The most random orders a sweep averages over (each is a full sweep of every drive).
pub(crate) const MAX_SEEDS: u32 = 10_000;

/// The sweep configuration from the command line's text.
pub(crate) fn sweep_config(
    drop_rates: &str,
    scorers: &str,
    seeds: u32,
    sigma_fail: f64,
    error_fail: f64,
) -> Result<SweepConfig> {
    let drop_rates =
        parse_drop_rates(drop_rates).map_err(|e| anyhow::anyhow!("--drop-rates: {e}"))?;
    let scorers = ScorerKind::parse_list(scorers).map_err(|e| anyhow::anyhow!("--scorers: {e}"))?;
    if seeds == 0 && scorers.contains(&ScorerKind::Random) {
        bail!("--seeds must be at least 1 for the random scorer");
    }
    if seeds > MAX_SEEDS {
        bail!("--seeds must be at most {MAX_SEEDS}, got {seeds}");
    }
    if !(sigma_fail > 0.0 && error_fail > 0.0) {
        bail!("--sigma-fail and --error-fail must be positive");
    }
    Ok(SweepConfig {
        drop_rates,
        scorers,
        seeds,
        sigma_fail_m: sigma_fail,
        error_fail_m: error_fail,
        // Decided from the bags ([`association_mode`]) once they are read.
        association: AssociationMode::Localiser,
        ..SweepConfig::default()
    })
}

pub fn run(args: Args) -> Result<ExitCode> {
    let mut params = Params::default();
    if let Some(file) = &args.params_file {
        for warning in params.apply_file(file, "map_scorer")? {
            eprintln!("map_scorer: warning: {warning}");
        }
    }
    let mut config = sweep_config(
        &args.drop_rates,
        &args.scorers,
        args.seeds,
        args.sigma_fail,
        args.error_fail,
    )?;
    config.ekf = ekf_from_args(&args)?;
    let topics = EvalTopics::from_args(&params.input, &args)?;
    let (map, _) = load_eval_map(&args.state, &params)?;
    let drives = load_drives(&args.bags, &map, &topics)?;
    config.association = association_mode(args.association, &drives, &topics.detections_topic)?;
    for warning in training_bag_warnings(&drives, &session_sources(&args.state)?) {
        eprintln!("map_scorer: warning: {warning}");
    }
    eprintln!(
        "evaluating {} landmarks on {} drive(s): {} drop rates x {} scorer(s), association: {}",
        map.ids.len(),
        drives.len(),
        config.drop_rates.len(),
        config.scorers.len(),
        config.association.name()
    );
    let result = sweep(&map, &drives, &config);
    write_outputs(&args.out, &result, &config, &drives)?;
    for (k, rate) in &result.failure_drop_rate {
        println!("failure drop rate {:<8} {rate:.3}", k.name());
    }
    println!("outputs in {}", args.out.display());
    Ok(ExitCode::SUCCESS)
}

/// The sources (bag names) of the state's completed sessions.
pub(crate) fn session_sources(state: &Path) -> Result<Vec<String>> {
    let (store, _) = StateStore::open_read_only(state)
        .with_context(|| format!("opening state directory {}", state.display()))?;
    Ok(store.sessions()?.into_iter().map(|s| s.id.source).collect())
}

/// A warning for each drive named like a session the state was trained on: evaluating on
/// training data flatters every scorer.
pub(crate) fn training_bag_warnings(drives: &[Drive], sources: &[String]) -> Vec<String> {
    drives
        .iter()
        .filter(|d| sources.contains(&d.name))
        .map(|d| {
            format!(
                "--bag {} has the name of a session the state was trained on: the evaluation should use held-out drives",
                d.name
            )
        })
        .collect()
}

/// (score, kept) per landmark id.
pub(crate) type ScoresById = HashMap<u64, (f64, bool)>;

/// The model the pipeline stored in model.json and its scores and auto selection by id:
/// `Ok(None)` when the state holds no model; a stored NaN score (written as null) reads as
/// NaN.
pub(crate) fn stored_scores(store: &StateStore) -> Result<Option<(ModelSummary, ScoresById)>> {
    let Some(model) = store
        .model::<StoredModel>()
        .context("model.json in the state does not read as the pipeline's stored model")?
    else {
        return Ok(None);
    };
    let scores = model
        .scores
        .into_iter()
        .map(|(id, s, kept)| (id, (s, kept)))
        .collect();
    Ok(Some((model.summary, scores)))
}

/// The state's landmarks with our scores and the baseline's (distance driven while
/// observing), and the snapshot they come from.
///
/// One source for the scores and the kept flags: those the pipeline stored in model.json
/// (the state's own parameters made them), with its summary, when it holds one for every
/// landmark; else a refit on the state's sessions, as the pipeline does (with a warning
/// when a stored model exists but does not cover the map). The core is restored with the
/// parameters the state recorded ([`restore_stored`]), not the run's: its sessions were
/// accumulated with those. Not through a [`crate::pipeline::Pipeline`]: that opens the
/// state for writing, and eval only reads it.
pub(crate) fn load_eval_map(state: &Path, params: &Params) -> Result<(EvalMap, Snapshot)> {
    if !state.is_dir() {
        bail!("{}: no such state directory", state.display());
    }
    let (store, _) = StateStore::open_read_only(state)
        .with_context(|| format!("opening state directory {}", state.display()))?;
    // From the snapshot where one holds (a large state opens in about a second instead of
    // merging every session), never writing one: eval only reads.
    let (core, warnings) = restore_stored(&params.core, &store, false)?;
    for warning in warnings {
        eprintln!("map_scorer: warning: {warning}");
    }
    if core.landmarks().is_empty() || core.session_count() == 0 {
        bail!(
            "{}: the state holds no prior map or no completed session: replay the training drives into it first",
            state.display()
        );
    }
    let rows = core.predictors(Sessions::Completed);
    let policy = store.selection()?.unwrap_or_default();
    let mut snapshot = score(
        &rows,
        &params.model,
        core.session_count(),
        &policy,
        &selection_inputs(&core, &params.model),
    )?;
    match stored_scores(&store)? {
        Some((summary, stored)) if rows.iter().all(|r| stored.contains_key(&r.id)) => {
            let differ = rows
                .iter()
                .zip(&snapshot.kept)
                .filter(|(r, kept)| stored[&r.id].1 != **kept)
                .count();
            if differ > 0 {
                eprintln!(
                    "map_scorer: warning: {}: a refit on the {} sessions keeps {differ} landmark(s) differently from model.json; \
                     using model.json's scores and selection (the state's own parameters made them)",
                    state.display(),
                    core.session_count()
                );
            }
            for (i, r) in rows.iter().enumerate() {
                let (s, kept) = stored[&r.id];
                snapshot.scores[i] = s;
                snapshot.kept[i] = kept;
            }
            snapshot.summary = summary;
        }
        Some((_, stored)) => {
            let missing = rows.iter().filter(|r| !stored.contains_key(&r.id)).count();
            eprintln!(
                "map_scorer: warning: {}: model.json holds no score for {missing} of the {} landmarks: using a refit on the {} sessions for every score",
                state.display(),
                rows.len(),
                core.session_count()
            );
        }
        None => {}
    }
    let map = EvalMap {
        ids: rows.iter().map(|r| r.id).collect(),
        positions: rows
            .iter()
            .map(|r| [r.position[0], r.position[1]])
            .collect(),
        classes: rows.iter().map(|r| r.class).collect(),
        score: snapshot.scores.clone(),
        // The refit's persistence on the state's own sessions (model.json stores decisions
        // only for the selection in force, which a what-if drop rate replaces).
        vanished: snapshot
            .decisions
            .iter()
            .map(|d| *d == crate::selection::Decision::DroppedVanished)
            .collect(),
        baseline: Scorer::baseline_scores(&rows),
    };
    Ok((map, snapshot))
}

/// Reads the held-out drives.
pub(crate) fn load_drives(
    bags: &[PathBuf],
    map: &EvalMap,
    topics: &EvalTopics,
) -> Result<Vec<Drive>> {
    let index: HashMap<u64, u32> = map
        .ids
        .iter()
        .enumerate()
        .map(|(i, id)| (*id, i as u32))
        .collect();
    bags.iter().map(|b| load_drive(b, &index, topics)).collect()
}

/// The filter's odometry from either type a bag may carry on the odometry topic (read from
/// the channel's schema): the header stamp, the forward speed and the yaw rate.
fn decode_odometry(
    type_name: &str,
    payload: &[u8],
) -> std::result::Result<(builtin_interfaces::Time, f64, f64), String> {
    if type_name == Odometry::ROS_NAME {
        let m = Odometry::from_cdr(payload)
            .map_err(|_| "a nav_msgs/msg/Odometry message does not decode".to_string())?;
        Ok((
            m.header.stamp,
            m.twist.twist.linear.x,
            m.twist.twist.angular.z,
        ))
    } else if type_name == TwistStamped::ROS_NAME {
        let m = TwistStamped::from_cdr(payload)
            .map_err(|_| "a geometry_msgs/msg/TwistStamped message does not decode".to_string())?;
        Ok((m.header.stamp, m.twist.linear.x, m.twist.angular.z))
    } else {
        Err(format!(
            "odometry of type {type_name}: the evaluation reads nav_msgs/msg/Odometry or \
             geometry_msgs/msg/TwistStamped"
        ))
    }
}

/// One held-out drive from a bag: odometry, matches with known ids, ground truth.
pub(crate) fn load_drive(
    path: &Path,
    index: &HashMap<u64, u32>,
    topics: &EvalTopics,
) -> Result<Drive> {
    let input = open_bag(path)?;
    let mut raw: Vec<(i64, Event)> = Vec::new();
    let mut initial_truth: Option<(i64, [f64; 3])> = None;
    let mut initial_pose: Option<(i64, [f64; 3])> = None;
    // DetectionSources by stamp, paired with the Detections of the same stamp afterwards
    // (the two topics need not interleave in the bag).
    let mut truth_by_stamp: HashMap<i64, Vec<i64>> = HashMap::new();
    let (pose_topic, matches_topic) = (topics.pose_topic.as_str(), topics.matches_topic.as_str());
    for file in &input.files {
        let result = read_file(file, |channel, _, payload| {
            let topic = channel.topic.as_str();
            let bad = |what: &str| {
                format!(
                    "{}: a {what} message on {topic} does not decode",
                    file.display()
                )
            };
            if topic == topics.odom_topic {
                let (stamp, v, omega) = decode_odometry(&channel.type_name, payload)
                    .map_err(|e| format!("{}: {e} on {topic}", file.display()))?;
                let t = crate::core::events::stamp_from_ros(stamp.sec, stamp.nanosec);
                raw.push((t, Event::Odom { t: 0.0, v, omega }));
            } else if topic == topics.truth_topic {
                let m =
                    PoseStamped::from_cdr(payload).map_err(|_| bad("geometry_msgs/PoseStamped"))?;
                let p = convert::pose_stamped(&m).pose;
                if initial_truth.is_none_or(|(t0, _)| p.stamp < t0) {
                    initial_truth = Some((p.stamp, [p.x, p.y, p.yaw]));
                }
                raw.push((
                    p.stamp,
                    Event::Truth {
                        t: 0.0,
                        x: p.x,
                        y: p.y,
                    },
                ));
            } else if topic == pose_topic {
                if let Ok(p) = convert::decode_pose(topics.pose_type, payload) {
                    let p = p.pose;
                    if initial_pose.is_none_or(|(t0, _)| p.stamp < t0) {
                        initial_pose = Some((p.stamp, [p.x, p.y, p.yaw]));
                    }
                }
            } else if topic == matches_topic {
                let m = MatchedLandmarks::from_cdr(payload).map_err(|_| bad("MatchedLandmarks"))?;
                let scan = convert::scan(&m);
                let obs = scan
                    .matches
                    .iter()
                    .filter_map(|x| {
                        let i = index.get(&x.landmark_id)?;
                        let (ox, oy) = (x.observed[0], x.observed[1]);
                        Some((*i, ox.hypot(oy), oy.atan2(ox)))
                    })
                    .collect();
                raw.push((scan.stamp, Event::Scan { t: 0.0, obs }));
            } else if topic == topics.detections_topic {
                raw.push(decode_detections(payload).ok_or_else(|| bad("Detections"))?);
            } else if topic == topics.detections_truth_topic {
                let m = DetectionSources::from_cdr(payload).map_err(|_| bad("DetectionSources"))?;
                let t =
                    crate::core::events::stamp_from_ros(m.header.stamp.sec, m.header.stamp.nanosec);
                truth_by_stamp.insert(t, m.source_ids);
            }
            Ok(())
        });
        match result {
            Ok(_) => {}
            Err(ReadError::Rejected(message)) => bail!(message),
            Err(e) => return Err(e.into()),
        }
    }
    if !raw.iter().any(|(_, e)| matches!(e, Event::Odom { .. })) {
        bail!(
            "{}: no odometry on {}: the evaluation's EKF predicts with it (--odom-topic)",
            path.display(),
            topics.odom_topic
        );
    }
    let Some((_, initial)) = initial_truth.or(initial_pose) else {
        bail!(
            "{}: neither {} nor {pose_topic} gives a starting pose (--truth-topic, --pose-topic)",
            path.display(),
            topics.truth_topic
        );
    };
    attach_sources(&mut raw, &truth_by_stamp, index);
    let drive = Drive::new(input.name, initial, in_time_order(raw));
    if drive.non_finite_odometry > 0 {
        eprintln!(
            "map_scorer: warning: {}: {} odometry message(s) on {} with a non-finite speed or yaw rate left out",
            path.display(),
            topics.odom_topic,
            drive.non_finite_odometry
        );
    }
    Ok(drive)
}

/// The events in stamp order, timed in seconds from the first.
fn in_time_order(mut raw: Vec<(i64, Event)>) -> Vec<Event> {
    raw.sort_by_key(|(t, _)| *t);
    let t0 = raw.first().map_or(0, |(t, _)| *t);
    raw.into_iter()
        .map(|(t, mut e)| {
            let secs = (t - t0) as f64 * 1e-9;
            match &mut e {
                Event::Odom { t, .. }
                | Event::Scan { t, .. }
                | Event::Detections { t, .. }
                | Event::Truth { t, .. } => *t = secs,
            }
            e
        })
        .collect()
}

/// A Detections message as (stamp, an event without sources): positions in the vehicle
/// frame as range and bearing, classes by their codes; None when it does not decode.
fn decode_detections(payload: &[u8]) -> Option<(i64, Event)> {
    let m = Detections::from_cdr(payload).ok()?;
    let t = crate::core::events::stamp_from_ros(m.header.stamp.sec, m.header.stamp.nanosec);
    let detections = m
        .detections
        .iter()
        .map(|d| {
            let class = LandmarkClass::from_code(d.landmark_class);
            Detection::from_point(class, d.position.x, d.position.y)
        })
        .collect();
    let event = Event::Detections {
        t: 0.0,
        detections,
        sources: None,
    };
    Some((t, event))
}

/// Gives each scan's detections the true sources of the DetectionSources of the same stamp:
/// prior-map ids as indices into the evaluation map (-1, and ids the map does not hold, as
/// None). A scan without truth, or with a list of another length, keeps `sources: None`.
fn attach_sources(
    raw: &mut [(i64, Event)],
    truth_by_stamp: &HashMap<i64, Vec<i64>>,
    index: &HashMap<u64, u32>,
) {
    for (stamp, event) in raw.iter_mut() {
        if let Event::Detections {
            detections,
            sources,
            ..
        } = event
        {
            *sources = truth_by_stamp
                .get(stamp)
                .filter(|ids| ids.len() == detections.len())
                .map(|ids| {
                    ids.iter()
                        .map(|&id| {
                            u64::try_from(id)
                                .ok()
                                .and_then(|id| index.get(&id).copied())
                        })
                        .collect()
                });
        }
    }
}

/// Per scorer, one value per drop rate: `combine` of `field` over the drives' rows (null
/// where nothing finite is left).
fn by_drop_rate(
    result: &Sweep,
    config: &SweepConfig,
    field: impl Fn(&crate::eval::Row) -> f64,
    combine: fn(&[f64]) -> f64,
) -> serde_json::Value {
    let curves: serde_json::Map<String, serde_json::Value> = config
        .scorers
        .iter()
        .map(|k| {
            let values: Vec<serde_json::Value> = config
                .drop_rates
                .iter()
                .map(|&rate| finite_or_null(combine(&result.per_drive(*k, rate, &field))))
                .collect();
            (k.name().to_string(), json!(values))
        })
        .collect();
    serde_json::Value::Object(curves)
}

/// A finite number as itself, anything else as JSON null.
fn finite_or_null(v: f64) -> serde_json::Value {
    if v.is_finite() {
        json!(v)
    } else {
        serde_json::Value::Null
    }
}

/// The mean of the finite values (NaN when there are none).
fn mean_of_finite(values: &[f64]) -> f64 {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    finite.iter().sum::<f64>() / finite.len() as f64
}

/// The largest value, infinite ones included (a broken filter's error); NaN when all are NaN.
fn max_not_nan(values: &[f64]) -> f64 {
    values
        .iter()
        .copied()
        .filter(|v| !v.is_nan())
        .fold(f64::NAN, f64::max)
}

/// eval.csv, eval.json and the sigma_max plot.
pub(crate) fn write_outputs(
    out: &Path,
    result: &Sweep,
    config: &SweepConfig,
    drives: &[Drive],
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let write = |name: &str, bytes: &[u8]| -> Result<()> {
        let path = out.join(name);
        std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))
    };
    let rows = result.rows.iter().map(|r| EvalRow {
        scorer: r.scorer.name().into(),
        drop_rate: r.drop_rate,
        bag: r.bag.clone(),
        sigma_max_m: r.sigma_max_m,
        rmse_m: r.rmse_m,
        failed: r.failed,
        wrong_association_rate: r.wrong_association_rate,
        missed_association_rate: r.missed_association_rate,
        max_error_m: r.max_error_m,
    });
    let csv = write_csv(EVAL_COLUMNS, rows);
    write("eval.csv", csv.as_bytes())?;
    let failure: serde_json::Map<String, serde_json::Value> = result
        .failure_drop_rate
        .iter()
        .map(|(k, r)| (k.name().to_string(), json!(r)))
        .collect();
    // sigma_max per scorer and drop rate: the largest over the drives.
    let curves = by_drop_rate(result, config, |r| r.sigma_max_m, max_not_nan);
    let rows: Vec<serde_json::Value> = result
        .rows
        .iter()
        .map(|r| {
            json!({
                "scorer": r.scorer.name(), "drop_rate": r.drop_rate, "bag": r.bag, "kept": r.kept,
                "sigma_max_m": finite_or_null(r.sigma_max_m), "rmse_m": finite_or_null(r.rmse_m),
                "max_error_m": finite_or_null(r.max_error_m), "failed": r.failed,
                "wrong_association_rate": finite_or_null(r.wrong_association_rate),
                "missed_association_rate": finite_or_null(r.missed_association_rate),
            })
        })
        .collect();
    let doc = json!({
        "drop_rates": config.drop_rates,
        "scorers": config.scorers.iter().map(|k| k.name()).collect::<Vec<_>>(),
        "seeds": config.seeds,
        "sigma_fail_m": config.sigma_fail_m,
        "error_fail_m": config.error_fail_m,
        "bags": drives.iter().map(|d| d.name.clone()).collect::<Vec<_>>(),
        "non_finite_odometry": drives.iter().map(|d| d.non_finite_odometry).collect::<Vec<_>>(),
        "failure_drop_rate": failure,
        "random_failure_rates": result.random_failure_rates,
        "sigma_max_m_by_drop_rate": curves,
        "association": config.association.name(),
        "non_finite_detections": drives.iter().map(|d| d.non_finite_detections).collect::<Vec<_>>(),
        "wrong_association_rate": by_drop_rate(result, config, |r| r.wrong_association_rate, mean_of_finite),
        "missed_association_rate": by_drop_rate(result, config, |r| r.missed_association_rate, mean_of_finite),
        "max_error_m": by_drop_rate(result, config, |r| r.max_error_m, max_not_nan),
        "rows": rows,
    });
    write(
        "eval.json",
        (serde_json::to_string_pretty(&doc)? + "\n").as_bytes(),
    )?;
    write("sigma_vs_drop_rate.png", &sigma_plot(result, config))?;
    if config.association == AssociationMode::Map {
        write(
            "association_vs_drop_rate.png",
            &association_plot(result, config),
        )?;
    }
    Ok(())
}

/// One curve per scorer of `value(scorer, drop rate)`, in the scorers' colours.
fn scorer_series(config: &SweepConfig, value: impl Fn(ScorerKind, f64) -> f64) -> Vec<Series> {
    config
        .scorers
        .iter()
        .map(|&k| Series {
            label: match k {
                ScorerKind::Score => "our score".to_string(),
                ScorerKind::Baseline => "baseline (distance observed)".to_string(),
                ScorerKind::Random => format!("random (mean of {})", config.seeds),
            },
            colour: match k {
                ScorerKind::Score => colour::GREEN,
                ScorerKind::Baseline => colour::BLUE,
                ScorerKind::Random => colour::ORANGE,
            },
            points: config
                .drop_rates
                .iter()
                .map(|&r| (r, value(k, r)))
                .collect(),
            dashed: false,
        })
        .collect()
}

/// sigma_max (the worst held-out drive) against drop rate, per scorer; clipped at three
/// times the failure level so that the curves stay readable after a failure.
pub(crate) fn sigma_plot(result: &Sweep, config: &SweepConfig) -> Vec<u8> {
    let clip = 3.0 * config.sigma_fail_m;
    let series = scorer_series(config, |k, r| {
        result.sigma_max(k, r).unwrap_or(f64::NAN).min(clip)
    });
    plot::line_chart(
        "Localisation covariance versus feature drop rate",
        "drop rate (fraction of the map dropped, lowest scores first)",
        &format!("sigma_max (m, worst held-out drive, clipped at {clip} m)"),
        &series,
        &[],
        &[(config.sigma_fail_m, colour::RED, "failure level".into())],
    )
}

/// The wrong-association rate (mean over the held-out drives) against drop rate, per
/// scorer: what the filter's own association against the pruned map got wrong.
pub(crate) fn association_plot(result: &Sweep, config: &SweepConfig) -> Vec<u8> {
    let series = scorer_series(config, |k, rate| {
        mean_of_finite(&result.per_drive(k, rate, |r| r.wrong_association_rate))
    });
    plot::line_chart(
        "Wrong data associations versus feature drop rate",
        "drop rate (fraction of the map dropped, lowest scores first)",
        "wrong-association rate (of the filter's associations, mean over the drives)",
        &series,
        &[],
        &[],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_are_capped() {
        let ok = sweep_config("0,0.5", "random", MAX_SEEDS, 1.0, 2.0);
        assert!(ok.is_ok());
        let e = sweep_config("0,0.5", "random", MAX_SEEDS + 1, 1.0, 2.0).unwrap_err();
        assert!(e.to_string().contains("--seeds must be at most"), "{e}");
    }

    #[test]
    fn the_stored_model_reads_back_typed_with_nan_as_null() {
        let summary: ModelSummary = serde_json::from_str(
            r#"{"session_count": 2, "predictor_names": ["spanned_angle"], "coefficients": [0.5],
                "intercept": null, "alpha": 0.5, "lambda": 0.1, "r_squared": 0.9,
                "threshold": 0.3, "selection": "auto", "labelled": 4, "warnings": []}"#,
        )
        .unwrap();
        assert!(summary.intercept.is_nan());
        let model = StoredModel {
            summary,
            scores: vec![(7, 0.25, true), (9, f64::NAN, false)],
            decisions: Vec::new(),
            selection: Default::default(),
        };
        let text = serde_json::to_string(&model).unwrap();
        assert!(
            text.contains(r#""scores":[[7,0.25,true],[9,null,false]]"#),
            "{text}"
        );
        let back: StoredModel = serde_json::from_str(&text).unwrap();
        assert_eq!(back.scores[0], (7, 0.25, true));
        assert!(back.scores[1].1.is_nan() && !back.scores[1].2);
        assert_eq!(back.summary.threshold, Some(0.3));
    }

    #[test]
    fn a_training_bag_is_warned_about() {
        let drive = |name: &str| Drive::new(name.into(), [0.0; 3], Vec::new());
        let sources = vec!["week_01".to_string(), "week_02".to_string()];
        let w = training_bag_warnings(&[drive("week_02"), drive("week_25")], &sources);
        assert_eq!(w.len(), 1);
        assert!(
            w[0].contains("week_02") && w[0].contains("trained on"),
            "{w:?}"
        );
    }

    #[test]
    fn the_association_mode_follows_the_bags_unless_given() {
        // Expected: all drives with detections -> map; none -> localiser; a mix -> an error
        // naming the drives without them, unless --association is given; map asked of
        // drives without detections -> an error naming them and the topic.
        let with = |name: &str| {
            let scan = Event::Detections {
                t: 0.0,
                detections: Vec::new(),
                sources: None,
            };
            Drive::new(name.into(), [0.0; 3], vec![scan])
        };
        let without = |name: &str| Drive::new(name.into(), [0.0; 3], Vec::new());
        let mode = |asked, drives: &[Drive]| association_mode(asked, drives, DETECTIONS_TOPIC);
        assert_eq!(
            mode(None, &[with("a"), with("b")]).unwrap(),
            AssociationMode::Map
        );
        assert_eq!(
            mode(None, &[without("a")]).unwrap(),
            AssociationMode::Localiser
        );
        let mixed = [with("a"), without("b")];
        let err = mode(None, &mixed).unwrap_err().to_string();
        assert!(
            err.contains("only some bags")
                && err.contains("not: b")
                && err.contains("--association"),
            "{err}"
        );
        assert_eq!(
            mode(Some(AssociationArg::Localiser), &mixed).unwrap(),
            AssociationMode::Localiser
        );
        let err = mode(Some(AssociationArg::Map), &mixed)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(DETECTIONS_TOPIC) && err.ends_with(": b"),
            "{err}"
        );
    }
}
