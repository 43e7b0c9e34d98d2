//! Corridor workspaces against whole-area runs on the real scenario pairs: the same valley mask
//! inside the trusted window, the same Hybrid A* route.

use std::path::PathBuf;

use serde::Deserialize;
use thalweg::dem::{self, OpenOptions};
use thalweg::experiment::Scenario;
use thalweg::plan::hybrid_astar::GuideParams;
use thalweg::plan::hybrid_astar::Quality;
use thalweg::plan::{HybridAStar, Planner};
use thalweg::progress::NoProgress;
use thalweg::terrain::Terrain;
use thalweg::terrain::corridor::{self, CorridorParams};
use thalweg::valley::{self, ValleyParams};

use super::common;

fn scenario(name: &str) -> Scenario {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    Scenario::load(root.join(format!("{name}.toml"))).expect("scenario")
}

/// Whole area vs corridor for every pair of a scenario.
fn corridor_equals_whole(name: &str) {
    let Some(data) = common::data_dir() else {
        return;
    };
    let sc = scenario(name);
    let dem = dem::open_with(
        sc.dem_path(&data),
        &OpenOptions {
            crs: sc.crs().expect("crs"),
            ..OpenOptions::default()
        },
    )
    .expect("dem");
    let params = sc.terrain_params();
    let whole = Terrain::from_dem(&dem, &params, &mut NoProgress).expect("terrain");
    // Corridors need a local detector: the paper's curvature (the default, combined, includes
    // the global flow detector, for which the whole area is used).
    let vp = ValleyParams {
        method: thalweg::valley::Method::Curvature,
        ..ValleyParams::deserialize(toml::Value::Table(sc.valley.clone())).expect("valley")
    };
    let wv = valley::detect(&whole, &vp, &mut NoProgress).expect("valleys");
    let frame = Terrain::frame_of(&dem, &params).expect("frame");
    assert_eq!((frame.width, frame.height), (whole.width(), whole.height()));
    // The search itself: the balanced quality's improvement budget scales with the workspace's
    // cell count (a proxy of preprocessing time), so only the first, fixed-ε search is
    // corridor-independent by construction; that is what must be identical.
    let planner = HybridAStar::with_quality(Quality::Fast);
    for pair in &sc.pairs {
        let problem = sc.problem(pair, &whole, &wv).expect("problem");
        let expect = planner
            .plan(&problem, &mut NoProgress)
            .expect("whole route");
        let out = corridor::plan(
            &dem,
            &params,
            (pair.start.lat, pair.start.lon),
            (pair.goal.lat, pair.goal.lon),
            &CorridorParams::default(),
            &vp,
            &sc.weights,
            GuideParams::default().block_m,
            &mut NoProgress,
            &mut |t, v, p| {
                let pr = sc.problem(pair, t, v).expect("problem");
                planner.plan(&pr, p)
            },
        )
        .expect("corridor");
        let k = &out.corridor;
        assert!(
            k.window.cells() < whole.width() * whole.height(),
            "{name}/{}: the corridor is the whole area",
            pair.name
        );
        // Terrain: every corridor cell is the whole workspace's cell. A resampled DEM's
        // conservative envelope (issue 10: the workspace is never below the source) is computed
        // from the source samples a window holds, so there the cells agree only within the
        // envelope's largest raise, and the route is checked for flyability and length instead
        // of bit-identity (see docs/REGIONS.md).
        let (t, v) = (&out.terrain, &out.valleys);
        let exact = whole.envelope.raised_nodes == 0 && t.envelope.raised_nodes == 0;
        let raise = whole.envelope.max_raise_m.max(t.envelope.max_raise_m) + 1e-3;
        if exact {
            assert_eq!(t.reference_range(), whole.reference_range());
        }
        let mut differ = 0usize;
        let mut worst_cell = 0f64;
        for r in 0..t.height() {
            for c in 0..t.width() {
                let (a, b) = (
                    *t.elevation().at(c, r),
                    *whole.elevation().at(c + k.window.c0, r + k.window.r0),
                );
                if a.to_bits() != b.to_bits() {
                    differ += 1;
                    if a.is_finite() && b.is_finite() {
                        worst_cell = worst_cell.max(f64::from((a - b).abs()));
                    }
                }
            }
        }
        if exact {
            assert_eq!(differ, 0, "{name}/{}: terrain cells differ", pair.name);
        } else {
            assert!(
                worst_cell <= raise,
                "{name}/{}: corridor cells differ by {worst_cell} m (envelope raise {raise} m)",
                pair.name
            );
            let route = out.result.as_ref().expect("corridor route");
            let f = thalweg::metrics::check_flyability(route, t, &sc.aircraft);
            assert!(f.flyable, "{name}/{}: corridor route {f:?}", pair.name);
            let (a, b) = (
                route.samples.last().unwrap().s,
                expect.samples.last().unwrap().s,
            );
            assert!(
                (a - b).abs() <= 0.05 * b,
                "{name}/{}: corridor route {a:.0} m vs whole {b:.0} m",
                pair.name
            );
            eprintln!(
                "{name}/{}: resampled DEM: {differ} cells differ by <= {worst_cell:.2} m, route {a:.0} m vs {b:.0} m, flyable",
                pair.name
            );
            continue;
        }
        // Valley mask: identical in the trusted inner window.
        let mut inner = 0usize;
        for r in k.inner.r0..k.inner.r1 {
            for c in k.inner.c0..k.inner.c1 {
                let a = *v.mask().at(c - k.window.c0, r - k.window.r0);
                let b = *wv.mask().at(c, r);
                assert_eq!(a, b, "{name}/{}: valley mask differs at {c},{r}", pair.name);
                inner += 1;
            }
        }
        assert!(inner > 0);
        // Route: the same samples, shifted by the corridor's origin.
        let route = out.result.expect("corridor route");
        let (dx, dy) = (
            t.origin().0 - whole.origin().0,
            t.origin().1 - whole.origin().1,
        );
        assert_eq!(
            route.samples.len(),
            expect.samples.len(),
            "{name}/{}: {} vs {} samples ({} vs {} expansions)",
            pair.name,
            route.samples.len(),
            expect.samples.len(),
            route.stats.expanded,
            expect.stats.expanded
        );
        let worst = route
            .samples
            .iter()
            .zip(&expect.samples)
            .map(|(a, b)| {
                (a.x + dx - b.x)
                    .abs()
                    .max((a.y + dy - b.y).abs())
                    .max((a.z - b.z).abs())
            })
            .fold(0f64, f64::max);
        assert!(
            worst < 1e-3,
            "{name}/{}: routes differ by {worst} m",
            pair.name
        );
        assert_eq!(route.stats.expanded, expect.stats.expanded);
        eprintln!(
            "{name}/{}: corridor {}x{} of {}x{} cells, grown {}x, same route ({} expansions)",
            pair.name,
            k.window.width(),
            k.window.height(),
            whole.width(),
            whole.height(),
            out.grown,
            route.stats.expanded
        );
    }
}

#[test]
fn corridor_equals_whole_area_san_gabriel() {
    corridor_equals_whole("ws1-sangabriel");
}

#[test]
fn corridor_equals_whole_area_karakoram() {
    corridor_equals_whole("ws2-baltoro");
}

#[test]
fn corridor_equals_whole_area_amazon() {
    corridor_equals_whole("ws3-amazon");
}

/// Everything of one corridor run that must not depend on the thread count: the workspace
/// cells, the valley mask and the route (bit patterns).
type RunBits = (Vec<u32>, Vec<bool>, Vec<[u64; 3]>, usize);

fn corridor_run_bits(
    dem: &thalweg::dem::Dem,
    sc: &Scenario,
    pair: &thalweg::experiment::PairSpec,
) -> RunBits {
    let params = sc.terrain_params();
    // Corridors need a local detector: the paper's curvature (the default, combined, includes
    // the global flow detector, for which the whole area is used).
    let vp = ValleyParams {
        method: thalweg::valley::Method::Curvature,
        ..ValleyParams::deserialize(toml::Value::Table(sc.valley.clone())).expect("valley")
    };
    let planner = HybridAStar::default();
    let out = corridor::plan(
        dem,
        &params,
        (pair.start.lat, pair.start.lon),
        (pair.goal.lat, pair.goal.lon),
        &CorridorParams::default(),
        &vp,
        &sc.weights,
        GuideParams::default().block_m,
        &mut NoProgress,
        &mut |t, v, p| {
            let pr = sc.problem(pair, t, v).expect("problem");
            planner.plan(&pr, p)
        },
    )
    .expect("corridor");
    let route = out.result.expect("route");
    (
        out.terrain
            .elevation()
            .data()
            .iter()
            .map(|z| z.to_bits())
            .collect(),
        out.valleys.mask().data().to_vec(),
        route
            .samples
            .iter()
            .map(|s| [s.x.to_bits(), s.y.to_bits(), s.z.to_bits()])
            .collect(),
        route.stats.expanded,
    )
}

#[test]
fn corridor_runs_are_identical_for_any_thread_count() {
    // Resampling, the conservative envelope, valley detection, the cost-to-go's O(cells)
    // passes and the chord bounds run on rayon; each cell depends on its inputs only, so the
    // thread count must change nothing. The Karakoram tile is resampled (geographic source).
    let Some(data) = common::data_dir() else {
        return;
    };
    let sc = scenario("ws2-baltoro");
    let dem = dem::open_with(
        sc.dem_path(&data),
        &OpenOptions {
            crs: sc.crs().expect("crs"),
            ..OpenOptions::default()
        },
    )
    .expect("dem");
    let pair = &sc.pairs[0];
    let runs: Vec<RunBits> = [1usize, 2, 3]
        .into_iter()
        .map(|n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .expect("pool")
                .install(|| corridor_run_bits(&dem, &sc, pair))
        })
        .collect();
    assert!(!runs[0].2.is_empty());
    for (k, r) in runs.iter().enumerate().skip(1) {
        assert!(
            r.0 == runs[0].0,
            "workspace cells differ with {} threads",
            k + 1
        );
        assert!(
            r.1 == runs[0].1,
            "valley mask differs with {} threads",
            k + 1
        );
        assert_eq!(r.3, runs[0].3, "expansions differ with {} threads", k + 1);
        assert!(r.2 == runs[0].2, "route differs with {} threads", k + 1);
    }
}
