//! Waypoint reduction with guarantees: a few mission waypoints whose fly-by path (see
//! [`super::flyby`]) stays within a tolerance of the planned route and keeps the clearance.
//!
//! # Why the waypoints are not a subset of the route's samples
//! A fly-by turn at radius R through the angle Δ starts R·tan(Δ/2) before its waypoint. For
//! waypoints *on* an arc of radius R (the planners' tightest turns) the two turns of a leg
//! need 2R·tan(Δ/2) but the chord between them is only 2R·sin(Δ/2): they never fit. The
//! reducer therefore places each turn's waypoint at the intersection of two lines tangent to the
//! route (at the route's samples), so the fly-by arc of radius R follows the route's own arc:
//! the polygon is circumscribed, not inscribed. On an arc of exactly R consecutive turns then
//! fit exactly, up to rounding; where they do not, the tangent line is moved outwards by the
//! least amount that makes the turn fit (at most a quarter of the tolerance).
//!
//! # Construction
//! Greedy and forward: from the current leg line (a point and a direction the flown path is
//! known to follow), the farthest sample `b` whose tangent line gives a corner that is valid is
//! found by doubling then bisection. A corner is valid when its turn fits on the leg behind it,
//! the flown piece up to the end of its turn is within the tolerance of the planned samples (both
//! ways), and the flown altitude since the previous waypoint's passage is within the tolerance
//! of the planned altitude, keeps the safety margin (and the AGL ceiling) on the terrain at every
//! point at most 1/16 cell apart, and respects the climb, dive and h_max limits. On a
//! straight stretch (tangent lines within [`STRAIGHT_DEG`]) a waypoint without a turn is put on
//! the current line (for the altitude profile).
//!
//! When no piece is valid from a state because the vertical segment since the last passage
//! cannot follow the planned profile (a level stretch then a climb at the limit, a climb of
//! more than h_max before the next corner, clearance over a crest), turn-free waypoints are
//! put on the current line *behind* its tangent point, between the end of the last turn and
//! it, each the farthest valid one, until the search finds a piece again
//! (`Ctx::vertical_chain`). At a dead end, before backtracking, the construction tries to
//! finish from the latest states near the goal (`Ctx::finish`): the piece to the goal, after
//! turn-free waypoints on the state's line when the altitude needs them (a route ending in a
//! turn at exactly R is reached only from the straight before that turn); only then does it
//! backtrack: one sample at a time, after `HALVE_AFTER` steps halfway back.
//!
//! # Guarantee
//! The result is then re-expanded by [`super::flyby::simulate`] and checked as a whole by
//! [`verify`]; only a mission that passes is returned (the construction is retried with a
//! tighter internal tolerance otherwise). The verdict is therefore the simulator's, not the
//! construction's.

use serde::Serialize;

use super::flyby::{self, FlownPath};
use super::seggrid::{SegGrid, seg_dist2};
use crate::metrics::{ANGLE_TOLERANCE_DEG, CLEARANCE_TOLERANCE_M};
use crate::plan::collision::{CHORD_TOLERANCE_M, Clearance};
use crate::plan::{Aircraft, Route};
use crate::terrain::Terrain;

/// The zone-band test of the flown path: the conservative bands of the zones with a floor or
/// a ceiling ([`Terrain::band_at`]) without the safety margin (the planned route keeps the
/// margin from them, and the flown path is within the tolerance of it).
const ZONE_BAND: Clearance = Clearance {
    margin_m: 0.0,
    ceiling_agl_m: None,
    ceiling_msl_m: None,
    band_extra_m: 0.0,
};

/// Default tolerance as a fraction of the safety margin.
pub const DEFAULT_TOLERANCE_FRACTION: f64 = 0.5;
/// Default cap on the number of mission waypoints (PX4 on NuttX boards keeps 500 items).
pub const DEFAULT_MAX_WAYPOINTS: usize = 500;
/// Tangent lines closer than this (degrees) count as one straight line.
pub const STRAIGHT_DEG: f64 = 0.25;
/// The largest turn (degrees) the construction gives one waypoint.
const CONSTRUCT_MAX_TURN_DEG: f64 = 120.0;

/// Reduction parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReduceParams {
    /// Largest horizontal and vertical distance (m) between the flown and the planned route.
    pub tolerance_m: f64,
    /// Largest number of waypoints (start and goal included).
    pub max_waypoints: usize,
    /// Extra height (m) the flown altitude may have *above* the planned profile, on top of the
    /// tolerance (flying higher is safe, only less masked); below the profile the tolerance
    /// alone applies, and the clearance is always kept. 0 by default.
    pub climb_allowance_m: f64,
}

impl ReduceParams {
    /// Defaults for `aircraft`: tolerance half the safety margin (at least 1 m), 500 waypoints.
    pub fn for_aircraft(aircraft: &Aircraft) -> Self {
        Self {
            tolerance_m: (DEFAULT_TOLERANCE_FRACTION * aircraft.safety_margin_m).max(1.0),
            max_waypoints: DEFAULT_MAX_WAYPOINTS,
            climb_allowance_m: 0.0,
        }
    }

    /// Checks the parameters for `aircraft` (tolerance 0.1–10 000 m, a cap of at least 2
    /// waypoints, a climb allowance of 0–10 000 m, a valid aircraft), as [`reduce`] does first.
    pub fn validate(&self, aircraft: &Aircraft) -> Result<(), ReduceError> {
        check_params(aircraft, self.tolerance_m)?;
        if self.max_waypoints < 2 {
            return Err(ReduceError::BadParameter(format!(
                "the waypoint cap must be at least 2 (start and goal), got {}",
                self.max_waypoints
            )));
        }
        check_allowance(self.climb_allowance_m)
    }
}

/// What the re-expanded mission does, as measured by [`verify`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MissionReport {
    /// Waypoints (start and goal included).
    pub waypoints: usize,
    /// Horizontal length of the planned route (m).
    pub planned_length_m: f64,
    /// Horizontal length of the flown path (m).
    pub flown_length_m: f64,
    /// Waypoints per 100 km of planned route.
    pub waypoints_per_100km: f64,
    /// Largest horizontal distance between flown and planned route, both ways (m).
    pub max_horizontal_deviation_m: f64,
    /// Largest |flown − planned| altitude at the nearest planned point (m).
    pub max_vertical_deviation_m: f64,
    /// Largest height of the flown altitude above the planned one at the nearest planned point
    /// (m; 0 when never above).
    pub max_above_m: f64,
    /// Largest depth of the flown altitude below the planned one at the nearest planned point
    /// (m; 0 when never below).
    pub max_below_m: f64,
    /// The extra height allowed above the planned profile (m).
    pub climb_allowance_m: f64,
    /// Smallest height above terrain along the flown path (m).
    pub min_clearance_m: f64,
    /// Steepest climb between waypoint passages (degrees).
    pub max_climb_deg: f64,
    /// Steepest dive between waypoint passages (degrees, positive).
    pub max_dive_deg: f64,
    /// Largest altitude change between consecutive waypoints (m).
    pub max_altitude_step_m: f64,
    /// The tolerance checked (m).
    pub tolerance_m: f64,
    /// The fly-by turn radius (m).
    pub turn_radius_m: f64,
}

/// The verdict of [`verify`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verification {
    /// The measurements.
    pub report: MissionReport,
    /// The first limit broken, in words; `None` when the mission keeps every guarantee.
    pub violation: Option<String>,
}

/// A reduced mission.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Mission {
    /// Waypoints `[x, y, z]` (workspace metres, altitude MSL), start and goal included.
    pub waypoints: Vec<[f64; 3]>,
    /// The fly-by turn (degrees, signed, positive left) at each waypoint.
    pub turns_deg: Vec<f64>,
    /// The verification of the re-expanded mission.
    pub report: MissionReport,
}

/// Why no reduced mission was produced.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReduceError {
    /// A parameter is out of range.
    #[error("invalid mission parameter: {0}")]
    BadParameter(String),
    /// The route has fewer than two distinct samples.
    #[error("the route has fewer than two distinct samples")]
    EmptyRoute,
    /// No corner is valid from some point of the route (the route itself cannot be followed by
    /// fly-by turns at the aircraft's radius within the tolerance, e.g. it is not flyable).
    #[error(
        "the route cannot be flown with fly-by turns of radius {radius_m:.0} m within {tolerance_m} m after {distance_m:.0} m: {why} (a larger --waypoint-tolerance, or --waypoint-climb-allowance when the altitude is the limit, may allow a mission)"
    )]
    NotReducible {
        /// Distance along the route (m) where the construction stopped.
        distance_m: f64,
        /// The turn radius (m).
        radius_m: f64,
        /// The tolerance (m).
        tolerance_m: f64,
        /// The last reason a corner was refused.
        why: String,
    },
    /// More waypoints are needed than allowed.
    #[error(
        "the mission needs {needed} waypoints at a tolerance of {tolerance_m} m, more than the cap of {max}; raise --max-waypoints or --waypoint-tolerance"
    )]
    TooMany {
        /// Waypoints needed.
        needed: usize,
        /// The cap.
        max: usize,
        /// The tolerance (m).
        tolerance_m: f64,
    },
    /// The constructed mission failed the simulator's check (should not happen; reported
    /// rather than hidden).
    #[error("the reduced mission fails its check: {0}")]
    Verification(String),
}

use super::seggrid::P2;

fn sub(a: P2, b: P2) -> P2 {
    (a.0 - b.0, a.1 - b.1)
}
fn dot(a: P2, b: P2) -> f64 {
    a.0 * b.0 + a.1 * b.1
}
fn cross(a: P2, b: P2) -> f64 {
    a.0 * b.1 - a.1 * b.0
}
fn add_scaled(a: P2, u: P2, k: f64) -> P2 {
    (a.0 + k * u.0, a.1 + k * u.1)
}
fn norm(a: P2) -> f64 {
    // Not `hypot`: workspace coordinates are metres (no overflow), and libm's hypot was three
    // quarters of a whole `plan` call in the reducer's nearest-point scans.
    (a.0 * a.0 + a.1 * a.1).sqrt()
}
fn unit(a: P2) -> Option<P2> {
    let l = norm(a);
    (l > 1e-12).then(|| (a.0 / l, a.1 / l))
}

/// Distance from `p` to segment `a`–`b` and the segment parameter of the nearest point.
fn seg_dist(p: P2, a: P2, b: P2) -> (f64, f64) {
    let ab = sub(b, a);
    let l2 = dot(ab, ab);
    let t = if l2 > 0.0 {
        (dot(sub(p, a), ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (norm(sub(p, add_scaled(a, ab, t))), t)
}

/// The planned route as distinct 3D points.
struct Planned {
    p: Vec<[f64; 3]>,
    s: Vec<f64>,
    /// Unwrapped direction angle (rad, counter-clockwise from east) of each sample's tangent.
    theta: Vec<f64>,
    /// The segments between samples, bucketed for the nearest-point and tolerance tests.
    grid: SegGrid,
}

impl Planned {
    /// `cell_m`: the grid's cell size (the tolerance: most queries look that far).
    fn new(route: &Route, cell_m: f64) -> Result<Self, ReduceError> {
        let mut p: Vec<[f64; 3]> = Vec::with_capacity(route.samples.len());
        for q in &route.samples {
            if ![q.x, q.y, q.z].iter().all(|v| v.is_finite()) {
                return Err(ReduceError::BadParameter(
                    "the route has a non-finite sample".into(),
                ));
            }
            match p.last() {
                Some(l) if (q.x - l[0]).hypot(q.y - l[1]) < 1e-3 => {}
                _ => p.push([q.x, q.y, q.z]),
            }
        }
        if p.len() < 2 {
            return Err(ReduceError::EmptyRoute);
        }
        let mut s = vec![0.0; p.len()];
        for i in 1..p.len() {
            s[i] = s[i - 1] + (p[i][0] - p[i - 1][0]).hypot(p[i][1] - p[i - 1][1]);
        }
        let grid = SegGrid::new(p.iter().map(|q| (q[0], q[1])).collect(), cell_m);
        let mut me = Self {
            p,
            s,
            theta: Vec::new(),
            grid,
        };
        let mut theta = Vec::with_capacity(me.len());
        for i in 0..me.len() {
            let t = me.tangent(i);
            let a = t.1.atan2(t.0);
            let a = match theta.last() {
                Some(&prev) => {
                    let prev: f64 = prev;
                    let d = (a - prev + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI;
                    prev + d
                }
                None => a,
            };
            theta.push(a);
        }
        me.theta = theta;
        Ok(me)
    }
    fn len(&self) -> usize {
        self.p.len()
    }
    fn xy(&self, i: usize) -> P2 {
        (self.p[i][0], self.p[i][1])
    }
    fn tangent(&self, i: usize) -> P2 {
        let n = self.len();
        let (a, b) = if i == 0 {
            (0, 1)
        } else if i == n - 1 {
            (n - 2, n - 1)
        } else {
            (i - 1, i + 1)
        };
        unit(sub(self.xy(b), self.xy(a))).unwrap_or((0.0, 1.0))
    }
    /// True when some point of the polyline between samples `lo..=hi` lies within `tol` of
    /// `q` (horizontally): the same answer as `nearest(lo, hi, q).0 <= tol`, tried first on
    /// segment `*hint` (the previous query's hit: consecutive flown points lie near
    /// consecutive segments), then through the grid; the hit is recorded in `*hint`.
    fn within(&self, lo: usize, hi: usize, q: P2, tol: f64, hint: &mut usize) -> bool {
        let hi = hi.min(self.len() - 1);
        if lo >= hi {
            let p = self.p[lo.min(hi)];
            return norm(sub(q, (p[0], p[1]))) <= tol;
        }
        let h = (*hint).clamp(lo, hi - 1);
        for j in h..(h + 2).min(hi) {
            if seg_dist2(q, self.xy(j), self.xy(j + 1)).0.sqrt() <= tol {
                *hint = j;
                return true;
            }
        }
        match self.grid.any_within(q, lo, hi, tol) {
            Some(j) => {
                *hint = j;
                true
            }
            None => false,
        }
    }

    /// Nearest point of the polyline between samples `lo..=hi`: (horizontal distance, altitude)
    /// — the first minimum of a scan of its segments in order, found through the grid seeded
    /// by the segments around `*hint` (updated to the answer; the seed changes only the work).
    fn nearest_from(&self, lo: usize, hi: usize, q: P2, hint: &mut usize) -> (f64, f64) {
        let hi = hi.min(self.len() - 1);
        if lo >= hi {
            let p = self.p[lo.min(hi)];
            return (norm(sub(q, (p[0], p[1]))), p[2]);
        }
        let (d2, j, t) = self.grid.nearest_from(q, lo, hi, hint);
        (
            d2.sqrt(),
            self.p[j][2] + t * (self.p[j + 1][2] - self.p[j][2]),
        )
    }

    /// Altitude and distance along the route of [`Self::nearest_from`]'s point (seeded at
    /// segment `hint`).
    fn nearest_zs(&self, lo: usize, hi: usize, q: P2, hint: usize) -> (f64, f64) {
        let hi = hi.min(self.len() - 1);
        if lo >= hi {
            let j = lo.min(hi);
            return (self.p[j][2], self.s[j]);
        }
        let (_, j, t) = self.grid.nearest_from(q, lo, hi, &mut { hint });
        (
            self.p[j][2] + t * (self.p[j + 1][2] - self.p[j][2]),
            self.s[j] + t * (self.s[j + 1] - self.s[j]),
        )
    }
}

/// True when `q` lies within `tol` of the polyline of 2D points: the same answer as
/// `dist_to_polyline(pts, q) <= tol`, scanning from segment `*hint` (the previous query's hit)
/// and stopping at the first hit.
fn within_polyline(pts: &[P2], q: P2, tol: f64, hint: &mut usize) -> bool {
    match pts {
        [] => false,
        [p] => norm(sub(q, *p)) <= tol,
        _ => first_within(0, pts.len() - 1, |j| (pts[j], pts[j + 1]), q, tol, hint),
    }
}

/// Whether one of the segments `lo..hi` (`seg(j)` gives segment `j`'s ends) lies within `tol`
/// of `q`, scanning from `*hint` (then wrapping to `lo`) and recording the hit there. The square
/// root keeps the comparison identical to the full minimum's (`nearest`, `dist_to_polyline`).
fn first_within(
    lo: usize,
    hi: usize,
    seg: impl Fn(usize) -> (P2, P2),
    q: P2,
    tol: f64,
    hint: &mut usize,
) -> bool {
    let h = (*hint).clamp(lo, hi - 1);
    // Outwards from the hint, both ways: every segment once.
    let mut test = |j: usize| {
        let (a, b) = seg(j);
        if seg_dist2(q, a, b).0.sqrt() <= tol {
            *hint = j;
            true
        } else {
            false
        }
    };
    for k in 0..(hi - lo) {
        let up = h + k;
        let down = h.checked_sub(k + 1).filter(|&j| j >= lo);
        if up >= hi && down.is_none() {
            break;
        }
        if (up < hi && test(up)) || down.is_some_and(&mut test) {
            return true;
        }
    }
    false
}

/// Distance from `q` to a polyline of 2D points.
fn dist_to_polyline(pts: &[P2], q: P2) -> f64 {
    match pts {
        [] => f64::INFINITY,
        [p] => norm(sub(q, *p)),
        _ => pts
            .windows(2)
            .map(|w| seg_dist(q, w[0], w[1]).0)
            .fold(f64::INFINITY, f64::min),
    }
}

/// Construction state: the flown path is known up to `e` (the end of the last waypoint's turn)
/// and follows the line through `p` along `u` from there.
#[derive(Clone)]
struct State {
    p: P2,
    u: P2,
    /// Unwrapped angle of `u` (rad), continuous with the planned tangents' angles.
    theta: f64,
    c_prev: P2,
    d_prev: f64,
    /// The signed turn (rad) at `c_prev` (0 for a turn-free waypoint; `None` at the start,
    /// which has no turn) and the room (m) left on the leg behind it once the turns at both
    /// ends of that leg are taken: what a waypoint off the current line (the goal at the end
    /// of a straight) may change the turn at `c_prev` by.
    turn_prev: Option<f64>,
    slack_prev: f64,
    /// Sample index of the current tangent point.
    a: usize,
    /// Sample index from which the planned window of the current vertical segment starts.
    win_lo: usize,
    e: P2,
    s_e: f64,
    sigma_prev: f64,
    z_prev: f64,
    /// Flown points `(x, y, s, terrain)` after the last passage, up to `e`.
    pending: Vec<(f64, f64, f64, Option<f64>)>,
}

impl State {
    /// What tells states apart ([`Ctx::finish`] tries each state once): the line, the end of
    /// the last turn and the last passage.
    fn key(&self) -> (usize, usize, [u64; 8]) {
        (
            self.a,
            self.win_lo,
            [
                self.p.0,
                self.p.1,
                self.u.0,
                self.u.1,
                self.e.0,
                self.e.1,
                self.sigma_prev,
                self.z_prev,
            ]
            .map(f64::to_bits),
        )
    }
}

struct Piece {
    corner: [f64; 3],
    /// The last waypoint, for a piece that reaches the goal.
    goal_wp: [f64; 3],
    turn: f64,
    next: State,
    goal: bool,
}

struct Ctx<'a> {
    pl: &'a Planned,
    terrain: &'a Terrain,
    aircraft: &'a Aircraft,
    radius: f64,
    tol: f64,
    /// Extra height allowed above the planned profile (m).
    above: f64,
    step: f64,
    eps: f64,
    /// Whether the construction may put vertical waypoints ([`Ctx::vertical_chain`]).
    vertical: bool,
    /// Pieces all constructions of one [`reduce`] call may still try ([`WORK_PER_SAMPLE`]).
    work: &'a std::cell::Cell<usize>,
    /// Buffers reused by every piece tried.
    scratch: &'a std::cell::RefCell<Scratch>,
    /// The reference order of the checks (session 8's: the altitude band after the tests of the
    /// flown points, each point on the terrain and the profile in turn, full searches after
    /// candidate vertical waypoints): slower, the same verdicts; for the tests that say so.
    reference: bool,
    /// What [`Ctx::end_in_arc`] changes in its pieces (both zero otherwise): the tangent line
    /// of each corner moved outwards by this much (m; inwards when negative, never more than
    /// `eps` either way, at least what the turn needs to fit), and the last leg's heading
    /// turned back by this angle (rad) from the route's at the goal (less turn into the goal).
    ending: (f64, f64),
}

/// The buffers of [`Ctx::try_piece_kind`] (cleared by each piece, kept for the next).
#[derive(Default)]
struct Scratch {
    pts: Vec<(f64, f64, f64)>,
    ahead: Vec<(f64, f64, f64)>,
    poly: Vec<P2>,
    gs: Vec<Option<f64>>,
}

fn line_points(out: &mut Vec<(f64, f64, f64)>, from: P2, to: P2, s0: f64, step: f64) -> f64 {
    let l = norm(sub(to, from));
    if l > 1e-12 {
        let k = (l / step).ceil().max(1.0) as usize;
        for j in 1..=k {
            let t = j as f64 / k as f64;
            out.push((
                from.0 + t * (to.0 - from.0),
                from.1 + t * (to.1 - from.1),
                s0 + t * l,
            ));
        }
    }
    s0 + l
}

impl Ctx<'_> {
    /// The piece from `st` whose waypoint is the corner with the tangent line at sample `b`
    /// (or, on a straight stretch, a turn-free waypoint abeam `b`).
    fn try_piece(&self, st: &State, b: usize) -> Result<Piece, &'static str> {
        self.try_piece_kind(st, b, Kind::Corner)
    }

    /// Whether the piece of [`Self::try_piece`] from `st` at sample `b` passes the horizontal
    /// tests (the turns fit, the flown piece and the planned samples within the tolerance of
    /// each other), whatever its altitudes: a property of the geometry alone, the same in both
    /// orders of the checks.
    fn fits_horizontally(&self, st: &State, b: usize) -> bool {
        matches!(
            self.try_piece_kind(st, b, Kind::Horizontal),
            Err(HORIZONTAL_OK)
        )
    }

    /// A turn-free waypoint on the current line abeam sample `b`, which may lie *behind* the
    /// current tangent point (`b ≤ st.a`): it only ends the vertical segment there, so that
    /// the altitude can follow a kink of the planned profile (a climb at the limit after a
    /// level stretch, say) that the segment ending at the next corner cannot. The line and
    /// its tangent point stay.
    fn try_vertical(&self, st: &State, b: usize) -> Result<Piece, &'static str> {
        self.try_piece_kind(st, b, Kind::Vertical)
    }

    fn try_piece_kind(&self, st: &State, b: usize, kind: Kind) -> Result<Piece, &'static str> {
        let vertical = kind == Kind::Vertical;
        let horizontal_only = kind == Kind::Horizontal;
        match self.work.get() {
            0 => return Err(WORK_EXHAUSTED),
            w => self.work.set(w - 1),
        }
        let pl = self.pl;
        let n = pl.len();
        let goal = b == n - 1 && !vertical;
        let pb = pl.xy(b);
        let ub = pl.tangent(b);
        // The planned samples the current line covers: up to the tangent point, or `b`.
        let b_hi = if vertical { b.max(st.a) } else { b };
        let z_lo = if vertical {
            st.win_lo
        } else {
            st.a.saturating_sub(1)
        };
        // The heading change along the route, not modulo a full turn (routes may loop).
        let mut delta = pl.theta[b] - st.theta;
        let mut ub = ub;
        if goal && self.ending.1 != 0.0 && delta.abs() >= STRAIGHT_DEG.to_radians() {
            // The last leg through the goal, turned back by the ending's angle: its turn ends
            // before the goal (on an arc at R the route's own tangent fits only to rounding).
            let back = -delta.signum() * self.ending.1;
            let (sn, cs) = back.sin_cos();
            ub = (ub.0 * cs - ub.1 * sn, ub.0 * sn + ub.1 * cs);
            delta += back;
        }
        let (corner, d, next_p, next_u, delta) = if vertical {
            let c = add_scaled(st.p, st.u, dot(sub(pb, st.p), st.u));
            (c, 0.0, st.p, st.u, delta)
        } else if delta.abs() < STRAIGHT_DEG.to_radians() {
            let lateral = cross(st.u, sub(pb, st.p));
            let lim = if goal {
                (self.tol / 2.0).min(0.5)
            } else {
                self.tol / 2.0
            };
            if lateral.abs() > lim {
                return Err("parallel tangent lines too far apart");
            }
            let c = if goal {
                pb
            } else {
                add_scaled(st.p, st.u, dot(sub(pb, st.p), st.u))
            };
            if goal && let Some(turn_prev) = st.turn_prev {
                // The goal lies off the current line (by up to `lim`): the last leg heads
                // from the previous corner to it, which changes that corner's turn (and lead)
                // as the simulator flies it; on a leg that the turns fill exactly (an arc at R),
                // the larger lead does not fit.
                let Some(u_last) = unit(sub(pb, st.c_prev)) else {
                    return Err("turns overlap on the leg");
                };
                let turn = turn_prev + cross(st.u, u_last).atan2(dot(st.u, u_last));
                let lead = self.radius * (turn.abs() / 2.0).tan();
                if turn.abs() > CONSTRUCT_MAX_TURN_DEG.to_radians()
                    || lead > st.d_prev + st.slack_prev
                    || lead > norm(sub(pb, st.c_prev))
                {
                    return Err("turns overlap on the leg");
                }
            }
            (c, 0.0, c, st.u, delta)
        } else {
            if delta.abs() > CONSTRUCT_MAX_TURN_DEG.to_radians() {
                return Err("turn too sharp for one waypoint");
            }
            let d = self.radius * (delta.abs() / 2.0).tan();
            let lambda = cross(sub(pb, st.p), ub) / cross(st.u, ub);
            let mut c = add_scaled(st.p, st.u, lambda);
            let mut q = pb;
            // Turns on an arc of exactly R fit exactly (to rounding): move the tangent line
            // outwards just enough for this turn to fit behind it (the corner moves forwards by
            // shift / sin Δ), never more than a quarter of the tolerance.
            let deficit = st.d_prev + d - dot(sub(c, st.c_prev), st.u);
            let shift = if goal {
                0.0
            } else if deficit > 0.0 {
                ((deficit + 1e-6 * self.radius) * delta.abs().sin()).max(self.ending.0)
            } else {
                self.ending.0
            };
            if shift != 0.0 {
                if shift.abs() > self.eps {
                    return Err("turns overlap on the leg");
                }
                q = add_scaled(pb, (-ub.1, ub.0), -delta.signum() * shift);
                let lambda = cross(sub(q, st.p), ub) / cross(st.u, ub);
                c = add_scaled(st.p, st.u, lambda);
            }
            if goal && (dot(sub(pb, c), ub) < d || deficit > 0.0) {
                // Nearly parallel lines meet far from the goal (or behind it): a dog-leg
                // instead, a corner on the current line short of the goal with a last leg
                // straight to it, far enough back for its small turn to fit (x ≥ 2√(R·L) for a
                // lateral offset L; the checks below judge the flown path).
                let lateral = cross(st.u, sub(pb, st.p));
                let x = 2.0 * (self.radius * lateral.abs()).sqrt() + 1.0;
                let c = add_scaled(st.p, st.u, dot(sub(pb, st.p), st.u) - x);
                let Some(u2) = unit(sub(pb, c)) else {
                    return Err("last turn does not fit before the goal");
                };
                let dl = cross(st.u, u2).atan2(dot(st.u, u2));
                let d = self.radius * (dl.abs() / 2.0).tan();
                (c, d, c, u2, dl)
            } else {
                (c, d, q, ub, delta)
            }
        };
        let delta = if d == 0.0 { 0.0 } else { delta };
        // The turn must fit on the leg behind it (and, for the goal, before the goal).
        let along = dot(sub(corner, st.c_prev), st.u);
        if along < st.d_prev + d - 1e-9 || (d == 0.0 && along < st.d_prev + 1e-6 && !goal) {
            return Err("turns overlap on the leg");
        }
        if goal && d > 0.0 && dot(sub(pb, corner), next_u) < d {
            return Err("last turn does not fit before the goal");
        }
        let t1 = add_scaled(corner, st.u, -d);
        // The corner's altitude band (climb, dive and h_max limits since the previous passage,
        // the goal still reachable, not far below the planned profile) depends on the geometry
        // alone: checked before the flown points are built and tested (the same verdict; a
        // piece failing the band and a test of its points is refused for the band).
        let band = if (goal && d == 0.0) || horizontal_only {
            Ok(None)
        } else {
            // σ_c as below: the straight to t1, then half the arc.
            let s_t1 = st.s_e + norm(sub(t1, st.e));
            let sigma_c = if d > 0.0 {
                s_t1 + self.radius * delta.abs() / 2.0
            } else {
                s_t1
            };
            let ds = sigma_c - st.sigma_prev;
            // Keep the segment within the climb, dive and h_max limits: a corner-cutting path
            // is shorter than the planned one, so a planned climb at the limit is steeper when
            // flown; the altitude then lags (checked against the tolerance below).
            let slack = 0.25 * ANGLE_TOLERANCE_DEG;
            let up = ((self.aircraft.max_climb_deg + slack).to_radians().tan() * ds)
                .min(self.aircraft.max_altitude_step_m);
            let down = ((self.aircraft.max_dive_deg + slack).to_radians().tan() * ds)
                .min(self.aircraft.max_altitude_step_m);
            // Stay where the goal remains reachable within the angles (with 5 % of the remaining
            // distance kept back for corner cutting, and the goal waypoint raised by at most
            // half the tolerance), and not below the planned profile by more than a tenth of it.
            let (zp, s_corner) = pl.nearest_zs(z_lo, b_hi, corner, b);
            // A goal's dog-leg corner lies short of the goal: measured from the corner.
            let rem = 0.95 * (pl.s[n - 1] - if goal { s_corner } else { pl.s[b] });
            let z_goal = pl.p[n - 1][2];
            let lo = (st.z_prev - down)
                .max(z_goal - self.aircraft.max_climb_rad().tan() * rem)
                .max(zp - 0.1 * self.tol);
            let hi = (st.z_prev + up)
                .min(z_goal + 0.5 * self.tol + self.aircraft.max_dive_rad().tan() * rem)
                .min(zp + 0.8 * self.tol + self.above);
            if lo > hi {
                Err("the altitude cannot follow the planned profile")
            } else {
                Ok(Some((lo, hi)))
            }
        };
        // The reference order refuses the band where it is used, after the tests of the flown
        // points; here a piece outside its band is refused at once, its reason deferred (the
        // reference order's, computed when needed: `Ctx::reason`).
        let band = match band {
            Err(_) if !self.reference => return Err(DEFERRED),
            b => b,
        };
        let mut scratch = self.scratch.borrow_mut();
        let Scratch {
            pts,
            ahead: ahead_pts,
            poly,
            gs,
        } = &mut *scratch;
        pts.clear();
        ahead_pts.clear();
        poly.clear();
        gs.clear();
        // Flown piece from e to the end of the turn (and on to the goal).
        let mut s = line_points(pts, st.e, t1, st.s_e, self.step);
        let t2 = add_scaled(corner, next_u, d);
        let mut sigma_c = s;
        if d > 0.0 {
            let sgn = delta.signum();
            let normal = (-st.u.1 * sgn, st.u.0 * sgn);
            let c = add_scaled(t1, normal, self.radius);
            let phi0 = (t1.1 - c.1).atan2(t1.0 - c.0);
            let arc = self.radius * delta.abs();
            let k = (arc / self.step).ceil().max(1.0) as usize;
            for j in 1..=k {
                let f = j as f64 / k as f64;
                let phi = phi0 + f * delta;
                pts.push((
                    c.0 + self.radius * phi.cos(),
                    c.1 + self.radius * phi.sin(),
                    s + f * arc,
                ));
            }
            if let Some(l) = pts.last_mut() {
                l.0 = t2.0;
                l.1 = t2.1;
            }
            sigma_c = s + arc / 2.0;
            s += arc;
        }
        let mut s_end = s;
        if goal {
            s_end = line_points(pts, if d > 0.0 { t2 } else { corner }, pb, s, self.step);
        }
        // Horizontal: flown piece near the planned window, including the straight along the
        // new line up to the tangent point (the flown path follows it at least that far unless
        // the next turn starts earlier).
        let hi = b_hi;
        if !goal {
            let along_b = dot(sub(pb, t2), next_u);
            if along_b > 0.0 {
                line_points(
                    ahead_pts,
                    t2,
                    add_scaled(t2, next_u, along_b),
                    0.0,
                    self.step,
                );
            }
        }
        let mut hint = st.win_lo;
        for &(x, y, _) in pts.iter().chain(ahead_pts.iter()) {
            if !pl.within(st.win_lo, hi, (x, y), self.tol, &mut hint) {
                return Err("flown path leaves the tolerance");
            }
        }
        // Planned samples near the flown path (pending + piece + the line ahead).
        poly.extend(st.pending.iter().map(|p| (p.0, p.1)));
        poly.push(st.e);
        poly.extend(pts.iter().map(|p| (p.0, p.1)));
        if !goal {
            let ahead = norm(sub(pb, t2)) + self.tol + 10.0;
            poly.push(add_scaled(t2, next_u, ahead));
        }
        let mut poly_hint = 0;
        for j in st.a..=b {
            if !within_polyline(poly, pl.xy(j), self.tol, &mut poly_hint) {
                return Err("planned route leaves the tolerance of the flown path");
            }
        }
        if horizontal_only {
            return Err(HORIZONTAL_OK);
        }
        // The terrain under the piece's points (each used by up to two tests below).
        gs.extend(pts.iter().map(|p| self.terrain.elevation_at(p.0, p.1)));
        let pts: &[(f64, f64, f64)] = pts;
        let gs: &[Option<f64>] = gs;
        // Vertical segment from the previous passage to this corner's (and on to the goal).
        let z_c = if goal && d == 0.0 {
            pl.p[b][2]
        } else {
            let m = if d > 0.0 {
                pts.iter()
                    .min_by(|p, q| (p.2 - sigma_c).abs().total_cmp(&(q.2 - sigma_c).abs()))
                    .map_or(corner, |p| (p.0, p.1))
            } else {
                corner
            };
            // A little above the planned altitude: the flown path cuts corners over the valley
            // sides, and the terrain under it can be higher than under the route.
            // Tapered to nothing at the start and the goal (whose altitudes are fixed) so that
            // climbs and dives at the limit stay within it.
            let total = pl.s[n - 1];
            let taper = (0.01 * pl.s[b].min(total - pl.s[b])).max(0.0);
            pl.nearest_from(z_lo, b_hi, m, &mut { b }).1 + (self.tol / 3.0).min(taper)
        };
        let sigma_c = if goal && d == 0.0 { s_end } else { sigma_c };
        // Raise the corner as far as the clearance of the segment since the last passage needs
        // (the flown path cuts corners over terrain the planned route does not cross).
        let mut z_c = z_c;
        if goal && d == 0.0 {
            // A straight last segment: the goal waypoint may sit up to 0.8 tolerance above the
            // planned goal, as after a last turn, when the dive limit or the clearance needs it
            // (a profile diving at the limit onto the goal, followed from slightly above).
            let ds = sigma_c - st.sigma_prev;
            let slack = 0.25 * ANGLE_TOLERANCE_DEG;
            let mut need = st.z_prev - (self.aircraft.max_dive_deg - slack).to_radians().tan() * ds;
            let floor = self.aircraft.safety_margin_m + 0.05;
            for (sp, g) in st
                .pending
                .iter()
                .map(|p| (p.2, p.3))
                .chain(pts.iter().zip(gs).map(|(p, g)| (p.2, *g)))
            {
                let f = if ds > 1e-12 {
                    (sp - st.sigma_prev) / ds
                } else {
                    1.0
                };
                if f > 1e-9
                    && let Some(g) = g
                {
                    need = need.max(st.z_prev + (g + floor - st.z_prev) / f);
                }
            }
            z_c = need.clamp(z_c, z_c + 0.8 * self.tol);
        }
        if let Some((lo, hi)) = band? {
            let ds = sigma_c - st.sigma_prev;
            let floor = self.aircraft.safety_margin_m + 0.05;
            for (sp, g) in st.pending.iter().map(|p| (p.2, p.3)).chain(
                pts.iter()
                    .zip(gs)
                    .filter(|(p, _)| p.2 <= sigma_c)
                    .map(|(p, g)| (p.2, *g)),
            ) {
                let f = if ds > 1e-12 {
                    (sp - st.sigma_prev) / ds
                } else {
                    1.0
                };
                if f > 1e-9 {
                    if let Some(g) = g {
                        z_c = z_c.max(st.z_prev + (g + floor - st.z_prev) / f);
                    }
                }
            }
            z_c = z_c.clamp(lo, hi);
        }
        let check_slope = |z0: f64, z1: f64, ds: f64| -> Result<(), &'static str> {
            let ang = (z1 - z0).atan2(ds.max(1e-9)).to_degrees();
            if ang > self.aircraft.max_climb_deg + ANGLE_TOLERANCE_DEG * 0.5
                || -ang > self.aircraft.max_dive_deg + ANGLE_TOLERANCE_DEG * 0.5
            {
                return Err("leg steeper than the climb or dive limit");
            }
            if (z1 - z0).abs() > self.aircraft.max_altitude_step_m {
                return Err("altitude change between waypoints exceeds h_max");
            }
            Ok(())
        };
        check_slope(st.z_prev, z_c, sigma_c - st.sigma_prev)?;
        // The last waypoint may sit up to 0.8 tolerance above the planned goal altitude when
        // the final segment needs it (clearance over convex terrain, or the dive limit after a
        // corner that had to be raised).
        // (After a straight last segment the goal waypoint is the corner itself, raised above.)
        let mut z_goal = if goal && d == 0.0 {
            z_c
        } else {
            pl.p[n - 1][2]
        };
        if goal && d > 0.0 {
            let ds = s_end - sigma_c;
            let slack = 0.25 * ANGLE_TOLERANCE_DEG;
            let mut need = z_c - (self.aircraft.max_dive_deg - slack).to_radians().tan() * ds;
            let floor = self.aircraft.safety_margin_m + 0.05;
            for (&(_, _, sp), g) in pts.iter().zip(gs).filter(|(p, _)| p.2 > sigma_c) {
                let f = if ds > 1e-12 { (sp - sigma_c) / ds } else { 1.0 };
                if f > 1e-9 {
                    if let Some(g) = *g {
                        need = need.max(z_c + (g + floor - z_c) / f);
                    }
                }
            }
            z_goal = need.clamp(z_goal, z_goal + 0.8 * self.tol);
            check_slope(z_c, z_goal, ds)?;
        }
        let z_at = |s: f64| -> f64 {
            if s <= sigma_c {
                let ds = sigma_c - st.sigma_prev;
                let f = if ds > 1e-12 {
                    ((s - st.sigma_prev) / ds).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                st.z_prev + f * (z_c - st.z_prev)
            } else {
                let ds = s_end - sigma_c;
                let f = if ds > 1e-12 {
                    ((s - sigma_c) / ds).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                z_c + f * (z_goal - z_c)
            }
        };
        // The flown points of the vertical segment (and on to the goal): the pending ones, then
        // the piece's up to σ_c; the rest become the next state's pending points.
        let checked = || {
            st.pending.iter().copied().chain(
                pts.iter()
                    .zip(gs)
                    .filter(|(p, _)| p.2 <= sigma_c || goal)
                    .map(|(&(x, y, sp), &g)| (x, y, sp, g)),
            )
        };
        let on_terrain = |g: Option<f64>, z: f64| -> Result<(), &'static str> {
            let g = g.ok_or("flown path leaves the map or crosses no-fly cells")?;
            if z - g < self.aircraft.safety_margin_m - CHORD_TOLERANCE_M {
                return Err("flown path below the safety margin");
            }
            if let Some(c) = self.aircraft.max_agl_m {
                if z - g > c {
                    return Err("flown path above the AGL ceiling");
                }
            }
            Ok(())
        };
        let mut z_hint = st.win_lo;
        let mut on_profile = |x: f64, y: f64, z: f64| -> Result<(), &'static str> {
            let zp = pl.nearest_from(st.win_lo, b_hi, (x, y), &mut z_hint).1;
            if z - zp > self.tol + self.above || zp - z > self.tol {
                return Err("flown altitude leaves the tolerance");
            }
            Ok(())
        };
        // Zones with a floor or a ceiling: out of their bands (see `verify_flown`).
        let on_band = |x: f64, y: f64, z: f64| -> Result<(), &'static str> {
            (ZONE_BAND.check_band(self.terrain, x, y, z, z))
                .map_err(|_| "flown path enters the altitude band of a no-fly zone")
        };
        if self.reference {
            for (x, y, sp, g) in checked() {
                let z = z_at(sp);
                on_terrain(g, z)?;
                on_band(x, y, z)?;
                on_profile(x, y, z)?;
            }
        } else {
            // On the terrain first (cheap, the terrain is known), then against the planned
            // profile (a nearest-point query each): the same verdict as both tests point by
            // point. A point off the terrain's limits defers the reason (the reference order
            // names the profile instead when it fails at an earlier point).
            for (x, y, sp, g) in checked() {
                if on_terrain(g, z_at(sp)).is_err() || on_band(x, y, z_at(sp)).is_err() {
                    return Err(DEFERRED);
                }
            }
            for (x, y, sp, _) in checked() {
                on_profile(x, y, z_at(sp))?;
            }
        }
        let pending: Vec<_> = pts
            .iter()
            .zip(gs)
            .filter(|(p, _)| !(p.2 <= sigma_c || goal))
            .map(|(&(x, y, sp), &g)| (x, y, sp, g))
            .collect();
        let e = if d > 0.0 { t2 } else { corner };
        Ok(Piece {
            corner: [corner.0, corner.1, z_c],
            goal_wp: [pb.0, pb.1, z_goal],
            turn: delta,
            goal,
            next: State {
                p: next_p,
                u: next_u,
                theta: if d == 0.0 { st.theta } else { pl.theta[b] },
                c_prev: corner,
                d_prev: d,
                turn_prev: Some(delta),
                slack_prev: along - st.d_prev - d,
                // A vertical waypoint keeps the line's tangent point.
                a: b_hi,
                // The next segment's flown path starts at this corner's turn, which may lie
                // behind the current tangent point: its window starts at the corner's nearest
                // planned sample.
                win_lo: {
                    let mut best = (f64::INFINITY, st.win_lo);
                    for j in st.win_lo..=b.max(st.win_lo) {
                        let dd = norm(sub(pl.xy(j), corner));
                        if dd < best.0 {
                            best = (dd, j);
                        }
                    }
                    best.1.saturating_sub(2).min(st.a)
                },
                e,
                s_e: s,
                sigma_prev: sigma_c,
                z_prev: z_c,
                pending,
            },
        })
    }

    /// The farthest valid piece from `st` ending at a sample `≤ cap`: doubling (through early
    /// failures, validity is not monotone for short pieces), then bisection between the last
    /// success and the first failure after it, then a short linear scan if nothing was found.
    fn search(&self, st: &State, cap: usize, why: &mut Why) -> Option<Piece> {
        let a = st.a;
        if cap <= a {
            return None;
        }
        let mut best: Option<Piece> = None;
        let mut best_b = a;
        let mut fail: Option<usize> = None;
        let mut k = 1usize;
        loop {
            let b = (a + k).min(cap);
            match self.try_piece(st, b) {
                Ok(p) => {
                    best = Some(p);
                    best_b = b;
                    fail = None;
                }
                Err(w) => {
                    why.set(w, b);
                    if fail.is_none() {
                        fail = Some(b);
                    }
                    if best.is_some() || k >= 64 {
                        break;
                    }
                }
            }
            if b == cap {
                break;
            }
            k *= 2;
        }
        if let (Some(f), true) = (fail, best.is_some()) {
            let (mut lo, mut hi) = (best_b, f);
            while hi > lo + 1 {
                let mid = (lo + hi) / 2;
                match self.try_piece(st, mid) {
                    Ok(p) => {
                        lo = mid;
                        best = Some(p);
                    }
                    Err(w) => {
                        why.set(w, mid);
                        hi = mid;
                    }
                }
            }
        }
        if best.is_none() {
            // The doubling tried (and failed at) a + 2^k already.
            for b in (a + 1..=(a + 64).min(cap)).filter(|b| !(b - a).is_power_of_two()) {
                if let Ok(p) = self.try_piece(st, b) {
                    return Some(p);
                }
            }
        }
        best
    }

    /// Why the piece from `st` at sample `b` (not a vertical one) is refused, in the reference
    /// order of the checks (the reason a refusal with [`DEFERRED`] stands for), outside the
    /// work budget.
    fn reason(&self, st: &State, b: usize) -> &'static str {
        let work = std::cell::Cell::new(1);
        let ctx = Ctx {
            work: &work,
            reference: true,
            ..*self
        };
        ctx.try_piece(st, b).err().unwrap_or(DEFERRED)
    }

    /// Whether [`Self::search`] from `st` finds a piece (`search(st, cap, _).is_some()`),
    /// stopping at the first valid one. The search tries only samples `b` in
    /// `a + 1 ..= min(a + 64, cap)` (doubling to 64, bisection between two of them, the scan),
    /// and it returns a piece exactly when one of these is valid: with none valid during the
    /// doubling, the doubling has tried every power-of-two offset (and `cap`) and the scan
    /// tries every other. So trying them all, in the search's order, until one is valid gives
    /// the same answer without the bisection after it.
    fn exists(&self, st: &State, cap: usize) -> bool {
        let a = st.a;
        if cap <= a {
            return false;
        }
        // The doubling's samples (the last one `min(a + 64, cap)`), then the others once.
        let end = (a + 64).min(cap);
        let pow2 = (0..=6)
            .map(|i| a + (1usize << i))
            .take_while(|&b| b < end)
            .chain(std::iter::once(end));
        let rest = (a + 1..end).filter(|b| !(b - a).is_power_of_two());
        for b in pow2.chain(rest) {
            if self.try_piece(st, b).is_ok() {
                return true;
            }
        }
        false
    }

    /// Turn-free waypoints on the current line abeam samples between the end of the last turn
    /// and the tangent point ([`Self::try_vertical`]), after which [`Self::search`] finds a
    /// valid piece: a chain along the line (a long climb at the limit needs one every h_max),
    /// each the farthest valid one unless one of the [`VERTICAL_LOOKAHEAD`] farthest valid ones
    /// already lets the search continue. `budget` bounds the pieces tried.
    fn vertical_chain(&self, st: &State, cap: usize, budget: &mut usize) -> Option<Vec<Piece>> {
        let after = |next: &State| {
            let found = if self.reference {
                self.search(next, cap, &mut Why::new("")).is_some()
            } else {
                self.exists(next, cap)
            };
            found.then_some(())
        };
        self.vertical_chain_to(st, budget, VERTICAL_SEARCH_COST, after)
            .map(|(chain, ())| chain)
    }

    /// [`Self::vertical_chain`] with another aim: turn-free waypoints on the current line, each
    /// the farthest valid one unless one of the [`VERTICAL_LOOKAHEAD`] farthest valid ones
    /// already has `after(next state)` give something, and what it gave. A failed `after`
    /// counts `cost` pieces in `budget`.
    fn vertical_chain_to<T>(
        &self,
        st: &State,
        budget: &mut usize,
        cost: usize,
        after: impl Fn(&State) -> Option<T>,
    ) -> Option<(Vec<Piece>, T)> {
        let mut chain: Vec<Piece> = Vec::new();
        loop {
            let cur = chain.last().map_or(st, |p| &p.next);
            let mut farthest: Option<Piece> = None;
            let mut looked = 0;
            for b in (cur.win_lo..=cur.a).rev() {
                if *budget == 0 {
                    return None;
                }
                *budget -= 1;
                let Ok(p) = self.try_vertical(cur, b) else {
                    continue;
                };
                if let Some(t) = after(&p.next) {
                    chain.push(p);
                    return Some((chain, t));
                }
                *budget = budget.saturating_sub(cost.saturating_sub(1));
                if farthest.is_none() {
                    farthest = Some(p);
                }
                looked += 1;
                if looked >= VERTICAL_LOOKAHEAD {
                    break;
                }
            }
            // Each waypoint lies strictly ahead of the previous one on the line (the piece's
            // own check), so the chain ends.
            chain.push(farthest?);
        }
    }

    /// At a dead end: the mission finished from one of the latest states (the current one,
    /// then the stack's, newest first, as long as their tangent point lies within
    /// [`FINISH_REACH`] samples of the goal), with turn-free waypoints on its line before the
    /// piece to the goal when the altitude needs them (a crest before the last turn).
    ///
    /// The case it is for: a route ending in an arc of exactly R into the goal. From a state on
    /// that arc (its line tangent to the arc, its turn ending there) no fly-by turn reaches the
    /// goal: a turn of radius R starting `t` further along the line has the goal inside its
    /// circle while `t < 2R·sin Δ` (Δ the arc's angle from the tangent point to the goal), so
    /// only a turn starting at the state's own end fits, exactly (to rounding), and a later one
    /// cannot head for the goal (beyond `2R·sin Δ` the path is far off the route). The goal is
    /// reached from the straight before the arc, with one turn; when the altitude cannot
    /// follow from the last passage to that turn, the greedy takes a corner on the arc instead
    /// (a piece exists after it), and the backtracking spends itself on the arc's corners.
    /// Each state is tried once per construction (`tried`); the vertical waypoints draw on
    /// `vertical_left`. Returns the stack depth of the state finished from, its vertical
    /// waypoints and the goal piece.
    fn finish(
        &self,
        st: &State,
        stack: &[(State, usize)],
        tried: &mut Vec<(usize, usize, [u64; 8])>,
        vertical_left: &mut usize,
    ) -> Option<(usize, Vec<Piece>, Piece)> {
        let goal = self.pl.len() - 1;
        let states = std::iter::once((stack.len(), st))
            .chain(stack.iter().enumerate().rev().map(|(k, (s, _))| (k, s)));
        for (k, c) in states {
            // The stack's tangent points never increase downwards.
            if c.a + FINISH_REACH < goal {
                break;
            }
            let key = c.key();
            if tried.contains(&key) {
                continue;
            }
            tried.push(key);
            if let Ok(g) = self.try_piece(c, goal) {
                return Some((k, Vec::new(), g));
            }
            // Vertical waypoints on the same line do not help a piece refused horizontally.
            if !self.fits_horizontally(c, goal) {
                continue;
            }
            let mut budget = VERTICAL_BUDGET.min(*vertical_left);
            let before = budget;
            let found =
                self.vertical_chain_to(c, &mut budget, 1, |next| self.try_piece(next, goal).ok());
            *vertical_left -= before - budget;
            if let Some((chain, g)) = found {
                return Some((k, chain, g));
            }
        }
        None
    }

    /// At a dead end that [`Self::finish`] does not get past: the mission ended from one of the
    /// latest states (the current one, then the stack's, newest first, at most
    /// [`ENDING_STATES`] of them; the current one within [`ENDING_REACH_TURNS`] of the goal)
    /// with up to [`ENDING_CORNERS`] corners and the goal, the pieces built with one of
    /// [`ENDING_VARIANTS`] (see [`Ctx::ending`]).
    ///
    /// The case it is for: a route ending in an arc of exactly R turning more than
    /// [`CONSTRUCT_MAX_TURN_DEG`] into the goal. From the straight before it one turn is too
    /// sharp; corners whose lines are tangent to the arc fill their legs exactly, and the last
    /// one's turn ends exactly at the goal, so from a state on the arc the goal piece fits
    /// only to rounding (see [`Self::finish`]). A last leg turned back by a degree or two ends
    /// its turn ≈ 2 m per degree before the goal (the turn starting earlier only to second
    /// order, which a corner's line moved a little inwards, or outwards past a half-turn,
    /// gives room for), and the flown path stays within a few metres of the arc. The pieces
    /// are the construction's usual ones, with every check, and the mission is verified as
    /// any other. Each state is tried once per construction (`tried`).
    fn end_in_arc(
        &self,
        st: &State,
        stack: &[(State, usize)],
        tried: &mut Vec<(usize, usize, [u64; 8])>,
    ) -> Option<(usize, Vec<Piece>, Piece)> {
        let goal = self.pl.len() - 1;
        // Only at a dead end near the goal (elsewhere the backtracking's work is not spent).
        let reach = ENDING_REACH_TURNS * std::f64::consts::TAU * self.radius;
        if self.pl.s[goal] - self.pl.s[st.a] > reach {
            return None;
        }
        let states = std::iter::once((stack.len(), st))
            .chain(stack.iter().enumerate().rev().map(|(k, (s, _))| (k, s)))
            .take(ENDING_STATES);
        for (k, c) in states {
            let key = c.key();
            if tried.contains(&key) {
                continue;
            }
            tried.push(key);
            for ((shift, back_deg), even) in ENDING_VARIANTS
                .into_iter()
                .flat_map(|v| [(v, None), (v, Some(0.0)), (v, Some(1.0))])
            {
                let ctx = Ctx {
                    ending: (shift * self.eps, back_deg.to_radians()),
                    ..*self
                };
                let mut corners: Vec<Piece> = Vec::new();
                loop {
                    let cur = corners.last().map_or(c, |p| &p.next);
                    if let Ok(g) = ctx.try_piece(cur, goal) {
                        return Some((k, corners, g));
                    }
                    if corners.len() >= ENDING_CORNERS || self.work.get() == 0 {
                        break;
                    }
                    // The farthest corner, or (`even`) the farthest whose turn is at most an
                    // equal share of what is left, in as few corners as can turn it or one
                    // more (the corners' legs then fill alike; at exactly a half-turn in two
                    // corners moving their lines gives no room).
                    let cap = if let Some(more) = even {
                        let left = self.pl.theta[goal] - cur.theta;
                        let share =
                            (left.abs() / CONSTRUCT_MAX_TURN_DEG.to_radians()).ceil() + more;
                        let most = left.abs() / share.max(1.0) + 1e-9;
                        (cur.a + 1..goal)
                            .take_while(|&b| (self.pl.theta[b] - cur.theta).abs() <= most)
                            .last()
                            .unwrap_or(cur.a)
                    } else {
                        goal - 1
                    };
                    match ctx.search(cur, cap, &mut Why::new("")) {
                        Some(p) if !p.goal => corners.push(p),
                        _ => break,
                    }
                }
                if self.work.get() == 0 {
                    return None;
                }
            }
        }
        None
    }

    fn construct(&self) -> Result<(Vec<[f64; 3]>, Vec<f64>), ReduceError> {
        let pl = self.pl;
        let n = pl.len();
        let p0 = pl.xy(0);
        let mut st = State {
            p: p0,
            u: pl.tangent(0),
            theta: pl.theta[0],
            c_prev: p0,
            d_prev: 0.0,
            turn_prev: None,
            slack_prev: f64::INFINITY,
            a: 0,
            win_lo: 0,
            e: p0,
            s_e: 0.0,
            sigma_prev: 0.0,
            z_prev: pl.p[0][2],
            pending: Vec::new(),
        };
        let mut wps = vec![pl.p[0]];
        let mut turns = vec![0.0];
        // Pieces taken: the state before each, and the sample it ended at (for backtracking).
        let mut stack: Vec<(State, usize)> = Vec::new();
        let mut cap = n - 1;
        let mut backtracks = 0usize;
        let mut why = Why::new("no sample ahead");
        // The state of the search that refused the last piece, when its reason is deferred.
        let mut why_state: Option<State> = None;
        let mut furthest = 0usize;
        // What all vertical chains of this construction may try (bounds the time to give up).
        let mut vertical_left = (VERTICAL_PER_SAMPLE * n).max(4 * VERTICAL_BUDGET);
        // The states `finish` tried.
        let mut finish_tried = Vec::new();
        // The states `end_in_arc` tried.
        let mut ending_tried = Vec::new();
        let push_goal = |wps: &mut Vec<[f64; 3]>, turns: &mut Vec<f64>, piece: &Piece| {
            if piece.turn != 0.0 {
                wps.push(piece.corner);
                turns.push(piece.turn.to_degrees());
            }
            wps.push(piece.goal_wp);
            turns.push(0.0);
        };
        // Bound: every step either advances at least one sample or backtracks (limited).
        for _ in 0..(2 * n + MAX_BACKTRACKS) {
            furthest = furthest.max(st.a);
            why.fresh = false;
            let found = self.search(&st, cap, &mut why);
            if why.fresh {
                why_state = (why.text == DEFERRED).then(|| st.clone());
            }
            match found {
                Some(piece) if piece.goal => {
                    push_goal(&mut wps, &mut turns, &piece);
                    return Ok((wps, turns));
                }
                Some(piece) => {
                    wps.push(piece.corner);
                    turns.push(piece.turn.to_degrees());
                    let next = piece.next;
                    stack.push((std::mem::replace(&mut st, next), 0));
                    let b = st.a;
                    if let Some(top) = stack.last_mut() {
                        top.1 = b;
                    }
                    cap = n - 1;
                }
                None => {
                    // A turn-free waypoint behind the tangent point, ending the vertical segment
                    // where the profile needs it, when some piece is valid after it.
                    let mut budget = VERTICAL_BUDGET.min(vertical_left);
                    let chain = if self.vertical {
                        self.vertical_chain(&st, cap, &mut budget)
                    } else {
                        None
                    };
                    vertical_left -= VERTICAL_BUDGET.min(vertical_left) - budget;
                    if let Some(chain) = chain {
                        for piece in chain {
                            wps.push(piece.corner);
                            turns.push(0.0);
                            let b = st.a;
                            stack.push((std::mem::replace(&mut st, piece.next), b));
                        }
                        continue;
                    }
                    // Finish from a recent state near the goal (the route ends in a tight turn
                    // that only the straight before it reaches), before backtracking.
                    let finished = if self.vertical {
                        self.finish(&st, &stack, &mut finish_tried, &mut vertical_left)
                    } else {
                        None
                    };
                    let finished = finished
                        .map(|(k, chain, goal)| (k, chain, goal, false))
                        .or_else(|| {
                            self.end_in_arc(&st, &stack, &mut ending_tried)
                                .map(|(k, chain, goal)| (k, chain, goal, true))
                        });
                    if let Some((k, chain, goal, turns_in_chain)) = finished {
                        #[cfg(test)]
                        FINISHED.with(|f| f.set(f.get() + 1));
                        // One waypoint per stack entry after the start.
                        wps.truncate(k + 1);
                        turns.truncate(k + 1);
                        for piece in chain {
                            wps.push(piece.corner);
                            // The ending's corners turn; `finish`'s waypoints do not.
                            turns.push(if turns_in_chain {
                                piece.turn.to_degrees()
                            } else {
                                0.0
                            });
                        }
                        push_goal(&mut wps, &mut turns, &goal);
                        return Ok((wps, turns));
                    }
                    // Backtrack: end the previous piece earlier.
                    backtracks += 1;
                    let Some((prev, b_prev)) = stack.pop().filter(|_| backtracks <= MAX_BACKTRACKS)
                    else {
                        break;
                    };
                    wps.pop();
                    turns.pop();
                    st = prev;
                    // After HALVE_AFTER steps, halfway back (the search then takes the
                    // farthest valid piece before it): a few steps reach pieces much shorter,
                    // or the corners before.
                    cap = if backtracks > HALVE_AFTER && b_prev > st.a + 2 {
                        st.a + (b_prev - st.a) / 2
                    } else {
                        b_prev - 1
                    };
                }
            }
        }
        Err(ReduceError::NotReducible {
            distance_m: pl.s[furthest],
            radius_m: self.radius,
            tolerance_m: self.tol,
            why: match why_state {
                Some(s) if why.text == DEFERRED => self.reason(&s, why.b),
                _ => why.text,
            }
            .to_string(),
        })
    }
}

/// The reason of a refused piece left to [`Ctx::reason`] (the reference order's reason).
const DEFERRED: &str = "(deferred)";
/// What [`Ctx::try_piece_kind`] returns for a [`Kind::Horizontal`] piece that passed the
/// horizontal tests (no altitudes are computed, so there is no piece).
const HORIZONTAL_OK: &str = "(horizontal tests passed)";

/// Which piece [`Ctx::try_piece_kind`] builds and checks.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// The corner with the tangent line at the sample (or, on a straight stretch, a turn-free
    /// waypoint abeam it; the goal itself at the last sample): [`Ctx::try_piece`].
    Corner,
    /// A turn-free waypoint on the current line abeam the sample: [`Ctx::try_vertical`].
    Vertical,
    /// A `Corner` piece's horizontal tests only: [`Ctx::fits_horizontally`].
    Horizontal,
}

/// The reason the last piece of a search was refused, and its sample.
struct Why {
    text: &'static str,
    b: usize,
    /// Set by every refusal (the caller clears it).
    fresh: bool,
}

impl Why {
    fn new(text: &'static str) -> Self {
        Self {
            text,
            b: 0,
            fresh: false,
        }
    }
    fn set(&mut self, text: &'static str, b: usize) {
        self.text = text;
        self.b = b;
        self.fresh = true;
    }
}

/// Pieces [`Ctx::vertical_chain`] may try from one state (a search counts
/// [`VERTICAL_SEARCH_COST`]).
const VERTICAL_BUDGET: usize = 2000;
/// What a failed search after a vertical waypoint counts in the budgets (it tries up to
/// about 80 pieces, most of them failing early; counted low so that long climbs still find
/// their chain).
const VERTICAL_SEARCH_COST: usize = 9;
/// Pieces all of a construction's vertical chains may try, per planned sample (at least four
/// chains' worth).
const VERTICAL_PER_SAMPLE: usize = 4;
/// Valid vertical waypoints [`Ctx::vertical_chain`] tries the search after, at each step.
const VERTICAL_LOOKAHEAD: usize = 4;
#[cfg(test)]
thread_local! {
    /// Constructions of this thread that ended by [`Ctx::finish`] (for the tests).
    static FINISHED: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// How far (samples) before the goal the tangent points of the states [`Ctx::finish`] tries
/// may lie: the farthest a search from a state looks.
const FINISH_REACH: usize = 64;

/// The latest states [`Ctx::end_in_arc`] tries at one dead end.
const ENDING_STATES: usize = 6;
/// How far before the goal (in turns of the circle at R, along the route) the tangent point of
/// a dead end [`Ctx::end_in_arc`] starts from may lie (the states it tries from may lie
/// farther back).
const ENDING_REACH_TURNS: f64 = 1.0;
/// The corners [`Ctx::end_in_arc`] may put before the goal (a last arc of up to 360° at R in
/// corners of at most [`CONSTRUCT_MAX_TURN_DEG`]).
const ENDING_CORNERS: usize = 3;
/// The pieces [`Ctx::end_in_arc`] tries, in order: each corner's tangent line moved by this
/// fraction of `eps` (outwards when positive), and the last leg turned back by this many
/// degrees from the route's heading at the goal.
const ENDING_VARIANTS: [(f64, f64); 12] = [
    (0.0, 1.0),
    (-0.2, 1.0),
    (0.2, 1.0),
    (-0.2, 2.0),
    (0.4, 2.0),
    (-0.4, 3.0),
    (0.0, 3.0),
    (0.8, 4.0),
    (-0.8, 2.0),
    (0.8, 2.0),
    (-0.8, 3.0),
    (0.8, 3.0),
];

/// Pieces one [`reduce`] call may try, all its constructions together, per planned sample
/// (plus [`WORK_MIN`]): a mission that exists is found within about 15 per sample on the
/// measured pairs (Karakoram 42–57 km: 28–32 thousand pieces for 2 000–2 750 samples), and
/// a route that cannot be reduced is given up after a bounded time (before, ws2
/// across-the-divide tried eight constructions for 3–5 s).
const WORK_PER_SAMPLE: usize = 40;
/// The work floor for short routes.
const WORK_MIN: usize = 20_000;
/// Why a piece was refused when the work budget is spent.
const WORK_EXHAUSTED: &str = "the reducer's work budget is spent";

/// The internal tolerances [`reduce`] constructs at, as fractions of the user's, in turn until
/// one gives a mission that passes [`verify`] (all within the one work budget,
/// [`WORK_PER_SAMPLE`]). The steps 0.9 and 0.8 (session 10) are a fallback finer than 0.6:
/// without [`HALVE_AFTER`], the Karakoram trunk and godwin-austen routes of the finer altitude
/// guide reduced at 22.5 m with 139 and 168 waypoints instead of 161 at 15 m and 232 at 9 m.
const TOLERANCE_LADDER: [f64; 6] = [1.0, 0.9, 0.8, 0.6, 0.36, 0.216];

/// Backtracking steps after which the construction's backtracking halves the piece it refuses
/// (the previous piece then ends at most halfway from its state's tangent point to where it
/// ended) instead of ending it one sample earlier (session 10). On the Karakoram trunk and
/// godwin-austen routes of the finer altitude guide the dead end is at the top of a climb at
/// exactly the climb limit, and what gets past it is a much shorter piece one or more corners
/// back; one sample at a time, the 200 steps were spent on the last corner, mostly along one
/// straight line whose tangent points all give the same corner. After 30 steps (not from the
/// first: across-the-divide's mission would take one waypoint more) both reduce at 25 m (131
/// and 167 waypoints; they fell back to 15 m and 9 m, 161 and 232), and the missions of the
/// other measured pairs, which backtrack less, are byte-identical.
const HALVE_AFTER: usize = 30;

/// Backtracking steps the construction may take before giving up.
const MAX_BACKTRACKS: usize = 200;

fn check_params(aircraft: &Aircraft, tol: f64) -> Result<(), ReduceError> {
    if !(tol.is_finite() && (0.1..=10_000.0).contains(&tol)) {
        return Err(ReduceError::BadParameter(format!(
            "the waypoint tolerance must be between 0.1 and 10000 m, got {tol}"
        )));
    }
    aircraft
        .validate()
        .map_err(|e| ReduceError::BadParameter(e.to_string()))?;
    Ok(())
}

fn check_allowance(m: f64) -> Result<(), ReduceError> {
    if !(m.is_finite() && (0.0..=10_000.0).contains(&m)) {
        return Err(ReduceError::BadParameter(format!(
            "the waypoint climb allowance must be between 0 and 10000 m, got {m}"
        )));
    }
    Ok(())
}

/// The spacing (m) at which flown paths are checked: 1/16 cell (bilinear terrain between samples
/// a quarter cell apart rose 0.25 m above the tolerance on a route with transition arcs), at most
/// half the tolerance.
pub fn check_step(terrain: &Terrain, tolerance_m: f64) -> f64 {
    (terrain.cell_size() / 16.0)
        .min(tolerance_m / 2.0)
        .max(0.05)
}

/// Reduces `route` to a mission flown with fly-by turns at the aircraft's radius, within
/// `params.tolerance_m` of the route and above the safety margin on `terrain` (see the module
/// docs). The returned mission passed [`verify`].
pub fn reduce(
    route: &Route,
    terrain: &Terrain,
    aircraft: &Aircraft,
    params: &ReduceParams,
) -> Result<Mission, ReduceError> {
    reduce_in_order(route, terrain, aircraft, params, false)
}

/// [`reduce`], with the checks in the reference order when `reference` (see [`Ctx`]).
fn reduce_in_order(
    route: &Route,
    terrain: &Terrain,
    aircraft: &Aircraft,
    params: &ReduceParams,
    reference: bool,
) -> Result<Mission, ReduceError> {
    params.validate(aircraft)?;
    let pl = Planned::new(route, params.tolerance_m)?;
    let radius = aircraft.turn_radius_m();
    let mut last_error: Option<ReduceError> = None;
    // The first construction's failure names the user's tolerance and the place where the
    // route stops being followable: it is the one reported when every attempt fails.
    let mut first_error: Option<ReduceError> = None;
    let work = std::cell::Cell::new(WORK_PER_SAMPLE * pl.len() + WORK_MIN);
    let scratch = std::cell::RefCell::new(Scratch::default());
    for factor in TOLERANCE_LADDER {
        let tol = params.tolerance_m * factor;
        let ctx = Ctx {
            pl: &pl,
            terrain,
            aircraft,
            radius,
            tol,
            above: params.climb_allowance_m,
            step: check_step(terrain, tol),
            eps: tol / 4.0,
            vertical: true,
            work: &work,
            scratch: &scratch,
            reference,
            ending: (0.0, 0.0),
        };
        // With vertical waypoints first; without them (the greedy's choices differ, and the
        // backtracking alone finds some missions the vertical waypoints lead away from).
        let built = ctx.construct().or_else(|e| {
            Ctx {
                vertical: false,
                ..ctx
            }
            .construct()
            .map_err(|_| e)
        });
        let (wps, turns) = match built {
            Ok(w) => w,
            Err(e) => {
                first_error.get_or_insert_with(|| e.clone());
                last_error = Some(e);
                continue;
            }
        };
        let v = verify_allowing(
            route,
            &wps,
            terrain,
            aircraft,
            params.tolerance_m,
            params.climb_allowance_m,
        );
        match v.violation {
            None => {
                if wps.len() > params.max_waypoints {
                    return Err(ReduceError::TooMany {
                        needed: wps.len(),
                        max: params.max_waypoints,
                        tolerance_m: params.tolerance_m,
                    });
                }
                return Ok(Mission {
                    waypoints: wps,
                    turns_deg: turns,
                    report: v.report,
                });
            }
            Some(w) => {
                let e = ReduceError::Verification(w);
                first_error.get_or_insert_with(|| e.clone());
                last_error = Some(e);
            }
        }
        if work.get() == 0 {
            break;
        }
    }
    Err(first_error
        .or(last_error)
        .unwrap_or_else(|| ReduceError::Verification("no attempt".into())))
}

/// Re-expands `waypoints` with fly-by turns at the aircraft's radius and checks the flown path
/// against the planned `route` and `terrain`: horizontal distance to the route both ways and
/// altitude difference at the nearest route point within `tolerance_m`, clearance at least the
/// safety margin (less the checker's [`CLEARANCE_TOLERANCE_M`]) at every point at most 1/16 of a
/// cell apart, below the AGL ceiling if any, inside the map and off no-fly cells, climb and dive
/// between passages within the aircraft's angles, and altitude steps within h_max.
pub fn verify(
    route: &Route,
    waypoints: &[[f64; 3]],
    terrain: &Terrain,
    aircraft: &Aircraft,
    tolerance_m: f64,
) -> Verification {
    verify_allowing(route, waypoints, terrain, aircraft, tolerance_m, 0.0)
}

/// [`verify`] with an extra height `climb_allowance_m` allowed above the planned profile (the
/// flown altitude within `tolerance_m` below it and `tolerance_m + climb_allowance_m` above
/// it); every other check unchanged.
pub fn verify_allowing(
    route: &Route,
    waypoints: &[[f64; 3]],
    terrain: &Terrain,
    aircraft: &Aircraft,
    tolerance_m: f64,
    climb_allowance_m: f64,
) -> Verification {
    let radius = aircraft.turn_radius_m();
    let mut report = MissionReport {
        waypoints: waypoints.len(),
        planned_length_m: 0.0,
        flown_length_m: 0.0,
        waypoints_per_100km: f64::NAN,
        max_horizontal_deviation_m: f64::INFINITY,
        max_vertical_deviation_m: f64::INFINITY,
        max_above_m: f64::INFINITY,
        max_below_m: f64::INFINITY,
        climb_allowance_m,
        min_clearance_m: f64::NEG_INFINITY,
        max_climb_deg: 0.0,
        max_dive_deg: 0.0,
        max_altitude_step_m: 0.0,
        tolerance_m,
        turn_radius_m: radius,
    };
    let fail = |report: MissionReport, why: String| Verification {
        report,
        violation: Some(why),
    };
    if let Err(e) = check_params(aircraft, tolerance_m) {
        return fail(report, e.to_string());
    }
    if let Err(e) = check_allowance(climb_allowance_m) {
        return fail(report, e.to_string());
    }
    let pl = match Planned::new(route, tolerance_m) {
        Ok(p) => p,
        Err(e) => return fail(report, e.to_string()),
    };
    report.planned_length_m = pl.s[pl.len() - 1];
    report.waypoints_per_100km = waypoints.len() as f64 / report.planned_length_m.max(1e-9) * 1e5;
    let step = check_step(terrain, tolerance_m);
    let flown: FlownPath = match flyby::simulate(waypoints, radius, step) {
        Ok(f) => f,
        Err(e) => return fail(report, e.to_string()),
    };
    report.flown_length_m = flown.length_m();
    verify_flown(
        &pl,
        waypoints,
        &flown,
        terrain,
        aircraft,
        tolerance_m,
        report,
    )
}

fn verify_flown(
    pl: &Planned,
    waypoints: &[[f64; 3]],
    flown: &FlownPath,
    terrain: &Terrain,
    aircraft: &Aircraft,
    tol: f64,
    mut report: MissionReport,
) -> Verification {
    let n = pl.len();
    let m = waypoints.len();
    // Anchor of each waypoint: the planned sample nearest to where the waypoint is passed (the
    // middle of its turn, on the route when the mission follows it — not the corner itself,
    // which a route looping back may pass closer later), at or after the previous anchor, in
    // the first stretch of the route after it that comes within the tolerance of the passage:
    // the flown path follows the route in order, and a route passing near itself later (a
    // loop over a loop, the goal on a circle flown before) is not where the waypoint is.
    let mut anchor = vec![0usize; m];
    let mut from = 0usize;
    for (i, wp) in waypoints.iter().enumerate() {
        let k = flown
            .points
            .partition_point(|p| p.s < flown.passages[i])
            .min(flown.points.len().saturating_sub(1));
        let w = if i == 0 || i == m - 1 || flown.points.is_empty() {
            *wp
        } else {
            let p = &flown.points[k];
            [p.x, p.y, p.z]
        };
        let mut best = (f64::INFINITY, from);
        // Only as far along the route as the flown distance since the previous waypoint
        // allows (with room to spare), so that a route passing near itself is not skipped.
        let reach = if i == 0 {
            0.0
        } else {
            2.0 * (flown.passages[i] - flown.passages[i - 1]) + 4.0 * tol
        };
        let s_max = pl.s[from] + reach;
        let mut within = false;
        for j in from..n {
            if pl.s[j] > s_max {
                break;
            }
            let q = (w[0], w[1]);
            let d = norm(sub(pl.xy(j), q));
            if d < best.0 {
                best = (d, j);
            }
            // Within the tolerance of the sample or of the segment after it (samples may lie
            // farther apart than the tolerance).
            let near = d <= tol || (j + 1 < n && seg_dist(q, pl.xy(j), pl.xy(j + 1)).0 <= tol);
            if near {
                within = true;
            } else if within {
                break;
            }
        }
        anchor[i] = best.1;
        from = best.1;
    }
    anchor[m - 1] = n - 1;
    let mut violation: Option<String> = None;
    let note = |v: &mut Option<String>, w: String| {
        v.get_or_insert(w);
    };
    let mut hdev = 0.0f64;
    let mut vdev = 0.0f64;
    let mut above = 0.0f64;
    let mut below = 0.0f64;
    let mut minc = f64::INFINITY;
    let mut hint = 0;
    for p in &flown.points {
        let lo = anchor[p.segment.saturating_sub(1)];
        let hi = anchor[(p.segment + 2).min(m - 1)];
        let (d, zp) = pl.nearest_from(lo, hi, (p.x, p.y), &mut hint);
        hdev = hdev.max(d);
        vdev = vdev.max((p.z - zp).abs());
        above = above.max(p.z - zp);
        below = below.max(zp - p.z);
        match terrain.elevation_at(p.x, p.y) {
            Some(g) => {
                minc = minc.min(p.z - g);
                if let Some(c) = aircraft.max_agl_m {
                    if p.z - g > c + CLEARANCE_TOLERANCE_M {
                        note(
                            &mut violation,
                            format!(
                                "flown path {:.1} m above ground, over the AGL ceiling",
                                p.z - g
                            ),
                        );
                    }
                }
            }
            None => note(
                &mut violation,
                format!(
                    "flown path leaves the map or crosses no-fly cells at ({:.0} m, {:.0} m)",
                    p.x, p.y
                ),
            ),
        }
    }
    // Zones with a floor or a ceiling: the flown path (straight chords between its points)
    // stays out of their conservative bands.
    if terrain.bands().is_some() {
        let pts: Vec<[f64; 3]> = flown.points.iter().map(|p| [p.x, p.y, p.z]).collect();
        if ZONE_BAND.check_band_polyline(terrain, &pts).is_err() {
            note(
                &mut violation,
                "flown path enters the altitude band of a no-fly zone".to_string(),
            );
        }
    }
    // Planned samples near the flown path.
    let fpts: Vec<P2> = flown.points.iter().map(|p| (p.x, p.y)).collect();
    if fpts.len() < 2 {
        for j in 0..n {
            hdev = hdev.max(dist_to_polyline(&fpts, pl.xy(j)));
        }
    } else {
        // The same minimum as `dist_to_polyline`, through a grid over the flown segments.
        let fgrid = SegGrid::new(fpts, tol);
        let last = fgrid.points().len() - 1;
        let mut hint = 0;
        for j in 0..n {
            hdev = hdev.max(fgrid.nearest_from(pl.xy(j), 0, last, &mut hint).0.sqrt());
        }
    }
    report.max_horizontal_deviation_m = hdev;
    report.max_vertical_deviation_m = vdev;
    report.max_above_m = above;
    report.max_below_m = below;
    report.min_clearance_m = minc;
    for (i, pitch) in flown.segment_pitch(waypoints).into_iter().enumerate() {
        let deg = pitch.to_degrees();
        report.max_climb_deg = report.max_climb_deg.max(deg);
        report.max_dive_deg = report.max_dive_deg.max(-deg);
        report.max_altitude_step_m = report
            .max_altitude_step_m
            .max((waypoints[i + 1][2] - waypoints[i][2]).abs());
    }
    if hdev > tol + 1e-6 {
        note(
            &mut violation,
            format!("flown path {hdev:.1} m from the planned route, over the {tol} m tolerance"),
        );
    }
    let allowance = report.climb_allowance_m;
    if below > tol + 1e-6 {
        note(
            &mut violation,
            format!(
                "flown altitude {below:.1} m below the planned one, over the {tol} m tolerance"
            ),
        );
    }
    if above > tol + allowance + 1e-6 {
        note(
            &mut violation,
            format!(
                "flown altitude {above:.1} m above the planned one, over the {tol} m tolerance + {allowance} m allowance"
            ),
        );
    }
    if minc < aircraft.safety_margin_m - CLEARANCE_TOLERANCE_M {
        note(
            &mut violation,
            format!(
                "flown clearance {minc:.1} m below the {} m safety margin",
                aircraft.safety_margin_m
            ),
        );
    }
    if report.max_climb_deg > aircraft.max_climb_deg + ANGLE_TOLERANCE_DEG {
        note(
            &mut violation,
            format!("climbs at {:.2}° between waypoints", report.max_climb_deg),
        );
    }
    if report.max_dive_deg > aircraft.max_dive_deg + ANGLE_TOLERANCE_DEG {
        note(
            &mut violation,
            format!("dives at {:.2}° between waypoints", report.max_dive_deg),
        );
    }
    if report.max_altitude_step_m > aircraft.max_altitude_step_m + 1e-6 {
        note(
            &mut violation,
            format!(
                "altitude changes {:.1} m between waypoints, over h_max",
                report.max_altitude_step_m
            ),
        );
    }
    Verification { report, violation }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::{RouteSample, SearchStats};

    /// A straight 2 km route 100 m above flat terrain at 200 m, sampled every 10 m.
    fn straight() -> (Terrain, Route) {
        let t = Terrain::from_fn(120, 40, 25.0, "flat", |_, _| 200.0).unwrap();
        let samples: Vec<RouteSample> = (0..=200)
            .map(|i| {
                let x = 500.0 + 10.0 * i as f64;
                RouteSample {
                    x,
                    y: 500.0,
                    z: 300.0,
                    heading: std::f64::consts::FRAC_PI_2,
                    pitch: 0.0,
                    terrain: 200.0,
                    agl: 100.0,
                    s: 10.0 * i as f64,
                }
            })
            .collect();
        let route = Route {
            planner: "test".into(),
            waypoints: vec![[500.0, 500.0, 300.0], [2500.0, 500.0, 300.0]],
            samples,
            stats: SearchStats::default(),
        };
        (t, route)
    }

    #[test]
    fn climb_allowance_is_upward_only() {
        let (t, route) = straight();
        let a = Aircraft::default();
        let wps = |dz: f64| {
            vec![
                [500.0, 500.0, 300.0],
                [1500.0, 500.0, 300.0 + dz],
                [2500.0, 500.0, 300.0],
            ]
        };
        // 30 m above: over a 10 m tolerance, within 10 + 25.
        let v = verify_allowing(&route, &wps(30.0), &t, &a, 10.0, 0.0);
        assert!(
            v.violation.as_deref().is_some_and(|w| w.contains("above")),
            "{v:?}"
        );
        let v = verify_allowing(&route, &wps(30.0), &t, &a, 10.0, 25.0);
        assert_eq!(v.violation, None);
        assert!((v.report.max_above_m - 30.0).abs() < 1e-6, "{:?}", v.report);
        assert!(v.report.max_below_m.abs() < 1e-6, "{:?}", v.report);
        // 15 m below: the allowance does not help.
        let v = verify_allowing(&route, &wps(-15.0), &t, &a, 10.0, 100.0);
        assert!(
            v.violation.as_deref().is_some_and(|w| w.contains("below")),
            "{v:?}"
        );
        // `verify` is the allowance 0.
        assert_eq!(
            verify(&route, &wps(30.0), &t, &a, 10.0).violation,
            verify_allowing(&route, &wps(30.0), &t, &a, 10.0, 0.0).violation
        );
        // A bad allowance is a bad parameter.
        let mut p = ReduceParams::for_aircraft(&a);
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            p.climb_allowance_m = bad;
            assert!(matches!(
                reduce(&route, &t, &a, &p),
                Err(ReduceError::BadParameter(_))
            ));
        }
    }

    /// A planner-less route of `samples` (no waypoints, empty statistics).
    fn test_route(samples: Vec<RouteSample>) -> Route {
        Route {
            planner: "test".into(),
            waypoints: vec![],
            samples,
            stats: SearchStats::default(),
        }
    }

    /// A straight route over terrain that is level, then falls at exactly the dive limit to
    /// the goal, flown 50 m above it (the planned profile dives at the limit onto the goal).
    fn dive_to_goal(level_m: f64, dive_m: f64) -> (Terrain, Route, Aircraft) {
        let a = Aircraft::default();
        let td = a.max_dive_rad().tan();
        let x0 = 500.0;
        let ground = move |x: f64| {
            let s = x - x0;
            if s <= level_m {
                1000.0
            } else {
                1000.0 - td * (s - level_m).min(dive_m)
            }
        };
        let cols = ((level_m + dive_m + 1000.0) / 10.0) as usize;
        let t = Terrain::from_fn(cols, 100, 10.0, "dive", |x, _| ground(x)).unwrap();
        let n = ((level_m + dive_m) / 10.0) as usize;
        let samples: Vec<RouteSample> = (0..=n)
            .map(|i| {
                let x = x0 + 10.0 * i as f64;
                RouteSample {
                    x,
                    y: 500.0,
                    z: ground(x) + 50.0,
                    heading: std::f64::consts::FRAC_PI_2,
                    pitch: 0.0,
                    terrain: ground(x),
                    agl: 50.0,
                    s: 10.0 * i as f64,
                }
            })
            .collect();
        let route = test_route(samples);
        (t, route, a)
    }

    /// A straight route east over terrain that is level, climbs at `climb_deg` for `climb_m`,
    /// stays level for `crest_m`, then falls at `fall_deg` to the goal; `arc_deg` before the
    /// goal (after `lead_m` of the fall) the route turns left on an arc of exactly the
    /// aircraft's radius into the goal. Flown 50 m above the terrain, sampled every `step` m.
    fn crest_then_tight_last_turn(
        climb_deg: f64,
        climb_m: f64,
        crest_m: f64,
        fall_deg: f64,
        lead_m: f64,
        arc_deg: f64,
        step: f64,
    ) -> (Terrain, Route, Aircraft) {
        let a = Aircraft::default();
        let r = a.turn_radius_m();
        let (x0, y0, level) = (500.0, 500.0, 800.0);
        let x_fall = x0 + level + climb_m + crest_m;
        let top = 1000.0 + climb_deg.to_radians().tan() * climb_m;
        let ground = move |x: f64| {
            let u = x - x0;
            if u <= level {
                1000.0
            } else if u <= level + climb_m {
                1000.0 + climb_deg.to_radians().tan() * (u - level)
            } else if x <= x_fall {
                top
            } else {
                top - fall_deg.to_radians().tan() * (x - x_fall)
            }
        };
        let t = Terrain::from_fn(250, 100, 10.0, "crest", |x, _| ground(x)).unwrap();
        let x_arc = x_fall + lead_m;
        let mut xy = Vec::new();
        let k = ((x_arc - x0) / step).ceil() as usize;
        for i in 0..=k {
            xy.push((x0 + (x_arc - x0) * i as f64 / k as f64, y0));
        }
        let arc = arc_deg.to_radians();
        let m = (r * arc / step).ceil() as usize;
        for j in 1..=m {
            let phi = arc * j as f64 / m as f64;
            xy.push((x_arc + r * phi.sin(), y0 + r * (1.0 - phi.cos())));
        }
        let mut s = 0.0;
        let samples: Vec<RouteSample> = xy
            .iter()
            .enumerate()
            .map(|(i, &(x, y))| {
                if i > 0 {
                    s += (x - xy[i - 1].0).hypot(y - xy[i - 1].1);
                }
                RouteSample {
                    x,
                    y,
                    z: ground(x) + 50.0,
                    heading: 0.0,
                    pitch: 0.0,
                    terrain: ground(x),
                    agl: 50.0,
                    s,
                }
            })
            .collect();
        let route = test_route(samples);
        (t, route, a)
    }

    /// Regression (issue 12, session 10; the shape of ws1 upper-canyon with threats): a crest,
    /// then a fall onto the goal through a last turn at exactly R. The reducer gave up ("turns
    /// overlap on the leg"): the goal is reached only from the straight before the arc, after a
    /// turn-free waypoint at the crest, and the greedy took a corner on the arc instead.
    #[test]
    fn a_crest_before_a_tight_last_turn_reduces() {
        for (climb, lead, arc) in [(7.0, 80.0, 38.0), (7.0, 20.0, 60.0), (10.0, 20.0, 60.0)] {
            let (t, route, a) =
                crest_then_tight_last_turn(climb, 160.0, 0.0, 12.0, lead, arc, 7.45);
            let p = ReduceParams::for_aircraft(&a);
            let before = FINISHED.with(|f| f.get());
            let m =
                reduce(&route, &t, &a, &p).unwrap_or_else(|e| panic!("{climb} {lead} {arc}: {e}"));
            assert!(
                FINISHED.with(|f| f.get()) > before,
                "{climb} {lead} {arc}: not finished"
            );
            let v = verify(&route, &m.waypoints, &t, &a, p.tolerance_m);
            assert_eq!(v.violation, None, "{:?}", v.report);
            assert!(m.waypoints.len() <= 5, "{:?}", m.waypoints);
        }
    }

    /// The finish at a dead end ([`Ctx::finish`]) in both orders of the checks: the same
    /// missions or errors on the crest-and-tight-last-turn family.
    #[test]
    fn the_fast_order_of_the_checks_gives_the_reference_result_into_a_tight_last_turn() {
        let mut finished = 0;
        for climb in [7.0, 10.0] {
            for fall in [9.0, 12.0] {
                for lead in [20.0, 45.0, 80.0] {
                    for arc in [38.0, 60.0] {
                        let (t, route, a) =
                            crest_then_tight_last_turn(climb, 160.0, 0.0, fall, lead, arc, 7.45);
                        let p = ReduceParams::for_aircraft(&a);
                        let before = FINISHED.with(|f| f.get());
                        let fast = reduce_in_order(&route, &t, &a, &p, false);
                        finished += usize::from(FINISHED.with(|f| f.get()) > before);
                        let reference = reduce_in_order(&route, &t, &a, &p, true);
                        assert_eq!(fast, reference, "{climb} {fall} {lead} {arc}");
                    }
                }
            }
        }
        assert!(finished >= 3, "{finished} finished");
    }

    #[test]
    fn dive_at_the_limit_onto_the_goal_reduces() {
        let (t, route, a) = dive_to_goal(1500.0, 700.0);
        let p = ReduceParams::for_aircraft(&a);
        let m = reduce(&route, &t, &a, &p).unwrap();
        let v = verify(&route, &m.waypoints, &t, &a, p.tolerance_m);
        assert_eq!(v.violation, None, "{:?}", v.report);
        assert!(m.waypoints.len() <= 10, "{:?}", m.waypoints);
    }

    #[test]
    fn an_irreducible_route_reports_the_requested_tolerance_within_the_work_budget() {
        // A right-angle corner on the straight route: no fly-by turn at 120 m follows it
        // within 1 m.
        let (t, mut route) = straight();
        for (i, q) in route.samples.iter_mut().enumerate().skip(100) {
            q.x = 1500.0;
            q.y = 500.0 + 10.0 * (i - 100) as f64;
        }
        let a = Aircraft::default();
        let mut p = ReduceParams::for_aircraft(&a);
        p.tolerance_m = 1.0;
        let e = reduce(&route, &t, &a, &p).unwrap_err();
        match &e {
            ReduceError::NotReducible { tolerance_m, .. } => assert_eq!(*tolerance_m, 1.0),
            other => panic!("{other:?}"),
        }
        assert!(e.to_string().contains("--waypoint-tolerance"), "{e}");
        // Every construction shares one budget: with none left, each refuses at once.
        let pl = Planned::new(&route, 1.0).unwrap();
        let work = std::cell::Cell::new(0);
        let scratch = std::cell::RefCell::new(Scratch::default());
        let ctx = Ctx {
            pl: &pl,
            terrain: &t,
            aircraft: &a,
            radius: a.turn_radius_m(),
            tol: 1.0,
            above: 0.0,
            step: check_step(&t, 1.0),
            eps: 0.25,
            vertical: true,
            work: &work,
            scratch: &scratch,
            reference: false,
            ending: (0.0, 0.0),
        };
        match ctx.construct() {
            Err(ReduceError::NotReducible { why, .. }) => assert_eq!(why, WORK_EXHAUSTED),
            other => panic!("{other:?}"),
        }
    }

    /// Random routes (straights and arcs of radius ≥ R over rolling terrain, the profile
    /// following the terrain at about the margin, sometimes steeper than the climb limit):
    /// the checks in the fast order give exactly the reference order's result — the same
    /// mission, or the same error with the same reason.
    #[test]
    fn the_fast_order_of_the_checks_gives_the_reference_result() {
        let mut x = 0x9e37_79b9_7f4a_7c15_u64;
        let mut rnd = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as f64 / u64::MAX as f64
        };
        let a = Aircraft::default();
        let (mut ok, mut err) = (0, 0);
        for case in 0..64 {
            let amp = 5.0 + 250.0 * rnd();
            let (kx, ky) = (250.0 + 750.0 * rnd(), 250.0 + 750.0 * rnd());
            let t = Terrain::from_fn(240, 240, 25.0, "rolling", |x, y| {
                500.0 + amp * ((x / kx).sin() + (y / ky).cos())
            })
            .unwrap();
            // Straights and arcs (curvature up to 1 / 125 m), sampled every 8 m.
            let (mut px, mut py, mut h) = (3000.0, 3000.0, std::f64::consts::TAU * rnd());
            let mut xy = vec![(px, py)];
            for _ in 0..2 + (rnd() * 4.0) as usize {
                let len = 150.0 + 600.0 * rnd();
                let k = if rnd() < 0.3 {
                    0.0
                } else {
                    (2.0 * rnd() - 1.0) / 125.0
                };
                for _ in 0..(len / 8.0) as usize {
                    h += k * 8.0;
                    px += 8.0 * h.cos();
                    py += 8.0 * h.sin();
                    xy.push((px, py));
                }
            }
            if !xy.iter().all(|p| t.contains(p.0, p.1)) {
                continue;
            }
            let lift = 52.0 + 10.0 * rnd();
            let mut s = 0.0;
            let samples: Vec<RouteSample> = xy
                .iter()
                .enumerate()
                .map(|(i, &(x, y))| {
                    if i > 0 {
                        s += (x - xy[i - 1].0).hypot(y - xy[i - 1].1);
                    }
                    let g = t.elevation_at(x, y).unwrap();
                    RouteSample {
                        x,
                        y,
                        z: g + lift,
                        heading: 0.0,
                        pitch: 0.0,
                        terrain: g,
                        agl: lift,
                        s,
                    }
                })
                .collect();
            let route = test_route(samples);
            let mut p = ReduceParams::for_aircraft(&a);
            p.tolerance_m = 1.0 + 37.0 * rnd();
            let fast = reduce_in_order(&route, &t, &a, &p, false);
            let reference = reduce_in_order(&route, &t, &a, &p, true);
            assert_eq!(fast, reference, "case {case}");
            match fast {
                Ok(_) => ok += 1,
                Err(_) => err += 1,
            }
        }
        // Both outcomes were compared.
        assert!(ok >= 5 && err >= 5, "{ok} reduced, {err} refused");
    }

    #[test]
    fn straight_route_reduces_to_its_ends_with_any_allowance() {
        let (t, route) = straight();
        let a = Aircraft::default();
        for m in [0.0, 25.0] {
            let mut p = ReduceParams::for_aircraft(&a);
            p.climb_allowance_m = m;
            let mission = reduce(&route, &t, &a, &p).unwrap();
            assert!(mission.waypoints.len() <= 3, "{:?}", mission.waypoints);
            assert_eq!(mission.report.climb_allowance_m, m);
        }
    }

    /// A route 100 m above flat terrain: `before_m` east from (2000, 2000), a left arc of
    /// exactly the default aircraft's radius through `turn_deg`, then `after_m` straight, sampled
    /// about every 6 m.
    fn turn_at_r(turn_deg: f64, before_m: f64, after_m: f64) -> (Terrain, Route, Aircraft) {
        turn_at(1.0, turn_deg, before_m, after_m)
    }

    /// [`turn_at_r`] with an arc of `r_factor` times the radius.
    fn turn_at(
        r_factor: f64,
        turn_deg: f64,
        before_m: f64,
        after_m: f64,
    ) -> (Terrain, Route, Aircraft) {
        let a = Aircraft::default();
        let r = r_factor * a.turn_radius_m();
        let t = Terrain::from_fn(200, 200, 25.0, "flat", |_, _| 200.0).unwrap();
        let (mut x, mut y, mut h) = (2000.0, 2000.0, 0.0f64);
        let mut xy = vec![(x, y)];
        let straight = |xy: &mut Vec<(f64, f64)>, x: &mut f64, y: &mut f64, h: f64, l: f64| {
            let k = (l / 6.0).ceil() as usize;
            for _ in 0..k {
                *x += l / k as f64 * h.cos();
                *y += l / k as f64 * h.sin();
                xy.push((*x, *y));
            }
        };
        straight(&mut xy, &mut x, &mut y, h, before_m);
        let arc = turn_deg.to_radians();
        let k = (r * arc / 6.0).ceil() as usize;
        let (cx, cy) = (x - r * h.sin(), y + r * h.cos());
        let phi0 = h - std::f64::consts::FRAC_PI_2;
        for j in 1..=k {
            let phi = phi0 + arc * j as f64 / k as f64;
            xy.push((cx + r * phi.cos(), cy + r * phi.sin()));
        }
        (x, y) = *xy.last().unwrap();
        h += arc;
        straight(&mut xy, &mut x, &mut y, h, after_m);
        let mut s = 0.0;
        let samples = xy
            .iter()
            .enumerate()
            .map(|(i, &(x, y))| {
                if i > 0 {
                    s += (x - xy[i - 1].0).hypot(y - xy[i - 1].1);
                }
                RouteSample {
                    x,
                    y,
                    z: 300.0,
                    heading: 0.0,
                    pitch: 0.0,
                    terrain: 200.0,
                    agl: 100.0,
                    s,
                }
            })
            .collect();
        (t, test_route(samples), a)
    }

    /// The largest horizontal distance between the re-expanded `waypoints` and the route, both
    /// ways, each flown point measured against the route's stretch a similar distance along
    /// (within 10 % + 200 m: the route crosses itself), by brute force.
    fn ordered_deviation(route: &Route, waypoints: &[[f64; 3]], radius: f64) -> f64 {
        let flown = flyby::simulate(waypoints, radius, 2.0).unwrap();
        let q = &route.samples;
        let mut worst = 0.0f64;
        for p in &flown.points {
            let d = q
                .windows(2)
                .filter(|w| (w[0].s - p.s).abs() <= 0.1 * p.s + 200.0)
                .map(|w| seg_dist((p.x, p.y), (w[0].x, w[0].y), (w[1].x, w[1].y)).0)
                .fold(f64::INFINITY, f64::min);
            worst = worst.max(d);
        }
        let fp: Vec<P2> = flown.points.iter().map(|p| (p.x, p.y)).collect();
        for s in q {
            worst = worst.max(dist_to_polyline(&fp, (s.x, s.y)));
        }
        worst
    }

    /// A single turn at exactly R of 150°, 200° and 270° between straights (past 180° the
    /// route comes back near itself, at 270° the last straight crosses the first): reduced at
    /// the default tolerance into corners of at most 120° each, the re-expanded mission within
    /// the tolerance of the route in order, and `verify` agrees.
    /// Reduces `route` at the default tolerance and checks the mission: the turns add up to
    /// `turn_deg`, none over [`CONSTRUCT_MAX_TURN_DEG`], at most `most` waypoints, the
    /// re-expanded path within the tolerance of the route in order, and `verify` agrees.
    fn reduces_around(t: &Terrain, route: &Route, a: &Aircraft, turn_deg: f64, most: usize) {
        let p = ReduceParams::for_aircraft(a);
        let m = reduce(route, t, a, &p).unwrap_or_else(|e| panic!("{turn_deg}°: {e}"));
        let total: f64 = m.turns_deg.iter().sum();
        assert!(
            (total - turn_deg).abs() < 1.0,
            "{turn_deg}°: {:?}",
            m.turns_deg
        );
        assert!(
            m.turns_deg
                .iter()
                .all(|d| d.abs() <= CONSTRUCT_MAX_TURN_DEG + 1e-9),
            "{turn_deg}°: {:?}",
            m.turns_deg
        );
        assert!(m.waypoints.len() <= most, "{turn_deg}°: {:?}", m.waypoints);
        let dev = ordered_deviation(route, &m.waypoints, a.turn_radius_m());
        assert!(dev <= p.tolerance_m + 0.05, "{turn_deg}°: {dev:.1} m off");
        let v = verify(route, &m.waypoints, t, a, p.tolerance_m);
        assert_eq!(v.violation, None, "{turn_deg}°: {:?}", v.report);
    }

    /// A single turn at exactly R of 150°, 200° and 270° between straights (past 180° the
    /// route comes back near itself, at 270° the last straight crosses the first): split into
    /// corners of at most 120°. With a short last straight (30 m) the goal lies a fraction of
    /// a metre off the last corner's line and the last leg heading to it changes that corner's
    /// turn: on an arc at R, whose turns fill their legs exactly, the 270° turn's mission failed
    /// its check ("the fly-by turns at waypoints 2 and 3 need 238.8 m of the 238.8 m leg").
    #[test]
    fn single_large_turns_at_r_reduce() {
        for after in [800.0, 30.0] {
            for turn in [150.0, 200.0, 270.0] {
                let (t, route, a) = turn_at_r(turn, 800.0, after);
                let corners = (turn / CONSTRUCT_MAX_TURN_DEG).ceil() as usize;
                reduces_around(&t, &route, &a, turn, corners + 4);
            }
        }
    }

    /// Loops past a full turn on arcs a little wider than R (1.1 R through 400°, 1.2 R through
    /// 380°): the end of the loop passes close to where it began. `verify` anchored a waypoint
    /// at the start of the loop to the route's nearest sample, on the loop's end, and then
    /// measured the whole loop against its end ("flown path 284.2 m from the planned route"),
    /// so a correct construction was refused at every tolerance.
    #[test]
    fn loops_past_a_full_turn_reduce() {
        for (rf, turn, after) in [
            (1.1, 400.0, 100.0),
            (1.2, 380.0, 400.0),
            (1.17, 420.0, 30.0),
        ] {
            let (t, route, a) = turn_at(rf, turn, 800.0, after);
            reduces_around(&t, &route, &a, turn, 10);
        }
    }

    /// A route ending in an arc of exactly R of 130°, 150°, 180°, 200° and 270° into the goal (no last
    /// straight): from the straight one turn is too sharp, from a state on the arc the goal
    /// piece fits only to rounding, so every construction gave up ("turns overlap on the leg").
    /// [`Ctx::end_in_arc`] ends it with corners inside the arc and a last leg turned back a
    /// little; the mission is within the tolerance in order and `verify` agrees.
    #[test]
    fn last_arcs_at_r_into_the_goal_reduce() {
        for turn in [130.0, 150.0, 180.0, 200.0, 270.0] {
            let (t, route, a) = turn_at_r(turn, 800.0, 0.0);
            let corners = (turn / CONSTRUCT_MAX_TURN_DEG).ceil() as usize;
            let p = ReduceParams::for_aircraft(&a);
            let m = reduce(&route, &t, &a, &p).unwrap_or_else(|e| panic!("{turn}°: {e}"));
            assert!(
                m.waypoints.len() <= corners + 3,
                "{turn}°: {:?}",
                m.turns_deg
            );
            assert!(
                m.turns_deg
                    .iter()
                    .all(|d| d.abs() <= CONSTRUCT_MAX_TURN_DEG + 1e-9),
                "{turn}°: {:?}",
                m.turns_deg
            );
            let dev = ordered_deviation(&route, &m.waypoints, a.turn_radius_m());
            assert!(dev <= p.tolerance_m + 0.05, "{turn}°: {dev:.1} m off");
            let v = verify(&route, &m.waypoints, &t, &a, p.tolerance_m);
            assert_eq!(v.violation, None, "{turn}°: {:?}", v.report);
            eprintln!("{turn}°: {:?}, {dev:.1} m", m.turns_deg);
        }
    }
}
