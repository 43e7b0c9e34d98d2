//! QGroundControl mission writer (`.plan`, JSON), after QGC's documented plan file format
//! (docs.qgroundcontrol.com, "Plan File Format"):
//!
//! - top level: `fileType` "Plan", `version` 1, `groundStation`, `mission`, `geoFence`,
//!   `rallyPoints` (empty fence and rally lists, version 2);
//! - `mission`: `version` 2, `firmwareType` (MAV_AUTOPILOT, 12 = PX4), `vehicleType`
//!   (MAV_TYPE, 1 = fixed wing), `cruiseSpeed`, `hoverSpeed`, `globalPlanAltitudeMode`,
//!   `plannedHomePosition` `[lat, lon, alt]` (the start on the ground, AMSL), `items`;
//! - `items`: `SimpleItem`s, a `MAV_CMD_NAV_TAKEOFF` (22) at the start climbing to the first
//!   waypoint's altitude, then one `MAV_CMD_NAV_WAYPOINT` (16) per remaining planner waypoint,
//!   each with `frame` 0 (`MAV_FRAME_GLOBAL`: altitudes above mean sea level), `AltitudeMode` 2
//!   (QGC's "absolute"), `Altitude` = `params[6]` = the AMSL altitude, `AMSLAltAboveTerrain`
//!   null (QGC only uses it for its "calculated above terrain" mode), `autoContinue` true and
//!   `doJumpId` counting from 1. `params` are `[hold s, acceptance radius m, pass radius m, yaw
//!   deg, lat, lon, alt]`; yaw is null (NaN in MAVLink: keep the current heading) and a zero
//!   acceptance radius leaves the autopilot's default.
//!
//! Altitudes are the DEM's vertical datum (SRTM: EGM96 geoid heights), which is what autopilots
//! treat as AMSL.

use std::io::{self, Write};

use serde_json::{Value, json};

use super::GeoRoute;

/// `MAV_CMD_NAV_WAYPOINT`.
pub const MAV_CMD_NAV_WAYPOINT: u32 = 16;
/// `MAV_CMD_NAV_TAKEOFF`.
pub const MAV_CMD_NAV_TAKEOFF: u32 = 22;
/// `MAV_FRAME_GLOBAL` (altitude above mean sea level).
pub const MAV_FRAME_GLOBAL: u32 = 0;
/// QGC's `AltitudeMode` for absolute (AMSL) altitudes.
pub const QGC_ALTITUDE_MODE_ABSOLUTE: u32 = 2;
/// `MAV_AUTOPILOT_PX4`.
pub const FIRMWARE_PX4: u32 = 12;
/// `MAV_TYPE_FIXED_WING`.
pub const VEHICLE_FIXED_WING: u32 = 1;
/// Minimum takeoff pitch (degrees), `params[0]` of the takeoff item.
pub const TAKEOFF_PITCH_DEG: f64 = 15.0;

fn item(jump_id: usize, command: u32, params: [Value; 7], alt: f64) -> Value {
    json!({
        "AMSLAltAboveTerrain": null,
        "Altitude": alt,
        "AltitudeMode": QGC_ALTITUDE_MODE_ABSOLUTE,
        "autoContinue": true,
        "command": command,
        "doJumpId": jump_id,
        "frame": MAV_FRAME_GLOBAL,
        "params": params,
        "type": "SimpleItem",
    })
}

/// The plan as a JSON value.
pub fn to_value(route: &GeoRoute) -> Value {
    let mut items = Vec::with_capacity(route.waypoints.len() + 1);
    let home = route.start().map(|s| (s.lat_deg, s.lon_deg, s.terrain_m));
    if let Some(first) = route.waypoints.first() {
        let alt = round(first.alt_msl_m, 2);
        items.push(item(
            1,
            MAV_CMD_NAV_TAKEOFF,
            [
                json!(TAKEOFF_PITCH_DEG),
                json!(0),
                json!(0),
                Value::Null,
                json!(first.lat_deg),
                json!(first.lon_deg),
                json!(alt),
            ],
            alt,
        ));
    }
    for w in route.waypoints.iter().skip(1) {
        let alt = round(w.alt_msl_m, 2);
        items.push(item(
            items.len() + 1,
            MAV_CMD_NAV_WAYPOINT,
            [
                json!(0),
                json!(0),
                json!(0),
                Value::Null,
                json!(w.lat_deg),
                json!(w.lon_deg),
                json!(alt),
            ],
            alt,
        ));
    }
    let (hlat, hlon, halt) = home.unwrap_or((0.0, 0.0, 0.0));
    let halt = if halt.is_finite() {
        round(halt, 2)
    } else {
        0.0
    };
    json!({
        "fileType": "Plan",
        "geoFence": { "circles": [], "polygons": [], "version": 2 },
        "groundStation": "thalweg",
        "mission": {
            "cruiseSpeed": route.cruise_speed_mps,
            "firmwareType": FIRMWARE_PX4,
            "globalPlanAltitudeMode": QGC_ALTITUDE_MODE_ABSOLUTE,
            "hoverSpeed": 5,
            "items": items,
            "plannedHomePosition": [hlat, hlon, halt],
            "vehicleType": VEHICLE_FIXED_WING,
            "version": 2,
        },
        "rallyPoints": { "points": [], "version": 2 },
        "version": 1,
        // Not part of QGroundControl's schema (it ignores unknown keys): what the mission is.
        "thalweg": {
            "planner": route.planner,
            "verdict": route.verdict(),
            "flyable": route.metrics.flyability.flyable,
            "aircraft": route.aircraft_text(),
            "altitude_reference": super::georoute::ALTITUDE_REFERENCE,
            "vertical_datum": route.vertical_datum,
        },
    })
}

fn round(v: f64, decimals: i32) -> f64 {
    let k = 10f64.powi(decimals);
    (v * k).round() / k
}

/// Writes `route` as a QGroundControl `.plan` file (pretty-printed JSON).
pub fn write<W: Write + ?Sized>(w: &mut W, route: &GeoRoute) -> io::Result<()> {
    let text = serde_json::to_string_pretty(&to_value(route)).map_err(io::Error::other)?;
    w.write_all(text.as_bytes())?;
    writeln!(w)
}

/// The plan as a string.
pub fn to_string(route: &GeoRoute) -> String {
    let mut buf = Vec::new();
    write(&mut buf, route).expect("writing to memory cannot fail");
    String::from_utf8(buf).expect("the writer emits UTF-8")
}
