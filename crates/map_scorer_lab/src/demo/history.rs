//! The removed landmarks, week by week. The predictors only accumulate, so a landmark gone
//! at the construction week keeps what it earned and only its label falls; whether the
//! score catches the construction is therefore a question of how label and score evolve
//! after each training week. This restores the state from its first session (with the
//! parameters the state recorded, through [`crate::scoring::restore_core`]), takes the
//! following sessions one by one as a live core completes them (which gives the core a
//! restore from the first k sessions would: the core's live, restored and merged states
//! agree), and scores each week as the pipeline would have at that week's end. The same
//! pass records which candidates each week proposes (the map's growth, see `growth`).

use super::truth::{week_of_source, Truth};
use crate::core::params::RecordedParams;
use crate::core::Sessions;
use crate::core::{CoreOutput, CoreParams, LandmarkClass, LandmarkInfo, SessionRecord};
use crate::model::ModelParams;
use crate::scoring::{restore_core, score, selection_inputs, ScoringError};
use crate::selection::policy::SelectionInForce;
use std::collections::HashMap;

/// One landmark after one week.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeekValue {
    /// Its label (sessions observed / sessions exposed).
    pub label: f64,
    /// Its score.
    pub score: f64,
    /// Whether that week's auto selection keeps it.
    pub kept: bool,
    /// Its persistence probability (NaN: no evidence).
    pub persistence: f64,
    /// Whether that week's selection judged it vanished.
    pub vanished: bool,
}

/// Per removed landmark, per training week: its values after that week.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct History {
    /// The week of each restore, in session order.
    pub weeks: Vec<u32>,
    /// The week the removed landmarks went.
    pub construction_week: Option<u32>,
    /// (id, one value per week the restored table holds it), ids ascending.
    pub rows: Vec<(u64, Vec<WeekValue>)>,
    /// Per week, the candidates that week's state proposes.
    pub proposed: Vec<Vec<Proposal>>,
}

/// A candidate a week's state proposes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proposal {
    /// Its id.
    pub id: u64,
    /// Its class.
    pub class: LandmarkClass,
    /// Its position, metres.
    pub position: [f64; 2],
}

impl History {
    /// Each landmark's value after the last week it has one for.
    pub fn finals(&self) -> Vec<WeekValue> {
        self.rows
            .iter()
            .filter_map(|(_, v)| v.last().copied())
            .collect()
    }

    /// The mean of `f` over the landmarks with a value at week index `i` (0 when none).
    pub fn mean(&self, i: usize, f: fn(&WeekValue) -> f64) -> f64 {
        let values: Vec<f64> = self
            .rows
            .iter()
            .filter_map(|(_, v)| v.get(i).map(f))
            .collect();
        values.iter().sum::<f64>() / values.len().max(1) as f64
    }

    /// Per removed landmark: the training sessions from the construction week on until the
    /// first whose selection discards it (1: discarded at the end of the construction week
    /// itself), None if none does. A landmark's values are the last weeks' (it is in every
    /// restored table from its first session on).
    pub fn removal_delays(&self) -> Vec<(u64, Option<u32>)> {
        let Some(cw) = self.construction_week else {
            return self.rows.iter().map(|(id, _)| (*id, None)).collect();
        };
        self.rows
            .iter()
            .map(|(id, values)| {
                let offset = self.weeks.len() - values.len().min(self.weeks.len());
                let delay = self.weeks[offset..]
                    .iter()
                    .zip(values)
                    .filter(|(week, _)| **week >= cw)
                    .position(|(_, v)| !v.kept)
                    .map(|p| p as u32 + 1);
                (*id, delay)
            })
            .collect()
    }

    /// The index of the week just before the construction, if the history has it.
    pub fn week_before_construction(&self) -> Option<usize> {
        let cw = self.construction_week?;
        self.weeks.iter().position(|w| *w + 1 == cw)
    }
}

/// The history of `truth`'s removed landmarks over `sessions` (taken in the order of their
/// first stamps): after each session k, the core restored from the first k sessions with
/// the state's `recorded` parameters over `base`, scored with `model`. A session's week is
/// read from its source name (`week_NN`), else its position (1-based).
pub fn removed_history(
    base: &CoreParams,
    recorded: &RecordedParams,
    model: &ModelParams,
    landmarks: &[LandmarkInfo],
    sessions: &[SessionRecord],
    truth: &Truth,
) -> Result<History, ScoringError> {
    let mut sessions = sessions.to_vec();
    sessions.sort_by_key(|s| s.id.first_stamp);
    let mut rows: Vec<(u64, Vec<WeekValue>)> = truth
        .removed_ids()
        .into_iter()
        .map(|id| (id, Vec::new()))
        .collect();
    let mut weeks = Vec::with_capacity(sessions.len());
    let mut proposed = Vec::with_capacity(sessions.len());
    let first = &sessions[..sessions.len().min(1)];
    let mut core = restore_core(base, recorded, landmarks.to_vec(), first)?;
    for k in 1..=sessions.len() {
        if k > 1 {
            core.take_computed_session(CoreOutput::SessionCompleted(sessions[k - 1].clone()));
            while core.poll_output().is_some() {}
        }
        let table = core.predictors(Sessions::Completed);
        // The automatic selection, as that week's refit made it (the demo pins nothing).
        let snapshot = score(
            &table,
            model,
            core.session_count(),
            &SelectionInForce::default(),
            &selection_inputs(&core, model),
        )?;
        let index: HashMap<u64, usize> = table.iter().enumerate().map(|(i, r)| (r.id, i)).collect();
        for (id, values) in rows.iter_mut() {
            if let Some(&i) = index.get(id) {
                values.push(WeekValue {
                    label: table[i].empirical_probability,
                    score: snapshot.scores[i],
                    kept: snapshot.kept[i],
                    persistence: snapshot.persistence[i].probability,
                    vanished: snapshot.decisions[i] == crate::selection::Decision::DroppedVanished,
                });
            }
        }
        weeks.push(week_of_source(&sessions[k - 1].id.source).unwrap_or(k as u32));
        proposed.push(
            core.candidate_rows(&model.persistence())
                .into_iter()
                .filter(|r| r.proposed)
                .map(|r| Proposal {
                    id: r.id,
                    class: r.class,
                    position: r.position,
                })
                .collect(),
        );
    }
    Ok(History {
        weeks,
        construction_week: truth.construction_week(),
        rows,
        proposed,
    })
}

/// The median of `delays` (a landmark never discarded counts as longer than any other);
/// None when that median is a never (or there are no removed landmarks).
pub fn median_delay(delays: &[(u64, Option<u32>)]) -> Option<f64> {
    let mut d: Vec<u32> = delays.iter().map(|(_, d)| d.unwrap_or(u32::MAX)).collect();
    if d.is_empty() {
        return None;
    }
    d.sort_unstable();
    let n = d.len();
    let (lo, hi) = (d[(n - 1) / 2], d[n / 2]);
    (hi != u32::MAX).then(|| (lo as f64 + hi as f64) / 2.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{DataQuality, LandmarkClass, SessionCounts, SessionId};
    use crate::sim::Kind;

    fn session(source: &str, first_stamp: i64) -> SessionRecord {
        SessionRecord {
            id: SessionId::new(source, first_stamp, ""),
            last_stamp: first_stamp + 10,
            distance_m: 1.0,
            counts: SessionCounts::default(),
            quality: DataQuality::default(),
            trail: vec![[0.0, 0.0], [1.0, 0.0]],
            landmarks: vec![],
            evidence: vec![],
            sightings: Default::default(),
        }
    }

    fn landmark(id: u64) -> LandmarkInfo {
        LandmarkInfo {
            id,
            class: LandmarkClass::Pole,
            position: [id as f64 * 5.0, 3.0, 0.0],
            in_latest_map: true,
            map_stamp: None,
        }
    }

    #[test]
    fn one_value_per_session_in_stamp_order_with_weeks_from_the_names() {
        let truth = Truth::new([
            (1, Kind::Static, None),
            (2, Kind::Removed, Some(3)),
            (9, Kind::Removed, Some(3)),
        ]);
        // Given out of order; "drive" has no week in its name and takes its position.
        let sessions = [
            session("week_04", 40),
            session("week_02", 20),
            session("drive", 30),
        ];
        let history = removed_history(
            &CoreParams::default(),
            &RecordedParams::from_core(&CoreParams::default()),
            &ModelParams::default(),
            &[landmark(1), landmark(2)],
            &sessions,
            &truth,
        )
        .unwrap();
        assert_eq!(history.weeks, vec![2, 2, 4]);
        assert_eq!(history.construction_week, Some(3));
        // Landmark 9 is not in the table: it gets no values.
        assert_eq!(history.rows.len(), 2);
        assert_eq!((history.rows[0].0, history.rows[0].1.len()), (2, 3));
        assert_eq!((history.rows[1].0, history.rows[1].1.len()), (9, 0));
        assert_eq!(history.finals().len(), 1);
    }

    #[test]
    fn cores_are_restored_with_the_recorded_parameters() {
        let recorded = RecordedParams::from_core(&CoreParams {
            bearing_bin_deg: 2.0,
            ..CoreParams::default()
        });
        let base = CoreParams::default();
        let core = restore_core(&base, &recorded, vec![landmark(1)], &[]).unwrap();
        assert_eq!(core.params().bearing_bin_deg, 2.0);
    }

    #[test]
    fn means_finals_and_the_week_before_construction() {
        let v = |label, score, kept| WeekValue {
            label,
            score,
            kept,
            persistence: f64::NAN,
            vanished: false,
        };
        let history = History {
            weeks: vec![1, 2, 3],
            construction_week: Some(3),
            rows: vec![
                (
                    5,
                    vec![v(1.0, 0.8, true), v(0.5, 0.6, true), v(0.2, 0.1, false)],
                ),
                (7, vec![v(0.8, 0.4, true), v(0.6, 0.2, false)]),
            ],
            ..Default::default()
        };
        assert_eq!(history.week_before_construction(), Some(1));
        assert!((history.mean(0, |x| x.label) - 0.9).abs() < 1e-15);
        assert!((history.mean(2, |x| x.score) - 0.1).abs() < 1e-15);
        assert_eq!(history.mean(5, |x| x.score), 0.0);
        let finals = history.finals();
        assert_eq!(finals.len(), 2);
        assert_eq!((finals[0].score, finals[1].score), (0.1, 0.2));
        // 5 goes at the construction week's end (the first session of week 3): delay 1.
        // 7's values are weeks 2 and 3 (the last two): also 1.
        assert_eq!(history.removal_delays(), vec![(5, Some(1)), (7, Some(1))]);
        let none = History {
            construction_week: Some(9),
            ..history
        };
        assert_eq!(none.week_before_construction(), None);
    }

    #[test]
    fn removal_delays_count_sessions_from_the_construction_on_and_the_median_counts_nevers_last() {
        let v = |kept| WeekValue {
            label: 0.5,
            score: 0.5,
            kept,
            persistence: 0.5,
            vanished: !kept,
        };
        let history = History {
            weeks: vec![1, 2, 3, 4, 5],
            construction_week: Some(2),
            rows: vec![
                (1, vec![v(true), v(true), v(true), v(false), v(false)]),
                (2, vec![v(true), v(false), v(true), v(true), v(true)]),
                (3, vec![v(true); 5]),
                (4, vec![v(false), v(true), v(true), v(true), v(false)]),
            ],
            ..Default::default()
        };
        let delays = history.removal_delays();
        // 4 was dropped before the construction: that does not count, its first discard
        // after it is at week 5, the fourth session from week 2 on.
        assert_eq!(
            delays,
            vec![(1, Some(3)), (2, Some(1)), (3, None), (4, Some(4))]
        );
        assert_eq!(median_delay(&delays), Some(3.5));
        assert_eq!(median_delay(&delays[..3]), Some(3.0));
        assert_eq!(median_delay(&[(1, None), (2, None), (3, Some(1))]), None);
        assert_eq!(median_delay(&[]), None);
    }
}
