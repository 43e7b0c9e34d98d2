//! Hillshade (Horn 1981 gradients, illumination after Burrough & McDonnell), in [0, 1].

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
}
