//! report.md, rendered from the demo's typed summary and history: one function per section,
//! so the text is reviewed (and changed) a section at a time.

use super::history::{History, WeekValue};
use super::report::Summary;
use std::fmt::Write as _;
use std::ops::Range;

/// Everything report.md says.
#[derive(Debug, Clone)]
pub struct Report<'a> {
    /// The figures (with the checks).
    pub summary: &'a Summary,
    /// The simulated loop's length, metres.
    pub route_length_m: f64,
    /// The weeks replayed for training.
    pub training_weeks: Range<u32>,
    /// The weeks held out for the evaluation.
    pub heldout_weeks: Range<u32>,
    /// How the selection was made (the model summary's text).
    pub selection: &'a str,
    /// The removed landmarks week by week.
    pub history: &'a History,
}

/// The figures report.md links to, with what each shows.
const FIGURES: [(&str, &str); 6] = [
    ("map.png", "the final map: kept green, discarded red"),
    ("predictors.png", "predictor histograms"),
    (
        "coefficients.png",
        "elastic-net coefficient trace, lambda_1se marked",
    ),
    ("scores.png", "predicted scores, density and threshold"),
    ("sigma_vs_drop_rate.png", "sigma_max against drop rate"),
    (
        "association_vs_drop_rate.png",
        "the filter's wrong-association rate against drop rate",
    ),
];

impl Report<'_> {
    /// report.md.
    pub fn markdown(&self) -> String {
        let mut r = String::new();
        self.intro(&mut r);
        self.results(&mut r);
        self.against_the_all_round_assumption(&mut r);
        self.against_trivial_rule(&mut r);
        self.growth(&mut r);
        let _ = writeln!(r, "## The demo's checks\n");
        for c in &self.summary.checks {
            let _ = writeln!(r, "- [{}] {}", if c.ok { "x" } else { " " }, c.name);
        }
        self.removed_week_by_week(&mut r);
        r
    }

    fn intro(&self, w: &mut String) {
        let s = self.summary;
        let t = &s.truth;
        let _ = writeln!(w, "# map_scorer demo\n");
        let _ = writeln!(
            w,
            "A simulated campus (seed {}): a {:.0} m closed loop driven once a week for {} weeks. Week 0 built the \
             prior map of {} landmarks ({} static, {} transient, {} removed at the construction in week {}); weeks \
             {}-{} were replayed as training sessions; weeks {}-{} are held out for the evaluation. Took {:.1} s.\n",
            s.seed,
            self.route_length_m,
            s.weeks,
            t.statics + t.transient + t.removed,
            t.statics,
            t.transient,
            t.removed,
            s.construction_week,
            self.training_weeks.start,
            self.training_weeks.end - 1,
            self.heldout_weeks.start,
            self.heldout_weeks.end - 1,
            s.elapsed_s
        );
        let m = &s.model;
        let _ = writeln!(w, "## Model and selection\n");
        let _ = writeln!(
            w,
            "Elastic net (alpha {:.2}, lambda_1se {:.4}, R^2 {:.3}) on {}: coefficients {}. {}.\n",
            m.alpha,
            m.lambda,
            m.r_squared,
            m.predictors.join(", "),
            m.coefficients
                .iter()
                .map(|c| format!("{c:.4}"))
                .collect::<Vec<_>>()
                .join(", "),
            self.selection
        );
        let _ = writeln!(w, "| figure | |\n|---|---|");
        for (f, what) in FIGURES {
            let _ = writeln!(w, "| [{f}]({f}) | {what} |");
        }
    }

    fn results(&self, w: &mut String) {
        let s = self.summary;
        let f = &s.failure_drop_rate;
        let _ = writeln!(w, "\n## Results\n");
        let _ = writeln!(w, "| measure | value |\n|---|---|");
        let per_seed = s
            .random_failure_rates
            .iter()
            .map(|v| format!("{v:.2}"))
            .collect::<Vec<_>>()
            .join(", ");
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
                format!("{:.3} / {:.3}", s.max_error_full_m, s.max_error_auto_m),
            ),
            (
                "sigma_max / largest error, auto with the proposals added (m)",
                format!("{:.3} / {:.3}", s.sigma_max_added_m, s.max_error_added_m),
            ),
            (
                "position RMSE, worst drive, full / auto (m)",
                format!("{:.3} / {:.3}", s.rmse_full_m, s.rmse_auto_m),
            ),
            (
                "wrong-association rate, full / auto",
                format!(
                    "{:.4} / {:.4}",
                    s.wrong_association_rate_full, s.wrong_association_rate_auto
                ),
            ),
            ("failure drop rate: score", format!("{:.2}", f.score)),
            (
                "failure drop rate: baseline (distance observed)",
                format!("{:.2}", f.baseline),
            ),
            (
                "failure drop rate: random (mean of the seeds)",
                format!("{:.3} (per seed: {per_seed})", f.random),
            ),
        ];
        for (k, v) in rows {
            let _ = writeln!(w, "| {k} | {v} |");
        }
        let _ = writeln!(w, "\nA drive fails when sigma_max exceeds 1.0 m or its position error exceeds 2.0 m; the failure drop \
                             rate is the first rate at which any held-out drive fails (1.0: none up to 0.95).\n");
        let _ = writeln!(
            w,
            "Association ({}): the EKF associates each scan's raw detections with the landmarks of the map \
             under evaluation from its own predicted pose (classes agreeing, a Mahalanobis gate, one detection \
             per landmark and one landmark per detection, a global assignment), as the localiser on the pruned \
             map would; a stale landmark kept in the map can capture a new object's detection and pull the \
             estimate. A wrong association is one whose landmark is not the detection's true source (the \
             simulator's /ground_truth/detections).\n",
            s.association
        );
    }

    /// With a camera: the same bags replayed as if the sensor saw all round.
    fn against_the_all_round_assumption(&self, w: &mut String) {
        let s = self.summary;
        let Some(a) = &s.all_round else { return };
        let _ = writeln!(
            w,
            "### Against the 360-degree assumption
"
        );
        let _ = writeln!(
            w,
            "The vehicle's sensor is a {} that does not see all round. Described (`sensors`), only the \
             scans that had a landmark inside the sensor's footprint count as evidence about it; taken \
             for a 360-degree sensor at the vehicle's origin (no `sensors`, the same training bags), \
             every scan within `trajectory_radius_m` does, and a landmark behind the vehicle is \
             \"missed\":\n",
            s.sensor
        );
        let _ = writeln!(
            w,
            "| reading | kept | vanished | statics discarded | transient and removed kept | discard precision | discard recall |
|---|---|---|---|---|---|---|"
        );
        let non_statics = s.truth.transient + s.truth.removed;
        let ours_kept_non_static = non_statics - (s.landmarks - s.kept - s.statics_discarded);
        for (name, kept, vanished, st, ns, p, r) in [
            (
                "the sensor described",
                s.kept,
                s.vanished,
                s.statics_discarded,
                ours_kept_non_static,
                s.discard_precision,
                s.discard_recall,
            ),
            (
                "taken for 360 degrees",
                a.kept,
                a.vanished,
                a.statics_discarded,
                a.non_statics_kept,
                a.discard_precision,
                a.discard_recall,
            ),
        ] {
            let _ = writeln!(
                w,
                "| {name} | {kept} | {vanished} | {st} | {ns} | {p:.3} | {r:.3} |"
            );
        }
        let _ = writeln!(w);
    }

    fn growth(&self, w: &mut String) {
        let s = self.summary;
        let _ = writeln!(w, "### The map's growth\n");
        let re_erected = s.proposal_delay_sessions.len();
        let delays: Vec<String> = s
            .proposal_delay_sessions
            .values()
            .map(|d| d.map_or("never".to_string(), |d| d.to_string()))
            .collect();
        let _ = writeln!(
            w,
            "After the construction, {re_erected} removed poles were put up again nearby; the prior map holds none \
             of them. The last training week proposes {} candidates from the detections no landmark took: \
             {} of the re-erected poles (recall {}), {} of the proposals new permanent objects (precision {}), \
             {} transient and {} duplicates of mapped landmarks. Sessions from each pole's erection until it was \
             proposed: {}.\n",
            s.candidates_proposed,
            (s.added_recall * re_erected as f64).round(),
            fmt_ratio(s.added_recall),
            (s.added_precision * s.candidates_proposed as f64).round(),
            fmt_ratio(s.added_precision),
            s.transients_proposed,
            s.duplicates_proposed,
            if delays.is_empty() {
                "none".to_string()
            } else {
                delays.join(", ")
            }
        );
    }

    fn against_trivial_rule(&self, w: &mut String) {
        let s = self.summary;
        let trivial = &s.trivial_rule;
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
    }

    fn removed_week_by_week(&self, w: &mut String) {
        let history = self.history;
        let threshold_text = self
            .summary
            .threshold
            .map_or("none (keep all)".into(), |t| format!("{t:.2}"));
        let _ = writeln!(w, "\n## Removed landmarks, week by week\n");
        let _ = writeln!(
            w,
            "The predictors accumulate over every session, so a landmark removed in week {} keeps the spanned angle, \
             track length and area it earned before; its label (sessions observed / sessions exposed) falls week \
             after week, and its persistence (the probability that it is still there, from the scans in reach \
             that matched it) falls as soon as the scans in reach stop matching it. Each cell below is label / \
             score / persistence (- without evidence), with * where that week's selection discards the landmark \
             and v where it is judged vanished.\n",
            history.construction_week.map_or("-".into(), |w| w.to_string()),
        );
        let _ = writeln!(w, "{}\n", self.verdict(&threshold_text));
        // How far labels and scores fell from the week before the construction to the last.
        if let Some(before) = history.week_before_construction() {
            let last = history.weeks.len() - 1;
            let _ = writeln!(
                w,
                "On average their label went from {:.2} (week {}) to {:.2} (week {}) and their score from {:.2} to \
                 {:.2}, against an auto threshold of {threshold_text}.\n",
                history.mean(before, |x| x.label),
                history.weeks[before],
                history.mean(last, |x| x.label),
                history.weeks[last],
                history.mean(before, |x| x.score),
                history.mean(last, |x| x.score),
            );
        }
        history_table(w, history);
    }

    /// Whether the selection caught the construction, from the removed landmarks' final
    /// values: how many are discarded, as vanished or by score, and how soon.
    fn verdict(&self, threshold_text: &str) -> String {
        let finals: Vec<WeekValue> = self.history.finals();
        let total = self.history.rows.len();
        let caught = finals.iter().filter(|x| !x.kept).count();
        let vanished = finals.iter().filter(|x| x.vanished).count();
        let below = self
            .summary
            .threshold
            .map_or(0, |t| finals.iter().filter(|x| x.score < t).count());
        let final_mean = finals.iter().map(|x| x.score).sum::<f64>() / finals.len().max(1) as f64;
        let removed_recall = self.summary.removed_recall;
        let delays: Vec<(u64, Option<u32>)> = self.history.removal_delays();
        let median = crate::demo::history::median_delay(&delays)
            .map_or("never (most are not discarded)".into(), |d| {
                format!("{d} session{}", if d == 1.0 { "" } else { "s" })
            });
        let how = format!(
            "{vanished} judged vanished by the persistence estimate, {} by the selection over the scores \
             (auto threshold {threshold_text}; {below} final scores below it, mean {final_mean:.2}); median delay \
             from the construction week to the first discard: {median}",
            caught - vanished
        );
        if total == 0 {
            "There are no removed landmarks in the map.".to_string()
        } else if caught == total {
            format!(
                "All {total} removed landmarks are discarded after the last training week (removed recall \
                 {removed_recall:.3}): {how}."
            )
        } else if caught == 0 {
            format!(
                "None of the {total} removed landmarks is discarded after the last training week (removed recall \
                 {removed_recall:.3}): {how}."
            )
        } else {
            format!(
                "{caught} of {total} removed landmarks are discarded after the last training week (removed recall \
                 {removed_recall:.3}): {how}."
            )
        }
    }
}

/// The week-by-week table: label / score per landmark and week, * where discarded.
fn history_table(w: &mut String, history: &History) {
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
        for v in values {
            let persistence = if v.persistence.is_nan() {
                "-".to_string()
            } else {
                format!("{:.2}", v.persistence)
            };
            let _ = write!(
                w,
                " {:.2} / {:.2} / {persistence}{}{} |",
                v.label,
                v.score,
                if v.kept { "" } else { "*" },
                if v.vanished { "v" } else { "" }
            );
        }
        let _ = writeln!(w);
    }
}

/// A ratio with three decimals, or "n/a" when undefined.
fn fmt_ratio(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3}")
    } else {
        "n/a".to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demo::report::tests::summary;

    fn history(kept: [bool; 2]) -> History {
        let v = |label, score, kept| WeekValue {
            label,
            score,
            kept,
            persistence: if kept { f64::NAN } else { 0.25 },
            vanished: !kept && score < 0.4,
        };
        History {
            weeks: vec![10, 11, 12],
            construction_week: Some(11),
            rows: vec![
                (
                    3,
                    vec![v(1.0, 0.8, true), v(0.9, 0.7, true), v(0.5, 0.2, kept[0])],
                ),
                (
                    8,
                    vec![v(1.0, 0.6, true), v(0.8, 0.5, true), v(0.6, 0.3, kept[1])],
                ),
            ],
            ..Default::default()
        }
    }

    fn report(s: &Summary, h: &History) -> String {
        Report {
            summary: s,
            route_length_m: 510.2,
            training_weeks: 1..22,
            heldout_weeks: 22..26,
            selection: "kept 150 of 252",
            history: h,
        }
        .markdown()
    }

    #[test]
    fn the_report_states_the_figures_checks_and_history() {
        let s = summary();
        let text = report(&s, &history([true, true]));
        assert!(text.starts_with("# map_scorer demo\n"));
        assert!(text.contains("a 510 m closed loop driven once a week for 26 weeks"));
        assert!(text.contains("prior map of 252 landmarks (134 static, 108 transient, 10 removed"));
        assert!(text.contains("weeks 1-21 were replayed"));
        assert!(text.contains("| landmarks / kept | 252 / 150 |"));
        assert!(text.contains("| our score, auto threshold | 102 | 1.000 | 0.950 | 0.900 | 0 |"));
        assert!(text.contains("- [x] elapsed_s < 120"));
        assert!(text.contains("None of the 2 removed landmarks is discarded"));
        assert!(
            text.contains("(auto threshold 0.25; 1 final scores below it, mean 0.25)"),
            "{text}"
        );
        assert!(
            text.contains("median delay from the construction week to the first discard: never")
        );
        assert!(text.contains("label went from 1.00 (week 10) to 0.55 (week 12)"));
        assert!(text.ends_with("| 8 | 1.00 / 0.60 / - | 0.80 / 0.50 / - | 0.60 / 0.30 / - |\n"));
    }

    #[test]
    fn the_verdict_says_how_much_of_the_construction_was_caught() {
        let s = summary();
        let all = report(&s, &history([false, false]));
        assert!(
            all.contains("All 2 removed landmarks are discarded"),
            "{all}"
        );
        assert!(all.contains("0.60 / 0.30 / 0.25*v |\n"), "{all}");
        assert!(all.contains("2 judged vanished by the persistence estimate, 0 by the selection"));
        assert!(all.contains("first discard: 2 sessions"), "{all}");
        let part = report(&s, &history([false, true]));
        assert!(part.contains("1 of 2 removed landmarks are discarded"));
        let none = report(&s, &History::default());
        assert!(none.contains("There are no removed landmarks in the map."));
    }
}
