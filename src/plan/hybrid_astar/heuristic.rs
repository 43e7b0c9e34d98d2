//! Admissible 2D cost-to-go for the default objective: one Dijkstra from the goal over the grid,
//! computed once per goal (the "holonomic with obstacles" heuristic of Dolgov et al. 2008, made
//! cost-aware as in Nav2 Smac).
//!
//! # Field
//! [`CostWeights::cost_2d`] bounds the per-horizontal-metre cost of any flight element from below
//! (flight altitude ≥ terrain + margin; climb and the vertical part of length are ≥ 0). It is
//! monotone non-decreasing in both the valley distance and the terrain elevation. For each cell
//! the field is evaluated with the **minimum** valley distance and the minimum terrain elevation
//! over its 3×3 neighbourhood (valid cells only): `f(C)`.
//!
//! # Proof sketch of admissibility
//! 1. The planner integrates cost at sample points `p_i` at most a quarter cell apart, charging
//!    segment `i` the field at its end `p_i`. The bilinear values at `p_i` are convex
//!    combinations of four cell-centre values whose centres are within one cell (per axis, in
//!    whole cells) of every cell touched by a point within a quarter cell of `p_i`; by
//!    monotonicity `cost_2d(p_i) ≥ f(C)` for every cell `C` the segment passes through. So the
//!    planner's cost of any route is ≥ `∫ f ds` along its horizontal projection, `f` piecewise
//!    constant on cells.
//! 2. Dijkstra edges are the 16-connected moves (0°, 26.6°, 45°, … directions) with cost
//!    `length × min(f(A), f(B))` over their end cells `A`, `B`. A straight piece of curve can be
//!    followed by the two nearest move directions with length at most `κ = 1/cos(26.57°/2) ≈
//!    1.0275` times its own (the worst case lies midway between two adjacent directions), through
//!    cells within one cell of the piece, whose `f` is no larger than the field under the piece
//!    thanks to the 3×3 minimum. Hence `D(C) ≤ κ · (route cost + end allowances)`.
//! 3. The route starts at `p` inside cell `X` and ends at the goal inside cell `G`, not at their
//!    centres: the allowances are the half-diagonals `r = √2/2 · cell` at `f(X)` and `f(G)`.
//!
//! Therefore `h(p) = max(0, D(X)/κ − (f(X) + f(G))·r)` never exceeds the cost of a route from
//! `p`. The argument in step 2 is a sketch (the tube bound for curved, non-uniform paths is not
//! proved in full); `tests::heuristic_never_exceeds_sampled_straight_paths` and the property test
//! "route cost ≥ heuristic at start" check it numerically. The planner combines `h` by `max` with
//! `w_length ×` the 3D Euclidean distance, itself a lower bound of the length term.
//!
//! # Climb bound
//! A second, O(cells) pass gives for every cell the lowest altitude a flight to the goal must
//! reach somewhere ([`CostToGo::pass_at`]: the minimax over 8-connected cell paths of the 3×3
//! minimum terrain + margin, by a bucket queue over whole metres). The planner adds
//! `w_climb · max(pass, z_goal) − z` to the 2D bound: the climb term of the cost is separate from
//! the per-horizontal-metre field, so the sum stays a lower bound.
//!
//! No-fly (`NaN`) cells are impassable. Every flyable point lies in a valid cell and a continuous
//! flight moves between 4-adjacent valid cells (a bilinear sample next to a no-fly cell is
//! itself no-fly), so a diagonal move needs one valid side cell and a knight move both cells its
//! line crosses. The 4-connected moves are always present, so the graph is at least as
//! connected as reality: an infinite `D` proves the goal unreachable. (The knight rule can make
//! `D` slightly pessimistic right next to no-fly cells, where the continuous path squeezes past a
//! corner; this is the one place the bound is not strict.)

use crate::plan::queue::{AnyQueue, Frontier};
use crate::plan::{CostWeights, PlanError};
use crate::progress::Progress;
use crate::terrain::Terrain;
use crate::valley::ValleyMap;

/// Worst-case length ratio of a 16-connected grid path to a straight line.
pub const KAPPA_16: f64 = 1.027_5;

/// The 2D cost-to-go field from one goal.
#[derive(Debug, Clone)]
pub struct CostToGo {
    width: usize,
    height: usize,
    cell: f64,
    /// Dijkstra cost from each cell centre to the goal cell centre (INFINITY = unreachable).
    dist: Vec<f64>,
    /// Min-filtered per-metre lower bound per cell (INFINITY for no-fly cells).
    field: Vec<f64>,
    goal_allowance: f64,
    /// Lowest possible peak altitude (m, floored) of a flight from each cell to the goal cell:
    /// the minimax over 8-connected cell paths of `3×3-min terrain + margin` (NaN = unreachable).
    pass_m: Vec<f32>,
}

impl CostToGo {
    /// Runs the Dijkstra from the goal `(gx, gy)` (workspace metres). `margin` is H_safe and
    /// `z_ref` the altitude reference of the default objective.
    pub fn compute(
        terrain: &Terrain,
        valleys: &ValleyMap,
        weights: &CostWeights,
        margin: f64,
        z_ref: f64,
        goal: (f64, f64),
        progress: &mut dyn Progress,
    ) -> Result<Self, PlanError> {
        let w = terrain.width();
        let h = terrain.height();
        let cell = terrain.cell_size();
        let elev = terrain.elevation().data();
        let vd = valleys.distance_grid().data();
        let n = w * h;
        // 3x3 minima of terrain and valley distance over valid cells, separably (rows, then
        // columns); `f32::min` ignores NaN, so no-fly cells drop out of every minimum.
        let vmasked: Vec<f32> = elev
            .iter()
            .zip(vd.iter().chain(std::iter::repeat(&f32::INFINITY)))
            .map(|(&e, &v)| if e.is_nan() { f32::NAN } else { v })
            .collect();
        let tmin3 = min3x3(elev, w, h);
        let dmin3 = min3x3(&vmasked, w, h);
        let mut field = vec![f64::INFINITY; n];
        let mut tmin_grid = vec![f64::NAN; n];
        for i in 0..n {
            if elev[i].is_nan() {
                continue;
            }
            let tmin = f64::from(tmin3[i]);
            let dmin = if dmin3[i].is_nan() {
                f64::INFINITY
            } else {
                f64::from(dmin3[i])
            };
            field[i] = weights.cost_2d(dmin, tmin, margin, z_ref);
            tmin_grid[i] = tmin;
        }
        let (gc, gr) = terrain
            .cell_of(goal.0, goal.1)
            .ok_or_else(|| PlanError::InvalidGoal("goal is outside the workspace".to_string()))?;
        let g = gr * w + gc;
        let mut dist = vec![f64::INFINITY; n];
        progress.start("cost-to-go", n as u64);
        if field[g].is_finite() {
            dist[g] = 0.0;
            run_dijkstra(&field, w, h, cell, g, &mut dist, progress)?;
        }
        let pass_m = pass_field(&tmin_grid, w, h, margin, g);
        progress.finish();
        let r = std::f64::consts::FRAC_1_SQRT_2 * cell;
        Ok(Self {
            pass_m,
            width: w,
            height: h,
            cell,
            dist,
            goal_allowance: if field[g].is_finite() {
                field[g] * r
            } else {
                0.0
            },
            field,
        })
    }

    #[inline]
    fn index(&self, x: f64, y: f64) -> Option<usize> {
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        let c = (x / self.cell) as usize;
        let r = (self.height as f64 - y / self.cell).floor();
        if r < 0.0 || c > self.width {
            return None;
        }
        let r = (r as usize).min(self.height - 1);
        Some(r * self.width + c.min(self.width - 1))
    }

    /// Admissible lower bound (cost units) of the cost from `(x, y)` to the goal;
    /// `f64::INFINITY` when unreachable or outside.
    #[inline]
    pub fn at(&self, x: f64, y: f64) -> f64 {
        match self.index(x, y) {
            Some(i) => {
                let d = self.dist[i];
                if d.is_finite() {
                    (d / KAPPA_16
                        - self.field[i] * std::f64::consts::FRAC_1_SQRT_2 * self.cell
                        - self.goal_allowance)
                        .max(0.0)
                } else {
                    f64::INFINITY
                }
            }
            None => f64::INFINITY,
        }
    }

    /// Lower bound (m) of the altitude that any flight from `(x, y)` to the goal must reach at
    /// some check point: the lowest pass between them plus the margin; `f64::NEG_INFINITY`
    /// outside or when unreachable. The total ascent of such a flight from altitude `z` is at
    /// least `max(pass, z_goal) - z`.
    #[inline]
    pub fn pass_at(&self, x: f64, y: f64) -> f64 {
        match self.index(x, y) {
            Some(i) if !self.pass_m[i].is_nan() => f64::from(self.pass_m[i]),
            _ => f64::NEG_INFINITY,
        }
    }

    /// True when the cell of `(x, y)` is connected to the goal.
    pub fn reachable(&self, x: f64, y: f64) -> bool {
        self.at(x, y).is_finite()
    }
}

/// Minimum over the in-grid 3×3 neighbourhood of every cell, ignoring NaN (NaN only where the
/// whole neighbourhood is NaN).
fn min3x3(a: &[f32], w: usize, h: usize) -> Vec<f32> {
    let mut rows = vec![f32::NAN; w * h];
    for (src, dst) in a.chunks_exact(w).zip(rows.chunks_exact_mut(w)) {
        for (c, d) in dst.iter_mut().enumerate() {
            let lo = c.saturating_sub(1);
            let hi = (c + 1).min(w - 1);
            *d = src[lo..=hi].iter().fold(f32::NAN, |m, &v| m.min(v));
        }
    }
    let mut out = vec![f32::NAN; w * h];
    for r in 0..h {
        let lo = r.saturating_sub(1);
        let hi = (r + 1).min(h - 1);
        let dst = &mut out[r * w..(r + 1) * w];
        for rr in lo..=hi {
            for (d, &v) in dst.iter_mut().zip(&rows[rr * w..(rr + 1) * w]) {
                *d = d.min(v);
            }
        }
    }
    out
}

/// The 16-connected Dijkstra from `g` over the per-metre `field` (see the module docs for the
/// move set and the no-fly corner rules), driven by a bucket queue (exact heap as fallback,
/// [`crate::plan::queue`]);
/// interior cells skip the bounds checks.
fn run_dijkstra(
    field: &[f64],
    w: usize,
    h: usize,
    cell: f64,
    g: usize,
    dist: &mut [f64],
    progress: &mut dyn Progress,
) -> Result<(), PlanError> {
    // A copy of the field padded by two no-fly (infinite) cells on every side: neighbours are
    // plain offsets, and a move into or past no-fly cells fails its tests without bounds checks.
    const PAD: usize = 2;
    let pw = w + 2 * PAD;
    let mut pf = vec![f64::INFINITY; pw * (h + 2 * PAD)];
    for r in 0..h {
        pf[(r + PAD) * pw + PAD..(r + PAD) * pw + PAD + w]
            .copy_from_slice(&field[r * w..(r + 1) * w]);
    }
    let to_p = |i: usize| (i / w + PAD) * pw + i % w + PAD;
    let pwi = pw as isize;
    let s2 = std::f64::consts::SQRT_2 * cell;
    let s5 = 5f64.sqrt() * cell;
    // Axis moves: the target must be valid.
    let axis: [isize; 4] = [1, -1, pwi, -pwi];
    // Diagonals: target valid and one of the two side cells valid.
    let diag: [(isize, isize, isize); 4] =
        [(1, 1), (1, -1), (-1, 1), (-1, -1)].map(|(dc, dr)| (dr * pwi + dc, dc, dr * pwi));
    // Knight moves: target and both cells the line crosses valid.
    let knight: [(isize, isize, isize); 8] = [
        (1, 2),
        (2, 1),
        (-1, 2),
        (-2, 1),
        (1, -2),
        (2, -1),
        (-1, -2),
        (-2, -1),
    ]
    .map(|(dc, dr): (isize, isize)| {
        let (a, b) = if dc.abs() == 2 {
            (dc / 2, dr * pwi + dc / 2)
        } else {
            (dr / 2 * pwi, dr / 2 * pwi + dc)
        };
        (dr * pwi + dc, a, b)
    });
    // Edge costs lie in [cell · min f, √5 · cell · max f]: a bucket queue when that ratio is
    // moderate (same labels as a heap, see `crate::plan::queue`).
    let (fmin, fmax) = field
        .iter()
        .filter(|f| f.is_finite())
        .fold((f64::INFINITY, 0f64), |(a, b), &f| (a.min(f), b.max(f)));
    let mut pd = vec![f64::INFINITY; pf.len()];
    let mut queue = AnyQueue::new(cell * fmin, s5 * fmax, pf.len());
    let pg = to_p(g);
    pd[pg] = 0.0;
    queue.push(0.0, pg);
    let mut settled = 0u64;
    while let Some(i) = queue.pop(&pd) {
        let d = pd[i];
        settled += 1;
        if settled % 65_536 == 0 {
            progress.advance(65_536);
            if progress.is_cancelled() {
                progress.finish();
                return Err(PlanError::Cancelled);
            }
        }
        let fi = pf[i];
        let ii = i as isize;
        let mut relax = |j: usize, len: f64| {
            let fj = pf[j];
            if !fj.is_finite() {
                return; // no-fly target (min with fi would hide it)
            }
            let nd = d + len * fi.min(fj);
            if nd < pd[j] {
                pd[j] = nd;
                queue.push(nd, j);
            }
        };
        for off in axis {
            relax((ii + off) as usize, cell);
        }
        // A flight cannot cut between no-fly cells: a diagonal needs one valid side cell, a
        // knight move both cells its line crosses.
        for (off, a, b) in diag {
            if pf[(ii + a) as usize].min(pf[(ii + b) as usize]).is_finite() {
                relax((ii + off) as usize, s2);
            }
        }
        for (off, a, b) in knight {
            if pf[(ii + a) as usize].max(pf[(ii + b) as usize]).is_finite() {
                relax((ii + off) as usize, s5);
            }
        }
    }
    for r in 0..h {
        dist[r * w..(r + 1) * w]
            .copy_from_slice(&pd[(r + PAD) * pw + PAD..(r + PAD) * pw + PAD + w]);
    }
    Ok(())
}

/// Minimax ("bottleneck") field from the goal cell `g`: for every cell, the smallest possible
/// maximum of `tmin + margin` over 8-connected paths of valid cells to `g` (NaN where `tmin` is
/// NaN or unreachable). Values are floored to whole metres so a bucket queue over the
/// elevation range makes it O(cells); flooring only lowers the bound.
///
/// Why it bounds a route's peak: consecutive check points of a route are at most a quarter
/// cell apart, so the cells holding them form an 8-connected path from the start cell to the
/// goal cell; at a check point in cell `C` the aircraft is at least at bilinear terrain +
/// margin, and the bilinear value there mixes cell centres of `C`'s 3×3 neighbourhood, so it
/// is ≥ `tmin(C)`.
fn pass_field(tmin: &[f64], w: usize, h: usize, margin: f64, g: usize) -> Vec<f32> {
    let n = w * h;
    let mut out = vec![f32::NAN; n];
    if tmin[g].is_nan() {
        return out;
    }
    let lo = tmin
        .iter()
        .filter(|v| !v.is_nan())
        .fold(f64::INFINITY, |a, &v| a.min(v));
    let hi = tmin
        .iter()
        .filter(|v| !v.is_nan())
        .fold(f64::NEG_INFINITY, |a, &v| a.max(v));
    if !(lo.is_finite() && hi.is_finite()) {
        return out; // a workspace holds finite elevations only; no bound rather than a panic
    }
    let base = (lo + margin).floor();
    // Bucket width: whole metres, widened so the bucket count stays bounded whatever the
    // elevation range (flooring to a coarser step only lowers the bound).
    const MAX_BUCKETS: f64 = (1u32 << 20) as f64;
    let step = ((hi - lo + 2.0) / MAX_BUCKETS).ceil().max(1.0);
    // Bucket (steps above `base`) of every cell; u32::MAX = no-fly or already queued.
    const OUT: u32 = u32::MAX;
    let mut key: Vec<u32> = tmin
        .iter()
        .map(|&v| {
            if v.is_nan() {
                OUT
            } else {
                (((v + margin - base) / step).floor() as u32).min(MAX_BUCKETS as u32)
            }
        })
        .collect();
    let nb = key
        .iter()
        .filter(|&&k| k != OUT)
        .max()
        .map_or(0, |&k| k as usize)
        + 1;
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); nb];
    let kg = key[g];
    out[g] = (base + step * f64::from(kg)) as f32;
    buckets[kg as usize].push(g as u32);
    key[g] = OUT;
    let mut b = 0;
    while b < nb {
        let Some(i) = buckets[b].pop() else {
            b += 1;
            continue;
        };
        let i = i as usize;
        let (c, r) = (i % w, i / w);
        for rr in r.saturating_sub(1)..=(r + 1).min(h - 1) {
            for cc in c.saturating_sub(1)..=(c + 1).min(w - 1) {
                let j = rr * w + cc;
                let kj = key[j];
                if kj == OUT {
                    continue;
                }
                key[j] = OUT;
                let v = kj.max(b as u32);
                out[j] = (base + step * f64::from(v)) as f32;
                buckets[v as usize].push(j as u32);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use crate::progress::NoProgress;

    #[test]
    fn heuristic_never_exceeds_sampled_straight_paths() {
        let t = Terrain::from_fn(60, 50, 30.0, "hills", |x, y| {
            200.0 + 80.0 * (x / 170.0).sin() * (y / 230.0).cos() + 0.05 * x
        })
        .unwrap();
        let mask = Grid::from_fn(60, 50, |c, r| c == 30 || r == 10);
        let vm = ValleyMap::from_mask(&t, mask, Grid::new(60, 50, 0.0), "t");
        let w = CostWeights::default();
        let margin = 50.0;
        let z_ref = t.elevation_range().0 + margin;
        let goal = (1234.0, 987.0);
        let h = CostToGo::compute(&t, &vm, &w, margin, z_ref, goal, &mut NoProgress).unwrap();
        let step = t.cell_size() / 4.0;
        let mut seed = 11u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..400 {
            let p = (1.0 + rnd() * 1797.0, 1.0 + rnd() * 1497.0);
            // Straight path at terrain + margin, costed like the planner.
            let d = (goal.0 - p.0).hypot(goal.1 - p.1);
            let n = (d / step).ceil().max(1.0) as usize;
            let mut cost = 0.0;
            for k in 1..=n {
                let t1 = k as f64 / n as f64;
                let x = p.0 + t1 * (goal.0 - p.0);
                let y = p.1 + t1 * (goal.1 - p.1);
                let g = t.elevation_at(x, y).unwrap();
                cost += w.cost_2d(vm.distance_at(x, y), g, margin, z_ref) * d / n as f64;
            }
            assert!(
                h.at(p.0, p.1) <= cost + 1e-9,
                "{p:?}: {} > {cost}",
                h.at(p.0, p.1)
            );
        }
    }

    #[test]
    fn pass_bounds_the_ridge_between_start_and_goal() {
        // A north-south ridge at x = 900 m rising to 400 m, with a saddle at 250 m.
        let t = Terrain::from_fn(60, 40, 30.0, "ridge", |x, y| {
            let ridge = (1.0 - ((x - 900.0) / 120.0).powi(2)).max(0.0);
            let top = if (500.0..700.0).contains(&y) {
                250.0
            } else {
                400.0
            };
            100.0 + (top - 100.0) * ridge
        })
        .unwrap();
        let vm = ValleyMap::from_mask(&t, Grid::new(60, 40, false), Grid::new(60, 40, 0.0), "none");
        let margin = 50.0;
        let h = CostToGo::compute(
            &t,
            &vm,
            &CostWeights::default(),
            margin,
            150.0,
            (1500.0, 600.0),
            &mut NoProgress,
        )
        .unwrap();
        // From the west side every flight crosses the ridge, at best over the saddle.
        let west = h.pass_at(300.0, 300.0);
        assert!(west <= 250.0 + margin + 1e-9, "{west}");
        // The 3x3 minimum lowers the saddle a little, never below the flanks it rises from.
        assert!(west >= 200.0 + margin, "{west}");
        // On the goal's side of the ridge the pass is only the local terrain.
        assert!(h.pass_at(1400.0, 300.0) <= 100.0 + margin + 1e-9);
        assert_eq!(h.pass_at(-5.0, 300.0), f64::NEG_INFINITY);
    }

    #[test]
    fn enclosed_goal_is_unreachable() {
        let t = Terrain::from_fn(30, 30, 30.0, "ring", |x, y| {
            let r = (x - 450.0).hypot(y - 450.0);
            if (150.0..200.0).contains(&r) {
                f64::NAN
            } else {
                100.0
            }
        })
        .unwrap();
        let vm = ValleyMap::from_mask(&t, Grid::new(30, 30, false), Grid::new(30, 30, 0.0), "none");
        let h = CostToGo::compute(
            &t,
            &vm,
            &CostWeights::default(),
            50.0,
            150.0,
            (450.0, 450.0),
            &mut NoProgress,
        )
        .unwrap();
        assert!(h.reachable(460.0, 440.0));
        assert!(!h.reachable(50.0, 50.0));
    }
}
