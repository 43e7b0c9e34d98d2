//! Terrain clearance checks shared by the planners (paper Sec. 4.2).
//!
//! The paper interpolates intermediate points between two waypoints and requires each to be at
//! least `H_safe` above the terrain. Here every check samples bilinear terrain
//! ([`Terrain::elevation_at`]) at a spacing of at most [`check_spacing`] (a quarter cell, the
//! spacing of the independent checker in [`crate::metrics::check_flyability`]), so a route that
//! passes these checks at its sample points also passes the checker.
//!
//! A point is valid when it is inside the map, every bilinear corner is valid terrain (not a
//! no-fly `NaN` cell), its altitude is at least terrain + `H_safe` and, when the aircraft has a
//! ceiling above ground, at most terrain + ceiling. Cheapest checks come first: bounds, then one
//! terrain lookup, then the comparisons.
//!
//! Units: metres (workspace frame, altitude MSL).

use crate::plan::Aircraft;
use crate::terrain::Terrain;

/// Why a point or segment is not flyable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Violation {
    /// Outside the workspace extent.
    OffMap,
    /// Over (or next to) a no-fly nodata cell.
    NoFly,
    /// Below terrain + safety margin; `clearance_m` is the actual height above terrain.
    TooLow {
        /// Height above terrain (m).
        clearance_m: f64,
    },
    /// Above the optional ceiling above ground.
    AboveCeiling {
        /// Height above terrain (m).
        agl_m: f64,
    },
}

/// The sampling step (m) for clearance checks: a quarter of a cell.
#[inline]
pub fn check_spacing(terrain: &Terrain) -> f64 {
    terrain.cell_size() / 4.0
}

/// Clearance limits of an aircraft: safety margin and optional ceiling above ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearance {
    /// Minimum height above terrain, H_safe (m).
    pub margin_m: f64,
    /// Maximum height above terrain (m), if any.
    pub ceiling_agl_m: Option<f64>,
}

impl Clearance {
    /// The limits of `aircraft`.
    pub fn of(aircraft: &Aircraft) -> Self {
        Self {
            margin_m: aircraft.safety_margin_m,
            ceiling_agl_m: aircraft.max_agl_m,
        }
    }

    /// Checks one point; returns the terrain elevation under it when valid.
    #[inline]
    pub fn check_point(&self, terrain: &Terrain, x: f64, y: f64, z: f64) -> Result<f64, Violation> {
        if !terrain.contains(x, y) {
            return Err(Violation::OffMap);
        }
        let g = terrain.elevation_at(x, y).ok_or(Violation::NoFly)?;
        self.check_altitude(g, z)?;
        Ok(g)
    }

    /// Checks an altitude `z` against terrain elevation `ground` (both m MSL).
    #[inline]
    pub fn check_altitude(&self, ground: f64, z: f64) -> Result<(), Violation> {
        // A hair of tolerance so that endpoints placed exactly at terrain + margin are valid.
        if z + 1e-6 < ground + self.margin_m {
            return Err(Violation::TooLow {
                clearance_m: z - ground,
            });
        }
        if let Some(c) = self.ceiling_agl_m {
            if z - 1e-6 > ground + c {
                return Err(Violation::AboveCeiling { agl_m: z - ground });
            }
        }
        Ok(())
    }

    /// Checks the straight 3D segment `a`→`b` at points at most `step` apart (both ends
    /// included). Returns the smallest clearance above terrain when valid.
    pub fn check_segment(
        &self,
        terrain: &Terrain,
        a: [f64; 3],
        b: [f64; 3],
        step: f64,
    ) -> Result<f64, Violation> {
        let d = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = ((d / step.max(1e-9)).ceil() as usize).max(1);
        // Ends first (cheapest to reject), then the interior.
        let mut min_c = f64::INFINITY;
        for k in [n, 0].into_iter().chain(1..n) {
            let t = k as f64 / n as f64;
            let p = [
                a[0] + t * (b[0] - a[0]),
                a[1] + t * (b[1] - a[1]),
                a[2] + t * (b[2] - a[2]),
            ];
            let g = self.check_point(terrain, p[0], p[1], p[2])?;
            min_c = min_c.min(p[2] - g);
        }
        Ok(min_c)
    }

    /// Checks a polyline of 3D points (consecutive segments with [`Self::check_segment`]).
    pub fn check_polyline(
        &self,
        terrain: &Terrain,
        points: &[[f64; 3]],
        step: f64,
    ) -> Result<f64, Violation> {
        let mut min_c = f64::INFINITY;
        if let [p] = points {
            let g = self.check_point(terrain, p[0], p[1], p[2])?;
            return Ok(p[2] - g);
        }
        for w in points.windows(2) {
            min_c = min_c.min(self.check_segment(terrain, w[0], w[1], step)?);
        }
        Ok(min_c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_checks_find_a_ridge_and_the_map_edge() {
        // A 100 m ridge at x = 500 m on flat 0 m terrain.
        let t = Terrain::from_fn(100, 20, 10.0, "ridge", |x, _| {
            if (x - 505.0).abs() < 6.0 { 100.0 } else { 0.0 }
        })
        .unwrap();
        let c = Clearance {
            margin_m: 50.0,
            ceiling_agl_m: None,
        };
        let s = check_spacing(&t);
        assert!(
            c.check_segment(&t, [100.0, 100.0, 60.0], [900.0, 100.0, 60.0], s)
                .is_err()
        );
        let ok = c
            .check_segment(&t, [100.0, 100.0, 160.0], [900.0, 100.0, 160.0], s)
            .unwrap();
        assert!((ok - 60.0).abs() < 1e-6, "{ok}");
        assert_eq!(
            c.check_segment(&t, [100.0, 100.0, 160.0], [1200.0, 100.0, 160.0], s),
            Err(Violation::OffMap)
        );
        let ceiling = Clearance {
            margin_m: 50.0,
            ceiling_agl_m: Some(80.0),
        };
        assert!(matches!(
            ceiling.check_point(&t, 100.0, 100.0, 100.0),
            Err(Violation::AboveCeiling { .. })
        ));
    }
}
