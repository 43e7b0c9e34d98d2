//! From a planned route to the mission a vehicle flies: the one pipeline `thalweg plan`, the
//! server (`POST /api/plan`) and the library share after the search.
//!
//! [`deliver`] takes the planned route (all legs joined, [`crate::mission::legs::plan_through`])
//! and does, in order:
//!
//! 1. the flyable verdict of the independent checker, each leg at its own airspeed when the
//!    mission gives per-leg airspeeds ([`crate::metrics::check_flyability_stretches`]);
//! 2. each leg's metrics, for multi-leg missions;
//! 3. the waypoint reduction with its fly-by guarantee ([`crate::mission::reduce()`]; leg by leg,
//!    with a waypoint at every via-point, when holds or speed changes need one,
//!    [`crate::mission::legs::reduce_legs`]);
//! 4. holds and airspeed changes placed on the mission's waypoints, every hold checked on the
//!    source DEM ([`crate::metrics::hold`]), and the times of every sample (per-leg airspeeds
//!    plus the holds' time, [`crate::mission::timing::timeline`]).
//!
//! A failed reduction is not an error of the delivery: the planner's waypoints are kept and
//! [`Delivery::reduction`] says why (callers that must write an autopilot mission refuse on
//! [`ReduceError::BadParameter`] and [`ReduceError::TooMany`]).

use std::time::Instant;

use crate::export::GeoRoute;
use crate::export::georoute::{HoldItem, LegSummary, WaypointAction};
use crate::export::waypoints::AltitudeFrame;
use crate::metrics::hold::{self, Hold, HoldCheck};
use crate::metrics::{self, Metrics};
use crate::mission::file::Stop;
use crate::mission::legs::{Leg, MultiLeg};
use crate::mission::timing::{self, TimedLeg, Timeline};
use crate::mission::{MissionReport, ReduceError, ReduceParams};
use crate::plan::{Aircraft, Route};
use crate::progress::Progress;
use crate::terrain::Terrain;
use crate::valley::ValleyMap;

/// Why a route could not be delivered (its conversion to WGS 84 failed, or a via-point is not
/// a waypoint of the mission, which the reducers never allow).
#[derive(Debug, Clone, PartialEq)]
pub struct DeliverError(pub String);

impl std::fmt::Display for DeliverError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for DeliverError {}

/// A hold of a mission, placed: which stop, its name, time and radius.
#[derive(Debug, Clone, PartialEq)]
pub struct HoldSpec {
    /// The stop (1 = the first via-point, …, the number of legs = the goal).
    pub stop: usize,
    /// The stop in words ("waypoint 2", "the goal").
    pub name: String,
    /// Time on the circle (s).
    pub time_s: f64,
    /// Loiter radius (m).
    pub radius_m: f64,
    /// Airspeed of the loiter (m/s): the arriving leg's.
    pub airspeed_mps: f64,
}

/// A mission's per-leg airspeeds and holds (both empty for a plain mission).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Actions {
    /// The aircraft of each leg (empty when no stop gives an airspeed).
    pub leg_aircraft: Vec<Aircraft>,
    /// The holds, in stop order.
    pub holds: Vec<HoldSpec>,
}

impl Actions {
    /// True when the mission has neither airspeeds nor holds.
    pub fn is_empty(&self) -> bool {
        self.leg_aircraft.is_empty() && self.holds.is_empty()
    }

    /// The aircraft of leg `k`.
    pub fn aircraft_of(&self, k: usize, aircraft: &Aircraft) -> Aircraft {
        self.leg_aircraft.get(k).copied().unwrap_or(*aircraft)
    }

    /// The aircraft of the leg with the largest turning radius (the fly-by turns of a mission
    /// reduced leg by leg are flown at it).
    pub fn widest(&self, legs: usize, aircraft: &Aircraft) -> Aircraft {
        (0..legs).map(|k| self.aircraft_of(k, aircraft)).fold(
            self.aircraft_of(0, aircraft),
            |a, b| {
                if b.turn_radius_m() > a.turn_radius_m() {
                    b
                } else {
                    a
                }
            },
        )
    }
}

/// The name of stop `k` of `n` stops (start, waypoints, goal) in words.
fn stop_name(k: usize, n: usize) -> String {
    match k {
        0 => "the start".into(),
        k if k + 1 == n => "the goal".into(),
        k => format!("waypoint {k}"),
    }
}

/// The per-leg aircraft and holds of a mission whose stops are `stops` (start, waypoints in
/// order, goal; at least two) for `aircraft`: each leg's aircraft is `aircraft` at the airspeed
/// its first stop gives, validated (a radius given in the aircraft must still be physical at
/// that airspeed); a hold's radius defaults to the arriving leg's turning radius and may not be
/// tighter. The stops' own fields are checked by [`crate::mission::file::check_stop`] first.
/// Errors name the stop ("waypoint 2: …").
pub fn actions(stops: &[Stop], aircraft: &Aircraft) -> Result<Actions, DeliverError> {
    use crate::mission::file::{StopRole, check_stop};
    let n = stops.len();
    if n < 2 {
        return Err(DeliverError(format!(
            "a mission needs a start and a goal, got {n} stops"
        )));
    }
    for (k, s) in stops.iter().enumerate() {
        let role = match k {
            0 => StopRole::Start,
            k if k + 1 == n => StopRole::Goal,
            _ => StopRole::Waypoint,
        };
        check_stop(s, role, &stop_name(k, n)).map_err(|e| DeliverError(e.to_string()))?;
    }
    let legs = n - 1;
    let mut out = Actions::default();
    if stops.iter().any(|s| s.airspeed_mps.is_some()) {
        for (k, s) in stops[..legs].iter().enumerate() {
            let a = Aircraft {
                airspeed_mps: s.airspeed_mps.unwrap_or(aircraft.airspeed_mps),
                ..*aircraft
            };
            if let Err(e) = a.validate() {
                return Err(DeliverError(format!(
                    "{}: airspeed_mps {}: {e}",
                    stop_name(k, n),
                    a.airspeed_mps
                )));
            }
            out.leg_aircraft.push(a);
        }
    }
    for (k, s) in stops.iter().enumerate().skip(1) {
        let Some(time_s) = s.hold_s else { continue };
        let arriving = out.aircraft_of(k - 1, aircraft);
        let r_min = arriving.turn_radius_m();
        let radius_m = s.hold_radius_m.unwrap_or(r_min);
        if radius_m < r_min {
            return Err(DeliverError(format!(
                "{}: hold_radius_m {radius_m} is tighter than the aircraft's minimum turning \
                 radius {r_min:.1} m at {:.1} m/s",
                stop_name(k, n),
                arriving.airspeed_mps
            )));
        }
        out.holds.push(HoldSpec {
            stop: k,
            name: stop_name(k, n),
            time_s,
            radius_m,
            airspeed_mps: arriving.airspeed_mps,
        });
    }
    Ok(out)
}

/// What [`apply_actions`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct Applied {
    /// The checks of the holds, in order.
    pub holds: Vec<HoldCheck>,
    /// The mission's times.
    pub timeline: Timeline,
}

/// Places the mission's airspeed changes and holds on the written waypoints of `geo` (their
/// workspace positions `wps`: the reduced mission's, or the planner's), checks every hold
/// ([`hold::check`], `tolerance_m` the waypoint tolerance) and times the mission; the samples
/// of `geo` get the new times. Errors when a via-point is not a waypoint (cannot happen with
/// [`crate::mission::legs::reduce_legs`] or the planner's waypoints).
#[allow(clippy::too_many_arguments)]
pub fn apply_actions(
    acts: &Actions,
    route: &Route,
    legs: &[Leg],
    wps: &[[f64; 3]],
    geo: &mut GeoRoute,
    terrain: &Terrain,
    aircraft: &Aircraft,
    tolerance_m: f64,
) -> Result<Applied, DeliverError> {
    // The waypoint of each stop: the first after the previous stop's within 1 m of the sample
    // that ends the stop's arriving leg.
    let mut at = vec![0usize; legs.len() + 1];
    let mut from = 0;
    for (k, l) in legs.iter().enumerate() {
        let p = route
            .samples
            .get(l.last_sample)
            .ok_or_else(|| DeliverError(format!("leg {} ends outside the route", k + 1)))?;
        let i = (from..wps.len())
            .find(|&i| (wps[i][0] - p.x).hypot(wps[i][1] - p.y) < 1.0)
            .ok_or_else(|| {
                DeliverError(format!(
                    "the end of leg {} is not a mission waypoint",
                    k + 1
                ))
            })?;
        at[k + 1] = i;
        from = i;
    }
    let mut actions: Vec<WaypointAction> = Vec::new();
    fn action(actions: &mut Vec<WaypointAction>, w: usize) -> usize {
        match actions.iter().position(|a| a.waypoint == w) {
            Some(p) => p,
            None => {
                actions.push(WaypointAction {
                    waypoint: w,
                    airspeed_mps: None,
                    hold: None,
                });
                actions.len() - 1
            }
        }
    }
    let mut prev = aircraft.airspeed_mps;
    for (k, &w) in at.iter().enumerate().take(legs.len()) {
        let v = acts.aircraft_of(k, aircraft).airspeed_mps;
        if v != prev {
            let p = action(&mut actions, w);
            actions[p].airspeed_mps = Some(v);
        }
        prev = v;
    }
    let mut checks = Vec::with_capacity(acts.holds.len());
    let mut added = vec![0.0; legs.len()];
    for h in &acts.holds {
        let w = at[h.stop.min(legs.len())];
        let hold = Hold {
            name: h.name.clone(),
            center: wps[w],
            radius_m: h.radius_m,
            time_s: h.time_s,
            airspeed_mps: h.airspeed_mps,
            next: if h.stop >= legs.len() {
                None
            } else {
                wps.get(w + 1).copied()
            },
        };
        checks.push(hold::check(&hold, terrain, aircraft, tolerance_m));
        if let Some(a) = h.stop.checked_sub(1).and_then(|k| added.get_mut(k)) {
            *a += hold.added_time_s();
        }
        let p = action(&mut actions, w);
        actions[p].hold = Some(HoldItem {
            time_s: h.time_s,
            radius_m: h.radius_m,
        });
    }
    actions.sort_by_key(|a| a.waypoint);
    let timed: Vec<TimedLeg> = legs
        .iter()
        .enumerate()
        .map(|(k, l)| TimedLeg {
            last_sample: l.last_sample,
            airspeed_mps: acts.aircraft_of(k, aircraft).airspeed_mps,
            hold_s: added[k],
        })
        .collect();
    let timeline = timing::timeline(route, &timed, aircraft.airspeed_mps);
    for (s, t) in geo.samples.iter_mut().zip(&timeline.sample_s) {
        s.time_s = *t;
    }
    geo.actions = actions;
    Ok(Applied {
        holds: checks,
        timeline,
    })
}

/// How a route is turned into a mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeliverParams {
    /// The waypoint reduction (tolerance, cap, climb allowance).
    pub reduce: ReduceParams,
    /// Departure time (Unix seconds, UTC); `None` = 00:00 UTC of today.
    pub departure_unix_s: Option<f64>,
    /// Altitude reference of the waypoints in autopilot formats.
    pub altitude_frame: AltitudeFrame,
    /// Reduce the waypoints (default `true`); `false` keeps the planner's (a live preview, say)
    /// and [`Delivery::reduction`] is `None`.
    pub reduce_waypoints: bool,
}

impl DeliverParams {
    /// The defaults for `aircraft`: [`ReduceParams::for_aircraft`], departure today, AMSL.
    pub fn for_aircraft(aircraft: &Aircraft) -> Self {
        Self {
            reduce: ReduceParams::for_aircraft(aircraft),
            departure_unix_s: None,
            altitude_frame: AltitudeFrame::Amsl,
            reduce_waypoints: true,
        }
    }
}

/// A delivered route: what the writers take, and what the delivery found.
#[derive(Debug, Clone)]
pub struct Delivery {
    /// The route in WGS 84 with its metrics (the flyable verdict included), the mission's
    /// waypoints (reduced when [`Delivery::reduction`] is `Ok`, the planner's otherwise), the
    /// actions at them, the times of every sample and the legs' summaries.
    pub geo: GeoRoute,
    /// Each leg's metrics (empty for a one-leg route without actions).
    pub per_leg: Vec<Metrics>,
    /// The reduction's report, or why it failed (the planner's waypoints are then kept);
    /// `None` when [`DeliverParams::reduce_waypoints`] is off.
    pub reduction: Option<Result<MissionReport, ReduceError>>,
    /// Time the reduction took (s).
    pub reduce_s: f64,
    /// The checks of the holds, in order.
    pub holds: Vec<HoldCheck>,
}

/// Turns `route` (its legs `legs`; empty or one leg for a plain pair) into
/// the delivered mission for `aircraft` with `acts`' airspeeds and holds (module docs).
/// `progress` is told the phases: "checking the route", "mission reduction", "holds and
/// times".
#[allow(clippy::too_many_arguments)]
pub fn deliver(
    route: &Route,
    legs: &[Leg],
    terrain: &Terrain,
    valleys: &ValleyMap,
    aircraft: &Aircraft,
    acts: &Actions,
    params: &DeliverParams,
    progress: &mut dyn Progress,
) -> Result<Delivery, DeliverError> {
    if route.samples.is_empty() {
        return Err(DeliverError("the route has no samples".into()));
    }
    // A plain pair: one leg over the whole route.
    let one;
    let legs = if legs.is_empty() {
        one = [Leg {
            first_sample: 0,
            last_sample: route.samples.len() - 1,
            plan_time_s: route.stats.plan_time_s,
            expanded: route.stats.expanded,
            free_heading_retry: false,
        }];
        &one[..]
    } else {
        legs
    };
    progress.start("checking the route", 0);
    let mut m = metrics::evaluate(route, terrain, valleys, aircraft);
    let whole = MultiLeg {
        route: route.clone(),
        legs: legs.to_vec(),
    };
    if !acts.leg_aircraft.is_empty() {
        // Each leg with its own airspeed (turn radius, load factor): the flyable verdict.
        let stretches = crate::mission::legs::stretches(&whole, aircraft, &acts.leg_aircraft);
        m.flyability = metrics::check_flyability_stretches(route, terrain, aircraft, &stretches);
    }
    let mut per_leg = Vec::new();
    if legs.len() > 1 || !acts.is_empty() {
        per_leg = crate::mission::legs::leg_metrics_with(
            &whole,
            terrain,
            valleys,
            aircraft,
            &acts.leg_aircraft,
        );
    }
    let mut geo =
        GeoRoute::new(route, terrain, valleys, &m).map_err(|e| DeliverError(e.to_string()))?;
    geo.cruise_speed_mps = aircraft.airspeed_mps;
    if let Some(d) = params.departure_unix_s {
        geo.departure_unix_s = d;
    }
    geo.altitude_frame = params.altitude_frame;
    let rp = &params.reduce;
    progress.start("mission reduction", 0);
    let t0 = Instant::now();
    let reduced = if !params.reduce_waypoints {
        None
    } else if acts.is_empty() {
        Some(crate::mission::reduce(route, terrain, aircraft, rp))
    } else {
        // Holds and speed changes need a waypoint at every via-point: leg by leg, with the
        // largest turning radius of the legs' airspeeds. A hold stops the vehicle: the fly-by
        // guarantee is checked between holds.
        let widest = acts.widest(legs.len(), aircraft);
        let stops: Vec<f64> = (1..legs.len())
            .map(|k| {
                acts.holds
                    .iter()
                    .find(|h| h.stop == k)
                    .map_or(0.0, |h| h.radius_m + rp.tolerance_m)
            })
            .collect();
        Some(crate::mission::legs::reduce_legs(
            &whole, terrain, &widest, rp, &stops,
        ))
    };
    let reduce_s = t0.elapsed().as_secs_f64();
    let mut written: Vec<[f64; 3]> = if route.waypoints.is_empty() {
        let (a, b) = (route.samples[0], route.samples[route.samples.len() - 1]);
        vec![[a.x, a.y, a.z], [b.x, b.y, b.z]]
    } else {
        route.waypoints.clone()
    };
    let reduction = match reduced {
        Some(Ok(mission)) => {
            crate::mission::apply_to_geo(&mut geo, &mission, terrain)
                .map_err(|e| DeliverError(e.to_string()))?;
            let report = mission.report;
            written = mission.waypoints;
            Some(Ok(report))
        }
        Some(Err(e)) => {
            geo.mission_error = Some(e.to_string());
            Some(Err(e))
        }
        None => {
            geo.mission_error = Some(
                "the waypoints were not reduced (reduce_waypoints off, e.g. a live preview): \
                 plan again with the reduction"
                    .into(),
            );
            None
        }
    };
    let mut holds = Vec::new();
    if !acts.is_empty() {
        progress.start("holds and times", 0);
        let applied = apply_actions(
            acts,
            route,
            legs,
            &written,
            &mut geo,
            terrain,
            aircraft,
            rp.tolerance_m,
        )?;
        if applied.holds.iter().any(|c| c.violation.is_some()) {
            m.flyability.flyable = false;
            m.flyability
                .worst_violation
                .get_or_insert("a hold cannot be flown at its waypoint");
        }
        m.flight_time_s = applied.timeline.total_s;
        for (l, t) in per_leg.iter_mut().zip(&applied.timeline.leg_s) {
            l.flight_time_s = *t;
        }
        geo.metrics = m;
        holds = applied.holds;
    }
    geo.legs = per_leg
        .iter()
        .zip(legs)
        .enumerate()
        .map(|(k, (lm, l))| LegSummary {
            leg: k + 1,
            last_sample: l.last_sample,
            airspeed_mps: acts.aircraft_of(k, aircraft).airspeed_mps,
            hold_s: acts
                .holds
                .iter()
                .find(|h| h.stop == k + 1)
                .map(|h| h.time_s),
            length_m: lm.length_m,
            flight_time_s: lm.flight_time_s,
            flyable: lm.flyability.flyable,
            worst_violation: lm.flyability.worst_violation,
            min_clearance_m: lm.flyability.min_clearance_m,
            valley_deviation_m: lm.valley_deviation_m,
        })
        .collect();
    progress.finish();
    Ok(Delivery {
        geo,
        per_leg,
        reduction,
        reduce_s,
        holds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stop(lat: f64, lon: f64) -> Stop {
        Stop {
            lat,
            lon,
            alt_m: None,
            heading_deg: None,
            airspeed_mps: None,
            hold_s: None,
            hold_radius_m: None,
        }
    }

    #[test]
    fn actions_take_airspeeds_and_holds_and_name_bad_stops() {
        let a = Aircraft::default();
        let plain = actions(&[stop(0.0, 0.0), stop(0.0, 0.1)], &a).unwrap();
        assert!(plain.is_empty());
        let mut s = vec![stop(0.0, 0.0), stop(0.0, 0.1), stop(0.0, 0.2)];
        s[1].airspeed_mps = Some(a.airspeed_mps * 1.5);
        s[1].hold_s = Some(60.0);
        s[2].hold_s = Some(30.0);
        s[2].hold_radius_m = Some(2.0 * a.turn_radius_m() * 2.25);
        let acts = actions(&s, &a).unwrap();
        assert_eq!(acts.leg_aircraft.len(), 2);
        assert_eq!(acts.aircraft_of(0, &a).airspeed_mps, a.airspeed_mps);
        assert_eq!(acts.aircraft_of(1, &a).airspeed_mps, a.airspeed_mps * 1.5);
        assert!(acts.widest(2, &a).turn_radius_m() > a.turn_radius_m());
        assert_eq!(acts.holds.len(), 2);
        assert_eq!(acts.holds[0].name, "waypoint 1");
        assert_eq!(acts.holds[0].radius_m, a.turn_radius_m());
        assert_eq!(acts.holds[1].name, "the goal");
        assert_eq!(acts.holds[1].airspeed_mps, a.airspeed_mps * 1.5);
        // A hold tighter than the arriving leg's radius, a hold at the start, a stray radius.
        let mut tight = s.clone();
        tight[2].hold_radius_m = Some(a.turn_radius_m());
        let e = actions(&tight, &a).unwrap_err().to_string();
        assert!(e.contains("the goal") && e.contains("tighter"), "{e}");
        let mut at_start = s.clone();
        at_start[0].hold_s = Some(10.0);
        assert!(actions(&at_start, &a).is_err());
        let mut too_fast = s.clone();
        too_fast[1].airspeed_mps = Some(1e6);
        let e = actions(&too_fast, &a).unwrap_err().to_string();
        assert!(e.contains("waypoint 1"), "{e}");
        assert!(actions(&s[..1], &a).is_err());
    }
}
