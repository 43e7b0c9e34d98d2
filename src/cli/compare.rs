//! `thalweg compare SCENARIO [--repeat N] [--out DIR] [--planners a,b,c]`: runs every planner
//! on every start–goal pair of a scenario and writes, into DIR, per pair a table
//! (`<pair>.md`, `.csv`, `.json`), each route (`routes/<pair>-<planner>.kml` and `.csv`) and a
//! combined summary (`summary.md`, `summary.csv`, `summary.json`), and per pair the paper's
//! figure set with every planner's route (`figures/<pair>-map`, `-3d`, `-profile`, as `.png`
//! and `.svg` by default; `--pictures` chooses).
//!
//! Two functions connect the command to the planners and the valley detector:
//! [`planners_by_name`] and [`build_valleys`].

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use serde::Deserialize;
use thalweg::dem::{self, OpenOptions};
use thalweg::experiment::{NamedProblem, PairTable, Scenario, Summary, run_matrix};
use thalweg::export::{self, GeoRoute};
use thalweg::plan::Planner;
use thalweg::progress::Progress;
use thalweg::terrain::Terrain;
use thalweg::valley::{Method, PAPER_METHOD, ValleyMap, ValleyParams};

use super::progress::Bar;
use super::{Ctx, EXIT_NO_ROUTE};

/// Arguments of `thalweg compare`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Scenario file (TOML), e.g. scenarios/ws1-sangabriel.toml.
    pub scenario: PathBuf,
    /// Runs per planner and pair (overrides the scenario's `repeats`); times are medians.
    #[arg(long, value_name = "N")]
    pub repeat: Option<usize>,
    /// Output folder (default: compare-<scenario name>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Planners to run, comma-separated (default: the scenario's list).
    #[arg(long, value_delimiter = ',', value_name = "a,b,c")]
    pub planners: Option<Vec<String>>,
    /// Folder with the DEM tiles (default: $THALWEG_DATA, else ../shared/dem).
    #[arg(long, value_name = "DIR")]
    pub data_dir: Option<PathBuf>,
    /// Picture formats per pair (`figures/<pair>-{map,3d,profile}.<ext>`), comma-separated:
    /// png, svg; `none` writes no pictures.
    #[arg(
        long,
        value_delimiter = ',',
        value_name = "png,svg",
        default_value = "png,svg"
    )]
    pub pictures: Vec<String>,
    /// Map and 3D framing of the pictures: the routes with context, or the whole workspace.
    #[arg(long, value_enum, default_value = "route")]
    pub frame: super::pictures::FrameArg,
    /// Vertical unit of the scenario DEM's values, overriding what the file states.
    #[arg(long, value_enum, value_name = "UNIT")]
    pub z_unit: Option<super::common::ZUnitArg>,
    /// Threats for every pair: the exposure term joins the default objective and the tables
    /// get exposure columns (exposed length and fraction, longest exposure).
    #[command(flatten)]
    pub threats: super::viewshed::ThreatArgs,
    /// Never be seen by a threat (hard constraint).
    #[arg(long)]
    pub avoid_detection: bool,
    /// Valley detector, overriding the scenario's `[valley] method` (default: the scenario's,
    /// else the library default; `curvature`, the paper's, under `search.objective = "paper"`).
    #[arg(long, value_enum)]
    pub valleys: Option<super::valleys::MethodArg>,
    /// The detector's parameters (the same flags as `thalweg valleys`), overriding the
    /// scenario's `[valley]` values.
    #[command(flatten)]
    pub detector: super::detector::DetectorArgs,
    /// Objective cost per metre flown while seen, per unit of threat weight.
    #[arg(long, value_name = "W", default_value_t = thalweg::visibility::exposure::DEFAULT_W_EXPOSURE)]
    pub w_exposure: f64,
}

/// The planners to run, by CLI name, with their scenario parameter tables.
pub fn planners_by_name(
    names: &[String],
    params: &BTreeMap<String, toml::Table>,
) -> anyhow::Result<Vec<Box<dyn Planner>>> {
    names
        .iter()
        .map(|n| Ok(thalweg::plan::registry::by_name(n, params.get(n))?))
        .collect()
}

/// The detector parameters of a run: the scenario's `[valley]` table (fields of
/// [`ValleyParams`]; an empty table means the library defaults, except that a scenario with
/// the paper objective and no `method` uses the paper's detector, [`PAPER_METHOD`]), then
/// `method` and the detector flags given on the command line.
pub fn valley_params(
    table: &toml::Table,
    paper_objective: bool,
    method: Option<Method>,
    flags: &super::detector::DetectorArgs,
) -> anyhow::Result<ValleyParams> {
    let mut params = ValleyParams::deserialize(toml::Value::Table(table.clone()))
        .context("scenario [valley] table")?;
    if paper_objective && !table.contains_key("method") {
        params.method = PAPER_METHOD;
    }
    if let Some(m) = method {
        params.method = m;
    }
    flags.apply(&mut params)?;
    params.validate()?;
    Ok(params)
}

/// Builds the valley map of the workspace with `params`, warning (through `progress`) when it
/// holds no valleys, with the remedy.
pub fn build_valleys(
    terrain: &Terrain,
    params: &ValleyParams,
    progress: &mut dyn Progress,
) -> anyhow::Result<ValleyMap> {
    let map = thalweg::valley::detect(terrain, params, progress)?;
    if map.is_empty() {
        progress.note(&format!(
            "warning: the {} detector found no valleys on {}, so valley deviation is infinite \
             and the planners ignore valleys; try another detector (--valleys flow or \
             combined, or `method` in the scenario's [valley] table) or its parameters (e.g. \
             a smaller --min-curvature / [valley.curvature] min_curvature_per_m, a smaller \
             --min-area-km2 / [valley.flow] min_area_km2)",
            params.method.name(),
            terrain.name
        ));
    }
    Ok(map)
}

/// File-name-safe version of a planner name.
fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Runs the command.
pub fn run(args: Args, ctx: Ctx) -> anyhow::Result<ExitCode> {
    let mut scenario = Scenario::load(&args.scenario)?;
    if let Some(n) = args.repeat {
        scenario.repeats = n;
    }
    if let Some(p) = &args.planners {
        scenario.planners = p.iter().map(|s| s.trim().to_string()).collect();
        scenario
            .planner_params
            .retain(|k, _| p.iter().any(|n| n.trim() == k));
    }
    scenario
        .validate()
        .context("after applying the command-line options")?;
    let (want_png, want_svg) = super::pictures::parse_formats(&args.pictures)?;
    // Planners first: a typo should not cost a DEM load.
    let planners = planners_by_name(&scenario.planners, &scenario.planner_params)?;
    let vparams = valley_params(
        &scenario.valley,
        scenario.objective()? == thalweg::plan::ObjectiveKind::Paper,
        args.valleys.map(super::valleys::MethodArg::method),
        &args.detector,
    )?;
    let data_dir = args.data_dir.clone().unwrap_or_else(thalweg::data_dir);
    let dem_path = scenario.dem_path(&data_dir);
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("compare-{}", scenario.name)));
    let mut bar = Bar::new(ctx.progress);

    let t0 = Instant::now();
    let dem = dem::open_with(
        &dem_path,
        &OpenOptions {
            crs: scenario.crs()?,
            z_unit: args.z_unit.map(Into::into),
        },
    )?;
    let terrain = Terrain::from_dem(&dem, &scenario.terrain_params(), &mut bar)
        .with_context(|| format!("{}: building the workspace", dem_path.display()))?;
    drop(dem);
    let terrain_time_s = t0.elapsed().as_secs_f64();

    let t1 = Instant::now();
    let valleys = build_valleys(&terrain, &vparams, &mut bar)?;
    let valley_time_s = t1.elapsed().as_secs_f64();

    let threat_list = args.threats.threats()?;
    if args.avoid_detection && threat_list.is_empty() {
        anyhow::bail!(
            "--avoid-detection needs threats: give --threat LAT,LON[,H[,KM]] or --threats FILE"
        );
    }
    let masking = if threat_list.is_empty() {
        None
    } else {
        let sites = args.threats.sites(&terrain)?;
        Some(thalweg::visibility::Masking::compute(
            &terrain,
            &sites,
            &thalweg::visibility::SweepParams::default(),
            &mut bar,
        )?)
    };
    let exposure = masking.as_ref().map(|m| thalweg::visibility::ExposureTerm {
        masking: m,
        w_exposure: args.w_exposure,
        avoid: args.avoid_detection,
    });
    if let Some(e) = &exposure {
        e.validate().context("--w-exposure")?;
    }

    let problems = scenario
        .pairs
        .iter()
        .map(|pair| {
            Ok(NamedProblem {
                name: pair.name.clone(),
                distance_m: pair.distance_m(),
                problem: {
                    let mut p = scenario.problem(pair, &terrain, &valleys)?;
                    p.exposure = exposure;
                    p
                },
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;

    let t2 = Instant::now();
    let results = run_matrix(&problems, &planners, scenario.repeats, &mut bar)?;
    let matrix_time_s = t2.elapsed().as_secs_f64();

    let mut tables = Vec::with_capacity(results.len());
    let mut every_pair_has_a_route = true;
    let routes_dir = out.join("routes");
    std::fs::create_dir_all(&routes_dir)
        .with_context(|| format!("{}: cannot create", routes_dir.display()))?;
    let figures_dir = out.join("figures");
    if want_png || want_svg {
        std::fs::create_dir_all(&figures_dir)
            .with_context(|| format!("{}: cannot create", figures_dir.display()))?;
    }
    for (r, named) in results.iter().zip(&problems) {
        if want_png || want_svg {
            let routes: Vec<(&str, &thalweg::plan::Route)> = r
                .runs
                .iter()
                .filter_map(|run| run.route().map(|route| (run.planner.as_str(), route)))
                .collect();
            let title = format!("{} — {}", scenario.name, r.pair);
            let p = &named.problem;
            let mut scene = thalweg::render::Scene::new(
                &terrain,
                &routes,
                (p.start.x, p.start.y),
                (p.goal.x, p.goal.y),
                &title,
            );
            scene.valleys = Some(&valleys);
            scene.safety_margin_m = scenario.aircraft.safety_margin_m;
            scene.framing = args.frame.framing();
            let prefix = figures_dir.join(&r.pair);
            super::pictures::write_pictures(
                &scene,
                want_png.then_some(prefix.as_path()),
                want_svg.then_some(prefix.as_path()),
            )?;
        }
        tables.push(PairTable::from_result(&scenario.name, scenario.repeats, r));
        every_pair_has_a_route &= r.runs.iter().any(|p| p.route().is_some());
        for run in &r.runs {
            if let (Some(route), Some(m)) = (run.route(), run.metrics()) {
                let geo = GeoRoute::new(route, &terrain, &valleys, m)?;
                for ext in ["kml", "csv"] {
                    let p = routes_dir.join(format!("{}-{}.{ext}", r.pair, slug(&run.planner)));
                    export::write_route(&p, &geo)?;
                }
            }
        }
    }
    let summary = Summary {
        scenario: scenario.name.clone(),
        dem: scenario.workspace.dem.clone(),
        workspace_cells: (terrain.width(), terrain.height()),
        cell_size_m: terrain.cell_size(),
        terrain_time_s,
        valley_time_s,
        matrix_time_s,
        tables,
    };
    summary
        .write_dir(&out)
        .with_context(|| format!("{}: cannot write the tables", out.display()))?;
    let md = summary.to_markdown();
    print!("{md}");
    println!(
        "Wrote tables, routes{} to {}",
        if want_png || want_svg {
            " and figures"
        } else {
            ""
        },
        out.display()
    );
    Ok(if every_pair_has_a_route {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_NO_ROUTE)
    })
}
