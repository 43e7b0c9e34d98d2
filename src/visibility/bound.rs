//! A lower bound of the exposure cost per metre over each cell, for the 2D cost-to-go of
//! Hybrid A\* ([`crate::plan::hybrid_astar::heuristic`]).
//!
//! # The bound
//! Over a cell `C` the aircraft flies at `z ≥ terrain + margin` (the clearance check, to a
//! 1e-6 m tolerance). A threat sees everything at or above its masking altitude, so a threat
//! whose mask is at most the lowest flyable altitude over `C` sees the aircraft at *every*
//! flyable altitude there (the AGL and altitude ceilings only remove altitudes, and they are
//! all seen). Its `w_exposure · weight` per horizontal metre is then a lower bound of the
//! exposure cost over `C`, whatever the route does there.
//!
//! Precisely, for cell `C` ([`ExposureTerm::rate_floor`]):
//! - `D_t(c) = mask_t(c) − terrain(c)` at every cell centre `c` (the masking height above
//!   ground; `+∞` outside the threat's stored box or where either value is NaN);
//! - `t` is **certain** over `C` when `max D_t ≤ margin − 1 mm` over the 3×3 neighbourhood of
//!   `C` and the centre of `C` is within `range − 0.75·√2·cell` of the threat;
//! - the raw floor `e(C)` is `w_exposure · Σ weight(t)` over the certain threats (default
//!   objective), or `+∞` (the cell is closed) under `--avoid-detection` when some threat is
//!   certain with the avoidance margin (`max D_t ≤ margin + AVOID_MARGIN_M − 1 mm`);
//! - the floor is the minimum of `e` over the 3×3 neighbourhood of `C`.
//!
//! # Why it is a lower bound (admissibility)
//! The planners charge the exposure of a flight element at its check point `p` (at most a
//! quarter cell from every point of the element) as `w_exposure · Σ weight(t) · ds` over the
//! threats with `distance(t, p) ≤ range` and `z ≥ mask_t(p)`. The lookup `mask_t(p)` is the
//! bilinear value `B_m(p)` of the four cell centres around `p`, or their minimum (≤ `B_m(p)`);
//! the terrain `terrain(p)` is the bilinear value `B_t(p)` of the *same* four centres with the
//! *same* weights (both lookups use the same lattice, clamping and corner rule). Let the
//! element touch cell `C`, so `p` lies in `C` grown by a quarter cell. Then
//! 1. the four cell centres around `p` lie in the 3×3 neighbourhood of `C` (also at the grid
//!    edges, where lookups clamp), so `B_m(p) − B_t(p)`, a convex combination of their `D_t`,
//!    is `≤ margin − 1 mm`;
//! 2. the clearance check gives `z ≥ terrain(p) + margin − 1e-6`, hence
//!    `z > B_m(p) ≥ mask_t(p)`;
//! 3. `p` is within `0.75·√2·cell` of the centre of `C`, so within range of every certain
//!    threat: every certain threat sees `p`, and the element pays at least `e(C)` per metre
//!    (under `--avoid-detection`, the element is rejected: no route touches a cell with
//!    `e = +∞`).
//! 4. The cost-to-go's Dijkstra follows a route by grid moves through cells within one cell
//!    of the cells the route touches (its proof, step 2). The 3×3 minimum makes the floor of
//!    each such cell `C'` at most `e(C)` of the route's cell `C` next to it, so the grid path
//!    is charged no more exposure per metre than the route pays there.
//!
//! The floor is ≥ 0 and is added to the per-metre field of the cost-to-go (the
//! [`crate::plan::CostWeights::cost_2d`] bound over 3×3 minima), which therefore stays a lower
//! bound of the cost per metre of the default objective including exposure; its `h` stays
//! admissible and the ε of weighted A\* applies unchanged to the larger `h` (every priority
//! stays within `[h, ε·h]`, so the reported bounds remain proven bounds).
//!
//! The bound is tight where the aircraft cannot hide at any altitude (threats on ridges seeing
//! a valley floor) and 0 where it could hide by flying low, which is where the search has to
//! decide anyway.

use super::ExposureTerm;
use super::exposure::AVOID_MARGIN_M;
use crate::terrain::Terrain;

/// Tolerance (m) below the lowest flyable altitude by which a mask must lie to count as
/// certain: covers the clearance check's 1e-6 m and floating-point rounding.
const TOL_M: f64 = 1e-3;

impl ExposureTerm<'_> {
    /// Per workspace cell (row-major), the lower bound of the exposure cost per horizontal
    /// metre flown over the cell (`+∞`: closed under `--avoid-detection`), given the 3×3
    /// minimum terrain `tmin3` (NaN = no-fly, skipped) and the safety `margin`; see the
    /// module docs.
    /// `None` when the bound is 0 everywhere (no weight and no hard constraint) or the fields
    /// were computed on another grid.
    pub fn rate_floor(&self, terrain: &Terrain, tmin3: &[f32], margin: f64) -> Option<Vec<f64>> {
        let (w, h) = (terrain.width(), terrain.height());
        if tmin3.len() != w * h || (!self.avoid && self.w_exposure == 0.0) {
            return None;
        }
        let cell = terrain.cell_size();
        let elev = terrain.elevation().data();
        let reach = 0.75 * std::f64::consts::SQRT_2 * cell;
        let mut out = vec![0.0f64; w * h];
        // Per field: the masking height above ground `D` over the box grown by one cell, then
        // its 3×3 maximum (separable: rows, then columns) — the same values as nine lookups
        // per cell, since `max` is exact.
        let mut dh: Vec<f64> = Vec::new();
        let mut rowmax: Vec<f64> = Vec::new();
        for f in self.masking.fields() {
            if f.grid_size() != (w, h) {
                return None;
            }
            let site = f.site();
            let add = self.w_exposure * site.weight;
            let (c0, r0, bw, bh) = f.cell_box();
            let (c1, r1) = ((c0 + bw).min(w), (r0 + bh).min(h));
            if c0 >= c1 || r0 >= r1 {
                continue;
            }
            // The grown box [gc0, gc1) × [gr0, gr1), clipped to the grid.
            let (gc0, gr0) = (c0.saturating_sub(1), r0.saturating_sub(1));
            let (gc1, gr1) = ((c1 + 1).min(w), (r1 + 1).min(h));
            let gw = gc1 - gc0;
            dh.clear();
            for rr in gr0..gr1 {
                for cc in gc0..gc1 {
                    let v = f64::from(f.at_cell(cc, rr)) - f64::from(elev[rr * w + cc]);
                    dh.push(if v.is_nan() { f64::INFINITY } else { v });
                }
            }
            rowmax.clear();
            rowmax.resize(dh.len(), f64::NEG_INFINITY);
            for r in 0..gr1 - gr0 {
                let row = &dh[r * gw..(r + 1) * gw];
                for c in 0..gw {
                    let (lo, hi) = (c.saturating_sub(1), (c + 1).min(gw - 1));
                    rowmax[r * gw + c] = row[lo..=hi]
                        .iter()
                        .fold(f64::NEG_INFINITY, |m, &v| m.max(v));
                }
            }
            // Range: `distance + reach > range` skips the cell, decided on squared distances
            // where they are clear by a relative 1e-9 (far beyond rounding), else by the exact
            // expression.
            let lim = site.range_m - reach;
            let (in2, out2) = if lim > 0.0 {
                (lim * lim * (1.0 - 1e-9), lim * lim * (1.0 + 1e-9))
            } else {
                (f64::NEG_INFINITY, f64::INFINITY)
            };
            for r in r0..r1 {
                let (lo, hi) = (r.saturating_sub(1).max(gr0) - gr0, (r + 1).min(h - 1) - gr0);
                for c in c0..c1 {
                    let i = r * w + c;
                    let t = tmin3[i];
                    if t.is_nan() || out[i] == f64::INFINITY {
                        continue;
                    }
                    let (x, y) = terrain.cell_center(c, r);
                    let (dx, dy) = (x - site.x, y - site.y);
                    let d2 = dx * dx + dy * dy;
                    let outside = if d2 < in2 {
                        false
                    } else if d2 > out2 {
                        true
                    } else {
                        site.distance(x, y) + reach > site.range_m
                    };
                    if outside {
                        continue;
                    }
                    // Largest masking height above ground over the 3×3 neighbourhood.
                    let k = c - gc0;
                    let d = (lo..=hi).fold(f64::NEG_INFINITY, |m, rr| m.max(rowmax[rr * gw + k]));
                    if self.avoid {
                        if d <= margin + AVOID_MARGIN_M - TOL_M {
                            out[i] = f64::INFINITY;
                        }
                    } else if d <= margin - TOL_M {
                        out[i] += add;
                    }
                }
            }
        }
        Some(min3x3(&out, w, h))
    }

    /// [`ExposureTerm::rate_floor`] with nine lookups per cell and the exact range test: the
    /// reference the faster version is tested against.
    #[cfg(test)]
    fn rate_floor_reference(
        &self,
        terrain: &Terrain,
        tmin3: &[f32],
        margin: f64,
    ) -> Option<Vec<f64>> {
        let (w, h) = (terrain.width(), terrain.height());
        if tmin3.len() != w * h || (!self.avoid && self.w_exposure == 0.0) {
            return None;
        }
        let cell = terrain.cell_size();
        let elev = terrain.elevation().data();
        let reach = 0.75 * std::f64::consts::SQRT_2 * cell;
        let mut out = vec![0.0f64; w * h];
        for f in self.masking.fields() {
            if f.grid_size() != (w, h) {
                return None;
            }
            let site = f.site();
            let add = self.w_exposure * site.weight;
            let (c0, r0, bw, bh) = f.cell_box();
            for r in r0..(r0 + bh).min(h) {
                for c in c0..(c0 + bw).min(w) {
                    let i = r * w + c;
                    let t = tmin3[i];
                    if t.is_nan() || out[i] == f64::INFINITY {
                        continue;
                    }
                    let (x, y) = terrain.cell_center(c, r);
                    if site.distance(x, y) + reach > site.range_m {
                        continue;
                    }
                    // Largest masking height above ground over the 3×3 neighbourhood.
                    let mut d = f64::NEG_INFINITY;
                    for rr in r.saturating_sub(1)..=(r + 1).min(h - 1) {
                        for cc in c.saturating_sub(1)..=(c + 1).min(w - 1) {
                            let v = f64::from(f.at_cell(cc, rr)) - f64::from(elev[rr * w + cc]);
                            d = d.max(if v.is_nan() { f64::INFINITY } else { v });
                        }
                    }
                    if self.avoid {
                        if d <= margin + AVOID_MARGIN_M - TOL_M {
                            out[i] = f64::INFINITY;
                        }
                    } else if d <= margin - TOL_M {
                        out[i] += add;
                    }
                }
            }
        }
        Some(min3x3(&out, w, h))
    }
}

/// Minimum over the in-grid 3×3 neighbourhood of every cell.
fn min3x3(a: &[f64], w: usize, h: usize) -> Vec<f64> {
    let mut rows = vec![0.0; w * h];
    for r in 0..h {
        for c in 0..w {
            let (lo, hi) = (c.saturating_sub(1), (c + 1).min(w - 1));
            rows[r * w + c] = a[r * w + lo..=r * w + hi]
                .iter()
                .fold(f64::INFINITY, |m, &v| m.min(v));
        }
    }
    let mut out = vec![0.0; w * h];
    for r in 0..h {
        let (lo, hi) = (r.saturating_sub(1), (r + 1).min(h - 1));
        for c in 0..w {
            out[r * w + c] = (lo..=hi).fold(f64::INFINITY, |m, rr| m.min(rows[rr * w + c]));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::NoProgress;
    use crate::visibility::{Masking, Site, SweepParams};

    /// A valley between two ridges, a threat on the northern ridge.
    fn ridge_valley() -> (Terrain, Masking) {
        let t = Terrain::from_fn(50, 40, 60.0, "valley", |x, y| {
            let v = ((y - 1200.0) / 700.0).powi(2);
            200.0 + 500.0 * v.min(1.0) + 0.02 * x
        })
        .unwrap();
        let s = Site::new(&t, "R", 1500.0, 2150.0, 10.0, 3000.0, 2.0).unwrap();
        let m = Masking::compute(&t, &[s], &SweepParams::default(), &mut NoProgress).unwrap();
        (t, m)
    }

    fn tmin3(t: &Terrain) -> Vec<f32> {
        let (w, h) = (t.width(), t.height());
        let e = t.elevation().data();
        (0..w * h)
            .map(|i| {
                let (c, r) = (i % w, i / w);
                let mut m = f32::NAN;
                for rr in r.saturating_sub(1)..=(r + 1).min(h - 1) {
                    for cc in c.saturating_sub(1)..=(c + 1).min(w - 1) {
                        m = m.min(e[rr * w + cc]);
                    }
                }
                m
            })
            .collect()
    }

    #[test]
    fn floor_never_exceeds_the_charged_rate_at_any_flyable_point() {
        let (t, m) = ridge_valley();
        let margin = 50.0;
        let e = ExposureTerm::new(&m);
        let floor = e.rate_floor(&t, &tmin3(&t), margin).unwrap();
        let positive = floor.iter().filter(|&&v| v > 0.0).count();
        assert!(
            positive > 100,
            "the ridge threat sees the valley floor: {positive}"
        );
        let cell = t.cell_size();
        let (w, h) = (t.width(), t.height());
        // Points up to a quarter cell outside each cell, at terrain + margin and higher.
        let mut seed = 5u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut checked = 0;
        for r in 0..h {
            for c in 0..w {
                let f = floor[r * w + c];
                let (cx, cy) = t.cell_center(c, r);
                for _ in 0..6 {
                    let x = cx + (rnd() - 0.5) * 1.5 * cell;
                    let y = cy + (rnd() - 0.5) * 1.5 * cell;
                    let Some(g) = t.elevation_at(x, y) else {
                        continue;
                    };
                    for dz in [0.0, 1.0, 30.0, 400.0] {
                        let z = g + margin + dz;
                        let rate = e.element(x, y, z, 1.0).unwrap();
                        assert!(
                            f <= rate + 1e-12,
                            "cell ({c}, {r}) at ({x}, {y}, {z}): {f} > {rate}"
                        );
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 20_000);
    }

    #[test]
    fn avoidance_closes_only_cells_seen_at_every_flyable_altitude() {
        let (t, m) = ridge_valley();
        let margin = 50.0;
        let e = ExposureTerm {
            avoid: true,
            ..ExposureTerm::new(&m)
        };
        let floor = e.rate_floor(&t, &tmin3(&t), margin).unwrap();
        let closed = floor.iter().filter(|v| v.is_infinite()).count();
        assert!(closed > 100, "{closed}");
        assert!(floor.iter().all(|&v| v == 0.0 || v.is_infinite()));
        let (w, h) = (t.width(), t.height());
        let cell = t.cell_size();
        for r in 0..h {
            for c in 0..w {
                if floor[r * w + c].is_finite() {
                    continue;
                }
                let (cx, cy) = t.cell_center(c, r);
                for (dx, dy) in [(0.0, 0.0), (0.74, 0.74), (-0.74, 0.3), (0.2, -0.74)] {
                    let (x, y) = (cx + dx * cell, cy + dy * cell);
                    let Some(g) = t.elevation_at(x, y) else {
                        continue;
                    };
                    assert!(
                        e.element(x, y, g + margin, 1.0).is_none(),
                        "closed cell ({c}, {r}) has a hidden flyable point"
                    );
                }
            }
        }
    }

    #[test]
    fn fast_floor_equals_the_nine_lookup_reference() {
        let t = Terrain::from_fn(70, 55, 50.0, "bumpy", |x, y| {
            300.0 + 120.0 * (x / 260.0).sin() * (y / 210.0).cos() + 0.05 * y
        })
        .unwrap();
        // Threats with boxes clipped at every edge, one inside, ranges from 0.4 to 20 km.
        let sites = [
            Site::new(&t, "a", 100.0, 100.0, 12.0, 1500.0, 1.0).unwrap(),
            Site::new(&t, "b", 3400.0, 2700.0, 5.0, 400.0, 2.5).unwrap(),
            Site::new(&t, "c", 1800.0, 1300.0, 30.0, 20_000.0, 0.75).unwrap(),
            Site::new(&t, "d", 2900.0, 300.0, 2.0, 2200.0, 1.0).unwrap(),
        ];
        let m = Masking::compute(&t, &sites, &SweepParams::default(), &mut NoProgress).unwrap();
        let tm = tmin3(&t);
        let mut closed_or_charged = 0;
        for avoid in [false, true] {
            for margin in [10.0, 50.0, 150.0] {
                let e = ExposureTerm {
                    masking: &m,
                    w_exposure: 5.0,
                    avoid,
                };
                let fast = e.rate_floor(&t, &tm, margin).unwrap();
                assert_eq!(fast, e.rate_floor_reference(&t, &tm, margin).unwrap());
                closed_or_charged += fast.iter().filter(|&&v| v > 0.0).count();
            }
        }
        assert!(closed_or_charged > 1000, "{closed_or_charged}");
    }

    #[test]
    fn no_bound_without_weight_or_on_another_grid() {
        let (t, m) = ridge_valley();
        let e = ExposureTerm {
            w_exposure: 0.0,
            ..ExposureTerm::new(&m)
        };
        assert!(e.rate_floor(&t, &tmin3(&t), 50.0).is_none());
        let other = Terrain::from_fn(20, 20, 60.0, "o", |_, _| 1.0).unwrap();
        let e = ExposureTerm::new(&m);
        assert!(e.rate_floor(&other, &tmin3(&other), 50.0).is_none());
    }
}
