//! The localiser's side of the simulation: the prior map a SLAM run over the mapping drive
//! would build, and the localiser's gated nearest-neighbour association of each scan's
//! detections with that map.

use super::drive::{Detection, DriveLog, Sample, ScanSample, SimSensor};
use super::world::{Kind, World};
use crate::core::LandmarkClass;
use crate::rng::Rng;

/// A landmark of the prior map, with its ground truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapLandmark {
    /// The id matches refer to.
    pub id: u64,
    /// The world object it was mapped from.
    pub object: usize,
    /// Pole or corner.
    pub class: LandmarkClass,
    /// Mapped position (the object's, with the mapping error).
    pub position: [f64; 2],
    /// Ground-truth kind.
    pub kind: Kind,
    /// Construction week of a removed landmark.
    pub removed_week: Option<u32>,
}

/// Detections an object needs in the mapping drive to enter the prior map (a SLAM front end
/// confirms a feature before mapping it).
pub const MAP_MIN_DETECTIONS: usize = 3;

/// The prior map as a SLAM run over the mapping drive would build it: every object detected
/// at least [`MAP_MIN_DETECTIONS`] times, transients included, with 5 cm of mapping error.
/// Ids are 1000 .. 1000 + n in a seeded random order, and the map is listed by id, so that
/// neither an id nor a position in the map says anything about a landmark's kind (rankings
/// break score ties by id).
pub fn prior_map(world: &World, mapping: &DriveLog, seed: u64) -> Vec<MapLandmark> {
    let mut rng = Rng::fork(seed, 0x3A90_0001);
    let mut counts = vec![0usize; world.objects.len()];
    for scan in &mapping.scans {
        for d in &scan.detections {
            if let Some(o) = d.object {
                counts[o] += 1;
            }
        }
    }
    let mut map = Vec::new();
    for o in &world.objects {
        let noise = [rng.gauss(0.05), rng.gauss(0.05)];
        if counts[o.index] < MAP_MIN_DETECTIONS {
            continue;
        }
        map.push(MapLandmark {
            id: 0,
            object: o.index,
            class: o.class(),
            position: [o.position[0] + noise[0], o.position[1] + noise[1]],
            kind: o.kind,
            removed_week: o.removed_week,
        });
    }
    // A Fisher-Yates shuffle of the ids, from its own stream.
    let mut ids: Vec<u64> = (0..map.len() as u64).map(|i| 1000 + i).collect();
    let mut shuffle = Rng::fork(seed, 0x3A90_0002);
    for i in (1..ids.len()).rev() {
        let j = (shuffle.next_u64() % (i as u64 + 1)) as usize;
        ids.swap(i, j);
    }
    for (m, id) in map.iter_mut().zip(ids) {
        m.id = id;
    }
    map.sort_by_key(|m| m.id);
    map
}

/// One detection associated with a map landmark: (landmark index in the map, detection).
pub type Association = (usize, Detection);

/// The localiser's data association: each detection, placed in the map frame with the
/// localiser's pose, goes to the nearest landmark within the gate; a landmark takes at most
/// one detection per scan (the nearest). Detections of things the map does not hold match
/// nothing unless they happen to fall within the gate of a landmark.
pub fn associate(
    map: &[MapLandmark],
    pose: &Sample,
    scan: &ScanSample,
    gate: f64,
    sensor: &SimSensor,
    range_max: f64,
) -> Vec<Association> {
    let (sx, sy, _) = sensor.origin(pose);
    let near: Vec<usize> = (0..map.len())
        .filter(|&i| {
            let p = map[i].position;
            (p[0] - sx).hypot(p[1] - sy) <= range_max + gate
        })
        .collect();
    let mut candidates: Vec<(f64, usize, usize)> = Vec::new();
    for (k, d) in scan.detections.iter().enumerate() {
        let (x, y) = sensor.to_map(pose, d);
        let best = near
            .iter()
            .map(|&i| ((map[i].position[0] - x).hypot(map[i].position[1] - y), i))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((dist, i)) = best {
            if dist <= gate {
                candidates.push((dist, i, k));
            }
        }
    }
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut taken = vec![false; map.len()];
    let mut out: Vec<Association> = Vec::new();
    for (_, i, k) in candidates {
        if !taken[i] {
            taken[i] = true;
            out.push((i, scan.detections[k]));
        }
    }
    out.sort_by_key(|a| a.0);
    out
}

/// How associations compare with the truth: the matches, and those whose landmark is not
/// the detection's true source, by the landmark's ground-truth kind (a stale landmark, a
/// transient or removed one, that takes the detection of something new is what pruning
/// can prevent; a static one that does is not).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AssociationTruth {
    /// Associations counted.
    pub matches: usize,
    /// Wrong ones on static landmarks.
    pub wrong_static: usize,
    /// Wrong ones on transient landmarks (the mapping day's cars, people, ghosts).
    pub wrong_transient: usize,
    /// Wrong ones on removed landmarks (gone at the construction).
    pub wrong_removed: usize,
    /// Wrong ones (of any kind) whose detection came from nothing the map holds: a new
    /// object or clutter captured by a landmark.
    pub captured_unmapped: usize,
}

impl AssociationTruth {
    /// Counts `matches` (per scan) against the truth: `source(d)` is the map index of the
    /// landmark that detection `d` truly came from, None for anything the map does not hold.
    pub fn count(
        map: &[MapLandmark],
        matches: &[Vec<Association>],
        source: impl Fn(&Detection) -> Option<usize>,
    ) -> AssociationTruth {
        let mut t = AssociationTruth::default();
        for (i, d) in matches.iter().flatten() {
            t.matches += 1;
            let truth = source(d);
            if truth == Some(*i) {
                continue;
            }
            t.captured_unmapped += usize::from(truth.is_none());
            match map[*i].kind {
                Kind::Static => t.wrong_static += 1,
                Kind::Transient => t.wrong_transient += 1,
                Kind::Removed => t.wrong_removed += 1,
            }
        }
        t
    }

    /// Wrong associations of every kind.
    pub fn wrong(&self) -> usize {
        self.wrong_static + self.wrong_transient + self.wrong_removed
    }

    /// The wrong associations' share of the matches (0 when there are none).
    pub fn wrong_rate(&self) -> f64 {
        if self.matches == 0 {
            0.0
        } else {
            self.wrong() as f64 / self.matches as f64
        }
    }
}

/// The sum of two counts (the weeks of a set).
impl std::ops::Add for AssociationTruth {
    type Output = AssociationTruth;

    fn add(self, other: AssociationTruth) -> AssociationTruth {
        AssociationTruth {
            matches: self.matches + other.matches,
            wrong_static: self.wrong_static + other.wrong_static,
            wrong_transient: self.wrong_transient + other.wrong_transient,
            wrong_removed: self.wrong_removed + other.wrong_removed,
            captured_unmapped: self.captured_unmapped + other.captured_unmapped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn association_takes_the_nearest_within_the_gate() {
        let lm = |id, x, y| MapLandmark {
            id,
            object: 0,
            class: LandmarkClass::Pole,
            position: [x, y],
            kind: Kind::Static,
            removed_week: None,
        };
        let map = [lm(1, 10.0, 0.0), lm(2, 10.0, 0.8), lm(3, 0.0, 10.0)];
        let pose = Sample {
            t: 0.0,
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
        };
        let det = |range: f64, bearing: f64| Detection {
            range,
            bearing,
            object: None,
            class: LandmarkClass::Pole,
        };
        let scan = ScanSample {
            t: 0.0,
            pose_index: 0,
            detections: vec![det(10.0, 0.01), det(10.0, 0.0), det(5.0, 1.0)],
        };
        let a = associate(&map, &pose, &scan, 0.5, &SimSensor::lidar(), 30.0);
        // Both near detections go for landmark 0; the exact one wins; landmark 1 is 0.8 m
        // away from both (outside the gate); the third matches nothing.
        assert_eq!(a.len(), 1);
        assert_eq!(a[0].0, 0);
        assert_eq!(a[0].1.bearing, 0.0);
    }
}
