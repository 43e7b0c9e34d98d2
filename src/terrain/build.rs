//! Building a [`Terrain`] from a [`Dem`]: crop, reprojection of geographic DEMs into UTM,
//! resampling, and the nodata policy.

use serde::Serialize;

use super::{Terrain, TerrainError};
use crate::dem::Dem;
use crate::progress::Progress;

/// A crop of the source DEM, in WGS 84 degrees / metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Crop {
    /// A lat/lon box.
    BBox {
        /// South edge (deg).
        south: f64,
        /// West edge (deg).
        west: f64,
        /// North edge (deg).
        north: f64,
        /// East edge (deg).
        east: f64,
    },
    /// A square of half-side `radius_m` around a centre.
    Center {
        /// Centre latitude (deg).
        lat: f64,
        /// Centre longitude (deg).
        lon: f64,
        /// Half the side of the square (m).
        radius_m: f64,
    },
}

/// What to do with nodata cells.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NodataPolicy {
    /// Voids (4-connected) of at most this many cells are filled by interpolation; larger ones
    /// stay no-fly. 0 fills nothing.
    pub max_fill_cells: usize,
}

impl Default for NodataPolicy {
    fn default() -> Self {
        Self { max_fill_cells: 64 }
    }
}

/// Parameters of [`Terrain::from_dem`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct TerrainParams {
    /// Workspace cell size (m). `None`: close to the native spacing.
    pub cell_size_m: Option<f64>,
    /// Optional crop.
    pub crop: Option<Crop>,
    /// Nodata handling.
    pub nodata: NodataPolicy,
}

impl Terrain {
    /// Builds the metric workspace from a DEM: a projected north-up DEM keeps its CRS and grid;
    /// a geographic one is resampled (bilinear) into the UTM zone of its centre.
    pub fn from_dem(
        dem: &Dem,
        params: &TerrainParams,
        progress: &mut dyn Progress,
    ) -> Result<Terrain, TerrainError> {
        let _ = progress;
        let crs = dem
            .crs
            .clone()
            .ok_or_else(|| TerrainError::InvalidParameter("the DEM has no CRS".into()))?;
        if crs.is_geographic() || params.crop.is_some() || params.cell_size_m.is_some() {
            return Err(TerrainError::InvalidParameter(
                "geographic DEMs, crops and resampling are not available yet".into(),
            ));
        }
        let (dx, dy) = dem.transform.pixel_size();
        if !dem.transform.is_north_up() || (dx - dy).abs() > 1e-9 * dx {
            return Err(TerrainError::InvalidParameter(
                "only north-up square-pixel projected DEMs are supported yet".into(),
            ));
        }
        let (min_x, min_y, _, _) = dem
            .transform
            .bounds(dem.elevation.width(), dem.elevation.height());
        let name = dem
            .path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        Terrain::from_grid(dem.elevation.clone(), dx, min_x, min_y, crs, name)
    }
}
