//! Valley detection and the [`ValleyMap`] planners query.
//!
//! Detectors, one file each: `curvature` (paper Eq. 5–6), `obstruction` (Eq. 7–9), `flow`
//! (Priority-Flood + D8 thalwegs, a hydrological reference); `distance` holds the exact
//! Euclidean distance transform behind [`ValleyMap::distance_at`].

pub mod distance;

use crate::grid::Grid;
use crate::terrain::Terrain;

/// Valley cells of a workspace with O(1) distance queries.
#[derive(Debug, Clone)]
pub struct ValleyMap {
    mask: Grid<bool>,
    score: Grid<f32>,
    /// Distance (m) from each cell centre to the nearest valley cell centre (exact EDT).
    distance: Grid<f32>,
    /// Linear index of the nearest valley cell for each cell (`u32::MAX` if there is none).
    nearest: Grid<u32>,
    points: Vec<[f64; 2]>,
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
        let (distance, nearest) = distance::edt(&mask, terrain.cell_size());
        let points = mask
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
        Self {
            mask,
            score,
            distance,
            nearest,
            points,
            cell_size: terrain.cell_size(),
            height: terrain.height(),
            method: method.to_string(),
        }
    }

    /// The valley mask (row 0 north).
    pub fn mask(&self) -> &Grid<bool> {
        &self.mask
    }

    /// The detector score raster.
    pub fn score(&self) -> &Grid<f32> {
        &self.score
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

    /// The valley point nearest to `(x, y)` and its exact distance, looked up through the
    /// feature transform of the cell containing the point. `None` when there are no valleys.
    pub fn nearest(&self, x: f64, y: f64) -> Option<([f64; 2], f64)> {
        let w = self.distance.width();
        let h = self.distance.height();
        let c = ((x / self.cell_size).floor().max(0.0) as usize).min(w - 1);
        let r = ((self.height as f64 - y / self.cell_size).floor().max(0.0) as usize).min(h - 1);
        let k = *self.nearest.at(c, r);
        if k == u32::MAX {
            return None;
        }
        let (vc, vr) = self.nearest.col_row(k as usize);
        let p = [
            (vc as f64 + 0.5) * self.cell_size,
            (self.height as f64 - vr as f64 - 0.5) * self.cell_size,
        ];
        Some((p, ((p[0] - x).powi(2) + (p[1] - y).powi(2)).sqrt()))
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
    }
}
