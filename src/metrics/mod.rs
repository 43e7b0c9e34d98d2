//! The paper's route metrics (Eq. 12–17) and an independent flyability checker.
//!
//! Both work from a [`Route`]'s dense samples alone (plus terrain, valleys and aircraft), never
//! from planner internals, so every planner is measured and checked the same way.
//!
//! - Average elevation is the mean flight altitude over the route **resampled every 10 m** of
//!   horizontal distance (not per waypoint, which would favour planners with dense waypoints).
//! - Valley deviation (Eq. 12–14) is the mean, over the same resampled points, of the exact
//!   distance to the nearest valley point.
//! - Turn radius is the circumradius of consecutive horizontal sample triples; clearance is
//!   checked along every segment at ≤ a quarter cell, against the workspace **and** against the
//!   source DEM on its own grid ([`crate::terrain::SourceDem`]: its own bilinear sampling and
//!   coordinate path, independent of the planner's view of the terrain). The safety margin must
//!   hold on both within [`CLEARANCE_TOLERANCE_M`]; the verdict and the report use the smaller.

pub mod hold;

use serde::Serialize;

use crate::plan::{Aircraft, Route};
use crate::terrain::Terrain;
use crate::valley::ValleyMap;

/// Spacing (m) at which routes are resampled for averaged metrics.
pub const RESAMPLE_M: f64 = 10.0;
/// Relative tolerance on the turn radius (numerical noise of sampled arcs).
pub const TURN_RADIUS_TOLERANCE: f64 = 0.01;
/// Tolerance (m) on clearance: chords between samples against bilinear terrain, on the
/// workspace and on the source DEM (the conservative workspace of
/// [`crate::terrain::envelope`] keeps the source residual well inside it).
pub const CLEARANCE_TOLERANCE_M: f64 = 0.5;
/// Tolerance (degrees) on climb and dive angles.
pub const ANGLE_TOLERANCE_DEG: f64 = 0.05;
/// Tolerance (g) on the vertical load factor (finite differences of the flight-path angle).
pub const LOAD_FACTOR_TOLERANCE_G: f64 = 0.02;
/// Samples closer than this (m, horizontally) are merged before the load factor and the turn
/// radius are computed from finite differences.
pub const MIN_DIFFERENCE_GAP_M: f64 = 0.5;

/// Route metrics, as reported in the comparison tables and GeoJSON properties.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Metrics {
    /// Mean flight altitude MSL over the route resampled every 10 m (m).
    pub avg_elevation_m: f64,
    /// Mean terrain elevation under the resampled route (m).
    pub mean_terrain_m: f64,
    /// Mean height above ground (m).
    pub mean_agl_m: f64,
    /// 3D path length (m).
    pub length_m: f64,
    /// Mean valley-point deviation (m), Eq. 12–14.
    pub valley_deviation_m: f64,
    /// Planning time (s), preprocessing excluded.
    pub plan_time_s: f64,
    /// Preprocessing time (s).
    pub preprocess_time_s: f64,
    /// Nodes expanded (iterations for sampling planners).
    pub expanded_nodes: usize,
    /// Flyability report.
    pub flyability: Flyability,
    /// Flight time (s): the 3D length flown at the aircraft's airspeed.
    pub flight_time_s: f64,
    /// The aircraft the route was checked against (the problem's): its turning radius and
    /// airspeed are the ones every export reports.
    pub aircraft: Aircraft,
}

/// The flyability checker's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Flyability {
    /// True when every limit holds within the stated tolerances.
    pub flyable: bool,
    /// Smallest clearance above terrain along the route (m); can be negative. The smaller of
    /// the clearance over the workspace and over the source DEM.
    pub min_clearance_m: f64,
    /// Smallest clearance above the source DEM, bilinear on its own grid (m); equal to the
    /// workspace clearance for a workspace that is its own source (synthetic terrain).
    pub min_source_clearance_m: f64,
    /// Smallest turn radius between consecutive samples (m); `f64::INFINITY` for straight routes.
    pub min_turn_radius_m: f64,
    /// Steepest climb (degrees).
    pub max_climb_deg: f64,
    /// Steepest dive (degrees, positive).
    pub max_dive_deg: f64,
    /// Largest altitude change between consecutive waypoints (m).
    pub max_altitude_step_m: f64,
    /// Largest vertical load factor reached (g, total: 1 in level flight), from the change of
    /// the flight-path angle γ between consecutive chords over their mean 3D length κ:
    /// n = cos γ + V²κ/g ([`crate::plan::vertical::load_factor_range`]).
    pub max_pullup_g: f64,
    /// Largest reduction of the load factor below 1 g reached pushing over (g, ≥ 0): 1 − the
    /// smallest n along the route.
    pub max_pushover_g: f64,
    /// True when some part of the route is off the map or over no-fly cells.
    pub leaves_map: bool,
    /// True when the route enters a no-fly zone of the workspace's airspace (exact polygon
    /// test, [`crate::mission::airspace::route_entry`]).
    pub enters_no_fly: bool,
    /// Highest altitude MSL along the route (m).
    pub max_altitude_msl_m: f64,
    /// The worst violation in words, if any.
    pub worst_violation: Option<&'static str>,
}

fn horiz(a: &crate::plan::RouteSample, b: &crate::plan::RouteSample) -> f64 {
    ((b.x - a.x).powi(2) + (b.y - a.y).powi(2)).sqrt()
}

/// Points `(x, y, z)` every `step` metres of horizontal distance along the samples (both ends
/// included).
pub fn resample(route: &Route, step: f64) -> Vec<[f64; 3]> {
    let s = &route.samples;
    let mut out = Vec::new();
    if s.is_empty() {
        return out;
    }
    out.push([s[0].x, s[0].y, s[0].z]);
    let mut next = step;
    let mut acc = 0.0;
    for w in s.windows(2) {
        let d = horiz(&w[0], &w[1]);
        while d > 0.0 && acc + d >= next {
            let t = (next - acc) / d;
            out.push([
                w[0].x + t * (w[1].x - w[0].x),
                w[0].y + t * (w[1].y - w[0].y),
                w[0].z + t * (w[1].z - w[0].z),
            ]);
            next += step;
        }
        acc += d;
    }
    let last = s[s.len() - 1];
    if out
        .last()
        .is_some_and(|p| (p[0] - last.x).hypot(p[1] - last.y) > 1e-9)
    {
        out.push([last.x, last.y, last.z]);
    }
    out
}

/// Circumradius of three points in the plane; infinite when collinear.
fn circumradius(a: (f64, f64), b: (f64, f64), c: (f64, f64)) -> f64 {
    let ab = (b.0 - a.0).hypot(b.1 - a.1);
    let bc = (c.0 - b.0).hypot(c.1 - b.1);
    let ca = (a.0 - c.0).hypot(a.1 - c.1);
    let cross = ((b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0)).abs();
    if cross < 1e-9 * ab.max(bc).max(ca).powi(2) {
        f64::INFINITY
    } else {
        ab * bc * ca / (2.0 * cross)
    }
}

/// Checks a route against the aircraft's limits, independently of the planner that made it.
pub fn check_flyability(route: &Route, terrain: &Terrain, aircraft: &Aircraft) -> Flyability {
    check_flyability_with(route, terrain, aircraft, true)
}

/// A stretch of a route flown at its own airspeed (a leg of a mission with per-leg airspeeds):
/// the chords ending at the samples after the previous stretch's `last_sample` up to this
/// one's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stretch {
    /// Index of the stretch's last sample.
    pub last_sample: usize,
    /// The airspeed flown (m/s).
    pub airspeed_mps: f64,
    /// The minimum turning radius at that airspeed (m).
    pub turn_radius_m: f64,
}

impl Stretch {
    /// The stretch ending at `last_sample` flown by `aircraft` (its airspeed and radius).
    pub fn of(last_sample: usize, aircraft: &Aircraft) -> Self {
        Self {
            last_sample,
            airspeed_mps: aircraft.airspeed_mps,
            turn_radius_m: aircraft.turn_radius_m(),
        }
    }
}

/// [`check_flyability`] of a route whose stretches are flown at their own airspeeds: the turn
/// radius and the vertical load factor (the limits that depend on the airspeed) are judged
/// with each stretch's airspeed and radius, a turn or a pitch change across a change of
/// airspeed with the larger of the two (conservative); every other limit is `aircraft`'s.
/// Chords after the last stretch use `aircraft`'s airspeed. With no stretches this is
/// [`check_flyability`].
pub fn check_flyability_stretches(
    route: &Route,
    terrain: &Terrain,
    aircraft: &Aircraft,
    stretches: &[Stretch],
) -> Flyability {
    check_core(route, terrain, aircraft, true, stretches)
}

/// [`check_flyability`], with the vertical load factor part of the verdict only when
/// `vertical_load` is true (it is always measured). The route optimiser judges its candidates
/// without it: their profile is smoothed under the load limits afterwards
/// ([`crate::plan::vertical`]) and the result checked in full.
pub fn check_flyability_with(
    route: &Route,
    terrain: &Terrain,
    aircraft: &Aircraft,
    vertical_load: bool,
) -> Flyability {
    check_core(route, terrain, aircraft, vertical_load, &[])
}

fn check_core(
    route: &Route,
    terrain: &Terrain,
    aircraft: &Aircraft,
    vertical_load: bool,
    stretches: &[Stretch],
) -> Flyability {
    let s = &route.samples;
    // The stretch of the chord ending at sample `i` (`stretches.len()` = the aircraft's).
    let stretch_of = |i: usize| stretches.partition_point(|st| st.last_sample < i);
    let radius_of = |k: usize| {
        stretches
            .get(k)
            .map_or(aircraft.turn_radius_m(), |st| st.turn_radius_m)
    };
    let speed_of = |i: usize| {
        stretches
            .get(stretch_of(i))
            .map_or(aircraft.airspeed_mps, |st| st.airspeed_mps)
    };
    let mut f = Flyability {
        flyable: true,
        min_clearance_m: f64::INFINITY,
        min_source_clearance_m: f64::INFINITY,
        min_turn_radius_m: f64::INFINITY,
        max_climb_deg: 0.0,
        max_dive_deg: 0.0,
        max_altitude_step_m: 0.0,
        max_pullup_g: 1.0,
        max_pushover_g: 0.0,
        leaves_map: false,
        enters_no_fly: false,
        max_altitude_msl_m: s.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max),
        worst_violation: None,
    };
    if s.is_empty() {
        f.flyable = false;
        f.worst_violation = Some("empty route");
        return f;
    }
    let source = terrain.source();
    let spacing = source.map_or(terrain.cell_size(), |src| {
        src.spacing_m().min(terrain.cell_size())
    });
    let step = spacing / 4.0;
    // Clearance along every chord (workspace and source DEM), and climb angles.
    let mut ws_clearance = f64::INFINITY;
    for w in s.windows(2) {
        let d = horiz(&w[0], &w[1]);
        let n = ((d / step).ceil() as usize).max(1);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let x = w[0].x + t * (w[1].x - w[0].x);
            let y = w[0].y + t * (w[1].y - w[0].y);
            let z = w[0].z + t * (w[1].z - w[0].z);
            match terrain.elevation_at(x, y) {
                Some(g) => ws_clearance = ws_clearance.min(z - g),
                None => f.leaves_map = true,
            }
            if let Some(g) = source.and_then(|src| src.elevation_at(x, y)) {
                f.min_source_clearance_m = f.min_source_clearance_m.min(z - g);
            }
        }
        if d > 1e-6 {
            let ang = (w[1].z - w[0].z).atan2(d).to_degrees();
            f.max_climb_deg = f.max_climb_deg.max(ang);
            f.max_dive_deg = f.max_dive_deg.max(-ang);
        }
    }
    // Turn radius from consecutive triples, skipping near-duplicate samples. Routes promise
    // samples at most half a cell apart; longer segments are split so that a sharp corner
    // between two long straight legs is seen as the corner it is.
    let max_gap = terrain.cell_size() / 2.0;
    // Each point with the sample index of the chord it ends (the first point: chord 1).
    let mut pts: Vec<(f64, f64)> = Vec::with_capacity(s.len());
    let mut chord: Vec<usize> = Vec::with_capacity(s.len());
    for (i, p) in s.iter().enumerate() {
        if let Some(&q) = pts.last() {
            let d = (p.x - q.0).hypot(p.y - q.1);
            if d <= MIN_DIFFERENCE_GAP_M {
                continue;
            }
            let n = (d / max_gap).ceil() as usize;
            for k in 1..n {
                let t = k as f64 / n as f64;
                pts.push((q.0 + t * (p.x - q.0), q.1 + t * (p.y - q.1)));
                chord.push(i);
            }
        }
        pts.push((p.x, p.y));
        chord.push(i.max(1));
    }
    // The radius a triple must keep: the largest of the stretches its chords belong to (one
    // radius without stretches).
    let mut radius_short = false;
    let r = aircraft.turn_radius_m();
    for (j, w) in pts.windows(3).enumerate() {
        let c = circumradius(w[0], w[1], w[2]);
        f.min_turn_radius_m = f.min_turn_radius_m.min(c);
        let need = if stretches.is_empty() {
            r
        } else {
            let last = s.len() - 1;
            let (k0, k1) = (
                stretch_of(chord[j]),
                stretch_of((chord[j + 2] + 1).min(last)),
            );
            (k0..=k1).map(radius_of).fold(0.0, f64::max)
        };
        if c < need * (1.0 - TURN_RADIUS_TOLERANCE) {
            radius_short = true;
        }
    }
    let xyz: Vec<(f64, f64, f64)> = s.iter().map(|p| (p.x, p.y, p.z)).collect();
    let (n_hi, n_lo) =
        crate::plan::vertical::load_factor_range_by(&xyz, speed_of, MIN_DIFFERENCE_GAP_M);
    f.max_pullup_g = n_hi;
    f.max_pushover_g = (1.0 - n_lo).max(0.0);
    if source.is_none() {
        f.min_source_clearance_m = ws_clearance;
    }
    f.min_clearance_m = ws_clearance.min(f.min_source_clearance_m);
    for w in route.waypoints.windows(2) {
        f.max_altitude_step_m = f.max_altitude_step_m.max((w[1][2] - w[0][2]).abs());
    }
    f.enters_no_fly = crate::mission::airspace::route_entry(route, terrain).is_some();
    let checks: [(bool, &'static str); 10] = [
        (f.enters_no_fly, "enters a no-fly zone"),
        (
            aircraft
                .max_msl_m
                .is_some_and(|c| f.max_altitude_msl_m > c + CLEARANCE_TOLERANCE_M),
            "above the maximum altitude MSL",
        ),
        (f.leaves_map, "leaves the map or crosses no-fly cells"),
        (
            f.min_clearance_m < aircraft.safety_margin_m - CLEARANCE_TOLERANCE_M,
            "clearance below the safety margin",
        ),
        (
            radius_short,
            "turns tighter than the minimum turning radius",
        ),
        (
            f.max_climb_deg > aircraft.max_climb_deg + ANGLE_TOLERANCE_DEG,
            "climbs steeper than the maximum climb angle",
        ),
        (
            f.max_dive_deg > aircraft.max_dive_deg + ANGLE_TOLERANCE_DEG,
            "dives steeper than the maximum dive angle",
        ),
        (
            vertical_load && f.max_pullup_g > aircraft.max_pullup_g + LOAD_FACTOR_TOLERANCE_G,
            "pulls up harder than the maximum pull-up load factor",
        ),
        (
            vertical_load && f.max_pushover_g > aircraft.max_pushover_g + LOAD_FACTOR_TOLERANCE_G,
            "pushes over harder than the maximum push-over load factor",
        ),
        (
            f.max_altitude_step_m > aircraft.max_altitude_step_m + 1e-6,
            "altitude change between waypoints exceeds h_max",
        ),
    ];
    for (bad, what) in checks {
        if bad {
            f.flyable = false;
            f.worst_violation.get_or_insert(what);
        }
    }
    f
}

/// Computes all metrics of a route.
pub fn evaluate(
    route: &Route,
    terrain: &Terrain,
    valleys: &ValleyMap,
    aircraft: &Aircraft,
) -> Metrics {
    let pts = resample(route, RESAMPLE_M);
    let n = pts.len().max(1) as f64;
    let mut z_sum = 0.0;
    let mut g_sum = 0.0;
    let mut g_n = 0usize;
    for p in &pts {
        z_sum += p[2];
        if let Some(g) = terrain.elevation_at(p[0], p[1]) {
            g_sum += g;
            g_n += 1;
        }
    }
    let length_m = route
        .samples
        .windows(2)
        .map(|w| {
            ((w[1].x - w[0].x).powi(2) + (w[1].y - w[0].y).powi(2) + (w[1].z - w[0].z).powi(2))
                .sqrt()
        })
        .sum();
    let mean_terrain = if g_n > 0 {
        g_sum / g_n as f64
    } else {
        f64::NAN
    };
    Metrics {
        avg_elevation_m: z_sum / n,
        mean_terrain_m: mean_terrain,
        mean_agl_m: z_sum / n - mean_terrain,
        length_m,
        valley_deviation_m: valleys.mean_deviation(pts.iter().map(|p| (p[0], p[1]))),
        plan_time_s: route.stats.plan_time_s,
        preprocess_time_s: route.stats.preprocess_time_s,
        expanded_nodes: route.stats.expanded,
        flyability: check_flyability(route, terrain, aircraft),
        flight_time_s: length_m / aircraft.airspeed_mps,
        aircraft: *aircraft,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use crate::plan::{RouteSample, SearchStats};

    fn route_from(points: &[(f64, f64, f64)], terrain: &Terrain) -> Route {
        let mut s = 0.0;
        let mut samples: Vec<RouteSample> = Vec::new();
        for (i, &(x, y, z)) in points.iter().enumerate() {
            if i > 0 {
                let p = points[i - 1];
                s += (x - p.0).hypot(y - p.1);
            }
            let g = terrain.elevation_at(x, y).unwrap_or(f64::NAN);
            samples.push(RouteSample {
                x,
                y,
                z,
                heading: 0.0,
                pitch: 0.0,
                terrain: g,
                agl: z - g,
                s,
            });
        }
        Route {
            planner: "test".into(),
            waypoints: points.iter().map(|p| [p.0, p.1, p.2]).collect(),
            samples,
            stats: SearchStats::default(),
        }
    }

    #[test]
    fn straight_level_route_metrics() {
        let t = Terrain::from_fn(100, 10, 10.0, "flat", |_, _| 100.0).unwrap();
        let vm = ValleyMap::from_mask(
            &t,
            Grid::from_fn(100, 10, |_, r| r == 5),
            Grid::new(100, 10, 0.0),
            "t",
        );
        let r = route_from(
            &[
                (5.0, 45.0, 200.0),
                (505.0, 45.0, 200.0),
                (995.0, 45.0, 200.0),
            ],
            &t,
        );
        let m = evaluate(&r, &t, &vm, &Aircraft::default());
        assert!((m.length_m - 990.0).abs() < 1e-9);
        assert!((m.avg_elevation_m - 200.0).abs() < 1e-9);
        assert!((m.mean_agl_m - 100.0).abs() < 1e-9);
        assert!(m.valley_deviation_m < 1e-9, "{}", m.valley_deviation_m);
        assert!(m.flyability.flyable, "{:?}", m.flyability);
    }

    #[test]
    fn checker_flags_each_violation() {
        let t = Terrain::from_fn(100, 100, 10.0, "flat", |_, _| 100.0).unwrap();
        let a = Aircraft::default();
        // Right-angle corner: turn radius violation.
        let r = route_from(
            &[
                (100.0, 100.0, 200.0),
                (300.0, 100.0, 200.0),
                (300.0, 300.0, 200.0),
            ],
            &t,
        );
        let f = check_flyability(&r, &t, &a);
        assert!(!f.flyable && f.min_turn_radius_m < 120.0);
        // Too low.
        let r = route_from(&[(100.0, 100.0, 120.0), (300.0, 100.0, 120.0)], &t);
        assert_eq!(
            check_flyability(&r, &t, &a).worst_violation,
            Some("clearance below the safety margin")
        );
        // Too steep.
        let r = route_from(&[(100.0, 100.0, 200.0), (200.0, 100.0, 250.0)], &t);
        assert!(!check_flyability(&r, &t, &a).flyable);
        // Off the map.
        let r = route_from(&[(100.0, 100.0, 200.0), (1200.0, 100.0, 200.0)], &t);
        assert!(check_flyability(&r, &t, &a).leaves_map);
    }

    #[test]
    fn an_instant_pitch_change_is_unflyable_and_its_smoothed_profile_flyable() {
        use crate::plan::vertical::{VerticalLimits, smooth_profile};
        let t = Terrain::from_fn(200, 20, 10.0, "flat", |_, _| 0.0).unwrap();
        let a = Aircraft::default();
        let (up, down) = (12f64.to_radians().tan(), 15f64.to_radians().tan());
        // Samples every 5 m along y = 100: level, +12° from 300 m to 800 m, then -15° at once
        // down to 1300 m, level again.
        let xs: Vec<f64> = (0..=360).map(|i| 5.0 + i as f64 * 5.0).collect();
        let z0 = 100.0;
        let zc = |x: f64| {
            let s = (x - 5.0).clamp(300.0, 1300.0) - 300.0;
            if s <= 500.0 {
                z0 + up * s
            } else {
                z0 + up * 500.0 - down * (s - 500.0)
            }
        };
        let pts: Vec<(f64, f64, f64)> = xs.iter().map(|&x| (x, 100.0, zc(x))).collect();
        let r = route_from(&pts, &t);
        let f = check_flyability(&r, &t, &a);
        assert!(!f.flyable, "{f:?}");
        // The corners into and out of the climb pull up first; the crest pushes over.
        assert_eq!(
            f.worst_violation,
            Some("pulls up harder than the maximum pull-up load factor")
        );
        let lenient = Aircraft {
            max_pullup_g: 20.0,
            ..a
        };
        assert_eq!(
            check_flyability(&r, &t, &lenient).worst_violation,
            Some("pushes over harder than the maximum push-over load factor")
        );
        // 27° of pitch over one 5 m sample: far beyond 0.5 g.
        assert!(f.max_pushover_g > 5.0, "{}", f.max_pushover_g);
        // The geometry-only verdict (as the optimiser uses it) accepts it.
        assert!(check_flyability_with(&r, &t, &a, false).flyable);
        // The smoothed profile is flyable, and never below the original.
        let s: Vec<f64> = xs.iter().map(|x| x - 5.0).collect();
        let base: Vec<f64> = pts.iter().map(|p| p.2).collect();
        let z = smooth_profile(&s, &base, &VerticalLimits::of(&a)).unwrap();
        let smooth: Vec<(f64, f64, f64)> =
            xs.iter().zip(&z).map(|(&x, &z)| (x, 100.0, z)).collect();
        let rs = route_from(&smooth, &t);
        let f = check_flyability(&rs, &t, &a);
        assert!(f.flyable, "{f:?}");
        assert!(f.max_pushover_g <= a.max_pushover_g + LOAD_FACTOR_TOLERANCE_G);
        assert!(
            f.max_pushover_g > 0.3,
            "the arc uses the limit: {}",
            f.max_pushover_g
        );
        assert!(z.iter().zip(&base).all(|(a, b)| a >= b));
        // A pull-up at a valley corner: -15° then +12° at once.
        let valley: Vec<(f64, f64, f64)> = xs
            .iter()
            .map(|&x| {
                let s = (x - 5.0).clamp(300.0, 1300.0) - 300.0;
                let z = if s <= 500.0 {
                    400.0 - down * s
                } else {
                    400.0 - down * 500.0 + up * (s - 500.0)
                };
                (x, 100.0, z)
            })
            .collect();
        let f = check_flyability(&route_from(&valley, &t), &t, &a);
        assert_eq!(
            f.worst_violation,
            Some("pulls up harder than the maximum pull-up load factor")
        );
        assert!(f.max_pullup_g > 5.0 && f.max_pushover_g > 3.0, "{f:?}");
    }

    #[test]
    fn stretches_judge_turns_and_pitch_changes_at_their_own_airspeed() {
        let t = Terrain::from_fn(200, 200, 10.0, "flat", |_, _| 0.0).unwrap();
        // The radius follows the airspeed (no fixed radius): 30 m/s → 120 m, 20 m/s → 53 m.
        let a = Aircraft::default();
        let slow = Aircraft {
            airspeed_mps: 20.0,
            ..a
        };
        assert!(slow.turn_radius_m() < 60.0 && a.turn_radius_m() > 115.0);
        // A straight, then a circle arc of 80 m radius (samples every 5 m), then a straight.
        let mut pts = vec![];
        for i in 0..41 {
            pts.push((200.0 + 5.0 * i as f64, 500.0, 100.0));
        }
        let (cx, cy, r) = (400.0, 580.0, 80.0);
        // Chords of 3.9 m: under the half cell at which the checker splits chords.
        for k in 1..64 {
            let th = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * k as f64 / 64.0;
            pts.push((cx + r * th.cos(), cy + r * th.sin(), 100.0));
        }
        for i in 0..40 {
            pts.push((400.0 - 5.0 * i as f64, 660.0, 100.0));
        }
        let route = route_from(&pts, &t);
        let n = route.samples.len();
        let whole = check_flyability(&route, &t, &a);
        assert_eq!(
            whole.worst_violation,
            Some("turns tighter than the minimum turning radius")
        );
        // The arc flown slowly: flyable; the slow stretch ending before the arc: not.
        let slow_arc = [Stretch::of(n - 1, &slow)];
        let f = check_flyability_stretches(&route, &t, &a, &slow_arc);
        assert!(f.flyable, "{f:?}");
        let slow_first = [Stretch::of(35, &slow), Stretch::of(n - 1, &a)];
        assert!(!check_flyability_stretches(&route, &t, &a, &slow_first).flyable);
        // The change of airspeed inside the arc: the faster radius judges the triples across it.
        let change_in_arc = [Stretch::of(70, &slow), Stretch::of(n - 1, &a)];
        assert!(!check_flyability_stretches(&route, &t, &a, &change_in_arc).flyable);
        // No stretches: the plain checker.
        assert_eq!(check_flyability_stretches(&route, &t, &a, &[]), whole);
        // The load factor grows with V²: a pitch change fine at 15 m/s pulls too hard at 40.
        let xs: Vec<(f64, f64, f64)> = (0..200)
            .map(|i| {
                let x = 100.0 + 5.0 * i as f64;
                let s = (x - 600.0).max(0.0);
                (x, 1000.0, 100.0 + 0.2 * s * s / 400.0_f64.max(s))
            })
            .collect();
        let r = route_from(&xs, &t);
        let slow15 = Aircraft {
            airspeed_mps: 15.0,
            ..a
        };
        let fast40 = Aircraft {
            airspeed_mps: 40.0,
            ..a
        };
        let m = r.samples.len() - 1;
        let f15 = check_flyability_stretches(&r, &t, &a, &[Stretch::of(m, &slow15)]);
        let f40 = check_flyability_stretches(&r, &t, &a, &[Stretch::of(m, &fast40)]);
        assert!(f40.max_pullup_g > f15.max_pullup_g, "{f15:?} {f40:?}");
        let (hi15, _) = crate::plan::vertical::load_factor_range(&xs, 15.0, MIN_DIFFERENCE_GAP_M);
        assert!((f15.max_pullup_g - hi15).abs() < 1e-12);
    }

    #[test]
    fn circumradius_of_a_circle() {
        let r = 120.0;
        let p = |a: f64| (r * a.cos(), r * a.sin());
        assert!((circumradius(p(0.0), p(0.1), p(0.2)) - r).abs() < 1e-6);
        assert!(circumradius((0.0, 0.0), (1.0, 0.0), (2.0, 0.0)).is_infinite());
    }
}
