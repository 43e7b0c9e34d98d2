//! MAVLink waypoint file writer and reader (`QGC WPL 110`, `.waypoints`), the text mission
//! format read by Mission Planner, MAVProxy and pymavlink.
//!
//! The first line is `QGC WPL 110`; then `#` comment lines naming the planner, the aircraft
//! limits, the altitude frame and the flyability verdict (pymavlink and MAVProxy skip them);
//! then one line per mission item, twelve tab-separated fields:
//!
//! `seq current frame command param1 param2 param3 param4 lat lon alt autocontinue`
//!
//! - item 0 is the home position (the start on the ground, `frame` 0, AMSL), `current` 1, as
//!   Mission Planner writes it;
//! - item 1 is `MAV_CMD_NAV_TAKEOFF` (22) with a 15° minimum pitch climbing to the first
//!   waypoint's altitude;
//! - items 2.. are `MAV_CMD_NAV_WAYPOINT` (16), one per remaining mission waypoint, hold 0 s,
//!   acceptance radius 0 (the autopilot's default), pass radius 0 (fly-by), yaw NaN-free 0.
//!
//! - a mission file's hold makes its waypoint a `MAV_CMD_NAV_LOITER_TIME` (19) item, params
//!   `time s, 1, radius m (clockwise), 1`, and a change of airspeed adds a
//!   `MAV_CMD_DO_CHANGE_SPEED` (178) item (frame 2, params `0, speed m/s, -1, 0`, no position)
//!   after the item of the waypoint the leg begins at, as in the `.plan`
//!   ([`super::qgc`] names the semantics).
//!
//! Altitude frames ([`AltitudeFrame`]): `MAV_FRAME_GLOBAL` (0, metres above mean sea level, the
//! DEM's vertical datum; the default) or `MAV_FRAME_GLOBAL_TERRAIN_ALT` (10, metres above the
//! terrain under the waypoint, for autopilots that follow terrain with their own terrain data).

use std::io::{self, Write};

use serde::Serialize;

use super::GeoRoute;

/// `MAV_CMD_NAV_WAYPOINT`.
pub const MAV_CMD_NAV_WAYPOINT: u32 = 16;
/// `MAV_CMD_NAV_TAKEOFF`.
pub const MAV_CMD_NAV_TAKEOFF: u32 = 22;
/// `MAV_CMD_NAV_LOITER_TIME`.
pub const MAV_CMD_NAV_LOITER_TIME: u32 = 19;
/// `MAV_CMD_DO_CHANGE_SPEED`.
pub const MAV_CMD_DO_CHANGE_SPEED: u32 = 178;
/// `MAV_FRAME_GLOBAL`: altitude above mean sea level.
pub const MAV_FRAME_GLOBAL: u32 = 0;
/// `MAV_FRAME_GLOBAL_TERRAIN_ALT`: altitude above terrain.
pub const MAV_FRAME_GLOBAL_TERRAIN_ALT: u32 = 10;
/// The file's first line.
pub const HEADER: &str = "QGC WPL 110";

/// The altitude reference of mission waypoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AltitudeFrame {
    /// Metres above mean sea level (the DEM's vertical datum).
    #[default]
    Amsl,
    /// Metres above the terrain under each waypoint (terrain from the workspace DEM).
    Terrain,
}

impl AltitudeFrame {
    /// The MAVLink frame number.
    pub fn mav_frame(self) -> u32 {
        match self {
            AltitudeFrame::Amsl => MAV_FRAME_GLOBAL,
            AltitudeFrame::Terrain => MAV_FRAME_GLOBAL_TERRAIN_ALT,
        }
    }
}

/// One mission item as written (and read back).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Item {
    /// Sequence number.
    pub seq: u32,
    /// 1 for the current item (home).
    pub current: u32,
    /// MAVLink frame.
    pub frame: u32,
    /// MAVLink command.
    pub command: u32,
    /// `param1..param4`.
    pub params: [f64; 4],
    /// Latitude (degrees).
    pub lat_deg: f64,
    /// Longitude (degrees).
    pub lon_deg: f64,
    /// Altitude (m) in `frame`.
    pub alt_m: f64,
    /// 1 to continue automatically.
    pub autocontinue: u32,
}

/// The mission items of `route` in `frame`. Errors when a terrain-relative altitude is asked
/// for a waypoint without terrain under it.
pub fn items(route: &GeoRoute, frame: AltitudeFrame) -> io::Result<Vec<Item>> {
    let mut out = Vec::with_capacity(route.waypoints.len() + 1);
    let start = route
        .start()
        .ok_or_else(|| io::Error::other("the route has no samples"))?;
    out.push(Item {
        seq: 0,
        current: 1,
        frame: MAV_FRAME_GLOBAL,
        command: MAV_CMD_NAV_WAYPOINT,
        params: [0.0; 4],
        lat_deg: start.lat_deg,
        lon_deg: start.lon_deg,
        alt_m: if start.terrain_m.is_finite() {
            start.terrain_m
        } else {
            0.0
        },
        autocontinue: 1,
    });
    for (i, w) in route.waypoints.iter().enumerate() {
        let alt = match frame {
            AltitudeFrame::Amsl => w.alt_msl_m,
            AltitudeFrame::Terrain if w.terrain_m.is_finite() => w.alt_msl_m - w.terrain_m,
            AltitudeFrame::Terrain => {
                return Err(io::Error::other(format!(
                    "waypoint {i} has no terrain under it: cannot write a terrain-relative altitude"
                )));
            }
        };
        let action = route.action_at(i);
        let (command, params) = match (i, action.and_then(|a| a.hold)) {
            (0, _) => (
                MAV_CMD_NAV_TAKEOFF,
                [super::qgc::TAKEOFF_PITCH_DEG, 0.0, 0.0, 0.0],
            ),
            (_, Some(h)) => (MAV_CMD_NAV_LOITER_TIME, [h.time_s, 1.0, h.radius_m, 1.0]),
            _ => (MAV_CMD_NAV_WAYPOINT, [0.0; 4]),
        };
        out.push(Item {
            seq: out.len() as u32,
            current: 0,
            frame: frame.mav_frame(),
            command,
            params,
            lat_deg: w.lat_deg,
            lon_deg: w.lon_deg,
            alt_m: alt,
            autocontinue: 1,
        });
        if let Some(v) = action.and_then(|a| a.airspeed_mps) {
            out.push(Item {
                seq: out.len() as u32,
                current: 0,
                frame: super::qgc::MAV_FRAME_MISSION,
                command: MAV_CMD_DO_CHANGE_SPEED,
                params: [f64::from(super::qgc::SPEED_TYPE_AIRSPEED), v, -1.0, 0.0],
                lat_deg: 0.0,
                lon_deg: 0.0,
                alt_m: 0.0,
                autocontinue: 1,
            });
        }
    }
    Ok(out)
}

/// Writes `route` as a `QGC WPL 110` file with altitudes in `frame`.
pub fn write<W: Write + ?Sized>(
    w: &mut W,
    route: &GeoRoute,
    frame: AltitudeFrame,
) -> io::Result<()> {
    let items = items(route, frame)?;
    writeln!(w, "{HEADER}")?;
    let clean = |s: &str| s.replace(['\n', '\r'], " ");
    writeln!(
        w,
        "# thalweg {} mission, planner {}, workspace {}",
        env!("CARGO_PKG_VERSION"),
        clean(&route.planner),
        clean(&route.workspace)
    )?;
    writeln!(
        w,
        "# altitudes: {}",
        match frame {
            AltitudeFrame::Amsl => "metres above mean sea level (frame 0, MAV_FRAME_GLOBAL)",
            AltitudeFrame::Terrain =>
                "metres above terrain (frame 10, MAV_FRAME_GLOBAL_TERRAIN_ALT)",
        }
    )?;
    let f = &route.metrics.flyability;
    writeln!(
        w,
        "# flyable: {}; cruise {:.1} m/s; min clearance {:.1} m; min turn radius {:.0} m",
        match f.worst_violation {
            None if f.flyable => "yes".to_string(),
            Some(v) => format!("no ({v})"),
            None => "no".to_string(),
        },
        route.cruise_speed_mps,
        f.min_clearance_m,
        f.min_turn_radius_m
    )?;
    for it in &items {
        writeln!(
            w,
            "{}\t{}\t{}\t{}\t{:.6}\t{:.6}\t{:.6}\t{:.6}\t{:.8}\t{:.8}\t{:.3}\t{}",
            it.seq,
            it.current,
            it.frame,
            it.command,
            it.params[0],
            it.params[1],
            it.params[2],
            it.params[3],
            it.lat_deg,
            it.lon_deg,
            it.alt_m,
            it.autocontinue
        )?;
    }
    Ok(())
}

/// The file as a string.
pub fn to_string(route: &GeoRoute, frame: AltitudeFrame) -> io::Result<String> {
    let mut buf = Vec::new();
    write(&mut buf, route, frame)?;
    Ok(String::from_utf8(buf).expect("the writer emits UTF-8"))
}

/// Why a waypoint file could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParseError {
    /// The first line is not `QGC WPL 110`.
    #[error("not a QGC WPL 110 file (first line '{0}')")]
    Header(String),
    /// A line does not have twelve numeric fields.
    #[error("line {line}: {why}")]
    Line {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        why: String,
    },
}

/// Reads a `QGC WPL 110` file (the writer's inverse; `#` lines and blank lines skipped).
pub fn parse(text: &str) -> Result<Vec<Item>, ParseError> {
    let mut lines = text.lines().enumerate();
    let first = lines.next().map(|(_, l)| l.trim()).unwrap_or("");
    if first != HEADER {
        return Err(ParseError::Header(first.chars().take(40).collect()));
    }
    let mut out = Vec::new();
    for (i, l) in lines {
        let l = l.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = l.split_whitespace().collect();
        let bad = |why: String| ParseError::Line { line: i + 1, why };
        if f.len() != 12 {
            return Err(bad(format!("{} fields, expected 12", f.len())));
        }
        let int = |k: usize| {
            f[k].parse::<u32>()
                .map_err(|_| bad(format!("field {} '{}' is not an integer", k + 1, f[k])))
        };
        let num = |k: usize| {
            f[k].parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("field {} '{}' is not a finite number", k + 1, f[k])))
        };
        out.push(Item {
            seq: int(0)?,
            current: int(1)?,
            frame: int(2)?,
            command: int(3)?,
            params: [num(4)?, num(5)?, num(6)?, num(7)?],
            lat_deg: num(8)?,
            lon_deg: num(9)?,
            alt_m: num(10)?,
            autocontinue: int(11)?,
        });
    }
    Ok(out)
}
