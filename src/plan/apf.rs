//! Artificial potential field baseline (`apf`), after Khatib (1986), *Real-time obstacle
//! avoidance for manipulators and mobile robots*, adapted to terrain the way terrain-following
//! APF planners do: the aircraft flies at terrain + H_safe and is pushed away from ground that
//! stands above that flight altitude and, more gently, from any higher ground nearby.
//!
//! # Forces (2D, dimensionless)
//! At a position `p` with ground `g_p` and flight altitude `z_f = g_p + H_safe`:
//!
//! - **Attraction** (conic far, quadratic near): `F_att = -k_att · (p - goal) / max(|p - goal|,
//!   d_q)` with `d_q = quadratic_radius`, i.e. unit magnitude beyond `d_q`, shrinking linearly
//!   inside it.
//! - **Obstacle repulsion** (Khatib's FIRAS): every cell `q` within the influence radius `ρ0`
//!   whose terrain is above `z_f` (or which is no-fly) pushes with magnitude
//!   `η · (1/u - 1) / u²`, `u = |p - q| / ρ0` (the gradient of `½ η (1/u - 1)²`), along
//!   `(p - q)/|p - q|`.
//! - **High-ground repulsion**: every cell within `ρ0` higher than `g_p` pushes with magnitude
//!   `k_high · (z_q - g_p) / ρ0 · (1 - u)` (a slope, so it steers downhill, towards valleys).
//!
//! Both repulsion sums are divided by the number of cells in the influence disc, so the gains
//! do not depend on the grid resolution. The sums are evaluated on the fly over the cells of
//! the disc (a few hundred per step), which is cheaper than precomputing a field over the whole
//! tile because the obstacle test depends on the current ground height.
//!
//! # Descent, local minima and the honest outcome
//! Fixed-step descent: `p ← p + step · F/|F|`. A move that would cross no-fly terrain is rotated
//! by ±20°, ±40°, … until a flyable one is found. A **local minimum** is declared when the net
//! displacement over the last `stall_window` steps is below `stall_fraction · stall_window ·
//! step` (oscillation or circling) or `|F|` vanishes. The escape is a seeded **random walk** of
//! `escape_steps` steps (Barraquand & Latombe's randomized potential field planner); after
//! `max_escapes` escapes the planner gives up with [`PlanError::Stuck`]. Running past
//! `max_steps` is [`PlanError::BudgetExhausted`]. The goal is reached when it is within one
//! step and the straight segment to it is flyable.
//!
//! The horizontal path then gets the lowest feasible altitude profile
//! ([`crate::plan::profile`]); the turning radius is ignored and reported by the checker.
//! The reported cost is the valley objective's 2D cost of the path
//! ([`crate::plan::profile::path_cost_2d`]), comparable with `dijkstra-valley`.

use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::profile::{endpoints, path_cost_2d, route_from_path, segment_flyable};
use super::{PlanError, Planner, Problem, Route, SearchStats};
use crate::progress::Progress;
use crate::terrain::Terrain;

/// Parameters of the APF planner. Lengths in cells are multiplied by the terrain cell size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ApfParams {
    /// Descent step (cells). Default 1.
    pub step_cells: f64,
    /// Attraction gain. Default 1 (unit force far from the goal).
    pub k_att: f64,
    /// Radius (cells) inside which attraction is quadratic (force shrinks). Default 3.
    pub quadratic_radius_cells: f64,
    /// Influence radius ρ0 of terrain repulsion (cells). Default 6.
    pub influence_radius_cells: f64,
    /// FIRAS gain η for terrain above the flight altitude and no-fly cells. Default 0.5.
    pub eta: f64,
    /// Gain of the high-ground repulsion. Default 4.
    pub k_high: f64,
    /// Steps over which progress is measured for local-minimum detection. Default 20.
    pub stall_window: usize,
    /// Net displacement below this fraction of `stall_window · step` is a local minimum.
    /// Default 0.25.
    pub stall_fraction: f64,
    /// Random-walk steps per escape. Default 20.
    pub escape_steps: usize,
    /// Escapes allowed before giving up with `Stuck`. Default 30.
    pub max_escapes: usize,
    /// Hard limit on descent steps (also capped by the problem's expansion budget). Default
    /// 200 000.
    pub max_steps: usize,
}

impl Default for ApfParams {
    fn default() -> Self {
        Self {
            step_cells: 1.0,
            k_att: 1.0,
            quadratic_radius_cells: 3.0,
            influence_radius_cells: 6.0,
            eta: 0.5,
            k_high: 4.0,
            stall_window: 20,
            stall_fraction: 0.25,
            escape_steps: 20,
            max_escapes: 30,
            max_steps: 200_000,
        }
    }
}

impl ApfParams {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), PlanError> {
        let pos = |n: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(PlanError::InvalidParameter(format!(
                    "apf {n} must be > 0, got {v}"
                )))
            }
        };
        let nonneg = |n: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(PlanError::InvalidParameter(format!(
                    "apf {n} must be >= 0, got {v}"
                )))
            }
        };
        pos("step_cells", self.step_cells)?;
        pos("k_att", self.k_att)?;
        pos("quadratic_radius_cells", self.quadratic_radius_cells)?;
        pos("influence_radius_cells", self.influence_radius_cells)?;
        nonneg("eta", self.eta)?;
        nonneg("k_high", self.k_high)?;
        if !(self.stall_fraction > 0.0 && self.stall_fraction < 1.0) {
            return Err(PlanError::InvalidParameter(format!(
                "apf stall_fraction must be in (0, 1), got {}",
                self.stall_fraction
            )));
        }
        for (n, v) in [
            ("stall_window", self.stall_window),
            ("escape_steps", self.escape_steps),
            ("max_steps", self.max_steps),
        ] {
            if v == 0 {
                return Err(PlanError::InvalidParameter(format!(
                    "apf {n} must be at least 1"
                )));
            }
        }
        if self.influence_radius_cells > 100.0 {
            return Err(PlanError::InvalidParameter(format!(
                "apf influence_radius_cells must be at most 100, got {}",
                self.influence_radius_cells
            )));
        }
        Ok(())
    }
}

/// The artificial potential field planner (`apf`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Apf {
    /// Parameters.
    pub params: ApfParams,
}

/// The force field at a point, precomputed disc geometry included.
struct Field<'a> {
    terrain: &'a Terrain,
    params: ApfParams,
    margin: f64,
    goal: [f64; 2],
    rho: f64,
    d_q: f64,
    /// Cell offsets `(dc, dr)` inside the influence disc (of the cell lattice).
    disc: Vec<(isize, isize)>,
}

impl Field<'_> {
    /// Total force at `p` (attraction + repulsion).
    fn force(&self, p: [f64; 2]) -> [f64; 2] {
        let t = self.terrain;
        let (gx, gy) = (self.goal[0] - p[0], self.goal[1] - p[1]);
        let dg = gx.hypot(gy);
        let k = self.params.k_att / dg.max(self.d_q);
        let mut f = [k * gx, k * gy];
        let Some(ground) = t.elevation_at(p[0], p[1]) else {
            return f;
        };
        let z_fly = ground + self.margin;
        let (fc, fr) = t.to_cell(p[0], p[1]);
        let (c0, r0) = (fc.round() as isize, fr.round() as isize);
        let (w, h) = (t.width() as isize, t.height() as isize);
        let elev = t.elevation().data();
        let cell = t.cell_size();
        let norm = 1.0 / self.disc.len() as f64;
        let mut rep = [0.0f64; 2];
        for &(dc, dr) in &self.disc {
            let (c, r) = (c0 + dc, r0 + dr);
            if c < 0 || r < 0 || c >= w || r >= h {
                continue;
            }
            let (qx, qy) = t.cell_center(c as usize, r as usize);
            let (vx, vy) = (p[0] - qx, p[1] - qy);
            let d = vx.hypot(vy);
            if d > self.rho {
                continue;
            }
            let d_eff = d.max(cell / 2.0);
            let u = d_eff / self.rho;
            let (nx, ny) = if d > 1e-9 {
                (vx / d, vy / d)
            } else {
                (0.0, 0.0)
            };
            let zq = f64::from(elev[(r * w + c) as usize]);
            let mut mag = 0.0;
            if !zq.is_finite() || zq > z_fly {
                mag += self.params.eta * (1.0 / u - 1.0) / (u * u);
            }
            if zq.is_finite() && zq > ground {
                mag += self.params.k_high * (zq - ground) / self.rho * (1.0 - u);
            }
            rep[0] += mag * nx;
            rep[1] += mag * ny;
        }
        f[0] += rep[0] * norm;
        f[1] += rep[1] * norm;
        f
    }
}

/// Outcome counters of one APF run, for reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct ApfCounts {
    /// Descent steps taken (random-walk steps included).
    pub steps: usize,
    /// Local minima met (escapes started).
    pub local_minima: usize,
}

impl Planner for Apf {
    fn name(&self) -> &'static str {
        "apf"
    }

    fn plan(&self, problem: &Problem<'_>, progress: &mut dyn Progress) -> Result<Route, PlanError> {
        // A 2D planner: zones with a floor or a ceiling are routed around (their columns
        // closed), like the zones closed from the ground.
        super::with_band_columns_closed(problem, |problem| self.plan_2d(problem, progress))
    }
}

impl Apf {
    /// [`Planner::plan`] on a workspace whose no-fly zones are all closed columns.
    fn plan_2d(
        &self,
        problem: &Problem<'_>,
        progress: &mut dyn Progress,
    ) -> Result<Route, PlanError> {
        let p = self.params;
        p.validate()?;
        let (start, goal) = endpoints(problem)?;
        let t0 = Instant::now();
        let terrain = problem.terrain;
        let cell = terrain.cell_size();
        let step = p.step_cells * cell;
        let rho = p.influence_radius_cells * cell;
        let rc = p.influence_radius_cells.ceil() as isize + 1;
        let mut disc = Vec::new();
        for dr in -rc..=rc {
            for dc in -rc..=rc {
                if ((dc * dc + dr * dr) as f64).sqrt() <= p.influence_radius_cells + 0.5 {
                    disc.push((dc, dr));
                }
            }
        }
        let field = Field {
            terrain,
            params: p,
            margin: problem.aircraft.safety_margin_m,
            goal: [goal[0], goal[1]],
            rho,
            d_q: p.quadratic_radius_cells * cell,
            disc,
        };
        let preprocess = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let mut rng = ChaCha8Rng::seed_from_u64(problem.seed);
        let max_steps = p.max_steps.min(problem.budget.max_expansions.max(1));
        let g = [goal[0], goal[1]];
        let mut pos = [start[0], start[1]];
        let mut path = vec![pos];
        let mut counts = ApfCounts::default();
        let mut evals = 0usize;
        // Index in `path` from which stall detection restarts (after an escape).
        let mut window_start = 0usize;
        loop {
            if (g[0] - pos[0]).hypot(g[1] - pos[1]) <= step && segment_flyable(terrain, pos, g) {
                path.push(g);
                break;
            }
            if counts.steps >= max_steps {
                return Err(PlanError::BudgetExhausted {
                    expanded: counts.steps,
                    elapsed_s: t1.elapsed().as_secs_f64(),
                    detail: format!(
                        "apf step limit {max_steps} reached after {} local minima",
                        counts.local_minima
                    ),
                });
            }
            if counts.steps % 256 == 0 {
                if progress.is_cancelled() {
                    return Err(PlanError::Cancelled);
                }
                let el = t1.elapsed().as_secs_f64();
                if el > problem.budget.max_time_s {
                    return Err(PlanError::BudgetExhausted {
                        expanded: counts.steps,
                        elapsed_s: el,
                        detail: format!("apf time limit {:.1} s", problem.budget.max_time_s),
                    });
                }
            }
            let f = field.force(pos);
            evals += 1;
            let fm = f[0].hypot(f[1]);
            let mut stalled = fm.is_nan() || fm <= 1e-12;
            let mut next = None;
            if !stalled {
                let base = f[1].atan2(f[0]);
                for k in 0..=8u32 {
                    let turn = (20f64).to_radians() * k.div_ceil(2) as f64;
                    let a = if k % 2 == 1 { base + turn } else { base - turn };
                    let q = [pos[0] + step * a.cos(), pos[1] + step * a.sin()];
                    if segment_flyable(terrain, pos, q) {
                        next = Some(q);
                        break;
                    }
                }
                stalled = next.is_none();
            }
            if let Some(q) = next {
                pos = q;
                path.push(q);
                counts.steps += 1;
            }
            let n = path.len() - 1;
            if !stalled && n >= window_start + p.stall_window {
                let old = path[n - p.stall_window];
                let moved = (pos[0] - old[0]).hypot(pos[1] - old[1]);
                stalled = moved < p.stall_fraction * p.stall_window as f64 * step;
            }
            if stalled {
                if counts.local_minima >= p.max_escapes {
                    return Err(PlanError::Stuck(format!(
                        "apf stayed in a local minimum near ({:.0} m, {:.0} m), {:.0} m from \
                         the goal, after {} random-walk escapes of {} steps ({} steps in all)",
                        pos[0],
                        pos[1],
                        (g[0] - pos[0]).hypot(g[1] - pos[1]),
                        p.max_escapes,
                        p.escape_steps,
                        counts.steps
                    )));
                }
                counts.local_minima += 1;
                for _ in 0..p.escape_steps {
                    for _try in 0..16 {
                        let a = rng.random_range(0.0..std::f64::consts::TAU);
                        let q = [pos[0] + step * a.cos(), pos[1] + step * a.sin()];
                        if segment_flyable(terrain, pos, q) {
                            pos = q;
                            path.push(q);
                            counts.steps += 1;
                            break;
                        }
                    }
                }
                window_start = path.len() - 1;
            }
        }
        if counts.local_minima > 0 {
            progress.note(&format!(
                "apf escaped {} local minima by random walks",
                counts.local_minima
            ));
        }
        let cost = path_cost_2d(problem, &path).ok_or_else(|| {
            PlanError::NoRoute("apf path crosses no-fly terrain (internal check)".into())
        })?;
        let stats = SearchStats {
            expanded: counts.steps,
            generated: evals,
            plan_time_s: t1.elapsed().as_secs_f64(),
            preprocess_time_s: preprocess,
            cost,
            ..SearchStats::default()
        };
        route_from_path(problem, self.name(), &path, stats, progress)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use crate::progress::NoProgress;
    use crate::valley::ValleyMap;

    fn problem<'a>(t: &'a Terrain, v: &'a ValleyMap, s: (f64, f64), g: (f64, f64)) -> Problem<'a> {
        Problem {
            seed: 1,
            exposure: None,
            ..Problem::new(t, v, s, g)
        }
    }

    #[test]
    fn flat_ground_goes_straight_to_the_goal() {
        let t = Terrain::from_fn(60, 40, 50.0, "flat", |_, _| 100.0).unwrap();
        let v = ValleyMap::from_mask(&t, Grid::new(60, 40, false), Grid::new(60, 40, 0.0), "none");
        let pb = problem(&t, &v, (200.0, 1000.0), (2800.0, 1000.0));
        let r = Apf::default().plan(&pb, &mut NoProgress).unwrap();
        assert!((r.samples.last().unwrap().s - 2600.0).abs() < 1e-6);
        assert_eq!(r.waypoints.len(), 2);
    }

    #[test]
    fn a_ridge_across_the_way_is_a_local_minimum_that_can_end_in_stuck() {
        // A concave wall (a U open towards the start) far above the flight altitude.
        let t = Terrain::from_fn(80, 80, 50.0, "cup", |x, y| {
            let inside_u = (1500.0..2500.0).contains(&x) && (2400.0..2600.0).contains(&y)
                || (1500.0..1700.0).contains(&x) && (1200.0..2600.0).contains(&y)
                || (2300.0..2500.0).contains(&x) && (1200.0..2600.0).contains(&y);
            if inside_u { 2000.0 } else { 100.0 }
        })
        .unwrap();
        let v = ValleyMap::from_mask(&t, Grid::new(80, 80, false), Grid::new(80, 80, 0.0), "none");
        let pb = problem(&t, &v, (2000.0, 1500.0), (2000.0, 3800.0));
        let planner = Apf {
            params: ApfParams {
                max_escapes: 0,
                ..ApfParams::default()
            },
        };
        match planner.plan(&pb, &mut NoProgress) {
            Err(PlanError::Stuck(msg)) => assert!(msg.contains("local minimum"), "{msg}"),
            other => panic!("expected Stuck, got {other:?}"),
        }
        // With escapes it may get out or not, but it must end with a typed outcome.
        let r = Apf::default().plan(&pb, &mut NoProgress);
        assert!(matches!(r, Ok(_) | Err(PlanError::Stuck(_))), "{r:?}");
    }

    #[test]
    fn bad_parameters_are_rejected() {
        let p = ApfParams {
            step_cells: 0.0,
            ..ApfParams::default()
        };
        assert!(p.validate().is_err());
    }
}
