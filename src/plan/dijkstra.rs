//! Grid Dijkstra baselines (Dijkstra 1959) on the terrain cells, with two objectives:
//!
//! - [`Dijkstra`] (`dijkstra`): the classic baseline, the shortest path **over the terrain
//!   surface** flown at clearance. Edge cost between neighbouring cell centres is the 3D chord
//!   length `sqrt(ds² + dz²)` with `dz` the difference of the cells' terrain elevations (m).
//! - [`DijkstraValley`] (`dijkstra-valley`): the same valley objective as Hybrid A*'s default,
//!   without kinematics. Edge cost is the mean of the two end cells' per-metre 2D cost
//!   [`crate::plan::CostWeights::cost_2d`] (trapezoid rule) times the horizontal length `ds`.
//!   This is the exact optimum of that objective over the grid graph, so it bounds from below
//!   what any flyable (turn-limited) route of the same objective can achieve, up to the
//!   discretisation of the graph.
//!
//! # Graph
//! Nodes are cell centres. Connectivity is a parameter: 8-connected (the default: axis and
//! diagonal moves, worst-case length excess over the Euclidean distance 8.2 %) or 16-connected
//! (adds the eight knight moves, worst-case excess 2.7 %, about twice the work per node).
//! A cell is passable when it and its in-grid 8 neighbours have valid elevation: bilinear terrain
//! is only defined where all four surrounding cell centres are valid, and this one-cell erosion
//! of the no-fly area guarantees that every edge between passable cells (knight moves included)
//! lies over valid terrain.
//!
//! The exact start and goal are joined to the nearest passable cell centre among the cell that
//! contains them and its 8 neighbours (the joining segment must be over valid terrain); those
//! connectors are costed with the same objective along the straight segment.
//!
//! # Implementation
//! A copy of the per-cell data padded by two cells, so neighbours are plain index offsets;
//! impassable cells (padding included) carry an infinite cost (valley) or a `NaN` elevation
//! (surface), so an edge into them never relaxes and the hot loop has no passability test. One
//! flat array of `(distance, parent)` pairs, and a binary heap keyed by the bit pattern of
//! non-negative `f64` costs (ordered as `u64`, ties by cell index) with lazy deletion, measured
//! faster than a radix heap at this size (the frontier is small); an early exit when the goal
//! cell is settled. The node budget and wall time are
//! checked every 16 384 expansions. Altitude comes from [`crate::plan::profile`]; like every 2D
//! planner this one ignores the turning radius, which the flyability checker reports.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::heap::{CoarseKeys, QuadHeap};
use super::profile::{endpoints, route_from_path, segment_cost_2d, segment_flyable, z_ref};
use super::{PlanError, Planner, Problem, Route, SearchStats};
use crate::progress::Progress;

/// Grid neighbourhood of the Dijkstra baselines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Connectivity {
    /// Axis and diagonal moves.
    #[default]
    Eight,
    /// Axis, diagonal and knight (1, 2) moves.
    Sixteen,
}

/// Parameters of both Dijkstra planners.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DijkstraParams {
    /// Neighbourhood (default 8-connected).
    pub connectivity: Connectivity,
}

impl DijkstraParams {
    /// Nothing can be out of range today; kept for the parameter-struct convention.
    pub fn validate(&self) -> Result<(), PlanError> {
        Ok(())
    }
}

/// Shortest path over the terrain surface (`dijkstra`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Dijkstra {
    /// Parameters.
    pub params: DijkstraParams,
}

/// Exact 2D optimum of the default valley objective (`dijkstra-valley`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DijkstraValley {
    /// Parameters.
    pub params: DijkstraParams,
}

impl Planner for Dijkstra {
    fn name(&self) -> &'static str {
        "dijkstra"
    }
    fn plan(&self, problem: &Problem<'_>, progress: &mut dyn Progress) -> Result<Route, PlanError> {
        plan_grid(
            problem,
            self.params,
            Objective::Surface,
            self.name(),
            progress,
        )
    }
}

impl Planner for DijkstraValley {
    fn name(&self) -> &'static str {
        "dijkstra-valley"
    }
    fn plan(&self, problem: &Problem<'_>, progress: &mut dyn Progress) -> Result<Route, PlanError> {
        plan_grid(
            problem,
            self.params,
            Objective::Valley,
            self.name(),
            progress,
        )
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Objective {
    Surface,
    Valley,
}

/// Neighbour offsets `(dc, dr)` and their horizontal lengths in cells.
fn neighbours(conn: Connectivity) -> Vec<(isize, isize, f64)> {
    let mut v = vec![];
    for (dc, dr) in [
        (1, 0),
        (-1, 0),
        (0, 1),
        (0, -1),
        (1, 1),
        (1, -1),
        (-1, 1),
        (-1, -1),
    ] {
        v.push((dc, dr, ((dc * dc + dr * dr) as f64).sqrt()));
    }
    if conn == Connectivity::Sixteen {
        for (dc, dr) in [
            (1, 2),
            (2, 1),
            (-1, 2),
            (-2, 1),
            (1, -2),
            (2, -1),
            (-1, -2),
            (-2, -1),
        ] {
            v.push((dc, dr, ((dc * dc + dr * dr) as f64).sqrt()));
        }
    }
    v
}

/// Passable cells: valid elevation in the cell and in its in-grid 8-neighbourhood.
fn passable_cells(elev: &[f32], w: usize, h: usize) -> Vec<bool> {
    if w == 0 || h == 0 || elev.len() != w * h {
        return vec![false; elev.len()];
    }
    let valid: Vec<bool> = elev.iter().map(|v| v.is_finite()).collect();
    // Row-wise 3-and, then column-wise; written as zips of shifted slices so both vectorise.
    let mut rows = vec![false; w * h];
    for (src, dst) in valid.chunks_exact(w).zip(rows.chunks_exact_mut(w)) {
        if w == 1 {
            dst[0] = src[0];
            continue;
        }
        dst[0] = src[0] & src[1];
        dst[w - 1] = src[w - 2] & src[w - 1];
        for (((d, &a), &b), &c) in dst[1..w - 1]
            .iter_mut()
            .zip(&src[..w - 2])
            .zip(&src[1..w - 1])
            .zip(&src[2..])
        {
            *d = a & b & c;
        }
    }
    let mut out = vec![false; w * h];
    for (r, dst) in out.chunks_exact_mut(w).enumerate() {
        let (lo, hi) = (r.saturating_sub(1), (r + 1).min(h - 1));
        let (a, b, c) = (
            &rows[lo * w..][..w],
            &rows[r * w..][..w],
            &rows[hi * w..][..w],
        );
        for (((d, &x), &y), &z) in dst.iter_mut().zip(a).zip(b).zip(c) {
            *d = x & y & z;
        }
    }
    out
}

/// Width of the impassable border of the search grids: the longest move (a knight move) spans
/// two cells.
const PAD: usize = 2;

/// A `w` x `h` raster padded by [`PAD`] cells of `fill` on every side; `row(i0, out)` writes
/// the row starting at unpadded index `i0` into `out` (`w` values).
fn padded<T: Copy>(w: usize, h: usize, fill: T, mut row: impl FnMut(usize, &mut [T])) -> Vec<T> {
    let pw = w + 2 * PAD;
    let mut out = vec![fill; pw * (h + 2 * PAD)];
    for r in 0..h {
        let d = (r + PAD) * pw + PAD;
        row(r * w, &mut out[d..d + w]);
    }
    out
}

fn plan_grid(
    problem: &Problem<'_>,
    params: DijkstraParams,
    objective: Objective,
    name: &'static str,
    progress: &mut dyn Progress,
) -> Result<Route, PlanError> {
    params.validate()?;
    let (start, goal) = endpoints(problem)?;
    let t0 = Instant::now();
    let terrain = problem.terrain;
    let (w, h) = (terrain.width(), terrain.height());
    if (w + 4) * (h + 4) >= u32::MAX as usize {
        return Err(PlanError::InvalidParameter(format!(
            "workspace of {w} x {h} cells is too large for the grid planners"
        )));
    }
    let cell = terrain.cell_size();
    let elev = terrain.elevation().data();
    let passable = passable_cells(elev, w, h);
    let zr = z_ref(problem);
    let margin = problem.aircraft.safety_margin_m;
    // Search grids padded by two impassable cells on every side: neighbour indices are then
    // plain offsets, with no bounds tests or divisions in the hot loop. Impassable and padding
    // cells start at distance -inf, so the relaxation prefilter skips them before their
    // (meaningless) edge cost is ever evaluated.
    let mut dist = padded(w, h, f64::NEG_INFINITY, |i0, out| {
        for (d, &p) in out.iter_mut().zip(&passable[i0..]) {
            *d = if p { f64::INFINITY } else { f64::NEG_INFINITY };
        }
    });
    // Surface: elevations. Valley: the per-cell 2D cost.
    let (pelev, pcost) = match objective {
        Objective::Surface => {
            let pelev = padded(w, h, 0f32, |i0, out| out.copy_from_slice(&elev[i0..i0 + w]));
            (pelev, Vec::new())
        }
        Objective::Valley => {
            let vd = problem.valleys.distance_grid().data();
            let wts = &problem.weights;
            let pcost = padded(w, h, 0f64, |i0, out| {
                for ((c, &d), &z) in out.iter_mut().zip(&vd[i0..]).zip(&elev[i0..]) {
                    *c = wts.cost_2d(f64::from(d), f64::from(z), margin, zr);
                }
            });
            (Vec::new(), pcost)
        }
    };
    let preprocess = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();

    let connector_cost = |a: [f64; 2], b: [f64; 2]| -> Option<f64> {
        match objective {
            Objective::Surface => {
                let za = terrain.elevation_at(a[0], a[1])?;
                let zb = terrain.elevation_at(b[0], b[1])?;
                let len = (b[0] - a[0]).hypot(b[1] - a[1]);
                Some(len.hypot(zb - za))
            }
            Objective::Valley => segment_cost_2d(problem, zr, a, b, cell / 2.0),
        }
    };
    let snap = |p: [f64; 3], what: &str| -> Result<(usize, f64), String> {
        let (c0, r0) = terrain
            .cell_of(p[0], p[1])
            .ok_or_else(|| format!("{what} is off the map"))?;
        let mut best: Option<(f64, usize)> = None;
        for dr in -1isize..=1 {
            for dc in -1isize..=1 {
                let (c, r) = (c0 as isize + dc, r0 as isize + dr);
                if c < 0 || r < 0 || c >= w as isize || r >= h as isize {
                    continue;
                }
                let (c, r) = (c as usize, r as usize);
                let i = r * w + c;
                if !passable[i] {
                    continue;
                }
                let (x, y) = terrain.cell_center(c, r);
                let d = (x - p[0]).hypot(y - p[1]);
                if best.is_some_and(|(bd, _)| bd <= d) {
                    continue;
                }
                if segment_flyable(terrain, [p[0], p[1]], [x, y]) {
                    best = Some((d, i));
                }
            }
        }
        let (_, i) = best.ok_or_else(|| {
            format!(
                "{what} ({:.0} m, {:.0} m) has no cell clear of no-fly terrain within one cell",
                p[0], p[1]
            )
        })?;
        let (x, y) = terrain.cell_center(i % w, i / w);
        let cost = connector_cost([p[0], p[1]], [x, y])
            .ok_or_else(|| format!("{what} connector crosses no-fly terrain"))?;
        Ok((i, cost))
    };
    let (s_idx, s_cost) = snap(start, "start").map_err(PlanError::InvalidStart)?;
    let (g_idx, g_cost) = snap(goal, "goal").map_err(PlanError::InvalidGoal)?;

    let pw = w + 2 * PAD;
    let to_p = |i: usize| (i / w + PAD) * pw + (i % w + PAD);
    let from_p = |p: usize| (p / pw - PAD) * w + (p % pw - PAD);
    let (ps, pg) = (to_p(s_idx), to_p(g_idx));
    let result = match (objective, params.connectivity) {
        (Objective::Surface, Connectivity::Eight) => {
            surface_search::<8>(&mut dist, &pelev, pw, cell, ps, pg, problem, progress, t1)?
        }
        (Objective::Surface, Connectivity::Sixteen) => {
            surface_search::<16>(&mut dist, &pelev, pw, cell, ps, pg, problem, progress, t1)?
        }
        (Objective::Valley, Connectivity::Eight) => {
            valley_search::<8>(&mut dist, &pcost, pw, cell, ps, pg, problem, progress, t1)?
        }
        (Objective::Valley, Connectivity::Sixteen) => {
            valley_search::<16>(&mut dist, &pcost, pw, cell, ps, pg, problem, progress, t1)?
        }
    };
    let mut path = Vec::with_capacity(result.cells.len() + 2);
    path.push([start[0], start[1]]);
    for &pi in &result.cells {
        let i = from_p(pi);
        let (x, y) = terrain.cell_center(i % w, i / w);
        path.push([x, y]);
    }
    path.push([goal[0], goal[1]]);
    let stats = SearchStats {
        expanded: result.expanded,
        generated: result.generated,
        plan_time_s: t1.elapsed().as_secs_f64(),
        preprocess_time_s: preprocess,
        cost: s_cost + result.cost + g_cost,
    };
    route_from_path(problem, name, &path, stats, progress)
}

/// The first `N` neighbour offsets of [`neighbours`] on a padded grid of row length `pw`, and
/// their horizontal lengths in cells.
fn padded_offsets<const N: usize>(pw: usize) -> ([isize; N], [f64; N]) {
    let all = neighbours(if N == 8 {
        Connectivity::Eight
    } else {
        Connectivity::Sixteen
    });
    let mut offs = [0isize; N];
    let mut lens = [0f64; N];
    for (k, &(dc, dr, len)) in all.iter().take(N).enumerate() {
        offs[k] = dr * pw as isize + dc;
        lens[k] = len;
    }
    (offs, lens)
}

/// [`search`] with the surface edge `sqrt(ds² + dz²)`; `ds²` is a per-offset constant.
#[allow(clippy::too_many_arguments)]
fn surface_search<const N: usize>(
    dist: &mut [f64],
    pelev: &[f32],
    pw: usize,
    cell: f64,
    s: usize,
    g: usize,
    problem: &Problem<'_>,
    progress: &mut dyn Progress,
    t0: Instant,
) -> Result<GridPath, PlanError> {
    let (offs, lens) = padded_offsets::<N>(pw);
    let cs2 = cell * cell;
    let ds2 = lens.map(|len| len * len * cs2);
    let lower = ds2.map(f64::sqrt);
    search(
        dist,
        &offs,
        &lower,
        s,
        g,
        problem,
        progress,
        t0,
        |u, v, k| {
            let dz = f64::from(pelev[v]) - f64::from(pelev[u]);
            (ds2[k] + dz * dz).sqrt()
        },
    )
}

/// [`search`] with the valley edge: trapezoid rule on the per-cell 2D cost.
#[allow(clippy::too_many_arguments)]
fn valley_search<const N: usize>(
    dist: &mut [f64],
    pcost: &[f64],
    pw: usize,
    cell: f64,
    s: usize,
    g: usize,
    problem: &Problem<'_>,
    progress: &mut dyn Progress,
    t0: Instant,
) -> Result<GridPath, PlanError> {
    let (offs, lens) = padded_offsets::<N>(pw);
    let cmin = problem.weights.w_length;
    let lower = lens.map(|len| 0.5 * (cmin + cmin) * len * cell);
    search(
        dist,
        &offs,
        &lower,
        s,
        g,
        problem,
        progress,
        t0,
        |u, v, k| 0.5 * (pcost[u] + pcost[v]) * lens[k] * cell,
    )
}

struct GridPath {
    cells: Vec<usize>,
    cost: f64,
    expanded: usize,
    generated: usize,
}

/// Dijkstra from `s` to `g` on a padded grid. `dist` holds `+inf` for passable cells and
/// `-inf` for impassable ones, which must form a border at least as wide as the longest offset
/// so that `u + offset` of a settled cell never leaves the array. `edge(u, v, k)` is the cost
/// (> 0) of the move from `u` along offset `k` to `v`; it is only called for passable `v`.
#[allow(clippy::too_many_arguments)]
fn search<const N: usize>(
    dist: &mut [f64],
    offs: &[isize; N],
    lower: &[f64; N],
    s: usize,
    g: usize,
    problem: &Problem<'_>,
    progress: &mut dyn Progress,
    t0: Instant,
    edge: impl Fn(usize, usize, usize) -> f64,
) -> Result<GridPath, PlanError> {
    const CHECK_EVERY: usize = 16_384;
    // Low bits: offset index of the move that last lowered the cell's distance (enough to walk
    // the path back). High bit: the cell was expanded at its current distance, so a second
    // queue entry with the same coarse key has nothing left to do.
    const DONE: u8 = 0x80;
    let mut via = vec![0u8; dist.len()];
    let ck = CoarseKeys::for_len(dist.len());
    let mut heap = QuadHeap::with_capacity(1 << 12);
    dist[s] = 0.0;
    heap.push(ck.pack(0.0, s));
    let mut expanded = 0usize;
    let mut generated = 1usize;
    let mut reached = false;
    let budget = problem.budget;
    while let Some(item) = heap.pop() {
        let key = ck.key_of(item);
        // Every cell that could still lower the goal's distance has a coarse key at most the
        // goal's (see the module docs): once the queue is past it, the goal is final.
        if reached && key > ck.key(dist[g]) {
            break;
        }
        let u = ck.index_of(item);
        let du = dist[u];
        if key != ck.key(du) || via[u] & DONE != 0 {
            continue; // stale entry
        }
        if u == g {
            reached = true;
            continue;
        }
        via[u] |= DONE;
        expanded += 1;
        if expanded % CHECK_EVERY == 0 || expanded > budget.max_expansions {
            if progress.is_cancelled() {
                return Err(PlanError::Cancelled);
            }
            let el = t0.elapsed().as_secs_f64();
            if expanded > budget.max_expansions || el > budget.max_time_s {
                return Err(PlanError::BudgetExhausted {
                    expanded,
                    elapsed_s: el,
                    detail: format!(
                        "grid Dijkstra limits: {} expansions, {:.1} s",
                        budget.max_expansions, budget.max_time_s
                    ),
                });
            }
        }
        for (k, &off) in offs.iter().enumerate() {
            let v = (u as isize + off) as usize;
            let dv = dist[v];
            // Impassable (-inf), settled, or already too low for the cheapest possible edge.
            if du + lower[k] >= dv {
                continue;
            }
            let nd = du + edge(u, v, k);
            if nd < dv {
                dist[v] = nd;
                via[v] = k as u8;
                heap.push(ck.pack(nd, v));
                generated += 1;
            }
        }
    }
    if reached {
        let mut cells = vec![g];
        let mut k = g;
        while k != s && cells.len() <= dist.len() {
            k = (k as isize - offs[usize::from(via[k] & !DONE)]) as usize;
            cells.push(k);
        }
        cells.reverse();
        return Ok(GridPath {
            cells,
            cost: dist[g],
            expanded,
            generated,
        });
    }
    Err(PlanError::NoRoute(format!(
        "the goal cannot be reached from the start: no-fly cells separate them ({expanded} \
         cells explored)"
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passable_erodes_no_fly_by_one_cell() {
        let mut e = vec![1.0f32; 25];
        e[12] = f32::NAN; // centre of 5x5
        let p = passable_cells(&e, 5, 5);
        for r in 0..5 {
            for c in 0..5 {
                let near = (c as isize - 2).abs() <= 1 && (r as isize - 2).abs() <= 1;
                assert_eq!(p[r * 5 + c], !near, "({c}, {r})");
            }
        }
    }

    #[test]
    fn neighbour_sets() {
        assert_eq!(neighbours(Connectivity::Eight).len(), 8);
        let n16 = neighbours(Connectivity::Sixteen);
        assert_eq!(n16.len(), 16);
        assert!(
            n16.iter()
                .any(|&(dc, dr, l)| dc == 2 && dr == 1 && (l - 5f64.sqrt()).abs() < 1e-12)
        );
    }
}
