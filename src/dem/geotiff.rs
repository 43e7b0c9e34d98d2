//! GeoTIFF reader on the pure-Rust `tiff` crate.
//!
//! Supported: classic TIFF and BigTIFF, either byte order; strips or tiles; compression none,
//! LZW, Deflate and PackBits; predictors 1 (none), 2 (horizontal) and 3 (floating point);
//! samples signed/unsigned 8/16/32/64-bit integers and 32/64-bit floats; multi-band rasters
//! (band 1 is read, chunky or planar). Georeference from `ModelTransformation` (34264) or
//! `ModelPixelScale` (33550) + `ModelTiepoint` (33922); CRS from the `GeoKeyDirectory` (34735):
//! `GTModelType` (1024), `GTRasterType` (1025), `GeographicType` (2048), `ProjectedCSType`
//! (3072). A user-defined geographic CRS on the WGS 84 datum (`GeogGeodeticDatum` 2050 = 6326)
//! is read as EPSG:4326; a user-defined transverse Mercator on WGS 84 (`ProjCoordTrans` 1, its
//! parameters in `GeoDoubleParams` 34736) as that projection. Nodata from `GDAL_NODATA` (42113, ASCII); nodata cells become `NaN`.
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

/// Largest tag value read (bytes), text tags included.
const MAX_ASCII_TAG: u64 = 64 << 20;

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
        let b: [u8; 2] = bytes.get(o..o.checked_add(2)?)?.try_into().ok()?;
        Some(u64::from(if le {
            u16::from_le_bytes(b)
        } else {
            u16::from_be_bytes(b)
        }))
    };
    let u32_at = |o: usize| -> Option<u64> {
        let b: [u8; 4] = bytes.get(o..o.checked_add(4)?)?.try_into().ok()?;
        Some(u64::from(if le {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        }))
    };
    let u64_at = |o: usize| -> Option<u64> {
        let b: [u8; 8] = bytes.get(o..o.checked_add(8)?)?.try_into().ok()?;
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
        (u64_at(ifd)?, ifd.checked_add(8)?, 20)
    } else {
        (u16_at(ifd)?, ifd.checked_add(2)?, 12)
    };
    let (mut w, mut h) = (None, None);
    for i in 0..usize::try_from(count.min(4096)).ok()? {
        // Offsets come from the file: checked, so a header pointing near the end of the address
        // space is "not a TIFF we can read", not an overflow.
        let e = first.checked_add(i.checked_mul(entry_len)?)?;
        let tag = u16_at(e)?;
        let ty = u16_at(e.checked_add(2)?)?;
        if ty == 2 {
            let n4 = e.checked_add(4)?;
            let n = if big { u64_at(n4)? } else { u32_at(n4)? };
            if n > MAX_ASCII_TAG {
                // The decoder would refuse it too, but printing a debug line on stderr.
                return Some((u64::MAX, n));
            }
        }
        if tag != 256 && tag != 257 {
            continue;
        }
        let v = e.checked_add(if big { 12 } else { 8 })?;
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
/// The double-valued GeoKeys of a directory (`TIFFTagLocation` 34736, count 1): `(key id,
/// value)` from the `GeoDoubleParams` array `doubles`.
fn geokeys_f64(dir: &[u16], doubles: &[f64]) -> Vec<(u16, f64)> {
    let n = dir.get(3).copied().unwrap_or(0) as usize;
    (0..n)
        .filter_map(|i| {
            let k = dir.get(4 + 4 * i..8 + 4 * i)?;
            if k[1] != 34736 || k[2] != 1 {
                return None;
            }
            doubles.get(k[3] as usize).map(|&v| (k[0], v))
        })
        .collect()
}

/// A user-defined projected CRS from the GeoKeys: a transverse Mercator (`ProjCoordTrans` 1)
/// on WGS 84 (`GeographicType` 4326 or datum 6326) in metres, with its natural origin, false
/// easting/northing and scale (`ProjNatOriginLong/Lat` 3080/3081, `ProjFalseEasting/Northing`
/// 3082/3083, `ProjScaleAtNatOrigin` 3092). The one thalweg writes for workspaces beyond a UTM
/// zone; GDAL writes the same. Else a message naming what is missing.
fn user_defined_tm(
    key: &dyn Fn(u16) -> Option<u16>,
    dbl: &dyn Fn(u16) -> Option<f64>,
) -> Result<Crs, String> {
    if key(3075) != Some(1) {
        return Err(format!(
            "the GeoKeys hold a user-defined ProjectedCSType (32767) with coordinate \
             transformation {:?}; only transverse Mercator (1) is read",
            key(3075)
        ));
    }
    let wgs84 = key(GEOGRAPHIC_TYPE) == Some(4326) || key(GEOG_GEODETIC_DATUM) == Some(6326);
    if !wgs84 {
        return Err("the user-defined transverse Mercator is not on WGS 84".into());
    }
    if key(3076).is_some_and(|u| u != 9001) {
        return Err(format!(
            "the user-defined transverse Mercator is in linear unit {:?}, not metres (9001)",
            key(3076)
        ));
    }
    let lon0 = dbl(3080).ok_or("the user-defined transverse Mercator has no central meridian")?;
    let lat0 = dbl(3081).unwrap_or(0.0);
    let fe = dbl(3082).unwrap_or(0.0);
    let fnorth = dbl(3083).unwrap_or(0.0);
    let k0 = dbl(3092).unwrap_or(1.0);
    let finite = [lon0, lat0, fe, fnorth, k0].iter().all(|v| v.is_finite());
    if !(finite && k0 > 0.5 && k0 < 2.0) || lat0.abs() > 90.0 {
        return Err(format!(
            "the user-defined transverse Mercator has absurd parameters (lon0 {lon0}, lat0 \
             {lat0}, k0 {k0})"
        ));
    }
    let exact = lat0 == 0.0
        && fe == crate::terrain::utm::FALSE_EASTING_M
        && (fnorth == 0.0 || fnorth == crate::terrain::utm::FALSE_NORTHING_SOUTH_M)
        && k0 > 0.9
        && k0 < 1.1;
    if exact {
        Crs::transverse_mercator(lon0, k0, fnorth).map_err(|e| e.to_string())
    } else {
        Crs::parse(&format!(
            "+proj=tmerc +lat_0={lat0} +lon_0={lon0} +k={k0} +x_0={fe} +y_0={fnorth} \
             +datum=WGS84 +units=m +no_defs"
        ))
        .map_err(|e| e.to_string())
    }
}

fn geokeys(dir: &[u16]) -> Vec<(u16, u16)> {
    let n = dir.get(3).copied().unwrap_or(0) as usize;
    (0..n)
        .filter_map(|i| {
            let k = dir.get(4 + 4 * i..8 + 4 * i)?;
            (k[1] == 0 && k[2] == 1).then_some((k[0], k[3]))
        })
        .collect()
}

/// What [`inspect`] learns from the first IFD: the raster's layout, georeference and CRS.
pub(crate) struct TiffInfo {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Pixel-corner transform.
    pub transform: GeoTransform,
    /// The file's pixel convention.
    pub pixel_is: PixelIs,
    /// `GDAL_NODATA`.
    pub nodata: Option<f64>,
    /// The CRS the GeoKeys state.
    pub file_crs: FileCrs,
    /// Separate planes (band 1 is the first plane's chunks).
    pub planar: bool,
    /// Samples per pixel.
    pub samples: u16,
    /// Byte ranges `(offset, length)` of every chunk (strip or tile), in chunk order.
    pub chunks: Vec<(u64, u64)>,
    /// `STATISTICS_MINIMUM` / `STATISTICS_MAXIMUM` of band 1 from `GDAL_METADATA` (42112),
    /// when stated and not approximate (read by the remote COG source, feature `http`).
    #[cfg_attr(not(feature = "http"), allow(dead_code))]
    pub stats: Option<(f64, f64)>,
}

/// The exact band-1 statistics in a `GDAL_METADATA` document.
fn parse_stats(xml: &str) -> Option<(f64, f64)> {
    let doc = roxmltree::Document::parse(xml.trim_end_matches('\0')).ok()?;
    let item = |name: &str| {
        doc.descendants()
            .find(|n| {
                n.has_tag_name("Item")
                    && n.attribute("name") == Some(name)
                    && n.attribute("sample").is_none_or(|s| s.trim() == "0")
                    && n.attribute("role").is_none()
            })
            .and_then(|n| n.text())
            .map(str::trim)
    };
    if item("STATISTICS_APPROXIMATE").is_some_and(|v| v.eq_ignore_ascii_case("yes")) {
        return None;
    }
    let lo = item("STATISTICS_MINIMUM")?.parse::<f64>().ok()?;
    let hi = item("STATISTICS_MAXIMUM")?.parse::<f64>().ok()?;
    (lo.is_finite() && hi.is_finite() && lo <= hi).then_some((lo, hi))
}

fn tiff_err(path: &Path, what: &str, e: tiff::TiffError) -> DemError {
    DemError::Corrupt {
        path: path.to_path_buf(),
        reason: format!("not a readable TIFF ({what}: {e}); the file may be truncated or corrupt"),
    }
}

/// The decoder limits used for every GeoTIFF.
pub(crate) fn limits() -> Limits {
    let mut limits = Limits::default();
    limits.decoding_buffer_size = usize::try_from(MAX_CELLS * 8).unwrap_or(usize::MAX);
    limits.intermediate_buffer_size = limits.decoding_buffer_size;
    limits.ifd_value_size = MAX_ASCII_TAG as usize;
    limits
}

/// The limits while the header's tags are read ([`inspect`]): a tag's values must be in the
/// file, so a tag may hold at most as many values as the file has bytes. The `tiff` crate
/// allocates a tag's value vector (tens of bytes per value) from the count the file declares
/// before it reads them, so a tiny file declaring a huge count would otherwise ask for
/// gigabytes (found by fuzzing); this bounds that allocation by 64 bytes per byte of file.
pub(crate) fn tag_limits(len: u64) -> Limits {
    let mut l = limits();
    let by_file = usize::try_from(len.saturating_mul(64)).unwrap_or(usize::MAX);
    l.decoding_buffer_size = l.decoding_buffer_size.min(by_file.max(4096));
    l
}

/// Checks the first bytes of a TIFF (the first IFD's dimensions and text-tag sizes) before any
/// decoder is made; `head` may be a prefix of the file.
pub(crate) fn precheck(path: &Path, head: &[u8]) -> Result<(), DemError> {
    if let Some((u64::MAX, n)) = peek_dimensions(head) {
        return Err(DemError::Corrupt {
            path: path.to_path_buf(),
            reason: format!("a text tag declares {n} bytes, beyond the limit of {MAX_ASCII_TAG}"),
        });
    }
    if let Some((w, h)) = peek_dimensions(head)
        && w.saturating_mul(h) > MAX_CELLS
    {
        return Err(DemError::TooLarge {
            path: path.to_path_buf(),
            width: w,
            height: h,
            limit: MAX_CELLS,
        });
    }
    Ok(())
}

/// Reads the first IFD of a GeoTIFF of `len` bytes: size, sample layout, chunk ranges (each
/// checked to lie inside the file and, together, to be able to hold the raster), georeference,
/// CRS and nodata. No pixel is read.
pub(crate) fn inspect<R: std::io::Read + std::io::Seek>(
    path: &Path,
    dec: &mut Decoder<R>,
    len: u64,
) -> Result<TiffInfo, DemError> {
    let corrupt = |reason: String| DemError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    let (w, h) = dec
        .dimensions()
        .map_err(|e| tiff_err(path, "dimensions", e))?;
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

    fn u16_tag<R: std::io::Read + std::io::Seek>(
        dec: &mut Decoder<R>,
        tag: Tag,
        default: u16,
    ) -> u16 {
        dec.find_tag(tag)
            .ok()
            .flatten()
            .and_then(|v| v.into_u16_vec().ok())
            .and_then(|v| v.first().copied())
            .unwrap_or(default)
    }
    let samples = u16_tag(dec, Tag::SamplesPerPixel, 1).max(1);
    let bits = u16_tag(dec, Tag::BitsPerSample, 1);
    let sample_format = u16_tag(dec, Tag::SampleFormat, 1);
    let planar = u16_tag(dec, Tag::PlanarConfiguration, 1) == 2;
    let compression = u16_tag(dec, Tag::Compression, 1);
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
        .map_err(|e| tiff_err(path, "strip/tile offsets", e))?;
    let counts = dec
        .get_tag(cnt_tag)
        .and_then(|v| v.into_u64_vec())
        .map_err(|e| tiff_err(path, "strip/tile byte counts", e))?;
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
    let chunks: Vec<(u64, u64)> = offsets
        .iter()
        .copied()
        .zip(counts.iter().copied())
        .collect();

    // Georeference.
    fn f64_tag<R: std::io::Read + std::io::Seek>(
        dec: &mut Decoder<R>,
        tag: Tag,
    ) -> Option<Vec<f64>> {
        dec.find_tag(tag)
            .ok()
            .flatten()
            .and_then(|v| v.into_f64_vec().ok())
    }
    let scale = f64_tag(dec, Tag::ModelPixelScaleTag);
    let tie = f64_tag(dec, Tag::ModelTiepointTag);
    let matrix = f64_tag(dec, Tag::ModelTransformationTag);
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

    // GeoKeys (the directory read once; the double-valued keys only for a user-defined
    // projected CRS, the one case that needs them).
    let dir = dec
        .find_tag(Tag::GeoKeyDirectoryTag)
        .ok()
        .flatten()
        .and_then(|v| v.into_u16_vec().ok());
    let keys = dir.as_deref().map(geokeys);
    let key = |id: u16| {
        keys.as_ref()
            .and_then(|k| k.iter().find(|(k, _)| *k == id).map(|&(_, v)| v))
    };
    let double_keys = match &dir {
        Some(dir) if key(PROJECTED_CS_TYPE) == Some(USER_DEFINED) => {
            let doubles = dec
                .find_tag(Tag::GeoDoubleParamsTag)
                .ok()
                .flatten()
                .and_then(|v| v.into_f64_vec().ok())
                .unwrap_or_default();
            geokeys_f64(dir, &doubles)
        }
        _ => Vec::new(),
    };
    let dbl = |id: u16| double_keys.iter().find(|(k, _)| *k == id).map(|&(_, v)| v);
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
            Some((USER_DEFINED, "ProjectedCSType")) => match user_defined_tm(&key, &dbl) {
                Ok(crs) => FileCrs::Known(crs),
                Err(detail) => FileCrs::Unresolved(DemError::UnreadableCrs {
                    path: path.to_path_buf(),
                    detail,
                }),
            },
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

    let stats = dec
        .find_tag(Tag::Unknown(42112))
        .ok()
        .flatten()
        .and_then(|v| v.into_string().ok())
        .and_then(|s| parse_stats(&s));
    Ok(TiffInfo {
        stats,
        width: w,
        height: h,
        transform,
        pixel_is,
        nodata,
        file_crs,
        planar,
        samples,
        chunks,
    })
}

/// The byte ranges of the chunks holding the cells `[c0, c1) x [r0, r1)`.
fn chunks_of<R: std::io::Read + std::io::Seek>(
    dec: &Decoder<R>,
    info: &TiffInfo,
    (c0, r0, c1, r1): (usize, usize, usize, usize),
) -> Vec<(u64, u64)> {
    let (w, h) = (info.width as usize, info.height as usize);
    let (cw, ch) = dec.chunk_dimensions();
    let (cw, ch) = (cw.max(1) as usize, ch.max(1) as usize);
    let across = w.div_ceil(cw);
    let mut out = Vec::new();
    for ty in r0 / ch..r1.min(h).div_ceil(ch) {
        for tx in c0 / cw..c1.min(w).div_ceil(cw) {
            if let Some(&r) = info.chunks.get(ty * across + tx) {
                out.push(r);
            }
        }
    }
    out
}

/// A reader that can be told which byte ranges are about to be read (a remote reader fetches
/// them in few requests); files need nothing.
pub(crate) trait Prefetch {
    /// Fetch these `(offset, length)` ranges now.
    fn prefetch(&mut self, _ranges: &[(u64, u64)]) -> std::io::Result<()> {
        Ok(())
    }
}

impl Prefetch for std::io::BufReader<std::fs::File> {}

/// Band 1 of the cells `[c0, c1) x [r0, r1)` of the raster `info` describes, decoding only the
/// strips or tiles that hold them (nodata as `NaN`).
pub(crate) fn read_window<R: std::io::Read + std::io::Seek>(
    path: &Path,
    dec: &mut Decoder<R>,
    info: &TiffInfo,
    (c0, r0, c1, r1): (usize, usize, usize, usize),
) -> Result<Grid<f32>, DemError> {
    let corrupt = |reason: String| DemError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    let (w, h) = (info.width as usize, info.height as usize);
    if !(c0 < c1 && r0 < r1 && c1 <= w && r1 <= h) {
        return Err(corrupt(format!(
            "window {c0}..{c1} x {r0}..{r1} is outside the {w} x {h} raster"
        )));
    }
    let (cw, ch) = dec.chunk_dimensions();
    let (cw, ch) = (cw.max(1) as usize, ch.max(1) as usize);
    let across = w.div_ceil(cw);
    let down = h.div_ceil(ch);
    if across * down > info.chunks.len() {
        return Err(corrupt(format!(
            "{} chunks listed, {} needed for {w} x {h} cells",
            info.chunks.len(),
            across * down
        )));
    }
    let stride = if info.planar {
        1
    } else {
        usize::from(info.samples)
    };
    let (ww, wh) = (c1 - c0, r1 - r0);
    let mut out = vec![f32::NAN; ww * wh];
    for ty in r0 / ch..r1.div_ceil(ch) {
        for tx in c0 / cw..c1.div_ceil(cw) {
            let i = ty * across + tx;
            let (dw, dh) = dec.chunk_data_dimensions(i as u32);
            let (dw, dh) = (dw as usize, dh as usize);
            let result = dec
                .read_chunk(i as u32)
                .map_err(|e| tiff_err(path, "pixel data", e))?;
            let (vals, _) = convert(&result, stride, dw * dh, info.nodata)
                .ok_or_else(|| corrupt("unsupported sample type: 16-bit float".into()))?;
            if vals.len() < dw * dh {
                return Err(corrupt(format!(
                    "chunk {i} holds fewer cells than declared"
                )));
            }
            let (x0, y0) = (tx * cw, ty * ch);
            for r in y0.max(r0)..(y0 + dh).min(r1) {
                let src = &vals[(r - y0) * dw..(r - y0 + 1) * dw];
                let (a, b) = (x0.max(c0), (x0 + dw).min(c1));
                if a < b {
                    out[(r - r0) * ww + (a - c0)..(r - r0) * ww + (b - c0)]
                        .copy_from_slice(&src[a - x0..b - x0]);
                }
            }
        }
    }
    Ok(Grid::from_vec(ww, wh, out).expect("window size"))
}

/// A GeoTIFF opened for windowed reading: the first IFD parsed, pixels read on demand.
pub(crate) struct TiffFile<R: std::io::Read + std::io::Seek + Prefetch> {
    path: std::path::PathBuf,
    dec: Decoder<R>,
    /// What the first IFD says.
    pub info: TiffInfo,
}

impl<R: std::io::Read + std::io::Seek + Prefetch> std::fmt::Debug for TiffFile<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TiffFile")
            .field("path", &self.path)
            .field("width", &self.info.width)
            .field("height", &self.info.height)
            .finish()
    }
}

/// Opens a GeoTIFF file for windowed reading (only its header is read).
pub(crate) fn open_file(
    path: &Path,
) -> Result<TiffFile<std::io::BufReader<std::fs::File>>, DemError> {
    let io = |source: std::io::Error| DemError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut f = std::fs::File::open(path).map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    let mut head = Vec::new();
    std::io::Read::read_to_end(&mut std::io::Read::take(&mut f, 64 << 10), &mut head)
        .map_err(io)?;
    precheck(path, &head)?;
    std::io::Seek::seek(&mut f, std::io::SeekFrom::Start(0)).map_err(io)?;
    open_reader(path, std::io::BufReader::new(f), len)
}

/// Opens a GeoTIFF of `len` bytes behind any reader (a file, an HTTP range reader).
pub(crate) fn open_reader<R: std::io::Read + std::io::Seek + Prefetch>(
    path: &Path,
    reader: R,
    len: u64,
) -> Result<TiffFile<R>, DemError> {
    let mut dec = Decoder::new(reader)
        .map_err(|e| tiff_err(path, "header", e))?
        .with_limits(tag_limits(len));
    let info = inspect(path, &mut dec, len)?;
    let dec = dec.with_limits(limits());
    Ok(TiffFile {
        path: path.to_path_buf(),
        dec,
        info,
    })
}

impl<R: std::io::Read + std::io::Seek + Prefetch> TiffFile<R> {
    /// Band 1 of the cells `(c0, r0, c1, r1)`, decoding only the chunks that hold them (told
    /// to the reader first, see [`Prefetch`]).
    pub(crate) fn read_window(
        &mut self,
        w: (usize, usize, usize, usize),
    ) -> Result<Grid<f32>, DemError> {
        let ranges = chunks_of(&self.dec, &self.info, w);
        self.dec
            .inner()
            .prefetch(&ranges)
            .map_err(|source| DemError::Io {
                path: self.path.clone(),
                source,
            })?;
        read_window(&self.path, &mut self.dec, &self.info, w)
    }
}

/// Reads a whole GeoTIFF held in memory.
pub(crate) fn read(path: &Path, bytes: &[u8]) -> ReadResult {
    let corrupt = |reason: String| DemError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    precheck(path, bytes)?;
    let mut dec = Decoder::new(Cursor::new(bytes))
        .map_err(|e| tiff_err(path, "header", e))?
        .with_limits(tag_limits(bytes.len() as u64));
    let info = inspect(path, &mut dec, bytes.len() as u64)?;
    let mut dec = dec.with_limits(limits());
    let (w, h) = (info.width, info.height);
    let ncells = w as usize * h as usize;
    let result = dec
        .read_image()
        .map_err(|e| tiff_err(path, "pixel data", e))?;
    let stride = if info.planar {
        1
    } else {
        usize::from(info.samples)
    };
    let (data, sample_type) = convert(&result, stride, ncells, info.nodata)
        .ok_or_else(|| corrupt("unsupported sample type: 16-bit float".into()))?;
    drop(result);
    let elevation = Grid::from_vec(w as usize, h as usize, data).ok_or_else(|| {
        corrupt(format!(
            "pixel data holds fewer than the declared {w} x {h} cells"
        ))
    })?;
    let dem = Dem {
        elevation,
        transform: info.transform,
        crs: None,
        nodata: info.nodata,
        pixel_is: info.pixel_is,
        format: DemFormat::GeoTiff,
        sample_type: sample_type.into(),
        path: path.to_path_buf(),
    };
    Ok((dem, info.file_crs))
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

    #[test]
    fn user_defined_transverse_mercators_are_bounded() {
        let keys = |extra: &'static [(u16, u16)]| {
            move |id: u16| {
                [(3075u16, 1u16), (GEOGRAPHIC_TYPE, 4326), (3076, 9001)]
                    .iter()
                    .chain(extra)
                    .find(|(k, _)| *k == id)
                    .map(|&(_, v)| v)
            }
        };
        let dbl = |lon0: f64, k0: f64| {
            move |id: u16| match id {
                3080 => Some(lon0),
                3082 => Some(500_000.0),
                3092 => Some(k0),
                _ => None,
            }
        };
        let crs = user_defined_tm(&keys(&[]), &dbl(9.0, 0.9996)).unwrap();
        assert!(crate::terrain::utm::Utm::from_crs(&crs).is_some());
        for (lon0, k0) in [
            (f64::NAN, 1.0),
            (9.0, f64::INFINITY),
            (9.0, 0.0),
            (9.0, 1e9),
        ] {
            let e = user_defined_tm(&keys(&[]), &dbl(lon0, k0)).unwrap_err();
            assert!(e.contains("absurd"), "{e}");
        }
        let no_meridian = user_defined_tm(&keys(&[]), &|_| None).unwrap_err();
        assert!(no_meridian.contains("central meridian"), "{no_meridian}");
        let feet = user_defined_tm(
            &|id| {
                if id == 3076 {
                    Some(9002)
                } else {
                    keys(&[])(id)
                }
            },
            &dbl(9.0, 1.0),
        );
        assert!(feet.unwrap_err().contains("not metres"));
        let lcc = user_defined_tm(
            &|id| if id == 3075 { Some(8) } else { keys(&[])(id) },
            &dbl(9.0, 1.0),
        );
        assert!(lcc.unwrap_err().contains("only transverse Mercator"));
    }
}
