//! SRTM `.hgt` reader: raw big-endian int16, 1201² (3") or 3601² (1") samples by file size,
//! south-west corner from the file name (`N57E011.hgt`), samples on the degree lines
//! (pixel is point), void = -32768.

use std::path::Path;

use super::read::{FileCrs, ReadResult};
use super::{Dem, DemError, DemFormat};
use crate::grid::{Crs, GeoTransform, Grid, PixelIs};

/// The SRTM void value.
pub const VOID: i16 = -32768;

/// Parses `N57E011` style names into the SW corner `(lat, lon)` in whole degrees.
pub fn parse_name(stem: &str) -> Option<(i32, i32)> {
    let s = stem.as_bytes();
    if s.len() < 7 {
        return None;
    }
    let ns = match s[0].to_ascii_uppercase() {
        b'N' => 1,
        b'S' => -1,
        _ => return None,
    };
    let lat: i32 = std::str::from_utf8(&s[1..3]).ok()?.parse().ok()?;
    let ew = match s[3].to_ascii_uppercase() {
        b'E' => 1,
        b'W' => -1,
        _ => return None,
    };
    let lon: i32 = std::str::from_utf8(&s[4..7]).ok()?.parse().ok()?;
    if lat > 90 || lon > 180 || !s[1..3].iter().chain(&s[4..7]).all(u8::is_ascii_digit) {
        return None;
    }
    Some((ns * lat, ew * lon))
}

pub(crate) fn read(path: &Path, bytes: &[u8]) -> ReadResult {
    let corrupt = |reason: String| DemError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    let n = match bytes.len() {
        2_884_802 => 1201usize,
        25_934_402 => 3601usize,
        len => {
            return Err(corrupt(format!(
                "SRTM .hgt must be 2,884,802 bytes (1201x1201, 3\") or 25,934,402 bytes (3601x3601, 1\"), found {len} bytes (truncated or not an .hgt)"
            )));
        }
    };
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
    let (lat0, lon0) = parse_name(stem).ok_or_else(|| {
        corrupt(format!(
            "SRTM .hgt file name '{stem}' does not name its SW corner like N57E011 or S33W070"
        ))
    })?;
    let data: Vec<f32> = bytes
        .chunks_exact(2)
        .map(|b| {
            let v = i16::from_be_bytes([b[0], b[1]]);
            if v == VOID { f32::NAN } else { f32::from(v) }
        })
        .collect();
    let step = 1.0 / (n - 1) as f64;
    // Samples sit on the degree lines: the NW sample centre is (lon0, lat0 + 1); the pixel
    // corner is half a step further out.
    let transform = GeoTransform::north_up(
        lon0 as f64 - step / 2.0,
        lat0 as f64 + 1.0 + step / 2.0,
        step,
        step,
    );
    let elevation =
        Grid::from_vec(n, n, data).ok_or_else(|| corrupt("internal size mismatch".into()))?;
    let dem = Dem {
        elevation,
        transform,
        crs: None,
        nodata: Some(f64::from(VOID)),
        pixel_is: PixelIs::Point,
        format: DemFormat::Hgt,
        sample_type: "int16".into(),
        path: path.to_path_buf(),
    };
    Ok((dem, FileCrs::Known(Crs::wgs84())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        assert_eq!(parse_name("S33W070"), Some((-33, -70)));
        assert_eq!(parse_name("n57e011"), Some((57, 11)));
        assert_eq!(parse_name("X33W070"), None);
        assert_eq!(parse_name("S3"), None);
    }
}
