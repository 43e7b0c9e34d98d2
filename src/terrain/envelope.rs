//! The conservative workspace (issue 10, item 4): after resampling, workspace nodes are raised
//! so that the workspace's bilinear surface is nowhere below the source DEM's bilinear surface.
//!
//! Resampling a DEM onto another grid (lon/lat into UTM, or a different cell size) cuts the tops
//! of ridges and peaks that fall between workspace nodes: a margin kept over the workspace is
//! then up to several metres short over the data the user gave (5.4 m on a Karakoram route).
//! Raising a node where the source is higher fixes this without lifting valley floors:
//!
//! For every workspace square (four neighbouring nodes, plus the half-cell border strips that
//! [`super::Terrain::elevation_at`] extends) the largest *deficit* `d = source − workspace` is
//! measured at every source sample inside the square (where the source's peaks and ridge
//! kinks are) and on a `k × k` lattice of points (`k` about two per source cell, at least 2).
//! Each node is then raised by the largest deficit of the squares around it. Bilinear
//! interpolation is a convex combination of its four corners, so at every measured point the
//! raised workspace is at least the source: `z'(p) ≥ z(p) + min corner raise ≥ z(p) + d(p)`.
//! Between measured points the residual is what the two piecewise-bilinear surfaces can differ
//! by inside one lattice step; the checker measures it on the source grid ([`super::source`]),
//! and the tests bound it (well under the 0.5 m clearance tolerance on the real tiles).
//!
//! Source positions inside a square are the bilinear interpolation of its corners' source
//! positions (the map from workspace to source pixels is smooth; see [`super::build`] for the
//! error of that interpolation, millimetres), and source samples are located in a square by
//! inverting that bilinear map (Newton).

use rayon::prelude::*;
use serde::Serialize;

use crate::grid::Grid;

/// What the conservative envelope did to a workspace.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct EnvelopeReport {
    /// Workspace nodes raised (by more than a millimetre).
    pub raised_nodes: usize,
    /// The largest raise (m).
    pub max_raise_m: f64,
}

/// Bilinear value of four corners at `(u, v)` (u along columns, v down the rows).
#[inline]
fn bil(z00: f64, z10: f64, z01: f64, z11: f64, u: f64, v: f64) -> f64 {
    (1.0 - v) * ((1.0 - u) * z00 + u * z10) + v * ((1.0 - u) * z01 + u * z11)
}

/// Bilinear interpolation of the source (window centre-lattice) at `(fc, fr)`; `None` outside
/// the window (beyond half a sample) or next to nodata.
#[inline]
fn src_at(src: &Grid<f32>, fc: f64, fr: f64) -> Option<f64> {
    let (w, h) = (src.width(), src.height());
    if !(fc >= -0.5 && fc <= w as f64 - 0.5 && fr >= -0.5 && fr <= h as f64 - 0.5) {
        return None;
    }
    let fc = fc.clamp(0.0, (w - 1) as f64);
    let fr = fr.clamp(0.0, (h - 1) as f64);
    let c = (fc as usize).min(w - 2);
    let r = (fr as usize).min(h - 2);
    let (u, v) = (fc - c as f64, fr - r as f64);
    let d = src.data();
    let i = r * w + c;
    let z = bil(
        f64::from(d[i]),
        f64::from(d[i + 1]),
        f64::from(d[i + w]),
        f64::from(d[i + w + 1]),
        u,
        v,
    );
    z.is_finite().then_some(z)
}

type P = (f64, f64);

/// Inverts `p(u, v) = p00 + u a + v b + u v c` for `q` by Newton's method from the affine guess.
fn invert_bilinear(p00: P, a: P, b: P, c: P, q: P) -> Option<(f64, f64)> {
    let (mut u, mut v) = (0.5, 0.5);
    for _ in 0..6 {
        let fx = p00.0 + u * a.0 + v * b.0 + u * v * c.0 - q.0;
        let fy = p00.1 + u * a.1 + v * b.1 + u * v * c.1 - q.1;
        let (j00, j01) = (a.0 + v * c.0, b.0 + u * c.0);
        let (j10, j11) = (a.1 + v * c.1, b.1 + u * c.1);
        let det = j00 * j11 - j01 * j10;
        if det.abs() < 1e-12 {
            return None;
        }
        let du = (fx * j11 - fy * j01) / det;
        let dv = (j00 * fy - j10 * fx) / det;
        u -= du;
        v -= dv;
        if du.abs() < 1e-9 && dv.abs() < 1e-9 {
            break;
        }
    }
    (u.is_finite() && v.is_finite()).then_some((u, v))
}

/// Raises the nodes of `ws` so that its bilinear surface is not below the bilinear surface of
/// `src` (see the [module docs](self)). `pos(c, r)` is the source position (centre lattice of
/// `src`: sample `(i, j)` at `(i, j)`) of workspace node `(c, r)`.
///
/// Works in bands of [`BAND_ROWS`] node rows: the deficits of a band's squares (16 bytes per
/// square) are measured on the nodes before any of them is raised, then the band's nodes are
/// raised, so the extra memory is a band's, not a grid's, and the result is the one a
/// whole-grid pass gives. Between bands `progress` is asked whether to stop: `None` when it
/// did (the workspace is then partly raised and must be dropped).
pub fn raise_to_source(
    ws: &mut Grid<f32>,
    src: &Grid<f32>,
    pos: &(dyn Fn(usize, usize) -> (f64, f64) + Sync),
    progress: &dyn crate::progress::Progress,
) -> Option<EnvelopeReport> {
    let (w, h) = (ws.width(), ws.height());
    let mut report = EnvelopeReport::default();
    if w < 2 || h < 2 || src.width() < 2 || src.height() < 2 {
        return Some(report);
    }
    // Deficits of the square row just above the band (measured before its nodes were raised).
    let mut above: Vec<[f32; 4]> = Vec::new();
    let mut a = 0;
    while a < h {
        if progress.is_cancelled() {
            return None;
        }
        let b = (a + BAND_ROWS).min(h);
        // Square rows a..s_end read node rows a..=s_end, none of them raised yet.
        let s_end = b.min(h - 1);
        let z = &*ws;
        let band: Vec<[f32; 4]> = (a..s_end)
            .into_par_iter()
            .flat_map_iter(|r| square_row(z, src, pos, r))
            .collect();
        let data = ws.data_mut();
        for r in a..b {
            let up: Option<&[[f32; 4]]> = if r == 0 {
                None
            } else if r == a {
                Some(&above)
            } else {
                Some(&band[(r - 1 - a) * (w - 1)..(r - a) * (w - 1)])
            };
            let down: Option<&[[f32; 4]]> =
                (r < s_end).then(|| &band[(r - a) * (w - 1)..(r + 1 - a) * (w - 1)]);
            for c in 0..w {
                let mut d = 0f32;
                // This node is corner 11 of the square up-left, 01 of up-right, 10 of
                // down-left and 00 of down-right.
                for (row, sc, k) in [
                    (up, c.wrapping_sub(1), 3),
                    (up, c, 2),
                    (down, c.wrapping_sub(1), 1),
                    (down, c, 0),
                ] {
                    if let Some(row) = row
                        && sc < w - 1
                    {
                        d = d.max(row[sc][k]);
                    }
                }
                if d > 1e-3 {
                    let v = &mut data[r * w + c];
                    if v.is_finite() {
                        *v += d;
                        report.raised_nodes += 1;
                        report.max_raise_m = report.max_raise_m.max(f64::from(d));
                    }
                }
            }
        }
        if s_end > a {
            above = band[(s_end - 1 - a) * (w - 1)..(s_end - a) * (w - 1)].to_vec();
        }
        a = b;
    }
    Some(report)
}

/// Most lattice values per axis of a square in [`square_deficit`] (`k ≤ 16`).
const AXIS_MAX: usize = 40;

/// Node rows per band of [`raise_to_source`].
pub const BAND_ROWS: usize = 64;

/// The deficits of square row `r` (nodes of rows `r` and `r + 1`).
fn square_row(
    z: &Grid<f32>,
    src: &Grid<f32>,
    pos: &(dyn Fn(usize, usize) -> (f64, f64) + Sync),
    r: usize,
) -> Vec<[f32; 4]> {
    let w = z.width();
    let p_top: Vec<P> = (0..w).map(|c| pos(c, r)).collect();
    let p_bot: Vec<P> = (0..w).map(|c| pos(c, r + 1)).collect();
    (0..w - 1)
        .map(|c| {
            square_deficit(
                z,
                src,
                c,
                r,
                [p_top[c], p_top[c + 1], p_bot[c], p_bot[c + 1]],
            )
            .map(|v| v as f32)
        })
        .collect()
}

/// The largest `source − workspace` over square `(c, r)` (nodes `(c, r)`..`(c + 1, r + 1)`),
/// including the border strips of edge squares, per corner `[00, 10, 01, 11]`: a point counts
/// for the corners its (clamped) bilinear weights use, so a border strip raises only the edge
/// nodes and the interior of a crop is raised exactly as in the full workspace. 0 when the
/// workspace is above everywhere.
fn square_deficit(z: &Grid<f32>, src: &Grid<f32>, c: usize, r: usize, p: [P; 4]) -> [f64; 4] {
    let (w, h) = (z.width(), z.height());
    let at = |c: usize, r: usize| f64::from(*z.at(c, r));
    let (z00, z10, z01, z11) = (at(c, r), at(c + 1, r), at(c, r + 1), at(c + 1, r + 1));
    if !(z00.is_finite() && z10.is_finite() && z01.is_finite() && z11.is_finite()) {
        return [0.0; 4];
    }
    let [p00, p10, p01, p11] = p;
    let a = (p10.0 - p00.0, p10.1 - p00.1);
    let b = (p01.0 - p00.0, p01.1 - p00.1);
    let cc = (p11.0 - p10.0 - p01.0 + p00.0, p11.1 - p10.1 - p01.1 + p00.1);
    let at_uv = |u: f64, v: f64| -> P {
        (
            p00.0 + u * a.0 + v * b.0 + u * v * cc.0,
            p00.1 + u * a.1 + v * b.1 + u * v * cc.1,
        )
    };
    let u_lo = if c == 0 { -0.5 } else { 0.0 };
    let u_hi = if c + 2 == w { 1.5 } else { 1.0 };
    let v_lo = if r == 0 { -0.5 } else { 0.0 };
    let v_hi = if r + 2 == h { 1.5 } else { 1.0 };
    let ws_at = |u: f64, v: f64| bil(z00, z10, z01, z11, u.clamp(0.0, 1.0), v.clamp(0.0, 1.0));
    let mut worst = [0.0f64; 4];
    let mut count = |u: f64, v: f64, d: f64| {
        if d <= 0.0 {
            return;
        }
        let cols: &[usize] = if u < 0.0 {
            &[0]
        } else if u > 1.0 {
            &[1]
        } else {
            &[0, 1]
        };
        let rows: &[usize] = if v < 0.0 {
            &[0]
        } else if v > 1.0 {
            &[1]
        } else {
            &[0, 1]
        };
        for &j in rows {
            for &i in cols {
                let k = 2 * j + i;
                worst[k] = worst[k].max(d);
            }
        }
    };
    // Source samples inside the square.
    let corners = [
        at_uv(u_lo, v_lo),
        at_uv(u_hi, v_lo),
        at_uv(u_lo, v_hi),
        at_uv(u_hi, v_hi),
    ];
    let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::MIN, f64::MIN);
    for q in corners {
        x0 = x0.min(q.0);
        y0 = y0.min(q.1);
        x1 = x1.max(q.0);
        y1 = y1.max(q.1);
    }
    let (sw, sh) = (src.width() as f64, src.height() as f64);
    let (i0, i1) = (x0.ceil().max(0.0), x1.floor().min(sw - 1.0));
    let (j0, j1) = (y0.ceil().max(0.0), y1.floor().min(sh - 1.0));
    if i0 <= i1 && j0 <= j1 && (i1 - i0 + 1.0) * (j1 - j0 + 1.0) <= 65_536.0 {
        for j in j0 as usize..=j1 as usize {
            for i in i0 as usize..=i1 as usize {
                let s = f64::from(*src.at(i, j));
                if !s.is_finite() {
                    continue;
                }
                let Some((u, v)) = invert_bilinear(p00, a, b, cc, (i as f64, j as f64)) else {
                    continue;
                };
                let eps = 1e-9;
                if u >= u_lo - eps && u <= u_hi + eps && v >= v_lo - eps && v <= v_hi + eps {
                    count(u, v, s - ws_at(u, v));
                }
            }
        }
    }
    // A lattice of about two points per source sample spacing.
    let span = |d: P| d.0.hypot(d.1);
    let ku =
        ((2.0 * span(a).max(span((p11.0 - p01.0, p11.1 - p01.1)))).ceil() as usize).clamp(2, 16);
    let kv =
        ((2.0 * span(b).max(span((p11.0 - p10.0, p11.1 - p10.1)))).ceil() as usize).clamp(2, 16);
    // The interior lattice is the same whatever the workspace's extent (so a crop is raised
    // like the full workspace); border strips get their own points.
    // (On the stack: k ≤ 16 gives at most 17 + 2 · 9 values; no allocation per square.)
    let axis = |k: usize, lo: f64, hi: f64| -> ([f64; AXIS_MAX], usize) {
        let mut t = [0.0; AXIS_MAX];
        let mut n = 0;
        for i in 0..=k {
            t[n] = i as f64 / k as f64;
            n += 1;
        }
        if lo < 0.0 {
            for i in 0..k / 2 + 1 {
                t[n] = lo * (1.0 - i as f64 / (k / 2 + 1) as f64);
                n += 1;
            }
        }
        if hi > 1.0 {
            for i in 1..=k / 2 + 1 {
                t[n] = 1.0 + (hi - 1.0) * i as f64 / (k / 2 + 1) as f64;
                n += 1;
            }
        }
        (t, n)
    };
    let (us, nu) = axis(ku, u_lo, u_hi);
    let (vs, nv) = axis(kv, v_lo, v_hi);
    for &v in &vs[..nv] {
        for &u in &us[..nu] {
            let q = at_uv(u, v);
            if let Some(s) = src_at(src, q.0, q.1) {
                count(u, v, s - ws_at(u, v));
            }
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raised_surface_covers_the_source_peaks() {
        // Source: 1 m samples with sharp peaks; workspace: every 2.5 source samples (a
        // coarser, shifted grid that misses them).
        let src = Grid::from_fn(60, 60, |c, r| {
            if c % 7 == 3 && r % 5 == 2 {
                100.0
            } else {
                (c + r) as f32 * 0.1
            }
        });
        let step = 2.5;
        let (w, h) = (22, 22);
        let pos = |c: usize, r: usize| (0.3 + c as f64 * step, 0.7 + r as f64 * step);
        let mut ws = Grid::from_fn(w, h, |c, r| {
            let (x, y) = pos(c, r);
            src_at(&src, x, y).unwrap() as f32
        });
        let before = ws.clone();
        let mut reference = ws.clone();
        let rep_ref = raise_reference(&mut reference, &src, &pos);
        let rep = raise_to_source(&mut ws, &src, &pos, &crate::progress::NoProgress).unwrap();
        assert_eq!(rep, rep_ref);
        assert_eq!(ws, reference, "bands give the whole-grid result");
        assert!(rep.raised_nodes > 0 && rep.max_raise_m > 10.0, "{rep:?}");
        // Dense check: the raised workspace is above the source everywhere in the interior.
        let mut worst_before = f64::NEG_INFINITY;
        let mut worst_after = f64::NEG_INFINITY;
        for j in 0..(h - 1) * 20 {
            for i in 0..(w - 1) * 20 {
                let (fu, fv) = (i as f64 / 20.0, j as f64 / 20.0);
                let (c, r) = (fu as usize, fv as usize);
                let (u, v) = (fu - c as f64, fv - r as f64);
                let g = |g: &Grid<f32>| {
                    let a = |c, r| f64::from(*g.at(c, r));
                    bil(a(c, r), a(c + 1, r), a(c, r + 1), a(c + 1, r + 1), u, v)
                };
                let s = src_at(&src, 0.3 + fu * step, 0.7 + fv * step).unwrap();
                worst_before = worst_before.max(s - g(&before));
                worst_after = worst_after.max(s - g(&ws));
            }
        }
        assert!(worst_before > 50.0, "{worst_before}");
        assert!(worst_after < 0.01, "{worst_after}");
    }

    /// The whole-grid pass the bands replaced (16 bytes per square at once), for comparison.
    fn raise_reference(
        ws: &mut Grid<f32>,
        src: &Grid<f32>,
        pos: &(dyn Fn(usize, usize) -> (f64, f64) + Sync),
    ) -> EnvelopeReport {
        let (w, h) = (ws.width(), ws.height());
        if w < 2 || h < 2 || src.width() < 2 || src.height() < 2 {
            return EnvelopeReport::default();
        }
        let z = &*ws;
        // Largest deficit per square (w - 1) x (h - 1), per corner (00, 10, 01, 11).
        let sq: Vec<[f32; 4]> = (0..h - 1)
            .into_par_iter()
            .flat_map_iter(|r| {
                let mut row = vec![[0f32; 4]; w - 1];
                let p_top: Vec<P> = (0..w).map(|c| pos(c, r)).collect();
                let p_bot: Vec<P> = (0..w).map(|c| pos(c, r + 1)).collect();
                for (c, out) in row.iter_mut().enumerate() {
                    let d = square_deficit(
                        z,
                        src,
                        c,
                        r,
                        [p_top[c], p_top[c + 1], p_bot[c], p_bot[c + 1]],
                    );
                    *out = d.map(|v| v as f32);
                }
                row
            })
            .collect();
        let mut report = EnvelopeReport::default();
        let data = ws.data_mut();
        for r in 0..h {
            for c in 0..w {
                let mut d = 0f32;
                // This node is corner 11 of the square up-left, 01 of up-right, 10 of down-left
                // and 00 of down-right.
                for (sc, sr, k) in [
                    (c.wrapping_sub(1), r.wrapping_sub(1), 3),
                    (c, r.wrapping_sub(1), 2),
                    (c.wrapping_sub(1), r, 1),
                    (c, r, 0),
                ] {
                    if sc < w - 1 && sr < h - 1 {
                        d = d.max(sq[sr * (w - 1) + sc][k]);
                    }
                }
                if d > 1e-3 {
                    let v = &mut data[r * w + c];
                    if v.is_finite() {
                        *v += d;
                        report.raised_nodes += 1;
                        report.max_raise_m = report.max_raise_m.max(f64::from(d));
                    }
                }
            }
        }
        report
    }

    #[test]
    fn bands_match_the_whole_grid_pass_and_stop_when_cancelled() {
        // Taller than several bands, with nodata, so band seams and NaN nodes are exercised.
        let src = Grid::from_fn(90, 420, |c, r| {
            if (c * 7 + r * 3) % 11 == 0 {
                150.0 + (c % 5) as f32
            } else if c == 40 && r % 97 == 5 {
                f32::NAN
            } else {
                ((c as f32) * 0.3).sin() * 20.0 + r as f32 * 0.05
            }
        });
        let step = 1.7;
        let (w, h) = (50, 240);
        let pos = |c: usize, r: usize| (0.2 + c as f64 * step, 0.4 + r as f64 * step);
        let ws0 = Grid::from_fn(w, h, |c, r| {
            let (x, y) = pos(c, r);
            src_at(&src, x, y).map_or(f32::NAN, |v| v as f32)
        });
        let (mut a, mut b) = (ws0.clone(), ws0.clone());
        let rb = raise_reference(&mut b, &src, &pos);
        let ra = raise_to_source(&mut a, &src, &pos, &crate::progress::NoProgress).unwrap();
        assert!(ra.raised_nodes > 100, "{ra:?}");
        assert_eq!(ra, rb);
        assert_eq!(a.data().len(), b.data().len());
        for (x, y) in a.data().iter().zip(b.data()) {
            assert!(x == y || (x.is_nan() && y.is_nan()));
        }
        struct Stop;
        impl crate::progress::Progress for Stop {
            fn is_cancelled(&self) -> bool {
                true
            }
        }
        let mut c = ws0.clone();
        assert!(raise_to_source(&mut c, &src, &pos, &Stop).is_none());
    }

    #[test]
    fn bilinear_inverse() {
        let (p00, a, b, c) = ((1.0, 2.0), (3.0, 0.2), (-0.1, 2.5), (0.05, -0.02));
        let (u, v) = (0.3, 0.8);
        let q = (
            p00.0 + u * a.0 + v * b.0 + u * v * c.0,
            p00.1 + u * a.1 + v * b.1 + u * v * c.1,
        );
        let (ru, rv) = invert_bilinear(p00, a, b, c, q).unwrap();
        assert!((ru - u).abs() < 1e-9 && (rv - v).abs() < 1e-9);
    }
}
