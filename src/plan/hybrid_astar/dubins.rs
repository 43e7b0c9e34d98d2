//! Dubins paths (Dubins 1957; closed forms after Shkel & Lumelsky 2001) and the 3D extension
//! used for Hybrid A*'s analytic expansion (after Váňa et al. 2020, simplified).
//!
//! Horizontal plane: the six words LSL, LSR, RSL, RSR, RLR, LRL with turning radius `R`
//! between two poses, plus the two CS paths to a point with free final heading. Every candidate
//! is verified by integrating its segments and comparing the end with the requested pose, so a
//! word whose closed form does not apply is dropped, never returned wrong.
//!
//! Vertical: a constant flight-path angle from `z0` to `z1` over the horizontal length `L`
//! ([`climb_gradient`]). When `|z1 - z0|` needs more length than the horizontal path has
//! (gradient beyond the climb or dive limit) the connection is **rejected**; the search then
//! carries on and changes altitude with its pitched primitives (no helix loops are added).
//!
//! Frame: workspace metres, compass headings in radians (0 = north, clockwise, direction
//! `(sin ψ, cos ψ)`). A left turn decreases the heading.

use std::f64::consts::{PI, TAU};

/// A horizontal pose: position (m) and compass heading (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// East (m).
    pub x: f64,
    /// North (m).
    pub y: f64,
    /// Compass heading (rad).
    pub heading: f64,
}

/// One Dubins segment kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seg {
    /// Turn left (counter-clockwise seen from above) at the turning radius.
    Left,
    /// Straight.
    Straight,
    /// Turn right (clockwise) at the turning radius.
    Right,
}

/// A horizontal path of up to three segments at a fixed turning radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DubinsPath {
    /// Start pose.
    pub start: Pose,
    /// Turning radius (m).
    pub radius: f64,
    /// Segments with their lengths (m); unused segments have length 0.
    pub segs: [(Seg, f64); 3],
}

/// Wraps an angle into `[0, 2π)`.
#[inline]
pub fn wrap_tau(a: f64) -> f64 {
    let r = a.rem_euclid(TAU);
    if r >= TAU { 0.0 } else { r }
}

/// Wraps an angle into `(-π, π]`.
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    let r = wrap_tau(a);
    if r > PI { r - TAU } else { r }
}

/// Advances `p` along one segment of length `u` (m) with radius `r`.
#[inline]
pub fn advance(p: Pose, seg: Seg, u: f64, r: f64) -> Pose {
    let (s0, c0) = p.heading.sin_cos();
    match seg {
        Seg::Straight => Pose {
            x: p.x + u * s0,
            y: p.y + u * c0,
            heading: p.heading,
        },
        Seg::Right => {
            let h = p.heading + u / r;
            let (s1, c1) = h.sin_cos();
            Pose {
                x: p.x - r * (c1 - c0),
                y: p.y + r * (s1 - s0),
                heading: h,
            }
        }
        Seg::Left => {
            let h = p.heading - u / r;
            let (s1, c1) = h.sin_cos();
            Pose {
                x: p.x + r * (c1 - c0),
                y: p.y - r * (s1 - s0),
                heading: h,
            }
        }
    }
}

impl DubinsPath {
    /// Total horizontal length (m).
    pub fn length(&self) -> f64 {
        self.segs.iter().map(|s| s.1).sum()
    }

    /// The pose after `s` metres (clamped to the path).
    pub fn sample(&self, s: f64) -> Pose {
        let mut p = self.start;
        let mut left = s.max(0.0);
        for &(seg, len) in &self.segs {
            let u = left.min(len);
            p = advance(p, seg, u, self.radius);
            left -= u;
            if left <= 0.0 {
                break;
            }
        }
        p
    }

    /// The end pose.
    pub fn end(&self) -> Pose {
        self.sample(f64::INFINITY)
    }
}

fn close(a: Pose, b: Pose, check_heading: bool, tol: f64) -> bool {
    (a.x - b.x).hypot(a.y - b.y) <= tol
        && (!check_heading || wrap_pi(a.heading - b.heading).abs() <= 1e-6)
}

/// All valid Dubins paths (of the six words) from `start` to `goal` with radius `r`, shortest
/// first.
pub fn words(start: Pose, goal: Pose, r: f64) -> Vec<DubinsPath> {
    // Math frame: angle from east counter-clockwise, θ = π/2 - ψ; L is counter-clockwise there.
    let dx = goal.x - start.x;
    let dy = goal.y - start.y;
    let d = dx.hypot(dy) / r;
    let phi = dy.atan2(dx);
    let a = wrap_tau(PI / 2.0 - start.heading - phi);
    let b = wrap_tau(PI / 2.0 - goal.heading - phi);
    let (sa, ca) = a.sin_cos();
    let (sb, cb) = b.sin_cos();
    let cab = (a - b).cos();
    let mut out: Vec<DubinsPath> = Vec::with_capacity(6);
    let mut push = |segs: [Seg; 3], t: f64, p: f64, q: f64| {
        if !(t.is_finite() && p.is_finite() && q.is_finite()) || p < 0.0 {
            return;
        }
        let path = DubinsPath {
            start,
            radius: r,
            segs: [(segs[0], t * r), (segs[1], p * r), (segs[2], q * r)],
        };
        if close(path.end(), goal, true, 1e-6 * r.max(1.0) + 1e-6) {
            out.push(path);
        }
    };
    use Seg::{Left as L, Right as R, Straight as S};
    // LSL
    let p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb);
    if p2 >= 0.0 {
        let tmp = (cb - ca).atan2(d + sa - sb);
        push([L, S, L], wrap_tau(-a + tmp), p2.sqrt(), wrap_tau(b - tmp));
    }
    // RSR
    let p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa);
    if p2 >= 0.0 {
        let tmp = (ca - cb).atan2(d - sa + sb);
        push([R, S, R], wrap_tau(a - tmp), p2.sqrt(), wrap_tau(-b + tmp));
    }
    // LSR
    let p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb);
    if p2 >= 0.0 {
        let p = p2.sqrt();
        let tmp = (-ca - cb).atan2(d + sa + sb) - (-2.0f64).atan2(p);
        push([L, S, R], wrap_tau(-a + tmp), p, wrap_tau(-b + tmp));
    }
    // RSL
    let p2 = d * d - 2.0 + 2.0 * cab - 2.0 * d * (sa + sb);
    if p2 >= 0.0 {
        let p = p2.sqrt();
        let tmp = (ca + cb).atan2(d - sa - sb) - 2.0f64.atan2(p);
        push([R, S, L], wrap_tau(a - tmp), p, wrap_tau(b - tmp));
    }
    // RLR
    let tmp = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0;
    if tmp.abs() <= 1.0 {
        let p = wrap_tau(TAU - tmp.acos());
        let t = wrap_tau(a - (ca - cb).atan2(d - sa + sb) + p / 2.0);
        push([R, L, R], t, p, wrap_tau(a - b - t + p));
    }
    // LRL
    let tmp = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0;
    if tmp.abs() <= 1.0 {
        let p = wrap_tau(TAU - tmp.acos());
        let t = wrap_tau(-a - (ca - cb).atan2(d + sa - sb) + p / 2.0);
        push([L, R, L], t, p, wrap_tau(b - a - t + p));
    }
    out.sort_by(|x, y| x.length().total_cmp(&y.length()));
    out
}

/// The shortest Dubins path from `start` to `goal`, if any word applies (one always does for
/// distinct poses; `None` only for degenerate input).
pub fn shortest(start: Pose, goal: Pose, r: f64) -> Option<DubinsPath> {
    words(start, goal, r).into_iter().next()
}

/// The two turn-then-straight (CS) paths from `start` to the point `(gx, gy)` with free final
/// heading, shortest first. A direction is skipped when the point lies inside its turning circle.
pub fn to_point(start: Pose, gx: f64, gy: f64, r: f64) -> Vec<DubinsPath> {
    let (s, c) = start.heading.sin_cos();
    let mut out = Vec::with_capacity(2);
    for seg in [Seg::Left, Seg::Right] {
        // Centre of the turning circle: to the right is (cos ψ, -sin ψ).
        let side = if seg == Seg::Right { 1.0 } else { -1.0 };
        let cx = start.x + side * r * c;
        let cy = start.y - side * r * s;
        let d = (gx - cx).hypot(gy - cy);
        if d < r {
            continue;
        }
        let straight = (d * d - r * r).max(0.0).sqrt();
        // Heading of the tangent line from the circle to the point, then the turn to it.
        let bearing_c = (gx - cx).atan2(gy - cy); // compass bearing centre -> goal
        let delta = (r / d).clamp(-1.0, 1.0).asin();
        let final_heading = bearing_c + side * delta;
        let turn = if seg == Seg::Right {
            wrap_tau(final_heading - start.heading)
        } else {
            wrap_tau(start.heading - final_heading)
        };
        let path = DubinsPath {
            start,
            radius: r,
            segs: [
                (seg, turn * r),
                (Seg::Straight, straight),
                (Seg::Straight, 0.0),
            ],
        };
        let goal = Pose {
            x: gx,
            y: gy,
            heading: 0.0,
        };
        if close(path.end(), goal, false, 1e-6 * r.max(1.0) + 1e-6) {
            out.push(path);
        }
    }
    out.sort_by(|x, y| x.length().total_cmp(&y.length()));
    out
}

/// The constant flight-path gradient `dz / L` (tan of the angle) for an altitude change `dz`
/// over horizontal length `len`, or `None` when it exceeds the climb or dive limit (radians).
pub fn climb_gradient(len: f64, dz: f64, max_climb_rad: f64, max_dive_rad: f64) -> Option<f64> {
    if len <= 1e-9 {
        return (dz.abs() < 1e-9).then_some(0.0);
    }
    let g = dz / len;
    (g <= max_climb_rad.tan() && -g <= max_dive_rad.tan()).then_some(g)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn words_reach_the_goal_and_the_shortest_beats_a_brute_force_bound() {
        let mut seed = 7u64;
        for _ in 0..300 {
            let s = Pose {
                x: lcg(&mut seed) * 1000.0,
                y: lcg(&mut seed) * 1000.0,
                heading: lcg(&mut seed) * TAU,
            };
            let g = Pose {
                x: lcg(&mut seed) * 1000.0,
                y: lcg(&mut seed) * 1000.0,
                heading: lcg(&mut seed) * TAU,
            };
            let all = words(s, g, 120.0);
            assert!(!all.is_empty(), "{s:?} {g:?}");
            let best = all[0];
            let e = best.end();
            assert!((e.x - g.x).hypot(e.y - g.y) < 1e-6);
            assert!(best.length() + 1e-9 >= (g.x - s.x).hypot(g.y - s.y));
            // The CSC family is always feasible far apart: at least 4 words for d > 4R.
            if (g.x - s.x).hypot(g.y - s.y) > 480.0 {
                assert!(all.len() >= 4, "{} words", all.len());
            }
        }
    }

    #[test]
    fn straight_ahead_is_a_straight_line_and_a_u_turn_is_a_half_circle_pair() {
        let s = Pose {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
        };
        let g = Pose {
            x: 0.0,
            y: 500.0,
            heading: 0.0,
        };
        assert!((shortest(s, g, 100.0).unwrap().length() - 500.0).abs() < 1e-6);
        let back = Pose {
            x: 200.0,
            y: 0.0,
            heading: PI,
        };
        // Right half circle of radius 100.
        assert!((shortest(s, back, 100.0).unwrap().length() - PI * 100.0).abs() < 1e-6);
    }

    #[test]
    fn cs_to_a_point() {
        let s = Pose {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
        };
        let p = to_point(s, 500.0, 0.0, 100.0);
        assert_eq!(p.len(), 2);
        assert_eq!(p[0].segs[0].0, Seg::Right);
        let e = p[0].end();
        assert!((e.x - 500.0).abs() < 1e-6 && e.y.abs() < 1e-6);
        assert!(to_point(s, 100.0, 10.0, 100.0).len() == 1); // inside the right circle
        assert_eq!(climb_gradient(100.0, 30.0, 0.2, 0.2), None);
        assert!((climb_gradient(100.0, 10.0, 0.2, 0.2).unwrap() - 0.1).abs() < 1e-12);
    }
}
