//! Multi-leg missions: one route through ordered via-points, planned leg by leg with any
//! [`Planner`].
//!
//! A leg starts where the previous one ended, at its final altitude and with its final heading
//! (a smooth joint: continuous in heading and altitude). When no route leaves a via-point with
//! that heading (an outcome error of the planner, not bad input, within a bounded share of the
//! budget: [`KEPT_HEADING_EXPANSIONS`]), the leg is planned again with a free heading, and then the previous leg is planned again to arrive with the heading the new
//! leg leaves with (kept when that succeeds: the joint is smooth again). Otherwise the
//! flyability checker judges the joint (a corner there shows up as a turn tighter than the
//! aircraft's radius) and the leg says so ([`Leg::free_heading_retry`]). A via-point's own altitude and heading, when given, are
//! the goal of the leg arriving there, and so the start of the next.
//!
//! The legs share one time budget (each leg gets what is left); the expansion budget applies to
//! each leg. The joined route's statistics add the legs' work and cost; it has no proven bound
//! (the legs' bounds are for their own joint headings, not for the whole).

use std::time::Instant;

use serde::Serialize;

use crate::metrics::{self, Metrics};
use crate::plan::{Aircraft, Endpoint, PlanError, Planner, Problem, Route, RouteSample};
use crate::progress::Progress;
use crate::terrain::Terrain;
use crate::valley::ValleyMap;

/// Largest number of via-points a mission may have (bounds the work and the allocations).
pub const MAX_VIA: usize = 1000;

/// Most expansions a leg may spend leaving a via-point with the previous leg's final heading
/// before it is planned with a free heading (and the previous leg, planned again to arrive
/// with the free heading, may spend). A heading that points at a canyon wall, at an
/// altitude too low to turn, can make the search try every state it reaches before it gives
/// up (measured on Big Tujunga Canyon: the whole 60 s budget, over a million expansions),
/// while a leg that can leave with its heading needs far fewer (4–25 k expansions for the
/// 5–57 km scenario pairs).
pub const KEPT_HEADING_EXPANSIONS: usize = 250_000;

/// Share of the time left that a leg may spend keeping the previous leg's heading (see
/// [`KEPT_HEADING_EXPANSIONS`]).
pub const KEPT_HEADING_TIME_SHARE: f64 = 0.5;

/// Where one leg lies on the joined route.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Leg {
    /// Index of the leg's first sample in the joined route.
    pub first_sample: usize,
    /// Index of the leg's last sample (the next leg's first).
    pub last_sample: usize,
    /// Planning time of the leg (s, preprocessing excluded).
    pub plan_time_s: f64,
    /// Node expansions of the leg.
    pub expanded: usize,
    /// True when the leg could not start with the previous leg's heading and was planned with
    /// a free heading (the checker judges the joint).
    pub free_heading_retry: bool,
}

/// A route through via-points and where its legs lie on it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MultiLeg {
    /// The joined route (start, via-points in order, goal).
    pub route: Route,
    /// The legs, in order (one more than the via-points).
    pub legs: Vec<Leg>,
}

/// A leg that could not be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("leg {leg} of {legs}: {error}")]
pub struct LegError {
    /// The failed leg (1-based).
    pub leg: usize,
    /// Number of legs.
    pub legs: usize,
    /// The planner's error.
    pub error: PlanError,
}

impl LegError {
    /// True for "no route was found" outcomes (exit code 1), as [`PlanError::is_outcome`].
    pub fn is_outcome(&self) -> bool {
        self.error.is_outcome()
    }
}

/// Plans `problem.start` → `via[0]` → … → `problem.goal` with `planner` and joins the legs into
/// one route. With no via-points this is one call of the planner. The goal heading applies to
/// the last leg; the start heading to the first.
pub fn plan_through(
    planner: &dyn Planner,
    problem: &Problem<'_>,
    via: &[Endpoint],
    progress: &mut dyn Progress,
) -> Result<MultiLeg, LegError> {
    plan_through_with(planner, problem, via, &[], progress)
}

/// [`plan_through`] with an aircraft per leg (a mission's per-leg airspeeds): leg `k` is planned
/// with `leg_aircraft[k]` (the problem's aircraft for legs beyond the slice), so its turning
/// radius and vertical load-factor limits are those of its airspeed. The joints are smoothed
/// on the whole route with the aircraft of the largest airspeed of all legs (the smallest
/// load-factor curvature limits, `(n − 1)·g/V²`: conservative on every leg).
pub fn plan_through_with(
    planner: &dyn Planner,
    problem: &Problem<'_>,
    via: &[Endpoint],
    leg_aircraft: &[Aircraft],
    progress: &mut dyn Progress,
) -> Result<MultiLeg, LegError> {
    let legs = via.len() + 1;
    let fail = |leg: usize, error: PlanError| LegError {
        leg: leg + 1,
        legs,
        error,
    };
    if via.len() > MAX_VIA {
        return Err(fail(
            0,
            PlanError::InvalidParameter(format!("{} via-points (at most {MAX_VIA})", via.len())),
        ));
    }
    let mut stops = Vec::with_capacity(legs + 1);
    stops.push(problem.start);
    stops.extend_from_slice(via);
    stops.push(problem.goal);
    let t0 = Instant::now();
    let total_s = problem.budget.max_time_s;
    let left = |t0: Instant| (total_s - t0.elapsed().as_secs_f64()).max(1e-3);
    // Each leg's route and the start it was planned from.
    let mut routes: Vec<Route> = Vec::with_capacity(legs);
    let mut starts: Vec<Endpoint> = Vec::with_capacity(legs);
    let mut out: Vec<Leg> = Vec::with_capacity(legs);
    for leg in 0..legs {
        let (a, b) = (stops[leg], stops[leg + 1]);
        let mut p = problem.clone();
        if let Some(a) = leg_aircraft.get(leg) {
            p.aircraft = *a;
        }
        p.start = match routes.last() {
            None => a,
            Some(r) => {
                let last = r.samples.last().copied();
                Endpoint {
                    x: a.x,
                    y: a.y,
                    z: last.map(|s| s.z).or(a.z),
                    heading: last.map(|s| s.heading).or(a.heading),
                }
            }
        };
        p.goal = b;
        p.budget.max_time_s = left(t0);
        // Keeping the previous leg's heading gets a bounded share of the budget, so that a
        // heading with no way out leaves time for the free-heading retry.
        let inherited = leg > 0 && p.start.heading.is_some();
        let mut keep = p.clone();
        if inherited {
            keep.budget.max_expansions = keep.budget.max_expansions.min(KEPT_HEADING_EXPANSIONS);
            keep.budget.max_time_s = KEPT_HEADING_TIME_SHARE * p.budget.max_time_s;
        }
        let first = planner.plan(&keep, progress);
        let retry =
            inherited && matches!(&first, Err(e) if e.is_outcome() && *e != PlanError::Cancelled);
        let result = if retry {
            p.start.heading = None;
            p.budget.max_time_s = left(t0);
            planner.plan(&p, progress)
        } else {
            first
        };
        let route = result.map_err(|e| {
            // A via-point the planner refuses as a start or goal is named as the via-point.
            let e = match e {
                PlanError::InvalidGoal(m) if leg + 1 < legs => {
                    PlanError::InvalidGoal(format!("via-point {}: {m}", leg + 1))
                }
                PlanError::InvalidStart(m) if leg > 0 => {
                    PlanError::InvalidStart(format!("via-point {}: {m}", leg))
                }
                e => e,
            };
            fail(leg, e)
        })?;
        if route.samples.len() < 2 {
            return Err(fail(
                leg,
                PlanError::NoRoute("the planner returned an empty route".into()),
            ));
        }
        let mut joint_repaired = false;
        if retry && b_heading_free(&stops[leg]) {
            // The leg leaves the via-point with a heading of its own: plan the previous leg
            // again to arrive with it, so the joint stays smooth. Kept only when it succeeds.
            let mut q = problem.clone();
            q.start = starts[leg - 1];
            q.goal = Endpoint {
                heading: Some(route.samples[0].heading),
                ..stops[leg]
            };
            // Optional (kept only when it succeeds): the same bounded share as above.
            q.budget.max_expansions = q.budget.max_expansions.min(KEPT_HEADING_EXPANSIONS);
            q.budget.max_time_s = KEPT_HEADING_TIME_SHARE * left(t0);
            if let Ok(r) = planner.plan(&q, progress) {
                let end = r.samples.last().copied();
                let z_ok = end.is_some_and(|e| (e.z - route.samples[0].z).abs() < 1e-6);
                if r.samples.len() >= 2 && (z_ok || stops[leg].z.is_some()) {
                    out[leg - 1] = Leg {
                        plan_time_s: out[leg - 1].plan_time_s + r.stats.plan_time_s,
                        expanded: out[leg - 1].expanded + r.stats.expanded,
                        ..out[leg - 1]
                    };
                    routes[leg - 1] = r;
                    joint_repaired = true;
                }
            }
        }
        out.push(Leg {
            first_sample: 0,
            last_sample: 0,
            plan_time_s: route.stats.plan_time_s,
            expanded: route.stats.expanded,
            free_heading_retry: retry && !joint_repaired,
        });
        starts.push(p.start);
        routes.push(route);
    }
    // Join, and place the legs on the joined route.
    let mut it = routes.into_iter();
    let mut route = it.next().expect("at least one leg");
    out[0].last_sample = route.samples.len() - 1;
    for (k, r) in it.enumerate() {
        let first = route.samples.len() - 1;
        let n = r.samples.len();
        route = append(route, r);
        out[k + 1].first_sample = first;
        out[k + 1].last_sample = first + n - 1;
    }
    if legs > 1 {
        // Each leg was smoothed on its own; the joints between legs are smoothed here, on the
        // whole route (crate::plan::vertical), with the start and goal altitudes pinned.
        let t1 = Instant::now();
        let mut whole = problem.clone();
        for a in leg_aircraft.iter().take(legs) {
            if a.airspeed_mps > whole.aircraft.airspeed_mps {
                whole.aircraft = *a;
            }
        }
        route = crate::plan::vertical::smooth_route(&whole, &route, progress).0;
        route.stats.plan_time_s += t1.elapsed().as_secs_f64();
        // The legs' bounds hold for their own joint headings, not for the whole route.
        route.stats.bound = 0.0;
        route.stats.lattice_bound = 0.0;
    }
    Ok(MultiLeg { route, legs: out })
}

/// True when the via-point leaves its heading to the planner.
fn b_heading_free(e: &Endpoint) -> bool {
    e.heading.is_none()
}

/// `acc` followed by `next` (whose first sample is `acc`'s last point).
fn append(mut acc: Route, next: Route) -> Route {
    let s0 = acc.samples.last().map_or(0.0, |s| s.s);
    acc.samples.extend(
        next.samples
            .iter()
            .skip(1)
            .map(|s| RouteSample { s: s.s + s0, ..*s }),
    );
    acc.waypoints.extend(next.waypoints.iter().skip(1));
    let (a, b) = (&mut acc.stats, &next.stats);
    a.expanded += b.expanded;
    a.generated += b.generated;
    a.plan_time_s += b.plan_time_s;
    a.preprocess_time_s += b.preprocess_time_s;
    a.cost += b.cost;
    a.iterations += b.iterations;
    acc
}

/// The samples of `leg` as a route of its own (distances from the leg's start), with the leg's
/// waypoints (the route's waypoints that lie on it) and statistics.
pub fn leg_route(whole: &MultiLeg, leg: usize) -> Option<Route> {
    let l = whole.legs.get(leg)?;
    let s = whole.route.samples.get(l.first_sample..=l.last_sample)?;
    let s0 = s.first()?.s;
    let samples: Vec<RouteSample> = s
        .iter()
        .map(|p| RouteSample { s: p.s - s0, ..*p })
        .collect();
    let (a, b) = (s[0], s[s.len() - 1]);
    let near = |w: &[f64; 3], p: &RouteSample| (w[0] - p.x).hypot(w[1] - p.y) < 1e-6;
    let wps = &whole.route.waypoints;
    let i0 = wps.iter().position(|w| near(w, &a));
    let i1 = wps.iter().rposition(|w| near(w, &b));
    let waypoints = match (i0, i1) {
        (Some(i), Some(j)) if i <= j => wps[i..=j].to_vec(),
        _ => vec![[a.x, a.y, a.z], [b.x, b.y, b.z]],
    };
    Some(Route {
        planner: whole.route.planner.clone(),
        samples,
        waypoints,
        stats: crate::plan::SearchStats {
            expanded: l.expanded,
            plan_time_s: l.plan_time_s,
            ..Default::default()
        },
    })
}

/// The metrics of every leg, in order (each leg evaluated as a route of its own; the joints are
/// judged by the metrics of the whole route).
pub fn leg_metrics(
    whole: &MultiLeg,
    terrain: &Terrain,
    valleys: &ValleyMap,
    aircraft: &Aircraft,
) -> Vec<Metrics> {
    leg_metrics_with(whole, terrain, valleys, aircraft, &[])
}

/// [`leg_metrics`] with an aircraft per leg (`leg_aircraft[k]` for leg `k`, `aircraft` beyond
/// the slice): each leg is checked with its own airspeed.
pub fn leg_metrics_with(
    whole: &MultiLeg,
    terrain: &Terrain,
    valleys: &ValleyMap,
    aircraft: &Aircraft,
    leg_aircraft: &[Aircraft],
) -> Vec<Metrics> {
    (0..whole.legs.len())
        .filter_map(|i| leg_route(whole, i).map(|r| (i, r)))
        .map(|(i, r)| {
            metrics::evaluate(
                &r,
                terrain,
                valleys,
                leg_aircraft.get(i).unwrap_or(aircraft),
            )
        })
        .collect()
}

/// A reduced mission ([`crate::mission::reduce()`]) whose waypoints include every via-point:
/// each leg is reduced on its own (its end points are mission waypoints, as a route's start and
/// goal are) and the legs' waypoints are joined (a joint keeps the arriving leg's altitude).
/// Joints where the vehicle *stops* (`stops[k] > 0` for the joint after leg `k`: a hold, whose
/// loiter replaces the fly-by turn and is checked on its own, [`crate::metrics::hold`]) split
/// the mission into pieces, and the next leg's waypoints closer to the joint than `stops[k]`
/// metres (the loiter radius plus the tolerance: the exit tangent needs its next waypoint
/// outside the circle) are dropped; each piece (the legs between two stops) is verified as a whole
/// against its part of the route ([`crate::mission::reduce::verify_allowing`]: fly-by turns at
/// the aircraft's radius at its joints too). Missions with holds or per-leg airspeeds need a
/// waypoint at each via-point for their loiter and speed items; a plain multi-leg route is
/// reduced as one route instead. The report is the first piece's with the whole mission's
/// counts and the worst deviations and clearance of all pieces.
pub fn reduce_legs(
    whole: &MultiLeg,
    terrain: &Terrain,
    aircraft: &Aircraft,
    params: &crate::mission::ReduceParams,
    stops: &[f64],
) -> Result<crate::mission::Mission, crate::mission::ReduceError> {
    use crate::mission::{ReduceError, reduce, reduce::verify_allowing};
    let n = whole.legs.len();
    let mut wps: Vec<[f64; 3]> = Vec::new();
    let mut report: Option<crate::mission::MissionReport> = None;
    let mut piece_start = 0;
    let mut piece_first_wp = 0;
    for k in 0..n {
        let leg = leg_route(whole, k).ok_or(ReduceError::EmptyRoute)?;
        let m = reduce(&leg, terrain, aircraft, params)?;
        let clear = k
            .checked_sub(1)
            .and_then(|j| stops.get(j).copied())
            .unwrap_or(0.0);
        let Some(&first) = m.waypoints.first() else {
            return Err(ReduceError::EmptyRoute);
        };
        let last = m.waypoints.len() - 1;
        let kept = m.waypoints.iter().enumerate().filter(|&(i, w)| {
            i == 0 || i == last || (w[0] - first[0]).hypot(w[1] - first[1]) >= clear
        });
        let skip = usize::from(!wps.is_empty());
        wps.extend(kept.skip(skip).map(|(_, w)| *w));
        if wps.len() > params.max_waypoints {
            return Err(ReduceError::TooMany {
                needed: wps.len(),
                max: params.max_waypoints,
                tolerance_m: params.tolerance_m,
            });
        }
        let piece_ends = k + 1 == n || stops.get(k).is_some_and(|&r| r > 0.0);
        if !piece_ends {
            continue;
        }
        // Verify the piece (legs piece_start..=k) as one route.
        let piece = MultiLeg {
            route: whole.route.clone(),
            legs: vec![Leg {
                first_sample: whole.legs[piece_start].first_sample,
                last_sample: whole.legs[k].last_sample,
                ..whole.legs[k]
            }],
        };
        let piece_route = leg_route(&piece, 0).ok_or(ReduceError::EmptyRoute)?;
        let v = verify_allowing(
            &piece_route,
            &wps[piece_first_wp..],
            terrain,
            aircraft,
            params.tolerance_m,
            params.climb_allowance_m,
        );
        if let Some(w) = v.violation {
            return Err(ReduceError::Verification(format!(
                "the missions of legs {} to {} joined at their via-points: {w}",
                piece_start + 1,
                k + 1
            )));
        }
        report = Some(match report {
            None => v.report,
            Some(mut r) => {
                r.planned_length_m += v.report.planned_length_m;
                r.flown_length_m += v.report.flown_length_m;
                r.max_horizontal_deviation_m = r
                    .max_horizontal_deviation_m
                    .max(v.report.max_horizontal_deviation_m);
                r.max_vertical_deviation_m = r
                    .max_vertical_deviation_m
                    .max(v.report.max_vertical_deviation_m);
                r.max_above_m = r.max_above_m.max(v.report.max_above_m);
                r.max_below_m = r.max_below_m.max(v.report.max_below_m);
                r.min_clearance_m = r.min_clearance_m.min(v.report.min_clearance_m);
                r.max_climb_deg = r.max_climb_deg.max(v.report.max_climb_deg);
                r.max_dive_deg = r.max_dive_deg.max(v.report.max_dive_deg);
                r.max_altitude_step_m = r.max_altitude_step_m.max(v.report.max_altitude_step_m);
                r
            }
        });
        piece_start = k + 1;
        piece_first_wp = wps.len() - 1;
    }
    let mut report = report.ok_or(ReduceError::EmptyRoute)?;
    report.waypoints = wps.len();
    report.waypoints_per_100km = if report.planned_length_m > 0.0 {
        wps.len() as f64 * 100_000.0 / report.planned_length_m
    } else {
        f64::NAN
    };
    // The fly-by turn at each waypoint (degrees, positive left), from the joined geometry.
    let turns_deg = (0..wps.len())
        .map(|i| {
            if i == 0 || i + 1 == wps.len() {
                return 0.0;
            }
            let (a, b, c) = (wps[i - 1], wps[i], wps[i + 1]);
            let h0 = (b[1] - a[1]).atan2(b[0] - a[0]);
            let h1 = (c[1] - b[1]).atan2(c[0] - b[0]);
            let d = (h1 - h0 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            d.to_degrees()
        })
        .collect();
    Ok(crate::mission::Mission {
        waypoints: wps,
        turns_deg,
        report,
    })
}

/// The checker's stretches of a multi-leg route flown with `leg_aircraft` (one per leg, the
/// problem's aircraft beyond the slice): [`metrics::check_flyability_stretches`].
pub fn stretches(
    whole: &MultiLeg,
    aircraft: &Aircraft,
    leg_aircraft: &[Aircraft],
) -> Vec<metrics::Stretch> {
    whole
        .legs
        .iter()
        .enumerate()
        .map(|(i, l)| metrics::Stretch::of(l.last_sample, leg_aircraft.get(i).unwrap_or(aircraft)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::registry;
    use crate::progress::NoProgress;

    fn bowl() -> (Terrain, ValleyMap) {
        let t = Terrain::from_fn(80, 80, 50.0, "bowl", |x, y| {
            let (dx, dy) = (x - 2000.0, y - 2000.0);
            100.0 + 1e-5 * (dx * dx + dy * dy)
        })
        .unwrap();
        let v = ValleyMap::from_mask(
            &t,
            crate::grid::Grid::from_fn(80, 80, |_, r| r == 40),
            crate::grid::Grid::new(80, 80, 1.0),
            "test",
        );
        (t, v)
    }

    #[test]
    fn legs_visit_the_via_points_in_order_with_continuous_heading() {
        let (t, v) = bowl();
        let planner = registry::by_name("hybrid-astar", None).unwrap();
        let p = Problem::new(&t, &v, (500.0, 500.0), (3500.0, 500.0));
        let via = [Endpoint::at(2000.0, 3000.0), Endpoint::at(3000.0, 2000.0)];
        let m = plan_through(planner.as_ref(), &p, &via, &mut NoProgress).unwrap();
        assert_eq!(m.legs.len(), 3);
        let s = &m.route.samples;
        // Each leg ends exactly at its via-point, in order, and the next starts there.
        for (k, w) in via.iter().enumerate() {
            let end = s[m.legs[k].last_sample];
            assert!(
                (end.x - w.x).hypot(end.y - w.y) < 1.0,
                "leg {k} ends at {end:?}"
            );
            assert_eq!(m.legs[k].last_sample, m.legs[k + 1].first_sample);
        }
        let last = s.last().unwrap();
        assert!((last.x - 3500.0).hypot(last.y - 500.0) < 1.0);
        // Distances grow along the whole route.
        assert!(s.windows(2).all(|w| w[1].s >= w[0].s - 1e-9));
        let mm = metrics::evaluate(&m.route, &t, &v, &p.aircraft);
        assert!(mm.flyability.flyable, "{:?}", mm.flyability.worst_violation);
        let per_leg = leg_metrics(&m, &t, &v, &p.aircraft);
        assert_eq!(per_leg.len(), 3);
        let sum: f64 = per_leg.iter().map(|l| l.length_m).sum();
        assert!((sum - mm.length_m).abs() < 1e-6 * mm.length_m.max(1.0));
        assert!(per_leg.iter().all(|l| l.flyability.flyable));
        // No retry was needed: each leg started with the previous leg's final heading.
        for k in 1..3 {
            assert!(!m.legs[k].free_heading_retry);
            let a = s[m.legs[k].first_sample].heading;
            let b = s[m.legs[k].first_sample + 1].heading;
            let d = (a - b + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            assert!(d.abs() < 0.2, "heading jumps by {d} rad at joint {k}");
        }
    }

    #[test]
    fn no_via_is_one_plan_and_a_bad_via_names_its_leg() {
        let (t, v) = bowl();
        let planner = registry::by_name("dijkstra", None).unwrap();
        let p = Problem::new(&t, &v, (500.0, 500.0), (3500.0, 500.0));
        let m = plan_through(planner.as_ref(), &p, &[], &mut NoProgress).unwrap();
        let direct = planner.plan(&p, &mut NoProgress).unwrap();
        assert_eq!(m.route.samples, direct.samples);
        assert_eq!(m.legs.len(), 1);
        let e = plan_through(
            planner.as_ref(),
            &p,
            &[Endpoint::at(1e6, 10.0)],
            &mut NoProgress,
        )
        .unwrap_err();
        assert_eq!(e.leg, 1);
        assert!(!e.is_outcome());
        assert!(e.to_string().contains("via-point 1"), "{e}");
    }
}
