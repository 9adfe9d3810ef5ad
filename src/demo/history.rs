//! The removed landmarks, week by week. The predictors only accumulate, so a landmark gone
//! at the construction week keeps what it earned and only its label falls; whether the
//! score catches the construction is therefore a question of how label and score evolve
//! after each training week. This restores the state from its first k sessions for every k
//! (with the parameters the state recorded, through [`crate::pipeline::restore_core`]) and
//! scores each as the pipeline would have at that week's end.

use super::truth::{week_of_source, Truth};
use crate::core::{CoreParams, LandmarkInfo, SessionRecord};
use crate::model::ModelParams;
use crate::pipeline::{restore_core, score, selection_inputs, PipelineError};
use crate::selection::policy::SelectionInForce;
use crate::store::RecordedParams;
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
    recorded: Option<&RecordedParams>,
    model: &ModelParams,
    landmarks: &[LandmarkInfo],
    sessions: &[SessionRecord],
    truth: &Truth,
) -> Result<History, PipelineError> {
    let mut sessions = sessions.to_vec();
    sessions.sort_by_key(|s| s.id.first_stamp);
    let mut rows: Vec<(u64, Vec<WeekValue>)> = truth
        .removed_ids()
        .into_iter()
        .map(|id| (id, Vec::new()))
        .collect();
    let mut weeks = Vec::with_capacity(sessions.len());
    for k in 1..=sessions.len() {
        let core = restore_core(base, recorded, landmarks.to_vec(), &sessions[..k])?;
        let table = core.predictors(false);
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
                });
            }
        }
        weeks.push(week_of_source(&sessions[k - 1].id.source).unwrap_or(k as u32));
    }
    Ok(History {
        weeks,
        construction_week: truth.construction_week(),
        rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{DataQuality, LandmarkClass, SessionCounts, SessionId};
    use crate::sim::Kind;

    fn session(source: &str, first_stamp: i64) -> SessionRecord {
        SessionRecord {
            id: SessionId {
                source: source.into(),
                first_stamp,
            },
            last_stamp: first_stamp + 10,
            distance_m: 1.0,
            counts: SessionCounts::default(),
            quality: DataQuality::default(),
            trail: vec![[0.0, 0.0], [1.0, 0.0]],
            landmarks: vec![],
            evidence: vec![],
        }
    }

    fn landmark(id: u64) -> LandmarkInfo {
        LandmarkInfo {
            id,
            class: LandmarkClass::Pole,
            position: [id as f64 * 5.0, 3.0, 0.0],
            in_latest_map: true,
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
            None,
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
        let core = restore_core(&base, Some(&recorded), vec![landmark(1)], &[]).unwrap();
        assert_eq!(core.params().bearing_bin_deg, 2.0);
        // A state that records none (format 1) is restored with the base.
        let core = restore_core(&base, None, vec![landmark(1)], &[]).unwrap();
        assert_eq!(core.params(), &base);
    }

    #[test]
    fn means_finals_and_the_week_before_construction() {
        let v = |label, score, kept| WeekValue { label, score, kept };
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
        };
        assert_eq!(history.week_before_construction(), Some(1));
        assert!((history.mean(0, |x| x.label) - 0.9).abs() < 1e-15);
        assert!((history.mean(2, |x| x.score) - 0.1).abs() < 1e-15);
        assert_eq!(history.mean(5, |x| x.score), 0.0);
        let finals = history.finals();
        assert_eq!(finals, vec![v(0.2, 0.1, false), v(0.6, 0.2, false)]);
        let none = History {
            construction_week: Some(9),
            ..history
        };
        assert_eq!(none.week_before_construction(), None);
    }
}
