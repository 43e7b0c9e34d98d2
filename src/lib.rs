//! # thalweg
//!
//! Low, valley-following 3D routes for aircraft over real digital elevation models, after
//! *Hybrid A\*-Based Valley Path Planning Algorithm for Aircraft* (the paper), with the classic
//! baselines it compares against.
//!
//! Data flows one way; each arrow is a function, each box a plain type:
//!
//! ```text
//! DEM file ──dem::open──▶ Dem ──Terrain::from_dem──▶ Terrain ──valley::detect──▶ ValleyMap
//!          ──Problem──▶ Planner::plan ──▶ Route ──metrics::evaluate──▶ Metrics
//!          ──export / render──▶ GeoJSON, KML, GPX, CSV, QGC .plan, PNG
//! ```
//!
//! | module | what it holds |
//! |---|---|
//! | [`grid`] | [`grid::Grid`], [`grid::GeoTransform`], [`grid::Crs`] |
//! | [`dem`] | readers (GeoTIFF, SRTM `.hgt`, ESRI ASCII, `.npz`) and raster writers |
//! | [`terrain`] | the metric workspace [`terrain::Terrain`], synthetic terrain, hillshade |
//! | [`valley`] | valley detectors and the [`valley::ValleyMap`] |
//! | [`plan`] | [`plan::Problem`], [`plan::Route`], the [`plan::Planner`] trait and planners |
//! | [`metrics`] | the paper's metrics and the flyability checker |
//! | [`mission`] | waypoint reduction with guarantees, the fly-by simulator |
//! | [`export`] | route writers |
//! | [`render`] | pictures |
//! | [`experiment`] | scenario files and comparison tables |
//! | [`progress`] | the [`progress::Progress`] trait (libraries never print) |
//! | `serve` | `thalweg serve`: HTTP planner, map tiles and the map page (feature `serve`) |
//! | [`visibility`] | line of sight, masking altitude fields, route exposure |
//!
//! # Example
//!
//! Plan a route along a synthetic valley and check it, the way the CLI does for a DEM file
//! (for a file: `dem::open(path)?` then `Terrain::from_dem(&dem, &TerrainParams::default(), ..)`):
//!
//! ```
//! use thalweg::metrics;
//! use thalweg::plan::{registry, Aircraft, Budget, CostWeights, Endpoint, ObjectiveKind, Problem};
//! use thalweg::progress::NoProgress;
//! use thalweg::terrain::synthetic::{self, SyntheticParams};
//! use thalweg::valley::{self, ValleyParams};
//!
//! let terrain = synthetic::generate(&SyntheticParams { width: 96, height: 96, ..SyntheticParams::default() })?;
//! let valleys = valley::detect(&terrain, &ValleyParams::default(), &mut NoProgress)?;
//! let (start, goal) = thalweg::experiment::demo::pick_start_goal(&terrain, &valleys)
//!     .expect("the synthetic terrain has valleys");
//! let problem = Problem {
//!     terrain: &terrain,
//!     valleys: &valleys,
//!     aircraft: Aircraft::default(),
//!     start: Endpoint::at(start.0, start.1),
//!     goal: Endpoint::at(goal.0, goal.1),
//!     objective: ObjectiveKind::Default,
//!     weights: CostWeights::default(),
//!     budget: Budget::default(),
//!     seed: 1,
//!     exposure: None,
//! };
//! let planner = registry::by_name("hybrid-astar", None)?;
//! let route = planner.plan(&problem, &mut NoProgress)?;
//! let m = metrics::evaluate(&route, &terrain, &valleys, &problem.aircraft);
//! assert!(m.flyability.flyable);
//! println!("{:.0} m long, {:.0} m from the valleys on average", m.length_m, m.valley_deviation_m);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![forbid(unsafe_code)]
// The GeoJSON properties object (metrics, verdict, exposure, mission, references) is one json! literal.
#![recursion_limit = "256"]
#![deny(missing_docs)]

pub mod atomic;
pub mod dem;
pub mod experiment;
pub mod export;
pub mod fuzzing;
pub mod grid;
pub mod metrics;
pub mod mission;
pub mod plan;
pub mod progress;
pub mod render;
#[cfg(feature = "serve")]
pub mod serve;
pub mod source;
pub mod terrain;
pub mod valley;
pub mod visibility;

use std::path::PathBuf;

/// The directory holding the real DEM tiles: `$THALWEG_DATA`, else `../shared/dem` relative to
/// the crate root (the layout of the development machines and CI).
pub fn data_dir() -> PathBuf {
    match std::env::var_os("THALWEG_DATA") {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/dem"),
    }
}
