//! Motion primitives of the Hybrid A* search (paper Sec. 4.4, Eq. 20–23, corrected).
//!
//! The paper's Eq. 23 uses a chord `2R sin(ψ/2)` (zero for a straight move, and with `sin` and
//! `cos` of `ψ/2` disagreeing between x and y). Here, as in Nav2 Smac's Hybrid A*, a primitive is
//! a **circular arc of fixed horizontal length `s`** whose heading change is a whole number `k`
//! of heading bins (`Δψ = k · 2π / N`), so its radius `s / |Δψ|` must be at least the minimum
//! turning radius `R` (Eq. 19): `|k| ≤ s / (R · 2π/N)`. The length is at least `1.5` cells, so
//! the chord (≥ 0.99 s for the turns allowed) exceeds `√2` cells and every primitive leaves its
//! cell. The heading set (Eq. 20–21) is `{ψ_c + k·Δψ_bin : |k| ≤ k_max}`.
//!
//! Each primitive climbs at a constant flight-path angle θ from the pitch set (Eq. 22): level,
//! plus `m` evenly spaced climb angles up to the climb limit and `m` dive angles down to the dive
//! limit (the two sides scaled separately so level flight is always in the set). Angles are
//! reduced so that the altitude change of one primitive never exceeds `h_max`.
//!
//! Samples are precomputed in the local frame of the start pose (forward, right) at a spacing of
//! at most a quarter cell, so collision checks and cost integration share the same points.

use std::f64::consts::TAU;

use crate::plan::{Aircraft, PlanError};

/// One precomputed sample along a primitive, in the frame of its start pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalSample {
    /// Metres ahead along the start heading.
    pub fwd: f64,
    /// Metres to the right of the start heading.
    pub right: f64,
    /// Heading change so far (rad, positive clockwise).
    pub dpsi: f64,
    /// Horizontal arc length so far (m).
    pub u: f64,
}

/// One horizontal shape: an arc turning `bins` heading bins.
#[derive(Debug, Clone, PartialEq)]
pub struct Turn {
    /// Heading bins turned (negative = left).
    pub bins: i32,
    /// Heading change (rad).
    pub dpsi: f64,
    /// Radius (m); infinite for straight.
    pub radius_m: f64,
    /// Samples after the start (the last one is the end pose).
    pub samples: Vec<LocalSample>,
}

/// One flight-path angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pitch {
    /// Flight-path angle (rad, positive climbing).
    pub theta: f64,
    /// `tan(theta)`: metres climbed per horizontal metre.
    pub tan: f64,
}

/// The primitive set.
#[derive(Debug, Clone, PartialEq)]
pub struct Primitives {
    /// Horizontal length of every primitive (m).
    pub step_m: f64,
    /// Heading bins in a full circle.
    pub heading_bins: usize,
    /// Width of a heading bin (rad).
    pub bin_rad: f64,
    /// Horizontal shapes.
    pub turns: Vec<Turn>,
    /// Pitch angles.
    pub pitches: Vec<Pitch>,
}

impl Primitives {
    /// Builds the set for a workspace with `cell_m` cells.
    ///
    /// `step_m`: primitive length (`None` = max(1.5 cells, R · bin)); `max_turn_bins`: ψ_max/2 in
    /// bins (further limited by the turning radius); `pitch_steps`: odd number of pitch angles.
    pub fn new(
        cell_m: f64,
        aircraft: &Aircraft,
        heading_bins: usize,
        max_turn_bins: usize,
        pitch_steps: usize,
        step_m: Option<f64>,
    ) -> Result<Self, PlanError> {
        if !(4..=360).contains(&heading_bins) {
            return Err(PlanError::InvalidParameter(format!(
                "heading_bins must be in 4..=360, got {heading_bins}"
            )));
        }
        if pitch_steps == 0 || pitch_steps % 2 == 0 || pitch_steps > 21 {
            return Err(PlanError::InvalidParameter(format!(
                "pitch_steps must be odd and in 1..=21, got {pitch_steps}"
            )));
        }
        let r = aircraft.turn_radius_m();
        let bin = TAU / heading_bins as f64;
        let min_step = 1.5 * cell_m;
        let s = match step_m {
            Some(s) if s.is_finite() && s >= min_step - 1e-9 => s,
            Some(s) => {
                return Err(PlanError::InvalidParameter(format!(
                    "step_m must be at least 1.5 cells ({min_step:.1} m) so primitives leave their cell, got {s}"
                )));
            }
            None => min_step.max(r * bin * 1.000_001),
        };
        let k_max = ((s / (r * bin)).floor() as usize).min(max_turn_bins);
        let n = ((s / (cell_m / 4.0)).ceil() as usize).max(1);
        let mut turns = Vec::new();
        let ks: Vec<i32> = std::iter::once(0)
            .chain((1..=k_max as i32).flat_map(|k| [-k, k]))
            .collect();
        for k in ks {
            let dpsi = k as f64 * bin;
            let radius = if k == 0 {
                f64::INFINITY
            } else {
                s / dpsi.abs()
            };
            let samples = (1..=n)
                .map(|i| {
                    let u = s * i as f64 / n as f64;
                    if k == 0 {
                        LocalSample {
                            fwd: u,
                            right: 0.0,
                            dpsi: 0.0,
                            u,
                        }
                    } else {
                        let phi = u / radius;
                        let side = dpsi.signum();
                        LocalSample {
                            fwd: radius * phi.sin(),
                            right: side * radius * (1.0 - phi.cos()),
                            dpsi: side * phi,
                            u,
                        }
                    }
                })
                .collect();
            turns.push(Turn {
                bins: k,
                dpsi,
                radius_m: radius,
                samples,
            });
        }
        let m = pitch_steps / 2;
        let cap = (aircraft.max_altitude_step_m / s).atan();
        let climb = aircraft.max_climb_rad().min(cap);
        let dive = aircraft.max_dive_rad().min(cap);
        let mut pitches = vec![0.0];
        for j in 1..=m {
            let f = j as f64 / m as f64;
            pitches.push(f * climb);
            pitches.push(-f * dive);
        }
        let pitches = pitches
            .into_iter()
            .map(|theta: f64| Pitch {
                theta,
                tan: theta.tan(),
            })
            .collect();
        Ok(Self {
            step_m: s,
            heading_bins,
            bin_rad: bin,
            turns,
            pitches,
        })
    }
}

/// World position of a local sample from a pose with `sin ψ`, `cos ψ`.
#[inline]
pub fn world(x: f64, y: f64, sin_psi: f64, cos_psi: f64, l: &LocalSample) -> (f64, f64) {
    (
        x + l.fwd * sin_psi + l.right * cos_psi,
        y + l.fwd * cos_psi - l.right * sin_psi,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_respect_radius_leave_the_cell_and_land_on_bins() {
        let a = Aircraft::default();
        let p = Primitives::new(90.0, &a, 16, 8, 5, None).unwrap();
        assert!((p.step_m - 135.0).abs() < 1e-9);
        assert_eq!(p.turns.len(), 5); // k in -2..=2 for R = 120 m
        assert_eq!(p.pitches.len(), 5);
        assert!(p.pitches.iter().any(|q| q.theta == 0.0));
        for t in &p.turns {
            assert!(t.radius_m >= a.turn_radius_m());
            let e = t.samples.last().unwrap();
            assert!(e.fwd.hypot(e.right) >= 2f64.sqrt() * 90.0);
            assert!((e.dpsi - t.dpsi).abs() < 1e-12);
            assert!((t.dpsi / p.bin_rad - t.bins as f64).abs() < 1e-9);
            let gaps = t
                .samples
                .windows(2)
                .map(|w| w[1].u - w[0].u)
                .fold(0.0, f64::max);
            assert!(gaps <= 22.5 + 1e-9);
        }
        for q in &p.pitches {
            assert!(q.tan.abs() * p.step_m <= a.max_altitude_step_m + 1e-9);
        }
        assert!(Primitives::new(90.0, &a, 16, 2, 4, None).is_err());
        assert!(Primitives::new(90.0, &a, 16, 2, 5, Some(50.0)).is_err());
    }

    #[test]
    fn world_frame_is_compass() {
        let l = LocalSample {
            fwd: 10.0,
            right: 1.0,
            dpsi: 0.0,
            u: 10.0,
        };
        // Heading east: forward is +x, right is -y.
        let (x, y) = world(0.0, 0.0, 1.0, 0.0, &l);
        assert!((x - 10.0).abs() < 1e-12 && (y + 1.0).abs() < 1e-12);
    }
}
