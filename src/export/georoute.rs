//! The geo-referenced route every writer feeds from: the planner's workspace-frame [`Route`]
//! converted to WGS 84 latitude/longitude with altitudes above mean sea level, plus the
//! per-sample quantities the exports report (height above ground, compass heading, pitch,
//! distance along the route, distance to the nearest valley point).
//!
//! Units: degrees for latitude, longitude, heading (**true** bearing: clockwise from the
//! geographic meridian through the sample, in [0, 360); the workspace's grid bearing corrected
//! by the meridian convergence, [`Terrain::meridian_convergence_rad`]) and pitch (flight-path
//! angle, positive climbing); metres for everything else. Altitudes are those of the route:
//! heights above mean sea level in the source DEM's vertical datum ([`GeoRoute::vertical_datum`];
//! SRTM is EGM96 geoid heights), **not** heights above the WGS 84 ellipsoid.

use serde::Serialize;

use crate::grid::CrsError;
use crate::metrics::Metrics;
use crate::plan::Route;
use crate::terrain::Terrain;
use crate::valley::ValleyMap;

/// One dense route sample in geographic coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GeoSample {
    /// Horizontal distance from the start along the route (m).
    pub s_m: f64,
    /// WGS 84 latitude (degrees).
    pub lat_deg: f64,
    /// WGS 84 longitude (degrees).
    pub lon_deg: f64,
    /// Flight altitude above mean sea level (m).
    pub alt_msl_m: f64,
    /// Terrain elevation under the sample (m).
    pub terrain_m: f64,
    /// Height above ground (m).
    pub agl_m: f64,
    /// True heading of travel (degrees in [0, 360), 0 = true north, clockwise).
    pub heading_deg: f64,
    /// Flight-path angle (degrees, positive climbing).
    pub pitch_deg: f64,
    /// Distance to the nearest valley point (m); `f64::INFINITY` when the map has no valleys.
    pub valley_distance_m: f64,
    /// Time from departure (s), flown at the aircraft's airspeed along the 3D route
    /// ([`crate::mission::timing::sample_times`]).
    pub time_s: f64,
}

/// One waypoint in geographic coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GeoWaypoint {
    /// WGS 84 latitude (degrees).
    pub lat_deg: f64,
    /// WGS 84 longitude (degrees).
    pub lon_deg: f64,
    /// Altitude above mean sea level (m).
    pub alt_msl_m: f64,
    /// Terrain elevation under the waypoint (m); `NaN` when unknown (off the map / no-fly).
    pub terrain_m: f64,
}

/// A hold (loiter) written into autopilot missions: `MAV_CMD_NAV_LOITER_TIME`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HoldItem {
    /// Time on the circle (s).
    pub time_s: f64,
    /// Loiter radius (m); flown clockwise.
    pub radius_m: f64,
}

/// What the autopilot does at one mission waypoint besides reaching it (a mission file's
/// holds and per-leg airspeeds).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WaypointAction {
    /// Index into [`GeoRoute::waypoints`] (0 = the start).
    pub waypoint: usize,
    /// The airspeed (m/s) from this waypoint on, when it changes there
    /// (`MAV_CMD_DO_CHANGE_SPEED` after the waypoint's item).
    pub airspeed_mps: Option<f64>,
    /// A hold at the waypoint (its item becomes `MAV_CMD_NAV_LOITER_TIME`).
    pub hold: Option<HoldItem>,
}

/// A route in WGS 84 with everything the writers need.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GeoRoute {
    /// The planner that made it (its CLI name).
    pub planner: String,
    /// The workspace name (usually the DEM file stem).
    pub workspace: String,
    /// Dense samples, start to goal.
    pub samples: Vec<GeoSample>,
    /// The planner's waypoints (at least start and goal).
    pub waypoints: Vec<GeoWaypoint>,
    /// Metrics of the route.
    pub metrics: Metrics,
    /// Cruise speed written into autopilot missions (m/s): the airspeed of the aircraft the
    /// route was checked for ([`Metrics::aircraft`]).
    pub cruise_speed_mps: f64,
    /// The planner's search statistics (generated nodes, objective cost).
    pub stats: crate::plan::SearchStats,
    /// Altitude reference of the mission waypoints in autopilot formats (default AMSL).
    pub altitude_frame: super::waypoints::AltitudeFrame,
    /// The reduced mission's verification, when `waypoints` are a reduced mission
    /// ([`crate::mission::reduce()`]).
    pub mission: Option<crate::mission::MissionReport>,
    /// Why `waypoints` are not a reduced mission, when a reduction was tried or skipped
    /// ([`crate::mission::deliver::deliver`]); `None` otherwise.
    pub mission_error: Option<String>,
    /// Exposure to the problem's threats, if it had any.
    pub exposure: Option<crate::visibility::RouteExposure>,
    /// Per dense sample, how many threats see it (empty without threats).
    pub seen_by: Vec<usize>,
    /// The vertical datum of every altitude, in words (from [`Terrain::vertical_datum`]).
    pub vertical_datum: String,
    /// Write mission formats (`.plan`) even when the route is not flyable (default `false`:
    /// [`super::write_route`] refuses them).
    pub allow_unflyable: bool,
    /// Departure time (Unix seconds, UTC): sample `k` is at `departure_unix_s +
    /// samples[k].time_s`. Default 00:00 UTC of the day the route was made.
    pub departure_unix_s: f64,
    /// Holds and airspeed changes at mission waypoints, in waypoint order (empty for a plain
    /// mission).
    pub actions: Vec<WaypointAction>,
    /// Each leg's summary, for multi-leg missions and missions with airspeeds or holds (empty
    /// otherwise; [`crate::mission::deliver::deliver`] fills it).
    pub legs: Vec<LegSummary>,
}

/// One leg of a mission as the exports report it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LegSummary {
    /// The leg's number (1 = from the start to the first via-point).
    pub leg: usize,
    /// Index of the dense sample that ends the leg.
    pub last_sample: usize,
    /// The leg's airspeed (m/s).
    pub airspeed_mps: f64,
    /// The hold at the leg's end (s), if any.
    pub hold_s: Option<f64>,
    /// Horizontal length (m).
    pub length_m: f64,
    /// Flight time (s), the hold at its end included.
    pub flight_time_s: f64,
    /// The leg's own flyable verdict (its airspeed's limits).
    pub flyable: bool,
    /// The first limit the leg breaks, if any.
    pub worst_violation: Option<&'static str>,
    /// Smallest height above terrain on the leg (m).
    pub min_clearance_m: f64,
    /// Mean distance to the nearest valley point (m).
    pub valley_deviation_m: f64,
}

/// What every altitude in the exports is, for the outputs' metadata.
pub const ALTITUDE_REFERENCE: &str = "metres above mean sea level (orthometric heights in the \
     source DEM's vertical datum), not heights above the WGS 84 ellipsoid";

/// What every heading in the exports is.
pub const HEADING_REFERENCE: &str =
    "true bearing in degrees, clockwise from geographic north (not the UTM grid bearing)";

/// The vertical datum text for a workspace.
pub fn vertical_datum_text(terrain: &Terrain) -> String {
    match &terrain.vertical_datum {
        Some(d) => d.clone(),
        None => "the source DEM's vertical datum (the file does not name it; SRTM-derived DEMs \
                 use the EGM96 geoid)"
            .into(),
    }
}

impl GeoRoute {
    /// The checker's verdict in words: `"flyable"` or `"NOT flyable: <worst violation>"`.
    pub fn verdict(&self) -> String {
        let f = &self.metrics.flyability;
        if f.flyable {
            "flyable".into()
        } else {
            format!(
                "NOT flyable: {}",
                f.worst_violation.unwrap_or("unknown violation")
            )
        }
    }

    /// The aircraft in one line, for the outputs' metadata.
    pub fn aircraft_text(&self) -> String {
        let a = &self.metrics.aircraft;
        format!(
            "airspeed {:.1} m/s, max bank {:.3} deg, min turn radius {:.1} m, climb <= {:.1} deg, \
             dive <= {:.1} deg, load factor {:.2} to {:.2} g, h_max {:.0} m, safety margin \
             {:.0} m{}",
            a.airspeed_mps,
            a.max_bank_deg,
            a.turn_radius_m(),
            a.max_climb_deg,
            a.max_dive_deg,
            1.0 - a.max_pushover_g,
            a.max_pullup_g,
            a.max_altitude_step_m,
            a.safety_margin_m,
            a.max_agl_m
                .map(|c| format!(", AGL ceiling {c:.0} m"))
                .unwrap_or_default()
        )
    }
}

/// Why a [`GeoRoute`] could not be built.
#[derive(Debug, thiserror::Error)]
pub enum GeoRouteError {
    /// The route has no samples.
    #[error("route from planner '{0}' has no samples")]
    Empty(String),
    /// A sample is not a finite number.
    #[error("route from planner '{planner}' has a non-finite value at sample {index}")]
    NonFinite {
        /// The planner.
        planner: String,
        /// The sample index.
        index: usize,
    },
    /// A workspace point could not be converted to latitude/longitude.
    #[error("cannot convert the route to latitude/longitude: {0}")]
    Crs(#[from] CrsError),
}

/// Compass heading (rad) to degrees in [0, 360).
fn heading_deg(h: f64) -> f64 {
    let d = h.to_degrees().rem_euclid(360.0);
    // rem_euclid can return 360.0 for tiny negative inputs.
    if d >= 360.0 { 0.0 } else { d }
}

impl GeoRoute {
    /// Converts a route to geographic coordinates. Valley distances are exact distances to the
    /// nearest valley point (as in the valley-deviation metric). When the route carries no
    /// waypoints its first and last samples are used.
    pub fn new(
        route: &Route,
        terrain: &Terrain,
        valleys: &ValleyMap,
        metrics: &Metrics,
    ) -> Result<Self, GeoRouteError> {
        if route.samples.is_empty() {
            return Err(GeoRouteError::Empty(route.planner.clone()));
        }
        let mut samples = Vec::with_capacity(route.samples.len());
        let times = crate::mission::timing::sample_times(route, metrics.aircraft.airspeed_mps);
        for (index, p) in route.samples.iter().enumerate() {
            if ![p.x, p.y, p.z, p.heading, p.pitch, p.s]
                .iter()
                .all(|v| v.is_finite())
            {
                return Err(GeoRouteError::NonFinite {
                    planner: route.planner.clone(),
                    index,
                });
            }
            let (lat, lon) = terrain.to_latlon(p.x, p.y)?;
            let ground = terrain.elevation_at(p.x, p.y).unwrap_or(p.terrain);
            let true_heading = terrain.grid_to_true_bearing(p.x, p.y, p.heading)?;
            samples.push(GeoSample {
                s_m: p.s,
                lat_deg: lat,
                lon_deg: lon,
                alt_msl_m: p.z,
                terrain_m: ground,
                agl_m: p.z - ground,
                heading_deg: heading_deg(true_heading),
                pitch_deg: p.pitch.to_degrees(),
                valley_distance_m: valleys.nearest(p.x, p.y).map_or(f64::INFINITY, |(_, d)| d),
                time_s: times[index],
            });
        }
        let mut wps: Vec<[f64; 3]> = route.waypoints.clone();
        if wps.is_empty() {
            let (a, b) = (route.samples[0], route.samples[route.samples.len() - 1]);
            wps = vec![[a.x, a.y, a.z], [b.x, b.y, b.z]];
        }
        let mut waypoints = Vec::with_capacity(wps.len());
        for (index, w) in wps.iter().enumerate() {
            if !w.iter().all(|v| v.is_finite()) {
                return Err(GeoRouteError::NonFinite {
                    planner: route.planner.clone(),
                    index,
                });
            }
            let (lat, lon) = terrain.to_latlon(w[0], w[1])?;
            waypoints.push(GeoWaypoint {
                lat_deg: lat,
                lon_deg: lon,
                alt_msl_m: w[2],
                terrain_m: terrain.elevation_at(w[0], w[1]).unwrap_or(f64::NAN),
            });
        }
        Ok(Self {
            planner: route.planner.clone(),
            workspace: terrain.name.clone(),
            samples,
            waypoints,
            metrics: *metrics,
            cruise_speed_mps: metrics.aircraft.airspeed_mps,
            stats: route.stats,
            altitude_frame: Default::default(),
            mission: None,
            mission_error: None,
            exposure: None,
            seen_by: Vec::new(),
            vertical_datum: vertical_datum_text(terrain),
            allow_unflyable: false,
            departure_unix_s: crate::mission::timing::start_of_today_utc(),
            actions: Vec::new(),
            legs: Vec::new(),
        })
    }

    /// The action at waypoint `index`, if any.
    pub fn action_at(&self, index: usize) -> Option<&WaypointAction> {
        self.actions.iter().find(|a| a.waypoint == index)
    }

    /// The first sample (the start); `None` for a route with no samples.
    pub fn start(&self) -> Option<&GeoSample> {
        self.samples.first()
    }

    /// The last sample (the goal); `None` for a route with no samples.
    pub fn goal(&self) -> Option<&GeoSample> {
        self.samples.last()
    }

    /// The UTC timestamp (ISO-8601) of a sample.
    pub fn timestamp(&self, p: &GeoSample) -> String {
        crate::mission::timing::format_utc(self.departure_unix_s + p.time_s)
    }

    /// Horizontal length of the route (m): the last sample's distance along the route.
    pub fn horizontal_length_m(&self) -> f64 {
        self.goal().map_or(0.0, |g| g.s_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headings_wrap_into_0_360() {
        assert_eq!(heading_deg(0.0), 0.0);
        assert!((heading_deg(-std::f64::consts::FRAC_PI_2) - 270.0).abs() < 1e-9);
        assert!((heading_deg(5.0 * std::f64::consts::PI) - 180.0).abs() < 1e-9);
        assert!(heading_deg(-1e-18) < 360.0);
    }
}
