//! `thalweg plan`: one route between two lat/lon points, written as GeoJSON, KML, GPX, CSV or a
//! QGroundControl mission (by extension), optionally with pictures.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use thalweg::export::{self, GeoRoute};
use thalweg::metrics;
use thalweg::plan::{Aircraft, Budget, CostWeights, Endpoint, ObjectiveKind, Problem, registry};
use thalweg::progress::Progress;
use thalweg::valley::ValleyParams;

use super::common::{WorkspaceArgs, load_workspace};
use super::{Ctx, EXIT_ERROR, EXIT_NO_ROUTE};

/// Objective names on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Objective {
    /// Additive valley cost with an admissible heuristic.
    Default,
    /// The paper's Eq. 10–18, literally.
    Paper,
}

/// Arguments of `thalweg plan`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub workspace: WorkspaceArgs,
    /// Start as LAT,LON or LAT,LON,ALT (degrees, metres MSL; default altitude terrain + margin).
    #[arg(long, value_name = "LAT,LON[,ALT]", allow_hyphen_values = true)]
    pub from: String,
    /// Goal as LAT,LON or LAT,LON,ALT.
    #[arg(long, value_name = "LAT,LON[,ALT]", allow_hyphen_values = true)]
    pub to: String,
    /// Start heading in degrees: true bearing, clockwise from geographic north (converted to
    /// the workspace grid with the meridian convergence at the start); default free.
    #[arg(long, value_name = "DEG")]
    pub heading: Option<f64>,
    /// Goal heading in degrees: true bearing (as --heading); default free.
    #[arg(long, value_name = "DEG")]
    pub goal_heading: Option<f64>,
    /// Write mission formats (.plan) even when the flyability checker rejects the route
    /// (without it, such a route is refused as a mission: exit code 1).
    #[arg(long)]
    pub allow_unflyable: bool,
    /// Aircraft limits as TOML (see `Aircraft`); defaults otherwise.
    #[arg(long, value_name = "FILE")]
    pub aircraft: Option<PathBuf>,
    /// Objective.
    #[arg(long, value_enum, default_value = "default")]
    pub objective: Objective,
    /// Planner: hybrid-astar, dijkstra, dijkstra-valley, apf, trrt or trrt-shortcut.
    #[arg(long, default_value = "hybrid-astar", value_name = "NAME")]
    pub planner: String,
    /// Planner parameters as TOML (fields of the planner's parameter struct).
    #[arg(long, value_name = "FILE")]
    pub planner_params: Option<PathBuf>,
    /// Hybrid A* suboptimality bound ε ≥ 1 of the first search: route cost ≤ ε × the optimum
    /// of the search graph (guide and 2D inflation are capped at ε; 1 = exact search).
    #[arg(long)]
    pub epsilon: Option<f64>,
    /// Hybrid A* planning quality: fast (first inflated route), balanced (anytime improvement
    /// worth half the first search's work; default) or best (improve down to ε = 1 within the
    /// budget). See docs/OPTIMALITY.md.
    #[arg(long, value_name = "fast|balanced|best")]
    pub quality: Option<String>,
    /// Valley detector for the valley map.
    #[arg(long, value_enum, default_value = "curvature")]
    pub valleys: super::valleys::MethodArg,
    /// Seed for randomised planners (T-RRT, APF escapes).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Node expansion budget.
    #[arg(long, default_value_t = Budget::default().max_expansions)]
    pub max_expansions: usize,
    /// Time budget in seconds.
    #[arg(long, default_value_t = Budget::default().max_time_s)]
    pub max_time: f64,
    /// Output file(s); the format follows the extension: .geojson/.json, .kml, .gpx, .csv,
    /// .plan (QGroundControl). Repeat for several.
    #[arg(short, long = "output", value_name = "FILE", required = true)]
    pub output: Vec<PathBuf>,
    /// Also write pictures: <PREFIX>-map.png, <PREFIX>-3d.png, <PREFIX>-profile.png.
    #[arg(long, value_name = "PREFIX")]
    pub png: Option<PathBuf>,
    /// Also write the pictures as SVG: <PREFIX>-map.svg, <PREFIX>-3d.svg, <PREFIX>-profile.svg.
    #[arg(long, value_name = "PREFIX")]
    pub svg: Option<PathBuf>,
    /// Map and 3D framing: the route with context, or the whole workspace.
    #[arg(long, value_enum, default_value = "route")]
    pub frame: super::pictures::FrameArg,
}

/// Parses `LAT,LON[,ALT]`.
fn parse_point(s: &str, what: &str) -> anyhow::Result<(f64, f64, Option<f64>)> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if !(2..=3).contains(&parts.len()) {
        bail!("--{what} must be LAT,LON or LAT,LON,ALT, got '{s}'");
    }
    let num = |p: &str, name: &str| -> anyhow::Result<f64> {
        let v: f64 = p
            .parse()
            .with_context(|| format!("--{what}: {name} '{p}' is not a number"))?;
        if !v.is_finite() {
            bail!("--{what}: {name} must be finite");
        }
        Ok(v)
    };
    let lat = num(parts[0], "latitude")?;
    let lon = num(parts[1], "longitude")?;
    if !(-90.0..=90.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
        bail!("--{what}: latitude {lat} / longitude {lon} out of range");
    }
    let alt = parts.get(2).map(|p| num(p, "altitude")).transpose()?;
    Ok((lat, lon, alt))
}

/// Runs the command.
pub fn run(args: Args, ctx: Ctx) -> anyhow::Result<ExitCode> {
    let mut bar = super::progress::Bar::new(ctx.progress);
    let aircraft = match &args.aircraft {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read the aircraft file", p.display()))?;
            Aircraft::from_toml(&text).with_context(|| p.display().to_string())?
        }
        None => Aircraft::default(),
    };
    let (lat0, lon0, alt0) = parse_point(&args.from, "from")?;
    let (lat1, lon1, alt1) = parse_point(&args.to, "to")?;
    for h in [args.heading, args.goal_heading].into_iter().flatten() {
        if !h.is_finite() {
            bail!("headings must be finite numbers of degrees");
        }
    }
    let terrain = load_workspace(&args.workspace, &mut bar)?;
    let (x0, y0) = terrain.from_latlon(lat0, lon0).context("--from")?;
    let (x1, y1) = terrain.from_latlon(lat1, lon1).context("--to")?;
    let valley_params = ValleyParams {
        method: args.valleys.method(),
        ..ValleyParams::default()
    };
    let valleys =
        thalweg::valley::detect(&terrain, &valley_params, &mut bar).context("detecting valleys")?;
    let mut table = match &args.planner_params {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read the planner parameters", p.display()))?;
            toml::from_str::<toml::Table>(&text).with_context(|| p.display().to_string())?
        }
        None => toml::Table::new(),
    };
    if let Some(eps) = args.epsilon {
        if args.planner != "hybrid-astar" {
            bail!("--epsilon applies to hybrid-astar only");
        }
        table.insert("epsilon".into(), toml::Value::Float(eps));
    }
    if let Some(q) = &args.quality {
        if args.planner != "hybrid-astar" {
            bail!("--quality applies to hybrid-astar only");
        }
        let Some(quality) = thalweg::plan::hybrid_astar::Quality::from_name(q) else {
            bail!("--quality must be fast, balanced or best, got '{q}'");
        };
        let preset = thalweg::plan::HybridAStar::with_quality(quality);
        let v = toml::Value::try_from(preset.anytime).context("--quality")?;
        table.insert("anytime".into(), v);
        let v = toml::Value::try_from(preset.optimize).context("--quality")?;
        table.insert("optimize".into(), v);
    }
    let planner = registry::by_name(&args.planner, Some(&table))?;
    // Headings are true bearings; the workspace works in grid bearings.
    let start_heading = args
        .heading
        .map(|h| terrain.true_to_grid_bearing(x0, y0, h.to_radians()))
        .transpose()
        .context("--heading")?;
    let goal_heading = args
        .goal_heading
        .map(|h| terrain.true_to_grid_bearing(x1, y1, h.to_radians()))
        .transpose()
        .context("--goal-heading")?;
    let problem = Problem {
        terrain: &terrain,
        valleys: &valleys,
        aircraft,
        start: Endpoint {
            x: x0,
            y: y0,
            z: alt0,
            heading: start_heading,
        },
        goal: Endpoint {
            x: x1,
            y: y1,
            z: alt1,
            heading: goal_heading,
        },
        objective: match args.objective {
            Objective::Default => ObjectiveKind::Default,
            Objective::Paper => ObjectiveKind::Paper,
        },
        weights: CostWeights::default(),
        budget: Budget {
            max_expansions: args.max_expansions,
            max_time_s: args.max_time,
        },
        seed: args.seed,
    };
    let route = match planner.plan(&problem, &mut bar) {
        Ok(r) => r,
        Err(e) => {
            drop(bar);
            eprintln!("{}: {e}", if e.is_outcome() { "no route" } else { "error" });
            return Ok(ExitCode::from(if e.is_outcome() {
                EXIT_NO_ROUTE
            } else {
                EXIT_ERROR
            }));
        }
    };
    let m = metrics::evaluate(&route, &terrain, &valleys, &aircraft);
    let mut geo = GeoRoute::new(&route, &terrain, &valleys, &m)?;
    geo.allow_unflyable = args.allow_unflyable;
    // Refuse a mission for an unflyable route before writing anything.
    for out in &args.output {
        if let Ok(format) = export::Format::from_path(out)
            && let Err(e) = export::check_mission(format, &geo)
        {
            drop(bar);
            eprintln!("no flyable route: {}: {e}", out.display());
            return Ok(ExitCode::from(EXIT_NO_ROUTE));
        }
    }
    for out in &args.output {
        export::write_route(out, &geo)?;
    }
    if args.png.is_some() || args.svg.is_some() {
        let title = format!("{} — {}", terrain.name, route.planner);
        let routes = [(route.planner.as_str(), &route)];
        let mut scene = thalweg::render::Scene::new(&terrain, &routes, (x0, y0), (x1, y1), &title);
        scene.valleys = Some(&valleys);
        scene.safety_margin_m = aircraft.safety_margin_m;
        scene.framing = args.frame.framing();
        super::pictures::write_pictures(&scene, args.png.as_deref(), args.svg.as_deref())?;
    }
    if let Some(q) = route.stats.suboptimality() {
        let lattice = if route.stats.lattice_bound > 0.0 {
            format!(
                "; lattice bound {:.0} (ARA*, explored lattice): <= {:.3} of its optimum",
                route.stats.lattice_bound,
                route.stats.cost / route.stats.lattice_bound
            )
        } else {
            String::new()
        };
        bar.note(&format!(
            "cost {:.0}, bound {:.0} (lower bound on every flyable route): suboptimality <= {q:.3}{lattice}",
            route.stats.cost, route.stats.bound
        ));
    }
    if !m.flyability.flyable {
        bar.note(&format!(
            "the route is not flyable: {}",
            m.flyability.worst_violation.unwrap_or("unknown violation")
        ));
    }
    bar.note(&format!(
        "{}: {:.0} m, avg elevation {:.0} m, valley deviation {:.0} m, {} expansions, {:.3} s (+{:.3} s preprocessing), flyable: {}",
        route.planner,
        m.length_m,
        m.avg_elevation_m,
        m.valley_deviation_m,
        m.expanded_nodes,
        m.plan_time_s,
        m.preprocess_time_s,
        m.flyability.flyable
    ));
    Ok(ExitCode::SUCCESS)
}
