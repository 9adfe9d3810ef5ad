//! How far can a map be pruned before localisation breaks? The paper's evaluation
//! (Berrio et al., Section IV, Fig. "Localisation covariance versus feature drop rate"):
//! drop the lowest-scoring fraction of the map, localise held-out drives with an EKF that
//! uses only the landmarks kept, and record the largest position uncertainty reached.
//!
//! Pure computation: held-out drives come in as [`Drive`]s (events in stamp order, landmark
//! indices into the evaluation map); the CLI reads them from bags. Every scorer ranks the
//! same map: our score, the baseline (distance driven while observing, Dymczyk et al., the
//! paper's comparison) and random orders (averaged over seeds).
//!
//! Two ways to associate, [`AssociationMode`]: `Localiser` updates with the localiser's
//! recorded matches ([`Event::Scan`]: made against the full map with a near-perfect pose,
//! restricted to the kept landmarks), so a stale landmark costs nothing; `Map` associates
//! each scan's raw detections ([`Event::Detections`]) with the kept landmarks from the
//! filter's own predicted estimate ([`association`]), so a pruned map is also judged by the
//! wrong associations it makes or avoids.

pub mod association;
pub mod ekf;

use crate::core::events::LandmarkClass;
use crate::rng::Rng;
use crate::selection::modes::PruneMode;
use association::{associate, AssociationCounts, Candidates, Detection};
use ekf::{Ekf, EkfParams};
use serde::Serialize;

/// One event of a held-out drive.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// Odometry: forward speed (m/s) and yaw rate (rad/s) at time t (seconds).
    Odom {
        /// Seconds.
        t: f64,
        /// m/s.
        v: f64,
        /// rad/s.
        omega: f64,
    },
    /// The matched detections of one scan: (landmark index, range m, bearing rad).
    Scan {
        /// Seconds.
        t: f64,
        /// Observations.
        obs: Vec<(u32, f64, f64)>,
    },
    /// The raw detections of one scan, for [`AssociationMode::Map`].
    Detections {
        /// Seconds.
        t: f64,
        /// Detections in the vehicle frame.
        detections: Vec<Detection>,
        /// Per detection, its true source as an index into the evaluation map (None:
        /// clutter, or an object not in the map); None when the scan has no ground truth.
        /// A list of another length than `detections` counts as no ground truth.
        sources: Option<Vec<Option<u32>>>,
    },
    /// The true position at time t.
    Truth {
        /// Seconds.
        t: f64,
        /// Metres.
        x: f64,
        /// Metres.
        y: f64,
    },
}

impl Event {
    /// The event's time.
    pub fn t(&self) -> f64 {
        match self {
            Event::Odom { t, .. }
            | Event::Scan { t, .. }
            | Event::Detections { t, .. }
            | Event::Truth { t, .. } => *t,
        }
    }
}

/// A held-out drive, ready for the filter.
#[derive(Debug, Clone, PartialEq)]
pub struct Drive {
    /// Its name (the bag's).
    pub name: String,
    /// Where the filter starts: the first ground-truth pose (or the localiser's).
    pub initial: [f64; 3],
    /// Events in time order.
    pub events: Vec<Event>,
    /// Odometry messages left out because their speed or yaw rate was not finite.
    pub non_finite_odometry: usize,
    /// Detections whose range or bearing is not finite: kept in their scan (so the ground
    /// truth's sources stay aligned) and dropped by the association, which counts them per
    /// run too ([`AssociationCounts::non_finite`]); counted here so that the count is known
    /// before any run.
    pub non_finite_detections: usize,
}

impl Drive {
    /// A drive from events in time order, leaving out (and counting) odometry whose speed
    /// or yaw rate is not a finite number: the filter holds the last good odometry instead.
    /// Non-finite detections are counted (see [`Drive::non_finite_detections`]).
    pub fn new(name: String, initial: [f64; 3], events: Vec<Event>) -> Drive {
        let before = events.len();
        let events: Vec<Event> = events
            .into_iter()
            .filter(|e| match e {
                Event::Odom { v, omega, .. } => v.is_finite() && omega.is_finite(),
                _ => true,
            })
            .collect();
        let non_finite_detections = events
            .iter()
            .map(|e| match e {
                Event::Detections { detections, .. } => {
                    detections.iter().filter(|d| !d.is_finite()).count()
                }
                _ => 0,
            })
            .sum();
        Drive {
            name,
            initial,
            non_finite_odometry: before - events.len(),
            non_finite_detections,
            events,
        }
    }
}

/// What one filter run gave.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DriveMetrics {
    /// max over time of sqrt(largest eigenvalue of the 2x2 position covariance), metres.
    pub sigma_max_m: f64,
    /// Position RMSE against the ground truth (NaN without ground truth), metres.
    pub rmse_m: f64,
    /// Largest position error (NaN without ground truth), metres.
    pub max_error_m: f64,
    /// Observations used by the filter.
    pub updates: u64,
    /// Wrong associations over those judged against the ground truth (NaN without ground
    /// truth, and in `Localiser` mode: the recorded matches carry none).
    pub wrong_association_rate: f64,
    /// Detections of kept landmarks left unassociated, over all such detections (NaN
    /// without ground truth).
    pub missed_association_rate: f64,
    /// The association's counts behind the two rates.
    pub association: AssociationCounts,
}

/// Which associations the filter updates with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AssociationMode {
    /// The localiser's recorded matches ([`Event::Scan`]) of the kept landmarks; detections
    /// are ignored. The evaluation as it was before the `Map` mode, unchanged bit for bit.
    #[default]
    Localiser,
    /// The filter's own association of each scan's detections ([`Event::Detections`]) with
    /// the kept landmarks; recorded matches are ignored.
    Map,
}

impl AssociationMode {
    /// Its `--association` spelling.
    pub fn name(self) -> &'static str {
        match self {
            AssociationMode::Localiser => "localiser",
            AssociationMode::Map => "map",
        }
    }

    /// Whether a run in this mode reads `event` at all: an ignored event neither predicts
    /// nor samples sigma_max, so a drive carrying both kinds of scan localises in each mode
    /// exactly as a drive carrying only its own kind.
    pub fn reads(self, event: &Event) -> bool {
        !matches!(
            (self, event),
            (AssociationMode::Localiser, Event::Detections { .. })
                | (AssociationMode::Map, Event::Scan { .. })
        )
    }
}

/// Runs the filter over `drive` with the landmarks `kept` of `map` (indexed like its
/// positions), associating as `mode` says.
///
/// sigma_max is sampled right after every prediction (the peak, just before an update
/// pulls it down) and after every event. A filter whose state or covariance stops being
/// finite (a NaN starting pose, say) has failed: its sigma_max and errors are infinite (the
/// association rates then cover the scans before the failure).
///
/// In `Map` mode a scan is predicted to its stamp, associated as a whole against the kept
/// landmarks from the predicted state (so no pair depends on which others were applied
/// first), and the chosen pairs then update the filter one after the other in detection
/// order, as EKF localisation loops over a scan's features (Thrun et al., Table 7.2). With
/// independent measurement noise, sequential updates equal the stacked update for a linear
/// h; here each later update relinearises at the state the earlier ones left. The update's own gate
/// (the same chi-square) may still refuse a pair once earlier updates moved the state:
/// `updates` counts the pairs applied, the association counts the pairs chosen.
pub fn localise(
    drive: &Drive,
    map: &EvalMap,
    kept: &[bool],
    params: &EkfParams,
    mode: AssociationMode,
) -> DriveMetrics {
    let mut ekf = Ekf::new(drive.initial, *params);
    let mut updates = 0;
    let mut counts = AssociationCounts::default();
    let metrics =
        |(sigma_max_m, rmse_m, max_error_m), updates, counts: AssociationCounts| DriveMetrics {
            sigma_max_m,
            rmse_m,
            max_error_m,
            updates,
            wrong_association_rate: counts.wrong_rate(),
            missed_association_rate: counts.missed_rate(),
            association: counts,
        };
    const BROKEN: (f64, f64, f64) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    if !ekf.is_finite() {
        return metrics(BROKEN, updates, counts);
    }
    // Built once per run: the kept landmarks in a grid.
    let candidates =
        (mode == AssociationMode::Map).then(|| Candidates::new(&map.positions, &map.classes, kept));
    let mut sigma_max = ekf.position_sigma();
    let (mut se, mut count, mut max_error) = (0.0, 0usize, 0.0f64);
    // The odometry in force since the last event (a zero-order hold).
    let (mut last_t, mut v, mut omega) = (None::<f64>, 0.0, 0.0);
    for event in drive.events.iter().filter(|e| mode.reads(e)) {
        let t = event.t();
        if let Some(t0) = last_t {
            ekf.predict(v, omega, t - t0);
            sigma_max = sigma_max.max(ekf.position_sigma());
        }
        last_t = Some(last_t.map_or(t, |t0: f64| t0.max(t)));
        match event {
            Event::Odom {
                v: vm, omega: wm, ..
            } => {
                // Non-finite odometry keeps the last good values in force.
                if vm.is_finite() && wm.is_finite() {
                    v = *vm;
                    omega = *wm;
                }
            }
            Event::Scan { obs, .. } => {
                for &(i, range, bearing) in obs {
                    let i = i as usize;
                    if i < kept.len() && kept[i] && ekf.update(map.positions[i], range, bearing) {
                        updates += 1;
                    }
                }
            }
            Event::Detections {
                detections,
                sources,
                ..
            } => {
                if let Some(candidates) = &candidates {
                    let a = associate(&ekf.belief(), detections, candidates, params.gate_chi2);
                    counts.add_scan(detections, &a, sources.as_deref(), kept);
                    for &(d, l) in &a.pairs {
                        let z = &detections[d];
                        updates += ekf.update(map.positions[l], z.range, z.bearing) as u64;
                    }
                }
            }
            Event::Truth { x, y, .. } if x.is_finite() && y.is_finite() => {
                let e = (ekf.x[0] - x).hypot(ekf.x[1] - y);
                se += e * e;
                count += 1;
                max_error = max_error.max(e);
            }
            Event::Truth { .. } => {}
        }
        if !ekf.is_finite() {
            return metrics(BROKEN, updates, counts);
        }
        sigma_max = sigma_max.max(ekf.position_sigma());
    }
    let (rmse, max_error) = if count > 0 {
        ((se / count as f64).sqrt(), max_error)
    } else {
        (f64::NAN, f64::NAN)
    };
    metrics((sigma_max, rmse, max_error), updates, counts)
}

/// Which order to prune in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ScorerKind {
    /// The fitted score model.
    Score,
    /// Distance driven while observing (Dymczyk et al.).
    Baseline,
    /// Uniformly random orders, one per seed.
    Random,
}

impl ScorerKind {
    /// `score`, `baseline`, `random`.
    pub fn name(self) -> &'static str {
        match self {
            ScorerKind::Score => "score",
            ScorerKind::Baseline => "baseline",
            ScorerKind::Random => "random",
        }
    }

    /// Parses a comma-separated list (`score,baseline,random`).
    pub fn parse_list(text: &str) -> Result<Vec<ScorerKind>, String> {
        let mut out = Vec::new();
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let k = match part {
                "score" => ScorerKind::Score,
                "baseline" => ScorerKind::Baseline,
                "random" => ScorerKind::Random,
                other => {
                    return Err(format!(
                        "unknown scorer '{other}' (expected score, baseline or random)"
                    ))
                }
            };
            if !out.contains(&k) {
                out.push(k);
            }
        }
        if out.is_empty() {
            return Err("no scorer given".into());
        }
        Ok(out)
    }
}

/// Parses drop rates: `start:stop:step` (stop included) or a comma-separated list; every
/// rate in [0, 1). Returned sorted, without duplicates.
pub fn parse_drop_rates(text: &str) -> Result<Vec<f64>, String> {
    let number = |s: &str| -> Result<f64, String> {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("'{}' is not a number", s.trim()))
    };
    let mut rates = if text.contains(':') {
        let parts: Vec<&str> = text.split(':').collect();
        if parts.len() != 3 {
            return Err(format!(
                "'{text}': expected start:stop:step (e.g. 0:0.95:0.05) or a list (0,0.2,0.5)"
            ));
        }
        let (a, b, step) = (number(parts[0])?, number(parts[1])?, number(parts[2])?);
        if step <= 0.0 {
            return Err(format!("'{text}': the step must be positive"));
        }
        if b < a {
            return Err(format!("'{text}': stop is below start"));
        }
        let n = ((b - a) / step + 1e-9).floor() as usize;
        if n > 10_000 {
            return Err(format!("'{text}': more than 10000 rates"));
        }
        // Rounded to 1e-9 so that 0.1 * 3 reads as 0.3 in the tables.
        (0..=n)
            .map(|i| ((a + step * i as f64) * 1e9).round() / 1e9)
            .collect::<Vec<f64>>()
    } else {
        text.split(',')
            .filter(|p| !p.trim().is_empty())
            .map(number)
            .collect::<Result<Vec<f64>, String>>()?
    };
    if rates.is_empty() {
        return Err("no drop rate given".into());
    }
    if let Some(bad) = rates.iter().find(|r| !(0.0..1.0).contains(*r)) {
        return Err(format!("drop rate {bad} is outside [0, 1)"));
    }
    rates.sort_by(f64::total_cmp);
    rates.dedup();
    Ok(rates)
}

/// What to sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepConfig {
    /// Drop rates, ascending.
    pub drop_rates: Vec<f64>,
    /// Scorers.
    pub scorers: Vec<ScorerKind>,
    /// Random orders to average over.
    pub seeds: u32,
    /// A drive fails when sigma_max exceeds this, metres.
    pub sigma_fail_m: f64,
    /// ... or the position error exceeds this, metres.
    pub error_fail_m: f64,
    /// The filter.
    pub ekf: EkfParams,
    /// Worker threads.
    pub threads: usize,
    /// Which associations the filter updates with.
    pub association: AssociationMode,
}

impl Default for SweepConfig {
    fn default() -> Self {
        SweepConfig {
            drop_rates: (0..20).map(|i| i as f64 * 0.05).collect(),
            scorers: vec![ScorerKind::Score, ScorerKind::Baseline, ScorerKind::Random],
            seeds: 10,
            sigma_fail_m: 1.0,
            error_fail_m: 2.0,
            ekf: EkfParams::default(),
            threads: 2,
            association: AssociationMode::Localiser,
        }
    }
}

/// The evaluation map: every landmark with its position and the two scores.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalMap {
    /// Landmark ids.
    pub ids: Vec<u64>,
    /// Map positions.
    pub positions: Vec<[f64; 2]>,
    /// Landmark classes (what a detection's class must agree with in `Map` mode).
    pub classes: Vec<LandmarkClass>,
    /// Our score.
    pub score: Vec<f64>,
    /// Whether each landmark is judged vanished (persistence): the `score` scorer ranks
    /// those lowest, as the selection's drop fraction does (empty: none).
    pub vanished: Vec<bool>,
    /// The baseline's.
    pub baseline: Vec<f64>,
}

/// One row of eval.csv.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// The scorer.
    pub scorer: ScorerKind,
    /// The fraction of the map dropped.
    pub drop_rate: f64,
    /// The held-out drive.
    pub bag: String,
    /// Landmarks kept.
    pub kept: usize,
    /// sigma_max (the mean over the seeds for random).
    pub sigma_max_m: f64,
    /// RMSE (the mean over the seeds for random).
    pub rmse_m: f64,
    /// Largest position error (the mean over the seeds for random).
    pub max_error_m: f64,
    /// 1 when the drive failed, 0 when not; for random the fraction of seeds that failed.
    pub failed: f64,
    /// Wrong associations over those judged (NaN without ground truth); for random the
    /// mean over the seeds where it is a number.
    pub wrong_association_rate: f64,
    /// Detections of kept landmarks left unassociated, over all such detections (NaN
    /// without ground truth); for random the mean over the seeds where it is a number.
    pub missed_association_rate: f64,
}

/// The result of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sweep {
    /// Per scorer, drop rate and drive.
    pub rows: Vec<Row>,
    /// Per scorer: the first drop rate at which any drive fails (1.0 when none does up to
    /// the largest rate tried); for random the mean over the seeds.
    pub failure_drop_rate: Vec<(ScorerKind, f64)>,
    /// Random's failure drop rate per seed.
    pub random_failure_rates: Vec<f64>,
}

impl Sweep {
    /// The failure drop rate of `scorer`, if swept.
    pub fn failure(&self, scorer: ScorerKind) -> Option<f64> {
        self.failure_drop_rate
            .iter()
            .find(|(k, _)| *k == scorer)
            .map(|(_, r)| *r)
    }

    /// The largest sigma_max over the drives of `scorer` at `drop_rate`.
    pub fn sigma_max(&self, scorer: ScorerKind, drop_rate: f64) -> Option<f64> {
        self.per_drive(scorer, drop_rate, |r| r.sigma_max_m)
            .into_iter()
            .reduce(f64::max)
    }

    /// `field` of each drive's row of `scorer` at `drop_rate`, in drive order.
    pub fn per_drive(
        &self,
        scorer: ScorerKind,
        drop_rate: f64,
        field: impl Fn(&Row) -> f64,
    ) -> Vec<f64> {
        self.rows
            .iter()
            .filter(|r| r.scorer == scorer && r.drop_rate == drop_rate)
            .map(field)
            .collect()
    }
}

/// Whether a run fails the localisation criteria.
pub fn failed(m: &DriveMetrics, config: &SweepConfig) -> bool {
    m.sigma_max_m > config.sigma_fail_m || m.max_error_m > config.error_fail_m
}

/// The kept set that drops the lowest-ranked `rate` of the map (the selection's drop
/// fraction: vanished landmarks first, then by score).
pub fn kept_for(scores: &[f64], ids: &[u64], vanished: &[bool], rate: f64) -> Vec<bool> {
    crate::selection::modes::select_vanished_last(
        scores,
        ids,
        vanished,
        PruneMode::DropFraction(rate),
        &crate::selection::density::RuleParams::DEFAULT,
    )
    .map(|s| s.kept)
    .unwrap_or_else(|_| vec![true; scores.len()])
}

/// Random scores for seed `k` (a uniformly random order).
pub fn random_scores(n: usize, seed: u32) -> Vec<f64> {
    let mut rng = Rng::fork(0x8A2D_0000 + seed as u64, n as u64);
    (0..n).map(|_| rng.uniform()).collect()
}

/// Runs every (scorer, seed, drop rate) over every drive, on `config.threads` threads.
pub fn sweep(map: &EvalMap, drives: &[Drive], config: &SweepConfig) -> Sweep {
    // Jobs: (scorer, seed) orders, each over every rate and drive.
    let mut orders: Vec<(ScorerKind, u32, Vec<f64>)> = Vec::new();
    for &k in &config.scorers {
        match k {
            ScorerKind::Score => orders.push((k, 0, map.score.clone())),
            ScorerKind::Baseline => orders.push((k, 0, map.baseline.clone())),
            ScorerKind::Random => {
                for s in 0..config.seeds.max(1) {
                    orders.push((k, s, random_scores(map.ids.len(), s)));
                }
            }
        }
    }
    let jobs: Vec<(usize, usize)> = (0..orders.len())
        .flat_map(|o| (0..config.drop_rates.len()).map(move |r| (o, r)))
        .collect();
    let run = |&(o, r): &(usize, usize)| -> (usize, Vec<DriveMetrics>) {
        let vanished: &[bool] = if orders[o].0 == ScorerKind::Score {
            &map.vanished
        } else {
            &[]
        };
        let kept = kept_for(&orders[o].2, &map.ids, vanished, config.drop_rates[r]);
        let metrics = drives
            .iter()
            .map(|d| localise(d, map, &kept, &config.ekf, config.association))
            .collect();
        (kept.iter().filter(|k| **k).count(), metrics)
    };
    let results: Vec<(usize, Vec<DriveMetrics>)> = parallel_map(&jobs, config.threads, run);
    let at = |o: usize, r: usize| &results[o * config.drop_rates.len() + r];

    // Per order: the first failing rate.
    let first_failure = |o: usize| -> f64 {
        (0..config.drop_rates.len())
            .find(|&r| at(o, r).1.iter().any(|m| failed(m, config)))
            .map_or(1.0, |r| config.drop_rates[r])
    };
    let mut rows = Vec::new();
    let mut failure_drop_rate = Vec::new();
    let mut random_failure_rates = Vec::new();
    for &k in &config.scorers {
        let members: Vec<usize> = (0..orders.len()).filter(|&o| orders[o].0 == k).collect();
        for (r, &rate) in config.drop_rates.iter().enumerate() {
            for (d, drive) in drives.iter().enumerate() {
                let n = members.len() as f64;
                let mean = |f: &dyn Fn(&DriveMetrics) -> f64| {
                    members.iter().map(|&o| f(&at(o, r).1[d])).sum::<f64>() / n
                };
                // A rate is NaN where a run had nothing to judge: averaged over the others.
                let mean_finite = |f: &dyn Fn(&DriveMetrics) -> f64| {
                    let values: Vec<f64> = members
                        .iter()
                        .map(|&o| f(&at(o, r).1[d]))
                        .filter(|v| v.is_finite())
                        .collect();
                    values.iter().sum::<f64>() / values.len() as f64
                };
                rows.push(Row {
                    scorer: k,
                    drop_rate: rate,
                    bag: drive.name.clone(),
                    kept: at(members[0], r).0,
                    sigma_max_m: mean(&|m| m.sigma_max_m),
                    rmse_m: mean(&|m| m.rmse_m),
                    max_error_m: mean(&|m| m.max_error_m),
                    failed: mean(&|m| failed(m, config) as u8 as f64),
                    wrong_association_rate: mean_finite(&|m| m.wrong_association_rate),
                    missed_association_rate: mean_finite(&|m| m.missed_association_rate),
                });
            }
        }
        let rates: Vec<f64> = members.iter().map(|&o| first_failure(o)).collect();
        failure_drop_rate.push((k, rates.iter().sum::<f64>() / rates.len() as f64));
        if k == ScorerKind::Random {
            random_failure_rates = rates;
        }
    }
    Sweep {
        rows,
        failure_drop_rate,
        random_failure_rates,
    }
}

/// `f` over `items` on up to `threads` scoped threads; results in item order.
pub fn parallel_map<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let threads = threads.clamp(1, items.len().max(1));
    let mut parts: Vec<Vec<(usize, R)>> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut out = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        if i >= items.len() {
                            break out;
                        }
                        out.push((i, f(&items[i])));
                    }
                })
            })
            .collect();
        workers
            .into_iter()
            .map(|w| w.join().expect("an evaluation worker panicked"))
            .collect()
    });
    let mut all: Vec<(usize, R)> = parts.drain(..).flatten().collect();
    all.sort_by_key(|(i, _)| *i);
    all.into_iter().map(|(_, r)| r).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_drop_rates_drop_vanished_landmarks_first_then_by_score() {
        let scores = [0.9, 0.8, 0.7, 0.6];
        let ids = [1, 2, 3, 4];
        assert_eq!(
            kept_for(&scores, &ids, &[], 0.25),
            [true, true, true, false]
        );
        let vanished = [true, false, false, false];
        assert_eq!(
            kept_for(&scores, &ids, &vanished, 0.25),
            [false, true, true, true]
        );
        assert_eq!(
            kept_for(&scores, &ids, &vanished, 0.5),
            [false, true, true, false]
        );
    }

    #[test]
    fn drop_rates_parse_and_refuse_bad_input() {
        let r = parse_drop_rates("0:0.95:0.05").unwrap();
        assert_eq!(r.len(), 20);
        assert_eq!(r[3], 0.15);
        assert_eq!(r[19], 0.95);
        assert_eq!(parse_drop_rates("0.5, 0.1,0.5").unwrap(), vec![0.1, 0.5]);
        for bad in [
            "",
            "0:1",
            "0:0.5:0",
            "0.5:0.1:0.1",
            "x",
            "0,1.0",
            "-0.1",
            "0:1:0.5",
        ] {
            assert!(parse_drop_rates(bad).is_err(), "{bad}");
        }
        assert_eq!(
            ScorerKind::parse_list("score,random").unwrap(),
            vec![ScorerKind::Score, ScorerKind::Random]
        );
        assert!(ScorerKind::parse_list("score,best").is_err());
    }

    /// A map of poles at `positions`, scored by index.
    fn map_of(positions: Vec<[f64; 2]>) -> EvalMap {
        let n = positions.len();
        EvalMap {
            ids: (0..n as u64).collect(),
            classes: vec![LandmarkClass::Pole; n],
            score: (0..n).map(|i| i as f64).collect(),
            vanished: Vec::new(),
            baseline: (0..n).map(|i| -(i as f64)).collect(),
            positions,
        }
    }

    /// A straight road with poles every 10 m; a dense half and a sparse half.
    fn road() -> (EvalMap, Drive) {
        let mut positions = Vec::new();
        for i in 0..30 {
            positions.push([i as f64 * 5.0, if i % 2 == 0 { 5.0 } else { -5.0 }]);
        }
        for i in 0..5 {
            positions.push([150.0 + i as f64 * 30.0, 5.0]);
        }
        let n = positions.len();
        let mut events = Vec::new();
        let (dt, v) = (0.05, 5.0);
        for step in 0..1200 {
            let t = step as f64 * dt;
            let x = v * t;
            events.push(Event::Odom { t, v, omega: 0.0 });
            events.push(Event::Truth { t, x, y: 0.0 });
            if step % 2 == 0 {
                let obs = positions
                    .iter()
                    .enumerate()
                    .filter_map(|(i, p)| {
                        let (dx, dy) = (p[0] - x, p[1]);
                        let r = dx.hypot(dy);
                        (r < 30.0).then(|| (i as u32, r, dy.atan2(dx)))
                    })
                    .collect();
                events.push(Event::Scan { t, obs });
            }
        }
        // The score favours the sparse poles; the baseline is the reverse.
        let score = (0..n)
            .map(|i| if i >= 30 { 2.0 } else { i as f64 / 30.0 })
            .collect();
        let baseline = (0..n).map(|i| -(i as f64)).collect();
        (
            EvalMap {
                ids: (0..n as u64).collect(),
                classes: vec![LandmarkClass::Pole; n],
                positions,
                score,
                vanished: Vec::new(),
                baseline,
            },
            Drive::new("road".into(), [0.0, 0.0, 0.0], events),
        )
    }

    #[test]
    fn non_finite_input_fails_the_drive_or_is_dropped() {
        let (map, drive) = road();
        let all = vec![true; map.ids.len()];
        let params = EkfParams::default();
        let good = localise(&drive, &map, &all, &params, AssociationMode::Localiser);
        // A NaN starting pose: a failed drive, never the initial 0.05 m.
        let nan_start = Drive::new("nan".into(), [f64::NAN, 0.0, 0.0], drive.events.clone());
        let m = localise(&nan_start, &map, &all, &params, AssociationMode::Localiser);
        assert_eq!(m.sigma_max_m, f64::INFINITY);
        assert!(failed(&m, &SweepConfig::default()));
        // Non-finite odometry is dropped and counted; the drive localises as before.
        let mut events = drive.events.clone();
        for (i, e) in events.iter_mut().enumerate() {
            if let Event::Odom { v, omega, .. } = e {
                if i % 50 == 0 {
                    *v = f64::NAN;
                } else if i % 50 == 3 {
                    *omega = f64::INFINITY;
                }
            }
        }
        let bad = Drive::new("bad".into(), drive.initial, events.clone());
        assert!(bad.non_finite_odometry > 10, "{}", bad.non_finite_odometry);
        let m = localise(&bad, &map, &all, &params, AssociationMode::Localiser);
        assert!(
            m.sigma_max_m.is_finite() && m.sigma_max_m < 2.0 * good.sigma_max_m,
            "{m:?}"
        );
        // Even unfiltered, a NaN twist never freezes the covariance at its starting value.
        let raw = Drive {
            non_finite_odometry: 0,
            events,
            ..bad
        };
        let m = localise(
            &raw,
            &map,
            &vec![false; map.ids.len()],
            &params,
            AssociationMode::Localiser,
        );
        assert!(m.sigma_max_m > 1.0, "{m:?}");
    }

    #[test]
    fn sigma_max_includes_the_peak_before_an_update() {
        // 1 s of prediction, then one scan that pulls the covariance down: the peak is the
        // predicted one, not what is left after the update.
        let positions = vec![[10.0, 5.0], [10.0, -5.0]];
        let mut events = vec![Event::Odom {
            t: 0.0,
            v: 5.0,
            omega: 0.0,
        }];
        let x = 5.0;
        let obs = positions
            .iter()
            .enumerate()
            .map(|(i, p): (usize, &[f64; 2])| {
                let (dx, dy) = (p[0] - x, p[1]);
                (i as u32, dx.hypot(dy), dy.atan2(dx))
            })
            .collect();
        events.push(Event::Scan { t: 1.0, obs });
        let drive = Drive::new("peak".into(), [0.0, 0.0, 0.0], events);
        let params = EkfParams::default();
        let m = localise(
            &drive,
            &map_of(positions),
            &[true, true],
            &params,
            AssociationMode::Localiser,
        );
        let mut ekf = Ekf::new([0.0, 0.0, 0.0], params);
        ekf.predict(5.0, 0.0, 1.0);
        let peak = ekf.position_sigma();
        assert!(m.updates == 2, "{m:?}");
        assert!(
            (m.sigma_max_m - peak).abs() < 1e-12,
            "{} vs {peak}",
            m.sigma_max_m
        );
    }

    #[test]
    fn keeping_the_sparse_landmarks_survives_more_pruning() {
        let (map, drive) = road();
        let all = localise(
            &drive,
            &map,
            &vec![true; map.ids.len()],
            &EkfParams::default(),
            AssociationMode::Localiser,
        );
        assert!(all.sigma_max_m < 0.3 && all.rmse_m < 0.1, "{all:?}");
        let none = localise(
            &drive,
            &map,
            &vec![false; map.ids.len()],
            &EkfParams::default(),
            AssociationMode::Localiser,
        );
        assert!(none.sigma_max_m > 1.0, "{none:?}");
        let config = SweepConfig {
            drop_rates: parse_drop_rates("0:0.9:0.1").unwrap(),
            seeds: 3,
            ..SweepConfig::default()
        };
        let sweep = sweep(&map, &[drive], &config);
        let score = sweep.failure(ScorerKind::Score).unwrap();
        let baseline = sweep.failure(ScorerKind::Baseline).unwrap();
        assert!(score > baseline, "{score} vs {baseline}");
        assert_eq!(sweep.rows.len(), 3 * 10);
        assert_eq!(sweep.random_failure_rates.len(), 3);
        // Thread count does not change the result.
        let one = super::sweep(
            &map,
            &[road().1],
            &SweepConfig {
                threads: 1,
                ..config
            },
        );
        // (Debug text: the localiser mode's association rates are NaN, never == NaN.)
        assert_eq!(format!("{one:?}"), format!("{sweep:?}"));
    }

    /// What `localise` returned before the `Map` association mode.
    #[derive(Debug, Clone, Copy, PartialEq)]
    struct Old {
        sigma_max_m: f64,
        rmse_m: f64,
        max_error_m: f64,
        updates: u64,
    }

    /// `localise` as it was before the `Map` association mode, verbatim but for its name, its
    /// result type and the match arm for detections.
    fn localise_as_before_map_association(
        drive: &Drive,
        positions: &[[f64; 2]],
        kept: &[bool],
        params: &EkfParams,
    ) -> Old {
        let mut ekf = Ekf::new(drive.initial, *params);
        let mut updates = 0;
        let broken = |updates| Old {
            sigma_max_m: f64::INFINITY,
            rmse_m: f64::INFINITY,
            max_error_m: f64::INFINITY,
            updates,
        };
        if !ekf.is_finite() {
            return broken(updates);
        }
        let mut sigma_max = ekf.position_sigma();
        let (mut se, mut count, mut max_error) = (0.0, 0usize, 0.0f64);
        // The odometry in force since the last event (a zero-order hold).
        let (mut last_t, mut v, mut omega) = (None::<f64>, 0.0, 0.0);
        for event in &drive.events {
            let t = event.t();
            if let Some(t0) = last_t {
                ekf.predict(v, omega, t - t0);
                sigma_max = sigma_max.max(ekf.position_sigma());
            }
            last_t = Some(last_t.map_or(t, |t0: f64| t0.max(t)));
            match event {
                Event::Odom {
                    v: vm, omega: wm, ..
                } => {
                    // Non-finite odometry keeps the last good values in force.
                    if vm.is_finite() && wm.is_finite() {
                        v = *vm;
                        omega = *wm;
                    }
                }
                Event::Scan { obs, .. } => {
                    for &(i, range, bearing) in obs {
                        let i = i as usize;
                        if i < kept.len() && kept[i] && ekf.update(positions[i], range, bearing) {
                            updates += 1;
                        }
                    }
                }
                Event::Truth { x, y, .. } if x.is_finite() && y.is_finite() => {
                    let e = (ekf.x[0] - x).hypot(ekf.x[1] - y);
                    se += e * e;
                    count += 1;
                    max_error = max_error.max(e);
                }
                Event::Truth { .. } => {}
                // The one line added: the old code knew no detections.
                Event::Detections { .. } => unreachable!("drives without detections only"),
            }
            if !ekf.is_finite() {
                return broken(updates);
            }
            sigma_max = sigma_max.max(ekf.position_sigma());
        }
        let (rmse, max_error) = if count > 0 {
            ((se / count as f64).sqrt(), max_error)
        } else {
            (f64::NAN, f64::NAN)
        };
        Old {
            sigma_max_m: sigma_max,
            rmse_m: rmse,
            max_error_m: max_error,
            updates,
        }
    }

    /// Each scan's matches also as detections (the same range and bearing), with the
    /// matched landmark as their true source, after the scan (`keep_scans`) or instead of it.
    fn with_detections(drive: &Drive, keep_scans: bool) -> Drive {
        let mut events = Vec::new();
        for e in &drive.events {
            if let Event::Scan { t, obs } = e {
                if keep_scans {
                    events.push(e.clone());
                }
                events.push(Event::Detections {
                    t: *t,
                    detections: obs
                        .iter()
                        .map(|&(_, range, bearing)| Detection {
                            class: LandmarkClass::Pole,
                            range,
                            bearing,
                        })
                        .collect(),
                    sources: Some(obs.iter().map(|o| Some(o.0)).collect()),
                });
            } else {
                events.push(e.clone());
            }
        }
        Drive::new(drive.name.clone(), drive.initial, events)
    }

    fn same_bits(new: &DriveMetrics, old: &Old) -> bool {
        let bits = |a: f64, b: f64| a.to_bits() == b.to_bits();
        bits(new.sigma_max_m, old.sigma_max_m)
            && bits(new.rmse_m, old.rmse_m)
            && bits(new.max_error_m, old.max_error_m)
            && new.updates == old.updates
    }

    #[test]
    fn localiser_mode_is_bit_identical_to_the_code_before_map_association() {
        // Expected: on the road drive (all kept, half kept, none kept), a NaN start and raw
        // non-finite odometry, the localiser mode gives the old sigma_max, RMSE, largest
        // error and update count bit for bit, with or without detections in the drive (it
        // ignores them); its association rates are NaN (no ground truth to judge by).
        let (map, drive) = road();
        let n = map.ids.len();
        let params = EkfParams::default();
        let mut nan_odometry = drive.events.clone();
        for (i, e) in nan_odometry.iter_mut().enumerate() {
            if let Event::Odom { v, .. } = e {
                if i % 50 == 0 {
                    *v = f64::NAN;
                }
            }
        }
        let drives = [
            drive.clone(),
            Drive::new("nan".into(), [f64::NAN, 0.0, 0.0], drive.events.clone()),
            Drive {
                events: nan_odometry,
                ..drive.clone()
            },
        ];
        let keeps = [
            vec![true; n],
            (0..n).map(|i| i % 2 == 0).collect(),
            vec![false; n],
        ];
        for d in &drives {
            let both = with_detections(d, true);
            for kept in &keeps {
                let old = localise_as_before_map_association(d, &map.positions, kept, &params);
                for drive in [d, &both] {
                    let new = localise(drive, &map, kept, &params, AssociationMode::Localiser);
                    assert!(same_bits(&new, &old), "{new:?} vs {old:?}");
                    assert!(new.wrong_association_rate.is_nan());
                    assert!(new.missed_association_rate.is_nan());
                    assert_eq!(new.association, AssociationCounts::default());
                }
            }
        }
    }

    #[test]
    fn map_mode_on_detections_equal_to_the_matches_reproduces_the_localisers_run() {
        // Expected: poles 5 m apart, detections exactly at the matches' range and bearing:
        // the association pairs each detection with its matched landmark in the same order,
        // so the run is the localiser's bit for bit, with no wrong and no missed association;
        // recorded matches in the drive are ignored in map mode.
        let (map, drive) = road();
        let params = EkfParams::default();
        let all = vec![true; map.ids.len()];
        let old = localise_as_before_map_association(&drive, &map.positions, &all, &params);
        for keep_scans in [false, true] {
            let d = with_detections(&drive, keep_scans);
            let m = localise(&d, &map, &all, &params, AssociationMode::Map);
            assert!(same_bits(&m, &old), "{m:?} vs {old:?}");
            assert_eq!(m.association.associations, old.updates);
            assert_eq!(
                (m.wrong_association_rate, m.missed_association_rate),
                (0.0, 0.0)
            );
        }
        // Only recorded matches: map mode has nothing to update with.
        let m = localise(&drive, &map, &all, &params, AssociationMode::Map);
        assert_eq!(m.updates, 0);
        assert!(m.sigma_max_m > 1.0, "{m:?}");
    }

    /// A straight drive east at 5 m/s along y = 0 past poles every 10 m (y = +-6), with the
    /// pole at x = 105 (index 21) removed from the world and a new object (not in the map,
    /// a pole by class) 0.25 m from it; detections within 30 m with seeded noise, the
    /// ground truth's sources, and one non-finite detection every 50 scans.
    fn stale_road() -> (EvalMap, Drive, usize) {
        let mut positions: Vec<[f64; 2]> = (0..21)
            .map(|i| [i as f64 * 10.0, if i % 2 == 0 { 6.0 } else { -6.0 }])
            .collect();
        let stale = positions.len();
        positions.push([105.0, 6.0]);
        let new_object = [105.0, 6.25];
        let mut rng = Rng::new(13);
        let mut events = Vec::new();
        let (dt, v) = (0.05, 5.0);
        for step in 0..800 {
            let t = step as f64 * dt;
            let x = v * t;
            events.push(Event::Odom { t, v, omega: 0.0 });
            events.push(Event::Truth { t, x, y: 0.0 });
            if step % 2 != 0 {
                continue;
            }
            let world = positions[..stale]
                .iter()
                .enumerate()
                .map(|(i, p)| (*p, Some(i as u32)))
                .chain(std::iter::once((new_object, None)));
            let (mut detections, mut sources) = (Vec::new(), Vec::new());
            for (p, source) in world {
                let (dx, dy) = (p[0] - x, p[1]);
                let r = dx.hypot(dy);
                if r < 30.0 {
                    detections.push(Detection {
                        class: LandmarkClass::Pole,
                        range: r + rng.gauss(0.03),
                        bearing: dy.atan2(dx) + rng.gauss(0.002),
                    });
                    sources.push(source);
                }
            }
            if step % 100 == 0 {
                detections.push(Detection {
                    class: LandmarkClass::Unknown,
                    range: f64::NAN,
                    bearing: 0.0,
                });
                sources.push(None);
            }
            events.push(Event::Detections {
                t,
                detections,
                sources: Some(sources),
            });
        }
        let drive = Drive::new("stale".into(), [0.0, 0.0, 0.0], events);
        (map_of(positions), drive, stale)
    }

    #[test]
    fn a_stale_landmark_next_to_a_new_object_shows_wrong_associations_until_pruned() {
        // Expected: with the full map the new object's detections go to the stale landmark
        // (0.25 m away, inside its gate): wrong associations, one per scan that sees it;
        // with the stale landmark pruned they go nowhere (the next poles are 10 m off) and
        // none is wrong. Every detection of a kept pole is associated (missed 0) and the
        // non-finite detections are dropped and counted, in the drive and in each run.
        let (map, drive, stale) = stale_road();
        assert_eq!(drive.non_finite_detections, 8);
        let params = EkfParams::default();
        let all = vec![true; map.ids.len()];
        let mut pruned = all.clone();
        pruned[stale] = false;
        let full = localise(&drive, &map, &all, &params, AssociationMode::Map);
        let without = localise(&drive, &map, &pruned, &params, AssociationMode::Map);
        // The scans that see the new object: within 30 m of x = 105, one every 0.1 s.
        let seen = drive
            .events
            .iter()
            .filter(|e| matches!(e, Event::Detections { t, .. } if (5.0 * t - 105.0_f64).hypot(6.25) < 30.0))
            .count() as u64;
        assert!(seen > 50, "{seen}");
        assert_eq!(full.association.wrong, seen, "{full:?}");
        assert!(full.wrong_association_rate > 0.01, "{full:?}");
        assert_eq!(without.association.wrong, 0, "{without:?}");
        assert_eq!(without.wrong_association_rate, 0.0);
        for m in [&full, &without] {
            assert_eq!(m.association.missed, 0, "{m:?}");
            assert_eq!(m.missed_association_rate, 0.0);
            assert_eq!(m.association.non_finite, 8);
            assert!(m.sigma_max_m < 0.3 && m.max_error_m < 0.2, "{m:?}");
        }
        // The stale landmark's own detections never existed: pruning it loses nothing.
        assert_eq!(full.association.sourced, without.association.sourced);
    }

    #[test]
    fn a_map_mode_sweep_reports_the_rates_and_random_averages_the_finite_ones() {
        // Expected: every row's rates are numbers in [0, 1] (every run has ground truth and
        // a kept pole in view); the full map (drop rate 0) shows the stale landmark's wrong
        // associations for every scorer; in localiser mode the same rows' rates are NaN.
        let (map, drive, _) = stale_road();
        let config = SweepConfig {
            drop_rates: vec![0.0, 0.3],
            seeds: 3,
            association: AssociationMode::Map,
            ..SweepConfig::default()
        };
        let result = sweep(&map, std::slice::from_ref(&drive), &config);
        assert_eq!(result.rows.len(), 3 * 2);
        for row in &result.rows {
            for rate in [row.wrong_association_rate, row.missed_association_rate] {
                assert!((0.0..=1.0).contains(&rate), "{row:?}");
            }
            if row.drop_rate == 0.0 {
                assert!(row.wrong_association_rate > 0.0, "{row:?}");
            }
        }
        let localiser = sweep(
            &map,
            &[drive],
            &SweepConfig {
                association: AssociationMode::Localiser,
                ..config
            },
        );
        assert!(localiser
            .rows
            .iter()
            .all(|r| r.wrong_association_rate.is_nan() && r.missed_association_rate.is_nan()));
    }
}
