//! `thalweg plan`: one route between two lat/lon points, written as GeoJSON, KML, GPX, CSV or a
//! QGroundControl mission (by extension), optionally with pictures.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use thalweg::budget::{Deadline, Timed, memory};
use thalweg::export;
use thalweg::plan::hybrid_astar::GuideParams;
use thalweg::plan::{
    Aircraft, Budget, CostWeights, Endpoint, ObjectiveKind, PlanError, Problem, registry,
};
use thalweg::progress::Progress;
use thalweg::terrain::Terrain;
use thalweg::terrain::corridor::{self, CorridorParams};
use thalweg::valley::{ValleyMap, ValleyParams};

use super::common::WorkspaceArgs;
use super::{Ctx, EXIT_ERROR, EXIT_NO_ROUTE};

/// Objective names on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Objective {
    /// Additive valley cost with an admissible heuristic.
    Default,
    /// The paper's Eq. 10–18, literally.
    Paper,
}

/// Altitude frames of mission files on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MissionAltitude {
    /// Metres above mean sea level.
    Amsl,
    /// Metres above the terrain under each waypoint.
    Terrain,
}

/// Arguments of `thalweg plan`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub workspace: WorkspaceArgs,
    /// Start as LAT,LON or LAT,LON,ALT (degrees, metres MSL; default altitude terrain + margin).
    #[arg(
        long,
        value_name = "LAT,LON[,ALT]",
        allow_hyphen_values = true,
        required_unless_present = "mission"
    )]
    pub from: Option<String>,
    /// Goal as LAT,LON or LAT,LON,ALT.
    #[arg(
        long,
        value_name = "LAT,LON[,ALT]",
        allow_hyphen_values = true,
        required_unless_present = "mission"
    )]
    pub to: Option<String>,
    /// A mission file (.toml or .geojson, see docs/MISSIONS.md): start, ordered waypoints with
    /// optional altitude and heading, goal, aircraft, constraints, no-fly zones. Replaces
    /// --from/--to/--via/--heading/--goal-heading.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["from", "to", "via", "heading", "goal_heading"])]
    pub mission: Option<PathBuf>,
    /// A via-point as LAT,LON or LAT,LON,ALT; repeat for several, visited in the order given.
    /// The route is planned leg by leg, each leg starting with the heading the previous ended
    /// with.
    #[arg(long, value_name = "LAT,LON[,ALT]", allow_hyphen_values = true)]
    pub via: Vec<String>,
    /// No-fly zones: a GeoJSON file of Polygons/MultiPolygons (properties: optional name,
    /// floor_m, ceiling_m, reference MSL|AGL); repeat for several. The planners avoid every
    /// cell a zone closed from the ground touches; Hybrid A* flies under a zone's floor or over
    /// its ceiling (with the safety margin), the 2D planners go around every zone; the checker
    /// tests the route against the polygons exactly.
    #[arg(long = "no-fly", value_name = "FILE.geojson")]
    pub no_fly: Vec<PathBuf>,
    /// Departure time, ISO-8601 (e.g. 2026-06-01T08:30:00Z or 2026-06-01; default 00:00Z of
    /// today): the GPX track points, CSV rows and KML track carry UTC times from it.
    #[arg(long, value_name = "ISO-8601")]
    pub departure: Option<String>,
    /// Maximum altitude above mean sea level (m), a hard constraint (the aircraft file's
    /// `max_msl_m`).
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub max_altitude_msl: Option<f64>,
    /// Largest total vertical load factor pulling up (g, > 1; default 2): the aircraft
    /// field `max_pullup_g`. Every pitch change becomes an arc that respects it.
    #[arg(long, value_name = "G")]
    pub max_pullup_g: Option<f64>,
    /// Largest load-factor reduction below 1 g pushing over (g; default 0.5, i.e. n >= 0.5):
    /// the aircraft field `max_pushover_g`.
    #[arg(long, value_name = "G")]
    pub max_pushover_g: Option<f64>,
    /// Start heading in degrees: true bearing, clockwise from geographic north (converted to
    /// the workspace grid with the meridian convergence at the start); default free.
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub heading: Option<f64>,
    /// Goal heading in degrees: true bearing (as --heading); default free.
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub goal_heading: Option<f64>,
    /// Write mission formats (.plan) even when the flyability checker rejects the route
    /// (without it, such a route is refused as a mission: exit code 1).
    #[arg(long)]
    pub allow_unflyable: bool,
    /// Print the wall time of every stage of the call (reading, workspace, valleys, cost-to-go,
    /// search, optimiser, checks, mission reduction, writing) to stderr at the end.
    #[arg(long)]
    pub timings: bool,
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
    #[arg(long, allow_negative_numbers = true)]
    pub epsilon: Option<f64>,
    /// Hybrid A* planning quality: fast (first inflated route), balanced (anytime improvement
    /// worth half the first search's work; default) or best (improve down to ε = 1 within the
    /// budget). See docs/OPTIMALITY.md.
    #[arg(long, value_name = "fast|balanced|best")]
    pub quality: Option<String>,
    /// Valley detector for the valley map [default: the library default, `curvature`, the
    /// paper's; `combined` agrees best with real drainage but is global: no corridor].
    #[arg(long, value_enum)]
    pub valleys: Option<super::valleys::MethodArg>,
    /// The detector's parameters (the same flags as `thalweg valleys`).
    #[command(flatten)]
    pub detector: super::detector::DetectorArgs,
    /// Seed for randomised planners (T-RRT, APF escapes).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Node expansion budget.
    #[arg(long, default_value_t = Budget::default().max_expansions)]
    pub max_expansions: usize,
    /// Time budget in seconds for the whole call: reading the DEM, building the workspace,
    /// valley detection, planning and checking the route (exit code 1 naming the stage when
    /// it runs out).
    #[arg(long, allow_negative_numbers = true, default_value_t = Budget::default().max_time_s)]
    pub max_time: f64,
    /// Memory budget, e.g. 8G or 500M (default: 80 % of the machine's available memory, else
    /// 4G). The peak is estimated before the workspace is built; a run whose estimate exceeds
    /// the budget is refused (exit code 2), and a corridor is not grown beyond it.
    #[arg(long, value_name = "SIZE", allow_hyphen_values = true)]
    pub max_memory: Option<String>,
    /// Output file(s); the format follows the extension: .geojson/.json, .kml, .gpx, .csv,
    /// .plan (QGroundControl). Repeat for several.
    #[arg(short, long = "output", value_name = "FILE", required = true)]
    pub output: Vec<PathBuf>,
    /// Mission waypoint tolerance (m): the vehicle flying fly-by turns between the mission
    /// waypoints stays this close to the planned route, horizontally and vertically
    /// (default half the safety margin).
    #[arg(long, value_name = "M")]
    pub waypoint_tolerance: Option<f64>,
    /// Extra height (m) the mission's flown altitude may have above the planned profile, on
    /// top of the waypoint tolerance (below the profile the tolerance alone applies; the
    /// safety margin is always kept). Fewer waypoints, less terrain masking.
    #[arg(
        long,
        value_name = "M",
        default_value_t = 0.0,
        allow_hyphen_values = true
    )]
    pub waypoint_climb_allowance: f64,
    /// Largest number of mission waypoints (start and goal included).
    #[arg(long, value_name = "N", default_value_t = thalweg::mission::reduce::DEFAULT_MAX_WAYPOINTS)]
    pub max_waypoints: usize,
    /// Altitude frame of the `.waypoints` mission: amsl (metres above mean sea level) or
    /// terrain (metres above the terrain under each waypoint).
    #[arg(long, value_enum, default_value = "amsl")]
    pub mission_altitude: MissionAltitude,
    #[command(flatten)]
    pub threats: super::viewshed::ThreatArgs,
    /// Never be seen by a threat (hard constraint); "no route" with the reason when impossible.
    #[arg(long)]
    pub avoid_detection: bool,
    /// Objective cost per metre flown while seen, per unit of threat weight.
    #[arg(long, value_name = "W", default_value_t = thalweg::visibility::exposure::DEFAULT_W_EXPOSURE)]
    pub w_exposure: f64,
    /// Also write pictures: <PREFIX>-map.png, <PREFIX>-3d.png, <PREFIX>-profile.png.
    #[arg(long, value_name = "PREFIX")]
    pub png: Option<PathBuf>,
    /// Build and search the whole DEM instead of a corridor around start and goal (a
    /// --bbox or --center crop also turns the corridor off).
    #[arg(long)]
    pub no_corridor: bool,
    /// Corridor margin around the start–goal box, as a fraction of their distance.
    #[arg(long, value_name = "FRAC", default_value_t = CorridorParams::default().margin_frac)]
    pub corridor_margin: f64,
    /// Smallest corridor margin in kilometres.
    #[arg(long, value_name = "KM", default_value_t = CorridorParams::default().min_margin_m / 1e3)]
    pub corridor_min_km: f64,
    /// Also write the pictures as SVG: <PREFIX>-map.svg, <PREFIX>-3d.svg, <PREFIX>-profile.svg.
    #[arg(long, value_name = "PREFIX")]
    pub svg: Option<PathBuf>,
    /// Map and 3D framing: the route with context, or the whole workspace.
    #[arg(long, value_enum, default_value = "route")]
    pub frame: super::pictures::FrameArg,
}

/// Parses `LAT,LON[,ALT]`.
pub(super) fn parse_point(s: &str, what: &str) -> anyhow::Result<(f64, f64, Option<f64>)> {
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

/// The problem on one workspace; `ends` are the workspace `(x0, y0, x1, y1)`.
fn problem<'a>(
    args: &Args,
    aircraft: Aircraft,
    (alt0, alt1): (Option<f64>, Option<f64>),
    weights: CostWeights,
    terrain: &'a Terrain,
    valleys: &'a ValleyMap,
    (x0, y0, x1, y1): (f64, f64, f64, f64),
) -> Problem<'a> {
    Problem {
        terrain,
        valleys,
        aircraft,
        start: Endpoint {
            x: x0,
            y: y0,
            z: alt0,
            heading: args.heading.map(|h| {
                terrain
                    .true_to_grid_bearing(x0, y0, h.to_radians())
                    .unwrap_or(h.to_radians())
            }),
        },
        goal: Endpoint {
            x: x1,
            y: y1,
            z: alt1,
            heading: args.goal_heading.map(|h| {
                terrain
                    .true_to_grid_bearing(x1, y1, h.to_radians())
                    .unwrap_or(h.to_radians())
            }),
        },
        objective: match args.objective {
            Objective::Default => ObjectiveKind::Default,
            Objective::Paper => ObjectiveKind::Paper,
        },
        weights,
        budget: Budget {
            max_expansions: args.max_expansions,
            max_time_s: args.max_time,
        },
        seed: args.seed,
        exposure: None,
    }
}

/// What the memory estimate is made from, for a workspace of `workspace_cells` cells from a
/// DEM (or source mosaic, counted whole: an upper bound on what is read) of `dem_cells`.
fn memory_inputs(
    args: &Args,
    dem_cells: u64,
    workspace_cells: u64,
    method: thalweg::valley::Method,
    threats: usize,
) -> memory::MemoryInputs {
    memory::MemoryInputs {
        dem_cells,
        // At most the whole DEM is read for the workspace.
        window_cells: dem_cells,
        workspace_cells,
        method,
        max_expansions: args.max_expansions as u64,
        threats: threats as u64,
    }
}

/// The note giving the memory estimate of a workspace of `cells` cells.
fn memory_note(inputs: &memory::MemoryInputs, cells: u64, budget: u64) -> String {
    let e = memory::estimate_peak(&memory::MemoryInputs {
        workspace_cells: cells,
        ..*inputs
    });
    // The estimate is a bound for the --max-memory check: in planning it charges the search
    // its whole expansion budget, which a route seldom needs, so say how much of it that is.
    let search = if e.peak_stage == "planning" {
        format!(
            "; {} of it for the search's whole budget of {} expansions, seldom used",
            memory::format_bytes(
                inputs
                    .max_expansions
                    .saturating_mul(memory::SEARCH_BYTES_PER_EXPANSION)
            ),
            inputs.max_expansions
        )
    } else {
        String::new()
    };
    format!(
        "memory: estimated peak at most {} ({} bytes, in {}{search}) for {} workspace cells; \
         budget {}",
        memory::format_bytes(e.peak_bytes),
        e.peak_bytes,
        e.peak_stage,
        cells,
        memory::format_bytes(budget)
    )
}

/// Refuses (exit code 2) when the estimated peak exceeds the budget, naming `--max-memory`
/// and the numbers.
fn check_memory(inputs: &memory::MemoryInputs, budget: u64, given: bool) -> anyhow::Result<()> {
    let estimate = memory::estimate_peak(inputs);
    memory::check(&estimate, budget).map_err(|e| {
        anyhow::anyhow!(
            "--max-memory: {e}{}; use a larger --cell-size, a smaller area (--bbox, \
             --center/--radius-km, a corridor), fewer --max-expansions, or a larger \
             --max-memory",
            if given {
                String::new()
            } else {
                " (the default budget: 80 % of the available memory)".to_string()
            }
        )
    })
}

/// The workspace position of the point the user typed as `--{what} LAT,LON`; an error names
/// the lat/lon (not workspace metres), the workspace's lat/lon extent, and hints at swapped
/// coordinates when the swap would be on the map.
fn on_map(
    terrain: &thalweg::terrain::Terrain,
    what: &str,
    lat: f64,
    lon: f64,
) -> anyhow::Result<(f64, f64)> {
    let inside = |lat: f64, lon: f64| {
        terrain
            .from_latlon(lat, lon)
            .ok()
            .filter(|&(x, y)| terrain.contains(x, y))
    };
    if let Some(p) = inside(lat, lon) {
        return Ok(p);
    }
    let (w, h) = terrain.extent();
    let corners: Vec<(f64, f64)> = [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h)]
        .iter()
        .filter_map(|&(x, y)| terrain.to_latlon(x, y).ok())
        .collect();
    let extent = if corners.is_empty() {
        String::new()
    } else {
        let (a, b) = corners.iter().fold(
            (
                (f64::INFINITY, f64::INFINITY),
                (f64::NEG_INFINITY, f64::NEG_INFINITY),
            ),
            |(lo, hi), &(la, lo2)| ((lo.0.min(la), lo.1.min(lo2)), (hi.0.max(la), hi.1.max(lo2))),
        );
        format!(
            " (the workspace spans lat {:.5}..{:.5}, lon {:.5}..{:.5})",
            a.0, b.0, a.1, b.1
        )
    };
    let swapped = (-90.0..=90.0).contains(&lon) && inside(lon, lat).is_some();
    bail!(
        "--{what} {lat},{lon} (lat,lon) lies outside the workspace{extent}{}",
        if swapped {
            format!("; did you swap latitude and longitude? --{what} {lon},{lat} is on the map")
        } else {
            String::new()
        }
    )
}

/// Like [`on_map`] for a workspace frame not built yet (corridor mode).
fn frame_on_map(
    frame: &thalweg::terrain::Frame,
    what: &str,
    lat: f64,
    lon: f64,
) -> anyhow::Result<()> {
    let inside = |lat: f64, lon: f64| {
        frame.crs.from_lonlat(lon, lat).ok().is_some_and(|(e, n)| {
            let (w, h) = (
                frame.width as f64 * frame.cell_size,
                frame.height as f64 * frame.cell_size,
            );
            (frame.origin_e..=frame.origin_e + w).contains(&e)
                && (frame.origin_n..=frame.origin_n + h).contains(&n)
        })
    };
    if inside(lat, lon) {
        return Ok(());
    }
    let swapped = (-90.0..=90.0).contains(&lon) && inside(lon, lat);
    bail!(
        "--{what} {lat},{lon} (lat,lon) lies outside the DEM's area{}",
        if swapped {
            format!("; did you swap latitude and longitude? --{what} {lon},{lat} is on the map")
        } else {
            String::new()
        }
    )
}

/// The start, via-points and goal with their names for messages.
fn named_points(
    (x0, y0, x1, y1): (f64, f64, f64, f64),
    via: &[Endpoint],
) -> Vec<(String, f64, f64)> {
    let mut out = vec![("the start (--from)".to_string(), x0, y0)];
    out.extend(
        via.iter()
            .enumerate()
            .map(|(i, v)| (format!("via-point {}", i + 1), v.x, v.y)),
    );
    out.push(("the goal (--to)".to_string(), x1, y1));
    out
}

/// Runs the command.
pub fn run(args: Args, ctx: Ctx) -> anyhow::Result<ExitCode> {
    let mut args = args;
    let mission = match &args.mission {
        Some(p) => Some(super::legs::read_mission(p)?),
        None => None,
    };
    if let Some(m) = &mission {
        // The file's points stand for the point flags (exact round-trip formatting).
        let text = |s: &thalweg::mission::file::Stop| match s.alt_m {
            Some(a) => format!("{},{},{a}", s.lat, s.lon),
            None => format!("{},{}", s.lat, s.lon),
        };
        args.from = Some(text(&m.start));
        args.to = Some(text(&m.goal));
        args.heading = m.start.heading_deg;
        args.goal_heading = m.goal.heading_deg;
    }
    // Every output path and format is checked before any work, so a bad one (say `.shp`
    // after a good `.geojson`) leaves every file untouched.
    for out in &args.output {
        thalweg::atomic::check_output_path(out)?;
        export::Format::from_path(out)?;
    }
    for (prefix, ext) in [(&args.png, "png"), (&args.svg, "svg")] {
        let Some(prefix) = prefix else { continue };
        for suffix in ["map", "3d", "profile"] {
            let mut name = prefix.as_os_str().to_owned();
            name.push(format!("-{suffix}.{ext}"));
            thalweg::atomic::check_output_path(std::path::Path::new(&name))
                .with_context(|| format!("--{ext}"))?;
        }
    }
    // One deadline for the whole call: DEM read, workspace, valleys, planning, checks.
    let deadline = Deadline::new(args.max_time).map_err(|e| anyhow::anyhow!("--max-time: {e}"))?;
    let mut bar = Timed::new(super::progress::Bar::new(ctx.progress), deadline);
    match run_timed(args, mission, &mut bar) {
        Err(e) if bar.expired() => {
            bar.finish();
            eprintln!("no route: {} (--max-time)", bar.timeout());
            eprintln!("  last error: {e}");
            Ok(ExitCode::from(EXIT_NO_ROUTE))
        }
        r => r,
    }
}

/// [`run`] under the deadline of `bar`.
fn run_timed(
    args: Args,
    mission: Option<thalweg::mission::file::MissionFile>,
    bar: &mut Timed<super::progress::Bar>,
) -> anyhow::Result<ExitCode> {
    let deadline = bar.deadline();
    let aircraft = match &args.aircraft {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read the aircraft file", p.display()))?;
            Aircraft::from_toml(&text).with_context(|| p.display().to_string())?
        }
        None => Aircraft::default(),
    };
    let mut aircraft = aircraft;
    if let Some(m) = &mission {
        if m.aircraft.is_some() && args.aircraft.is_some() {
            bail!(
                "the mission file gives an aircraft; --aircraft would replace it: give one of them"
            );
        }
        aircraft = m.aircraft_or(aircraft)?;
    }
    if let Some(c) = args.max_altitude_msl {
        aircraft.max_msl_m = Some(c);
        aircraft.validate().context("--max-altitude-msl")?;
    }
    if let Some(g) = args.max_pullup_g {
        aircraft.max_pullup_g = g;
        aircraft.validate().context("--max-pullup-g")?;
    }
    if let Some(g) = args.max_pushover_g {
        aircraft.max_pushover_g = g;
        aircraft.validate().context("--max-pushover-g")?;
    }
    // A mission file's per-leg airspeeds and holds (validated against the final aircraft).
    let actions = match (&mission, &args.mission) {
        (Some(m), Some(p)) => {
            let name = p
                .file_name()
                .map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into());
            super::legs::actions(m, &aircraft, &name)?
        }
        _ => thalweg::mission::deliver::Actions::default(),
    };
    let departure = args
        .departure
        .as_deref()
        .map(thalweg::mission::timing::parse_iso8601)
        .transpose()
        .map_err(|e| anyhow::anyhow!("--departure: {e}"))?;
    let mut zones = super::legs::load_zones(&args.no_fly)?;
    let (lat0, lon0, alt0) = parse_point(args.from.as_deref().unwrap_or_default(), "from")?;
    let (lat1, lon1, alt1) = parse_point(args.to.as_deref().unwrap_or_default(), "to")?;
    let mut via_stops = super::legs::parse_via(&args.via)?;
    if let Some(m) = &mission {
        via_stops = m
            .waypoints
            .iter()
            .map(|w| super::legs::Stop {
                lat: w.lat,
                lon: w.lon,
                alt: w.alt_m,
                heading_deg: w.heading_deg,
            })
            .collect();
        zones.extend(m.no_fly.iter().cloned());
    }
    let mut legs_out = super::legs::Outcome::default();
    for h in [args.heading, args.goal_heading].into_iter().flatten() {
        if !h.is_finite() {
            bail!("headings must be finite numbers of degrees");
        }
    }
    let threat_list = args.threats.threats()?;
    if args.avoid_detection && threat_list.is_empty() {
        bail!("--avoid-detection needs threats: give --threat LAT,LON[,H[,KM]] or --threats FILE");
    }
    if !(args.w_exposure.is_finite() && args.w_exposure >= 0.0) {
        bail!(
            "--w-exposure must be a finite number >= 0, got {}",
            args.w_exposure
        );
    }
    let method = match (args.valleys, args.objective) {
        (Some(m), _) => m.method(),
        (None, Objective::Paper) => thalweg::valley::PAPER_METHOD,
        (None, _) => thalweg::valley::Method::default(),
    };
    let valley_params: ValleyParams = args.detector.params(method)?;
    valley_params.validate()?;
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
        registry::set_quality(&mut table, q).map_err(|e| anyhow::anyhow!("--quality {e}"))?;
    }
    let planner = registry::by_name(&args.planner, Some(&table))?;
    let weights = CostWeights::default();
    let ends_of = |terrain: &Terrain| -> anyhow::Result<(f64, f64, f64, f64)> {
        let (x0, y0) = on_map(terrain, "from", lat0, lon0)?;
        let (x1, y1) = on_map(terrain, "to", lat1, lon1)?;
        Ok((x0, y0, x1, y1))
    };
    let forced_area = args.workspace.crop()?.is_some();
    let memory_budget = match &args.max_memory {
        Some(m) => memory::parse_size(m).map_err(|e| anyhow::anyhow!("--max-memory: {e}"))?,
        None => memory::default_budget(),
    };
    let mut corridor_params = CorridorParams {
        margin_frac: args.corridor_margin,
        min_margin_m: args.corridor_min_km * 1e3,
        ..CorridorParams::default()
    };
    corridor_params
        .validate()
        .map_err(|e| anyhow::anyhow!("--corridor-margin/--corridor-min-km: {e}"))?;
    let global_valleys =
        corridor::halo_m(&valley_params, &weights, 1.0).is_none() && !args.no_corridor;
    if global_valleys && !forced_area {
        bar.note(&format!(
            "the {} valley detector is global: planning on the whole DEM, not a corridor \
             (--valleys curvature or obstruction, local detectors, plan in a corridor)",
            valley_params.method.name()
        ));
    }
    // Threats see from beyond any corridor: in a corridor, each attempt computes their masking
    // fields over its cells from the terrain between them and the corridor
    // (`visibility::window`), the values a whole-area field holds there.
    let sweep = thalweg::visibility::SweepParams::default();
    let (terrain, valleys, masking, result) = if args.no_corridor || forced_area || global_valleys {
        bar.set_stage("reading the DEM");
        let params = args.workspace.terrain_params()?;
        let (dem, datum) = super::common::open_dem(&args.workspace, bar)?;
        let frame = Terrain::frame_of(&dem, &params)
            .with_context(|| format!("{}: building the workspace", args.workspace.dem_label()))?;
        let inputs = memory_inputs(
            &args,
            dem.elevation.width() as u64 * dem.elevation.height() as u64,
            frame.width as u64 * frame.height as u64,
            valley_params.method,
            threat_list.len(),
        );
        check_memory(&inputs, memory_budget, args.max_memory.is_some())?;
        bar.set_stage("building the workspace");
        let mut terrain = Terrain::from_dem(&dem, &params, bar)
            .with_context(|| format!("{}: building the workspace", args.workspace.dem_label()))?;
        drop(dem);
        if let Some(d) = datum {
            terrain.vertical_datum = Some(d);
        }
        bar.note(&memory_note(
            &inputs,
            (terrain.width() * terrain.height()) as u64,
            memory_budget,
        ));
        let ends = ends_of(&terrain)?;
        bar.set_stage("valley detection");
        let valleys =
            thalweg::valley::detect(&terrain, &valley_params, bar).context("detecting valleys")?;
        bar.set_stage("threat masking");
        let sites = args.threats.sites(&terrain)?;
        let masking = if sites.is_empty() {
            None
        } else {
            Some(thalweg::visibility::Masking::compute(
                &terrain, &sites, &sweep, bar,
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
        let via = super::legs::place(&terrain, &via_stops, &on_map)?;
        let named = named_points(ends, &via);
        let terrain = match super::legs::restrict(&terrain, &zones, &aircraft, &named)? {
            Some(t) => t,
            None => terrain,
        };
        let mut prob = problem(
            &args,
            aircraft,
            (alt0, alt1),
            weights,
            &terrain,
            &valleys,
            ends,
        );
        prob.exposure = exposure;
        prob.budget.max_time_s = deadline.planner_budget_s();
        bar.set_stage("planning");
        let result = match super::legs::plan(
            planner.as_ref(),
            &prob,
            &via,
            &actions.leg_aircraft,
            bar,
            &mut legs_out,
        ) {
            Err(PlanError::BudgetExhausted { .. }) if deadline.planner_time_spent() => {
                Err(PlanError::Cancelled)
            }
            r => r,
        };
        (terrain, valleys, masking, result)
    } else {
        let params = args.workspace.terrain_params()?;
        bar.set_stage("reading the DEM");
        let source = super::common::open_source(&args.workspace, bar)?;
        let datum = source.vertical_datum().map(str::to_string);
        // The altitude guide's block size, for the corridor's alignment.
        let block_m = table
            .get("guide")
            .and_then(|g| g.get("block_m"))
            .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
            .unwrap_or(GuideParams::default().block_m);
        // The endpoints must lie on the source's area; say so in the user's lat/lon (with the
        // swap hint) before any corridor is built.
        let frame = source
            .frame(&params)
            .with_context(|| format!("{}: building the workspace", args.workspace.dem_label()))?;
        frame_on_map(&frame, "from", lat0, lon0)?;
        frame_on_map(&frame, "to", lat1, lon1)?;
        for (i, v) in via_stops.iter().enumerate() {
            frame_on_map(&frame, &format!("via (point {})", i + 1), v.lat, v.lon)?;
        }
        // Threats outside the DEM's area: the error before any corridor is built.
        for t in &threat_list {
            thalweg::visibility::window::frame_position(&frame, t)?;
        }
        // With via-points the corridor is built around the box of all points.
        let mut all = vec![(lat0, lon0), (lat1, lon1)];
        all.extend(via_stops.iter().map(|v| (v.lat, v.lon)));
        let (box0, box1) = if via_stops.is_empty() {
            ((lat0, lon0), (lat1, lon1))
        } else {
            super::legs::bounds(&all)
        };
        // The memory budget: the first corridor must fit, and bounds its growth.
        let first = corridor::first(
            &source,
            &params,
            box0,
            box1,
            &corridor_params,
            &valley_params,
            &weights,
            block_m,
        )
        .with_context(|| format!("{}: building the corridor", args.workspace.dem_label()))?;
        let (sw, sh) = source.size();
        let inputs = memory_inputs(
            &args,
            sw as u64 * sh as u64,
            first.window.cells() as u64,
            valley_params.method,
            threat_list.len(),
        );
        check_memory(&inputs, memory_budget, args.max_memory.is_some())?;
        corridor_params.max_cells = Some(memory::max_workspace_cells(&inputs, memory_budget));
        let mut failure = None;
        // The masking of the last corridor planned in (each growth computes its own).
        let mut last_masking = None;
        // Under --avoid-detection, an endpoint a threat sees: the same in every corridor (the
        // fields are the whole area's there), so the corridor is not grown for it.
        let mut seen_end = None;
        bar.set_stage("building and planning a corridor");
        let out = corridor::plan(
            &source,
            &params,
            box0,
            box1,
            &corridor_params,
            &valley_params,
            &weights,
            block_m,
            bar,
            &mut |terrain, valleys, progress| {
                let ends = match ends_of(terrain) {
                    Ok(e) => e,
                    Err(e) => {
                        failure = Some(e);
                        return Err(PlanError::InvalidParameter("endpoints".into()));
                    }
                };
                let via = match super::legs::place(terrain, &via_stops, &on_map) {
                    Ok(v) => v,
                    Err(e) => {
                        failure = Some(e);
                        return Err(PlanError::InvalidParameter("via-points".into()));
                    }
                };
                let named = named_points(ends, &via);
                let restricted = match super::legs::restrict(terrain, &zones, &aircraft, &named) {
                    Ok(t) => t,
                    Err(e) => {
                        failure = Some(e);
                        return Err(PlanError::InvalidParameter("airspace".into()));
                    }
                };
                let terrain = restricted.as_ref().unwrap_or(terrain);
                progress.note(&memory_note(
                    &inputs,
                    (terrain.width() * terrain.height()) as u64,
                    memory_budget,
                ));
                last_masking = None;
                let masking = if threat_list.is_empty() {
                    None
                } else {
                    match thalweg::visibility::window::corridor_masking(
                        &source,
                        &params,
                        terrain,
                        &threat_list,
                        &sweep,
                        progress,
                    ) {
                        Ok(m) => Some(m),
                        Err(e) => {
                            let cancelled = matches!(
                                e,
                                thalweg::visibility::window::WindowMaskingError::Visibility(
                                    thalweg::visibility::VisibilityError::Cancelled
                                )
                            );
                            failure = Some(anyhow::Error::from(e).context("threat masking"));
                            return Err(if cancelled {
                                PlanError::Cancelled
                            } else {
                                PlanError::InvalidParameter("threats".into())
                            });
                        }
                    }
                };
                let exposure = masking.as_ref().map(|m| thalweg::visibility::ExposureTerm {
                    masking: m,
                    w_exposure: args.w_exposure,
                    avoid: args.avoid_detection,
                });
                if let Some(e) = &exposure
                    && let Err(err) = e.validate()
                {
                    failure = Some(anyhow::Error::from(err).context("--w-exposure"));
                    return Err(PlanError::InvalidParameter("--w-exposure".into()));
                }
                let mut prob = problem(
                    &args,
                    aircraft,
                    (alt0, alt1),
                    weights,
                    terrain,
                    valleys,
                    ends,
                );
                prob.exposure = exposure;
                prob.budget.max_time_s = deadline.planner_budget_s();
                if let Some(e) = &prob.exposure
                    && e.avoid
                {
                    for (end, what) in [(&prob.start, "start"), (&prob.goal, "goal")] {
                        if let Ok(p) =
                            thalweg::plan::resolve_endpoint(terrain, &aircraft, end, what)
                            && let Some(why) = e.endpoint_violation(p.0, p.1, p.2)
                        {
                            seen_end =
                                Some(format!("detection cannot be avoided: the {what} {why}"));
                            return Err(PlanError::InvalidParameter("a seen endpoint".into()));
                        }
                    }
                }
                let result = match super::legs::plan(
                    planner.as_ref(),
                    &prob,
                    &via,
                    &actions.leg_aircraft,
                    progress,
                    &mut legs_out,
                ) {
                    // Out of time because of the whole call's deadline: a cancellation
                    // (the corridor is not grown, the caller names the stage).
                    Err(PlanError::BudgetExhausted { .. }) if deadline.planner_time_spent() => {
                        Err(PlanError::Cancelled)
                    }
                    r => r,
                };
                last_masking = masking;
                result
            },
        )
        .with_context(|| format!("{}: building the corridor", args.workspace.dem_label()))?;
        if let Some(e) = failure {
            return Err(e);
        }
        let mut terrain = out.terrain;
        if let Some(d) = datum {
            terrain.vertical_datum = Some(d);
        }
        let ends = ends_of(&terrain)?;
        let via = super::legs::place(&terrain, &via_stops, &on_map)?;
        let named = named_points(ends, &via);
        if let Some(t) = super::legs::restrict(&terrain, &zones, &aircraft, &named)? {
            terrain = t;
        }
        let result = match seen_end {
            Some(why) => Err(PlanError::NoRoute(why)),
            None => out.result,
        };
        (terrain, out.valleys, last_masking, result)
    };
    if valleys.is_empty() {
        bar.note(&format!(
            "warning: the {} detector found no valleys on this workspace, so the route ignores \
             valleys (valley deviation is infinite); try another detector (--valleys combined, \
             --valleys flow) or its parameters (e.g. a smaller --sigma-m or \
             --min-curvature, a smaller --min-area-km2)",
            valley_params.method.name()
        ));
    }
    let (x0, y0, x1, y1) = ends_of(&terrain)?;
    let route = match result {
        Ok(r) => r,
        Err(PlanError::Cancelled) if deadline.planner_time_spent() => {
            bar.finish();
            eprintln!("no route: {} (--max-time)", bar.timeout());
            return Ok(ExitCode::from(EXIT_NO_ROUTE));
        }
        Err(e) => {
            bar.finish();
            let first = legs_out.failed.is_none_or(|(k, _)| k == 1);
            let last = legs_out.failed.is_none_or(|(k, n)| k == n);
            let typed = match &e {
                PlanError::InvalidStart(_) if first => {
                    format!(" (--from {lat0},{lon0} as lat,lon)")
                }
                PlanError::InvalidGoal(_) if last => {
                    format!(" (--to {lat1},{lon1} as lat,lon)")
                }
                _ => String::new(),
            };
            let leg = legs_out
                .failed
                .map(|(k, n)| format!("leg {k} of {n}: "))
                .unwrap_or_default();
            eprintln!(
                "{}: {leg}{e}{typed}",
                if e.is_outcome() { "no route" } else { "error" }
            );
            return Ok(ExitCode::from(if e.is_outcome() {
                EXIT_NO_ROUTE
            } else {
                EXIT_ERROR
            }));
        }
    };
    bar.set_stage("delivery");
    let mut reduce_params = thalweg::mission::ReduceParams::for_aircraft(&aircraft);
    if let Some(t) = args.waypoint_tolerance {
        reduce_params.tolerance_m = t;
    }
    reduce_params.max_waypoints = args.max_waypoints;
    reduce_params.climb_allowance_m = args.waypoint_climb_allowance;
    let deliver_params = thalweg::mission::deliver::DeliverParams {
        reduce: reduce_params,
        departure_unix_s: departure,
        altitude_frame: match args.mission_altitude {
            MissionAltitude::Amsl => thalweg::export::waypoints::AltitudeFrame::Amsl,
            MissionAltitude::Terrain => thalweg::export::waypoints::AltitudeFrame::Terrain,
        },
        reduce_waypoints: true,
    };
    // The flyable verdict (each leg at its airspeed), the legs' metrics, the mission
    // reduction, the holds and the times: the pipeline the server shares.
    let delivery = thalweg::mission::deliver::deliver(
        &route,
        &legs_out.legs,
        &terrain,
        &valleys,
        &aircraft,
        &actions,
        &deliver_params,
        bar,
    )?;
    let thalweg::mission::deliver::Delivery {
        mut geo,
        per_leg,
        reduction,
        reduce_s,
        holds,
        ..
    } = delivery;
    match &reduction {
        None => {}
        Some(Ok(r)) => {
            bar.note(&format!(
                "mission: {} waypoints ({:.1} per 100 km) flown with fly-by turns at {:.0} m: within {:.1} m horizontally and {:.1} m vertically of the route (tolerance {} m), min clearance {:.1} m{}; reduced in {:.3} s",
                r.waypoints,
                r.waypoints_per_100km,
                r.turn_radius_m,
                r.max_horizontal_deviation_m,
                r.max_vertical_deviation_m,
                r.tolerance_m,
                r.min_clearance_m,
                if r.climb_allowance_m > 0.0 {
                    format!(
                        "; altitude {:.1} m below to {:.1} m above the profile (climb allowance {} m)",
                        r.max_below_m, r.max_above_m, r.climb_allowance_m
                    )
                } else {
                    String::new()
                },
                reduce_s
            ));
        }
        Some(Err(e)) => {
            let wants_mission = args.output.iter().any(|o| {
                matches!(
                    export::Format::from_path(o),
                    Ok(export::Format::QgcPlan | export::Format::MavWaypoints)
                )
            });
            let refuse = matches!(
                e,
                thalweg::mission::ReduceError::BadParameter(_)
                    | thalweg::mission::ReduceError::TooMany { .. }
            );
            if wants_mission && refuse {
                bar.finish();
                eprintln!("error: no mission for this route: {e}");
                return Ok(ExitCode::from(EXIT_ERROR));
            }
            bar.note(&format!(
                "mission waypoints not reduced (no fly-by guarantee), the planner's {} are kept ({:.3} s): {e}",
                geo.waypoints.len(),
                reduce_s
            ));
        }
    }
    for c in &holds {
        match &c.violation {
            Some(v) => bar.note(&format!("not flyable: {v}")),
            None => bar.note(&format!(
                "hold at {}: loiter circle and exit checked, min clearance {:.1} m",
                c.name, c.min_clearance_m
            )),
        }
    }
    let m = geo.metrics;
    for (k, line) in super::legs::leg_lines(&legs_out.legs, &per_leg)
        .into_iter()
        .enumerate()
    {
        let extra = if actions.is_empty() {
            String::new()
        } else {
            let a = actions.aircraft_of(k, &aircraft);
            let hold = actions
                .holds
                .iter()
                .find(|h| h.stop == k + 1)
                .map(|h| format!(", then hold {:.0} s at {}", h.time_s, h.name))
                .unwrap_or_default();
            format!(" [airspeed {:.1} m/s{hold}]", a.airspeed_mps)
        };
        bar.note(&format!("{line}{extra}"));
    }
    bar.set_stage("writing the route");
    if let Some(mk) = &masking {
        let ex = thalweg::visibility::exposure::evaluate(&route, mk, aircraft.airspeed_mps);
        bar.note(&format!(
            "exposure: seen over {:.0} m ({:.1} % of the route), longest continuous exposure {:.0} s",
            ex.total.exposed_length_m,
            100.0 * ex.total.exposed_fraction,
            ex.total.longest_exposure_s
        ));
        geo.seen_by = thalweg::visibility::exposure::seen_by_per_sample(&route, mk);
        geo.exposure = Some(ex);
    }
    geo.allow_unflyable = args.allow_unflyable;
    // Refuse a mission for an unflyable route before writing anything.
    for out in &args.output {
        if let Ok(format) = export::Format::from_path(out)
            && let Err(e) = export::check_mission(format, &geo)
        {
            bar.finish();
            eprintln!("no flyable route: {}: {e}", out.display());
            return Ok(ExitCode::from(EXIT_NO_ROUTE));
        }
    }
    for out in &args.output {
        export::write_route(out, &geo)?;
    }
    if args.png.is_some() || args.svg.is_some() {
        bar.set_stage("pictures");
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
    // With no valley cell at all the deviation is infinite: say so in words (the warning
    // above names the remedy).
    let deviation = if m.valley_deviation_m.is_finite() {
        format!("{:.0} m", m.valley_deviation_m)
    } else {
        "none (no valleys found)".to_string()
    };
    bar.note(&format!(
        "{}: {:.0} m, flight time {}, avg elevation {:.0} m, valley deviation {deviation}, {} expansions, {:.3} s (+{:.3} s preprocessing), flyable: {}",
        route.planner,
        m.length_m,
        super::legs::duration(m.flight_time_s),
        m.avg_elevation_m,
        m.expanded_nodes,
        m.plan_time_s,
        m.preprocess_time_s,
        m.flyability.flyable
    ));
    if args.timings {
        bar.finish();
        let line = timings_line(&bar.timings());
        bar.note(&line);
    }
    Ok(ExitCode::SUCCESS)
}

/// The `--timings` note: every stage and phase with its wall time (those under half a
/// millisecond left out), then the total.
fn timings_line(spent: &[(String, f64)]) -> String {
    let total: f64 = spent.iter().map(|(_, s)| s).sum();
    let parts: Vec<String> = spent
        .iter()
        .filter(|(_, s)| *s >= 5e-4)
        .map(|(label, s)| format!("{label} {:.1} ms", s * 1e3))
        .collect();
    format!("timings: {}; total {:.1} ms", parts.join(", "), total * 1e3)
}
