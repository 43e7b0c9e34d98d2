//! `thalweg demo`: the pipeline on the embedded synthetic terrain (no data files needed).
//!
//! For now it builds the eroded synthetic workspace and writes a shaded-relief PNG and a JSON
//! summary into the output folder; later stages (valleys, routes, pictures) hook into
//! [`build_demo`].

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use serde::Serialize;
use thalweg::progress::Progress;
use thalweg::render::Image;
use thalweg::terrain::synthetic::{self, SyntheticParams};
use thalweg::terrain::{NodataReport, hillshade};

use super::Ctx;
use super::progress::Bar;

/// Arguments of `thalweg demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output folder (created if missing).
    #[arg(long, value_name = "DIR", default_value = "thalweg-demo")]
    pub out: PathBuf,
    /// Seed of the synthetic terrain.
    #[arg(long, value_name = "N", default_value_t = SyntheticParams::default().seed)]
    pub seed: u64,
}

/// What the demo made, written as `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct DemoSummary {
    /// Workspace name.
    pub name: String,
    /// Synthetic terrain parameters.
    pub synthetic: SyntheticParams,
    /// Workspace CRS.
    pub crs: String,
    /// Columns and rows.
    pub size: [usize; 2],
    /// Cell size (m).
    pub cell_size_m: f64,
    /// Extent (m), east and north.
    pub extent_m: [f64; 2],
    /// South-west and north-east corners as `[lat, lon]` (deg).
    pub corners_latlon: [[f64; 2]; 2],
    /// Lowest, mean and highest elevation (m).
    pub elevation_m: [f64; 3],
    /// Nodata counts (all zero for synthetic terrain).
    pub nodata: NodataReport,
    /// Time to build the terrain (ms).
    pub terrain_ms: f64,
    /// Files written, relative to the output folder.
    pub files: Vec<String>,
}

/// Builds the demo into `out` and returns its summary (also written as `summary.json`).
pub fn build_demo(
    out: &Path,
    seed: u64,
    progress: &mut dyn Progress,
) -> anyhow::Result<DemoSummary> {
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let params = SyntheticParams {
        seed,
        ..SyntheticParams::default()
    };
    progress.start("synthetic terrain", 0);
    let t0 = Instant::now();
    let terrain = synthetic::generate(&params)?;
    let terrain_ms = t0.elapsed().as_secs_f64() * 1e3;
    progress.finish();

    let relief = hillshade::shaded_relief(&terrain, 1.5);
    let mut img = Image::new(relief.width(), relief.height(), [0, 0, 0]);
    for r in 0..relief.height() {
        for c in 0..relief.width() {
            img.put(c as i64, r as i64, *relief.at(c, r));
        }
    }
    let png = "terrain.png";
    img.save_png(out.join(png))
        .with_context(|| format!("{}: cannot write", out.join(png).display()))?;

    let (lo, hi) = terrain.elevation_range();
    let valid: Vec<f64> = terrain
        .elevation()
        .data()
        .iter()
        .filter(|v| v.is_finite())
        .map(|&v| f64::from(v))
        .collect();
    let mean = valid.iter().sum::<f64>() / valid.len().max(1) as f64;
    let (w_m, h_m) = terrain.extent();
    let sw = terrain.to_latlon(0.0, 0.0)?;
    let ne = terrain.to_latlon(w_m, h_m)?;
    let summary = DemoSummary {
        name: terrain.name.clone(),
        synthetic: params,
        crs: terrain.crs().to_string(),
        size: [terrain.width(), terrain.height()],
        cell_size_m: terrain.cell_size(),
        extent_m: [w_m, h_m],
        corners_latlon: [[sw.0, sw.1], [ne.0, ne.1]],
        elevation_m: [lo, mean, hi],
        nodata: terrain.nodata,
        terrain_ms,
        files: vec![png.into(), "summary.json".into()],
    };
    let json = serde_json::to_string_pretty(&summary)?;
    std::fs::write(out.join("summary.json"), json + "\n")
        .with_context(|| format!("{}: cannot write", out.join("summary.json").display()))?;
    Ok(summary)
}

/// Runs the command.
pub fn run(args: Args, ctx: Ctx) -> anyhow::Result<ExitCode> {
    let mut bar = Bar::new(ctx.progress);
    let s = build_demo(&args.out, args.seed, &mut bar)?;
    println!(
        "synthetic terrain '{}': {} x {} cells of {} m ({:.1} x {:.1} km), {:.0}..{:.0} m, built in {:.0} ms",
        s.name,
        s.size[0],
        s.size[1],
        s.cell_size_m,
        s.extent_m[0] / 1e3,
        s.extent_m[1] / 1e3,
        s.elevation_m[0],
        s.elevation_m[2],
        s.terrain_ms
    );
    for f in &s.files {
        println!("wrote {}", args.out.join(f).display());
    }
    Ok(ExitCode::SUCCESS)
}
