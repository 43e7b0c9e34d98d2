//! The route optimiser (`plan::optimize`) and the anytime search: never worse, never breaks a
//! constraint, monotone in the budget, honest bounds.

use proptest::prelude::*;
use thalweg::grid::Grid;
use thalweg::metrics::{check_flyability, check_flyability_with};
use thalweg::plan::hybrid_astar::{HybridAStar, Quality, route_cost};
use thalweg::plan::optimize::{OptimizeParams, optimize, optimize_and_smooth};
use thalweg::plan::vertical::smooth_route;
use thalweg::plan::{Planner, Problem, registry};
use thalweg::progress::NoProgress;
use thalweg::terrain::Terrain;
use thalweg::valley::ValleyMap;

/// A meandering valley between walls, with a knoll on its floor (2.7 km x 1.5 km, 30 m cells).
fn valley() -> (Terrain, ValleyMap) {
    let (w, h) = (90, 50);
    let floor = |x: f64| 750.0 + 220.0 * (x / 520.0).sin();
    let t = Terrain::from_fn(w, h, 30.0, "valley", |x, y| {
        let d = (y - floor(x)).abs();
        let knoll = 70.0 * (-((x - 1300.0).powi(2) + (y - floor(1300.0)).powi(2)) / 20000.0).exp();
        200.0 + 0.04 * x + 0.45 * d.min(600.0) + knoll
    })
    .unwrap();
    let mask = Grid::from_fn(w, h, |c, r| {
        let (x, y) = t.cell_center(c, r);
        (y - floor(x)).abs() <= 15.0
    });
    let vm = ValleyMap::from_mask(&t, mask, Grid::new(w, h, 0.0), "line");
    (t, vm)
}

fn fast() -> HybridAStar {
    HybridAStar::with_quality(Quality::Fast)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: super::common::proptest_cases(8),
        ..ProptestConfig::default()
    })]

    /// The optimiser never makes a flyable route worse and never makes it unflyable; T-RRT's
    /// route comes back flyable (repaired) or unchanged ([`optimiser_contract`]).
    #[test]
    fn optimiser_never_worse_never_unflyable(
        sx in 100.0f64..2600.0, sy in 300.0f64..1200.0,
        gx in 100.0f64..2600.0, gy in 300.0f64..1200.0,
        seed in 0u64..4,
    ) {
        optimiser_contract(sx, sy, gx, gy, seed)?;
    }
}

/// The body of [`optimiser_never_worse_never_unflyable`] on one input (also run on the inputs
/// it drew that failed once, as plain tests).
fn optimiser_contract(sx: f64, sy: f64, gx: f64, gy: f64, seed: u64) -> Result<(), TestCaseError> {
    prop_assume!((gx - sx).hypot(gy - sy) > 600.0);
    let (t, vm) = valley();
    let mut p = Problem::new(&t, &vm, (sx, sy), (gx, gy));
    p.seed = seed;
    p.budget.max_expansions = 300_000;
    if let Ok(route) = fast().plan(&p, &mut NoProgress) {
        let before = route_cost(&route, &p);
        prop_assert!(check_flyability(&route, &t, &p.aircraft).flyable);
        // The smoother keeps its own (flyable) output flyable: the fallbacks below rely on it.
        let (again, s0) = smooth_route(&p, &route, &mut NoProgress);
        prop_assert!(!s0.violation_left, "{s0:?}");
        let f = check_flyability(&again, &t, &p.aircraft);
        prop_assert!(f.flyable, "{f:?}");
        let (out, rep) = optimize(&route, &p, &OptimizeParams::default()).unwrap();
        // The optimiser keeps every limit but the load factor, which the transition arcs
        // added after it restore (or, where they cannot be fitted to the optimised
        // profile, the input's smoothed route, or the input itself, stands).
        let f = check_flyability_with(&out, &t, &p.aircraft, false);
        prop_assert!(f.flyable, "{f:?}");
        let (arcs, _, srep) =
            optimize_and_smooth(&route, &p, &OptimizeParams::default(), &mut NoProgress).unwrap();
        let f = check_flyability(&arcs, &t, &p.aircraft);
        prop_assert!(f.flyable, "{f:?}");
        prop_assert!(!srep.violation_left);
        let after = route_cost(&out, &p);
        prop_assert!(after <= before, "{after} > {before}");
        prop_assert!((rep.cost_after - after).abs() < 1e-6 * before);
        let first = out.samples[0];
        let last = out.samples[out.samples.len() - 1];
        let r0 = route.samples[0];
        let r1 = route.samples[route.samples.len() - 1];
        prop_assert!((first.x - r0.x).abs() < 1e-9 && (first.z - r0.z).abs() < 1e-9);
        prop_assert!((last.x - r1.x).abs() < 1e-9 && (last.z - r1.z).abs() < 1e-9);
        for w in out.samples.windows(2) {
            let d = (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
            prop_assert!(d <= t.cell_size() / 2.0 + 1e-6, "samples {d} m apart");
        }
    }
    let trrt = registry::by_name("trrt", None).unwrap();
    if let Ok(route) = trrt.plan(&p, &mut NoProgress) {
        let was_flyable = check_flyability_with(&route, &t, &p.aircraft, false).flyable;
        let (out, rep) = optimize(&route, &p, &OptimizeParams::default()).unwrap();
        if rep.repaired || was_flyable {
            // Repaired, or flyable to begin with and then optimised: flyable, never worse.
            let f = check_flyability_with(&out, &t, &p.aircraft, false);
            prop_assert!(f.flyable, "{f:?}");
            let (arcs, _, srep) =
                optimize_and_smooth(&route, &p, &OptimizeParams::default(), &mut NoProgress)
                    .unwrap();
            let f = check_flyability(&arcs, &t, &p.aircraft);
            if srep.violation_left {
                // No transition arcs fit this baseline's path (a repaired path may have to
                // dive at nearly the limit all the way into the goal; an unrepaired one
                // whose own profile cannot be smoothed either): reported, never hidden.
                prop_assert!(!f.flyable, "{f:?}");
                if !rep.repaired {
                    let (_, s0) = smooth_route(&p, &route, &mut NoProgress);
                    prop_assert!(s0.violation_left);
                }
            } else {
                prop_assert!(f.flyable, "{f:?}");
            }
            if was_flyable {
                prop_assert!(route_cost(&out, &p) <= route_cost(&route, &p));
            }
        } else {
            // Unflyable and not repaired: comes back unchanged.
            prop_assert_eq!(out.samples.len(), route.samples.len());
        }
    }
    Ok(())
}

/// Drawn by the property test above (session 10): the fast search's route here dives at the
/// smoother's widened limit (15.01°) from s = 548 m all the way into the goal, which sits on
/// terrain + margin where the floor needs that tolerance. The optimiser's first shortcut ends
/// on that dive with a 12° climb: a crest with no room above it. The smoother rounded crests
/// only above the route at its tolerances, so it left the violation with its ends freed and
/// put back (a 46° dive into the goal, push-over 5.5 g); re-smoothing the search's own route
/// failed the same way (19.4°), so the fallback to the input had nothing to fall back on. Now
/// the smoother's tolerant stage also tries the floor alone (the arc passes below the crest):
/// the contract holds, and re-smoothing a smoothed route keeps it flyable.
#[test]
fn an_optimised_crest_before_a_dive_at_the_limit_into_the_goal_is_smoothed_flyable() {
    let (sx, sy) = (725.4507580743463, 455.9237186958259);
    let (gx, gy) = (1443.2765858020853, 795.9520219190762);
    optimiser_contract(sx, sy, gx, gy, 0).unwrap();
    let (t, vm) = valley();
    let mut p = Problem::new(&t, &vm, (sx, sy), (gx, gy));
    p.budget.max_expansions = 300_000;
    let route = fast().plan(&p, &mut NoProgress).unwrap();
    assert!(check_flyability(&route, &t, &p.aircraft).flyable);
    // The case needs the optimiser to have changed the route.
    let params = OptimizeParams::default();
    let (arcs, rep, srep) = optimize_and_smooth(&route, &p, &params, &mut NoProgress).unwrap();
    assert!(rep.shortcuts > 0 && !rep.undone_for_load_factor, "{rep:?}");
    assert!(!srep.violation_left, "{srep:?}");
    let f = check_flyability(&arcs, &t, &p.aircraft);
    assert!(f.flyable && f.max_dive_deg < 15.05, "{f:?}");
    assert!(route_cost(&arcs, &p) < route_cost(&route, &p));
    // The smoother on its own output (the search's smoothed route).
    let (again, srep) = smooth_route(&p, &route, &mut NoProgress);
    assert!(!srep.violation_left, "{srep:?}");
    let f = check_flyability(&again, &t, &p.aircraft);
    assert!(f.flyable, "{f:?}");
}

/// Found by the property test above (session 9): T-RRT's unflyable route here (an 11 m turn,
/// a 65° dive) is repaired by the optimiser into one that keeps every limit but the load
/// factor; its horizontal path must descend 196 m over its last 762 m (14.4° against the 15°
/// dive limit), which leaves no room for a push-over arc within 0.5 g. The smoother says so
/// and the checker reports the route as not flyable: a baseline's limit, never hidden.
#[test]
fn a_repaired_route_whose_profile_cannot_be_smoothed_is_reported_not_flyable() {
    let (t, vm) = valley();
    let mut p = Problem::new(
        &t,
        &vm,
        (1114.6887068288086, 306.26616260381905),
        (583.7951301231647, 737.539358676287),
    );
    p.seed = 2;
    p.budget.max_expansions = 300_000;
    let route = registry::by_name("trrt", None)
        .unwrap()
        .plan(&p, &mut NoProgress)
        .unwrap();
    assert!(!check_flyability_with(&route, &t, &p.aircraft, false).flyable);
    let params = OptimizeParams::default();
    let (out, rep) = optimize(&route, &p, &params).unwrap();
    assert!(rep.repaired, "{rep:?}");
    assert!(check_flyability_with(&out, &t, &p.aircraft, false).flyable);
    let (arcs, rep, srep) = optimize_and_smooth(&route, &p, &params, &mut NoProgress).unwrap();
    assert!(rep.repaired && !rep.undone_for_load_factor, "{rep:?}");
    assert!(srep.violation_left, "{srep:?}");
    let f = check_flyability(&arcs, &t, &p.aircraft);
    assert!(!f.flyable, "{f:?}");
    assert!(
        f.worst_violation.is_some_and(|v| v.contains("load factor")),
        "{f:?}"
    );
}

/// More expansions never give a worse route (anytime search, optimiser off), and the bounds
/// never exceed the cost.
#[test]
fn anytime_is_monotone_in_the_budget() {
    let (t, vm) = valley();
    let mut p = Problem::new(&t, &vm, (150.0, 750.0), (2550.0, 900.0));
    let mut planner = HybridAStar::with_quality(Quality::Best);
    planner.optimize.enabled = false;
    let first = fast().plan(&p, &mut NoProgress).unwrap();
    let mut last = f64::INFINITY;
    for extra in [0usize, 200, 800, 3000, 12_000, 50_000] {
        p.budget.max_expansions = first.stats.expanded + extra;
        let r = planner.plan(&p, &mut NoProgress).unwrap();
        let s = r.stats;
        assert!(s.cost <= last + 1e-9, "{extra}: {} > {last}", s.cost);
        assert!(s.bound > 0.0 && s.bound <= s.lattice_bound && s.lattice_bound <= s.cost);
        assert!(s.cost <= first.stats.cost + 1e-9);
        last = s.cost;
    }
    assert!(
        last < first.stats.cost,
        "no improvement over the first route"
    );
}

/// `--epsilon 1` is an exact search whatever the guide: its route is the cheapest of the
/// single-shot searches, and the lattice bound certifies it.
#[test]
fn epsilon_one_is_exact_with_the_guide_on() {
    let (t, vm) = valley();
    let p = Problem::new(&t, &vm, (150.0, 750.0), (2550.0, 900.0));
    let exact = HybridAStar {
        epsilon: 1.0,
        ..fast()
    };
    assert!(exact.guide.enabled);
    let r = exact.plan(&p, &mut NoProgress).unwrap();
    // The lattice bound certifies the search's route; the transition arcs added after the
    // search (crate::plan::vertical) raise its cost by a fraction of a percent.
    eprintln!(
        "lattice bound {} cost {}",
        r.stats.lattice_bound, r.stats.cost
    );
    assert!(r.stats.lattice_bound <= r.stats.cost + 1e-9 * r.stats.cost);
    assert!(r.stats.cost <= r.stats.lattice_bound * 1.005);
    for eps in [1.5, 2.5] {
        let q = HybridAStar {
            epsilon: eps,
            ..fast()
        }
        .plan(&p, &mut NoProgress)
        .unwrap();
        assert!(q.stats.cost + 1e-9 >= r.stats.cost * 0.99, "{eps}");
        assert!(q.stats.cost <= eps * r.stats.cost * 1.01, "{eps}");
    }
}

/// `trrt-opt` is T-RRT followed by the optimiser: flyable where the repair succeeds.
#[test]
fn trrt_opt_is_registered_and_flyable_when_repaired() {
    let (t, vm) = valley();
    let p = Problem::new(&t, &vm, (150.0, 750.0), (2550.0, 900.0));
    let planner = registry::by_name("trrt-opt", None).unwrap();
    assert_eq!(planner.name(), "trrt-opt");
    let r = planner.plan(&p, &mut NoProgress).unwrap();
    assert_eq!(r.planner, "trrt-opt");
    let raw = registry::by_name("trrt", None)
        .unwrap()
        .plan(&p, &mut NoProgress)
        .unwrap();
    if r.samples != raw.samples {
        assert!(check_flyability(&r, &t, &p.aircraft).flyable);
    }
}

/// The repair turns most unflyable baseline routes (the 2D planners' corners, T-RRT's climbs)
/// on synthetic mountain terrains into flyable ones, and every repaired route passes the
/// independent checker. Before the anticipating profile and the heading retries it repaired
/// none of these 20; it now repairs 14 (`docs/OPTIMALITY.md`).
#[test]
fn repair_makes_most_baseline_routes_flyable() {
    use thalweg::experiment::demo::pick_start_goal;
    use thalweg::terrain::synthetic::{SyntheticParams, generate};
    use thalweg::valley::{self, ValleyParams};
    let (mut tried, mut repaired) = (0, 0);
    for seed in 1..=5u64 {
        let t = generate(&SyntheticParams {
            seed,
            ..SyntheticParams::default()
        })
        .unwrap();
        // The inputs were calibrated with the curvature detector (the default until issue 13
        // item 6); with the combined default only 2 of the 20 are repaired (docs/VALLEYS.md).
        let vp = ValleyParams {
            method: valley::Method::Curvature,
            ..ValleyParams::default()
        };
        let vm = valley::detect(&t, &vp, &mut NoProgress).unwrap();
        let (s, g) = pick_start_goal(&t, &vm).unwrap();
        let mut p = Problem::new(&t, &vm, s, g);
        p.seed = seed;
        for name in ["trrt", "trrt-shortcut", "dijkstra", "apf"] {
            let r = registry::by_name(name, None)
                .unwrap()
                .plan(&p, &mut NoProgress)
                .unwrap();
            if check_flyability_with(&r, &t, &p.aircraft, false).flyable {
                continue;
            }
            tried += 1;
            let (o, rep) = optimize(&r, &p, &OptimizeParams::default()).unwrap();
            // The optimiser's verdict leaves the load factor to the arcs added after it.
            let ok = check_flyability_with(&o, &t, &p.aircraft, false).flyable;
            assert_eq!(
                ok, rep.repaired,
                "seed {seed} {name}: report and checker disagree"
            );
            if ok {
                repaired += 1;
                assert_eq!(o.samples[0].x, r.samples[0].x);
                let (a, b) = (o.samples.last().unwrap(), r.samples.last().unwrap());
                assert!((a.x - b.x).abs() < 1e-6 && (a.y - b.y).abs() < 1e-6);
            } else {
                assert_eq!(
                    o.samples, r.samples,
                    "an unrepaired route is returned unchanged"
                );
            }
        }
    }
    assert!(tried >= 15, "only {tried} unflyable inputs");
    assert!(
        repaired * 2 >= tried,
        "repaired {repaired} of {tried} unflyable baseline routes"
    );
}

/// Under `--avoid-detection` the optimiser never returns a route with a seen sample, and with
/// the exposure cost it never returns a route whose objective (exposure included) is higher.
/// Threats stand on the valley's walls at several places; routes come from the fast search
/// (optimiser off), then go through [`optimize`].
#[test]
fn optimiser_keeps_threat_constraints() {
    use thalweg::visibility::{ExposureTerm, Masking, Site, SweepParams};
    let (t, vm) = valley();
    let (mut hidden_cases, mut cost_cases) = (0, 0);
    for (k, &(x, y)) in [
        (700.0, 1400.0),
        (1300.0, 1450.0),
        (1900.0, 150.0),
        (2300.0, 1400.0),
        (500.0, 100.0),
        (1600.0, 200.0),
    ]
    .iter()
    .enumerate()
    {
        let site = Site::new(&t, &format!("T{k}"), x, y, 10.0, 4000.0, 1.0).unwrap();
        let m = Masking::compute(&t, &[site], &SweepParams::default(), &mut NoProgress).unwrap();
        for avoid in [true, false] {
            let mut p = Problem::new(&t, &vm, (150.0, 750.0), (2550.0, 900.0));
            p.exposure = Some(ExposureTerm {
                masking: &m,
                w_exposure: 5.0,
                avoid,
            });
            let Ok(r) = fast().plan(&p, &mut NoProgress) else {
                continue;
            };
            let (o, _) = optimize(&r, &p, &OptimizeParams::default()).unwrap();
            assert!(
                check_flyability_with(&o, &t, &p.aircraft, false).flyable,
                "T{k}"
            );
            let e = p.exposure.unwrap();
            if avoid {
                hidden_cases += 1;
                for s in &o.samples {
                    assert!(
                        e.element(s.x, s.y, s.z, 0.0).is_some(),
                        "T{k}: the optimised route is seen at ({:.0}, {:.0}, {:.0})",
                        s.x,
                        s.y,
                        s.z
                    );
                }
            } else {
                cost_cases += 1;
                assert!(
                    route_cost(&o, &p) <= route_cost(&r, &p) + 1e-6,
                    "T{k}: {} > {}",
                    route_cost(&o, &p),
                    route_cost(&r, &p)
                );
            }
        }
    }
    assert!(
        hidden_cases >= 2 && cost_cases >= 5,
        "{hidden_cases} / {cost_cases}"
    );
}

/// The last line of defence of [`optimize_and_smooth`]: an input the checker accepts as it is,
/// whose own profile the smoother cannot rebuild, is returned unchanged (and reported) when
/// the optimised route cannot be smoothed either. Hand-made: a straight route over flat
/// ground with a hump the optimiser flattens, then a push-over arc onto a dive at 15.03°
/// (within the checker's 0.05° of the 15° limit, beyond the smoother's 0.01°) that follows
/// terrain + margin into the goal. Every profile above the floor dives at 15.03° there, so
/// neither the optimised route nor the input can be smoothed with the goal kept.
#[test]
fn a_flyable_input_whose_profile_cannot_be_smoothed_is_kept_when_the_optimised_one_cannot() {
    use std::f64::consts::{FRAC_PI_2, PI};
    use thalweg::plan::{Route, RouteSample, SearchStats};
    let slope = 15.03f64.to_radians().tan();
    // Push-over arc (z'' = -k, n = cos γ - V²k/g ≈ 0.6 g) from level at `h` to the dive,
    // ending at x_e; the dive line reaches terrain + margin at x_k, where the slope starts.
    let (k, h, x_e) = (0.004, 761.7, 1990.0);
    let x_b = x_e - slope / k;
    let line = |x: f64| h - slope * slope / (2.0 * k) - slope * (x - x_e);
    let x_k = x_e + (line(x_e) - 750.0) / slope;
    let ground = move |x: f64| {
        if x <= x_k {
            700.0
        } else {
            700.0 - slope * (x - x_k)
        }
    };
    let t = Terrain::from_fn(100, 30, 30.0, "ramp", move |x, _| ground(x)).unwrap();
    let mask = Grid::from_fn(100, 30, |_, r| r == 15);
    let vm = ValleyMap::from_mask(&t, mask, Grid::new(100, 30, 0.0), "line");
    let y = t.cell_center(0, 15).1;
    let (x0, x1) = (200.0, 2600.0);
    let p = Problem::new(&t, &vm, (x0, y), (x1, y));
    let smooth = |u: f64| u * u * (3.0 - 2.0 * u);
    let z_of = |x: f64| {
        if x < 600.0 {
            750.0 + (h - 750.0) * smooth((x - x0) / (600.0 - x0))
        } else if (700.0..1800.0).contains(&x) {
            h + 30.0 * (1.0 - (2.0 * PI * (x - 700.0) / 1100.0).cos())
        } else if x <= x_b {
            h
        } else if x <= x_e {
            h - 0.5 * k * (x - x_b).powi(2)
        } else {
            line(x)
        }
    };
    let n = 321;
    let samples: Vec<RouteSample> = (0..n)
        .map(|i| {
            let x = x0 + (x1 - x0) * i as f64 / (n - 1) as f64;
            let (z, g) = (z_of(x), t.elevation_at(x, y).unwrap());
            let pitch = if i == 0 {
                0.0
            } else {
                let xp = x - (x1 - x0) / (n - 1) as f64;
                (z - z_of(xp)).atan2(x - xp)
            };
            RouteSample {
                x,
                y,
                z,
                heading: FRAC_PI_2,
                pitch,
                terrain: g,
                agl: z - g,
                s: x - x0,
            }
        })
        .collect();
    let route = Route {
        planner: "hand-made".into(),
        waypoints: samples.iter().map(|s| [s.x, s.y, s.z]).collect(),
        samples,
        stats: SearchStats::default(),
    };
    let f = check_flyability(&route, &t, &p.aircraft);
    assert!(f.flyable && f.max_dive_deg > 15.02, "{f:?}");
    let (_, s0) = smooth_route(&p, &route, &mut NoProgress);
    assert!(s0.violation_left, "{s0:?}");
    let params = OptimizeParams::default();
    let (out, rep) = optimize(&route, &p, &params).unwrap();
    assert!(
        rep.shortcuts > 0 && rep.cost_after < rep.cost_before,
        "{rep:?}"
    );
    let (_, s1) = smooth_route(&p, &out, &mut NoProgress);
    assert!(s1.violation_left, "{s1:?}");
    let (arcs, rep, srep) = optimize_and_smooth(&route, &p, &params, &mut NoProgress).unwrap();
    assert!(rep.undone_for_load_factor, "{rep:?}");
    assert_eq!((rep.shortcuts, rep.cost_after), (0, rep.cost_before));
    assert!(!srep.violation_left && !srep.smoothed, "{srep:?}");
    assert_eq!(arcs.samples, route.samples);
    assert!(check_flyability(&arcs, &t, &p.aircraft).flyable);
}
