//! Anytime Hybrid A*: after the first (inflated) route, further searches with falling
//! inflation that reuse the search effort (ARA*, Likhachev, Gordon & Thrun 2003), each ending
//! with a proven lower bound on the optimum of the search graph.
//!
//! # Method
//! Iteration `k` is a weighted A* whose priority terms lie in `[h, ε_k · h]` (`h` the admissible
//! heuristic, see [`super`]). States keep their cost `g` across iterations. A state whose key is
//! already closed in the current iteration and that is reached more cheaply is not reopened but
//! set aside (ARA*'s INCONS list); when an iteration ends (the smallest priority in the open list
//! reaches the incumbent route's cost, or the open list is empty), the next `ε` is
//! `1 + decay · (ε − 1)` (snapped to `final_epsilon` below 1.01 of it), the closed set is
//! cleared, and the open list is rebuilt from the open and set-aside states with the new
//! priorities. Goal connections (analytic expansion) found in any iteration compete for the
//! incumbent, so the route cost never increases with more work.
//!
//! # Bound
//! After each completed iteration with incumbent cost `C` the bound is raised to
//! `min(C, max(C / ε_k, min over open ∪ set-aside of g + h))` (the ARA* suboptimality bound);
//! before any iteration completes it is `h(start)`, the admissible heuristic at the start, a
//! lower bound on the cost of every flyable route. Both are lower bounds on the optimum of the
//! search graph, so the reported `cost / bound` bounds the route's suboptimality.
//! An interrupted iteration (time or expansion budget) keeps the incumbent and the bound of the
//! last completed one.
//!
//! # Budget
//! The improving iterations may spend `improve_ratio × (E₁ + cells / cells_per_expansion)`
//! expansions, `E₁` being the first iteration's and `cells / cells_per_expansion` the
//! preprocessing of the workspace's cells (2D cost-to-go, guide, chord bounds) counted in
//! expansions of about the same time (measured: one expansion ≈ 64 cells of preprocessing on
//! the scenario workspaces), and at least `min_improve_expansions`. So the whole call takes
//! about `1 + improve_ratio` times the first route's whole call plus the optimiser; counting
//! expansions instead of seconds keeps the result deterministic.
//! The problem's `--max-time` and `--max-expansions` bound the whole call.

use serde::{Deserialize, Serialize};

use crate::plan::PlanError;

/// Parameters of the anytime improvement (default objective only).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AnytimeParams {
    /// Improve the first route with falling inflation.
    pub enabled: bool,
    /// Last inflation of the schedule (≥ 1; 1 = exact search of the graph).
    pub final_epsilon: f64,
    /// Next inflation `1 + decay · (ε − 1)`, in (0, 1).
    pub decay: f64,
    /// Expansions of the improving iterations as a multiple of the first one's (`inf` = up to
    /// the problem's budget).
    pub improve_ratio: f64,
    /// Expansions the improving iterations may spend at least.
    pub min_improve_expansions: usize,
    /// Workspace cells whose preprocessing takes about as long as one expansion.
    pub cells_per_expansion: f64,
}

impl Default for AnytimeParams {
    fn default() -> Self {
        Quality::Balanced.anytime()
    }
}

impl AnytimeParams {
    /// Checks the parameter ranges.
    pub fn validate(&self) -> Result<(), PlanError> {
        let bad = |s: String| Err(PlanError::InvalidParameter(s));
        if !(self.final_epsilon.is_finite() && self.final_epsilon >= 1.0) {
            return bad(format!(
                "anytime.final_epsilon must be >= 1, got {}",
                self.final_epsilon
            ));
        }
        if !(self.decay > 0.0 && self.decay < 1.0) {
            return bad(format!(
                "anytime.decay must be in (0, 1), got {}",
                self.decay
            ));
        }
        if !(self.cells_per_expansion.is_finite() && self.cells_per_expansion > 0.0) {
            return bad(format!(
                "anytime.cells_per_expansion must be > 0, got {}",
                self.cells_per_expansion
            ));
        }
        if self.improve_ratio.is_nan() || self.improve_ratio < 0.0 {
            return bad(format!(
                "anytime.improve_ratio must be >= 0, got {}",
                self.improve_ratio
            ));
        }
        Ok(())
    }

    /// The inflation after `eps`: `1 + decay · (eps − 1)`, never below `final_epsilon`, and
    /// snapped to it when within 1 % of it.
    pub fn next_epsilon(&self, eps: f64) -> f64 {
        let e = 1.0 + self.decay * (eps - 1.0);
        if e <= self.final_epsilon * 1.01 {
            self.final_epsilon
        } else {
            e
        }
    }

    /// Expansion limit of the improving iterations after a first iteration of `first`
    /// expansions on a workspace of `cells` cells (saturating).
    pub fn improve_limit(&self, first: usize, cells: usize) -> usize {
        let work = first as f64 + cells as f64 / self.cells_per_expansion;
        let extra = (self.improve_ratio * work).max(self.min_improve_expansions as f64);
        if extra >= usize::MAX as f64 {
            usize::MAX
        } else {
            first.saturating_add(extra as usize)
        }
    }
}

/// A planning quality users choose (`--quality`): how much work goes into improving the
/// first route. Every level keeps the same constraints; only the cost of the route changes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quality {
    /// The first inflated route (ε = 2.5), no improvement: the planner before anytime search.
    Fast,
    /// The first route, improving iterations worth 0.3 of its whole call's work, then the
    /// route optimiser. The default.
    #[default]
    Balanced,
    /// Improving iterations down to ε = 1 within the problem's budget, then the optimiser.
    Best,
}

impl Quality {
    /// The anytime parameters of this level.
    pub fn anytime(self) -> AnytimeParams {
        let base = AnytimeParams {
            enabled: true,
            final_epsilon: 1.0,
            decay: 0.5,
            improve_ratio: 0.3,
            min_improve_expansions: 0,
            cells_per_expansion: 64.0,
        };
        match self {
            Quality::Fast => AnytimeParams {
                enabled: false,
                ..base
            },
            // At least 4000 improving expansions (about 30 ms): on short routes over small
            // workspaces the share of the first call is only ~1000, which left the San Gabriel
            // lower canyon 4.8 % above the long-budget best (0.9 % with 4000; docs/OPTIMALITY.md).
            Quality::Balanced => AnytimeParams {
                min_improve_expansions: 4000,
                ..base
            },
            Quality::Best => AnytimeParams {
                improve_ratio: f64::INFINITY,
                min_improve_expansions: 0,
                ..base
            },
        }
    }

    /// The level called `name` (`fast`, `balanced`, `best`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "fast" => Some(Quality::Fast),
            "balanced" => Some(Quality::Balanced),
            "best" => Some(Quality::Best),
            _ => None,
        }
    }
}

/// One completed (or interrupted) iteration of the anytime search.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Iteration {
    /// Inflation of this iteration.
    pub epsilon: f64,
    /// Incumbent route cost at its end (INFINITY = none yet).
    pub cost: f64,
    /// Proven lower bound on the optimum after it.
    pub bound: f64,
    /// Expansions so far (all iterations).
    pub expanded: usize,
    /// Seconds since the search started.
    pub elapsed_s: f64,
    /// False when a budget interrupted it.
    pub complete: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_falls_to_the_final_epsilon() {
        let a = Quality::Balanced.anytime();
        let mut e = 2.5;
        let mut seen = vec![e];
        while e > a.final_epsilon {
            let n = a.next_epsilon(e);
            assert!(n < e);
            e = n;
            seen.push(e);
        }
        assert_eq!(*seen.last().unwrap(), 1.0);
        assert!(seen.len() < 12, "{seen:?}");
        // The share of the first call's work, or the floor of 4000 improving expansions.
        assert_eq!(a.improve_limit(20_000, 64_000), 20_000 + 6_300);
        assert_eq!(a.improve_limit(100, 64_000), 100 + 4_000);
        assert_eq!(a.improve_limit(100_000, 0), 130_000);
        assert_eq!(Quality::Best.anytime().improve_limit(10, 10), usize::MAX);
        assert!(AnytimeParams { decay: 1.0, ..a }.validate().is_err());
    }
}
