//! Terrain clearance checks shared by the planners (paper Sec. 4.2).
//!
//! The paper interpolates intermediate points between two waypoints and requires each to be at
//! least `H_safe` above the terrain. Here every check samples bilinear terrain
//! ([`Terrain::elevation_at`]) at a spacing of at most [`check_spacing`] (a quarter cell, the
//! spacing of the independent checker in [`crate::metrics::check_flyability`]), so a route that
//! passes these checks at its sample points also passes the checker.
//!
//! A point is valid when it is inside the map, every bilinear corner is valid terrain (not a
//! no-fly `NaN` cell), its altitude is at least terrain + `H_safe` and, when the aircraft has a
//! ceiling above ground, at most terrain + ceiling (and at most its maximum altitude MSL).
//! No-fly zones ([`crate::mission::airspace`]) closed from the ground with no ceiling reach the
//! checks as `NaN` cells; a zone with a floor or a ceiling reaches them as a forbidden altitude
//! band ([`Terrain::band_at`], conservative over the cells of the point's bilinear quad): a
//! point is refused when its altitude is above `floor − H_safe − a` and below
//! `ceiling + H_safe + a` (the safety margin on both sides: under a floor by at least the
//! margin, over a ceiling by at least the margin; `a` = [`smoothing_allowance`], room for the
//! vertical smoothing's arcs), and a chord (consecutive check points, at most a quarter cell apart)
//! when its altitude range meets that widened band at its far end ([`Clearance::check_band`];
//! by [`crate::mission::airspace::Bands`]' construction one end suffices). Cheapest checks
//! come first: bounds, then one terrain lookup, then the comparisons.
//!
//! Between check points the terrain along a straight horizontal chord is piecewise quadratic
//! (bilinear cells), so [`chord_excess`] gives the exact height by which it rises above the line
//! joining its values at the chord's ends: a chord whose end clearances both exceed that excess
//! plus the required margin is clear everywhere, not only at its sample points.
//!
//! Units: metres (workspace frame, altitude MSL).

use crate::plan::Aircraft;
use crate::terrain::Terrain;

/// Why a point or segment is not flyable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Violation {
    /// Outside the workspace extent.
    OffMap,
    /// Over (or next to) a no-fly nodata cell.
    NoFly,
    /// Below terrain + safety margin; `clearance_m` is the actual height above terrain.
    TooLow {
        /// Height above terrain (m).
        clearance_m: f64,
    },
    /// Inside the altitude band (widened by the safety margin) of a no-fly zone with a floor
    /// or a ceiling.
    InZone,
    /// Above the optional ceiling above ground or the maximum altitude MSL.
    AboveCeiling {
        /// Height above terrain (m).
        agl_m: f64,
    },
}

/// How far (m) a straight chord between two check points may dip below the margin: the check
/// points themselves keep it exactly, and this lets endpoints placed at exactly terrain +
/// margin be approached over concave terrain. Half the independent checker's tolerance
/// ([`crate::metrics::CLEARANCE_TOLERANCE_M`]).
pub const CHORD_TOLERANCE_M: f64 = 0.25;

/// The sampling step (m) for clearance checks: a quarter of a cell.
#[inline]
pub fn check_spacing(terrain: &Terrain) -> f64 {
    terrain.cell_size() / 4.0
}

/// Clearance limits of an aircraft: safety margin and optional ceiling above ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearance {
    /// Minimum height above terrain, H_safe (m).
    pub margin_m: f64,
    /// Maximum height above terrain (m), if any.
    pub ceiling_agl_m: Option<f64>,
    /// Maximum altitude MSL (m), if any.
    pub ceiling_msl_m: Option<f64>,
    /// Extra room (m) kept from the band of a no-fly zone with a floor or a ceiling, on top of
    /// the margin ([`Self::check_band`]): room for the vertical smoothing's transition arcs,
    /// which raise a planned profile over crests and valley corners
    /// ([`crate::plan::vertical`]); [`Self::of`] sets [`smoothing_allowance`].
    pub band_extra_m: f64,
}

/// How far (m) the vertical smoothing typically raises a planned profile
/// ([`crate::plan::vertical`]): a push-over cap over a crest turning by at most
/// `Δ = tan climb + tan dive` rises `Δ²/(8·k_down)` above the corner, a pull-up bridge over a
/// valley corner `Δ²/(8·k_up)`; the sum (8.3 m for the default aircraft). The planners keep it
/// from zone bands on top of the margin so that the smoothed route still keeps the margin (the
/// smoother checks that and, where it would not, leaves the planned profile for the checker).
/// 0 for limits that do not give a finite non-negative value.
pub fn smoothing_allowance(aircraft: &Aircraft) -> f64 {
    let l = crate::plan::vertical::VerticalLimits::of(aircraft);
    let d = l.tan_climb + l.tan_dive;
    let a = d * d / (8.0 * l.k_down) + d * d / (8.0 * l.k_up);
    if a.is_finite() && a >= 0.0 { a } else { 0.0 }
}

impl Clearance {
    /// The limits of `aircraft`.
    pub fn of(aircraft: &Aircraft) -> Self {
        Self {
            margin_m: aircraft.safety_margin_m,
            ceiling_agl_m: aircraft.max_agl_m,
            ceiling_msl_m: aircraft.max_msl_m,
            band_extra_m: smoothing_allowance(aircraft),
        }
    }

    /// How far (m) a route is kept from a zone band: the margin plus [`Self::band_extra_m`].
    #[inline]
    pub fn band_margin(&self) -> f64 {
        self.margin_m + self.band_extra_m
    }

    /// Checks one point; returns the terrain elevation under it when valid.
    #[inline]
    pub fn check_point(&self, terrain: &Terrain, x: f64, y: f64, z: f64) -> Result<f64, Violation> {
        if !terrain.contains(x, y) {
            return Err(Violation::OffMap);
        }
        let g = terrain.elevation_at(x, y).ok_or(Violation::NoFly)?;
        self.check_altitude(g, z)?;
        self.check_band(terrain, x, y, z, z)?;
        Ok(g)
    }

    /// Checks the altitudes between `z0` and `z1` at `(x, y)` against the forbidden band of
    /// the no-fly zones with a floor or a ceiling there ([`Terrain::band_at`]), widened on both
    /// sides by [`Self::band_margin`] (`m`: the safety margin plus the smoothing allowance):
    /// refused when the range `[min, max]` of the two meets `(lo − m, hi + m)` (a hair of
    /// tolerance lets a point exactly at `hi + m` or `lo − m` pass). With `z0 == z1` a point test; with the altitudes
    /// at the two ends of a chord at most a quarter cell long ending at `(x, y)`, a test of
    /// the whole chord (see [`crate::mission::airspace::Bands`]).
    #[inline]
    pub fn check_band(
        &self,
        terrain: &Terrain,
        x: f64,
        y: f64,
        z0: f64,
        z1: f64,
    ) -> Result<(), Violation> {
        if let Some((lo, hi)) = terrain.band_at(x, y) {
            let (a, b) = (z0.min(z1), z0.max(z1));
            let m = self.band_margin();
            if b - 1e-6 > lo - m && a + 1e-6 < hi + m {
                return Err(Violation::InZone);
            }
        }
        Ok(())
    }

    /// Checks an altitude `z` against terrain elevation `ground` (both m MSL).
    #[inline]
    pub fn check_altitude(&self, ground: f64, z: f64) -> Result<(), Violation> {
        // A hair of tolerance so that endpoints placed exactly at terrain + margin are valid.
        if z + 1e-6 < ground + self.margin_m {
            return Err(Violation::TooLow {
                clearance_m: z - ground,
            });
        }
        if let Some(c) = self.ceiling_agl_m {
            if z - 1e-6 > ground + c {
                return Err(Violation::AboveCeiling { agl_m: z - ground });
            }
        }
        if let Some(c) = self.ceiling_msl_m {
            if z - 1e-6 > c {
                return Err(Violation::AboveCeiling { agl_m: z - ground });
            }
        }
        Ok(())
    }

    /// Checks the polyline through `points` (`(x, y, z)`, straight chords between them)
    /// against the forbidden bands of the zones with a floor or a ceiling only
    /// ([`Self::check_band`] on pieces of every chord at most [`check_spacing`] long, so the
    /// whole polyline is covered, not only its points). `Ok` at once without such zones.
    pub fn check_band_polyline(
        &self,
        terrain: &Terrain,
        points: &[[f64; 3]],
    ) -> Result<(), Violation> {
        if terrain.bands().is_none() {
            return Ok(());
        }
        let step = check_spacing(terrain);
        if let Some(p) = points.first() {
            self.check_band(terrain, p[0], p[1], p[2], p[2])?;
        }
        for w in points.windows(2) {
            let (a, b) = (w[0], w[1]);
            let d = (b[0] - a[0]).hypot(b[1] - a[1]);
            let n = ((d / step).ceil() as usize).max(1);
            let mut z_prev = a[2];
            for k in 1..=n {
                let t = k as f64 / n as f64;
                let z = a[2] + t * (b[2] - a[2]);
                let (x, y) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
                self.check_band(terrain, x, y, z_prev, z)?;
                z_prev = z;
            }
        }
        Ok(())
    }

    /// Checks the straight 3D segment `a`→`b` at points at most `step` apart (both ends
    /// included). Returns the smallest clearance above terrain when valid.
    pub fn check_segment(
        &self,
        terrain: &Terrain,
        a: [f64; 3],
        b: [f64; 3],
        step: f64,
    ) -> Result<f64, Violation> {
        let d = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = ((d / step.max(1e-9)).ceil() as usize).max(1);
        // Ends first (cheapest to reject), then the interior.
        let mut min_c = f64::INFINITY;
        for k in [n, 0].into_iter().chain(1..n) {
            let t = k as f64 / n as f64;
            let p = [
                a[0] + t * (b[0] - a[0]),
                a[1] + t * (b[1] - a[1]),
                a[2] + t * (b[2] - a[2]),
            ];
            let g = self.check_point(terrain, p[0], p[1], p[2])?;
            if k > 0 {
                // The chord from the previous check point (its altitude range).
                let z_prev = a[2] + (k - 1) as f64 / n as f64 * (b[2] - a[2]);
                self.check_band(terrain, p[0], p[1], z_prev, p[2])?;
            }
            min_c = min_c.min(p[2] - g);
        }
        Ok(min_c)
    }

    /// Checks a polyline of 3D points (consecutive segments with [`Self::check_segment`]).
    pub fn check_polyline(
        &self,
        terrain: &Terrain,
        points: &[[f64; 3]],
        step: f64,
    ) -> Result<f64, Violation> {
        let mut min_c = f64::INFINITY;
        if let [p] = points {
            let g = self.check_point(terrain, p[0], p[1], p[2])?;
            return Ok(p[2] - g);
        }
        for w in points.windows(2) {
            min_c = min_c.min(self.check_segment(terrain, w[0], w[1], step)?);
        }
        Ok(min_c)
    }
}

/// Largest height (m) by which the bilinear terrain rises above the straight line joining its
/// values at the ends of the horizontal segment `p` → `q` (workspace metres): with
/// `f(t) = terrain.elevation_at(p + t (q - p))`, the maximum over `t ∈ [0, 1]` of
/// `f(t) - [(1 - t) f(0) + t f(1)]`, clamped at 0. `None` if any part of the segment is off the
/// map or touches a bilinear cell with a no-fly (`NaN`) corner, consistent with
/// [`Terrain::elevation_at`].
///
/// Exact up to rounding: the segment is split where it crosses the lines through cell centres
/// (integer fractional cell coordinates, which include the clamp lines of the half-cell border);
/// on each piece `f` is a quadratic with constant second derivative
/// `2 · twist · (du/dt) · (dv/dt)`, so its maximum above the chord is found in closed form at the
/// piece's ends or its stationary point. Allocation-free: the crossings are walked in order, so
/// a quarter-cell segment costs one to three pieces and long segments are handled too.
#[inline]
pub fn chord_excess(terrain: &Terrain, p: (f64, f64), q: (f64, f64)) -> Option<f64> {
    // The extent is a rectangle (convex), so both ends inside => the whole segment is inside.
    // NaN or infinite coordinates fail `contains`.
    if !terrain.contains(p.0, p.1) || !terrain.contains(q.0, q.1) {
        return None;
    }
    let f0 = terrain.elevation_at(p.0, p.1)?;
    let f1 = terrain.elevation_at(q.0, q.1)?;
    let (u0, v0) = terrain.to_cell(p.0, p.1);
    let (u1, v1) = terrain.to_cell(q.0, q.1);
    let (du, dv) = (u1 - u0, v1 - v0);
    if du == 0.0 && dv == 0.0 {
        return Some(0.0);
    }
    let w = terrain.width();
    let h = terrain.height();
    let (umax, vmax) = ((w - 1) as f64, (h - 1) as f64);
    let data = terrain.elevation().data();
    let df = f1 - f0;

    // Next integer crossing of a coordinate moving from `c0` at rate `d` (per unit t): the
    // integer `k` and the step direction; `t = (k - c0) / d` is recomputed from scratch at each
    // step so that long segments do not accumulate error.
    let first = |c0: f64, d: f64| -> (f64, f64) {
        if d > 0.0 {
            (c0.floor() + 1.0, 1.0)
        } else if d < 0.0 {
            (c0.ceil() - 1.0, -1.0)
        } else {
            (0.0, 0.0)
        }
    };
    let t_of = |k: f64, c0: f64, d: f64| -> f64 {
        if d == 0.0 {
            f64::INFINITY
        } else {
            (k - c0) / d
        }
    };
    let (mut ku, su) = first(u0, du);
    let (mut kv, sv) = first(v0, dv);
    let mut tu = t_of(ku, u0, du);
    let mut tv = t_of(kv, v0, dv);

    let mut best = 0.0_f64;
    let mut ta = 0.0_f64;
    // Each step passes at least one integer crossing (strictly increasing `t`; at most w + h of
    // them inside the map), so the walk ends at t = 1.
    loop {
        let tb = tu.min(tv).min(1.0);
        if tb > ta {
            // The piece [ta, tb] lies in one bilinear cell; find it from the midpoint.
            let tm = 0.5 * (ta + tb);
            let um = (u0 + tm * du).clamp(0.0, umax);
            let vm = (v0 + tm * dv).clamp(0.0, vmax);
            let c0 = (um as usize).min(w - 2);
            let r0 = (vm as usize).min(h - 2);
            let i = r0 * w + c0;
            let (a, b, c, e) = (
                f64::from(data[i]),
                f64::from(data[i + 1]),
                f64::from(data[i + w]),
                f64::from(data[i + w + 1]),
            );
            if !(a.is_finite() && b.is_finite() && c.is_finite() && e.is_finite()) {
                return None;
            }
            let (cf, rf) = (c0 as f64, r0 as f64);
            let local = |t: f64| -> (f64, f64) {
                (
                    ((u0 + t * du).clamp(0.0, umax) - cf).clamp(0.0, 1.0),
                    ((v0 + t * dv).clamp(0.0, vmax) - rf).clamp(0.0, 1.0),
                )
            };
            let bil = |tx: f64, ty: f64| -> f64 {
                (1.0 - ty) * ((1.0 - tx) * a + tx * b) + ty * ((1.0 - tx) * c + tx * e)
            };
            let (xa, ya) = local(ta);
            let (xb, yb) = local(tb);
            let ga = bil(xa, ya) - (f0 + ta * df);
            let gb = bil(xb, yb) - (f0 + tb * df);
            best = best.max(ga).max(gb);
            // In the piece parameter s ∈ [0, 1]: g(s) = ga (1 - s) + gb s + k s (1 - s).
            let k = -(a - b - c + e) * (xb - xa) * (yb - ya);
            if k > 0.0 {
                let s = 0.5 + (gb - ga) / (2.0 * k);
                if s > 0.0 && s < 1.0 {
                    best = best.max(ga + (gb - ga) * s + k * s * (1.0 - s));
                }
            }
        }
        if tb >= 1.0 {
            break;
        }
        if tu <= tb {
            ku += su;
            tu = t_of(ku, u0, du);
        }
        if tv <= tb {
            kv += sv;
            tv = t_of(kv, v0, dv);
        }
        ta = tb;
    }
    Some(best)
}

/// Cheap upper bounds of [`chord_excess`] for short chords, per cell: `S · d / 2` with `S` the
/// largest terrain gradient of the bilinear cells near the cell and `d` the longest chord
/// allowed (the terrain along a chord of length `d` rises above the chord by at most `S · d / 2`).
/// Planners test it first and compute the exact excess only when a chord's end clearances are
/// within the bound of the margin.
///
/// The bounds are stored in one byte per cell, on a logarithmic scale rounded **up**: code `q`
/// stands for `STEP · (2^(q/16) − 1)` metres ([`ChordBound::STEP_M`] = 1/64 m; steps of
/// 4.4 %, up to ≈ 920 m; the last code, infinite, beyond, next to no-fly cells and off the map). A
/// larger bound only sends more chords to the exact test, whose answer is the same, so
/// planning results do not depend on the rounding.
#[derive(Debug, Clone)]
pub struct ChordBound {
    width: usize,
    height: usize,
    cell: f64,
    /// Code per cell (see above).
    bound: Vec<u8>,
    /// The value (m) of every code.
    table: [f64; 256],
}

impl ChordBound {
    /// The scale's first step (m): 1/64 m.
    pub const STEP_M: f64 = 1.0 / 64.0;
    /// Codes per doubling of `1 + bound / STEP`.
    const PER_OCTAVE: f64 = 16.0;
    /// The code read as an infinite bound.
    const INF: u8 = u8::MAX;

    fn table() -> [f64; 256] {
        let mut t = [f64::INFINITY; 256];
        for (q, v) in t.iter_mut().enumerate().take(usize::from(Self::INF)) {
            *v = Self::STEP_M * ((q as f64 / Self::PER_OCTAVE).exp2() - 1.0);
        }
        t
    }

    /// The smallest code whose value is at least `b` (m); [`ChordBound::INF`] when infinite,
    /// NaN or beyond the scale.
    fn encode(table: &[f64; 256], b: f32) -> u8 {
        let b = f64::from(b);
        if b.is_nan() || b > table[usize::from(Self::INF) - 1] {
            return Self::INF;
        }
        let mut q = (Self::PER_OCTAVE * (1.0 + b.max(0.0) / Self::STEP_M).log2())
            .ceil()
            .clamp(0.0, f64::from(Self::INF) - 1.0) as usize;
        // The logarithm's rounding: step to the exact smallest code (a step at most).
        while q > 0 && table[q - 1] >= b {
            q -= 1;
        }
        while table[q] < b {
            q += 1;
        }
        q as u8
    }

    /// Bounds for chords of length at most `max_chord_m`, itself at most half a cell, that have
    /// an end in the cell.
    pub fn new(terrain: &Terrain, max_chord_m: f64) -> Self {
        let (w, h) = (terrain.width(), terrain.height());
        let cell = terrain.cell_size();
        let z = terrain.elevation().data();
        // Gradient bound per bilinear quad (between centres (c, r) and (c + 1, r + 1)), one
        // row of quads at a time: a cell's bound reads the quad rows r − 1 and r only, so two
        // rows are kept (not a second whole grid).
        let (qw, qh) = (w.saturating_sub(1).max(1), h.saturating_sub(1).max(1));
        let quad_row = |r: usize, out: &mut [f32]| {
            out.iter_mut().for_each(|q| *q = f32::INFINITY);
            if w >= 2 && h >= 2 {
                for (c, q) in out.iter_mut().enumerate() {
                    let i = r * w + c;
                    let (a, b, d, e) = (z[i], z[i + 1], z[i + w], z[i + w + 1]);
                    let gu = (b - a).abs().max((e - d).abs());
                    let gv = (d - a).abs().max((e - b).abs());
                    let g = gu.hypot(gv) / cell as f32;
                    if g.is_finite() {
                        *q = g;
                    }
                }
            }
        };
        // A point of cell (c, r) lies within half a cell of its centre, so a chord of at most
        // half a cell from it stays within one cell of the centre: quads c-1..=c, r-1..=r.
        let half = (0.5 * max_chord_m.min(0.5 * cell)) as f32;
        let table = Self::table();
        let mut bound = vec![Self::INF; w * h];
        let (mut prev, mut cur) = (vec![f32::INFINITY; qw], vec![f32::INFINITY; qw]);
        quad_row(0, &mut cur);
        let mut have = 0usize; // quad row held in `cur`
        for r in 0..h {
            // Rows r − 1 and r of quads (clamped to the last one), as the bound reads them.
            let want = r.min(qh - 1);
            if want != have {
                std::mem::swap(&mut prev, &mut cur);
                quad_row(want, &mut cur);
                have = want;
            }
            for c in 0..w {
                let mut s = 0f32;
                for qr in r.saturating_sub(1)..=want {
                    let row = if qr == have { &cur } else { &prev };
                    for &q in &row[c.saturating_sub(1)..=c.min(qw - 1)] {
                        s = s.max(q);
                    }
                }
                bound[r * w + c] = Self::encode(&table, s * half);
            }
        }
        Self {
            width: w,
            height: h,
            cell,
            bound,
            table,
        }
    }

    /// The bound (m) for chords with an end at `(x, y)`; infinite off the map.
    #[inline]
    pub fn at(&self, x: f64, y: f64) -> f64 {
        if !(x >= 0.0 && y >= 0.0) {
            return f64::INFINITY;
        }
        let c = (x / self.cell) as usize;
        let r = (self.height as f64 - y / self.cell).floor();
        if r < 0.0 || c > self.width {
            return f64::INFINITY;
        }
        let r = (r as usize).min(self.height - 1);
        self.table[usize::from(self.bound[r * self.width + c.min(self.width - 1)])]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64 step, for seeded pseudo-random terrain and segments.
    fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn unit(state: &mut u64) -> f64 {
        *state = mix(*state);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Reference maximum of the bump by 2000-point dense sampling, refined by Lipschitz
    /// branch-and-bound (built on `elevation_at` only), so that it is within `tol` below the
    /// true maximum and never above it.
    fn reference_excess(t: &Terrain, p: (f64, f64), q: (f64, f64), tol: f64) -> Option<f64> {
        let f0 = t.elevation_at(p.0, p.1)?;
        let f1 = t.elevation_at(q.0, q.1)?;
        let g = |s: f64| {
            t.elevation_at(p.0 + s * (q.0 - p.0), p.1 + s * (q.1 - p.1))
                .map(|z| z - (f0 + s * (f1 - f0)))
        };
        let (lo, hi) = t.elevation_range();
        let len_cells = ((q.0 - p.0).abs() + (q.1 - p.1).abs()) / t.cell_size();
        let lip = 2.0 * (hi - lo) * len_cells;
        let n = 2000;
        let mut best = 0.0_f64;
        let mut stack = Vec::new();
        let mut prev = (0.0, g(0.0)?);
        for k in 1..=n {
            let s = k as f64 / n as f64;
            let cur = (s, g(s)?);
            best = best.max(cur.1);
            stack.push((prev, cur));
            prev = cur;
        }
        while let Some(((a, ga), (b, gb))) = stack.pop() {
            if 0.5 * (ga + gb) + 0.5 * lip * (b - a) <= best + tol {
                continue;
            }
            let m = 0.5 * (a + b);
            let gm = g(m)?;
            best = best.max(gm);
            stack.push(((a, ga), (m, gm)));
            stack.push(((m, gm), (b, gb)));
        }
        Some(best)
    }

    fn rough_terrain(seed: u64) -> Terrain {
        let cell = 10.0;
        Terrain::from_fn(23, 17, cell, "rough", move |x, y| {
            let c = (x / cell - 0.5).round() as u64;
            let r = (y / cell - 0.5).round() as u64;
            100.0 * (mix(seed ^ (c << 32) ^ r) >> 11) as f64 / (1u64 << 53) as f64
        })
        .unwrap()
    }

    #[test]
    fn chord_excess_matches_refined_dense_sampling() {
        for seed in 0..3u64 {
            let t = rough_terrain(seed);
            let (w, h) = t.extent();
            let cell = t.cell_size();
            let mut st = seed.wrapping_mul(7919) + 1;
            let mut tested = 0;
            while tested < 400 {
                let p = (unit(&mut st) * w, unit(&mut st) * h);
                let len = cell * 0.01 * 500f64.powf(unit(&mut st));
                let a = unit(&mut st) * std::f64::consts::TAU;
                let q = (p.0 + len * a.sin(), p.1 + len * a.cos());
                if !t.contains(q.0, q.1) {
                    assert_eq!(chord_excess(&t, p, q), None);
                    continue;
                }
                tested += 1;
                let want = reference_excess(&t, p, q, 5e-5).unwrap();
                let got = chord_excess(&t, p, q).unwrap();
                assert!(
                    got >= want - 1e-9 && got <= want + 1e-4,
                    "{p:?} -> {q:?}: got {got}, reference {want}"
                );
            }
        }
    }

    #[test]
    fn chord_excess_on_grid_lines_and_in_the_border() {
        let t = rough_terrain(42);
        let (w, h) = t.extent();
        let cell = t.cell_size();
        let segs = [
            // Along a line of cell centres, from centre to centre and beyond.
            (
                (5.0 * cell + 5.0, 3.0 * cell + 5.0),
                (9.0 * cell + 5.0, 3.0 * cell + 5.0),
            ),
            (
                (5.0 * cell + 5.0, 2.0 * cell),
                (5.0 * cell + 5.0, 8.0 * cell),
            ),
            // Exact diagonals through cell centres.
            (
                (2.0 * cell + 5.0, 2.0 * cell + 5.0),
                (6.0 * cell + 5.0, 6.0 * cell + 5.0),
            ),
            // In the clamped half-cell border, crossing the clamp lines and the corner.
            ((0.0, 0.0), (3.0 * cell, 2.0)),
            ((0.0, 0.0), (0.0, h)),
            ((w, h), (w - 2.5 * cell, h - 0.3 * cell)),
            ((0.0, 2.0), (w, 3.0)),
            ((1.0, 1.0), (w - 1.0, h - 1.0)),
        ];
        for (p, q) in segs {
            for (a, b) in [(p, q), (q, p)] {
                let want = reference_excess(&t, a, b, 5e-5).unwrap();
                let got = chord_excess(&t, a, b).unwrap();
                assert!(
                    got >= want - 1e-9 && got <= want + 1e-4,
                    "{a:?} -> {b:?}: got {got}, reference {want}"
                );
            }
        }
    }

    #[test]
    fn chord_excess_analytic_ridge_and_spike() {
        let cell = 10.0;
        let hgt = 80.0;
        // Knife-edge ridge along the line of cell centres of column 10 (x = 105 m).
        let ridge = Terrain::from_fn(20, 12, cell, "ridge", |x, _| {
            if (x - 105.0).abs() < 1.0 { hgt } else { 0.0 }
        })
        .unwrap();
        // Symmetric quarter-cell crossing: ends at 0.875 H, peak H.
        let e = chord_excess(&ridge, (103.75, 55.0), (106.25, 55.0)).unwrap();
        assert!((e - 0.125 * hgt).abs() < 1e-9, "{e}");
        // Asymmetric, oblique: u from 9.8 to 10.05; the peak at 80 % of the way.
        let e = chord_excess(&ridge, (103.0, 51.0), (105.5, 52.3)).unwrap();
        assert!((e - 0.08 * hgt).abs() < 1e-9, "{e}");
        // Along the ridge crest: no excess.
        let e = chord_excess(&ridge, (105.0, 20.0), (105.0, 90.0)).unwrap();
        assert!(e.abs() < 1e-9, "{e}");

        // A single spike at the centre of cell (col 10, row 5): in the bilinear cell with
        // corners (9..10, 5..6) it is corner (10, 5), f = H tx (1 - ty); along the diagonal
        // tx = ty = s, f = H s (1 - s), and s ∈ [3/8, 5/8] has excess H / 64 (interior max).
        let spike = Terrain::from_fn(20, 12, cell, "spike", |x, y| {
            if (x - 105.0).abs() < 1.0 && (y - 65.0).abs() < 1.0 {
                hgt
            } else {
                0.0
            }
        })
        .unwrap();
        // Node (9, 5) is at x = 95, y = 65; rows grow southward.
        let at = |s: f64| (95.0 + s * cell, 65.0 - s * cell);
        let e = chord_excess(&spike, at(0.375), at(0.625)).unwrap();
        assert!((e - hgt / 64.0).abs() < 1e-9, "{e}");
    }

    #[test]
    fn chord_excess_flat_planar_off_map_nofly_and_degenerate() {
        let flat = Terrain::from_fn(10, 8, 10.0, "flat", |_, _| 250.0).unwrap();
        let plane =
            Terrain::from_fn(10, 8, 10.0, "plane", |x, y| 100.0 + 0.5 * x - 0.25 * y).unwrap();
        for t in [&flat, &plane] {
            // Inside the hull of the cell centres (the clamped border is flat, not planar).
            for (p, q) in [
                ((5.0, 5.0), (95.0, 75.0)),
                ((12.3, 45.6), (14.8, 46.1)),
                ((5.0, 75.0), (95.0, 5.0)),
                ((20.0, 10.0), (20.0, 70.0)),
            ] {
                let e = chord_excess(t, p, q).unwrap();
                assert!((0.0..1e-6).contains(&e), "{} {e}", t.name);
            }
        }
        assert_eq!(chord_excess(&flat, (50.0, 40.0), (50.0, 40.0)), Some(0.0));
        assert_eq!(chord_excess(&flat, (50.0, 40.0), (101.0, 40.0)), None);
        assert_eq!(chord_excess(&flat, (-0.1, 40.0), (5.0, 40.0)), None);
        assert_eq!(chord_excess(&flat, (f64::NAN, 40.0), (5.0, 40.0)), None);
        assert_eq!(
            chord_excess(&flat, (5.0, 40.0), (f64::INFINITY, 40.0)),
            None
        );

        // No-fly cell at (col 5, row 3), centre (55, 45).
        let holed = Terrain::from_fn(10, 8, 10.0, "holed", |x, y| {
            if (x - 55.0).abs() < 1.0 && (y - 45.0).abs() < 1.0 {
                f64::NAN
            } else {
                10.0
            }
        })
        .unwrap();
        // Crossing the bilinear cells around the hole (but not its centre) → None.
        assert_eq!(chord_excess(&holed, (20.0, 38.0), (80.0, 38.0)), None);
        assert_eq!(chord_excess(&holed, (46.0, 52.0), (47.0, 53.0)), None);
        // Ending on the centre lines that bound the hole's bilinear cells (x = 45 and 65 m):
        // like `elevation_at`, a point on a centre line uses the cell on its east side.
        assert_eq!(chord_excess(&holed, (30.0, 40.0), (44.99, 40.0)), Some(0.0));
        assert_eq!(chord_excess(&holed, (30.0, 40.0), (45.0, 40.0)), None);
        assert_eq!(chord_excess(&holed, (80.0, 40.0), (65.0, 40.0)), Some(0.0));
        assert_eq!(chord_excess(&holed, (80.0, 40.0), (64.99, 40.0)), None);
        // Clear of them.
        assert_eq!(chord_excess(&holed, (10.0, 20.0), (90.0, 20.0)), Some(0.0));
        for (p, q) in [((20.0, 38.0), (80.0, 38.0)), ((46.0, 52.0), (47.0, 53.0))] {
            assert_eq!(reference_excess(&holed, p, q, 1e-7), None);
        }
    }

    #[test]
    fn segment_checks_find_a_ridge_and_the_map_edge() {
        // A 100 m ridge at x = 500 m on flat 0 m terrain.
        let t = Terrain::from_fn(100, 20, 10.0, "ridge", |x, _| {
            if (x - 505.0).abs() < 6.0 { 100.0 } else { 0.0 }
        })
        .unwrap();
        let c = Clearance {
            margin_m: 50.0,
            ceiling_agl_m: None,
            ceiling_msl_m: None,
            band_extra_m: 0.0,
        };
        let s = check_spacing(&t);
        assert!(
            c.check_segment(&t, [100.0, 100.0, 60.0], [900.0, 100.0, 60.0], s)
                .is_err()
        );
        let ok = c
            .check_segment(&t, [100.0, 100.0, 160.0], [900.0, 100.0, 160.0], s)
            .unwrap();
        assert!((ok - 60.0).abs() < 1e-6, "{ok}");
        assert_eq!(
            c.check_segment(&t, [100.0, 100.0, 160.0], [1200.0, 100.0, 160.0], s),
            Err(Violation::OffMap)
        );
        let ceiling = Clearance {
            margin_m: 50.0,
            ceiling_agl_m: Some(80.0),
            ceiling_msl_m: None,
            band_extra_m: 0.0,
        };
        assert!(matches!(
            ceiling.check_point(&t, 100.0, 100.0, 100.0),
            Err(Violation::AboveCeiling { .. })
        ));
    }

    #[test]
    fn chord_bound_is_never_below_the_exact_excess() {
        let t = Terrain::from_fn(40, 30, 30.0, "rough", |x, y| {
            let k = ((x * 0.37).sin() * (y * 0.29).cos() * 1e4).fract();
            200.0 * k.abs() + 0.3 * x
        })
        .unwrap();
        let d = check_spacing(&t);
        let b = ChordBound::new(&t, d);
        let mut seed = 3u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut tight = 0;
        for _ in 0..5000 {
            let p = (rnd() * 1200.0, rnd() * 900.0);
            let a = rnd() * std::f64::consts::TAU;
            let q = (p.0 + d * a.sin(), p.1 + d * a.cos());
            let Some(e) = chord_excess(&t, p, q) else {
                continue;
            };
            assert!(
                b.at(p.0, p.1) >= e && b.at(q.0, q.1) >= e,
                "{p:?} {q:?} {e}"
            );
            if e > 0.25 * b.at(q.0, q.1) {
                tight += 1;
            }
        }
        // Not uselessly loose either.
        assert!(tight > 50, "{tight}");
        assert!(b.at(-1.0, 5.0).is_infinite());
    }

    #[test]
    fn chord_bound_codes_round_up_by_at_most_one_step() {
        let t = ChordBound::table();
        let mut state = 7u64;
        for k in 0..20_000 {
            let b = if k < 10 {
                [
                    0.0,
                    1e-9,
                    0.015,
                    0.0157,
                    1.0,
                    100.0,
                    919.0,
                    921.0,
                    1e6,
                    f32::MAX,
                ][k]
            } else {
                (10f64.powf(unit(&mut state) * 6.0 - 3.0)) as f32
            };
            let q = ChordBound::encode(&t, b);
            let v = t[usize::from(q)];
            assert!(v >= f64::from(b), "{b} -> {q} = {v}");
            if q != ChordBound::INF && q > 0 {
                assert!(
                    t[usize::from(q) - 1] < f64::from(b),
                    "{b}: code {q} not the smallest"
                );
            }
            if f64::from(b) < 900.0 {
                assert!(v <= f64::from(b) * 1.045 + ChordBound::STEP_M, "{b} -> {v}");
            }
        }
        assert_eq!(ChordBound::encode(&t, f32::NAN), ChordBound::INF);
        assert_eq!(ChordBound::encode(&t, f32::INFINITY), ChordBound::INF);
        assert_eq!(t[0], 0.0);
    }

    #[test]
    fn chord_bound_rows_equal_the_whole_quad_grid() {
        // The two-row pass against the whole quad grid it replaced, with voids and 1-wide maps.
        for (w, h) in [(23, 17), (2, 5), (6, 2), (2, 2)] {
            let mut t = Terrain::from_fn(w, h, 10.0, "q", |x, y| {
                (x * 0.11).sin() * 30.0 + (y * 0.07).cos() * 20.0
            })
            .unwrap();
            if w > 5 && h > 5 {
                *t.elevation_mut().at_mut(4, 3) = f32::NAN;
                *t.elevation_mut().at_mut(w - 1, h - 1) = f32::NAN;
            }
            let z = t.elevation().data();
            let (qw, qh) = (w.saturating_sub(1).max(1), h.saturating_sub(1).max(1));
            let mut quad = vec![f32::INFINITY; qw * qh];
            if w >= 2 && h >= 2 {
                for r in 0..qh {
                    for c in 0..qw {
                        let i = r * w + c;
                        let (a, b, d, e) = (z[i], z[i + 1], z[i + w], z[i + w + 1]);
                        let g = (b - a)
                            .abs()
                            .max((e - d).abs())
                            .hypot((d - a).abs().max((e - b).abs()))
                            / 10.0f32;
                        if g.is_finite() {
                            quad[r * qw + c] = g;
                        }
                    }
                }
            }
            let half = (0.5 * 4.0f64.min(5.0)) as f32;
            let b = ChordBound::new(&t, 4.0);
            for r in 0..h {
                for c in 0..w {
                    let mut s = 0f32;
                    for qr in r.saturating_sub(1)..=r.min(qh - 1) {
                        for qc in c.saturating_sub(1)..=c.min(qw - 1) {
                            s = s.max(quad[qr * qw + qc]);
                        }
                    }
                    // The stored bound is the whole-grid one rounded up to the next step.
                    assert_eq!(
                        b.bound[r * w + c],
                        ChordBound::encode(&b.table, s * half),
                        "{w}x{h} ({c},{r})"
                    );
                    let at = b.at((c as f64 + 0.5) * 10.0, (h - r) as f64 * 10.0 - 5.0);
                    let exact = f64::from(s * half);
                    assert!(
                        at >= exact
                            && (at <= exact * 1.045 + ChordBound::STEP_M || at.is_infinite()),
                        "{at} vs {exact}"
                    );
                }
            }
        }
    }
}
