//! /diagnostics: what the node reports once a second (diagnostic_msgs/DiagnosticArray, one
//! status "map_scorer: pipeline"): sessions, intake and drops, the model's age, how long
//! scans wait before the core takes them, and per input how full its backlog is and how
//! much further the node could fall behind before anything could be lost; the selection
//! (decisions, and when the drop cap or the coverage floor bound).

use super::subscriptions::Backlog;
use crate::core::Core;
use crate::msgs::diagnostic_msgs::{DiagnosticStatus, KeyValue};
use crate::router::{InputCounts, InputKind};
use crate::selection::SelectionReport;
use std::collections::VecDeque;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Scans whose receipt-to-core latency the diagnostics summarise.
const LATENCY_WINDOW: usize = 10_000;

/// A backlog past this fill draws a warning (and one more each time it doubles).
pub const BACKLOG_WARN_FILL: f64 = 0.25;

/// What the worker measures for the diagnostics.
#[derive(Debug)]
pub struct Measurements {
    /// Receipt-to-core seconds of the latest scans.
    latencies: VecDeque<f64>,
    /// Per input: arrivals since the last rate update.
    arrivals: [u64; INPUTS],
    /// Per input: arrivals per second (exponentially smoothed over ~5 s).
    rates: [f64; INPUTS],
    rates_at: Option<Instant>,
    /// Per input: the fill level last warned about.
    warned_fill: [f64; INPUTS],
}

/// Inputs measured (the slots of [`slot`]).
const INPUTS: usize = 4;

fn slot(kind: InputKind) -> usize {
    match kind {
        InputKind::Pose => 0,
        InputKind::Matches => 1,
        InputKind::PriorMap => 2,
        InputKind::LocaliserMap => 3,
    }
}

impl Default for Measurements {
    fn default() -> Self {
        Measurements {
            latencies: VecDeque::with_capacity(LATENCY_WINDOW),
            arrivals: [0; INPUTS],
            rates: [0.0; INPUTS],
            rates_at: None,
            warned_fill: [0.0; INPUTS],
        }
    }
}

impl Measurements {
    /// An input item arrived (taken from DDS).
    pub fn arrived(&mut self, kind: InputKind) {
        self.arrivals[slot(kind)] += 1;
    }

    /// A scan reached the core `latency` after it was taken from DDS.
    pub fn scan_latency(&mut self, latency: Duration) {
        if self.latencies.len() == LATENCY_WINDOW {
            self.latencies.pop_front();
        }
        self.latencies.push_back(latency.as_secs_f64());
    }

    /// Updates the input rates (called at each tick).
    pub fn update_rates(&mut self, now: Instant) {
        if let Some(at) = self.rates_at {
            let dt = now.saturating_duration_since(at).as_secs_f64();
            if dt > 0.0 {
                let weight = (dt / 5.0).min(1.0);
                for (rate, n) in self.rates.iter_mut().zip(&mut self.arrivals) {
                    *rate += weight * (*n as f64 / dt - *rate);
                    *n = 0;
                }
            }
        }
        self.rates_at = Some(now);
    }

    /// Warnings for backlogs that filled past the warning level (once per doubling, again
    /// after they drained).
    pub fn backlog_warnings(&mut self, backlogs: &[Arc<Backlog>], dds_depth: usize) -> Vec<String> {
        let mut out = Vec::new();
        for b in backlogs {
            let i = slot(b.kind);
            let fill = b.fill();
            if fill < BACKLOG_WARN_FILL / 2.0 {
                self.warned_fill[i] = 0.0;
            } else if fill >= BACKLOG_WARN_FILL && fill >= 2.0 * self.warned_fill[i] {
                self.warned_fill[i] = fill;
                out.push(format!(
                    "falling behind: {} of {} {} messages wait for the pipeline ({:.0}%); past \
                     {} more (input_backlog_messages + input_queue_depth) messages could be lost",
                    b.queued(),
                    b.capacity(),
                    b.kind.name(),
                    fill * 100.0,
                    b.capacity() - b.queued() + dds_depth,
                ));
            }
        }
        out
    }

    /// Seconds more the node could fall behind on `b`'s input, at its current rate, before a
    /// message could be lost (None while nothing arrives).
    fn headroom_s(&self, b: &Backlog, dds_depth: usize) -> Option<f64> {
        let rate = self.rates[slot(b.kind)];
        (rate > 0.01).then(|| (b.capacity() - b.queued() + dds_depth) as f64 / rate)
    }
}

fn percentile(values: &VecDeque<f64>, q: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v: Vec<f64> = values.iter().copied().collect();
    v.sort_by(f64::total_cmp);
    Some(v[((v.len() - 1) as f64 * q).round() as usize])
}

/// What goes into one status.
pub struct Report<'a> {
    pub core: &'a Core,
    pub counts: &'a InputCounts,
    pub backlogs: &'a [Arc<Backlog>],
    pub dds_depth: usize,
    pub measured: &'a Measurements,
    pub last_refit: Option<Instant>,
    /// The latest refit's selection (None before the first).
    pub selection: Option<(&'a [crate::selection::Decision], &'a SelectionReport)>,
}

fn kv(key: impl Into<String>, value: impl ToString) -> KeyValue {
    KeyValue {
        key: key.into(),
        value: value.to_string(),
    }
}

/// The pipeline status's level: ERROR when more than max_drop_fraction of the map is judged
/// vanished (a wrong map or frame is likelier than a vanished city), WARN while anything was
/// dropped or a rail bound, OK otherwise.
fn pipeline_level(warn: bool, vanished_over_cap: bool) -> u8 {
    if vanished_over_cap {
        DiagnosticStatus::ERROR
    } else if warn {
        DiagnosticStatus::WARN
    } else {
        DiagnosticStatus::OK
    }
}

/// The selection's figures; the message says when a rail bound.
fn selection_values(
    values: &mut Vec<KeyValue>,
    message: &mut String,
    decisions: &[crate::selection::Decision],
    report: &SelectionReport,
) {
    values.push(kv("selection.policy", &report.policy));
    for (name, count) in crate::selection::decision::counts(decisions) {
        values.push(kv(format!("selection.decisions.{name}"), count));
    }
    if let Some(cap) = report.cap {
        values.push(kv("selection.cap_wanted", cap.wanted));
        values.push(kv("selection.cap_allowed", cap.allowed));
        message.push_str(&format!(
            "; the drop cap bound: the rule would discard {}, max_drop_fraction allows {}",
            cap.wanted, cap.allowed
        ));
    }
    values.push(kv(
        "selection.coverage_readmitted",
        report.coverage_readmitted,
    ));
    values.push(kv(
        "selection.coverage_points_short",
        report.coverage_points_short,
    ));
    if report.coverage_readmitted > 0 {
        message.push_str(&format!(
            "; coverage floor re-admitted {}",
            report.coverage_readmitted
        ));
    }
    values.push(kv("selection.vanished", report.vanished));
    if report.vanished_over_cap {
        message.push_str(&format!(
            "; {} landmarks judged vanished, more than max_drop_fraction of the map: a wrong map \
             or frame is likelier than a vanished city",
            report.vanished
        ));
    }
}

/// The pipeline's status: WARN while anything was dropped or did not decode, or while the
/// drop cap binds (the rule wanted to discard more than max_drop_fraction of the map).
pub fn status(r: &Report) -> DiagnosticStatus {
    let core = r.core;
    let active = core.active_map_status();
    let mut values = vec![
        kv(
            "session",
            if core.in_session() {
                "in progress"
            } else {
                "idle"
            },
        ),
        kv("sessions_completed", core.session_count()),
        kv("landmarks", core.landmarks().len()),
        kv("poses_in", r.counts.poses),
        kv("scans_in", r.counts.scans),
        kv("prior_maps_in", r.counts.prior_maps),
        kv("undecodable", r.counts.undecodable),
        kv("prior_map_parts_dropped", r.counts.map_parts_dropped),
        kv("localiser_map", active.in_force),
        kv("localiser_map_landmarks", active.landmarks),
        kv("localiser_maps_in", r.counts.localiser_maps),
        kv(
            "localiser_map_parts_dropped",
            r.counts.localiser_map_parts_dropped,
        ),
        kv(
            "localiser_map_unknown_ids",
            r.counts.localiser_map_unknown_ids,
        ),
        kv(
            "sessions_without_localiser_map",
            active.sessions_without_map,
        ),
        kv(
            "model_age_s",
            r.last_refit.map_or("none".into(), |t| {
                format!("{:.0}", t.elapsed().as_secs_f64())
            }),
        ),
    ];
    for (key, q) in [("scan_latency_p50_ms", 0.5), ("scan_latency_p99_ms", 0.99)] {
        let value = percentile(&r.measured.latencies, q);
        values.push(kv(
            key,
            value.map_or("none".into(), |s| format!("{:.3}", s * 1e3)),
        ));
    }
    for b in r.backlogs {
        let name = b.kind.name();
        values.push(kv(format!("queue_fill.{name}"), format!("{:.4}", b.fill())));
        values.push(kv(format!("queue_queued.{name}"), b.queued()));
        values.push(kv(format!("queue_peak.{name}"), b.peak()));
        let headroom = r.measured.headroom_s(b, r.dds_depth);
        values.push(kv(
            format!("queue_headroom_s.{name}"),
            headroom.map_or("none".into(), |s| format!("{s:.1}")),
        ));
    }
    let mut drops = core.quality_total().clone();
    if let Some((_, q)) = core.session_quality() {
        drops.add(&q);
    }
    let mut dropped = 0;
    for (reason, count) in drops.reasons() {
        if reason != "out_of_order" && reason != "time_jump_back" {
            dropped += count;
        }
        values.push(kv(format!("drops.{reason}"), count));
    }
    let mut message = format!(
        "{} sessions; {dropped} messages dropped",
        core.session_count()
    );
    let (mut cap_bound, mut vanished_over_cap) = (false, false);
    if let Some((decisions, report)) = r.selection {
        cap_bound = report.cap.is_some();
        vanished_over_cap = report.vanished_over_cap;
        selection_values(&mut values, &mut message, decisions, report);
    }
    let warn = dropped > 0
        || r.counts.undecodable > 0
        || r.counts.localiser_map_unknown_ids > 0
        || active.sessions_without_map > 0
        || cap_bound;
    DiagnosticStatus {
        level: pipeline_level(warn, vanished_over_cap),
        name: "map_scorer: pipeline".into(),
        message,
        hardware_id: "map_scorer".into(),
        values,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_vanished_city_is_an_error_and_its_figures_are_reported() {
        assert_eq!(pipeline_level(false, false), DiagnosticStatus::OK);
        assert_eq!(pipeline_level(true, false), DiagnosticStatus::WARN);
        assert_eq!(pipeline_level(true, true), DiagnosticStatus::ERROR);
        assert_eq!(pipeline_level(false, true), DiagnosticStatus::ERROR);
        let report = SelectionReport {
            vanished: 600,
            vanished_over_cap: true,
            ..Default::default()
        };
        let (mut values, mut message) = (Vec::new(), String::new());
        selection_values(&mut values, &mut message, &[], &report);
        assert!(values
            .iter()
            .any(|kv| kv.key == "selection.vanished" && kv.value == "600"));
        assert!(message.contains("wrong map"), "{message}");
    }
}
