//! `thalweg plan` via-points: parsing `--via`, placing them on the workspace, and reporting the
//! legs.

use anyhow::bail;
use thalweg::metrics::Metrics;
use thalweg::plan::Endpoint;
use thalweg::terrain::Terrain;

/// A point the user typed: latitude, longitude (degrees), optional altitude MSL (m) and
/// optional true heading (degrees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stop {
    /// Latitude (degrees).
    pub lat: f64,
    /// Longitude (degrees).
    pub lon: f64,
    /// Altitude MSL (m); `None` = terrain + margin.
    pub alt: Option<f64>,
    /// True heading (degrees); `None` = free.
    pub heading_deg: Option<f64>,
}

/// Parses the `--via` values (each `LAT,LON[,ALT]`), in order.
pub fn parse_via(values: &[String]) -> anyhow::Result<Vec<Stop>> {
    if values.len() > thalweg::mission::legs::MAX_VIA {
        bail!(
            "--via given {} times (at most {})",
            values.len(),
            thalweg::mission::legs::MAX_VIA
        );
    }
    values
        .iter()
        .map(|v| {
            let (lat, lon, alt) = super::plan::parse_point(v, "via")?;
            Ok(Stop {
                lat,
                lon,
                alt,
                heading_deg: None,
            })
        })
        .collect()
}

/// Places a typed point on a workspace or says why it cannot: `(terrain, what, lat, lon)`.
pub type OnMap = dyn Fn(&Terrain, &str, f64, f64) -> anyhow::Result<(f64, f64)>;

/// The via-points on `terrain` (workspace metres, grid headings); `on_map` places one point or
/// says why it cannot (`what` names the point for the message).
pub fn place(terrain: &Terrain, stops: &[Stop], on_map: &OnMap) -> anyhow::Result<Vec<Endpoint>> {
    stops
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let (x, y) = on_map(terrain, &format!("via (point {})", i + 1), s.lat, s.lon)?;
            Ok(Endpoint {
                x,
                y,
                z: s.alt,
                heading: s.heading_deg.map(|h| {
                    terrain
                        .true_to_grid_bearing(x, y, h.to_radians())
                        .unwrap_or(h.to_radians())
                }),
            })
        })
        .collect()
}

/// The lat/lon box `((south, west), (north, east))` of all points: the corridor is built
/// around it when there are via-points.
pub fn bounds(points: &[(f64, f64)]) -> ((f64, f64), (f64, f64)) {
    let mut lo = (f64::INFINITY, f64::INFINITY);
    let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for &(lat, lon) in points {
        lo = (lo.0.min(lat), lo.1.min(lon));
        hi = (hi.0.max(lat), hi.1.max(lon));
    }
    (lo, hi)
}

/// One line per leg for the run's notes.
pub fn leg_lines(legs: &[thalweg::mission::legs::Leg], metrics: &[Metrics]) -> Vec<String> {
    let n = legs.len();
    legs.iter()
        .zip(metrics)
        .enumerate()
        .map(|(i, (l, m))| {
            format!(
                "leg {}/{n}: {:.0} m, flight time {}, min clearance {:.1} m, {} expansions, {:.3} s{}, flyable: {}{}",
                i + 1,
                m.length_m,
                duration(m.flight_time_s),
                m.flyability.min_clearance_m,
                l.expanded,
                l.plan_time_s,
                if l.free_heading_retry {
                    " (planned with a free start heading: the joint is judged by the checker)"
                } else {
                    ""
                },
                m.flyability.flyable,
                m.flyability
                    .worst_violation
                    .map(|v| format!(" ({v})"))
                    .unwrap_or_default()
            )
        })
        .collect()
}

/// What [`plan`] learnt about the legs of its last call.
#[derive(Debug, Default)]
pub struct Outcome {
    /// The legs of the route (empty after a failure).
    pub legs: Vec<thalweg::mission::legs::Leg>,
    /// The failed leg and the number of legs, after a failure of a multi-leg plan.
    pub failed: Option<(usize, usize)>,
}

/// Plans through `via` ([`thalweg::mission::legs::plan_through_with`], each leg with its
/// aircraft in `leg_aircraft`), recording the legs in `out`.
pub fn plan(
    planner: &dyn thalweg::plan::Planner,
    problem: &thalweg::plan::Problem<'_>,
    via: &[Endpoint],
    leg_aircraft: &[thalweg::plan::Aircraft],
    progress: &mut dyn thalweg::progress::Progress,
    out: &mut Outcome,
) -> Result<thalweg::plan::Route, thalweg::plan::PlanError> {
    match thalweg::mission::legs::plan_through_with(planner, problem, via, leg_aircraft, progress) {
        Ok(m) => {
            out.legs = m.legs;
            out.failed = None;
            Ok(m.route)
        }
        Err(e) => {
            out.legs.clear();
            out.failed = (e.legs > 1).then_some((e.leg, e.legs));
            Err(e.error)
        }
    }
}

/// Reads the `--no-fly` GeoJSON files.
pub fn load_zones(
    paths: &[std::path::PathBuf],
) -> anyhow::Result<Vec<thalweg::mission::airspace::Zone>> {
    use anyhow::Context;
    let mut zones = Vec::new();
    for p in paths {
        let meta = std::fs::metadata(p)
            .with_context(|| format!("--no-fly {}: cannot read the file", p.display()))?;
        if meta.len() > 256 << 20 {
            bail!(
                "--no-fly {}: {} bytes is too large for a zone file (at most 256 MiB)",
                p.display(),
                meta.len()
            );
        }
        let text = std::fs::read_to_string(p)
            .with_context(|| format!("--no-fly {}: cannot read the file", p.display()))?;
        let name = p
            .file_name()
            .map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into());
        zones.extend(thalweg::mission::airspace::parse_geojson(&text, &name)?);
        if zones.len() > thalweg::mission::airspace::MAX_ZONES {
            bail!(
                "--no-fly: more than {} zones in all",
                thalweg::mission::airspace::MAX_ZONES
            );
        }
    }
    Ok(zones)
}

/// `terrain` restricted by the airspace: the no-fly `zones` closed (and kept for the checker)
/// and, with a maximum altitude MSL, the terrain whose margin reaches above it closed. `None`
/// when there is nothing to restrict. A point of `named` (`(what, x, y)`) inside a zone is bad
/// input naming the point and the zone.
pub fn restrict(
    terrain: &Terrain,
    zones: &[thalweg::mission::airspace::Zone],
    aircraft: &thalweg::plan::Aircraft,
    named: &[(String, f64, f64)],
) -> anyhow::Result<Option<Terrain>> {
    use thalweg::mission::airspace;
    if zones.is_empty() && aircraft.max_msl_m.is_none() {
        return Ok(None);
    }
    let projected = airspace::Zones::project(terrain, zones)?;
    // Inside a zone closed from the ground up: bad input. Under a zone's floor or over its
    // ceiling a point may be flown; its altitude is checked by the planners.
    for (what, x, y) in named {
        if let Some(z) = projected
            .zones
            .iter()
            .find(|z| z.is_column() && z.contains(*x, *y))
        {
            bail!("{what} lies inside the no-fly zone '{}'", z.name);
        }
    }
    let mut t = terrain.clone();
    t.set_airspace(projected);
    if let Some(c) = aircraft.max_msl_m {
        airspace::close_above(&mut t, c, aircraft.safety_margin_m);
    }
    for (what, x, y) in named {
        if t.elevation_at(*x, *y).is_none() && terrain.elevation_at(*x, *y).is_some() {
            bail!(
                "{what} is in a cell closed by the airspace: within a cell of a no-fly zone \
                 (zones are closed conservatively: every cell they touch) or where the terrain \
                 plus the safety margin reaches above --max-altitude-msl"
            );
        }
    }
    Ok(Some(t))
}

/// Reads a `--mission` file ([`thalweg::mission::file`]).
pub fn read_mission(p: &std::path::Path) -> anyhow::Result<thalweg::mission::file::MissionFile> {
    use anyhow::Context;
    let meta = std::fs::metadata(p)
        .with_context(|| format!("--mission {}: cannot read the file", p.display()))?;
    if meta.len() > thalweg::mission::file::MAX_FILE_BYTES {
        bail!(
            "--mission {}: {} bytes is too large for a mission file (at most {})",
            p.display(),
            meta.len(),
            thalweg::mission::file::MAX_FILE_BYTES
        );
    }
    let text = std::fs::read_to_string(p)
        .with_context(|| format!("--mission {}: cannot read the file", p.display()))?;
    let name = p
        .file_name()
        .map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into());
    Ok(thalweg::mission::file::parse(&text, &name)?)
}

/// A duration in seconds as `H:MM:SS` (or `M:SS` under an hour).
pub fn duration(s: f64) -> String {
    if !s.is_finite() {
        return "unknown".into();
    }
    let t = s.round() as u64;
    let (h, m, sec) = (t / 3600, t / 60 % 60, t % 60);
    if h > 0 {
        format!("{h}:{m:02}:{sec:02}")
    } else {
        format!("{m}:{sec:02}")
    }
}

/// The per-leg aircraft and holds of mission file `m` (named `file`) for `aircraft`
/// ([`thalweg::mission::deliver::actions`]); errors name the file and the stop.
pub fn actions(
    m: &thalweg::mission::file::MissionFile,
    aircraft: &thalweg::plan::Aircraft,
    file: &str,
) -> anyhow::Result<thalweg::mission::deliver::Actions> {
    let mut stops = Vec::with_capacity(m.waypoints.len() + 2);
    stops.push(m.start);
    stops.extend(m.waypoints.iter().copied());
    stops.push(m.goal);
    thalweg::mission::deliver::actions(&stops, aircraft)
        .map_err(|e| anyhow::anyhow!("--mission {file}: {e}"))
}
