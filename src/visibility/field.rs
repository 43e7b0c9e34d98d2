//! The masking altitude field: per threat, for every workspace cell within range, the lowest
//! altitude MSL at which an aircraft over the cell centre is seen — computed in one radial
//! sweep.
//!
//! # Sweep
//! Rays leave the eye towards points spaced `1 / rays_per_cell` cells apart along the border of
//! the field's box (the range square clipped to the workspace). A ray closer to the x axis
//! steps from one column of cell centres to the next (a y-major ray from row to row); at each
//! step the terrain on that column line is the linear interpolation of the two cells the ray
//! passes between (which is the bilinear terrain there), minus the curvature drop. The ray
//! carries the running maximum `S` of `(terrain − drop − eye) / s` over its steps so far. The
//! cell nearest the step point gets `eye + S · d + drop(d)` (`d` = distance to that cell's
//! centre) — the altitude at which the line of sight to it just clears everything the ray has
//! passed — kept as the minimum over every ray that reaches the cell. Every cell of the box is
//! reached: adjacent rays are at most `1 / rays_per_cell` cells apart anywhere inside the box.
//! Cells within two cells of the eye are computed by the oracle ([`super::los`]).
//!
//! Cost: `O(rays × steps)` ≈ `2 · rays_per_cell · (box perimeter) · (range in cells)`, i.e.
//! ~2 M steps for a 30 km range over 90 m cells. Rays run in parallel (the four sides of the box
//! each into its own buffer, merged by `min`), so the result is bit-identical for any number of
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
use crate::terrain::Terrain;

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

/// Within this many cells of the eye, rays also sample the terrain every quarter cell between
/// column lines, and every 1/32 cell within two cells (slope differences there are amplified
/// by `d / s` at the target).
pub const NEAR_FINE_CELLS: f64 = 24.0;

struct Sweep<'a> {
    terrain: &'a Terrain,
    z: &'a [f32],
    gw: usize,
    gh: usize,
    oc: f64,
    or: f64,
    eye: f64,
    cell: f64,
    reach: f64,
    refraction: Refraction,
    b: [usize; 4],
    /// Largest lateral offset (cells) at which a ray may set a cell.
    max_off: f64,
}

impl Sweep<'_> {
    /// Marches one ray towards lattice point `(tu, tv)`, lowering `buf` (box-sized).
    fn ray(&self, tu: f64, tv: f64, buf: &mut [f32]) {
        let (du, dv) = (tu - self.oc, tv - self.or);
        if du.abs() < 1e-12 && dv.abs() < 1e-12 {
            return;
        }
        let x_major = du.abs() >= dv.abs();
        // Major axis: a = column (x-major) or row; minor b.
        let (oa, ob, da, db, na_lo, na_hi, nb) = if x_major {
            (self.oc, self.or, du, dv, self.b[0], self.b[2], self.gh)
        } else {
            (self.or, self.oc, dv, du, self.b[1], self.b[3], self.gw)
        };
        let (nb_lo, nb_hi) = if x_major {
            (self.b[1], self.b[3])
        } else {
            (self.b[0], self.b[2])
        };
        let bw = self.b[2] - self.b[0] + 1;
        let sa = da.signum();
        let len = da.hypot(db);
        let mut a = if sa > 0.0 {
            oa.floor() as i64 + 1
        } else {
            oa.ceil() as i64 - 1
        };
        let mut best = f64::NEG_INFINITY;
        let mut t_prev = 0.0f64;
        // Workspace direction of the ray per unit t, and the near-field limit in t.
        let (ex, ey) = (du * self.cell, -dv * self.cell);
        let (sx, sy) = (
            (self.oc + 0.5) * self.cell,
            (self.gh as f64 - 0.5 - self.or) * self.cell,
        );
        let t_near = NEAR_FINE_CELLS / len;
        let t_very_near = 2.0 / len;
        loop {
            if a < na_lo as i64 || a > na_hi as i64 {
                break;
            }
            let t = (a as f64 - oa) / da;
            if t > 1.0 + 1e-9 {
                break;
            }
            // Near the eye: quarter-cell samples strictly between the previous line and this.
            if t_prev < t_near {
                let mut tf = t_prev
                    + if t_prev < t_very_near {
                        1.0 / 32.0
                    } else {
                        0.25
                    } / len;
                while tf < t - 1e-12 {
                    if let Some(g) = self.terrain.elevation_at(sx + tf * ex, sy + tf * ey) {
                        let sf = self.cell * tf * len;
                        let slope = (g - self.refraction.drop_m(sf) - self.eye) / sf;
                        if slope > best {
                            best = slope;
                        }
                    }
                    tf += if tf < t_very_near { 1.0 / 32.0 } else { 0.25 } / len;
                }
            }
            t_prev = t;
            let bpos = ob + t * db;
            let s = self.cell * t * len;
            // Assign the nearest cell.
            let br = bpos.round();
            if br >= nb_lo as f64 && br <= nb_hi as f64 && (br - bpos).abs() <= self.max_off {
                let bi = br as usize;
                let d = self.cell * (a as f64 - oa).hypot(br - ob);
                if d <= self.reach {
                    let v = if best == f64::NEG_INFINITY {
                        f64::NEG_INFINITY
                    } else {
                        self.eye + best * d + self.refraction.drop_m(d)
                    };
                    let (c, r) = if x_major {
                        (a as usize, bi)
                    } else {
                        (bi, a as usize)
                    };
                    let k = (r - self.b[1]) * bw + (c - self.b[0]);
                    let v = v as f32;
                    if v < buf[k] {
                        buf[k] = v;
                    }
                }
            }
            if s > self.reach {
                break;
            }
            // Terrain on this major line, between the two minor neighbours.
            let bc = bpos.clamp(0.0, (nb - 1) as f64);
            let b0 = (bc as usize).min(nb - 2);
            let f = bc - b0 as f64;
            let au = a as usize;
            let (z0, z1) = if x_major {
                (self.z[b0 * self.gw + au], self.z[(b0 + 1) * self.gw + au])
            } else {
                (self.z[au * self.gw + b0], self.z[au * self.gw + b0 + 1])
            };
            let zt = (1.0 - f) * f64::from(z0) + f * f64::from(z1);
            if zt.is_finite() && s > 0.0 {
                let slope = (zt - self.refraction.drop_m(s) - self.eye) / s;
                if slope > best {
                    best = slope;
                }
            }
            a += sa as i64;
        }
    }
}

impl MaskingField {
    /// Computes the field of `site` over `terrain` in one sweep.
    pub fn compute(
        terrain: &Terrain,
        site: &Site,
        params: &SweepParams,
    ) -> Result<MaskingField, VisibilityError> {
        params.validate()?;
        let cell = terrain.cell_size();
        let (gw, gh) = (terrain.width(), terrain.height());
        let (oc, or) = terrain.to_cell(site.x, site.y);
        let reach = site.range_m + 2.0 * cell;
        let b = range_box(oc, or, reach / cell + 1.0, gw, gh);
        let (bw, bh) = (b[2] - b[0] + 1, b[3] - b[1] + 1);
        let sweep = Sweep {
            terrain,
            z: terrain.elevation().data(),
            gw,
            gh,
            oc,
            or,
            eye: site.eye_m,
            cell,
            reach,
            refraction: params.refraction,
            b,
            max_off: 0.75 / params.rays_per_cell as f64,
        };
        let n = params.rays_per_cell as f64;
        // The four sides of the box border, each a list of ray targets.
        let side = |from: (f64, f64), to: (f64, f64)| -> Vec<(f64, f64)> {
            let len = (to.0 - from.0).abs().max((to.1 - from.1).abs());
            let k = (len * n).ceil().max(1.0) as usize;
            (0..=k)
                .map(|i| {
                    let t = i as f64 / k as f64;
                    (from.0 + t * (to.0 - from.0), from.1 + t * (to.1 - from.1))
                })
                .collect()
        };
        let (c0, r0, c1, r1) = (b[0] as f64, b[1] as f64, b[2] as f64, b[3] as f64);
        let sides = [
            side((c0, r0), (c1, r0)),
            side((c1, r0), (c1, r1)),
            side((c1, r1), (c0, r1)),
            side((c0, r1), (c0, r0)),
        ];
        let bufs: Vec<Vec<f32>> = sides
            .par_iter()
            .map(|targets| {
                let mut buf = vec![f32::INFINITY; bw * bh];
                for &(tu, tv) in targets {
                    sweep.ray(tu, tv, &mut buf);
                }
                buf
            })
            .collect();
        let mut data = bufs[0].clone();
        for other in &bufs[1..] {
            for (d, &o) in data.iter_mut().zip(other) {
                if o < *d {
                    *d = o;
                }
            }
        }
        drop(bufs);
        let elev = terrain.elevation();
        for r in 0..bh {
            for c in 0..bw {
                let (gc, gr) = (b[0] + c, b[1] + r);
                let k = r * bw + c;
                let (x, y) = terrain.cell_center(gc, gr);
                let d = site.distance(x, y);
                if d <= reach && (d < 2.0 * cell || data[k] == f32::INFINITY) {
                    data[k] = los::mask_altitude(terrain, site, params.refraction, x, y) as f32;
                }
                let g = *elev.at(gc, gr);
                let v = data[k].max(LOW_M);
                data[k] = if g.is_finite() { v.max(g) } else { v };
            }
        }
        Ok(MaskingField {
            site: site.clone(),
            refraction: params.refraction,
            col0: b[0],
            row0: b[1],
            w: bw,
            h: bh,
            data,
            cell,
            grid_w: gw,
            grid_h: gh,
        })
    }

    /// The threat.
    pub fn site(&self) -> &Site {
        &self.site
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
        self.site.distance(x, y) <= self.site.range_m && z >= self.mask_at(x, y)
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
        params.validate()?;
        if sites.len() > MAX_THREATS {
            return Err(VisibilityError::InvalidParameter(format!(
                "{} threats given; at most {MAX_THREATS} are supported",
                sites.len()
            )));
        }
        let cell = terrain.cell_size();
        let mut total = 0usize;
        for s in sites {
            let (oc, or) = terrain.to_cell(s.x, s.y);
            let b = range_box(
                oc,
                or,
                (s.range_m + 2.0 * cell) / cell + 1.0,
                terrain.width(),
                terrain.height(),
            );
            total = total.saturating_add((b[2] - b[0] + 1) * (b[3] - b[1] + 1));
        }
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
            .map(|s| MaskingField::compute(terrain, s, params))
            .collect::<Result<Vec<_>, _>>()?;
        progress.advance(sites.len() as u64);
        progress.finish();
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
}
