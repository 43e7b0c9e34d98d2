//! Missions: what a vehicle loads and flies, made from a planned [`crate::plan::Route`].
//!
//! - [`mod@reduce`]: a small set of waypoints whose fly-by path stays within a tolerance of the route
//!   and keeps the clearance ([`reduce::reduce`], checked by [`reduce::verify`]);
//! - [`airspace`]: no-fly zones (GeoJSON), closed conservatively for the planners and checked
//!   exactly by the flyability checker;
//! - [`mod@file`]: mission files (TOML, GeoJSON): start, waypoints, goal, aircraft, constraints,
//!   no-fly zones, per-leg airspeeds and holds (checked by [`crate::metrics::hold`]);
//! - [`legs`]: one route through ordered via-points, planned leg by leg with any planner
//!   ([`legs::plan_through`], with an aircraft per leg [`legs::plan_through_with`]) and reduced
//!   leg by leg when the via-points must be waypoints ([`legs::reduce_legs`]);
//! - [`timing`]: time along a route (per-leg airspeeds and holds: [`timing::timeline`]) and
//!   ISO-8601 UTC timestamps for the exports;
//! - [`deliver`]: the pipeline from a planned route to the mission (flyable verdict per leg,
//!   leg metrics, reduction, holds and airspeed changes, times), shared by `thalweg plan`, the
//!   server and the library;
//! - [`flyby`]: the simulator that re-expands waypoints into the flown path (straight legs,
//!   fly-by turns at the aircraft's radius, altitude linear between waypoint passages).

pub mod airspace;
pub mod deliver;
pub mod file;
pub mod flyby;
pub mod legs;
pub mod reduce;
mod seggrid;
pub mod timing;

pub use flyby::{FlownPath, FlyByError, simulate};
pub use reduce::{Mission, MissionReport, ReduceError, ReduceParams, Verification, reduce, verify};

use crate::export::{GeoRoute, GeoWaypoint};
use crate::grid::CrsError;
use crate::terrain::Terrain;

/// Replaces the waypoints of `geo` (the writers' route) by the reduced `mission`'s, converted to
/// latitude/longitude, and records the mission's verification in `geo.mission`.
pub fn apply_to_geo(
    geo: &mut GeoRoute,
    mission: &Mission,
    terrain: &Terrain,
) -> Result<(), CrsError> {
    let mut out = Vec::with_capacity(mission.waypoints.len());
    for w in &mission.waypoints {
        let (lat, lon) = terrain.to_latlon(w[0], w[1])?;
        out.push(GeoWaypoint {
            lat_deg: lat,
            lon_deg: lon,
            alt_msl_m: w[2],
            terrain_m: terrain.elevation_at(w[0], w[1]).unwrap_or(f64::NAN),
        });
    }
    geo.waypoints = out;
    geo.mission = Some(mission.report);
    Ok(())
}
