//! No-fly zones with a floor or a ceiling are 3D constraints for Hybrid A*: it flies under a
//! floor and over a ceiling, never inside the band (with the safety margin kept from it), and
//! the flyability checker agrees; a zone closed from the ground is still routed around.

use proptest::prelude::*;
use thalweg::grid::Grid;
use thalweg::metrics::check_flyability;
use thalweg::mission::airspace::{self, Limit, Reference, Zone, Zones};
use thalweg::plan::hybrid_astar::HybridAStar;
use thalweg::plan::{
    Aircraft, Budget, CostWeights, Endpoint, ObjectiveKind, Planner, Problem, Route,
};
use thalweg::progress::NoProgress;
use thalweg::terrain::Terrain;
use thalweg::valley::ValleyMap;

fn problem<'a>(t: &'a Terrain, vm: &'a ValleyMap, s: (f64, f64), g: (f64, f64)) -> Problem<'a> {
    Problem {
        terrain: t,
        valleys: vm,
        aircraft: Aircraft::default(),
        start: Endpoint::at(s.0, s.1),
        goal: Endpoint::at(g.0, g.1),
        objective: ObjectiveKind::Default,
        weights: CostWeights::default(),
        budget: Budget {
            max_expansions: 400_000,
            max_time_s: 60.0,
        },
        seed: 0,
        exposure: None,
    }
}

/// A zone over the lat/lon box `[s, n, w, e]` of `t`'s workspace.
fn box_zone(name: &str, b: [f64; 4], floor: Option<Limit>, ceiling: Option<Limit>) -> Zone {
    let [s, n, w, e] = b;
    Zone {
        name: name.into(),
        polygons: vec![vec![vec![(s, w), (s, e), (n, e), (n, w)]]],
        floor,
        ceiling,
    }
}

/// A copy of `t` with `zones` set as its airspace.
fn with_zones(t: &Terrain, zones: &[Zone]) -> Terrain {
    let mut t = t.clone();
    let z = Zones::project(&t, zones).unwrap();
    t.set_airspace(z);
    t
}

/// Every point of the route's chords (the samples and `k` points between consecutive ones),
/// as `(x, y, z)`.
fn dense(route: &Route, k: usize) -> Vec<[f64; 3]> {
    let mut out = Vec::new();
    for w in route.samples.windows(2) {
        for i in 0..k {
            let t = i as f64 / k as f64;
            out.push([
                w[0].x + t * (w[1].x - w[0].x),
                w[0].y + t * (w[1].y - w[0].y),
                w[0].z + t * (w[1].z - w[0].z),
            ]);
        }
    }
    let l = route.samples.last().unwrap();
    out.push([l.x, l.y, l.z]);
    out
}

/// The route's horizontal length (m).
fn len(route: &Route) -> f64 {
    route.samples.last().map_or(0.0, |p| p.s)
}

/// Independent even-odd point-in-polygon test (workspace metres).
fn in_polygon(ring: &[(f64, f64)], x: f64, y: f64) -> bool {
    let mut inside = false;
    let mut j = ring.len() - 1;
    for i in 0..ring.len() {
        let ((xi, yi), (xj, yj)) = (ring[i], ring[j]);
        if (yi > y) != (yj > y) && x < xi + (y - yi) * (xj - xi) / (yj - yi) {
            inside = !inside;
        }
        j = i;
    }
    inside
}

const TILE: &str = "sangabriel_bigtujunga_srtm30m_utm11.tif";
/// The legs tests' pair in Big Tujunga Canyon (5.2 km up the canyon).
const FROM: (f64, f64) = (34.30642, -118.16110);
const TO: (f64, f64) = (34.30745, -118.10863);
/// A 600 m square across the canyon half way (its floor is at 860-910 m there).
const ZONE: [f64; 4] = [
    34.3096257 - 300.0 / 111_320.0,
    34.3096257 + 300.0 / 111_320.0,
    -118.1353938 - 300.0 / 91_934.0,
    -118.1353938 + 300.0 / 91_934.0,
];
/// Its floor (MSL): some 200 m above the canyon floor under it.
const FLOOR_MSL: f64 = 1110.0;

/// The canyon workspace and its valley map; `None` without the data folder.
fn canyon() -> Option<(Terrain, ValleyMap)> {
    use thalweg::terrain::{Crop, TerrainParams};
    let path = crate::it::common::dem(TILE)?;
    let dem = thalweg::dem::open(&path).unwrap();
    let params = TerrainParams {
        crop: Some(Crop::Center {
            lat: 34.307,
            lon: -118.135,
            radius_m: 3_500.0,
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
    Some((t, vm))
}

fn plan_canyon(t: &Terrain, vm: &ValleyMap) -> Route {
    let s = t.from_latlon(FROM.0, FROM.1).unwrap();
    let g = t.from_latlon(TO.0, TO.1).unwrap();
    let p = problem(t, vm, s, g);
    let route = HybridAStar::default()
        .plan(&p, &mut NoProgress)
        .unwrap_or_else(|e| panic!("{e}"));
    let f = check_flyability(&route, t, &p.aircraft);
    assert!(f.flyable, "not flyable: {f:?}");
    route
}

/// How many of the route's points lie inside the lat/lon box `ZONE` (shrunk by `eps` degrees),
/// each passed to `each` with its altitude.
fn in_zone_box(t: &Terrain, pts: &[[f64; 3]], eps: f64, mut each: impl FnMut(f64)) -> usize {
    let [s, n, w, e] = ZONE;
    let mut k = 0;
    for p in pts {
        let (lat, lon) = t.to_latlon(p[0], p[1]).unwrap();
        if lat > s + eps && lat < n - eps && lon > w + eps && lon < e - eps {
            k += 1;
            each(p[2]);
        }
    }
    k
}

/// (a) and (b): across Big Tujunga Canyon, a zone with a floor 200 m above the canyon floor is
/// flown under (the route passes through its footprint, always at least the safety margin
/// below the floor: an independent lat/lon box and altitude test on every sample and 20 points
/// per chord, and `airspace::route_entry`), shorter than the way around; the same zone from
/// the ground up is routed around, as before.
#[test]
fn a_zone_with_a_floor_across_a_real_canyon_is_flown_under_and_one_without_is_avoided() {
    let Some((t0, vm)) = canyon() else {
        return;
    };
    let margin = Aircraft::default().safety_margin_m;
    let floor = Limit {
        m: FLOOR_MSL,
        reference: Reference::Msl,
    };
    let banded = with_zones(&t0, &[box_zone("TMA", ZONE, Some(floor), None)]);
    let closed = with_zones(&t0, &[box_zone("TMA", ZONE, None, None)]);
    assert!(closed.bands().is_none());

    let under = plan_canyon(&banded, &vm);
    assert!(airspace::route_entry(&under, &banded).is_none());
    let pts = dense(&under, 20);
    let mut highest = f64::NEG_INFINITY;
    let inside = in_zone_box(&banded, &pts, 1e-7, |z| {
        highest = highest.max(z);
        assert!(z < FLOOR_MSL, "{z} m inside the zone's band");
        assert!(
            z <= FLOOR_MSL - margin + 1e-6,
            "{z} m: less than the margin under the floor"
        );
    });
    assert!(
        inside > 50,
        "the route does not pass under the zone ({inside})"
    );
    eprintln!(
        "under the floor: {:.0} m, {inside} points under the zone, highest {highest:.0} m",
        len(&under)
    );

    // (b) The same zone closed from the ground: around it, as before.
    let around = plan_canyon(&closed, &vm);
    assert!(airspace::route_entry(&around, &closed).is_none());
    let inside = in_zone_box(&closed, &dense(&around, 20), -1e-7, |_| {});
    assert_eq!(inside, 0, "the route enters the closed zone");
    eprintln!("around: {:.0} m", len(&around));
    assert!(
        len(&under) + 100.0 < len(&around),
        "under {} m, around {} m",
        len(&under),
        len(&around)
    );
}

const CELL: f64 = 30.0;

/// A straight V valley along x at y = 600 m, its floor rising gently east (1.8 km x 1.2 km,
/// 30 m cells).
fn valley() -> (Terrain, ValleyMap) {
    let (w, h) = (60, 40);
    let t = Terrain::from_fn(w, h, CELL, "valley", |x, y| {
        100.0 + 0.01 * x + 0.3 * (y - 600.0).abs()
    })
    .unwrap();
    let mask = Grid::from_fn(w, h, |c, r| {
        let (_, y) = t.cell_center(c, r);
        (y - 600.0).abs() <= CELL / 2.0
    });
    let vm = ValleyMap::from_mask(&t, mask, Grid::new(w, h, 0.0), "known line");
    (t, vm)
}

/// A zone over the workspace rectangle `[x0, x1] x [y0, y1]` of `t`.
fn rect_zone(
    t: &Terrain,
    r: [f64; 4],
    floor: Option<Limit>,
    ceiling: Option<Limit>,
) -> (Zone, Vec<(f64, f64)>) {
    let [x0, y0, x1, y1] = r;
    let ring = vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1)];
    let ll = ring
        .iter()
        .map(|&(x, y)| t.to_latlon(x, y).unwrap())
        .collect();
    let z = Zone {
        name: "band".into(),
        polygons: vec![vec![ll]],
        floor,
        ceiling,
    };
    (z, ring)
}

/// The altitudes (m MSL) of `limit` over the ground `g`.
fn msl(limit: Option<Limit>, g: f64, none: f64) -> f64 {
    limit.map_or(none, |l| l.msl(g))
}

/// Asserts that no point of `route` (samples and 20 points per chord) is inside the zone
/// `ring` between its floor and ceiling (AGL over the workspace's bilinear ground), checked
/// independently; returns how many points lie inside the zone's footprint.
fn assert_outside_band(
    route: &Route,
    t: &Terrain,
    ring: &[(f64, f64)],
    floor: Option<Limit>,
    ceiling: Option<Limit>,
) -> usize {
    let mut inside = 0;
    for p in dense(route, 20) {
        if !in_polygon(ring, p[0], p[1]) {
            continue;
        }
        inside += 1;
        let g = t.elevation_at(p[0], p[1]).unwrap();
        let lo = msl(floor, g, f64::NEG_INFINITY);
        let hi = msl(ceiling, g, f64::INFINITY);
        assert!(
            !(p[2] >= lo && p[2] <= hi),
            "({:.1}, {:.1}, {:.1}) inside the band {lo:.1}..{hi:.1}",
            p[0],
            p[1],
            p[2]
        );
    }
    inside
}

/// (c) A zone from the ground up to 80 m AGL (above the 50 m margin, so that a route at the
/// margin would enter it) across the whole valley: Hybrid A* flies over it,
/// at least the safety margin above its ceiling, and the checker agrees.
#[test]
fn a_zone_with_a_low_ceiling_is_flown_over_at_the_ceiling_plus_the_margin() {
    let (t0, vm) = valley();
    let ceiling = Some(Limit {
        m: 80.0,
        reference: Reference::Agl,
    });
    let (z, ring) = rect_zone(&t0, [750.0, -300.0, 1050.0, 1500.0], None, ceiling);
    let t = with_zones(&t0, &[z]);
    let p = problem(&t, &vm, (150.0, 600.0), (1650.0, 600.0));
    let route = HybridAStar::default()
        .plan(&p, &mut NoProgress)
        .unwrap_or_else(|e| panic!("{e}"));
    let f = check_flyability(&route, &t, &p.aircraft);
    assert!(f.flyable, "not flyable: {f:?}");
    assert!(airspace::route_entry(&route, &t).is_none());
    let inside = assert_outside_band(&route, &t, &ring, None, ceiling);
    assert!(inside > 100, "the route does not cross the zone ({inside})");
    // Over it by at least the margin (0.5 m: the checker's tolerance).
    let margin = p.aircraft.safety_margin_m;
    let mut lowest = f64::INFINITY;
    for q in dense(&route, 20) {
        if in_polygon(&ring, q[0], q[1]) {
            let agl = q[2] - t.elevation_at(q[0], q[1]).unwrap();
            lowest = lowest.min(agl);
        }
    }
    assert!(lowest >= 80.0 + margin - 0.5, "{lowest} m above ground");
    eprintln!("over the ceiling: lowest {lowest:.1} m above ground in the zone");
    // The 2D planners route around every zone: here there is no way around.
    let e = thalweg::plan::registry::by_name("dijkstra", None)
        .unwrap()
        .plan(&p, &mut NoProgress)
        .unwrap_err();
    assert!(e.is_outcome(), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: super::common::proptest_cases(12), ..ProptestConfig::default() })]

    /// (d) Random pairs on either side of a random zone with a floor and/or a ceiling across
    /// the valley: a Hybrid A* route never enters the band (independent test and
    /// `route_entry`) and is flyable; failing to plan is an outcome, never a panic.
    #[test]
    fn hybrid_astar_routes_never_enter_a_random_band(
        zx in 450.0f64..1050.0, zw in 150.0f64..400.0,
        zy0 in 150.0f64..520.0, zy1 in 680.0f64..1050.0,
        fs in 0.0f64..1.0, fg in 0.0f64..1.0, sy in 420.0f64..780.0, gy in 420.0f64..780.0,
        kind in 0u8..3, lo in 20.0f64..200.0, thick in 30.0f64..300.0, agl in proptest::bool::ANY,
    ) {
        let (t0, vm) = valley();
        // West and east of the zone, two cells clear of it (the band is conservative).
        let sx = 60.0 + fs * (zx - 2.0 * CELL - 60.0);
        let gx = zx + zw + 2.0 * CELL + fg * (1740.0 - zx - zw - 2.0 * CELL);
        let reference = if agl { Reference::Agl } else { Reference::Msl };
        // MSL limits over the valley's ground (100-400 m).
        let base = if agl { 0.0 } else { 100.0 };
        let floor = (kind != 1).then_some(Limit { m: base + lo, reference });
        let ceiling = (kind != 0).then_some(Limit { m: base + lo + thick, reference });
        let (z, ring) = rect_zone(&t0, [zx, zy0, zx + zw, zy1], floor, ceiling);
        let t = with_zones(&t0, &[z]);
        let p = problem(&t, &vm, (sx, sy), (gx, gy));
        match HybridAStar::default().plan(&p, &mut NoProgress) {
            Ok(route) => {
                let f = check_flyability(&route, &t, &p.aircraft);
                prop_assert!(f.flyable, "{f:?}");
                prop_assert!(airspace::route_entry(&route, &t).is_none());
                let inside = assert_outside_band(&route, &t, &ring, floor, ceiling);
                eprintln!("band {floor:?}..{ceiling:?}: {inside} route points in the footprint");
            }
            Err(e) => prop_assert!(e.is_outcome(), "{e}"),
        }
    }
}

/// `thalweg plan --no-fly` with the canyon zone: a via-point under its floor (inside its
/// footprint, on the canyon floor) is flown, flyable; the same zone from the ground makes it
/// bad input naming the zone.
#[test]
fn a_via_point_under_a_zones_floor_is_flown_and_inside_a_closed_zone_is_refused() {
    let Some(dem) = crate::it::common::dem(TILE) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let [s, n, w, e] = ZONE;
    let zone = |props: &str| {
        format!(
            r#"{{"type":"Feature","properties":{{"name":"TMA"{props}}},"geometry":{{"type":"Polygon","coordinates":[[[{w},{s}],[{e},{s}],[{e},{n}],[{w},{n}],[{w},{s}]]]}}}}"#
        )
    };
    let run = |props: &str| {
        let path = dir.path().join("zone.geojson");
        std::fs::write(&path, zone(props)).unwrap();
        crate::it::common::thalweg()
            .arg("plan")
            .arg(&dem)
            .args([
                "--from",
                &format!("{},{}", FROM.0, FROM.1),
                "--to",
                &format!("{},{}", TO.0, TO.1),
            ])
            // A point of the canyon floor under the zone (on the route of the test above).
            .args(["--via", "34.3096257,-118.1353938"])
            .arg("--no-fly")
            .arg(&path)
            .arg("-o")
            .arg(dir.path().join("r.csv"))
            .output()
            .unwrap()
    };
    let o = run(&format!(r#","floor_m":{FLOOR_MSL}"#));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.lines()
            .any(|l| l.starts_with("note: hybrid-astar:") && l.ends_with("flyable: true")),
        "{err}"
    );
    let o = run("");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("'TMA'"), "{err}");
}
