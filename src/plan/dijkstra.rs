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

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::time::Instant;

use serde::{Deserialize, Serialize};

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
    let valid: Vec<bool> = elev.iter().map(|v| v.is_finite()).collect();
    // Row-wise 3-max (here: 3-and), then column-wise.
    let mut rows = vec![false; w * h];
    for r in 0..h {
        let row = &valid[r * w..(r + 1) * w];
        for c in 0..w {
            let lo = c.saturating_sub(1);
            let hi = (c + 1).min(w - 1);
            rows[r * w + c] = row[lo..=hi].iter().all(|&b| b);
        }
    }
    let mut out = vec![false; w * h];
    for r in 0..h {
        let lo = r.saturating_sub(1);
        let hi = (r + 1).min(h - 1);
        for c in 0..w {
            out[r * w + c] = (lo..=hi).all(|rr| rows[rr * w + c]);
        }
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
    // Per-cell 2D cost for the valley objective.
    let cell_cost: Vec<f64> = match objective {
        Objective::Surface => Vec::new(),
        Objective::Valley => {
            let dist = problem.valleys.distance_grid().data();
            elev.iter()
                .zip(dist)
                .map(|(&z, &d)| {
                    problem
                        .weights
                        .cost_2d(f64::from(d), f64::from(z), margin, zr)
                })
                .collect()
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

    // Search on a copy padded by two impassable cells on every side: neighbour indices are then
    // plain offsets, with no bounds tests or divisions in the hot loop.
    const PAD: usize = 2;
    let pw = w + 2 * PAD;
    let ph = h + 2 * PAD;
    let to_p = |i: usize| (i / w + PAD) * pw + (i % w + PAD);
    let from_p = |p: usize| (p / pw - PAD) * w + (p % pw - PAD);
    // Impassable and padding cells: NaN elevation (surface) or infinite cost (valley), so the
    // relaxation test `nd < dist` fails for every edge into them.
    let mut pelev = vec![f32::NAN; if cell_cost.is_empty() { pw * ph } else { 0 }];
    let mut pcost = vec![f64::INFINITY; if cell_cost.is_empty() { 0 } else { pw * ph }];
    for r in 0..h {
        let (src, dst) = (r * w, (r + PAD) * pw + PAD);
        let pass = &passable[src..src + w];
        if cell_cost.is_empty() {
            for ((d, &z), &p) in pelev[dst..dst + w]
                .iter_mut()
                .zip(&elev[src..src + w])
                .zip(pass)
            {
                if p {
                    *d = z;
                }
            }
        } else {
            for ((d, &k), &p) in pcost[dst..dst + w]
                .iter_mut()
                .zip(&cell_cost[src..src + w])
                .zip(pass)
            {
                if p {
                    *d = k;
                }
            }
        }
    }
    let pn = pw * ph;
    let offs: Vec<(isize, f64)> = neighbours(params.connectivity)
        .into_iter()
        .map(|(dc, dr, len)| (dr * pw as isize + dc, len))
        .collect();
    let (ps, pg) = (to_p(s_idx), to_p(g_idx));
    let result = match objective {
        Objective::Surface => {
            let cs2 = cell * cell;
            search(pn, &offs, ps, pg, problem, progress, t1, |u, v, len| {
                let dz = f64::from(pelev[v]) - f64::from(pelev[u]);
                (len * len * cs2 + dz * dz).sqrt()
            })?
        }
        Objective::Valley => search(pn, &offs, ps, pg, problem, progress, t1, |u, v, len| {
            0.5 * (pcost[u] + pcost[v]) * len * cell
        })?,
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

struct GridPath {
    cells: Vec<usize>,
    cost: f64,
    expanded: usize,
    generated: usize,
}

/// Dijkstra on a padded grid of `n` cells: `edge(u, v, len)` must be `NaN` or infinite when `v`
/// is impassable, and impassable cells must form a border at least as wide as the longest
/// offset, so `u + offset` of a settled cell never leaves the array.
#[allow(clippy::too_many_arguments)]
fn search(
    n: usize,
    offs: &[(isize, f64)],
    s_idx: usize,
    g_idx: usize,
    problem: &Problem<'_>,
    progress: &mut dyn Progress,
    t0: Instant,
    edge: impl Fn(usize, usize, f64) -> f64,
) -> Result<GridPath, PlanError> {
    const CHECK_EVERY: usize = 16_384;
    // (distance, parent) side by side: a relaxation touches one cache line.
    let mut node = vec![(f64::INFINITY, u32::MAX); n];
    let mut heap = BinaryHeap::new();
    node[s_idx].0 = 0.0;
    heap.push(Reverse((0f64.to_bits(), s_idx as u32)));
    let mut expanded = 0usize;
    let mut generated = 1usize;
    let budget = problem.budget;
    while let Some(Reverse((key, u32_u))) = heap.pop() {
        let u = u32_u as usize;
        let du = f64::from_bits(key);
        if du > node[u].0 {
            continue; // stale entry
        }
        if u == g_idx {
            let mut cells = vec![u];
            let mut k = u;
            while node[k].1 != u32::MAX {
                k = node[k].1 as usize;
                cells.push(k);
            }
            cells.reverse();
            return Ok(GridPath {
                cells,
                cost: du,
                expanded,
                generated,
            });
        }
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
        for &(off, len) in offs {
            let v = (u as isize + off) as usize;
            let nd = du + edge(u, v, len);
            let nv = &mut node[v];
            if nd < nv.0 {
                *nv = (nd, u as u32);
                heap.push(Reverse((nd.to_bits(), v as u32)));
                generated += 1;
            }
        }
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
