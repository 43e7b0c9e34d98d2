//! The user's DEM as given, kept beside the workspace so that clearance can be checked against
//! it (issue 10, item 4).
//!
//! A [`SourceDem`] holds the native samples that the workspace was built from (the window read,
//! **before** any void filling, in metres) with their own georeference and CRS, and samples them
//! bilinearly **on their own grid**: a workspace point `(x, y)` goes to the workspace CRS
//! (`origin + (x, y)`), to WGS 84 lon/lat, to the source CRS, to native pixel coordinates, and is
//! interpolated between the four native samples around it. This code path shares nothing with
//! the workspace's resampling ([`super::build`]) or with [`Terrain::elevation_at`]: the
//! flyability checker ([`crate::metrics`]) uses it to measure the clearance a pilot gets over the
//! data they supplied, independently of how the planner saw the terrain.
//!
//! Nodata source samples are not invented: a point next to one has no source elevation (the
//! checker then relies on the workspace, where such points are no-fly or filled).

use crate::grid::{Crs, GeoTransform, Grid};

use super::Terrain;
use super::utm::Utm;

/// How workspace CRS coordinates reach source CRS coordinates.
#[derive(Debug, Clone)]
enum Frame {
    /// The source CRS is the workspace CRS.
    Same,
    /// Workspace UTM (closed-form series) to source lon/lat degrees, shifted near `lon_ref`.
    UtmToLonLat { utm: Utm, lon_ref: f64 },
    /// Any other pair, through WGS 84 with the projection engine.
    Other {
        workspace: Box<Crs>,
        source: Box<Crs>,
    },
}

/// The source DEM samples behind a workspace, sampled bilinearly on their own grid.
#[derive(Debug, Clone)]
pub struct SourceDem {
    /// Native samples (metres, `NaN` = nodata) of the window `[c0, c0 + w) x [r0, r0 + h)`.
    grid: Grid<f32>,
    c0: usize,
    r0: usize,
    /// Full raster size (columns, rows).
    full: (usize, usize),
    /// Georeference of the full raster (pixel corners).
    transform: GeoTransform,
    frame: Frame,
    /// CRS coordinates of the workspace's SW corner.
    origin: (f64, f64),
    /// Approximate native sample spacing on the ground (m).
    spacing_m: f64,
}

impl SourceDem {
    /// Wraps the native window `grid` (its NW cell is `(c0, r0)` of a `full`-sized raster with
    /// `transform` in `source_crs`) for the workspace whose SW corner is at `origin` in
    /// `workspace_crs`. `spacing_m` is the native sample spacing on the ground.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        grid: Grid<f32>,
        (c0, r0): (usize, usize),
        full: (usize, usize),
        transform: GeoTransform,
        source_crs: &Crs,
        workspace_crs: &Crs,
        origin: (f64, f64),
        spacing_m: f64,
    ) -> Self {
        let frame = if source_crs == workspace_crs {
            Frame::Same
        } else {
            match (source_crs.is_geographic(), Utm::from_crs(workspace_crs)) {
                (true, Some(utm)) => Frame::UtmToLonLat {
                    utm,
                    lon_ref: transform.apply(full.0 as f64 / 2.0, full.1 as f64 / 2.0).0,
                },
                _ => Frame::Other {
                    workspace: Box::new(workspace_crs.clone()),
                    source: Box::new(source_crs.clone()),
                },
            }
        };
        Self {
            grid,
            c0,
            r0,
            full,
            transform,
            frame,
            origin,
            spacing_m,
        }
    }

    /// The stored window, its NW cell, the full raster size, the transform, the workspace
    /// origin and the spacing (what [`SourceDem::new`] was given; for the workspace cache).
    #[allow(clippy::type_complexity)]
    pub(crate) fn parts(
        &self,
    ) -> (
        &Grid<f32>,
        (usize, usize),
        (usize, usize),
        GeoTransform,
        (f64, f64),
        f64,
    ) {
        (
            &self.grid,
            (self.c0, self.r0),
            self.full,
            self.transform,
            self.origin,
            self.spacing_m,
        )
    }

    /// Approximate native sample spacing on the ground (m).
    pub fn spacing_m(&self) -> f64 {
        self.spacing_m
    }

    /// Source CRS coordinates of workspace point `(x, y)`.
    fn source_xy(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let (e, n) = (self.origin.0 + x, self.origin.1 + y);
        match &self.frame {
            Frame::Same => Some((e, n)),
            Frame::UtmToLonLat { utm, lon_ref } => {
                let (lon, lat) = utm.inverse(e, n);
                Some((lon + 360.0 * ((lon_ref - lon) / 360.0).round(), lat))
            }
            Frame::Other { workspace, source } => {
                let (lon, lat) = workspace.to_lonlat(e, n).ok()?;
                source.from_lonlat(lon, lat).ok()
            }
        }
    }

    /// Bilinear source elevation (m) at workspace point `(x, y)`; `None` outside the source
    /// raster (beyond half a pixel past its outer samples), outside the window kept, or next to
    /// a nodata sample.
    pub fn elevation_at(&self, x: f64, y: f64) -> Option<f64> {
        let (sx, sy) = self.source_xy(x, y)?;
        let (px, py) = self.transform.invert(sx, sy)?;
        // Centre lattice of the full raster: sample (c, r) sits at (c, r).
        let (fc, fr) = (px - 0.5, py - 0.5);
        let (fw, fh) = (self.full.0 as f64, self.full.1 as f64);
        if !(fc >= -0.5 && fc <= fw - 0.5 && fr >= -0.5 && fr <= fh - 0.5) {
            return None;
        }
        let (w, h) = (self.grid.width(), self.grid.height());
        let lc = fc - self.c0 as f64;
        let lr = fr - self.r0 as f64;
        if !(lc >= -0.5 && lc <= w as f64 - 0.5 && lr >= -0.5 && lr <= h as f64 - 0.5) {
            return None;
        }
        let lc = lc.clamp(0.0, (w - 1) as f64);
        let lr = lr.clamp(0.0, (h - 1) as f64);
        let (c, r) = (
            (lc.floor() as usize).min(w - 2),
            (lr.floor() as usize).min(h - 2),
        );
        let (u, v) = (lc - c as f64, lr - r as f64);
        let at = |c: usize, r: usize| f64::from(*self.grid.at(c, r));
        let top = at(c, r) * (1.0 - u) + at(c + 1, r) * u;
        let bottom = at(c, r + 1) * (1.0 - u) + at(c + 1, r + 1) * u;
        let z = top * (1.0 - v) + bottom * v;
        z.is_finite().then_some(z)
    }

    /// The lowest and highest source sample (m) that the bilinear source surface can take over
    /// the workspace rectangle `[x0, x1] x [y0, y1]`: the samples of every source cell the
    /// rectangle's image can touch (the bounding box of its corners' images in pixel
    /// coordinates, one sample wider each way). `None` when one of them is nodata or outside
    /// the window kept (the source has no value somewhere there).
    pub fn range_over(&self, x0: f64, y0: f64, x1: f64, y1: f64) -> Option<(f64, f64)> {
        let (mut clo, mut rlo) = (f64::INFINITY, f64::INFINITY);
        let (mut chi, mut rhi) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for (x, y) in [(x0, y0), (x1, y0), (x0, y1), (x1, y1)] {
            let (sx, sy) = self.source_xy(x, y)?;
            let (px, py) = self.transform.invert(sx, sy)?;
            let (lc, lr) = (px - 0.5 - self.c0 as f64, py - 0.5 - self.r0 as f64);
            (clo, rlo, chi, rhi) = (clo.min(lc), rlo.min(lr), chi.max(lc), rhi.max(lr));
        }
        let (w, h) = (self.grid.width() as f64, self.grid.height() as f64);
        let (a, b) = (clo.floor() - 1.0, chi.ceil() + 1.0);
        let (c, d) = (rlo.floor() - 1.0, rhi.ceil() + 1.0);
        // Beyond the window the source has no value (the checker then takes AGL limits as
        // met); NaN coordinates fail here too.
        if !(a >= 0.0 && b <= w - 1.0 && c >= 0.0 && d <= h - 1.0 && a <= b && c <= d) {
            return None;
        }
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for r in c as usize..=d as usize {
            for col in a as usize..=b as usize {
                let v = f64::from(*self.grid.at(col, r));
                if !v.is_finite() {
                    return None;
                }
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        Some((lo, hi))
    }
}

impl Terrain {
    /// The source DEM behind this workspace, when it was built from one ([`Terrain::from_dem`]).
    /// A workspace made in memory (synthetic or analytic terrain) is its own source: `None`.
    pub fn source(&self) -> Option<&SourceDem> {
        self.source.as_deref()
    }

    /// Bilinear elevation of the data the workspace stands for: the source DEM on its own grid
    /// when there is one, else the workspace itself.
    pub fn source_elevation_at(&self, x: f64, y: f64) -> Option<f64> {
        match self.source() {
            Some(s) => s.elevation_at(x, y),
            None => self.elevation_at(x, y),
        }
    }
}
