//! The demo: the whole pipeline on the embedded synthetic terrain, no data files needed.
//!
//! Synthetic eroded terrain → valley map → start and goal chosen on the valley network →
//! every planner → comparison table → pictures → exports of every route → summary. Everything
//! lands in one output folder; see [`run_demo`].
//!
//! Start and goal are chosen deterministically from the valley map: the start is the lowest
//! valley point at least [`BORDER_CELLS`] cells inside the border, the goal the valley point of
//! that inner region, no higher than the median valley-point elevation, farthest from it (within
//! 80 % of the shorter side), so the route follows the valley network.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use super::runner::{NamedProblem, PairResult, run_pair};
use super::table::PairTable;
use crate::export::{self, GeoRoute};
use crate::plan::{Aircraft, Budget, CostWeights, Endpoint, ObjectiveKind, Problem, registry};
use crate::progress::Progress;
use crate::render::{self, Scene};
use crate::terrain::Terrain;
use crate::terrain::synthetic::{self, SyntheticParams};
use crate::valley::{self, ValleyMap, ValleyParams};

/// Valley points closer than this many cells to the border are not used as start or goal.
pub const BORDER_CELLS: usize = 12;

/// Errors of the demo.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// A stage failed (message names it).
    #[error("{stage}: {message}")]
    Stage {
        /// The pipeline stage.
        stage: &'static str,
        /// What went wrong.
        message: String,
    },
}

fn stage<E: std::fmt::Display>(stage: &'static str) -> impl Fn(E) -> DemoError {
    move |e| DemoError::Stage {
        stage,
        message: e.to_string(),
    }
}

/// What the demo made, also written as `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct DemoSummary {
    /// Workspace name.
    pub name: String,
    /// Synthetic terrain parameters.
    pub synthetic: SyntheticParams,
    /// Workspace CRS.
    pub crs: String,
    /// Columns and rows.
    pub size: [usize; 2],
    /// Cell size (m).
    pub cell_size_m: f64,
    /// Lowest and highest elevation (m).
    pub elevation_m: [f64; 2],
    /// Valley points found.
    pub valley_points: usize,
    /// Start and goal as `[lat, lon]`.
    pub start_goal_latlon: [[f64; 2]; 2],
    /// Straight-line start–goal distance (m).
    pub distance_m: f64,
    /// Time per stage (s): terrain, valleys, planning matrix, pictures and exports.
    pub times_s: StageTimes,
    /// The comparison table.
    pub table: PairTable,
    /// Files written, relative to the output folder.
    pub files: Vec<String>,
}

/// Wall time of each demo stage (s).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct StageTimes {
    /// Synthetic terrain.
    pub terrain: f64,
    /// Valley map.
    pub valleys: f64,
    /// All planners.
    pub planning: f64,
    /// Pictures and exports.
    pub outputs: f64,
    /// Everything.
    pub total: f64,
}

/// Lowest inner valley point and the inner valley point farthest from it.
pub fn pick_start_goal(terrain: &Terrain, valleys: &ValleyMap) -> Option<((f64, f64), (f64, f64))> {
    let cs = terrain.cell_size();
    let (w, h) = terrain.extent();
    let inset = BORDER_CELLS as f64 * cs;
    let inner: Vec<(f64, f64, f64)> = valleys
        .points()
        .iter()
        .filter(|p| p[0] > inset && p[1] > inset && p[0] < w - inset && p[1] < h - inset)
        .filter_map(|p| terrain.elevation_at(p[0], p[1]).map(|z| (p[0], p[1], z)))
        .collect();
    let start = inner
        .iter()
        .copied()
        .min_by(|a, b| a.2.total_cmp(&b.2).then(a.0.total_cmp(&b.0)))?;
    let reach = 0.8 * w.min(h);
    // Goals low in the valley network (at most the median valley-floor elevation), so the
    // route runs along valleys rather than up to a pass.
    let mut zs: Vec<f64> = inner.iter().map(|p| p.2).collect();
    zs.sort_by(f64::total_cmp);
    let z_median = zs[zs.len() / 2];
    let goal = inner
        .iter()
        .copied()
        .filter(|p| p.2 <= z_median && (p.0 - start.0).hypot(p.1 - start.1) <= reach)
        .max_by(|a, b| {
            let da = (a.0 - start.0).hypot(a.1 - start.1);
            let db = (b.0 - start.0).hypot(b.1 - start.1);
            da.total_cmp(&db).then(b.0.total_cmp(&a.0))
        })?;
    ((goal.0 - start.0).hypot(goal.1 - start.1) > 10.0 * cs)
        .then_some(((start.0, start.1), (goal.0, goal.1)))
}

/// Runs the whole pipeline into `out` (created if missing).
pub fn run_demo(
    out: &Path,
    seed: u64,
    progress: &mut dyn Progress,
) -> Result<DemoSummary, DemoError> {
    let t_all = Instant::now();
    std::fs::create_dir_all(out).map_err(stage("output folder"))?;
    let mut files: Vec<String> = Vec::new();
    let mut times = StageTimes::default();

    let params = SyntheticParams {
        seed,
        ..SyntheticParams::default()
    };
    progress.start("synthetic terrain", 0);
    let t = Instant::now();
    let terrain = synthetic::generate(&params).map_err(stage("synthetic terrain"))?;
    times.terrain = t.elapsed().as_secs_f64();
    progress.finish();

    let t = Instant::now();
    let valleys = valley::detect(&terrain, &ValleyParams::default(), progress)
        .map_err(stage("valley detection"))?;
    times.valleys = t.elapsed().as_secs_f64();

    let (start, goal) = pick_start_goal(&terrain, &valleys).ok_or_else(|| DemoError::Stage {
        stage: "start and goal",
        message: "the synthetic terrain has too few inner valley points".into(),
    })?;
    let aircraft = Aircraft::default();
    let problem = Problem {
        terrain: &terrain,
        valleys: &valleys,
        aircraft,
        start: Endpoint::at(start.0, start.1),
        goal: Endpoint::at(goal.0, goal.1),
        objective: ObjectiveKind::Default,
        weights: CostWeights::default(),
        budget: Budget {
            max_expansions: 2_000_000,
            max_time_s: 20.0,
        },
        seed,
        exposure: None,
    };
    let distance_m = (goal.0 - start.0).hypot(goal.1 - start.1);
    let planners = registry::PLANNERS
        .iter()
        .map(|n| registry::by_name(n, None))
        .collect::<Result<Vec<_>, _>>()
        .map_err(stage("planners"))?;
    let named = NamedProblem {
        name: "valley-crossing".into(),
        distance_m,
        problem: problem.clone(),
    };
    let t = Instant::now();
    let result: PairResult = run_pair(&named, &planners, 1, progress).map_err(stage("planning"))?;
    times.planning = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let relief = crate::terrain::hillshade::shaded_relief(&terrain, 1.5);
    let mut img = render::Image::new(relief.width(), relief.height(), [0, 0, 0]);
    for (i, px) in relief.data().iter().enumerate() {
        let (c, r) = relief.col_row(i);
        img.put(c as i64, r as i64, *px);
    }
    img.save_png(out.join("terrain.png"))
        .map_err(stage("terrain picture"))?;
    files.push("terrain.png".into());
    let table = PairTable::from_result("demo", 1, &result);
    for (name, text) in [
        ("table.md", table.to_markdown()),
        ("table.csv", table.to_csv()),
        ("table.json", table.to_json()),
    ] {
        crate::atomic::write(&out.join(name), text).map_err(stage("writing the table"))?;
        files.push(name.into());
    }
    let routes: Vec<(&str, &crate::plan::Route)> = result
        .runs
        .iter()
        .filter_map(|r| r.route().map(|route| (r.planner.as_str(), route)))
        .collect();
    let title = format!("thalweg demo: synthetic terrain (seed {seed})");
    let mut scene = Scene::new(&terrain, &routes, start, goal, &title);
    scene.valleys = Some(&valleys);
    scene.safety_margin_m = aircraft.safety_margin_m;
    let written = render::save_set(&out.join("demo"), &scene, render::Formats::BOTH)
        .map_err(stage("pictures"))?;
    files.extend(written.iter().map(|p| rel(out, p)));
    std::fs::create_dir_all(out.join("routes")).map_err(stage("routes folder"))?;
    for run in &result.runs {
        let (Some(route), Some(m)) = (run.route(), run.metrics()) else {
            continue;
        };
        let geo = GeoRoute::new(route, &terrain, &valleys, m).map_err(stage("exports"))?;
        let exts: &[&str] = if run.planner == "hybrid-astar" {
            &["geojson", "kml", "gpx", "csv", "plan"]
        } else {
            &["geojson", "kml"]
        };
        for ext in exts {
            let p = out.join("routes").join(format!("{}.{ext}", run.planner));
            export::write_route(&p, &geo).map_err(stage("exports"))?;
            files.push(rel(out, &p));
        }
    }
    let vpath = out.join("valleys.tif");
    let mut score = crate::grid::Grid::new(terrain.width(), terrain.height(), 0.0f32);
    for (v, &m) in score.data_mut().iter_mut().zip(valleys.mask().data()) {
        *v = if m { 1.0 } else { 0.0 };
    }
    crate::dem::write::write_geotiff(
        &vpath,
        &score,
        &terrain.geotransform(),
        Some(terrain.crs()),
        None,
    )
    .map_err(stage("valley raster"))?;
    files.push(rel(out, &vpath));
    let tpath = out.join("terrain.tif");
    crate::dem::write::write_geotiff(
        &tpath,
        terrain.elevation(),
        &terrain.geotransform(),
        Some(terrain.crs()),
        Some(-9999.0),
    )
    .map_err(stage("terrain raster"))?;
    files.push(rel(out, &tpath));
    times.outputs = t.elapsed().as_secs_f64();
    times.total = t_all.elapsed().as_secs_f64();

    let sl = terrain
        .to_latlon(start.0, start.1)
        .map_err(stage("lat/lon"))?;
    let gl = terrain
        .to_latlon(goal.0, goal.1)
        .map_err(stage("lat/lon"))?;
    let (lo, hi) = terrain.elevation_range();
    files.push("summary.json".into());
    let summary = DemoSummary {
        name: terrain.name.clone(),
        synthetic: params,
        crs: terrain.crs().to_string(),
        size: [terrain.width(), terrain.height()],
        cell_size_m: terrain.cell_size(),
        elevation_m: [lo, hi],
        valley_points: valleys.len(),
        start_goal_latlon: [[sl.0, sl.1], [gl.0, gl.1]],
        distance_m,
        times_s: times,
        table,
        files,
    };
    let json = serde_json::to_string_pretty(&summary).map_err(stage("summary"))?;
    crate::atomic::write(&out.join("summary.json"), json + "\n").map_err(stage("summary"))?;
    Ok(summary)
}

fn rel(base: &Path, p: &Path) -> String {
    p.strip_prefix(base)
        .map(PathBuf::from)
        .unwrap_or_else(|_| p.to_path_buf())
        .display()
        .to_string()
}
