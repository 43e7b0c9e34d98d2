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
}

criterion_group!(visibility, benches);
criterion_main!(visibility);
