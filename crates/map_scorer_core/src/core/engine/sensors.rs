//! Where the sensors sit: a mount resolved from the transform tree reaches the core here
//! ([`Core::set_sensor_mount`]), and the reach of the footprints known so far.

use super::Core;
use crate::core::sensor::SensorGeometry;

impl Core {
    /// Where a sensor mounted from tf sits now: (x, y) metres and yaw radians in the vehicle
    /// frame, as the adapter resolved it from the transform tree (`base_frame` to the
    /// sensor's frame), or None: not known any more. The scans and trail points committed
    /// from now on use it. A mount given in the parameters is never replaced (false, as for
    /// an unknown sensor or a value that is not finite).
    pub fn set_sensor_mount(&mut self, sensor: u16, at: Option<[f64; 3]>) -> bool {
        let i = sensor as usize;
        let Some(model) = self.params.sensors.get(i) else {
            return false;
        };
        if model.mount.is_some() || at.is_some_and(|a| !a.iter().all(|v| v.is_finite())) {
            return false;
        }
        self.timing.sensors[i] = at.map(|[x, y, yaw]| model.mounted_at(x, y, yaw));
        self.timing.sensor_reach = reach_of(&self.timing.sensors);
        true
    }

    /// Whether sensor `sensor`'s mount is known (given, or resolved from tf).
    pub fn sensor_mount_known(&self, sensor: u16) -> bool {
        self.timing
            .sensors
            .get(sensor as usize)
            .is_some_and(|g| g.is_some())
    }
}

/// How far from the vehicle any known sensor footprint reaches (the candidates' query).
pub(super) fn reach_of(sensors: &[Option<SensorGeometry>]) -> f64 {
    sensors
        .iter()
        .flatten()
        .map(|g| g.reach())
        .fold(0.0, f64::max)
}
