//! Format detection and dispatch to the per-format readers.

use std::path::Path;

use super::{CrsSource, Dem, DemError, DemFormat, OpenOptions};
use crate::grid::Crs;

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
    if !dem.elevation.data().iter().any(|v| !v.is_nan()) {
        return Err(DemError::AllNodata {
            path: path.to_path_buf(),
        });
    }
    Ok((dem, source))
}
