//! The default valley objective, shared by Hybrid A* (`objective = default`) and
//! `dijkstra-valley`: an additive, non-negative cost per metre of flight.
//!
//! For a flight element of horizontal length `ds`, 3D length `dl` and climb `dz`:
//!
//! ```text
//! cost = w_length · dl
//!      + w_valley · min(d_valley / valley_scale_m, 1) · ds
//!      + w_altitude · max(z - z_ref, 0) / altitude_scale_m · ds
//!      + w_climb · max(dz, 0)
//! ```
//!
//! `d_valley` is the distance to the nearest valley point (m) and `z_ref` the lowest valid
//! terrain elevation of the workspace plus the safety margin. Every term is ≥ 0, and because
//! `z ≥ terrain + margin` the first three terms are bounded below by the purely 2D field
//! [`CostWeights::cost_2d`] · ds — which is what makes a 2D cost-to-go an admissible heuristic.

use serde::{Deserialize, Serialize};

/// Weights of the default objective. All dimensionless (cost is in "equivalent metres").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CostWeights {
    /// Weight of 3D path length.
    pub w_length: f64,
    /// Weight of the (saturating) distance-to-valley penalty per metre flown.
    pub w_valley: f64,
    /// Distance to valley (m) at which the valley penalty saturates.
    pub valley_scale_m: f64,
    /// Weight of altitude above the reference per metre flown.
    pub w_altitude: f64,
    /// Altitude (m) above reference that costs `w_altitude` per metre.
    pub altitude_scale_m: f64,
    /// Weight per metre climbed.
    pub w_climb: f64,
}

impl Default for CostWeights {
    fn default() -> Self {
        Self {
            w_length: 1.0,
            w_valley: 2.0,
            valley_scale_m: 500.0,
            w_altitude: 0.5,
            altitude_scale_m: 1000.0,
            w_climb: 1.0,
        }
    }
}

impl CostWeights {
    /// Checks that weights are finite and non-negative and scales positive.
    pub fn validate(&self) -> Result<(), String> {
        for (n, v) in [
            ("w_length", self.w_length),
            ("w_valley", self.w_valley),
            ("w_altitude", self.w_altitude),
            ("w_climb", self.w_climb),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{n} must be finite and >= 0, got {v}"));
            }
        }
        for (n, v) in [
            ("valley_scale_m", self.valley_scale_m),
            ("altitude_scale_m", self.altitude_scale_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{n} must be finite and > 0, got {v}"));
            }
        }
        if self.w_length <= 0.0 {
            return Err("w_length must be > 0 so every route has positive cost".into());
        }
        Ok(())
    }

    /// Cost per horizontal metre at a point with valley distance `d_valley` (m) flown at
    /// altitude `z` (m MSL), excluding the length term and climb.
    #[inline]
    pub fn field(&self, d_valley: f64, z: f64, z_ref: f64) -> f64 {
        self.w_valley * (d_valley / self.valley_scale_m).min(1.0)
            + self.w_altitude * (z - z_ref).max(0.0) / self.altitude_scale_m
    }

    /// Cost of one flight element (see module docs). `ds` horizontal, `dz` vertical (m).
    #[inline]
    pub fn element(&self, ds: f64, dz: f64, d_valley: f64, z: f64, z_ref: f64) -> f64 {
        let dl = (ds * ds + dz * dz).sqrt();
        self.w_length * dl + self.field(d_valley, z, z_ref) * ds + self.w_climb * dz.max(0.0)
    }

    /// The 2D lower bound of the per-horizontal-metre cost over cell ground elevation
    /// `terrain` (flight altitude at least `terrain + margin`): `w_length + field(...)`.
    #[inline]
    pub fn cost_2d(&self, d_valley: f64, terrain: f64, margin: f64, z_ref: f64) -> f64 {
        self.w_length + self.field(d_valley, terrain + margin, z_ref)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn element_is_bounded_below_by_the_2d_field() {
        let w = CostWeights::default();
        for &(ds, dz, dv, ground) in &[
            (10.0, 0.0, 0.0, 100.0),
            (10.0, 3.0, 800.0, 250.0),
            (5.0, -2.0, 40.0, 90.0),
        ] {
            let margin = 50.0;
            let z_ref = 90.0 + margin;
            let z = ground + margin + 20.0;
            let c3 = w.element(ds, dz, dv, z, z_ref);
            let c2 = w.cost_2d(dv, ground, margin, z_ref) * ds;
            assert!(c3 >= c2 - 1e-12, "{c3} < {c2}");
        }
    }
}
