//! Is the landmark still there? A persistence probability per landmark, beside the paper's
//! score (which accumulates and never falls, so it says how robust a landmark *was*).
//!
//! # The model
//!
//! The anchor is the persistence filter of Rosen, Mason and Leonard ("Towards lifelong
//! feature-based mapping in semi-static environments", ICRA 2016): a feature exists from the
//! start until an unknown survival time T, and the posterior P(T > t | observations) has a
//! closed form because the likelihood of the observations changes only at the observation
//! times. Their observations are single detector readings with known rates; ours are, per
//! session i at start time t_i (sessions in time order, i = 1..m, only those with evidence
//! for the landmark), n_i scans in which the landmark was within reach and k_i of them
//! that matched it.
//!
//! - **Survival prior.** T is exponential from the origin t_0 (the start of the state's
//!   first session: the prior map is taken as true then): S(t) = P(T > t) =
//!   2^(-(t - t_0) / h), h = `removal_half_life_days` (a landmark survives h with
//!   probability one half; the exponential is memoryless, so what matters between two
//!   sessions is only the time between them).
//! - **While present** each scan in reach matches it with the landmark's own detection rate
//!   p, unknown (occlusion, distance and the detector make it differ between landmarks),
//!   the same in every session, with the prior p ~ Beta(a, b), a =
//!   `detection_rate_prior_a`, b = `detection_rate_prior_b`.
//! - **After it has gone** a scan in reach still matches it with the `false_match_rate` f
//!   (a new object's detection captured by the stale landmark).
//!
//! Let H_j (j = 0..m) be "present in sessions 1..j, gone before session j+1" (H_m: present
//! in all of them). With K_j = sum_{i<=j} k_i and M_j = sum_{i<=j} (n_i - k_i), the
//! likelihood of the evidence under H_j, the unknown p integrated out against its prior
//! (the binomial coefficients are common to every H_j and cancel), is
//!
//! ```text
//! L_j = B(a + K_j, b + M_j) / B(a, b) * prod_{i>j} f^k_i (1 - f)^(n_i - k_i)
//! ```
//!
//! and the prior mass of H_j is S(t_j) - S(t_{j+1}) for j < m, S(t_m) for H_m. The
//! posterior probability that the landmark is still present at t_now (the start of the
//! state's latest session, t_now >= t_m) is then, as in Rosen et al.'s eq. (13),
//!
//! ```text
//! P(T > t_now | evidence) = S(t_now) L_m / ( sum_{j<m} (S(t_j) - S(t_{j+1})) L_j + S(t_m) L_m )
//! ```
//!
//! computed in log space (log-gamma for B; log(S(t_j) - S(t_{j+1})) = log S(t_j) +
//! log(-expm1(-lambda (t_{j+1} - t_j))), lambda = ln 2 / h) with prefix and suffix sums: O(m)
//! per landmark. A landmark without evidence in any session has no estimate (NaN): the
//! prior alone would flag every landmark a route stopped passing once the half-life has
//! elapsed, which says nothing about the landmark.
//!
//! # Scans that are not independent
//!
//! The model above takes the scans of a session as independent draws. They are not when
//! what hides a landmark lasts: a parked car in front of it, or a forward camera that passes
//! it once per drive and sees it from one side only. One occluded pass of 21 scans then
//! reads as 21 independent misses, overwhelming evidence of a removal. With rho the
//! correlation of a landmark's detections between two scans of one session, the variance
//! of a session's match count is that of n / (1 + (n - 1) rho) independent scans (Kish's
//! design effect), so each session's matches and misses enter the likelihood scaled by
//! w = 1 / (1 + (n - 1) rho) (fractional counts: the Beta function and the powers of f take
//! them as they are). A session then weighs at most about 1 / rho scans: a removal takes a
//! few sessions of misses to read as one, however many scans each had; rho = 0 is the
//! independent model, bit for bit.
//!
//! # The defaults
//!
//! a = b = 1 (uniform: the detection rate is learnt from the landmark's own history),
//! f = 0.01 per scan in reach, h = 365 days, `persistence_min` = 0.5 (more likely gone than
//! there). The tests below show them meeting their targets: matched in 30% of its scans
//! in every session, above 0.99 after 20 sessions; no longer matched, below 0.5 within 3
//! sessions of 100 scans in reach, wrong matches at f included; fewer than 5 scans in reach
//! per session, near its prior and not flagged, except after a chance run of misses (the
//! scans of a session are taken as independent, so 8 misses in a row at a detection rate of
//! 0.5 read as a removal: in random histories of 20 such sessions, 0.6% at rate 0.5 and 4%
//! at rate 0.2 were flagged).

use serde::{Deserialize, Serialize};

/// The persistence model's parameters (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PersistenceParams {
    /// a of the Beta prior over a landmark's detection rate.
    pub detection_rate_prior_a: f64,
    /// b of the Beta prior over a landmark's detection rate.
    pub detection_rate_prior_b: f64,
    /// Probability per scan in reach that a landmark that has gone is matched anyway.
    pub false_match_rate: f64,
    /// The survival prior's half-life, days.
    pub removal_half_life_days: f64,
    /// Below this probability a landmark is judged vanished.
    pub persistence_min: f64,
    /// rho, the correlation of a landmark's detections between the scans of one session
    /// (see "Scans that are not independent" in the module doc): each session weighs as
    /// n / (1 + (n - 1) rho) independent scans. 0: the scans are independent.
    pub scan_correlation: f64,
}

impl Default for PersistenceParams {
    fn default() -> Self {
        PersistenceParams::DEFAULT
    }
}

impl PersistenceParams {
    /// The defaults (see the module doc).
    pub const DEFAULT: PersistenceParams = PersistenceParams {
        detection_rate_prior_a: 1.0,
        detection_rate_prior_b: 1.0,
        false_match_rate: 0.01,
        removal_half_life_days: 365.0,
        persistence_min: 0.5,
        scan_correlation: 0.0,
    };

    /// Checks the values; the error names the parameter.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let positive = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err((name, format!("must be finite and positive, got {v}")))
            }
        };
        positive("detection_rate_prior_a", self.detection_rate_prior_a)?;
        positive("detection_rate_prior_b", self.detection_rate_prior_b)?;
        positive("removal_half_life_days", self.removal_half_life_days)?;
        // f = 0 would make one wrong match after a removal impossible evidence (log 0).
        if !(self.false_match_rate > 0.0 && self.false_match_rate < 1.0) {
            return Err((
                "false_match_rate",
                format!("must lie in (0, 1), got {}", self.false_match_rate),
            ));
        }
        if !(0.0..1.0).contains(&self.scan_correlation) {
            return Err((
                "scan_correlation",
                format!("must lie in [0, 1), got {}", self.scan_correlation),
            ));
        }
        if !(0.0..=1.0).contains(&self.persistence_min) {
            return Err((
                "persistence_min",
                format!("must lie in [0, 1], got {}", self.persistence_min),
            ));
        }
        Ok(())
    }
}

/// One session's evidence about one landmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionEvidence {
    /// The session's start (its first pose stamp), nanoseconds.
    pub start: i64,
    /// Scans in which the landmark was within reach.
    pub in_reach: u32,
    /// Of those, the scans that matched it.
    pub matched: u32,
}

/// A landmark's persistence estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Persistence {
    /// P(still present at the latest session's start | evidence); NaN without evidence.
    pub probability: f64,
    /// Sessions with evidence since the last one that matched it (all of them if none did).
    pub sessions_since_observed: u32,
}

impl Persistence {
    /// No evidence: no estimate.
    pub const NONE: Persistence = Persistence {
        probability: f64::NAN,
        sessions_since_observed: 0,
    };

    /// Whether it is judged vanished (below `persistence_min`; never without an estimate).
    pub fn vanished(&self, persistence_min: f64) -> bool {
        self.probability < persistence_min
    }
}

fn ln_beta(x: f64, y: f64) -> f64 {
    libm::lgamma(x) + libm::lgamma(y) - libm::lgamma(x + y)
}

/// log(e^x + e^y) for x, y possibly -inf.
fn log_add(x: f64, y: f64) -> f64 {
    let (hi, lo) = if x >= y { (x, y) } else { (y, x) };
    if hi == f64::NEG_INFINITY {
        return hi;
    }
    hi + (lo - hi).exp().ln_1p()
}

/// The posterior of the module doc. `evidence` must be in session order (start stamp, then
/// the session's source: the caller sorts, so that any arrival order gives the same bits);
/// sessions without a scan in reach are ignored; `origin` is the state's first session
/// start and `now` its latest (`origin <= start <= now` for every entry).
pub fn persistence(
    evidence: &[SessionEvidence],
    origin: i64,
    now: i64,
    params: &PersistenceParams,
) -> Persistence {
    match log_posterior(evidence, origin, now, params) {
        None => Persistence::NONE,
        Some((ln_present, _, sessions_since_observed)) => Persistence {
            probability: ln_present.exp().min(1.0),
            sessions_since_observed,
        },
    }
}

/// (ln P(present), ln P(gone), sessions since observed); None without evidence. Both logs,
/// so that a posterior of 1e-300 or of 1 - 1e-12 is still exact in what it says.
fn log_posterior(
    evidence: &[SessionEvidence],
    origin: i64,
    now: i64,
    params: &PersistenceParams,
) -> Option<(f64, f64, u32)> {
    let ev: Vec<SessionEvidence> = evidence
        .iter()
        .copied()
        .filter(|e| e.in_reach > 0)
        .map(|e| SessionEvidence {
            matched: e.matched.min(e.in_reach),
            ..e
        })
        .collect();
    let m = ev.len();
    if m == 0 {
        return None;
    }
    let sessions_since_observed = ev.iter().rev().take_while(|e| e.matched == 0).count() as u32;
    // Each session's (matches, misses) as independent scans: its scans' weight
    // w = 1 / (1 + (n - 1) rho), exactly 1 (the same bits as unweighted) at rho = 0.
    let rho = params.scan_correlation;
    let weighed: Vec<(f64, f64)> = ev
        .iter()
        .map(|e| {
            let w = 1.0 / (1.0 + (e.in_reach - 1) as f64 * rho);
            (e.matched as f64 * w, (e.in_reach - e.matched) as f64 * w)
        })
        .collect();
    let (a, b, f) = (
        params.detection_rate_prior_a,
        params.detection_rate_prior_b,
        params.false_match_rate,
    );
    // lambda in 1/ns: S(t) = exp(-lambda (t - t_0)).
    let lambda = std::f64::consts::LN_2 / (params.removal_half_life_days * 86_400e9);
    let log_s = |t: i64| -lambda * (t.saturating_sub(origin)).max(0) as f64;
    // log(S(from) - S(to)) for from <= to.
    let log_drop = |from: i64, to: i64| {
        let gap = (to.saturating_sub(from)).max(0) as f64;
        log_s(from) + (-(-lambda * gap).exp_m1()).ln()
    };
    let (ln_f, ln_1f) = (f.ln(), (-f).ln_1p());
    // absent[j] = log prod_{i>j} f^k (1-f)^(n-k): sessions j+1..m (1-based) after the removal.
    let mut absent = vec![0.0; m + 1];
    for j in (0..m).rev() {
        let (k, miss) = weighed[j];
        absent[j] = absent[j + 1] + k * ln_f + miss * ln_1f;
    }
    let ln_b0 = ln_beta(a, b);
    let (mut k_sum, mut miss_sum) = (0.0, 0.0);
    // Sum over H_0..H_{m-1} (gone before the last evidence), then H_m split at t_now.
    let mut log_gone = f64::NEG_INFINITY;
    for j in 0..m {
        if j > 0 {
            k_sum += weighed[j - 1].0;
            miss_sum += weighed[j - 1].1;
        }
        let log_l = ln_beta(a + k_sum, b + miss_sum) - ln_b0 + absent[j];
        let t_j = if j == 0 { origin } else { ev[j - 1].start };
        log_gone = log_add(log_gone, log_drop(t_j, ev[j].start) + log_l);
    }
    k_sum += weighed[m - 1].0;
    miss_sum += weighed[m - 1].1;
    let log_l_all = ln_beta(a + k_sum, b + miss_sum) - ln_b0;
    let t_m = ev[m - 1].start;
    let now = now.max(t_m);
    // Present through every evidence session, then gone between t_m and t_now.
    log_gone = log_add(log_gone, log_drop(t_m, now) + log_l_all);
    let log_present = log_s(now) + log_l_all;
    let log_z = log_add(log_gone, log_present);
    Some((
        log_present - log_z,
        log_gone - log_z,
        sessions_since_observed,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    const DAY: i64 = 86_400_000_000_000;

    fn weekly(counts: &[(u32, u32)]) -> Vec<SessionEvidence> {
        counts
            .iter()
            .enumerate()
            .map(|(i, &(in_reach, matched))| SessionEvidence {
                start: i as i64 * 7 * DAY,
                in_reach,
                matched,
            })
            .collect()
    }

    fn p_now(ev: &[SessionEvidence]) -> f64 {
        let now = ev.last().map_or(0, |e| e.start);
        persistence(ev, 0, now, &PersistenceParams::default()).probability
    }

    /// Adaptive Simpson of exp(g) on [lo, hi], g already shifted so that its peak is ~0.
    fn simpson(g: &dyn Fn(f64) -> f64, lo: f64, hi: f64, tol: f64, depth: u32) -> f64 {
        fn rec(
            g: &dyn Fn(f64) -> f64,
            (a, fa): (f64, f64),
            (m, fm): (f64, f64),
            (b, fb): (f64, f64),
            whole: f64,
            tol: f64,
            depth: u32,
        ) -> f64 {
            let (lm, rm) = ((a + m) / 2.0, (m + b) / 2.0);
            let (flm, frm) = (g(lm).exp(), g(rm).exp());
            let left = (m - a) / 6.0 * (fa + 4.0 * flm + fm);
            let right = (b - m) / 6.0 * (fm + 4.0 * frm + fb);
            if depth == 0 || (left + right - whole).abs() <= 15.0 * tol {
                return left + right + (left + right - whole) / 15.0;
            }
            rec(g, (a, fa), (lm, flm), (m, fm), left, tol / 2.0, depth - 1)
                + rec(g, (m, fm), (rm, frm), (b, fb), right, tol / 2.0, depth - 1)
        }
        let m = (lo + hi) / 2.0;
        let (fa, fm, fb) = (g(lo).exp(), g(m).exp(), g(hi).exp());
        let whole = (hi - lo) / 6.0 * (fa + 4.0 * fm + fb);
        rec(g, (lo, fa), (m, fm), (hi, fb), whole, tol, depth)
    }

    /// An independent computation: the change point enumerated, the detection rate
    /// integrated numerically (log space, split at the integrand's peak and around it so
    /// that a peak of thousands of scans is resolved), binomial coefficients included, the
    /// prior masses from S directly.
    fn brute_force(
        ev: &[SessionEvidence],
        origin: i64,
        now: i64,
        pp: &PersistenceParams,
    ) -> (f64, f64) {
        let ev: Vec<_> = ev.iter().filter(|e| e.in_reach > 0).copied().collect();
        let m = ev.len();
        let (a, b, f) = (
            pp.detection_rate_prior_a,
            pp.detection_rate_prior_b,
            pp.false_match_rate,
        );
        let days = |t: i64| (t - origin) as f64 / DAY as f64;
        let s = |t: i64| 0.5f64.powf(days(t) / pp.removal_half_life_days);
        // Each session's scans weigh 1 / (1 + (n - 1) rho): its matches and misses, and
        // the counts of its binomial coefficient ln C(n, k) (a constant of every H_j).
        let weight =
            |e: &SessionEvidence| 1.0 / (1.0 + (e.in_reach as f64 - 1.0) * pp.scan_correlation);
        let ln_choose_w = |e: &SessionEvidence| {
            let w = weight(e);
            let (n, k) = (e.in_reach as f64 * w, e.matched as f64 * w);
            libm::lgamma(n + 1.0) - libm::lgamma(k + 1.0) - libm::lgamma(n - k + 1.0)
        };
        let mut terms: Vec<f64> = Vec::new(); // log prior + log likelihood per H_j
        for j in 0..=m {
            let (k, n): (f64, f64) = ev[..j].iter().fold((0.0, 0.0), |(k, n), e| {
                (
                    k + e.matched as f64 * weight(e),
                    n + e.in_reach as f64 * weight(e),
                )
            });
            let ln_pdf_norm = -(libm::lgamma(a) + libm::lgamma(b) - libm::lgamma(a + b));
            // In the logit x = ln(p / (1 - p)), dp = p (1 - p) dx: the integrand
            // p^(a+k) (1-p)^(b+n-k) is smooth and falls off exponentially on both sides
            // (no endpoint singularity when a or b < 1).
            let (ea, eb) = (a + k, b + n - k);
            let g = |x: f64| {
                // ln p and ln(1 - p) without cancellation.
                let (ln_p, ln_q) = (-(-x).exp().ln_1p(), -x.exp().ln_1p());
                ea * ln_p + eb * ln_q
            };
            let peak = (ea / eb).ln();
            let g_peak = g(peak);
            let shifted = |x: f64| g(x) - g_peak;
            let sd = (1.0 / ea + 1.0 / eb).sqrt();
            let mut cuts = vec![peak];
            for w in [0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 40.0, 100.0] {
                cuts.push(peak - w * sd - w);
                cuts.push(peak + w * sd + w);
            }
            cuts.sort_by(f64::total_cmp);
            let integral: f64 = cuts
                .windows(2)
                .map(|w| simpson(&shifted, w[0], w[1], 1e-13, 24))
                .sum();
            let mut ln_l = ln_pdf_norm + g_peak + integral.ln();
            for e in &ev[..j] {
                ln_l += ln_choose_w(e);
            }
            for e in &ev[j..] {
                let w = weight(e);
                ln_l += ln_choose_w(e)
                    + e.matched as f64 * w * f.ln()
                    + (e.in_reach - e.matched) as f64 * w * (1.0 - f).ln();
            }
            let t_j = if j == 0 { origin } else { ev[j - 1].start };
            let prior = if j < m {
                s(t_j) - s(ev[j].start)
            } else {
                s(t_j)
            };
            terms.push(prior.ln() + ln_l);
            if j == m {
                // Present at t_now, or gone between the last session and t_now.
                let present = s(now).ln() + ln_l;
                terms.pop();
                terms.push((s(t_j) - s(now)).ln() + ln_l);
                let hi = present.max(terms.iter().cloned().fold(f64::NEG_INFINITY, f64::max));
                let gone: f64 = terms.iter().map(|t| (t - hi).exp()).sum();
                let z = gone + (present - hi).exp();
                return (present - hi - z.ln(), gone.ln() - z.ln());
            }
        }
        unreachable!()
    }

    fn random_history(rng: &mut Rng) -> (Vec<SessionEvidence>, i64) {
        let sessions = 1 + (rng.next_u64() % 25) as usize;
        let mut t = (rng.next_u64() % 30) as i64 * DAY;
        let present_until = (rng.next_u64() % sessions as u64 + 1) as usize;
        let rate = rng.uniform();
        let big = rng.next_u64().is_multiple_of(4);
        let mut ev = Vec::new();
        for i in 0..sessions {
            t += (1 + (rng.next_u64() % 20) as i64) * DAY / 2;
            let in_reach = if big {
                (rng.next_u64() % 5000) as u32
            } else {
                (rng.next_u64() % 120) as u32
            };
            let p = if i < present_until { rate } else { 0.01 };
            let matched = (0..in_reach).filter(|_| rng.uniform() < p).count() as u32;
            ev.push(SessionEvidence {
                start: t,
                in_reach,
                matched,
            });
        }
        (ev, t + (rng.next_u64() % 60) as i64 * DAY)
    }

    #[test]
    fn the_closed_form_agrees_with_brute_force_on_random_histories() {
        let mut rng = Rng::new(11);
        let mut worst = 0.0f64;
        for case in 0..400 {
            let (ev, now) = random_history(&mut rng);
            let pp = PersistenceParams {
                detection_rate_prior_a: 0.5 + 3.0 * rng.uniform(),
                detection_rate_prior_b: 0.5 + 3.0 * rng.uniform(),
                false_match_rate: 0.001 + 0.05 * rng.uniform(),
                removal_half_life_days: 30.0 + 700.0 * rng.uniform(),
                persistence_min: 0.5,
                // Half the histories independent, half with correlated scans.
                scan_correlation: if case % 2 == 0 {
                    0.0
                } else {
                    0.3 * rng.uniform()
                },
            };
            let Some((ln_p, ln_q, _)) = log_posterior(&ev, 0, now, &pp) else {
                assert!(ev.iter().all(|e| e.in_reach == 0));
                continue;
            };
            let (brute_p, brute_q) = brute_force(&ev, 0, now, &pp);
            // Relative error of the probability and of its complement (what the flag reads
            // when it is near 1), as differences of logs.
            let err = (ln_p - brute_p).abs().max(if brute_q > -690.0 {
                (ln_q - brute_q).abs()
            } else {
                0.0
            });
            worst = worst.max(err);
            assert!(
                err < 1e-6,
                "case {case}: ln p {ln_p} / {brute_p}, ln q {ln_q} / {brute_q} ({ev:?}, now {now}, {pp:?})"
            );
        }
        assert!(worst < 1e-6, "{worst}");
    }

    #[test]
    fn sessions_in_any_order_give_the_same_bits_once_sorted() {
        // The caller sorts by (start, source); the result then depends on nothing else.
        let mut rng = Rng::new(5);
        for _ in 0..50 {
            let (ev, now) = random_history(&mut rng);
            let mut shuffled = ev.clone();
            for i in (1..shuffled.len()).rev() {
                shuffled.swap(i, (rng.next_u64() % i as u64 + 1) as usize);
            }
            shuffled.sort_by_key(|e| e.start);
            let pp = PersistenceParams::default();
            let (x, y) = (
                persistence(&ev, 0, now, &pp),
                persistence(&shuffled, 0, now, &pp),
            );
            assert_eq!(x.probability.to_bits(), y.probability.to_bits());
            assert_eq!(x.sessions_since_observed, y.sessions_since_observed);
        }
    }

    #[test]
    fn a_landmark_matched_in_30_percent_of_its_scans_stays_above_099() {
        for in_reach in [3u32, 10, 100, 1000] {
            let matched = (in_reach as f64 * 0.3).ceil() as u32;
            let ev = weekly(&[(in_reach, matched); 20]);
            let p = p_now(&ev);
            assert!(p > 0.99, "{in_reach} scans: {p}");
        }
    }

    #[test]
    fn one_that_stops_being_matched_falls_below_half_within_three_sessions() {
        for rate in [0.3, 0.6, 0.95] {
            let seen = (100.0 * rate) as u32;
            let mut counts = vec![(100, seen); 10];
            let mut fallen_after = None;
            for gone in 1..=3 {
                // Wrong matches at the false-match rate: one in 100 scans.
                counts.push((100, 1));
                if p_now(&weekly(&counts)) < 0.5 {
                    fallen_after = Some(gone);
                    break;
                }
            }
            assert!(
                fallen_after.is_some(),
                "rate {rate}: {}",
                p_now(&weekly(&counts))
            );
        }
    }

    #[test]
    fn a_landmark_rarely_in_reach_stays_near_its_prior() {
        // Fewer than 5 scans in reach per session: little evidence either way. Matched at
        // its typical rate, it is not flagged: 20 weekly sessions of 1-4 scans, the last
        // one a single unmatched scan.
        for rate in [0.25, 0.5, 0.9] {
            let mut counts: Vec<(u32, u32)> = (0..19)
                .map(|i| {
                    let n = 1 + i % 4;
                    (n, (n as f64 * rate).round() as u32)
                })
                .collect();
            counts.push((1, 0));
            let p = p_now(&weekly(&counts));
            assert!(p > 0.6, "rate {rate}: {p}");
        }
        // Four scans in reach once, none matched: close to the prior.
        let p = p_now(&weekly(&[(4, 0)]));
        assert!(p > 0.8, "{p}");
        // Random histories: only a chance run of misses flags one (measured: 40, 6 and 3
        // in 1,000 at rates 0.2, 0.5 and 0.9; the scans are taken as independent, so 8
        // misses in a row at rate 0.5 (0.4%) read as a removal).
        let mut rng = Rng::new(3);
        for (rate, most) in [(0.2, 60), (0.5, 12), (0.9, 8)] {
            let mut flagged = 0;
            for _ in 0..1000 {
                let counts: Vec<(u32, u32)> = (0..20)
                    .map(|_| {
                        let n = 1 + (rng.next_u64() % 4) as u32;
                        let k = (0..n).filter(|_| rng.uniform() < rate).count() as u32;
                        (n, k)
                    })
                    .collect();
                flagged += (p_now(&weekly(&counts)) < 0.5) as u32;
            }
            assert!(flagged <= most, "rate {rate}: {flagged} of 1000 flagged");
        }
    }

    #[test]
    fn no_evidence_is_no_estimate_and_the_counts_of_sessions_since_observed() {
        assert!(p_now(&[]).is_nan());
        assert!(p_now(&weekly(&[(0, 0), (0, 0)])).is_nan());
        let ev = weekly(&[(10, 4), (0, 0), (10, 0), (10, 0)]);
        let p = persistence(&ev, 0, 30 * DAY, &PersistenceParams::default());
        assert_eq!(p.sessions_since_observed, 2);
        let never = weekly(&[(10, 0), (10, 0)]);
        let q = persistence(&never, 0, 7 * DAY, &PersistenceParams::default());
        assert_eq!(q.sessions_since_observed, 2);
        assert!(!Persistence::NONE.vanished(0.5));
        assert!(q.vanished(0.5) == (q.probability < 0.5));
    }

    #[test]
    fn time_alone_lowers_it_as_the_survival_prior_says() {
        // Strong evidence at day 0, then nothing: the posterior is the survival since then.
        let ev = weekly(&[(1000, 900)]);
        let pp = PersistenceParams::default();
        let year = persistence(&ev, 0, 365 * DAY, &pp).probability;
        assert!((year - 0.5).abs() < 1e-6, "{year}");
    }

    #[test]
    fn parameters_are_checked() {
        let ok = PersistenceParams::default();
        assert!(ok.validate().is_ok());
        for (bad, name) in [
            (
                PersistenceParams {
                    false_match_rate: 0.0,
                    ..ok
                },
                "false_match_rate",
            ),
            (
                PersistenceParams {
                    detection_rate_prior_a: f64::NAN,
                    ..ok
                },
                "detection_rate_prior_a",
            ),
            (
                PersistenceParams {
                    removal_half_life_days: -1.0,
                    ..ok
                },
                "removal_half_life_days",
            ),
            (
                PersistenceParams {
                    persistence_min: 1.5,
                    ..ok
                },
                "persistence_min",
            ),
        ] {
            assert_eq!(bad.validate().unwrap_err().0, name);
        }
    }
}
