//! Writers for derived rasters (valley masks, cost fields): GeoTIFF float32 and ESRI ASCII
//! grid, georeferenced and with nodata set, so the result opens in QGIS/GDAL as it should.
//!
//! GeoTIFF: float32, one band, Deflate-compressed strips, `ModelPixelScale` + `ModelTiepoint`
//! for a north-up transform (else `ModelTransformation`), a `GeoKeyDirectory` with
//! `GTModelType`, `GTRasterType = PixelIsArea` and the EPSG code (`GeographicType` or
//! `ProjectedCSType`), and `GDAL_NODATA`. A custom transverse Mercator on WGS 84 (the workspace
//! of an area beyond one UTM zone, [`Crs::transverse_mercator`]) is written as user-defined
//! GeoKeys (`geokeys`); any other CRS without an EPSG code is not written (the file then has
//! no CRS). `NaN` cells are written as the nodata value; with no nodata value given,
//! `NaN` stays `NaN` and `GDAL_NODATA` is `nan` if any cell is `NaN`.
//!
//! ESRI ASCII: `ncols`, `nrows`, `xllcorner`, `yllcorner`, `cellsize` (or `dx`/`dy` for
//! non-square cells), `NODATA_value`; values in shortest round-trip form. The CRS's WKT goes
//! into a `.prj` beside it. The grid must be north-up.

use std::path::Path;

use tiff::encoder::{Compression, DeflateLevel, TiffEncoder, colortype::Gray32Float};
use tiff::tags::Tag;

use super::DemError;
use crate::grid::{Crs, GeoTransform, Grid};

/// Nodata used by [`write_asc`] when the grid has `NaN` cells and no nodata value is given.
pub const DEFAULT_ASC_NODATA: f64 = -9999.0;

fn werr(path: &Path, reason: impl std::fmt::Display) -> DemError {
    DemError::Write {
        path: path.to_path_buf(),
        reason: reason.to_string(),
    }
}

/// The GeoTIFF GeoKeys of `crs`: the `GeoKeyDirectory` (34735) and the `GeoDoubleParams`
/// (34736, empty unless needed), with `GTRasterType = PixelIsArea`.
///
/// - an EPSG CRS: `GTModelType` and its code (`GeographicType` 2048 or `ProjectedCSType` 3072);
/// - a transverse Mercator on WGS 84 without a code ([`Crs::transverse_mercator`]): a
///   user-defined projected CRS (GeoTIFF 1.1 §7.5): `GeographicType` 4326, `ProjectedCSType`
///   and `Projection` 32767, `ProjCoordTrans` 1 (transverse Mercator), metres, and the natural
///   origin's longitude and latitude, false easting and northing and scale as doubles;
/// - anything else: the raster type only (no CRS).
pub(crate) fn geokeys(crs: Option<&Crs>) -> Result<(Vec<u16>, Vec<f64>), String> {
    let mut keys: Vec<u16> = vec![1, 1, 0, 0];
    let mut doubles = Vec::new();
    let mut key = |id: u16, v: u16| keys.extend_from_slice(&[id, 0, 1, v]);
    let tm = crs
        .filter(|c| c.epsg().is_none())
        .and_then(crate::terrain::utm::Utm::from_crs);
    match (
        crs.and_then(|c| c.epsg().map(|code| (c.is_geographic(), code))),
        tm,
    ) {
        (Some((geographic, code)), _) => {
            let code =
                u16::try_from(code).map_err(|_| format!("EPSG:{code} does not fit a GeoKey"))?;
            key(1024, if geographic { 2 } else { 1 });
            key(1025, 1);
            key(if geographic { 2048 } else { 3072 }, code);
        }
        (None, Some(tm)) => {
            key(1024, 1);
            key(1025, 1);
            key(2048, 4326);
            key(3072, 32767);
            key(3074, 32767);
            key(3075, 1);
            key(3076, 9001);
            let params = [
                (3080u16, tm.central_meridian_deg()),
                (3081, 0.0),
                (3082, crate::terrain::utm::FALSE_EASTING_M),
                (3083, tm.false_northing_m()),
                (3092, tm.k0()),
            ];
            for (i, (id, v)) in params.into_iter().enumerate() {
                keys.extend_from_slice(&[id, 34736, 1, i as u16]);
                doubles.push(v);
            }
        }
        (None, None) => key(1025, 1),
    }
    keys[3] = ((keys.len() - 4) / 4) as u16;
    Ok((keys, doubles))
}

/// Writes `grid` as a float32 GeoTIFF.
pub fn write_geotiff(
    path: &Path,
    grid: &Grid<f32>,
    transform: &GeoTransform,
    crs: Option<&Crs>,
    nodata: Option<f64>,
) -> Result<(), DemError> {
    let (w, h) = (grid.width(), grid.height());
    let (wu, hu) = match (u32::try_from(w), u32::try_from(h)) {
        (Ok(a), Ok(b)) if a > 0 && b > 0 => (a, b),
        _ => return Err(werr(path, format!("cannot write a {w} x {h} raster"))),
    };
    crate::atomic::check_output_path(path).map_err(|e| werr(path, e))?;
    // Encoded in memory (the encoder seeks), then written atomically.
    let mut out = std::io::Cursor::new(Vec::new());
    let e = |e: tiff::TiffError| werr(path, e);
    let mut enc = TiffEncoder::new(&mut out)
        .map_err(e)?
        .with_compression(Compression::Deflate(DeflateLevel::Fast));
    let mut img = enc.new_image::<Gray32Float>(wu, hu).map_err(e)?;
    let dir = img.encoder();
    let c = transform.0;
    if transform.is_north_up() {
        dir.write_tag(Tag::ModelPixelScaleTag, &[c[1], -c[5], 0.0][..])
            .map_err(e)?;
        dir.write_tag(Tag::ModelTiepointTag, &[0.0, 0.0, 0.0, c[0], c[3], 0.0][..])
            .map_err(e)?;
    } else {
        let m = [
            c[1], c[2], 0.0, c[0], c[4], c[5], 0.0, c[3], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        ];
        dir.write_tag(Tag::ModelTransformationTag, &m[..])
            .map_err(e)?;
    }
    let (keys, doubles) = geokeys(crs).map_err(|m| werr(path, m))?;
    dir.write_tag(Tag::GeoKeyDirectoryTag, &keys[..])
        .map_err(e)?;
    if !doubles.is_empty() {
        dir.write_tag(Tag::GeoDoubleParamsTag, &doubles[..])
            .map_err(e)?;
    }
    let has_nan = grid.data().iter().any(|v| v.is_nan());
    let nd_text = match nodata {
        Some(v) if v.is_nan() => Some("nan".to_string()),
        Some(v) => Some(format!("{v}")),
        None if has_nan => Some("nan".to_string()),
        None => None,
    };
    if let Some(t) = &nd_text {
        dir.write_tag(Tag::GdalNodata, t.as_str()).map_err(e)?;
    }
    // `write_data` is the encoder's only path that applies the compression.
    match nodata.map(|v| v as f32) {
        Some(f) if has_nan && !f.is_nan() => {
            let filled: Vec<f32> = grid
                .data()
                .iter()
                .map(|&v| if v.is_nan() { f } else { v })
                .collect();
            img.write_data(&filled).map_err(e)?;
        }
        _ => img.write_data(grid.data()).map_err(e)?,
    }
    crate::atomic::write(path, out.into_inner()).map_err(|x| werr(path, x))
}

/// Writes `grid` as an ESRI ASCII grid, plus a `.prj` with the CRS's WKT when known.
pub fn write_asc(
    path: &Path,
    grid: &Grid<f32>,
    transform: &GeoTransform,
    crs: Option<&Crs>,
    nodata: Option<f64>,
) -> Result<(), DemError> {
    if !transform.is_north_up() {
        return Err(werr(
            path,
            "an ESRI ASCII grid must be north-up (no rotation); write a GeoTIFF instead",
        ));
    }
    let (w, h) = (grid.width(), grid.height());
    if w == 0 || h == 0 {
        return Err(werr(path, format!("cannot write a {w} x {h} raster")));
    }
    let c = transform.0;
    let (dx, dy) = (c[1], -c[5]);
    let has_nan = grid.data().iter().any(|v| v.is_nan());
    let nodata = match nodata {
        Some(v) if v.is_finite() => Some(v),
        _ if has_nan => Some(DEFAULT_ASC_NODATA),
        _ => None,
    };
    let mut header = format!(
        "ncols {w}\nnrows {h}\nxllcorner {}\nyllcorner {}\n",
        c[0],
        c[3] - h as f64 * dy
    );
    if dx == dy {
        header += &format!("cellsize {dx}\n");
    } else {
        header += &format!("dx {dx}\ndy {dy}\n");
    }
    if let Some(v) = nodata {
        header += &format!("NODATA_value {v}\n");
    }
    let io = |e: std::io::Error| werr(path, e);
    let nd_text = nodata.map(|v| format!("{v}"));
    let mut line = String::new();
    crate::atomic::write_with(path, |out| {
        out.write_all(header.as_bytes())?;
        for r in 0..h {
            line.clear();
            for (i, &v) in grid.row(r).iter().enumerate() {
                if i > 0 {
                    line.push(' ');
                }
                match (&nd_text, v.is_nan()) {
                    (Some(t), true) => line.push_str(t),
                    _ => {
                        use std::fmt::Write as _;
                        let _ = write!(line, "{v}");
                    }
                }
            }
            line.push('\n');
            out.write_all(line.as_bytes())?;
        }
        Ok(())
    })
    .map_err(io)?;
    if let Some(wkt) = crs.and_then(Crs::wkt) {
        let prj = path.with_extension("prj");
        crate::atomic::write(&prj, wkt).map_err(|e| werr(&prj, e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::{OpenOptions, open_detailed};

    fn grid() -> Grid<f32> {
        Grid::from_fn(5, 3, |c, r| {
            if (c, r) == (1, 2) {
                f32::NAN
            } else {
                c as f32 * 1.5 - r as f32 * 100.25
            }
        })
    }

    fn same(a: &Grid<f32>, b: &Grid<f32>) -> bool {
        a.width() == b.width()
            && a.data()
                .iter()
                .zip(b.data())
                .all(|(x, y)| x == y || (x.is_nan() && y.is_nan()))
    }

    #[test]
    fn geotiff_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let t = GeoTransform::north_up(376_313.655, 3_807_917.828, 30.0, 30.0);
        let crs = Crs::utm(11, true).unwrap();
        for nodata in [Some(-9999.0), None] {
            let p = dir.path().join("a.tif");
            write_geotiff(&p, &grid(), &t, Some(&crs), nodata).unwrap();
            let (d, _) = open_detailed(&p, &OpenOptions::default()).unwrap();
            assert!(same(&d.elevation, &grid()));
            assert_eq!(d.transform, t);
            assert_eq!(d.crs.as_ref().and_then(Crs::epsg), Some(32611));
            assert_eq!(d.sample_type, "float32");
            assert!(d.nodata.is_some());
        }
    }

    #[test]
    fn asc_round_trip_with_prj() {
        let dir = tempfile::tempdir().unwrap();
        let t = GeoTransform::north_up(-105.81625, 40.46625, 0.25, 0.25);
        let p = dir.path().join("a.asc");
        write_asc(&p, &grid(), &t, Some(&Crs::wgs84()), None).unwrap();
        let (d, src) = open_detailed(&p, &OpenOptions::default()).unwrap();
        assert_eq!(src, crate::dem::CrsSource::File);
        assert!(same(&d.elevation, &grid()));
        assert_eq!(d.transform, t);
        assert_eq!(d.nodata, Some(DEFAULT_ASC_NODATA));
        let rotated = GeoTransform([0.0, 1.0, 0.1, 0.0, 0.0, -1.0]);
        assert!(write_asc(&p, &grid(), &rotated, None, None).is_err());
    }
}
