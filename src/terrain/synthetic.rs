//! Synthetic terrain: a seeded eroded mountain range for the demo, and analytic surfaces with
//! known valley lines for tests.
//!
//! # Eroded terrain ([`generate`])
//! A landscape evolution model in the stream-power tradition (Howard 1994; Whipple & Tucker
//! 1999), solved with the implicit O(n) scheme of Braun & Willett (2013, *Geomorphology* 180,
//! 170–179):
//!
//! 1. **Uplift field** `U(x, y)`: a broad band along the SW–NE diagonal (the range's axis),
//!    modulated by low-frequency fractal (fBm) value noise, so crests and spurs vary.
//! 2. **Initial surface**: fBm noise of small amplitude (it only seeds drainage directions).
//! 3. **Each of `iterations` steps**: uplift `h += U·dt` (the raster edge is a fixed base level,
//!    `h = 0`); flow routing by a Priority-Flood from the edge (Barnes et al. 2014), which gives
//!    every cell a receiver among its 8 neighbours, routes across closed depressions through
//!    their spill points, and yields a processing order with receivers before donors; drainage
//!    area `A` accumulated in reverse order; stream-power incision `∂h/∂t = −K A^m S` (n = 1)
//!    solved implicitly in order, `h_i ← (h_i + F h_r) / (1 + F)` with `F = K dt A^m / Δx`,
//!    which is unconditionally stable; then one explicit step of linear hillslope diffusion
//!    (Culling 1960) that rounds the divides.
//! 4. The result is scaled to `relief_m` above `base_elevation_m`.
//!
//! Everything runs in a dimensionless frame (cell = 1, `K = U = 1`); `cell_size_m` and
//! `relief_m` only scale the output. The noise is a hash of `(seed, octave, lattice point)`, so
//! the same parameters give bit-identical terrain on any machine and thread count. Cost is about
//! `iterations · n log n`; the 256 x 256 default takes well under half a second in release.
//!
//! # Analytic surfaces
//! [`v_valley`], [`u_valley`], [`saddle`], [`plane`] and [`ridge`] build closed-form surfaces
//! whose valley (and ridge) lines are known exactly; they come back as polylines in workspace
//! coordinates, sampled every cell, so valley detectors can be scored (e.g. recall within one
//! cell). All use the frame of [`Terrain::from_fn`].

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use serde::Serialize;

use super::{Terrain, TerrainError};
use crate::grid::{Crs, Grid};

/// Parameters of the eroded synthetic terrain ([`generate`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SyntheticParams {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Cell size (m).
    pub cell_size_m: f64,
    /// Elevation difference between the lowest and highest cell (m).
    pub relief_m: f64,
    /// Elevation of the lowest cell (m).
    pub base_elevation_m: f64,
    /// Seed of the noise.
    pub seed: u64,
    /// Erosion steps (more: a more mature, more dendritic network).
    pub iterations: usize,
    /// Drainage-area exponent `m` of the stream-power law (`n` = 1); about 0.4–0.6 in nature.
    pub area_exponent: f64,
    /// Hillslope diffusion per step, dimensionless (`κ·dt/Δx²`, 0 ..= 0.25; with the step
    /// `dt = 0.144` of the dimensionless model, 0.2 means `κ ≈ 1.4` cells² per unit time).
    pub diffusion: f64,
}

impl Default for SyntheticParams {
    fn default() -> Self {
        Self {
            width: 256,
            height: 256,
            cell_size_m: 60.0,
            relief_m: 1500.0,
            base_elevation_m: 400.0,
            seed: 7,
            iterations: 100,
            area_exponent: 0.5,
            diffusion: 0.2,
        }
    }
}

impl SyntheticParams {
    /// Checks ranges (sizes 8..=4096, positive cell size and relief, finite numbers).
    pub fn validate(&self) -> Result<(), TerrainError> {
        let bad = |m: String| Err(TerrainError::InvalidParameter(m));
        if !(8..=4096).contains(&self.width) || !(8..=4096).contains(&self.height) {
            return bad(format!(
                "synthetic terrain size must be 8..=4096 per side, got {}x{}",
                self.width, self.height
            ));
        }
        if !(self.cell_size_m.is_finite() && self.cell_size_m > 0.0) {
            return bad(format!(
                "cell size must be positive, got {}",
                self.cell_size_m
            ));
        }
        if !(self.relief_m.is_finite() && self.relief_m > 0.0) {
            return bad(format!("relief must be positive, got {}", self.relief_m));
        }
        if !self.base_elevation_m.is_finite() {
            return bad("base elevation must be finite".into());
        }
        if !(0.0..=1.0).contains(&self.area_exponent) {
            return bad(format!(
                "area exponent must be in [0, 1], got {}",
                self.area_exponent
            ));
        }
        if !(0.0..=0.25).contains(&self.diffusion) {
            return bad(format!(
                "diffusion must be in [0, 0.25] (stability), got {}",
                self.diffusion
            ));
        }
        if self.iterations > 10_000 {
            return bad(format!("at most 10000 iterations, got {}", self.iterations));
        }
        Ok(())
    }
}

/// SplitMix64: a well-mixed 64-bit hash.
#[inline]
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Lattice value in [-1, 1] for `(seed, octave, ix, iy)`.
#[inline]
fn lattice_value(seed: u64, octave: u32, ix: i64, iy: i64) -> f64 {
    let h = mix(seed ^ mix(u64::from(octave) ^ mix((ix as u64) ^ mix(iy as u64))));
    (h >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// Fractal value noise (fBm): `octaves` octaves of smoothly interpolated lattice noise, the
/// first with wavelength `wavelength` (cells), each next at half the wavelength and
/// `persistence` times the amplitude. Roughly in [-1, 1].
pub fn fbm(seed: u64, x: f64, y: f64, wavelength: f64, octaves: u32, persistence: f64) -> f64 {
    let mut sum = 0.0;
    let mut amp = 1.0;
    let mut norm = 0.0;
    let mut f = 1.0 / wavelength;
    for o in 0..octaves {
        let (px, py) = (x * f, y * f);
        let (ix, iy) = (px.floor(), py.floor());
        let (tx, ty) = (px - ix, py - iy);
        let s = |t: f64| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
        let (sx, sy) = (s(tx), s(ty));
        let (ix, iy) = (ix as i64, iy as i64);
        let v00 = lattice_value(seed, o, ix, iy);
        let v10 = lattice_value(seed, o, ix + 1, iy);
        let v01 = lattice_value(seed, o, ix, iy + 1);
        let v11 = lattice_value(seed, o, ix + 1, iy + 1);
        let v = (1.0 - sy) * ((1.0 - sx) * v00 + sx * v10) + sy * ((1.0 - sx) * v01 + sx * v11);
        sum += amp * v;
        norm += amp;
        amp *= persistence;
        f *= 2.0;
    }
    sum / norm
}

/// Order-preserving key of an `f32` for integer heaps.
#[inline]
fn key(v: f32) -> u64 {
    let b = v.to_bits();
    u64::from(if b & 0x8000_0000 != 0 {
        !b
    } else {
        b | 0x8000_0000
    })
}

/// Priority-Flood flow routing from the raster edge. Fills `order` (receivers before donors)
/// and `receiver` (edge cells are their own receiver).
fn route(
    h: &[f32],
    w: usize,
    ht: usize,
    order: &mut Vec<u32>,
    receiver: &mut [u32],
    visited: &mut [bool],
) {
    order.clear();
    visited.fill(false);
    let mut heap: BinaryHeap<Reverse<(u64, u32)>> = BinaryHeap::with_capacity(4 * (w + ht));
    let mut level = vec![0f32; 0];
    level.resize(h.len(), 0.0);
    for r in 0..ht {
        for c in 0..w {
            if r == 0 || c == 0 || r == ht - 1 || c == w - 1 {
                let i = r * w + c;
                visited[i] = true;
                receiver[i] = i as u32;
                level[i] = h[i];
                heap.push(Reverse((key(h[i]), i as u32)));
            }
        }
    }
    while let Some(Reverse((_, i))) = heap.pop() {
        let i = i as usize;
        order.push(i as u32);
        let (c, r) = ((i % w) as isize, (i / w) as isize);
        for (dc, dr) in NEIGHBOURS {
            let (cc, rr) = (c + dc, r + dr);
            if cc < 0 || rr < 0 || cc >= w as isize || rr >= ht as isize {
                continue;
            }
            let j = rr as usize * w + cc as usize;
            if visited[j] {
                continue;
            }
            visited[j] = true;
            receiver[j] = i as u32;
            level[j] = h[j].max(level[i]);
            heap.push(Reverse((key(level[j]), j as u32)));
        }
    }
}

/// Steepest-descent (D8) routing with a donor-stack order (Braun & Willett 2013): fills `order`
/// (receivers before donors) and `receiver` (edge cells and pits are their own receiver).
fn route_d8(
    h: &[f32],
    w: usize,
    ht: usize,
    order: &mut Vec<u32>,
    receiver: &mut [u32],
    ndonors: &mut [u32],
    donors: &mut [u32],
) {
    let n = h.len();
    for r in 0..ht {
        for c in 0..w {
            let i = r * w + c;
            receiver[i] = i as u32;
            if r == 0 || c == 0 || r == ht - 1 || c == w - 1 {
                continue;
            }
            let mut best = 0.0f32;
            for (dc, dr) in NEIGHBOURS {
                let j = (r as isize + dr) as usize * w + (c as isize + dc) as usize;
                let dist = if dc != 0 && dr != 0 {
                    std::f32::consts::SQRT_2
                } else {
                    1.0
                };
                let s = (h[i] - h[j]) / dist;
                if s > best {
                    best = s;
                    receiver[i] = j as u32;
                }
            }
        }
    }
    // Donor lists in CSR form: ndonors[k] is the start of cell k's donors.
    ndonors.fill(0);
    for (i, &r) in receiver.iter().enumerate() {
        let r = r as usize;
        if r != i {
            ndonors[r + 1] += 1;
        }
    }
    for k in 0..n {
        ndonors[k + 1] += ndonors[k];
    }
    let mut fill = ndonors[..n].to_vec();
    for (i, &r) in receiver.iter().enumerate() {
        let r = r as usize;
        if r != i {
            donors[fill[r] as usize] = i as u32;
            fill[r] += 1;
        }
    }
    order.clear();
    let mut stack = Vec::with_capacity(64);
    for (i, &r) in receiver.iter().enumerate() {
        if r as usize == i {
            stack.push(i as u32);
            while let Some(k) = stack.pop() {
                order.push(k);
                let k = k as usize;
                stack.extend_from_slice(&donors[ndonors[k] as usize..ndonors[k + 1] as usize]);
            }
        }
    }
}

const NEIGHBOURS: [(isize, isize); 8] = [
    (-1, -1),
    (0, -1),
    (1, -1),
    (-1, 0),
    (1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// The eroded synthetic mountain range (see the module docs). Deterministic in `params`.
pub fn generate(params: &SyntheticParams) -> Result<Terrain, TerrainError> {
    params.validate()?;
    let (w, h) = (params.width, params.height);
    let n = w * h;
    let seed = params.seed;
    let size = w.max(h) as f64;
    // Uplift: a band along the SW-NE diagonal, modulated by broad noise.
    let mut uplift = vec![0f32; n];
    let mut z = vec![0f32; n];
    for r in 0..h {
        for c in 0..w {
            let (x, y) = (
                c as f64 / w as f64 - 0.5,
                (h - 1 - r) as f64 / h as f64 - 0.5,
            );
            let across = (x - y) / std::f64::consts::SQRT_2;
            let band = (-(across / 0.33).powi(2)).exp();
            let m = fbm(seed ^ 0xA5A5, c as f64, r as f64, size / 2.0, 3, 0.5);
            uplift[r * w + c] = (0.25 + 0.75 * band) as f32 * (1.0 + 0.6 * m) as f32;
            z[r * w + c] = (2.0 + fbm(seed, c as f64, r as f64, size / 8.0, 5, 0.55)) as f32 * 0.5;
        }
    }
    let mut order = Vec::with_capacity(n);
    let mut receiver = vec![0u32; n];
    let mut visited = vec![false; n];
    let mut ndonors = vec![0u32; n + 1];
    let mut donors = vec![0u32; n];
    let mut area = vec![0f32; n];
    let mut lap = vec![0f32; n];
    // Dimensionless K = U = 1; a step of dt = 0.144 keeps the explicit diffusion stable.
    let dt = 0.144f32;
    let k_dt = 1.0f32 * dt;
    let m = params.area_exponent as f32;
    let kappa = params.diffusion as f32;
    let is_edge = |i: usize| {
        let (c, r) = (i % w, i / w);
        c == 0 || r == 0 || c == w - 1 || r == h - 1
    };
    for i in 0..n {
        if is_edge(i) {
            z[i] = 0.0;
            uplift[i] = 0.0;
        }
    }
    let sqrt_area = (params.area_exponent - 0.5).abs() < 1e-12;
    for it in 0..params.iterations {
        for (zi, ui) in z.iter_mut().zip(&uplift) {
            *zi += ui * dt;
        }
        // Priority-Flood now and then drains closed depressions through their spill points;
        // in between, plain steepest descent (pits are temporary local base levels).
        if it % 10 == 0 {
            route(&z, w, h, &mut order, &mut receiver, &mut visited);
        } else {
            route_d8(
                &z,
                w,
                h,
                &mut order,
                &mut receiver,
                &mut ndonors,
                &mut donors,
            );
        }
        area.fill(1.0);
        for &i in order.iter().rev() {
            let (i, rcv) = (i as usize, receiver[i as usize] as usize);
            if rcv != i {
                area[rcv] += area[i];
            }
        }
        for &i in &order {
            let (i, rcv) = (i as usize, receiver[i as usize] as usize);
            if rcv == i {
                continue;
            }
            let diag = (i % w != rcv % w) && (i / w != rcv / w);
            let dist = if diag { std::f32::consts::SQRT_2 } else { 1.0 };
            let am = if sqrt_area {
                area[i].sqrt()
            } else {
                area[i].powf(m)
            };
            let f = k_dt * am / dist;
            z[i] = (z[i] + f * z[rcv]) / (1.0 + f);
        }
        if kappa > 0.0 {
            for r in 1..h - 1 {
                for c in 1..w - 1 {
                    let i = r * w + c;
                    lap[i] = z[i - 1] + z[i + 1] + z[i - w] + z[i + w] - 4.0 * z[i];
                }
            }
            // `lap` is zero on the edge, which stays at base level.
            for (zi, li) in z.iter_mut().zip(&lap) {
                *zi += kappa * li;
            }
        }
    }
    let (lo, hi) = z
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let scale = if hi > lo {
        params.relief_m / f64::from(hi - lo)
    } else {
        0.0
    };
    let data: Vec<f32> = z
        .iter()
        .map(|&v| (params.base_elevation_m + f64::from(v - lo) * scale) as f32)
        .collect();
    let grid = Grid::from_vec(w, h, data).expect("size");
    Terrain::from_grid(
        grid,
        params.cell_size_m,
        500_000.0,
        0.0,
        Crs::utm(31, true)?,
        format!("synthetic-{seed}"),
    )
}

/// Parameters of the analytic surfaces.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AnalyticParams {
    /// Columns (odd sizes put the centre line on cell centres).
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Cell size (m).
    pub cell_size_m: f64,
    /// Height of the valley sides above the floor at half the smaller extent (m).
    pub relief_m: f64,
    /// Compass direction in which the valley floor **descends** (deg; 0 = the valley runs
    /// north, its floor falling northwards).
    pub azimuth_deg: f64,
    /// Gradient of the valley floor (m/m, ≥ 0).
    pub floor_slope: f64,
}

impl Default for AnalyticParams {
    fn default() -> Self {
        Self {
            width: 129,
            height: 129,
            cell_size_m: 30.0,
            relief_m: 300.0,
            azimuth_deg: 0.0,
            floor_slope: 0.02,
        }
    }
}

/// An analytic surface and its exact feature lines (workspace metres, sampled every cell).
#[derive(Debug, Clone)]
pub struct Analytic {
    /// The workspace.
    pub terrain: Terrain,
    /// Valley (thalweg) polylines, `[x, y]` in workspace metres.
    pub valley_lines: Vec<Vec<[f64; 2]>>,
    /// Ridge (divide) polylines, `[x, y]` in workspace metres.
    pub ridge_lines: Vec<Vec<[f64; 2]>>,
}

/// Elevation of the valley floor at the surface's centre (m).
pub const ANALYTIC_BASE_M: f64 = 1000.0;

struct Frame {
    p: [f64; 2],
    u: [f64; 2],
    v: [f64; 2],
    half: f64,
    w_m: f64,
    h_m: f64,
    cell: f64,
}

impl Frame {
    fn new(a: &AnalyticParams) -> Result<Self, TerrainError> {
        if a.width < 3 || a.height < 3 || a.width > 8192 || a.height > 8192 {
            return Err(TerrainError::InvalidParameter(format!(
                "analytic surface size must be 3..=8192 per side, got {}x{}",
                a.width, a.height
            )));
        }
        let ok = a.cell_size_m.is_finite()
            && a.cell_size_m > 0.0
            && a.relief_m.is_finite()
            && a.relief_m > 0.0
            && a.floor_slope.is_finite()
            && a.floor_slope >= 0.0
            && a.azimuth_deg.is_finite();
        if !ok {
            return Err(TerrainError::InvalidParameter(format!(
                "analytic surface needs positive cell size and relief, a finite azimuth and a \
                 non-negative floor slope: {a:?}"
            )));
        }
        let cs = a.cell_size_m;
        let p = [
            (a.width / 2) as f64 * cs + cs / 2.0,
            (a.height - 1 - a.height / 2) as f64 * cs + cs / 2.0,
        ];
        let az = a.azimuth_deg.to_radians();
        let u = [az.sin(), az.cos()];
        let v = [az.cos(), -az.sin()];
        let (w_m, h_m) = (a.width as f64 * cs, a.height as f64 * cs);
        Ok(Self {
            p,
            u,
            v,
            half: w_m.min(h_m) / 2.0,
            w_m,
            h_m,
            cell: cs,
        })
    }

    /// Along- and across-valley coordinates of `(x, y)`.
    #[inline]
    fn sd(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.p[0], y - self.p[1]);
        (
            dx * self.u[0] + dy * self.u[1],
            dx * self.v[0] + dy * self.v[1],
        )
    }

    /// The centre line `p + t·u` for `t` in `[t0, t1]` clipped to the cell-centre extent,
    /// sampled every cell.
    fn line(&self, t0: f64, t1: f64) -> Vec<[f64; 2]> {
        let (lo, hi) = (
            [self.cell / 2.0, self.cell / 2.0],
            [self.w_m - self.cell / 2.0, self.h_m - self.cell / 2.0],
        );
        let (mut a, mut b) = (t0, t1);
        for k in 0..2 {
            if self.u[k].abs() < 1e-12 {
                continue;
            }
            let ta = (lo[k] - self.p[k]) / self.u[k];
            let tb = (hi[k] - self.p[k]) / self.u[k];
            a = a.max(ta.min(tb));
            b = b.min(ta.max(tb));
        }
        if a > b {
            return Vec::new();
        }
        let steps = ((b - a) / self.cell).ceil().max(1.0) as usize;
        (0..=steps)
            .map(|i| {
                let t = a + (b - a) * i as f64 / steps as f64;
                [self.p[0] + t * self.u[0], self.p[1] + t * self.u[1]]
            })
            .collect()
    }
}

fn build(
    a: &AnalyticParams,
    name: &str,
    f: impl Fn(&Frame, f64, f64) -> f64,
) -> Result<(Terrain, Frame), TerrainError> {
    let fr = Frame::new(a)?;
    let t = Terrain::from_fn(a.width, a.height, a.cell_size_m, name, |x, y| f(&fr, x, y))?;
    Ok((t, fr))
}

/// A straight V-shaped valley through the centre: `z = base − g·s + k·|d|` (`s` along the
/// valley in the azimuth direction, `d` across, `k = relief / half the smaller extent`).
/// One valley line: the centre line across the whole raster.
pub fn v_valley(a: &AnalyticParams) -> Result<Analytic, TerrainError> {
    let (terrain, fr) = build(a, "v-valley", |fr, x, y| {
        let (s, d) = fr.sd(x, y);
        ANALYTIC_BASE_M - a.floor_slope * s + a.relief_m * d.abs() / fr.half
    })?;
    Ok(Analytic {
        terrain,
        valley_lines: vec![fr.line(f64::NEG_INFINITY, f64::INFINITY)],
        ridge_lines: Vec::new(),
    })
}

/// A straight U-shaped (parabolic, as glacial troughs are modelled) valley through the centre:
/// `z = base − g·s + relief·(d / half)²`. One valley line: the centre line.
pub fn u_valley(a: &AnalyticParams) -> Result<Analytic, TerrainError> {
    let (terrain, fr) = build(a, "u-valley", |fr, x, y| {
        let (s, d) = fr.sd(x, y);
        ANALYTIC_BASE_M - a.floor_slope * s + a.relief_m * (d / fr.half).powi(2)
    })?;
    Ok(Analytic {
        terrain,
        valley_lines: vec![fr.line(f64::NEG_INFINITY, f64::INFINITY)],
        ridge_lines: Vec::new(),
    })
}

/// Two valleys meeting head-on at a pass (a saddle point at the centre):
/// `z = base − g'·|s| + k·|d|` with `g' = max(floor_slope, 0.01)`, so the floor falls away from
/// the pass on both sides. Two valley lines, each from the pass to the raster edge.
pub fn saddle(a: &AnalyticParams) -> Result<Analytic, TerrainError> {
    let g = a.floor_slope.max(0.01);
    let (terrain, fr) = build(a, "saddle", |fr, x, y| {
        let (s, d) = fr.sd(x, y);
        ANALYTIC_BASE_M - g * s.abs() + a.relief_m * d.abs() / fr.half
    })?;
    let mut back = fr.line(f64::NEG_INFINITY, 0.0);
    back.reverse();
    Ok(Analytic {
        terrain,
        valley_lines: vec![fr.line(0.0, f64::INFINITY), back],
        ridge_lines: Vec::new(),
    })
}

/// A tilted plane falling in the azimuth direction with gradient `floor_slope`: no valleys.
pub fn plane(a: &AnalyticParams) -> Result<Analytic, TerrainError> {
    let (terrain, _) = build(a, "plane", |fr, x, y| {
        let (s, _) = fr.sd(x, y);
        ANALYTIC_BASE_M - a.floor_slope * s
    })?;
    Ok(Analytic {
        terrain,
        valley_lines: Vec::new(),
        ridge_lines: Vec::new(),
    })
}

/// A straight ridge (an inverted V) through the centre: `z = base + relief − g·s − k·|d|`.
/// No valley lines; one ridge line.
pub fn ridge(a: &AnalyticParams) -> Result<Analytic, TerrainError> {
    let (terrain, fr) = build(a, "ridge", |fr, x, y| {
        let (s, d) = fr.sd(x, y);
        ANALYTIC_BASE_M + a.relief_m - a.floor_slope * s - a.relief_m * d.abs() / fr.half
    })?;
    Ok(Analytic {
        terrain,
        valley_lines: Vec::new(),
        ridge_lines: vec![fr.line(f64::NEG_INFINITY, f64::INFINITY)],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> SyntheticParams {
        SyntheticParams {
            width: 64,
            height: 48,
            iterations: 15,
            ..SyntheticParams::default()
        }
    }

    #[test]
    fn generate_is_deterministic_and_scaled() {
        let p = small();
        let a = generate(&p).unwrap();
        let b = generate(&p).unwrap();
        assert_eq!(a.elevation(), b.elevation());
        let (lo, hi) = a.elevation_range();
        assert!((lo - p.base_elevation_m).abs() < 1e-3);
        assert!((hi - lo - p.relief_m).abs() < 1e-2);
        let c = generate(&SyntheticParams { seed: 8, ..p }).unwrap();
        assert_ne!(a.elevation(), c.elevation());
        assert!(generate(&SyntheticParams { width: 2, ..p }).is_err());
        assert!(
            generate(&SyntheticParams {
                diffusion: 0.5,
                ..p
            })
            .is_err()
        );
    }

    #[test]
    fn eroded_terrain_drains_to_the_edge() {
        // After erosion, Priority-Flood depressions are shallow: filling raises cells by a
        // small fraction of the relief (a network of valleys, not a field of pits).
        let p = small();
        let t = generate(&p).unwrap();
        let g = t.elevation();
        let (w, h) = (g.width(), g.height());
        let z: Vec<f32> = g.data().to_vec();
        let mut order = Vec::new();
        let mut rec = vec![0u32; w * h];
        let mut vis = vec![false; w * h];
        route(&z, w, h, &mut order, &mut rec, &mut vis);
        assert_eq!(order.len(), w * h);
        let mut level = z.clone();
        for &i in &order {
            let i = i as usize;
            let r = rec[i] as usize;
            level[i] = level[i].max(level[r]);
        }
        let raised: f64 = level
            .iter()
            .zip(&z)
            .map(|(a, b)| f64::from(a - b))
            .sum::<f64>()
            / (w * h) as f64;
        assert!(raised < 0.01 * p.relief_m, "mean fill {raised} m");
    }

    #[test]
    fn fbm_is_bounded_and_seeded() {
        for i in 0..200 {
            let v = fbm(3, i as f64 * 1.7, i as f64 * 0.3, 16.0, 5, 0.5);
            assert!((-1.0..=1.0).contains(&v));
        }
        assert_ne!(fbm(1, 5.5, 5.5, 8.0, 3, 0.5), fbm(2, 5.5, 5.5, 8.0, 3, 0.5));
    }

    #[test]
    fn analytic_valley_lines_are_the_cross_section_minima() {
        for az in [0.0, 90.0, 30.0, 225.0] {
            let a = AnalyticParams {
                azimuth_deg: az,
                ..AnalyticParams::default()
            };
            for an in [
                v_valley(&a).unwrap(),
                u_valley(&a).unwrap(),
                saddle(&a).unwrap(),
            ] {
                assert!(!an.valley_lines.is_empty());
                let t = &an.terrain;
                for line in &an.valley_lines {
                    assert!(line.len() > 10);
                    for p in line {
                        assert!(t.contains(p[0], p[1]));
                        // Moving across the valley goes up on both sides.
                        let z0 = t.elevation_at(p[0], p[1]).unwrap();
                        let (vx, vy) = (az.to_radians().cos(), -az.to_radians().sin());
                        for sgn in [-1.0, 1.0] {
                            let (x, y) = (p[0] + sgn * 45.0 * vx, p[1] + sgn * 45.0 * vy);
                            let (w_m, h_m) = t.extent();
                            let inner = |v: f64, e: f64| v > 30.0 && v < e - 30.0;
                            if !(inner(x, w_m)
                                && inner(y, h_m)
                                && inner(p[0], w_m)
                                && inner(p[1], h_m))
                            {
                                continue;
                            }
                            let z = t.elevation_at(x, y).unwrap();
                            assert!(z > z0, "{az} {p:?} {z0} {z}");
                        }
                    }
                }
            }
        }
        let p = plane(&AnalyticParams::default()).unwrap();
        assert!(p.valley_lines.is_empty());
        let r = ridge(&AnalyticParams::default()).unwrap();
        assert_eq!(r.ridge_lines.len(), 1);
        // Azimuth 0: the line is the middle column, and it runs the whole height.
        let v = v_valley(&AnalyticParams::default()).unwrap();
        let l = &v.valley_lines[0];
        assert!(l.iter().all(|q| (q[0] - 64.5 * 30.0).abs() < 1e-9));
        assert!((l[0][1] - 15.0).abs() < 1e-9 && (l[l.len() - 1][1] - 3855.0).abs() < 1e-9);
        assert!(
            v_valley(&AnalyticParams {
                width: 1,
                ..AnalyticParams::default()
            })
            .is_err()
        );
    }
}
