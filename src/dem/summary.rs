//! Descriptive summary of a [`Dem`]: size, bounds (native and WGS 84 lon/lat), cell size in
//! metres, elevation statistics and nodata count. Used by `thalweg info`.
//!
//! Cell size in metres: for a geographic CRS, the WGS 84 geodesic length of one cell east-west
//! and north-south at the grid's centre (Karney 2013, via `geographiclib-rs`); for a projected
//! CRS, the pixel size in grid units converted by the CRS's `+units`/`+to_meter` (grid metres,
//! not corrected for the projection's scale factor). Lon/lat bounds of a projected grid are the
//! extremes of 33 points along each edge of the outer pixel boundary, since edges curve in
//! lon/lat.

use geographiclib_rs::{Geodesic, InverseGeodesic};
use serde::Serialize;

use super::{Dem, DemError};
use crate::grid::Crs;
use crate::terrain::nodata::is_plausible;

/// Bounds `(min_x, min_y, max_x, max_y)`.
pub type Bounds = (f64, f64, f64, f64);

/// What `thalweg info` reports about a DEM.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Outer pixel edges in CRS units `(min_x, min_y, max_x, max_y)`.
    pub bounds: Bounds,
    /// Outer edges in WGS 84 `(min_lon, min_lat, max_lon, max_lat)` degrees (`None` without CRS).
    pub bounds_lonlat_deg: Option<Bounds>,
    /// Pixel size in CRS units `(x, y)`.
    pub pixel_size: (f64, f64),
    /// Cell size `(east-west, north-south)` in metres (`None` without CRS).
    pub cell_size_m: Option<(f64, f64)>,
    /// Cells holding an elevation.
    pub valid_cells: u64,
    /// Nodata cells: declared nodata (`NaN`) plus implausible values.
    pub nodata_cells: u64,
    /// Cells holding an implausible elevation (non-finite or outside −500..9000 m, e.g. an
    /// undeclared `-3.4e38` fill value): counted as nodata, left out of the statistics.
    pub implausible_cells: u64,
    /// Lowest elevation (m), `None` if every cell is nodata.
    pub min_m: Option<f64>,
    /// Highest elevation (m).
    pub max_m: Option<f64>,
    /// Mean elevation over valid cells (m).
    pub mean_m: Option<f64>,
}

/// Metres per CRS unit from a PROJ string (`+to_meter=` or `+units=`), 1 when unstated.
pub fn metres_per_unit(crs: &Crs) -> f64 {
    let mut factor = 1.0;
    for tok in crs.proj4().split_whitespace() {
        if let Some(v) = tok.strip_prefix("+to_meter=") {
            if let Ok(f) = v.parse::<f64>() {
                return f;
            }
        } else if let Some(u) = tok.strip_prefix("+units=") {
            factor = match u {
                "km" => 1000.0,
                "ft" => 0.3048,
                "us-ft" => 1200.0 / 3937.0,
                "yd" => 0.9144,
                "mi" => 1609.344,
                _ => 1.0,
            };
        }
    }
    factor
}

impl Dem {
    /// Outer pixel edges in CRS units `(min_x, min_y, max_x, max_y)`.
    pub fn bounds(&self) -> Bounds {
        self.transform
            .bounds(self.elevation.width(), self.elevation.height())
    }

    /// Outer edges in WGS 84 lon/lat degrees; `Ok(None)` without CRS.
    pub fn bounds_lonlat(&self) -> Result<Option<Bounds>, DemError> {
        let Some(crs) = &self.crs else {
            return Ok(None);
        };
        let (w, h) = (
            self.elevation.width() as f64,
            self.elevation.height() as f64,
        );
        const STEPS: usize = 32;
        let mut b = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for i in 0..=STEPS {
            let f = i as f64 / STEPS as f64;
            for (c, r) in [(f * w, 0.0), (f * w, h), (0.0, f * h), (w, f * h)] {
                let (x, y) = self.transform.apply(c, r);
                let (lon, lat) = crs.to_lonlat(x, y).map_err(|source| DemError::Crs {
                    path: self.path.clone(),
                    source,
                })?;
                b = (b.0.min(lon), b.1.min(lat), b.2.max(lon), b.3.max(lat));
            }
        }
        Ok(Some(b))
    }

    /// Cell size `(east-west, north-south)` in metres; `Ok(None)` without CRS.
    pub fn cell_size_m(&self) -> Result<Option<(f64, f64)>, DemError> {
        let Some(crs) = &self.crs else {
            return Ok(None);
        };
        let c = &self.transform.0;
        let px = c[1].hypot(c[4]);
        let py = c[2].hypot(c[5]);
        if !crs.is_geographic() {
            let k = metres_per_unit(crs);
            return Ok(Some((px * k, py * k)));
        }
        let (w, h) = (
            self.elevation.width() as f64,
            self.elevation.height() as f64,
        );
        let (lon, lat) = self.transform.apply(w / 2.0, h / 2.0);
        let g = Geodesic::wgs84();
        let lat = lat.clamp(-89.999, 89.999);
        let ew: f64 = g.inverse(lat, lon - px / 2.0, lat, lon + px / 2.0);
        let ns: f64 = g.inverse(
            (lat - py / 2.0).max(-90.0),
            lon,
            (lat + py / 2.0).min(90.0),
            lon,
        );
        Ok(Some((ew, ns)))
    }

    /// The full summary (one pass over the cells).
    pub fn summary(&self) -> Result<Summary, DemError> {
        let (mut min, mut max, mut sum, mut valid, mut implausible) =
            (f32::INFINITY, f32::NEG_INFINITY, 0.0f64, 0u64, 0u64);
        for &v in self.elevation.data() {
            if !v.is_nan() && !is_plausible(v) {
                implausible += 1;
            } else if !v.is_nan() {
                min = min.min(v);
                max = max.max(v);
                sum += f64::from(v);
                valid += 1;
            }
        }
        let some = |v: f64| (valid > 0).then_some(v);
        Ok(Summary {
            width: self.elevation.width(),
            height: self.elevation.height(),
            bounds: self.bounds(),
            bounds_lonlat_deg: self.bounds_lonlat()?,
            pixel_size: self.transform.pixel_size(),
            cell_size_m: self.cell_size_m()?,
            valid_cells: valid,
            nodata_cells: self.elevation.len() as u64 - valid,
            implausible_cells: implausible,
            min_m: some(f64::from(min)),
            max_m: some(f64::from(max)),
            mean_m: some(sum / valid.max(1) as f64),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::DemFormat;
    use crate::grid::{GeoTransform, Grid, PixelIs};

    fn dem(crs: Option<Crs>, t: GeoTransform) -> Dem {
        Dem {
            elevation: Grid::from_vec(3, 2, vec![1.0, f32::NAN, 3.0, 8.0, -3.4e38, f32::INFINITY])
                .unwrap(),
            transform: t,
            crs,
            nodata: None,
            pixel_is: PixelIs::Area,
            format: DemFormat::Memory,
            sample_type: "float32".into(),
            path: Default::default(),
        }
    }

    #[test]
    fn statistics_and_geographic_cells() {
        let d = dem(
            Some(Crs::wgs84()),
            GeoTransform::north_up(10.0, 1.0, 1.0 / 1200.0, 1.0 / 1200.0),
        );
        let s = d.summary().unwrap();
        assert_eq!(
            (s.valid_cells, s.nodata_cells, s.implausible_cells),
            (3, 3, 2)
        );
        assert_eq!(
            (s.min_m, s.max_m, s.mean_m),
            (Some(1.0), Some(8.0), Some(4.0))
        );
        let (ew, ns) = s.cell_size_m.unwrap();
        // 3" near the equator: about 92.8 m E-W and 92.1 m N-S.
        assert!(
            (ew - 92.77).abs() < 0.1 && (ns - 92.13).abs() < 0.1,
            "{ew} {ns}"
        );
        let b = s.bounds_lonlat_deg.unwrap();
        assert!((b.0 - 10.0).abs() < 1e-9 && (b.3 - 1.0).abs() < 1e-9);
    }

    #[test]
    fn projected_cells_and_missing_crs() {
        let d = dem(
            Some(Crs::utm(11, true).unwrap()),
            GeoTransform::north_up(400_000.0, 3_800_000.0, 30.0, 30.0),
        );
        assert_eq!(d.cell_size_m().unwrap(), Some((30.0, 30.0)));
        let d = dem(None, GeoTransform::north_up(0.0, 0.0, 1.0, 1.0));
        assert_eq!(d.summary().unwrap().cell_size_m, None);
    }
}
