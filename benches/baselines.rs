//! Baseline benchmarks on `S33W070.hgt`, read with `dem::open` and reprojected to its real
//! metric workspace with `Terrain::from_dem` (1113x1312 cells of 85 m in UTM 19S); valley mask:
//! cells 30 m below their 9x9 mean, a stand-in for the valley detector.
//!
//! - Dijkstra full search: a route corner to corner across the tile (nearly every cell is
//!   settled before the goal), 8- and 16-connected, both objectives. Target ≤ 200 ms median.
//! - T-RRT and APF: median time on the Río Mendoza valley route; the success rate over 20 seeds
//!   is printed before the timings.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use thalweg::grid::Grid;
use thalweg::plan::apf::Apf;
use thalweg::plan::dijkstra::{Connectivity, Dijkstra, DijkstraParams, DijkstraValley};
use thalweg::plan::trrt::Trrt;
use thalweg::plan::{Planner, Problem};
use thalweg::progress::NoProgress;
use thalweg::terrain::{Terrain, TerrainParams};
use thalweg::valley::ValleyMap;

fn andes() -> Option<(Terrain, ValleyMap)> {
    let path = thalweg::data_dir().join("S33W070.hgt");
    if !path.is_file() {
        eprintln!("skipping baselines benches: {} not found", path.display());
        return None;
    }
    let dem = thalweg::dem::open(&path).ok()?;
    let t = Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress).ok()?;
    let (w, h) = (t.width(), t.height());
    let e = t.elevation().data();
    let k = 4usize;
    let mask = Grid::from_fn(w, h, |c, r| {
        let z = e[r * w + c];
        if !z.is_finite() {
            return false;
        }
        let (mut s, mut n) = (0.0f64, 0.0f64);
        for rr in r.saturating_sub(k)..(r + k + 1).min(h) {
            for cc in c.saturating_sub(k)..(c + k + 1).min(w) {
                let v = e[rr * w + cc];
                if v.is_finite() {
                    s += f64::from(v);
                    n += 1.0;
                }
            }
        }
        f64::from(z) < s / n - 30.0
    });
    let v = ValleyMap::from_mask(&t, mask, Grid::new(w, h, 0.0), "tpi");
    Some((t, v))
}

fn lowest_near(t: &Terrain, c: usize, r: usize, rad: usize) -> (f64, f64) {
    let mut best = (f64::INFINITY, (c, r));
    for rr in r.saturating_sub(rad)..=(r + rad).min(t.height() - 1) {
        for cc in c.saturating_sub(rad)..=(c + rad).min(t.width() - 1) {
            let (x, y) = t.cell_center(cc, rr);
            if let Some(z) = t.elevation_at(x, y)
                && z < best.0
            {
                best = (z, (cc, rr));
            }
        }
    }
    t.cell_center(best.1.0, best.1.1)
}

fn problem<'a>(t: &'a Terrain, v: &'a ValleyMap, s: (f64, f64), g: (f64, f64)) -> Problem<'a> {
    Problem::new(t, v, s, g)
}

fn success_rate(name: &str, planner: &dyn Planner, base: &Problem<'_>) {
    let mut times = Vec::new();
    let mut costs = Vec::new();
    for seed in 0..20 {
        let mut pb = base.clone();
        pb.seed = seed;
        let t0 = Instant::now();
        let r = planner.plan(&pb, &mut NoProgress);
        times.push(t0.elapsed().as_secs_f64());
        if let Ok(r) = r {
            costs.push(r.stats.cost);
        }
    }
    times.sort_by(f64::total_cmp);
    costs.sort_by(f64::total_cmp);
    let med_cost = costs.get(costs.len() / 2).copied().unwrap_or(f64::NAN);
    println!(
        "{name}: {}/20 succeeded, median time {:.1} ms, median cost {med_cost:.0}",
        costs.len(),
        times[times.len() / 2] * 1e3
    );
}

fn benches(c: &mut Criterion) {
    let Some((t, v)) = andes() else { return };
    let (w, h) = (t.width(), t.height());
    let corner_sw = lowest_near(&t, 30, h - 31, 10);
    let corner_ne = lowest_near(&t, w - 31, 30, 10);
    let across = problem(&t, &v, corner_sw, corner_ne);
    let mendoza = problem(
        &t,
        &v,
        lowest_near(&t, 108, 984, 12),
        lowest_near(&t, 780, 708, 12),
    );

    let mut g = c.benchmark_group("dijkstra_S33W070");
    g.sample_size(10).measurement_time(Duration::from_secs(6));
    let eight = DijkstraParams {
        connectivity: Connectivity::Eight,
    };
    let sixteen = DijkstraParams {
        connectivity: Connectivity::Sixteen,
    };
    for (name, planner) in [
        (
            "surface_8",
            Box::new(Dijkstra { params: eight }) as Box<dyn Planner>,
        ),
        ("surface_16", Box::new(Dijkstra { params: sixteen })),
        ("valley_8", Box::new(DijkstraValley { params: eight })),
        ("valley_16", Box::new(DijkstraValley { params: sixteen })),
    ] {
        if let Ok(r) = planner.plan(&across, &mut NoProgress) {
            println!(
                "dijkstra {name}: cost {:.6}, {} cells expanded of {}, plan {:.1} ms + preprocess \
                 {:.1} ms ({:.1} M cells/s)",
                r.stats.cost,
                r.stats.expanded,
                t.width() * t.height(),
                r.stats.plan_time_s * 1e3,
                r.stats.preprocess_time_s * 1e3,
                r.stats.expanded as f64 / (r.stats.plan_time_s + r.stats.preprocess_time_s) / 1e6
            );
        }
        g.bench_function(name, |b| {
            b.iter(|| black_box(planner.plan(black_box(&across), &mut NoProgress).is_ok()))
        });
    }
    g.finish();

    success_rate("trrt mendoza", &Trrt::default(), &mendoza);
    success_rate("trrt-shortcut mendoza", &Trrt::with_shortcut(), &mendoza);
    success_rate("apf mendoza", &Apf::default(), &mendoza);
    let mut g = c.benchmark_group("sampling_mendoza");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    let mut seed = 0u64;
    g.bench_function("trrt", |b| {
        b.iter(|| {
            let mut pb = mendoza.clone();
            pb.seed = seed;
            seed += 1;
            black_box(Trrt::default().plan(&pb, &mut NoProgress).is_ok())
        })
    });
    g.bench_function("apf", |b| {
        b.iter(|| black_box(Apf::default().plan(&mendoza, &mut NoProgress).is_ok()))
    });
    g.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
