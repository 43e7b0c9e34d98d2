//! GeoJSON route writer (RFC 7946): a FeatureCollection with the route as a `LineString` of
//! `[lon, lat, alt_msl]` samples carrying the metrics as properties, plus one `Point` feature
//! per waypoint.
//!
//! Coordinates are WGS 84 degrees (converted from the workspace frame by
//! [`Terrain::to_latlon`]), altitudes metres MSL, rounded to 1e-7 degrees and 0.1 m.

use std::path::Path;

use serde_json::{Value, json};

use crate::metrics::Metrics;
use crate::plan::Route;
use crate::terrain::Terrain;

/// Errors from writing GeoJSON.
#[derive(Debug, thiserror::Error)]
pub enum GeoJsonError {
    /// A workspace point could not be converted to lat/lon.
    #[error("cannot convert a route point to lat/lon: {0}")]
    Crs(#[from] crate::grid::CrsError),
    /// The file could not be written.
    #[error("{path}: cannot write: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

fn round(v: f64, scale: f64) -> f64 {
    (v * scale).round() / scale
}

fn lonlat_alt(terrain: &Terrain, x: f64, y: f64, z: f64) -> Result<Value, GeoJsonError> {
    let (lat, lon) = terrain.to_latlon(x, y)?;
    Ok(json!([round(lon, 1e7), round(lat, 1e7), round(z, 10.0)]))
}

fn finite(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

/// The route and its waypoints as a GeoJSON FeatureCollection.
pub fn route_feature_collection(
    route: &Route,
    metrics: &Metrics,
    terrain: &Terrain,
) -> Result<Value, GeoJsonError> {
    let coords = route
        .samples
        .iter()
        .map(|s| lonlat_alt(terrain, s.x, s.y, s.z))
        .collect::<Result<Vec<_>, _>>()?;
    let f = &metrics.flyability;
    let mut features = vec![json!({
        "type": "Feature",
        "geometry": { "type": "LineString", "coordinates": coords },
        "properties": {
            "kind": "route",
            "planner": route.planner,
            "avg_elevation_m": finite(metrics.avg_elevation_m),
            "mean_terrain_m": finite(metrics.mean_terrain_m),
            "mean_agl_m": finite(metrics.mean_agl_m),
            "length_m": finite(metrics.length_m),
            "valley_deviation_m": finite(metrics.valley_deviation_m),
            "plan_time_s": finite(metrics.plan_time_s),
            "preprocess_time_s": finite(metrics.preprocess_time_s),
            "expanded_nodes": metrics.expanded_nodes,
            "generated_nodes": route.stats.generated,
            "cost": finite(route.stats.cost),
            "flyable": f.flyable,
            "worst_violation": f.worst_violation,
            "min_clearance_m": finite(f.min_clearance_m),
            "min_turn_radius_m": finite(f.min_turn_radius_m),
            "max_climb_deg": finite(f.max_climb_deg),
            "max_dive_deg": finite(f.max_dive_deg),
            "max_altitude_step_m": finite(f.max_altitude_step_m),
            "samples": route.samples.len(),
            "waypoints": route.waypoints.len(),
        }
    })];
    for (i, w) in route.waypoints.iter().enumerate() {
        features.push(json!({
            "type": "Feature",
            "geometry": { "type": "Point", "coordinates": lonlat_alt(terrain, w[0], w[1], w[2])? },
            "properties": { "kind": "waypoint", "index": i, "alt_msl_m": round(w[2], 10.0) }
        }));
    }
    Ok(json!({ "type": "FeatureCollection", "features": features }))
}

/// Writes [`route_feature_collection`] to `path` (pretty-printed).
pub fn write_geojson(
    path: &Path,
    route: &Route,
    metrics: &Metrics,
    terrain: &Terrain,
) -> Result<(), GeoJsonError> {
    let v = route_feature_collection(route, metrics, terrain)?;
    let text = serde_json::to_string_pretty(&v).expect("JSON values always serialise");
    std::fs::write(path, text).map_err(|source| GeoJsonError::Io {
        path: path.to_path_buf(),
        source,
    })
}
