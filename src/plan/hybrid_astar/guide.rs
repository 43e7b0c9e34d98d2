//! Altitude-aware guidance of the search order: a coarse 3D cost-to-go over (block, level)
//! states that knows the climb and dive limits, computed once per goal.
//!
//! # Why
//! The admissible heuristic of [`super::heuristic`] is two-dimensional: it prices the terrain
//! under the route but not the altitude the aircraft must already have when it gets there. In
//! a basin whose exits are steeper than the climb limit (a side valley closed by walls, the
//! foot of a divide) every state that arrives too low is a dead end or must circle to climb;
//! the 2D bound cannot tell them from the states that started climbing early enough, and the
//! search expands the basin at every (heading, altitude band) before it finds the way out
//! (measured on the Karakoram pairs that climb 1.4–1.8 km over a divide: ~150 states per cell,
//! 0.4–0.8 M expansions).
//!
//! # Model
//! The workspace is cut into square blocks of about [`GuideParams::block_m`] (whole cells).
//! Each block has a floor `f(b) = min terrain + H_safe` over its valid cells and a valley
//! distance `v(b) = min` over them (both optimistic, like the 2D bound). States are
//! `(b, j)` with altitude `z = f(b) + j · Δz` — levels measured from the block's own floor,
//! so terrain-following costs nothing extra — for `j` up to [`GuideParams::agl_span_m`], with
//! `Δz = L · tan γ_climb` (`L` the block size): one level is exactly one block of climb at the
//! limit. Moves:
//! - to one of the 8 neighbour blocks (distance `L` or `√2 L`) when the altitude change is
//!   within the climb and dive limits over that distance;
//! - a climb of one level in place (circling: `L` horizontal metres flown at the limit) and a
//!   descent of one level in place (`Δz / tan γ_dive` metres).
//!
//! Each move is charged the default objective ([`crate::plan::CostWeights::element`]) with
//! the mean valley distance and mean altitude of its ends. One Dijkstra backwards from the
//! goal gives `G(b, j)`; the query interpolates linearly between levels.
//!
//! # How it is used
//! `G` is an estimate, not a bound (blocks, levels and the absent turning radius make it
//! neither), so it only reorders the search inside a window that keeps a stated bound: the
//! priority term of a node is `min(max(ε · h_2d + h_climb, w · G), cap · h)`, `h` being the
//! admissible heuristic. Where the 2D priority already sees the cost (open valleys, low relief)
//! `w · G` is below it and nothing changes; states that are too low for the terrain ahead have
//! a large `G` and move back in the queue. Every priority term lies in `[h, max(ε, cap) · h]`,
//! so the route's cost is at most `max(ε, cap)` times the optimum of the search graph
//! (weighted A*; `cap = 2.5` by default).
//!
//! Only blocks in a corridor are modelled: those whose 2D block cost from the start plus that
//! to the goal is within [`GuideParams::reach`] times the start-to-goal cost; elsewhere the
//! 2D priority stands.
//!
//! # Threats
//! With an exposure term (`Problem::exposure`) each state `(b, j)` also has an exposure rate
//! per metre: `w · Σ_t weight_t · s_t(b, j)`, where `s_t(b, j)` is the fraction of the block's
//! valid cells whose masking altitude for threat `t` is at or below the state's altitude (the
//! share of the block the aircraft would be seen over at that level), and `w` the exposure
//! weight (under `--avoid-detection`, where seen states are forbidden, `20 ×` the length
//! weight). A move pays its horizontal length times the mean rate of its two ends. The
//! admissible 2D bound can only count threats that see *every* flyable altitude of a cell;
//! where the aircraft could hide by flying lower (dead ground), the search's states are mostly
//! seen and, without this term, flood the queue; the guide tells it which altitudes are hidden.
//! It changes the search order only (`G` is an estimate, the bound above still holds).
//!
//! Measured on the Karakoram pairs (`benches/plan.rs`): expansions 390 k → 7 k and 840 k → 60 k
//! on the two that climb over a divide, with lower routes; the 2D bound alone is unchanged on
//! the low-relief workspaces. Units: metres; cost in the objective's units.

use serde::{Deserialize, Serialize};

use crate::grid::EIGHT_MOVES;
use crate::plan::queue::{AnyQueue, Frontier};
use crate::plan::{CostWeights, PlanError};
use crate::progress::Progress;
use crate::terrain::Terrain;
use crate::valley::ValleyMap;
use crate::visibility::exposure::ExposureTerm;

/// Most altitude levels per block the guidance models (more: no guidance).
pub const MAX_LEVELS: usize = 4096;
/// Most (block, level) states the guidance allocates (8 bytes each; more: no guidance).
pub const MAX_STATES: usize = 1 << 25;

/// Parameters of the altitude-aware guidance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuideParams {
    /// Use the guidance (default objective only).
    pub enabled: bool,
    /// Block size (m), rounded to whole cells (at least one). 250 m by default; 200 m (2
    /// cells at 90 m) finds 0.5–2.5 % cheaper routes on the Karakoram and Amazon scenario
    /// pairs but makes the search exhaust its budget on a third of the synthetic demo
    /// terrain's random pairs (docs/OPTIMALITY.md, session 10), so it is an option.
    pub block_m: f64,
    /// Highest level above the block floor (m); states above it take the top level's value.
    pub agl_span_m: f64,
    /// Corridor of the model: blocks whose 2D block cost via them is at most this many times
    /// the start-to-goal block cost (the rest keep the 2D priority). With 200 m blocks, 1.1
    /// gives the same routes on the scenario pairs as 1.2 for 37–40 % fewer guide states.
    pub reach: f64,
    /// Weight `w` of the estimate in the priority.
    pub weight: f64,
    /// Largest priority term as a multiple of the admissible heuristic: the route's cost is at
    /// most `max(cap, ε)` times the optimum of the search graph.
    pub cap: f64,
}

impl Default for GuideParams {
    fn default() -> Self {
        Self {
            enabled: true,
            block_m: 250.0,
            agl_span_m: 800.0,
            reach: 1.2,
            weight: 1.7,
            cap: 2.5,
        }
    }
}

impl GuideParams {
    /// Checks the parameter ranges.
    pub fn validate(&self) -> Result<(), PlanError> {
        for (n, v) in [
            ("guide.block_m", self.block_m),
            ("guide.agl_span_m", self.agl_span_m),
            ("guide.weight", self.weight),
            ("guide.reach", self.reach),
            ("guide.cap", self.cap),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(PlanError::InvalidParameter(format!(
                    "{n} must be finite and > 0, got {v}"
                )));
            }
        }
        Ok(())
    }
}

/// The coarse altitude-aware cost-to-go of one goal.
#[derive(Debug, Clone)]
pub struct AltitudeGuide {
    block: usize,
    cell: f64,
    width: usize,
    height: usize,
    bw: usize,
    dz: f64,
    levels: usize,
    /// Floor altitude per block (m); NaN = no valid cell.
    floor: Vec<f64>,
    /// Cost-to-go per (block, level); INFINITY = no route in the model.
    cost: Vec<f64>,
}

/// Limits of the aircraft the guidance needs.
#[derive(Debug, Clone, Copy)]
pub struct GuideLimits {
    /// H_safe (m).
    pub margin_m: f64,
    /// tan of the largest climb angle.
    pub tan_climb: f64,
    /// tan of the largest dive angle.
    pub tan_dive: f64,
}

impl AltitudeGuide {
    /// Builds the blocks and runs the backward Dijkstra from the goal `(x, y, z)`.
    /// `None` when the goal lies outside the model (no valid block, or above the top level).
    #[allow(clippy::too_many_arguments)]
    pub fn compute(
        terrain: &Terrain,
        valleys: &ValleyMap,
        weights: &CostWeights,
        limits: GuideLimits,
        z_ref: f64,
        start: (f64, f64, f64),
        goal: (f64, f64, f64),
        params: &GuideParams,
        exposure: Option<&ExposureTerm<'_>>,
        progress: &mut dyn Progress,
    ) -> Result<Option<Self>, PlanError> {
        let (w, h) = (terrain.width(), terrain.height());
        let cell = terrain.cell_size();
        let block = ((params.block_m / cell).round() as usize).max(1);
        let (bw, bh) = (w.div_ceil(block), h.div_ceil(block));
        let nblocks = bw * bh;
        let elev = terrain.elevation().data();
        let vd = valleys.distance_grid().data();
        let mut floor = vec![f64::INFINITY; nblocks];
        let mut vmin = vec![f64::INFINITY; nblocks];
        for r in 0..h {
            let brow = (r / block) * bw;
            for c in 0..w {
                let i = r * w + c;
                let e = elev[i];
                if e.is_nan() {
                    continue;
                }
                let b = brow + c / block;
                floor[b] = floor[b].min(f64::from(e));
                vmin[b] = vmin[b].min(f64::from(vd[i]));
            }
        }
        for f in &mut floor {
            *f = if f.is_finite() {
                *f + limits.margin_m
            } else {
                f64::NAN
            };
        }
        let l = block as f64 * cell;
        let dz = l * limits.tan_climb;
        if !(dz > 0.0 && limits.tan_dive > 0.0) {
            return Ok(None);
        }
        // Levels above the block floor up to the span, and no higher than the relief needs
        // (flat workspaces get few): the relief of the reference range, so that a corridor
        // workspace gets the levels of the area it stands for.
        let (rlo, rhi) = terrain.reference_range();
        let span = params.agl_span_m.min((rhi - rlo).max(0.0) + dz);
        // Bounded before allocating: a tiny climb limit (e.g. 0.001°) would ask for millions of
        // levels; the guidance is then left out (the 2D priority stands, the bound holds).
        let levels_f = (span / dz).ceil().max(1.0) + 1.0;
        if !(levels_f <= MAX_LEVELS as f64 && levels_f * nblocks as f64 <= MAX_STATES as f64) {
            return Ok(None);
        }
        let levels = levels_f as usize;
        let mut guide = Self {
            block,
            cell,
            width: w,
            height: h,
            bw,
            dz,
            levels,
            floor,
            cost: vec![f64::INFINITY; nblocks * levels],
        };
        let Some(gb) = guide.block_of(goal.0, goal.1) else {
            return Ok(None);
        };
        let jg = ((goal.2 - guide.floor[gb]) / dz).round().max(0.0) as usize;
        if guide.floor[gb].is_nan() || jg >= levels {
            return Ok(None);
        }
        // Corridor: blocks whose 2D block cost from the start plus that to the goal is within
        // `reach` times the start-to-goal cost (plus two blocks of slack); the others stay out
        // of the model and the search keeps its 2D priority there.
        let ka = weights.w_altitude / weights.altitude_scale_m;
        let per_m: Vec<f64> = (0..nblocks)
            .map(|b| {
                weights.w_length
                    + weights.w_valley * (vmin[b] / weights.valley_scale_m).min(1.0)
                    + ka * (guide.floor[b] - z_ref).max(0.0)
            })
            .collect();
        if let Some(sb) = guide.block_of(start.0, start.1) {
            let dg = block_dijkstra(&guide.floor, &per_m, bw, l, gb);
            let ds = block_dijkstra(&guide.floor, &per_m, bw, l, sb);
            let slack = 2.0 * l * per_m[gb].max(per_m[sb]);
            let limit = params.reach * dg[sb] + slack;
            for (f, (a, b)) in guide.floor.iter_mut().zip(dg.iter().zip(&ds)) {
                // Unreachable blocks (infinite or NaN sums) are outside too.
                if a + b > limit || (a + b).is_nan() {
                    *f = f64::NAN;
                }
            }
        }
        let active = guide.floor.iter().filter(|f| !f.is_nan()).count();
        let rates = exposure
            .filter(|e| !e.masking.is_empty() && (e.avoid || e.w_exposure > 0.0))
            .map(|e| guide.exposure_rates(e, weights));
        progress.start("altitude guide", (active * levels) as u64);
        guide.backward(
            gb * levels + jg,
            &vmin,
            weights,
            limits,
            z_ref,
            rates.as_deref(),
            progress,
        )?;
        progress.finish();
        Ok(Some(guide))
    }

    /// The exposure rate per metre of every (block, level) state of the model (see the
    /// [module docs](self)); 0 outside the model.
    fn exposure_rates(&self, e: &ExposureTerm<'_>, weights: &CostWeights) -> Vec<f64> {
        let (nl, bw, block) = (self.levels, self.bw, self.block);
        let w = if e.avoid {
            20.0 * weights.w_length
        } else {
            e.w_exposure
        };
        let mut rates = vec![0.0f64; self.floor.len() * nl];
        let mut masks: Vec<f32> = Vec::with_capacity(block * block);
        for (b, &f) in self.floor.iter().enumerate() {
            if f.is_nan() {
                continue;
            }
            let (bc, br) = (b % bw, b / bw);
            let (c0, r0) = (bc * block, br * block);
            let (c1, r1) = ((c0 + block).min(self.width), (r0 + block).min(self.height));
            for field in e.masking.fields() {
                masks.clear();
                for r in r0..r1 {
                    for c in c0..c1 {
                        let m = field.at_cell(c, r);
                        // NaN: no valid cell (or no field there); counted as never seen.
                        masks.push(if m.is_nan() { f32::INFINITY } else { m });
                    }
                }
                if masks.is_empty() {
                    continue;
                }
                masks.sort_unstable_by(f32::total_cmp);
                let n = masks.len() as f64;
                let wt = w * field.site().weight;
                let mut k = 0usize;
                for j in 0..nl {
                    let z = (f + j as f64 * self.dz) as f32;
                    while k < masks.len() && masks[k] <= z {
                        k += 1;
                    }
                    rates[b * nl + j] += wt * k as f64 / n;
                }
            }
        }
        rates
    }

    /// The block index of `(x, y)` in the guide `compute` builds on `terrain` with `params`
    /// (as its own lookup): the start's block is part of a cached guide's key.
    pub(crate) fn block_index(
        terrain: &Terrain,
        params: &GuideParams,
        x: f64,
        y: f64,
    ) -> Option<usize> {
        let (w, h) = (terrain.width(), terrain.height());
        let cell = terrain.cell_size();
        let block = ((params.block_m / cell).round() as usize).max(1);
        Self::block_in(block, cell, w, h, w.div_ceil(block), x, y)
    }

    fn block_of(&self, x: f64, y: f64) -> Option<usize> {
        Self::block_in(
            self.block,
            self.cell,
            self.width,
            self.height,
            self.bw,
            x,
            y,
        )
    }

    #[inline]
    fn block_in(
        block: usize,
        cell: f64,
        width: usize,
        height: usize,
        bw: usize,
        x: f64,
        y: f64,
    ) -> Option<usize> {
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        let c = (x / cell) as usize;
        let r = (height as f64 - y / cell).floor();
        if r < 0.0 || c > width {
            return None;
        }
        let r = (r as usize).min(height - 1);
        let c = c.min(width - 1);
        Some((r / block) * bw + c / block)
    }

    /// The estimated cost-to-go at `(x, y, z)`; `None` outside the model (off the map, over
    /// an invalid block, or above the top level).
    #[inline]
    pub fn at(&self, x: f64, y: f64, z: f64) -> Option<f64> {
        let b = self.block_of(x, y)?;
        let f = self.floor[b];
        // Above the top level: the top level's value (descending costs no climb).
        let j = ((z - f) / self.dz).clamp(0.0, (self.levels - 1) as f64);
        if j.is_nan() {
            return None;
        }
        let j0 = (j as usize).min(self.levels - 2);
        let t = j - j0 as f64;
        let a = self.cost[b * self.levels + j0];
        let c = self.cost[b * self.levels + j0 + 1];
        let v = match (a.is_finite(), c.is_finite()) {
            (true, true) => a + t * (c - a),
            (true, false) => a,
            (false, true) => c,
            (false, false) => f64::INFINITY,
        };
        Some(v)
    }

    /// Dijkstra backwards from state `goal` over the moves of the module docs, with a bucket
    /// queue ([`crate::plan::bucket`]): every move costs at least `w_length ×` its horizontal
    /// length, so labels are final when their bucket is reached.
    #[allow(clippy::too_many_arguments)]
    fn backward(
        &mut self,
        goal: usize,
        vmin: &[f64],
        weights: &CostWeights,
        limits: GuideLimits,
        z_ref: f64,
        rates: Option<&[f64]>,
        progress: &mut dyn Progress,
    ) -> Result<(), PlanError> {
        let (bw, nl, dz) = (self.bw, self.levels, self.dz);
        // The exposure of a move of horizontal length `ds` between states `a` and `b`.
        let rate_max = rates.map_or(0.0, |r| r.iter().fold(0.0f64, |a, &v| a.max(v)));
        let seen = |ds: f64, a: usize, b: usize| -> f64 {
            match rates {
                Some(r) => ds * 0.5 * (r[a] + r[b]),
                None => 0.0,
            }
        };
        let bh = self.floor.len() / bw;
        let l = self.block as f64 * self.cell;
        let inv_dz = 1.0 / dz;
        // The objective of a move: horizontal `ds`, climb `c`, valley field `fv` (per metre) and
        // mean altitude `z`. The 3D length uses sqrt(ds² + c²) ≤ ds + c² / (2 ds) (moves climb
        // at most tan 15° or so: the bound is within 0.1 %), which saves a square root.
        let (wl, wc) = (weights.w_length, weights.w_climb);
        let ka = weights.w_altitude / weights.altitude_scale_m;
        let mv = |ds: f64, c: f64, fv: f64, z: f64| -> f64 {
            wl * (ds + c * c / (2.0 * ds)) + ds * (fv + ka * (z - z_ref).max(0.0)) + wc * c.max(0.0)
        };
        let fv: Vec<f64> = vmin
            .iter()
            .map(|&v| weights.w_valley * (v / weights.valley_scale_m).min(1.0))
            .collect();
        let climb_loop = dz / limits.tan_climb;
        let dive_loop = dz / limits.tan_dive;
        // Moves cost at least w_length × their horizontal length and at most the dearest move
        // at the top of the workspace.
        let min_edge = weights.w_length * l.min(climb_loop).min(dive_loop);
        let ztop = self
            .floor
            .iter()
            .filter(|f| !f.is_nan())
            .fold(z_ref, |a, &f| a.max(f))
            + nl as f64 * dz;
        let fvmax = fv.iter().fold(0f64, |a, &f| a.max(f));
        let ds_max = std::f64::consts::SQRT_2 * l + climb_loop + dive_loop;
        let max_edge = mv(
            ds_max,
            2.0 * dz + std::f64::consts::SQRT_2 * l * (limits.tan_climb + limits.tan_dive),
            fvmax,
            ztop,
        ) + ds_max * rate_max;
        let mut queue = AnyQueue::new(min_edge, max_edge, self.cost.len());
        self.cost[goal] = 0.0;
        queue.push(0.0, goal);
        let mut settled = 0u64;
        while let Some(s) = queue.pop(&self.cost) {
            let d = self.cost[s];
            settled += 1;
            if settled % 65_536 == 0 {
                progress.advance(65_536);
                if progress.is_cancelled() {
                    return Err(PlanError::Cancelled);
                }
            }
            let (b2, j2) = (s / nl, s % nl);
            let f2 = self.floor[b2];
            let z2 = f2 + j2 as f64 * dz;
            let fv2 = fv[b2];
            let cost = &mut self.cost;
            // Relaxes predecessor `p` with the move cost `$c`, evaluated only when `p` is not
            // settled yet.
            macro_rules! relax {
                ($p:expr, $c:expr) => {{
                    let p = $p;
                    if cost[p] > d {
                        let nd = d + $c;
                        if nd < cost[p] {
                            cost[p] = nd;
                            queue.push(nd, p);
                        }
                    }
                }};
            }
            // Circling in place: climb one level into (b2, j2), or descend one level into it.
            if j2 >= 1 {
                relax!(
                    s - 1,
                    mv(climb_loop, dz, fv2, z2 - 0.5 * dz) + seen(climb_loop, s - 1, s)
                );
            }
            if j2 + 1 < nl {
                relax!(
                    s + 1,
                    mv(dive_loop, -dz, fv2, z2 + 0.5 * dz) + seen(dive_loop, s + 1, s)
                );
            }
            // Moves from a neighbour block b1 into b2.
            let (c2, r2) = ((b2 % bw) as isize, (b2 / bw) as isize);
            for &(dc, dr, kd) in &EIGHT_MOVES {
                let (c1, r1) = (c2 - dc, r2 - dr);
                if c1 < 0 || r1 < 0 || c1 >= bw as isize || r1 >= bh as isize {
                    continue;
                }
                let b1 = r1 as usize * bw + c1 as usize;
                let f1 = self.floor[b1];
                if f1.is_nan() {
                    continue;
                }
                let ds = kd * l;
                // z1 in [z2 - ds tan γ, z2 + ds tan δ].
                // (Casts instead of `ceil`/`floor`, which are library calls without SSE4.1.)
                let lo = ceil_nonneg((z2 - ds * limits.tan_climb - f1) * inv_dz - 1e-9);
                let hi = (z2 + ds * limits.tan_dive - f1) * inv_dz + 1e-9;
                if hi < 0.0 {
                    continue;
                }
                let hi = (hi as usize).min(nl - 1);
                if lo > hi {
                    continue;
                }
                let fvm = 0.5 * (fv[b1] + fv2);
                let base = b1 * nl;
                for j1 in lo..=hi {
                    let z1 = f1 + j1 as f64 * dz;
                    relax!(
                        base + j1,
                        mv(ds, z2 - z1, fvm, 0.5 * (z1 + z2)) + seen(ds, base + j1, s)
                    );
                }
            }
        }
        Ok(())
    }
}

/// 2D Dijkstra over the blocks (8-connected, cost `ds ×` the mean of the two blocks'
/// per-metre cost) from block `src`; blocks with a NaN floor are impassable.
fn block_dijkstra(floor: &[f64], per_m: &[f64], bw: usize, l: f64, src: usize) -> Vec<f64> {
    let n = floor.len();
    let bh = n / bw;
    let mut dist = vec![f64::INFINITY; n];
    if floor[src].is_nan() {
        return dist;
    }
    // Moves cost between l · min(per_m) and √2 · l · max(per_m).
    let (lo, hi) = per_m
        .iter()
        .zip(floor)
        .filter(|(_, f)| !f.is_nan())
        .fold((f64::INFINITY, 0f64), |(a, b), (&p, _)| {
            (a.min(p), b.max(p))
        });
    let mut queue = AnyQueue::new(l * lo, std::f64::consts::SQRT_2 * l * hi, n);
    dist[src] = 0.0;
    queue.push(0.0, src);
    while let Some(b) = queue.pop(&dist) {
        let d = dist[b];
        let (c, r) = ((b % bw) as isize, (b / bw) as isize);
        for &(dc, dr, k) in &EIGHT_MOVES {
            let (c1, r1) = (c + dc, r + dr);
            if c1 < 0 || r1 < 0 || c1 >= bw as isize || r1 >= bh as isize {
                continue;
            }
            let b1 = r1 as usize * bw + c1 as usize;
            if floor[b1].is_nan() {
                continue;
            }
            let nd = d + k * l * 0.5 * (per_m[b] + per_m[b1]);
            if nd < dist[b1] {
                dist[b1] = nd;
                queue.push(nd, b1);
            }
        }
    }
    dist
}

/// `max(0, ceil(x))` as an index, for finite `x` of moderate size.
#[inline]
fn ceil_nonneg(x: f64) -> usize {
    if x <= 0.0 {
        return 0;
    }
    let t = x as usize;
    if (t as f64) < x { t + 1 } else { t }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use crate::progress::NoProgress;

    fn limits() -> GuideLimits {
        GuideLimits {
            margin_m: 50.0,
            tan_climb: 12f64.to_radians().tan(),
            tan_dive: 15f64.to_radians().tan(),
        }
    }

    fn flat_guide(t: &Terrain, goal: (f64, f64, f64)) -> AltitudeGuide {
        let (w, h) = (t.width(), t.height());
        let vm = ValleyMap::from_mask(t, Grid::new(w, h, false), Grid::new(w, h, 0.0), "none");
        AltitudeGuide::compute(
            t,
            &vm,
            &CostWeights::default(),
            limits(),
            150.0,
            (0.0, 0.0, 150.0),
            goal,
            &GuideParams {
                reach: 1e9,
                ..GuideParams::default()
            },
            None,
            &mut NoProgress,
        )
        .unwrap()
        .unwrap()
    }

    #[test]
    fn on_flat_ground_the_estimate_grows_with_distance_and_height() {
        // Flat at 100 m but for a hill in one corner, so the model has levels up to 800 m.
        let t = Terrain::from_fn(80, 80, 30.0, "flat", |x, y| {
            100.0 + 600.0 * (-((x - 2200.0).powi(2) + (y - 2200.0).powi(2)) / 1e4).exp()
        })
        .unwrap();
        let g = flat_guide(&t, (1200.0, 1200.0, 150.0));
        let near = g.at(1100.0, 1200.0, 150.0).unwrap();
        let far = g.at(200.0, 1200.0, 150.0).unwrap();
        assert!(near < far, "{near} {far}");
        // No valley points: 3 per metre (length + saturated valley term) over 1 km, up to the
        // block quantisation (240 m blocks).
        assert!((3.0 * 750.0..=3.0 * 1250.0).contains(&far), "{far}");
        // Higher up costs more (altitude term and the descent).
        let high = g.at(200.0, 1200.0, 450.0).unwrap();
        assert!(high > far, "{high} {far}");
        assert!(g.at(-10.0, 5.0, 150.0).is_none());
    }

    #[test]
    fn a_wall_steeper_than_the_climb_limit_penalises_low_states_near_it() {
        // The goal sits on a plateau 400 m up, behind a 45-degree wall at x = 1500 m.
        let t = Terrain::from_fn(100, 40, 30.0, "wall", |x, _| {
            100.0 + (x - 1500.0).clamp(0.0, 400.0)
        })
        .unwrap();
        let g = flat_guide(&t, (2700.0, 600.0, 550.0));
        // Right at the foot of the wall, low: must circle up ~400 m first.
        let low = g.at(1450.0, 600.0, 150.0).unwrap();
        let high = g.at(1450.0, 600.0, 550.0).unwrap();
        // The high state saves the climb (400) and the circling, which costs far more than the
        // climb alone.
        assert!(low - high > 2.0 * 400.0, "{low} {high}");
    }

    #[test]
    fn threats_price_the_altitudes_they_see() {
        use crate::visibility::field::{Masking, SweepParams};
        use crate::visibility::threat::Site;
        // Flat ground at 100 m and a ridge 400 m high across the middle (x = 1200 m), a threat
        // on the ground west of it: everything west is seen, the lee east of the ridge is dead
        // ground up to a few hundred metres.
        let t = Terrain::from_fn(100, 40, 30.0, "ridge", |x, _| {
            100.0 + 400.0 * (-((x - 1200.0) / 90.0).powi(2)).exp()
        })
        .unwrap();
        let site = Site::new(&t, "T", 300.0, 600.0, 10.0, 30_000.0, 1.0).unwrap();
        let m = Masking::compute(&t, &[site], &SweepParams::default(), &mut NoProgress).unwrap();
        let (w, h) = (t.width(), t.height());
        let vm = ValleyMap::from_mask(&t, Grid::new(w, h, false), Grid::new(w, h, 0.0), "none");
        let params = GuideParams {
            reach: 1e9,
            ..GuideParams::default()
        };
        let e = ExposureTerm {
            w_exposure: 5.0,
            ..ExposureTerm::new(&m)
        };
        let goal = (2900.0, 600.0, 150.0);
        let build = |ex: Option<&ExposureTerm<'_>>| {
            AltitudeGuide::compute(
                &t,
                &vm,
                &CostWeights::default(),
                limits(),
                150.0,
                (0.0, 600.0, 150.0),
                goal,
                &params,
                ex,
                &mut NoProgress,
            )
            .unwrap()
            .unwrap()
        };
        let (plain, seen) = (build(None), build(Some(&e)));
        // In the lee, low, near the goal: hidden all the way, nearly the same estimate.
        let (a, b) = (
            plain.at(2500.0, 600.0, 150.0).unwrap(),
            seen.at(2500.0, 600.0, 150.0).unwrap(),
        );
        assert!(b - a < 0.2 * a, "lee: {a} -> {b}");
        // West of the ridge, in the threat's view: the estimate grows by about the exposure
        // weight times the seen distance (some 700-1100 m before the lee).
        let (a, b) = (
            plain.at(450.0, 600.0, 150.0).unwrap(),
            seen.at(450.0, 600.0, 150.0).unwrap(),
        );
        assert!(b - a > 5.0 * 500.0, "seen side: {a} -> {b}");
    }
}
