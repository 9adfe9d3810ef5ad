//! The selection in force: the prune mode an operator last asked for and the landmarks they
//! pinned. It is stored in the state (`selection.json`) and re-applied to the new scores at
//! every session end, refit and restart, so a decision sticks until it is changed: a
//! prune_map call sets it, mode auto returns to the automatic selection, pins stay until
//! cleared.

use super::modes::PruneMode;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

/// The prune mode and pins in force.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelectionInForce {
    /// The mode (and its argument).
    #[serde(with = "stored_mode")]
    pub mode: PruneMode,
    /// Ids an operator pinned to be kept, whatever their score.
    pub keep_ids: BTreeSet<u64>,
    /// Ids an operator pinned to be dropped, whatever their score.
    pub drop_ids: BTreeSet<u64>,
}

impl Default for SelectionInForce {
    fn default() -> Self {
        SelectionInForce {
            mode: PruneMode::Auto,
            keep_ids: BTreeSet::new(),
            drop_ids: BTreeSet::new(),
        }
    }
}

/// A change of pins, as a prune_map call asks for it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PinChange {
    /// Clear every pin first.
    pub clear: bool,
    /// Pin these to be kept.
    pub keep_ids: Vec<u64>,
    /// Pin these to be dropped.
    pub drop_ids: Vec<u64>,
}

/// Why a pin change was refused (nothing is changed then).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PinError {
    /// Ids no prior map ever held.
    #[error("unknown landmark ids {0:?}: no prior map holds them")]
    Unknown(Vec<u64>),
    /// Ids in both lists.
    #[error("ids {0:?} are in both keep_ids and drop_ids")]
    Both(Vec<u64>),
}

impl SelectionInForce {
    /// Applies `change`: clear first (when asked), then pin this call's ids; an id pinned
    /// one way and now pinned the other moves. `known` says whether an id is a landmark of
    /// the reference map (current or past). All or nothing: an error changes nothing.
    pub fn change_pins(
        &mut self,
        change: &PinChange,
        known: impl Fn(u64) -> bool,
    ) -> Result<(), PinError> {
        let keep: BTreeSet<u64> = change.keep_ids.iter().copied().collect();
        let drop: BTreeSet<u64> = change.drop_ids.iter().copied().collect();
        let both: Vec<u64> = keep.intersection(&drop).copied().collect();
        if !both.is_empty() {
            return Err(PinError::Both(both));
        }
        let unknown: Vec<u64> = keep
            .union(&drop)
            .copied()
            .filter(|&id| !known(id))
            .collect();
        if !unknown.is_empty() {
            return Err(PinError::Unknown(unknown));
        }
        if change.clear {
            self.keep_ids.clear();
            self.drop_ids.clear();
        }
        for id in keep {
            self.drop_ids.remove(&id);
            self.keep_ids.insert(id);
        }
        for id in drop {
            self.keep_ids.remove(&id);
            self.drop_ids.insert(id);
        }
        Ok(())
    }

    /// One line for logs and `state inspect`.
    pub fn describe(&self) -> String {
        let mode = match self.mode {
            PruneMode::Auto => "auto".to_string(),
            PruneMode::DropFraction(f) => format!("drop_fraction {f}"),
            PruneMode::KeepCount(k) => format!("keep_count {k}"),
        };
        format!(
            "mode {mode}; {} pinned kept, {} pinned dropped",
            self.keep_ids.len(),
            self.drop_ids.len()
        )
    }
}

/// The mode as JSON: `{"mode": "auto"}`, `{"mode": "drop_fraction", "drop_fraction": F}`,
/// `{"mode": "keep_count", "keep_count": K}`.
mod stored_mode {
    use super::PruneMode;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
    enum Stored {
        Auto,
        DropFraction { drop_fraction: f64 },
        KeepCount { keep_count: u64 },
    }

    pub fn serialize<S: Serializer>(mode: &PruneMode, s: S) -> Result<S::Ok, S::Error> {
        match *mode {
            PruneMode::Auto => Stored::Auto,
            PruneMode::DropFraction(drop_fraction) => Stored::DropFraction { drop_fraction },
            PruneMode::KeepCount(keep_count) => Stored::KeepCount { keep_count },
        }
        .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<PruneMode, D::Error> {
        Ok(match Stored::deserialize(d)? {
            Stored::Auto => PruneMode::Auto,
            Stored::DropFraction { drop_fraction } => {
                if !(0.0..1.0).contains(&drop_fraction) {
                    return Err(serde::de::Error::custom(format!(
                        "drop_fraction must lie in [0, 1), got {drop_fraction}"
                    )));
                }
                PruneMode::DropFraction(drop_fraction)
            }
            Stored::KeepCount { keep_count } => PruneMode::KeepCount(keep_count),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn change(clear: bool, keep: &[u64], drop: &[u64]) -> PinChange {
        PinChange {
            clear,
            keep_ids: keep.to_vec(),
            drop_ids: drop.to_vec(),
        }
    }

    #[test]
    fn pins_move_clear_and_refuse_all_or_nothing() {
        let known = |id: u64| id < 100;
        let mut s = SelectionInForce::default();
        s.change_pins(&change(false, &[1, 2], &[3]), known).unwrap();
        s.change_pins(&change(false, &[3], &[1]), known).unwrap();
        assert_eq!(s.keep_ids, BTreeSet::from([2, 3]));
        assert_eq!(s.drop_ids, BTreeSet::from([1]));
        let before = s.clone();
        assert_eq!(
            s.change_pins(&change(true, &[5, 500], &[]), known),
            Err(PinError::Unknown(vec![500]))
        );
        assert_eq!(
            s.change_pins(&change(true, &[5, 6], &[6]), known),
            Err(PinError::Both(vec![6]))
        );
        assert_eq!(s, before, "a refused change changes nothing");
        s.change_pins(&change(true, &[7], &[]), known).unwrap();
        assert_eq!(s.keep_ids, BTreeSet::from([7]));
        assert!(s.drop_ids.is_empty());
    }

    #[test]
    fn the_mode_round_trips_through_json_and_bad_values_are_refused() {
        for mode in [
            PruneMode::Auto,
            PruneMode::DropFraction(0.25),
            PruneMode::KeepCount(12),
        ] {
            let s = SelectionInForce {
                mode,
                keep_ids: BTreeSet::from([4]),
                drop_ids: BTreeSet::new(),
            };
            let json = serde_json::to_string(&s).unwrap();
            assert_eq!(serde_json::from_str::<SelectionInForce>(&json).unwrap(), s);
        }
        let json =
            r#"{"mode":{"mode":"drop_fraction","drop_fraction":1.5},"keep_ids":[],"drop_ids":[]}"#;
        assert!(serde_json::from_str::<SelectionInForce>(json).is_err());
    }
}
