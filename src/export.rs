//! The map a localiser can load, as files: `pruned_map.csv` (the prior-map CSV format, so it
//! loads again as `prior_map_file`), and `pruned_map.geojson` / `scored_map.geojson`
//! (RFC 7946). `map_scorer export` and the node's `~/save_map` both write them from here.
//!
//! GeoJSON needs WGS84 longitude and latitude; the map frame is taken as east-north-up
//! metres in the local tangent plane at an origin the user gives (latitude, longitude, on
//! the WGS84 ellipsoid, height 0). The conversion is exact (ENU -> ECEF -> geodetic), not a
//! flat-earth approximation, so large maps stay right. Without an origin GeoJSON is refused.
//!
//! Files are written whole or not at all: each goes to a temporary name in the target
//! directory, is flushed, and is renamed into place only once every file was written.

use crate::outputs;
use crate::pipeline::ScoredTable;
use std::fs::{self, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// What to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `pruned_map.csv`.
    Csv,
    /// `pruned_map.geojson` and `scored_map.geojson`.
    GeoJson,
}

/// A geodetic origin of the map frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Origin {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
}

/// A request that cannot be met.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A format name not known.
    #[error("unknown format '{0}' (csv, geojson)")]
    Format(String),
    /// An origin that is no place on earth.
    #[error(
        "bad origin {0}: want LAT,LON in degrees, latitude in [-90, 90], longitude in [-180, 180]"
    )]
    Origin(String),
    /// GeoJSON without an origin.
    #[error(
        "GeoJSON needs the map frame's geodetic origin (east-north-up metres at LAT,LON): \
         give --origin LAT,LON (the node: map_origin_lat and map_origin_lon)"
    )]
    NoOrigin,
    /// The directory cannot be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// Formats from a comma-separated list (`csv,geojson`); at least one.
pub fn parse_formats(text: &str) -> Result<Vec<Format>, ExportError> {
    let mut formats = Vec::new();
    for name in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let f = match name.to_ascii_lowercase().as_str() {
            "csv" => Format::Csv,
            "geojson" => Format::GeoJson,
            _ => return Err(ExportError::Format(name.to_string())),
        };
        if !formats.contains(&f) {
            formats.push(f);
        }
    }
    if formats.is_empty() {
        return Err(ExportError::Format(text.to_string()));
    }
    Ok(formats)
}

impl Origin {
    /// An origin from degrees, checked.
    pub fn new(lat_deg: f64, lon_deg: f64) -> Result<Origin, ExportError> {
        if (-90.0..=90.0).contains(&lat_deg) && (-180.0..=180.0).contains(&lon_deg) {
            Ok(Origin { lat_deg, lon_deg })
        } else {
            Err(ExportError::Origin(format!("{lat_deg},{lon_deg}")))
        }
    }

    /// `LAT,LON`.
    pub fn parse(text: &str) -> Result<Origin, ExportError> {
        let bad = || ExportError::Origin(text.to_string());
        let (lat, lon) = text.split_once(',').ok_or_else(bad)?;
        let lat: f64 = lat.trim().parse().map_err(|_| bad())?;
        let lon: f64 = lon.trim().parse().map_err(|_| bad())?;
        Origin::new(lat, lon).map_err(|_| bad())
    }

    /// WGS84 (longitude, latitude) in degrees of east-north-up metres from the origin.
    pub fn to_lon_lat(&self, enu: [f64; 3]) -> (f64, f64) {
        let (lat0, lon0) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let base = ecef(lat0, lon0, 0.0);
        let (sl, cl) = lat0.sin_cos();
        let (so, co) = lon0.sin_cos();
        let [e, n, u] = enu;
        // The transpose of the ECEF -> ENU rotation.
        let x = base[0] - so * e - sl * co * n + cl * co * u;
        let y = base[1] + co * e - sl * so * n + cl * so * u;
        let z = base[2] + cl * n + sl * u;
        let (lat, lon) = geodetic(x, y, z);
        (lon.to_degrees(), lat.to_degrees())
    }
}

/// WGS84 semi-major axis (m) and first eccentricity squared.
const A: f64 = 6_378_137.0;
const E2: f64 = 6.694_379_990_141_316e-3;

fn ecef(lat: f64, lon: f64, h: f64) -> [f64; 3] {
    let n = A / (1.0 - E2 * lat.sin().powi(2)).sqrt();
    [
        (n + h) * lat.cos() * lon.cos(),
        (n + h) * lat.cos() * lon.sin(),
        (n * (1.0 - E2) + h) * lat.sin(),
    ]
}

/// ECEF to (latitude, longitude) in radians, by fixed-point iteration on the latitude
/// (converges to well below a micrometre in a handful of steps near the surface).
fn geodetic(x: f64, y: f64, z: f64) -> (f64, f64) {
    let lon = y.atan2(x);
    let p = x.hypot(y);
    let mut lat = z.atan2(p * (1.0 - E2));
    for _ in 0..10 {
        let n = A / (1.0 - E2 * lat.sin().powi(2)).sqrt();
        let h = p / lat.cos() - n;
        lat = z.atan2(p * (1.0 - E2 * n / (n + h)));
    }
    (lat, lon)
}

/// The files of `formats` for `table`: (file name, contents).
pub fn files(
    table: &ScoredTable,
    formats: &[Format],
    origin: Option<Origin>,
) -> Result<Vec<(&'static str, String)>, ExportError> {
    let mut out = Vec::new();
    for format in formats {
        match format {
            Format::Csv => out.push(("pruned_map.csv", outputs::pruned_map_csv(table))),
            Format::GeoJson => {
                let origin = origin.ok_or(ExportError::NoOrigin)?;
                out.push(("pruned_map.geojson", geojson(table, origin, true)));
                out.push(("scored_map.geojson", geojson(table, origin, false)));
            }
        }
    }
    Ok(out)
}

/// A FeatureCollection of Points, one per landmark (kept ones only when `kept_only`), with
/// the properties id, class, score (null when none), kept, decision.
pub fn geojson(table: &ScoredTable, origin: Origin, kept_only: bool) -> String {
    let features: Vec<serde_json::Value> = table
        .rows
        .iter()
        .zip(&table.scores)
        .zip(&table.decisions)
        .filter(|(_, d)| !kept_only || d.kept())
        .map(|((r, score), decision)| {
            let (lon, lat) = origin.to_lon_lat(r.position);
            serde_json::json!({
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [lon, lat]},
                "properties": {
                    "id": r.id,
                    "class": r.class.name(),
                    "score": score.is_finite().then_some(*score),
                    "kept": decision.kept(),
                    "decision": decision.name(),
                },
            })
        })
        .collect();
    let collection = serde_json::json!({"type": "FeatureCollection", "features": features});
    serde_json::to_string(&collection).expect("JSON values serialise") + "\n"
}

/// Writes `files` into `dir` (created if missing), whole or not at all; returns their paths.
pub fn write_all(dir: &Path, files: &[(&str, String)]) -> Result<Vec<PathBuf>, ExportError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ExportError::Io { path, source }
    };
    fs::create_dir_all(dir).map_err(io(dir))?;
    // A target that is not a file would fail its rename after others were renamed.
    for (name, _) in files {
        let path = dir.join(name);
        if path.exists() && !path.is_file() {
            return Err(io(&path)(std::io::Error::other("exists and is not a file")));
        }
    }
    let mut temps: Vec<(PathBuf, PathBuf)> = Vec::new();
    let result = (|| {
        for (name, text) in files {
            let path = dir.join(name);
            let temp = dir.join(format!(".tmp.{name}.{}", std::process::id()));
            let mut file = OpenOptions::new()
                .write(true)
                .create(true)
                .truncate(true)
                .open(&temp)
                .map_err(io(&temp))?;
            temps.push((temp.clone(), path));
            file.write_all(text.as_bytes()).map_err(io(&temp))?;
            file.sync_all().map_err(io(&temp))?;
        }
        for (temp, path) in &temps {
            fs::rename(temp, path).map_err(io(path))?;
        }
        Ok(temps.iter().map(|(_, p)| p.clone()).collect())
    })();
    if result.is_err() {
        for (temp, _) in &temps {
            let _ = fs::remove_file(temp);
        }
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enu_to_wgs84_matches_known_distances() {
        // Over 1 km the tangent plane and the ellipsoid differ by tens of micrometres, so a step of
        // d metres is d / M radians of latitude and d / (N cos lat) of longitude, with the
        // ellipsoid's radii of curvature M = a (1 - e2) / w^3 and N = a / w,
        // w = sqrt(1 - e2 sin^2 lat): an independent closed form.
        let degrees_per_metre = |lat_deg: f64| {
            let w = (1.0 - E2 * lat_deg.to_radians().sin().powi(2)).sqrt();
            let m = A * (1.0 - E2) / w.powi(3);
            let n = A / w;
            (
                1.0 / (n * lat_deg.to_radians().cos()).to_radians(),
                1.0 / m.to_radians(),
            )
        };
        // 2e-8 degrees, about 2 mm: the radii change along a 1 km step by about 1e-6
        // (the first-order formula's own error), the exact conversion is far closer.
        let close = |got: f64, want: f64| (got - want).abs() < 2e-8;
        for (lat0, lon0) in [(0.0, 0.0), (45.0, 7.0), (-33.9, 151.2), (70.0, -150.0)] {
            let o = Origin::new(lat0, lon0).unwrap();
            let (per_east, per_north) = degrees_per_metre(lat0);
            let (lon, lat) = o.to_lon_lat([1000.0, 0.0, 0.0]);
            assert!(close(lon, lon0 + 1000.0 * per_east), "{lat0}: {lon}");
            // Going east on the tangent plane moves off the parallel by d^2 tan(lat) / 2N.
            assert!((lat - lat0).abs() < 1e-5, "{lat0}: {lat}");
            let (lon, lat) = o.to_lon_lat([0.0, -1000.0, 0.0]);
            assert!(close(lat, lat0 - 1000.0 * per_north), "{lat0}: {lat}");
            assert!(close(lon, lon0), "{lat0}: {lon}");
            let (lon, lat) = o.to_lon_lat([0.0, 0.0, 0.0]);
            assert!(close(lon, lon0) && close(lat, lat0));
        }
        // At the equator a degree of longitude is the textbook 111,319.49 m.
        let (per_east, _) = degrees_per_metre(0.0);
        assert!((1.0 / per_east - 111_319.49).abs() < 0.01);
    }

    #[test]
    fn formats_and_origins_are_checked() {
        assert_eq!(
            parse_formats("csv, GeoJSON,csv").unwrap(),
            [Format::Csv, Format::GeoJson]
        );
        assert!(parse_formats("kml").is_err());
        assert!(parse_formats("").is_err());
        assert_eq!(
            Origin::parse("-33.89, 151.19").unwrap(),
            Origin::new(-33.89, 151.19).unwrap()
        );
        for bad in ["91,0", "0,181", "nan,0", "1", "a,b"] {
            assert!(Origin::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_directory_that_cannot_be_written_leaves_nothing_behind() {
        let dir = std::env::temp_dir().join(format!("map_scorer_export_{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let paths = write_all(&dir, &[("a.csv", "1\n".into()), ("b.csv", "2\n".into())]).unwrap();
        assert_eq!(paths.len(), 2);
        assert_eq!(fs::read_to_string(dir.join("b.csv")).unwrap(), "2\n");
        // A file where the directory should be.
        let file = dir.join("a.csv");
        let err = write_all(&file.join("sub"), &[("c.csv", String::new())]).unwrap_err();
        assert!(err.to_string().contains("cannot write"), "{err}");
        // A target that is a directory: the rename fails, and no temporary file stays.
        fs::create_dir(dir.join("d.csv")).unwrap();
        assert!(write_all(&dir, &[("e.csv", "x".into()), ("d.csv", "y".into())]).is_err());
        assert!(
            !dir.join("e.csv").exists(),
            "e.csv was renamed before d.csv failed"
        );
        let left: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().starts_with(".tmp."))
            .collect();
        assert!(left.is_empty(), "{left:?}");
        fs::remove_dir_all(&dir).unwrap();
    }
}
