//! Line of sight from ground observers and radars, and the terrain-masking altitude field.
//!
//! - [`threat`]: [`Threat`] (lat/lon, height above ground, range, name, weight) as given by the
//!   user (`--threat LAT,LON[,HEIGHT_AGL_M[,RANGE_KM]]` or a GeoJSON file of Points), and
//!   [`Site`], the same threat placed in a workspace;
//! - [`los`]: the brute-force line-of-sight oracle (one ray per query, terrain sampled every
//!   quarter cell) — slow, simple, the reference every faster answer is tested against;
//! - [`field`]: [`MaskingField`], for every workspace cell the lowest altitude MSL at which an
//!   aircraft over the cell is seen by one threat, computed in one radial sweep; and
//!   [`Masking`], the fields of several threats (combined = min over threats);
//! - [`exposure`]: what a route shows to the threats (exposed length, fraction, longest
//!   continuous exposure, per threat and total), and the threat-free masking metric (random
//!   ground observers);
//! - [`cache`]: a corridor's masking fields kept on disk across runs;
//! - [`window`]: the fields of a corridor workspace, equal to the whole area's there, from
//!   the terrain between the threats and the corridor only;
//! - [`bound`]: the per-cell lower bound of the exposure cost that makes Hybrid A\*'s
//!   cost-to-go aware of the threats (and its admissibility proof).
//!
//! # Model
//! The observer's eye is `height_agl_m` above the terrain (bilinear) at its position. Earth
//! curvature and standard atmospheric refraction follow the 4/3-earth model: over a horizontal
//! distance `d` a target appears lower by `d² / (2 k R)` with `R` = 6 371 km and `k` = 4/3
//! ([`Refraction`]). A point `(x, y, z)` is **seen** when its horizontal distance from the
//! observer is at most the range and the straight segment from the eye to it passes above the
//! (curvature-corrected) terrain everywhere strictly between them. Nodata terrain never blocks
//! a line of sight (conservative: it can only make more points seen).
//!
//! See `docs/MASKING.md` for the sweep, its measured error against the oracle, the
//! conservativeness of lookups and the timings.

pub mod bound;
pub mod cache;
pub mod exposure;
pub mod field;
pub mod los;
pub mod threat;
pub mod window;

pub use exposure::{ExposureTerm, RouteExposure, ThreatExposure};
pub use field::{FrameView, Masking, MaskingField, SweepParams};
pub use threat::{Site, Threat};

/// Mean Earth radius (m) of the 4/3-earth model.
pub const EARTH_RADIUS_M: f64 = 6_371_000.0;

/// Most threats one problem may carry (each holds a field the size of its range's square).
pub const MAX_THREATS: usize = 256;

/// Earth curvature with atmospheric refraction: the effective Earth radius is `k · R`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Refraction {
    /// Effective-radius factor `k` (4/3 for the standard atmosphere; `f64::INFINITY` = flat
    /// Earth, no curvature at all).
    pub k: f64,
}

impl Default for Refraction {
    fn default() -> Self {
        Self { k: 4.0 / 3.0 }
    }
}

impl Refraction {
    /// A flat Earth (no curvature drop), for analytic tests.
    pub const FLAT: Refraction = Refraction { k: f64::INFINITY };

    /// Apparent drop (m) of a point at horizontal distance `d` (m): `d² / (2 k R)`.
    #[inline]
    pub fn drop_m(&self, d: f64) -> f64 {
        if self.k.is_infinite() {
            0.0
        } else {
            d * d / (2.0 * self.k * EARTH_RADIUS_M)
        }
    }

    /// Checks `k > 0` (infinity allowed).
    pub fn validate(&self) -> Result<(), VisibilityError> {
        if self.k > 0.0 {
            Ok(())
        } else {
            Err(VisibilityError::InvalidParameter(format!(
                "refraction factor k must be > 0 (4/3 standard, inf = flat), got {}",
                self.k
            )))
        }
    }
}

/// Errors from threats and visibility computations.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VisibilityError {
    /// A threat specification or parameter is malformed or out of range.
    #[error("invalid threat: {0}")]
    InvalidThreat(String),
    /// A parameter is out of range.
    #[error("invalid visibility parameter: {0}")]
    InvalidParameter(String),
    /// A threat lies off the workspace or over nodata.
    #[error("threat '{name}' {reason}")]
    Placement {
        /// The threat's name.
        name: String,
        /// What is wrong with its position.
        reason: String,
    },
    /// The caller's progress sink asked to stop.
    #[error("cancelled")]
    Cancelled,
}
