//! What a publication costs the node before anything reaches DDS: selecting by drop fraction
//! and cutting the scored map, the pruned map and the markers into parts, on 10k and 100k
//! landmarks. `cargo bench --bench outputs`.

use map_scorer::core::{LandmarkClass, LandmarkPredictors};
use map_scorer::model::FittedScore;
use map_scorer::model::ModelParams;
use map_scorer::msgs::RosMessage;
use map_scorer::outputs;
use map_scorer::pipeline::{reselect, ModelSummary, ScoredTable, SelectionInputs};
use map_scorer::selection::coverage::TrailCells;
use map_scorer::selection::modes::PruneMode;
use map_scorer::selection::policy::SelectionInForce;
use map_scorer::selection::Decision;
use std::time::Instant;

fn snapshot(n: usize) -> ScoredTable {
    let side = (n as f64).sqrt().ceil() as usize;
    let rows: Vec<LandmarkPredictors> = (0..n)
        .map(|i| LandmarkPredictors {
            id: i as u64,
            class: if i % 3 == 0 {
                LandmarkClass::Corner
            } else {
                LandmarkClass::Pole
            },
            position: [(i % side) as f64 * 4.0, (i / side) as f64 * 4.0, 1.0],
            in_latest_map: true,
            detections: (i % 97) as u64,
            spanned_angle_deg: 12.0,
            track_length_m: 3.0,
            detection_area_m2: 20.0,
            possible_spanned_angle_deg: 90.0,
            concentration_ratio: 0.2,
            cr_x_detections: 0.2 * (i % 97) as f64,
            distance_observed_m: 30.0,
            sessions_observed: 2,
            sessions_exposed: 3,
            empirical_probability: 2.0 / 3.0,
        })
        .collect();
    ScoredTable {
        scores: (0..n)
            .map(|i| ((i * 7919) % 1000) as f64 / 1000.0)
            .collect(),
        kept: vec![true; n],
        decisions: vec![Decision::KeptScore; n],
        persistence: vec![map_scorer::model::persistence::Persistence::NONE; n],
        selection: Default::default(),
        fitted_model: true,
        summary: ModelSummary {
            session_count: 3,
            predictor_names: vec!["detections".into()],
            coefficients: vec![0.1],
            intercept: 0.5,
            alpha: 0.5,
            lambda: 0.01,
            r_squared: 0.8,
            threshold: Some(0.2),
            selection: String::new(),
            ignored_peaks: Vec::new(),
            labelled: n,
            warnings: Vec::new(),
        },
        fitted: FittedScore {
            predictors: Vec::new(),
            mean: Vec::new(),
            std: Vec::new(),
            fit: None,
            label_mean: 0.5,
        },
        rows,
    }
}

fn main() {
    for n in [10_000usize, 100_000] {
        let s = snapshot(n);
        let policy = SelectionInForce {
            mode: PruneMode::DropFraction(0.3),
            ..Default::default()
        };
        let trail = TrailCells::default();
        let coverage = SelectionInputs {
            trail: &trail,
            can_cover: vec![true; n],
            persistence: vec![map_scorer::model::persistence::Persistence::NONE; n],
        };
        let params = ModelParams::default();
        let reps = if n > 50_000 { 5 } else { 20 };
        let (mut t_select, mut t_order, mut t_scored, mut t_pruned, mut t_markers, mut t_cdr) =
            (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let mut parts = (0, 0, 0);
        for _ in 0..reps {
            let t = Instant::now();
            let s = reselect(&s, &params, &policy, &coverage).unwrap();
            t_select += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let order = outputs::tile_order(&s);
            t_order += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let scored = outputs::scored_map_parts(&s, 0, "map", &order, 32768);
            t_scored += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let pruned = outputs::pruned_map_parts(&s, 0, "map", &order, 32768);
            t_pruned += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let markers = outputs::marker_parts(&s, 0, "map", 2000, &order, 32768);
            t_markers += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let bytes: usize = scored.iter().map(|m| m.to_cdr().len()).sum::<usize>()
                + pruned.iter().map(|m| m.to_cdr().len()).sum::<usize>()
                + markers.iter().map(|m| m.to_cdr().len()).sum::<usize>();
            t_cdr += t.elapsed().as_secs_f64();
            std::hint::black_box(bytes);
            parts = (scored.len(), pruned.len(), markers.len());
        }
        let ms = |t: f64| t / reps as f64 * 1e3;
        println!(
            "{n} landmarks: select {:.1} ms, tile order {:.1} ms, scored parts {:.1} ms ({} parts), pruned {:.1} ms ({}), markers {:.1} ms ({}), CDR of all {:.1} ms",
            ms(t_select),
            ms(t_order),
            ms(t_scored),
            parts.0,
            ms(t_pruned),
            parts.1,
            ms(t_markers),
            parts.2,
            ms(t_cdr)
        );
    }
}
