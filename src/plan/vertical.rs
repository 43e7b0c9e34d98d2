//! Flight dynamics in the vertical: every pitch change of a route becomes a transition arc whose
//! curvature respects the aircraft's vertical load-factor limits, with the clearance above the
//! workspace **and** the source DEM kept.
//!
//! # Load factor and sign convention
//! In the vertical plane of the route (horizontal distance `s` along the route, altitude `z`),
//! the flight-path angle is `γ = atan(dz/ds)` and its curvature per metre flown is
//! `κ = dγ/dl = z'' / (1 + z'²)^{3/2}` (positive pulling up). Steady flight along a curved path
//! needs the lift `L = m·(V²κ + g·cos γ)`, so the **load factor** is
//!
//! ```text
//! n = L / (m g) = cos γ + V²·κ / g        (1 in level flight, cos γ on a straight climb/dive)
//! ```
//!
//! The aircraft's limits ([`crate::plan::Aircraft`]): `max_pullup_g` is the largest **total**
//! load factor, `n ≤ max_pullup_g` (default 2.0); `max_pushover_g` is the largest reduction
//! below one g, `n ≥ 1 − max_pushover_g` (default 0.5, i.e. `n ≥ 0.5`). In level flight they
//! give the minimum pull-up radius `V²/((max_pullup_g − 1)·g)` and the minimum push-over radius
//! `V²/(max_pushover_g·g)`: 91.8 m and 183.5 m at the default 30 m/s.
//!
//! The smoother bounds `z''` (not κ) by the **conservative** curvatures
//!
//! ```text
//! k_up   = (max_pullup_g − 1)·g / V²                    (cos γ ≤ 1)
//! k_down = (max_pushover_g − (1 − cos γ_max))·g / V²    (γ_max = the steeper of climb/dive)
//! ```
//!
//! Since `|κ| ≤ |z''|` and `cos γ_max ≤ cos γ ≤ 1`, a profile with `−k_down ≤ z'' ≤ k_up` meets
//! both limits exactly (not only to first order). On samples the same holds for the finite
//! differences the checker uses: with chord slopes `m_j`, the discrete second derivative at
//! sample `i` is `D²_i = (m_{i+1} − m_i) / h̄_i` with `h̄_i` the mean of the two chords'
//! horizontal lengths, and the checker's `(γ_{i+1} − γ_i) / l̄_i` (3D lengths) is at most that in
//! magnitude, with the same sign (`atan` is monotone and 1-Lipschitz; 3D lengths ≥ horizontal).
//!
//! # Construction (a provably feasible, low profile)
//! Input: the route's samples at horizontal distances `s_0 < … < s_{n−1}` (the horizontal path
//! is never changed: moving samples along chords would tighten the sampled turn radius) and a
//! **base** `L_i = max(route z_i, floor_i)`, where `floor_i` is terrain + H_safe + the terrain's
//! largest rise above the two chords at `i`, on the workspace ([`super::collision::chord_excess`],
//! exact) and on the source DEM (sampled at a quarter of the finer grid spacing): any profile ≥
//! the floor at the samples keeps the margin along every straight chord. The two endpoints are
//! pinned at the route's start and goal altitudes. The smoother does not lower a route (the
//! planner's choices, a via-point's altitude, stay lower bounds), except when no profile above
//! it exists: when a crest lies between a climb and a dive both at the limits all the way from
//! the pinned start and to the pinned goal, rounding it above would need a steeper climb or dive;
//! the base is then the floor alone (the lowest smooth profile over the terrain). Failing both,
//! the same two bases are tried within the search's own tolerances (chord rise less
//! `CHORD_TOLERANCE_M`, slopes 0.01° wider; see [`smooth_route`]).
//!
//! The set of profiles with `D² ≥ −k_down` and chord slopes in `[−tan dive, tan climb]` is closed
//! under pointwise **maximum** (at a sample where `max(u, v) = u`, the left chord slope can only
//! fall and the right one rise); the set with `D² ≤ k_up` is closed under the concave-hull-like
//! operation below. Hence two steps:
//!
//! 1. **Push-over caps.** For every sample `q` a *kernel* `K_q`: through `(s_q, L_q)` with slope
//!    `p_q` (the mean slope of `L` over one cap width centred on `s_q`, clamped to the limits;
//!    see below), curving down at
//!    exactly `k_down` (`K_q = L_q + p t − k_down t²/2`) until its slope reaches the climb limit
//!    to the left or the dive limit to the right, then straight. Each kernel is C¹ with `z'' ∈
//!    {0, −k_down}`, so its divided differences satisfy `D² ≥ −k_down` and its chord slopes are
//!    within the limits on any samples. `U = max_q K_q` then has both properties (closure under
//!    max) and `U ≥ L` (since `K_q(s_q) = L_q`). On a straight stretch of `L` the kernels are
//!    tangent to it and `U = L`; over a crest where `L` turns by `Δ` in slope, `U` lies above the
//!    corner by at most `Δ²/(8·k_down)` (5.7 m for the default +12° → −15° at 30 m/s): the
//!    kernel at the corner has the mean slope and rises `(Δ/2)²/(2·k_down)` above either arm,
//!    and a kernel at distance `d` before the corner (slope `p_l − Δ(1/2 − d/w)`, `w` the cap
//!    width `(tan climb + tan dive)/k_down ≥ Δ/k_down`) rises above the far arm by
//!    `Δ²(1/2 + d/w)²/(2·k_down) − Δ·d`, which falls with `d`. (Where the far arm is a climb or
//!    dive at the limit, that rise persists along it: a route that is higher over a crest stays
//!    higher down a descent at the maximum dive angle.) A push-over
//!    arc placed *over* the crest, never the fillet inscribed below the corner, which would cut
//!    into the terrain the corner was resting on. `p_q` is moved within the limits (bisection;
//!    `K_q` at the start falls as `p_q` rises, at the goal it rises) where the kernel would
//!    otherwise pass above a pinned endpoint; when no slope works the route's endpoints cannot
//!    be kept ([`SmoothError::Endpoint`]).
//! 2. **Pull-up bridges.** `Z` = the least function ≥ `U` with `D² ≤ k_up`: the upper concave
//!    hull of `w_i = U_i − k_up·s_i²/2` plus `k_up·s²/2` back (a monotone-chain hull whose test
//!    is written with local differences). Between hull vertices `u < v` the profile is the
//!    parabola `Z = U_u + θ(U_v − U_u) − k_up·θ(1 − θ)(s_v − s_u)²/2` (a pull-up arc over a
//!    valley corner, `D² = k_up`); at vertices `Z = U`. Proof of the limits: `D²Z ≤ k_up` as the
//!    hull is concave; at a vertex `i` the hull is ≥ `w` at the neighbours and equal at `i`, so
//!    `D²Z_i ≥ D²U_i ≥ −k_down`, and inside a bridge `D²Z = k_up ≥ 0`; on a bridge `[u, v]` the
//!    slopes increase, starting at ≥ `U`'s slope at `u` (`Z ≥ U` after `u`, equal at `u`) and
//!    ending at ≤ `U`'s slope at `v`: within the limits. The first and last samples are always
//!    vertices, so the pinned endpoints stay pinned; `Z ≥ U ≥ L ≥ floor` keeps the clearance.
//!
//! Valley corners cost nothing in clearance (the pull-up arc lies above the `V`), crests are
//! rounded above. Work is `O(n·w)` with `w` the samples under one cap (`(tan climb + tan dive) /
//! k_down`, 88 m at the defaults).
//!
//! # Where it runs
//! At the end of every planner with the default objective ([`smooth_route`]: Hybrid A* after its
//! optimiser, the 2D planners' [`super::profile::route_from_path`], the optimiser wrapper), and
//! on the joined route of a multi-leg mission ([`crate::mission::legs::plan_through`]), so the
//! joints between legs are smoothed too. The paper objective ([`super::ObjectiveKind::Paper`])
//! is reproduced as published: not smoothed (its instantaneous pitch changes are reported by the
//! checker). When the smoother cannot keep the endpoints even over the floor alone at those
//! tolerances (the planned profile itself climbs or dives beyond the limits next to an endpoint,
//! as a 2D planner's path may), everything is smoothed with the ends free, the endpoint
//! altitudes are put back, and the checker reports the violation there (with a note). Under
//! `--avoid-detection`, when the arcs would rise into a threat's view, the route is returned
//! unchanged (the constraint wins over the load factor, which the checker reports).

use super::collision::{CHORD_TOLERANCE_M, chord_excess};
use super::{Aircraft, ObjectiveKind, Problem, Route, RouteSample};
use crate::plan::aircraft::G;
use crate::progress::Progress;
use crate::terrain::Terrain;

/// Horizontal distance (m) under which consecutive samples count as one point.
const DUPLICATE_M: f64 = 1e-6;
/// Slack (m) when testing whether a kernel passes above a pinned endpoint.
const PIN_SLACK_M: f64 = 1e-9;

/// Slope slack (degrees) of the last attempt to keep pinned endpoints: above the search's arc
/// chords' excess over the limit (~0.002°), far below the checker's
/// [`crate::metrics::ANGLE_TOLERANCE_DEG`] (0.05°).
const PIN_ANGLE_SLACK_DEG: f64 = 0.01;

/// The limits the smoother keeps, in the `(s, z)` plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VerticalLimits {
    /// Largest chord slope, tan(max climb).
    pub tan_climb: f64,
    /// Largest descending chord slope (positive), tan(max dive).
    pub tan_dive: f64,
    /// Largest `z''` (1/m) pulling up: `(max_pullup_g − 1)·g/V²`.
    pub k_up: f64,
    /// Largest `−z''` (1/m) pushing over: `(max_pushover_g − (1 − cos γ_max))·g/V²`.
    pub k_down: f64,
}

impl VerticalLimits {
    /// The conservative limits of an aircraft (see the module docs). The aircraft should be
    /// valid ([`Aircraft::validate`] guarantees `k_up, k_down > 0`).
    pub fn of(a: &Aircraft) -> Self {
        let v2 = a.airspeed_mps * a.airspeed_mps;
        let gamma_max = a.max_climb_rad().max(a.max_dive_rad());
        Self {
            tan_climb: a.max_climb_rad().tan(),
            tan_dive: a.max_dive_rad().tan(),
            k_up: (a.max_pullup_g - 1.0) * G / v2,
            k_down: (a.max_pushover_g - (1.0 - gamma_max.cos())) * G / v2,
        }
    }
}

/// Why a profile could not be smoothed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SmoothError {
    /// Bad input: lengths differ, distances not increasing, a value not finite, limits not
    /// positive.
    #[error("cannot smooth the profile: {0}")]
    Input(&'static str),
    /// No kernel slope keeps the pinned endpoints: the base profile itself climbs or dives
    /// beyond the limits next to an endpoint.
    #[error(
        "the altitude profile cannot meet the load-factor limits and keep the start and goal \
         altitudes (the base profile is steeper than the limits next to sample {0})"
    )]
    Endpoint(usize),
}

/// One push-over kernel: through `(s0, z0)` with slope `p`, curvature `−c`, straight beyond the
/// points where its slope reaches `a` (left) or `−b` (right).
#[derive(Debug, Clone, Copy)]
struct Kernel {
    s0: f64,
    z0: f64,
    p: f64,
    c: f64,
    a: f64,
    b: f64,
}

impl Kernel {
    /// Distance to the right where the slope reaches `−b`.
    fn t_right(&self) -> f64 {
        ((self.p + self.b) / self.c).max(0.0)
    }
    /// Distance to the left where the slope reaches `a`.
    fn t_left(&self) -> f64 {
        ((self.a - self.p) / self.c).max(0.0)
    }
    fn at(&self, s: f64) -> f64 {
        let t = s - self.s0;
        if t >= 0.0 {
            let tr = self.t_right();
            if t <= tr {
                self.z0 + self.p * t - 0.5 * self.c * t * t
            } else {
                self.z0 + self.p * tr - 0.5 * self.c * tr * tr - self.b * (t - tr)
            }
        } else {
            let u = -t;
            let tl = self.t_left();
            if u <= tl {
                self.z0 - self.p * u - 0.5 * self.c * u * u
            } else {
                self.z0 - self.p * tl - 0.5 * self.c * tl * tl - self.a * (u - tl)
            }
        }
    }
}

/// The smoothed profile over `s` (strictly increasing horizontal distances, m) from the base
/// `base` (m), with `z[0] = base[0]` and `z[n−1] = base[n−1]` pinned: `z ≥ base`, chord slopes
/// within `[−tan_dive, tan_climb]`, discrete second derivatives within `[−k_down, k_up]` (see
/// the module docs for the construction and its proof).
pub fn smooth_profile(
    s: &[f64],
    base: &[f64],
    lim: &VerticalLimits,
) -> Result<Vec<f64>, SmoothError> {
    smooth_profile_pinned(s, base, lim, true)
}

/// [`smooth_profile`]; with `pinned` false the two ends are lower bounds like every other
/// sample (the profile may start and end higher), and no [`SmoothError::Endpoint`] occurs.
pub fn smooth_profile_pinned(
    s: &[f64],
    base: &[f64],
    lim: &VerticalLimits,
    pinned: bool,
) -> Result<Vec<f64>, SmoothError> {
    let n = s.len();
    if base.len() != n {
        return Err(SmoothError::Input(
            "distances and altitudes differ in length",
        ));
    }
    if s.iter().chain(base).any(|v| !v.is_finite()) {
        return Err(SmoothError::Input("a distance or altitude is not finite"));
    }
    if s.windows(2).any(|w| w[1] <= w[0]) {
        return Err(SmoothError::Input("distances must increase strictly"));
    }
    let ok = |v: f64| v.is_finite() && v > 0.0;
    if !(ok(lim.tan_climb) && ok(lim.tan_dive) && ok(lim.k_up) && ok(lim.k_down)) {
        return Err(SmoothError::Input("limits must be positive"));
    }
    if n <= 2 {
        return Ok(base.to_vec());
    }
    let (a, b, c) = (lim.tan_climb, lim.tan_dive, lim.k_down);
    let (z_first, z_last) = (base[0], base[n - 1]);
    // The base at any distance (linear between samples, clamped to the ends).
    let at = |x: f64| -> f64 {
        let k = s.partition_point(|&v| v <= x);
        if k == 0 {
            base[0]
        } else if k >= n {
            base[n - 1]
        } else {
            let t = (x - s[k - 1]) / (s[k] - s[k - 1]);
            base[k - 1] + t * (base[k] - base[k - 1])
        }
    };
    // Kernel slopes: the base's mean slope over one cap width centred on the sample (clipped
    // to the route). At a corner this is the mean of the two slopes, the cap that rises least
    // above the corner (Δ²/(8·k_down)); on a straight stretch, its slope (no rise at all).
    let half = 0.5 * (a + b) / c;
    let slope = |q: usize| -> f64 {
        let (x0, x1) = ((s[q] - half).max(s[0]), (s[q] + half).min(s[n - 1]));
        (at(x1) - at(x0)) / (x1 - x0)
    };

    // Step 1: U = max of push-over kernels.
    let mut u = base.to_vec();
    let mut right_tail = vec![f64::NEG_INFINITY; n]; // value + b·s, applies from index on
    let mut left_tail = vec![f64::NEG_INFINITY; n]; // value − a·s, applies up to index
    for q in 0..n {
        let p_nominal = slope(q).clamp(-b, a);
        let mut k = Kernel {
            s0: s[q],
            z0: base[q],
            p: p_nominal,
            c,
            a,
            b,
        };
        if pinned {
            k.p =
                kernel_slope(k, s[0], z_first, s[n - 1], z_last).ok_or(SmoothError::Endpoint(q))?;
        }
        let (tl, tr) = (k.t_left(), k.t_right());
        // Cap samples: [s_q − tl, s_q + tr].
        let mut j = q;
        while j > 0 && s[j - 1] >= s[q] - tl {
            j -= 1;
            u[j] = u[j].max(k.at(s[j]));
        }
        if j > 0 {
            let e = s[q] - tl;
            left_tail[j - 1] = left_tail[j - 1].max(k.at(e) - a * e);
        }
        let mut j = q;
        while j + 1 < n && s[j + 1] <= s[q] + tr {
            j += 1;
            u[j] = u[j].max(k.at(s[j]));
        }
        if j + 1 < n {
            let e = s[q] + tr;
            right_tail[j + 1] = right_tail[j + 1].max(k.at(e) + b * e);
        }
    }
    let mut run = f64::NEG_INFINITY;
    for i in 0..n {
        run = run.max(right_tail[i]);
        if run > f64::NEG_INFINITY {
            u[i] = u[i].max(run - b * s[i]);
        }
    }
    let mut run = f64::NEG_INFINITY;
    for i in (0..n).rev() {
        run = run.max(left_tail[i]);
        if run > f64::NEG_INFINITY {
            u[i] = u[i].max(run + a * s[i]);
        }
    }
    if pinned {
        // The endpoints stay pinned (kernel slopes were chosen for it; rounding below the slack).
        if u[0] > z_first + 1e-6 {
            return Err(SmoothError::Endpoint(0));
        }
        if u[n - 1] > z_last + 1e-6 {
            return Err(SmoothError::Endpoint(n - 1));
        }
        u[0] = z_first;
        u[n - 1] = z_last;
    }

    // Step 2: pull-up bridges (upper hull of U − k_up·s²/2).
    let k_up = lim.k_up;
    let bridge = |i: usize, j: usize, at: usize| -> f64 {
        let d = s[j] - s[i];
        let th = (s[at] - s[i]) / d;
        u[i] + th * (u[j] - u[i]) - 0.5 * k_up * th * (1.0 - th) * d * d
    };
    let mut hull: Vec<usize> = Vec::with_capacity(n);
    for j in 0..n {
        while hull.len() >= 2 {
            let v = hull[hull.len() - 1];
            let i = hull[hull.len() - 2];
            if bridge(i, j, v) >= u[v] {
                hull.pop();
            } else {
                break;
            }
        }
        hull.push(j);
    }
    let mut z = u.clone();
    for w in hull.windows(2) {
        for at in w[0] + 1..w[1] {
            z[at] = bridge(w[0], w[1], at).max(u[at]);
        }
    }
    Ok(z)
}

/// A kernel slope in `[−b, a]`, as close to `k.p` as possible, such that the kernel passes at or
/// below both pinned endpoints; `None` when none does.
fn kernel_slope(k: Kernel, s_first: f64, z_first: f64, s_last: f64, z_last: f64) -> Option<f64> {
    let with = |p: f64| Kernel { p, ..k };
    let first_ok = |p: f64| with(p).at(s_first) <= z_first + PIN_SLACK_M;
    let last_ok = |p: f64| with(p).at(s_last) <= z_last + PIN_SLACK_M;
    // K(s_first) falls as p rises; K(s_last) rises with p.
    let mut p = k.p;
    if !first_ok(p) {
        if !first_ok(k.a) {
            return None;
        }
        let (mut lo, mut hi) = (p, k.a);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if first_ok(mid) { hi = mid } else { lo = mid }
        }
        p = hi;
    }
    if !last_ok(p) {
        if !last_ok(-k.b) {
            return None;
        }
        let (mut lo, mut hi) = (-k.b, p);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if last_ok(mid) { lo = mid } else { hi = mid }
        }
        p = lo;
    }
    (first_ok(p) && last_ok(p)).then_some(p)
}

/// The largest rise (≥ 0) of the surface `at` above the straight line from `g.0` at `p` to
/// `g.1` at `q`, sampled every `step` m; points where `at` has no value are skipped.
fn sampled_rise(
    p: (f64, f64),
    q: (f64, f64),
    g: (f64, f64),
    step: f64,
    at: impl Fn(f64, f64) -> Option<f64>,
) -> f64 {
    let d = (q.0 - p.0).hypot(q.1 - p.1);
    let m = ((d / step).ceil() as usize).max(1);
    let mut rise = 0.0f64;
    for i in 1..m {
        let t = i as f64 / m as f64;
        if let Some(z) = at(p.0 + t * (q.0 - p.0), p.1 + t * (q.1 - p.1)) {
            rise = rise.max(z - (g.0 + t * (g.1 - g.0)));
        }
    }
    rise
}

/// Floors (m) of the samples' horizontal points: terrain + `margin` + the terrain's largest rise
/// above the two adjacent chords, the larger of the workspace (exact chord excess) and the source
/// DEM (sampled every `step` m). `None` where a point or chord leaves valid terrain.
fn floors(terrain: &Terrain, xy: &[(f64, f64)], margin: f64) -> Option<Vec<f64>> {
    floors_with(terrain, xy, margin, 0.0)
}

/// [`floors`] with each chord's rise reduced by `tolerance` m (not below 0): the chords then keep
/// the margin less `tolerance`.
fn floors_with(
    terrain: &Terrain,
    xy: &[(f64, f64)],
    margin: f64,
    tolerance: f64,
) -> Option<Vec<f64>> {
    let n = xy.len();
    let source = terrain.source();
    let step = source.map_or(terrain.cell_size(), |s| {
        s.spacing_m().min(terrain.cell_size())
    }) / 4.0;
    let mut ws_excess = vec![0.0f64; n + 1];
    let mut src_excess = vec![0.0f64; n + 1];
    let mut src_g = vec![f64::NEG_INFINITY; n];
    if let Some(src) = source {
        for (k, p) in xy.iter().enumerate() {
            if let Some(g) = src.elevation_at(p.0, p.1) {
                src_g[k] = g;
            }
        }
    }
    for k in 1..n {
        ws_excess[k] = match chord_excess(terrain, xy[k - 1], xy[k]) {
            Some(e) => e.max(0.0),
            // Both ends valid but the chord grazes a bilinear cell with a no-fly corner (a
            // route skirting a no-fly zone: the samples are outside it, the cell corner
            // inside): the rise over the valid part of the chord, sampled every `step` m (the
            // no-fly cells' own terrain is in the source DEM's rise below when there is one).
            None => {
                let (p, q) = (xy[k - 1], xy[k]);
                let g = (
                    terrain.elevation_at(p.0, p.1)?,
                    terrain.elevation_at(q.0, q.1)?,
                );
                sampled_rise(p, q, g, step, |x, y| terrain.elevation_at(x, y))
            }
        };
        if let Some(src) = source {
            let g = (src_g[k - 1], src_g[k]);
            if g.0.is_finite() && g.1.is_finite() {
                src_excess[k] =
                    sampled_rise(xy[k - 1], xy[k], g, step, |x, y| src.elevation_at(x, y));
            }
        }
    }
    let mut f = Vec::with_capacity(n);
    for (k, &(x, y)) in xy.iter().enumerate() {
        let g = terrain.elevation_at(x, y)?;
        let ws = g + margin + (ws_excess[k].max(ws_excess[k + 1]) - tolerance).max(0.0);
        let src = src_g[k] + margin + (src_excess[k].max(src_excess[k + 1]) - tolerance).max(0.0);
        f.push(ws.max(src));
    }
    Some(f)
}

/// What [`smooth_route`] did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SmoothReport {
    /// True when the profile was replaced by the smoothed one.
    pub smoothed: bool,
    /// Largest rise of a sample above the input profile (m).
    pub max_raise_m: f64,
    /// True when the profile could not be built to the load-factor limits and a violation
    /// was left for the checker to report (the route leaves valid terrain, the planned
    /// profile breaks a limit next to a pinned endpoint, or the arcs would be seen under
    /// `--avoid-detection`). Planners use it to try another route.
    pub violation_left: bool,
}

/// The route with its altitude profile smoothed under the aircraft's load-factor limits (see
/// the module docs); the horizontal path, headings and the planner's statistics are kept,
/// pitch, AGL and waypoint altitudes follow the new profile (waypoints are added where an
/// altitude step would exceed h_max). Returned unchanged (with a note to `progress`) for the
/// paper objective, when the route leaves valid terrain, when the endpoints cannot be kept, or
/// when the smoothed route would be seen by a threat that must not see it.
pub fn smooth_route(
    problem: &Problem<'_>,
    route: &Route,
    progress: &mut dyn Progress,
) -> (Route, SmoothReport) {
    let unchanged = (route.clone(), SmoothReport::default());
    // Unchanged, with the violation left for the checker.
    let left = |route: &Route| {
        (
            route.clone(),
            SmoothReport {
                violation_left: true,
                ..SmoothReport::default()
            },
        )
    };
    if problem.objective == ObjectiveKind::Paper || route.samples.len() < 3 {
        return unchanged;
    }
    let a = &problem.aircraft;
    if a.validate().is_err() {
        return unchanged;
    }
    // Unique horizontal points (duplicates take the altitude of their first copy).
    let mut rep: Vec<usize> = Vec::with_capacity(route.samples.len());
    let mut uniq: Vec<usize> = Vec::with_capacity(route.samples.len());
    let mut s_u: Vec<f64> = Vec::new();
    let mut acc = 0.0;
    for (i, p) in route.samples.iter().enumerate() {
        if let Some(&last) = uniq.last() {
            let q: &RouteSample = &route.samples[last];
            let d = (p.x - q.x).hypot(p.y - q.y);
            if d <= DUPLICATE_M {
                rep.push(uniq.len() - 1);
                continue;
            }
            acc += d;
        }
        uniq.push(i);
        s_u.push(acc);
        rep.push(uniq.len() - 1);
    }
    if uniq.len() < 3 {
        return unchanged;
    }
    let xy: Vec<(f64, f64)> = uniq
        .iter()
        .map(|&i| (route.samples[i].x, route.samples[i].y))
        .collect();
    let Some(floor) = floors(problem.terrain, &xy, a.safety_margin_m) else {
        progress.note(&format!(
            "{}: the route leaves valid terrain; its altitude profile is not smoothed",
            route.planner
        ));
        return left(route);
    };
    let m = uniq.len();
    let base: Vec<f64> = uniq
        .iter()
        .enumerate()
        .map(|(k, &i)| {
            let z = route.samples[i].z;
            if k == 0 || k == m - 1 {
                z
            } else {
                z.max(floor[k])
            }
        })
        .collect();
    // The last unique point stands for the route's last sample (its goal altitude).
    let mut base = base;
    base[m - 1] = route.samples[route.samples.len() - 1].z;
    let lim = VerticalLimits::of(a);
    // Above the planned profile; failing that (a crest between climbs and dives at the limits
    // all the way to the pinned ends leaves no room above), above the terrain floor alone.
    let by_floor = || {
        let mut f = floor.clone();
        f[0] = base[0];
        f[m - 1] = base[m - 1];
        smooth_profile(&s_u, &f, &lim)
    };
    // Failing both, the search's own tolerances: its chords may dip up to CHORD_TOLERANCE_M
    // into the margin, and its sampled arcs climb or dive a few thousandths of a degree beyond
    // the limit (a chord is shorter than its arc). A start or goal pinned on terrain + margin
    // where the terrain rises at the climb limit leaves no room for the exact floors and
    // slopes; these tolerances are within the checker's (CLEARANCE_TOLERANCE_M,
    // ANGLE_TOLERANCE_DEG), which judges the result. Above the planned profile first, then,
    // like `by_floor` at the exact limits, above the (tolerant) floor alone: a profile that
    // already dives at the widened limit all the way into the pinned goal (this smoother's own
    // output there) leaves no room above a crest before it, and only the floor alone lets the
    // push-over arc pass below the crest (docs/DECISIONS.md, "The smoother's tolerant floor").
    let tolerant = |e| {
        let widen = |t: f64| (t.atan() + PIN_ANGLE_SLACK_DEG.to_radians()).tan();
        let lim = VerticalLimits {
            tan_climb: widen(lim.tan_climb),
            tan_dive: widen(lim.tan_dive),
            ..lim
        };
        let Some(ft) = floors_with(problem.terrain, &xy, a.safety_margin_m, CHORD_TOLERANCE_M)
        else {
            return Err(e);
        };
        let mut bt = base.clone();
        for k in 1..m - 1 {
            bt[k] = route.samples[uniq[k]].z.max(ft[k]);
        }
        smooth_profile(&s_u, &bt, &lim).or_else(|_| {
            let mut f = ft;
            f[0] = base[0];
            f[m - 1] = base[m - 1];
            smooth_profile(&s_u, &f, &lim)
        })
    };
    let mut violation_left = false;
    let z = match smooth_profile(&s_u, &base, &lim)
        .or_else(|_| by_floor())
        .or_else(tolerant)
    {
        Ok(z) => z,
        Err(e) => {
            // The planned profile itself breaks the climb or dive limit next to an endpoint
            // (a 2D planner's path into a goal below a ridge): smooth everything else, keep
            // the endpoint altitudes, and leave that violation to the checker.
            violation_left = true;
            let Ok(mut z) = smooth_profile_pinned(&s_u, &base, &lim, false) else {
                return left(route);
            };
            z[0] = base[0];
            z[m - 1] = base[m - 1];
            progress.note(&format!(
                "{}: {e}; the rest of the profile is smoothed, the endpoint altitudes are \
                 kept and the checker reports the violation there",
                route.planner
            ));
            z
        }
    };
    let mut out = route.clone();
    let mut report = SmoothReport {
        smoothed: true,
        max_raise_m: 0.0,
        violation_left,
    };
    let n = out.samples.len();
    for i in 0..n {
        let zi = z[rep[i]];
        report.max_raise_m = report.max_raise_m.max(zi - route.samples[i].z);
        let smp = &mut out.samples[i];
        smp.z = zi;
        smp.agl = zi - smp.terrain;
    }
    out.samples[n - 1].z = route.samples[n - 1].z;
    out.samples[n - 1].agl = out.samples[n - 1].z - out.samples[n - 1].terrain;
    for i in 0..n {
        let (j0, j1) = if i + 1 < n { (i, i + 1) } else { (i - 1, i) };
        let (p, q) = (&out.samples[j0], &out.samples[j1]);
        let ds = (q.x - p.x).hypot(q.y - p.y);
        let pitch = if ds > DUPLICATE_M {
            (q.z - p.z).atan2(ds)
        } else {
            out.samples[i].pitch
        };
        out.samples[i].pitch = pitch;
    }
    out.waypoints = waypoints_on(&out.samples, &route.waypoints, a.max_altitude_step_m);
    if problem.terrain.bands().is_some() {
        // The arcs may rise into the band of a zone with a floor (or the floor-only fallback
        // sink into one with a ceiling): the zone wins, the load factor is left for the
        // checker to report.
        // The margin itself (the planners kept the smoothing allowance on top of it).
        let c = super::collision::Clearance {
            band_extra_m: 0.0,
            ..super::collision::Clearance::of(a)
        };
        let pts =
            |r: &Route| -> Vec<[f64; 3]> { r.samples.iter().map(|p| [p.x, p.y, p.z]).collect() };
        let t = problem.terrain;
        if c.check_band_polyline(t, &pts(&out)).is_err()
            && c.check_band_polyline(t, &pts(route)).is_ok()
        {
            progress.note(&format!(
                "{}: the transition arcs would enter the altitude band of a no-fly zone; the \
                 profile is left as planned and the checker reports the load factor",
                route.planner
            ));
            return left(route);
        }
    }
    if super::optimize::seen_when_forbidden(&out, problem)
        && !super::optimize::seen_when_forbidden(route, problem)
    {
        // Raised into a threat's view under --avoid-detection: the constraint wins, the load
        // factor is left for the checker to report.
        progress.note(&format!(
            "{}: the transition arcs would be seen by a threat (--avoid-detection); the \
             profile is left as planned and the checker reports the load factor",
            route.planner
        ));
        return left(route);
    }
    (out, report)
}

/// The planner's waypoints moved onto the new profile (each to the first sample at its
/// horizontal position, else the nearest sample, in order), with samples inserted where consecutive waypoints would
/// differ in altitude by more than `h_max`.
fn waypoints_on(samples: &[RouteSample], old: &[[f64; 3]], h_max: f64) -> Vec<[f64; 3]> {
    let mut idx: Vec<usize> = Vec::with_capacity(old.len());
    let mut from = 0usize;
    for w in old {
        let d = |k: usize| (samples[k].x - w[0]).hypot(samples[k].y - w[1]);
        // The first sample at the waypoint, else the nearest one from here on.
        let k = (from..samples.len())
            .find(|&k| d(k) < 1e-6)
            .or_else(|| (from..samples.len()).min_by(|&a, &b| d(a).total_cmp(&d(b))));
        if let Some(k) = k {
            idx.push(k);
            from = k;
        }
    }
    if idx.first() != Some(&0) {
        idx.insert(0, 0);
    }
    if idx.last() != Some(&(samples.len() - 1)) {
        idx.push(samples.len() - 1);
    }
    let mut out_idx = vec![idx[0]];
    for &k in &idx[1..] {
        let mut last = *out_idx.last().expect("non-empty");
        for j in last + 1..=k {
            if (samples[j].z - samples[last].z).abs() > h_max + 1e-9 && j - 1 > last {
                out_idx.push(j - 1);
                last = j - 1;
            }
        }
        if k != last {
            out_idx.push(k);
        }
    }
    out_idx
        .iter()
        .map(|&k| [samples[k].x, samples[k].y, samples[k].z])
        .collect()
}

/// The vertical load factor along sample points: for each interior sample, `n = cos γ̄ + V²κ/g`
/// with `κ = (γ_{i+1} − γ_i) / l̄` the change of the chords' flight-path angles over the mean of
/// their 3D lengths and `γ̄` their mean; samples closer than `min_gap_m` horizontally are merged.
/// Returns `(largest n, smallest n)`, `(1, 1)` for fewer than two chords.
pub fn load_factor_range(
    points: &[(f64, f64, f64)],
    airspeed_mps: f64,
    min_gap_m: f64,
) -> (f64, f64) {
    load_factor_range_by(points, |_| airspeed_mps, min_gap_m)
}

/// [`load_factor_range`] with an airspeed per chord: `airspeed_of(i)` is the airspeed (m/s) of
/// the chord ending at point `i` (`i ≥ 1`). A merged chord takes the largest airspeed of the
/// chords it merges, and each pair of consecutive chords is judged at the larger of their two
/// airspeeds: the load factor's departure from `cos γ̄` grows with V², so at a change of
/// airspeed the faster side's value bounds both the pull-up and the push-over.
pub fn load_factor_range_by(
    points: &[(f64, f64, f64)],
    airspeed_of: impl Fn(usize) -> f64,
    min_gap_m: f64,
) -> (f64, f64) {
    // (horizontal length, dz, airspeed) of each kept chord.
    let mut chords: Vec<(f64, f64, f64)> = Vec::with_capacity(points.len());
    let mut last = match points.first() {
        Some(&p) => p,
        None => return (1.0, 1.0),
    };
    let mut v_max = 0.0f64;
    for (i, &p) in points.iter().enumerate().skip(1) {
        v_max = v_max.max(airspeed_of(i));
        let d = (p.0 - last.0).hypot(p.1 - last.1);
        if d <= min_gap_m {
            continue;
        }
        chords.push((d, p.2 - last.2, v_max));
        v_max = 0.0;
        last = p;
    }
    let (mut hi, mut lo) = (f64::NEG_INFINITY, f64::INFINITY);
    for w in chords.windows(2) {
        let (g0, g1) = (w[0].1.atan2(w[0].0), w[1].1.atan2(w[1].0));
        let l = 0.5 * (w[0].0.hypot(w[0].1) + w[1].0.hypot(w[1].1));
        let v = w[0].2.max(w[1].2);
        let v2g = v * v / G;
        let nf = (0.5 * (g0 + g1)).cos() + v2g * (g1 - g0) / l;
        hi = hi.max(nf);
        lo = lo.min(nf);
    }
    if hi == f64::NEG_INFINITY {
        // One chord (or none): straight flight at its angle.
        let c = chords.first().map_or(1.0, |c| c.1.atan2(c.0).cos());
        return (c, c);
    }
    (hi, lo)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn limits() -> VerticalLimits {
        VerticalLimits::of(&Aircraft::default())
    }

    /// Checks floor, slopes and discrete curvature of `z` over `s` (with slack `eps`).
    fn assert_feasible(s: &[f64], base: &[f64], z: &[f64], lim: &VerticalLimits, eps: f64) {
        let n = s.len();
        assert_eq!(z[0], base[0]);
        assert_eq!(z[n - 1], base[n - 1]);
        for i in 0..n {
            assert!(
                z[i] >= base[i] - eps,
                "floor at {i}: {} < {}",
                z[i],
                base[i]
            );
        }
        let m: Vec<f64> = (1..n)
            .map(|i| (z[i] - z[i - 1]) / (s[i] - s[i - 1]))
            .collect();
        for (i, &mi) in m.iter().enumerate() {
            assert!(
                mi <= lim.tan_climb + eps && mi >= -lim.tan_dive - eps,
                "slope {i}: {mi}"
            );
        }
        for i in 1..n - 1 {
            let h = 0.5 * (s[i + 1] - s[i - 1]);
            let d2 = (m[i] - m[i - 1]) / h;
            assert!(
                d2 <= lim.k_up * (1.0 + 1e-9) + eps,
                "pull-up at {i}: {d2} > {}",
                lim.k_up
            );
            assert!(
                d2 >= -lim.k_down * (1.0 + 1e-9) - eps,
                "push-over at {i}: {d2}"
            );
        }
    }

    #[test]
    fn a_chord_grazing_a_no_fly_corner_still_has_a_floor() {
        // Flat at 250 m, 10 m cells, one no-fly cell centred at (45, 45): the points whose
        // bilinear cell has it as a corner fill the square 35..55 m in x and y.
        let t = Terrain::from_fn(10, 10, 10.0, "hole", |x, y| {
            if (x - 45.0).abs() < 1.0 && (y - 45.0).abs() < 1.0 {
                f64::NAN
            } else {
                250.0
            }
        })
        .unwrap();
        // Both ends outside the square, the chord through its corner region.
        let (p, q) = ((33.0, 50.0), (50.0, 33.0));
        assert!(t.elevation_at(p.0, p.1).is_some() && t.elevation_at(q.0, q.1).is_some());
        assert!(t.elevation_at(41.5, 41.5).is_none());
        assert!(chord_excess(&t, p, q).is_none());
        // Before session 8 the route was then "off valid terrain" and left unsmoothed.
        assert_eq!(floors(&t, &[p, q], 50.0), Some(vec![300.0, 300.0]));
        // An end on no-fly terrain still has no floor.
        assert_eq!(floors(&t, &[p, (45.0, 45.0)], 50.0), None);
    }

    #[test]
    fn default_limits_are_the_documented_radii() {
        let a = Aircraft::default();
        // n in [0.5, 2] at 30 m/s: pull-up radius 91.8 m, push-over 183.5 m (level flight).
        assert!((a.airspeed_mps.powi(2) / ((a.max_pullup_g - 1.0) * G) - 91.77).abs() < 0.01);
        assert!((a.airspeed_mps.powi(2) / (a.max_pushover_g * G) - 183.55).abs() < 0.01);
        let l = limits();
        // The smoother's push-over curvature leaves room for cos(15°) on a dive.
        let want = (0.5 - (1.0 - 15f64.to_radians().cos())) * G / 900.0;
        assert!((l.k_down - want).abs() < 1e-12, "{}", l.k_down);
        assert!((l.k_up - G / 900.0).abs() < 1e-12);
    }

    #[test]
    fn kernel_is_a_tangent_cap_then_straight() {
        let k = Kernel {
            s0: 100.0,
            z0: 50.0,
            p: 0.0,
            c: 0.01,
            a: 0.2,
            b: 0.3,
        };
        assert_eq!(k.at(100.0), 50.0);
        // Parabolic cap: 50 - 0.005 t² until the slope reaches the limits.
        assert!((k.at(110.0) - 49.5).abs() < 1e-12);
        assert!((k.t_right() - 30.0).abs() < 1e-12 && (k.t_left() - 20.0).abs() < 1e-12);
        // Tangent continuation at slope -b / +a.
        assert!((k.at(130.0) - (50.0 - 4.5)).abs() < 1e-12);
        assert!((k.at(140.0) - (50.0 - 4.5 - 3.0)).abs() < 1e-12);
        assert!((k.at(70.0) - (50.0 - 2.0 - 2.0)).abs() < 1e-12);
    }

    #[test]
    fn instant_pitch_changes_become_arcs_above_the_corners() {
        // Level, +8° from s = 200 m, a crest at 600 m, -10° to a valley at 1000 m, +8° to
        // 1300 m, level: samples every 7.5 m.
        let lim = limits();
        let s: Vec<f64> = (0..=240).map(|i| i as f64 * 7.5).collect();
        let (up, down) = (8f64.to_radians().tan(), 10f64.to_radians().tan());
        let f = |x: f64| {
            let c = up * 400.0;
            let v = c - down * 400.0;
            if x <= 200.0 {
                0.0
            } else if x <= 600.0 {
                up * (x - 200.0)
            } else if x <= 1000.0 {
                c - down * (x - 600.0)
            } else if x <= 1300.0 {
                v + up * (x - 1000.0)
            } else {
                v + up * 300.0
            }
        };
        let base: Vec<f64> = s.iter().map(|&x| f(x)).collect();
        let z = smooth_profile(&s, &base, &lim).unwrap();
        assert_feasible(&s, &base, &z, &lim, 1e-9);
        // The crest is rounded above the corner by at most the symmetric cap's Δ²/(8 k_down).
        let delta = up + down;
        let sym = delta * delta / (8.0 * lim.k_down);
        // The arc passes through the crest point with the mean slope and lies above either arm
        // by at most the symmetric cap's Δ²/(8 k_down), reached Δ/(2 k_down) from the corner.
        let bulge = (60..100).map(|i| z[i] - base[i]).fold(0.0, f64::max);
        assert!(
            bulge > 0.8 * sym && bulge <= sym * (1.0 + 1e-9),
            "{bulge} vs {sym}"
        );
        let worst = z.iter().zip(&base).map(|(z, b)| z - b).fold(0.0, f64::max);
        assert!(worst <= sym * (1.0 + 1e-9), "{worst} vs {sym}");
        // Farther than a cap width from every corner, the profile is the base.
        for x in [100.0, 390.0, 795.0, 1150.0, 1600.0] {
            let i = (x / 7.5) as usize;
            assert!(
                (z[i] - base[i]).abs() < 1e-9,
                "{x}: {} vs {}",
                z[i],
                base[i]
            );
        }
        // The valley arcs lie above the V's (never below the base), the pull-up ones touching
        // both arms: the rise over the valley corner is at most Δ²/(8 k_up).
        // (Up to k_up·h² for the corner falling between samples h = 7.5 m apart.)
        let v = (125..140).map(|i| z[i] - base[i]).fold(0.0, f64::max);
        let want = delta * delta / (8.0 * lim.k_up);
        assert!(
            v > 0.5 * want && v <= want + lim.k_up * 7.5 * 7.5,
            "{v} vs {want}"
        );
    }

    #[test]
    fn a_crest_between_climbs_at_the_limits_is_rounded_on_the_free_side() {
        // A climb at the limit from the pinned start cannot be raised (it would have to start
        // higher): the whole rounding goes after the crest, where the route is free to dive.
        let lim = limits();
        let s: Vec<f64> = (0..=200).map(|i| i as f64 * 7.5).collect();
        let base: Vec<f64> = s
            .iter()
            .map(|&x| {
                if x <= 500.0 {
                    lim.tan_climb * x
                } else {
                    lim.tan_climb * 500.0
                }
            })
            .collect();
        let z = smooth_profile(&s, &base, &lim).unwrap();
        assert_feasible(&s, &base, &z, &lim, 1e-9);
        assert!(
            z.iter()
                .zip(&base)
                .take(67)
                .all(|(z, b)| (z - b).abs() < 1e-6)
        );
        // Levelling off from +12° at 0.5 g takes tan(12°)/k_down ≈ 42 m and rises by at most
        // tan²(12°)/(2·k_down) ≈ 4.5 m (less the climb left between the last sample and 500 m).
        let rise = z.iter().zip(&base).map(|(z, b)| z - b).fold(0.0, f64::max);
        let want = lim.tan_climb.powi(2) / (2.0 * lim.k_down);
        assert!(
            rise > 0.6 * want && rise <= want * (1.0 + 1e-9),
            "{rise} vs {want}"
        );
        // Back on the level after the arc.
        assert!(
            z[120..]
                .iter()
                .zip(&base[120..])
                .all(|(z, b)| (z - b).abs() < 1e-6)
        );
    }

    #[test]
    fn pinned_endpoints_that_cannot_be_kept_are_an_error() {
        let lim = limits();
        // The base climbs at 30° right after the start: no kernel slope keeps the start.
        let s = [0.0, 10.0, 20.0, 30.0];
        let base = [0.0, 5.77, 11.5, 11.5];
        assert!(matches!(
            smooth_profile(&s, &base, &lim),
            Err(SmoothError::Endpoint(_))
        ));
        assert!(matches!(
            smooth_profile(&[0.0, 0.0, 1.0], &[0.0; 3], &lim),
            Err(SmoothError::Input(_))
        ));
        assert!(matches!(
            smooth_profile(&[0.0, 1.0], &[0.0], &lim),
            Err(SmoothError::Input(_))
        ));
    }

    #[test]
    fn load_factor_of_a_circle_and_a_line() {
        // A pull-up on a circle of radius R: n = cos γ + V²/(gR).
        let r = 200.0;
        let pts: Vec<(f64, f64, f64)> = (0..=40)
            .map(|i| {
                let th = -0.3 + 0.6 * i as f64 / 40.0;
                (r * th.sin(), 0.0, r - r * th.cos())
            })
            .collect();
        let (hi, lo) = load_factor_range(&pts, 30.0, 1e-6);
        assert!((hi - (1.0 + 900.0 / (G * r))).abs() < 0.01, "{hi}");
        assert!(lo > (0.3f64).cos() + 900.0 / (G * r) - 0.01, "{lo}");
        let line: Vec<(f64, f64, f64)> =
            (0..10).map(|i| (i as f64 * 10.0, 0.0, i as f64)).collect();
        let (hi, lo) = load_factor_range(&line, 30.0, 1e-6);
        assert!((hi - lo).abs() < 1e-12 && (hi - (0.1f64).atan().cos()).abs() < 1e-12);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// On random profiles (random spacing, random bumps, slopes beyond the limits), the
        /// smoother keeps the floor, the slope and the curvature limits, and the pinned ends.
        #[test]
        fn smoother_keeps_floor_slope_and_curvature(
            steps in proptest::collection::vec(0.5f64..40.0, 3..120),
            bumps in proptest::collection::vec(-30.0f64..30.0, 120),
            speed in 15.0f64..80.0,
            pullup in 1.2f64..4.0,
            pushover in 0.2f64..1.5,
        ) {
            let a = Aircraft { airspeed_mps: speed, max_pullup_g: pullup, max_pushover_g: pushover, ..Aircraft::default() };
            let lim = VerticalLimits::of(&a);
            let mut s = vec![0.0];
            for d in &steps {
                s.push(s.last().unwrap() + d);
            }
            let n = s.len();
            // A base whose interior may be anything; the ends sit low enough to be reachable.
            let mut base: Vec<f64> = (0..n).map(|i| 100.0 + bumps[i % bumps.len()]).collect();
            base[0] = 500.0;
            base[n - 1] = 500.0;
            // Ends high above everything: always feasible.
            let z = smooth_profile(&s, &base, &lim).unwrap();
            assert_feasible(&s, &base, &z, &lim, 1e-7);
        }

        /// Profiles that are already smooth are not raised (beyond rounding).
        #[test]
        fn a_straight_profile_is_kept(
            steps in proptest::collection::vec(1.0f64..30.0, 3..60),
            slope in -0.2f64..0.2,
        ) {
            let lim = limits();
            let mut s = vec![0.0];
            for d in &steps {
                s.push(s.last().unwrap() + d);
            }
            let base: Vec<f64> = s.iter().map(|x| 100.0 + slope * x).collect();
            let z = smooth_profile(&s, &base, &lim).unwrap();
            for (zi, bi) in z.iter().zip(&base) {
                prop_assert!((zi - bi).abs() < 1e-9);
            }
        }
    }
}
