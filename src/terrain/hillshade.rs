//! Hillshade (Horn 1981 gradients, illumination after Burrough & McDonnell), in [0, 1], and a
//! shaded-relief colouring (hypsometric tint multiplied by the hillshade).

use rayon::prelude::*;

use super::Terrain;
use crate::grid::Grid;

/// Shaded relief in [0, 1] for a sun at `azimuth_deg` (compass) and `altitude_deg` above the
/// horizon, with vertical exaggeration `z_factor`. No-fly cells give `NaN`. Edges use the
/// nearest valid neighbour (clamped).
pub fn hillshade(
    terrain: &Terrain,
    azimuth_deg: f64,
    altitude_deg: f64,
    z_factor: f64,
) -> Grid<f32> {
    let g = terrain.elevation();
    let (w, h) = (g.width(), g.height());
    let cs = terrain.cell_size();
    let zen = (90.0 - altitude_deg).to_radians();
    // Math angle of the light direction (x east, y north).
    let az = (90.0 - azimuth_deg).to_radians();
    let mut out = vec![f32::NAN; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(r, row)| {
        let z = |c: isize, rr: isize| -> f64 {
            let cc = c.clamp(0, w as isize - 1);
            let rc = rr.clamp(0, h as isize - 1);
            let v = f64::from(*g.at(cc as usize, rc as usize));
            if v.is_nan() {
                f64::from(*g.at(c.clamp(0, w as isize - 1) as usize, r))
            } else {
                v
            }
        };
        for (c, px) in row.iter_mut().enumerate() {
            if g.at(c, r).is_nan() {
                continue;
            }
            let (ci, ri) = (c as isize, r as isize);
            let dzdx = ((z(ci + 1, ri - 1) + 2.0 * z(ci + 1, ri) + z(ci + 1, ri + 1))
                - (z(ci - 1, ri - 1) + 2.0 * z(ci - 1, ri) + z(ci - 1, ri + 1)))
                / (8.0 * cs);
            // Rows grow southwards, so north minus south is row-1 minus row+1.
            let dzdy = ((z(ci - 1, ri - 1) + 2.0 * z(ci, ri - 1) + z(ci + 1, ri - 1))
                - (z(ci - 1, ri + 1) + 2.0 * z(ci, ri + 1) + z(ci + 1, ri + 1)))
                / (8.0 * cs);
            let (gx, gy) = (dzdx * z_factor, dzdy * z_factor);
            let slope = gx.hypot(gy).atan();
            // Aspect as the math angle of the downslope direction.
            let aspect = (-gy).atan2(-gx);
            let v = zen.cos() * slope.cos() + zen.sin() * slope.sin() * (az - aspect).cos();
            *px = v.clamp(0.0, 1.0) as f32;
        }
    });
    Grid::from_vec(w, h, out).expect("size")
}

/// Hypsometric tint stops: (fraction of the elevation range, sRGB colour).
const RAMP: [(f64, [u8; 3]); 6] = [
    (0.00, [64, 120, 72]),
    (0.20, [132, 166, 96]),
    (0.40, [214, 200, 134]),
    (0.62, [176, 128, 82]),
    (0.82, [150, 138, 130]),
    (1.00, [250, 250, 250]),
];

/// The hypsometric tint for `t` in [0, 1] (0 = lowest): green lowlands, tan and brown slopes,
/// grey rock, white summits. Values outside [0, 1] are clamped.
pub fn elevation_color(t: f64) -> [u8; 3] {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    for k in 1..RAMP.len() {
        let (t1, c1) = RAMP[k];
        if t <= t1 {
            let (t0, c0) = RAMP[k - 1];
            let f = (t - t0) / (t1 - t0);
            let mut c = [0u8; 3];
            for i in 0..3 {
                c[i] = (f64::from(c0[i]) + f * (f64::from(c1[i]) - f64::from(c0[i]))).round() as u8;
            }
            return c;
        }
    }
    RAMP[RAMP.len() - 1].1
}

/// Colour of no-fly cells in [`shaded_relief`].
pub const NO_FLY_COLOR: [u8; 3] = [110, 40, 48];

/// Shaded relief: the elevation tint ([`elevation_color`] over the terrain's own range)
/// darkened by the hillshade (sun from the NW at 45°, `z_factor` vertical exaggeration) as
/// `tint · (0.25 + 0.75 · shade)`. No-fly cells get [`NO_FLY_COLOR`]. Row 0 is north.
pub fn shaded_relief(terrain: &Terrain, z_factor: f64) -> Grid<[u8; 3]> {
    let shade = hillshade(terrain, 315.0, 45.0, z_factor);
    let (lo, hi) = terrain.elevation_range();
    let span = if hi > lo { hi - lo } else { 1.0 };
    let g = terrain.elevation();
    let px: Vec<[u8; 3]> = g
        .data()
        .par_iter()
        .zip(shade.data().par_iter())
        .map(|(&z, &s)| {
            if z.is_nan() {
                return NO_FLY_COLOR;
            }
            let c = elevation_color((f64::from(z) - lo) / span);
            let k = 0.25 + 0.75 * f64::from(s);
            c.map(|v| (f64::from(v) * k).round().clamp(0.0, 255.0) as u8)
        })
        .collect();
    Grid::from_vec(g.width(), g.height(), px).expect("size")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slope_facing_the_sun_is_brighter() {
        // Terrain rising to the east: faces west. Sun in the west lights it more than sun in the east.
        let t = Terrain::from_fn(20, 20, 10.0, "ramp", |x, _| x * 0.5).unwrap();
        let west = hillshade(&t, 270.0, 45.0, 1.0);
        let east = hillshade(&t, 90.0, 45.0, 1.0);
        assert!(west.at(10, 10) > east.at(10, 10));
        let flat = Terrain::from_fn(5, 5, 10.0, "flat", |_, _| 1.0).unwrap();
        let f = hillshade(&flat, 315.0, 45.0, 1.0);
        assert!((f64::from(*f.at(2, 2)) - 45f64.to_radians().cos()).abs() < 1e-6);
    }

    #[test]
    fn tint_and_relief() {
        assert_eq!(elevation_color(0.0), RAMP[0].1);
        assert_eq!(elevation_color(2.0), [250, 250, 250]);
        assert_eq!(elevation_color(f64::NAN), RAMP[0].1);
        let mut g = crate::grid::Grid::from_fn(8, 8, |c, r| (c * 10 + r) as f32);
        *g.at_mut(3, 3) = f32::NAN;
        let t = Terrain::from_grid(
            g,
            30.0,
            0.0,
            0.0,
            crate::grid::Crs::utm(31, true).unwrap(),
            "t",
        )
        .unwrap();
        let img = shaded_relief(&t, 1.0);
        assert_eq!(*img.at(3, 3), NO_FLY_COLOR);
        // Higher cells are lighter (same slope everywhere, so same shade).
        let sum = |p: &[u8; 3]| p.iter().map(|&v| u32::from(v)).sum::<u32>();
        assert!(sum(img.at(6, 5)) > sum(img.at(1, 5)));
    }
}
