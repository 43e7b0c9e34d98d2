//! GeoTIFF reader on the pure-Rust `tiff` crate.
//!
//! Supported: classic TIFF and BigTIFF, either byte order; strips or tiles; compression none,
//! LZW, Deflate and PackBits; predictors 1 (none), 2 (horizontal) and 3 (floating point);
//! samples signed/unsigned 8/16/32/64-bit integers and 32/64-bit floats; multi-band rasters
//! (band 1 is read, chunky or planar). Georeference from `ModelTransformation` (34264) or
//! `ModelPixelScale` (33550) + `ModelTiepoint` (33922); CRS from the `GeoKeyDirectory` (34735):
//! `GTModelType` (1024), `GTRasterType` (1025), `GeographicType` (2048), `ProjectedCSType`
//! (3072). A user-defined geographic CRS on the WGS 84 datum (`GeogGeodeticDatum` 2050 = 6326)
//! is read as EPSG:4326. Nodata from `GDAL_NODATA` (42113, ASCII); nodata cells become `NaN`.
//!
//! `RasterPixelIsPoint` rasters are shifted by half a pixel so that the stored transform names
//! the outer corner of pixel (0, 0), as GDAL does by default.
//!
//! Before any pixel buffer is allocated, the declared size is checked against
//! [`super::MAX_CELLS`] and against the bytes the file actually holds (every strip/tile must lie
//! inside the file, and no codec can expand data more than [`MAX_EXPANSION`] times), so a small
//! file declaring a giant raster fails fast.
//!
//! Reference: GeoTIFF 1.1 (OGC 19-008r4); TIFF 6.0 and the BigTIFF extension.

use std::io::Cursor;
use std::path::Path;

use tiff::decoder::{Decoder, DecodingResult, Limits};
use tiff::tags::Tag;

use super::read::{FileCrs, ReadResult};
use super::{Dem, DemError, DemFormat, MAX_CELLS};
use crate::grid::{Crs, GeoTransform, Grid, PixelIs};

/// Upper bound on the decompression ratio of any supported codec (LZW with 12-bit codes tops out
/// near 2,730:1, Deflate near 1,032:1, PackBits at 64:1). A file whose strips, so expanded, still
/// cannot hold the declared raster is corrupt.
pub const MAX_EXPANSION: u64 = 4096;

const GT_MODEL_TYPE: u16 = 1024;
const GT_RASTER_TYPE: u16 = 1025;
const GEOGRAPHIC_TYPE: u16 = 2048;
const GEOG_GEODETIC_DATUM: u16 = 2050;
const PROJECTED_CS_TYPE: u16 = 3072;
const USER_DEFINED: u16 = 32767;

/// Reads the width and height from the first IFD without the decoder, so the size limit is
/// enforced even on files the decoder would reject for other reasons.
fn peek_dimensions(bytes: &[u8]) -> Option<(u64, u64)> {
    let le = match bytes.get(..2)? {
        b"II" => true,
        b"MM" => false,
        _ => return None,
    };
    let u16_at = |o: usize| -> Option<u64> {
        let b: [u8; 2] = bytes.get(o..o + 2)?.try_into().ok()?;
        Some(u64::from(if le {
            u16::from_le_bytes(b)
        } else {
            u16::from_be_bytes(b)
        }))
    };
    let u32_at = |o: usize| -> Option<u64> {
        let b: [u8; 4] = bytes.get(o..o + 4)?.try_into().ok()?;
        Some(u64::from(if le {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        }))
    };
    let u64_at = |o: usize| -> Option<u64> {
        let b: [u8; 8] = bytes.get(o..o + 8)?.try_into().ok()?;
        Some(if le {
            u64::from_le_bytes(b)
        } else {
            u64::from_be_bytes(b)
        })
    };
    let big = match u16_at(2)? {
        42 => false,
        43 => true,
        _ => return None,
    };
    let ifd = usize::try_from(if big { u64_at(8)? } else { u32_at(4)? }).ok()?;
    let (count, first, entry_len) = if big {
        (u64_at(ifd)?, ifd + 8, 20)
    } else {
        (u16_at(ifd)?, ifd + 2, 12)
    };
    let (mut w, mut h) = (None, None);
    for i in 0..usize::try_from(count.min(4096)).ok()? {
        let e = first + i * entry_len;
        let tag = u16_at(e)?;
        if tag != 256 && tag != 257 {
            continue;
        }
        let ty = u16_at(e + 2)?;
        let v = if big { e + 12 } else { e + 8 };
        let value = match ty {
            3 => u16_at(v)?,
            4 => u32_at(v)?,
            16 => u64_at(v)?,
            _ => return None,
        };
        if tag == 256 {
            w = Some(value);
        } else {
            h = Some(value);
        }
    }
    Some((w?, h?))
}

/// A band-1 sample reader over the decoder's typed buffer.
fn to_f32<T: Copy>(
    src: &[T],
    stride: usize,
    cells: usize,
    is_nodata: impl Fn(T) -> bool,
    conv: impl Fn(T) -> f32,
) -> Vec<f32> {
    src.iter()
        .step_by(stride)
        .take(cells)
        .map(|&v| if is_nodata(v) { f32::NAN } else { conv(v) })
        .collect()
}

/// Parses the `GDAL_NODATA` string (`"-32768"`, `"nan"`, `"-3.4028234663852886e+38"`).
fn parse_nodata(s: &str) -> Option<f64> {
    let t = s.trim_matches(|c: char| c == '\0' || c.is_whitespace());
    if t.eq_ignore_ascii_case("nan") || t.eq_ignore_ascii_case("-nan") {
        return Some(f64::NAN);
    }
    t.parse::<f64>().ok()
}

/// Converts a decoded buffer (band 1 at `stride`) to `f32` with nodata as `NaN`.
fn convert(
    result: &DecodingResult,
    stride: usize,
    cells: usize,
    nodata: Option<f64>,
) -> Option<(Vec<f32>, &'static str)> {
    // Integer nodata only matches when it is integral; float nodata compares in the stored type.
    let nd_int = nodata
        .filter(|v| v.fract() == 0.0 && v.is_finite())
        .map(|v| v as i128);
    let ni = |v: i128| nd_int == Some(v);
    Some(match result {
        DecodingResult::U8(b) => (
            to_f32(b, stride, cells, |v| ni(v.into()), f32::from),
            "uint8",
        ),
        DecodingResult::I8(b) => (
            to_f32(b, stride, cells, |v| ni(v.into()), f32::from),
            "int8",
        ),
        DecodingResult::U16(b) => (
            to_f32(b, stride, cells, |v| ni(v.into()), f32::from),
            "uint16",
        ),
        DecodingResult::I16(b) => (
            to_f32(b, stride, cells, |v| ni(v.into()), f32::from),
            "int16",
        ),
        DecodingResult::U32(b) => (
            to_f32(b, stride, cells, |v| ni(v.into()), |v| v as f32),
            "uint32",
        ),
        DecodingResult::I32(b) => (
            to_f32(b, stride, cells, |v| ni(v.into()), |v| v as f32),
            "int32",
        ),
        DecodingResult::U64(b) => (
            to_f32(b, stride, cells, |v| ni(v.into()), |v| v as f32),
            "uint64",
        ),
        DecodingResult::I64(b) => (
            to_f32(b, stride, cells, |v| ni(v.into()), |v| v as f32),
            "int64",
        ),
        DecodingResult::F32(b) => {
            let nd = nodata.map(|v| v as f32);
            (
                to_f32(b, stride, cells, |v| v.is_nan() || Some(v) == nd, |v| v),
                "float32",
            )
        }
        DecodingResult::F64(b) => (
            to_f32(
                b,
                stride,
                cells,
                |v| v.is_nan() || Some(v) == nodata,
                |v| v as f32,
            ),
            "float64",
        ),
        DecodingResult::F16(_) => return None,
    })
}

/// Short GeoKey values by key id (keys stored in other tags are skipped: none of the keys used
/// here is a double or ASCII key).
fn geokeys(dir: &[u16]) -> Vec<(u16, u16)> {
    let n = dir.get(3).copied().unwrap_or(0) as usize;
    (0..n)
        .filter_map(|i| {
            let k = dir.get(4 + 4 * i..8 + 4 * i)?;
            (k[1] == 0 && k[2] == 1).then_some((k[0], k[3]))
        })
        .collect()
}

pub(crate) fn read(path: &Path, bytes: &[u8]) -> ReadResult {
    let corrupt = |reason: String| DemError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    let tiff_err = |what: &str, e: tiff::TiffError| {
        corrupt(format!(
            "not a readable TIFF ({what}: {e}); the file may be truncated or corrupt"
        ))
    };
    if let Some((w, h)) = peek_dimensions(bytes)
        && w.saturating_mul(h) > MAX_CELLS
    {
        return Err(DemError::TooLarge {
            path: path.to_path_buf(),
            width: w,
            height: h,
            limit: MAX_CELLS,
        });
    }
    let mut limits = Limits::default();
    limits.decoding_buffer_size = usize::try_from(MAX_CELLS * 8).unwrap_or(usize::MAX);
    limits.intermediate_buffer_size = limits.decoding_buffer_size;
    limits.ifd_value_size = 64 << 20;
    let mut dec = Decoder::new(Cursor::new(bytes))
        .map_err(|e| tiff_err("header", e))?
        .with_limits(limits);
    let (w, h) = dec.dimensions().map_err(|e| tiff_err("dimensions", e))?;
    let (w64, h64) = (u64::from(w), u64::from(h));
    let cells = w64 * h64;
    if cells > MAX_CELLS {
        return Err(DemError::TooLarge {
            path: path.to_path_buf(),
            width: w64,
            height: h64,
            limit: MAX_CELLS,
        });
    }

    let u16_tag = |dec: &mut Decoder<Cursor<&[u8]>>, tag: Tag, default: u16| {
        dec.find_tag(tag)
            .ok()
            .flatten()
            .and_then(|v| v.into_u16_vec().ok())
            .and_then(|v| v.first().copied())
            .unwrap_or(default)
    };
    let samples = u16_tag(&mut dec, Tag::SamplesPerPixel, 1).max(1);
    let bits = u16_tag(&mut dec, Tag::BitsPerSample, 1);
    let sample_format = u16_tag(&mut dec, Tag::SampleFormat, 1);
    let planar = u16_tag(&mut dec, Tag::PlanarConfiguration, 1) == 2;
    let compression = u16_tag(&mut dec, Tag::Compression, 1);
    if !matches!(bits, 8 | 16 | 32 | 64) || !matches!(sample_format, 1..=3) {
        return Err(corrupt(format!(
            "unsupported sample type: {bits}-bit, SampleFormat {sample_format} (supported: 8/16/32-bit integers, 32/64-bit floats)"
        )));
    }
    if sample_format == 3 && bits < 32 {
        return Err(corrupt(format!(
            "unsupported sample type: {bits}-bit float (supported: 32/64-bit floats)"
        )));
    }

    // Every strip/tile must lie inside the file, and together they must be able to hold the
    // declared raster; checked before the pixel buffer is allocated.
    let tiled = dec.find_tag(Tag::TileOffsets).ok().flatten().is_some();
    let (off_tag, cnt_tag) = if tiled {
        (Tag::TileOffsets, Tag::TileByteCounts)
    } else {
        (Tag::StripOffsets, Tag::StripByteCounts)
    };
    let offsets = dec
        .get_tag(off_tag)
        .and_then(|v| v.into_u64_vec())
        .map_err(|e| tiff_err("strip/tile offsets", e))?;
    let counts = dec
        .get_tag(cnt_tag)
        .and_then(|v| v.into_u64_vec())
        .map_err(|e| tiff_err("strip/tile byte counts", e))?;
    let len = bytes.len() as u64;
    let mut stored = 0u64;
    for (i, (&o, &c)) in offsets.iter().zip(&counts).enumerate() {
        if o.saturating_add(c) > len {
            return Err(corrupt(format!(
                "truncated: {} {i} spans bytes {o}..{} but the file has only {len} bytes",
                if tiled { "tile" } else { "strip" },
                o.saturating_add(c)
            )));
        }
    }
    // Bytes the chunks can hold: the union of their ranges, so chunks sharing (or overlapping)
    // one range of the file count it once (1,600 tile offsets pointing at one tile must not
    // pass for 1,600 tiles of data).
    let mut ranges: Vec<(u64, u64)> = offsets
        .iter()
        .zip(&counts)
        .filter(|&(_, &c)| c > 0)
        .map(|(&o, &c)| (o, o + c))
        .collect();
    ranges.sort_unstable();
    let mut end = 0u64;
    for (a, b) in ranges {
        let a = a.max(end);
        if b > a {
            stored += b - a;
            end = b;
        }
    }
    let bands_read = if planar { 1 } else { u64::from(samples) };
    let needed = cells * bands_read * u64::from(bits / 8);
    let max_ratio = if compression == 1 { 1 } else { MAX_EXPANSION };
    // Padding of edge tiles and further planes only add to what is stored, so `needed` is a
    // lower bound.
    if needed > stored.saturating_mul(max_ratio) {
        return Err(corrupt(format!(
            "declares {w} x {h} x {samples} samples ({needed} bytes) but its {} hold only {stored} bytes: truncated or corrupt",
            if tiled { "tiles" } else { "strips" }
        )));
    }

    // Georeference.
    let f64_tag = |dec: &mut Decoder<Cursor<&[u8]>>, tag: Tag| {
        dec.find_tag(tag)
            .ok()
            .flatten()
            .and_then(|v| v.into_f64_vec().ok())
    };
    let scale = f64_tag(&mut dec, Tag::ModelPixelScaleTag);
    let tie = f64_tag(&mut dec, Tag::ModelTiepointTag);
    let matrix = f64_tag(&mut dec, Tag::ModelTransformationTag);
    let mut transform = match (matrix, scale, tie) {
        (Some(m), _, _) if m.len() >= 8 => GeoTransform([m[3], m[0], m[1], m[7], m[4], m[5]]),
        // With several tiepoints plus a scale, the first one anchors the grid (as in GDAL).
        (_, Some(s), Some(t)) if s.len() >= 2 && t.len() >= 6 => {
            GeoTransform::north_up(t[3] - t[0] * s[0], t[4] + t[1] * s[1], s[0], s[1])
        }
        (_, None, Some(t)) if t.len() > 6 => {
            return Err(corrupt(format!(
                "georeferenced by {} tiepoints without ModelPixelScale (a warped grid), which is not supported",
                t.len() / 6
            )));
        }
        _ => {
            return Err(corrupt(
                "no georeference: neither ModelTransformation (34264) nor ModelPixelScale (33550) + ModelTiepoint (33922)".into(),
            ));
        }
    };
    let c = transform.0;
    let det = c[1] * c[5] - c[2] * c[4];
    if c.iter().any(|v| !v.is_finite()) || det == 0.0 {
        return Err(corrupt(format!(
            "georeference is degenerate (transform {c:?})"
        )));
    }

    // GeoKeys.
    let keys = dec
        .find_tag(Tag::GeoKeyDirectoryTag)
        .ok()
        .flatten()
        .and_then(|v| v.into_u16_vec().ok())
        .map(|d| geokeys(&d));
    let key = |id: u16| {
        keys.as_ref()
            .and_then(|k| k.iter().find(|(k, _)| *k == id).map(|&(_, v)| v))
    };
    let pixel_is = if key(GT_RASTER_TYPE) == Some(2) {
        PixelIs::Point
    } else {
        PixelIs::Area
    };
    if pixel_is == PixelIs::Point {
        let c = &mut transform.0;
        c[0] -= 0.5 * (c[1] + c[2]);
        c[3] -= 0.5 * (c[4] + c[5]);
    }
    let file_crs = if keys.is_none() {
        FileCrs::Absent
    } else {
        let model = key(GT_MODEL_TYPE);
        let projected = key(PROJECTED_CS_TYPE);
        let geographic = key(GEOGRAPHIC_TYPE);
        let code = match model {
            Some(1) => projected.map(|p| (p, "ProjectedCSType")),
            Some(2) => geographic.map(|g| (g, "GeographicType")),
            _ => projected
                .map(|p| (p, "ProjectedCSType"))
                .or(geographic.map(|g| (g, "GeographicType"))),
        };
        match code {
            Some((USER_DEFINED, "GeographicType")) if key(GEOG_GEODETIC_DATUM) == Some(6326) => {
                FileCrs::Known(Crs::wgs84())
            }
            Some((USER_DEFINED, what)) => FileCrs::Unresolved(DemError::UnreadableCrs {
                path: path.to_path_buf(),
                detail: format!("the GeoKeys hold a user-defined {what} (32767)"),
            }),
            Some((code, _)) => match Crs::from_epsg(u32::from(code)) {
                Ok(crs) => FileCrs::Known(crs),
                Err(source) => FileCrs::Unresolved(DemError::Crs {
                    path: path.to_path_buf(),
                    source,
                }),
            },
            None if model == Some(3) => FileCrs::Unresolved(DemError::UnreadableCrs {
                path: path.to_path_buf(),
                detail: "geocentric model type is not a raster CRS".into(),
            }),
            None => FileCrs::Absent,
        }
    };

    let nodata = dec
        .find_tag(Tag::GdalNodata)
        .ok()
        .flatten()
        .and_then(|v| v.into_string().ok())
        .and_then(|s| parse_nodata(&s));

    let result = dec.read_image().map_err(|e| tiff_err("pixel data", e))?;
    let ncells = cells as usize;
    let stride = if planar { 1 } else { usize::from(samples) };
    let (data, sample_type) = convert(&result, stride, ncells, nodata)
        .ok_or_else(|| corrupt("unsupported sample type: 16-bit float".into()))?;
    drop(result);
    let elevation = Grid::from_vec(w as usize, h as usize, data).ok_or_else(|| {
        corrupt(format!(
            "pixel data holds fewer than the declared {w} x {h} cells"
        ))
    })?;
    let dem = Dem {
        elevation,
        transform,
        crs: None,
        nodata,
        pixel_is,
        format: DemFormat::GeoTiff,
        sample_type: sample_type.into(),
        path: path.to_path_buf(),
    };
    Ok((dem, file_crs))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nodata_strings() {
        assert_eq!(parse_nodata("-32768\0"), Some(-32768.0));
        assert!(parse_nodata("nan").unwrap().is_nan());
        assert_eq!(parse_nodata(" 65535 "), Some(65535.0));
        assert_eq!(parse_nodata("x"), None);
    }

    #[test]
    fn geokey_parsing_skips_indirect_keys() {
        let dir = [
            1, 1, 0, 3, 1024, 0, 1, 2, 1026, 34737, 7, 0, 2048, 0, 1, 4326,
        ];
        assert_eq!(geokeys(&dir), vec![(1024, 2), (2048, 4326)]);
        assert_eq!(geokeys(&[1, 1, 0, 5]), vec![]);
    }

    #[test]
    fn peek_reads_dimensions_of_both_kinds() {
        // Classic little-endian: IFD at 8 with 2 entries.
        let mut b = b"II*\0\x08\0\0\0".to_vec();
        b.extend_from_slice(&2u16.to_le_bytes());
        for (tag, v) in [(256u16, 100_000u32), (257, 7)] {
            b.extend_from_slice(&tag.to_le_bytes());
            b.extend_from_slice(&4u16.to_le_bytes());
            b.extend_from_slice(&1u32.to_le_bytes());
            b.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(peek_dimensions(&b), Some((100_000, 7)));
        assert_eq!(peek_dimensions(&b[..12]), None);
        assert_eq!(peek_dimensions(b"garbage"), None);
    }
}
