//! The run matrix of `thalweg compare`: every planner on every start–goal problem, `repeats`
//! times each.
//!
//! Planners are trait objects ([`Planner`]), so the runner knows none of them by name.
//! Planners are deterministic for a fixed seed, so route and metrics come from the first run;
//! the repeats only measure time. **Time cost** is the runner's wall clock around
//! [`Planner::plan`] minus the preprocessing time the planner reports
//! ([`crate::plan::SearchStats::preprocess_time_s`]), median over the repeats; preprocessing is
//! reported apart (median as well). A planner that fails is not repeated: its outcome (the
//! [`PlanError`]) is kept and shown in the tables in place of numbers.

use std::time::Instant;

use serde::Serialize;

use crate::metrics::{self, Metrics};
use crate::plan::bounds::LowerBounds;
use crate::plan::hybrid_astar::route_cost;
use crate::plan::{PlanError, Planner, Problem, Route};
use crate::progress::Progress;
use crate::visibility::ThreatExposure;
use crate::visibility::exposure::{self, RandomObservers};

/// One start–goal problem with its name.
#[derive(Debug, Clone)]
pub struct NamedProblem<'a> {
    /// Pair name.
    pub name: String,
    /// Straight-line (geodesic) start–goal distance (m), for the tables.
    pub distance_m: f64,
    /// The problem.
    pub problem: Problem<'a>,
}

/// What came of one planner on one pair.
#[derive(Debug, Clone, Serialize)]
#[serde(rename_all = "snake_case", tag = "status")]
pub enum Outcome {
    /// A route, with its metrics (from the first run).
    Route {
        /// The route.
        #[serde(skip)]
        route: Box<Route>,
        /// Its metrics.
        metrics: Box<Metrics>,
    },
    /// No route; the planner's error.
    Failed {
        /// The error in words (`no route: …`, `stuck in a local minimum: …`, …).
        message: String,
        /// True when the error is an outcome (no route found) rather than bad input.
        is_outcome: bool,
    },
}

/// One planner on one pair.
#[derive(Debug, Clone, Serialize)]
pub struct PlannerRun {
    /// The planner's name.
    pub planner: String,
    /// Route and metrics, or the failure.
    pub outcome: Outcome,
    /// Runs made (1 when the planner failed).
    pub runs: usize,
    /// Median time cost over the runs (s): wall time minus reported preprocessing.
    pub time_s: f64,
    /// Median preprocessing time the planner reported (s).
    pub preprocess_time_s: f64,
    /// Time cost of every run (s).
    pub times_s: Vec<f64>,
    /// The route's default-objective cost recomputed from its samples
    /// ([`crate::plan::hybrid_astar::route_cost`], the same measure for every planner).
    pub cost: Option<f64>,
    /// The planner's own bound on the optimum of its explored lattice
    /// ([`crate::plan::SearchStats::lattice_bound`]), if it has one.
    pub bound: Option<f64>,
    /// The route's mean seen fraction over the pair's random ground observers
    /// ([`crate::visibility::exposure::mean_seen_fraction`], observers
    /// [`RandomObservers::default`]): the threat-free masking metric, 0 = hidden from all.
    pub observer_seen_fraction: Option<f64>,
    /// Exposure to the problem's threats (seen by any), when it has threats.
    pub exposure: Option<ThreatExposure>,
}

impl PlannerRun {
    /// The metrics, when there is a route.
    pub fn metrics(&self) -> Option<&Metrics> {
        match &self.outcome {
            Outcome::Route { metrics, .. } => Some(metrics),
            Outcome::Failed { .. } => None,
        }
    }

    /// The route, when there is one.
    pub fn route(&self) -> Option<&Route> {
        match &self.outcome {
            Outcome::Route { route, .. } => Some(route),
            Outcome::Failed { .. } => None,
        }
    }
}

/// Every planner on one pair.
#[derive(Debug, Clone, Serialize)]
pub struct PairResult {
    /// Pair name.
    pub pair: String,
    /// Straight-line start–goal distance (m).
    pub distance_m: f64,
    /// One entry per planner, in the order given.
    pub runs: Vec<PlannerRun>,
    /// Lower bounds of the problem (default objective).
    pub bounds: LowerBounds,
    /// The random ground observers of [`PlannerRun::observer_seen_fraction`] (`None` when
    /// they could not be placed).
    pub observers: Option<RandomObservers>,
}

/// Why the matrix stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    /// Repeats must be at least 1.
    #[error("repeats must be at least 1")]
    NoRepeats,
    /// No planners were given.
    #[error("no planners to run")]
    NoPlanners,
    /// The progress sink asked to stop.
    #[error("cancelled")]
    Cancelled,
}

/// Median of a non-empty slice (mean of the middle two for even lengths); 0 for empty.
pub fn median(values: &[f64]) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Forwards a planner's notes (prefixed) and the cancel flag to the runner's sink, but keeps
/// the planner's own phases off it so the matrix progress bar stays one bar.
struct PlannerProgress<'p> {
    parent: &'p mut dyn Progress,
    prefix: String,
}

impl Progress for PlannerProgress<'_> {
    fn note(&mut self, message: &str) {
        self.parent.note(&format!("{}: {message}", self.prefix));
    }
    fn is_cancelled(&self) -> bool {
        self.parent.is_cancelled()
    }
}

/// Runs every planner on one problem `repeats` times.
pub fn run_pair(
    problem: &NamedProblem<'_>,
    planners: &[Box<dyn Planner>],
    repeats: usize,
    progress: &mut dyn Progress,
) -> Result<PairResult, RunError> {
    if repeats == 0 {
        return Err(RunError::NoRepeats);
    }
    let p = &problem.problem;
    let mut runs = Vec::with_capacity(planners.len());
    for planner in planners {
        let mut times = Vec::with_capacity(repeats);
        let mut pre = Vec::with_capacity(repeats);
        let mut first: Option<Outcome> = None;
        for k in 0..repeats {
            if progress.is_cancelled() {
                return Err(RunError::Cancelled);
            }
            let mut sink = PlannerProgress {
                parent: &mut *progress,
                prefix: format!("{} / {}", problem.name, planner.name()),
            };
            let t0 = Instant::now();
            let result = planner.plan(p, &mut sink);
            let wall = t0.elapsed().as_secs_f64();
            match result {
                Ok(route) => {
                    let pre_s = route.stats.preprocess_time_s.max(0.0);
                    times.push((wall - pre_s).max(0.0));
                    pre.push(pre_s);
                    if first.is_none() {
                        let m = metrics::evaluate(&route, p.terrain, p.valleys, &p.aircraft);
                        first = Some(Outcome::Route {
                            route: Box::new(route),
                            metrics: Box::new(m),
                        });
                    }
                    progress.advance(1);
                }
                Err(PlanError::Cancelled) => return Err(RunError::Cancelled),
                Err(e) => {
                    times.push(wall);
                    if first.is_none() {
                        progress.note(&format!("{} / {}: {e}", problem.name, planner.name()));
                        first = Some(Outcome::Failed {
                            message: e.to_string(),
                            is_outcome: e.is_outcome(),
                        });
                    }
                    // Deterministic planners fail the same way again: skip the repeats.
                    progress.advance((repeats - k) as u64);
                    break;
                }
            }
        }
        let outcome = first.expect("at least one run was made");
        let route = match &outcome {
            Outcome::Route { route, .. } => Some(route),
            Outcome::Failed { .. } => None,
        };
        let cost = route.map(|r| route_cost(r, p));
        let bound = route.map(|r| r.stats.lattice_bound).filter(|b| *b > 0.0);
        runs.push(PlannerRun {
            cost,
            bound,
            observer_seen_fraction: None,
            exposure: route.and_then(|r| {
                p.exposure
                    .map(|e| exposure::evaluate(r, e.masking, p.aircraft.airspeed_mps).total)
            }),
            planner: planner.name().to_string(),
            runs: times.len(),
            time_s: median(&times),
            preprocess_time_s: median(&pre),
            times_s: times,
            outcome,
        });
    }
    // The threat-free masking metric: the same seeded observers for every planner of the pair.
    let observers = RandomObservers::default();
    let mut placed = None;
    if runs.iter().any(|r| r.route().is_some()) {
        if let Ok(m) = observers.masking(p.terrain, (p.start.x, p.start.y), (p.goal.x, p.goal.y)) {
            if !m.is_empty() {
                for r in &mut runs {
                    r.observer_seen_fraction = r
                        .route()
                        .map(|route| exposure::mean_seen_fraction(route, &m));
                }
                placed = Some(observers);
            }
        }
    }
    Ok(PairResult {
        pair: problem.name.clone(),
        distance_m: problem.distance_m,
        runs,
        bounds: LowerBounds::of(p),
        observers: placed,
    })
}

/// Runs every planner on every problem, reporting one progress phase of
/// `problems × planners × repeats` runs.
pub fn run_matrix(
    problems: &[NamedProblem<'_>],
    planners: &[Box<dyn Planner>],
    repeats: usize,
    progress: &mut dyn Progress,
) -> Result<Vec<PairResult>, RunError> {
    if repeats == 0 {
        return Err(RunError::NoRepeats);
    }
    if planners.is_empty() {
        return Err(RunError::NoPlanners);
    }
    let total = (problems.len() * planners.len() * repeats) as u64;
    progress.start("planning", total);
    let mut out = Vec::with_capacity(problems.len());
    for p in problems {
        match run_pair(p, planners, repeats, progress) {
            Ok(r) => out.push(r),
            Err(e) => {
                progress.finish();
                return Err(e);
            }
        }
    }
    progress.finish();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn medians() {
        assert_eq!(median(&[]), 0.0);
        assert_eq!(median(&[3.0]), 3.0);
        assert_eq!(median(&[5.0, 1.0, 3.0]), 3.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
    }
}
