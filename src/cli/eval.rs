//! `map_scorer eval`: how far the map in a state directory can be pruned before an EKF
//! localising the held-out drives breaks, for our score, the baseline and random orders.

use crate::eval::ekf::EkfParams;
use crate::eval::sweep;
use crate::eval_io::drives::{load_drives, EvalTopics};
use crate::eval_io::outputs::write_outputs;
use crate::eval_io::state::{load_eval_map, session_sources, training_bag_warnings};
use crate::eval_io::{association_mode, sweep_config, AssociationArg};
use crate::params::{InputParams, Params, PoseType};
use crate::topics::{
    DETECTIONS as DETECTIONS_TOPIC, GROUND_TRUTH_DETECTIONS as DETECTIONS_TRUTH_TOPIC,
    GROUND_TRUTH_POSE as TRUTH_TOPIC, ODOM as ODOM_TOPIC,
};
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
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

/// The parameter file's topics with the command line's over them.
fn topics_from_args(input: &InputParams, args: &Args) -> Result<EvalTopics> {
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
    let topics = topics_from_args(&params.input, &args)?.with_sensors(&params.core.sensors);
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
