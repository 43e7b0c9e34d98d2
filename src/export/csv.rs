//! CSV writer: one row per dense route sample, with a header row:
//!
//! `distance_m,lat_deg,lon_deg,alt_msl_m,terrain_m,agl_m,heading_deg,pitch_deg,valley_distance_m,time_s,time_utc`
//!
//! `time_s` is the time from departure (s, at the aircraft's airspeed), `time_utc` the
//! ISO-8601 UTC timestamp (departure `--departure`, default 00:00Z of the day).
//!
//! Distances and altitudes in metres (2 decimals), angles in degrees (heading: **true**
//! bearing, 0 = true north, clockwise), lat/lon in WGS 84 degrees (7 decimals). A valley
//! distance that is not finite (no valleys in the map) is written as an empty field.
//!
//! The header row is preceded by comment lines starting with `#` ([`COMMENT`]): the checker's
//! verdict, the planner, the aircraft, and what the altitudes and headings are (MSL in the
//! source DEM's vertical datum; true bearings). Readers that do not skip comments can drop the
//! lines before the header.

use std::io::{self, Write};

use super::GeoRoute;

/// The header row.
pub const HEADER: &str = "distance_m,lat_deg,lon_deg,alt_msl_m,terrain_m,agl_m,heading_deg,pitch_deg,valley_distance_m,time_s,time_utc";

fn num(v: f64, decimals: usize) -> String {
    if v.is_finite() {
        format!("{v:.decimals$}")
    } else {
        String::new()
    }
}

/// The prefix of the comment lines before the header row.
pub const COMMENT: &str = "# ";

/// Writes `route` as CSV: `#` comment lines (planner, verdict, aircraft, references), the
/// header, one row per sample. Routes planned against threats get one more column, `seen_by`:
/// how many threats see the sample.
pub fn write<W: Write + ?Sized>(w: &mut W, route: &GeoRoute) -> io::Result<()> {
    let one_line = |s: String| s.replace(['\n', '\r'], " ");
    writeln!(
        w,
        "{COMMENT}thalweg route, planner {}",
        one_line(route.planner.clone())
    )?;
    writeln!(w, "{COMMENT}verdict: {}", route.verdict())?;
    writeln!(w, "{COMMENT}aircraft: {}", route.aircraft_text())?;
    writeln!(
        w,
        "{COMMENT}alt_msl_m, terrain_m: {}; vertical datum: {}",
        super::georoute::ALTITUDE_REFERENCE,
        one_line(route.vertical_datum.clone())
    )?;
    writeln!(
        w,
        "{COMMENT}heading_deg: {}",
        super::georoute::HEADING_REFERENCE
    )?;
    let threats = route.seen_by.len() == route.samples.len() && route.exposure.is_some();
    if threats {
        writeln!(w, "{HEADER},seen_by")?;
    } else {
        writeln!(w, "{HEADER}")?;
    }
    for (i, p) in route.samples.iter().enumerate() {
        write!(
            w,
            "{},{},{},{},{},{},{},{},{},{},{}",
            num(p.s_m, 2),
            num(p.lat_deg, 7),
            num(p.lon_deg, 7),
            num(p.alt_msl_m, 2),
            num(p.terrain_m, 2),
            num(p.agl_m, 2),
            num(p.heading_deg, 2),
            num(p.pitch_deg, 3),
            num(p.valley_distance_m, 2),
            num(p.time_s, 3),
            route.timestamp(p)
        )?;
        if threats {
            write!(w, ",{}", route.seen_by[i])?;
        }
        writeln!(w)?;
    }
    Ok(())
}

/// The CSV text.
pub fn to_string(route: &GeoRoute) -> String {
    let mut buf = Vec::new();
    write(&mut buf, route).expect("writing to memory cannot fail");
    String::from_utf8(buf).expect("the writer emits UTF-8")
}
