//! The simulated campus: a ~510 m closed loop (a rounded rectangle with a bump on each long
//! side, like the paper's drive around a quadrangle), the objects along it, and the parking
//! slots whose cars come and go.
//!
//! Objects are of three kinds, as the paper's results describe: static ones (poles, building
//! corners) that persist; transient ones (corners of the cars parked during the mapping
//! drive, pedestrians, mistaken detections) present in week 0 and rarely or never again; and
//! removed ones, static until a construction week, then gone. The layout mixes dense
//! stretches (building fronts: many corners and poles) with sparse ones (a pole every ~45 m
//! on one side), because the concentration ratio Cr_n and the localisation evaluation are
//! about exactly that contrast.
//!
//! The world also makes the situations in which a stale landmark does harm, because it can
//! capture the detection of something new nearby: the construction puts some removed poles
//! back up a few metres away (objects added that week, in no prior map), and the week's scene
//! ([`super::drive`]) parks cars near the mapping day's car spots and puts people and clutter
//! near the mapping day's landmarks.

use crate::core::LandmarkClass;
use crate::rng::Rng;

/// A point of the route: position and heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoutePoint {
    /// Position, metres (map frame).
    pub x: f64,
    /// Position, metres.
    pub y: f64,
    /// Direction of travel at increasing arc length, radians.
    pub heading: f64,
}

impl RoutePoint {
    /// The point `lateral` metres to the left of this one.
    pub fn offset(&self, lateral: f64) -> [f64; 2] {
        [
            self.x - lateral * self.heading.sin(),
            self.y + lateral * self.heading.cos(),
        ]
    }
}

/// The closed centreline, parametrised by arc length.
#[derive(Debug, Clone)]
pub struct Route {
    points: Vec<[f64; 2]>,
    headings: Vec<f64>,
    cumulative: Vec<f64>,
    length: f64,
}

/// Spacing of the centreline's vertices, metres.
const VERTEX_SPACING: f64 = 0.5;

impl Route {
    /// The campus loop, driven clockwise: 180 m x 90 m with 18 m corner radii, an outward
    /// bump of 6 m on the top side and an inward one of 5 m on the bottom side (so the road
    /// has gentle curves as well as sharp corners).
    pub fn campus() -> Route {
        let (w, h, r) = (180.0f64, 90.0f64, 18.0f64);
        let long = w - 2.0 * r;
        let short = h - 2.0 * r;
        // (straight length, bump amplitude to the left of travel) then a right-hand quarter
        // turn, four times: top (east), right side (south), bottom (west), left side (north).
        let sides = [(long, 6.0), (short, 0.0), (long, -5.0), (short, 0.0)];
        let mut points = Vec::new();
        let mut pos = [r, h];
        let mut heading = 0.0f64;
        for (length, bump) in sides {
            let n = (length / VERTEX_SPACING).round() as usize;
            for i in 0..n {
                let u = i as f64 * length / n as f64;
                // sin^2 bump: zero offset and zero slope at both ends of the side.
                let lateral = bump * (std::f64::consts::PI * u / length).sin().powi(2);
                points.push([
                    pos[0] + u * heading.cos() - lateral * heading.sin(),
                    pos[1] + u * heading.sin() + lateral * heading.cos(),
                ]);
            }
            pos = [
                pos[0] + length * heading.cos(),
                pos[1] + length * heading.sin(),
            ];
            // Quarter turn to the right about the centre r to the right of travel.
            let centre = [pos[0] + r * heading.sin(), pos[1] - r * heading.cos()];
            let steps = (r * std::f64::consts::FRAC_PI_2 / VERTEX_SPACING).round() as usize;
            let start = heading + std::f64::consts::FRAC_PI_2; // angle of pos about centre
            for i in 0..steps {
                let a = start - std::f64::consts::FRAC_PI_2 * i as f64 / steps as f64;
                points.push([centre[0] + r * a.cos(), centre[1] + r * a.sin()]);
            }
            heading -= std::f64::consts::FRAC_PI_2;
            pos = [
                centre[0] + r * (start - std::f64::consts::FRAC_PI_2).cos(),
                centre[1] + r * (start - std::f64::consts::FRAC_PI_2).sin(),
            ];
        }
        let n = points.len();
        let mut cumulative = Vec::with_capacity(n + 1);
        let mut s = 0.0;
        for i in 0..n {
            cumulative.push(s);
            let (a, b) = (points[i], points[(i + 1) % n]);
            s += (b[0] - a[0]).hypot(b[1] - a[1]);
        }
        cumulative.push(s);
        // Heading at a vertex: the direction of the chord through its neighbours, so that
        // interpolated headings turn smoothly (no yaw-rate spikes at the vertices).
        let headings = (0..n)
            .map(|i| {
                let (a, b) = (points[(i + n - 1) % n], points[(i + 1) % n]);
                (b[1] - a[1]).atan2(b[0] - a[0])
            })
            .collect();
        Route {
            points,
            headings,
            cumulative,
            length: s,
        }
    }

    /// Length of the loop, metres.
    pub fn length(&self) -> f64 {
        self.length
    }

    /// The point at arc length `s` (any real: the loop wraps).
    pub fn at(&self, s: f64) -> RoutePoint {
        let s = s.rem_euclid(self.length);
        let i = match self.cumulative.binary_search_by(|c| c.total_cmp(&s)) {
            Ok(i) => i.min(self.points.len() - 1),
            Err(i) => i - 1,
        };
        let n = self.points.len();
        let j = (i + 1) % n;
        let span = self.cumulative[i + 1] - self.cumulative[i];
        let f = if span > 0.0 {
            (s - self.cumulative[i]) / span
        } else {
            0.0
        };
        let (a, b) = (self.points[i], self.points[j]);
        let (ha, hb) = (self.headings[i], self.headings[j]);
        let dh = (hb - ha + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        RoutePoint {
            x: a[0] + f * (b[0] - a[0]),
            y: a[1] + f * (b[1] - a[1]),
            heading: ha + f * dh,
        }
    }

    /// Curvature at `s` (1/m, positive turning left), from the heading change over +-2 m.
    pub fn curvature(&self, s: f64) -> f64 {
        let (a, b) = (self.at(s - 2.0).heading, self.at(s + 2.0).heading);
        let dh =
            (b - a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        dh / 4.0
    }

    /// The centreline as a polyline (for plots).
    pub fn polyline(&self) -> &[[f64; 2]] {
        &self.points
    }
}

/// Ground-truth kind of a landmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// Persists every week.
    Static,
    /// Seen in the mapping drive, rarely or never again.
    Transient,
    /// Static until its construction week, then gone.
    Removed,
}

impl Kind {
    /// `static`, `transient` or `removed`, as ground_truth.csv writes it.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Static => "static",
            Kind::Transient => "transient",
            Kind::Removed => "removed",
        }
    }

    /// Reads what [`Kind::name`] writes.
    pub fn parse(text: &str) -> Option<Kind> {
        match text {
            "static" => Some(Kind::Static),
            "transient" => Some(Kind::Transient),
            "removed" => Some(Kind::Removed),
            _ => None,
        }
    }
}

/// What physical thing an object is (drives its detection probability and presence).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// A lamp post, sign or bollard.
    Pole,
    /// A building or wall corner.
    Corner,
    /// A corner of a car parked during the mapping drive.
    ParkedCar,
    /// A pedestrian standing during the mapping drive.
    Pedestrian,
    /// A mistaken detection (vegetation, a reflection) during the mapping drive.
    Ghost,
}

/// One object of the world.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// Index in [`World::objects`].
    pub index: usize,
    /// Ground-truth kind.
    pub kind: Kind,
    /// What it is.
    pub source: Source,
    /// Map-frame position, metres.
    pub position: [f64; 2],
    /// Per-scan probability that the detector reports it when in range and not occluded
    /// (before the range fall-off): some poles are thin, some corners rounded.
    pub detect_p: f64,
    /// The week from which a removed object is gone.
    pub removed_week: Option<u32>,
    /// The parking slot of a parked-car corner.
    pub slot: Option<usize>,
    /// The week from which an added object stands (a pole put up at the construction to
    /// replace a removed one); None: it stands from week 0.
    pub added_week: Option<u32>,
}

impl Object {
    /// The landmark class the map gives it (poles and pole-like transients as poles).
    pub fn class(&self) -> LandmarkClass {
        match self.source {
            Source::Corner | Source::ParkedCar => LandmarkClass::Corner,
            _ => LandmarkClass::Pole,
        }
    }
}

/// A parking place beside the road.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slot {
    /// Arc length of its centre.
    pub s: f64,
    /// Lateral offset of the car's centre (left positive), metres.
    pub lateral: f64,
}

/// A stretch of road and how furnished it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Density {
    /// Building fronts both sides: corners ~7 m apart, poles ~12 m, parking.
    Dense,
    /// Poles both sides ~16 m apart, parking on one side.
    Medium,
    /// A pole every ~45 m, alternating sides.
    Sparse,
}

/// The stretches as fractions of the loop's length (from the start of the top side).
pub const STRETCHES: [(f64, f64, Density); 5] = [
    (0.00, 0.22, Density::Dense),
    (0.22, 0.36, Density::Sparse),
    (0.36, 0.52, Density::Medium),
    (0.52, 0.67, Density::Sparse),
    (0.67, 1.00, Density::Dense),
];

/// How the world is laid out (the defaults are the demo's campus).
///
/// The situations' offsets start at 0.3 m because the simulated localiser's gate (0.3 m, with
/// its near-perfect pose) takes only the nearest of them, rarely, so the training bags' matches
/// and the scores built from them stay close to those of a world without them (a stale
/// landmark that takes a whole pass of a new object's detections looks, to the predictors,
/// like a landmark seen once); a filter's own pose and its wider gate (an EKF's chi-square
/// gate is about 0.5 m at its usual covariance) take many of those within 0.3-1 m, which is
/// the harm a pruned map avoids. Log-uniform, so that as many fall within 0.3-0.6 m as within
/// 1.5-3 m.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldParams {
    /// Week of the construction works: removed objects are gone from this week on.
    pub construction_week: u32,
    /// Fraction of parking slots occupied during the mapping drive (a busy weekday: the
    /// kerb was full of delivery vans and visitors' cars).
    pub parking_occupancy: f64,
    /// Fraction occupied in the later weeks (drives at other hours and days; the kerbs are
    /// loading zones, mostly free).
    pub parking_occupancy_later: f64,
    /// Pedestrians standing by the road during the mapping drive.
    pub pedestrians: usize,
    /// Mistaken detections during the mapping drive.
    pub ghosts: usize,
    /// Fraction of the removed poles that the construction replaces with a new pole nearby
    /// (a relocated lamp post or sign): an object the prior map does not hold.
    pub replaced_poles: f64,
    /// How far a replacement pole stands from the removed one, metres, log-uniform.
    pub replaced_pole_offset_m: (f64, f64),
    /// Per later week, the probability that a mapping-day car's slot, left free by the
    /// week's own parking, takes a car parked near but not at the mapped car's spot (the
    /// kerb by a door is popular): its corners land near the stale corner landmarks.
    pub near_spot_parking: f64,
    /// How far along the kerb such a car stands from the mapped one, metres, log-uniform,
    /// either way.
    pub near_spot_offset_m: (f64, f64),
    /// Per later week, the probability that someone stands near a mapping-day pedestrian's
    /// spot (people wait at the same doors and stops).
    pub pedestrian_spot_return: f64,
    /// Per later week, the probability that a mapping-day mistaken detection's cause (a
    /// shrub, a reflective pane) yields clutter near the same spot again.
    pub ghost_spot_return: f64,
    /// How far those people and that clutter are from the mapped spot, metres, log-uniform.
    pub spot_offset_m: (f64, f64),
    /// People standing near a static pole or corner in each later week (beside a lamp post,
    /// at a building's corner).
    pub pedestrians_near_statics: usize,
    /// How far those people are from the static landmark, metres, log-uniform: beyond the
    /// nearest ranges above, so that they rarely take a static landmark's match.
    pub near_static_offset_m: (f64, f64),
}

impl Default for WorldParams {
    fn default() -> Self {
        WorldParams {
            construction_week: super::construction_week(
                super::DEFAULT_WEEKS,
                super::DEFAULT_HELDOUT,
            ),
            parking_occupancy: 0.55,
            parking_occupancy_later: 0.12,
            pedestrians: 24,
            ghosts: 20,
            replaced_poles: 0.5,
            replaced_pole_offset_m: (0.3, 4.0),
            near_spot_parking: 0.1,
            near_spot_offset_m: (0.3, 3.0),
            pedestrian_spot_return: 0.1,
            ghost_spot_return: 0.1,
            spot_offset_m: (0.3, 2.5),
            pedestrians_near_statics: 8,
            near_static_offset_m: (0.8, 3.0),
        }
    }
}

/// Half the length of a car, and the half width, metres.
pub const CAR_HALF_LENGTH: f64 = 2.2;
/// Half the width of a car, metres.
pub const CAR_HALF_WIDTH: f64 = 0.9;

/// The world: route, objects, parking slots.
#[derive(Debug, Clone)]
pub struct World {
    /// The centreline.
    pub route: Route,
    /// Every object that exists in some week, including the week-0 transients.
    pub objects: Vec<Object>,
    /// Parking places.
    pub slots: Vec<Slot>,
    /// Slots occupied during the mapping drive (their cars' corners are objects).
    pub week0_cars: Vec<usize>,
    /// Layout parameters.
    pub params: WorldParams,
}

impl World {
    /// Generates the campus for `seed`: furnishes each stretch, marks the construction site,
    /// parks the mapping drive's cars and places its pedestrians and ghosts, in that order
    /// (the order of the random draws, which fixes the world for a seed), then puts up the
    /// construction's replacement poles.
    pub fn generate(seed: u64, params: WorldParams) -> World {
        let route = Route::campus();
        let length = route.length();
        let mut layout = Layout {
            route: &route,
            rng: Rng::fork(seed, 0x5EED_0001),
            objects: Vec::new(),
            slots: Vec::new(),
        };
        for (f0, f1, density) in STRETCHES {
            let (s0, s1) = (f0 * length, f1 * length);
            match density {
                Density::Dense => layout.dense(s0, s1),
                Density::Medium => layout.medium(s0, s1),
                Density::Sparse => layout.sparse(s0, s1),
            }
        }
        layout.construction_site(params.construction_week);
        let week0_cars = layout.week0_cars(params.parking_occupancy);
        layout.pedestrians(params.pedestrians);
        layout.ghosts(params.ghosts);
        // The replacements come last, from their own stream, so that the objects and draws
        // before them are those of a world without them.
        layout.rng = Rng::fork(seed, 0x5EED_0002);
        layout.replacement_poles(&params);
        let Layout { objects, slots, .. } = layout;
        World {
            route,
            objects,
            slots,
            week0_cars,
            params,
        }
    }

    /// Whether `object` stands in `week` (parked cars returning are the drive's business).
    pub fn present(&self, object: &Object, week: u32) -> bool {
        match object.kind {
            Kind::Static => week >= object.added_week.unwrap_or(0),
            Kind::Removed => week < object.removed_week.unwrap_or(u32::MAX),
            Kind::Transient => week == 0,
        }
    }
}

/// A world being laid out: the objects and slots so far and the one random stream they are
/// drawn from.
struct Layout<'r> {
    route: &'r Route,
    rng: Rng,
    objects: Vec<Object>,
    slots: Vec<Slot>,
}

impl Layout<'_> {
    /// Adds an object (not removed: [`Layout::construction_site`] decides that later).
    fn push(
        &mut self,
        kind: Kind,
        source: Source,
        position: [f64; 2],
        detect_p: f64,
        slot: Option<usize>,
    ) {
        let index = self.objects.len();
        self.objects.push(Object {
            index,
            kind,
            source,
            position,
            detect_p,
            removed_week: None,
            slot,
            added_week: None,
        });
    }

    /// Building fronts on both sides of `s0 .. s1`: corners 5-9 m apart, poles 9-15 m, and
    /// parking on the left, so that this stretch is where landmarks crowd (high Cr_n).
    fn dense(&mut self, s0: f64, s1: f64) {
        let route = self.route;
        for side in [-1.0, 1.0] {
            let mut s = s0 + self.rng.range(0.0, 4.0);
            while s < s1 {
                let p = route.at(s).offset(side * self.rng.range(9.0, 16.0));
                let dp = self.rng.range(0.75, 0.95);
                self.push(Kind::Static, Source::Corner, p, dp, None);
                s += self.rng.range(5.0, 9.0);
            }
            let mut s = s0 + self.rng.range(0.0, 6.0);
            while s < s1 {
                let p = route.at(s).offset(side * self.rng.range(5.0, 6.5));
                let dp = self.rng.range(0.7, 0.95);
                self.push(Kind::Static, Source::Pole, p, dp, None);
                s += self.rng.range(9.0, 15.0);
            }
        }
        // Parking on the left (between the lane and the poles).
        let mut s = s0 + 5.0;
        while s + 5.0 < s1 {
            self.slots.push(Slot { s, lateral: 4.1 });
            s += 6.5;
        }
    }

    /// Poles on both sides of `s0 .. s1`, 12-20 m apart, and parking on the right: between
    /// the dense and the sparse stretches.
    fn medium(&mut self, s0: f64, s1: f64) {
        let route = self.route;
        for side in [-1.0, 1.0] {
            let mut s = s0 + self.rng.range(0.0, 8.0);
            while s < s1 {
                let p = route.at(s).offset(side * self.rng.range(5.0, 7.0));
                let dp = self.rng.range(0.7, 0.95);
                self.push(Kind::Static, Source::Pole, p, dp, None);
                s += self.rng.range(12.0, 20.0);
            }
        }
        let mut s = s0 + 5.0;
        while s + 5.0 < s1 {
            self.slots.push(Slot { s, lateral: -4.1 });
            s += 6.5;
        }
    }

    /// A pole every 38-52 m along `s0 .. s1`, alternating sides: where the localiser has
    /// little to hold on to, so that pruning here shows in the evaluation.
    fn sparse(&mut self, s0: f64, s1: f64) {
        let route = self.route;
        let mut s = s0 + self.rng.range(5.0, 15.0);
        let mut side = if self.rng.chance(0.5) { 1.0 } else { -1.0 };
        while s < s1 - 5.0 {
            let p = route.at(s).offset(side * self.rng.range(5.0, 7.0));
            let dp = self.rng.range(0.8, 0.95);
            self.push(Kind::Static, Source::Pole, p, dp, None);
            s += self.rng.range(38.0, 52.0);
            side = -side;
        }
    }

    /// Construction: the poles on the left of the medium stretch and the corners of one
    /// building front (the first 35 m of the last dense stretch, right side) go from
    /// `week` on. No random draws: the site is fixed by the layout.
    fn construction_site(&mut self, week: u32) {
        let length = self.route.length();
        let (m0, m1) = (STRETCHES[2].0 * length, STRETCHES[2].1 * length);
        let (b0, b1) = (STRETCHES[4].0 * length, STRETCHES[4].0 * length + 35.0);
        for o in self.objects.iter_mut() {
            let (s, lateral) = project(self.route, o.position);
            let in_site = (o.source == Source::Pole && lateral > 0.0 && s > m0 && s < m1)
                || (o.source == Source::Corner && lateral < 0.0 && s > b0 && s < b1);
            if in_site {
                o.kind = Kind::Removed;
                o.removed_week = Some(week);
            }
        }
    }

    /// The cars parked during the mapping drive, each slot taken with probability
    /// `occupancy`: two corners each face the road and become transient objects. Returns
    /// the slots taken.
    fn week0_cars(&mut self, occupancy: f64) -> Vec<usize> {
        let route = self.route;
        let mut week0_cars = Vec::new();
        for i in 0..self.slots.len() {
            let slot = self.slots[i];
            if !self.rng.chance(occupancy) {
                continue;
            }
            week0_cars.push(i);
            for end in [-CAR_HALF_LENGTH, CAR_HALF_LENGTH] {
                let p = route
                    .at(slot.s + end)
                    .offset(slot.lateral - slot.lateral.signum() * CAR_HALF_WIDTH);
                let dp = self.rng.range(0.5, 0.8);
                self.push(Kind::Transient, Source::ParkedCar, p, dp, Some(i));
            }
        }
        week0_cars
    }

    /// `n` pedestrians standing 5.5-8 m either side of the road during the mapping drive.
    fn pedestrians(&mut self, n: usize) {
        let route = self.route;
        for _ in 0..n {
            let side = if self.rng.chance(0.5) { 1.0 } else { -1.0 };
            let p = route
                .at(self.rng.range(0.0, route.length()))
                .offset(side * self.rng.range(5.5, 8.0));
            let dp = self.rng.range(0.5, 0.8);
            self.push(Kind::Transient, Source::Pedestrian, p, dp, None);
        }
    }

    /// The construction's new poles: each removed pole is replaced with probability
    /// `replaced_poles` by one standing `replaced_pole_offset_m` away along the road (a lamp
    /// post moved down the kerb, as far from the road as the old one), from the construction
    /// week on.
    fn replacement_poles(&mut self, params: &WorldParams) {
        let removed: Vec<usize> = (0..self.objects.len())
            .filter(|&i| {
                self.objects[i].kind == Kind::Removed && self.objects[i].source == Source::Pole
            })
            .collect();
        for i in removed {
            if !self.rng.chance(params.replaced_poles) {
                continue;
            }
            let (s, lateral) = project(self.route, self.objects[i].position);
            let along = log_uniform(&mut self.rng, params.replaced_pole_offset_m);
            let sign = if self.rng.chance(0.5) { 1.0 } else { -1.0 };
            let p = self.route.at(s + sign * along).offset(lateral);
            let dp = self.rng.range(0.7, 0.95);
            self.push(Kind::Static, Source::Pole, p, dp, None);
            self.objects.last_mut().expect("just pushed").added_week = self.objects[i].removed_week;
        }
    }

    /// `n` mistaken detections of the mapping drive, anywhere up to 18 m from the road.
    fn ghosts(&mut self, n: usize) {
        let route = self.route;
        for _ in 0..n {
            let side = if self.rng.chance(0.5) { 1.0 } else { -1.0 };
            let p = route
                .at(self.rng.range(0.0, route.length()))
                .offset(side * self.rng.range(0.0, 18.0));
            let dp = self.rng.range(0.3, 0.6);
            self.push(Kind::Transient, Source::Ghost, p, dp, None);
        }
    }
}

/// A draw log-uniform in `lo .. hi` (both positive): as many offsets between 0.1 and 0.3 m as
/// between 1 and 3 m, so that near misses and clear misses both occur.
pub fn log_uniform(rng: &mut Rng, (lo, hi): (f64, f64)) -> f64 {
    (lo.ln() + rng.uniform() * (hi / lo).ln()).exp()
}

/// `p` moved `distance` metres in a random direction.
pub fn scatter(rng: &mut Rng, p: [f64; 2], distance: f64) -> [f64; 2] {
    let a = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
    [p[0] + distance * a.cos(), p[1] + distance * a.sin()]
}

/// Arc length and lateral offset of the route point nearest to `p` (a coarse search, then a
/// fine one; used while laying the world out, not per scan).
pub fn project(route: &Route, p: [f64; 2]) -> (f64, f64) {
    let mut best = (f64::INFINITY, 0.0);
    let mut s = 0.0;
    while s < route.length() {
        let q = route.at(s);
        let d = (q.x - p[0]).hypot(q.y - p[1]);
        if d < best.0 {
            best = (d, s);
        }
        s += 1.0;
    }
    let mut fine = best;
    let mut s = best.1 - 1.0;
    while s <= best.1 + 1.0 {
        let q = route.at(s);
        let d = (q.x - p[0]).hypot(q.y - p[1]);
        if d < fine.0 {
            fine = (d, s);
        }
        s += 0.05;
    }
    let q = route.at(fine.1);
    // Left of travel is positive.
    let lateral = -(p[0] - q.x) * q.heading.sin() + (p[1] - q.y) * q.heading.cos();
    (fine.1.rem_euclid(route.length()), lateral)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_loop_closes_and_is_about_500_m() {
        let route = Route::campus();
        assert!((route.length() - 510.0).abs() < 15.0, "{}", route.length());
        let (a, b) = (route.at(0.0), route.at(route.length() - 1e-9));
        assert!((a.x - b.x).hypot(a.y - b.y) < 1e-6);
        // Consecutive points are as far apart as their arc lengths.
        for i in 0..500 {
            let (p, q) = (route.at(i as f64), route.at(i as f64 + 1.0));
            let d = (p.x - q.x).hypot(p.y - q.y);
            assert!((d - 1.0).abs() < 0.01, "{i}: {d}");
        }
        // Clockwise: the total turn is -2 pi.
        let mut turn = 0.0;
        let mut s = 0.0;
        while s < route.length() {
            turn += route.curvature(s) * 0.5;
            s += 0.5;
        }
        assert!((turn + std::f64::consts::TAU).abs() < 0.1, "{turn}");
    }

    #[test]
    fn a_world_has_all_kinds_dense_and_sparse_stretches() {
        let world = World::generate(1, WorldParams::default());
        let count = |k: Kind| world.objects.iter().filter(|o| o.kind == k).count();
        assert!(count(Kind::Static) > 80, "{}", count(Kind::Static));
        assert!(count(Kind::Transient) > 40);
        assert!(count(Kind::Removed) >= 8, "{}", count(Kind::Removed));
        let p = world.objects[17].position;
        let (s, lateral) = project(&world.route, p);
        let back = world.route.at(s).offset(lateral);
        assert!((back[0] - p[0]).hypot(back[1] - p[1]) < 0.1);
        // Same seed, same world.
        assert_eq!(
            World::generate(1, WorldParams::default()).objects,
            world.objects
        );
    }

    #[test]
    fn the_construction_puts_new_poles_up_near_some_removed_ones() {
        let params = WorldParams::default();
        let (lo, hi) = params.replaced_pole_offset_m;
        let mut replaced = 0;
        for seed in 1..=5 {
            let world = World::generate(seed, params.clone());
            let added: Vec<&Object> = world
                .objects
                .iter()
                .filter(|o| o.added_week.is_some())
                .collect();
            replaced += added.len();
            for a in &added {
                assert_eq!((a.kind, a.source), (Kind::Static, Source::Pole));
                assert_eq!(a.added_week, Some(params.construction_week));
                assert!(!world.present(a, params.construction_week - 1));
                assert!(world.present(a, params.construction_week));
                // Near a removed pole: the offset along the road, give or take the curve.
                let nearest = world
                    .objects
                    .iter()
                    .filter(|o| o.kind == Kind::Removed && o.source == Source::Pole)
                    .map(|o| (o.position[0] - a.position[0]).hypot(o.position[1] - a.position[1]))
                    .fold(f64::INFINITY, f64::min);
                assert!(nearest >= 0.9 * lo && nearest <= 1.1 * hi, "{nearest}");
            }
            // The replacements come after every other object, from their own stream: the
            // rest of the world is the one laid out without them.
            let without = World::generate(
                seed,
                WorldParams {
                    replaced_poles: 0.0,
                    ..params.clone()
                },
            );
            assert_eq!(without.objects[..], world.objects[..without.objects.len()]);
            assert_eq!(World::generate(seed, params.clone()).objects, world.objects);
        }
        assert!(
            replaced >= 5,
            "{replaced} replacement poles over five seeds"
        );
    }

    #[test]
    fn log_uniform_draws_stay_in_range_and_spread_over_its_decades() {
        let mut rng = Rng::new(9);
        let draws: Vec<f64> = (0..2000)
            .map(|_| log_uniform(&mut rng, (0.3, 3.0)))
            .collect();
        assert!(draws.iter().all(|d| (0.3..=3.0).contains(d)));
        // Half of them below the geometric mean, sqrt(0.3 * 3) = 0.95.
        let below = draws.iter().filter(|&&d| d < 0.9f64.sqrt()).count();
        assert!((900..1100).contains(&below), "{below}");
    }
}
