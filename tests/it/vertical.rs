//! Flight dynamics in the vertical (issue 12, item 3): on a real DEM pair the default route is
//! flyable under the vertical load-factor limits, with the clearance kept on the source DEM, and
//! the limits given on the command line are the ones planned for and checked.

use std::path::Path;

use serde_json::Value;

const TILE: &str = "sangabriel_bigtujunga_srtm30m_utm11.tif";
// scenarios/ws1-sangabriel.toml, pair "upper-canyon" (crop of the scenario's workspace).
const BBOX: &str = "34.255,-118.295,34.335,-118.085";
const FROM: &str = "34.30642,-118.16110";
const TO: &str = "34.30745,-118.10863";

fn plan(dem: &Path, extra: &[&str], out: &Path) -> (Value, String) {
    let o = crate::it::common::thalweg()
        .arg("plan")
        .arg(dem)
        .args(["--bbox", BBOX, "--from", FROM, "--to", TO, "--quiet"])
        .args(extra)
        .arg("-o")
        .arg(out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{err}");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap();
    (v["features"][0]["properties"].clone(), err)
}

/// Load factors recomputed from the GeoJSON line (lat/lon/alt, locally flat): an oracle for
/// the checker's numbers, to the file's coordinate precision.
fn load_factors_from_line(v: &Value, airspeed: f64) -> (f64, f64) {
    let c = v["features"][0]["geometry"]["coordinates"].as_array().unwrap();
    let pts: Vec<(f64, f64, f64)> = c
        .iter()
        .map(|p| {
            let p = p.as_array().unwrap();
            (p[0].as_f64().unwrap(), p[1].as_f64().unwrap(), p[2].as_f64().unwrap())
        })
        .collect();
    let lat0 = pts[0].1.to_radians();
    let m_per_deg = 111_320.0;
    let xy: Vec<(f64, f64, f64)> = pts
        .iter()
        .map(|p| (p.0 * m_per_deg * lat0.cos(), p.1 * m_per_deg, p.2))
        .collect();
    let mut chords = Vec::new();
    let mut last = xy[0];
    for &p in &xy[1..] {
        let d = (p.0 - last.0).hypot(p.1 - last.1);
        if d > 0.5 {
            chords.push((d, p.2 - last.2));
            last = p;
        }
    }
    let (mut hi, mut lo) = (f64::NEG_INFINITY, f64::INFINITY);
    for w in chords.windows(2) {
        let (g0, g1) = (w[0].1.atan2(w[0].0), w[1].1.atan2(w[1].0));
        let l = 0.5 * (w[0].0.hypot(w[0].1) + w[1].0.hypot(w[1].1));
        let n = (0.5 * (g0 + g1)).cos() + airspeed * airspeed / 9.80665 * (g1 - g0) / l;
        hi = hi.max(n);
        lo = lo.min(n);
    }
    (hi, lo)
}

#[test]
fn the_default_route_on_a_real_canyon_is_flyable_under_the_load_limits() {
    let Some(dem) = crate::it::common::dem(TILE) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("route.geojson");
    let (p, err) = plan(&dem, &[], &out);
    assert_eq!(p["flyable"], Value::Bool(true), "{p}\n{err}");
    let pullup = p["max_pullup_g"].as_f64().unwrap();
    let pushover = p["max_pushover_g"].as_f64().unwrap();
    // Default limits: n in [0.5, 2.0]; the route uses them (a canyon floor is not level).
    assert_eq!(p["aircraft"]["max_pullup_g"].as_f64(), Some(2.0));
    assert_eq!(p["aircraft"]["max_pushover_g"].as_f64(), Some(0.5));
    assert!(pullup <= 2.0 + 0.02 && pullup > 1.2, "{pullup}");
    assert!(pushover <= 0.5 + 0.02 && pushover > 0.2, "{pushover}");
    // Clearance on the source DEM (bilinear on its own grid) within the checker's tolerance.
    assert!(p["min_source_clearance_m"].as_f64().unwrap() >= 50.0 - 0.5, "{p}");
    assert!(p["min_clearance_m"].as_f64().unwrap() >= 50.0 - 0.5, "{p}");
    // An independent recomputation from the written line agrees (to the file's precision).
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let (hi, lo) = load_factors_from_line(&v, 30.0);
    assert!(hi <= 2.0 + 0.1 && lo >= 0.5 - 0.1, "{hi} {lo}");

    // Tighter limits from the command line are planned for and checked.
    let out2 = dir.path().join("gentle.geojson");
    let (q, err) = plan(&dem, &["--max-pullup-g", "1.3", "--max-pushover-g", "0.2"], &out2);
    assert_eq!(q["flyable"], Value::Bool(true), "{q}\n{err}");
    assert!(q["max_pullup_g"].as_f64().unwrap() <= 1.3 + 0.02, "{q}");
    assert!(q["max_pushover_g"].as_f64().unwrap() <= 0.2 + 0.02, "{q}");
    assert!(q["min_source_clearance_m"].as_f64().unwrap() >= 49.5, "{q}");
    // Gentler arcs fly higher over the crests: the mean altitude does not fall.
    assert!(
        q["avg_elevation_m"].as_f64().unwrap() >= p["avg_elevation_m"].as_f64().unwrap() - 1e-6
    );

    // A bad limit is bad input (exit 2), naming the field.
    let o = crate::it::common::thalweg()
        .arg("plan")
        .arg(&dem)
        .args(["--bbox", BBOX, "--from", FROM, "--to", TO, "--quiet"])
        .args(["--max-pullup-g", "0.8", "-o"])
        .arg(dir.path().join("bad.geojson"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("max_pullup_g"));
}

#[test]
fn every_planner_and_a_multi_leg_route_keep_the_load_limits_on_the_real_canyon() {
    let Some(dem) = crate::it::common::dem(TILE) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // Via-points: the joints between legs are smoothed on the joined route.
    let out = dir.path().join("via.geojson");
    let (p, err) = plan(&dem, &["--via", "34.30500,-118.14000"], &out);
    assert_eq!(p["flyable"], Value::Bool(true), "{p}\n{err}");
    assert!(p["max_pullup_g"].as_f64().unwrap() <= 2.02, "{p}");
    assert!(p["max_pushover_g"].as_f64().unwrap() <= 0.52, "{p}");
    // The 2D baselines turn on the spot (unflyable horizontally) but their profile is smoothed.
    for planner in ["dijkstra-valley", "trrt-opt"] {
        let out = dir.path().join(format!("{planner}.geojson"));
        let (p, err) = plan(&dem, &["--planner", planner, "--allow-unflyable"], &out);
        assert!(p["max_pullup_g"].as_f64().unwrap() <= 2.02, "{planner}: {p}\n{err}");
        assert!(p["max_pushover_g"].as_f64().unwrap() <= 0.52, "{planner}: {p}\n{err}");
        assert!(p["min_source_clearance_m"].as_f64().unwrap() >= 49.5, "{planner}: {p}");
    }
}
