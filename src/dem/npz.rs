//! NumPy `.npz` reader for the matplotlib sample-data DEM layout.
//!
//! An `.npz` is a zip archive (stored or deflated members) of `.npy` arrays. The layout read
//! here is matplotlib's `jacksboro_fault_dem.npz`: `elevation` (rows x cols, row 0 north) plus
//! 0-d float64 `dx`, `dy`, `xmin`, `xmax`, `ymin`, `ymax` giving the outer edges of the grid in
//! lon/lat degrees. matplotlib's file swaps `ymin` and `ymax` by name, so the north edge is
//! taken as `max(ymin, ymax)`. The CRS is WGS 84 geographic (the sample data is NAD83/WGS 84
//! lon/lat, metre-level identical).
//!
//! `.npy` headers (format versions 1-3) are parsed for `descr` (`<`/`>`/`|` byte order, kind
//! `i`/`u`/`f`, 1/2/4/8 bytes), `fortran_order` (must be `False`) and `shape`.
//!
//! Reference: NumPy Enhancement Proposal 1, "A simple file format for NumPy arrays".

use std::io::{Cursor, Read};
use std::path::Path;

use super::read::{FileCrs, ReadResult};
use super::{Dem, DemError, DemFormat, MAX_CELLS};
use crate::grid::{Crs, GeoTransform, Grid, PixelIs};

/// An `.npy` element type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dtype {
    /// `b'i'`, `b'u'` or `b'f'`.
    pub kind: u8,
    /// Bytes per element.
    pub size: usize,
    /// Little-endian (true) or big-endian.
    pub little: bool,
}

impl Dtype {
    /// NumPy-like name (`int16`, `float32`, ...).
    pub fn name(&self) -> String {
        let k = match self.kind {
            b'i' => "int",
            b'u' => "uint",
            _ => "float",
        };
        format!("{k}{}", self.size * 8)
    }
}

/// A parsed `.npy` header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NpyHeader {
    /// Element type.
    pub dtype: Dtype,
    /// Shape (empty for a 0-d scalar).
    pub shape: Vec<u64>,
    /// Offset of the data after the header.
    pub data_offset: usize,
}

/// Parses an `.npy` header; the error says what is wrong.
pub fn parse_npy_header(b: &[u8]) -> Result<NpyHeader, String> {
    if b.len() < 10 || &b[..6] != b"\x93NUMPY" {
        return Err("not an .npy array (missing \\x93NUMPY magic)".into());
    }
    let (hlen, start): (usize, usize) = match b[6] {
        1 => (usize::from(u16::from_le_bytes([b[8], b[9]])), 10),
        2 | 3 if b.len() >= 12 => (u32::from_le_bytes([b[8], b[9], b[10], b[11]]) as usize, 12),
        v => return Err(format!("unsupported .npy format version {v}")),
    };
    let header = b
        .get(start..start.saturating_add(hlen))
        .ok_or("truncated .npy header")?;
    let header = std::str::from_utf8(header).map_err(|_| ".npy header is not text")?;
    let field = |name: &str| -> Result<&str, String> {
        let key = format!("'{name}'");
        let i = header
            .find(&key)
            .ok_or_else(|| format!(".npy header lacks '{name}'"))?;
        let rest = header[i + key.len()..].trim_start();
        rest.strip_prefix(':')
            .map(str::trim_start)
            .ok_or_else(|| format!(".npy header: '{name}' has no value"))
    };
    let descr = field("descr")?;
    let descr = descr
        .strip_prefix('\'')
        .and_then(|d| d.split('\'').next())
        .ok_or("descr is not a simple type string")?;
    let db = descr.as_bytes();
    if db.len() < 3 || !matches!(db[1], b'i' | b'u' | b'f') {
        return Err(format!("unsupported dtype '{descr}'"));
    }
    let little = match db[0] {
        b'<' | b'|' | b'=' => true,
        b'>' => false,
        _ => return Err(format!("unsupported dtype '{descr}'")),
    };
    let size: usize = descr[2..]
        .parse()
        .map_err(|_| format!("unsupported dtype '{descr}'"))?;
    let ok = match db[1] {
        b'i' | b'u' => matches!(size, 1 | 2 | 4 | 8),
        b'f' => matches!(size, 4 | 8),
        _ => false,
    };
    if !ok {
        return Err(format!(
            "unsupported dtype '{descr}' (supported: signed/unsigned integers, float32/64)"
        ));
    }
    if !field("fortran_order")?.starts_with("False") {
        return Err("Fortran-order arrays are not supported".into());
    }
    let shape = field("shape")?;
    let shape = shape
        .strip_prefix('(')
        .and_then(|s| s.split(')').next())
        .ok_or("shape is not a tuple")?;
    let shape = shape
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.trim_end_matches('L').parse::<u64>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|_| format!("bad shape ({shape})"))?;
    Ok(NpyHeader {
        dtype: Dtype {
            kind: db[1],
            size,
            little,
        },
        shape,
        data_offset: start + hlen,
    })
}

/// Element `i` of raw array data as `f64` (the caller bounds-checks `data`).
#[inline]
fn element(d: Dtype, data: &[u8], i: usize) -> f64 {
    let s = &data[i * d.size..(i + 1) * d.size];
    macro_rules! get {
        ($t:ty) => {{
            let a = s.try_into().unwrap_or_default();
            if d.little {
                <$t>::from_le_bytes(a) as f64
            } else {
                <$t>::from_be_bytes(a) as f64
            }
        }};
    }
    match (d.kind, d.size) {
        (b'i', 1) => get!(i8),
        (b'u', 1) => get!(u8),
        (b'i', 2) => get!(i16),
        (b'u', 2) => get!(u16),
        (b'i', 4) => get!(i32),
        (b'u', 4) => get!(u32),
        (b'i', 8) => get!(i64),
        (b'u', 8) => get!(u64),
        (b'f', 4) => get!(f32),
        _ => get!(f64),
    }
}

pub(crate) fn read(path: &Path, bytes: &[u8]) -> ReadResult {
    let corrupt = |reason: String| DemError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    let mut zip = zip::ZipArchive::new(Cursor::new(bytes))
        .map_err(|e| corrupt(format!("not a readable .npz (zip) archive: {e}")))?;
    let names: Vec<String> = zip
        .file_names()
        .filter_map(Result::ok)
        .map(|n| n.to_string())
        .collect();
    let mut member = |name: &str, max_len: u64| -> Result<Vec<u8>, DemError> {
        let file = format!("{name}.npy");
        let mut f = zip.by_name(&file).map_err(|_| {
            corrupt(format!(
                "the .npz lacks array '{name}' (expected elevation, dx, dy, xmin, xmax, ymin, ymax; found {})",
                names.join(", ")
            ))
        })?;
        if f.size() > max_len {
            return Err(corrupt(format!(
                "array '{name}' declares {} bytes, beyond the reader's limit of {max_len}",
                f.size()
            )));
        }
        // Deflate expands at most about 1032:1; a member declaring more is corrupt, and the
        // declared size is not trusted for the allocation beyond that bound.
        if f.size()
            > f.compressed_size()
                .saturating_mul(1100)
                .saturating_add(4096)
        {
            return Err(corrupt(format!(
                "array '{name}' declares {} bytes from {} compressed bytes: corrupt archive",
                f.size(),
                f.compressed_size()
            )));
        }
        let mut out = Vec::with_capacity(f.size() as usize);
        (&mut f)
            .take(max_len)
            .read_to_end(&mut out)
            .map_err(|e| corrupt(format!("cannot decompress '{file}': {e}")))?;
        Ok(out)
    };
    let scalar = |raw: &[u8], name: &str| -> Result<f64, DemError> {
        let h = parse_npy_header(raw).map_err(|e| corrupt(format!("array '{name}': {e}")))?;
        let n: u64 = h.shape.iter().product();
        if n != 1 || raw.len() < h.data_offset + h.dtype.size {
            return Err(corrupt(format!(
                "array '{name}' must be a single number, found shape {:?}",
                h.shape
            )));
        }
        let v = element(h.dtype, &raw[h.data_offset..], 0);
        if !v.is_finite() {
            return Err(corrupt(format!("array '{name}' is not finite ({v})")));
        }
        Ok(v)
    };
    let mut get = |name: &str| member(name, 1 << 16).and_then(|raw| scalar(&raw, name));
    let dx = get("dx")?;
    let dy = get("dy")?;
    let xmin = get("xmin")?;
    let xmax = get("xmax")?;
    let ymin = get("ymin")?;
    let ymax = get("ymax")?;

    let raw = member("elevation", MAX_CELLS * 8 + 4096)?;
    let h = parse_npy_header(&raw).map_err(|e| corrupt(format!("array 'elevation': {e}")))?;
    let [rows, cols] = h.shape[..] else {
        return Err(corrupt(format!(
            "array 'elevation' must be 2-D (rows x cols), found shape {:?}",
            h.shape
        )));
    };
    if rows.saturating_mul(cols) > MAX_CELLS {
        return Err(DemError::TooLarge {
            path: path.to_path_buf(),
            width: cols,
            height: rows,
            limit: MAX_CELLS,
        });
    }
    let n = (rows * cols) as usize;
    let data = &raw[h.data_offset.min(raw.len())..];
    if data.len() < n * h.dtype.size {
        return Err(corrupt(format!(
            "array 'elevation' declares {rows} x {cols} {} values but holds only {} bytes: truncated",
            h.dtype.name(),
            data.len()
        )));
    }
    if dx <= 0.0 || dy <= 0.0 {
        return Err(corrupt(format!(
            "cell size dx = {dx}, dy = {dy} must be positive"
        )));
    }
    // The edges must agree with the cell counts (to 1 % of a cell).
    let west = xmin.min(xmax);
    let north = ymin.max(ymax);
    let ew = ((xmax - xmin).abs() / dx - cols as f64).abs();
    let ns = ((ymax - ymin).abs() / dy - rows as f64).abs();
    if ew > 0.01 || ns > 0.01 {
        return Err(corrupt(format!(
            "bounds x {xmin}..{xmax}, y {ymin}..{ymax} disagree with {cols} x {rows} cells of {dx} x {dy}"
        )));
    }
    let mut out = Vec::with_capacity(n);
    out.extend((0..n).map(|i| {
        let v = element(h.dtype, data, i);
        if v.is_nan() { f32::NAN } else { v as f32 }
    }));
    let elevation = Grid::from_vec(cols as usize, rows as usize, out)
        .ok_or_else(|| corrupt("internal size mismatch".into()))?;
    let dem = Dem {
        elevation,
        transform: GeoTransform::north_up(west, north, dx, dy),
        crs: None,
        nodata: None,
        pixel_is: PixelIs::Area,
        format: DemFormat::Npz,
        sample_type: h.dtype.name(),
        path: path.to_path_buf(),
    };
    Ok((dem, FileCrs::Known(Crs::wgs84())))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
        let mut h = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
        while (h.len() + 11) % 64 != 0 {
            h.push(' ');
        }
        h.push('\n');
        let mut v = b"\x93NUMPY\x01\x00".to_vec();
        v.extend_from_slice(&(h.len() as u16).to_le_bytes());
        v.extend_from_slice(h.as_bytes());
        v.extend_from_slice(data);
        v
    }

    #[test]
    fn headers() {
        let h = parse_npy_header(&npy("<i2", "(344, 403)", &[])).unwrap();
        assert_eq!(h.shape, vec![344, 403]);
        assert_eq!(h.dtype.name(), "int16");
        let h = parse_npy_header(&npy("<f8", "()", &[0; 8])).unwrap();
        assert!(h.shape.is_empty());
        assert!(parse_npy_header(&npy("<c16", "()", &[])).is_err());
        assert!(parse_npy_header(b"PK\x03\x04").is_err());
        assert!(parse_npy_header(&npy("<\u{e9}2", "()", &[])).is_err());
        let b = npy(">f4", "(1,)", &2.5f32.to_be_bytes());
        let h = parse_npy_header(&b).unwrap();
        assert_eq!(element(h.dtype, &b[h.data_offset..], 0), 2.5);
    }
}
