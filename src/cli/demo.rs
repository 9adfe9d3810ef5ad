//! `map_scorer demo`: the whole method in one command, on data the tool makes itself.
//! Simulate the campus (default seed), replay the training weeks into a state, fit and
//! prune at the auto threshold, evaluate on the held-out weeks, and write report.md,
//! summary.json and the paper's figures as PNG.
//!
//! Every stage calls the same library code as its own command (simulate, replay, eval), so
//! the demo shows what those commands do, not a special path.

use super::eval::{load_drives, load_eval_map, sigma_plot, sweep_config, write_outputs};
use super::simulate::{describe, week_dir, write_simulation};
use crate::core::{Core, LandmarkPredictors};
use crate::eval::{localise, sweep, ScorerKind};
use crate::model::density::density_threshold;
use crate::model::{fit, FitMode, ModelFit, Table};
use crate::params::Params;
use crate::pipeline::{score, Snapshot};
use crate::plot::{self, colour, Panel, Series};
use crate::replay::{replay, ReplayOptions, TimeSource};
use crate::sim::{Kind, SimConfig, Simulation, DEFAULT_HELDOUT, DEFAULT_SEED, DEFAULT_WEEKS};
use crate::store::StateStore;
use anyhow::{bail, Context, Result};
use serde_json::json;
use std::collections::HashMap;
use std::fmt::Write as _;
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
}

/// What the demo measured (summary.json's figures).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DemoSummary {
    /// Of the discarded, the fraction truly transient or removed.
    pub discard_precision: f64,
    /// Of the truly transient, the fraction discarded.
    pub discard_recall: f64,
    /// Of the removed, the fraction discarded.
    pub removed_recall: f64,
    /// sigma_max on the held-out weeks with the full map (worst drive), metres.
    pub sigma_max_full_m: f64,
    /// ... with the map kept at the auto threshold.
    pub sigma_max_auto_m: f64,
    /// Landmarks kept at the auto threshold.
    pub kept: usize,
    /// Landmarks in the map.
    pub landmarks: usize,
    /// Static landmarks discarded at the auto threshold.
    pub statics_discarded: usize,
}

/// How a kept/discarded split compares with the ground truth.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Split {
    /// Landmarks discarded.
    pub discarded: usize,
    /// Of the discarded, the fraction truly transient or removed.
    pub discard_precision: f64,
    /// Of the truly transient, the fraction discarded.
    pub discard_recall: f64,
    /// Of the removed, the fraction discarded.
    pub removed_recall: f64,
    /// Static landmarks discarded.
    pub statics_discarded: usize,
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

/// Ground truth of a landmark id.
fn truth_of(sim: &Simulation) -> HashMap<u64, (Kind, Option<u32>)> {
    sim.map
        .iter()
        .map(|m| (m.id, (m.kind, m.removed_week)))
        .collect()
}

pub fn run(args: Args) -> Result<ExitCode> {
    let started = Instant::now();
    let out = &args.out;
    let (sim_dir, state_dir, replay_dir, eval_dir) = (
        out.join("sim"),
        out.join("state"),
        out.join("replay"),
        out.join("eval"),
    );
    prepare_out(out, &[&sim_dir, &state_dir, &replay_dir, &eval_dir])?;

    // 1. Simulate.
    let config = SimConfig::new(args.seed, DEFAULT_WEEKS, DEFAULT_HELDOUT)?;
    stage(
        &started,
        1,
        &format!(
            "simulating {} weekly drives of the campus (seed {})",
            config.weeks, config.seed
        ),
    );
    let sim = Simulation::new(config);
    let written = write_simulation(&sim, &sim_dir, |_| eprint!("."))?;
    eprintln!();
    eprintln!("    {}", describe(&sim, &sim_dir, &written));

    // 2. Replay the training weeks.
    let params = Params::default();
    let training: Vec<PathBuf> = sim
        .config
        .training_weeks()
        .map(|w| week_dir(&sim_dir, w))
        .collect();
    stage(
        &started,
        2,
        &format!(
            "replaying the {} training weeks into {}",
            training.len(),
            state_dir.display()
        ),
    );
    let report = replay(
        &training,
        &ReplayOptions {
            params: params.clone(),
            state_dir: state_dir.clone(),
            out_dir: replay_dir.clone(),
            time: TimeSource::Header,
            progress: Some(replay_progress),
        },
    )?;
    eprintln!(
        "\r    {} sessions, {} messages, {} matches; streaming {:.1} s, session ends (refits) {:.1} s",
        report.completed, report.messages.read, report.matches, report.streaming_s, report.session_end_s
    );

    // 3. The model and the auto selection, as the state holds them.
    stage(
        &started,
        3,
        "fitting the score model and pruning at the auto threshold",
    );
    let (map, snapshot) = load_eval_map(&state_dir, &params)?;
    let table = Table::from_core(&snapshot.rows, &params.model.predictors);
    let model = fit(
        &table,
        &params.model,
        &FitMode::CrossValidate {
            fold_ids: None,
            reports: true,
        },
    )?;
    let truth = truth_of(&sim);
    let summary_core = measure(&snapshot, &truth);
    // The trivial rule the transient checks are measured against: discard every landmark
    // not detected in any training week.
    let trivial_kept: Vec<bool> = snapshot.rows.iter().map(|r| r.detections > 0).collect();
    let trivial = split(&snapshot.rows, &trivial_kept, &truth);

    // 4. Week by week: how the removed landmarks' labels and scores evolve.
    stage(&started, 4, "scoring the removed landmarks week by week");
    let history = removed_history(&state_dir, &params, &truth)?;

    // 5. Evaluate on the held-out weeks.
    let heldout: Vec<PathBuf> = sim
        .config
        .heldout_weeks()
        .map(|w| week_dir(&sim_dir, w))
        .collect();
    let sweep_cfg = sweep_config("0:0.95:0.05", "score,baseline,random", 10, 1.0, 2.0)?;
    stage(
        &started,
        5,
        &format!(
            "localising the {} held-out weeks with an EKF: {} drop rates x (score, baseline, {} random orders)",
            heldout.len(),
            sweep_cfg.drop_rates.len(),
            sweep_cfg.seeds
        ),
    );
    let drives = load_drives(&heldout, &map, &params.input)?;
    let result = sweep(&map, &drives, &sweep_cfg);
    write_outputs(&eval_dir, &result, &sweep_cfg, &drives)?;
    let worst = |kept: &[bool]| {
        drives
            .iter()
            .map(|d| localise(d, &map.positions, kept, &sweep_cfg.ekf))
            .fold((0.0f64, 0.0f64), |(s, e), m| {
                (s.max(m.sigma_max_m), e.max(m.max_error_m))
            })
    };
    let (sigma_full, error_full) = worst(&vec![true; map.ids.len()]);
    let (sigma_auto, error_auto) = worst(&snapshot.kept);
    let summary = DemoSummary {
        sigma_max_full_m: sigma_full,
        sigma_max_auto_m: sigma_auto,
        ..summary_core
    };

    // 6. Figures, summary.json, report.md.
    stage(
        &started,
        6,
        &format!("writing the report and figures into {}", out.display()),
    );
    let figures = figures(&sim, &snapshot, &model, &params, &result, &sweep_cfg);
    for (name, png) in &figures {
        let path = out.join(name);
        std::fs::write(&path, png).with_context(|| format!("writing {}", path.display()))?;
    }
    let failure = |k| result.failure(k).unwrap_or(f64::NAN);
    let (f_score, f_base, f_random) = (
        failure(ScorerKind::Score),
        failure(ScorerKind::Baseline),
        failure(ScorerKind::Random),
    );
    let elapsed = started.elapsed().as_secs_f64();
    let checks = [
        ("discard_precision >= 0.9", summary.discard_precision >= 0.9),
        ("discard_recall >= 0.9", summary.discard_recall >= 0.9),
        (
            "sigma_max_auto within 10% of sigma_max_full",
            (summary.sigma_max_auto_m - summary.sigma_max_full_m).abs()
                <= 0.1 * summary.sigma_max_full_m,
        ),
        ("failure drop rate: score > baseline", f_score > f_base),
        ("failure drop rate: baseline > random", f_base > f_random),
        ("elapsed_s < 120", elapsed < 120.0),
    ];
    let counts = |k: Kind| sim.map.iter().filter(|m| m.kind == k).count();
    let json = json!({
        "discard_precision": summary.discard_precision,
        "discard_recall": summary.discard_recall,
        "removed_recall": summary.removed_recall,
        "sigma_max_full_m": summary.sigma_max_full_m,
        "sigma_max_auto_m": summary.sigma_max_auto_m,
        "max_error_full_m": error_full,
        "max_error_auto_m": error_auto,
        "failure_drop_rate": {"score": f_score, "baseline": f_base, "random": f_random},
        "random_failure_rates": result.random_failure_rates,
        "kept": summary.kept,
        "landmarks": summary.landmarks,
        "statics_discarded": summary.statics_discarded,
        "trivial_rule": {
            "rule": "discard every landmark with no detection in the training weeks",
            "discarded": trivial.discarded,
            "discard_precision": trivial.discard_precision,
            "discard_recall": trivial.discard_recall,
            "removed_recall": trivial.removed_recall,
            "statics_discarded": trivial.statics_discarded,
        },
        "truth": {"static": counts(Kind::Static), "transient": counts(Kind::Transient), "removed": counts(Kind::Removed)},
        "threshold": snapshot.summary.threshold,
        "model": {
            "predictors": snapshot.summary.predictor_names,
            "coefficients": snapshot.summary.coefficients,
            "intercept": snapshot.summary.intercept,
            "alpha": snapshot.summary.alpha,
            "lambda": snapshot.summary.lambda,
            "r_squared": snapshot.summary.r_squared,
        },
        "seed": sim.config.seed,
        "weeks": sim.config.weeks,
        "heldout": sim.config.heldout,
        "construction_week": sim.config.world.construction_week,
        "checks": checks.iter().map(|(n, ok)| (n.to_string(), json!(ok))).collect::<serde_json::Map<_, _>>(),
        "elapsed_s": elapsed,
    });
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(&json)? + "\n",
    )
    .with_context(|| format!("writing {}", out.join("summary.json").display()))?;
    let text = report_md(
        &sim,
        &snapshot,
        &summary,
        (f_score, f_base, f_random),
        &checks,
        &history,
        &result,
        elapsed,
        (error_full, error_auto),
        &trivial,
    );
    std::fs::write(out.join("report.md"), text)
        .with_context(|| format!("writing {}", out.join("report.md").display()))?;
    eprintln!(
        "done in {elapsed:.1} s: kept {} of {} landmarks; discard precision {:.3}, recall {:.3}, removed recall {:.3}; \
         sigma_max full {:.3} m, auto {:.3} m; failure drop rate score {:.2}, baseline {:.2}, random {:.2}",
        summary.kept, summary.landmarks, summary.discard_precision, summary.discard_recall, summary.removed_recall,
        summary.sigma_max_full_m, summary.sigma_max_auto_m, f_score, f_base, f_random
    );
    for (name, ok) in &checks {
        if !ok {
            eprintln!("map_scorer: warning: the demo misses: {name}");
        }
    }
    println!("report: {}", out.join("report.md").display());
    Ok(ExitCode::SUCCESS)
}

/// Precision and recall of the auto selection against the ground truth.
fn measure(snapshot: &Snapshot, truth: &HashMap<u64, (Kind, Option<u32>)>) -> DemoSummary {
    let s = split(&snapshot.rows, &snapshot.kept, truth);
    DemoSummary {
        discard_precision: s.discard_precision,
        discard_recall: s.discard_recall,
        removed_recall: s.removed_recall,
        sigma_max_full_m: f64::NAN,
        sigma_max_auto_m: f64::NAN,
        kept: snapshot.kept.iter().filter(|k| **k).count(),
        landmarks: snapshot.rows.len(),
        statics_discarded: s.statics_discarded,
    }
}

/// Precision and recall of the split `kept` (one flag per row) against the ground truth.
fn split(
    rows: &[LandmarkPredictors],
    kept: &[bool],
    truth: &HashMap<u64, (Kind, Option<u32>)>,
) -> Split {
    let (
        mut discarded,
        mut discarded_bad,
        mut transient,
        mut transient_hit,
        mut removed,
        mut removed_hit,
    ) = (0usize, 0usize, 0usize, 0usize, 0usize, 0usize);
    for (row, kept) in rows.iter().zip(kept) {
        let kind = truth.get(&row.id).map_or(Kind::Static, |t| t.0);
        if !kept {
            discarded += 1;
            discarded_bad += (kind != Kind::Static) as usize;
        }
        match kind {
            Kind::Transient => {
                transient += 1;
                transient_hit += (!kept) as usize;
            }
            Kind::Removed => {
                removed += 1;
                removed_hit += (!kept) as usize;
            }
            Kind::Static => {}
        }
    }
    let ratio = |a: usize, b: usize| {
        if b == 0 {
            f64::NAN
        } else {
            a as f64 / b as f64
        }
    };
    Split {
        discarded,
        discard_precision: ratio(discarded_bad, discarded),
        discard_recall: ratio(transient_hit, transient),
        removed_recall: ratio(removed_hit, removed),
        statics_discarded: discarded - discarded_bad,
    }
}

/// (label, score, kept) of one landmark after one week.
type WeekValue = (f64, f64, bool);

/// Per removed landmark, per training week: its values after that week.
struct History {
    weeks: Vec<u32>,
    construction_week: Option<u32>,
    rows: Vec<(u64, Vec<WeekValue>)>,
}

fn removed_history(
    state_dir: &Path,
    params: &Params,
    truth: &HashMap<u64, (Kind, Option<u32>)>,
) -> Result<History> {
    let (store, _) = StateStore::open_read_only(state_dir)?;
    let landmarks = store.landmarks()?.unwrap_or_default();
    let mut sessions = store.sessions()?;
    sessions.sort_by_key(|s| s.id.first_stamp);
    let mut ids: Vec<u64> = truth
        .iter()
        .filter(|(_, t)| t.0 == Kind::Removed)
        .map(|(id, _)| *id)
        .collect();
    ids.sort_unstable();
    let mut rows: Vec<(u64, Vec<WeekValue>)> = ids.iter().map(|id| (*id, Vec::new())).collect();
    let mut weeks = Vec::new();
    for k in 1..=sessions.len() {
        let (core, _) = Core::restore(params.core.clone(), landmarks.clone(), &sessions[..k])?;
        let table: Vec<LandmarkPredictors> = core.predictors(false);
        let snapshot = score(&table, &params.model, core.session_count())?;
        let index: HashMap<u64, usize> = table.iter().enumerate().map(|(i, r)| (r.id, i)).collect();
        for (id, values) in rows.iter_mut() {
            if let Some(&i) = index.get(id) {
                values.push((
                    table[i].empirical_probability,
                    snapshot.scores[i],
                    snapshot.kept[i],
                ));
            }
        }
        // Sessions are named after their bags: week_NN.
        let source = &sessions[k - 1].id.source;
        weeks.push(
            source
                .trim_start_matches("week_")
                .parse()
                .unwrap_or(k as u32),
        );
    }
    let construction_week = truth.values().find_map(|t| t.1);
    Ok(History {
        weeks,
        construction_week,
        rows,
    })
}

fn figures(
    sim: &Simulation,
    snapshot: &Snapshot,
    model: &ModelFit,
    params: &Params,
    result: &crate::eval::Sweep,
    sweep_cfg: &crate::eval::SweepConfig,
) -> Vec<(&'static str, Vec<u8>)> {
    let mut out = Vec::new();
    // The final map: kept green, discarded red.
    let points: Vec<([f64; 2], plot::Rgb)> = snapshot
        .rows
        .iter()
        .zip(&snapshot.kept)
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
    let rows = &snapshot.rows;
    let column = |f: &dyn Fn(&LandmarkPredictors) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let panels = vec![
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
    ];
    out.push((
        "predictors.png",
        plot::histogram_grid("Predictor variables", &panels, 4),
    ));
    // Coefficient trace of the chosen alpha.
    if let Some(chosen) = &model.model {
        if let Some(curve) = chosen.cv.iter().find(|c| c.alpha == chosen.fit.alpha) {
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
            out.push((
                "coefficients.png",
                plot::line_chart(
                    &format!("Elastic-net coefficient trace (alpha {})", chosen.fit.alpha),
                    "log10(lambda)",
                    "coefficient (standardised predictors)",
                    &series,
                    &[
                        (chosen.fit.lambda.log10(), colour::BLUE, "lambda_1se".into()),
                        (chosen.lambda_min.log10(), colour::GREY, "lambda_min".into()),
                    ],
                    &[],
                ),
            ));
        }
    }
    // Predicted scores with their density and the threshold.
    let finite: Vec<f64> = snapshot
        .scores
        .iter()
        .copied()
        .filter(|s| s.is_finite())
        .collect();
    let rule = density_threshold(&finite, params.model.kde_std_factor);
    let mut vlines = Vec::new();
    if let Some(t) = rule.threshold {
        vlines.push((t, colour::RED, "threshold".to_string()));
    }
    out.push((
        "scores.png",
        plot::histogram_with_density(
            "Predicted scores, kernel density and threshold",
            "predicted score",
            &snapshot.scores,
            rule.density
                .as_ref()
                .map(|d| (d.x.as_slice(), d.y.as_slice())),
            &vlines,
        ),
    ));
    out.push(("sigma_vs_drop_rate.png", sigma_plot(result, sweep_cfg)));
    out
}

#[allow(clippy::too_many_arguments)]
fn report_md(
    sim: &Simulation,
    snapshot: &Snapshot,
    s: &DemoSummary,
    failure: (f64, f64, f64),
    checks: &[(&str, bool)],
    history: &History,
    result: &crate::eval::Sweep,
    elapsed: f64,
    errors: (f64, f64),
    trivial: &Split,
) -> String {
    let c = &sim.config;
    let count = |k: Kind| sim.map.iter().filter(|m| m.kind == k).count();
    let mut r = String::new();
    let w = &mut r;
    let _ = writeln!(w, "# map_scorer demo\n");
    let _ = writeln!(
        w,
        "A simulated campus (seed {}): a {:.0} m closed loop driven once a week for {} weeks. Week 0 built the \
         prior map of {} landmarks ({} static, {} transient, {} removed at the construction in week {}); weeks \
         {}-{} were replayed as training sessions; weeks {}-{} are held out for the evaluation. Took {:.1} s.\n",
        c.seed,
        sim.world.route.length(),
        c.weeks,
        sim.map.len(),
        count(Kind::Static),
        count(Kind::Transient),
        count(Kind::Removed),
        c.world.construction_week,
        c.training_weeks().start,
        c.training_weeks().end - 1,
        c.heldout_weeks().start,
        c.heldout_weeks().end - 1,
        elapsed
    );
    let m = &snapshot.summary;
    let _ = writeln!(w, "## Model and selection\n");
    let _ = writeln!(
        w,
        "Elastic net (alpha {:.2}, lambda_1se {:.4}, R^2 {:.3}) on {}: coefficients {}. {}.\n",
        m.alpha,
        m.lambda,
        m.r_squared,
        m.predictor_names.join(", "),
        m.coefficients
            .iter()
            .map(|c| format!("{c:.4}"))
            .collect::<Vec<_>>()
            .join(", "),
        m.selection
    );
    let _ = writeln!(w, "| figure | |\n|---|---|");
    for (f, what) in [
        ("map.png", "the final map: kept green, discarded red"),
        ("predictors.png", "predictor histograms"),
        (
            "coefficients.png",
            "elastic-net coefficient trace, lambda_1se marked",
        ),
        ("scores.png", "predicted scores, density and threshold"),
        ("sigma_vs_drop_rate.png", "sigma_max against drop rate"),
    ] {
        let _ = writeln!(w, "| [{f}]({f}) | {what} |");
    }
    let _ = writeln!(w, "\n## Results\n");
    let _ = writeln!(w, "| measure | value |\n|---|---|");
    let rows = [
        ("landmarks / kept", format!("{} / {}", s.landmarks, s.kept)),
        (
            "discard precision (of the discarded, truly transient or removed)",
            format!("{:.3}", s.discard_precision),
        ),
        (
            "discard recall (of the transients, discarded)",
            format!("{:.3}", s.discard_recall),
        ),
        (
            "removed recall (of the removed, discarded)",
            format!("{:.3}", s.removed_recall),
        ),
        (
            "static landmarks discarded",
            format!("{}", s.statics_discarded),
        ),
        (
            "sigma_max, full map (m)",
            format!("{:.3}", s.sigma_max_full_m),
        ),
        (
            "sigma_max, auto threshold (m)",
            format!("{:.3}", s.sigma_max_auto_m),
        ),
        (
            "largest position error, full / auto (m)",
            format!("{:.3} / {:.3}", errors.0, errors.1),
        ),
        ("failure drop rate: score", format!("{:.2}", failure.0)),
        (
            "failure drop rate: baseline (distance observed)",
            format!("{:.2}", failure.1),
        ),
        (
            "failure drop rate: random (mean of the seeds)",
            format!(
                "{:.3} (per seed: {})",
                failure.2,
                result
                    .random_failure_rates
                    .iter()
                    .map(|v| format!("{v:.2}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ),
    ];
    for (k, v) in rows {
        let _ = writeln!(w, "| {k} | {v} |");
    }
    let _ = writeln!(w, "\nA drive fails when sigma_max exceeds 1.0 m or its position error exceeds 2.0 m; the failure drop \
                         rate is the first rate at which any held-out drive fails (1.0: none up to 0.95).\n");
    let _ = writeln!(
        w,
        "Limitation: the held-out drives' data association is precomputed, by the simulated localiser against the \
         full prior map with its near-perfect pose (5 cm), and the EKF updates from the matched detections of the \
         landmarks the pruned map keeps. A drifting EKF therefore still gets correct matches: these figures measure \
         how the covariance grows as the map thins, not association failures, and flatter heavily pruned maps.\n"
    );
    let _ = writeln!(w, "### Against a trivial rule\n");
    let _ = writeln!(
        w,
        "How hard the transient checks are: the trivial rule \"discard every landmark with no detection in \
         the training weeks\" beside the auto selection (returning cars and clutter give some transients a \
         detection or two):\n"
    );
    let _ = writeln!(
        w,
        "| selection | discarded | discard precision | discard recall | removed recall | statics discarded |\n|---|---|---|---|---|---|"
    );
    for (name, d, p, r, rr, st) in [
        (
            "our score, auto threshold",
            s.landmarks - s.kept,
            s.discard_precision,
            s.discard_recall,
            s.removed_recall,
            s.statics_discarded,
        ),
        (
            "trivial rule (no training detection)",
            trivial.discarded,
            trivial.discard_precision,
            trivial.discard_recall,
            trivial.removed_recall,
            trivial.statics_discarded,
        ),
    ] {
        let _ = writeln!(w, "| {name} | {d} | {p:.3} | {r:.3} | {rr:.3} | {st} |");
    }
    let _ = writeln!(w);
    let _ = writeln!(w, "## The issue's checks\n");
    for (name, ok) in checks {
        let _ = writeln!(w, "- [{}] {name}", if *ok { "x" } else { " " });
    }
    let _ = writeln!(w, "\n## Removed landmarks, week by week\n");
    let threshold = snapshot.summary.threshold;
    let total = history.rows.len();
    let finals: Vec<WeekValue> = history
        .rows
        .iter()
        .filter_map(|(_, v)| v.last().copied())
        .collect();
    let caught = finals.iter().filter(|x| !x.2).count();
    let below = threshold.map_or(0, |t| finals.iter().filter(|x| x.1 < t).count());
    let final_mean = finals.iter().map(|x| x.1).sum::<f64>() / finals.len().max(1) as f64;
    let threshold_text = threshold.map_or("none (keep all)".into(), |t| format!("{t:.2}"));
    let _ = writeln!(
        w,
        "The predictors accumulate over every session, so a landmark removed in week {} keeps the spanned angle, \
         track length and area it earned before; its label (sessions observed / sessions exposed) falls week \
         after week. Each cell below is label / score, with * where the landmark is discarded at that week's \
         auto threshold.\n",
        history.construction_week.map_or("-".into(), |w| w.to_string()),
    );
    let verdict = if total == 0 {
        "There are no removed landmarks in the map.".to_string()
    } else if caught == total {
        format!(
            "All {total} removed landmarks are discarded after the last training week (removed recall {:.3}): \
             their final scores (mean {final_mean:.2}) lie below the auto threshold of {threshold_text}, so the \
             score catches the construction within the training weeks.",
            s.removed_recall
        )
    } else if caught == 0 {
        format!(
            "None of the {total} removed landmarks is discarded after the last training week (removed recall \
             {:.3}): {below} of their final scores lie below the auto threshold of {threshold_text} (mean \
             {final_mean:.2}), so within the training weeks the score does not catch the construction.",
            s.removed_recall
        )
    } else {
        format!(
            "{caught} of {total} removed landmarks are discarded after the last training week (removed recall \
             {:.3}); {below} of their final scores lie below the auto threshold of {threshold_text} (mean \
             {final_mean:.2}), so the score catches the construction only in part within the training weeks.",
            s.removed_recall
        )
    };
    let _ = writeln!(w, "{verdict}\n");
    // How far labels and scores fell from the week before the construction to the last.
    if let Some(cw) = history.construction_week {
        if let Some(before) = history.weeks.iter().position(|w| *w + 1 == cw) {
            // The mean over the landmarks that have a value in week i.
            let mean = |i: usize, f: fn(&WeekValue) -> f64| {
                let values: Vec<f64> = history
                    .rows
                    .iter()
                    .filter_map(|(_, v)| v.get(i).map(f))
                    .collect();
                values.iter().sum::<f64>() / values.len().max(1) as f64
            };
            let last = history.weeks.len() - 1;
            let _ = writeln!(
                w,
                "On average their label went from {:.2} (week {}) to {:.2} (week {}) and their score from {:.2} to \
                 {:.2}, against an auto threshold of {threshold_text}.\n",
                mean(before, |x| x.0),
                history.weeks[before],
                mean(last, |x| x.0),
                history.weeks[last],
                mean(before, |x| x.1),
                mean(last, |x| x.1),
            );
        }
    }
    let _ = write!(w, "| id |");
    for wk in &history.weeks {
        let _ = write!(w, " w{wk} |");
    }
    let _ = write!(w, "\n|---|");
    for _ in &history.weeks {
        let _ = write!(w, "---|");
    }
    let _ = writeln!(w);
    for (id, values) in &history.rows {
        let _ = write!(w, "| {id} |");
        for (label, score, kept) in values {
            let _ = write!(
                w,
                " {label:.2} / {score:.2}{} |",
                if *kept { "" } else { "*" }
            );
        }
        let _ = writeln!(w);
    }
    r
}
