//! Valley-detection benchmarks on `S33W070.hgt` (1201² cells). Real tiles come from
//! `THALWEG_DATA` (default `../shared/dem`).
//!
//! The tile is read with `dem::open` and reprojected to its real metric workspace with
//! `Terrain::from_dem` and default parameters (1113x1312 cells of 85 m in UTM 19S).
//! Targets (2 cores): curvature ≤ 150 ms, obstruction (8 headings) ≤ 400 ms, flow ≤ 500 ms,
//! EDT ≤ 50 ms, medians.

use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use thalweg::progress::NoProgress;
use thalweg::terrain::{Terrain, TerrainParams};
use thalweg::valley::curvature::{self, CurvatureParams};
use thalweg::valley::distance::edt;
use thalweg::valley::flow::{self, FlowParams};
use thalweg::valley::obstruction::{self, ObstructionParams};

fn andes() -> Option<Terrain> {
    let path = thalweg::data_dir().join("S33W070.hgt");
    if !path.is_file() {
        eprintln!("skipping valley benches: {} not found", path.display());
        return None;
    }
    let dem = thalweg::dem::open(&path).expect("S33W070.hgt");
    Some(Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress).expect("terrain"))
}

fn benches(c: &mut Criterion) {
    let Some(t) = andes() else { return };
    let mut g = c.benchmark_group("valley_S33W070");
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    g.bench_function("curvature", |b| {
        b.iter(|| curvature::detect(&t, &CurvatureParams::default(), &mut NoProgress).unwrap())
    });
    g.bench_function("obstruction_8_headings", |b| {
        b.iter(|| obstruction::detect(&t, &ObstructionParams::default(), &mut NoProgress).unwrap())
    });
    g.bench_function("flow", |b| {
        b.iter(|| flow::detect(&t, &FlowParams::default(), &mut NoProgress).unwrap())
    });
    let mask = curvature::detect(&t, &CurvatureParams::default(), &mut NoProgress)
        .unwrap()
        .mask;
    g.bench_function("edt", |b| b.iter(|| edt(&mask, t.cell_size())));
    g.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
