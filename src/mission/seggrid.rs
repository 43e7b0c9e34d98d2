//! A uniform grid over the segments of a 2D polyline, for the reducer's nearest-segment and
//! within-distance queries restricted to a window of segment indices.
//!
//! Every query returns exactly what a linear scan of the window returns: [`SegGrid::nearest`]
//! the lexicographically smallest (squared distance, segment index) — the first minimum of an
//! ascending scan — and [`SegGrid::any_within`] whether some segment lies within the distance.
//! The grid only chooses which segments to look at: all segments that can reach the answer are
//! examined (proof in the comments), and a query whose grid walk would cost more than the
//! window's linear scan does the linear scan instead.

/// A 2D point (workspace metres).
pub(crate) type P2 = (f64, f64);

/// Squared distance from `p` to segment `a`–`b` and the segment parameter of the nearest point.
#[inline]
pub(crate) fn seg_dist2(p: P2, a: P2, b: P2) -> (f64, f64) {
    let ab = (b.0 - a.0, b.1 - a.1);
    let l2 = ab.0 * ab.0 + ab.1 * ab.1;
    let t = if l2 > 0.0 {
        (((p.0 - a.0) * ab.0 + (p.1 - a.1) * ab.1) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let d = (p.0 - (a.0 + t * ab.0), p.1 - (a.1 + t * ab.1));
    (d.0 * d.0 + d.1 * d.1, t)
}

/// `v.floor() as i64` (saturating, NaN → 0) without the libm call `floor` is on targets
/// without SSE4.1: the truncation, one less when it lies above `v`.
#[inline]
fn floor_i64(v: f64) -> i64 {
    let t = v as i64;
    if (t as f64) > v {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// Cells a segment's bounding box may cover before the segment goes on the "long" list
/// (examined by every query).
const LONG_CELLS: usize = 16;
/// Extra distance (m) in the grid's geometric bounds, far above any rounding of the cell
/// arithmetic on workspace coordinates.
const SLACK_M: f64 = 1e-3;
/// Windows this short are scanned linearly.
const LINEAR_BELOW: usize = 24;

/// Segments of a polyline bucketed by the grid cells their bounding boxes cover.
#[derive(Debug, Clone)]
pub(crate) struct SegGrid {
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    /// Offsets into `segs` per cell (`nx * ny + 1` entries).
    start: Vec<u32>,
    /// Segment indices per cell, ascending.
    segs: Vec<u32>,
    /// Segments whose boxes cover more than [`LONG_CELLS`] cells, ascending.
    long: Vec<u32>,
    /// The polyline's points.
    pts: Vec<P2>,
}

impl SegGrid {
    /// Grid over the segments `pts[j]`–`pts[j + 1]` with cells of about `cell_m` metres (larger
    /// when the box of the points would need more than four cells per segment). Points must be
    /// finite.
    pub(crate) fn new(pts: Vec<P2>, cell_m: f64) -> Self {
        let nseg = pts.len().saturating_sub(1);
        let (mut x0, mut y0, mut x1, mut y1) = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for p in &pts {
            x0 = x0.min(p.0);
            y0 = y0.min(p.1);
            x1 = x1.max(p.0);
            y1 = y1.max(p.1);
        }
        if nseg == 0 || !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
            return Self {
                x0: 0.0,
                y0: 0.0,
                cell: 1.0,
                nx: 0,
                ny: 0,
                start: vec![0],
                segs: Vec::new(),
                long: (0..nseg as u32).collect(),
                pts,
            };
        }
        let (w, h) = (x1 - x0, y1 - y0);
        // Bound the cell count by the input: at most 4 cells per segment (plus a few).
        let max_cells = (4 * nseg + 16) as f64;
        let mut cell = if cell_m.is_finite() && cell_m > 0.0 {
            cell_m
        } else {
            1.0
        };
        cell = cell.max((w * h / max_cells).sqrt()).max(1e-6);
        let dims = |c: f64| ((w / c).floor() as usize + 1, (h / c).floor() as usize + 1);
        let (mut nx, mut ny) = dims(cell);
        while (nx as f64) * (ny as f64) > max_cells.max(1.0) * 1.5 {
            cell *= 1.25;
            (nx, ny) = dims(cell);
        }
        let mut me = Self {
            x0,
            y0,
            cell,
            nx,
            ny,
            start: Vec::new(),
            segs: Vec::new(),
            long: Vec::new(),
            pts,
        };
        // Two passes: count per cell, then fill (segment indices ascending in each cell).
        let mut count = vec![0u32; nx * ny + 1];
        let mut boxes: Vec<Option<(usize, usize, usize, usize)>> = Vec::with_capacity(nseg);
        for j in 0..nseg {
            let (a, b) = (me.pts[j], me.pts[j + 1]);
            let (i0, k0) = me.cell_of((a.0.min(b.0), a.1.min(b.1)));
            let (i1, k1) = me.cell_of((a.0.max(b.0), a.1.max(b.1)));
            let (i0, i1) = (me.clamp_x(i0), me.clamp_x(i1));
            let (k0, k1) = (me.clamp_y(k0), me.clamp_y(k1));
            if (i1 - i0 + 1) * (k1 - k0 + 1) > LONG_CELLS {
                me.long.push(j as u32);
                boxes.push(None);
                continue;
            }
            for k in k0..=k1 {
                for i in i0..=i1 {
                    count[k * nx + i] += 1;
                }
            }
            boxes.push(Some((i0, i1, k0, k1)));
        }
        let mut start = vec![0u32; nx * ny + 1];
        for c in 0..nx * ny {
            start[c + 1] = start[c] + count[c];
        }
        let mut fill = start.clone();
        let mut segs = vec![0u32; start[nx * ny] as usize];
        for (j, bx) in boxes.iter().enumerate() {
            if let Some((i0, i1, k0, k1)) = *bx {
                for k in k0..=k1 {
                    for i in i0..=i1 {
                        let c = k * nx + i;
                        segs[fill[c] as usize] = j as u32;
                        fill[c] += 1;
                    }
                }
            }
        }
        me.start = start;
        me.segs = segs;
        me
    }

    /// The polyline's points.
    pub(crate) fn points(&self) -> &[P2] {
        &self.pts
    }

    /// Unclamped cell indices of `p`.
    fn cell_of(&self, p: P2) -> (i64, i64) {
        (
            floor_i64((p.0 - self.x0) / self.cell),
            floor_i64((p.1 - self.y0) / self.cell),
        )
    }
    fn clamp_x(&self, i: i64) -> usize {
        i.clamp(0, self.nx as i64 - 1) as usize
    }
    fn clamp_y(&self, k: i64) -> usize {
        k.clamp(0, self.ny as i64 - 1) as usize
    }
    fn cell_segs(&self, i: usize, k: usize) -> &[u32] {
        let c = k * self.nx + i;
        &self.segs[self.start[c] as usize..self.start[c + 1] as usize]
    }
    fn seg(&self, j: usize) -> (P2, P2) {
        (self.pts[j], self.pts[j + 1])
    }

    /// Linear scan of segments `lo..hi`: the first minimum of the squared distance.
    fn nearest_linear(&self, q: P2, lo: usize, hi: usize) -> (f64, usize, f64) {
        let mut best = (f64::INFINITY, lo, 0.0);
        for j in lo..hi {
            let (a, b) = self.seg(j);
            let (d2, t) = seg_dist2(q, a, b);
            if d2 < best.0 {
                best = (d2, j, t);
            }
        }
        best
    }

    /// The segment of `lo..hi` nearest to `q`: (squared distance, index, parameter), the
    /// smallest index among equal distances — exactly a linear scan's first minimum.
    /// `lo < hi ≤ points − 1` is required.
    pub(crate) fn nearest(&self, q: P2, lo: usize, hi: usize) -> (f64, usize, f64) {
        debug_assert!(lo < hi && hi < self.pts.len());
        if hi - lo < LINEAR_BELOW || self.nx == 0 {
            return self.nearest_linear(q, lo, hi);
        }
        let budget = 2 * (hi - lo);
        let mut work = 0usize;
        let mut best = (f64::INFINITY, usize::MAX, 0.0);
        let consider = |j: usize, best: &mut (f64, usize, f64)| {
            if j >= lo && j < hi {
                let (a, b) = self.seg(j);
                let (d2, t) = seg_dist2(q, a, b);
                if d2 < best.0 || (d2 == best.0 && j < best.1) {
                    *best = (d2, j, t);
                }
            }
        };
        for &j in &self.long {
            consider(j as usize, &mut best);
        }
        work += self.long.len();
        let (cx, cy) = self.cell_of(q);
        let (nx, ny) = (self.nx as i64, self.ny as i64);
        // Chebyshev distance (in cells) from q's cell to the farthest grid cell: after that
        // ring every cell has been visited.
        let k_max = (cx.max(nx - 1 - cx))
            .max(cx - (nx - 1))
            .max(cy.max(ny - 1 - cy))
            .max(cy - (ny - 1))
            .max(0);
        let k_min = (-cx).max(cx - (nx - 1)).max(-cy).max(cy - (ny - 1)).max(0);
        let mut k = k_min;
        while k <= k_max {
            // Ring k: cells at Chebyshev distance exactly k from (cx, cy), clipped to the grid.
            let visit = |i: i64, j: i64, best: &mut (f64, usize, f64), work: &mut usize| {
                if (0..nx).contains(&i) && (0..ny).contains(&j) {
                    let s = self.cell_segs(i as usize, j as usize);
                    *work += 1 + s.len();
                    for &sj in s {
                        consider(sj as usize, best);
                    }
                }
            };
            if k == 0 {
                visit(cx, cy, &mut best, &mut work);
            } else {
                let (ia, ib) = ((cx - k).max(0), (cx + k).min(nx - 1));
                for i in ia..=ib {
                    visit(i, cy - k, &mut best, &mut work);
                    visit(i, cy + k, &mut best, &mut work);
                }
                let (ja, jb) = ((cy - k + 1).max(0), (cy + k - 1).min(ny - 1));
                for j in ja..=jb {
                    visit(cx - k, j, &mut best, &mut work);
                    visit(cx + k, j, &mut best, &mut work);
                }
            }
            // Cells not yet visited are at Chebyshev distance ≥ k + 1 from q's cell, so every
            // point in them is at least k cells from q: segments there (registered in every
            // cell their box covers, which includes the cell of each of their points) are
            // farther than the best when k·cell exceeds its distance, ties included.
            if best.1 != usize::MAX && (k as f64) * self.cell > best.0.sqrt() + SLACK_M {
                return best;
            }
            if work > budget {
                return self.nearest_linear(q, lo, hi);
            }
            k += 1;
        }
        if best.1 == usize::MAX {
            return self.nearest_linear(q, lo, hi);
        }
        best
    }

    /// [`Self::nearest`] seeded by the segments around `*hint` (e.g. the previous query's
    /// answer): their distance bounds the search to the cells within it. The same answer as
    /// [`Self::nearest`]; the answer's index is stored in `*hint`.
    pub(crate) fn nearest_from(
        &self,
        q: P2,
        lo: usize,
        hi: usize,
        hint: &mut usize,
    ) -> (f64, usize, f64) {
        debug_assert!(lo < hi && hi < self.pts.len());
        let best = self.nearest_seeded(q, lo, hi, *hint);
        *hint = best.1;
        best
    }

    fn nearest_seeded(&self, q: P2, lo: usize, hi: usize, hint: usize) -> (f64, usize, f64) {
        if hi - lo < LINEAR_BELOW || self.nx == 0 {
            return self.nearest_linear(q, lo, hi);
        }
        let h = hint.clamp(lo, hi - 1);
        let mut best = (f64::INFINITY, usize::MAX, 0.0);
        let consider = |j: usize, best: &mut (f64, usize, f64)| {
            if j >= lo && j < hi {
                let (a, b) = self.seg(j);
                let (d2, t) = seg_dist2(q, a, b);
                if d2 < best.0 || (d2 == best.0 && j < best.1) {
                    *best = (d2, j, t);
                }
            }
        };
        for j in h.saturating_sub(1)..(h + 3).min(hi) {
            consider(j, &mut best);
        }
        for &j in &self.long {
            consider(j as usize, &mut best);
        }
        // Every segment at most the seed's distance from q has a point in the box q ± that
        // distance, whose cell the segment is registered in.
        let r = best.0.sqrt() + SLACK_M;
        let (i0, k0) = self.cell_of((q.0 - r, q.1 - r));
        let (i1, k1) = self.cell_of((q.0 + r, q.1 + r));
        if i1 < 0 || k1 < 0 || i0 >= self.nx as i64 || k0 >= self.ny as i64 {
            return best;
        }
        let (i0, i1, k0, k1) = (
            self.clamp_x(i0),
            self.clamp_x(i1),
            self.clamp_y(k0),
            self.clamp_y(k1),
        );
        if (i1 - i0 + 1) * (k1 - k0 + 1) > 2 * (hi - lo) {
            return self.nearest(q, lo, hi);
        }
        for k in k0..=k1 {
            for i in i0..=i1 {
                for &j in self.cell_segs(i, k) {
                    consider(j as usize, &mut best);
                }
            }
        }
        best
    }

    /// Some segment of `lo..hi` within `tol` of `q` (the comparison `sqrt(d²) ≤ tol`), or
    /// `None`; exactly whether a linear scan finds one. `lo < hi ≤ points − 1` is required.
    pub(crate) fn any_within(&self, q: P2, lo: usize, hi: usize, tol: f64) -> Option<usize> {
        debug_assert!(lo < hi && hi < self.pts.len());
        let hit = |j: usize| {
            let (a, b) = self.seg(j);
            seg_dist2(q, a, b).0.sqrt() <= tol
        };
        let linear = || (lo..hi).find(|&j| hit(j));
        if hi - lo < LINEAR_BELOW || self.nx == 0 || !tol.is_finite() {
            return linear();
        }
        for &j in &self.long {
            let j = j as usize;
            if j >= lo && j < hi && hit(j) {
                return Some(j);
            }
        }
        // A segment within tol of q has a point in the box q ± tol, whose cell the segment is
        // registered in.
        let r = tol + SLACK_M;
        let (i0, k0) = self.cell_of((q.0 - r, q.1 - r));
        let (i1, k1) = self.cell_of((q.0 + r, q.1 + r));
        if i1 < 0 || k1 < 0 || i0 >= self.nx as i64 || k0 >= self.ny as i64 {
            return None;
        }
        let (i0, i1, k0, k1) = (
            self.clamp_x(i0),
            self.clamp_x(i1),
            self.clamp_y(k0),
            self.clamp_y(k1),
        );
        if (i1 - i0 + 1) * (k1 - k0 + 1) > 2 * (hi - lo) {
            return linear();
        }
        for k in k0..=k1 {
            for i in i0..=i1 {
                for &j in self.cell_segs(i, k) {
                    let j = j as usize;
                    if j >= lo && j < hi && hit(j) {
                        return Some(j);
                    }
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_i64_is_floor_as_i64() {
        let mut v = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            -1.5,
            2.999_999_999_999,
            -2.000_000_000_001,
            1e300,
            -1e300,
            9.3e18,
            -9.3e18,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
        ];
        let mut x = 0x2545_f491_4f6c_dd1d_u64;
        for _ in 0..10_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            v.push((x as f64 / u64::MAX as f64 - 0.5) * 1e6);
        }
        for v in v {
            assert_eq!(floor_i64(v), v.floor() as i64, "{v}");
        }
    }

    /// A deterministic pseudo-random polyline (a wandering walk that crosses itself).
    fn walk(n: usize, seed: u64, step: f64) -> Vec<P2> {
        let mut s = seed;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut x, mut y, mut h) = (0.0, 0.0, 0.0f64);
        let mut out = vec![(x, y)];
        for _ in 0..n {
            h += (rnd() - 0.5) * 1.2;
            let l = step * (0.2 + rnd() * 1.6);
            x += l * h.cos();
            y += l * h.sin();
            out.push((x, y));
        }
        // A few long segments too.
        out.push((x + 900.0, y - 700.0));
        out.push((x - 300.0, y + 50.0));
        out
    }

    #[test]
    fn queries_match_linear_scans_exactly() {
        for seed in 1..6u64 {
            let pts = walk(600, seed * 7919, 8.0);
            let g = SegGrid::new(pts.clone(), 25.0);
            let n = pts.len();
            let mut s = seed;
            let mut rnd = || {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 11) as f64 / (1u64 << 53) as f64
            };
            for _ in 0..3000 {
                let base = pts[(rnd() * n as f64) as usize % n];
                let q = (
                    base.0 + (rnd() - 0.5) * 300.0,
                    base.1 + (rnd() - 0.5) * 300.0,
                );
                let lo = (rnd() * (n - 1) as f64) as usize % (n - 1);
                let hi = (lo + 1 + (rnd() * n as f64) as usize).min(n - 1);
                let a = g.nearest(q, lo, hi);
                let b = g.nearest_linear(q, lo, hi);
                assert_eq!(
                    (a.0, a.1, a.2),
                    (b.0, b.1, b.2),
                    "q {q:?} window {lo}..{hi}"
                );
                let mut hint = (rnd() * n as f64) as usize;
                let c = g.nearest_from(q, lo, hi, &mut hint);
                assert_eq!(
                    (c.0, c.1, c.2),
                    (b.0, b.1, b.2),
                    "seeded, q {q:?} {lo}..{hi}"
                );
                assert_eq!(hint, b.1);
                let tol = rnd() * 60.0;
                let lin = (lo..hi).any(|j| seg_dist2(q, pts[j], pts[j + 1]).0.sqrt() <= tol);
                assert_eq!(g.any_within(q, lo, hi, tol).is_some(), lin);
            }
            // Far outside the points' box.
            let q = (1e5, -3e4);
            assert_eq!(g.nearest(q, 0, n - 1), g.nearest_linear(q, 0, n - 1));
            assert!(g.any_within(q, 0, n - 1, 10.0).is_none());
        }
    }

    #[test]
    fn degenerate_polylines() {
        let g = SegGrid::new(vec![(1.0, 1.0), (1.0, 1.0)], 10.0);
        assert_eq!(g.nearest((4.0, 5.0), 0, 1).0, 25.0);
        let g = SegGrid::new(vec![(0.0, 0.0); 40], 10.0);
        assert_eq!(g.nearest((3.0, 4.0), 0, 39).1, 0);
        assert!(g.any_within((3.0, 4.0), 0, 39, 5.0).is_some());
    }
}
