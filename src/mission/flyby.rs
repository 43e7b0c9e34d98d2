//! Fly-by simulator: re-expands a list of mission waypoints into the path a fixed-wing vehicle
//! flies through them.
//!
//! The model (the one the reducer in [`mod@super::reduce`] guarantees against):
//!
//! - **Horizontal**: straight legs between consecutive waypoints; at every interior waypoint a
//!   *fly-by* turn, a circular arc of the given radius tangent to the incoming and the outgoing
//!   leg. A turn through the angle Δ starts `d = R · tan(|Δ| / 2)` before the waypoint and ends
//!   `d` after it, and passes `R · (1 / cos(Δ / 2) − 1)` inside it. The turns of a leg's two ends
//!   must fit on the leg (`d_i + d_{i+1} ≤ leg length`), otherwise the waypoints are not
//!   flyable by fly-by turns at that radius and [`simulate`] says which leg.
//! - **Vertical**: every waypoint is *passed* at the midpoint of its turn (at the waypoint itself
//!   for the first and the last one, and for waypoints without a turn); the altitude changes
//!   linearly with flown distance between consecutive passages, reaching each waypoint's altitude
//!   at its passage (what an autopilot's altitude slope between waypoints does).
//!
//! Units: workspace metres (x east, y north), altitudes metres MSL.

use serde::Serialize;

/// The largest turn (degrees) a single fly-by waypoint may ask for.
pub const MAX_TURN_DEG: f64 = 150.0;

/// One point of the flown path.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FlownPoint {
    /// Workspace x (m).
    pub x: f64,
    /// Workspace y (m).
    pub y: f64,
    /// Altitude MSL (m).
    pub z: f64,
    /// Horizontal flown distance from the first waypoint (m).
    pub s: f64,
    /// Index of the waypoint whose passage precedes this point (the vertical segment).
    pub segment: usize,
}

/// The fly-by turn at one waypoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Turn {
    /// Signed heading change (rad), positive to the left (counter-clockwise).
    pub angle_rad: f64,
    /// Distance from the waypoint at which the turn starts and ends (m).
    pub lead_m: f64,
}

/// A re-expanded mission.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlownPath {
    /// Points along the flown path, at most the requested step apart, first and last
    /// waypoints included.
    pub points: Vec<FlownPoint>,
    /// Flown distance (m) at which each waypoint is passed.
    pub passages: Vec<f64>,
    /// The turn at each waypoint (zero at the first and the last).
    pub turns: Vec<Turn>,
}

impl FlownPath {
    /// Total horizontal flown length (m).
    pub fn length_m(&self) -> f64 {
        self.points.last().map_or(0.0, |p| p.s)
    }

    /// Flight-path angle (rad) of each vertical segment, passage `i` to passage `i + 1`.
    pub fn segment_pitch(&self, waypoints: &[[f64; 3]]) -> Vec<f64> {
        (0..self.passages.len().saturating_sub(1))
            .map(|i| {
                let ds = self.passages[i + 1] - self.passages[i];
                (waypoints[i + 1][2] - waypoints[i][2]).atan2(ds.max(1e-9))
            })
            .collect()
    }
}

/// Why a waypoint list cannot be flown with fly-by turns.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FlyByError {
    /// Fewer than two waypoints.
    #[error("a mission needs at least two waypoints, got {0}")]
    TooFew(usize),
    /// A coordinate is not finite.
    #[error("waypoint {0} has a non-finite coordinate")]
    NonFinite(usize),
    /// The radius or step is not a positive finite number.
    #[error("fly-by radius {radius} m and step {step} m must be positive and finite")]
    BadParameter {
        /// Radius (m).
        radius: f64,
        /// Sampling step (m).
        step: f64,
    },
    /// Two consecutive waypoints coincide horizontally.
    #[error("waypoints {0} and the next one coincide horizontally")]
    Coincident(usize),
    /// A turn is sharper than [`MAX_TURN_DEG`].
    #[error("the turn at waypoint {index} is {angle_deg:.1}°, sharper than {MAX_TURN_DEG}°")]
    TooSharp {
        /// Waypoint index.
        index: usize,
        /// Turn (degrees, unsigned).
        angle_deg: f64,
    },
    /// The turns at both ends of a leg do not fit on it.
    #[error(
        "the fly-by turns at waypoints {leg} and {} need {needed_m:.1} m of the {length_m:.1} m leg between them",
        .leg + 1
    )]
    Overlap {
        /// Index of the leg's first waypoint.
        leg: usize,
        /// Sum of the two turn leads (m).
        needed_m: f64,
        /// Leg length (m).
        length_m: f64,
    },
}

/// Relative slack allowed when checking that two turns fit on a leg (rounding only).
const FIT_EPS: f64 = 1e-9;

/// Re-expands `waypoints` (`[x, y, z]`) into the path flown with fly-by turns of `radius` (m),
/// with points at most `step` (m) apart.
pub fn simulate(waypoints: &[[f64; 3]], radius: f64, step: f64) -> Result<FlownPath, FlyByError> {
    let n = waypoints.len();
    if n < 2 {
        return Err(FlyByError::TooFew(n));
    }
    if !(radius.is_finite() && radius > 0.0 && step.is_finite() && step > 0.0) {
        return Err(FlyByError::BadParameter { radius, step });
    }
    if let Some(i) = waypoints
        .iter()
        .position(|w| !w.iter().all(|v| v.is_finite()))
    {
        return Err(FlyByError::NonFinite(i));
    }
    // Leg directions and lengths.
    let mut dir = Vec::with_capacity(n - 1);
    let mut len = Vec::with_capacity(n - 1);
    for (i, w) in waypoints.windows(2).enumerate() {
        let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
        let l = dx.hypot(dy);
        if l < 1e-6 {
            return Err(FlyByError::Coincident(i));
        }
        dir.push((dx / l, dy / l));
        len.push(l);
    }
    let mut turns = vec![
        Turn {
            angle_rad: 0.0,
            lead_m: 0.0,
        };
        n
    ];
    for i in 1..n - 1 {
        let (a, b) = (dir[i - 1], dir[i]);
        let ang = (a.0 * b.1 - a.1 * b.0).atan2(a.0 * b.0 + a.1 * b.1);
        if ang.abs().to_degrees() > MAX_TURN_DEG {
            return Err(FlyByError::TooSharp {
                index: i,
                angle_deg: ang.abs().to_degrees(),
            });
        }
        turns[i] = Turn {
            angle_rad: ang,
            lead_m: radius * (ang.abs() / 2.0).tan(),
        };
    }
    for i in 0..n - 1 {
        let needed = turns[i].lead_m + turns[i + 1].lead_m;
        if needed > len[i] * (1.0 + FIT_EPS) {
            return Err(FlyByError::Overlap {
                leg: i,
                needed_m: needed,
                length_m: len[i],
            });
        }
    }
    // Horizontal path as pieces; passages at turn midpoints.
    let mut pts: Vec<(f64, f64, f64)> = vec![(waypoints[0][0], waypoints[0][1], 0.0)];
    let mut passages = vec![0.0; n];
    let mut s = 0.0;
    let mut cur = (waypoints[0][0], waypoints[0][1]);
    let push_line =
        |pts: &mut Vec<(f64, f64, f64)>, s: &mut f64, from: (f64, f64), to: (f64, f64)| {
            let l = (to.0 - from.0).hypot(to.1 - from.1);
            if l <= 1e-12 {
                return;
            }
            let k = (l / step).ceil().max(1.0) as usize;
            for j in 1..=k {
                let t = j as f64 / k as f64;
                pts.push((
                    from.0 + t * (to.0 - from.0),
                    from.1 + t * (to.1 - from.1),
                    *s + t * l,
                ));
            }
            *s += l;
        };
    for i in 1..n {
        let w = (waypoints[i][0], waypoints[i][1]);
        let t = turns[i];
        if t.lead_m <= 1e-12 {
            push_line(&mut pts, &mut s, cur, w);
            passages[i] = s;
            cur = w;
            continue;
        }
        let (a, b) = (dir[i - 1], dir[i]);
        let t1 = (w.0 - t.lead_m * a.0, w.1 - t.lead_m * a.1);
        push_line(&mut pts, &mut s, cur, t1);
        // Centre on the turn side of the incoming leg.
        let sign = t.angle_rad.signum();
        let normal = (-a.1 * sign, a.0 * sign);
        let c = (t1.0 + radius * normal.0, t1.1 + radius * normal.1);
        let phi0 = (t1.1 - c.1).atan2(t1.0 - c.0);
        let sweep = t.angle_rad; // counter-clockwise positive
        let arc = radius * sweep.abs();
        let k = (arc / step).ceil().max(1.0) as usize;
        for j in 1..=k {
            let f = j as f64 / k as f64;
            let phi = phi0 + f * sweep;
            pts.push((
                c.0 + radius * phi.cos(),
                c.1 + radius * phi.sin(),
                s + f * arc,
            ));
        }
        passages[i] = s + arc / 2.0;
        s += arc;
        cur = (w.0 + t.lead_m * b.0, w.1 + t.lead_m * b.1);
        if let Some(last) = pts.last_mut() {
            // Snap the arc's end onto the outgoing leg (rounding).
            last.0 = cur.0;
            last.1 = cur.1;
        }
    }
    passages[n - 1] = s;
    // Altitudes: linear in flown distance between passages.
    let mut points = Vec::with_capacity(pts.len());
    let mut seg = 0usize;
    for (x, y, sp) in pts {
        while seg + 2 < n && sp > passages[seg + 1] {
            seg += 1;
        }
        let (s0, s1) = (passages[seg], passages[seg + 1]);
        let f = if s1 - s0 > 1e-12 {
            ((sp - s0) / (s1 - s0)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let z = waypoints[seg][2] + f * (waypoints[seg + 1][2] - waypoints[seg][2]);
        points.push(FlownPoint {
            x,
            y,
            z,
            s: sp,
            segment: seg,
        });
    }
    Ok(FlownPath {
        points,
        passages,
        turns,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn right_angle_fly_by() {
        let r = 100.0;
        let wps = [
            [0.0, 0.0, 100.0],
            [1000.0, 0.0, 100.0],
            [1000.0, 1000.0, 200.0],
        ];
        let f = simulate(&wps, r, 5.0).unwrap();
        assert!((f.turns[1].lead_m - r).abs() < 1e-9);
        // Length: two straights of 900 m and a quarter circle.
        let expect = 1800.0 + r * std::f64::consts::FRAC_PI_2;
        assert!((f.length_m() - expect).abs() < 1e-6, "{}", f.length_m());
        // Closest approach to the corner: R (sqrt 2 - 1).
        let dmin = f
            .points
            .iter()
            .map(|p| (p.x - 1000.0).hypot(p.y))
            .fold(f64::INFINITY, f64::min);
        assert!((dmin - r * (2f64.sqrt() - 1.0)).abs() < 0.2, "{dmin}");
        // Spacing and altitude continuity.
        for w in f.points.windows(2) {
            assert!(w[1].s - w[0].s <= 5.0 + 1e-9);
            assert!((w[1].x - w[0].x).hypot(w[1].y - w[0].y) <= 5.0 + 1e-6);
        }
        assert_eq!(f.points.last().unwrap().z, 200.0);
        let mid = f.passages[1];
        let p = f
            .points
            .iter()
            .min_by(|a, b| (a.s - mid).abs().total_cmp(&(b.s - mid).abs()))
            .unwrap();
        assert!((p.z - 100.0).abs() < 0.2, "{}", p.z);
    }

    #[test]
    fn overlapping_turns_are_refused() {
        let wps = [
            [0.0, 0.0, 0.0],
            [100.0, 0.0, 0.0],
            [100.0, 50.0, 0.0],
            [0.0, 50.0, 0.0],
        ];
        assert!(matches!(
            simulate(&wps, 100.0, 5.0),
            Err(FlyByError::Overlap { leg: 1, .. })
        ));
        assert!(matches!(
            simulate(&wps[..1], 100.0, 5.0),
            Err(FlyByError::TooFew(1))
        ));
        let back = [[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert!(matches!(
            simulate(&back, 1.0, 5.0),
            Err(FlyByError::TooSharp { index: 1, .. })
        ));
        let dup = [[0.0, 0.0, 0.0], [0.0, 0.0, 5.0]];
        assert!(matches!(
            simulate(&dup, 1.0, 5.0),
            Err(FlyByError::Coincident(0))
        ));
    }

    #[test]
    fn left_turn_centre_on_the_left() {
        let wps = [[0.0, 0.0, 0.0], [500.0, 0.0, 0.0], [500.0, 500.0, 0.0]];
        let f = simulate(&wps, 50.0, 2.0).unwrap();
        assert!(f.turns[1].angle_rad > 0.0);
        // Never right of the first leg, never beyond x = 500.
        assert!(f.points.iter().all(|p| p.y >= -1e-9 && p.x <= 500.0 + 1e-9));
    }
}
