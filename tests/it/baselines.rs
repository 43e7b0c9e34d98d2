//! Baselines (Dijkstra, dijkstra-valley, APF, T-RRT): oracle, flyability and seed statistics.

use thalweg::grid::{Crs, Grid};
use thalweg::metrics::{check_flyability, evaluate};
use thalweg::plan::apf::Apf;
use thalweg::plan::dijkstra::{Connectivity, Dijkstra, DijkstraParams, DijkstraValley};
use thalweg::plan::trrt::Trrt;
use thalweg::plan::{Aircraft, CostWeights, PlanError, Planner, Problem};
use thalweg::progress::{NoProgress, NoteCollector};
use thalweg::terrain::Terrain;
use thalweg::valley::ValleyMap;

fn problem<'a>(t: &'a Terrain, v: &'a ValleyMap, s: (f64, f64), g: (f64, f64)) -> Problem<'a> {
    Problem::new(t, v, s, g)
}

/// A winding valley (known valley line y = 2500 + 800 sin(x / 1500)) between ridges, 50 m cells.
fn winding_valley() -> (Terrain, ValleyMap) {
    let (w, h, cell) = (120, 100, 50.0);
    let line = |x: f64| 2500.0 + 800.0 * (x / 1500.0).sin();
    let t = Terrain::from_fn(w, h, cell, "winding", |x, y| {
        let d = (y - line(x)).abs();
        200.0 + 0.35 * d + 60.0 * ((x / 700.0).sin() * (y / 900.0).cos())
    })
    .unwrap();
    let mask = Grid::from_fn(w, h, |c, r| {
        let (x, y) = t.cell_center(c, r);
        (y - line(x)).abs() <= cell / 2.0
    });
    let v = ValleyMap::from_mask(&t, mask, Grid::new(w, h, 0.0), "known-line");
    (t, v)
}

// ---------------------------------------------------------------------------------------------
// Oracle: Bellman-Ford on the same graph, written independently of the planner.

fn bellman_ford(
    t: &Terrain,
    edge: &dyn Fn(usize, usize, f64) -> f64,
    sixteen: bool,
    s: usize,
    g: usize,
) -> f64 {
    let (w, h) = (t.width(), t.height());
    let e = t.elevation().data();
    let ok = |c: isize, r: isize| {
        (-1..=1).all(|dr| {
            (-1..=1).all(|dc| {
                let (cc, rr) = (c + dc, r + dr);
                cc < 0
                    || rr < 0
                    || cc >= w as isize
                    || rr >= h as isize
                    || e[rr as usize * w + cc as usize].is_finite()
            })
        })
    };
    let mut moves: Vec<(isize, isize)> = vec![];
    for dr in -2isize..=2 {
        for dc in -2isize..=2 {
            let n2 = dc * dc + dr * dr;
            if n2 == 1 || n2 == 2 || (sixteen && n2 == 5) {
                moves.push((dc, dr));
            }
        }
    }
    let mut d = vec![f64::INFINITY; w * h];
    d[s] = 0.0;
    for _ in 0..w * h {
        let mut changed = false;
        for u in 0..w * h {
            if !d[u].is_finite() {
                continue;
            }
            let (c, r) = ((u % w) as isize, (u / w) as isize);
            if !ok(c, r) {
                continue;
            }
            for &(dc, dr) in &moves {
                let (vc, vr) = (c + dc, r + dr);
                if vc < 0 || vr < 0 || vc >= w as isize || vr >= h as isize || !ok(vc, vr) {
                    continue;
                }
                let v = vr as usize * w + vc as usize;
                let len = ((dc * dc + dr * dr) as f64).sqrt() * t.cell_size();
                let nd = d[u] + edge(u, v, len);
                if nd < d[v] - 1e-12 {
                    d[v] = nd;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    d[g]
}

#[test]
fn dijkstra_costs_equal_a_bellman_ford_oracle_on_small_grids() {
    let (w, h, cell) = (11, 9, 30.0);
    // Rough terrain with a no-fly blob.
    let t = Terrain::from_fn(w, h, cell, "tiny", |x, y| {
        if (x - 160.0).hypot(y - 140.0) < 40.0 {
            f64::NAN
        } else {
            100.0 + 40.0 * (x / 37.0).sin() * (y / 23.0).cos() + 0.3 * x
        }
    })
    .unwrap();
    let mask = Grid::from_fn(w, h, |c, _| c == 2);
    let v = ValleyMap::from_mask(&t, mask, Grid::new(w, h, 0.0), "col2");
    let e = t.elevation().data().to_vec();
    let weights = CostWeights::default();
    let margin = Aircraft::default().safety_margin_m;
    let z_ref = t.elevation_range().0 + margin;
    let dist = v.distance_grid().data().to_vec();
    let c2d = |i: usize| weights.cost_2d(f64::from(dist[i]), f64::from(e[i]), margin, z_ref);
    let surface = |u: usize, v: usize, len: f64| len.hypot(f64::from(e[v]) - f64::from(e[u]));
    let valley = |u: usize, v: usize, len: f64| 0.5 * (c2d(u) + c2d(v)) * len;
    let pairs = [
        ((0, 0), (10, 8)),
        ((1, 7), (9, 1)),
        ((10, 0), (0, 8)),
        ((1, 4), (10, 4)),
    ];
    let mut compared = 0;
    for sixteen in [false, true] {
        let params = DijkstraParams {
            connectivity: if sixteen {
                Connectivity::Sixteen
            } else {
                Connectivity::Eight
            },
        };
        for &((sc, sr), (gc, gr)) in &pairs {
            let s = t.cell_center(sc, sr);
            let g = t.cell_center(gc, gr);
            let pb = problem(&t, &v, s, g);
            let (si, gi) = (sr * w + sc, gr * w + gc);
            for (planner, edge) in [
                (
                    &Dijkstra { params } as &dyn Planner,
                    &surface as &dyn Fn(usize, usize, f64) -> f64,
                ),
                (&DijkstraValley { params }, &valley),
            ] {
                let oracle = bellman_ford(&t, edge, sixteen, si, gi);
                match planner.plan(&pb, &mut NoProgress) {
                    Ok(r) => {
                        assert!(
                            (r.stats.cost - oracle).abs() <= 1e-9 * oracle.max(1.0),
                            "{} 16={sixteen} {:?}->{:?}: {} vs oracle {oracle}",
                            planner.name(),
                            (sc, sr),
                            (gc, gr),
                            r.stats.cost
                        );
                        compared += 1;
                    }
                    Err(PlanError::NoRoute(_)) => assert!(oracle.is_infinite()),
                    Err(e) => panic!("{}: {e}", planner.name()),
                }
            }
        }
    }
    assert!(compared >= 12, "only {compared} finite comparisons");
}

#[test]
fn dijkstra_reports_no_route_and_budget() {
    let t = Terrain::from_fn(40, 20, 50.0, "wall", |x, _| {
        if (900.0..1000.0).contains(&x) {
            f64::NAN
        } else {
            100.0
        }
    })
    .unwrap();
    let v = ValleyMap::from_mask(&t, Grid::new(40, 20, false), Grid::new(40, 20, 0.0), "none");
    let pb = problem(&t, &v, (200.0, 500.0), (1800.0, 500.0));
    assert!(matches!(
        Dijkstra::default().plan(&pb, &mut NoProgress),
        Err(PlanError::NoRoute(_))
    ));
    let (t, v) = winding_valley();
    let mut pb = problem(&t, &v, (100.0, 2500.0), (5900.0, 2500.0));
    pb.budget.max_expansions = 100;
    assert!(matches!(
        DijkstraValley::default().plan(&pb, &mut NoProgress),
        Err(PlanError::BudgetExhausted { .. })
    ));
}

fn all_planners() -> Vec<Box<dyn Planner>> {
    vec![
        Box::new(Dijkstra::default()),
        Box::new(Dijkstra {
            params: DijkstraParams {
                connectivity: Connectivity::Sixteen,
            },
        }),
        Box::new(DijkstraValley::default()),
        Box::new(Apf::default()),
        Box::new(Trrt::default()),
        Box::new(Trrt::with_shortcut()),
    ]
}

#[test]
fn every_baseline_route_clears_terrain_and_turn_violations_are_reported() {
    let (t, v) = winding_valley();
    let pb = problem(
        &t,
        &v,
        (150.0, 2500.0),
        (5850.0, 2500.0 + 800.0 * (3.9f64).sin()),
    );
    let ac = pb.aircraft;
    let mut turn_reports = 0;
    let mut found = 0;
    for planner in all_planners() {
        let mut notes = NoteCollector::default();
        let r = match planner.plan(&pb, &mut notes) {
            Ok(r) => r,
            Err(e) => {
                assert!(e.is_outcome(), "{}: {e}", planner.name());
                eprintln!("{}: no route ({e})", planner.name());
                continue;
            }
        };
        found += 1;
        let f = check_flyability(&r, &t, &ac);
        eprintln!(
            "{}: cost {:.0}, clearance {:.1} m, min turn radius {:.0} m (R = {:.0} m), climb \
             {:.1}°, dive {:.1}°, h-step {:.1} m, flyable {}, worst: {:?}",
            r.planner,
            r.stats.cost,
            f.min_clearance_m,
            f.min_turn_radius_m,
            ac.turn_radius_m(),
            f.max_climb_deg,
            f.max_dive_deg,
            f.max_altitude_step_m,
            f.flyable,
            f.worst_violation
        );
        assert!(!f.leaves_map, "{}", r.planner);
        assert!(
            f.min_clearance_m >= ac.safety_margin_m - 0.5,
            "{}",
            r.planner
        );
        // Climb and dive limits hold, except where the profiler said the 2D path leaves no
        // feasible way out of the start or into the goal; then the checker must flag it.
        let endpoint_note = notes
            .notes
            .iter()
            .any(|n| n.contains("left for the flyability"));
        if endpoint_note {
            eprintln!("{}: {:?}", r.planner, notes.notes);
            assert!(!f.flyable, "{}", r.planner);
        } else {
            assert!(f.max_climb_deg <= ac.max_climb_deg + 0.05, "{}", r.planner);
            assert!(f.max_dive_deg <= ac.max_dive_deg + 0.05, "{}", r.planner);
        }
        assert!(
            f.max_altitude_step_m <= ac.max_altitude_step_m + 1e-6,
            "{}",
            r.planner
        );
        // The 2D planners ignore the turning radius: the checker must say so, not hide it.
        if f.min_turn_radius_m < ac.turn_radius_m() * 0.99 {
            assert!(!f.flyable, "{}", r.planner);
            assert_eq!(
                f.worst_violation,
                Some("turns tighter than the minimum turning radius"),
                "{}",
                r.planner
            );
            turn_reports += 1;
        } else if !endpoint_note {
            assert!(f.flyable, "{}: {:?}", r.planner, f.worst_violation);
        }
        // Dense samples: at most half a cell apart.
        for w in r.samples.windows(2) {
            assert!((w[1].x - w[0].x).hypot(w[1].y - w[0].y) <= t.cell_size() / 2.0 + 1e-9);
        }
    }
    assert!(found >= 4, "only {found} baselines found a route");
    assert!(
        turn_reports >= 1,
        "grid corners must show up as turn violations"
    );
}

#[test]
fn dijkstra_valley_stays_in_the_valley_and_bounds_the_sampling_planners() {
    let (t, v) = winding_valley();
    let pb = problem(
        &t,
        &v,
        (150.0, 2500.0),
        (5850.0, 2500.0 + 800.0 * (3.9f64).sin()),
    );
    let ac = pb.aircraft;
    let short = Dijkstra::default().plan(&pb, &mut NoProgress).unwrap();
    let valley = DijkstraValley::default()
        .plan(&pb, &mut NoProgress)
        .unwrap();
    let ms = evaluate(&short, &t, &v, &ac);
    let mv = evaluate(&valley, &t, &v, &ac);
    eprintln!(
        "deviation: dijkstra {:.0} m, dijkstra-valley {:.0} m",
        ms.valley_deviation_m, mv.valley_deviation_m
    );
    assert!(mv.valley_deviation_m < 60.0, "{}", mv.valley_deviation_m);
    assert!(mv.valley_deviation_m <= ms.valley_deviation_m);
    // The exact grid optimum of the valley objective vs. a continuous sampled path: the grid
    // path may be beaten only by the 8-connected discretisation error (< 8.3 %).
    for seed in 0..3 {
        let mut p = pb.clone();
        p.seed = seed;
        if let Ok(r) = Trrt::with_shortcut().plan(&p, &mut NoProgress) {
            assert!(
                r.stats.cost >= valley.stats.cost / 1.083,
                "seed {seed}: trrt {} < dijkstra-valley {}",
                r.stats.cost,
                valley.stats.cost
            );
        }
    }
}

#[test]
fn trrt_is_deterministic_for_a_seed() {
    let (t, v) = winding_valley();
    let mut pb = problem(&t, &v, (150.0, 2500.0), (5850.0, 2500.0));
    pb.seed = 42;
    let a = Trrt::default().plan(&pb, &mut NoProgress).unwrap();
    let b = Trrt::default().plan(&pb, &mut NoProgress).unwrap();
    assert_eq!(a.samples, b.samples);
    assert_eq!(a.stats.expanded, b.stats.expanded);
    pb.seed = 43;
    let c = Trrt::default().plan(&pb, &mut NoProgress).unwrap();
    assert_ne!(a.samples, c.samples);
}

// ---------------------------------------------------------------------------------------------
// Real data: S33W070 (Andes), 1201² cells taken as 90 m cells in UTM 19S (a stand-in for the
// real reprojection), and a crude valley mask (cells 30 m below their 9x9 mean) standing in for
// the valley detector.

pub(crate) fn andes() -> Option<(Terrain, ValleyMap)> {
    let path = super::common::dem("S33W070.hgt")?;
    let dem = thalweg::dem::open(&path).unwrap();
    let t = Terrain::from_grid(
        dem.elevation,
        90.0,
        406_000.0,
        6_348_000.0,
        Crs::utm(19, false).unwrap(),
        "S33W070",
    )
    .unwrap();
    let v = tpi_valleys(&t, 4, 30.0);
    Some((t, v))
}

/// Valley mask: valid cells lower than the mean of their (2k+1)² window by more than `depth_m`.
pub(crate) fn tpi_valleys(t: &Terrain, k: usize, depth_m: f64) -> ValleyMap {
    let (w, h) = (t.width(), t.height());
    let e = t.elevation().data();
    // Integral images of sum and count of valid cells.
    let mut sum = vec![0.0f64; (w + 1) * (h + 1)];
    let mut cnt = vec![0.0f64; (w + 1) * (h + 1)];
    for r in 0..h {
        for c in 0..w {
            let z = f64::from(e[r * w + c]);
            let (zv, n) = if z.is_finite() { (z, 1.0) } else { (0.0, 0.0) };
            let i = (r + 1) * (w + 1) + c + 1;
            sum[i] = zv + sum[i - 1] + sum[i - w - 1] - sum[i - w - 2];
            cnt[i] = n + cnt[i - 1] + cnt[i - w - 1] - cnt[i - w - 2];
        }
    }
    let mask = Grid::from_fn(w, h, |c, r| {
        let z = f64::from(e[r * w + c]);
        if !z.is_finite() {
            return false;
        }
        let (c0, r0) = (c.saturating_sub(k), r.saturating_sub(k));
        let (c1, r1) = ((c + k + 1).min(w), (r + k + 1).min(h));
        let at = |v: &[f64], cc: usize, rr: usize| v[rr * (w + 1) + cc];
        let s = at(&sum, c1, r1) - at(&sum, c0, r1) - at(&sum, c1, r0) + at(&sum, c0, r0);
        let n = at(&cnt, c1, r1) - at(&cnt, c0, r1) - at(&cnt, c1, r0) + at(&cnt, c0, r0);
        n > 0.0 && z < s / n - depth_m
    });
    ValleyMap::from_mask(t, mask, Grid::new(w, h, 0.0), "tpi")
}

/// The lowest valid cell centre within `rad` cells of `(c, r)`.
pub(crate) fn lowest_near(t: &Terrain, c: usize, r: usize, rad: usize) -> (f64, f64) {
    let mut best = (f64::INFINITY, (0, 0));
    for rr in r.saturating_sub(rad)..=(r + rad).min(t.height() - 1) {
        for cc in c.saturating_sub(rad)..=(c + rad).min(t.width() - 1) {
            let (x, y) = t.cell_center(cc, rr);
            if let Some(z) = t.elevation_at(x, y)
                && z < best.0
            {
                best = (z, (cc, rr));
            }
        }
    }
    let (cc, rr) = best.1;
    t.cell_center(cc, rr)
}

/// Scenarios on the Andes tile: Río Mendoza valley (Puente del Inca to Uspallata) and a
/// shorter hop across the Precordillera.
/// A named start/goal pair (workspace metres).
pub(crate) type Scenario = (&'static str, (f64, f64), (f64, f64));

pub(crate) fn andes_scenarios(t: &Terrain) -> Vec<Scenario> {
    vec![
        (
            "mendoza-valley",
            lowest_near(t, 108, 984, 12),
            lowest_near(t, 780, 708, 12),
        ),
        (
            "precordillera",
            lowest_near(t, 900, 300, 12),
            lowest_near(t, 1100, 900, 12),
        ),
    ]
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

#[test]
fn trrt_over_20_seeds_on_the_andes_scenarios() {
    let Some((t, v)) = andes() else { return };
    for (name, s, g) in andes_scenarios(&t) {
        let mut pb = problem(&t, &v, s, g);
        let dv = DijkstraValley::default()
            .plan(&pb, &mut NoProgress)
            .unwrap();
        let mut costs = Vec::new();
        let mut short_costs = Vec::new();
        let mut fails = 0;
        for seed in 0..20 {
            pb.seed = seed;
            match Trrt::default().plan(&pb, &mut NoProgress) {
                Ok(r) => {
                    let f = check_flyability(&r, &t, &pb.aircraft);
                    assert!(
                        !f.leaves_map && f.min_clearance_m >= pb.aircraft.safety_margin_m - 0.5
                    );
                    costs.push(r.stats.cost);
                }
                Err(e) => {
                    assert!(e.is_outcome(), "{e}");
                    fails += 1;
                }
            }
            if let Ok(r) = Trrt::with_shortcut().plan(&pb, &mut NoProgress) {
                short_costs.push(r.stats.cost);
            }
        }
        let n_ok = costs.len();
        eprintln!(
            "trrt {name}: {n_ok}/20 succeeded ({fails} failed), median cost {:.0}, shortcut \
             median {:.0}; dijkstra-valley optimum {:.0}",
            median(&mut costs),
            median(&mut short_costs),
            dv.stats.cost
        );
        assert!(n_ok >= 15, "{name}: only {n_ok}/20 T-RRT successes");
        assert!(costs.iter().all(|&c| c >= dv.stats.cost / 1.083));
    }
}

#[test]
fn apf_success_and_stuck_counts_over_the_scenarios() {
    type Case = (String, Terrain, ValleyMap, (f64, f64), (f64, f64));
    let mut scenarios: Vec<Case> = vec![];
    let (t, v) = winding_valley();
    scenarios.push((
        "winding".into(),
        t,
        v,
        (150.0, 2500.0),
        (5850.0, 2500.0 + 800.0 * (3.9f64).sin()),
    ));
    if let Some((t, v)) = andes() {
        for (name, s, g) in andes_scenarios(&t) {
            scenarios.push((name.into(), t.clone(), v.clone(), s, g));
        }
    }
    let (mut ok, mut stuck, mut budget) = (0, 0, 0);
    for (name, t, v, s, g) in &scenarios {
        for seed in 0..3 {
            let mut pb = problem(t, v, *s, *g);
            pb.seed = seed;
            match Apf::default().plan(&pb, &mut NoProgress) {
                Ok(r) => {
                    let f = check_flyability(&r, t, &pb.aircraft);
                    assert!(
                        !f.leaves_map && f.min_clearance_m >= pb.aircraft.safety_margin_m - 0.5,
                        "apf {name} seed {seed}: {f:?}"
                    );
                    ok += 1;
                    eprintln!("apf {name} seed {seed}: reached, cost {:.0}", r.stats.cost);
                }
                Err(PlanError::Stuck(m)) => {
                    stuck += 1;
                    eprintln!("apf {name} seed {seed}: stuck: {m}");
                }
                Err(PlanError::BudgetExhausted { detail, .. }) => {
                    budget += 1;
                    eprintln!("apf {name} seed {seed}: budget: {detail}");
                }
                Err(e) => panic!("apf {name}: unexpected {e}"),
            }
        }
    }
    eprintln!("apf: {ok} reached, {stuck} stuck, {budget} out of budget");
    assert!(ok >= 1, "apf never reached a goal");
}
