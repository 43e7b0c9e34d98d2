//! Benchmarks (criterion). Real tiles come from `THALWEG_DATA` (default `../shared/dem`).
//!
//! - `terrain/s33w070_read_and_build`: `dem::open("S33W070.hgt")` + `Terrain::from_dem` with
//!   default parameters (UTM 19S at 85 m, void fill, bilinear resampling). Target ≤ 150 ms.
//! - `terrain/s33w070_build_only`: the workspace build alone.
//! - `terrain/synthetic_256`: the demo's eroded 256 x 256 terrain. Target ≤ 0.5 s.

use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use thalweg::progress::NoProgress;
use thalweg::terrain::synthetic::{self, SyntheticParams};
use thalweg::terrain::{Terrain, TerrainParams};

fn benches(c: &mut Criterion) {
    let mut group = c.benchmark_group("terrain");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(4));
    let path = thalweg::data_dir().join("S33W070.hgt");
    if path.is_file() {
        group.bench_function("s33w070_read_and_build", |b| {
            b.iter(|| {
                let dem = thalweg::dem::open(&path).expect("read S33W070.hgt");
                let t = Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress)
                    .expect("build");
                assert_eq!(t.nodata.source_nodata_cells, 19_545);
                t
            })
        });
        let dem = thalweg::dem::open(&path).expect("read S33W070.hgt");
        group.bench_function("s33w070_build_only", |b| {
            b.iter(|| Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress))
        });
    } else {
        eprintln!(
            "skipping S33W070 benchmarks: {} not found (set THALWEG_DATA)",
            path.display()
        );
    }
    group.bench_function("synthetic_256", |b| {
        b.iter(|| synthetic::generate(&SyntheticParams::default()).expect("synthetic"))
    });
    group.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
