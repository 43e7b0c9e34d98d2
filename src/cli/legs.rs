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
                "leg {}/{n}: {:.0} m, min clearance {:.1} m, {} expansions, {:.3} s{}, flyable: {}{}",
                i + 1,
                m.length_m,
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

/// Plans through `via` ([`thalweg::mission::legs::plan_through`]), recording the legs in `out`.
pub fn plan(
    planner: &dyn thalweg::plan::Planner,
    problem: &thalweg::plan::Problem<'_>,
    via: &[Endpoint],
    progress: &mut dyn thalweg::progress::Progress,
    out: &mut Outcome,
) -> Result<thalweg::plan::Route, thalweg::plan::PlanError> {
    match thalweg::mission::legs::plan_through(planner, problem, via, progress) {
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
