//! Scenarios, the run matrix and the comparison tables; the three workspace files in
//! `scenarios/` parse and their points lie inside their tiles.

use std::path::PathBuf;

use thalweg::experiment::{
    NamedProblem, Outcome, PairTable, Scenario, Summary, run_matrix, runner::RunError,
};
use thalweg::grid::{Crs, Grid};
use thalweg::plan::{
    Aircraft, Budget, CostWeights, Endpoint, ObjectiveKind, PlanError, Planner, Problem, Route,
    RouteSample, SearchStats, resolve_endpoint,
};
use thalweg::progress::{NoProgress, Progress};
use thalweg::terrain::Terrain;
use thalweg::valley::ValleyMap;

fn scenario_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(name)
}

/// Geographic bounds (south, west, north, east) of the geographic tiles, from PROVENANCE.md.
fn tile_bounds(dem: &str) -> Option<(f64, f64, f64, f64)> {
    match dem {
        "karakoram_baltoro_srtm3.tif" => Some((35.57292, 76.04792, 35.93125, 76.76458)),
        "S05W070.hgt" => Some((-5.0, -70.0, -4.0, -69.0)),
        _ => None,
    }
}

/// Checks every point of a scenario lies inside its tile with a margin of two 3" cells (or
/// two 30 m cells for the projected San Gabriel tile).
fn check_points_in_tile(s: &Scenario) {
    if let Some(thalweg::experiment::CropSpec::BBox {
        south,
        west,
        north,
        east,
    }) = s.workspace.crop
    {
        // The crop box must lie inside the tile too: check its corners like pair points.
        let corners = Scenario {
            pairs: [
                ((south, west), (north, east)),
                ((north, west), (south, east)),
            ]
            .into_iter()
            .map(|(a, b)| thalweg::experiment::PairSpec {
                name: "crop".into(),
                start: thalweg::experiment::LatLon { lat: a.0, lon: a.1 },
                goal: thalweg::experiment::LatLon { lat: b.0, lon: b.1 },
                start_alt_m: None,
                goal_alt_m: None,
            })
            .collect(),
            workspace: thalweg::experiment::WorkspaceSpec {
                crop: None,
                ..s.workspace.clone()
            },
            ..s.clone()
        };
        check_points_in_tile(&corners);
    }
    for p in &s.pairs {
        for q in [&p.start, &p.goal] {
            if let Some((south, west, north, east)) = tile_bounds(&s.workspace.dem) {
                let m = 2.0 / 1200.0;
                assert!(
                    q.lat > south + m && q.lat < north - m && q.lon > west + m && q.lon < east - m,
                    "{}: pair {} point {q:?} outside the tile",
                    s.name,
                    p.name
                );
            } else {
                assert_eq!(s.workspace.dem, "sangabriel_bigtujunga_srtm30m_utm11.tif");
                let (x, y) = Crs::utm(11, true)
                    .unwrap()
                    .from_lonlat(q.lon, q.lat)
                    .unwrap();
                assert!(
                    x > 376_313.655 + 60.0
                        && x < 412_223.655 - 60.0
                        && y > 3_788_627.828 + 60.0
                        && y < 3_807_917.828 - 60.0,
                    "{}: pair {} point {q:?} at ({x:.0}, {y:.0}) outside the tile",
                    s.name,
                    p.name
                );
            }
        }
    }
}

/// When the real tiles and the workspace builder are available, the points must lie on valid
/// terrain of the workspace (not on voids) and make valid problems.
fn check_points_on_terrain(s: &Scenario) {
    let Some(dir) = crate::it::common::data_dir() else {
        return;
    };
    let path = s.dem_path(&dir);
    let dem = match thalweg::dem::open(&path) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("skipping the terrain check of {}: {e}", s.name);
            return;
        }
    };
    // Void check on the raw samples around each point (5 x 5 samples).
    let crs = dem.crs.clone().expect("tiles carry a CRS");
    for p in &s.pairs {
        for q in [&p.start, &p.goal] {
            let (x, y) = if crs.is_geographic() {
                (q.lon, q.lat)
            } else {
                crs.from_lonlat(q.lon, q.lat).unwrap()
            };
            let (c, r) = dem.transform.invert(x, y).unwrap();
            for dr in -2..=2 {
                for dc in -2..=2 {
                    let v = dem
                        .elevation
                        .get(c as isize + dc, r as isize + dr)
                        .copied()
                        .unwrap_or(f32::NAN);
                    assert!(
                        v.is_finite(),
                        "{}: pair {} point {q:?} is next to a void",
                        s.name,
                        p.name
                    );
                }
            }
        }
    }
    let terrain = match Terrain::from_dem(&dem, &s.terrain_params(), &mut NoProgress) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("skipping the workspace check of {}: {e}", s.name);
            return;
        }
    };
    let vm = ValleyMap::from_mask(
        &terrain,
        Grid::new(terrain.width(), terrain.height(), false),
        Grid::new(terrain.width(), terrain.height(), 0.0),
        "none",
    );
    for p in &s.pairs {
        let prob = s.problem(p, &terrain, &vm).unwrap();
        resolve_endpoint(&terrain, &s.aircraft, &prob.start, "start").unwrap();
        resolve_endpoint(&terrain, &s.aircraft, &prob.goal, "goal").unwrap();
    }
}

fn check_workspace(file: &str, pairs: usize, min_km: f64, max_km: f64) -> Scenario {
    let s = Scenario::load(scenario_path(file)).unwrap();
    assert_eq!(s.pairs.len(), pairs, "{file}");
    for p in &s.pairs {
        let d = p.distance_m() / 1000.0;
        assert!(
            (min_km..=max_km).contains(&d),
            "{file}: pair {} is {d:.1} km, expected {min_km}-{max_km} km",
            p.name
        );
    }
    assert!(s.repeats >= 1);
    assert!(s.planners.iter().any(|p| p == "hybrid-astar"));
    check_points_in_tile(&s);
    check_points_on_terrain(&s);
    s
}

#[test]
fn workspace1_high_relief_5km() {
    let s = check_workspace("ws1-sangabriel.toml", 2, 4.0, 6.0);
    assert!(s.workspace.crop.is_some());
}

#[test]
fn workspace2_high_mountains_35_to_55km() {
    check_workspace("ws2-baltoro.toml", 3, 35.0, 55.0);
}

#[test]
fn workspace3_low_relief_60_to_85km() {
    check_workspace("ws3-amazon.toml", 2, 60.0, 85.0);
}

/// Flies a straight line at a constant altitude (highest terrain under it + margin).
struct StraightLine;

impl Planner for StraightLine {
    fn name(&self) -> &'static str {
        "straight"
    }
    fn plan(&self, p: &Problem<'_>, progress: &mut dyn Progress) -> Result<Route, PlanError> {
        // A planner's own phases must not reach the runner's sink (one bar for the matrix).
        progress.start("straight line", 1);
        progress.note("flying straight");
        let t = p.terrain;
        let (ax, ay, _) =
            resolve_endpoint(t, &p.aircraft, &p.start, "start").map_err(PlanError::InvalidStart)?;
        let (bx, by, _) =
            resolve_endpoint(t, &p.aircraft, &p.goal, "goal").map_err(PlanError::InvalidGoal)?;
        let len = (bx - ax).hypot(by - ay);
        let n = ((len / (t.cell_size() / 2.0)).ceil() as usize).max(1);
        let pts: Vec<(f64, f64)> = (0..=n)
            .map(|i| {
                let f = i as f64 / n as f64;
                (ax + f * (bx - ax), ay + f * (by - ay))
            })
            .collect();
        let top = pts
            .iter()
            .map(|&(x, y)| t.elevation_at(x, y).unwrap_or(f64::NEG_INFINITY))
            .fold(f64::NEG_INFINITY, f64::max);
        let z = top + p.aircraft.safety_margin_m + 1.0;
        let heading = (bx - ax).atan2(by - ay);
        let samples = pts
            .iter()
            .enumerate()
            .map(|(i, &(x, y))| {
                let g = t.elevation_at(x, y).unwrap();
                RouteSample {
                    x,
                    y,
                    z,
                    heading,
                    pitch: 0.0,
                    terrain: g,
                    agl: z - g,
                    s: len * i as f64 / n as f64,
                }
            })
            .collect();
        progress.finish();
        Ok(Route {
            planner: self.name().into(),
            samples,
            waypoints: vec![[ax, ay, z], [bx, by, z]],
            stats: SearchStats {
                preprocess_time_s: 0.0,
                ..SearchStats::default()
            },
        })
    }
}

/// Always fails with a "no route" outcome.
struct Hopeless;

impl Planner for Hopeless {
    fn name(&self) -> &'static str {
        "hopeless"
    }
    fn plan(&self, _: &Problem<'_>, _: &mut dyn Progress) -> Result<Route, PlanError> {
        Err(PlanError::NoRoute("the goal is walled off".into()))
    }
}

#[derive(Default)]
struct Counter {
    total: u64,
    done: u64,
    phases: usize,
    notes: Vec<String>,
    cancel: bool,
}

impl Progress for Counter {
    fn start(&mut self, _: &str, total: u64) {
        self.total = total;
        self.phases += 1;
    }
    fn advance(&mut self, n: u64) {
        self.done += n;
    }
    fn note(&mut self, m: &str) {
        self.notes.push(m.to_string());
    }
    fn is_cancelled(&self) -> bool {
        self.cancel
    }
}

fn problem<'a>(t: &'a Terrain, vm: &'a ValleyMap, a: (f64, f64), b: (f64, f64)) -> Problem<'a> {
    Problem {
        terrain: t,
        valleys: vm,
        aircraft: Aircraft::default(),
        start: Endpoint::at(a.0, a.1),
        goal: Endpoint::at(b.0, b.1),
        objective: ObjectiveKind::Default,
        weights: CostWeights::default(),
        budget: Budget::default(),
        seed: 1,
        exposure: None,
    }
}

#[test]
fn runner_runs_the_matrix_and_tables_show_failures() {
    let t = Terrain::from_fn(100, 60, 30.0, "ramp", |x, _| 100.0 + 0.05 * x).unwrap();
    let vm = ValleyMap::from_mask(
        &t,
        Grid::from_fn(100, 60, |_, r| r == 30),
        Grid::new(100, 60, 0.0),
        "test",
    );
    let problems = vec![
        NamedProblem {
            name: "east".into(),
            distance_m: 2400.0,
            problem: problem(&t, &vm, (300.0, 885.0), (2700.0, 885.0)),
        },
        NamedProblem {
            name: "diagonal".into(),
            distance_m: 0.0,
            problem: problem(&t, &vm, (300.0, 300.0), (2700.0, 1500.0)),
        },
    ];
    let planners: Vec<Box<dyn Planner>> = vec![Box::new(StraightLine), Box::new(Hopeless)];
    let mut progress = Counter::default();
    let results = run_matrix(&problems, &planners, 3, &mut progress).unwrap();
    assert_eq!(progress.total, 2 * 2 * 3);
    assert_eq!(progress.done, progress.total);
    assert_eq!(
        progress.phases, 1,
        "planners must not open phases of their own"
    );
    assert!(
        progress
            .notes
            .iter()
            .any(|n| n == "east / straight: flying straight")
    );
    assert!(progress.notes.iter().any(|n| n.contains("walled off")));
    assert_eq!(results.len(), 2);
    let east = &results[0];
    assert_eq!(east.runs[0].runs, 3);
    assert_eq!(east.runs[0].times_s.len(), 3);
    let m = east.runs[0].metrics().unwrap();
    assert!((m.length_m - 2400.0).abs() < 1e-6);
    assert!(m.valley_deviation_m < 16.0, "{}", m.valley_deviation_m);
    assert!(m.flyability.flyable, "{:?}", m.flyability);
    assert_eq!(east.runs[1].runs, 1, "failed planners are not repeated");
    assert!(matches!(
        &east.runs[1].outcome,
        Outcome::Failed { message, is_outcome: true } if message.starts_with("no route:")
    ));

    let table = PairTable::from_result("synthetic", 3, east);
    let md = table.to_markdown();
    for col in [
        "| Method | Average Elevation (m) | Path Length (m) | Valley Point Deviation (m) | Time Cost (s)",
        "Flyable",
        "Min Clearance (m)",
        "Min Turn Radius (m)",
        "Max Climb (°)",
    ] {
        assert!(md.contains(col), "missing {col} in\n{md}");
    }
    assert!(
        md.contains("| hopeless | no route: the goal is walled off |"),
        "{md}"
    );
    assert!(md.contains("| straight | "));
    assert!(md.contains("| 2400 |"), "{md}");

    let csv = table.to_csv();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 3);
    let header: Vec<&str> = lines[0].split(',').collect();
    let row: Vec<&str> = lines[1].split(',').collect();
    assert_eq!(header.len(), row.len());
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    assert_eq!(row[col("method")], "straight");
    assert!((row[col("length_m")].parse::<f64>().unwrap() - 2400.0).abs() < 1e-3);
    assert_eq!(row[col("flyable")], "true");

    let json: serde_json::Value = serde_json::from_str(&table.to_json()).unwrap();
    assert_eq!(json["pair"], "east");
    assert_eq!(json["rows"][0]["method"], "straight");
    assert!(json["rows"][0]["valley_deviation_m"].is_number());
    assert!(json["rows"][1]["length_m"].is_null());
    assert!(
        json["rows"][1]["outcome"]
            .as_str()
            .unwrap()
            .contains("walled off")
    );

    let summary = Summary {
        scenario: "synthetic".into(),
        dem: "memory".into(),
        workspace_cells: (100, 60),
        cell_size_m: 30.0,
        terrain_time_s: 0.0,
        valley_time_s: 0.0,
        matrix_time_s: 0.1,
        tables: results
            .iter()
            .map(|r| PairTable::from_result("synthetic", 3, r))
            .collect(),
    };
    assert_eq!(summary.to_csv().lines().count(), 1 + 4);
    let md = summary.to_markdown();
    assert!(md.contains("synthetic / east") && md.contains("synthetic / diagonal"));
    let v: serde_json::Value = serde_json::from_str(&summary.to_json()).unwrap();
    assert_eq!(v["tables"].as_array().unwrap().len(), 2);

    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("nested/out");
    let files = summary.write_dir(&out).unwrap();
    assert_eq!(files.len(), 3 * 2 + 3);
    for name in [
        "east.md",
        "east.csv",
        "diagonal.json",
        "summary.md",
        "summary.csv",
    ] {
        assert!(out.join(name).is_file(), "{name} missing");
    }
    let back: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("east.json")).unwrap()).unwrap();
    assert_eq!(back["rows"][1]["method"], "hopeless");
}

#[test]
fn runner_stops_when_cancelled_and_rejects_empty_input() {
    let t = Terrain::from_fn(20, 20, 30.0, "flat", |_, _| 100.0).unwrap();
    let vm = ValleyMap::from_mask(&t, Grid::new(20, 20, false), Grid::new(20, 20, 0.0), "none");
    let problems = vec![NamedProblem {
        name: "p".into(),
        distance_m: 0.0,
        problem: problem(&t, &vm, (50.0, 50.0), (500.0, 500.0)),
    }];
    let planners: Vec<Box<dyn Planner>> = vec![Box::new(StraightLine)];
    let mut cancel = Counter {
        cancel: true,
        ..Counter::default()
    };
    assert_eq!(
        run_matrix(&problems, &planners, 2, &mut cancel).unwrap_err(),
        RunError::Cancelled
    );
    assert_eq!(
        run_matrix(&problems, &planners, 0, &mut NoProgress).unwrap_err(),
        RunError::NoRepeats
    );
    assert_eq!(
        run_matrix(&problems, &[], 1, &mut NoProgress).unwrap_err(),
        RunError::NoPlanners
    );
}

#[test]
fn compare_reports_missing_pieces_and_bad_input() {
    let out = crate::it::common::thalweg()
        .args(["--quiet", "compare"])
        .arg(scenario_path("ws1-sangabriel.toml"))
        .args(["--planners", "no-such-planner"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no-such-planner"), "{err}");

    let out = crate::it::common::thalweg()
        .args(["compare", "does-not-exist.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("does-not-exist.toml"));

    let out = crate::it::common::thalweg()
        .arg("compare")
        .arg(scenario_path("ws2-baltoro.toml"))
        .args(["--repeat", "0"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("repeats"));
}

#[test]
fn compare_takes_the_detector_and_warns_without_valleys() {
    if crate::it::common::data_dir().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = crate::it::common::thalweg()
        .arg("compare")
        .arg(scenario_path("ws1-sangabriel.toml"))
        .args([
            "--planners",
            "dijkstra",
            "--repeat",
            "1",
            "--pictures",
            "none",
            "--valleys",
            "curvature",
            "--min-curvature",
            "1",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("found no valleys") && err.contains("--valleys"),
        "{err}"
    );
    let out = crate::it::common::thalweg()
        .arg("compare")
        .arg(scenario_path("ws1-sangabriel.toml"))
        .args(["--combine-weights", "1,2", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--combine-weights"));
}
