//! The masking altitude field: per threat, for every workspace cell within range, the lowest
//! altitude MSL at which an aircraft over the cell centre is seen — computed in one radial
//! sweep.
//!
//! # Sweep
//! Rays leave the eye at angular steps small enough that adjacent rays are at most
//! `1 / rays_per_cell` cells apart everywhere they set cells (within the range and within the
//! field's box, the range square clipped to the workspace), each aimed at the point where it
//! leaves the box. A ray closer to the x axis
//! steps from one column of cell centres to the next (a y-major ray from row to row); at each
//! step the terrain on that column line is the linear interpolation of the two cells the ray
//! passes between (which is the bilinear terrain there), minus the curvature drop. The ray
//! carries the running maximum `S` of `(terrain − drop − eye) / s` over its steps so far. The
//! cell nearest the step point gets `eye + S · d + drop(d)` (`d` = distance to that cell's
//! centre) — the altitude at which the line of sight to it just clears everything the ray has
//! passed — kept as the minimum over every ray that reaches the cell. Every cell of the box is
//! reached: adjacent rays are at most `1 / rays_per_cell` cells apart anywhere inside the
//! range disc. Cells within two cells of the eye (and any cell no ray reached) are computed by
//! the oracle ([`super::los`]).
//!
//! Cost: `O(rays × steps)` ≈ `2π · rays_per_cell · 0.9 · (range in cells)²`, i.e. ~2.5 M steps
//! for a 30 km range over 85 m cells, plus the finely sampled near field of every ray. The inner
//! loop holds no allocation, and computes a cell's value (a square root) only on the steps that
//! may set it. Rays run in parallel (four contiguous runs of directions, each
//! into its own buffer, merged by `min`), so the result is bit-identical for any number of
//! threads.
//!
//! # Error against the oracle
//! The sweep's ray to a cell passes up to half a cell beside the cell centre (the oracle's ray
//! goes through it), and samples the terrain once per column rather than every quarter cell;
//! both are measured in `docs/MASKING.md` and in the tests (`tests/it/visibility.rs`). Values are
//! clamped up to the cell's terrain (nothing flies below ground).
//!
//! # Lookups
//! [`MaskingField::mask_at`] interpolates the four surrounding cell centres bilinearly where
//! they differ by at most [`LOOKUP_JUMP_M`]; across larger jumps (shadow edges, where bilinear
//! interpolation would call points hidden that lie on the seen side of the edge) it takes their
//! minimum. The lookup thus errs towards "seen" at shadow edges; see `docs/MASKING.md` for the
//! measured rate at which it calls an oracle-seen point hidden.

use rayon::prelude::*;
use serde::Serialize;

use super::{MAX_THREATS, Refraction, Site, VisibilityError, los};
use crate::grid::Grid;
use crate::progress::Progress;
use crate::terrain::{CellWindow, Terrain};

/// Corner spread (m) above which [`MaskingField::mask_at`] takes the minimum of the four
/// surrounding cells instead of interpolating.
pub const LOOKUP_JUMP_M: f64 = 25.0;

/// Most field cells (summed over all threats) one [`Masking`] may hold: 64 M (256 MB).
pub const MAX_FIELD_CELLS: usize = 64 << 20;

/// Stored value below any terrain, standing for "seen at any altitude".
const LOW_M: f32 = -20_000.0;

/// Parameters of the sweep.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SweepParams {
    /// Earth curvature and refraction.
    pub refraction: Refraction,
    /// Rays per cell of the box border (1–8; default 4: rays at most a quarter cell apart).
    pub rays_per_cell: usize,
}

impl Default for SweepParams {
    fn default() -> Self {
        Self {
            refraction: Refraction::default(),
            rays_per_cell: 4,
        }
    }
}

impl SweepParams {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), VisibilityError> {
        self.refraction.validate()?;
        if !(1..=8).contains(&self.rays_per_cell) {
            return Err(VisibilityError::InvalidParameter(format!(
                "rays_per_cell must be in 1..=8, got {}",
                self.rays_per_cell
            )));
        }
        Ok(())
    }
}

/// One threat's masking altitude field over the box of its range (clipped to the workspace).
#[derive(Debug, Clone)]
pub struct MaskingField {
    site: Site,
    refraction: Refraction,
    rays_per_cell: usize,
    col0: usize,
    row0: usize,
    w: usize,
    h: usize,
    /// Mask altitude MSL (m) per box cell, row-major; `+∞` beyond the range (+ 2 cells).
    data: Vec<f32>,
    cell: f64,
    grid_w: usize,
    grid_h: usize,
}

/// The box of a range square around `(oc, or)` clipped to a `gw x gh` grid (inclusive).
fn range_box(oc: f64, or: f64, reach_cells: f64, gw: usize, gh: usize) -> [usize; 4] {
    let clip = |v: f64, n: usize| v.clamp(0.0, (n - 1) as f64) as usize;
    [
        clip((oc - reach_cells).floor(), gw),
        clip((or - reach_cells).floor(), gh),
        clip((oc + reach_cells).ceil(), gw),
        clip((or + reach_cells).ceil(), gh),
    ]
}

/// Ray targets (fractional cell coordinates) around the eye `(oc, or)`: directions at angular
/// steps small enough that adjacent rays are at most `1 / n` cells apart everywhere they are
/// used — within the reach (`reach_cells`) and within the box `b` — each target where its ray
/// leaves the box. Restricting the spacing to the range disc (rather than the box border, whose
/// corners lie `√2` times farther out) saves a fifth of the rays and steps of an unclipped
/// range square.
fn ray_targets(oc: f64, or: f64, b: [usize; 4], reach_cells: f64, n: f64) -> Vec<(f64, f64)> {
    let (c0, r0, c1, r1) = (b[0] as f64, b[1] as f64, b[2] as f64, b[3] as f64);
    // Distance (cells) from the eye to the box border along direction `(cx, cy)`.
    let exit = |cx: f64, cy: f64| -> f64 {
        let tx = if cx > 1e-12 {
            (c1 - oc) / cx
        } else if cx < -1e-12 {
            (c0 - oc) / cx
        } else {
            f64::INFINITY
        };
        let ty = if cy > 1e-12 {
            (r1 - or) / cy
        } else if cy < -1e-12 {
            (r0 - or) / cy
        } else {
            f64::INFINITY
        };
        tx.min(ty).max(0.0)
    };
    // The radius (cells) out to which a ray in direction `th` sets cells (at least one cell).
    let used = |th: f64| exit(th.cos(), th.sin()).min(reach_cells).max(1.0);
    let tau = std::f64::consts::TAU;
    let mut out = Vec::with_capacity((tau * n * reach_cells.max(1.0)) as usize + 8);
    let mut th = 0.0f64;
    while th < tau {
        let (cx, cy) = (th.cos(), th.sin());
        let t = exit(cx, cy);
        if t > 0.0 {
            out.push((oc + t * cx, or + t * cy));
        }
        // Step by the smaller of the spacings needed here and one tentative step on (the used
        // radius varies little over one step; the max of both ends bounds it over the step).
        let r_here = used(th);
        let r = r_here.max(used(th + 1.0 / (n * r_here)));
        th += 1.0 / (n * r);
    }
    out
}

/// Within this many cells of the eye, rays also sample the terrain every quarter cell between
/// column lines, and every 1/32 cell within two cells (slope differences there are amplified
/// by `d / s` at the target).
pub const NEAR_FINE_CELLS: f64 = 24.0;

struct Sweep<'a> {
    /// The obstacle window's elevations (row-major, `zw x zh`), its first column and row in the
    /// frame.
    z: &'a [f32],
    zw: usize,
    zh: usize,
    zc0: usize,
    zr0: usize,
    /// Frame size (cells): every coordinate below is a frame coordinate.
    gw: usize,
    gh: usize,
    oc: f64,
    or: f64,
    eye: f64,
    cell: f64,
    /// Reach in cells, squared (cells farther from the eye are not set).
    reach2_cells: f64,
    /// Reach in cells (the ray stops past it).
    reach_cells: f64,
    /// Curvature drop per squared metre: `1 / (2 k R)`, 0 on a flat Earth.
    drop_per_m2: f64,
    /// The range box (inclusive): the rays' extent.
    b: [usize; 4],
    /// The target box (inclusive, within `b`): the cells set, and the layout of the buffers.
    tb: [usize; 4],
    /// Largest lateral offset (cells) at which a ray may set a cell.
    max_off: f64,
    /// Every near-field sample (within [`NEAR_FINE_CELLS`] of the eye) lies on the cell-centre
    /// lattice's extent, so [`Sweep::terrain_at`] may skip its bounds test.
    near_inside: bool,
}

impl Sweep<'_> {
    /// Curvature drop (m) at horizontal distance `s` (m), as [`Refraction::drop_m`].
    #[inline(always)]
    fn drop(&self, s: f64) -> f64 {
        s * s * self.drop_per_m2
    }

    /// Bilinear terrain at fractional frame cell coordinates `(fc, fr)` (cell centres at
    /// integers), as [`Terrain::elevation_at`] of the whole frame at the same point: `None`
    /// outside the frame, outside the obstacle window or over nodata.
    #[inline(always)]
    fn terrain_at(&self, fc: f64, fr: f64) -> Option<f64> {
        let (fc, fr) = if self.near_inside {
            (fc, fr)
        } else {
            let (w, h) = (self.gw as f64, self.gh as f64);
            if !(fc >= -0.5 && fr >= -0.5 && fc <= w - 0.5 && fr <= h - 0.5) {
                return None;
            }
            (fc.clamp(0.0, w - 1.0), fr.clamp(0.0, h - 1.0))
        };
        let c0 = (fc as usize).min(self.gw - 2);
        let r0 = (fr as usize).min(self.gh - 2);
        let (tx, ty) = (fc - c0 as f64, fr - r0 as f64);
        let (ci, ri) = (c0.wrapping_sub(self.zc0), r0.wrapping_sub(self.zr0));
        if ci >= self.zw - 1 || ri >= self.zh - 1 {
            return None;
        }
        let i = ri * self.zw + ci;
        let (top, bottom) = (&self.z[i..i + 2], &self.z[i + self.zw..i + self.zw + 2]);
        let (a, b, c, e) = (
            f64::from(top[0]),
            f64::from(top[1]),
            f64::from(bottom[0]),
            f64::from(bottom[1]),
        );
        let v = (1.0 - ty) * ((1.0 - tx) * a + tx * b) + ty * ((1.0 - tx) * c + tx * e);
        v.is_finite().then_some(v)
    }

    /// Marches one ray towards lattice point `(tu, tv)`, up to its parameter `t_stop` (1 = the
    /// target), lowering `buf` (target-box-sized).
    fn ray(&self, tu: f64, tv: f64, t_stop: f64, buf: &mut [f32]) {
        let (du, dv) = (tu - self.oc, tv - self.or);
        if du.abs() < 1e-12 && dv.abs() < 1e-12 {
            return;
        }
        let x_major = du.abs() >= dv.abs();
        // Major axis: a = column (x-major) or row; minor b. The ray runs over the range box
        // within the obstacle window (which holds every line of sight to the target box).
        let (oa, ob, da, db, na_lo, na_hi, nb) = if x_major {
            (
                self.oc,
                self.or,
                du,
                dv,
                self.b[0].max(self.zc0),
                self.b[2].min(self.zc0 + self.zw - 1),
                self.gh,
            )
        } else {
            (
                self.or,
                self.oc,
                dv,
                du,
                self.b[1].max(self.zr0),
                self.b[3].min(self.zr0 + self.zh - 1),
                self.gw,
            )
        };
        // The cells set: the target box.
        let (ta_lo, ta_hi, nb_lo, nb_hi) = if x_major {
            (self.tb[0], self.tb[2], self.tb[1] as f64, self.tb[3] as f64)
        } else {
            (self.tb[1], self.tb[3], self.tb[0] as f64, self.tb[2] as f64)
        };
        // Strides of one major / minor step in the obstacle window and in `buf`, and the
        // window's first major / minor index and minor size.
        let bw = self.tb[2] - self.tb[0] + 1;
        let (a_lo, b_lo) = if x_major {
            (self.tb[0], self.tb[1])
        } else {
            (self.tb[1], self.tb[0])
        };
        let (zs_a, zs_b, bs_a, bs_b, za0, zb0, zbn) = if x_major {
            (1, self.zw, 1, bw, self.zc0, self.zr0, self.zh)
        } else {
            (self.zw, 1, bw, 1, self.zr0, self.zc0, self.zw)
        };
        let step_a: i64 = if da > 0.0 { 1 } else { -1 };
        let len = (da * da + db * db).sqrt();
        let inv_da = 1.0 / da;
        let cell_len = self.cell * len;
        let mut a = if step_a > 0 {
            oa.floor() as i64 + 1
        } else {
            oa.ceil() as i64 - 1
        };
        let mut best = f64::NEG_INFINITY;
        let mut t_prev = 0.0f64;
        let t_near = NEAR_FINE_CELLS / len;
        let t_very_near = 2.0 / len;
        let (fine, coarse) = (1.0 / 32.0 / len, 0.25 / len);
        let nb_max = (nb - 1) as f64;
        let (na_lo, na_hi) = (na_lo as i64, na_hi as i64);
        let (ta_lo, ta_hi) = (ta_lo as i64, ta_hi as i64);
        while a >= na_lo && a <= na_hi {
            let ka = a as f64 - oa;
            let t = ka * inv_da;
            if t > t_stop {
                break;
            }
            // Near the eye: quarter-cell samples strictly between the previous line and this
            // (1/32 cell within two cells).
            if t_prev < t_near {
                let mut tf = t_prev + if t_prev < t_very_near { fine } else { coarse };
                while tf < t - 1e-12 {
                    if let Some(g) = self.terrain_at(self.oc + tf * du, self.or + tf * dv) {
                        // `rise / sf > best` without dividing unless it holds (sf > 0).
                        let sf = cell_len * tf;
                        let rise = g - self.drop(sf) - self.eye;
                        if rise > best * sf {
                            best = rise / sf;
                        }
                    }
                    tf += if tf < t_very_near { fine } else { coarse };
                }
            }
            t_prev = t;
            let bpos = ob + t * db;
            let s = cell_len * t;
            // The nearest cell on this line (`bpos + 0.5` truncates to the nearest index for
            // every `bpos > -0.5`; below that the offset test fails anyway), lowered to the
            // altitude at which the line of sight to it clears everything passed so far. Only
            // a cell the ray may set is computed: most steps pass too far beside the nearest
            // centre, and skipping their square root saves more than the branch costs
            // (measured: 14 % of the sweep's CPU time, session 8).
            let br = (bpos + 0.5).max(0.0) as usize as f64;
            let kb = br - ob;
            let d2 = ka * ka + kb * kb;
            let ok = (a >= ta_lo)
                & (a <= ta_hi)
                & (br >= nb_lo)
                & (br <= nb_hi)
                & ((br - bpos).abs() <= self.max_off)
                & (d2 <= self.reach2_cells);
            if ok {
                let d = self.cell * d2.sqrt();
                // `best` = −∞ (nothing passed yet) gives −∞: seen at any altitude.
                let v = (self.eye + best * d + self.drop(d)) as f32;
                let k = (a as usize - a_lo) * bs_a + (br as usize - b_lo) * bs_b;
                let slot = &mut buf[k];
                *slot = slot.min(v);
            }
            if t * len > self.reach_cells {
                break;
            }
            // Terrain on this major line, between the two minor neighbours.
            let bc = bpos.clamp(0.0, nb_max);
            let b0 = (bc as usize).min(nb - 2);
            let f = bc - b0 as f64;
            // Outside the obstacle window (never on a line of sight to the target box): no
            // terrain.
            let bi = b0.wrapping_sub(zb0);
            if bi >= zbn - 1 {
                a += step_a;
                continue;
            }
            let i = (a as usize - za0) * zs_a + bi * zs_b;
            let (z0, z1) = (self.z[i], self.z[i + zs_b]);
            let zt = (1.0 - f) * f64::from(z0) + f * f64::from(z1);
            if zt.is_finite() && s > 0.0 {
                let rise = zt - self.drop(s) - self.eye;
                if rise > best * s {
                    best = rise / s;
                }
            }
            a += step_a;
        }
    }
}

/// A window of a workspace grid's terrain seen in the coordinates of the whole grid (the
/// *frame*, e.g. [`crate::terrain::Terrain::frame_of`] of a source): the terrain a masking
/// field reads its obstacles from when only part of the frame is built (a corridor and the
/// ground between it and the threats). Coordinates `(x, y)` are frame workspace metres (from
/// the frame's SW outer corner) and cells are frame cells; lookups compute exactly what the
/// whole frame's [`Terrain`] computes at the same point (the same arithmetic on the same
/// values), so a field computed on a view equals the whole frame's field wherever the view
/// holds every line of sight ([`MaskingField::compute_on`]).
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    terrain: &'a Terrain,
    c0: usize,
    r0: usize,
    fw: usize,
    fh: usize,
}

impl<'a> FrameView<'a> {
    /// The whole of `terrain` as its own frame.
    pub fn whole(terrain: &'a Terrain) -> Self {
        Self {
            terrain,
            c0: 0,
            r0: 0,
            fw: terrain.width(),
            fh: terrain.height(),
        }
    }

    /// `terrain` as the cells `[c0, c0 + width) x [r0, r0 + height)` of a frame of
    /// `frame_size` cells; an error when they do not fit.
    pub fn new(
        terrain: &'a Terrain,
        (c0, r0): (usize, usize),
        frame_size: (usize, usize),
    ) -> Result<Self, VisibilityError> {
        let (fw, fh) = frame_size;
        if c0 + terrain.width() > fw || r0 + terrain.height() > fh {
            return Err(VisibilityError::InvalidParameter(format!(
                "a {}x{} window at column {c0}, row {r0} does not fit a {fw}x{fh} frame",
                terrain.width(),
                terrain.height()
            )));
        }
        Ok(Self {
            terrain,
            c0,
            r0,
            fw,
            fh,
        })
    }

    /// The window in frame cells.
    pub fn window(&self) -> CellWindow {
        CellWindow {
            c0: self.c0,
            r0: self.r0,
            c1: self.c0 + self.terrain.width(),
            r1: self.r0 + self.terrain.height(),
        }
    }

    /// Frame size `(width, height)` in cells.
    pub fn frame_size(&self) -> (usize, usize) {
        (self.fw, self.fh)
    }

    /// Cell size (m).
    pub fn cell_size(&self) -> f64 {
        self.terrain.cell_size()
    }

    /// Fractional frame cell coordinates of frame point `(x, y)` (as [`Terrain::to_cell`]).
    #[inline]
    pub fn to_cell(&self, x: f64, y: f64) -> (f64, f64) {
        let cell = self.cell_size();
        (x / cell - 0.5, self.fh as f64 - 0.5 - y / cell)
    }

    /// Frame `(x, y)` of the centre of frame cell `(col, row)` (as [`Terrain::cell_center`]).
    #[inline]
    pub fn cell_center(&self, col: usize, row: usize) -> (f64, f64) {
        let cell = self.cell_size();
        (
            (col as f64 + 0.5) * cell,
            (self.fh as f64 - row as f64 - 0.5) * cell,
        )
    }

    /// Elevation of frame cell `(col, row)`; `NaN` outside the window.
    #[inline]
    fn at(&self, col: usize, row: usize) -> f32 {
        let (c, r) = (col.wrapping_sub(self.c0), row.wrapping_sub(self.r0));
        if c >= self.terrain.width() || r >= self.terrain.height() {
            return f32::NAN;
        }
        self.terrain.elevation().data()[r * self.terrain.width() + c]
    }

    /// Bilinear elevation at frame point `(x, y)`, as the whole frame's
    /// [`Terrain::elevation_at`]: `None` outside the frame, next to nodata, or where the four
    /// cells it interpolates are not all in the window.
    #[inline]
    pub fn elevation_at(&self, x: f64, y: f64) -> Option<f64> {
        let cell = self.cell_size();
        let (w, h) = (self.fw, self.fh);
        if !(x >= 0.0 && y >= 0.0 && x <= w as f64 * cell && y <= h as f64 * cell) {
            return None;
        }
        let (fc, fr) = self.to_cell(x, y);
        let fc = fc.clamp(0.0, (w - 1) as f64);
        let fr = fr.clamp(0.0, (h - 1) as f64);
        let c0 = (fc as usize).min(w - 2);
        let r0 = (fr as usize).min(h - 2);
        let tx = fc - c0 as f64;
        let ty = fr - r0 as f64;
        let tw = self.terrain.width();
        let (ci, ri) = (c0.wrapping_sub(self.c0), r0.wrapping_sub(self.r0));
        if ci >= tw - 1 || ri >= self.terrain.height() - 1 {
            return None;
        }
        let d = self.terrain.elevation().data();
        let i = ri * tw + ci;
        let (a, b, c, e) = (d[i], d[i + 1], d[i + tw], d[i + tw + 1]);
        let v = (1.0 - ty) * ((1.0 - tx) * f64::from(a) + tx * f64::from(b))
            + ty * ((1.0 - tx) * f64::from(c) + tx * f64::from(e));
        v.is_finite().then_some(v)
    }

    /// A site at frame point `(x, y)`, `height_agl_m` above the terrain there (as
    /// [`Site::new`] on the whole frame): errors when it is off the frame, over nodata, or
    /// outside the window.
    pub fn site(
        &self,
        name: &str,
        (x, y): (f64, f64),
        height_agl_m: f64,
        range_m: f64,
        weight: f64,
    ) -> Result<Site, VisibilityError> {
        let place = |reason: String| VisibilityError::Placement {
            name: name.to_string(),
            reason,
        };
        let cell = self.cell_size();
        let (w, h) = (self.fw as f64 * cell, self.fh as f64 * cell);
        if !(x.is_finite() && y.is_finite() && x >= 0.0 && y >= 0.0 && x <= w && y <= h) {
            return Err(place(format!(
                "is off the map ({x:.0} m, {y:.0} m; the DEM's area is {w:.0} m x {h:.0} m)"
            )));
        }
        let ground = self
            .elevation_at(x, y)
            .ok_or_else(|| place("is over a nodata area (or outside the window built)".into()))?;
        Site::on_ground(name, (x, y), ground, height_agl_m, range_m, weight)
    }
}

/// The range box (inclusive) of `site` on a `gw x gh` frame of `cell` m cells.
pub(crate) fn site_box(site: &Site, cell: f64, gh: usize, gw: usize) -> [usize; 4] {
    let (oc, or) = (site.x / cell - 0.5, gh as f64 - 0.5 - site.y / cell);
    let reach = site.range_m + 2.0 * cell;
    range_box(oc, or, reach / cell + 1.0, gw, gh)
}

/// The part of the inclusive box `b` inside `target` (exclusive ends), inclusive; `None` when
/// empty.
fn clip_box(b: [usize; 4], target: CellWindow) -> Option<[usize; 4]> {
    let c0 = b[0].max(target.c0);
    let r0 = b[1].max(target.r0);
    let c1 = b[2].min(target.c1.checked_sub(1)?);
    let r1 = b[3].min(target.r1.checked_sub(1)?);
    (c0 <= c1 && r0 <= r1).then_some([c0, r0, c1, r1])
}

/// The largest parameter `t` in `[0, 1]` at which the segment from `(x0, y0)` to `(x1, y1)` is
/// inside the rectangle `[c0, c1] x [r0, r1]` (Liang–Barsky), `None` when it never is.
fn exit_parameter(
    (x0, y0): (f64, f64),
    (x1, y1): (f64, f64),
    [c0, r0, c1, r1]: [f64; 4],
) -> Option<f64> {
    let (dx, dy) = (x1 - x0, y1 - y0);
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, x0 - c0), (dx, c1 - x0), (-dy, y0 - r0), (dy, r1 - y0)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                lo = lo.max(t);
            } else {
                hi = hi.min(t);
            }
        }
    }
    (lo <= hi).then_some(hi)
}

impl MaskingField {
    /// Computes the field of `site` over `terrain` in one sweep.
    pub fn compute(
        terrain: &Terrain,
        site: &Site,
        params: &SweepParams,
    ) -> Result<MaskingField, VisibilityError> {
        let view = FrameView::whole(terrain);
        let full = view.window();
        Self::compute_on(&view, site, params, full)
    }

    /// The field of `site` (frame coordinates, [`FrameView::site`]) over the frame cells
    /// `target`, on the grid of `target`: the values the whole frame's field
    /// ([`MaskingField::compute`] on the whole frame's terrain) holds over those cells, bit for
    /// bit, provided the view holds the terrain every line of sight from the site to the
    /// target crosses — the bounding box of the target and the site's cell, grown by three
    /// cells and clipped to the frame and the site's range box, does. Only the rays that pass
    /// over the target are marched, and only until they leave it. The returned field's site is
    /// moved into `target`'s workspace coordinates (it may lie outside the target). A site out
    /// of range of the whole target gives an empty field (and the view need not hold the
    /// target then).
    pub fn compute_on(
        view: &FrameView<'_>,
        site: &Site,
        params: &SweepParams,
        target: CellWindow,
    ) -> Result<MaskingField, VisibilityError> {
        params.validate()?;
        let cell = view.cell_size();
        let (gw, gh) = view.frame_size();
        let win = view.window();
        let bad_target = || {
            VisibilityError::InvalidParameter(format!(
                "the field's target {target:?} is not a window (of at least 2x2 cells) of the \
                 terrain given ({win:?})"
            ))
        };
        if target.width() < 2 || target.height() < 2 || target.c1 > gw || target.r1 > gh {
            return Err(bad_target());
        }
        let (oc, or) = view.to_cell(site.x, site.y);
        let reach = site.range_m + 2.0 * cell;
        let b = range_box(oc, or, reach / cell + 1.0, gw, gh);
        let moved = Site {
            x: site.x - target.c0 as f64 * cell,
            y: site.y - (gh - target.r1) as f64 * cell,
            ..site.clone()
        };
        // Out of range of the whole target: an empty field (the view need not hold the target).
        let Some(tb) = clip_box(b, target) else {
            return Ok(MaskingField {
                site: moved,
                refraction: params.refraction,
                rays_per_cell: params.rays_per_cell,
                col0: 0,
                row0: 0,
                w: 0,
                h: 0,
                data: Vec::new(),
                cell,
                grid_w: target.width(),
                grid_h: target.height(),
            });
        };
        if target.c0 < win.c0 || target.r0 < win.r0 || target.c1 > win.c1 || target.r1 > win.r1 {
            return Err(bad_target());
        }
        let (bw, bh) = (tb[2] - tb[0] + 1, tb[3] - tb[1] + 1);
        let k = params.refraction.k;
        let terrain = view.terrain;
        let sweep = Sweep {
            z: terrain.elevation().data(),
            zw: terrain.width(),
            zh: terrain.height(),
            zc0: win.c0,
            zr0: win.r0,
            gw,
            gh,
            oc,
            or,
            eye: site.eye_m,
            cell,
            reach2_cells: (reach / cell) * (reach / cell),
            reach_cells: reach / cell,
            drop_per_m2: if k.is_infinite() {
                0.0
            } else {
                1.0 / (2.0 * k * super::EARTH_RADIUS_M)
            },
            b,
            tb,
            max_off: 0.75 / params.rays_per_cell as f64,
            near_inside: {
                let m = NEAR_FINE_CELLS + 1.0;
                oc - m >= 0.0
                    && or - m >= 0.0
                    && oc + m <= (gw - 1) as f64
                    && or + m <= (gh - 1) as f64
            },
        };
        // Every ray of the whole frame's field; when the target is only part of the range box,
        // those passing over the target (grown by a cell: a ray sets cells at most
        // `max_off` < 1 cell beside it), each up to where it leaves it.
        let targets: Vec<(f64, f64, f64)> = {
            let all = ray_targets(oc, or, b, reach / cell, params.rays_per_cell as f64);
            if tb == b {
                all.into_iter().map(|(u, v)| (u, v, 1.0 + 1e-9)).collect()
            } else {
                let rect = [
                    tb[0] as f64 - 1.0,
                    tb[1] as f64 - 1.0,
                    tb[2] as f64 + 1.0,
                    tb[3] as f64 + 1.0,
                ];
                all.into_iter()
                    .filter_map(|(u, v)| {
                        exit_parameter((oc, or), (u, v), rect)
                            .map(|t| (u, v, (t + 1e-9).min(1.0 + 1e-9)))
                    })
                    .collect()
            }
        };
        // Four contiguous runs of directions, each into its own buffer, merged by `min` (exact:
        // the field does not depend on how the rays are split).
        let chunk = targets.len().div_ceil(4).max(1);
        let bufs: Vec<Vec<f32>> = targets
            .par_chunks(chunk)
            .map(|run| {
                let mut buf = vec![f32::INFINITY; bw * bh];
                for &(tu, tv, t_stop) in run {
                    sweep.ray(tu, tv, t_stop, &mut buf);
                }
                buf
            })
            .collect();
        let mut bufs = bufs.into_iter();
        let mut data = bufs.next().unwrap_or_else(|| vec![f32::INFINITY; bw * bh]);
        for other in bufs {
            for (d, o) in data.iter_mut().zip(other) {
                if o < *d {
                    *d = o;
                }
            }
        }
        let (reach2, near2) = (reach * reach, 4.0 * cell * cell);
        let elevation = |px: f64, py: f64| view.elevation_at(px, py);
        for r in 0..bh {
            let gr = tb[1] + r;
            let row = &mut data[r * bw..(r + 1) * bw];
            let dy = (gr as f64 - or) * cell;
            for (c, v) in row.iter_mut().enumerate() {
                let g = view.at(tb[0] + c, gr);
                let dx = (tb[0] as f64 + c as f64 - oc) * cell;
                let d2 = dx * dx + dy * dy;
                if d2 <= reach2 && (d2 < near2 || *v == f32::INFINITY) {
                    let (x, y) = view.cell_center(tb[0] + c, gr);
                    *v = los::mask_altitude_over(&elevation, cell, site, params.refraction, x, y)
                        as f32;
                }
                let m = v.max(LOW_M);
                *v = if g.is_finite() { m.max(g) } else { m };
            }
        }
        Ok(MaskingField {
            site: moved,
            refraction: params.refraction,
            rays_per_cell: params.rays_per_cell,
            col0: tb[0] - target.c0,
            row0: tb[1] - target.r0,
            w: bw,
            h: bh,
            data,
            cell,
            grid_w: target.width(),
            grid_h: target.height(),
        })
    }

    /// The stored parts, for the field cache: the site, refraction, rays per cell, the box
    /// `(col0, row0, w, h)`, its values, the cell size and the grid size.
    #[allow(clippy::type_complexity)]
    pub(super) fn parts(
        &self,
    ) -> (
        &Site,
        Refraction,
        usize,
        [usize; 4],
        &[f32],
        f64,
        (usize, usize),
    ) {
        (
            &self.site,
            self.refraction,
            self.rays_per_cell,
            [self.col0, self.row0, self.w, self.h],
            &self.data,
            self.cell,
            (self.grid_w, self.grid_h),
        )
    }

    /// A field from [`MaskingField::parts`]; `None` when they are inconsistent (a box beyond
    /// the grid, a value count that is not the box's, a bad cell size or parameter).
    pub(super) fn from_parts(
        site: Site,
        refraction: Refraction,
        rays_per_cell: usize,
        [col0, row0, w, h]: [usize; 4],
        data: Vec<f32>,
        cell: f64,
        (grid_w, grid_h): (usize, usize),
    ) -> Option<MaskingField> {
        let ok = refraction.validate().is_ok()
            && (1..=8).contains(&rays_per_cell)
            && cell.is_finite()
            && cell > 0.0
            && grid_w >= 2
            && grid_h >= 2
            && col0.checked_add(w)? <= grid_w
            && row0.checked_add(h)? <= grid_h
            && w.checked_mul(h)? == data.len()
            && [
                site.x,
                site.y,
                site.eye_m,
                site.ground_m,
                site.range_m,
                site.weight,
            ]
            .iter()
            .all(|v| v.is_finite())
            && data.iter().all(|v| !v.is_nan());
        ok.then_some(MaskingField {
            site,
            refraction,
            rays_per_cell,
            col0,
            row0,
            w,
            h,
            data,
            cell,
            grid_w,
            grid_h,
        })
    }

    /// The threat.
    pub fn site(&self) -> &Site {
        &self.site
    }

    /// The same field for a threat of another name and objective weight: the field depends
    /// on the threat's position, eye height and range only, so a server can compute it once
    /// and reuse it under whatever name and weight a later request gives.
    pub fn relabelled(mut self, name: &str, weight: f64) -> MaskingField {
        self.site.name = name.to_string();
        self.site.weight = weight;
        self
    }

    /// What the field's values and their use in an objective depend on besides the terrain:
    /// the bits of the site's position, eye altitude, range and weight, the refraction factor
    /// and the rays per cell. Two fields computed on the same terrain with equal identities
    /// are equal (the sweep is deterministic), so caches of derived values (e.g. Hybrid A\*'s
    /// exposure-aware cost-to-go) can be keyed by it exactly.
    pub fn identity(&self) -> [u64; 7] {
        let s = &self.site;
        [
            s.x.to_bits(),
            s.y.to_bits(),
            s.eye_m.to_bits(),
            s.range_m.to_bits(),
            s.weight.to_bits(),
            self.refraction.k.to_bits(),
            self.rays_per_cell as u64,
        ]
    }

    /// Bytes the field holds (its altitude box), for cache budgets.
    pub fn heap_bytes(&self) -> usize {
        self.data.len() * std::mem::size_of::<f32>() + std::mem::size_of::<MaskingField>()
    }

    /// The refraction model the field was computed with.
    pub fn refraction(&self) -> Refraction {
        self.refraction
    }

    /// Cells stored (the range box).
    pub fn cells(&self) -> usize {
        self.data.len()
    }

    /// The stored box in workspace cells: `(first column, first row, width, height)`; every
    /// cell outside it is `+∞` ([`MaskingField::at_cell`]).
    pub fn cell_box(&self) -> (usize, usize, usize, usize) {
        (self.col0, self.row0, self.w, self.h)
    }

    /// Size `(width, height)` of the workspace grid the field was computed on.
    pub fn grid_size(&self) -> (usize, usize) {
        (self.grid_w, self.grid_h)
    }

    /// Mask altitude MSL (m) at the centre of workspace cell `(col, row)`: `+∞` beyond range.
    #[inline]
    pub fn at_cell(&self, col: usize, row: usize) -> f32 {
        if col < self.col0 || row < self.row0 {
            return f32::INFINITY;
        }
        let (c, r) = (col - self.col0, row - self.row0);
        if c >= self.w || r >= self.h {
            return f32::INFINITY;
        }
        self.data[r * self.w + c]
    }

    /// Mask altitude MSL (m) at workspace point `(x, y)`: bilinear between the four
    /// surrounding cell centres, their minimum across jumps larger than [`LOOKUP_JUMP_M`]
    /// (see the module docs). Range is not applied here; see [`MaskingField::sees`].
    #[inline]
    pub fn mask_at(&self, x: f64, y: f64) -> f64 {
        let fc = (x / self.cell - 0.5).clamp(0.0, (self.grid_w - 1) as f64);
        let fr = (self.grid_h as f64 - 0.5 - y / self.cell).clamp(0.0, (self.grid_h - 1) as f64);
        let c0 = (fc as usize).min(self.grid_w - 2);
        let r0 = (fr as usize).min(self.grid_h - 2);
        let (tx, ty) = (fc - c0 as f64, fr - r0 as f64);
        let a = f64::from(self.at_cell(c0, r0));
        let b = f64::from(self.at_cell(c0 + 1, r0));
        let c = f64::from(self.at_cell(c0, r0 + 1));
        let d = f64::from(self.at_cell(c0 + 1, r0 + 1));
        let lo = a.min(b).min(c).min(d);
        let hi = a.max(b).max(c).max(d);
        if hi - lo > LOOKUP_JUMP_M || hi.is_infinite() {
            return lo;
        }
        (1.0 - ty) * ((1.0 - tx) * a + tx * b) + ty * ((1.0 - tx) * c + tx * d)
    }

    /// True when the threat sees `(x, y, z)` (within range, at or above the mask altitude).
    #[inline]
    pub fn sees(&self, x: f64, y: f64, z: f64) -> bool {
        let (dx, dy) = (x - self.site.x, y - self.site.y);
        dx * dx + dy * dy <= self.site.range_m * self.site.range_m && z >= self.mask_at(x, y)
    }

    /// The altitude from which the threat sees the vertical through `(x, y)`: the mask
    /// altitude within range, `+∞` beyond. For every finite `z`, `z >= seen_from(x, y)` is
    /// exactly [`MaskingField::sees`]`(x, y, z)`, so a caller testing several altitudes over
    /// one point looks the field up once.
    #[inline]
    pub fn seen_from(&self, x: f64, y: f64) -> f64 {
        let (dx, dy) = (x - self.site.x, y - self.site.y);
        if dx * dx + dy * dy <= self.site.range_m * self.site.range_m {
            self.mask_at(x, y)
        } else {
            f64::INFINITY
        }
    }

    /// The field over the whole workspace grid: `+∞` where the threat never sees (beyond
    /// range, measured at cell centres).
    pub fn to_grid(&self) -> Grid<f32> {
        let mut g = Grid::new(self.grid_w, self.grid_h, f32::INFINITY);
        self.lower_into(&mut g);
        g
    }

    /// Lowers `g` (workspace-sized) to this field where the cell centre is within range.
    fn lower_into(&self, g: &mut Grid<f32>) {
        for r in 0..self.h {
            for c in 0..self.w {
                let (gc, gr) = (self.col0 + c, self.row0 + r);
                let x = (gc as f64 + 0.5) * self.cell;
                let y = (self.grid_h as f64 - gr as f64 - 0.5) * self.cell;
                if self.site.distance(x, y) <= self.site.range_m {
                    let v = self.data[r * self.w + c];
                    let o = g.at_mut(gc, gr);
                    if v < *o {
                        *o = v;
                    }
                }
            }
        }
    }
}

/// The masking fields of several threats.
#[derive(Debug, Clone, Default)]
pub struct Masking {
    fields: Vec<MaskingField>,
}

impl Masking {
    /// Computes one field per site, in parallel (results independent of the thread count).
    pub fn compute(
        terrain: &Terrain,
        sites: &[Site],
        params: &SweepParams,
        progress: &mut dyn Progress,
    ) -> Result<Masking, VisibilityError> {
        // The whole terrain as its own frame, window and target (as [`MaskingField::compute`]).
        let view = FrameView::whole(terrain);
        let full = view.window();
        Self::compute_on(&view, sites, params, full, progress)
    }

    /// One field per site over the frame cells `target` of `view` ([`MaskingField::compute_on`]:
    /// `sites` in frame coordinates, the fields on `target`'s grid), in parallel.
    pub fn compute_on(
        view: &FrameView<'_>,
        sites: &[Site],
        params: &SweepParams,
        target: CellWindow,
        progress: &mut dyn Progress,
    ) -> Result<Masking, VisibilityError> {
        params.validate()?;
        if sites.len() > MAX_THREATS {
            return Err(VisibilityError::InvalidParameter(format!(
                "{} threats given; at most {MAX_THREATS} are supported",
                sites.len()
            )));
        }
        let (gw, gh) = view.frame_size();
        let total = sites.iter().fold(0usize, |n, s| {
            let cells = clip_box(site_box(s, view.cell_size(), gh, gw), target)
                .map_or(0, |b| (b[2] - b[0] + 1) * (b[3] - b[1] + 1));
            n.saturating_add(cells)
        });
        if total > MAX_FIELD_CELLS {
            return Err(VisibilityError::InvalidParameter(format!(
                "the masking fields of {} threats would need {total} cells (limit {MAX_FIELD_CELLS}); use fewer threats, shorter ranges or a smaller workspace",
                sites.len()
            )));
        }
        if progress.is_cancelled() {
            return Err(VisibilityError::Cancelled);
        }
        progress.start("masking fields", sites.len() as u64);
        let fields = sites
            .par_iter()
            .map(|s| MaskingField::compute_on(view, s, params, target))
            .collect::<Result<Vec<_>, _>>()?;
        progress.advance(sites.len() as u64);
        progress.finish();
        Ok(Masking { fields })
    }

    /// The masking of fields computed separately (e.g. kept from earlier computations on the
    /// same workspace), in the order given; at most [`MAX_THREATS`].
    pub fn from_fields(fields: Vec<MaskingField>) -> Result<Masking, VisibilityError> {
        if fields.len() > MAX_THREATS {
            return Err(VisibilityError::InvalidParameter(format!(
                "{} threats given; at most {MAX_THREATS} are supported",
                fields.len()
            )));
        }
        Ok(Masking { fields })
    }

    /// The per-threat fields.
    pub fn fields(&self) -> &[MaskingField] {
        &self.fields
    }

    /// Number of threats.
    pub fn len(&self) -> usize {
        self.fields.len()
    }

    /// True when there are no threats.
    pub fn is_empty(&self) -> bool {
        self.fields.is_empty()
    }

    /// How many threats see `(x, y, z)`.
    #[inline]
    pub fn seen_count(&self, x: f64, y: f64, z: f64) -> usize {
        self.fields.iter().filter(|f| f.sees(x, y, z)).count()
    }

    /// True when any threat sees `(x, y, z)`.
    #[inline]
    pub fn any_sees(&self, x: f64, y: f64, z: f64) -> bool {
        self.fields.iter().any(|f| f.sees(x, y, z))
    }

    /// Sum of the weights of the threats that see `(x, y, z)`.
    #[inline]
    pub fn seen_weight(&self, x: f64, y: f64, z: f64) -> f64 {
        self.fields
            .iter()
            .filter(|f| f.sees(x, y, z))
            .map(|f| f.site.weight)
            .sum()
    }

    /// The combined field over the workspace: per cell the minimum over threats of the mask
    /// altitude (the lowest altitude at which *some* threat sees the cell); `+∞` where none
    /// does.
    pub fn combined(&self, terrain: &Terrain) -> Grid<f32> {
        let mut g = Grid::new(terrain.width(), terrain.height(), f32::INFINITY);
        for f in &self.fields {
            f.lower_into(&mut g);
        }
        g
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bumpy() -> Terrain {
        Terrain::from_fn(41, 37, 50.0, "bumpy", |x, y| {
            300.0 + 80.0 * (x / 210.0).sin() * (y / 170.0).cos() + 0.05 * x
        })
        .unwrap()
    }

    #[test]
    fn sweep_matches_oracle_closely_on_a_small_grid() {
        let t = bumpy();
        let site = Site::new(&t, "o", 1010.0, 930.0, 15.0, 5000.0, 1.0).unwrap();
        let p = SweepParams::default();
        let f = MaskingField::compute(&t, &site, &p).unwrap();
        let mut worst = 0.0f64;
        for r in 0..t.height() {
            for c in 0..t.width() {
                let (x, y) = t.cell_center(c, r);
                let o = los::mask_altitude(&t, &site, p.refraction, x, y)
                    .max(f64::from(*t.elevation().at(c, r)));
                let v = f64::from(f.at_cell(c, r));
                worst = worst.max(v - o);
            }
        }
        // Never much above the oracle (conservative side), measured in the integration tests.
        assert!(worst < 30.0, "{worst}");
    }

    #[test]
    fn flat_ground_is_seen_everywhere_within_range_only() {
        let t = Terrain::from_fn(30, 30, 100.0, "flat", |_, _| 100.0).unwrap();
        let site = Site::new(&t, "o", 1500.0, 1500.0, 10.0, 1000.0, 1.0).unwrap();
        let m = Masking::compute(
            &t,
            &[site],
            &SweepParams::default(),
            &mut crate::progress::NoProgress,
        )
        .unwrap();
        assert!(m.any_sees(1500.0, 2300.0, 100.5));
        assert!(!m.any_sees(1500.0, 2600.0, 5000.0));
        let g = m.combined(&t);
        assert_eq!(*g.at(15, 15), 100.0);
        assert!(g.at(0, 0).is_infinite());
    }

    #[test]
    fn too_many_threats_or_field_cells_are_refused_before_any_sweep() {
        let t = Terrain::from_fn(600, 600, 30.0, "flat", |_, _| 100.0).unwrap();
        let site = |i: usize| Site::new(&t, &format!("T{i}"), 9000.0, 9000.0, 10.0, 30_000.0, 1.0);
        let many: Vec<Site> = (0..=MAX_THREATS).map(|i| site(i).unwrap()).collect();
        let p = SweepParams::default();
        let e = Masking::compute(&t, &many, &p, &mut crate::progress::NoProgress).unwrap_err();
        assert!(e.to_string().contains("at most 256"), "{e}");
        // 256 fields over the whole 360 000-cell grid: 92 M cells, beyond MAX_FIELD_CELLS.
        let e = Masking::compute(
            &t,
            &many[..MAX_THREATS],
            &p,
            &mut crate::progress::NoProgress,
        )
        .unwrap_err();
        assert!(e.to_string().contains("would need"), "{e}");
    }

    #[test]
    fn relabelled_fields_rebuild_a_masking_under_new_names_and_weights() {
        let t = bumpy();
        let a = Site::new(&t, "a", 700.0, 600.0, 12.0, 1200.0, 1.0).unwrap();
        let b = Site::new(&t, "b", 1400.0, 1200.0, 5.0, 900.0, 1.0).unwrap();
        let p = SweepParams::default();
        let m = Masking::compute(&t, &[a, b], &p, &mut crate::progress::NoProgress).unwrap();
        let fields: Vec<MaskingField> = m
            .fields()
            .iter()
            .rev()
            .zip([("B", 3.0), ("A", 0.5)])
            .map(|(f, (n, w))| f.clone().relabelled(n, w))
            .collect();
        let r = Masking::from_fields(fields).unwrap();
        assert_eq!(r.fields()[0].site().name, "B");
        assert_eq!(r.fields()[1].site().weight, 0.5);
        assert!(r.fields()[0].heap_bytes() > 4 * 10);
        for (x, y, z) in [
            (700.0, 650.0, 360.0),
            (1400.0, 1150.0, 330.0),
            (1000.0, 900.0, 500.0),
        ] {
            assert_eq!(r.seen_count(x, y, z), m.seen_count(x, y, z));
            let want = 3.0 * f64::from(u8::from(m.fields()[1].sees(x, y, z)))
                + 0.5 * f64::from(u8::from(m.fields()[0].sees(x, y, z)));
            assert_eq!(r.seen_weight(x, y, z), want);
        }
        let many = vec![m.fields()[0].clone(); MAX_THREATS + 1];
        assert!(Masking::from_fields(many).is_err());
    }
}
