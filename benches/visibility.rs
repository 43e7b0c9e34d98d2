//! Masking fields on a real 1201² SRTM3 tile (S33W070, Andes; workspace resampled into UTM 19S
//! as `thalweg viewshed` builds it): one threat 10 m above a ridge with a 30 km range (GRASS
//! `r.viewshed` takes 0.76 s for the boolean viewshed of the same case on the development
//! machine), and the same threat with no practical range limit (the whole tile).

use criterion::{Criterion, criterion_group, criterion_main};
use thalweg::progress::NoProgress;
use thalweg::terrain::{Terrain, TerrainParams};
use thalweg::visibility::{MaskingField, Site, SweepParams};

fn benches(c: &mut Criterion) {
    let path = thalweg::data_dir().join("S33W070.hgt");
    if !path.is_file() {
        eprintln!(
            "skipping visibility benchmarks: {} not found (set THALWEG_DATA)",
            path.display()
        );
        return;
    }
    let dem = thalweg::dem::open(&path).expect("dem");
    let terrain =
        Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress).expect("terrain");
    eprintln!(
        "S33W070 workspace: {} x {} cells of {:.1} m",
        terrain.width(),
        terrain.height(),
        terrain.cell_size()
    );
    let (x, y) = terrain.from_latlon(-32.65, -69.85).expect("site");
    let mut g = c.benchmark_group("masking_field");
    g.sample_size(20);
    for (name, range_m) in [
        ("S33W070_30km", 30_000.0),
        ("S33W070_whole_tile", 1_000_000.0),
    ] {
        let site = Site::new(&terrain, "ridge", x, y, 10.0, range_m, 1.0).expect("site");
        let p = SweepParams::default();
        let f = MaskingField::compute(&terrain, &site, &p).expect("field");
        eprintln!("{name}: {} cells in the field", f.cells());
        g.bench_function(name, |b| {
            b.iter(|| MaskingField::compute(&terrain, &site, &p).expect("field"))
        });
    }
    g.finish();
    plan_with_threats(c);
}

/// The ridge threats `tests/it/masking.rs`'s picker placed beside the ws1 routes (lat, lon).
const THREE: [(f64, f64); 3] = [
    (34.3007, -118.1415),
    (34.3144, -118.1990),
    (34.2873, -118.2586),
];

/// Hybrid A* plan time on the San Gabriel scenario pairs (ws1) with no threats and with the
/// three ridge threats of [`THREE`] (all within range of both pairs), default weight.
fn plan_with_threats(c: &mut Criterion) {
    use serde::Deserialize;
    use thalweg::experiment::Scenario;
    use thalweg::plan::{HybridAStar, Planner};
    use thalweg::visibility::{ExposureTerm, Masking, Threat};
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let sc = Scenario::load(root.join("ws1-sangabriel.toml")).expect("scenario");
    let data = thalweg::data_dir();
    let Ok(dem) = thalweg::dem::open(sc.dem_path(&data)) else {
        eprintln!("skipping plan-with-threats benchmarks: ws1 DEM not found");
        return;
    };
    let terrain = Terrain::from_dem(&dem, &sc.terrain_params(), &mut NoProgress).expect("terrain");
    let vp = thalweg::valley::ValleyParams::deserialize(toml::Value::Table(sc.valley.clone()))
        .expect("valley");
    let valleys = thalweg::valley::detect(&terrain, &vp, &mut NoProgress).expect("valleys");
    let mut g = c.benchmark_group("plan_threats");
    g.sample_size(10);
    for (pair, threats) in [("upper-canyon", THREE), ("lower-canyon", THREE)] {
        let pair = sc.pairs.iter().find(|p| p.name == pair).expect("pair");
        let sites: Vec<_> = threats
            .iter()
            .enumerate()
            .map(|(i, &(lat, lon))| {
                Threat::new(format!("T{}", i + 1), lat, lon)
                    .site(&terrain)
                    .expect("site")
            })
            .collect();
        let masking = Masking::compute(&terrain, &sites, &SweepParams::default(), &mut NoProgress)
            .expect("masking");
        let blind = sc.problem(pair, &terrain, &valleys).expect("problem");
        let mut masked = blind.clone();
        masked.exposure = Some(ExposureTerm::new(&masking));
        let planner = HybridAStar::default();
        for (name, p) in [("none", &blind), ("three", &masked)] {
            let r = planner.plan(p, &mut NoProgress).expect("route");
            eprintln!(
                "ws1/{}/{name}: {} expansions, {:.3} s",
                pair.name, r.stats.expanded, r.stats.plan_time_s
            );
            g.bench_function(format!("ws1/{}/{name}", pair.name), |b| {
                b.iter(|| planner.plan(p, &mut NoProgress).expect("route"))
            });
        }
        g.bench_function(format!("ws1/{}/three/masking_fields", pair.name), |b| {
            b.iter(|| {
                Masking::compute(&terrain, &sites, &SweepParams::default(), &mut NoProgress)
                    .expect("masking")
            })
        });
    }
    g.finish();
}

criterion_group!(visibility, benches);
criterion_main!(visibility);
