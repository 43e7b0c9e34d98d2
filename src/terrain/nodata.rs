//! The nodata policy: small voids are filled by harmonic (Laplace) interpolation, large ones stay
//! no-fly.
//!
//! # Method
//! Nodata cells (`NaN`) are grouped into **4-connected void regions**. A region of at most
//! `max_fill_cells` cells is filled with the discrete **harmonic interpolant** of its boundary:
//! each filled value is the mean of its in-raster 4-neighbours, with the valid cells around the
//! void held fixed (a Dirichlet problem for the 5-point Laplacian). This is the smoothest
//! surface through the boundary that has no spurious extrema: a filled void never gets lower
//! than the lowest or higher than the highest valid cell around it, so **nodata is never low
//! ground** and never a fake peak. It reproduces planes exactly and is what GDAL's
//! `FillNodata` approximates with its smoothing passes (see also Grohman et al. 2006, *Filling
//! SRTM voids: the delta surface fill method*, for why plain interpolation suits small voids).
//!
//! The system is solved by successive over-relaxation (Gauss–Seidel, row-major order, relaxation
//! factor `ω = 2 / (1 + sin(π / L))` for a region `L` cells across), started from an
//! inverse-distance-weighted guess from the boundary (power 2, at most 64 boundary samples).
//! Iteration stops when the largest update is below 0.1 mm or after `64 + 16·L` sweeps (a budget;
//! the harmonic solution is reached long before for the default 64-cell limit). Regions are
//! independent (two voids are never 4-adjacent), so they are filled in parallel with the result
//! independent of the thread count.
//!
//! # Edges
//! A void touching the **raster edge** is treated like any other: its size is known exactly, and
//! at the edge the Laplacian uses only the in-raster neighbours (a zero-gradient, Neumann
//! condition), so a small edge void is continued smoothly from its inner boundary. A void cut by
//! a **crop window** is different: its true size is unknown inside the window, so the caller
//! measures it in the full raster (see [`small_region_bbox`]) and passes it as `forced_large`
//! when it is too big; small cut voids are avoided by growing the window (done in
//! [`crate::terrain::build`]).
//!
//! Large voids stay `NaN` (no-fly). Voids are handled on the **native** grid, before any
//! resampling, so bilinear resampling (which turns any `NaN` neighbour into `NaN`) only widens
//! the remaining large voids by at most one source cell.

use rayon::prelude::*;

use crate::grid::Grid;

/// Lowest plausible terrain elevation (m): below the Dead Sea shore (−430 m) with room for
/// datum offsets. Lower values are taken as undeclared nodata (e.g. `-3.4e38` fill values).
pub const MIN_PLAUSIBLE_M: f32 = -500.0;
/// Highest plausible terrain elevation (m): above Everest (8849 m). Higher values (e.g.
/// `+3.4e38`, `u32::MAX`) are taken as undeclared nodata.
pub const MAX_PLAUSIBLE_M: f32 = 9000.0;

/// True when `v` is an elevation a workspace accepts: finite and within
/// [`MIN_PLAUSIBLE_M`]`..=`[`MAX_PLAUSIBLE_M`]. `NaN` (declared nodata) is not plausible.
#[inline]
pub fn is_plausible(v: f32) -> bool {
    (MIN_PLAUSIBLE_M..=MAX_PLAUSIBLE_M).contains(&v)
}

/// Cells holding a value that is neither nodata (`NaN`) nor a plausible elevation
/// (`±inf`, `-3.4e38`, integer extremes, anything outside −500..9000 m).
pub fn count_implausible(data: &[f32]) -> usize {
    data.iter()
        .filter(|&&v| !v.is_nan() && !is_plausible(v))
        .count()
}

/// Turns every implausible value (see [`is_plausible`]) into nodata (`NaN`); returns how many
/// cells changed. Elevations must already be in metres.
pub fn mask_implausible(data: &mut [f32]) -> usize {
    let mut n = 0;
    for v in data.iter_mut() {
        if !v.is_nan() && !is_plausible(*v) {
            *v = f32::NAN;
            n += 1;
        }
    }
    n
}

/// What [`fill_small_voids`] found and did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct VoidStats {
    /// Nodata cells before filling.
    pub nodata_cells: usize,
    /// 4-connected void regions.
    pub regions: usize,
    /// Cells filled by interpolation.
    pub filled_cells: usize,
    /// Nodata cells left `NaN` (in regions too large to fill).
    pub unfilled_cells: usize,
}

/// Fills every 4-connected void region of at most `max_fill_cells` cells with the harmonic
/// interpolant of its boundary (see the module docs). Regions containing any linear index in
/// `forced_large` are left unfilled whatever their size. A grid without valid cells is left
/// unchanged.
pub fn fill_small_voids(
    grid: &mut Grid<f32>,
    max_fill_cells: usize,
    forced_large: &[usize],
) -> VoidStats {
    let (w, h) = (grid.width(), grid.height());
    let data = grid.data();
    let nodata_cells = data.iter().filter(|v| v.is_nan()).count();
    let mut stats = VoidStats {
        nodata_cells,
        ..VoidStats::default()
    };
    if nodata_cells == 0 {
        return stats;
    }
    if nodata_cells == data.len() {
        stats.regions = 1;
        stats.unfilled_cells = nodata_cells;
        return stats;
    }
    let mut forced = vec![false; 0];
    if !forced_large.is_empty() {
        forced = vec![false; data.len()];
        for &i in forced_large {
            if i < forced.len() {
                forced[i] = true;
            }
        }
    }
    let mut seen = vec![false; data.len()];
    let mut small: Vec<Vec<usize>> = Vec::new();
    let mut stack = Vec::new();
    for start in 0..data.len() {
        if !data[start].is_nan() || seen[start] {
            continue;
        }
        stats.regions += 1;
        seen[start] = true;
        stack.push(start);
        let mut cells = Vec::new();
        let mut is_forced = false;
        while let Some(i) = stack.pop() {
            cells.push(i);
            is_forced |= !forced.is_empty() && forced[i];
            let (c, r) = (i % w, i / w);
            let mut visit = |j: usize| {
                if data[j].is_nan() && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            };
            if c > 0 {
                visit(i - 1);
            }
            if c + 1 < w {
                visit(i + 1);
            }
            if r > 0 {
                visit(i - w);
            }
            if r + 1 < h {
                visit(i + w);
            }
        }
        if cells.len() <= max_fill_cells && !is_forced {
            cells.sort_unstable();
            small.push(cells);
        } else {
            stats.unfilled_cells += cells.len();
        }
    }
    let fills: Vec<Vec<f32>> = small
        .par_iter()
        .map(|cells| harmonic_fill(data, w, h, cells))
        .collect();
    let out = grid.data_mut();
    for (cells, vals) in small.iter().zip(fills) {
        for (&i, v) in cells.iter().zip(vals) {
            out[i] = v;
        }
        stats.filled_cells += cells.len();
    }
    stats
}

/// The 4-connected void region containing `start` when it has at most `cap` cells, as its
/// bounding box `(min_col, min_row, max_col, max_row)`; `None` when larger (or not nodata).
pub fn small_region_bbox(
    grid: &Grid<f32>,
    start: usize,
    cap: usize,
) -> Option<(usize, usize, usize, usize)> {
    let data = grid.data();
    if start >= data.len() || !data[start].is_nan() {
        return None;
    }
    let (w, h) = (grid.width(), grid.height());
    let mut seen = std::collections::HashSet::new();
    let mut stack = vec![start];
    seen.insert(start);
    let mut bb = (start % w, start / w, start % w, start / w);
    while let Some(i) = stack.pop() {
        if seen.len() > cap {
            return None;
        }
        let (c, r) = (i % w, i / w);
        bb = (bb.0.min(c), bb.1.min(r), bb.2.max(c), bb.3.max(r));
        let mut nb = [usize::MAX; 4];
        if c > 0 {
            nb[0] = i - 1;
        }
        if c + 1 < w {
            nb[1] = i + 1;
        }
        if r > 0 {
            nb[2] = i - w;
        }
        if r + 1 < h {
            nb[3] = i + w;
        }
        for j in nb {
            if j != usize::MAX && data[j].is_nan() && seen.insert(j) {
                stack.push(j);
            }
        }
    }
    (seen.len() <= cap).then_some(bb)
}

/// Harmonic fill of one region (`cells` sorted, row-major linear indices).
fn harmonic_fill(data: &[f32], w: usize, h: usize, cells: &[usize]) -> Vec<f32> {
    let n = cells.len();
    // Per cell: sum of fixed neighbours, neighbour count, region neighbours.
    let mut fixed_sum = vec![0.0f64; n];
    let mut count = vec![0u8; n];
    let mut links: Vec<[u32; 4]> = vec![[u32::MAX; 4]; n];
    let mut boundary: Vec<(f64, f64, f64)> = Vec::new();
    let (mut cmin, mut rmin, mut cmax, mut rmax) = (usize::MAX, usize::MAX, 0, 0);
    for (k, &i) in cells.iter().enumerate() {
        let (c, r) = (i % w, i / w);
        cmin = cmin.min(c);
        cmax = cmax.max(c);
        rmin = rmin.min(r);
        rmax = rmax.max(r);
        let mut nbs = [None; 4];
        if c > 0 {
            nbs[0] = Some(i - 1);
        }
        if c + 1 < w {
            nbs[1] = Some(i + 1);
        }
        if r > 0 {
            nbs[2] = Some(i - w);
        }
        if r + 1 < h {
            nbs[3] = Some(i + w);
        }
        for (slot, j) in nbs.into_iter().enumerate() {
            let Some(j) = j else { continue };
            count[k] += 1;
            let v = data[j];
            if v.is_nan() {
                // Same region (voids are maximal 4-connected components).
                let kj = cells
                    .binary_search(&j)
                    .expect("4-neighbour void is in the region");
                links[k][slot] = kj as u32;
            } else {
                fixed_sum[k] += f64::from(v);
                boundary.push(((j % w) as f64, (j / w) as f64, f64::from(v)));
            }
        }
    }
    boundary.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
    boundary.dedup();
    // Inverse-distance start value from a subsample of the boundary.
    let stride = boundary.len().div_ceil(64).max(1);
    let sample: Vec<_> = boundary.iter().step_by(stride).copied().collect();
    let mut v: Vec<f64> = cells
        .iter()
        .map(|&i| {
            let (c, r) = ((i % w) as f64, (i / w) as f64);
            let (mut sw, mut sv) = (0.0, 0.0);
            for &(bc, br, bv) in &sample {
                let wgt = 1.0 / ((bc - c).powi(2) + (br - r).powi(2));
                sw += wgt;
                sv += wgt * bv;
            }
            sv / sw
        })
        .collect();
    let l = (cmax - cmin).max(rmax - rmin) as f64 + 2.0;
    let omega = 2.0 / (1.0 + (std::f64::consts::PI / l).sin());
    let max_sweeps = 64 + 16 * l as usize;
    for _ in 0..max_sweeps {
        let mut max_change = 0.0f64;
        for k in 0..n {
            let mut s = fixed_sum[k];
            for &kj in &links[k] {
                if kj != u32::MAX {
                    s += v[kj as usize];
                }
            }
            let target = s / f64::from(count[k]);
            let dv = omega * (target - v[k]);
            v[k] += dv;
            max_change = max_change.max(dv.abs());
        }
        if max_change < 1e-4 {
            break;
        }
    }
    v.into_iter().map(|x| x as f32).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(w: usize, h: usize) -> Grid<f32> {
        Grid::from_fn(w, h, |c, r| 100.0 + 2.0 * c as f32 - 3.0 * r as f32)
    }

    #[test]
    fn implausible_values_become_nodata() {
        let mut d = vec![
            100.0,
            f32::NAN,
            -3.4e38,
            3.4e38,
            f32::INFINITY,
            f32::NEG_INFINITY,
            4_294_967_300.0,
            -32768.0,
            -500.0,
            9000.0,
            9000.5,
        ];
        assert_eq!(count_implausible(&d), 7);
        assert_eq!(mask_implausible(&mut d), 7);
        assert_eq!(count_implausible(&d), 0);
        assert_eq!(d.iter().filter(|v| v.is_nan()).count(), 8);
        assert_eq!((d[0], d[8], d[9]), (100.0, -500.0, 9000.0));
    }

    #[test]
    fn small_void_on_a_plane_is_filled_exactly() {
        let mut g = plane(20, 15);
        for (c, r) in [(5, 5), (6, 5), (6, 6), (7, 6), (10, 10), (0, 3), (0, 4)] {
            *g.at_mut(c, r) = f32::NAN;
        }
        let s = fill_small_voids(&mut g, 64, &[]);
        assert_eq!(s.nodata_cells, 7);
        assert_eq!(s.regions, 3);
        assert_eq!(s.filled_cells, 7);
        assert_eq!(s.unfilled_cells, 0);
        let p = plane(20, 15);
        for (a, b) in g.data().iter().zip(p.data()) {
            // Interior voids reproduce the plane; the edge void (Neumann) stays close.
            assert!((a - b).abs() < 2.0, "{a} {b}");
        }
        assert!((g.at(6, 5) - p.at(6, 5)).abs() < 1e-2);
        assert!((g.at(10, 10) - p.at(10, 10)).abs() < 1e-3);
    }

    #[test]
    fn large_void_stays_nan_and_fill_respects_bounds() {
        let mut g = Grid::from_fn(40, 40, |c, r| ((c * 7 + r * 13) % 17) as f32 * 10.0);
        for r in 5..20 {
            for c in 5..20 {
                *g.at_mut(c, r) = f32::NAN; // 225 cells
            }
        }
        for r in 30..33 {
            for c in 30..33 {
                *g.at_mut(c, r) = f32::NAN; // 9 cells
            }
        }
        let s = fill_small_voids(&mut g, 64, &[]);
        assert_eq!((s.regions, s.filled_cells, s.unfilled_cells), (2, 9, 225));
        assert!(g.at(10, 10).is_nan());
        // Maximum principle: filled values within the boundary's range.
        for r in 30..33 {
            for c in 30..33 {
                let v = *g.at(c, r);
                assert!((0.0..=160.0).contains(&v), "{v}");
            }
        }
        // Forced-large: a small void marked as cut by a window stays NaN.
        let mut g2 = plane(10, 10);
        *g2.at_mut(4, 4) = f32::NAN;
        let i = g2.index(4, 4);
        let s2 = fill_small_voids(&mut g2, 64, &[i]);
        assert_eq!((s2.filled_cells, s2.unfilled_cells), (0, 1));
    }

    #[test]
    fn a_pit_is_never_created() {
        // A void in a valley floor: the fill is no lower than the lowest boundary cell.
        let mut g = Grid::from_fn(21, 21, |c, _| (c as f32 - 10.0).abs() * 5.0 + 50.0);
        for r in 8..13 {
            for c in 9..12 {
                *g.at_mut(c, r) = f32::NAN;
            }
        }
        fill_small_voids(&mut g, 64, &[]);
        let lo = g.data().iter().cloned().fold(f32::INFINITY, f32::min);
        assert!(lo >= 50.0 - 1e-3, "{lo}");
    }

    #[test]
    fn capped_region_size() {
        let mut g = plane(30, 30);
        for c in 0..30 {
            *g.at_mut(c, 7) = f32::NAN;
        }
        let i = g.index(3, 7);
        assert_eq!(small_region_bbox(&g, 0, 10), None);
        assert_eq!(small_region_bbox(&g, i, 100), Some((0, 7, 29, 7)));
        assert_eq!(small_region_bbox(&g, i, 10), None);
    }
}
