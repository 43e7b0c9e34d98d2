//! Altitude profiling for planners that search in 2D (`dijkstra`, `dijkstra-valley`, `apf`,
//! `trrt`): the **lowest** altitude profile over a horizontal polyline that keeps terrain +
//! H_safe everywhere and respects the climb and dive limits, turned into a [`Route`].
//!
//! # Method
//! The polyline is densified to samples at most half a cell apart (closer when needed so that
//! one sample step can never exceed h_max at the steepest allowed angle). Each dense chord
//! `[i-1, i]` gets the maximum bilinear terrain sampled every ≤ cell/32 along it, and the floor of
//! sample `i` is `f_i = max(chordmax[i-1], chordmax[i]) + H_safe`: both ends of every chord sit
//! above all terrain under that chord, so the straight 3D chord between samples never dips below
//! the margin (up to the sampling of the bilinear surface).
//!
//! With horizontal spacing `ds_i` between samples `i-1` and `i`, `a = tan(climb_max)` and
//! `b = tan(dive_max)`, the constraints are
//!
//! ```text
//! z_i ≥ f_i                       (floor)
//! z_{i-1} ≥ z_i - a·ds_i          (climb limit: to be at z_i you must already be high enough)
//! z_i ≥ z_{i-1} - b·ds_i          (dive limit: you cannot sink faster than b per metre)
//! ```
//!
//! All are lower bounds of the form `z_p ≥ z_q - w` with `w ≥ 0`, so the feasible set is closed
//! under pointwise minimum and has a least element `L`: `L_p` is the largest `f_q - dist(q→p)`
//! over all `q`, where a step backwards costs `a` per metre and a step forwards `b` per metre.
//! On a chain the direct route is the shortest, which two passes compute:
//!
//! ```text
//! backward: B_n = f_n,  B_i = max(f_i, B_{i+1} - a·ds_{i+1})   (climb early enough)
//! forward:  L_0 = B_0,  L_i = max(B_i, L_{i-1} - b·ds_i)       (do not dive too fast)
//! ```
//!
//! `L` satisfies every constraint (the forward pass cannot break the climb limit because
//! `L_{i-1} ≥ B_{i-1} ≥ B_i - a·ds_i`) and every feasible profile is ≥ `L` pointwise; the
//! tests check both properties against random instances.
//!
//! The start and goal altitudes (from [`resolve_endpoint`]) enter as floors at the two ends and
//! are then pinned exactly; the first and last chords hang from those pinned altitudes, so the
//! floor of the sample next to an endpoint is raised until the chord from the endpoint clears
//! the terrain under it. When the lowest profile would need to be *higher* than the start or
//! goal altitude (terrain right after the start rises faster than the climb limit, or a ridge
//! right before the goal forces a steeper dive), no profile respecting the limits exists for
//! this horizontal path: the endpoint is pinned anyway, the violation is left for
//! [`crate::metrics::check_flyability`] to report, and a note goes to the [`Progress`].
//!
//! # Waypoints
//! Waypoints are the polyline's own vertices (with collinear runs merged), plus extra dense
//! samples inserted greedily so that consecutive waypoints never differ in altitude by more
//! than h_max (`max_altitude_step_m`).
//!
//! # Transition arcs
//! The lowest profile changes pitch instantly at its corners; the route returned is smoothed
//! under the aircraft's vertical load-factor limits by [`super::vertical::smooth_route`] (never
//! lower than this profile, start and goal pinned).
//!
//! # What 2D planners ignore
//! The horizontal path is whatever the 2D planner produced: **the turning radius is not taken
//! into account** (grid corners and tree zig-zags turn on the spot). The flyability checker
//! measures and reports those turns; it is not hidden here. The optional AGL ceiling
//! (`max_agl_m`) is not enforced either: this is the lowest profile, and a ceiling can only be
//! broken where the limits force the aircraft up.

use super::{PlanError, Problem, Route, RouteSample, SearchStats, resolve_endpoint};
use crate::progress::Progress;
use crate::terrain::Terrain;

/// Numerical slack (m) when deciding whether an endpoint altitude is reachable.
const PIN_TOLERANCE_M: f64 = 1e-6;

/// The least altitude profile over samples at cumulative horizontal distances `s` (m, non
/// decreasing) with floors `floor` (m): the pointwise-minimal `z ≥ floor` with
/// `z_i - z_{i-1} ≤ ds·tan_climb` and `z_{i-1} - z_i ≤ ds·tan_dive`. See the module docs.
///
/// # Panics
/// Never for equal-length inputs; mismatched lengths are a programming error and return an
/// empty profile.
pub fn lowest_profile(s: &[f64], floor: &[f64], tan_climb: f64, tan_dive: f64) -> Vec<f64> {
    let n = s.len();
    if n == 0 || floor.len() != n {
        return Vec::new();
    }
    let mut z = floor.to_vec();
    // Backward pass: to meet a later floor, climb (at most tan_climb) early enough.
    for i in (0..n - 1).rev() {
        let ds = s[i + 1] - s[i];
        z[i] = z[i].max(z[i + 1] - ds * tan_climb);
    }
    // Forward pass: after a high point, descend no faster than the dive limit.
    for i in 1..n {
        let ds = s[i] - s[i - 1];
        z[i] = z[i].max(z[i - 1] - ds * tan_dive);
    }
    z
}

/// An altitude profile with pinned endpoints.
#[derive(Debug, Clone, PartialEq)]
pub struct PinnedProfile {
    /// Altitudes (m), `z[0]` and `z[n-1]` equal to the requested endpoint altitudes.
    pub z: Vec<f64>,
    /// True when the lowest feasible profile starts at or below the start altitude, i.e. the
    /// limits can be met from the given start.
    pub start_ok: bool,
    /// True when the lowest feasible profile ends at or below the goal altitude.
    pub goal_ok: bool,
}

/// [`lowest_profile`] with the first and last altitudes pinned to `z_start` and `z_goal`. The
/// endpoints act as floors too; when the least profile lies above an endpoint (no feasible
/// profile reaches it), the endpoint is pinned regardless and the flag says so.
pub fn pinned_profile(
    s: &[f64],
    floor: &[f64],
    z_start: f64,
    z_goal: f64,
    tan_climb: f64,
    tan_dive: f64,
) -> PinnedProfile {
    let n = s.len();
    if n == 0 || floor.len() != n {
        return PinnedProfile {
            z: Vec::new(),
            start_ok: false,
            goal_ok: false,
        };
    }
    let mut f = floor.to_vec();
    f[0] = f[0].max(z_start);
    f[n - 1] = f[n - 1].max(z_goal);
    let mut z = lowest_profile(s, &f, tan_climb, tan_dive);
    let start_ok = z[0] <= z_start + PIN_TOLERANCE_M;
    let goal_ok = z[n - 1] <= z_goal + PIN_TOLERANCE_M;
    z[0] = z_start;
    z[n - 1] = z_goal;
    PinnedProfile {
        z,
        start_ok,
        goal_ok,
    }
}

/// The validated start and goal `(x, y, z)` of a problem (aircraft and weights checked too).
pub fn endpoints(problem: &Problem<'_>) -> Result<([f64; 3], [f64; 3]), PlanError> {
    problem
        .aircraft
        .validate()
        .map_err(|e| PlanError::InvalidParameter(e.to_string()))?;
    problem
        .weights
        .validate()
        .map_err(PlanError::InvalidParameter)?;
    let (sx, sy, sz) =
        resolve_endpoint(problem.terrain, &problem.aircraft, &problem.start, "start")
            .map_err(PlanError::InvalidStart)?;
    let (gx, gy, gz) = resolve_endpoint(problem.terrain, &problem.aircraft, &problem.goal, "goal")
        .map_err(PlanError::InvalidGoal)?;
    Ok(([sx, sy, sz], [gx, gy, gz]))
}

/// The reference altitude of the valley objective: lowest valid terrain + safety margin.
pub fn z_ref(problem: &Problem<'_>) -> f64 {
    problem.terrain.reference_range().0 + problem.aircraft.safety_margin_m
}

/// The valley objective's 2D cost field ([`crate::plan::CostWeights::cost_2d`], per horizontal
/// metre) at `(x, y)`; `None` over no-fly terrain or off the map.
#[inline]
pub fn cost_2d_at(problem: &Problem<'_>, z_ref: f64, x: f64, y: f64) -> Option<f64> {
    let g = problem.terrain.elevation_at(x, y)?;
    let d = problem.valleys.distance_at(x, y);
    let margin = problem.aircraft.safety_margin_m;
    // Threats: exposure at terrain + margin (0 under `--avoid-detection`, a constraint).
    let e = problem
        .exposure
        .and_then(|e| e.element(x, y, g + margin, 1.0))
        .unwrap_or(0.0);
    Some(problem.weights.cost_2d(d, g, margin, z_ref) + e)
}

/// The valley objective's 2D cost of a polyline: ∫ cost_2d ds, trapezoid rule over samples at
/// most half a cell apart. `None` when the polyline crosses no-fly terrain. Used by T-RRT and
/// APF to report a cost comparable with `dijkstra-valley`.
pub fn path_cost_2d(problem: &Problem<'_>, path: &[[f64; 2]]) -> Option<f64> {
    let zr = z_ref(problem);
    let step = problem.terrain.cell_size() / 2.0;
    let mut total = 0.0;
    for w in path.windows(2) {
        total += segment_cost_2d(problem, zr, w[0], w[1], step)?;
    }
    Some(total)
}

/// ∫ cost_2d ds along one straight segment, trapezoid rule at ≤ `step` spacing.
pub(crate) fn segment_cost_2d(
    problem: &Problem<'_>,
    zr: f64,
    a: [f64; 2],
    b: [f64; 2],
    step: f64,
) -> Option<f64> {
    let len = (b[0] - a[0]).hypot(b[1] - a[1]);
    if len <= 0.0 {
        return Some(0.0);
    }
    let n = ((len / step).ceil() as usize).max(1);
    let h = len / n as f64;
    let mut prev = cost_2d_at(problem, zr, a[0], a[1])?;
    let mut sum = 0.0;
    for k in 1..=n {
        let t = k as f64 / n as f64;
        let c = cost_2d_at(
            problem,
            zr,
            a[0] + t * (b[0] - a[0]),
            a[1] + t * (b[1] - a[1]),
        )?;
        sum += 0.5 * (prev + c) * h;
        prev = c;
    }
    Some(sum)
}

/// True when **every** point of the segment `a → b` is over valid terrain, i.e. where
/// [`Terrain::elevation_at`] is defined: inside the extent, and in lattice squares (between
/// four cell centres, edge-clamped) whose four corners have valid elevation. Exact: the
/// squares the segment passes through are walked with a grid traversal (Amanatides & Woo
/// 1987), not sampled, so no sliver of a no-fly square is missed.
pub fn segment_flyable(terrain: &Terrain, a: [f64; 2], b: [f64; 2]) -> bool {
    if !terrain.contains(a[0], a[1]) || !terrain.contains(b[0], b[1]) {
        return false;
    }
    let (w, h) = (terrain.width() as i64, terrain.height() as i64);
    let e = terrain.elevation().data();
    let square_ok = |c: i64, r: i64| {
        let c = c.clamp(0, w - 2) as usize;
        let r = r.clamp(0, h - 2) as usize;
        let i = r * w as usize + c;
        let wu = w as usize;
        e[i].is_finite()
            && e[i + 1].is_finite()
            && e[i + wu].is_finite()
            && e[i + wu + 1].is_finite()
    };
    let (x0, y0) = terrain.to_cell(a[0], a[1]);
    let (x1, y1) = terrain.to_cell(b[0], b[1]);
    let (mut cx, mut cy) = (x0.floor() as i64, y0.floor() as i64);
    let (ex, ey) = (x1.floor() as i64, y1.floor() as i64);
    let (dx, dy) = (x1 - x0, y1 - y0);
    let axis = |d: f64, p0: f64, c: i64| -> (i64, f64, f64) {
        if d > 0.0 {
            (1, (c as f64 + 1.0 - p0) / d, 1.0 / d)
        } else if d < 0.0 {
            (-1, (p0 - c as f64) / -d, -1.0 / d)
        } else {
            (0, f64::INFINITY, f64::INFINITY)
        }
    };
    let (sx, mut tx, dtx) = axis(dx, x0, cx);
    let (sy, mut ty, dty) = axis(dy, y0, cy);
    let max_steps = (ex - cx).abs() + (ey - cy).abs() + 2;
    for _ in 0..=max_steps {
        if !square_ok(cx, cy) {
            return false;
        }
        if (cx == ex && cy == ey) || (tx > 1.0 && ty > 1.0) {
            return true;
        }
        if tx < ty {
            cx += sx;
            tx += dtx;
        } else {
            cy += sy;
            ty += dty;
        }
    }
    true
}

/// Merges duplicate points and interior vertices of straight runs; keeps both ends.
fn simplify(path: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = Vec::with_capacity(path.len());
    for &p in path {
        if let Some(&q) = out.last()
            && (p[0] - q[0]).hypot(p[1] - q[1]) < 1e-9
        {
            continue;
        }
        if out.len() >= 2 {
            let a = out[out.len() - 2];
            let b = out[out.len() - 1];
            let (ux, uy) = (b[0] - a[0], b[1] - a[1]);
            let (vx, vy) = (p[0] - b[0], p[1] - b[1]);
            let cross = ux * vy - uy * vx;
            let dot = ux * vx + uy * vy;
            let scale = (ux.hypot(uy)) * (vx.hypot(vy));
            if dot > 0.0 && cross.abs() <= 1e-9 * scale {
                *out.last_mut().expect("two points") = p;
                continue;
            }
        }
        out.push(p);
    }
    out
}

/// Turns a horizontal polyline from the start to the goal into a [`Route`] with the lowest
/// feasible altitude profile (see the module docs). `path` must begin at the problem's start
/// and end at its goal `(x, y)`; `stats` is copied into the route.
pub fn route_from_path(
    problem: &Problem<'_>,
    planner: &str,
    path: &[[f64; 2]],
    stats: SearchStats,
    progress: &mut dyn Progress,
) -> Result<Route, PlanError> {
    let (start, goal) = endpoints(problem)?;
    let terrain = problem.terrain;
    let ac = &problem.aircraft;
    let (Some(first), Some(last)) = (path.first(), path.last()) else {
        return Err(PlanError::InvalidParameter(
            "cannot profile an empty path".into(),
        ));
    };
    let near = |p: &[f64; 2], q: &[f64; 3]| (p[0] - q[0]).hypot(p[1] - q[1]) < 1e-6;
    if !near(first, &start) || !near(last, &goal) {
        return Err(PlanError::InvalidParameter(format!(
            "path runs from ({:.1}, {:.1}) to ({:.1}, {:.1}) but the problem goes from \
             ({:.1}, {:.1}) to ({:.1}, {:.1})",
            first[0], first[1], last[0], last[1], start[0], start[1], goal[0], goal[1]
        )));
    }
    let mut poly = simplify(path);
    if poly.len() == 1 {
        poly.push(poly[0]);
    }
    let tan_c = ac.max_climb_rad().tan();
    let tan_d = ac.max_dive_rad().tan();
    let cell = terrain.cell_size();
    let spacing = (cell / 2.0).min(0.9 * ac.max_altitude_step_m / tan_c.max(tan_d));

    // Densify; remember which dense index each polyline vertex became.
    let mut pts: Vec<[f64; 2]> = vec![poly[0]];
    let mut vertex_idx = vec![0usize];
    for w in poly.windows(2) {
        let len = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        let n = ((len / spacing).ceil() as usize).max(1);
        for k in 1..=n {
            let t = k as f64 / n as f64;
            pts.push([
                w[0][0] + t * (w[1][0] - w[0][0]),
                w[0][1] + t * (w[1][1] - w[0][1]),
            ]);
        }
        vertex_idx.push(pts.len() - 1);
    }
    let n = pts.len();
    let mut s = vec![0.0; n];
    for i in 1..n {
        s[i] = s[i - 1] + (pts[i][0] - pts[i - 1][0]).hypot(pts[i][1] - pts[i - 1][1]);
    }

    // Chord maxima of the terrain sampled every ≤ cell/32: along a line the bilinear surface is
    // piecewise quadratic, so the sampled maximum is low by at most |twist|/4096 (the twist
    // `z00 - z10 - z01 + z11` of a cell, a few hundred metres at most on 90 m SRTM): well
    // inside the checker's 0.5 m clearance tolerance.
    let fine = cell / 32.0;
    let mut ground = vec![0.0; n];
    for (i, p) in pts.iter().enumerate() {
        ground[i] = terrain.elevation_at(p[0], p[1]).ok_or_else(|| {
            PlanError::NoRoute(format!(
                "the {planner} path crosses no-fly terrain at ({:.0} m, {:.0} m)",
                p[0], p[1]
            ))
        })?;
    }
    let mut chord_max = vec![f64::NEG_INFINITY; n.saturating_sub(1)];
    for i in 0..n.saturating_sub(1) {
        let (a, b) = (pts[i], pts[i + 1]);
        let len = s[i + 1] - s[i];
        let m = ((len / fine).ceil() as usize).max(1);
        let mut mx = ground[i].max(ground[i + 1]);
        for k in 1..m {
            let t = k as f64 / m as f64;
            let (x, y) = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]));
            let g = terrain.elevation_at(x, y).ok_or_else(|| {
                PlanError::NoRoute(format!(
                    "the {planner} path crosses no-fly terrain at ({x:.0} m, {y:.0} m)"
                ))
            })?;
            mx = mx.max(g);
        }
        chord_max[i] = mx;
    }
    let margin = ac.safety_margin_m;
    // Interior chords (1 ..= n-3) lift both their ends; the end chords (0 and n-2) are
    // handled below from the pinned endpoint altitudes.
    let interior = |c: usize| c >= 1 && c + 2 < n;
    let mut floor: Vec<f64> = (0..n)
        .map(|i| {
            let left = if i >= 1 && interior(i - 1) {
                chord_max[i - 1]
            } else {
                f64::NEG_INFINITY
            };
            let right = if interior(i) {
                chord_max[i]
            } else {
                f64::NEG_INFINITY
            };
            left.max(right).max(ground[i]) + margin
        })
        .collect();
    // The end chords hang from pinned endpoints: the neighbour of an endpoint must be high
    // enough that the straight chord from the endpoint altitude clears every terrain sample
    // under it, z_1 ≥ max_t (g(t) + margin − (1 − t)·z_0) / t.
    if n >= 3 {
        let need = |from: usize, to: usize, z0: f64| -> f64 {
            let (a, b) = (pts[from], pts[to]);
            let len = (b[0] - a[0]).hypot(b[1] - a[1]);
            let m = ((len / fine).ceil() as usize).max(1);
            let mut req = ground[to] + margin;
            for k in 1..=m {
                let tt = k as f64 / m as f64;
                let g = terrain
                    .elevation_at(a[0] + tt * (b[0] - a[0]), a[1] + tt * (b[1] - a[1]))
                    .unwrap_or(ground[to]);
                req = req.max((g + margin - (1.0 - tt) * z0) / tt);
            }
            req
        };
        floor[1] = floor[1].max(need(0, 1, start[2]));
        floor[n - 2] = floor[n - 2].max(need(n - 1, n - 2, goal[2]));
    }
    let prof = pinned_profile(&s, &floor, start[2], goal[2], tan_c, tan_d);
    if !prof.start_ok {
        progress.note(&format!(
            "{planner}: the terrain along this 2D path rises faster than the {:.1}° climb limit \
             right after the start; the start altitude is kept and the climb violation is \
             left for the flyability check",
            ac.max_climb_deg
        ));
    }
    if !prof.goal_ok {
        progress.note(&format!(
            "{planner}: reaching the goal altitude along this 2D path needs a dive steeper \
             than {:.1}°; the goal altitude is kept and the violation is left for the \
             flyability check",
            ac.max_dive_deg
        ));
    }
    let z = prof.z;

    // Dense samples.
    let mut samples = Vec::with_capacity(n);
    for i in 0..n {
        let (j0, j1) = if i + 1 < n { (i, i + 1) } else { (i - 1, i) };
        let dx = pts[j1][0] - pts[j0][0];
        let dy = pts[j1][1] - pts[j0][1];
        let ds = dx.hypot(dy);
        let heading = if ds > 0.0 {
            dx.atan2(dy).rem_euclid(std::f64::consts::TAU)
        } else {
            0.0
        };
        let pitch = if ds > 0.0 {
            (z[j1] - z[j0]).atan2(ds)
        } else {
            0.0
        };
        samples.push(RouteSample {
            x: pts[i][0],
            y: pts[i][1],
            z: z[i],
            heading,
            pitch,
            terrain: ground[i],
            agl: z[i] - ground[i],
            s: s[i],
        });
    }

    // Waypoints: polyline vertices, plus h_max insertions.
    let h_max = ac.max_altitude_step_m;
    let mut is_vertex = vec![false; n];
    for &k in &vertex_idx {
        is_vertex[k] = true;
    }
    let mut wp_idx = vec![0usize];
    for j in 1..n {
        let w = *wp_idx.last().expect("non-empty");
        if (z[j] - z[w]).abs() > h_max + 1e-9 && j - 1 > w {
            wp_idx.push(j - 1);
        }
        if is_vertex[j] {
            wp_idx.push(j);
        }
    }
    let waypoints = wp_idx
        .iter()
        .map(|&i| [pts[i][0], pts[i][1], z[i]])
        .collect();

    let route = Route {
        planner: planner.to_string(),
        samples,
        waypoints,
        stats,
    };
    // Transition arcs under the load-factor limits (crate::plan::vertical).
    let t0 = std::time::Instant::now();
    let (mut route, _) = super::vertical::smooth_route(problem, &route, progress);
    route.stats.plan_time_s += t0.elapsed().as_secs_f64();
    Ok(route)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn check_feasible(s: &[f64], f: &[f64], z: &[f64], a: f64, b: f64) {
        for i in 0..s.len() {
            assert!(z[i] >= f[i] - 1e-9, "floor at {i}");
            if i > 0 {
                let ds = s[i] - s[i - 1];
                assert!(z[i] - z[i - 1] <= ds * a + 1e-9, "climb at {i}");
                assert!(z[i - 1] - z[i] <= ds * b + 1e-9, "dive at {i}");
            }
        }
    }

    #[test]
    fn lowest_profile_is_feasible_and_pointwise_minimal() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (a, b) = (12f64.to_radians().tan(), 15f64.to_radians().tan());
        for _ in 0..200 {
            let n = rng.random_range(2..40usize);
            let mut s = vec![0.0];
            for _ in 1..n {
                let last = *s.last().unwrap();
                s.push(last + rng.random_range(0.0..50.0));
            }
            let f: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..100.0)).collect();
            let z = lowest_profile(&s, &f, a, b);
            check_feasible(&s, &f, &z, a, b);
            // Minimality: lowering any one sample by a little breaks some constraint...
            for i in 0..n {
                let mut y = z.clone();
                y[i] -= 1e-3;
                let ok = (0..n).all(|k| {
                    y[k] >= f[k] - 1e-12
                        && (k == 0
                            || (y[k] - y[k - 1] <= (s[k] - s[k - 1]) * a + 1e-12
                                && y[k - 1] - y[k] <= (s[k] - s[k - 1]) * b + 1e-12))
                });
                assert!(!ok, "sample {i} could be lower");
            }
            // ...and L equals the brute-force lower bound max_q (f_q - dist(q -> p)) that every
            // feasible profile must satisfy (chaining constraints from q to p), so nothing
            // feasible lies below it anywhere.
            for p in 0..n {
                let bound = (0..n)
                    .map(|q| {
                        if q >= p {
                            f[q] - (s[q] - s[p]) * a
                        } else {
                            f[q] - (s[p] - s[q]) * b
                        }
                    })
                    .fold(f64::NEG_INFINITY, f64::max);
                assert!((z[p] - bound).abs() < 1e-9, "{p}: {} vs {bound}", z[p]);
            }
        }
    }

    #[test]
    fn a_single_peak_gives_climb_and_dive_ramps() {
        let s: Vec<f64> = (0..21).map(|i| i as f64 * 10.0).collect();
        let mut f = vec![0.0; 21];
        f[10] = 50.0;
        let (a, b) = (0.1, 0.2);
        let z = lowest_profile(&s, &f, a, b);
        // Climb 1 m per 10 m before the peak, dive 2 m per 10 m after it.
        assert!((z[9] - 49.0).abs() < 1e-9 && (z[0] - 40.0).abs() < 1e-9);
        assert!((z[11] - 48.0).abs() < 1e-9 && (z[20] - 30.0).abs() < 1e-9);
    }

    #[test]
    fn unreachable_endpoints_are_flagged_not_hidden() {
        let s = [0.0, 10.0, 20.0];
        let f = [0.0, 100.0, 0.0];
        let p = pinned_profile(&s, &f, 0.0, 0.0, 0.2, 0.2);
        assert!(!p.start_ok && !p.goal_ok);
        assert_eq!((p.z[0], p.z[1], p.z[2]), (0.0, 100.0, 0.0));
        // Goal 3 m up after 10 m at a 0.2 climb: reachable, so nothing rises early.
        let p = pinned_profile(&s, &[0.0, 1.0, 0.0], 0.0, 3.0, 0.2, 0.2);
        assert!(p.start_ok && p.goal_ok);
        assert!((p.z[1] - 1.0).abs() < 1e-9);
        // Goal 5 m up: the climb would have to start before the start.
        let p = pinned_profile(&s, &[0.0, 1.0, 0.0], 0.0, 5.0, 0.2, 0.2);
        assert!(!p.start_ok && p.goal_ok);
        assert!((p.z[1] - 3.0).abs() < 1e-9);
    }

    #[test]
    fn simplify_merges_straight_runs() {
        let p = simplify(&[
            [0.0, 0.0],
            [1.0, 0.0],
            [2.0, 0.0],
            [2.0, 0.0],
            [3.0, 1.0],
            [4.0, 2.0],
        ]);
        assert_eq!(p, vec![[0.0, 0.0], [2.0, 0.0], [4.0, 2.0]]);
    }

    #[test]
    fn segment_flyable_is_exact_against_dense_sampling() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let t = Terrain::from_fn(30, 20, 10.0, "holes", |x, y| {
            if ((x * 0.37).sin() * (y * 0.29).cos()) > 0.93 {
                f64::NAN
            } else {
                1.0
            }
        })
        .unwrap();
        let mut unconfirmed = 0;
        for _ in 0..1000 {
            let a: [f64; 2] = [rng.random_range(0.0..300.0), rng.random_range(0.0..200.0)];
            let b = [
                (a[0] + rng.random_range(-60.0f64..60.0)).clamp(0.0, 300.0),
                (a[1] + rng.random_range(-60.0f64..60.0)).clamp(0.0, 200.0),
            ];
            let dense = (0..=4000).all(|k| {
                let s = k as f64 / 4000.0;
                t.is_flyable(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]))
            });
            let exact = segment_flyable(&t, a, b);
            // Sound: never "flyable" when sampling finds a no-fly point...
            assert!(!exact || dense, "{a:?} {b:?}");
            // ...and not overly strict: a "no" is (almost always) confirmed by fine sampling.
            if !exact {
                let finer = (0..=20_000).all(|k| {
                    let s = k as f64 / 20_000.0;
                    t.is_flyable(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]))
                });
                if finer {
                    unconfirmed += 1;
                }
            }
        }
        assert!(
            unconfirmed <= 5,
            "{unconfirmed} refusals not confirmed by sampling"
        );
    }
}
