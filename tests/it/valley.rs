//! Valley detection: analytic surfaces with known valley lines, bad input, real DEMs.

use thalweg::grid::{Crs, Grid};
use thalweg::progress::{NoProgress, NoteCollector};
use thalweg::terrain::{Terrain, TerrainParams};
use thalweg::valley::curvature::CurvatureParams;
use thalweg::valley::detect::detect_mask;
use thalweg::valley::flow::FlowParams;
use thalweg::valley::obstruction::{ObstructionParams, obstructed_both_sides};
use thalweg::valley::{Method, ValleyError, ValleyMap, ValleyParams, agreement, detect};

const CS: f64 = 30.0;
const W: usize = 150;
const H: usize = 120;

fn params(method: Method) -> ValleyParams {
    ValleyParams {
        method,
        curvature: CurvatureParams {
            sigma_m: 150.0,
            min_curvature_per_m: 1e-4,
        },
        obstruction: ObstructionParams {
            clearance_m: 30.0,
            radius_m: 1500.0,
            ..ObstructionParams::default()
        },
        flow: FlowParams { min_area_km2: 0.5 },
        ..ValleyParams::default()
    }
}

const DETECTORS: [Method; 3] = [Method::Curvature, Method::Obstruction, Method::Flow];

fn surface(name: &str, f: impl Fn(f64, f64) -> f64) -> Terrain {
    Terrain::from_fn(W, H, CS, name, f).unwrap()
}

/// Cells crossed by a true valley line, sampled every third of a cell, away from the border.
fn line_cells(t: &Terrain, p0: (f64, f64), p1: (f64, f64), margin: usize) -> Vec<(usize, usize)> {
    let len = ((p1.0 - p0.0).powi(2) + (p1.1 - p0.1).powi(2)).sqrt();
    let n = (len / (CS / 3.0)).ceil() as usize;
    let mut cells: Vec<(usize, usize)> = (0..=n)
        .filter_map(|k| {
            let s = k as f64 / n as f64;
            t.cell_of(p0.0 + s * (p1.0 - p0.0), p0.1 + s * (p1.1 - p0.1))
        })
        .filter(|&(c, r)| c >= margin && r >= margin && c + margin < W && r + margin < H)
        .collect();
    cells.dedup();
    cells
}

/// Share of `line` cells with a valley cell in their 3x3 neighbourhood.
fn recall(mask: &Grid<bool>, line: &[(usize, usize)]) -> f64 {
    let hit = line
        .iter()
        .filter(|&&(c, r)| {
            (-1..=1).any(|dr| {
                (-1..=1).any(|dc| {
                    mask.get(c as isize + dc, r as isize + dr)
                        .copied()
                        .unwrap_or(false)
                })
            })
        })
        .count();
    hit as f64 / line.len() as f64
}

/// Valley cells farther than `tol` cells (Euclidean) from the line `dist(x, y) = 0`.
fn far_from(t: &Terrain, mask: &Grid<bool>, tol: f64, dist: impl Fn(f64, f64) -> f64) -> usize {
    (0..mask.len())
        .filter(|&i| mask.data()[i])
        .filter(|&i| {
            let (c, r) = mask.col_row(i);
            let (x, y) = t.cell_center(c, r);
            dist(x, y) > tol * CS
        })
        .count()
}

/// Longest run of valley cells along the two outermost rings, parallel to the border.
fn longest_border_run(mask: &Grid<bool>) -> usize {
    let (w, h) = (mask.width(), mask.height());
    let mut best = 0;
    let mut run = |cells: &mut dyn Iterator<Item = bool>| {
        let mut cur = 0;
        for v in cells {
            cur = if v { cur + 1 } else { 0 };
            best = best.max(cur);
        }
    };
    for k in 0..2 {
        run(&mut (0..w).map(|c| *mask.at(c, k)));
        run(&mut (0..w).map(|c| *mask.at(c, h - 1 - k)));
        run(&mut (0..h).map(|r| *mask.at(k, r)));
        run(&mut (0..h).map(|r| *mask.at(w - 1 - k, r)));
    }
    best
}

fn check_line_valley(t: &Terrain, line: &[(usize, usize)], dist: impl Fn(f64, f64) -> f64) {
    for m in DETECTORS {
        let d = detect_mask(t, &params(m), &mut NoProgress).unwrap();
        let rc = recall(&d.mask, line);
        let far = far_from(t, &d.mask, 2.0, &dist);
        eprintln!(
            "{} {:?}: {} cells, recall {rc:.3}, {far} beyond 2 cells",
            t.name,
            m,
            d.count()
        );
        assert!(rc >= 0.95, "{} {m:?}: recall {rc}", t.name);
        assert_eq!(far, 0, "{} {m:?}: {far} valley cells off the line", t.name);
        assert!(
            longest_border_run(&d.mask) < 3,
            "{} {m:?}: border line",
            t.name
        );
    }
}

#[test]
fn v_valley_found_by_every_detector() {
    // Bottom between columns 74 and 75 (a tie), draining south.
    let x0 = 2250.0;
    let t = surface("v", |x, y| 1000.0 + 0.3 * (x - x0).abs() + 0.05 * y);
    let line = line_cells(&t, (x0 + 1.0, 0.0), (x0 + 1.0, H as f64 * CS), 6);
    check_line_valley(&t, &line, |x, _| (x - x0).abs());
}

#[test]
fn oblique_v_valley() {
    // A valley line at 30° east of north through the centre, sloping down to the south-west.
    let (cx, cy) = (W as f64 * CS / 2.0, H as f64 * CS / 2.0);
    let a = 30f64.to_radians();
    let across = move |x: f64, y: f64| ((x - cx) * a.cos() - (y - cy) * a.sin()).abs();
    let along = move |x: f64, y: f64| (x - cx) * a.sin() + (y - cy) * a.cos();
    let t = surface("oblique", |x, y| {
        1500.0 + 0.3 * across(x, y) + 0.05 * along(x, y)
    });
    let l = 2000.0;
    let line = line_cells(
        &t,
        (cx - l * a.sin(), cy - l * a.cos()),
        (cx + l * a.sin(), cy + l * a.cos()),
        6,
    );
    assert!(line.len() > 100);
    check_line_valley(&t, &line, across);
}

#[test]
fn u_valley_found_by_every_detector() {
    // Rounded floor (hyperbolic cross-section, 150 m floor scale), draining south.
    let x0 = 2265.0;
    let t = surface("u", |x, y| {
        1000.0 + 0.4 * ((x - x0).powi(2) + 150.0f64.powi(2)).sqrt() + 0.03 * y
    });
    let line = line_cells(&t, (x0, 0.0), (x0, H as f64 * CS), 6);
    check_line_valley(&t, &line, |x, _| (x - x0).abs());
}

#[test]
fn two_valleys_with_a_saddle() {
    // One valley line, a saddle at its middle: a valley draining north and one draining south.
    let (x0, y0) = (2265.0, 1815.0);
    let t = surface("saddle", |x, y| {
        1000.0 + 0.3 * (x - x0).abs() - 0.05 * (y - y0).abs()
    });
    let line = line_cells(&t, (x0, 0.0), (x0, H as f64 * CS), 6);
    // Flow has no thalweg at the divide (nothing drains there yet): check the two detectors of
    // the paper on the whole line, and flow away from the saddle.
    for m in [Method::Curvature, Method::Obstruction] {
        let d = detect_mask(&t, &params(m), &mut NoProgress).unwrap();
        let rc = recall(&d.mask, &line);
        assert!(rc >= 0.95, "saddle {m:?}: recall {rc}");
        assert_eq!(
            far_from(&t, &d.mask, 2.0, |x, _| (x - x0).abs()),
            0,
            "{m:?}"
        );
        assert!(longest_border_run(&d.mask) < 3);
    }
    let d = detect_mask(&t, &params(Method::Flow), &mut NoProgress).unwrap();
    let away: Vec<_> = line
        .iter()
        .copied()
        .filter(|&(c, r)| {
            let (_, y) = t.cell_center(c, r);
            (y - y0).abs() > 600.0
        })
        .collect();
    assert!(recall(&d.mask, &away) >= 0.95);
    assert_eq!(far_from(&t, &d.mask, 2.0, |x, _| (x - x0).abs()), 0);
}

#[test]
fn no_valleys_on_a_plane_or_a_ridge() {
    let plane = surface("plane", |x, y| 1000.0 + 0.1 * x + 0.05 * y);
    for m in DETECTORS {
        let d = detect_mask(&plane, &params(m), &mut NoProgress).unwrap();
        assert_eq!(d.count(), 0, "plane {m:?}");
    }
    let x0 = 2265.0;
    let ridge = surface("ridge", |x, y| 2000.0 - 0.3 * (x - x0).abs() + 0.05 * y);
    for m in DETECTORS {
        let d = detect_mask(&ridge, &params(m), &mut NoProgress).unwrap();
        let near = d.count() - far_from(&ridge, &d.mask, 2.0, |x, _| (x - x0).abs());
        assert_eq!(near, 0, "ridge {m:?}: {near} valley cells on the ridge");
        // The flanks are planes: nothing there either (flow lines stay below the threshold).
        assert_eq!(d.count(), 0, "ridge {m:?}");
    }
}

#[test]
fn nodata_cells_are_never_valley_cells() {
    let x0 = 2250.0;
    let mut g = surface("v", |x, y| 1000.0 + 0.3 * (x - x0).abs() + 0.05 * y)
        .elevation()
        .clone();
    // A void across the valley floor and one on a flank.
    for r in 50..60 {
        for c in 70..80 {
            *g.at_mut(c, r) = f32::NAN;
        }
        for c in 120..130 {
            *g.at_mut(c, r) = f32::NAN;
        }
    }
    let t = Terrain::from_grid(g, CS, 500_000.0, 0.0, Crs::utm(31, true).unwrap(), "void").unwrap();
    for m in DETECTORS.into_iter().chain([Method::Combined]) {
        let vm = detect(&t, &params(m), &mut NoProgress).unwrap();
        assert!(vm.has_valleys(), "{m:?}");
        for (i, &z) in t.elevation().data().iter().enumerate() {
            assert!(!(z.is_nan() && vm.mask().data()[i]), "{m:?}: void cell {i}");
        }
    }
}

#[test]
fn bad_parameters_are_clear_errors() {
    let t = surface("plane", |x, _| x * 0.1);
    let bad = |p: ValleyParams| detect(&t, &p, &mut NoProgress).unwrap_err();
    let mut p = params(Method::Curvature);
    p.curvature.sigma_m = 0.0;
    assert!(matches!(bad(p), ValleyError::InvalidParameter(m) if m.contains("sigma")));
    let mut p = params(Method::Obstruction);
    p.obstruction.radius_m = 1e6;
    assert!(
        matches!(bad(p), ValleyError::InvalidParameter(m) if m.contains("larger than the map"))
    );
    let mut p = params(Method::Obstruction);
    p.obstruction.headings = 0;
    assert!(matches!(bad(p), ValleyError::InvalidParameter(m) if m.contains("heading")));
    let mut p = params(Method::Flow);
    p.flow.min_area_km2 = -1.0;
    assert!(matches!(bad(p), ValleyError::InvalidParameter(m) if m.contains("km")));
}

#[test]
fn flat_and_all_nodata_maps_give_empty_sets_with_a_note() {
    let flat = surface("flat", |_, _| 412.0);
    let mut notes = NoteCollector::default();
    let vm = detect(&flat, &params(Method::Combined), &mut notes).unwrap();
    assert!(vm.is_empty() && vm.nearest(10.0, 10.0).is_none());
    assert!(!notes.notes.is_empty());
    // A single valid cell in a sea of nodata (an all-nodata terrain cannot be built).
    let mut g = Grid::new(20, 20, f32::NAN);
    *g.at_mut(3, 3) = 10.0;
    let t = Terrain::from_grid(g, CS, 500_000.0, 0.0, Crs::utm(31, true).unwrap(), "nan").unwrap();
    for m in DETECTORS {
        let mut p = params(m);
        p.obstruction.radius_m = 300.0;
        let mut notes = NoteCollector::default();
        let vm = detect(&t, &p, &mut notes).unwrap();
        assert!(vm.is_empty(), "{m:?}");
        assert!(!notes.notes.is_empty(), "{m:?}");
    }
}

#[test]
fn planner_single_heading_test_matches_the_map() {
    let x0 = 2265.0;
    let t = surface("v", |x, y| 1000.0 + 0.3 * (x - x0).abs() + 0.05 * y);
    let p = params(Method::Obstruction).obstruction;
    let (x, y) = (x0, 1815.0);
    let z = t.elevation_at(x, y).unwrap() + p.clearance_m;
    assert!(obstructed_both_sides(&t, x, y, z, 0.0, &p));
    assert!(obstructed_both_sides(&t, x, y, z, 20f64.to_radians(), &p));
    assert!(!obstructed_both_sides(&t, x, y, z, 90f64.to_radians(), &p));
    // On a flank the downhill side is open.
    let z = t.elevation_at(x + 1200.0, y).unwrap() + p.clearance_m;
    assert!(!obstructed_both_sides(&t, x + 1200.0, y, z, 0.0, &p));
}

#[test]
fn valley_map_queries_are_consistent() {
    let x0 = 2250.0;
    let t = surface("v", |x, y| 1000.0 + 0.3 * (x - x0).abs() + 0.05 * y);
    let vm = detect(&t, &params(Method::Curvature), &mut NoProgress).unwrap();
    for &(x, y) in &[
        (100.0, 100.0),
        (2250.0, 1800.0),
        (4000.0, 3000.0),
        (-50.0, 99.0),
    ] {
        let (_, d) = vm.nearest(x, y).unwrap();
        let brute = vm
            .points()
            .iter()
            .map(|p| ((p[0] - x).powi(2) + (p[1] - y).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min);
        assert!((d - brute).abs() < 1e-9);
        if t.contains(x, y) {
            // The bilinear EDT is within a cell diagonal of the exact distance.
            assert!((vm.distance_at(x, y) - d).abs() <= CS * 1.5, "{x} {y}");
        }
    }
    let latlon = vm.points_latlon(&t).unwrap();
    assert_eq!(latlon.len(), vm.len());
    assert!(
        latlon
            .iter()
            .all(|p| p[0].abs() < 1.0 && (p[1] - 3.0).abs() < 1.0)
    );
}

/// A real DEM as a workspace: through `Terrain::from_dem` when this build can (projected
/// rasters), else, for SRTM `.hgt` tiles, an approximate metric workspace (the grid treated
/// as square cells of the tile's mean spacing at its latitude; the integrator switches to
/// the real reprojection). `None` (with the reason printed) when neither works.
pub fn real_terrain(name: &str) -> Option<Terrain> {
    let path = crate::it::common::dem(name)?;
    // The Zurich tile carries no CRS (PROVENANCE.md): it is Swiss LV03.
    let crs = name
        .starts_with("zurich")
        .then(|| Crs::from_epsg(21781).unwrap());
    let dem = thalweg::dem::open_with(
        &path,
        &thalweg::dem::OpenOptions {
            crs,
            ..Default::default()
        },
    )
    .unwrap_or_else(|e| panic!("{name}: {e}"));
    Some(
        Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress)
            .unwrap_or_else(|e| panic!("{name}: {e}")),
    )
}

/// The library defaults, which the real-DEM checks and the table use.
fn real_params(method: Method) -> ValleyParams {
    ValleyParams {
        method,
        ..ValleyParams::default()
    }
}

fn check_real(t: &Terrain) {
    let det = |m: Method| detect(t, &real_params(m), &mut NoProgress).unwrap();
    let flow = det(Method::Flow);
    let valid = t.elevation().map(|z| z.is_finite());
    assert!(flow.has_valleys());
    for m in [Method::Curvature, Method::Obstruction] {
        let vm: ValleyMap = det(m);
        for (i, &ok) in valid.data().iter().enumerate() {
            assert!(
                ok || !vm.mask().data()[i],
                "{m:?}: nodata cell {i} is a valley"
            );
        }
        assert!(longest_border_run(vm.mask()) < 5, "{m:?} border line");
        let a = agreement(vm.mask(), flow.mask(), 2.0, t.cell_size());
        let rnd = thalweg::valley::random_mask(vm.mask(), &valid, 42);
        let b = agreement(&rnd, flow.mask(), 2.0, t.cell_size());
        eprintln!(
            "{} {m:?}: {} cells vs {} thalweg cells; precision {:.3} recall {:.3} mean {:.0} m | random: precision {:.3} recall {:.3} mean {:.0} m",
            t.name,
            a.detected_cells,
            a.reference_cells,
            a.precision,
            a.recall,
            a.mean_distance_m,
            b.precision,
            b.recall,
            b.mean_distance_m
        );
        // Detected cells lie on or next to thalwegs far more often than chance, and closer.
        // (Recall at equal density is close to chance: both detectors also find the many
        // small valleys that drain less than the flow threshold; see the docs table.)
        assert!(a.precision > 2.0 * b.precision, "{m:?} precision vs chance");
        assert!(
            a.mean_distance_m < 0.7 * b.mean_distance_m,
            "{m:?} distance"
        );
    }
}

#[test]
fn real_andes_detectors_agree_with_thalwegs() {
    let Some(t) = real_terrain("S33W070.hgt") else {
        return;
    };
    assert!(t.elevation().data().iter().any(|z| z.is_nan()));
    check_real(&t);
}

#[test]
fn real_san_gabriel_detectors_agree_with_thalwegs() {
    let Some(t) = real_terrain("sangabriel_bigtujunga_srtm30m_utm11.tif") else {
        return;
    };
    check_real(&t);
}

/// Tiles of low relief, where every detector must still give valleys (docs/VALLEYS.md).
const LOW_RELIEF: [&str; 3] = ["N57E011", "S05W070", "zurich_dhm25_lv03"];

/// The detectors of the agreement table: name, combine weights (curvature, obstruction, flow)
/// and the vote; a single detector is one weight and a vote of 1.
const TABLE_DETECTORS: [(&str, [u32; 3], u32); 6] = [
    ("curvature", [1, 0, 0], 1),
    ("obstruction", [0, 1, 0], 1),
    ("flow", [0, 0, 1], 1),
    ("combined 1-1-1 >=2", [1, 1, 1], 2),
    ("combined 1-1-2 >=2", [1, 1, 2], 2),
    ("combined 1-1-2 >=3", [1, 1, 2], 3),
];

/// The agreement table for the docs: every real DEM this build can open, each detector (and
/// the combinations of [`TABLE_DETECTORS`]) against two references, the D8 flow thalwegs
/// (1 km²) and the geomorphon valley axes (skeleton of the valley and pit forms; L = 1000 m,
/// t = 1°), with a
/// random mask of equal density; then the means over the mountain tiles. Run with
/// `cargo test --release --test tests valley_agreement_table -- --ignored --nocapture`.
#[test]
#[ignore = "prints the agreement table for the docs; slow in debug builds"]
fn valley_agreement_table() {
    use thalweg::valley::detect::combine_weighted;
    use thalweg::valley::geomorphon::{self, GeomorphonParams};
    let Some(dir) = crate::it::common::data_dir() else {
        return;
    };
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| !n.ends_with(".md"))
        .collect();
    names.sort();
    // (detector, reference) -> per mountain tile (precision, recall, f1, mean m, random f1)
    let mut sums: std::collections::BTreeMap<(usize, usize), Vec<[f64; 5]>> = Default::default();
    let mut low_empty: Vec<String> = Vec::new();
    println!(
        "| DEM | detector | reference | cells | ref cells | precision | recall | F1 | mean dist (m) | random precision | random recall | random F1 | circular |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let f1 = |p: f64, r: f64| {
        let v = 2.0 * p * r / (p + r);
        if v.is_finite() { v } else { 0.0 }
    };
    for name in names {
        let Some(t) = real_terrain(&name) else {
            continue;
        };
        let parts: Vec<_> = [Method::Curvature, Method::Obstruction, Method::Flow]
            .iter()
            .map(|&m| detect_mask(&t, &real_params(m), &mut NoProgress).unwrap())
            .collect();
        let valid = t.elevation().map(|z| z.is_finite());
        let refs = [
            ("D8 thalwegs", parts[2].mask.clone()),
            (
                "geomorphon axes",
                geomorphon::reference(&t, &GeomorphonParams::default(), &mut NoProgress).unwrap(),
            ),
        ];
        let low = LOW_RELIEF.contains(&t.name.as_str());
        for (di, (dname, weights, need)) in TABLE_DETECTORS.iter().enumerate() {
            let det = combine_weighted(&parts, weights, *need, 1);
            if low && det.count() == 0 {
                low_empty.push(format!("{} {dname}", t.name));
            }
            let rnd = thalweg::valley::random_mask(&det.mask, &valid, 42);
            for (ri, (rname, reference)) in refs.iter().enumerate() {
                let a = agreement(&det.mask, reference, 2.0, t.cell_size());
                let b = agreement(&rnd, reference, 2.0, t.cell_size());
                let circular = match (ri, weights[2] > 0) {
                    (0, true) if weights[..2].iter().all(|&x| x == 0) => "yes",
                    (0, true) => "partly",
                    _ => "",
                };
                println!(
                    "| {} | {} | {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.0} | {:.3} | {:.3} | {:.3} | {} |",
                    t.name,
                    dname,
                    rname,
                    a.detected_cells,
                    a.reference_cells,
                    a.precision,
                    a.recall,
                    f1(a.precision, a.recall),
                    a.mean_distance_m,
                    b.precision,
                    b.recall,
                    f1(b.precision, b.recall),
                    circular
                );
                if !low {
                    sums.entry((di, ri)).or_default().push([
                        a.precision,
                        a.recall,
                        f1(a.precision, a.recall),
                        a.mean_distance_m,
                        f1(b.precision, b.recall),
                    ]);
                }
            }
        }
    }
    println!();
    println!(
        "| detector | reference | tiles | mean precision | mean recall | mean F1 | min F1 | mean dist (m) | random F1 |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for ((di, ri), rows) in &sums {
        let n = rows.len() as f64;
        let mean = |k: usize| rows.iter().map(|r| r[k]).sum::<f64>() / n;
        let min_f1 = rows.iter().map(|r| r[2]).fold(f64::INFINITY, f64::min);
        println!(
            "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.0} | {:.3} |",
            TABLE_DETECTORS[*di].0,
            ["D8 thalwegs", "geomorphon axes"][*ri],
            rows.len(),
            mean(0),
            mean(1),
            mean(2),
            min_f1,
            mean(3),
            mean(4)
        );
    }
    println!();
    println!("low-relief tiles without valleys: {low_empty:?}");
}

/// Before/after of the valley detector on the scenario pairs: for each scenario, pair and
/// valley planner, the route planned with the paper's curvature detector (the previous
/// default) and with the library default, each measured by route cost (on its own valley map,
/// so not comparable across detectors), length, valley deviation (its own map), the mean
/// distance of the route (resampled every 10 m) to the two independent references (D8
/// thalwegs of 1 km², geomorphon valley forms) and the random-observer seen fraction
/// (`RandomObservers::default()`, docs/MASKING.md); the shortest surface path (`dijkstra`)
/// and the straight line as references. Run with
/// `cargo test --release --test tests detector_route_comparison -- --ignored --nocapture`.
#[test]
#[ignore = "plans every scenario pair with two detectors; minutes in release builds"]
fn detector_route_comparison() {
    use serde::Deserialize;
    use thalweg::metrics::{self, RESAMPLE_M};
    use thalweg::plan::registry;
    use thalweg::valley::geomorphon::{self, GeomorphonParams};
    use thalweg::visibility::exposure::{self, RandomObservers};
    if crate::it::common::data_dir().is_none() {
        return;
    }
    let only = std::env::var("THALWEG_SCENARIOS").unwrap_or_default();
    println!(
        "| scenario | pair | planner | detector | cost | length (m) | valley dev (m) | to D8 (m) | to geomorphon (m) | seen by observers | plan (s) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for file in ["ws1-sangabriel", "ws2-baltoro", "ws3-amazon"] {
        if !only.is_empty() && !only.split(',').any(|s| s == file) {
            continue;
        }
        let (scenario, t) = crate::it::common::scenario_terrain(&format!("{file}.toml")).unwrap();
        let new_p = ValleyParams::deserialize(toml::Value::Table(scenario.valley.clone())).unwrap();
        let old_p = ValleyParams {
            method: Method::Curvature,
            ..new_p
        };
        let d8 = detect(&t, &real_params(Method::Flow), &mut NoProgress).unwrap();
        let geo_mask =
            geomorphon::reference(&t, &GeomorphonParams::default(), &mut NoProgress).unwrap();
        let geo = ValleyMap::from_mask(&t, geo_mask, Grid::new(t.width(), t.height(), 0.0), "geo");
        let maps: Vec<(String, ValleyMap)> = [old_p, new_p]
            .iter()
            .map(|p| {
                let name = if p.method == Method::Combined {
                    format!("combined {:?} {:?}", p.weights(), p.combine)
                } else {
                    p.method.name().to_string()
                };
                (name, detect(&t, p, &mut NoProgress).unwrap())
            })
            .collect();
        for pair in &scenario.pairs {
            let p0 = scenario.problem(pair, &t, &maps[0].1).unwrap();
            let obs = RandomObservers::default()
                .masking(&t, (p0.start.x, p0.start.y), (p0.goal.x, p0.goal.y))
                .unwrap();
            let (a, b) = ((p0.start.x, p0.start.y), (p0.goal.x, p0.goal.y));
            let n = ((b.0 - a.0).hypot(b.1 - a.1) / RESAMPLE_M).ceil() as usize;
            let line: Vec<(f64, f64)> = (0..=n)
                .map(|i| {
                    let u = i as f64 / n as f64;
                    (a.0 + u * (b.0 - a.0), a.1 + u * (b.1 - a.1))
                })
                .collect();
            println!(
                "| {file} | {} | straight line | — | — | {:.0} | — | {:.0} | {:.0} | — | — |",
                pair.name,
                (b.0 - a.0).hypot(b.1 - a.1),
                d8.mean_deviation(line.iter().copied()),
                geo.mean_deviation(line.iter().copied()),
            );
            let runs: Vec<(&str, usize)> = vec![
                ("dijkstra", 0),
                ("hybrid-astar", 0),
                ("hybrid-astar", 1),
                ("dijkstra-valley", 0),
                ("dijkstra-valley", 1),
            ];
            for (name, mi) in runs {
                let (dname, vm) = &maps[mi];
                let p = scenario.problem(pair, &t, vm).unwrap();
                let planner = registry::by_name(name, scenario.planner_params.get(name)).unwrap();
                let t0 = std::time::Instant::now();
                let route = match planner.plan(&p, &mut NoProgress) {
                    Ok(r) => r,
                    Err(e) => {
                        println!("| {file} | {} | {name} | {dname} | {e} |", pair.name);
                        continue;
                    }
                };
                let secs = t0.elapsed().as_secs_f64();
                let m = metrics::evaluate(&route, &t, vm, &p.aircraft);
                let pts: Vec<(f64, f64)> = metrics::resample(&route, RESAMPLE_M)
                    .iter()
                    .map(|q| (q[0], q[1]))
                    .collect();
                println!(
                    "| {file} | {} | {name} | {} | {:.0} | {:.0} | {:.0} | {:.0} | {:.0} | {:.4} | {:.1} |",
                    pair.name,
                    if name == "dijkstra" { "—" } else { dname },
                    route.stats.cost,
                    m.length_m,
                    m.valley_deviation_m,
                    d8.mean_deviation(pts.iter().copied()),
                    geo.mean_deviation(pts.iter().copied()),
                    exposure::mean_seen_fraction(&route, &obs),
                    secs
                );
            }
        }
    }
}

/// Timing of the geomorphon pass and of the default detector on a 1201² SRTM3 tile
/// (S33W070), median of 5 interleaved runs. Run with
/// `cargo test --release --test tests detector_timing -- --ignored --nocapture`.
#[test]
#[ignore = "timing for the docs"]
fn detector_timing() {
    use thalweg::valley::geomorphon::{self, GeomorphonParams};
    let Some(t) = real_terrain("S33W070.hgt") else {
        return;
    };
    let mut times: [Vec<f64>; 5] = Default::default();
    let methods = [
        Method::Curvature,
        Method::Obstruction,
        Method::Flow,
        Method::Combined,
    ];
    for _ in 0..5 {
        let t0 = std::time::Instant::now();
        let g = geomorphon::classify(&t, &GeomorphonParams::default(), &mut NoProgress).unwrap();
        times[0].push(t0.elapsed().as_secs_f64());
        assert_eq!((g.width(), g.height()), (t.width(), t.height()));
        for (k, &m) in methods.iter().enumerate() {
            let t0 = std::time::Instant::now();
            detect(&t, &real_params(m), &mut NoProgress).unwrap();
            times[k + 1].push(t0.elapsed().as_secs_f64());
        }
    }
    println!(
        "{}: {} x {} workspace cells of {:.1} m (a 1201 x 1201 sample tile)",
        t.name,
        t.width(),
        t.height(),
        t.cell_size()
    );
    for (k, v) in times.iter_mut().enumerate() {
        v.sort_by(f64::total_cmp);
        let name = if k == 0 {
            "geomorphon"
        } else {
            methods[k - 1].name()
        };
        println!("{name}: median {:.3} s of {:?}", v[2], v);
    }
}
