//! True (geodetic) bearings versus grid bearings of the workspace (issue 10, item 7).
//!
//! Inside the workspace a heading is a *grid* bearing: clockwise from the workspace's +y axis
//! (grid north of its CRS). A pilot's heading is a *true* bearing: clockwise from the meridian
//! through the point. They differ by the meridian convergence γ, the grid bearing of true
//! north at the point: `grid = true + γ`. In UTM γ ≈ Δλ·sin φ (0.64° on the Karakoram routes,
//! up to about 3° at the edge of a zone at high latitude); it is computed here for any
//! workspace CRS from the workspace's own lat/lon conversions, by projecting a point 1e-5°
//! (≈ 1 m) north of the given one.

use crate::grid::CrsError;

use super::Terrain;

impl Terrain {
    /// Meridian convergence γ (rad) at workspace point `(x, y)`: the grid bearing of true north
    /// (negative east of the central meridian in UTM north, where true north lies
    /// counter-clockwise of grid north; positive west of it).
    pub fn meridian_convergence_rad(&self, x: f64, y: f64) -> Result<f64, CrsError> {
        let (lat, lon) = self.to_latlon(x, y)?;
        // Step north, or south near the north pole.
        let d = if lat < 89.0 { 1e-5 } else { -1e-5 };
        let (x2, y2) = self.from_latlon(lat + d, lon)?;
        let (dx, dy) = if d > 0.0 {
            (x2 - x, y2 - y)
        } else {
            (x - x2, y - y2)
        };
        Ok(dx.atan2(dy))
    }

    /// Grid bearing (rad) of the true bearing `true_rad` at `(x, y)`.
    pub fn true_to_grid_bearing(&self, x: f64, y: f64, true_rad: f64) -> Result<f64, CrsError> {
        Ok(true_rad + self.meridian_convergence_rad(x, y)?)
    }

    /// True bearing (rad) of the grid bearing `grid_rad` at `(x, y)`.
    pub fn grid_to_true_bearing(&self, x: f64, y: f64, grid_rad: f64) -> Result<f64, CrsError> {
        Ok(grid_rad - self.meridian_convergence_rad(x, y)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Crs, Grid};

    #[test]
    fn utm_convergence_matches_the_closed_form() {
        // UTM 43N, a point near 76.1 E, 35.7 N: |γ| ≈ atan(tan Δλ sin φ) (sphere), 0.64°; east of
        // the central meridian true north is counter-clockwise of grid north (γ < 0).
        let crs = Crs::utm(43, true).unwrap();
        let (e, n) = crs.from_lonlat(76.1, 35.7).unwrap();
        let t = Terrain::from_grid(
            Grid::new(4, 4, 0.0f32),
            100.0,
            e - 200.0,
            n - 200.0,
            crs,
            "t",
        )
        .unwrap();
        let g = t
            .meridian_convergence_rad(200.0, 200.0)
            .unwrap()
            .to_degrees();
        let expect = (1.1f64.to_radians().tan() * 35.7f64.to_radians().sin())
            .atan()
            .to_degrees();
        assert!((g + expect).abs() < 0.01, "{g} vs {expect}");
        assert!((g + 0.64).abs() < 0.01, "{g}");
        let b = t.true_to_grid_bearing(200.0, 200.0, 1.0).unwrap();
        assert!((t.grid_to_true_bearing(200.0, 200.0, b).unwrap() - 1.0).abs() < 1e-12);
        // On the central meridian grid north is true north.
        let crs = Crs::utm(43, true).unwrap();
        let (e, n) = crs.from_lonlat(75.0, 35.7).unwrap();
        let t = Terrain::from_grid(
            Grid::new(4, 4, 0.0f32),
            100.0,
            e - 200.0,
            n - 200.0,
            crs,
            "t",
        )
        .unwrap();
        assert!(t.meridian_convergence_rad(200.0, 200.0).unwrap().abs() < 1e-6);
    }
}
