//! Route optimiser: a local post-search optimisation of a route under the default objective and
//! the same hard constraints the planners keep (turning radius ≥ R, climb and dive limits,
//! clearance ≥ H_safe along every chord, the optional AGL ceiling, inside the map and off no-fly
//! cells), re-checked by the independent flyability checker ([`crate::metrics`]).
//!
//! # Passes
//! 1. **Repair** (only for a route the checker rejects, e.g. the 2D baselines' corners): a
//!    greedy chain of Dubins paths at the turning radius through the route's own samples, each
//!    link to the farthest sample it can reach flyably (headings along the route's chords).
//! 2. **Shortcut**: for sample `i` (a pose with its heading) and samples `j` further on (spans
//!    halving from [`OptimizeParams::max_span_m`]), the shortest Dubins words from pose `i` to
//!    pose `j` replace the samples between them when flyable with the lowest altitude profile
//!    pinned at both ends, and **only when the objective strictly falls**.
//! 3. **Re-profile**: the lowest altitude profile over the whole horizontal path
//!    ([`super::profile::pinned_profile`]), accepted only when the objective strictly falls.
//!
//! New pieces are sampled at the clearance check spacing (a quarter cell). The floor of every
//! sample is terrain + H_safe + the terrain's largest rise above its two chords
//! ([`super::collision::chord_excess`]), so every straight 3D chord keeps the margin; climb and
//! dive limits hold per chord; Dubins arcs have exactly the turning radius and start tangent to
//! the route, so every sample triple has a circumradius ≥ R.
//!
//! # Guarantee
//! The result is the input itself unless it is flyable (for a flyable input) and its objective
//! ([`super::hybrid_astar::route_cost`], recomputed from the samples) is strictly lower; for an
//! input the checker rejects, the result is the repaired route when the checker accepts it, else
//! the input. So the optimiser never makes a flyable route worse and never breaks a constraint
//! (property test in `tests/it/optimize.rs`).
//!
//! The paper objective is not optimised (the route is returned unchanged).

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::collision::{Clearance, check_spacing, chord_excess};
use super::hybrid_astar::dubins::{self, Pose};
use super::hybrid_astar::route_cost;
use super::profile::pinned_profile;
use super::{ObjectiveKind, PlanError, Planner, Problem, Route, RouteSample};
use crate::metrics::check_flyability_with;
use crate::progress::Progress;

/// How much of the safety margin a chord leaving or reaching the problem's start or goal may
/// take where the terrain rises above the chord (m): the endpoints themselves sit exactly on
/// terrain + margin, so the rise cannot be added to their floor. Well inside the checker's
/// [`crate::metrics::CLEARANCE_TOLERANCE_M`]; the reported clearance is the true one.
pub const ENDPOINT_RISE_M: f64 = 0.1;

/// Height above the anticipated lowest profile at which the repair pins its links' ends (m):
/// room for the Dubins links, which leave the input's horizontal path slightly.
pub const REPAIR_HEADROOM_M: f64 = 2.0;

/// Parameters of the optimiser.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OptimizeParams {
    /// Run the optimiser (where a planner makes it optional, as Hybrid A* does).
    pub enabled: bool,
    /// Shortcut passes over the route.
    pub passes: usize,
    /// Longest shortcut tried (horizontal metres along the route).
    pub max_span_m: f64,
    /// Most Dubins connections tried in all (bounds the work on long routes).
    pub max_connections: usize,
    /// Samples skipped after a failed shortcut start (6: on the scenario pairs half the
    /// connections of 3 for the same gain, see docs/OPTIMALITY.md).
    pub stride: usize,
}

impl Default for OptimizeParams {
    fn default() -> Self {
        Self {
            enabled: true,
            passes: 2,
            max_span_m: 2000.0,
            max_connections: 3000,
            stride: 6,
        }
    }
}

impl OptimizeParams {
    /// Checks the parameter ranges.
    pub fn validate(&self) -> Result<(), PlanError> {
        if !(self.max_span_m.is_finite() && self.max_span_m > 0.0) {
            return Err(PlanError::InvalidParameter(format!(
                "optimize.max_span_m must be > 0, got {}",
                self.max_span_m
            )));
        }
        if self.stride == 0 {
            return Err(PlanError::InvalidParameter(
                "optimize.stride must be >= 1".into(),
            ));
        }
        Ok(())
    }
}

/// What the optimiser did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct OptimizeReport {
    /// Objective of the input route.
    pub cost_before: f64,
    /// Objective of the returned route.
    pub cost_after: f64,
    /// Shortcuts accepted.
    pub shortcuts: usize,
    /// Dubins connections tried.
    pub connections: usize,
    /// True when the whole-route re-profile was accepted.
    pub reprofiled: bool,
    /// True when an unflyable input was repaired into a flyable route.
    pub repaired: bool,
    /// True when the optimised route was dropped by [`optimize_and_smooth`] because its
    /// altitude profile could not be smoothed within the load-factor limits while the
    /// input's could, or while the input itself is flyable as it is, load factor included
    /// (then returned unchanged); `cost_after` is then the input's.
    pub undone_for_load_factor: bool,
    /// Wall time (s).
    pub time_s: f64,
}

#[derive(Debug, Clone, Copy)]
struct Pt {
    x: f64,
    y: f64,
    heading: f64,
    z: f64,
}

struct Ctx<'a> {
    problem: &'a Problem<'a>,
    clearance: Clearance,
    radius: f64,
    tan_climb: f64,
    tan_dive: f64,
    spacing: f64,
    z_ref: f64,
}

impl<'a> Ctx<'a> {
    /// The context of `problem`, at the aircraft's limits.
    fn of(problem: &'a Problem<'a>) -> Self {
        let a = &problem.aircraft;
        Ctx {
            problem,
            clearance: Clearance::of(a),
            radius: a.turn_radius_m(),
            tan_climb: a.max_climb_rad().tan(),
            tan_dive: a.max_dive_rad().tan(),
            spacing: check_spacing(problem.terrain),
            z_ref: problem.terrain.reference_range().0 + a.safety_margin_m,
        }
    }

    /// Cost of the element arriving at `b` from `a`, the threat exposure term included;
    /// infinite where `b` is seen and detection must be avoided (the piece is never accepted).
    fn element(&self, a: &Pt, b: &Pt) -> f64 {
        let ds = (b.x - a.x).hypot(b.y - a.y);
        let dv = self.problem.valleys.distance_at(b.x, b.y);
        let exposure = match self.problem.exposure {
            Some(e) => match e.element(b.x, b.y, b.z, ds) {
                Some(c) => c,
                None => return f64::INFINITY,
            },
            None => 0.0,
        };
        self.problem
            .weights
            .element(ds, b.z - a.z, dv, b.z, self.z_ref)
            + exposure
    }

    fn cost(&self, pts: &[Pt]) -> f64 {
        pts.windows(2).map(|w| self.element(&w[0], &w[1])).sum()
    }

    /// Floors (terrain + margin + chord rise) of horizontal points, `None` when a point or
    /// chord is off the map or over no-fly cells.
    fn floors(&self, xy: &[(f64, f64)]) -> Option<Vec<f64>> {
        let t = self.problem.terrain;
        let n = xy.len();
        let mut excess = vec![0.0f64; n + 1];
        for k in 1..n {
            excess[k] = chord_excess(t, xy[k - 1], xy[k])?.max(0.0);
        }
        let mut f = Vec::with_capacity(n);
        for (k, &(x, y)) in xy.iter().enumerate() {
            if !t.contains(x, y) {
                return None;
            }
            let g = t.elevation_at(x, y)?;
            f.push(g + self.clearance.margin_m + excess[k].max(excess[k + 1]));
        }
        // The problem's start and goal sit on terrain + margin by definition (when their
        // altitude is not given), so the chord rise next to them cannot be added to their floor:
        // there it may take up to ENDPOINT_RISE_M of the margin on the first or last chord.
        for k in [0, n - 1] {
            if self.is_endpoint(xy[k]) {
                let g = f[k] - excess[k].max(excess[k + 1]);
                let rise = excess[k].max(excess[k + 1]);
                f[k] = g + (rise - ENDPOINT_RISE_M).max(0.0);
            }
        }
        Some(f)
    }

    /// True at the problem's start or goal position.
    fn is_endpoint(&self, p: (f64, f64)) -> bool {
        let (s, g) = (&self.problem.start, &self.problem.goal);
        (p.0 - s.x).hypot(p.1 - s.y) < 1e-6 || (p.0 - g.x).hypot(p.1 - g.y) < 1e-6
    }

    /// The lowest flyable altitudes over horizontal points with the ends pinned at `z0`, `z1`.
    fn profile(&self, xy: &[(f64, f64)], z0: f64, z1: f64) -> Option<Vec<f64>> {
        let floor = self.floors(xy)?;
        let s = arc_lengths(xy);
        let n = xy.len();
        if z0 + 1e-6 < floor[0] || z1 + 1e-6 < floor[n - 1] {
            return None;
        }
        let p = pinned_profile(&s, &floor, z0, z1, self.tan_climb, self.tan_dive);
        if !(p.start_ok && p.goal_ok) {
            return None;
        }
        // Ceiling, zone band and point checks (the profile is the lowest, so a ceiling break
        // is forced); the band also along each chord (its altitude range, at its far end).
        for (k, (&(x, y), &z)) in xy.iter().zip(&p.z).enumerate() {
            let t = self.problem.terrain;
            self.clearance.check_point(t, x, y, z).ok()?;
            let z_prev = p.z[k.saturating_sub(1)];
            self.clearance.check_band(t, x, y, z_prev, z).ok()?;
        }
        Some(p.z)
    }

    /// A lower bound of the cost of flying the horizontal points (altitudes at least terrain +
    /// margin, see [`crate::plan::CostWeights::cost_2d`]), stopping early once it reaches
    /// `limit`; `None` off valid terrain.
    fn lower_cost(&self, xy: &[(f64, f64)], limit: f64) -> Option<f64> {
        let t = self.problem.terrain;
        let w = &self.problem.weights;
        let mut lb = 0.0;
        for k in 1..xy.len() {
            let (x, y) = xy[k];
            let g = t.elevation_at(x, y)?;
            let ds = (x - xy[k - 1].0).hypot(y - xy[k - 1].1);
            let dv = self.problem.valleys.distance_at(x, y);
            lb += w.cost_2d(dv, g, self.clearance.margin_m, self.z_ref) * ds;
            if lb >= limit {
                return Some(lb);
            }
        }
        Some(lb)
    }

    /// The cheapest flyable Dubins connection from `a` to `b` (points after `a`, `b` last)
    /// costing less than `limit` (INFINITY = any).
    fn connect(&self, a: &Pt, b: &Pt, limit: f64) -> Option<(Vec<Pt>, f64)> {
        let pa = Pose {
            x: a.x,
            y: a.y,
            heading: a.heading,
        };
        let pb = Pose {
            x: b.x,
            y: b.y,
            heading: b.heading,
        };
        let mut best: Option<(Vec<Pt>, f64)> = None;
        let mut limit = limit;
        for path in dubins::words(pa, pb, self.radius).into_iter().take(2) {
            let len = path.length();
            if !len.is_finite() || len > 1e7 || self.problem.weights.w_length * len >= limit {
                continue;
            }
            let k = ((len / self.spacing).ceil() as usize).max(1);
            let mut poses = Vec::with_capacity(k + 1);
            poses.push(pa);
            for i in 1..k {
                poses.push(path.sample(len * i as f64 / k as f64));
            }
            poses.push(pb);
            let xy: Vec<(f64, f64)> = poses.iter().map(|p| (p.x, p.y)).collect();
            if self.lower_cost(&xy, limit).is_none_or(|lb| lb >= limit) {
                continue;
            }
            let Some(z) = self.profile(&xy, a.z, b.z) else {
                continue;
            };
            let pts: Vec<Pt> = poses
                .iter()
                .zip(&z)
                .map(|(p, &z)| Pt {
                    x: p.x,
                    y: p.y,
                    heading: dubins::wrap_tau(p.heading),
                    z,
                })
                .collect();
            let c = self.cost(&pts);
            if c < limit {
                limit = c;
                best = Some((pts[1..].to_vec(), c));
            }
        }
        best
    }

    fn to_route(&self, template: &Route, pts: &[Pt]) -> Route {
        let t = self.problem.terrain;
        let mut samples = Vec::with_capacity(pts.len());
        let mut s = 0.0;
        for (k, p) in pts.iter().enumerate() {
            let pitch = if k > 0 {
                let q = &pts[k - 1];
                let ds = (p.x - q.x).hypot(p.y - q.y);
                s += ds;
                (p.z - q.z).atan2(ds.max(1e-9))
            } else {
                0.0
            };
            let g = t.elevation_at(p.x, p.y).unwrap_or(f64::NAN);
            samples.push(RouteSample {
                x: p.x,
                y: p.y,
                z: p.z,
                heading: p.heading,
                pitch,
                terrain: g,
                agl: p.z - g,
                s,
            });
        }
        // Waypoints: every leg at most one primitive-like length, every altitude step ≤ h_max.
        let a = &self.problem.aircraft;
        let leg = (1.5 * t.cell_size()).max(self.radius * std::f64::consts::TAU / 16.0);
        let h_max = a.max_altitude_step_m;
        let mut waypoints = vec![[pts[0].x, pts[0].y, pts[0].z]];
        let mut last = (samples[0].s, pts[0].z);
        for k in 1..pts.len() {
            let is_last = k + 1 == pts.len();
            let next_far = !is_last
                && (samples[k + 1].s - last.0 > leg || (pts[k + 1].z - last.1).abs() > h_max);
            if is_last || next_far {
                waypoints.push([pts[k].x, pts[k].y, pts[k].z]);
                last = (samples[k].s, pts[k].z);
            }
        }
        Route {
            planner: template.planner.clone(),
            samples,
            waypoints,
            stats: template.stats,
        }
    }
}

fn points(route: &Route) -> Vec<Pt> {
    route
        .samples
        .iter()
        .map(|s| Pt {
            x: s.x,
            y: s.y,
            heading: s.heading,
            z: s.z,
        })
        .collect()
}

/// Optimises `route` for `problem` (see the module docs). Returns the route to use (the input
/// unless a strictly better flyable one was found, or an unflyable input was repaired) and a
/// report. Errors only on bad parameters.
pub fn optimize(
    route: &Route,
    problem: &Problem<'_>,
    params: &OptimizeParams,
) -> Result<(Route, OptimizeReport), PlanError> {
    params.validate()?;
    let t0 = Instant::now();
    let before = route_cost(route, problem);
    let mut report = OptimizeReport {
        cost_before: before,
        cost_after: before,
        ..OptimizeReport::default()
    };
    let a = &problem.aircraft;
    let terrain = problem.terrain;
    if problem.objective != ObjectiveKind::Default || route.samples.len() < 2 {
        return Ok((route.clone(), report));
    }
    let ctx = Ctx::of(problem);
    let input_flyable = check_flyability_with(route, terrain, a, false).flyable;
    let mut pts = points(route);
    let mut budget = params.max_connections;
    if !input_flyable {
        match repair(&ctx, &pts, problem, params, &mut budget, &mut report) {
            Some(p) => pts = p,
            None => {
                report.time_s = t0.elapsed().as_secs_f64();
                return Ok((route.clone(), report));
            }
        }
    }
    for _ in 0..params.passes {
        let n0 = report.shortcuts;
        shortcut(&ctx, &mut pts, params, &mut budget, &mut report);
        if report.shortcuts == n0 || budget == 0 {
            break;
        }
    }
    // Whole-route re-profile.
    let xy: Vec<(f64, f64)> = pts.iter().map(|p| (p.x, p.y)).collect();
    let (z0, z1) = (pts[0].z, pts[pts.len() - 1].z);
    if let Some(z) = ctx.profile(&xy, z0, z1) {
        let cand: Vec<Pt> = pts.iter().zip(&z).map(|(p, &z)| Pt { z, ..*p }).collect();
        if ctx.cost(&cand) < ctx.cost(&pts) {
            pts = cand;
            report.reprofiled = true;
        }
    }
    let out = ctx.to_route(route, &pts);
    let after = route_cost(&out, problem);
    let ok = check_flyability_with(&out, terrain, a, false).flyable
        && !seen_when_forbidden(&out, problem);
    report.time_s = t0.elapsed().as_secs_f64();
    if ok && (!input_flyable || after < before) {
        report.cost_after = after;
        report.repaired = !input_flyable;
        let mut out = out;
        out.stats.cost = after;
        Ok((out, report))
    } else {
        report.shortcuts = 0;
        report.reprofiled = false;
        Ok((route.clone(), report))
    }
}

/// Keeps the notes of a step whose result may be discarded (forwarded if it is used).
#[derive(Default)]
struct HeldNotes(Vec<String>);

impl Progress for HeldNotes {
    fn note(&mut self, message: &str) {
        self.0.push(message.to_string());
    }
}

/// [`optimize`], then the load-factor smoothing of the result's altitude profile
/// ([`super::vertical::smooth_route`]), as every planner with the optimiser ends. The optimiser
/// keeps every limit but the load factor (the transition arcs restore it), and its shortcuts
/// and re-profile may ride the climb and dive limits into a pinned endpoint where no arc fits:
/// when the optimised route's profile cannot be smoothed within the limits but the (flyable)
/// input's can, the input's smoothed route is returned instead; failing that, an input the
/// checker accepts as it is (load factor included) is returned unchanged, with a note and a
/// default [`super::vertical::SmoothReport`] (nothing smoothed, no violation left). Either
/// way [`OptimizeReport::undone_for_load_factor`] is set, and the optimiser never costs a
/// flyable verdict. A repaired route (unflyable input) has no such fallback: its violation is
/// left for the checker. Returns the route, the optimiser's report and the smoother's. Time:
/// one smoothing pass, two and a flyability check when the fallback is tried.
pub fn optimize_and_smooth(
    route: &Route,
    problem: &Problem<'_>,
    params: &OptimizeParams,
    progress: &mut dyn Progress,
) -> Result<(Route, OptimizeReport, super::vertical::SmoothReport), PlanError> {
    progress.start("route optimiser", 0);
    let optimized = optimize(route, problem, params);
    progress.finish();
    let (out, mut report) = optimized?;
    progress.start("vertical smoothing", 0);
    let changed = report.shortcuts > 0 || report.reprofiled;
    let mut notes = HeldNotes::default();
    let (smoothed, srep) = super::vertical::smooth_route(problem, &out, &mut notes);
    if srep.violation_left && changed && !report.repaired {
        let mut notes0 = HeldNotes::default();
        let (smoothed0, srep0) = super::vertical::smooth_route(problem, route, &mut notes0);
        let undo = |report: &mut OptimizeReport| {
            report.undone_for_load_factor = true;
            report.cost_after = report.cost_before;
            report.shortcuts = 0;
            report.reprofiled = false;
        };
        if !srep0.violation_left {
            progress.finish();
            for n in &notes0.0 {
                progress.note(n);
            }
            undo(&mut report);
            return Ok((smoothed0, report, srep0));
        }
        // The last line of defence: an input the checker accepts as it is (load factor
        // included, e.g. a route smoothed before, within the checker's tolerances but not the
        // smoother's) is kept unchanged rather than traded for a violation.
        if crate::metrics::check_flyability(route, problem.terrain, &problem.aircraft).flyable {
            progress.finish();
            progress.note(&format!(
                "{}: the optimised route's altitude profile cannot be smoothed within the \
                 load-factor limits; the input route, flyable as it is, is kept unchanged",
                route.planner
            ));
            undo(&mut report);
            return Ok((
                route.clone(),
                report,
                super::vertical::SmoothReport::default(),
            ));
        }
    }
    progress.finish();
    for n in &notes.0 {
        progress.note(n);
    }
    Ok((smoothed, report, srep))
}

/// Cumulative horizontal distances along the points (0 at the first).
fn arc_lengths(xy: &[(f64, f64)]) -> Vec<f64> {
    let mut s = Vec::with_capacity(xy.len());
    let mut acc = 0.0;
    for (k, p) in xy.iter().enumerate() {
        if k > 0 {
            acc += (p.0 - xy[k - 1].0).hypot(p.1 - xy[k - 1].1);
        }
        s.push(acc);
    }
    s
}

/// True when detection must be avoided and some sample of `route` is seen (the hard constraint
/// the exposure term's cost cannot express; checked on the result like the flyability).
pub(crate) fn seen_when_forbidden(route: &Route, problem: &Problem<'_>) -> bool {
    problem.exposure.filter(|e| e.avoid).is_some_and(|e| {
        route
            .samples
            .iter()
            .any(|s| e.element(s.x, s.y, s.z, 0.0).is_none())
    })
}

/// Index of the farthest point within `span` metres after `i`.
fn reach(cum: &[f64], i: usize, span: f64) -> usize {
    let lim = cum[i] + span;
    match cum[i..].binary_search_by(|v| v.total_cmp(&lim)) {
        Ok(k) => i + k,
        Err(k) => (i + k).saturating_sub(1).max(i),
    }
}

fn cumulative(pts: &[Pt]) -> Vec<f64> {
    let mut cum = Vec::with_capacity(pts.len());
    let mut acc = 0.0;
    for (k, p) in pts.iter().enumerate() {
        if k > 0 {
            acc += (p.x - pts[k - 1].x).hypot(p.y - pts[k - 1].y);
        }
        cum.push(acc);
    }
    cum
}

fn shortcut(
    ctx: &Ctx<'_>,
    pts: &mut Vec<Pt>,
    params: &OptimizeParams,
    budget: &mut usize,
    report: &mut OptimizeReport,
) {
    let prefix = |pts: &[Pt]| {
        let mut pre = vec![0.0; pts.len()];
        for k in 1..pts.len() {
            pre[k] = pre[k - 1] + ctx.element(&pts[k - 1], &pts[k]);
        }
        pre
    };
    let mut cum = cumulative(pts);
    // Prefix sums of the element costs (recomputed after each accepted shortcut).
    let mut pre = prefix(pts);
    let mut i = 0;
    while i + 2 < pts.len() && *budget > 0 {
        let far = reach(&cum, i, params.max_span_m);
        let mut span = far.saturating_sub(i);
        let mut accepted = None;
        while span >= 2 && *budget > 0 {
            let j = i + span;
            *budget -= 1;
            report.connections += 1;
            if let Some((piece, _)) = ctx.connect(&pts[i], &pts[j], pre[j] - pre[i] - 1e-9) {
                accepted = Some((j, piece));
                break;
            }
            span /= 2;
        }
        match accepted {
            Some((j, piece)) => {
                let len = piece.len();
                pts.splice(i + 1..=j, piece);
                cum = cumulative(pts);
                pre = prefix(pts);
                report.shortcuts += 1;
                i += len.max(1);
            }
            None => i += params.stride,
        }
    }
}

/// Headings along the polyline (chord directions), with the problem's headings at the ends.
fn chord_headings(pts: &mut [Pt], problem: &Problem<'_>) {
    let n = pts.len();
    let dir = |a: &Pt, b: &Pt| dubins::wrap_tau((b.x - a.x).atan2(b.y - a.y));
    let old: Vec<Pt> = pts.to_vec();
    for k in 0..n {
        let (a, b) = if k == 0 {
            (&old[0], &old[1])
        } else if k + 1 == n {
            (&old[n - 2], &old[n - 1])
        } else {
            (&old[k - 1], &old[k + 1])
        };
        pts[k].heading = dir(a, b);
    }
    if let Some(h) = problem.start.heading {
        pts[0].heading = dubins::wrap_tau(h);
    }
    if let Some(h) = problem.goal.heading {
        pts[n - 1].heading = dubins::wrap_tau(h);
    }
}

fn repair(
    ctx: &Ctx<'_>,
    input: &[Pt],
    problem: &Problem<'_>,
    params: &OptimizeParams,
    budget: &mut usize,
    report: &mut OptimizeReport,
) -> Option<Vec<Pt>> {
    let mut src = input.to_vec();
    chord_headings(&mut src, problem);
    let cum = cumulative(&src);
    let n = src.len();
    // Target altitudes: the lowest profile along the input's own horizontal path that keeps
    // the climb and dive limits (its backward pass climbs early enough for the walls ahead),
    // with the endpoints' altitudes kept. The input's altitudes may break the limits (that is
    // often why it needs a repair); links pinned to these anticipate the terrain.
    let xy: Vec<(f64, f64)> = src.iter().map(|p| (p.x, p.y)).collect();
    let anticipate = ctx
        .floors(&xy)
        .map(|floor| super::profile::lowest_profile(&cum, &floor, ctx.tan_climb, ctx.tan_dive));
    if let Some(zt) = anticipate {
        for k in 1..n - 1 {
            src[k].z = zt[k] + REPAIR_HEADROOM_M;
        }
    }
    let mut out = vec![src[0]];
    let mut i = 0;
    let mut cur = src[0];
    // Headings tried at a link's end (offsets from the chord heading, rad): the chord heading
    // first; the others only where no span can be linked with it.
    const OFFSETS: [f64; 5] = [0.0, 0.3, -0.3, 0.6, -0.6];
    while i + 1 < n {
        let far = reach(&cum, i, params.max_span_m).max(i + 1);
        let mut link = None;
        'offsets: for (o, &off) in OFFSETS.iter().enumerate() {
            let mut span = far - i;
            loop {
                let j = i + span;
                // The goal keeps a heading the problem fixes.
                if !(o > 0 && j + 1 == n && problem.goal.heading.is_some()) {
                    if *budget == 0 {
                        return None;
                    }
                    *budget -= 1;
                    report.connections += 1;
                    let target = Pt {
                        heading: dubins::wrap_tau(src[j].heading + off),
                        ..src[j]
                    };
                    if let Some((piece, _)) = ctx.connect(&cur, &target, f64::INFINITY) {
                        link = Some((j, piece));
                        break 'offsets;
                    }
                }
                if span == 1 {
                    break;
                }
                span = (span / 2).max(1);
            }
        }
        let (j, piece) = link?;
        cur = *piece.last()?;
        out.extend(piece);
        i = j;
    }
    Some(out)
}

/// A planner followed by the optimiser (`trrt-opt`: T-RRT then [`optimize`]).
pub struct Optimized {
    /// The planner whose routes are optimised.
    pub inner: Box<dyn Planner>,
    /// The CLI name of the combination.
    pub name: &'static str,
    /// Optimiser parameters.
    pub params: OptimizeParams,
}

impl Planner for Optimized {
    fn name(&self) -> &'static str {
        self.name
    }

    fn plan(&self, problem: &Problem<'_>, progress: &mut dyn Progress) -> Result<Route, PlanError> {
        let route = self.inner.plan(problem, progress)?;
        let t0 = Instant::now();
        let (mut out, _, _) = optimize_and_smooth(&route, problem, &self.params, progress)?;
        out.planner = self.name.to_string();
        out.stats.plan_time_s += t0.elapsed().as_secs_f64();
        Ok(out)
    }
}
