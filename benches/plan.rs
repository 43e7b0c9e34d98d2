//! Hybrid A* planning time on the real scenario workspaces (`scenarios/*.toml`): the paper's
//! route lengths, ~5 km (San Gabriel, 30 m), 40–52 km (Karakoram, 83 m) and 80–83 km (S05W070,
//! 92 m, a full 1201² tile). Workspaces and valley maps are built as `thalweg compare` builds
//! them; `plan` is one whole `Planner::plan` call (cost-to-go preprocessing included) and
//! `cost_to_go` is the preprocessing alone (2D cost-to-go, altitude guide, chord bounds). Every route is checked flyable before timing.
//! `corridor/plan` is the same call on the pair's corridor workspace (`terrain::corridor`, the
//! default of `thalweg plan`), and `corridor/pipeline` builds that workspace from the DEM in
//! memory (window resampling, nodata, valley detection) and plans: the whole per-pair work.

use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use serde::Deserialize;
use thalweg::dem::{self, OpenOptions};
use thalweg::experiment::Scenario;
use thalweg::metrics;
use thalweg::plan::hybrid_astar::GuideParams;
use thalweg::plan::{HybridAStar, Planner};
use thalweg::progress::NoProgress;
use thalweg::terrain::Terrain;
use thalweg::terrain::corridor::{self, CorridorParams};
use thalweg::valley::{self, ValleyParams};

fn benches(c: &mut Criterion) {
    let data = thalweg::data_dir();
    if !data.is_dir() {
        eprintln!(
            "skipping plan benchmarks: {} not found (set THALWEG_DATA)",
            data.display()
        );
        return;
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut g = c.benchmark_group("hybrid_astar");
    g.sample_size(10);
    g.measurement_time(std::time::Duration::from_secs(4));
    for file in ["ws1-sangabriel", "ws2-baltoro", "ws3-amazon"] {
        let sc = Scenario::load(root.join(format!("{file}.toml"))).expect("scenario");
        let dem = dem::open_with(
            sc.dem_path(&data),
            &OpenOptions {
                crs: sc.crs().expect("crs"),
                ..Default::default()
            },
        )
        .expect("dem");
        let terrain =
            Terrain::from_dem(&dem, &sc.terrain_params(), &mut NoProgress).expect("terrain");
        let vp = ValleyParams::deserialize(toml::Value::Table(sc.valley.clone())).expect("valley");
        let valleys = valley::detect(&terrain, &vp, &mut NoProgress).expect("valleys");
        for pair in &sc.pairs {
            let problem = sc.problem(pair, &terrain, &valleys).expect("problem");
            let planner = HybridAStar::default();
            let route = planner.plan(&problem, &mut NoProgress).expect("route");
            let m = metrics::evaluate(&route, &terrain, &valleys, &problem.aircraft);
            assert!(
                m.flyability.flyable,
                "{file}/{}: {:?}",
                pair.name, m.flyability
            );
            eprintln!(
                "{file}/{}: {:.1} km route, {} expansions, search {:.3} s, preprocessing {:.3} s",
                pair.name,
                m.length_m / 1e3,
                route.stats.expanded,
                route.stats.plan_time_s,
                route.stats.preprocess_time_s
            );
            g.bench_function(format!("{file}/{}/plan", pair.name), |b| {
                b.iter(|| planner.plan(&problem, &mut NoProgress).expect("route"))
            });
            g.bench_function(format!("{file}/{}/cost_to_go", pair.name), |b| {
                b.iter(|| planner.start_heuristic(&problem).expect("heuristic"))
            });
            let params = sc.terrain_params();
            let run = || {
                corridor::plan(
                    &dem,
                    &params,
                    (pair.start.lat, pair.start.lon),
                    (pair.goal.lat, pair.goal.lon),
                    &CorridorParams::default(),
                    &vp,
                    &sc.weights,
                    GuideParams::default().block_m,
                    &mut NoProgress,
                    &mut |t, v, p| planner.plan(&sc.problem(pair, t, v).expect("problem"), p),
                )
                .expect("corridor")
            };
            let out = run();
            let croute = out.result.as_ref().expect("corridor route");
            eprintln!(
                "{file}/{}: corridor {}x{} cells of {}x{}, grown {}x, {} expansions",
                pair.name,
                out.terrain.width(),
                out.terrain.height(),
                terrain.width(),
                terrain.height(),
                out.grown,
                croute.stats.expanded
            );
            let cproblem = sc
                .problem(pair, &out.terrain, &out.valleys)
                .expect("problem");
            g.bench_function(format!("{file}/{}/corridor/plan", pair.name), |b| {
                b.iter(|| planner.plan(&cproblem, &mut NoProgress).expect("route"))
            });
            g.bench_function(format!("{file}/{}/corridor/pipeline", pair.name), |b| {
                b.iter(run)
            });
        }
    }
    g.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
