//! The metric workspace: a north-up grid in metres with bilinear sampling, lat/lon conversions
//! and a no-fly mask for nodata.
//!
//! # Frame
//! Workspace coordinates `(x, y)` are metres east and north of the **south-west outer corner**
//! of the grid. Cell `(col, row)` (row 0 = north) has its centre at
//! `x = (col + 0.5) * cell_size`, `y = (height - row - 0.5) * cell_size`. The CRS coordinates of a
//! workspace point are `(origin_e + x, origin_n + y)` in [`Terrain::crs`] (projected, metres).
//! Headings are compass bearings in radians: 0 = north, π/2 = east; direction `(sin ψ, cos ψ)`.
//!
//! # Parts
//! - [`build`]: [`Terrain::from_dem`] (crop, reprojection into UTM, resampling, nodata);
//! - [`utm`]: closed-form WGS 84 UTM (Krüger/Karney series), used for bulk reprojection and
//!   for the lat/lon conversions of UTM workspaces;
//! - [`nodata`]: void regions, harmonic fill of small voids, no-fly for large ones;
//! - [`synthetic`]: the eroded demo terrain and analytic surfaces with known valley lines;
//! - [`hillshade`](mod@hillshade): hillshade and shaded relief.

pub mod bearing;
pub mod build;
pub mod corridor;
pub mod envelope;
pub mod hillshade;
pub mod nodata;
pub mod source;
pub mod synthetic;
pub mod utm;

pub use build::{CellWindow, Crop, Frame, NodataPolicy, TerrainParams};
pub use envelope::EnvelopeReport;
pub use source::SourceDem;

pub use hillshade::hillshade;

use serde::Serialize;

use crate::grid::{Crs, CrsError, GeoTransform, Grid};
use utm::Utm;

/// Counts from the nodata policy, reported to the user.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct NodataReport {
    /// Nodata cells in the source DEM (inside the workspace).
    pub source_nodata_cells: usize,
    /// Void regions (4-connected components) found.
    pub void_regions: usize,
    /// Cells filled by interpolation (small voids).
    pub filled_cells: usize,
    /// Workspace cells left as no-fly (large voids, or outside the source raster).
    pub no_fly_cells: usize,
    /// Workspace cells whose source position lies outside the DEM (part of `no_fly_cells`;
    /// e.g. the thin wedges where a lon/lat tile does not fill its UTM bounding box).
    pub outside_cells: usize,
    /// Source cells holding an implausible elevation (non-finite, or outside −500..9000 m, e.g.
    /// an undeclared `-3.4e38` fill value), taken as nodata (part of `source_nodata_cells`).
    pub implausible_cells: usize,
}

/// The metric terrain workspace. Elevation `NaN` marks no-fly cells.
#[derive(Debug, Clone)]
pub struct Terrain {
    elevation: Grid<f32>,
    cell_size: f64,
    origin_e: f64,
    origin_n: f64,
    crs: Crs,
    /// Closed-form projection when `crs` is WGS 84 / UTM (fast conversions).
    utm: Option<Utm>,
    /// What the nodata policy did.
    pub nodata: NodataReport,
    /// The elevation range the objective refers to when this workspace stands for a larger
    /// one (a corridor of a source): see [`Terrain::reference_range`].
    reference: Option<(f64, f64)>,
    /// A short name for reports (usually the DEM file stem).
    pub name: String,
    /// How much the conservative envelope raised the resampled workspace so that it is never
    /// below the source DEM ([`envelope`]); zero when the DEM's grid is kept.
    pub envelope: EnvelopeReport,
    /// The vertical datum of the elevations, for outputs: heights are above mean sea level in
    /// the source DEM's vertical datum (e.g. `"EGM96 geoid (SRTM)"`); `None` when the file does
    /// not say.
    pub vertical_datum: Option<String>,
    /// The source DEM behind the workspace ([`Terrain::source`]).
    source: Option<std::sync::Arc<SourceDem>>,
    /// No-fly zones over the workspace ([`Terrain::airspace`]).
    airspace: Option<std::sync::Arc<crate::mission::airspace::Zones>>,
    /// Forbidden altitude bands of the zones with a floor or a ceiling ([`Terrain::band_at`]).
    bands: Option<std::sync::Arc<crate::mission::airspace::Bands>>,
}

/// Errors from building or querying a workspace.
#[derive(Debug, thiserror::Error)]
pub enum TerrainError {
    /// A parameter is out of range.
    #[error("invalid terrain parameter: {0}")]
    InvalidParameter(String),
    /// The workspace CRS must be projected in metres.
    #[error("workspace CRS {0} is geographic; a workspace needs a projected CRS in metres")]
    GeographicCrs(String),
    /// Coordinate transformation failed.
    #[error(transparent)]
    Crs(#[from] CrsError),
    /// The requested crop does not overlap the data.
    #[error("crop {0} does not overlap the DEM")]
    EmptyCrop(String),
    /// Every cell of the workspace is nodata.
    #[error("the workspace has no valid elevation (all nodata)")]
    AllNodata,
    /// Every cell is nodata once implausible elevations are removed.
    #[error(
        "no plausible elevation remains: {0} cells hold values outside -500..9000 m (or non-finite), \
         taken as undeclared nodata; is the nodata value or the vertical unit wrong?"
    )]
    NoPlausibleElevation(usize),
    /// The caller's [`crate::progress::Progress`] asked to stop.
    #[error("cancelled")]
    Cancelled,
}

impl Terrain {
    /// Wraps a metric grid. `origin_e`, `origin_n` are the CRS coordinates of the SW outer corner.
    pub fn from_grid(
        mut elevation: Grid<f32>,
        cell_size: f64,
        origin_e: f64,
        origin_n: f64,
        crs: Crs,
        name: impl Into<String>,
    ) -> Result<Self, TerrainError> {
        if !(cell_size.is_finite() && cell_size > 0.0) {
            return Err(TerrainError::InvalidParameter(format!(
                "cell size must be a positive number of metres, got {cell_size}"
            )));
        }
        if elevation.width() < 2 || elevation.height() < 2 {
            return Err(TerrainError::InvalidParameter(format!(
                "workspace must be at least 2x2 cells, got {}x{}",
                elevation.width(),
                elevation.height()
            )));
        }
        if crs.is_geographic() {
            return Err(TerrainError::GeographicCrs(crs.to_string()));
        }
        let implausible_cells = nodata::mask_implausible(elevation.data_mut());
        if elevation.data().iter().all(|v| v.is_nan()) {
            return Err(TerrainError::AllNodata);
        }
        let source_nodata_cells = elevation.data().iter().filter(|v| v.is_nan()).count();
        let utm = Utm::from_crs(&crs);
        Ok(Self {
            elevation,
            cell_size,
            origin_e,
            origin_n,
            crs,
            utm,
            reference: None,
            nodata: NodataReport {
                source_nodata_cells,
                no_fly_cells: source_nodata_cells,
                implausible_cells,
                ..NodataReport::default()
            },
            name: name.into(),
            envelope: EnvelopeReport::default(),
            vertical_datum: None,
            source: None,
            airspace: None,
            bands: None,
        })
    }

    /// Sets the no-fly `zones` on this workspace: the zones closed from the ground with no
    /// ceiling close the cells they touch ([`crate::mission::airspace::close_zones`]); the
    /// zones with a floor or a ceiling keep their cells open and become forbidden altitude
    /// bands ([`crate::mission::airspace::Bands`], [`Terrain::band_at`]) that the shared
    /// clearance checks ([`crate::plan::collision`]) refuse. All zones are kept for the
    /// flyability checker's exact test ([`Terrain::airspace`]). Returns how many cells were
    /// closed.
    pub fn set_airspace(&mut self, zones: crate::mission::airspace::Zones) -> usize {
        use crate::mission::airspace::{Bands, Zones, close_zones};
        let columns = Zones {
            zones: zones
                .zones
                .iter()
                .filter(|z| z.is_column())
                .cloned()
                .collect(),
        };
        let closed = close_zones(self, &columns);
        self.bands = Bands::build(self, &zones).map(std::sync::Arc::new);
        self.airspace = (!zones.is_empty()).then(|| std::sync::Arc::new(zones));
        closed
    }

    /// The forbidden altitude bands of the zones with a floor or a ceiling, if any
    /// ([`Terrain::set_airspace`]).
    pub fn bands(&self) -> Option<&crate::mission::airspace::Bands> {
        self.bands.as_deref()
    }

    /// The forbidden altitude band `(lo, hi)` (m MSL, conservative: see
    /// [`crate::mission::airspace::Bands`]) at `(x, y)`: the hull of the bands of the cells
    /// of its bilinear quad, the cells [`Terrain::elevation_at`] reads. `None` where no zone
    /// with a floor or a ceiling applies (or off the map).
    #[inline]
    pub fn band_at(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let b = self.bands.as_deref()?;
        if !self.contains(x, y) {
            return None;
        }
        let (fc, fr) = self.to_cell(x, y);
        let (w, h) = (self.width(), self.height());
        let c0 = (fc.clamp(0.0, (w - 1) as f64) as usize).min(w - 2);
        let r0 = (fr.clamp(0.0, (h - 1) as f64) as usize).min(h - 2);
        b.at(c0, r0)
    }

    /// A copy of this workspace with the cells of the zones with a floor or a ceiling closed
    /// (`NaN`) too, as if they were closed from the ground up (their bands dropped): for the
    /// 2D planners, which route around every zone. `None` when there are no such zones.
    pub fn with_band_columns_closed(&self) -> Option<Terrain> {
        let b = self.bands.as_deref()?;
        let mut t = self.clone();
        crate::mission::airspace::close_zones(&mut t, b.zones());
        t.bands = None;
        Some(t)
    }

    /// The no-fly zones set on this workspace ([`Terrain::set_airspace`]), if any.
    pub fn airspace(&self) -> Option<&crate::mission::airspace::Zones> {
        self.airspace.as_deref()
    }

    /// Attaches the source DEM the workspace was built from (see [`source`]).
    pub fn set_source(&mut self, source: SourceDem) {
        self.source = Some(std::sync::Arc::new(source));
    }

    /// A workspace from an analytic surface `z = f(x, y)` in a local frame (UTM zone 31N at
    /// 500 km E, 0 N, i.e. 3°E on the equator), for tests and examples.
    pub fn from_fn(
        width: usize,
        height: usize,
        cell_size: f64,
        name: &str,
        f: impl Fn(f64, f64) -> f64,
    ) -> Result<Self, TerrainError> {
        let grid = Grid::from_fn(width, height, |c, r| {
            let x = (c as f64 + 0.5) * cell_size;
            let y = (height as f64 - r as f64 - 0.5) * cell_size;
            f(x, y) as f32
        });
        Self::from_grid(grid, cell_size, 500_000.0, 0.0, Crs::utm(31, true)?, name)
    }

    /// The elevation grid (metres; `NaN` = no-fly), row 0 north.
    #[inline]
    pub fn elevation(&self) -> &Grid<f32> {
        &self.elevation
    }

    /// Replaces the elevation grid (same size), e.g. after filling voids.
    #[cfg_attr(not(test), allow(dead_code))] // tests punch no-fly holes with it
    pub(crate) fn elevation_mut(&mut self) -> &mut Grid<f32> {
        &mut self.elevation
    }

    /// Cell size in metres (square cells).
    #[inline]
    pub fn cell_size(&self) -> f64 {
        self.cell_size
    }

    /// Columns.
    #[inline]
    pub fn width(&self) -> usize {
        self.elevation.width()
    }

    /// Rows.
    #[inline]
    pub fn height(&self) -> usize {
        self.elevation.height()
    }

    /// Extent in metres `(width_m, height_m)`.
    pub fn extent(&self) -> (f64, f64) {
        (
            self.width() as f64 * self.cell_size,
            self.height() as f64 * self.cell_size,
        )
    }

    /// The workspace CRS (projected, metres).
    pub fn crs(&self) -> &Crs {
        &self.crs
    }

    /// CRS coordinates of the SW outer corner.
    pub fn origin(&self) -> (f64, f64) {
        (self.origin_e, self.origin_n)
    }

    /// True when `(x, y)` lies inside the outer extent.
    #[inline]
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let (w, h) = self.extent();
        x >= 0.0 && y >= 0.0 && x <= w && y <= h
    }

    /// Fractional cell coordinates `(col, row)` of the cell-centre lattice for `(x, y)`:
    /// integer values are cell centres.
    #[inline]
    pub fn to_cell(&self, x: f64, y: f64) -> (f64, f64) {
        (
            x / self.cell_size - 0.5,
            self.height() as f64 - 0.5 - y / self.cell_size,
        )
    }

    /// Workspace `(x, y)` of the centre of cell `(col, row)`.
    #[inline]
    pub fn cell_center(&self, col: usize, row: usize) -> (f64, f64) {
        (
            (col as f64 + 0.5) * self.cell_size,
            (self.height() as f64 - row as f64 - 0.5) * self.cell_size,
        )
    }

    /// The cell containing `(x, y)`, or `None` outside.
    #[inline]
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        if !self.contains(x, y) {
            return None;
        }
        let c = ((x / self.cell_size) as usize).min(self.width() - 1);
        let r = ((self.height() as f64 - y / self.cell_size) as usize).min(self.height() - 1);
        Some((c, r))
    }

    /// Bilinear elevation at `(x, y)` in metres; `None` outside the extent or next to a no-fly
    /// cell. Within half a cell of the border the edge cells are extended (clamped).
    #[inline]
    pub fn elevation_at(&self, x: f64, y: f64) -> Option<f64> {
        if !self.contains(x, y) {
            return None;
        }
        let (fc, fr) = self.to_cell(x, y);
        let w = self.width();
        let h = self.height();
        let fc = fc.clamp(0.0, (w - 1) as f64);
        let fr = fr.clamp(0.0, (h - 1) as f64);
        let c0 = (fc as usize).min(w - 2);
        let r0 = (fr as usize).min(h - 2);
        let tx = fc - c0 as f64;
        let ty = fr - r0 as f64;
        let d = self.elevation.data();
        let i = r0 * w + c0;
        let (a, b, c, e) = (d[i], d[i + 1], d[i + w], d[i + w + 1]);
        let v = (1.0 - ty) * ((1.0 - tx) * f64::from(a) + tx * f64::from(b))
            + ty * ((1.0 - tx) * f64::from(c) + tx * f64::from(e));
        v.is_finite().then_some(v)
    }

    /// True when `(x, y)` is inside and over valid (not no-fly) terrain.
    #[inline]
    pub fn is_flyable(&self, x: f64, y: f64) -> bool {
        self.elevation_at(x, y).is_some()
    }

    /// Workspace `(x, y)` to WGS 84 `(lat, lon)` degrees. UTM workspaces use the closed-form
    /// series of [`utm`] (agrees with PROJ to well under a millimetre); others use proj4rs.
    pub fn to_latlon(&self, x: f64, y: f64) -> Result<(f64, f64), CrsError> {
        let (e, n) = (self.origin_e + x, self.origin_n + y);
        let (lon, lat) = match &self.utm {
            Some(u) if e.is_finite() && n.is_finite() => u.inverse(e, n),
            _ => self.crs.to_lonlat(e, n)?,
        };
        Ok((lat, lon))
    }

    /// WGS 84 `(lat, lon)` degrees to workspace `(x, y)` metres (may lie outside the extent).
    pub fn from_latlon(&self, lat: f64, lon: f64) -> Result<(f64, f64), CrsError> {
        let (e, n) = match &self.utm {
            Some(u) if (-90.0..=90.0).contains(&lat) && lon.is_finite() => u.forward(lon, lat),
            _ => self.crs.from_lonlat(lon, lat)?,
        };
        Ok((e - self.origin_e, n - self.origin_n))
    }

    /// The CRS-coordinate georeference of the elevation grid (outer corner of the NW cell,
    /// north-up, square cells), for writing rasters aligned with the workspace.
    pub fn geotransform(&self) -> GeoTransform {
        GeoTransform::north_up(
            self.origin_e,
            self.origin_n + self.height() as f64 * self.cell_size,
            self.cell_size,
            self.cell_size,
        )
    }

    /// The elevation range `(low, high)` the planners' objective refers to (its altitude
    /// reference `z_ref = low + margin`, its altitude bands): the workspace's own
    /// [`Terrain::elevation_range`], unless the workspace is a corridor standing for a larger
    /// area ([`corridor`]), whose range it then carries so that the objective, and hence the
    /// route, does not depend on how much of the area was loaded.
    pub fn reference_range(&self) -> (f64, f64) {
        self.reference.unwrap_or_else(|| self.elevation_range())
    }

    /// Sets the range [`Terrain::reference_range`] returns (`None`: the workspace's own).
    /// Errors unless `low <= high`, both finite, and the range contains every valid elevation.
    pub fn set_reference_range(&mut self, range: Option<(f64, f64)>) -> Result<(), TerrainError> {
        if let Some((lo, hi)) = range {
            let (a, b) = self.elevation_range();
            if !(lo.is_finite() && hi.is_finite() && lo <= a && b <= hi) {
                return Err(TerrainError::InvalidParameter(format!(
                    "reference range {lo}..{hi} must be finite and contain the workspace's \
                     elevations {a}..{b}"
                )));
            }
        }
        self.reference = range;
        Ok(())
    }

    /// Minimum and maximum valid elevation.
    pub fn elevation_range(&self) -> (f64, f64) {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for &v in self.elevation.data() {
            if v.is_finite() {
                lo = lo.min(f64::from(v));
                hi = hi.max(f64::from(v));
            }
        }
        (lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bilinear_is_exact_on_planes_and_none_outside() {
        let t = Terrain::from_fn(20, 10, 30.0, "plane", |x, y| 100.0 + 0.1 * x - 0.2 * y).unwrap();
        for &(x, y) in &[(15.0, 15.0), (123.4, 200.1), (585.0, 285.0)] {
            let z = t.elevation_at(x, y).unwrap();
            assert!(
                (z - (100.0 + 0.1 * x - 0.2 * y)).abs() < 1e-3,
                "{x} {y} {z}"
            );
        }
        assert!(t.elevation_at(-1.0, 5.0).is_none());
        assert!(t.elevation_at(5.0, 301.0).is_none());
        assert_eq!(t.cell_of(0.0, 299.0), Some((0, 0)));
        assert_eq!(t.cell_of(599.9, 0.1), Some((19, 9)));
    }

    #[test]
    fn latlon_round_trip() {
        let t = Terrain::from_fn(10, 10, 100.0, "p", |_, _| 0.0).unwrap();
        let (lat, lon) = t.to_latlon(500.0, 500.0).unwrap();
        let (x, y) = t.from_latlon(lat, lon).unwrap();
        assert!((x - 500.0).abs() < 1e-6 && (y - 500.0).abs() < 1e-6);
    }
}
