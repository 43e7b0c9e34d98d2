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
        300.0 + 0.01 * x + 0.15 * d.min(900.0)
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

/// The Karakoram tile warped to Web Mercator (EPSG:3857) over a lon/lat box, by bilinear
/// sampling of the original at every Mercator cell centre; `cell` in Mercator metres.
fn warp_to_web_mercator(geo: &thalweg::dem::Dem, bbox: (f64, f64, f64, f64), cell: f64) -> PathBuf {
    let merc = Crs::from_epsg(3857).unwrap();
    let (w, s, e, n) = bbox;
    let (x0, y0) = merc.from_lonlat(w, s).unwrap();
    let (x1, y1) = merc.from_lonlat(e, n).unwrap();
    let (cols, rows) = (((x1 - x0) / cell) as usize, ((y1 - y0) / cell) as usize);
    let g = &geo.elevation;
    let grid = Grid::from_fn(cols, rows, |c, r| {
        let x = x0 + (c as f64 + 0.5) * cell;
        let y = y1 - (r as f64 + 0.5) * cell;
        let (lon, lat) = merc.to_lonlat(x, y).unwrap();
        let (px, py) = geo.transform.invert(lon, lat).unwrap();
        let (fc, fr) = (px - 0.5, py - 0.5);
        if !(fc >= 0.0 && fr >= 0.0 && fc < (g.width() - 1) as f64 && fr < (g.height() - 1) as f64)
        {
            return f32::NAN;
        }
        let (c0, r0) = (fc.floor() as usize, fr.floor() as usize);
        let (u, v) = (fc - c0 as f64, fr - r0 as f64);
        let at = |c: usize, r: usize| f64::from(*g.at(c, r));
        let z = (1.0 - v) * ((1.0 - u) * at(c0, r0) + u * at(c0 + 1, r0))
            + v * ((1.0 - u) * at(c0, r0 + 1) + u * at(c0 + 1, r0 + 1));
        z as f32
    });
    let path = tmp("karakoram_3857.tif");
    thalweg::dem::write_geotiff(
        &path,
        &grid,
        &GeoTransform::north_up(x0, y1, cell, cell),
        Some(&merc),
        None,
    )
    .unwrap();
    path
}

#[test]
fn web_mercator_dem_is_reprojected_into_utm() {
    use geographiclib_rs::{Geodesic, InverseGeodesic};
    let Some(path) = super::common::dem("karakoram_baltoro_srtm3.tif") else {
        return;
    };
    let geo = thalweg::dem::open(&path).unwrap();
    let bbox = (76.06, 35.58, 76.62, 35.86);
    let merc_path = warp_to_web_mercator(&geo, bbox, 100.0);
    let merc = thalweg::dem::open(&merc_path).unwrap();
    assert_eq!(merc.crs.as_ref().and_then(|c| c.epsg()), Some(3857));
    let t = Terrain::from_dem(&merc, &Default::default(), &mut NoProgress).unwrap();
    assert_eq!(t.crs().epsg(), Some(32643), "reprojected into UTM 43N");
    let (a, b) = ((35.6575, 76.09333), (35.73833, 76.51917));
    let geodesic: f64 = Geodesic::wgs84().inverse(a.0, a.1, b.0, b.1);
    let pa = t.from_latlon(a.0, a.1).unwrap();
    let pb = t.from_latlon(b.0, b.1).unwrap();
    let d = (pb.0 - pa.0).hypot(pb.1 - pa.1);
    // UTM 43N at 76.1..76.5 E (central meridian 75 E): scale 0.9998..1.0001.
    assert!((d / geodesic - 1.0).abs() < 1e-3, "{d} vs {geodesic}");
    // As the Mercator plane measures it, the same segment is 1/cos(35.7°) = 23 % too long.
    let m = merc.crs.as_ref().unwrap();
    let (ma, mb) = (
        m.from_lonlat(a.1, a.0).unwrap(),
        m.from_lonlat(b.1, b.0).unwrap(),
    );
    let d_merc = (mb.0 - ma.0).hypot(mb.1 - ma.1);
    assert!(d_merc / geodesic > 1.2, "{d_merc} vs {geodesic}");
    eprintln!(
        "web mercator: straight segment {geodesic:.0} m (geodesic), {d:.0} m in the workspace, \
         {d_merc:.0} m in Mercator metres"
    );
    // The routes on the warped DEM and on the original agree.
    let crop = thalweg::terrain::TerrainParams {
        crop: Some(thalweg::terrain::Crop::BBox {
            south: bbox.1,
            west: bbox.0,
            north: bbox.3,
            east: bbox.2,
        }),
        ..Default::default()
    };
    let t_geo = Terrain::from_dem(&geo, &crop, &mut NoProgress).unwrap();
    let mut lengths = Vec::new();
    for t in [&t, &t_geo] {
        let vm = thalweg::valley::detect(t, &Default::default(), &mut NoProgress).unwrap();
        let s = t.from_latlon(a.0, a.1).unwrap();
        let g = t.from_latlon(b.0, b.1).unwrap();
        let p = Problem::new(t, &vm, s, g);
        let route = HybridAStar::default().plan(&p, &mut NoProgress).unwrap();
        let m = thalweg::metrics::evaluate(&route, t, &vm, &p.aircraft);
        assert!(m.flyability.flyable, "{:?}", m.flyability);
        assert!(m.flyability.max_climb_deg <= 12.05, "{:?}", m.flyability);
        lengths.push(m.length_m);
    }
    eprintln!(
        "web mercator: route {:.0} m, geographic original {:.0} m",
        lengths[0], lengths[1]
    );
    assert!((lengths[0] / lengths[1] - 1.0).abs() < 0.05, "{lengths:?}");
}

#[test]
fn point_scale_of_web_mercator_and_utm() {
    let merc = Crs::from_epsg(3857).unwrap();
    let (e, n) = merc.from_lonlat(76.0, 35.7).unwrap();
    let (ke, kn) = thalweg::terrain::build::point_scale(&merc, e, n).unwrap();
    let expect = 1.0 / 35.7f64.to_radians().cos();
    // Spherical Mercator on the ellipsoid: within 0.5 % of 1/cos φ, and not conformal.
    assert!(
        (ke / expect - 1.0).abs() < 5e-3 && (kn / expect - 1.0).abs() < 1e-2,
        "{ke} {kn}"
    );
    let utm = Crs::utm(43, true).unwrap();
    let (e, n) = utm.from_lonlat(75.0, 35.7).unwrap();
    let (ke, kn) = thalweg::terrain::build::point_scale(&utm, e, n).unwrap();
    assert!(
        (ke - 0.9996).abs() < 1e-5 && (kn - 0.9996).abs() < 1e-5,
        "{ke} {kn}"
    );
}

/// Writes `t` (metres) as a float32 GeoTIFF in US survey feet or feet, declaring the unit with
/// GDAL's band unit (`gdal_unit`) and/or the VerticalUnits GeoKey (`geokey`, an EPSG code).
fn write_feet_tiff(t: &Terrain, path: &Path, k: f64, gdal_unit: Option<&str>, geokey: Option<u16>) {
    use tiff::encoder::{TiffEncoder, colortype::Gray32Float};
    use tiff::tags::Tag;
    let (w, h) = (t.width() as u32, t.height() as u32);
    let data: Vec<f32> = t
        .elevation()
        .data()
        .iter()
        .map(|&z| (f64::from(z) / k) as f32)
        .collect();
    let file = std::fs::File::create(path).unwrap();
    let mut enc = TiffEncoder::new(std::io::BufWriter::new(file)).unwrap();
    let mut img = enc.new_image::<Gray32Float>(w, h).unwrap();
    let c = t.geotransform().0;
    let dir = img.encoder();
    dir.write_tag(Tag::ModelPixelScaleTag, &[c[1], -c[5], 0.0][..])
        .unwrap();
    dir.write_tag(Tag::ModelTiepointTag, &[0.0, 0.0, 0.0, c[0], c[3], 0.0][..])
        .unwrap();
    let mut keys: Vec<u16> = vec![1, 1, 0, 0, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1];
    keys.push(t.crs().epsg().unwrap() as u16);
    if let Some(code) = geokey {
        keys.extend_from_slice(&[4099, 0, 1, code]);
    }
    keys[3] = ((keys.len() - 4) / 4) as u16;
    dir.write_tag(Tag::GeoKeyDirectoryTag, &keys[..]).unwrap();
    if let Some(u) = gdal_unit {
        let xml = format!(
            "<GDALMetadata>\n  <Item name=\"UNITTYPE\" sample=\"0\" role=\"unittype\">{u}</Item>\n</GDALMetadata>"
        );
        dir.write_tag(Tag::Unknown(42112), xml.as_str()).unwrap();
    }
    img.write_data(&data).unwrap();
}

#[test]
fn dem_in_feet_is_converted_to_metres() {
    use thalweg::dem::{OpenOptions, UnitSource, ZUnit};
    let (t, _) = valley_terrain();
    let us_ft = 1200.0 / 3937.0;
    type Case<'a> = (&'a str, f64, Option<&'a str>, Option<u16>, ZUnit);
    let cases: [Case; 4] = [
        (
            "gdal-usft.tif",
            us_ft,
            Some("US survey foot"),
            None,
            ZUnit::UsSurveyFoot,
        ),
        ("gdal-ft.tif", 0.3048, Some("ft"), None, ZUnit::Foot),
        ("key-usft.tif", us_ft, None, Some(9003), ZUnit::UsSurveyFoot),
        ("key-ft.tif", 0.3048, None, Some(9002), ZUnit::Foot),
    ];
    let (lo, hi) = t.elevation_range();
    for (name, k, gdal, key, unit) in cases {
        let p = tmp(name);
        write_feet_tiff(&t, &p, k, gdal, key);
        let (dem, _, v) = thalweg::dem::open_full(&p, &OpenOptions::default()).unwrap();
        assert_eq!(v.unit, unit, "{name}: {v:?}");
        assert!(matches!(v.source, UnitSource::File { .. }), "{name}: {v:?}");
        let sm = dem.summary().unwrap();
        let (a, b) = (sm.min_m.unwrap(), sm.max_m.unwrap());
        assert!(
            (a - lo).abs() < 0.01 && (b - hi).abs() < 0.01,
            "{name}: {a}..{b} vs {lo}..{hi}"
        );
    }
    // A file that says nothing: metres assumed, and said; --z-unit overrides.
    let p = tmp("plain.tif");
    write_terrain(&t, &p);
    let (_, _, v) = thalweg::dem::open_full(&p, &OpenOptions::default()).unwrap();
    assert_eq!(v.unit, ZUnit::Metre);
    assert!(v.warning().is_some_and(|w| w.contains("--z-unit")), "{v:?}");
    let opts = OpenOptions {
        z_unit: Some(ZUnit::Foot),
        ..Default::default()
    };
    let (dem, _, v) = thalweg::dem::open_full(&p, &opts).unwrap();
    assert_eq!(v.source, UnitSource::User);
    let max = dem
        .elevation
        .data()
        .iter()
        .cloned()
        .fold(f32::MIN, f32::max);
    assert!((f64::from(max) - hi * 0.3048).abs() < 0.01, "{max}");
    // An unknown unit is stated, not silently taken.
    let p = tmp("furlong.tif");
    write_feet_tiff(&t, &p, 1.0, Some("furlong"), None);
    let (_, _, v) = thalweg::dem::open_full(&p, &OpenOptions::default()).unwrap();
    assert!(v.warning().is_some_and(|w| w.contains("furlong")), "{v:?}");
    // The CLI reports it and plans in metres.
    let p = tmp("gdal-usft-cli.tif");
    write_feet_tiff(&t, &p, us_ft, Some("US survey foot"), None);
    let out = thalweg().arg("info").arg(&p).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("US survey foot"), "{text}");
    let out = thalweg()
        .arg("info")
        .arg(&p)
        .arg("--json")
        .output()
        .unwrap();
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["vertical"]["unit"], "us-survey-foot", "{j}");
    let gj = tmp("feet.geojson");
    let out = thalweg()
        .arg("plan")
        .arg(&p)
        .args(["--from", &latlon(&t, 300.0, floor_y(300.0))])
        .args(["--to", &latlon(&t, 5700.0, floor_y(5700.0))])
        .arg("-o")
        .arg(&gj)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let g: serde_json::Value = serde_json::from_slice(&std::fs::read(&gj).unwrap()).unwrap();
    let agl = g["features"][0]["properties"]["mean_agl_m"]
        .as_f64()
        .unwrap();
    assert!((50.0..120.0).contains(&agl), "mean AGL {agl} m");
    let start_alt = g["features"][0]["geometry"]["coordinates"][0][2]
        .as_f64()
        .unwrap();
    let ground = t.elevation_at(300.0, floor_y(300.0)).unwrap();
    assert!(
        (start_alt - (ground + 50.0)).abs() < 1.0,
        "{start_alt} vs {ground}"
    );
}

#[test]
fn ascii_grid_prj_vertical_unit() {
    use thalweg::dem::{OpenOptions, ZUnit};
    let (t, _) = valley_terrain();
    let p = tmp("usft.asc");
    let feet = Grid::from_fn(t.width(), t.height(), |c, r| {
        (f64::from(*t.elevation().at(c, r)) / 0.3048) as f32
    });
    thalweg::dem::write_asc(&p, &feet, &t.geotransform(), None, None).unwrap();
    std::fs::write(
        p.with_extension("prj"),
        "COMPD_CS[\"WGS 84 / UTM zone 31N + NAVD88 height (ft)\",PROJCS[\"WGS 84 / UTM zone 31N\",\
         AUTHORITY[\"EPSG\",\"32631\"]],VERT_CS[\"NAVD88 height (ft)\",VERT_DATUM[\"North American \
         Vertical Datum 1988\",2005],UNIT[\"foot\",0.3048],AXIS[\"Up\",UP]]]",
    )
    .unwrap();
    let opts = OpenOptions {
        crs: Some(t.crs().clone()),
        ..Default::default()
    };
    let (dem, _, v) = thalweg::dem::open_full(&p, &opts).unwrap();
    assert_eq!(v.unit, ZUnit::Foot, "{v:?}");
    assert_eq!(v.datum.as_deref(), Some("NAVD88 height (ft)"));
    let max = dem
        .elevation
        .data()
        .iter()
        .cloned()
        .fold(f32::MIN, f32::max);
    assert!((f64::from(max) - t.elevation_range().1).abs() < 0.01);
}

#[test]
fn unflyable_routes_are_refused_as_missions_and_every_format_carries_the_verdict() {
    let (t, _) = valley_terrain();
    let dem = tmp("meander-d.tif");
    write_terrain(&t, &dem);
    let args = |outs: &[&PathBuf], allow: bool| {
        let mut c = thalweg();
        c.arg("plan")
            .arg(&dem)
            .args(["--from", &latlon(&t, 300.0, floor_y(300.0))])
            .args(["--to", &latlon(&t, 5700.0, floor_y(5700.0))])
            .args(["--planner", "dijkstra"]);
        for o in outs {
            c.arg("-o").arg(o);
        }
        if allow {
            c.arg("--allow-unflyable");
        }
        c.output().unwrap()
    };
    let (plan, gj, kml, gpx, csv) = (
        tmp("d.plan"),
        tmp("d.geojson"),
        tmp("d.kml"),
        tmp("d.gpx"),
        tmp("d.csv"),
    );
    let out = args(&[&gj, &plan], false);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--allow-unflyable") && err.contains("not flyable"),
        "{err}"
    );
    assert!(
        !plan.exists() && !gj.exists(),
        "nothing written when refused"
    );
    let out = args(&[&gj, &kml, &gpx, &csv, &plan], true);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let g: serde_json::Value = serde_json::from_slice(&std::fs::read(&gj).unwrap()).unwrap();
    let props = &g["features"][0]["properties"];
    assert_eq!(props["flyable"], serde_json::Value::Bool(false));
    assert!(
        props["verdict"]
            .as_str()
            .unwrap()
            .starts_with("NOT flyable"),
        "{props}"
    );
    assert_eq!(props["planner"], "dijkstra");
    assert_eq!(
        props["aircraft"]["turn_radius_m"]
            .as_f64()
            .map(|r| r.round()),
        Some(120.0)
    );
    assert!(
        props["altitude_reference"]
            .as_str()
            .unwrap()
            .contains("not heights above the WGS 84 ellipsoid")
    );
    let q: serde_json::Value = serde_json::from_slice(&std::fs::read(&plan).unwrap()).unwrap();
    assert_eq!(q["thalweg"]["flyable"], serde_json::Value::Bool(false));
    assert!(
        q["thalweg"]["verdict"]
            .as_str()
            .unwrap()
            .starts_with("NOT flyable")
    );
    for p in [&kml, &gpx, &csv] {
        let text = std::fs::read_to_string(p).unwrap();
        assert!(text.contains("NOT flyable"), "{}", p.display());
        assert!(
            text.contains("dijkstra") && text.contains("airspeed 30.0 m/s"),
            "{}",
            p.display()
        );
        assert!(text.contains("mean sea level"), "{}", p.display());
    }
    let csv_text = std::fs::read_to_string(&csv).unwrap();
    let header = csv_text.lines().find(|l| !l.starts_with('#')).unwrap();
    assert_eq!(header, thalweg::export::csv::HEADER);
}

#[test]
fn headings_are_true_bearings() {
    // A workspace 1.1 degrees east of its UTM central meridian at 35.7 N (like the Karakoram
    // routes): meridian convergence 0.64 degrees.
    let crs = Crs::utm(43, true).unwrap();
    let (e, n) = crs.from_lonlat(76.1, 35.7).unwrap();
    let grid = Grid::new(200, 80, 100.0f32);
    let t = Terrain::from_grid(grid, CELL, e - 3000.0, n - 1200.0, crs, "flat43").unwrap();
    let gamma = t
        .meridian_convergence_rad(3000.0, 1200.0)
        .unwrap()
        .to_degrees();
    assert!((gamma + 0.64).abs() < 0.01, "{gamma}");
    // A route heading due grid-east has a true heading of 90 - gamma (90.64).
    let route = straight_route(&t, (300.0, 1200.0), (5700.0, 1200.0), 60.0);
    let mut route = route;
    for s in &mut route.samples {
        s.heading = std::f64::consts::FRAC_PI_2;
    }
    let vm = ValleyMap::from_mask(
        &t,
        Grid::from_fn(200, 80, |_, r| r == 40),
        Grid::new(200, 80, 0.0),
        "line",
    );
    let m = thalweg::metrics::evaluate(&route, &t, &vm, &Aircraft::default());
    let geo = thalweg::export::GeoRoute::new(&route, &t, &vm, &m).unwrap();
    let mid = geo.samples[geo.samples.len() / 2];
    assert!(
        (mid.heading_deg - (90.0 - gamma)).abs() < 0.02,
        "{}",
        mid.heading_deg
    );
    // The true bearing between the route's ends, from the geodesic, agrees.
    use geographiclib_rs::{Geodesic, InverseGeodesic};
    let (a, b) = (geo.samples[0], geo.samples[geo.samples.len() - 1]);
    let (_, azi1, _): (f64, f64, f64) =
        Geodesic::wgs84().inverse(a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg);
    assert!(
        (azi1 - geo.samples[0].heading_deg).abs() < 0.05,
        "{azi1} vs {}",
        geo.samples[0].heading_deg
    );
    // --heading is a true bearing: a start heading of (90 - gamma) true is grid east, with
    // gamma at the start (it varies by 0.017 degrees over the 2.7 km to the centre).
    let gamma0 = t
        .meridian_convergence_rad(300.0, 1200.0)
        .unwrap()
        .to_degrees();
    assert!((gamma0 - gamma).abs() > 0.01 && (gamma0 - gamma).abs() < 0.03);
    let g = t
        .true_to_grid_bearing(300.0, 1200.0, (90.0 - gamma0).to_radians())
        .unwrap();
    assert!((g.to_degrees() - 90.0).abs() < 0.01, "{}", g.to_degrees());
}
