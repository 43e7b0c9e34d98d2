//! The paper's objective, reproduced literally for comparison (`objective = "paper"`):
//! `F = G + H`, `H = w1·D_v + w2·C_a + w3·C_p + w4·C_h + w5·C_va` (Eq. 10–18).
//!
//! - `G`: 3D path length from the start to the node (Sec. 4.3, "accounting for the distance
//!   travelled"; Eq. 16–17).
//! - `D_v` (Eq. 12–14): mean over the route points so far (the nodes, start included) of the
//!   distance to the nearest valley point ([`ValleyMap::distance_at`]).
//! - `C_a` (Eq. 15): mean altitude of those route points (m MSL).
//! - `C_p`: the text of Sec. 4.3 describes it as "the path length from the current point to the
//!   target point" used "to expedite the target location process", while Eq. 17 sums the length
//!   so far — which would only duplicate `G`. We follow the text: the 3D straight-line distance
//!   from the node to the goal.
//! - `C_h = K_h · (h_{i+1} − h_i)` (Eq. 18): the altitude change of the step (negative when
//!   descending).
//! - `C_va`: a **negative** constant `-valley_bonus` when the new node is a valley point, else 0.
//!   A node is a valley point when it lies within half a cell of a valley cell
//!   (`distance_at ≤ cell/2`) or when the obstruction test of Eq. 7–9 holds for its own heading:
//!   the terrain at `obstruction_offset_m` to its left and to its right (perpendicular to the
//!   heading) is higher than the node's altitude.
//!
//! Node comparison and the open list use `F`; the search stops at the first collision-free
//! analytic connection to the goal (the paper "breaks and traces back"). `F` is neither
//! admissible nor consistent (path-so-far averages and a negative bonus inside `H`), so no
//! optimality is claimed for this mode. The weights are not given in the paper; the defaults
//! below are our choice, documented and overridable.

use serde::{Deserialize, Serialize};

use crate::terrain::Terrain;
use crate::valley::ValleyMap;

/// Weights of the paper objective. Costs are in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PaperWeights {
    /// w1, weight of the mean valley deviation D_v (m).
    pub w1: f64,
    /// w2, weight of the mean altitude C_a (m).
    pub w2: f64,
    /// w3, weight of the remaining distance C_p (m).
    pub w3: f64,
    /// w4, weight of the height cost C_h.
    pub w4: f64,
    /// w5, weight of the valley cost C_va.
    pub w5: f64,
    /// K_h of Eq. 18 (per metre of altitude change).
    pub k_h: f64,
    /// Magnitude of the negative valley cost (m); C_va = -valley_bonus at valley points.
    pub valley_bonus: f64,
    /// Lateral offset (m) of the obstruction test's side points (Eq. 7–8).
    pub obstruction_offset_m: f64,
}

impl Default for PaperWeights {
    fn default() -> Self {
        Self {
            w1: 1.0,
            w2: 0.1,
            w3: 1.0,
            w4: 1.0,
            w5: 1.0,
            k_h: 1.0,
            valley_bonus: 50.0,
            obstruction_offset_m: 300.0,
        }
    }
}

impl PaperWeights {
    /// Checks that the numbers are finite (weights may be any sign, as in the paper).
    pub fn validate(&self) -> Result<(), String> {
        for (n, v) in [
            ("w1", self.w1),
            ("w2", self.w2),
            ("w3", self.w3),
            ("w4", self.w4),
            ("w5", self.w5),
            ("k_h", self.k_h),
            ("valley_bonus", self.valley_bonus),
        ] {
            if !v.is_finite() {
                return Err(format!("paper weight {n} must be finite, got {v}"));
            }
        }
        if !(self.obstruction_offset_m.is_finite() && self.obstruction_offset_m > 0.0) {
            return Err(format!(
                "obstruction_offset_m must be > 0, got {}",
                self.obstruction_offset_m
            ));
        }
        Ok(())
    }

    /// True when the node at `(x, y, z)` with compass heading `psi` is a valley point (see module
    /// docs).
    pub fn is_valley_point(
        &self,
        terrain: &Terrain,
        valleys: &ValleyMap,
        x: f64,
        y: f64,
        z: f64,
        psi: f64,
    ) -> bool {
        if valleys.distance_at(x, y) <= terrain.cell_size() / 2.0 {
            return true;
        }
        // Eq. 7–9: side points perpendicular to the heading; right is (cos ψ, -sin ψ).
        let (s, c) = psi.sin_cos();
        let d = self.obstruction_offset_m;
        let left = terrain.elevation_at(x - d * c, y + d * s);
        let right = terrain.elevation_at(x + d * c, y - d * s);
        matches!((left, right), (Some(l), Some(r)) if z < l && z < r)
    }

    /// `H` of Eq. 10 from its parts: the mean deviation and altitude over the route points so far,
    /// the remaining 3D distance, the step's altitude change and the valley flag.
    pub fn h(&self, mean_dev: f64, mean_alt: f64, remaining: f64, dz: f64, valley: bool) -> f64 {
        let c_va = if valley { -self.valley_bonus } else { 0.0 };
        self.w1 * mean_dev
            + self.w2 * mean_alt
            + self.w3 * remaining
            + self.w4 * self.k_h * dz
            + self.w5 * c_va
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;

    #[test]
    fn obstruction_test_finds_a_v_valley_floor() {
        // V valley along y with its floor at x = 1005 m.
        let t = Terrain::from_fn(67, 20, 30.0, "v", |x, _| (x - 1005.0).abs() * 0.5).unwrap();
        let vm = ValleyMap::from_mask(&t, Grid::new(67, 20, false), Grid::new(67, 20, 0.0), "none");
        let p = PaperWeights::default();
        // Heading north at the floor, 100 m up: walls at ±300 m are 150 m high.
        assert!(p.is_valley_point(&t, &vm, 1005.0, 300.0, 100.0, 0.0));
        // Heading east along the slope: no obstruction on both sides.
        assert!(!p.is_valley_point(&t, &vm, 1005.0, 300.0, 100.0, std::f64::consts::FRAC_PI_2));
        // Too high to be obstructed.
        assert!(!p.is_valley_point(&t, &vm, 1005.0, 300.0, 200.0, 0.0));
        assert!(p.h(10.0, 100.0, 0.0, 0.0, true) < p.h(10.0, 100.0, 0.0, 0.0, false));
    }
}
