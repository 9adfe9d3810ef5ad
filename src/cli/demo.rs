//! `map_scorer demo`: the whole method in one command, on data the tool makes itself.
//! Simulate the campus (default seed), replay the training weeks into a state, fit and
//! prune at the auto threshold, evaluate on the held-out weeks, and write report.md,
//! summary.json and the paper's figures as PNG.
//!
//! Every stage calls the same library code as its own command (simulate, replay, eval), so
//! the demo shows what those commands do, not a special path; what it measures against the
//! ground truth and what it writes about it is library code too ([`crate::demo`]), so this
//! file only chains the stages and writes the files.

use super::simulate::{describe, week_dir, write_simulation, SensorKind};
use crate::core::LandmarkPredictors;
use crate::demo::growth::GrowthTruth;
use crate::demo::history::{removed_history, History, Proposal};
use crate::demo::markdown::Report;
use crate::demo::report::{checks, AllRound, FailureRates, Summary, SummaryModel, TrivialRule};
use crate::demo::truth::{split, trivial_rule, Truth};
use crate::demo::{map_figures, MapFigures};
use crate::eval::{sweep, EvalMap, ScorerKind, Sweep, SweepConfig};
use crate::eval_io::drives::{load_drives, EvalTopics};
use crate::eval_io::outputs::{association_plot, sigma_plot, write_outputs};
use crate::eval_io::state::load_eval_map;
use crate::eval_io::{association_mode, sweep_config};
use crate::model::{fit, FitMode, ModelFit, Table};
use crate::params::Params;
use crate::pipeline::ScoredTable;
use crate::plot::{self, colour, Panel, Series};
use crate::replay::{replay, ReplayOptions};
use crate::selection::density::rule_threshold;
use crate::sim::{SimConfig, Simulation, DEFAULT_HELDOUT, DEFAULT_SEED, DEFAULT_WEEKS};
use crate::store::StateStore;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output directory: new, empty, or one an earlier demo wrote (it holds the marker file
    /// .map_scorer_demo); its sim/, state/, replay/ and eval/ are replaced.
    #[arg(long, default_value = "demo_out")]
    out: PathBuf,
    /// Seed of the simulated campus.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    seed: u64,
    /// Drive the loop in the other direction in odd weeks (as `simulate --both-directions`).
    #[arg(long)]
    both_directions: bool,
    /// The vehicle's sensor (as `simulate --sensor`). With the camera the replay describes
    /// it (`sensors: [camera]`, 90 degrees, 25 m, its mount from /tf_static), and the report
    /// sets beside the result what the 360-degree assumption makes of the same bags.
    #[arg(long, value_enum, default_value_t = SensorKind::Lidar)]
    sensor: SensorKind,
}

/// The marker file of a demo's output directory: only a directory holding it (or a new or
/// empty one) has its subfolders replaced.
pub const MARKER: &str = ".map_scorer_demo";

/// Makes `out` ready for the demo: refuses a directory that is neither new, nor empty, nor
/// marked as an earlier demo's; marks it; removes the subfolders the demo writes.
pub fn prepare_out(out: &Path, subfolders: &[&Path]) -> Result<()> {
    if out.exists() && !out.is_dir() {
        bail!("--out {}: not a directory", out.display());
    }
    let empty = !out.exists()
        || std::fs::read_dir(out)
            .with_context(|| format!("reading {}", out.display()))?
            .next()
            .is_none();
    let marker = out.join(MARKER);
    if !empty && !marker.is_file() {
        bail!(
            "--out {}: the directory is not empty and no earlier demo wrote it (no {MARKER} in it); \
             the demo replaces the sim/, state/, replay/ and eval/ of its output directory, so give it \
             a new or empty directory, or one an earlier demo wrote",
            out.display()
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    std::fs::write(
        &marker,
        "written by `map_scorer demo`: a later demo into this directory replaces its sim/, state/, replay/ and eval/\n",
    )
    .with_context(|| format!("writing {}", marker.display()))?;
    for d in subfolders {
        remove_if_present(d)?;
    }
    Ok(())
}

fn stage(started: &Instant, step: usize, text: &str) {
    eprintln!(
        "[{step}/6 {:6.1} s] {text}",
        started.elapsed().as_secs_f64()
    );
}

fn replay_progress(done: u64, expected: Option<u64>, _elapsed: f64) {
    if let Some(total) = expected.filter(|t| *t > 0) {
        eprint!(
            "\r    {:5.1}% of {total} messages   ",
            100.0 * done as f64 / total as f64
        );
    }
}

fn remove_if_present(dir: &Path) -> Result<()> {
    if dir.exists() {
        std::fs::remove_dir_all(dir).with_context(|| format!("replacing {}", dir.display()))?;
    }
    Ok(())
}

/// The directories the demo writes under `--out`.
struct Dirs {
    sim: PathBuf,
    state: PathBuf,
    replay: PathBuf,
    eval: PathBuf,
    /// The state and outputs of the replay under the 360-degree assumption (camera only).
    all_round: PathBuf,
}

pub fn run(args: Args) -> Result<ExitCode> {
    let started = Instant::now();
    let out = &args.out;
    let dirs = Dirs {
        sim: out.join("sim"),
        state: out.join("state"),
        replay: out.join("replay"),
        eval: out.join("eval"),
        all_round: out.join("all_round"),
    };
    prepare_out(
        out,
        &[
            &dirs.sim,
            &dirs.state,
            &dirs.replay,
            &dirs.eval,
            &dirs.all_round,
        ],
    )?;
    let sim = simulate(
        &started,
        args.seed,
        args.both_directions,
        args.sensor,
        &dirs.sim,
    )?;
    let params = demo_params(args.sensor, &sim);
    replay_training(
        &started,
        (&sim, &dirs.sim),
        &dirs.state,
        &dirs.replay,
        &params,
    )?;
    let all_round = replay_all_round(&started, &sim, &dirs, &params)?;

    // 3. The model and the auto selection, as the state holds them.
    stage(
        &started,
        3,
        "fitting the score model and pruning at the auto threshold",
    );
    let (map, scored) = load_eval_map(&dirs.state, &params)?;
    // The coefficient trace needs the CV path, which the scored table does not keep: this fit
    // (the same table, parameters and folds as the pipeline's) gives it back.
    let table = Table::from_core(&scored.rows, &params.model.predictors);
    let model = fit(
        &table,
        &params.model,
        &FitMode::CrossValidate {
            fold_ids: None,
            reports: true,
        },
    )?;
    let truth = Truth::from_simulation(&sim);

    // 4. Week by week: how the removed landmarks' labels and scores evolve.
    stage(&started, 4, "scoring the removed landmarks week by week");
    let history = week_by_week(&dirs.state, &params, &truth)?;

    // 5. Evaluate on the held-out weeks.
    let proposals = history.proposed.last().map_or(&[][..], Vec::as_slice);
    let evaluation = evaluate(
        &started,
        &sim,
        &dirs,
        &params,
        (&map, &scored.kept),
        proposals,
    )?;

    // 6. Figures, summary.json, report.md.
    stage(
        &started,
        6,
        &format!("writing the report and figures into {}", out.display()),
    );
    let figures = figures(
        &sim,
        &scored,
        &model,
        &params,
        &evaluation.result,
        &evaluation.config,
    );
    for (name, png) in &figures {
        let path = out.join(name);
        std::fs::write(&path, png).with_context(|| format!("writing {}", path.display()))?;
    }
    let mut summary = summarise(
        &sim,
        &scored,
        &truth,
        &evaluation,
        &history,
        started.elapsed().as_secs_f64(),
    );
    summary.sensor = match args.sensor {
        SensorKind::Lidar => "lidar",
        SensorKind::Camera => "camera",
    };
    summary.all_round = all_round;
    write_summary_and_report(out, &sim, &scored, &summary, &history)?;
    finish(out, &summary);
    Ok(ExitCode::SUCCESS)
}

/// With the camera: the same training bags replayed as if it saw all round (no sensors
/// configured), and what that selection makes of the world; None with the lidar.
fn replay_all_round(
    started: &Instant,
    sim: &Simulation,
    dirs: &Dirs,
    params: &Params,
) -> Result<Option<AllRound>> {
    if params.core.sensors.is_empty() {
        return Ok(None);
    }
    let plain = Params::default();
    let (state, out) = (dirs.all_round.join("state"), dirs.all_round.join("replay"));
    replay_training(started, (sim, &dirs.sim), &state, &out, &plain)?;
    let (_, scored) = load_eval_map(&state, &plain)?;
    let truth = Truth::from_simulation(sim);
    Ok(Some(AllRound::of(
        &split(&scored.rows, &scored.kept, &truth),
        &scored,
        &truth,
    )))
}

/// The parameters of the demo's replay: the defaults, and with the camera its description
/// (the mount left to /tf_static, as on a vehicle with robot_state_publisher).
fn demo_params(sensor: SensorKind, sim: &Simulation) -> Params {
    let mut params = Params::default();
    if sensor == SensorKind::Camera {
        let d = &sim.config.drive;
        params.core.sensors = vec![crate::core::SensorModel {
            frame_id: d.sensor.frame.clone(),
            range_m: d.range_max,
            min_range_m: d.range_min,
            fov_deg: d.sensor.fov_deg,
            mount: None,
            ..crate::core::SensorModel::named("camera")
        }];
        // A forward camera passes a landmark once a drive, and a car parked in front of it
        // hides it for the whole pass: its scans are not independent evidence. At 0.2 (a
        // session weighs at most ~5 scans) no static was judged vanished on 5 of the seeds
        // 1-5 and 7 with both directions (1 on seed 5), against 3-8 a seed with 0; the
        // median removal delay went from 1 session to 2 (docs/selection-and-persistence.md).
        params.model.scan_correlation = CAMERA_SCAN_CORRELATION;
    }
    params
}

/// `scan_correlation` of the demo's camera (see `demo_params`).
const CAMERA_SCAN_CORRELATION: f64 = 0.2;

/// Stage 1: simulates the campus into `dir`.
fn simulate(
    started: &Instant,
    seed: u64,
    both_directions: bool,
    sensor: SensorKind,
    dir: &Path,
) -> Result<Simulation> {
    let mut config = SimConfig::new(seed, DEFAULT_WEEKS, DEFAULT_HELDOUT)?;
    config.drive.both_directions = both_directions;
    config.drive = sensor.apply(config.drive);
    stage(
        started,
        1,
        &format!(
            "simulating {} weekly drives of the campus (seed {})",
            config.weeks, config.seed
        ),
    );
    let sim = Simulation::new(config);
    let written = write_simulation(&sim, dir, |_| eprint!("."))?;
    eprintln!();
    eprintln!("    {}", describe(&sim, dir, &written));
    Ok(sim)
}

/// Stage 2: replays the training weeks of `sim` (its bags in the directory given with it)
/// into the state `state`, outputs into `out`.
fn replay_training(
    started: &Instant,
    sim: (&Simulation, &Path),
    state: &Path,
    out: &Path,
    params: &Params,
) -> Result<()> {
    let (sim, sim_dir) = sim;
    let training: Vec<PathBuf> = sim
        .config
        .training_weeks()
        .map(|w| week_dir(sim_dir, w))
        .collect();
    stage(
        started,
        2,
        &format!(
            "replaying the {} training weeks into {}",
            training.len(),
            state.display()
        ),
    );
    let report = replay(
        &training,
        &ReplayOptions {
            progress: Some(replay_progress),
            ..ReplayOptions::new(params.clone(), state.to_path_buf(), out.to_path_buf())
        },
    )?;
    eprintln!(
        "\r    {} sessions, {} messages, {} matches; streaming {:.1} s, session ends (refits) {:.1} s",
        report.completed, report.messages.read, report.matches, report.streaming_s, report.session_end_s
    );
    Ok(())
}

/// Stage 4: the removed landmarks' history, from the state's sessions restored with the
/// parameters the state recorded.
fn week_by_week(state: &Path, params: &Params, truth: &Truth) -> Result<History> {
    let (store, _) = StateStore::open_read_only(state)
        .with_context(|| format!("opening state directory {}", state.display()))?;
    let landmarks = store.landmarks()?.unwrap_or_default();
    let sessions = store.sessions()?;
    Ok(removed_history(
        &params.core,
        store.recorded_parameters(),
        &params.model,
        &landmarks,
        &sessions,
        truth,
    )?)
}

/// What stage 5 measured on the held-out weeks.
struct Evaluation {
    config: SweepConfig,
    result: Sweep,
    /// (sigma_max, largest position error) of the worst drive with the full map.
    full: MapFigures,
    /// ... with the map kept at the auto threshold.
    auto: MapFigures,
    /// ... with the auto map and the last training week's proposals added to it.
    added: MapFigures,
}

/// Stage 5: the drop-rate sweep on the held-out weeks (eval.csv and friends into the eval
/// directory) and the worst drive with the full map, the auto map, and the auto map with
/// `proposals` added.
fn evaluate(
    started: &Instant,
    sim: &Simulation,
    dirs: &Dirs,
    params: &Params,
    (map, kept): (&EvalMap, &[bool]),
    proposals: &[Proposal],
) -> Result<Evaluation> {
    let heldout: Vec<PathBuf> = sim
        .config
        .heldout_weeks()
        .map(|w| week_dir(&dirs.sim, w))
        .collect();
    let mut config = sweep_config("0:0.95:0.05", "score,baseline,random", 10, 1.0, 2.0)?;
    stage(
        started,
        5,
        &format!(
            "localising the {} held-out weeks with an EKF: {} drop rates x (score, baseline, {} random orders)",
            heldout.len(),
            config.drop_rates.len(),
            config.seeds
        ),
    );
    let topics = EvalTopics::of(&params.input).with_sensors(&params.core.sensors);
    let drives = load_drives(&heldout, map, &topics)?;
    // The simulated bags carry raw detections: the filter associates them itself.
    config.association = association_mode(None, &drives, &topics.detections_topic)?;
    let result = sweep(map, &drives, &config);
    write_outputs(&dirs.eval, &result, &config, &drives)?;
    let full = map_figures(
        &drives,
        map,
        &vec![true; map.ids.len()],
        &config.ekf,
        config.association,
    );
    let auto = map_figures(&drives, map, kept, &config.ekf, config.association);
    // The proposals go after the landmarks, so the drives' indices into the map still hold;
    // no drive's truth names them (the prior map lacks them), which the figures here do not
    // read.
    let (grown, grown_kept) = crate::demo::with_proposals(map, kept, proposals);
    let added = map_figures(
        &drives,
        &grown,
        &grown_kept,
        &config.ekf,
        config.association,
    );
    Ok(Evaluation {
        config,
        result,
        full,
        auto,
        added,
    })
}

/// summary.json's figures, with the demo's checks on them.
fn summarise(
    sim: &Simulation,
    scored: &ScoredTable,
    truth: &Truth,
    evaluation: &Evaluation,
    history: &History,
    elapsed_s: f64,
) -> Summary {
    let auto = split(&scored.rows, &scored.kept, truth);
    let trivial = split(&scored.rows, &trivial_rule(&scored.rows), truth);
    let failure = |k| evaluation.result.failure(k).unwrap_or(f64::NAN);
    let growth = GrowthTruth::new(sim).figures(history);
    let mut summary = Summary {
        added_precision: growth.added_precision,
        added_recall: growth.added_recall,
        all_round: None,
        association: evaluation.config.association.name(),
        candidates_proposed: growth.proposed,
        checks: Vec::new(),
        construction_week: sim.config.world.construction_week,
        decisions: crate::selection::decision::counts(&scored.decisions),
        discard_precision: auto.discard_precision,
        discard_recall: auto.discard_recall,
        duplicates_proposed: growth.duplicates_proposed,
        elapsed_s,
        failure_drop_rate: FailureRates {
            baseline: failure(ScorerKind::Baseline),
            random: failure(ScorerKind::Random),
            score: failure(ScorerKind::Score),
        },
        heldout: sim.config.heldout,
        kept: scored.kept.iter().filter(|k| **k).count(),
        landmarks: scored.rows.len(),
        max_error_added_m: evaluation.added.max_error_m,
        max_error_auto_m: evaluation.auto.max_error_m,
        max_error_full_m: evaluation.full.max_error_m,
        model: SummaryModel::of(&scored.summary),
        proposal_delay_sessions: growth.proposal_delay_sessions,
        random_failure_rates: evaluation.result.random_failure_rates.clone(),
        removal_delay_sessions: history
            .removal_delays()
            .into_iter()
            .map(|(id, delay)| (id.to_string(), delay))
            .collect(),
        removed_recall: auto.removed_recall,
        seed: sim.config.seed,
        selection: scored.selection.clone(),
        sensor: "lidar",
        rmse_auto_m: evaluation.auto.rmse_m,
        rmse_full_m: evaluation.full.rmse_m,
        sigma_max_added_m: evaluation.added.sigma_max_m,
        sigma_max_auto_m: evaluation.auto.sigma_max_m,
        sigma_max_full_m: evaluation.full.sigma_max_m,
        statics_discarded: auto.statics_discarded,
        threshold: scored.summary.threshold,
        transients_proposed: growth.transients_proposed,
        trivial_rule: TrivialRule::of(&trivial),
        truth: truth.counts(),
        vanished: scored.selection.vanished,
        weeks: sim.config.weeks,
        wrong_association_rate_auto: evaluation.auto.wrong_association_rate,
        wrong_association_rate_full: evaluation.full.wrong_association_rate,
    };
    summary.checks = checks(&summary);
    summary
}

fn write_summary_and_report(
    out: &Path,
    sim: &Simulation,
    scored: &ScoredTable,
    summary: &Summary,
    history: &History,
) -> Result<()> {
    let path = out.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(summary)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    let report = Report {
        summary,
        route_length_m: sim.world.route.length(),
        training_weeks: sim.config.training_weeks(),
        heldout_weeks: sim.config.heldout_weeks(),
        selection: &scored.summary.selection,
        history,
    };
    let path = out.join("report.md");
    std::fs::write(&path, report.markdown()).with_context(|| format!("writing {}", path.display()))
}

/// The closing lines: the figures, a warning per missed check, where the report is.
fn finish(out: &Path, s: &Summary) {
    let f = &s.failure_drop_rate;
    eprintln!(
        "done in {:.1} s: kept {} of {} landmarks; discard precision {:.3}, recall {:.3}, removed recall {:.3}; \
         sigma_max full {:.3} m, auto {:.3} m; failure drop rate score {:.2}, baseline {:.2}, random {:.2}",
        s.elapsed_s, s.kept, s.landmarks, s.discard_precision, s.discard_recall, s.removed_recall,
        s.sigma_max_full_m, s.sigma_max_auto_m, f.score, f.baseline, f.random
    );
    for c in s.checks.iter().filter(|c| !c.ok) {
        eprintln!("map_scorer: warning: the demo misses: {}", c.name);
    }
    println!("report: {}", out.join("report.md").display());
}

fn figures(
    sim: &Simulation,
    scored: &ScoredTable,
    model: &ModelFit,
    params: &Params,
    result: &Sweep,
    sweep_cfg: &SweepConfig,
) -> Vec<(&'static str, Vec<u8>)> {
    let mut out = Vec::new();
    // The final map: kept green, discarded red.
    let points: Vec<([f64; 2], plot::Rgb)> = scored
        .rows
        .iter()
        .zip(&scored.kept)
        .map(|(r, k)| {
            (
                [r.position[0], r.position[1]],
                if *k { colour::GREEN } else { colour::RED },
            )
        })
        .collect();
    out.push((
        "map.png",
        plot::map_plot(
            "Final map: kept landmarks green, discarded red",
            sim.world.route.polyline(),
            &points,
            &[("kept", colour::GREEN), ("discarded", colour::RED)],
        ),
    ));
    // Predictor histograms.
    let panels = predictor_panels(&scored.rows);
    out.push((
        "predictors.png",
        plot::histogram_grid("Predictor variables", &panels, 4),
    ));
    // Coefficient trace of the chosen alpha.
    if let Some(png) = coefficient_trace(model) {
        out.push(("coefficients.png", png));
    }
    // Predicted scores with their density and the threshold.
    let finite: Vec<f64> = scored
        .scores
        .iter()
        .copied()
        .filter(|s| s.is_finite())
        .collect();
    let rule = rule_threshold(&finite, &params.model.rule());
    let mut vlines = Vec::new();
    if let Some(t) = rule.threshold {
        vlines.push((t, colour::RED, "threshold".to_string()));
    }
    out.push((
        "scores.png",
        plot::histogram_with_density(
            "Predicted scores, kernel density and threshold",
            "predicted score",
            &scored.scores,
            rule.density
                .as_ref()
                .map(|d| (d.x.as_slice(), d.y.as_slice())),
            &vlines,
        ),
    ));
    out.push(("sigma_vs_drop_rate.png", sigma_plot(result, sweep_cfg)));
    out.push((
        "association_vs_drop_rate.png",
        association_plot(result, sweep_cfg),
    ));
    out
}

/// One histogram panel per predictor, and the label's.
fn predictor_panels(rows: &[LandmarkPredictors]) -> Vec<Panel> {
    let column = |f: &dyn Fn(&LandmarkPredictors) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    vec![
        Panel {
            title: "detections n_F".into(),
            values: column(&|r| r.detections as f64),
        },
        Panel {
            title: "spanned angle (deg)".into(),
            values: column(&|r| r.spanned_angle_deg),
        },
        Panel {
            title: "track length Ml (m)".into(),
            values: column(&|r| r.track_length_m),
        },
        Panel {
            title: "detection area Ma (m^2)".into(),
            values: column(&|r| r.detection_area_m2),
        },
        Panel {
            title: "possible spanned angle (deg)".into(),
            values: column(&|r| r.possible_spanned_angle_deg),
        },
        Panel {
            title: "concentration ratio Cr".into(),
            values: column(&|r| r.concentration_ratio),
        },
        Panel {
            title: "Cr x n_F".into(),
            values: column(&|r| r.cr_x_detections),
        },
        Panel {
            title: "label (empirical probability)".into(),
            values: column(&|r| r.empirical_probability),
        },
    ]
}

/// The coefficient trace of the chosen alpha along its lambda path, lambda_1se and
/// lambda_min marked (None when the fit fell back to no model).
fn coefficient_trace(model: &ModelFit) -> Option<Vec<u8>> {
    let chosen = model.model.as_ref()?;
    let curve = chosen.cv.iter().find(|c| c.alpha == chosen.fit.alpha)?;
    let series: Vec<Series> = model
        .predictors
        .iter()
        .enumerate()
        .map(|(j, p)| Series {
            label: p.name().to_string(),
            colour: colour::SERIES[j % colour::SERIES.len()],
            points: curve
                .lambda
                .iter()
                .zip(&curve.path)
                .map(|(l, b)| (l.log10(), b[j]))
                .collect(),
            dashed: false,
        })
        .collect();
    Some(plot::line_chart(
        &format!("Elastic-net coefficient trace (alpha {})", chosen.fit.alpha),
        "log10(lambda)",
        "coefficient (standardised predictors)",
        &series,
        &[
            (chosen.fit.lambda.log10(), colour::BLUE, "lambda_1se".into()),
            (chosen.lambda_min.log10(), colour::GREY, "lambda_min".into()),
        ],
        &[],
    ))
}
