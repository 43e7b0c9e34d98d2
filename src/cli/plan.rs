//! `thalweg plan`: one route between two lat/lon points, written as GeoJSON.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use thalweg::grid::Grid;
use thalweg::metrics;
use thalweg::plan::{
    Aircraft, Budget, CostWeights, Endpoint, HybridAStar, ObjectiveKind, Planner, Problem,
};
use thalweg::progress::Progress;
use thalweg::terrain::Terrain;
use thalweg::valley::ValleyMap;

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

/// Planner names on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlannerName {
    /// Hybrid A* with valley costs.
    HybridAstar,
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
    /// Start heading in degrees (compass; default free).
    #[arg(long, value_name = "DEG")]
    pub heading: Option<f64>,
    /// Goal heading in degrees (compass; default free).
    #[arg(long, value_name = "DEG")]
    pub goal_heading: Option<f64>,
    /// Aircraft limits as TOML (see `Aircraft`); defaults otherwise.
    #[arg(long, value_name = "FILE")]
    pub aircraft: Option<PathBuf>,
    /// Objective.
    #[arg(long, value_enum, default_value = "default")]
    pub objective: Objective,
    /// Planner.
    #[arg(long, value_enum, default_value = "hybrid-astar")]
    pub planner: PlannerName,
    /// Heuristic inflation ε ≥ 1 (route cost ≤ ε × optimum of the search graph).
    #[arg(long, default_value_t = HybridAStar::default().epsilon)]
    pub epsilon: f64,
    /// Node expansion budget.
    #[arg(long, default_value_t = Budget::default().max_expansions)]
    pub max_expansions: usize,
    /// Time budget in seconds.
    #[arg(long, default_value_t = Budget::default().max_time_s)]
    pub max_time: f64,
    /// Output GeoJSON file.
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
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

/// The valley map for planning.
///
/// Interim detector until `thalweg::valley::detect` is available on this branch (the integrator
/// switches this one function to `valley::detect(&terrain, &ValleyParams::default(), progress)`):
/// the paper's obstruction test (Eq. 7–9) over a set of four headings per cell: a cell is a valley
/// cell when, across some heading (N–S, E–W or a diagonal), the terrain three cells away on both
/// sides is higher than the cell by at least 10 % of that distance.
pub fn build_valleys(terrain: &Terrain, progress: &mut dyn Progress) -> ValleyMap {
    progress.start("valleys (obstruction test)", 0);
    let e = terrain.elevation();
    let (w, h) = (e.width() as isize, e.height() as isize);
    let k = 3isize;
    let rise = 0.1 * (k as f64) * terrain.cell_size();
    let mask = Grid::from_fn(e.width(), e.height(), |c, r| {
        let (c, r) = (c as isize, r as isize);
        let z = f64::from(*e.at(c as usize, r as usize));
        if z.is_nan() {
            return false;
        }
        let at = |dc: isize, dr: isize| -> Option<f64> {
            let (cc, rr) = (c + dc, r + dr);
            if cc < 0 || rr < 0 || cc >= w || rr >= h {
                return None;
            }
            let v = f64::from(*e.at(cc as usize, rr as usize));
            v.is_finite().then_some(v)
        };
        [(1, 0), (0, 1), (1, 1), (1, -1)].iter().any(|&(dc, dr)| {
            matches!((at(dc * k, dr * k), at(-dc * k, -dr * k)),
                (Some(a), Some(b)) if a >= z + rise && b >= z + rise)
        })
    });
    let score = Grid::new(e.width(), e.height(), 0.0f32);
    let vm = ValleyMap::from_mask(terrain, mask, score, "obstruction-4");
    progress.finish();
    vm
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
    let valleys = build_valleys(&terrain, &mut bar);
    let planner = match args.planner {
        PlannerName::HybridAstar => HybridAStar {
            epsilon: args.epsilon,
            ..HybridAStar::default()
        },
    };
    let problem = Problem {
        terrain: &terrain,
        valleys: &valleys,
        aircraft,
        start: Endpoint {
            x: x0,
            y: y0,
            z: alt0,
            heading: args.heading.map(f64::to_radians),
        },
        goal: Endpoint {
            x: x1,
            y: y1,
            z: alt1,
            heading: args.goal_heading.map(f64::to_radians),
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
        seed: 0,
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
    thalweg::export::geojson::write_geojson(&args.output, &route, &m, &terrain)?;
    bar.note(&format!(
        "{}: {:.0} m, avg elevation {:.0} m, valley deviation {:.0} m, {} expansions, {:.3} s (+{:.3} s preprocessing), flyable: {}",
        args.output.display(),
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
