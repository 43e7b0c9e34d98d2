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
//! | [`export`] | route writers |
//! | [`render`] | pictures |
//! | [`experiment`] | scenario files and comparison tables |
//! | [`progress`] | the [`progress::Progress`] trait (libraries never print) |
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod dem;
pub mod experiment;
pub mod export;
pub mod grid;
pub mod metrics;
pub mod plan;
pub mod progress;
pub mod render;
pub mod terrain;
pub mod valley;

use std::path::PathBuf;

/// The directory holding the real DEM tiles: `$THALWEG_DATA`, else `../shared/dem` relative to
/// the crate root (the layout of the development machines and CI).
pub fn data_dir() -> PathBuf {
    match std::env::var_os("THALWEG_DATA") {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/dem"),
    }
}
