//! A writer of tiled, cloud-optimised GeoTIFFs (COG layout: the IFD and every tag value first,
//! then the tiles in row-major order), float32, Deflate-compressed (zlib, TIFF compression 8),
//! with `GDAL_NODATA` and the exact `STATISTICS_MINIMUM` / `STATISTICS_MAXIMUM` of the
//! plausible values in `GDAL_METADATA` (so a reader fetching only some tiles still knows the
//! whole raster's range). The `tiff` crate's encoder writes strips only; tiles are laid out
//! here by hand (TIFF 6.0 §15, GeoTIFF 1.1).

use std::io::Write;
use std::path::Path;

use crate::dem::DemError;
use crate::grid::{Crs, GeoTransform, Grid};
use crate::terrain::nodata::is_plausible;

fn werr(path: &Path, reason: impl std::fmt::Display) -> DemError {
    DemError::Write {
        path: path.to_path_buf(),
        reason: reason.to_string(),
    }
}

/// One IFD entry: tag, type (3 SHORT, 4 LONG, 12 DOUBLE, 2 ASCII) and its value bytes.
struct Entry {
    tag: u16,
    ty: u16,
    count: u32,
    bytes: Vec<u8>,
}

fn shorts(tag: u16, v: &[u16]) -> Entry {
    Entry {
        tag,
        ty: 3,
        count: v.len() as u32,
        bytes: v.iter().flat_map(|x| x.to_le_bytes()).collect(),
    }
}

fn longs(tag: u16, v: &[u32]) -> Entry {
    Entry {
        tag,
        ty: 4,
        count: v.len() as u32,
        bytes: v.iter().flat_map(|x| x.to_le_bytes()).collect(),
    }
}

fn doubles(tag: u16, v: &[f64]) -> Entry {
    Entry {
        tag,
        ty: 12,
        count: v.len() as u32,
        bytes: v.iter().flat_map(|x| x.to_le_bytes()).collect(),
    }
}

fn ascii(tag: u16, s: &str) -> Entry {
    let mut bytes = s.as_bytes().to_vec();
    bytes.push(0);
    Entry {
        tag,
        ty: 2,
        count: bytes.len() as u32,
        bytes,
    }
}

/// Writes `grid` (north-up `transform`) as a tiled float32 COG with `tile` x `tile` tiles
/// (a multiple of 16, as TIFF requires). `NaN` cells are written as `nodata` (or stay `NaN`).
pub fn write_cog(
    path: &Path,
    grid: &Grid<f32>,
    transform: &GeoTransform,
    crs: Option<&Crs>,
    nodata: Option<f64>,
    tile: u32,
) -> Result<(), DemError> {
    let (w, h) = (grid.width(), grid.height());
    if w == 0 || h == 0 || u32::try_from(w).is_err() || u32::try_from(h).is_err() {
        return Err(werr(path, format!("cannot write a {w} x {h} raster")));
    }
    if tile == 0 || tile % 16 != 0 {
        return Err(werr(
            path,
            format!("tile size {tile} is not a multiple of 16"),
        ));
    }
    if !transform.is_north_up() {
        return Err(werr(path, "a COG is written north-up only"));
    }
    crate::atomic::check_output_path(path).map_err(|e| werr(path, e))?;
    let t = tile as usize;
    let (across, down) = (w.div_ceil(t), h.div_ceil(t));
    let fill = nodata.map_or(f32::NAN, |v| v as f32);
    // Tiles, compressed.
    let mut tiles = Vec::with_capacity(across * down);
    let mut raw = Vec::with_capacity(t * t * 4);
    for ty in 0..down {
        for tx in 0..across {
            raw.clear();
            for r in 0..t {
                for c in 0..t {
                    let (cc, rr) = (tx * t + c, ty * t + r);
                    let v = if cc < w && rr < h {
                        let v = *grid.at(cc, rr);
                        if v.is_nan() { fill } else { v }
                    } else {
                        fill
                    };
                    raw.extend_from_slice(&v.to_le_bytes());
                }
            }
            let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
            z.write_all(&raw).map_err(|e| werr(path, e))?;
            tiles.push(z.finish().map_err(|e| werr(path, e))?);
        }
    }
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for &v in grid.data() {
        if is_plausible(v) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    let c = transform.0;
    let (keys, geo_doubles) = crate::dem::write::geokeys(crs).map_err(|m| werr(path, m))?;
    let mut entries = vec![
        longs(256, &[w as u32]),
        longs(257, &[h as u32]),
        shorts(258, &[32]),
        shorts(259, &[8]),
        shorts(262, &[1]),
        shorts(277, &[1]),
        shorts(284, &[1]),
        shorts(322, &[tile as u16]),
        shorts(323, &[tile as u16]),
        longs(324, &vec![0; tiles.len()]),
        longs(
            325,
            &tiles.iter().map(|b| b.len() as u32).collect::<Vec<_>>(),
        ),
        shorts(339, &[3]),
        doubles(33550, &[c[1], -c[5], 0.0]),
        doubles(33922, &[0.0, 0.0, 0.0, c[0], c[3], 0.0]),
        shorts(34735, &keys),
    ];
    if !geo_doubles.is_empty() {
        entries.push(doubles(34736, &geo_doubles));
    }
    if lo <= hi {
        entries.push(ascii(
            42112,
            &format!(
                "<GDALMetadata>\n  <Item name=\"STATISTICS_MAXIMUM\" sample=\"0\">{}</Item>\n  <Item name=\"STATISTICS_MINIMUM\" sample=\"0\">{}</Item>\n</GDALMetadata>",
                f64::from(hi),
                f64::from(lo)
            ),
        ));
    }
    match nodata {
        Some(v) if v.is_nan() => entries.push(ascii(42113, "nan")),
        Some(v) => entries.push(ascii(42113, &format!("{v}"))),
        None if grid.data().iter().any(|v| v.is_nan()) => entries.push(ascii(42113, "nan")),
        None => {}
    }
    if u16::try_from(tile).is_err() {
        return Err(werr(path, format!("tile size {tile} is too large")));
    }
    // Layout: header (8), IFD, out-of-line values, tiles.
    let ifd_len = 2 + 12 * entries.len() + 4;
    let mut extra = 8 + ifd_len;
    let mut places = Vec::with_capacity(entries.len());
    for e in &entries {
        if e.bytes.len() > 4 {
            extra += extra % 2;
            places.push(Some(extra));
            extra += e.bytes.len();
        } else {
            places.push(None);
        }
    }
    extra += extra % 2;
    let mut offsets = Vec::with_capacity(tiles.len());
    let mut at = extra;
    for b in &tiles {
        offsets.push(
            u32::try_from(at).map_err(|_| werr(path, "beyond 4 GiB (BigTIFF is not written)"))?,
        );
        at += b.len();
    }
    u32::try_from(at).map_err(|_| werr(path, "beyond 4 GiB (BigTIFF is not written)"))?;
    entries[9] = longs(324, &offsets);
    let mut out = Vec::with_capacity(at);
    out.extend_from_slice(b"II*\0");
    out.extend_from_slice(&8u32.to_le_bytes());
    out.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    for (e, p) in entries.iter().zip(&places) {
        out.extend_from_slice(&e.tag.to_le_bytes());
        out.extend_from_slice(&e.ty.to_le_bytes());
        out.extend_from_slice(&e.count.to_le_bytes());
        match p {
            Some(o) => out.extend_from_slice(&(*o as u32).to_le_bytes()),
            None => {
                let mut v = e.bytes.clone();
                v.resize(4, 0);
                out.extend_from_slice(&v);
            }
        }
    }
    out.extend_from_slice(&0u32.to_le_bytes());
    for (e, p) in entries.iter().zip(&places) {
        if let Some(o) = p {
            out.resize(*o, 0);
            out.extend_from_slice(&e.bytes);
        }
    }
    out.resize(extra, 0);
    for b in &tiles {
        out.extend_from_slice(b);
    }
    crate::atomic::write(path, out).map_err(|e| werr(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tiled_cog_reads_back_exactly_and_by_window() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.tif");
        let g = Grid::from_fn(70, 45, |c, r| {
            if (c, r) == (3, 4) {
                f32::NAN
            } else {
                (c * 7 + r * 3) as f32 + 0.25
            }
        });
        let t = GeoTransform::north_up(500_000.0, 4_100_000.0, 30.0, 30.0);
        write_cog(
            &p,
            &g,
            &t,
            Some(&Crs::utm(11, true).unwrap()),
            Some(-9999.0),
            32,
        )
        .unwrap();
        let d = crate::dem::open(&p).unwrap();
        assert_eq!(d.transform, t);
        assert_eq!(d.crs.and_then(|c| c.epsg()), Some(32611));
        assert!(
            d.elevation
                .data()
                .iter()
                .zip(g.data())
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
        let mut f = crate::dem::geotiff::open_file(&p).unwrap();
        assert_eq!(f.info.stats, Some((0.25, (69 * 7 + 44 * 3) as f64 + 0.25)));
        let w = f.read_window((30, 10, 65, 40)).unwrap();
        for r in 0..30 {
            for c in 0..35 {
                assert_eq!(w.at(c, r).to_bits(), g.at(30 + c, 10 + r).to_bits());
            }
        }
        assert!(write_cog(&p, &g, &t, None, None, 20).is_err());
    }
}
