//! The brute-force line-of-sight oracle: one ray per query, the terrain sampled (bilinear) every
//! quarter cell strictly between the eye and the target, and every 1/64 cell within two cells of
//! the eye (where a slope error is amplified by `d / s` at the target). `O(distance / cell)` per
//! query; the reference the masking field is tested against, and the independent check of
//! routes ([`sees_on_source`] runs it over the user's source DEM instead of the workspace).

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
    mask_altitude_over(
        &|px, py| terrain.elevation_at(px, py),
        terrain.cell_size(),
        site,
        refraction,
        x,
        y,
    )
}

/// [`mask_altitude`] over the **source DEM** behind the workspace
/// ([`Terrain::source_elevation_at`]: the user's samples on their own grid, a code path shared
/// with neither the workspace nor the sweep), sampled at the finer of the workspace cell and
/// the native spacing. The eye is the site's height above the source terrain at the site.
/// `NaN` when the source has no elevation under the site.
pub fn mask_altitude_on_source(
    terrain: &Terrain,
    site: &Site,
    refraction: Refraction,
    x: f64,
    y: f64,
) -> f64 {
    let Some(g) = terrain.source_elevation_at(site.x, site.y) else {
        return f64::NAN;
    };
    let step = terrain.source().map_or(terrain.cell_size(), |s| {
        s.spacing_m().min(terrain.cell_size())
    });
    let src = Site {
        ground_m: g,
        eye_m: g + (site.eye_m - site.ground_m),
        ..site.clone()
    };
    mask_altitude_over(
        &|px, py| terrain.source_elevation_at(px, py),
        step,
        &src,
        refraction,
        x,
        y,
    )
}

/// True when `site` sees `(x, y, z)` over the source DEM ([`mask_altitude_on_source`]; range
/// as in [`sees`]). A site over source nodata counts as seeing (conservative).
pub fn sees_on_source(
    terrain: &Terrain,
    site: &Site,
    refraction: Refraction,
    x: f64,
    y: f64,
    z: f64,
) -> bool {
    if site.distance(x, y) > site.range_m {
        return false;
    }
    let m = mask_altitude_on_source(terrain, site, refraction, x, y);
    m.is_nan() || z >= m
}

/// The oracle over any elevation function, sampled every quarter `cell` (1/64 near the eye).
pub(crate) fn mask_altitude_over(
    elevation: &dyn Fn(f64, f64) -> Option<f64>,
    cell: f64,
    site: &Site,
    refraction: Refraction,
    x: f64,
    y: f64,
) -> f64 {
    let d = site.distance(x, y);
    let mut best = f64::NEG_INFINITY;
    let mut sample = |s: f64| {
        let t = s / d;
        let (px, py) = (site.x + t * (x - site.x), site.y + t * (y - site.y));
        if let Some(g) = elevation(px, py) {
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
    fn without_a_source_dem_the_source_oracle_is_the_workspace_oracle() {
        let t = Terrain::from_fn(40, 30, 50.0, "hills", |x, y| {
            200.0 + 90.0 * (x / 230.0).sin() * (y / 170.0).cos()
        })
        .unwrap();
        let site = Site::new(&t, "o", 700.0, 600.0, 10.0, 1500.0, 1.0).unwrap();
        let r = Refraction::default();
        for (x, y) in [(1500.0, 900.0), (300.0, 1200.0), (1900.0, 100.0)] {
            let a = mask_altitude(&t, &site, r, x, y);
            let b = mask_altitude_on_source(&t, &site, r, x, y);
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
            for dz in [-5.0, 5.0] {
                assert_eq!(
                    sees(&t, &site, r, x, y, a + dz),
                    sees_on_source(&t, &site, r, x, y, a + dz)
                );
            }
        }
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
