//! Hybrid A* on analytic terrain: flyability, valley following, admissibility, determinism,
//! budgets and the no-route outcomes.

use proptest::prelude::*;
use thalweg::grid::Grid;
use thalweg::metrics::{self, check_flyability};
use thalweg::plan::hybrid_astar::{self, HybridAStar};
use thalweg::plan::{
    Aircraft, Budget, CostWeights, Endpoint, ObjectiveKind, PlanError, Planner, Problem, Route,
};
use thalweg::progress::NoProgress;
use thalweg::terrain::Terrain;
use thalweg::valley::ValleyMap;

const CELL: f64 = 30.0;

/// Valley floor line of the corridor: y of the floor at x.
fn floor_y(x: f64) -> f64 {
    900.0 + 250.0 * (x / 700.0).sin()
}

/// A meandering V valley running west-east between high walls (3.6 km x 1.8 km, 30 m cells).
fn corridor() -> (Terrain, ValleyMap) {
    let (w, h) = (120, 60);
    let t = Terrain::from_fn(w, h, CELL, "corridor", |x, y| {
        let d = (y - floor_y(x)).abs();
        100.0 + 0.02 * x + 0.5 * d.min(700.0)
    })
    .unwrap();
    let mask = Grid::from_fn(w, h, |c, r| {
        let (x, y) = t.cell_center(c, r);
        (y - floor_y(x)).abs() <= CELL / 2.0
    });
    let vm = ValleyMap::from_mask(&t, mask, Grid::new(w, h, 0.0), "known line");
    (t, vm)
}

fn problem<'a>(t: &'a Terrain, vm: &'a ValleyMap, start: Endpoint, goal: Endpoint) -> Problem<'a> {
    Problem {
        terrain: t,
        valleys: vm,
        aircraft: Aircraft::default(),
        start,
        goal,
        objective: ObjectiveKind::Default,
        weights: CostWeights::default(),
        budget: Budget {
            max_expansions: 400_000,
            max_time_s: 30.0,
        },
        seed: 0,
        exposure: None,
    }
}

fn assert_flyable(route: &Route, t: &Terrain, a: &Aircraft) {
    let f = check_flyability(route, t, a);
    assert!(f.flyable, "not flyable: {f:?}");
    for w in route.samples.windows(2) {
        let d = (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
        assert!(d <= t.cell_size() / 2.0 + 1e-6, "samples {d} m apart");
    }
}

fn straight_line_deviation(vm: &ValleyMap, a: (f64, f64), b: (f64, f64)) -> f64 {
    let n = 400;
    vm.mean_deviation((0..=n).map(|i| {
        let t = i as f64 / n as f64;
        (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
    }))
}

#[test]
fn corridor_route_is_flyable_and_follows_the_valley() {
    let (t, vm) = corridor();
    let s = (150.0, floor_y(150.0));
    let g = (3450.0, floor_y(3450.0));
    let p = problem(&t, &vm, Endpoint::at(s.0, s.1), Endpoint::at(g.0, g.1));
    let planner = HybridAStar::default();
    let route = planner.plan(&p, &mut NoProgress).unwrap();
    assert_flyable(&route, &t, &p.aircraft);
    let m = metrics::evaluate(&route, &t, &vm, &p.aircraft);
    let straight = straight_line_deviation(&vm, s, g);
    assert!(
        m.valley_deviation_m < 0.3 * straight,
        "route deviation {} vs straight line {straight}",
        m.valley_deviation_m
    );
    // Waypoints are node positions; first and last are the endpoints.
    let w0 = route.waypoints[0];
    let wn = *route.waypoints.last().unwrap();
    assert!((w0[0] - s.0).abs() < 1e-6 && (wn[0] - g.0).abs() < 1e-6);
    assert!(m.mean_agl_m < 120.0, "flies low: mean AGL {}", m.mean_agl_m);
    // Cost is at least the admissible heuristic at the start, and matches a recomputation.
    let h0 = planner.start_heuristic(&p).unwrap();
    assert!(route.stats.cost + 1e-6 >= h0, "{} < {h0}", route.stats.cost);
    let rc = hybrid_astar::route_cost(&route, &p);
    assert!(
        (rc - route.stats.cost).abs() <= 0.01 * route.stats.cost,
        "{rc} vs {}",
        route.stats.cost
    );
}

#[test]
fn paper_objective_reaches_the_goal_flyably() {
    let (t, vm) = corridor();
    let s = (150.0, floor_y(150.0));
    let g = (3450.0, floor_y(3450.0));
    let mut p = problem(&t, &vm, Endpoint::at(s.0, s.1), Endpoint::at(g.0, g.1));
    p.objective = ObjectiveKind::Paper;
    let route = HybridAStar::default().plan(&p, &mut NoProgress).unwrap();
    // The paper's objective is reproduced literally, without transition arcs: every limit but
    // the vertical load factor holds, and the checker reports the instant pitch changes.
    let f = metrics::check_flyability_with(&route, &t, &p.aircraft, false);
    assert!(f.flyable, "{f:?}");
    let full = metrics::check_flyability(&route, &t, &p.aircraft);
    assert!(
        full.flyable
            || full
                .worst_violation
                .is_some_and(|w| w.contains("load factor")),
        "{full:?}"
    );
    let m = metrics::evaluate(&route, &t, &vm, &p.aircraft);
    assert!(m.valley_deviation_m < straight_line_deviation(&vm, s, g));
}

#[test]
fn saddle_pass_with_headings_and_altitudes() {
    // Valley running south-north through a pass at (900, 900).
    let t = Terrain::from_fn(60, 60, CELL, "saddle", |x, y| {
        300.0 + 0.0015 * (x - 900.0).powi(2) - 0.0001 * (y - 900.0).powi(2)
    })
    .unwrap();
    let mask = Grid::from_fn(60, 60, |c, _| c == 30);
    let vm = ValleyMap::from_mask(&t, mask, Grid::new(60, 60, 0.0), "line");
    let start = Endpoint {
        x: 915.0,
        y: 100.0,
        z: Some(450.0),
        heading: Some(0.0),
    };
    let goal = Endpoint {
        x: 915.0,
        y: 1700.0,
        z: None,
        heading: Some(0.0),
    };
    let p = problem(&t, &vm, start, goal);
    let route = HybridAStar::default().plan(&p, &mut NoProgress).unwrap();
    assert_flyable(&route, &t, &p.aircraft);
    let last = route.samples.last().unwrap();
    assert!(last.heading.abs() < 1e-6 || (last.heading - std::f64::consts::TAU).abs() < 1e-6);
    assert!((route.samples[0].z - 450.0).abs() < 1e-9);
    let m = metrics::evaluate(&route, &t, &vm, &p.aircraft);
    assert!(m.valley_deviation_m < 60.0, "{}", m.valley_deviation_m);
}

#[test]
fn plane_with_a_hill_is_flown_around_or_over_safely() {
    let t = Terrain::from_fn(70, 50, CELL, "hill", |x, y| {
        let r2 = (x - 1050.0).powi(2) + (y - 750.0).powi(2);
        100.0 + 0.05 * x + 400.0 * (-r2 / (2.0 * 250.0f64.powi(2))).exp()
    })
    .unwrap();
    let mask = Grid::from_fn(70, 50, |_, r| r == 40);
    let vm = ValleyMap::from_mask(&t, mask, Grid::new(70, 50, 0.0), "line");
    let p = problem(
        &t,
        &vm,
        Endpoint::at(100.0, 750.0),
        Endpoint::at(2000.0, 750.0),
    );
    let route = HybridAStar::default().plan(&p, &mut NoProgress).unwrap();
    assert_flyable(&route, &t, &p.aircraft);
    let m = metrics::evaluate(&route, &t, &vm, &p.aircraft);
    // The hill top would need ~540 m; a valley-seeking, low route stays well below it.
    assert!(m.avg_elevation_m < 400.0, "{}", m.avg_elevation_m);
}

#[test]
fn same_inputs_same_route() {
    let (t, vm) = corridor();
    let p = problem(
        &t,
        &vm,
        Endpoint::at(300.0, 700.0),
        Endpoint::at(2500.0, 1100.0),
    );
    let a = HybridAStar::default().plan(&p, &mut NoProgress).unwrap();
    let b = HybridAStar::default().plan(&p, &mut NoProgress).unwrap();
    assert_eq!(a.samples, b.samples);
    assert_eq!(a.waypoints, b.waypoints);
    assert_eq!(a.stats.expanded, b.stats.expanded);
}

#[test]
fn budgets_and_invalid_endpoints() {
    let (t, vm) = corridor();
    let mut p = problem(
        &t,
        &vm,
        Endpoint::at(150.0, 900.0),
        Endpoint::at(3450.0, 900.0),
    );
    p.budget.max_expansions = 20;
    let e = HybridAStar::default()
        .plan(&p, &mut NoProgress)
        .unwrap_err();
    assert!(matches!(e, PlanError::BudgetExhausted { .. }), "{e}");
    assert!(e.is_outcome());
    p.budget = Budget::default();
    p.start = Endpoint {
        z: Some(50.0),
        ..Endpoint::at(150.0, 900.0)
    };
    let e = HybridAStar::default()
        .plan(&p, &mut NoProgress)
        .unwrap_err();
    assert!(matches!(e, PlanError::InvalidStart(_)), "{e}");
    assert!(!e.is_outcome());
    p.start = Endpoint::at(-10.0, 900.0);
    assert!(matches!(
        HybridAStar::default().plan(&p, &mut NoProgress),
        Err(PlanError::InvalidStart(_))
    ));
    p.start = Endpoint::at(150.0, 900.0);
    p.goal = Endpoint::at(150.0, 5000.0);
    assert!(matches!(
        HybridAStar::default().plan(&p, &mut NoProgress),
        Err(PlanError::InvalidGoal(_))
    ));
    let bad = HybridAStar {
        epsilon: 0.5,
        ..HybridAStar::default()
    };
    p.goal = Endpoint::at(3450.0, 900.0);
    assert!(matches!(
        bad.plan(&p, &mut NoProgress),
        Err(PlanError::InvalidParameter(_))
    ));
}

#[test]
fn goal_enclosed_by_no_fly_cells_is_no_route_quickly() {
    let t = Terrain::from_fn(80, 80, CELL, "moat", |x, y| {
        let r = (x - 1800.0).hypot(y - 1800.0);
        if (300.0..400.0).contains(&r) {
            f64::NAN
        } else {
            100.0
        }
    })
    .unwrap();
    let vm = ValleyMap::from_mask(&t, Grid::new(80, 80, false), Grid::new(80, 80, 0.0), "none");
    let p = problem(
        &t,
        &vm,
        Endpoint::at(200.0, 200.0),
        Endpoint::at(1800.0, 1800.0),
    );
    let t0 = std::time::Instant::now();
    let e = HybridAStar::default()
        .plan(&p, &mut NoProgress)
        .unwrap_err();
    assert!(matches!(e, PlanError::NoRoute(_)), "{e}");
    assert!(t0.elapsed().as_secs_f64() < 2.0);
}

#[test]
fn geojson_route_has_the_metrics() {
    let (t, vm) = corridor();
    let p = problem(
        &t,
        &vm,
        Endpoint::at(300.0, 700.0),
        Endpoint::at(1500.0, 1100.0),
    );
    let route = HybridAStar::default().plan(&p, &mut NoProgress).unwrap();
    let m = metrics::evaluate(&route, &t, &vm, &p.aircraft);
    let geo = thalweg::export::GeoRoute::new(&route, &t, &vm, &m).unwrap();
    let v = thalweg::export::geojson::to_value(&geo);
    let f = &v["features"][0];
    assert_eq!(f["geometry"]["type"], "LineString");
    assert_eq!(
        f["geometry"]["coordinates"].as_array().unwrap().len(),
        route.samples.len()
    );
    for k in [
        "avg_elevation_m",
        "length_m",
        "valley_deviation_m",
        "plan_time_s",
        "flyable",
        "min_clearance_m",
        "min_turn_radius_m",
        "max_climb_deg",
        "expanded_nodes",
    ] {
        assert!(!f["properties"][k].is_null(), "{k} missing");
    }
    assert_eq!(
        v["features"].as_array().unwrap().len(),
        1 + route.waypoints.len()
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("r.geojson");
    thalweg::export::write_route(&path, &geo).unwrap();
    let back: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(back["type"], "FeatureCollection");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: super::common::proptest_cases(6), ..ProptestConfig::default() })]

    #[test]
    fn random_pairs_give_flyable_routes_costing_at_least_the_heuristic(
        sx in 100.0f64..3500.0, sy in 100.0f64..1700.0,
        gx in 100.0f64..3500.0, gy in 100.0f64..1700.0,
    ) {
        prop_assume!((gx - sx).hypot(gy - sy) > 300.0);
        let (t, vm) = corridor();
        let p = problem(&t, &vm, Endpoint::at(sx, sy), Endpoint::at(gx, gy));
        let planner = HybridAStar::default();
        match planner.plan(&p, &mut NoProgress) {
            Ok(route) => {
                let f = check_flyability(&route, &t, &p.aircraft);
                prop_assert!(f.flyable, "{f:?}");
                let h0 = planner.start_heuristic(&p).unwrap();
                prop_assert!(route.stats.cost + 1e-6 >= h0, "{} < {h0}", route.stats.cost);
            }
            Err(e) => prop_assert!(e.is_outcome(), "{e}"),
        }
    }
}

/// Real workspaces (reprojected, cropped around the route) with the real valley detector: the
/// route is flyable and much closer to the valleys than the straight line and than the shortest
/// path over the terrain surface (`dijkstra`), on the four mountain tiles issue 4 names.
#[test]
fn real_tiles_routes_are_flyable_and_follow_valleys() {
    use thalweg::plan::registry;
    use thalweg::terrain::{Crop, TerrainParams};
    // (file, crs, crop centre lat/lon, crop half-side m, start lat/lon, goal lat/lon)
    type Case = (&'static str, (f64, f64), f64, (f64, f64), (f64, f64));
    let cases: [Case; 4] = [
        // San Gabriel: Big Tujunga lower canyon (scenario ws1).
        (
            "sangabriel_bigtujunga_srtm30m_utm11.tif",
            (34.29, -118.245),
            6_000.0,
            (34.30047, -118.27088),
            (34.28069, -118.22039),
        ),
        // Karakoram: up the Baltoro trunk (scenario ws2, first 20 km).
        (
            "karakoram_baltoro_srtm3.tif",
            (35.68, 76.20),
            16_000.0,
            (35.65750, 76.09333),
            (35.69500, 76.30000),
        ),
        // Alps: the Ötztal from Sölden up the Venter Tal towards Vent.
        (
            "alps_oetztal_srtm3.tif",
            (46.91, 10.96),
            10_000.0,
            (46.9660, 11.0070),
            (46.8600, 10.9150),
        ),
        // Andes: the Río Mendoza from Puente del Inca to Punta de Vacas.
        (
            "S33W070.hgt",
            (-32.84, -69.835),
            12_000.0,
            (-32.8260, -69.9110),
            (-32.8550, -69.7600),
        ),
    ];
    for (file, c, radius_m, from, to) in cases {
        let Some(path) = crate::it::common::dem(file) else {
            return;
        };
        let dem = thalweg::dem::open(&path).unwrap();
        let params = TerrainParams {
            crop: Some(Crop::Center {
                lat: c.0,
                lon: c.1,
                radius_m,
            }),
            ..TerrainParams::default()
        };
        let t = Terrain::from_dem(&dem, &params, &mut NoProgress).unwrap();
        let vm = thalweg::valley::detect(
            &t,
            &thalweg::valley::ValleyParams::default(),
            &mut NoProgress,
        )
        .unwrap();
        let s = t.from_latlon(from.0, from.1).unwrap();
        let g = t.from_latlon(to.0, to.1).unwrap();
        let mut p = problem(&t, &vm, Endpoint::at(s.0, s.1), Endpoint::at(g.0, g.1));
        p.budget = Budget {
            max_expansions: 400_000,
            max_time_s: 600.0,
        };
        let route = HybridAStar::default()
            .plan(&p, &mut NoProgress)
            .unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_flyable(&route, &t, &p.aircraft);
        let m = metrics::evaluate(&route, &t, &vm, &p.aircraft);
        let straight = straight_line_deviation(&vm, s, g);
        let shortest = registry::by_name("dijkstra", None)
            .unwrap()
            .plan(&p, &mut NoProgress)
            .unwrap();
        let ms = metrics::evaluate(&shortest, &t, &vm, &p.aircraft);
        eprintln!(
            "{file}: hybrid-astar {:.0} m deviation, straight line {straight:.0} m, dijkstra {:.0} m; {} expansions",
            m.valley_deviation_m, ms.valley_deviation_m, route.stats.expanded
        );
        assert!(
            m.valley_deviation_m < 0.5 * straight,
            "{file}: {} vs straight {straight}",
            m.valley_deviation_m
        );
        assert!(
            m.valley_deviation_m < ms.valley_deviation_m,
            "{file}: {} vs dijkstra {}",
            m.valley_deviation_m,
            ms.valley_deviation_m
        );
    }
}

#[test]
fn plan_cli_rejects_bad_points_with_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = crate::it::common::thalweg()
        .args([
            "plan",
            "missing.hgt",
            "--from",
            "-32.5",
            "--to",
            "-32.5,-69.3",
            "-o",
        ])
        .arg(dir.path().join("r.geojson"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--from must be LAT,LON"), "{err}");
}

/// Regression (found by the property test above, session 8): a start pinned on terrain + margin
/// where the terrain rises at the climb limit. The search's first chord climbs 0.002° beyond the
/// limit (a sampled arc's chord is shorter than the arc) and the exact floor of the next sample
/// is 5 mm above its altitude; the smoother could not keep the start pinned and returned a 19.5°
/// first chord. It now retries within the search's tolerances and the route is flyable.
#[test]
fn a_start_on_terrain_rising_at_the_climb_limit_gives_a_flyable_route() {
    let (sx, sy, gx, gy) = (
        2220.465224360895,
        886.2357327474913,
        100.0,
        634.7040589182227,
    );
    let (t, vm) = corridor();
    let p = problem(&t, &vm, Endpoint::at(sx, sy), Endpoint::at(gx, gy));
    let route = HybridAStar::default().plan(&p, &mut NoProgress).unwrap();
    let f = check_flyability(&route, &t, &p.aircraft);
    assert!(f.flyable, "{f:?}");
    assert!(f.max_climb_deg <= p.aircraft.max_climb_deg + 0.02, "{f:?}");
}

/// Found by the random-pairs property test (session 9): a goal pinned on terrain + margin where
/// the floor rises at 20° just before it, on a route that must climb at 11.8° on average. The
/// search's route can be smoothed within the load factors, but the optimiser's re-profile rode
/// the 12° climb limit into the goal, where no push-over arc fits (2.7 g against 0.5 g). The
/// pipeline now keeps the search's smoothed route when the optimised one cannot be smoothed.
#[test]
fn a_goal_above_a_steep_kink_gives_a_flyable_route() {
    let (sx, sy, gx, gy) = (
        3074.967879099423,
        834.5847866284159,
        2286.3640799343307,
        1584.1674472768286,
    );
    let (t, vm) = corridor();
    let p = problem(&t, &vm, Endpoint::at(sx, sy), Endpoint::at(gx, gy));
    let route = HybridAStar::default().plan(&p, &mut NoProgress).unwrap();
    let f = check_flyability(&route, &t, &p.aircraft);
    assert!(f.flyable, "{f:?}");
}
