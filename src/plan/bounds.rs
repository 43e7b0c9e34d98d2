//! Lower bounds on the cost of a problem's routes under the default objective, for the
//! comparison tables: how far from optimal is each planner?
//!
//! - **Heuristic at the start**: the admissible heuristic of Hybrid A* at the start
//!   ([`super::HybridAStar::start_heuristic`]): a proven lower bound on the cost of every
//!   flyable route (2D cost-to-go over the 3×3-minimum field, divided by the 16-connected
//!   detour factor, plus the least climb ahead; see [`super::hybrid_astar::heuristic`]).
//! - **2D optimum**: the cost of the `dijkstra-valley` route (the exact optimum of the same
//!   objective over the 8-connected grid, no turning radius, altitude profile of
//!   [`super::profile`]), measured by [`super::hybrid_astar::route_cost`]. Not a proven bound
//!   (grid paths are up to 8 % longer than straight lines, and its profile is not the flyable
//!   one), but the reference a kinematic route is measured against.

use serde::Serialize;

use super::dijkstra::{DijkstraParams, DijkstraValley};
use super::hybrid_astar::route_cost;
use super::{HybridAStar, ObjectiveKind, Planner, Problem};
use crate::progress::NoProgress;

/// Lower bounds (and the 2D reference) of one problem, default objective.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LowerBounds {
    /// Admissible heuristic at the start (proven lower bound); `None` when it cannot be computed
    /// (e.g. bad input, or the goal unreachable).
    pub heuristic: Option<f64>,
    /// Cost of the `dijkstra-valley` route under the default objective; `None` without a route.
    pub dijkstra_valley: Option<f64>,
}

impl LowerBounds {
    /// Both values for `problem` (default objective weights, whatever `problem.objective` is).
    pub fn of(problem: &Problem<'_>) -> Self {
        let mut p = problem.clone();
        p.objective = ObjectiveKind::Default;
        let heuristic = HybridAStar::default()
            .start_heuristic(&p)
            .ok()
            .filter(|h| h.is_finite());
        let dijkstra_valley = DijkstraValley {
            params: DijkstraParams::default(),
        }
        .plan(&p, &mut NoProgress)
        .ok()
        .map(|r| route_cost(&r, &p));
        Self {
            heuristic,
            dijkstra_valley,
        }
    }
}
