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
    /// Minimum turning radius (m). When `None` (the default), derived from airspeed and bank
    /// (Eq. 19). A given radius may be wider than V²/(g·tan φ), never tighter (the aircraft
    /// cannot turn tighter than its speed and bank allow); see [`Aircraft::validate`].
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
    /// Optional maximum altitude above mean sea level (m): stay at or below it (airspace
    /// ceiling). Terrain whose margin reaches above it is closed to the planners.
    pub max_msl_m: Option<f64>,
    /// Largest total vertical load factor pulling up, `n ≤ max_pullup_g` (g, > 1): the
    /// minimum pull-up radius in level flight is V²/((max_pullup_g − 1)·g). See
    /// [`crate::plan::vertical`] for `n = cos γ + V²κ/g`.
    pub max_pullup_g: f64,
    /// Largest reduction of the load factor below 1 g pushing over, `n ≥ 1 − max_pushover_g`
    /// (g, positive): the minimum push-over radius in level flight is V²/(max_pushover_g·g).
    pub max_pushover_g: f64,
}

/// The default aircraft's pull-up limit: total load factor 2 g (91.8 m radius at 30 m/s).
pub const DEFAULT_MAX_PULLUP_G: f64 = 2.0;
/// The default aircraft's push-over limit: down to 0.5 g (183.5 m radius at 30 m/s).
pub const DEFAULT_MAX_PUSHOVER_G: f64 = 0.5;

/// The default aircraft's airspeed (m/s).
pub const DEFAULT_AIRSPEED_MPS: f64 = 30.0;
/// The paper's turning radius (m), which the default airspeed and bank give exactly.
pub const DEFAULT_TURN_RADIUS_M: f64 = 120.0;

/// The bank angle (degrees) at which `airspeed_mps` turns on a circle of `radius_m`:
/// φ = atan(V² / (g·R)), the inverse of Eq. 19.
pub fn bank_for_radius_deg(airspeed_mps: f64, radius_m: f64) -> f64 {
    (airspeed_mps * airspeed_mps / (G * radius_m))
        .atan()
        .to_degrees()
}

impl Default for Aircraft {
    /// A small fixed-wing UAV: 30 m/s at a bank of atan(30² / (g·120)) = 37.4083° turns on
    /// R = V²/(g·tan φ) = 120 m (the paper's value). The radius is not stored: it follows from
    /// airspeed and bank, so changing either changes it.
    fn default() -> Self {
        Self {
            airspeed_mps: DEFAULT_AIRSPEED_MPS,
            max_bank_deg: bank_for_radius_deg(DEFAULT_AIRSPEED_MPS, DEFAULT_TURN_RADIUS_M),
            min_turn_radius_m: None,
            max_climb_deg: 12.0,
            max_dive_deg: 15.0,
            max_altitude_step_m: 60.0,
            safety_margin_m: 50.0,
            max_agl_m: None,
            max_msl_m: None,
            max_pullup_g: DEFAULT_MAX_PULLUP_G,
            max_pushover_g: DEFAULT_MAX_PUSHOVER_G,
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
    /// The given turning radius is tighter than airspeed and bank allow.
    #[error(
        "min_turn_radius_m = {radius_m} m is tighter than the aircraft can turn: at \
         airspeed_mps = {airspeed_mps} and max_bank_deg = {max_bank_deg}, \
         R = V^2/(g tan(bank)) = {physical_m:.1} m; remove min_turn_radius_m, give a radius of at \
         least {physical_m:.1} m, or lower the airspeed / raise the bank"
    )]
    TighterThanPhysics {
        /// The given radius (m).
        radius_m: f64,
        /// V²/(g·tan φ) (m).
        physical_m: f64,
        /// Airspeed (m/s).
        airspeed_mps: f64,
        /// Bank (degrees).
        max_bank_deg: f64,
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

    /// The minimum turning radius in metres: the given `min_turn_radius_m`, else
    /// V²/(g·tan φ) from airspeed and bank. Every planner, the flyability checker and the
    /// exports use this one value.
    pub fn turn_radius_m(&self) -> f64 {
        self.min_turn_radius_m
            .unwrap_or_else(|| self.physical_turn_radius_m())
    }

    /// The tightest turn airspeed and bank allow, V²/(g·tan φ) (Eq. 19), in metres.
    pub fn physical_turn_radius_m(&self) -> f64 {
        self.airspeed_mps.powi(2) / (G * self.max_bank_deg.to_radians().tan())
    }

    /// Maximum climb angle (rad).
    pub fn max_climb_rad(&self) -> f64 {
        self.max_climb_deg.to_radians()
    }

    /// Maximum dive angle (rad, positive).
    pub fn max_dive_rad(&self) -> f64 {
        self.max_dive_deg.to_radians()
    }

    /// Minimum pull-up radius in level flight, V²/((max_pullup_g − 1)·g) (m).
    pub fn min_pullup_radius_m(&self) -> f64 {
        self.airspeed_mps.powi(2) / ((self.max_pullup_g - 1.0) * G)
    }

    /// Minimum push-over radius in level flight, V²/(max_pushover_g·g) (m).
    pub fn min_pushover_radius_m(&self) -> f64 {
        self.airspeed_mps.powi(2) / (self.max_pushover_g * G)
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
            let physical = self.physical_turn_radius_m();
            // A relative slack of 1e-6 accepts radii written with a few decimals.
            if r < physical * (1.0 - 1e-6) {
                return Err(AircraftError::TighterThanPhysics {
                    radius_m: r,
                    physical_m: physical,
                    airspeed_mps: self.airspeed_mps,
                    max_bank_deg: self.max_bank_deg,
                });
            }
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
        check(
            "max_pullup_g",
            self.max_pullup_g,
            self.max_pullup_g > 1.0 && self.max_pullup_g <= 20.0,
            "must be in (1, 20] g (total load factor pulling up)",
        )?;
        // A straight dive at the steepest allowed angle already flies at n = cos(angle) < 1:
        // the push-over limit must leave room below that.
        let steep = self.max_climb_deg.max(self.max_dive_deg).to_radians();
        check(
            "max_pushover_g",
            self.max_pushover_g,
            self.max_pushover_g > 1.0 - steep.cos() && self.max_pushover_g <= 5.0,
            "must be in (1 - cos(steepest climb/dive angle), 5] g (reduction below 1 g)",
        )?;
        if let Some(c) = self.max_msl_m {
            check(
                "max_msl_m",
                c,
                c.is_finite() && c > -500.0 + self.safety_margin_m && c < 100_000.0,
                "must be a finite altitude above the lowest terrain plus the margin and below 100 km",
            )?;
        }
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
        let a = Aircraft::default();
        assert_eq!(a.min_turn_radius_m, None);
        // 30 m/s at atan(900 / (g * 120)) = 37.4083° bank: exactly 120 m.
        assert!(
            (a.turn_radius_m() - 120.0).abs() < 1e-9,
            "{}",
            a.turn_radius_m()
        );
        assert!(
            (a.max_bank_deg - 37.4083).abs() < 1e-4,
            "{}",
            a.max_bank_deg
        );
        // The radius follows airspeed and bank.
        let b = Aircraft::from_toml("airspeed_mps = 40.0\nmax_bank_deg = 30.0").unwrap();
        assert!(
            (b.turn_radius_m() - 282.6).abs() < 0.05,
            "{}",
            b.turn_radius_m()
        );
        let c = Aircraft::from_toml("airspeed_mps = 40.0").unwrap();
        assert!((c.turn_radius_m() - 120.0 * 16.0 / 9.0).abs() < 1e-6);
    }

    #[test]
    fn explicit_radius_wider_ok_tighter_refused() {
        let a = Aircraft::from_toml("min_turn_radius_m = 200.0").unwrap();
        assert_eq!(a.turn_radius_m(), 200.0);
        assert!(Aircraft::from_toml("min_turn_radius_m = 120.0").is_ok());
        let e = Aircraft::from_toml(
            "airspeed_mps = 40.0\nmax_bank_deg = 30.0\nmin_turn_radius_m = 120.0",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("282.6") && e.contains("min_turn_radius_m"),
            "{e}"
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
