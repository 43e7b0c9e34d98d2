//! Planning: the [`Problem`] every planner solves, the [`Route`] every planner returns, and the
//! planners themselves behind one [`Planner`] trait.
//!
//! Units: metres, seconds, radians inside (degrees only at the edges). Headings are compass
//! bearings (0 = north, clockwise); pitch is the flight-path angle, positive climbing.

pub mod aircraft;
pub mod apf;
pub mod bounds;
pub mod collision;
pub mod cost;
pub mod dijkstra;
mod heap;
pub mod hybrid_astar;
pub mod optimize;
pub mod profile;
pub mod registry;
pub mod trrt;
pub mod vertical;

mod queue;

pub use aircraft::{Aircraft, AircraftError};
pub use cost::CostWeights;
pub use hybrid_astar::HybridAStar;

use serde::Serialize;

use crate::progress::Progress;
use crate::terrain::Terrain;
use crate::valley::ValleyMap;

/// A start or goal in the workspace frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Endpoint {
    /// Metres east of the workspace's SW corner.
    pub x: f64,
    /// Metres north of the workspace's SW corner.
    pub y: f64,
    /// Altitude MSL in metres; `None` means terrain + safety margin.
    pub z: Option<f64>,
    /// Compass heading in radians; `None` means free.
    pub heading: Option<f64>,
}

impl Endpoint {
    /// A point at `(x, y)` with default altitude and free heading.
    pub fn at(x: f64, y: f64) -> Self {
        Self {
            x,
            y,
            z: None,
            heading: None,
        }
    }
}

/// Which objective the valley planners minimise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectiveKind {
    /// Additive non-negative per-metre cost ([`CostWeights`]) with an admissible heuristic.
    #[default]
    Default,
    /// The paper's F = G + H with H of Eq. 10–18, reproduced literally (not admissible).
    Paper,
}

/// Node and time limits for a search. Exhausting one is a [`PlanError::BudgetExhausted`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Budget {
    /// Maximum node expansions (or iterations, for sampling planners).
    pub max_expansions: usize,
    /// Maximum wall time in seconds.
    pub max_time_s: f64,
}

impl Default for Budget {
    fn default() -> Self {
        Self {
            max_expansions: 5_000_000,
            max_time_s: 60.0,
        }
    }
}

/// Everything a planner needs. Borrowed so many planners can share one terrain and valley map.
#[derive(Debug, Clone)]
pub struct Problem<'a> {
    /// The workspace.
    pub terrain: &'a Terrain,
    /// The valley map of that workspace.
    pub valleys: &'a ValleyMap,
    /// Aircraft limits.
    pub aircraft: Aircraft,
    /// Start.
    pub start: Endpoint,
    /// Goal.
    pub goal: Endpoint,
    /// Objective variant.
    pub objective: ObjectiveKind,
    /// Weights of the default objective (also used by `dijkstra-valley`).
    pub weights: CostWeights,
    /// Search limits.
    pub budget: Budget,
    /// Seed for randomised planners.
    pub seed: u64,
    /// Threats: the exposure term of the default objective and the optional
    /// `--avoid-detection` constraint (`None`: no threats).
    pub exposure: Option<crate::visibility::ExposureTerm<'a>>,
}

impl<'a> Problem<'a> {
    /// A problem from `start` to `goal` (workspace metres, altitudes terrain + margin, free
    /// headings) with the default aircraft, objective, weights, budget and seed 0.
    pub fn new(
        terrain: &'a Terrain,
        valleys: &'a ValleyMap,
        start: (f64, f64),
        goal: (f64, f64),
    ) -> Self {
        Self {
            terrain,
            valleys,
            aircraft: Aircraft::default(),
            start: Endpoint::at(start.0, start.1),
            goal: Endpoint::at(goal.0, goal.1),
            objective: ObjectiveKind::Default,
            weights: CostWeights::default(),
            budget: Budget::default(),
            seed: 0,
            exposure: None,
        }
    }
}

/// One dense sample of a route.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RouteSample {
    /// Workspace x (m).
    pub x: f64,
    /// Workspace y (m).
    pub y: f64,
    /// Altitude MSL (m).
    pub z: f64,
    /// Compass heading (rad) of travel at this sample.
    pub heading: f64,
    /// Flight-path angle (rad), positive climbing.
    pub pitch: f64,
    /// Terrain elevation under the sample (m).
    pub terrain: f64,
    /// Height above ground (m) = z - terrain.
    pub agl: f64,
    /// Horizontal distance along the route from the start (m).
    pub s: f64,
}

/// Search statistics reported with a route.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct SearchStats {
    /// Nodes expanded (or iterations).
    pub expanded: usize,
    /// Nodes generated (successors evaluated).
    pub generated: usize,
    /// Planning wall time (s), excluding preprocessing.
    pub plan_time_s: f64,
    /// Preprocessing wall time (s): heuristic fields and the like, valley map excluded.
    pub preprocess_time_s: f64,
    /// Objective cost of the route as the planner measured it (planner-specific units).
    pub cost: f64,
    /// Proven lower bound on the cost of every flyable route of the problem, same units as
    /// `cost` (0 = none): Hybrid A* reports its admissible heuristic at the start. `cost /
    /// bound` bounds the route's suboptimality.
    pub bound: f64,
    /// Hybrid A*'s anytime (ARA*) bound on the optimum of the lattice it explored (0 = none):
    /// tighter than `bound`, but relative to the cell-pruned lattice, which depends on the
    /// expansion order (see [`hybrid_astar::anytime`]); a route found otherwise, or improved by
    /// the optimiser, may cost less.
    pub lattice_bound: f64,
    /// Search iterations (anytime Hybrid A*; 0 for planners without iterations).
    pub iterations: usize,
}

impl SearchStats {
    /// `cost / bound`, the proven suboptimality factor; `None` without a positive bound.
    pub fn suboptimality(&self) -> Option<f64> {
        (self.bound > 0.0 && self.cost.is_finite()).then(|| self.cost / self.bound)
    }
}

/// A planned route: dense samples (spacing ≤ half a cell) plus the planner's waypoints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Route {
    /// Which planner made it (its CLI name).
    pub planner: String,
    /// Dense samples from start to goal.
    pub samples: Vec<RouteSample>,
    /// Waypoints `(x, y, z)` the planner chose (node positions, for autopilot export).
    pub waypoints: Vec<[f64; 3]>,
    /// Search statistics.
    pub stats: SearchStats,
}

/// Why no route was returned. `NoRoute`, `BudgetExhausted`, `Stuck` and `Cancelled` are outcomes
/// (exit code 1); the others are bad input (exit code 2).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The start is off the map, over no-fly cells or below terrain + margin.
    #[error("start is invalid: {0}")]
    InvalidStart(String),
    /// The goal is off the map, over no-fly cells or below terrain + margin.
    #[error("goal is invalid: {0}")]
    InvalidGoal(String),
    /// A parameter is out of range.
    #[error("invalid planner parameter: {0}")]
    InvalidParameter(String),
    /// The goal cannot be reached (e.g. per the 2D cost-to-go).
    #[error("no route: {0}")]
    NoRoute(String),
    /// A node or time budget ran out before a route was found.
    #[error("search budget exhausted after {expanded} expansions and {elapsed_s:.2} s: {detail}")]
    BudgetExhausted {
        /// Expansions done.
        expanded: usize,
        /// Time spent (s).
        elapsed_s: f64,
        /// Which budget, and any hint.
        detail: String,
    },
    /// A local planner (APF) stopped in a local minimum after its escape budget.
    #[error("stuck in a local minimum: {0}")]
    Stuck(String),
    /// The progress sink asked to stop.
    #[error("cancelled")]
    Cancelled,
}

impl PlanError {
    /// True for "no route was found" outcomes (exit code 1) as opposed to bad input (exit code 2).
    pub fn is_outcome(&self) -> bool {
        matches!(
            self,
            PlanError::NoRoute(_)
                | PlanError::BudgetExhausted { .. }
                | PlanError::Stuck(_)
                | PlanError::Cancelled
        )
    }
}

/// A route planner. Implementations are plain parameter structs.
pub trait Planner {
    /// The CLI name (`hybrid-astar`, `dijkstra`, `dijkstra-valley`, `apf`, `trrt`).
    fn name(&self) -> &'static str;
    /// Plans a route for `problem`, reporting to `progress`.
    fn plan(&self, problem: &Problem<'_>, progress: &mut dyn Progress) -> Result<Route, PlanError>;
}

/// Runs `f` on `problem`, or, when its workspace has no-fly zones with a floor or a ceiling
/// ([`Terrain::bands`]), on the same problem over a copy of the workspace with those zones'
/// cells closed too ([`Terrain::with_band_columns_closed`]): the 2D planners (dijkstra, apf,
/// trrt) route around every zone rather than over or under it.
pub fn with_band_columns_closed<R>(problem: &Problem<'_>, f: impl FnOnce(&Problem<'_>) -> R) -> R {
    match problem.terrain.with_band_columns_closed() {
        None => f(problem),
        Some(t) => f(&Problem {
            terrain: &t,
            ..problem.clone()
        }),
    }
}

/// Start/goal altitude resolution shared by all planners: the given altitude, or terrain +
/// safety margin; errors when off the map, over no-fly cells or below terrain + margin.
pub fn resolve_endpoint(
    terrain: &Terrain,
    aircraft: &Aircraft,
    e: &Endpoint,
    what: &str,
) -> Result<(f64, f64, f64), String> {
    let (w, h) = terrain.extent();
    if !terrain.contains(e.x, e.y) {
        return Err(format!(
            "{what} ({:.0} m, {:.0} m) is off the map (workspace is {:.0} m x {:.0} m)",
            e.x, e.y, w, h
        ));
    }
    let ground = terrain.elevation_at(e.x, e.y).ok_or_else(|| {
        format!(
            "{what} ({:.0} m, {:.0} m) is over a no-fly (nodata) area",
            e.x, e.y
        )
    })?;
    let floor = ground + aircraft.safety_margin_m;
    if let Some(c) = aircraft.max_msl_m {
        let z = e.z.unwrap_or(floor);
        if z > c + 1e-6 {
            return Err(format!(
                "{what} altitude {z:.1} m is above the maximum altitude of {c:.0} m MSL \
                 (terrain {ground:.1} m + safety margin {:.1} m)",
                aircraft.safety_margin_m
            ));
        }
    }
    let p = match e.z {
        None => (e.x, e.y, floor),
        Some(z) if z + 1e-6 >= floor => (e.x, e.y, z),
        Some(z) => {
            return Err(format!(
                "{what} altitude {z:.1} m is below terrain {ground:.1} m + safety margin {:.1} m",
                aircraft.safety_margin_m
            ));
        }
    };
    let clearance = collision::Clearance::of(aircraft);
    if clearance.check_band(terrain, p.0, p.1, p.2, p.2).is_err() {
        let (lo, hi) = terrain.band_at(p.0, p.1).unwrap_or((f64::NAN, f64::NAN));
        return Err(format!(
            "{what} altitude {:.1} m is inside the altitude band of a no-fly zone there              ({lo:.0} m to {hi:.0} m MSL, conservatively, widened by the safety margin and the \
             smoothing allowance, {:.1} m)",
            p.2,
            clearance.band_margin()
        ));
    }
    Ok(p)
}
