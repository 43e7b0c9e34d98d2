//! GPX 1.1 writer: the start and goal as `wpt`, the planner's waypoints as a `rte`, and the
//! dense samples as a `trk` with one `trkseg`. Elevations (`ele`) are the flight altitudes in
//! metres MSL; latitudes/longitudes are WGS 84 degrees with 7 decimals. Element order follows
//! the GPX 1.1 schema (metadata, wpt, rte, trk). GPX defines `ele` as metres without naming a
//! datum; the metadata `desc` names it (mean sea level of the source DEM's vertical datum), with
//! the checker's verdict, the planner and the aircraft.

use std::io::{self, Write};

use super::{GeoRoute, xml_escape};

/// Writes `route` as a GPX 1.1 document.
pub fn write<W: Write + ?Sized>(w: &mut W, route: &GeoRoute) -> io::Result<()> {
    let name = xml_escape(&format!("thalweg route ({})", route.planner));
    writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#)?;
    writeln!(
        w,
        r#"<gpx version="1.1" creator="thalweg {}" xmlns="http://www.topografix.com/GPX/1/1" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:schemaLocation="http://www.topografix.com/GPX/1/1 http://www.topografix.com/GPX/1/1/gpx.xsd">"#,
        env!("CARGO_PKG_VERSION")
    )?;
    writeln!(w, "  <metadata>")?;
    writeln!(w, "    <name>{name}</name>")?;
    writeln!(
        w,
        "    <desc>{}</desc>",
        xml_escape(&format!(
            "planner {}; {}; aircraft: {}; workspace {}; length {:.0} m; valley-point deviation \
             {:.1} m; ele: {} (vertical datum: {})",
            route.planner,
            route.verdict(),
            route.aircraft_text(),
            route.workspace,
            route.metrics.length_m,
            route.metrics.valley_deviation_m,
            super::georoute::ALTITUDE_REFERENCE,
            route.vertical_datum
        ))
    )?;
    writeln!(w, "  </metadata>")?;
    if let (Some(s), Some(g)) = (route.start(), route.goal()) {
        for (label, p) in [("Start", s), ("Goal", g)] {
            writeln!(
                w,
                r#"  <wpt lat="{:.7}" lon="{:.7}"><ele>{:.2}</ele><name>{label}</name></wpt>"#,
                p.lat_deg, p.lon_deg, p.alt_msl_m
            )?;
        }
    }
    writeln!(w, "  <rte>")?;
    writeln!(w, "    <name>{name}</name>")?;
    for (i, p) in route.waypoints.iter().enumerate() {
        writeln!(
            w,
            r#"    <rtept lat="{:.7}" lon="{:.7}"><ele>{:.2}</ele><name>WP{}</name></rtept>"#,
            p.lat_deg, p.lon_deg, p.alt_msl_m, i
        )?;
    }
    writeln!(w, "  </rte>")?;
    writeln!(w, "  <trk>")?;
    writeln!(w, "    <name>{name}</name>")?;
    writeln!(w, "    <trkseg>")?;
    for p in &route.samples {
        writeln!(
            w,
            r#"      <trkpt lat="{:.7}" lon="{:.7}"><ele>{:.2}</ele><time>{}</time></trkpt>"#,
            p.lat_deg,
            p.lon_deg,
            p.alt_msl_m,
            route.timestamp(p)
        )?;
    }
    writeln!(w, "    </trkseg>")?;
    writeln!(w, "  </trk>")?;
    writeln!(w, "</gpx>")
}

/// The GPX document as a string.
pub fn to_string(route: &GeoRoute) -> String {
    let mut buf = Vec::new();
    write(&mut buf, route).expect("writing to memory cannot fail");
    String::from_utf8(buf).expect("the writer emits UTF-8")
}
