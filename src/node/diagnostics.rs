//! /diagnostics: what the node reports once a second (diagnostic_msgs/DiagnosticArray, one
//! status "map_scorer: pipeline"): sessions, intake and drops, the model's age, how long
//! scans wait before the core takes them, and per input how full its backlog is and how
//! much further the node could fall behind before anything could be lost; the selection
//! (decisions, and when the drop cap or the coverage floor bound).
//!
//! The counters are totals since the node started; the level is about now. It is decided
//! over the last `diagnostics_window_s` of the running session (one late pose months ago
//! must not hold the node at WARN), in this order: ERROR without a prior map, or when more
//! than max_drop_fraction of the map is judged vanished; STALE while subscribed and no input
//! has come for `session_gap_s`; WARN when the window's dropped fraction exceeds
//! `diagnostics_drop_warn`; OK otherwise. launch_notes/README.md, "Diagnostics", lists the keys.

use super::work::Backlog;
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
    /// Cumulative (messages in, dropped) at each tick of the running session, oldest first,
    /// reaching back one sample past the window (the baseline of the differences).
    window: VecDeque<(Instant, u64, u64)>,
    /// The session the window's samples belong to (its number), None while idle.
    window_session: Option<u32>,
}

/// Messages in and dropped over the diagnostics window.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Window {
    /// Inputs that arrived in the window (poses, scans, undecodable messages).
    pub messages: u64,
    /// Of them, dropped (by the core's rules, or undecodable).
    pub dropped: u64,
}

impl Window {
    /// dropped / messages (0 without messages).
    pub fn dropped_fraction(&self) -> f64 {
        if self.messages == 0 {
            0.0
        } else {
            self.dropped as f64 / self.messages as f64
        }
    }
}

/// Inputs measured (the slots of [`slot`]).
const INPUTS: usize = 6;

fn slot(kind: InputKind) -> usize {
    match kind {
        InputKind::Pose => 0,
        // One scan input is read: the localiser's matches or the raw detections.
        InputKind::Matches | InputKind::Detections => 1,
        InputKind::PriorMap => 2,
        InputKind::LocaliserMap => 3,
        InputKind::Tf => 4,
        InputKind::TfStatic => 5,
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
            window: VecDeque::new(),
            window_session: None,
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

    /// Records the cumulative counts at a tick of `session` (None: no session is open, and
    /// the window is empty) and returns the window's figures over the last `span`.
    pub fn update_window(
        &mut self,
        now: Instant,
        session: Option<u32>,
        (messages, dropped): (u64, u64),
        span: Duration,
    ) -> Window {
        if session != self.window_session || session.is_none() {
            self.window.clear();
            self.window_session = session;
        }
        if session.is_none() {
            return Window::default();
        }
        self.window.push_back((now, messages, dropped));
        // Keep the newest sample at or before the window's start as the baseline.
        while self.window.len() > 2 && now.saturating_duration_since(self.window[1].0) >= span {
            self.window.pop_front();
        }
        let (_, m0, d0) = self.window[0];
        Window {
            messages: messages.saturating_sub(m0),
            dropped: dropped.saturating_sub(d0),
        }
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
    /// The window's figures ([`Measurements::update_window`]) and its length.
    pub window: Window,
    /// ...
    pub window_s: f64,
    /// `diagnostics_drop_warn`.
    pub drop_warn: f64,
    /// While subscribed: how long since the last input (or since subscribing), and after how
    /// long that is STALE (`session_gap_s`). None while not subscribed.
    pub input_age: Option<(Duration, Duration)>,
    /// Publishers of the inputs whose QoS the readers cannot match.
    pub incompatible_qos: u64,
}

/// The inputs' cumulative (messages, dropped) for the window: what the level is about.
pub fn window_counts(core: &Core, counts: &InputCounts) -> (u64, u64) {
    let mut drops = core.quality_total().clone();
    if let Some((_, q)) = core.session_quality() {
        drops.add(&q);
    }
    let dropped: u64 = drops
        .reasons()
        .into_iter()
        .filter(|(reason, _)| !is_reorder(reason))
        .map(|(_, count)| count)
        .sum();
    // A scan of no configured sensor, or one whose transforms never came, arrived and was
    // dropped before the core saw it.
    let before_core = counts.undecodable + counts.unknown_sensor + counts.no_transform;
    (
        counts.poses + counts.scans + before_core,
        dropped + before_core,
    )
}

/// Reordered (but kept) inputs: counted, not dropped.
fn is_reorder(reason: &str) -> bool {
    reason == "out_of_order" || reason == "time_jump_back"
}

fn kv(key: impl Into<String>, value: impl ToString) -> KeyValue {
    KeyValue {
        key: key.into(),
        value: value.to_string(),
    }
}

/// What decides the level (see the module doc).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Condition {
    no_prior_map: bool,
    /// More than max_drop_fraction of the map judged vanished (a wrong map or frame is
    /// likelier than a vanished city).
    vanished_over_cap: bool,
    stale: bool,
    /// The window's dropped fraction exceeds diagnostics_drop_warn.
    dropping: bool,
    /// A publisher of an input offers QoS its reader cannot match.
    incompatible_qos: bool,
}

fn pipeline_level(c: Condition) -> u8 {
    if c.no_prior_map || c.vanished_over_cap {
        DiagnosticStatus::ERROR
    } else if c.stale {
        DiagnosticStatus::STALE
    } else if c.dropping || c.incompatible_qos {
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

/// The node's own association (`association_source: detections`): what came in, what a
/// landmark took, what none did (the raw material of new landmarks), what was not finite.
fn association_values(values: &mut Vec<KeyValue>, r: &Report) {
    if r.core.params().association_source != crate::core::AssociationSource::Detections {
        return;
    }
    let tally = r.core.association_tally();
    values.push(kv("detections_in", r.counts.detections));
    values.push(kv("detections_associated", tally.associated));
    values.push(kv("detections_unassociated", tally.unassociated));
    values.push(kv("detections_non_finite", tally.non_finite));
}

/// The scans' latency and each input's backlog (fill, queued, peak, headroom).
fn intake_values(values: &mut Vec<KeyValue>, r: &Report) {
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
        kv(
            "association_source",
            core.params().association_source.name(),
        ),
        kv("undecodable", r.counts.undecodable),
        kv("unknown_sensor", r.counts.unknown_sensor),
        kv("transforms_in", r.counts.transforms),
        kv("transforms_dropped", r.counts.transforms_dropped),
        kv("no_transform", r.counts.no_transform),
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
    association_values(&mut values, r);
    intake_values(&mut values, r);
    let mut drops = core.quality_total().clone();
    if let Some((_, q)) = core.session_quality() {
        drops.add(&q);
    }
    let mut dropped = 0;
    for (reason, count) in drops.reasons() {
        if !is_reorder(reason) {
            dropped += count;
        }
        values.push(kv(format!("drops.{reason}"), count));
    }
    let w = r.window;
    let mut condition = Condition {
        no_prior_map: core.landmarks().is_empty(),
        stale: r.input_age.is_some_and(|(age, after)| age >= after),
        dropping: w.dropped_fraction() > r.drop_warn,
        incompatible_qos: r.incompatible_qos > 0,
        ..Condition::default()
    };
    values.push(kv("incompatible_qos_publishers", r.incompatible_qos));
    values.push(kv("window_s", format!("{:.0}", r.window_s)));
    values.push(kv("window.messages_in", w.messages));
    values.push(kv("window.dropped", w.dropped));
    values.push(kv(
        "window.dropped_fraction",
        format!("{:.4}", w.dropped_fraction()),
    ));
    values.push(kv(
        "input_age_s",
        r.input_age.map_or("none".into(), |(age, _)| {
            format!("{:.1}", age.as_secs_f64())
        }),
    ));
    let mut message = format!(
        "{} sessions; {dropped} messages dropped; {} of {} in the last {:.0} s",
        core.session_count(),
        w.dropped,
        w.messages,
        r.window_s
    );
    if condition.no_prior_map {
        message.push_str("; no prior map yet: nothing to score");
    }
    if condition.stale {
        message.push_str("; no input for session_gap_s");
    }
    if condition.incompatible_qos {
        message.push_str(&format!(
            "; {} publisher(s) of the inputs offer QoS the node's readers cannot match (see the log)",
            r.incompatible_qos
        ));
    }
    if let Some((decisions, report)) = r.selection {
        condition.vanished_over_cap = report.vanished_over_cap;
        selection_values(&mut values, &mut message, decisions, report);
    }
    DiagnosticStatus {
        level: pipeline_level(condition),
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
        let c = Condition::default();
        assert_eq!(pipeline_level(c), DiagnosticStatus::OK);
        let dropping = Condition {
            dropping: true,
            ..c
        };
        assert_eq!(pipeline_level(dropping), DiagnosticStatus::WARN);
        let stale = Condition {
            stale: true,
            ..dropping
        };
        assert_eq!(pipeline_level(stale), DiagnosticStatus::STALE);
        for error in [
            Condition {
                vanished_over_cap: true,
                ..stale
            },
            Condition {
                no_prior_map: true,
                ..c
            },
        ] {
            assert_eq!(pipeline_level(error), DiagnosticStatus::ERROR);
        }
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

    #[test]
    fn the_window_sees_only_recent_drops_of_the_running_session() {
        let mut m = Measurements::default();
        let t0 = Instant::now();
        let at = |s: u64| t0 + Duration::from_secs(s);
        let span = Duration::from_secs(60);
        // Idle: nothing.
        assert_eq!(
            m.update_window(at(0), None, (10, 5), span),
            Window::default()
        );
        // Session 3 opens; 5 drops happened before it (another session): not counted.
        assert_eq!(m.update_window(at(1), Some(3), (10, 5), span).dropped, 0);
        let w = m.update_window(at(2), Some(3), (110, 6), span);
        assert_eq!((w.messages, w.dropped), (100, 1));
        assert!((w.dropped_fraction() - 0.01).abs() < 1e-12);
        // Sixty seconds of clean input: the drop leaves the window.
        let mut w = Window::default();
        for s in 3..=70 {
            w = m.update_window(at(s), Some(3), (110 + 10 * (s - 2), 6), span);
        }
        assert_eq!(w.dropped, 0);
        assert_eq!(w.messages, 600);
        // A new session starts a new window.
        let w = m.update_window(at(71), Some(4), (800, 9), span);
        assert_eq!((w.messages, w.dropped), (0, 0));
        assert_eq!(Window::default().dropped_fraction(), 0.0);
    }
}
