//! Route writers: GeoJSON, KML, GPX, CSV and QGroundControl `.plan`, all fed from one
//! geo-referenced route type, [`GeoRoute`].
//!
//! [`write_route`] picks the format from the file extension ([`Format::from_path`]); each
//! writer module also offers `write(&mut impl Write, ..)` and `to_string(..)`.
//!
//! | extension | format | module |
//! |---|---|---|
//! | `.kml` | KML 2.2, absolute altitudes (Google Earth) | [`kml`] |
//! | `.gpx` | GPX 1.1 track, route and start/goal waypoints | [`gpx`] |
//! | `.csv` | one row per dense sample, header row | [`csv`] |
//! | `.plan` | QGroundControl mission, AMSL waypoints | [`qgc`] |
//! | `.waypoints` | MAVLink waypoint file `QGC WPL 110` (Mission Planner, MAVProxy) | [`waypoints`] |
//! | `.geojson`, `.json` | GeoJSON (QGIS) | `geojson` |

pub mod csv;
pub mod geojson;
pub mod georoute;
pub mod gpx;
pub mod kml;
pub mod qgc;
pub mod waypoints;

pub use georoute::{GeoRoute, GeoRouteError, GeoSample, GeoWaypoint};

use std::io::Write;
use std::path::{Path, PathBuf};

/// An export format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// GeoJSON FeatureCollection (`.geojson`, `.json`).
    GeoJson,
    /// KML 2.2 (`.kml`).
    Kml,
    /// GPX 1.1 (`.gpx`).
    Gpx,
    /// Comma-separated values (`.csv`).
    Csv,
    /// QGroundControl mission plan (`.plan`).
    QgcPlan,
    /// MAVLink waypoint file, `QGC WPL 110` (`.waypoints`).
    MavWaypoints,
}

/// The extensions [`Format::from_path`] recognises, for messages.
pub const SUPPORTED_EXTENSIONS: &str = ".geojson, .json, .kml, .gpx, .csv, .plan, .waypoints";

impl Format {
    /// The format for a file name's extension (case-insensitive).
    pub fn from_path(path: &Path) -> Result<Format, ExportError> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        match ext.as_str() {
            "geojson" | "json" => Ok(Format::GeoJson),
            "kml" => Ok(Format::Kml),
            "gpx" => Ok(Format::Gpx),
            "csv" => Ok(Format::Csv),
            "plan" => Ok(Format::QgcPlan),
            "waypoints" => Ok(Format::MavWaypoints),
            _ => Err(ExportError::UnknownFormat {
                path: path.to_path_buf(),
                extension: ext,
            }),
        }
    }

    /// The usual file extension (without the dot).
    pub fn extension(self) -> &'static str {
        match self {
            Format::GeoJson => "geojson",
            Format::Kml => "kml",
            Format::Gpx => "gpx",
            Format::Csv => "csv",
            Format::QgcPlan => "plan",
            Format::MavWaypoints => "waypoints",
        }
    }
}

/// Errors from writing a route.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The extension names no known format.
    #[error(
        "{path}: unknown route format '{extension}'; supported extensions: {SUPPORTED_EXTENSIONS}"
    )]
    UnknownFormat {
        /// The file.
        path: PathBuf,
        /// The extension seen (lower case, may be empty).
        extension: String,
    },
    /// The route has no samples.
    #[error("cannot export route from planner '{0}': it has no samples")]
    EmptyRoute(String),
    /// A mission format was asked for a route the flyability checker rejects.
    #[error(
        "refusing to write a {format} mission for a route that is not flyable ({violation}); an \
         autopilot would fly it as given. Write it anyway with --allow-unflyable \
         (GeoRoute::allow_unflyable), or choose a planner that returns flyable routes \
         (hybrid-astar)"
    )]
    Unflyable {
        /// The format refused.
        format: &'static str,
        /// The checker's worst violation.
        violation: &'static str,
    },
    /// Writing failed.
    #[error("{path}: cannot write: {source}")]
    Io {
        /// The file (empty for in-memory writers).
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

/// Writes `route` to `out` in `format`.
pub fn write_route_to(
    out: &mut dyn Write,
    format: Format,
    route: &GeoRoute,
) -> Result<(), ExportError> {
    if route.samples.is_empty() {
        return Err(ExportError::EmptyRoute(route.planner.clone()));
    }
    check_mission(format, route)?;
    let io = |source| ExportError::Io {
        path: PathBuf::new(),
        source,
    };
    match format {
        Format::Kml => kml::write(out, route, &kml::KmlOptions::default()).map_err(io),
        Format::Gpx => gpx::write(out, route).map_err(io),
        Format::Csv => csv::write(out, route).map_err(io),
        Format::QgcPlan => qgc::write(out, route).map_err(io),
        Format::MavWaypoints => waypoints::write(out, route, route.altitude_frame).map_err(io),
        Format::GeoJson => geojson::write(out, route).map_err(io),
    }
}

impl Format {
    /// True for formats an autopilot flies as given (QGroundControl `.plan`).
    pub fn is_mission(self) -> bool {
        matches!(self, Format::QgcPlan)
    }
}

/// Refuses a mission format for an unflyable route unless [`GeoRoute::allow_unflyable`].
pub fn check_mission(format: Format, route: &GeoRoute) -> Result<(), ExportError> {
    let f = &route.metrics.flyability;
    if format.is_mission() && !f.flyable && !route.allow_unflyable {
        return Err(ExportError::Unflyable {
            format: "QGroundControl .plan",
            violation: f.worst_violation.unwrap_or("unknown violation"),
        });
    }
    Ok(())
}

/// Writes `route` to `path`, choosing the format from the extension; returns the format used.
pub fn write_route(path: impl AsRef<Path>, route: &GeoRoute) -> Result<Format, ExportError> {
    let path = path.as_ref();
    let format = Format::from_path(path)?;
    // Render in memory first so a failing writer leaves no half-written file.
    let mut buf = Vec::new();
    write_route_to(&mut buf, format, route)?;
    crate::atomic::write(path, buf).map_err(|source| ExportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(format)
}

/// Escapes text for XML element content and attribute values.
pub(crate) fn xml_escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => {}
            c => o.push(c),
        }
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_from_extensions() {
        assert_eq!(Format::from_path(Path::new("a.KML")).unwrap(), Format::Kml);
        assert_eq!(
            Format::from_path(Path::new("a/b.plan")).unwrap(),
            Format::QgcPlan
        );
        assert_eq!(
            Format::from_path(Path::new("x.json")).unwrap(),
            Format::GeoJson
        );
        let e = Format::from_path(Path::new("route.shp"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("'shp'") && e.contains(".gpx") && e.contains(".plan"),
            "{e}"
        );
        assert!(Format::from_path(Path::new("route")).is_err());
    }

    #[test]
    fn xml_escaping() {
        assert_eq!(xml_escape("a<b & \"c\"\u{1}"), "a&lt;b &amp; &quot;c&quot;");
    }
}
