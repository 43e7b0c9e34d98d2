//! Geomorphon landform classes (Jasiewicz & Stepinski 2013, "Geomorphons — a pattern
//! recognition approach to classification and mapping of landforms", *Geomorphology* 182,
//! 147–156): an independent valley **reference** for measuring the detectors (not a detector
//! the planners use).
//!
//! # Method
//! For each cell and each of the 8 principal directions (N, NE, E, …; diagonals step `√2` cells)
//! the terrain is read along the line out to the **lookup distance** `L` (`lookup_m`, rounded
//! down to whole steps, at least one step). With `β` the elevation angle of a sample seen from
//! the cell centre (`atan(Δz / distance)`), the zenith angle is `φ = 90° − max β` and the nadir
//! angle `ψ = 90° + min β`. The direction is **higher** (`+`) when `ψ − φ > t`, **lower** (`−`)
//! when `ψ − φ < −t` and level (`0`) otherwise, `t` being the **flatness threshold**
//! (`flat_deg`). (`ψ − φ = max β + min β`: both lines of sight, so that a direction rising then
//! falling back below the horizon is not called higher.) The counts of `+` and `−` over the 8
//! directions select one of the ten landforms by the authors' lookup table (the one
//! GRASS `r.geomorphon` uses; rows = number of `−`, columns = number of `+`):
//!
//! | − \ + | 0 | 1 | 2 | 3 | 4 | 5 | 6 | 7 | 8 |
//! |---|---|---|---|---|---|---|---|---|---|
//! | 0 | FL | FL | FL | FS | FS | VL | VL | VL | PT |
//! | 1 | FL | FL | FS | FS | FS | VL | VL | VL | |
//! | 2 | FL | SH | SL | SL | HL | HL | VL | | |
//! | 3 | SH | SH | SL | SL | SL | HL | | | |
//! | 4 | SH | SH | SP | SL | SL | | | | |
//! | 5 | RI | RI | SP | SP | | | | | |
//! | 6 | RI | RI | RI | | | | | | |
//! | 7 | RI | RI | | | | | | | |
//! | 8 | PK | | | | | | | | |
//!
//! (FL flat, PK peak, RI ridge, SH shoulder, SP spur, SL slope, HL hollow, FS footslope,
//! VL valley, PT pit.)
//!
//! Lines end at the map edge and at the first no-fly (`NaN`) sample; a direction with no sample
//! at all (a border cell looking outwards) counts as level. No-fly cells get no class.
//! Earth curvature is ignored (`L` is a few km at most).
//!
//! # The valley reference
//! [`valley_mask`] keeps the cells of given forms; the reference is [`VALLEY_FORMS`], the
//! **valley** and **pit** forms (pits in real DEMs are mostly small sinks on valley floors).
//! Valley forms are valley *bottoms*, areas several cells wide (a quarter of a mountain tile),
//! while the detectors and the D8 thalwegs are lines, so [`reference()`] thins them to their
//! one-cell skeleton ([`super::polyline::skeleton`], Zhang–Suen): the **valley axes**. Measured
//! against the areas with a 2-cell tolerance, a random mask of equal density is already 58–67 %
//! precise (docs/VALLEYS.md), so the areas do not tell detectors apart; the axes do (random
//! F1 0.34 against 0.59–0.78 for the detectors). Adding the **hollow** form (valley heads)
//! was measured too and rejected for the same reason (random F1 0.43–0.55). Defaults: `L` =
//! 1000 m (the obstruction detector's radius; 11 cells on SRTM3, 33 on 30 m data) and `t` =
//! 1° (the `r.geomorphon` default).
//!
//! Cost: O(cells · 8 · L / cell), no trigonometry per cell (the extreme slopes are found
//! first and compared with the threshold through the tangent addition formula); rows in
//! parallel (rayon), each row written by one task, so the result does not
//! depend on the thread count.

use serde::{Deserialize, Serialize};

use super::ValleyError;
use super::detect::par_rows;
use crate::grid::Grid;
use crate::progress::Progress;
use crate::terrain::Terrain;

/// Parameters of the geomorphon classification.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GeomorphonParams {
    /// Lookup distance `L` (m, at least one cell, at most 1000 cells).
    pub lookup_m: f64,
    /// Flatness threshold `t` (degrees, 0–45).
    pub flat_deg: f64,
}

impl Default for GeomorphonParams {
    fn default() -> Self {
        Self {
            lookup_m: 1000.0,
            flat_deg: 1.0,
        }
    }
}

impl GeomorphonParams {
    /// Checks the parameters for cells of `cell_size` metres.
    pub fn validate(&self, cell_size: f64) -> Result<(), ValleyError> {
        if !(self.lookup_m.is_finite()
            && self.lookup_m >= cell_size
            && self.lookup_m <= 1000.0 * cell_size)
        {
            return Err(ValleyError::InvalidParameter(format!(
                "geomorphon lookup distance must be between one cell ({cell_size} m) and 1000 \
                 cells, got {} m",
                self.lookup_m
            )));
        }
        if !(self.flat_deg.is_finite() && (0.0..=45.0).contains(&self.flat_deg)) {
            return Err(ValleyError::InvalidParameter(format!(
                "geomorphon flatness threshold must be 0-45 degrees, got {}",
                self.flat_deg
            )));
        }
        Ok(())
    }
}

/// The ten geomorphon landforms (codes 1–10 as in `r.geomorphon`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum Landform {
    /// Level in (almost) every direction.
    Flat = 1,
    /// Lower in every direction.
    Peak = 2,
    /// Lower on both sides, level or higher along it.
    Ridge = 3,
    /// Convex break at the top of a slope.
    Shoulder = 4,
    /// Convex slope form (a small ridge on a slope).
    Spur = 5,
    /// Higher on one side, lower on the other.
    Slope = 6,
    /// Concave slope form (a valley head).
    Hollow = 7,
    /// Concave break at the foot of a slope.
    Footslope = 8,
    /// Higher on both sides, level or lower along it.
    Valley = 9,
    /// Higher in every direction.
    Pit = 10,
}

/// Every landform, in code order.
pub const LANDFORMS: [Landform; 10] = [
    Landform::Flat,
    Landform::Peak,
    Landform::Ridge,
    Landform::Shoulder,
    Landform::Spur,
    Landform::Slope,
    Landform::Hollow,
    Landform::Footslope,
    Landform::Valley,
    Landform::Pit,
];

/// The forms of the valley reference: valley and pit.
pub const VALLEY_FORMS: [Landform; 2] = [Landform::Valley, Landform::Pit];

impl Landform {
    /// The landform of `code` (1–10), if any.
    pub fn from_code(code: u8) -> Option<Self> {
        LANDFORMS.get(usize::from(code).checked_sub(1)?).copied()
    }

    /// The lower-case name.
    pub fn name(&self) -> &'static str {
        match self {
            Landform::Flat => "flat",
            Landform::Peak => "peak",
            Landform::Ridge => "ridge",
            Landform::Shoulder => "shoulder",
            Landform::Spur => "spur",
            Landform::Slope => "slope",
            Landform::Hollow => "hollow",
            Landform::Footslope => "footslope",
            Landform::Valley => "valley",
            Landform::Pit => "pit",
        }
    }

    /// The landform of a pattern with `minus` lower and `plus` higher directions
    /// (`minus + plus ≤ 8`; the lookup table of the module docs).
    pub fn from_counts(minus: usize, plus: usize) -> Self {
        use Landform::*;
        const T: [[Landform; 9]; 9] = [
            [
                Flat, Flat, Flat, Footslope, Footslope, Valley, Valley, Valley, Pit,
            ],
            [
                Flat, Flat, Footslope, Footslope, Footslope, Valley, Valley, Valley, Pit,
            ],
            [
                Flat, Shoulder, Slope, Slope, Hollow, Hollow, Valley, Pit, Pit,
            ],
            [
                Shoulder, Shoulder, Slope, Slope, Slope, Hollow, Pit, Pit, Pit,
            ],
            [Shoulder, Shoulder, Spur, Slope, Slope, Pit, Pit, Pit, Pit],
            [Ridge, Ridge, Spur, Spur, Pit, Pit, Pit, Pit, Pit],
            [Ridge, Ridge, Ridge, Pit, Pit, Pit, Pit, Pit, Pit],
            [Ridge, Ridge, Pit, Pit, Pit, Pit, Pit, Pit, Pit],
            [Peak, Pit, Pit, Pit, Pit, Pit, Pit, Pit, Pit],
        ];
        // Cells past the anti-diagonal (minus + plus > 8) cannot occur; they hold Pit only to
        // fill the array.
        T[minus.min(8)][plus.min(8)]
    }
}

/// Direction steps `(d_col, d_row)`: N, NE, E, SE, S, SW, W, NW.
const DIRS: [(isize, isize); 8] = crate::grid::COMPASS_8;

/// Classifies every cell: landform codes 1–10 ([`Landform`] as `u8`), 0 on no-fly cells.
pub fn classify(
    terrain: &Terrain,
    params: &GeomorphonParams,
    progress: &mut dyn Progress,
) -> Result<Grid<u8>, ValleyError> {
    let cs = terrain.cell_size();
    params.validate(cs)?;
    let (w, h) = (terrain.width(), terrain.height());
    let g = terrain.elevation().data();
    let tan_t = params.flat_deg.to_radians().tan();
    // Per direction: the steps, the index offset and 1 / distance of each step.
    let dirs: Vec<(isize, isize, isize, Vec<f64>)> = DIRS
        .iter()
        .map(|&(dc, dr)| {
            let len = if dc != 0 && dr != 0 {
                cs * std::f64::consts::SQRT_2
            } else {
                cs
            };
            let n = ((params.lookup_m / len) + 1e-9).floor().max(1.0) as usize;
            let inv = (1..=n).map(|k| 1.0 / (k as f64 * len)).collect();
            (dc, dr, dr * w as isize + dc, inv)
        })
        .collect();
    // Steps from `pos` to the map edge in direction `d` (−1, 0, 1) on an axis of `size`.
    let room = |d: isize, pos: usize, size: usize| match d {
        1 => size - 1 - pos,
        -1 => pos,
        _ => usize::MAX,
    };
    let mut out = vec![0u8; w * h];
    par_rows(&mut out, w, "geomorphons", progress, |r, row| {
        for (c, o) in row.iter_mut().enumerate() {
            let base = r * w + c;
            let z0 = f64::from(g[base]);
            if !z0.is_finite() {
                continue;
            }
            let (mut plus, mut minus) = (0usize, 0usize);
            for (dc, dr, off, inv) in &dirs {
                let n = inv.len().min(room(*dc, c, w)).min(room(*dr, r, h));
                // Largest and smallest slope Δz / distance along the line.
                let (mut hi, mut lo) = (f64::NEG_INFINITY, f64::INFINITY);
                let mut idx = base as isize;
                for &inv_d in &inv[..n] {
                    idx += off;
                    let z = f64::from(g[idx as usize]);
                    if !z.is_finite() {
                        break;
                    }
                    let s = (z - z0) * inv_d;
                    hi = hi.max(s);
                    lo = lo.min(s);
                }
                if hi == f64::NEG_INFINITY {
                    continue; // no sample: level
                }
                match ternary(hi, lo, tan_t) {
                    1 => plus += 1,
                    -1 => minus += 1,
                    _ => {}
                }
            }
            *o = Landform::from_counts(minus, plus) as u8;
        }
    })?;
    Ok(Grid::from_vec(w, h, out).expect("size"))
}

/// The ternary value of a direction whose extreme slopes (tangents of the elevation angles)
/// are `hi` and `lo`: the sign of `atan(hi) + atan(lo)` (= ψ − φ) where its size exceeds the
/// threshold of tangent `tan_t`, else 0. Without `atan`: when `hi · lo < 1` the sum lies in
/// (−90°, 90°) and its tangent is `(hi + lo) / (1 − hi · lo)`, so the test is on `hi + lo`
/// against `± tan_t · (1 − hi · lo)`; otherwise both angles have the same sign and the sum is
/// at least 90° in size, beyond any threshold (≤ 45°).
fn ternary(hi: f64, lo: f64, tan_t: f64) -> i8 {
    let p = hi * lo;
    if p >= 1.0 {
        return if hi > 0.0 { 1 } else { -1 };
    }
    let sum = hi + lo;
    let bound = tan_t * (1.0 - p);
    if sum > bound {
        1
    } else if sum < -bound {
        -1
    } else {
        0
    }
}

/// Cells whose landform is one of `forms` (e.g. [`VALLEY_FORMS`]).
pub fn valley_mask(classes: &Grid<u8>, forms: &[Landform]) -> Grid<bool> {
    classes.map(|&c| Landform::from_code(c).is_some_and(|l| forms.contains(&l)))
}

/// The geomorphon valley reference of `terrain`, the valley axes: [`classify`], then
/// [`valley_mask`] with [`VALLEY_FORMS`], thinned to its skeleton.
pub fn reference(
    terrain: &Terrain,
    params: &GeomorphonParams,
    progress: &mut dyn Progress,
) -> Result<Grid<bool>, ValleyError> {
    let forms = valley_mask(&classify(terrain, params, progress)?, &VALLEY_FORMS);
    Ok(super::polyline::skeleton(&forms))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::progress::NoProgress;

    const CS: f64 = 30.0;

    fn classes(t: &Terrain) -> Grid<u8> {
        let p = GeomorphonParams {
            lookup_m: 300.0,
            flat_deg: 1.0,
        };
        classify(t, &p, &mut NoProgress).unwrap()
    }

    /// The landform of the cell at (c, r).
    fn at(g: &Grid<u8>, c: usize, r: usize) -> Landform {
        Landform::from_code(*g.at(c, r)).unwrap()
    }

    #[test]
    fn ternary_matches_the_angles() {
        let t = 1.0f64.to_radians();
        let vals = [
            -20.0, -1.5, -1.0, -0.3, -0.02, -0.017, 0.0, 0.01, 0.0175, 0.4, 1.0, 3.0, 50.0,
        ];
        for &a in &vals {
            for &b in &vals {
                let (hi, lo) = (f64::max(a, b), f64::min(a, b));
                let d = hi.atan() + lo.atan();
                if (d.abs() - t).abs() < 1e-9 {
                    continue;
                }
                let want = if d > t {
                    1
                } else if d < -t {
                    -1
                } else {
                    0
                };
                assert_eq!(ternary(hi, lo, t.tan()), want, "{hi} {lo}");
            }
        }
    }

    #[test]
    fn table_is_symmetric_under_inversion() {
        // Turning the terrain upside down swaps + and −: valley <-> ridge, etc.
        let mirror = |l: Landform| match l {
            Landform::Peak => Landform::Pit,
            Landform::Pit => Landform::Peak,
            Landform::Ridge => Landform::Valley,
            Landform::Valley => Landform::Ridge,
            Landform::Shoulder => Landform::Footslope,
            Landform::Footslope => Landform::Shoulder,
            Landform::Spur => Landform::Hollow,
            Landform::Hollow => Landform::Spur,
            x => x,
        };
        for m in 0..=8 {
            for p in 0..=8 - m {
                assert_eq!(
                    Landform::from_counts(p, m),
                    mirror(Landform::from_counts(m, p)),
                    "{m} {p}"
                );
            }
        }
        for (i, l) in LANDFORMS.iter().enumerate() {
            assert_eq!(Landform::from_code(i as u8 + 1), Some(*l));
            assert_eq!(*l as u8, i as u8 + 1);
        }
        assert_eq!(Landform::from_code(0), None);
        assert_eq!(Landform::from_code(11), None);
    }

    #[test]
    fn v_valley_ridge_and_planes() {
        let (w, h) = (41, 31);
        let xc = 20.5 * CS;
        // A V-valley along y (walls 20 % steep) draining gently north.
        let v = Terrain::from_fn(w, h, CS, "v", |x, y| 0.2 * (x - xc).abs() + 0.01 * y).unwrap();
        let g = classes(&v);
        for r in 5..h - 5 {
            assert_eq!(at(&g, 20, r), Landform::Valley, "row {r}");
            assert_eq!(at(&g, 8, r), Landform::Slope, "flank row {r}");
        }
        let ridge =
            Terrain::from_fn(w, h, CS, "r", |x, y| -0.2 * (x - xc).abs() + 0.01 * y).unwrap();
        let g = classes(&ridge);
        for r in 5..h - 5 {
            assert_eq!(at(&g, 20, r), Landform::Ridge, "row {r}");
        }
        // A level plane is flat, a tilted one slope.
        let flat = Terrain::from_fn(w, h, CS, "f", |x, _| 100.0 + 1e-4 * x).unwrap();
        assert!(
            classes(&flat)
                .data()
                .iter()
                .all(|&c| c == Landform::Flat as u8)
        );
        let tilted = Terrain::from_fn(w, h, CS, "t", |x, y| 0.1 * x + 0.05 * y).unwrap();
        let g = classes(&tilted);
        for r in 1..h - 1 {
            for c in 1..w - 1 {
                assert_eq!(at(&g, c, r), Landform::Slope, "({c},{r})");
            }
        }
    }

    #[test]
    fn bowl_is_a_pit_and_dome_a_peak_and_the_mask_keeps_concave_forms() {
        let (w, h) = (31, 31);
        let c0 = 15.5 * CS;
        let bowl = Terrain::from_fn(w, h, CS, "b", |x, y| {
            0.1 * ((x - c0).powi(2) + (y - c0).powi(2)).sqrt()
        })
        .unwrap();
        let g = classes(&bowl);
        assert_eq!(at(&g, 15, 15), Landform::Pit);
        let m = valley_mask(&g, &VALLEY_FORMS);
        assert!(*m.at(15, 15));
        let dome = Terrain::from_fn(w, h, CS, "d", |x, y| {
            -0.1 * ((x - c0).powi(2) + (y - c0).powi(2)).sqrt()
        })
        .unwrap();
        let g = classes(&dome);
        assert_eq!(at(&g, 15, 15), Landform::Peak);
        assert!(!*valley_mask(&g, &VALLEY_FORMS).at(15, 15));
    }

    #[test]
    fn reference_is_the_valley_axis() {
        let (w, h) = (41, 31);
        let xc = 20.5 * CS;
        let v = Terrain::from_fn(w, h, CS, "v", |x, y| 0.2 * (x - xc).abs() + 0.01 * y).unwrap();
        let p = GeomorphonParams {
            lookup_m: 300.0,
            flat_deg: 1.0,
        };
        let axes = reference(&v, &p, &mut NoProgress).unwrap();
        for r in 5..h - 5 {
            let cells: Vec<usize> = (0..w).filter(|&c| *axes.at(c, r)).collect();
            assert_eq!(cells, vec![20], "row {r}");
        }
    }

    #[test]
    fn no_fly_cells_have_no_class_and_end_the_lines() {
        let (w, h) = (21, 21);
        let t = Terrain::from_fn(w, h, CS, "n", |x, y| {
            if x < 3.0 * CS {
                f64::NAN
            } else {
                0.1 * x + 0.0 * y
            }
        })
        .unwrap();
        let g = classes(&t);
        for r in 0..h {
            for c in 0..3 {
                assert_eq!(*g.at(c, r), 0);
            }
            assert_ne!(*g.at(10, r), 0);
        }
    }

    #[test]
    fn thread_count_does_not_change_the_result() {
        let t = Terrain::from_fn(97, 83, CS, "wavy", |x, y| {
            40.0 * (x / 400.0).sin() * (y / 310.0).cos() + 0.02 * x
        })
        .unwrap();
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| classes(&t));
        let four = rayon::ThreadPoolBuilder::new()
            .num_threads(4)
            .build()
            .unwrap()
            .install(|| classes(&t));
        assert_eq!(one, four);
    }

    #[test]
    fn bad_parameters_are_errors() {
        let t = Terrain::from_fn(5, 5, CS, "p", |x, _| x).unwrap();
        for p in [
            GeomorphonParams {
                lookup_m: 10.0,
                flat_deg: 1.0,
            },
            GeomorphonParams {
                lookup_m: f64::NAN,
                flat_deg: 1.0,
            },
            GeomorphonParams {
                lookup_m: 300.0,
                flat_deg: -1.0,
            },
        ] {
            assert!(matches!(
                classify(&t, &p, &mut NoProgress),
                Err(ValleyError::InvalidParameter(_))
            ));
        }
    }
}
