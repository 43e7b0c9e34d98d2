//! ESRI ASCII grid (AAIGrid) reader and `.prj` interpretation.
//!
//! Header keys (case-insensitive, any order, one per line): `ncols`, `nrows`,
//! `xllcorner`|`xllcenter`, `yllcorner`|`yllcenter`, `cellsize` or `dx` + `dy`, and optional
//! `NODATA_value`. Values follow as whitespace-separated integers or floats, north row first, in
//! any line wrapping; exactly `ncols * nrows` of them. `*llcenter` marks the lower-left *cell
//! centre* (pixel is point); the transform is shifted to the outer corner.
//!
//! CRS: from a `.prj` beside the file (same stem). The WKT's top-level `AUTHORITY["EPSG",..]`
//! (WKT1) or `ID["EPSG",..]` (WKT2) is used; without one, an ESRI WKT naming WGS 84 geographic
//! is EPSG:4326 and `WGS_1984_UTM_Zone_<n><N|S>` is EPSG:326nn/327nn.
//!
//! **No `.prj` heuristic** (documented decision): many grids from OpenTopography and friends
//! ship without `.prj`. When the whole grid lies inside lon −180..180 and lat −90..90 and the
//! cell size is below 1 unit, a metric CRS is implausible (it would be a grid of sub-metre
//! cells within 180 m of a projection's origin), so the grid is taken as WGS 84 lon/lat and the
//! assumption is reported ([`super::CrsSource::Assumed`], shown by `thalweg info`). Otherwise
//! the CRS is missing and must be named with `--crs`.
//!
//! Reference: ESRI, "ESRI ASCII raster format" (ArcGIS documentation); GDAL AAIGrid driver.

use std::path::{Path, PathBuf};

use super::read::{FileCrs, ReadResult};
use super::{Dem, DemError, DemFormat, MAX_CELLS};
use crate::grid::{Crs, GeoTransform, Grid, PixelIs};

/// The `.prj` path beside `path` (`.prj`, else `.PRJ`), when it exists.
pub fn prj_path(path: &Path) -> Option<PathBuf> {
    ["prj", "PRJ"]
        .iter()
        .map(|e| path.with_extension(e))
        .find(|p| p.is_file())
}

/// The EPSG code of a WKT (or ESRI WKT) string, when it can be determined.
pub fn epsg_from_wkt(wkt: &str) -> Option<u32> {
    let w = wkt.trim();
    // The authority of the outermost object sits at bracket depth 1.
    let bytes = w.as_bytes();
    let mut depth = 0usize;
    let mut in_str = false;
    for (i, &b) in bytes.iter().enumerate() {
        match b {
            b'"' => in_str = !in_str,
            b'[' | b'(' if !in_str => depth += 1,
            b']' | b')' if !in_str => depth = depth.saturating_sub(1),
            _ if !in_str && depth == 1 => {
                let rest = &w[i..];
                let upper = rest.get(..10).unwrap_or(rest).to_ascii_uppercase();
                let body = if upper.starts_with("AUTHORITY[") {
                    Some(&rest[10..])
                } else if upper.starts_with("ID[")
                    && (i == 0 || !bytes[i - 1].is_ascii_alphanumeric())
                {
                    Some(&rest[3..])
                } else {
                    None
                };
                if let Some(body) = body {
                    let end = body.find(']')?;
                    let parts: Vec<&str> = body[..end]
                        .split(',')
                        .map(|p| p.trim().trim_matches('"'))
                        .collect();
                    if parts.len() >= 2 && parts[0].eq_ignore_ascii_case("EPSG") {
                        return parts[1].parse().ok();
                    }
                }
            }
            _ => {}
        }
    }
    let upper = w.to_ascii_uppercase();
    let wgs84 = upper.contains("WGS_1984") || upper.contains("WGS 84") || upper.contains("WGS84");
    if upper.starts_with("GEOGCS[") && wgs84 {
        return Some(4326);
    }
    if upper.starts_with("PROJCS[") && wgs84 {
        let i = upper
            .find("UTM_ZONE_")
            .or_else(|| upper.find("UTM ZONE "))?;
        let rest = &upper[i + 9..];
        let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
        let zone: u32 = digits.parse().ok().filter(|z| (1..=60).contains(z))?;
        return match rest[digits.len()..].chars().next()? {
            'N' => Some(32600 + zone),
            'S' => Some(32700 + zone),
            _ => None,
        };
    }
    None
}

/// Reads the CRS of a `.prj` file.
fn read_prj(asc: &Path, prj: &Path) -> FileCrs {
    let text = match std::fs::read_to_string(prj) {
        Ok(t) => t,
        Err(e) => {
            return FileCrs::Unresolved(DemError::UnreadableCrs {
                path: asc.to_path_buf(),
                detail: format!("cannot read {}: {e}", prj.display()),
            });
        }
    };
    match epsg_from_wkt(&text) {
        Some(code) => match Crs::from_epsg(code) {
            Ok(crs) => FileCrs::Known(crs),
            Err(source) => FileCrs::Unresolved(DemError::Crs {
                path: asc.to_path_buf(),
                source,
            }),
        },
        None => FileCrs::Unresolved(DemError::UnreadableCrs {
            path: asc.to_path_buf(),
            detail: format!("{} has no EPSG authority thalweg recognises", prj.display()),
        }),
    }
}

/// A whitespace tokenizer that knows its line number.
struct Tokens<'a> {
    bytes: &'a [u8],
    pos: usize,
    line: usize,
}

impl<'a> Tokens<'a> {
    fn next_token(&mut self) -> Option<(&'a [u8], usize)> {
        while let Some(&b) = self.bytes.get(self.pos) {
            if b == b'\n' {
                self.line += 1;
            } else if !b.is_ascii_whitespace() {
                break;
            }
            self.pos += 1;
        }
        let start = self.pos;
        while self
            .bytes
            .get(self.pos)
            .is_some_and(|b| !b.is_ascii_whitespace())
        {
            self.pos += 1;
        }
        (self.pos > start).then(|| (&self.bytes[start..self.pos], self.line))
    }

    /// True when the next token is a header key (starts with a letter and is not `nan`/`inf`).
    fn peek_is_key(&self) -> bool {
        let mut p = self.pos;
        while self.bytes.get(p).is_some_and(u8::is_ascii_whitespace) {
            p += 1;
        }
        let mut e = p;
        while self.bytes.get(e).is_some_and(|b| !b.is_ascii_whitespace()) {
            e += 1;
        }
        let tok = &self.bytes[p..e];
        tok.first().is_some_and(u8::is_ascii_alphabetic)
            && !["nan", "inf", "infinity"]
                .iter()
                .any(|w| tok.eq_ignore_ascii_case(w.as_bytes()))
    }
}

/// Parses a number token: integers fast, anything else through `f64::from_str`.
#[inline]
fn parse_number(tok: &[u8]) -> Option<f64> {
    let (neg, digits) = match tok.first() {
        Some(b'-') => (true, &tok[1..]),
        Some(b'+') => (false, &tok[1..]),
        _ => (false, tok),
    };
    if !digits.is_empty() && digits.len() <= 15 && digits.iter().all(u8::is_ascii_digit) {
        let v = digits
            .iter()
            .fold(0i64, |a, &d| a * 10 + i64::from(d - b'0'));
        return Some(if neg { -(v as f64) } else { v as f64 });
    }
    std::str::from_utf8(tok).ok()?.parse::<f64>().ok()
}

pub(crate) fn read(path: &Path, bytes: &[u8]) -> ReadResult {
    let corrupt = |reason: String| DemError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    let mut t = Tokens {
        bytes,
        pos: 0,
        line: 1,
    };
    let (mut ncols, mut nrows) = (None, None);
    let (mut xll, mut yll) = (None::<(f64, bool)>, None::<(f64, bool)>);
    let (mut cellsize, mut dx, mut dy, mut nodata) = (None, None, None, None);
    while t.peek_is_key() {
        let Some((key, line)) = t.next_token() else {
            break;
        };
        let key = String::from_utf8_lossy(key).to_ascii_lowercase();
        let Some((val, vline)) = t.next_token() else {
            return Err(corrupt(format!(
                "ESRI ASCII header line {line}: '{key}' has no value (file ends)"
            )));
        };
        let value = parse_number(val).filter(|v| v.is_finite());
        let bad = || {
            corrupt(format!(
                "ESRI ASCII header line {vline}: '{key}' has value '{}', not a number",
                String::from_utf8_lossy(val)
            ))
        };
        let v = value.ok_or_else(bad)?;
        match key.as_str() {
            "ncols" | "nrows" => {
                if v < 1.0 || v.fract() != 0.0 {
                    return Err(corrupt(format!(
                        "ESRI ASCII header line {vline}: {key} must be a positive integer, found '{}'",
                        String::from_utf8_lossy(val)
                    )));
                }
                if key == "ncols" {
                    ncols = Some(v as u64);
                } else {
                    nrows = Some(v as u64);
                }
            }
            "xllcorner" => xll = Some((v, false)),
            "xllcenter" => xll = Some((v, true)),
            "yllcorner" => yll = Some((v, false)),
            "yllcenter" => yll = Some((v, true)),
            "cellsize" => cellsize = Some(v),
            "dx" | "xdim" => dx = Some(v),
            "dy" | "ydim" => dy = Some(v),
            "nodata_value" | "nodata" => nodata = Some(v),
            other => {
                return Err(corrupt(format!(
                    "ESRI ASCII header line {line}: unknown key '{other}' (expected ncols, nrows, xllcorner/xllcenter, yllcorner/yllcenter, cellsize or dx/dy, NODATA_value)"
                )));
            }
        }
    }
    let missing = |what: &str| {
        corrupt(format!(
            "ESRI ASCII header is incomplete or garbled near line {}: missing {what}",
            t.line
        ))
    };
    let ncols = ncols.ok_or_else(|| missing("ncols"))?;
    let nrows = nrows.ok_or_else(|| missing("nrows"))?;
    let (xll, x_center) = xll.ok_or_else(|| missing("xllcorner or xllcenter"))?;
    let (yll, y_center) = yll.ok_or_else(|| missing("yllcorner or yllcenter"))?;
    let (dx, dy) = match (cellsize, dx, dy) {
        (_, Some(dx), Some(dy)) => (dx, dy),
        (Some(c), _, _) => (c, c),
        _ => return Err(missing("cellsize (or dx and dy)")),
    };
    if dx <= 0.0 || dy <= 0.0 {
        return Err(corrupt(format!(
            "ESRI ASCII header: cell size must be positive, found {dx} x {dy}"
        )));
    }
    let cells = ncols.saturating_mul(nrows);
    if cells > MAX_CELLS {
        return Err(DemError::TooLarge {
            path: path.to_path_buf(),
            width: ncols,
            height: nrows,
            limit: MAX_CELLS,
        });
    }
    // Every value takes at least two bytes (digit + separator): a cheap truncation check before
    // allocating.
    let remaining = (bytes.len() - t.pos) as u64;
    if cells > remaining.div_ceil(2) + 1 {
        return Err(corrupt(format!(
            "ESRI ASCII grid declares {ncols} x {nrows} = {cells} values but only {remaining} bytes follow the header (line {}): truncated",
            t.line
        )));
    }
    let n = cells as usize;
    let nodata32 = nodata.map(|v| v as f32);
    let mut data = Vec::with_capacity(n);
    while data.len() < n {
        let Some((tok, line)) = t.next_token() else {
            return Err(corrupt(format!(
                "ESRI ASCII grid declares {ncols} x {nrows} = {cells} values but the file ends at line {} after {} values (row {}): truncated",
                t.line,
                data.len(),
                data.len() as u64 / ncols + 1
            )));
        };
        let v = parse_number(tok).ok_or_else(|| {
            corrupt(format!(
                "ESRI ASCII line {line}: '{}' is not a number (value {} of {cells})",
                String::from_utf8_lossy(&tok[..tok.len().min(40)]),
                data.len() + 1
            ))
        })?;
        // Nodata matches in f64 or after rounding to f32 (e.g. -3.4028234663852886e+38 written
        // as -3.4028235e+38).
        data.push(
            if Some(v) == nodata || Some(v as f32) == nodata32 || v.is_nan() {
                f32::NAN
            } else {
                v as f32
            },
        );
    }
    if let Some((tok, line)) = t.next_token() {
        return Err(corrupt(format!(
            "ESRI ASCII line {line}: more values than ncols x nrows = {cells} (extra value '{}')",
            String::from_utf8_lossy(&tok[..tok.len().min(40)])
        )));
    }
    let west = if x_center { xll - dx / 2.0 } else { xll };
    let south = if y_center { yll - dy / 2.0 } else { yll };
    let north = south + nrows as f64 * dy;
    let transform = GeoTransform::north_up(west, north, dx, dy);
    let pixel_is = if x_center || y_center {
        PixelIs::Point
    } else {
        PixelIs::Area
    };
    let file_crs = match prj_path(path) {
        Some(prj) => read_prj(path, &prj),
        None => {
            let east = west + ncols as f64 * dx;
            if west >= -180.0
                && east <= 180.0
                && south >= -90.0
                && north <= 90.0
                && dx < 1.0
                && dy < 1.0
            {
                FileCrs::Assumed(
                    Crs::wgs84(),
                    format!(
                        "no .prj beside the file; bounds lie within lon/lat range and the cell size ({dx} x {dy}) is below 1, so WGS 84 lon/lat degrees are assumed (override with --crs)"
                    ),
                )
            } else {
                FileCrs::Absent
            }
        }
    };
    let elevation = Grid::from_vec(ncols as usize, nrows as usize, data)
        .ok_or_else(|| corrupt("internal size mismatch".into()))?;
    let dem = Dem {
        elevation,
        transform,
        crs: None,
        nodata,
        pixel_is,
        format: DemFormat::EsriAscii,
        sample_type: "text".into(),
        path: path.to_path_buf(),
    };
    Ok((dem, file_crs))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wkt_authorities() {
        let utm = r#"PROJCS["WGS 84 / UTM zone 11N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563,AUTHORITY["EPSG","7030"]],AUTHORITY["EPSG","6326"]],AUTHORITY["EPSG","4326"]],PROJECTION["Transverse_Mercator"],AUTHORITY["EPSG","32611"]]"#;
        assert_eq!(epsg_from_wkt(utm), Some(32611));
        let esri_geo = r#"GEOGCS["GCS_WGS_1984",DATUM["D_WGS_1984",SPHEROID["WGS_1984",6378137.0,298.257223563]],PRIMEM["Greenwich",0.0],UNIT["Degree",0.0174532925199433]]"#;
        assert_eq!(epsg_from_wkt(esri_geo), Some(4326));
        let esri_utm = r#"PROJCS["WGS_1984_UTM_Zone_33S",GEOGCS["GCS_WGS_1984",DATUM["D_WGS_1984",SPHEROID["WGS_1984",6378137.0,298.257223563]]],PROJECTION["Transverse_Mercator"]]"#;
        assert_eq!(epsg_from_wkt(esri_utm), Some(32733));
        let wkt2 = r#"GEOGCRS["WGS 84",DATUM["World Geodetic System 1984",ELLIPSOID["WGS 84",6378137,298.257223563]],ID["EPSG",4326]]"#;
        assert_eq!(epsg_from_wkt(wkt2), Some(4326));
        assert_eq!(epsg_from_wkt("Projection UTM\nZone 11"), None);
    }

    #[test]
    fn numbers() {
        assert_eq!(parse_number(b"-32768"), Some(-32768.0));
        assert_eq!(parse_number(b"+12"), Some(12.0));
        assert_eq!(parse_number(b"1.5e2"), Some(150.0));
        assert_eq!(parse_number(b"abc"), None);
        assert_eq!(parse_number(b"-"), None);
    }

    fn read_str(s: &str) -> Result<Dem, DemError> {
        read(Path::new("/nonexistent/t.asc"), s.as_bytes()).map(|(d, _)| d)
    }

    #[test]
    fn header_variants() {
        let d = read_str(
            "NCOLS 3\nnrows 2\nXLLCENTER 10\nyllcenter 20\ndx 2\ndy 1\nnodata_value -9999\n1 2 3\n4 -9999 6.5\n",
        )
        .unwrap();
        assert_eq!(d.pixel_is, PixelIs::Point);
        assert_eq!(d.transform, GeoTransform::north_up(9.0, 21.5, 2.0, 1.0));
        assert_eq!(d.elevation.at(2, 1), &6.5);
        assert!(d.elevation.at(1, 1).is_nan());
    }

    #[test]
    fn errors_name_the_line() {
        let e = read_str("ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2\n3 x\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 7") && e.contains("'x'"), "{e}");
        let e = read_str("ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2\n3\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("truncated"), "{e}");
        let e = read_str("ncols 2\nnrows 1\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("more values") && e.contains("line 6"), "{e}");
        let e = read_str("ncols 2\nnrows two\n").unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("nrows"), "{e}");
        let e = read_str("ncols 2\nnrows 1\nxllcorner 0\n1 2\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing yllcorner"), "{e}");
    }
}
