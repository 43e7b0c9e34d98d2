//! Entry points shared by the fuzz targets (`fuzz/`), the regression replay and the property
//! tests: a DEM reader on raw bytes, and the whole pipeline (bytes → DEM → workspace → valleys
//! → plan) on a small crop. Every function returns `Ok` or a clean error; a panic, hang or
//! giant allocation anywhere behind them is a bug.

use std::path::Path;

use crate::dem::{Dem, DemError, DemFormat};
use crate::grid::{Crs, Grid};
use crate::plan::{Budget, Problem, registry};
use crate::progress::NoProgress;
use crate::terrain::{Terrain, TerrainParams};
use crate::valley::{self, ValleyParams};

/// Largest side (cells) of the crop [`pipeline`] plans on, so one run stays short.
pub const PIPELINE_CROP: usize = 48;

/// How a pipeline run ended, in the CLI's exit-code terms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// A route was planned (exit 0).
    Route,
    /// The planner ran and found no route (exit 1).
    NoRoute,
    /// The input or a parameter was refused with an error (exit 2).
    Refused,
}

/// Reads `bytes` as a DEM of `format` (the readers behind [`crate::dem::open`]); `name` stands
/// in for the file name in messages and extension-based decisions.
pub fn read_dem(format: DemFormat, name: &str, bytes: &[u8]) -> Result<Dem, DemError> {
    let path = Path::new(name);
    let (mut dem, file_crs) = match format {
        DemFormat::GeoTiff => crate::dem::geotiff::read(path, bytes)?,
        DemFormat::Hgt => crate::dem::hgt::read(path, bytes)?,
        DemFormat::EsriAscii => crate::dem::asc::read(path, bytes)?,
        DemFormat::Npz => crate::dem::npz::read(path, bytes)?,
        DemFormat::Memory => {
            return Err(DemError::UnknownFormat {
                path: path.to_path_buf(),
                detail: "in-memory DEMs have no file format".into(),
            });
        }
    };
    use crate::dem::read::FileCrs;
    dem.crs = match file_crs {
        FileCrs::Known(c) | FileCrs::Assumed(c, _) => Some(c),
        FileCrs::Absent => Some(Crs::wgs84()),
        FileCrs::Unresolved(e) => return Err(e),
    };
    crate::dem::read::check_georeference(&dem).map_err(|reason| DemError::Corrupt {
        path: path.to_path_buf(),
        reason,
    })?;
    Ok(dem)
}

/// Detects the format of `bytes` like [`crate::dem::open`] (magic bytes, then the extension
/// of `name`) and reads them.
pub fn read_any(name: &str, bytes: &[u8]) -> Result<Dem, DemError> {
    let format = crate::dem::read::detect(Path::new(name), &bytes[..bytes.len().min(512)])
        .ok_or_else(|| DemError::UnknownFormat {
            path: name.into(),
            detail: "no known magic bytes or extension".into(),
        })?;
    read_dem(format, name, bytes)
}

/// The north-west `PIPELINE_CROP`² cells of `dem` (same georeference: the transform names the
/// north-west corner).
pub fn crop_nw(dem: &Dem) -> Dem {
    let (w, h) = (dem.elevation.width(), dem.elevation.height());
    let (cw, ch) = (w.min(PIPELINE_CROP), h.min(PIPELINE_CROP));
    let mut data = Vec::with_capacity(cw * ch);
    for r in 0..ch {
        data.extend_from_slice(&dem.elevation.row(r)[..cw]);
    }
    let mut out = dem.clone();
    out.elevation = Grid::from_vec(cw, ch, data).expect("crop size");
    out
}

/// Runs the pipeline on `dem` cropped to [`PIPELINE_CROP`] cells: workspace (default
/// parameters), valleys (the default detector), Hybrid A* between two points a quarter and
/// three quarters along the diagonal, with a small budget.
pub fn pipeline_dem(dem: &Dem) -> Outcome {
    let dem = crop_nw(dem);
    let Ok(terrain) = Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress) else {
        return Outcome::Refused;
    };
    pipeline_terrain(&terrain)
}

/// Valleys and a Hybrid A* plan on `terrain` (see [`pipeline_dem`]).
pub fn pipeline_terrain(terrain: &Terrain) -> Outcome {
    let Ok(valleys) = valley::detect(terrain, &ValleyParams::default(), &mut NoProgress) else {
        return Outcome::Refused;
    };
    let (wm, hm) = terrain.extent();
    let mut problem = Problem::new(
        terrain,
        &valleys,
        (0.25 * wm, 0.25 * hm),
        (0.75 * wm, 0.75 * hm),
    );
    problem.budget = Budget {
        max_expansions: 20_000,
        max_time_s: 5.0,
    };
    let planner = registry::by_name("hybrid-astar", None).expect("built-in planner");
    match planner.plan(&problem, &mut NoProgress) {
        Ok(route) => {
            // The metrics (and the flyability checker) run on every route the CLI writes.
            let _ = crate::metrics::evaluate(&route, terrain, &valleys, &problem.aircraft);
            Outcome::Route
        }
        Err(e) if e.is_outcome() => Outcome::NoRoute,
        Err(_) => Outcome::Refused,
    }
}

/// Bytes → DEM (any format, see [`read_any`]) → [`pipeline_dem`].
pub fn pipeline(name: &str, bytes: &[u8]) -> Outcome {
    match read_any(name, bytes) {
        Ok(dem) => pipeline_dem(&dem),
        Err(_) => Outcome::Refused,
    }
}
