//! The brute-force line-of-sight oracle: one ray per query, the terrain sampled (bilinear) every
//! quarter cell strictly between the eye and the target, and every 1/64 cell within two cells of
//! the eye (where a slope error is amplified by `d / s` at the target). `O(distance / cell)` per
//! query; the reference the masking field is tested against, and the independent check of
//! routes.

use super::{Refraction, Site};
use crate::terrain::Terrain;

/// Oracle sample spacing as a fraction of the cell size.
pub const ORACLE_STEP_CELLS: f64 = 0.25;
/// Oracle sample spacing (fraction of a cell) within [`ORACLE_NEAR_CELLS`] of the eye.
pub const ORACLE_NEAR_STEP_CELLS: f64 = 1.0 / 64.0;
/// Radius (cells) of the finely sampled zone around the eye.
pub const ORACLE_NEAR_CELLS: f64 = 2.0;

/// The lowest altitude MSL (m) at which a point over `(x, y)` is seen from `site` (range
/// ignored): `eye + d · max_s slope(s) + drop(d)`, where `slope(s) = (terrain(s) − drop(s) −
/// eye) / s` over the samples `s` strictly between the eye and the target. `-∞` when no sample
/// lies between them (the target is within a quarter cell of the eye).
pub fn mask_altitude(
    terrain: &Terrain,
    site: &Site,
    refraction: Refraction,
    x: f64,
    y: f64,
) -> f64 {
    let d = site.distance(x, y);
    let cell = terrain.cell_size();
    let mut best = f64::NEG_INFINITY;
    let mut sample = |s: f64| {
        let t = s / d;
        let (px, py) = (site.x + t * (x - site.x), site.y + t * (y - site.y));
        if let Some(g) = terrain.elevation_at(px, py) {
            let slope = (g - refraction.drop_m(s) - site.eye_m) / s;
            if slope > best {
                best = slope;
            }
        }
    };
    let near = (ORACLE_NEAR_CELLS * cell).min(d);
    let fine = cell * ORACLE_NEAR_STEP_CELLS;
    let nf = (near / fine).ceil() as usize;
    for i in 1..nf {
        sample(near * i as f64 / nf as f64);
    }
    if d > near {
        let n = ((d - near) / (cell * ORACLE_STEP_CELLS)).ceil() as usize;
        for i in 0..n {
            sample(near + (d - near) * i as f64 / n as f64);
        }
    }
    if best == f64::NEG_INFINITY {
        return f64::NEG_INFINITY;
    }
    site.eye_m + d * best + refraction.drop_m(d)
}

/// True when `site` sees the point `(x, y, z)`: within range and above [`mask_altitude`].
pub fn sees(
    terrain: &Terrain,
    site: &Site,
    refraction: Refraction,
    x: f64,
    y: f64,
    z: f64,
) -> bool {
    site.distance(x, y) <= site.range_m && z >= mask_altitude(terrain, site, refraction, x, y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wall_hides_what_is_behind_it() {
        // Flat ground at 0 with a 100 m wall at x in [1000, 1100]; observer at x = 500, eye 10 m.
        let t = Terrain::from_fn(60, 5, 50.0, "wall", |x, _| {
            if (1000.0..=1100.0).contains(&x) {
                100.0
            } else {
                0.0
            }
        })
        .unwrap();
        let site = Site::new(&t, "o", 525.0, 125.0, 10.0, 1e5, 1.0).unwrap();
        let f = Refraction::FLAT;
        // Behind the wall the ray must clear its near top edge (100 m at the cell centre
        // x = 1025, 500 m from the eye): at x = 2025, m = 10 + (100 - 10) * 1500 / 500.
        let m = mask_altitude(&t, &site, f, 2025.0, 125.0);
        assert!((m - (10.0 + 90.0 * 1500.0 / 500.0)).abs() < 1e-6, "{m}");
        assert!(!sees(&t, &site, f, 2025.0, 125.0, m - 1.0));
        assert!(sees(&t, &site, f, 2025.0, 125.0, m + 1.0));
        // In front of the wall the ground itself is seen.
        assert!(sees(&t, &site, f, 800.0, 125.0, 0.0));
        // Range limit.
        let near = Site {
            range_m: 1000.0,
            ..site.clone()
        };
        assert!(!sees(&t, &near, f, 2025.0, 125.0, 1e4));
    }

    #[test]
    fn curvature_drop_hides_a_distant_low_target() {
        // Flat sea-level plain, 60 km: drop at 50 km with k = 4/3 is ~147 m.
        let t = Terrain::from_fn(601, 3, 100.0, "plain", |_, _| 0.0).unwrap();
        let site = Site::new(&t, "o", 50.0, 150.0, 10.0, 1e6, 1.0).unwrap();
        let r = Refraction::default();
        let d = 50_000.0;
        let m = mask_altitude(&t, &site, r, 50.0 + d, 150.0);
        // Horizon distance for a 10 m eye: sqrt(2 k R h) ~ 13 km, so the mask at 50 km is
        // (d - 13 km)² / (2 k R).
        let horizon = (2.0 * r.k * crate::visibility::EARTH_RADIUS_M * 10.0).sqrt();
        let expect = (d - horizon).powi(2) / (2.0 * r.k * crate::visibility::EARTH_RADIUS_M);
        assert!((m - expect).abs() < 2.0, "{m} vs {expect}");
        assert!(r.drop_m(d) > 140.0 && r.drop_m(d) < 150.0);
    }
}
