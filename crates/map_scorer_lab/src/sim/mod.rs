//! The built-in data set: a simulated campus driven once a week for half a year, like the
//! paper's (Berrio et al., Section IV: a 500 m loop, a VLP-16 detecting poles and corners, a
//! prior map from a single drive, weekly drives for six months, construction works).
//!
//! Pure and deterministic for a seed: [`world`] lays out the route and the objects,
//! [`drive`] simulates one week's drive (truth, detector, odometry, the localiser's pose and
//! its data association), seeded by [`crate::rng`]. Writing bags is the CLI's job
//! (`map_scorer simulate`).

mod detector;
pub mod drive;
pub mod localiser;
pub mod world;

pub use drive::{associate, DriveLog, DriveParams, MapLandmark, SimSensor};
pub use localiser::AssociationTruth;
pub use world::{Kind, World, WorldParams};

/// What to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Seed of everything.
    pub seed: u64,
    /// Drives, one a week, from week 0 (the mapping drive).
    pub weeks: u32,
    /// The last this many weeks are held out for evaluation.
    pub heldout: u32,
    /// World layout.
    pub world: WorldParams,
    /// Vehicle and sensors.
    pub drive: DriveParams,
}

/// The default seed (the demo's).
pub const DEFAULT_SEED: u64 = 7;
/// The default number of weekly drives (half a year, the demo's).
pub const DEFAULT_WEEKS: u32 = 26;
/// The default number of held-out weeks.
pub const DEFAULT_HELDOUT: u32 = 4;
/// The most weekly drives simulated: ten years. The bags stamp in 32-bit seconds from 2023
/// (ROS time runs out in 2038, about 740 weeks on), and so much data is no demo anyway.
pub const MAX_WEEKS: u32 = 520;

/// The construction week for `weeks` drives with `heldout` held out: the middle of the
/// training weeks (1 .. weeks - heldout), at least week 1. The one place it is decided:
/// [`WorldParams::default`] and [`SimConfig::new`] both use it.
pub fn construction_week(weeks: u32, heldout: u32) -> u32 {
    let training = weeks.saturating_sub(heldout).saturating_sub(1);
    (1 + training / 2).max(1)
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            seed: DEFAULT_SEED,
            weeks: DEFAULT_WEEKS,
            heldout: DEFAULT_HELDOUT,
            world: WorldParams::default(),
            drive: DriveParams::default(),
        }
    }
}

/// A configuration that cannot be simulated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct SimConfigError(pub String);

impl SimConfig {
    /// A config for `weeks` and `heldout`, with the construction week in the middle of the
    /// training weeks.
    pub fn new(seed: u64, weeks: u32, heldout: u32) -> Result<SimConfig, SimConfigError> {
        let mut c = SimConfig {
            seed,
            weeks,
            heldout,
            ..SimConfig::default()
        };
        c.validate()?;
        c.world.construction_week = construction_week(weeks, heldout);
        Ok(c)
    }

    /// Checks the week counts (never overflows, whatever they are).
    pub fn validate(&self) -> Result<(), SimConfigError> {
        if self.weeks < 3 {
            return Err(SimConfigError(format!(
                "--weeks must be at least 3 (a mapping drive, training and held-out weeks), got {}",
                self.weeks
            )));
        }
        if self.weeks > MAX_WEEKS {
            return Err(SimConfigError(format!(
                "--weeks must be at most {MAX_WEEKS} (ten years of weekly drives; the bags' \
                 32-bit ROS stamps run out about 740 weeks after the simulation's start), got {}",
                self.weeks
            )));
        }
        if self.heldout < 1 || self.heldout.saturating_add(2) > self.weeks {
            return Err(SimConfigError(format!(
                "--heldout must lie in 1..={} for {} weeks (week 0 maps, at least one week trains), got {}",
                self.weeks - 2,
                self.weeks,
                self.heldout
            )));
        }
        Ok(())
    }

    /// Weeks 1 .. weeks - heldout: the training sessions.
    pub fn training_weeks(&self) -> std::ops::Range<u32> {
        1..self.weeks.saturating_sub(self.heldout)
    }

    /// The held-out weeks.
    pub fn heldout_weeks(&self) -> std::ops::Range<u32> {
        self.weeks.saturating_sub(self.heldout)..self.weeks
    }
}

/// A simulated campus: the world, its mapping drive and the prior map built from it.
#[derive(Debug, Clone)]
pub struct Simulation {
    /// The configuration.
    pub config: SimConfig,
    /// The world.
    pub world: World,
    /// The prior map (from week 0).
    pub map: Vec<MapLandmark>,
    /// Per world object, its landmark's index in the map (None: not mapped).
    mapped: Vec<Option<usize>>,
}

/// One drive with the localiser's matches against the prior map.
#[derive(Debug, Clone)]
pub struct Week {
    /// The drive.
    pub log: DriveLog,
    /// Per scan, the associations (landmark index into the map, detection).
    pub matches: Vec<Vec<drive::Association>>,
    /// Per scan, per detection in its order: the prior-map id of its true source, -1 for
    /// clutter and objects the map does not hold (`/ground_truth/detections`).
    pub sources: Vec<Vec<i64>>,
}

impl Simulation {
    /// Lays out the world and builds the prior map from the mapping drive.
    pub fn new(config: SimConfig) -> Simulation {
        let world = World::generate(config.seed, config.world.clone());
        let mapping = drive::drive(&world, 0, config.seed, &config.drive);
        let map = drive::prior_map(&world, &mapping, config.seed);
        let mut mapped = vec![None; world.objects.len()];
        for (i, m) in map.iter().enumerate() {
            mapped[m.object] = Some(i);
        }
        Simulation {
            config,
            world,
            map,
            mapped,
        }
    }

    /// The map index of the landmark detection `d` truly came from (None: clutter, or an
    /// object the map does not hold).
    pub fn source(&self, d: &drive::Detection) -> Option<usize> {
        d.object.and_then(|o| self.mapped[o])
    }

    /// The prior-map id of `d`'s true source, -1 for none (as DetectionSources carries it).
    pub fn source_id(&self, d: &drive::Detection) -> i64 {
        self.source(d).map_or(-1, |i| self.map[i].id as i64)
    }

    /// The truth of a scan's detections, in their order: [`Simulation::source_id`] of each.
    pub fn sources(&self, scan: &drive::ScanSample) -> Vec<i64> {
        scan.detections.iter().map(|d| self.source_id(d)).collect()
    }

    /// How `matches` compare with the truth (see [`AssociationTruth`]).
    pub fn association_truth(&self, matches: &[Vec<drive::Association>]) -> AssociationTruth {
        AssociationTruth::count(&self.map, matches, |d| self.source(d))
    }

    /// The associations the localiser's rule would make with the true pose and `gate`
    /// metres, against the full prior map: the reference for what the map itself gets wrong.
    pub fn associate_with_truth(&self, log: &DriveLog, gate: f64) -> Vec<Vec<drive::Association>> {
        log.scans
            .iter()
            .map(|scan| {
                let pose = &log.truth[scan.pose_index];
                let drive = &self.config.drive;
                associate(&self.map, pose, scan, gate, &drive.sensor, drive.range_max)
            })
            .collect()
    }

    /// The drive of `week` and its matches.
    pub fn week(&self, week: u32) -> Week {
        let log = drive::drive(&self.world, week, self.config.seed, &self.config.drive);
        let matches = log
            .scans
            .iter()
            .map(|scan| {
                associate(
                    &self.map,
                    &log.localiser[scan.pose_index],
                    scan,
                    self.config.drive.gate_m,
                    &self.config.drive.sensor,
                    self.config.drive.range_max,
                )
            })
            .collect();
        let sources = log.scans.iter().map(|scan| self.sources(scan)).collect();
        Week {
            log,
            matches,
            sources,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_week_counts_are_refused_without_overflow() {
        let e = SimConfig::new(1, 5, u32::MAX).unwrap_err();
        assert!(e.0.contains("--heldout"), "{e}");
        let e = SimConfig::new(1, u32::MAX, 4).unwrap_err();
        assert!(e.0.contains("--weeks must be at most"), "{e}");
        assert!(SimConfig::new(1, MAX_WEEKS, 4).is_ok());
        assert!(SimConfig::new(1, 2, 1).is_err());
    }

    #[test]
    fn the_construction_week_has_one_source() {
        assert_eq!(
            SimConfig::default().world.construction_week,
            SimConfig::new(DEFAULT_SEED, DEFAULT_WEEKS, DEFAULT_HELDOUT)
                .unwrap()
                .world
                .construction_week
        );
        assert_eq!(construction_week(26, 4), 11);
        assert_eq!(construction_week(3, 1), 1);
    }

    #[test]
    fn source_ids_name_the_true_source_and_an_empty_scan_has_none() {
        let sim = Simulation::new(SimConfig::new(11, 14, 2).unwrap());
        let w = sim.week(sim.config.world.construction_week + 1);
        let (mut mapped, mut unmapped) = (0, 0);
        for (scan, ids) in w.log.scans.iter().zip(&w.sources) {
            assert_eq!(ids.len(), scan.detections.len());
            for (d, &id) in scan.detections.iter().zip(ids) {
                let truth = d
                    .object
                    .and_then(|o| sim.map.iter().find(|m| m.object == o))
                    .map_or(-1, |m| m.id as i64);
                assert_eq!(id, truth);
                if id < 0 {
                    unmapped += 1;
                } else {
                    mapped += 1;
                }
            }
        }
        assert!(
            mapped > 1000 && unmapped > 100,
            "{mapped} mapped, {unmapped} not"
        );
        // The replacement poles are objects the map does not hold.
        let added: Vec<usize> = sim
            .world
            .objects
            .iter()
            .filter(|o| o.added_week.is_some())
            .map(|o| o.index)
            .collect();
        assert!(sim.map.iter().all(|m| !added.contains(&m.object)));
        let empty = drive::ScanSample {
            t: 0.0,
            pose_index: 0,
            detections: Vec::new(),
        };
        assert!(sim.sources(&empty).is_empty());
    }

    #[test]
    fn stale_landmarks_capture_new_objects_detections_in_the_training_bags() {
        let sim = Simulation::new(SimConfig::default());
        let mut training = AssociationTruth::default();
        for week in [3, 9, 15] {
            let w = sim.week(week);
            training = training + sim.association_truth(&w.matches);
        }
        // The localiser takes new objects' detections onto stale landmarks, and the wrong
        // associations are mostly on them, not on statics.
        assert!(training.captured_unmapped > 50, "{training:?}");
        assert!(
            training.wrong_transient > 10 * training.wrong_static,
            "{training:?}"
        );
        assert!(training.wrong_rate() < 0.05, "{training:?}");
        // With the true pose and a filter's wider gate the held-out weeks go wrong more often.
        let w = sim.week(sim.config.heldout_weeks().start);
        let wide = sim.association_truth(&sim.associate_with_truth(&w.log, 0.5));
        assert!(wide.wrong_rate() > 0.015, "{wide:?}");
    }

    /// FNV-1a, 64 bit: a fixed, dependency-free digest (std's hashers may change between
    /// releases, and this digest is pinned below).
    fn fnv1a(bytes: &[u8]) -> u64 {
        bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
            (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
        })
    }

    /// Pins every simulated value of a small data set (world, prior map, the drives of
    /// three weeks both ways round and their matches), so that a refactor of the simulator
    /// is proven to make the same RNG draws in the same order. `{:?}` prints each f64 as
    /// its shortest round-trip text, so the digest sees every bit. (The simulation for the
    /// evaluation's own data association changed it: the detections' class, the added objects
    /// and the week's situations; with the situations off, the draws of everything else were
    /// checked to be the earlier ones.)
    #[test]
    fn a_small_simulation_is_pinned_to_its_digest() {
        let mut config = SimConfig::new(11, 3, 1).unwrap();
        config.drive.both_directions = true;
        let sim = Simulation::new(config);
        let mut text = format!(
            "{:?}\n{:?}\n{:?}\n{:?}\n",
            sim.world.objects, sim.world.slots, sim.world.week0_cars, sim.map
        );
        for week in 0..3 {
            let w = sim.week(week);
            text += &format!("{:?}\n{:?}\n", w.log, w.matches);
        }
        assert_eq!(
            fnv1a(text.as_bytes()),
            948853471888572016,
            "{} bytes",
            text.len()
        );
    }
}
