//! DEM readers and writers: GeoTIFF, SRTM `.hgt`, ESRI ASCII grid (and NumPy `.npz` as found in
//! sample data), all into one [`Dem`] type that keeps the native grid exactly as stored.
//!
//! Format is detected by magic bytes first and by extension second; see [`open`].

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::grid::{Crs, CrsError, GeoTransform, Grid, PixelIs};

/// The on-disk format a [`Dem`] was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DemFormat {
    /// TIFF or BigTIFF with GeoTIFF tags.
    GeoTiff,
    /// SRTM `.hgt` raw big-endian int16.
    Hgt,
    /// ESRI ASCII grid (AAIGrid).
    EsriAscii,
    /// NumPy `.npz` archive with an elevation array and bounds (matplotlib sample-data layout).
    Npz,
    /// Made in memory (synthetic terrain, tests).
    Memory,
}

/// A digital elevation model exactly as stored: native grid, georeference, CRS and nodata.
///
/// Elevations are metres as `f32` (converted from feet when the file says so, see [`vertical`]);
/// **nodata cells are `NaN`** whatever the file used, and the
/// file's own nodata value is kept in [`Dem::nodata`] for reporting and writing back.
#[derive(Debug, Clone)]
pub struct Dem {
    /// Elevations (metres), row 0 north; `NaN` marks nodata.
    pub elevation: Grid<f32>,
    /// Pixel-corner georeference in CRS units (see [`crate::grid`] conventions).
    pub transform: GeoTransform,
    /// The CRS, from the file or named by the user; `None` when neither said.
    pub crs: Option<Crs>,
    /// The nodata value declared by the file, if any.
    pub nodata: Option<f64>,
    /// The file's pixel convention (the transform is already converted to corners).
    pub pixel_is: PixelIs,
    /// The format read.
    pub format: DemFormat,
    /// Sample type as stored, e.g. `"int16"`, `"uint16"`, `"float32"`.
    pub sample_type: String,
    /// Where it came from (empty for in-memory DEMs).
    pub path: PathBuf,
}

/// Errors from reading and writing DEMs. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum DemError {
    /// The file does not exist or cannot be opened.
    #[error("{path}: cannot open: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The format could not be recognised from the magic bytes or the extension.
    #[error(
        "{path}: unrecognised DEM format ({detail}); expected GeoTIFF, SRTM .hgt, ESRI ASCII .asc or .npz"
    )]
    UnknownFormat {
        /// The file.
        path: PathBuf,
        /// What was seen.
        detail: String,
    },
    /// The file is empty.
    #[error("{path}: file is empty")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// The file is recognised but its content is malformed, truncated or unsupported.
    #[error("{path}: {reason}")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong, in words a user can act on.
        reason: String,
    },
    /// The raster declares a size beyond the reader's limit (no giant allocation is attempted).
    #[error("{path}: declares {width} x {height} cells, beyond the limit of {limit} cells")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Declared columns.
        width: u64,
        /// Declared rows.
        height: u64,
        /// The limit in cells.
        limit: u64,
    },
    /// Every cell is nodata.
    #[error("{path}: every cell is nodata")]
    AllNodata {
        /// The file.
        path: PathBuf,
    },
    /// The raster carries no CRS and none was given.
    #[error(
        "{path}: the raster has no CRS information; name it with --crs EPSG:<code> (e.g. --crs EPSG:21781)"
    )]
    MissingCrs {
        /// The file.
        path: PathBuf,
    },
    /// The CRS in the file (or given by the user) is unknown or unsupported.
    #[error("{path}: {source}")]
    Crs {
        /// The file.
        path: PathBuf,
        /// The CRS problem.
        source: CrsError,
    },
    /// The file describes its CRS in a way thalweg cannot resolve to a known system (a
    /// user-defined GeoTIFF CRS, a `.prj` without an EPSG authority).
    #[error("{path}: cannot determine the CRS ({detail}); name it with --crs EPSG:<code>")]
    UnreadableCrs {
        /// The file.
        path: PathBuf,
        /// What the file says and why it is not enough.
        detail: String,
    },
    /// Writing a raster failed.
    #[error("{path}: cannot write: {reason}")]
    Write {
        /// The file being written.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
}

/// Where the CRS of an opened [`Dem`] came from (see [`open_detailed`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum CrsSource {
    /// Stated by the file (GeoKeys, `.prj`, or implied by the format as for SRTM `.hgt`).
    File,
    /// Named by the user ([`OpenOptions::crs`]).
    User,
    /// Not stated by the file; inferred by a documented heuristic.
    Assumed {
        /// Why the CRS was assumed, for the user.
        reason: String,
    },
}

/// The largest raster a reader will allocate, in cells (about 1.6 GB as `f32`).
pub const MAX_CELLS: u64 = 400_000_000;

/// Options for [`open_with`].
#[derive(Debug, Clone, Default)]
pub struct OpenOptions {
    /// A CRS to use when the file has none (and to override one that is wrong).
    pub crs: Option<Crs>,
    /// The vertical unit of the stored values, overriding what the file states (see
    /// [`vertical`]); `None` reads it from the file.
    pub z_unit: Option<ZUnit>,
}

/// Opens a DEM, detecting the format. Fails with [`DemError::MissingCrs`] when the file has
/// no CRS; use [`open_with`] to name one.
pub fn open(path: impl AsRef<Path>) -> Result<Dem, DemError> {
    open_with(path, &OpenOptions::default())
}

/// Opens a DEM with options (e.g. a CRS for a raster that carries none).
pub fn open_with(path: impl AsRef<Path>, options: &OpenOptions) -> Result<Dem, DemError> {
    open_full(path, options).map(|(dem, _, _)| dem)
}

/// Like [`open_detailed`], also telling the vertical unit (and datum) the file states or the
/// user named; elevations are converted to metres. See [`vertical`].
pub fn open_full(
    path: impl AsRef<Path>,
    options: &OpenOptions,
) -> Result<(Dem, CrsSource, Vertical), DemError> {
    let path = path.as_ref();
    let (mut dem, crs) = read::open_with(path, options)?;
    let declared = vertical::probe(path, dem.format);
    let v = vertical::resolve(&declared, options.z_unit);
    if v.unit != ZUnit::Metre {
        let k = v.unit.metres();
        for z in dem.elevation.data_mut() {
            *z = (f64::from(*z) * k) as f32;
        }
    }
    Ok((dem, crs, v))
}

/// Like [`open_with`], also telling where the CRS came from (file, user, or a heuristic such as
/// the lon/lat guess for an ESRI ASCII grid without `.prj`).
pub fn open_detailed(
    path: impl AsRef<Path>,
    options: &OpenOptions,
) -> Result<(Dem, CrsSource), DemError> {
    open_full(path, options).map(|(dem, crs, _)| (dem, crs))
}

pub mod asc;
pub mod geotiff;
pub mod hgt;
pub mod npz;
pub(crate) mod read;
mod summary;
pub mod vertical;
pub mod write;

pub use summary::Summary;
pub use vertical::{UnitSource, Vertical, ZUnit};
pub use write::{write_asc, write_geotiff};
