//! Missions: waypoint reduction with guarantees (checked by re-expanding the mission with the
//! fly-by simulator and measuring the flown path independently), and the `.waypoints` file
//! parsed back by the crate's reader and by pymavlink's `mavwp` (a real MAVLink mission reader).

use std::path::Path;

use proptest::prelude::*;
use thalweg::export::{self, GeoRoute, waypoints};
use thalweg::metrics;
use thalweg::mission::{self, ReduceParams};
use thalweg::plan::{Aircraft, Problem, Route, RouteSample, SearchStats};
use thalweg::progress::NoProgress;
use thalweg::terrain::Terrain;
use thalweg::terrain::synthetic::{self, SyntheticParams};
use thalweg::valley::{self, ValleyParams};

/// Dense samples of a horizontal path given as (x, y) at ~`step` spacing, altitudes from `z(s)`.
fn route_from_xy(xy: &[(f64, f64)], terrain: &Terrain, z: impl Fn(f64, f64) -> f64) -> Route {
    let mut samples: Vec<RouteSample> = Vec::with_capacity(xy.len());
    let mut s = 0.0;
    for (i, &(x, y)) in xy.iter().enumerate() {
        if i > 0 {
            s += (x - xy[i - 1].0).hypot(y - xy[i - 1].1);
        }
        let g = terrain.elevation_at(x, y).unwrap();
        let zz = z(s, g);
        samples.push(RouteSample {
            x,
            y,
            z: zz,
            heading: 0.0,
            pitch: 0.0,
            terrain: g,
            agl: zz - g,
            s,
        });
    }
    Route {
        planner: "test".into(),
        waypoints: vec![[xy[0].0, xy[0].1, samples[0].z], {
            let l = samples.last().unwrap();
            [l.x, l.y, l.z]
        }],
        samples,
        stats: SearchStats::default(),
    }
}

/// A horizontal path of straight pieces and arcs of radius at least `r_min`, from `(x0, y0)`
/// heading `h0` (compass radians), sampled every `step` metres.
fn dubins_like(
    x0: f64,
    y0: f64,
    h0: f64,
    pieces: &[(f64, f64)],
    r_min: f64,
    step: f64,
) -> Vec<(f64, f64)> {
    let (mut x, mut y, mut h) = (x0, y0, h0);
    let mut out = vec![(x, y)];
    for &(len, curv) in pieces {
        // curv in [-1, 1] scales the curvature 1 / r_min.
        let k = curv / r_min;
        let n = (len / step).ceil().max(1.0) as usize;
        let ds = len / n as f64;
        for _ in 0..n {
            if k.abs() < 1e-12 {
                x += ds * h.sin();
                y += ds * h.cos();
            } else {
                let dh = k * ds;
                // exact arc step (compass heading: clockwise positive for k > 0)
                let r = 1.0 / k;
                x += r * (h.cos() - (h + dh).cos());
                y += r * ((h + dh).sin() - h.sin());
                h += dh;
            }
            out.push((x, y));
        }
    }
    out
}

/// Independent check of a mission against the planned route: re-expand, then brute-force
/// nearest distances (horizontal and vertical at the nearest point) and terrain clearance.
fn independent_check(route: &Route, m: &mission::Mission, t: &Terrain, a: &Aircraft, tol: f64) {
    let flown = mission::simulate(&m.waypoints, a.turn_radius_m(), 2.0).expect("the mission flies");
    let seg = |p: (f64, f64), q: &RouteSample, r: &RouteSample| {
        let (dx, dy) = (r.x - q.x, r.y - q.y);
        let l2 = dx * dx + dy * dy;
        let u = if l2 > 0.0 {
            (((p.0 - q.x) * dx + (p.1 - q.y) * dy) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (nx, ny) = (q.x + u * dx, q.y + u * dy);
        ((p.0 - nx).hypot(p.1 - ny), q.z + u * (r.z - q.z))
    };
    for p in &flown.points {
        // Nearest planned point among those a similar distance along (routes may cross
        // themselves at other altitudes).
        let (d, zp) = route
            .samples
            .windows(2)
            .filter(|w| (w[0].s - p.s).abs() <= 0.1 * p.s + 200.0)
            .map(|w| seg((p.x, p.y), &w[0], &w[1]))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap();
        assert!(
            d <= tol + 0.05,
            "flown point {:.1} m from the route (tolerance {tol})",
            d
        );
        assert!(
            (p.z - zp).abs() <= tol + 0.5,
            "flown altitude {:.1} m off (tolerance {tol})",
            p.z - zp
        );
        let g = t.elevation_at(p.x, p.y).expect("on the map");
        assert!(
            p.z - g >= a.safety_margin_m - 0.5,
            "clearance {:.2} m",
            p.z - g
        );
    }
    // The whole planned route is covered.
    for q in &route.samples {
        let d = flown
            .points
            .iter()
            .map(|p| (p.x - q.x).hypot(p.y - q.y))
            .fold(f64::INFINITY, f64::min);
        assert!(
            d <= tol + 2.0,
            "planned sample {:.1} m from the flown path",
            d
        );
    }
    // Climb limits between passages.
    for (i, pitch) in flown.segment_pitch(&m.waypoints).iter().enumerate() {
        assert!(
            pitch.to_degrees() <= a.max_climb_deg + 0.05,
            "leg {i} climbs {:.2}°",
            pitch.to_degrees()
        );
        assert!(
            -pitch.to_degrees() <= a.max_dive_deg + 0.05,
            "leg {i} dives {:.2}°",
            -pitch.to_degrees()
        );
    }
}

#[test]
fn circle_at_the_minimum_radius_is_followed_exactly_by_circumscribed_corners() {
    let t = Terrain::from_fn(200, 200, 20.0, "flat", |_, _| 100.0).unwrap();
    let a = Aircraft::default();
    // Straight, three-quarter turn at exactly R, straight.
    let xy = dubins_like(
        1000.0,
        1000.0,
        0.0,
        &[(800.0, 0.0), (120.0 * 4.7, 1.0), (900.0, 0.0)],
        120.0,
        4.0,
    );
    let route = route_from_xy(&xy, &t, |_, g| g + 80.0);
    let p = ReduceParams::for_aircraft(&a);
    let m = mission::reduce(&route, &t, &a, &p).expect("reducible");
    assert!(m.waypoints.len() <= 8, "{} waypoints", m.waypoints.len());
    assert!(m.report.max_horizontal_deviation_m <= 5.0, "{:?}", m.report);
    independent_check(&route, &m, &t, &a, p.tolerance_m);
}

#[test]
fn bad_parameters_and_caps_are_reported() {
    let t = Terrain::from_fn(100, 100, 20.0, "flat", |_, _| 100.0).unwrap();
    let a = Aircraft::default();
    let xy = dubins_like(
        300.0,
        300.0,
        0.3,
        &[(300.0, 0.0), (400.0, 0.8), (300.0, -0.7), (200.0, 0.0)],
        120.0,
        5.0,
    );
    let route = route_from_xy(&xy, &t, |_, g| g + 60.0);
    let mut p = ReduceParams::for_aircraft(&a);
    p.max_waypoints = 2;
    let e = mission::reduce(&route, &t, &a, &p).unwrap_err().to_string();
    assert!(e.contains("needs") && e.contains("cap of 2"), "{e}");
    p.max_waypoints = 500;
    p.tolerance_m = f64::NAN;
    assert!(
        mission::reduce(&route, &t, &a, &p)
            .unwrap_err()
            .to_string()
            .contains("tolerance")
    );
    // A right-angle corner cannot be flown within 1 m by fly-by turns at 120 m.
    let corner = route_from_xy(
        &[(300.0, 300.0), (600.0, 300.0), (600.0, 600.0)],
        &t,
        |_, g| g + 60.0,
    );
    p.tolerance_m = 1.0;
    let e = mission::reduce(&corner, &t, &a, &p)
        .unwrap_err()
        .to_string();
    assert!(e.contains("cannot be flown"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: super::common::proptest_cases(24), ..ProptestConfig::default() })]

    /// Random flyable routes (straights and arcs of radius ≥ R over rolling terrain, altitude
    /// a smooth climb/descent above the margin): the reduced mission, re-expanded, stays within
    /// the tolerance and the clearance, and uses far fewer waypoints than samples.
    #[test]
    fn reduced_missions_stay_within_tolerance_and_clearance(
        pieces in prop::collection::vec((100.0f64..900.0, -1.0f64..1.0), 2..7),
        h0 in 0.0f64..std::f64::consts::TAU,
        tol in 8.0f64..40.0,
        amp in 0.0f64..40.0,
        climb in -0.05f64..0.08,
    ) {
        let t = Terrain::from_fn(400, 400, 25.0, "rolling", |x, y| {
            200.0 + amp * ((x / 700.0).sin() + (y / 900.0).cos())
        }).unwrap();
        let a = Aircraft::default();
        let xy = dubins_like(5000.0, 5000.0, h0, &pieces, 125.0, 6.0);
        prop_assume!(xy.iter().all(|p| t.contains(p.0, p.1) && t.contains(p.0 + 200.0, p.1 + 200.0) && t.contains(p.0 - 200.0, p.1 - 200.0)));
        // Altitude: at least terrain + margin + 10, plus a gentle ramp.
        let route = route_from_xy(&xy, &t, |s, g| (g + 60.0).max(300.0 + climb * s.min(2000.0) + amp * 2.5));
        let mut p = ReduceParams::for_aircraft(&a);
        p.tolerance_m = tol;
        match mission::reduce(&route, &t, &a, &p) {
            Ok(m) => {
                independent_check(&route, &m, &t, &a, tol);
                prop_assert!(m.waypoints.len() < route.samples.len() / 3 + 3, "{} of {}", m.waypoints.len(), route.samples.len());
            }
            Err(e) => {
                // Only the profile may be unflyable as a plain climb (our random altitude is
                // not limited to the climb angle); the horizontal part is always reducible.
                let msg = e.to_string();
                prop_assert!(msg.contains("steeper") || msg.contains("h_max") || msg.contains("altitude"), "{msg}");
            }
        }
    }
}

fn synthetic_route() -> (Terrain, thalweg::valley::ValleyMap, Route, Aircraft) {
    let terrain = synthetic::generate(&SyntheticParams {
        width: 128,
        height: 128,
        ..SyntheticParams::default()
    })
    .unwrap();
    // The curvature detector (the default until issue 13 item 6): with the combined default
    // this route is not reducible to fly-by waypoints (docs/MISSIONS.md, "Not done").
    let vp = ValleyParams {
        method: valley::Method::Curvature,
        ..ValleyParams::default()
    };
    let valleys = valley::detect(&terrain, &vp, &mut NoProgress).unwrap();
    let (s, g) = thalweg::experiment::demo::pick_start_goal(&terrain, &valleys).unwrap();
    let aircraft = Aircraft::default();
    let route = {
        let problem = Problem::new(&terrain, &valleys, s, g);
        // The search without the anytime optimiser: the reducer does not yet find a mission
        // for every optimised route (docs/MISSIONS.md, "Not done").
        let planner =
            thalweg::plan::HybridAStar::with_quality(thalweg::plan::hybrid_astar::Quality::Fast);
        thalweg::plan::Planner::plan(&planner, &problem, &mut NoProgress).unwrap()
    };
    (terrain, valleys, route, aircraft)
}

#[test]
fn planned_route_reduces_and_writes_a_waypoints_file_that_reads_back() {
    let (t, vm, route, a) = synthetic_route();
    let m = metrics::evaluate(&route, &t, &vm, &a);
    assert!(m.flyability.flyable);
    let p = ReduceParams::for_aircraft(&a);
    let mis = mission::reduce(&route, &t, &a, &p).expect("a flyable route reduces");
    independent_check(&route, &mis, &t, &a, p.tolerance_m);
    assert!(
        mis.waypoints.len() * 4 < route.samples.len(),
        "{} waypoints, {} samples",
        mis.waypoints.len(),
        route.samples.len()
    );
    let mut geo = GeoRoute::new(&route, &t, &vm, &m).unwrap();
    mission::apply_to_geo(&mut geo, &mis, &t).unwrap();
    let text = waypoints::to_string(&geo, waypoints::AltitudeFrame::Amsl).unwrap();
    let items = waypoints::parse(&text).unwrap();
    assert_eq!(items.len(), mis.waypoints.len() + 1);
    assert_eq!(items[0].current, 1);
    assert_eq!(items[1].command, waypoints::MAV_CMD_NAV_TAKEOFF);
    for (it, w) in items[1..].iter().zip(&mis.waypoints) {
        let (lat, lon) = t.to_latlon(w[0], w[1]).unwrap();
        assert!((it.lat_deg - lat).abs() < 1e-7 && (it.lon_deg - lon).abs() < 1e-7);
        assert!((it.alt_m - w[2]).abs() < 1e-3);
        assert_eq!(it.frame, waypoints::MAV_FRAME_GLOBAL);
    }
    let rel =
        waypoints::parse(&waypoints::to_string(&geo, waypoints::AltitudeFrame::Terrain).unwrap())
            .unwrap();
    for (it, w) in rel[1..].iter().zip(&mis.waypoints) {
        let g = t.elevation_at(w[0], w[1]).unwrap();
        assert!((it.alt_m - (w[2] - g)).abs() < 1e-3);
        assert_eq!(it.frame, waypoints::MAV_FRAME_GLOBAL_TERRAIN_ALT);
    }
    assert!(waypoints::parse("QGC WPL 100\n").is_err());
    assert!(
        waypoints::parse("QGC WPL 110\n0 1 0 16\n")
            .unwrap_err()
            .to_string()
            .contains("line 2")
    );

    // The QGC plan carries the same reduced waypoints.
    let plan: serde_json::Value = serde_json::from_str(&export::qgc::to_string(&geo)).unwrap();
    assert_eq!(
        plan["mission"]["items"].as_array().unwrap().len(),
        mis.waypoints.len()
    );

    // pymavlink's mavwp as an oracle.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.waypoints");
    export::write_route(&path, &geo).unwrap();
    if let Some(out) = mavwp_dump(&path) {
        let rows: Vec<Vec<f64>> = out
            .lines()
            .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), items.len(), "{out}");
        for (r, it) in rows.iter().zip(&items) {
            assert_eq!(r[0] as u32, it.seq);
            assert_eq!(r[1] as u32, it.frame);
            assert_eq!(r[2] as u32, it.command);
            assert!((r[3] - it.lat_deg).abs() < 1e-6 && (r[4] - it.lon_deg).abs() < 1e-6);
            assert!((r[5] - it.alt_m).abs() < 1e-2);
        }
    }
}

/// `seq frame command lat lon alt` per item as pymavlink reads the file; `None` (with the reason
/// printed) when python3 or pymavlink is missing outside CI.
fn mavwp_dump(path: &Path) -> Option<String> {
    let script = "import sys\nfrom pymavlink import mavwp\nl = mavwp.MAVWPLoader()\nn = l.load(sys.argv[1])\nfor i in range(n):\n    w = l.wp(i)\n    print(w.seq, w.frame, w.command, w.x, w.y, w.z)\n";
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(path)
        .output();
    let ci = std::env::var("CI").is_ok_and(|v| v == "true");
    match out {
        Ok(o) if o.status.success() => Some(String::from_utf8(o.stdout).unwrap()),
        Ok(o) => {
            let err = String::from_utf8_lossy(&o.stderr).to_string();
            if err.contains("No module named") && !ci {
                eprintln!("skipping the pymavlink oracle: {err}");
                return None;
            }
            panic!("pymavlink could not read the mission: {err}");
        }
        Err(e) => {
            assert!(
                !ci,
                "python3 is needed for the pymavlink oracle under CI: {e}"
            );
            eprintln!("skipping the pymavlink oracle: python3: {e}");
            None
        }
    }
}

#[test]
fn plan_cli_writes_a_reduced_mission() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.waypoints");
    let plan = dir.path().join("r.plan");
    let dem = thalweg::data_dir().join("sangabriel_bigtujunga_srtm30m_utm11.tif");
    if crate::it::common::dem("sangabriel_bigtujunga_srtm30m_utm11.tif").is_none() {
        return;
    }
    let o = crate::it::common::thalweg()
        .args(["plan"])
        .arg(&dem)
        .args([
            "--from",
            "34.30642,-118.16110",
            "--to",
            "34.30745,-118.10863",
            "--waypoint-tolerance",
            "20",
            // The route of the curvature detector (the default until issue 13 item 6); the
            // combined default's route here has overlapping fly-by turns (not reducible).
            "--valleys",
            "curvature",
            "-o",
        ])
        .arg(&out)
        .arg("-o")
        .arg(&plan)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("mission:") && err.contains("waypoints"),
        "{err}"
    );
    let items = waypoints::parse(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert!(
        items.len() >= 3 && items.len() < 100,
        "{} items",
        items.len()
    );
    // The cap is honoured or the run says how many are needed (exit 2).
    let o = crate::it::common::thalweg()
        .args(["plan"])
        .arg(&dem)
        .args([
            "--from",
            "34.30642,-118.16110",
            "--to",
            "34.30745,-118.10863",
            "--max-waypoints",
            "2",
            "--valleys",
            "curvature",
            "-o",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("needs") && err.contains("--max-waypoints"),
        "{err}"
    );
}

/// Regression (proptest, issue 12): a near-360° loop (an 859 m arc at 0.92 / 125 m curvature)
/// between straights, tolerance 38.5 m, must reduce and keep every guarantee.
#[test]
fn near_full_loop_reduces() {
    let t = Terrain::from_fn(400, 400, 25.0, "rolling", |_, _| 200.0).unwrap();
    let a = Aircraft::default();
    let xy = dubins_like(
        5000.0,
        5000.0,
        0.0,
        &[(583.08, 0.0), (859.12, -0.92), (100.0, 0.0)],
        125.0,
        6.0,
    );
    let route = route_from_xy(&xy, &t, |_, g| (g + 60.0).max(300.0));
    let mut p = ReduceParams::for_aircraft(&a);
    p.tolerance_m = 38.5;
    let m = mission::reduce(&route, &t, &a, &p).expect("the loop reduces");
    independent_check(&route, &m, &t, &a, p.tolerance_m);
    assert!(m.waypoints.len() < 12, "{} waypoints", m.waypoints.len());
}

/// Plans `from` → `to` on `dem` into `out` and returns the "mission:" note, which must say the
/// waypoints were reduced.
fn reduced_mission_line(
    dem: &std::path::Path,
    from: &str,
    to: &str,
    out: &std::path::Path,
) -> String {
    reduced_mission_line_with(dem, from, to, &[], out)
}

/// [`reduced_mission_line`] with more arguments for `plan`.
fn reduced_mission_line_with(
    dem: &std::path::Path,
    from: &str,
    to: &str,
    extra: &[&str],
    out: &std::path::Path,
) -> String {
    let o = crate::it::common::thalweg()
        .args(["plan"])
        .arg(dem)
        .args(["--from", from, "--to", to])
        .args(extra)
        .arg("-o")
        .arg(out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("not reduced"), "{err}");
    err.lines()
        .find(|l| l.contains("note: mission:"))
        .unwrap_or_else(|| panic!("no mission line: {err}"))
        .to_string()
}

/// The number after "min clearance " in a mission note.
fn min_clearance(line: &str) -> f64 {
    line.split("min clearance ")
        .nth(1)
        .and_then(|t| t.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no clearance: {line}"))
}

/// The number just before `key` in a "mission:" note: "within H m horizontally and V m
/// vertically of the route (tolerance 25 m)".
fn number_before(line: &str, key: &str) -> f64 {
    let head = &line[..line.find(key).unwrap_or_else(|| panic!("{key}: {line}"))];
    head.split_whitespace()
        .rev()
        .nth(1)
        .unwrap()
        .parse()
        .unwrap()
}

/// Regression (issue 12, session 7): on the Baltoro trunk pair (SRTM3, 42 km) the planned
/// profile climbs at the climb limit after level stretches and by more than h_max between the
/// lattice's corners; the reducer used to give up ("the altitude cannot follow the planned
/// profile") and keep the planner's 343 waypoints. It must now reduce, with its guarantee (the
/// mission it returns passed `mission::verify`: within the tolerance both ways, clearance on
/// the source DEM, climb/dive limits), and read back.
#[test]
fn baltoro_trunk_pair_reduces() {
    let Some(dem) = crate::it::common::dem("karakoram_baltoro_srtm3.tif") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("b.waypoints");
    let line = reduced_mission_line(&dem, "35.6575,76.09333", "35.73833,76.51917", &out);
    let num_before = |key: &str| number_before(&line, key);
    assert!(num_before("horizontally") <= 25.0, "{line}");
    assert!(num_before("vertically") <= 25.0, "{line}");
    let items = waypoints::parse(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert!(
        items.len() >= 10 && items.len() < 250,
        "{} items: {line}",
        items.len()
    );
    // With a 25 m climb allowance: never more than the tolerance below the profile, at most
    // tolerance + allowance above it, and fewer waypoints (the profile's dips are bridged).
    let run = |extra: &[&str]| {
        crate::it::common::thalweg()
            .args(["plan"])
            .arg(&dem)
            .args(["--from", "35.6575,76.09333", "--to", "35.73833,76.51917"])
            .args(extra)
            .arg("-o")
            .arg(&out)
            .output()
            .unwrap()
    };
    let o = run(&["--waypoint-climb-allowance", "25"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let line = err
        .lines()
        .find(|l| l.contains("note: mission:"))
        .unwrap_or_else(|| panic!("no mission line: {err}"));
    let num_after = |key: &str| -> f64 {
        let tail = &line[line.find(key).unwrap_or_else(|| panic!("{key}: {line}")) + key.len()..];
        tail.split_whitespace().next().unwrap().parse().unwrap()
    };
    assert!(num_after("altitude ") <= 25.0 + 1e-6, "{line}");
    assert!(num_after("below to ") <= 50.0 + 1e-6, "{line}");
    let fewer = waypoints::parse(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert!(
        fewer.len() < items.len(),
        "{} vs {}: {line}",
        fewer.len(),
        items.len()
    );
    // A negative allowance is bad input when a mission is asked for.
    let o = run(&["--waypoint-climb-allowance", "-1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("climb allowance"), "{err}");
}

/// Regression (session 10, the finer altitude guide): the Baltoro trunk and godwin-austen
/// routes climb for 680–750 m at exactly the climb limit along terrain at the safety margin;
/// the flown path cuts the route's bends there, so it must climb steeper than the limit to
/// keep up, falls behind, and at the top every piece is below the margin. The backtracking,
/// one sample at a time, spent itself on the last corner; the construction at 25 m failed and
/// the retries went to 15 m (trunk: 161 waypoints) and 9 m (godwin-austen: 232). With the
/// halving backtracking both reduce at 25 m (131, 167), within the 20 m counts (145, 176).
#[test]
fn karakoram_pairs_reduce_at_the_default_tolerance() {
    let Some(dem) = crate::it::common::dem("karakoram_baltoro_srtm3.tif") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("k.waypoints");
    // The finer guide is a planner option (docs/DECISIONS.md, session 10).
    let params = dir.path().join("guide.toml");
    std::fs::write(&params, "[guide]\nblock_m = 200.0\nreach = 1.1\n").unwrap();
    let params = params.display().to_string();
    for (from, to, most) in [
        ("35.65750,76.09333", "35.73833,76.51917", 145),
        ("35.67417,76.12667", "35.84583,76.51083", 176),
    ] {
        let line = reduced_mission_line_with(&dem, from, to, &["--planner-params", &params], &out);
        assert!(number_before(&line, "horizontally") <= 25.0, "{line}");
        let v = number_before(&line, "vertically");
        assert!(v <= 25.0, "{line}");
        // Constructed at 25 m: a mission constructed at 22.5 m stays within 22.5 m.
        assert!(v > 23.0, "not constructed at 25 m: {line}");
        let n: usize = line
            .split("mission: ")
            .nth(1)
            .and_then(|t| t.split_whitespace().next())
            .and_then(|t| t.parse().ok())
            .unwrap_or_else(|| panic!("no count: {line}"));
        assert!(n <= most, "{from} → {to}: {line}");
    }
}

/// ws2 across-the-divide (Karakoram SRTM3, 57 km): the route ends with a 15° dive at the dive
/// limit onto the goal through a 77° turn at R 82 m before it. The reducer gave up there until
/// session 8: the last tangent line met the goal's behind the previous turn ("turns overlap"),
/// the dog-leg to the goal was only tried for lines meeting beyond it, and the dog-leg corner's
/// reachability of the goal was measured from the goal itself (0 m left to dive the 12 m the
/// corner sat above the profile). It must now reduce within the default tolerance.
#[test]
fn across_the_divide_pair_reduces() {
    let Some(dem) = crate::it::common::dem("karakoram_baltoro_srtm3.tif") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a.waypoints");
    let line = reduced_mission_line(&dem, "35.71250,76.20833", "35.86917,76.74917", &out);
    let num_before = |key: &str| number_before(&line, key);
    assert!(num_before("horizontally") <= 25.0, "{line}");
    assert!(num_before("vertically") <= 25.0, "{line}");
    assert!(min_clearance(&line) >= 49.5, "{line}");
    let items = waypoints::parse(&std::fs::read_to_string(&out).unwrap()).unwrap();
    // The planner's own waypoints are 460; the reduced mission about 190.
    assert!(
        items.len() >= 10 && items.len() < 300,
        "{} items: {line}",
        items.len()
    );
}

/// Regression (issue 12, session 10): ws1 upper-canyon with three threats (SRTM 30 m, 5.2 km).
/// The masked route ends in a 38° left turn at exactly R into the goal, after a crest 130 m
/// before it and a 20 m descent. From any state on that arc no fly-by turn reaches the goal
/// (the goal lies inside every later turn's circle); from the straight before it, one turn
/// does, once a turn-free waypoint on the straight ends the vertical segment at the crest.
/// The greedy took a corner on the arc instead and its backtracking spent itself there: the
/// reducer gave up at every tolerance ("turns overlap on the leg … after 5171 m") and kept the
/// planner's 117 waypoints. It must reduce at the default tolerance, with its guarantee (the
/// mission passed `mission::verify`), and read back.
#[test]
fn upper_canyon_with_threats_reduces_into_the_tight_last_turn() {
    let Some(dem) = crate::it::common::dem("sangabriel_bigtujunga_srtm30m_utm11.tif") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.waypoints");
    let line = reduced_mission_line_with(
        &dem,
        "34.30642,-118.16110",
        "34.30745,-118.10863",
        &[
            "--threat",
            "34.3007,-118.1415",
            "--threat",
            "34.3144,-118.1990",
            "--threat",
            "34.2873,-118.2586",
        ],
        &out,
    );
    assert!(line.contains("tolerance 25 m"), "{line}");
    assert!(number_before(&line, "horizontally") <= 25.0, "{line}");
    assert!(number_before(&line, "vertically") <= 25.0, "{line}");
    assert!(min_clearance(&line) >= 49.5, "{line}");
    let items = waypoints::parse(&std::fs::read_to_string(&out).unwrap()).unwrap();
    // The planner's own waypoints are 117; the reduced mission about 25.
    assert!(
        items.len() >= 5 && items.len() < 60,
        "{} items: {line}",
        items.len()
    );
}

/// The random-route property test above drew this route in session 10's CI (two long
/// straights, then two arcs near R turning about 190° and 230°, tolerance 32.8 m; the same on
/// the session's first commit). The construction's mission was within 25 m of the route, but
/// `verify` anchored the waypoint at the start of the first loop to the route's nearest sample,
/// the goal on the second loop, and measured the loops against the goal ("flown path 295 m from
/// the planned route"): every tolerance of the ladder was refused and the run kept the planner's
/// waypoints. The anchor is now taken in the first stretch of the route that comes within the
/// tolerance of the waypoint's passage. It must reduce, and pass the independent check.
#[test]
fn a_route_ending_in_two_loops_at_r_reduces() {
    let t = Terrain::from_fn(400, 400, 25.0, "flat", |_, _| 200.0).unwrap();
    let a = Aircraft::default();
    let pieces = [
        (812.6100598507649, -0.015533793338805939),
        (678.1182928836859, 0.0),
        (457.75289763977605, 0.8938298590466215),
        (583.3101487748193, 0.8615924162577377),
    ];
    let tol = 32.8191305362132;
    let xy = dubins_like(5000.0, 5000.0, 0.0, &pieces, 125.0, 6.0);
    let route = route_from_xy(&xy, &t, |_, g| (g + 60.0).max(300.0));
    let mut p = ReduceParams::for_aircraft(&a);
    p.tolerance_m = tol;
    let m = mission::reduce(&route, &t, &a, &p).expect("the two loops reduce");
    independent_check(&route, &m, &t, &a, tol);
    // Two straights and 417° of turn at about 1.15 R: corners of at most 120°, a few more.
    assert!(m.waypoints.len() <= 9, "{} waypoints", m.waypoints.len());
    assert!(m.report.max_horizontal_deviation_m <= tol, "{:?}", m.report);
}
