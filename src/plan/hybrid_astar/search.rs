//! The search loop of [`super::HybridAStar`]: open list, closed set, expansion, analytic
//! expansion and route assembly. See the module docs of [`super`] for the method.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};
use std::hash::{BuildHasherDefault, Hasher};
use std::time::Instant;

use super::anytime::Iteration;
use super::dubins::{self, DubinsPath, Pose};
use super::guide::{AltitudeGuide, GuideLimits};
use super::heuristic::CostToGo;
use super::prepared::{CtgKey, GuideKey, HeuristicCache, weight_bits};
use super::primitives::{Primitives, world};
use super::{HybridAStar, PaperWeights};
use crate::plan::collision::{
    CHORD_TOLERANCE_M, ChordBound, Clearance, check_spacing, chord_excess,
};
use crate::plan::{
    CostWeights, PlanError, Problem, Route, RouteSample, SearchStats, resolve_endpoint,
};
use crate::progress::Progress;
use crate::terrain::Terrain;
use crate::valley::ValleyMap;

/// A multiply-rotate hasher for the u64 state keys (the keys are already well mixed integers).
#[derive(Default, Clone, Copy)]
struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }
    fn write_u64(&mut self, k: u64) {
        self.0 = (self.0.rotate_left(5) ^ k).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

type KeyMap<V> = HashMap<u64, V, BuildHasherDefault<KeyHasher>>;

#[derive(Debug, Clone, Copy)]
struct Node {
    x: f64,
    y: f64,
    z: f64,
    psi: f64,
    /// Cost so far (default objective) or 3D length so far (paper G).
    g: f64,
    parent: u32,
    turn: u8,
    pitch: u8,
    /// Paper mode: sums over the route points so far.
    sum_dev: f64,
    sum_alt: f64,
    count: u32,
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    cost: f64,
    node: u32,
    closed: bool,
}

#[derive(Copy, Clone, PartialEq)]
struct Open {
    f: f64,
    h: f64,
    node: u32,
}
impl Eq for Open {}
impl Ord for Open {
    fn cmp(&self, o: &Self) -> Ordering {
        // Min-heap on f, then on h (deeper first), then on insertion order.
        o.f.total_cmp(&self.f)
            .then_with(|| o.h.total_cmp(&self.h))
            .then_with(|| o.node.cmp(&self.node))
    }
}
impl PartialOrd for Open {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// A collision-free connection from a node to the goal.
#[derive(Debug, Clone, Copy)]
struct Analytic {
    path: DubinsPath,
    z0: f64,
    grad: f64,
    cost: f64,
    len3d: f64,
}

const NO_PARENT: u32 = u32::MAX;

/// Everything fixed for one problem: limits, primitives, heuristic.
pub(super) struct Ctx<'a> {
    params: &'a HybridAStar,
    terrain: &'a Terrain,
    valleys: &'a ValleyMap,
    weights: CostWeights,
    paper: PaperWeights,
    clearance: Clearance,
    chord: std::sync::Arc<ChordBound>,
    prims: Primitives,
    ctg: CostToGo,
    /// The cache key of `ctg` when it came from (and goes back to) a [`HeuristicCache`].
    ctg_key: Option<CtgKey>,
    guide: Option<std::sync::Arc<AltitudeGuide>>,
    pub(super) start: (f64, f64, f64),
    start_heading: Option<f64>,
    goal: (f64, f64, f64),
    goal_heading: Option<f64>,
    radius: f64,
    max_climb: f64,
    max_dive: f64,
    h_max: f64,
    z_ref: f64,
    z_lo: f64,
    bands: u64,
    spacing: f64,
    epsilon: f64,
    analytic_range: f64,
    budget: crate::plan::Budget,
    /// Threats (exposure term, `--avoid-detection`), if any.
    exposure: Option<crate::visibility::ExposureTerm<'a>>,
    /// Order the open list by `g` alone (Dijkstra over the same lattice): the brute-force
    /// optimum the tests compare the bounds with.
    zero_priority: bool,
}

impl<'a> Ctx<'a> {
    pub(super) fn new(
        params: &'a HybridAStar,
        problem: &Problem<'a>,
        progress: &mut dyn Progress,
    ) -> Result<Self, PlanError> {
        Self::new_cached(params, problem, progress, None)
    }

    /// [`Ctx::new`], taking the cost-to-go, guide and chord bounds from `cache` when it holds
    /// them for this goal and these parameters (see [`super::prepared`]); give the cost-to-go
    /// back with [`Ctx::release`].
    pub(super) fn new_cached(
        params: &'a HybridAStar,
        problem: &Problem<'a>,
        progress: &mut dyn Progress,
        cache: Option<&HeuristicCache>,
    ) -> Result<Self, PlanError> {
        params.validate()?;
        let a = &problem.aircraft;
        a.validate()
            .map_err(|e| PlanError::InvalidParameter(e.to_string()))?;
        problem
            .weights
            .validate()
            .map_err(PlanError::InvalidParameter)?;
        let b = problem.budget;
        if b.max_time_s.is_nan() || b.max_time_s <= 0.0 || b.max_expansions == 0 {
            return Err(PlanError::InvalidParameter(format!(
                "budget must allow some work: {} expansions, {} s",
                b.max_expansions, b.max_time_s
            )));
        }
        let terrain = problem.terrain;
        let start = resolve_endpoint(terrain, a, &problem.start, "start")
            .map_err(PlanError::InvalidStart)?;
        let goal =
            resolve_endpoint(terrain, a, &problem.goal, "goal").map_err(PlanError::InvalidGoal)?;
        crate::visibility::exposure::check_endpoints(problem, start, goal)?;
        let clearance = Clearance::of(a);
        for (p, what) in [(start, "start"), (goal, "goal")] {
            let g = terrain.elevation_at(p.0, p.1).unwrap_or(f64::NAN);
            if let Some(c) = a.max_agl_m {
                if p.2 > g + c + 1e-6 {
                    let msg = format!(
                        "{what} altitude {:.1} m is above the ceiling of {c:.0} m above terrain {g:.1} m",
                        p.2
                    );
                    return Err(if what == "start" {
                        PlanError::InvalidStart(msg)
                    } else {
                        PlanError::InvalidGoal(msg)
                    });
                }
            }
        }
        for h in [problem.start.heading, problem.goal.heading]
            .into_iter()
            .flatten()
        {
            if !h.is_finite() {
                return Err(PlanError::InvalidParameter(format!(
                    "heading must be finite, got {h}"
                )));
            }
        }
        let cell = terrain.cell_size();
        let prims = Primitives::new(
            cell,
            a,
            params.heading_bins,
            params.max_turn_bins,
            params.pitch_steps,
            params.step_m,
        )?;
        let (lo, hi) = terrain.reference_range();
        let margin = a.safety_margin_m;
        let z_ref = lo + margin;
        // With threats the cost-to-go and the guide also depend on the exposure term: its
        // fingerprint is part of their keys (the chord bound does not depend on it).
        let exposure_key = problem
            .exposure
            .as_ref()
            .map_or_else(Vec::new, |e| e.fingerprint());
        let ctg_key = match (cache, terrain.cell_of(goal.0, goal.1)) {
            (Some(_), Some(goal_cell)) => Some(CtgKey {
                goal_cell,
                weights: weight_bits(&problem.weights),
                margin: margin.to_bits(),
                z_ref: z_ref.to_bits(),
                exposure: exposure_key.clone(),
            }),
            _ => None,
        };
        let cached = match (cache, &ctg_key) {
            (Some(c), Some(k)) => c.take_ctg(k),
            _ => None,
        };
        let limits = GuideLimits {
            margin_m: margin,
            tan_climb: a.max_climb_rad().tan(),
            tan_dive: a.max_dive_rad().tan(),
        };
        let spacing = check_spacing(terrain);
        let valleys = problem.valleys;
        let weights = &problem.weights;
        let exposure = problem.exposure.as_ref();
        // The altitude guide and the chord bounds do not depend on the cost-to-go: they are
        // built on a second thread meanwhile (the same values as built one after the other).
        let side = |progress: &mut dyn Progress| {
            let build_guide = |progress: &mut dyn Progress| {
                AltitudeGuide::compute(
                    terrain,
                    valleys,
                    weights,
                    limits,
                    z_ref,
                    start,
                    goal,
                    &params.guide,
                    exposure,
                    progress,
                )
            };
            let guide = if !params.guide.enabled {
                None
            } else if let Some(c) = cache {
                let g = &params.guide;
                let key = GuideKey {
                    goal: [goal.0.to_bits(), goal.1.to_bits(), goal.2.to_bits()],
                    start_block: AltitudeGuide::block_index(terrain, g, start.0, start.1),
                    weights: weight_bits(weights),
                    limits: [
                        margin.to_bits(),
                        limits.tan_climb.to_bits(),
                        limits.tan_dive.to_bits(),
                        z_ref.to_bits(),
                    ],
                    params: [
                        u64::from(g.enabled),
                        g.block_m.to_bits(),
                        g.agl_span_m.to_bits(),
                        g.reach.to_bits(),
                        g.weight.to_bits(),
                        g.cap.to_bits(),
                    ],
                    exposure: exposure_key,
                };
                c.guide(key, || build_guide(progress))?
            } else {
                build_guide(progress)?.map(std::sync::Arc::new)
            };
            if progress.is_cancelled() {
                return Err(PlanError::Cancelled);
            }
            let chord = match cache {
                Some(c) => c.chord(spacing, || ChordBound::new(terrain, spacing)),
                None => std::sync::Arc::new(ChordBound::new(terrain, spacing)),
            };
            Ok((guide, chord))
        };
        let (ctg, side) = crate::progress::beside(
            progress,
            "altitude guide and chord bounds",
            side,
            |progress| match cached {
                Some(c) => Ok(c),
                None => CostToGo::compute_with_threats(
                    terrain,
                    valleys,
                    weights,
                    margin,
                    z_ref,
                    (goal.0, goal.1),
                    Some((start.0, start.1)),
                    exposure,
                    progress,
                ),
            },
        );
        let ctg = ctg?;
        let (guide, chord) = side?;
        if !ctg.reachable(start.0, start.1) {
            return Err(PlanError::NoRoute(
                if problem.exposure.is_some_and(|e| e.avoid) {
                    "detection cannot be avoided: every way from the start to the goal crosses cells a threat sees at every flyable altitude"
                } else {
                    "the goal is not connected to the start through flyable cells (2D cost-to-go is infinite)"
                }
                .into(),
            ));
        }
        let radius = a.turn_radius_m();
        // Chord angles of sampled arcs exceed the arc's flight-path angle by the factor
        // 1/sinc(δ/2); shrink the analytic climb limits so the checker's chord angles hold.
        let delta = spacing / radius;
        let sinc = (delta / 2.0).sin() / (delta / 2.0);
        let z_top = hi.max(start.2).max(goal.2) + margin;
        Ok(Self {
            params,
            terrain,
            valleys: problem.valleys,
            weights: problem.weights,
            paper: params.paper,
            clearance,
            chord,
            analytic_range: params
                .analytic_range_m
                .unwrap_or((8.0 * radius).max(8.0 * prims.step_m)),
            prims,
            ctg,
            ctg_key,
            guide,
            start,
            start_heading: problem.start.heading,
            goal,
            goal_heading: problem.goal.heading,
            radius,
            max_climb: (a.max_climb_rad().tan() * sinc).atan(),
            max_dive: (a.max_dive_rad().tan() * sinc).atan(),
            h_max: a.max_altitude_step_m,
            z_ref,
            z_lo: lo,
            bands: ((z_top - lo) / params.altitude_band_m).ceil() as u64 + 1,
            spacing,
            epsilon: params.epsilon,
            budget: problem.budget,
            exposure: problem.exposure,
            zero_priority: false,
        })
    }

    /// Gives the cost-to-go back to the cache it came from (or that it is keyed for), with
    /// every cell this plan settled.
    pub(super) fn release(self, cache: Option<&HeuristicCache>) {
        if let (Some(c), Some(k)) = (cache, self.ctg_key) {
            c.put_ctg(k, self.ctg);
        }
    }

    /// Admissible heuristic of the default objective at a point: [`Self::heuristic_parts`]
    /// summed.
    #[inline]
    pub(super) fn heuristic(&self, x: f64, y: f64, z: f64) -> f64 {
        let (h2, hc) = self.heuristic_parts(x, y, z);
        h2 + hc
    }

    /// The two additive parts of the heuristic `(h_2d, h_climb)`.
    ///
    /// Every flight element costs at least `cost_2d · ds + w_climb · max(dz, 0)` (see
    /// [`CostWeights::cost_2d`]) and at least `w_length · dl + w_climb · max(dz, 0)`, so a route
    /// costs at least `max(cost-to-go, w_length · 3D distance) + w_climb · ascent`. The ascent
    /// is at least `max(pass, z_goal) - z`, with `pass` the lowest peak altitude any flight to
    /// the goal must reach ([`CostToGo::pass_at`]). Without that climb term the search has no
    /// idea of the climb still ahead and floods every altitude band when the goal or the divide
    /// before it is high above the node.
    #[inline]
    fn heuristic_parts(&self, x: f64, y: f64, z: f64) -> (f64, f64) {
        let (gx, gy, gz) = self.goal;
        let d3 = ((gx - x).powi(2) + (gy - y).powi(2) + (gz - z).powi(2)).sqrt();
        let h2 = self.ctg.at(x, y).max(self.weights.w_length * d3);
        let peak = self.ctg.pass_at(x, y).max(gz);
        (h2, self.weights.w_climb * (peak - z).max(0.0))
    }

    /// Inflated priority term `ε · h_2d + h_climb`, between `h` and `ε · h`, so the weighted-A*
    /// bound holds. The climb part is not inflated: inflating it rewards every metre climbed
    /// by `(ε - 1) · w_climb`, and the search then climbs early and flies far above the valley
    /// floors (measured on the Karakoram pairs: ~600 m higher on average, 2–4× fewer
    /// expansions), against the purpose of the objective.
    ///
    /// With the altitude guide ([`super::guide`]) the term is `min(max(ε₂ · h_2d + h_climb,
    /// w · G), cap · h)`: states too low for the terrain ahead move back in the queue. Here
    /// `ε₂ = min(inflation_2d, eps)` and `cap = min(guide.cap, eps)`, so every term lies in
    /// `[h, eps · h]` and `eps` is the weighted-A* bound of the search.
    #[inline]
    fn inflated(&self, x: f64, y: f64, z: f64, eps: f64) -> (f64, f64) {
        let (h2, hc) = self.heuristic_parts(x, y, z);
        let h = h2 + hc;
        if self.zero_priority {
            return (h, if h.is_finite() { 0.0 } else { h });
        }
        let top = self.params.inflation_2d.min(eps) * h2 + hc;
        if !top.is_finite() {
            return (h, top);
        }
        let cap = self.params.guide.cap.min(eps) * h;
        let p = match self.guide.as_ref().and_then(|g| g.at(x, y, z)) {
            Some(e) if e.is_finite() => (self.params.guide.weight * e).max(top).min(cap.max(top)),
            _ => top,
        };
        (h, p)
    }

    #[inline]
    fn key(&self, x: f64, y: f64, z: f64, psi: f64) -> u64 {
        let w = self.terrain.width() as u64;
        let (c, r) = self.terrain.cell_of(x, y).unwrap_or((0, 0));
        let n = self.prims.heading_bins as u64;
        let hb = ((dubins::wrap_tau(psi) / self.prims.bin_rad).round() as u64) % n;
        let band = (((z - self.z_lo) / self.params.altitude_band_m)
            .floor()
            .max(0.0) as u64)
            .min(self.bands - 1);
        ((r as u64 * w + c as u64) * n + hb) * self.bands + band
    }

    fn paper_h(&self, x: f64, y: f64, z: f64, psi: f64, dz: f64, node: &Node) -> f64 {
        let (gx, gy, gz) = self.goal;
        let remaining = ((gx - x).powi(2) + (gy - y).powi(2) + (gz - z).powi(2)).sqrt();
        let valley = self
            .paper
            .is_valley_point(self.terrain, self.valleys, x, y, z, psi);
        let n = f64::from(node.count);
        self.paper
            .h(node.sum_dev / n, node.sum_alt / n, remaining, dz, valley)
    }

    /// True when the straight chord from `(x0, y0)` to `(x1, y1)`, whose ends are `c0` and `c1`
    /// above the terrain (both already ≥ the margin), keeps the margin all along, up to
    /// [`CHORD_TOLERANCE_M`]: the terrain
    /// rises above the line joining its end values by at most [`chord_excess`], so the clearance
    /// along the chord is at least `min(c0, c1) − excess`. The cheap `bound` (the
    /// [`ChordBound`] at `(x1, y1)`) is tried first; `cache` holds the exact excess of this
    /// chord once computed (NaN = not yet).
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn chord_clear(
        &self,
        x0: f64,
        y0: f64,
        c0: f64,
        x1: f64,
        y1: f64,
        c1: f64,
        bound: f64,
        cache: Option<&mut f64>,
    ) -> bool {
        let slack = c0.min(c1) - self.clearance.margin_m + CHORD_TOLERANCE_M;
        if slack >= bound {
            return true;
        }
        let e = match cache {
            Some(c) => {
                if c.is_nan() {
                    *c = chord_excess(self.terrain, (x0, y0), (x1, y1)).unwrap_or(f64::INFINITY);
                }
                *c
            }
            None => chord_excess(self.terrain, (x0, y0), (x1, y1)).unwrap_or(f64::INFINITY),
        };
        slack >= e
    }

    /// Tries to connect `n` to the goal; `None` when every candidate collides or is too steep.
    fn analytic(&self, n: &Node) -> Option<Analytic> {
        let start = Pose {
            x: n.x,
            y: n.y,
            heading: n.psi,
        };
        let (gx, gy, gz) = self.goal;
        let cands = match self.goal_heading {
            Some(h) => dubins::words(
                start,
                Pose {
                    x: gx,
                    y: gy,
                    heading: h,
                },
                self.radius,
            ),
            None => dubins::to_point(start, gx, gy, self.radius),
        };
        'cand: for path in cands {
            let len = path.length();
            let Some(grad) = dubins::climb_gradient(len, gz - n.z, self.max_climb, self.max_dive)
            else {
                continue;
            };
            let k = ((len / self.spacing).ceil() as usize).max(1);
            let ds = len / k as f64;
            let dz = ds * grad;
            let mut cost = 0.0;
            // End first (cheapest rejection), then the rest in order.
            if self
                .clearance
                .check_point(self.terrain, gx, gy, gz)
                .is_err()
            {
                return None;
            }
            let mut prev = (n.x, n.y, n.z - self.terrain.elevation_at(n.x, n.y)?);
            for i in 1..=k {
                let p = path.sample(ds * i as f64);
                let z = n.z + grad * ds * i as f64;
                let Ok(g) = self.clearance.check_point(self.terrain, p.x, p.y, z) else {
                    continue 'cand;
                };
                if self
                    .clearance
                    .check_band(self.terrain, p.x, p.y, z - grad * ds, z)
                    .is_err()
                {
                    continue 'cand;
                }
                let bound = self.chord.at(p.x, p.y);
                if !self.chord_clear(prev.0, prev.1, prev.2, p.x, p.y, z - g, bound, None) {
                    continue 'cand;
                }
                prev = (p.x, p.y, z - g);
                let Some(e) = self.exposure_cost(p.x, p.y, z, ds) else {
                    continue 'cand;
                };
                let dv = self.valleys.distance_at(p.x, p.y);
                cost += self.weights.element(ds, dz, dv, z, self.z_ref) + e;
            }
            return Some(Analytic {
                path,
                z0: n.z,
                grad,
                cost,
                len3d: len * (1.0 + grad * grad).sqrt(),
            });
        }
        None
    }

    /// Runs the search (anytime when [`super::AnytimeParams::enabled`], default objective):
    /// the best route found, with its proven bound in the stats, and the iterations. `t_call`
    /// is the start of the whole planner call, against which the time budget is counted.
    /// Exposure cost of `ds` metres at `(x, y, z)` (0 without threats); `None` when the point
    /// is seen and detection must be avoided.
    #[inline]
    fn exposure_cost(&self, x: f64, y: f64, z: f64, ds: f64) -> Option<f64> {
        match &self.exposure {
            None => Some(0.0),
            Some(e) => e.element(x, y, z, ds),
        }
    }

    pub(super) fn search(
        &self,
        progress: &mut dyn Progress,
        paper_mode: bool,
        t_call: Instant,
    ) -> Result<(Route, Vec<Iteration>), PlanError> {
        let t0 = Instant::now();
        let anytime = self.params.anytime;
        let mut eps = self.epsilon;
        let h_start = if paper_mode {
            0.0
        } else {
            self.heuristic(self.start.0, self.start.1, self.start.2)
        };
        // Lower bound on the optimum of the explored lattice (see `super::anytime`).
        let mut bound = h_start;
        let mut iterations: Vec<Iteration> = Vec::new();
        // Keys closed in this iteration but reached more cheaply since (ARA*'s INCONS).
        let mut incons: Vec<u32> = Vec::new();
        let mut improve_limit = usize::MAX;
        let mut nodes: Vec<Node> = Vec::with_capacity(1 << 14);
        let mut map: KeyMap<Slot> = KeyMap::default();
        let mut open: BinaryHeap<Open> = BinaryHeap::with_capacity(1 << 14);
        let (sx, sy, sz) = self.start;
        let headings: Vec<f64> = match self.start_heading {
            Some(h) => vec![dubins::wrap_tau(h)],
            None => (0..self.prims.heading_bins)
                .map(|k| k as f64 * self.prims.bin_rad)
                .collect(),
        };
        let dev0 = self.valleys.distance_at(sx, sy);
        for psi in headings {
            let node = Node {
                x: sx,
                y: sy,
                z: sz,
                psi,
                g: 0.0,
                parent: NO_PARENT,
                turn: 0,
                pitch: 0,
                sum_dev: dev0,
                sum_alt: sz,
                count: 1,
            };
            let h = if paper_mode {
                self.paper_h(sx, sy, sz, psi, 0.0, &node)
            } else {
                self.heuristic(sx, sy, sz)
            };
            let f = if paper_mode {
                h
            } else {
                self.inflated(sx, sy, sz, eps).1
            };
            let idx = nodes.len() as u32;
            nodes.push(node);
            map.insert(
                self.key(sx, sy, sz, psi),
                Slot {
                    cost: if paper_mode { f } else { 0.0 },
                    node: idx,
                    closed: false,
                },
            );
            open.push(Open { f, h, node: idx });
        }
        progress.start("hybrid A* search", 0);
        let mut expanded = 0usize;
        let mut generated = 0usize;
        let mut best: Option<(f64, u32, Analytic)> = None;
        let mut since_try = self.params.analytic_interval;
        let n_s = self.prims.turns[0].samples.len();
        let mut xs = vec![0.0; n_s];
        let mut ys = vec![0.0; n_s];
        let mut gs = vec![0.0; n_s];
        let mut dv = vec![0.0; n_s];
        let mut ex = vec![f64::NAN; n_s];
        let mut bs = vec![0.0; n_s];
        // Forbidden altitude bands of zones with a floor or a ceiling at the samples (only
        // read when the workspace has some).
        let has_bands = self.terrain.bands().is_some();
        let band_margin = self.clearance.band_margin();
        let mut zb: Vec<Option<(f64, f64)>> = vec![None; n_s];
        // Per check sample of the current turn, each threat's seen-from altitude (looked up
        // once per turn, not once per pitch).
        let n_threats = self.exposure.as_ref().map_or(0, |e| e.masking.len());
        let mut sf = vec![0.0; n_s * n_threats];
        let mut sf_one = Vec::with_capacity(n_threats);
        let margin = self.clearance.margin_m;
        let ceiling = self.clearance.ceiling_agl_m.unwrap_or(f64::INFINITY);
        let ceiling_msl = self.clearance.ceiling_msl_m.unwrap_or(f64::INFINITY);
        let step = self.prims.step_m;
        let ds = step / n_s as f64;
        let exhausted = |expanded: usize, detail: String| PlanError::BudgetExhausted {
            expanded,
            elapsed_s: t_call.elapsed().as_secs_f64(),
            detail,
        };
        // An improving iteration stopped by a budget ends the search with the incumbent.
        let mut interrupted = false;
        'iterations: loop {
            while let Some(top) = open.pop() {
                if let Some((c, _, _)) = &best {
                    if !paper_mode && *c <= top.f {
                        open.push(top);
                        break;
                    }
                }
                let node = nodes[top.node as usize];
                let key = self.key(node.x, node.y, node.z, node.psi);
                match map.get_mut(&key) {
                    Some(s) if s.node == top.node && !s.closed => s.closed = true,
                    _ => continue,
                }
                expanded += 1;
                if !iterations.is_empty()
                    && (expanded > improve_limit
                        || expanded > self.budget.max_expansions
                        || (expanded % 256 == 0
                            && t_call.elapsed().as_secs_f64() > self.budget.max_time_s))
                {
                    interrupted = true;
                    break 'iterations;
                }
                if expanded % 256 == 0 {
                    progress.advance(256);
                    if progress.is_cancelled() {
                        progress.finish();
                        return Err(PlanError::Cancelled);
                    }
                    if t_call.elapsed().as_secs_f64() > self.budget.max_time_s {
                        progress.finish();
                        return Err(exhausted(
                            expanded,
                            format!(
                                "time budget of {} s (raise it, or use epsilon > 1)",
                                self.budget.max_time_s
                            ),
                        ));
                    }
                }
                if expanded > self.budget.max_expansions {
                    progress.finish();
                    return Err(exhausted(
                        expanded - 1,
                        format!("expansion budget of {}", self.budget.max_expansions),
                    ));
                }
                // Analytic expansion toward the goal.
                let d2 = (self.goal.0 - node.x).hypot(self.goal.1 - node.y);
                if d2 <= self.analytic_range {
                    since_try += 1;
                    let promising = !paper_mode
                        && best
                            .as_ref()
                            .is_none_or(|(c, _, _)| node.g + self.weights.w_length * d2 < *c);
                    if (since_try >= self.params.analytic_interval || d2 <= 3.0 * step)
                        && (paper_mode || promising)
                    {
                        since_try = 0;
                        if let Some(a) = self.analytic(&node) {
                            let total = node.g + if paper_mode { a.len3d } else { a.cost };
                            if best.as_ref().is_none_or(|(c, _, _)| total < *c) {
                                best = Some((total, top.node, a));
                            }
                            if paper_mode {
                                break;
                            }
                        }
                    }
                }
                // Successors.
                let (sp, cp) = node.psi.sin_cos();
                // (Nodes are always over valid terrain; were one not, its chords would all fail.)
                let node_clear = node.z
                    - self
                        .terrain
                        .elevation_at(node.x, node.y)
                        .unwrap_or(f64::INFINITY);
                'turn: for (ti, turn) in self.prims.turns.iter().enumerate() {
                    for (k, l) in turn.samples.iter().enumerate() {
                        let (x, y) = world(node.x, node.y, sp, cp, l);
                        if !self.terrain.contains(x, y) {
                            continue 'turn;
                        }
                        xs[k] = x;
                        ys[k] = y;
                    }
                    // End point first: most rejections happen there.
                    let last = n_s - 1;
                    let top_z = node.z
                        + step * self.prims.pitches.iter().map(|p| p.tan).fold(0.0, f64::max);
                    match self.terrain.elevation_at(xs[last], ys[last]) {
                        Some(g) if top_z + 1e-6 >= g + margin => gs[last] = g,
                        _ => continue 'turn,
                    }
                    for k in 0..last {
                        match self.terrain.elevation_at(xs[k], ys[k]) {
                            Some(g) => gs[k] = g,
                            None => continue 'turn,
                        }
                    }
                    // Chord bounds depend on the turn only, not on the pitch.
                    for ((b, &x), &y) in bs.iter_mut().zip(&xs).zip(&ys) {
                        *b = self.chord.at(x, y);
                    }
                    if has_bands {
                        for ((b, &x), &y) in zb.iter_mut().zip(&xs).zip(&ys) {
                            *b = self.terrain.band_at(x, y);
                        }
                    }
                    let mut have_dv = false;
                    let mut have_sf = false;
                    ex.fill(f64::NAN);
                    let psi_end = node.psi + turn.dpsi;
                    'pitch: for (pi, p) in self.prims.pitches.iter().enumerate() {
                        let z_end = node.z + step * p.tan;
                        if z_end + 1e-6 < gs[last] + margin
                            || z_end - 1e-6 > gs[last] + ceiling
                            || z_end - 1e-6 > ceiling_msl
                        {
                            continue;
                        }
                        for (l, &g) in turn.samples[..last].iter().zip(&gs[..last]) {
                            let z = node.z + l.u * p.tan;
                            if z + 1e-6 < g + margin
                                || z - 1e-6 > g + ceiling
                                || z - 1e-6 > ceiling_msl
                            {
                                continue 'pitch;
                            }
                        }
                        // Zones with a floor or a ceiling: every chord between check points
                        // (at most a quarter cell) misses the band widened by the margin,
                        // tested at its far end (`Clearance::check_band`).
                        if has_bands {
                            let mut z_prev = node.z;
                            for (l, b) in turn.samples.iter().zip(&zb) {
                                let z = node.z + l.u * p.tan;
                                if let Some((lo, hi)) = *b {
                                    let (za, zc) = (z_prev.min(z), z_prev.max(z));
                                    let m = band_margin;
                                    if zc - 1e-6 > lo - m && za + 1e-6 < hi + m {
                                        continue 'pitch;
                                    }
                                }
                                z_prev = z;
                            }
                        }
                        // The chords between check points keep the margin too.
                        let (mut px, mut py, mut pc) = (node.x, node.y, node_clear);
                        for (k, l) in turn.samples.iter().enumerate() {
                            let c = node.z + l.u * p.tan - gs[k];
                            let (b, e) = (bs[k], Some(&mut ex[k]));
                            if !self.chord_clear(px, py, pc, xs[k], ys[k], c, b, e) {
                                continue 'pitch;
                            }
                            (px, py, pc) = (xs[k], ys[k], c);
                        }
                        let mut exposure = 0.0;
                        if let Some(e) = self.exposure.as_ref().filter(|_| n_threats > 0) {
                            if !have_sf {
                                for (k, chunk) in sf.chunks_exact_mut(n_threats).enumerate() {
                                    e.seen_from(xs[k], ys[k], &mut sf_one);
                                    chunk.copy_from_slice(&sf_one);
                                }
                                have_sf = true;
                            }
                            for (l, seen_from) in
                                turn.samples.iter().zip(sf.chunks_exact(n_threats))
                            {
                                match e.element_from(seen_from, node.z + l.u * p.tan, ds) {
                                    Some(c) => exposure += c,
                                    None => continue 'pitch,
                                }
                            }
                        }
                        generated += 1;
                        if !have_dv {
                            for ((d, &x), &y) in dv.iter_mut().zip(&xs).zip(&ys) {
                                *d = self.valleys.distance_at(x, y);
                            }
                            have_dv = true;
                        }
                        let (x, y) = (xs[last], ys[last]);
                        let dz = ds * p.tan;
                        let (g_new, f_new, h_new, child);
                        if paper_mode {
                            let c = Node {
                                x,
                                y,
                                z: z_end,
                                psi: dubins::wrap_tau(psi_end),
                                g: node.g + step * (1.0 + p.tan * p.tan).sqrt(),
                                parent: top.node,
                                turn: ti as u8,
                                pitch: pi as u8,
                                sum_dev: node.sum_dev + dv[last],
                                sum_alt: node.sum_alt + z_end,
                                count: node.count + 1,
                            };
                            let h = self.paper_h(x, y, z_end, c.psi, step * p.tan, &c);
                            g_new = c.g + h;
                            f_new = g_new;
                            h_new = h;
                            child = c;
                        } else {
                            let mut cost = exposure;
                            for (l, &d) in turn.samples.iter().zip(&dv) {
                                let z = node.z + l.u * p.tan;
                                cost += self.weights.element(ds, dz, d, z, self.z_ref);
                            }
                            let (h, h_inf) = self.inflated(x, y, z_end, eps);
                            if !h.is_finite() {
                                continue;
                            }
                            g_new = node.g + cost;
                            f_new = g_new + h_inf;
                            h_new = h;
                            child = Node {
                                x,
                                y,
                                z: z_end,
                                psi: dubins::wrap_tau(psi_end),
                                g: g_new,
                                parent: top.node,
                                turn: ti as u8,
                                pitch: pi as u8,
                                sum_dev: 0.0,
                                sum_alt: 0.0,
                                count: 0,
                            };
                        }
                        let key = self.key(x, y, z_end, child.psi);
                        let idx = nodes.len() as u32;
                        let mut set_aside = false;
                        match map.get_mut(&key) {
                            Some(s) if s.cost <= g_new || (s.closed && paper_mode) => continue,
                            Some(s) => {
                                s.cost = g_new;
                                s.node = idx;
                                set_aside = s.closed;
                            }
                            None => {
                                map.insert(
                                    key,
                                    Slot {
                                        cost: g_new,
                                        node: idx,
                                        closed: false,
                                    },
                                );
                            }
                        }
                        nodes.push(child);
                        if set_aside {
                            incons.push(idx);
                        } else {
                            open.push(Open {
                                f: f_new,
                                h: h_new,
                                node: idx,
                            });
                        }
                    }
                }
            }
            // The iteration is complete: the open list is empty or its smallest priority has
            // reached the incumbent.
            let Some((c, _, _)) = &best else { break };
            if paper_mode {
                break;
            }
            let c = *c;
            let live = |i: u32| {
                let n = &nodes[i as usize];
                map.get(&self.key(n.x, n.y, n.z, n.psi))
                    .is_some_and(|s| s.node == i)
            };
            let lb = open
                .iter()
                .map(|o| o.node)
                .chain(incons.iter().copied())
                .filter(|&i| live(i))
                .map(|i| {
                    let n = &nodes[i as usize];
                    n.g + self.heuristic(n.x, n.y, n.z)
                })
                .fold(f64::INFINITY, f64::min);
            bound = bound.max((c / eps).max(lb).min(c));
            iterations.push(Iteration {
                epsilon: eps,
                cost: c,
                bound,
                expanded,
                elapsed_s: t0.elapsed().as_secs_f64(),
                complete: true,
            });
            if !anytime.enabled || eps <= anytime.final_epsilon || bound >= c {
                break;
            }
            if iterations.len() == 1 {
                let cells = self.terrain.width() * self.terrain.height();
                improve_limit = anytime.improve_limit(expanded, cells);
            }
            eps = anytime.next_epsilon(eps);
            // Next iteration: clear the closed set, reopen the set-aside states, and order the
            // open list by the new inflation.
            let mut reopen: Vec<u32> = open
                .drain()
                .map(|o| o.node)
                .chain(incons.drain(..))
                .filter(|&i| live(i))
                .collect();
            reopen.sort_unstable();
            reopen.dedup();
            for slot in map.values_mut() {
                slot.closed = false;
            }
            for i in reopen {
                let n = &nodes[i as usize];
                let (h, p) = self.inflated(n.x, n.y, n.z, eps);
                open.push(Open {
                    f: n.g + p,
                    h,
                    node: i,
                });
            }
            since_try = self.params.analytic_interval;
        }
        progress.finish();
        if interrupted {
            if let Some((c, _, _)) = &best {
                iterations.push(Iteration {
                    epsilon: eps,
                    cost: *c,
                    bound,
                    expanded,
                    elapsed_s: t0.elapsed().as_secs_f64(),
                    complete: false,
                });
            }
        }
        let Some((cost, last, analytic)) = best else {
            return Err(PlanError::NoRoute(format!(
                "search space exhausted after {expanded} expansions without a flyable connection to the goal"
            )));
        };
        let mut route = self.assemble(&nodes, last, &analytic);
        route.stats = SearchStats {
            expanded,
            generated,
            plan_time_s: t0.elapsed().as_secs_f64(),
            preprocess_time_s: 0.0,
            cost,
            bound: h_start.min(cost),
            lattice_bound: if paper_mode { 0.0 } else { bound.min(cost) },
            iterations: iterations.len(),
        };
        Ok((route, iterations))
    }

    fn sample(&self, x: f64, y: f64, z: f64, heading: f64, pitch: f64, s: f64) -> RouteSample {
        let terrain = self.terrain.elevation_at(x, y).unwrap_or(f64::NAN);
        RouteSample {
            x,
            y,
            z,
            heading: dubins::wrap_tau(heading),
            pitch,
            terrain,
            agl: z - terrain,
            s,
        }
    }

    fn assemble(&self, nodes: &[Node], last: u32, a: &Analytic) -> Route {
        let mut chain = Vec::new();
        let mut i = last;
        while i != NO_PARENT {
            chain.push(i);
            i = nodes[i as usize].parent;
        }
        chain.reverse();
        let first = nodes[chain[0] as usize];
        let mut samples = vec![self.sample(first.x, first.y, first.z, first.psi, 0.0, 0.0)];
        let mut waypoints = vec![[first.x, first.y, first.z]];
        let mut s_acc = 0.0;
        for w in chain.windows(2) {
            let p = nodes[w[0] as usize];
            let c = nodes[w[1] as usize];
            let turn = &self.prims.turns[c.turn as usize];
            let pitch = self.prims.pitches[c.pitch as usize];
            let (sp, cp) = p.psi.sin_cos();
            for l in &turn.samples {
                let (x, y) = world(p.x, p.y, sp, cp, l);
                samples.push(self.sample(
                    x,
                    y,
                    p.z + l.u * pitch.tan,
                    p.psi + l.dpsi,
                    pitch.theta,
                    s_acc + l.u,
                ));
            }
            // The last sample is the node itself (exactly, up to rounding).
            if let Some(last) = samples.last_mut() {
                last.x = c.x;
                last.y = c.y;
                last.z = c.z;
            }
            s_acc += self.prims.step_m;
            waypoints.push([c.x, c.y, c.z]);
        }
        // Analytic connection: samples at the check spacing, waypoints so that each altitude
        // step is at most h_max and no leg is longer than a primitive.
        let len = a.path.length();
        let k = ((len / self.spacing).ceil() as usize).max(1);
        let ds = len / k as f64;
        let pitch = a.grad.atan();
        let wp_every = if a.grad.abs() > 1e-12 {
            self.prims.step_m.min(self.h_max / a.grad.abs())
        } else {
            self.prims.step_m
        };
        let mut last_wp = 0.0;
        for i in 1..=k {
            let u = ds * i as f64;
            let p = a.path.sample(u);
            let z = a.z0 + a.grad * u;
            samples.push(self.sample(p.x, p.y, z, p.heading, pitch, s_acc + u));
            // A waypoint on this sample when the next one would be too far from the last.
            if i < k && u + ds - last_wp > wp_every + 1e-9 {
                waypoints.push([p.x, p.y, z]);
                last_wp = u;
            }
        }
        let (gx, gy, gz) = self.goal;
        if let Some(l) = samples.last_mut() {
            l.x = gx;
            l.y = gy;
            l.z = gz;
        }
        if len > 1e-9 {
            waypoints.push([gx, gy, gz]);
        }
        Route {
            planner: "hybrid-astar".into(),
            samples,
            waypoints,
            stats: SearchStats::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use crate::progress::NoProgress;

    /// A small valley with a knoll: 36 x 28 cells of 30 m.
    fn small() -> (Terrain, ValleyMap) {
        let (w, h) = (36, 28);
        let floor = |x: f64| 420.0 + 120.0 * (x / 260.0).sin();
        let t = Terrain::from_fn(w, h, 30.0, "small", |x, y| {
            let d = (y - floor(x)).abs();
            let knoll = 60.0 * (-((x - 540.0).powi(2) + (y - 420.0).powi(2)) / 9000.0).exp();
            100.0 + 0.03 * x + 0.35 * d.min(500.0) + knoll
        })
        .unwrap();
        let mask = Grid::from_fn(w, h, |c, r| {
            let (x, y) = t.cell_center(c, r);
            (y - floor(x)).abs() <= 15.0
        });
        let vm = ValleyMap::from_mask(&t, mask, Grid::new(w, h, 0.0), "line");
        (t, vm)
    }

    fn brute_force(params: &HybridAStar, problem: &Problem<'_>) -> f64 {
        let mut ctx = Ctx::new(params, problem, &mut NoProgress).unwrap();
        ctx.zero_priority = true;
        let (route, _) = ctx.search(&mut NoProgress, false, Instant::now()).unwrap();
        route.stats.cost
    }

    /// With threats, the exposure floor in the cost-to-go raises the start heuristic, which
    /// stays below the brute-force optimum of the lattice (exposure included), and the
    /// proven bound of every ε stays below it too.
    #[test]
    fn exposure_aware_heuristic_stays_below_the_brute_force_optimum() {
        use crate::visibility::{ExposureTerm, Masking, Site, SweepParams};
        let (t, vm) = small();
        let sites = [
            Site::new(&t, "N", 540.0, 820.0, 10.0, 5000.0, 1.0).unwrap(),
            Site::new(&t, "S", 300.0, 20.0, 10.0, 5000.0, 0.5).unwrap(),
        ];
        let m = Masking::compute(&t, &sites, &SweepParams::default(), &mut NoProgress).unwrap();
        for (s, g) in [
            ((60.0, 420.0), (1010.0, 500.0)),
            ((90.0, 300.0), (980.0, 640.0)),
        ] {
            let mut problem = Problem::new(&t, &vm, s, g);
            problem.budget.max_expansions = 2_000_000;
            let base = HybridAStar {
                analytic_interval: 1,
                ..HybridAStar::default()
            };
            let blind_h = base.start_heuristic(&problem).unwrap();
            problem.exposure = Some(ExposureTerm::new(&m));
            let h = base.start_heuristic(&problem).unwrap();
            let opt = brute_force(&base, &problem);
            eprintln!("h blind {blind_h:.1}, h with threats {h:.1}, optimum {opt:.1}");
            assert!(h > blind_h * 1.05, "the floor raises h: {h} vs {blind_h}");
            assert!(h <= opt * (1.0 + 1e-9), "h {h} > optimum {opt}");
            for eps in [1.0, 1.5, 3.0] {
                let p = HybridAStar {
                    epsilon: eps,
                    ..base
                };
                let ctx = Ctx::new(&p, &problem, &mut NoProgress).unwrap();
                let (r, _) = ctx.search(&mut NoProgress, false, Instant::now()).unwrap();
                let (c, b) = (r.stats.cost, r.stats.bound);
                assert!(
                    b <= opt * (1.0 + 1e-9),
                    "eps {eps}: bound {b} > optimum {opt}"
                );
                assert!(c <= eps * opt * 1.01, "eps {eps}: {c} > eps x {opt}");
            }
        }
    }

    /// The proven bound never exceeds the brute-force optimum of the lattice (Dijkstra over
    /// the same states, every in-range node tried for a goal connection); the lattice bound
    /// exceeds it by at most 1 % (cell pruning makes the lattice depend on the expansion order,
    /// see `super::anytime`), and the route never costs less than either, for every ε and with
    /// or without the anytime schedule.
    #[test]
    fn bound_is_respected_against_the_brute_force_optimum() {
        let (t, vm) = small();
        for (s, g) in [
            ((60.0, 420.0), (1010.0, 500.0)),
            ((90.0, 300.0), (980.0, 640.0)),
        ] {
            let mut problem = Problem::new(&t, &vm, s, g);
            problem.budget.max_expansions = 2_000_000;
            let base = HybridAStar {
                analytic_interval: 1,
                ..HybridAStar::default()
            };
            let opt = brute_force(&base, &problem);
            for eps in [1.0, 1.3, 1.8, 2.5, 4.0] {
                for any in [false, true] {
                    let mut p = HybridAStar {
                        epsilon: eps,
                        ..base
                    };
                    p.anytime.enabled = any;
                    let ctx = Ctx::new(&p, &problem, &mut NoProgress).unwrap();
                    let (r, its) = ctx.search(&mut NoProgress, false, Instant::now()).unwrap();
                    let (c, b, lb) = (r.stats.cost, r.stats.bound, r.stats.lattice_bound);
                    assert!(
                        b <= opt * (1.0 + 1e-9),
                        "eps {eps}: bound {b} > optimum {opt}"
                    );
                    assert!(lb <= opt * 1.01, "eps {eps}: lattice bound {lb} vs {opt}");
                    assert!(c >= lb && lb >= b && b > 0.0, "eps {eps}: {c} {lb} {b}");
                    assert!(c <= eps * opt * 1.01, "eps {eps}: {c} > eps x {opt}");
                    eprintln!(
                        "eps {eps} anytime {any}: cost {c:.1} lattice bound {lb:.1} bound {b:.1} brute force {opt:.1}"
                    );
                    for w in its.windows(2) {
                        assert!(w[1].cost <= w[0].cost && w[1].bound >= w[0].bound);
                    }
                    if eps == 1.0 {
                        // Cell pruning makes the lattice depend on the expansion order: exact
                        // A* and Dijkstra keep different representatives of a few keys.
                        assert!((c - opt).abs() <= 0.01 * opt, "exact search {c} vs {opt}");
                    }
                }
            }
        }
    }
}
