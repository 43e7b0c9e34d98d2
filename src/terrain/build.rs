//! Building a [`Terrain`] from a [`Dem`]: crop, reprojection of geographic DEMs into UTM,
//! bilinear resampling, and the nodata policy.
//!
//! # Pipeline
//! 1. **Target rectangle.** The workspace CRS is the DEM's own CRS when it is projected (units
//!    must be metres), or the UTM zone of the area's centre (the crop's centre, else the DEM's)
//!    for a geographic DEM, hemisphere from the centre latitude. The target rectangle is the
//!    bounding box, in that CRS, of the DEM footprint, intersected with the crop ([`Crop`]).
//! 2. **Source window.** Only the part of the native grid that the target needs is read: the
//!    pixel bounding box of the target rectangle's outline (sampled densely, so the curved
//!    image of a UTM rectangle in lon/lat is covered) plus a two-cell margin.
//! 3. **Nodata** ([`super::nodata`]) on the native window, before resampling: small voids are
//!    filled, large ones stay `NaN`. A void cut by the window edge is measured in the full
//!    raster; the window grows to contain it when it is small, and it is forced no-fly when it
//!    is large, so a crop never changes how a void is treated.
//! 4. **Grid.** A projected, north-up, square-pixel DEM keeps its grid exactly (the crop snaps
//!    to whole native cells) unless a different `cell_size_m` is asked for. Otherwise the
//!    workspace is a north-up grid of square cells aligned to whole multiples of the cell size
//!    in the target CRS, resampled bilinearly. The default cell size of a geographic DEM is the
//!    geometric mean of its E-W and N-S spacings in metres at the centre latitude (ellipsoidal
//!    radii of curvature), rounded to a whole metre; for a rotated or non-square projected grid
//!    it is the geometric mean of the pixel sides.
//! 5. **Resampling.** For every output cell centre the source position is found by the exact
//!    inverse map (inverse UTM from [`super::utm`], then the inverse geotransform) on a coarse
//!    lattice of every [`LATTICE_STEP`] output cells, and by bilinear interpolation of the
//!    source position inside each lattice block. The map is smooth, so the interpolation error
//!    is `≤ (8·cell)²/8 · max|∂²p|`; the dominant curvature is that of the parallels,
//!    `tan φ / R`, which gives an error on the ground of about `(8·cell)² · tan|φ| / (8 R)`:
//!    6 mm for 85 m cells at 33°, 3.5 cm for 100 m cells at 70° (test `lattice_error_is_tiny`
//!    checks it against this bound with a 25 % allowance), far below any DEM's accuracy. For
//!    affine maps (projected DEMs) it is exact. Elevation is
//!    then bilinear in the native samples; any `NaN` among the four neighbours gives `NaN`.
//!    Output cells whose source position lies outside the DEM (more than half a pixel beyond
//!    the outer samples) are `NaN` (no-fly) and counted in [`NodataReport::outside_cells`].
//!    Rows are computed in parallel (rayon); each cell depends only on its inputs, so the
//!    result is identical for any thread count.

use rayon::prelude::*;
use serde::Serialize;

use super::nodata::{count_implausible, fill_small_voids, mask_implausible, small_region_bbox};
use super::utm::{Utm, radii_of_curvature};
use super::{NodataReport, Terrain, TerrainError};
use crate::dem::{Dem, MAX_CELLS};
use crate::grid::{Crs, GeoTransform, Grid};
use crate::progress::Progress;

/// Output cells between exact inverse-projection lattice nodes (see the module docs).
pub const LATTICE_STEP: usize = 8;

/// Extra native cells read around the target area.
const MARGIN_CELLS: usize = 2;

/// A crop of the source DEM, in WGS 84 degrees / metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Crop {
    /// A lat/lon box.
    BBox {
        /// South edge (deg).
        south: f64,
        /// West edge (deg).
        west: f64,
        /// North edge (deg).
        north: f64,
        /// East edge (deg).
        east: f64,
    },
    /// A square of half-side `radius_m` around a centre.
    Center {
        /// Centre latitude (deg).
        lat: f64,
        /// Centre longitude (deg).
        lon: f64,
        /// Half the side of the square (m).
        radius_m: f64,
    },
}

impl Crop {
    /// Checks ranges: latitudes in [-90, 90], south < north, west < east (a box may not cross
    /// the antimeridian), a positive finite radius.
    pub fn validate(&self) -> Result<(), TerrainError> {
        let bad = |m: String| Err(TerrainError::InvalidParameter(m));
        match *self {
            Crop::BBox {
                south,
                west,
                north,
                east,
            } => {
                if ![south, west, north, east].iter().all(|v| v.is_finite()) {
                    return bad(format!("crop box has a non-finite edge: {self}"));
                }
                if !(-90.0..=90.0).contains(&south) || !(-90.0..=90.0).contains(&north) {
                    return bad(format!("crop box latitudes must lie in [-90, 90]: {self}"));
                }
                if south >= north || west >= east {
                    return bad(format!(
                        "crop box must have south < north and west < east: {self}"
                    ));
                }
                Ok(())
            }
            Crop::Center { lat, lon, radius_m } => {
                if !(lat.is_finite() && lon.is_finite() && (-90.0..=90.0).contains(&lat)) {
                    return bad(format!("crop centre is not a valid lat/lon: {self}"));
                }
                if !(radius_m.is_finite() && radius_m > 0.0) {
                    return bad(format!("crop radius must be positive: {self}"));
                }
                Ok(())
            }
        }
    }

    /// The crop's centre `(lon, lat)` in degrees.
    pub fn center_lonlat(&self) -> (f64, f64) {
        match *self {
            Crop::BBox {
                south,
                west,
                north,
                east,
            } => ((west + east) / 2.0, (south + north) / 2.0),
            Crop::Center { lat, lon, .. } => (lon, lat),
        }
    }
}

impl std::fmt::Display for Crop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Crop::BBox {
                south,
                west,
                north,
                east,
            } => write!(f, "box S {south} W {west} N {north} E {east}"),
            Crop::Center { lat, lon, radius_m } => {
                write!(f, "{radius_m} m around {lat},{lon}")
            }
        }
    }
}

/// What to do with nodata cells.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NodataPolicy {
    /// Voids (4-connected) of at most this many cells are filled by interpolation; larger ones
    /// stay no-fly. 0 fills nothing.
    pub max_fill_cells: usize,
}

impl Default for NodataPolicy {
    fn default() -> Self {
        Self { max_fill_cells: 64 }
    }
}

/// Parameters of [`Terrain::from_dem`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct TerrainParams {
    /// Workspace cell size (m). `None`: close to the native spacing.
    pub cell_size_m: Option<f64>,
    /// Optional crop.
    pub crop: Option<Crop>,
    /// Nodata handling.
    pub nodata: NodataPolicy,
}

impl TerrainParams {
    /// Checks the cell size and the crop.
    pub fn validate(&self) -> Result<(), TerrainError> {
        if let Some(cs) = self.cell_size_m
            && !(cs.is_finite() && cs > 0.0)
        {
            return Err(TerrainError::InvalidParameter(format!(
                "cell size must be a positive number of metres, got {cs}"
            )));
        }
        if let Some(c) = &self.crop {
            c.validate()?;
        }
        Ok(())
    }
}

/// A rectangle `(min_x, min_y, max_x, max_y)`.
type Rect = (f64, f64, f64, f64);

fn intersect(a: Rect, b: Rect) -> Option<Rect> {
    let r = (a.0.max(b.0), a.1.max(b.1), a.2.min(b.2), a.3.min(b.3));
    (r.0 < r.2 && r.1 < r.3).then_some(r)
}

/// Points along the outline of a rectangle, `per_edge` intervals per edge.
fn outline(r: Rect, per_edge: usize) -> Vec<(f64, f64)> {
    let mut pts = Vec::with_capacity(4 * per_edge);
    for k in 0..per_edge {
        let t = k as f64 / per_edge as f64;
        pts.push((r.0 + t * (r.2 - r.0), r.1));
        pts.push((r.2, r.1 + t * (r.3 - r.1)));
        pts.push((r.2 - t * (r.2 - r.0), r.3));
        pts.push((r.0, r.3 - t * (r.3 - r.1)));
    }
    pts
}

fn bbox_of(pts: impl IntoIterator<Item = (f64, f64)>) -> Option<Rect> {
    let mut b = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in pts {
        if x.is_finite() && y.is_finite() {
            b = (b.0.min(x), b.1.min(y), b.2.max(x), b.3.max(y));
        }
    }
    (b.0 <= b.2 && b.1 <= b.3).then_some(b)
}

/// The workspace projection for the lon/lat outline `area` around `centre`
/// ([`Utm::for_area`]): the centre's UTM zone when it is true to scale within 0.1 %
/// over the area, else a transverse Mercator centred on it. Says which, with the scale error,
/// when it is not the zone.
fn choose_projection(area: &[(f64, f64)], centre: (f64, f64), progress: &mut dyn Progress) -> Utm {
    let chosen = Utm::for_area(area, centre);
    let (utm, err) = (chosen.projection, chosen.scale_error);
    if !utm.is_utm() {
        let name = utm
            .crs()
            .map_or_else(|_| "a transverse Mercator".into(), |c| c.to_string());
        progress.note(&format!(
            "the area reaches beyond UTM zone {} (scale error up to {:.2} % there); the \
             workspace is in {name}, true to scale within {:.3} %",
            chosen.zone.zone(),
            chosen.zone_scale_error * 100.0,
            err * 100.0
        ));
    }
    if err > super::utm::MAX_SCALE_ERROR {
        progress.note(&format!(
            "warning: the area is too wide east–west for one transverse Mercator within 0.1 % \
             of true scale: distances are off by up to {:.2} % at its edges; crop it (--bbox or \
             --center/--radius-km) for exact lengths",
            err * 100.0
        ));
    }
    utm
}

/// How a target CRS point maps to the source CRS.
#[derive(Clone, Copy)]
enum Mapping<'a> {
    /// Same CRS.
    Identity,
    /// Target is UTM, source is lon/lat degrees; `lon_ref` is near the DEM's longitudes (for
    /// DEMs stored in 0..360).
    InverseUtm { utm: Utm, lon_ref: f64 },
    /// Target is UTM, source is a projected CRS whose scale departs from 1 (Web Mercator and
    /// the like): inverse UTM to lon/lat, then the source projection.
    UtmToProjected { utm: Utm, source: &'a Crs },
}

impl Mapping<'_> {
    #[inline]
    fn source_of(self, e: f64, n: f64) -> (f64, f64) {
        match self {
            Mapping::Identity => (e, n),
            Mapping::InverseUtm { utm, lon_ref } => {
                let (lon, lat) = utm.inverse(e, n);
                (lon + 360.0 * ((lon_ref - lon) / 360.0).round(), lat)
            }
            Mapping::UtmToProjected { utm, source } => {
                let (lon, lat) = utm.inverse(e, n);
                source.from_lonlat(lon, lat).unwrap_or((f64::NAN, f64::NAN))
            }
        }
    }
}

/// Largest relative departure of the point scale from 1 accepted for a projected DEM's own
/// CRS as the workspace frame; beyond it the DEM is reprojected into UTM (issue 10, item 2).
pub const MAX_SCALE_DEPARTURE: f64 = 1e-3;

/// The point scale of projected `crs` at CRS point `(e, n)`: CRS units per ground metre along
/// the easting and the northing axes (ellipsoidal radii of curvature; 1 for a true-length
/// projection, `1/cos φ` for Web Mercator).
pub fn point_scale(crs: &Crs, e: f64, n: f64) -> Result<(f64, f64), TerrainError> {
    let h = 10.0;
    let (lon0, lat0) = crs.to_lonlat(e, n)?;
    let (m, nr) = radii_of_curvature(lat0);
    let ground = |(lon, lat): (f64, f64)| {
        ((lon - lon0).to_radians() * nr * lat0.to_radians().cos())
            .hypot((lat - lat0).to_radians() * m)
    };
    let ke = h / ground(crs.to_lonlat(e + h, n)?);
    let kn = h / ground(crs.to_lonlat(e, n + h)?);
    Ok((ke, kn))
}

/// The largest `|k − 1|` of [`point_scale`] over a 5 x 5 lattice of `rect` (CRS units) and the
/// scale at its centre.
fn scale_departure(crs: &Crs, rect: Rect) -> Result<Option<(f64, f64)>, TerrainError> {
    let mut worst = 0.0f64;
    for j in 0..5 {
        for i in 0..5 {
            let e = rect.0 + (rect.2 - rect.0) * i as f64 / 4.0;
            let n = rect.1 + (rect.3 - rect.1) * j as f64 / 4.0;
            if let Ok((ke, kn)) = point_scale(crs, e, n)
                && ke.is_finite()
                && kn.is_finite()
            {
                worst = worst.max((ke - 1.0).abs()).max((kn - 1.0).abs());
            }
        }
    }
    let (ke, kn) = point_scale(crs, (rect.0 + rect.2) / 2.0, (rect.1 + rect.3) / 2.0)?;
    Ok(Some((worst, (ke * kn).sqrt())))
}

/// A window of native cells `[c0, c1) x [r0, r1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Window {
    c0: usize,
    r0: usize,
    c1: usize,
    r1: usize,
}

impl Window {
    fn width(&self) -> usize {
        self.c1 - self.c0
    }
    fn height(&self) -> usize {
        self.r1 - self.r0
    }
}

fn metric_units(crs: &Crs) -> bool {
    let p = crs.proj4();
    let units_ok = p
        .split_whitespace()
        .find_map(|t| t.strip_prefix("+units="))
        .is_none_or(|u| u == "m");
    let to_meter_ok = p
        .split_whitespace()
        .find_map(|t| t.strip_prefix("+to_meter="))
        .is_none_or(|v| v.parse::<f64>().is_ok_and(|f| (f - 1.0).abs() < 1e-12));
    units_ok && to_meter_ok
}

impl Terrain {
    /// Builds the metric workspace from a DEM: a projected north-up DEM keeps its CRS and grid;
    /// a geographic one is resampled (bilinear) into the UTM zone of its centre. See the
    /// [module docs](self) for the steps and their guarantees.
    pub fn from_dem(
        dem: &Dem,
        params: &TerrainParams,
        progress: &mut dyn Progress,
    ) -> Result<Terrain, TerrainError> {
        build(dem, None, params, Sub::Whole, progress).map(|b| b.expect("a terrain"))
    }

    /// The grid [`Terrain::from_dem`] would build with `params` (size, cell size, CRS, origin),
    /// computed from the DEM's header alone: no sample is read or resampled.
    pub fn frame_of(dem: &Dem, params: &TerrainParams) -> Result<Frame, TerrainError> {
        let mut frame = None;
        build(
            dem,
            None,
            params,
            Sub::FrameOnly(&mut frame),
            &mut crate::progress::NoProgress,
        )?;
        frame.ok_or_else(|| TerrainError::InvalidParameter("no frame".into()))
    }

    /// A window of the workspace [`Terrain::from_dem`] would build: the cells `window` of
    /// [`Terrain::frame_of`]'s grid, built from the part of the DEM they need only. Cell for
    /// cell the values equal the whole workspace's when `window.c0` and `window.r0` are
    /// multiples of [`LATTICE_STEP`] (the resampling lattice is then shared) — every sum is
    /// taken in the same order on the same inputs; the nodata policy already treats voids as in
    /// the full raster. The window is clamped to the frame.
    pub fn from_dem_window(
        dem: &Dem,
        params: &TerrainParams,
        window: CellWindow,
        progress: &mut dyn Progress,
    ) -> Result<Terrain, TerrainError> {
        build(dem, None, params, Sub::Window(window), progress).map(|b| b.expect("a terrain"))
    }
}

/// A rectangle of whole cells `[c0, c1) × [r0, r1)` of a workspace grid (row 0 north).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct CellWindow {
    /// First column.
    pub c0: usize,
    /// First row (north).
    pub r0: usize,
    /// One past the last column.
    pub c1: usize,
    /// One past the last row.
    pub r1: usize,
}

impl CellWindow {
    /// Columns.
    pub fn width(&self) -> usize {
        self.c1.saturating_sub(self.c0)
    }
    /// Rows.
    pub fn height(&self) -> usize {
        self.r1.saturating_sub(self.r0)
    }
    /// Cells.
    pub fn cells(&self) -> usize {
        self.width() * self.height()
    }
}

/// The grid of a workspace before any sample is read (see [`Terrain::frame_of`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Cell size (m).
    pub cell_size: f64,
    /// CRS coordinates of the SW outer corner.
    pub origin_e: f64,
    /// CRS coordinates of the SW outer corner.
    pub origin_n: f64,
    /// The workspace CRS.
    pub crs: Crs,
}

impl Frame {
    /// The whole grid as a window.
    pub fn full(&self) -> CellWindow {
        CellWindow {
            c0: 0,
            r0: 0,
            c1: self.width,
            r1: self.height,
        }
    }
}

/// What [`build`] makes.
enum Sub<'a> {
    Whole,
    Window(CellWindow),
    FrameOnly(&'a mut Option<Frame>),
    /// The source cells `(c0, r0, c1, r1)` a window needs (before void growth).
    Need(CellWindow, &'a mut Option<(usize, usize, usize, usize)>),
}

/// A DEM whose grid is only a part of a larger raster (a [`crate::source::Source`] reads the
/// part a corridor needs): `dem.transform` is the whole raster's, `dem.elevation` holds its
/// cells `[offset.0, offset.0 + w) x [offset.1, offset.1 + h)`.
#[derive(Debug)]
pub(crate) struct Part {
    /// The first column and row of the part in the whole raster.
    pub offset: (usize, usize),
    /// The whole raster's size.
    pub full: (usize, usize),
    /// The objective's reference range of the whole raster (the part cannot know it).
    pub reference: Option<(f64, f64)>,
    /// Set when the part was too small: a void reaching its cut edge needs more of the raster
    /// (the caller reads a larger part and builds again).
    pub short: std::cell::Cell<bool>,
}

impl Terrain {
    /// The source cells `(c0, r0, c1, r1)` of a raster of `full` cells with `dem`'s transform
    /// and CRS that [`Terrain::from_dem_window`] reads for `window` (before the void policy
    /// grows it); `dem.elevation` is not read.
    pub(crate) fn need_of(
        dem: &Dem,
        full: (usize, usize),
        params: &TerrainParams,
        window: CellWindow,
    ) -> Result<(usize, usize, usize, usize), TerrainError> {
        let part = Part {
            offset: (0, 0),
            full,
            reference: None,
            short: std::cell::Cell::new(false),
        };
        let mut need = None;
        build(
            dem,
            Some(&part),
            params,
            Sub::Need(window, &mut need),
            &mut crate::progress::NoProgress,
        )?;
        need.ok_or_else(|| TerrainError::InvalidParameter("no source window".into()))
    }

    /// [`Terrain::frame_of`] for a raster of `full` cells with `dem`'s transform and CRS.
    pub(crate) fn frame_of_part(
        dem: &Dem,
        full: (usize, usize),
        params: &TerrainParams,
    ) -> Result<Frame, TerrainError> {
        let part = Part {
            offset: (0, 0),
            full,
            reference: None,
            short: std::cell::Cell::new(false),
        };
        let mut frame = None;
        build(
            dem,
            Some(&part),
            params,
            Sub::FrameOnly(&mut frame),
            &mut crate::progress::NoProgress,
        )?;
        frame.ok_or_else(|| TerrainError::InvalidParameter("no frame".into()))
    }

    /// [`Terrain::from_dem_window`] (or [`Terrain::from_dem`] with `window: None`) on a part
    /// of a raster.
    pub(crate) fn from_part(
        dem: &Dem,
        part: &Part,
        params: &TerrainParams,
        window: Option<CellWindow>,
        progress: &mut dyn Progress,
    ) -> Result<Terrain, TerrainError> {
        let sub = match window {
            Some(w) => Sub::Window(w),
            None => Sub::Whole,
        };
        build(dem, Some(part), params, sub, progress).map(|b| b.expect("a terrain"))
    }
}

fn build(
    dem: &Dem,
    part: Option<&Part>,
    params: &TerrainParams,
    mut sub: Sub<'_>,
    progress: &mut dyn Progress,
) -> Result<Option<Terrain>, TerrainError> {
    params.validate()?;
    let src_crs = dem.crs.clone().ok_or_else(|| {
        TerrainError::InvalidParameter(
            "the DEM has no CRS; name one (e.g. --crs EPSG:21781)".into(),
        )
    })?;
    let (sw, sh) = part.map_or((dem.elevation.width(), dem.elevation.height()), |p| p.full);
    if sw < 2 || sh < 2 {
        return Err(TerrainError::InvalidParameter(format!(
            "the DEM must be at least 2x2 cells, got {sw}x{sh}"
        )));
    }
    let t = dem.transform;
    if t.invert(0.0, 0.0).is_none() {
        return Err(TerrainError::InvalidParameter(
            "the DEM's geotransform is singular".into(),
        ));
    }
    let name = dem
        .path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "dem".into());
    let src_bounds = t.bounds(sw, sh);
    let crop_desc = || {
        params
            .crop
            .map(|c| c.to_string())
            .unwrap_or_else(|| "(none)".into())
    };

    // 1. Target CRS, mapping, rectangle and cell size.
    let (dst_crs, mapping, target, cell, keep_grid) = if src_crs.is_geographic() {
        let (clon, clat) = match &params.crop {
            Some(c) => c.center_lonlat(),
            None => {
                let (x, y) = t.apply(sw as f64 / 2.0, sh as f64 / 2.0);
                (x, y)
            }
        };
        if !(-89.0..=89.0).contains(&clat) {
            return Err(TerrainError::InvalidParameter(format!(
                "centre latitude {clat:.3} is too close to a pole for a UTM workspace"
            )));
        }
        // The zone of the centre frames the crop; the workspace projection is chosen below
        // from the area itself.
        let zone_utm = Utm::for_lonlat(clon, clat);
        let lon_ref = t.apply(sw as f64 / 2.0, sh as f64 / 2.0).0;
        let shift = |lon: f64| lon + 360.0 * ((lon_ref - lon) / 360.0).round();
        // The lon/lat region of interest: DEM bounds, intersected with the crop's.
        let crop_ll = match params.crop {
            None => None,
            Some(Crop::BBox {
                south,
                west,
                north,
                east,
            }) => Some((shift(west), south, shift(west) + (east - west), north)),
            Some(Crop::Center { lat, lon, radius_m }) => {
                let (e, n) = zone_utm.forward(lon, lat);
                // A little more than the square, so the square in the chosen projection fits.
                let r = radius_m * 1.01;
                let sq = (e - r, n - r, e + r, n + r);
                bbox_of(outline(sq, 16).into_iter().map(|(x, y)| {
                    let (lo, la) = zone_utm.inverse(x, y);
                    (shift(lo), la)
                }))
            }
        };
        let ll_bounds = (src_bounds.0, src_bounds.1, src_bounds.2, src_bounds.3);
        let roi = match crop_ll {
            Some(c) => {
                intersect(ll_bounds, c).ok_or_else(|| TerrainError::EmptyCrop(crop_desc()))?
            }
            None => ll_bounds,
        };
        if (roi.2 - roi.0) > 24.0 || roi.1 < -89.5 || roi.3 > 89.5 {
            return Err(TerrainError::InvalidParameter(format!(
                "the area (lon {:.3}..{:.3}, lat {:.3}..{:.3}) is too large for one transverse \
                     Mercator workspace; crop it (e.g. --bbox or --center/--radius-km)",
                roi.0, roi.2, roi.1, roi.3
            )));
        }
        let utm = choose_projection(&outline(roi, 64), (clon, clat), progress);
        let cm = utm.central_meridian_deg();
        let off = |l: f64| ((l - cm + 180.0).rem_euclid(360.0) - 180.0).abs();
        if off(roi.0).max(off(roi.2)) > 15.0 {
            return Err(TerrainError::InvalidParameter(format!(
                "the area (lon {:.3}..{:.3}, lat {:.3}..{:.3}) is too large for one transverse \
                     Mercator workspace; crop it (e.g. --bbox or --center/--radius-km)",
                roi.0, roi.2, roi.1, roi.3
            )));
        }
        let footprint = bbox_of(
            outline(roi, 64)
                .into_iter()
                .map(|(lo, la)| utm.forward(lo, la)),
        )
        .ok_or_else(|| TerrainError::EmptyCrop(crop_desc()))?;
        let target = match params.crop {
            Some(Crop::Center { lat, lon, radius_m }) => {
                let (e, n) = utm.forward(lon, lat);
                intersect(
                    footprint,
                    (e - radius_m, n - radius_m, e + radius_m, n + radius_m),
                )
                .ok_or_else(|| TerrainError::EmptyCrop(crop_desc()))?
            }
            _ => footprint,
        };
        let cell = match params.cell_size_m {
            Some(c) => c,
            None => {
                let (m, nrad) = radii_of_curvature(clat);
                let (dlon, dlat) = if t.is_north_up() {
                    t.pixel_size()
                } else {
                    let c = &t.0;
                    let s = (c[1] * c[5] - c[2] * c[4]).abs().sqrt();
                    (s, s)
                };
                let dx = dlon.to_radians() * nrad * clat.to_radians().cos();
                let dy = dlat.to_radians() * m;
                (dx * dy).sqrt().round().max(1.0)
            }
        };
        let crs = utm.crs()?;
        (
            crs,
            Mapping::InverseUtm { utm, lon_ref },
            target,
            cell,
            false,
        )
    } else if !metric_units(&src_crs) {
        return Err(TerrainError::InvalidParameter(format!(
            "the DEM's CRS {src_crs} is not in metres; a workspace needs metric units"
        )));
    } else if let Some((departure, k_centre)) =
        scale_departure(&src_crs, src_bounds)?.filter(|s| s.0 > MAX_SCALE_DEPARTURE)
    {
        // A projection that is not true to scale here (Web Mercator: 1/cos φ): the DEM is
        // reprojected into the UTM zone of the area's centre, as geographic DEMs are.
        let (clon, clat) = match &params.crop {
            Some(c) => c.center_lonlat(),
            None => src_crs.to_lonlat(
                (src_bounds.0 + src_bounds.2) / 2.0,
                (src_bounds.1 + src_bounds.3) / 2.0,
            )?,
        };
        if !(-80.0..=84.0).contains(&clat) {
            return Err(TerrainError::InvalidParameter(format!(
                "centre latitude {clat:.3} is outside the UTM range for reprojecting {src_crs}"
            )));
        }
        let zone_utm = Utm::for_lonlat(clon, clat);
        // The area in lon/lat: the source's outline, or the crop's when one is given.
        let mut area = Vec::new();
        match params.crop {
            Some(Crop::BBox {
                south,
                west,
                north,
                east,
            }) => area.extend(outline((west, south, east, north), 64)),
            Some(Crop::Center { lat, lon, radius_m }) => {
                let (e, n) = zone_utm.forward(lon, lat);
                let r = radius_m * 1.01;
                area.extend(
                    outline((e - r, n - r, e + r, n + r), 16)
                        .into_iter()
                        .map(|(x, y)| zone_utm.inverse(x, y)),
                );
            }
            None => {
                for (e, n) in outline(src_bounds, 64) {
                    area.push(src_crs.to_lonlat(e, n)?);
                }
            }
        }
        let utm = choose_projection(&area, (clon, clat), progress);
        let mut fp = Vec::new();
        for (e, n) in outline(src_bounds, 64) {
            let (lo, la) = src_crs.to_lonlat(e, n)?;
            fp.push(utm.forward(lo, la));
        }
        let footprint = bbox_of(fp).ok_or_else(|| TerrainError::EmptyCrop(crop_desc()))?;
        let crop_rect = match params.crop {
            None => None,
            Some(Crop::BBox {
                south,
                west,
                north,
                east,
            }) => bbox_of(
                outline((west, south, east, north), 16)
                    .into_iter()
                    .map(|(lo, la)| utm.forward(lo, la)),
            ),
            Some(Crop::Center { lat, lon, radius_m }) => {
                let (e, n) = utm.forward(lon, lat);
                Some((e - radius_m, n - radius_m, e + radius_m, n + radius_m))
            }
        };
        let target = match crop_rect {
            Some(c) => {
                intersect(footprint, c).ok_or_else(|| TerrainError::EmptyCrop(crop_desc()))?
            }
            None => footprint,
        };
        let cm = utm.central_meridian_deg();
        for (e, n) in outline(target, 8) {
            let (lo, _) = utm.inverse(e, n);
            if ((lo - cm + 180.0).rem_euclid(360.0) - 180.0).abs() > 15.0 {
                return Err(TerrainError::InvalidParameter(format!(
                    "the area is too large for one transverse Mercator workspace (reprojecting \
                     {src_crs}); crop it (e.g. --bbox or --center/--radius-km)"
                )));
            }
        }
        let cell = match params.cell_size_m {
            Some(c) => c,
            None => {
                let c = &t.0;
                let native = (c[1] * c[5] - c[2] * c[4]).abs().sqrt();
                (native / k_centre).round().max(1.0)
            }
        };
        let crs = utm.crs()?;
        progress.note(&format!(
            "{src_crs} departs from true scale by up to {:.2} % here; reprojected into {crs}",
            departure * 100.0
        ));
        (
            crs,
            Mapping::UtmToProjected {
                utm,
                source: &src_crs,
            },
            target,
            cell,
            false,
        )
    } else {
        let crop_rect = match params.crop {
            None => None,
            Some(Crop::BBox {
                south,
                west,
                north,
                east,
            }) => {
                let mut pts = Vec::new();
                for (lo, la) in outline((west, south, east, north), 16) {
                    pts.push(src_crs.from_lonlat(lo, la)?);
                }
                bbox_of(pts)
            }
            Some(Crop::Center { lat, lon, radius_m }) => {
                let (e, n) = src_crs.from_lonlat(lon, lat)?;
                Some((e - radius_m, n - radius_m, e + radius_m, n + radius_m))
            }
        };
        let target = match crop_rect {
            Some(c) => {
                intersect(src_bounds, c).ok_or_else(|| TerrainError::EmptyCrop(crop_desc()))?
            }
            None => src_bounds,
        };
        let (dx, dy) = t.pixel_size();
        let square_north_up = t.is_north_up() && (dx - dy).abs() <= 1e-9 * dx;
        let keep = square_north_up
            && params
                .cell_size_m
                .is_none_or(|c| (c - dx).abs() <= 1e-9 * dx);
        let cell = match params.cell_size_m {
            Some(c) => c,
            None if t.is_north_up() => (dx * dy).sqrt(),
            None => {
                let c = &t.0;
                (c[1] * c[5] - c[2] * c[4]).abs().sqrt()
            }
        };
        (src_crs.clone(), Mapping::Identity, target, cell, keep)
    };

    // 2. Source window (pixel coordinates of the target outline, plus a margin).
    let to_px = |e: f64, n: f64| {
        let (sx, sy) = mapping.source_of(e, n);
        t.invert(sx, sy).unwrap_or((f64::NAN, f64::NAN))
    };
    // The window of the frame to build, clamped (at least 2x2 cells).
    let clamp_sub = |w: CellWindow, fw: usize, fh: usize| -> Result<CellWindow, TerrainError> {
        let c = CellWindow {
            c0: w.c0.min(fw),
            r0: w.r0.min(fh),
            c1: w.c1.min(fw),
            r1: w.r1.min(fh),
        };
        if c.width() < 2 || c.height() < 2 {
            return Err(TerrainError::InvalidParameter(format!(
                "window {w:?} leaves fewer than 2x2 cells of the {fw}x{fh} workspace"
            )));
        }
        Ok(c)
    };
    let mut geom = None;
    let whole_need;
    let need = if keep_grid {
        // Whole native cells overlapping the target rectangle.
        let (a, b) = (to_px(target.0, target.3), to_px(target.2, target.1));
        let eps = 1e-3;
        let whole = Window {
            c0: (a.0 + eps).floor().clamp(0.0, sw as f64) as usize,
            r0: (a.1 + eps).floor().clamp(0.0, sh as f64) as usize,
            c1: (b.0 - eps).ceil().clamp(0.0, sw as f64) as usize,
            r1: (b.1 - eps).ceil().clamp(0.0, sh as f64) as usize,
        };
        whole_need = whole;
        match &mut sub {
            Sub::Whole => whole,
            Sub::FrameOnly(f) => {
                let (e, n) = t.apply(whole.c0 as f64, whole.r1 as f64);
                **f = Some(Frame {
                    width: whole.width(),
                    height: whole.height(),
                    cell_size: t.pixel_size().0,
                    origin_e: e,
                    origin_n: n,
                    crs: dst_crs.clone(),
                });
                return Ok(None);
            }
            Sub::Window(w) | Sub::Need(w, _) => {
                let w = clamp_sub(*w, whole.width(), whole.height())?;
                Window {
                    c0: whole.c0 + w.c0,
                    r0: whole.r0 + w.r0,
                    c1: whole.c0 + w.c1,
                    r1: whole.r0 + w.r1,
                }
            }
        }
    } else {
        // The output grid: whole multiples of the cell size in the target CRS.
        let x0 = (target.0 / cell).floor() * cell;
        let y0 = (target.1 / cell).floor() * cell;
        let w_out = ((target.2 - x0) / cell).ceil().max(2.0);
        let h_out = ((target.3 - y0) / cell).ceil().max(2.0);
        let too_many = |w: f64, h: f64| {
            TerrainError::InvalidParameter(format!(
                "a {cell} m cell size gives {w} x {h} cells, beyond the limit of \
                     {MAX_CELLS}; choose a larger cell size or a smaller crop"
            ))
        };
        let y_top = y0 + h_out * cell;
        let g = match &mut sub {
            Sub::Whole => {
                if w_out * h_out > MAX_CELLS as f64 {
                    return Err(too_many(w_out, h_out));
                }
                OutGrid {
                    x0,
                    y_top,
                    cell,
                    width: w_out as usize,
                    height: h_out as usize,
                }
            }
            Sub::FrameOnly(f) => {
                // A frame may be larger than one workspace (only windows of it are built),
                // but its cell counts must stay representable.
                if w_out * h_out > 1e15 {
                    return Err(too_many(w_out, h_out));
                }
                **f = Some(Frame {
                    width: w_out as usize,
                    height: h_out as usize,
                    cell_size: cell,
                    origin_e: x0,
                    origin_n: y0,
                    crs: dst_crs.clone(),
                });
                return Ok(None);
            }
            Sub::Window(w) | Sub::Need(w, _) => {
                let w = *w;
                if w_out * h_out > 1e15 {
                    return Err(too_many(w_out, h_out));
                }
                let w = clamp_sub(w, w_out as usize, h_out as usize)?;
                if w.cells() as u64 > MAX_CELLS {
                    return Err(too_many(w.width() as f64, w.height() as f64));
                }
                OutGrid {
                    x0: x0 + w.c0 as f64 * cell,
                    y_top: y_top - w.r0 as f64 * cell,
                    cell,
                    width: w.width(),
                    height: w.height(),
                }
            }
        };
        // The source window covers the grid actually built.
        let source_window = |tgt: Rect| -> Result<Window, TerrainError> {
            let px = bbox_of(
                outline(tgt, 64)
                    .into_iter()
                    .map(|(e, n)| to_px(e, n))
                    .chain(std::iter::once(to_px(
                        (tgt.0 + tgt.2) / 2.0,
                        (tgt.1 + tgt.3) / 2.0,
                    ))),
            )
            .ok_or_else(|| TerrainError::EmptyCrop(crop_desc()))?;
            let m = MARGIN_CELLS as f64;
            Ok(Window {
                c0: (px.0 - m).floor().clamp(0.0, sw as f64) as usize,
                r0: (px.1 - m).floor().clamp(0.0, sh as f64) as usize,
                c1: (px.2 + m).ceil().clamp(0.0, sw as f64) as usize,
                r1: (px.3 + m).ceil().clamp(0.0, sh as f64) as usize,
            })
        };
        whole_need = source_window(target)?;
        let need = match &sub {
            Sub::Whole => whole_need,
            _ => source_window((
                g.x0,
                g.y_top - g.height as f64 * cell,
                g.x0 + g.width as f64 * cell,
                g.y_top,
            ))?,
        };
        geom = Some(g);
        need
    };
    if need.c1 < need.c0 + 2 || need.r1 < need.r0 + 2 {
        return Err(TerrainError::EmptyCrop(format!(
            "{} (fewer than 2x2 source cells)",
            crop_desc()
        )));
    }
    if let Sub::Need(_, out) = &mut sub {
        **out = Some((need.c0, need.r0, need.c1, need.r1));
        return Ok(None);
    }
    // A part of a larger raster: grid operations below work in the part's cells.
    let (ox, oy) = part.map_or((0, 0), |p| p.offset);
    let (lw, lh) = (dem.elevation.width(), dem.elevation.height());
    let local = |w: Window| -> Option<Window> {
        (w.c0 >= ox && w.r0 >= oy && w.c1 <= ox + lw && w.r1 <= oy + lh).then(|| Window {
            c0: w.c0 - ox,
            r0: w.r0 - oy,
            c1: w.c1 - ox,
            r1: w.r1 - oy,
        })
    };
    let short = || {
        if let Some(p) = part {
            p.short.set(true);
        }
        TerrainError::InvalidParameter(
            "the part of the source read does not cover the window (internal)".into(),
        )
    };
    let need_l = local(need).ok_or_else(short)?;

    // 3. Nodata on the native window.
    if progress.is_cancelled() {
        return Err(TerrainError::Cancelled);
    }
    progress.start("nodata", 0);
    let max_fill = params.nodata.max_fill_cells;
    // Implausible values (undeclared nodata such as -3.4e38, ±inf) become nodata first, on
    // a copy, so the void policy measures them like declared ones.
    let implausible = count_implausible(dem.elevation.data());
    let masked;
    let src_elev = if implausible > 0 {
        let mut g = dem.elevation.clone();
        mask_implausible(g.data_mut());
        if g.data().iter().all(|v| v.is_nan()) {
            return Err(TerrainError::NoPlausibleElevation(implausible));
        }
        masked = g;
        &masked
    } else {
        &dem.elevation
    };
    // The objective's reference range: that of the (plausible) source samples the whole
    // workspace is built from, the same for the whole workspace and for every window of it.
    let reference = match part.and_then(|p| p.reference) {
        Some(r) => r,
        None => {
            let wn = local(whole_need).ok_or_else(short)?;
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for r in wn.r0..wn.r1 {
                for &v in &src_elev.row(r)[wn.c0..wn.c1] {
                    if v.is_finite() {
                        lo = lo.min(v);
                        hi = hi.max(v);
                    }
                }
            }
            (f64::from(lo), f64::from(hi))
        }
    };
    let (work_l, forced) = grow_window_for_voids(src_elev, need_l, max_fill);
    // A void reaching a cut edge of the part may continue beyond it: read more.
    if part.is_some()
        && max_fill > 0
        && ((work_l.c0 == 0 && ox > 0)
            || (work_l.r0 == 0 && oy > 0)
            || (work_l.c1 == lw && ox + lw < sw)
            || (work_l.r1 == lh && oy + lh < sh))
    {
        return Err(short());
    }
    let work = Window {
        c0: work_l.c0 + ox,
        r0: work_l.r0 + oy,
        c1: work_l.c1 + ox,
        r1: work_l.r1 + oy,
    };
    let mut grid = copy_window(src_elev, work_l);
    let forced_local: Vec<usize> = forced
        .iter()
        .map(|&i| {
            let (c, r) = (i % lw, i / lw);
            (r - work_l.r0) * work.width() + (c - work_l.c0)
        })
        .collect();
    let stats = fill_small_voids(&mut grid, max_fill, &forced_local);
    progress.finish();
    if progress.is_cancelled() {
        return Err(TerrainError::Cancelled);
    }

    // 4./5. Output grid.
    let mut envelope = super::EnvelopeReport::default();
    let mut source_spacing = cell;
    let (out, origin_e, origin_n, cell, outside) = if keep_grid {
        let sub = Window {
            c0: need.c0 - work.c0,
            r0: need.r0 - work.r0,
            c1: need.c1 - work.c0,
            r1: need.r1 - work.r0,
        };
        let g = copy_window(&grid, sub);
        let (x0, y0) = t.apply(need.c0 as f64, need.r1 as f64);
        (g, x0, y0, t.pixel_size().0, 0)
    } else {
        let geom = geom.expect("output grid of a resampled workspace");
        let (x0, y0) = (geom.x0, geom.y_top - geom.height as f64 * geom.cell);
        progress.start("resample", geom.height as u64);
        let (mut g, outside) = resample(&grid, work, (sw, sh), &t, mapping, &geom, &*progress)
            .ok_or(TerrainError::Cancelled)?;
        // Conservative envelope: never below the source's bilinear surface.
        let (nx, _, nodes) = lattice(&t, mapping, &geom);
        let pos = |c: usize, r: usize| {
            let b = LATTICE_STEP;
            let (i, j) = (c / b, r / b);
            let (tx, ty) = ((c % b) as f64 / b as f64, (r % b) as f64 / b as f64);
            let k = j * nx + i;
            let (p00, p10, p01, p11) = (nodes[k], nodes[k + 1], nodes[k + nx], nodes[k + nx + 1]);
            let sx = (1.0 - ty) * ((1.0 - tx) * p00.0 + tx * p10.0)
                + ty * ((1.0 - tx) * p01.0 + tx * p11.0);
            let sy = (1.0 - ty) * ((1.0 - tx) * p00.1 + tx * p10.1)
                + ty * ((1.0 - tx) * p01.1 + tx * p11.1);
            (sx - 0.5 - work.c0 as f64, sy - 0.5 - work.r0 as f64)
        };
        envelope = super::envelope::raise_to_source(&mut g, &grid, &pos, &*progress)
            .ok_or(TerrainError::Cancelled)?;
        let (w_out, h_out) = (geom.width, geom.height);
        let (cw, ch) = (w_out / 2, h_out / 2);
        let (a, b) = (pos(cw, ch), pos((cw + 1).min(w_out - 1), ch));
        let px = (b.0 - a.0).hypot(b.1 - a.1);
        if px > 0.0 && px.is_finite() {
            source_spacing = cell / px;
        }
        progress.advance(geom.height as u64);
        progress.finish();
        (g, x0, y0, cell, outside)
    };
    let mut terrain = Terrain::from_grid(out, cell, origin_e, origin_n, dst_crs.clone(), name)?;
    terrain.envelope = envelope;
    if dem.format == crate::dem::DemFormat::Hgt {
        terrain.vertical_datum = Some("EGM96 geoid (SRTM .hgt)".into());
    }
    terrain.set_source(crate::terrain::SourceDem::new(
        copy_window(&dem.elevation, work_l),
        (work.c0, work.r0),
        (sw, sh),
        t,
        &src_crs,
        &dst_crs,
        (origin_e, origin_n),
        source_spacing,
    ));
    if envelope.raised_nodes > 0 {
        progress.note(&format!(
            "resampling: {} workspace nodes raised by up to {:.1} m so the workspace is never \
             below the source DEM",
            envelope.raised_nodes, envelope.max_raise_m
        ));
    }
    let no_fly = terrain
        .elevation()
        .data()
        .iter()
        .filter(|v| v.is_nan())
        .count();
    let (lo, hi) = terrain.elevation_range();
    terrain.set_reference_range(Some((reference.0.min(lo), reference.1.max(hi))))?;
    terrain.nodata = NodataReport {
        source_nodata_cells: stats.nodata_cells,
        void_regions: stats.regions,
        filled_cells: stats.filled_cells,
        no_fly_cells: no_fly,
        outside_cells: outside,
        implausible_cells: implausible,
    };
    if implausible > 0 {
        progress.note(&format!(
            "nodata: {implausible} source cells hold implausible elevations (outside \
             -500..9000 m or non-finite) and are taken as nodata"
        ));
    }
    if stats.nodata_cells > 0 {
        progress.note(&format!(
            "nodata: {} source cells in {} voids, {} filled, {} workspace cells no-fly",
            stats.nodata_cells, stats.regions, stats.filled_cells, no_fly
        ));
    }
    Ok(Some(terrain))
}

/// Grows `need` until no small void is cut by its edge; returns the window and the source
/// indices of cut voids that are too large to fill (they must stay no-fly).
fn grow_window_for_voids(src: &Grid<f32>, need: Window, max_fill: usize) -> (Window, Vec<usize>) {
    let (sw, sh) = (src.width(), src.height());
    let mut win = need;
    let mut forced = Vec::new();
    if max_fill == 0 {
        return (win, forced);
    }
    for round in 0..=8 {
        forced.clear();
        let mut grown = win;
        let mut border = Vec::new();
        if win.c0 > 0 {
            border.extend((win.r0..win.r1).map(|r| (win.c0, r)));
        }
        if win.c1 < sw {
            border.extend((win.r0..win.r1).map(|r| (win.c1 - 1, r)));
        }
        if win.r0 > 0 {
            border.extend((win.c0..win.c1).map(|c| (c, win.r0)));
        }
        if win.r1 < sh {
            border.extend((win.c0..win.c1).map(|c| (c, win.r1 - 1)));
        }
        for (c, r) in border {
            let i = r * sw + c;
            if !src.data()[i].is_nan() {
                continue;
            }
            match small_region_bbox(src, i, max_fill) {
                None => forced.push(i),
                Some((bc0, br0, bc1, br1)) => {
                    // The void plus its ring of boundary cells must be inside the window, or
                    // the fill would see a different boundary than in the full raster.
                    let (nc0, nr0) = (bc0.saturating_sub(1), br0.saturating_sub(1));
                    let (nc1, nr1) = ((bc1 + 2).min(sw), (br1 + 2).min(sh));
                    let inside = nc0 >= win.c0 && nr0 >= win.r0 && nc1 <= win.c1 && nr1 <= win.r1;
                    if !inside {
                        if round == 8 {
                            // Budget spent: treat as cut, hence no-fly (conservative).
                            forced.push(i);
                        } else {
                            grown.c0 = grown.c0.min(nc0);
                            grown.r0 = grown.r0.min(nr0);
                            grown.c1 = grown.c1.max(nc1);
                            grown.r1 = grown.r1.max(nr1);
                        }
                    }
                }
            }
        }
        if grown == win {
            break;
        }
        win = grown;
    }
    (win, forced)
}

fn copy_window(src: &Grid<f32>, w: Window) -> Grid<f32> {
    let mut data = Vec::with_capacity(w.width() * w.height());
    for r in w.r0..w.r1 {
        data.extend_from_slice(&src.row(r)[w.c0..w.c1]);
    }
    Grid::from_vec(w.width(), w.height(), data).expect("window size")
}

/// The output lattice: cell `(c, r)` has its centre at `(x0 + (c+0.5)·cell, y_top − (r+0.5)·cell)`.
struct OutGrid {
    x0: f64,
    y_top: f64,
    cell: f64,
    width: usize,
    height: usize,
}

/// Source positions (native pixel-space, corner convention) of every [`LATTICE_STEP`]-th output
/// cell centre, as a `(nx, ny)` lattice row-major.
fn lattice(t: &GeoTransform, mapping: Mapping<'_>, g: &OutGrid) -> (usize, usize, Vec<(f64, f64)>) {
    let b = LATTICE_STEP;
    let nx = (g.width - 1) / b + 2;
    let ny = (g.height - 1) / b + 2;
    let mut nodes = vec![(f64::NAN, f64::NAN); nx * ny];
    nodes.par_chunks_mut(nx).enumerate().for_each(|(j, row)| {
        let n = g.y_top - ((j * b) as f64 + 0.5) * g.cell;
        for (i, p) in row.iter_mut().enumerate() {
            let e = g.x0 + ((i * b) as f64 + 0.5) * g.cell;
            let (sx, sy) = mapping.source_of(e, n);
            *p = t.invert(sx, sy).unwrap_or((f64::NAN, f64::NAN));
        }
    });
    (nx, ny, nodes)
}

/// Bilinear resampling of the native window `src` (at `win` in a raster of `full` size) onto the
/// output grid. Returns the grid and the number of cells outside the source footprint.
fn resample(
    src: &Grid<f32>,
    win: Window,
    full: (usize, usize),
    t: &GeoTransform,
    mapping: Mapping<'_>,
    g: &OutGrid,
    progress: &dyn Progress,
) -> Option<(Grid<f32>, usize)> {
    let (nx, _ny, nodes) = lattice(t, mapping, g);
    let b = LATTICE_STEP;
    let inv_b = 1.0 / b as f64;
    let ww = src.width();
    let data = src.data();
    // Outside test on the full raster, in its centre-lattice coordinates.
    let (lo_c, hi_c) = (-0.5, full.0 as f64 - 0.5);
    let (lo_r, hi_r) = (-0.5, full.1 as f64 - 0.5);
    let mut out = vec![f32::NAN; g.width * g.height];
    let mut outside = 0usize;
    // Blocks of rows, so that cancellation is checked now and then (rows are independent).
    for (blk, rows) in out.chunks_mut(RESAMPLE_BLOCK_ROWS * g.width).enumerate() {
        if progress.is_cancelled() {
            return None;
        }
        outside += rows
            .par_chunks_mut(g.width)
            .enumerate()
            .map(|(k, row)| {
                let r = blk * RESAMPLE_BLOCK_ROWS + k;
                let j = r / b;
                let ty = (r % b) as f64 * inv_b;
                // Lattice nodes interpolated to this row once; cells then interpolate along it.
                let line: Vec<(f64, f64)> = (0..nx)
                    .map(|i| {
                        let (a, q) = (nodes[j * nx + i], nodes[(j + 1) * nx + i]);
                        (a.0 + ty * (q.0 - a.0), a.1 + ty * (q.1 - a.1))
                    })
                    .collect();
                let mut outside = 0usize;
                for (c, px) in row.iter_mut().enumerate() {
                    let i = c / b;
                    let tx = (c % b) as f64 * inv_b;
                    let (a, q) = (line[i], line[i + 1]);
                    let sx = a.0 + tx * (q.0 - a.0);
                    let sy = a.1 + tx * (q.1 - a.1);
                    // Centre lattice of the full raster: the weights do not depend on the window
                    // read, so a window of a workspace gets the very values of the whole one.
                    let fc = sx - 0.5;
                    let fr = sy - 0.5;
                    if !(fc >= lo_c && fc <= hi_c && fr >= lo_r && fr <= hi_r) {
                        outside += 1;
                        continue;
                    }
                    let fc = fc.clamp(0.0, (full.0 - 1) as f64);
                    let fr = fr.clamp(0.0, (full.1 - 1) as f64);
                    let c0 = (fc as usize).min(full.0 - 2);
                    let r0 = (fr as usize).min(full.1 - 2);
                    let ax = fc - c0 as f64;
                    let ay = fr - r0 as f64;
                    if c0 < win.c0 || r0 < win.r0 || c0 + 2 > win.c1 || r0 + 2 > win.r1 {
                        // Inside the DEM but outside the window read: cannot happen with the
                        // margin; stay safe.
                        outside += 1;
                        continue;
                    }
                    let q = (r0 - win.r0) * ww + (c0 - win.c0);
                    let (a, bb, cc, d) = (data[q], data[q + 1], data[q + ww], data[q + ww + 1]);
                    let v = (1.0 - ay) * ((1.0 - ax) * f64::from(a) + ax * f64::from(bb))
                        + ay * ((1.0 - ax) * f64::from(cc) + ax * f64::from(d));
                    *px = v as f32;
                }
                outside
            })
            .sum::<usize>();
    }
    Some((
        Grid::from_vec(g.width, g.height, out).expect("size"),
        outside,
    ))
}

/// Rows per cancellation check of [`resample`].
const RESAMPLE_BLOCK_ROWS: usize = 64;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::DemFormat;
    use crate::grid::PixelIs;
    use crate::progress::NoProgress;

    fn geo_dem(lon0: f64, lat0: f64, n: usize, step: f64, f: impl Fn(f64, f64) -> f32) -> Dem {
        let t = GeoTransform::north_up(lon0, lat0 + n as f64 * step, step, step);
        let g = Grid::from_fn(n, n, |c, r| {
            let (lon, lat) = t.apply(c as f64 + 0.5, r as f64 + 0.5);
            f(lon, lat)
        });
        Dem {
            elevation: g,
            transform: t,
            crs: Some(Crs::wgs84()),
            nodata: None,
            pixel_is: PixelIs::Area,
            format: DemFormat::Memory,
            sample_type: "float32".into(),
            path: "mem.tif".into(),
        }
    }

    #[test]
    fn lattice_error_is_tiny() {
        // 100 m cells, 3 degrees off the central meridian, 70 N: compare the interpolated
        // source position with the exact inverse at every cell of a few blocks.
        for &(lon, lat) in &[(75.0, 70.0), (75.0, 35.0), (-66.0, -33.0), (3.0, 0.5)] {
            let utm = Utm::for_lonlat(lon - 2.9, lat);
            let (e, n) = utm.forward(lon, lat);
            let t = GeoTransform::north_up(lon - 1.0, lat + 1.0, 1.0 / 1200.0, 1.0 / 1200.0);
            let lon_ref = lon;
            let mapping = Mapping::InverseUtm { utm, lon_ref };
            let g = OutGrid {
                x0: e - 2000.0,
                y_top: n + 2000.0,
                cell: 100.0,
                width: 33,
                height: 33,
            };
            let (nx, _, nodes) = lattice(&t, mapping, &g);
            let (m, nr) = radii_of_curvature(lat);
            let mut worst = 0.0f64;
            for r in 0..g.height {
                for c in 0..g.width {
                    let (i, j) = (c / 8, r / 8);
                    let (tx, ty) = ((c % 8) as f64 / 8.0, (r % 8) as f64 / 8.0);
                    let k = j * nx + i;
                    let p = |s: usize, sel: fn(&(f64, f64)) -> f64| sel(&nodes[s]);
                    let interp = |sel: fn(&(f64, f64)) -> f64| {
                        (1.0 - ty) * ((1.0 - tx) * p(k, sel) + tx * p(k + 1, sel))
                            + ty * ((1.0 - tx) * p(k + nx, sel) + tx * p(k + nx + 1, sel))
                    };
                    let (sx, sy) = (interp(|q| q.0), interp(|q| q.1));
                    let ee = g.x0 + (c as f64 + 0.5) * g.cell;
                    let nn = g.y_top - (r as f64 + 0.5) * g.cell;
                    let (lo, la) = mapping.source_of(ee, nn);
                    let (ex, ey) = t.invert(lo, la).unwrap();
                    // Pixel error to metres on the ground.
                    let dx = (sx - ex) / 1200.0 * nr * lat.to_radians().cos() * 1f64.to_radians();
                    let dy = (sy - ey) / 1200.0 * m * 1f64.to_radians();
                    worst = worst.max(dx.hypot(dy));
                }
            }
            let bound =
                1.25 * (8.0 * g.cell).powi(2) * (lat.to_radians().tan().abs() + 0.05) / (8.0 * m);
            eprintln!("lattice error {worst} m at {lon},{lat}, bound {bound}");
            assert!(
                worst < bound,
                "lattice error {worst} m at {lon},{lat}, bound {bound}"
            );
        }
    }

    #[test]
    fn geographic_dem_is_resampled_into_utm() {
        // A plane in lon/lat: elevation = 1000 + 100 * (lat - lat0); must stay a plane.
        let dem = geo_dem(-70.0, -33.0, 241, 1.0 / 1200.0, |_, lat| {
            (1000.0 + 1000.0 * (lat + 33.0)) as f32
        });
        let t = Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress).unwrap();
        assert_eq!(t.crs().epsg(), Some(32719));
        assert_eq!(t.cell_size(), 85.0);
        // Check a point: elevation at a known lat/lon.
        let (x, y) = t.from_latlon(-32.9, -69.9).unwrap();
        let z = t.elevation_at(x, y).unwrap();
        assert!((z - 1100.0).abs() < 0.05, "{z}");
        // Wedges outside the footprint are counted.
        assert!(t.nodata.outside_cells > 0);
        assert_eq!(t.nodata.no_fly_cells, t.nodata.outside_cells);
        // Crop by centre and radius.
        let p = TerrainParams {
            crop: Some(Crop::Center {
                lat: -32.95,
                lon: -69.95,
                radius_m: 2000.0,
            }),
            cell_size_m: Some(50.0),
            ..TerrainParams::default()
        };
        let c = Terrain::from_dem(&dem, &p, &mut NoProgress).unwrap();
        assert!(c.width() >= 80 && c.width() <= 82, "{}", c.width());
        assert_eq!(c.nodata.outside_cells, 0);
        let (x, y) = c.from_latlon(-32.95, -69.95).unwrap();
        assert!((x - 2000.0).abs() < 60.0 && (y - 2000.0).abs() < 60.0);
        let z = c.elevation_at(x, y).unwrap();
        assert!((z - 1050.0).abs() < 0.05, "{z}");
        // A crop that misses the DEM.
        let miss = TerrainParams {
            crop: Some(Crop::BBox {
                south: 10.0,
                west: 10.0,
                north: 11.0,
                east: 11.0,
            }),
            ..TerrainParams::default()
        };
        assert!(matches!(
            Terrain::from_dem(&dem, &miss, &mut NoProgress),
            Err(TerrainError::EmptyCrop(_))
        ));
    }

    #[test]
    fn cut_voids_are_judged_by_their_full_size() {
        // A large void straddling a crop edge stays no-fly even if the in-window part is small;
        // a small void straddling it is filled.
        let mut dem = geo_dem(10.0, 46.0, 600, 1.0 / 1200.0, |lon, lat| {
            (500.0 + 300.0 * (lon - 10.0) + 200.0 * (lat - 46.0)) as f32
        });
        let g = &mut dem.elevation;
        for r in 100..400 {
            for c in 300..302 {
                *g.at_mut(c, r) = f32::NAN; // 600 cells, a long thin void
            }
        }
        let bbox = Crop::BBox {
            south: 46.0 + 250.0 / 1200.0,
            west: 10.0 + 200.0 / 1200.0,
            north: 46.0 + 500.0 / 1200.0,
            east: 10.0 + 400.0 / 1200.0,
        };
        let p = TerrainParams {
            crop: Some(bbox),
            ..TerrainParams::default()
        };
        let t = Terrain::from_dem(&dem, &p, &mut NoProgress).unwrap();
        assert!(t.nodata.no_fly_cells > 0);
        assert_eq!(t.nodata.filled_cells, 0);
        // Shrink the void to 40 cells: filled, no no-fly at all.
        let g = &mut dem.elevation;
        for r in 100..400 {
            for c in 300..302 {
                *g.at_mut(c, r) = if (260..280).contains(&r) {
                    f32::NAN
                } else {
                    1.0
                };
            }
        }
        let mut dem2 = dem.clone();
        let plane = geo_dem(10.0, 46.0, 600, 1.0 / 1200.0, |lon, lat| {
            (500.0 + 300.0 * (lon - 10.0) + 200.0 * (lat - 46.0)) as f32
        });
        for (a, b) in dem2
            .elevation
            .data_mut()
            .iter_mut()
            .zip(plane.elevation.data())
        {
            if !a.is_nan() {
                *a = *b;
            }
        }
        let t2 = Terrain::from_dem(&dem2, &p, &mut NoProgress).unwrap();
        assert_eq!(t2.nodata.filled_cells, 40);
        assert_eq!(t2.nodata.no_fly_cells, t2.nodata.outside_cells);
    }

    #[test]
    fn projected_dem_keeps_its_grid_and_crops_to_whole_cells() {
        let crs = Crs::utm(11, true).unwrap();
        let t = GeoTransform::north_up(376_313.655, 3_807_917.828, 30.0, 30.0);
        let g = Grid::from_fn(200, 100, |c, r| (c + 40 * r) as f32);
        let dem = Dem {
            elevation: g,
            transform: t,
            crs: Some(crs.clone()),
            nodata: None,
            pixel_is: PixelIs::Area,
            format: DemFormat::Memory,
            sample_type: "int16".into(),
            path: "sg.tif".into(),
        };
        let full = Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress).unwrap();
        assert_eq!(
            (full.width(), full.height(), full.cell_size()),
            (200, 100, 30.0)
        );
        assert_eq!(full.elevation(), &dem.elevation);
        assert_eq!(full.geotransform(), t);
        let (clat, clon) = full.to_latlon(3000.0, 1500.0).unwrap();
        let p = TerrainParams {
            crop: Some(Crop::Center {
                lat: clat,
                lon: clon,
                radius_m: 600.0,
            }),
            ..TerrainParams::default()
        };
        let c = Terrain::from_dem(&dem, &p, &mut NoProgress).unwrap();
        assert_eq!((c.width(), c.height()), (40, 40));
        // Same values as the native cells.
        let (x, y) = c.cell_center(0, 0);
        let (e, n) = (c.origin().0 + x, c.origin().1 + y);
        let (pc, pr) = t.invert(e, n).unwrap();
        let v = *dem.elevation.at(pc as usize, pr as usize);
        assert_eq!(*c.elevation().at(0, 0), v);
        // Resampling to another cell size stays in the CRS.
        let p2 = TerrainParams {
            cell_size_m: Some(45.0),
            ..TerrainParams::default()
        };
        let r = Terrain::from_dem(&dem, &p2, &mut NoProgress).unwrap();
        assert_eq!(r.crs(), &crs);
        assert_eq!(r.cell_size(), 45.0);
        let (x, y) = (1234.0, 987.0);
        let (e, n) = (r.origin().0 + x, r.origin().1 + y);
        let (fx, fy) = (e - full.origin().0, n - full.origin().1);
        let a = r.elevation_at(x, y).unwrap();
        let b = full.elevation_at(fx, fy).unwrap();
        assert!((a - b).abs() < 1e-2, "{a} {b}");
    }

    #[test]
    fn bad_parameters_are_errors() {
        let dem = geo_dem(0.0, 0.0, 50, 1.0 / 1200.0, |_, _| 1.0);
        for p in [
            TerrainParams {
                cell_size_m: Some(0.0),
                ..TerrainParams::default()
            },
            TerrainParams {
                cell_size_m: Some(1e-4),
                ..TerrainParams::default()
            },
            TerrainParams {
                crop: Some(Crop::Center {
                    lat: 0.0,
                    lon: 0.0,
                    radius_m: -1.0,
                }),
                ..TerrainParams::default()
            },
            TerrainParams {
                crop: Some(Crop::BBox {
                    south: 1.0,
                    west: 0.0,
                    north: 0.5,
                    east: 1.0,
                }),
                ..TerrainParams::default()
            },
        ] {
            assert!(
                Terrain::from_dem(&dem, &p, &mut NoProgress).is_err(),
                "{p:?}"
            );
        }
        let mut all_nan = dem.clone();
        all_nan.elevation.data_mut().fill(f32::NAN);
        assert!(matches!(
            Terrain::from_dem(&all_nan, &TerrainParams::default(), &mut NoProgress),
            Err(TerrainError::AllNodata)
        ));
    }
}
