//! Planning with threats in a corridor (issue 13, session 9): the masking fields a corridor
//! workspace computes from the terrain between the threats and the corridor
//! (`visibility::window`) equal the whole area's over the corridor's cells, and `thalweg plan`
//! with threats in a corridor gives the route `--no-corridor` gives, on the real ws1 pairs.

use serde::Deserialize;
use thalweg::dem::{self, OpenOptions};
use thalweg::experiment::Scenario;
use thalweg::plan::hybrid_astar::GuideParams;
use thalweg::progress::NoProgress;
use thalweg::terrain::Terrain;
use thalweg::terrain::corridor::{self, CorridorParams};
use thalweg::valley::ValleyParams;
use thalweg::visibility::{Masking, SweepParams, Threat, window};

use super::common;

/// The ridge threats `tests/it/masking.rs`'s picker placed beside the ws1 routes (lat, lon),
/// as in `benches/visibility.rs` and docs/MASKING.md's plan-time measurements.
const THREE: [(f64, f64); 3] = [
    (34.3007, -118.1415),
    (34.3144, -118.1990),
    (34.2873, -118.2586),
];

fn threats() -> Vec<Threat> {
    THREE
        .iter()
        .enumerate()
        .map(|(i, &(lat, lon))| Threat::new(format!("T{}", i + 1), lat, lon))
        .collect()
}

fn scenario() -> Scenario {
    Scenario::load(format!(
        "{}/scenarios/ws1-sangabriel.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("scenario")
}

#[test]
fn corridor_masking_fields_equal_the_whole_area_fields_on_ws1() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let sc = scenario();
    let dem = dem::open_with(
        sc.dem_path(&data),
        &OpenOptions {
            crs: sc.crs().expect("crs"),
            ..OpenOptions::default()
        },
    )
    .expect("dem");
    let params = sc.terrain_params();
    let whole = Terrain::from_dem(&dem, &params, &mut NoProgress).expect("terrain");
    // The three ridge threats, and one out of range of both corridors (500 m range, south of
    // upper-canyon's corridor and east of lower-canyon's) whose field over them is empty.
    let mut ts = threats();
    ts.push(Threat {
        range_m: 500.0,
        ..Threat::new("far", 34.258, -118.13)
    });
    let sites: Vec<_> = ts.iter().map(|t| t.site(&whole).expect("site")).collect();
    let p = SweepParams::default();
    let reference = Masking::compute(&whole, &sites, &p, &mut NoProgress).expect("masking");
    let vp = ValleyParams {
        method: thalweg::valley::Method::Curvature,
        ..ValleyParams::deserialize(toml::Value::Table(sc.valley.clone())).expect("valley")
    };
    for pair in &sc.pairs {
        let k = corridor::first(
            &dem,
            &params,
            (pair.start.lat, pair.start.lon),
            (pair.goal.lat, pair.goal.lon),
            &CorridorParams::default(),
            &vp,
            &sc.weights,
            GuideParams::default().block_m,
        )
        .expect("corridor");
        assert!(k.window.cells() < whole.width() * whole.height());
        let t = Terrain::from_dem_window(&dem, &params, k.window, &mut NoProgress).expect("window");
        let m = window::corridor_masking(&dem, &params, &t, &ts, &p, &mut NoProgress)
            .expect("corridor masking");
        assert_eq!(m.len(), 4);
        let cell = t.cell_size();
        let (dx, dy) = (
            k.window.c0 as f64 * cell,
            (whole.height() - k.window.r1) as f64 * cell,
        );
        let mut outside = 0;
        for (f, g) in m.fields().iter().zip(reference.fields()) {
            assert_eq!(f.grid_size(), (t.width(), t.height()));
            // The site moved into the corridor's coordinates, the same eye.
            assert!((f.site().x + dx - g.site().x).abs() < 1e-6);
            assert!((f.site().y + dy - g.site().y).abs() < 1e-6);
            assert_eq!(f.site().eye_m.to_bits(), g.site().eye_m.to_bits());
            outside += usize::from(!t.contains(f.site().x, f.site().y));
            let mut finite = 0usize;
            for r in 0..t.height() {
                for c in 0..t.width() {
                    let (a, b) = (f.at_cell(c, r), g.at_cell(c + k.window.c0, r + k.window.r0));
                    assert_eq!(
                        a.to_bits(),
                        b.to_bits(),
                        "{}: {} at corridor cell {c},{r}: {a} vs {b}",
                        pair.name,
                        f.site().name
                    );
                    finite += usize::from(a.is_finite());
                }
            }
            // Every corridor cell is within the ridge threats' 30 km, none within the far one's.
            if f.site().name == "far" {
                assert_eq!(finite, 0, "{}", pair.name);
            } else {
                assert_eq!(finite, t.width() * t.height(), "{}", pair.name);
            }
        }
        // Threats outside the corridor are part of the case (the third lies west of
        // upper-canyon's corridor, the first east of lower-canyon's).
        assert!(
            outside >= 1,
            "{}: every threat inside the corridor",
            pair.name
        );
        eprintln!(
            "{}: corridor {}x{} of {}x{} cells, {outside} of 4 threats outside it: fields equal bit for bit",
            pair.name,
            t.width(),
            t.height(),
            whole.width(),
            whole.height()
        );
    }
}

/// `thalweg plan` on the ws1 DEM (whole file, no crop) with the three ridge threats; returns
/// the GeoJSON route feature and stderr.
fn plan(
    dem: &std::path::Path,
    from: &str,
    to: &str,
    extra: &[&str],
) -> (serde_json::Value, String) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("route.geojson");
    let mut cmd = common::thalweg();
    cmd.arg("plan")
        .arg(dem)
        .args(["--from", from, "--to", to, "--no-cache", "-o"])
        .arg(&out);
    for &(lat, lon) in &THREE {
        cmd.arg("--threat").arg(format!("{lat},{lon}"));
    }
    let o = cmd.args(extra).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "plan {extra:?} failed: {err}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    (v["features"][0].clone(), err)
}

#[test]
fn plan_with_threats_in_a_corridor_gives_the_whole_area_route_on_ws1() {
    let Some(dem) = common::dem("sangabriel_bigtujunga_srtm30m_utm11.tif") else {
        return;
    };
    let sc = scenario();
    for pair in &sc.pairs {
        let from = format!("{},{}", pair.start.lat, pair.start.lon);
        let to = format!("{},{}", pair.goal.lat, pair.goal.lon);
        // The fixed-ε first search (`fast`) is corridor-independent by construction (the
        // balanced improvement budget scales with the workspace's cells): the same route.
        let (a, err_a) = plan(&dem, &from, &to, &["--quality", "fast"]);
        let (b, err_b) = plan(&dem, &from, &to, &["--quality", "fast", "--no-corridor"]);
        // Planned in a corridor: a workspace of fewer cells (the memory note names them).
        let cells = |err: &str| -> u64 {
            let at = err.find(" workspace cells").expect("memory note");
            let head = &err[..at];
            head[head.rfind(' ').unwrap() + 1..].parse().unwrap()
        };
        assert!(
            cells(&err_a) * 2 < cells(&err_b),
            "{}: not planned in a corridor: {err_a}",
            pair.name
        );
        let (ca, cb) = (
            a["geometry"]["coordinates"].as_array().unwrap(),
            b["geometry"]["coordinates"].as_array().unwrap(),
        );
        assert_eq!(ca.len(), cb.len(), "{}: route samples", pair.name);
        for (p, q) in ca.iter().zip(cb) {
            for k in 0..3 {
                let (x, y) = (p[k].as_f64().unwrap(), q[k].as_f64().unwrap());
                assert!((x - y).abs() < 1e-6, "{}: {p} vs {q}", pair.name);
            }
        }
        let exposed = |f: &serde_json::Value| {
            f["properties"]["exposure"]["total"]["exposed_length_m"]
                .as_f64()
                .unwrap()
        };
        let (ea, eb) = (exposed(&a), exposed(&b));
        assert!(ea > 100.0, "{}: the threats see the route", pair.name);
        assert!((ea - eb).abs() <= 1e-6 * eb, "{}: {ea} vs {eb}", pair.name);
        // The default quality: its improvement budget differs with the workspace's size, so
        // the route may differ; the stated tolerance is 5 % of the exposure and 2 % of the
        // length (measured: the same route on both pairs, docs/MASKING.md).
        let (c, _) = plan(&dem, &from, &to, &[]);
        let (d, _) = plan(&dem, &from, &to, &["--no-corridor"]);
        let len = |f: &serde_json::Value| f["properties"]["length_m"].as_f64().unwrap();
        let (ec, ed) = (exposed(&c), exposed(&d));
        assert!(
            (ec - ed).abs() <= 0.05 * ed.max(100.0),
            "{}: exposure {ec} vs {ed}",
            pair.name
        );
        assert!(
            (len(&c) - len(&d)).abs() <= 0.02 * len(&d),
            "{}: length",
            pair.name
        );
        eprintln!(
            "{}: fast: same route ({} samples, exposed {ea:.0} m); balanced: exposed {ec:.0} vs {ed:.0} m, {:.0} vs {:.0} m long",
            pair.name,
            ca.len(),
            len(&c),
            len(&d)
        );
    }
}

#[test]
fn a_threat_outside_the_dem_is_refused_before_planning() {
    let Some(dem) = common::dem("sangabriel_bigtujunga_srtm30m_utm11.tif") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let o = common::thalweg()
        .arg("plan")
        .arg(&dem)
        .args([
            "--from",
            "34.30642,-118.16110",
            "--to",
            "34.30745,-118.10863",
            "--threat",
            "34.6,-118.2",
            "--no-cache",
            "-o",
        ])
        .arg(dir.path().join("r.geojson"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    // Bad input, as on the whole area (`--no-corridor` gives the same exit code).
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("off the map") && err.contains("T1"), "{err}");
    assert!(!dir.path().join("r.geojson").exists());
}

#[test]
fn masking_fields_come_from_the_cache_on_a_second_plan_and_damage_is_recomputed() {
    let Some(dem) = common::dem("sangabriel_bigtujunga_srtm30m_utm11.tif") else {
        return;
    };
    let cache = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let out = cache.path().join(name);
        let mut cmd = common::thalweg();
        cmd.arg("plan")
            .arg(&dem)
            .args([
                "--from",
                "34.30047,-118.27088",
                "--to",
                "34.28069,-118.22039",
                "--quality",
                "fast",
                "--cache",
            ])
            .arg(cache.path())
            .arg("-o")
            .arg(&out);
        for &(lat, lon) in &THREE {
            cmd.arg("--threat").arg(format!("{lat},{lon}"));
        }
        let o = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(o.status.success(), "{err}");
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        (v["features"][0]["geometry"]["coordinates"].clone(), err)
    };
    let (first, err) = run("a.geojson");
    assert!(!err.contains("from the cache ("), "{err}");
    let masks = cache.path().join("masks");
    let mut entries: Vec<_> = std::fs::read_dir(&masks)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    assert_eq!(entries.len(), 3, "one entry per threat");
    let (second, err) = run("b.geojson");
    assert!(
        err.contains("masking fields of 3 of 3 threats from the cache"),
        "{err}"
    );
    assert_eq!(first, second);
    // A damaged entry is not trusted: recomputed (and stored again), the same route.
    let mut bytes = std::fs::read(&entries[0]).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x01;
    std::fs::write(&entries[0], &bytes).unwrap();
    let (third, err) = run("c.geojson");
    assert!(
        err.contains("masking fields of 2 of 3 threats from the cache"),
        "{err}"
    );
    assert_eq!(first, third);
    let (_, err) = run("d.geojson");
    assert!(err.contains("3 of 3 threats from the cache"), "{err}");
}

/// The ws2 Baltoro tile is geographic, so its workspace is resampled and the conservative
/// envelope is computed per window: the corridor's fields agree with the whole area's only
/// within what the windows' cells differ by (docs/MASKING.md, "Session 9"), measured here.
#[test]
fn corridor_masking_fields_on_a_resampled_dem_agree_with_the_whole_area_within_tolerance() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let sc = Scenario::load(format!(
        "{}/scenarios/ws2-baltoro.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .expect("scenario");
    let dem = dem::open_with(
        sc.dem_path(&data),
        &OpenOptions {
            crs: sc.crs().expect("crs"),
            ..OpenOptions::default()
        },
    )
    .expect("dem");
    let params = sc.terrain_params();
    let whole = Terrain::from_dem(&dem, &params, &mut NoProgress).expect("terrain");
    let vp = ValleyParams {
        method: thalweg::valley::Method::Curvature,
        ..ValleyParams::deserialize(toml::Value::Table(sc.valley.clone())).expect("valley")
    };
    // Two threats, one inside and one outside the first pair's corridor.
    let ts = vec![
        Threat {
            range_m: 15_000.0,
            ..Threat::new("T1", 35.72, 76.30)
        },
        Threat {
            range_m: 20_000.0,
            ..Threat::new("T2", 35.60, 76.25)
        },
    ];
    let sites: Vec<_> = ts.iter().map(|t| t.site(&whole).expect("site")).collect();
    let p = SweepParams::default();
    let reference = Masking::compute(&whole, &sites, &p, &mut NoProgress).expect("masking");
    let pair = &sc.pairs[0];
    let k = corridor::first(
        &dem,
        &params,
        (pair.start.lat, pair.start.lon),
        (pair.goal.lat, pair.goal.lon),
        &CorridorParams::default(),
        &vp,
        &sc.weights,
        GuideParams::default().block_m,
    )
    .expect("corridor");
    let t = Terrain::from_dem_window(&dem, &params, k.window, &mut NoProgress).expect("window");
    let m = window::corridor_masking(&dem, &params, &t, &ts, &p, &mut NoProgress)
        .expect("corridor masking");
    let (mut cells, mut equal, mut verdicts, mut low, mut worst_low) = (0usize, 0, 0, 0, 0f64);
    for (f, g) in m.fields().iter().zip(reference.fields()) {
        for r in 0..t.height() {
            for c in 0..t.width() {
                let (a, b) = (f.at_cell(c, r), g.at_cell(c + k.window.c0, r + k.window.r0));
                let ground = f64::from(*whole.elevation().at(c + k.window.c0, r + k.window.r0));
                if !b.is_finite() || !ground.is_finite() {
                    assert_eq!(a.is_finite(), b.is_finite(), "range differs at {c},{r}");
                    continue;
                }
                cells += 1;
                equal += usize::from(a.to_bits() == b.to_bits());
                // The verdict at 50 m above the ground.
                let z = ground + 50.0;
                verdicts += usize::from((z >= f64::from(a)) == (z >= f64::from(b)));
                if f64::from(b) - ground <= 300.0 {
                    low += 1;
                    worst_low = worst_low.max(f64::from((a - b).abs()));
                }
            }
        }
    }
    let raise = whole.envelope.max_raise_m.max(t.envelope.max_raise_m);
    eprintln!(
        "ws2 {}: {cells} cells in range, {equal} equal bit for bit ({:.3} %), verdict at 50 m AGL equal on {:.4} %, low band ({low} cells) worst {worst_low:.2} m; envelope raise {raise:.2} m",
        pair.name,
        100.0 * equal as f64 / cells as f64,
        100.0 * verdicts as f64 / cells as f64
    );
    // Measured: every cell equal bit for bit (the windows' cells differ only where no sight
    // line to the corridor passes); the stated tolerance leaves room for DEMs where they do.
    assert!(cells > 100_000);
    assert!(verdicts as f64 >= 0.9999 * cells as f64);
    assert!(equal as f64 >= 0.999 * cells as f64);
}

#[test]
fn avoid_detection_with_a_seen_endpoint_is_refused_without_growing_the_corridor() {
    let Some(dem) = common::dem("sangabriel_bigtujunga_srtm30m_utm11.tif") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &[&str]| {
        let o = common::thalweg()
            .arg("plan")
            .arg(&dem)
            .args([
                "--from",
                "34.30047,-118.27088",
                "--to",
                "34.28069,-118.22039",
                "--threat",
                "34.2873,-118.2586",
                "--avoid-detection",
                "--no-cache",
                "-o",
            ])
            .arg(dir.path().join("r.geojson"))
            .args(extra)
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).to_string(),
        )
    };
    let (code, err) = run(&[]);
    let (whole_code, whole_err) = run(&["--no-corridor"]);
    let why = "detection cannot be avoided: the start is seen by T1";
    assert!(
        err.contains(why) && whole_err.contains(why),
        "{err}\n{whole_err}"
    );
    assert_eq!(code, whole_code);
    assert!(!err.contains("growing it"), "{err}");
    assert!(!dir.path().join("r.geojson").exists());
}
