//! Re-plan latency of the search alone in a loaded area: one workspace and one
//! [`HeuristicCache`] kept, the start nudged by up to 80 m per request, as the server's dragged
//! start marker does (`tests/it/serve.rs`'s `latency` measures the same through HTTP).
//!
//! ```sh
//! cargo run --release --example replan -- [--quality fast|balanced|best] [--repeat N] [SCENARIO PAIR]
//! ```
//! Prints the median, minimum and maximum of the whole `Planner::plan` call (ms) and the
//! expansions. Used for docs/SERVE.md.

use std::path::PathBuf;
use std::time::Instant;

use serde::Deserialize;
use thalweg::dem::{self, OpenOptions};
use thalweg::experiment::Scenario;
use thalweg::plan::Planner;
use thalweg::plan::hybrid_astar::{Cached, HeuristicCache, HybridAStar, Quality};
use thalweg::progress::NoProgress;
use thalweg::terrain::Terrain;
use thalweg::valley::{self, ValleyParams};

fn main() {
    let mut args = std::env::args().skip(1);
    let mut quality = Quality::Fast;
    let mut repeat = 21usize;
    let mut rest = Vec::new();
    while let Some(a) = args.next() {
        match a.as_str() {
            "--quality" => {
                let q = args.next().unwrap_or_default();
                quality = Quality::from_name(&q).expect("--quality fast|balanced|best");
            }
            "--repeat" => {
                repeat = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .expect("--repeat N")
            }
            other => rest.push(other.to_string()),
        }
    }
    let file = rest
        .first()
        .cloned()
        .unwrap_or_else(|| "ws2-baltoro".into());
    let pair_name = rest
        .get(1)
        .cloned()
        .unwrap_or_else(|| "baltoro-trunk".into());
    let data = thalweg::data_dir();
    if !data.is_dir() {
        eprintln!("no data dir {} (set THALWEG_DATA)", data.display());
        return;
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let sc = Scenario::load(root.join(format!("{file}.toml"))).expect("scenario");
    let dem = dem::open_with(
        sc.dem_path(&data),
        &OpenOptions {
            crs: sc.crs().expect("crs"),
            ..Default::default()
        },
    )
    .expect("dem");
    let terrain = Terrain::from_dem(&dem, &sc.terrain_params(), &mut NoProgress).expect("terrain");
    let vp = ValleyParams::deserialize(toml::Value::Table(sc.valley.clone())).expect("valley");
    let valleys = valley::detect(&terrain, &vp, &mut NoProgress).expect("valleys");
    let pair = sc
        .pairs
        .iter()
        .find(|p| p.name == pair_name)
        .expect("no such pair");
    let base = sc.problem(pair, &terrain, &valleys).expect("problem");
    let cache = HeuristicCache::new();
    let planner = Cached {
        planner: HybridAStar::with_quality(quality),
        cache: &cache,
    };
    planner.plan(&base, &mut NoProgress).expect("first plan");
    let mut times = Vec::new();
    let mut expanded = Vec::new();
    for i in 0..repeat {
        let mut p = base.clone();
        p.start.x += 20.0 * (i % 5) as f64;
        let t0 = Instant::now();
        let r = planner.plan(&p, &mut NoProgress).expect("plan");
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        expanded.push(r.stats.expanded);
    }
    let mut sorted = times.clone();
    sorted.sort_by(f64::total_cmp);
    expanded.sort_unstable();
    println!(
        "{file}/{pair_name} {quality:?}: re-plan median {:.1} ms (min {:.1}, max {:.1}), {} runs, median expansions {}",
        sorted[sorted.len() / 2],
        sorted[0],
        sorted[sorted.len() - 1],
        repeat,
        expanded[expanded.len() / 2]
    );
}
