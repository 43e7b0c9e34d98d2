//! Obstruction valley detector (paper Sec. 3.3, Eq. 7–9).
//!
//! # Method
//! A point `q` at altitude `z` flying with heading ψ (compass, direction `(sin ψ, cos ψ)`) is a
//! valley point for ψ when the terrain rises above `z` on **both** sides: probing the lateral
//! points `q_L = q + d·(−cos ψ, sin ψ)` and `q_R = q + d·(cos ψ, −sin ψ)` (perpendicular to the
//! heading, Eq. 7–8) at `d = step, 2·step, …, ≤ radius`, each side is obstructed when some probe
//! has terrain elevation `E > z` (Eq. 9: `H_qL < E_qL ∧ H_qR < E_qR`, with `H = z` since the
//! lateral points are level with `q`). Elevations are bilinear; probes beyond the map end that
//! side (the edge does not obstruct) and probes over no-fly cells are skipped.
//! [`obstructed_both_sides`] is this single-heading test, for planners (a node's own heading).
//!
//! # The valley map
//! For the map, `q` is each cell centre at `terrain + clearance_m` and a set of `headings`
//! evenly spaced over 360° is tested; the cell is a valley cell when **any** heading is
//! obstructed on both sides. ψ and ψ + 180° probe the same lateral axis (left and right swap),
//! so 8 headings give 4 distinct lateral axes (E–W, N–S and the two diagonals); the code tests
//! each distinct axis once. Odd counts give as many axes as headings.
//!
//! Faithful Eq. 9 marks a whole band of the valley floor and lower flanks (every point from
//! which both walls rise above it), not a line. To make it usable as valley *points* we add one
//! documented refinement, on by default (`lateral_minimum`): along the tested axis the cell must
//! be a local minimum of the terrain (`z(q) ≤ z(q + u)` and `z(q) < z(q − u)` one cell away, `u`
//! the axis step; the asymmetry keeps one of two equal cells), i.e. `q` is the bottom of the
//! cross-section that obstructs. Turn it off for the literal band. `clearance_m` acts as the
//! minimum depth: the walls must rise more than the clearance above the floor.
//!
//! Score = the smaller of the two sides' largest rise above `z` (m), maximised over the axes.
//! Cost O(n · axes · radius/step) in the worst case, far less with `lateral_minimum` (the cheap
//! minimum test runs first). Rows in parallel (rayon), deterministic.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use super::ValleyError;
use super::detect::{Detection, par_rows};
use crate::grid::Grid;
use crate::progress::Progress;
use crate::terrain::Terrain;

/// Most probes per side of a cross-section (`radius_m / step_m`).
pub const MAX_PROBES: usize = 10_000;
/// Finest probe step as a fraction of the cell size.
pub const MAX_PROBES_PER_CELL: f64 = 16.0;

/// Parameters of the obstruction detector.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ObstructionParams {
    /// Height of `q` above the terrain for the map (m, ≥ 0): the walls must rise above it.
    pub clearance_m: f64,
    /// Largest lateral probe distance (m, > 0, at most the larger map side).
    pub radius_m: f64,
    /// Probe spacing (m, > 0); `None` = the cell size.
    pub step_m: Option<f64>,
    /// Headings tested per cell for the map, evenly spaced over 360° (≥ 1).
    pub headings: usize,
    /// Require `q` to be the lowest point of the tested cross-section (see module docs).
    pub lateral_minimum: bool,
}

impl Default for ObstructionParams {
    fn default() -> Self {
        Self {
            clearance_m: 100.0,
            radius_m: 1000.0,
            step_m: None,
            headings: 8,
            lateral_minimum: true,
        }
    }
}

impl ObstructionParams {
    /// Checks the ranges that do not depend on a map.
    pub fn validate(&self) -> Result<(), ValleyError> {
        let bad = |m: String| Err(ValleyError::InvalidParameter(m));
        if !(self.clearance_m.is_finite() && self.clearance_m >= 0.0) {
            return bad(format!(
                "obstruction clearance must be >= 0 m, got {}",
                self.clearance_m
            ));
        }
        if !(self.radius_m.is_finite() && self.radius_m > 0.0) {
            return bad(format!(
                "obstruction probe radius must be > 0 m, got {}",
                self.radius_m
            ));
        }
        if let Some(s) = self.step_m {
            if !(s.is_finite() && s > 0.0 && s <= self.radius_m) {
                return bad(format!(
                    "obstruction probe step must be > 0 m and at most the radius ({} m), got {s}",
                    self.radius_m
                ));
            }
            if self.radius_m / s > MAX_PROBES as f64 {
                return bad(format!(
                    "obstruction probe step {s} m gives {:.0} probes per side over the {} m \
                     radius, beyond the limit of {MAX_PROBES}; use a step of at least {} m",
                    self.radius_m / s,
                    self.radius_m,
                    self.radius_m / MAX_PROBES as f64
                ));
            }
        }
        if self.headings == 0 {
            return bad("obstruction needs at least one heading, got 0".into());
        }
        if self.headings > 360 {
            return bad(format!(
                "obstruction headings must be at most 360, got {}",
                self.headings
            ));
        }
        Ok(())
    }

    /// Checks the parameters against a workspace (radius not larger than the map, probes not
    /// much finer than the cells, whose bilinear surface has nothing finer to show).
    pub fn validate_for(&self, terrain: &Terrain) -> Result<(), ValleyError> {
        self.validate()?;
        let cs = terrain.cell_size();
        if let Some(s) = self.step_m {
            if s < cs / MAX_PROBES_PER_CELL {
                return Err(ValleyError::InvalidParameter(format!(
                    "obstruction probe step {s} m is finer than 1/{MAX_PROBES_PER_CELL} of the \
                     {cs} m cells; use a step of at least {} m",
                    cs / MAX_PROBES_PER_CELL
                )));
            }
        }
        let (wm, hm) = terrain.extent();
        if self.radius_m > wm.max(hm) {
            return Err(ValleyError::InvalidParameter(format!(
                "obstruction probe radius {} m is larger than the map ({:.0} m x {:.0} m)",
                self.radius_m, wm, hm
            )));
        }
        Ok(())
    }

    fn step(&self, terrain: &Terrain) -> f64 {
        self.step_m.unwrap_or(terrain.cell_size())
    }
}

/// The paper's single-heading test (Eq. 7–9): is the terrain above `z` (m) on both the left
/// and the right of `(x, y)` within `params.radius_m`, perpendicular to `heading_rad`
/// (compass)? Uses `radius_m` and `step_m` of `params` (not the clearance: `z` is given).
pub fn obstructed_both_sides(
    terrain: &Terrain,
    x: f64,
    y: f64,
    z: f64,
    heading_rad: f64,
    params: &ObstructionParams,
) -> bool {
    let step = params.step(terrain);
    if !(step > 0.0 && params.radius_m.is_finite()) {
        return false;
    }
    // Right of the heading (sin ψ, cos ψ) is (cos ψ, −sin ψ).
    let (nx, ny) = (heading_rad.cos(), -heading_rad.sin());
    let side = |sign: f64| {
        let mut d = step;
        while d <= params.radius_m + 1e-9 {
            let (px, py) = (x + sign * d * nx, y + sign * d * ny);
            if !terrain.contains(px, py) {
                return false;
            }
            if terrain.elevation_at(px, py).is_some_and(|e| e > z) {
                return true;
            }
            d += step;
        }
        false
    };
    side(1.0) && side(-1.0)
}

/// Distinct lateral axes (unit normals `(nx, ny)`, x east / y north) of `n` headings evenly
/// spaced over 360°.
pub fn lateral_axes(n: usize) -> Vec<[f64; 2]> {
    let mut angles: Vec<f64> = Vec::new();
    for k in 0..n {
        let psi = 2.0 * PI * k as f64 / n as f64;
        let a = psi.rem_euclid(PI);
        if !angles
            .iter()
            .any(|&b: &f64| (a - b).abs() < 1e-9 || (a - b).abs() > PI - 1e-9)
        {
            angles.push(a);
        }
    }
    angles.iter().map(|&p| [p.cos(), -p.sin()]).collect()
}

/// Bilinear sample at fractional `(fc, fr)` of the centre lattice; `None` outside the lattice,
/// `NaN` next to no-fly cells.
#[inline]
fn sample(g: &[f32], w: usize, h: usize, fc: f64, fr: f64) -> Option<f64> {
    if fc < 0.0 || fr < 0.0 || fc > (w - 1) as f64 || fr > (h - 1) as f64 {
        return None;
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
    Some((1.0 - ty) * ((1.0 - tx) * a + tx * b) + ty * ((1.0 - tx) * c + tx * d))
}

/// Largest rise above `z` (m) along one side, probing the precomputed lattice offsets; `≤ 0`
/// when nothing rises above `z`. `int_offs`, when given, are the same offsets as whole cells
/// (axis-aligned and diagonal axes with a one-cell step): read directly, no interpolation.
#[inline]
#[allow(clippy::too_many_arguments)]
fn max_rise(
    g: &[f32],
    w: usize,
    h: usize,
    c: usize,
    r: usize,
    z: f64,
    offs: &[[f64; 2]],
    int_offs: Option<&[[isize; 2]]>,
) -> f64 {
    let mut best = f64::NEG_INFINITY;
    if let Some(io) = int_offs {
        for o in io {
            let (cc, rr) = (c as isize + o[0], r as isize + o[1]);
            if cc < 0 || rr < 0 || cc as usize >= w || rr as usize >= h {
                break;
            }
            let e = f64::from(g[rr as usize * w + cc as usize]);
            if e.is_finite() {
                best = best.max(e - z);
            }
        }
        return best;
    }
    for o in offs {
        match sample(g, w, h, c as f64 + o[0], r as f64 + o[1]) {
            None => break,
            Some(e) if e.is_finite() => best = best.max(e - z),
            Some(_) => {}
        }
    }
    best
}

/// The offsets as whole cells when every one is an integer (to 1e-9), else `None`.
fn integral(offs: &[[f64; 2]]) -> Option<Vec<[isize; 2]>> {
    offs.iter()
        .map(|o| {
            let (a, b) = (o[0].round(), o[1].round());
            ((o[0] - a).abs() < 1e-9 && (o[1] - b).abs() < 1e-9).then_some([a as isize, b as isize])
        })
        .collect()
}

/// Runs the obstruction detector over the map. Score = obstruction depth (m).
pub fn detect(
    terrain: &Terrain,
    params: &ObstructionParams,
    progress: &mut dyn Progress,
) -> Result<Detection, ValleyError> {
    params.validate_for(terrain)?;
    let (w, h) = (terrain.width(), terrain.height());
    let cs = terrain.cell_size();
    let step = params.step(terrain);
    let n_probe = (params.radius_m / step + 1e-9).floor() as usize;
    let g = terrain.elevation().data();
    // Per axis: lattice offsets of the probes on one side (the other is the negation), and the
    // one-cell step for the lateral-minimum test. Lattice: column east, row south.
    struct Axis {
        pos: Vec<[f64; 2]>,
        neg: Vec<[f64; 2]>,
        pos_int: Option<Vec<[isize; 2]>>,
        neg_int: Option<Vec<[isize; 2]>>,
        unit: [f64; 2],
    }
    let axes: Vec<Axis> = lateral_axes(params.headings)
        .into_iter()
        .map(|[nx, ny]| {
            let (dc, dr) = (nx, -ny);
            let pos: Vec<[f64; 2]> = (1..=n_probe)
                .map(|k| {
                    let d = k as f64 * step / cs;
                    [d * dc, d * dr]
                })
                .collect();
            let neg: Vec<[f64; 2]> = pos.iter().map(|o| [-o[0], -o[1]]).collect();
            let (pos_int, neg_int) = (integral(&pos), integral(&neg));
            // Snap near-grid directions so axis-aligned neighbours are exact cells.
            let snap = |v: f64| if v.abs() < 1e-12 { 0.0 } else { v };
            let diag = dc.abs().max(dr.abs());
            Axis {
                pos,
                neg,
                pos_int,
                neg_int,
                unit: [snap(dc / diag), snap(dr / diag)],
            }
        })
        .collect();
    let clearance = params.clearance_m;
    let lateral_minimum = params.lateral_minimum;
    let mut out = vec![0.0f32; w * h];
    par_rows(&mut out, w, "obstruction", progress, |r, row| {
        for (c, o) in row.iter_mut().enumerate() {
            let z0 = f64::from(g[r * w + c]);
            if !z0.is_finite() {
                continue;
            }
            let (fc, fr) = (c as f64, r as f64);
            let z = z0 + clearance;
            let mut best = 0.0f64;
            for a in &axes {
                if lateral_minimum {
                    // Sampling along the axis on the lattice: one "unit" reaches the next cell
                    // (or the next diagonal cell) so that axis-aligned tests read exact cells.
                    let ahead = sample(g, w, h, fc + a.unit[0], fr + a.unit[1]);
                    let behind = sample(g, w, h, fc - a.unit[0], fr - a.unit[1]);
                    match (ahead, behind) {
                        (Some(p), Some(m)) if z0 <= p && z0 < m => {}
                        _ => continue,
                    }
                }
                let left = max_rise(g, w, h, c, r, z, &a.pos, a.pos_int.as_deref());
                if left <= 0.0 {
                    continue;
                }
                let right = max_rise(g, w, h, c, r, z, &a.neg, a.neg_int.as_deref());
                if right <= 0.0 {
                    continue;
                }
                best = best.max(left.min(right));
            }
            if best > 0.0 {
                *o = best as f32;
            }
        }
    })?;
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
    fn eight_headings_give_four_axes() {
        assert_eq!(lateral_axes(8).len(), 4);
        assert_eq!(lateral_axes(1).len(), 1);
        assert_eq!(lateral_axes(3).len(), 3);
        assert_eq!(lateral_axes(2).len(), 1);
        for [x, y] in lateral_axes(16) {
            assert!((x.hypot(y) - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn single_heading_test_on_a_v_valley() {
        // Valley along y at x = 500 m.
        let t = Terrain::from_fn(100, 100, 10.0, "v", |x, _| 0.3 * (x - 500.0).abs()).unwrap();
        let p = ObstructionParams {
            radius_m: 300.0,
            ..ObstructionParams::default()
        };
        // Flying north along the bottom at 20 m: walls on both sides.
        assert!(obstructed_both_sides(&t, 500.0, 500.0, 20.0, 0.0, &p));
        // Flying east across the valley: the probes run along the flat-bottomed line, no wall.
        assert!(!obstructed_both_sides(&t, 500.0, 500.0, 20.0, PI / 2.0, &p));
        // Too high: the walls within 300 m reach 90 m only.
        assert!(!obstructed_both_sides(&t, 500.0, 500.0, 95.0, 0.0, &p));
        // Heading and its reverse give the same answer.
        assert!(obstructed_both_sides(&t, 500.0, 500.0, 20.0, PI, &p));
    }

    #[test]
    fn bad_parameters_are_errors() {
        let t = Terrain::from_fn(10, 10, 10.0, "p", |x, _| x).unwrap();
        let cases = [
            (
                ObstructionParams {
                    headings: 0,
                    radius_m: 50.0,
                    ..ObstructionParams::default()
                },
                "heading",
            ),
            (
                ObstructionParams {
                    radius_m: 5000.0,
                    ..ObstructionParams::default()
                },
                "larger than the map",
            ),
            (
                ObstructionParams {
                    radius_m: -1.0,
                    ..ObstructionParams::default()
                },
                "radius",
            ),
            (
                ObstructionParams {
                    radius_m: 50.0,
                    step_m: Some(0.0),
                    ..ObstructionParams::default()
                },
                "step",
            ),
        ];
        for (p, word) in cases {
            let e = detect(&t, &p, &mut NoProgress).unwrap_err();
            assert!(e.to_string().contains(word), "{e}");
        }
    }
}
