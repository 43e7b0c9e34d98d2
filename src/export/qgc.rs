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
//! A mission file's holds and per-leg airspeeds ([`super::georoute::WaypointAction`]): a
//! waypoint with a hold is a `MAV_CMD_NAV_LOITER_TIME` (19) item instead, `params` `[time s,
//! 1 (heading required: leave once heading toward the next waypoint), radius m (positive:
//! clockwise), 1 (the track to the next waypoint starts at the exit point), lat, lon, alt]`;
//! where a leg's airspeed differs from the previous one's (the first leg's from the aircraft's,
//! which stays the `cruiseSpeed`), a `MAV_CMD_DO_CHANGE_SPEED` (178) item follows the item of
//! the waypoint that begins the leg (after the takeoff for the first leg): frame 2
//! (`MAV_FRAME_MISSION`), `params` `[0 (airspeed), speed m/s, -1 (throttle unchanged), 0, 0, 0,
//! 0]`. PX4 runs a DO item when the mission reaches it, i.e. once the waypoint before it is
//! reached (and its loiter done), so the speed applies from that waypoint on.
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
/// `MAV_CMD_NAV_LOITER_TIME`: loiter around a waypoint for a time.
pub const MAV_CMD_NAV_LOITER_TIME: u32 = 19;
/// `MAV_CMD_DO_CHANGE_SPEED`.
pub const MAV_CMD_DO_CHANGE_SPEED: u32 = 178;
/// `MAV_FRAME_MISSION`: the frame of commands that are not positions.
pub const MAV_FRAME_MISSION: u32 = 2;
/// `SPEED_TYPE_AIRSPEED`, `param1` of `MAV_CMD_DO_CHANGE_SPEED`.
pub const SPEED_TYPE_AIRSPEED: u32 = 0;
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
    let change_speed = |items: &mut Vec<Value>, i: usize| {
        if let Some(v) = route.action_at(i).and_then(|a| a.airspeed_mps) {
            items.push(json!({
                "autoContinue": true,
                "command": MAV_CMD_DO_CHANGE_SPEED,
                "doJumpId": items.len() + 1,
                "frame": MAV_FRAME_MISSION,
                "params": [SPEED_TYPE_AIRSPEED, round(v, 3), -1, 0, 0, 0, 0],
                "type": "SimpleItem",
            }));
        }
    };
    if !route.waypoints.is_empty() {
        change_speed(&mut items, 0);
    }
    for (i, w) in route.waypoints.iter().enumerate().skip(1) {
        let alt = round(w.alt_msl_m, 2);
        let (command, head) = match route.action_at(i).and_then(|a| a.hold) {
            Some(h) => (
                MAV_CMD_NAV_LOITER_TIME,
                [
                    json!(round(h.time_s, 3)),
                    json!(1),
                    json!(round(h.radius_m, 2)),
                    json!(1),
                ],
            ),
            None => (
                MAV_CMD_NAV_WAYPOINT,
                [json!(0), json!(0), json!(0), Value::Null],
            ),
        };
        let [p1, p2, p3, p4] = head;
        items.push(item(
            items.len() + 1,
            command,
            [
                p1,
                p2,
                p3,
                p4,
                json!(w.lat_deg),
                json!(w.lon_deg),
                json!(alt),
            ],
            alt,
        ));
        change_speed(&mut items, i);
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
