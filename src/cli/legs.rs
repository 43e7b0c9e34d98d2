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

/// A hold of a mission file, placed: which stop, its name, time and radius.
#[derive(Debug, Clone, PartialEq)]
pub struct HoldSpec {
    /// The stop (1 = the first via-point, …, the number of legs = the goal).
    pub stop: usize,
    /// The stop in words ("waypoint 2", "the goal").
    pub name: String,
    /// Time on the circle (s).
    pub time_s: f64,
    /// Loiter radius (m).
    pub radius_m: f64,
    /// Airspeed of the loiter (m/s): the arriving leg's.
    pub airspeed_mps: f64,
}

/// A mission file's per-leg airspeeds and holds (both empty for a plain mission).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Actions {
    /// The aircraft of each leg (empty when no stop gives an airspeed).
    pub leg_aircraft: Vec<thalweg::plan::Aircraft>,
    /// The holds, in stop order.
    pub holds: Vec<HoldSpec>,
}

impl Actions {
    /// True when the mission has neither airspeeds nor holds.
    pub fn is_empty(&self) -> bool {
        self.leg_aircraft.is_empty() && self.holds.is_empty()
    }

    /// The aircraft of leg `k`.
    pub fn aircraft_of(
        &self,
        k: usize,
        aircraft: &thalweg::plan::Aircraft,
    ) -> thalweg::plan::Aircraft {
        self.leg_aircraft.get(k).copied().unwrap_or(*aircraft)
    }
}

/// The per-leg aircraft and holds of mission file `m` (named `file`) for `aircraft`: each leg's
/// aircraft is `aircraft` at the airspeed its first stop gives, validated (a radius given in
/// the aircraft must still be physical at that airspeed); a hold's radius defaults to the
/// arriving leg's turning radius and may not be tighter. Errors name the stop.
pub fn actions(
    m: &thalweg::mission::file::MissionFile,
    aircraft: &thalweg::plan::Aircraft,
    file: &str,
) -> anyhow::Result<Actions> {
    let mut stops = Vec::with_capacity(m.waypoints.len() + 2);
    stops.push(("the start".to_string(), m.start));
    for (i, w) in m.waypoints.iter().enumerate() {
        stops.push((format!("waypoint {}", i + 1), *w));
    }
    stops.push(("the goal".to_string(), m.goal));
    let legs = stops.len() - 1;
    let mut out = Actions::default();
    if stops.iter().any(|(_, s)| s.airspeed_mps.is_some()) {
        for (name, s) in &stops[..legs] {
            let a = thalweg::plan::Aircraft {
                airspeed_mps: s.airspeed_mps.unwrap_or(aircraft.airspeed_mps),
                ..*aircraft
            };
            if let Err(e) = a.validate() {
                bail!(
                    "--mission {file}: {name}: airspeed_mps {}: {e}",
                    a.airspeed_mps
                );
            }
            out.leg_aircraft.push(a);
        }
    }
    for (k, (name, s)) in stops.iter().enumerate().skip(1) {
        let Some(time_s) = s.hold_s else { continue };
        let arriving = out.aircraft_of(k - 1, aircraft);
        let r_min = arriving.turn_radius_m();
        let radius_m = s.hold_radius_m.unwrap_or(r_min);
        if radius_m < r_min {
            bail!(
                "--mission {file}: {name}: hold_radius_m {radius_m} is tighter than the \
                 aircraft's minimum turning radius {r_min:.1} m at {:.1} m/s",
                arriving.airspeed_mps
            );
        }
        out.holds.push(HoldSpec {
            stop: k,
            name: name.clone(),
            time_s,
            radius_m,
            airspeed_mps: arriving.airspeed_mps,
        });
    }
    Ok(out)
}

/// What [`apply_actions`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct Applied {
    /// The checks of the holds, in order.
    pub holds: Vec<thalweg::metrics::hold::HoldCheck>,
    /// The mission's times.
    pub timeline: thalweg::mission::timing::Timeline,
}

/// Places the mission's airspeed changes and holds on the written waypoints of `geo` (their
/// workspace positions `wps`: the reduced mission's, or the planner's), checks every hold
/// ([`thalweg::metrics::hold::check`], `tolerance_m` the waypoint tolerance) and times the
/// mission; the samples of `geo` get the new times. Errors when a via-point is not a waypoint
/// (cannot happen with [`thalweg::mission::legs::reduce_legs`] or the planner's waypoints).
#[allow(clippy::too_many_arguments)]
pub fn apply_actions(
    acts: &Actions,
    route: &thalweg::plan::Route,
    legs: &[thalweg::mission::legs::Leg],
    wps: &[[f64; 3]],
    geo: &mut thalweg::export::GeoRoute,
    terrain: &Terrain,
    aircraft: &thalweg::plan::Aircraft,
    tolerance_m: f64,
) -> anyhow::Result<Applied> {
    use thalweg::export::georoute::{HoldItem, WaypointAction};
    use thalweg::metrics::hold::{self, Hold};
    // The waypoint of each stop: the first after the previous stop's within 1 m of the sample
    // that ends the stop's arriving leg.
    let mut at = vec![0usize; legs.len() + 1];
    let mut from = 0;
    for (k, l) in legs.iter().enumerate() {
        let p = route
            .samples
            .get(l.last_sample)
            .ok_or_else(|| anyhow::anyhow!("leg {} ends outside the route", k + 1))?;
        let i = (from..wps.len())
            .find(|&i| (wps[i][0] - p.x).hypot(wps[i][1] - p.y) < 1.0)
            .ok_or_else(|| anyhow::anyhow!("the end of leg {} is not a mission waypoint", k + 1))?;
        at[k + 1] = i;
        from = i;
    }
    let mut actions: Vec<WaypointAction> = Vec::new();
    fn action(actions: &mut Vec<WaypointAction>, w: usize) -> usize {
        match actions.iter().position(|a| a.waypoint == w) {
            Some(p) => p,
            None => {
                actions.push(WaypointAction {
                    waypoint: w,
                    airspeed_mps: None,
                    hold: None,
                });
                actions.len() - 1
            }
        }
    }
    let mut prev = aircraft.airspeed_mps;
    for (k, &w) in at.iter().enumerate().take(legs.len()) {
        let v = acts.aircraft_of(k, aircraft).airspeed_mps;
        if v != prev {
            let p = action(&mut actions, w);
            actions[p].airspeed_mps = Some(v);
        }
        prev = v;
    }
    let mut checks = Vec::with_capacity(acts.holds.len());
    let mut added = vec![0.0; legs.len()];
    for h in &acts.holds {
        let w = at[h.stop.min(legs.len())];
        let hold = Hold {
            name: h.name.clone(),
            center: wps[w],
            radius_m: h.radius_m,
            time_s: h.time_s,
            airspeed_mps: h.airspeed_mps,
            next: if h.stop >= legs.len() {
                None
            } else {
                wps.get(w + 1).copied()
            },
        };
        checks.push(hold::check(&hold, terrain, aircraft, tolerance_m));
        if let Some(a) = h.stop.checked_sub(1).and_then(|k| added.get_mut(k)) {
            *a += hold.added_time_s();
        }
        let p = action(&mut actions, w);
        actions[p].hold = Some(HoldItem {
            time_s: h.time_s,
            radius_m: h.radius_m,
        });
    }
    actions.sort_by_key(|a| a.waypoint);
    let timed: Vec<thalweg::mission::timing::TimedLeg> = legs
        .iter()
        .enumerate()
        .map(|(k, l)| thalweg::mission::timing::TimedLeg {
            last_sample: l.last_sample,
            airspeed_mps: acts.aircraft_of(k, aircraft).airspeed_mps,
            hold_s: added[k],
        })
        .collect();
    let timeline = thalweg::mission::timing::timeline(route, &timed, aircraft.airspeed_mps);
    for (s, t) in geo.samples.iter_mut().zip(&timeline.sample_s) {
        s.time_s = *t;
    }
    geo.actions = actions;
    Ok(Applied {
        holds: checks,
        timeline,
    })
}
