//! Hybrid A* valley planner (Dolgov, Thrun, Montemerlo & Diebel 2008, "Practical search
//! techniques in path planning for autonomous driving"; the paper's Sec. 4).
//!
//! A best-first search over continuous 3D states `(x, y, z, ψ)` whose successors are the arc
//! primitives of [`primitives`] (fixed length, radius ≥ R, whole heading bins, constant pitch).
//! States are pruned per discretised key `(cell, heading bin, altitude band)`: a key is expanded
//! at most once (closed set) and a cheaper duplicate replaces the open one (lazy deletion in a
//! binary heap). Every primitive is checked at ≤ a quarter cell ([`crate::plan::collision`]):
//! inside the map, not over no-fly cells, altitude ≥ terrain + H_safe (and ≤ the optional
//! ceiling); `|Δz| ≤ h_max` holds by construction of the pitch set.
//!
//! Near the goal an **analytic expansion** ([`dubins`]) connects the node to the goal exactly:
//! horizontal Dubins path at the turning radius (the six words when a goal heading is given,
//! the two CS paths to the point otherwise) with a constant climb gradient within the pitch
//! limits, accepted only when collision-free.
//!
//! # Objectives
//! - [`ObjectiveKind::Default`]: the additive cost of [`CostWeights::element`], integrated at the
//!   check points, with `h = max(cost-to-go 2D (see [`heuristic`]), w_length · 3D distance)
//!   + w_climb · max(0, max(pass, z_goal) − z)` (the least climb still ahead, `pass` being the
//!   lowest peak altitude of any flight to the goal), which is admissible. The open list is
//!   ordered by `g + ε · h_2d + h_climb` (the climb part is not inflated, so the search is not
//!   rewarded for climbing early), raised where the altitude-aware [`guide`] finds the state
//!   too low for the terrain ahead, never above `min(cap, ε) · h`. Goal connections found by
//!   analytic expansion are kept as candidates and the search stops when the smallest priority
//!   in the open list reaches the best candidate. Every priority term lies in `[h, ε · h]`: with
//!   `ε = 1` the search is exact for the search graph (cell-pruned lattice + analytic
//!   connections) whatever the guide; otherwise the route costs at most `ε ×` that optimum
//!   (weighted A*). The [`anytime`] schedule then lowers ε while the budget lasts, and the
//!   route optimiser ([`crate::plan::optimize`]) smooths the result, and its altitude profile
//!   gets transition arcs under the vertical load-factor limits ([`crate::plan::vertical`]).
//! - [`ObjectiveKind::Paper`]: Eq. 10–18 literally (see [`paper`]), first connection wins.
//!
//! Units: metres, radians inside. Deterministic: no randomness, ties broken by insertion order.

pub mod anytime;
pub mod dubins;
pub mod guide;
pub mod heuristic;
pub mod paper;
pub mod prepared;
pub mod primitives;
mod search;

pub use anytime::{AnytimeParams, Quality};
pub use guide::{AltitudeGuide, GuideParams};
pub use heuristic::CostToGo;
pub use paper::PaperWeights;
pub use prepared::HeuristicCache;
pub use primitives::Primitives;

use serde::{Deserialize, Serialize};

use crate::plan::optimize::OptimizeParams;
use crate::plan::{ObjectiveKind, PlanError, Planner, Problem, Route};
use crate::progress::Progress;

#[allow(unused_imports)] // for intra-doc links
use crate::plan::CostWeights;

/// Hybrid A* parameters. `Default` gives the values used by the CLI and benchmarks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HybridAStar {
    /// Heading bins in a full circle (N).
    pub heading_bins: usize,
    /// Largest turn of one primitive in heading bins (ψ_max / 2 of Eq. 20); further limited
    /// by the turning radius.
    pub max_turn_bins: usize,
    /// Number of pitch angles (odd; Eq. 22), level included.
    pub pitch_steps: usize,
    /// Primitive length (m); `None` = max(1.5 cells, R · bin).
    pub step_m: Option<f64>,
    /// Altitude band of the closed-set key (m).
    pub altitude_band_m: f64,
    /// Suboptimality bound ε ≥ 1 of the (first) search (default objective only): every priority
    /// term lies in `[h, ε · h]` (`h` the admissible heuristic), so the route found costs at most
    /// ε × the optimum of the search graph (weighted A*). The 2D part of the heuristic is
    /// inflated by `min(inflation_2d, ε)` and the altitude guide is capped at
    /// `min(guide.cap, ε)`: `ε = 1` is an exact A* whatever the other settings. Default 2.5
    /// (= the guide's cap, the bound the pre-anytime planner had with its 2D inflation of 1.8).
    pub epsilon: f64,
    /// Inflation of the 2D part of the heuristic (used as `min(inflation_2d, ε)`). Default 1.8:
    /// on real 90 m tiles an exact search explores millions of (cell, heading, altitude) states
    /// for a 45 km route, 1.5–1.8 a few thousand (see `benches/plan.rs`); larger values turn
    /// greedy and get slower again in rugged terrain.
    pub inflation_2d: f64,
    /// Anytime improvement after the first route (ARA*-style, see [`anytime`]).
    pub anytime: AnytimeParams,
    /// The route optimiser applied to the search's route (default objective; see
    /// [`crate::plan::optimize`]).
    pub optimize: OptimizeParams,
    /// Horizontal distance to the goal (m) within which analytic expansion is tried;
    /// `None` = max(8 R, 8 steps).
    pub analytic_range_m: Option<f64>,
    /// Try the analytic expansion every this many in-range expansions (always within three
    /// steps of the goal).
    pub analytic_interval: usize,
    /// Weights of the paper objective.
    pub paper: PaperWeights,
    /// Altitude-aware guidance of the search order (default objective; see [`guide`]).
    pub guide: GuideParams,
}

impl Default for HybridAStar {
    fn default() -> Self {
        Self {
            heading_bins: 16,
            max_turn_bins: 2,
            pitch_steps: 5,
            step_m: None,
            altitude_band_m: 20.0,
            epsilon: 2.5,
            inflation_2d: 1.8,
            anytime: AnytimeParams::default(),
            optimize: OptimizeParams::default(),
            analytic_range_m: None,
            analytic_interval: 4,
            paper: PaperWeights::default(),
            guide: GuideParams::default(),
        }
    }
}

impl HybridAStar {
    /// Checks the parameter ranges.
    pub fn validate(&self) -> Result<(), PlanError> {
        let bad = |s: String| Err(PlanError::InvalidParameter(s));
        if !(self.altitude_band_m.is_finite() && self.altitude_band_m > 0.0) {
            return bad(format!(
                "altitude_band_m must be > 0, got {}",
                self.altitude_band_m
            ));
        }
        if !(self.epsilon.is_finite() && self.epsilon >= 1.0) {
            return bad(format!("epsilon must be >= 1, got {}", self.epsilon));
        }
        if !(self.inflation_2d.is_finite() && self.inflation_2d >= 1.0) {
            return bad(format!(
                "inflation_2d must be >= 1, got {}",
                self.inflation_2d
            ));
        }
        self.anytime.validate()?;
        self.optimize.validate()?;
        if let Some(r) = self.analytic_range_m {
            if !(r.is_finite() && r > 0.0) {
                return bad(format!("analytic_range_m must be > 0, got {r}"));
            }
        }
        if self.analytic_interval == 0 {
            return bad("analytic_interval must be >= 1".into());
        }
        if self.max_turn_bins == 0 {
            return bad("max_turn_bins must be >= 1".into());
        }
        self.guide.validate()?;
        self.paper.validate().map_err(PlanError::InvalidParameter)
    }

    /// Plans like [`Planner::plan`] and also returns the iterations of the anytime search
    /// (one per inflation tried, each with its incumbent cost and proven bound).
    pub fn plan_anytime(
        &self,
        problem: &Problem<'_>,
        progress: &mut dyn Progress,
    ) -> Result<(Route, Vec<anytime::Iteration>), PlanError> {
        self.plan_anytime_cached(problem, progress, None)
    }

    /// [`HybridAStar::plan_anytime`] reusing the per-goal preprocessing (2D cost-to-go,
    /// altitude guide, chord bounds) kept in `cache` by earlier plans on the same workspace,
    /// and leaving this plan's there. The route is the one the uncached plan finds (see
    /// [`prepared`]); `cache` must belong to `problem.terrain` and `problem.valleys`.
    pub fn plan_anytime_cached(
        &self,
        problem: &Problem<'_>,
        progress: &mut dyn Progress,
        cache: Option<&HeuristicCache>,
    ) -> Result<(Route, Vec<anytime::Iteration>), PlanError> {
        self.validate()?;
        let t0 = std::time::Instant::now();
        let ctx = search::Ctx::new_cached(self, problem, progress, cache)?;
        let pre = t0.elapsed().as_secs_f64();
        let searched = ctx.search(progress, problem.objective == ObjectiveKind::Paper, t0);
        ctx.release(cache);
        let (mut route, its) = searched?;
        route.stats.preprocess_time_s = pre;
        let t1 = std::time::Instant::now();
        // The optimiser, then the load-factor smoothing (which keeps the search's own route
        // when the optimised one cannot be smoothed within the limits).
        let (mut out, rep) = if self.optimize.enabled && problem.objective == ObjectiveKind::Default
        {
            let (out, _, rep) = crate::plan::optimize::optimize_and_smooth(
                &route,
                problem,
                &self.optimize,
                progress,
            )?;
            (out, rep)
        } else {
            progress.start("vertical smoothing", 0);
            let r = crate::plan::vertical::smooth_route(problem, &route, progress);
            progress.finish();
            r
        };
        if rep.smoothed && problem.objective == ObjectiveKind::Default {
            // The cost reported (and its suboptimality) is the smoothed route's.
            out.stats.cost = route_cost(&out, problem);
        }
        out.stats.plan_time_s += t1.elapsed().as_secs_f64();
        Ok((out, its))
    }

    /// The parameters of a quality level ([`Quality`]): the default parameters with that
    /// level's anytime schedule.
    pub fn with_quality(quality: Quality) -> Self {
        Self {
            anytime: quality.anytime(),
            optimize: OptimizeParams {
                enabled: quality != Quality::Fast,
                ..OptimizeParams::default()
            },
            ..Self::default()
        }
    }

    /// The admissible heuristic value at the start of `problem` (default objective), computed
    /// the way the planner does: for tests and reports.
    pub fn start_heuristic(&self, problem: &Problem<'_>) -> Result<f64, PlanError> {
        let ctx = search::Ctx::new(self, problem, &mut crate::progress::NoProgress)?;
        let (x, y, z) = ctx.start;
        Ok(ctx.heuristic(x, y, z))
    }
}

impl Planner for HybridAStar {
    fn name(&self) -> &'static str {
        "hybrid-astar"
    }

    fn plan(&self, problem: &Problem<'_>, progress: &mut dyn Progress) -> Result<Route, PlanError> {
        self.plan_anytime(problem, progress).map(|(route, _)| route)
    }
}

/// A [`HybridAStar`] planning with a [`HeuristicCache`] (the server's re-plans): the same
/// routes as the planner alone, with the per-goal preprocessing reused between plans.
#[derive(Debug, Clone, Copy)]
pub struct Cached<'c> {
    /// The planner's parameters.
    pub planner: HybridAStar,
    /// The cache of the workspace planned on.
    pub cache: &'c HeuristicCache,
}

impl Planner for Cached<'_> {
    fn name(&self) -> &'static str {
        "hybrid-astar"
    }

    fn plan(&self, problem: &Problem<'_>, progress: &mut dyn Progress) -> Result<Route, PlanError> {
        self.planner
            .plan_anytime_cached(problem, progress, Some(self.cache))
            .map(|(route, _)| route)
    }
}

/// Recomputes the default objective of a route from its samples (each chord charged with the
/// field at its end point, as the planner does). Arcs are measured by chords, so the result is
/// slightly below the planner's own [`crate::plan::SearchStats::cost`] on turns.
pub fn route_cost(route: &Route, problem: &Problem<'_>) -> f64 {
    let z_ref = problem.terrain.reference_range().0 + problem.aircraft.safety_margin_m;
    route
        .samples
        .windows(2)
        .map(|w| {
            let ds = (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
            let dz = w[1].z - w[0].z;
            let dv = problem.valleys.distance_at(w[1].x, w[1].y);
            let e = problem
                .exposure
                .and_then(|e| e.element(w[1].x, w[1].y, w[1].z, ds))
                .unwrap_or(0.0);
            problem.weights.element(ds, dz, dv, w[1].z, z_ref) + e
        })
        .sum()
}
