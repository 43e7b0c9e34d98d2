//! Hybrid A* benchmarks (criterion). Real tiles come from `THALWEG_DATA` (default
//! `../shared/dem`).
//!
//! Until the geographic reprojection lands, `S33W070.hgt` is read with `dem::open` and its grid
//! treated as a metric grid of 90 m cells in UTM 19S (shape and relief are real, distances are
//! ~10 % off). The "Karakoram-sized" case is an 860 x 430 window of that tile. Valley map: the
//! paper's obstruction test over four headings (a cell is a valley cell when the terrain three
//! cells away on both sides, across N-S, E-W or a diagonal, is higher by 10 % of that distance),
//! computed here, not timed. Start and goal are snapped to the nearest valley cell of a chosen
//! location. Each case prints its expansions, search time and preprocessing time once, then
//! criterion times the whole `plan` call (preprocessing included) and the cost-to-go alone.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use thalweg::grid::{Crs, Grid};
use thalweg::metrics;
use thalweg::plan::hybrid_astar::{CostToGo, HybridAStar};
use thalweg::plan::{Aircraft, Budget, CostWeights, Endpoint, ObjectiveKind, Planner, Problem};
use thalweg::progress::NoProgress;
use thalweg::terrain::Terrain;
use thalweg::valley::ValleyMap;

const CELL: f64 = 90.0;

fn obstruction_valleys(t: &Terrain) -> ValleyMap {
    let e = t.elevation();
    let (w, h) = (e.width() as isize, e.height() as isize);
    let k = 3isize;
    let rise = 0.1 * k as f64 * t.cell_size();
    let mask = Grid::from_fn(e.width(), e.height(), |c, r| {
        let (c, r) = (c as isize, r as isize);
        let z = f64::from(*e.at(c as usize, r as usize));
        let at = |dc: isize, dr: isize| {
            let (cc, rr) = (c + dc, r + dr);
            (cc >= 0 && rr >= 0 && cc < w && rr < h)
                .then(|| f64::from(*e.at(cc as usize, rr as usize)))
                .filter(|v| v.is_finite())
        };
        z.is_finite()
            && [(1, 0), (0, 1), (1, 1), (1, -1)].iter().any(|&(dc, dr)| {
                matches!((at(dc * k, dr * k), at(-dc * k, -dr * k)),
                    (Some(a), Some(b)) if a >= z + rise && b >= z + rise)
            })
    });
    ValleyMap::from_mask(
        t,
        mask,
        Grid::new(e.width(), e.height(), 0.0),
        "obstruction-4",
    )
}

fn window(src: &Grid<f32>, c0: usize, r0: usize, w: usize, h: usize) -> Grid<f32> {
    Grid::from_fn(w, h, |c, r| *src.at(c0 + c, r0 + r))
}

fn metric_terrain(g: Grid<f32>, name: &str) -> Terrain {
    Terrain::from_grid(
        g,
        CELL,
        400_000.0,
        6_300_000.0,
        Crs::utm(19, false).unwrap(),
        name,
    )
    .unwrap()
}

/// The valley cell nearest to `(x, y)`.
fn snap(vm: &ValleyMap, x: f64, y: f64) -> (f64, f64) {
    vm.nearest(x, y)
        .map(|(p, _)| (p[0], p[1]))
        .unwrap_or((x, y))
}

fn case(c: &mut Criterion, name: &str, t: &Terrain, vm: &ValleyMap, a: (f64, f64), b: (f64, f64)) {
    let (a, b) = (snap(vm, a.0, a.1), snap(vm, b.0, b.1));
    let p = Problem {
        terrain: t,
        valleys: vm,
        aircraft: Aircraft::default(),
        start: Endpoint::at(a.0, a.1),
        goal: Endpoint::at(b.0, b.1),
        objective: ObjectiveKind::Default,
        weights: CostWeights::default(),
        budget: Budget::default(),
        seed: 0,
    };
    // THALWEG_BENCH_ONLY=name1,name2 limits the cases (for quick experiments).
    if let Ok(only) = std::env::var("THALWEG_BENCH_ONLY") {
        if !only.split(',').any(|o| o == name) {
            return;
        }
    }
    let mut planner = HybridAStar::default();
    if let Some(e) = std::env::var("THALWEG_EPS")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        planner.epsilon = e;
    }
    if let Some(b) = std::env::var("THALWEG_BAND")
        .ok()
        .and_then(|v| v.parse().ok())
    {
        planner.altitude_band_m = b;
    }
    let mut search_s = Vec::new();
    let mut pre_s = Vec::new();
    for _ in 0..5 {
        match planner.plan(&p, &mut NoProgress) {
            Ok(r) => {
                search_s.push(r.stats.plan_time_s);
                pre_s.push(r.stats.preprocess_time_s);
                if search_s.len() == 1 {
                    let m = metrics::evaluate(&r, t, vm, &p.aircraft);
                    eprintln!(
                        "{name}: straight {:.1} km, route {:.1} km, {} expansions, {} generated, flyable {}, valley dev {:.0} m",
                        (b.0 - a.0).hypot(b.1 - a.1) / 1000.0,
                        m.length_m / 1000.0,
                        r.stats.expanded,
                        r.stats.generated,
                        m.flyability.flyable,
                        m.valley_deviation_m
                    );
                }
            }
            Err(e) => {
                eprintln!("{name}: no route: {e}");
                return;
            }
        }
    }
    search_s.sort_by(f64::total_cmp);
    pre_s.sort_by(f64::total_cmp);
    eprintln!(
        "{name}: median search {:.1} ms, median preprocessing (cost-to-go) {:.1} ms",
        search_s[2] * 1e3,
        pre_s[2] * 1e3
    );
    let mut g = c.benchmark_group("hybrid_astar");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_millis(500));
    g.bench_function(format!("{name}/plan_total"), |bch| {
        bch.iter(|| black_box(planner.plan(&p, &mut NoProgress).unwrap().samples.len()))
    });
    g.bench_function(format!("{name}/cost_to_go"), |bch| {
        bch.iter(|| {
            black_box(
                CostToGo::compute(t, vm, &p.weights, 50.0, 0.0, b, &mut NoProgress)
                    .unwrap()
                    .at(a.0, a.1),
            )
        })
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    // Synthetic: a meandering valley, 400 x 200 cells at 30 m (5 km route).
    let syn = Terrain::from_fn(400, 200, 30.0, "synthetic", |x, y| {
        let fy = 3000.0 + 600.0 * (x / 1500.0).sin();
        200.0 + 0.01 * x + 0.4 * (y - fy).abs().min(2000.0)
    })
    .unwrap();
    let svm = obstruction_valleys(&syn);
    case(
        c,
        "synthetic_5km",
        &syn,
        &svm,
        (3000.0, 3000.0),
        (8000.0, 3000.0 + 600.0 * (8000.0f64 / 1500.0).sin()),
    );

    let path = thalweg::data_dir().join("S33W070.hgt");
    let dem = match thalweg::dem::open(&path) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("skipping real-tile benchmarks: {e}");
            return;
        }
    };
    let full = metric_terrain(dem.elevation.clone(), "S33W070");
    let fvm = obstruction_valleys(&full);
    // Karakoram-sized window (860 x 430) through the Río Mendoza valley band.
    let win = metric_terrain(
        window(&dem.elevation, 200, 300, 860, 430),
        "S33W070-860x430",
    );
    let wvm = obstruction_valleys(&win);
    let (ww, wh) = win.extent();
    case(
        c,
        "window_5km",
        &win,
        &wvm,
        (0.45 * ww, 0.5 * wh),
        (0.45 * ww + 5000.0, 0.5 * wh),
    );
    case(
        c,
        "window_45km",
        &win,
        &wvm,
        (0.15 * ww, 0.5 * wh),
        (0.15 * ww + 45_000.0, 0.5 * wh),
    );
    let (fw, fh) = full.extent();
    case(
        c,
        "full_80km",
        &full,
        &fvm,
        (0.1 * fw, 0.3 * fh),
        (0.1 * fw + 80_000.0, 0.45 * fh),
    );
}

criterion_group!(group, benches);
criterion_main!(group);
