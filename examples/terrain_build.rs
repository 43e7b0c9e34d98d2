//! Reads a DEM and builds its workspace with default parameters, printing the time of each
//! step and the nodata counts. For peak-memory measurements:
//! `/usr/bin/time -v target/release/examples/terrain_build ../shared/dem/S33W070.hgt`.

use std::time::Instant;

use thalweg::progress::Progress;
use thalweg::terrain::{Terrain, TerrainParams};

/// Prints how long each phase of the build took.
struct Timer(Option<(String, Instant)>, Vec<String>);

impl Progress for Timer {
    fn start(&mut self, phase: &str, _total: u64) {
        self.0 = Some((phase.to_string(), Instant::now()));
    }
    fn finish(&mut self) {
        if let Some((p, t)) = self.0.take() {
            self.1
                .push(format!("{p} {:.1} ms", t.elapsed().as_secs_f64() * 1e3));
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| thalweg::data_dir().join("S33W070.hgt"));
    let repeat: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    for _ in 0..repeat {
        let t0 = Instant::now();
        let dem = thalweg::dem::open(&path)?;
        let t1 = Instant::now();
        let mut timer = Timer(None, Vec::new());
        let t = Terrain::from_dem(&dem, &TerrainParams::default(), &mut timer)?;
        let t2 = Instant::now();
        println!("phases: {}", timer.1.join(", "));
        println!(
            "{}: read {:.1} ms, build {:.1} ms -> {} x {} cells of {} m in {}; nodata {:?}",
            path.display(),
            (t1 - t0).as_secs_f64() * 1e3,
            (t2 - t1).as_secs_f64() * 1e3,
            t.width(),
            t.height(),
            t.cell_size(),
            t.crs(),
            t.nodata
        );
    }
    Ok(())
}
