//! The prior map as the core knows it: every landmark id ever seen (a newer map adds ids and
//! moves others; ids it leaves out are kept, marked absent, so their history stays), a grid
//! index over positions, and the concentration ratio, which depends on the map alone.

use super::events::{LandmarkClass, PriorLandmark, Stamp};
use super::spatial::{GridIndex, IntMap};
use serde::{Deserialize, Serialize};

/// A landmark with its standing in the latest prior map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LandmarkInfo {
    /// Prior-map id.
    pub id: u64,
    /// Pole, corner or unknown.
    pub class: LandmarkClass,
    /// Map-frame position, metres.
    pub position: [f64; 3],
    /// Whether the latest prior map holds this landmark.
    pub in_latest_map: bool,
    /// The header stamp of the newest prior map that held it (None: a map file's, which
    /// has no stamp; left out of landmarks.json then). `state merge` takes each landmark from
    /// the state whose map of it is the newest.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_stamp: Option<Stamp>,
}

/// What a new prior map changed.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MapUpdate {
    /// Ids not known before.
    pub added: Vec<u64>,
    /// Known ids at a new position.
    pub moved: Vec<u64>,
    /// Known ids with a new class.
    pub reclassified: Vec<u64>,
    /// Known ids the new map leaves out (kept, with their history).
    pub missing: Vec<u64>,
    /// Known ids an earlier map left out that this one holds again.
    pub returned: Vec<u64>,
    /// Known ids with nothing changed.
    pub unchanged: usize,
    /// Entries refused: (id, reason), e.g. a NaN position or a repeated id.
    pub rejected: Vec<(u64, String)>,
    /// Whether the map gave a landmark another [`LandmarkInfo::map_stamp`] (the table
    /// then differs from the stored one, though no landmark changed).
    #[serde(skip)]
    pub restamped: bool,
}

impl MapUpdate {
    /// Whether anything changed.
    pub fn changed(&self) -> bool {
        !(self.added.is_empty()
            && self.moved.is_empty()
            && self.reclassified.is_empty()
            && self.missing.is_empty()
            && self.returned.is_empty())
    }

    /// One line for a log.
    pub fn summary(&self) -> String {
        format!(
            "{} added, {} moved, {} reclassified, {} missing from the new map, {} back in it, {} \
             unchanged, {} rejected",
            self.added.len(),
            self.moved.len(),
            self.reclassified.len(),
            self.missing.len(),
            self.returned.len(),
            self.unchanged,
            self.rejected.len()
        )
    }
}

/// All landmarks ever in a prior map, in the order first seen (their index).
#[derive(Debug, Clone, Default)]
pub struct LandmarkTable {
    landmarks: Vec<LandmarkInfo>,
    index_of: IntMap<u64, u32>,
    grid: GridIndex,
    concentration: Vec<f64>,
    /// Counts the rebuilds of the grid, so that what was gathered from an older one
    /// (`spatial::Neighbourhood`) is known to be stale.
    generation: u64,
}

impl LandmarkTable {
    /// Number of landmarks known.
    pub fn len(&self) -> usize {
        self.landmarks.len()
    }

    /// No landmark known yet.
    pub fn is_empty(&self) -> bool {
        self.landmarks.is_empty()
    }

    /// The landmarks by index.
    pub fn all(&self) -> &[LandmarkInfo] {
        &self.landmarks
    }

    /// The index of a landmark id.
    #[inline]
    pub fn index(&self, id: u64) -> Option<u32> {
        self.index_of.get(&id).copied()
    }

    /// The grid over landmark positions (by index).
    pub fn grid(&self) -> &GridIndex {
        &self.grid
    }

    /// Which build of the grid is current (changes whenever a map is applied).
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// Cr_n by index.
    pub fn concentration(&self) -> &[f64] {
        &self.concentration
    }

    /// Applies a (new) prior map; `neighbour_radius` and `cell` set the concentration
    /// neighbourhood and the grid cell.
    pub fn apply(
        &mut self,
        map: &[PriorLandmark],
        stamp: Option<Stamp>,
        neighbour_radius: f64,
        cell: f64,
    ) -> MapUpdate {
        let mut update = MapUpdate::default();
        let mut present = vec![false; self.landmarks.len()];
        let mut seen_now: IntMap<u64, ()> = IntMap::default();
        for lm in map {
            if !lm.position.iter().all(|v| v.is_finite()) {
                update
                    .rejected
                    .push((lm.id, format!("non-finite position {:?}", lm.position)));
                continue;
            }
            if seen_now.insert(lm.id, ()).is_some() {
                update
                    .rejected
                    .push((lm.id, "id repeated in the same map (first kept)".into()));
                continue;
            }
            match self.index_of.get(&lm.id) {
                Some(&i) => {
                    let known = &mut self.landmarks[i as usize];
                    present[i as usize] = true;
                    let mut same = true;
                    if known.position != lm.position {
                        known.position = lm.position;
                        update.moved.push(lm.id);
                        same = false;
                    }
                    if known.class != lm.class {
                        known.class = lm.class;
                        update.reclassified.push(lm.id);
                        same = false;
                    }
                    if !known.in_latest_map {
                        // Left out by an earlier map: its decision (not in the map) changes.
                        update.returned.push(lm.id);
                        same = false;
                    }
                    known.in_latest_map = true;
                    if known.map_stamp != stamp {
                        known.map_stamp = stamp;
                        update.restamped = true;
                    }
                    if same {
                        update.unchanged += 1;
                    }
                }
                None => {
                    self.index_of.insert(lm.id, self.landmarks.len() as u32);
                    self.landmarks.push(LandmarkInfo {
                        id: lm.id,
                        class: lm.class,
                        position: lm.position,
                        in_latest_map: true,
                        map_stamp: stamp,
                    });
                    update.added.push(lm.id);
                }
            }
        }
        for (i, was_present) in present.iter().enumerate() {
            if !was_present && self.landmarks[i].in_latest_map {
                self.landmarks[i].in_latest_map = false;
                update.missing.push(self.landmarks[i].id);
            }
        }
        self.rebuild(neighbour_radius, cell);
        update
    }

    /// Restores a table saved by [`LandmarkTable::all`].
    pub fn restore(landmarks: Vec<LandmarkInfo>, neighbour_radius: f64, cell: f64) -> Self {
        let index_of = landmarks
            .iter()
            .enumerate()
            .map(|(i, l)| (l.id, i as u32))
            .collect();
        let mut table = LandmarkTable {
            landmarks,
            index_of,
            ..Default::default()
        };
        table.rebuild(neighbour_radius, cell);
        table
    }

    fn rebuild(&mut self, neighbour_radius: f64, cell: f64) {
        let points = self
            .landmarks
            .iter()
            .map(|l| [l.position[0], l.position[1]])
            .collect();
        self.grid = GridIndex::build(points, cell);
        self.generation += 1;
        self.concentration = (0..self.landmarks.len())
            .map(|n| self.concentration_ratio(n, neighbour_radius))
            .collect();
    }

    /// Cr at a point that is not a landmark (a candidate's): as
    /// [`LandmarkTable::concentration_ratio`], over the landmarks of the latest map within
    /// `radius` of `p`.
    pub fn concentration_at(&self, p: [f64; 2], radius: f64) -> f64 {
        self.concentration_around(p, radius, None)
    }

    /// Cr_n = max_i(df_n-i) / sum_i(df_n-i) over the other landmarks i of the latest map
    /// within the radius (Berrio et al., the concentration-ratio equation). 1.0 with no
    /// neighbour (the sparsest case). Neighbours all at distance 0 (duplicated landmarks)
    /// give 1/k, the limit of k neighbours at one equal distance.
    fn concentration_ratio(&self, n: usize, radius: f64) -> f64 {
        let p = self.landmarks[n].position;
        self.concentration_around([p[0], p[1]], radius, Some(n))
    }

    /// Cr over the latest map's landmarks within `radius` of `p`, `except` left out.
    fn concentration_around(&self, p: [f64; 2], radius: f64, except: Option<usize>) -> f64 {
        let (mut max, mut sum, mut count) = (0.0f64, 0.0f64, 0usize);
        self.grid.within(p[0], p[1], radius, |i, d| {
            if Some(i as usize) != except && self.landmarks[i as usize].in_latest_map {
                max = max.max(d);
                sum += d;
                count += 1;
            }
        });
        match count {
            0 => 1.0,
            _ if sum == 0.0 => 1.0 / count as f64,
            _ => max / sum,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lm(id: u64, x: f64, y: f64) -> PriorLandmark {
        PriorLandmark {
            id,
            class: LandmarkClass::Pole,
            position: [x, y, 0.0],
        }
    }

    #[test]
    fn concentration_by_hand() {
        let mut t = LandmarkTable::default();
        t.apply(
            &[
                lm(1, 0.0, 0.0),
                lm(2, 10.0, 0.0),
                lm(3, 0.0, 20.0),
                lm(4, 100.0, 100.0),
            ],
            None,
            30.0,
            30.0,
        );
        let cr = t.concentration();
        // landmark 1: neighbours at 10 and 20 -> 20 / 30
        assert!((cr[0] - 20.0 / 30.0).abs() < 1e-12);
        // landmark 2: neighbours at 10 and sqrt(500) = 22.36
        let d = 500f64.sqrt();
        assert!((cr[1] - d / (10.0 + d)).abs() < 1e-12);
        // landmark 4: none within 30 m
        assert_eq!(cr[3], 1.0);
    }

    #[test]
    fn one_neighbour_gives_one_and_duplicates_give_one_over_k() {
        let mut t = LandmarkTable::default();
        t.apply(&[lm(1, 0.0, 0.0), lm(2, 5.0, 0.0)], None, 30.0, 30.0);
        assert_eq!(t.concentration(), &[1.0, 1.0]);
        let mut t = LandmarkTable::default();
        t.apply(
            &[lm(1, 0.0, 0.0), lm(2, 0.0, 0.0), lm(3, 0.0, 0.0)],
            None,
            30.0,
            30.0,
        );
        assert_eq!(t.concentration(), &[0.5, 0.5, 0.5]);
    }

    #[test]
    fn a_new_map_adds_moves_and_keeps_the_missing() {
        let mut t = LandmarkTable::default();
        let first = t.apply(&[lm(1, 0.0, 0.0), lm(2, 5.0, 0.0)], None, 30.0, 30.0);
        assert_eq!(first.added, vec![1, 2]);
        let second = t.apply(
            &[
                lm(2, 6.0, 0.0),
                lm(3, 1.0, 1.0),
                lm(3, 2.0, 2.0),
                lm(9, f64::NAN, 0.0),
            ],
            None,
            30.0,
            30.0,
        );
        assert_eq!(second.added, vec![3]);
        assert_eq!(second.moved, vec![2]);
        assert_eq!(second.missing, vec![1]);
        assert_eq!(second.rejected.len(), 2);
        assert!(second.changed());
        assert_eq!(t.len(), 3);
        assert!(!t.all()[0].in_latest_map);
        assert_eq!(t.all()[1].position[0], 6.0);
        assert_eq!(t.index(3), Some(2));
        // Landmark 1 left the map: it no longer counts as anyone's neighbour, so 2 and 3
        // each have one neighbour; its own ratio still reads the latest map around it.
        assert_eq!(t.concentration()[1], 1.0);
        assert_eq!(t.concentration()[2], 1.0);
        let expected = 6.0 / (6.0 + 2f64.sqrt());
        assert!((t.concentration()[0] - expected).abs() < 1e-12);
        // Landmark 1 back where it was: a change (its decision is no longer "not in the
        // map"), though nothing moved; the same map again changes nothing.
        let map = [lm(1, 0.0, 0.0), lm(2, 6.0, 0.0), lm(3, 1.0, 1.0)];
        let third = t.apply(&map, None, 30.0, 30.0);
        assert_eq!((third.returned.clone(), third.unchanged), (vec![1], 2));
        assert!(third.changed() && t.all()[0].in_latest_map);
        assert!(!t.apply(&map, None, 30.0, 30.0).changed());
    }
}
