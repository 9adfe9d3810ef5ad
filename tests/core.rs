//! The scoring core against hand-computed geometry, and its guarantees: order independence
//! inside the reorder horizon, mergeable sessions, and bad input counted, never fatal.

use map_scorer::core::*;
use proptest::prelude::*;
use std::f64::consts::PI;

const MS: i64 = 1_000_000;
const S: i64 = 1_000_000_000;

fn pole(id: u64, x: f64, y: f64) -> PriorLandmark {
    PriorLandmark {
        id,
        class: LandmarkClass::Pole,
        position: [x, y, 0.0],
    }
}

fn pose(stamp: i64, x: f64, y: f64) -> Pose {
    Pose {
        stamp,
        x,
        y,
        yaw: 0.0,
        covariance: None,
    }
}

fn scan(stamp: i64, ids: &[u64]) -> Scan {
    Scan {
        stamp,
        matches: ids
            .iter()
            .map(|&landmark_id| Match {
                landmark_id,
                observed: [1.0, 2.0, 0.0],
            })
            .collect(),
        sensor: 0,
        detections: Vec::new(),
        frame_only: false,
    }
}

fn core_with(map: &[PriorLandmark]) -> Core {
    let mut core = Core::new(CoreParams::default()).unwrap();
    core.handle_prior_map(map);
    core.set_source("test");
    core
}

fn completed(core: &mut Core) -> SessionRecord {
    core.end_session();
    loop {
        match core.poll_output() {
            Some(CoreOutput::SessionCompleted(record)) => return record,
            Some(_) => continue,
            None => panic!("no session completed"),
        }
    }
}

fn row(core: &Core, id: u64) -> LandmarkPredictors {
    *core
        .predictors(Sessions::Completed)
        .iter()
        .find(|r| r.id == id)
        .unwrap()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
}

#[test]
fn a_circle_around_a_landmark_spans_every_bin() {
    // Radius 10 m, one pose and one detection per degree, 0.1 s apart.
    let mut core = core_with(&[pole(1, 0.0, 0.0)]);
    for k in 0..360 {
        let a = (k as f64).to_radians();
        let t = k as i64 * 100 * MS;
        core.handle_pose(pose(t, 10.0 * a.cos(), 10.0 * a.sin()));
        core.handle_scan(scan(t, &[1]));
    }
    let record = completed(&mut core);
    let r = row(&core, 1);
    assert_eq!(r.detections, 360);
    assert_eq!(r.spanned_angle_deg, 360.0);
    // Ml = 360 bins * 10 m * (pi / 180) = 20 pi; Ma = 1/2 * 360 * 100 * (pi/180) = 100 pi.
    assert!(close(r.track_length_m, 20.0 * PI), "{}", r.track_length_m);
    assert!(
        close(r.detection_area_m2, 100.0 * PI),
        "{}",
        r.detection_area_m2
    );
    assert_eq!(r.possible_spanned_angle_deg, 360.0);
    // Driven while observing: the 359 chords of the 360-gon, 2 * 10 * sin(0.5 deg) each
    // (each increment is kept in whole micrometres: 359 roundings of at most 0.5 um).
    let chord = 20.0 * (0.5f64).to_radians().sin();
    assert!(
        (r.distance_observed_m - 359.0 * chord).abs() < 359.0 * 0.5e-6,
        "{}",
        r.distance_observed_m
    );
    assert_eq!((r.sessions_observed, r.sessions_exposed), (1, 1));
    assert_eq!(r.empirical_probability, 1.0);
    assert_eq!(
        r.concentration_ratio, 1.0,
        "no neighbour: the sparsest case"
    );
    assert_eq!(r.cr_x_detections, 360.0);
    assert_eq!(record.counts.matches_used, 360);
    assert_eq!(record.quality, DataQuality::default());
}

#[test]
fn bearings_either_side_of_zero_share_bin_zero() {
    // From the landmark at the origin the vehicle sits at 359.6 and then -0.2 degrees.
    let mut core = core_with(&[pole(1, 0.0, 0.0)]);
    for (k, deg) in [359.6f64, -0.2].iter().enumerate() {
        let t = k as i64 * 100 * MS;
        let a = deg.to_radians();
        core.handle_pose(pose(t, 20.0 * a.cos(), 20.0 * a.sin()));
        core.handle_scan(scan(t, &[1]));
    }
    completed(&mut core);
    let r = row(&core, 1);
    assert_eq!(r.detections, 2);
    assert_eq!(r.spanned_angle_deg, 1.0);
    assert!(close(r.track_length_m, 20.0 * PI / 180.0));
}

#[test]
fn the_same_bin_from_two_ranges_keeps_the_larger_range() {
    let mut core = core_with(&[pole(1, 0.0, 0.0)]);
    core.handle_pose(pose(0, 5.0, 0.0));
    core.handle_scan(scan(0, &[1]));
    core.handle_pose(pose(S, 12.0, 0.0));
    core.handle_scan(scan(S, &[1]));
    completed(&mut core);
    let r = row(&core, 1);
    assert_eq!(r.spanned_angle_deg, 1.0);
    assert!(close(r.track_length_m, 12.0 * PI / 180.0));
    assert!(close(r.detection_area_m2, 0.5 * 144.0 * PI / 180.0));
    // 7 m driven between detections 1 s apart.
    assert!(close(r.distance_observed_m, 7.0));
}

#[test]
fn a_straight_pass_sweeps_the_arc_within_the_radius_whatever_the_trail_spacing() {
    // Landmark at the origin, vehicle along y = -10 from x = -100 to 100. Within 30 m while
    // |x| <= sqrt(800): bearings from atan2(-10, -28.28) = -160.53 deg to -19.47 deg through
    // -90, i.e. bins round(-160.53) = 199 ... round(-19.47) = 341: 143 bins.
    for (spacing, step) in [(0.25, 0.1), (0.25, 1.0), (5.0, 0.5), (20.0, 2.0)] {
        let params = CoreParams {
            trail_spacing_m: spacing,
            ..CoreParams::default()
        };
        let mut core = Core::new(params).unwrap();
        core.handle_prior_map(&[pole(1, 0.0, 0.0), pole(2, 0.0, 500.0)]);
        let n = (200.0 / step) as i64;
        for k in 0..=n {
            core.handle_pose(pose(k * 100 * MS, -100.0 + k as f64 * step, -10.0));
        }
        completed(&mut core);
        let r = row(&core, 1);
        assert_eq!(
            r.possible_spanned_angle_deg, 143.0,
            "spacing {spacing}, step {step}"
        );
        assert_eq!(r.detections, 0);
        assert_eq!((r.sessions_observed, r.sessions_exposed), (0, 1));
        assert_eq!(r.empirical_probability, 0.0, "exposed, never seen");
        // Landmark 2 was never within 30 m: no label at all.
        let far = row(&core, 2);
        assert_eq!(far.sessions_exposed, 0);
        assert!(far.empirical_probability.is_nan());
        assert_eq!(far.possible_spanned_angle_deg, 0.0);
    }
}

#[test]
fn matches_take_the_pose_interpolated_at_their_stamp() {
    // Poses at t=0 (x=0) and t=0.2 s (x=2); a scan at t=0.1 s sees the vehicle at x=1,
    // right below the landmark at (1, 10): bearing -90 deg (bin 270), range 10.
    let mut core = core_with(&[pole(1, 1.0, 10.0)]);
    core.handle_pose(pose(0, 0.0, 0.0));
    core.handle_pose(pose(200 * MS, 2.0, 0.0));
    core.handle_scan(scan(100 * MS, &[1]));
    let record = completed(&mut core);
    let (_, acc) = record.landmarks.iter().find(|(id, _)| *id == 1).unwrap();
    assert_eq!(acc.detected.iter().collect::<Vec<_>>(), vec![(270, 10.0)]);
}

#[test]
fn a_match_with_no_pose_within_the_tolerance_is_dropped_and_counted() {
    let mut core = core_with(&[pole(1, 0.0, 10.0)]);
    core.handle_pose(pose(0, 0.0, 0.0));
    core.handle_pose(pose(500 * MS, 5.0, 0.0));
    core.handle_scan(scan(250 * MS, &[1, 1])); // both poses 0.25 s away > 0.2 s
    core.handle_scan(scan(500 * MS, &[1])); // exactly on a pose: used as it is
    core.handle_scan(scan(3 * S, &[1])); // after the last pose: never bracketed
    let record = completed(&mut core);
    assert_eq!(record.quality.no_pose, 3);
    assert_eq!(record.counts.matches_used, 1);
    assert_eq!(row(&core, 1).detections, 1);
}

#[test]
fn bad_input_is_counted_and_never_corrupts_an_accumulator() {
    let mut core = core_with(&[pole(1, 0.0, 10.0)]);
    core.handle_pose(pose(0, 0.0, 0.0));
    core.handle_pose(Pose {
        yaw: f64::NAN,
        ..pose(50 * MS, 0.5, 0.0)
    });
    core.handle_pose(pose(100 * MS, f64::INFINITY, 0.0));
    core.handle_pose(pose(200 * MS, 2.0, 0.0));
    core.handle_pose(pose(200 * MS, 9.0, 9.0)); // duplicate stamp: the first is kept
    let mut bad = scan(100 * MS, &[1, 99]);
    bad.matches.push(Match {
        landmark_id: 1,
        observed: [f64::NAN, 0.0, 0.0],
    });
    core.handle_scan(bad);
    core.handle_scan(scan(200 * MS, &[]));
    core.handle_scan(scan(200 * MS, &[1])); // duplicate scan stamp
    let record = completed(&mut core);
    let q = &record.quality;
    assert_eq!(q.non_finite, 3, "{q:?}");
    assert_eq!(q.unknown_id, 1, "{q:?}");
    assert_eq!(q.duplicate_stamp, 2, "{q:?}");
    assert_eq!(record.counts.poses_in, 5);
    assert_eq!(record.counts.poses_used, 2);
    let r = row(&core, 1);
    assert_eq!(r.detections, 1);
    assert!(r.track_length_m.is_finite() && r.distance_observed_m.is_finite());
}

#[test]
fn a_pose_gap_splits_sessions_and_a_jump_back_is_counted() {
    let mut core = core_with(&[pole(1, 0.0, 10.0)]);
    for k in 0..10 {
        core.handle_pose(pose(k * S, k as f64, 0.0));
    }
    // 100 s later: a new drive.
    for k in 0..10 {
        core.handle_pose(pose(110 * S + k * S, k as f64, 0.0));
    }
    // Time jumps back by more than the session gap: that session ends, another begins.
    core.handle_pose(pose(40 * S, 0.0, 0.0));
    core.handle_pose(pose(41 * S, 1.0, 0.0));
    core.end_session();
    let mut records = Vec::new();
    while let Some(out) = core.poll_output() {
        match out {
            CoreOutput::SessionCompleted(r) => records.push(r),
            CoreOutput::SessionDiscarded { reason, .. } => panic!("discarded: {reason:?}"),
        }
    }
    assert_eq!(records.len(), 3);
    assert_eq!(records[0].id.first_stamp, 0);
    assert_eq!(records[1].id.first_stamp, 110 * S);
    assert_eq!(
        records[1].quality.time_jump_back, 1,
        "counted by the session it ended"
    );
    assert_eq!(records[2].id.first_stamp, 40 * S);
    assert_eq!(core.session_count(), 3);
}

/// Poses and scans come on different topics: at a gap, the next drive's first scans may
/// overtake its first pose. They belong to the next session, as if they had come in order.
#[test]
fn scans_that_overtake_the_first_pose_after_a_gap_go_to_the_next_session() {
    let map = [pole(1, 5.0, 5.0), pole(2, 6.0, -5.0)];
    let drive = |core: &mut Core, t0: i64, scans_first: usize| {
        let scans: Vec<Scan> = (0..20)
            .map(|k| scan(t0 + k * S / 10 + S / 50, &[1, 2]))
            .collect();
        for s in scans.iter().take(scans_first) {
            core.handle_scan(s.clone());
        }
        for (k, s) in scans.iter().enumerate() {
            core.handle_pose(pose(t0 + k as i64 * S / 10, k as f64 * 0.1, 0.0));
            if k >= scans_first {
                core.handle_scan(s.clone());
            }
        }
    };
    let records = |core: &mut Core| {
        core.end_session();
        let mut out = Vec::new();
        while let Some(o) = core.poll_output() {
            if let CoreOutput::SessionCompleted(r) = o {
                out.push(r);
            }
        }
        out
    };
    let mut in_order = core_with(&map);
    drive(&mut in_order, 0, 0);
    drive(&mut in_order, 1000 * S, 0);
    let want = records(&mut in_order);
    let mut overtaken = core_with(&map);
    drive(&mut overtaken, 0, 0);
    // The second drive's first three scans arrive before its first pose.
    drive(&mut overtaken, 1000 * S, 3);
    let got = records(&mut overtaken);
    assert_eq!(want.len(), 2);
    assert_eq!(got, want);
    // (only the scans after each drive's last pose find none, in order or not)
    assert!(got[0].quality.no_pose <= 2 && got[1].quality.no_pose <= 2);
    assert!(got[1].counts.matches_used >= 30, "{:?}", got[1].counts);
    assert_eq!(got[1].counts.matches_used, want[1].counts.matches_used);
    // Scans ahead of a session that never starts are the ending session's, counted.
    let mut lone = core_with(&map);
    drive(&mut lone, 0, 0);
    lone.handle_scan(scan(5000 * S, &[1]));
    let last = records(&mut lone);
    assert_eq!(last[0].quality.no_pose, want[0].quality.no_pose + 1);
}

#[test]
fn a_looped_bag_is_the_same_session_and_counts_once() {
    let mut core = core_with(&[pole(1, 0.0, 10.0)]);
    for lap in 0..3 {
        for k in 0..100 {
            core.handle_pose(pose(k * S, k as f64, 0.0));
        }
        assert_eq!(core.session_count(), lap.min(1) as u32);
    }
    core.end_session();
    let outputs: Vec<CoreOutput> = std::iter::from_fn(|| core.poll_output()).collect();
    assert!(matches!(outputs[0], CoreOutput::SessionCompleted(_)));
    for later in &outputs[1..] {
        assert!(matches!(
            later,
            CoreOutput::SessionDiscarded {
                reason: DiscardReason::Duplicate(_),
                ..
            }
        ));
    }
    assert_eq!(outputs.len(), 3);
    assert_eq!(core.session_count(), 1);
    // The first lap's session saw the jump back that ended it; the second lap's jump was
    // counted by the discarded duplicate, which adds nothing to the totals.
    assert_eq!(core.quality_total().time_jump_back, 1);
}

#[test]
fn replaying_the_same_session_counts_it_once() {
    let drive = |core: &mut Core| {
        core.set_source("bag_a.mcap");
        for k in 0..20 {
            core.handle_pose(pose(1000 * S + k * 100 * MS, k as f64, 0.0));
            core.handle_scan(scan(1000 * S + k * 100 * MS, &[1]));
        }
        core.end_session()
    };
    let mut core = core_with(&[pole(1, 0.0, 10.0)]);
    assert!(matches!(
        drive(&mut core),
        Some(CoreOutput::SessionCompleted(_))
    ));
    assert!(matches!(
        drive(&mut core),
        Some(CoreOutput::SessionDiscarded {
            reason: DiscardReason::Duplicate(_),
            ..
        })
    ));
    assert_eq!(core.session_count(), 1);
    assert_eq!(row(&core, 1).detections, 20);
}

#[test]
fn a_session_without_a_pose_is_discarded() {
    let mut core = core_with(&[pole(1, 0.0, 10.0)]);
    core.handle_scan(scan(0, &[1]));
    assert!(matches!(
        core.end_session(),
        Some(CoreOutput::SessionDiscarded {
            reason: DiscardReason::NoPose,
            ..
        })
    ));
    assert_eq!(core.session_count(), 0);
}

#[test]
fn labels_by_exposure_or_by_all_sessions() {
    // Session 1 passes landmarks 1 and 2 and sees 1; session 2 passes only landmark 1
    // and sees it.
    let run = |mode: LabelMode| {
        let params = CoreParams {
            label_mode: mode,
            ..CoreParams::default()
        };
        let mut core = Core::new(params).unwrap();
        core.handle_prior_map(&[pole(1, 0.0, 10.0), pole(2, 200.0, 10.0)]);
        core.set_source("one");
        core.handle_scan(scan(0, &[1]));
        for k in 0..=200 {
            core.handle_pose(pose(k * 100 * MS, k as f64, 0.0));
        }
        core.end_session();
        core.set_source("two");
        core.handle_scan(scan(0, &[1]));
        for k in 0..=20 {
            core.handle_pose(pose(k * 100 * MS, k as f64, 0.0));
        }
        core.end_session();
        (row(&core, 1), row(&core, 2))
    };
    let (a, b) = run(LabelMode::Exposed);
    assert_eq!(
        (a.empirical_probability, b.empirical_probability),
        (1.0, 0.0)
    );
    let (a, b) = run(LabelMode::All);
    assert_eq!(
        (a.empirical_probability, b.empirical_probability),
        (1.0, 0.0)
    );
    assert_eq!((b.sessions_observed, b.sessions_exposed), (0, 1));
}

/// A few drives through a small map, as event lists.
fn drives() -> (Vec<PriorLandmark>, Vec<(String, Vec<Event>)>) {
    let map: Vec<PriorLandmark> = (0..30)
        .map(|i| pole(i, (i % 10) as f64 * 12.0, (i / 10) as f64 * 15.0 - 5.0))
        .collect();
    let mut out = Vec::new();
    for d in 0..4u64 {
        let mut events = Vec::new();
        for k in 0..400i64 {
            let t = k * 50 * MS;
            let x = k as f64 * 0.3;
            let y = (k as f64 * 0.05 + d as f64).sin() * 3.0;
            events.push(Event::Pose(Pose {
                stamp: t,
                x,
                y,
                yaw: 0.1 * d as f64,
                covariance: None,
            }));
            if k % 2 == 0 {
                let ids: Vec<u64> = map
                    .iter()
                    .filter(|l| (l.position[0] - x).hypot(l.position[1] - y) < 15.0)
                    .filter(|l| !(l.id + d + k as u64).is_multiple_of(3))
                    .map(|l| l.id)
                    .collect();
                events.push(Event::Scan(scan(t + 7 * MS, &ids)));
            }
        }
        out.push((format!("drive_{d}"), events));
    }
    (map, out)
}

#[derive(Clone, Debug)]
enum Event {
    Pose(Pose),
    Scan(Scan),
}

fn feed(core: &mut Core, source: &str, events: &[Event]) -> SessionRecord {
    core.set_source(source);
    for e in events {
        match e {
            Event::Pose(p) => core.handle_pose(*p),
            Event::Scan(s) => core.handle_scan(s.clone()),
        }
    }
    completed(core)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    /// Messages shuffled within the reorder horizon, and a scan stream lagging the poses by
    /// any amount, give the same session, bit for bit.
    #[test]
    fn arrival_order_inside_the_horizon_does_not_matter(seed in any::<u64>(), scan_lag_s in prop_oneof![Just(0i64), 0i64..40]) {
        let (map, drives) = drives();
        let (source, events) = &drives[1];
        let mut reference = Core::new(CoreParams::default()).unwrap();
        reference.handle_prior_map(&map);
        let expected = feed(&mut reference, source, events);

        // Delay each message by a pseudo-random amount below the horizon (0.9 s), then
        // deliver in the new order: what a DDS graph with two topics might do.
        let mut state = seed | 1;
        let mut keyed: Vec<(i64, usize, Event)> = events.iter().cloned().enumerate().map(|(i, e)| {
            state ^= state << 13; state ^= state >> 7; state ^= state << 17;
            // The scan stream may also lag the pose stream as a whole.
            let stamp = match &e { Event::Pose(p) => p.stamp, Event::Scan(s) => s.stamp + scan_lag_s * S };
            (stamp + (state % 900) as i64 * MS, i, e)
        }).collect();
        keyed.sort_by_key(|(arrival, i, _)| (*arrival, *i));
        let shuffled: Vec<Event> = keyed.into_iter().map(|(_, _, e)| e).collect();
        let mut core = Core::new(CoreParams::default()).unwrap();
        core.handle_prior_map(&map);
        let got = feed(&mut core, source, &shuffled);
        prop_assert_eq!(got.landmarks, expected.landmarks);
        prop_assert_eq!(got.trail, expected.trail);
        prop_assert_eq!(got.distance_m.to_bits(), expected.distance_m.to_bits());
        prop_assert_eq!(got.counts.matches_used, expected.counts.matches_used);
    }

    /// Sessions fed in any order, or each through its own core and merged, give the same
    /// totals.
    #[test]
    fn sessions_merge_in_any_order(order in Just((0..4usize).collect::<Vec<_>>()).prop_shuffle(),
                                   split in 1..4usize) {
        let (map, drives) = drives();
        let mut in_order = Core::new(CoreParams::default()).unwrap();
        in_order.handle_prior_map(&map);
        let mut records = Vec::new();
        for (source, events) in &drives {
            records.push(feed(&mut in_order, source, events));
        }
        let mut shuffled = Core::new(CoreParams::default()).unwrap();
        shuffled.handle_prior_map(&map);
        for &i in &order {
            feed(&mut shuffled, &drives[i].0, &drives[i].1);
        }
        prop_assert_eq!(shuffled.totals(), in_order.totals());

        // Merged from parts: two stores' worth of sessions combined.
        let landmarks = in_order.landmarks().to_vec();
        let (a, b) = records.split_at(split);
        let (part_a, _) = Core::restore(CoreParams::default(), landmarks.clone(), a).unwrap();
        let (part_b, _) = Core::restore(CoreParams::default(), landmarks.clone(), b).unwrap();
        let mut merged = part_a.totals().to_vec();
        for (acc, other) in merged.iter_mut().zip(part_b.totals()) {
            acc.merge(other);
        }
        prop_assert_eq!(&merged[..], in_order.totals());
        let permuted: Vec<SessionRecord> = order.iter().map(|&i| records[i].clone()).collect();
        let (restored, skipped) = Core::restore(CoreParams::default(), landmarks, &permuted).unwrap();
        prop_assert_eq!(skipped, 0);
        prop_assert_eq!(restored.predictors(Sessions::Completed), in_order.predictors(Sessions::Completed));
    }
}

#[test]
fn the_running_session_shows_in_live_predictors_but_not_in_labels() {
    let mut core = core_with(&[pole(1, 0.0, 10.0)]);
    for k in 0..40 {
        core.handle_pose(pose(k * 100 * MS, k as f64 * 0.1, 0.0));
        core.handle_scan(scan(k * 100 * MS, &[1]));
    }
    let live = core.predictors(Sessions::WithRunning);
    assert!(
        live[0].detections > 0 && live[0].detections < 40,
        "{}",
        live[0].detections
    );
    assert!(
        live[0].empirical_probability.is_nan(),
        "no completed session yet"
    );
    assert_eq!(core.predictors(Sessions::Completed)[0].detections, 0);
}

/// Delivers a drive's poses and scans as two streams, the scans arriving `lag` of stamp time
/// after the poses of the same stamp (what a bag played fast over DDS, or a node that falls
/// behind on one reader, produces).
fn with_scan_lag(events: &[Event], lag: i64) -> Vec<Event> {
    let mut keyed: Vec<(i64, usize, Event)> = events
        .iter()
        .cloned()
        .enumerate()
        .map(|(i, e)| match &e {
            Event::Pose(p) => (p.stamp, i, e),
            Event::Scan(s) => (s.stamp + lag, i, e),
        })
        .collect();
    keyed.sort_by_key(|(arrival, i, _)| (*arrival, *i));
    keyed.into_iter().map(|(_, _, e)| e).collect()
}

/// Lagging inputs: a scan stream that lags the pose stream by far more than the reorder
/// horizon (here up to the whole drive) loses nothing and gives the same session, bit for
/// bit.
#[test]
fn a_scan_stream_lagging_the_poses_loses_nothing() {
    let (map, drives) = drives();
    let (source, events) = &drives[2];
    let mut reference = Core::new(CoreParams::default()).unwrap();
    reference.handle_prior_map(&map);
    let expected = feed(&mut reference, source, events);
    assert!(expected.counts.matches_used > 100);
    for lag in [2 * S, 15 * S, 25 * S, 1000 * S] {
        let mut core = Core::new(CoreParams::default()).unwrap();
        core.handle_prior_map(&map);
        let got = feed(&mut core, source, &with_scan_lag(events, lag));
        assert_eq!(got, expected, "scan lag {lag}");
    }
}

/// Lagging inputs: at a session gap the next drive's poses may arrive while the ending
/// drive's scans are still on their way; those scans stay with their session.
#[test]
fn scans_lagging_across_a_session_gap_stay_with_their_session() {
    let (map, drives) = drives();
    let shifted = |events: &[Event], dt: i64| -> Vec<Event> {
        events
            .iter()
            .map(|e| match e {
                Event::Pose(p) => Event::Pose(Pose {
                    stamp: p.stamp + dt,
                    ..*p
                }),
                Event::Scan(s) => Event::Scan(Scan {
                    stamp: s.stamp + dt,
                    matches: s.matches.clone(),
                    sensor: s.sensor,
                    detections: Vec::new(),
                    frame_only: false,
                }),
            })
            .collect()
    };
    // Two drives 1000 s apart, one source (as the node sees them).
    let mut both = drives[0].1.clone();
    both.extend(shifted(&drives[3].1, 1000 * S));
    let run = |events: &[Event]| {
        let mut core = Core::new(CoreParams::default()).unwrap();
        core.handle_prior_map(&map);
        core.set_source("node");
        for e in events {
            match e {
                Event::Pose(p) => core.handle_pose(*p),
                Event::Scan(s) => core.handle_scan(s.clone()),
            }
        }
        core.end_session();
        let out: Vec<CoreOutput> = std::iter::from_fn(|| core.poll_output()).collect();
        (out, core.totals().to_vec())
    };
    let (want, want_totals) = run(&both);
    assert_eq!(want.len(), 2);
    // Every scan arrives 30 s late, and 990 s late: then the second drive's poses all come
    // before the first drive's last scans.
    for lag in [30 * S, 990 * S, 2000 * S] {
        let (got, totals) = run(&with_scan_lag(&both, lag));
        assert_eq!(got, want, "scan lag {lag}");
        assert_eq!(totals, want_totals);
    }
}

/// A scan out of order on its own topic by more than the horizon is dropped as late: the
/// scans after it may already be committed.
#[test]
fn a_scan_late_on_its_own_topic_is_dropped_and_counted() {
    let mut core = core_with(&[pole(1, 0.0, 10.0)]);
    for k in 0..40 {
        core.handle_pose(pose(k * 100 * MS, k as f64 * 0.1, 0.0));
    }
    core.handle_scan(scan(3 * S, &[1]));
    core.handle_scan(scan(2500 * MS, &[1])); // 0.5 s behind the newest scan: in the horizon
    core.handle_scan(scan(1500 * MS, &[1, 1])); // 1.5 s behind: late
    let record = completed(&mut core);
    assert_eq!(record.quality.late_scan, 1);
    assert_eq!(record.quality.no_pose, 2);
    assert_eq!(record.counts.matches_used, 2);
}

/// The idle-gap rule on the adapter's clock, driven by a virtual clock (no DDS): a session
/// ends once no pose has arrived for session_gap_s, whatever the stamps say, and not before.
#[test]
fn a_session_ends_when_no_pose_arrives_for_the_gap_on_the_adapter_clock() {
    let gap = CoreParams::default().session_gap_s as i64 * S;
    let mut core = core_with(&[pole(1, 0.0, 10.0)]);
    assert_eq!(core.poll_timeout(), None, "no session: no deadline");
    // Stamps in one clock domain, arrivals in another (a localiser on its own clock).
    let clock0 = 5_000 * S;
    for k in 0..20 {
        core.handle_tick(clock0 + k * 100 * MS);
        core.handle_pose(pose(k * 100 * MS, k as f64 * 0.1, 0.0));
        core.handle_tick(clock0 + k * 100 * MS + MS);
        core.handle_scan(scan(k * 100 * MS, &[1]));
    }
    let last_pose_at = clock0 + 19 * 100 * MS;
    assert_eq!(core.poll_timeout(), Some(last_pose_at + gap + 1));
    core.handle_tick(last_pose_at + gap);
    assert!(core.in_session(), "exactly the gap is not over it");
    assert!(core.poll_output().is_none());
    // The clock never goes back: an earlier tick changes nothing.
    core.handle_tick(clock0);
    core.handle_tick(core.poll_timeout().unwrap());
    assert!(!core.in_session());
    match core.poll_output() {
        Some(CoreOutput::SessionCompleted(r)) => assert_eq!(r.counts.poses_used, 20),
        other => panic!("{other:?}"),
    }
    assert_eq!(core.poll_timeout(), None);
}

/// A session closing after a pose gap waits for its lagging scans at most session_gap_s of
/// adapter clock.
#[test]
fn a_closing_session_finishes_on_the_clock_when_its_scans_never_come() {
    let gap = CoreParams::default().session_gap_s as i64 * S;
    let mut core = core_with(&[pole(1, 0.0, 10.0)]);
    core.handle_tick(0);
    for k in 0..10 {
        core.handle_pose(pose(k * 100 * MS, k as f64 * 0.1, 0.0));
    }
    core.handle_tick(10 * S);
    core.handle_pose(pose(500 * S, 0.0, 0.0)); // the next drive: the first one closes
    assert!(core.poll_output().is_none(), "closing, not finished");
    core.handle_tick(10 * S + gap / 2);
    core.handle_pose(pose(500 * S + 100 * MS, 0.1, 0.0));
    assert!(core.poll_output().is_none());
    core.handle_tick(10 * S + gap + 1);
    match core.poll_output() {
        Some(CoreOutput::SessionCompleted(r)) => assert_eq!(r.id.first_stamp, 0),
        other => panic!("{other:?}"),
    }
    assert!(core.in_session(), "the second drive runs on");
}

// ---- The localiser's active map (two maps, and the feedback loop) ----

/// A drive past four landmarks along y = 0, each within the trajectory radius; the localiser
/// matches `seen` in every other scan.
fn drive_past(core: &mut Core, source: &str, seen: &[u64], map_at: Option<(usize, ActiveMap)>) {
    core.set_source(source);
    let mut map_at = map_at;
    for k in 0..=800usize {
        if map_at.as_ref().is_some_and(|(at, _)| *at == k) {
            core.handle_active_map(map_at.take().unwrap().1);
        }
        let t = k as i64 * 100 * MS;
        core.handle_pose(pose(t, k as f64 * 0.1, 0.0));
        if k % 2 == 0 {
            core.handle_scan(scan(t, seen));
        }
    }
    if let Some((_, map)) = map_at {
        core.handle_active_map(map);
    }
}

fn four() -> Vec<PriorLandmark> {
    vec![
        pole(1, 10.0, 10.0),
        pole(2, 30.0, 10.0),
        pole(3, 50.0, 10.0),
        pole(4, 70.0, 10.0),
    ]
}

fn entry(record: &SessionRecord, id: u64) -> Option<&LandmarkAccumulator> {
    record
        .landmarks
        .iter()
        .find(|(i, _)| *i == id)
        .map(|(_, a)| a)
}

/// A landmark the localiser has not loaded is neither observed nor missed: the session leaves
/// it out whole (no exposure, no swept bins); the landmarks in its map, and one it matched
/// anyway, count as they would without it, bit for bit.
#[test]
fn a_landmark_outside_the_localiser_map_is_neither_observed_nor_missed() {
    let mut reference = core_with(&four());
    drive_past(&mut reference, "d", &[1, 4], None);
    let want = completed(&mut reference);
    assert!(
        entry(&want, 3).unwrap().possible.count() > 0,
        "3 was passed"
    );

    let mut core = core_with(&four());
    let update = core.handle_active_map(ActiveMap::Ids(vec![2, 1, 99, 1]));
    assert_eq!(
        update,
        ActiveMapUpdate {
            landmarks: 3,
            repeated: 1,
            unknown: 1,
            unknown_examples: vec![99],
            left_out: 2,
        }
    );
    drive_past(&mut core, "d", &[1, 4], None);
    let got = completed(&mut core);
    assert_eq!(
        entry(&got, 3),
        None,
        "not in the localiser's map: no exposure"
    );
    for id in [1, 2, 4] {
        assert_eq!(entry(&got, id), entry(&want, id), "landmark {id}");
    }
    let (missed, matched_anyway) = (row(&core, 2), row(&core, 4));
    assert_eq!((missed.sessions_observed, missed.sessions_exposed), (0, 1));
    assert_eq!(
        (
            matched_anyway.sessions_observed,
            matched_anyway.sessions_exposed
        ),
        (1, 1),
        "matched: evidently in the localiser's map"
    );
    let left_out = row(&core, 3);
    assert_eq!(left_out.sessions_exposed, 0);
    assert_eq!(left_out.possible_spanned_angle_deg, 0.0);
    assert!(left_out.empirical_probability.is_nan());
    assert_eq!(got.trail, want.trail);
    assert_eq!(got.counts, want.counts);
}

/// The union of the maps in force while the session was open: a map that comes mid-session
/// adds its landmarks to the session; the next session has only the newer map.
#[test]
fn a_map_changed_mid_session_counts_both_for_that_session_and_the_newer_after() {
    let mut core = core_with(&four());
    core.handle_active_map(ActiveMap::Ids(vec![1]));
    drive_past(&mut core, "a", &[], Some((400, ActiveMap::Ids(vec![2]))));
    let first = completed(&mut core);
    let ids: Vec<u64> = first.landmarks.iter().map(|(id, _)| *id).collect();
    assert_eq!(ids, vec![1, 2]);
    drive_past(&mut core, "b", &[], None);
    let second = completed(&mut core);
    let ids: Vec<u64> = second.landmarks.iter().map(|(id, _)| *id).collect();
    assert_eq!(ids, vec![2]);
    // Back to the reference map: everything again.
    core.handle_active_map(ActiveMap::Reference);
    drive_past(&mut core, "c", &[], None);
    assert_eq!(completed(&mut core).landmarks.len(), 4);
    assert_eq!(core.active_map_status().in_force, "reference");
}

/// While the localiser's map is awaited, the first one that comes counts from the start of
/// the open session; a session that finishes before any came counts the reference map, and
/// says so.
#[test]
fn an_awaited_map_counts_from_the_session_start_and_none_at_all_is_the_reference_map() {
    let mut reference = core_with(&four());
    drive_past(&mut reference, "d", &[1], None);
    let want = completed(&mut reference);

    let mut core = core_with(&four());
    core.handle_active_map(ActiveMap::Awaited);
    drive_past(&mut core, "d", &[1], None);
    assert_eq!(completed(&mut core), want, "no map came: the reference map");
    assert_eq!(core.active_map_status().sessions_without_map, 1);

    let mut late = core_with(&four());
    late.handle_active_map(ActiveMap::Awaited);
    drive_past(
        &mut late,
        "d",
        &[1],
        Some((700, ActiveMap::Ids(vec![1, 2]))),
    );
    let got = completed(&mut late);
    let ids: Vec<u64> = got.landmarks.iter().map(|(id, _)| *id).collect();
    assert_eq!(ids, vec![1, 2], "the late map counts for the whole session");
    let status = late.active_map_status();
    assert_eq!(
        (
            status.in_force,
            status.landmarks,
            status.sessions_without_map
        ),
        ("localiser", 2, 0)
    );
}

/// The reference map given explicitly (what an empty `localiser_map_topic` means) is today's
/// behaviour, bit for bit, wherever it is given.
#[test]
fn the_reference_map_as_the_active_map_changes_nothing() {
    let (map, drives) = drives();
    let mut plain = Core::new(CoreParams::default()).unwrap();
    plain.handle_prior_map(&map);
    let want = feed(&mut plain, &drives[0].0, &drives[0].1);
    let mut core = Core::new(CoreParams::default()).unwrap();
    core.handle_prior_map(&map);
    core.handle_active_map(ActiveMap::Reference);
    let (head, tail) = drives[0].1.split_at(100);
    core.set_source(&drives[0].0);
    for e in head {
        match e {
            Event::Pose(p) => core.handle_pose(*p),
            Event::Scan(s) => core.handle_scan(s.clone()),
        }
    }
    // A smaller map mid-session, then the reference map again: the union is everything.
    core.handle_active_map(ActiveMap::Ids(vec![0, 1]));
    core.handle_active_map(ActiveMap::Reference);
    let got = feed(&mut core, &drives[0].0, tail);
    assert_eq!(got, want);
    assert_eq!(core.totals(), plain.totals());
}

/// Live predictors leave out what the running session would not count.
#[test]
fn live_predictors_leave_out_landmarks_outside_the_localiser_map() {
    let mut core = core_with(&four());
    core.handle_active_map(ActiveMap::Ids(vec![1, 2]));
    drive_past(&mut core, "d", &[1], None);
    let live = core.predictors(Sessions::WithRunning);
    let by_id = |id: u64| live.iter().find(|r| r.id == id).unwrap();
    assert!(by_id(2).possible_spanned_angle_deg > 0.0);
    assert_eq!(by_id(3).possible_spanned_angle_deg, 0.0);
}

/// A map that arrives while a session is closing (ended by a pose gap, waiting for its
/// lagging scans) still counts for it: it is open until it finishes.
#[test]
fn a_map_reaching_a_closing_session_counts_for_it() {
    let mut core = core_with(&four());
    core.handle_active_map(ActiveMap::Awaited);
    for k in 0..=800i64 {
        core.handle_pose(pose(k * 100 * MS, k as f64 * 0.1, 0.0));
    }
    core.handle_pose(pose(1000 * S, 0.0, 0.0)); // the next drive: the first one closes
    core.handle_active_map(ActiveMap::Ids(vec![4]));
    core.end_session();
    let records: Vec<SessionRecord> = std::iter::from_fn(|| core.poll_output())
        .filter_map(|o| match o {
            CoreOutput::SessionCompleted(r) => Some(r),
            _ => None,
        })
        .collect();
    assert_eq!(records.len(), 2);
    let ids: Vec<u64> = records[0].landmarks.iter().map(|(id, _)| *id).collect();
    assert_eq!(ids, vec![4]);
    assert_eq!(core.active_map_status().sessions_without_map, 0);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    /// Where the localiser's map arrives within a session (while it is awaited, or replacing
    /// the map of an earlier session before this one started), and how the poses and scans
    /// around it are ordered within the horizon, never changes the session: a bag that
    /// recorded the latched map mid-drive gives what a live node that got it first gives.
    #[test]
    fn where_the_localiser_map_arrives_within_a_session_does_not_matter(
        at in 0usize..=600, seed in any::<u64>(), keep in 2u64..5,
    ) {
        let (map, drives) = drives();
        let (source, events) = &drives[1];
        let ids: Vec<u64> = map.iter().map(|l| l.id).filter(|id| id % keep == 0).collect();
        let mut first = Core::new(CoreParams::default()).unwrap();
        first.handle_prior_map(&map);
        first.handle_active_map(ActiveMap::Ids(ids.clone()));
        let expected = feed(&mut first, source, events);
        prop_assert!(expected.landmarks.len() < map.len());

        let mut state = seed | 1;
        let mut keyed: Vec<(i64, usize, Event)> = events.iter().cloned().enumerate().map(|(i, e)| {
            state ^= state << 13; state ^= state >> 7; state ^= state << 17;
            let stamp = match &e { Event::Pose(p) => p.stamp, Event::Scan(s) => s.stamp };
            (stamp + (state % 900) as i64 * MS, i, e)
        }).collect();
        keyed.sort_by_key(|(arrival, i, _)| (*arrival, *i));
        let shuffled: Vec<Event> = keyed.into_iter().map(|(_, _, e)| e).collect();
        let at = at.min(shuffled.len());
        let mut core = Core::new(CoreParams::default()).unwrap();
        core.handle_prior_map(&map);
        core.handle_active_map(ActiveMap::Awaited);
        core.set_source(source);
        for (k, e) in shuffled.iter().enumerate() {
            if k == at {
                core.handle_active_map(ActiveMap::Ids(ids.clone()));
            }
            match e {
                Event::Pose(p) => core.handle_pose(*p),
                Event::Scan(s) => core.handle_scan(s.clone()),
            }
        }
        if at == shuffled.len() {
            core.handle_active_map(ActiveMap::Ids(ids.clone()));
        }
        let got = completed(&mut core);
        prop_assert_eq!(got.landmarks, expected.landmarks);
        prop_assert_eq!(core.totals(), first.totals());
    }
}

/// A core with the given sensors (mount given), no map yet.
fn core_with_sensors(map: &[PriorLandmark], sensors: Vec<SensorModel>) -> Core {
    let mut core = Core::new(CoreParams {
        sensors,
        ..CoreParams::default()
    })
    .unwrap();
    core.handle_prior_map(map);
    core.set_source("test");
    core
}

/// A forward camera: 90 degrees, 10 m, mounted 1.5 m ahead of the vehicle's origin.
fn camera() -> SensorModel {
    SensorModel {
        fov_deg: 90.0,
        range_m: 10.0,
        mount: Some([1.5, 0.0, 0.0]),
        ..SensorModel::named("camera")
    }
}

/// One drive along +x from x = 0 to 50 m at 1 m/s, poses and empty scans at 10 Hz; the
/// landmark ids the scans match at each pose x (metres) given by `matched`.
fn drive_east(core: &mut Core, matched: impl Fn(f64) -> Vec<u64>) -> SessionRecord {
    for k in 0..=500 {
        let x = k as f64 * 0.1;
        core.handle_pose(pose(k * 100 * MS, x, 0.0));
        let mut s = scan(k * 100 * MS, &matched(x));
        s.sensor = 0;
        core.handle_scan(s);
    }
    completed(core)
}

fn evidence(record: &SessionRecord, id: u64) -> Option<(u32, u32)> {
    record
        .evidence
        .iter()
        .find(|(i, ..)| *i == id)
        .map(|&(_, reach, matched)| (reach, matched))
}

#[test]
fn a_sensors_footprint_decides_what_each_scan_could_have_seen() {
    // 1: beside the road ahead (25, 2); 2: 20 m to the side (25, -20), within the 30 m
    // radius, never within the camera's 10 m; 3: at (-5, 0), behind the start.
    let map = [pole(1, 25.0, 2.0), pole(2, 25.0, -20.0), pole(3, -5.0, 0.0)];
    let none = |_: f64| Vec::new();
    let legacy = drive_east(&mut core_with(&map), none);
    let with_camera = drive_east(&mut core_with_sensors(&map, vec![camera()]), none);
    // Without sensors every scan within 30 m counts: all three are in reach and exposed.
    for id in [1, 2, 3] {
        assert!(evidence(&legacy, id).unwrap().0 > 0, "{id}");
        assert_eq!(entry(&legacy, id).unwrap().sessions_exposed, 1, "{id}");
    }
    // With the camera: landmark 1 is in view from the scans whose camera (x + 1.5) is
    // 2 to 10 m short of it within 45 degrees: x + 1.5 in [25 - sqrt(100 - 4), 23], so about
    // 76 scans of 0.1 m; never once the vehicle has passed it.
    let (reach, matched) = evidence(&with_camera, 1).unwrap();
    let expected = (0..=500)
        .map(|k| k as f64 * 0.1 + 1.5)
        .filter(|c| {
            let (dx, dy) = (25.0 - c, 2.0f64);
            dx.hypot(dy) <= 10.0 && dy.atan2(dx).abs() <= std::f64::consts::FRAC_PI_4
        })
        .count() as u32;
    assert_eq!((reach, matched), (expected, 0));
    assert!((70..=80).contains(&reach), "{reach}");
    assert_eq!(entry(&with_camera, 1).unwrap().sessions_exposed, 1);
    // 2 and 3 were never in view: no evidence, not exposed (so not in the record at all).
    for id in [2, 3] {
        assert_eq!(evidence(&with_camera, id), None, "{id}");
        assert!(entry(&with_camera, id).is_none(), "{id}");
    }
}

#[test]
fn the_possible_spanned_angle_counts_only_the_bearings_a_sensor_faced() {
    let map = [pole(1, 25.0, 2.0)];
    let seen = |x: f64| {
        if (14.0..22.0).contains(&x) {
            vec![1]
        } else {
            Vec::new()
        }
    };
    let legacy = drive_east(&mut core_with(&map), seen);
    let with_camera = drive_east(&mut core_with_sensors(&map, vec![camera()]), seen);
    let possible = |r: &SessionRecord| entry(r, 1).unwrap().possible.count();
    // Without sensors the trail sweeps the bearings from x = 0 to 50 around the landmark
    // (nearly a half circle); the camera faced it only while approaching within 10 m.
    let (all, faced) = (possible(&legacy), possible(&with_camera));
    assert!(all > 150 && faced < 30 && faced > 5, "{all} {faced}");
    // Matches count as detections and exposure either way.
    for r in [&legacy, &with_camera] {
        let a = entry(r, 1).unwrap();
        assert_eq!(
            (a.detections, a.sessions_observed, a.sessions_exposed),
            (80, 1, 1)
        );
    }
    // A match counts as persistence evidence only inside the footprint.
    let (reach, matched) = evidence(&with_camera, 1).unwrap();
    assert!(matched <= reach && matched > 0, "{reach} {matched}");
}

#[test]
fn with_no_sensors_a_scans_sensor_index_is_ignored() {
    let map = [pole(1, 25.0, 2.0), pole(2, 25.0, -20.0)];
    let plain = drive_east(&mut core_with(&map), |_| vec![1]);
    let mut core = core_with(&map);
    for k in 0..=500 {
        let x = k as f64 * 0.1;
        core.handle_pose(pose(k * 100 * MS, x, 0.0));
        let mut s = scan(k * 100 * MS, &[1]);
        s.sensor = 3;
        core.handle_scan(s);
    }
    assert_eq!(completed(&mut core), plain);
}
