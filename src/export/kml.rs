//! KML 2.2 writer (Google Earth): the route as a `LineString` with `altitudeMode` absolute
//! (altitudes MSL, so the line floats at its planned height over Google Earth's terrain),
//! optionally extruded to the ground, plus start and goal placemarks and a description with the
//! route's metrics. Coordinates are `lon,lat,alt` (KML order), 7 decimals (≈ 1 cm).

use std::io::{self, Write};

use super::{GeoRoute, xml_escape};

/// Options of the KML writer.
#[derive(Debug, Clone, PartialEq)]
pub struct KmlOptions {
    /// Draw a curtain from the line down to the ground.
    pub extrude: bool,
    /// Line colour as KML `aabbggrr` hex.
    pub line_color: String,
    /// Line width in pixels.
    pub line_width: f64,
}

impl Default for KmlOptions {
    fn default() -> Self {
        Self {
            extrude: true,
            line_color: "ff0055ff".into(),
            line_width: 3.0,
        }
    }
}

fn description(route: &GeoRoute) -> String {
    let m = &route.metrics;
    let f = &m.flyability;
    format!(
        "Planner: {}\nWorkspace: {}\nVerdict: {}\nAircraft: {}\nLength: {:.0} m\n\
         Average elevation: {:.1} m MSL\n\
         Mean height above ground: {:.1} m\nValley-point deviation: {:.1} m\n\
         Flyable: {}\nMin clearance: {:.1} m (source DEM: {:.1} m)\nMin turn radius: {:.0} m\n\
         Max climb: {:.1} deg\nLoad factor: {:.2} to {:.2} g\nAltitudes: {} (vertical datum: {}); altitudeMode absolute",
        route.planner,
        route.workspace,
        route.verdict(),
        route.aircraft_text(),
        m.length_m,
        m.avg_elevation_m,
        m.mean_agl_m,
        m.valley_deviation_m,
        if f.flyable { "yes" } else { "no" },
        f.min_clearance_m,
        f.min_source_clearance_m,
        f.min_turn_radius_m,
        f.max_climb_deg,
        1.0 - f.max_pushover_g,
        f.max_pullup_g,
        super::georoute::ALTITUDE_REFERENCE,
        route.vertical_datum
    )
}

fn point<W: Write + ?Sized>(
    w: &mut W,
    name: &str,
    style: &str,
    lat: f64,
    lon: f64,
    alt: f64,
) -> io::Result<()> {
    writeln!(w, "    <Placemark>")?;
    writeln!(w, "      <name>{}</name>", xml_escape(name))?;
    writeln!(w, "      <styleUrl>#{style}</styleUrl>")?;
    writeln!(w, "      <Point>")?;
    writeln!(w, "        <altitudeMode>absolute</altitudeMode>")?;
    writeln!(
        w,
        "        <coordinates>{lon:.7},{lat:.7},{alt:.2}</coordinates>"
    )?;
    writeln!(w, "      </Point>")?;
    writeln!(w, "    </Placemark>")
}

/// Writes `route` as a KML document.
pub fn write<W: Write + ?Sized>(
    w: &mut W,
    route: &GeoRoute,
    options: &KmlOptions,
) -> io::Result<()> {
    let title = format!("thalweg route ({})", route.planner);
    writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#)?;
    writeln!(
        w,
        r#"<kml xmlns="http://www.opengis.net/kml/2.2" xmlns:gx="http://www.google.com/kml/ext/2.2">"#
    )?;
    writeln!(w, "  <Document>")?;
    writeln!(w, "    <name>{}</name>", xml_escape(&title))?;
    writeln!(
        w,
        "    <description>{}</description>",
        xml_escape(&description(route))
    )?;
    writeln!(w, r#"    <Style id="route">"#)?;
    writeln!(
        w,
        "      <LineStyle><color>{}</color><width>{}</width></LineStyle>",
        xml_escape(&options.line_color),
        options.line_width
    )?;
    writeln!(w, "      <PolyStyle><color>4d0055ff</color></PolyStyle>")?;
    writeln!(w, "    </Style>")?;
    for (id, color) in [("start", "ff00ff00"), ("goal", "ff0000ff")] {
        writeln!(w, r#"    <Style id="{id}">"#)?;
        writeln!(
            w,
            "      <IconStyle><color>{color}</color><scale>1.2</scale></IconStyle>"
        )?;
        writeln!(w, "    </Style>")?;
    }
    writeln!(w, "    <Placemark>")?;
    writeln!(w, "      <name>{}</name>", xml_escape(&route.planner))?;
    writeln!(w, "      <styleUrl>#route</styleUrl>")?;
    writeln!(w, "      <LineString>")?;
    writeln!(
        w,
        "        <extrude>{}</extrude>",
        u8::from(options.extrude)
    )?;
    writeln!(w, "        <tessellate>0</tessellate>")?;
    writeln!(w, "        <altitudeMode>absolute</altitudeMode>")?;
    write!(w, "        <coordinates>")?;
    for (i, p) in route.samples.iter().enumerate() {
        if i > 0 {
            write!(w, " ")?;
        }
        write!(w, "{:.7},{:.7},{:.2}", p.lon_deg, p.lat_deg, p.alt_msl_m)?;
    }
    writeln!(w, "</coordinates>")?;
    writeln!(w, "      </LineString>")?;
    writeln!(w, "    </Placemark>")?;
    if let (Some(s), Some(g)) = (route.start(), route.goal()) {
        point(w, "Start", "start", s.lat_deg, s.lon_deg, s.alt_msl_m)?;
        point(w, "Goal", "goal", g.lat_deg, g.lon_deg, g.alt_msl_m)?;
    }
    // The same samples with their times, for Google Earth's time slider.
    writeln!(w, "    <Placemark>")?;
    writeln!(
        w,
        "      <name>{} (timed)</name>",
        xml_escape(&route.planner)
    )?;
    writeln!(w, "      <styleUrl>#route</styleUrl>")?;
    writeln!(w, "      <gx:Track>")?;
    writeln!(w, "        <altitudeMode>absolute</altitudeMode>")?;
    for p in &route.samples {
        writeln!(w, "        <when>{}</when>", route.timestamp(p))?;
    }
    for p in &route.samples {
        writeln!(
            w,
            "        <gx:coord>{:.7} {:.7} {:.2}</gx:coord>",
            p.lon_deg, p.lat_deg, p.alt_msl_m
        )?;
    }
    writeln!(w, "      </gx:Track>")?;
    writeln!(w, "    </Placemark>")?;
    writeln!(w, "  </Document>")?;
    writeln!(w, "</kml>")
}

/// The KML document as a string.
pub fn to_string(route: &GeoRoute, options: &KmlOptions) -> String {
    let mut buf = Vec::new();
    write(&mut buf, route, options).expect("writing to memory cannot fail");
    String::from_utf8(buf).expect("the writer emits UTF-8")
}
