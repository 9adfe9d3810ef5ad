//! What a sensor could have seen: its footprint (range, minimum range, horizontal field of
//! view, mounted where it is on the vehicle) at a vehicle pose.
//!
//! With no sensors configured the core keeps the paper's reading (a landmark is within
//! reach of every scan and trail point within `trajectory_radius_m` of the vehicle, a
//! 360-degree sensor at the vehicle's origin). With sensors, "could this scan have seen
//! the landmark" means "the landmark lies inside the footprint of the scan's sensor at the
//! scan's pose": the persistence evidence, the exposure behind the labels and the possible
//! spanned angle all ask it (see `session.rs` and the model docs).

use serde::{Deserialize, Serialize};

/// One sensor as the parameters describe it (`sensors` and the `N.*` family).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorModel {
    /// The name in `sensors` (the parameter family's prefix).
    pub name: String,
    /// The frame its scans carry in `header.frame_id`.
    pub frame_id: String,
    /// The farthest it detects, metres.
    pub range_m: f64,
    /// The nearest it detects, metres.
    pub min_range_m: f64,
    /// Horizontal field of view centred on the sensor's x axis, degrees, in (0, 360].
    pub fov_deg: f64,
    /// Where it sits in `base_frame`: `[x_m, y_m, yaw_deg]`; None: from tf.
    pub mount: Option<[f64; 3]>,
}

impl SensorModel {
    /// A sensor of the given name with the family's defaults (frame_id = name, 30 m, no
    /// minimum range, 360 degrees, mount from tf).
    pub fn named(name: &str) -> SensorModel {
        SensorModel {
            name: name.to_string(),
            frame_id: name.to_string(),
            range_m: 30.0,
            min_range_m: 0.0,
            fov_deg: 360.0,
            mount: None,
        }
    }

    /// Why the values cannot work: (the parameter's name, its value, the reason).
    pub fn problem(&self) -> Option<(String, String, String)> {
        let field = |f: &str| format!("{}.{f}", self.name);
        if self.frame_id.is_empty() {
            return Some((field("frame_id"), String::new(), "must not be empty".into()));
        }
        if !(self.range_m.is_finite() && self.range_m > 0.0) {
            return Some((
                field("range_m"),
                self.range_m.to_string(),
                "must be a finite number above 0".into(),
            ));
        }
        if !(self.min_range_m.is_finite() && self.min_range_m >= 0.0)
            || self.min_range_m >= self.range_m
        {
            return Some((
                field("min_range_m"),
                self.min_range_m.to_string(),
                format!("must be 0 or more and below range_m ({})", self.range_m),
            ));
        }
        if !(self.fov_deg.is_finite() && self.fov_deg > 0.0 && self.fov_deg <= 360.0) {
            return Some((
                field("fov_deg"),
                self.fov_deg.to_string(),
                "must be in (0, 360]".into(),
            ));
        }
        match self.mount {
            None => None,
            Some(m) if !m.iter().all(|v| v.is_finite()) => Some((
                field("mount"),
                format!("{m:?}"),
                "must be three finite numbers [x_m, y_m, yaw_deg]".into(),
            )),
            Some(_) => None,
        }
    }

    /// The geometry the core tests against (None: the mount comes from tf, and is not
    /// known until the adapter resolves it; see [`SensorModel::mounted_at`]).
    pub fn geometry(&self) -> Option<SensorGeometry> {
        let [x, y, yaw_deg] = self.mount?;
        Some(self.mounted_at(x, y, yaw_deg.to_radians()))
    }

    /// The geometry with the sensor at (x, y) in the vehicle frame, its x axis `yaw`
    /// radians from the vehicle's (a mount from tf, or the configured one).
    pub fn mounted_at(&self, x: f64, y: f64, yaw: f64) -> SensorGeometry {
        SensorGeometry {
            mount: [x, y],
            mount_yaw: yaw,
            range: self.range_m,
            min_range: self.min_range_m,
            half_fov: (self.fov_deg / 2.0).to_radians(),
            full_circle: self.fov_deg >= 360.0,
        }
    }

    /// (name, value text) of each field, for the state's recorded parameters.
    pub fn named_fields(&self) -> [(String, String); 5] {
        let field = |f: &str| format!("{}.{f}", self.name);
        [
            (field("frame_id"), self.frame_id.clone()),
            (field("range_m"), self.range_m.to_string()),
            (field("min_range_m"), self.min_range_m.to_string()),
            (field("fov_deg"), self.fov_deg.to_string()),
            (
                field("mount"),
                self.mount.map_or_else(
                    || "[]".into(),
                    |m| format!("[{}, {}, {}]", m[0], m[1], m[2]),
                ),
            ),
        ]
    }
}

/// A sensor's footprint in its own terms: the mount in the vehicle frame and the shape.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorGeometry {
    /// The sensor's position in the vehicle frame, metres.
    pub mount: [f64; 2],
    /// The sensor's x axis against the vehicle's, radians.
    pub mount_yaw: f64,
    /// Farthest detection, metres.
    pub range: f64,
    /// Nearest detection, metres.
    pub min_range: f64,
    /// Half the field of view, radians.
    pub half_fov: f64,
    /// Whether the field of view is the whole circle (no bearing test).
    pub full_circle: bool,
}

impl SensorGeometry {
    /// The footprint with the vehicle at (x, y) heading `yaw` in the map frame.
    pub fn at(&self, x: f64, y: f64, yaw: f64) -> Footprint {
        let (s, c) = yaw.sin_cos();
        let origin = [
            x + c * self.mount[0] - s * self.mount[1],
            y + s * self.mount[0] + c * self.mount[1],
        ];
        let (axis_sin, axis_cos) = (yaw + self.mount_yaw).sin_cos();
        Footprint {
            origin,
            axis: [axis_cos, axis_sin],
            range: self.range,
            min_range: self.min_range,
            half_fov: self.half_fov,
            full_circle: self.full_circle,
        }
    }

    /// How far from the vehicle's origin a point inside any footprint of this sensor can
    /// be: the radius of the grid query that finds every candidate.
    pub fn reach(&self) -> f64 {
        self.range + self.mount[0].hypot(self.mount[1])
    }
}

/// A sensor's footprint at one pose, in the map frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// The sensor's position.
    pub origin: [f64; 2],
    /// The unit vector of its x axis.
    pub axis: [f64; 2],
    range: f64,
    min_range: f64,
    half_fov: f64,
    full_circle: bool,
}

impl Footprint {
    /// Whether the point `p` is inside: min_range <= distance <= range, and its bearing
    /// from the sensor's x axis within half the field of view (edges included).
    #[inline]
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let d = [p[0] - self.origin[0], p[1] - self.origin[1]];
        let r = d[0].hypot(d[1]);
        if r > self.range || r < self.min_range {
            return false;
        }
        r == 0.0 || self.in_view(d)
    }

    /// The test of [`Footprint::contains`] on squared distances (no root): the candidates'
    /// fold makes it for every frame near every candidate. At the range's edges it may
    /// differ from `contains` by the last bit of a distance; the landmarks' evidence keeps
    /// `contains`.
    #[inline]
    pub fn contains_squared(&self, p: [f64; 2]) -> bool {
        let d = [p[0] - self.origin[0], p[1] - self.origin[1]];
        let r2 = d[0] * d[0] + d[1] * d[1];
        if r2 > self.range * self.range || r2 < self.min_range * self.min_range {
            return false;
        }
        r2 == 0.0 || self.in_view(d)
    }

    /// Whether direction `d` from the sensor lies within half the field of view of its x
    /// axis (edges included); always with a full circle.
    #[inline]
    fn in_view(&self, d: [f64; 2]) -> bool {
        if self.full_circle {
            return true;
        }
        let along = d[0] * self.axis[0] + d[1] * self.axis[1];
        let across = d[1] * self.axis[0] - d[0] * self.axis[1];
        across.atan2(along).abs() <= self.half_fov
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensor(range: f64, min: f64, fov: f64, mount: [f64; 3]) -> SensorGeometry {
        SensorModel {
            range_m: range,
            min_range_m: min,
            fov_deg: fov,
            mount: Some(mount),
            ..SensorModel::named("camera")
        }
        .geometry()
        .unwrap()
    }

    #[test]
    fn the_field_of_view_has_its_edges_inside_and_nothing_behind() {
        // A 90-degree camera at the origin, heading +x: the edges at +-45 degrees count.
        let f = sensor(10.0, 0.0, 90.0, [0.0; 3]).at(0.0, 0.0, 0.0);
        let at = |deg: f64, r: f64| {
            let a = f64::to_radians(deg);
            f.contains([r * a.cos(), r * a.sin()])
        };
        assert!(at(0.0, 5.0) && at(44.9, 5.0) && at(-44.9, 5.0));
        assert!(at(45.0 - 1e-9, 9.0) && at(-45.0 + 1e-9, 9.0));
        assert!(!at(45.1, 5.0) && !at(-45.1, 5.0));
        assert!(
            !at(180.0, 1.0) && !at(135.0, 5.0) && !at(-100.0, 5.0),
            "behind"
        );
        assert!(
            at(0.0, 10.0) && !at(0.0, 10.0 + 1e-9),
            "the range is inclusive"
        );
    }

    #[test]
    fn the_minimum_range_leaves_a_hole() {
        let f = sensor(8.0, 1.0, 360.0, [0.0; 3]).at(2.0, 3.0, 1.0);
        assert!(!f.contains([2.5, 3.0]), "0.5 m: inside the minimum range");
        assert!(f.contains([3.0, 3.0]) && f.contains([2.0, 10.9]));
        assert!(!f.contains([2.0, 11.1]));
    }

    #[test]
    fn a_mount_yawed_90_degrees_looks_to_the_vehicles_left() {
        // Mounted 1 m ahead, looking left (+90); the vehicle at (10, 0) heading +y (90), so
        // the sensor sits at (10, 1) and looks along -x.
        let f = sensor(5.0, 0.0, 60.0, [1.0, 0.0, 90.0]).at(10.0, 0.0, 90f64.to_radians());
        assert!((f.origin[0] - 10.0).abs() < 1e-12 && (f.origin[1] - 1.0).abs() < 1e-12);
        assert!(f.contains([7.0, 1.0]), "ahead of the sensor: -x of the map");
        assert!(!f.contains([13.0, 1.0]), "behind it");
        assert!(
            !f.contains([10.0, 4.0]),
            "ahead of the vehicle, beside the sensor"
        );
        assert!((sensor(5.0, 0.0, 60.0, [3.0, 4.0, 0.0]).reach() - 10.0).abs() < 1e-12);
    }

    #[test]
    fn bad_values_name_the_field() {
        let bad = |s: SensorModel| s.problem().unwrap().0;
        let ok = SensorModel {
            mount: Some([0.0; 3]),
            ..SensorModel::named("front")
        };
        assert!(ok.problem().is_none());
        assert_eq!(
            bad(SensorModel {
                fov_deg: 0.0,
                ..ok.clone()
            }),
            "front.fov_deg"
        );
        assert_eq!(
            bad(SensorModel {
                fov_deg: 361.0,
                ..ok.clone()
            }),
            "front.fov_deg"
        );
        assert_eq!(
            bad(SensorModel {
                range_m: f64::NAN,
                ..ok.clone()
            }),
            "front.range_m"
        );
        assert_eq!(
            bad(SensorModel {
                min_range_m: 30.0,
                ..ok.clone()
            }),
            "front.min_range_m"
        );
        assert_eq!(
            SensorModel {
                mount: None,
                ..ok.clone()
            }
            .problem(),
            None,
            "a mount from tf is a valid configuration"
        );
        assert_eq!(
            bad(SensorModel {
                mount: Some([0.0, f64::INFINITY, 0.0]),
                ..ok.clone()
            }),
            "front.mount"
        );
        assert_eq!(
            bad(SensorModel {
                frame_id: String::new(),
                ..ok
            }),
            "front.frame_id"
        );
    }
}
