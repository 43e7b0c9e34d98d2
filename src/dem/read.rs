//! Format detection and dispatch to the per-format readers.

use std::path::Path;

use super::{CrsSource, Dem, DemError, DemFormat, OpenOptions};
use crate::grid::Crs;

/// The largest DEM file read, in bytes (8 GiB: an ASCII grid of [`super::MAX_CELLS`] cells).
pub(crate) const MAX_FILE_BYTES: u64 = 8 << 30;

/// Detects the format from the first bytes, then from the extension.
pub(crate) fn detect(path: &Path, head: &[u8]) -> Option<DemFormat> {
    if head.len() >= 4
        && (&head[..4] == b"II*\0"
            || &head[..4] == b"MM\0*"
            || &head[..4] == b"II+\0"
            || &head[..4] == b"MM\0+")
    {
        return Some(DemFormat::GeoTiff);
    }
    if head.len() >= 4 && &head[..4] == b"PK\x03\x04" {
        return Some(DemFormat::Npz);
    }
    let text = String::from_utf8_lossy(&head[..head.len().min(64)]).to_ascii_lowercase();
    if [
        "ncols",
        "nrows",
        "xllcorner",
        "xllcenter",
        "yllcorner",
        "yllcenter",
        "cellsize",
    ]
    .iter()
    .any(|k| text.trim_start().starts_with(k))
    {
        return Some(DemFormat::EsriAscii);
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("hgt") => Some(DemFormat::Hgt),
        Some("tif" | "tiff" | "gtiff") => Some(DemFormat::GeoTiff),
        Some("asc" | "grd") => Some(DemFormat::EsriAscii),
        Some("npz") => Some(DemFormat::Npz),
        _ => None,
    }
}

/// What a reader learnt about the CRS (the [`Dem`] it returns has `crs: None`; the decision is
/// taken here, after the user's override is known).
pub(crate) enum FileCrs {
    /// The file states (or its format implies) this CRS.
    Known(Crs),
    /// The file says nothing; a heuristic suggests this CRS for the given reason.
    Assumed(Crs, String),
    /// The file says nothing.
    Absent,
    /// The file states a CRS that cannot be used; the error to report without an override.
    Unresolved(DemError),
}

/// What every reader returns.
pub(crate) type ReadResult = Result<(Dem, FileCrs), DemError>;

pub(crate) fn open_with(path: &Path, options: &OpenOptions) -> Result<(Dem, CrsSource), DemError> {
    // Regular files only, of known size: a FIFO would block, `/dev/zero` never ends, a folder
    // cannot be read; each gets a clear error before anything is read.
    let meta = std::fs::metadata(path).map_err(|source| DemError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if !meta.is_file() {
        let what = if meta.is_dir() {
            "a directory"
        } else {
            "not a regular file (a device, FIFO or socket)"
        };
        return Err(DemError::Corrupt {
            path: path.to_path_buf(),
            reason: format!("is {what}; a DEM must be a regular file"),
        });
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(DemError::Corrupt {
            path: path.to_path_buf(),
            reason: format!(
                "is {} bytes, beyond the reader's limit of {MAX_FILE_BYTES} bytes; crop it first \
                 (e.g. gdal_translate -projwin)",
                meta.len()
            ),
        });
    }
    let bytes = std::fs::read(path).map_err(|source| DemError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if bytes.is_empty() {
        return Err(DemError::Empty {
            path: path.to_path_buf(),
        });
    }
    let format =
        detect(path, &bytes[..bytes.len().min(512)]).ok_or_else(|| DemError::UnknownFormat {
            path: path.to_path_buf(),
            detail: format!("first bytes {:02x?}", &bytes[..bytes.len().min(8)]),
        })?;
    let (mut dem, file_crs) = match format {
        DemFormat::Hgt => super::hgt::read(path, &bytes)?,
        DemFormat::GeoTiff => super::geotiff::read(path, &bytes)?,
        DemFormat::EsriAscii => super::asc::read(path, &bytes)?,
        DemFormat::Npz => super::npz::read(path, &bytes)?,
        DemFormat::Memory => {
            return Err(DemError::UnknownFormat {
                path: path.to_path_buf(),
                detail: "in-memory DEMs have no file format".into(),
            });
        }
    };
    drop(bytes);
    let source = if let Some(crs) = &options.crs {
        dem.crs = Some(crs.clone());
        CrsSource::User
    } else {
        match file_crs {
            FileCrs::Known(crs) => {
                dem.crs = Some(crs);
                CrsSource::File
            }
            FileCrs::Assumed(crs, reason) => {
                dem.crs = Some(crs);
                CrsSource::Assumed { reason }
            }
            FileCrs::Absent => {
                return Err(DemError::MissingCrs {
                    path: path.to_path_buf(),
                });
            }
            FileCrs::Unresolved(e) => return Err(e),
        }
    };
    check_georeference(&dem).map_err(|reason| DemError::Corrupt {
        path: path.to_path_buf(),
        reason,
    })?;
    if !dem.elevation.data().iter().any(|v| !v.is_nan()) {
        return Err(DemError::AllNodata {
            path: path.to_path_buf(),
        });
    }
    if !dem
        .elevation
        .data()
        .iter()
        .any(|&v| crate::terrain::nodata::is_plausible(v))
    {
        return Err(DemError::Corrupt {
            path: path.to_path_buf(),
            reason: format!(
                "no plausible elevation: all {} cells with a value lie outside -500..9000 m or \
                 are non-finite (an undeclared nodata value, or a wrong vertical unit?)",
                crate::terrain::nodata::count_implausible(dem.elevation.data())
            ),
        });
    }
    Ok((dem, source))
}

/// Rejects georeferences no real raster has: non-finite or singular (zero-size cells)
/// transforms, and geographic rasters reaching beyond the poles or far beyond ±180°.
pub(crate) fn check_georeference(dem: &Dem) -> Result<(), String> {
    let t = &dem.transform;
    if t.0.iter().any(|v| !v.is_finite()) {
        return Err(format!(
            "impossible georeference: the geotransform {:?} has a non-finite term",
            t.0
        ));
    }
    let det = t.0[1] * t.0[5] - t.0[2] * t.0[4];
    if det == 0.0 || !det.is_finite() {
        return Err(format!(
            "impossible georeference: zero-size (or degenerate) cells, geotransform {:?}",
            t.0
        ));
    }
    // Cell sides (CRS units): a cell thinner than a millimetre, or a thousand times longer
    // than it is wide, is no elevation model (a fuzzed TIFF with 4e-258° wide cells made the
    // workspace builder spend a minute and 700 MB on a 32 x 32 grid).
    let col = t.0[1].hypot(t.0[4]);
    let row = t.0[2].hypot(t.0[5]);
    let geographic = dem.crs.as_ref().is_some_and(|c| c.is_geographic());
    let (min_side, unit) = if geographic {
        (1e-8, "°")
    } else {
        (1e-3, " CRS units")
    };
    if col.min(row) < min_side || col.max(row) > 1e4 * col.min(row) {
        return Err(format!(
            "impossible georeference: cells of {col:.3e} x {row:.3e}{unit} (sides below \
             {min_side:e}{unit}, or more than 10000 times longer than wide)"
        ));
    }
    let (w, h) = (dem.elevation.width(), dem.elevation.height());
    let b = t.bounds(w, h);
    if ![b.0, b.1, b.2, b.3].iter().all(|v| v.is_finite()) {
        return Err("impossible georeference: the raster's bounds are not finite".into());
    }
    if dem.crs.as_ref().is_some_and(|c| c.is_geographic()) {
        // Half a cell of slack for pixel-is-point grids whose samples sit on the poles.
        let slack_y = t.0[5].abs().max(t.0[4].abs()) + 1e-9;
        if b.1 < -90.0 - slack_y || b.3 > 90.0 + slack_y {
            return Err(format!(
                "impossible georeference: latitudes {:.6} .. {:.6} reach beyond the poles",
                b.1, b.3
            ));
        }
        if b.0 < -540.0 || b.2 > 540.0 {
            return Err(format!(
                "impossible georeference: longitudes {:.6} .. {:.6} are beyond ±540°",
                b.0, b.2
            ));
        }
    } else if b.0.abs().max(b.1.abs()).max(b.2.abs()).max(b.3.abs()) > 1e9 {
        return Err(format!(
            "impossible georeference: coordinates up to {:.3e} CRS units (beyond 1e9)",
            b.0.abs().max(b.1.abs()).max(b.2.abs()).max(b.3.abs())
        ));
    }
    Ok(())
}
