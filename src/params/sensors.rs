//! The sensors' parameters, configured the way nav2 configures plugins: `sensors` (a string
//! array) names them, and each name N has the family `N.frame_id`, `N.range_m`,
//! `N.min_range_m`, `N.fov_deg` and `N.mount`. A family's values may come before or after
//! `sensors` in a parameter file; values of a name that `sensors` does not hold are refused
//! when the set is validated. The node declares each configured sensor's family beside the
//! table's parameters ([`Declared`]), read at start-up like the rest of the core's.

use super::{as_f64, as_list, as_str, show, Access, ParamValue, Params, ParamsError, RosType};
use crate::core::SensorModel;
use serde_yaml_ng::Value;

/// One field of a sensor's family.
#[derive(Debug)]
pub struct SensorField {
    /// The name after `N.`.
    pub field: &'static str,
    /// The type the node declares it with.
    pub ros_type: RosType,
    /// Its unit, if any.
    pub unit: Option<&'static str>,
    /// One line on what it does.
    pub description: &'static str,
    set: fn(&mut SensorModel, &str, &Value) -> Result<(), ParamsError>,
    get: fn(&SensorModel) -> ParamValue,
}

/// The family's fields, in the order the node declares them.
pub static SENSOR_FIELDS: &[SensorField] = &[
    SensorField {
        field: "frame_id",
        ros_type: RosType::String,
        unit: None,
        description: "The frame its scans carry in header.frame_id (default: the sensor's name).",
        set: |s, n, v| {
            s.frame_id = as_str(n, v)?.to_string();
            Ok(())
        },
        get: |s| ParamValue::String(s.frame_id.clone()),
    },
    SensorField {
        field: "range_m",
        ros_type: RosType::Double,
        unit: Some("m"),
        description: "The farthest it detects a landmark.",
        set: |s, n, v| {
            s.range_m = as_f64(n, v)?;
            Ok(())
        },
        get: |s| ParamValue::Double(s.range_m),
    },
    SensorField {
        field: "min_range_m",
        ros_type: RosType::Double,
        unit: Some("m"),
        description: "The nearest it detects a landmark.",
        set: |s, n, v| {
            s.min_range_m = as_f64(n, v)?;
            Ok(())
        },
        get: |s| ParamValue::Double(s.min_range_m),
    },
    SensorField {
        field: "fov_deg",
        ros_type: RosType::Double,
        unit: Some("deg"),
        description: "Horizontal field of view, centred on the sensor's x axis, in (0, 360].",
        set: |s, n, v| {
            s.fov_deg = as_f64(n, v)?;
            Ok(())
        },
        get: |s| ParamValue::Double(s.fov_deg),
    },
    SensorField {
        field: "mount",
        ros_type: RosType::DoubleArray,
        unit: None,
        description: "[x_m, y_m, yaw_deg] of the sensor in base_frame (empty: from tf, \
                      base_frame -> frame_id).",
        set: |s, n, v| {
            let values = as_list(n, v, "a list of three numbers [x_m, y_m, yaw_deg]")?
                .iter()
                .map(|x| as_f64(n, x))
                .collect::<Result<Vec<f64>, _>>()?;
            s.mount = match values[..] {
                [] => None,
                [x, y, yaw] => Some([x, y, yaw]),
                _ => {
                    return Err(ParamsError::Invalid {
                        name: n.to_string(),
                        reason: format!(
                            "must be [x_m, y_m, yaw_deg] or empty (from tf), got {}",
                            show(v)
                        ),
                    })
                }
            };
            Ok(())
        },
        get: |s| ParamValue::DoubleArray(s.mount.map_or_else(Vec::new, |m| m.to_vec())),
    },
];

/// The family field `name` is, if any: (the sensor's name, the field).
pub fn sensor_field(name: &str) -> Option<(&str, &'static SensorField)> {
    let (sensor, field) = name.rsplit_once('.')?;
    if sensor.is_empty() || name.starts_with("qos_overrides.") {
        return None;
    }
    SENSOR_FIELDS
        .iter()
        .find(|f| f.field == field)
        .map(|f| (sensor, f))
}

/// A parameter the node declares: an entry of the table, or a field of a configured
/// sensor's family.
#[derive(Debug, Clone, Copy)]
pub enum Declared<'a> {
    /// One of [`super::PARAMETERS`].
    Table(&'static super::Parameter),
    /// A field of the sensor of this name.
    Sensor(&'a str, &'static SensorField),
}

impl Declared<'_> {
    /// The type the node declares it with.
    pub fn ros_type(&self) -> RosType {
        match self {
            Declared::Table(p) => p.ros_type,
            Declared::Sensor(_, f) => f.ros_type,
        }
    }

    /// Its unit, if any.
    pub fn unit(&self) -> Option<&'static str> {
        match self {
            Declared::Table(p) => p.unit,
            Declared::Sensor(_, f) => f.unit,
        }
    }

    /// One line on what it does.
    pub fn description(&self) -> &'static str {
        match self {
            Declared::Table(p) => p.description,
            Declared::Sensor(_, f) => f.description,
        }
    }

    /// When it is read (a sensor's family: at start-up, as `sensors`).
    pub fn access(&self) -> Access {
        match self {
            Declared::Table(p) => p.access,
            Declared::Sensor(..) => Access::StartUp,
        }
    }

    /// The closed interval its value lies in, where the table says.
    pub fn range(&self) -> Option<(f64, f64)> {
        match self {
            Declared::Table(p) => p.range,
            Declared::Sensor(..) => None,
        }
    }

    /// The value in force.
    pub fn value(&self, params: &Params) -> ParamValue {
        match self {
            Declared::Table(p) => p.value(params),
            Declared::Sensor(name, f) => {
                let sensor = params.core.sensors.iter().find(|s| s.name == *name);
                (f.get)(sensor.expect("declared: a configured sensor"))
            }
        }
    }
}

impl Params {
    /// The parameter the node declares as `name` (None: not declared).
    pub fn declared(&self, name: &str) -> Option<Declared<'_>> {
        if let Some(p) = super::parameter(name) {
            return Some(Declared::Table(p));
        }
        let (sensor, field) = sensor_field(name)?;
        let s = self.core.sensors.iter().find(|s| s.name == sensor)?;
        Some(Declared::Sensor(&s.name, field))
    }

    /// Every declared parameter's name, in the order the node declares them: the table's,
    /// each configured sensor's family right after `sensors`.
    pub fn declared_names(&self) -> Vec<String> {
        let mut names = Vec::new();
        for p in super::PARAMETERS.iter() {
            names.push(p.name.to_string());
            if p.name == "sensors" {
                for s in &self.core.sensors {
                    names.extend(
                        SENSOR_FIELDS
                            .iter()
                            .map(|f| format!("{}.{}", s.name, f.field)),
                    );
                }
            }
        }
        names
    }

    /// Sets `name` if it is a field of a sensor's family (true), from a file or `-p`.
    pub(super) fn set_sensor_field(&mut self, name: &str, v: &Value) -> Result<bool, ParamsError> {
        let Some((sensor, field)) = sensor_field(name) else {
            return Ok(false);
        };
        let family = self
            .sensor_families
            .entry(sensor.to_string())
            .or_insert_with(|| SensorModel::named(sensor));
        (field.set)(family, name, v)?;
        self.sync_sensors();
        Ok(true)
    }

    /// Names the sensors (`sensors`), each with its family's values given so far.
    pub(crate) fn set_sensor_names(&mut self, names: Vec<String>) {
        self.core.sensors = names.iter().map(|n| SensorModel::named(n)).collect();
        self.sync_sensors();
    }

    /// Puts the families' values into the named sensors.
    fn sync_sensors(&mut self) {
        for s in &mut self.core.sensors {
            if let Some(family) = self.sensor_families.get(&s.name) {
                *s = family.clone();
            }
        }
    }

    /// A family given for a name that `sensors` does not hold.
    pub(super) fn validate_sensor_families(&self) -> Result<(), ParamsError> {
        let named: Vec<&str> = self.core.sensors.iter().map(|s| s.name.as_str()).collect();
        match self
            .sensor_families
            .keys()
            .find(|k| !named.contains(&k.as_str()))
        {
            Some(stray) => Err(ParamsError::Invalid {
                name: format!("{stray}.*"),
                reason: format!(
                    "'{stray}' is not one of sensors [{}]: add it there or remove its parameters",
                    named.join(", ")
                ),
            }),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(text: &str) -> Result<Params, ParamsError> {
        let dir = std::env::temp_dir().join(format!(
            "map_scorer_sensors_{}_{}",
            std::process::id(),
            text.len()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.yaml");
        std::fs::write(&path, text).unwrap();
        let mut p = Params::default();
        let applied = p.apply_file(&path, "map_scorer");
        std::fs::remove_dir_all(&dir).unwrap();
        applied?;
        p.validate()?;
        Ok(p)
    }

    #[test]
    fn a_family_may_come_before_or_after_sensors_and_takes_the_defaults_it_leaves() {
        let after = "map_scorer:\n  ros__parameters:\n    sensors: [camera, lidar]\n    \
                     camera:\n      fov_deg: 64.0\n      range_m: 8.0\n      mount: [0.1, 0.0, 0.0]\n    \
                     lidar:\n      mount: [0.0, 0.0, 180.0]\n      frame_id: velodyne\n";
        let before = "map_scorer:\n  ros__parameters:\n    camera:\n      fov_deg: 64.0\n      \
                      range_m: 8.0\n      mount: [0.1, 0.0, 0.0]\n    lidar.mount: [0.0, 0.0, 180.0]\n    \
                      lidar.frame_id: velodyne\n    sensors: [camera, lidar]\n";
        let (a, b) = (file(after).unwrap(), file(before).unwrap());
        assert_eq!(a.core.sensors, b.core.sensors);
        let camera = &a.core.sensors[0];
        assert_eq!(
            (
                camera.frame_id.as_str(),
                camera.fov_deg,
                camera.range_m,
                camera.min_range_m
            ),
            ("camera", 64.0, 8.0, 0.0)
        );
        assert_eq!(a.core.sensors[1].frame_id, "velodyne");
        assert_eq!(a.core.sensors[1].mount, Some([0.0, 0.0, 180.0]));
        // Declared as the node lists them: each family right after `sensors`.
        let names = a.declared_names();
        let at = names.iter().position(|n| n == "sensors").unwrap();
        assert_eq!(names[at + 1], "camera.frame_id");
        assert_eq!(names[at + 10], "lidar.mount");
        let d = a.declared("camera.fov_deg").unwrap();
        assert_eq!((d.unit(), d.access()), (Some("deg"), Access::StartUp));
        assert!(matches!(d.value(&a), ParamValue::Double(v) if v == 64.0));
        assert!(
            a.declared("radar.fov_deg").is_none(),
            "not a configured sensor"
        );
        // -p on the command line, as ROS reads it.
        let mut p = a.clone();
        p.set_from_text("camera.fov_deg", "70.0").unwrap();
        assert_eq!(p.core.sensors[0].fov_deg, 70.0);
    }

    #[test]
    fn bad_families_are_refused_with_the_parameter_named() {
        let head = "map_scorer:\n  ros__parameters:\n";
        let err = |body: &str| file(&format!("{head}{body}")).unwrap_err().to_string();
        let e = err(
            "    sensors: [camera]\n    camra.fov_deg: 64.0\n    camera.mount: [0.0, 0.0, 0.0]\n",
        );
        assert!(
            e.contains("camra.*") && e.contains("not one of sensors [camera]"),
            "{e}"
        );
        let e = err("    sensors: [camera]\n    camera.mount: [0.0, 0.0]\n");
        assert!(
            e.contains("camera.mount") && e.contains("[x_m, y_m, yaw_deg]"),
            "{e}"
        );
        let e = err(
            "    sensors: [camera]\n    camera.fov_deg: 400.0\n    camera.mount: [0.0, 0.0, 0.0]\n",
        );
        assert!(
            e.contains("camera.fov_deg") && e.contains("(0, 360]"),
            "{e}"
        );
        // No mount: from tf, a valid configuration.
        let p = file(&format!("{head}    sensors: [camera]\n")).unwrap();
        assert_eq!(p.core.sensors[0].mount, None);
        let e = err(
            "    sensors: [a, b]\n    a.mount: [0.0, 0.0, 0.0]\n    b.mount: [0.0, 0.0, 0.0]\n    b.frame_id: a\n",
        );
        assert!(e.contains("same frame_id"), "{e}");
        let e = err("    sensors: camera\n");
        assert!(e.contains("sensors") && e.contains("list"), "{e}");
    }
}
