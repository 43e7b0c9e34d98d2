//! Arguments and loading shared by the commands that work on a DEM.

use std::path::PathBuf;

use anyhow::Context;
use thalweg::dem::{self, OpenOptions};
use thalweg::grid::Crs;
use thalweg::progress::Progress;
use thalweg::terrain::{Terrain, TerrainParams};

/// Which DEM, in which CRS, cropped how, at what cell size.
#[derive(Debug, Clone, clap::Args)]
pub struct WorkspaceArgs {
    /// DEM file: GeoTIFF, SRTM .hgt, ESRI ASCII grid (.asc) or .npz.
    pub dem: PathBuf,
    /// CRS for a raster that carries none, e.g. EPSG:21781.
    #[arg(long, value_name = "EPSG:N")]
    pub crs: Option<String>,
    /// Workspace cell size in metres (default: close to the native spacing).
    #[arg(long, value_name = "M")]
    pub cell_size: Option<f64>,
}

impl WorkspaceArgs {
    /// Terrain parameters from the flags.
    pub fn terrain_params(&self) -> anyhow::Result<TerrainParams> {
        Ok(TerrainParams {
            cell_size_m: self.cell_size,
            ..TerrainParams::default()
        })
    }
}

/// Opens the DEM and builds its workspace.
pub fn load_workspace(
    args: &WorkspaceArgs,
    progress: &mut dyn Progress,
) -> anyhow::Result<Terrain> {
    let crs = args
        .crs
        .as_deref()
        .map(Crs::parse)
        .transpose()
        .context("--crs")?;
    let dem = dem::open_with(&args.dem, &OpenOptions { crs })?;
    let terrain = Terrain::from_dem(&dem, &args.terrain_params()?, progress)
        .with_context(|| format!("{}: building the workspace", args.dem.display()))?;
    Ok(terrain)
}
