//! Line of sight and masking fields: the sweep against the brute-force oracle on every cell of
//! small grids, on a real tile at a fixed height above ground, the viewshed command.

use thalweg::grid::Grid;
use thalweg::progress::NoProgress;
use thalweg::terrain::synthetic::{self, SyntheticParams};
use thalweg::terrain::{Terrain, TerrainParams};
use thalweg::visibility::{Masking, MaskingField, Refraction, Site, SweepParams, los};

use super::common;

/// Per-cell comparison of a field with the oracle.
#[derive(Debug, Default)]
struct Compare {
    cells: usize,
    /// Cells with an oracle mask at most 300 m above the ground (the low-flight band).
    low: usize,
    /// Of those, cells where the field is more than 1 m above the oracle (would call seen
    /// points hidden).
    above: usize,
    /// Of those, cells where the field is more than 1 m below the oracle (conservative error).
    below: usize,
    /// Largest field − oracle (m) over those.
    worst_above_m: f64,
    /// Largest field − oracle (m) anywhere (deep shadows: slope differences near the eye,
    /// amplified by distance).
    worst_above_any_m: f64,
    /// Fixed-AGL agreement: cells where field and oracle agree on "seen at ground + agl".
    agree: usize,
    /// Oracle seen, field hidden at that AGL.
    false_hidden: usize,
    /// Oracle hidden, field seen.
    false_seen: usize,
}

fn compare(t: &Terrain, f: &MaskingField, agl: f64, stride: usize) -> Compare {
    let site = f.site();
    let mut c = Compare::default();
    for r in (0..t.height()).step_by(stride) {
        for col in (0..t.width()).step_by(stride) {
            let g = f64::from(*t.elevation().at(col, r));
            if !g.is_finite() {
                continue;
            }
            let (x, y) = t.cell_center(col, r);
            if site.distance(x, y) > site.range_m {
                continue;
            }
            let o = los::mask_altitude(t, site, f.refraction(), x, y).max(g);
            let v = f64::from(f.at_cell(col, r));
            c.cells += 1;
            c.worst_above_any_m = c.worst_above_any_m.max(v - o);
            if o <= g + 300.0 {
                c.low += 1;
                if v > o + 1.0 {
                    c.above += 1;
                }
                if v < o - 1.0 {
                    c.below += 1;
                }
                c.worst_above_m = c.worst_above_m.max(v - o);
            }
            let z = g + agl;
            let (so, sf) = (z >= o, z >= v);
            match (so, sf) {
                (true, false) => c.false_hidden += 1,
                (false, true) => c.false_seen += 1,
                _ => c.agree += 1,
            }
        }
    }
    c
}

fn eroded(seed: u64) -> Terrain {
    synthetic::generate(&SyntheticParams {
        width: 72,
        height: 64,
        seed,
        ..SyntheticParams::default()
    })
    .unwrap()
}

#[test]
fn sweep_agrees_with_the_oracle_on_every_cell_of_small_grids() {
    for seed in [1, 2, 3] {
        let t = eroded(seed);
        let (w, h) = t.extent();
        for (i, &(fx, fy, hag)) in [(0.5, 0.5, 10.0), (0.2, 0.7, 30.0), (0.9, 0.1, 2.0)]
            .iter()
            .enumerate()
        {
            let site = Site::new(&t, "o", fx * w, fy * h, hag, 1e6, 1.0).unwrap();
            let f = MaskingField::compute(&t, &site, &SweepParams::default()).unwrap();
            let c = compare(&t, &f, 50.0, 1);
            assert_eq!(c.cells, t.width() * t.height(), "every cell compared");
            let agree = c.agree as f64 / c.cells as f64;
            let above = c.above as f64 / c.low.max(1) as f64;
            eprintln!("seed {seed} site {i}: {c:?} agree {agree:.4}");
            assert!(agree >= 0.98, "seed {seed} site {i}: agreement {agree}");
            assert!(
                above <= 0.08,
                "seed {seed} site {i}: {above} above the oracle"
            );
        }
    }
}

#[test]
fn field_is_exact_on_analytic_walls() {
    // A straight wall perpendicular to x: every ray crosses it on a column line, so the sweep
    // sees exactly the oracle's maximum, and flat ground before the wall is seen.
    let t = Terrain::from_fn(80, 40, 25.0, "wall", |x, _| {
        if x > 1200.0 && x < 1300.0 { 150.0 } else { 0.0 }
    })
    .unwrap();
    let site = Site::new(&t, "o", 300.0, 500.0, 10.0, 1e5, 1.0).unwrap();
    let f = MaskingField::compute(
        &t,
        &site,
        &SweepParams {
            refraction: Refraction::FLAT,
            ..SweepParams::default()
        },
    )
    .unwrap();
    let c = compare(&t, &f, 20.0, 1);
    assert_eq!(c.false_hidden, 0, "{c:?}");
    assert!(c.agree as f64 / c.cells as f64 > 0.99, "{c:?}");
    assert!(f.sees(900.0, 500.0, 0.5));
    assert!(!f.sees(1900.0, 500.0, 100.0));
}

#[test]
fn fields_are_identical_for_any_thread_count() {
    let t = eroded(4);
    let (w, h) = t.extent();
    let sites: Vec<Site> = [(0.3, 0.3), (0.7, 0.6), (0.5, 0.9)]
        .iter()
        .map(|&(a, b)| Site::new(&t, "o", a * w, b * h, 10.0, 2500.0, 1.0).unwrap())
        .collect();
    let run = |threads: usize| -> Grid<f32> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            Masking::compute(&t, &sites, &SweepParams::default(), &mut NoProgress)
                .unwrap()
                .combined(&t)
        })
    };
    let a = run(1);
    let b = run(3);
    assert!(
        a.data()
            .iter()
            .zip(b.data())
            .all(|(x, y)| x.to_bits() == y.to_bits())
    );
}

#[test]
fn lookups_rarely_call_oracle_seen_points_hidden() {
    // Random points within range: the lookup may err towards "seen", but calls an
    // oracle-seen point hidden only rarely (and then close to the mask altitude).
    let t = eroded(5);
    let (w, h) = t.extent();
    let site = Site::new(&t, "o", 0.4 * w, 0.5 * h, 10.0, 1e6, 1.0).unwrap();
    let f = MaskingField::compute(&t, &site, &SweepParams::default()).unwrap();
    let mut state = 12345u64;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut n, mut bad) = (0, 0);
    for _ in 0..3000 {
        let (x, y) = (next() * w, next() * h);
        let Some(g) = t.elevation_at(x, y) else {
            continue;
        };
        let z = g + 5.0 + 200.0 * next();
        n += 1;
        let o = los::sees(&t, &site, f.refraction(), x, y, z);
        if o && !f.sees(x, y, z) {
            bad += 1;
        }
    }
    eprintln!("{bad} of {n} oracle-seen points called hidden");
    assert!((bad as f64) < 0.01 * n as f64, "{bad} of {n}");
}

/// The real-tile agreement at a fixed height above ground (every second cell in each direction
/// within 20 km of a threat on a ridge of S33W070).
#[test]
fn real_tile_agreement_at_fixed_agl() {
    let Some(path) = common::dem("S33W070.hgt") else {
        return;
    };
    let dem = thalweg::dem::open(&path).unwrap();
    let t = Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress).unwrap();
    let (x, y) = t.from_latlon(-32.65, -69.85).unwrap();
    let site = Site::new(&t, "ridge", x, y, 10.0, 20_000.0, 1.0).unwrap();
    let f = MaskingField::compute(&t, &site, &SweepParams::default()).unwrap();
    for agl in [50.0, 150.0] {
        let c = compare(&t, &f, agl, 2);
        let agree = c.agree as f64 / c.cells as f64;
        eprintln!("S33W070 agl {agl}: {c:?} agreement {agree:.4}");
        assert!(agree >= 0.99, "agreement {agree} at {agl} m AGL: {c:?}");
    }
}

#[test]
fn viewshed_command_writes_raster_and_png() {
    let dir = tempfile::tempdir().unwrap();
    let dem = dir.path().join("d.asc");
    // A ridge at x = 2 km across a 5 x 3 km plain, 50 m cells.
    let mut text = String::from(
        "ncols 100\nnrows 60\nxllcorner 500000\nyllcorner 4000000\ncellsize 50\nNODATA_value -9999\n",
    );
    for _r in 0..60 {
        let row: Vec<String> = (0..100)
            .map(|c| {
                let x = c as f64 * 50.0 + 25.0;
                format!("{:.1}", 100.0 + 300.0 * (-(x - 2000.0).powi(2) / 2e4).exp())
            })
            .collect();
        text.push_str(&row.join(" "));
        text.push('\n');
    }
    std::fs::write(&dem, text).unwrap();
    std::fs::write(
        dir.path().join("d.prj"),
        "PROJCS[\"WGS 84 / UTM zone 33N\",AUTHORITY[\"EPSG\",\"32633\"]]",
    )
    .unwrap();
    let tif = dir.path().join("m.tif");
    let png = dir.path().join("m.png");
    let out = common::thalweg()
        .args([
            "viewshed",
            dem.to_str().unwrap(),
            "--crs",
            "EPSG:32633",
            "--threat",
        ])
        .arg(latlon_of(&dem, 500.0, 1500.0))
        .args([
            "--raster",
            tif.to_str().unwrap(),
            "--png",
            png.to_str().unwrap(),
            "--quiet",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let back = thalweg::dem::open(&tif).unwrap();
    assert_eq!((back.elevation.width(), back.elevation.height()), (100, 60));
    // West of the ridge the ground is seen (mask = ground), far east it is shadowed.
    let west = *back.elevation.at(20, 30);
    let east = *back.elevation.at(80, 30);
    assert!((west - 100.0).abs() < 1.0, "{west}");
    assert!(east > 300.0, "{east}");
    assert!(std::fs::metadata(&png).unwrap().len() > 100);
    // Bad threat: clear message, exit code 2.
    let out = common::thalweg()
        .args([
            "viewshed",
            dem.to_str().unwrap(),
            "--crs",
            "EPSG:32633",
            "--threat",
            "0,0",
        ])
        .args(["--raster", tif.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("off the map"));
}

/// `LAT,LON` of workspace point `(x, y)` of the DEM at `path` (UTM 33N test raster).
fn latlon_of(path: &std::path::Path, x: f64, y: f64) -> String {
    let dem = thalweg::dem::open_with(
        path,
        &thalweg::dem::OpenOptions {
            crs: Some(thalweg::grid::Crs::parse("EPSG:32633").unwrap()),
            ..Default::default()
        },
    )
    .unwrap();
    let t = Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress).unwrap();
    let (lat, lon) = t.to_latlon(x, y).unwrap();
    format!("{lat},{lon}")
}
