//! Curvature valley detector (paper Sec. 3.2, Eq. 5–6, after Page et al. 2001/2002 and the
//! ridge–valley definition of Ohtake, Belyaev & Seidel 2004).
//!
//! # Method
//! 1. Gaussian smoothing at scale σ (metres; `sigma_m / cell_size` cells), separable, truncated
//!    at 3σ. Beyond the border each 1D pass continues the profile by point reflection
//!    (`2·z_edge − z_mirror`), which keeps planes exactly planar up to the edge (a truncated,
//!    renormalised kernel would bend them and draw false valleys along the border); no-fly
//!    (`NaN`) samples get zero weight and the kernel is renormalised.
//! 2. Second derivatives of the smoothed grid by central differences (the 3x3 "Hessian of the
//!    smoothed grid" option; not an Evans–Young / Florinsky quadratic fit): `z_xx`, `z_yy`,
//!    `z_xy` with x east, y north, in 1/m. Cells whose 3x3 neighbourhood leaves the grid or
//!    touches a no-fly cell get no curvature (they can never be valley cells, which also keeps
//!    valley lines off the border).
//! 3. Principal curvatures = **eigenvalues of the Hessian**, `k_max ≥ k_min`, with `T_max` the
//!    eigenvector of `k_max` (a direction in the map plane). These equal the principal
//!    curvatures of the surface, `II / I`, wherever the gradient vanishes and differ from them by
//!    the metric factor `(1 + |∇z|²)^{-3/2}`-ish elsewhere. We use the Hessian because (a) at a
//!    thalweg the cross-valley gradient is zero, so the value there is the surface curvature up
//!    to the along-valley slope, (b) `T_max` stays a map-plane direction for the non-maximum
//!    suppression, and (c) steep valley walls are not penalised.
//! 4. A cell is a valley cell when `k_max > |k_min|` (cross-valley bending dominates), `k_max`
//!    exceeds the noise threshold `min_curvature_per_m`, and `k_max` is a local maximum along
//!    `T_max`: `k_max(p) ≥ k_max(p + T_max)` and `k_max(p) > k_max(p − T_max)` with bilinear
//!    samples one cell away. That is the zero crossing of `c_max = ∂k_max/∂T_max` (Eq. 5)
//!    between a cell and its neighbours along `T_max`, and the non-maximum suppression makes
//!    lines one cell wide. The asymmetric tie rule (with a canonical sign of `T_max`) keeps
//!    exactly one of two equal cells.
//!
//! # Sign convention (checked on `z = |x|`)
//! With z pointing **up**, a valley bottom bends upwards: on `z = s|x − x0|` smoothed at σ the
//! cross-valley curvature is `k_max = 2s·G_σ(x − x0) > 0`, largest at the bottom, and
//! `k_min = 0` along the valley, so `k_max > |k_min|` holds as in Eq. 6. But `k_max` is a
//! *maximum* across the valley, so `∂c_max/∂T_max = ∂²k_max/∂T_max² < 0` there. The paper's
//! `∂c_max/∂T_max > 0` is the sign of Ohtake et al.'s valley condition, whose normal points the
//! other way (valleys have `k_min < −|k_max|`, a minimum); the paper combines the two
//! conventions. We implement the z-up form (maximum of `k_max`), which the tests check on V-,
//! U- and saddle valleys and on ridges (where `k_max ≈ 0 < |k_min|`, never detected).
//!
//! Score = `k_max` (1/m) on valley cells. O(n·σ) for the smoothing, O(n) for the rest; rows in
//! parallel (rayon), deterministic.

use serde::{Deserialize, Serialize};

use super::ValleyError;
use super::detect::{Detection, par_rows};
use crate::grid::Grid;
use crate::progress::Progress;
use crate::terrain::Terrain;
use rayon::prelude::*;

/// Parameters of the curvature detector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CurvatureParams {
    /// Gaussian smoothing scale σ in metres (> 0). Larger σ keeps only broader valleys.
    pub sigma_m: f64,
    /// Noise threshold on `k_max` in 1/m (≥ 0): weaker bending is not a valley.
    pub min_curvature_per_m: f64,
}

impl Default for CurvatureParams {
    fn default() -> Self {
        Self {
            sigma_m: 250.0,
            min_curvature_per_m: 5e-4,
        }
    }
}

impl CurvatureParams {
    /// Checks ranges: σ > 0 and finite, threshold ≥ 0 and finite.
    pub fn validate(&self) -> Result<(), ValleyError> {
        if !(self.sigma_m.is_finite() && self.sigma_m > 0.0) {
            return Err(ValleyError::InvalidParameter(format!(
                "curvature smoothing sigma must be a positive number of metres, got {}",
                self.sigma_m
            )));
        }
        if !(self.min_curvature_per_m.is_finite() && self.min_curvature_per_m >= 0.0) {
            return Err(ValleyError::InvalidParameter(format!(
                "curvature threshold must be >= 0 (1/m), got {}",
                self.min_curvature_per_m
            )));
        }
        Ok(())
    }
}

/// Principal curvatures of the smoothed surface (see the module docs).
#[derive(Debug, Clone)]
pub struct Curvatures {
    /// Larger Hessian eigenvalue (1/m); `NaN` where undefined.
    pub k_max: Grid<f32>,
    /// Smaller Hessian eigenvalue (1/m); `NaN` where undefined.
    pub k_min: Grid<f32>,
    /// `T_max` as `(d_col, d_row)` grid steps of unit length (row grows southwards), with a
    /// canonical sign (`d_col > 0`, or `d_col = 0` and `d_row < 0`).
    pub t_max: Grid<[f32; 2]>,
}

/// The Gaussian kernel (normalised) of standard deviation `sigma_cells`, truncated at 3σ
/// (radius at least 1).
fn kernel(sigma_cells: f64) -> Vec<f64> {
    let r = (3.0 * sigma_cells).ceil().max(1.0) as usize;
    let mut k: Vec<f64> = (0..=2 * r)
        .map(|i| {
            let d = i as f64 - r as f64;
            (-0.5 * d * d / (sigma_cells * sigma_cells)).exp()
        })
        .collect();
    let s: f64 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    k
}

/// One 1D pass of the smoothing over `line` into `out`: Gaussian weights `k` (radius `r`),
/// beyond the ends the line is continued by point reflection (`2·z_end − z_mirror`, which keeps
/// linear trends exactly), `NaN` samples get zero weight and the kernel is renormalised. `NaN`
/// when no valid sample is in reach.
#[inline]
fn smooth_line(line: &[f64], out: &mut [f64], k: &[f64], r: usize) {
    let n = line.len() as isize;
    let at = |i: isize| -> f64 {
        if (0..n).contains(&i) {
            line[i as usize]
        } else if i < 0 {
            let m = (-i).min(n - 1) as usize;
            2.0 * line[0] - line[m]
        } else {
            let m = (2 * (n - 1) - i).max(0) as usize;
            2.0 * line[n as usize - 1] - line[m]
        }
    };
    for (c, o) in out.iter_mut().enumerate() {
        let mut s = 0.0;
        let mut wt = 0.0;
        let interior = c >= r && c + r < line.len();
        for (t, &kw) in k.iter().enumerate() {
            let i = c as isize + t as isize - r as isize;
            let z = if interior { line[i as usize] } else { at(i) };
            if z.is_finite() {
                s += kw * z;
                wt += kw;
            }
        }
        *o = if wt > 0.0 { s / wt } else { f64::NAN };
    }
}

/// The smoothing kernel, the grid and the curvature constants shared by every band.
struct Bands<'a> {
    src: &'a [f32],
    w: usize,
    h: usize,
    k: Vec<f64>,
    /// Kernel radius (cells).
    r: usize,
    /// `1 / cell²`.
    inv2: f64,
    /// Output rows per band.
    band: usize,
}

impl<'a> Bands<'a> {
    fn new(elev: &'a Grid<f32>, sigma_cells: f64, cell: f64) -> Self {
        let k = kernel(sigma_cells);
        let r = k.len() / 2;
        let h = elev.height();
        // A band recomputes the horizontal pass over `2r + 2` extra rows: with at least
        // `8 (r + 1)` rows per band that is at most a quarter more work, and the scratch of
        // the bands in flight stays a small fraction of the grid.
        let band = (8 * (r + 1)).max(64).min(h.max(1));
        Self {
            src: elev.data(),
            w: elev.width(),
            h,
            k,
            r,
            inv2: 1.0 / (cell * cell),
            band,
        }
    }

    /// Smoothed rows `[z0, z1)` (row-major `f64`), from the horizontal pass over just the rows
    /// they reach: the same sums in the same order as a whole-grid pass, so the same bits.
    fn smooth_rows(&self, z0: usize, z1: usize) -> Vec<f64> {
        let (w, h, r, k) = (self.w, self.h, self.r, &self.k);
        let src = self.src;
        // Rows the column pass reads, reflections at the borders included (they read row 0
        // or `h − 1` and a row within `r` of it, which lie in this window whenever needed).
        let h0 = z0.saturating_sub(r);
        let h1 = (z1 + r).min(h);
        let mut horiz = vec![0.0f64; (h1 - h0) * w];
        let mut line = vec![0.0f64; w];
        for (row, out) in (h0..h1).zip(horiz.chunks_mut(w.max(1))) {
            for (l, &z) in line.iter_mut().zip(&src[row * w..(row + 1) * w]) {
                *l = f64::from(z);
            }
            smooth_line(&line, out, k, r);
        }
        let at = |i: usize| -> &[f64] { &horiz[(i - h0) * w..(i - h0 + 1) * w] };
        let hi = h as isize;
        let row_of = |i: isize, c: usize| -> f64 {
            if (0..hi).contains(&i) {
                at(i as usize)[c]
            } else if i < 0 {
                let m = (-i).min(hi - 1) as usize;
                2.0 * at(0)[c] - at(m)[c]
            } else {
                let m = (2 * (hi - 1) - i).max(0) as usize;
                2.0 * at(h - 1)[c] - at(m)[c]
            }
        };
        // Columns: each output row accumulates whole input rows, so every read is contiguous
        // (the same sums in the same order as `smooth_line` along a column).
        let mut out = vec![0.0f64; (z1 - z0) * w];
        let mut wt = vec![0.0f64; w];
        for (row, o) in (z0..z1).zip(out.chunks_mut(w.max(1))) {
            wt.iter_mut().for_each(|v| *v = 0.0);
            let interior = row >= r && row + r < h;
            for (t, &kw) in k.iter().enumerate() {
                let i = row as isize + t as isize - r as isize;
                if interior {
                    let line = at(i as usize);
                    for ((s, wv), &z) in o.iter_mut().zip(wt.iter_mut()).zip(line) {
                        if z.is_finite() {
                            *s += kw * z;
                            *wv += kw;
                        }
                    }
                } else {
                    for (c, (s, wv)) in o.iter_mut().zip(wt.iter_mut()).enumerate() {
                        let z = row_of(i, c);
                        if z.is_finite() {
                            *s += kw * z;
                            *wv += kw;
                        }
                    }
                }
            }
            for (c, (v, &wv)) in o.iter_mut().zip(&wt).enumerate() {
                *v = if !src[row * w + c].is_finite() {
                    f64::NAN
                } else if wv > 0.0 {
                    *v / wv
                } else {
                    f64::NAN
                };
            }
        }
        out
    }

    /// Principal curvatures of the output rows `[c0, c1)`: `put(i, k_max, k_min, t_max)` for
    /// every cell `i` (band-relative) where they are defined.
    fn curvature_rows(&self, c0: usize, c1: usize, mut put: impl FnMut(usize, f32, f32, [f32; 2])) {
        let (w, h, inv2) = (self.w, self.h, self.inv2);
        let z0 = c0.saturating_sub(1);
        let z1 = (c1 + 1).min(h);
        let z = self.smooth_rows(z0, z1);
        let zrow = |r: usize| &z[(r - z0) * w..(r - z0 + 1) * w];
        for r in c0..c1 {
            if r == 0 || r + 1 >= h {
                continue;
            }
            let (up, mid, dn) = (zrow(r - 1), zrow(r), zrow(r + 1)); // north, centre, south
            for c in 1..w.saturating_sub(1) {
                let (nw, n, ne) = (up[c - 1], up[c], up[c + 1]);
                let (wv, ce, ev) = (mid[c - 1], mid[c], mid[c + 1]);
                let (sw, s, se) = (dn[c - 1], dn[c], dn[c + 1]);
                let zxx = (ev - 2.0 * ce + wv) * inv2;
                let zyy = (n - 2.0 * ce + s) * inv2;
                // y north: (NE - NW - SE + SW) / 4h².
                let zxy = (ne - nw - se + sw) * 0.25 * inv2;
                if !(zxx.is_finite() && zyy.is_finite() && zxy.is_finite()) {
                    continue;
                }
                let m = 0.5 * (zxx + zyy);
                let d = (0.25 * (zxx - zyy) * (zxx - zyy) + zxy * zxy).sqrt();
                // Eigenvector of the larger eigenvalue λ (x east, y north), from the better
                // conditioned row of (H − λI) v = 0; no trigonometry in the hot loop.
                let lam = m + d;
                let (vx, vy) = if zxx >= zyy {
                    (lam - zyy, zxy)
                } else {
                    (zxy, lam - zxx)
                };
                let norm = vx.hypot(vy);
                let (vx, vy) = if norm > 0.0 {
                    (vx / norm, vy / norm)
                } else {
                    (1.0, 0.0)
                };
                let (mut dc, mut dr) = (vx, -vy);
                if dc < 0.0 || (dc == 0.0 && dr > 0.0) {
                    dc = -dc;
                    dr = -dr;
                }
                put(
                    (r - c0) * w + c,
                    (m + d) as f32,
                    (m - d) as f32,
                    [dc as f32, dr as f32],
                );
            }
        }
    }

    /// Runs `f(first_row, band)` over `bands` (one per `self.band` output rows) in parallel,
    /// as many at a time as there are threads (so the scratch of at most that many bands is
    /// alive), reporting progress and honouring cancellation between groups.
    fn run<S: Send>(
        &self,
        mut bands: Vec<S>,
        phase: &str,
        progress: &mut dyn Progress,
        f: impl Fn(usize, &mut S) + Sync,
    ) -> Result<(), ValleyError> {
        progress.start(phase, self.h as u64);
        let group = rayon::current_num_threads().max(1);
        for (g, chunk) in bands.chunks_mut(group).enumerate() {
            if progress.is_cancelled() {
                progress.finish();
                return Err(ValleyError::Cancelled);
            }
            chunk
                .par_iter_mut()
                .enumerate()
                .for_each(|(j, s)| f((g * group + j) * self.band, s));
            let rows = (chunk.len() * self.band).min(self.h - (g * group * self.band).min(self.h));
            progress.advance(rows as u64);
        }
        progress.finish();
        Ok(())
    }
}

/// Gaussian smoothing of `elev` at `sigma_cells`: separable (rows, then columns), each pass
/// continued across the border by point reflection (planes stay planes up to the edge) and
/// renormalised over valid samples next to no-fly cells; no-fly cells stay `NaN`. Returns a
/// row-major `f64` grid. (The detector never holds this grid whole: it smooths band by band,
/// with the same bits.)
pub fn smooth(
    elev: &Grid<f32>,
    sigma_cells: f64,
    progress: &mut dyn Progress,
) -> Result<Vec<f64>, ValleyError> {
    let b = Bands::new(elev, sigma_cells, 1.0);
    let w = b.w;
    let mut out = vec![0.0f64; w * b.h];
    let bands: Vec<&mut [f64]> = out.chunks_mut((b.band * w).max(1)).collect();
    b.run(bands, "smoothing", progress, |r0, o| {
        let r1 = r0 + o.len() / w.max(1);
        o.copy_from_slice(&b.smooth_rows(r0, r1));
    })?;
    Ok(out)
}

/// Principal curvatures and `T_max` of the terrain smoothed at `sigma_m` (see module docs),
/// computed band by band: the smoothed surface is never held whole (its `f64` rows live only
/// while their band is processed).
pub fn principal_curvatures(
    terrain: &Terrain,
    sigma_m: f64,
    progress: &mut dyn Progress,
) -> Result<Curvatures, ValleyError> {
    let (w, h) = (terrain.width(), terrain.height());
    let cs = terrain.cell_size();
    let b = Bands::new(terrain.elevation(), sigma_m / cs, cs);
    let mut kmax = vec![f32::NAN; w * h];
    let mut kmin = vec![f32::NAN; w * h];
    let mut tmax = vec![[0.0f32; 2]; w * h];
    let step = (b.band * w).max(1);
    let bands: Vec<_> = kmax
        .chunks_mut(step)
        .zip(kmin.chunks_mut(step))
        .zip(tmax.chunks_mut(step))
        .collect();
    b.run(bands, "curvature", progress, |r0, ((a, bb), t)| {
        let r1 = r0 + a.len() / w.max(1);
        b.curvature_rows(r0, r1, |i, k1, k2, d| {
            a[i] = k1;
            bb[i] = k2;
            t[i] = d;
        });
    })?;
    Ok(Curvatures {
        k_max: Grid::from_vec(w, h, kmax).expect("size"),
        k_min: Grid::from_vec(w, h, kmin).expect("size"),
        t_max: Grid::from_vec(w, h, tmax).expect("size"),
    })
}

/// Bilinear sample of `g` at fractional `(fc, fr)`; `NaN` outside or next to `NaN`.
#[inline]
fn bilinear(g: &[f32], w: usize, h: usize, fc: f64, fr: f64) -> f64 {
    if fc < 0.0 || fr < 0.0 || fc > (w - 1) as f64 || fr > (h - 1) as f64 {
        return f64::NAN;
    }
    let c0 = (fc as usize).min(w - 2);
    let r0 = (fr as usize).min(h - 2);
    let tx = fc - c0 as f64;
    let ty = fr - r0 as f64;
    let i = r0 * w + c0;
    let (a, b, c, d) = (
        f64::from(g[i]),
        f64::from(g[i + 1]),
        f64::from(g[i + w]),
        f64::from(g[i + w + 1]),
    );
    (1.0 - ty) * ((1.0 - tx) * a + tx * b) + ty * ((1.0 - tx) * c + tx * d)
}

/// Runs the curvature detector. Score = `k_max` (1/m).
pub fn detect(
    terrain: &Terrain,
    params: &CurvatureParams,
    progress: &mut dyn Progress,
) -> Result<Detection, ValleyError> {
    params.validate()?;
    let (w, h) = (terrain.width(), terrain.height());
    // The kernel spans ±3σ: beyond the map it smooths everything flat and its cost grows
    // with σ, so σ is bounded by the map's larger side.
    let side = terrain.extent().0.max(terrain.extent().1);
    if params.sigma_m > side {
        return Err(ValleyError::InvalidParameter(format!(
            "curvature smoothing sigma {} m is larger than the map ({side:.0} m); choose at \
             most {side:.0} m",
            params.sigma_m
        )));
    }
    if params.sigma_m < terrain.cell_size() / 100.0 {
        return Err(ValleyError::InvalidParameter(format!(
            "curvature smoothing sigma {} m is below 1/100 of the {} m cells",
            params.sigma_m,
            terrain.cell_size()
        )));
    }
    if w < 3 || h < 3 {
        return Ok(Detection::empty(w, h));
    }
    // Only what the line test needs is kept: `k_max` (the neighbours' bilinear samples) and
    // `T_max`, set to NaN where the cell fails `k_max > thr, k_max > |k_min|` (so `k_min` is
    // never stored): 12 bytes per cell instead of 16, and the smoothed surface only in bands.
    let thr = params.min_curvature_per_m;
    let cs = terrain.cell_size();
    let b = Bands::new(terrain.elevation(), params.sigma_m / cs, cs);
    let mut kmax = vec![f32::NAN; w * h];
    let mut cand = vec![[f32::NAN; 2]; w * h];
    let step = (b.band * w).max(1);
    let bands: Vec<_> = kmax.chunks_mut(step).zip(cand.chunks_mut(step)).collect();
    b.run(bands, "curvature", progress, |r0, (a, t)| {
        let r1 = r0 + a.len() / w.max(1);
        b.curvature_rows(r0, r1, |i, k1, k2, d| {
            a[i] = k1;
            let km = f64::from(k1);
            if km.is_finite() && km > thr && km > f64::from(k2).abs() {
                t[i] = d;
            }
        });
    })?;
    let mut out = vec![0.0f32; w * h];
    par_rows(&mut out, w, "valley lines", progress, |r, row| {
        for (c, o) in row.iter_mut().enumerate() {
            let i = r * w + c;
            let [dc, dr] = cand[i];
            if dc.is_nan() {
                continue;
            }
            let km = f64::from(kmax[i]);
            let (dc, dr) = (f64::from(dc), f64::from(dr));
            let ahead = bilinear(&kmax, w, h, c as f64 + dc, r as f64 + dr);
            let behind = bilinear(&kmax, w, h, c as f64 - dc, r as f64 - dr);
            // NaN neighbours (void, border) fail these comparisons: no valley without support.
            if km >= ahead && km > behind {
                *o = km as f32;
            }
        }
    })?;
    drop((kmax, cand));
    let mask = Grid::from_vec(w, h, out.iter().map(|&s| s > 0.0).collect()).expect("size");
    Ok(Detection {
        mask,
        score: Grid::from_vec(w, h, out).expect("size"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::NoProgress;

    #[test]
    fn kernel_is_normalised_and_symmetric() {
        let k = kernel(1.7);
        assert_eq!(k.len(), 2 * 6 + 1);
        assert!((k.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!((k[0] - k[12]).abs() < 1e-15 && k[6] > k[5]);
    }

    #[test]
    fn smoothing_keeps_planes_and_nan() {
        let mut t = Terrain::from_fn(20, 15, 10.0, "p", |x, y| 3.0 + 0.5 * x - 0.25 * y).unwrap();
        *t.elevation_mut().at_mut(5, 5) = f32::NAN;
        let s = smooth(t.elevation(), 2.0, &mut NoProgress).unwrap();
        assert!(s[5 * 20 + 5].is_nan());
        // Away from the void, borders included, the reflected kernel reproduces a plane.
        for (c, r) in [(12, 8), (0, 0), (19, 14), (0, 9), (15, 0)] {
            let z = f64::from(*t.elevation().at(c, r));
            assert!((s[r * 20 + c] - z).abs() < 1e-3, "({c},{r})");
        }
    }

    /// The whole-grid smoothing the bands must reproduce bit for bit: rows, then columns,
    /// each by `smooth_line` (a column is gathered into a line).
    fn smooth_whole(elev: &Grid<f32>, sigma_cells: f64) -> Vec<f64> {
        let (w, h) = (elev.width(), elev.height());
        let k = kernel(sigma_cells);
        let r = k.len() / 2;
        let mut horiz = vec![0.0f64; w * h];
        for row in 0..h {
            let line: Vec<f64> = elev.data()[row * w..(row + 1) * w]
                .iter()
                .map(|&z| f64::from(z))
                .collect();
            smooth_line(&line, &mut horiz[row * w..(row + 1) * w], &k, r);
        }
        let mut out = vec![0.0f64; w * h];
        let mut col = vec![0.0f64; h];
        for c in 0..w {
            let line: Vec<f64> = (0..h).map(|row| horiz[row * w + c]).collect();
            smooth_line(&line, &mut col, &k, r);
            for row in 0..h {
                out[row * w + c] = if elev.data()[row * w + c].is_finite() {
                    col[row]
                } else {
                    f64::NAN
                };
            }
        }
        out
    }

    #[test]
    fn bands_equal_the_whole_grid_smoothing() {
        // 230 rows: several bands of 64 (σ = 1.5 cells, r = 5), voids inside and at borders.
        let mut t = Terrain::from_fn(57, 230, 10.0, "b", |x, y| {
            (x * 0.013).sin() * 40.0 + (y * 0.007).cos() * 25.0 + 0.02 * x * y / 100.0
        })
        .unwrap();
        for (c, r) in [(5, 5), (0, 63), (56, 64), (30, 128), (12, 229), (40, 0)] {
            *t.elevation_mut().at_mut(c, r) = f32::NAN;
        }
        for sigma in [0.6, 1.5, 7.0] {
            let banded = smooth(t.elevation(), sigma, &mut NoProgress).unwrap();
            let whole = smooth_whole(t.elevation(), sigma);
            assert_eq!(banded.len(), whole.len());
            for (i, (a, b)) in banded.iter().zip(&whole).enumerate() {
                assert!(
                    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                    "σ {sigma}: cell {i}: {a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn v_valley_sign_convention() {
        // z = 0.3 |x - x0|, valley bottom at column 20 (x0 on the centre of column 20).
        let t = Terrain::from_fn(41, 21, 10.0, "v", |x, _| 0.3 * (x - 205.0).abs()).unwrap();
        let k = principal_curvatures(&t, 20.0, &mut NoProgress).unwrap();
        let bottom = *k.k_max.at(20, 10);
        assert!(bottom > 0.0, "valley bottom bends up with z up: {bottom}");
        assert!(bottom > k.k_min.at(20, 10).abs());
        assert!(bottom > *k.k_max.at(19, 10) && bottom > *k.k_max.at(21, 10));
        // T_max is across the valley (east-west).
        let [dc, dr] = *k.t_max.at(20, 10);
        assert!(dc > 0.99 && dr.abs() < 0.1, "{dc} {dr}");
        // Ridge: k_max ≈ 0 < |k_min|.
        let r = Terrain::from_fn(41, 21, 10.0, "r", |x, _| -0.3 * (x - 205.0).abs()).unwrap();
        let k = principal_curvatures(&r, 20.0, &mut NoProgress).unwrap();
        assert!(*k.k_max.at(20, 10) < k.k_min.at(20, 10).abs());
    }

    #[test]
    fn bad_sigma_is_an_error() {
        let t = Terrain::from_fn(10, 10, 10.0, "p", |x, _| x).unwrap();
        for s in [0.0, -1.0, f64::NAN] {
            let p = CurvatureParams {
                sigma_m: s,
                ..CurvatureParams::default()
            };
            let e = detect(&t, &p, &mut NoProgress).unwrap_err();
            assert!(e.to_string().contains("sigma"), "{e}");
        }
    }
}
