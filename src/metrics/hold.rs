//! Holds (loiters) at mission waypoints, checked independently of any planner.
//!
//! # The model
//! A hold at a waypoint `C` is flown as the autopilot flies `MAV_CMD_NAV_LOITER_TIME` (19) with
//! a positive radius: the vehicle reaches `C`, goes out to the circle of radius `r` centred on
//! `C` and circles **clockwise** at the waypoint's altitude `z` for the hold's time, then
//! (param2 = 1, "heading required") keeps circling until its heading points at the next
//! mission waypoint `N` and leaves on that tangent, straight to `N` (param4 = 1: the track to
//! `N` starts at the exit point), the altitude changing linearly from `z` to `N`'s. `r` is the
//! aircraft's minimum turning radius at the loiter's airspeed (the arriving leg's), or a given
//! larger radius.
//!
//! # The check (conservative)
//! - **The disk** of radius `r + tolerance` around `C` (the tolerance is the mission's
//!   waypoint tolerance: how far the vehicle may be from the planned route on arrival) holds
//!   the arrival, the whole circle whichever point it joins, and any overshoot up to the
//!   tolerance. Every point of a square lattice over the disk (spacing a quarter of the finer
//!   of the workspace cell and the source DEM spacing, as the route checker samples chords;
//!   the circle's boundary sampled as finely) must be on the map with `z` at least the safety
//!   margin above the workspace terrain **and** the source DEM ([`crate::terrain::SourceDem`])
//!   within [`super::CLEARANCE_TOLERANCE_M`], and within the AGL ceiling over the lowest
//!   ground; `z` must be under the maximum altitude MSL.
//! - **No-fly zones**: the disk must not meet any zone polygon, exactly (the centre inside a
//!   polygon, or an edge closer than the disk's radius), whatever the zone's floor and ceiling
//!   (conservative: the planners fly under a zone's floor or over its ceiling, the hold check
//!   keeps the whole column clear).
//! - **The exit** tangent from the circle to `N` must exist (`N` outside the circle) and its
//!   band of half-width `tolerance` is checked the same way (terrain on a lattice along and
//!   across it at the linear altitude, zones exactly as a capsule), with its climb or dive
//!   within the aircraft's angles.
//! - The radius must not be tighter than the aircraft's at the loiter's airspeed.
//!
//! What the check does not model: wind (the circle drifts with it), the autopilot's own entry
//! and exit transitions beyond the tolerance, and a loiter altitude other than the waypoint's.

use serde::Serialize;

use super::{ANGLE_TOLERANCE_DEG, CLEARANCE_TOLERANCE_M, TURN_RADIUS_TOLERANCE};
use crate::plan::Aircraft;
use crate::terrain::Terrain;

/// Largest number of lattice points along one side of a checked square (bounds the work of a
/// hold with a large radius: the spacing grows instead).
pub const MAX_LATTICE_SIDE: usize = 2000;

/// A hold at a mission waypoint, in workspace coordinates.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Hold {
    /// The waypoint, in words, for messages ("waypoint 2", "the goal").
    pub name: String,
    /// Centre (workspace metres) and altitude MSL (m) of the loiter: the mission waypoint.
    pub center: [f64; 3],
    /// Loiter radius (m).
    pub radius_m: f64,
    /// Time on the circle (s).
    pub time_s: f64,
    /// Airspeed of the loiter (m/s): the arriving leg's.
    pub airspeed_mps: f64,
    /// The next mission waypoint `[x, y, z]`, left toward on the exit tangent; `None` at the
    /// goal.
    pub next: Option<[f64; 3]>,
}

impl Hold {
    /// The time the hold adds to the flight (s): out from the centre to the circle (`r`), the
    /// hold's time on it, and — when it goes on to a next waypoint — at most one more turn
    /// (`2πr`) until the heading points at it (an upper bound: the exact share depends on
    /// where the circle was joined).
    pub fn added_time_s(&self) -> f64 {
        let r = self.radius_m;
        let turn = if self.next.is_some() {
            std::f64::consts::TAU * r
        } else {
            0.0
        };
        self.time_s + (r + turn) / self.airspeed_mps
    }

    /// The exit point on the clockwise circle whose tangent passes through `next` (workspace
    /// metres); `None` when `next` is inside the circle (or there is none).
    pub fn exit_point(&self) -> Option<(f64, f64)> {
        let n = self.next?;
        let (cx, cy, r) = (self.center[0], self.center[1], self.radius_m);
        let (dx, dy) = (n[0] - cx, n[1] - cy);
        let d = dx.hypot(dy);
        if d <= r {
            return None;
        }
        let phi = dy.atan2(dx);
        let alpha = (r / d).acos();
        // Clockwise: at angle θ on the circle the velocity is (sin θ, −cos θ).
        [phi + alpha, phi - alpha]
            .into_iter()
            .map(|t| (t, (cx + r * t.cos(), cy + r * t.sin())))
            .find(|&(t, p)| (n[0] - p.0) * t.sin() - (n[1] - p.1) * t.cos() > 0.0)
            .map(|(_, p)| p)
    }
}

/// The verdict on one hold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HoldCheck {
    /// The waypoint, in words.
    pub name: String,
    /// Smallest clearance over the disk and the exit band (m, the lower of workspace and
    /// source DEM).
    pub min_clearance_m: f64,
    /// The lowest altitude MSL (m) at which the circle and its disk would keep the safety
    /// margin (highest terrain under the disk + margin).
    pub needed_altitude_m: f64,
    /// Every violation in words (`; `-separated) after the waypoint's name; `None` when the hold
    /// can be flown.
    pub violation: Option<String>,
}

/// Terrain over a set of points: highest and lowest ground (both DEMs), and whether every
/// point is on the map.
#[derive(Debug, Clone, Copy)]
struct Ground {
    high: f64,
    low: f64,
    on_map: bool,
}

impl Ground {
    fn new() -> Self {
        Self {
            high: f64::NEG_INFINITY,
            low: f64::INFINITY,
            on_map: true,
        }
    }

    fn add(&mut self, terrain: &Terrain, x: f64, y: f64) {
        match terrain.elevation_at(x, y) {
            Some(g) => {
                self.high = self.high.max(g);
                self.low = self.low.min(g);
            }
            None => self.on_map = false,
        }
        if let Some(src) = terrain.source() {
            match src.elevation_at(x, y) {
                Some(g) => {
                    self.high = self.high.max(g);
                    self.low = self.low.min(g);
                }
                None => self.on_map = false,
            }
        }
    }
}

/// The lattice spacing for a square of side `side` (m).
fn spacing(terrain: &Terrain, side: f64) -> f64 {
    let fine = terrain.source().map_or(terrain.cell_size(), |s| {
        s.spacing_m().min(terrain.cell_size())
    }) / 4.0;
    fine.max(side / MAX_LATTICE_SIDE as f64)
}

/// The ground under the disk of radius `rad` around `(cx, cy)`: a lattice over it and its
/// boundary.
fn disk_ground(terrain: &Terrain, cx: f64, cy: f64, rad: f64) -> Ground {
    let mut g = Ground::new();
    let h = spacing(terrain, 2.0 * rad);
    let n = (rad / h).ceil() as i64;
    for i in -n..=n {
        for j in -n..=n {
            let (dx, dy) = (i as f64 * h, j as f64 * h);
            if dx.hypot(dy) <= rad {
                g.add(terrain, cx + dx, cy + dy);
            }
        }
    }
    let m = ((std::f64::consts::TAU * rad / h).ceil() as usize).clamp(8, 4 * MAX_LATTICE_SIDE);
    for k in 0..m {
        let t = std::f64::consts::TAU * k as f64 / m as f64;
        g.add(terrain, cx + rad * t.cos(), cy + rad * t.sin());
    }
    g
}

/// Distance from `p` to the segment `a`–`b`.
fn point_segment(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (vx, vy) = (b.0 - a.0, b.1 - a.1);
    let l2 = vx * vx + vy * vy;
    let t = if l2 > 0.0 {
        (((p.0 - a.0) * vx + (p.1 - a.1) * vy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p.0 - a.0 - t * vx).hypot(p.1 - a.1 - t * vy)
}

/// True when the segments `a`–`b` and `c`–`d` cross or touch.
fn segments_meet(a: (f64, f64), b: (f64, f64), c: (f64, f64), d: (f64, f64)) -> bool {
    let cross = |o: (f64, f64), p: (f64, f64), q: (f64, f64)| {
        (p.0 - o.0) * (q.1 - o.1) - (p.1 - o.1) * (q.0 - o.0)
    };
    let (d1, d2) = (cross(c, d, a), cross(c, d, b));
    let (d3, d4) = (cross(a, b, c), cross(a, b, d));
    (d1 * d2 <= 0.0) && (d3 * d4 <= 0.0) && !(d1 == 0.0 && d2 == 0.0 && d3 == 0.0 && d4 == 0.0)
}

/// Distance between the segments `a`–`b` and `c`–`d`.
fn segment_segment(a: (f64, f64), b: (f64, f64), c: (f64, f64), d: (f64, f64)) -> f64 {
    if segments_meet(a, b, c, d) {
        return 0.0;
    }
    point_segment(a, c, d)
        .min(point_segment(b, c, d))
        .min(point_segment(c, a, b))
        .min(point_segment(d, a, b))
}

/// The first zone of `terrain`'s airspace within `rad` of the segment `a`–`b` (a disk when
/// `a == b`), exactly: an end inside a polygon or an edge closer than `rad`.
fn zone_near(terrain: &Terrain, a: (f64, f64), b: (f64, f64), rad: f64) -> Option<String> {
    let zones = terrain.airspace()?;
    for z in &zones.zones {
        if z.contains(a.0, a.1) || z.contains(b.0, b.1) {
            return Some(z.name.clone());
        }
        for poly in &z.polygons {
            for ring in poly {
                for (k, &p) in ring.iter().enumerate() {
                    let q = ring[(k + 1) % ring.len()];
                    if segment_segment(a, b, p, q) <= rad {
                        return Some(z.name.clone());
                    }
                }
            }
        }
    }
    None
}

/// Checks `hold` on `terrain` for `aircraft` (its safety margin, ceilings, climb and dive; the
/// turning radius at the hold's airspeed) with the mission's waypoint `tolerance_m` (see the
/// module docs).
pub fn check(hold: &Hold, terrain: &Terrain, aircraft: &Aircraft, tolerance_m: f64) -> HoldCheck {
    let name = &hold.name;
    let [cx, cy, z] = hold.center;
    let tol = tolerance_m.max(0.0);
    let rad = hold.radius_m + tol;
    let margin = aircraft.safety_margin_m;
    let mut out = HoldCheck {
        name: name.clone(),
        min_clearance_m: f64::NAN,
        needed_altitude_m: f64::NAN,
        violation: None,
    };
    // Every violation found, in order, after the waypoint's name.
    let mut fail = |out: &mut HoldCheck, why: String| {
        out.violation = Some(match out.violation.take() {
            None => format!("hold at {name}: {why}"),
            Some(v) => format!("{v}; {why}"),
        });
    };
    let bad_number = ![cx, cy, z, hold.radius_m, hold.time_s, hold.airspeed_mps]
        .iter()
        .all(|v| v.is_finite())
        || hold.radius_m <= 0.0
        || hold.airspeed_mps <= 0.0;
    if bad_number {
        fail(
            &mut out,
            "its centre, radius or airspeed is not a valid number".into(),
        );
        return out;
    }
    let at_speed = Aircraft {
        airspeed_mps: hold.airspeed_mps,
        ..*aircraft
    };
    let r_min = at_speed.turn_radius_m();
    if hold.radius_m < r_min * (1.0 - TURN_RADIUS_TOLERANCE) {
        fail(
            &mut out,
            format!(
                "the loiter radius {:.1} m is tighter than the aircraft's minimum turning radius \
                 {r_min:.1} m at {:.1} m/s",
                hold.radius_m, hold.airspeed_mps
            ),
        );
    }
    let disk = disk_ground(terrain, cx, cy, rad);
    out.min_clearance_m = z - disk.high;
    out.needed_altitude_m = disk.high + margin;
    if !disk.on_map {
        fail(
            &mut out,
            format!(
                "the loiter circle (radius {:.0} m + tolerance {tol:.0} m) leaves the map or \
                 crosses no-fly cells",
                hold.radius_m
            ),
        );
    }
    if z - disk.high < margin - CLEARANCE_TOLERANCE_M {
        fail(
            &mut out,
            format!(
                "the loiter circle (radius {:.0} m + tolerance {tol:.0} m at {z:.0} m MSL) clears \
                 the terrain by only {:.1} m (safety margin {margin:.0} m): it needs an altitude \
                 of at least {:.0} m MSL",
                hold.radius_m,
                z - disk.high,
                disk.high + margin
            ),
        );
    }
    if let Some(c) = aircraft
        .max_agl_m
        .filter(|&c| z - disk.low > c + CLEARANCE_TOLERANCE_M)
    {
        fail(
            &mut out,
            format!(
                "the loiter circle at {z:.0} m MSL is {:.0} m above the lowest ground under it, \
                 above the AGL ceiling {c:.0} m",
                z - disk.low
            ),
        );
    }
    if let Some(c) = aircraft
        .max_msl_m
        .filter(|&c| z > c + CLEARANCE_TOLERANCE_M)
    {
        fail(
            &mut out,
            format!("the loiter altitude {z:.0} m is above the maximum altitude MSL {c:.0} m"),
        );
    }
    if let Some(zone) = zone_near(terrain, (cx, cy), (cx, cy), rad) {
        fail(
            &mut out,
            format!(
                "the loiter circle (radius {:.0} m + tolerance {tol:.0} m) enters the no-fly zone \
                 '{zone}'",
                hold.radius_m
            ),
        );
    }
    if let Some(n) = hold.next {
        match hold.exit_point() {
            None => fail(
                &mut out,
                format!(
                    "the next waypoint is {:.0} m from the centre, inside the loiter radius \
                     {:.0} m: no exit tangent toward it",
                    (n[0] - cx).hypot(n[1] - cy),
                    hold.radius_m
                ),
            ),
            Some(t) => check_exit(hold, terrain, aircraft, tol, t, n, &mut out, &mut fail),
        }
    }
    out
}

/// The exit band from `t` to `n` (see [`check`]).
#[allow(clippy::too_many_arguments)]
fn check_exit(
    hold: &Hold,
    terrain: &Terrain,
    aircraft: &Aircraft,
    tol: f64,
    t: (f64, f64),
    n: [f64; 3],
    out: &mut HoldCheck,
    fail: &mut impl FnMut(&mut HoldCheck, String),
) {
    let z0 = hold.center[2];
    let (dx, dy) = (n[0] - t.0, n[1] - t.1);
    let len = dx.hypot(dy);
    let ang = (n[2] - z0).atan2(len).to_degrees();
    if ang > aircraft.max_climb_deg + ANGLE_TOLERANCE_DEG
        || -ang > aircraft.max_dive_deg + ANGLE_TOLERANCE_DEG
    {
        fail(
            out,
            format!(
                "the exit tangent ({len:.0} m to the next waypoint) {} at {:.1}°, beyond the \
                 aircraft's limit",
                if ang > 0.0 { "climbs" } else { "dives" },
                ang.abs()
            ),
        );
    }
    let h = spacing(terrain, len.max(2.0 * tol));
    let along = ((len / h).ceil() as usize).max(1);
    let across = ((2.0 * tol / h).ceil() as usize).max(1);
    let (ux, uy) = if len > 0.0 {
        (dx / len, dy / len)
    } else {
        (1.0, 0.0)
    };
    let mut min_clear = f64::INFINITY;
    let mut on_map = true;
    let mut worst_need = f64::NEG_INFINITY;
    for i in 0..=along {
        let f = i as f64 / along as f64;
        let z = z0 + f * (n[2] - z0);
        let mut g = Ground::new();
        for j in 0..=across {
            let o = -tol + 2.0 * tol * j as f64 / across as f64;
            g.add(terrain, t.0 + f * dx - o * uy, t.1 + f * dy + o * ux);
        }
        on_map &= g.on_map;
        if g.high.is_finite() {
            min_clear = min_clear.min(z - g.high);
            worst_need = worst_need.max(g.high + aircraft.safety_margin_m - z);
        }
    }
    if min_clear.is_finite() {
        out.min_clearance_m = out.min_clearance_m.min(min_clear);
    }
    if !on_map {
        fail(
            out,
            "the exit tangent leaves the map or crosses no-fly cells".into(),
        );
    }
    if min_clear < aircraft.safety_margin_m - CLEARANCE_TOLERANCE_M {
        fail(
            out,
            format!(
                "the exit tangent toward the next waypoint clears the terrain by only \
                 {min_clear:.1} m (safety margin {:.0} m): the loiter needs to be {worst_need:.0} m \
                 higher",
                aircraft.safety_margin_m
            ),
        );
    }
    if let Some(zone) = zone_near(terrain, t, (n[0], n[1]), tol) {
        fail(
            out,
            format!("the exit tangent enters the no-fly zone '{zone}'"),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hold(x: f64, y: f64, z: f64, next: Option<[f64; 3]>) -> Hold {
        Hold {
            name: "waypoint 1".into(),
            center: [x, y, z],
            radius_m: Aircraft::default().turn_radius_m(),
            time_s: 60.0,
            airspeed_mps: Aircraft::default().airspeed_mps,
            next,
        }
    }

    #[test]
    fn a_hold_over_flat_ground_is_flyable_and_its_time_is_modelled() {
        let t = Terrain::from_fn(200, 200, 10.0, "flat", |_, _| 100.0).unwrap();
        let a = Aircraft::default();
        let h = hold(1000.0, 1000.0, 200.0, Some([1600.0, 1000.0, 210.0]));
        let c = check(&h, &t, &a, 25.0);
        assert!(c.violation.is_none(), "{c:?}");
        assert!((c.min_clearance_m - 100.0).abs() < 1e-9);
        let r = a.turn_radius_m();
        let want = 60.0 + (r + std::f64::consts::TAU * r) / a.airspeed_mps;
        assert!((h.added_time_s() - want).abs() < 1e-9);
        // The exit tangent: on the circle, and the heading there (clockwise) points at N.
        let (px, py) = h.exit_point().unwrap();
        assert!(((px - 1000.0).hypot(py - 1000.0) - r).abs() < 1e-6);
        let th = (py - 1000.0).atan2(px - 1000.0);
        let (vx, vy) = (th.sin(), -th.cos());
        let (wx, wy) = (1600.0 - px, 1000.0 - py);
        let cos = (vx * wx + vy * wy) / wx.hypot(wy);
        assert!((cos - 1.0).abs() < 1e-9, "{cos}");
        // Clockwise toward the east: the exit point is north of the centre.
        assert!(py > 1000.0);
        // The goal: no exit, no extra turn.
        let g = hold(1000.0, 1000.0, 200.0, None);
        assert!((g.added_time_s() - (60.0 + r / a.airspeed_mps)).abs() < 1e-9);
    }

    #[test]
    fn a_wall_inside_the_disk_a_zone_a_tight_radius_and_a_near_next_waypoint_are_named() {
        // A wall 140 m east of the centre: within the radius + tolerance (120 + 25 m).
        let t = Terrain::from_fn(200, 200, 10.0, "wall", |x, _| {
            if x > 1140.0 { 400.0 } else { 100.0 }
        })
        .unwrap();
        let a = Aircraft::default();
        let c = check(&hold(1000.0, 1000.0, 200.0, None), &t, &a, 25.0);
        let v = c.violation.unwrap();
        assert!(
            v.contains("waypoint 1") && v.contains("clears the terrain"),
            "{v}"
        );
        assert!(v.contains("at least 450 m MSL"), "{v}");
        assert!(c.min_clearance_m < -150.0);
        // Without the tolerance the disk (120 m) stops short of the wall's slope.
        let flat_ok = check(&hold(1000.0, 1000.0, 200.0, None), &t, &a, 0.0);
        assert!(flat_ok.violation.is_none(), "{flat_ok:?}");
        // A radius tighter than the aircraft's.
        let mut h = hold(500.0, 500.0, 200.0, None);
        h.radius_m = 50.0;
        let v = check(&h, &t, &a, 25.0).violation.unwrap();
        assert!(v.contains("tighter"), "{v}");
        // The next waypoint inside the circle.
        let h = hold(500.0, 500.0, 200.0, Some([550.0, 500.0, 200.0]));
        let v = check(&h, &t, &a, 25.0).violation.unwrap();
        assert!(v.contains("inside the loiter radius"), "{v}");
        // An exit band over the wall.
        let h = hold(900.0, 1000.0, 200.0, Some([1900.0, 1000.0, 200.0]));
        let v = check(&h, &t, &a, 0.0).violation.unwrap();
        assert!(v.contains("exit tangent"), "{v}");
        // Above the ceiling.
        let capped = Aircraft {
            max_msl_m: Some(150.0),
            ..a
        };
        let v = check(&hold(500.0, 500.0, 200.0, None), &t, &capped, 25.0)
            .violation
            .unwrap();
        assert!(v.contains("maximum altitude MSL"), "{v}");
    }

    #[test]
    fn zones_near_the_disk_are_found_exactly() {
        let mut t = Terrain::from_fn(200, 200, 10.0, "flat", |_, _| 100.0).unwrap();
        let zone = crate::mission::airspace::Zone {
            name: "box".into(),
            polygons: vec![vec![vec![]]],
            floor: None,
            ceiling: None,
        };
        // A square 140 m east of the centre, built in lat/lon from workspace points.
        let ring: Vec<(f64, f64)> = [
            (1140.0, 900.0),
            (1300.0, 900.0),
            (1300.0, 1100.0),
            (1140.0, 1100.0),
            (1140.0, 900.0),
        ]
        .iter()
        .map(|&(x, y)| t.to_latlon(x, y).unwrap())
        .collect();
        let zone = crate::mission::airspace::Zone {
            polygons: vec![vec![ring]],
            ..zone
        };
        let projected = crate::mission::airspace::Zones::project(&t, &[zone]).unwrap();
        t.set_airspace(projected);
        let a = Aircraft::default();
        // 140 m to the zone's edge: the disk of 120 + 25 m meets it, 120 + 10 m does not.
        assert!(zone_near(&t, (1000.0, 1000.0), (1000.0, 1000.0), 145.0).is_some());
        assert!(zone_near(&t, (1000.0, 1000.0), (1000.0, 1000.0), 130.0).is_none());
        let v = check(&hold(1000.0, 1000.0, 300.0, None), &t, &a, 25.0)
            .violation
            .unwrap_or_default();
        assert!(v.contains("no-fly zone 'box'"), "{v}");
    }
}
