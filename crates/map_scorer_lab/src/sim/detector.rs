//! The VLP-16-like feature detector: what one scan reports from a pose, with the range
//! fall-off of the detection rate, random misses, occlusion by parked and oncoming cars, and
//! clutter.

use super::drive::{wrap, Detection, DriveParams, Feature, Sample, ScanSample, Scene};
use super::world::{Route, World, CAR_HALF_LENGTH, CAR_HALF_WIDTH};
use crate::core::LandmarkClass;
use crate::rng::Rng;
use nalgebra::Vector2;

/// A line segment that blocks the detector's rays (the road-facing side of a car).
pub(super) type Segment = [[f64; 2]; 2];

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

/// The road-facing side of a car centred at arc length `s`, `lateral` metres left.
pub(super) fn car_side(world: &World, s: f64, lateral: f64) -> Segment {
    let face = lateral - lateral.signum() * CAR_HALF_WIDTH;
    [
        world.route.at(s - CAR_HALF_LENGTH).offset(face),
        world.route.at(s + CAR_HALF_LENGTH).offset(face),
    ]
}

/// The scans of a drive along `truth`, one every `poses_per_scan` poses. Each scan draws
/// its detections, then its clutter, from `rng` in pose order (the situational features'
/// detections from `situ`).
pub(super) fn scans(
    route: &Route,
    scene: &Scene,
    truth: &[Sample],
    rng: &mut Rng,
    situ: &mut Rng,
    params: &DriveParams,
) -> Vec<ScanSample> {
    let bearing_sd = params.bearing_sd_deg.to_radians();
    let mut scans = Vec::new();
    for (i, pose) in truth
        .iter()
        .enumerate()
        .step_by(params.poses_per_scan.max(1))
    {
        let blockers = blockers(route, scene, pose, params);
        let streams = Streams { rng, situ };
        let mut detections = detect(
            &scene.features,
            &blockers,
            pose,
            bearing_sd,
            streams,
            params,
        );
        clutter(&mut detections, rng, params);
        scans.push(ScanSample {
            t: pose.t,
            pose_index: i,
            detections,
        });
    }
    scans
}

/// What can hide a feature from `pose`: the parked cars and the oncoming cars (where each
/// is at the pose's time) within range. Only nearby ones, because every feature is tested
/// against every blocker; 6 m past the range, as a car's far end may still be in range.
fn blockers(route: &Route, scene: &Scene, pose: &Sample, params: &DriveParams) -> Vec<Segment> {
    let (x, y, _) = params.sensor.origin(pose);
    let me = [x, y];
    let (dir, lane) = (scene.dir, scene.lane);
    let mut blockers: Vec<Segment> = scene
        .parked
        .iter()
        .filter(|seg| (seg[0][0] - me[0]).hypot(seg[0][1] - me[1]) < params.range_max + 6.0)
        .copied()
        .collect();
    for &(s0, speed) in &scene.traffic {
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
    blockers
}

/// The drive's stream and the situations' (see [`super::drive::drive`]).
struct Streams<'a> {
    rng: &'a mut Rng,
    situ: &'a mut Rng,
}

/// The features detected from `pose`, in feature order, with range and bearing noise. The
/// detection draw comes before the occlusion test (so a hidden feature still consumes its
/// draw, which keeps the stream's order independent of the traffic); a situational feature
/// draws from the situations' stream, so the others' draws are as without it.
fn detect(
    features: &[Feature],
    blockers: &[Segment],
    pose: &Sample,
    bearing_sd: f64,
    streams: Streams,
    params: &DriveParams,
) -> Vec<Detection> {
    let (x, y, axis) = params.sensor.origin(pose);
    let me = [x, y];
    let half_fov = params.sensor.half_fov();
    let all_round = params.sensor.fov_deg >= 360.0;
    let mut detections = Vec::new();
    for f in features {
        let rng: &mut Rng = if f.situational {
            &mut *streams.situ
        } else {
            &mut *streams.rng
        };
        let (dx, dy) = (f.position[0] - me[0], f.position[1] - me[1]);
        let r = dx.hypot(dy);
        if r > params.range_max || r < params.range_min {
            continue;
        }
        // Outside the field of view: no draw (all round, every feature in range draws, as
        // the lidar always did).
        let bearing = dy.atan2(dx) - axis;
        if !all_round && wrap(bearing).abs() > half_fov {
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
            bearing: wrap(bearing + rng.gauss(bearing_sd)),
            object: f.object,
            class: f.class,
        });
    }
    detections
}

/// Clutter: a Poisson-ish (geometric, at most 5) count of spurious returns within 20 m,
/// which match nothing unless they fall within the gate of a landmark. A spurious return is
/// a thin vertical thing to the detector: a pole.
fn clutter(detections: &mut Vec<Detection>, rng: &mut Rng, params: &DriveParams) {
    let mut k = 0;
    while rng.chance(params.clutter_per_scan / (1.0 + params.clutter_per_scan)) && k < 5 {
        detections.push(Detection {
            range: rng.range(2.0, 20.0),
            bearing: {
                let half = params.sensor.half_fov();
                rng.range(-half, half)
            },
            object: None,
            class: LandmarkClass::Pole,
        });
        k += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The camera reports only what is inside its footprint: within 25 m of the point 1.5 m
    /// ahead of the vehicle and within 45 degrees of the heading (noise aside), clutter too.
    #[test]
    fn the_camera_sees_only_its_footprint() {
        use crate::sim::{drive::drive, World, WorldParams};
        let world = World::generate(3, WorldParams::default());
        let params = DriveParams::default().with_camera();
        let log = drive(&world, 2, 3, &params);
        let mut seen = 0;
        for scan in &log.scans {
            for d in &scan.detections {
                seen += 1;
                assert!(d.range <= 25.0 + 0.3 && d.range >= 0.7, "{d:?}");
                assert!(d.bearing.abs() <= 45f64.to_radians() + 0.02, "{d:?}");
                if let Some(o) = d.object {
                    let pose = log.truth[scan.pose_index];
                    let (x, y) = params.sensor.to_map(&pose, d);
                    let p = world.objects[o].position;
                    assert!((p[0] - x).hypot(p[1] - y) < 0.5, "{d:?}");
                }
            }
        }
        assert!(seen > 1000, "{seen}");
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
}
