//! Agreement between two valley masks, and a random baseline of equal density.
//!
//! For a detected mask `a` and a reference mask `b` (e.g. curvature vs flow thalwegs):
//! *precision* is the share of `a`'s cells within `tolerance_cells` (Euclidean, in cells) of a
//! `b` cell, *recall* the share of `b`'s cells within the tolerance of an `a` cell, and the mean
//! distances are the mean over `a` of the distance to `b` and vice versa (m). Distances come from
//! the exact EDT ([`super::distance::edt`]). A mask drawn by [`random_mask`] with the same number
//! of cells shows what agreement chance alone gives.

use rand::RngExt;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::distance::edt;
use crate::grid::Grid;

/// Agreement of a detected mask with a reference mask (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Agreement {
    /// Cells in the detected mask.
    pub detected_cells: usize,
    /// Cells in the reference mask.
    pub reference_cells: usize,
    /// Share of detected cells within the tolerance of a reference cell (`NaN` if none).
    pub precision: f64,
    /// Share of reference cells within the tolerance of a detected cell (`NaN` if none).
    pub recall: f64,
    /// Mean distance (m) from detected cells to the nearest reference cell.
    pub mean_distance_m: f64,
    /// Mean distance (m) from reference cells to the nearest detected cell.
    pub mean_distance_back_m: f64,
    /// The tolerance used (cells).
    pub tolerance_cells: f64,
}

impl Agreement {
    /// Harmonic mean of precision and recall.
    pub fn f1(&self) -> f64 {
        2.0 * self.precision * self.recall / (self.precision + self.recall)
    }
}

/// Share within `tol_m` and mean distance of `from` cells to the features of `dist`.
fn one_way(from: &Grid<bool>, dist: &Grid<f32>, tol_m: f64) -> (usize, f64, f64) {
    let mut n = 0usize;
    let mut hit = 0usize;
    let mut sum = 0.0;
    for (&m, &d) in from.data().iter().zip(dist.data()) {
        if m {
            n += 1;
            let d = f64::from(d);
            sum += d;
            if d <= tol_m {
                hit += 1;
            }
        }
    }
    if n == 0 {
        (0, f64::NAN, f64::NAN)
    } else {
        (n, hit as f64 / n as f64, sum / n as f64)
    }
}

/// Agreement of `detected` with `reference` (same size) within `tolerance_cells` cells, for
/// cells of `cell_size_m` metres. Panics if the sizes differ (a programming error).
pub fn agreement(
    detected: &Grid<bool>,
    reference: &Grid<bool>,
    tolerance_cells: f64,
    cell_size_m: f64,
) -> Agreement {
    assert_eq!(
        (detected.width(), detected.height()),
        (reference.width(), reference.height()),
        "masks must have the same size"
    );
    let tol_m = tolerance_cells * cell_size_m + 1e-6 * cell_size_m;
    let d_to_ref = edt(reference, cell_size_m);
    let d_to_det = edt(detected, cell_size_m);
    let (nd, precision, mean_d) = one_way(detected, &d_to_ref, tol_m);
    let (nr, recall, mean_back) = one_way(reference, &d_to_det, tol_m);
    Agreement {
        detected_cells: nd,
        reference_cells: nr,
        precision,
        recall,
        mean_distance_m: mean_d,
        mean_distance_back_m: mean_back,
        tolerance_cells,
    }
}

/// A random mask with as many `true` cells as `like`, drawn uniformly (seeded, ChaCha8)
/// among the cells where `allowed` is true (e.g. valid terrain).
pub fn random_mask(like: &Grid<bool>, allowed: &Grid<bool>, seed: u64) -> Grid<bool> {
    let count = like.data().iter().filter(|&&m| m).count();
    let mut cells: Vec<usize> = (0..allowed.len()).filter(|&i| allowed.data()[i]).collect();
    let k = count.min(cells.len());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Partial Fisher–Yates: the first k cells are a uniform sample.
    for i in 0..k {
        let j = rng.random_range(i..cells.len());
        cells.swap(i, j);
    }
    let mut out = Grid::new(like.width(), like.height(), false);
    for &i in &cells[..k] {
        out.data_mut()[i] = true;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_lines_agree_within_tolerance() {
        let a = Grid::from_fn(20, 10, |c, _| c == 5);
        let b = Grid::from_fn(20, 10, |c, _| c == 7);
        let ag = agreement(&a, &b, 2.0, 10.0);
        assert_eq!((ag.precision, ag.recall), (1.0, 1.0));
        assert!((ag.mean_distance_m - 20.0).abs() < 1e-4);
        let ag = agreement(&a, &b, 1.0, 10.0);
        assert_eq!((ag.precision, ag.recall), (0.0, 0.0));
    }

    #[test]
    fn random_mask_has_equal_density_and_is_seeded() {
        let like = Grid::from_fn(30, 30, |c, r| c == r);
        let allowed = Grid::from_fn(30, 30, |c, _| c < 25);
        let m1 = random_mask(&like, &allowed, 7);
        let m2 = random_mask(&like, &allowed, 7);
        assert_eq!(m1, m2);
        assert_eq!(m1.data().iter().filter(|&&v| v).count(), 30);
        assert!((0..900).all(|i| !m1.data()[i] || allowed.data()[i]));
    }
}
