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
//! # airspeed_mps = 30  optional: the airspeed of the first leg (default the aircraft's)
//!
//! [[waypoint]]          # repeat, flown in order
//! lat = 34.29486
//! lon = -118.18616
//! # airspeed_mps = 22   optional: the airspeed of the leg that begins here
//! # hold_s = 120        optional: loiter here this long (s) before going on
//! # hold_radius_m = 150 optional: the loiter radius (default the aircraft's turning radius)
//!
//! [goal]
//! lat = 34.30745
//! lon = -118.10863
//! # hold_s, hold_radius_m as at a waypoint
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
//! `order` property when all have one) and optional `alt_m`, `heading_deg`, `airspeed_mps`,
//! `hold_s`, `hold_radius_m` (the same rules as in TOML: [`check_stop`]); whose Polygon and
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
    /// Airspeed (m/s) of the leg that begins here (until the next stop); `None` = the
    /// aircraft's. Not allowed at the goal (no leg begins there).
    #[serde(default)]
    pub airspeed_mps: Option<f64>,
    /// Hold (loiter) time (s) at this waypoint or the goal before going on; `None` = no hold.
    /// Not allowed at the start.
    #[serde(default)]
    pub hold_s: Option<f64>,
    /// Loiter radius (m) of the hold; `None` = the aircraft's minimum turning radius (at the
    /// arriving leg's airspeed). Only with `hold_s`; never below that radius (checked when the
    /// aircraft is known, [`crate::metrics::hold`]).
    #[serde(default)]
    pub hold_radius_m: Option<f64>,
}

/// The slowest airspeed (m/s) a stop may give.
pub const MIN_AIRSPEED_MPS: f64 = 1.0;
/// The fastest airspeed (m/s) a stop may give.
pub const MAX_AIRSPEED_MPS: f64 = 400.0;
/// The longest hold (s): one day.
pub const MAX_HOLD_S: f64 = 86_400.0;
/// The largest loiter radius (m) of a hold.
pub const MAX_HOLD_RADIUS_M: f64 = 5_000.0;

/// What a stop is, for the rules on its fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopRole {
    /// The start: may set the first leg's airspeed, no hold.
    Start,
    /// A waypoint: airspeed of the next leg and a hold.
    Waypoint,
    /// The goal: a hold, no airspeed.
    Goal,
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

/// Checks a stop's fields (both formats): coordinates in range, numbers finite, airspeed within
/// [`MIN_AIRSPEED_MPS`]..=[`MAX_AIRSPEED_MPS`], hold 0..=[`MAX_HOLD_S`], radius in
/// (0, [`MAX_HOLD_RADIUS_M`]] and only with a hold, no hold at the start, no airspeed at the
/// goal. `what` names the stop in the message.
pub fn check_stop(s: &Stop, role: StopRole, what: &str) -> Result<(), AirspaceError> {
    let lat_ok = s.lat.is_finite() && (-90.0..=90.0).contains(&s.lat);
    let lon_ok = s.lon.is_finite() && (-180.0..=180.0).contains(&s.lon);
    if !(lat_ok && lon_ok) {
        return Err(err(format!(
            "{what}: latitude {} / longitude {} out of range",
            s.lat, s.lon
        )));
    }
    for (v, name) in [
        (s.alt_m, "alt_m"),
        (s.heading_deg, "heading_deg"),
        (s.airspeed_mps, "airspeed_mps"),
        (s.hold_s, "hold_s"),
        (s.hold_radius_m, "hold_radius_m"),
    ] {
        if v.is_some_and(|v| !v.is_finite()) {
            return Err(err(format!("{what}: {name} must be a finite number")));
        }
    }
    if let Some(v) = s.airspeed_mps {
        if role == StopRole::Goal {
            return Err(err(format!(
                "{what}: airspeed_mps is not allowed at the goal (it sets the airspeed of the leg \
                 that begins at a stop, and none begins at the goal)"
            )));
        }
        if !(MIN_AIRSPEED_MPS..=MAX_AIRSPEED_MPS).contains(&v) {
            return Err(err(format!(
                "{what}: airspeed_mps {v} is out of range ({MIN_AIRSPEED_MPS} to \
                 {MAX_AIRSPEED_MPS} m/s)"
            )));
        }
    }
    if role == StopRole::Start && (s.hold_s.is_some() || s.hold_radius_m.is_some()) {
        return Err(err(format!(
            "{what}: hold_s / hold_radius_m are not allowed at the start (a hold is flown at a \
             waypoint or the goal)"
        )));
    }
    if let Some(h) = s.hold_s {
        if !(0.0..=MAX_HOLD_S).contains(&h) {
            return Err(err(format!(
                "{what}: hold_s {h} is out of range (0 to {MAX_HOLD_S} s)"
            )));
        }
    }
    if let Some(r) = s.hold_radius_m {
        if s.hold_s.is_none() {
            return Err(err(format!(
                "{what}: hold_radius_m {r} without hold_s (give the hold's time)"
            )));
        }
        if !(r > 0.0 && r <= MAX_HOLD_RADIUS_M) {
            return Err(err(format!(
                "{what}: hold_radius_m {r} is out of range (more than 0, at most \
                 {MAX_HOLD_RADIUS_M} m)"
            )));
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
    check_stop(&m.start, StopRole::Start, &format!("{name}: start"))?;
    check_stop(&m.goal, StopRole::Goal, &format!("{name}: goal"))?;
    for (i, w) in m.waypoints.iter().enumerate() {
        check_stop(
            w,
            StopRole::Waypoint,
            &format!("{name}: waypoint {}", i + 1),
        )?;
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
                    airspeed_mps: num("airspeed_mps")?,
                    hold_s: num("hold_s")?,
                    hold_radius_m: num("hold_radius_m")?,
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
airspeed_mps = 30.0

[[waypoint]]
lat = 34.29
lon = -118.2
alt_m = 900.0
airspeed_mps = 20.0
hold_s = 60.0
hold_radius_m = 150.0

[[waypoint]]
lat = 34.295
lon = -118.18

[goal]
lat = 34.30745
lon = -118.10863
hold_s = 0.0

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
            {"type":"Feature","properties":{"role":"goal","hold_s":0.0},"geometry":{"type":"Point","coordinates":[-118.10863,34.30745]}},
            {"type":"Feature","properties":{"role":"waypoint","order":2},"geometry":{"type":"Point","coordinates":[-118.18,34.295]}},
            {"type":"Feature","properties":{"role":"start","heading_deg":90.0,"airspeed_mps":30},"geometry":{"type":"Point","coordinates":[-118.27088,34.30047]}},
            {"type":"Feature","properties":{"role":"waypoint","order":1,"alt_m":900.0,"airspeed_mps":20,"hold_s":60,"hold_radius_m":150},"geometry":{"type":"Point","coordinates":[-118.2,34.29]}},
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
        assert_eq!(a.start.airspeed_mps, Some(30.0));
        assert_eq!(a.waypoints[0].airspeed_mps, Some(20.0));
        assert_eq!(a.waypoints[0].hold_s, Some(60.0));
        assert_eq!(a.waypoints[0].hold_radius_m, Some(150.0));
        assert_eq!(a.waypoints[1].hold_s, None);
        assert_eq!(a.goal.hold_s, Some(0.0));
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
            (
                "[start]\nlat = 1\nlon = 2\nhold_s = 10\n[goal]\nlat = 1\nlon = 2\n",
                "m.toml",
                "start: hold_s",
            ),
            (
                "[start]\nlat = 1\nlon = 2\n[goal]\nlat = 1\nlon = 2\nairspeed_mps = 20\n",
                "m.toml",
                "goal: airspeed_mps is not allowed",
            ),
            (
                "[start]\nlat = 1\nlon = 2\n[[waypoint]]\nlat = 1\nlon = 2\n[[waypoint]]\nlat = 1\nlon = 2\nairspeed_mps = 0\n[goal]\nlat = 1\nlon = 2\n",
                "m.toml",
                "waypoint 2: airspeed_mps 0 is out of range",
            ),
            (
                "[start]\nlat = 1\nlon = 2\n[[waypoint]]\nlat = 1\nlon = 2\nhold_s = -1\n[goal]\nlat = 1\nlon = 2\n",
                "m.toml",
                "waypoint 1: hold_s -1 is out of range",
            ),
            (
                "[start]\nlat = 1\nlon = 2\n[goal]\nlat = 1\nlon = 2\nhold_s = 90000\n",
                "m.toml",
                "goal: hold_s 90000 is out of range",
            ),
            (
                "[start]\nlat = 1\nlon = 2\n[goal]\nlat = 1\nlon = 2\nhold_radius_m = 100\n",
                "m.toml",
                "goal: hold_radius_m 100 without hold_s",
            ),
            (
                "[start]\nlat = 1\nlon = 2\n[goal]\nlat = 1\nlon = 2\nhold_s = 5\nhold_radius_m = 1e9\n",
                "m.toml",
                "hold_radius_m 1000000000 is out of range",
            ),
            (
                r#"{"type":"FeatureCollection","features":[
                  {"type":"Feature","properties":{"role":"start","airspeed_mps":1000},"geometry":{"type":"Point","coordinates":[2,1]}},
                  {"type":"Feature","properties":{"role":"goal"},"geometry":{"type":"Point","coordinates":[2,1]}}]}"#,
                "m.geojson",
                "start: airspeed_mps 1000 is out of range",
            ),
            (
                r#"{"type":"FeatureCollection","features":[
                  {"type":"Feature","properties":{"role":"start"},"geometry":{"type":"Point","coordinates":[2,1]}},
                  {"type":"Feature","properties":{"role":"waypoint","hold_s":"long"},"geometry":{"type":"Point","coordinates":[2,1]}},
                  {"type":"Feature","properties":{"role":"goal"},"geometry":{"type":"Point","coordinates":[2,1]}}]}"#,
                "m.geojson",
                "hold_s must be a number",
            ),
            (
                r#"{"type":"FeatureCollection","features":[
                  {"type":"Feature","properties":{"role":"start"},"geometry":{"type":"Point","coordinates":[2,1]}},
                  {"type":"Feature","properties":{"role":"goal","airspeed_mps":20},"geometry":{"type":"Point","coordinates":[2,1]}}]}"#,
                "m.geojson",
                "goal: airspeed_mps is not allowed",
            ),
        ] {
            let e = parse(text, name).unwrap_err().to_string();
            assert!(e.contains(what), "{text}: {e}");
        }
    }
}
