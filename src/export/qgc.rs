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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::georoute::{HoldItem, WaypointAction};
    use crate::export::waypoints::{self, AltitudeFrame};
    use crate::plan::{Aircraft, Route, RouteSample, SearchStats};
    use crate::terrain::Terrain;
    use crate::valley::ValleyMap;

    /// A straight level route with four waypoints, a hold at the second and speed changes at the
    /// start and the second.
    fn geo() -> GeoRoute {
        let t = Terrain::from_fn(100, 20, 10.0, "flat", |_, _| 100.0).unwrap();
        let v = ValleyMap::from_mask(
            &t,
            crate::grid::Grid::from_fn(100, 20, |_, r| r == 10),
            crate::grid::Grid::new(100, 20, 0.0),
            "t",
        );
        let xs: Vec<f64> = (0..=90).map(|i| 50.0 + 10.0 * i as f64).collect();
        let route = Route {
            planner: "t".into(),
            samples: xs
                .iter()
                .map(|&x| RouteSample {
                    x,
                    y: 100.0,
                    z: 200.0,
                    heading: std::f64::consts::FRAC_PI_2,
                    pitch: 0.0,
                    terrain: 100.0,
                    agl: 100.0,
                    s: x - 50.0,
                })
                .collect(),
            waypoints: [50.0, 350.0, 650.0, 950.0]
                .iter()
                .map(|&x| [x, 100.0, 200.0])
                .collect(),
            stats: SearchStats::default(),
        };
        let m = crate::metrics::evaluate(&route, &t, &v, &Aircraft::default());
        let mut g = GeoRoute::new(&route, &t, &v, &m).unwrap();
        g.actions = vec![
            WaypointAction {
                waypoint: 0,
                airspeed_mps: Some(22.0),
                hold: None,
            },
            WaypointAction {
                waypoint: 1,
                airspeed_mps: Some(28.0),
                hold: Some(HoldItem {
                    time_s: 90.0,
                    radius_m: 130.0,
                }),
            },
        ];
        g
    }

    #[test]
    fn holds_and_speed_changes_become_loiter_and_change_speed_items() {
        let g = geo();
        let v = to_value(&g);
        let items = v["mission"]["items"].as_array().unwrap();
        let cmds: Vec<u64> = items
            .iter()
            .map(|i| i["command"].as_u64().unwrap())
            .collect();
        assert_eq!(cmds, vec![22, 178, 19, 178, 16, 16]);
        assert_eq!(items[1]["params"], json!([0, 22.0, -1, 0, 0, 0, 0]));
        assert_eq!(items[1]["frame"], json!(MAV_FRAME_MISSION));
        let loiter = &items[2]["params"];
        assert_eq!(loiter[0], json!(90.0));
        assert_eq!(loiter[1], json!(1));
        assert_eq!(loiter[2], json!(130.0));
        assert_eq!(loiter[3], json!(1));
        assert_eq!(items[3]["params"][1], json!(28.0));
        // doJumpIds count every item.
        for (k, it) in items.iter().enumerate() {
            assert_eq!(it["doJumpId"].as_u64().unwrap() as usize, k + 1);
        }
        // The cruise speed stays the aircraft's.
        assert_eq!(
            v["mission"]["cruiseSpeed"],
            json!(Aircraft::default().airspeed_mps)
        );
        // The same items in the .waypoints file, and they read back.
        let text = waypoints::to_string(&g, AltitudeFrame::Amsl).unwrap();
        let back = waypoints::parse(&text).unwrap();
        let cmds: Vec<u32> = back.iter().map(|i| i.command).collect();
        assert_eq!(cmds, vec![16, 22, 178, 19, 178, 16, 16]);
        assert_eq!(back[3].params, [90.0, 1.0, 130.0, 1.0]);
        assert_eq!(back[2].params, [0.0, 22.0, -1.0, 0.0]);
        assert_eq!(back[2].frame, MAV_FRAME_MISSION);
        assert!((back[3].lat_deg - g.waypoints[1].lat_deg).abs() < 1e-8);
        assert_eq!(
            back.iter().map(|i| i.seq).collect::<Vec<_>>(),
            (0..7).collect::<Vec<_>>()
        );
        // Without actions: the plain mission.
        let mut plain = g.clone();
        plain.actions.clear();
        let v = to_value(&plain);
        let cmds: Vec<u64> = v["mission"]["items"]
            .as_array()
            .unwrap()
            .iter()
            .map(|i| i["command"].as_u64().unwrap())
            .collect();
        assert_eq!(cmds, vec![22, 16, 16, 16]);
    }
}
