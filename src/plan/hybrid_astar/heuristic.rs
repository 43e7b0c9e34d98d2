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
//!
//! # Bounded preprocessing
//! The Dijkstra does not run over the whole grid up front. Its queue is ordered by the key
//! `D(C) + π(C)` with the start-directed potential `π(C) = ρ · f_min · |C − start|` (cell
//! centres, metres; `ρ = 0.9`, `f_min` the smallest field value), minus the goal's potential so
//! that keys start at 0 — an A* from the goal towards the search's start — and it stops as soon
//! as the start's cell is settled. Every later [`CostToGo::at`] of a cell not settled yet
//! resumes it until that cell is settled. Only the cells the search actually asks about, and
//! those with smaller keys, are ever settled (7–75 % of the grid on the scenario pairs).
//!
//! *The values are those of the complete Dijkstra, bit for bit.* Every edge `(u, v)` of length
//! `ℓ` costs `w ≥ ℓ · f_min`, and `|π(u) − π(v)| ≤ ρ · f_min · ℓ`, so its reduced cost
//! `w − π(u) + π(v) ≥ (1 − ρ) · ℓ · f_min > 0`: the potential is consistent with a margin of
//! half the cheapest edge, far above floating-point rounding of the keys. Hence (i) a popped
//! cell's label is final (A* with a consistent potential); (ii) the predecessor `u` that gives
//! a cell `v` its Dijkstra label has a key smaller than `v`'s by at least that margin, so it is
//! settled and has relaxed `v` before `v` is popped, with the same sum `D(u) + w` as in the
//! plain Dijkstra; (iii) a neighbour settled *after* `v` offers `D(u) + w ≥ key(u) − π(v) + margin
//! > D(v)`, so it cannot lower the minimum either. The label of `v` is then the same minimum
//! over the same sums (`tests::lazy_start_directed_labels_equal_the_complete_dijkstra`). Keys
//! stay ≥ 0 because `D(C) ≥ f_min · |C − goal| ≥ π(goal) − π(C)`. The reduced costs lie in
//! `[(1 − ρ) · cell · f_min, √5 · cell · f_max + 3 ρ f_min cell]`, so the bucket queue of
//! [`crate::plan::queue`] applies unchanged.
//!
//! *Labels in `f32`, rounded down.* Labels are stored as `f32` (4 bytes per cell): each
//! relaxation computes `d + w` in `f64` from the stored label `d` and keeps the largest `f32`
//! not above it, `d ⊕ w = f32_down(d + w)`. By induction every label is at most the exact cost
//! of the grid path that produced it, so `D_f32(C) ≤ D(C)` and `h` stays admissible (a lower
//! bound of a lower bound; on the Amazon 30 m corridor the start's bound is 3·10⁻⁵ lower than
//! with `f64` labels). `⊕` is monotone and `d ⊕ w ≥ d`, so Dijkstra is exact for it (Knuth's
//! generalisation to superior functions): the labels are the least fixpoint, whatever the
//! order, and the lazy run's values equal the complete run's bit for bit, as below. The
//! rounding loses at most one `f32` ulp per relaxation, ≤ label · 2⁻²³; while labels stay
//! under `2²² ·` the cheapest reduced edge (paths of millions of cells), that loss is below
//! half of it, so the potential stays consistent and the bucket queue exact with the margins
//! below. A label beyond switches the run, once, to a plain Dijkstra on the exact heap
//! (`Lazy::go_plain`), which is exact for `⊕` from any state whose settled labels are final.
//!
//! *If one stopped instead of resuming*, a cell `C` not settled when the queue's smallest key
//! is `K` has `D(C) + π(C) ≥ K`, so `max(D_settled, K − π(C))` would still be a lower bound of
//! `D(C)` (the "stop value"): every key still queued or to be queued is at least `K` (keys are
//! popped in non-decreasing order since reduced costs are ≥ 0). Resuming costs no more than the
//! search needs and keeps the values, and so the routes, exactly those of the whole Dijkstra.
//! The O(cells) passes before it (3×3 minima, the field) run in parallel (rayon) on whole rows;
//! each cell depends only on its inputs, so results are identical for any thread count. (The
//! pass field below is one sequential bucket flood.)

use std::cell::RefCell;

use rayon::prelude::*;

use crate::plan::queue::{AnyQueue, Frontier};
use crate::plan::{CostWeights, PlanError};
use crate::progress::Progress;
use crate::terrain::Terrain;
use crate::valley::ValleyMap;
use crate::visibility::ExposureTerm;

/// Worst-case length ratio of a 16-connected grid path to a straight line.
pub const KAPPA_16: f64 = 1.027_5;

/// The 2D cost-to-go field from one goal, settled lazily (see the module docs, "Bounded
/// preprocessing").
#[derive(Debug)]
pub struct CostToGo {
    width: usize,
    height: usize,
    cell: f64,
    /// The Dijkstra state over the padded grid; advanced on demand by [`CostToGo::at`].
    lazy: RefCell<Lazy>,
    goal_allowance: f64,
    /// Lowest possible peak altitude (m, floored) of a flight from each cell to the goal cell:
    /// the minimax over 8-connected cell paths of `3×3-min terrain + margin` (NaN = unreachable).
    pass_m: PassField,
}

/// Padding (no-fly cells) around the grid of the lazy Dijkstra.
const PAD: usize = 2;

/// Weight of the start-directed potential `ρ · f_min · |p − start|` (see the module docs).
/// 0.9 rather than 0.5: on the Amazon corridor (1.14 M cells, a nearly uniform field) the run to
/// the start settles 218 k cells instead of 675 k, 13–15 % less CPU for the whole call; the
/// margin `(1 − ρ) · ℓ · f_min` is still ~10⁶ times the `f32` rounding of a label.
const RHO: f64 = 0.9;

/// A resumable 16-connected Dijkstra from the goal, ordered by label + potential (A* towards
/// the start with a consistent potential: the labels are the plain Dijkstra's).
struct Lazy {
    /// Padded width.
    pw: usize,
    /// Min-filtered per-metre lower bound per padded cell (INFINITY for no-fly and padding),
    /// rounded down to `f32` (a lower bound of a lower bound: 4 bytes per cell saved).
    pf: Vec<f32>,
    /// Label per padded cell (INFINITY = not reached yet), `f32` rounded down.
    pd: Labels,
    /// Largest label for which the `f32` rounding of a relaxation (at most one `f32` ulp,
    /// ≤ label · 2⁻²³) stays below half the cheapest reduced edge, so that the queue's order
    /// and the potential's consistency hold as with exact sums. A label beyond it switches
    /// the run to a plain Dijkstra on the exact heap ([`Lazy::go_plain`]).
    limit: f64,
    /// Settled (final) cells, one bit each. The queue key of a cell (label + potential) is
    /// recomputed from its label when popped (the same expression, so the same bits), not
    /// stored: 8 bytes per cell saved.
    done: Bits,
    queue: AnyQueue,
    /// Potential per cell of distance to the start: `ρ · f_min · cell`.
    slope: f64,
    /// The start's padded cell-lattice coordinates.
    start_cr: (f64, f64),
    /// The goal's potential, subtracted from every key so that keys start at 0 (and stay
    /// ≥ 0: a label is at least `f_min ·` the distance to the goal).
    base: f64,
    cell: f64,
    /// Cells settled so far.
    settled: usize,
}

impl std::fmt::Debug for Lazy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Lazy")
            .field("cells", &self.pf.len())
            .field("settled", &self.settled)
            .finish()
    }
}

/// Euclidean length of `(dx, dy)` for the potential: `sqrt(dx² + dy²)` rather than libm's
/// `hypot` (a call per queue push and pop; the coordinates are cell counts, far from overflow).
/// The potential only orders the queue: its rounding never changes a label (module docs).
#[inline]
fn dist(dx: f64, dy: f64) -> f64 {
    (dx * dx + dy * dy).sqrt()
}

impl Lazy {
    #[inline]
    fn potential(&self, j: usize) -> f64 {
        let (c, r) = ((j % self.pw) as f64, (j / self.pw) as f64);
        self.slope * dist(c - self.start_cr.0, r - self.start_cr.1) - self.base
    }

    /// Settles cells until `target` is settled or the queue runs dry; `tick` is called with
    /// the count after each settlement and stops the run by returning `false`.
    fn run(&mut self, target: usize, tick: &mut dyn FnMut(usize) -> bool) {
        let pw = self.pw as isize;
        let cell = self.cell;
        let s2 = std::f64::consts::SQRT_2 * cell;
        let s5 = 5f64.sqrt() * cell;
        // Axis moves: the target must be valid.
        let axis: [isize; 4] = [1, -1, pw, -pw];
        // Diagonals: target valid and one of the two side cells valid.
        let diag: [(isize, isize, isize); 4] =
            [(1, 1), (1, -1), (-1, 1), (-1, -1)].map(|(dc, dr)| (dr * pw + dc, dc, dr * pw));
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
                (dc / 2, dr * pw + dc / 2)
            } else {
                (dr / 2 * pw, dr / 2 * pw + dc)
            };
            (dr * pw + dc, a, b)
        });
        let pwu = self.pw;
        while !self.done.get(target) {
            let (slope, base) = (self.slope, self.base);
            let (sc, sr) = self.start_cr;
            let Self { pd, queue, .. } = &mut *self;
            let Some(i) = queue.pop_by(|j| {
                let (c, r) = ((j % pwu) as f64, (j / pwu) as f64);
                f64::from(pd.get(j)) + (slope * dist(c - sc, r - sr) - base)
            }) else {
                return;
            };
            if self.done.get(i) {
                continue;
            }
            self.done.set(i);
            self.settled += 1;
            if !tick(self.settled) {
                return;
            }
            let d = f64::from(self.pd.get(i));
            let fi = f64::from(self.pf[i]);
            let ii = i as isize;
            let limit = self.limit;
            let mut beyond = false;
            let Self { pf, pd, queue, .. } = self;
            let mut relax = |j: usize, len: f64| {
                let fj = f64::from(pf[j]);
                if !fj.is_finite() {
                    return; // no-fly target (min with fi would hide it)
                }
                // Rounded down: every label is at most the exact cost of some grid path, and
                // `f32_down(d + w) ≥ d` keeps the relaxation monotone (module docs).
                let nd = f32_down(d + len * fi.min(fj));
                if nd < pd.get(j) {
                    pd.set(j, nd);
                    let nd = f64::from(nd);
                    beyond |= nd > limit;
                    let (c, r) = ((j % pwu) as f64, (j / pwu) as f64);
                    let k = nd + (slope * dist(c - sc, r - sr) - base);
                    queue.push(k, j);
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
            if beyond {
                self.go_plain();
            }
        }
    }

    /// Continues as a plain Dijkstra (no potential) on the exact heap: every queued cell is
    /// re-queued at its label. Correct at any moment: settled labels are final, and an
    /// unsettled cell of least tentative label is final under any non-negative relaxation
    /// (`f32_down(d + w) ≥ d`), whatever order settled the others. Taken only for labels
    /// beyond [`Lazy::limit`] (paths of millions of cells), so the ordinary runs never do.
    fn go_plain(&mut self) {
        self.limit = f64::INFINITY;
        if self.slope == 0.0 && matches!(self.queue, AnyQueue::Heap(_)) {
            return; // already plain: no potential, exact order
        }
        let pd = &self.pd;
        self.queue.requeue_exact(|j| f64::from(pd.get(j)));
        self.slope = 0.0;
        self.base = 0.0;
    }
}

impl CostToGo {
    /// Sets up the Dijkstra from the goal `(gx, gy)` (workspace metres) and, given the search's
    /// `start`, runs it until the start's cell is settled; every other cell is settled on
    /// demand by [`CostToGo::at`]. `margin` is H_safe and `z_ref` the altitude reference of the
    /// default objective. `start` only steers the order (`None`: plain Dijkstra order, nothing
    /// settled up front); the values never depend on it.
    #[allow(clippy::too_many_arguments)]
    pub fn compute(
        terrain: &Terrain,
        valleys: &ValleyMap,
        weights: &CostWeights,
        margin: f64,
        z_ref: f64,
        goal: (f64, f64),
        start: Option<(f64, f64)>,
        progress: &mut dyn Progress,
    ) -> Result<Self, PlanError> {
        Self::compute_with_threats(
            terrain, valleys, weights, margin, z_ref, goal, start, None, progress,
        )
    }

    /// [`CostToGo::compute`] with the threats' exposure in the field: every cell's per-metre
    /// bound gains [`ExposureTerm::rate_floor`] (`+∞`, closed, where `--avoid-detection`
    /// cannot be met at any flyable altitude). The floor has the property step 1 of the
    /// module's proof asks of the field, so the sum is still a lower bound (proof in
    /// [`crate::visibility::bound`]).
    #[allow(clippy::too_many_arguments)]
    pub fn compute_with_threats(
        terrain: &Terrain,
        valleys: &ValleyMap,
        weights: &CostWeights,
        margin: f64,
        z_ref: f64,
        goal: (f64, f64),
        start: Option<(f64, f64)>,
        threats: Option<&ExposureTerm<'_>>,
        progress: &mut dyn Progress,
    ) -> Result<Self, PlanError> {
        if progress.is_cancelled() {
            return Err(PlanError::Cancelled);
        }
        let w = terrain.width();
        let h = terrain.height();
        let cell = terrain.cell_size();
        let elev = terrain.elevation().data();
        let vd = valleys.distance_grid().data();
        let n = w * h;
        let (gc, gr) = terrain
            .cell_of(goal.0, goal.1)
            .ok_or_else(|| PlanError::InvalidGoal("goal is outside the workspace".to_string()))?;
        let g = gr * w + gc;
        progress.start("cost-to-go", n as u64);
        // Memory: the 3×3 minima of terrain and valley distance over valid cells are computed
        // where they are used (9 reads per cell, `f32::min` ignoring NaN, so no-fly cells drop
        // out of every minimum), not stored: before the labels exist only the pass field
        // (2 bytes per cell) and then the per-metre bound (4) are allocated (see
        // docs/ROBUSTNESS.md, "Memory per cell"). With threats the terrain minimum is stored
        // once, for the exposure floor.
        let tmin3_grid = threats.map(|_| min3x3(w, h, |i| elev[i]));
        let tmin = |i: usize| -> f32 {
            match &tmin3_grid {
                Some(g) => g[i],
                None => min3_at(w, h, i, |j| elev[j]),
            }
        };
        // The pass field (a sequential flood, no cancellation needed: O(cells)) is built on a
        // second thread while this one builds the per-metre field and runs the Dijkstra to
        // the start; neither reads the other's result.
        let pass_of = || {
            pass_field(
                |i| {
                    if elev[i].is_nan() {
                        f64::NAN
                    } else {
                        f64::from(tmin(i))
                    }
                },
                w,
                h,
                margin,
                g,
            )
        };
        std::thread::scope(|scope| {
            let pass_thread = scope.spawn(pass_of);
            let dmin = |i: usize| -> f32 {
                min3_at(w, h, i, |j| {
                    if elev[j].is_nan() {
                        f32::NAN
                    } else {
                        vd.get(j).copied().unwrap_or(f32::INFINITY)
                    }
                })
            };
            let floor = threats.and_then(|e| {
                tmin3_grid
                    .as_deref()
                    .and_then(|t| e.rate_floor(terrain, t, margin))
            });
            // The field, padded by two no-fly (infinite) cells on every side: neighbours are plain
            // offsets, and a move into or past no-fly cells fails its tests without bounds checks.
            let pw = w + 2 * PAD;
            let ph = h + 2 * PAD;
            let mut pf = vec![f32::INFINITY; pw * ph];
            pf.par_chunks_mut(pw)
                .skip(PAD)
                .take(h)
                .enumerate()
                .for_each(|(r, row)| {
                    for c in 0..w {
                        let i = r * w + c;
                        if elev[i].is_nan() {
                            continue;
                        }
                        let dm = dmin(i);
                        let dm = if dm.is_nan() {
                            f64::INFINITY
                        } else {
                            f64::from(dm)
                        };
                        row[c + PAD] = f32_down(
                            weights.cost_2d(dm, f64::from(tmin(i)), margin, z_ref)
                                + floor.as_ref().map_or(0.0, |f| f[i]),
                        );
                    }
                });
            drop(floor);
            // (With threats the stored terrain minimum lives until the pass thread has ended:
            // 4 bytes per cell, within the threats' share of the memory estimate.)
            let pg = (gr + PAD) * pw + gc + PAD;
            // Edge costs lie in [cell · min f, √5 · cell · max f]; the potential changes by at
            // most ρ · f_min per metre, so reduced edge costs are at least (1 − ρ) · cell · f_min
            // and keys stay within the dearest edge plus the potential's span of the current
            // one: a bucket queue when that ratio is moderate (same labels as a heap, see
            // `crate::plan::queue`).
            let (fmin, fmax) = pf
                .par_iter()
                .filter(|f| f.is_finite())
                .map(|&f| f64::from(f))
                .fold(|| (f64::INFINITY, 0f64), |(a, b), f| (a.min(f), b.max(f)))
                .reduce(
                    || (f64::INFINITY, 0f64),
                    |x, y| (x.0.min(y.0), x.1.max(y.1)),
                );
            let (slope, start_cr) = match start {
                Some((sx, sy)) if fmin.is_finite() => (
                    RHO * fmin * cell,
                    (
                        sx / cell - 0.5 + PAD as f64,
                        h as f64 - 0.5 - sy / cell + PAD as f64,
                    ),
                ),
                _ => (0.0, (0.0, 0.0)),
            };
            let queue = AnyQueue::new(
                (1.0 - RHO) * cell * fmin,
                s5_cost(cell, fmax) + 3.0 * slope,
                pw * ph,
            );
            let field_g = f64::from(pf[pg]);
            let mut lazy = Lazy {
                pw,
                pd: Labels::new(pf.len()),
                limit: if fmin.is_finite() {
                    (1.0 - RHO) * cell * fmin * f64::from(1u32 << 22)
                } else {
                    f64::INFINITY
                },
                done: Bits::new(pf.len()),
                pf,
                queue,
                slope,
                start_cr,
                base: 0.0,
                cell,
                settled: 0,
            };
            lazy.base = lazy.potential(pg);
            if field_g.is_finite() {
                lazy.pd.set(pg, 0.0);
                let k = lazy.potential(pg);
                lazy.queue.push(k, pg);
            }
            // Settle up to the start now (the search needs it first; cancellable).
            let mut cancelled = false;
            if let Some((sc, sr)) = start.and_then(|(sx, sy)| terrain.cell_of(sx, sy)) {
                let ps = (sr + PAD) * pw + sc + PAD;
                let mut last = 0usize;
                let mut tick = |settled: usize| {
                    if settled - last >= 65_536 {
                        progress.advance((settled - last) as u64);
                        last = settled;
                        if progress.is_cancelled() {
                            cancelled = true;
                            return false;
                        }
                    }
                    true
                };
                lazy.run(ps, &mut tick);
            }
            let pass_m = match pass_thread.join() {
                Ok(p) => p,
                Err(panic) => std::panic::resume_unwind(panic),
            };
            progress.finish();
            if cancelled {
                return Err(PlanError::Cancelled);
            }
            let r = std::f64::consts::FRAC_1_SQRT_2 * cell;
            Ok(Self {
                pass_m,
                width: w,
                height: h,
                cell,
                goal_allowance: if field_g.is_finite() {
                    field_g * r
                } else {
                    0.0
                },
                lazy: RefCell::new(lazy),
            })
        })
    }

    /// Workspace cells of the field (its memory is about 10.2 bytes per cell: per-metre bound
    /// and label `f32`, pass field `u16`, settled bits).
    pub fn cells(&self) -> usize {
        self.width * self.height
    }

    /// Cells settled so far by the lazy Dijkstra (for reports and tests).
    pub fn settled_cells(&self) -> usize {
        self.lazy.borrow().settled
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
    /// `f64::INFINITY` when unreachable or outside. Advances the Dijkstra to this cell when it
    /// has not settled it yet (the value is the one a complete Dijkstra gives).
    #[inline]
    pub fn at(&self, x: f64, y: f64) -> f64 {
        let Some(i) = self.index(x, y) else {
            return f64::INFINITY;
        };
        let p = (i / self.width + PAD) * (self.width + 2 * PAD) + i % self.width + PAD;
        let (d, f) = {
            let l = self.lazy.borrow();
            if l.done.get(p) || !l.pf[p].is_finite() {
                (f64::from(l.pd.get(p)), f64::from(l.pf[p]))
            } else {
                drop(l);
                let mut l = self.lazy.borrow_mut();
                l.run(p, &mut |_| true);
                (f64::from(l.pd.get(p)), f64::from(l.pf[p]))
            }
        };
        if d.is_finite() {
            (d / KAPPA_16 - f * std::f64::consts::FRAC_1_SQRT_2 * self.cell - self.goal_allowance)
                .max(0.0)
        } else {
            f64::INFINITY
        }
    }

    /// Lower bound (m) of the altitude that any flight from `(x, y)` to the goal must reach at
    /// some check point: the lowest pass between them plus the margin; `f64::NEG_INFINITY`
    /// outside or when unreachable. The total ascent of such a flight from altitude `z` is at
    /// least `max(pass, z_goal) - z`.
    #[inline]
    pub fn pass_at(&self, x: f64, y: f64) -> f64 {
        match self.index(x, y) {
            Some(i) if !self.pass_m.get(i).is_nan() => f64::from(self.pass_m.get(i)),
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
/// `v` rounded down to `f32` (the largest `f32` ≤ `v`; `+∞` and NaN kept): a per-metre bound
/// stored this way is still a lower bound.
#[inline]
fn f32_down(v: f64) -> f32 {
    let x = v as f32;
    if f64::from(x) <= v {
        x
    } else if x == 0.0 {
        -f32::from_bits(1)
    } else if x > 0.0 {
        f32::from_bits(x.to_bits() - 1)
    } else {
        f32::from_bits(x.to_bits() + 1)
    }
}

/// Dijkstra labels, `f32` rounded down (see [`Lazy::run`]), stored as their bits XOR those of
/// `+∞`: a cell never reached reads as `+∞` from zeroed memory, so the vector is allocated
/// zeroed and the operating system maps its pages only when a label is written. The lazy
/// Dijkstra writes only the cells it reaches (often a fraction of the grid), and those pages
/// alone become resident. 4 bytes per cell.
struct Labels(Vec<u32>);

impl Labels {
    const INF: u32 = 0x7f80_0000; // f32::INFINITY.to_bits()

    fn new(n: usize) -> Self {
        Self(vec![0; n])
    }

    #[inline]
    fn get(&self, i: usize) -> f32 {
        f32::from_bits(self.0[i] ^ Self::INF)
    }

    #[inline]
    fn set(&mut self, i: usize, v: f32) {
        self.0[i] = v.to_bits() ^ Self::INF;
    }
}

fn min3x3(w: usize, h: usize, a: impl Fn(usize) -> f32 + Sync) -> Vec<f32> {
    let mut rows = vec![f32::NAN; w * h];
    rows.par_chunks_exact_mut(w)
        .enumerate()
        .for_each(|(r, dst)| {
            for (c, d) in dst.iter_mut().enumerate() {
                let lo = c.saturating_sub(1);
                let hi = (c + 1).min(w - 1);
                *d = (lo..=hi).fold(f32::NAN, |m, cc| m.min(a(r * w + cc)));
            }
        });
    let mut out = vec![f32::NAN; w * h];
    out.par_chunks_exact_mut(w)
        .enumerate()
        .for_each(|(r, dst)| {
            let lo = r.saturating_sub(1);
            let hi = (r + 1).min(h - 1);
            for rr in lo..=hi {
                for (d, &v) in dst.iter_mut().zip(&rows[rr * w..(rr + 1) * w]) {
                    *d = d.min(v);
                }
            }
        });
    out
}

/// Minimum over the in-grid 3×3 neighbourhood of cell `i`, ignoring NaN (NaN only where the
/// whole neighbourhood is NaN): the value [`min3x3`] stores for `i` (min is exact, so the
/// order of the fold does not matter).
#[inline]
fn min3_at(w: usize, h: usize, i: usize, a: impl Fn(usize) -> f32) -> f32 {
    let (c, r) = (i % w, i / w);
    let mut m = f32::NAN;
    for rr in r.saturating_sub(1)..=(r + 1).min(h - 1) {
        for cc in c.saturating_sub(1)..=(c + 1).min(w - 1) {
            m = m.min(a(rr * w + cc));
        }
    }
    m
}

/// A fixed set of bits (the settled cells of the lazy Dijkstra): one bit per cell instead of
/// a byte.
struct Bits(Vec<u64>);

impl Bits {
    fn new(n: usize) -> Self {
        Self(vec![0; n.div_ceil(64)])
    }

    #[inline]
    fn get(&self, i: usize) -> bool {
        self.0[i / 64] >> (i % 64) & 1 == 1
    }

    #[inline]
    fn set(&mut self, i: usize) {
        self.0[i / 64] |= 1 << (i % 64);
    }
}

/// The dearest edge: a knight move at the dearest field.
fn s5_cost(cell: f64, fmax: f64) -> f64 {
    5f64.sqrt() * cell * fmax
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
fn pass_field(tmin: impl Fn(usize) -> f64, w: usize, h: usize, margin: f64, g: usize) -> PassField {
    let n = w * h;
    let mut out = PassField {
        base: 0.0,
        step: 1.0,
        k: vec![PassField::NONE; n],
    };
    if tmin(g).is_nan() {
        return out;
    }
    let (lo, hi) = (0..n)
        .map(&tmin)
        .filter(|v| !v.is_nan())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !(lo.is_finite() && hi.is_finite()) {
        return out; // a workspace holds finite elevations only; no bound rather than a panic
    }
    let base = (lo + margin).floor();
    // Bucket width: whole metres, widened so the bucket count stays bounded whatever the
    // elevation range (flooring to a coarser step only lowers the bound). 65 534 buckets hold
    // any real relief (≈ 9 km) in whole metres, and a bucket number fits a `u16`.
    const MAX_BUCKETS: f64 = (PassField::NONE - 1) as f64;
    let step = ((hi - lo + 2.0) / MAX_BUCKETS).ceil().max(1.0);
    out.base = base;
    out.step = step;
    // Bucket (steps above `base`) of every cell; NONE = no-fly or already queued.
    let key = &mut out.k;
    for (i, k) in key.iter_mut().enumerate() {
        let v = tmin(i);
        if !v.is_nan() {
            *k = (((v + margin - base) / step).floor() as u16).min(MAX_BUCKETS as u16);
        }
    }
    // `key` becomes the output in place: a queued cell's key is replaced by its final bucket
    // and marked done in `done` (one bit per cell), so no second raster is needed.
    let mut done = Bits::new(n);
    let nb = key
        .iter()
        .filter(|&&k| k != PassField::NONE)
        .max()
        .map_or(0, |&k| usize::from(k))
        + 1;
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); nb];
    let kg = key[g];
    buckets[usize::from(kg)].push(g as u32);
    done.set(g);
    let mut b = 0;
    while b < nb {
        let Some(i) = buckets[b].pop() else {
            buckets[b] = Vec::new(); // drained for good: give its memory back
            b += 1;
            continue;
        };
        let i = i as usize;
        let (c, r) = (i % w, i / w);
        for rr in r.saturating_sub(1)..=(r + 1).min(h - 1) {
            for cc in c.saturating_sub(1)..=(c + 1).min(w - 1) {
                let j = rr * w + cc;
                let kj = key[j];
                if kj == PassField::NONE || done.get(j) {
                    continue;
                }
                done.set(j);
                let v = kj.max(b as u16);
                key[j] = v;
                buckets[usize::from(v)].push(j as u32);
            }
        }
    }
    // Cells never reached (cut off from the goal by no-fly cells) have no bound.
    for (i, k) in key.iter_mut().enumerate() {
        if !done.get(i) {
            *k = PassField::NONE;
        }
    }
    out
}

/// The pass field of [`pass_field`]: per cell a bucket number (`u16`, 2 bytes per cell) of
/// `base + step · k` metres, the same `f32` values a raster of them would hold.
#[derive(Debug)]
struct PassField {
    base: f64,
    step: f64,
    k: Vec<u16>,
}

impl PassField {
    /// No bound: no-fly or not connected to the goal.
    const NONE: u16 = u16::MAX;

    /// The bound (m) of cell `i`, NaN where there is none.
    #[inline]
    fn get(&self, i: usize) -> f32 {
        match self.k[i] {
            Self::NONE => f32::NAN,
            k => (self.base + self.step * f64::from(k)) as f32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use crate::progress::NoProgress;

    #[test]
    fn f32_down_never_rounds_up() {
        for v in [
            0.1f64,
            1.0 / 3.0,
            12_345.678_901,
            1e-50,
            -1e-50,
            -0.7,
            1e300,
            3.0,
        ] {
            let x = f32_down(v);
            assert!(f64::from(x) <= v, "{v} -> {x}");
            // The largest such f32: the next one up exceeds v.
            let up = if x >= 0.0 {
                f32::from_bits(x.to_bits() + 1)
            } else if x == -f32::from_bits(1) {
                0.0
            } else {
                f32::from_bits(x.to_bits() - 1)
            };
            assert!(f64::from(up) > v || x == f32::MAX, "{v} -> {x}");
        }
        assert_eq!(f32_down(f64::INFINITY), f32::INFINITY);
        assert_eq!(f32_down(3.0), 3.0);
    }

    #[test]
    fn min3_at_equals_the_separable_minimum() {
        for (w, h) in [(1, 1), (1, 7), (6, 1), (13, 9)] {
            let v: Vec<f32> = (0..w * h)
                .map(|i| match (i * 7919) % 11 {
                    0 => f32::NAN,
                    k => (k as f32 - 5.0) * 1.5,
                })
                .collect();
            let grid = min3x3(w, h, |i| v[i]);
            for (i, g) in grid.iter().enumerate() {
                assert_eq!(
                    min3_at(w, h, i, |j| v[j]).to_bits(),
                    g.to_bits(),
                    "{w}x{h} {i}"
                );
            }
        }
    }

    #[test]
    fn labels_read_infinity_until_written_and_keep_every_bit() {
        assert_eq!(Labels::INF, f32::INFINITY.to_bits());
        let mut l = Labels::new(5);
        assert!((0..5).all(|i| l.get(i) == f32::INFINITY));
        for (i, v) in [0.0, -0.0, 1.5e-30, 12345.678, f32::MAX]
            .into_iter()
            .enumerate()
        {
            l.set(i, v);
            assert_eq!(l.get(i).to_bits(), v.to_bits());
        }
    }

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
        let h = CostToGo::compute(&t, &vm, &w, margin, z_ref, goal, None, &mut NoProgress).unwrap();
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
    fn lazy_start_directed_labels_equal_the_complete_dijkstra() {
        // Hills, a no-fly lake and valley lines: the start-directed lazy search settles far
        // fewer cells for the start, and every value it gives later equals, bit for bit, the
        // value of a plain Dijkstra over the whole grid.
        let t = {
            let mut t = Terrain::from_fn(90, 70, 30.0, "hills", |x, y| {
                300.0 + 120.0 * (x / 210.0).sin() * (y / 260.0).cos() + 0.1 * y
            })
            .unwrap();
            for r in 20..35 {
                for c in 40..52 {
                    *t.elevation_mut().at_mut(c, r) = f32::NAN;
                }
            }
            t
        };
        let mask = Grid::from_fn(90, 70, |c, r| c == 20 || r == 50 || c + r == 100);
        let vm = ValleyMap::from_mask(&t, mask, Grid::new(90, 70, 0.0), "t");
        let w = CostWeights::default();
        let (margin, z_ref) = (50.0, 150.0);
        let goal = (2500.0, 1800.0);
        let start = (2000.0, 1500.0);
        let compute = |start| {
            CostToGo::compute(&t, &vm, &w, margin, z_ref, goal, start, &mut NoProgress).unwrap()
        };
        let full = compute(None);
        let lazy = compute(Some(start));
        let early = lazy.settled_cells();
        assert!(early > 0 && early < 90 * 70 / 2, "{early}");
        let cells: Vec<(f64, f64)> = (0..70)
            .flat_map(|r| (0..90).map(move |c| (c, r)))
            .map(|(c, r)| t.cell_center(c, r))
            .collect();
        // Query in a scrambled order for the lazy one.
        let mut order: Vec<usize> = (0..cells.len()).collect();
        order.sort_by_key(|&i| (i * 7919) % cells.len());
        for &i in &order {
            let (x, y) = cells[i];
            assert_eq!(lazy.at(x, y).to_bits(), full.at(x, y).to_bits(), "cell {i}");
        }
        assert!(!lazy.reachable(1400.0, 1200.0) || t.is_flyable(1400.0, 1200.0));
        // Switched to the plain Dijkstra on the exact heap in the middle of the run (as labels
        // beyond `Lazy::limit` do): the values stay those of the complete run.
        let switched = compute(Some(start));
        switched.lazy.borrow_mut().limit = 0.0;
        for &i in order.iter().rev() {
            let (x, y) = cells[i];
            assert_eq!(
                switched.at(x, y).to_bits(),
                full.at(x, y).to_bits(),
                "cell {i}"
            );
        }
        let l = switched.lazy.borrow();
        assert!(matches!(l.queue, AnyQueue::Heap(_)) && l.slope == 0.0 && l.limit.is_infinite());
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
            None,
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
            Some((50.0, 50.0)),
            &mut NoProgress,
        )
        .unwrap();
        assert!(h.reachable(460.0, 440.0));
        assert!(!h.reachable(50.0, 50.0));
    }
}
