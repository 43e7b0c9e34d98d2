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

/// Load factors recomputed from the CSV (horizontal distance and altitude to 1 cm): an oracle
/// for the checker's numbers, to that precision (about ±0.03 g on chords of 7 m).
fn load_factors_from_csv(path: &Path, airspeed: f64) -> (f64, f64) {
    let text = std::fs::read_to_string(path).unwrap();
    let pts: Vec<(f64, f64)> = text
        .lines()
        .filter(|l| l.starts_with(|c: char| c.is_ascii_digit()))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[3].parse().unwrap())
        })
        .collect();
    let mut chords = Vec::new();
    let mut last = pts[0];
    for &p in &pts[1..] {
        if p.0 - last.0 > 0.5 {
            chords.push((p.0 - last.0, p.1 - last.1));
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
    let csv = dir.path().join("route.csv");
    let (p, err) = plan(&dem, &["-o", csv.to_str().unwrap()], &out);
    assert_eq!(p["flyable"], Value::Bool(true), "{p}\n{err}");
    let pullup = p["max_pullup_g"].as_f64().unwrap();
    let pushover = p["max_pushover_g"].as_f64().unwrap();
    // Default limits: n in [0.5, 2.0]; the route uses them (a canyon floor is not level).
    assert_eq!(p["aircraft"]["max_pullup_g"].as_f64(), Some(2.0));
    assert_eq!(p["aircraft"]["max_pushover_g"].as_f64(), Some(0.5));
    assert!(pullup <= 2.0 + 0.02 && pullup > 1.2, "{pullup}");
    assert!(pushover <= 0.5 + 0.02 && pushover > 0.2, "{pushover}");
    // Clearance on the source DEM (bilinear on its own grid) within the checker's tolerance.
    assert!(
        p["min_source_clearance_m"].as_f64().unwrap() >= 50.0 - 0.5,
        "{p}"
    );
    assert!(p["min_clearance_m"].as_f64().unwrap() >= 50.0 - 0.5, "{p}");
    // An independent recomputation from the written CSV agrees (to the file's precision).
    let (hi, lo) = load_factors_from_csv(&csv, 30.0);
    assert!(
        (hi - pullup).abs() < 0.06 && (1.0 - lo - pushover).abs() < 0.06,
        "{hi} {lo}"
    );
    assert!(hi <= 2.0 + 0.06 && lo >= 0.5 - 0.06, "{hi} {lo}");

    // Tighter limits from the command line are planned for and checked.
    let out2 = dir.path().join("gentle.geojson");
    let (q, err) = plan(
        &dem,
        &["--max-pullup-g", "1.3", "--max-pushover-g", "0.2"],
        &out2,
    );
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
fn a_multi_leg_route_keeps_the_load_limits_across_its_joints_on_the_real_canyon() {
    let Some(dem) = crate::it::common::dem(TILE) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // A via-point on the direct route (40 % along): the joints between legs are smoothed on
    // the joined route.
    let direct = dir.path().join("direct.geojson");
    let (_, _) = plan(&dem, &[], &direct);
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&direct).unwrap()).unwrap();
    let line = v["features"][0]["geometry"]["coordinates"]
        .as_array()
        .unwrap();
    let at = &line[line.len() * 2 / 5];
    let via = format!(
        "{:.7},{:.7}",
        at[1].as_f64().unwrap(),
        at[0].as_f64().unwrap()
    );
    let out = dir.path().join("via.geojson");
    let (p, err) = plan(&dem, &["--via", &via], &out);
    assert_eq!(p["flyable"], Value::Bool(true), "{p}\n{err}");
    assert!(p["max_pullup_g"].as_f64().unwrap() <= 2.02, "{p}");
    assert!(p["max_pushover_g"].as_f64().unwrap() <= 0.52, "{p}");
}
