//! Mission files: start, ordered waypoints (with optional altitude and heading), goal, aircraft,
//! constraints and no-fly zones in one file, as TOML or GeoJSON.
//!
//! TOML (`.toml`):
//!
//! ```toml
//! [start]
//! lat = 34.30047
//! lon = -118.27088
//! # alt_m = 700.0      optional, metres MSL (default terrain + margin)
//! # heading_deg = 90   optional, true bearing
//!
//! [[waypoint]]          # repeat, flown in order
//! lat = 34.29486
//! lon = -118.18616
//!
//! [goal]
//! lat = 34.30745
//! lon = -118.10863
//!
//! [aircraft]            # optional: fields of the aircraft file
//! airspeed_mps = 30.0
//!
//! [constraints]         # optional
//! max_altitude_msl_m = 2500.0
//! max_agl_m = 300.0
//!
//! [[no_fly]]            # optional, repeat: a polygon of [lat, lon] vertices
//! name = "range"
//! polygon = [[34.29, -118.24], [34.29, -118.23], [34.30, -118.23]]
//! # floor_m, ceiling_m, reference = "MSL" | "AGL" as in GeoJSON zones
//! ```
//!
//! GeoJSON (`.geojson`/`.json`): a FeatureCollection whose Point features carry a `role`
//! property (`"start"`, `"waypoint"` or `"goal"`; waypoints in the order of the features, or by an
//! `order` property when all have one) and optional `alt_m`, `heading_deg`; whose Polygon and
//! MultiPolygon features are no-fly zones ([`super::airspace`]); and whose optional top-level
//! members `aircraft` and `constraints` are as in TOML.

use serde::Deserialize;
use serde_json::Value;

use super::airspace::{self, AirspaceError, Zone};
use crate::plan::Aircraft;

/// Largest mission file read (bytes).
pub const MAX_FILE_BYTES: u64 = 64 << 20;

/// A point of a mission.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stop {
    /// Latitude (degrees, WGS 84).
    pub lat: f64,
    /// Longitude (degrees, WGS 84).
    pub lon: f64,
    /// Altitude MSL (m); `None` = terrain + safety margin.
    #[serde(default)]
    pub alt_m: Option<f64>,
    /// True heading (degrees); `None` = free.
    #[serde(default)]
    pub heading_deg: Option<f64>,
}

/// Hard constraints of a mission.
#[derive(Debug, Clone, Copy, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Constraints {
    /// Maximum altitude MSL (m): [`Aircraft::max_msl_m`].
    #[serde(default)]
    pub max_altitude_msl_m: Option<f64>,
    /// Ceiling above ground (m): [`Aircraft::max_agl_m`].
    #[serde(default)]
    pub max_agl_m: Option<f64>,
}

/// A mission read from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionFile {
    /// Start.
    pub start: Stop,
    /// Waypoints (via-points), in order.
    pub waypoints: Vec<Stop>,
    /// Goal.
    pub goal: Stop,
    /// The aircraft, when the file gives one (its fields over the defaults).
    pub aircraft: Option<Aircraft>,
    /// Constraints.
    pub constraints: Constraints,
    /// No-fly zones.
    pub no_fly: Vec<Zone>,
}

impl MissionFile {
    /// `aircraft` (the file's, or `base` when it has none) with the file's constraints applied
    /// and validated.
    pub fn aircraft_or(&self, base: Aircraft) -> Result<Aircraft, AirspaceError> {
        let mut a = self.aircraft.unwrap_or(base);
        if let Some(c) = self.constraints.max_altitude_msl_m {
            a.max_msl_m = Some(c);
        }
        if let Some(c) = self.constraints.max_agl_m {
            a.max_agl_m = Some(c);
        }
        a.validate()
            .map_err(|e| AirspaceError(format!("mission aircraft/constraints: {e}")))?;
        Ok(a)
    }
}

fn err(msg: impl Into<String>) -> AirspaceError {
    AirspaceError(msg.into())
}

fn check_stop(s: &Stop, what: &str) -> Result<(), AirspaceError> {
    let lat_ok = s.lat.is_finite() && (-90.0..=90.0).contains(&s.lat);
    let lon_ok = s.lon.is_finite() && (-180.0..=180.0).contains(&s.lon);
    if !(lat_ok && lon_ok) {
        return Err(err(format!(
            "{what}: latitude {} / longitude {} out of range",
            s.lat, s.lon
        )));
    }
    for (v, name) in [(s.alt_m, "alt_m"), (s.heading_deg, "heading_deg")] {
        if v.is_some_and(|v| !v.is_finite()) {
            return Err(err(format!("{what}: {name} must be a finite number")));
        }
    }
    Ok(())
}

/// Parses a mission file; `name` (the file name) picks the format by its extension (`.toml`,
/// else GeoJSON) and names the input in messages.
pub fn parse(text: &str, name: &str) -> Result<MissionFile, AirspaceError> {
    let lower = name.to_ascii_lowercase();
    let m = if lower.ends_with(".toml") {
        parse_toml(text, name)?
    } else if lower.ends_with(".geojson") || lower.ends_with(".json") {
        parse_geojson(text, name)?
    } else {
        return Err(err(format!(
            "{name}: a mission file must be .toml, .geojson or .json"
        )));
    };
    if m.waypoints.len() > super::legs::MAX_VIA {
        return Err(err(format!(
            "{name}: {} waypoints (at most {})",
            m.waypoints.len(),
            super::legs::MAX_VIA
        )));
    }
    check_stop(&m.start, &format!("{name}: start"))?;
    check_stop(&m.goal, &format!("{name}: goal"))?;
    for (i, w) in m.waypoints.iter().enumerate() {
        check_stop(w, &format!("{name}: waypoint {}", i + 1))?;
    }
    Ok(m)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TomlZone {
    #[serde(default)]
    name: Option<String>,
    polygon: Vec<[f64; 2]>,
    #[serde(default)]
    floor_m: Option<f64>,
    #[serde(default)]
    ceiling_m: Option<f64>,
    #[serde(default)]
    reference: Option<String>,
    #[serde(default)]
    floor_reference: Option<String>,
    #[serde(default)]
    ceiling_reference: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TomlMission {
    start: Stop,
    #[serde(default)]
    waypoint: Vec<Stop>,
    goal: Stop,
    #[serde(default)]
    aircraft: Option<toml::Table>,
    #[serde(default)]
    constraints: Constraints,
    #[serde(default)]
    no_fly: Vec<TomlZone>,
}

fn parse_toml(text: &str, name: &str) -> Result<MissionFile, AirspaceError> {
    let m: TomlMission = toml::from_str(text).map_err(|e| err(format!("{name}: {e}")))?;
    let aircraft = match m.aircraft {
        None => None,
        Some(t) => {
            let text = toml::to_string(&t).map_err(|e| err(format!("{name}: aircraft: {e}")))?;
            Some(Aircraft::from_toml(&text).map_err(|e| err(format!("{name}: aircraft: {e}")))?)
        }
    };
    if m.no_fly.len() > airspace::MAX_ZONES {
        return Err(err(format!(
            "{name}: {} no-fly zones (at most {})",
            m.no_fly.len(),
            airspace::MAX_ZONES
        )));
    }
    // Each zone goes through the GeoJSON reader, so both formats share one set of rules.
    let mut features = Vec::with_capacity(m.no_fly.len());
    for (i, z) in m.no_fly.into_iter().enumerate() {
        let ring: Vec<Value> = z
            .polygon
            .iter()
            .map(|&[lat, lon]| Value::from(vec![lon, lat]))
            .collect();
        let mut props = serde_json::Map::new();
        props.insert(
            "name".into(),
            Value::from(z.name.unwrap_or_else(|| format!("{name} no_fly {}", i + 1))),
        );
        for (k, v) in [("floor_m", z.floor_m), ("ceiling_m", z.ceiling_m)] {
            if let Some(v) = v {
                props.insert(k.into(), Value::from(v));
            }
        }
        for (k, v) in [
            ("reference", z.reference),
            ("floor_reference", z.floor_reference),
            ("ceiling_reference", z.ceiling_reference),
        ] {
            if let Some(v) = v {
                props.insert(k.into(), Value::from(v));
            }
        }
        features.push(serde_json::json!({
            "type": "Feature",
            "properties": props,
            "geometry": {"type": "Polygon", "coordinates": [ring]},
        }));
    }
    let no_fly = airspace::zones_from_value(
        &serde_json::json!({"type": "FeatureCollection", "features": features}),
        name,
    )?;
    Ok(MissionFile {
        start: m.start,
        waypoints: m.waypoint,
        goal: m.goal,
        aircraft,
        constraints: m.constraints,
        no_fly,
    })
}

fn parse_geojson(text: &str, name: &str) -> Result<MissionFile, AirspaceError> {
    let v: Value =
        serde_json::from_str(text).map_err(|e| err(format!("{name}: not GeoJSON: {e}")))?;
    if v.get("type").and_then(Value::as_str) != Some("FeatureCollection") {
        return Err(err(format!(
            "{name}: a GeoJSON mission is a FeatureCollection"
        )));
    }
    let feats = v
        .get("features")
        .and_then(Value::as_array)
        .ok_or_else(|| err(format!("{name}: a FeatureCollection needs \"features\"")))?;
    if feats.len() > airspace::MAX_ZONES + super::legs::MAX_VIA + 2 {
        return Err(err(format!("{name}: {} features is too many", feats.len())));
    }
    let mut start = None;
    let mut goal = None;
    let mut waypoints: Vec<(Option<f64>, Stop)> = Vec::new();
    let mut zones = Vec::new();
    for (i, f) in feats.iter().enumerate() {
        let what = format!("{name}: feature {}", i + 1);
        let geom = f
            .get("geometry")
            .filter(|g| !g.is_null())
            .ok_or_else(|| err(format!("{what}: no geometry")))?;
        match geom.get("type").and_then(Value::as_str) {
            Some("Point") => {
                let props = f.get("properties").filter(|p| p.is_object());
                let prop = |k: &str| props.and_then(|p| p.get(k)).filter(|v| !v.is_null());
                let num = |k: &str| -> Result<Option<f64>, AirspaceError> {
                    match prop(k) {
                        None => Ok(None),
                        Some(v) => v
                            .as_f64()
                            .map(Some)
                            .ok_or_else(|| err(format!("{what}: {k} must be a number, got {v}"))),
                    }
                };
                let c = geom
                    .get("coordinates")
                    .and_then(Value::as_array)
                    .filter(|c| c.len() >= 2)
                    .ok_or_else(|| err(format!("{what}: a Point needs [lon, lat]")))?;
                let (Some(lon), Some(lat)) = (c[0].as_f64(), c[1].as_f64()) else {
                    return Err(err(format!("{what}: a Point needs numeric [lon, lat]")));
                };
                let stop = Stop {
                    lat,
                    lon,
                    alt_m: num("alt_m")?.or(c.get(2).and_then(Value::as_f64)),
                    heading_deg: num("heading_deg")?,
                };
                match prop("role").and_then(Value::as_str) {
                    Some("start") if start.is_none() => start = Some(stop),
                    Some("goal") if goal.is_none() => goal = Some(stop),
                    Some("start" | "goal") => {
                        return Err(err(format!("{what}: a second {}", prop("role").unwrap())));
                    }
                    Some("waypoint" | "via") => waypoints.push((num("order")?, stop)),
                    other => {
                        return Err(err(format!(
                            "{what}: a Point needs a role \"start\", \"waypoint\" or \"goal\", got {}",
                            other.unwrap_or("none")
                        )));
                    }
                }
            }
            Some("Polygon" | "MultiPolygon") => zones.push(f.clone()),
            Some(t) => {
                return Err(err(format!(
                    "{what}: geometry {t} is neither a mission point nor a no-fly polygon"
                )));
            }
            None => return Err(err(format!("{what}: geometry without \"type\""))),
        }
    }
    if waypoints.iter().all(|(o, _)| o.is_some()) {
        waypoints.sort_by(|a, b| a.0.unwrap_or(0.0).total_cmp(&b.0.unwrap_or(0.0)));
    }
    let aircraft = match v.get("aircraft") {
        None | Some(Value::Null) => None,
        Some(a) => {
            let a: Aircraft = serde_json::from_value(a.clone())
                .map_err(|e| err(format!("{name}: aircraft: {e}")))?;
            a.validate()
                .map_err(|e| err(format!("{name}: aircraft: {e}")))?;
            Some(a)
        }
    };
    let constraints = match v.get("constraints") {
        None | Some(Value::Null) => Constraints::default(),
        Some(c) => serde_json::from_value(c.clone())
            .map_err(|e| err(format!("{name}: constraints: {e}")))?,
    };
    let no_fly = airspace::zones_from_value(
        &serde_json::json!({"type": "FeatureCollection", "features": zones}),
        name,
    )?;
    Ok(MissionFile {
        start: start.ok_or_else(|| err(format!("{name}: no Point with role \"start\"")))?,
        waypoints: waypoints.into_iter().map(|(_, s)| s).collect(),
        goal: goal.ok_or_else(|| err(format!("{name}: no Point with role \"goal\"")))?,
        aircraft,
        constraints,
        no_fly,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_and_geojson_missions_agree() {
        let t = r#"
[start]
lat = 34.30047
lon = -118.27088
heading_deg = 90.0

[[waypoint]]
lat = 34.29
lon = -118.2
alt_m = 900.0

[[waypoint]]
lat = 34.295
lon = -118.18

[goal]
lat = 34.30745
lon = -118.10863

[aircraft]
airspeed_mps = 25.0

[constraints]
max_altitude_msl_m = 2500.0

[[no_fly]]
name = "range"
polygon = [[34.29, -118.24], [34.29, -118.23], [34.30, -118.23]]
floor_m = 100.0
reference = "AGL"
"#;
        let a = parse(t, "m.toml").unwrap();
        let g = r#"{"type":"FeatureCollection",
          "aircraft": {"airspeed_mps": 25.0},
          "constraints": {"max_altitude_msl_m": 2500.0},
          "features":[
            {"type":"Feature","properties":{"role":"goal"},"geometry":{"type":"Point","coordinates":[-118.10863,34.30745]}},
            {"type":"Feature","properties":{"role":"waypoint","order":2},"geometry":{"type":"Point","coordinates":[-118.18,34.295]}},
            {"type":"Feature","properties":{"role":"start","heading_deg":90.0},"geometry":{"type":"Point","coordinates":[-118.27088,34.30047]}},
            {"type":"Feature","properties":{"role":"waypoint","order":1,"alt_m":900.0},"geometry":{"type":"Point","coordinates":[-118.2,34.29]}},
            {"type":"Feature","properties":{"name":"range","floor_m":100.0,"reference":"AGL"},
             "geometry":{"type":"Polygon","coordinates":[[[-118.24,34.29],[-118.23,34.29],[-118.23,34.30],[-118.24,34.29]]]}}]}"#;
        let b = parse(g, "m.geojson").unwrap();
        assert_eq!(a, b);
        assert_eq!(a.waypoints.len(), 2);
        assert_eq!(a.waypoints[0].alt_m, Some(900.0));
        assert_eq!(a.start.heading_deg, Some(90.0));
        assert_eq!(a.no_fly[0].name, "range");
        assert_eq!(
            a.no_fly[0].floor.unwrap().reference,
            airspace::Reference::Agl
        );
        let ac = a.aircraft_or(Aircraft::default()).unwrap();
        assert_eq!(ac.airspeed_mps, 25.0);
        assert_eq!(ac.max_msl_m, Some(2500.0));
    }

    #[test]
    fn bad_missions_are_named() {
        for (text, name, what) in [
            ("[start]\nlat = 1\nlon = 2\n", "m.toml", "goal"),
            (
                "[start]\nlat = 100\nlon = 2\n[goal]\nlat = 1\nlon = 2\n",
                "m.toml",
                "out of range",
            ),
            (
                "[start]\nlat = 1\nlon = 2\nwingspan = 3\n[goal]\nlat = 1\nlon = 2\n",
                "m.toml",
                "wingspan",
            ),
            (
                "[start]\nlat = 1\nlon = 2\n[goal]\nlat = 1\nlon = 2\n[aircraft]\nmax_climb_deg = -1\n",
                "m.toml",
                "max_climb_deg",
            ),
            (
                r#"{"type":"FeatureCollection","features":[]}"#,
                "m.geojson",
                "start",
            ),
            (
                r#"{"type":"FeatureCollection","features":[{"type":"Feature","properties":{},"geometry":{"type":"Point","coordinates":[1,2]}}]}"#,
                "m.geojson",
                "role",
            ),
            ("x", "m.kml", ".toml"),
        ] {
            let e = parse(text, name).unwrap_err().to_string();
            assert!(e.contains(what), "{text}: {e}");
        }
    }
}
