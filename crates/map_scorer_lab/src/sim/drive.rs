//! One weekly drive around the campus: the week's scene, the vehicle's true motion, the
//! wheel odometry and the pose a localiser would publish; what the detector reports is
//! the `detector` module's, the prior map and the association [`super::localiser`]'s
//! (re-exported here).
//!
//! Pure computation from (world, week, seed): the adapters write the result into bags.

use super::detector::{self, car_side, Segment};
use super::world::{
    log_uniform, scatter, Kind, Route, Source, World, CAR_HALF_LENGTH, CAR_HALF_WIDTH,
};
use crate::core::LandmarkClass;
use crate::rng::Rng;

pub use super::localiser::{associate, prior_map, Association, MapLandmark, MAP_MIN_DETECTIONS};

/// How the vehicle and its sensors behave (defaults: the demo's).
#[derive(Debug, Clone, PartialEq)]
pub struct DriveParams {
    /// Pose, odometry and ground-truth rate, Hz.
    pub pose_hz: f64,
    /// Scans per pose sample (10 Hz scans at the default 20 Hz poses).
    pub poses_per_scan: usize,
    /// Detector range, metres (a VLP-16 finds poles and corners to about 30 m).
    pub range_max: f64,
    /// Nearer than this nothing is reported (the car's own body).
    pub range_min: f64,
    /// Range noise, metres (1 sigma).
    pub range_sd: f64,
    /// Bearing noise, degrees (1 sigma).
    pub bearing_sd_deg: f64,
    /// Lane centre, metres left of the centreline in the direction of travel.
    pub lane: f64,
    /// Oncoming vehicles met per lap (they occlude what is behind them).
    pub oncoming: usize,
    /// Spurious detections per scan (clutter; matched only if they fall near a landmark).
    pub clutter_per_scan: f64,
    /// Probability that a car parked in the mapping drive is back in the same place.
    pub car_returns: f64,
    /// The localiser's association gate, metres (about 2 sigma of a detection at 25 m with
    /// the localiser's and the map's errors: tight, as an ICP association with a good pose is).
    pub gate_m: f64,
    /// Localiser position noise, metres (1 sigma), and heading noise, radians.
    pub localiser_sd: (f64, f64),
    /// Odometry: white speed noise (m/s), white yaw-rate noise (rad/s), per-drive speed
    /// scale error (fraction) and per-drive gyro bias (rad/s), all 1 sigma.
    pub odom_sd: (f64, f64, f64, f64),
    /// Drive the loop in the other direction in odd weeks.
    pub both_directions: bool,
    /// The detector's field of view and where it sits on the vehicle (its range is
    /// `range_max`).
    pub sensor: SimSensor,
}

/// The simulated detector's footprint: a frame, a mount on the vehicle and a horizontal
/// field of view centred on its x axis.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSensor {
    /// Its frame (what the scans' headers carry).
    pub frame: String,
    /// (x, y) metres and yaw radians in the vehicle frame.
    pub mount: [f64; 3],
    /// Degrees, in (0, 360].
    pub fov_deg: f64,
}

impl SimSensor {
    /// The VLP-16: all round, at the vehicle's origin, its scans in the vehicle frame.
    pub fn lidar() -> SimSensor {
        SimSensor {
            frame: "base_link".into(),
            mount: [0.0; 3],
            fov_deg: 360.0,
        }
    }

    /// A forward camera: 90 degrees, 1.5 m ahead of base_link (its range: 25 m, set with
    /// [`DriveParams::with_camera`]).
    pub fn camera() -> SimSensor {
        SimSensor {
            frame: "camera".into(),
            mount: [1.5, 0.0, 0.0],
            fov_deg: 90.0,
        }
    }

    /// Where it is and which way it looks with the vehicle at `pose`: (x, y, axis yaw).
    /// At the origin it is the pose itself, to the bit.
    pub fn origin(&self, pose: &Sample) -> (f64, f64, f64) {
        let [mx, my, myaw] = self.mount;
        if mx == 0.0 && my == 0.0 && myaw == 0.0 {
            return (pose.x, pose.y, pose.yaw);
        }
        let (s, c) = pose.yaw.sin_cos();
        (
            pose.x + c * mx - s * my,
            pose.y + s * mx + c * my,
            pose.yaw + myaw,
        )
    }

    /// Half the field of view, radians (pi all round).
    pub fn half_fov(&self) -> f64 {
        if self.fov_deg >= 360.0 {
            std::f64::consts::PI
        } else {
            (self.fov_deg / 2.0).to_radians()
        }
    }

    /// A detection placed in the map frame with the vehicle at `pose`.
    pub fn to_map(&self, pose: &Sample, d: &Detection) -> (f64, f64) {
        let (x, y, axis) = self.origin(pose);
        let a = axis + d.bearing;
        (x + d.range * a.cos(), y + d.range * a.sin())
    }
}

impl DriveParams {
    /// The same with the forward camera ([`SimSensor::camera`], 25 m) for the lidar. Its
    /// clutter is the lidar's per degree of view: a quarter as many spurious detections per
    /// scan in a quarter of the circle.
    pub fn with_camera(self) -> DriveParams {
        let sensor = SimSensor::camera();
        DriveParams {
            clutter_per_scan: self.clutter_per_scan * sensor.fov_deg / 360.0,
            sensor,
            range_max: 25.0,
            ..self
        }
    }
}

impl Default for DriveParams {
    fn default() -> Self {
        DriveParams {
            pose_hz: 20.0,
            poses_per_scan: 2,
            range_max: 30.0,
            range_min: 1.0,
            range_sd: 0.05,
            bearing_sd_deg: 0.3,
            lane: 1.8,
            oncoming: 10,
            clutter_per_scan: 1.0,
            car_returns: 0.003,
            gate_m: 0.3,
            localiser_sd: (0.05, 0.005),
            odom_sd: (0.05, 0.01, 0.005, 0.002),
            both_directions: false,
            sensor: SimSensor::lidar(),
        }
    }
}

/// A planar pose at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Seconds since the drive started.
    pub t: f64,
    /// Metres.
    pub x: f64,
    /// Metres.
    pub y: f64,
    /// Radians.
    pub yaw: f64,
}

/// An odometry sample: the dead-reckoned pose in the odom frame and the measured twist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdomSample {
    /// The integrated pose (odom frame, starting at the origin).
    pub pose: Sample,
    /// Forward speed, m/s.
    pub v: f64,
    /// Yaw rate, rad/s.
    pub omega: f64,
}

/// One feature the detector reported.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Metres, from the sensor.
    pub range: f64,
    /// Radians, counter-clockwise from the sensor's x axis (the vehicle's heading, for the
    /// lidar at the origin).
    pub bearing: f64,
    /// The world object it came from (None: a car not parked there in week 0, a person or
    /// clutter of a later week).
    pub object: Option<usize>,
    /// What the detector took it for (clutter looks like a thin pole).
    pub class: LandmarkClass,
}

/// One scan.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanSample {
    /// Seconds since the drive started.
    pub t: f64,
    /// Index of the pose sample at the same time.
    pub pose_index: usize,
    /// What was detected.
    pub detections: Vec<Detection>,
}

/// Everything one drive produced.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveLog {
    /// The week.
    pub week: u32,
    /// True poses.
    pub truth: Vec<Sample>,
    /// What the localiser publishes (truth plus its error).
    pub localiser: Vec<Sample>,
    /// Wheel odometry.
    pub odom: Vec<OdomSample>,
    /// Scans.
    pub scans: Vec<ScanSample>,
}

/// A feature present in a week.
pub(super) struct Feature {
    pub(super) position: [f64; 2],
    pub(super) detect_p: f64,
    pub(super) object: Option<usize>,
    pub(super) class: LandmarkClass,
    /// One of the week's situations ([`situations`]): the detector draws for it from the
    /// situations' stream, so that the other features' draws do not depend on it.
    pub(super) situational: bool,
}

impl Feature {
    /// A world object as a feature of the week (one added after week 0, a replacement pole,
    /// is one of the situations).
    fn of(o: &super::world::Object) -> Feature {
        Feature {
            position: o.position,
            detect_p: o.detect_p,
            object: Some(o.index),
            class: o.class(),
            situational: o.added_week.is_some(),
        }
    }
}

/// The week's scene as the detector sees it: the features present, the road-facing sides of
/// the parked cars, the oncoming traffic, and which way and in which lane the vehicle drives.
pub(super) struct Scene {
    pub(super) features: Vec<Feature>,
    pub(super) parked: Vec<Segment>,
    /// Oncoming cars: (arc length at t = 0, speed); they drive against us in the other lane.
    pub(super) traffic: Vec<(f64, f64)>,
    /// +1 along the route, -1 against it.
    pub(super) dir: f64,
    /// The vehicle's lane, metres left of the centreline along the route.
    pub(super) lane: f64,
}

/// The vehicle's per-drive draws, taken together in this order so that the random stream
/// stays as it was when they were made inline.
struct Vehicle {
    /// The week's cruising speed, m/s.
    v_week: f64,
    /// Odometry speed scale (1 + its error).
    scale: f64,
    /// Gyro bias, rad/s.
    bias: f64,
    /// Arc length of the start.
    start_s: f64,
}

/// Angle `a` wrapped into [-pi, pi).
pub(super) fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// Simulates the drive of `week`. The steps share one random stream, so their order (scene,
/// traffic, vehicle, truth, odometry, localiser, scans) fixes the bytes for a seed; the
/// week's situations ([`situations`]) and the detector's draws for them have a stream of
/// their own.
pub fn drive(world: &World, week: u32, seed: u64, params: &DriveParams) -> DriveLog {
    let mut rng = Rng::fork(seed, 0xD21F_E000 + week as u64);
    let mut situ = Rng::fork(seed, 0x5171_E000 + week as u64);
    let route = &world.route;
    // Direction of travel and the lane (on the left of travel, as in Sydney).
    let dir = if params.both_directions && week % 2 == 1 {
        -1.0
    } else {
        1.0
    };
    let lane = dir * params.lane;
    let (features, parked) = scene(world, week, &mut rng, &mut situ, params);
    let traffic = (0..params.oncoming)
        .map(|_| (rng.range(0.0, route.length()), rng.range(4.0, 8.0)))
        .collect();
    let scene = Scene {
        features,
        parked,
        traffic,
        dir,
        lane,
    };
    let vehicle = Vehicle {
        v_week: rng.range(4.5, 6.5),
        scale: 1.0 + rng.gauss(params.odom_sd.2),
        bias: rng.gauss(params.odom_sd.3),
        start_s: rng.range(0.0, 10.0),
    };
    let truth = true_path(route, &vehicle, dir, lane, &mut rng, params);
    let odom = odometry(&truth, &vehicle, &mut rng, params);
    let localiser = localiser_poses(&truth, &mut rng, params);
    let scans = detector::scans(route, &scene, &truth, &mut rng, &mut situ, params);
    DriveLog {
        week,
        truth,
        localiser,
        odom,
        scans,
    }
}

/// The features present in `week` and the parked cars' sides. Statics and not-yet-removed
/// objects stand every week; each parking slot is then taken or not (week 0: exactly the
/// mapping drive's cars), by the mapping drive's car returning (its corners re-observed,
/// rarely) or by another car parked anywhere along the bay (corners no map holds). In a later
/// week the situations ([`situations`], from `situ`) come on top.
fn scene(
    world: &World,
    week: u32,
    rng: &mut Rng,
    situ: &mut Rng,
    params: &DriveParams,
) -> (Vec<Feature>, Vec<Segment>) {
    let route = &world.route;
    let mut features: Vec<Feature> = world
        .objects
        .iter()
        .filter(|o| o.source != Source::ParkedCar && world.present(o, week))
        .map(Feature::of)
        .collect();
    let mut parked: Vec<Segment> = Vec::new();
    // The mapping day's slots that the week's own parking leaves free.
    let mut free_mapped = Vec::new();
    for (i, slot) in world.slots.iter().enumerate() {
        let mapped_here = world.week0_cars.contains(&i);
        if week == 0 {
            if mapped_here {
                parked.push(car_side(world, slot.s, slot.lateral));
            }
            continue;
        }
        if !rng.chance(world.params.parking_occupancy_later) {
            if mapped_here {
                free_mapped.push(i);
            }
            continue;
        }
        if mapped_here && rng.chance(params.car_returns) {
            // The mapping drive's car is back where it was: its corners are re-observed.
            parked.push(car_side(world, slot.s, slot.lateral));
            features.extend(
                world
                    .objects
                    .iter()
                    .filter(|o| o.slot == Some(i))
                    .map(Feature::of),
            );
        } else {
            // Another car, parked anywhere along its bay and nearer or further from the kerb.
            let s = slot.s + rng.range(-2.5, 2.5);
            let lateral = slot.lateral + rng.gauss(0.25);
            let face = lateral - lateral.signum() * CAR_HALF_WIDTH;
            parked.push(car_side(world, s, lateral));
            for end in [-CAR_HALF_LENGTH, CAR_HALF_LENGTH] {
                features.push(Feature {
                    position: route.at(s + end).offset(face),
                    detect_p: rng.range(0.5, 0.8),
                    object: None,
                    class: LandmarkClass::Corner,
                    situational: false,
                });
            }
        }
    }
    if week == 0 {
        features.extend(
            world
                .objects
                .iter()
                .filter(|o| o.source == Source::ParkedCar)
                .map(Feature::of),
        );
    } else {
        situations(world, &free_mapped, situ, &mut features, &mut parked);
    }
    (features, parked)
}

/// A feature of the week's situations: nothing the prior map holds (source -1).
fn situational(position: [f64; 2], detect_p: f64, class: LandmarkClass) -> Feature {
    Feature {
        position,
        detect_p,
        object: None,
        class,
        situational: true,
    }
}

/// The situations of a later week that make stale landmarks harmful, drawn from `situ`: a
/// car parked near, not at, a mapping-day car's spot in each of `free_mapped` with
/// probability `near_spot_parking`; someone near a mapping-day pedestrian's spot and clutter
/// near a mapping-day ghost's; people near static landmarks (the parameters:
/// [`super::WorldParams`]). Each of their detections comes from no mapped object, so a
/// landmark that takes it is wrongly associated.
fn situations(
    world: &World,
    free_mapped: &[usize],
    situ: &mut Rng,
    features: &mut Vec<Feature>,
    parked: &mut Vec<Segment>,
) {
    let (route, p) = (&world.route, &world.params);
    for &i in free_mapped {
        if !situ.chance(p.near_spot_parking) {
            continue;
        }
        let slot = world.slots[i];
        let sign = if situ.chance(0.5) { 1.0 } else { -1.0 };
        let s = slot.s + sign * log_uniform(situ, p.near_spot_offset_m);
        let lateral = slot.lateral + situ.gauss(0.1);
        let face = lateral - lateral.signum() * CAR_HALF_WIDTH;
        parked.push(car_side(world, s, lateral));
        for end in [-CAR_HALF_LENGTH, CAR_HALF_LENGTH] {
            let position = route.at(s + end).offset(face);
            features.push(situational(
                position,
                situ.range(0.5, 0.8),
                LandmarkClass::Corner,
            ));
        }
    }
    for o in &world.objects {
        let (chance, detect_p) = match o.source {
            Source::Pedestrian => (p.pedestrian_spot_return, (0.5, 0.8)),
            Source::Ghost => (p.ghost_spot_return, (0.3, 0.6)),
            _ => continue,
        };
        if !situ.chance(chance) {
            continue;
        }
        let distance = log_uniform(situ, p.spot_offset_m);
        let position = scatter(situ, o.position, distance);
        let dp = situ.range(detect_p.0, detect_p.1);
        features.push(situational(position, dp, LandmarkClass::Pole));
    }
    let statics: Vec<[f64; 2]> = world
        .objects
        .iter()
        .filter(|o| o.kind == Kind::Static && o.added_week.is_none())
        .map(|o| o.position)
        .collect();
    if statics.is_empty() {
        return;
    }
    for _ in 0..p.pedestrians_near_statics {
        let near = statics[(situ.next_u64() % statics.len() as u64) as usize];
        let distance = log_uniform(situ, p.near_static_offset_m);
        let position = scatter(situ, near, distance);
        features.push(situational(
            position,
            situ.range(0.5, 0.8),
            LandmarkClass::Pole,
        ));
    }
}

/// The true poses at `pose_hz` over a lap and 15 m more (so the drive closes its loop): the
/// speed relaxes towards the week's, slower in curves, with noise; the lateral position
/// wanders about the lane; the yaw follows the route and the wander's slope.
fn true_path(
    route: &Route,
    vehicle: &Vehicle,
    dir: f64,
    lane: f64,
    rng: &mut Rng,
    params: &DriveParams,
) -> Vec<Sample> {
    let v_week = vehicle.v_week;
    let dt = 1.0 / params.pose_hz;
    let total = route.length() + 15.0;
    let (mut s, mut travelled, mut v, mut wander) = (vehicle.start_s, 0.0, 0.5 * v_week, 0.0f64);
    let mut truth = Vec::new();
    let mut prev_lateral = lane;
    let mut step = 0usize;
    while travelled < total {
        let t = step as f64 * dt;
        let target = v_week * (1.0 - (8.0 * route.curvature(s).abs()).min(0.45));
        v += (target - v) * (dt / 2.0) + rng.gauss(0.02);
        v = v.max(0.5);
        // Lateral wander: an Ornstein-Uhlenbeck process, 0.25 m stationary sd, 5 s.
        wander += -wander * dt / 5.0 + rng.gauss(0.25 * (2.0 * dt / 5.0).sqrt());
        let lateral = lane + wander;
        let p = route.at(s);
        let pos = p.offset(lateral);
        let slope = (lateral - prev_lateral) / (v * dt);
        let heading = if dir > 0.0 {
            p.heading
        } else {
            p.heading + std::f64::consts::PI
        };
        let yaw = wrap(heading + dir * slope.atan());
        truth.push(Sample {
            t,
            x: pos[0],
            y: pos[1],
            yaw,
        });
        prev_lateral = lateral;
        s += dir * v * dt;
        travelled += v * dt;
        step += 1;
    }
    truth
}

/// Wheel odometry from the true increments, with the drive's scale error and gyro bias and
/// white noise on both, dead-reckoned in its own frame from the origin.
fn odometry(
    truth: &[Sample],
    vehicle: &Vehicle,
    rng: &mut Rng,
    params: &DriveParams,
) -> Vec<OdomSample> {
    let dt = 1.0 / params.pose_hz;
    let mut odom = Vec::with_capacity(truth.len());
    let mut o = Sample {
        t: 0.0,
        x: 0.0,
        y: 0.0,
        yaw: 0.0,
    };
    for i in 0..truth.len() {
        let (v_true, w_true) = if i + 1 < truth.len() {
            let (a, b) = (truth[i], truth[i + 1]);
            ((b.x - a.x).hypot(b.y - a.y) / dt, wrap(b.yaw - a.yaw) / dt)
        } else {
            (0.0, 0.0)
        };
        let vm = v_true * vehicle.scale + rng.gauss(params.odom_sd.0);
        let wm = w_true + vehicle.bias + rng.gauss(params.odom_sd.1);
        o.t = truth[i].t;
        odom.push(OdomSample {
            pose: o,
            v: vm,
            omega: wm,
        });
        o.x += vm * dt * o.yaw.cos();
        o.y += vm * dt * o.yaw.sin();
        o.yaw = wrap(o.yaw + wm * dt);
    }
    odom
}

/// What the localiser publishes: the truth with white position and heading noise (a
/// well-converged localiser on a good map).
fn localiser_poses(truth: &[Sample], rng: &mut Rng, params: &DriveParams) -> Vec<Sample> {
    truth
        .iter()
        .map(|p| Sample {
            t: p.t,
            x: p.x + rng.gauss(params.localiser_sd.0),
            y: p.y + rng.gauss(params.localiser_sd.0),
            yaw: wrap(p.yaw + rng.gauss(params.localiser_sd.1)),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::world::Kind;
    use crate::sim::world::WorldParams;

    #[test]
    fn a_drive_laps_the_loop_and_sees_the_statics() {
        let world = World::generate(3, WorldParams::default());
        let params = DriveParams::default();
        let log = drive(&world, 0, 3, &params);
        let dur = log.truth.last().unwrap().t;
        assert!(dur > 60.0 && dur < 200.0, "{dur}");
        assert_eq!(log.scans.len(), log.truth.len().div_ceil(2));
        // Odometry stays near the truth over a lap (it is integrated in its own frame, so
        // compare the distance travelled).
        let dist_truth: f64 = log
            .truth
            .windows(2)
            .map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y))
            .sum();
        let dist_odom: f64 = log.odom.iter().map(|o| o.v / params.pose_hz).sum();
        assert!((dist_truth - dist_odom).abs() / dist_truth < 0.05);
        // Every static object is detected many times; the map holds nearly all of them.
        let map = prior_map(&world, &log, 3);
        let statics = world
            .objects
            .iter()
            .filter(|o| o.kind == Kind::Static && o.added_week.is_none())
            .count();
        let mapped = map.iter().filter(|m| m.kind == Kind::Static).count();
        assert!(
            mapped as f64 > 0.95 * statics as f64,
            "{mapped} of {statics}"
        );
        assert!(map.iter().any(|m| m.kind == Kind::Transient));
        // Ids are 1000.., listed in order, and not in kind order: the transients' ids are
        // spread over the whole range (the statics' mean rank is near the middle).
        assert!(map.iter().enumerate().all(|(i, m)| m.id == 1000 + i as u64));
        let rank = |k: Kind| {
            let r: Vec<f64> = map
                .iter()
                .enumerate()
                .filter(|(_, m)| m.kind == k)
                .map(|(i, _)| i as f64 / map.len() as f64)
                .collect();
            r.iter().sum::<f64>() / r.len() as f64
        };
        assert!(
            (rank(Kind::Static) - 0.5).abs() < 0.1,
            "{}",
            rank(Kind::Static)
        );
        assert!(
            (rank(Kind::Transient) - 0.5).abs() < 0.15,
            "{}",
            rank(Kind::Transient)
        );
        // Detections are where the objects are.
        for scan in log.scans.iter().take(200) {
            let pose = log.truth[scan.pose_index];
            for d in &scan.detections {
                if let Some(o) = d.object {
                    let a = pose.yaw + d.bearing;
                    let (x, y) = (pose.x + d.range * a.cos(), pose.y + d.range * a.sin());
                    let p = world.objects[o].position;
                    assert!((p[0] - x).hypot(p[1] - y) < 0.5);
                }
            }
        }
    }

    #[test]
    fn transients_are_gone_and_removed_go_at_construction() {
        let world = World::generate(5, WorldParams::default());
        let params = DriveParams::default();
        let seen = |week: u32, kind: Kind| -> usize {
            let log = drive(&world, week, 5, &params);
            log.scans
                .iter()
                .flat_map(|s| &s.detections)
                .filter(|d| d.object.is_some_and(|o| world.objects[o].kind == kind))
                .count()
        };
        let construction = world.params.construction_week;
        assert!(seen(construction - 1, Kind::Removed) > 100);
        assert_eq!(seen(construction, Kind::Removed), 0);
        assert!(seen(0, Kind::Transient) > 100);
        // Only returning cars' corners, at most.
        assert!(seen(2, Kind::Transient) < 60);
    }

    /// Every situational feature of a later week's scene, by kind: cars near the mapped
    /// spots (corner pairs), people and clutter near spots and statics.
    fn situational_features(world: &World, week: u32, seed: u64) -> Vec<[f64; 2]> {
        let mut rng = Rng::fork(seed, 0xD21F_E000 + week as u64);
        let mut situ = Rng::fork(seed, 0x5171_E000 + week as u64);
        let (features, _) = scene(world, week, &mut rng, &mut situ, &DriveParams::default());
        features
            .iter()
            .filter(|f| f.situational && f.object.is_none())
            .map(|f| f.position)
            .collect()
    }

    #[test]
    fn later_weeks_bring_the_situations_near_the_mapping_days_objects() {
        let world = World::generate(4, WorldParams::default());
        assert!(
            situational_features(&world, 0, 4).is_empty(),
            "week 0 is as mapped"
        );
        let distance = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
        let near = |p: [f64; 2], source: Source, within: f64| {
            world
                .objects
                .iter()
                .any(|o| o.source == source && distance(o.position, p) <= within)
        };
        let (mut cars, mut people) = (0, 0);
        for week in 1..12 {
            let features = situational_features(&world, week, 4);
            assert_eq!(features, situational_features(&world, week, 4), "seeded");
            for &p in &features {
                // Every one is near something the mapping day saw (a car's corner near the
                // mapped car's, within the offset and the kerb's jitter).
                let car = near(p, Source::ParkedCar, 3.5);
                let spot = near(p, Source::Pedestrian, 2.5) || near(p, Source::Ghost, 2.5);
                let by_static = world.objects.iter().any(|o| {
                    o.kind == Kind::Static
                        && o.added_week.is_none()
                        && distance(o.position, p) <= 3.0
                });
                assert!(car || spot || by_static, "{p:?} in week {week}");
                cars += usize::from(car);
                people += usize::from(spot);
            }
        }
        assert!(
            cars >= 10 && people >= 10,
            "{cars} car corners, {people} near spots"
        );
    }

    #[test]
    fn the_situations_leave_the_other_draws_alone() {
        // Without the cars (which hide things, and so change which draws are made), a drive
        // with the situations holds every detection of the drive without them, in order.
        let quiet = WorldParams {
            near_spot_parking: 0.0,
            ..WorldParams::default()
        };
        let none = WorldParams {
            replaced_poles: 0.0,
            pedestrian_spot_return: 0.0,
            ghost_spot_return: 0.0,
            pedestrians_near_statics: 0,
            ..quiet.clone()
        };
        let params = DriveParams::default();
        let week = none.construction_week + 1;
        let a = drive(&World::generate(6, quiet), week, 6, &params);
        let b = drive(&World::generate(6, none), week, 6, &params);
        assert_eq!(
            (&a.truth, &a.odom, &a.localiser),
            (&b.truth, &b.odom, &b.localiser)
        );
        let mut extra = 0;
        for (sa, sb) in a.scans.iter().zip(&b.scans) {
            let mut it = sa.detections.iter();
            assert!(
                sb.detections.iter().all(|d| it.any(|e| e == d)),
                "t {}",
                sa.t
            );
            extra += sa.detections.len() - sb.detections.len();
        }
        assert!(extra > 100, "{extra} detections of the situations");
    }

    #[test]
    fn both_directions_drives_odd_weeks_the_other_way() {
        let world = World::generate(2, WorldParams::default());
        let params = DriveParams {
            both_directions: true,
            ..DriveParams::default()
        };
        // Heading relative to the route's direction at the nearest point, over the lap.
        let mean_cos = |week: u32| {
            let log = drive(&world, week, 2, &params);
            let n = log.truth.len().min(400);
            log.truth[..n]
                .iter()
                .map(|p| {
                    let (s, _) = crate::sim::world::project(&world.route, [p.x, p.y]);
                    (p.yaw - world.route.at(s).heading).cos()
                })
                .sum::<f64>()
                / n as f64
        };
        assert!(mean_cos(2) > 0.95);
        assert!(mean_cos(3) < -0.95);
    }
}
