//! Aircraft limits (paper Sec. 4.4.1): turning radius R = V² / (g · tan φ) (Eq. 19), climb and
//! dive angles, maximum altitude change between waypoints, and terrain clearance.

use serde::{Deserialize, Serialize};

/// Standard gravity (m/s²).
pub const G: f64 = 9.80665;

/// Aircraft limits. Loaded from TOML (all fields optional, defaults below) or built in code.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Aircraft {
    /// True airspeed (m/s).
    pub airspeed_mps: f64,
    /// Maximum bank angle (degrees).
    pub max_bank_deg: f64,
    /// Minimum turning radius (m). When `None`, derived from airspeed and bank (Eq. 19).
    pub min_turn_radius_m: Option<f64>,
    /// Maximum climb flight-path angle (degrees, positive).
    pub max_climb_deg: f64,
    /// Maximum dive flight-path angle (degrees, positive number meaning descent).
    pub max_dive_deg: f64,
    /// Maximum altitude change between consecutive waypoints, h_max (m).
    pub max_altitude_step_m: f64,
    /// Safety margin above terrain, H_safe (m).
    pub safety_margin_m: f64,
    /// Optional ceiling above ground (m): stay below terrain + this ("stay low").
    pub max_agl_m: Option<f64>,
}

impl Default for Aircraft {
    /// A small fixed-wing UAV: 30 m/s, bank 37.4° gives R ≈ 120 m (the paper's value).
    fn default() -> Self {
        Self {
            airspeed_mps: 30.0,
            max_bank_deg: 37.4,
            min_turn_radius_m: Some(120.0),
            max_climb_deg: 12.0,
            max_dive_deg: 15.0,
            max_altitude_step_m: 60.0,
            safety_margin_m: 50.0,
            max_agl_m: None,
        }
    }
}

/// Invalid aircraft parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AircraftError {
    /// A value is out of its physical range.
    #[error("invalid aircraft parameter {name} = {value}: {why}")]
    OutOfRange {
        /// Field name.
        name: &'static str,
        /// Given value.
        value: f64,
        /// The allowed range.
        why: &'static str,
    },
    /// The TOML could not be parsed.
    #[error("cannot read aircraft file: {0}")]
    Parse(String),
}

impl Aircraft {
    /// Parses a TOML document (unknown keys are an error, missing keys take defaults).
    pub fn from_toml(text: &str) -> Result<Self, AircraftError> {
        let a: Aircraft = toml::from_str(text).map_err(|e| AircraftError::Parse(e.to_string()))?;
        a.validate()?;
        Ok(a)
    }

    /// The minimum turning radius in metres (given, or V²/(g tan φ)).
    pub fn turn_radius_m(&self) -> f64 {
        self.min_turn_radius_m.unwrap_or_else(|| {
            self.airspeed_mps.powi(2) / (G * self.max_bank_deg.to_radians().tan())
        })
    }

    /// Maximum climb angle (rad).
    pub fn max_climb_rad(&self) -> f64 {
        self.max_climb_deg.to_radians()
    }

    /// Maximum dive angle (rad, positive).
    pub fn max_dive_rad(&self) -> f64 {
        self.max_dive_deg.to_radians()
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), AircraftError> {
        let check = |name, value: f64, ok: bool, why| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(AircraftError::OutOfRange { name, value, why })
            }
        };
        check(
            "airspeed_mps",
            self.airspeed_mps,
            self.airspeed_mps > 0.0 && self.airspeed_mps < 1000.0,
            "must be in (0, 1000) m/s",
        )?;
        check(
            "max_bank_deg",
            self.max_bank_deg,
            self.max_bank_deg > 0.0 && self.max_bank_deg < 89.0,
            "must be in (0, 89) degrees",
        )?;
        if let Some(r) = self.min_turn_radius_m {
            check(
                "min_turn_radius_m",
                r,
                r > 0.0 && r < 1e6,
                "must be in (0, 1e6) m",
            )?;
        }
        check(
            "max_climb_deg",
            self.max_climb_deg,
            self.max_climb_deg > 0.0 && self.max_climb_deg < 60.0,
            "must be in (0, 60) degrees",
        )?;
        check(
            "max_dive_deg",
            self.max_dive_deg,
            self.max_dive_deg > 0.0 && self.max_dive_deg < 60.0,
            "must be in (0, 60) degrees",
        )?;
        check(
            "max_altitude_step_m",
            self.max_altitude_step_m,
            self.max_altitude_step_m > 0.0,
            "must be positive",
        )?;
        check(
            "safety_margin_m",
            self.safety_margin_m,
            self.safety_margin_m >= 0.0 && self.safety_margin_m < 10_000.0,
            "must be in [0, 10000) m",
        )?;
        if let Some(c) = self.max_agl_m {
            check(
                "max_agl_m",
                c,
                c > self.safety_margin_m,
                "must exceed safety_margin_m",
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq19_turn_radius() {
        let a = Aircraft {
            min_turn_radius_m: None,
            ..Aircraft::default()
        };
        // 30 m/s at 37.4° bank: 900 / (9.80665 * 0.7646) ≈ 120 m.
        assert!(
            (a.turn_radius_m() - 120.0).abs() < 0.5,
            "{}",
            a.turn_radius_m()
        );
    }

    #[test]
    fn toml_and_validation() {
        let a = Aircraft::from_toml("airspeed_mps = 40.0\nsafety_margin_m = 80.0").unwrap();
        assert_eq!(a.safety_margin_m, 80.0);
        assert!(Aircraft::from_toml("airspeed = 3").is_err());
        assert!(Aircraft::from_toml("max_bank_deg = 95.0").is_err());
    }
}
