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
//! Per-cell data is copied into grids padded by two cells, so neighbours are plain index
//! offsets. One `f64` distance per cell (`-inf` marks impassable and padding cells) and one byte
//! holding the offset index of the move that reached it (plus an "expanded" bit); no parent
//! array. Before an edge is costed, a neighbour is skipped when `d(u) + lower ≥ d(v)`, `lower`
//! being a floating-point lower bound of that move's cost (`ds` for the surface,
//! `½(c_u + w_length)·ds` for the valley objective): this one test rejects impassable, settled
//! and already well-labelled cells, and saves the surface objective's square roots (on the
//! `baselines` bench only a fifth of the neighbours get past it).
//!
//! The priority queue is Dial's bucket queue with buckets an eighth as wide as the cheapest edge
//! (Dinitz 1978; Cherkassky, Goldberg & Radzik 1996): a cell cannot improve another cell of the
//! same bucket, so each bucket is emptied in any order (last in, first out) and every popped
//! cell is final, exactly as with a heap. Pushes and pops are O(1); a ring of `2^k` buckets
//! spans the most expensive edge (bounded from the elevation span or the largest cell cost).
//! When that ring would exceed 65 536 buckets (edge cost ratios above 8 000), the search falls
//! back to a 4-ary heap (`src/plan/heap.rs`) on exact `(distance bits, cell)` keys. Both compute
//! the same floating-point distances, bit for bit (a unit test compares them); ties between
//! equal-cost paths may resolve differently. Stale queue entries are skipped when popped; the
//! search stops when the goal cell is popped. The node budget, wall time and cancellation are
//! checked every 16 384 expansions. Altitude comes from [`crate::plan::profile`]; like every 2D
//! planner this one ignores the turning radius, which the flyability checker reports.
//!
//! Measured on the `baselines` bench (corner to corner across S33W070, 1.42 M of 1.46 M cells
//! settled; a two-core machine shared with a compiling session, so timings spread by 2x): the
//! whole `plan` call for 8-connected surface went from 326–352 ms to 83–171 ms (criterion
//! medians), 200 → 85 ms in one quiet same-sitting comparison. Of a 157 ms run under load: search
//! 140 ms, distance array 10 ms (mostly first-touch page faults on its 11.7 MB), elevation copy
//! 4 ms, route profile 2.5 ms, passable mask 2 ms (17 ms before its loops were vectorised). With
//! everything else equal, the bucket queue took the plan from 148–260 ms (4-ary heap) or
//! 148–255 ms (`BinaryHeap`) to 89–150 ms. Costs and routes are bit-identical to the former
//! binary-heap implementation on all four bench cases.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::profile::{endpoints, route_from_path, segment_cost_2d, segment_flyable, z_ref};
use super::queue::{Buckets, ExactHeap, Frontier};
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
            Queue::Auto,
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
            Queue::Auto,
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
    let mut v = crate::grid::EIGHT_MOVES.to_vec();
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

/// Minimum and maximum of the finite values (`(inf, -inf)` when there are none), in eight
/// independent lanes so that the loop vectorises.
fn finite_range(z: &[f32]) -> (f32, f32) {
    let mut lo = [f32::INFINITY; 8];
    let mut hi = [f32::NEG_INFINITY; 8];
    let chunks = z.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for l in 0..8 {
            // Comparisons with NaN are false: no-fly cells are ignored.
            lo[l] = if c[l] < lo[l] { c[l] } else { lo[l] };
            hi[l] = if c[l] > hi[l] { c[l] } else { hi[l] };
        }
    }
    for &v in rest {
        lo[0] = if v < lo[0] { v } else { lo[0] };
        hi[0] = if v > hi[0] { v } else { hi[0] };
    }
    (
        lo.iter().copied().fold(f32::INFINITY, f32::min),
        hi.iter().copied().fold(f32::NEG_INFINITY, f32::max),
    )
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

/// Plans on the grid; zones with a floor or a ceiling are routed around (their columns
/// closed), like the zones closed from the ground (a 2D planner).
fn plan_grid(
    problem: &Problem<'_>,
    params: DijkstraParams,
    objective: Objective,
    name: &'static str,
    progress: &mut dyn Progress,
    queue: Queue,
) -> Result<Route, PlanError> {
    super::with_band_columns_closed(problem, |problem| {
        plan_grid_2d(problem, params, objective, name, progress, queue)
    })
}

/// [`plan_grid`] on a workspace whose no-fly zones are all closed columns.
fn plan_grid_2d(
    problem: &Problem<'_>,
    params: DijkstraParams,
    objective: Objective,
    name: &'static str,
    progress: &mut dyn Progress,
    queue: Queue,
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
    let mut passable = passable_cells(elev, w, h);
    let zr = z_ref(problem);
    let margin = problem.aircraft.safety_margin_m;
    // Threats (valley objective only): the exposure at terrain + margin, the altitude the
    // 2D path is planned for; `--avoid-detection` closes the cells seen there.
    let exposure = problem.exposure.filter(|_| objective == Objective::Valley);
    let exposure_rate = |c: usize, r: usize| -> f64 {
        let Some(e) = exposure else { return 0.0 };
        let (x, y) = terrain.cell_center(c, r);
        let z = f64::from(elev[r * w + c]) + margin;
        e.element(x, y, z, 1.0).unwrap_or(0.0)
    };
    if let Some(e) = exposure.filter(|e| e.avoid) {
        for (i, p) in passable.iter_mut().enumerate() {
            let (c, r) = (i % w, i / w);
            let (x, y) = terrain.cell_center(c, r);
            if *p && e.element(x, y, f64::from(elev[i]) + margin, 1.0).is_none() {
                *p = false;
            }
        }
    }
    // Search grids padded by two impassable cells on every side: neighbour indices are then
    // plain offsets, with no bounds tests or divisions in the hot loop. Impassable and padding
    // cells start at distance -inf, so the relaxation prefilter skips them before their
    // (meaningless) edge cost is ever evaluated.
    let mut dist = padded(w, h, f64::NEG_INFINITY, |i0, out| {
        for (d, &p) in out.iter_mut().zip(&passable[i0..]) {
            *d = if p { f64::INFINITY } else { f64::NEG_INFINITY };
        }
    });
    // Surface: elevations and their span. Valley: the per-cell 2D cost and its maximum. The
    // extremes bound the edge costs for the bucket queue.
    let (pelev, pcost, span) = match objective {
        Objective::Surface => {
            let pelev = padded(w, h, 0f32, |i0, out| out.copy_from_slice(&elev[i0..i0 + w]));
            let (lo, hi) = finite_range(elev);
            (pelev, Vec::new(), f64::from(hi) - f64::from(lo))
        }
        Objective::Valley => {
            let vd = problem.valleys.distance_grid().data();
            let wts = &problem.weights;
            let mut c_max = f64::NEG_INFINITY;
            let pcost = padded(w, h, 0f64, |i0, out| {
                for (k, ((c, &d), &z)) in out.iter_mut().zip(&vd[i0..]).zip(&elev[i0..]).enumerate()
                {
                    let i = i0 + k;
                    *c = wts.cost_2d(f64::from(d), f64::from(z), margin, zr)
                        + exposure_rate(i % w, i / w);
                    c_max = c_max.max(*c);
                }
            });
            (Vec::new(), pcost, c_max)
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
    let task = Task {
        s: to_p(s_idx),
        g: to_p(g_idx),
        problem,
        t0: t1,
        queue,
    };
    let result = match (objective, params.connectivity) {
        (Objective::Surface, Connectivity::Eight) => search(
            &mut dist,
            &Surface::<8>::new(&pelev, pw, cell, span),
            task,
            progress,
        ),
        (Objective::Surface, Connectivity::Sixteen) => search(
            &mut dist,
            &Surface::<16>::new(&pelev, pw, cell, span),
            task,
            progress,
        ),
        (Objective::Valley, Connectivity::Eight) => search(
            &mut dist,
            &Valley::<8>::new(problem, &pcost, pw, cell, span),
            task,
            progress,
        ),
        (Objective::Valley, Connectivity::Sixteen) => search(
            &mut dist,
            &Valley::<16>::new(problem, &pcost, pw, cell, span),
            task,
            progress,
        ),
    }?;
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
        ..SearchStats::default()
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

/// The moves of one search: offsets on the padded grid, edge costs and their lower bounds.
trait Moves<const N: usize> {
    /// Neighbour offsets on the padded grid.
    fn offsets(&self) -> &[isize; N];
    /// For each offset `k`, a lower bound (in floating point, not just in exact arithmetic)
    /// of `cost(u, u + offsets[k], k)` over every passable neighbour.
    fn lower(&self, u: usize) -> [f64; N];
    /// Cost (> 0) of the move from passable `u` along offset `k` to passable `v`.
    fn cost(&self, u: usize, v: usize, k: usize) -> f64;
    /// A lower bound of every move's cost.
    fn min_cost(&self) -> f64;
    /// An upper bound of every move's cost.
    fn max_cost(&self) -> f64;
}

/// Surface edges `sqrt(ds² + dz²)`, `ds²` a per-offset constant.
struct Surface<'a, const N: usize> {
    elev: &'a [f32],
    offs: [isize; N],
    ds2: [f64; N],
    ds: [f64; N],
    /// Largest elevation difference between two cells (m).
    dz_max: f64,
}

impl<'a, const N: usize> Surface<'a, N> {
    fn new(elev: &'a [f32], pw: usize, cell: f64, dz_max: f64) -> Self {
        let (offs, lens) = padded_offsets::<N>(pw);
        let cs2 = cell * cell;
        let ds2 = lens.map(|len| len * len * cs2);
        // sqrt and the addition are correctly rounded, hence monotone: ds2 + dz² ≥ ds2 gives
        // sqrt(fl(ds2 + dz²)) ≥ sqrt(ds2) after rounding too.
        let ds = ds2.map(f64::sqrt);
        Self {
            elev,
            offs,
            ds2,
            ds,
            dz_max,
        }
    }
}

impl<const N: usize> Moves<N> for Surface<'_, N> {
    #[inline]
    fn offsets(&self) -> &[isize; N] {
        &self.offs
    }
    #[inline]
    fn lower(&self, _u: usize) -> [f64; N] {
        self.ds
    }
    #[inline]
    fn cost(&self, u: usize, v: usize, k: usize) -> f64 {
        let dz = f64::from(self.elev[v]) - f64::from(self.elev[u]);
        (self.ds2[k] + dz * dz).sqrt()
    }
    fn min_cost(&self) -> f64 {
        self.ds.iter().copied().fold(f64::INFINITY, f64::min)
    }
    fn max_cost(&self) -> f64 {
        let ds2 = self.ds2.iter().copied().fold(0.0, f64::max);
        // Relative slack far above the few roundings of `cost`.
        (ds2 + self.dz_max * self.dz_max).sqrt() * (1.0 + 1e-9)
    }
}

/// Valley edges: trapezoid rule on the per-cell 2D cost, `0.5 (c_u + c_v) len cell`.
struct Valley<'a, const N: usize> {
    cost: &'a [f64],
    offs: [isize; N],
    lens: [f64; N],
    cell: f64,
    /// A lower bound of every cell's cost: `cost_2d = w_length + (field ≥ 0)`.
    c_min: f64,
    /// The largest cell cost.
    c_max: f64,
}

impl<'a, const N: usize> Valley<'a, N> {
    fn new(problem: &Problem<'_>, cost: &'a [f64], pw: usize, cell: f64, c_max: f64) -> Self {
        let (offs, lens) = padded_offsets::<N>(pw);
        Self {
            cost,
            offs,
            lens,
            cell,
            c_min: problem.weights.w_length,
            c_max,
        }
    }
}

impl<const N: usize> Moves<N> for Valley<'_, N> {
    #[inline]
    fn offsets(&self) -> &[isize; N] {
        &self.offs
    }
    #[inline]
    fn lower(&self, u: usize) -> [f64; N] {
        // The same operations as `cost` with c_v replaced by c_min ≤ c_v: rounding is
        // monotone, so the bound holds in floating point.
        let half = 0.5 * (self.cost[u] + self.c_min);
        self.lens.map(|len| half * len * self.cell)
    }
    #[inline]
    fn cost(&self, u: usize, v: usize, k: usize) -> f64 {
        0.5 * (self.cost[u] + self.cost[v]) * self.lens[k] * self.cell
    }
    fn min_cost(&self) -> f64 {
        let len = self.lens.iter().copied().fold(f64::INFINITY, f64::min);
        0.5 * (self.c_min + self.c_min) * len * self.cell
    }
    fn max_cost(&self) -> f64 {
        let len = self.lens.iter().copied().fold(0.0, f64::max);
        0.5 * (self.c_max + self.c_max) * len * self.cell * (1.0 + 1e-9)
    }
}

/// The endpoints (padded indices) and limits of one search.
struct Task<'a, 'p> {
    s: usize,
    g: usize,
    problem: &'a Problem<'p>,
    t0: Instant,
    queue: Queue,
}

struct GridPath {
    cells: Vec<usize>,
    cost: f64,
    expanded: usize,
    generated: usize,
}

/// The priority queue of one search: the exact 4-ary heap or, when the edge costs allow
/// it, a bucket queue (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Queue {
    /// Buckets when [`Buckets::new`] accepts the costs, else the heap.
    Auto,
    /// Always the heap (tests compare both).
    #[cfg_attr(not(test), allow(dead_code))]
    Heap,
}

/// Dijkstra from `task.s` to `task.g` on a padded grid. `dist` holds `+inf` for passable cells
/// and `-inf` for impassable ones, which must form a border at least as wide as the longest
/// offset so that `u + offset` of a settled cell never leaves the array.
fn search<const N: usize>(
    dist: &mut [f64],
    moves: &impl Moves<N>,
    task: Task<'_, '_>,
    progress: &mut dyn Progress,
) -> Result<GridPath, PlanError> {
    let buckets = match task.queue {
        Queue::Auto => Buckets::new(moves.min_cost(), moves.max_cost(), dist.len()),
        Queue::Heap => None,
    };
    match buckets {
        Some(b) => search_with(dist, moves, b, task, progress),
        None => search_with(dist, moves, ExactHeap::new(), task, progress),
    }
}

fn search_with<const N: usize>(
    dist: &mut [f64],
    moves: &impl Moves<N>,
    mut queue: impl Frontier,
    task: Task<'_, '_>,
    progress: &mut dyn Progress,
) -> Result<GridPath, PlanError> {
    const CHECK_EVERY: usize = 16_384;
    let Task {
        s, g, problem, t0, ..
    } = task;
    let offs = moves.offsets();
    // Low bits: offset index of the move that last lowered the cell's distance (enough to walk
    // the path back). High bit: the cell was expanded at its current distance, so a second
    // entry for it in the same bucket has nothing left to do.
    const DONE: u8 = 0x80;
    let mut via = vec![0u8; dist.len()];
    dist[s] = 0.0;
    queue.push(0.0, s);
    let mut expanded = 0usize;
    let mut generated = 1usize;
    let budget = problem.budget;
    while let Some(u) = queue.pop(dist) {
        if via[u] & DONE != 0 {
            continue;
        }
        let du = dist[u];
        if u == g {
            let mut cells = vec![g];
            let mut k = g;
            while k != s && cells.len() <= dist.len() {
                k = (k as isize - offs[usize::from(via[k] & !DONE)]) as usize;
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
        let lower = moves.lower(u);
        for (k, &off) in offs.iter().enumerate() {
            let v = (u as isize + off) as usize;
            let dv = dist[v];
            // Impassable (-inf), settled, or already too low for the cheapest possible edge.
            if du + lower[k] >= dv {
                continue;
            }
            let nd = du + moves.cost(u, v, k);
            if nd < dv {
                dist[v] = nd;
                via[v] = k as u8;
                queue.push(nd, v);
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

    #[test]
    fn bucket_queue_matches_the_exact_heap() {
        use crate::grid::Grid;
        use crate::progress::NoProgress;
        use crate::terrain::Terrain;
        use crate::valley::ValleyMap;
        use rand::{RngExt, SeedableRng};
        use rand_chacha::ChaCha8Rng;

        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let mut compared = 0;
        for round in 0..12 {
            let (w, h) = (rng.random_range(8..30usize), rng.random_range(8..30usize));
            let cell = rng.random_range(5.0..100.0);
            // Flat terrain in some rounds: many exactly equal costs.
            let relief = if round % 3 == 0 {
                0.0
            } else {
                rng.random_range(10.0..800.0)
            };
            let (fx, fy) = (rng.random_range(0.01..0.2), rng.random_range(0.01..0.2));
            let t = Terrain::from_fn(w, h, cell, "random", |x, y| {
                let (c, r) = (x / cell, y / cell);
                if ((c * 0.9).sin() * (r * 1.3).cos()) > 0.9 {
                    f64::NAN
                } else {
                    relief * ((c * fx).sin() + (r * fy).cos())
                }
            })
            .unwrap();
            let mask = Grid::from_fn(w, h, |c, r| (c + r) % 7 == 0);
            let v = ValleyMap::from_mask(&t, mask, Grid::new(w, h, 0.0), "diagonals");
            for _ in 0..4 {
                let s = t.cell_center(rng.random_range(0..w), rng.random_range(0..h));
                let g = t.cell_center(rng.random_range(0..w), rng.random_range(0..h));
                let pb = Problem::new(&t, &v, s, g);
                for connectivity in [Connectivity::Eight, Connectivity::Sixteen] {
                    let params = DijkstraParams { connectivity };
                    for objective in [Objective::Surface, Objective::Valley] {
                        let run = |q| plan_grid(&pb, params, objective, "t", &mut NoProgress, q);
                        match (run(Queue::Auto), run(Queue::Heap)) {
                            (Ok(a), Ok(b)) => {
                                // Both compute the same floating-point fixpoint.
                                assert_eq!(a.stats.cost, b.stats.cost, "{objective:?}");
                                compared += 1;
                            }
                            (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
                            (a, b) => panic!("{objective:?}: {:?} vs {:?}", a.err(), b.err()),
                        }
                    }
                }
            }
        }
        assert!(compared >= 100, "only {compared} comparisons");
    }

    #[test]
    fn bucket_queue_declines_costs_it_cannot_order_exactly() {
        assert!(Buckets::new(85.0, 6000.0, 1 << 21).is_some());
        // Ring too large.
        assert!(Buckets::new(1.0, 1e6, 1000).is_none());
        // Distances so large that rounding could reach the bucket margin (only possible beyond
        // u32 cell indices, which the planner refuses anyway).
        assert!(Buckets::new(1.0, 5e3, 1 << 30).is_some());
        assert!(Buckets::new(1.0, 5e3, 1 << 44).is_none());
        assert!(Buckets::new(0.0, 1.0, 10).is_none());
        assert!(Buckets::new(1.0, f64::INFINITY, 10).is_none());
    }
}
