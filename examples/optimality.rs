//! Optimality measurements on the scenario pairs (`scenarios/*.toml`, real tiles under
//! `THALWEG_DATA`): one line per pair with the route's objective cost, wall time of the whole
//! `Planner::plan` call (median of `--repeat` runs), expansions, valley deviation and flyability.
//!
//! ```sh
//! cargo run --release --example optimality -- [--repeat N] [--quality Q] [--max-time S] [--param KEY=VALUE]... [--planner NAME] [SCENARIO...]
//! ```
//!
//! `--param` sets a field of the planner's parameter table (TOML value syntax, dotted keys for
//! nested tables, e.g. `guide.enabled=false`). Used for docs/OPTIMALITY.md.

use std::path::PathBuf;
use std::time::Instant;

use serde::Deserialize;
use thalweg::dem::{self, OpenOptions};
use thalweg::experiment::Scenario;
use thalweg::metrics;
use thalweg::plan::registry;
use thalweg::progress::NoProgress;
use thalweg::terrain::Terrain;
use thalweg::valley::{self, ValleyParams};

fn set(table: &mut toml::Table, key: &str, value: toml::Value) {
    match key.split_once('.') {
        Some((head, rest)) => {
            let sub = table
                .entry(head.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if let toml::Value::Table(t) = sub {
                set(t, rest, value);
            }
        }
        None => {
            table.insert(key.to_string(), value);
        }
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let mut repeat = 1usize;
    let mut planner_name = "hybrid-astar".to_string();
    let mut table = toml::Table::new();
    let mut files = Vec::new();
    let mut max_time = None;
    while let Some(a) = args.next() {
        match a.as_str() {
            "--repeat" => {
                repeat = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .expect("--repeat N")
            }
            "--planner" => planner_name = args.next().expect("--planner NAME"),
            "--quality" => {
                let q = args.next().expect("--quality fast|balanced|best");
                registry::set_quality(&mut table, &q).expect("--quality fast|balanced|best");
            }
            "--max-time" => max_time = args.next().and_then(|v| v.parse::<f64>().ok()),
            "--param" => {
                let kv = args.next().expect("--param KEY=VALUE");
                let (k, v) = kv.split_once('=').expect("--param KEY=VALUE");
                let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {v}"))
                    .map(|t| t["v"].clone())
                    .unwrap_or_else(|_| toml::Value::String(v.to_string()));
                set(&mut table, k, value);
            }
            other => files.push(other.to_string()),
        }
    }
    if files.is_empty() {
        files = vec![
            "ws1-sangabriel".into(),
            "ws2-baltoro".into(),
            "ws3-amazon".into(),
        ];
    }
    let data = thalweg::data_dir();
    if !data.is_dir() {
        eprintln!("no data dir {} (set THALWEG_DATA)", data.display());
        return;
    }
    let planner = registry::by_name(&planner_name, Some(&table)).expect("planner");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    println!(
        "scenario/pair\tobjective\tcost\tbound\tlattice_bound\ttime_s\texpanded\tvalley_dev_m\tlength_m\tflyable\titerations"
    );
    for file in files {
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
            let mut problem = sc.problem(pair, &terrain, &valleys).expect("problem");
            if let Some(t) = max_time {
                problem.budget.max_time_s = t;
            }
            let mut times = Vec::new();
            let mut last = None;
            for _ in 0..repeat {
                let t0 = Instant::now();
                let r = planner.plan(&problem, &mut NoProgress);
                times.push(t0.elapsed().as_secs_f64());
                last = Some(r);
            }
            times.sort_by(f64::total_cmp);
            let t = times[times.len() / 2];
            match last.expect("one run") {
                Ok(route) => {
                    let m = metrics::evaluate(&route, &terrain, &valleys, &problem.aircraft);
                    println!(
                        "{file}/{}\t{:.1}\t{:.1}\t{:.1}\t{:.1}\t{:.3}\t{}\t{:.1}\t{:.0}\t{}\t{}",
                        pair.name,
                        thalweg::plan::hybrid_astar::route_cost(&route, &problem),
                        route.stats.cost,
                        route.stats.bound,
                        route.stats.lattice_bound,
                        t,
                        route.stats.expanded,
                        m.valley_deviation_m,
                        m.length_m,
                        m.flyability.flyable,
                        route.stats.iterations
                    );
                }
                Err(e) => println!("{file}/{}\terror: {e}\t\t{t:.3}", pair.name),
            }
        }
    }
}
