//! Trust (issue 10): one source of truth for the aircraft, clearance on the source DEM,
//! non-conformal projections, vertical units, missions refused for unflyable routes, true
//! headings and the vertical datum in every output.

use std::path::{Path, PathBuf};

use thalweg::grid::{Crs, GeoTransform, Grid};
use thalweg::metrics::check_flyability;
use thalweg::plan::{Aircraft, Endpoint, HybridAStar, Planner, Problem, Route, RouteSample};
use thalweg::progress::NoProgress;
use thalweg::terrain::Terrain;
use thalweg::valley::ValleyMap;

use super::common::thalweg;

const CELL: f64 = 30.0;

fn floor_y(x: f64) -> f64 {
    1200.0 + 250.0 * (x / 900.0).sin()
}

/// A meandering valley 6 km x 2.4 km (30 m cells) in UTM 31N.
fn valley_terrain() -> (Terrain, ValleyMap) {
    let (w, h) = (200, 80);
    let t = Terrain::from_fn(w, h, CELL, "meander", |x, y| {
        let d = (y - floor_y(x)).abs();
        300.0 + 0.01 * x + 0.4 * d.min(900.0)
    })
    .unwrap();
    let mask = Grid::from_fn(w, h, |c, r| {
        let (x, y) = t.cell_center(c, r);
        (y - floor_y(x)).abs() <= CELL / 2.0
    });
    let vm = ValleyMap::from_mask(&t, mask, Grid::new(w, h, 0.0), "known line");
    (t, vm)
}

/// A route along a circular arc of radius `r` (level, high above flat terrain).
fn arc_route(r: f64, terrain: &Terrain) -> Route {
    let (cx, cy) = (1500.0, 1200.0);
    let n = 200;
    let mut samples = Vec::new();
    let mut s = 0.0;
    for i in 0..=n {
        let a = std::f64::consts::FRAC_PI_2 * i as f64 / n as f64;
        let (x, y) = (cx + r * a.cos(), cy + r * a.sin());
        if let Some(p) = samples.last() {
            let p: &RouteSample = p;
            s += (x - p.x).hypot(y - p.y);
        }
        let g = terrain.elevation_at(x, y).unwrap();
        samples.push(RouteSample {
            x,
            y,
            z: 2000.0,
            heading: 0.0,
            pitch: 0.0,
            terrain: g,
            agl: 2000.0 - g,
            s,
        });
    }
    let waypoints = vec![
        [samples[0].x, samples[0].y, 2000.0],
        [samples[n].x, samples[n].y, 2000.0],
    ];
    Route {
        planner: "arc".into(),
        samples,
        waypoints,
        stats: Default::default(),
    }
}

fn fast_aircraft() -> Aircraft {
    Aircraft::from_toml("airspeed_mps = 40.0\nmax_bank_deg = 30.0").unwrap()
}

#[test]
fn aircraft_radius_follows_airspeed_and_bank() {
    let a = fast_aircraft();
    assert!(
        (a.turn_radius_m() - 282.6).abs() < 0.05,
        "{}",
        a.turn_radius_m()
    );
    assert!((Aircraft::default().turn_radius_m() - 120.0).abs() < 1e-9);
    // The checker uses the aircraft it is given: a 200 m arc is fine at R = 120 m and too
    // tight at R = 282.6 m.
    let t = Terrain::from_fn(100, 100, CELL, "flat", |_, _| 100.0).unwrap();
    let route = arc_route(200.0, &t);
    assert!(check_flyability(&route, &t, &Aircraft::default()).flyable);
    let f = check_flyability(&route, &t, &a);
    assert!(!f.flyable, "{f:?}");
    assert_eq!(
        f.worst_violation,
        Some("turns tighter than the minimum turning radius")
    );
}

#[test]
fn planner_turns_on_the_aircraft_radius() {
    let (t, vm) = valley_terrain();
    let a = fast_aircraft();
    let mut p = Problem::new(&t, &vm, (300.0, floor_y(300.0)), (5700.0, floor_y(5700.0)));
    p.aircraft = a;
    // Start heading north, across the valley: the route must turn.
    p.start = Endpoint {
        heading: Some(0.0),
        ..p.start
    };
    let route = HybridAStar::default().plan(&p, &mut NoProgress).unwrap();
    let f = check_flyability(&route, &t, &a);
    assert!(f.flyable, "{f:?}");
    assert!(
        f.min_turn_radius_m >= 282.6 * 0.99 && f.min_turn_radius_m < 1000.0,
        "{f:?}"
    );
}

/// Writes `t` as a float32 GeoTIFF in its own CRS.
pub fn write_terrain(t: &Terrain, path: &Path) {
    thalweg::dem::write_geotiff(path, t.elevation(), &t.geotransform(), Some(t.crs()), None)
        .unwrap();
}

pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("thalweg-trust-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn latlon(t: &Terrain, x: f64, y: f64) -> String {
    let (lat, lon) = t.to_latlon(x, y).unwrap();
    format!("{lat:.7},{lon:.7}")
}

#[test]
fn cli_plan_uses_the_aircraft_file_everywhere() {
    let (t, _) = valley_terrain();
    let dem = tmp("meander.tif");
    write_terrain(&t, &dem);
    let ac = tmp("fast.toml");
    std::fs::write(&ac, "airspeed_mps = 40.0\nmax_bank_deg = 30.0\n").unwrap();
    let (gj, plan) = (tmp("fast.geojson"), tmp("fast.plan"));
    let out = thalweg()
        .arg("plan")
        .arg(&dem)
        .args(["--from", &latlon(&t, 300.0, floor_y(300.0))])
        .args(["--to", &latlon(&t, 5700.0, floor_y(5700.0))])
        .args(["--heading", "0"])
        .arg("--aircraft")
        .arg(&ac)
        .arg("-o")
        .arg(&gj)
        .arg("-o")
        .arg(&plan)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let g: serde_json::Value = serde_json::from_slice(&std::fs::read(&gj).unwrap()).unwrap();
    let props = &g["features"][0]["properties"];
    let r = props["min_turn_radius_m"].as_f64().unwrap();
    assert!(r >= 282.6 * 0.99, "{props}");
    assert_eq!(props["flyable"], serde_json::Value::Bool(true), "{props}");
    let q: serde_json::Value = serde_json::from_slice(&std::fs::read(&plan).unwrap()).unwrap();
    assert_eq!(q["mission"]["cruiseSpeed"].as_f64(), Some(40.0), "{q}");
    let _ = (Crs::wgs84(), GeoTransform::north_up(0.0, 0.0, 1.0, 1.0));
}

/// A route at `agl` metres above the workspace along a straight line.
fn straight_route(t: &Terrain, a: (f64, f64), b: (f64, f64), agl: f64) -> Route {
    let n = 400;
    let mut samples = Vec::new();
    let len = (b.0 - a.0).hypot(b.1 - a.1);
    for i in 0..=n {
        let f = i as f64 / n as f64;
        let (x, y) = (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1));
        let g = t.elevation_at(x, y).unwrap();
        samples.push(RouteSample {
            x,
            y,
            z: g + agl,
            heading: 0.0,
            pitch: 0.0,
            terrain: g,
            agl,
            s: f * len,
        });
    }
    let waypoints = samples.iter().map(|p| [p.x, p.y, p.z]).collect();
    Route {
        planner: "line".into(),
        samples,
        waypoints,
        stats: Default::default(),
    }
}

#[test]
fn checker_measures_clearance_on_the_source_dem() {
    // A projected DEM keeps its grid: the source is the workspace, clearance equal on both.
    let flat = Terrain::from_fn(60, 60, CELL, "flat", |_, _| 100.0).unwrap();
    let dem = tmp("flat.tif");
    write_terrain(&flat, &dem);
    let d = thalweg::dem::open(&dem).unwrap();
    let mut t = Terrain::from_dem(&d, &Default::default(), &mut NoProgress).unwrap();
    assert!(t.source().is_some());
    let a = Aircraft::default();
    let route = straight_route(&t, (100.0, 100.0), (1500.0, 900.0), 60.0);
    let f = check_flyability(&route, &t, &a);
    assert!(f.flyable, "{f:?}");
    assert!((f.min_source_clearance_m - 60.0).abs() < 1e-3, "{f:?}");
    // A source 15 m higher than the workspace: the checker sees it on the source grid, even
    // though the workspace clearance is 60 m.
    let higher = Grid::from_fn(60, 60, |_, _| 115.0f32);
    let crs = t.crs().clone();
    t.set_source(thalweg::terrain::SourceDem::new(
        higher,
        (0, 0),
        (60, 60),
        t.geotransform(),
        &crs,
        &crs,
        t.origin(),
        CELL,
    ));
    let f = check_flyability(&route, &t, &a);
    assert!(!f.flyable, "{f:?}");
    assert!((f.min_source_clearance_m - 45.0).abs() < 1e-3, "{f:?}");
    assert!((f.min_clearance_m - 45.0).abs() < 1e-3, "{f:?}");
    assert_eq!(f.worst_violation, Some("clearance below the safety margin"));
}

#[test]
fn resampled_workspace_keeps_the_margin_on_the_source_dem() {
    // Karakoram (SRTM3 lon/lat resampled into UTM 43N) and Andes (1" .hgt): the issue measured
    // 44.6 m and 46.3 m over the source with a 50 m margin before the conservative workspace.
    let Some(dir) = super::common::data_dir() else {
        return;
    };
    let cases = [
        (
            "karakoram_baltoro_srtm3.tif",
            (35.6575, 76.09333),
            (35.73833, 76.51917),
        ),
        ("S33W070.hgt", (-32.83, -69.95), (-32.85, -69.60)),
    ];
    for (file, from, to) in cases {
        let d = thalweg::dem::open(dir.join(file)).unwrap();
        let t = Terrain::from_dem(&d, &Default::default(), &mut NoProgress).unwrap();
        assert!(t.envelope.raised_nodes > 0, "{file}: {:?}", t.envelope);
        let vm = thalweg::valley::detect(&t, &Default::default(), &mut NoProgress).unwrap();
        let s = t.from_latlon(from.0, from.1).unwrap();
        let g = t.from_latlon(to.0, to.1).unwrap();
        let p = Problem::new(&t, &vm, s, g);
        for planner in ["hybrid-astar", "dijkstra"] {
            let pl = thalweg::plan::registry::by_name(planner, None).unwrap();
            let route = pl.plan(&p, &mut NoProgress).unwrap();
            let f = check_flyability(&route, &t, &p.aircraft);
            assert!(
                f.min_source_clearance_m >= 50.0 - thalweg::metrics::CLEARANCE_TOLERANCE_M,
                "{file} {planner}: {f:?}"
            );
            if planner == "hybrid-astar" {
                assert!(f.flyable, "{file}: {f:?}");
            }
        }
    }
}
