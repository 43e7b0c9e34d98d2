//! Per-goal preprocessing kept between plans on one workspace: the 2D cost-to-go
//! ([`CostToGo`]), the altitude guide ([`AltitudeGuide`]) and the chord bounds
//! ([`ChordBound`]), so that a re-plan with a moved start (the server's dragged marker) is a
//! search, not a rebuild.
//!
//! # Same routes as without the cache
//! A cache belongs to one workspace (terrain and valley map); the caller must not use it with
//! another (the server keeps one per loaded workspace and plans without it on a modified
//! terrain, e.g. with no-fly polygons). Within that workspace every entry is keyed by exactly
//! what its values depend on:
//!
//! * **cost-to-go**: the goal's cell, the objective weights, the safety margin and `z_ref`
//!   (every `f64` by its bit pattern). Its values never depend on the start: the start only
//!   steers the order in which the lazy Dijkstra settles cells, and every value is the complete
//!   Dijkstra's, bit for bit (see [`super::heuristic`], "Bounded preprocessing"). A reused
//!   cost-to-go has settled more cells already; a query of a cell not settled yet resumes it as
//!   in a fresh one, with the same values.
//! * **altitude guide**: the goal `(x, y, z)`, the start's block (the guide's corridor of
//!   blocks depends on it), the weights, the climb/dive limits, the margin, `z_ref` and the
//!   guide parameters.
//! * **chord bounds**: the check spacing (they depend on the terrain only otherwise).
//!
//! So a plan with the cache computes the very values the uncached plan would, and finds the
//! same route (tested in `tests/it/serve.rs` and the unit tests here).
//!
//! # Sharing
//! A cost-to-go is advanced by its queries (interior mutability), so a plan takes it *out* of
//! the cache for the duration of its search and puts it back after; a concurrent plan for the
//! same goal misses and builds its own. Guides and chord bounds are immutable and shared
//! (`Arc`). At most [`MAX_COST_TO_GO`] cost-to-go fields (and [`MAX_CACHED_CELLS`] cells of
//! them) and [`MAX_GUIDES`] guides are kept, least recently used dropped.

use std::sync::{Arc, Mutex};

use super::guide::AltitudeGuide;
use super::heuristic::CostToGo;
use crate::plan::CostWeights;
use crate::plan::collision::ChordBound;

/// Most cost-to-go fields a cache keeps (each ~21 bytes per workspace cell).
pub const MAX_COST_TO_GO: usize = 4;
/// Most workspace cells of cost-to-go a cache keeps in all (~21 bytes each: 12 M cells are
/// ~250 MB); the newest field is kept whatever its size.
pub const MAX_CACHED_CELLS: usize = 12_000_000;
/// Most altitude guides a cache keeps.
pub const MAX_GUIDES: usize = 16;

/// The key of a cost-to-go field: goal cell and the bits of every parameter it depends on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct CtgKey {
    pub(super) goal_cell: (usize, usize),
    pub(super) weights: [u64; 6],
    pub(super) margin: u64,
    pub(super) z_ref: u64,
    /// The threats' [`crate::visibility::ExposureTerm::fingerprint`] (empty without threats):
    /// the exposure-aware field adds their per-cell cost bound and closes cells under the
    /// hard constraint.
    pub(super) exposure: Vec<u64>,
}

/// The key of an altitude guide.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct GuideKey {
    pub(super) goal: [u64; 3],
    pub(super) start_block: Option<usize>,
    pub(super) weights: [u64; 6],
    /// margin, tan climb, tan dive, z_ref.
    pub(super) limits: [u64; 4],
    /// Every field of the guide parameters.
    pub(super) params: [u64; 6],
    /// The threats' [`crate::visibility::ExposureTerm::fingerprint`] (empty without threats):
    /// the guide charges exposure too.
    pub(super) exposure: Vec<u64>,
}

/// The bit patterns of the weights.
pub(super) fn weight_bits(w: &CostWeights) -> [u64; 6] {
    [
        w.w_length.to_bits(),
        w.w_valley.to_bits(),
        w.valley_scale_m.to_bits(),
        w.w_altitude.to_bits(),
        w.altitude_scale_m.to_bits(),
        w.w_climb.to_bits(),
    ]
}

/// Hit and miss counts of a [`HeuristicCache`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CacheStats {
    /// Cost-to-go fields reused.
    pub cost_to_go_hits: u64,
    /// Cost-to-go fields built.
    pub cost_to_go_misses: u64,
    /// Altitude guides reused.
    pub guide_hits: u64,
    /// Altitude guides built.
    pub guide_misses: u64,
}

#[derive(Default)]
struct Inner {
    /// Most recently used first.
    ctg: Vec<(CtgKey, CostToGo)>,
    guides: Vec<(GuideKey, Option<Arc<AltitudeGuide>>)>,
    chord: Vec<(u64, Arc<ChordBound>)>,
    stats: CacheStats,
}

/// The per-goal preprocessing of one workspace, kept between plans (see the module docs).
#[derive(Default)]
pub struct HeuristicCache {
    inner: Mutex<Inner>,
}

impl std::fmt::Debug for HeuristicCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HeuristicCache")
            .field("stats", &self.stats())
            .finish()
    }
}

impl HeuristicCache {
    /// An empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// Hits and misses so far.
    pub fn stats(&self) -> CacheStats {
        self.inner.lock().map(|i| i.stats).unwrap_or_default()
    }

    /// Cost-to-go fields and guides held.
    pub fn len(&self) -> (usize, usize) {
        self.inner
            .lock()
            .map(|i| (i.ctg.len(), i.guides.len()))
            .unwrap_or_default()
    }

    /// True when nothing is cached.
    pub fn is_empty(&self) -> bool {
        self.len() == (0, 0)
    }

    /// Takes the cost-to-go of `key` out of the cache (counted as a hit or a miss).
    pub(super) fn take_ctg(&self, key: &CtgKey) -> Option<CostToGo> {
        let mut g = self.inner.lock().ok()?;
        match g.ctg.iter().position(|(k, _)| k == key) {
            Some(i) => {
                g.stats.cost_to_go_hits += 1;
                Some(g.ctg.remove(i).1)
            }
            None => {
                g.stats.cost_to_go_misses += 1;
                None
            }
        }
    }

    /// Puts a cost-to-go (back) as the most recently used, dropping the least recently used
    /// beyond [`MAX_COST_TO_GO`].
    pub(super) fn put_ctg(&self, key: CtgKey, ctg: CostToGo) {
        if let Ok(mut g) = self.inner.lock() {
            g.ctg.retain(|(k, _)| *k != key);
            g.ctg.insert(0, (key, ctg));
            g.ctg.truncate(MAX_COST_TO_GO);
            // Memory: at most MAX_CACHED_CELLS cells of cost-to-go (the newest is always kept).
            let mut cells = 0usize;
            let keep = g
                .ctg
                .iter()
                .take_while(|(_, c)| {
                    cells += c.cells();
                    cells <= MAX_CACHED_CELLS
                })
                .count()
                .max(1);
            g.ctg.truncate(keep);
        }
    }

    /// The guide of `key`, building it with `build` on a miss (outside the lock).
    pub(super) fn guide<E>(
        &self,
        key: GuideKey,
        build: impl FnOnce() -> Result<Option<AltitudeGuide>, E>,
    ) -> Result<Option<Arc<AltitudeGuide>>, E> {
        if let Ok(mut g) = self.inner.lock() {
            if let Some(i) = g.guides.iter().position(|(k, _)| *k == key) {
                g.stats.guide_hits += 1;
                let e = g.guides.remove(i);
                let v = e.1.clone();
                g.guides.insert(0, e);
                return Ok(v);
            }
            g.stats.guide_misses += 1;
        }
        let v = build()?.map(Arc::new);
        if let Ok(mut g) = self.inner.lock() {
            g.guides.retain(|(k, _)| *k != key);
            g.guides.insert(0, (key, v.clone()));
            g.guides.truncate(MAX_GUIDES);
        }
        Ok(v)
    }

    /// The chord bounds for check spacing `spacing`, built with `build` on a miss.
    pub(super) fn chord(
        &self,
        spacing: f64,
        build: impl FnOnce() -> ChordBound,
    ) -> Arc<ChordBound> {
        let key = spacing.to_bits();
        if let Ok(g) = self.inner.lock()
            && let Some((_, c)) = g.chord.iter().find(|(k, _)| *k == key)
        {
            return c.clone();
        }
        let c = Arc::new(build());
        if let Ok(mut g) = self.inner.lock() {
            g.chord.retain(|(k, _)| *k != key);
            g.chord.insert(0, (key, c.clone()));
            g.chord.truncate(2);
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Grid;
    use crate::plan::hybrid_astar::Cached;
    use crate::plan::{HybridAStar, Planner, Problem, Route};
    use crate::progress::NoProgress;
    use crate::terrain::Terrain;
    use crate::valley::ValleyMap;

    fn same(a: &Route, b: &Route) {
        assert_eq!(a.samples.len(), b.samples.len());
        for (p, q) in a.samples.iter().zip(&b.samples) {
            assert_eq!(
                (p.x.to_bits(), p.y.to_bits(), p.z.to_bits()),
                (q.x.to_bits(), q.y.to_bits(), q.z.to_bits())
            );
        }
        assert_eq!(a.waypoints, b.waypoints);
        assert_eq!(a.stats.expanded, b.stats.expanded);
        assert_eq!(a.stats.cost.to_bits(), b.stats.cost.to_bits());
        assert_eq!(a.stats.bound.to_bits(), b.stats.bound.to_bits());
    }

    /// Rolling hills with three straight valleys, 90 x 80 cells of 30 m.
    fn hills() -> (Terrain, ValleyMap) {
        let t = Terrain::from_fn(90, 80, 30.0, "hills", |x, y| {
            300.0 + 120.0 * (x / 260.0).sin() * (y / 330.0).cos() + 0.04 * x
        })
        .unwrap();
        let mask = Grid::from_fn(90, 80, |c, r| c == 45 || r == 20 || c + r == 100);
        let vm = ValleyMap::from_mask(&t, mask, Grid::new(90, 80, 0.0), "t");
        (t, vm)
    }

    #[test]
    fn cached_replans_equal_fresh_plans() {
        let (t, vm) = hills();
        let planner = HybridAStar::default();
        let cache = HeuristicCache::new();
        let cached = Cached {
            planner,
            cache: &cache,
        };
        let goal = (2300.0, 1900.0);
        // A dragged start: several starts to one goal, then a second goal, then the first
        // again (its cost-to-go has settled more cells by then).
        let runs = [
            ((200.0, 300.0), goal),
            ((260.0, 420.0), goal),
            ((900.0, 200.0), goal),
            ((200.0, 300.0), (400.0, 2200.0)),
            ((1500.0, 600.0), goal),
            ((260.0, 420.0), goal),
        ];
        for (k, &(s, g)) in runs.iter().enumerate() {
            let p = Problem::new(&t, &vm, s, g);
            let fresh = planner.plan(&p, &mut NoProgress).unwrap();
            let reused = cached.plan(&p, &mut NoProgress).unwrap();
            same(&fresh, &reused);
            let st = cache.stats();
            assert_eq!(st.cost_to_go_hits + st.cost_to_go_misses, k as u64 + 1);
        }
        let st = cache.stats();
        // Goal 1 is built once, goal 2 once: every other plan reuses its cost-to-go.
        assert_eq!(st.cost_to_go_misses, 2, "{st:?}");
        assert_eq!(st.cost_to_go_hits, 4, "{st:?}");
        // The last run repeats the second's start block and goal: its guide is reused.
        assert!(st.guide_hits >= 1, "{st:?}");
        assert_eq!(cache.len().0, 2);
    }

    #[test]
    fn cached_replans_with_threats_equal_fresh_plans_and_other_threats_miss() {
        use crate::visibility::{ExposureTerm, Masking, Site, SweepParams};
        let (t, vm) = hills();
        let site = |x: f64, y: f64, h: f64| Site::new(&t, "s", x, y, h, 1500.0, 1.0).unwrap();
        let p = SweepParams::default();
        let np = &mut NoProgress;
        let m1 = Masking::compute(&t, &[site(1200.0, 1000.0, 20.0)], &p, np).unwrap();
        // The same threat computed again (as a server computes it for another request).
        let m1b = Masking::compute(&t, &[site(1200.0, 1000.0, 20.0)], &p, np).unwrap();
        let m2 = Masking::compute(&t, &[site(1200.0, 1000.0, 60.0)], &p, np).unwrap();
        let planner = HybridAStar::default();
        let cache = HeuristicCache::new();
        let cached = Cached {
            planner,
            cache: &cache,
        };
        let goal = (2300.0, 1900.0);
        let term = |m, w| ExposureTerm {
            masking: m,
            w_exposure: w,
            avoid: false,
        };
        // (start, masking, weight, expect a cost-to-go hit)
        let runs = [
            ((200.0, 300.0), &m1, 5.0, false),
            ((260.0, 420.0), &m1b, 5.0, true),
            ((260.0, 420.0), &m1, 20.0, false),
            ((900.0, 200.0), &m2, 5.0, false),
            ((900.0, 200.0), &m1, 5.0, true),
        ];
        for &(s, m, w, hit) in &runs {
            let mut pb = Problem::new(&t, &vm, s, goal);
            pb.exposure = Some(term(m, w));
            let before = cache.stats().cost_to_go_hits;
            let fresh = planner.plan(&pb, &mut NoProgress).unwrap();
            let reused = cached.plan(&pb, &mut NoProgress).unwrap();
            same(&fresh, &reused);
            assert_eq!(cache.stats().cost_to_go_hits > before, hit, "{s:?} w {w}");
        }
        // Without threats: another field again.
        let before = cache.stats().cost_to_go_misses;
        cached
            .plan(
                &Problem::new(&t, &vm, (200.0, 300.0), goal),
                &mut NoProgress,
            )
            .unwrap();
        assert_eq!(cache.stats().cost_to_go_misses, before + 1);
    }

    #[test]
    fn the_cache_is_bounded() {
        let t = Terrain::from_fn(40, 40, 30.0, "slope", |x, y| 100.0 + 0.02 * (x + y)).unwrap();
        let vm = ValleyMap::from_mask(&t, Grid::new(40, 40, false), Grid::new(40, 40, 0.0), "t");
        let cache = HeuristicCache::new();
        let cached = Cached {
            planner: HybridAStar::default(),
            cache: &cache,
        };
        for k in 0..(MAX_COST_TO_GO + 3) {
            let g = (900.0 + 30.0 * k as f64, 1000.0);
            let p = Problem::new(&t, &vm, (100.0, 100.0), g);
            cached.plan(&p, &mut NoProgress).unwrap();
        }
        assert_eq!(cache.len().0, MAX_COST_TO_GO);
        assert!(cache.len().1 <= MAX_GUIDES);
    }
}
