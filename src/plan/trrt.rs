//! Transition-based RRT (`trrt`, `trrt-shortcut`) after Jaillet, Cortés & Siméon,
//! *Sampling-based path planning on configuration-space costmaps*, IEEE T-RO 26(4), 2010
//! (first presented at IROS 2008), in the 2D workspace.
//!
//! # Cost map
//! The configuration cost `c(q)` is the valley objective's per-metre 2D cost
//! [`crate::plan::CostWeights::cost_2d`] at `q` (length weight + distance-to-valley penalty +
//! altitude-above-reference penalty at terrain + H_safe), the same field `dijkstra-valley`
//! minimises, so the two are comparable. No-fly terrain is the only obstacle (terrain itself
//! is flown over; the altitude comes later from [`crate::plan::profile`]).
//!
//! # Algorithm (one tree, from the start)
//! Each iteration: draw `q_rand` (the goal with probability `goal_bias`, else uniform over the
//! workspace); find its nearest tree node `q_near`; steer at most `δ` (the steering range)
//! towards it to `q_new`.
//!
//! - **Minimum expansion control**: when `|q_rand − q_near| < frontier_threshold` the move only
//!   refines the explored region; it is rejected when refinement nodes already make up more
//!   than `refinement_ratio` of the tree (T-RO 2010, Sec. IV-B).
//! - **Edge validity**: every point of the segment `q_near → q_new` must be over valid terrain
//!   (checked exactly by [`crate::plan::profile::segment_flyable`]).
//! - **Transition test** — the paper's *random draw* variant, with the temperature adaptation
//!   of the original T-RRT: a move to a cost above `c_max` is rejected; a move to a lower cost
//!   is accepted; otherwise it is accepted with probability
//!   `p = exp(−((c_j − c_i)/d_ij) / (K·T))`, `d_ij` the move length (m), `K` the mean cost of
//!   the start and goal. On acceptance of such an uphill move the temperature drops,
//!   `T ← T / 2^((c_j − c_i)/(0.1 · costRange))` (costRange = highest − lowest cost in the tree),
//!   and the failure counter resets; on rejection the counter grows, and when it exceeds
//!   `n_fail_max` the temperature rises, `T ← T · 2^ρ` (`ρ` = `temperature_increase_rate`).
//!
//! When a new node lies within `δ` of the goal and the segment to the goal is valid, the goal is
//! attached and the **first** solution is returned (T-RRT is not an optimising planner).
//!
//! # Implementation notes
//! Nearest neighbours come from a uniform bucket grid (bucket side `δ`) searched ring by ring
//! with an exact stopping rule, so queries are exact and deterministic. Randomness is a
//! `ChaCha8Rng` seeded with [`Problem::seed`]: same problem and seed, same route.
//! With `shortcut = true` (planner name `trrt-shortcut`) the path is post-processed by
//! `shortcut_attempts` random shortcuts: a straight valid segment between two path vertices
//! replaces the sub-path between them when its 2D valley cost is lower. The reported cost is the
//! 2D valley cost of the returned path ([`crate::plan::profile::path_cost_2d`]).
//! Like every 2D planner, T-RRT ignores the turning radius; the flyability checker reports it.

use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::profile::{
    cost_2d_at, endpoints, path_cost_2d, route_from_path, segment_cost_2d, segment_flyable, z_ref,
};
use super::{PlanError, Planner, Problem, Route, SearchStats};
use crate::progress::Progress;

/// Parameters of T-RRT.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrrtParams {
    /// Steering range δ (m). `None`: `max(10 cells, longest workspace side / 50)`.
    pub steering_range_m: Option<f64>,
    /// Probability of sampling the goal. Default 0.05.
    pub goal_bias: f64,
    /// Frontier threshold (m): moves towards samples closer than this to the tree are
    /// refinements. `None`: the steering range.
    pub frontier_threshold_m: Option<f64>,
    /// Largest fraction of refinement nodes in the tree. Default 0.1.
    pub refinement_ratio: f64,
    /// Initial temperature T (units 1/m, since the cost slope is per metre). Default 1e-3.
    pub initial_temperature: f64,
    /// Consecutive rejections before the temperature rises. Default 10.
    pub n_fail_max: usize,
    /// ρ in `T ← T · 2^ρ` after `n_fail_max` rejections. Default 0.5.
    pub temperature_increase_rate: f64,
    /// Highest acceptable configuration cost. `None`: no limit.
    pub c_max: Option<f64>,
    /// Iteration limit (also capped by the problem's expansion budget). Default 200 000.
    pub max_iterations: usize,
    /// Post-process the first solution with random shortcuts (planner name `trrt-shortcut`).
    pub shortcut: bool,
    /// Shortcut attempts when `shortcut` is on. Default 300.
    pub shortcut_attempts: usize,
}

impl Default for TrrtParams {
    fn default() -> Self {
        Self {
            steering_range_m: None,
            goal_bias: 0.05,
            frontier_threshold_m: None,
            refinement_ratio: 0.1,
            initial_temperature: 1e-3,
            n_fail_max: 10,
            temperature_increase_rate: 0.5,
            c_max: None,
            max_iterations: 200_000,
            shortcut: false,
            shortcut_attempts: 300,
        }
    }
}

impl TrrtParams {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), PlanError> {
        let bad = |m: String| Err(PlanError::InvalidParameter(m));
        if let Some(d) = self.steering_range_m
            && !(d.is_finite() && d > 0.0)
        {
            return bad(format!("trrt steering_range_m must be > 0, got {d}"));
        }
        if let Some(d) = self.frontier_threshold_m
            && !(d.is_finite() && d >= 0.0)
        {
            return bad(format!("trrt frontier_threshold_m must be >= 0, got {d}"));
        }
        if !(0.0..1.0).contains(&self.goal_bias) {
            return bad(format!(
                "trrt goal_bias must be in [0, 1), got {}",
                self.goal_bias
            ));
        }
        if !(self.refinement_ratio > 0.0 && self.refinement_ratio <= 1.0) {
            return bad(format!(
                "trrt refinement_ratio must be in (0, 1], got {}",
                self.refinement_ratio
            ));
        }
        if !(self.initial_temperature.is_finite() && self.initial_temperature > 0.0) {
            return bad(format!(
                "trrt initial_temperature must be > 0, got {}",
                self.initial_temperature
            ));
        }
        if !(self.temperature_increase_rate.is_finite() && self.temperature_increase_rate > 0.0) {
            return bad(format!(
                "trrt temperature_increase_rate must be > 0, got {}",
                self.temperature_increase_rate
            ));
        }
        if self.max_iterations == 0 {
            return bad("trrt max_iterations must be at least 1".into());
        }
        Ok(())
    }
}

/// The T-RRT planner. `Trrt::default()` is `trrt`; [`Trrt::with_shortcut`] is `trrt-shortcut`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Trrt {
    /// Parameters.
    pub params: TrrtParams,
}

impl Trrt {
    /// T-RRT with shortcut post-processing (`trrt-shortcut`).
    pub fn with_shortcut() -> Self {
        Self {
            params: TrrtParams {
                shortcut: true,
                ..TrrtParams::default()
            },
        }
    }
}

/// A uniform bucket grid over the workspace for exact nearest-neighbour queries.
struct Buckets {
    size: f64,
    bw: usize,
    bh: usize,
    cells: Vec<Vec<u32>>,
}

impl Buckets {
    fn new(width_m: f64, height_m: f64, size: f64) -> Self {
        let bw = ((width_m / size).ceil() as usize).max(1);
        let bh = ((height_m / size).ceil() as usize).max(1);
        Self {
            size,
            bw,
            bh,
            cells: vec![Vec::new(); bw * bh],
        }
    }

    fn bucket(&self, p: [f64; 2]) -> (usize, usize) {
        let bx = ((p[0] / self.size).floor().max(0.0) as usize).min(self.bw - 1);
        let by = ((p[1] / self.size).floor().max(0.0) as usize).min(self.bh - 1);
        (bx, by)
    }

    fn insert(&mut self, p: [f64; 2], id: u32) {
        let (bx, by) = self.bucket(p);
        self.cells[by * self.bw + bx].push(id);
    }

    /// Nearest stored point to `q` (ties: lowest id). `pts` holds the coordinates by id.
    fn nearest(&self, q: [f64; 2], pts: &[[f64; 2]]) -> Option<(u32, f64)> {
        let (bx, by) = self.bucket(q);
        let mut best: Option<(u32, f64)> = None;
        let max_ring = self.bw.max(self.bh);
        for k in 0..=max_ring {
            let k = k as isize;
            let (x0, x1) = (bx as isize - k, bx as isize + k);
            let (y0, y1) = (by as isize - k, by as isize + k);
            for y in y0..=y1 {
                if y < 0 || y >= self.bh as isize {
                    continue;
                }
                let edge_row = y == y0 || y == y1;
                let mut x = x0;
                while x <= x1 {
                    if x >= 0 && x < self.bw as isize {
                        for &id in &self.cells[y as usize * self.bw + x as usize] {
                            let p = pts[id as usize];
                            let d = (p[0] - q[0]).hypot(p[1] - q[1]);
                            if best.is_none_or(|(bi, bd)| d < bd || (d == bd && id < bi)) {
                                best = Some((id, d));
                            }
                        }
                    }
                    // Interior rows of the ring: only the two end columns.
                    x = if edge_row || x == x1 { x + 1 } else { x1 };
                }
            }
            // Every point in ring k+1 or beyond is at least k·size away from q.
            if let Some((_, bd)) = best
                && bd <= k as f64 * self.size
            {
                break;
            }
        }
        best
    }
}

/// Temperature state of the transition test.
struct Transition {
    t: f64,
    k: f64,
    n_fail: usize,
    n_fail_max: usize,
    rate: f64,
    c_max: f64,
}

impl Transition {
    fn test(&mut self, ci: f64, cj: f64, dij: f64, cost_range: f64, rng: &mut ChaCha8Rng) -> bool {
        if cj > self.c_max {
            return false;
        }
        if cj < ci {
            return true;
        }
        let p = (-((cj - ci) / dij.max(1e-9)) / (self.k * self.t)).exp();
        if rng.random::<f64>() < p {
            if cost_range > 0.0 {
                self.t /= 2f64.powf((cj - ci) / (0.1 * cost_range));
            }
            self.t = self.t.max(1e-300);
            self.n_fail = 0;
            true
        } else {
            if self.n_fail > self.n_fail_max {
                self.t *= 2f64.powf(self.rate);
                self.n_fail = 0;
            } else {
                self.n_fail += 1;
            }
            false
        }
    }
}

impl Planner for Trrt {
    fn name(&self) -> &'static str {
        if self.params.shortcut {
            "trrt-shortcut"
        } else {
            "trrt"
        }
    }

    fn plan(&self, problem: &Problem<'_>, progress: &mut dyn Progress) -> Result<Route, PlanError> {
        // A 2D planner: zones with a floor or a ceiling are routed around (their columns
        // closed), like the zones closed from the ground.
        super::with_band_columns_closed(problem, |problem| self.plan_2d(problem, progress))
    }
}

impl Trrt {
    /// [`Planner::plan`] on a workspace whose no-fly zones are all closed columns.
    fn plan_2d(
        &self,
        problem: &Problem<'_>,
        progress: &mut dyn Progress,
    ) -> Result<Route, PlanError> {
        let p = self.params;
        p.validate()?;
        let (start, goal) = endpoints(problem)?;
        let t0 = Instant::now();
        let terrain = problem.terrain;
        let cell = terrain.cell_size();
        let (wm, hm) = terrain.extent();
        let delta = p
            .steering_range_m
            .unwrap_or_else(|| (10.0 * cell).max(wm.max(hm) / 50.0));
        let frontier = p.frontier_threshold_m.unwrap_or(delta);
        let zr = z_ref(problem);
        let s = [start[0], start[1]];
        let g = [goal[0], goal[1]];
        let cost_at = |q: [f64; 2]| cost_2d_at(problem, zr, q[0], q[1]);
        let c_start = cost_at(s).ok_or_else(|| {
            PlanError::InvalidStart("start is next to no-fly terrain (no cost defined)".into())
        })?;
        let c_goal = cost_at(g).ok_or_else(|| {
            PlanError::InvalidGoal("goal is next to no-fly terrain (no cost defined)".into())
        })?;
        let mut rng = ChaCha8Rng::seed_from_u64(problem.seed);
        let mut tr = Transition {
            t: p.initial_temperature,
            k: 0.5 * (c_start + c_goal),
            n_fail: 0,
            n_fail_max: p.n_fail_max,
            rate: p.temperature_increase_rate,
            c_max: p.c_max.unwrap_or(f64::INFINITY),
        };
        let mut pts: Vec<[f64; 2]> = vec![s];
        let mut cost: Vec<f64> = vec![c_start];
        let mut parent: Vec<u32> = vec![u32::MAX];
        let mut index = Buckets::new(wm, hm, delta);
        index.insert(s, 0);
        let (mut c_lo, mut c_hi) = (c_start, c_start);
        let mut n_refine = 0usize;
        let max_iter = p.max_iterations.min(problem.budget.max_expansions.max(1));
        let preprocess = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();

        // The root gets the same goal check as every new node.
        let mut solution: Option<u32> = None;
        if (g[0] - s[0]).hypot(g[1] - s[1]) <= delta && segment_flyable(terrain, s, g) {
            solution = Some(0);
        }
        let mut iter = 0usize;
        while solution.is_none() {
            if iter >= max_iter {
                return Err(PlanError::BudgetExhausted {
                    expanded: iter,
                    elapsed_s: t1.elapsed().as_secs_f64(),
                    detail: format!(
                        "trrt iteration limit {max_iter} reached with {} tree nodes",
                        pts.len()
                    ),
                });
            }
            iter += 1;
            if iter % 256 == 0 {
                if progress.is_cancelled() {
                    return Err(PlanError::Cancelled);
                }
                let el = t1.elapsed().as_secs_f64();
                if el > problem.budget.max_time_s {
                    return Err(PlanError::BudgetExhausted {
                        expanded: iter,
                        elapsed_s: el,
                        detail: format!(
                            "trrt time limit {:.1} s reached with {} tree nodes",
                            problem.budget.max_time_s,
                            pts.len()
                        ),
                    });
                }
            }
            let q_rand = if rng.random::<f64>() < p.goal_bias {
                g
            } else {
                [rng.random_range(0.0..wm), rng.random_range(0.0..hm)]
            };
            let Some((near, d_rand)) = index.nearest(q_rand, &pts) else {
                continue;
            };
            if d_rand < 1e-9 {
                continue;
            }
            // Minimum expansion control.
            let refinement = d_rand < frontier;
            if refinement && n_refine as f64 > p.refinement_ratio * pts.len() as f64 {
                continue;
            }
            let qn = pts[near as usize];
            let step = d_rand.min(delta);
            let q_new = [
                qn[0] + (q_rand[0] - qn[0]) * step / d_rand,
                qn[1] + (q_rand[1] - qn[1]) * step / d_rand,
            ];
            if !segment_flyable(terrain, qn, q_new) {
                continue;
            }
            let Some(c_new) = cost_at(q_new) else {
                continue;
            };
            if !tr.test(cost[near as usize], c_new, step, c_hi - c_lo, &mut rng) {
                continue;
            }
            let id = pts.len() as u32;
            pts.push(q_new);
            cost.push(c_new);
            parent.push(near);
            index.insert(q_new, id);
            c_lo = c_lo.min(c_new);
            c_hi = c_hi.max(c_new);
            if refinement {
                n_refine += 1;
            }
            if (g[0] - q_new[0]).hypot(g[1] - q_new[1]) <= delta
                && segment_flyable(terrain, q_new, g)
            {
                solution = Some(id);
            }
        }
        let mut path = vec![g];
        let mut k = solution.expect("loop ends with a solution");
        loop {
            path.push(pts[k as usize]);
            if parent[k as usize] == u32::MAX {
                break;
            }
            k = parent[k as usize];
        }
        path.reverse();
        let raw_cost = path_cost_2d(problem, &path).ok_or_else(|| {
            PlanError::NoRoute("trrt path crosses no-fly terrain (internal check)".into())
        })?;
        let mut final_cost = raw_cost;
        if p.shortcut {
            final_cost = shortcut(problem, zr, &mut path, p.shortcut_attempts, &mut rng);
            progress.note(&format!(
                "trrt-shortcut: 2D valley cost {raw_cost:.0} before shortcuts, {final_cost:.0} after"
            ));
        }
        let stats = SearchStats {
            expanded: iter,
            generated: pts.len(),
            plan_time_s: t1.elapsed().as_secs_f64(),
            preprocess_time_s: preprocess,
            cost: final_cost,
            ..SearchStats::default()
        };
        route_from_path(problem, self.name(), &path, stats, progress)
    }
}

/// Random shortcutting: replace the sub-path between two random vertices by the straight
/// segment when that segment is valid and cheaper under the 2D valley cost. Returns the new cost.
fn shortcut(
    problem: &Problem<'_>,
    zr: f64,
    path: &mut Vec<[f64; 2]>,
    attempts: usize,
    rng: &mut ChaCha8Rng,
) -> f64 {
    let step = problem.terrain.cell_size() / 2.0;
    let seg = |a: [f64; 2], b: [f64; 2]| segment_cost_2d(problem, zr, a, b, step);
    // Prefix sums of segment costs.
    let prefix = |path: &[[f64; 2]]| {
        let mut acc = vec![0.0];
        for w in path.windows(2) {
            let c = seg(w[0], w[1]).unwrap_or(f64::INFINITY);
            acc.push(acc.last().expect("non-empty") + c);
        }
        acc
    };
    let mut acc = prefix(path);
    for _ in 0..attempts {
        if path.len() < 3 {
            break;
        }
        let i = rng.random_range(0..path.len() - 2);
        let j = rng.random_range(i + 2..path.len());
        let (a, b) = (path[i], path[j]);
        if !segment_flyable(problem.terrain, a, b) {
            continue;
        }
        let Some(c) = seg(a, b) else { continue };
        if c + 1e-9 < acc[j] - acc[i] {
            path.drain(i + 1..j);
            acc = prefix(path);
        }
    }
    *acc.last().expect("non-empty")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bucket_nearest_matches_a_linear_scan() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut pts = Vec::new();
        let mut b = Buckets::new(1000.0, 600.0, 70.0);
        for i in 0..300u32 {
            let p = [rng.random_range(0.0..1000.0), rng.random_range(0.0..600.0)];
            pts.push(p);
            b.insert(p, i);
            for _ in 0..5 {
                let q = [
                    rng.random_range(-50.0..1050.0),
                    rng.random_range(-50.0..650.0),
                ];
                let (id, d) = b.nearest(q, &pts).unwrap();
                let best = pts
                    .iter()
                    .map(|p| (p[0] - q[0]).hypot(p[1] - q[1]))
                    .fold(f64::INFINITY, f64::min);
                assert!((d - best).abs() < 1e-12, "{id} {d} {best}");
            }
        }
    }

    #[test]
    fn transition_test_follows_the_rules() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut tr = Transition {
            t: 1.0,
            k: 1.0,
            n_fail: 0,
            n_fail_max: 2,
            rate: 1.0,
            c_max: 10.0,
        };
        assert!(
            tr.test(2.0, 1.0, 1.0, 1.0, &mut rng),
            "downhill is accepted"
        );
        assert!(
            !tr.test(2.0, 11.0, 1.0, 1.0, &mut rng),
            "above c_max is rejected"
        );
        // A huge uphill slope at low temperature is rejected, and repeated rejections heat up.
        tr.t = 1e-6;
        for _ in 0..4 {
            assert!(!tr.test(1.0, 5.0, 1.0, 4.0, &mut rng));
        }
        assert!(tr.t > 1e-6, "temperature rose after n_fail_max rejections");
        // A small uphill step at high temperature is accepted and cools down.
        tr.t = 1e6;
        let before = tr.t;
        assert!(tr.test(1.0, 1.1, 1.0, 4.0, &mut rng));
        assert!(tr.t < before);
    }
}
