//! GeoJSON route writer (RFC 7946): a FeatureCollection with the route as a `LineString` of
//! `[lon, lat, alt_msl]` samples carrying the metrics as properties, plus one `Point` feature
//! per waypoint. Opens directly in QGIS.
//!
//! Coordinates are WGS 84 degrees, altitudes metres MSL, rounded to 1e-7 degrees (~1 cm) and
//! 0.1 m. Non-finite metrics (e.g. the turn radius of a straight route) are written as `null`.
//!
//! **Departure from RFC 7946**: the third coordinate is the height above mean sea level in the
//! source DEM's vertical datum (e.g. EGM96 for SRTM), not the height above the WGS 84
//! ellipsoid that RFC 7946 §4 describes (they differ by the geoid undulation, −106..+85 m).
//! The route's properties say so (`altitude_reference`, `vertical_datum`), and carry the
//! checker's verdict, the planner and the aircraft. A route planned against threats also
//! carries its `exposure` metrics and `seen_by`: per coordinate, how many threats see it.

use std::io::Write;

use serde_json::{Value, json};

use super::GeoRoute;

fn round(v: f64, scale: f64) -> f64 {
    (v * scale).round() / scale
}

fn finite(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

/// The route and its waypoints as a GeoJSON FeatureCollection.
pub fn to_value(route: &GeoRoute) -> Value {
    let coords: Vec<Value> = route
        .samples
        .iter()
        .map(|s| {
            json!([
                round(s.lon_deg, 1e7),
                round(s.lat_deg, 1e7),
                round(s.alt_msl_m, 10.0)
            ])
        })
        .collect();
    let m = &route.metrics;
    let f = &m.flyability;
    let mut features = vec![json!({
        "type": "Feature",
        "geometry": { "type": "LineString", "coordinates": coords },
        "properties": {
            "kind": "route",
            "planner": route.planner,
            "verdict": route.verdict(),
            "altitude_reference": super::georoute::ALTITUDE_REFERENCE,
            "vertical_datum": route.vertical_datum,
            "heading_reference": super::georoute::HEADING_REFERENCE,
            "aircraft": {
                "airspeed_mps": m.aircraft.airspeed_mps,
                "max_bank_deg": m.aircraft.max_bank_deg,
                "turn_radius_m": m.aircraft.turn_radius_m(),
                "max_climb_deg": m.aircraft.max_climb_deg,
                "max_dive_deg": m.aircraft.max_dive_deg,
                "max_altitude_step_m": m.aircraft.max_altitude_step_m,
                "safety_margin_m": m.aircraft.safety_margin_m,
                "max_agl_m": m.aircraft.max_agl_m,
                "max_pullup_g": m.aircraft.max_pullup_g,
                "max_pushover_g": m.aircraft.max_pushover_g,
            },
            "workspace": route.workspace,
            "avg_elevation_m": finite(m.avg_elevation_m),
            "mean_terrain_m": finite(m.mean_terrain_m),
            "mean_agl_m": finite(m.mean_agl_m),
            "length_m": finite(m.length_m),
            "valley_deviation_m": finite(m.valley_deviation_m),
            "plan_time_s": finite(m.plan_time_s),
            "preprocess_time_s": finite(m.preprocess_time_s),
            "expanded_nodes": m.expanded_nodes,
            "generated_nodes": route.stats.generated,
            "cost": finite(route.stats.cost),
            "bound": finite(route.stats.bound),
            "lattice_bound": finite(route.stats.lattice_bound),
            "suboptimality_max": route.stats.suboptimality().map_or(Value::Null, finite),
            "search_iterations": route.stats.iterations,
            "flyable": f.flyable,
            "worst_violation": f.worst_violation,
            "min_clearance_m": finite(f.min_clearance_m),
            "min_source_clearance_m": finite(f.min_source_clearance_m),
            "min_turn_radius_m": finite(f.min_turn_radius_m),
            "max_climb_deg": finite(f.max_climb_deg),
            "max_dive_deg": finite(f.max_dive_deg),
            "max_altitude_step_m": finite(f.max_altitude_step_m),
            "max_pullup_g": finite(f.max_pullup_g),
            "max_pushover_g": finite(f.max_pushover_g),
            "samples": route.samples.len(),
            "waypoints": route.waypoints.len(),
            "exposure": route.exposure.as_ref().map_or(Value::Null, |e| {
                let one = |t: &crate::visibility::ThreatExposure| json!({
                    "threat": t.name,
                    "exposed_length_m": finite(t.exposed_length_m),
                    "exposed_fraction": finite(t.exposed_fraction),
                    "longest_exposure_m": finite(t.longest_exposure_m),
                    "longest_exposure_s": finite(t.longest_exposure_s),
                });
                json!({ "total": one(&e.total), "per_threat": e.per_threat.iter().map(one).collect::<Vec<_>>() })
            }),
        }
    })];
    {
        let props = &mut features[0]["properties"];
        props["flight_time_s"] = finite(m.flight_time_s);
        props["departure"] = json!(crate::mission::timing::format_utc(route.departure_unix_s));
        // The reduced mission's guarantee (the waypoint features are its waypoints), the legs
        // of a multi-leg mission and the holds and speed changes at its waypoints.
        props["mission"] = route.mission.as_ref().map_or(Value::Null, |r| {
            serde_json::to_value(r).unwrap_or(Value::Null)
        });
        if let Some(e) = &route.mission_error {
            props["mission_error"] = json!(e);
        }
        if !route.legs.is_empty() {
            props["legs"] = serde_json::to_value(&route.legs).unwrap_or(Value::Null);
        }
        if !route.actions.is_empty() {
            props["actions"] = serde_json::to_value(&route.actions).unwrap_or(Value::Null);
        }
    }
    // Routes planned against threats: how many threats see each coordinate of the line.
    if route.exposure.is_some() && route.seen_by.len() == route.samples.len() {
        features[0]["properties"]["seen_by"] = json!(route.seen_by);
    }
    for (i, w) in route.waypoints.iter().enumerate() {
        features.push(json!({
            "type": "Feature",
            "geometry": {
                "type": "Point",
                "coordinates": [round(w.lon_deg, 1e7), round(w.lat_deg, 1e7), round(w.alt_msl_m, 10.0)]
            },
            "properties": { "kind": "waypoint", "index": i, "alt_msl_m": round(w.alt_msl_m, 10.0) }
        }));
    }
    json!({ "type": "FeatureCollection", "features": features })
}

/// Writes [`to_value`] pretty-printed.
pub fn write(out: &mut dyn Write, route: &GeoRoute) -> std::io::Result<()> {
    serde_json::to_writer_pretty(&mut *out, &to_value(route)).map_err(std::io::Error::other)?;
    out.write_all(b"\n")
}
