//! Valley detection and the [`ValleyMap`] planners query.
//!
//! Detectors, one file each: [`curvature`] (paper Eq. 5–6), [`obstruction`] (Eq. 7–9),
//! [`flow`] (Priority-Flood + D8 thalwegs, a hydrological reference); [`detect()`] runs one of
//! them (or a combination) from [`ValleyParams`]; [`distance`] holds the exact Euclidean
//! distance transform behind [`ValleyMap::distance_at`]; [`agreement()`] compares two valley
//! masks (precision / recall within a tolerance, mean distance); [`geomorphon`] classifies
//! landforms (Jasiewicz & Stepinski 2013), the independent valley reference of the agreement
//! table (docs/VALLEYS.md).
//!
//! Distance queries: [`ValleyMap::distance_at`] is O(1) (bilinear over the exact EDT raster,
//! distances between cell centres); [`ValleyMap::nearest`] is exact for any query point (a
//! kd-tree over the valley points, `kiddo`).

pub mod agreement;
pub mod curvature;
pub mod detect;
pub mod distance;
pub mod flow;
pub mod geomorphon;
pub mod obstruction;
pub mod polyline;

pub use agreement::{Agreement, agreement, random_mask};
pub use detect::{Combine, Method, PAPER_METHOD, ValleyError, ValleyParams, detect};

use std::sync::Arc;

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::grid::{CrsError, Grid};
use crate::terrain::Terrain;

/// Valley cells of a workspace with O(1) distance queries.
#[derive(Debug, Clone)]
pub struct ValleyMap {
    mask: Grid<bool>,
    /// Detector score of each valley point (same order as `points`); the raster is 0
    /// elsewhere, so only these are kept (4 bytes per valley cell, not per cell).
    scores: Vec<f32>,
    /// Distance (m) from each cell centre to the nearest valley cell centre (exact EDT).
    distance: Grid<f32>,
    points: Vec<[f64; 2]>,
    /// Exact nearest-point index over `points` (`None` when there are none).
    tree: Option<Arc<ImmutableKdTree<f64, 2>>>,
    cell_size: f64,
    height: usize,
    /// The detector that produced it, for reports.
    pub method: String,
}

impl ValleyMap {
    /// Builds the map from a valley mask (same size as the terrain) and a score raster
    /// (detector strength; 0 where not a valley). No-fly cells are never valley cells.
    pub fn from_mask(
        terrain: &Terrain,
        mut mask: Grid<bool>,
        score: Grid<f32>,
        method: &str,
    ) -> Self {
        assert_eq!(
            mask.width(),
            terrain.width(),
            "mask width must match the terrain"
        );
        assert_eq!(
            mask.height(),
            terrain.height(),
            "mask height must match the terrain"
        );
        for (m, z) in mask.data_mut().iter_mut().zip(terrain.elevation().data()) {
            if z.is_nan() {
                *m = false;
            }
        }
        let (distance, _) = distance::edt(&mask, terrain.cell_size());
        let points: Vec<[f64; 2]> = mask
            .data()
            .iter()
            .enumerate()
            .filter(|(_, m)| **m)
            .map(|(i, _)| {
                let (c, r) = mask.col_row(i);
                let (x, y) = terrain.cell_center(c, r);
                [x, y]
            })
            .collect();
        let scores: Vec<f32> = mask
            .data()
            .iter()
            .zip(score.data())
            .filter(|(m, _)| **m)
            .map(|(_, &s)| s)
            .collect();
        drop(score);
        let tree = if points.is_empty() {
            None
        } else {
            ImmutableKdTree::new_from_slice(&points).ok().map(Arc::new)
        };
        Self {
            mask,
            scores,
            distance,
            points,
            tree,
            cell_size: terrain.cell_size(),
            height: terrain.height(),
            method: method.to_string(),
        }
    }

    /// The valley mask (row 0 north).
    pub fn mask(&self) -> &Grid<bool> {
        &self.mask
    }

    /// The detector score raster: each valley cell's score, 0 elsewhere (built on demand;
    /// the map keeps the scores of its valley cells only).
    pub fn score(&self) -> Grid<f32> {
        let mut g = Grid::new(self.mask.width(), self.mask.height(), 0.0f32);
        let cells = self.mask.data().iter().enumerate().filter(|(_, m)| **m);
        for ((i, _), &s) in cells.zip(&self.scores) {
            g.data_mut()[i] = s;
        }
        g
    }

    /// The detector score of each valley point, in the order of [`ValleyMap::points`].
    pub fn point_scores(&self) -> &[f32] {
        &self.scores
    }

    /// The distance-to-valley raster in metres (`f32::INFINITY` when there is no valley cell).
    pub fn distance_grid(&self) -> &Grid<f32> {
        &self.distance
    }

    /// Valley points: workspace `(x, y)` of every valley cell centre.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// True when there is at least one valley point.
    pub fn has_valleys(&self) -> bool {
        !self.points.is_empty()
    }

    /// Bilinearly interpolated distance (m) from `(x, y)` to the nearest valley point;
    /// `f64::INFINITY` when the map has no valleys. Points outside are clamped to the edge.
    #[inline]
    pub fn distance_at(&self, x: f64, y: f64) -> f64 {
        let w = self.distance.width();
        let h = self.distance.height();
        let fc = (x / self.cell_size - 0.5).clamp(0.0, (w - 1) as f64);
        let fr = (self.height as f64 - 0.5 - y / self.cell_size).clamp(0.0, (h - 1) as f64);
        let c0 = (fc as usize).min(w.saturating_sub(2));
        let r0 = (fr as usize).min(h.saturating_sub(2));
        let tx = fc - c0 as f64;
        let ty = fr - r0 as f64;
        let d = self.distance.data();
        let i = r0 * w + c0;
        let c1 = if w > 1 { 1 } else { 0 };
        let r1 = if h > 1 { w } else { 0 };
        let (a, b, c, e) = (d[i], d[i + c1], d[i + r1], d[i + r1 + c1]);
        (1.0 - ty) * ((1.0 - tx) * f64::from(a) + tx * f64::from(b))
            + ty * ((1.0 - tx) * f64::from(c) + tx * f64::from(e))
    }

    /// The valley point nearest to `(x, y)` and its exact Euclidean distance (m), from a
    /// kd-tree over all valley points: exact for any query point, inside the map or not.
    /// `None` when there are no valleys.
    pub fn nearest(&self, x: f64, y: f64) -> Option<([f64; 2], f64)> {
        let tree = self.tree.as_ref()?;
        let hit = tree
            .query(&[x, y])
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        let p = *self.points.get(hit.item as usize)?;
        Some((p, hit.distance.max(0.0).sqrt()))
    }

    /// Valley points as WGS 84 `[lat, lon]` degrees (for output).
    pub fn points_latlon(&self, terrain: &Terrain) -> Result<Vec<[f64; 2]>, CrsError> {
        self.points
            .iter()
            .map(|p| terrain.to_latlon(p[0], p[1]).map(|(lat, lon)| [lat, lon]))
            .collect()
    }

    /// Number of valley points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when there are no valley points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Mean valley-point deviation of a polyline (paper Eq. 12–14): the mean over the points of
    /// the distance to the nearest valley point. Resample the route first (metrics use 10 m).
    pub fn mean_deviation(&self, points: impl IntoIterator<Item = (f64, f64)>) -> f64 {
        let mut sum = 0.0;
        let mut n = 0usize;
        for (x, y) in points {
            sum += self.nearest(x, y).map_or(f64::INFINITY, |(_, d)| d);
            n += 1;
        }
        if n == 0 { 0.0 } else { sum / n as f64 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_queries_on_a_line_valley() {
        let t = Terrain::from_fn(40, 30, 10.0, "v", |x, _| (x - 205.0).abs()).unwrap();
        let mask = Grid::from_fn(40, 30, |c, _| c == 20);
        let vm = ValleyMap::from_mask(&t, mask, Grid::new(40, 30, 0.0), "test");
        assert_eq!(vm.points().len(), 30);
        assert!((vm.distance_at(205.0, 100.0)).abs() < 1e-6);
        assert!((vm.distance_at(255.0, 100.0) - 50.0).abs() < 1e-3);
        let (p, d) = vm.nearest(305.0, 145.0).unwrap();
        assert!((p[0] - 205.0).abs() < 1e-9 && (d - 100.0).abs() < 1e-9);
        assert!((vm.mean_deviation([(205.0, 5.0), (215.0, 5.0)]) - 5.0).abs() < 1e-9);
        // Off-lattice and outside queries are exact too.
        let (p, d) = vm.nearest(-100.0, 1000.0).unwrap();
        assert!((p[0] - 205.0).abs() < 1e-9 && (p[1] - 295.0).abs() < 1e-9);
        assert!((d - (305.0f64.powi(2) + 705.0f64.powi(2)).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn nearest_matches_brute_force() {
        let t = Terrain::from_fn(50, 40, 7.0, "p", |_, _| 0.0).unwrap();
        let mut state = 99u64;
        let mask = Grid::from_fn(50, 40, |_, _| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) % 37 == 0
        });
        let vm = ValleyMap::from_mask(&t, mask, Grid::new(50, 40, 0.0), "rand");
        assert!(vm.len() > 10);
        for k in 0..500 {
            let x = -30.0 + (k as f64 * 7.31) % 420.0;
            let y = -20.0 + (k as f64 * 13.7) % 330.0;
            let best = vm
                .points()
                .iter()
                .map(|p| ((p[0] - x).powi(2) + (p[1] - y).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min);
            let (p, d) = vm.nearest(x, y).unwrap();
            assert!((d - best).abs() < 1e-9, "{x} {y}");
            assert!((((p[0] - x).powi(2) + (p[1] - y).powi(2)).sqrt() - best).abs() < 1e-9);
        }
    }

    #[test]
    fn empty_map_has_no_nearest() {
        let t = Terrain::from_fn(5, 5, 1.0, "p", |_, _| 0.0).unwrap();
        let vm = ValleyMap::from_mask(&t, Grid::new(5, 5, false), Grid::new(5, 5, 0.0), "e");
        assert!(vm.nearest(1.0, 1.0).is_none());
        assert!(vm.distance_at(1.0, 1.0).is_infinite());
        assert!(vm.is_empty());
    }
}
