//! The evaluation's data association per scan: ~100 detections against a 2,000-landmark map,
//! the cost the `map` association mode adds to every scan of every filter run of a sweep.
//! `cargo bench --bench association`.
//!
//! Scenario: 2,000 landmarks (poles and corners, 1 in 10 unknown) uniform over 240 m x
//! 240 m, so ~100 lie within the detector's 30 m of a pose near the centre; 200 scans from
//! poses scattered over the central 40 m x 40 m, each detecting every landmark within 30 m
//! with range noise 0.1 m and bearing noise 0.5 deg, plus 10 clutter detections. The filter
//! is the evaluation's, predicted 1 s from its starting uncertainty (a healthy filter,
//! sigma ~0.15 m), and again 10 s (a blurred one, sigma ~0.5 m and yaw ~2 deg: larger
//! gates, larger components of the gated graph).

use map_scorer::core::LandmarkClass;
use map_scorer::eval::association::{associate, Candidates, Detection};
use map_scorer::eval::ekf::{Ekf, EkfParams};
use map_scorer::rng::Rng;
use std::hint::black_box;
use std::time::Instant;

const LANDMARKS: usize = 2_000;
const SIDE_M: f64 = 240.0;
const SCANS: usize = 200;
const RANGE_M: f64 = 30.0;
const CLUTTER: usize = 10;
const ROUNDS: usize = 10;

struct Scan {
    ekf: Ekf,
    detections: Vec<Detection>,
}

fn class(rng: &mut Rng) -> LandmarkClass {
    match (rng.uniform() * 10.0) as u32 {
        0 => LandmarkClass::Unknown,
        1..=5 => LandmarkClass::Pole,
        _ => LandmarkClass::Corner,
    }
}

fn scans(positions: &[[f64; 2]], classes: &[LandmarkClass], predict_s: f64) -> Vec<Scan> {
    let mut rng = Rng::new(2);
    let params = EkfParams::default();
    (0..SCANS)
        .map(|_| {
            let c = SIDE_M / 2.0;
            let pose = [
                c + rng.range(-20.0, 20.0),
                c + rng.range(-20.0, 20.0),
                rng.range(-3.1, 3.1),
            ];
            // The filter's state: the true pose, its covariance grown by `predict_s` of
            // driving without updates (the motion itself is undone so the pose stays).
            let mut ekf = Ekf::new(pose, params);
            ekf.predict(0.0, 0.0, predict_s);
            ekf.x = pose.into();
            let mut detections: Vec<Detection> = positions
                .iter()
                .zip(classes)
                .filter_map(|(p, class)| {
                    let (dx, dy) = (p[0] - pose[0], p[1] - pose[1]);
                    let r = dx.hypot(dy);
                    (r < RANGE_M).then(|| Detection {
                        class: *class,
                        range: r + rng.gauss(params.range_sd),
                        bearing: dy.atan2(dx) - pose[2] + rng.gauss(params.bearing_sd),
                    })
                })
                .collect();
            detections.extend((0..CLUTTER).map(|_| Detection {
                class: LandmarkClass::Pole,
                range: rng.range(1.0, RANGE_M),
                bearing: rng.range(-3.1, 3.1),
            }));
            Scan { ekf, detections }
        })
        .collect()
}

fn measure(label: &str, candidates: &Candidates, scans: &[Scan], gate: f64) {
    let detections: usize = scans.iter().map(|s| s.detections.len()).sum();
    let sigma: f64 = scans.iter().map(|s| s.ekf.position_sigma()).sum::<f64>() / SCANS as f64;
    let mut pairs = 0usize;
    let mut best = f64::INFINITY;
    for _ in 0..ROUNDS {
        let start = Instant::now();
        pairs = 0;
        for s in scans {
            pairs += black_box(associate(&s.ekf.belief(), &s.detections, candidates, gate))
                .pairs
                .len();
        }
        best = best.min(start.elapsed().as_secs_f64());
    }
    println!(
        "{label}: sigma {sigma:.2} m, {:.1} detections/scan, {:.1} associations/scan: {:.1} us per scan (best of {ROUNDS} rounds of {SCANS} scans)",
        detections as f64 / SCANS as f64,
        pairs as f64 / SCANS as f64,
        best / SCANS as f64 * 1e6
    );
}

fn main() {
    let mut rng = Rng::new(1);
    let positions: Vec<[f64; 2]> = (0..LANDMARKS)
        .map(|_| [rng.range(0.0, SIDE_M), rng.range(0.0, SIDE_M)])
        .collect();
    let classes: Vec<LandmarkClass> = (0..LANDMARKS).map(|_| class(&mut rng)).collect();
    let kept = vec![true; LANDMARKS];
    println!("association benchmark: {LANDMARKS} landmarks over {SIDE_M} m x {SIDE_M} m, {SCANS} scans, detector range {RANGE_M} m, {CLUTTER} clutter/scan");
    let start = Instant::now();
    let candidates = Candidates::new(&positions, &classes, &kept);
    println!(
        "candidates (grid of the kept landmarks, once per filter run): {:.1} us",
        start.elapsed().as_secs_f64() * 1e6
    );
    let gate = EkfParams::default().gate_chi2;
    measure(
        "healthy filter (1 s predicted)",
        &candidates,
        &scans(&positions, &classes, 1.0),
        gate,
    );
    measure(
        "blurred filter (10 s predicted)",
        &candidates,
        &scans(&positions, &classes, 10.0),
        gate,
    );
    let half: Vec<bool> = (0..LANDMARKS).map(|i| i % 2 == 0).collect();
    measure(
        "healthy filter, half the map pruned",
        &Candidates::new(&positions, &classes, &half),
        &scans(&positions, &classes, 1.0),
        gate,
    );
}
