//! One weekly drive around the campus: the vehicle's true motion, what a VLP-16-like
//! feature detector reports, the wheel odometry, and the pose a localiser would publish;
//! then the prior map built from the mapping drive, and the localiser's data association of
//! each scan's detections with that map.
//!
//! Pure computation from (world, week, seed): the adapters write the result into bags.

use super::world::{Kind, Source, World, CAR_HALF_LENGTH, CAR_HALF_WIDTH};
use crate::core::LandmarkClass;
use crate::rng::Rng;
use nalgebra::Vector2;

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
    /// Metres.
    pub range: f64,
    /// Radians, counter-clockwise from the vehicle's heading.
    pub bearing: f64,
    /// The world object it came from (None: a car not parked there in week 0, clutter).
    pub object: Option<usize>,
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
struct Feature {
    position: [f64; 2],
    detect_p: f64,
    object: Option<usize>,
}

/// A line segment that blocks the detector's rays (the road-facing side of a car).
type Segment = [[f64; 2]; 2];

/// Whether the ray from `a` to `b` crosses `seg` before reaching `b`. With r = b - a,
/// s = q - p and the 2D cross product u x v = u_x v_y - u_y v_x, the ray a + t r meets the
/// segment p + u s at t = ((p - a) x s) / (r x s), u = ((p - a) x r) / (r x s).
fn blocks(a: [f64; 2], b: [f64; 2], seg: &Segment) -> bool {
    let (a, b) = (Vector2::from(a), Vector2::from(b));
    let (p, q) = (Vector2::from(seg[0]), Vector2::from(seg[1]));
    let (r, s) = (b - a, q - p);
    let denom = r.perp(&s);
    if denom.abs() < 1e-12 {
        return false;
    }
    let ap = p - a;
    let t = ap.perp(&s) / denom; // along the ray
    let u = ap.perp(&r) / denom; // along the segment
                                 // A feature on the segment itself (a car's own corner) is not hidden by it. hypot, not
                                 // norm(): the simulated bytes are pinned to its rounding.
    let len = r.x.hypot(r.y);
    t > 0.0 && t < 1.0 - 0.2 / len.max(0.2) && (0.0..=1.0).contains(&u)
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// The road-facing side of a car centred at arc length `s`, `lateral` metres left.
fn car_side(world: &World, s: f64, lateral: f64) -> Segment {
    let face = lateral - lateral.signum() * CAR_HALF_WIDTH;
    [
        world.route.at(s - CAR_HALF_LENGTH).offset(face),
        world.route.at(s + CAR_HALF_LENGTH).offset(face),
    ]
}

/// Simulates the drive of `week`.
pub fn drive(world: &World, week: u32, seed: u64, params: &DriveParams) -> DriveLog {
    let mut rng = Rng::fork(seed, 0xD21F_E000 + week as u64);
    let route = &world.route;
    let length = route.length();
    // Direction of travel and the lane (on the left of travel, as in Sydney).
    let dir = if params.both_directions && week % 2 == 1 {
        -1.0
    } else {
        1.0
    };
    let lane = dir * params.lane;

    // The scene of this week.
    let mut features: Vec<Feature> = world
        .objects
        .iter()
        .filter(|o| o.source != Source::ParkedCar && world.present(o, week))
        .map(|o| Feature {
            position: o.position,
            detect_p: o.detect_p,
            object: Some(o.index),
        })
        .collect();
    let mut parked: Vec<Segment> = Vec::new();
    for (i, slot) in world.slots.iter().enumerate() {
        let mapped_here = world.week0_cars.contains(&i);
        if week == 0 {
            if mapped_here {
                parked.push(car_side(world, slot.s, slot.lateral));
            }
            continue;
        }
        if !rng.chance(world.params.parking_occupancy_later) {
            continue;
        }
        if mapped_here && rng.chance(params.car_returns) {
            // The mapping drive's car is back where it was: its corners are re-observed.
            parked.push(car_side(world, slot.s, slot.lateral));
            for o in world.objects.iter().filter(|o| o.slot == Some(i)) {
                features.push(Feature {
                    position: o.position,
                    detect_p: o.detect_p,
                    object: Some(o.index),
                });
            }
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
                });
            }
        }
    }
    if week == 0 {
        for o in world
            .objects
            .iter()
            .filter(|o| o.source == Source::ParkedCar)
        {
            features.push(Feature {
                position: o.position,
                detect_p: o.detect_p,
                object: Some(o.index),
            });
        }
    }
    // Oncoming traffic: (arc length at t = 0, speed); they drive against us in the other lane.
    let traffic: Vec<(f64, f64)> = (0..params.oncoming)
        .map(|_| (rng.range(0.0, length), rng.range(4.0, 8.0)))
        .collect();

    // The vehicle.
    let v_week = rng.range(4.5, 6.5);
    let scale = 1.0 + rng.gauss(params.odom_sd.2);
    let bias = rng.gauss(params.odom_sd.3);
    let dt = 1.0 / params.pose_hz;
    let start_s = rng.range(0.0, 10.0);
    let total = length + 15.0;
    let (mut s, mut travelled, mut v, mut wander) = (start_s, 0.0, 0.5 * v_week, 0.0f64);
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

    // Odometry from the true increments, with its errors.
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
        let vm = v_true * scale + rng.gauss(params.odom_sd.0);
        let wm = w_true + bias + rng.gauss(params.odom_sd.1);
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
    let localiser = truth
        .iter()
        .map(|p| Sample {
            t: p.t,
            x: p.x + rng.gauss(params.localiser_sd.0),
            y: p.y + rng.gauss(params.localiser_sd.0),
            yaw: wrap(p.yaw + rng.gauss(params.localiser_sd.1)),
        })
        .collect();

    // Scans.
    let bearing_sd = params.bearing_sd_deg.to_radians();
    let mut scans = Vec::new();
    for (i, pose) in truth
        .iter()
        .enumerate()
        .step_by(params.poses_per_scan.max(1))
    {
        let me = [pose.x, pose.y];
        let mut blockers: Vec<Segment> = parked
            .iter()
            .filter(|seg| (seg[0][0] - me[0]).hypot(seg[0][1] - me[1]) < params.range_max + 6.0)
            .copied()
            .collect();
        for &(s0, speed) in &traffic {
            let s_car = s0 - dir * speed * pose.t;
            let c = route.at(s_car).offset(-lane);
            if (c[0] - me[0]).hypot(c[1] - me[1]) < params.range_max + 6.0 {
                blockers.push([
                    route
                        .at(s_car - CAR_HALF_LENGTH)
                        .offset(-lane + dir * CAR_HALF_WIDTH),
                    route
                        .at(s_car + CAR_HALF_LENGTH)
                        .offset(-lane + dir * CAR_HALF_WIDTH),
                ]);
            }
        }
        let mut detections = Vec::new();
        for f in &features {
            let (dx, dy) = (f.position[0] - me[0], f.position[1] - me[1]);
            let r = dx.hypot(dy);
            if r > params.range_max || r < params.range_min {
                continue;
            }
            // Fewer returns on a far feature: the detection rate falls off with range.
            let p = f.detect_p * (1.0 - 0.4 * (r / params.range_max).powi(2));
            if !rng.chance(p) {
                continue;
            }
            if blockers.iter().any(|seg| blocks(me, f.position, seg)) {
                continue;
            }
            detections.push(Detection {
                range: r + rng.gauss(params.range_sd),
                bearing: wrap(dy.atan2(dx) - pose.yaw + rng.gauss(bearing_sd)),
                object: f.object,
            });
        }
        // Clutter: a Poisson-ish count of spurious returns within 20 m.
        let mut k = 0;
        while rng.chance(params.clutter_per_scan / (1.0 + params.clutter_per_scan)) && k < 5 {
            detections.push(Detection {
                range: rng.range(2.0, 20.0),
                bearing: rng.range(-std::f64::consts::PI, std::f64::consts::PI),
                object: None,
            });
            k += 1;
        }
        scans.push(ScanSample {
            t: pose.t,
            pose_index: i,
            detections,
        });
    }
    DriveLog {
        week,
        truth,
        localiser,
        odom,
        scans,
    }
}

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
    range_max: f64,
) -> Vec<Association> {
    let near: Vec<usize> = (0..map.len())
        .filter(|&i| {
            let p = map[i].position;
            (p[0] - pose.x).hypot(p[1] - pose.y) <= range_max + gate
        })
        .collect();
    let mut candidates: Vec<(f64, usize, usize)> = Vec::new();
    for (k, d) in scan.detections.iter().enumerate() {
        let a = pose.yaw + d.bearing;
        let (x, y) = (pose.x + d.range * a.cos(), pose.y + d.range * a.sin());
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

#[cfg(test)]
mod tests {
    use super::*;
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
            .filter(|o| o.kind == Kind::Static)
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

    #[test]
    fn a_car_hides_what_is_behind_it() {
        let seg: Segment = [[5.0, -1.0], [5.0, 1.0]];
        assert!(blocks([0.0, 0.0], [10.0, 0.0], &seg));
        assert!(!blocks([0.0, 0.0], [10.0, 5.0], &seg));
        assert!(!blocks([0.0, 0.0], [4.0, 0.0], &seg));
        // Its own corner is not hidden.
        assert!(!blocks([0.0, 0.0], [5.0, 1.0], &seg));
    }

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
        };
        let scan = ScanSample {
            t: 0.0,
            pose_index: 0,
            detections: vec![det(10.0, 0.01), det(10.0, 0.0), det(5.0, 1.0)],
        };
        let a = associate(&map, &pose, &scan, 0.5, 30.0);
        // Both near detections go for landmark 0; the exact one wins; landmark 1 is 0.8 m
        // away from both (outside the gate); the third matches nothing.
        assert_eq!(a.len(), 1);
        assert_eq!(a[0].0, 0);
        assert_eq!(a[0].1.bearing, 0.0);
    }
}
