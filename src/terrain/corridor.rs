//! Corridor workspaces: for one start–goal pair, only the part of the source that can hold a
//! good route is built (resampled, nodata-filled, valley-detected, searched), not the whole of
//! it. See `docs/REGIONS.md` for the design and the measurements.
//!
//! # Shape
//! The corridor is a window of whole cells of the workspace grid the whole source would give
//! ([`Terrain::frame_of`]): the bounding box of start and goal, widened on every side by the
//! margin `max(margin_frac · d, min_margin_m)` (`d` the start–goal distance) plus the halo
//! (below), clipped to the frame. Its NW corner is snapped down to a multiple of
//! [`Corridor::align`] cells (the resampling lattice of [`super::build::LATTICE_STEP`] and the
//! altitude guide's blocks), so every cell, lattice node and guide block of the corridor is
//! the whole workspace's.
//!
//! # Halo and equality with a whole-area run
//! Valley detection looks at a neighbourhood: the curvature detector smooths over `3σ` and
//! differentiates over one more cell, the obstruction detector probes `radius_m`; the valley
//! cost saturates at `valley_scale_m` from the nearest valley cell. A cell farther than the
//! halo `= detector reach + valley_scale_m + 3 cells` from every cut edge of the corridor (an
//! edge that is not the source's own) therefore has the whole-area valley mask and valley cost
//! (the mask is bit-identical: same inputs, same sums in the same order). The corridor carries
//! the elevation range of the whole area ([`Terrain::reference_range`]), so the objective is
//! the whole area's too. A route that stays inside the trusted inner window
//! ([`Corridor::inner`]) and is found without touching the corridor's edge is, on the scenario
//! pairs, the whole-area route (`tests/it/regions.rs`).
//!
//! # Growth
//! When the search finds no route, or the route enters the halo band of a cut edge, the caller
//! grows the corridor ([`Corridor::grown`]: margin doubled) and plans again, until the corridor
//! is the whole frame. The flow detector is global (flow accumulation), so no finite halo
//! makes its valley map exact: [`halo_m`] returns `None` and callers use the whole area.

use serde::Serialize;

use super::build::{CellWindow, Frame, LATTICE_STEP, TerrainParams};
use super::{Terrain, TerrainError};
use crate::dem::Dem;
use crate::plan::{CostWeights, PlanError, Route};
use crate::progress::Progress;
use crate::valley::{self, Method, ValleyError, ValleyMap, ValleyParams};

/// Why a corridor could not be built or planned in.
#[derive(Debug, thiserror::Error)]
pub enum CorridorError {
    /// Bad corridor geometry (an end outside the source, bad margins).
    #[error("corridor: {0}")]
    Invalid(String),
    /// Building the corridor's terrain failed.
    #[error(transparent)]
    Terrain(#[from] TerrainError),
    /// Valley detection failed.
    #[error(transparent)]
    Valley(#[from] ValleyError),
    /// Reading the source failed (the message names the file).
    #[error(transparent)]
    Source(#[from] crate::dem::DemError),
}

/// What a corridor is cut from: a DEM in memory, or a [`crate::source::Source`] that reads only
/// the part a window needs.
pub trait WindowSource {
    /// The workspace grid of the whole source ([`Terrain::frame_of`]).
    fn frame(&self, params: &TerrainParams) -> Result<Frame, TerrainError>;
    /// The cells `window` of that grid ([`Terrain::from_dem_window`]).
    fn window(
        &self,
        params: &TerrainParams,
        window: CellWindow,
        progress: &mut dyn Progress,
    ) -> Result<Terrain, CorridorError>;

    /// The folder where values derived from this source's workspace may be cached (e.g.
    /// masking fields, [`crate::visibility::cache`]) and the text identifying the source's
    /// content for their keys; `None` (the default): no such cache.
    fn derived_cache(&self) -> Option<(std::path::PathBuf, String)> {
        None
    }

    /// The window's terrain and valley map (a source with a workspace cache may serve them
    /// from it).
    fn window_and_valleys(
        &self,
        params: &TerrainParams,
        window: CellWindow,
        valley: &ValleyParams,
        progress: &mut dyn Progress,
    ) -> Result<(Terrain, ValleyMap), CorridorError> {
        let terrain = self.window(params, window, progress)?;
        let valleys = valley::detect(&terrain, valley, progress)?;
        Ok((terrain, valleys))
    }
}

impl WindowSource for Dem {
    fn frame(&self, params: &TerrainParams) -> Result<Frame, TerrainError> {
        Terrain::frame_of(self, params)
    }

    fn window(
        &self,
        params: &TerrainParams,
        window: CellWindow,
        progress: &mut dyn Progress,
    ) -> Result<Terrain, CorridorError> {
        Ok(Terrain::from_dem_window(self, params, window, progress)?)
    }
}

/// The terrain and valley map of a corridor.
pub fn build(
    dem: &Dem,
    params: &TerrainParams,
    corridor: &Corridor,
    valley: &ValleyParams,
    progress: &mut dyn Progress,
) -> Result<(Terrain, ValleyMap), CorridorError> {
    let terrain = Terrain::from_dem_window(dem, params, corridor.window, progress)?;
    let valleys = valley::detect(&terrain, valley, progress)?;
    Ok((terrain, valleys))
}

/// The planner [`plan`] calls on each corridor: terrain and valley map in, the planner's answer
/// out.
pub type PlanFn<'a> =
    dyn FnMut(&Terrain, &ValleyMap, &mut dyn Progress) -> Result<Route, PlanError> + 'a;

/// A route planned in a corridor, with the workspace it was planned in.
#[derive(Debug)]
pub struct CorridorPlan {
    /// The corridor finally used.
    pub corridor: Corridor,
    /// Its terrain.
    pub terrain: Terrain,
    /// Its valley map.
    pub valleys: ValleyMap,
    /// The planner's answer on it.
    pub result: Result<Route, PlanError>,
    /// How many times the corridor grew.
    pub grown: usize,
}

/// Plans in a corridor of `dem` around `start` and `goal` (WGS 84 `(lat, lon)` degrees),
/// growing it ([`Corridor::grown`]) while the planner finds no route (an outcome, not bad
/// input) or the route leaves the trusted inner window, until it is the whole frame. `plan`
/// gets the corridor's terrain and valley map; `block` is the altitude guide's block in cells
/// (for the alignment). Each growth is reported through `progress.note`.
#[allow(clippy::too_many_arguments)]
pub fn plan(
    dem: &dyn WindowSource,
    params: &TerrainParams,
    start: (f64, f64),
    goal: (f64, f64),
    corridor: &CorridorParams,
    valley: &ValleyParams,
    weights: &CostWeights,
    block_m: f64,
    progress: &mut dyn Progress,
    plan: &mut PlanFn<'_>,
) -> Result<CorridorPlan, CorridorError> {
    let mut k = first(dem, params, start, goal, corridor, valley, weights, block_m)?;
    let mut grown = 0;
    loop {
        let (terrain, valleys) = dem.window_and_valleys(params, k.window, valley, progress)?;
        let result = plan(&terrain, &valleys, progress);
        let why = match &result {
            Err(e) if e.is_outcome() && !matches!(e, PlanError::Cancelled) => {
                Some(format!("no route in it ({e})"))
            }
            Ok(r) if !r.samples.iter().all(|p| k.is_inner(p.x, p.y)) => {
                Some("the route reaches its edge".to_string())
            }
            _ => None,
        };
        let next = k.grown();
        // The memory budget bounds the corridors built.
        let next = match (next, corridor.max_cells) {
            (Some(n), Some(max)) if n.window.cells() as u64 > max => {
                if let Some(why) = &why {
                    progress.note(&format!(
                        "corridor of {}x{} cells: {why}; not grown to {}x{} cells ({} cells), \
                         beyond the {max} cells the memory budget allows",
                        k.window.width(),
                        k.window.height(),
                        n.window.width(),
                        n.window.height(),
                        n.window.cells()
                    ));
                }
                None
            }
            (n, _) => n,
        };
        match (why, next) {
            (Some(why), Some(next)) => {
                progress.note(&format!(
                    "corridor of {}x{} cells ({:.1} km margin): {why}; growing it to {}x{} cells",
                    k.window.width(),
                    k.window.height(),
                    k.margin_m / 1e3,
                    next.window.width(),
                    next.window.height()
                ));
                k = next;
                grown += 1;
            }
            _ => {
                return Ok(CorridorPlan {
                    corridor: k,
                    terrain,
                    valleys,
                    result,
                    grown,
                });
            }
        }
    }
}

/// The first corridor [`plan`] builds for `start` and `goal` (WGS 84 `(lat, lon)` degrees):
/// for estimating its memory before anything is built ([`crate::budget::memory`]).
#[allow(clippy::too_many_arguments)]
pub fn first(
    dem: &dyn WindowSource,
    params: &TerrainParams,
    start: (f64, f64),
    goal: (f64, f64),
    corridor: &CorridorParams,
    valley: &ValleyParams,
    weights: &CostWeights,
    block_m: f64,
) -> Result<Corridor, CorridorError> {
    corridor.validate().map_err(CorridorError::Invalid)?;
    let frame = dem.frame(params)?;
    let halo = halo_m(valley, weights, frame.cell_size).ok_or_else(|| {
        CorridorError::Invalid(format!(
            "the {} valley detector is global; a corridor cannot reproduce its valley map",
            valley.method.name()
        ))
    })?;
    let to_crs = |(lat, lon): (f64, f64)| -> Result<(f64, f64), CorridorError> {
        let (x, y) = super::utm::Utm::from_crs(&frame.crs)
            .map(|u| Ok(u.forward(lon, lat)))
            .unwrap_or_else(|| frame.crs.from_lonlat(lon, lat))
            .map_err(|e| CorridorError::Invalid(e.to_string()))?;
        Ok((x, y))
    };
    let (s, g) = (to_crs(start)?, to_crs(goal)?);
    let d = (g.0 - s.0).hypot(g.1 - s.1);
    // The guide's block in cells, as it rounds it.
    let block = ((block_m / frame.cell_size).round() as usize).max(1);
    Corridor::new(
        &frame,
        s,
        g,
        corridor.margin_m(d),
        halo,
        Corridor::align_for(block),
    )
    .map_err(CorridorError::Invalid)
}

/// How large a corridor is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CorridorParams {
    /// Margin around the start–goal box as a fraction of the start–goal distance (≥ 0).
    pub margin_frac: f64,
    /// Smallest margin (m, ≥ 0).
    pub min_margin_m: f64,
    /// Largest corridor (cells) [`plan`] grows to (`None`: up to the whole frame); the CLI
    /// sets it from the memory budget ([`crate::budget::memory`]).
    pub max_cells: Option<u64>,
}

impl Default for CorridorParams {
    fn default() -> Self {
        Self {
            margin_frac: 0.25,
            min_margin_m: 2000.0,
            max_cells: None,
        }
    }
}

impl CorridorParams {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), String> {
        for (n, v) in [
            ("corridor margin fraction", self.margin_frac),
            ("corridor minimum margin", self.min_margin_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{n} must be finite and >= 0, got {v}"));
            }
        }
        Ok(())
    }

    /// The margin (m) for a start–goal distance `d` (m).
    pub fn margin_m(&self, d: f64) -> f64 {
        (self.margin_frac * d).max(self.min_margin_m)
    }
}

/// The band (m) along a cut corridor edge inside which the valley map may differ from the
/// whole area's (see the module docs); `None` for the global flow detector (and the combined
/// method, which includes it).
pub fn halo_m(valley: &ValleyParams, weights: &CostWeights, cell: f64) -> Option<f64> {
    let reach = match valley.method {
        Method::Curvature => {
            let sigma_cells = valley.curvature.sigma_m / cell;
            ((3.0 * sigma_cells).ceil().max(1.0) + 2.0) * cell
        }
        Method::Obstruction => valley.obstruction.radius_m + 2.0 * cell,
        Method::Flow | Method::Combined => return None,
    };
    Some(reach + weights.valley_scale_m + 3.0 * cell)
}

/// Greatest common divisor.
fn gcd(a: usize, b: usize) -> usize {
    if b == 0 { a } else { gcd(b, a % b) }
}

/// A corridor: a window of a workspace frame and its trusted inner window.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Corridor {
    /// The cells built (frame coordinates).
    pub window: CellWindow,
    /// The cells whose valley map equals the whole area's: `window` less the halo along every
    /// edge that is not the frame's.
    pub inner: CellWindow,
    /// Frame size `(width, height)` in cells.
    pub frame_size: (usize, usize),
    /// Start and goal in frame cells (fractional, column and row of the cell-centre lattice
    /// plus 0.5: the outer-corner frame).
    ends: [(f64, f64); 2],
    /// The margin used (m).
    pub margin_m: f64,
    /// The halo (m).
    pub halo_m: f64,
    /// Cell size (m).
    pub cell_size: f64,
    /// The NW corner snaps to multiples of this many cells.
    pub align: usize,
}

impl Corridor {
    /// The alignment (cells) that keeps the resampling lattice and guide blocks of `block`
    /// cells shared with the whole workspace: lcm(LATTICE_STEP, block).
    pub fn align_for(block: usize) -> usize {
        let b = block.max(1);
        LATTICE_STEP / gcd(LATTICE_STEP, b) * b
    }

    /// The corridor of `frame` around `start` and `goal` (CRS coordinates, metres) with the
    /// given margin and halo (m), its NW corner snapped to multiples of `align` cells. Errors
    /// when an end lies outside the frame.
    pub fn new(
        frame: &Frame,
        start: (f64, f64),
        goal: (f64, f64),
        margin_m: f64,
        halo_m: f64,
        align: usize,
    ) -> Result<Self, String> {
        let cell = frame.cell_size;
        let to_cell = |(e, n): (f64, f64)| {
            (
                (e - frame.origin_e) / cell,
                frame.height as f64 - (n - frame.origin_n) / cell,
            )
        };
        let ends = [to_cell(start), to_cell(goal)];
        for ((c, r), what) in ends.iter().zip(["start", "goal"]) {
            if !(c.is_finite()
                && r.is_finite()
                && *c >= 0.0
                && *r >= 0.0
                && *c <= frame.width as f64
                && *r <= frame.height as f64)
            {
                return Err(format!("the {what} lies outside the source's area"));
            }
        }
        if !(margin_m.is_finite() && margin_m >= 0.0 && halo_m.is_finite() && halo_m >= 0.0) {
            return Err(format!(
                "corridor margin {margin_m} m and halo {halo_m} m must be finite and >= 0"
            ));
        }
        Ok(Self::place(
            (frame.width, frame.height),
            ends,
            margin_m,
            halo_m,
            cell,
            align.max(1),
        ))
    }

    fn place(
        frame_size: (usize, usize),
        ends: [(f64, f64); 2],
        margin_m: f64,
        halo_m: f64,
        cell: f64,
        align: usize,
    ) -> Self {
        let (fw, fh) = frame_size;
        let pad = ((margin_m + halo_m) / cell).ceil();
        let lo_c = ends[0].0.min(ends[1].0) - pad;
        let hi_c = ends[0].0.max(ends[1].0) + pad;
        let lo_r = ends[0].1.min(ends[1].1) - pad;
        let hi_r = ends[0].1.max(ends[1].1) + pad;
        let clamp = |v: f64, n: usize| v.floor().clamp(0.0, n as f64) as usize;
        let c0 = clamp(lo_c, fw) / align * align;
        let r0 = clamp(lo_r, fh) / align * align;
        let c1 = (clamp(hi_c, fw) + 1).min(fw).max((c0 + 2).min(fw));
        let r1 = (clamp(hi_r, fh) + 1).min(fh).max((r0 + 2).min(fh));
        let window = CellWindow { c0, r0, c1, r1 };
        let h = (halo_m / cell).ceil() as usize;
        // Edges on the frame's own edges are not cut: nothing to trust less there.
        let inner = CellWindow {
            c0: if c0 == 0 { 0 } else { (c0 + h).min(c1) },
            r0: if r0 == 0 { 0 } else { (r0 + h).min(r1) },
            c1: if c1 == fw {
                c1
            } else {
                c1.saturating_sub(h).max(c0)
            },
            r1: if r1 == fh {
                r1
            } else {
                r1.saturating_sub(h).max(r0)
            },
        };
        Self {
            window,
            inner,
            frame_size,
            ends,
            margin_m,
            halo_m,
            cell_size: cell,
            align,
        }
    }

    /// True when the corridor is the whole frame.
    pub fn is_full(&self) -> bool {
        self.window
            == (CellWindow {
                c0: 0,
                r0: 0,
                c1: self.frame_size.0,
                r1: self.frame_size.1,
            })
    }

    /// The corridor with twice the margin (at least one cell more), or `None` when it already
    /// covers the whole frame.
    pub fn grown(&self) -> Option<Self> {
        if self.is_full() {
            return None;
        }
        let m = (2.0 * self.margin_m).max(self.margin_m + self.cell_size);
        Some(Self::place(
            self.frame_size,
            self.ends,
            m,
            self.halo_m,
            self.cell_size,
            self.align,
        ))
    }

    /// True when the workspace point `(x, y)` of the corridor's terrain (metres from its SW
    /// corner) lies in the trusted inner window.
    pub fn is_inner(&self, x: f64, y: f64) -> bool {
        let c = x / self.cell_size + self.window.c0 as f64;
        let r = self.window.r1 as f64 - y / self.cell_size;
        c >= self.inner.c0 as f64
            && c <= self.inner.c1 as f64
            && r >= self.inner.r0 as f64
            && r <= self.inner.r1 as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Crs;

    fn frame(w: usize, h: usize) -> Frame {
        Frame {
            width: w,
            height: h,
            cell_size: 90.0,
            origin_e: 300_000.0,
            origin_n: 9_000_000.0,
            crs: Crs::utm(19, false).unwrap(),
        }
    }

    #[test]
    fn corridor_boxes_the_ends_with_margin_and_halo_and_grows_to_the_frame() {
        let f = frame(1200, 1200);
        // Start at cell (300, 900), goal at (700, 500) (row 0 north).
        let at = |c: f64, r: f64| (300_000.0 + c * 90.0, 9_000_000.0 + (1200.0 - r) * 90.0);
        let k = Corridor::new(&f, at(300.5, 900.5), at(700.5, 500.5), 9000.0, 1800.0, 24).unwrap();
        let pad = 120; // (9000 + 1800) / 90
        assert_eq!(k.window.c0, (300 - pad) / 24 * 24);
        assert_eq!(k.window.r0, (500 - pad) / 24 * 24);
        assert_eq!(k.window.c1, 700 + pad + 1);
        assert_eq!(k.window.r1, 900 + pad + 1);
        assert_eq!(k.inner.c0, k.window.c0 + 20);
        assert!(!k.is_full());
        // Workspace coordinates of the corridor's own terrain.
        let ws = |c: f64, r: f64| {
            (
                (c - k.window.c0 as f64) * 90.0,
                (k.window.r1 as f64 - r) * 90.0,
            )
        };
        let (x, y) = ws(300.5, 900.5);
        assert!(k.is_inner(x, y));
        let (x, y) = ws(k.window.c0 as f64 + 1.0, 700.0);
        assert!(!k.is_inner(x, y));
        let mut g = k.clone();
        let mut steps = 0;
        while let Some(n) = g.grown() {
            assert!(n.window.cells() > g.window.cells());
            g = n;
            steps += 1;
        }
        assert!(g.is_full() && steps <= 4, "{steps}");
        // On the frame's own edges nothing is cut: the inner window reaches them.
        assert_eq!(g.inner, g.window);
        assert!(Corridor::new(&f, at(-5.0, 3.0), at(700.5, 500.5), 0.0, 0.0, 1).is_err());
    }

    #[test]
    fn alignment_is_a_common_multiple() {
        assert_eq!(Corridor::align_for(3), 24);
        assert_eq!(Corridor::align_for(8), 8);
        assert_eq!(Corridor::align_for(6), 24);
        assert_eq!(Corridor::align_for(1), 8);
    }

    #[test]
    fn halo_follows_the_detector() {
        let w = CostWeights::default();
        let mut v = ValleyParams {
            method: Method::Curvature,
            ..ValleyParams::default()
        };
        let h = halo_m(&v, &w, 30.0).unwrap();
        assert!((h - (27.0 * 30.0 + 500.0 + 90.0)).abs() < 1e-9, "{h}");
        v.method = Method::Flow;
        assert!(halo_m(&v, &w, 30.0).is_none());
        // Combined includes the global flow detector; the default (curvature) is local.
        v.method = Method::Combined;
        assert!(halo_m(&v, &w, 30.0).is_none());
        assert!(halo_m(&ValleyParams::default(), &w, 30.0).is_some());
    }
}
