//! The evaluation's I/O. The lab's `eval` (the filter, the sweep, the association) is pure;
//! this reads what it evaluates from a state directory ([`state`]) and from held-out bags
//! ([`drives`]), and writes its tables and plots ([`outputs`]). `map_scorer eval` and the
//! demo both go through here, so the two evaluate alike.

pub mod drives;
pub mod outputs;
pub mod state;

use crate::eval::{parse_drop_rates, AssociationMode, Drive, Event, ScorerKind, SweepConfig};
use anyhow::{bail, Result};

/// `--association`'s values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum AssociationArg {
    /// Associate the raw detections against the evaluated map.
    Map,
    /// Use the localiser's recorded matches.
    Localiser,
}

/// The association mode for `drives`: the one asked for, which the bags must support, or
/// map when every drive carries detections and localiser when none does. A bag set in
/// which only some drives carry detections is an error unless the mode is given: the
/// figures of the two kinds of drive would not compare.
pub(crate) fn association_mode(
    asked: Option<AssociationArg>,
    drives: &[Drive],
    detections_topic: &str,
) -> Result<AssociationMode> {
    let without: Vec<&str> = drives
        .iter()
        .filter(|d| {
            !d.events
                .iter()
                .any(|e| matches!(e, Event::Detections { .. }))
        })
        .map(|d| d.name.as_str())
        .collect();
    match asked {
        Some(AssociationArg::Localiser) => Ok(AssociationMode::Localiser),
        Some(AssociationArg::Map) if without.is_empty() => Ok(AssociationMode::Map),
        Some(AssociationArg::Map) => bail!(
            "--association map needs raw detections on {detections_topic}, and these bags have none: {}",
            without.join(", ")
        ),
        None if without.is_empty() => Ok(AssociationMode::Map),
        None if without.len() == drives.len() => Ok(AssociationMode::Localiser),
        None => bail!(
            "only some bags carry raw detections on {detections_topic} (not: {}): give --association localiser \
             to evaluate all of them on the recorded matches",
            without.join(", ")
        ),
    }
}

/// The most random orders a sweep averages over (each is a full sweep of every drive).
pub(crate) const MAX_SEEDS: u32 = 10_000;

/// The sweep configuration from the command line's text.
pub(crate) fn sweep_config(
    drop_rates: &str,
    scorers: &str,
    seeds: u32,
    sigma_fail: f64,
    error_fail: f64,
) -> Result<SweepConfig> {
    let drop_rates =
        parse_drop_rates(drop_rates).map_err(|e| anyhow::anyhow!("--drop-rates: {e}"))?;
    let scorers = ScorerKind::parse_list(scorers).map_err(|e| anyhow::anyhow!("--scorers: {e}"))?;
    if seeds == 0 && scorers.contains(&ScorerKind::Random) {
        bail!("--seeds must be at least 1 for the random scorer");
    }
    if seeds > MAX_SEEDS {
        bail!("--seeds must be at most {MAX_SEEDS}, got {seeds}");
    }
    if !(sigma_fail > 0.0 && error_fail > 0.0) {
        bail!("--sigma-fail and --error-fail must be positive");
    }
    Ok(SweepConfig {
        drop_rates,
        scorers,
        seeds,
        sigma_fail_m: sigma_fail,
        error_fail_m: error_fail,
        // Decided from the bags ([`association_mode`]) once they are read.
        association: AssociationMode::Localiser,
        ..SweepConfig::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topics::DETECTIONS as DETECTIONS_TOPIC;

    #[test]
    fn seeds_are_capped() {
        let ok = sweep_config("0,0.5", "random", MAX_SEEDS, 1.0, 2.0);
        assert!(ok.is_ok());
        let e = sweep_config("0,0.5", "random", MAX_SEEDS + 1, 1.0, 2.0).unwrap_err();
        assert!(e.to_string().contains("--seeds must be at most"), "{e}");
    }

    #[test]
    fn the_association_mode_follows_the_bags_unless_given() {
        // Expected: all drives with detections -> map; none -> localiser; a mix -> an error
        // naming the drives without them, unless --association is given; map asked of
        // drives without detections -> an error naming them and the topic.
        let with = |name: &str| {
            let scan = Event::Detections {
                t: 0.0,
                detections: Vec::new(),
                sources: None,
            };
            Drive::new(name.into(), [0.0; 3], vec![scan])
        };
        let without = |name: &str| Drive::new(name.into(), [0.0; 3], Vec::new());
        let mode = |asked, drives: &[Drive]| association_mode(asked, drives, DETECTIONS_TOPIC);
        assert_eq!(
            mode(None, &[with("a"), with("b")]).unwrap(),
            AssociationMode::Map
        );
        assert_eq!(
            mode(None, &[without("a")]).unwrap(),
            AssociationMode::Localiser
        );
        let mixed = [with("a"), without("b")];
        let err = mode(None, &mixed).unwrap_err().to_string();
        assert!(
            err.contains("only some bags")
                && err.contains("not: b")
                && err.contains("--association"),
            "{err}"
        );
        assert_eq!(
            mode(Some(AssociationArg::Localiser), &mixed).unwrap(),
            AssociationMode::Localiser
        );
        let err = mode(Some(AssociationArg::Map), &mixed)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(DETECTIONS_TOPIC) && err.ends_with(": b"),
            "{err}"
        );
    }
}
