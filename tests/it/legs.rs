//! Multi-leg missions on a real tile: `thalweg plan --via` visits the via-points in order, each
//! leg reported, and bad via-points are bad input naming the point.

use std::path::Path;

const TILE: &str = "sangabriel_bigtujunga_srtm30m_utm11.tif";
const FROM: &str = "34.30642,-118.16110";
const TO: &str = "34.30745,-118.10863";

/// `(lat, lon, alt)` of the CSV's samples.
fn csv_points(path: &Path) -> Vec<(f64, f64, f64)> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("distance_m"))
        .map(|l| {
            let f: Vec<f64> = l.split(',').take(4).map(|v| v.parse().unwrap()).collect();
            (f[1], f[2], f[3])
        })
        .collect()
}

fn plan(dem: &Path, extra: &[&str], out: &Path) -> std::process::Output {
    crate::it::common::thalweg()
        .arg("plan")
        .arg(dem)
        .args(["--from", FROM, "--to", TO])
        .args(extra)
        .arg("-o")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn via_points_are_visited_in_order_on_a_real_tile() {
    let Some(dem) = crate::it::common::dem(TILE) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let direct = dir.path().join("direct.csv");
    let o = plan(&dem, &[], &direct);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let d = csv_points(&direct);
    // Two points of the direct route (valley points) as via-points, in order.
    let vias: Vec<(f64, f64)> = [d.len() / 3, 2 * d.len() / 3]
        .iter()
        .map(|&k| (d[k].0, d[k].1))
        .collect();
    let via_args: Vec<String> = vias
        .iter()
        .flat_map(|v| ["--via".to_string(), format!("{:.7},{:.7}", v.0, v.1)])
        .collect();
    let legs = dir.path().join("legs.csv");
    let args: Vec<&str> = via_args.iter().map(String::as_str).collect();
    let o = plan(&dem, &args, &legs);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("leg 1/3") && err.contains("leg 3/3"), "{err}");
    assert!(err.contains("flyable: true"), "{err}");
    let p = csv_points(&legs);
    // Each via-point is on the route (to the CSV's 7 decimals), in order.
    let mut last = 0;
    for v in &vias {
        let (k, dist) = p
            .iter()
            .enumerate()
            .skip(last)
            .map(|(i, q)| (i, (q.0 - v.0).hypot(q.1 - v.1)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        assert!(dist < 2e-6, "via {v:?} missed by {dist} degrees");
        assert!(k > last);
        last = k;
    }
    // A via-point off the map is bad input naming it.
    let o = plan(&dem, &["--via", "10.0,10.0"], &legs);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("via (point 1)"), "{err}");
}

/// A lat/lon square zone as GeoJSON, with its centre and half-sides in degrees.
fn square(name: &str, lat: f64, lon: f64, half_m: f64) -> (String, [f64; 4]) {
    let dlat = half_m / 111_320.0;
    let dlon = half_m / (111_320.0 * lat.to_radians().cos());
    let (s, n, w, e) = (lat - dlat, lat + dlat, lon - dlon, lon + dlon);
    let json = format!(
        r#"{{"type":"Feature","properties":{{"name":"{name}"}},"geometry":{{"type":"Polygon","coordinates":[[[{w},{s}],[{e},{s}],[{e},{n}],[{w},{n}],[{w},{s}]]]}}}}"#
    );
    (json, [s, n, w, e])
}

/// Independent test: is `(lat, lon)` inside the lat/lon box `[s, n, w, e]` (shrunk by `eps`
/// degrees, for the difference between straight edges in lat/lon and in the workspace)?
fn in_box(b: &[f64; 4], lat: f64, lon: f64, eps: f64) -> bool {
    lat > b[0] + eps && lat < b[1] - eps && lon > b[2] + eps && lon < b[3] - eps
}

/// The issue's proof: a mission with three via-points and two no-fly zones along Big Tujunga
/// Canyon (17 km of a real valley network). The route visits the via-points in order, never
/// enters a zone (an independent lat/lon box test, densified between samples), and every leg
/// and the whole are flyable; a via-point inside a zone is bad input naming the zone.
#[test]
fn three_via_points_and_two_no_fly_zones_across_a_real_canyon() {
    let Some(dem) = crate::it::common::dem(TILE) else {
        return;
    };
    let (from, to) = ("34.30047,-118.27088", "34.30745,-118.10863");
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &[String], out: &Path| {
        crate::it::common::thalweg()
            .arg("plan")
            .arg(&dem)
            .args(["--from", from, "--to", to])
            .args(extra)
            .arg("-o")
            .arg(out)
            .output()
            .unwrap()
    };
    let direct = dir.path().join("direct.csv");
    let o = run(&[], &direct);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let d = csv_points(&direct);
    // Via-points on the canyon floor, zones across the direct route between them: the route
    // must go around the zones within the canyon. Fixed points (those at 31, 54 and 70 % and
    // at 18 and 44 % of session 8's direct route), not taken from today's route: a via-point
    // moved by 30 m can change the mission (docs/DECISIONS.md, session 10).
    let vias: Vec<(f64, f64)> = vec![
        (34.2801103, -118.2199869),
        (34.2942873, -118.1870809),
        (34.3056183, -118.1616712),
    ];
    let zone_centres = [
        ("A", (34.2933022, -118.2395920)),
        ("B", (34.2820278, -118.1985926)),
    ];
    let mut boxes = Vec::new();
    let mut args = Vec::new();
    for (name, (lat, lon)) in zone_centres {
        let (json, b) = square(name, lat, lon, 75.0);
        let path = dir.path().join(format!("{name}.geojson"));
        std::fs::write(&path, json).unwrap();
        args.push("--no-fly".to_string());
        args.push(path.display().to_string());
        boxes.push(b);
    }
    // The direct route crosses both zones (so they constrain the mission).
    for b in &boxes {
        assert!(d.iter().any(|p| in_box(b, p.0, p.1, 0.0)));
    }
    let mut with_via = args.clone();
    for v in &vias {
        with_via.push("--via".to_string());
        with_via.push(format!("{:.7},{:.7}", v.0, v.1));
    }
    let out = dir.path().join("mission.csv");
    let o = run(&with_via, &out);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let leg_lines: Vec<&str> = err.lines().filter(|l| l.contains("note: leg ")).collect();
    assert_eq!(leg_lines.len(), 4, "{err}");
    for l in &leg_lines {
        assert!(l.contains("flyable: true"), "{l}");
    }
    assert!(
        err.lines()
            .any(|l| l.starts_with("note: hybrid-astar:") && l.ends_with("flyable: true")),
        "{err}"
    );
    let p = csv_points(&out);
    // In order.
    let mut last = 0;
    for v in &vias {
        let (k, dist) = p
            .iter()
            .enumerate()
            .skip(last)
            .map(|(i, q)| (i, (q.0 - v.0).hypot(q.1 - v.1)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        assert!(dist < 2e-6, "via {v:?} missed by {dist} degrees");
        assert!(k > last, "via {v:?} out of order");
        last = k;
    }
    // Never inside a zone, at the samples and every metre between them (1e-7 degrees ≈ 1 cm
    // for the CSV rounding and the projection of straight edges).
    for w in p.windows(2) {
        for k in 0..=20 {
            let t = k as f64 / 20.0;
            let (lat, lon) = (
                w[0].0 + t * (w[1].0 - w[0].0),
                w[0].1 + t * (w[1].1 - w[0].1),
            );
            for b in &boxes {
                assert!(
                    !in_box(b, lat, lon, 1e-7),
                    "({lat}, {lon}) is inside a zone"
                );
            }
        }
    }
    // A via-point inside a zone is bad input naming the zone.
    let mut bad = args.clone();
    bad.push("--via".to_string());
    bad.push(format!(
        "{:.7},{:.7}",
        zone_centres[0].1.0, zone_centres[0].1.1
    ));
    let o = run(&bad, &out);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("via-point 1") && err.contains("'A'"), "{err}");
}

/// A GeoJSON mission file (start, one waypoint, goal, aircraft, a zone) plans like the flags,
/// with times from `--departure`; bad departures and an impossible ceiling are bad input.
#[test]
fn mission_file_departure_and_ceiling() {
    let Some(dem) = crate::it::common::dem(TILE) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mission = dir.path().join("m.geojson");
    // A point of the canyon floor between the ends, and a zone well off the route.
    let via = (34.3093575, -118.1484190);
    std::fs::write(
        &mission,
        format!(
            r#"{{"type":"FeatureCollection","aircraft":{{"airspeed_mps":25.0}},"features":[
  {{"type":"Feature","properties":{{"role":"start"}},"geometry":{{"type":"Point","coordinates":[-118.16110,34.30642]}}}},
  {{"type":"Feature","properties":{{"role":"waypoint"}},"geometry":{{"type":"Point","coordinates":[{},{}]}}}},
  {{"type":"Feature","properties":{{"role":"goal"}},"geometry":{{"type":"Point","coordinates":[-118.10863,34.30745]}}}},
  {{"type":"Feature","properties":{{"name":"far"}},"geometry":{{"type":"Polygon","coordinates":[[[-118.140,34.320],[-118.138,34.320],[-118.138,34.322],[-118.140,34.320]]]}}}}]}}"#,
            via.1, via.0
        ),
    )
    .unwrap();
    let gpx = dir.path().join("m.gpx");
    let csv = dir.path().join("m.csv");
    let o = crate::it::common::thalweg()
        .arg("plan")
        .arg(&dem)
        .arg("--mission")
        .arg(&mission)
        .args(["--departure", "2026-06-01T08:30:00+02:00", "-o"])
        .arg(&gpx)
        .arg("-o")
        .arg(&csv)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("leg 2/2"), "{err}");
    let p = csv_points(&csv);
    assert!(
        p.iter().any(|q| (q.0 - via.0).hypot(q.1 - via.1) < 2e-6),
        "the waypoint is visited"
    );
    let text = std::fs::read_to_string(&gpx).unwrap();
    assert!(
        text.contains("<time>2026-06-01T06:30:00.000Z</time>"),
        "first track point at the departure"
    );
    // The route took the file's airspeed: the last time is the 3D length at 25 m/s.
    let last = text.rfind("<time>").unwrap();
    let t_end = thalweg::mission::timing::parse_iso8601(&text[last + 6..last + 30]).unwrap();
    let t0 = thalweg::mission::timing::parse_iso8601("2026-06-01T06:30:00Z").unwrap();
    let flight = t_end - t0;
    let len = flight * 25.0;
    assert!(len > 5000.0 && len < 9000.0, "{flight} s at 25 m/s");

    let run = |extra: &[&str]| {
        crate::it::common::thalweg()
            .arg("plan")
            .arg(&dem)
            .args(["--from", FROM, "--to", TO])
            .args(extra)
            .arg("-o")
            .arg(&csv)
            .output()
            .unwrap()
    };
    let o = run(&["--departure", "yesterday"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--departure"), "{err}");
    // The canyon floor is at 737-984 m: a 500 m ceiling leaves no room at the start.
    let o = run(&["--max-altitude-msl", "500"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("max-altitude-msl"), "{err}");
    // --mission replaces the point flags.
    let o = crate::it::common::thalweg()
        .arg("plan")
        .arg(&dem)
        .arg("--mission")
        .arg(&mission)
        .args(["--from", FROM, "-o"])
        .arg(&csv)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}

/// A via-point 30 m from one of the mission above's, with the zones 80 m away: the heading
/// leg 2 arrives with leaves no way out of the canyon at that altitude, and re-planning leg 2
/// to arrive with leg 3's free heading has none either. Both attempts get a bounded share of
/// the budget (`mission::legs::KEPT_HEADING_EXPANSIONS`), so the run ends with leg 3 planned
/// with a free heading and the joint judged by the checker, instead of spending the whole
/// time budget inside the first attempt ("no route: the time budget of 20 s ran out").
#[test]
fn a_via_point_heading_with_no_way_out_is_given_up_within_a_bounded_share() {
    let Some(dem) = crate::it::common::dem(TILE) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let mut args: Vec<String> = Vec::new();
    for (name, (lat, lon)) in [
        ("A", (34.2936078, -118.2402513)),
        ("B", (34.2818715, -118.1991271)),
    ] {
        let (json, _) = square(name, lat, lon, 75.0);
        let path = dir.path().join(format!("{name}.geojson"));
        std::fs::write(&path, json).unwrap();
        args.extend(["--no-fly".to_string(), path.display().to_string()]);
    }
    for v in [
        "34.2801372,-118.2203659",
        "34.2942128,-118.1870799",
        "34.3054033,-118.1618119",
    ] {
        args.extend(["--via".to_string(), v.to_string()]);
    }
    let o = crate::it::common::thalweg()
        .arg("plan")
        .arg(&dem)
        .args([
            "--from",
            "34.30047,-118.27088",
            "--to",
            "34.30745,-118.10863",
        ])
        .args(&args)
        .args(["--max-time", "20", "--allow-unflyable", "-o"])
        .arg(dir.path().join("m.csv"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let leg3 = err
        .lines()
        .find(|l| l.starts_with("note: leg 3/4"))
        .unwrap_or_else(|| panic!("{err}"));
    assert!(leg3.contains("planned with a free start heading"), "{leg3}");
    assert_eq!(
        err.lines().filter(|l| l.starts_with("note: leg ")).count(),
        4
    );
}
